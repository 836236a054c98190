"""Every metric of one run, as one JSON-ready dict (the ``simulate --json`` object)."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from types import SimpleNamespace

import numpy as np

from .actuation import actuator_usage
from .chatter import CUTOFF_HZ, DETREND, chattering_of, samples_kept_every
from .lyapunov import lyapunov_decay
from .reaching import REACH_THRESHOLD, band_threshold, reaching_time
from .signals import (
    SignalError,
    check_window,
    gap_steps,
    gap_text,
    get_time_and,
    number,
    select,
    window_mask,
)
from .tracking import (
    RECORDED,
    TRACKING_TUBE_RAD,
    gaps_within,
    recorded_onset,
    tracking_errors,
    tracking_lost_at,
    tracking_windows,
)


def summarize(
    result,
    *,
    disturbance_onset_s: float | str | None = RECORDED,
    reach_threshold: float = REACH_THRESHOLD,
    v_threshold: float | None = None,
    cutoff_hz: float = CUTOFF_HZ,
    window: tuple[float, float | None] | None = None,
    detrend: str = DETREND,
) -> dict:
    """Tracking, chattering, reaching and Lyapunov figures of ``result``, which needs ``t``,
    ``e`` (or ``theta`` and ``theta_d``), ``u`` and ``s`` (``ee_error``, ``varpi`` where present).

    Parameters
    ----------
    result : object
        A ``SimulationResult``, :class:`~fivebar_smc.analysis.saved.SavedSignals`
        or anything with the attributes above.
    disturbance_onset_s : float, None or "recorded"
        Time from which the re-reaching times are measured, and the start of the tracking
        window ``disturbed`` (s; finite). None: the scenario has no disturbance, so no
        ``disturbed`` window and no re-reaching times (the ``steady`` window runs to the
        end). ``"recorded"`` (the default): the onset ``result`` records
        (:func:`~fivebar_smc.analysis.tracking.recorded_onset`: its scenario's, None
        without a disturbance; 3.0 s, the paper's step, where it records none). A run that
        ends before the onset (e.g. one that diverged) gets None (not measured) for them.
    reach_threshold : float
        The reaching band ``eps`` on every ``|s_i|``, in the units of ``s``, finite
        and >= 0 (default :data:`~fivebar_smc.analysis.reaching.REACH_THRESHOLD`).
    v_threshold : float, optional
        ``V = s^T s / 2`` at or below this counts as reached in the Lyapunov figures
        (finite, >= 0; default ``n eps^2 / 2``: V inside every joint's reaching band).
    cutoff_hz : float
        Cut-off of the chattering's high-frequency figures (Hz; default 50), a finite
        number > 0. At or above the data's Nyquist frequency (a coarsely sampled run)
        those figures are None (not measured), as the re-reaching times are for a run
        that ends before the onset; :func:`~fivebar_smc.analysis.chatter.chattering`
        itself refuses such a cut-off.
    window : tuple of (float, float or None), optional
        ``(start, end)`` in s: every figure from the samples with ``start <= t < end``
        only (``end`` None: to the last sample); reaching times count from ``start``, and
        the tracking figures are of that one window (named ``window``). Default: the run.
    detrend : {"constant", "linear"}
        The chattering spectrum's detrending (:func:`~fivebar_smc.analysis.chatter.chattering`).

    Returns
    -------
    dict
        ``tracking`` (per window, where ``e`` is present) and ``ee_error_units``,
        ``chattering`` (with what samples missing do to it: ``save_every``,
        ``tv_lower_bound``, ``max_step_not_measured``, ``max_step_lower_bound``),
        ``reaching_time_s`` and ``reaching_status``, ``rereaching_time_s`` and
        ``rereaching_status``, ``reach_threshold``, ``disturbance_onset_s`` (the onset
        used, s; None: no disturbance), ``window`` and ``lyapunov``;
        JSON-ready. None is a figure the data do not give; a reaching status says which:
        ``"reached"``, ``"not reached"`` (``|s|`` outside the band at the window's end) or
        ``"not measured"`` (no samples from the onset on).

    Raises
    ------
    SignalError
        Bad data or options (see :mod:`fivebar_smc.analysis.signals`): non-finite
        samples, time not strictly increasing, lengths that differ, fewer than 2
        samples, a window that holds none; an option out of its range (the message
        starts with its name).
    """
    onset = _onset(result, disturbance_onset_s)
    reach_threshold = number(reach_threshold, "reach_threshold", low=0.0)
    if v_threshold is not None:
        v_threshold = number(v_threshold, "v_threshold", low=0.0)
    window = check_window(window)
    # The whole record as well: a gap at the window's edge is seen from outside it alone.
    whole = windowed(result, None)
    result = whole if window is None else windowed(whole, window)
    t, u = get_time_and(result, None, "u", None)
    # Reaching is timed from the data's start (a log's t need not start at 0), as V's decay is.
    start = (float(t[0]) if len(t) else 0.0) if window is None else window[0]
    out: dict = _tracking(whole, onset, window)
    ch = chattering_of(t, u, cutoff_hz, strict=False, detrend=detrend,
                       save_every=samples_kept_every(result))  # fmt: skip
    if window is not None:
        ch = _with_edge_gaps(ch, whole.t, window)
    out["chattering"] = {k: v for k, v in ch.as_dict().items() if k != "duration_s"}
    out["reaching_time_s"] = reaching_time(result, threshold=reach_threshold, start=start)
    out["reaching_status"] = _status(out["reaching_time_s"])
    if onset is not None:
        measured = bool(t[-1] >= onset)
        out["rereaching_time_s"] = (reaching_time(result, threshold=reach_threshold, start=onset)
                                    if measured else [None] * u.shape[1])  # fmt: skip
        out["rereaching_status"] = _status(out["rereaching_time_s"], measured)
    # The onset the disturbed window and re-reaching took, said even where it was a default.
    out["reach_threshold"], out["disturbance_onset_s"] = reach_threshold, onset
    out["window"] = None if window is None else list(window)
    if v_threshold is None:
        v_threshold = band_threshold(u.shape[1], reach_threshold)
    out["lyapunov"] = lyapunov_decay(result, threshold=v_threshold).as_dict()
    return _json_clean(out)


def _status(times: list[float | None], measured: bool = True) -> list[str]:
    """Each reaching time in words: reached, not reached (outside the band at the end), or
    not measured (no samples to measure it from)."""
    if not measured:
        return ["not measured"] * len(times)
    return ["not reached" if x is None else "reached" for x in times]


def ee_error_units(ee_error) -> str | None:
    """The units of ``|P - P_d|``: ``"m"`` for a point (2 columns), ``"m and rad"`` when the
    task space also holds an orientation (3 columns, one norm of both); None without it."""
    if ee_error is None:
        return None
    a = np.asarray(ee_error, float)
    if a.size == 0 or np.all(np.isnan(a)):
        return None
    return "m" if a.ndim == 1 or a.shape[1] == 2 else "m and rad"


def _tracking(whole, onset: float | None, window: tuple[float, float | None] | None) -> dict:
    """``tracking`` and ``ee_error_units`` of :func:`summarize` (none without ``e``): of the
    whole record ``whole`` over the scenario's windows, or over ``window`` alone (measured
    on the whole record, so that a gap at its edge is seen)."""
    if getattr(whole, "e", None) is None:
        return {}
    spans = tracking_windows(onset) if window is None else {"window": window}
    return {"tracking": {k: w.as_dict() for k, w in tracking_errors(whole, windows=spans).items()},
            "ee_error_units": ee_error_units(getattr(whole, "ee_error", None))}  # fmt: skip


def _with_edge_gaps(ch, t: np.ndarray, window: tuple[float, float | None]):
    """``ch`` of the samples in ``window``, its TV and largest step marked lower bounds where
    a gap of the whole record ``t`` straddles an edge of the window (the window's own samples
    cannot show it: the variation in the missing part of the window is not in them)."""
    start, end = window
    gaps = gaps_within(t, gap_steps(t), start, end)
    edge = gaps[(t[gaps] < start) | ((t[gaps + 1] >= end) if end is not None else False)]
    if not len(edge):
        return ch
    why = f"a gap in t at the window's edge ({gap_text(t, edge)})"
    return replace(ch, tv_lower_bound="; ".join(x for x in (ch.tv_lower_bound, why) if x),
                   max_step_lower_bound="; ".join(x for x in (ch.max_step_lower_bound, why) if x))  # fmt: skip


def windowed(result, window: tuple[float, float | None] | None):
    """The signals of ``result`` the metrics read (``t``, ``u``, ``s``, ``e``, ``ee_error``,
    ``u_cmd``, ``varpi``), read once (a result's derived arrays are not computed again by each metric),
    restricted to the samples in ``window`` (``start <= t < end``; every sample where
    ``window`` is None), with ``save_every`` (:func:`~.chatter.samples_kept_every`: the
    provenance is not carried, and the chattering figures need to know what is missing)."""
    t = get_time_and(result, None, "u", None)[0]
    keep = slice(None) if window is None else window_mask(t, window)
    if window is not None and not keep.any():
        select(t, t, window)  # raises, naming the window and the data's span
    fields = {}
    for name in ("u", "s", "e", "ee_error", "u_cmd"):
        x = getattr(result, name, None)
        # Unwindowed, as given: each metric checks the arrays it reads (their shape, finiteness).
        fields[name] = x if x is None or window is None else np.asarray(x, float)[keep]
    return SimpleNamespace(t=t if window is None else t[keep], varpi=getattr(result, "varpi", None),
                           save_every=samples_kept_every(result), **fields)  # fmt: skip


def recorded_usage(saved, window: tuple[float, float | None] | None = None) -> dict:
    """The actuator usage of a saved run or a log (what ``analyze`` prints), over the samples
    in ``window``: the largest ``|u|``, and ``|u_cmd|`` where the file has the law's command;
    the share of samples at the torque limit where it can be told.

    Parameters
    ----------
    saved : object
        A :class:`~fivebar_smc.analysis.saved.SavedSignals`, or anything with ``t``, ``u``,
        and optionally ``u_cmd`` and ``actuator`` (the run's ``[actuator]`` as recorded:
        ``torque_limit_Nm`` None for unlimited, one value for every joint or one each).
    window : tuple of (float, float or None), optional
        As :func:`summarize`'s.

    Returns
    -------
    dict
        :func:`~fivebar_smc.analysis.actuation.actuator_usage`'s figures (and ``lag_s`` where
        recorded). ``peak_abs_u_cmd_Nm`` is None without ``u_cmd``. ``saturated_fraction`` is
        None, with the reason as ``saturation_not_measured``, where the file records no torque
        limit, or records one but not the command that exceeded it (the torque delivered is
        never above its limit, so it cannot tell): a share of 0 would read as "never at the
        limit".

    Raises
    ------
    SignalError
        No samples in ``window``, non-finite torques, or a recorded limit that is not one
        value or one per joint.
    """
    w = windowed(saved, check_window(window))
    actuator = getattr(saved, "actuator", None)
    known = isinstance(actuator, dict) and "torque_limit_Nm" in actuator
    limits = actuator.get("torque_limit_Nm") if known else None
    n = np.shape(w.u)[1] if np.ndim(w.u) == 2 else 1
    if limits is not None:  # a file's record: numbers, one for every joint or one each
        try:
            limits = [float(v) for v in np.atleast_1d(limits)]
        except (TypeError, ValueError):
            raise SignalError(
                f"the file's actuator.torque_limit_Nm={limits!r}: not numbers"
            ) from None
        limits = limits * n if len(limits) == 1 else limits
    out = actuator_usage(u=w.u, u_cmd=w.u_cmd, torque_limit_Nm=limits).as_dict()
    if w.u_cmd is None:
        out["peak_abs_u_cmd_Nm"] = None
    reason = ("the file records no torque limit" if not known
              else "the file records the limit but not u_cmd, the command that exceeded it"
              if limits is not None and w.u_cmd is None else None)  # fmt: skip
    if reason is not None:
        out["saturated_fraction"], out["saturation_not_measured"] = None, reason
    if known and "lag_s" in actuator:
        out["lag_s"] = actuator["lag_s"]
    return _json_clean(out)


def _onset(result, disturbance_onset_s: float | str | None) -> float | None:
    """The onset :func:`summarize` measures from: the one given, or :data:`RECORDED`'s."""
    if isinstance(disturbance_onset_s, str) and disturbance_onset_s == RECORDED:
        return recorded_onset(result)[0]
    if disturbance_onset_s is None:
        return None
    return number(disturbance_onset_s, "disturbance_onset_s",
                  allowed='a finite number, None or "recorded"')  # fmt: skip


def run_summary(
    result,
    *,
    integrator: str,
    disturbance_onset_s: float | None = 3.0,
    reach_threshold: float = REACH_THRESHOLD,
    torque_limit_Nm: Sequence[float] | None = None,
    lag_s: float = 0.0,
    tracking_tube_rad: float = TRACKING_TUBE_RAD,
) -> dict:
    """What ``simulate --json`` prints and ``simulate --out`` writes as ``summary.json``:
    the run's labels, every metric (:func:`summarize`), its actuator usage and provenance.

    Parameters
    ----------
    result : object
        A ``SimulationResult``, or anything with its attributes: ``controller``,
        ``surface``, ``scenario``, ``diverged``, ``diverged_at_s``, ``divergence_reason``,
        ``wall_s``, ``provenance`` and the signals :func:`summarize` and
        :func:`~fivebar_smc.analysis.actuation.actuator_usage` read (``t``, ``u``,
        ``u_cmd`` …).
    integrator : str
        The integration method the run used (recorded as ``integrator``).
    disturbance_onset_s : float or None
        The scenario's disturbance onset (s), from which re-reaching is measured; None for
        a scenario without a disturbance (no ``disturbed`` window, no re-reaching).
    reach_threshold : float
        The reaching band ``eps`` on every ``|s_i|`` (default
        :data:`~fivebar_smc.analysis.reaching.REACH_THRESHOLD`).
    torque_limit_Nm : sequence of float, optional
        Each joint's torque limit the run had (N m; None or ``inf`` entries: unlimited).
    lag_s : float
        The actuator's lag the run had (s; recorded with the actuator usage).
    tracking_tube_rad : float
        The tube of :func:`~fivebar_smc.analysis.tracking.tracking_lost_at` (rad).

    Returns
    -------
    dict
        JSON-ready: ``controller``, ``surface``, ``scenario``, ``diverged``,
        ``diverged_at_s``, ``divergence_reason``; ``tracking_lost``, ``tracking_lost_at_s``
        and ``tracking_tube_rad`` (a law that left its path, apart from a divergence); the figures of :func:`summarize` (or
        ``not_measured`` with the reason, for a run too short to measure); ``actuator``
        (the usage's figures and ``lag_s``, or ``not_measured``); ``integrator``,
        ``simulated_s``, ``wall_s`` and ``provenance``. A :class:`SignalError` of the
        metrics or of the actuator usage (a run that diverged at once has too few samples)
        is not raised: its message is the ``not_measured`` of that part.
    """
    head = {
        "controller": result.controller,
        "surface": result.surface,
        "scenario": result.scenario,
        "diverged": result.diverged_at_s is not None,
        "diverged_at_s": result.diverged_at_s,
        "divergence_reason": result.divergence_reason,
    }
    try:
        signals = windowed(result, None)  # the arrays every figure reads, read once
        lost = tracking_lost_at(signals, tube_rad=tracking_tube_rad)
    except SignalError:  # no samples to judge: the metrics below say why
        signals, lost = result, None
    head.update({"tracking_lost": lost is not None, "tracking_lost_at_s": lost,
                 "tracking_tube_rad": tracking_tube_rad})  # fmt: skip
    try:
        metrics = summarize(
            signals, disturbance_onset_s=disturbance_onset_s, reach_threshold=reach_threshold
        )
    except SignalError as exc:  # too little of a run (it diverged at once): say so, not a number
        metrics = {"not_measured": str(exc)}
    try:
        metrics["actuator"] = {
            **actuator_usage(result, torque_limit_Nm=torque_limit_Nm).as_dict(),
            "lag_s": lag_s,
        }
    except SignalError as exc:
        metrics["actuator"] = {"not_measured": str(exc)}
    tail = {
        "integrator": integrator,
        "simulated_s": float(result.t[-1]) if len(result.t) else 0.0,
        "wall_s": result.wall_s,
        "provenance": result.provenance,  # `simulate --from` this file runs it again
    }
    return {**head, **metrics, **tail}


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
