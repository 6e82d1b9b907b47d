"""Decks and markers as users have them: deck paint, markings, wear and rust, their own images,
and things lying on the marker.

- The deck's top is one reflectance map (``deck_reflectance_map``), ``TEXEL_M`` per texel, in
  the deck frame (columns along x, the bow; rows along y, starboard; as seen from above):
  ``material: non-skid`` adds the grit of non-skid paint (a +-12 % (1 sigma) grain of about
  3 mm); ``markings`` paints a circle, edge and centre lines and an "H" in white deck paint
  (``marking_reflectance``); ``wear`` wears that share of the markings away (and scuffs the
  deck there); ``rust`` rusts that share of the deck, most near its edges; ``texture`` lays
  the user's image (PNG or EXR, ``size_m`` across) over the middle of the deck.
- ``marker.image``: the user's own print of the array (PNG or EXR) at the array's size, in
  place of the print drawn from the array spec; the array spec still gives the ground truth.
- ``marker.occlusion``: a chain (a strip across the marker) or a deck fitting (a block) lying
  on the print, hiding the requested share of its area; the truth records the share hidden,
  and each tag's visible fraction counts it. Or (``person-shadow``) a person standing on the
  deck beside the print (``person``: a box 1.75 m tall, 0.45 m wide), whose shadow under the
  frame's sun falls across the requested share: the truth records the share shaded, and each
  tag's ``shadow_fraction`` counts it as it counts the cast shadow's (a shaded tag is still
  visible, darker: the bench reads it as in shadow, not as hidden); the person's body hides
  from the camera what it stands in front of, in ``visible_fraction``.

The user's images are read and checked by ``images.py``.

Prefiltering. Mitsuba's ``bitmap`` texture has no mip-map: where a pixel covers many texels,
each of its samples reads another texel and the pixel's mean needs very many samples. So the
map is drawn at ``TEXEL_M`` and box-averaged (``prefilter_level``) to texels of about a third
of the smallest pixel footprint on the visible deck (``min_footprint_m``: the ground-sample
distance from the frame's camera intrinsics and distortion, range and incidence). That keeps
each texel's mean, so a region's mean is unchanged, and changes what a pixel integrates by
under 0.3 of the sensor's noise, rms (``FOOTPRINT_SHARE``); the grain's sigma per texel falls
as ``averaged_sigma`` says. At 640x480 and 3 m (a 5 to 7 mm footprint) the level is 1: the
map is drawn as it is; it matters for small frames and far ranges. The user's
``marker.image`` is area-averaged the same way where its pixels are finer than that. In a
sequence the level follows each frame's geometry: a change of level gives a map of another
size, which ``sequence.SequenceRenderer`` loads afresh (one load per change of level over a
landing); frames at one level share one map and bitmap (``build._deck_bitmap``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.frames import transform_points

from .geometry import Rect
from .images import read_image

TEXEL_M = 0.004                 # deck map resolution (m per texel): a 4 cm line is 10 texels
NONSKID_GRAIN_M = 0.003
NONSKID_SIGMA = 0.12
RUST_REFLECTANCE = 0.10         # in-band (400-700 nm) reflectance of red-brown iron oxide, about
WORN_FACTOR = 0.8               # scuffed deck paint where markings wore off
MARKING_WIDTH_M = 0.04
# A texel of the map as drawn is about this share of the smallest pixel footprint on the deck.
# Coarser texels leave less Monte Carlo noise but blur what a pixel integrates (the box average
# and the bilinear lookup on top of the pixel's own box). Measured on the negatives' base deck
# (worn non-skid, markings, rust; 160x120, 3 m: smallest footprint 26 mm; ``tests/
# test_render_deck_prefilter.py``), in sensor sigmas: Monte Carlo noise at 8 spp / rms change of
# each pixel's mean from the fine map's (128 spp, two seeds): k = 1: 1.02 / 0 (the floor of the
# measurement, 0.14); k = 2: 0.68 / 0.26; k = 3 (half the footprint): 0.59 / 0.61; k = 4:
# 0.54 / 1.03 (the plain deck: 0.45). A third keeps the change under the 0.4 the noise is held
# to (``samples.NOISE_RATIO``); half would change each pixel by more than that.
FOOTPRINT_SHARE = 1.0 / 3.0


def has_surface(deck) -> bool:
    """Whether the deck's top needs a map (anything beyond uniform paint)."""
    return (deck.material != "plain" or bool(deck.markings) or deck.rust > 0 or deck.texture is not None)


