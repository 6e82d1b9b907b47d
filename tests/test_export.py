"""``deckmark export coco|bop``: real renders and a real bench run, read back with the formats' readers.

COCO is loaded with pycocotools (``COCO()``, and ``COCOeval`` on the ground truth as results);
BOP is read back as plain JSON, PNG and PLY and checked by projecting the array spec's corners
with ``cam_K``, ``cam_R_m2c`` and ``cam_t_m2c`` onto the truth's corners, moved into the pinhole
image with OpenCV's own undistortion (``cv2.undistortPoints`` run to convergence), within 1e-3 px: the frames
are static (global shutter, no motion), so the projection and the truth agree to the
undistortion's convergence.
"""

from __future__ import annotations

import copy
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import apriltag
import cv2
import numpy as np
import pandas as pd
import pytest

pycocotools = pytest.importorskip("pycocotools")
from pycocotools.coco import COCO  # noqa: E402
from pycocotools.cocoeval import COCOeval  # noqa: E402

from deckmark.camera import CameraModel  # noqa: E402
from deckmark.cli import main  # noqa: E402
from deckmark.markers.spec import load_array_spec  # noqa: E402
from deckmark.render.frame import render_frame  # noqa: E402
from deckmark.render.load import load_scene  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
TINY = ROOT / "scenarios" / "tiny-test.yaml"
ARRAY = load_array_spec(ROOT / "scenarios" / "markers" / "tag36h11_24in.array.json")
REPROJECTION_TOL_PX = 1e-3

# 160x120 renders of the 24-inch tag36h11 seen through the thesis's 125-degree lens (k1 = -0.428),
# with the camera turned so the tag sits where the distortion is strong, half out of the image,
# and behind drops on the dome; and one frame without a marker.
BASE = {"name": "export-test", "seed": 5,
        "camera": {"preset": "jevois-ar0135-125deg", "width_px": 160, "height_px": 120},
        "sensor": {"noise": False}, "marker": {"array": "tag36h11_24in"},
        "pose": {"range_m": 1.2, "azimuth_deg": 180, "elevation_deg": 90, "camera_yaw_deg": -90},
        "sun": {"elevation_deg": 60, "azimuth_deg": 135}, "render": {"spp": 8}}
VIEWS = {
    "offcentre": {"pose": {"camera_pitch_deg": -76.0}},
    "edge": {"pose": {"camera_pitch_deg": -55.0}},
    "hidden": {"spray": {"dome_drops": 40, "dome_drop_radius_px": 8.0}},
    "negative": {"marker": None},
}


def _scene(view: str) -> dict:
    d = copy.deepcopy(BASE)
    for key, value in VIEWS[view].items():
        d[key] = None if value is None else {**d.get(key, {}), **value}
    return d


@pytest.fixture(scope="module")
def render_dir(tmp_path_factory):
    out = tmp_path_factory.mktemp("render") / "out"
    records = {view: render_frame(load_scene(_scene(view)), out) for view in VIEWS}
    return out, records


