"""Render speed: `deckmark render` against a bare `mi.render` of the same scene, side by side.

Prints medians (seconds and frames per second) of, at 640x480:

- the base scene (thesis hover view, 3 m, camera pitched -45 deg; undistorted so that Mitsuba's
  own perspective sensor is used) through ``render_frame`` (scene building, sensor model,
  ground truth, EXR/PNG/JSON writing) and through a bare ``mi.load_dict`` + ``mi.render`` of
  the same dictionary, at 16 and 64 spp: our overhead;
- the cost of lens distortion (the Python Brown-Conrady sensor), of 3,000 spray drops and of
  haze (path-traced volume, and Koschmieder's law per pixel), relative to the base, at 16 spp;
- our own per-frame work stage by stage (sensor model, ground truth, scene dictionary, EXR,
  PNG, JSON), each beside the way it was done before where that changed (PNG row filters,
  OpenEXR's compression threads, the marker's texture rebuilt every frame), alternated in one
  run, with the files' sizes;
- the Monte Carlo noise of the default 16 spp against the sensor's own noise (shot + read), in
  8-bit numbers, from two renders with different seeds.

Run: ``.venv/bin/python bench/speed/render_speed.py [--reps N] [--variant V] [--stages-only]``.
"""

from __future__ import annotations

import argparse
import math
import statistics
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


