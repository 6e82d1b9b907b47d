"""The ctypes AprilTag detector against the real libapriltag 3.4.5 and the wheel's own binding."""

from __future__ import annotations

import ctypes
import gc
import json
import math

import numpy as np
import pytest

import apriltag as wheel

from deckmark.bench.detect import apriltag as ad
from deckmark.camera import CameraModel
from deckmark.errors import DeckmarkError, MissingToolError
from deckmark.families.family import Family
from deckmark.families.generator import generate
from deckmark.families.libapriltag import CFamily
from deckmark.families.registry import load_family
from deckmark.bench.detect.apriltag import (AprilTagDetector, check_bits_corrected, decode_table_bytes,
                                              family_image)
from deckmark.bench.detect import DetectorConfig, as_image_u8, make_detector
from deckmark.bench.detect.pose import look_at_T_cam_array, render_planar_view

CAM = CameraModel("test-pinhole", 640, 480, 500.0, 500.0, 319.5, 239.5)


def _skip_without_compiled_readout():
    # scripts/setup.d/25-families.sh installs the C compiler it needs (as root)
    from deckmark.bench.detect import apriltag_frame

    try:
        apriltag_frame.load(ad._FRAME_LAYOUT)
    except MissingToolError as e:
        pytest.skip(f"no compiled AprilTag readout: {e}")


def tag_scene(family: Family, ids, *, px_per_cell=8, size=(480, 640), seed=0) -> np.ndarray:
    """libapriltag's own tag images (apriltag_to_image), scaled, on a grey background, plus
    one warped copy so corners fall off the pixel grid."""
    rng = np.random.default_rng(seed)
    img = np.full(size, 200, np.uint8)
    x = 20
    for tag_id in ids:
        a = np.kron(family_image(family, tag_id), np.ones((px_per_cell, px_per_cell), np.uint8))
        h, w = a.shape
        y = int(rng.integers(10, size[0] - h - 10))
        img[y:y + h, x:x + w] = a
        x += w + 15
    return img


def warped_tag(family: Family, tag_id: int, T_cam_tag_pos, camera=CAM, supersample=3) -> np.ndarray:
    a = family_image(family, tag_id)
    ppc = 16
    tex = np.kron(a, np.ones((ppc, ppc), np.uint8))
    cell = 0.02
    s = cell / ppc
    half = a.shape[0] * cell / 2
    A = np.array([[s, 0, -half + s / 2], [0, s, -half + s / 2], [0, 0, 1.0]])
    T = look_at_T_cam_array(T_cam_tag_pos)
    return render_planar_view(tex, A, T, camera, supersample=supersample, background=230)


# -- layouts and the library -----------------------------------------------------------------

def test_struct_layout_checked_against_library_defaults():
    lib = ad._lib()
    td = lib.apriltag_detector_create()
    try:
        d = td.contents
        assert (d.nthreads, d.quad_decimate, d.decode_sharpening, d.qtp.min_cluster_pixels) == (1, 2.0, 0.25, 5)
        assert d.qtp.max_line_fit_mse == 10.0 and d.qtp.min_white_black_diff == 5
    finally:
        lib.apriltag_detector_destroy(td)


def test_every_parameter_reaches_the_c_struct():
    fam = load_family("tag16h5")
    cfg = DetectorConfig(family="tag16h5", bits_corrected=1, quad_decimate=1.5, quad_sigma=0.8, refine_edges=False,
                         decode_sharpening=0.5, nthreads=2, min_cluster_pixels=9, max_nmaxima=7,
                         critical_angle_deg=20.0, max_line_fit_mse=4.5, min_white_black_diff=11,
                         deglitch=True)
    with AprilTagDetector(fam, bits_corrected=1, config=cfg) as det:
        d = det._td.contents
        assert d.nthreads == 2 and d.quad_decimate == 1.5 and d.quad_sigma == pytest.approx(0.8)
        assert d.refine_edges == 0 and d.decode_sharpening == 0.5
        q = d.qtp
        assert (q.min_cluster_pixels, q.max_nmaxima, q.min_white_black_diff, q.deglitch) == (9, 7, 11, 1)
        assert q.cos_critical_rad == pytest.approx(math.cos(math.radians(20)), abs=1e-6)
        assert q.max_line_fit_mse == pytest.approx(4.5)
        assert det.decode_table_bytes == [decode_table_bytes(30, 16, 1)]


