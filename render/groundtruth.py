"""Exact ground truth of a frame, from the same geometry the renderer draws.

Corners are projected through ``CameraModel.project`` (the distortion the sensor plugin
inverts). With a rolling shutter or motion, each corner is projected with the camera's pose at
the middle of the exposure of the row it lands on (found by fixed-point iteration), which is
where the centre of its blurred image lies. A corner beyond the lens's fold
(``CameraModel.fold_radius``) is not in the image, whatever ``project`` says.
"""

from __future__ import annotations

import math

import numpy as np

from deckmark.frames import invert_T, transform_points

from .deck import marker_occluder, occluded_fraction, person, shaded_fraction
from .environment import dome_drop_mask, sun_beam_transmittance
from .geometry import Geometry, Rect
from .scene import SceneSpec
from .sensor import Exposure, exposure_record
from .sky import sky_model
from .spray import drop_density_m3
from .spray import record as spray_record
from .water import glint_truth, sea_state_description

GRID = 16   # points per side sampled on each tag for the visible and shadowed fractions


def project_L(geo: Geometry, points_L: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) of level-frame points, and whether each is validly imaged (in front, inside the fold, in the image)."""
    cam, ray = geo.camera, geo.ray_model
    pts = np.asarray(points_L, float).reshape(-1, 3)
    timed = ray.moves or ray.line_time_s > 0
    t = np.zeros(len(pts))
    fold = cam.fold_radius
    for _ in range(6 if timed else 1):
        pc = ray.points_in_camera(pts, t)
        uv = cam.project(pc)
        if timed:
            rows = np.clip(np.nan_to_num(uv[:, 1], nan=(cam.height_px - 1) / 2), -0.5, cam.height_px - 0.5)
            t = ray.row_time_s(np.floor(rows + 0.5))
    with np.errstate(invalid="ignore", divide="ignore"):
        r = np.hypot(pc[:, 0] / pc[:, 2], pc[:, 1] / pc[:, 2])
        ok = (pc[:, 2] > 0) & (r < fold) & cam.in_image(uv)
    return uv, ok


def _segment_blocked_by_drops(origin: np.ndarray, points: np.ndarray, centers: np.ndarray, radii: np.ndarray) -> np.ndarray:
    if len(centers) == 0 or len(points) == 0:
        return np.zeros(len(points), bool)
    # Only drops near the cone from the camera to these points can block them: keep those
    # within the points' spread (plus the drop's radius) of the segment to their centroid.
    c = points.mean(axis=0)
    spread = float(np.max(np.linalg.norm(points - c, axis=1)))
    axis = c - origin
    L = float(np.linalg.norm(axis))
    a = axis / L
    oc = centers - origin
    along = np.clip(oc @ a, 0.0, L)
    perp = np.linalg.norm(oc - along[:, None] * a, axis=1)
    near = perp <= spread * (along / L) + radii + 1e-9
    centers, radii = centers[near], radii[near]
    if len(centers) == 0:
        return np.zeros(len(points), bool)
    d = points - origin                      # (P, 3)
    length = np.linalg.norm(d, axis=1)
    u = d / length[:, None]
    oc = centers - origin                    # (D, 3)
    s = u @ oc.T                             # (P, D) along-ray distance of each centre
    s_clip = np.clip(s, 0.0, length[:, None])
    closest = origin + u[:, :, None].transpose(0, 2, 1) * s_clip[:, :, None]   # (P, D, 3)
    dist2 = np.sum((closest - centers[None]) ** 2, axis=2)
    return np.any(dist2 < radii[None] ** 2, axis=1)


def _rays_hit_rect(origins: np.ndarray, dirs: np.ndarray, rect: Rect, max_t: np.ndarray | None = None) -> np.ndarray:
    n = rect.normal
    denom = dirs @ n
    with np.errstate(divide="ignore", invalid="ignore"):
        t = ((rect.center - origins) @ n) / denom
    hit = (np.abs(denom) > 1e-12) & (t > 1e-6)
    if max_t is not None:
        hit &= t < max_t
    p = origins + dirs * np.where(hit, t, 0.0)[:, None]
    rel = p - rect.center
    hit &= (np.abs(rel @ rect.axis_u) <= rect.half_u) & (np.abs(rel @ rect.axis_v) <= rect.half_v)
    return hit


def _sample_square(center: np.ndarray, half: float, n: int = GRID) -> np.ndarray:
    g = (np.arange(n) + 0.5) / n * 2 - 1
    X, Y = np.meshgrid(g * half, g * half)
    return np.stack([center[0] + X.ravel(), center[1] + Y.ravel(), np.full(X.size, center[2])], axis=1)


def _fractions(geo: Geometry, pts_array: np.ndarray, dome_mask: np.ndarray,
               lying: Rect | None = None, standing=None) -> tuple[float, float]:
    """(visible fraction, shadowed fraction) of array-frame sample points; ``lying``: a chain or
    fitting on the print, which hides what is under it from the camera; ``standing``: a person
    beside it (``deck.Box``), who hides what is behind them and shades what is in their shadow."""
    pts_L = transform_points(geo.T_L_array, pts_array)
    uv, ok = project_L(geo, pts_L)
    cam_o = geo.T_L_cam[:3, 3]
    visible = ok.copy()
    if geo.drops is not None:
        visible &= ~_segment_blocked_by_drops(cam_o, pts_L, geo.drops.centers_L, geo.drops.radii_m)
    for blocker in (geo.occluder, lying):
        if blocker is not None:
            d = pts_L - cam_o
            dist = np.linalg.norm(d, axis=1)
            visible &= ~_rays_hit_rect(np.broadcast_to(cam_o, pts_L.shape), d / dist[:, None], blocker, dist)
    if standing is not None:
        d = pts_L - cam_o
        dist = np.linalg.norm(d, axis=1)
        visible &= ~standing.hit(np.broadcast_to(cam_o, pts_L.shape), d / dist[:, None], dist)
    if dome_mask.any():
        iu = np.clip(np.round(np.nan_to_num(uv[:, 0])).astype(int), 0, dome_mask.shape[1] - 1)
        iv = np.clip(np.round(np.nan_to_num(uv[:, 1])).astype(int), 0, dome_mask.shape[0] - 1)
        visible &= ~(dome_mask[iv, iu] & ok)
    shadow = np.zeros(len(pts_L), bool)
    if geo.occluder is not None:
        shadow = _rays_hit_rect(pts_L, np.broadcast_to(geo.sun_dir_L, pts_L.shape), geo.occluder)
    if standing is not None:
        shadow |= standing.hit(pts_L, np.broadcast_to(geo.sun_dir_L, pts_L.shape))
    return float(visible.mean()), float(shadow.mean())


def _glint(spec: SceneSpec, geo: Geometry) -> dict | None:
    if spec.sea.surface != "water":
        return None
    return glint_truth(spec, geo, sea_state_description(spec), spec.sun.irradiance_w_m2 * sun_beam_transmittance(spec))


def _angle_deg(a: np.ndarray, b: np.ndarray) -> float:
    c = float(np.dot(a, b) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def ground_truth(spec: SceneSpec, geo: Geometry, exposure: Exposure | None = None) -> dict:
    """The frame's ground truth (the JSON beside the image, less file names and hashes).

    ``exposure``: what the sensor chose for the image (``sensor.choose_exposure``); without it
    the record holds what is known before the image is made.
    """
    from deckmark.markers.draw import family_geometry

    cam = geo.camera
    dome = dome_drop_mask((cam.height_px, cam.width_px), geo.dome_drops)
    T_L_array = geo.T_L_array
    cam_o = geo.T_L_cam[:3, 3]
    arr_c = T_L_array[:3, 3]
    up_arr = -T_L_array[:3, 2]
    # what the sensor integrated and amplified, and the shutter the blur was traced with (the
    # two differ under auto-exposure: ``sensor.py``)
    record = exposure_record(spec, geo.exposure_s, exposure)
    truth: dict = {
        "camera": cam.to_dict(),
        "sensor": {**spec.sensor.model_dump(mode="json"), "exposure_s": record["exposure_s"],
                   "gain": record["gain"], "line_time_s": geo.ray_model.line_time_s},
        "exposure": record,
        "T_L_deck": geo.T_L_deck.tolist(),
        "T_L_cam": geo.T_L_cam.tolist(),
        "T_cam_deck": geo.T_cam_deck.tolist(),
        "T_cam_array": geo.T_cam_array.tolist(),
        "T_deck_array": geo.T_deck_array.tolist(),
        "velocity_cam_mps": geo.ray_model.velocity_cam_mps.tolist(),
        "angular_velocity_cam_rad_s": geo.ray_model.angular_velocity_cam_rps.tolist(),
        "range_m": float(np.linalg.norm(cam_o - arr_c)),
        "height_m": float(-transform_points(invert_T(T_L_array), cam_o[None])[0, 2]),
        "view_angle_deg": _angle_deg(cam_o - arr_c, up_arr),
        "tilt_deg": _angle_deg(geo.T_L_cam[:3, 2], T_L_array[:3, 2]),
        "spray_density_m3": drop_density_m3(spec),
        # the spray's physics: wind, whitecaps, extinction and visibility (``spray.py``)
        "spray": spray_record(spec) if spec.spray is not None else None,
        "spray_drops": int(len(geo.drops.radii_m)) if geo.drops is not None else 0,
        "dome_drops": int(len(geo.dome_drops)),
        "haze_visibility_m": spec.haze.visibility_m if spec.haze is not None else None,
        # the sun's glint off the water, predicted from the mean sea plane (``water.glint_truth``)
        "glint": _glint(spec, geo),
        "sun_elevation_deg": spec.sun.elevation_deg,
        "sun_azimuth_deg": spec.sun.azimuth_deg,
        # where the sun came from: angles given, or time, place and heading through solar.py,
        # and the irradiance model (``SunSpec.record``)
        "sun": spec.sun.record(),
        # how the sky's light is spread (``sky.py``)
        "sky": {"model": sky_model(spec), "turbidity": spec.sky.turbidity},
        "sea_state": int(geo.deck_motion["sea_state"]),
        "deck_motion": geo.deck_motion,
        "array_name": geo.array.name if geo.array is not None else None,
        "seed": spec.seed,
        "shadow_fraction": 0.0,
        "tags": [],
    }
    if geo.array is None:
        return truth
    arr = geo.array
    gx = (np.arange(40) + 0.5) / 40 - 0.5
    X, Y = np.meshgrid(gx * arr.width_m, gx * arr.height_m)
    pts = np.stack([X.ravel(), Y.ravel(), np.zeros(X.size)], axis=1)
    standing = person(spec, geo)
    truth["shadow_fraction"] = _fractions(geo, pts, np.zeros_like(dome), standing=standing)[1]
    lying = marker_occluder(spec, geo)
    if standing is not None:
        # a shaded tag is still seen, darker: its share counts in shadow_fraction, as the cast
        # shadow's does, not in visible_fraction (which counts only what the person's body hides)
        o = spec.marker.occlusion
        truth["marker_occlusion"] = {"kind": o.kind, "fraction_requested": o.fraction,
                                     "shadowed_fraction": shaded_fraction(geo, standing, n=200),   # this frame's
                                     "occluded_fraction": 0.0,
                                     "person_height_m": o.person_height_m, "person_width_m": o.person_width_m,
                                     "person_depth_m": o.person_depth_m,
                                     "person_center_L_m": standing.center.tolist()}
    if lying is not None:
        o = spec.marker.occlusion
        truth["marker_occlusion"] = {"kind": o.kind, "fraction_requested": o.fraction, "height_m": o.height_m,
                                     "occluded_fraction": occluded_fraction(geo, lying, (0.0, 0.0), arr.width_m / 2,
                                                                            arr.height_m / 2, n=200)}
    for tag in arr.tags:
        corners_L = transform_points(T_L_array, np.asarray(tag.corners_m, float))
        uv, ok = project_L(geo, corners_L)
        geom = family_geometry(tag.family)
        sides = np.linalg.norm(uv - np.roll(uv, -1, axis=0), axis=1)
        side_px = float(np.nanmean(sides)) if np.all(np.isfinite(sides)) else float("nan")
        vis, shad = _fractions(geo, _sample_square(np.asarray(tag.center_m, float), tag.total_size_m / 2), dome, lying,
                               standing)
        truth["tags"].append({
            "family": tag.family, "id": int(tag.id), "level": int(tag.level),
            "size_at_border_m": float(tag.size_at_border_m), "total_size_m": float(tag.total_size_m),
            "corners_px": [[float(a), float(b)] for a, b in uv],
            "corners_in_image": [bool(x) for x in ok],
            "visible_fraction": vis, "shadow_fraction": shad,
            # share of the tag under a chain or fitting on the print (0 without one)
            "occluded_fraction": (occluded_fraction(geo, lying, tag.center_m, tag.total_size_m / 2,
                                                    tag.total_size_m / 2, n=GRID) if lying is not None else 0.0),
            "px_per_cell": side_px / geom.width_at_border if math.isfinite(side_px) else None,
        })
    return truth
