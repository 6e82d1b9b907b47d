"""Camera rays through the Brown-Conrady lens, with rolling shutter and motion blur.

No Mitsuba sensor models lens distortion, a rolling shutter or motion during the exposure,
so this module registers a Python sensor plugin (``deckmark_camera``) that generates each
ray directly: film position -> OpenCV pixel (u, v) -> undistorted normalized (x, y) by
Newton's method on the same polynomial ``deckmark.camera.CameraModel`` projects with (in
double precision, :func:`undistort_newton`) -> direction (x, y, 1) in the camera frame ->
world, at the ray's own time. Inside 99 % of the fold radius each ray projects back onto
the film position it came from within 1e-4 px (measured on llvm_ad_mono: 3.5e-5 px in the
camera frame, 9.6e-5 px after the float32 rotation into the world;
``tests/test_render_raymodel.py``).

A camera with no distortion, square pixels, a centred principal point, a global shutter and
no motion renders with Mitsuba's built-in ``perspective`` sensor instead (same geometry,
no Python in the loop; essential on the scalar fallback, where a Python sensor is called once
per ray).

Pixel convention: film position p in [0, 1]^2 covers the image's outer edges, so the OpenCV
pixel coordinate is u = p_x W - 0.5 (pixel (0, 0) is the centre of the top-left pixel).
Mitsuba's perspective camera looks along +z with x and y opposite to OpenCV's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from itertools import count
from types import SimpleNamespace

import numpy as np

from deckmark.camera import CameraModel

PLUGIN_NAME = "deckmark_camera"
NEWTON_ITERATIONS = 12
_PENDING: dict[str, "RayModel"] = {}
_keys = count()


@dataclass
class RayModel:
    """Everything the plugin needs, in plain numbers (SI units, OpenCV camera frame).

    Times are relative to the frame's reference instant: the middle of the exposure of the
    image's middle row.
    """

    camera: CameraModel
    T_world_cam: np.ndarray
    exposure_s: float = 0.0
    line_time_s: float = 0.0          # 0 for a global shutter
    velocity_cam_mps: np.ndarray = field(default_factory=lambda: np.zeros(3))
    angular_velocity_cam_rps: np.ndarray = field(default_factory=lambda: np.zeros(3))

    @property
    def moves(self) -> bool:
        return bool(np.any(self.velocity_cam_mps != 0) or np.any(self.angular_velocity_cam_rps != 0))

    def pose_at(self, t_s: float) -> np.ndarray:
        """T_world_cam at time t (s, relative to the reference instant), the plugin's motion model."""
        from deckmark.frames import make_T

        R0, p0 = self.T_world_cam[:3, :3], self.T_world_cam[:3, 3]
        return make_T(R0 @ rodrigues(self.angular_velocity_cam_rps * t_s), p0 + R0 @ (self.velocity_cam_mps * t_s))

    def points_in_camera(self, points_world: np.ndarray, t_s: np.ndarray) -> np.ndarray:
        """Points (N, 3) in the camera frame of ``pose_at(t_s[i])``, one time per point, vectorized."""
        R0, p0 = self.T_world_cam[:3, :3], self.T_world_cam[:3, 3]
        t = np.asarray(t_s, float)[:, None]
        # R(t)^T (x - p(t)) with R(t) = R0 rodrigues(w t), p(t) = p0 + R0 v t
        q = (np.asarray(points_world, float) - p0) @ R0 - t * self.velocity_cam_mps
        w_norm = float(np.linalg.norm(self.angular_velocity_cam_rps))
        if w_norm == 0.0:
            return q
        k = self.angular_velocity_cam_rps / w_norm
        c, s = np.cos(-w_norm * t), np.sin(-w_norm * t)     # rodrigues(w t)^T = rodrigues(-w t)
        return q * c + np.cross(k, q) * s + k * (q @ k)[:, None] * (1.0 - c)

    def row_time_s(self, row: float) -> float:
        """Mid-exposure time of an image row relative to the reference instant."""
        return (row - (self.camera.height_px - 1) / 2.0) * self.line_time_s


def rodrigues(rotvec: np.ndarray) -> np.ndarray:
    rotvec = np.asarray(rotvec, float)
    angle = float(np.linalg.norm(rotvec))
    if angle == 0.0:
        return np.eye(3)
    k = rotvec / angle
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * (K @ K)


