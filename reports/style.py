"""One matplotlib style for every deckmark report (Agg backend, no display needed).

Plots are drawn at a fixed size and resolution so that the pages look alike, with
axis labels that carry units and a palette that keeps one colour per layout/camera.
"""

from __future__ import annotations

import io
import math
from contextlib import contextmanager

import matplotlib
import numpy as np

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
        # and cropped to what was drawn: a long tick label or a legend below the axes is kept whole
        fig.savefig(buf, format="png", bbox_inches="tight", pad_inches=0.08)
        return buf.getvalue()


def colour(i: int) -> str:
    return PALETTE[i % len(PALETTE)]


# SI prefixes by power of a thousand, for a number given with its unit
_PREFIX = {-15: "f", -12: "p", -9: "n", -6: "µ", -3: "m", 0: "", 3: "k", 6: "M", 9: "G", 12: "T"}
_SUPERSCRIPT = str.maketrans("-0123456789", "⁻⁰¹²³⁴⁵⁶⁷⁸⁹")
PLAIN_RANGE = (1e-3, 1e4)   # numbers shown as they are; outside, engineering notation


def _round_sig(x: float, digits: int) -> float:
    return round(x, digits - 1 - math.floor(math.log10(abs(x)))) if x else 0.0


def _plain(x: float, digits: int) -> str:
    x = _round_sig(x, digits)
    decimals = max(0, digits - 1 - math.floor(math.log10(abs(x)))) if x else 0
    text = f"{x:.{decimals}f}"
    return text.rstrip("0").rstrip(".") if "." in text else text


def number(value: float, digits: int = 3, unit: str = "") -> str:
    """A number as a reader reads it: ``digits`` significant figures, never ``2.67e+03``.

    Within ``PLAIN_RANGE`` (0.001 to 9999) as written (``2670``, ``0.0125``); outside it in
    engineering notation, the exponent a multiple of 3: with a unit as an SI prefix
    (``4.67 GB``, ``369 nm``), without one as a power of ten (``369 × 10⁻⁹``). ``unit``, when
    given, follows after a space. NaN is an em dash, infinities ∞ and −∞.

    Examples
    --------
    >>> number(2670.3), number(2670.3, unit="px"), number(3.69e-7), number(4.67e9, unit="B")
    ('2670', '2670 px', '369 × 10⁻⁹', '4.67 GB')
    """
    x = float(value)
    if math.isnan(x):
        return "—"
    if math.isinf(x):
        return "∞" if x > 0 else "−∞"
    tail = f" {unit}" if unit else ""
    x = _round_sig(x, digits)  # 9999.6 rounds to 10000: the notation follows the number shown
    if x == 0 or PLAIN_RANGE[0] <= abs(x) < PLAIN_RANGE[1]:
        return _plain(x, digits) + tail
    exp = 3 * math.floor(math.log10(abs(x)) / 3)
    mantissa = _plain(x / 10.0 ** exp, digits)
    if unit and exp in _PREFIX:
        return f"{mantissa} {_PREFIX[exp]}{unit}"
    return f"{mantissa} × 10{str(exp).translate(_SUPERSCRIPT)}{tail}"


# One marker per series as well as one colour: series that coincide stay tellable apart
MARKERS = ["o", "s", "^", "D", "v", "P", "X", "*"]
DODGE_FRACTION = 0.012       # of the x axis's span, per series step


def marker(i: int) -> str:
    return MARKERS[i % len(MARKERS)]


def dodge(x, i: int, n: int, *, span: float | None = None, fraction: float = DODGE_FRACTION):
    """``x`` shifted for series ``i`` of ``n``, so that series with equal values sit side by side
    instead of one on the other: by ``fraction`` of ``span`` (default: the span of ``x``) per
    series step, centred on the true x. The shift is drawing only; the tables keep the true x."""
    x = np.asarray(x, float)
    if n < 2:
        return x
    if span is None:
        finite = x[np.isfinite(x)]
        span = float(finite.max() - finite.min()) if finite.size > 1 else 1.0
    return x + (i - (n - 1) / 2.0) * fraction * (span or 1.0)


