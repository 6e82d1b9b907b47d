"""Bench metrics on hand-made records: matching, pose errors, summaries, the Hamming trade-off."""

import math

import numpy as np
import pandas as pd
import pytest

from deckmark.frames import euler321_to_matrix, make_T
from deckmark.bench import metrics
from deckmark.bench.results import to_table
from reports_fixture import QUAD_THRESHOLD_DEFAULTS


def _quad(cx, cy, side):
    h = side / 2
    # libapriltag order: bottom-left, bottom-right, top-right, top-left (y down)
    return np.array([[cx - h, cy + h], [cx + h, cy + h], [cx + h, cy - h], [cx - h, cy - h]], float)


def _tag(tag_id, cx, cy, side, family="tagCustom48h12", level=0):
    return {"family": family, "id": tag_id, "level": level, "corners_px": _quad(cx, cy, side).tolist(),
            "corners_in_image": [True] * 4, "visible_fraction": 1.0, "shadow_fraction": 0.25,
            "px_per_cell": side / 6}


class Det:
    def __init__(self, family, tag_id, corners, hamming=0, margin=50.0):
        self.family, self.id, self.hamming, self.decision_margin = family, tag_id, hamming, margin
        self.corners_px = np.asarray(corners, float)
        self.center_px = self.corners_px.mean(axis=0)


def test_match_right_id_and_corner_error():
    truth = [_tag(0, 100, 100, 60), _tag(1, 100, 100, 20, level=1)]
    shift = np.array([0.3, -0.4])  # every corner off by 0.5 px
    dets = [Det("tagCustom48h12", 0, _quad(100, 100, 60) + shift, hamming=1, margin=80.0)]
    scores, false, matched = metrics.match_detections(truth, dets)
    assert [s.detected for s in scores] == [True, False]
    assert scores[0].corner_err_px == pytest.approx(0.5)
    assert scores[0].hamming == 1 and scores[0].decision_margin == 80.0
    assert scores[1].hamming == -1 and math.isnan(scores[1].corner_err_px)
    assert scores[0].px_per_bit == pytest.approx(10.0) and scores[0].tag_in_shadow_fraction == 0.25
    assert false == [] and matched[0] is dets[0] and matched[1] is None


def test_subset_suffix_and_wrong_id_and_far_detection():
    truth = [_tag(0, 100, 100, 60), _tag(1, 100, 100, 20, level=1)]
    dets = [
        Det("tagCustom48h12[0-3]", 1, _quad(100, 100, 20)),   # inner tag, subset name: a match
        Det("tagCustom48h12", 3, _quad(101, 99, 58)),          # on the outer tag, wrong id
        Det("tagCustom48h12", 0, _quad(300, 300, 60)),         # right id, wrong place
    ]
    scores, false, _ = metrics.match_detections(truth, dets)
    assert [s.detected for s in scores] == [False, True]
    assert [s.wrong_id for s in scores] == [True, False]
    assert len(false) == 2
    wrong = [f for f in false if f.wrong_id]
    assert len(wrong) == 1 and wrong[0].tag_id == 3 and wrong[0].on_tag_id == 0
    far = [f for f in false if not f.wrong_id][0]
    assert far.tag_id == 0 and far.on_tag_id == -1


def test_duplicate_detection_keeps_the_better_one():
    truth = [_tag(5, 50, 50, 40, family="tag36h11")]
    good = Det("tag36h11", 5, _quad(50, 50, 40) + 0.1)
    worse = Det("tag36h11", 5, _quad(50, 50, 40) + 2.0)
    scores, false, matched = metrics.match_detections(truth, [worse, good])
    assert matched[0] is good and len(false) == 1 and false[0].wrong_id is False


def test_negative_frame_everything_is_false():
    scores, false, _ = metrics.match_detections([], [Det("tag36h11", 7, _quad(10, 10, 8))])
    assert scores == [] and len(false) == 1


