"""Confidence intervals for the figures of many runs, and the verdict of two laws compared.

Three measures, numpy only:

* the mean: a seeded percentile bootstrap (:func:`mean_interval`; the seed and the
  resample count are recorded in the interval's ``method``);
* a quantile: the exact distribution-free interval between two order statistics
  (:func:`quantile_interval`): for a continuous distribution, the number of samples at or
  below the true q-quantile is Binomial(n, q), so ``[x_(l), x_(u)]`` covers it with
  probability ``F(u - 1) - F(l - 1)`` (F the binomial CDF), at least the level asked;
* the difference of two means (:func:`compare_means`): a bootstrap of ``mean(a) - mean(b)``,
  paired when ``a[k]`` and ``b[k]`` come from the same draw (sweeps with one seed draw the
  same plants), else unpaired. "A < B" is said only when the whole interval of the
  difference is below 0; otherwise "not distinguished".

The percentile bootstrap is first-order accurate: on skewed samples it covers less than
nominal at small n (measured: 92 % for the mean of 40 exponential samples, 95 % at 100);
the tests check 95 % within a binomial band on normal and exponential samples.

An interval that cannot be computed (too few samples for the quantile's exact interval,
fewer than :data:`MIN_BOOTSTRAP_SAMPLES` for a bootstrap) is ``None`` with the reason,
never a number. Below that count the percentile bootstrap's "95 %" interval covers far
less (measured on normal samples, 400 trials each: 50 % at n = 2, 84 % at 5, 89 % at 10,
93 % at 20, 95 % at 40): at n = 2 it is about ``[min, max]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: The nominal coverage of every interval.
LEVEL = 0.95
#: Bootstrap resamples unless others are given (recorded in every interval's ``method``).
RESAMPLES = 2000
#: The bootstrap's seed unless one is given: the same data give the same interval.
SEED = 0
#: The fewest samples a bootstrap interval (of a mean, or of a difference of means) is
#: computed from: its coverage is 93 % of the nominal 95 % at 20 normal samples.
MIN_BOOTSTRAP_SAMPLES = 20
#: Resamples drawn at once, so memory stays at ``_BATCH * n`` indices.
_BATCH = 250


class IntervalError(ValueError):
    """An interval that cannot be computed from these samples; the message says why."""


@dataclass(frozen=True)
class Interval:
    """An estimate and its confidence interval.

    Attributes
    ----------
    estimate : float
        The statistic of the samples (the mean, the quantile, the difference of means).
    low, high : float
        The interval's ends, in the samples' units.
    level : float
        The nominal coverage (0.95).
    method : str
        How it was made: ``"bootstrap percentile, 2000 resamples, seed 0"`` or
        ``"order statistics x_(l), x_(u) of n, exact coverage c"``.
    """

    estimate: float
    low: float
    high: float
    level: float
    method: str

    def overlaps(self, other: Interval) -> bool:
        """Whether the two intervals share a point."""
        return self.low <= other.high and other.low <= self.high

    @property
    def width(self) -> float:
        """``high - low``, in the samples' units."""
        return self.high - self.low

    def to_json(self) -> dict:
        """The interval as a JSON-ready dict."""
        return {"estimate": self.estimate, "low": self.low, "high": self.high,
                "level": self.level, "method": self.method}  # fmt: skip


def _finite(x, what: str, minimum: int) -> np.ndarray:
    """``x`` as a 1-D float array; :class:`IntervalError` if not finite or too short."""
    v = np.asarray(x, dtype=float).ravel()
    if not np.all(np.isfinite(v)):
        raise IntervalError(f"{what}: {int(np.sum(~np.isfinite(v)))} non-finite values; "
                            "allowed finite numbers only")  # fmt: skip
    if len(v) < minimum:
        why = (" (a percentile bootstrap covers far less than its level below that)"
               if minimum == MIN_BOOTSTRAP_SAMPLES else "")  # fmt: skip
        raise IntervalError(f"{what}: {len(v)} samples; needs at least {minimum}{why}")
    return v


def _pct(level: float) -> str:
    """``0.95`` as ``"95 %"``, as the reports write it."""
    return f"{100 * level:g} %"