@pytest.fixture(scope="module")
def bench_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench") / "tiny"
    proc = subprocess.run([sys.executable, "-m", "deckmark", "bench", str(TINY), "-o", str(out), "--no-progress"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def _export(*args) -> None:
    assert main(["export", *map(str, args), "--no-progress"]) == 0


def _truth(path: Path) -> dict:
    return json.loads(path.read_text())


def _leftovers(folder: Path) -> list[str]:
    return [p.name for p in folder.iterdir() if ".partial-" in p.name or ".old-" in p.name]


# -- COCO --------------------------------------------------------------------------------------

def test_coco_of_a_bench_run_loads_and_matches_the_truth(bench_run, tmp_path):
    dst = tmp_path / "coco"
    _export("coco", bench_run, "-o", dst)
    coco = COCO(str(dst / "annotations" / "keypoints.json"))
    frames = pd.read_parquet(bench_run / "frames.parquet").drop_duplicates("frame_id")
    assert len(coco.getImgIds()) == len(frames) == 6
    cats = coco.loadCats(coco.getCatIds())
    assert [(c["name"], c["keypoints"]) for c in cats] == [
        ("tag36h11", ["bottom_left", "bottom_right", "top_right", "top_left"])]
    assert cats[0]["skeleton"] == [[1, 2], [2, 3], [3, 4], [4, 1]]
    seen_annotations = 0
    for img in coco.loadImgs(coco.getImgIds()):
        row = frames[frames["frame_id"] == img["deckmark_frame_id"]].iloc[0]
        truth = _truth(bench_run / "frames" / f"{row.frame_id}.json")
        layout = "negatives" if row.is_negative else row.layout
        assert img["file_name"] == f"tiny-test_{layout}_{row.frame_index:04d}_r{truth['range_m']:.2f}m.png"
        assert (img["width"], img["height"]) == (160, 120)
        exported = dst / "images" / img["file_name"]
        assert exported.read_bytes() == (bench_run / "frames" / f"{row.frame_id}.png").read_bytes()
        anns = coco.loadAnns(coco.getAnnIds(imgIds=[img["id"]]))
        if row.is_negative:
            assert anns == [] and img["is_negative"]
            continue
        assert len(anns) == len(truth["tags"]) == 1
        ann, tag = anns[0], truth["tags"][0]
        category = coco.loadCats(ann["category_id"])[0]["name"]
        assert (ann["tag_id"], ann["family"], category) == (0, "tag36h11", "tag36h11")
        kp = np.array(ann["keypoints"], float).reshape(4, 3)
        # COCO's pixel (0, 0) is the top-left pixel's corner: the truth's (OpenCV) positions + 0.5
        assert np.array_equal(kp[:, :2], np.array(tag["corners_px"]) + 0.5)
        assert list(kp[:, 2]) == [2, 2, 2, 2] and ann["num_keypoints"] == 4
        x, y, w, h = ann["bbox"]
        assert np.all(kp[:, 0] >= x - 1e-9) and np.all(kp[:, 0] <= x + w + 1e-9)
        assert np.all(kp[:, 1] >= y - 1e-9) and np.all(kp[:, 1] <= y + h + 1e-9)
        quad = kp[:, :2]
        quad_area = 0.5 * abs(np.dot(quad[:, 0], np.roll(quad[:, 1], -1)) - np.dot(quad[:, 1], np.roll(quad[:, 0], -1)))
        # the outline bows with the distortion, a little at the image centre
        assert ann["area"] == pytest.approx(quad_area, rel=0.05)
        assert coco.annToMask(ann).sum() == pytest.approx(ann["area"], rel=0.25)
        seen_annotations += 1
    assert seen_annotations == 4


def test_coco_keypoint_evaluation_scores_the_truth_perfectly(bench_run, tmp_path):
    dst = tmp_path / "coco"
    _export("coco", bench_run, "-o", dst, "--link")
    gt = COCO(str(dst / "annotations" / "keypoints.json"))
    some = gt.loadImgs(gt.getImgIds())[0]
    fid = some["deckmark_frame_id"]
    assert os.stat(dst / "images" / some["file_name"]).st_ino == os.stat(bench_run / "frames" / f"{fid}.png").st_ino

    def ap(shift_px: float) -> float:
        results = [{"image_id": a["image_id"], "category_id": a["category_id"], "score": 1.0,
                    "keypoints": [v + (shift_px if i % 3 != 2 else 0) for i, v in enumerate(a["keypoints"])]}
                   for a in gt.loadAnns(gt.getAnnIds())]
        ev = COCOeval(gt, gt.loadRes(results), "keypoints")
        ev.params.kpt_oks_sigmas = np.full(4, 0.05)   # one per corner (COCO's default has 17, for people)
        ev.evaluate()
        ev.accumulate()
        ev.summarize()
        return float(ev.stats[0])

    assert ap(0.0) == pytest.approx(1.0)
    assert ap(3.0) < 0.6    # 3 px is half the 8 m tag's side: those detections must not match


def test_coco_visibility_flags_follow_the_truth(render_dir, tmp_path):
    out, recs = render_dir
    dst = tmp_path / "coco"
    _export("coco", out, "-o", dst)
    coco = COCO(str(dst / "annotations" / "keypoints.json"))
    by_frame = {img["deckmark_frame_id"]: img for img in coco.loadImgs(coco.getImgIds())}
    assert set(by_frame) == {r.frame_id for r in recs.values()}

    def annotation(view):
        img = by_frame[recs[view].frame_id]
        anns = coco.loadAnns(coco.getAnnIds(imgIds=[img["id"]]))
        return img, anns

    img, anns = annotation("negative")
    assert anns == [] and img["layout"] == "negatives"
    assert img["file_name"] == f"export-test_negatives_{recs['negative'].frame_id}_r1.20m.png"

    img, (ann,) = annotation("offcentre")
    assert img["file_name"] == f"export-test_tag36h11-24in_{recs['offcentre'].frame_id}_r1.20m.png"
    assert ann["keypoints"][2::3] == [2, 2, 2, 2] and ann["hidden_fraction"] == 0.0

    # half out of the image: two corners unlabelled (0, 0, 0), two visible; the box stops at the edge
    tag = recs["edge"].truth["tags"][0]
    assert tag["corners_in_image"] == [False, False, True, True]
    img, (ann,) = annotation("edge")
    kp = np.array(ann["keypoints"], float).reshape(4, 3)
    assert np.array_equal(kp[:2], np.zeros((2, 3)))
    assert np.array_equal(kp[2:, :2], np.array(tag["corners_px"][2:]) + 0.5) and list(kp[2:, 2]) == [2, 2]
    assert ann["num_keypoints"] == 2
    x, y, w, h = ann["bbox"]
    assert y + h == pytest.approx(120.0, abs=1e-9) and x >= 0 and x + w <= 160
    assert 0 < ann["area"] < w * h + 1e-9
    # where the corners are, out of the image or not, stays in the annotation
    assert np.allclose(np.array(ann["corners_px"], float), np.array(tag["corners_px"]) + 0.5, atol=0, rtol=0)

    # drops on the dome hide part of a tag that lies wholly in the image: its corners are v = 1
    tag = recs["hidden"].truth["tags"][0]
    assert all(tag["corners_in_image"]) and 0 < tag["visible_fraction"] < 1
    img, (ann,) = annotation("hidden")
    assert ann["keypoints"][2::3] == [1, 1, 1, 1] and ann["num_keypoints"] == 4
    assert ann["hidden_fraction"] == pytest.approx(1.0 - tag["visible_fraction"], abs=1e-12)


# -- BOP ---------------------------------------------------------------------------------------

def _bop_images(dst: Path) -> dict[str, dict]:
    info = json.loads((dst / "deckmark_export.json").read_text())
    return {im["frame_id"]: im for im in info["images"]}


def _scene_file(dst: Path, scene_id: int, name: str) -> dict:
    return json.loads((dst / "test" / f"{scene_id:06d}" / name).read_text())


def _reproject(K: np.ndarray, R: np.ndarray, t_mm: np.ndarray, points_m: np.ndarray) -> np.ndarray:
    p = (np.asarray(points_m, float) * 1000.0) @ R.T + t_mm
    uv = p @ K.T
    return uv[:, :2] / uv[:, 2:3]


def _opencv_undistort(truth: dict, uv: np.ndarray, K_new: np.ndarray) -> np.ndarray:
    c = truth["camera"]
    K = np.array([[c["fx"], 0, c["cx"]], [0, c["fy"], c["cy"]], [0, 0, 1]], float)
    dist = np.array([c["k1"], c["k2"], c["p1"], c["p2"], c["k3"]], float)
    # iterated to convergence: OpenCV's default 5 iterations fall short for this lens
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 500, 1e-12)
    return cv2.undistortPoints(np.asarray(uv, float).reshape(-1, 1, 2), K, dist, R=None, P=K_new,
                               criteria=crit).reshape(-1, 2)


@pytest.mark.parametrize("scale", [1.0, 0.7])
def test_bop_poses_reproject_the_array_onto_the_truth(render_dir, tmp_path, scale):
    out, recs = render_dir
    dst = tmp_path / "bop"
    _export("bop", out, "-o", dst, "--pinhole-scale", scale)
    images = _bop_images(dst)
    checked = 0
    for view, rec in recs.items():
        im = images[rec.frame_id]
        sid, key = im["scene_id"], str(im["im_id"])
        assert re.fullmatch(rf"test/{sid:06d}/gray/{im['im_id']:06d}\.png", im["file"]) and (dst / im["file"]).is_file()
        cam = _scene_file(dst, sid, "scene_camera.json")[key]
        c = rec.truth["camera"]
        K = np.array(cam["cam_K"], float).reshape(3, 3)
        assert np.allclose(K, [[scale * c["fx"], 0, c["cx"]], [0, scale * c["fy"], c["cy"]], [0, 0, 1]], rtol=1e-12)
        assert cam["depth_scale"] == 1.0
        T_cd = np.array(rec.truth["T_cam_deck"])
        assert np.allclose(np.array(cam["cam_R_w2c"]).reshape(3, 3), T_cd[:3, :3])
        assert np.allclose(cam["cam_t_w2c"], T_cd[:3, 3] * 1000.0)
        gt = _scene_file(dst, sid, "scene_gt.json")[key]
        if view == "negative":
            assert gt == [] and _scene_file(dst, sid, "scene_gt_tags.json")[key] == []
            continue
        (inst,) = gt
        assert inst["obj_id"] == 1
        R = np.array(inst["cam_R_m2c"], float).reshape(3, 3)
        t = np.array(inst["cam_t_m2c"], float)
        assert np.allclose(R @ R.T, np.eye(3), atol=1e-12)
        assert np.allclose(t, np.array(rec.truth["T_cam_array"])[:3, 3] * 1000.0, rtol=1e-12)
        (tag_rec,) = _scene_file(dst, sid, "scene_gt_tags.json")[key]
        for tag in rec.truth["tags"]:
            placed = ARRAY.tag(tag["family"], tag["id"])
            projected = _reproject(K, R, t, placed.corners_m)
            expected = _opencv_undistort(rec.truth, tag["corners_px"], K)
            inside = np.array(tag["corners_in_image"])
            assert inside.any()
            err = np.linalg.norm(projected - expected, axis=1)[inside]
            assert np.max(err) < REPROJECTION_TOL_PX, (view, err)
            written = np.array([p if p is not None else [np.nan, np.nan] for p in tag_rec["corners_px"]], float)
            assert np.max(np.linalg.norm(written - expected, axis=1)[inside]) < REPROJECTION_TOL_PX
            checked += int(inside.sum())
    assert checked == 4 + 2 + 4
    info = json.loads((dst / "models" / "models_info.json").read_text())["1"]
    assert info["size_x"] == pytest.approx(ARRAY.width_m * 1000)
    assert info["size_y"] == pytest.approx(ARRAY.height_m * 1000)
    assert info["size_z"] == 0 and info["min_x"] == pytest.approx(-ARRAY.width_m * 500)
    assert info["diameter"] == pytest.approx(np.hypot(ARRAY.width_m, ARRAY.height_m) * 1000)
    camera = json.loads((dst / "camera.json").read_text())
    assert camera["fx"] == pytest.approx(scale * recs["offcentre"].truth["camera"]["fx"])


def test_bop_model_is_the_array_rectangle_facing_minus_z(render_dir, tmp_path):
    out, _ = render_dir
    dst = tmp_path / "bop"
    _export("bop", out, "-o", dst)
    text = (dst / "models" / "obj_000001.ply").read_text().splitlines()
    assert text[:2] == ["ply", "format ascii 1.0"]
    body = text[text.index("end_header") + 1:]
    verts = np.array([[float(v) for v in line.split()] for line in body[:4]])
    faces = [[int(v) for v in line.split()] for line in body[4:]]
    assert np.allclose(np.abs(verts[:, :2]), [ARRAY.width_m * 500, ARRAY.height_m * 500]) and np.all(verts[:, 2] == 0)
    assert np.all(verts[:, 3:] == [0, 0, -1])
    for n, a, b, c in faces:
        assert n == 3
        normal = np.cross(verts[b, :3] - verts[a, :3], verts[c, :3] - verts[a, :3])
        assert normal[2] < 0   # the printed face looks toward -z (z points into the print)
    export = json.loads((dst / "deckmark_export.json").read_text())
    assert export["objects"]["1"]["array"] == "tag36h11_24in"


def test_bop_images_are_the_pinhole_view(render_dir, tmp_path):
    out, recs = render_dir
    dst = tmp_path / "bop"
    _export("bop", out, "-o", dst)
    rec = recs["offcentre"]
    im = _bop_images(dst)[rec.frame_id]
    gray = cv2.imread(str(dst / im["file"]), cv2.IMREAD_UNCHANGED)
    assert gray.shape == (120, 160) and gray.dtype == np.uint8
    K = np.array(_scene_file(dst, im["scene_id"], "scene_camera.json")[str(im["im_id"])]["cam_K"]).reshape(3, 3)
    (inst,) = _scene_file(dst, im["scene_id"], "scene_gt.json")[str(im["im_id"])]
    projected = _reproject(K, np.array(inst["cam_R_m2c"]).reshape(3, 3), np.array(inst["cam_t_m2c"]),
                           ARRAY.tags[0].corners_m)
    # libapriltag's pixel (0, 0) centre is at (0.5, 0.5)
    found = {d["id"]: np.array(d["lb-rb-rt-lt"]) - 0.5 for d in apriltag.apriltag("tag36h11").detect(gray)}
    assert 0 in found
    assert np.max(np.linalg.norm(found[0] - projected, axis=1)) < 0.5
    # the lens puts the two lower corners 5.5 px from there: the image was really undistorted
    assert np.max(np.linalg.norm(np.array(rec.truth["tags"][0]["corners_px"]) - projected, axis=1)) > 5.0
    # a wider pinhole (half the focal length) reaches past the lens's fold, 52 degrees off axis,
    # and past the distorted image's top and bottom: pixels there have no ray and are black,
    # those whose ray the lens images inside its image are the scene
    wide = tmp_path / "wide"
    _export("bop", out, "-o", wide, "--pinhole-scale", 0.5)
    gray = cv2.imread(str(wide / _bop_images(wide)[rec.frame_id]["file"]), cv2.IMREAD_UNCHANGED)
    pin = json.loads((wide / "camera.json").read_text())
    assert pin["fx"] == pytest.approx(0.5 * rec.truth["camera"]["fx"])
    lens = CameraModel.from_dict(rec.truth["camera"])
    vv, uu = np.mgrid[0:120, 0:160]
    x, y = (uu - pin["cx"]) / pin["fx"], (vv - pin["cy"]) / pin["fy"]
    r = np.hypot(x, y)
    seen = lens.in_image(lens.project(np.stack([x.ravel(), y.ravel(), np.ones(x.size)], axis=1)), margin_px=1.0)
    seen = seen.reshape(r.shape) & (r < 0.98 * lens.fold_radius)
    assert (r >= lens.fold_radius).sum() > 500 and seen.sum() > 5000
    assert np.all(gray[r >= lens.fold_radius] == 0) and np.all(gray[seen] > 0)


def test_bop_of_a_bench_run_has_a_scene_per_layout(bench_run, tmp_path):
    dst = tmp_path / "bop"
    _export("bop", bench_run, "-o", dst, "--split", "val")
    export = json.loads((dst / "deckmark_export.json").read_text())
    assert export["scenes"] == {"1": {"scenario": "tiny-test", "layout": "tag36h11"},
                                "2": {"scenario": "tiny-test", "layout": "negatives"}}
    for sid, n, objects in ((1, 4, 1), (2, 2, 0)):
        folder = dst / "val" / f"{sid:06d}"
        assert sorted(p.name for p in (folder / "gray").iterdir()) == [f"{i:06d}.png" for i in range(n)]
        gt = json.loads((folder / "scene_gt.json").read_text())
        assert sorted(gt, key=int) == [str(i) for i in range(n)] and all(len(v) == objects for v in gt.values())
        assert len(json.loads((folder / "scene_camera.json").read_text())) == n
    targets = json.loads((dst / "test_targets_bop19.json").read_text())
    assert sorted((t["scene_id"], t["im_id"]) for t in targets) == [(1, i) for i in range(4)]
    assert all(t["obj_id"] == 1 and t["inst_count"] == 1 for t in targets)
    frames = pd.read_parquet(bench_run / "frames.parquet").drop_duplicates("frame_id")
    assert [(im["layout"], im["frame_index"]) for im in export["images"]] == [
        ("negatives" if r.is_negative else r.layout, r.frame_index) for r in frames.itertuples()]


# -- bad input ---------------------------------------------------------------------------------

def _fails(capsys, *args) -> str:
    capsys.readouterr()
    assert main(["export", *map(str, args), "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("error: "), err
    return err


def test_bad_input_is_one_line_naming_the_file_and_nothing_is_written(render_dir, bench_run, tmp_path, capsys):
    out, recs = render_dir
    dst = tmp_path / "dst"

    empty = tmp_path / "empty"
    empty.mkdir()
    err = _fails(capsys, "coco", empty, "-o", dst)
    assert str(empty) in err and "expected a render folder" in err

    broken = tmp_path / "broken"
    shutil.copytree(out, broken)
    victim = broken / "frames" / f"{recs['hidden'].frame_id}.json"
    victim.write_bytes(victim.read_bytes()[:500])
    for fmt in ("coco", "bop"):
        err = _fails(capsys, fmt, broken, "-o", dst)
        assert str(victim) in err and "not valid JSON" in err

    victim = broken / "frames" / f"{recs['hidden'].frame_id}.json"
    truth = _truth(out / "frames" / victim.name)
    del truth["T_cam_array"]
    victim.write_text(json.dumps(truth))
    err = _fails(capsys, "coco", broken, "-o", dst)
    assert str(victim) in err and "field 'T_cam_array'" in err and "is missing" in err

    victim.write_text((out / "frames" / f"{recs['edge'].frame_id}.json").read_text())
    err = _fails(capsys, "coco", broken, "-o", dst)
    assert str(victim) in err and "names frame" in err      # another frame's truth under this name

    shutil.copy(out / "frames" / f"{recs['hidden'].frame_id}.json", victim)
    truth = _truth(victim)
    truth["tags"][0]["corners_px"] = truth["tags"][0]["corners_px"][:3]
    victim.write_text(json.dumps(truth))
    err = _fails(capsys, "bop", broken, "-o", dst)
    assert str(victim) in err and "tags[0].corners_px" in err

    shutil.copy(out / "frames" / f"{recs['hidden'].frame_id}.json", victim)
    png = broken / "frames" / f"{recs['hidden'].frame_id}.png"
    data = bytearray(png.read_bytes())
    data[-20] ^= 0xFF
    png.write_bytes(bytes(data))
    err = _fails(capsys, "coco", broken, "-o", dst)
    assert str(png) in err and "SHA-256" in err

    run = tmp_path / "run"
    shutil.copytree(bench_run, run)
    missing = pd.read_parquet(run / "frames.parquet")["frame_id"].iloc[0]
    (run / "frames" / f"{missing}.json").unlink()
    err = _fails(capsys, "bop", run, "-o", dst)
    assert str(run / "frames.parquet") in err and missing in err and "--frames-dir" in err
    (run / "frames.parquet").write_bytes(b"PAR1 not a table")
    err = _fails(capsys, "coco", run, "-o", dst)
    assert str(run / "frames.parquet") in err and "Parquet" in err

    for option, value in (("--pinhole-scale", 0), ("--split", "a/b")):
        err = _fails(capsys, "bop", out, "-o", dst, option, value)
        assert option in err and "expected" in err

    assert not dst.exists() and _leftovers(tmp_path) == []


def test_an_existing_folder_is_replaced_only_with_force(render_dir, tmp_path, capsys):
    out, _ = render_dir
    dst = tmp_path / "dst"
    dst.mkdir()
    (dst / "mine.txt").write_text("keep")
    err = _fails(capsys, "coco", out, "-o", dst)
    assert str(dst) in err and "--force" in err and (dst / "mine.txt").exists()
    err = _fails(capsys, "coco", out, "-o", out)
    assert "folder being exported" in err
    _export("coco", out, "-o", dst, "--force")
    assert not (dst / "mine.txt").exists() and (dst / "annotations" / "keypoints.json").is_file()
    assert _leftovers(tmp_path) == []


def test_a_failure_while_writing_leaves_nothing(render_dir, tmp_path, monkeypatch):
    from deckmark.bench.export import coco as coco_module

    out, _ = render_dir
    dst = tmp_path / "dst"
    calls = []

    real_place = coco_module.place_file

    def failing_place(src, dst_file, *, link):
        calls.append(src)
        if len(calls) == 3:
            raise OSError(28, "No space left on device")
        real_place(src, dst_file, link=link)

    monkeypatch.setattr(coco_module, "place_file", failing_place)
    with pytest.raises(OSError):
        coco_module.export_coco(out, dst, progress=False)
    assert len(calls) == 3 and not dst.exists() and _leftovers(tmp_path) == []


def test_categories_follow_each_familys_corner_order():
    from deckmark.bench.export.coco import categories

    cats = categories(["tag36h11", "aruco:DICT_4X4_50", "tag36h11"])
    assert [(c["id"], c["name"], c["corner_order"]) for c in cats] == [
        (1, "aruco:DICT_4X4_50", "opencv"), (2, "tag36h11", "apriltag")]
    assert cats[0]["keypoints"] == ["top_left", "top_right", "bottom_right", "bottom_left"]
    assert cats[1]["keypoints"] == ["bottom_left", "bottom_right", "top_right", "top_left"]


def test_the_frames_folder_itself_is_a_render_folder(render_dir, tmp_path):
    out, recs = render_dir
    _export("coco", out / "frames", "-o", tmp_path / "coco")
    doc = json.loads((tmp_path / "coco" / "annotations" / "keypoints.json").read_text())
    assert sorted(img["deckmark_frame_id"] for img in doc["images"]) == sorted(r.frame_id for r in recs.values())
    assert doc["info"]["deckmark"]["source_kind"] == "render"
