"""The spine: units, frames, camera model, atomic content-hashed output, the CLI's error path."""

import math
import subprocess
import sys

import cv2
import numpy as np
import pytest

from deckmark import camera as cam
from deckmark import frames, store, units
from deckmark.errors import DeckmarkError


def test_parse_length_units():
    assert units.parse_length("24in") == pytest.approx(0.6096)
    assert units.parse_length("610 mm") == pytest.approx(0.61)
    assert units.parse_length("2.5cm") == pytest.approx(0.025)
    assert units.parse_length("1m") == 1.0


@pytest.mark.parametrize("bad", ["24", 24, "-1in", "0m", "3 furlongs", "in"])
def test_parse_length_refuses(bad):
    with pytest.raises(DeckmarkError) as err:
        units.parse_length(bad, field="size", source="cli")
    assert "size" in str(err.value) and "cli" in str(err.value)


def test_euler321_round_trip_and_order():
    yaw, pitch, roll = 0.3, -0.2, 1.1
    R = frames.euler321_to_matrix(yaw, pitch, roll)
    assert np.allclose(R @ R.T, np.eye(3))
    assert np.allclose(frames.matrix_to_euler321(R), (yaw, pitch, roll))
    # intrinsic z-y-x: the first rotation is yaw about z
    assert np.allclose(frames.euler321_to_matrix(math.pi / 2, 0, 0) @ [1, 0, 0], [0, 1, 0])


def test_transforms_compose_and_invert():
    rng = np.random.default_rng(1)
    T_a_b = frames.make_T(frames.euler321_to_matrix(*rng.uniform(-1, 1, 3)), rng.normal(size=3))
    T_b_c = frames.make_T(frames.euler321_to_matrix(*rng.uniform(-1, 1, 3)), rng.normal(size=3))
    p_c = rng.normal(size=(5, 3))
    direct = frames.transform_points(T_a_b @ T_b_c, p_c)
    chained = frames.transform_points(T_a_b, frames.transform_points(T_b_c, p_c))
    assert np.allclose(direct, chained)
    assert np.allclose(frames.invert_T(T_a_b) @ T_a_b, np.eye(4))
    t_err, r_err = frames.pose_error(T_a_b @ frames.make_T(frames.rot_z(0.01)), T_a_b)
    assert t_err == pytest.approx(0.0, abs=1e-12) and r_err == pytest.approx(0.01)


def test_camera_projection_matches_opencv_with_distortion():
    c = cam.JEVOIS_AR0135_125DEG
    rng = np.random.default_rng(0)
    pts = rng.uniform([-0.6, -0.45, 1.0], [0.6, 0.45, 3.0], (200, 3))
    ours = c.project(pts)
    ref = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), c.K, c.dist)[0].reshape(-1, 2)
    assert np.abs(ours - ref).max() < 1e-9
    back = c.undistort_pixels(ours)
    assert np.abs(back - pts[:, :2] / pts[:, 2:]).max() < 1e-9


def test_thesis_table_3_2_rows_restored():
    # Thesis Table 3.2 prints f_y 331.1 and p_x 393.3; the preset restores f_y 393.3, p_x 331.1.
    c = cam.load_camera("jevois-ar0135-125deg")
    assert (c.fx, c.fy, c.cx, c.cy) == (393.9, 393.3, 331.1, 256.0)
    assert tuple(c.dist) == (-0.428, 0.215, -3.66e-3, -9.51e-4, -5.74e-2)


def test_camera_fov_and_scaling():
    c = cam.camera_from_fov("t", 640, 480, 90.0)
    assert c.fx == pytest.approx(320.0) and c.cx == 319.5 and c.cy == 239.5
    s = c.scaled(160, 120)
    assert s.fx == pytest.approx(80.0) and s.cx == pytest.approx(79.5)
    # a point on the optical axis stays on it
    assert np.allclose(s.project([[0, 0, 1]]), [[79.5, 59.5]])


def test_camera_file_errors(tmp_path):
    f = tmp_path / "cam.yaml"
    f.write_text("width_px: 640\nheight_px: 480\nfov_x_deg: 90\nfx: 500\n")
    with pytest.raises(DeckmarkError, match="fx"):
        cam.load_camera(f)
    f.write_text("width_px: 640\nheight_px: 480\nfocal: 3\n")
    with pytest.raises(DeckmarkError, match="focal"):
        cam.load_camera(f)
    f.write_text("preset: jevois-ar0135-125deg\nwidth_px: 320\nheight_px: 240\n")
    assert cam.load_camera(f).fx == pytest.approx(393.9 / 2)
    with pytest.raises(DeckmarkError, match="preset"):
        cam.load_camera(tmp_path / "missing.yaml")