def _fold_r2(camera: CameraModel) -> float:
    # Past the fold (``CameraModel.fold_radius``) the radial polynomial turns back, so distorted
    # positions no longer have a unique ray: rays are generated only inside it.
    fold = camera.fold_radius
    return float(fold * fold) if math.isfinite(fold) else 1e6


NUMPY_OPS = SimpleNamespace(select=np.where, abs=np.abs, sqrt=np.sqrt, maximum=np.maximum)


def undistort_newton(xd, yd, camera: CameraModel, ops=NUMPY_OPS, iterations: int = NEWTON_ITERATIONS):
    """Undistorted normalized (x, y) of distorted normalized (xd, yd), and whether each has a ray.

    Newton's method on the 2-D Brown-Conrady map of ``CameraModel.distort_normalized`` (its
    Jacobian is symmetric), the iterate held inside the fold. One body serves numpy (float64,
    ``ops=NUMPY_OPS``) and the sensor plugin (Dr.Jit arrays of the active variant,
    ``ops=drjit``), so the pixels the renderer traces and those the numpy side treats as
    imaged come from the same iteration. ``valid`` is False where no ray inside the fold maps
    to the position (the residual stays above 1e-5 in normalized units, 0.004 px for the
    thesis lens).

    Parameters
    ----------
    xd, yd : arrays
        Distorted normalized coordinates ((u - cx) / fx, (v - cy) / fy).
    camera : CameraModel
    ops : namespace with ``select``, ``abs``, ``sqrt``, ``maximum``
        The array library's functions (``NUMPY_OPS`` or the ``drjit`` module).
    """
    k1, k2, k3, p1, p2 = camera.k1, camera.k2, camera.k3, camera.p1, camera.p2
    r2_max = _fold_r2(camera)
    x, y = xd, yd
    for _ in range(iterations):
        r2 = x * x + y * y
        rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        D = k1 + r2 * (2.0 * k2 + r2 * 3.0 * k3)        # d rad / d r2
        fx = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd
        fy = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd
        a = rad + 2.0 * x * x * D + 2.0 * p1 * y + 6.0 * p2 * x
        b = 2.0 * x * y * D + 2.0 * p1 * x + 2.0 * p2 * y
        d = rad + 2.0 * y * y * D + 6.0 * p1 * y + 2.0 * p2 * x
        det = a * d - b * b
        det = ops.select(ops.abs(det) > 1e-12, det, 1e-12)
        x = x - (d * fx - b * fy) / det
        y = y - (a * fy - b * fx) / det
        # Keep the iterate on the lens's valid branch (inside the fold).
        r2 = x * x + y * y
        shrink = ops.select(r2 > r2_max, ops.sqrt(r2_max / ops.maximum(r2, 1e-20)) * 0.999, 1.0)
        x, y = x * shrink, y * shrink
    r2 = x * x + y * y
    rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    ex = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd
    ey = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd
    valid = (ex * ex + ey * ey < 1e-10) & (r2 < r2_max)
    return x, y, valid


def perspective_ok(model: RayModel) -> bool:
    """Whether Mitsuba's own perspective sensor renders this camera exactly."""
    c = model.camera
    return (not c.has_distortion and c.fx == c.fy and abs(c.cx - (c.width_px / 2 - 0.5)) < 1e-9
            and abs(c.cy - (c.height_px / 2 - 0.5)) < 1e-9 and model.line_time_s == 0.0 and not model.moves)


def sensor_dict(model: RayModel, *, film: dict, sampler: dict, medium: object | None = None,
                force_plugin: bool = False) -> dict:
    """The Mitsuba sensor dictionary for this camera (built-in perspective when exact, else the plugin)."""
    import mitsuba as mi

    c = model.camera
    common = {"film": film, "sampler": sampler, "shutter_open": 0.0, "shutter_close": max(model.exposure_s, 0.0)}
    if medium is not None:
        common["medium"] = medium
    if perspective_ok(model) and not force_plugin:
        flip = np.diag([-1.0, -1.0, 1.0, 1.0])
        return {"type": "perspective", "fov_axis": "x", "fov": math.degrees(c.fov_x_rad),
                "near_clip": 1e-3, "far_clip": 1e5,
                "to_world": mi.ScalarTransform4f(np.asarray(model.T_world_cam @ flip, dtype=np.float64)), **common}
    key = f"cam{next(_keys)}"
    _PENDING[key] = model
    return {"type": PLUGIN_NAME, "deckmark_key": key, **common}


