"""Read and check the arrays an analysis needs, from a result object or from plain arrays.

Every metric takes its data through :func:`get_time_and` and its windows and options
through the checks here, so each refuses bad data the same way, with one
:class:`SignalError` whose one-line message names the value:

* a non-finite sample (NaN, inf) in ``t`` or a signal: the signal, the index and the time;
* time that does not increase strictly (unsorted or repeated stamps): the index;
* ``t`` and a signal of different lengths: both lengths;
* fewer samples than the metric needs: how many there are and how many it needs;
* a window that is reversed or holds no sample, or starts past the end of the data;
* a threshold, cut-off or onset outside its range: the value and what is allowed;
* samples that are not evenly spaced where a spectrum needs them: the step and where.
  Spectra refuse such data rather than resample them (interpolation would change the
  very high-frequency content they measure); resample first if that is what you want.

A diverged run's arrays end before the divergence, so they are finite and pass. Signals
a metric does not read (e.g. ``Pi_hat`` of a law without one, NaN throughout) are never
checked.
"""

from __future__ import annotations

import math

import numpy as np

#: Fewest samples a spectrum is computed from (one Welch segment of at least this many).
MIN_SPECTRUM_SAMPLES = 16
#: Frequencies within this share of the Nyquist frequency count as at it: the Nyquist
#: frequency of a median step of 0.01 s computes to 50.000000000001 Hz.
NYQUIST_RTOL = 1e-9
#: A spectrum needs every step ``t[k+1] - t[k]`` within this share of the median step.
UNIFORM_RTOL = 1e-2
#: A step above this many median steps is a gap (a dropped message, rows missing from a CSV):
#: one sample lost doubles the step, and jitter of up to ±25 % of the step stays below 1.5.
GAP_FACTOR = 1.5


class SignalError(ValueError):
    """Data, or an option, that a metric cannot be computed from; the message names the value.

    One line, naming the signal and the first bad sample (index, time), the lengths, the
    count of samples and how many are needed, the window, or the option's value and what is
    allowed.

    Attributes
    ----------
    parameter : str or None
        The argument the message is about when it is an option (``"cutoff_hz"``,
        ``"threshold"``, ``"start"`` …), so a command line can name its own flag; the
        message then starts with ``"<parameter>="``. None for errors in the data.
    """

    def __init__(self, message: str, parameter: str | None = None) -> None:
        super().__init__(message)
        self.parameter = parameter


def _g(v) -> str:
    """A number for a message (``%g``), else its repr."""
    try:
        return f"{float(v):g}"
    except (TypeError, ValueError):
        return repr(v)


def _array(value, name: str) -> np.ndarray:
    try:
        return np.asarray(value, float)
    except (TypeError, ValueError):
        raise SignalError(f"{name}: not an array of numbers ({type(value).__name__})") from None


def as_time(t, name: str = "t") -> np.ndarray:
    """``t`` as a finite, strictly increasing array of shape (N,); else :class:`SignalError`."""
    t = _array(t, name)
    if t.ndim == 2 and t.shape[1] == 1:
        t = t[:, 0]
    if t.ndim != 1:
        raise SignalError(f"{name} has shape {t.shape}: needs one time per sample, shape (N,)")
    bad = np.flatnonzero(~np.isfinite(t))
    if len(bad):
        k = int(bad[0])
        raise SignalError(
            f"{name}[{k}] = {t[k]:g}: not a finite time; every sample time must be finite"
        )
    back = np.flatnonzero(np.diff(t) <= 0)
    if len(back):
        k = int(back[0]) + 1
        how = "repeats" if t[k] == t[k - 1] else "comes before"
        raise SignalError(
            f"{name}[{k}] = {t[k]:g} s {how} {name}[{k - 1}] = {t[k - 1]:g} s: "
            "time must increase strictly (no unsorted or repeated samples)"
        )
    return t


