"""Device check: the ready frames on cuda_ad_mono (if a GPU is here) against llvm_ad_mono.

Prints, for the base (with and without the edge pass, ``render/refine.py``), distorted, spray and
haze (volume and Koschmieder) frames of the thesis hover view (640x480 unless
``--width``/``--height``), the frames per second of ``render_frame`` on the device's variant and on
the LLVM variant (each in its own process: Mitsuba keeps one variant per process), and how the
two images differ at equal spp, statistically: each variant renders every frame with four seeds,
the two means are compared pixel by pixel against their Monte Carlo noise (estimated from the
seeds' spread), and the largest difference (8-bit numbers, linear, at the LLVM frame's
metered exposure) is printed with the share of pixels beyond 5 standard deviations (Welch's t
over 4 seeds a variant) beside the share agreeing renderers give. Then the thesis face-on frame's
libapriltag corners against its ground truth on both variants: the worst must agree within
0.05 px.

Run ``.venv/bin/python scripts/render_device_check.py`` (``--variant llvm_ad_mono`` compares the
LLVM variant with itself: a check of this script, nothing more). Without a GPU it says so and
compares llvm_ad_mono with itself.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
HOVER = ROOT / "scenarios/render/thesis-hover.yaml"
CASES = {
    "base": {"camera.distortion": False},
    "base, edge pass": {"camera.distortion": False},   # render.edge_spp: --spp + EDGE_EXTRA_SPP (refine.py)
    "distorted": {},
    "spray": {"camera.distortion": False, "spray.density_m3": 300},
    "haze (volume)": {"camera.distortion": False, "haze.visibility_m": 20, "haze.model": "volume"},
    "haze (Koschmieder)": {"camera.distortion": False, "haze.visibility_m": 20, "haze.model": "koschmieder"},
}
EDGE_CASE, EDGE_EXTRA_SPP = "base, edge pass", 16    # the edge pixels traced 16 more times
SIGMAS = 5.0
SEEDS = 4           # renders per frame and variant: the noise's variance from 6 degrees of freedom
CORNER_TOLERANCE_PX = 0.05


def render_case(name: str, size: dict, spp: int, reps: int, out: Path) -> dict:
    """In this process's variant: frames per second of ``render_frame`` and two seeds' radiance."""
    from deckmark.render.frame import render_frame
    from deckmark.render.load import load_scene
    from deckmark.render.output import read_exr

    over = {**size, **CASES[name]}
    if name == EDGE_CASE:
        over.update({"render.spp": spp, "render.edge_spp": spp + EDGE_EXTRA_SPP})
    spec = load_scene(HOVER, overrides=over)
    times = []
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(reps + 1):         # the first builds the kernels: not timed
            t0 = time.perf_counter()
            rec = render_frame(spec.model_copy(update={"seed": spec.seed + 100 + i}), tmp, spp=spp)
            if i:
                times.append(time.perf_counter() - t0)
        images = []
        for seed in range(spec.seed, spec.seed + SEEDS):
            rec = render_frame(spec.model_copy(update={"seed": seed}), tmp, spp=spp)
            images.append(read_exr(rec.exr_path).astype(np.float64))
        np.save(out, np.stack(images))
        exposure = rec.truth["exposure"]
    if name == EDGE_CASE and rec.truth["render"]["edge_spp"] != spp + EDGE_EXTRA_SPP:
        raise SystemExit(f"{name}: no edge pass on {rec.truth['render']['variant']} (truth: "
                         f"edge_spp {rec.truth['render']['edge_spp']})")
    return {"fps": 1.0 / statistics.median(times), "spp": spp, "exposure": exposure}


def worker(variant: str, size: dict, spp: int, reps: int, folder: Path) -> dict:
    from deckmark.render.variant import ensure_variant

    got = ensure_variant(variant)
    result = {name: render_case(name, size, spp, reps, folder / f"{variant}-{i}.npy") | {"variant": got}
              for i, name in enumerate(CASES)}
    return {**result, "corners": face_on_corners(spp)}


def run_worker(variant: str, args, folder: Path) -> dict:
    """The renders of ``variant`` in a process of their own; its images under ``folder/<variant>-<i>.npy``."""
    folder.mkdir()
    out = subprocess.run([sys.executable, __file__, "--worker", variant, "--spp", str(args.spp), "--reps",
                          str(args.reps), "--width", str(args.width), "--height", str(args.height),
                          "--folder", str(folder)], capture_output=True, text=True, cwd=str(ROOT))
    for line in out.stdout.splitlines():
        if line.startswith("RESULT "):
            return json.loads(line[7:])
    raise SystemExit(f"the {variant} renders failed:\n{out.stderr[-3000:]}")


def to_dn(radiance: np.ndarray, exposure: dict) -> np.ndarray:
    """Linear 8-bit numbers of radiance at a frame's recorded exposure (no noise, no response curve)."""
    from deckmark.render.load import load_scene
    from deckmark.render.sensor import dn_per_electron, electrons

    spec = load_scene(HOVER)
    return electrons(radiance, spec, exposure["exposure_s"]) * dn_per_electron(spec, exposure["gain"])


