"""The sea around the deck as water: a dielectric surface whose waves and roughness make sun glint.

- The interface is water (n = 1.33) over a Lambertian water body of ``deck.sea_reflectance``
  (Mitsuba's ``roughplastic``: Fresnel reflection off the surface, the body's upwelling light
  through it), so the sky's reflection brightens toward the horizon as Fresnel's law says and
  the sun makes a glint patch.
- Wave slopes the renderer resolves come from the same spectrum as the deck's motion
  (``seastate.wave_spectrum``: Pierson-Moskowitz or JONSWAP at the motion's peak frequency and
  significant amplitude, cos^2 spreading about the wave direction), drawn as a periodic normal
  map tiled over the sea plane and advanced to ``motion.time_s`` by deep-water dispersion
  (omega^2 = g k). It is its own realisation of that spectrum, not the deck motion's.
- Slopes smaller than the map's texels are the microfacet roughness: Cox & Munk's (1954)
  clean-surface total mean-square slope sigma^2 = 0.003 + 5.12e-3 U (U: wind speed at 12.5 m,
  m/s), less what the map resolves, as a Beckmann distribution (whose total mean-square slope
  is alpha^2). Wind defaults to the middle of the WMO sea state's wind range (Table 5.1).
- :func:`glint_truth` predicts the glint for the ground truth: where the mirror image of the
  sun off the mean sea plane projects, and the share of the image where Cox & Munk's mean glint
  radiance E_sun rho(omega) p(z_x, z_y) / (4 cos(theta_v) cos^4(beta)) outshines the sunlit deck.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from .seastate import WMO_SEA_STATES, froude_scale, sea_state_code, thesis_condition, wave_spectrum

G = 9.81                       # m/s^2
WATER_IOR = 1.33
AIR_IOR = 1.000277
DEFAULT_WIND_MPS = 5.0         # a gentle breeze (Beaufort 3) where no sea state says otherwise
CM_CALM_MSS = 0.003            # Cox & Munk 1954, clean surface: sigma^2 = 0.003 + 5.12e-3 U
CM_WIND_MSS = 5.12e-3          # per m/s
MAP_PX = 256                   # texels along a side of the periodic normal map
TILE_PEAK_WAVELENGTHS = 4.0    # the map's side, in the spectrum's peak wavelengths


def cox_munk_mss(wind_mps: float) -> float:
    """Total mean-square slope of a clean sea surface at a wind speed (m/s), Cox & Munk (1954)."""
    return CM_CALM_MSS + CM_WIND_MSS * max(float(wind_mps), 0.0)


def wind_speed_mps(spec, sea_state: int) -> float:
    """The wind over the sea (m/s): ``sea.wind_speed_mps``, else the middle of the WMO code's range."""
    if spec.sea.wind_speed_mps is not None:
        return float(spec.sea.wind_speed_mps)
    if sea_state in WMO_SEA_STATES:
        lo, hi = WMO_SEA_STATES[sea_state]["wind_mps"]
        return 0.5 * (lo + hi)
    return DEFAULT_WIND_MPS


def scene_sea_state(spec) -> int:
    """The scene's WMO sea state code: ``motion.sea_state``, its wave's at full scale, or -1 (none)."""
    m = spec.motion
    if m.sea_state is not None:
        return int(m.sea_state)
    if m.wave is not None:
        return sea_state_code(froude_scale(m.wave.amplitude_m, m.wave.frequency_hz)[0])
    return -1


def wave_field(wave: dict | None, direction_deg: float, time_s: float, seed: int):
    """A periodic tile of wave slopes from the motion's spectrum.

    Parameters
    ----------
    wave : dict or None
        ``kind``, ``amplitude_m`` (regular: amplitude; irregular: significant amplitude
        2 sqrt(m0)), ``frequency_hz`` (peak), ``spectrum``, ``peak_enhancement``; None: no waves.
    direction_deg : float
        Where the waves travel toward, level frame (bow = 0, starboard = 90), degrees.

    Returns
    -------
    (slopes (MAP_PX, MAP_PX, 2) d(eta)/du, d(eta)/dv on the sea rectangle's axes (u = bow,
    v = port), tile side in metres), or None without waves.
    """
    if wave is None or wave["amplitude_m"] <= 0:
        return None
    return _wave_field(tuple(sorted(wave.items())), float(direction_deg), float(time_s), int(seed))


