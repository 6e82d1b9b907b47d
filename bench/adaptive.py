"""``deckmark bench --until-decided``: frames added where the decision is still open.

A *point* is one point of the scenario's sweep grid (its random parameters drawn anew for
every frame). Per detector configuration, a point's decision is its recall against the
scenario's ``summary.recall_threshold``: ``meets`` / ``fails`` when the 95 % Clopper-Pearson
interval lies wholly above / below it, ``open`` when it straddles it or the point holds fewer
than ``stats.MIN_FRAMES`` frames (:func:`point_states`). A point is open when any
configuration's decision there is.

The run starts with the scenario as given (or ``--frames``), written into ``OUT`` as any
run. Each round then adds frames to every open point: as many again as it holds, at least
up to ``MIN_FRAMES``, cut down evenly when the frame budget (positive frames per layout,
all rounds together) would be exceeded. A point's top-up is a scenario of its own, the grid
cut to that point, no negatives, its seed drawn from the scenario's seed, the round and the
point (:func:`topup_scenario`), run into ``OUT/rounds/<round>-<point>/`` with its frames
cached in ``OUT/frames``. It stops when no point is open, the budget is spent, or
``MAX_ROUNDS`` have run. Then ``OUT``'s tables hold the rows of every round and
``OUT/adaptive.json`` lists the rounds, the frames each point received and why.

The rounds follow from the results so far, which every round caches: an interrupted run, run
again with the same arguments, takes the same rounds and finds them done.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from deckmark import stats
from deckmark.errors import DeckmarkError
from deckmark.scenario import Scenario, load_scenario
from deckmark.store import write_json

from . import results
from .scenario_run import _grid_points, build_plan, frame_seed, grid_design

MAX_ROUNDS = 12
_TOPUP_STREAM = 100  # seed streams of the top-ups: apart from the frames' (0, 1) and the design's (8, 9)


@dataclass
class RoundRun:
    """One run of the adaptive loop: the base run (point None) or a point's top-up."""

    round: int
    point: int | None
    frames: int           # positive frames per layout it added
    tables: dict[str, pd.DataFrame]
    point_of_frame: dict[str, int]  # frame_id -> grid point, positives only


def grid_axes(sc: Scenario) -> list[tuple[str, list[Any]]]:
    return [(name, list(values)) for name, values in sc.sweep.grid.items()]


def topup_scenario(sc: Scenario, point: int, frames: int, round_: int) -> Scenario:
    """The scenario cut to one grid point: ``frames`` new positive frames per layout, no negatives."""
    data = sc.model_dump(mode="python")
    axes = grid_axes(sc)
    index = np.unravel_index(point, tuple(len(v) for _, v in axes)) if axes else ()
    data["sweep"]["grid"] = {name: [values[int(i)]] for (name, values), i in zip(axes, index)}
    data["frames"] = int(frames)
    data["negatives"]["frames"] = 0
    data["seed"] = frame_seed(sc.seed, _TOPUP_STREAM + round_, point)
    return Scenario.model_validate(data)


def _points_of(sc: Scenario, tables: dict[str, pd.DataFrame], point: int | None) -> dict[str, int]:
    """frame_id -> grid point for the positive frames of one run (``point``: a top-up's)."""
    fr = tables["frames"]
    pos = fr[~fr["is_negative"].astype(bool)].drop_duplicates("frame_id")
    if point is not None:
        return {fid: point for fid in pos["frame_id"]}
    plan = build_plan(sc)
    design = grid_design([len(v) for _, v in grid_axes(sc)], sc.positive_frames_per_layout, sc.seed, 0)
    # frame_index is the frame's place in the plan; the plan's index its place in its layout
    return {fid: int(design[plan.frames[int(i)].index]) for fid, i in zip(pos["frame_id"], pos["frame_index"])}


def point_states(frames: pd.DataFrame, point_of_frame: dict[str, int], threshold: float) -> pd.DataFrame:
    """Per (layout, config_id, point): frames, detected, recall with its interval, and ``state``."""
    pos = frames[~frames["is_negative"].astype(bool)].copy()
    pos["point"] = pos["frame_id"].map(point_of_frame)
    pos = pos[pos["point"].notna()]
    g = pos.groupby(["layout", "config_id", "point"], observed=True)["array_detected"]
    out = g.agg(frames="size", detected="sum").reset_index()
    out["point"] = out["point"].astype(int)
    out["detected"] = out["detected"].astype(int)
    out = stats.with_rate_interval(out, "detected", "frames", "recall")
    state = np.where(out["recall_lo"] >= threshold, "meets", np.where(out["recall_hi"] < threshold, "fails", "open"))
    out["state"] = np.where(out["frames"] < stats.MIN_FRAMES, "open", state)
    return out


def _allocate(want: dict[int, int], left: int) -> dict[int, int]:
    """``want`` frames per point, cut down evenly to ``left`` in all (each open point keeps one at least)."""
    total = sum(want.values())
    if total <= left:
        return dict(want)
    if left <= 0:
        return {}
    points = sorted(want)
    if left < len(points):
        return {p: 1 for p in points[:left]}
    scale = left / total
    give = {p: max(1, int(math.floor(want[p] * scale))) for p in points}
    spare = left - sum(give.values())
    for p in sorted(points, key=lambda q: -want[q]):
        if spare <= 0:
            break
        if give[p] < want[p]:
            give[p] += 1
            spare -= 1
    return give


