"""Camera and lens sizing: which camera and lens see a marker over the range envelope.

The decoding threshold is measured from the bench's tag observations: fully visible tags
(``visible_fraction >= 0.99``) of frames with the marker, binned by ``px_per_bit`` in
``BIN_PX`` steps; the threshold is the lower edge of the lowest bin from which on every bin
detects at least ``min_recall`` of its tags. Its 95 % interval is the 2.5th-97.5th percentile
of the same estimate over ``stats.N_RESAMPLES`` bootstrap resamples of the *frames* (a frame's
tags are resampled together: they share its blur, noise and exposure; fixed seed).

The camera pick is conservative: a camera covers the envelope when its maximum range at the
interval's high end of the threshold (the most pixels per bit the data allow) reaches the far
end; the range at the point estimate is shown beside it.

Range follows from the pinhole at the image centre, the marker straight on:
``max range = f_px * cell_m / threshold_px_per_bit``, with ``cell_m`` the cell of the
marker's largest tag; the minimum range is where the whole marker (``marker_width_m``) just
fills the narrower (vertical) view, with the view's true half-angle read from the lens model
(distortion included) toward the edge middles (see :func:`view_half_angles`).
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pandas as pd

from deckmark import stats
from deckmark.camera import PRESETS, CameraModel

from . import measure, style
from .common import fill_meta, plain_text, provenance
from .html import Report
from .load import BenchData

BIN_PX = 0.5
RULE_OF_THUMB_PX_PER_BIT = 5.0   # the common rule of thumb for reliable decoding, px per bit
# The JeVois's AR0135: 1280 x 960 pixels of 3.75 um, a 1/3-inch format 4.8 mm wide (onsemi's
# figures; the read-outs at 640x480 and 320x240 bin it, so their pixels are 7.5 and 15 um)
SENSOR_WIDTH_MM = 1280 * 3.75e-3
# Focal lengths M12 (S-mount) board lenses are commonly sold in, mm
M12_FOCAL_LENGTHS_MM = (1.2, 1.55, 1.7, 1.8, 2.1, 2.5, 2.8, 3.0, 3.6, 4.0, 4.3, 6.0, 8.0, 12.0, 16.0, 25.0)


def focal_length_mm(fx_px: float, width_px: int, sensor_width_mm: float = SENSOR_WIDTH_MM) -> float:
    """A camera's focal length in mm: ``fx`` (px) times the pixel pitch of its read-out
    (the sensor's width over the image's width)."""
    return float(fx_px) * sensor_width_mm / int(width_px)


def nearest_stock_focal_mm(f_mm: float, *, at_least: bool = False) -> float:
    """The stock M12 focal length nearest ``f_mm`` (or the smallest not below it)."""
    stock = np.asarray(M12_FOCAL_LENGTHS_MM)
    if at_least:
        above = stock[stock >= f_mm - 1e-9]
        return float(above.min()) if len(above) else float("nan")
    return float(stock[np.argmin(np.abs(stock - f_mm))])


def tag_observations(data: BenchData, array_name: str | None = None) -> pd.DataFrame:
    """Fully visible tag rows of frames with the marker, joined to their frame's configuration."""
    if data.results is None:
        return pd.DataFrame()
    tags = data.results[data.results["row_kind"] == "tag"]
    keep = ["scenario", "frame_id", "config_id", "array_name", "range_m", "camera", "is_negative", "detector",
            "quad_decimate"] + (["layout"] if "layout" in data.frames.columns else [])
    keys = ["scenario", "frame_id", "config_id"]
    keep = [c for c in keep if c in keys or c not in tags.columns]  # the bench's results may carry `layout`
    joined = tags.merge(data.frames[keep].drop_duplicates(keys),
                        on=["scenario", "frame_id", "config_id"], how="inner")
    joined = joined[~joined["is_negative"].astype(bool) & (joined["visible_fraction"] >= 0.99)]
    joined = joined[np.isfinite(joined["px_per_bit"].astype(float))]
    if array_name is not None:
        hit = joined["array_name"] == array_name
        if "layout" in joined.columns:
            hit |= joined["layout"] == array_name
        joined = joined[hit]
    return joined