def as_samples(value, name: str, t: np.ndarray | None = None) -> np.ndarray:
    """``value`` as a finite array of shape (N, k), one row per entry of ``t`` (if given)."""
    x = _array(value, name)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[1] == 0:
        raise SignalError(
            f"{name} has shape {x.shape}: needs one row per sample, shape (N,) or (N, k)"
        )
    if t is not None and x.shape[0] != len(t):
        raise SignalError(
            f"{name} has {x.shape[0]} samples, t has {len(t)}: needs one row of {name} per time"
        )
    bad = np.argwhere(~np.isfinite(x))
    if len(bad):
        k, j = (int(i) for i in bad[0])
        at = f" at t = {t[k]:g} s" if t is not None else ""
        raise SignalError(
            f"{name}[{k}, {j}] = {x[k, j]:g}{at}: not finite; every sample must be "
            "finite (a diverged run's arrays end before the divergence)"
        )
    return x


def get_time_and(result, t, name: str, value) -> tuple[np.ndarray, np.ndarray]:
    """``(t, x)``, checked, with ``x`` of shape (N, k): from ``result.<name>`` or the arrays.

    Raises :class:`SignalError` for missing arrays, a shape or length mismatch, non-finite
    samples or time that does not increase strictly (see the module's list).
    """
    if result is not None:
        t, value = getattr(result, "t", None), getattr(result, name, None)
    if t is None or value is None:
        raise SignalError(f"needs a result with t and {name}, or the arrays t and {name}")
    t = as_time(t)
    return t, as_samples(value, name, t)


def need_samples(n: int, need: int, name: str, what: str, where: str = "") -> None:
    """:class:`SignalError` unless ``n >= need`` (``what`` says what needs them)."""
    if n < need:
        plural = "sample" if n == 1 else "samples"
        raise SignalError(f"{name} has {n} {plural}{where}; {what} needs at least {need}")


def window_text(start: float, end: float | None) -> str:
    """``[start, end) s`` for a message (``end`` None: ``end``)."""
    return f"[{start:g}, {'end' if end is None else f'{end:g}'}) s"


def check_window(window, name: str = "window") -> tuple[float, float | None] | None:
    """``(start, end)`` with finite ``start < end`` (``end`` None: to the last sample)."""
    if window is None:
        return None
    try:
        a, b = window
    except (TypeError, ValueError):
        raise SignalError(f"{name}={window!r}: allowed a pair (start, end) in s, end None for the last sample",
                          parameter=name) from None  # fmt: skip
    a = number(a, f"{name} start")
    b = None if b is None else number(b, f"{name} end")
    if b is not None and not a < b:
        raise SignalError(f"{name}=({a:g}, {b:g}): allowed start < end", parameter=name)
    return a, b


def window_mask(t: np.ndarray, window: tuple[float, float | None] | None) -> np.ndarray:
    """Samples in ``[start, end)`` (``end`` None: to the last sample); the window is checked."""
    window = check_window(window)
    if window is None:
        return np.ones_like(t, bool)
    a, b = window
    return (t >= a) & ((t < b) if b is not None else True)


def select(t: np.ndarray, x: np.ndarray, window, name: str = "window"):
    """The samples of ``t`` and ``x`` in ``window``; :class:`SignalError` if it holds none."""
    window = check_window(window, name)
    if window is None:
        return t, x
    m = window_mask(t, window)
    if not m.any():
        a, b = window
        span = f"the data cover t = {t[0]:g} … {t[-1]:g} s" if len(t) else "there are no samples"
        if len(t) and a > t[-1]:
            raise SignalError(f"{name} {window_text(a, b)} starts after the last sample ({span}); "
                              f"allowed a start <= {t[-1]:g} s", parameter=name)  # fmt: skip
        raise SignalError(f"{name} {window_text(a, b)} holds no sample ({span})", parameter=name)
    return t[m], x[m]