def _smooth_noise(rng, shape, scale_px: float) -> np.ndarray:
    import cv2

    n = rng.standard_normal(shape).astype(np.float32)
    n = cv2.GaussianBlur(n, (0, 0), sigmaX=max(scale_px, 0.3), borderType=cv2.BORDER_REFLECT)
    return (n - n.mean()) / max(float(n.std()), 1e-12)


def _markings(kinds, X: np.ndarray, Y: np.ndarray, Lx: float, Ly: float) -> np.ndarray:
    w = MARKING_WIDTH_M
    paint = np.zeros(X.shape, bool)
    if "circle" in kinds:   # a touchdown ring
        r = 0.45 * min(Lx, Ly)
        paint |= np.abs(np.hypot(X, Y) - r) <= w / 2
    if "lines" in kinds:    # edge lines 5 cm in, and a centre line fore and aft
        inset = 0.05 + w / 2
        paint |= (np.abs(np.abs(X) - (Lx / 2 - inset)) <= w / 2) & (np.abs(Y) <= Ly / 2 - inset + w / 2)
        paint |= (np.abs(np.abs(Y) - (Ly / 2 - inset)) <= w / 2) & (np.abs(X) <= Lx / 2 - inset + w / 2)
        paint |= (np.abs(Y) <= w / 4) & (np.abs(X) >= 0.5 * min(Lx, Ly)) & (np.abs(X) <= Lx / 2 - inset)
    if "H" in kinds:        # an "H" read from astern: its bars fore and aft
        h, b = 0.4 * min(Lx, Ly), 1.5 * w
        paint |= (np.abs(np.abs(Y) - h / 3) <= b / 2) & (np.abs(X) <= h / 2)
        paint |= (np.abs(X) <= b / 2) & (np.abs(Y) <= h / 3)
    return paint


def min_footprint_m(geo, T_L_plane: np.ndarray, half_x: float, half_y: float, n: int = 48) -> float | None:
    """The smallest pixel footprint (m) on the visible part of a rectangle, or None if none is seen.

    At ``n`` x ``n`` points of the rectangle (plane z = 0 of ``T_L_plane``, centred, half
    sizes in m) in front of the camera, inside the lens's fold and the image, the Jacobian J
    of pixel position by plane position (px/m, by central differences through
    ``CameraModel.project``) gives the footprint's sides 1 / (J's singular values): the
    smaller, 1 / sigma_max, is the pixel's ground-sample distance across its shortest side
    (range over focal length at normal incidence, longer off axis in a barrel-distorted lens).
    """
    cam = geo.camera
    g = (np.arange(n) + 0.5) / n * 2 - 1
    X, Y = np.meshgrid(g * half_x, g * half_y)
    P = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], 1)
    T = np.linalg.inv(geo.T_L_cam) @ T_L_plane
    h = 1e-3

    def uv(dx: float, dy: float) -> np.ndarray:
        return cam.project(transform_points(T, P + np.array([dx, dy, 0.0])))

    pc = transform_points(T, P)
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.hypot(pc[:, 0] / pc[:, 2], pc[:, 1] / pc[:, 2])
        seen = (pc[:, 2] > 0) & (r < cam.fold_radius) & cam.in_image(uv(0.0, 0.0))
    if not seen.any():
        return None
    J = np.stack([(uv(h, 0) - uv(-h, 0)) / (2 * h), (uv(0, h) - uv(0, -h)) / (2 * h)], axis=2)[seen]
    sigma_max = np.linalg.svd(J, compute_uv=False)[:, 0]
    return float(1.0 / np.max(sigma_max))


def prefilter_level(spec, geo) -> int:
    """Fine texels (``TEXEL_M``) per side of one texel of the deck's map as drawn: the nearest
    whole number to ``FOOTPRINT_SHARE`` of the smallest pixel footprint on the visible deck over
    ``TEXEL_M``, at least 1 (1 where no deck is seen)."""
    Lx, Ly = spec.deck.size_m
    p = min_footprint_m(geo, geo.T_L_deck, Lx / 2, Ly / 2)
    return 1 if p is None else max(1, round(p * FOOTPRINT_SHARE / TEXEL_M))


