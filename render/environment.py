"""Sun, sky, cast shadow, spray, haze and wet surfaces as Mitsuba scene pieces, and the
sky-view factor the shadow physics check needs.

- Sun: a ``directional`` emitter (irradiance normal to the beam); sky: an ``envmap`` of a clear
  (Perez) or overcast (CIE) sky, or a uniform ``constant`` emitter, giving
  ``sky_irradiance_w_m2`` on a horizontal plane (``sky.py``). The sea hides the lower half.
- Cast shadow: an opaque rectangle parallel to the deck (``geometry._occluder``).
- Spray: every droplet is a small icosphere of water (dielectric, n = 1.33), all merged in
  one mesh (instancing is very slow on the LLVM variants).
- Dome drops: water on the camera's dome is far out of focus: each drop is a disk in the image
  where the radiance is replaced by a strongly blurred copy (a 2-D model, applied to radiance
  before the sensor).
- Haze: a homogeneous medium with extinction sigma_t = 3.912 / visibility (Koschmieder's law at
  2 % contrast), filling a box from the sea up to ``layer_height_m``; the camera, the outside of
  every surface and the drops share it, so rays stay in it after a bounce (``volpath``).
- Wet deck or gloss laminate: ``roughplastic``, a smooth-to-rough dielectric layer over the
  diffuse paint or print.
"""

from __future__ import annotations

import math

import numpy as np

from .sky import sky_emitter

WATER_BSDF = {"type": "dielectric", "int_ior": 1.33, "ext_ior": 1.000277}
# what a drop passes at normal incidence: two water-air interfaces, (1 - R)^2 with
# R = ((n - 1) / (n + 1))^2 = 0.020 (Fresnel), 0.960; dome.py's traced caps give the same
DROP_TRANSMITTANCE = (1.0 - ((WATER_BSDF["int_ior"] - WATER_BSDF["ext_ior"])
                             / (WATER_BSDF["int_ior"] + WATER_BSDF["ext_ior"])) ** 2) ** 2
KOSCHMIEDER = -math.log(0.02)   # 3.912: visibility is where contrast falls to 2 %
SUN_SAMPLING_WEIGHT = 1e4       # the sun's share of emitter samples against the sky's 1 (see ``emitters``)


def sun_direction_L(spec) -> np.ndarray:
    """Unit vector toward the sun in the level frame (x bow, y starboard, z down).

    From ``sun.elevation_deg`` (apparent, degrees above the horizon) and ``sun.azimuth_deg``
    (degrees, bow = 0, starboard = 90): given, or computed by ``SunSpec`` from ``time_utc``,
    the place and ``ship_heading_deg`` (``solar.py``); the same numbers give the same vector.
    """
    e, a = math.radians(spec.sun.elevation_deg), math.radians(spec.sun.azimuth_deg)
    return np.array([math.cos(e) * math.cos(a), math.cos(e) * math.sin(a), -math.sin(e)])


def sigma_t_per_m(visibility_m: float) -> float:
    """Extinction coefficient (1/m) of haze with a given meteorological visibility (m)."""
    return KOSCHMIEDER / visibility_m


def sun_beam_transmittance(spec) -> float:
    """Fraction of the sun's beam left after crossing the haze layer above the deck."""
    if spec.haze is None:
        return 1.0
    return math.exp(-sigma_t_per_m(spec.haze.visibility_m) * spec.haze.layer_height_m
                    / math.sin(math.radians(spec.sun.elevation_deg)))


def emitters(spec, sun_dir_L: np.ndarray) -> dict:
    """Sun and sky. The path tracer picks one emitter per bounce; picking the sun or the sky at
    random would add a sun-or-nothing Bernoulli noise of about the sun's whole contribution per
    sample. So the sun takes nearly all the emitter samples, and the sky is found by BSDF
    sampling (cosine-weighted, which is exact for a uniform sky over an unoccluded diffuse surface,
    and smooth for the others)."""
    out = {"sky": sky_emitter(spec, sun_dir_L)}
    beam = spec.sun.irradiance_w_m2
    if spec.haze is not None and spec.haze.model == "koschmieder":
        beam *= sun_beam_transmittance(spec)   # the volume model attenuates it by tracing
    if beam > 0:
        out["sun"] = {"type": "directional", "direction": [float(v) for v in -sun_dir_L],
                      "irradiance": {"type": "uniform", "value": beam},
                      "sampling_weight": SUN_SAMPLING_WEIGHT}
    return out


