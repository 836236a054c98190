"""Chattering of a control signal (DESIGN §7): total variation and spectrum.

* total variation ``TV(u) = sum_k |u[k+1] - u[k]|`` per joint, and per second;
* the one-sided power spectral density (Welch, Hann windows, mean removed);
* the fraction of the control's power above a cut-off (default 50 Hz), and the
  dominant frequency above it;
* the largest single-step jump ``max_k |u[k+1] - u[k]|``, which separates a
  switching (discontinuous) control from a continuous one at the sampling step.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy import signal as sps

from .signals import (
    MIN_SPECTRUM_SAMPLES,
    SignalError,
    as_samples,
    as_time,
    check_cutoff,
    check_uniform,
    finite_figures,
    get_time_and,
    need_samples,
    number,
    nyquist_hz,
    sampling_rate_hz,
    select,
)

#: Default cut-off of the chattering band (Hz): power above it counts as chattering.
CUTOFF_HZ = 50.0
#: Welch segment length (samples) of the spectra.
SEGMENT = 1024


@dataclass(frozen=True)
class Chattering:
    """Per-joint chattering figures (lists have one entry per joint).

    Figures in units of ``u`` are N m for joint torques. None means "not measured":
    the data cannot give that figure (it is never a default that reads as a verdict).

    Attributes
    ----------
    tv : list of float
        Total variation ``sum_k |u[k+1] - u[k]|`` over the window (units of ``u``).
    tv_per_s : list of float
        ``tv`` divided by ``duration_s`` (units of ``u`` per s).
    hf_power_fraction : list of float or None
        Share of the power spectral density above ``cutoff_hz``, in [0, 1]; 0 for a
        constant signal (it has no power, none above the cut-off either). None (not
        measured) when the window holds fewer than
        :data:`~fivebar_smc.analysis.signals.MIN_SPECTRUM_SAMPLES` samples, or (in
        :func:`~fivebar_smc.analysis.summary.summarize` only) when the cut-off is at
        or above the Nyquist frequency.
    dominant_hf_hz : list of float or None
        Frequency of the spectral peak above ``cutoff_hz`` (Hz); None where there is
        no power above it, or no spectrum (as ``hf_power_fraction``).
    max_step_jump : list of float
        Largest single-step change ``max_k |u[k+1] - u[k]|`` (units of ``u``).
    cutoff_hz : float
        The cut-off frequency the high-frequency figures use (Hz).
    duration_s : float
        Length of the analysed window, last sample time minus first (s).
    """

    tv: list[float]
    tv_per_s: list[float]
    hf_power_fraction: list[float | None]
    dominant_hf_hz: list[float | None]
    max_step_jump: list[float]
    cutoff_hz: float
    duration_s: float

    def as_dict(self) -> dict:
        """JSON-ready."""
        return asdict(self)


def total_variation(u: np.ndarray) -> np.ndarray:
    """``sum_k |u[k+1] - u[k]|`` per column.

    Parameters
    ----------
    u : ndarray, shape (N, k) or (N,)
        Samples of a signal, one row per sample (a 1-D array is one column).

    Returns
    -------
    ndarray, shape (k,)
        Total variation of each column, in the units of ``u``.

    Raises
    ------
    SignalError
        ``u`` with a non-finite sample, of another shape, or of fewer than 2 samples.
    """
    u = as_samples(u, "u")
    need_samples(len(u), 2, "u", "total variation")
    with np.errstate(over="ignore", invalid="ignore"):  # checked below
        tv = np.abs(np.diff(u, axis=0)).sum(axis=0)
    finite_figures("u", u, tv)
    return tv


def power_spectrum(
    t: np.ndarray, u: np.ndarray, segment: int = SEGMENT
) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD by Welch's method.

    Hann windows of ``segment`` samples, mean removed; the sampling rate is
    ``1 / median(diff(t))``. Unevenly sampled data are refused, not resampled.

    Parameters
    ----------
    t : ndarray, shape (N,)
        Sample times (s), strictly increasing and evenly spaced (every step within
        :data:`~fivebar_smc.analysis.signals.UNIFORM_RTOL` of the median step).
    u : ndarray, shape (N, k) or (N,)
        Signal, one row per sample (a 1-D array is one column), finite; ``N`` at least
        :data:`~fivebar_smc.analysis.signals.MIN_SPECTRUM_SAMPLES`.
    segment : int
        Welch segment length in samples (default 1024; at most ``N`` are used), a whole
        number of at least ``MIN_SPECTRUM_SAMPLES``.

    Returns
    -------
    f : ndarray, shape (F,)
        Frequencies (Hz).
    psd : ndarray, shape (F, k)
        Power spectral density (units of u squared per Hz).

    Raises
    ------
    SignalError
        Non-finite samples, time not strictly increasing or unevenly spaced, lengths
        of ``t`` and ``u`` that differ, too few samples, or a ``segment`` out of range.
    """
    t = as_time(t)
    u = as_samples(u, "u", t)
    return _spectrum(t, u, segment)