def marker_texel_m(spec, geo) -> float | None:
    """The texel (m) a user's print is area-averaged to: ``FOOTPRINT_SHARE`` of the smallest pixel
    footprint on the visible print (``min_footprint_m``); None without a print in view."""
    if geo.array is None:
        return None
    p = min_footprint_m(geo, geo.T_L_array, geo.array.width_m / 2, geo.array.height_m / 2)
    return None if p is None else p * FOOTPRINT_SHARE


def grain_correlation(grain_px: float, lags: np.ndarray) -> np.ndarray:
    """Correlation of the non-skid grain between texels ``lags`` apart along one axis (separable).

    The grain is white noise blurred by a Gaussian of ``grain_px`` texels (OpenCV's float
    kernel h, ``ksize = round(8 sigma + 1) | 1``): rho(a) = sum_i h_i h_(i+a) / sum_i h_i^2.
    """
    import cv2

    g = max(grain_px, 0.3)
    h = cv2.getGaussianKernel(int(round(8 * g + 1)) | 1, g).ravel()
    a = np.abs(np.asarray(lags, int))
    full = np.correlate(h, h, "full")[len(h) - 1:] / np.dot(h, h)
    return np.where(a < len(full), full[np.minimum(a, len(full) - 1)], 0.0)


def averaged_sigma(sigma: float, grain_px: float, k: int) -> float:
    """The non-skid grain's sigma (relative) after a k x k box average of its texels: the mean
    of k x k texels has variance sigma^2 (sum_(|a|<k) (k - |a|) rho(a) / k^2)^2, with rho the
    grain's correlation along each axis (``grain_correlation``)."""
    a = np.arange(-k + 1, k)
    return float(sigma * np.sum((k - np.abs(a)) * grain_correlation(grain_px, a)) / k ** 2)


def _box_average(m: np.ndarray, k: int) -> np.ndarray:
    """Area means over k x k texels (OpenCV's area resampling: each output texel the area-weighted
    mean of the input it covers, exact blocks where k divides the size)."""
    if k == 1:
        return m
    import cv2

    ny, nx = m.shape
    return cv2.resize(m, (max(2, round(nx / k)), max(2, round(ny / k))), interpolation=cv2.INTER_AREA)


def deck_reflectance_map(spec, level: int = 1) -> np.ndarray:
    """(rows along y, columns along x) reflectance of the deck's top, drawn at ``TEXEL_M`` a texel
    and box-averaged over ``level`` x ``level`` of them (``prefilter_level``)."""
    d = spec.deck
    Lx, Ly = d.size_m
    # one fine grid at every level, so the grain, wear and rust drawn are the same whatever the
    # frame's level (a sequence crossing levels sees one deck)
    nx, ny = max(2, round(Lx / TEXEL_M)), max(2, round(Ly / TEXEL_M))
    texel_m = Lx / nx
    x = -Lx / 2 + (np.arange(nx) + 0.5) * Lx / nx
    y = -Ly / 2 + (np.arange(ny) + 0.5) * Ly / ny
    X, Y = np.meshgrid(x, y)
    rng = np.random.default_rng([int(spec.world_rng_seed), 20])
    refl = np.full(X.shape, d.reflectance, np.float32)
    if d.texture is not None:
        import cv2

        tex = read_image(d.texture.file, d.texture.size_m, source=spec.source, field="deck.texture")
        tw, th = d.texture.size_m
        inside = (np.abs(X) <= tw / 2) & (np.abs(Y) <= th / 2)
        i0, i1 = np.flatnonzero(inside.any(axis=1))[[0, -1]]
        j0, j1 = np.flatnonzero(inside.any(axis=0))[[0, -1]]
        refl[i0:i1 + 1, j0:j1 + 1] = cv2.resize(tex, (j1 - j0 + 1, i1 - i0 + 1), interpolation=cv2.INTER_AREA)
    if d.material == "non-skid":
        refl *= 1.0 + NONSKID_SIGMA * _smooth_noise(rng, X.shape, NONSKID_GRAIN_M / texel_m / 2)
    if d.markings:
        paint = _markings(d.markings, X, Y, Lx, Ly)
        if d.wear > 0 and paint.any():
            noise = _smooth_noise(rng, X.shape, 0.03 / texel_m)
            worn = noise >= np.quantile(noise[paint], 1.0 - d.wear)
            refl = np.where(paint & worn, refl * WORN_FACTOR, refl)
            paint &= ~worn
        refl = np.where(paint, d.marking_reflectance, refl)
    if d.rust > 0:
        edge = np.minimum(Lx / 2 - np.abs(X), Ly / 2 - np.abs(Y))
        score = _smooth_noise(rng, X.shape, 0.06 / texel_m) - 2.0 * edge / min(Lx, Ly)
        refl = np.where(score >= np.quantile(score, 1.0 - d.rust), RUST_REFLECTANCE, refl)
    return _box_average(np.clip(refl, 0.0, 1.0).astype(np.float32), int(level))


