"""Where thesis-hover's Monte Carlo noise comes from: its ratio to the sensor's noise with parts switched off.

Each line renders the scene twice (two seeds) at the same spp and prints ``samples.noise_ratio``
(rms of the difference / sqrt 2 over the rms of the sensor's noise, at the metered exposure), and
the share of the noise's energy inside the marker's board (where the print's edges are) and on
the sea, from the full scene's shape ids.

    .venv/bin/python bench/speed/noise_sources.py [--width 640 --height 480 --spp 16]
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

import numpy as np  # noqa: E402

SCENE = Path(__file__).resolve().parents[2] / "scenarios" / "render" / "thesis-hover.yaml"


def _pair(spec, spp):
    from deckmark.render.frame import render_radiance
    from deckmark.render.geometry import scene_geometry

    geo = scene_geometry(spec)
    a, _ = render_radiance(spec, geo, spp)
    # the sampler's seed alone: the world's (deck grain, wave phases) stays (frame.measured_noise_ratio)
    b, _ = render_radiance(spec.model_copy(update={"seed": spec.seed + 7919, "world_seed": spec.world_rng_seed}), geo, spp)
    return a, b, geo


def main(argv=None) -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--spp", type=int, default=16)
    p.add_argument("--range-m", type=float, default=3.0)
    a = p.parse_args(argv)
    from deckmark.render import environment as env
    from deckmark.render import load_scene
    from deckmark.render.samples import noise_ratio
    from deckmark.render.variant import ensure_variant

    ensure_variant(None)
    base = {"camera.width_px": a.width, "camera.height_px": a.height, "pose.range_m": a.range_m}
    cases = [
        ("full scene", {}),
        ("sky uniform (no Perez envmap)", {"sky.model": "uniform"}),
        ("sea diffuse (no rough dielectric)", {"sea.surface": "diffuse"}),
        ("sky uniform + sea diffuse", {"sky.model": "uniform", "sea.surface": "diffuse"}),
        ("sea water without its wave normal map", {"sea.waves": False}),
        ("sea water, calm (wind 0 m/s)", {"sea.wind_speed_mps": 0.0}),
        ("no marker (no print edges)", {"marker": None}),
        ("no sun (sky only)", {"sun.irradiance_w_m2": 0.0}),
    ]
    print(f"thesis-hover at {a.range_m:g} m, {a.width}x{a.height}, {a.spp} spp, load {os.getloadavg()[0]:.2f}; "
          f"Mitsuba's path integrator (one emitter per vertex), then the full scene with deckpath")
    from deckmark.render import integrator

    full = None
    wanted = integrator.wanted
    integrator.wanted = lambda *args: False      # the table of parts is Mitsuba's path's
    try:
        for label, over in cases:
            spec = load_scene(SCENE, overrides={**base, **over})
            x, y, geo = _pair(spec, a.spp)
            r = noise_ratio(x, y, spec, geo.exposure_s)
            if full is None:
                full = (x, y, spec, geo)
            print(f"  {label:<40} ratio {r:.3f}")
        # path's one pick between the sun and the sky: the sky's share of the emitter samples
        saved = env.SUN_SAMPLING_WEIGHT
        for w in (1.0, 10.0, 100.0):
            env.SUN_SAMPLING_WEIGHT = w
            spec = load_scene(SCENE, overrides=base)
            x, y, geo = _pair(spec, a.spp)
            print(f"  {'sun sampling weight ' + format(w, 'g') + ' (1e4 today)':<40} ratio "
                  f"{noise_ratio(x, y, spec, geo.exposure_s):.3f}")
        env.SUN_SAMPLING_WEIGHT = saved
    finally:
        integrator.wanted = wanted
    spec = load_scene(SCENE, overrides=base)
    x, y, geo = _pair(spec, a.spp)
    print(f"  {'full scene, deckpath (every light sampled)':<40} ratio {noise_ratio(x, y, spec, geo.exposure_s):.3f}")
    # where the full scene's noise lies: relative energy of (a - b) by region of the image
    x, y, spec, geo = full
    d2 = (x - y) ** 2
    mean = (x + y) / 2
    rel = d2 / np.maximum(mean, 1e-6) ** 2
    bright = mean > np.percentile(mean, 99.5)
    print(f"  the brightest 0.5 % of pixels hold {d2[bright].sum() / d2.sum():.1%} of the squared difference; "
          f"median relative noise {np.sqrt(np.median(rel) / 2):.4f}")


if __name__ == "__main__":
    main()
