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

Speed. The plugin's numbers (pose, motion, intrinsics, lens coefficients) reach the kernel
as opaque Dr.Jit scalars, not literals, so every frame of a sweep reuses one compiled kernel:
with literals each new pose was a new kernel, an LLVM build of 0.3-0.5 s per frame on 2 cores.
The lens is inverted from a per-camera table: the undistorted position at every pixel corner
(the full Newton iteration in float64, once per camera), interpolated bilinearly at the ray's
film position and refined by Newton steps in float64 until each position's step is under
1e-10 (at most 12, as many as from the distorted position before): the same fixed point, so
the same exactness. Measured on the thesis lens (2 M random film positions), the start alone
lies within 0.38 px of the ray inside 95 % of the fold radius and 3.9 px at the rim; 3 steps
leave 3.8e-5 px inside 99 %. ``ray_mode="newton"`` keeps the old way, for comparison.

A camera with no distortion, square pixels, a centred principal point, a global shutter and
no motion renders with Mitsuba's built-in ``perspective`` sensor instead (same geometry,
no Python in the loop; essential on the scalar fallback, where a Python sensor is called once
per ray).

Aperture. ``RayModel.aperture_radius_m`` > 0 makes it a thin lens (``dome.py`` sizes it): each
ray leaves a point of the lens's disk (the sampler's aperture sample, which Mitsuba draws for
this plugin whatever it does with it) toward the point where the pinhole's ray meets the plane
in focus, parallel to it for a lens focused at infinity. A pinhole (radius 0) takes none of
that code: its rays and its kernel are as before.

Pixel convention: film position p in [0, 1]^2 covers the image's outer edges, so the OpenCV
pixel coordinate is u = p_x W - 0.5 (pixel (0, 0) is the centre of the top-left pixel).
Mitsuba's perspective camera looks along +z with x and y opposite to OpenCV's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import lru_cache
from itertools import count
from types import SimpleNamespace

import numpy as np

from deckmark.camera import CameraModel

PLUGIN_NAME = "deckmark_camera"
NEWTON_ITERATIONS = 12
SHUTTER_UNIT = 1.0       # Mitsuba's shutter interval; the plugin maps it onto the exposure
TABLE_NEWTON_STEPS = 2   # from the lens table's start (bilinear, float32); see undistort_pixels
RAY_MODES = ("table", "newton")
_PENDING: dict[str, tuple["RayModel", str]] = {}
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
    # a thin lens (``dome.py``): rays leave a disk of this radius (m) about the centre and meet
    # on the plane in focus; 0 is the pinhole, whose rays and kernel are as without these fields
    aperture_radius_m: float = 0.0
    focus_distance_m: float = math.inf     # along the optical axis; inf: focused at infinity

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


def _numpy_while_loop(state, cond, body):
    # Dr.Jit's while_loop semantics on numpy arrays: a position whose condition fails keeps its state
    state = tuple(np.asarray(v) for v in state)
    active = cond(*state)
    while np.any(active):
        state = tuple(np.where(active, n, o) for n, o in zip(body(*state), state))
        active = active & cond(*state)
    return state


NUMPY_OPS = SimpleNamespace(select=np.where, abs=np.abs, sqrt=np.sqrt, maximum=np.maximum,
                            while_loop=_numpy_while_loop)
STEP_TOL2 = 1e-20   # squared Newton step (normalized) at which an iteration has converged


def lens_coefficients(camera: CameraModel) -> SimpleNamespace:
    """The lens's k1, k2, k3, p1, p2 and the squared fold radius ``r2_max`` (normalized units)."""
    return SimpleNamespace(k1=camera.k1, k2=camera.k2, k3=camera.k3, p1=camera.p1, p2=camera.p2,
                           r2_max=_fold_r2(camera))


