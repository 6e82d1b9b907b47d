"""What a run of a scenario would do, how sure its verdicts can be, and how long it takes here.

``deckmark bench SCENARIO --plan`` prints this before a run is started, so the frames can be
sized to the question: a bin with too few frames gives an interval too wide to decide on.

Three parts, each a function returning tidy data, and a formatter:

- :func:`frame_counts`: frames per layout and per bin (every value of every grid axis, and
  every range bin), negatives included, with the expected width of the 95 % Clopper-Pearson
  interval of a rate measured on that many frames (at a rate of 0.5, the widest case, and at
  0.9) and whether the bin holds fewer than :data:`deckmark.stats.MIN_FRAMES` frames, below
  which no verdict rests on it.
- :func:`estimate_wall_time`: the wall time of the run on this machine from rates measured
  now: one calibration frame rendered per camera resolution of the plan (at most
  :data:`CALIBRATION_RENDERS`, in a temporary folder removed afterwards), every detector
  configuration timed on those frames, and one emulated ARM cost run where the scenario asks
  for ARM cost; scaled by the numbers of frames and configurations and by the local
  cluster's worker threads.
- :func:`plan_report` gathers both; :func:`format_plan` prints it, :func:`plan_to_dict`
  gives it as JSON-ready data.

Nothing is written into the output folder; the only file the plan may add is the ARM
detector's build under ``.cache/armcost/`` when it is not built yet, as the run would.
"""

from __future__ import annotations

import math
import os
import shutil
import statistics
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import numpy as np
import pandas as pd

from deckmark.errors import DeckmarkError
from deckmark.scenario import Scenario
from deckmark.stats import CONFIDENCE, MIN_FRAMES, expected_interval_width

from .scenario_run import NEGATIVE, Plan, build_plan

#: At most this many distinct ranges get a bin each; more are put in this many equal-width
#: bins. The reports bin ranges this way (``reports/measure.py``); bench may not import them.
MAX_EXACT_BINS = 15
#: Ranges equal to this many decimals (a micrometre) are one value: set ranges come back
#: from the render with rounding noise.
RANGE_DECIMALS = 6
#: The rates at which the expected interval width is given: 0.5 is the widest case, 0.9 a
#: detector that mostly works.
RATES = (0.5, 0.9)
#: Calibration renders at most: the smallest, the middle and the largest camera resolution.
CALIBRATION_RENDERS = 3
#: Each detector runs this many times on each calibration frame; the median is kept.
DETECT_REPEATS = 3
#: A sweep thread keeps this many detectors (``sweep._detector``): with more configurations
#: than this a thread builds a detector again for most parts.
DETECTORS_PER_THREAD = 4

RANGE_AXIS = "range_bin_m"


# -- counts ------------------------------------------------------------------------------------

