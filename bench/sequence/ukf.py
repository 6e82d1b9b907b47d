"""The thesis's relative deck-state estimator: an unscented Kalman filter (its chapter 4).

State (eq. 4.3), 12 numbers, SI units:

- ``r``: the deck origin relative to the vehicle (IMU), in the vehicle frame V, ``r_d/v^v`` (m);
- ``Phi``: ``[phi, theta, psi]``, the 3-2-1 Euler angles of ``R_V_D`` (rad), so
  ``R_V_D = Rz(psi) Ry(theta) Rx(phi)`` (deckmark/frames.py);
- ``v``: the deck's velocity relative to the vehicle's, in V, ``R_V_L (v_D - v_V)`` (m/s);
- ``omega_d``: the deck's angular velocity, in D (rad/s).

Time update on each IMU sample (section 4.1.1), with sigma points over the state augmented
by the process noise (Algorithm 1, after Cai and Zhao): the noise is
``[accelerometer, gyro, deck acceleration, deck angular acceleration]`` (12 numbers), so
the covariance is ``v_k = v_IMU + v_ship`` (eq. 4.5): ``v_IMU`` the thesis's eq. 4.4 per
IMU sample, ``v_ship`` from the sea state's wave. The dynamics, with ``omega_v`` the gyro
and ``a_v = f + g_V`` the vehicle's acceleration in V (``g_V`` from the autopilot's
attitude, bench/sequence/imu.py)::

    r'       = v - omega_v x r
    Phi'     = E(Phi) (omega_d - R_D_V omega_v)      (Euler rates of a body rate in D)
    v'       = -omega_v x v + R_V_D a_d - a_v        (a_d: the deck's acceleration, noise, in D)
    omega_d' = alpha_d                               (noise)

held from each sample to the next (zero-order hold) and integrated by the midpoint rule.

The ship-motion noise (deckmark's reading of eq. 4.5; the thesis defers to its references
[5] and [7]): the deck's acceleration is white with a power spectral density such that the
velocity it drives wanders by the wave's velocity amplitude ``A w`` within ``1 / w`` seconds,
``q_a = A^2 w^3`` (m^2/s^3) on every axis, and likewise ``q_alpha = Theta^2 w^3`` with
``Theta`` the larger of the deck's roll and pitch amplitudes; ``w = 2 pi f``. Held over an
IMU step ``dt`` that is a sample variance of ``q / dt``. Sea state 0 leaves a floor.

Measurement update (section 4.1.2): the first six states, ``y = [r, Phi]`` (eq. 4.9),
from the deck pose seen through the camera mount of eqs. 4.6-4.7
(bench/detect/pose.py ``deck_pose_in_vehicle``), noise of eq. 4.10. The measurement is
linear, so the update is the linear Kalman filter's (as the thesis says), Joseph form, with
the yaw/roll innovation wrapped to (-pi, pi].

Initialisation (section 4.3, eqs. 4.11-4.12) and reset: back to ``x0, P0`` after
``reset_after_s`` (about 7 s, section 4.3.1) without a measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from deckmark.errors import DeckmarkError
from deckmark.frames import euler321_to_matrix, matrix_to_euler321

from .imu import THESIS_P_IMU, ImuSamples

N_STATE = 12
N_NOISE = 12
# Thesis eq. 4.11: the deck 2 m ahead of and 2 m below the vehicle, parallel, at rest.
THESIS_X0 = np.array([2.0, 0.0, 2.0] + [0.0] * 9)
# Thesis eq. 4.12.
THESIS_P0 = np.diag(np.concatenate([
    np.full(3, 0.5 ** 2),
    np.radians([15.0, 15.0, 20.0]) ** 2,
    np.full(3, 0.05 ** 2),
    np.full(3, math.radians(2.0) ** 2),
]))
# Thesis eq. 4.10: (0.05 m)^2 on position, (1 deg)^2 on each Euler angle.
THESIS_R = np.diag([0.05 ** 2] * 3 + [math.radians(1.0) ** 2] * 3)
THESIS_RESET_S = 7.0                  # section 4.3.1: "approximately seven seconds"
SHIP_NOISE_FLOOR = 1e-10              # keeps the augmented covariance positive definite at sea state 0
ANGLES = slice(3, 6)


def _skew(w):
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def wrap_angle(a):
    """Angles (rad) to (-pi, pi]."""
    return -((-np.asarray(a, float) + math.pi) % (2 * math.pi) - math.pi)


def state_error(x_true: np.ndarray, x_est: np.ndarray) -> np.ndarray:
    """``x_true - x_est`` with the Euler-angle part wrapped (the thesis's eqs. 5.7-5.8)."""
    e = np.asarray(x_true, float) - np.asarray(x_est, float)
    e[..., ANGLES] = wrap_angle(e[..., ANGLES])
    return e


# ---------------------------------------------------------------------------- sigma points

@dataclass(frozen=True)
class SigmaPoints:
    """Van der Merwe's scaled sigma points: ``2L + 1`` points and their weights.

    ``lambda = alpha^2 (L + kappa) - L``; points ``mean`` and ``mean +- columns of
    sqrt((L + lambda) P)`` (Cholesky); mean weights ``lambda / (L + lambda)`` and
    ``1 / (2 (L + lambda))``, the central covariance weight plus ``1 - alpha^2 + beta``.
    ``alpha = 0.5`` spreads the points 2.45 standard deviations at L = 24 (the Euler angles'
    initial 20 degrees stay well inside +-90 degrees of pitch).
    """

    alpha: float = 0.5
    beta: float = 2.0
    kappa: float = 0.0

    def weights(self, L: int) -> tuple[np.ndarray, np.ndarray, float]:
        lam = self.alpha ** 2 * (L + self.kappa) - L
        Wm = np.full(2 * L + 1, 0.5 / (L + lam))
        Wc = Wm.copy()
        Wm[0] = lam / (L + lam)
        Wc[0] = Wm[0] + 1.0 - self.alpha ** 2 + self.beta
        return Wm, Wc, L + lam

    def points(self, mean: np.ndarray, cov: np.ndarray) -> np.ndarray:
        L = len(mean)
        _, _, scale = self.weights(L)
        S = np.linalg.cholesky(scale * cov)
        return np.vstack([mean, mean + S.T, mean - S.T])


def unscented_predict(x: np.ndarray, P: np.ndarray, Q: np.ndarray, f, sigma: SigmaPoints = SigmaPoints()):
    """Mean and covariance of ``f(x, w)`` for ``x ~ (x, P)``, ``w ~ (0, Q)`` by augmented sigma points.

    ``f`` maps (m, n) states and (m, q) noises to (m, n) states. Exact for a linear ``f``
    (tests/test_sequence_ukf.py checks it against the linear Kalman filter).
    """
    n, q = len(x), len(Q)
    xa = np.concatenate([x, np.zeros(q)])
    Pa = np.zeros((n + q, n + q))
    Pa[:n, :n], Pa[n:, n:] = P, Q
    X = sigma.points(xa, Pa)
    Wm, Wc, _ = sigma.weights(n + q)
    Y = f(X[:, :n], X[:, n:])
    mean = Wm @ Y
    D = Y - mean
    cov = (Wc[:, None] * D).T @ D
    return mean, 0.5 * (cov + cov.T)


def linear_update(x: np.ndarray, P: np.ndarray, y: np.ndarray, H: np.ndarray, R: np.ndarray, innovation=None):
    """The linear Kalman filter's measurement update, Joseph form. Returns x, P, innovation, its covariance."""
    nu = y - H @ x if innovation is None else innovation
    S = H @ P @ H.T + R
    K = np.linalg.solve(S, H @ P).T
    I_KH = np.eye(len(x)) - K @ H
    P_new = I_KH @ P @ I_KH.T + K @ R @ K.T
    return x + K @ nu, 0.5 * (P_new + P_new.T), nu, S


# ---------------------------------------------------------------------------- the deck model

def _euler_rate_matrix(phi, theta):
    """E (m, 3, 3): Euler rates [phi', theta', psi'] = E body rate [p, q, r] (3-2-1)."""
    sp, cp, ct, tt = np.sin(phi), np.cos(phi), np.cos(theta), np.tan(theta)
    E = np.zeros(phi.shape + (3, 3))
    E[..., 0, 0] = 1.0
    E[..., 0, 1], E[..., 0, 2] = sp * tt, cp * tt
    E[..., 1, 1], E[..., 1, 2] = cp, -sp
    E[..., 2, 1], E[..., 2, 2] = sp / ct, cp / ct
    return E


def _rotations(Phi):
    """R_V_D (m, 3, 3) of 3-2-1 angles [phi, theta, psi] (m, 3)."""
    phi, theta, psi = Phi[:, 0], Phi[:, 1], Phi[:, 2]
    c1, s1, c2, s2, c3, s3 = np.cos(psi), np.sin(psi), np.cos(theta), np.sin(theta), np.cos(phi), np.sin(phi)
    R = np.empty((len(Phi), 3, 3))
    R[:, 0, 0], R[:, 0, 1], R[:, 0, 2] = c1 * c2, c1 * s2 * s3 - s1 * c3, c1 * s2 * c3 + s1 * s3
    R[:, 1, 0], R[:, 1, 1], R[:, 1, 2] = s1 * c2, s1 * s2 * s3 + c1 * c3, s1 * s2 * c3 - c1 * s3
    R[:, 2, 0], R[:, 2, 1], R[:, 2, 2] = -s2, c2 * s3, c2 * c3
    return R


def deck_dynamics(X: np.ndarray, W: np.ndarray, accel: np.ndarray, gyro: np.ndarray, g_V: np.ndarray) -> np.ndarray:
    """Time derivative of states X (m, 12) under noises W (m, 12) for one IMU sample."""
    r, Phi, v, wd = X[:, 0:3], X[:, 3:6], X[:, 6:9], X[:, 9:12]
    wv = gyro - W[:, 3:6]
    a_v = accel - W[:, 0:3] + g_V
    R_VD = _rotations(Phi)
    w_rel = wd - np.einsum("mji,mj->mi", R_VD, wv)
    dPhi = np.einsum("mij,mj->mi", _euler_rate_matrix(Phi[:, 0], Phi[:, 1]), w_rel)
    dr = v - np.cross(wv, r)
    dv = -np.cross(wv, v) + np.einsum("mij,mj->mi", R_VD, W[:, 6:9]) - a_v
    return np.hstack([dr, dPhi, dv, W[:, 9:12]])


def step(X: np.ndarray, W: np.ndarray, accel, gyro, g_V, dt: float) -> np.ndarray:
    """States after ``dt`` seconds with the sample held, midpoint rule."""
    k1 = deck_dynamics(X, W, accel, gyro, g_V)
    return X + dt * deck_dynamics(X + 0.5 * dt * k1, W, accel, gyro, g_V)


def ship_noise(wave=None) -> tuple[float, float]:
    """Power spectral densities ``(q_a, q_alpha)`` of the deck's acceleration and angular acceleration.

    ``q_a = A^2 w^3`` (m^2/s^3), ``q_alpha = Theta^2 w^3`` (rad^2/s^3), ``w = 2 pi f``, of a
    render/seastate.py ``WaveCondition`` (model scale, the thesis's tables); see the module
    notes. None or a calm row gives the floor.
    """
    if wave is None or wave.kind == "none":
        return 0.0, 0.0
    w = 2 * math.pi * wave.frequency_hz
    theta = math.radians(max(wave.roll_amplitude_deg or 0.0, wave.pitch_amplitude_deg or 0.0))
    return wave.amplitude_m ** 2 * w ** 3, theta ** 2 * w ** 3


def measurement_from_pose(T_V_D: np.ndarray) -> np.ndarray:
    """``y = [r_d/v^v, phi, theta, psi]`` (eq. 4.9) of a deck pose in the vehicle frame."""
    T = np.asarray(T_V_D, float)
    yaw, pitch, roll = matrix_to_euler321(T[:3, :3])
    return np.array([*T[:3, 3], roll, pitch, yaw])


def pose_from_state(x: np.ndarray) -> np.ndarray:
    """T_V_D of a state's first six numbers."""
    T = np.eye(4)
    T[:3, :3] = euler321_to_matrix(x[5], x[4], x[3])
    T[:3, 3] = x[:3]
    return T


# ---------------------------------------------------------------------------- the filter

@dataclass
class DeckUkf:
    """The chapter-4 filter, one instance per sequence; its state can be saved and restored.

    Parameters
    ----------
    imu_covariance : (6, 6)
        Per-sample IMU noise, eq. 4.4.
    wave : WaveCondition or None
        The sea state the process noise is scaled by (eq. 4.5).
    measurement_noise : (6, 6)
        Eq. 4.10 (a joint-array pose could be given a smaller one).
    x0, P0 : initial state and covariance, eqs. 4.11-4.12.
    reset_after_s : float or None
        Reset to ``x0, P0`` after this long without a measurement (section 4.3.1).
    gate_probability : float or None
        If given, a measurement whose squared Mahalanobis innovation exceeds the chi-square
        quantile (6 degrees of freedom) is refused, while locked: an option the thesis did
        not use (false positives pulled its estimate, section 4.2).
    """

    imu_covariance: np.ndarray = field(default_factory=lambda: THESIS_P_IMU.copy())
    wave: object = None
    measurement_noise: np.ndarray = field(default_factory=lambda: THESIS_R.copy())
    x0: np.ndarray = field(default_factory=lambda: THESIS_X0.copy())
    P0: np.ndarray = field(default_factory=lambda: THESIS_P0.copy())
    reset_after_s: float | None = THESIS_RESET_S
    gate_probability: float | None = None
    sigma: SigmaPoints = field(default_factory=SigmaPoints)

    def __post_init__(self):
        self.x = np.array(self.x0, float)
        self.P = np.array(self.P0, float)
        if self.x.shape != (N_STATE,) or self.P.shape != (N_STATE, N_STATE):
            raise DeckmarkError("expected a 12-number state and a 12x12 covariance (eq. 4.3)", field="ukf.x0")
        self.t_s: float | None = None
        self.last_measurement_s: float | None = None
        self.resets = 0
        self._input = None

    # -- state that a sequence part hands to the next (plain numbers, JSON-able)
    def state_dict(self) -> dict:
        return {"x": self.x.tolist(), "P": self.P.tolist(), "t_s": self.t_s,
                "last_measurement_s": self.last_measurement_s, "resets": self.resets,
                "input": None if self._input is None else [list(map(float, a)) for a in self._input]}

    def load_state(self, d: dict) -> None:
        self.x, self.P = np.array(d["x"], float), np.array(d["P"], float)
        self.t_s, self.last_measurement_s, self.resets = d["t_s"], d["last_measurement_s"], d["resets"]
        self._input = None if d["input"] is None else tuple(np.array(a, float) for a in d["input"])

    @property
    def locked(self) -> bool:
        return self.last_measurement_s is not None

    def process_noise(self, dt: float) -> np.ndarray:
        """Per-step noise covariance: eq. 4.4's IMU part and the sea state's (eq. 4.5)."""
        q_a, q_alpha = ship_noise(self.wave)
        Q = np.zeros((N_NOISE, N_NOISE))
        Q[:6, :6] = self.imu_covariance
        Q[6:9, 6:9] = np.eye(3) * max(q_a / dt, SHIP_NOISE_FLOOR)
        Q[9:12, 9:12] = np.eye(3) * max(q_alpha / dt, SHIP_NOISE_FLOOR)
        return Q

    def _propagate(self, t_s: float) -> None:
        if self.t_s is None:
            self.t_s = t_s
            return
        dt = t_s - self.t_s
        if dt < -1e-12:
            raise DeckmarkError(f"time went back from {self.t_s} s to {t_s} s", field="ukf.t_s")
        if dt > 1e-12 and self._input is not None:
            accel, gyro, g_V = self._input
            self.x, self.P = unscented_predict(
                self.x, self.P, self.process_noise(dt),
                lambda X, W: step(X, W, accel, gyro, g_V, dt), self.sigma)
            self.x[ANGLES] = wrap_angle(self.x[ANGLES])
        self.t_s = max(self.t_s, t_s)
        if (self.reset_after_s is not None and self.last_measurement_s is not None
                and self.t_s - self.last_measurement_s > self.reset_after_s):
            self.reset()

    def reset(self) -> None:
        """Back to eqs. 4.11-4.12, unlocked (section 4.3.1)."""
        self.x, self.P = np.array(self.x0, float), np.array(self.P0, float)
        self.last_measurement_s = None
        self.resets += 1

    def imu(self, t_s: float, accel_mps2, gyro_rps, gravity_V_mps2) -> None:
        """Time update to ``t_s`` on the previous sample, then hold this one (section 4.1.1)."""
        self._propagate(float(t_s))
        self._input = (np.asarray(accel_mps2, float), np.asarray(gyro_rps, float),
                       np.asarray(gravity_V_mps2, float))

    def measure(self, t_s: float, y: np.ndarray) -> bool:
        """Measurement update on ``y = [r, Phi]`` taken at ``t_s``; False if the gate refused it.

        The state is updated where it stands, at the latest IMU sample (within one IMU period,
        5 ms, of ``t_s``): the thesis's filter predicted only when an IMU sample arrived
        (section 4.1.1). Propagating to ``t_s`` instead would split an IMU sample's held noise
        into two independent draws and understate the covariance.
        """
        if self.t_s is None:
            self.t_s = float(t_s)
        if self.reset_after_s is not None and self.locked and float(t_s) - self.last_measurement_s > self.reset_after_s:
            self.reset()
        H = np.hstack([np.eye(6), np.zeros((6, 6))])
        nu = np.asarray(y, float) - self.x[:6]
        nu[3:6] = wrap_angle(nu[3:6])
        if self.gate_probability is not None and self.locked:
            S = self.P[:6, :6] + self.measurement_noise
            if float(nu @ np.linalg.solve(S, nu)) > stats.chi2.ppf(self.gate_probability, 6):
                return False
        self.x, self.P, _, _ = linear_update(self.x, self.P, None, H, self.measurement_noise, innovation=nu)
        self.x[ANGLES] = wrap_angle(self.x[ANGLES])
        self.last_measurement_s = float(t_s)
        return True

    def nees(self, x_true: np.ndarray) -> float:
        """Normalised estimation error squared ``e^T P^-1 e`` (chi-square, 12 dof, when consistent)."""
        e = state_error(x_true, self.x)
        return float(e @ np.linalg.solve(self.P, e))


def true_state(motion, i: int | None = None) -> np.ndarray:
    """The eq. 4.3 state of a trajectory's MotionState (bench/sequence/trajectory.py), (n, 12)."""
    R_VL = np.transpose(motion.R_L_V, (0, 2, 1))
    r = np.einsum("nij,nj->ni", R_VL, motion.p_L_D - motion.p_L_V)
    v = np.einsum("nij,nj->ni", R_VL, motion.v_L_D - motion.v_L_V)
    R_VD = R_VL @ motion.R_L_D
    Phi = np.array([[e[2], e[1], e[0]] for e in map(matrix_to_euler321, R_VD)])
    x = np.hstack([r, Phi, v, motion.omega_D])
    return x if i is None else x[i]


def run_filter(ukf: DeckUkf, imu: ImuSamples, meas_t_s: np.ndarray, meas_y: np.ndarray,
               report_t_s: np.ndarray | None = None):
    """Feed IMU samples and measurements in time order; the estimate at each report time.

    A measurement is a row of ``meas_y`` (NaN rows are dropouts: no update). Returns
    ``(x (m, 12), P (m, 12, 12), updated (m,) bool)`` at the report times (the measurement
    times by default), taken after that instant's update: the estimate as of the latest IMU
    sample, as a real-time filter would give it.
    """
    meas_t_s = np.asarray(meas_t_s, float)
    report = meas_t_s if report_t_s is None else np.asarray(report_t_s, float)
    events = [(t, 0, k) for k, t in enumerate(imu.t_s)] + [(t, 1, k) for k, t in enumerate(meas_t_s)]
    events += [(t, 2, k) for k, t in enumerate(report)]
    events.sort()
    xs, Ps, upd = np.empty((len(report), N_STATE)), np.empty((len(report), N_STATE, N_STATE)), np.zeros(len(report), bool)
    last_update = {}
    for t, kind, k in events:
        if kind == 0:
            ukf.imu(t, imu.accel_mps2[k], imu.gyro_rps[k], imu.gravity_V_mps2[k])
        elif kind == 1:
            if np.all(np.isfinite(meas_y[k])):
                last_update[t] = ukf.measure(t, meas_y[k])
        else:
            xs[k], Ps[k], upd[k] = ukf.x, ukf.P, last_update.get(t, False)
    return xs, Ps, upd