def _make_class():
    import drjit as dr
    import mitsuba as mi

    class DeckmarkCamera(mi.Sensor):
        """Brown-Conrady pinhole with rolling shutter and rigid motion over the exposure."""

        def __init__(self, props):
            mi.Sensor.__init__(self, props)
            self.set_model(_PENDING.pop(props["deckmark_key"]))

        def set_model(self, model: RayModel):
            """Take a frame's camera; render/sequence.py calls it to move a loaded camera."""
            c = model.camera
            self.W, self.H = float(c.width_px), float(c.height_px)
            self.fx, self.fy, self.cx, self.cy = c.fx, c.fy, c.cx, c.cy
            self.lens = c
            self.distorted = c.has_distortion
            self.R0 = [[float(v) for v in row] for row in model.T_world_cam[:3, :3]]
            self.p0 = [float(v) for v in model.T_world_cam[:3, 3]]
            self.exposure = float(model.exposure_s)
            self.line_time = float(model.line_time_s)
            self.v = [float(x) for x in model.velocity_cam_mps]
            w = np.asarray(model.angular_velocity_cam_rps, float)
            self.w_norm = float(np.linalg.norm(w))
            self.k = [float(x) for x in (w / self.w_norm if self.w_norm > 0 else w)]
            self.timed = model.moves

        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            # The lens in double precision (float32 rounding alone leaves up to 1e-4 px between a
            # ray and its pixel), then the ray in the variant's float32.
            F64 = mi.Float64
            xd = (F64(sample2.x) * self.W - 0.5 - self.cx) / self.fx
            yd = (F64(sample2.y) * self.H - 0.5 - self.cy) / self.fy
            if self.distorted:
                x, y, valid = undistort_newton(xd, yd, self.lens, dr)
            else:
                x, y, valid = xd, yd, mi.Bool(True)
            n = dr.rsqrt(x * x + y * y + 1.0)
            d = mi.Vector3f(mi.Float(x * n), mi.Float(y * n), mi.Float(n))
            # the pose and motion as opaque values, not literals: a camera moved between frames
            # (render/sequence.py) reuses the compiled kernel instead of compiling a new one
            def op(value):
                return dr.opaque(mi.Float, value)
            p0 = [op(x) for x in self.p0]
            R = [[op(x) for x in row] for row in self.R0]
            o = mi.Point3f(*p0)
            if self.timed or self.line_time > 0:
                row = dr.floor(sample2.y * self.H)
                t = time - 0.5 * op(self.exposure) + (row - 0.5 * (self.H - 1.0)) * op(self.line_time)
                if self.w_norm > 0:
                    ang = t * op(self.w_norm)
                    s, cth = dr.sin(ang), dr.cos(ang)
                    kv = mi.Vector3f(*[op(x) for x in self.k])
                    d = d * cth + dr.cross(kv, d) * s + kv * (dr.dot(kv, d) * (1.0 - cth))
                vx, vy, vz = (op(x) for x in self.v)
                o = mi.Point3f(
                    p0[0] + t * (R[0][0] * vx + R[0][1] * vy + R[0][2] * vz),
                    p0[1] + t * (R[1][0] * vx + R[1][1] * vy + R[1][2] * vz),
                    p0[2] + t * (R[2][0] * vx + R[2][1] * vy + R[2][2] * vz))
            dw = mi.Vector3f(R[0][0] * d.x + R[0][1] * d.y + R[0][2] * d.z,
                             R[1][0] * d.x + R[1][1] * d.y + R[1][2] * d.z,
                             R[2][0] * d.x + R[2][1] * d.y + R[2][2] * d.z)
            weight = dr.select(valid, 1.0, 0.0)
            return mi.Ray3f(o, dw, time, []), mi.Spectrum(weight)

        def sample_ray_differential(self, time, sample1, sample2, sample3, active=True):
            ray, weight = self.sample_ray(time, sample1, sample2, sample3, active)
            return mi.RayDifferential3f(ray), weight

        def bbox(self):
            return mi.ScalarBoundingBox3f(mi.ScalarPoint3f(*self.p0))

        def to_string(self):
            return f"DeckmarkCamera[{int(self.W)}x{int(self.H)}]"

    return DeckmarkCamera


_registered_for: str | None = None


def register() -> None:
    """Register the plugin for the active variant (idempotent)."""
    global _registered_for
    import mitsuba as mi

    if _registered_for == mi.variant():
        return
    cls = _make_class()
    mi.register_sensor(PLUGIN_NAME, lambda props: cls(props))
    _registered_for = mi.variant()
