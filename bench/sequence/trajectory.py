"""Vehicle trajectories over a moving deck: hover, straight descent, tau-guided descent.

Frames (deckmark/frames.py): the level frame L is fixed to the ship's mean motion, x bow,
y starboard, z down (render/geometry.py's L); the deck frame D moves in L by the sea state's
roll, pitch and heave (render/seastate.py); the vehicle frame V is front-right-down with its
origin at the IMU.

Every motion is a closed form with closed-form derivatives (sums of sinusoids, powers), so
the simulated IMU (bench/sequence/imu.py) is consistent with the trajectory to rounding.
The deck's derivatives are central differences of render/seastate.py's motion.

The vehicle's attitude follows from its acceleration, as a multirotor's does: its thrust
axis (body -z) lies along the specific force ``a - g`` and its heading is held but for the
sway's yaw (``Sway.sigma_yaw_deg``). So hover sway tilts and turns it, and a tau descent's
deceleration tilts it too.

Tau guidance (Lee's general tau theory, the thesis's reference [7], Holmes 2017): the gap
``x`` to the touchdown point closes with a constant ``tau_dot = k``, where ``tau = x / x_dot``.
Then ``x(t) = x0 (1 + k t / tau0)^(1/k)`` with ``tau0 < 0``; touchdown is at
``t = -tau0 / k``; the closing speed goes to zero there for ``0 < k < 1`` and the
deceleration too for ``0 < k < 0.5`` (``k = 0.5`` is a constant deceleration). The thesis
does not print its ``k``; ``TAU_DOT`` is deckmark's default, stated here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.frames import make_T, euler321_to_matrix
from deckmark.render.seastate import WaveCondition, condition_motion

GRAVITY_MPS2 = 9.80665              # standard gravity, along +z of L (z down)
THESIS_FRAME_RATE_HZ = 48.0         # the thesis camera's frame rate (JeVois A33, chapter 3)
TAU_DOT = 0.4                       # deckmark's default constant tau dot, inside (0, 0.5)
_DECK_DIFF_STEP_S = 1e-3            # central-difference step for the deck's derivatives


def frame_times(duration_s: float, *, rate_hz: float = THESIS_FRAME_RATE_HZ, stride: int = 1) -> np.ndarray:
    """Times (s) of every ``stride``-th camera frame in ``[0, duration_s]``.

    A stride of 4 at 48 Hz keeps every fourth frame (12 Hz): cheaper runs, same timing.
    """
    if not rate_hz > 0:
        raise DeckmarkError(f"expected a positive frame rate, got {rate_hz!r}", field="trajectory.rate_hz")
    if isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or stride < 1:
        raise DeckmarkError(f"expected a positive whole stride, got {stride!r}", field="trajectory.stride")
    if not duration_s >= 0:
        raise DeckmarkError(f"expected a duration of at least 0 s, got {duration_s!r}", field="trajectory.duration_s")
    n = int(math.floor(duration_s * rate_hz / stride + 1e-9)) + 1
    return np.arange(n) * (stride / rate_hz)


@dataclass(frozen=True)
class Sway:
    """Hover sway: a band-limited random displacement, a sum of sinusoids per axis.

    Each axis is ``sum_j a sin(2 pi f_j t + phi_j)`` with ``components`` frequencies spread
    evenly (each placed at random in its band) over ``band_hz`` and equal amplitudes
    ``a = sigma sqrt(2 / components)``, so the axis's RMS displacement is ``sigma_m``.
    Phases and frequency offsets come from ``seed``. The default, a few centimetres at
    0.05-0.5 Hz, is deckmark's model of a position-controlled multirotor in still air; the
    thesis does not characterise its vehicle's sway.

    Yaw sway is a fourth such sum, in degrees, added to the held heading: RMS ``sigma_yaw_deg``
    over the same band, its frequencies and phases drawn after the three axes' (so a yaw
    sigma leaves their draws as they were). The thesis's hover flights held heading with the
    motion-capture heading fused in PX4's EKF (its section 5.2.1, 5.3.2) and give no figure
    for what was left; 1 degree RMS is deckmark's stated choice for such a heading hold.
    The attitude takes the swaying heading as its 3-2-1 yaw, so the gyro (bench/sequence/imu.py)
    measures its rate.

    Parameters
    ----------
    sigma_m : RMS displacement along x, y, z of L (m).
    band_hz : the band the frequencies lie in (Hz), low and high.
    components : sinusoids per axis.
    sigma_yaw_deg : RMS of the heading's sway (degrees).
    seed : draws the frequencies in their bins and the phases.
    """

    sigma_m: tuple[float, float, float] = (0.04, 0.04, 0.02)
    band_hz: tuple[float, float] = (0.05, 0.5)
    components: int = 8
    sigma_yaw_deg: float = 1.0
    seed: int = 0

    def __post_init__(self):
        if len(self.sigma_m) != 3 or any(not s >= 0 for s in self.sigma_m):
            raise DeckmarkError(f"expected three RMS displacements of at least 0 m, got {self.sigma_m!r}",
                                field="trajectory.sway.sigma_m")
        lo, hi = self.band_hz
        if not 0 < lo < hi:
            raise DeckmarkError(f"expected a band 0 < low < high Hz, got {self.band_hz!r}",
                                field="trajectory.sway.band_hz")
        if self.components < 1:
            raise DeckmarkError(f"expected at least one component, got {self.components!r}",
                                field="trajectory.sway.components")
        if not (isinstance(self.sigma_yaw_deg, (int, float)) and self.sigma_yaw_deg >= 0):
            raise DeckmarkError(f"expected an RMS yaw of at least 0 degrees, got {self.sigma_yaw_deg!r}",
                                field="trajectory.sway.sigma_yaw_deg")

    def _terms(self):
        """Angular frequencies (rad/s), phases and amplitudes of x, y, z (m) and yaw (rad), each (4, n)."""
        rng = np.random.default_rng(self.seed)
        lo, hi = self.band_hz
        width = (hi - lo) / self.components
        bins = np.arange(self.components)[None, :]
        freqs = lo + width * (bins + rng.uniform(0, 1, (3, self.components)))
        phases = rng.uniform(0, 2 * math.pi, (3, self.components))
        # yaw's draws after the axes', so that adding it left the axes' sway unchanged
        freqs = np.vstack([freqs, lo + width * (bins + rng.uniform(0, 1, (1, self.components)))])
        phases = np.vstack([phases, rng.uniform(0, 2 * math.pi, (1, self.components))])
        sigma = np.array([*map(float, self.sigma_m), math.radians(self.sigma_yaw_deg)])
        amps = sigma[:, None] * math.sqrt(2.0 / self.components)
        return 2 * math.pi * freqs, phases, np.broadcast_to(amps, freqs.shape)

    def _sums(self, t):
        t = np.atleast_1d(np.asarray(t, float))
        w, phi, a = self._terms()
        arg = t[:, None, None] * w[None] + phi[None]
        return ((a * np.sin(arg)).sum(-1), (a * w * np.cos(arg)).sum(-1), (-a * w ** 2 * np.sin(arg)).sum(-1))

    def at(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Displacement (m), velocity (m/s) and acceleration (m/s^2) in L, each (n, 3)."""
        p, v, a = self._sums(t)
        return p[:, :3], v[:, :3], a[:, :3]

    def yaw(self, t) -> np.ndarray:
        """The heading's sway (rad), (n,)."""
        return self._sums(t)[0][:, 3]