def surface_bsdf(reflectance, *, wet=None, gloss_roughness: float | None = None) -> dict:
    """Diffuse paint/print, optionally under a water film (``wet``) or a gloss laminate."""
    base = reflectance if isinstance(reflectance, dict) else {"type": "uniform", "value": float(reflectance)}
    if wet is not None and wet.enabled:
        return {"type": "roughplastic", "distribution": "ggx", "alpha": wet.roughness, "int_ior": wet.ior,
                "ext_ior": 1.000277, "diffuse_reflectance": base, "nonlinear": True}
    if gloss_roughness is not None:
        return {"type": "roughplastic", "distribution": "ggx", "alpha": gloss_roughness, "int_ior": 1.5,
                "diffuse_reflectance": base, "nonlinear": True}
    return {"type": "diffuse", "reflectance": base}


def _icosphere(subdivisions: int = 1) -> tuple[np.ndarray, np.ndarray]:
    t = (1.0 + 5 ** 0.5) / 2.0
    v = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
                  [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], float)
    f = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
                  [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
                  [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]], np.int64)
    verts = list(v / np.linalg.norm(v, axis=1, keepdims=True))
    for _ in range(subdivisions):
        cache: dict = {}
        faces = []

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]
        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            faces += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        f = np.array(faces, np.int64)
    return np.array(verts), f


def water_mesh(name: str, verts: np.ndarray, normals: np.ndarray, faces: np.ndarray, *, exterior=None):
    """A Mitsuba mesh of water (``WATER_BSDF``) from (n, 3) vertices (m), unit normals and faces."""
    import mitsuba as mi

    props = mi.Properties()
    props["bsdf"] = mi.load_dict(WATER_BSDF)
    if exterior is not None:
        props["exterior"] = exterior
    mesh = mi.Mesh(name, vertex_count=len(verts), face_count=len(faces), props=props,
                   has_vertex_normals=True, has_vertex_texcoords=False)
    params = mi.traverse(mesh)
    # the buffers' own types: mi.Float on the JIT variants, dr.scalar.ArrayXf on scalar ones
    F, U = type(params["vertex_positions"]), type(params["faces"])
    params["vertex_positions"] = F(np.asarray(verts, np.float32).ravel())
    params["vertex_normals"] = F(np.asarray(normals, np.float32).ravel())
    params["faces"] = U(np.asarray(faces, np.uint32).ravel())
    params.update()
    return mesh


def spray_mesh(centers: np.ndarray, radii: np.ndarray, *, exterior=None):
    """One Mitsuba mesh of all droplets (icospheres with smooth normals), or None for no drops."""
    if len(centers) == 0:
        return None
    v0, f0 = _icosphere(1)
    n_drops, nv = len(centers), len(v0)
    verts = (v0[None, :, :] * radii[:, None, None] + centers[:, None, :]).reshape(-1, 3)
    normals = np.broadcast_to(v0[None], (n_drops, nv, 3)).reshape(-1, 3)
    faces = (f0[None, :, :] + (np.arange(n_drops) * nv)[:, None, None]).reshape(-1, 3)
    return water_mesh("spray", verts, normals, faces, exterior=exterior)


def spray_instances(centers: np.ndarray, radii: np.ndarray, *, exterior=None) -> dict:
    """The droplets as instances of one unit icosphere (a ``shapegroup`` and an ``instance`` per
    drop): the same surfaces as :func:`spray_mesh`, one small mesh in the scene's acceleration
    structure instead of every drop's triangles. Returns scene-dictionary entries ({} for no drops)."""
    import mitsuba as mi

    if len(centers) == 0:
        return {}
    unit = spray_mesh(np.zeros((1, 3)), np.ones(1), exterior=exterior)
    out: dict = {"spray_drop": {"type": "shapegroup", "drop": unit}}   # referred to by its id
    for i, (c, r) in enumerate(zip(np.asarray(centers, float), np.asarray(radii, float))):
        T = np.diag([r, r, r, 1.0])
        T[:3, 3] = c
        out[f"spray{i}"] = {"type": "instance", "shapegroup": {"type": "ref", "id": "spray_drop"},
                            "to_world": mi.ScalarTransform4f(T)}
    return out


def haze_medium(haze) -> dict:
    sigma_t = sigma_t_per_m(haze.visibility_m)
    return {"type": "homogeneous", "sigma_t": {"type": "uniform", "value": sigma_t},
            "albedo": {"type": "uniform", "value": haze.albedo}, "scale": 1.0,
            "phase": {"type": "hg", "g": haze.phase_g}}


