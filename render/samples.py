"""How much a frame's render needs: its path depth from its content, its samples from its noise.

Path depth (Mitsuba's ``max_depth``: 2 is direct light only, each step one more bounce). The
light that further bounces add, measured on the ready scenes (``scenarios/render/*.yaml``,
320x240, 16 spp, against ``max_depth`` 8; the 99.9th percentile pixel, in 8-bit numbers after
the metered exposure, beside the sensor's noise of about 2.5 DN):

================================  ========  ========  ========
scene                             beyond 2  beyond 3  beyond 4
================================  ========  ========  ========
thesis-hover                      1.88      0.11      0.003
thesis-faceon                     1.02      0.44      0.0007
thesis-hover-shadow               1.78      0.35      0.004
thesis-hover-seastate5            1.68      0.14      0.003
thesis-hover-haze (Koschmieder)   0.49      0.04      0.0009
thesis-hover-spray (drops)        11.2      9.8       0.19
negative-deck (clutter, drops)    31.2      8.1       0.81
================================  ========  ========  ========

A bias is kept under the same share of the sensor's noise as the Monte Carlo noise (0.4 of it,
about 1 DN): a sun-lit deck needs 3 (one bounce: the board's edges, the occluder's belly), a
ray through a spray drop 4 (in and out of the drop, then the deck). A volume haze needs 16
(:data:`DEPTH_VOLUME`: a fog scatters light many times). A scene's own ``render.max_depth``
overrides the rule.

Samples. Mitsuba's samplers, measured on thesis-hover (640x480, depth 3, llvm_ad_mono; the
Monte Carlo noise's rms from two seeds over the sensor's noise's rms, at the metered exposure):

=============  =====  =====  =====  ======
sampler        4 spp  8 spp  9 spp  16 spp
=============  =====  =====  =====  ======
multijitter    0.765  0.406         0.194
ldsampler      0.760  (16)          0.219
orthogonal     0.789         0.378  (25: 0.148)
stratified     0.936         0.562  0.346
=============  =====  =====  =====  ======

Multi-jittered samples are as good as the best per sample and take any count (the
low-discrepancy sampler rounds to 4, 16, 64; the orthogonal one to squares of primes). The noise
falls as spp^-0.91 from 4 to 8 and spp^-1.07 from 8 to 16 (edges, where the noise is, converge
faster than 1/sqrt(spp) when stratified), so :func:`next_spp` extrapolates from two renders
at :data:`PILOT_SPP` with the smaller exponent, :data:`SPP_EXPONENT`, and then, measured again
at the count it gives, with the exponent seen between the two counts. Sub-pixel cells converge
more slowly (tiny-test's tag36h11 at 8 m, 160x120: 0.52 at 16 spp, 0.41 at 32), which is why
the count is measured, not only extrapolated. Mitsuba's multijitter sampler traces a grid of
floor(sqrt(n)) rows (22 becomes 24), so :func:`next_spp` picks only counts it traces as asked.

Where thesis-hover's noise comes from under Mitsuba's ``path`` (``bench/speed/noise_sources.py``:
640x480, 16 spp, 3 m, the ratio with parts switched off; load 7.8):

====================================================  =====
scene                                                 ratio
====================================================  =====
as it is (water, Perez sky envmap, sun directional)   0.375
sky uniform                                           0.300
sea diffuse (no Fresnel interface)                    0.238
sky uniform and sea diffuse (today's scene before)    0.203
water without its wave normal map / calm (0 m/s)      0.375 / 0.372
no marker (no print edges)                            0.337
sun's share of emitter samples 1, 10, 100 (1e4 now)   0.663, 0.705, 0.542
====================================================  =====

About 60 % of the variance is the sea's rough Fresnel interface (which lobe a sample takes, the
reflected sky or the water body: the waves' normal map and the wind add nothing measurable),
then the sky's envmap reflected in it; the print's edges hold about a fifth. The sun is already a
``directional`` emitter apart from the envmap, taking nearly all emitter samples (any share for
the sky raises the noise: the sun-or-sky choice is a Bernoulli noise of the sun's whole light),
and multijitter is already the best sampler. With Mitsuba's ``path`` none of these can be cut
without changing the expected image; ``integrator.py``'s ``deckpath`` samples the sun and the
sky each at every vertex (no choice between them) and cuts the sky's share of the noise: at 5 m
0.615 to 0.471 at 16 spp, at 3 m 0.375 to 0.301, at 0.5 m 0.293 to 0.301 (640x480), which
``spp: auto`` turns into fewer samples.

Where the noise is. On a sun-lit deck almost all of it sits on edges (the print's, the board's,
the shadows'), so ``spp: auto`` chooses two counts: ``spp`` for every pixel and ``edge_spp`` for
the edge pixels, which ``refine.py`` traces again (:func:`noise_parts` measures the two parts
apart, :func:`edge_allocation` picks the cheapest pair the spp^-``SPP_EXPONENT`` model allows).
"""