def test_tag_outside_view_is_not_matched():
    t = _tag(0, 10, 10, 5)
    t["corners_px"] = [[math.nan, math.nan]] * 4
    scores, false, _ = metrics.match_detections([t], [])
    assert scores[0].detected is False


def test_pose_errors_and_flip():
    T_true = make_T(euler321_to_matrix(0.1, 0.2, 0.3), [0.1, 0.2, 2.0])
    assert metrics.pose_errors(T_true, T_true) == (0.0, pytest.approx(0.0, abs=1e-6), False)
    R_off = euler321_to_matrix(0, 0, math.radians(3.0))
    T_est = make_T(T_true[:3, :3] @ R_off, T_true[:3, 3] + [0.03, 0.04, 0.0])
    trans, rot, flip = metrics.pose_errors(T_est, T_true)
    assert trans == pytest.approx(0.05) and rot == pytest.approx(3.0) and not flip
    T_flip = make_T(T_true[:3, :3] @ euler321_to_matrix(0, math.radians(40), 0), T_true[:3, 3])
    assert metrics.pose_errors(T_flip, T_true)[2] is True
    t, r, f = metrics.pose_errors(None, T_true)
    assert math.isnan(t) and math.isnan(r) and f is False


def test_range_bins_distinct_and_edges():
    idx, edges = metrics.range_bins(np.array([1.0, 2.0, 1.0, 4.0]))
    assert list(idx) == [0, 1, 0, 2] and edges[:, 0].tolist() == [1.0, 2.0, 4.0]
    idx, edges = metrics.range_bins(np.array([0.5, 1.5, 2.5, 9.0]), [0, 1, 2, 3])
    assert list(idx) == [0, 1, 2, -1] and edges.shape == (3, 2)
    idx, edges = metrics.range_bins(np.linspace(0.5, 10, 100))
    assert len(edges) == 12 and idx.min() == 0 and idx.max() == 11


FILL = dict(height_m=1.0, view_angle_deg=0.0, tilt_deg=0.0, haze_visibility_m=math.inf, sun_elevation_deg=45.0,
            sea_state=-1, camera="cam", width_px=160, height_px=120, frame_index=0, nedges=-1, nsegments=-1,
            peak_rss_mb=math.nan, instructions_critical_path=math.nan, armcost_reason="", corner_refinement="none",
            aruco_params="", emulated_cores=math.nan, emulated_clock_hz=math.nan, emulated_ipc=math.nan,
            emulated_ipc_source="")
MOTION = dict(wave_kind="none", wave_amplitude_m=0.0, motion_time_s=0.0, deck_roll_deg=0.0, deck_pitch_deg=0.0,
              deck_heave_m=0.0)


def _frames_table(detected_by_range, negatives_fp=(), quads=100, emulated_fps=None, family="tag36h11",
                  bits=2, spray=None, shadow=None, config_id="c1"):
    rows = []
    k = 0
    for r, dets in detected_by_range.items():
        for d in dets:
            rows.append(dict(scenario="s", frame_id=f"f{k}", config_id=config_id, layout="L", array_name="A",
                             range_m=r, is_negative=False, array_detected=d, tags_detected=int(d),
                             false_positives=0, wrong_ids=0, quads_found=quads, host_time_s=0.01,
                             spray_density_m3=(spray or {}).get(k, 0.0), shadow_fraction=(shadow or {}).get(k, 0.0)))
            k += 1
    for fp in negatives_fp:
        rows.append(dict(scenario="s", frame_id=f"f{k}", config_id=config_id, layout="L", array_name="",
                         range_m=math.nan, is_negative=True, array_detected=False, tags_detected=0,
                         false_positives=fp, wrong_ids=0, quads_found=quads, host_time_s=0.01,
                         spray_density_m3=0.0, shadow_fraction=0.0))
        k += 1
    for row in rows:
        row.update(detector="apriltag", family=family, bits_corrected=bits, quad_decimate=2.0, quad_sigma=0.0,
                   refine_edges=True, decode_sharpening=0.25, nthreads=1, **QUAD_THRESHOLD_DEFAULTS)
        row["emulated"] = emulated_fps is not None
        row["emulated_fps"] = emulated_fps if emulated_fps is not None else math.nan
        row["emulated_time_s"] = 1 / emulated_fps if emulated_fps else math.nan
        row["fits_budget"] = (emulated_fps >= 48) if emulated_fps is not None else pd.NA
        for name, value in {**FILL, **MOTION}.items():
            row.setdefault(name, value)
    return to_table("frames", rows)


