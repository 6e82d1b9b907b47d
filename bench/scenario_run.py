"""A scenario expanded into frames x detector configurations: the bench's plan.

Pure expansion first (:func:`frame_plans`, :func:`config_plans`: dictionaries of dotted
overrides and detector settings, deterministic from the scenario and its seed), then
:func:`build_plan` turns them into render scene specs and :class:`DetectorConfig` objects,
validating every one of them before anything is rendered or written.

Frame ``i`` of every layout gets the same grid point, random draws and seed, so layouts are
compared on identical conditions; only the marker differs. Negative frames (no marker) are
rendered once and scored by every configuration of every layout.
"""

from __future__ import annotations

import copy
import itertools
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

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


def sweep_overrides(sweep: Sweep, n: int, seed: int, stream: int) -> list[dict[str, Any]]:
    """``n`` override dicts over a sweep: grid point ``floor(i * G / n)`` plus random draws and a seed."""
    points = _grid_points(sweep.grid)
    G = len(points)
    out = []
    for i in range(n):
        frame_rng_seed = frame_seed(seed, stream, i)
        rng = np.random.default_rng(frame_rng_seed)
        values = dict(points[(i * G) // n])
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
