"""The Monte Carlo noise a textured deck leaves in a frame, over the sensor's noise.

For each scene, as it is and with a plain deck (no grain, markings, wear or rust), prints the
ratio ``samples.noise_ratio`` of two renders at ``--spp`` (the rms of their difference over
the sensor's noise at the metered exposure) measured two ways:

- ``world reseeded``: the second render's ``seed`` changed and its world seed left to follow
  it, as ``frame.measured_noise_ratio`` did before: the deck's grain, wear and rust and the
  sea's wave phases are drawn anew, so a different deck counts as noise;
- ``sampler only``: ``frame.measured_noise_ratio`` as it is now, the world seed kept: only
  Mitsuba's sampler differs, which is the Monte Carlo noise.

Scenes: ``scenarios/render/thesis-hover-seastate5.yaml``, ``scenarios/render/negative-deck.yaml``
and the base scene of ``scenarios/negatives.yaml`` (its worn non-skid deck with markings and rust).

Run: ``.venv/bin/python bench/speed/deck_noise.py [--spp 16] [--width 640 --height 480]``.
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parents[2]
PLAIN = {"deck.material": "plain", "deck.markings": [], "deck.wear": 0.0, "deck.rust": 0.0}


def _scenes(size: dict) -> dict:
    from deckmark.render.load import load_scene

    neg = yaml.safe_load((ROOT / "scenarios" / "negatives.yaml").read_text())
    base = {**neg["scene"], "seed": neg["seed"]}
    out = {}
    for name, src in (("thesis-hover-seastate5", ROOT / "scenarios" / "render" / "thesis-hover-seastate5.yaml"),
                      ("negative-deck", ROOT / "scenarios" / "render" / "negative-deck.yaml"),
                      ("negatives base", base)):
        for deck, o in (("as is", {}), ("plain deck", PLAIN)):
            out[(name, deck)] = load_scene(src, overrides={**size, **o})
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description="Monte Carlo noise over sensor noise of textured-deck frames.")
    ap.add_argument("--spp", type=int, default=16, help="samples per pixel (default 16)")
    ap.add_argument("--width", type=int, default=640, help="frame width, px (default 640)")
    ap.add_argument("--height", type=int, default=480, help="frame height, px (default 480)")
    args = ap.parse_args()

    from deckmark.render.frame import measured_noise_ratio, render_radiance
    from deckmark.render.geometry import scene_geometry
    from deckmark.render.samples import noise_ratio
    from deckmark.render.variant import ensure_variant

    ensure_variant(None)
    print(f"load before: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}"
          f" ({os.cpu_count()} cores); {args.width}x{args.height}, {args.spp} spp")
    print(f"{'scene':26s} {'deck':11s} {'world reseeded':>15s} {'sampler only':>13s}")
    for (name, deck), s in _scenes({"camera.width_px": args.width, "camera.height_px": args.height}).items():
        geo = scene_geometry(s)
        a, _ = render_radiance(s, geo, args.spp)
        b, _ = render_radiance(s.model_copy(update={"seed": (s.seed + 7919) % 2**31}), geo, args.spp)
        old = noise_ratio(a, b, s, geo.exposure_s)
        print(f"{name:26s} {deck:11s} {old:15.3f} {measured_noise_ratio(s, args.spp, geo):13.3f}", flush=True)
    print(f"load after: {os.getloadavg()[0]:.2f} {os.getloadavg()[1]:.2f} {os.getloadavg()[2]:.2f}")


if __name__ == "__main__":
    main()