def undistort_newton(xd, yd, camera: CameraModel, ops=NUMPY_OPS, iterations: int = NEWTON_ITERATIONS,
                     start=None, lens: SimpleNamespace | None = None, converge: bool = False,
                     first_steps: int = 0):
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
    iterations : int
        Newton steps (12 from the distorted position; fewer from a good ``start``).
    start : (x, y), optional
        The first iterate (default the distorted position itself).
    lens : namespace, optional
        :func:`lens_coefficients` of ``camera``, or the same as opaque Dr.Jit scalars.
    converge : bool
        Stop each position's iteration once its step is under 1e-10 (normalized; the next is
        then below float64's rounding), at most ``iterations`` steps (needs ``ops.while_loop``).
    first_steps : int
        With ``converge``, steps taken by every position before the loop (one straight run of
        code, not a loop: from the table's start nearly every position has converged after
        them, and the loop then runs only at the rim of the image circle).
    """
    lens = lens if lens is not None else lens_coefficients(camera)
    x, y = (xd, yd) if start is None else start
    if converge:
        def cond(i, x, y, step2):
            return (i < iterations) & (step2 > STEP_TOL2)

        def body(i, x, y, step2):
            nx, ny = _newton_step(x, y, xd, yd, lens, ops)
            return i + 1, nx, ny, (nx - x) * (nx - x) + (ny - y) * (ny - y)

        zero = x * 0.0      # the step counter, as an array of the iterate's type
        step2 = zero + 1.0
        for _ in range(first_steps):
            nx, ny = _newton_step(x, y, xd, yd, lens, ops)
            x, y, step2 = nx, ny, (nx - x) * (nx - x) + (ny - y) * (ny - y)
        _, x, y, _ = ops.while_loop((zero + first_steps, x, y, step2), cond, body)
    else:
        for _ in range(iterations):
            x, y = _newton_step(x, y, xd, yd, lens, ops)
    k1, k2, k3, p1, p2, r2_max = lens.k1, lens.k2, lens.k3, lens.p1, lens.p2, lens.r2_max
    r2 = x * x + y * y
    rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    ex = x * rad + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd
    ey = y * rad + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd
    valid = (ex * ex + ey * ey < 1e-10) & (r2 < r2_max)
    return x, y, valid


def _newton_step(x, y, xd, yd, lens: SimpleNamespace, ops):
    """One Newton step of the Brown-Conrady map toward (xd, yd), the iterate kept inside the fold."""
    k1, k2, k3, p1, p2, r2_max = lens.k1, lens.k2, lens.k3, lens.p1, lens.p2, lens.r2_max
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
    return x * shrink, y * shrink


@lru_cache(maxsize=8)
def lens_table(camera: CameraModel) -> np.ndarray:
    """(H + 1, W + 1, 2) float32: the undistorted normalized (x, y) of every pixel corner.

    Corner (j, i) is at OpenCV pixel position (i - 0.5, j - 0.5), film position (i / W, j / H).
    Found by :func:`undistort_newton` in float64 (positions past the fold hold its clamped
    iterate: a start, not a ray). Only a start for the plugin's Newton steps, so float32 is
    enough.
    """
    jj, ii = np.mgrid[0:camera.height_px + 1, 0:camera.width_px + 1]
    x, y, _ = undistort_newton((ii - 0.5 - camera.cx) / camera.fx, (jj - 0.5 - camera.cy) / camera.fy, camera)
    return np.stack([x, y], axis=-1).astype(np.float32)


def undistort_pixels(camera: CameraModel, u: np.ndarray, v: np.ndarray):
    """Undistorted normalized (x, y) of OpenCV pixel positions (u, v), and whether each has a ray.

    The plugin's own way, in numpy: the :func:`lens_table` start, then Newton steps until
    converged, so both agree on which pixels are imaged and on their rays.
    """
    u, v = np.asarray(u, float), np.asarray(v, float)
    xd, yd = (u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy
    if not camera.has_distortion:
        return xd, yd, np.ones(np.shape(xd), bool)
    t = lens_table(camera)
    gx = np.clip(u + 0.5, 0.0, camera.width_px)
    gy = np.clip(v + 0.5, 0.0, camera.height_px)
    i = np.minimum(np.floor(gx).astype(int), camera.width_px - 1)
    j = np.minimum(np.floor(gy).astype(int), camera.height_px - 1)
    fu, fv = (gx - i)[..., None], (gy - j)[..., None]
    start = ((1 - fu) * (1 - fv) * t[j, i] + fu * (1 - fv) * t[j, i + 1]
             + (1 - fu) * fv * t[j + 1, i] + fu * fv * t[j + 1, i + 1])
    return undistort_newton(xd, yd, camera, start=(start[..., 0], start[..., 1]), converge=True,
                            first_steps=TABLE_NEWTON_STEPS)


def perspective_ok(model: RayModel) -> bool:
    """Whether Mitsuba's own perspective sensor renders this camera exactly."""
    c = model.camera
    return (not c.has_distortion and c.fx == c.fy and abs(c.cx - (c.width_px / 2 - 0.5)) < 1e-9
            and abs(c.cy - (c.height_px / 2 - 0.5)) < 1e-9 and model.line_time_s == 0.0 and not model.moves
            and model.aperture_radius_m == 0.0)


