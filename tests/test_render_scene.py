"""Scene specs: validation before rendering, overrides, geometry and ground truth without Mitsuba."""

import math
from pathlib import Path

import cv2
import numpy as np
import pytest

from deckmark.errors import DeckmarkError
from deckmark.frames import transform_points
from deckmark.render.geometry import scene_geometry
from deckmark.render.groundtruth import ground_truth
from deckmark.render.load import load_scene

ROOT = Path(__file__).resolve().parents[1]
BASE = {"marker": {"array": "thesis_48h12_24in"}}


@pytest.mark.parametrize("bad, field, words", [
    ({"pose": {"rnage_m": 2}}, "pose.rnage_m", "unknown field"),
    ({"colour": "red"}, "colour", "unknown field"),
    ({"pose": {"range_m": "45deg"}}, "pose.range_m", "is an angle"),
    ({"pose": {"range_m": "3 furlongs"}}, "pose.range_m", "unknown length unit"),
    ({"pose": {"elevation_deg": "2m"}}, "pose.elevation_deg", "expected an angle"),
    ({"camera": {"fov_x_deg": 90, "fx": 100}}, "camera.fx", "implies fx"),
    ({"marker": {"array": "no_such_array"}}, "marker.array", "no array spec"),
    ({"pose": {"range_m": 0.002}}, "pose.range_m", "inside or under the deck"),
    ({"pose": {"range_m": 2, "elevation_deg": -30}}, "pose.range_m", "under the sea"),
    ({"sensor": {"exposure_s": -1}}, "sensor.exposure_s", "expected 'auto'"),
    ({"sun": {"elevation_deg": -5}}, "sun.elevation_deg", "above the horizon"),
    ({"render": {"integrator": "deckpath"}, "haze": {"visibility_m": 20, "model": "volume"}}, "render.integrator",
     "surfaces only"),
    ({"render": {"integrator": "bdpt"}}, "render.integrator", "'auto', 'path' or 'deckpath'"),
    ({"deck": {"size_m": [0.3, 0.3]}}, "marker.offset_m", "does not fit"),
    ({"camera": {"preset": "hasselblad"}}, "camera.preset", "unknown camera preset"),
    # lengths that must be positive, and no NaN or infinity anywhere
    ({"haze": {"visibility_m": 0}}, "haze.visibility_m", "greater than 0"),
    ({"shadow": {"height_m": "-1m"}}, "shadow.height_m", "greater than 0"),
    ({"deck": {"size_m": [3.0, 0]}}, "deck.size_m.1", "greater than 0"),
    ({"deck": {"freeboard_m": -0.5}}, "deck.freeboard_m", "greater than 0"),
    ({"spray": {"diameter_median_m": 0}}, "spray.diameter_median_m", "greater than 0"),
    ({"sensor": {"pixel_pitch_m": 0}}, "sensor.pixel_pitch_m", "greater than 0"),
    ({"motion": {"wave": {"amplitude_m": -0.1}}}, "motion.wave.amplitude_m", "greater than or equal to 0"),
    ({"pose": {"range_m": float("nan")}}, "pose.range_m", "finite"),
    ({"sun": {"irradiance_w_m2": float("inf")}}, "sun.irradiance_w_m2", "finite"),
    ({"motion": {"sea_state": 9}}, "motion.sea_state", "no wave condition in sea state 9"),
])
def test_bad_input_names_the_field(bad, field, words):
    with pytest.raises(DeckmarkError) as exc:
        load_scene({**BASE, **bad})
    assert exc.value.field == field and exc.value.source == "scene"
    assert words in exc.value.message