def detection_by_px_per_bit(obs: pd.DataFrame, bin_px: float = BIN_PX) -> pd.DataFrame:
    """``bin_lo_px``, ``bin_hi_px``, ``tags``, ``detected``, ``rate`` per px/bit bin."""
    if obs.empty:
        return pd.DataFrame(columns=["bin_lo_px", "bin_hi_px", "tags", "detected", "rate"])
    lo = np.floor(obs["px_per_bit"].astype(float) / bin_px) * bin_px
    g = obs.assign(bin_lo_px=lo.round(6)).groupby("bin_lo_px")["detected"]
    out = g.agg(tags="size", detected="sum").reset_index()
    out["detected"] = out["detected"].astype(int)
    out["bin_hi_px"] = out["bin_lo_px"] + bin_px
    out["rate"] = out["detected"] / out["tags"]
    return out[["bin_lo_px", "bin_hi_px", "tags", "detected", "rate"]]


def threshold_from_bins(bins: pd.DataFrame, min_recall: float) -> float:
    """Lower edge of the lowest bin from which on every bin has ``rate >= min_recall`` (NaN if none)."""
    if bins.empty:
        return float("nan")
    b = bins.sort_values("bin_lo_px")
    return _threshold_from_counts(b["bin_lo_px"].to_numpy(float), b["tags"].to_numpy(float),
                                  b["detected"].to_numpy(float), min_recall)


def _threshold_from_counts(lo_edges: np.ndarray, tags: np.ndarray, detected: np.ndarray, min_recall: float) -> float:
    """:func:`threshold_from_bins` on counts per bin (ascending edges; empty bins are skipped)."""
    present = tags > 0
    if not present.any():
        return float("nan")
    edges, rate = lo_edges[present], detected[present] / tags[present]
    ok = rate >= min_recall
    if not ok[-1]:
        return float("nan")
    # walk down from the top bin while bins stay reliable
    i = len(ok) - 1
    while i > 0 and ok[i - 1]:
        i -= 1
    return float(edges[i])


def measure_threshold(obs: pd.DataFrame, min_recall: float, *, bin_px: float = BIN_PX,
                      resamples: int = stats.N_RESAMPLES, seed: int = stats.BOOTSTRAP_SEED) -> dict:
    """The px/bit threshold, its 95 % bootstrap interval (``threshold_px_per_bit_lo``/``_hi``:
    frames resampled, each with all its tags, when ``obs`` has a ``frame_id``; else tags) and
    ``bracket_low_px_per_bit``: the top of the highest unreliable bin below it (the true threshold
    lies between the two; NaN when no bin below it was observed)."""
    bins = detection_by_px_per_bit(obs, bin_px)
    value = threshold_from_bins(bins, min_recall)
    # the data brackets the threshold: it lies above the top of the highest unreliable bin below it
    below = bins[(bins["bin_lo_px"] < value) & (bins["rate"] < min_recall)] if np.isfinite(value) else bins.iloc[:0]
    bracket_lo = float(below["bin_hi_px"].max()) if len(below) else float("nan")
    boot = np.array([], float)
    if len(obs):
        index = np.floor(obs["px_per_bit"].to_numpy(float) / bin_px).astype(np.int64)
        index -= index.min()
        det = obs["detected"].to_numpy(bool)
        nb = int(index.max()) + 1
        lo_edges = (np.arange(nb) + np.floor(obs["px_per_bit"].min() / bin_px)) * bin_px
        # per frame, its tags' counts per bin: a resample of frames sums their rows
        units = (obs["scenario"].astype(str) + "/" + obs["frame_id"].astype(str)).to_numpy() \
            if {"scenario", "frame_id"} <= set(obs.columns) else np.arange(len(obs)).astype(str)
        _, unit = np.unique(units, return_inverse=True)
        n_units = int(unit.max()) + 1
        tags_of = np.zeros((n_units, nb))
        hits_of = np.zeros((n_units, nb))
        np.add.at(tags_of, (unit, index), 1.0)
        np.add.at(hits_of, (unit, index), det.astype(float))
        rng = np.random.default_rng(seed)
        boot = np.empty(resamples)
        for r in range(resamples):
            weight = np.bincount(rng.integers(0, n_units, n_units), minlength=n_units).astype(float)
            boot[r] = _threshold_from_counts(lo_edges, weight @ tags_of, weight @ hits_of, min_recall)
    finite = boot[np.isfinite(boot)]
    alpha = 1.0 - stats.CONFIDENCE
    defined = finite.size >= boot.size / 2 and finite.size > 0
    return {"threshold_px_per_bit": value,
            "threshold_px_per_bit_lo": float(np.quantile(finite, alpha / 2)) if defined else float("nan"),
            "threshold_px_per_bit_hi": float(np.quantile(finite, 1 - alpha / 2)) if defined else float("nan"),
            "bracket_low_px_per_bit": bracket_lo, "observations": int(len(obs)),
            "frames": int(len(np.unique(units))) if len(obs) else 0, "resamples": int(boot.size),
            "bootstrap_defined_fraction": float(finite.size / boot.size) if boot.size else float("nan"),
            "bins": bins}