def number(
    value,
    name: str,
    *,
    low: float | None = None,
    low_open: bool = False,
    high: float | None = None,
    high_open: bool = False,
    allowed: str | None = None,
) -> float:
    """``value`` as a finite float within the bounds; else :class:`SignalError` naming it."""
    try:
        v = float(value)
    except (TypeError, ValueError, OverflowError):  # an int too large for a float
        v = math.nan
    ok = math.isfinite(v)
    ok = ok and (low is None or (v > low if low_open else v >= low))
    ok = ok and (high is None or (v < high if high_open else v <= high))
    if not ok:
        if allowed is None:
            parts = ["a finite number"]
            if low is not None:
                parts.append(f"{'>' if low_open else '>='} {low:g}")
            if high is not None:
                parts.append(f"{'<' if high_open else '<='} {high:g}")
            allowed = " ".join(parts)
        raise SignalError(f"{name}={_g(value)}: allowed {allowed}", parameter=name.split()[0])
    return v


def median(x: np.ndarray) -> float:
    """``np.median`` of the numbers ``x``, to the bit (NaN if one is NaN, or if there are
    none).

    ``np.median`` checks its result for NaN through ``numpy.ma``, and importing that costs
    a command 12 ms of its start-up; the partition and the mean of the middle value or two
    are np.median's own, the mean's sum starting from +0.0 as NumPy's does (so -0.0 is 0.0).
    """
    x = np.asarray(x, float).ravel()
    n = len(x)
    if n == 0 or np.isnan(x).any():
        return math.nan
    k = n // 2
    if n % 2:
        return float(0.0 + np.partition(x, k)[k])
    part = np.partition(x, (k - 1, k))
    with np.errstate(over="ignore", invalid="ignore"):  # inf, or inf - inf: NumPy's too
        return float((0.0 + part[k - 1] + part[k]) / 2)


def median_step(t: np.ndarray) -> float:
    """The median of the steps ``t[k+1] - t[k]`` of ``t`` (its units; NaN with fewer than 2
    samples)."""
    return median(np.diff(t))


def sampling_rate_hz(t: np.ndarray) -> float:
    """``1 / median(diff(t))`` (Hz) of increasing ``t`` with at least 2 samples."""
    h = median_step(t)
    fs = 1.0 / h
    if not math.isfinite(fs) or fs == 0:
        raise SignalError(f"t: the median step {h:g} s gives no finite sampling rate")
    return fs


def nyquist_hz(t: np.ndarray) -> float:
    """Half the sampling rate ``1 / median(diff(t))`` (Hz); ``t`` has at least 2 samples."""
    return 0.5 * sampling_rate_hz(t)


def below_nyquist(frequency_hz: float, t: np.ndarray) -> bool:
    """``frequency_hz`` below the Nyquist frequency of ``t`` by more than :data:`NYQUIST_RTOL`."""
    return frequency_hz < nyquist_hz(t) * (1 - NYQUIST_RTOL)


def uneven_steps(t: np.ndarray) -> np.ndarray:
    """The indices ``k`` of the steps ``t[k] -> t[k+1]`` off the median step by more than
    :data:`UNIFORM_RTOL` of it (``t`` increasing, at least 2 samples)."""
    steps = np.diff(t)
    h = median(steps)
    return np.flatnonzero(np.abs(steps - h) > UNIFORM_RTOL * h)


def check_uniform(t: np.ndarray, what: str = "the spectrum") -> None:
    """:class:`SignalError` unless every step is within :data:`UNIFORM_RTOL` of the median."""
    steps = np.diff(t)
    h = median(steps)
    off = uneven_steps(t)
    if len(off):
        k = int(off[0])
        # Resampling fills no gap (the line across one would be read as data): a window then.
        fix = ("analyze a span without a gap (--window)" if len(gap_steps(t))
               else "resample the data first")  # fmt: skip
        raise SignalError(
            f"t is not evenly spaced: t[{k + 1}] - t[{k}] = {steps[k]:g} s, the median step is {h:g} s; "
            f"{what} needs every step within {UNIFORM_RTOL:.0%} of it ({fix})"
        )


