"""Water drops on the camera's dome as refracting water, and the lens's aperture that blurs them.

``spray.dome_drop_model: blur`` (the default) paints each drop on the rendered frame as a disk of
blurred radiance (``environment.apply_dome_drops``). ``refract`` puts each drop in the Mitsuba
scene instead, as a closed body of water (``environment.WATER_BSDF``, n = 1.33) sitting on a dome
of ``spray.dome_radius_m`` centred on the lens, and opens the lens (``camera.aperture: auto``
turns the thin lens on), so the drops, a centimetre from the lens, are far out of focus as in a
real camera.

The drop. Geometry draws each drop's pixel and radius (``geometry.scene_geometry``, the world's
seed); here that radius becomes the angular radius the drop's contact circle subtends at the
lens (the smallest of its radial and tangential extents through the lens), so a drop lies
within the pixels the truth's dome mask marks (``environment.dome_drop_mask``; the mask's disk
is an ellipse's outer circle: off-axis a pinhole stretches the drop radially, 10 % at 17
degrees). On the dome the drop's widest circle has radius a = R tan(alpha); the drop is the
spherical cap of contact angle ``spray.dome_drop_contact_angle_deg`` (its sphere's radius
a / sin(theta); past 90 degrees, the sphere's radius is R tan(alpha)) and a flat
base on the plane tangent to the dome (the dome's sag under a 0.3 mm drop on a 1 cm dome is 5 um).
The dome's window itself is not traced: its two faces, parallel and met at normal incidence
by every ray from the lens's centre, cost the same few per cent with or without a drop, and
the exposure absorbs them. So a ray through a drop crosses two water-air interfaces: at normal
incidence it keeps (1 - R)^2 of its light, R = ((n - 1) / (n + 1))^2 = 0.020, 0.960
(``tests/test_render_dome.py``). A ray reflected off the drop leaves past the lens into the
scene behind the camera (no housing is modelled; at most 2 % of that light per interface).

The drops are placed at the camera's pose at the frame's reference instant, in the world: a
camera that moves during the exposure moves past them (for a global shutter the translation
times the exposure over the dome's radius: 0.1 m/s for 1 ms is 0.01 rad, 4 px of the 125-degree
lens's drop shifted within its 58 px defocus blur). A rolling shutter's 14 ms readout would move
it millimetres past them, so ``refract`` refuses one.

The aperture. Diameter f / N: the focal length f = fx x ``camera.sensor_width_m`` / width_px
(2.95 mm for the thesis's 125-degree lens on the AR0135's 4.8 mm), N = ``sensor.f_number`` (the
same number the sensor's radiometry uses; 2.0, an assumed value for an M12 lens). Focused at
``camera.focus_distance_m`` (default infinity). A point at depth z is then a disk of diameter
A fx |1/z - 1/z_focus| pixels: 58 px for a drop at 1 cm, 0.29 px for the deck at 2 m.

Cost. Each interface is a path vertex, so a scene whose depth comes from its content
(``samples.path_depth``) gets two more (:func:`path_depth`); ``bench/speed/dome_speed.py``
measures what a frame costs with each model at the samples its noise target needs.
"""

from __future__ import annotations

import math

import numpy as np

from deckmark.errors import DeckmarkError

from .scene import SceneSpec

DROP_INTERFACES = 2          # path vertices a ray through a drop adds (in, out)
CAP_RINGS, CAP_SEGMENTS = 12, 32


def refracts(spec: SceneSpec) -> bool:
    """Whether the scene's dome drops are traced as water (``spray.dome_drop_model: refract``)."""
    s = spec.spray
    return s is not None and s.dome_drops > 0 and s.dome_drop_model == "refract"


def path_depth(spec: SceneSpec) -> int:
    """``samples.path_depth``, plus the drop's two interfaces where refracting drops are traced and
    the depth comes from the content (a scene's own ``render.max_depth`` stands)."""
    from .samples import path_depth as content_depth

    depth = content_depth(spec)
    if spec.render.max_depth is None and refracts(spec):
        depth += DROP_INTERFACES
    return depth


