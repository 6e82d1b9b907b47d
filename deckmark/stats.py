"""Intervals for every figure the suite reports, and the rule that says whether they decide.

Rates (recall, detection, false positives, fits-budget fraction) are binomial counts: they
get the exact Clopper-Pearson interval, which never claims less uncertainty than the data
allow (a zero count gives ``[0, upper]``). Everything else (thresholds, ranges, percentiles,
pose errors) gets a seeded percentile bootstrap that resamples frames, the unit the bench
renders independently; its number of resamples is returned with it, so that a table can say
how it was made.

Two candidates are *separated* when their intervals do not overlap; a verdict drawn from
overlapping intervals, or from fewer than ``MIN_FRAMES`` frames in a bin, is "not decided".
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

CONFIDENCE = 0.95       # two-sided, unless a caller sets its own
N_RESAMPLES = 1000      # bootstrap resamples
BOOTSTRAP_SEED = 20221  # fixed, so that a report made twice from the same data is the same
MIN_FRAMES = 10         # fewer frames than this in a bin and no verdict rests on that bin


def _check_confidence(confidence: float) -> float:
    if not 0.0 < float(confidence) < 1.0:
        raise ValueError(f"expected a confidence level between 0 and 1 (exclusive), got {confidence!r}")
    return float(confidence)


def clopper_pearson(k, n, confidence: float = CONFIDENCE):
    """Exact two-sided binomial interval of a rate ``k / n``.

    Parameters
    ----------
    k, n : int or array of int
        Successes and trials (``0 <= k <= n``); broadcast against each other.
    confidence : float
        Coverage of the interval (0.95: each tail 2.5 %).

    Returns
    -------
    lo, hi : float or ndarray
        The bounds (fractions). ``k = 0`` gives ``lo = 0`` and ``k = n`` gives ``hi = 1``;
        ``n = 0`` gives NaN for both (no data, no rate).

    Examples
    --------
    >>> lo, hi = clopper_pearson(0, 20)
    >>> round(float(hi), 4)   # "0 of 20" only says "under about 17 %"
    0.1684
    """
    from scipy.special import betaincinv

    alpha = 1.0 - _check_confidence(confidence)
    k_arr, n_arr = np.broadcast_arrays(np.asarray(k, dtype=float), np.asarray(n, dtype=float))
    if np.any(k_arr < 0) or np.any(k_arr > n_arr) or np.any(n_arr < 0):
        raise ValueError("expected counts with 0 <= k <= n")
    with np.errstate(invalid="ignore", divide="ignore"):
        # the beta quantiles of the binomial tails (the textbook Clopper-Pearson construction)
        lo = np.where(k_arr > 0, betaincinv(k_arr, n_arr - k_arr + 1.0, alpha / 2.0), 0.0)
        hi = np.where(k_arr < n_arr, betaincinv(k_arr + 1.0, n_arr - k_arr, 1.0 - alpha / 2.0), 1.0)
    none = n_arr == 0
    lo = np.where(none, np.nan, lo)
    hi = np.where(none, np.nan, hi)
    if lo.ndim == 0:
        return float(lo), float(hi)
    return lo, hi


def expected_interval_width(n, p: float = 0.5, confidence: float = CONFIDENCE) -> np.ndarray:
    """Width of the Clopper-Pearson interval expected at ``n`` trials of a rate ``p``.

    The mean over the binomial distribution of ``k`` of ``hi - lo``; what ``--plan`` prints
    for a planned bin. ``p = 0.5`` is the widest case.
    """
    from scipy.stats import binom

    n_arr = np.atleast_1d(np.asarray(n, dtype=int))
    out = np.empty(n_arr.shape, dtype=float)
    for i, m in enumerate(n_arr.ravel()):
        if m <= 0:
            out.ravel()[i] = np.nan
            continue
        ks = np.arange(m + 1)
        lo, hi = clopper_pearson(ks, np.full_like(ks, m), confidence)
        out.ravel()[i] = float(np.sum(binom.pmf(ks, m, p) * (hi - lo)))
    return out if np.ndim(n) else out[0]


@dataclass(frozen=True)
class Interval:
    """A point estimate with its interval and what it was made of."""

    value: float
    lo: float
    hi: float
    n: int               # frames (or trials) behind it
    method: str          # "clopper-pearson" or "bootstrap"
    resamples: int = 0   # bootstrap resamples (0 for an exact interval)

    def overlaps(self, other: "Interval") -> bool:
        """Whether the two intervals share a point (NaN bounds count as overlapping)."""
        if not all(np.isfinite([self.lo, self.hi, other.lo, other.hi])):
            return True
        return self.lo <= other.hi and other.lo <= self.hi


def rate(k: int, n: int, confidence: float = CONFIDENCE) -> Interval:
    """``k / n`` with its Clopper-Pearson interval."""
    lo, hi = clopper_pearson(int(k), int(n), confidence)
    return Interval(k / n if n else float("nan"), lo, hi, int(n), "clopper-pearson")


def bootstrap(values: Sequence | np.ndarray, statistic: Callable[[np.ndarray], float], *,
              confidence: float = CONFIDENCE, resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED,
              strata: Sequence | np.ndarray | None = None) -> Interval:
    """Percentile bootstrap interval of ``statistic`` over ``values`` (one per frame).

    Parameters
    ----------
    values : array, shape (n,) or (n, m)
        One entry (row) per frame; rows are resampled with replacement.
    statistic : callable
        Maps an array like ``values`` to a float (NaN allowed: such resamples are dropped,
        and the interval is NaN when more than half of them are).
    confidence : float
        Coverage (the percentiles ``(1 - confidence) / 2`` and ``(1 + confidence) / 2``).
    resamples : int
        Number of bootstrap resamples.
    seed : int
        Seed of the resampling, so the interval is reproducible.
    strata : array, shape (n,), optional
        Resample within each stratum (e.g. a range bin), keeping its size: for a statistic of
        a curve over bins, such as the largest range whose recall passes.

    Returns
    -------
    Interval
        ``value`` is the statistic of the data as given.
    """
    alpha = 1.0 - _check_confidence(confidence)
    data = np.asarray(values)
    n = len(data)
    point = float(statistic(data)) if n else float("nan")
    if n == 0:
        return Interval(point, np.nan, np.nan, 0, "bootstrap", resamples)
    rng = np.random.default_rng(seed)
    if strata is None:
        groups = [np.arange(n)]
    else:
        labels = np.asarray(strata)
        if len(labels) != n:
            raise ValueError(f"expected one stratum per value ({n}), got {len(labels)}")
        _, codes = np.unique(labels.astype(str), return_inverse=True)
        groups = [np.flatnonzero(codes == c) for c in range(codes.max() + 1)]
    stats = np.empty(resamples, dtype=float)
    for r in range(resamples):
        idx = np.concatenate([g[rng.integers(0, len(g), len(g))] for g in groups])
        stats[r] = statistic(data[idx])
    finite = stats[np.isfinite(stats)]
    if len(finite) < resamples / 2:
        return Interval(point, np.nan, np.nan, n, "bootstrap", resamples)
    lo, hi = np.quantile(finite, [alpha / 2.0, 1.0 - alpha / 2.0])
    return Interval(point, float(lo), float(hi), n, "bootstrap", resamples)


@dataclass(frozen=True)
class Verdict:
    """The outcome of comparing the best candidate with the runner-up on one figure."""

    decided: bool
    margin: float        # best minus runner-up, in the figure's unit (sign: best is better)
    reason: str          # why it is not decided, or "" when it is


def compare(best: Interval, runner_up: Interval, *, higher_is_better: bool = True,
            min_frames: int = MIN_FRAMES) -> Verdict:
    """Whether ``best`` is better than ``runner_up`` beyond the intervals' overlap."""
    margin = (best.value - runner_up.value) * (1.0 if higher_is_better else -1.0)
    if min(best.n, runner_up.n) < min_frames:
        return Verdict(False, margin, f"fewer than {min_frames} frames behind one of them "
                                      f"({best.n} and {runner_up.n})")
    if best.overlaps(runner_up):
        return Verdict(False, margin, f"their {100 * CONFIDENCE:g} % intervals overlap "
                                      f"([{best.lo:.3g}, {best.hi:.3g}] and [{runner_up.lo:.3g}, {runner_up.hi:.3g}])")
    return Verdict(True, margin, "")


