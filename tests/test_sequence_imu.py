"""The simulated IMU: consistent with its trajectory, noise of the thesis's eq. 4.4, bias walk."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from deckmark.bench.sequence.imu import NOISELESS, THESIS_P_IMU, ImuModel, dead_reckon, imu_times, simulate_imu
from deckmark.bench.sequence.trajectory import Hover, Sway, TauDescent, NO_SWAY
from deckmark.errors import DeckmarkError
from deckmark.frames import rotation_angle_rad
from deckmark.render.seastate import THESIS_TABLE_6_1


@pytest.mark.parametrize("traj", [
    Hover(duration_s=10.0, sway=Sway(sigma_m=(0.1, 0.1, 0.05), seed=2)),
    TauDescent(duration_s=10.0, wave=THESIS_TABLE_6_1[6], sway=Sway(seed=3)),
], ids=["hover", "tau"])
def test_noiseless_imu_integrates_back_to_the_trajectory(traj):
    imu = simulate_imu(traj, 0.0, 10.0, NOISELESS)
    assert len(imu) == 2001 and np.allclose(np.diff(imu.t_s), 1 / 200)
    truth = traj.at(imu.t_s)
    p, v, R = dead_reckon(imu, truth.p_L_V[0], truth.v_L_V[0], truth.R_L_V[0])
    assert np.abs(p - truth.p_L_V).max() < 2e-3        # metres after 10 s of double integration
    assert np.abs(v - truth.v_L_V).max() < 1e-3
    angle = max(rotation_angle_rad(R[k].T @ truth.R_L_V[k]) for k in range(0, len(imu), 50))
    # the tau descent's jerk grows without bound at touchdown (u^(1/k - 3)), so 0.05 deg, not less
    assert np.degrees(angle) < 0.05
    # gravity in V from the (noiseless) autopilot attitude is R^T g
    assert np.allclose(imu.gravity_V_mps2, np.einsum("nji,j->ni", truth.R_L_V, [0, 0, 9.80665]))
    # the integration is sensitive: a gyro off by 0.01 rad/s would show
    bad = simulate_imu(traj, 0.0, 10.0, ImuModel(covariance=np.zeros((6, 6)), gyro_bias_rps=(0.01, 0, 0)))
    pb, _, _ = dead_reckon(bad, truth.p_L_V[0], truth.v_L_V[0], truth.R_L_V[0])
    assert np.abs(pb - truth.p_L_V).max() > 0.5


def test_noise_has_the_thesis_covariance():
    # Thesis eq. 4.4: per-sample variances; each sample variance within its chi-square 99.9 % band
    traj = Hover(duration_s=60.0, sway=NO_SWAY)
    imu = simulate_imu(traj, 0.0, 60.0, seed=11)
    clean = simulate_imu(traj, 0.0, 60.0, NOISELESS)
    e = np.hstack([imu.accel_mps2 - clean.accel_mps2, imu.gyro_rps - clean.gyro_rps])
    n = len(e)
    var = e.var(axis=0, ddof=1)
    lo, hi = stats.chi2.ppf([0.0005, 0.9995], n - 1) / (n - 1)
    assert np.all(var > lo * np.diag(THESIS_P_IMU)) and np.all(var < hi * np.diag(THESIS_P_IMU))


def test_bias_and_bias_walk():
    traj = Hover(duration_s=10.0, sway=NO_SWAY)
    model = ImuModel(covariance=np.zeros((6, 6)), accel_bias_mps2=(0.1, 0, 0), gyro_bias_walk=0.01)
    clean = simulate_imu(traj, 0.0, 10.0, NOISELESS)
    ends = []
    for seed in range(100):
        imu = simulate_imu(traj, 0.0, 10.0, model, seed=seed)
        assert np.allclose(imu.accel_mps2 - clean.accel_mps2, [0.1, 0, 0])
        assert np.allclose(imu.gyro_rps - clean.gyro_rps, imu.gyro_bias_rps)
        ends.append(imu.gyro_bias_rps[-1])
    # a random walk of density 0.01 rad/s/sqrt(s): sd 0.01 sqrt(10) after 10 s
    sd = np.std(ends, axis=0, ddof=1)
    assert np.allclose(sd, 0.01 * np.sqrt(10.0), rtol=0.2)


def test_imu_clock_and_checks():
    assert np.allclose(imu_times(0.1, 0.2), np.arange(20, 41) / 200)
    with pytest.raises(DeckmarkError):
        ImuModel(covariance=-np.eye(6))


def test_gyro_yaw_rate_integrates_to_the_trajectorys_heading():
    # the yaw sway reaches the gyro: integrating the 3-2-1 yaw rate
    # psi_dot = (q sin(phi) + r cos(phi)) / cos(theta) from the noiseless gyro (with the true
    # roll and pitch) gives back the trajectory's heading, the held one plus the sway's yaw
    from deckmark.frames import matrix_to_euler321
    traj = Hover(duration_s=30.0, heading_deg=20.0, sway=Sway(sigma_yaw_deg=5.0, seed=9))
    imu = simulate_imu(traj, 0.0, 30.0, NOISELESS)
    truth = traj.at(imu.t_s)
    ypr = np.array([matrix_to_euler321(R) for R in truth.R_L_V])
    _, q, r = imu.gyro_rps.T
    psi_dot = (q * np.sin(ypr[:, 2]) + r * np.cos(ypr[:, 2])) / np.cos(ypr[:, 1])
    dt = np.diff(imu.t_s)
    psi = ypr[0, 0] + np.concatenate([[0.0], np.cumsum(0.5 * (psi_dot[1:] + psi_dot[:-1]) * dt)])
    heading = traj.heading(imu.t_s)
    assert np.allclose(ypr[:, 0], heading, atol=1e-9)
    assert np.abs(psi - heading).max() < np.radians(0.01)
    # the yaw swung by degrees, and its RMS about the held 20 degrees is near the stated 5
    swing = np.degrees(heading) - 20.0
    assert np.ptp(swing) > 5.0 and 2.5 < np.sqrt((swing ** 2).mean()) < 10.0
