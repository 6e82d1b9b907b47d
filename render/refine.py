"""Edge refinement: more samples only where a frame's Monte Carlo noise is, its edges.

On a sun-lit deck nearly all of a frame's Monte Carlo noise sits on edges: a pixel that a print
edge, the board's rim or a shadow's boundary crosses takes a value that depends on where in the
pixel each sample lands, while a flat patch of deck, print or sea under a directional sun and a
uniform sky is nearly noise-free. On thesis-hover at 5 m (640x480, 8 spp, today's scene: sea
diffuse, sky uniform) the 1.8 % of pixels with a gradient above 3 DN held 96 % of the noise's
variance, and the noisiest 1 % of pixels 99 % of it (``bench/speed/render_speed.py --edge-noise``). So a frame is traced in two passes:

1. the whole film at ``spp`` samples per pixel (``mi.render``, as always);
2. the edge pixels (:func:`edge_pixels`: those an edge passes within :data:`EDGE_RADIUS_PX` of)
   again, with ``edge_spp - spp`` more samples each, traced
   through the same sensor and integrator (:func:`refine_edges`), and averaged with the first
   pass's samples: an edge pixel's value is the mean of its ``edge_spp`` samples.

Why this stays unbiased: a pixel is chosen from the first pass's values of its neighbours
(the 24 around it), never its own. Each pixel's samples are drawn independently of every other
pixel's (the multi-jittered sampler permutes and jitters per pixel), so whether a pixel gets
more samples is independent of the values its samples take, and the mean of its samples stays
the mean of its radiance whatever their count. A rule that looked at the pixel's own value would
give more samples to pixels whose first samples happened to differ, which biases them. (The
thresholds are frame-wide medians, which one pixel's value moves by at most one rank of the
frame's 300,000: a dependence left as negligible.)

Measured (``bench/speed/render_speed.py --edges``: thesis-hover, sea diffuse and sky uniform,
640x480, llvm_ad_mono, 2 cores, medians of 5 renders from ``mi.load_dict`` to the refined image):
at 5 m, 2 spp with 18 at its edge pixels (4.4 % of the frame) reached a Monte Carlo noise of 0.357
of the sensor's (:mod:`samples`) in 0.106 s, every pixel at 12 spp 0.339 in 0.421 s; at 0.5 m
(11.7 % edge pixels) 0.309 in 0.145 s against 0.303 in 0.433 s. An edge sample costs 1.0-1.5x
a first-pass sample (its wavefront of scattered pixels, and the pass's few milliseconds).

A frame in Koschmieder haze (``haze.model: koschmieder``) carries each pixel's distance to the
first surface as a second channel (the ``aov`` integrator's depth): the pass traces both, so an
edge pixel's radiance and distance are both the means of its ``edge_spp`` samples, and the haze
is then applied to the refined pair. A volume haze has no pass (its medium is the camera's, not
handed to the pass's rays).
"""

from __future__ import annotations

import numpy as np

from .scene import traced_spp

# a pixel is an edge pixel when its neighbours' values span more than this share of the frame's
# median imaged radiance (a black-on-white print edge spans about 0.8 of the white)
EDGE_CONTRAST = 0.1
# ... and more than this many times the first pass's own noise (the range of 24 values of
# Gaussian noise exceeds 6 standard deviations in 0.5 % of draws)
NOISE_FACTOR = 6.0
# ... within this many pixels (the pixel left out): AprilTag's edge refinement reads the image
# up to quad_decimate + 1 pixels either side of an edge, so the band refined around an edge is
# 2 radius + 1 pixels wide (the face-on check's corners, at 2 + 12 samples, moved from 16 spp's
# frame at the same seed by 0.070 px with radius 1 and 0.059 with radius 2, medians over 6 seeds;
# at 2 + 16 with radius 2, 0.045; 16 spp's own between seeds 0.052: samples.EDGE_MIN_SPP,
# ``bench/speed/render_speed.py --edge-noise``)
EDGE_RADIUS_PX = 2


def applies(spec, variant: str, spp: int | None = None) -> bool:
    """Whether a frame of ``spec`` rendered at ``spp`` (default its ``render.spp``) on ``variant``
    gets an edge pass: it names ``render.edge_spp`` above ``spp`` by a count the sampler traces,
    renders on a JIT variant (the pass traces its samples as one wavefront), and has no volume
    haze (the camera's medium is not passed on; Koschmieder's distance channel is traced)."""
    edge_spp = spec.render.edge_spp
    spp = spec.render.spp if spp is None else spp
    if edge_spp is None or spp == "auto" or not possible(spec, variant):
        return False
    extra = int(edge_spp) - int(spp)
    return extra > 0 and traced_spp(extra) == extra


def possible(spec, variant: str) -> bool:
    """Whether frames of ``spec`` could have an edge pass on ``variant`` (:func:`applies`)."""
    return not variant.startswith("scalar") and (spec.haze is None or spec.haze.model == "koschmieder")