def view_half_angles(camera: CameraModel, max_tan: float = 6.0, steps: int = 6000) -> tuple[float, float, bool]:
    """True horizontal and vertical half-angles of view (rad), distortion included, and whether the model folds.

    Walks rays out from the optical axis toward each edge middle until their projection
    reaches the edge. A wide-angle polynomial model can turn back (its image radius stops
    growing) before the edge; the walk then stops at the turn, the half-angle is that of
    the turn (a lower bound on the true one), and ``folds`` is True.
    """
    t = np.linspace(0.0, max_tan, steps)
    zero = np.zeros_like(t)
    limits, folds = [], False
    for sign, axis in ((-1, 0), (1, 0), (-1, 1), (1, 1)):
        xn, yn = (sign * t, zero) if axis == 0 else (zero, sign * t)
        xd, yd = camera.distort_normalized(xn, yn)
        pix = camera.fx * xd + camera.cx if axis == 0 else camera.fy * yd + camera.cy
        centre = camera.cx if axis == 0 else camera.cy
        edge = -0.5 if sign < 0 else (camera.width_px if axis == 0 else camera.height_px) - 0.5
        travel = sign * (pix - centre)
        need = sign * (edge - centre)
        grows = np.diff(travel) > 0
        stop = int(np.argmin(grows)) if not grows.all() else len(t) - 1
        reach = np.flatnonzero(travel[: stop + 1] >= need)
        if reach.size:
            j = int(reach[0])
            if j > 0:  # interpolate between the last sample short of the edge and the first past it
                a = (need - travel[j - 1]) / (travel[j] - travel[j - 1])
                limits.append(math.atan(t[j - 1] + a * (t[j] - t[j - 1])))
            else:
                limits.append(math.atan(t[j]))
        else:
            limits.append(math.atan(t[stop]))
            folds = True
    return min(limits[0], limits[1]), min(limits[2], limits[3]), folds


def max_range_m(f_px, cell_m: float, threshold_px_per_bit: float):
    return np.asarray(f_px, float) * cell_m / threshold_px_per_bit


def min_range_m(camera: CameraModel, marker_width_m: float) -> float:
    """Range at which the whole marker just fills the narrower view (straight on)."""
    hx, hy, _ = view_half_angles(camera)
    return (marker_width_m / 2.0) / math.tan(min(hx, hy))


