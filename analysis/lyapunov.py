"""Lyapunov decay of ``V = s^T s / 2`` against the paper's bound (DESIGN §7).

Theorem 1 and 2 claim ``V_dot <= -varpi |s|`` while sliding is being reached, so
``|s| = sqrt(2 V)`` falls at least at rate ``varpi`` and reaches zero before
``sqrt(2 V(0)) / varpi``. We measure ``V_dot`` by forward differences and
report the samples (above the threshold) that break the bound. A figure the data
cannot give is None ("not measured"), never a default that reads as a verdict.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .reaching import band_threshold
from .signals import SignalError, finite_figures, get_time_and, need_samples, number


@dataclass(frozen=True)
class LyapunovDecay:
    """Figures of V(t).

    Times are measured from the first sample (s); ``V`` is in the units of ``s`` squared.
    None means "not measured": the data cannot give that figure.

    Attributes
    ----------
    V0 : float
        Initial value ``V(t[0])``.
    time_below_threshold_s : float or None
        First time V falls to ``threshold`` or below; None if it never does.
    settled_below_threshold_s : float or None
        First time after which V stays at or below ``threshold`` to the end (0 when it
        never exceeds it); None if V is above it at the last sample.
    decay_rate_per_s : float or None
        Mean exponential rate ``-ln(V(t1) / V(0)) / t1`` (1/s) up to ``t1``, the time
        below the threshold, or the last sample if V never gets there; None when
        ``V(0)`` is 0 or already at or below the threshold (``t1 = 0``).
    norm_decay_rate : float or None
        Mean rate at which ``|s|`` falls, ``(|s(0)| - |s(t1)|) / t1`` (units of ``s``
        per s), to compare with varpi; None as ``decay_rate_per_s``.
    varpi : float or None
        The bound's constant (units of ``s`` per s); None when the law has none.
    finite_time_estimate_s : float or None
        ``sqrt(2 V(0)) / varpi`` (s); None without varpi.
    bound_violation_fraction : float or None
        Share of the steps with ``V > threshold`` at their start where the forward
        difference ``V_dot > -varpi |s|``; None without varpi or without such a step.
    bound_holds : bool or None
        Whether no such step breaks the bound; None (not measured) without varpi or
        when no step starts above the threshold, so there is nothing to judge.
    threshold : float
        The threshold on ``V`` used (units of ``s`` squared).
    """

    V0: float
    time_below_threshold_s: float | None
    settled_below_threshold_s: float | None
    decay_rate_per_s: float | None
    norm_decay_rate: float | None
    varpi: float | None
    finite_time_estimate_s: float | None
    bound_violation_fraction: float | None
    bound_holds: bool | None
    threshold: float

    def as_dict(self) -> dict:
        """JSON-ready."""
        return asdict(self)


def lyapunov_function(s: np.ndarray) -> np.ndarray:
    """``V = s^T s / 2`` per sample, shape (N,), of ``s`` shape (N, n) (units of s squared).

    Summed a column at a time: ``s`` is often a strided view of a run's outputs, fresh from
    the loop, which a column pass reads in a third of ``einsum``'s time.
    """
    s = np.asarray(s, dtype=float)
    V = s[:, 0] * s[:, 0] if s.shape[1] else np.zeros(len(s))
    for j in range(1, s.shape[1]):
        V += s[:, j] * s[:, j]
    V *= 0.5
    return V


def lyapunov_decay(
    result=None,
    *,
    t: np.ndarray | None = None,
    s: np.ndarray | None = None,
    varpi: float | None = None,
    threshold: float | None = None,
) -> LyapunovDecay:
    """Decay of ``V = s^T s / 2`` and the check of ``V_dot <= -varpi |s|``.

    Parameters
    ----------
    result : object, optional
        Anything with ``t`` and ``s`` (and ``varpi``), e.g. a ``SimulationResult``.
    t : ndarray, shape (N,), optional
        Time (s), strictly increasing, when no result is given.
    s : ndarray, shape (N, n), optional
        Sliding variable, when no result is given; at least 2 samples.
    varpi : float, optional
        The bound's constant, finite and > 0; default ``result.varpi``. Without one the
        bound is not checked.
    threshold : float, optional
        ``V`` at or below this counts as reached, finite and >= 0 (default
        ``n eps^2 / 2`` with the reaching band ``eps`` =
        :data:`~fivebar_smc.analysis.reaching.REACH_THRESHOLD`, the same as
        ``fivebar-smc analyze``).

    Returns
    -------
    LyapunovDecay

    Raises
    ------
    SignalError
        Neither a result nor ``t`` and ``s``; non-finite samples, time not strictly
        increasing, lengths that differ, fewer than 2 samples, ``V`` overflowing; a
        threshold that is negative or not finite, a varpi that is not a finite number > 0.
    """
    t, s = get_time_and(result, t, "s", s)
    need_samples(len(t), 2, "s", "the Lyapunov decay (V_dot by differences)")
    if threshold is None:
        threshold = band_threshold(s.shape[1])
    threshold = number(threshold, "threshold", low=0.0)
    if varpi is None and result is not None:
        varpi = getattr(result, "varpi", None)
    if varpi is not None:
        varpi = number(varpi, "varpi", low=0.0, low_open=True)
    with np.errstate(over="ignore"):
        V = lyapunov_function(s)
    if not np.all(np.isfinite(V)):
        k = int(np.argmax(~np.isfinite(V)))
        raise SignalError(
            f"s[{k}] at t = {t[k]:g} s: V = s^T s / 2 overflows (largest |s| = {np.abs(s[k]).max():g})"
        )
    V0 = float(V[0])
    below = np.flatnonzero(V <= threshold)
    k1 = int(below[0]) if len(below) else len(V) - 1
    t1 = float(t[k1] - t[0])
    rate = norm_rate = None
    if t1 > 0 and V0 > 0:
        # + 0.0: a V that did not move decays at 0 per s, not -0 (the negated log of 1).
        rate = float(-np.log(max(V[k1], 1e-300) / V0) / t1) + 0.0
        norm_rate = float((np.sqrt(2 * V0) - np.sqrt(2 * V[k1])) / t1) + 0.0
    estimate = violations = holds = None
    if varpi is not None:
        with np.errstate(over="ignore"):  # an overflow is refused by finite_figures below
            estimate = float(np.sqrt(2 * V0) / varpi)
            dV = np.diff(V) / np.diff(t)
        active = V[:-1] > threshold
        if active.any():
            broken = dV > -varpi * np.sqrt(2 * V[:-1])
            violations = float(broken[active].mean())
            holds = bool(violations == 0.0)
    finite_figures("s", s, rate, norm_rate, estimate)
    return LyapunovDecay(
        V0=V0,
        time_below_threshold_s=float(t[below[0]] - t[0]) if len(below) else None,
        settled_below_threshold_s=_settled(t, V, threshold),
        decay_rate_per_s=rate,
        norm_decay_rate=norm_rate,
        varpi=varpi,
        finite_time_estimate_s=estimate,
        bound_violation_fraction=violations,
        bound_holds=holds,
        threshold=threshold,
    )


def _settled(t: np.ndarray, V: np.ndarray, threshold: float) -> float | None:
    above = np.flatnonzero(V > threshold)
    if len(above) == 0:
        return 0.0
    k = above[-1] + 1
    return float(t[k] - t[0]) if k < len(t) else None