NO_SWAY = Sway(sigma_m=(0.0, 0.0, 0.0), sigma_yaw_deg=0.0)


@dataclass(frozen=True)
class MotionState:
    """A vehicle and deck state at n instants, everything in SI units.

    ``p_L_V``, ``v_L_V``, ``a_L_V``: the vehicle (IMU) position, velocity and acceleration in
    L, (n, 3). ``R_L_V``: its attitude (n, 3, 3). ``omega_V``: its angular velocity in V
    (rad/s, (n, 3)). ``p_L_D``, ``v_L_D``, ``a_L_D``, ``R_L_D``, ``omega_D``: the same of the
    deck frame (angular velocity in D).
    """

    t_s: np.ndarray
    p_L_V: np.ndarray
    v_L_V: np.ndarray
    a_L_V: np.ndarray
    R_L_V: np.ndarray
    omega_V: np.ndarray
    p_L_D: np.ndarray
    v_L_D: np.ndarray
    a_L_D: np.ndarray
    R_L_D: np.ndarray
    omega_D: np.ndarray

    def T_L_V(self, i: int) -> np.ndarray:
        return make_T(self.R_L_V[i], self.p_L_V[i])

    def T_L_D(self, i: int) -> np.ndarray:
        return make_T(self.R_L_D[i], self.p_L_D[i])

    def T_V_D(self, i: int) -> np.ndarray:
        """The relative deck pose the thesis estimates (its eq. 4.3's first six states)."""
        return np.linalg.solve(self.T_L_V(i), self.T_L_D(i))

    def camera_motion(self, T_V_C: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """T_L_C (n, 4, 4), velocity (m/s) and angular velocity (rad/s) in the camera frame, (n, 3).

        What render/camera_sensor.py's RayModel takes frame by frame for its rolling shutter
        and motion blur (``velocity_cam_mps``, ``angular_velocity_cam_rps``).
        """
        R_V_C, r_V_C = np.asarray(T_V_C, float)[:3, :3], np.asarray(T_V_C, float)[:3, 3]
        R_L_C = self.R_L_V @ R_V_C
        p_L_C = self.p_L_V + np.einsum("nij,j->ni", self.R_L_V, r_V_C)
        v_L_C = self.v_L_V + np.einsum("nij,nj->ni", self.R_L_V, np.cross(self.omega_V, r_V_C))
        T = np.repeat(np.eye(4)[None], len(self.t_s), axis=0)
        T[:, :3, :3], T[:, :3, 3] = R_L_C, p_L_C
        v_C = np.einsum("nji,nj->ni", R_L_C, v_L_C)
        w_C = self.omega_V @ R_V_C
        return T, v_C, w_C


def _deck_state(wave: WaveCondition | None, t: np.ndarray, seed: int):
    """Deck pose in L and its derivatives (central differences of the sea state's motion)."""
    n = len(t)
    if wave is None or wave.kind == "none":
        z = np.zeros((n, 3))
        return z, z.copy(), z.copy(), np.repeat(np.eye(3)[None], n, 0), z.copy()
    h = _DECK_DIFF_STEP_S
    m = [condition_motion(wave, t + d, seed=seed) for d in (-h, 0.0, h)]
    p = [np.stack([np.zeros(n), np.zeros(n), -mm.heave_m], axis=1) for mm in m]
    R = [np.stack([euler321_to_matrix(0.0, pi, ro) for pi, ro in zip(mm.pitch_rad, mm.roll_rad)]) for mm in m]
    v = (p[2] - p[0]) / (2 * h)
    a = (p[2] - 2 * p[1] + p[0]) / h ** 2
    # omega in D from R^T dR/dt, the skew part (antisymmetrised against rounding)
    W = np.einsum("nji,njk->nik", R[1], (R[2] - R[0]) / (2 * h))
    omega = 0.5 * np.stack([W[:, 2, 1] - W[:, 1, 2], W[:, 0, 2] - W[:, 2, 0], W[:, 1, 0] - W[:, 0, 1]], axis=1)
    return p[1], v, a, R[1], omega


def _attitude_from_force(a_L: np.ndarray, heading_rad) -> np.ndarray:
    """R_L_V with body -z along the specific force and the given 3-2-1 yaw (rad, scalar or (n,)), (n, 3, 3)."""
    f = a_L - np.array([0.0, 0.0, GRAVITY_MPS2])
    z_b = -f / np.linalg.norm(f, axis=1, keepdims=True)
    # body x perpendicular to the heading's horizontal right-hand axis: the 3-2-1 yaw is the heading
    psi = np.broadcast_to(np.asarray(heading_rad, float), (len(a_L),))
    y_c = np.stack([-np.sin(psi), np.cos(psi), np.zeros_like(psi)], axis=1)
    x_b = np.cross(y_c, z_b)
    x_b /= np.linalg.norm(x_b, axis=1, keepdims=True)
    y_b = np.cross(z_b, x_b)
    return np.stack([x_b, y_b, z_b], axis=2)


@dataclass(frozen=True)
class Trajectory:
    """A vehicle path over the deck; subclasses give the path, this class the rest.

    Parameters
    ----------
    wave : WaveCondition or None
        The deck's motion (a thesis table row, render/seastate.py); None for a still deck.
    heading_deg : float
        The vehicle's mean heading in L (degrees; 0: facing the bow), held but for the sway's yaw.
    sway : Sway
        Hover sway added to the path and its heading.
    wave_seed : int
        The irregular sea's phases (render/seastate.py's ``seed``).
    """

    wave: WaveCondition | None = None
    heading_deg: float = 0.0
    sway: Sway = field(default_factory=Sway)
    wave_seed: int = 0

    duration_s: float = 0.0

    def path(self, t: np.ndarray, deck: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raise NotImplementedError

    def _sway_weight(self, t: np.ndarray):
        """Scale of the sway over time and its two derivatives (1 unless a subclass fades it)."""
        one = np.ones_like(t)
        return one, 0 * one, 0 * one

    def _vehicle(self, t: np.ndarray):
        """The deck's state and the vehicle's position, velocity and acceleration in L (path plus sway)."""
        deck = _deck_state(self.wave, t, self.wave_seed)
        p, v, a = self.path(t, deck)
        sp, sv, sa = self.sway.at(t)
        w, wd, wdd = (x[:, None] for x in self._sway_weight(t))
        return deck, p + w * sp, v + wd * sp + w * sv, a + wdd * sp + 2 * wd * sv + w * sa

    def heading(self, t) -> np.ndarray:
        """The vehicle's 3-2-1 yaw in L (rad), (n,): the held heading plus the sway's yaw, faded as the sway is."""
        t = np.atleast_1d(np.asarray(t, float))
        return math.radians(self.heading_deg) + self._sway_weight(t)[0] * self.sway.yaw(t)

    def at(self, time_s) -> MotionState:
        """The vehicle and deck state at the given times (s)."""
        t = np.atleast_1d(np.asarray(time_s, float))
        deck, p, v, a = self._vehicle(t)
        R = _attitude_from_force(a, self.heading(t))
        omega = self._body_rate(t, R)
        return MotionState(t, p, v, a, R, omega, *deck)

    def _body_rate(self, t: np.ndarray, R0: np.ndarray, h: float = 1e-5) -> np.ndarray:
        """omega_V from R^T dR/dt by central differences of the closed-form attitude."""
        Rm, Rp = (_attitude_from_force(self._vehicle(t + d)[3], self.heading(t + d)) for d in (-h, h))
        W = np.einsum("nji,njk->nik", R0, (Rp - Rm) / (2 * h))
        return 0.5 * np.stack([W[:, 2, 1] - W[:, 1, 2], W[:, 0, 2] - W[:, 2, 0], W[:, 1, 0] - W[:, 0, 1]], axis=1)

    def frame_times(self, *, rate_hz: float = THESIS_FRAME_RATE_HZ, stride: int = 1) -> np.ndarray:
        return frame_times(self.duration_s, rate_hz=rate_hz, stride=stride)


def _vec3(x, name: str) -> np.ndarray:
    a = np.asarray(x, float).reshape(-1)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise DeckmarkError(f"expected three finite coordinates in metres, got {x!r}", field=f"trajectory.{name}")
    return a


@dataclass(frozen=True)
class Hover(Trajectory):
    """Hold a point of L (metres, z down: ``(0, 0, -2)`` is 2 m above the deck's mean) plus sway."""

    point_m: tuple[float, float, float] = (0.0, 0.0, -2.0)

    def path(self, t, deck):
        p = np.broadcast_to(_vec3(self.point_m, "point_m"), (len(t), 3)).copy()
        return p, np.zeros_like(p), np.zeros_like(p)


@dataclass(frozen=True)
class Straight(Trajectory):
    """Constant velocity from ``start_m`` to ``end_m`` (points of L) over ``duration_s``, plus sway."""

    start_m: tuple[float, float, float] = (0.0, 0.0, -3.0)
    end_m: tuple[float, float, float] = (0.0, 0.0, -0.5)

    def path(self, t, deck):
        if not self.duration_s > 0:
            raise DeckmarkError(f"expected a positive duration, got {self.duration_s!r}",
                                field="trajectory.duration_s")
        p0, p1 = _vec3(self.start_m, "start_m"), _vec3(self.end_m, "end_m")
        v = (p1 - p0) / self.duration_s
        p = p0 + np.outer(t, v)
        return p, np.broadcast_to(v, p.shape).copy(), np.zeros_like(p)


@dataclass(frozen=True)
class TauDescent(Trajectory):
    """Tau-guided descent to touchdown on the moving deck, constant tau dot.

    The gap vector from the touchdown point (the deck origin, ``touchdown_height_m`` above
    it along L's vertical: where the IMU sits when the skids touch) to the vehicle closes as
    ``gap(t) = gap0 s(t)``, ``s(t) = (1 + k t / tau0)^(1/k)``, ``tau0 = -k duration_s``: every
    axis's tau is ``tau0 + k t`` (the axes are tau-coupled with ratio 1) and all reach zero at
    ``t = duration_s``. The touchdown point heaves with the deck, so the relative gap, not the
    vehicle, follows the closed form. Sway, yaw included, fades with ``s(t)`` (none at touchdown).

    Parameters
    ----------
    start_m : the vehicle's position in L at t = 0 (m).
    tau_dot : k, in (0, 1); (0, 0.5) for a touchdown at zero speed and zero deceleration.
    duration_s : time to touchdown (s).
    touchdown_point_m : (x, y) of the touchdown point on the deck, in D (m; x to the bow, y to
        starboard, the array's centre at the origin). It rolls and pitches with the deck. The
        default (0, 0) lands on the array's centre, where a camera looking ahead and down has
        the array behind its view for the last few decimetres; a point aft of the array keeps
        it in view to touchdown.
    """

    start_m: tuple[float, float, float] = (-1.0, 0.0, -2.5)
    tau_dot: float = TAU_DOT
    touchdown_height_m: float = 0.2
    touchdown_point_m: tuple[float, float] = (0.0, 0.0)

    @property
    def tau0_s(self) -> float:
        return -self.tau_dot * self.duration_s

    def _check(self):
        if not 0 < self.tau_dot < 1:
            raise DeckmarkError(f"expected a tau dot in (0, 1), got {self.tau_dot!r}", field="trajectory.tau_dot")
        if not self.duration_s > 0:
            raise DeckmarkError(f"expected a positive duration, got {self.duration_s!r}",
                                field="trajectory.duration_s")

    def gap_scale(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s(t), s'(t), s''(t) of the closed form (after touchdown: 0)."""
        self._check()
        k, T = self.tau_dot, self.duration_s
        u = np.clip(1.0 - np.asarray(t, float) / T, 0.0, None)
        e = 1.0 / k
        s = u ** e
        sd = -(e / T) * u ** (e - 1)
        with np.errstate(divide="ignore"):
            sdd = np.where(u > 0, (e * (e - 1) / T ** 2) * u ** (e - 2), 0.0 if e > 2 else np.inf)
        return s, sd, sdd

    def _target(self, t, deck):
        p_D, v_D, a_D = deck[0], deck[1], deck[2]
        up = np.array([0.0, 0.0, -self.touchdown_height_m])
        q, qd, qdd = self._point_on_deck(np.asarray(t, float))
        return p_D + q + up, v_D + qd, a_D + qdd

    def _point_on_deck(self, t: np.ndarray):
        """R_D o in L and its two time derivatives (central differences, as the deck's own)."""
        o = np.zeros(3)
        try:
            o[:2] = np.asarray(self.touchdown_point_m, float).reshape(2)
        except (TypeError, ValueError):     # null, text, or not two numbers
            raise DeckmarkError(f"expected [x, y] in metres, got {self.touchdown_point_m!r}",
                                field="trajectory.touchdown_point_m") from None
        if not np.all(np.isfinite(o)):
            raise DeckmarkError(f"expected finite [x, y] in metres, got {self.touchdown_point_m!r}",
                                field="trajectory.touchdown_point_m")
        zero = np.zeros((len(t), 3))
        if not o.any():
            return zero, zero.copy(), zero.copy()
        h = _DECK_DIFF_STEP_S
        q = [_deck_state(self.wave, t + d, self.wave_seed)[3] @ o for d in (-h, 0.0, h)]
        return q[1], (q[2] - q[0]) / (2 * h), (q[2] - 2 * q[1] + q[0]) / h ** 2

    def path(self, t, deck):
        pt, vt, at = self._target(t, deck)
        pt0 = self._target(np.zeros(1), _deck_state(self.wave, np.zeros(1), self.wave_seed))[0][0]
        gap0 = _vec3(self.start_m, "start_m") - pt0
        s, sd, sdd = self.gap_scale(t)
        return pt + np.outer(s, gap0), vt + np.outer(sd, gap0), at + np.outer(sdd, gap0)

    def _sway_weight(self, t):
        return self.gap_scale(t)


KINDS = {"hover": Hover, "straight": Straight, "tau": TauDescent}
