"""Chattering of a control signal (DESIGN §7): total variation and spectrum.

* total variation ``TV(u) = sum_k |u[k+1] - u[k]|`` per joint, and per second;
* the one-sided power spectral density (Welch, Hann windows, each segment's mean or
  line removed), in numpy alone (no SciPy import: ``simulate`` computes these figures);
* the fraction of the control's power in the chattering band, the bins from a cut-off
  (default 50 Hz) less the window's main-lobe half-width on, so a tone at or above the
  cut-off counts whole, and the frequency and amplitude of the dominant oscillation there
  (a peak that stands :data:`PEAK_FACTOR` times above its local floor, else none);
* the largest single-step jump ``max_k |u[k+1] - u[k]|``, which separates a
  switching (discontinuous) control from a continuous one at the sampling step.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view

from .signals import (
    MIN_SPECTRUM_SAMPLES,
    SignalError,
    as_samples,
    as_time,
    below_nyquist,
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

#: Default cut-off of the chattering band (Hz): a tone at or above it counts as chattering.
CUTOFF_HZ = 50.0
#: Welch segment length (samples) of the spectra.
SEGMENT = 1024
#: What each Welch segment loses before its window by default: its mean (SciPy's default).
DETREND = "constant"
#: The detrending choices: each segment's mean, or its least-squares line.
DETRENDS = ("constant", "linear")
#: Half-width of the Hann window's main lobe (bins): a tone's power lies within it but for
#: its side lobes (under 0.05 %).
MAIN_LOBE_BINS = 2
#: A dominant oscillation's peak stands at least this many times above its local floor.
PEAK_FACTOR = 10.0
#: Bins on each side of a peak's main lobe whose median is its local floor.
FLOOR_BINS = 16


@dataclass(frozen=True)
class Chattering:
    """Per-joint chattering figures (lists have one entry per joint).

    Figures in units of ``u`` are N m for joint torques. None means "not measured":
    the data cannot give that figure (it is never a default that reads as a verdict), and
    ``spectrum_not_measured`` says why.

    Attributes
    ----------
    tv : list of float
        Total variation ``sum_k |u[k+1] - u[k]|`` over the window (units of ``u``).
    tv_per_s : list of float
        ``tv`` divided by ``duration_s`` (units of ``u`` per s).
    hf_power_fraction : list of float or None
        Share of the detrended signal's power in the chattering band (the bins from
        :func:`band_start` on: a tone at or above ``cutoff_hz`` counts whole), in [0, 1];
        0 for a constant signal (it has no power, none above the cut-off either).
    dominant_hf_hz : list of float or None
        Frequency of the dominant oscillation at or above ``cutoff_hz`` (Hz,
        :func:`dominant_oscillation`); None where no peak stands :data:`PEAK_FACTOR`
        times above its local floor ("no dominant oscillation"), or with no spectrum.
    dominant_hf_amplitude : list of float or None
        Amplitude of that oscillation (units of ``u``: the ``A`` of ``A sin(2 pi f t)``).
    max_step_jump : list of float
        Largest single-step change ``max_k |u[k+1] - u[k]|`` (units of ``u``).
    cutoff_hz : float
        The cut-off frequency the high-frequency figures use (Hz).
    detrend : str
        What each Welch segment lost before its spectrum: ``"constant"`` (its mean) or
        ``"linear"`` (its least-squares line).
    duration_s : float
        Length of the analysed window, last sample time minus first (s).
    spectrum_not_measured : str or None
        Why the spectral figures are None (too few samples, uneven steps, a cut-off at or
        above the Nyquist frequency); None when they are measured.
    """

    tv: list[float]
    tv_per_s: list[float]
    hf_power_fraction: list[float | None]
    dominant_hf_hz: list[float | None]
    dominant_hf_amplitude: list[float | None]
    max_step_jump: list[float]
    cutoff_hz: float
    detrend: str
    duration_s: float
    spectrum_not_measured: str | None = None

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
    t: np.ndarray, u: np.ndarray, segment: int = SEGMENT, *, detrend: str = DETREND
) -> tuple[np.ndarray, np.ndarray]:
    """One-sided PSD by Welch's method (:func:`welch`).

    Hann windows of ``segment`` samples, each detrended; the sampling rate is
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
    detrend : {"constant", "linear"}
        What each segment loses before its window: its mean (default) or its line.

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
    if detrend not in DETRENDS:
        raise SignalError(f"detrend={detrend!r}: allowed one of {', '.join(DETRENDS)}",
                          parameter="detrend")  # fmt: skip
    return _spectrum(t, u, segment, detrend)