@lru_cache(maxsize=4)
def _wave_field(wave_items: tuple, direction_deg: float, time_s: float, seed: int):
    w = dict(wave_items)
    fp, amp = float(w["frequency_hz"]), float(w["amplitude_m"])
    kp = (2 * math.pi * fp) ** 2 / G
    # the rectangle's v axis is the level frame's -y (port): angles on it are mirrored
    theta0 = -math.radians(direction_deg)
    side = TILE_PEAK_WAVELENGTHS * 2 * math.pi / kp
    if w["kind"] == "regular":
        # a tile that holds whole wavelengths along the nearest direction with whole periods on
        # both axes (within 3.6 degrees of the wave's), so the one wave has its own wavenumber
        mn = np.round(2 * TILE_PEAK_WAVELENGTHS * np.array([math.cos(theta0), math.sin(theta0)])).astype(int)
        side = 2 * math.pi * float(np.hypot(*mn)) / kp
    n = MAP_PX
    k1 = 2 * math.pi * np.fft.fftfreq(n, d=side / n)
    KU, KV = np.meshgrid(k1, k1)              # [row = v, column = u]
    k = np.hypot(KU, KV)
    rng = np.random.default_rng([seed, 10])
    if w["kind"] == "regular":
        a = np.zeros(k.shape, complex)
        a[mn[1] % n, mn[0] % n] = amp * np.exp(1j * rng.uniform(0, 2 * math.pi))
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            f = np.sqrt(G * k) / (2 * math.pi)
            # S(f) df -> S(k) dk_u dk_v: df/dk = f / (2 k), and d^2k = k dk dtheta
            s_k = np.where(k > 0, wave_spectrum(np.maximum(f, 1e-9), fp, w.get("spectrum", "pierson-moskowitz"),
                                                w.get("peak_enhancement", 3.3)) * f / (2 * k) / k, 0.0)
        theta = np.arctan2(KV, KU)
        # cos^2 spreading over the half plane the waves run toward
        spread = np.where(np.cos(theta - theta0) > 0, np.cos(theta - theta0) ** 2, 0.0) * 2 / math.pi
        energy = np.nan_to_num(s_k * spread)
        energy *= (amp / 2) ** 2 / energy.sum()          # m0 = (A / 2)^2, A = 2 sqrt(m0)
        # eta = Re(sum a e^{i (k.x - omega t)}) has <eta^2> = sum |a|^2 / 2 = m0
        a = np.sqrt(2 * energy) * np.exp(1j * rng.uniform(0, 2 * math.pi, k.shape))
    a = a * np.exp(-1j * np.sqrt(G * k) * time_s) * (n * n)   # ifft2 divides by n^2
    su = np.real(np.fft.ifft2(1j * KU * a))
    sv = np.real(np.fft.ifft2(1j * KV * a))
    return np.stack([su, sv], axis=-1).astype(np.float32), side


def normal_map(slopes: np.ndarray) -> np.ndarray:
    """(H, W, 3) float32 normal map in [0, 1] (Mitsuba's ``normalmap``: n = 2 rgb - 1, tangent frame)."""
    nrm = np.concatenate([-slopes, np.ones(slopes.shape[:2] + (1,), np.float32)], axis=-1)
    nrm /= np.linalg.norm(nrm, axis=-1, keepdims=True)
    return (0.5 * nrm + 0.5).astype(np.float32)


def resolved_mss(slopes: np.ndarray | None) -> float:
    """Total mean-square slope the normal map draws (0 without one)."""
    return 0.0 if slopes is None else float(np.mean(np.sum(slopes.astype(np.float64) ** 2, axis=-1)))


def surface_alpha(wind_mps: float, slopes: np.ndarray | None) -> float:
    """Beckmann alpha of the sub-texel slopes: Cox-Munk's total less the resolved, at least the calm value."""
    return math.sqrt(max(cox_munk_mss(wind_mps) - resolved_mss(slopes), CM_CALM_MSS))


def scene_wave(spec) -> tuple[dict | None, float]:
    """The waves of the scene's motion (``motion.wave``, or the thesis's row for ``motion.sea_state``)
    as :func:`wave_field` takes them, and the direction they travel toward (degrees)."""
    m = spec.motion
    if m.wave is not None:
        w = m.wave
        return ({"kind": w.kind, "amplitude_m": w.amplitude_m, "frequency_hz": w.frequency_hz,
                 "spectrum": w.spectrum, "peak_enhancement": w.peak_enhancement}, w.direction_deg)
    if m.sea_state is not None:
        cond = thesis_condition(m.sea_state)
        if cond.kind != "none":
            return ({"kind": cond.kind, "amplitude_m": cond.amplitude_m, "frequency_hz": cond.frequency_hz,
                     "spectrum": "pierson-moskowitz", "peak_enhancement": 3.3}, cond.direction_deg or 0.0)
    return None, 0.0


