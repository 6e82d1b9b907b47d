"""Scenario files: what the bench renders, which detectors it runs, and what it sweeps.

A scenario is YAML (or a mapping) validated here, before anything is rendered. It does not
know the render's scene fields: it names a base scene (a render scene file, or a mapping)
and changes it only through *dotted overrides* (``pose.range_m: 2.0``) that the render
stage validates against its own specification. This keeps the spine free of any area.

Structure (every field but ``name``, ``scene`` and ``layouts`` has a default)::

    name: range-sweep                  # names the results; letters, digits, '-', '_'
    description: ...
    seed: 1                            # every frame's seed derives from it
    scene: ../render/base.yaml         # base render scene, relative to this file, or a mapping
    overrides: {camera.preset: jevois-60deg}  # dotted overrides applied to every frame
    spp: 16                            # samples per pixel; auto: chosen once per run from pilot renders
                                       # (null: each scene's render.spp)
    target_noise_ratio: 0.4            # with spp auto: Monte Carlo over sensor noise (rms, dimensionless)
    layouts:                           # the markers compared; each has its own frames
      - name: thesis-48h12
        scene: {marker.array: thesis_48h12_24in}   # a value may be a whole section (a mapping)
        detector: {family: "tagCustom48h12[0-3]"}
        grid: {bits_corrected: [0, 1, 2]}   # optional; replaces detectors.grid for this layout
    sweep:                             # positive frames, per layout
      grid: {pose.range_m: [1, 2, 4]}  # Cartesian product, in the order written
      random:                          # drawn per frame from the frame's seed
        pose.azimuth_deg: {uniform: [0, 360]}
        pose.range_m: {log_uniform: [0.5, 5]}
        sun.elevation_deg: {choice: [20, 45, 70]}
      samples: 2                       # frames per grid point (0: no positive frames)
    frames: null                       # positive frames per layout (null: grid points x samples; --frames N)
    negatives:                         # frames without a marker, shared by every layout
      frames: 0
      scene: {marker: null}
      grid: {}
      random: {}
    detectors:                         # configurations run on every frame of their layout
      base: {quad_decimate: 2.0}
      grid: {bits_corrected: [0, 2]}
      random: {quad_sigma: {uniform: [0, 1.5]}}   # a random sample of configurations, seeded
      samples: 1                       # random configurations per grid point
    pose_methods: [largest_tag, joint]  # also joint_tracked; [] scores detection only
    armcost: {enabled: false, frames_per_config: 10, budget: "48hz,256mb", timeout_s: 300}  # emulated frames per
                                       # configuration, dealt over the ranges: a rate needs 10 (deckmark.stats.MIN_FRAMES)
    summary: {range_bins_m: null, recall_threshold: 0.95}
    part_frames: 8                     # frames per result part (the unit of resumption;
                                       # joint_tracked follows the frames within a part)
    reference: {}                      # free-form values to compare with (e.g. a thesis table)

``n`` frames over a grid of ``G`` points sample it stratified, never truncated: the whole
grid ``n // G`` times (for ``n`` a multiple of ``G``, frame ``i`` takes grid point
``floor(i * G / n)``), and the ``n % G`` frames left over at distinct points chosen from the
seed so that every value of every axis gets as many frames as the others of its axis, within
one. So a smaller ``--frames`` still spans every axis (5 frames over 5 cameras x 5 ranges
hold every camera and every range once) and a larger one repeats points with fresh random
draws and seeds (``deckmark.bench.scenario_run.grid_design``). Paths in overrides
(``*.json``, ``*.yaml``) resolve against the scenario file's folder.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, BeforeValidator, ConfigDict, Field, StrictInt, ValidationError, field_validator, model_validator

from .errors import DeckmarkError
from .limits import MAX_FRAMES_PER_LAYOUT, MAX_NEGATIVE_FRAMES, MAX_SAMPLES_PER_PIXEL, SEED_MAX
from .store import read_mapping

_NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_DOTTED = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")

POSE_METHODS = ("largest_tag", "joint", "joint_tracked")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


def _check_dotted(mapping: dict[str, Any], what: str) -> dict[str, Any]:
    for key in mapping:
        if not isinstance(key, str) or not _DOTTED.match(key):
            raise ValueError(f"{what} key {key!r} is not a dotted field name like 'pose.range_m'")
    return mapping


class RandomParam(_Strict):
    """One randomly drawn scene parameter: exactly one of the distributions."""

    uniform: tuple[float, float] | None = None
    log_uniform: tuple[float, float] | None = None
    choice: list[Any] | None = None

    @model_validator(mode="after")
    def _one(self) -> "RandomParam":
        given = [k for k in ("uniform", "log_uniform", "choice") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError("give exactly one of uniform: [low, high], log_uniform: [low, high], choice: [...]")
        for key in ("uniform", "log_uniform"):
            bounds = getattr(self, key)
            if bounds is not None:
                lo, hi = bounds
                if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
                    raise ValueError(f"{key} bounds must be finite with low <= high, got {list(bounds)}")
                if key == "log_uniform" and lo <= 0:
                    raise ValueError(f"log_uniform bounds must be positive, got {list(bounds)}")
        if self.choice is not None and not self.choice:
            raise ValueError("choice needs at least one value")
        return self

    @property
    def kind(self) -> str:
        return next(k for k in ("uniform", "log_uniform", "choice") if getattr(self, k) is not None)


def _grid_values(grid: dict[str, list[Any]], what: str) -> dict[str, list[Any]]:
    _check_dotted(grid, what)
    for key, values in grid.items():
        if not isinstance(values, list) or not values:
            raise ValueError(f"{what} '{key}' needs a non-empty list of values")
    return grid


class Sweep(_Strict):
    grid: dict[str, list[Any]] = Field(default_factory=dict)
    random: dict[str, RandomParam] = Field(default_factory=dict)
    samples: int = Field(default=1, ge=0)  # 0: no positive frames (a negatives-only scenario)

    @field_validator("grid")
    @classmethod
    def _grid(cls, v):
        return _grid_values(v, "sweep.grid")

    @field_validator("random")
    @classmethod
    def _random(cls, v):
        return _check_dotted(v, "sweep.random")

    @model_validator(mode="after")
    def _disjoint(self) -> "Sweep":
        both = sorted(set(self.grid) & set(self.random))
        if both:
            raise ValueError(f"{both} are both in grid and random; sweep each parameter one way")
        return self

    @property
    def grid_points(self) -> int:
        return math.prod(len(v) for v in self.grid.values()) if self.grid else 1


class Negatives(_Strict):
    frames: int = Field(default=0, ge=0, le=MAX_NEGATIVE_FRAMES)
    scene: dict[str, Any] = Field(default_factory=lambda: {"marker": None})
    grid: dict[str, list[Any]] = Field(default_factory=dict)
    random: dict[str, RandomParam] = Field(default_factory=dict)

    @field_validator("scene")
    @classmethod
    def _scene(cls, v):
        return _check_dotted(v, "negatives.scene")

    @field_validator("grid")
    @classmethod
    def _grid(cls, v):
        return _grid_values(v, "negatives.grid")

    @field_validator("random")
    @classmethod
    def _random(cls, v):
        return _check_dotted(v, "negatives.random")

    @property
    def sweep(self) -> Sweep:
        return Sweep(grid=self.grid, random=self.random, samples=1)


class Layout(_Strict):
    name: str
    scene: dict[str, Any] = Field(default_factory=dict)
    detector: dict[str, Any] = Field(default_factory=dict)
    grid: dict[str, list[Any]] | None = None

    @field_validator("name")
    @classmethod
    def _name(cls, v):
        if not _NAME.match(v):
            raise ValueError(f"layout name {v!r} may hold only letters, digits, '-', '_' and '.'")
        return v

    @field_validator("scene")
    @classmethod
    def _scene(cls, v):
        return _check_dotted(v, "layout scene")

    @field_validator("grid")
    @classmethod
    def _grid(cls, v):
        return None if v is None else _grid_values(v, "layout grid")


class Detectors(_Strict):
    base: dict[str, Any] = Field(default_factory=dict)
    grid: dict[str, list[Any]] = Field(default_factory=dict)
    random: dict[str, RandomParam] = Field(default_factory=dict)
    samples: int = Field(default=1, ge=1)   # random configurations per grid point

    @field_validator("grid")
    @classmethod
    def _grid(cls, v):
        return _grid_values(v, "detectors.grid")

    @model_validator(mode="after")
    def _disjoint(self) -> "Detectors":
        both = sorted(set(self.grid) & set(self.random))
        if both:
            raise ValueError(f"{both} are both in grid and random; sweep each parameter one way")
        if self.samples > 1 and not self.random:
            raise ValueError("samples > 1 repeats identical configurations without random parameters")
        return self


class ArmCost(_Strict):
    enabled: bool = False
    frames_per_config: int = Field(default=10, ge=0)
    budget: str = "48hz,256mb"
    timeout_s: float = Field(default=300.0, gt=0)


class Summary(_Strict):
    range_bins_m: list[float] | None = None
    recall_threshold: float = Field(default=0.95, gt=0, le=1)

    @field_validator("range_bins_m")
    @classmethod
    def _bins(cls, v):
        if v is not None:
            if len(v) < 2 or any(not (b >= 0 and math.isfinite(b)) for b in v) or sorted(v) != v or len(set(v)) != len(v):
                raise ValueError("range_bins_m must be at least two increasing, finite, non-negative edges in metres")
        return v


def _spp_value(v):
    """A whole number of samples per pixel, or ``auto``: one message for both (not a union's two)."""
    if v is None or v == "auto":
        return v
    if isinstance(v, bool) or not isinstance(v, int) or not 1 <= v <= MAX_SAMPLES_PER_PIXEL:
        raise ValueError(f"expected a whole number of samples per pixel from 1 to {MAX_SAMPLES_PER_PIXEL} or 'auto'")
    return v


class Scenario(_Strict):
    """A validated scenario. ``source`` is the file it came from (paths resolve against it)."""

    name: str
    description: str = ""
    seed: StrictInt = Field(default=0, ge=0, le=SEED_MAX)   # 32-bit, else it aliases; `true` is not 1
    scene: str | dict[str, Any]
    overrides: dict[str, Any] = Field(default_factory=dict)
    spp: Annotated[int | Literal["auto"] | None, BeforeValidator(_spp_value)] = None
    # with spp auto: the Monte Carlo noise's rms over the sensor's noise's rms (dimensionless) the
    # chosen sample count keeps under (render.samples.NOISE_RATIO, the 0.4)
    target_noise_ratio: float = Field(default=0.4, gt=0.0, le=10.0)
    layouts: list[Layout] = Field(min_length=1)
    sweep: Sweep = Field(default_factory=Sweep)
    negatives: Negatives = Field(default_factory=Negatives)
    detectors: Detectors = Field(default_factory=Detectors)
    pose_methods: list[Literal["largest_tag", "joint", "joint_tracked"]] = Field(
        default_factory=lambda: ["largest_tag", "joint"])
    armcost: ArmCost = Field(default_factory=ArmCost)
    summary: Summary = Field(default_factory=Summary)
    part_frames: int = Field(default=8, ge=1)
    frames: int | None = Field(default=None, ge=1, le=MAX_FRAMES_PER_LAYOUT)
    reference: dict[str, Any] = Field(default_factory=dict)
    source: str | None = None

    @field_validator("name")
    @classmethod
    def _name(cls, v):
        if not _NAME.match(v):
            raise ValueError(f"scenario name {v!r} may hold only letters, digits, '-', '_' and '.'")
        return v

    @field_validator("overrides")
    @classmethod
    def _overrides(cls, v):
        return _check_dotted(v, "overrides")

    @model_validator(mode="after")
    def _layouts(self) -> "Scenario":
        names = [layout.name for layout in self.layouts]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"layout names must be unique; repeated: {dupes}")
        if "negatives" in names:
            raise ValueError("the layout name 'negatives' is reserved for the frames without a marker")
        # the grid's size is a product: bound it before anything is expanded (deckmark/limits.py)
        if self.frames is None and self.sweep.grid_points * self.sweep.samples > MAX_FRAMES_PER_LAYOUT:
            raise ValueError(f"the sweep asks for {self.sweep.grid_points:,} grid points x {self.sweep.samples} "
                             f"samples = {self.sweep.grid_points * self.sweep.samples:,} frames per layout; "
                             f"expected at most {MAX_FRAMES_PER_LAYOUT:,} (set frames: to sample the grid)")
        for layout in self.layouts:
            grid = self.detectors.grid if layout.grid is None else layout.grid
            clash = sorted(set(layout.detector) & (set(grid) | set(self.detectors.random)))
            if clash:
                raise ValueError(f"layout '{layout.name}' fixes detector field(s) {clash} that the detector sweep "
                                 "also varies; set them in one place")
        return self

    # -- derived ---------------------------------------------------------------------------
    @property
    def base_dir(self) -> Path:
        return Path(self.source).resolve().parent if self.source else Path.cwd()

    def resolve(self, value: str | Path) -> Path:
        """A path named in the scenario, relative to the scenario file's folder."""
        path = Path(value)
        return path if path.is_absolute() else self.base_dir / path

    @property
    def positive_frames_per_layout(self) -> int:
        """Positive frames per layout: ``frames`` if set, else grid points x samples."""
        return self.frames if self.frames is not None else self.sweep.grid_points * self.sweep.samples

    def with_frames(self, frames: int | None = None, negatives: int | None = None) -> "Scenario":
        """The scenario resized (``--frames`` positive frames per layout, ``--negatives``).

        The frames sample the grid stratified, as the module's docstring says: a count that is
        not a multiple of the grid still spans every value of every axis it can.
        """
        data = self.model_dump(mode="python")
        if frames is not None:
            if isinstance(frames, bool) or not isinstance(frames, int) or not 1 <= frames <= MAX_FRAMES_PER_LAYOUT:
                raise DeckmarkError(f"expected a number of frames from 1 to {MAX_FRAMES_PER_LAYOUT:,}, got {frames!r}",
                                    source="--frames")
            data["frames"] = frames
        if negatives is not None:
            if isinstance(negatives, bool) or not isinstance(negatives, int) or not 0 <= negatives <= MAX_NEGATIVE_FRAMES:
                raise DeckmarkError(f"expected 0 to {MAX_NEGATIVE_FRAMES:,} negative frames, got {negatives!r}",
                                    source="--negatives")
            data["negatives"]["frames"] = negatives
        return Scenario.model_validate(data)

    def to_dict(self) -> dict[str, Any]:
        """The validated content (what the results are hashed on), without ``source``."""
        return self.model_dump(mode="json", exclude={"source"})