def frames_to_separate(p_best: float, p_other: float, confidence: float = CONFIDENCE,
                       max_frames: int = 100_000) -> int | None:
    """Smallest frames per candidate at which rates ``p_best`` and ``p_other`` (fractions)
    would give non-overlapping Clopper-Pearson intervals, the counts at their expected values.

    What a "not decided" verdict says more data would take; None if not within ``max_frames``
    (or the rates are equal).
    """
    if not (np.isfinite(p_best) and np.isfinite(p_other)) or p_best == p_other:
        return None
    hi_p, lo_p = max(p_best, p_other), min(p_best, p_other)

    def separated(n: int) -> bool:
        a_lo, _ = clopper_pearson(round(hi_p * n), n, confidence)
        _, b_hi = clopper_pearson(round(lo_p * n), n, confidence)
        return a_lo > b_hi

    n = 1
    while n <= max_frames and not separated(n):
        n *= 2
    if n > max_frames:
        return None
    lo, hi = n // 2, n  # separated(hi); search the smallest
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if separated(mid):
            hi = mid
        else:
            lo = mid
    return hi


def bootstrap_quantiles(values: Sequence | np.ndarray, qs: Sequence[float], *, confidence: float = CONFIDENCE,
                        resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> list[Interval]:
    """Percentile bootstrap intervals of quantiles ``qs`` (0-1; 0.5 the median, 0 the minimum)
    of ``values`` (one per frame), all from the same resamples: fast where :func:`bootstrap`
    would loop."""
    alpha = 1.0 - _check_confidence(confidence)
    x = np.asarray(values, dtype=float)
    x = x[np.isfinite(x)]
    n = len(x)
    if n == 0:
        return [Interval(np.nan, np.nan, np.nan, 0, "bootstrap", resamples) for _ in qs]
    rng = np.random.default_rng(seed)
    samples = x[rng.integers(0, n, (resamples, n))]
    out = []
    for q in qs:
        stat = np.quantile(samples, q, axis=1)
        lo, hi = np.quantile(stat, [alpha / 2.0, 1.0 - alpha / 2.0])
        out.append(Interval(float(np.quantile(x, q)), float(lo), float(hi), n, "bootstrap", resamples))
    return out


def resample_bin_counts(detected, frames, *, resamples: int = N_RESAMPLES, seed: int = BOOTSTRAP_SEED) -> np.ndarray:
    """Detected counts of each bin in ``resamples`` bootstrap resamples of its frames.

    Resampling the ``n`` frames of a bin with replacement, ``k`` of them detected, makes the
    resampled count a Binomial(n, k/n) draw: drawn directly, shape ``(resamples, bins)``.
    """
    k = np.asarray(detected, dtype=float)
    n = np.asarray(frames, dtype=np.int64)
    p = np.divide(k, n, out=np.zeros_like(k), where=n > 0)
    rng = np.random.default_rng(seed)
    return rng.binomial(n[None, :], p[None, :], size=(resamples, len(n)))


def with_rate_interval(table, k: str, n: str, name: str, confidence: float = CONFIDENCE, scale: float = 1.0):
    """``table`` (a DataFrame) with ``name = scale * k / n`` and its Clopper-Pearson ``name_lo``, ``name_hi``."""
    kk = np.asarray(table[k], dtype=float)
    nn = np.asarray(table[n], dtype=float)
    valid = np.isfinite(kk) & np.isfinite(nn) & (nn > 0)
    kk_c = np.where(valid, np.minimum(kk, nn), 0.0)
    nn_c = np.where(valid, nn, 1.0)
    lo, hi = clopper_pearson(kk_c, nn_c, confidence)
    out = table.copy()
    out[name] = np.where(valid, scale * kk_c / nn_c, np.nan)
    out[f"{name}_lo"] = np.where(valid, scale * np.asarray(lo), np.nan)
    out[f"{name}_hi"] = np.where(valid, scale * np.asarray(hi), np.nan)
    return out


def interval_text(value: float, lo: float, hi: float, n: int | None = None, *, scale: float = 1.0,
                  digits: int = 3, unit: str = "") -> str:
    """``93 [81, 99] % (n = 40)``: a figure as every report prints it (value, interval, n)."""
    def f(v: float) -> str:
        return "n/a" if not np.isfinite(v) else f"{scale * v:.{digits}g}"

    text = f"{f(value)} [{f(lo)}, {f(hi)}]{unit}"
    return text if n is None else f"{text} (n = {n})"