def _spectrum(t: np.ndarray, u: np.ndarray, segment: int = SEGMENT, detrend: str = DETREND):
    whole = isinstance(segment, int | np.integer) and not isinstance(segment, bool)
    if not (whole and segment >= MIN_SPECTRUM_SAMPLES):
        raise SignalError(f"segment={segment!r}: allowed a whole number >= {MIN_SPECTRUM_SAMPLES}",
                          parameter="segment")  # fmt: skip
    need_samples(len(t), MIN_SPECTRUM_SAMPLES, "u", "a spectrum")
    check_uniform(t)
    fs = sampling_rate_hz(t)
    with np.errstate(over="ignore", invalid="ignore"):  # checked below
        f, psd = welch(u, fs, min(int(segment), len(t)), detrend)
    finite_figures("u", u, psd)
    return f, psd


def hann_window(segment: int) -> np.ndarray:
    """The periodic Hann window ``0.5 - 0.5 cos(2 pi k / segment)`` of :func:`welch`'s
    segments (SciPy's ``get_window("hann", segment)``), shape (segment,)."""
    return 0.5 - 0.5 * np.cos(2 * np.pi * np.arange(segment) / segment)


def _detrended(segments: np.ndarray, detrend: str) -> np.ndarray:
    """Each segment (last axis) less its mean, or less its least-squares line."""
    out = segments - segments.mean(axis=-1, keepdims=True)
    if detrend == "linear":
        c = np.arange(segments.shape[-1]) - 0.5 * (segments.shape[-1] - 1)
        out -= (out @ c / (c @ c))[..., None] * c
    return out


