"""The vehicle's IMU, simulated from a trajectory: accelerometer and gyro at 200 Hz.

The thesis's flight controller sent acceleration and angular velocity at 200 Hz (received
at about 185 Hz, section 4.1.1); its noise covariance, from 1500 samples on a still bench,
is eq. 4.4 (``P_IMU``). Each sample here is the truth of bench/sequence/trajectory.py plus
white noise of that covariance, plus, as options, a constant bias and a bias random walk.

The accelerometer measures the specific force in the vehicle frame,
``f_V = R_L_V^T (a_L - g_L)`` (g along +z of L, z down), the gyro ``omega_V``. The estimator
also needs gravity's direction in V to turn the specific force into an acceleration; the
thesis's flight controller estimates its own roll and pitch, and this module hands on the
true ones with an optional noise (``attitude_sigma_deg``, 0 by default: the autopilot's
attitude error is not characterised in the thesis).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.frames import euler321_to_matrix, matrix_to_euler321
from deckmark.bench.sequence.trajectory import GRAVITY_MPS2, Trajectory

IMU_RATE_HZ = 200.0
# Thesis eq. 4.4: variances of the accelerometer (m^2/s^4, x y z) and the gyro (rad^2/s^2).
THESIS_P_IMU = np.diag([0.00093, 0.00095, 0.00012, 0.022, 0.029, 0.023])


@dataclass(frozen=True)
class ImuModel:
    """Noise, bias and bias walk of the simulated IMU.

    Parameters
    ----------
    covariance : (6, 6) array
        White-noise covariance of one sample, accelerometer (m^2/s^4) then gyro
        (rad^2/s^2); the thesis's eq. 4.4 by default.
    accel_bias_mps2, gyro_bias_rps : three floats
        Constant biases at t = 0.
    accel_bias_walk, gyro_bias_walk : float
        Bias random-walk densities, m/s^2/sqrt(s) and rad/s/sqrt(s): the bias's standard
        deviation grows as ``walk sqrt(t)``. 0 by default.
    attitude_sigma_deg : float
        Noise on the roll and pitch the autopilot reports (degrees, one sigma per sample).
    rate_hz : float
    """

    covariance: np.ndarray = field(default_factory=lambda: THESIS_P_IMU.copy())
    accel_bias_mps2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gyro_bias_rps: tuple[float, float, float] = (0.0, 0.0, 0.0)
    accel_bias_walk: float = 0.0
    gyro_bias_walk: float = 0.0
    attitude_sigma_deg: float = 0.0
    rate_hz: float = IMU_RATE_HZ

    def __post_init__(self):
        C = np.asarray(self.covariance, float)
        if C.shape != (6, 6) or not np.allclose(C, C.T) or np.any(np.linalg.eigvalsh(C) < -1e-15):
            raise DeckmarkError("expected a symmetric positive semi-definite 6x6 covariance", field="imu.covariance")
        if not self.rate_hz > 0:
            raise DeckmarkError(f"expected a positive rate, got {self.rate_hz!r}", field="imu.rate_hz")
        for name in ("accel_bias_walk", "gyro_bias_walk", "attitude_sigma_deg"):
            if not getattr(self, name) >= 0:
                raise DeckmarkError(f"expected at least 0, got {getattr(self, name)!r}", field=f"imu.{name}")


NOISELESS = ImuModel(covariance=np.zeros((6, 6)))


@dataclass(frozen=True)
class ImuSamples:
    """IMU samples, one row per sample (SI units, vehicle frame).

    ``accel_mps2`` and ``gyro_rps`` are what the sensor reports; ``gravity_V_mps2`` is gravity
    in V from the autopilot's roll and pitch; ``accel_bias_mps2`` and ``gyro_bias_rps`` the
    true biases at each sample (for scoring, not for the estimator).
    """

    t_s: np.ndarray
    accel_mps2: np.ndarray
    gyro_rps: np.ndarray
    gravity_V_mps2: np.ndarray
    accel_bias_mps2: np.ndarray
    gyro_bias_rps: np.ndarray

    def __len__(self) -> int:
        return len(self.t_s)


def imu_times(t0_s: float, t1_s: float, rate_hz: float = IMU_RATE_HZ) -> np.ndarray:
    """Sample times ``k / rate`` in ``[t0, t1]``: one global clock, so parts of a sequence line up."""
    k0, k1 = math.ceil(t0_s * rate_hz - 1e-9), math.floor(t1_s * rate_hz + 1e-9)
    return np.arange(k0, k1 + 1) / rate_hz


def _walk(rng, n: int, dt: float, start, density: float) -> np.ndarray:
    steps = rng.normal(0.0, density * math.sqrt(dt), (n, 3)) if density > 0 else np.zeros((n, 3))
    steps[0] = 0.0
    return np.asarray(start, float) + np.cumsum(steps, axis=0)


def simulate_imu(traj: Trajectory, t0_s: float, t1_s: float, model: ImuModel = ImuModel(), *,
                 seed: int = 0) -> ImuSamples:
    """Accelerometer and gyro samples of the trajectory's vehicle between two times (s)."""
    t = imu_times(t0_s, t1_s, model.rate_hz)
    s = traj.at(t)
    g_L = np.array([0.0, 0.0, GRAVITY_MPS2])
    f_true = np.einsum("nji,nj->ni", s.R_L_V, s.a_L_V - g_L)
    rng = np.random.default_rng(seed)
    noise = rng.multivariate_normal(np.zeros(6), np.asarray(model.covariance, float), size=len(t),
                                    method="eigh")
    dt = 1.0 / model.rate_hz
    b_a = _walk(rng, len(t), dt, model.accel_bias_mps2, model.accel_bias_walk)
    b_g = _walk(rng, len(t), dt, model.gyro_bias_rps, model.gyro_bias_walk)
    if model.attitude_sigma_deg > 0:
        sig = math.radians(model.attitude_sigma_deg)
        R_rep = []
        for R in s.R_L_V:
            yaw, pitch, roll = matrix_to_euler321(R)
            R_rep.append(euler321_to_matrix(yaw, pitch + rng.normal(0, sig), roll + rng.normal(0, sig)))
        R_rep = np.stack(R_rep)
    else:
        R_rep = s.R_L_V
    g_V = np.einsum("nji,j->ni", R_rep, g_L)
    return ImuSamples(t, f_true + b_a + noise[:, :3], s.omega_V + b_g + noise[:, 3:], g_V, b_a, b_g)