def range_bins(range_m: Sequence[float], max_bins: int = MAX_EXACT_BINS) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Range bin of each range, as the reports bin them.

    Parameters
    ----------
    range_m : sequence of float
        Ranges, metres (NaN: no bin).
    max_bins : int
        With at most this many distinct values (to a micrometre) each value is its own bin;
        with more, this many bins of equal width span the values.

    Returns
    -------
    centre_m, lo_m, hi_m : ndarray of float
        Per range: its bin's centre (which names the bin), low and high edge, metres; a bin
        of one value has ``lo_m == hi_m``. NaN for a NaN range.
    """
    values = np.asarray(range_m, dtype=float)
    finite = values[np.isfinite(values)]
    if finite.size == 0 or np.unique(np.round(finite, RANGE_DECIMALS)).size <= max_bins:
        exact = np.round(values, RANGE_DECIMALS)
        return exact, exact.copy(), exact.copy()
    edges = np.linspace(float(finite.min()), float(finite.max()), max_bins + 1)
    index = np.clip(np.searchsorted(edges, values, side="right") - 1, 0, max_bins - 1)
    ok = np.isfinite(values)
    centres = np.round((edges[:-1] + edges[1:]) / 2.0, RANGE_DECIMALS)
    pick = lambda table: np.where(ok, table[index], np.nan)  # noqa: E731
    return pick(centres), pick(edges[:-1]), pick(edges[1:])


def value_label(value: Any) -> str:
    """A grid value as a short text: ``2``, ``jevois-60deg``, ``{preset=..., width_px=320}``."""
    if isinstance(value, dict):
        return "{" + ", ".join(f"{k}={value_label(v)}" for k, v in value.items()) + "}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(value_label(v) for v in value) + "]"
    if value is None:
        return "null"
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}"
    return str(value)


def interval_widths(frames: Sequence[int], rates: Sequence[float] = RATES,
                    confidence: float = CONFIDENCE) -> dict[float, np.ndarray]:
    """Expected width of the Clopper-Pearson interval of a rate at each count of frames.

    Parameters
    ----------
    frames : sequence of int
        Trials (frames) behind a rate; 0 gives NaN.
    rates : sequence of float
        True rates (fractions) at which the width is expected.
    confidence : float
        The interval's coverage.

    Returns
    -------
    dict
        Rate -> widths (fractions, the rate's own unit: 0.1 is ten percentage points), one
        per entry of ``frames``.
    """
    n = np.asarray(frames, dtype=int)
    unique = np.unique(n)
    out = {}
    for p in rates:
        width = np.atleast_1d(expected_interval_width(unique, p=p, confidence=confidence))
        out[p] = width[np.searchsorted(unique, n)] if n.size else np.zeros(0)
    return out


def _width_column(p: float) -> str:
    return f"ci{100 * CONFIDENCE:g}_width_frac_p{round(100 * p):d}"


@dataclass(frozen=True)
class FrameCounts:
    """Frames per layout and per bin.

    Attributes
    ----------
    layouts : DataFrame
        One row per layout and one for the negatives: ``layout``, ``is_negative``,
        ``frames`` (rendered for it), ``configurations`` (that score them), ``scored`` (frame
        x configuration pairs), ``bins``, ``bins_below_min_frames``.
    bins : DataFrame
        One row per (layout, axis, bin): ``layout``, ``is_negative``, ``axis`` (a grid
        axis's dotted name, or ``range_bin_m``), ``bin_index`` (the value's place in the grid
        axis, or the range bin's rank), ``bin`` (the value as text, or the range bin's centre
        in metres), ``range_lo_m`` and ``range_hi_m`` (the range bin's edges, metres; NaN for
        a grid axis), ``frames``, the expected interval widths ``ci95_width_frac_p50`` and
        ``ci95_width_frac_p90`` (fractions), and ``below_min_frames`` (fewer than
        ``MIN_FRAMES``: no verdict rests on the bin).
    """

    layouts: pd.DataFrame
    bins: pd.DataFrame


def frame_counts(plan: Plan) -> FrameCounts:
    """Count the frames of a plan per layout and per bin, with the intervals they give.

    Every value a grid axis declares gets a row, also one no frame holds (0 frames), so a
    gap in the design shows. Ranges are the scene's ``pose.range_m`` of each frame (grid,
    random draw or base scene alike), binned over all positive frames together (as the reports
    bin them) and over the negatives apart.

    Parameters
    ----------
    plan : Plan
        From :func:`deckmark.bench.scenario_run.build_plan`.

    Returns
    -------
    FrameCounts
    """
    sc = plan.scenario
    frames, scenes = plan.frames, plan.scenes
    ranges = np.array([float(s.pose.range_m) for s in scenes], dtype=float)
    negative = np.array([f.is_negative for f in frames], dtype=bool)
    centre = np.full(len(frames), np.nan)
    lo, hi = centre.copy(), centre.copy()
    for mask in (~negative, negative):
        if mask.any():
            c, a, b = range_bins(ranges[mask])
            centre[mask], lo[mask], hi[mask] = c, a, b
    configs_of: dict[str, int] = {}
    for c in plan.configs:
        configs_of[c.layout] = configs_of.get(c.layout, 0) + 1
    groups = [(layout.name, False, sc.sweep.grid) for layout in sc.layouts]
    if negative.any():
        groups.append((NEGATIVE, True, sc.negatives.grid))
    rows = []
    for name, is_neg, grid in groups:
        members = [i for i, f in enumerate(frames) if f.layout == name]
        for axis, values in grid.items():
            seen: list[Any] = []
            for index, value in enumerate(values):
                if any(value == v for v in seen):  # a value written twice is one bin
                    continue
                seen.append(value)
                n = sum(1 for i in members if frames[i].overrides.get(axis) == value)
                rows.append((name, is_neg, axis, index, value_label(value), math.nan, math.nan, n))
        if members:
            keys = sorted({(centre[i], lo[i], hi[i]) for i in members if np.isfinite(centre[i])})
            for rank, (c, a, b) in enumerate(keys):
                n = sum(1 for i in members if centre[i] == c)
                rows.append((name, is_neg, RANGE_AXIS, rank, f"{c:g}", float(a), float(b), n))
    bins = pd.DataFrame(rows, columns=["layout", "is_negative", "axis", "bin_index", "bin", "range_lo_m",
                                       "range_hi_m", "frames"])
    bins["frames"] = bins["frames"].astype(int)
    for p, width in interval_widths(bins["frames"].to_numpy()).items():
        bins[_width_column(p)] = width
    bins["below_min_frames"] = bins["frames"] < MIN_FRAMES
    all_configs = len(plan.configs)
    layout_rows = []
    for name, is_neg, _ in groups:
        n = sum(1 for f in frames if f.layout == name)
        n_configs = all_configs if is_neg else configs_of.get(name, 0)
        own = bins[bins["layout"] == name]
        layout_rows.append((name, is_neg, n, n_configs, n * n_configs, len(own), int(own["below_min_frames"].sum())))
    layouts = pd.DataFrame(layout_rows, columns=["layout", "is_negative", "frames", "configurations", "scored", "bins",
                                                 "bins_below_min_frames"])
    return FrameCounts(layouts=layouts, bins=bins)


# -- timing ------------------------------------------------------------------------------------

@dataclass(frozen=True)
class TimingEstimate:
    """The estimated wall time of a run, and what it was measured from.

    Attributes
    ----------
    measured : DataFrame
        What was timed now, one row per timing: ``stage`` (``start-up``, ``render``,
        ``detector set-up``, ``detect``, ``armcost build``, ``armcost``), ``item`` (what:
        a resolution, a configuration), ``width_px``, ``height_px``, ``repeats`` (runs
        behind the figure), ``time_s`` (seconds, per run; the median where repeated).
    stages : DataFrame
        The estimate: ``stage``, ``item``, ``width_px``, ``height_px``, ``units`` (frames,
        frame x configuration pairs, detector builds, emulated runs), ``time_per_unit_s``
        (measured, or scaled by pixel count from the nearest measured resolutions:
        ``scaled``), ``concurrent`` (units that run at once), ``total_s`` (= units x
        time_per_unit_s / concurrent).
    total_s : float
        Sum of ``stages.total_s``, seconds.
    cores : int
        This machine's cores.
    workers : int
        Worker threads of the local cluster the estimate assumes.
    armcost : str
        ``measured``, ``not asked for`` or ``not measured: <why>``.
    notes : tuple of str
        How the figures were measured and scaled, in words.
    """

    measured: pd.DataFrame
    stages: pd.DataFrame
    total_s: float
    cores: int
    workers: int
    armcost: str
    notes: tuple[str, ...] = field(default_factory=tuple)


def _resolution(scene: Any) -> tuple[int, int]:
    camera = scene.camera_model()
    return int(camera.width_px), int(camera.height_px)


def _calibration_resolutions(resolutions: Sequence[tuple[int, int]]) -> list[tuple[int, int]]:
    """The distinct resolutions to render, smallest to largest: all, or the ends and the middle."""
    distinct = sorted(set(resolutions), key=lambda r: (r[0] * r[1], r))
    if len(distinct) <= CALIBRATION_RENDERS:
        return distinct
    return [distinct[0], distinct[len(distinct) // 2], distinct[-1]]


def _scaled(measured: dict[int, float], pixels: int) -> tuple[float, bool]:
    """Seconds at ``pixels`` from seconds measured at other pixel counts, and whether it is scaled.

    Between measured sizes the time is interpolated linearly in pixel count; beyond them it
    is taken proportional to the pixel count of the nearest measured size.
    """
    if pixels in measured:
        return measured[pixels], False
    sizes = sorted(measured)
    if pixels < sizes[0] or pixels > sizes[-1]:
        nearest = sizes[0] if pixels < sizes[0] else sizes[-1]
        return measured[nearest] * pixels / nearest, True
    return float(np.interp(pixels, sizes, [measured[s] for s in sizes])), True


def _read_gray(path: Path) -> np.ndarray:
    import cv2

    image = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if image is None:
        raise DeckmarkError("cannot read the calibration frame", source=str(path))
    if image.ndim == 3:
        image = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    return image


def _machine_cpu() -> str:
    try:
        with open("/proc/cpuinfo") as handle:
            for line in handle:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    import platform

    return platform.processor() or platform.machine()


def _board_of(plan: Plan, layout: str) -> Any:
    """The array spec of a layout's marker (a ChArUco detector needs its board)."""
    from deckmark.markers.spec import load_array_spec
    from deckmark.render.scene import resolve_array_path

    for f, scene in zip(plan.frames, plan.scenes):
        if f.layout == layout and scene.marker is not None:
            return load_array_spec(resolve_array_path(scene.marker.array, source=scene.source))
    return None


