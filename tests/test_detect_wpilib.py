"""WPILib's AprilTag detector (robotpy-apriltag) behind the one interface, against libapriltag 3.4.5.

Upstream's test photos are AprilTag 3.4.5's own (``test/data``: three NASA Swarmathon photos
with libapriltag's corners for tag36h11 at decimation 1, no edge refinement), from the source
the ARM cost model unpacks into ``.cache/armcost/src``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

robotpy_apriltag = pytest.importorskip("robotpy_apriltag", reason="robotpy-apriltag is not installed")

from deckmark.bench import scenario_run as sr  # noqa: E402
from detector_fixtures import match, render_tiny_frame, upstream_photos  # noqa: E402
from deckmark.bench.detect import DetectorConfig, make_detector  # noqa: E402
from deckmark.bench.detect import registry  # noqa: E402
from deckmark.bench.detect import wpilib  # noqa: E402
from deckmark.bench.detect.apriltag import family_image  # noqa: E402
from deckmark.errors import DeckmarkError  # noqa: E402
from deckmark.families.registry import load_family  # noqa: E402
from deckmark.markers.boards import single_tag  # noqa: E402
from deckmark.markers.draw import tag_image  # noqa: E402
from deckmark.markers.texture import array_to_pixels, rasterize  # noqa: E402
from deckmark.scenario import load_scenario  # noqa: E402

# the upstream reference was decoded by libapriltag's own JPEG reader, these photos by OpenCV's:
# deckmark's libapriltag detector differs from the reference by up to 0.14 px on them as well
PHOTO_TOL_PX = 0.2
SAME_LIBRARY_TOL_PX = 1e-6
DRAWN_TOL_PX = 0.3


def wp(family="tag36h11", **settings) -> DetectorConfig:
    return DetectorConfig(detector="wpilib", family=family, **settings)


# -- upstream's test photos -------------------------------------------------------------------

def test_upstream_photos_give_libapriltags_ids_and_corners():
    config = wp(bits_corrected=2, quad_decimate=1.0, refine_edges=False)
    n = 0
    for name, img, reference in upstream_photos():
        with make_detector(config) as det:
            found = det.detect(img)
        errors, missed = match(found, reference, PHOTO_TOL_PX)
        assert not missed, name
        n += len(errors)
        # and the same as deckmark's libapriltag on the same pixels, once both are in OpenCV's convention
        with make_detector(config.replace(detector="apriltag")) as det:
            ours = det.detect(img)
        errors, missed = match(found, [(d.id, d.corners_px) for d in ours], SAME_LIBRARY_TOL_PX)
        assert not missed, name
    assert n == 12 + 25 + 10


def test_decimated_and_refined_photos_find_what_libapriltag_finds():
    # at the library defaults (decimation 2, refine_edges on) WPILib's edge refinement is not
    # 3.4.5's: the same tags, corners within 1.1 px of each other (median about 0.2 px)
    for name, img, _ in upstream_photos():
        with make_detector(wp(bits_corrected=2)) as det:
            found = det.detect(img)
        with make_detector(DetectorConfig(family="tag36h11", bits_corrected=2)) as det:
            ours = det.detect(img)
        errors, missed = match(found, [(d.id, d.corners_px) for d in ours], 1.1)
        assert not missed and errors, name
        assert np.median(errors) < 0.4


# -- deckmark's own drawn tags ----------------------------------------------------------------

@pytest.mark.parametrize("family", ["tag36h11", "tag16h5"])
@pytest.mark.parametrize("decimate, refine", [(1.0, False), (1.0, True), (2.0, True)])
def test_drawn_tags_decode_at_their_known_corners(family, decimate, refine):
    last = load_family(family).ncodes - 1
    for tag_id in (0, 1, last):
        spec = single_tag(family, tag_id, 0.1)
        t = spec.tags[0]
        pad = 2 * t.cell_m
        img, A = rasterize(spec, 6 / t.cell_m, window_m=(-0.05 - pad, -0.05 - pad, 0.05 + pad, 0.05 + pad))
        with make_detector(wp(family, bits_corrected=0, quad_decimate=decimate, refine_edges=refine)) as det:
            fr = det.detect(img)
        (d,) = fr.detections
        assert (d.family, d.id, d.hamming) == (family, tag_id, 0)
        truth = array_to_pixels(A, t.corners_m)  # the spec's order: libapriltag's
        assert np.abs(d.corners_px - truth).max() < DRAWN_TOL_PX
        # centre and homography in the same convention as the corners
        h = d.homography @ np.array([1.0, -1.0, 1.0])
        assert np.allclose(h[:2] / h[2], d.corners_px[2], atol=1e-6)
        assert np.allclose(d.center_px, truth.mean(axis=0), atol=DRAWN_TOL_PX)
        assert (fr.nquads, fr.nedges, fr.nsegments) == (-1, -1, -1)
        assert fr.host_time_s > 0 and (fr.width_px, fr.height_px) == (img.shape[1], img.shape[0])


def test_pixel_convention_is_opencvs_exactly():
    # border square over pixels [30, 110): its edges at 29.5 and 109.5 in OpenCV's convention;
    # the library itself says 30.0 and 110.0 (its pixel centres at +0.5)
    img = tag_image("tag36h11", 3, 10, margin_cells=2)
    with make_detector(wp(bits_corrected=0, quad_decimate=1.0, refine_edges=False)) as det:
        (d,) = det.detect(img)
    lo, hi = 29.5, 109.5
    assert np.allclose(d.corners_px, [[lo, hi], [hi, hi], [hi, lo], [lo, lo]], atol=1e-6)
    assert np.allclose(d.center_px, [(lo + hi) / 2] * 2, atol=1e-6)
    raw = robotpy_apriltag.AprilTagDetector()
    raw.addFamily("tag36h11", 0)
    cfg = raw.getConfig()
    cfg.quadDecimate, cfg.refineEdges = 1.0, False
    raw.setConfig(cfg)
    (r,) = raw.detect(img)
    assert np.allclose(np.array(r.getCorners((0.0,) * 8)).reshape(4, 2) - wpilib.WPILIB_PIXEL_OFFSET, d.corners_px)
    raw.close()


def _area_sampled_tag(rng, supersample=8):
    """A tag36h11 drawn 8x finer at a random sub-pixel offset and averaged: (image, true corners)."""
    family = load_family("tag36h11")
    cells = family_image(family, int(rng.integers(0, family.ncodes)))
    n, cell = cells.shape[0], int(rng.uniform(5, 9) * supersample)
    big = np.full((200 * supersample, 200 * supersample), 255, np.uint8)
    x0, y0 = (int((40 + rng.uniform(0, 8)) * supersample) for _ in range(2))
    big[y0:y0 + n * cell, x0:x0 + n * cell] = np.kron(cells, np.ones((cell, cell), np.uint8))
    img = big.reshape(200, supersample, 200, supersample).mean(axis=(1, 3)).round().astype(np.uint8)
    # a fine pixel k covers [k, k + 1) / s of a coarse one, whose centre is at 0 in OpenCV's convention
    lo_x, hi_x = (x0 + cell) / supersample - 0.5, (x0 + (n - 1) * cell) / supersample - 0.5
    lo_y, hi_y = (y0 + cell) / supersample - 0.5, (y0 + (n - 1) * cell) / supersample - 0.5
    return img, np.array([[lo_x, hi_y], [hi_x, hi_y], [hi_x, lo_y], [lo_x, lo_y]])


def test_refined_corners_against_the_truth_and_libapriltag():
    # WPILib's refine_edges is not 3.4.5's: on area-sampled tags its corners sit 0.05-0.11 px up
    # and to the left of the truth on average, 3.4.5's within 0.02 px (the offset is the
    # library's, not the convention's: a wrong offset would move both means by 0.5 px or more)
    rng = np.random.default_rng(0)
    errors = {"wpilib": [], "apriltag": []}
    for _ in range(12):
        img, truth = _area_sampled_tag(rng)
        for name in errors:
            with make_detector(DetectorConfig(detector=name, family="tag36h11", bits_corrected=0)) as det:
                (d,) = det.detect(img)
            errors[name].append(d.corners_px - truth)
    ours, theirs = np.array(errors["apriltag"]), np.array(errors["wpilib"])
    assert np.abs(ours.mean(axis=(0, 1))).max() < 0.02 and np.abs(ours).max() < 0.08
    assert np.all((-0.16 < theirs.mean(axis=(0, 1))) & (theirs.mean(axis=(0, 1)) < -0.04))
    assert np.abs(theirs).max() < 0.35


def test_first_corner_follows_the_tags_bottom_left():
    img = np.ascontiguousarray(np.rot90(tag_image("tag36h11", 5, 6, margin_cells=2)))  # a quarter turn left
    with make_detector(wp(bits_corrected=0)) as det:
        (d,) = det.detect(img)
    c0 = d.corners_px[0] - d.corners_px.mean(axis=0)
    assert d.id == 5 and c0[0] > 0 and c0[1] > 0  # the print's bottom-left is now the image's bottom-right


def test_subset_keeps_only_its_ids():
    img = np.hstack([tag_image("tag36h11", i, 5, margin_cells=2) for i in (7, 42, 100)])
    with make_detector(wp("tag36h11[100,42]", bits_corrected=1)) as det:
        found = sorted((d.family, d.id) for d in det.detect(img))
    assert found == [("tag36h11", 42), ("tag36h11", 100)]


def test_three_bits_are_corrected_at_bits_corrected_three():
    # WPILib's docstring says it corrects at most 2; its library corrects 3
    cells = family_image(load_family("tag36h11"), 5)  # one pixel a cell, as libapriltag draws it
    for i, j in ((3, 3), (5, 6), (6, 3)):
        cells[i, j] = 255 - cells[i, j]
    img = np.full((200, 200), 255, np.uint8)
    img[20:120, 20:120] = np.kron(cells, np.ones((10, 10), np.uint8))
    # at 3 bits the whole family's table is 1186 MiB, over the default limit of 1024 MiB
    for bits, want in ((2, []), (3, [(5, 3)])):
        with make_detector(wp(bits_corrected=bits, max_decode_table_mb=1200.0)) as det:
            assert [(d.id, d.hamming) for d in det.detect(img)] == want


# -- a rendered frame ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def tiny_frame(tmp_path_factory):
    return render_tiny_frame(tmp_path_factory.mktemp("render"))


def test_rendered_tiny_frame_decodes_with_the_right_id(tiny_frame):
    img, truth = tiny_frame
    assert img.shape == (120, 160) and truth["family"] == "tag36h11"
    with make_detector(wp(bits_corrected=2)) as det:
        (d,) = det.detect(img)
    assert (d.family, d.id) == ("tag36h11", truth["id"])
    # a tag 45 px across (5.6 px a cell), sRGB-encoded: corners within half a pixel of the truth
    assert np.abs(d.corners_px - np.array(truth["corners_px"])).max() < 0.5


# -- families and the registry ----------------------------------------------------------------------

def test_only_the_two_builtin_families_load():
    raw = robotpy_apriltag.AprilTagDetector()
    try:
        for name in ("tag25h9", "tagStandard41h12", "tagCircle21h7", "tagCustom48h12", "tagCustom24h13"):
            assert not raw.addFamily(name, 0), name
        assert all(raw.addFamily(name, 0) for name in wpilib.WPILIB_FAMILIES)
    finally:
        raw.close()
    assert registry.detectors_for("tag16h5")[:1] == ["apriltag"] and "wpilib" in registry.detectors_for("tag16h5")


@pytest.mark.parametrize("family", ["tagCustom48h12[0-3]", "tagCustom24h13", "tagStandard41h12", "DICT_4X4_50"])
def test_registry_refuses_an_impossible_pairing_naming_who_can(family):
    with pytest.raises(DeckmarkError) as e:
        registry.check_config(wp(family, bits_corrected=0))
    assert e.value.field == "family" and "detector 'wpilib' cannot decode" in e.value.message
    able = registry.detectors_for(family)
    assert able and "wpilib" not in able
    assert e.value.message.endswith("detectors that can: " + ", ".join(able))
    # the detector itself refuses it too, naming the field
    with pytest.raises(DeckmarkError) as e:
        make_detector(wp(family, bits_corrected=0))
    assert e.value.field == "family"


def test_a_scenario_with_an_impossible_pairing_fails_before_rendering():
    data = {"name": "t", "scene": {"marker": {"array": "thesis_48h12_24in"}},
            "layouts": [{"name": "thesis", "detector": {"detector": "wpilib", "family": "tagCustom48h12[0-3]"}}]}
    with pytest.raises(DeckmarkError, match="detectors that can: apriltag") as e:
        sr.build_plan(load_scenario(data, source="zoo.yaml"))
    assert e.value.source == "zoo.yaml" and e.value.field == "detectors.family"
    data["layouts"][0]["detector"]["family"] = "tag36h11"
    data["scene"]["marker"]["array"] = "tag36h11_24in"
    assert [c.detector for c in sr.build_plan(load_scenario(data, source="zoo.yaml")).detector_configs] == ["wpilib"]


def test_a_family_file_that_borrows_a_builtin_name_is_refused(tmp_path):
    import json

    d = load_family("tag36h11").to_dict()
    d["codes"][0], d["codes"][1] = d["codes"][1], d["codes"][0]
    path = tmp_path / "tag36h11.json"
    path.write_text(json.dumps(d))
    with pytest.raises(DeckmarkError, match="codes differ") as e:
        registry.check_config(wp(str(path), bits_corrected=0))
    assert e.value.field == "family"


# -- settings -------------------------------------------------------------------------------------

def test_every_setting_reaches_the_library():
    config = wp("tag16h5", bits_corrected=1, quad_decimate=1.5, quad_sigma=0.8, refine_edges=False,
                decode_sharpening=0.5, nthreads=2, min_cluster_pixels=9, max_nmaxima=7,
                critical_angle_deg=20.0, max_line_fit_mse=4.5, min_white_black_diff=11, deglitch=True)
    with make_detector(config) as det:
        c = det._detector.getConfig()
        q = det._detector.getQuadThresholdParameters()
    assert (c.quadDecimate, c.refineEdges, c.decodeSharpening, c.numThreads, c.debug) == (1.5, False, 0.5, 2, False)
    assert c.quadSigma == pytest.approx(0.8)
    assert (q.minClusterPixels, q.maxNumMaxima, q.minWhiteBlackDiff, q.deglitch) == (9, 7, 11, True)
    assert q.criticalAngle == pytest.approx(math.radians(20)) and q.maxLineFitMSE == pytest.approx(4.5)
    # WPILib's own defaults (300 cluster pixels, 45 degrees) never apply: the config's do
    with make_detector(wp()) as det:
        q = det._detector.getQuadThresholdParameters()
    assert q.minClusterPixels == 5 and q.criticalAngle == pytest.approx(math.radians(10))


def test_quad_parameters_change_what_is_found():
    img = np.hstack([tag_image("tag36h11", i, 6, margin_cells=2) for i in (3, 8)])
    with make_detector(wp(bits_corrected=1)) as det:
        assert sorted(d.id for d in det.detect(img)) == [3, 8]
    with make_detector(wp(bits_corrected=1, min_cluster_pixels=100000)) as det:
        assert len(det.detect(img)) == 0


def test_threads_give_the_same_detections():
    img = np.hstack([tag_image("tag36h11", i, 6, margin_cells=2) for i in (1, 2, 3, 4)])
    found = []
    for n in (1, 2):
        with make_detector(wp(bits_corrected=1, nthreads=n)) as det:
            found.append(sorted((d.id, tuple(np.round(d.corners_px.ravel(), 9))) for d in det.detect(img)))
    assert found[0] == found[1] and len(found[0]) == 4


def test_the_input_is_left_as_it_was():
    # the library blurs an undecimated image in place; the detector hands it a copy then
    img = tag_image("tag36h11", 3, 6, margin_cells=2)
    before = img.copy()
    with make_detector(wp(bits_corrected=0, quad_decimate=1.0, quad_sigma=1.5)) as det:
        det.detect(img)
    assert np.array_equal(img, before)


@pytest.mark.parametrize("changes, field", [
    ({"bits_corrected": 4}, "bits_corrected"),
    ({"aruco_params": {"cornerRefinementMethod": "CORNER_REFINE_SUBPIX"}}, "aruco_params"),
    ({"bits_corrected": 3, "max_decode_table_mb": 10.0}, "bits_corrected"),
    ({"family": "tagNoSuch99h9"}, "family"),
])
def test_bad_settings_name_the_field(changes, field):
    config = wp(**{"bits_corrected": 0, **changes})
    for call in (registry.check_config, make_detector):
        with pytest.raises(DeckmarkError) as e:
            call(config)
        assert e.value.field == field, (call, e.value)


def test_bad_images_and_a_closed_detector_are_refused():
    with make_detector(wp(bits_corrected=0, quad_decimate=4.0)) as det:
        # WPILib's library dies with a segmentation fault on an 8-row image at decimation 4
        with pytest.raises(DeckmarkError, match="too small for quad_decimate") as e:
            det.detect(np.zeros((8, 300), np.uint8))
        assert e.value.field == "image"
        with pytest.raises(DeckmarkError, match="8-bit") as e:
            det.detect(np.zeros((100, 100), np.float32))
        assert e.value.field == "image"
        assert len(det.detect(np.zeros((16, 300), np.uint8))) == 0
    with pytest.raises(DeckmarkError, match="closed"):
        det.detect(np.zeros((100, 100), np.uint8))
    det.close()  # twice is fine


def test_registry_lists_its_package_and_licence():
    info = registry.detector_info("wpilib")
    assert (info.package, info.licence, info.extra) == ("robotpy-apriltag", "BSD-3-Clause", None)
    import importlib.metadata

    assert importlib.metadata.metadata("robotpy-apriltag")["License-Expression"] == info.licence
    assert info.installed == wpilib.installed_version() == wpilib.PACKAGE_VERSION
