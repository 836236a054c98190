"""Confidence intervals: coverage by simulation on known distributions, the exact quantile
interval against SciPy's binomial, the verdict of two samples compared.

The coverage band: over N independent seeds the number of intervals that cover the true
value is Binomial(N, p) with p the true coverage; the test accepts the central 99.9 % of
Binomial(N, 0.95) (for the exact quantile intervals, of Binomial(N, exact coverage)). With
N = 1000 that is 95 % ± 2.3 points: a method covering 92 % or 98 % fails, and a correct one
fails one run in a thousand.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats

from fivebar_smc.analysis.intervals import (
    IntervalError,
    compare_means,
    mean_interval,
    order_statistic_ranks,
    quantile_interval,
    samples_for_width,
)

SEEDS = 1000


def _band(p: float, n: int = SEEDS) -> tuple[float, float]:
    """The central 99.9 % of Binomial(n, p) (counts)."""
    return stats.binom.ppf(0.0005, n, p), stats.binom.ppf(0.9995, n, p)


@pytest.mark.parametrize(
    "draw, size, true_mean",
    [(lambda r, n: r.normal(3.0, 2.0, n), 40, 3.0),
     (lambda r, n: r.exponential(1.0, n), 100, 1.0)],  # skewed, as a sweep's errors are
    ids=["normal", "exponential"],
)  # fmt: skip
def test_the_mean_interval_covers_the_true_mean_95_percent_of_seeds(draw, size, true_mean):
    hits = 0
    for s in range(SEEDS):
        ci = mean_interval(draw(np.random.default_rng(10_000 + s), size), resamples=1000, seed=s)
        hits += ci.low <= true_mean <= ci.high
    low, high = _band(0.95)
    assert low <= hits <= high, f"{hits} of {SEEDS} covered; band [{low:g}, {high:g}]"


@pytest.mark.parametrize("q", [0.5, 0.95])
def test_the_quantile_interval_covers_the_true_quantile_at_its_exact_rate(q):
    """Exponential(1) samples: the true q-quantile is -ln(1 - q)."""
    n, true = 150, -math.log1p(-q)
    _, _, coverage = order_statistic_ranks(n, q)
    hits = 0
    for s in range(SEEDS):
        ci = quantile_interval(np.random.default_rng(s).exponential(1.0, n), q)
        hits += ci.low <= true <= ci.high
    low, high = _band(coverage)
    assert coverage >= 0.95
    assert low <= hits <= high, f"{hits} of {SEEDS} covered; band [{low:g}, {high:g}]"


@pytest.mark.parametrize("n, q", [(20, 0.5), (150, 0.5), (150, 0.95), (72, 0.95), (5000, 0.95)])
def test_the_order_statistic_ranks_are_the_equal_tailed_binomial_ones(n, q):
    """Coverage F(u-1) - F(l-1) by SciPy; each tail at most 2.5 %, and neither rank could
    move inward without a tail exceeding it."""
    lo, hi, coverage = order_statistic_ranks(n, q)
    F = lambda k: stats.binom.cdf(k, n, q)  # noqa: E731
    assert coverage == pytest.approx(F(hi - 1) - F(lo - 1), abs=1e-9)
    assert F(lo - 1) <= 0.025 < F(lo)
    assert 1 - F(hi - 1) <= 0.025 < 1 - F(hi - 2)


def test_too_few_samples_for_a_quantile_interval_say_how_many_are_needed():
    """0.95^71 = 0.026 > 0.025 >= 0.95^72: the largest sample is below the 95 % quantile
    too often below 72 samples."""
    assert 0.95**71 > 0.025 >= 0.95**72
    order_statistic_ranks(72, 0.95)
    with pytest.raises(IntervalError, match="needs at least 72 samples; has 71"):
        quantile_interval(np.arange(71.0), 0.95)


def test_a_shift_of_one_standard_deviation_is_distinguished_and_none_is_not_too_often():
    r = np.random.default_rng(1)
    c = compare_means(r.normal(0, 1, 200), r.normal(1, 1, 200), names=("A", "B"))
    assert c.verdict == "A < B (95 % CI of the difference excludes 0)"
    assert not c.overlap and c.difference.high < 0
    # Equal means: "distinguished" is a false alarm, at 5 % nominal over the seeds.
    alarms = sum(compare_means(*np.random.default_rng(s).normal(0, 1, (2, 60)), resamples=500,
                               seed=s).verdict != "not distinguished" for s in range(SEEDS))  # fmt: skip
    low, high = _band(0.05)
    assert low <= alarms <= high


def test_pairing_finds_a_small_difference_on_shared_draws_that_unpaired_cannot():
    """Two laws on one sweep's plants: the plant dominates both figures; B is 0.01 worse."""
    r = np.random.default_rng(2)
    plant = r.normal(0, 1, 200)
    a, b = plant + 0.001 * r.normal(size=200), plant + 0.01 + 0.001 * r.normal(size=200)
    paired = compare_means(a, b, paired=True)
    unpaired = compare_means(a, b)
    assert paired.verdict.startswith("A < B") and paired.difference.method.startswith("paired")
    assert unpaired.verdict == "not distinguished" and unpaired.overlap
    assert paired.difference.estimate == pytest.approx(np.mean(a - b), rel=1e-12)