def data_cameras(data: BenchData) -> list[CameraModel]:
    """The cameras the data was rendered with: run.json's ``camera_model`` where given, else the
    preset of that name read out at the frames' size (unknown names are skipped)."""
    cams = {}
    for run in data.runs:
        model = run.get("camera_model")
        if isinstance(model, dict):
            try:
                cam = CameraModel.from_dict(dict(model), source=f"{run.get('folder', '')}/run.json")
            except Exception:  # a run.json from another version: fall back to the frames' names
                continue
            cams[(cam.name, cam.width_px, cam.height_px)] = cam
    sizes = data.frames[["camera", "width_px", "height_px"]].drop_duplicates()
    for name, w, h in sizes.itertuples(index=False):
        key = (str(name), int(w), int(h))
        if key in cams or str(name) not in PRESETS:
            continue
        base = PRESETS[str(name)]
        cams[key] = base if (base.width_px, base.height_px) == (w, h) else base.scaled(int(w), int(h))
    return [replace(c, name=f"{c.name}@{c.width_px}x{c.height_px}") if (c.name in PRESETS and (
        c.width_px, c.height_px) != (PRESETS[c.name].width_px, PRESETS[c.name].height_px)) else c
        for c in cams.values()]


def candidate_cameras(extra: list[CameraModel] | None = None, in_data: list[CameraModel] = ()) -> list[CameraModel]:
    """The presets, the 125-degree JeVois lens read out at 1280x960, the data's cameras and ``extra``."""
    cams = dict(PRESETS)
    hi = PRESETS["jevois-ar0135-125deg"].scaled(1280, 960)
    hi = replace(hi, name=hi.name + "@1280x960")
    cams[hi.name] = hi
    for c in [*in_data, *(extra or [])]:
        cams[c.name] = c
    return list(cams.values())


def _pose_by_camera_figure(report: Report, pose_stats: pd.DataFrame, method: str, prov: str,
                           pose_axis: str = "clip") -> None:
    with style.figure(size=(7.6, 4.4)) as (fig, ax):
        ax = ax[0, 0]
        groups = list(pose_stats.groupby("camera"))
        span = float(np.ptp(pose_stats["range_bin_m"])) or 1.0
        points = []
        for i, (cam, s) in enumerate(groups):
            s = s.sort_values("range_bin_m")
            x = style.dodge(s["range_bin_m"], i, len(groups), span=span)  # lenses that agree stay visible
            p95 = 100 * s["trans_err_p95_m"]
            ax.errorbar(x, p95, yerr=[(p95 - 100 * s["trans_err_p95_m_lo"]).clip(lower=0),
                                      (100 * s["trans_err_p95_m_hi"] - p95).clip(lower=0)],
                        marker=style.marker(i), mfc="white", capsize=2, color=style.colour(i), label=f"{cam} 95th pct")
            ax.plot(x, 100 * s["trans_err_median_m"], ls="--", color=style.colour(i), label=f"{cam} median")
            points += [(a, b, style.colour(i)) for a, b in zip(x, p95)]
        style.mark_clipped(ax, points, style.pose_axis(ax, [p[1] for p in points], pose_axis), unit="cm")
        ax.set_xlabel("range (m)")
        ax.set_ylabel("position error (cm)")
        style.legend_below(ax, ncol=2)
        report.figure("pose_error_by_camera", fig,
                      f"Translation error of the {method} pose per camera (lens) and range bin, over frames with a "
                      f"pose; bars: 95 % bootstrap intervals of the 95th percentile; cameras side by side, shifted by "
                      f"{100 * style.DODGE_FRACTION:g} % of the range axis each. {style.POSE_AXIS_WORDS[pose_axis]} "
                      f"Measured on {prov}.")


