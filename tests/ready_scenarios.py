"""The ready scenarios of scenarios/*.yaml, told apart: bench scenarios (a grid of frames) and
sequence scenarios (a ``trajectory:``, run by ``deckmark sequence``), and the optional extras a
bench scenario needs that are not installed here."""

from __future__ import annotations

from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[1]
ALL = sorted((ROOT / "scenarios").glob("*.yaml"))


def is_sequence(path: Path) -> bool:
    return "trajectory" in (yaml.safe_load(path.read_text()) or {})


BENCH = [p for p in ALL if not is_sequence(p)]
SEQUENCES = [p for p in ALL if is_sequence(p)]


def missing_extras(path: Path) -> list[str]:
    """The optional extras (``deckmark[napa]`` ...) whose detectors ``path`` runs and that are not installed."""
    from deckmark.bench import scenario_run as sr
    from deckmark.bench.detect.registry import detector_info
    from deckmark.scenario import load_scenario

    infos = (detector_info(c.settings.get("detector", "apriltag")) for c in sr.config_plans(load_scenario(path)))
    return sorted({info.extra for info in infos if info.extra and not info.installed})