def _field_of(loc: tuple) -> str:
    return ".".join(str(part) for part in loc) if loc else ""


def load_scenario(path_or_dict: str | Path | dict[str, Any], *, source: str | None = None) -> Scenario:
    """Load and validate a scenario file (YAML) or mapping.

    Parameters
    ----------
    path_or_dict : str, Path or dict
        A scenario YAML file, or its content as a mapping.
    source : str, optional
        What to name in errors (and resolve paths against) when given a mapping.

    Returns
    -------
    Scenario

    Raises
    ------
    DeckmarkError
        Naming the file and the field, for a missing file, bad YAML, an unknown or wrongly
        typed field.
    """
    if isinstance(path_or_dict, dict):
        data, src = dict(path_or_dict), source
    else:
        src = str(path_or_dict)
        data = read_mapping(path_or_dict, what="scenario")
    if "source" in data:
        raise DeckmarkError("'source' is set by the loader, not by the file", source=src, field="source")
    if "trajectory" in data:
        raise DeckmarkError("a sequence scenario (a trajectory, not a grid of frames); run it with "
                            "'deckmark sequence', not 'deckmark bench'", source=src, field="trajectory")
    try:
        return Scenario.model_validate({**data, "source": src})
    except ValidationError as exc:
        first = exc.errors()[0]
        field = _field_of(first["loc"])
        message = first["msg"]
        if first["type"] == "extra_forbidden":
            message = "unknown field"
        elif first["type"] == "missing":
            message = "missing; this field is required"
        if first["type"] not in ("value_error",) and "input" in first and first["type"] != "missing":
            message += f" (got {first['input']!r})"
        raise DeckmarkError(message.removeprefix("Value error, "), source=src, field=field or None) from None
