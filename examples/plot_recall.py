"""Load a bench run and plot recall against range, with the 95 % interval of every bin.

    .venv/bin/python examples/plot_recall.py [RUN] [PNG]

RUN is a bench output folder (``deckmark bench ... -o RUN`` or ``dm.run_bench``); without one,
the tiny scenario is benched into out/tiny-test first (seconds). The plot goes to PNG
(default RUN/recall_vs_range.png).
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

import deckmark as dm  # noqa: E402

run = Path(sys.argv[1]) if len(sys.argv) > 1 else dm.run_bench(dm.SCENARIOS_DIR / "tiny-test.yaml",
                                                               "out/tiny-test").out_dir
png = Path(sys.argv[2]) if len(sys.argv) > 2 else run / "recall_vs_range.png"

data = dm.load_results(run)
for line in data.missing:
    print(f"note: {line}")
table = dm.recall_by_range(data, by=["layout", "bits_corrected"])

fig, ax = plt.subplots(figsize=(6, 4))
for (layout, bits), curve in table.groupby(["layout", "bits_corrected"]):
    curve = curve.sort_values("range_bin_m")
    yerr = [curve["recall"] - curve["recall_lo"], curve["recall_hi"] - curve["recall"]]
    ax.errorbar(curve["range_bin_m"], curve["recall"], yerr=yerr, marker="o", capsize=3,
                label=f"{layout}, bits_corrected {bits}")
ax.set(xlabel="range (m)", ylabel="recall (95 % Clopper-Pearson interval)", ylim=(-0.05, 1.05))
ax.legend()
fig.tight_layout()
fig.savefig(png, dpi=100)
print(f"wrote {png}: {len(table)} range bins over {table['frames'].sum()} frames with the marker")