def _spectrum(t: np.ndarray, u: np.ndarray, segment: int = SEGMENT):
    whole = isinstance(segment, int | np.integer) and not isinstance(segment, bool)
    if not (whole and segment >= MIN_SPECTRUM_SAMPLES):
        raise SignalError(f"segment={segment!r}: allowed a whole number >= {MIN_SPECTRUM_SAMPLES}",
                          parameter="segment")  # fmt: skip
    need_samples(len(t), MIN_SPECTRUM_SAMPLES, "u", "a spectrum")
    check_uniform(t)
    fs = sampling_rate_hz(t)
    with np.errstate(over="ignore", invalid="ignore"):  # checked below
        f, psd = welch(u, fs, min(int(segment), len(t)))
    finite_figures("u", u, psd)
    return f, psd


def hann_window(segment: int) -> np.ndarray:
    """The periodic Hann window of :func:`welch`'s segments (SciPy's ``get_window("hann")``),
    shape (segment,)."""
    return sps.get_window("hann", segment)


def welch(u: np.ndarray, fs: float, segment: int) -> tuple[np.ndarray, np.ndarray]:
    """Welch's one-sided PSD along the first axis, for any number of columns at once.

    SciPy's ``welch`` with its defaults (periodic Hann window, half-overlapping segments,
    each segment's mean removed, density scaling, mean of the segments), written as one
    FFT over every segment of every column: for a batch of runs it is several times
    faster than SciPy's, which works segment by segment through its STFT class.

    Parameters
    ----------
    u : ndarray, shape (N, ...)
        Samples along the first axis; any trailing shape (joints, runs ...).
    fs : float
        Sampling rate (Hz).
    segment : int
        Segment length in samples, at most ``N``.

    Returns
    -------
    f : ndarray, shape (segment // 2 + 1,)
        Frequencies (Hz).
    psd : ndarray, shape (segment // 2 + 1, ...)
        Power spectral density (units of u squared per Hz).
    """
    step = segment - segment // 2
    count = (len(u) - segment // 2) // step
    window = hann_window(segment)
    # Time last and contiguous, so every segment is a view and the FFTs run along rows.
    columns = np.ascontiguousarray(np.moveaxis(u, 0, -1))  # (..., N)
    segments = sliding_window_view(columns, segment, axis=-1)[..., ::step, :][..., :count, :]
    pieces = segments * window  # (..., count, segment)
    pieces -= segments.mean(axis=-1, keepdims=True) * window  # each segment's mean removed
    spectrum = np.fft.rfft(pieces, axis=-1)
    psd = (spectrum.real**2 + spectrum.imag**2).mean(axis=-2) / (fs * (window**2).sum())
    psd[..., 1 : -1 if segment % 2 == 0 else None] *= 2  # one-sided: all but DC (and Nyquist)
    psd = np.moveaxis(psd, -1, 0)
    return np.fft.rfftfreq(segment, 1.0 / fs), psd


def high_frequency_fraction(f: np.ndarray, psd: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """The share of power above ``cutoff_hz``, per column: the one definition (DESIGN §7).

    Parameters
    ----------
    f : ndarray, shape (F,)
        Frequencies (Hz) of the spectrum's bins.
    psd : ndarray, shape (F, ...)
        Power spectral density along the first axis (any trailing shape: joints, runs).
    cutoff_hz : float
        The bins strictly above it count as high-frequency (Hz).

    Returns
    -------
    ndarray, shape (...)
        ``sum(psd[f > cutoff]) / sum(psd)``; 0 where the total is 0 (a constant control).
    """
    return power_share(psd[f > cutoff_hz].sum(axis=0), psd.sum(axis=0))


def power_share(high: np.ndarray, total: np.ndarray) -> np.ndarray:
    """``high / total`` elementwise, 0 where ``total`` is 0 (no power, none of it high): the
    fraction of :func:`high_frequency_fraction` from sums made elsewhere (the lanes' loop)."""
    return np.where(total > 0, high / np.where(total > 0, total, 1), 0.0)


def chattering(
    result=None,
    *,
    t: np.ndarray | None = None,
    u: np.ndarray | None = None,
    cutoff_hz: float = CUTOFF_HZ,
    window: tuple[float, float | None] | None = None,
) -> Chattering:
    """Chattering figures of ``u`` (from ``result.u`` or the arrays), over ``window``.

    Parameters
    ----------
    result : object, optional
        Anything with ``t`` and ``u``, e.g. a ``SimulationResult`` or
        :class:`~fivebar_smc.analysis.saved.SavedSignals`; takes precedence over
        ``t`` and ``u``.
    t : ndarray, shape (N,), optional
        Sample times (s), when no result is given.
    u : ndarray, shape (N, n), optional
        Control torques (N m), when no result is given.
    cutoff_hz : float
        Frequency above which power counts as high-frequency (Hz; default 50).
    window : tuple of (float, float or None), optional
        ``(start, end)`` in s, samples with ``start <= t < end``; ``end`` None runs
        to the last sample. Default: every sample.

    Returns
    -------
    Chattering

    Raises
    ------
    SignalError
        Neither a result nor ``t`` and ``u``; non-finite samples, time not strictly
        increasing, lengths that differ; a window that is reversed or holds no sample,
        or fewer than 2 samples in it; ``cutoff_hz`` not above 0 and below the Nyquist
        frequency; unevenly spaced samples (for the spectrum, from
        :data:`~fivebar_smc.analysis.signals.MIN_SPECTRUM_SAMPLES` samples on).
    """
    t, u = get_time_and(result, t, "u", u)
    return chattering_of(t, u, cutoff_hz, window, strict=True)


def chattering_of(
    t: np.ndarray, u: np.ndarray, cutoff_hz: float, window=None, *, strict: bool = True
) -> Chattering:
    """:func:`chattering` of checked arrays (from :func:`~.signals.get_time_and`).

    ``strict`` False (:func:`~fivebar_smc.analysis.summary.summarize`'s default cut-off
    on a coarsely sampled run): a cut-off at or above the Nyquist frequency leaves the
    high-frequency figures None (not measured) instead of raising.
    """
    t, u = select(t, u, window)
    where = "" if window is None else " in the window"
    need_samples(len(t), 2, "u", "chattering (total variation, step jumps)", where)
    if strict:
        cutoff_hz = check_cutoff(cutoff_hz, t)
    else:
        cutoff_hz = number(cutoff_hz, "cutoff_hz", low=0.0, low_open=True)
    duration = float(t[-1] - t[0])
    tv = total_variation(u)
    jump = np.abs(np.diff(u, axis=0)).max(axis=0)
    n = u.shape[1]
    frac: list[float | None] = [None] * n
    dominant: list[float | None] = [None] * n
    if len(t) >= MIN_SPECTRUM_SAMPLES and cutoff_hz < nyquist_hz(t):
        f, psd = _spectrum(t, u)
        hf = f > cutoff_hz
        frac = high_frequency_fraction(f, psd, cutoff_hz).tolist()
        dominant = [
            float(f[hf][np.argmax(psd[hf, j])]) if hf.any() and psd[hf, j].max() > 0 else None
            for j in range(n)
        ]
    with np.errstate(over="ignore"):
        tv_per_s = tv / duration
    finite_figures("u", u, tv_per_s, jump, [x for x in frac if x is not None])
    return Chattering(
        tv=tv.tolist(),
        tv_per_s=tv_per_s.tolist(),
        hf_power_fraction=frac,
        dominant_hf_hz=dominant,
        max_step_jump=jump.tolist(),
        cutoff_hz=cutoff_hz,
        duration_s=duration,
    )
