"""Where everything is: the poses and the environment's shapes, from a scene spec, in plain numbers.

Both the Mitsuba scene (``build.py``) and the ground truth (``groundtruth.py``) are made from
this one description, so they cannot disagree. All in the level frame L (x bow, y starboard,
z down; see ``scene.py``), metres and radians.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from deckmark.camera import CameraModel
from deckmark.errors import DeckmarkError
from deckmark.frames import euler321_to_matrix, invert_T, make_T, rot_z, transform_points

from . import dome, seastate
from .camera_sensor import RayModel, rodrigues
from .environment import sun_direction_L
from .scene import SceneSpec, load_marker
from .sensor import exposure_for
from .spray import drop_density_m3

# Separate random streams per purpose, so adding clutter does not move the spray.
_STREAM = {"spray": 1, "dome": 2, "clutter": 3, "waves": 4, "sensor": 5, "random_textures": 6,
           "edges": 7}


def rng_for(seed: int, purpose: str) -> np.random.Generator:
    return np.random.default_rng([int(seed), _STREAM[purpose]])


@dataclass
class Rect:
    """A rectangle in L: centre, two in-plane unit axes, half sizes, and its (unit) normal facing the camera side."""

    center: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    half_u: float
    half_v: float

    @property
    def normal(self) -> np.ndarray:
        return np.cross(self.axis_u, self.axis_v)

    def corners(self) -> np.ndarray:
        c, u, v = self.center, self.axis_u * self.half_u, self.axis_v * self.half_v
        return np.array([c - u - v, c + u - v, c + u + v, c - u + v])

    def to_world(self) -> np.ndarray:
        """4x4 taking Mitsuba's rectangle ([-1, 1]^2, normal +z) onto this one."""
        M = np.eye(4)
        M[:3, 0], M[:3, 1], M[:3, 2], M[:3, 3] = self.axis_u * self.half_u, self.axis_v * self.half_v, self.normal, self.center
        return M


@dataclass
class Drops:
    centers_L: np.ndarray     # (N, 3)
    radii_m: np.ndarray       # (N,)
    volume_m3: float


@dataclass
class Geometry:
    camera: CameraModel
    T_L_deck: np.ndarray
    T_deck_array: np.ndarray
    T_L_cam: np.ndarray
    ray_model: RayModel
    sun_dir_L: np.ndarray            # unit vector toward the sun
    deck_motion: dict
    array: object | None             # ArraySpec
    occluder: Rect | None = None
    drops: Drops | None = None
    dome_drops: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # (u_px, v_px, radius_px)
    clutter: list = field(default_factory=list)   # (kind, Rect, height_m, reflectance or (n, n) cells)
    exposure_s: float = 0.0

    @property
    def T_L_array(self) -> np.ndarray:
        return self.T_L_deck @ self.T_deck_array

    @property
    def T_cam_deck(self) -> np.ndarray:
        return invert_T(self.T_L_cam) @ self.T_L_deck

    @property
    def T_cam_array(self) -> np.ndarray:
        return invert_T(self.T_L_cam) @ self.T_L_array


def camera_rotation(heading_rad: float, pitch_rad: float, roll_rad: float) -> np.ndarray:
    """R_L_cam (columns: the OpenCV camera's x right, y down, z forward) of a camera looking along
    ``heading`` (from bow toward starboard), ``pitch`` above the horizontal, rolled about its axis."""
    f = np.array([math.cos(pitch_rad) * math.cos(heading_rad), math.cos(pitch_rad) * math.sin(heading_rad),
                  -math.sin(pitch_rad)])
    r = np.array([-math.sin(heading_rad), math.cos(heading_rad), 0.0])
    d = np.cross(f, r)
    R = np.stack([r, d, f], axis=1)
    return R @ rot_z(roll_rad)