def legend_below(ax, ncol: int = 2, **kwargs) -> None:
    """The legend under the axes, where it hides no point."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        ax.legend(handles, labels, loc="upper center", bbox_to_anchor=(0.5, -0.2), ncol=ncol, **kwargs)


def keep_min_span(ax, values, min_span: float, *, axis: str = "y") -> None:
    """Widen the axis to at least ``min_span`` (data units) around the values, so that a change of a
    few thousandths is not drawn as a steep line across the whole plot."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if not v.size:
        return
    lo, hi = (ax.get_ylim() if axis == "y" else ax.get_xlim())
    lo, hi = min(lo, v.min()), max(hi, v.max())
    if hi - lo < min_span:
        mid = (v.min() + v.max()) / 2.0
        lo, hi = mid - min_span / 2.0, mid + min_span / 2.0
    (ax.set_ylim if axis == "y" else ax.set_xlim)(lo, hi)


POSE_AXES = ("clip", "log", "linear")
CLIP_FACTOR = 3.0            # a top value this many times the next one down is an outlier
CLIP_SHARE = 0.1             # at most this share of the values (at least one) is clipped
POSE_AXIS_WORDS = {
    "clip": f"Outliers (the top values, at most {100 * CLIP_SHARE:g} % of them, that lie over {CLIP_FACTOR:g} times "
            "the next value down) are drawn as triangles at the top edge, with their value (pose_axis: clip; log "
            "and linear are the other choices).",
    "log": "Log axes (pose_axis: log).",
    "linear": "Linear axes from the data (pose_axis: linear).",
}


def check_pose_axis(mode: str) -> None:
    """Refuse a pose-axis mode that is not one of ``POSE_AXES``, in one line."""
    from deckmark.errors import DeckmarkError

    if mode not in POSE_AXES:
        raise DeckmarkError(f"expected one of {', '.join(POSE_AXES)}, got {mode!r}", field="pose_axis")


def pose_axis(ax, values, mode: str = "clip") -> float | None:
    """Scale a pose-error axis so that one outlier does not squash the rest.

    ``clip``: where the sorted values jump by more than ``CLIP_FACTOR`` within their top
    ``CLIP_SHARE`` (a steady growth with range never does), the axis ends a little above the
    value below the jump; the ones above are to be drawn at that edge (the returned top) as
    upward triangles with their value written beside them (:func:`mark_clipped`). ``log``: a
    log axis. ``linear``: as matplotlib scales it. Returns the top when it clipped a value, else None.
    """
    check_pose_axis(mode)
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if mode == "log":
        if v.size and (v > 0).any():
            ax.set_yscale("log")
        return None
    if mode == "linear" or not v.size:
        return None
    v = np.sort(v)
    first = max(1, v.size - max(1, math.ceil(CLIP_SHARE * v.size)))
    jumps = [j for j in range(first, v.size) if v[j - 1] > 0 and v[j] > CLIP_FACTOR * v[j - 1]]
    if not jumps:
        return None
    top = 1.15 * float(v[jumps[0] - 1])
    ax.set_ylim(0.0 if v.min() >= 0 else None, top)
    return top


def mark_clipped(ax, points, top: float | None, *, unit: str = "") -> None:
    """Draw the points above a clipped axis's ``top`` at that edge, as triangles with their value.

    ``points``: (x, y, colour) of every series drawn on the axis; labels at nearly the same x are
    stacked downward so that they do not print over one another.
    """
    if top is None:
        return
    over = [(float(x), float(y), c) for x, y, c in points if np.isfinite(y) and y > top]
    span = np.ptp(ax.get_xlim()) or 1.0
    placed: list[float] = []
    for x, y, colour in sorted(over):
        ax.plot([x], [top], ls="none", marker="^", ms=7, color=colour, clip_on=False, zorder=6)
        k = sum(abs(x - p) < 0.06 * span for p in placed)
        placed.append(x)
        ax.annotate(number(y, 3, unit), (x, top), xytext=(5, -10 - 9 * k), textcoords="offset points", fontsize=7,
                    color=colour)