def test_bad_file_names_the_file(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("pose: {range_m: 2, tilt: 3}\n")
    with pytest.raises(DeckmarkError) as exc:
        load_scene(p)
    assert exc.value.source == str(p) and exc.value.field == "pose.tilt"
    with pytest.raises(DeckmarkError, match="no such scene file"):
        load_scene(tmp_path / "missing.yaml")


def test_haze_medium_uses_the_spec_phase_function():
    from deckmark.render.environment import haze_medium

    s = load_scene({**BASE, "haze": {"visibility_m": 20, "phase_g": 0.3}})
    assert haze_medium(s.haze)["phase"] == {"type": "hg", "g": 0.3}


def test_scene_grid_of_a_file_finds_its_marker_beside_it(tmp_path, monkeypatch):
    from deckmark.render.batch import scene_grid

    (tmp_path / "mine.array.json").write_text((ROOT / "scenarios/markers/tag36h11_24in.array.json").read_text())
    (tmp_path / "s.yaml").write_text("marker: {array: mine.array.json}\n")
    monkeypatch.chdir(ROOT)     # not the scene's folder
    specs = scene_grid(tmp_path / "s.yaml", {"pose.range_m": [2, 3]})
    assert [s.pose.range_m for s in specs] == [2.0, 3.0]
    assert all(s.source == str(tmp_path / "s.yaml") and s.name == "s" for s in specs)
    with pytest.raises(DeckmarkError) as exc:
        scene_grid(tmp_path / "s.yaml", {"pose.range_m": [2, -1]})
    assert exc.value.source == str(tmp_path / "s.yaml") and exc.value.field == "pose.range_m"


def test_overrides_units_and_negative_frames():
    s = load_scene(ROOT / "scenarios/render/thesis-hover.yaml",
                   overrides={"pose.range_m": "10ft", "spray.density_m3": 50, "camera.width_px": 160, "camera.height_px": 120})
    assert s.pose.range_m == pytest.approx(3.048)
    signed = load_scene({**BASE, "pose": {"deck_heave_m": "-5cm"}, "marker": {**BASE["marker"], "offset_m": ["-10cm", "2in"]}})
    assert signed.pose.deck_heave_m == pytest.approx(-0.05) and signed.marker.offset_m == pytest.approx((-0.1, 0.0508))
    assert s.spray.density_m3 == 50 and s.spray.diameter_median_m == pytest.approx(0.0015)
    assert s.camera_model().width_px == 160 and s.camera_model().fx == pytest.approx(393.9 / 4)
    neg = load_scene({"marker": None, "deck": {"clutter": 5}})
    geo = scene_geometry(neg)
    truth = ground_truth(neg, geo)
    assert truth["tags"] == [] and truth["array_name"] is None and len(geo.clutter) == 5


def test_every_ready_scene_loads():
    scenes = sorted((ROOT / "scenarios/render").glob("*.yaml"))
    assert {p.stem for p in scenes} >= {"thesis-faceon", "thesis-hover", "thesis-hover-spray", "thesis-hover-shadow",
                                       "thesis-hover-haze", "thesis-hover-seastate5"}
    for p in scenes:
        s = load_scene(p)
        assert s.camera_model().width_px == 640 and s.camera_model().height_px == 480


def test_pose_conventions_face_on_and_hover():
    face = load_scene(ROOT / "scenarios/render/thesis-faceon.yaml")
    t = ground_truth(face, scene_geometry(face))
    assert t["range_m"] == pytest.approx(2.0) and t["height_m"] == pytest.approx(2.0)
    assert t["view_angle_deg"] == pytest.approx(0.0, abs=1e-6) and t["tilt_deg"] == pytest.approx(0.0, abs=1e-6)
    T = np.array(t["T_cam_array"])
    # face-on with camera_yaw -90: the print's x and y are the image's x and y
    assert np.allclose(T[:3, :3], np.eye(3), atol=1e-9) and T[2, 3] == pytest.approx(2.0)
    hover = load_scene(ROOT / "scenarios/render/thesis-hover.yaml")
    t = ground_truth(hover, scene_geometry(hover))
    assert t["view_angle_deg"] == pytest.approx(45.0) and t["tilt_deg"] == pytest.approx(45.0)
    assert t["height_m"] == pytest.approx(3.0 * math.sin(math.radians(45)))
    # the array centre is on the optical axis
    c = transform_points(np.array(t["T_cam_array"]), np.zeros((1, 3)))[0]
    assert c[0] == pytest.approx(0.0, abs=1e-9) and c[1] == pytest.approx(0.0, abs=1e-9)


def test_ground_truth_corners_match_opencv_projectpoints():
    s = load_scene(ROOT / "scenarios/render/thesis-hover.yaml", overrides={"pose.camera_yaw_deg": 20, "pose.camera_roll_deg": 7})
    geo = scene_geometry(s)
    t = ground_truth(s, geo)
    cam = geo.camera
    T = geo.T_cam_array
    rvec, _ = cv2.Rodrigues(T[:3, :3])
    for tag, gt in zip(geo.array.tags, t["tags"]):
        pts, _ = cv2.projectPoints(np.asarray(tag.corners_m, float), rvec, T[:3, 3], cam.K, cam.dist)
        assert np.allclose(pts.reshape(-1, 2), np.array(gt["corners_px"]), atol=1e-6)
        assert len(gt["corners_in_image"]) == 4


def test_corners_beyond_the_lens_fold_are_not_in_the_image():
    from deckmark.render.groundtruth import project_L

    s = load_scene(ROOT / "scenarios/render/thesis-faceon.yaml")
    geo = scene_geometry(s)
    fold = geo.camera.fold_radius
    assert 1.2 < fold < 1.4    # thesis Table 3.2's k1..k3 turn back near r = 1.3 (about 52 deg off axis)
    # A point 56 deg off axis (r = 1.5) "projects" inside the image through the polynomial, yet
    # no ray reaches it: the renderer only traces r < fold.
    pts_cam = np.array([[-1.5, 0.0, 1.0], [-1.0, 0.0, 1.0]])
    uv = geo.camera.project(pts_cam)
    assert geo.camera.in_image(uv).all()
    uv2, ok = project_L(geo, transform_points(geo.T_L_cam, pts_cam))
    assert np.allclose(uv, uv2) and ok.tolist() == [False, True]


def test_shadow_and_spray_geometry_in_ground_truth():
    s = load_scene({**BASE, "pose": {"range_m": 3.0, "elevation_deg": 45},
                    "shadow": {"cover_fraction": 0.5, "from_azimuth_deg": 90, "size_m": [1.5, 1.5]},
                    "spray": {"density_m3": 200, "dome_drops": 2}})
    geo = scene_geometry(s)
    t = ground_truth(s, geo)
    assert t["shadow_fraction"] == pytest.approx(0.5, abs=0.03)
    assert t["spray_drops"] == len(geo.drops.radii_m) > 100
    assert t["spray_density_m3"] == 200 and t["dome_drops"] == 2
    assert all(0.0 <= tag["visible_fraction"] <= 1.0 for tag in t["tags"])
    # same seed, same drops
    assert np.array_equal(scene_geometry(s).drops.centers_L, geo.drops.centers_L)


def test_spray_occlusion_matches_brute_force():
    from deckmark.render.groundtruth import _segment_blocked_by_drops

    s = load_scene({**BASE, "pose": {"range_m": 3.0, "elevation_deg": 45},
                    "spray": {"density_m3": 400, "diameter_median_m": "5mm"}})
    geo = scene_geometry(s)
    pts = np.random.default_rng(0).uniform(-0.3, 0.3, (300, 3))
    pts[:, 2] = 0.0
    p = transform_points(geo.T_L_array, pts)
    o = geo.T_L_cam[:3, 3]
    fast = _segment_blocked_by_drops(o, p, geo.drops.centers_L, geo.drops.radii_m)
    d = p - o
    length = np.linalg.norm(d, axis=1)
    u = d / length[:, None]
    c, r = geo.drops.centers_L, geo.drops.radii_m
    s_ = np.clip(u @ (c - o).T, 0, length[:, None])
    closest = o + u[:, None, :] * s_[:, :, None]
    brute = np.any(((closest - c[None]) ** 2).sum(axis=2) < r[None] ** 2, axis=1)
    assert brute.sum() > 0 and np.array_equal(fast, brute)


def test_points_in_camera_is_the_inverse_of_pose_at_for_each_time():
    # project_L's vectorized motion model against the per-time 4x4 pose (the plugin's model)
    from deckmark.frames import invert_T
    from deckmark.render.camera_sensor import RayModel

    geo = scene_geometry(load_scene(ROOT / "scenarios/render/thesis-hover.yaml"))
    rng = np.random.default_rng(4)
    pts, t = rng.uniform(-2, 2, (50, 3)), rng.uniform(-0.01, 0.01, 50)
    for v, w in (((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)), ((2.0, -1.0, 0.5), (0.0, 0.0, 0.0)), ((2.0, -1.0, 0.5), (0.5, -0.3, 0.8))):
        ray = RayModel(geo.camera, geo.T_L_cam, velocity_cam_mps=np.array(v), angular_velocity_cam_rps=np.array(w))
        want = np.array([transform_points(invert_T(ray.pose_at(ti)), p[None])[0] for p, ti in zip(pts, t)])
        got = ray.points_in_camera(pts, t)
        assert np.allclose(got, want, atol=1e-12)
        assert np.max(np.abs(got - transform_points(invert_T(geo.T_L_cam), pts))) > (1e-3 if any(v) else -1)