def deck_top_rect(spec, geo) -> Rect:
    """The deck map's rectangle: the deck's top, 0.1 mm above it (under clutter, at 0.5 mm and up);
    its v axis is the deck's -y, so the map's rows are flipped onto it."""
    R = geo.T_L_deck[:3, :3]
    c = transform_points(geo.T_L_deck, np.array([[0.0, 0.0, -1e-4]]))[0]
    return Rect(c, R[:, 0], -R[:, 1], spec.deck.size_m[0] / 2, spec.deck.size_m[1] / 2)


def marker_occluder(spec, geo) -> Rect | None:
    """The chain or fitting lying on the print (level frame), sized to hide ``fraction`` of it."""
    m = spec.marker
    if m is None or m.occlusion is None or m.occlusion.kind == "person-shadow" or geo.array is None:
        return None
    o = m.occlusion
    W, H = geo.array.width_m, geo.array.height_m
    rng = np.random.default_rng([int(spec.world_rng_seed), 21])
    if o.kind == "chain":
        # a strip across the print at a random angle, through a point near its middle; its
        # width is the share of the area over the chord it cuts
        phi = float(rng.uniform(0, math.pi))
        c = np.array([rng.uniform(-0.15, 0.15) * W, rng.uniform(-0.15, 0.15) * H, 0.0])
        u = np.array([math.cos(phi), math.sin(phi), 0.0])
        chord = _chord(c[:2], u[:2], W, H)
        half_u, half_v = math.hypot(W, H), o.fraction * W * H / chord / 2
    else:
        side = math.sqrt(o.fraction * W * H)
        if side > min(W, H):
            raise DeckmarkError(f"a square fitting hiding {o.fraction} of the {W:.3f} x {H:.3f} m array would be "
                                f"{side:.3f} m across, wider than the array; expected a smaller fraction or a chain",
                                source=spec.source or "scene", field="marker.occlusion.fraction")
        c = np.array([rng.uniform(-1, 1) * (W - side) / 2, rng.uniform(-1, 1) * (H - side) / 2, 0.0])
        phi = 0.0
        u = np.array([1.0, 0.0, 0.0])
        half_u = half_v = side / 2
    v = np.array([-math.sin(phi), math.cos(phi), 0.0])
    # on the print (array z is into it): lifted by its height, normal up (toward -z of the array)
    c[2] = -o.height_m
    T = geo.T_L_array
    return Rect(transform_points(T, c[None])[0], T[:3, :3] @ v, T[:3, :3] @ u, half_v, half_u)


@dataclass(frozen=True)
class Box:
    """An oriented box in the level frame: its centre (m), its axes (columns of ``R``, unit) and
    half sizes along them (m)."""

    center: np.ndarray
    R: np.ndarray
    half: np.ndarray

    def to_world(self) -> np.ndarray:
        """4x4 transform of Mitsuba's cube ([-1, 1]^3) onto the box."""
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = self.R * self.half[None, :], self.center
        return T

    def hit(self, origins: np.ndarray, dirs: np.ndarray, max_t: np.ndarray | None = None) -> np.ndarray:
        """Whether each ray (origin + t dir, 1e-6 < t < max_t) passes through the box (slab test)."""
        o = (np.asarray(origins, float) - self.center) @ self.R
        d = np.asarray(dirs, float) @ self.R
        with np.errstate(divide="ignore", invalid="ignore"):
            t1, t2 = (-self.half - o) / d, (self.half - o) / d
        lo = np.where(np.abs(d) > 1e-15, np.minimum(t1, t2), np.where(np.abs(o) <= self.half, -np.inf, np.inf))
        hi = np.where(np.abs(d) > 1e-15, np.maximum(t1, t2), np.where(np.abs(o) <= self.half, np.inf, -np.inf))
        t_in, t_out = lo.max(axis=1), hi.min(axis=1)
        ok = (t_in <= t_out) & (t_out > 1e-6)
        if max_t is not None:
            ok &= t_in < max_t
        return ok