def uses_thin_lens(spec: SceneSpec) -> bool:
    """Whether the camera has an aperture (``camera.aperture``; ``auto``: where drops refract)."""
    a = spec.camera.aperture
    return a == "thin-lens" or (a == "auto" and refracts(spec))


def focal_length_m(spec: SceneSpec, camera) -> float:
    """The lens's focal length (m): fx (px) x the sensor's active width (m) / the image's width (px)."""
    return camera.fx * spec.camera.sensor_width_m / camera.width_px


def aperture(spec: SceneSpec, camera) -> tuple[float, float]:
    """(aperture radius (m), focus distance (m, ``inf`` for infinity)) of the scene's lens; (0, inf)
    for a pinhole."""
    if not uses_thin_lens(spec):
        return 0.0, math.inf
    diameter = focal_length_m(spec, camera) / spec.sensor.f_number
    focus = spec.camera.focus_distance_m
    return diameter / 2.0, (math.inf if focus is None else float(focus))


def blur_diameter_px(spec: SceneSpec, camera, depth_m: float) -> float:
    """The thin lens's blur circle (px) of a point at ``depth_m`` along the axis: A fx |1/z - 1/z_focus|."""
    radius, focus = aperture(spec, camera)
    return 2.0 * radius * camera.fx * abs(1.0 / depth_m - (0.0 if math.isinf(focus) else 1.0 / focus))