def _deck_state(spec: SceneSpec, t: float) -> tuple[float, float, float, dict]:
    """Deck roll, pitch (rad) and heave (m, up) at time t: the pose's fixed values plus any waves."""
    p, m = spec.pose, spec.motion
    roll, pitch, heave = math.radians(p.deck_roll_deg), math.radians(p.deck_pitch_deg), p.deck_heave_m
    info = {"sea_state": -1, "wave": None}
    wave = None
    if m.sea_state is not None:
        cond = seastate.thesis_condition(m.sea_state)
        info = {"sea_state": m.sea_state, "wave": {"table": cond.table, "row": cond.row}}
        if cond.kind != "none":
            wave = dict(kind=cond.kind, amplitude_m=cond.amplitude_m, frequency_hz=cond.frequency_hz,
                        roll_amplitude_deg=cond.roll_amplitude_deg, pitch_amplitude_deg=cond.pitch_amplitude_deg)
    elif m.wave is not None:
        w = m.wave
        wave = dict(kind=w.kind, amplitude_m=w.amplitude_m, frequency_hz=w.frequency_hz,
                    roll_amplitude_deg=w.roll_amplitude_deg, pitch_amplitude_deg=w.pitch_amplitude_deg,
                    components=w.components, spectrum=w.spectrum, peak_enhancement=w.peak_enhancement)
        info = {"sea_state": seastate.sea_state_code(seastate.froude_scale(w.amplitude_m, w.frequency_hz)[0]),
                "wave": dict(wave)}
    if wave is not None:
        dm = seastate.deck_motion(t, seed=spec.world_rng_seed, **wave)
        roll, pitch, heave = roll + float(dm.roll_rad[0]), pitch + float(dm.pitch_rad[0]), heave + float(dm.heave_m[0])
    return roll, pitch, heave, info


def _T_L_deck(roll: float, pitch: float, heave: float) -> np.ndarray:
    return make_T(euler321_to_matrix(0.0, pitch, roll), [0.0, 0.0, -heave])


def _camera_pose_L(spec: SceneSpec, c_arr_L: np.ndarray, t: float) -> np.ndarray:
    p = spec.pose
    az, el = math.radians(p.azimuth_deg), math.radians(p.elevation_deg)
    offset = p.range_m * np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az), -math.sin(el)])
    pos = c_arr_L + offset + np.asarray(spec.motion.camera_velocity_mps, float) * t
    heading = az + math.pi + math.radians(p.camera_yaw_deg)
    pitch = -el if p.camera_pitch_deg is None else math.radians(p.camera_pitch_deg)
    R = camera_rotation(heading, pitch, math.radians(p.camera_roll_deg))
    w = np.radians(np.asarray(spec.motion.camera_angular_velocity_deg_s, float))
    return make_T(R @ rodrigues(w * t), pos)


def frustum_extent(camera: CameraModel) -> tuple[float, float]:
    """Largest |x/z| and |y/z| seen through the image (undistorted, within the lens's fold)."""
    W, H = camera.width_px, camera.height_px
    border = np.concatenate([np.stack([np.linspace(-0.5, W - 0.5, 65), np.full(65, v)], 1) for v in (-0.5, H - 0.5)]
                            + [np.stack([np.full(49, u), np.linspace(-0.5, H - 0.5, 49)], 1) for u in (-0.5, W - 0.5)])
    n = camera.undistort_pixels(border)
    fold = camera.fold_radius
    r = np.hypot(n[:, 0], n[:, 1])
    if math.isfinite(fold):
        n = np.where((r > fold)[:, None], n * (fold / np.maximum(r, 1e-12))[:, None], n)
    return float(np.max(np.abs(n[:, 0]))), float(np.max(np.abs(n[:, 1])))