def _check_level(level: float) -> float:
    if not 0.0 < level < 1.0:
        raise IntervalError(f"level={level!r}: allowed 0 < level < 1")
    return float(level)


def _bootstrap_means(columns: list[np.ndarray], resamples: int, seed: int) -> np.ndarray:
    """Bootstrap means of ``columns[0] - columns[1]`` (paired: one index per draw) or of
    ``columns[0]``: shape (resamples,)."""
    rng = np.random.default_rng(seed)
    n = len(columns[0])
    out = np.empty(resamples)
    for start in range(0, resamples, _BATCH):
        b = min(_BATCH, resamples - start)
        idx = rng.integers(0, n, size=(b, n))
        d = columns[0][idx] if len(columns) == 1 else columns[0][idx] - columns[1][idx]
        out[start : start + b] = d.mean(axis=1)
    return out


def _percentile(stat: float, boots: np.ndarray, level: float, method: str) -> Interval:
    a = (1.0 - level) / 2.0
    low, high = np.quantile(boots, [a, 1.0 - a])
    return Interval(float(stat), float(low), float(high), level, method)


def mean_interval(x, *, level: float = LEVEL, resamples: int = RESAMPLES,
                  seed: int = SEED) -> Interval:  # fmt: skip
    """The mean of ``x`` with its seeded percentile-bootstrap interval.

    Parameters
    ----------
    x : array_like, shape (n,)
        Finite samples, n >= MIN_BOOTSTRAP_SAMPLES (any units; the interval has the same).
    level : float
        Nominal coverage, default 0.95.
    resamples : int
        Bootstrap resamples, default :data:`RESAMPLES`.
    seed : int
        Seed of NumPy's default generator, default :data:`SEED`.

    Returns
    -------
    Interval

    Raises
    ------
    IntervalError
        Non-finite samples, fewer than MIN_BOOTSTRAP_SAMPLES, or a level outside (0, 1).
    """
    v = _finite(x, "mean interval", MIN_BOOTSTRAP_SAMPLES)
    level = _check_level(level)
    boots = _bootstrap_means([v], resamples, seed)
    return _percentile(v.mean(), boots, level,
                       f"bootstrap percentile, {resamples} resamples, seed {seed}")  # fmt: skip


def _binomial_cdf(n: int, q: float) -> np.ndarray:
    """``F(k) = P(K <= k)`` for K ~ Binomial(n, q), k = 0 … n (logs, so n of 10^5 is exact
    to rounding)."""
    log_fact = np.concatenate([[0.0], np.cumsum(np.log(np.arange(1, n + 1)))])
    k = np.arange(n + 1)
    log_pmf = (
        log_fact[n] - log_fact[k] - log_fact[n - k] + k * math.log(q) + (n - k) * math.log1p(-q)
    )
    return np.minimum(np.cumsum(np.exp(log_pmf)), 1.0)


def order_statistic_ranks(n: int, q: float, level: float = LEVEL) -> tuple[int, int, float]:
    """The ranks ``(l, u)`` (1-based) of the equal-tailed exact interval for the
    q-quantile of n samples, and its exact coverage ``F(u - 1) - F(l - 1)``.

    Raises
    ------
    IntervalError
        n too small for any pair of ranks to reach ``level`` with equal tails (e.g. the
        95 % quantile's 95 % interval needs n >= 72).
    """
    if not 0.0 < q < 1.0:
        raise IntervalError(f"q={q!r}: allowed 0 < q < 1")
    level = _check_level(level)
    a = (1.0 - level) / 2.0
    F = _binomial_cdf(n, q)
    # l: the largest rank with P(K <= l - 1) <= a; u: the smallest with P(K <= u - 1) >= 1 - a.
    lows = np.nonzero(F <= a)[0]
    highs = np.nonzero(F >= 1.0 - a)[0]
    if not len(lows) or not len(highs) or highs[0] + 1 > n:
        need = next(m for m in range(2, 10**7)
                    if (G := _binomial_cdf(m, q))[0] <= a and G[m - 1] >= 1.0 - a)  # fmt: skip
        raise IntervalError(f"the {q:g} quantile's {_pct(level)} exact interval needs at least "
                            f"{need} samples; has {n}")  # fmt: skip
    low_rank, high_rank = int(lows[-1]) + 1, int(highs[0]) + 1
    coverage = float(F[high_rank - 1] - F[low_rank - 1])
    return low_rank, high_rank, coverage