def main() -> None:
    ap = argparse.ArgumentParser(description="Render speed of deckmark against a bare mi.render (medians).")
    ap.add_argument("--reps", type=int, default=5,
                    help="timed runs per measurement (the stage table uses 4x as many); default 5")
    ap.add_argument("--variant", default=None, help="Mitsuba variant (default: the best available here)")
    ap.add_argument("--width", type=int, default=640, help="image width in pixels (default 640)")
    ap.add_argument("--height", type=int, default=480, help="image height in pixels (default 480)")
    ap.add_argument("--stages-only", action="store_true", help="only the table of our own work by stage")
    args = ap.parse_args()

    from deckmark.render.build import scene_dict
    from deckmark.render.frame import render_frame, render_radiance
    from deckmark.render.geometry import scene_geometry
    from deckmark.render.load import load_scene
    from deckmark.render.sensor import dn_per_electron, electrons, noise_std_dn
    from deckmark.render.variant import ensure_variant

    variant = ensure_variant(args.variant)
    import drjit as dr   # after deckmark.render, which points Dr.Jit at LLVM >= 18
    import mitsuba as mi

    size = {"camera.width_px": args.width, "camera.height_px": args.height}
    hover = ROOT / "scenarios/render/thesis-hover.yaml"
    base = load_scene(hover, overrides={**size, "camera.distortion": False})
    if args.stages_only:
        stages(base, hover, size, args.reps * 4)
        return

    def bare(spec, spp):
        geo = scene_geometry(spec)
        d = scene_dict(spec, geo)
        t0 = time.perf_counter()
        scene = mi.load_dict(d)
        img = mi.render(scene, seed=spec.seed, spp=spp)
        np.array(img)
        dr.sync_thread()
        return time.perf_counter() - t0

    inner: list[tuple[float, float]] = []

    def ours(spec, spp):
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            rec = render_frame(spec, tmp, spp=spp)
            total = time.perf_counter() - t0
            inner.append((total, rec.render_s))
            return total

    def median(fn, spec, spp):
        fn(spec, spp)   # warm-up: kernel compilation
        return statistics.median(fn(spec, spp) for _ in range(args.reps))

    print(f"render speed, {args.width}x{args.height}, variant {variant}, medians of {args.reps} runs")
    print(f"{'scene':<28}{'spp':>5}{'bare mi.render s':>18}{'deckmark s':>12}{'fps':>8}{'overhead':>10}")
    base_ours = {}
    for spp in (16, 64):
        # alternate the two so background load hits both alike
        bare(base, spp), ours(base, spp)
        pairs = [(bare(base, spp), ours(base, spp)) for _ in range(args.reps)]
        b, o = statistics.median(p[0] for p in pairs), statistics.median(p[1] for p in pairs)
        base_ours[spp] = o
        print(f"{'base (thesis hover)':<28}{spp:>5}{b:>18.3f}{o:>12.3f}{1 / o:>8.2f}{(o / b - 1) * 100:>9.1f}%")
        # the same split inside each render_frame call (immune to load changing between calls)
        own = statistics.median(t - r for t, r in inner[-args.reps:])
        mits = statistics.median(r for _, r in inner[-args.reps:])
        print(f"{'  within render_frame':<28}{spp:>5}{mits:>18.3f}{'':>12}{'':>8}{own / mits * 100:>9.1f}%"
              f"   (our own {own * 1000:.0f} ms per frame)")

    drops_target = 3000
    spray_probe = load_scene(hover, overrides={**size, "camera.distortion": False, "spray.density_m3": 1.0})
    volume = scene_geometry(spray_probe).drops.volume_m3
    variants = {
        "+ distortion (AR0135 lens)": load_scene(hover, overrides=size),
        f"+ spray (~{drops_target} drops)": load_scene(hover, overrides={**size, "camera.distortion": False,
                                                                           "spray.density_m3": drops_target / volume,
                                                                           "render.max_depth": 6}),
        "+ haze (20 m, volume)": load_scene(hover, overrides={**size, "camera.distortion": False,
                                                              "haze.visibility_m": 20}),
        "+ haze (20 m, Koschmieder)": load_scene(hover, overrides={**size, "camera.distortion": False,
                                                                   "haze.visibility_m": 20, "haze.model": "koschmieder"}),
    }
    print(f"\n{'cost relative to base, 16 spp':<34}{'deckmark s':>12}{'x base':>8}")
    for name, spec in variants.items():
        o = median(ours, spec, 16)
        extra = ""
        if "spray" in name:
            extra = f"   ({len(scene_geometry(spec).drops.radii_m)} drops, max_depth 6)"
        print(f"{name:<34}{o:>12.3f}{o / base_ours[16]:>8.2f}{extra}")

    stages(base, hover, size, args.reps * 4)

    # Monte Carlo noise at the default spp against the sensor's noise, in DN.
    spec = load_scene(hover, overrides=size)
    geo = scene_geometry(spec)
    a, _ = render_radiance(spec, geo, spec.render.spp)
    b, _ = render_radiance(spec.model_copy(update={"seed": spec.seed + 1000}), geo, spec.render.spp)
    g = dn_per_electron(spec)
    dn_a, dn_b = electrons(a, spec, geo.exposure_s) * g, electrons(b, spec, geo.exposure_s) * g
    mean_dn = (dn_a + dn_b) / 2
    seen = (mean_dn > 2) & (mean_dn < 250)
    mc = np.abs(dn_a - dn_b)[seen] / math.sqrt(2)
    sensor = np.array([noise_std_dn(m, spec) for m in mean_dn[seen][::7]])
    mc_rms, sensor_rms = float(np.sqrt(np.mean(mc ** 2))), float(np.sqrt(np.mean(sensor ** 2)))
    print(f"\nMonte Carlo noise at {spec.render.spp} spp (thesis hover, {args.width}x{args.height}): "
          f"rms {mc_rms:.3f} DN; median {np.median(mc):.3f} DN; sensor noise rms {sensor_rms:.3f} DN; "
          f"ratio rms {mc_rms / sensor_rms:.3f}; pixels where it exceeds the sensor's: {np.mean(mc > np.sqrt(g * mean_dn[seen] + (g * spec.sensor.read_noise_e) ** 2)) * 100:.2f} %")