def sensor_dict(model: RayModel, *, film: dict, sampler: dict, medium: object | None = None,
                force_plugin: bool = False, ray_mode: str = "table") -> dict:
    """The Mitsuba sensor dictionary for this camera (built-in perspective when exact, else the plugin).

    ``ray_mode`` picks how the plugin inverts the lens (:data:`RAY_MODES`): ``"table"``
    (default) or ``"newton"``, 12 steps from the distorted position, as before.
    """
    import mitsuba as mi

    if ray_mode not in RAY_MODES:
        raise ValueError(f"ray_mode {ray_mode!r}; expected one of {RAY_MODES}")

    c = model.camera
    # Mitsuba writes its shutter into the kernel as a constant, so a frame's own exposure would
    # build a new kernel for every frame; the shutter is one unit instead, and the plugin scales
    # the time it samples by the exposure (a kernel input). Every frame's sensor samples a time.
    common = {"film": film, "sampler": sampler, "shutter_open": 0.0, "shutter_close": SHUTTER_UNIT}
    if medium is not None:
        common["medium"] = medium
    if perspective_ok(model) and not force_plugin:
        flip = np.diag([-1.0, -1.0, 1.0, 1.0])
        return {"type": "perspective", "fov_axis": "x", "fov": math.degrees(c.fov_x_rad),
                "near_clip": 1e-3, "far_clip": 1e5,
                "to_world": mi.ScalarTransform4f(np.asarray(model.T_world_cam @ flip, dtype=np.float64)), **common}
    key = f"cam{next(_keys)}"
    _PENDING[key] = (model, ray_mode)
    return {"type": PLUGIN_NAME, "deckmark_key": key, **common}