from __future__ import annotations

import math

import numpy as np

from .scene import SceneSpec, traced_spp

SAMPLER = "multijitter"
NOISE_RATIO = 0.4        # Monte Carlo noise over the sensor's own (rms), the default target
PILOT_SPP = 4
SPP_EXPONENT = 0.9
# an edge pass gives its pixels at least this many samples: the print's corners are read off the
# edge pixels, and with fewer (2 + 12) the face-on check's corners moved from 16 spp's frame at
# the same seed more than 16 spp's own move between seeds (0.059 against 0.052 px, medians of 6
# seeds, refine.EDGE_RADIUS_PX; 2 + 16: 0.045)
EDGE_MIN_SPP = 18
# ... and its first pass at least this many: one sample a pixel is too rough to pick edges from
# (heavy-tailed, unstratified: on the base thesis-hover frame, 640x480, refine.edge_pixels took
# 18.3 % of the pixels at 1 spp against 4.3-5.8 % at 2-8), so the share the pilots measured at
# PILOT_SPP, which prices the pass, would not hold there
EDGE_MIN_FIRST_SPP = 2
DEPTH_SUNLIT = 3
DEPTH_THROUGH_DROPS = 4
# a volume haze scatters most of the light many times: thesis-hover in a 20 m fog (10 m layer,
# 160x120, 64 spp) at depth 4 is half as bright as at 32 (-20.6 DN in the mean), at 8 -3.0 DN,
# at 16 0.0 (``bench/speed/render_speed.py``'s haze table); volpath's Russian roulette from
# depth 5 keeps depth 16 within 1.2x depth 4's time
DEPTH_VOLUME = 16


def path_depth(spec: SceneSpec) -> int:
    """Mitsuba ``max_depth`` for a scene: its ``render.max_depth`` if set, else by its content."""
    if spec.render.max_depth is not None:
        return int(spec.render.max_depth)
    if spec.haze is not None and spec.haze.model == "volume":
        return DEPTH_VOLUME
    if spec.spray is not None and spec.spray.density_m3 > 0:
        return DEPTH_THROUGH_DROPS
    return DEPTH_SUNLIT


def sampler_dict(spp: int | str) -> dict:
    """The Mitsuba sampler of a frame at ``spp`` samples per pixel (``"auto"``, not yet chosen:
    :data:`PILOT_SPP`; ``mi.render`` is given the count it traces in any case)."""
    return {"type": SAMPLER, "sample_count": PILOT_SPP if spp == "auto" else int(spp)}


def noise_ratio(a: np.ndarray, b: np.ndarray, spec: SceneSpec, shutter_s: float) -> float:
    """Monte Carlo noise over the sensor's noise (rms over the imaged, unclipped pixels), in DN.

    Parameters
    ----------
    a, b : (H, W) arrays
        Linear radiance of one frame rendered with two seeds (W m^-2 sr^-1, the renderer's units).
    spec : SceneSpec
    shutter_s : float
        The shutter the frame was traced with (s); the sensor then meters the frame.
    """
    edge, rest, sensor = noise_parts(a, b, spec, shutter_s)
    return float(math.sqrt((edge + rest) / sensor)) if sensor > 0 else 0.0