def _armcost_units(plan: Plan) -> dict[tuple[int, int], int]:
    """Emulated (frame, configuration) runs of a plan per resolution, as the sweep samples them."""
    from .sweep import part_tasks

    units: dict[tuple[int, int], int] = {}
    if not plan.scenario.armcost.enabled:
        return units
    # part_tasks only records the folder in each task; nothing is written there
    for task, chunk in part_tasks(plan, Path(os.curdir)):
        if task.config.detector != "apriltag":
            continue  # the ARM build covers libapriltag only
        for i, flag in zip(chunk, task.armcost_frames):
            if flag:
                res = _resolution(plan.scenes[i])
                units[res] = units.get(res, 0) + 1
    return units


def _detector_builds(plan: Plan, workers: int) -> list[int]:
    """Detector builds per configuration in a run: a thread builds each once while it keeps
    them all (at most DETECTORS_PER_THREAD), else about once per part."""
    from .sweep import part_tasks

    parts: dict[str, int] = {}
    for task, _ in part_tasks(plan, Path(os.curdir)):  # the folder is only recorded in each task
        parts[task.config_id] = parts.get(task.config_id, 0) + 1
    keep_all = len(plan.configs) <= DETECTORS_PER_THREAD
    return [min(parts.get(cid, 0), workers) if keep_all else parts.get(cid, 0) for cid in plan.config_ids]


