"""Bench the tiny scenario (render, detect, score) and print recall by range with its exact
95 % intervals, then write the parameter-sweep report.

    .venv/bin/python examples/bench_recall.py [OUT]

scenarios/tiny-test.yaml: 160x120 frames at 16 samples per pixel of a 24-inch tag36h11 at 1 m
and 8 m, two frames each, two frames without a marker, bits_corrected 0 and 2; seconds. The
run goes to OUT (default out/tiny-test) and resumes: run it again and nothing is redone.
"""

import sys

import deckmark as dm

out = sys.argv[1] if len(sys.argv) > 1 else "out/tiny-test"
run = dm.run_bench(dm.SCENARIOS_DIR / "tiny-test.yaml", out)
print(f"{run.frames_rendered} frames rendered, {run.parts_written} parts scored, {run.parts_skipped} found done")

table = dm.recall_by_range(run.out_dir, by=["layout", "bits_corrected"])
for row in table.itertuples():
    few = "  (too few frames for a verdict)" if row.few_frames else ""
    print(f"{row.layout}  bits_corrected {row.bits_corrected}  range_bin_m {row.range_bin_m:4.1f}  "
          f"recall {row.recall:.2f} [{row.recall_lo:.3f}, {row.recall_hi:.3f}]  n {row.frames}{few}")

page = dm.make_report("sweep", run.out_dir, run.out_dir)
print(f"wrote {page}")
