"""deckmark.stats against an independent recomputation (scipy.stats) and its defining properties."""

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from scipy import stats as sps

from deckmark import stats


@settings(max_examples=200, deadline=None)
@given(n=st.integers(1, 5000), frac=st.floats(0, 1), confidence=st.sampled_from([0.8, 0.9, 0.95, 0.99]))
def test_clopper_pearson_equals_scipy_binomtest(n, frac, confidence):
    k = int(round(frac * n))
    lo, hi = stats.clopper_pearson(k, n, confidence)
    ref = sps.binomtest(k, n).proportion_ci(confidence_level=confidence, method="exact")
    assert lo == pytest.approx(ref.low, abs=1e-12, rel=1e-9)
    assert hi == pytest.approx(ref.high, abs=1e-12, rel=1e-9)


@settings(max_examples=100, deadline=None)
@given(n=st.integers(1, 2000), frac=st.floats(0, 1))
def test_clopper_pearson_bounds_put_half_alpha_in_each_binomial_tail(n, frac):
    # the definition: P(X >= k | lo) = alpha/2 and P(X <= k | hi) = alpha/2
    k = int(round(frac * n))
    lo, hi = stats.clopper_pearson(k, n, 0.95)
    if k > 0:
        assert sps.binom.sf(k - 1, n, lo) == pytest.approx(0.025, rel=1e-6)
    else:
        assert lo == 0.0
    if k < n:
        assert sps.binom.cdf(k, n, hi) == pytest.approx(0.025, rel=1e-6)
    else:
        assert hi == 1.0


def test_zero_counts_give_the_upper_bound_the_rule_of_three_approximates():
    # 0 of 20 candidate quads says "under about 17 %", not 0 %
    lo, hi = stats.clopper_pearson(0, 20)
    assert lo == 0.0 and hi == pytest.approx(1 - 0.025 ** (1 / 20))
    assert 0.16 < hi < 0.17
    # 0 of 10^7: about 3.7 / 10^7 (two-sided 95 %: -ln(0.025) = 3.69)
    _, hi = stats.clopper_pearson(0, 10**7)
    assert hi * 1e7 == pytest.approx(-np.log(0.025), rel=1e-5)


def test_clopper_pearson_is_vectorised_and_rejects_impossible_counts():
    lo, hi = stats.clopper_pearson(np.array([0, 3, 10]), np.array([10, 10, 10]))
    for i, k in enumerate([0, 3, 10]):
        assert (lo[i], hi[i]) == pytest.approx(stats.clopper_pearson(k, 10))
    assert all(np.isnan(stats.clopper_pearson(0, 0)))
    with pytest.raises(ValueError):
        stats.clopper_pearson(11, 10)
    with pytest.raises(ValueError):
        stats.clopper_pearson(1, 10, confidence=1.0)


def test_expected_interval_width_shrinks_as_one_over_root_n():
    w = stats.expected_interval_width(np.array([25, 100, 400]))
    assert np.all(np.diff(w) < 0)
    # at p = 0.5 the width approaches the normal one, 2 * 1.96 * sqrt(0.25 / n)
    assert w[2] == pytest.approx(2 * 1.96 * 0.5 / 20, rel=0.05)


def test_bootstrap_of_the_median_matches_scipy_percentile_bootstrap():
    x = np.random.default_rng(3).lognormal(size=200)
    ours = stats.bootstrap(x, np.median, resamples=4000)
    ref = sps.bootstrap((x,), np.median, n_resamples=4000, method="percentile",
                        rng=np.random.default_rng(5)).confidence_interval
    assert ours.value == np.median(x) and ours.n == 200 and ours.resamples == 4000
    spread = ref.high - ref.low
    assert abs(ours.lo - ref.low) < 0.1 * spread and abs(ours.hi - ref.high) < 0.1 * spread
    # seeded: the same interval twice
    assert stats.bootstrap(x, np.median, resamples=4000) == ours


def test_stratified_bootstrap_keeps_each_stratum_size():
    sizes = []

    def count_a(v):
        sizes.append(int(np.sum(v == 0)))
        return float(np.mean(v))

    values = np.array([0] * 7 + [1] * 3)
    stats.bootstrap(values, count_a, strata=values, resamples=50)
    assert set(sizes) == {7}


def test_compare_says_not_decided_on_overlap_or_few_frames():
    a, b = stats.rate(50, 50), stats.rate(20, 50)
    assert stats.compare(a, b).decided
    close = stats.compare(stats.rate(48, 50), stats.rate(46, 50))
    assert not close.decided and "overlap" in close.reason
    few = stats.compare(stats.rate(5, 5), stats.rate(0, 5))
    assert not few.decided and "fewer than" in few.reason
    # lower is better: the margin's sign follows
    v = stats.compare(stats.Interval(1.0, 0.9, 1.1, 30, "bootstrap"), stats.Interval(2.0, 1.9, 2.1, 30, "bootstrap"),
                      higher_is_better=False)
    assert v.decided and v.margin == pytest.approx(1.0)


def test_frames_to_separate_is_the_smallest_n_that_separates():
    n = stats.frames_to_separate(0.99, 0.8)
    assert n is not None
    sep = lambda m: stats.clopper_pearson(round(0.99 * m), m)[0] > stats.clopper_pearson(round(0.8 * m), m)[1]
    assert sep(n) and not sep(n - 1)
    assert stats.frames_to_separate(0.5, 0.5) is None