@dataclass
class _Calibration:
    """The calibration frames: per resolution its image, camera and render time."""

    images: dict[tuple[int, int], np.ndarray] = field(default_factory=dict)
    cameras: dict[tuple[int, int], Any] = field(default_factory=dict)
    render_s: dict[int, float] = field(default_factory=dict)   # pixel count -> seconds
    picked: list[str] = field(default_factory=list)
    spp: int | None = None
    variant: str = ""
    startup_s: float = 0.0


def _render_calibration(plan: Plan, resolutions: list[tuple[int, int]], spp: int | None) -> _Calibration:
    """Render one frame per calibration resolution into a temporary folder, removed afterwards."""
    from deckmark.render import ensure_variant, render_frame

    cal = _Calibration(spp=spp)
    t0 = time.perf_counter()
    cal.variant = ensure_variant(None)
    cal.startup_s = time.perf_counter() - t0
    first_layout = plan.scenario.layouts[0].name
    of_frame = [_resolution(s) for s in plan.scenes]
    tmp = Path(tempfile.mkdtemp(prefix="deckmark-plan-"))
    try:
        for res in resolutions:
            same = [i for i, r in enumerate(of_frame) if r == res]
            own = [i for i in same if plan.frames[i].layout == first_layout] or same
            # the frame nearest the middle range of its resolution: neither the easiest nor the hardest
            mid = statistics.median(float(plan.scenes[i].pose.range_m) for i in own)
            index = min(own, key=lambda i: (abs(float(plan.scenes[i].pose.range_m) - mid), i))
            t0 = time.perf_counter()
            record = render_frame(plan.scenes[index], tmp, spp=spp)
            seconds = time.perf_counter() - t0
            cal.render_s[res[0] * res[1]] = seconds
            cal.images[res] = _read_gray(record.png_path)
            cal.cameras[res] = plan.scenes[index].camera_model()
            cal.picked.append(f"{res[0]}x{res[1]}: frame {plan.frames[index].key} at "
                              f"{float(plan.scenes[index].pose.range_m):.3g} m, {_duration(seconds)}")
            cal.spp = int(record.truth["render"]["spp"])  # what the render used: --spp, else the scene's
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return cal


def _time_detectors(plan: Plan, cal: _Calibration) -> tuple[list[dict[int, float]], list[float]]:
    """Per configuration: detection seconds per pixel count (median of DETECT_REPEATS), and set-up seconds."""
    from .detect.registry import make_detector

    detect_s, setup_s = [], []
    for c, dc in zip(plan.configs, plan.detector_configs):
        board = _board_of(plan, c.layout) if dc.detector == "charuco" else None
        # the camera changes the detector only where it refines corners along undistorted
        # edges: then it is built per camera, else once
        per_camera = dc.corner_refinement == "edges"
        per_pixels: dict[int, float] = {}
        built = 0.0
        detector = None
        try:
            for res, image in cal.images.items():
                if detector is None or per_camera:
                    if detector is not None:
                        detector.close()
                    t0 = time.perf_counter()
                    detector = make_detector(dc, board=board, camera=cal.cameras[res] if per_camera else None)
                    built = max(built, time.perf_counter() - t0)
                runs = []
                for _ in range(DETECT_REPEATS):
                    t0 = time.perf_counter()
                    detector.detect(image)
                    runs.append(time.perf_counter() - t0)
                per_pixels[res[0] * res[1]] = statistics.median(runs)
        finally:
            if detector is not None:
                detector.close()
        detect_s.append(per_pixels)
        setup_s.append(built)
    return detect_s, setup_s


@dataclass
class _ArmCost:
    status: str                                   # "measured", "not asked for", "not measured: ..."
    note: str = ""
    measured: list[tuple] = field(default_factory=list)
    stages: list[tuple] = field(default_factory=list)


