"""A scenario expanded into frames x detector configurations: the bench's plan.

Pure expansion first (:func:`frame_plans`, :func:`config_plans`: dictionaries of dotted
overrides and detector settings, deterministic from the scenario and its seed), then
:func:`build_plan` turns them into render scene specs and :class:`DetectorConfig` objects,
validating every one of them before anything is rendered or written.

Frame ``i`` of every layout gets the same grid point, random draws and seed, so layouts are
compared on identical conditions; only the marker differs. Negative frames (no marker) are
rendered once and scored by every configuration of every layout.

Sampling the grid (:func:`grid_design`): ``n`` frames over a grid of ``G`` points take the
whole grid ``n // G`` times, each point's frames next to each other in the grid's order
(for ``n`` a multiple of ``G`` this is frame ``i`` at point ``floor(i * G / n)``, the design
of earlier versions, so their cached frames stay valid); the ``n % G`` frames left over go to
distinct points chosen so that every value of every axis gets as many frames as any other
of its axis, within one (:func:`balanced_points`). A smaller ``--frames`` therefore still
spans every axis: 5 frames over 5 cameras x 5 ranges hold each camera and each range once.
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from deckmark.errors import DeckmarkError
from deckmark.scenario import RandomParam, Scenario, Sweep
from deckmark.store import content_hash

PLAN_VERSION = "bench-plan/1"
NEGATIVE = "negatives"  # the pseudo-layout of frames without a marker


@dataclass(frozen=True)
class FramePlan:
    """One frame to render: its place in the scenario and the overrides that make it."""

    layout: str                # layout name, or NEGATIVE
    index: int                 # position within its layout (or among the negatives)
    overrides: dict[str, Any]  # dotted overrides of the base scene, seed included
    is_negative: bool

    @property
    def key(self) -> str:
        return f"{self.layout}/{self.index}"


@dataclass(frozen=True)
class ConfigPlan:
    """One detector configuration of one layout."""

    layout: str
    settings: dict[str, Any]   # DetectorConfig fields as the scenario gives them
    index: int                 # position among the layout's configurations


@dataclass
class Plan:
    """Everything a run does, validated."""

    scenario: Scenario
    frames: list[FramePlan]
    scenes: list[Any]                      # render SceneSpec per frame, same order
    configs: list[ConfigPlan]
    detector_configs: list[Any]            # DetectorConfig per config, same order
    config_ids: list[str]

    def frames_of(self, layout: str) -> list[int]:
        """Indices (into ``frames``) a configuration of ``layout`` scores: its own, then the negatives."""
        return [i for i, f in enumerate(self.frames) if f.layout == layout or f.is_negative]


def _grid_points(grid: dict[str, list[Any]]) -> list[dict[str, Any]]:
    if not grid:
        return [{}]
    keys = list(grid)
    return [dict(zip(keys, values)) for values in itertools.product(*(grid[k] for k in keys))]


def _draw(param: RandomParam, rng: np.random.Generator) -> Any:
    if param.kind == "uniform":
        lo, hi = param.uniform
        return float(rng.uniform(lo, hi))
    if param.kind == "log_uniform":
        lo, hi = param.log_uniform
        return float(math.exp(rng.uniform(math.log(lo), math.log(hi))))
    return param.choice[int(rng.integers(len(param.choice)))]


def frame_seed(scenario_seed: int, stream: int, index: int) -> int:
    """The seed of frame ``index`` of stream 0 (positives) or 1 (negatives), a 31-bit integer."""
    return int(np.random.SeedSequence([int(scenario_seed) & 0xFFFFFFFF, stream, index]).generate_state(1)[0] >> 1)


# Streams of the scenario's seed that choose the leftover grid points (positives, negatives):
# apart from the per-frame streams 0-2, so the design never shares a draw with a frame.
_DESIGN_STREAM = 8


def balanced_points(sizes: Sequence[int], count: int, rng: np.random.Generator) -> np.ndarray:
    """``count`` distinct points of a grid, every axis's values used as evenly as possible.

    Parameters
    ----------
    sizes : sequence of int
        Number of values of each axis (each at least 1); the grid has ``prod(sizes)`` points.
    count : int
        Points wanted, ``0 <= count <= prod(sizes)``.
    rng : numpy.random.Generator
        Chooses the axis order of the construction and which values of each axis get the
        extra point when ``count`` is not a multiple of the axis's size.

    Returns
    -------
    ndarray of int, shape (count, len(sizes))
        Value indices, one row per point. Rows are distinct; along each axis every value is
        used ``floor(count / size)`` or ``ceil(count / size)`` times, so every value is used
        once ``count >= size``; the values used one time more are spread evenly over the
        axis (a stratified draw with a random offset, as in a Latin hypercube).

    Notes
    -----
    The grid is walked in an order in which, for every axis, each aligned run of ``size``
    consecutive steps visits each of its values once; the first ``count`` steps are taken.
    Axis ``a_s`` (in construction order, ``H_s`` the product of the first ``s`` sizes and
    ``L_s = lcm(H_(s-1), size_s)``) has value ``(j_s + j_s // L_s) mod size_s`` at step ``j``,
    with ``j_s = j mod H_s``. Over one run of ``L_s`` steps the pair (earlier axes, axis
    ``a_s``) takes ``L_s`` distinct values (Chinese remainder theorem), and the shift
    ``j_s // L_s`` moves each later run onto pairs not yet visited, so the walk visits every
    point once. The values are then relabelled per axis, which keeps both properties.
    """
    sizes = [int(m) for m in sizes]
    if any(m < 1 for m in sizes):
        raise ValueError(f"expected every axis to hold at least one value, got sizes {sizes}")
    total = math.prod(sizes)
    if not 0 <= count <= total:
        raise ValueError(f"expected 0 <= count <= {total} grid points, got {count}")
    k = len(sizes)
    points = np.zeros((count, k), dtype=np.int64)
    if count == 0 or k == 0:
        return points
    j = np.arange(count, dtype=np.int64)
    before = 1  # H_(s-1): points of the axes already placed
    for axis in rng.permutation(k):
        m = sizes[axis]
        run = math.lcm(before, m)
        js = j % (before * m)
        points[:, axis] = (js + js // run) % m
        before *= m
    for axis, m in enumerate(sizes):
        # relabel: the values that hold one point more than the others go to evenly spaced
        # value indices, the rest at random
        used = np.bincount(points[:, axis], minlength=m)
        extra = np.flatnonzero(used > used.min()) if used.max() > used.min() else np.zeros(0, dtype=np.int64)
        label = np.empty(m, dtype=np.int64)
        if extra.size:
            spread = np.floor((np.arange(extra.size) + rng.uniform()) * m / extra.size).astype(np.int64)
            label[extra] = rng.permutation(spread)
            rest_labels = np.setdiff1d(np.arange(m), spread)
        else:
            rest_labels = np.arange(m)
        rest = np.setdiff1d(np.arange(m), extra)
        label[rest] = rng.permutation(rest_labels)
        points[:, axis] = label[points[:, axis]]
    return points


def grid_design(sizes: Sequence[int], n: int, seed: int, stream: int) -> np.ndarray:
    """The grid point of each of ``n`` frames, as flat indices in the grid's (product) order.

    Parameters
    ----------
    sizes : sequence of int
        Number of values of each grid axis, in the order written (the last varies fastest).
    n : int
        Frames.
    seed : int
        The scenario's seed; with ``stream`` it chooses the leftover points.
    stream : int
        0 for the positive frames, 1 for the negatives.

    Returns
    -------
    ndarray of int, shape (n,)
        Non-decreasing: the grid ``n // G`` times (``G = prod(sizes)``) and ``n % G`` distinct
        points from :func:`balanced_points`, each point's frames together. For ``n`` a
        multiple of ``G``, frame ``i`` is at point ``floor(i * G / n)``.
    """
    G = math.prod(int(m) for m in sizes)
    full, left = divmod(int(n), G)
    per_point = np.full(G, full, dtype=np.int64)
    if left:
        rng = np.random.default_rng(np.random.SeedSequence([int(seed) & 0xFFFFFFFF, _DESIGN_STREAM + stream, 0]))
        extra = balanced_points(sizes, left, rng)
        per_point[np.ravel_multi_index(tuple(extra.T), tuple(int(m) for m in sizes))] += 1
    return np.repeat(np.arange(G, dtype=np.int64), per_point)


def sweep_overrides(sweep: Sweep, n: int, seed: int, stream: int) -> list[dict[str, Any]]:
    """``n`` override dicts over a sweep: a grid point (:func:`grid_design`), random draws and a seed.

    Parameters
    ----------
    sweep : Sweep
    n : int
        Frames.
    seed : int
        The scenario's seed.
    stream : int
        0 for the positive frames, 1 for the negatives: frame ``i``'s seed is
        :func:`frame_seed` ``(seed, stream, i)``, and its random draws come from that seed.

    Returns
    -------
    list of dict
        Dotted overrides, one per frame: the grid axes' values, the random parameters and ``seed``.
    """
    points = _grid_points(sweep.grid)
    design = grid_design([len(v) for v in sweep.grid.values()], n, seed, stream)
    out = []
    for i in range(n):
        frame_rng_seed = frame_seed(seed, stream, i)
        rng = np.random.default_rng(frame_rng_seed)
        values = dict(points[design[i]])
        for name in sorted(sweep.random):
            values[name] = _draw(sweep.random[name], rng)
        values["seed"] = frame_rng_seed
        out.append(values)
    return out


def frame_plans(scenario: Scenario) -> list[FramePlan]:
    """Every frame the scenario renders: each layout's positives, then the negatives."""
    n = scenario.positive_frames_per_layout
    positives = sweep_overrides(scenario.sweep, n, scenario.seed, 0)
    plans = []
    for layout in scenario.layouts:
        for i, values in enumerate(positives):
            plans.append(FramePlan(layout.name, i, copy.deepcopy({**scenario.overrides, **layout.scene, **values}),
                                   False))
    neg = scenario.negatives
    for i, values in enumerate(sweep_overrides(neg.sweep, neg.frames, scenario.seed, 1)):
        plans.append(FramePlan(NEGATIVE, i, copy.deepcopy({**scenario.overrides, **neg.scene, **values}), True))
    return plans


def config_plans(scenario: Scenario) -> list[ConfigPlan]:
    """Every detector configuration, per layout: ``detectors.base`` + the layout's fields + each
    grid point (+ ``samples`` random draws per grid point when ``detectors.random`` is given).

    The random draws are the same for every layout (stream 2 of the scenario's seed).
    """
    det = scenario.detectors
    plans = []
    for layout in scenario.layouts:
        grid = det.grid if layout.grid is None else layout.grid
        j = 0
        for point in _grid_points(grid):
            for sample in range(det.samples if det.random else 1):
                drawn = {}
                if det.random:
                    rng = np.random.default_rng(frame_seed(scenario.seed, 2, j))
                    drawn = {name: _draw(det.random[name], rng) for name in sorted(det.random)}
                plans.append(ConfigPlan(layout.name, {**det.base, **layout.detector, **point, **drawn}, j))
                j += 1
    return plans


def layout_config_id(layout: str, detector_config: Any) -> str:
    """A configuration's id: the detector settings' hash together with the layout it runs on."""
    return content_hash("bench-config/1", layout, detector_config.to_dict())


def build_plan(scenario: Scenario) -> Plan:
    """Expand and validate: every scene through the render's ``load_scene``, every detector config.

    Raises
    ------
    DeckmarkError
        Naming the scenario file and the frame or configuration that is wrong, before any
        rendering.
    """
    from deckmark.render import load_scene  # bench may import render

    from .detect.config import DetectorConfig
    from .detect.registry import check_config

    src = scenario.source or f"scenario {scenario.name}"
    if scenario.armcost.enabled:
        # checked with the rest, not after every frame has rendered
        from .armcost.budget import parse_budget

        try:
            parse_budget(scenario.armcost.budget, source=src)
        except DeckmarkError as exc:
            raise DeckmarkError(exc.message, source=src, field="armcost.budget") from None
    frames = frame_plans(scenario)
    if not frames:
        raise DeckmarkError("the scenario expands to no frames", source=src, field="sweep")
    base = scenario.scene
    if isinstance(base, str):
        base_path = scenario.resolve(base)
        if not base_path.is_file():
            raise DeckmarkError(f"no such render scene file {str(base_path)!r}", source=src, field="scene")
        base = base_path
    scenes = []
    for f in frames:
        # a copy: the render's override step may write into section values given as mappings
        overrides = {k: _resolve_value(scenario, v) for k, v in copy.deepcopy(f.overrides).items()}
        try:
            scenes.append(load_scene(base, overrides=overrides))
        except DeckmarkError as exc:
            where = "negatives" if f.is_negative else f"layouts[{f.layout}]"
            if isinstance(base, Path):  # an inline scene is the scenario's own: no other file to name
                where += f", scene {exc.source}"
            raise DeckmarkError(f"frame {f.key} ({where}): {exc.message}", source=src, field=exc.field) from None
    configs = config_plans(scenario)
    dcs, ids = [], []
    for c in configs:
        try:
            dc = DetectorConfig.from_dict(dict(c.settings), source=src)
            # an unknown detector, or a decode table over the limit, is refused now, not after
            # rendering every frame
            check_config(dc)
        except DeckmarkError as exc:
            raise DeckmarkError(f"layout '{c.layout}' configuration {c.index}: {exc.message}", source=src,
                                field=f"detectors.{exc.field}" if exc.field else "detectors") from None
        dcs.append(dc)
        ids.append(layout_config_id(c.layout, dc))
    first_of: dict[str, ConfigPlan] = {}
    for c, cid in zip(configs, ids):
        if cid in first_of:
            raise DeckmarkError(f"layout '{c.layout}' configurations {first_of[cid].index} and {c.index} are "
                                "identical (e.g. a grid over a field the detector ignores); remove the repetition",
                                source=src, field="detectors.grid")
        first_of[cid] = c
    return Plan(scenario=scenario, frames=frames, scenes=scenes, configs=configs, detector_configs=dcs,
                config_ids=ids)


# Override values that name files (a marker spec, a camera file) are written relative to the
# scenario file; the render resolves relative paths against its own scene file or the working
# directory, so they are made absolute here.
_PATH_SUFFIXES = (".json", ".yaml", ".yml")


def _resolve_value(scenario: Scenario, value: Any) -> Any:
    if isinstance(value, str) and value.endswith(_PATH_SUFFIXES) and not value.startswith("/"):
        candidate = scenario.resolve(value)
        if candidate.exists():
            return str(candidate)
    return value