PERSON_GAP_M = 0.05     # between the print's edge and the person's feet, on the sun's side


def _print_points(T_to_array: np.ndarray, W: float, H: float, n: int) -> np.ndarray:
    """n x n points on a W x H m print (in the frame ``T_to_array`` maps the array frame into),
    one at a fixed random place in each cell of an n x n grid: jittered, so a shadow's edge
    along the grid does not move the share in steps of 1/n."""
    j = np.random.default_rng(0).uniform(size=(2, n, n))
    X, Y = np.meshgrid(np.arange(n), np.arange(n))
    X, Y = ((X + j[0]) / n - 0.5) * W, ((Y + j[1]) / n - 0.5) * H
    return transform_points(T_to_array, np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], 1))


def shaded_fraction(geo, box: Box, n: int = 100) -> float:
    """Share of the print (``n`` x ``n`` jittered points) whose ray toward the frame's sun passes
    through ``box`` (level frame)."""
    pts = _print_points(geo.T_L_array, geo.array.width_m, geo.array.height_m, n)
    return float(box.hit(pts, np.broadcast_to(geo.sun_dir_L, pts.shape)).mean())


_PEOPLE: dict = {}


def person(spec, geo) -> Box | None:
    """The person standing on the deck beside the print (``marker.occlusion.kind: person-shadow``),
    placed so that their shadow falls across ``fraction`` of the print; in the level frame.

    A box ``person_height_m`` tall, ``person_width_m`` across the sun's bearing and
    ``person_depth_m`` along it, standing on the print's sun side ``PERSON_GAP_M`` beyond its
    edge, so its shadow (``person_height_m`` / tan(sun elevation) long) lies across the print,
    and moved across the sun until the share it shades is ``fraction`` (bisection on the exact
    share). It is placed on the deck at rest (level), once, and stands there as the deck
    moves: in a sequence or a frame with the deck rolled or pitched the share shaded is near
    ``fraction``, and the truth records the frame's own (``shaded_fraction``). None for other kinds.

    Raises
    ------
    DeckmarkError
        Naming ``marker.occlusion``: the sun below the horizon or overhead; a fraction the
        shadow cannot reach (the most it can shade is given); a person who would stand off the deck.
    """
    m = spec.marker
    if m is None or m.occlusion is None or m.occlusion.kind != "person-shadow" or geo.array is None:
        return None
    # placed once per occlusion, deck, marker pose and sun: loading, building and the truth each
    # ask, and every frame of a sequence
    key = (m.occlusion.model_dump_json(), tuple(spec.deck.size_m), geo.T_deck_array.tobytes(),
           geo.array.width_m, geo.array.height_m, geo.sun_dir_L.tobytes(), spec.source)
    if key not in _PEOPLE:
        if len(_PEOPLE) > 16:
            _PEOPLE.clear()
        _PEOPLE[key] = _place_person(spec, geo)
    c, R, half = _PEOPLE[key]
    return Box(transform_points(geo.T_L_deck, c[None])[0], geo.T_L_deck[:3, :3] @ R, half)