def quantile_interval(x, q: float, *, level: float = LEVEL) -> Interval:
    """The q-quantile of ``x`` (NumPy's default, linear) with its exact distribution-free
    interval between two order statistics (module docstring).

    Parameters
    ----------
    x : array_like, shape (n,)
        Finite samples (any units).
    q : float
        The quantile, 0 < q < 1 (0.5: the median).
    level : float
        Nominal coverage, default 0.95; the exact coverage, at least this, is in ``method``.

    Raises
    ------
    IntervalError
        Non-finite samples, or too few for the interval (the message gives the least n).
    """
    v = np.sort(_finite(x, f"{q:g} quantile interval", 1))
    low_rank, high_rank, coverage = order_statistic_ranks(len(v), q, level)
    return Interval(float(np.quantile(v, q)), float(v[low_rank - 1]), float(v[high_rank - 1]),
                    level, f"order statistics x_({low_rank}), x_({high_rank}) of {len(v)}, "
                    f"exact coverage {coverage:.4f}")  # fmt: skip


@dataclass(frozen=True)
class Comparison:
    """Two samples' means compared.

    Attributes
    ----------
    a, b : Interval
        Each mean with its interval.
    difference : Interval
        ``mean(a) - mean(b)`` with its bootstrap interval.
    paired : bool
        Whether the bootstrap drew the pairs ``(a[k], b[k])`` together.
    verdict : str
        ``"A < B"`` or ``"A > B"`` (the interval of the difference excludes 0), else
        ``"not distinguished"``; A and B are the names given.
    """

    a: Interval
    b: Interval
    difference: Interval
    paired: bool
    verdict: str

    @property
    def overlap(self) -> bool:
        """Whether the two means' own intervals overlap (the verdict comes from the
        difference's interval, which is narrower when the pairs are correlated)."""
        return self.a.overlaps(self.b)

    def to_json(self) -> dict:
        """The comparison as a JSON-ready dict."""
        return {"a": self.a.to_json(), "b": self.b.to_json(), "difference": self.difference.to_json(),
                "paired": self.paired, "intervals_overlap": self.overlap, "verdict": self.verdict}  # fmt: skip


def compare_means(a, b, *, names: tuple[str, str] = ("A", "B"), paired: bool = False,
                  level: float = LEVEL, resamples: int = RESAMPLES, seed: int = SEED) -> Comparison:  # fmt: skip
    """Whether the mean of ``a`` is below or above that of ``b``, with its confidence.

    Parameters
    ----------
    a, b : array_like, shape (n,) and (m,)
        Finite samples in one unit (n = m when ``paired``).
    names : (str, str)
        The names the verdict uses.
    paired : bool
        ``a[k]`` and ``b[k]`` from one draw (e.g. two laws on one sweep's plants).
    level, resamples, seed
        As :func:`mean_interval`.

    Returns
    -------
    Comparison
        ``verdict`` is ``"{A} < {B} (95 % CI of the difference excludes 0)"``, the
        same with ``>``, or ``"not distinguished"``.

    Raises
    ------
    IntervalError
        Non-finite samples, fewer than MIN_BOOTSTRAP_SAMPLES, or paired samples of unequal lengths.
    """
    va = _finite(a, names[0], MIN_BOOTSTRAP_SAMPLES)
    vb = _finite(b, names[1], MIN_BOOTSTRAP_SAMPLES)
    level = _check_level(level)
    if paired and len(va) != len(vb):
        raise IntervalError(f"paired samples of {len(va)} and {len(vb)}; needs equal lengths")
    how = f"bootstrap percentile, {resamples} resamples, seed {seed}"
    if paired:
        boots = _bootstrap_means([va, vb], resamples, seed)
        how = "paired " + how
    else:
        boots = _bootstrap_means([va], resamples, seed) - _bootstrap_means(
            [vb], resamples, seed + 1
        )
        how = "unpaired " + how + f" (B: seed {seed + 1})"
    diff = _percentile(va.mean() - vb.mean(), boots, level, how)
    ci = f"{_pct(level)} CI of the difference excludes 0"
    if diff.high < 0:
        verdict = f"{names[0]} < {names[1]} ({ci})"
    elif diff.low > 0:
        verdict = f"{names[0]} > {names[1]} ({ci})"
    else:
        verdict = "not distinguished"
    return Comparison(mean_interval(va, level=level, resamples=resamples, seed=seed),
                      mean_interval(vb, level=level, resamples=resamples, seed=seed), diff,
                      paired, verdict)  # fmt: skip