def test_quad_parameters_change_what_is_found():
    fam = load_family("tag36h11")
    img = tag_scene(fam, [3, 8], px_per_cell=6)
    with make_detector(DetectorConfig(family="tag36h11", bits_corrected=1)) as det:
        assert sorted(d.id for d in det.detect(img)) == [3, 8]
    # a tag of 60 x 60 pixels has fewer than 100000 pixels in its cluster
    with make_detector(DetectorConfig(family="tag36h11", bits_corrected=1, min_cluster_pixels=100000)) as det:
        assert len(det.detect(img)) == 0


# -- cross-check against the wheel's own binding ------------------------------------------------

@pytest.mark.parametrize("readout", ["c", "python"])
@pytest.mark.parametrize("family_name, decimate, refine", [("tag36h11", 2.0, True), ("tag36h11", 1.0, False),
                                                           ("tagStandard41h12", 1.0, True),
                                                           ("tagCircle21h7", 2.0, True)])
def test_results_equal_the_wheel_binding(family_name, decimate, refine, readout):
    if readout == "c":
        _skip_without_compiled_readout()
    fam = load_family(family_name)
    images = [tag_scene(fam, [0, 5, 11], px_per_cell=7, seed=1),
              warped_tag(fam, 4, [0.05, -0.03, -0.55]),
              warped_tag(fam, 9, [0.25, 0.1, -0.5])]
    ours = AprilTagDetector.from_config(DetectorConfig(family=family_name, bits_corrected=1, quad_decimate=decimate,
                                                       refine_edges=refine), readout=readout)
    assert ours.readout == readout
    theirs = wheel.apriltag(family_name, threads=1, maxhamming=1, decimate=decimate, blur=0.0, refine_edges=refine)
    n = 0
    with ours:
        for img in images:
            a = sorted(ours.detect(img), key=lambda d: (d.id, d.center_px[0]))
            b = sorted(theirs.detect(img), key=lambda d: (d["id"], d["center"][0]))
            assert [d.id for d in a] == [d["id"] for d in b]
            for da, db in zip(a, b):
                n += 1
                assert da.hamming == db["hamming"]
                assert da.decision_margin == pytest.approx(db["margin"], abs=1e-4)
                # Detection records use OpenCV's pixel centres: libapriltag's values minus 0.5
                assert np.max(np.abs(da.corners_px + 0.5 - np.asarray(db["lb-rb-rt-lt"]))) < 1e-6
                assert np.max(np.abs(da.center_px + 0.5 - np.asarray(db["center"]))) < 1e-6
                H = np.asarray(db["homography"])
                Hours = np.array([[1, 0, 0.5], [0, 1, 0.5], [0, 0, 1.0]]) @ da.homography
                assert np.allclose(Hours / Hours[2, 2], H / H[2, 2], atol=1e-6)
    assert n >= 5


def test_corner_order_and_pixel_convention():
    # A tag whose border square covers pixels [80, 80 + 8*8) exactly: its edges are at 79.5
    # and 143.5 in OpenCV's pixel-centre convention.
    fam = load_family("tag36h11")
    a = np.kron(family_image(fam, 0), np.ones((8, 8), np.uint8))
    img = np.full((240, 240), 255, np.uint8)
    img[72:72 + 80, 72:72 + 80] = a
    with make_detector(DetectorConfig(family="tag36h11", bits_corrected=0, quad_decimate=1.0)) as det:
        (d,) = det.detect(img)
    lo, hi = 80 - 0.5, 80 + 64 - 0.5
    # lb, rb, rt, lt as the image is viewed (y down)
    assert np.allclose(d.corners_px, [[lo, hi], [hi, hi], [hi, lo], [lo, lo]], atol=1e-6)
    assert np.allclose(d.center_px, [(lo + hi) / 2] * 2, atol=1e-6)
    h = d.homography @ np.array([-1.0, 1.0, 1.0])
    assert np.allclose(h[:2] / h[2], [lo, hi], atol=1e-6)


# -- families -------------------------------------------------------------------------------

def test_subset_reports_original_ids():
    fam = load_family("tag36h11")
    img = tag_scene(fam, [42, 7, 100], px_per_cell=6)
    with make_detector(DetectorConfig(family="tag36h11[100,42]", bits_corrected=2)) as det:
        found = sorted((d.family, d.id) for d in det.detect(img))
    assert found == [("tag36h11", 42), ("tag36h11", 100)]


