"""How a report says whether its pick is decided: the margin over the runner-up, in intervals.

A pick is *decided* on a figure when the best candidate's interval and the runner-up's do not
overlap and every bin behind them holds at least ``stats.MIN_FRAMES`` frames. Otherwise the
report says "not decided", and what more data would decide it: for a rate, the frames per
candidate at which the two rates seen would separate (``stats.frames_to_separate``); for a
bootstrap figure, the frames at which the intervals, narrowing as one over the square root of
n, would stop overlapping.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pandas as pd

from deckmark import stats


@dataclass(frozen=True)
class Figure:
    """One figure of a candidate, as the verdict reads it from a table row."""

    name: str               # what it is, in words ("envelope recall")
    column: str             # the table column (with ``_lo``/``_hi`` beside it)
    n_column: str           # the column holding its n
    higher_is_better: bool
    scale: float = 1.0      # shown as value * scale
    unit: str = ""
    rate: bool = False      # a binomial rate (Clopper-Pearson) rather than a bootstrap figure


def interval(row: pd.Series, figure: Figure) -> stats.Interval:
    """The row's figure as an Interval (NaN where the table lacks it)."""
    def get(col: str) -> float:
        v = row.get(col, np.nan)
        return float(v) if v is not None and pd.notna(v) else np.nan

    n = row.get(figure.n_column, 0)
    n = int(n) if n is not None and pd.notna(n) else 0
    return stats.Interval(get(figure.column), get(f"{figure.column}_lo"), get(f"{figure.column}_hi"), n,
                          "clopper-pearson" if figure.rate else "bootstrap")


def text(iv: stats.Interval, figure: Figure) -> str:
    """``98 [93, 100] % (n = 60)``."""
    return stats.interval_text(iv.value, iv.lo, iv.hi, iv.n, scale=figure.scale, unit=figure.unit)


def frames_to_decide(best: stats.Interval, other: stats.Interval, figure: Figure) -> int | None:
    """Frames per candidate that would separate the two, were the figures to hold; None if never."""
    if figure.rate:
        return stats.frames_to_separate(best.value, other.value)
    gap = abs(best.value - other.value)
    half = [(iv.hi - iv.lo) / 2.0 for iv in (best, other)]
    if not (gap > 0 and all(np.isfinite(half)) and best.n and other.n):
        return None
    # each half-width shrinks as 1/sqrt(n): n' = n * ((h1 + h2) / gap)^2
    n = max(best.n, other.n)
    return int(math.ceil(n * ((half[0] + half[1]) / gap) ** 2))


@dataclass(frozen=True)
class Decision:
    decided: bool
    sentence: str            # "decided: ..." or "not decided: ...", for the answer
    margin: float            # best minus runner-up in the figure's unit (sign: better is positive)


def decide(best: pd.Series, runner_up: pd.Series, figure: Figure, *, best_name: str, runner_name: str,
           fewest_frames: tuple[int, int] | None = None) -> Decision:
    """Compare two candidates on ``figure``; ``fewest_frames``: the fewest frames in any bin
    behind each (a bin under ``stats.MIN_FRAMES`` leaves the pick not decided)."""
    a, b = interval(best, figure), interval(runner_up, figure)
    verdict = stats.compare(a, b, higher_is_better=figure.higher_is_better, min_frames=1)
    margin = verdict.margin * figure.scale + 0.0  # no "-0"
    facts = (f"{figure.name} {text(a, figure)} for {best_name} against {text(b, figure)} for {runner_name} "
             f"(margin {margin:+.3g}{figure.unit})")
    thin = fewest_frames is not None and min(fewest_frames) < stats.MIN_FRAMES
    if verdict.decided and not thin:
        return Decision(True, f"decided: {facts}", margin)
    reasons = []
    if thin:
        reasons.append(f"a range bin holds only {min(fewest_frames)} frames (fewer than {stats.MIN_FRAMES})")
    if not verdict.decided:
        reasons.append("the 95 % intervals overlap")
    need = frames_to_decide(a, b, figure) if not verdict.decided else None
    more = (f"; about {need} frames per candidate would separate them if these figures hold"
            if need is not None else "")
    if need is None and not verdict.decided:
        more = "; no number of frames would separate figures this close" if a.value == b.value else ""
    return Decision(False, f"not decided: {facts}; {' and '.join(reasons)}{more}", margin)