def _poses_table(frames, errors):
    rows = []
    for (fid, (t, r)) in zip(frames["frame_id"], errors):
        rows.append(dict(scenario="s", frame_id=fid, config_id="c1", layout="L", pose_method="joint",
                         pose_ok=not math.isnan(t), trans_err_m=t, rot_err_deg=r, flip=r > 30, reproj_err_px=0.1,
                         tags_used=1, ambiguous=False))
    return to_table("poses", rows)


def test_summary_recall_ranges_and_false_positives():
    fr = _frames_table({1.0: [True] * 20, 2.0: [True] * 19 + [False], 4.0: [True] * 18 + [False] * 2,
                        8.0: [False] * 20}, negatives_fp=[0, 1, 0, 3], quads=250, emulated_fps=60.0)
    errors = [(0.01 * (i + 1), 0.5) for i in range(60)] + [(math.nan, math.nan)] * 20
    po = _poses_table(fr[~fr["is_negative"]], errors)
    s = metrics.summarize(fr, po)
    assert len(s) == 1
    row = s.iloc[0]
    assert row["recall"] == pytest.approx((20 + 19 + 18) / 80)
    # 2 m has recall 0.95 (counts), 4 m has 0.9: the largest reliable bin is 2 m
    assert row["max_reliable_range_m"] == pytest.approx(2.0)
    assert row["min_range_m"] == pytest.approx(1.0)
    assert row["false_positives_per_frame"] == pytest.approx(4 / 4)
    assert row["false_positives_per_mquad"] == pytest.approx(1e6 * 4 / (4 * 250))
    ok = [e[0] for e in errors if not math.isnan(e[0])]
    assert row["trans_err_median_m"] == pytest.approx(np.median(ok))
    assert row["trans_err_p95_m"] == pytest.approx(np.quantile(ok, 0.95))
    assert row["emulated_fps_median"] == pytest.approx(60.0) and bool(row["fits_budget"]) is True
    assert row["positive_frames"] == 80 and row["negative_frames"] == 4
    # every rate with its exact interval, recomputed with scipy; the bootstrap ones hold their point
    from scipy.stats import binomtest

    for col, k, n, scale in (("recall", 57, 80, 1.0), ("false_positives_per_mquad", 4, 1000, 1e6),
                             ("false_positive_frame_fraction", 2, 4, 1.0), ("fits_budget_fraction", 84, 84, 1.0)):
        ci = binomtest(k, n).proportion_ci(method="exact")
        assert (row[f"{col}_lo"], row[f"{col}_hi"]) == pytest.approx((scale * ci.low, scale * ci.high)), col
    for col in ("trans_err_median_m", "trans_err_p95_m", "max_reliable_range_m"):
        assert row[f"{col}_lo"] <= row[col] <= row[f"{col}_hi"], col
    # 2 m passes on 19 of 20: a resample often drops it below 0.95, so the interval reaches down to 1 m
    assert row["max_reliable_range_m_lo"] == pytest.approx(1.0) and row["max_reliable_range_m_hi"] <= 4.0


def test_summary_without_negatives_or_emulation():
    fr = _frames_table({1.0: [True, True]})
    s = metrics.summarize(fr, _poses_table(fr, [(0.01, 1.0), (0.02, 1.0)]))
    row = s.iloc[0]
    assert math.isnan(row["false_positives_per_frame"]) and pd.isna(row["fits_budget"])
    assert math.isnan(row["emulated_fps_median"])