def _measure_armcost(plan: Plan, cal: _Calibration, concurrent: int) -> _ArmCost:
    """Time one emulated ARM cost run where the scenario asks for ARM cost."""
    from deckmark.errors import MissingToolError

    sc = plan.scenario
    if not sc.armcost.enabled:
        return _ArmCost("not asked for (armcost.enabled is false)")
    units = _armcost_units(plan)
    if not units:
        return _ArmCost("not asked for (no libapriltag configuration, or no frame with the marker, to emulate)")
    from .armcost.budget import parse_budget
    from .armcost.cost import frame_costs
    from .armcost.toolchain import build

    first_layout = sc.layouts[0].name
    candidates = [(c, dc) for c, dc in zip(plan.configs, plan.detector_configs) if dc.detector == "apriltag"]
    c, dc = next(((c, dc) for c, dc in candidates if c.layout == first_layout), candidates[0])
    common = max(units, key=lambda r: units[r])
    res = min(cal.images, key=lambda r: abs(r[0] * r[1] - common[0] * common[1]))
    try:
        budget = parse_budget(sc.armcost.budget, source=f"{sc.source or sc.name}: armcost.budget")
        t0 = time.perf_counter()
        build()
        built_s = time.perf_counter() - t0
        t0 = time.perf_counter()
        # not from the cache: the figure is the cost of a run not done yet
        frame_costs([cal.images[res]], dc, budget, use_cache=False, timeout_s=sc.armcost.timeout_s)
        run_s = time.perf_counter() - t0
    except MissingToolError as exc:
        return _ArmCost(f"not measured: the emulated toolchain is not available ({exc.message})")
    except DeckmarkError as exc:
        return _ArmCost(f"not measured: the emulated run failed ({exc})")
    item = f"{c.layout} configuration {c.index}"
    out = _ArmCost("measured")
    out.measured = [("armcost build", "ARM detector build (none when cached)", None, None, 1, built_s),
                    ("armcost", item, res[0], res[1], 1, run_s)]
    out.stages.append(("armcost build", "ARM detector build (none when cached)", None, None, 1, built_s, False, 1.0))
    n_all = sum(units.values())
    for r in sorted(units, key=lambda r: (r[0] * r[1], r)):
        t, scaled = _scaled({res[0] * res[1]: run_s}, r[0] * r[1])
        stages_item = f"{n_all} emulated frame(s) of {len(candidates)} libapriltag configuration(s)"
        out.stages.append(("armcost", stages_item, r[0], r[1], units[r], t, scaled, float(concurrent)))
    out.note = (f"armcost: one emulated A33 run (QEMU count of the ARM build, scheduled on its cores) of {item} on the "
                f"{res[0]}x{res[1]} calibration frame, not from the cache: {_duration(run_s)}; counted for each "
                f"emulated frame of every libapriltag configuration ({sc.armcost.frames_per_config} per configuration; "
                f"a part that emulates two shares one set-up, so a little less); the ARM build, timed apart: "
                f"{_duration(built_s)}")
    return out