def compare(device: np.ndarray, llvm: np.ndarray, exposure: dict) -> tuple[float, float, float]:
    """(largest |mean difference| in DN, share of pixels beyond SIGMAS standard deviations, the
    share expected of agreeing renderers): Welch's t per pixel over SEEDS renders a variant."""
    from scipy.stats import t as student_t

    d, l_ = to_dn(device, exposure), to_dn(llvm, exposure)
    k = d.shape[0]
    diff = d.mean(axis=0) - l_.mean(axis=0)
    # a noise-free pixel (flat sky, black outside the lens) has sigma at the floor: any
    # difference there counts against the renderers
    sigma = np.sqrt(np.maximum((d.var(axis=0, ddof=1) + l_.var(axis=0, ddof=1)) / k, 1e-6))
    expected = 2 * student_t.sf(SIGMAS, 2 * (k - 1))
    return float(np.max(np.abs(diff))), float(np.mean(np.abs(diff) > SIGMAS * sigma)), float(expected)


def face_on_corners(spp: int) -> dict:
    """libapriltag's corners on the thesis face-on frame: each tag's worst distance to the truth (px)."""
    import cv2

    from deckmark.bench.detect import DetectorConfig, make_detector
    from deckmark.render.frame import render_frame
    from deckmark.render.load import load_scene

    with tempfile.TemporaryDirectory() as tmp:
        rec = render_frame(load_scene(ROOT / "scenarios/render/thesis-faceon.yaml"), tmp, spp=spp)
        img = cv2.imread(str(rec.png_path), cv2.IMREAD_GRAYSCALE)
        with make_detector(DetectorConfig(family="tagCustom48h12[0-3]", bits_corrected=2)) as det:
            found = det.detect(img)
    truth = {t["id"]: np.asarray(t["corners_px"], float) for t in rec.truth["tags"]}
    return {str(d.id): float(np.max(np.hypot(*(np.asarray(d.corners_px) - truth[d.id]).T)))
            for d in found if d.id in truth}


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--variant", default=None, help="default: cuda_ad_mono when a GPU is present, else llvm_ad_mono")
    ap.add_argument("--spp", type=int, default=16, help="samples per pixel of every render (default 16)")
    ap.add_argument("--reps", type=int, default=3, help="timed frames per case and variant (default 3)")
    ap.add_argument("--width", type=int, default=640, help="image width in pixels (default 640)")
    ap.add_argument("--height", type=int, default=480, help="image height in pixels (default 480)")
    ap.add_argument("--worker", default=None, help=argparse.SUPPRESS)
    ap.add_argument("--folder", default=None, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.worker:
        size = {"camera.width_px": args.width, "camera.height_px": args.height}
        print("RESULT " + json.dumps(worker(args.worker, size, args.spp, args.reps, Path(args.folder))), flush=True)
        return 0
    # importing deckmark.render (here via .variant) points Dr.Jit at LLVM >= 18 before it loads
    from deckmark.render.variant import has_cuda

    variant = args.variant or ("cuda_ad_mono" if has_cuda() else "llvm_ad_mono")
    if not variant.startswith("cuda"):
        print(f"no GPU here (or --variant {variant}): comparing {variant} with llvm_ad_mono checks this script only")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        dev = run_worker(variant, args, folder / "device")
        ref = run_worker("llvm_ad_mono", args, folder / "reference")
        print(f"{f'frame, {args.width}x{args.height}, {args.spp} spp':<26}{dev['base']['variant'] + ' fps':>18}"
              f"{'llvm fps':>10}{'max |diff| DN':>15}{'> ' + str(SIGMAS) + ' sigma':>12}{'expected':>10}")
        ok = True
        for i, name in enumerate(CASES):
            a = np.load(folder / "device" / f"{variant}-{i}.npy")
            b = np.load(folder / "reference" / f"llvm_ad_mono-{i}.npy")
            worst, share, expected = compare(a, b, ref[name]["exposure"])
            # edge pixels' noise is heavier-tailed than a normal's: allow twice the share, plus 0.1 %
            ok &= share <= 2 * expected + 1e-3 and math.isfinite(worst)
            print(f"{name:<26}{dev[name]['fps']:>18.2f}{ref[name]['fps']:>10.2f}{worst:>15.2f}{share * 100:>11.3f}%"
                  f"{expected * 100:>9.3f}%")
    # the face-on ground-truth check: each variant's worst corner error against the truth, alike
    worst = {k: max(v["corners"].values(), default=math.nan) for k, v in (("device", dev), ("llvm", ref))}
    same = set(dev["corners"]) == set(ref["corners"]) and bool(dev["corners"])
    agree = same and abs(worst["device"] - worst["llvm"]) <= CORNER_TOLERANCE_PX
    ok &= agree
    print(f"face-on corners against the truth: worst {worst['device']:.3f} px on {variant}, {worst['llvm']:.3f} px on "
          f"llvm_ad_mono (tags {sorted(dev['corners'])}, {sorted(ref['corners'])}): "
          f"{'OK' if agree else 'FAILED'} within {CORNER_TOLERANCE_PX} px")
    print("device check", "OK" if ok else "FAILED")
    return 0 if ok else 1


if __name__ == "__main__":
    os.environ.setdefault("PYTHONUNBUFFERED", "1")
    sys.exit(main())