def gap_steps(t: np.ndarray) -> np.ndarray:
    """The steps of ``t`` that are gaps: ``t[k+1] - t[k] > GAP_FACTOR * median step``.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times (s), finite and strictly increasing.

    Returns
    -------
    ndarray of int
        The indices ``k`` of the steps ``t[k] -> t[k+1]`` that span a gap, in order; empty
        with fewer than 3 samples (two steps at least are needed to tell a gap from the
        step).
    """
    if len(t) < 3:
        return np.zeros(0, int)
    steps = np.diff(t)
    return np.flatnonzero(steps > GAP_FACTOR * median(steps))


def gap_text(t: np.ndarray, gaps: np.ndarray, limit: int = 5) -> str:
    """Where the gaps ``gaps`` (from :func:`gap_steps`) of ``t`` are, in words.

    Each as ``after t = T s (D ms, M missing)``: the time of the sample before it (s), its
    length (ms) and the samples it misses at the median step (``round(D / h) - 1``); the
    first ``limit`` of them, then ``…``.
    """
    h = median_step(t)
    at = ", ".join(
        f"t = {t[k]:.6g} s ({(t[k + 1] - t[k]) * 1e3:.4g} ms, "
        f"{max(round((t[k + 1] - t[k]) / h) - 1, 1)} missing)"
        for k in gaps[:limit].tolist()
    )
    return "after " + at + (" …" if len(gaps) > limit else "")


def time_notes(
    what: str, t: np.ndarray, gap: str = "dropped message(s)", *, resampled: bool = False
) -> list[str]:
    """The gaps and the jitter of the stamps ``t`` of ``what``, one sentence each.

    Parameters
    ----------
    what : str
        What the stamps are of, to start each sentence: a topic, ``"t"`` for a CSV's column.
    t : ndarray, shape (N,)
        Sample times (s). Stamps that are not finite or not strictly increasing give no
        notes: the metrics refuse them, in one line naming the sample.
    gap : str
        What a gap is, in words, after its count (a bag drops messages, a CSV misses rows).
    resampled : bool
        Whether the signals are then resampled (the jitter's sentence says so, not "kept
        as recorded").

    Returns
    -------
    list of str
        A sentence on the steps above :data:`GAP_FACTOR` median steps (:func:`gap_steps`:
        where, how long, how many samples missing), one on the other steps off the median by
        more than :data:`UNIFORM_RTOL` (jitter); empty for even steps or fewer than 3
        samples.
    """
    t = np.asarray(t, float)
    if t.ndim != 1 or len(t) < 3 or not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        return []
    steps = np.diff(t)
    h = median(steps)
    notes = []
    gaps = gap_steps(t)
    if len(gaps):
        notes.append(f"{what}: {len(gaps)} {gap} (a step above {GAP_FACTOR:g} × the median "
                     f"{h * 1e3:.4g} ms) {gap_text(t, gaps)}")  # fmt: skip
    # Jitter is of the other steps: a gap has its own sentence.
    if len(np.setdiff1d(uneven_steps(t), gaps)):
        steps = np.delete(steps, gaps)
        notes.append(f"{what}: stamps uneven, steps {steps.min() * 1e3:.4g} – {steps.max() * 1e3:.4g} ms "
                     f"around the median {h * 1e3:.4g} ms: "
                     + ("resampled (next)" if resampled else
                        "kept as recorded (spectra need even steps: resample)"))  # fmt: skip
    return notes


