"""What a gain tuner minimises and the budgets it respects (DESIGN §14).

The figures of many runs at once, as whole-array operations over ``(runs, samples,
joints)``:

* the objective after the transient: the largest joint error (``"max"``, rad) or the
  root-mean-square one (``"rms"``, rad), from ``transient_s`` on;
* the smooth surrogate the gradients are taken of, ``J = int_{t >= transient_s} |e|^2 dt``
  (rad² s), summed over the samples by the rectangle rule, as the compiled loop sums it;
* the budgets: the peak ``|u|`` over the whole run (N m) and the larger joint's total
  variation per second, ``TV(u)/s`` (N m/s), as :func:`~fivebar_smc.analysis.chatter.total_variation`
  measures it.

A run that diverged has no figures (NaN) and is infeasible, whatever its budgets.

>>> import numpy as np
>>> t = np.linspace(0.0, 2.0, 5)
>>> e = np.array([[[0.5, 0.0], [0.1, 0.0], [0.02, 0.01], [-0.03, 0.0], [0.01, 0.0]]])
>>> u = np.array([[[1.0, 0.0], [2.0, 0.0], [1.0, 0.0], [1.0, 0.0], [1.0, 0.0]]])
>>> from fivebar_smc.analysis.objectives import tuning_figures
>>> f = tuning_figures(t, e, u, valid=np.array([True]), transient_s=1.0)
>>> float(f["objective"][0]), float(f["peak_abs_u_Nm"][0]), float(f["max_tv_per_s"][0])
(0.03, 2.0, 1.0)
"""

from __future__ import annotations

import numpy as np

from .signals import SignalError

#: The objectives a tuner may minimise.
OBJECTIVES = ("max", "rms")


def after_transient(t: np.ndarray, transient_s: float) -> slice:
    """The samples at ``t >= transient_s`` as a slice of ``t`` (increasing).

    Raises
    ------
    SignalError
        No sample at or after ``transient_s``.
    """
    start = int(np.searchsorted(t, transient_s - 1e-12 * max(1.0, abs(transient_s)), "left"))
    if start >= len(t):
        raise SignalError(
            f"transient_s={transient_s!r}: no sample after it (the run ends at {t[-1]:g} s)"
        )
    return slice(start, len(t))


def tuning_figures(
    t: np.ndarray,
    e: np.ndarray,
    u: np.ndarray,
    *,
    valid: np.ndarray,
    transient_s: float,
    objective: str = "max",
) -> dict[str, np.ndarray]:
    """The objective, the surrogate and the budgets of each run.

    Parameters
    ----------
    t : ndarray, shape (K,)
        Sample times (s), increasing.
    e : ndarray, shape (R, K, n)
        Joint errors ``theta - theta_d`` (rad) of ``R`` runs.
    u : ndarray, shape (R, K, n)
        Joint torques (N m).
    valid : ndarray of bool, shape (R,)
        Runs that stayed valid (finite, away from singularities) throughout; the others
        get NaN figures.
    transient_s : float
        Start of the measured window (s).
    objective : {"max", "rms"}
        Largest or root-mean-square joint error from ``transient_s`` on.

    Returns
    -------
    dict of str -> ndarray, shape (R,)
        ``objective`` (rad), ``surrogate`` (rad² s), ``peak_abs_u_Nm`` (N m),
        ``max_tv_per_s`` (N m/s).

    Raises
    ------
    SignalError
        An unknown objective, or no sample after the transient.
    """
    if objective not in OBJECTIVES:
        raise SignalError(f"objective={objective!r}: allowed {', '.join(map(repr, OBJECTIVES))}")
    window = after_transient(t, transient_s)
    dt = float(t[1] - t[0]) if len(t) > 1 else 0.0
    out = {k: np.full(len(valid), np.nan) for k in ("objective", "surrogate", "peak_abs_u_Nm",
                                                    "max_tv_per_s")}  # fmt: skip
    idx = np.flatnonzero(valid)
    if not len(idx):
        return out
    ew, uk = e[idx, window], u[idx]
    if objective == "max":
        out["objective"][idx] = np.abs(ew).max(axis=(1, 2))
    else:
        out["objective"][idx] = np.sqrt(np.mean(ew**2, axis=(1, 2)))
    out["surrogate"][idx] = (ew**2).sum(axis=(1, 2)) * dt
    out["peak_abs_u_Nm"][idx] = np.abs(uk).max(axis=(1, 2))
    span = float(t[-1] - t[0])
    tv = np.abs(np.diff(uk, axis=1)).sum(axis=1)  # (runs, joints)
    out["max_tv_per_s"][idx] = tv.max(axis=1) / span if span > 0 else np.nan
    return out


def feasible(
    figures: dict[str, np.ndarray],
    torque_limit_Nm: float | None = None,
    tv_limit_Nm_s: float | None = None,
) -> np.ndarray:
    """Which runs kept within the budgets (a diverged run never does).

    Parameters
    ----------
    figures : dict of str -> ndarray
        As :func:`tuning_figures` returns them.
    torque_limit_Nm : float, optional
        Largest allowed ``|u|`` (N m); None: no limit.
    tv_limit_Nm_s : float, optional
        Largest allowed ``TV(u)/s`` of either joint (N m/s); None: no limit.
    """
    ok = np.isfinite(figures["objective"])
    if torque_limit_Nm is not None:
        ok &= figures["peak_abs_u_Nm"] <= torque_limit_Nm
    if tv_limit_Nm_s is not None:
        ok &= figures["max_tv_per_s"] <= tv_limit_Nm_s
    return ok