def test_tag_custom_48h12_subset_at_two_bits():
    fam = load_family("tagCustom48h12")
    img = tag_scene(fam, [0, 3, 2], px_per_cell=6)
    with make_detector(DetectorConfig(family="tagCustom48h12[0-3]", bits_corrected=2)) as det:
        ids = sorted(d.id for d in det.detect(img))
    assert ids == [0, 2, 3]


def test_tag_custom_24h13_is_detected_with_right_ids():
    fam = load_family("tagCustom24h13")
    img = tag_scene(fam, [1, 0], px_per_cell=9)
    with make_detector(DetectorConfig(family="tagCustom24h13", bits_corrected=3)) as det:
        found = sorted((d.family, d.id, d.hamming) for d in det.detect(img))
    assert found == [("tagCustom24h13", 0, 0), ("tagCustom24h13", 1, 0)]


def test_generated_family_from_json_is_detected(tmp_path):
    fam = generate("standard_7", 5, max_codes=6, name="tagTestGen25h5")
    path = tmp_path / "tagTestGen25h5.json"
    path.write_text(json.dumps(fam.to_dict()))
    img = tag_scene(fam, [5, 2, 0], px_per_cell=9)
    with make_detector(DetectorConfig(family=str(path), bits_corrected=1)) as det:
        found = sorted((d.family, d.id) for d in det.detect(img))
    assert found == [("tagTestGen25h5", 0), ("tagTestGen25h5", 2), ("tagTestGen25h5", 5)]


def test_corrupted_bits_are_corrected_up_to_bits_corrected():
    fam = load_family("tag36h11")
    a = family_image(fam, 5)
    # flip two data cells (inside the border: layout cells 2..7)
    a[3, 3] = 255 - a[3, 3]
    a[5, 6] = 255 - a[5, 6]
    img = np.full((200, 200), 255, np.uint8)
    img[20:120, 20:120] = np.kron(a, np.ones((10, 10), np.uint8))
    with make_detector(DetectorConfig(family="tag36h11", bits_corrected=1)) as det:
        assert len(det.detect(img)) == 0
    with make_detector(DetectorConfig(family="tag36h11", bits_corrected=2)) as det:
        (d,) = det.detect(img)
    assert (d.id, d.hamming) == (5, 2)


# -- limits the library does not report ----------------------------------------------------------

def test_library_silently_never_decodes_beyond_three_bits():
    # What the check below protects against: libapriltag 3.4.5 accepts bits_corrected 4, builds
    # no decode table (family->impl stays NULL) and then finds nothing.
    lib = ad._lib()
    fam = load_family("tag16h5")
    img = tag_scene(fam, [3], px_per_cell=10)
    td = lib.apriltag_detector_create()
    cfam = CFamily(fam)
    try:
        lib.apriltag_detector_add_family_bits(td, cfam.ptr, 4)
        assert not cfam.ptr.contents.impl
        im = ad.image_u8_t(img.shape[1], img.shape[0], img.shape[1], img.ctypes.data)
        za = lib.apriltag_detector_detect(td, ctypes.byref(im))
        assert za.contents.size == 0 and td.contents.nquads >= 1
        lib.apriltag_detections_destroy(za)
    finally:
        lib.apriltag_detector_destroy(td)
    with pytest.raises(DeckmarkError, match="at most 3"):
        make_detector(DetectorConfig(family="tag16h5", bits_corrected=4))


def test_decode_table_size_and_limits():
    # tagCustom48h12: 42211 codes of 48 bits; at 2 bits the table is 3 * 42211 * (1 + 48 + 48*47) slots
    assert decode_table_bytes(42211, 48, 2) == 3 * 42211 * (1 + 48 + 48 * 47) * 16
    fam = load_family("tagCustom48h12")
    with pytest.raises(DeckmarkError, match="decode table") as e:
        check_bits_corrected(fam, 2, max_table_bytes=10**9)
    assert e.value.field == "bits_corrected" and "tagCustom48h12[0-3]" in str(e.value)
    with pytest.raises(DeckmarkError, match="beyond libapriltag's int"):
        check_bits_corrected(fam, 3)
    assert check_bits_corrected(fam, 1, max_table_bytes=10**9) == decode_table_bytes(42211, 48, 1)


# -- lifetimes --------------------------------------------------------------------------------