def focal_length_window(threshold_px_per_bit: float, *, cell_m: float, width_m: float, range_min_m: float,
                        range_max_m: float, sensor_width_mm: float = SENSOR_WIDTH_MM,
                        widths_px=(320, 640, 1280, 1920)) -> pd.DataFrame:
    """Per read-out width (4:3), the focal lengths (mm) that reach ``range_max_m`` and still see a
    marker of ``width_m`` whole at ``range_min_m`` (pinhole), and the stock M12 ones between."""
    rows = []
    for w in widths_px:
        h = w * 3 // 4
        f_reach_px = range_max_m * threshold_px_per_bit / cell_m
        f_view_px = (h / 2.0) * range_min_m / (width_m / 2.0)
        lo, hi = focal_length_mm(f_reach_px, w, sensor_width_mm), focal_length_mm(f_view_px, w, sensor_width_mm)
        stock = [f for f in M12_FOCAL_LENGTHS_MM if lo <= f <= hi]
        rows.append({"width_px": w, "height_px": h, "pixel_pitch_um": 1e3 * sensor_width_mm / w,
                     "focal_min_mm": lo, "focal_max_mm": hi,
                     "stock_m12_mm": ", ".join(f"{f:g}" for f in stock) if stock else "none"})
    return pd.DataFrame(rows)


