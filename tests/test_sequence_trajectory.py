"""Trajectories against their closed forms: tau theory, constant velocity, sway, attitude."""

from __future__ import annotations

import numpy as np
import pytest

from deckmark.bench.sequence.trajectory import (GRAVITY_MPS2, Hover, Straight, Sway, TauDescent, frame_times,
                                                NO_SWAY)
from deckmark.errors import DeckmarkError
from deckmark.frames import euler321_to_matrix, make_T
from deckmark.render.seastate import THESIS_TABLE_5_2, THESIS_TABLE_6_1


def test_frame_times_48hz_and_stride():
    t = frame_times(30.0)
    assert len(t) == 30 * 48 + 1 and np.allclose(np.diff(t), 1 / 48)
    t4 = frame_times(30.0, stride=4)
    assert len(t4) == 30 * 12 + 1 and np.allclose(t4, t[::4])
    with pytest.raises(DeckmarkError):
        frame_times(1.0, stride=0)


@pytest.mark.parametrize("k", [0.3, 0.4, 0.5, 0.7])
def test_tau_gap_follows_closed_form(k):
    # Lee's tau theory with constant tau dot k: x(t) = x0 (1 + k t / tau0)^(1/k), tau0 < 0.
    traj = TauDescent(duration_s=6.0, tau_dot=k, start_m=(-1.5, 0.3, -2.5), sway=NO_SWAY,
                      wave=THESIS_TABLE_6_1[1])
    t = np.linspace(0.0, 5.5, 400)
    s = traj.at(t)
    target = s.p_L_D + np.array([0.0, 0.0, -traj.touchdown_height_m])
    gap = s.p_L_V - target
    tau0 = traj.tau0_s
    assert tau0 == pytest.approx(-k * 6.0)
    expected = gap[0][None, :] * ((1 + k * t / tau0) ** (1 / k))[:, None]
    assert np.allclose(gap, expected, atol=1e-9)
    # tau from the positions alone (finite differences), on the range gap: tau0 + k t
    r = np.linalg.norm(gap, axis=1)
    tau = r[1:-1] / ((r[2:] - r[:-2]) / (t[2:] - t[:-2]))
    assert np.allclose(tau, tau0 + k * t[1:-1], rtol=2e-3, atol=2e-3)


def test_tau_touchdown_speed_and_deceleration():
    # For 0 < k < 0.5 both the closing speed and the deceleration go to zero at touchdown;
    # k = 0.5 is a constant deceleration; k > 0.5 decelerates without bound.
    def rel(k, dt):
        traj = TauDescent(duration_s=5.0, tau_dot=k, sway=NO_SWAY)
        s, sd, sdd = traj.gap_scale(np.array([5.0 - dt]))
        gap0 = np.linalg.norm(np.asarray(traj.start_m) - np.array([0, 0, -traj.touchdown_height_m]))
        return abs(sd[0]) * gap0, abs(sdd[0]) * gap0
    v1, a1 = rel(0.4, 1e-2)
    v2, a2 = rel(0.4, 1e-4)
    assert v2 < v1 < 1e-2 and a2 < a1 < 0.5
    assert rel(0.5, 1e-2)[1] == pytest.approx(rel(0.5, 1e-4)[1], rel=1e-9)
    assert rel(0.7, 1e-4)[1] > 10 * rel(0.7, 1e-2)[1]
    traj = TauDescent(duration_s=5.0, tau_dot=0.4, sway=Sway(seed=3), wave=THESIS_TABLE_6_1[6])
    s = traj.at([5.0])
    assert np.allclose(s.p_L_V - s.p_L_D, [[0, 0, -0.2]], atol=1e-12)
    assert np.allclose(s.v_L_V, s.v_L_D, atol=1e-12)
    with pytest.raises(DeckmarkError):
        TauDescent(duration_s=5.0, tau_dot=1.2).at([0.0])