def _drops(spec: SceneSpec, camera: CameraModel, T_L_cam: np.ndarray, depth_to_array: float) -> Drops | None:
    s = spec.spray
    if s is None:
        return None
    far = s.far_m if s.far_m is not None else depth_to_array - 0.2
    if not far > s.near_m:
        raise DeckmarkError(f"the spray volume runs from near_m {s.near_m} m to far_m {far:.3f} m; expected far > near "
                            "(the array is closer than the spray's near limit)", source=spec.source, field="spray.far_m")
    tx, ty = frustum_extent(camera)
    volume = (far ** 3 - s.near_m ** 3) / 3.0 * (2 * tx) * (2 * ty)
    rng = rng_for(spec.seed, "spray")
    density = drop_density_m3(spec)   # as given, or from the wind (spray.py)
    n = int(rng.poisson(density * volume)) if density > 0 else 0
    if n > s.max_drops:
        raise DeckmarkError(f"{density:.4g} drops/m^3 over the {volume:.2f} m^3 in view gives {n} drops, more than "
                            f"max_drops {s.max_drops}", source=spec.source, field="spray.density_m3")
    u = rng.random((n, 3))
    z = (s.near_m ** 3 + u[:, 0] * (far ** 3 - s.near_m ** 3)) ** (1.0 / 3.0)
    pts = np.stack([(2 * u[:, 1] - 1) * tx * z, (2 * u[:, 2] - 1) * ty * z, z], axis=1)
    d = s.diameter_median_m * s.diameter_gsd ** rng.standard_normal(n)
    d = np.clip(d, 1e-4, 1e-2)
    return Drops(transform_points(T_L_cam, pts), d / 2.0, volume)


def _occluder(spec: SceneSpec, T_L_deck: np.ndarray, T_deck_array: np.ndarray, array, sun_L: np.ndarray) -> Rect | None:
    sh = spec.shadow
    if sh is None:
        return None
    R_L_deck = T_L_deck[:3, :3]
    sun_d = R_L_deck.T @ sun_L
    if sun_d[2] >= -1e-6:
        raise DeckmarkError("the sun is not above the deck, so nothing casts a shadow on it",
                            source=spec.source, field="shadow")
    a = math.radians(sh.from_azimuth_deg)
    u = np.array([math.cos(a), math.sin(a), 0.0])
    u_arr = T_deck_array[:3, :3].T @ u
    W, H = (array.width_m, array.height_m) if array is not None else (1.0, 1.0)
    half = abs(u_arr[0]) * W / 2 + abs(u_arr[1]) * H / 2
    S_u, S_v = sh.size_m
    c_arr = T_deck_array[:3, 3]
    shadow_c = c_arr + u * (half + S_u / 2 - sh.cover_fraction * 2 * half)
    center_d = shadow_c + sh.height_m * sun_d / (-sun_d[2])
    v = np.cross(np.array([0.0, 0.0, -1.0]), u)   # so that u x v points up (away from the deck)
    rect_d = Rect(center_d, u, v, S_u / 2, S_v / 2)
    # to L
    return Rect(transform_points(T_L_deck, center_d[None])[0], R_L_deck @ rect_d.axis_u, R_L_deck @ rect_d.axis_v,
                rect_d.half_u, rect_d.half_v)


def _clutter(spec: SceneSpec, T_L_deck: np.ndarray, T_deck_array: np.ndarray, array) -> list:
    n = spec.deck.clutter
    if n == 0:
        return []
    rng = rng_for(spec.world_rng_seed, "clutter")
    Lx, Ly = spec.deck.size_m
    keep_out = (max(array.width_m, array.height_m) / 2 * math.sqrt(2) + 0.05) if array is not None else 0.0
    c_arr = T_deck_array[:3, 3]
    items = []
    tries = 0
    while len(items) < n and tries < 50 * n:
        tries += 1
        size = rng.uniform(0.04, 0.35, 2)
        c = np.array([rng.uniform(-Lx / 2 + size[0], Lx / 2 - size[0]), rng.uniform(-Ly / 2 + size[1], Ly / 2 - size[1]), 0.0])
        if np.hypot(*(c[:2] - c_arr[:2])) < keep_out + np.hypot(*size) / 2:
            continue
        yaw = rng.uniform(0, math.pi)
        box = rng.random() < 0.3
        height = float(rng.uniform(0.03, 0.25)) if box else 0.0
        refl = float(rng.uniform(0.05, 0.75))
        R = T_L_deck[:3, :3] @ rot_z(yaw)
        # each patch 20 um above the one before: coplanar overlapping faces would make the
        # render depend on the order rays meet them
        lift = 0.0005 + 2e-5 * len(items)
        center = transform_points(T_L_deck, (c + np.array([0, 0, -lift - height / 2]))[None])[0]
        items.append(("box" if box else "patch", Rect(center, R[:, 0], -R[:, 1], size[0] / 2, size[1] / 2), height, refl))
    return items