def _rss() -> int:
    import psutil

    return psutil.Process().memory_info().rss


def test_ten_thousand_detections_do_not_grow_memory():
    fam = load_family("tag16h5")
    img = tag_scene(fam, [1, 2], px_per_cell=4, size=(64, 120))
    with make_detector(DetectorConfig(family="tag16h5", bits_corrected=0, quad_decimate=1.0)) as det:
        n = 0
        for _ in range(300):
            n += len(det.detect(img))
        gc.collect()
        before = _rss()
        while n < 10_300:
            n += len(det.detect(img))
        gc.collect()
        after = _rss()
    assert n >= 10_300
    assert after - before < 4 * 2**20, f"RSS grew by {(after - before) / 2**20:.1f} MiB over 10000 detections"


def test_detectors_are_freed():
    fam = load_family("tag36h11")
    img = tag_scene(fam, [1], px_per_cell=4, size=(80, 80))
    for _ in range(20):
        with AprilTagDetector(fam, bits_corrected=1) as det:
            det.detect(img)
    gc.collect()
    before = _rss()
    for _ in range(200):  # each builds and frees a 587 * 37 * 3 * 16 = 1 MB decode table
        det = AprilTagDetector(fam, bits_corrected=1)
        det.detect(img)
        det.close()
    gc.collect()
    assert _rss() - before < 8 * 2**20
    det.close()  # twice is fine
    with pytest.raises(DeckmarkError, match="closed"):
        det.detect(img)


# -- bad input --------------------------------------------------------------------------------

@pytest.mark.parametrize("image, words", [
    (np.zeros((100, 100), np.float32), "8-bit"),
    (np.zeros((100, 100, 3), np.uint8), "single-channel"),
    (np.zeros((0, 0), np.uint8), "at least"),
    (np.zeros((3, 200), np.uint8), "at least"),
    ([[0, 1], [1, 0]], "numpy array"),
])
def test_bad_images_are_refused(image, words):
    with make_detector(DetectorConfig(family="tag16h5", bits_corrected=0)) as det:
        with pytest.raises(DeckmarkError, match=words) as e:
            det.detect(image)
    assert e.value.field == "image"


def test_image_too_small_for_the_decimation_is_refused_not_crashed():
    # libapriltag 3.4.5 dies with a segmentation fault on an 8-pixel-high image at quad_decimate 4
    # (decimated to 2 rows); the wrapper refuses it first.
    img = np.zeros((8, 300), np.uint8)
    with make_detector(DetectorConfig(family="tag16h5", bits_corrected=0, quad_decimate=4.0)) as det:
        with pytest.raises(DeckmarkError, match="too small for quad_decimate"):
            det.detect(img)
        det.detect(np.zeros((16, 300), np.uint8))  # 4 rows after decimation: fine
    with make_detector(DetectorConfig(family="tag16h5", bits_corrected=0, quad_decimate=1.0)) as det:
        det.detect(img)


def test_strided_view_is_accepted():
    fam = load_family("tag36h11")
    img = tag_scene(fam, [3], px_per_cell=6)
    view = np.asfortranarray(img)
    assert as_image_u8(view).flags["C_CONTIGUOUS"]
    with make_detector(DetectorConfig(family="tag36h11", bits_corrected=1)) as det:
        assert [d.id for d in det.detect(view)] == [3]


@pytest.mark.parametrize("changes, field", [
    ({"bits_corrected": -1}, "bits_corrected"), ({"quad_decimate": 0.5}, "quad_decimate"),
    ({"nthreads": 0}, "nthreads"), ({"refine_edges": "yes"}, "refine_edges"),
    ({"detector": ""}, "detector"), ({"critical_angle_deg": 95.0}, "critical_angle_deg"),
    ({"corner_refinement": "subpix"}, "corner_refinement"), ({"quad_sigma": float("nan")}, "quad_sigma"),
])
def test_bad_config_names_the_field(changes, field):
    with pytest.raises(DeckmarkError) as e:
        DetectorConfig(**changes)
    assert e.value.field == field
    with pytest.raises(DeckmarkError) as e:
        DetectorConfig.from_dict({"familly": "tag36h11"}, source="sweep.yaml")
    assert e.value.field == "familly" and e.value.source == "sweep.yaml"


