"""Every metric of one run, as one JSON-ready dict (the ``simulate --json`` object)."""

from __future__ import annotations

import numpy as np

from .chatter import CUTOFF_HZ, chattering_of
from .lyapunov import lyapunov_decay
from .reaching import REACH_THRESHOLD, band_threshold, reaching_time
from .signals import get_time_and, number
from .tracking import tracking_errors


def summarize(
    result,
    *,
    disturbance_onset_s: float = 3.0,
    reach_threshold: float = REACH_THRESHOLD,
    v_threshold: float | None = None,
    cutoff_hz: float = CUTOFF_HZ,
) -> dict:
    """Tracking, chattering, reaching and Lyapunov figures of ``result``.

    ``v_threshold`` defaults to ``n eps^2 / 2``: V inside the reaching band of every joint.

    ``result`` needs ``t``, ``e`` (or ``theta`` and ``theta_d``), ``u`` and ``s``;
    ``ee_error`` and ``varpi`` are used where present.

    Parameters
    ----------
    result : object
        A ``SimulationResult``, :class:`~fivebar_smc.analysis.saved.SavedSignals`
        or anything with the attributes above.
    disturbance_onset_s : float
        Time from which the re-reaching times are measured (s; finite; default 3.0,
        the paper's disturbance step). A run that ends before it (e.g. one that
        diverged) gets None (not measured) for them.
    reach_threshold : float
        The reaching band ``eps`` on every ``|s_i|``, in the units of ``s``, finite
        and >= 0 (default :data:`~fivebar_smc.analysis.reaching.REACH_THRESHOLD`).
    v_threshold : float, optional
        ``V = s^T s / 2`` at or below this counts as reached in the Lyapunov figures
        (finite, >= 0).
    cutoff_hz : float
        Cut-off of the chattering's high-frequency figures (Hz; default 50), a finite
        number > 0. At or above the data's Nyquist frequency (a coarsely sampled run)
        those figures are None (not measured), as the re-reaching times are for a run
        that ends before the onset; :func:`~fivebar_smc.analysis.chatter.chattering`
        itself refuses such a cut-off.

    Returns
    -------
    dict
        ``tracking`` (per window, where ``e`` is present), ``chattering``,
        ``reaching_time_s``, ``rereaching_time_s``, ``reach_threshold`` and
        ``lyapunov``; JSON-ready. None is "not measured": a figure the data cannot
        give (non-finite numbers, e.g. of an empty window, become None too).

    Raises
    ------
    SignalError
        Bad data or options (see :mod:`fivebar_smc.analysis.signals`): non-finite
        samples, time not strictly increasing, lengths that differ, fewer than 2
        samples; an option out of its range (the message starts with its name).
    """
    t, u = get_time_and(result, None, "u", None)
    onset = number(disturbance_onset_s, "disturbance_onset_s")
    reach_threshold = number(reach_threshold, "reach_threshold", low=0.0)
    if v_threshold is not None:
        v_threshold = number(v_threshold, "v_threshold", low=0.0)
    out: dict = {}
    if getattr(result, "e", None) is not None:
        out["tracking"] = {k: w.as_dict() for k, w in tracking_errors(result).items()}
    ch = chattering_of(t, u, cutoff_hz, strict=False)
    out["chattering"] = {
        k: v for k, v in ch.as_dict().items() if k not in ("cutoff_hz", "duration_s")
    }
    out["chattering"]["cutoff_hz"] = cutoff_hz
    out["reaching_time_s"] = reaching_time(result, threshold=reach_threshold)
    out["rereaching_time_s"] = (
        reaching_time(result, threshold=reach_threshold, start=onset)
        if t[-1] >= onset
        else [None] * len(out["reaching_time_s"])
    )
    out["reach_threshold"] = reach_threshold
    if v_threshold is None:
        v_threshold = band_threshold(u.shape[1], reach_threshold)
    out["lyapunov"] = lyapunov_decay(result, threshold=v_threshold).as_dict()
    return _json_clean(out)


def _json_clean(v):
    if isinstance(v, dict):
        return {k: _json_clean(x) for k, x in v.items()}
    if isinstance(v, list | tuple):
        return [_json_clean(x) for x in v]
    if isinstance(v, float | np.floating):
        return float(v) if np.isfinite(v) else None
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v
