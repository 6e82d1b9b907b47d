"""One matplotlib style for every deckmark report (Agg backend, no display needed).

Plots are drawn at a fixed size and resolution so that the pages look alike, with
axis labels that carry units and a palette that keeps one colour per layout/camera.
"""

from __future__ import annotations

import io
from contextlib import contextmanager

import matplotlib

matplotlib.use("Agg")  # reports are written headless; never open a window

import matplotlib.pyplot as plt  # noqa: E402

# Colour-blind-safe (Okabe-Ito) so that layouts stay tellable apart in print.
PALETTE = ["#0072B2", "#E69F00", "#009E73", "#D55E00", "#CC79A7", "#56B4E9", "#F0E442", "#000000"]

RC = {
    "figure.figsize": (6.4, 3.6),
    "figure.dpi": 100,
    "savefig.dpi": 110,
    "font.size": 9.5,
    "axes.titlesize": 10,
    "axes.labelsize": 9.5,
    "axes.grid": True,
    "grid.alpha": 0.3,
    "axes.spines.top": False,
    "axes.spines.right": False,
    "axes.prop_cycle": matplotlib.cycler(color=PALETTE),
    "legend.fontsize": 8,
    "legend.frameon": False,
    "lines.linewidth": 1.6,
    "lines.markersize": 4.5,
}


@contextmanager
def figure(nrows: int = 1, ncols: int = 1, *, size: tuple[float, float] | None = None, **kwargs):
    """A figure and its axes in the report style; closed on exit so nothing leaks."""
    with plt.rc_context(RC):
        fig, axes = plt.subplots(nrows, ncols, figsize=size or RC["figure.figsize"], squeeze=False, **kwargs)
        try:
            yield fig, axes
        finally:
            plt.close(fig)


def png_bytes(fig) -> bytes:
    """The figure as PNG bytes (tight layout), for embedding in a page."""
    with plt.rc_context(RC):
        buf = io.BytesIO()
        fig.tight_layout()
        fig.savefig(buf, format="png")
        return buf.getvalue()


def colour(i: int) -> str:
    return PALETTE[i % len(PALETTE)]