def _exp_so3(w: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(w))
    K = np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])
    if angle < 1e-12:
        return np.eye(3) + K
    return np.eye(3) + math.sin(angle) / angle * K + (1 - math.cos(angle)) / angle ** 2 * K @ K


def dead_reckon(imu: ImuSamples, p0: np.ndarray, v0: np.ndarray, R0: np.ndarray):
    """Strapdown integration of the IMU alone: positions, velocities (L) and attitudes R_L_V.

    Trapezoidal in the gyro and the acceleration between samples. What an estimator falls
    back on without vision: its error grows with the noise, which is why the thesis resets
    its filter after about 7 s without a marker (section 4.3.1).
    """
    g_L = np.array([0.0, 0.0, GRAVITY_MPS2])
    n = len(imu)
    p, v, R = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3, 3))
    p[0], v[0], R[0] = p0, v0, R0
    for k in range(1, n):
        dt = imu.t_s[k] - imu.t_s[k - 1]
        R[k] = R[k - 1] @ _exp_so3(0.5 * (imu.gyro_rps[k - 1] + imu.gyro_rps[k]) * dt)
        a0 = R[k - 1] @ imu.accel_mps2[k - 1] + g_L
        a1 = R[k] @ imu.accel_mps2[k] + g_L
        v[k] = v[k - 1] + 0.5 * (a0 + a1) * dt
        p[k] = p[k - 1] + v[k - 1] * dt + (2 * a0 + a1) / 6 * dt ** 2
    return p, v, R