@pytest.mark.parametrize("traj", [
    Hover(duration_s=10.0, wave=THESIS_TABLE_5_2[4], sway=Sway(seed=1)),
    Straight(duration_s=10.0, sway=Sway(seed=2)),
    TauDescent(duration_s=10.0, wave=THESIS_TABLE_6_1[6], sway=Sway(seed=4)),
], ids=["hover", "straight", "tau"])
def test_derivatives_match_positions(traj):
    # velocity and acceleration are the derivatives of the position (central differences)
    h = 1e-4
    t = np.linspace(0.5, 9.0, 50)
    s0, sm, sp = traj.at(t), traj.at(t - h), traj.at(t + h)
    assert np.allclose((sp.p_L_V - sm.p_L_V) / (2 * h), s0.v_L_V, atol=1e-6)
    assert np.allclose((sp.v_L_V - sm.v_L_V) / (2 * h), s0.a_L_V, atol=1e-5)
    # a multirotor's thrust axis: the specific force lies along body -z; its 3-2-1 yaw is the
    # held heading (0) plus the sway's yaw, faded as the sway is
    f_V = np.einsum("nji,nj->ni", s0.R_L_V, s0.a_L_V - [0, 0, GRAVITY_MPS2])
    assert np.allclose(f_V[:, :2], 0.0, atol=1e-12) and np.all(f_V[:, 2] < 0)
    yaw = np.arctan2(s0.R_L_V[:, 1, 0], s0.R_L_V[:, 0, 0])
    assert np.allclose(yaw, traj._sway_weight(t)[0] * traj.sway.yaw(t), atol=1e-12)
    assert np.ptp(yaw) > np.radians(0.5)      # the default 1 degree RMS yaw sway is there
    # the body rate turns the attitude: R(t+h) ~ R(t) exp(omega h), to second order in h
    dR = np.einsum("nji,njk->nik", s0.R_L_V, sp.R_L_V)
    assert np.allclose(dR[:, 2, 1], s0.omega_V[:, 0] * h, atol=1e-8)
    assert np.allclose(dR[:, 0, 2], s0.omega_V[:, 1] * h, atol=1e-8)


def test_straight_is_constant_velocity_without_sway():
    traj = Straight(duration_s=4.0, start_m=(0, 0, -3), end_m=(1, 0, -1), sway=NO_SWAY)
    s = traj.at([0.0, 2.0, 4.0])
    assert np.allclose(s.p_L_V, [[0, 0, -3], [0.5, 0, -2], [1, 0, -1]])
    assert np.allclose(s.v_L_V, [0.25, 0, 0.5]) and np.allclose(s.omega_V, 0, atol=1e-9)
    assert np.allclose(s.R_L_V, np.eye(3), atol=1e-12)


def test_sway_rms_is_the_stated_sigma():
    sway = Sway(sigma_m=(0.05, 0.03, 0.01), seed=7, components=8)
    p, v, a = sway.at(np.arange(0, 4000, 0.05))
    rms = np.sqrt((p ** 2).mean(axis=0))
    assert np.allclose(rms, [0.05, 0.03, 0.01], rtol=0.05)


def test_yaw_sway_sigma_and_spectrum_are_the_stated_ones():
    # Sway's yaw: RMS sigma_yaw_deg, all its power inside band_hz (a sum of in-band sinusoids)
    sway = Sway(sigma_yaw_deg=2.5, band_hz=(0.1, 0.4), components=6, seed=11)
    dt, n = 0.05, 2 ** 16                     # 3277 s: bins of 0.3 mHz, far finer than the band
    yaw = np.degrees(sway.yaw(np.arange(n) * dt))
    assert np.sqrt((yaw ** 2).mean()) == pytest.approx(2.5, rel=0.05)
    power = np.abs(np.fft.rfft(yaw * np.hanning(n))) ** 2
    f = np.fft.rfftfreq(n, dt)
    in_band = power[(f >= 0.1 - 2e-3) & (f <= 0.4 + 2e-3)].sum() / power.sum()
    assert in_band > 0.999
    # its spectral peaks sit one per bin of the band: components evenly spread, not clumped
    peaks = f[np.argsort(power)[::-1]]
    edges = np.linspace(0.1, 0.4, 7)
    assert set(np.digitize(peaks[:200], edges)) == set(range(1, 7))
    # a yaw sigma leaves the translation sway's draws as they were
    p0, _, _ = Sway(sigma_yaw_deg=0.0, seed=11).at(np.arange(0, 50, 0.1))
    p1, _, _ = Sway(sigma_yaw_deg=3.0, seed=11).at(np.arange(0, 50, 0.1))
    assert np.array_equal(p0, p1)
    assert np.all(NO_SWAY.yaw(np.arange(0, 50, 0.1)) == 0)
    with pytest.raises(DeckmarkError, match="sigma_yaw_deg|yaw"):
        Sway(sigma_yaw_deg=-1.0)