def _unit_directions(camera, u: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    from .camera_sensor import undistort_pixels

    x, y, ok = undistort_pixels(camera, u, v)
    d = np.stack([x, y, np.ones_like(x)], axis=-1)
    return d / np.linalg.norm(d, axis=-1, keepdims=True), ok


def drop_caps(spec: SceneSpec, camera, drops: np.ndarray) -> list[tuple[np.ndarray, float, float]]:
    """Each imaged drop as (axis (3,), contact radius a (m), cap sphere radius (m)), camera frame.

    Parameters
    ----------
    drops : (N, 3) of (u_px, v_px, radius_px), as ``geometry.scene_geometry`` draws them
    """
    if len(drops) == 0:
        return []
    u, v, r = drops[:, 0], drops[:, 1], drops[:, 2]
    axis, ok = _unit_directions(camera, u, v)
    # the angle r px subtends toward, away from and across the principal point: the smallest, so
    # that the drop's outline (an ellipse through the lens) lies inside the disk the mask marks
    ru = np.stack([u - camera.cx, v - camera.cy], axis=1)
    norm = np.linalg.norm(ru, axis=1)
    ru = np.where(norm[:, None] > 1e-9, ru / np.maximum(norm, 1e-9)[:, None], np.array([1.0, 0.0]))
    alpha = np.full(len(drops), np.inf)
    for step in (-ru, ru, np.stack([-ru[:, 1], ru[:, 0]], 1)):
        edge = np.stack([u, v], 1) + step * r[:, None]
        d_edge, ok_edge = _unit_directions(camera, edge[:, 0], edge[:, 1])
        angle = np.arccos(np.clip(np.sum(axis * d_edge, 1), -1, 1))
        alpha = np.where(ok_edge, np.minimum(alpha, angle), alpha)   # an edge past the fold: the others
    R = spec.spray.dome_radius_m
    theta = math.radians(spec.spray.dome_drop_contact_angle_deg)
    out = []
    for i in np.flatnonzero(ok & np.isfinite(alpha)):   # a drop whose centre the lens does not image casts no ray
        footprint = R * math.tan(float(alpha[i]))
        # the drop's widest circle: its contact circle, or past 90 degrees its sphere's equator
        a = footprint if theta <= math.pi / 2 else footprint * math.sin(theta)
        out.append((axis[i], a, a / math.sin(theta)))
    return out


def _basis(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    helper = np.array([1.0, 0.0, 0.0]) if abs(w[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e1 = np.cross(w, helper)
    e1 /= np.linalg.norm(e1)
    return e1, np.cross(w, e1)


def cap_mesh(axis: np.ndarray, a: float, rho: float, dome_radius_m: float, contact_angle_rad: float):
    """Vertices, outward normals and faces (counter-clockwise seen from outside) of one closed drop.

    The cap: the sphere of radius ``rho`` centred on the axis, at polar angles 0..theta from
    the axis, meeting the base plane (at ``dome_radius_m`` along the axis, facing the lens) in the
    circle of radius ``a``. Smooth normals on the cap, the base flat.
    """
    w = np.asarray(axis, float)
    e1, e2 = _basis(w)
    base = dome_radius_m * w
    centre = base - w * rho * math.cos(contact_angle_rad)
    phi = 2 * math.pi * np.arange(CAP_SEGMENTS) / CAP_SEGMENTS
    ring = np.cos(phi)[:, None] * e1 + np.sin(phi)[:, None] * e2           # (S, 3)
    betas = contact_angle_rad * np.arange(1, CAP_RINGS + 1) / CAP_RINGS
    normals = [w[None]] + [math.cos(b) * w + math.sin(b) * ring for b in betas]
    cap_n = np.concatenate(normals)                                       # apex, then rings
    cap_v = centre + rho * cap_n
    S = CAP_SEGMENTS
    faces = [[0, 1 + (j + 1) % S, 1 + j] for j in range(S)]                # apex fan (outward winding)
    for k in range(CAP_RINGS - 1):
        r0, r1 = 1 + k * S, 1 + (k + 1) * S
        for j in range(S):
            jn = (j + 1) % S
            faces += [[r0 + j, r0 + jn, r1 + j], [r0 + jn, r1 + jn, r1 + j]]
    # the base: its own vertices (normal toward the lens), the rim at the cap's last ring
    nb = len(cap_v)
    base_v = np.concatenate([base[None], base + a * ring])
    base_n = np.broadcast_to(-w, base_v.shape)
    faces += [[nb, nb + 1 + j, nb + 1 + (j + 1) % S] for j in range(S)]
    verts = np.concatenate([cap_v, base_v])
    norms = np.concatenate([cap_n, base_n])
    faces = np.asarray(faces, np.int64)
    # wind every face so its geometric normal agrees with the outward normal of its vertices
    tri = verts[faces]
    gn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    flip = np.sum(gn * norms[faces].mean(axis=1), axis=1) < 0
    faces[flip] = faces[flip][:, ::-1]
    return verts, norms, faces


def check(spec: SceneSpec) -> None:
    """DeckmarkError where refracting drops cannot be traced as the scene asks."""
    if refracts(spec) and spec.sensor.shutter == "rolling":
        raise DeckmarkError("refracting dome drops are placed at the camera's pose at the frame's reference "
                            "instant; a rolling shutter's readout moves the camera millimetres past them; "
                            "expected 'blur' with sensor.shutter: rolling",
                            source=spec.source, field="spray.dome_drop_model")


def dome_shapes(spec: SceneSpec, geo, *, exterior=None) -> dict:
    """The scene dictionary's entry for the refracting drops (one merged mesh), or {}."""
    if not refracts(spec):
        return {}
    from .environment import water_mesh

    check(spec)
    theta = math.radians(spec.spray.dome_drop_contact_angle_deg)
    pieces = [cap_mesh(axis, a, rho, spec.spray.dome_radius_m, theta)
              for axis, a, rho in drop_caps(spec, geo.camera, geo.dome_drops)]
    if not pieces:
        return {}
    R, t = geo.T_L_cam[:3, :3], geo.T_L_cam[:3, 3]
    verts, norms, faces, offset = [], [], [], 0
    for v, n, f in pieces:
        verts.append(v @ R.T + t)
        norms.append(n @ R.T)
        faces.append(f + offset)
        offset += len(v)
    verts, norms, faces = np.concatenate(verts), np.concatenate(norms), np.concatenate(faces)
    return {"dome_drops": water_mesh("dome_drops", verts, norms, faces, exterior=exterior)}


def after_render(radiance: np.ndarray, spec: SceneSpec, geo) -> np.ndarray:
    """The rendered radiance with the dome's drops: painted on for ``blur``; as rendered for ``refract``."""
    if refracts(spec):
        return radiance
    from .environment import apply_dome_drops

    return apply_dome_drops(radiance, geo.dome_drops)
