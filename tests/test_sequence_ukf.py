"""The thesis's chapter-4 UKF on simulated measurements: no rendering.

Sigma points against the linear Kalman filter, convergence on a still deck, NEES consistency
over Monte Carlo runs, coasting on the IMU through a dropout, the 7 s reset, and a sequence
split in parts that hand the filter's state on.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from deckmark.bench.detect.pose import T_vehicle_cam_thesis
from deckmark.bench.sequence.imu import NOISELESS, ImuSamples, simulate_imu
from deckmark.bench.sequence.trajectory import Hover, NO_SWAY, Straight, Sway
from deckmark.bench.sequence.ukf import (THESIS_P0, THESIS_R, THESIS_X0, DeckUkf, SigmaPoints, linear_update,
                                         measurement_from_pose, pose_from_state, run_filter, state_error,
                                         true_state, unscented_predict)
from deckmark.frames import euler321_to_matrix, make_T
from deckmark.render.seastate import THESIS_TABLE_5_2


def test_sigma_points_agree_with_the_linear_kalman_filter():
    # On a linear system the unscented time update is exact: it must equal A P A^T + B Q B^T.
    rng = np.random.default_rng(1)
    n, q, m = 5, 3, 2
    A = np.eye(n) + 0.1 * rng.normal(size=(n, n))
    B = rng.normal(size=(n, q))
    H = rng.normal(size=(m, n))
    Q, R = np.diag(rng.uniform(0.1, 1, q)), np.diag(rng.uniform(0.1, 1, m))
    x_kf = x_ukf = rng.normal(size=n)
    P_kf = P_ukf = np.eye(n)
    x_true = rng.normal(size=n)
    for _ in range(40):
        x_true = A @ x_true + B @ rng.multivariate_normal(np.zeros(q), Q)
        y = H @ x_true + rng.multivariate_normal(np.zeros(m), R)
        x_kf, P_kf = A @ x_kf, A @ P_kf @ A.T + B @ Q @ B.T
        x_ukf, P_ukf = unscented_predict(x_ukf, P_ukf, Q, lambda X, W: X @ A.T + W @ B.T)
        assert np.allclose(x_ukf, x_kf, atol=1e-9) and np.allclose(P_ukf, P_kf, atol=1e-9)
        x_kf, P_kf, _, _ = linear_update(x_kf, P_kf, y, H, R)
        x_ukf, P_ukf, _, _ = linear_update(x_ukf, P_ukf, y, H, R)
    # and unlike a linearisation it carries the second moment: E[x^2] = m^2 + P for x ~ N(m, P)
    mean, _ = unscented_predict(np.array([1.5]), np.array([[0.3]]), np.array([[1e-12]]), lambda X, W: X ** 2)
    assert mean[0] == pytest.approx(1.5 ** 2 + 0.3, rel=1e-9)
    Wm, Wc, _ = SigmaPoints().weights(24)
    assert Wm.sum() == pytest.approx(1.0)


def test_thesis_measurement_is_eq_4_8_of_the_pose():
    # Thesis eq. 4.8: Euler angles from the quaternion of R_V_D; eq. 4.9: y = [r, Phi].
    roll, pitch, yaw = 0.1, -0.2, 0.7
    T = make_T(euler321_to_matrix(yaw, pitch, roll), [2.0, 0.1, 1.9])
    y = measurement_from_pose(T)
    cr, sr, cp, sp, cy, sy = (np.cos(roll / 2), np.sin(roll / 2), np.cos(pitch / 2), np.sin(pitch / 2),
                              np.cos(yaw / 2), np.sin(yaw / 2))
    qw, qx = cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy
    qy, qz = cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy
    eq48 = [np.arctan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx ** 2 + qy ** 2)),
            np.arcsin(2 * (qw * qy - qz * qx)),
            np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy ** 2 + qz ** 2))]
    assert np.allclose(y, [2.0, 0.1, 1.9, *eq48])
    assert np.allclose(pose_from_state(np.concatenate([y, np.zeros(6)])), T)
    # eq. 4.11's start, eq. 4.12's spread
    assert np.allclose(THESIS_X0[:3], [2.0, 0.0, 2.0])
    assert math.degrees(math.sqrt(THESIS_P0[5, 5])) == pytest.approx(20.0)


def _hover(**kw):
    return Hover(duration_s=kw.pop("duration_s", 8.0), point_m=(-1.5, 0.3, -2.0), heading_deg=10.0, **kw)


def test_static_deck_noiseless_measurements_converge_to_truth():
    traj = _hover(sway=NO_SWAY, duration_s=10.0)
    imu = simulate_imu(traj, 0.0, 10.0, NOISELESS)
    tm = traj.frame_times()
    xt = true_state(traj.at(tm))
    ukf = DeckUkf()                                   # eq. 4.11's start, 0.6 m and 10 deg from the truth
    assert np.linalg.norm(state_error(xt[0], ukf.x)[:3]) > 0.5
    xs, Ps, upd = run_filter(ukf, imu, tm, xt[:, :6])
    e = state_error(xt[-1], xs[-1])
    assert upd.all()
    assert np.abs(e[:3]).max() < 1e-3 and np.degrees(np.abs(e[3:6])).max() < 0.01
    assert np.abs(e[6:9]).max() < 1e-3 and np.abs(e[9:]).max() < 1e-3
    assert np.trace(Ps[-1][:3, :3]) < 0.01 * np.trace(THESIS_P0[:3, :3])


def _monte_carlo_nees(runs: int, filter_R: np.ndarray, duration_s: float = 5.0):
    nees = []
    for run in range(runs):
        traj = _hover(sway=Sway(seed=run), duration_s=duration_s)
        imu = simulate_imu(traj, 0.0, duration_s, seed=1000 + run)            # eq. 4.4 noise
        tm = traj.frame_times()
        xt = true_state(traj.at(tm))
        rng = np.random.default_rng(run)
        y = xt[:, :6] + rng.multivariate_normal(np.zeros(6), THESIS_R, len(tm))   # eq. 4.10 noise
        ukf = DeckUkf(x0=xt[0] + rng.multivariate_normal(np.zeros(12), THESIS_P0), measurement_noise=filter_R)
        xs, Ps, _ = run_filter(ukf, imu, tm, y)
        e = state_error(xt, xs)
        nees.append(np.einsum("ni,ni->n", e, np.linalg.solve(Ps, e[..., None])[..., 0]))
    return np.mean(nees, axis=0)


def test_nees_is_chi_square_consistent_over_monte_carlo_runs():
    # Bar-Shalom's test: the NEES averaged over N runs, times N, is chi-square with 12 N dof;
    # with a consistent filter about 95 % of the instants fall in its two-sided 95 % band.
    runs = 12
    lo, hi = stats.chi2.ppf([0.025, 0.975], 12 * runs) / runs
    nees = _monte_carlo_nees(runs, THESIS_R)[24:]           # after the first half second
    inside = np.mean((nees > lo) & (nees < hi))
    assert inside > 0.85, (inside, nees.mean())
    assert 0.85 * 12 < nees.mean() < 1.15 * 12
    # the same test catches a filter that believes its camera ten times better than it is
    overconfident = _monte_carlo_nees(4, THESIS_R / 10.0, duration_s=2.0)[24:]
    lo4, hi4 = stats.chi2.ppf([0.025, 0.975], 12 * 4) / 4
    assert np.mean((overconfident > lo4) & (overconfident < hi4)) < 0.5


def test_dropout_grows_covariance_and_coasts_on_the_imu():
    # a descent at 0.3 m/s; no measurement between 3 s and 5 s
    traj = Straight(duration_s=7.0, start_m=(-1.5, 0.0, -2.5), end_m=(-1.0, 0.0, -0.8), sway=Sway(seed=4))
    imu = simulate_imu(traj, 0.0, 7.0, seed=5)
    tm = traj.frame_times()
    xt = true_state(traj.at(tm))
    rng = np.random.default_rng(6)
    y = xt[:, :6] + rng.multivariate_normal(np.zeros(6), THESIS_R, len(tm))
    gap = (tm > 3.0) & (tm < 5.0)
    y[gap] = np.nan
    xs, Ps, upd = run_filter(DeckUkf(), imu, tm, y)
    assert not upd[gap].any() and upd[~gap].all()
    pos_var = np.trace(Ps[:, :3, :3], axis1=1, axis2=2)
    assert np.all(np.diff(pos_var[gap]) > 0)                       # grows at every frame of the gap
    assert pos_var[gap][-1] > 3 * pos_var[np.flatnonzero(gap)[0] - 1]
    last = np.flatnonzero(gap)[-1]
    err = np.linalg.norm(state_error(xt[last], xs[last])[:3])
    held = np.linalg.norm(xt[last, :3] - xs[np.flatnonzero(gap)[0] - 1, :3])
    assert held > 0.5 and err < 0.4 * held                        # it moved with the vehicle, on the IMU
    assert err < 3 * math.sqrt(pos_var[last])
    assert pos_var[last + 5] < 0.5 * pos_var[last]                 # measurements back: it shrinks again


def test_reset_after_seven_seconds_without_lock():
    # Thesis section 4.3.1: back to eq. 4.11 after about 7 s without a measurement.
    traj = _hover(sway=NO_SWAY, duration_s=12.0)
    imu = simulate_imu(traj, 0.0, 12.0, seed=2)
    tm = traj.frame_times()
    xt = true_state(traj.at(tm))
    y = xt[:, :6].copy()
    y[tm > 2.0] = np.nan
    ukf = DeckUkf()
    xs, Ps, _ = run_filter(ukf, imu, tm, y)
    assert ukf.resets == 1 and not ukf.locked
    before = tm <= 2.0 + 7.0
    assert not np.allclose(xs[before][-1], THESIS_X0)
    k = np.flatnonzero(tm > 9.01)[0]
    assert np.allclose(np.diag(Ps[k]), np.diag(THESIS_P0), rtol=0.5)   # restarted from eq. 4.12, a few steps in
    assert np.allclose(xs[k][:6], THESIS_X0[:6], atol=0.05)


def test_sequence_parts_hand_the_filter_state_on():
    # Parts of one sequence run one after another with the saved state: same as one run.
    traj = _hover(sway=Sway(seed=9), wave=THESIS_TABLE_5_2[2], duration_s=4.0)
    imu = simulate_imu(traj, 0.0, 4.0, seed=3)
    tm = traj.frame_times()
    xt = true_state(traj.at(tm))
    y = xt[:, :6] + np.random.default_rng(3).multivariate_normal(np.zeros(6), THESIS_R, len(tm))
    whole = run_filter(DeckUkf(wave=THESIS_TABLE_5_2[2]), imu, tm, y)[0]
    cut = 2.0
    first = DeckUkf(wave=THESIS_TABLE_5_2[2])
    a = tm <= cut
    ia = imu.t_s <= cut

    def part(m):
        return ImuSamples(*(getattr(imu, f)[m] for f in ("t_s", "accel_mps2", "gyro_rps", "gravity_V_mps2",
                                                         "accel_bias_mps2", "gyro_bias_rps")))
    xa = run_filter(first, part(ia), tm[a], y[a])[0]
    saved = first.state_dict()
    second = DeckUkf(wave=THESIS_TABLE_5_2[2])
    second.load_state(saved)
    xb = run_filter(second, part(~ia), tm[~a], y[~a])[0]
    assert np.allclose(np.vstack([xa, xb]), whole, atol=1e-12)
    # the mount of eqs. 4.6-4.7 carries a camera pose to this state's frame
    assert np.allclose(T_vehicle_cam_thesis()[:3, 3], [0.0938, 0.0, 0.0883])


def test_process_noise_scales_with_sea_state_as_stated():
    # Eq. 4.5 as deckmark reads it (bench/sequence/ukf.py module notes; the thesis defers to its
    # references): white deck acceleration of density q_a = A^2 w^3 and angular acceleration
    # q_alpha = Theta^2 w^3, w = 2 pi f, Theta the larger of roll and pitch amplitude.
    from deckmark.bench.sequence.ukf import ship_noise
    row2, row4 = THESIS_TABLE_5_2[2], THESIS_TABLE_5_2[4]     # 0.12 m and 0.24 m, both at 0.5 Hz
    w = 2 * math.pi * 0.5
    q_a, q_alpha = ship_noise(row4)
    assert q_a == pytest.approx(0.24 ** 2 * w ** 3) and q_alpha == pytest.approx(math.radians(6.54) ** 2 * w ** 3)
    assert q_a / ship_noise(row2)[0] == pytest.approx(4.0)       # twice the amplitude, four times the density
    assert ship_noise(THESIS_TABLE_5_2[0]) == (0.0, 0.0) and ship_noise(None) == (0.0, 0.0)

    # What it means in the filter: from a known state with no measurement, over 1 / w seconds
    # of IMU samples (a still vehicle), the relative velocity's variance grows by q_a / w =
    # (A w)^2 more than in calm water (the wave's velocity amplitude), and the deck's angular
    # velocity's by (Theta w)^2: the noise held at variance q / dt per 200 Hz step integrates
    # to q T whatever the step.
    def grown(wave, rate_hz):
        ukf = DeckUkf(wave=wave, P0=np.eye(12) * 1e-10, x0=np.r_[0, 0, 1.5, np.zeros(9)], reset_after_s=None)
        g_V = np.array([0.0, 0.0, 9.80665])
        n = int(round(rate_hz / w))
        for k in range(n + 1):
            ukf.imu(k / rate_hz, -g_V, np.zeros(3), g_V)
        return np.diag(ukf.P)[6:9].mean(), np.diag(ukf.P)[9:12].mean(), n / rate_hz

    for rate in (200.0, 50.0):
        v4, o4, T = grown(row4, rate)
        v0, o0, _ = grown(THESIS_TABLE_5_2[0], rate)
        assert v4 - v0 == pytest.approx(q_a * T, rel=1e-3)
        assert o4 - o0 == pytest.approx(q_alpha * T, rel=1e-3)
    # T is 1 / w to one step: the velocity wanders by about A w = 0.75 m/s in that time
    assert math.sqrt(v4 - v0) == pytest.approx(0.24 * w, rel=0.05)