def run_until_decided(scenario: Scenario | str | Path, out_dir: str | Path, *, frame_budget: int,
                      frames: int | None = None, negatives: int | None = None, spp: int | None = None,
                      scheduler: str | None = None, workers: int | None = None, progress: bool = True,
                      client: Any = None) -> dict[str, Any]:
    """Run a scenario, then add frames where the decision is open until decided or the budget is spent.

    Parameters
    ----------
    scenario : Scenario or path
    out_dir : path
        As for ``run_scenario``; gets ``adaptive.json`` and ``rounds/`` too.
    frame_budget : int
        Positive frames per layout over all rounds, the first run's included.
    frames, negatives, spp, scheduler, workers, progress, client
        As for ``run_scenario`` (``frames``: the first run's size).

    Returns
    -------
    dict
        What ``adaptive.json`` holds: ``decided``, ``reason``, ``frames_per_layout``,
        ``rounds`` (per top-up: round, point, grid values, frames, why) and ``open_points``.
    """
    from .sweep import dask_client, run_scenario, write_tables

    sc = scenario if isinstance(scenario, Scenario) else load_scenario(scenario)
    if frames is not None or negatives is not None:
        sc = sc.with_frames(frames, negatives)
    if isinstance(frame_budget, bool) or not isinstance(frame_budget, int) or frame_budget < 1:
        raise DeckmarkError(f"expected a positive number of frames, got {frame_budget!r}", source="--frame-budget")
    if frame_budget < sc.positive_frames_per_layout:
        raise DeckmarkError(f"the first run alone takes {sc.positive_frames_per_layout} frames per layout, more than "
                            f"the budget of {frame_budget}; expected a budget of at least that (or a smaller --frames)",
                            source="--frame-budget")
    if not sc.layouts or sc.positive_frames_per_layout == 0:
        raise DeckmarkError("expected a scenario with frames with the marker: nothing to decide without them",
                            source=sc.source or "scenario", field="frames")
    out_dir = Path(out_dir)
    threshold = float(sc.summary.recall_threshold)
    axes = grid_axes(sc)
    points = _grid_points(sc.sweep.grid)
    kw = dict(spp=spp, progress=progress)

    def one(c: Any) -> dict[str, Any]:
        base = run_scenario(sc, out_dir, client=c, **kw)
        runs = [RoundRun(0, None, sc.positive_frames_per_layout, base.tables, _points_of(sc, base.tables, None))]
        used = sc.positive_frames_per_layout
        log: list[dict[str, Any]] = []
        reason = ""
        for round_ in range(1, MAX_ROUNDS + 1):
            point_of = {fid: p for r in runs for fid, p in r.point_of_frame.items()}
            frames_all = pd.concat([r.tables["frames"] for r in runs], ignore_index=True)
            states = point_states(frames_all, point_of, threshold)
            open_ = states[states["state"] == "open"]
            if open_.empty:
                reason = f"decided: every point meets or fails {100 * threshold:g} % recall for every configuration"
                break
            held = states.groupby("point")["frames"].min()
            want = {int(p): int(max(stats.MIN_FRAMES - held[p], held[p])) for p in sorted(open_["point"].unique())}
            give = _allocate(want, frame_budget - used)
            if not give:
                reason = f"frame budget of {frame_budget} per layout spent with {len(want)} point(s) still open"
                break
            for p, n in give.items():
                top = topup_scenario(sc, p, n, round_)
                sub = out_dir / "rounds" / f"{round_}-{p}"
                res = run_scenario(top, sub, client=c, frames_dir=out_dir, **kw)
                runs.append(RoundRun(round_, p, n, res.tables, _points_of(top, res.tables, p)))
                why = open_[open_["point"] == p]
                log.append({"round": round_, "point": p, "grid": _plain(points[p]), "frames": n,
                            "folder": str(sub.relative_to(out_dir)),
                            "open_because": [f"{r.layout} {r.config_id[:8]}: recall {r.detected}/{r.frames}"
                                             f" [{r.recall_lo:.3f}, {r.recall_hi:.3f}]"
                                             for r in why.itertuples()]})
            used += sum(give.values())
        else:
            reason = f"stopped after {MAX_ROUNDS} rounds with points still open"
        tables = {name: pd.concat([r.tables[name] for r in runs], ignore_index=True) for name in results.PART_TABLES}
        tables = {name: results.normalize(name, t) for name, t in tables.items()}
        write_tables(out_dir, sc, tables)
        point_of = {fid: p for r in runs for fid, p in r.point_of_frame.items()}
        final = point_states(tables["frames"], point_of, threshold)
        still = sorted(int(p) for p in final.loc[final["state"] == "open", "point"].unique())
        record = {"decided": not still, "reason": reason, "frame_budget": frame_budget,
                  "frames_per_layout": used, "recall_threshold": threshold, "min_frames": stats.MIN_FRAMES,
                  "grid_axes": [name for name, _ in axes], "rounds": log, "open_points": still,
                  "points": [{"point": int(r.point), "layout": r.layout, "config_id": r.config_id,
                              "frames": int(r.frames), "detected": int(r.detected), "recall": float(r.recall),
                              "recall_lo": float(r.recall_lo), "recall_hi": float(r.recall_hi), "state": r.state}
                             for r in final.itertuples()]}
        write_json(out_dir / "adaptive.json", record)
        return record

    if client is not None:
        return one(client)
    with dask_client(scheduler, workers=workers, log_path=out_dir / "dask.log") as c:
        return one(c)


def _plain(values: dict[str, Any]) -> dict[str, Any]:
    """Grid values as JSON can hold them (a camera or wave mapping stays a mapping)."""
    out = {}
    for k, v in values.items():
        out[k] = v if isinstance(v, (int, float, str, bool, type(None), dict, list)) else str(v)
    return out