def welch(
    u: np.ndarray, fs: float, segment: int, detrend: str = DETREND
) -> tuple[np.ndarray, np.ndarray]:
    """Welch's one-sided PSD along the first axis, for any number of columns at once.

    SciPy's ``welch`` conventions (periodic Hann window, half-overlapping segments, each
    segment detrended, density scaling, mean of the segments) in numpy alone, as one FFT
    over every segment of every column: no SciPy import, and for a batch of runs several
    times faster than SciPy's segment-by-segment STFT.

    Parameters
    ----------
    u : ndarray, shape (N, ...)
        Samples along the first axis; any trailing shape (joints, runs ...).
    fs : float
        Sampling rate (Hz).
    segment : int
        Segment length in samples, at most ``N``.
    detrend : {"constant", "linear"}
        What each segment loses before its window: its mean (default, SciPy's) or its
        least-squares line.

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
    spectrum = np.fft.rfft(_detrended(segments, detrend) * window, axis=-1)
    psd = (spectrum.real**2 + spectrum.imag**2).mean(axis=-2) / (fs * (window**2).sum())
    psd[..., 1 : -1 if segment % 2 == 0 else None] *= 2  # one-sided: all but DC (and Nyquist)
    psd = np.moveaxis(psd, -1, 0)
    return np.fft.rfftfreq(segment, 1.0 / fs), psd


def band_start(f: np.ndarray, cutoff_hz: float) -> int:
    """The first bin of the chattering band: the first with ``f > cutoff - MAIN_LOBE_BINS df``.

    The edge sits the window's main-lobe half-width below the cut-off, so a tone at or above
    the cut-off has its whole main lobe in the band (all of its power but its side lobes
    below the edge, under 0.05 % with the Hann window) and a tone at or below
    ``cutoff - 2 MAIN_LOBE_BINS df`` has none of it (DESIGN §7).

    Parameters
    ----------
    f : ndarray, shape (F,)
        Frequencies (Hz) of the spectrum's bins, evenly spaced from 0 (``rfftfreq``).
    cutoff_hz : float
        The chattering cut-off (Hz).

    Returns
    -------
    int
        Index into ``f``; ``len(f)`` when the band holds no bin.
    """
    df = float(f[1] - f[0]) if len(f) > 1 else 0.0
    return int(np.searchsorted(f, cutoff_hz - MAIN_LOBE_BINS * df, "right"))


def high_frequency_fraction(f: np.ndarray, psd: np.ndarray, cutoff_hz: float) -> np.ndarray:
    """The share of power in the chattering band, per column: the one definition (DESIGN §7).

    Parameters
    ----------
    f : ndarray, shape (F,)
        Frequencies (Hz) of the spectrum's bins.
    psd : ndarray, shape (F, ...)
        Power spectral density along the first axis (any trailing shape: joints, runs).
    cutoff_hz : float
        The cut-off (Hz): the band is the bins from :func:`band_start` on, so a tone at or
        above it counts whole.

    Returns
    -------
    ndarray, shape (...)
        ``sum(psd[band]) / sum(psd)``; 0 where the total is 0 (a constant control).
    """
    return power_share(psd[band_start(f, cutoff_hz) :].sum(axis=0), psd.sum(axis=0))


def power_share(high: np.ndarray, total: np.ndarray) -> np.ndarray:
    """``high / total`` elementwise, 0 where ``total`` is 0 (no power, none of it high): the
    fraction of :func:`high_frequency_fraction` from sums made elsewhere (the lanes' loop)."""
    return np.where(total > 0, high / np.where(total > 0, total, 1), 0.0)


def dominant_oscillation(
    f: np.ndarray, psd: np.ndarray, cutoff_hz: float, *, factor: float = PEAK_FACTOR
) -> tuple[float, float] | None:
    """The strongest oscillation at or above ``cutoff_hz`` that stands out of its floor.

    The candidates are the local maxima of ``psd`` at bins with ``f > cutoff - df`` (the
    peak bin of any tone at or above the cut-off). The local floor of a peak at bin ``k``
    is the median of ``psd`` over the :data:`FLOOR_BINS` bins on each side beyond its main
    lobe (``k +- MAIN_LOBE_BINS``); a peak counts only at ``factor`` times its floor or
    more. Of those, the one with the most power in its main lobe is the dominant one.

    Parameters
    ----------
    f : ndarray, shape (F,)
        Frequencies (Hz), evenly spaced from 0.
    psd : ndarray, shape (F,)
        One column's one-sided power spectral density (units of u squared per Hz).
    cutoff_hz : float
        The cut-off (Hz).
    factor : float
        How far above its floor a peak must stand (default :data:`PEAK_FACTOR`).

    Returns
    -------
    (float, float) or None
        ``(frequency, amplitude)``: the power-weighted mean frequency of the peak's main
        lobe (Hz), and ``sqrt(2 df sum(psd - floor))`` over it, the amplitude of the sine
        whose power ``A^2 / 2`` the lobe holds above the floor (units of u). None: no
        dominant oscillation.
    """
    if len(f) < 3:
        return None
    df = float(f[1] - f[0])
    lobe = MAIN_LOBE_BINS
    left = np.r_[-np.inf, psd[:-1]]
    right = np.r_[psd[1:], -np.inf]
    peaks = np.flatnonzero((psd >= left) & (psd > right) & (f > cutoff_hz - df) & (psd > 0))
    best = None
    for k in peaks.tolist():
        around = np.r_[psd[max(k - lobe - FLOOR_BINS, 0) : max(k - lobe, 0)],
                       psd[k + lobe + 1 : k + lobe + 1 + FLOOR_BINS]]  # fmt: skip
        floor = float(np.median(around)) if len(around) else 0.0
        if psd[k] < factor * floor:
            continue
        sl = slice(max(k - lobe, 0), k + lobe + 1)
        power = float(np.clip(psd[sl] - floor, 0.0, None).sum()) * df
        if best is None or power > best[0]:
            centre = float((f[sl] * psd[sl]).sum() / psd[sl].sum())
            best = (power, centre)
    if best is None:
        return None
    return best[1], float(np.sqrt(2.0 * best[0]))


def chattering(
    result=None,
    *,
    t: np.ndarray | None = None,
    u: np.ndarray | None = None,
    cutoff_hz: float = CUTOFF_HZ,
    window: tuple[float, float | None] | None = None,
    detrend: str = DETREND,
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
        Frequency from which power counts as high-frequency (Hz; default 50).
    window : tuple of (float, float or None), optional
        ``(start, end)`` in s, samples with ``start <= t < end``; ``end`` None runs
        to the last sample. Default: every sample.
    detrend : {"constant", "linear"}
        What each Welch segment loses before its spectrum (default its mean, see DESIGN §7
        for what that does to the fraction).

    Returns
    -------
    Chattering
        Unevenly spaced samples, or fewer than
        :data:`~fivebar_smc.analysis.signals.MIN_SPECTRUM_SAMPLES`, leave the spectral
        figures None with the reason in ``spectrum_not_measured``; the others are measured.

    Raises
    ------
    SignalError
        Neither a result nor ``t`` and ``u``; non-finite samples, time not strictly
        increasing, lengths that differ; a window that is reversed or holds no sample,
        or fewer than 2 samples in it; ``cutoff_hz`` not above 0 and below the Nyquist
        frequency; a ``detrend`` not in :data:`DETRENDS`.
    """
    t, u = get_time_and(result, t, "u", u)
    return chattering_of(t, u, cutoff_hz, window, strict=True, detrend=detrend)


def chattering_of(
    t: np.ndarray,
    u: np.ndarray,
    cutoff_hz: float,
    window=None,
    *,
    strict: bool = True,
    detrend: str = DETREND,
) -> Chattering:
    """:func:`chattering` of checked arrays (from :func:`~.signals.get_time_and`).

    ``strict`` False (:func:`~fivebar_smc.analysis.summary.summarize`'s default cut-off
    on a coarsely sampled run): a cut-off at or above the Nyquist frequency leaves the
    high-frequency figures None (not measured) instead of raising.
    """
    if detrend not in DETRENDS:
        raise SignalError(f"detrend={detrend!r}: allowed one of {', '.join(DETRENDS)}",
                          parameter="detrend")  # fmt: skip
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
    dominant: list[tuple[float, float] | None] = [None] * n
    why = _no_spectrum(t, cutoff_hz)
    if why is None:
        f, psd = _spectrum(t, u, detrend=detrend)
        frac = high_frequency_fraction(f, psd, cutoff_hz).tolist()
        dominant = [dominant_oscillation(f, psd[:, j], cutoff_hz) for j in range(n)]
    with np.errstate(over="ignore"):
        tv_per_s = tv / duration
    finite_figures("u", u, tv_per_s, jump, [x for x in frac if x is not None])
    return Chattering(
        tv=tv.tolist(),
        tv_per_s=tv_per_s.tolist(),
        hf_power_fraction=frac,
        dominant_hf_hz=[None if d is None else d[0] for d in dominant],
        dominant_hf_amplitude=[None if d is None else d[1] for d in dominant],
        max_step_jump=jump.tolist(),
        cutoff_hz=cutoff_hz,
        detrend=detrend,
        duration_s=duration,
        spectrum_not_measured=why,
    )


def _no_spectrum(t: np.ndarray, cutoff_hz: float) -> str | None:
    """Why the samples ``t`` give no chattering spectrum at ``cutoff_hz``; None if they do."""
    if len(t) < MIN_SPECTRUM_SAMPLES:
        return f"{len(t)} samples; a spectrum needs at least {MIN_SPECTRUM_SAMPLES}"
    try:
        check_uniform(t)
    except SignalError as exc:
        return str(exc)
    if not below_nyquist(cutoff_hz, t):
        return (f"the cut-off {cutoff_hz:g} Hz is not below the data's Nyquist frequency "
                f"{nyquist_hz(t):g} Hz")  # fmt: skip
    return None