def samples_for_width(pilot, width: float, *, level: float = LEVEL, resamples: int = RESAMPLES,
                      seed: int = SEED, at_most: int | None = None) -> tuple[int, str]:  # fmt: skip
    """The sample count whose mean interval should be ``width`` wide, from a pilot.

    The interval's width falls as 1/√n, so ``n = ceil(n_pilot (w_pilot / width)²)``, with
    ``w_pilot`` the pilot's bootstrap width; never fewer than the pilot.

    Parameters
    ----------
    pilot : array_like, shape (n_pilot,)
        The pilot's samples, n_pilot >= MIN_BOOTSTRAP_SAMPLES.
    width : float
        The target width of the mean's interval, > 0, in the samples' units.
    at_most : int, optional
        A cap on the count: a count above it is given as the cap (said in the reason).

    Returns
    -------
    (int, str)
        The count, and why, in words.

    Raises
    ------
    IntervalError
        A bad pilot or a width that is not > 0.
    """
    if not (np.isfinite(width) and width > 0):
        raise IntervalError(f"width={width!r}: allowed a finite number > 0")
    ci = mean_interval(pilot, level=level, resamples=resamples, seed=seed)
    n0 = len(np.ravel(pilot))
    wanted = n0 * (ci.width / width) ** 2  # a float: a tiny width asks for a huge count
    capped = at_most is not None and wanted > at_most
    n = at_most if capped else max(n0, math.ceil(wanted))
    count = f"{wanted:.3g} samples (more than {at_most}: {n})" if capped else f"{n} samples"
    why = (f"{n0} samples gave a {_pct(level)} interval of the mean {ci.width:.3g} wide; "
           f"the width falls as 1/sqrt(n), so {count} for {width:.3g}")  # fmt: skip
    return n, why


def describe(x, *, quantiles: tuple[float, ...] = (0.5, 0.95), level: float = LEVEL,
             resamples: int = RESAMPLES, seed: int = SEED) -> dict:  # fmt: skip
    """Mean, standard deviation, extremes and quantiles of ``x``, each estimate with its
    interval, JSON-ready.

    Returns
    -------
    dict
        ``n``, ``mean``, ``std``, ``min``, ``max``, ``p50``, ``p95`` … (NumPy's linear
        quantiles) and ``mean_ci``, ``p50_ci``, ``p95_ci`` … as ``[low, high]``, or None
        where the interval cannot be computed, with the reason in ``why_no_ci``; ``ci``
        says how they were made. Empty ``x``: ``{"n": 0}``.
    """
    v = np.asarray(x, dtype=float).ravel()
    if not len(v):
        return {"n": 0}
    out: dict = {"n": len(v), "mean": float(v.mean()), "std": float(v.std()),
                 "min": float(v.min()), "max": float(v.max())}  # fmt: skip
    why, methods = {}, {}
    try:
        ci = mean_interval(v, level=level, resamples=resamples, seed=seed)
        out["mean_ci"], methods["mean"] = [ci.low, ci.high], ci.method
    except IntervalError as exc:
        out["mean_ci"], why["mean"] = None, str(exc)
    for q in quantiles:
        key = f"p{100 * q:g}"
        out[key] = float(np.quantile(v, q))
        try:
            ci = quantile_interval(v, q, level=level)
            out[f"{key}_ci"], methods[key] = [ci.low, ci.high], ci.method
        except IntervalError as exc:
            out[f"{key}_ci"], why[key] = None, str(exc)
    out["ci"] = {"level": level, **methods}
    if why:
        out["why_no_ci"] = why
    return out
