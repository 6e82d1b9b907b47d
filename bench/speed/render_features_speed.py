"""What each of the render's maritime features costs a frame, against the base frame, side by side.

The scene is ``scenarios/render/thesis-hover-seastate5.yaml`` (the AR0135's 125-degree lens,
the deck moving in sea state 5, a worn non-skid deck with markings). The base is the same
frame without the features: a matte sea, a uniform sky, a plain deck. Each variant adds one:
the sea as water without and with its waves, Perez's clear sky, the deck's map (non-skid,
markings, wear), a chain on the marker; the last has them all. The variants are rendered in
turn, round after round, so a change in the machine's load falls on all of them alike; the
first round warms up and is not counted. Timed: the scene dictionary, ``mi.load_dict`` and
``mi.render`` (``frame.render_radiance``). Prints each variant's median and its ratio to the
base's.

Run: ``.venv/bin/python bench/speed/render_features_speed.py [--reps N] [--width W --height H]``.
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "scenarios" / "render" / "thesis-hover-seastate5.yaml"
PLAIN = {"sea.surface": "diffuse", "sky.model": "uniform", "deck.material": "plain", "deck.markings": [],
         "deck.wear": 0.0}
VARIANTS = {
    "base": PLAIN,
    "water, flat": {**PLAIN, "sea.surface": "water", "sea.waves": False},
    "water, waves": {**PLAIN, "sea.surface": "water"},
    "Perez sky": {**PLAIN, "sky.model": "perez"},
    "deck map": {**PLAIN, "deck.material": "non-skid", "deck.markings": ["circle", "lines"], "deck.wear": 0.15},
    "chain on marker": {**PLAIN, "marker.occlusion": {"fraction": 0.2}},
    "all of them": {"marker.occlusion": {"fraction": 0.2}},
}


def interleaved_medians(specs: dict, reps: int, geos: dict | None = None) -> dict[str, float]:
    """Median seconds of ``frame.render_radiance`` per named scene, the scenes rendered in turn,
    round after round (the first round warms up and is not counted)."""
    from deckmark.render.frame import render_radiance
    from deckmark.render.geometry import scene_geometry

    geos = geos or {name: scene_geometry(s) for name, s in specs.items()}
    times: dict[str, list[float]] = {name: [] for name in specs}
    for rnd in range(reps + 1):
        for name, s in specs.items():
            t0 = time.perf_counter()
            render_radiance(s, geos[name], s.render.spp)
            if rnd:
                times[name].append(time.perf_counter() - t0)
    return {name: statistics.median(ts) for name, ts in times.items()}


def print_against_base(scene: Path, specs: dict, medians: dict[str, float], reps: int, variant: str,
                       size_px: tuple[int, int]) -> None:
    """Each scene's median (ms) and its ratio to the one named ``base``."""
    print(f"{scene.name}, {size_px[0]}x{size_px[1]}, {specs['base'].render.spp} spp, {variant}, "
          f"medians of {reps} rounds")
    width = max(len(name) for name in medians)
    for name, med in medians.items():
        print(f"  {name:{width}s} {med * 1000:8.0f} ms   {med / medians['base']:5.2f}x the base")


def main() -> None:
    ap = argparse.ArgumentParser(description="Cost of each render feature against the base frame (medians).")
    ap.add_argument("--reps", type=int, default=5, help="timed rounds (after one warm-up round); default 5")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    args = ap.parse_args()

    from deckmark.render.load import load_scene
    from deckmark.render.variant import ensure_variant

    variant = ensure_variant(None)
    size = {"camera.width_px": args.width, "camera.height_px": args.height}
    specs = {name: load_scene(SCENE, overrides={**size, **o}) for name, o in VARIANTS.items()}
    print_against_base(SCENE, specs, interleaved_medians(specs, args.reps), args.reps, variant,
                       (args.width, args.height))

if __name__ == "__main__":
    main()