def sea_state_description(spec) -> dict:
    """The sea surface's parameters for the scene and the truth: wind, slopes, roughness, map."""
    m = spec.motion
    wave, direction = scene_wave(spec)
    field = wave_field(wave, direction, m.time_s, spec.world_rng_seed) if spec.sea.waves else None
    slopes, side = (field if field is not None else (None, 0.0))
    wind = wind_speed_mps(spec, scene_sea_state(spec))
    return {"surface": spec.sea.surface, "wind_speed_mps": wind, "cox_munk_mss": cox_munk_mss(wind),
            "resolved_mss": resolved_mss(slopes), "alpha": surface_alpha(wind, slopes),
            "tile_m": side, "slopes": slopes, "wave_direction_deg": direction}


def sea_tiles(sea: dict, sea_half_m: float) -> int:
    """How many tiles of the wave map cross the sea rectangle's side: whole tiles, so the map's
    period is the tile's side exactly (1 where the sea has no map)."""
    return max(1, round(2 * sea_half_m / sea["tile_m"])) if sea["slopes"] is not None else 1


def sea_bsdf(spec, sea: dict, sea_half_m: float, *, tiles_in_uv: bool = False) -> dict:
    """The water surface's BSDF: rough Fresnel interface over the water body, normal-mapped with the waves.

    ``tiles_in_uv``: the shape's own texture coordinates already run over :func:`sea_tiles` tiles
    (``build``'s sea mesh), so the map is not scaled here. Mitsuba writes a texture's ``to_uv``
    into the kernel as a constant, and the tiling differs with the wave spectrum: scaled here,
    each spectrum built a kernel of its own."""
    import mitsuba as mi

    base = {"type": "roughplastic", "distribution": "beckmann", "alpha": sea["alpha"], "int_ior": WATER_IOR,
            "ext_ior": AIR_IOR, "diffuse_reflectance": {"type": "uniform", "value": spec.deck.sea_reflectance}}
    if sea["slopes"] is None:
        return base
    repeats = 1 if tiles_in_uv else sea_tiles(sea, sea_half_m)
    tex = {"type": "bitmap", "bitmap": mi.Bitmap(normal_map(sea["slopes"])), "raw": True, "wrap_mode": "repeat",
           "to_uv": mi.ScalarTransform4f().scale([repeats, repeats, 1.0])}
    return {"type": "normalmap", "normalmap": tex, "bsdf": base}


def fresnel_dielectric(cos_i: np.ndarray, n: float = WATER_IOR / AIR_IOR) -> np.ndarray:
    """Unpolarised Fresnel reflectance of light from air onto water at incidence cosine ``cos_i``."""
    c = np.clip(np.asarray(cos_i, float), 0.0, 1.0)
    s2 = 1.0 - c ** 2
    ct = np.sqrt(np.maximum(1.0 - s2 / n ** 2, 0.0))
    rs = (c - n * ct) / (c + n * ct)
    rp = (n * c - ct) / (n * c + ct)
    return 0.5 * (rs ** 2 + rp ** 2)


def specular_point_L(cam_o: np.ndarray, sun_dir_L: np.ndarray, sea_z: float) -> np.ndarray:
    """Where the sun's mirror image off the mean sea plane (z = ``sea_z``, level frame) is seen from ``cam_o``."""
    # the reflected sun lies along the sun's direction with its vertical part flipped (down)
    d = np.array([sun_dir_L[0], sun_dir_L[1], -sun_dir_L[2]])
    t = (sea_z - cam_o[2]) / d[2]
    return cam_o + t * d