def stages(base, hover: Path, size: dict, reps: int) -> None:
    """Our own work per frame, stage by stage, now and (where it changed) before, alternated."""
    import cv2
    import OpenEXR

    from deckmark.render import build, output
    from deckmark.render.frame import render_radiance
    from deckmark.render.geometry import rng_for, scene_geometry
    from deckmark.render.groundtruth import ground_truth
    from deckmark.render.sensor import sensor_image

    geo = scene_geometry(base)
    radiance, _ = render_radiance(base, geo, 16)
    image = sensor_image(radiance, base, geo.exposure_s, rng=rng_for(base.seed, "sensor"))
    truth = output.finite({"scene": base.to_dict(), **ground_truth(base, geo)})
    output._exr_threads()    # what write_exr sets up
    threads = OpenEXR.global_thread_count()
    old_png = [cv2.IMWRITE_PNG_COMPRESSION, 1]

    def exr(n_threads):
        def run(path):
            before = OpenEXR.global_thread_count()
            OpenEXR.set_global_thread_count(n_threads)
            try:
                with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                                  {"Y": radiance}) as f:
                    f.write(str(path))
            finally:
                OpenEXR.set_global_thread_count(before)
        return run

    def png(params):
        def run(path):
            path.write_bytes(cv2.imencode(".png", image, params)[1].tobytes())
        return run

    def dict_rebuilt(_):
        build._REFLECTANCES.clear()     # the texture scaled and copied into a Bitmap again
        build.scene_dict(base, geo)

    rows = [
        ("sensor model (noise on)", "", lambda _: sensor_image(radiance, base, geo.exposure_s, rng=rng_for(1, "sensor"))),
        ("ground truth", "", lambda _: ground_truth(base, geo)),
        ("scene dictionary", "now: texture cached", lambda _: build.scene_dict(base, geo)),
        ("scene dictionary", "before: rebuilt", dict_rebuilt),
        ("EXR (ZIP, lossless)", f"now: {threads} threads", exr(threads)),
        ("EXR (ZIP, lossless)", "before: no threads", exr(0)),
        ("PNG (zlib level 1)", "now: rows unfiltered", png(output.png_params())),
        ("PNG (zlib level 1)", "before: adaptive filters", png(old_png)),
        ("JSON (ground truth)", "", lambda path: output.write_truth(path, truth)),
    ]
    times: dict[int, list[float]] = {i: [] for i in range(len(rows))}
    sizes: dict[int, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        for rep in range(reps + 1):
            for i, (_, _, fn) in enumerate(rows):   # alternated: load changes hit every row alike
                path = Path(tmp) / f"stage{i}.{rep}"
                t0 = time.perf_counter()
                fn(path)
                if rep:
                    times[i].append(time.perf_counter() - t0)
                if path.exists():
                    sizes[i] = path.stat().st_size
                    path.unlink()
    print(f"\nour own work per frame, by stage (thesis hover, {base.camera_model().width_px}x"
          f"{base.camera_model().height_px}, medians of {reps})")
    print(f"{'stage':<26}{'how':<28}{'ms':>8}{'bytes':>10}")
    now_total = 0.0
    for i, (stage, how, _) in enumerate(rows):
        ms = statistics.median(times[i]) * 1000
        if not how.startswith("before"):
            now_total += ms
        print(f"{stage:<26}{how:<28}{ms:>8.2f}{sizes.get(i, ''):>10}")
    print(f"{'sum of the stages now':<54}{now_total:>8.2f}")
    # The PNG filter choice on other content: a face-on print and a hazy frame.
    from deckmark.render.load import load_scene

    for name, overrides in (("thesis-faceon", {}), ("hover, Koschmieder haze 20 m", {"haze.visibility_m": 20,
                                                                                  "haze.model": "koschmieder"})):
        path = ROOT / "scenarios/render" / ("thesis-faceon.yaml" if name == "thesis-faceon" else hover.name)
        spec = load_scene(path, overrides={**size, **overrides})
        g = scene_geometry(spec)
        r, _ = render_radiance(spec, g, 16)
        img = sensor_image(r, spec, g.exposure_s, rng=rng_for(spec.seed, "sensor"))
        a, b = len(cv2.imencode(".png", img, output.png_params())[1]), len(cv2.imencode(".png", img, old_png)[1])
        print(f"PNG bytes, {name}: rows unfiltered {a}, adaptive filters {b} ({(a / b - 1) * 100:+.1f} %)")


if __name__ == "__main__":
    main()