def _random_textures(spec: SceneSpec, T_L_deck: np.ndarray, T_deck_array: np.ndarray, array) -> list:
    """Square panels of random cells: ("texture", Rect, 0, reflectance cells (n, n))."""
    n = spec.deck.random_textures
    if n == 0:
        return []
    rng = rng_for(spec.world_rng_seed, "random_textures")
    black, white = ((spec.marker.black_reflectance, spec.marker.white_reflectance) if spec.marker is not None
                    else (0.04, 0.85))
    Lx, Ly = spec.deck.size_m
    keep_out = (max(array.width_m, array.height_m) / 2 * math.sqrt(2) + 0.05) if array is not None else 0.0
    c_arr = T_deck_array[:3, 3]
    items, placed = [], []
    tries = 0
    while len(items) < n and tries < 50 * n:
        tries += 1
        side = float(rng.uniform(0.1, min(0.6, Lx / 2, Ly / 2)))
        c = np.array([rng.uniform(-Lx / 2 + side, Lx / 2 - side), rng.uniform(-Ly / 2 + side, Ly / 2 - side), 0.0])
        if np.hypot(*(c[:2] - c_arr[:2])) < keep_out + side / math.sqrt(2):
            continue
        # no two panels overlap: coplanar overlapping faces would make the render depend on
        # the order rays meet them
        if any(np.hypot(*(c[:2] - c2[:2])) < (side + s2) / math.sqrt(2) for c2, s2 in placed):
            continue
        placed.append((c, side))
        cells = int(rng.integers(6, 13))
        bits = rng.random((cells, cells)) < 0.5
        if rng.random() < 0.5:   # a black ring around random bits, like a tag's border
            bits[0, :] = bits[-1, :] = bits[:, 0] = bits[:, -1] = False
        refl = np.where(bits, white, black).astype(np.float32)
        R = T_L_deck[:3, :3] @ rot_z(float(rng.uniform(0, math.pi)))
        # 5 mm above the deck (a print on a board), above the painted clutter patches (at most 4.5 mm)
        center = transform_points(T_L_deck, (c + np.array([0, 0, -0.005]))[None])[0]
        items.append(("texture", Rect(center, R[:, 0], -R[:, 1], side / 2, side / 2), 0.0, refl))
    return items