def glint_radiance(view_dirs_L: np.ndarray, sun_dir_L: np.ndarray, E_sun: float, mss: float) -> np.ndarray:
    """Cox & Munk's mean sun-glint radiance (W/m^2/sr) seen along unit view rays that meet the sea.

    ``view_dirs_L`` (N, 3) point from the camera down to the sea (z > 0); the facet normal that
    mirrors the sun into each is the half vector; its tilt beta has the Gaussian slope density
    p = exp(-tan^2 beta / sigma^2) / (pi sigma^2) of total mean-square slope ``mss``.
    """
    v = -np.asarray(view_dirs_L, float)                       # toward the camera
    h = v + sun_dir_L[None, :]
    h /= np.linalg.norm(h, axis=1, keepdims=True)
    up = np.array([0.0, 0.0, -1.0])
    cos_b = np.clip(h @ up, 1e-6, 1.0)
    cos_v = np.clip(v @ up, 1e-6, 1.0)
    tan2 = (1.0 - cos_b ** 2) / cos_b ** 2
    p = np.exp(-tan2 / mss) / (math.pi * mss)
    rho = fresnel_dielectric(np.clip(h @ sun_dir_L, 0.0, 1.0))
    return E_sun * rho * p / (4.0 * cos_v * cos_b ** 4)


def glint_truth(spec, geo, sea: dict, beam_w_m2: float, step_px: int = 4) -> dict:
    """The glint the frame should hold, from the mean sea plane and Cox-Munk statistics.

    Returns
    -------
    dict
        ``specular_px`` (the sun's mirror image off the mean sea plane, pixels, or None if it
        is behind the camera), ``specular_in_image`` (in the image and not behind the deck),
        ``fraction`` (share of the image's pixels, sampled every ``step_px``, whose sea, not
        hidden by the deck, has a mean glint radiance above the sunlit deck paint's,
        E_sun sin(elevation) deck.reflectance / pi), and the surface's wind, slopes and alpha.
    """
    from deckmark.frames import invert_T, transform_points

    cam = geo.camera
    out = {"surface": sea["surface"], "wind_speed_mps": sea["wind_speed_mps"], "cox_munk_mss": sea["cox_munk_mss"],
           "resolved_mss": sea["resolved_mss"], "alpha": sea["alpha"], "specular_px": None,
           "specular_in_image": False, "fraction": 0.0}
    sea_z = spec.deck.freeboard_m
    cam_o = geo.T_L_cam[:3, 3]
    sun = geo.sun_dir_L
    if sun[2] >= 0 or beam_w_m2 <= 0:
        return out
    T_cam_L = invert_T(geo.T_L_cam)
    sp = specular_point_L(cam_o, sun, sea_z)
    pc = transform_points(T_cam_L, sp[None])
    if pc[0, 2] > 0:
        uv = cam.project(pc)[0]
        if np.all(np.isfinite(uv)):
            out["specular_px"] = [float(uv[0]), float(uv[1])]
            r = math.hypot(pc[0, 0] / pc[0, 2], pc[0, 1] / pc[0, 2])
            out["specular_in_image"] = bool(cam.in_image(uv[None])[0] and r < cam.fold_radius
                                            and not _behind_deck(spec, geo, cam_o, (sp - cam_o)[None])[0])
    vv, uu = np.mgrid[step_px // 2:cam.height_px:step_px, step_px // 2:cam.width_px:step_px]
    n = cam.undistort_pixels(np.stack([uu.ravel(), vv.ravel()], 1).astype(float))
    r = np.hypot(n[:, 0], n[:, 1])
    d = np.c_[n, np.ones(len(n))] @ geo.T_L_cam[:3, :3].T
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    down = (d[:, 2] > 1e-6) & (r < cam.fold_radius)
    hidden = _behind_deck(spec, geo, cam_o, d)
    sea_px = down & ~hidden
    if not sea_px.any():
        return out
    # the whole surface's slopes: the map's and the microfacets' (Cox-Munk's unless the resolved
    # waves alone are steeper)
    L = glint_radiance(d[sea_px], sun, beam_w_m2, sea["resolved_mss"] + sea["alpha"] ** 2)
    paint = beam_w_m2 * (-sun[2]) * spec.deck.reflectance / math.pi
    out["fraction"] = float(np.sum(L > paint) / len(d))
    return out


def _behind_deck(spec, geo, origin: np.ndarray, dirs: np.ndarray) -> np.ndarray:
    """Rays (N, 3) from ``origin`` that meet the deck's top before the sea."""
    from deckmark.frames import invert_T

    T = invert_T(geo.T_L_deck)
    o = T[:3, :3] @ origin + T[:3, 3]
    dd = dirs @ T[:3, :3].T
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -o[2] / dd[:, 2]
    p = o[None, :] + dd * np.where(t > 0, t, 0.0)[:, None]
    Lx, Ly = spec.deck.size_m
    return (t > 0) & (np.abs(p[:, 0]) <= Lx / 2) & (np.abs(p[:, 1]) <= Ly / 2)