def estimate_wall_time(plan: Plan, *, spp: int | None = None, workers: int | None = None) -> TimingEstimate:
    """Measure this machine's rates on a few frames of ``plan`` and scale them to the whole run.

    Parameters
    ----------
    plan : Plan
    spp : int or "auto", optional
        Samples per pixel of the renders (as ``run_scenario``'s ``spp``; default the
        scenario's, else each scene's ``render.spp``); ``"auto"`` is measured first (a note says
        what it chose) and the calibration frames rendered at the count it gives.
    workers : int, optional
        Worker threads of the local cluster (``--workers``); default one per core, as
        ``bench.sweep.dask_client``.

    Returns
    -------
    TimingEstimate

    Notes
    -----
    Renders run one at a time (Mitsuba uses every core for one frame, ``sweep.render_task``),
    so their times add up. Detections and emulated ARM runs run ``workers`` at a time, but no
    more than the cores hold: a detector with ``nthreads`` threads counts for that many cores.
    The stages are added, since they share the cores; matching, pose estimation and writing
    the tables are not timed (they are small beside rendering).
    """
    cores = os.cpu_count() or 1
    workers = workers or cores
    sc = plan.scenario
    spp = spp if spp is not None else sc.spp
    auto_note = None
    if spp == "auto" or (spp is None and plan.scenes and all(s.render.spp == "auto" for s in plan.scenes)):
        # measured as the run will (bench.sweep._spp_by_noise), not kept: the run measures it again
        from deckmark.render.frame import choose_spp

        t0 = time.perf_counter()
        positives = [s for f, s in zip(plan.frames, plan.scenes) if not f.is_negative]
        choice = choose_spp(positives or plan.scenes[:1], None, target=sc.target_noise_ratio)
        spp = choice.spp
        auto_note = (f"spp auto: {choice.spp} spp keeps the Monte Carlo noise at {choice.noise_ratio:.3f} of the "
                     f"sensor's (target {choice.target_noise_ratio:g}), from pilot renders of {', '.join(choice.probes)} "
                     f"that took {_duration(time.perf_counter() - t0)} here (once per run, not in the stages below)")
    resolutions = [_resolution(s) for s in plan.scenes]
    by_size = sorted(set(resolutions), key=lambda r: (r[0] * r[1], r))
    calib = _calibration_resolutions(resolutions)
    cal = _render_calibration(plan, calib, spp)
    detect_s, setup_s = _time_detectors(plan, cal)
    parallel = min(workers, cores)
    arm = _measure_armcost(plan, cal, parallel)

    startup = f"Mitsuba variant {cal.variant}"
    measured = [("start-up", startup, None, None, 1, cal.startup_s)]
    measured += [("render", f"{w}x{h}", w, h, 1, cal.render_s[w * h]) for w, h in calib]
    stages = [("start-up", startup, None, None, 1, cal.startup_s, False, 1.0)]
    for w, h in by_size:
        t, scaled = _scaled(cal.render_s, w * h)
        stages.append(("render", f"{w}x{h}", w, h, resolutions.count((w, h)), t, scaled, 1.0))
    builds = _detector_builds(plan, workers)
    for c, dc, per_pixels, built, n_builds in zip(plan.configs, plan.detector_configs, detect_s, setup_s, builds):
        item = f"{c.layout} configuration {c.index}"
        measured += [("detect", item, w, h, DETECT_REPEATS, per_pixels[w * h]) for w, h in calib]
        measured.append(("detector set-up", item, None, None, 1, built))
        stages.append(("detector set-up", item, None, None, n_builds, built, False, float(parallel)))
        # a detector on nthreads threads takes that many cores of the pool
        concurrent = max(1.0, min(float(workers), cores / min(int(dc.nthreads), cores)))
        indices = plan.frames_of(c.layout)
        for w, h in by_size:
            n = sum(1 for i in indices if resolutions[i] == (w, h))
            if n:
                t, scaled = _scaled(per_pixels, w * h)
                stages.append(("detect", item, w, h, n, t, scaled, concurrent))
    measured += arm.measured
    stages += arm.stages

    measured_df = pd.DataFrame(measured, columns=["stage", "item", "width_px", "height_px", "repeats", "time_s"])
    stages_df = pd.DataFrame(stages, columns=["stage", "item", "width_px", "height_px", "units", "time_per_unit_s",
                                              "scaled", "concurrent"])
    stages_df["units"] = stages_df["units"].astype(int)
    for df in (measured_df, stages_df):
        for col in ("width_px", "height_px"):  # no resolution for start-up, set-up and the build
            df[col] = df[col].astype("Int64")
    stages_df["total_s"] = stages_df["units"] * stages_df["time_per_unit_s"] / stages_df["concurrent"]

    others = len(by_size) - len(calib)
    notes = [f"render: {len(calib)} calibration frame(s) rendered now at {cal.spp} spp, one per camera resolution "
             f"({'; '.join(cal.picked)}), each timed whole (scene, Mitsuba, sensor, files) after Mitsuba's start-up "
             f"(timed apart)" + (f"; the other {others} resolution(s) scaled by pixel count" if others > 0 else "")
             + "; frames without a marker counted at the same rate",
             f"detect: each of the {len(plan.configs)} configuration(s) built (set-up, timed apart: "
             f"{_span(pd.Series(setup_s))}) and run {DETECT_REPEATS} times on each calibration frame, the median kept: "
             f"{_span(pd.Series([t for d in detect_s for t in d.values()]))} a frame"]
    if auto_note:
        notes.insert(0, auto_note)
    if arm.note:
        notes.append(arm.note)
    notes.append(f"machine: {cores} core(s), {_machine_cpu()}; the local cluster: {workers} worker thread(s) in one "
                 f"process (one per core unless --workers), renders one at a time on every core, detections and "
                 f"emulated runs {workers} at a time, no more than the cores hold")
    notes.append("the stages are added (they share the cores); matching, pose estimation and writing the tables are "
                 "not timed; frames or ARM results already cached are not redone, so a rerun takes less")
    return TimingEstimate(measured=measured_df, stages=stages_df, total_s=float(stages_df["total_s"].sum()),
                          cores=cores, workers=workers, armcost=arm.status, notes=tuple(notes))


# -- the report --------------------------------------------------------------------------------

@dataclass(frozen=True)
class PlanReport:
    """What ``deckmark bench --plan`` prints.

    Attributes
    ----------
    scenario : str
        The scenario's name.
    source : str or None
        Its file.
    positives_per_layout, negatives : int
        Frames with the marker per layout, and frames without.
    grid_points, negative_grid_points : int
        Points of the positives' and the negatives' grids.
    design : str
        How the frames sample the grids, in words.
    spp : int or None
        Samples per pixel asked for (None: each scene's ``render.spp``).
    counts : FrameCounts
    timing : TimingEstimate or None
        None when not measured (``measure=False``).
    """

    scenario: str
    source: str | None
    positives_per_layout: int
    negatives: int
    grid_points: int
    negative_grid_points: int
    design: str
    spp: int | None
    counts: FrameCounts
    timing: TimingEstimate | None


def describe_design(n: int, sizes: Sequence[int], what: str) -> str:
    """How ``n`` frames sample a grid of ``sizes`` (see ``scenario_run.grid_design``), in words."""
    G = math.prod(int(m) for m in sizes)
    full, left = divmod(int(n), G)
    if n == 0:
        return f"no {what}"
    shape = " x ".join(str(m) for m in sizes) if sizes else "no grid"
    text = f"{n} {what} over {G} grid point(s) ({shape}): "
    if left == 0:
        return text + f"every point {full} time(s)"
    taken = f"the grid {full} time(s) and " if full else ""
    return text + (f"{taken}{left} distinct point(s) chosen from the seed so that each axis's values get "
                   f"frames evenly (within one)")