def henyey_greenstein(cos_theta: np.ndarray, g: float) -> np.ndarray:
    """Henyey-Greenstein phase function (1/sr) of the scattering angle's cosine."""
    return (1 - g * g) / (4 * math.pi * (1 + g * g - 2 * g * cos_theta) ** 1.5)


def koschmieder_haze(radiance: np.ndarray, distance_m: np.ndarray, view_dirs_L: np.ndarray, spec,
                     sun_dir_L: np.ndarray) -> np.ndarray:
    """Haze by Koschmieder's law on a rendered image.

    Parameters
    ----------
    radiance : (H, W)
        Haze-free radiance (with the sun's beam already dimmed by the layer above the deck).
    distance_m : (H, W)
        Mean distance along each pixel's rays to the first surface; 0 where rays hit nothing.
    view_dirs_L : (H, W, 3)
        Unit ray direction of each pixel (level frame).

    Returns
    -------
    (H, W) radiance: L0 T + L_air (1 - T), T = exp(-sigma_t d) (T = 0 toward the sky). The
    airlight is single scattering of the (dimmed) sun through the Henyey-Greenstein phase
    function and of the uniform sky (isotropic part), times the albedo. Pixels that saw nothing
    at all (outside the lens's image circle: no radiance, no distance) stay 0.
    """
    h = spec.haze
    sigma = sigma_t_per_m(h.visibility_m)
    T = np.where(distance_m > 0, np.exp(-sigma * distance_m), 0.0)
    mu = view_dirs_L @ sun_dir_L
    E_sun = spec.sun.irradiance_w_m2 * sun_beam_transmittance(spec)
    # sky: radiance E_sky / pi over the upper hemisphere (2 pi sr) scattered isotropically on average
    L_air = h.albedo * (E_sun * henyey_greenstein(mu, h.phase_g) + spec.sun.sky_irradiance_w_m2 / (2 * math.pi))
    out = radiance * T + L_air * (1 - T)
    dark = (radiance <= 0) & (distance_m <= 0)
    return np.where(dark, 0.0, out).astype(np.float32)


def haze_box_half_extent(spec) -> float:
    """Horizontal half size of the haze box: wide enough that the sky seen sideways is all airlight."""
    return max(3.0 * spec.haze.visibility_m, 4.0 * spec.pose.range_m, 50.0)


def apply_dome_drops(radiance: np.ndarray, drops: np.ndarray) -> np.ndarray:
    """Water drops on the dome: disks of strongly defocused (blurred) radiance, soft-edged.

    Parameters
    ----------
    radiance : (H, W) float
    drops : (N, 3) of (u_px, v_px, radius_px)
    """
    if len(drops) == 0:
        return radiance
    import cv2

    out = radiance.astype(np.float32).copy()
    H, W = out.shape
    vv, uu = np.mgrid[0:H, 0:W].astype(np.float32)
    for u, v, r in drops:
        sigma = max(r, 1.0)
        blurred = cv2.GaussianBlur(out, (0, 0), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REFLECT)
        d = np.hypot(uu - u, vv - v)
        alpha = np.clip((r - d) / max(0.15 * r, 0.5) + 0.5, 0.0, 1.0)
        out = out * (1 - alpha) + DROP_TRANSMITTANCE * blurred * alpha
    return out


def dome_drop_mask(shape: tuple[int, int], drops: np.ndarray) -> np.ndarray:
    """Boolean (H, W): pixels inside any dome drop."""
    H, W = shape
    mask = np.zeros((H, W), bool)
    if len(drops) == 0:
        return mask
    vv, uu = np.mgrid[0:H, 0:W]
    for u, v, r in drops:
        mask |= np.hypot(uu - u, vv - v) <= r
    return mask


def parallel_rect_view_factor(height_m: float, x0: float, x1: float, y0: float, y1: float, n: int = 400) -> float:
    """View factor from a small horizontal surface element at the origin to a parallel rectangle.

    The rectangle [x0, x1] x [y0, y1] lies at ``height_m`` above the element, facing it. This is
    the fraction of a uniform sky's irradiance the rectangle blocks. Midpoint-rule integral of
    cos(theta)^2 / (pi r^2) = h^2 / (pi (x^2 + y^2 + h^2)^2) over the rectangle.
    """
    xs = x0 + (np.arange(n) + 0.5) * (x1 - x0) / n
    ys = y0 + (np.arange(n) + 0.5) * (y1 - y0) / n
    X, Y = np.meshgrid(xs, ys)
    h2 = height_m ** 2
    return float(np.sum(h2 / (math.pi * (X ** 2 + Y ** 2 + h2) ** 2)) * (x1 - x0) * (y1 - y0) / n ** 2)
