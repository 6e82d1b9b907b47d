"""Device check: the thesis face-on frame on cuda_ad_mono (if a GPU is here), timings and corner agreement.

Prints the variant, render seconds at 16 and 64 spp (640x480), and the largest distance between
libapriltag's corners and the ground truth for each decoded tag. Run with
``.venv/bin/python scripts/render_device_check.py`` (add ``--variant llvm_ad_mono`` to compare).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--variant", default=None, help="default: cuda_ad_mono when a GPU is present, else the best here")
    args = ap.parse_args()
    # importing deckmark.render (here via .variant) points Dr.Jit at LLVM >= 18 before it loads
    from deckmark.render.variant import choose_variant, ensure_variant

    want = args.variant or ("cuda_ad_mono" if choose_variant().startswith("cuda") else None)
    variant = ensure_variant(want)
    import apriltag
    import cv2
    import numpy as np

    from deckmark.render.frame import render_frame
    from deckmark.render.load import load_scene

    scene = load_scene(ROOT / "scenarios/render/thesis-faceon.yaml")
    print(f"variant {variant}")
    for spp in (16, 64):
        times = []
        for _ in range(4):
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                rec = render_frame(scene, tmp, spp=spp)
                times.append((time.perf_counter() - t0, rec.render_s))
        steady = times[1:]
        print(f"spp {spp}: render_frame median {statistics.median(t for t, _ in steady):.3f} s, "
              f"mi.render median {statistics.median(r for _, r in steady):.3f} s (first call {times[0][0]:.3f} s)")
    with tempfile.TemporaryDirectory() as tmp:
        rec = render_frame(scene, tmp, spp=16)
        img = cv2.imread(str(rec.png_path), cv2.IMREAD_GRAYSCALE)
        dets = apriltag.apriltag("tagCustom48h12").detect(img)
    truth = {t["id"]: np.array(t["corners_px"]) for t in rec.truth["tags"]}
    worst = 0.0
    for d in dets:
        err = float(np.max(np.abs(np.array(d["lb-rb-rt-lt"]) - 0.5 - truth[d["id"]])))
        worst = max(worst, err)
        print(f"tag {d['id']}: hamming {d['hamming']}, max corner error {err:.3f} px")
    ok = bool(dets) and worst < 0.3
    print("corner agreement", "OK" if ok else "FAILED", f"(worst {worst:.3f} px, limit 0.3)")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