def test_old_setting_name_is_refused_naming_the_new_one():
    # critical_angle_rad took radians where every other angle a user types is in degrees: a
    # scenario still using it must stop, not be read in the wrong unit
    with pytest.raises(DeckmarkError) as e:
        DetectorConfig.from_dict({"critical_angle_rad": 0.2}, source="sweep.yaml")
    assert e.value.field == "critical_angle_rad" and "critical_angle_deg" in str(e.value)
    assert DetectorConfig.from_dict({"critical_angle_deg": 20}).critical_angle_deg == 20.0


def test_unregistered_detector_is_refused_by_the_registry():
    # which detectors exist is the registry's to say: the config is data, and every way in
    # (make_detector, a scenario's plan via check_config, the CLI's choice) asks the registry
    from deckmark.bench.detect.registry import DETECTORS, check_config

    config = DetectorConfig(detector="orb")
    for call in (make_detector, check_config):
        with pytest.raises(DeckmarkError, match="unknown detector 'orb'; expected one of apriltag, aruco") as e:
            call(config)
        assert e.value.field == "detector"
    assert list(DETECTORS) == ["apriltag", "aruco", "charuco", "wpilib", "rapidtag", "napa"]


def test_bad_family_file_is_refused(tmp_path):
    fam = load_family("tag16h5")
    d = fam.to_dict()
    d["h"] = 99
    path = tmp_path / "bad.json"
    path.write_text(json.dumps(d))
    with pytest.raises(DeckmarkError) as e:
        make_detector(DetectorConfig(family=str(path)))
    assert e.value.source == str(path)
    with pytest.raises(DeckmarkError, match="unknown family"):
        make_detector(DetectorConfig(family="tagNoSuch99h9"))


def test_config_is_hashable_and_round_trips():
    a = DetectorConfig(family="tag36h11", aruco_params={"adaptiveThreshWinSizeMin": 5})
    b = DetectorConfig.from_dict(a.to_dict())
    assert a == b and hash(a) == hash(b) and a.config_id == b.config_id
    assert a.replace(quad_decimate=1.0).config_id != a.config_id
    assert len({a, b, a.replace(nthreads=2)}) == 2


@pytest.mark.parametrize("name", ["tag16h5", "tag25h9", "tag36h11", "tagCircle21h7", "tagCircle49h12",
                                  "tagStandard41h12", "tagStandard52h13", "tagCustom48h12"])
def test_every_builtin_family_first_and_last_id(name):
    fam = load_family(name)
    last = int(fam.ids[-1])
    img = tag_scene(fam, [0, last], px_per_cell=5)
    bits = 0 if name == "tagCustom48h12" else 1  # 48h12 at 1 bit: a 99 MB table; 0 is enough here
    with make_detector(DetectorConfig(family=name, bits_corrected=bits)) as det:
        fr = det.detect(img)
    assert sorted(d.id for d in fr) == [0, last]
    assert all(d.family == name and d.hamming == 0 for d in fr)
    assert fr.nquads >= 2


def test_threads_give_the_same_detections():
    fam = load_family("tag36h11")
    img = tag_scene(fam, [1, 2, 3, 4], px_per_cell=6)
    found = []
    for n in (1, 2):
        with make_detector(DetectorConfig(family="tag36h11", bits_corrected=1, nthreads=n)) as det:
            fr = det.detect(img)
        found.append(sorted((d.id, tuple(np.round(d.corners_px.ravel(), 9))) for d in fr))
    assert found[0] == found[1] and len(found[0]) == 4


# -- the per-frame readout ------------------------------------------------------------------------

def _as_tuples(fr):
    return sorted((d.family, d.id, d.hamming, d.decision_margin, d.corners_px.tobytes(), d.center_px.tobytes(),
                   d.homography.tobytes()) for d in fr)


def test_every_image_form_gives_the_same_detections():
    # The fast path hands a C-contiguous uint8 array to the library as it is; read-only,
    # Fortran-ordered, row-strided and (H, W, 1) images go through as_image_u8 first.
    fam = load_family("tag36h11")
    img = tag_scene(fam, [3, 8, 20], px_per_cell=6)
    read_only = img.copy()
    read_only.setflags(write=False)
    wide = np.zeros((img.shape[0], img.shape[1] + 40), np.uint8)
    wide[:, 20:20 + img.shape[1]] = img
    forms = [read_only, np.asfortranarray(img), wide[:, 20:20 + img.shape[1]], img[:, :, None]]
    assert not forms[2].flags.c_contiguous
    with make_detector(DetectorConfig(family="tag36h11", bits_corrected=1)) as det:
        want = _as_tuples(det.detect(img))
        assert len(want) == 3
        for form in forms:
            assert _as_tuples(det.detect(form)) == want
    assert not read_only.flags.writeable


