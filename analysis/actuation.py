"""How hard a run drives its motors: peak torque and time spent at the limit (DESIGN §12).

>>> import numpy as np
>>> from fivebar_smc.analysis import actuator_usage
>>> cmd = np.array([[1.0, -6.0], [7.0, 2.0], [3.0, 0.5], [-2.0, 9.0]])
>>> usage = actuator_usage(u=np.clip(cmd, -5, 5), u_cmd=cmd, torque_limit_Nm=[5.0, 5.0])
>>> usage.peak_abs_u_Nm, usage.saturated_fraction
([5.0, 5.0], [0.25, 0.5])
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass

import numpy as np

from .signals import SignalError, as_samples


@dataclass(frozen=True)
class ActuatorUsage:
    """Per joint: the largest torque delivered, and the share of samples at the limit.

    Attributes
    ----------
    torque_limit_Nm : list of float or None
        The limits the run had (N m); None: unlimited.
    peak_abs_u_Nm : list of float
        Largest ``|u|`` at the joint (N m).
    peak_abs_u_cmd_Nm : list of float
        Largest ``|u_cmd|`` the law asked for (N m).
    saturated_fraction : list of float
        Share of samples whose command exceeded the limit (0 where unlimited).
    """

    torque_limit_Nm: list[float] | None
    peak_abs_u_Nm: list[float]
    peak_abs_u_cmd_Nm: list[float]
    saturated_fraction: list[float]

    def as_dict(self) -> dict:
        """JSON-ready."""
        return asdict(self)


def actuator_usage(
    result=None, *, u=None, u_cmd=None, torque_limit_Nm: Sequence[float] | None = None
) -> ActuatorUsage:
    """Peak torque and saturated share of a run.

    Parameters
    ----------
    result : object, optional
        Anything with ``u`` and ``u_cmd`` (a ``SimulationResult``); or give them by keyword.
    u : array_like, shape (N, n)
        Torque at the joints (N m).
    u_cmd : array_like, shape (N, n)
        The law's command (N m); default ``u``.
    torque_limit_Nm : sequence of float, optional
        Each joint's limit (N m); None or ``inf`` entries: unlimited.

    Returns
    -------
    ActuatorUsage

    Raises
    ------
    SignalError
        No samples, non-finite torques, shapes that differ, or a limit list of another
        length than the joints.
    """
    if result is not None:
        u = result.u if u is None else u
        u_cmd = getattr(result, "u_cmd", None) if u_cmd is None else u_cmd
    u = as_samples(u, "u")
    u_cmd = u if u_cmd is None else as_samples(u_cmd, "u_cmd")
    if u.shape != u_cmd.shape:
        raise SignalError(f"u_cmd has shape {u_cmd.shape}; u has {u.shape}: they must agree")
    if len(u) == 0:
        raise SignalError("u: no samples; the actuator's figures need at least one")
    n = u.shape[1]
    limits = np.full(n, np.inf)
    if torque_limit_Nm is not None:
        limits = np.asarray(torque_limit_Nm, float).ravel()
        if limits.size != n or np.any(np.isnan(limits)) or np.any(limits <= 0):
            raise SignalError(
                f"torque_limit_Nm={np.asarray(torque_limit_Nm, float).ravel().tolist()!r}: needs {n} "
                "numbers > 0 (inf: unlimited)"
            )
    saturated = np.mean(np.abs(u_cmd) > limits, axis=0)
    finite = np.isfinite(limits)
    return ActuatorUsage(
        torque_limit_Nm=[float(v) for v in limits] if finite.any() else None,
        peak_abs_u_Nm=np.abs(u).max(axis=0).tolist(),
        peak_abs_u_cmd_Nm=np.abs(u_cmd).max(axis=0).tolist(),
        saturated_fraction=saturated.tolist(),
    )


def usage_text(usage: dict) -> str:
    """An actuator usage (a summary's ``actuator``: :func:`actuator_usage`'s figures, or
    ``not_measured`` with its reason) in words, as ``simulate`` and ``analyze`` print it.

    >>> from fivebar_smc.analysis.actuation import usage_text
    >>> usage_text({"torque_limit_Nm": [5.0, 5.0], "peak_abs_u_Nm": [5.0, 2.5],
    ...             "saturated_fraction": [0.25, 0.0]})
    'peak |u| = [5, 2.5] N m, at the limit in 25.0%, 0.0% of samples'
    >>> usage_text({"torque_limit_Nm": None, "peak_abs_u_Nm": [1.0], "saturated_fraction": None,
    ...             "saturation_not_measured": "the file records no torque limit"})
    'peak |u| = [1] N m, at the limit: not measured (the file records no torque limit)'
    """
    if "peak_abs_u_Nm" not in usage:
        return f"not measured ({usage.get('not_measured', 'no torques')})"
    peak = ", ".join(f"{v:.3g}" for v in usage["peak_abs_u_Nm"])
    if usage.get("saturated_fraction") is None:
        at = f", at the limit: not measured ({usage['saturation_not_measured']})"
    elif usage["torque_limit_Nm"]:
        at = ", at the limit in " + ", ".join(f"{v:.1%}" for v in usage["saturated_fraction"])
        at += " of samples"
    else:
        at = " (unlimited)"
    return f"peak |u| = [{peak}] N m{at}"
