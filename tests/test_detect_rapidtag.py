"""rapidtag (a Rust re-implementation of OpenCV's ArUco detector) behind the one interface.

Checked against OpenCV (deckmark's ``aruco`` detector, the reference rapidtag claims to
reproduce) and libapriltag 3.4.5 on upstream's test photos (AprilTag 3.4.5's ``test/data``,
from the source the ARM cost model unpacks into ``.cache/armcost/src``), on deckmark's own
drawn tags and on a rendered frame.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

rapidtag = pytest.importorskip("rapidtag", reason="rapidtag is not installed")

from deckmark.bench import scenario_run as sr  # noqa: E402
from detector_fixtures import match, render_tiny_frame, upstream_photos  # noqa: E402
from deckmark.bench.detect import DetectorConfig, make_detector  # noqa: E402
from deckmark.bench.detect import rapidtag as rt  # noqa: E402
from deckmark.bench.detect import registry  # noqa: E402
from deckmark.bench.detect.apriltag import family_image  # noqa: E402
from deckmark.errors import DeckmarkError  # noqa: E402
from deckmark.families.registry import load_family  # noqa: E402
from deckmark.markers.boards import single_tag  # noqa: E402
from deckmark.markers.draw import family_geometry, tag_image  # noqa: E402
from deckmark.markers.texture import array_to_pixels, rasterize  # noqa: E402
from deckmark.scenario import load_scenario  # noqa: E402

APRILTAG_MODE = {"cornerRefinementMethod": "CORNER_REFINE_APRILTAG"}
SUBPIX = {"cornerRefinementMethod": "CORNER_REFINE_SUBPIX"}
# libapriltag's reference corners were decoded by its own JPEG reader, these photos by OpenCV's
PHOTO_TOL_PX = 0.2
SAME_QUADS_TOL_PX = 1e-3
DRAWN_TOL_PX = 0.3


def rcfg(family="tag36h11", params=(), **settings) -> DetectorConfig:
    return DetectorConfig(detector="rapidtag", family=family, aruco_params=dict(params), **settings)


# -- upstream's test photos -------------------------------------------------------------------

def test_apriltag_mode_gives_libapriltags_quads_on_the_photos():
    # CORNER_REFINE_APRILTAG runs an AprilTag 2 quad search and reports its corners with
    # libapriltag's +0.5 pixel centres; moved by -0.5 they are libapriltag's own
    found_total = reference_total = same = 0
    for name, img, reference in upstream_photos():
        with make_detector(rcfg(params=APRILTAG_MODE)) as det:
            found = det.detect(img)
        errors, _ = match(found, reference, PHOTO_TOL_PX)
        with make_detector(DetectorConfig(family="tag36h11", bits_corrected=2, quad_decimate=1.0,
                                          refine_edges=False)) as det:
            ours = det.detect(img)
        errors, _ = match(found, [(d.id, d.corners_px) for d in ours], PHOTO_TOL_PX)
        assert {d.id for d in found} == {i for i, _ in reference} == {0}
        found_total += len(found)
        reference_total += len(reference)
        same += sum(e < SAME_QUADS_TOL_PX for e in errors)
    # 9 of 10, 11 of 12 and 17 of 25; all but one of the 37 the very same quads (one 0.11 px apart)
    assert found_total >= 0.7 * reference_total and same >= found_total - 2


def test_subpixel_corners_equal_opencvs_on_the_photos():
    # rapidtag drops markers at most minSideLengthCanonicalImg pixels across (OpenCV does that
    # only in its ArUco 3 mode); most tags here are 12-31 px, so it is lowered for the comparison
    params = {**SUBPIX, "minSideLengthCanonicalImg": 8}
    same = compared = 0
    for name, img, reference in upstream_photos():
        with make_detector(rcfg(params=params)) as det:
            ours = det.detect(img)
        with make_detector(DetectorConfig(detector="aruco", family="tag36h11", aruco_params=SUBPIX)) as det:
            cv = det.detect(img)
        for d in cv:
            near = [o for o in ours if np.linalg.norm(o.center_px - d.center_px) < 2.0]
            assert near, (name, d.center_px)  # whatever OpenCV finds, rapidtag finds
            compared += 1
            same += np.abs(near[0].corners_px - d.corners_px).max() < SAME_QUADS_TOL_PX
        # both in libapriltag's order: each tag both found sits on libapriltag's quad (within 3 px:
        # contour corners refined on 12-45 px JPEG tags)
        both = [o for o in ours if any(np.abs(ref - o.corners_px).max() < 3.0 for _, ref in reference)]
        assert len(both) >= 0.7 * len(reference), name
    # equal corners on 37 of the 42 markers OpenCV finds (the rest: a different contour vertex)
    assert compared == 42 and same >= 0.85 * compared


def test_default_drops_markers_under_32_px_that_opencv_finds():
    name, img, reference = upstream_photos()[0]
    with make_detector(rcfg()) as det:
        default = det.detect(img)
    with make_detector(rcfg(params={"minSideLengthCanonicalImg": 8})) as det:
        lowered = det.detect(img)
    with make_detector(DetectorConfig(detector="aruco", family="tag36h11",
                                      aruco_params={"cornerRefinementMethod": "CORNER_REFINE_NONE"})) as det:
        cv = det.detect(img)
    assert len(default) <= 1 and len(lowered) == len(cv) >= len(reference)
    assert all(d.side_px > 32 for d in default)


# -- deckmark's own drawn tags ----------------------------------------------------------------

@pytest.mark.parametrize("family", ["tag36h11", "tag16h5", "tag25h9", "aruco:DICT_4X4_50", "aruco:DICT_6X6_250",
                                    "aruco:DICT_ARUCO_MIP_36h12"])
@pytest.mark.parametrize("method", ["CORNER_REFINE_APRILTAG", "CORNER_REFINE_SUBPIX"])
def test_drawn_tags_decode_at_their_known_corners(family, method):
    # hard-edged 6 px cells: a tag36h11 is 48 px across its border, tag16h5 36 px (over the 32 px floor)
    config = rcfg(family, params={"cornerRefinementMethod": method})
    cell_m = 0.1 / family_geometry(family).total_width
    with make_detector(config) as det:
        for tag_id in (0, 1, 29):
            # a white quiet zone two cells wide (ArUco markers have no white ring of their own),
            # and the window on whole cells, so that every cell edge is a pixel edge
            spec = single_tag(family, tag_id, 0.1, quiet_zone_m=2 * cell_m)
            t = spec.tags[0]
            edge = 0.05 + 4 * cell_m
            img, A = rasterize(spec, 6 / t.cell_m, window_m=(-edge, -edge, edge, edge))
            fr = det.detect(img)
            (d,) = fr.detections
            assert (d.family, d.id) == (family, tag_id)
            truth = array_to_pixels(A, t.corners_m)  # the spec's order for this family
            assert np.abs(d.corners_px - truth).max() < DRAWN_TOL_PX, (d.corners_px, truth)
            h = d.homography @ np.append(det.dictionary.tag_coords[2], 1.0)
            assert np.allclose(h[:2] / h[2], d.corners_px[2], atol=1e-6)
            assert (d.hamming, fr.nquads, fr.nedges, fr.nsegments) == (-1, -1, -1, -1)
            assert np.isnan(d.decision_margin) and fr.host_time_s > 0


def test_apriltag_families_come_out_as_libapriltag_reports_them():
    for turns in (0, 1, 3):
        img = np.ascontiguousarray(np.rot90(tag_image("tag36h11", 7, 12, margin_cells=3), turns))
        with make_detector(DetectorConfig(family="tag36h11", bits_corrected=0, quad_decimate=1.0,
                                          refine_edges=False)) as det:
            (ref,) = det.detect(img)
        for family in ("tag36h11", "DICT_APRILTAG_36h11", "tag36h11[40,7]"):
            with make_detector(rcfg(family, params=APRILTAG_MODE)) as det:
                (got,) = det.detect(img)
            assert (got.family, got.id) == ("tag36h11", 7)
            # the same quad, corner for corner, once in one convention
            assert np.abs(got.corners_px - ref.corners_px).max() < 0.01, turns


def test_pixel_convention_in_each_refinement_mode():
    # border square over pixels [30, 110): edges at 29.5 and 109.5 in OpenCV's convention
    img = tag_image("tag36h11", 3, 10, margin_cells=2)
    lo, hi = 29.5, 109.5
    edges = np.array([[lo, hi], [hi, hi], [hi, lo], [lo, lo]])
    got = {}
    for method in rt.CORNER_REFINE_METHODS:
        with make_detector(rcfg(params={"cornerRefinementMethod": method})) as det:
            (d,) = det.detect(img)
        got[method] = d.corners_px - edges
    # the AprilTag mode fits the edges themselves; the contour modes start from the outermost
    # black pixels' centres, half a pixel inside, and sub-pixel refinement moves them out most of the way
    assert np.abs(got["CORNER_REFINE_APRILTAG"]).max() < 1e-6
    inward = edges.mean(axis=0) - edges
    for method in ("CORNER_REFINE_NONE", "CORNER_REFINE_CONTOUR"):
        assert np.allclose(got[method], 0.5 * np.sign(inward), atol=1e-4), method
    assert np.abs(got["CORNER_REFINE_SUBPIX"]).max() < 0.2


def test_subset_keeps_only_its_ids():
    img = np.hstack([tag_image("tag36h11", i, 6, margin_cells=2) for i in (7, 42, 100)])
    with make_detector(rcfg("tag36h11[100,42]")) as det:
        assert sorted(d.id for d in det.detect(img)) == [42, 100]
    with make_detector(rcfg("tag36h11")) as det:
        assert sorted(d.id for d in det.detect(img)) == [7, 42, 100]


# -- a rendered frame ---------------------------------------------------------------------------

@pytest.fixture(scope="module")
def tiny_frame(tmp_path_factory):
    return render_tiny_frame(tmp_path_factory.mktemp("render"))


def test_rendered_tiny_frame_decodes_with_the_right_id(tiny_frame):
    img, truth = tiny_frame
    assert img.shape == (120, 160) and truth["family"] == "tag36h11"
    with make_detector(rcfg(params=APRILTAG_MODE)) as det:
        (d,) = det.detect(img)
    assert (d.family, d.id) == ("tag36h11", truth["id"])
    # unrefined quads (no edge refinement in this mode) sit about half a pixel inside a
    # rendered tag's border: libapriltag's own unrefined quads, exactly
    assert np.abs(d.corners_px - np.array(truth["corners_px"])).max() < 0.6
    with make_detector(DetectorConfig(family="tag36h11", bits_corrected=2, quad_decimate=1.0,
                                      refine_edges=False)) as det:
        (ref,) = det.detect(img)
    assert np.abs(d.corners_px - ref.corners_px).max() < SAME_QUADS_TOL_PX
    # and the shared edge refinement brings them onto the truth
    with make_detector(rcfg(params=APRILTAG_MODE, corner_refinement="edges")) as det:
        (d,) = det.detect(img)
    assert np.abs(d.corners_px - np.array(truth["corners_px"])).max() < 0.3


@pytest.mark.xfail(strict=True, reason="rapidtag 0.1.12's contour modes find nothing on this rendered frame, "
                                       "where OpenCV's find tag 0")
def test_rendered_tiny_frame_in_the_contour_modes(tiny_frame):
    img, truth = tiny_frame
    with make_detector(DetectorConfig(detector="aruco", family="tag36h11", aruco_params=SUBPIX)) as det:
        assert [d.id for d in det.detect(img)] == [truth["id"]]
    with make_detector(rcfg(params={**SUBPIX, "minSideLengthCanonicalImg": 8})) as det:
        assert [d.id for d in det.detect(img)] == [truth["id"]]


# -- families and the registry --------------------------------------------------------------------

def test_the_dictionaries_are_rapidtags():
    assert set(rapidtag.predefined_dictionaries()) == set(rt.RAPIDTAG_DICTIONARIES)
    assert rt.RapidTagDetector.families == tuple(rt.RAPIDTAG_DICTIONARIES)
    # and the AprilTag ones hold libapriltag's codes, id for id
    for family in ("tag16h5", "tag25h9", "tag36h11"):
        last = load_family(family).ncodes - 1
        img = np.hstack([tag_image(family, i, 8, margin_cells=2) for i in (0, 5, last)])
        with make_detector(rcfg(family, params=APRILTAG_MODE)) as det:
            assert sorted(d.id for d in det.detect(img)) == [0, 5, last], family


@pytest.mark.parametrize("family", ["tagCustom48h12[0-3]", "tagCustom24h13", "tagStandard41h12", "tagCircle21h7"])
def test_registry_refuses_an_impossible_pairing_naming_who_can(family):
    with pytest.raises(DeckmarkError) as e:
        registry.check_config(rcfg(family))
    assert e.value.field == "family" and "detector 'rapidtag' cannot decode" in e.value.message
    able = registry.detectors_for(family)
    assert "apriltag" in able and "rapidtag" not in able
    assert e.value.message.endswith("detectors that can: " + ", ".join(able))
    with pytest.raises(DeckmarkError) as e:
        make_detector(rcfg(family))
    assert e.value.field == "family"


def test_a_dictionary_rapidtag_lacks_names_those_that_have_it():
    with pytest.raises(DeckmarkError) as e:
        registry.check_config(rcfg("DICT_APRILTAG_36h12"))
    assert e.value.field == "family"
    with pytest.raises(DeckmarkError, match="has no dictionary 'DICT_9X9_7'"):
        make_detector(rcfg("DICT_9X9_7"))


def test_a_scenario_with_an_impossible_pairing_fails_before_rendering():
    data = {"name": "t", "scene": {"marker": {"array": "thesis_48h12_24in"}},
            "layouts": [{"name": "thesis", "detector": {"detector": "rapidtag", "family": "tagCustom48h12[0-3]"}}]}
    with pytest.raises(DeckmarkError, match="detectors that can: apriltag") as e:
        sr.build_plan(load_scenario(data, source="zoo.yaml"))
    assert e.value.field == "detectors.family"


# -- settings -------------------------------------------------------------------------------------

def test_every_rapidtag_field_is_settable_by_both_names():
    p = rapidtag.DetectorParameters()
    fields = {n for n in dir(p) if not n.startswith("_") and not callable(getattr(p, n))}
    assert fields == set(rt.RAPIDTAG_PARAMETERS)
    assert {k: getattr(rapidtag, k) for k in rt.CORNER_REFINE_METHODS} == rt.CORNER_REFINE_METHODS
    values = {"adaptiveThreshWinSizeMin": 5, "adaptive_thresh_win_size_max": 31, "adaptiveThreshWinSizeStep": 4,
              "adaptiveThreshConstant": 9.0, "polygonalApproxAccuracyRate": 0.05, "errorCorrectionRate": 0.3,
              "detectInvertedMarker": True, "minSideLengthCanonicalImg": 12,
              "cornerRefinementMethod": "CORNER_REFINE_CONTOUR", "cornerRefinementWinSize": 4,
              "relativeCornerRefinmentWinSize": 0.2, "cornerRefinementMaxIterations": 20,
              "cornerRefinementMinAccuracy": 0.05, "aprilTagQuadDecimate": 2.0,
              "april_tag_refine_full_resolution": True,
              "aprilTagQuadSigma": 0.8, "aprilTagMinClusterPixels": 9, "aprilTagMaxNmaxima": 8,
              "aprilTagCriticalRad": 0.3, "aprilTagMaxLineFitMse": 4.0, "aprilTagMinWhiteBlackDiff": 11,
              "aprilTagDeglitch": True}
    with make_detector(rcfg(params=values)) as det:
        p = det.parameters
    got = {f: getattr(p, f) for f in rt.RAPIDTAG_PARAMETERS}
    assert got["corner_refinement_method"] == rapidtag.CORNER_REFINE_CONTOUR
    for key, value in values.items():
        field = key if key in rt.RAPIDTAG_PARAMETERS else rt._BY_OPENCV_NAME[key]
        if field != "corner_refinement_method":
            assert got[field] == pytest.approx(value), key
    # unset, rapidtag's defaults stay (no hidden best practice: config.py's ARUCO_BEST_PRACTICE names it)
    with make_detector(rcfg()) as det:
        assert det.parameters.corner_refinement_method == rapidtag.CORNER_REFINE_NONE


def test_settings_change_what_is_found():
    img = np.hstack([tag_image("tag36h11", i, 6, margin_cells=2) for i in (3, 8)])
    with make_detector(rcfg()) as det:
        assert sorted(d.id for d in det.detect(img)) == [3, 8]
    # 48 px tags, under a 64 px floor
    with make_detector(rcfg(params={"minSideLengthCanonicalImg": 64})) as det:
        assert len(det.detect(img)) == 0
    # one data cell flipped: corrected at OpenCV's default rate, not at 0
    flipped = family_image(load_family("tag36h11"), 3)
    flipped[4, 4] = 255 - flipped[4, 4]
    one_off = np.kron(np.pad(flipped, 2, constant_values=255), np.ones((6, 6), np.uint8))
    for rate, want in ((0.6, [3]), (0.0, [])):
        with make_detector(rcfg(params={"errorCorrectionRate": rate})) as det:
            assert [d.id for d in det.detect(one_off)] == want, rate


@pytest.mark.xfail(strict=True, reason="rapidtag 0.1.12's detect_inverted_marker finds no inverted marker "
                                       "(OpenCV finds both)")
def test_inverted_markers_are_found():
    img = 255 - np.hstack([tag_image("tag36h11", i, 6, margin_cells=2) for i in (3, 8)])
    with make_detector(DetectorConfig(detector="aruco", family="tag36h11",
                                      aruco_params={"detectInvertedMarker": True})) as det:
        assert sorted(d.id for d in det.detect(img)) == [3, 8]
    with make_detector(rcfg(params={"detectInvertedMarker": True})) as det:
        assert sorted(d.id for d in det.detect(img)) == [3, 8]


@pytest.mark.parametrize("params, field", [
    ({"noSuchField": 1}, "aruco_params.noSuchField"),
    ({"minMarkerPerimeterRate": 0.01}, "aruco_params.minMarkerPerimeterRate"),  # OpenCV's; rapidtag lacks it
    ({"adaptiveThreshWinSizeStep": 0}, "aruco_params.adaptiveThreshWinSizeStep"),  # rapidtag panics on it
    ({"polygonalApproxAccuracyRate": -1.0}, "aruco_params.polygonalApproxAccuracyRate"),  # never returns
    ({"adaptiveThreshWinSizeMin": 2.5}, "aruco_params.adaptiveThreshWinSizeMin"),
    ({"detectInvertedMarker": 1}, "aruco_params.detectInvertedMarker"),
    ({"cornerRefinementMethod": "CORNER_REFINE_MAGIC"}, "aruco_params.cornerRefinementMethod"),
    ({"errorCorrectionRate": 5.0}, "aruco_params.errorCorrectionRate"),
    ({"aprilTagCriticalRad": 3.0}, "aruco_params.aprilTagCriticalRad"),
    ({"adaptiveThreshWinSizeMin": 30, "adaptiveThreshWinSizeMax": 10}, "aruco_params.adaptiveThreshWinSizeMax"),
    ({"cornerRefinementMethod": 1, "corner_refinement_method": 2}, "aruco_params.corner_refinement_method"),
])
def test_bad_settings_name_the_field(params, field):
    config = rcfg(params=params)
    for call in (registry.check_config, make_detector):
        with pytest.raises(DeckmarkError) as e:
            call(config)
        assert e.value.field == field, (call, e.value)


def test_bad_images_and_a_closed_detector_are_refused():
    with make_detector(rcfg()) as det:
        for image, words in ((np.zeros((100, 100), np.float32), "8-bit"), (np.zeros((100, 100, 3), np.uint8),
                                                                          "single-channel")):
            with pytest.raises(DeckmarkError, match=words) as e:
                det.detect(image)
            assert e.value.field == "image"
        assert len(det.detect(np.zeros((8, 8), np.uint8))) == 0
    with pytest.raises(DeckmarkError, match="closed"):
        det.detect(np.zeros((100, 100), np.uint8))


def test_threads_are_one_pool_per_process():
    # a fresh interpreter: the first detector sizes rapidtag's pool, a later one wanting another
    # size is refused naming nthreads, and the pool runs that many workers
    code = """