def test_records_are_copies_that_outlive_the_frame():
    fam = load_family("tag36h11")
    a, b = tag_scene(fam, [1, 2], px_per_cell=6, seed=1), tag_scene(fam, [5], px_per_cell=8, seed=2)
    with make_detector(DetectorConfig(family="tag36h11", bits_corrected=1)) as det:
        first = det.detect(a)
        kept = _as_tuples(first)
        for _ in range(5):
            det.detect(b)
        assert _as_tuples(first) == kept
        empty = det.detect(np.full((120, 160), 128, np.uint8))
    assert len(empty) == 0 and empty.detections == []
    assert sorted(d.id for d in first) == [1, 2]
    d = first[0]
    # each record's arrays are its own rows (views of one per-frame array, not of C memory)
    assert d.corners_px.shape == (4, 2) and d.center_px.shape == (2,) and d.homography.shape == (3, 3)
    assert d.corners_px.flags.writeable and not np.shares_memory(d.corners_px, first[1].corners_px)


# -- the compiled readout (apriltag_frame.c) against the Python one ----------------------------------

def _frames_of_two_families():
    a, b = load_family("tag36h11"), load_family("tag25h9")
    frames = [np.vstack([tag_scene(a, [1, 7, 30], px_per_cell=6, size=(240, 640), seed=1),
                         tag_scene(b, [2, 5], px_per_cell=7, size=(240, 640), seed=2)]),
              warped_tag(a, 4, [0.05, -0.03, -0.55]), np.full((120, 160), 128, np.uint8),
              tag_scene(b, [0, 9, 11, 20], px_per_cell=6, seed=3)]
    return [a, b], frames


def _record(fr):
    return (_as_tuples(fr), fr.nquads, fr.nedges, fr.nsegments, fr.width_px, fr.height_px)


def test_compiled_and_python_readouts_give_identical_records():
    _skip_without_compiled_readout()
    fams, frames = _frames_of_two_families()
    with AprilTagDetector(fams, bits_corrected=[1, 2], readout="c") as compiled, \
            AprilTagDetector(fams, bits_corrected=[1, 2], readout="python") as python:
        assert (compiled.readout, python.readout) == ("c", "python")
        got = [_record(compiled.detect(f)) for f in frames]
        want = [_record(python.detect(f)) for f in frames]
    assert got == want  # bit for bit: ids, hamming, margins, corners, centres, homographies, counts
    assert [len(g[0]) for g in got] == [5, 1, 0, 4]
    assert {r[0] for r in got[0][0]} == {"tag36h11", "tag25h9"}
    assert all(g[1] > 0 for g in got if g[0])


def test_compiled_readout_spills_into_new_pools(monkeypatch):
    # A pool of 4 rows holds a header and 3 detections: the 5-tag frame cannot fit even in a
    # fresh pool, so the detections wait in C (ctx->pending) until a larger pool is made;
    # records of earlier pools stay as they were.
    from deckmark.bench.detect import apriltag_frame

    _skip_without_compiled_readout()
    monkeypatch.setattr(apriltag_frame, "POOL_ROWS", 4)
    spills = []
    spill = apriltag_frame.FrameReader._read_into_new_pool
    monkeypatch.setattr(apriltag_frame.FrameReader, "_read_into_new_pool",
                        lambda self, n: spills.append(n) or spill(self, n))
    fams, frames = _frames_of_two_families()
    with AprilTagDetector(fams, bits_corrected=1, readout="c") as det, \
            AprilTagDetector(fams, bits_corrected=1, readout="python") as ref:
        kept = [det.detect(f) for f in frames * 3]
        want = [_record(ref.detect(f)) for f in frames * 3]
        assert det._reader._ctx.pending is None
    assert [_record(fr) for fr in kept] == want
    assert spills.count(5) == 3 and spills.count(4) == 3  # larger than any pool: always spilled