def build_lens_report(data: BenchData, *, cell_m: float = 0.6096 / 10, marker_width_m: float = 0.6096,
                      range_min_m: float = 1.0, range_max_m: float = 5.0, min_recall: float = 0.95,
                      array_name: str | None = None, cameras: list[CameraModel] | None = None,
                      inner_marker_width_m: float | None = None,
                      sensor_width_mm: float = SENSOR_WIDTH_MM, pose_axis: str = "clip") -> Report:
    """The camera/lens sizing report for a marker (largest cell and total width, m) and range envelope (m).

    ``inner_marker_width_m``: for a nested array, the total width of the smallest tag that
    still decodes up close; the minimum range then counts the array as seen while that tag is
    whole in view. ``sensor_width_mm``: the sensor's active width, for focal lengths in mm
    (default the JeVois's AR0135, 4.8 mm). ``pose_axis``: how the pose-error axis is scaled
    (``style.POSE_AXES``).
    """
    style.check_pose_axis(pose_axis)
    report = Report("lens", "Camera and lens sizing")
    fill_meta(report, data)
    report.footer = f"{plain_text(__doc__.strip())}\n\n{report.footer}"
    report.meta("marker", f"largest cell {100 * cell_m:.2f} cm, total width {100 * marker_width_m:.1f} cm")
    report.meta("range envelope", f"{range_min_m:g} – {range_max_m:g} m")
    obs = tag_observations(data, array_name)
    prov = provenance(data)
    if data.results is None:
        report.note_missing("results.parquet: the px/bit threshold cannot be measured")
    elif obs.empty:
        report.note_missing("fully visible tags in frames with the marker: the px/bit threshold cannot be measured")
    nan = float("nan")
    thr = measure_threshold(obs, min_recall) if not obs.empty else {
        "threshold_px_per_bit": nan, "threshold_px_per_bit_lo": nan, "threshold_px_per_bit_hi": nan,
        "bracket_low_px_per_bit": nan, "observations": 0, "frames": 0, "resamples": 0,
        "bootstrap_defined_fraction": nan, "bins": pd.DataFrame()}
    T = thr["threshold_px_per_bit"]
    T_lo, T_hi = thr["threshold_px_per_bit_lo"], thr["threshold_px_per_bit_hi"]
    measured = math.isfinite(T)
    # the conservative end: the most px/bit the data allow, so the shortest reach
    T_safe = max(T, T_hi) if math.isfinite(T_hi) else T
    if not obs.empty and not measured:
        report.note_missing(f"a px/bit bin range where at least {100 * min_recall:g} % of tags decode: "
                            "the top bins are not reliable, so no threshold is defined")

    cams = candidate_cameras(cameras, data_cameras(data))
    rows = []
    for cam in cams:
        hx, hy, folds = view_half_angles(cam)
        # a nested array stays seen, close in, as long as an inner tag is whole in view
        r_lo = min_range_m(cam, inner_marker_width_m if inner_marker_width_m else marker_width_m)
        r_hi = float(max_range_m(cam.fx, cell_m, T)) if measured else float("nan")
        r_safe = float(max_range_m(cam.fx, cell_m, T_safe)) if measured else float("nan")
        r_hi_thumb = float(max_range_m(cam.fx, cell_m, RULE_OF_THUMB_PX_PER_BIT))
        spread = (float(max_range_m(cam.fx, cell_m, T_hi)), float(max_range_m(cam.fx, cell_m, T_lo)))
        covers = (r_lo <= range_min_m) and (r_safe >= range_max_m) if measured else None
        f_mm = focal_length_mm(cam.fx, cam.width_px, sensor_width_mm)
        rows.append(dict(camera=cam.name, width_px=cam.width_px, height_px=cam.height_px, fx_px=cam.fx,
                         focal_length_mm=f_mm, nearest_m12_focal_mm=nearest_stock_focal_mm(f_mm),
                         distorted=cam.has_distortion, fov_h_deg=math.degrees(2 * hx), fov_v_deg=math.degrees(2 * hy), model_folds=folds,
                         min_range_m=r_lo, max_range_m=r_hi, max_range_m_lo=spread[0], max_range_m_hi=spread[1],
                         max_range_conservative_m=r_safe, max_range_5px_m=r_hi_thumb, covers_envelope=covers))
    table = pd.DataFrame(rows)

    if measured:
        lo_b = thr["bracket_low_px_per_bit"]
        if not math.isfinite(lo_b):
            bracket = f"or lower: no unreliable bin was observed below {T:g}"
        elif lo_b < T:
            bracket = f"the data puts it between {lo_b:g} and {T:g}, with no tags observed in between"
        else:
            bracket = f"to the {BIN_PX:g} px/bit bin"
        bracket += (f", 95 % interval {T_lo:g}–{T_hi:g} over {thr['resamples']} bootstrap resamples of "
                    f"{thr['frames']} frames ({thr['observations']} tags)")
        good = table[table["covers_envelope"] == True]  # noqa: E712 (None where not measured)
        few = thr["frames"] < stats.MIN_FRAMES or not math.isfinite(T_hi)
        if len(good):
            pick = good.sort_values(["width_px", "max_range_conservative_m"], ascending=[True, False]).iloc[0]
            caveat = (f" Not decided: the threshold rests on {thr['frames']} frames" +
                      ("" if math.isfinite(T_hi) else " and its interval is undefined") + "." if few else "")
            report.answer(f"Tags decode reliably from {T:g} px/bit ({bracket}; rule of thumb 5): {pick['camera']} "
                          f"(focal length {pick['focal_length_mm']:.2f} mm on a {sensor_width_mm:g} mm wide sensor, "
                          f"{pick['fov_h_deg']:.0f} x {pick['fov_v_deg']:.0f} degrees) covers {range_min_m:g}–"
                          f"{range_max_m:g} m (it sees the marker whole from {pick['min_range_m']:.2f} m and decodes it "
                          f"to {pick['max_range_conservative_m']:.1f} m at the interval's conservative end, "
                          f"{T_safe:g} px/bit; {pick['max_range_m']:.1f} m at the point estimate), the lowest resolution "
                          f"of the {len(good)} of {len(table)} candidates that do (ties: the longest reach).{caveat}",
                          ok=not few)
        else:
            near = table[(table["min_range_m"] <= range_min_m) & (table["max_range_m"] >= range_max_m)]
            also = (f" At the point estimate {len(near)} would ({', '.join(near['camera'])}): not decided."
                    if len(near) else "")
            report.answer(f"Tags decode reliably from {T:g} px/bit ({bracket}; rule of thumb 5), and none of the {len(table)} candidate cameras "
                          f"covers {range_min_m:g}–{range_max_m:g} m with this marker at the threshold's conservative end "
                          f"({T_safe:g} px/bit).{also}", ok=False)
    else:
        report.answer("No measured decoding threshold in this data; the table below uses the 5 px/bit rule of thumb "
                      "only.", ok=False)

    report.section("Decoding threshold (pixels per bit)")
    bins = thr["bins"]
    if not bins.empty:
        with style.figure() as (fig, ax):
            ax = ax[0, 0]
            bins = stats.with_rate_interval(bins, "detected", "tags", "rate")
            centres = (bins["bin_lo_px"] + bins["bin_hi_px"]) / 2
            ax.errorbar(centres, bins["rate"], yerr=[bins["rate"] - bins["rate_lo"], bins["rate_hi"] - bins["rate"]],
                        marker="o", capsize=2, label="measured (95 % Clopper-Pearson)")
            ax.axhline(min_recall, color="grey", ls="--", lw=1, label=f"{100 * min_recall:g} % decoded")
            if measured:
                ax.axvline(T, color="#D55E00", label=f"threshold {T:g} px/bit")
                if math.isfinite(T_lo):
                    ax.axvspan(T_lo, T_hi, color="#D55E00", alpha=0.12, label="95 % interval (bootstrap)")
            ax.axvline(RULE_OF_THUMB_PX_PER_BIT, color="black", ls=":", label="5 px/bit rule of thumb")
            ax.set_xlabel("cell side in the image (pixels per bit)")
            ax.set_ylabel("tags decoded (fraction)")
            ax.set_ylim(-0.03, 1.03)
            ax.legend(loc="lower right")
            report.figure("threshold", fig,
                          f"Fraction of fully visible tags decoded with the right id, per {BIN_PX:g} px/bit bin "
                          f"(px/bit from the true corners), {thr['observations']} tag observations"
                          f"{' of ' + array_name if array_name else ''}. Threshold: lowest bin from which every bin "
                          f"decodes ≥ {100 * min_recall:g} %; its 95 % interval over {thr['resamples']} bootstrap "
                          f"resamples of {thr['frames']} frames. "
                          f"Measured on {prov}.")
        report.table("threshold_bins", bins, "The points of the plot above.", collapsed=True)
    report.table("threshold", pd.DataFrame([{k: v for k, v in thr.items() if k != "bins"}]),
                 "The measured threshold; bootstrap_defined_fraction: share of resamples in which a threshold exists.")

    report.section("Range against focal length, field of view and resolution")
    with style.figure(1, 3, size=(11.0, 3.3)) as (fig, axes):
        f = np.linspace(150, 2000, 80)
        fov = np.linspace(30, 150, 80)
        f_fov = 320.0 / np.tan(np.radians(fov) / 2)
        widths = np.linspace(320, 1920, 80)
        for ax, x, fx, xlabel in ((axes[0, 0], f, f, "focal length (pixels)"),
                                  (axes[0, 1], fov, f_fov, "horizontal field of view at 640 px (degrees, pinhole)"),
                                  (axes[0, 2], widths, widths / 2 / math.tan(math.radians(62.5)),
                                   "image width at a 125-degree pinhole view (pixels)")):
            if measured:
                ax.plot(x, max_range_m(fx, cell_m, T), label=f"measured {T:g} px/bit")
                if math.isfinite(T_lo):
                    ax.fill_between(x, max_range_m(fx, cell_m, T_hi), max_range_m(fx, cell_m, T_lo), alpha=0.15)
            ax.plot(x, max_range_m(fx, cell_m, RULE_OF_THUMB_PX_PER_BIT), ls=":", color="black", label="5 px/bit")
            ax.axhline(range_max_m, color="#D55E00", ls="--", lw=1, label=f"envelope {range_max_m:g} m")
            ax.set_xlabel(xlabel, fontsize=8)
            ax.set_ylabel("maximum range (m)")
        axes[0, 0].legend(loc="upper left")
        report.figure("max_range", fig,
                      f"Maximum decoding range = focal length (px) x largest cell ({100 * cell_m:.2f} cm) / threshold, "
                      f"straight on at the image centre; threshold measured as above (band: its 95 % interval). "
                      f"Threshold measured on {prov}.")

    with style.figure() as (fig, ax):
        ax = ax[0, 0]
        vfov = np.linspace(20, 140, 100)
        ax.plot(vfov, (marker_width_m / 2) / np.tan(np.radians(vfov) / 2), label="whole marker in view")
        ax.axhline(range_min_m, color="#D55E00", ls="--", lw=1, label=f"envelope {range_min_m:g} m")
        for i, row in table.iterrows():
            # cameras of one lens at two read-outs share a point: hollow markers of shrinking size show both
            ax.plot(row["fov_v_deg"], row["min_range_m"], marker=style.marker(i), ls="none", mfc="none", mew=1.5,
                    ms=11 - 1.5 * (i % 4), color=style.colour(i + 1), label=row["camera"])
        ax.set_xlabel("vertical field of view (degrees)")
        ax.set_ylabel("minimum range (m)")
        style.legend_below(ax, ncol=3, fontsize=7)
        report.figure("min_range", fig,
                      f"Range at which the {100 * marker_width_m:.1f} cm marker, straight on, just fills the vertical "
                      f"view (geometry, not measured); points: the candidate cameras, their view from the lens model "
                      f"with distortion.")

    report.section("Lens distortion and pose error")
    method = measure.pick_pose_method(data.poses)
    if method is None:
        report.note_missing("poses.parquet rows: the effect of lens distortion on pose error cannot be shown")
    else:
        joined = measure.poses_with_conditions(data.poses, data.frames, method)
        if array_name is not None:  # --array filters this section too
            hit = joined["array_name"] == array_name
            if "layout" in joined.columns:
                hit |= joined["layout"] == array_name
            joined = joined[hit]
        joined["range_bin_m"] = measure.range_bins(joined["range_m"])
        pose_stats = measure.pose_error_stats(joined, ["camera", "range_bin_m"])
        pose_stats["distorted"] = pose_stats["camera"].map(lambda c: PRESETS[c].has_distortion if c in PRESETS else None)
        if pose_stats["camera"].nunique() < 2:
            report.note_missing("bench runs with more than one camera/lens: the effect of distortion on pose error "
                                "needs a distorted and an undistorted lens; this data has only "
                                f"{', '.join(map(str, pose_stats['camera'].unique())) or 'none'}")
        if pose_stats.empty:
            report.paragraph("No pose was produced on frames with the marker, so there is no pose error to show.")
        else:
            _pose_by_camera_figure(report, pose_stats, method, prov, pose_axis)
        report.table("pose_error_by_camera", pose_stats, "The points of the plot above; distorted: the camera model has "
                     "non-zero distortion coefficients (presets only).", collapsed=True)

    report.section("Candidate cameras")
    if measured:
        window = focal_length_window(T_safe, cell_m=cell_m, width_m=inner_marker_width_m or marker_width_m,
                                     range_min_m=range_min_m, range_max_m=range_max_m,
                                     sensor_width_mm=sensor_width_mm)
        report.table("focal_length_window", window,
                     f"In a buyer's terms, for a pinhole-like lens on a {sensor_width_mm:g} mm wide sensor (4:3): the "
                     f"shortest focal length that decodes the largest cell ({100 * cell_m:.2f} cm) at "
                     f"{range_max_m:g} m at the threshold's conservative end ({T_safe:g} px/bit), the longest that "
                     f"keeps the {'inner tag' if inner_marker_width_m else 'marker'} "
                     f"({100 * (inner_marker_width_m or marker_width_m):.1f} cm) whole in the vertical view at "
                     f"{range_min_m:g} m, and the stock M12 focal lengths between them (none: no single lens covers "
                     f"the envelope at that resolution). A distorting wide-angle lens sees more than its pinhole "
                     f"view; the candidate table below uses each lens model's true view.")
    report.table("cameras", table,
                 f"Field of view from the lens model (distortion included) at the image edge middles (model_folds: the polynomial turns back before the edge, so the view shown ends at the turn and is a lower bound); min range: the "
                 f"{100 * marker_width_m:.1f} cm marker just fills the vertical view; max range from the measured "
                 f"threshold (max_range_m_lo/_hi: at the ends of its 95 % interval; conservative: at its high end) and "
                 f"from 5 px/bit; covers: min range ≤ {range_min_m:g} m and conservative max range ≥ {range_max_m:g} m. The threshold was measured on {prov}; a camera with other blur "
                 f"or noise may need another.", flag_column=None)
    return report