import os, numpy as np
from deckmark.bench.detect import DetectorConfig, make_detector
from deckmark.bench.detect import rapidtag as rt
from deckmark.errors import DeckmarkError
from deckmark.bench.detect import registry
img = np.zeros((480, 640), np.uint8)
def threads():
    return int([l for l in open('/proc/self/status') if l.startswith('Threads')][0].split()[1])
before = threads()
with make_detector(DetectorConfig(detector='rapidtag', family='tag36h11', nthreads=1)) as det:
    det.detect(img)
one = threads() - before
try:
    make_detector(DetectorConfig(detector='rapidtag', family='tag36h11', nthreads=2))
    print('accepted')
except DeckmarkError as e:
    print(e.field, os.environ['RAYON_NUM_THREADS'], rt.pool_threads(), one)
"""
    env = {k: v for k, v in os.environ.items() if k != rt.THREADS_ENV}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert out.returncode == 0, out.stderr
    field, env_value, pool, workers = out.stdout.split()
    assert (field, env_value, pool) == ("nthreads", "1", "1")
    assert int(workers) == 1  # one worker thread beside the caller
    env[rt.THREADS_ENV] = "2"
    out = subprocess.run([sys.executable, "-c", code.replace("nthreads=1", "nthreads=2", 1)], capture_output=True,
                         text=True, env=env, timeout=120)
    assert out.stdout.strip() == "accepted", out.stderr


def test_registry_lists_its_package_and_licence():
    import importlib.metadata

    info = registry.detector_info("rapidtag")
    assert (info.package, info.licence, info.extra) == ("rapidtag", "Apache-2.0", None)
    assert importlib.metadata.metadata("rapidtag")["License-Expression"] == info.licence
    assert info.installed == rt.installed_version() == rt.PACKAGE_VERSION
