"""Sequence frames: the trajectory's poses reach the renderer, and a moved scene renders as a fresh one."""

from __future__ import annotations

import numpy as np

from deckmark.bench.detect.pose import T_vehicle_cam_thesis
from deckmark.bench.sequence.frames import T_deck_cam_of, camera_angles, frame_scene
from deckmark.bench.sequence.trajectory import Hover, Sway
from deckmark.frames import euler321_to_matrix, invert_T
from deckmark.render.frame import render_radiance
from deckmark.render.geometry import camera_rotation, scene_geometry
from deckmark.render.load import load_scene
from deckmark.render.scene import load_marker
from deckmark.render.seastate import THESIS_TABLE_5_2
from deckmark.render.sequence import SequenceRenderer
from deckmark.render.variant import ensure_variant

BASE = {"camera": {"preset": "jevois-ar0135-125deg", "width_px": 160, "height_px": 120},
        "marker": {"array": "tag36h11_24in"}, "sun": {"elevation_deg": 60.0, "azimuth_deg": 135.0},
        "render": {"spp": 4}, "seed": 5}
WAVE = THESIS_TABLE_5_2[4]


def _frames(n=3, stride=12):
    traj = Hover(duration_s=2.0, point_m=(-2.0, 0.0, -2.0), wave=WAVE, sway=Sway(sigma_m=(0.2, 0.2, 0.1), seed=3))
    t = traj.frame_times(stride=stride)[:n]
    return traj.at(t)


def test_camera_angles_invert_camera_rotation():
    R = euler321_to_matrix(0.3, -0.7, 0.2)
    h, p, r = camera_angles(R)
    assert np.allclose(camera_rotation(h, p, r), R, atol=1e-12)


def test_frame_scene_puts_the_trajectory_camera_and_deck_in_the_render():
    motion = _frames()
    base = load_scene(BASE)
    array = load_marker(base)
    T_V_C = T_vehicle_cam_thesis()
    for i in range(3):
        spec = frame_scene(base, motion, i, T_V_C, WAVE)
        geo = scene_geometry(spec, array)
        assert np.allclose(geo.T_L_cam, motion.camera_motion(T_V_C)[0][i], atol=1e-9)
        assert np.allclose(geo.T_L_deck, motion.T_L_D(i), atol=1e-9)
        assert np.allclose(invert_T(geo.T_L_deck) @ geo.T_L_cam, T_deck_cam_of(motion, i, T_V_C), atol=1e-9)
        assert spec.seed == base.seed + i and geo.ray_model.moves


def test_a_sequence_sees_one_sea_moving_on_in_time():
    # frame i has its own seed (its noise), but the world keeps the base seed: the wave map of
    # frame i is the base sea at t_i, so the water moves rather than jumping each frame
    from deckmark.render import water

    motion = _frames()
    base = load_scene(BASE)
    T_V_C = T_vehicle_cam_thesis()
    maps = []
    for i in range(3):
        spec = frame_scene(base, motion, i, T_V_C, WAVE)
        sea = water.sea_state_description(spec)
        wave, direction = water.scene_wave(spec)
        expected, _ = water.wave_field(wave, direction, float(motion.t_s[i]), base.seed)
        assert spec.seed == base.seed + i and spec.world_seed == base.seed
        assert np.array_equal(sea["slopes"], expected)
        maps.append(sea["slopes"])
    assert not np.array_equal(maps[0], maps[1])   # and it did move on


def test_moved_scene_renders_as_a_fresh_build():
    ensure_variant(None)
    motion = _frames()
    base = load_scene(BASE)
    array = load_marker(base)
    T_V_C = T_vehicle_cam_thesis()
    seq = SequenceRenderer()
    images = []
    for i in range(3):
        spec = frame_scene(base, motion, i, T_V_C, WAVE)
        images.append((spec, seq.render(spec, scene_geometry(spec, array), 4)[0]))
    assert seq.rebuilds == 1 and seq.updates == 2
    spec, moved = images[-1]
    fresh, _ = render_radiance(spec, scene_geometry(spec, array), 4, force_plugin=True)
    # same seed, same scene: the same samples; float32 vertices moved in place may differ in
    # their last bit, so a ray grazing an edge may land on the other side: rare pixels only
    differ = np.abs(moved - fresh) > 1e-5 * max(float(fresh.max()), 1e-12)
    assert differ.mean() < 0.002, differ.mean()
    assert np.abs(moved - fresh).mean() < 1e-4 * float(fresh.mean())
    # and the move did something: the first frame is another picture
    assert np.abs(images[0][1] - moved).mean() > 0.01 * float(fresh.mean())