def plugin_class():
    """The sensor plugin's class for the active variant (``variant.py`` registers it)."""
    import drjit as dr
    import mitsuba as mi

    jit = dr.is_jit_v(mi.Float)

    def opaque(value, kind=mi.Float):
        # a kernel input rather than a literal: a new pose or lens reuses the compiled kernel
        return dr.opaque(kind, float(value)) if jit else float(value)

    class DeckmarkCamera(mi.Sensor):
        """Brown-Conrady pinhole with rolling shutter and rigid motion over the exposure."""

        def __init__(self, props):
            mi.Sensor.__init__(self, props)
            self.set_model(*_PENDING.pop(props["deckmark_key"]))

        def set_model(self, model: RayModel, ray_mode: str = "table"):
            """Take a frame's camera; render/sequence.py calls it to move a loaded camera (every
            number a kernel input, so the moved camera reuses the compiled kernel)."""
            c = model.camera
            F64 = mi.Float64
            self.W, self.H = opaque(c.width_px), opaque(c.height_px)
            self.W64, self.H64 = opaque(c.width_px, F64), opaque(c.height_px, F64)
            self.fx, self.fy, self.cx, self.cy = (opaque(v, F64) for v in (c.fx, c.fy, c.cx, c.cy))
            self.name = f"{c.width_px}x{c.height_px}"
            self.lens = c
            self.distorted = c.has_distortion
            if self.distorted:
                coef = lens_coefficients(c)
                self.coef = SimpleNamespace(**{k: opaque(v, F64) for k, v in vars(coef).items()})
            # the table needs gathers (JIT variants); the scalar fallback keeps the plain iteration
            self.table = None
            if self.distorted and ray_mode == "table" and jit:
                self.table = mi.Float(lens_table(c).ravel())
                self.table_w = c.width_px + 1
                self.max_i, self.max_j = mi.UInt32(c.width_px - 1), mi.UInt32(c.height_px - 1)
            self.R0 = [[opaque(v) for v in row] for row in model.T_world_cam[:3, :3]]
            self.p0 = [opaque(v) for v in model.T_world_cam[:3, 3]]
            self.p0_scalar = [float(v) for v in model.T_world_cam[:3, 3]]
            self.exposure = opaque(model.exposure_s)
            self.line_time = opaque(model.line_time_s)
            self.v = [opaque(x) for x in model.velocity_cam_mps]
            w = np.asarray(model.angular_velocity_cam_rps, float)
            w_norm = float(np.linalg.norm(w))
            # a moving camera always runs the rotation (by an angle of 0 when it does not turn), so
            # a frame whose deck happens to stop turning builds no kernel of its own
            self.spins = bool(model.moves) or w_norm > 0
            self.w_norm = opaque(w_norm)
            self.k = [opaque(x) for x in (w / w_norm if w_norm > 0 else w)]
            self.timed = model.moves or model.line_time_s > 0
            # the aperture: decided here, so a pinhole traces the very kernel it traced before
            self.thin_lens = model.aperture_radius_m > 0
            self.focused = self.thin_lens and math.isfinite(model.focus_distance_m)
            self.aperture_radius = opaque(model.aperture_radius_m)
            self.focus_distance = opaque(model.focus_distance_m if self.focused else 1.0)

        def _table_start(self, sx, sy):
            # bilinear in the table's cell holding the film position (float32: a start only)
            gx, gy = sx * self.W, sy * self.H
            i = dr.minimum(mi.UInt32(dr.maximum(dr.floor(gx), 0.0)), self.max_i)
            j = dr.minimum(mi.UInt32(dr.maximum(dr.floor(gy), 0.0)), self.max_j)
            fu, fv = gx - mi.Float(i), gy - mi.Float(j)
            k00 = (j * self.table_w + i) * 2
            k10, k01 = k00 + 2, k00 + 2 * self.table_w
            k11 = k01 + 2
            w00, w10, w01, w11 = (1 - fu) * (1 - fv), fu * (1 - fv), (1 - fu) * fv, fu * fv
            t = self.table
            x = (w00 * dr.gather(mi.Float, t, k00) + w10 * dr.gather(mi.Float, t, k10)
                 + w01 * dr.gather(mi.Float, t, k01) + w11 * dr.gather(mi.Float, t, k11))
            y = (w00 * dr.gather(mi.Float, t, k00 + 1) + w10 * dr.gather(mi.Float, t, k10 + 1)
                 + w01 * dr.gather(mi.Float, t, k01 + 1) + w11 * dr.gather(mi.Float, t, k11 + 1))
            return mi.Float64(x), mi.Float64(y)

        def sample_ray(self, time, sample1, sample2, sample3, active=True):
            # The lens in double precision (float32 rounding alone leaves up to 1e-4 px between a
            # ray and its pixel), then the ray in the variant's float32.
            F64 = mi.Float64
            xd = (F64(sample2.x) * self.W64 - 0.5 - self.cx) / self.fx
            yd = (F64(sample2.y) * self.H64 - 0.5 - self.cy) / self.fy
            if self.table is not None:
                x, y, valid = undistort_newton(xd, yd, self.lens, dr, start=self._table_start(sample2.x, sample2.y),
                                               lens=self.coef, converge=True, first_steps=TABLE_NEWTON_STEPS)
            elif self.distorted:
                x, y, valid = undistort_newton(xd, yd, self.lens, dr, lens=self.coef)
            else:
                x, y, valid = xd, yd, mi.Bool(True)
            n = dr.rsqrt(x * x + y * y + 1.0)
            d = mi.Vector3f(mi.Float(x * n), mi.Float(y * n), mi.Float(n))
            o = mi.Point3f(*self.p0)
            if self.thin_lens:
                # a point of the lens's disk; the ray aims at where the pinhole's ray meets the plane
                # in focus (parallel to it for a lens focused at infinity)
                disk = mi.warp.square_to_uniform_disk_concentric(sample3) * self.aperture_radius
                lens = mi.Vector3f(disk.x, disk.y, 0.0)
                if self.focused:
                    d = dr.normalize(d * (self.focus_distance / d.z) - lens)
            if self.timed:
                row = dr.floor(sample2.y * self.H)
                t = (time / SHUTTER_UNIT - 0.5) * self.exposure + (row - 0.5 * (self.H - 1.0)) * self.line_time
                if self.spins:
                    ang = t * self.w_norm
                    s, cth = dr.sin(ang), dr.cos(ang)
                    kv = mi.Vector3f(*self.k)
                    d = d * cth + dr.cross(kv, d) * s + kv * (dr.dot(kv, d) * (1.0 - cth))
                    if self.thin_lens:
                        lens = lens * cth + dr.cross(kv, lens) * s + kv * (dr.dot(kv, lens) * (1.0 - cth))
                vx, vy, vz = self.v
                R0 = self.R0
                o = mi.Point3f(
                    self.p0[0] + t * (R0[0][0] * vx + R0[0][1] * vy + R0[0][2] * vz),
                    self.p0[1] + t * (R0[1][0] * vx + R0[1][1] * vy + R0[1][2] * vz),
                    self.p0[2] + t * (R0[2][0] * vx + R0[2][1] * vy + R0[2][2] * vz))
            R = self.R0
            dw = mi.Vector3f(R[0][0] * d.x + R[0][1] * d.y + R[0][2] * d.z,
                             R[1][0] * d.x + R[1][1] * d.y + R[1][2] * d.z,
                             R[2][0] * d.x + R[2][1] * d.y + R[2][2] * d.z)
            if self.thin_lens:
                o = o + mi.Vector3f(R[0][0] * lens.x + R[0][1] * lens.y + R[0][2] * lens.z,
                                    R[1][0] * lens.x + R[1][1] * lens.y + R[1][2] * lens.z,
                                    R[2][0] * lens.x + R[2][1] * lens.y + R[2][2] * lens.z)
            ray = mi.Ray3f(o, dw, time, [])
            if self.distorted:
                # a pixel the lens does not image gets a ray of no length: it meets nothing, so the
                # integrator's path there ends at once (traced to the end, it cost the lens ~10 %)
                ray.maxt = dr.select(valid, ray.maxt, 0.0)
            return ray, mi.Spectrum(dr.select(valid, 1.0, 0.0))

        def sample_ray_differential(self, time, sample1, sample2, sample3, active=True):
            ray, weight = self.sample_ray(time, sample1, sample2, sample3, active)
            return mi.RayDifferential3f(ray), weight

        def bbox(self):
            return mi.ScalarBoundingBox3f(mi.ScalarPoint3f(*self.p0_scalar))

        def to_string(self):
            return f"DeckmarkCamera[{self.name}]"

    return DeckmarkCamera