def test_readout_choice_and_fallback(monkeypatch, tmp_path):
    from deckmark.bench.detect import apriltag_frame

    fam = load_family("tag36h11")
    img = tag_scene(fam, [6], px_per_cell=6)
    monkeypatch.setenv(apriltag_frame.READOUT_ENV, "fortran")
    with pytest.raises(DeckmarkError, match="auto, c, python") as e:
        AprilTagDetector(fam, bits_corrected=1)
    assert e.value.field == apriltag_frame.READOUT_ENV
    monkeypatch.setenv(apriltag_frame.READOUT_ENV, "python")
    with AprilTagDetector(fam, bits_corrected=1) as det:
        assert det.readout == "python" and [d.id for d in det.detect(img)] == [6]
    # no compiler: "c" is refused, "auto" falls back to the Python readout with one warning
    monkeypatch.delenv(apriltag_frame.READOUT_ENV)
    monkeypatch.setenv(apriltag_frame.CACHE_ENV, str(tmp_path / "native"))
    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    monkeypatch.setattr(apriltag_frame, "_LOADED", {})
    monkeypatch.setattr(apriltag_frame, "_FAILED", {})
    monkeypatch.setattr(apriltag_frame, "_WARNED", False)
    with pytest.raises(MissingToolError, match="apriltag_frame.c"):
        AprilTagDetector(fam, bits_corrected=1, readout="c")
    with pytest.warns(RuntimeWarning, match="read out in Python"):
        with AprilTagDetector(fam, bits_corrected=1) as det:
            assert det.readout == "python" and [d.id for d in det.detect(img)] == [6]
    assert not list((tmp_path / "native").glob("*"))  # no half-written library left behind


def test_compiled_readout_checks_its_struct_layouts():
    from deckmark.bench.detect import apriltag_frame

    _skip_without_compiled_readout()
    wrong = list(ad._FRAME_LAYOUT)
    wrong[2] += 8  # zarray.data one word later
    with pytest.raises(MissingToolError, match="struct layouts"):
        apriltag_frame.load(wrong)
    apriltag_frame.load(ad._FRAME_LAYOUT)


def test_detector_keeps_its_own_function_types():
    # Other code re-declares argtypes/restype on the shared, cached libapriltag handle (the
    # families' and markers' tests do); the detector binds its own function objects.
    from deckmark.families.libapriltag import load_library

    shared = load_library()
    names = ["apriltag_detector_create", "apriltag_detector_destroy", "apriltag_detector_detect",
             "apriltag_detections_destroy", "apriltag_detector_add_family_bits"]
    saved = {n: (getattr(shared, n).restype, getattr(shared, n).argtypes) for n in names}
    fam = load_family("tag36h11")
    img = tag_scene(fam, [4], px_per_cell=6)
    try:
        for n in names:
            getattr(shared, n).restype = ctypes.c_void_p
            getattr(shared, n).argtypes = [ctypes.c_void_p] * (3 if n.endswith("bits") else 2 if n.endswith("detect")
                                                               else 1 if "destroy" in n else 0)
        with make_detector(DetectorConfig(family="tag36h11", bits_corrected=1)) as det:
            assert [d.id for d in det.detect(img)] == [4]
    finally:
        for n, (restype, argtypes) in saved.items():
            getattr(shared, n).restype = restype
            getattr(shared, n).argtypes = argtypes


def test_speed_script_runs_both_bindings_on_the_same_frames():
    # detect_speed.time_rows raises if the two bindings find different numbers of tags; the
    # speed scripts are not part of the package, so it is loaded from its file
    import importlib.util
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "bench" / "speed" / "detect_speed.py"
    spec = importlib.util.spec_from_file_location("detect_speed", path)
    detect_speed = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(detect_speed)

    _skip_without_compiled_readout()
    row = detect_speed.time_rows("tag36h11", detect_speed.frames("tag36h11", 2), 2.0, 1, 1)
    assert row["frames"] == 2 and row["detections_per_frame"] >= 1
    assert row["ours_median_ms"] > 0 and row["wheel_median_ms"] > 0 and row["bare_c_median_ms"] > 0
    assert row["readout"] == "c"  # the target pass times the compiled readout, the context pass the Python one
    # the ratios are the script's figures, not a speed test: on a loaded shared machine they
    # swing by 10x, so only that each was measured (finite, positive) is checked here
    for key in ("ratio_of_medians", "median_of_ratios", "per_view_ratio", "use_ratio", "py_readout_ratio"):
        assert 0 < row[key] < float("inf"), (key, row[key])
