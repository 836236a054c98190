"""Tracking accuracy over time windows (DESIGN §7).

Windows: transient [0, 1) s, steady [1, 3) s, disturbed [3, end] s. Each gives
the max and RMS of |e| per joint (rad) and of |P - P_d| (m). A window without samples
(a run that ended before it, e.g. one that diverged) is not measured: NaN in
:class:`WindowErrors`, None in its :meth:`~WindowErrors.as_dict`. A window a gap in ``t``
falls in (rows missing from a robot's log) says where: its figures are of the samples
recorded, and its max may have been passed in the gap.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .signals import (
    SignalError,
    as_samples,
    check_window,
    finite_figures,
    gap_steps,
    gap_text,
    get_time_and,
    median_step,
    window_text,
)

#: The default tube of :func:`tracking_lost_at` (rad): far above the error of any law that
#: tracks (mrad to a tenth of a rad on the paper's scenarios), far below a run that has left
#: its path (a law that falls away leaves it by radians). A scenario may set its own.
TRACKING_TUBE_RAD = 0.5

#: name -> (start, end) in seconds; ``None`` ends at the last sample (inclusive).
WINDOWS: dict[str, tuple[float, float | None]] = {
    "transient": (0.0, 1.0),
    "steady": (1.0, 3.0),
    "disturbed": (3.0, None),
}


def disturbance_onset(torque: list[float] | tuple[float, ...], onset_s: float) -> float | None:
    """The onset the metrics measure from: ``onset_s`` when some of the step's ``torque`` is
    non-zero, None when the scenario has no disturbance (a step of zero torque).

    Parameters
    ----------
    torque : sequence of float
        The disturbance step on the joints (N m, or rad/s² when it enters as an acceleration).
    onset_s : float
        When it starts (s).

    Returns
    -------
    float or None
        ``onset_s``, or None without a disturbance.
    """
    return float(onset_s) if any(float(d) != 0.0 for d in torque) else None


#: ``disturbance_onset_s`` (:func:`~fivebar_smc.analysis.summary.summarize`) meaning "the
#: onset the result records" (:func:`recorded_onset`).
RECORDED = "recorded"
#: The onset assumed where a result records none: the paper's disturbance step (s).
ASSUMED_ONSET_S = WINDOWS["disturbed"][0]


def onset_of_provenance(provenance: object) -> tuple[float | None, str]:
    """The disturbance onset of the scenario a run's ``provenance`` records, and where it
    came from: ``(onset_s, "scenario")`` (None for a scenario without a disturbance), else
    ``(ASSUMED_ONSET_S, "assumed")`` (no scenario recorded, or not one that can be read)."""
    scenario = provenance.get("scenario") if isinstance(provenance, dict) else None
    d = scenario.get("disturbance") if isinstance(scenario, dict) else None
    try:
        return disturbance_onset(d["torque_Nm"], d["onset_s"]), "scenario"
    except (TypeError, KeyError, ValueError):
        return ASSUMED_ONSET_S, "assumed"


def recorded_onset(result: object) -> tuple[float | None, str]:
    """The disturbance onset ``result`` records, and where it came from (``"scenario"`` or
    ``"assumed"``): a saved run's own (:class:`~fivebar_smc.analysis.saved.SavedSignals`'
    ``disturbance_onset_s``), or that of the scenario in its ``provenance`` (a
    ``SimulationResult`` of ``run_experiment``), else :data:`ASSUMED_ONSET_S`."""
    if hasattr(result, "disturbance_onset_s"):
        return result.disturbance_onset_s, getattr(result, "disturbance_onset_from", "assumed")
    return onset_of_provenance(getattr(result, "provenance", None))


def tracking_windows(onset_s: float | None = 3.0) -> dict[str, tuple[float, float | None]]:
    """The windows a scenario has: :data:`WINDOWS` with ``disturbed`` from ``onset_s`` on.

    Parameters
    ----------
    onset_s : float or None
        The disturbance's onset (s); None: no disturbance, so no ``disturbed`` window and
        ``steady`` runs from 1 s to the last sample.

    Returns
    -------
    dict of str -> (float, float or None)
        ``transient`` [0, 1) s, ``steady`` [1, onset) s and ``disturbed`` [onset, end];
        a window that would be empty or reversed by an early onset is left out.
    """
    (t0, t1), steady = WINDOWS["transient"], WINDOWS["steady"][0]
    if onset_s is None:
        return {"transient": (t0, t1), "steady": (steady, None)}
    out: dict[str, tuple[float, float | None]] = {"transient": (t0, min(t1, onset_s))}
    if onset_s > steady:
        out["steady"] = (steady, onset_s)
    out["disturbed"] = (onset_s, None)
    return {k: (a, b) for k, (a, b) in out.items() if b is None or a < b}


@dataclass(frozen=True)
class WindowErrors:
    """Errors over one window; NaN (not measured) where the window holds no sample.

    Attributes
    ----------
    max_joint_error_rad : list of float
        Largest ``|e|`` per joint (rad).
    rms_joint_error_rad : list of float
        Root mean square of ``e`` per joint (rad).
    max_ee_error_m : float
        Largest end-effector distance ``|P - P_d|`` (m); NaN without end-effector errors.
    rms_ee_error_m : float
        Root mean square of ``|P - P_d|`` (m); NaN without end-effector errors.
    samples : int
        Number of samples in the window.
    gaps : str or None
        Where gaps in ``t`` fall in the window (:func:`~.signals.gap_text`), or None: the
        figures are then of the recorded samples alone (the RMS weighs each sample alike).
    covers : str or None
        Where the data start or end inside the window, or before or after it, in words
        (``the data end at t = 1 s, inside the window``); None where they cover it whole.
        A window a short run ends in is measured over what it has, said here: a "steady"
        figure of one sample is no verdict on the steady state.
    """

    max_joint_error_rad: list[float]
    rms_joint_error_rad: list[float]
    max_ee_error_m: float
    rms_ee_error_m: float
    samples: int
    gaps: str | None = None
    covers: str | None = None

    def as_dict(self) -> dict:
        """JSON-ready, with NaN as None."""

        def clean(v):
            if isinstance(v, list):
                return [clean(x) for x in v]
            return None if isinstance(v, float) and not np.isfinite(v) else v

        return {k: clean(v) for k, v in asdict(self).items()}


def _window(
    t: np.ndarray, e: np.ndarray, ee: np.ndarray | None, start: float, end: float | None,
    gaps: np.ndarray,
) -> WindowErrors:  # fmt: skip
    mask = (t >= start) & ((t < end) if end is not None else np.ones_like(t, bool))
    n = e.shape[1]
    inside = gaps_within(t, gaps, start, end)
    covers = _coverage(t, start, end)
    if not mask.any():  # a window the run never reached, or one a gap swallowed
        nan = [float("nan")] * n
        return WindowErrors(nan, nan, float("nan"), float("nan"), 0,
                            gap_text(t, inside) if len(inside) else None, covers)  # fmt: skip
    ew = np.abs(e[mask])
    eew = np.linalg.norm(ee[mask], axis=1) if ee is not None else np.full(mask.sum(), np.nan)
    with np.errstate(over="ignore"):
        w = WindowErrors(
            max_joint_error_rad=ew.max(axis=0).tolist(),
            rms_joint_error_rad=np.sqrt(np.mean(ew**2, axis=0)).tolist(),
            max_ee_error_m=float(eew.max()),
            rms_ee_error_m=float(np.sqrt(np.mean(eew**2))),
            samples=int(mask.sum()),
            gaps=gap_text(t, inside) if len(inside) else None,
            covers=covers,
        )
    finite_figures("e", e, w.max_joint_error_rad, w.rms_joint_error_rad)
    if ee is not None:
        finite_figures("ee_error", ee, w.max_ee_error_m, w.rms_ee_error_m)
    return w


def _coverage(t: np.ndarray, start: float, end: float | None) -> str | None:
    """Where ``t`` starts or ends within, before or after ``[start, end)`` (s), in words, to
    half a median step (a first sample at ``start`` and a last at ``end - h`` cover it); None
    where it covers the window whole (``end`` None: to the last sample, always at its end)."""
    if not len(t):
        return None
    h = median_step(t) if len(t) > 1 else 0.0
    first, last = float(t[0]), float(t[-1])
    if end is not None and first >= end:
        return f"the data start at t = {first:g} s, after the window ends"
    if last < start:
        return f"the data end at t = {last:g} s, before the window starts"
    if end is None and len(t) > 1 and last <= start + h / 2:
        # An open window (to the end) holding only the sample where it starts: a disturbed
        # window of a run that ends at the onset has no sample of the disturbance acting.
        return f"the data end at t = {last:g} s, where the window starts"
    said = []
    if first > start + h / 2:
        said.append(f"start at t = {first:g} s")
    if end is not None and last < end - 1.5 * h:
        said.append(f"end at t = {last:g} s")
    return f"the data {' and '.join(said)}, inside the window" if said else None


def window_note(w: dict) -> str:
    """What a window's figures are of, for a line after them (``""`` or ``" (...)"``), from
    :meth:`WindowErrors.as_dict`: the gaps in it and where the data stop short of it; the
    one wording ``simulate`` and ``analyze`` print."""
    said = []
    if w.get("gaps") is not None:
        said.append(f"a gap in t covers the window: {w['gaps']}" if not w["samples"]
                    else f"of the recorded samples: gap {w['gaps']}")  # fmt: skip
    if w.get("covers") is not None:
        count = w["samples"]
        said.append(f"{w['covers']}: {count} sample{'s' * (count != 1)}" if count else w["covers"])
    return f" ({'; '.join(said)})" if said else ""


def gaps_within(t: np.ndarray, gaps: np.ndarray, start: float, end: float | None) -> np.ndarray:
    """The gaps of ``t`` (:func:`~.signals.gap_steps`) that fall in ``[start, end)`` (s; end
    None: to the last sample): a gap ``t[k] -> t[k + 1]`` does where a sample it misses
    would, the first at ``t[k] + h``, the last at ``t[k + 1] - h``, to half a median step
    ``h``."""
    if not len(gaps):
        return gaps
    h = median_step(t)
    late_enough = t[gaps + 1] > start + h / 2
    return gaps[late_enough & ((t[gaps] < end - 1.5 * h) if end is not None else True)]


def tracking_errors(
    result=None,
    *,
    t: np.ndarray | None = None,
    e: np.ndarray | None = None,
    ee_error: np.ndarray | None = None,
    windows: dict[str, tuple[float, float | None]] | None = None,
) -> dict[str, WindowErrors]:
    """Tracking errors per window, from a result or from plain arrays.

    Parameters
    ----------
    result : SimulationResult, optional
        Anything with ``t``, ``e`` and ``ee_error``.
    t : ndarray, shape (N,)
        Sample times (s), when no result is given.
    e : ndarray, shape (N, n)
        Joint errors (rad), when no result is given.
    ee_error : ndarray, shape (N, 2), optional
        End-effector errors (m).
    windows : dict of str -> (float, float or None), optional
        name -> (start, end) in s, samples with ``start <= t < end``, finite
        ``start < end``; end None means to the last sample. Default: the windows of the
        result's own scenario (:func:`tracking_windows` of its :func:`recorded_onset`:
        ``steady`` up to its disturbance, no ``disturbed`` window without one), or
        :data:`WINDOWS` for plain arrays and a result that records no scenario.

    Returns
    -------
    dict of str -> WindowErrors
        One per window; a window without samples is not measured (NaN figures,
        ``samples`` 0).

    Raises
    ------
    SignalError
        Neither a result nor ``t`` and ``e``; non-finite samples (an ``ee_error`` that
        is NaN throughout counts as absent: a plant without an end effector), time not
        strictly increasing, lengths that differ; a window that is reversed or not a
        pair; no window holding any sample.
    """
    if result is not None:
        ee_error = getattr(result, "ee_error", None)
    if windows is None:
        windows = WINDOWS if result is None else tracking_windows(recorded_onset(result)[0])
    t, e = get_time_and(result, t, "e", e)
    ee = None if ee_error is None or _all_nan(ee_error) else as_samples(ee_error, "ee_error", t)
    if not windows:
        raise SignalError(f"windows={windows!r}: allowed at least one window", parameter="windows")
    spans = {name: check_window(w, f"windows[{name!r}]") for name, w in windows.items()}
    for name, span in spans.items():
        if span is None:
            raise SignalError(f"windows[{name!r}]=None: allowed a pair (start, end) in s",
                              parameter=f"windows[{name!r}]")  # fmt: skip
    gaps = gap_steps(t)
    out = {name: _window(t, e, ee, a, b, gaps) for name, (a, b) in spans.items()}
    if not any(w.samples for w in out.values()):
        where = ", ".join(f"{n} {window_text(a, b)}" for n, (a, b) in spans.items())
        raise SignalError(
            f"no window holds a sample: {where}; the data cover t = {t[0]:g} … {t[-1]:g} s"
            if len(t)
            else "no window holds a sample: e has 0 samples"
        )
    return out


def _all_nan(value) -> bool:
    """NaN throughout: "not applicable" (a plant without an end effector), not bad data."""
    try:
        a = np.asarray(value, float)
    except (TypeError, ValueError):
        return False
    return a.size > 0 and bool(np.all(np.isnan(a)))


def tracking_lost_at(
    result=None,
    *,
    t: np.ndarray | None = None,
    e: np.ndarray | None = None,
    tube_rad: float = TRACKING_TUBE_RAD,
) -> float | None:
    """When tracking is lost: the first time any joint's ``|e|`` leaves the tube (DESIGN §7).

    A lost run is numerically sound (its states are finite, inside the workspace): the law
    no longer follows its path. That is a verdict on the law, distinct from a divergence.

    Parameters
    ----------
    result : object, optional
        Anything with ``t`` and ``e``; takes precedence over the arrays.
    t : ndarray, shape (N,), optional
        Sample times (s).
    e : ndarray, shape (N, n), optional
        Joint errors ``theta - theta_d`` (rad).
    tube_rad : float
        The tube's half-width (rad), > 0.

    Returns
    -------
    float or None
        The first sample time with ``max_i |e_i| > tube_rad`` (s); None: tracked throughout.

    Raises
    ------
    SignalError
        Missing or non-finite samples, or a tube that is not a number > 0.
    """
    t, e = get_time_and(result, t, "e", e)
    if not (isinstance(tube_rad, int | float) and np.isfinite(tube_rad) and tube_rad > 0):
        raise SignalError(f"tube_rad={tube_rad!r}: needs a number > 0 (rad)")
    out = np.abs(as_samples(e, "e")).max(axis=1) > tube_rad
    return float(t[int(np.argmax(out))]) if out.any() else None