def plan_report(scenario: Scenario, *, spp: int | None = None, workers: int | None = None,
                measure: bool = True) -> PlanReport:
    """Expand ``scenario`` (resized already: ``Scenario.with_frames``), count it and time it here.

    Parameters
    ----------
    scenario : Scenario
    spp : int or "auto", optional
        Samples per pixel (``--spp``), overriding the scenario's.
    workers : int, optional
        Worker threads of the local cluster (``--workers``); default one per core.
    measure : bool
        Render the calibration frames and time the stages (False: counts only).

    Returns
    -------
    PlanReport

    Raises
    ------
    DeckmarkError
        For a bad ``spp`` or ``workers`` (naming the option), or a scenario whose frames or
        configurations do not validate (``build_plan``).
    """
    if spp is not None and spp != "auto" and (isinstance(spp, bool) or not isinstance(spp, int) or spp < 1):
        raise DeckmarkError(f"expected a positive whole number of samples per pixel or 'auto', got {spp!r}",
                            source="--spp")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise DeckmarkError(f"expected a positive number of worker threads, got {workers!r}", source="--workers")
    plan = build_plan(scenario)
    spp = spp if spp is not None else scenario.spp
    counts = frame_counts(plan)
    sizes = [len(v) for v in scenario.sweep.grid.values()]
    neg_sizes = [len(v) for v in scenario.negatives.grid.values()]
    design = describe_design(scenario.positive_frames_per_layout, sizes, "frame(s) per layout")
    if scenario.negatives.frames:
        design += "; " + describe_design(scenario.negatives.frames, neg_sizes, "negative frame(s)")
    timing = estimate_wall_time(plan, spp=spp, workers=workers) if measure else None
    return PlanReport(scenario=scenario.name, source=scenario.source,
                      positives_per_layout=scenario.positive_frames_per_layout, negatives=scenario.negatives.frames,
                      grid_points=math.prod(sizes), negative_grid_points=math.prod(neg_sizes), design=design,
                      spp=spp, counts=counts, timing=timing)


def _duration(seconds: float) -> str:
    if not math.isfinite(seconds):
        return "?"
    if seconds < 1:
        return f"{1000 * seconds:.3g} ms"
    if seconds < 60:
        return f"{seconds:.3g} s"
    minutes, sec = divmod(round(seconds), 60)
    if minutes < 60:
        return f"{minutes} min {sec:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


def _short(text: str, width: int = 72) -> str:
    return text if len(text) <= width else text[:width - 3] + "..."


def _text_table(rows: list[list[str]], header: list[str], right: Sequence[bool]) -> list[str]:
    """Rows of text as aligned columns (numbers right, words left), indented two spaces."""
    widths = [max(len(h), *(len(r[k]) for r in rows)) if rows else len(h) for k, h in enumerate(header)]

    def line(cells: list[str]) -> str:
        return "  " + "  ".join(c.rjust(w) if r else c.ljust(w) for c, w, r in zip(cells, widths, right)).rstrip()

    return [line(header)] + [line(r) for r in rows]


def _range_bins_are_the_grid(bins: pd.DataFrame) -> bool:
    """Whether the range bins are the values of a ``pose.range_m`` grid axis, frame for frame."""
    ranges = bins[bins["axis"] == RANGE_AXIS]
    axis = bins[(bins["axis"] == "pose.range_m") & (bins["frames"] > 0)]
    if ranges.empty or len(ranges) != len(axis):
        return False
    try:
        values = sorted(zip(axis["bin"].astype(float), axis["frames"]))
    except ValueError:  # a value with its unit written out ("3 m"): shown apart
        return False
    return all(math.isclose(v, float(c), abs_tol=10.0 ** -RANGE_DECIMALS) and n == m
               for (v, n), c, m in zip(values, ranges["bin"], ranges["frames"]))


def _bins_lines(bins: pd.DataFrame) -> list[str]:
    w50, w90 = _width_column(0.5), _width_column(0.9)
    same = _range_bins_are_the_grid(bins)
    rows = []
    for _, r in bins.iterrows():
        if r["axis"] == RANGE_AXIS:
            if same:
                continue
            centre = float(r["bin"])
            value = (f"{centre:.4g} m" if r["range_lo_m"] == r["range_hi_m"]
                     else f"{centre:.4g} m ({r['range_lo_m']:.4g}-{r['range_hi_m']:.4g} m)")
        else:
            value = _short(f"[{int(r['bin_index'])}] {r['bin']}")
        empty = r["frames"] == 0
        rows.append([str(r["axis"]), value, str(int(r["frames"])),
                     "-" if empty else f"{100 * r[w50]:.0f}", "-" if empty else f"{100 * r[w90]:.0f}",
                     f"fewer than {MIN_FRAMES}: no verdict" if r["below_min_frames"] else ""])
    out = _text_table(rows, ["axis", "bin", "frames", "width p=0.5", "p=0.9", ""],
                      [False, False, True, True, True, False])
    if same:
        out.append(f"  ({RANGE_AXIS}: the range bins are the values of pose.range_m above)")
    return out