def test_deck_state_matches_sea_state_and_camera_motion():
    from deckmark.render.seastate import condition_motion
    traj = Hover(duration_s=5.0, wave=THESIS_TABLE_5_2[3], sway=Sway(seed=5))
    t = np.array([0.3, 1.7])
    s = traj.at(t)
    m = condition_motion(THESIS_TABLE_5_2[3], t)
    for i in range(2):
        assert np.allclose(s.R_L_D[i], euler321_to_matrix(0.0, m.pitch_rad[i], m.roll_rad[i]))
        assert s.p_L_D[i, 2] == pytest.approx(-m.heave_m[i])
    # the camera's velocity and angular velocity, in its own frame, move its pose
    T_V_C = make_T(euler321_to_matrix(np.pi / 2, 0.0, np.pi / 4), [0.0938, 0.0, 0.0883])
    h = 1e-5
    T, v_C, w_C = s.camera_motion(T_V_C)
    Tp = traj.at(t + h).camera_motion(T_V_C)[0]
    Tm = traj.at(t - h).camera_motion(T_V_C)[0]
    v_L = (Tp[:, :3, 3] - Tm[:, :3, 3]) / (2 * h)
    assert np.allclose(np.einsum("nji,nj->ni", T[:, :3, :3], v_L), v_C, atol=1e-7)
    dR = np.einsum("nji,njk->nik", T[:, :3, :3], (Tp[:, :3, :3] - Tm[:, :3, :3]) / (2 * h))
    assert np.allclose([dR[:, 2, 1], dR[:, 0, 2], dR[:, 1, 0]], w_C.T, atol=1e-7)


def test_tau_touchdown_point_rides_the_deck_and_keeps_the_array_in_view():
    # The touchdown point o on the deck rolls and pitches with it: at touchdown the IMU is at
    # p_D + R_D o, touchdown_height_m above it, moving with that point of the deck.
    from deckmark.bench.detect.pose import T_vehicle_cam_thesis
    from deckmark.camera import load_camera

    o = np.array([-0.5, 0.1, 0.0])
    wave = THESIS_TABLE_6_1[6]                      # 0.15 m, 0.5 Hz, 30 degrees: roll and pitch
    at_point = TauDescent(duration_s=5.0, sway=NO_SWAY, wave=wave, touchdown_point_m=tuple(o[:2]))
    s = at_point.at([5.0])
    expect = s.p_L_D[0] + s.R_L_D[0] @ o + np.array([0.0, 0.0, -0.2])
    assert np.allclose(s.p_L_V[0], expect, atol=1e-9)
    assert not np.allclose(s.R_L_D[0] @ o, o, atol=1e-3)          # the deck is tilted then
    # the point's velocity: the deck's plus R_D (omega_D x o), within the difference step's error
    v_point = s.v_L_D[0] + s.R_L_D[0] @ np.cross(s.omega_D[0], o)
    assert np.allclose(s.v_L_V[0], v_point, atol=1e-5)
    # The thesis's camera looks ahead and down: landing on the array's centre leaves the array
    # behind its view at touchdown, landing half a metre aft keeps the centre in the image.
    cam = load_camera("jevois-ar0135-125deg")
    T_V_C = T_vehicle_cam_thesis()

    def centre_in_image(traj):
        st = traj.at([5.0])
        T_L_C = st.camera_motion(T_V_C)[0][0]
        p_C = np.linalg.solve(T_L_C, np.append(st.p_L_D[0], 1.0))[:3]
        return p_C[2] > 0 and bool(cam.in_image(cam.project(p_C[None]))[0])

    on_centre = TauDescent(duration_s=5.0, sway=NO_SWAY, wave=None)
    aft = TauDescent(duration_s=5.0, sway=NO_SWAY, wave=None, touchdown_point_m=(-0.5, 0.0))
    assert not centre_in_image(on_centre)
    assert centre_in_image(aft)
    with pytest.raises(DeckmarkError, match="touchdown_point_m|x, y"):
        TauDescent(duration_s=5.0, sway=NO_SWAY, touchdown_point_m=(1.0, 2.0, 3.0)).at([1.0])
    for bad in (None, "aft", (0.5, float("nan"))):
        with pytest.raises(DeckmarkError):
            TauDescent(duration_s=5.0, sway=NO_SWAY, touchdown_point_m=bad).at([1.0])