def scene_geometry(spec: SceneSpec, array=None) -> Geometry:
    """Every pose and shape of the scene; DeckmarkError if the camera is not above the deck or the marker off it."""
    camera = spec.camera_model()
    if array is None:
        array = load_marker(spec)
    t0 = spec.motion.time_s
    roll, pitch, heave, motion_info = _deck_state(spec, t0)
    T_L_deck = _T_L_deck(roll, pitch, heave)
    m = spec.marker
    if m is not None:
        T_deck_array = make_T(rot_z(math.radians(m.yaw_deg)), [m.offset_m[0], m.offset_m[1], -m.thickness_m])
        W, H = array.width_m, array.height_m
        ext = np.abs(T_deck_array[:2, :2]) @ np.array([W / 2, H / 2])
        Lx, Ly = spec.deck.size_m
        if np.any(np.abs(T_deck_array[:2, 3]) + ext > np.array([Lx / 2, Ly / 2]) + 1e-9):
            raise DeckmarkError(f"the {W:.3f} x {H:.3f} m array at {list(m.offset_m)} does not fit on the "
                                f"{Lx} x {Ly} m deck", source=spec.source, field="marker.offset_m")
    else:
        T_deck_array = make_T(None, [0.0, 0.0, 0.0])
    c_arr_mean_L = T_deck_array[:3, 3]   # the array centre with the deck level and at rest
    T_L_cam = _camera_pose_L(spec, c_arr_mean_L, 0.0)
    # The camera must be above the deck's top (and the marker's) wherever the deck is at t0.
    cam_in_deck = transform_points(invert_T(T_L_deck), T_L_cam[:3, 3][None])[0]
    top = -(m.thickness_m if m is not None else 0.0)
    Lx, Ly = spec.deck.size_m
    over_deck = abs(cam_in_deck[0]) <= Lx / 2 and abs(cam_in_deck[1]) <= Ly / 2
    if (over_deck and cam_in_deck[2] > top - 0.01) or cam_in_deck[2] > spec.deck.freeboard_m - 0.01:
        where = "inside or under the deck" if over_deck else "under the sea surface"
        raise DeckmarkError(f"range {spec.pose.range_m} m at elevation {spec.pose.elevation_deg} deg puts the camera "
                            f"{where} (height {-cam_in_deck[2]:.3f} m above the deck plane); expected it at least "
                            "1 cm above", source=spec.source, field="pose.range_m")

    # Relative motion over the exposure, as the camera's motion in the deck frame held at t0.
    dt = 1e-4
    def T_deck_cam(t):
        r, p_, h, _ = _deck_state(spec, t0 + t)
        return invert_T(_T_L_deck(r, p_, h)) @ _camera_pose_L(spec, c_arr_mean_L, t)
    Tm, Tp, T0 = T_deck_cam(-dt), T_deck_cam(dt), T_deck_cam(0.0)
    R0 = T0[:3, :3]
    v_cam = R0.T @ ((Tp[:3, 3] - Tm[:3, 3]) / (2 * dt))
    Omega = R0.T @ ((Tp[:3, :3] - Tm[:3, :3]) / (2 * dt))
    w_cam = np.array([Omega[2, 1] - Omega[1, 2], Omega[0, 2] - Omega[2, 0], Omega[1, 0] - Omega[0, 1]]) / 2.0
    v_cam[np.abs(v_cam) < 1e-12] = 0.0
    w_cam[np.abs(w_cam) < 1e-12] = 0.0

    exposure = exposure_for(spec, T_L_deck)
    s = spec.sensor
    ray = RayModel(camera=camera, T_world_cam=T_L_cam, exposure_s=exposure,
                   line_time_s=s.line_time_s if s.shutter == "rolling" else 0.0,
                   velocity_cam_mps=v_cam, angular_velocity_cam_rps=w_cam)

    sun_L = sun_direction_L(spec)
    geo = Geometry(camera=camera, T_L_deck=T_L_deck, T_deck_array=T_deck_array, T_L_cam=T_L_cam, ray_model=ray,
                   sun_dir_L=sun_L, array=array, exposure_s=exposure,
                   deck_motion={**motion_info, "time_s": t0, "roll_deg": math.degrees(roll),
                                "pitch_deg": math.degrees(pitch), "heave_m": heave})
    geo.occluder = _occluder(spec, T_L_deck, T_deck_array, array, sun_L)
    depth = float(transform_points(invert_T(T_L_cam), geo.T_L_array[:3, 3][None])[0, 2])
    geo.drops = _drops(spec, camera, T_L_cam, depth)
    ray.aperture_radius_m, ray.focus_distance_m = dome.aperture(spec, camera)   # a thin lens (dome.py)
    if spec.spray is not None and spec.spray.dome_drops:
        rng = rng_for(spec.world_rng_seed, "dome")
        k = spec.spray.dome_drops
        geo.dome_drops = np.stack([rng.uniform(0, camera.width_px, k), rng.uniform(0, camera.height_px, k),
                                   spec.spray.dome_drop_radius_px * rng.uniform(0.5, 1.5, k)], axis=1)
    geo.clutter = _clutter(spec, T_L_deck, T_deck_array, array) + _random_textures(spec, T_L_deck, T_deck_array, array)
    return geo