def _place_person(spec, geo) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(centre, axes, half sizes) of the person's box in the deck frame, the deck at rest (level)."""
    o, src = spec.marker.occlusion, spec.source or "scene"
    sun = geo.sun_dir_L                               # toward the sun; the level frame is z down
    horiz = math.hypot(sun[0], sun[1])
    if sun[2] >= -1e-6 or horiz < 1e-6:
        raise DeckmarkError("a person's shadow needs the sun above the horizon and not overhead (it would fall on "
                            "their own feet); expected a sun elevation between 0 and 90 deg",
                            source=src, field="marker.occlusion.kind")
    h = np.array([sun[0] / horiz, sun[1] / horiz, 0.0])   # the sun's bearing
    p = np.array([-h[1], h[0], 0.0])                      # across it
    Ra = geo.T_deck_array[:3, :3]
    c_arr = geo.T_deck_array[:3, 3] * np.array([1, 1, 0])
    W, H = geo.array.width_m, geo.array.height_m
    ext = lambda v: abs((Ra.T @ v)[0]) * W / 2 + abs((Ra.T @ v)[1]) * H / 2   # the print's half extent along v
    along = ext(h) + PERSON_GAP_M + o.person_depth_m / 2
    R = np.stack([h, p, np.array([0.0, 0.0, 1.0])], axis=1)
    half = np.array([o.person_depth_m / 2, o.person_width_m / 2, o.person_height_m / 2])
    pts = _print_points(geo.T_deck_array, W, H, 100)
    dirs = np.broadcast_to(sun, pts.shape)

    def centre(side: float) -> np.ndarray:
        return c_arr + along * h + side * p + np.array([0.0, 0.0, -o.person_height_m / 2])

    def share(side: float) -> float:
        return float(Box(centre(side), R, half).hit(pts, dirs).mean())

    most = share(0.0)
    if most < o.fraction:
        length = o.person_height_m * horiz / -sun[2]
        raise DeckmarkError(f"a {o.person_width_m} m wide, {o.person_height_m} m tall person beside the print shades at "
                            f"most {most:.2f} of it (the sun at {math.degrees(math.atan2(-sun[2], horiz)):.1f} deg casts "
                            f"a {length:.2f} m shadow); expected a fraction up to {most:.2f}, a wider person or a "
                            "lower sun", source=src, field="marker.occlusion.fraction")
    lo, hi = 0.0, ext(p) + o.person_width_m / 2      # shading the most .. none
    for _ in range(24):         # to 1e-7 of the print's extent
        mid = (lo + hi) / 2
        lo, hi = (mid, hi) if share(mid) > o.fraction else (lo, mid)
    c = centre((lo + hi) / 2)
    Lx, Ly = spec.deck.size_m
    if np.any(np.abs(c[:2]) > np.array([Lx / 2, Ly / 2])):   # where they stand: on the deck, at its edge at most
        raise DeckmarkError(f"the person casting the shadow would stand at {np.round(c[:2], 3).tolist()} m, off the "
                            f"{Lx} x {Ly} m deck (the sun's bearing puts them beside the print toward it); expected a "
                            "smaller fraction, another sun azimuth or a marker offset", source=src,
                            field="marker.occlusion")
    return c, R, half


def check_occlusion(spec, geo) -> None:
    """Raise the error a chain, fitting or person's shadow that cannot be placed gives (``load_scene``)."""
    marker_occluder(spec, geo)
    person(spec, geo)


def _chord(c: np.ndarray, u: np.ndarray, W: float, H: float) -> float:
    """Length of the line through ``c`` along ``u`` inside the rectangle [-W/2, W/2] x [-H/2, H/2]."""
    ts = []
    for k, half in ((0, W / 2), (1, H / 2)):
        if abs(u[k]) > 1e-12:
            ts += [(half - c[k]) / u[k], (-half - c[k]) / u[k]]
    ts = sorted(ts)
    lo, hi = ts[len(ts) // 2 - 1], ts[len(ts) // 2]
    return float(hi - lo)


def occluded_fraction(geo, rect: Rect, center_m, half_x: float, half_y: float, n: int = 100) -> float:
    """Share of an array-frame rectangle (centre, half sizes, m) that lies under the occluder's footprint."""
    g = (np.arange(n) + 0.5) / n * 2 - 1
    X, Y = np.meshgrid(center_m[0] + g * half_x, center_m[1] + g * half_y)
    pts = transform_points(geo.T_L_array, np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], 1))
    rel = pts - rect.center
    inside = (np.abs(rel @ rect.axis_u) <= rect.half_u) & (np.abs(rel @ rect.axis_v) <= rect.half_v)
    return float(inside.mean())