def test_recall_changes_with_the_data():
    def max_range(detected):
        fr = _frames_table({3.0: detected})
        return metrics.summarize(fr, _poses_table(fr, [(0.1, 1)] * len(detected))).iloc[0]["max_reliable_range_m"]

    assert max_range([True] * 20) == 3.0
    assert max_range([True] * 19 + [False]) == 3.0       # recall 0.95 is reliable
    assert math.isnan(max_range([True] * 18 + [False] * 2))  # 0.90 is not


def test_hamming_tradeoff_gain_and_rate():
    f0 = _frames_table({2.0: [True, False, False, False]}, negatives_fp=[0, 0], quads=1000, bits=0,
                       spray={0: 10.0, 1: 10.0}, config_id="c0")
    f2 = _frames_table({2.0: [True, True, True, False]}, negatives_fp=[1, 1], quads=1000, bits=2,
                       spray={0: 10.0, 1: 10.0}, config_id="c2")
    fr = pd.concat([f0, f2], ignore_index=True)
    calls = []

    def theory(family, k):
        calls.append((family, k))
        return {"theory_fp_per_quad": 1e-6 * (k + 1)}

    t = metrics.hamming_tradeoff(fr, theory=theory)
    assert list(t["bits_corrected"]) == [0, 2]
    r0, r2 = t.iloc[0], t.iloc[1]
    assert r0["false_positive_rate_per_quad"] == 0.0
    assert r2["false_positive_rate_per_quad"] == pytest.approx(2 / 2000)
    assert r0["recall_spray"] == 0.5 and r2["recall_spray"] == 1.0
    assert r2["recall_gain_spray"] == pytest.approx(0.5) and r0["recall_gain_spray"] == 0.0
    assert r0["recall_clear"] == 0.0 and r2["recall_clear"] == 0.5
    assert r0["wrong_ids_per_positive_frame"] == 0.0 and r2["positive_frames"] == 4
    assert calls == [("tag36h11", 0), ("tag36h11", 2)] and r2["theory_fp_per_quad"] == pytest.approx(3e-6)


def test_pose_by_wave_joins_the_reference():
    rows = []
    for k, (amp, kind) in enumerate([(0.0, "none"), (0.0, "none"), (0.12, "regular"), (0.12, "regular")]):
        rows.append(dict(scenario="s", frame_id=f"f{k}", config_id="c1", layout="L", array_name="A", range_m=2.0,
                         is_negative=False, array_detected=True, tags_detected=1, false_positives=0, wrong_ids=0,
                         quads_found=10, host_time_s=0.01, spray_density_m3=0.0, shadow_fraction=0.0,
                         detector="apriltag", family="tag36h11", bits_corrected=2, quad_decimate=2.0, quad_sigma=0.0,
                         refine_edges=True, decode_sharpening=0.25, nthreads=1, **QUAD_THRESHOLD_DEFAULTS,
                         emulated=False,
                         emulated_fps=math.nan, emulated_time_s=math.nan, fits_budget=pd.NA, wave_kind=kind,
                         wave_amplitude_m=amp, motion_time_s=1.0, deck_roll_deg=0.0, deck_pitch_deg=0.0,
                         deck_heave_m=0.0, **FILL))
    fr = to_table("frames", rows)
    po = _poses_table(fr, [(0.01, 1.0), (0.03, 3.0), (0.10, 2.0), (math.nan, math.nan)])
    ref = [{"amplitude_m": 0.0, "pos_err_mean_m": 0.083}, {"amplitude_m": 0.12, "pos_err_mean_m": 0.147}]
    t = metrics.pose_by_wave(fr, po, ref)
    assert list(t["wave_amplitude_m"]) == [0.0, 0.12]
    calm, wave = t.iloc[0], t.iloc[1]
    assert calm["trans_err_mean_m"] == pytest.approx(0.02) and calm["rot_err_sd_deg"] == pytest.approx(np.std([1, 3], ddof=1))
    assert wave["frames"] == 2 and wave["poses"] == 1 and wave["trans_err_mean_m"] == pytest.approx(0.10)
    assert list(t["thesis_pos_err_mean_m"]) == [0.083, 0.147]
