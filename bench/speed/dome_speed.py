"""What drops on the camera's dome cost a frame, painted on (blur) or traced as water (refract).

Issue 15, item 6: refracting dome drops only if Mitsuba renders them within 2x the frame's
cost. For each scene, four variants: the base frame (no dome drops), the base with the thin
lens's aperture on (``camera.aperture: thin-lens``), the drops painted on (``spray.dome_drop_model:
blur``), the drops traced (``refract``, with the aperture that ``auto`` gives it), and traced
through a pinhole (sharp; to tell the refraction's noise from the defocus's). Each variant
renders at the samples per pixel that its own Monte Carlo noise needs to reach the project's
target (``samples.NOISE_RATIO``, 0.4 of the sensor's noise; ``frame.spp_for_noise_ratio``, two
seeds a count), so a variant that is noisier pays for it in samples. Then the variants render in
turn, round after round (a change in the machine's load falls on all alike; the first round
compiles the kernels and is not counted), each round a new seed, so nothing comes from the
frame cache. Timed: the whole ``render_frame`` (geometry, the scene dictionary, ``mi.load_dict``,
``mi.render``, the blur's painting, the sensor, the files). Prints each variant's spp, its noise
ratio there, its median time and its ratio to the base's (and the median of each round's ratio),
with the load average before and after; then the noise ratio over the drops' own pixels.

Scenes: ``thesis-hover-spray`` (its own ``render.max_depth`` 6, spray in the air, 4 drops of 25 px)
and ``thesis-hover`` with the same 4 drops (depth from its content: 3, and 5 with refracting drops).

Run: ``.venv/bin/python bench/speed/dome_speed.py [--reps N] [--width W --height H] [--scenes a,b]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENES = {
    "thesis-hover-spray": (ROOT / "scenarios" / "render" / "thesis-hover-spray.yaml", {}),
    "thesis-hover": (ROOT / "scenarios" / "render" / "thesis-hover.yaml",
                     {"spray": {"dome_drops": 4, "dome_drop_radius_px": 25}}),
}


def _variants(spray: dict) -> dict[str, dict]:
    drops = {k: spray[k] for k in ("dome_drops", "dome_drop_radius_px") if k in spray}
    return {
        "base": {"spray.dome_drops": 0},
        "base + aperture": {"spray.dome_drops": 0, "camera.aperture": "thin-lens"},
        "blur drops": {**{f"spray.{k}": v for k, v in drops.items()}, "spray.dome_drop_model": "blur"},
        "refract drops": {**{f"spray.{k}": v for k, v in drops.items()}, "spray.dome_drop_model": "refract"},
        # where the refracting drops' noise comes from: the same drops, sharp
        "refract, pinhole": {**{f"spray.{k}": v for k, v in drops.items()}, "spray.dome_drop_model": "refract",
                             "camera.aperture": "pinhole"},
    }


def _load() -> str:
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg()) + f" on {os.cpu_count()} cores"


def drops_noise_ratio(spec, spp: int) -> tuple[float, int]:
    """``samples.noise_ratio`` over the dome drops' pixels alone (their mask grown by the thin
    lens's blur radius at the dome), and how many pixels that is: the image's ratio averages
    the drops' noise with the rest of the frame's."""
    import math

    import cv2
    import numpy as np

    from deckmark.render.dome import after_render, blur_diameter_px
    from deckmark.render.environment import dome_drop_mask
    from deckmark.render.frame import render_radiance
    from deckmark.render.geometry import scene_geometry
    from deckmark.render.sensor import choose_exposure, dn_per_electron, electrons, noise_std_dn

    geo = scene_geometry(spec)
    a, _ = render_radiance(spec, geo, spp)
    b, _ = render_radiance(spec.model_copy(update={"seed": (spec.seed + 7919) % 2**31}), geo, spp)
    a, b = after_render(a, spec, geo), after_render(b, spec, geo)    # blur: as painted on
    grow = int(math.ceil(blur_diameter_px(spec, geo.camera, spec.spray.dome_radius_m) / 2))
    mask = dome_drop_mask(a.shape, geo.dome_drops).astype(np.uint8)
    if grow:
        mask = cv2.dilate(mask, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * grow + 1, 2 * grow + 1)))
    exposure = choose_exposure((a + b) / 2, spec, geo.exposure_s)
    g = dn_per_electron(spec, exposure.gain)
    dn_a, dn_b = electrons(a, spec, exposure.exposure_s) * g, electrons(b, spec, exposure.exposure_s) * g
    mean = (dn_a + dn_b) / 2
    seen = (mean > 2) & (mean < 250) & mask.astype(bool)
    mc = (dn_a - dn_b)[seen] / math.sqrt(2)
    sensor = np.array([noise_std_dn(m, spec, gain=exposure.gain) for m in mean[seen][::7]])
    return float(np.sqrt(np.mean(mc ** 2)) / np.sqrt(np.mean(sensor ** 2))), int(seen.sum())


def main() -> None:
    ap = argparse.ArgumentParser(description="Cost of dome drops (blur, refract) against the base frame (medians).")
    ap.add_argument("--reps", type=int, default=5, help="timed rounds (after one warm-up round); default 5")
    ap.add_argument("--width", type=int, default=640)
    ap.add_argument("--height", type=int, default=480)
    ap.add_argument("--scenes", default=",".join(SCENES), help=f"comma-separated, of {sorted(SCENES)}")
    ap.add_argument("--max-spp", type=int, default=2048, help="the noise search's ceiling; default 2048")
    args = ap.parse_args()

    from deckmark.render.dome import path_depth
    from deckmark.render.frame import render_frame, spp_for_noise_ratio
    from deckmark.render.load import load_scene
    from deckmark.render.samples import NOISE_RATIO
    from deckmark.render.scene import SceneSpec
    from deckmark.render.variant import ensure_variant

    variant = ensure_variant(None)
    size = {"camera.width_px": args.width, "camera.height_px": args.height}
    print(f"dome drops, {args.width}x{args.height}, {variant}, noise target {NOISE_RATIO}, medians of "
          f"{args.reps} rounds; {_load()}", flush=True)
    for name in args.scenes.split(","):
        path, extra = SCENES[name]
        base = load_scene(path)
        raw = base.to_dict()
        for key, value in extra.items():
            raw[key] = {**(raw.get(key) or {}), **value}
        spray = raw.get("spray") or {}
        specs: dict[str, SceneSpec] = {}
        for vname, over in _variants(spray).items():
            specs[vname] = load_scene(raw, overrides={**size, **over, "world_seed": base.world_rng_seed})
        spps: dict[str, tuple[int, float]] = {}
        for vname, s in specs.items():
            spps[vname] = spp_for_noise_ratio([s], NOISE_RATIO, max_spp=args.max_spp)
            print(f"  ({name}, {vname}: {spps[vname][0]} spp for noise {spps[vname][1]:.2f})", flush=True)
        times: dict[str, list[float]] = {v: [] for v in specs}
        with tempfile.TemporaryDirectory(prefix="dome-speed-") as out:
            for rnd in range(args.reps + 1):
                for vname, s in specs.items():
                    spp = spps[vname][0]
                    frame = s.model_copy(update={"seed": (s.seed + 1000 * (rnd + 1)) % 2**31})
                    t0 = time.perf_counter()
                    rec = render_frame(frame, out, spp=spp)
                    elapsed = time.perf_counter() - t0
                    assert rec.rendered, "a timed frame came from the cache"
                    if rnd:
                        times[vname].append(elapsed)
        ref = statistics.median(times["base"])
        depth = {v: s.render.max_depth for v, s in specs.items()}
        print(f"{name} ({path.name}{', ' + str(extra) if extra else ''}); {_load()}")
        for vname, ts in times.items():
            med = statistics.median(ts)
            spp, ratio = spps[vname]
            # each round's time over the base's in the same round: the load moves both alike
            per_round = sorted(t / b for t, b in zip(ts, times["base"]))
            print(f"  {vname:16s} {spp:3d} spp (noise {ratio:.2f}), depth {path_depth(specs[vname]):d}"
                  f"{'' if depth[vname] is None else ' (set)'}: {med * 1000:8.0f} ms   {med / ref:5.2f}x the base; "
                  f"per round {statistics.median(per_round):.2f}x (range {per_round[0]:.2f}-{per_round[-1]:.2f})",
                  flush=True)
        for vname in ("blur drops", "refract drops"):
            local, n_px = drops_noise_ratio(specs[vname], spps[vname][0])
            print(f"  {vname}: noise over the drops' {n_px} pixels alone {local:.2f} at {spps[vname][0]} spp", flush=True)


if __name__ == "__main__":
    main()
