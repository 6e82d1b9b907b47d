"""What the deck's map and the things on or over the marker cost a frame, against the base frame.

The scene is ``scenarios/render/thesis-hover-seastate5.yaml`` (the AR0135's 125-degree lens, the
deck moving in sea state 5). The base has a plain deck and nothing on the marker; each variant
adds one thing: the deck's map (worn non-skid with markings), a chain, a deck fitting, a
person's shadow. The variants are rendered in turn, round after round, so a change in the
machine's load falls on all of them alike; the first round warms up (and fills the map and
person caches, as the first frame of a sweep or sequence does) and is not counted. Timed: the
scene dictionary, ``mi.load_dict`` and ``mi.render`` (``frame.render_radiance``). Then, apart,
the pieces a frame pays for when nothing is cached: drawing the map at 4 mm and box-averaged
(``deck.deck_reflectance_map``), the pixel footprint that picks the level
(``deck.prefilter_level``) and placing the person (``deck._place_person``).

Prints each variant's median and its ratio to the base's, and the load before and after.

Run: ``.venv/bin/python bench/speed/deck_speed.py [--reps N] [--width W --height H]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "scenarios" / "render" / "thesis-hover-seastate5.yaml"
PLAIN = {"deck.material": "plain", "deck.markings": [], "deck.wear": 0.0}
VARIANTS = {
    "base": PLAIN,
    "deck map": {"deck.material": "non-skid", "deck.markings": ["circle", "lines"], "deck.wear": 0.15},
    "chain": {**PLAIN, "marker.occlusion": {"kind": "chain", "fraction": 0.2}},
    "fitting": {**PLAIN, "marker.occlusion": {"kind": "fitting", "fraction": 0.2}},
    "person-shadow": {**PLAIN, "marker.occlusion": {"kind": "person-shadow", "fraction": 0.2}},
}


def _load() -> str:
    a, b, c = os.getloadavg()
    return f"{a:.2f} {b:.2f} {c:.2f} ({os.cpu_count()} cores)"


def _median_ms(fn, reps: int) -> float:
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts) * 1000


def main() -> None:
    ap = argparse.ArgumentParser(description="Cost of the deck map and the marker's occluders against the base frame.")
    ap.add_argument("--reps", type=int, default=5, help="timed rounds (after one warm-up round); default 5")
    ap.add_argument("--width", type=int, default=640, help="frame width, px (default 640)")
    ap.add_argument("--height", type=int, default=480, help="frame height, px (default 480)")
    args = ap.parse_args()

    from deckmark.render import deck
    from deckmark.render.geometry import scene_geometry
    # run as a script from bench/speed/, its neighbour's timing loop is importable
    from render_features_speed import interleaved_medians, print_against_base
    from deckmark.render.load import load_scene
    from deckmark.render.variant import ensure_variant

    variant = ensure_variant(None)
    print(f"load before: {_load()}")
    size = {"camera.width_px": args.width, "camera.height_px": args.height}
    specs = {name: load_scene(SCENE, overrides={**size, **o}) for name, o in VARIANTS.items()}
    geos = {name: scene_geometry(s) for name, s in specs.items()}
    print_against_base(SCENE, specs, interleaved_medians(specs, args.reps, geos), args.reps, variant,
                       (args.width, args.height))

    s, g = specs["deck map"], geos["deck map"]
    level = deck.prefilter_level(s, g)
    print("uncached pieces (medians):")
    print(f"  deck map at 4 mm          {_median_ms(lambda: deck.deck_reflectance_map(s), args.reps):7.1f} ms")
    print(f"  deck map at level 3       {_median_ms(lambda: deck.deck_reflectance_map(s, 3), args.reps):7.1f} ms")
    print(f"  prefilter level ({level})       {_median_ms(lambda: deck.prefilter_level(s, g), args.reps):7.1f} ms")
    p, gp = specs["person-shadow"], geos["person-shadow"]
    print(f"  placing the person        {_median_ms(lambda: deck._place_person(p, gp), args.reps):7.1f} ms")
    print(f"load after: {_load()}")


if __name__ == "__main__":
    main()