def test_the_sample_count_for_a_width_gives_about_that_width():
    """Normal(0, 2): the analytic count for a 95 % width w is (2 · 1.96 · 2 / w)²; a pilot
    of 400 estimates σ to 3.5 % (1/√800), so the count within ±21 % (3σ of σ²) and the
    width within ±12 %."""
    r = np.random.default_rng(3)
    width = 0.2
    n, why = samples_for_width(r.normal(0, 2, 400), width)
    analytic = (2 * stats.norm.ppf(0.975) * 2 / width) ** 2
    assert 0.79 * analytic <= n <= 1.21 * analytic
    assert f"so {n} samples for 0.2" in why and why.startswith(
        "400 samples gave a 95 % interval of the mean"
    )
    assert mean_interval(r.normal(0, 2, n)).width == pytest.approx(width, rel=0.12)
    assert samples_for_width(r.normal(0, 2, 50), 100.0)[0] == 50  # never fewer than the pilot


def test_intervals_record_how_they_were_made_and_repeat_with_the_seed():
    x = np.random.default_rng(4).exponential(1.0, 80)
    a, b = mean_interval(x, seed=7), mean_interval(x, seed=7)
    assert a == b and a.method == "bootstrap percentile, 2000 resamples, seed 7"
    assert a.low < x.mean() < a.high
    assert quantile_interval(x, 0.5).method.startswith("order statistics x_(")


TWENTY = [float(k % 7) for k in range(20)]


@pytest.mark.parametrize(
    "call, message",
    [(lambda: mean_interval([1.0, np.nan, 2.0]), "1 non-finite values"),
     (lambda: mean_interval([1.0]), "1 samples; needs at least 20"),
     # The trial's case: 2 samples gave about [min, max] as a "95 %" interval.
     (lambda: mean_interval([1.0, 2.0]), r"2 samples; needs at least 20 \(a percentile bootstrap covers"),
     (lambda: compare_means(TWENTY[:19], TWENTY), "19 samples; needs at least 20"),
     (lambda: mean_interval(TWENTY, level=1.5), "allowed 0 < level < 1"),
     (lambda: compare_means(TWENTY, [*TWENTY, 3.0], paired=True), "needs equal lengths"),
     (lambda: samples_for_width(TWENTY, 0.0), "allowed a finite number > 0")],
)  # fmt: skip
def test_bad_samples_are_refused_with_the_reason(call, message):
    with pytest.raises(IntervalError, match=message):
        call()
