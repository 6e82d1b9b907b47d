"""Render speed: today's path against the new one, side by side, and our overhead on a bare `mi.render`.

The default run prints, at 640x480 on the active variant (llvm_ad_mono on the CPU), today's path
(the code of ``--before``, a commit, exported into a temporary folder and imported from there)
beside this checkout's, each measurement in its own subprocess with an empty Dr.Jit kernel
cache (a sweep's frames are new frames), the two paths alternated, medians:

- one frame through ``render_frame``: the base (thesis hover view, 3 m, camera pitched -45 deg,
  undistorted: Mitsuba's own perspective sensor), with the AR0135 lens (the Python
  Brown-Conrady sensor), with ~3,000 spray drops, with a 20 m haze (volume and Koschmieder); today
  at 16 spp and its scene's depth, the new path at the same 16 spp and the depth the scene's
  content asks for (``render/samples.py``); each first render (kernel build) apart; then the
  same frames at equal quality: today's at 16 spp, the new path's at the samples ``spp: auto``
  chooses for its 0.4 noise ratio (the edge pass where it applies), its pilot renders apart;
- the thesis-hover bench run (``scenarios/thesis-hover.yaml``, the demo's 48 frames, the ARM
  cost model off in both: it is not rendering) against a plain ``render_frame`` loop over the
  same frames in one process: today at the scenario's 16 spp, the new path at the spp its
  noise rule picks (``spp="auto"``), frames per second of the render stage and of the run;
- image quality at those settings: the Monte Carlo noise over the sensor's noise (two seeds,
  thesis hover with its lens) and libapriltag's corners on the face-on frame against its truth.

``--overhead`` prints instead our own per-frame work against a bare ``mi.load_dict`` +
``mi.render`` and stage by stage (sensor model, ground truth, scene dictionary, EXR, PNG, JSON),
and the Monte Carlo noise of the default 16 spp.

``--kernels`` prints the kernel builds over thesis-hover frames of every wave row at 3 ranges,
today's path (its scene: no water, no Perez sky) and this one (the ready scene), each with an
empty kernel cache. ``--edges`` prints the edge pass (``render/refine.py``) against every pixel
at one count: time and noise of a frame, and what an edge sample costs against a first-pass
sample; ``--edge-noise`` where the noise is, and the face-on corners by the pass's band and
samples.

Run: ``.venv/bin/python bench/speed/render_speed.py [--before REV] [--reps N] [--frames N]
[--rounds N] [--bench-cases "new loop; new bench"] [--skip-frames] [--skip-bench] [--skip-quality]
[--single-only]
[--edges] [--edge-noise] [--kernels] [--haze] [--overhead] [--stages-only]``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]


BEFORE = "127af52"        # main when the render throughput work (issue 16) began
HOVER_SCENE = ROOT / "scenarios/render/thesis-hover.yaml"
FACEON_SCENE = ROOT / "scenarios/render/thesis-faceon.yaml"
FACEON_SEEDS = (1, 6, 7, 8, 9, 10)    # the face-on frame's own seed (1) and five more
BENCH_SCENARIO = ROOT / "scenarios/thesis-hover.yaml"
LINKED = ("render", "bench", "families", "markers", "reports")
# today's path has no water and no Perez sky (merged after it): the new path renders its scene with
# these, so the single frames compare the same image; the bench runs both ways
TODAY_SCENE = {"sea.surface": "diffuse", "sky.model": "uniform"}


def main() -> None:
    ap = argparse.ArgumentParser(description="Render speed: today's path against the new one (medians).")
    ap.add_argument("--before", default=BEFORE, help=f"the commit whose code is today's path (default {BEFORE})")
    ap.add_argument("--reps", type=int, default=3, help="timed frames per single-frame measurement (default 3)")
    ap.add_argument("--rounds", type=int, default=1, help="alternated rounds of every measurement (default 1)")
    ap.add_argument("--frames", type=int, default=None,
                    help="positive frames of the bench run (default: the scenario's, 42 + 6 negatives)")
    ap.add_argument("--spray-drops", type=int, default=200,
                    help="drops of the merged-against-instanced spray measurement (default 200)")
    ap.add_argument("--skip-bench", action="store_true", help="single frames and quality only")
    ap.add_argument("--skip-frames", action="store_true", help="the bench run and quality only")
    ap.add_argument("--skip-quality", action="store_true", help="no image quality measurement")
    ap.add_argument("--bench-workers", type=int, default=None,
                    help="the bench's Dask worker threads (default: the bench's own, one per core)")
    ap.add_argument("--single-only", action="store_true",
                    help="only the single frames, at 16 spp and at equal quality (spp auto)")
    ap.add_argument("--haze", action="store_true", help="only the haze models against the converged volume")
    ap.add_argument("--kernels", action="store_true",
                    help="kernel builds over thesis-hover frames of every wave row, today's path and this one, instead")
    ap.add_argument("--edge-noise", action="store_true",
                    help="where the Monte Carlo noise is, and the face-on corners by the edge pass's band and samples")
    ap.add_argument("--edges", action="store_true",
                    help="the edge pass (render/refine.py) against every pixel at one count instead")
    ap.add_argument("--bench-cases", default=None,
                    help="the bench runs to time, ';'-separated (default all: 'today loop; today bench; new loop; "
                         "new bench; new loop, today's scene; new bench, today's scene')")
    ap.add_argument("--variant", default=None, help="Mitsuba variant (default: the best available here)")
    ap.add_argument("--width", type=int, default=640, help="image width in pixels (default 640)")
    ap.add_argument("--height", type=int, default=480, help="image height in pixels (default 480)")
    ap.add_argument("--overhead", action="store_true", help="our own work against a bare mi.render instead")
    ap.add_argument("--stages-only", action="store_true", help="only the table of our own work by stage")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        print("RESULT " + json.dumps(worker(json.loads(args.worker))), flush=True)
        return
    if args.overhead or args.stages_only:
        overhead(args)
        return
    if args.edges:
        edges(args)
        return
    if args.edge_noise:
        edge_noise(args)
        return
    if args.haze:
        haze_table(args, lambda job, today: run_worker(job, None, Path(tempfile.mkdtemp())))
        return
    if args.kernels:
        with tempfile.TemporaryDirectory() as tmp:
            code = snapshot(args.before, Path(tmp))
            for name, root in ((f"today's path ({args.before})", code), ("this checkout", None)):
                with tempfile.TemporaryDirectory() as home:
                    r = run_worker({"kind": "kernels", "variant": args.variant}, root, Path(home))
                print(f"{name}: {r['frames']} thesis-hover frames (7 wave rows x 3 ranges, random wave times, 320x240, "
                      f"8 spp, empty kernel cache): {r['builds']} kernel builds, {r['compile_s']:.1f} s of LLVM compile, "
                      f"{r['total_s']:.1f} s in all")
        return
    compare(args)


# -- today's path against the new one --------------------------------------------------------

def snapshot(rev: str, into: Path) -> Path:
    """The code of ``rev`` as an importable ``deckmark`` (the repository's layout, areas linked in)."""
    root = into / "before"
    root.mkdir()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", rev], check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(root)], input=archive, check=True)
    for area in LINKED:            # deckmark.render is render/, as pyproject's package-dir maps it
        (root / "deckmark" / area).symlink_to(root / area)
    (root / ".cache").symlink_to(ROOT / ".cache")   # LLVM, the compiled AprilTag readout
    return root


def run_worker(job: dict, code_root: Path | None, home: Path) -> dict:
    """One measurement in a fresh process: this checkout's code, or the snapshot's at ``code_root``."""
    env = {**os.environ, "HOME": str(home)}          # an empty Dr.Jit kernel cache (~/.drjit)
    script = Path(__file__).resolve()
    if code_root is not None:
        env["PYTHONPATH"] = str(code_root)           # found before the editable install's finder
    out = subprocess.run([sys.executable, str(script), "--worker", json.dumps(job)], env=env, cwd=str(ROOT),
                         capture_output=True, text=True)
    for line in out.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise RuntimeError(f"worker {job['kind']} failed:\n{out.stderr[-3000:]}")


def single_cases(width: int, height: int) -> dict[str, dict]:
    size = {"camera.width_px": width, "camera.height_px": height}
    flat = {**size, "camera.distortion": False}
    return {
        "base (thesis hover, pinhole)": flat,
        "+ distortion (AR0135 lens)": size,
        "+ spray (~3000 drops, merged)": {**flat, "spray.density_m3": "DROPS3000"},
        "+ haze (20 m, volume)": {**flat, "haze.visibility_m": 20, "haze.model": "volume"},
        "+ haze (20 m, Koschmieder)": {**flat, "haze.visibility_m": 20, "haze.model": "koschmieder"},
    }


def worker(job: dict) -> dict:
    """Runs in the subprocess, on whichever code it imports (``deckmark`` of today or now)."""
    from deckmark.render.frame import render_frame
    from deckmark.render.load import load_scene
    from deckmark.render.variant import ensure_variant

    ensure_variant(job.get("variant"))
    kind = job["kind"]
    if kind == "frame":
        overrides = dict(job["overrides"]) if job["today"] else {**job["overrides"], **TODAY_SCENE}
        if overrides.get("spray.density_m3") == "DROPS3000":
            from deckmark.render.geometry import scene_geometry

            probe = load_scene(HOVER_SCENE, overrides={**overrides, "spray.density_m3": 1.0})
            overrides["spray.density_m3"] = 3000 / scene_geometry(probe).drops.volume_m3
            if job["today"]:
                overrides["render.max_depth"] = 6     # what today's speed script gave spray
        spec = load_scene(HOVER_SCENE, overrides=overrides)
        times, first, spp, choice, extra = [], None, job.get("spp", 16), None, {}
        with tempfile.TemporaryDirectory() as tmp:
            if spp == "auto":      # the new path only: its pilots timed apart (a bench pays them once a bin)
                from deckmark.render.frame import choose_spp, measured_noise_ratio

                t0 = time.perf_counter()
                choice = choose_spp([spec], tmp, target=spec.render.target_noise_ratio)
                extra = {"pilot_s": time.perf_counter() - t0, "spp": choice.spp, "edge_spp": choice.edge_spp,
                         "noise_ratio": choice.noise_ratio,
                         # today's count measured by the same rule on the same scene (its depth: the new one)
                         "noise_ratio_16": measured_noise_ratio(spec, 16)}
                spp = choice.spp
            for i in range(job["reps"] + 1):
                seeded = spec.model_copy(update={"seed": spec.seed + i})   # a new frame each time
                t0 = time.perf_counter()
                rec = render_frame(seeded, tmp, spp=spp, **({"spp_choice": choice} if choice else {}))
                (times.append if i else lambda t: None)(time.perf_counter() - t0)
                first = first if i else time.perf_counter() - t0
        return {"s": statistics.median(times), "first_s": first,
                "max_depth": rec.truth.get("render", {}).get("max_depth", spec.render.max_depth),
                "mean_spp": rec.truth.get("render", {}).get("mean_spp", spp), **extra}
    if kind in ("bench", "loop"):
        from deckmark.bench.scenario_run import build_plan
        from deckmark.scenario import load_scenario

        sc = load_scenario(BENCH_SCENARIO)
        sc = sc.model_copy(update={"armcost": sc.armcost.model_copy(update={"enabled": False}),
                                   "overrides": {**sc.overrides, **job.get("overrides", {})}})
        if job.get("frames"):
            sc = sc.with_frames(job["frames"])
        spp = job["spp"]
        with tempfile.TemporaryDirectory() as tmp:
            t0 = time.perf_counter()
            if kind == "loop":
                plan = build_plan(sc)
                t1 = time.perf_counter()
                choice = None
                if spp == "auto":
                    from deckmark.bench.sweep import _spp_by_noise

                    choice = _spp_by_noise(plan, Path(tmp), sc.target_noise_ratio)
                    spp = choice.spp
                t2 = time.perf_counter()
                for scene in plan.scenes:
                    rec = render_frame(scene, tmp, spp=spp, **({"spp_choice": choice} if choice else {}))
                end = time.perf_counter()
                return {"frames": len(plan.scenes), "render_s": render_span(Path(tmp)), "spp_s": t2 - t1,
                        "run_s": end - t0, "spp": spp, **samples_of(Path(tmp))}
            from deckmark.bench.sweep import run_scenario

            out = run_scenario(sc, tmp, spp=spp, progress=False, workers=job.get("workers"))
            end = time.perf_counter()
            truth = json.loads(next(Path(tmp, "frames").glob("*.json")).read_text())
            return {"frames": out.frames_rendered, "render_s": render_span(Path(tmp)), "run_s": end - t0,
                    "spp": truth["render"]["spp"], **samples_of(Path(tmp))}
    if kind == "quality":
        return quality(job)
    if kind == "kernels":
        return kernels(job)
    if kind == "lens":
        return lens(job)
    if kind == "spray":
        return spray(job)
    if kind == "haze":
        return haze(job)
    raise ValueError(kind)


def lens(job: dict) -> dict:
    """The lens's cost in one process, renders interleaved (this checkout's code): Mitsuba's pinhole,
    the plugin inverting the lens as today (12 Newton steps from the distorted position) and
    from its table; medians of ``reps`` renders of the same frame (kernels built beforehand)."""
    import drjit as dr
    import mitsuba as mi

    from deckmark.render import build
    from deckmark.render.geometry import scene_geometry
    from deckmark.render.load import load_scene

    size = {"camera.width_px": job["width"], "camera.height_px": job["height"]}
    cases = {"pinhole": (load_scene(HOVER_SCENE, overrides={**size, "camera.distortion": False}), "table"),
             "lens, Newton (today)": (load_scene(HOVER_SCENE, overrides=size), "newton"),
             "lens, table (new)": (load_scene(HOVER_SCENE, overrides=size), "table")}
    sensor_dict = build.sensor_dict

    def render(spec, mode):
        build.sensor_dict = lambda *a, **k: sensor_dict(*a, **{**k, "ray_mode": mode})
        try:
            d = build.scene_dict(spec, scene_geometry(spec))
        finally:
            build.sensor_dict = sensor_dict
        t0 = time.perf_counter()
        np.array(mi.render(mi.load_dict(d), seed=spec.seed, spp=16))
        dr.sync_thread()
        return time.perf_counter() - t0

    for spec, mode in cases.values():
        render(spec, mode)
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(job["reps"]):
        for name, (spec, mode) in cases.items():
            times[name].append(render(spec, mode))
    return {name: statistics.median(t) for name, t in times.items()}


def spray(job: dict) -> dict:
    """``drops`` spray drops as one merged mesh (today) and as instances of one drop, in one process,
    renders interleaved (this checkout's code, its depth 4): medians of ``reps`` renders of the
    same frame, kernels built beforehand, and the largest pixel difference between the two
    geometries' renders at one seed (the same surfaces: only float rounding differs)."""
    import drjit as dr
    import mitsuba as mi

    from deckmark.render import build
    from deckmark.render.geometry import scene_geometry
    from deckmark.render.load import load_scene

    size = {"camera.width_px": job["width"], "camera.height_px": job["height"], "camera.distortion": False}
    probe = load_scene(HOVER_SCENE, overrides={**size, "spray.density_m3": 1.0})
    spec = load_scene(HOVER_SCENE, overrides={**size, "spray.density_m3": job["drops"] / scene_geometry(probe).drops.volume_m3})
    geo = scene_geometry(spec)
    saved = build.SPRAY_GEOMETRY
    out: dict = {"drops": int(len(geo.drops.radii_m))}
    first: dict[str, float] = {}

    def render(kind):
        build.SPRAY_GEOMETRY = kind
        try:
            t0 = time.perf_counter()
            img = np.array(mi.render(mi.load_dict(build.scene_dict(spec, geo)), seed=spec.seed, spp=16))
            dr.sync_thread()
            return time.perf_counter() - t0, img
        finally:
            build.SPRAY_GEOMETRY = saved

    kinds = ("merged", "instanced")
    images = {}
    for k in kinds:
        first[k], images[k] = render(k)
    out["first_s"] = first
    times: dict[str, list[float]] = {k: [] for k in kinds}
    for _ in range(job["reps"]):
        for k in kinds:
            times[k].append(render(k)[0])
    out.update({k: statistics.median(t) for k, t in times.items()})
    ref = float(np.percentile(images["merged"], 99))
    out["max_rel_diff"] = float(np.max(np.abs(images["merged"] - images["instanced"])) / ref)
    out["mean_rel_diff"] = float(np.mean(np.abs(images["merged"] - images["instanced"])) / ref)
    return out


HAZE_MODELS = {            # name: the scene's haze and render fields
    "volume, depth 16 (now)": {"haze.model": "volume", "render.max_depth": 16},
    "volume, depth 8": {"haze.model": "volume", "render.max_depth": 8},
    "volume, depth 4 (today)": {"haze.model": "volume", "render.max_depth": 4},
    "volume, depth 3 (single scattering)": {"haze.model": "volume", "render.max_depth": 3},
    "Koschmieder": {"haze.model": "koschmieder"},
}
HAZE_REF_DEPTH = 32          # the reference's path depth: converged (16 already within 0.1 DN of it)


def haze(job: dict) -> dict:
    """Haze (20 m visibility, thesis hover, pinhole) in each of :data:`HAZE_MODELS` against a
    volume reference, in one process (this checkout's code): each model's render time at 16 spp
    (interleaved, medians of ``reps``, kernels built beforehand) and its per-pixel error against
    the volume traced at ``ref_spp`` and depth :data:`HAZE_REF_DEPTH` (converged), in 8-bit
    numbers at the reference's metered exposure, beside the sensor's noise; and libapriltag on each model's frame and on the
    reference through the sensor (tags decoded, worst corner error against the truth)."""
    import drjit as dr
    import mitsuba as mi

    from deckmark.bench.detect import DetectorConfig, make_detector
    from deckmark.render import build
    from deckmark.render.frame import render_frame, render_radiance
    from deckmark.render.geometry import scene_geometry
    from deckmark.render.load import load_scene
    from deckmark.render.sensor import choose_exposure, dn_per_electron, electrons, noise_std_dn

    size = {"camera.width_px": job["width"], "camera.height_px": job["height"], "camera.distortion": False,
            "haze.visibility_m": 20, "haze.model": "volume"}
    ref_spec = load_scene(HOVER_SCENE, overrides={**size, "render.max_depth": HAZE_REF_DEPTH})
    geo = scene_geometry(ref_spec)
    ref, _ = render_radiance(ref_spec, geo, job["ref_spp"])
    exposure = choose_exposure(ref, ref_spec, geo.exposure_s)
    g = dn_per_electron(ref_spec, exposure.gain)

    def dn(radiance):
        return electrons(radiance, ref_spec, exposure.exposure_s) * g

    ref_dn = dn(ref)
    seen = (ref_dn > 2) & (ref_dn < 250)
    sensor_rms = float(np.sqrt(np.mean([noise_std_dn(m, ref_spec, gain=exposure.gain) ** 2
                                        for m in ref_dn[seen][::7]])))
    specs = {name: load_scene(HOVER_SCENE, overrides={**size, **over}) for name, over in HAZE_MODELS.items()}
    out: dict = {"sensor_rms_dn": sensor_rms, "ref_spp": job["ref_spp"], "models": {}}

    def timed(spec):
        d = build.scene_dict(spec, scene_geometry(spec))
        t0 = time.perf_counter()
        np.array(mi.render(mi.load_dict(d), seed=spec.seed, spp=16))
        dr.sync_thread()
        return time.perf_counter() - t0

    base = load_scene(HOVER_SCENE, overrides={k: v for k, v in size.items() if not k.startswith("haze")})
    cases = {"no haze (base)": base, **specs}
    for spec in cases.values():
        timed(spec)
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(job["reps"]):
        for name, spec in cases.items():
            times[name].append(timed(spec))
    out["base_s"] = statistics.median(times["no haze (base)"])
    with tempfile.TemporaryDirectory() as tmp, \
            make_detector(DetectorConfig(family="tagCustom48h12[0-3]", bits_corrected=2)) as det:
        import cv2

        for name, spec in specs.items():
            radiance, _ = render_radiance(spec, scene_geometry(spec), 16)
            err = (dn(radiance) - ref_dn)[seen]
            rec = render_frame(spec, tmp, spp=16)
            found = det.detect(cv2.imread(str(rec.png_path), cv2.IMREAD_GRAYSCALE))
            truth = {t["id"]: np.asarray(t["corners_px"], float) for t in rec.truth["tags"]}
            errs = [float(np.max(np.hypot(*(np.asarray(d.corners_px, float) - truth[d.id]).T)))
                    for d in found if d.id in truth]
            if "truth" not in out:   # the reference through the same sensor, decoded the same way
                from deckmark.render.geometry import rng_for
                from deckmark.render.sensor import sensor_image

                img = sensor_image(ref, ref_spec, exposure, rng=rng_for(ref_spec.seed, "sensor"))
                ref_found = det.detect(np.ascontiguousarray(img))
                ref_errs = [float(np.max(np.hypot(*(np.asarray(d.corners_px, float) - truth[d.id]).T)))
                            for d in ref_found if d.id in truth]
                out["truth"] = True
                out["reference"] = {"decoded": len(ref_errs), "tags": len(truth),
                                    "worst_corner_px": max(ref_errs) if ref_errs else math.nan}
            out["models"][name] = {
                "s": statistics.median(times[name]), "bias_dn": float(np.mean(err)),
                "median_abs_dn": float(np.median(np.abs(err))), "p99_abs_dn": float(np.percentile(np.abs(err), 99)),
                "rms_dn": float(np.sqrt(np.mean(err ** 2))), "decoded": len(errs), "tags": len(truth),
                "worst_corner_px": max(errs) if errs else math.nan}
    return out


def render_span(out: Path) -> float:
    """Seconds the frames took to render, the same way for the loop and the bench: between the
    first and the last truth JSON written (each written last), scaled by n / (n - 1) for the
    first frame's own render. The cluster's start and the spp rule's pilot renders lie outside."""
    stamps = sorted(p.stat().st_mtime for p in (out / "frames").glob("*.json"))
    return (stamps[-1] - stamps[0]) * len(stamps) / max(len(stamps) - 1, 1)


def haze_table(args, run) -> None:
    """Print the haze models against the converged volume (the ``haze`` worker's figures)."""
    hz_size = (args.width // 2, args.height // 2)    # the 64-spp volume reference at 640x480 takes minutes
    hz = run({"kind": "haze", "reps": args.reps, "width": hz_size[0], "height": hz_size[1],
              "ref_spp": 64}, False)
    print(f"\nhaze, 20 m visibility, {hz_size[0]}x{hz_size[1]}, one process, renders interleaved, 16 spp "
          f"(error: per pixel against the volume at {hz['ref_spp']} spp, depth {HAZE_REF_DEPTH}, in 8-bit "
          f"numbers, both renders' Monte Carlo noise in it; "
          f"sensor noise rms {hz['sensor_rms_dn']:.2f} DN); the reference itself decodes "
          f"{hz['reference']['decoded']}/{hz['reference']['tags']} tags, worst corner "
          f"{hz['reference']['worst_corner_px']:.3f} px")
    print(f"{'model':<38}{'s':>7}{'x base':>8}{'bias':>7}{'|err| med':>10}{'p99':>7}{'rms':>7}"
          f"{'decoded':>9}{'worst corner px':>17}")
    for name, m in hz["models"].items():
        print(f"{name:<38}{m['s']:>7.3f}{m['s'] / hz['base_s']:>8.2f}{m['bias_dn']:>7.2f}"
              f"{m['median_abs_dn']:>10.2f}{m['p99_abs_dn']:>7.2f}{m['rms_dn']:>7.2f}"
              f"{str(m['decoded']) + '/' + str(m['tags']):>9}{m['worst_corner_px']:>17.3f}")


def kernels(job: dict) -> dict:
    """Kernel builds (Dr.Jit's kernel history: the path tracer's kernels not found in its cache)
    over thesis-hover frames of every wave row of the bench scenario at 3 ranges, random times."""
    import drjit as dr
    import yaml

    from deckmark.render.frame import render_radiance
    from deckmark.render.geometry import scene_geometry
    from deckmark.render.load import load_scene

    waves = yaml.safe_load(BENCH_SCENARIO.read_text())["sweep"]["grid"]["motion.wave"]
    rng = np.random.default_rng(21)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    builds, compile_s, t0, n = 0, 0.0, time.perf_counter(), 0
    for wave in waves:
        for range_m in (1.0, 3.0, 5.0):
            spec = load_scene(HOVER_SCENE, overrides={"camera.width_px": 320, "camera.height_px": 240,
                                                      "motion.wave": wave, "pose.range_m": range_m,
                                                      "motion.time_s": float(rng.uniform(0, 30))})
            dr.kernel_history()
            render_radiance(spec, scene_geometry(spec), 8)
            big = [k for k in dr.kernel_history() if k.get("operation_count", 0) > 1000]
            builds += sum(not k.get("cache_hit") for k in big)
            compile_s += sum(k.get("codegen_time", 0) + k.get("backend_time", 0) for k in big if not k.get("cache_hit")) / 1000
            n += 1
    return {"frames": n, "builds": builds, "compile_s": compile_s, "total_s": time.perf_counter() - t0}


def corner_moves(q: dict, ref: dict) -> tuple[float, float]:
    """How far the face-on corners of ``q`` lie from ``ref``'s (px): the largest shift of a corner's
    mean over the seeds, and the median over seeds of a frame's worst corner against ``ref``'s
    frame at the same seed (``ref`` itself: against the next seed's, today's own spread)."""
    ids = sorted(set.intersection(*(set(c) for c in q["corners"] + ref["corners"])))
    if not ids:
        return math.nan, math.nan
    a = np.array([[c[i] for i in ids] for c in q["corners"]])      # seeds x tags x 4 x 2
    b = np.array([[c[i] for i in ids] for c in ref["corners"]])
    shift = float(np.max(np.linalg.norm(a.mean(axis=0) - b.mean(axis=0), axis=-1)))
    other = np.roll(b, 1, axis=0) if q is ref else b
    return shift, float(np.median(np.max(np.linalg.norm(a - other, axis=-1), axis=(1, 2))))


def samples_of(out: Path) -> dict:
    """The edge pass's samples over a run's frames (``refine.py``; none in today's code): the most
    at edge pixels and the mean samples per pixel over all frames."""
    truths = [json.loads(p.read_text())["render"] for p in (out / "frames").glob("*.json")]
    edge = [t["edge_spp"] for t in truths if t.get("edge_spp")]
    return {"edge_spp": max(edge) if edge else None,
            "mean_spp": statistics.mean(t.get("mean_spp", t["spp"]) for t in truths) if truths else math.nan}


def quality(job: dict) -> dict:
    """The noise ratio on thesis hover (its lens) and libapriltag's face-on corners against the truth."""
    import cv2

    from deckmark.bench.detect import DetectorConfig, make_detector
    from deckmark.render.frame import render_frame, render_radiance
    from deckmark.render.geometry import scene_geometry
    from deckmark.render.load import load_scene
    from deckmark.render.sensor import choose_exposure, dn_per_electron, electrons, noise_std_dn

    spp = job["spp"]
    over = job.get("overrides", {})
    spec = load_scene(HOVER_SCENE, overrides=over)
    geo = scene_geometry(spec)
    a, _ = render_radiance(spec, geo, spp)
    b, _ = render_radiance(spec.model_copy(update={"seed": spec.seed + 1000}), geo, spp)
    exposure = choose_exposure((a + b) / 2, spec, geo.exposure_s)       # today's code has no samples.py
    g = dn_per_electron(spec, exposure.gain)
    da, db = electrons(a, spec, exposure.exposure_s) * g, electrons(b, spec, exposure.exposure_s) * g
    mean = (da + db) / 2
    seen = (mean > 2) & (mean < 250)
    mc = (da - db)[seen] / math.sqrt(2)
    sensor = np.array([noise_std_dn(m, spec, gain=exposure.gain) for m in mean[seen][::7]])
    ratio = float(np.sqrt(np.mean(mc ** 2)) / np.sqrt(np.mean(sensor ** 2)))
    corners, worst = [], []
    for seed in FACEON_SEEDS:     # the face-on frame has no sensor noise: only the sampler's moves its corners
        with tempfile.TemporaryDirectory() as tmp:
            rec = render_frame(load_scene(FACEON_SCENE, overrides={**over, "seed": seed}), tmp, spp=spp)
            image = cv2.imread(str(rec.png_path), cv2.IMREAD_GRAYSCALE)
            with make_detector(DetectorConfig(family="tagCustom48h12[0-3]", bits_corrected=2)) as det:
                found = det.detect(image)
        truth = {t["id"]: np.asarray(t["corners_px"], float) for t in rec.truth["tags"]}
        found = {str(d.id): np.asarray(d.corners_px, float).tolist() for d in found if d.id in truth}
        errors = [float(np.max(np.hypot(*(np.asarray(c) - truth[int(i)]).T))) for i, c in found.items()]
        corners.append(found)
        worst.append(max(errors) if errors else math.nan)
    return {"ratio": ratio, "corners": corners, "worst_corner_err_px": statistics.median(worst),
            "max_depth": rec.truth.get("render", {}).get("max_depth")}


HARNESS_TARGET = 0.95       # the bench's render frames per second over the plain loop's


def harness_verdict(ratios: list[float]) -> str:
    """The rounds' geometric-mean bench / loop ratio with its 95 % bootstrap interval over the
    rounds (``deckmark.stats``), and whether it decides the target: each round runs the two side by
    side, so a round is the unit; a load that moves between rounds widens the interval."""
    from deckmark.stats import bootstrap

    est = bootstrap(np.log(ratios), np.mean)
    lo, mid, hi = (math.exp(x) for x in (est.lo, est.value, est.hi))
    said = ("met" if lo >= HARNESS_TARGET else "missed" if hi < HARNESS_TARGET else "not decided") \
        if len(ratios) >= 3 else "not decided (fewer than 3 rounds)"
    return f"geometric mean {mid:.3f} [{lo:.3f}, {hi:.3f}] over {len(ratios)} rounds: {HARNESS_TARGET} {said}"


def print_frames(cases: dict, rows: dict) -> None:
    print(f"\n{'one frame, render_frame, 16 spp':<32}{'today s':>9}{'new s':>9}{'speed-up':>10}"
          f"{'x base today':>14}{'x base new':>12}{'depth':>8}{'first frame s':>16}")
    base = {k: statistics.median(r["s"] for r in rows[next(iter(cases))][k]) for k in ("today", "new")}
    for name in cases:
        t = statistics.median(r["s"] for r in rows[name]["today"])
        n = statistics.median(r["s"] for r in rows[name]["new"])
        depth = f"{rows[name]['today'][0]['max_depth']}->{rows[name]['new'][0]['max_depth']}"
        first = f"{rows[name]['today'][0]['first_s']:.2f}/{rows[name]['new'][0]['first_s']:.2f}"
        print(f"{name:<32}{t:>9.3f}{n:>9.3f}{t / n:>9.2f}x{t / base['today']:>14.2f}{n / base['new']:>12.2f}"
              f"{depth:>8}{first:>16}")


def print_equal_quality(cases: dict, rows: dict, auto: dict) -> None:
    """Each single frame at today's 16 spp against the new path at ``spp: auto`` (noise ratio at
    most 0.4): the frame's own seconds, and the pilot renders' apart (a bench pays them once a bin)."""
    print(f"\n{'one frame at equal quality':<32}{'today s':>9}{'new s':>9}{'speed-up':>10}{'spp':>5}{'edges':>6}"
          f"{'mean':>6}{'noise 16':>10}{'noise new':>11}{'pilots s':>10}")
    for name in cases:
        t = statistics.median(r["s"] for r in rows[name]["today"])
        n = statistics.median(r["s"] for r in auto[name])
        a = auto[name][0]
        print(f"{name:<32}{t:>9.3f}{n:>9.3f}{t / n:>9.2f}x{a['spp']:>5}{str(a['edge_spp'] or '-'):>6}"
              f"{a['mean_spp']:>6.1f}{a['noise_ratio_16']:>10.3f}{a['noise_ratio']:>11.3f}"
              f"{statistics.median(r['pilot_s'] for r in auto[name]):>10.1f}")
    print("(today's frame at 16 spp on its scene; the new one on the same scene at the samples its noise rule "
          "chose; noise: Monte Carlo over sensor noise measured by the new code, at 16 spp and at the choice)")


def compare(args) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        before = snapshot(args.before, tmp)

        def run(job: dict, today: bool) -> dict:
            home = tmp / f"home{time.monotonic_ns()}"
            home.mkdir()
            try:
                return run_worker({**job, "today": today, "variant": args.variant}, before if today else None, home)
            finally:
                shutil.rmtree(home, ignore_errors=True)

        print(f"render speed: today's path ({args.before}) against this checkout, {args.width}x{args.height}, "
              f"load average {os.getloadavg()[0]:.1f} at the start; medians")
        cases = single_cases(args.width, args.height)
        rows: dict[str, dict[str, list]] = {name: {"today": [], "new": []} for name in cases}
        for r in range(0 if args.skip_frames else args.rounds):
            for k, (name, overrides) in enumerate(cases.items()):
                # alternated, and which goes first too: a load that rises or falls hits both alike
                for today in ((True, False) if (r + k) % 2 == 0 else (False, True)):
                    rows[name]["today" if today else "new"].append(
                        run({"kind": "frame", "overrides": overrides, "reps": args.reps}, today))
        if not args.skip_frames:
            print_frames(cases, rows)
            # the volume haze once: `spp: auto` takes it to its 64-spp limit, minutes a run
            auto = {name: [run({"kind": "frame", "overrides": overrides, "reps": args.reps, "spp": "auto"}, False)
                           for _ in range(1 if "volume" in name else args.rounds)]
                    for name, overrides in cases.items()}
            print_equal_quality(cases, rows, auto)
            if args.single_only:
                return
            medians = run({"kind": "lens", "reps": 3 * args.reps, "width": args.width, "height": args.height}, False)
            print(f"lens in one process, renders interleaved, medians of {3 * args.reps}: " + ", ".join(
                f"{name} {t:.3f} s ({t / medians['pinhole']:.2f}x)" for name, t in medians.items()))

        if not args.skip_frames:
            # on LLVM the first render's kernel build grows with the instances (~0.1 s each here: 3,000
            # drops did not finish in 300 s), so the instanced drops are timed at a few hundred
            sp = run({"kind": "spray", "reps": args.reps, "width": args.width, "height": args.height,
                      "drops": args.spray_drops}, False)
            print(f"spray in one process, {sp['drops']} drops, depth 4: first render (kernel build) merged mesh "
                  f"{sp['first_s']['merged']:.1f} s, instances of one drop {sp['first_s']['instanced']:.1f} s; then, "
                  f"renders interleaved, medians of {args.reps}: merged {sp['merged']:.3f} s, instanced "
                  f"{sp['instanced']:.3f} s ({sp['instanced'] / sp['merged']:.2f}x merged); the two images differ by at "
                  f"most {sp['max_rel_diff']:.2e} of the 99th-percentile pixel (mean {sp['mean_rel_diff']:.2e})")
            haze_table(args, run)

        if not args.skip_bench:
            keys = ("today loop", "today bench", "new loop", "new bench", "new loop, today's scene",
                    "new bench, today's scene")
            if args.bench_cases:
                keys = tuple(k for k in keys if any(c.strip() == k for c in args.bench_cases.split(";")))
            runs: dict[str, list] = {k: [] for k in keys}
            for r in range(args.rounds):
                for key in (list(runs) if r % 2 == 0 else list(runs)[::-1]):
                    today = key.startswith("today")
                    # today's path has no water and no Perez sky: the new one with both off renders its scene
                    over = TODAY_SCENE if "today's scene" in key else {}
                    runs[key].append(run({"kind": key.split()[1].rstrip(","), "spp": 16 if today else "auto",
                                          "frames": args.frames, "overrides": over,
                                          "workers": args.bench_workers}, today))
            print(f"\nthesis-hover bench run (ARM cost off), load average {os.getloadavg()[0]:.1f} now")
            print(f"{'':<26}{'frames':>7}{'spp':>5}{'edges':>6}{'mean':>6}{'render s':>10}{'render fps':>12}"
                  f"{'run s':>8}{'run fps':>9}{'bench / loop':>14}")
            fps = {}
            for key, results in runs.items():
                r = min(results, key=lambda x: x["render_s"]) if len(results) > 1 else results[0]
                render_s = statistics.median(x["render_s"] for x in results)
                run_s = statistics.median(x["run_s"] for x in results)
                fps[key] = (r["frames"] / render_s, r["frames"] / run_s)
                ratio = ""
                if " bench" in key and key.replace("bench", "loop") in fps:
                    ratio = f"{fps[key][0] / fps[key.replace('bench', 'loop')][0]:.3f}"
                    if len(results) > 1:    # each round's own bench / loop, in the order run
                        per = [b["frames"] / b["render_s"] / (lp["frames"] / lp["render_s"])
                               for b, lp in zip(results, runs[key.replace("bench", "loop")])]
                        print(f"{'':<26}rounds' bench / loop: {', '.join(f'{x:.3f}' for x in per)}; "
                              f"median {statistics.median(per):.3f}; {harness_verdict(per)}")
                print(f"{key:<26}{r['frames']:>7}{r['spp']:>5}{str(r.get('edge_spp') or '-'):>6}"
                      f"{r.get('mean_spp', r['spp']):>6.1f}{render_s:>10.1f}{fps[key][0]:>12.3f}{run_s:>8.1f}"
                      f"{fps[key][1]:>9.3f}{ratio:>14}")
            for suffix in ("", ", today's scene"):
                if not {"new loop" + suffix, "new bench" + suffix, "today bench"} <= set(runs):
                    continue
                new_loop_spp = runs["new loop" + suffix][0]
                print(f"new bench{suffix} against today's bench: {fps['new bench' + suffix][0] / fps['today bench'][0]:.2f}x "
                      f"the render frames per second, {fps['new bench' + suffix][1] / fps['today bench'][1]:.2f}x the "
                      f"run's (the spp rule's pilot renders: {new_loop_spp.get('spp_s', math.nan):.1f} s of the loop)")
            spp_new = {k: (runs["new bench" + k][0]["spp"], runs["new bench" + k][0].get("edge_spp"))
                       for k in ("", ", today's scene") if "new bench" + k in runs}
        else:
            spp_new = {}
        if args.skip_quality:
            return

        q_today = run({"kind": "quality", "spp": 16}, True)
        shift, spread = corner_moves(q_today, q_today)
        print(f"\nimage quality: Monte Carlo noise / sensor noise (thesis hover, its lens, two seeds): today "
              f"{q_today['ratio']:.3f} at 16 spp, depth {q_today['max_depth']}; face-on libapriltag corners over "
              f"{len(FACEON_SEEDS)} seeds: worst error against the truth {q_today['worst_corner_err_px']:.3f} px (median), "
              f"a frame's corners moved from another seed's by {spread:.3f} px (median of the worst)")
        for suffix, over in (("", {}), (", today's scene", TODAY_SCENE)):
            spp, edge = spp_new.get(suffix, (16, None))
            q_new = run({"kind": "quality", "spp": spp, "overrides": {**over, **({"render.spp": spp, "render.edge_spp": edge} if edge else {})}},
                        False)
            shift, spread = corner_moves(q_new, q_today)
            print(f"new{suffix}: ratio {q_new['ratio']:.3f} at {spp} spp ({edge or spp} at edges), depth "
                  f"{q_new['max_depth']}; face-on corners' worst error {q_new['worst_corner_err_px']:.3f} px (median), "
                  f"moved from today's at the same seed by {spread:.3f} px (median of the worst), their means over the "
                  f"seeds by {shift:.3f} px (target 0.05)")


# -- the edge pass against every pixel at one count ------------------------------------------

def edges(args) -> None:
    """Time and noise of a frame with the edge pass against every pixel at 12 and 16 spp (thesis
    hover on today's scene, the nearest and farthest ranges), and what an edge sample costs
    against a first-pass sample (a random 3 % and 25 % of the pixels refined)."""
    from deckmark.render.variant import ensure_variant

    ensure_variant(args.variant)
    import mitsuba as mi

    from deckmark.render import refine
    from deckmark.render.build import scene_dict
    from deckmark.render.frame import measured_noise_ratio, render_with_edges
    from deckmark.render.geometry import scene_geometry
    from deckmark.render.load import load_scene

    size = {"camera.width_px": args.width, "camera.height_px": args.height}
    reps = max(args.reps, 5)
    print(f"edge pass, thesis hover on today's scene, {args.width}x{args.height}, {mi.variant()}, medians of {reps} "
          f"(mi.load_dict to the refined image), load average {os.getloadavg()[0]:.1f}")
    for range_m in (5.0, 0.5):
        base = load_scene(HOVER_SCENE, overrides={**size, **TODAY_SCENE, "render.max_depth": 3, "pose.range_m": range_m})
        geo = scene_geometry(base)

        def at(n, m):
            return base.model_copy(update={"render": base.render.model_copy(update={"spp": n, "edge_spp": m})})

        cases = [(2, 18), (12, None), (16, None)]
        for n, m in cases:                    # kernels built before timing
            render_with_edges(at(n, m), geo, n)
        times: dict = {c: [] for c in cases}
        share: dict = {}
        for rep in range(reps):
            for n, m in cases:
                _, s, mask = render_with_edges(at(n, m).model_copy(update={"seed": 50 + rep}), geo, n)
                times[(n, m)].append(s)
                share[(n, m)] = 0.0 if mask is None else float(mask.mean())
        for n, m in cases:
            print(f"  {range_m:g} m, {n} spp{f' + {m} at edges' if m else ''}: {statistics.median(times[(n, m)]):.3f} s, "
                  f"noise ratio {measured_noise_ratio(at(n, m), n, geo):.3f}, edge pixels {share[(n, m)]:.3f}")
    for name, over in (("today's scene", TODAY_SCENE), ("ready scene", {})):
        spec = load_scene(HOVER_SCENE, overrides={**size, **over, "pose.range_m": 5.0})
        d = scene_dict(spec, scene_geometry(spec))
        scene = mi.load_dict(d)
        first = np.array(mi.render(scene, seed=1, spp=8))[..., 0]
        rng = np.random.default_rng(0)
        for share_px in (0.03, 0.25):
            mask = rng.random(first.shape) < share_px
            refine.refine_edges(scene, first, 8, 24, 5, mask)
            t_first, t_edge = [], []
            for rep in range(reps):
                t0 = time.perf_counter()
                np.array(mi.render(scene, seed=rep + 2, spp=8))
                t_first.append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                refine.refine_edges(scene, first, 8, 24, rep + 9, mask)
                t_edge.append(time.perf_counter() - t0)
            a, b = statistics.median(t_first), statistics.median(t_edge)
            print(f"  {name}, 5 m, {share_px:.0%} of the pixels refined: 8 spp {a:.3f} s, 16 more at them {b:.3f} s: "
                  f"an edge sample costs {(b / (16 * share_px)) / (a / 8):.2f}x a first-pass sample")


def edge_noise(args) -> None:
    """Where a frame's Monte Carlo noise is (the share of its variance on pixels with a gradient
    above 3 DN: thesis hover on today's scene at 5 m, 8 spp, two seeds, the gradient from a 64-spp
    render), and how far the face-on corners move over :data:`FACEON_SEEDS` with the edge pass's
    band and samples against every pixel at 16 spp (no timings: load does not move these)."""
    from deckmark.render.variant import ensure_variant

    ensure_variant(args.variant)
    import cv2

    from deckmark.bench.detect import DetectorConfig, make_detector
    from deckmark.render import refine
    from deckmark.render.frame import render_frame, render_radiance
    from deckmark.render.geometry import scene_geometry
    from deckmark.render.load import load_scene
    from deckmark.render.sensor import choose_exposure, dn_per_electron, electrons

    size = {"camera.width_px": args.width, "camera.height_px": args.height}
    spec = load_scene(HOVER_SCENE, overrides={**size, **TODAY_SCENE, "render.max_depth": 3, "pose.range_m": 5.0})
    geo = scene_geometry(spec)
    a, b = (render_radiance(spec.model_copy(update={"seed": k}), geo, 8)[0] for k in (1, 2))
    ref = render_radiance(spec.model_copy(update={"seed": 3}), geo, 64)[0]
    exposure = choose_exposure((a + b) / 2, spec, geo.exposure_s)
    g = dn_per_electron(spec, exposure.gain)
    da, db, dref = (electrons(x, spec, exposure.exposure_s) * g for x in (a, b, ref))
    mean = (da + db) / 2
    seen = (mean > 2) & (mean < 250)
    mc2 = ((da - db) / math.sqrt(2)) ** 2
    edge = np.hypot(*np.gradient(dref)) > 3.0
    top = np.sort(mc2[seen])[::-1]
    print(f"where the noise is (thesis hover, today's scene, 5 m, {args.width}x{args.height}, 8 spp): "
          f"{np.mean(edge[seen]):.1%} of the seen pixels have a gradient over 3 DN and hold "
          f"{mc2[edge & seen].sum() / mc2[seen].sum():.1%} of the Monte Carlo variance; the noisiest 1 % of "
          f"pixels hold {top[:len(top) // 100].sum() / top.sum():.1%}")

    def corners(spp, edge_spp, seed):
        s = load_scene(FACEON_SCENE, overrides={**size, **TODAY_SCENE, "render.spp": spp, "render.edge_spp": edge_spp,
                                                "seed": seed})
        with tempfile.TemporaryDirectory() as tmp:
            rec = render_frame(s, tmp, spp=spp)
            image = cv2.imread(str(rec.png_path), cv2.IMREAD_GRAYSCALE)
        with make_detector(DetectorConfig(family="tagCustom48h12[0-3]", bits_corrected=2)) as det:
            return {str(d.id): np.asarray(d.corners_px, float).tolist() for d in det.detect(image)}

    radius = refine.EDGE_RADIUS_PX
    today = {"corners": [corners(16, None, k) for k in FACEON_SEEDS]}
    _, own = corner_moves(today, today)
    print(f"face-on corners over {len(FACEON_SEEDS)} seeds, today's scene: every pixel at 16 spp, a frame's worst corner "
          f"moves {own:.3f} px from another seed's (median)")
    try:
        for r, spp, edge_spp in ((1, 2, 14), (2, 2, 14), (2, 2, 18), (2, 4, 16)):
            refine.EDGE_RADIUS_PX = r
            q = {"corners": [corners(spp, edge_spp, k) for k in FACEON_SEEDS]}
            shift, moved = corner_moves(q, today)
            print(f"  {spp} spp + {edge_spp} at edges, band {2 * r + 1} px: {moved:.3f} px from 16 spp's frame at the same "
                  f"seed (median of the worst), the means over the seeds {shift:.3f} px apart")
    finally:
        refine.EDGE_RADIUS_PX = radius


# -- our own work against a bare mi.render ----------------------------------------------------

def overhead(args) -> None:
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
                                                              "haze.visibility_m": 20, "haze.model": "volume"}),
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