def resample_even(
    t: np.ndarray, signals: dict[str, np.ndarray | None], step: float | None = None
) -> tuple[np.ndarray, dict[str, np.ndarray | None], float]:
    """Every signal on an even grid by linear interpolation (``analyze --resample``).

    The grid runs from ``t[0]`` at the median step of ``t`` (or ``step``) to the last grid
    point at or before ``t[-1]`` (no extrapolation). Across a gap the interpolation is the
    straight line between the samples on either side: the notes of :func:`time_notes` say
    where those are.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times (s), finite and strictly increasing, at least 2.
    signals : dict of str -> ndarray of shape (N, k) or None
        The signals to resample, by name (None entries stay None).
    step : float, optional
        The grid's step (s); default the median step of ``t``.

    Returns
    -------
    grid : ndarray, shape (M,)
        The even times (s).
    out : dict of str -> ndarray of shape (M, k) or None
        Each signal on ``grid``.
    step : float
        The grid's step (s).

    Raises
    ------
    SignalError
        ``t`` not finite or not strictly increasing, fewer than 2 samples, or a signal of
        another length or with a non-finite sample (named, with its index and time), which
        the interpolation would spread to its neighbours.
    """
    t = as_time(t)
    need_samples(len(t), 2, "t", "resampling")
    h = median_step(t) if step is None else float(step)
    grid = even_grid(float(t[0]), float(t[-1]), h)
    out = {n: None if x is None else interpolate(grid, t, as_samples(x, n, t))
           for n, x in signals.items()}  # fmt: skip
    return grid, out, h


def resampled_note(step: float, of: str, t: np.ndarray) -> str:
    """The note of a resampling at ``step`` (s), the median step of ``of``'s stamps ``t``
    (s): what it did to data with gaps (a straight line across each, not data) or jitter
    (interpolation between samples smooths, lowering TV and the amplitudes near Nyquist)."""
    gaps = len(gap_steps(t)) > 0
    jitter = len(t) > 1 and len(np.setdiff1d(uneven_steps(t), gap_steps(t))) > 0
    return (f"every signal resampled onto an even {step * 1e3:.4g} ms grid (the median step "
            f"of {of}) by linear interpolation"
            + ("; across the gap(s) too: a straight line there, not data" if gaps else "")
            + ("; between uneven stamps it smooths: TV and amplitudes near the Nyquist "
               "frequency come out lower" if jitter else ""))  # fmt: skip


def even_grid(start: float, end: float, step: float) -> np.ndarray:
    """``start + k step`` for ``k = 0, 1 …`` up to ``end`` (s): the grid of a resampling.

    A last point that lands on ``end`` but for round-off (within 1e-9 of a step) is kept.
    """
    return start + np.arange(int(np.floor((end - start) / step + 1e-9)) + 1) * step


def interpolate(grid: np.ndarray, t: np.ndarray, x: np.ndarray) -> np.ndarray:
    """Each column of ``x`` (shape (N, k), sampled at increasing ``t``) linearly
    interpolated at ``grid``, shape (M, k); held at the end values outside ``t``."""
    return np.column_stack([np.interp(grid, t, x[:, j]) for j in range(x.shape[1])])


def check_cutoff(cutoff_hz, t: np.ndarray, name: str = "cutoff_hz") -> float:
    """``cutoff_hz`` within ``(0, Nyquist)`` of the samples ``t`` (at least 2); at the
    Nyquist frequency within :data:`NYQUIST_RTOL` counts as at it, so refused."""
    nyq = nyquist_hz(t)
    allowed = f"above 0 and below the Nyquist frequency {nyq:.12g} Hz of the data"
    value = number(cutoff_hz, name, low=0.0, low_open=True, allowed=allowed)
    if not below_nyquist(value, t):
        where = "at" if abs(value - nyq) <= NYQUIST_RTOL * nyq else "above"
        raise SignalError(
            f"{name}={value:g}: allowed {allowed} ({value:g} Hz is {where} it)", parameter=name
        )
    return value


def finite_figures(name: str, x: np.ndarray, *figures) -> None:
    """:class:`SignalError` if a figure computed from the finite ``x`` overflowed."""
    for f in figures:
        if f is not None and not np.all(np.isfinite(np.asarray(f, float))):
            raise SignalError(
                f"{name}: the figures overflow (largest |{name}| = {np.abs(x).max():g}); "
                "values this large are not a run's data"
            )
