"""``deckmark detect``: table, JSON, and one-line errors for bad input."""

from __future__ import annotations

import json
import math

import cv2
import numpy as np
import pytest

from deckmark.bench.detect.pose import look_at_T_cam_array, render_planar_view
from deckmark.camera import load_camera
from deckmark.cli import main
from deckmark.frames import pose_error
from deckmark.markers.recursive import recursive_array
from deckmark.markers.spec import save_array_spec
from deckmark.markers.texture import array_texture

CAM = load_camera("jevois-ar0135-125deg")


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("detect_cli")
    spec = recursive_array("tagCustom48h12", [0, 1, 2, 3], 0.6096)
    spec_file = save_array_spec(spec, d / "thesis")
    tex, A = array_texture(spec, 4)
    T = look_at_T_cam_array([0.4, 0.2, -1.2])
    img = render_planar_view(tex, A, T, CAM, supersample=3)
    path = d / "frame.png"
    cv2.imwrite(str(path), img)
    return d, spec_file, path, T


def test_table_and_json(scene, capsys):
    d, spec_file, img, T = scene
    out = d / "out" / "detections.json"
    rc = main(["detect", str(img), "--family", "tagCustom48h12[0-3]", "--array", str(spec_file),
               "--camera", "jevois-ar0135-125deg", "--pose", "joint", "--pose", "largest_tag", "--mount", "thesis",
               "--json", str(out)])
    text = capsys.readouterr().out
    assert rc == 0
    assert "tagCustom48h12" in text and "joint" in text and "largest_tag" in text
    data = json.loads(out.read_text())
    (entry,) = data["images"]
    assert sorted(x["id"] for x in entry["detections"]) == [0, 1]
    T_est = np.array(entry["poses"]["joint"]["pose"]["T_cam_array"])
    dt, dr = pose_error(T_est, T)
    assert dt < 0.01 and math.degrees(dr) < 0.5
    assert np.array(entry["poses"]["joint"]["T_vehicle_deck"]).shape == (4, 4)
    assert data["config"]["bits_corrected"] == 2 and data["array"] == "tagCustom48h12_recursive_0-1-2-3"


def test_aruco_from_the_command_line(tmp_path, capsys):
    d = cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_50)
    img = np.full((240, 320), 255, np.uint8)
    img[40:160, 60:180] = cv2.aruco.generateImageMarker(d, 9, 120)
    path = tmp_path / "m.png"
    cv2.imwrite(str(path), cv2.cvtColor(img, cv2.COLOR_GRAY2BGR))  # colour files are converted
    rc = main(["detect", str(path), "--detector", "aruco", "--family", "DICT_4X4_50",
               "--aruco-param", "cornerRefinementMethod=CORNER_REFINE_SUBPIX"])
    assert rc == 0 and "aruco:DICT_4X4_50" in capsys.readouterr().out


def _error_line(capsys) -> str:
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and "Traceback" not in err[0]
    return err[0]


def test_bad_inputs_give_one_line(scene, tmp_path, capsys):
    d, spec_file, img, _ = scene
    deep = tmp_path / "deep.png"
    cv2.imwrite(str(deep), np.zeros((64, 64), np.uint16))
    bad_family = tmp_path / "fam.json"
    bad_family.write_text(json.dumps({"name": "x", "layout": "classic_8", "h": 3}))
    cam = tmp_path / "cam.yaml"
    cam.write_text("width_px: 640\nheight_px: 480\n")
    out = tmp_path / "never.json"
    small = tmp_path / "small.png"
    cv2.imwrite(str(small), np.full((120, 160), 128, np.uint8))
    cases = [
        # the edges refinement undistorts with the camera: it must be the images' camera
        ([str(small), "--corner-refinement", "edges", "--camera", "jevois-ar0135-125deg"],
         "image is 160x120 but camera jevois-ar0135-125deg is 640x480"),
        ([str(small), "--detector", "charuco", "--family", "DICT_4X4_50"], "field '--array'"),
        ([str(tmp_path / "missing.png")], "no such image"),
        ([str(deep)], "8-bit"),
        ([str(img), "--bits-corrected", "4"], "at most 3"),
        ([str(img), "--family", str(bad_family)], str(bad_family)),
        ([str(img), "--array", str(spec_file), "--camera", str(cam)], "fx"),
        ([str(img), "--detector", "aruco", "--family", "DICT_4X4_50", "--aruco-param", "nope"], "NAME=VALUE"),
        ([str(img), "--array", str(spec_file), "--camera", "generic-640x480-90deg", "--json", str(out),
          "--family", "tagNoSuch"], "unknown family"),
        # the option typed is named, in its own unit
        ([str(img), "--quad-decimate", "0.5"], "field '--quad-decimate (quad_decimate)': expected a number of at least 1"),
        ([str(img), "--decimate", "2"], "--decimate was renamed --quad-decimate"),
        ([str(img), "--threads", "2"], "--threads was renamed --nthreads"),
        ([str(img), "--critical-angle-deg", "200"], "field '--critical-angle-deg': expected an angle from 0 to 90"),
        # an output that cannot be written is refused before the detector runs
        ([str(img), "--json", str(tmp_path)], "is a folder"),
        ([str(img), "--json", str(img / "x.json")], "is a file, not a folder"),
    ]
    for args, words in cases:
        rc = main(["detect", *args])
        line = _error_line(capsys)
        assert rc == 2 and words in line, (args, line)
    assert not out.exists()


def test_every_quad_threshold_option_reaches_the_config(tmp_path, capsys):
    img = tmp_path / "g.png"
    cv2.imwrite(str(img), np.full((120, 160), 128, np.uint8))
    out = tmp_path / "o.json"
    assert main(["detect", str(img), "--family", "tag36h11", "--bits-corrected", "1", "--max-nmaxima", "4",
                 "--deglitch", "--min-cluster-pixels", "9", "--critical-angle-deg", "20", "--json", str(out)]) == 0
    c = json.loads(out.read_text())["config"]
    assert (c["max_nmaxima"], c["deglitch"], c["min_cluster_pixels"]) == (4, True, 9)
    assert c["critical_angle_deg"] == pytest.approx(20.0)
    assert "(no detections)" in capsys.readouterr().out


def test_every_option_is_explained():
    import click
    from deckmark.bench.detect.cli import cli
    for param in cli.params:
        # hidden options are the renamed flags, which only refuse themselves
        if isinstance(param, click.Option) and "--help" not in param.opts and not param.hidden:
            assert param.help and len(param.help) > 20, param.opts