def noise_parts(a: np.ndarray, b: np.ndarray, spec: SceneSpec, shutter_s: float,
                mask: np.ndarray | None = None) -> tuple[float, float, float]:
    """The Monte Carlo noise's variance on the pixels of ``mask`` and on the others, and the
    sensor noise's variance, each summed over the imaged, unclipped pixels and divided by their
    number (DN^2): :func:`noise_ratio` is the square root of the first two's sum over the third.
    All zero where no pixel is seen."""
    from .sensor import choose_exposure, dn_per_electron, electrons, noise_std_dn

    exposure = choose_exposure((a + b) / 2, spec, shutter_s)
    g = dn_per_electron(spec, exposure.gain)
    dn_a = electrons(a, spec, exposure.exposure_s) * g
    dn_b = electrons(b, spec, exposure.exposure_s) * g
    mean = (dn_a + dn_b) / 2
    seen = (mean > 2) & (mean < 250)        # black outside the image circle, clipped highlights
    if not np.any(seen):
        return 0.0, 0.0, 0.0
    mc2 = ((dn_a - dn_b) / math.sqrt(2)) ** 2    # the difference of two holds twice the variance
    n = int(np.count_nonzero(seen))
    on = seen & mask if mask is not None else np.zeros_like(seen)
    sensor = np.array([noise_std_dn(m, spec, gain=exposure.gain) for m in mean[seen][::7]])
    return float(mc2[on].sum() / n), float(mc2[seen & ~on].sum() / n), float(np.mean(sensor ** 2))


def next_spp(spp: int, ratio: float, target: float = NOISE_RATIO, exponent: float = SPP_EXPONENT,
             *, max_spp: int = 64) -> int:
    """The sample count whose noise ratio should reach ``target``, from ``ratio`` measured at ``spp``
    and the noise falling as spp^-``exponent``; at least one more than ``spp``, at most ``max_spp``;
    a count the sampler traces as asked (:func:`traced_spp`), so the count measured is the one named."""
    wanted = math.ceil(spp * (ratio / target) ** (1.0 / max(exponent, 0.25)))
    n = int(min(max_spp, max(wanted, spp + 1)))
    while traced_spp(n) != n and n < max_spp:
        n += 1
    return n if traced_spp(n) == n else int(min(max_spp, spp + 1))


def edge_allocation(parts, pilot_spp: int, target: float = NOISE_RATIO, *, exponent: float = SPP_EXPONENT,
                    max_spp: int = 64, min_edge_spp: int | None = None) -> tuple[int, int]:
    """The cheapest (``spp``, ``edge_spp``) whose modelled noise ratio is at most ``target`` on
    every probe (``refine.py``: every pixel at ``spp``, the edge pixels at ``edge_spp`` in all).

    Parameters
    ----------
    parts : list of (edge_var, rest_var, sensor_var, edge_fraction)
        Per probe, measured at ``pilot_spp`` on every pixel: the Monte Carlo variance on its edge
        pixels and on the others and the sensor's variance (:func:`noise_parts`, DN^2), and the
        share of its pixels that are edge pixels.
    pilot_spp : int
    target : float
    exponent : float
        Each part's rms noise is modelled as falling as spp^-``exponent``.
    max_spp : int
    min_edge_spp : int, optional
        The fewest samples an edge pass gives its pixels (default :data:`EDGE_MIN_SPP`).

    Returns
    -------
    spp, edge_spp : int
        ``edge_spp == spp`` where an edge pass would not pay. The cost minimised is samples per
        pixel over the frame: ``spp + edge_fraction * (edge_spp - spp)``, the largest fraction.
        A pass has at least :data:`EDGE_MIN_FIRST_SPP` in its first pass.
    """
    counts = [n for n in range(1, max_spp + 1) if traced_spp(n) == n]
    share = max((f for *_, f in parts), default=0.0)
    least = min(EDGE_MIN_SPP if min_edge_spp is None else int(min_edge_spp), max_spp)
    best = None
    for n in counts:
        for extra in [0] + counts:
            m = n + extra
            if m > max_spp:
                break
            if extra and (m < least or n < EDGE_MIN_FIRST_SPP):
                continue
            if all(e * (pilot_spp / m) ** (2 * exponent) + r * (pilot_spp / n) ** (2 * exponent) <= target ** 2 * s
                   for e, r, s, _ in parts):
                cost = n + share * extra
                if best is None or cost < best[0]:
                    best = (cost, n, m)
                break      # more edge samples at this spp only cost more
    return (best[1], best[2]) if best is not None else (max_spp, max_spp)