def neighbour_range(image: np.ndarray, radius: int = 1) -> np.ndarray:
    """(H, W): the largest minus the smallest value in each pixel's (2 radius + 1)^2 neighbourhood,
    the pixel itself left out (the border repeated), in the image's units."""
    img = np.asarray(image, dtype=np.float32)
    h, w = img.shape
    r = int(radius)
    padded = np.pad(img, r, mode="edge")
    hi = np.full((h, w), -np.inf, np.float32)
    lo = np.full((h, w), np.inf, np.float32)
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            if dy or dx:
                nb = padded[r + dy:r + dy + h, r + dx:r + dx + w]
                np.maximum(hi, nb, out=hi)
                np.minimum(lo, nb, out=lo)
    return hi - lo


def edge_pixels(base: np.ndarray, contrast: float = EDGE_CONTRAST, noise_factor: float = NOISE_FACTOR,
                radius: int | None = None) -> np.ndarray:
    """(H, W) bool: the pixels whose neighbours span more than ``contrast`` times the median of
    the frame's non-black pixels and more than ``noise_factor`` times the first pass's own noise
    (``base``: its radiance, W m^-2 sr^-1). The noise is estimated from the differences of
    horizontally adjacent pixels (their median absolute value, scaled to a standard deviation of
    one pixel for Gaussian noise), so that on a noisy first pass (a sea's glitter at a few
    samples) the pixels chosen are edges, not noise."""
    lit = base[base > 0]
    if lit.size == 0:
        return np.zeros(base.shape, bool)
    both = (base[:, 1:] > 0) & (base[:, :-1] > 0)
    diff = np.abs(base[:, 1:] - base[:, :-1])[both]
    sigma = 1.4826 * float(np.median(diff)) / np.sqrt(2.0) if diff.size else 0.0
    radius = EDGE_RADIUS_PX if radius is None else radius
    return neighbour_range(base, radius) > max(contrast * float(np.median(lit)), noise_factor * sigma)


def refine_edges(mscene, base: np.ndarray, spp: int, edge_spp: int, seed: int,
                 mask: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The frame with its edge pixels traced again up to ``edge_spp`` samples each.

    Parameters
    ----------
    mscene : mitsuba.Scene
        The loaded scene the first pass rendered (its first sensor, its integrator).
    base : (H, W) or (H, W, C) float32
        The first pass at ``spp`` samples per pixel: radiance, or radiance in channel 0 and the
        integrator's last ``C - 1`` AOVs after it (Koschmieder's distance), each refined alike.
    spp, edge_spp : int
        Samples per pixel of the first pass, and in all at an edge pixel (``edge_spp - spp``
        must be a count the sampler traces as asked: ``samples.traced_spp``).
    seed : int
        The second pass's sampler seed (another than the first pass's).
    mask : (H, W) bool, optional
        The pixels to refine; default :func:`edge_pixels` of the radiance.

    Returns
    -------
    image : float32, shaped as ``base``
    mask : (H, W) bool
        The pixels that got ``edge_spp`` samples.
    """
    import drjit as dr
    import mitsuba as mi

    planes = base[:, :, None] if base.ndim == 2 else base
    mask = edge_pixels(planes[:, :, 0]) if mask is None else mask
    extra = int(edge_spp) - int(spp)
    chosen = np.flatnonzero(mask)
    if extra <= 0 or chosen.size == 0:
        return base, mask
    h, w, channels = planes.shape
    sensor, integrator = mscene.sensors()[0], mscene.integrator()
    sampler = sensor.sampler().clone()
    sampler.set_sample_count(extra)
    sampler.set_samples_per_wavefront(extra)
    n = int(chosen.size) * extra
    sampler.seed(int(seed), n)
    # the samples of one pixel consecutive, as mi.render lays them out (the sampler stratifies
    # each run of ``extra``), and the sample dimensions in mi.render's order: pixel, aperture, time
    pixel = dr.gather(mi.UInt32, mi.UInt32(chosen.astype(np.uint32)), dr.arange(mi.UInt32, n) // extra)
    row = pixel // w
    film_pos = mi.Point2f(mi.Float(pixel - row * w), mi.Float(row)) + sampler.next_2d()
    aperture = sampler.next_2d() if sensor.needs_aperture_sample() else mi.Point2f(0.5)
    time = mi.Float(sensor.shutter_open())
    if sensor.shutter_open_time() > 0:
        time += sampler.next_1d() * sensor.shutter_open_time()
    ray, weight = sensor.sample_ray_differential(time, 0.0, mi.Point2f(film_pos.x / w, film_pos.y / h), aperture)
    value, _, aovs = integrator.sample(mscene, sampler, ray, None, True)
    # the film weighs a sample's radiance by the sensor's ray weight and its AOVs by the filter alone
    samples = [mi.unpolarized_spectrum(weight * value)[0]] + list(aovs)[len(aovs) - (channels - 1):]
    out = planes.astype(np.float32, copy=True).reshape(h * w, channels)
    for c, values in enumerate(samples):
        sums = np.array(dr.block_sum(mi.Float(values), extra), dtype=np.float64)
        out[chosen, c] = ((out[chosen, c] * spp + sums) / edge_spp).astype(np.float32)
    return out.reshape(base.shape), mask