def _span(values: pd.Series) -> str:
    lo, hi = float(values.min()), float(values.max())
    return _duration(lo) if math.isclose(lo, hi, rel_tol=0.05) else f"{_duration(lo)} - {_duration(hi)}"


def format_plan(report: PlanReport) -> str:
    """The plan as text: frames, bins with their interval widths, the wall time and how it was measured."""
    c = report.counts
    lay = c.layouts
    pos = lay[~lay["is_negative"]]
    lines = [f"deckmark bench --plan: {report.scenario}" + (f" ({report.source})" if report.source else ""),
             f"{int(lay['frames'].sum())} frames to render ({report.positives_per_layout} per layout x {len(pos)} "
             f"layout(s), {report.negatives} without a marker), {int(lay['scored'].sum())} frame x configuration "
             f"pairs to score, {'spp ' + str(report.spp) if report.spp else 'spp of each scene'}",
             f"sampling: {report.design}", "", "frames per layout:"]
    lines += _text_table([[str(r.layout), str(r.frames), str(r.configurations), str(r.scored), str(r.bins),
                           str(r.bins_below_min_frames)] for r in lay.itertuples()],
                         ["layout", "frames", "configurations", "frame x config", "bins", f"bins < {MIN_FRAMES}"],
                         [False, True, True, True, True, True])
    lines += ["", f"frames per bin, and the expected width of the {100 * CONFIDENCE:g} % Clopper-Pearson interval "
                  f"of a rate measured on them (recall, detection, false positives per frame), in percentage points, "
                  f"at a rate of 0.5 (the widest) and 0.9:"]
    # layouts with the same frames per bin are shown once
    groups: dict[str, list[str]] = {}
    tables: dict[str, pd.DataFrame] = {}
    for name in lay["layout"]:
        b = c.bins[c.bins["layout"] == name].drop(columns=["layout"]).reset_index(drop=True)
        key = b.to_json()
        groups.setdefault(key, []).append(name)
        tables[key] = b
    for key, names in groups.items():
        b = tables[key]
        if names == [NEGATIVE]:
            title = "frames without a marker (scored by every configuration)"
        elif len(names) == 1:
            title = f"layout {names[0]}"
        else:
            title = f"{len(names)} layouts, the same frames each: {', '.join(names)}"
        lines += ["", f"  {title}"]
        if b.empty:
            lines.append("    (no frames)")
        else:
            lines += ["  " + line for line in _bins_lines(b)]
    short = c.bins[c.bins["below_min_frames"]]
    lines += ["", (f"{len(short)} of {len(c.bins)} bins hold fewer than {MIN_FRAMES} frames: no verdict rests on them"
                   if len(short) else f"every bin holds at least {MIN_FRAMES} frames")]
    t = report.timing
    if t is not None:
        lines += ["", f"estimated wall time on this machine: {_duration(t.total_s)} "
                      f"({t.cores} core(s), {t.workers} worker thread(s) of the local cluster)"]
        rows = []
        for stage, per in t.stages.groupby("stage", sort=False):
            scaled = " (some scaled)" if per["scaled"].any() else ""
            rows.append([str(stage), str(int(per["units"].sum())), _span(per["time_per_unit_s"]) + scaled,
                         f"{per['concurrent'].min():g}", _duration(float(per["total_s"].sum()))])
        lines += _text_table(rows, ["stage", "units", "time per unit", "at once", "total"],
                             [False, True, False, True, True])
        lines.append(f"  ARM cost: {t.armcost}")
        lines += ["", "how it was measured:"] + [f"  - {n}" for n in t.notes]
    return "\n".join(lines)


def plan_to_dict(report: PlanReport) -> dict[str, Any]:
    """The plan as JSON-ready data: the tables as lists of records (NaN as null)."""
    def records(df: pd.DataFrame) -> list[dict]:
        def plain(v: Any) -> Any:
            if v is pd.NA or (isinstance(v, float) and not math.isfinite(v)):
                return None
            return v.item() if isinstance(v, np.generic) else v

        return [{k: plain(v) for k, v in row.items()} for row in df.to_dict(orient="records")]

    out: dict[str, Any] = {
        "scenario": report.scenario, "source": report.source, "positive_frames_per_layout": report.positives_per_layout,
        "negative_frames": report.negatives, "grid_points": report.grid_points,
        "negative_grid_points": report.negative_grid_points, "design": report.design, "spp": report.spp,
        "confidence": CONFIDENCE, "min_frames": MIN_FRAMES, "rates": list(RATES),
        "layouts": records(report.counts.layouts), "bins": records(report.counts.bins), "timing": None}
    t = report.timing
    if t is not None:
        out["timing"] = {"total_s": t.total_s, "cores": t.cores, "workers": t.workers, "armcost": t.armcost,
                         "notes": list(t.notes), "stages": records(t.stages), "measured": records(t.measured)}
    return out
