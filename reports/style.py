"""One matplotlib style for every deckmark report (Agg backend, no display needed).

Plots are drawn at a fixed size and resolution so that the pages look alike, with
axis labels that carry units and a palette that keeps one colour per layout/camera.
"""

from __future__ import annotations

import io
import math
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