@pytest.mark.parametrize("text,field,words", [
    ("width_px: abc\nheight_px: 480\nfov_x_deg: 60\n", "width_px", "positive whole number of pixels"),
    ("width_px: 640\nheight_px: 480\nfov_x_deg: 60\nfx: abc\n", "fx", "positive focal length"),
    ("width_px: 640\nheight_px: 480\nfov_x_deg: 60\nname: [1]\n", "name", "camera name"),
    ("preset: jevois-60deg\nwidth_px: abc\n", "width_px", "positive whole number of pixels"),
    ("preset: [1]\n", "preset", "unknown preset"),
    ("width_px: 640\nheight_px: 480\nfx: 300\nfy: 300\ncx: abc\n", "cx", "finite number"),
])
def test_bad_camera_fields_name_the_file_and_field(tmp_path, text, field, words):
    f = tmp_path / "cam.yaml"
    f.write_text(text)
    with pytest.raises(DeckmarkError, match=words) as info:
        cam.load_camera(f)
    assert info.value.source == str(f) and info.value.field == field


def test_undecodable_mapping_file_is_a_deckmark_error(tmp_path):
    f = tmp_path / "cam.yaml"
    f.write_bytes(b"\xa6\xff\x00binary")
    with pytest.raises(DeckmarkError, match="is not UTF-8") as info:
        cam.load_camera(f)
    assert info.value.source == str(f)


def test_content_hash_is_canonical():
    assert store.content_hash({"a": 1, "b": [1, 2]}) == store.content_hash({"b": [1, 2], "a": 1})
    assert store.content_hash({"a": 1}) != store.content_hash({"a": 2})


def test_atomic_write_keeps_old_file_on_failure(tmp_path):
    target = tmp_path / "x.txt"
    store.atomic_write_text(target, "old")
    with pytest.raises(RuntimeError):
        with store.atomic_path(target) as tmp:
            tmp.write_text("half")
            raise RuntimeError("crash mid-write")
    assert target.read_text() == "old"
    assert [p.name for p in tmp_path.iterdir()] == ["x.txt"]


def test_cli_help_lists_every_area():
    out = subprocess.run([sys.executable, "-m", "deckmark", "--help"], capture_output=True, text=True)
    assert out.returncode == 0
    for name in ("families", "markers", "render", "detect", "armcost", "bench", "report"):
        assert name in out.stdout


def test_atomic_files_get_the_usual_mode(tmp_path):
    import os
    mask = os.umask(0o022)
    try:
        path = store.atomic_write_text(tmp_path / "a.txt", "x")
        with store.atomic_path(tmp_path / "b.bin") as tmp:
            tmp.write_bytes(b"y")
    finally:
        os.umask(mask)
    assert (path.stat().st_mode & 0o777) == 0o644
    assert ((tmp_path / "b.bin").stat().st_mode & 0o777) == 0o644


def test_fold_radius_of_the_thesis_lens():
    c = cam.JEVOIS_AR0135_125DEG
    r = c.fold_radius
    # the radial derivative vanishes there, and the distorted radius peaks
    assert 1.28 < r < 1.29
    f = lambda x: x * (1 + c.k1 * x**2 + c.k2 * x**4 + c.k3 * x**6)
    assert f(r) > f(r * 0.99) and f(r) > f(r * 1.01)
    assert cam.camera_from_fov("pin", 640, 480, 90.0).fold_radius == math.inf
    # barrel-only k1 < 0 folds at 1/sqrt(-3 k1)
    assert cam.CameraModel("k1", 640, 480, 300, 300, 320, 240, k1=-0.1).fold_radius == pytest.approx(1 / math.sqrt(0.3))


def test_unwritable_destination_is_a_deckmark_error(tmp_path):
    from deckmark.errors import DeckmarkError
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    # a folder that cannot be made (a file is in the way) names the destination, not a temp file
    with pytest.raises(DeckmarkError, match=r"a_file/out\.json: cannot write"):
        store.atomic_write_text(blocker / "out.json", "{}")
    with pytest.raises(DeckmarkError, match=r"a_file/frame\.exr: cannot write"):
        with store.atomic_path(blocker / "frame.exr"):
            pass
    assert blocker.read_text() == "x"


def test_bad_yaml_is_one_line_naming_the_place(tmp_path):
    bad = tmp_path / "scene.yaml"
    bad.write_text("camera:\n  preset: [unclosed\n")
    with pytest.raises(DeckmarkError) as err:
        store.read_mapping(bad, what="scene")
    text = str(err.value)
    assert "\n" not in text and str(bad) in text and "line 3" in text
