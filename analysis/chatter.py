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

Samples missing are said, never passed over (DESIGN §7). A run that kept every N-th sample
(``save_every`` N > 1): TV over the kept samples is a lower bound of the control's (the
triangle inequality), a step between kept samples spans N of the control's and is no
single step (not measured), and the spectrum is not measured (power above the kept
samples' Nyquist frequency folds onto lower ones: a control switching at every step
keeps none of its chattering at an even N). A gap in ``t`` (a step above
:data:`~fivebar_smc.analysis.signals.GAP_FACTOR` median steps): TV, across it, is a lower
bound, and the largest step is of the recorded steps only (the jump across the gap is no
single step), a lower bound too.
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
    gap_steps,
    gap_text,
    get_time_and,
    median,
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
#: A dominant oscillation's amplitude is at least this share of the largest ``|u|`` in the
#: window: below it, a peak is float64 round-off, not an oscillation. Round-off of a sampled
#: tone that is exact on the spectrum's bins (no leakage) leaves peaks up to ~70 eps (1.5e-14)
#: of ``max |u|`` over 40 000 samples, and ~7500 eps (1.7e-12) over 10^6 samples with times up
#: to 2000 s (``sin`` of a large argument); 1e-9 stands 600 times above that, and 60 times
#: below the finest step a 24-bit converter resolves (6e-8 of its range).
PEAK_MIN_RELATIVE = 1e-9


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
        None where the detrended signal has no power above round-off (a constant, or a
        ramp detrended linearly: 0 / 0), which ``spectrum_not_measured`` then names.
    dominant_hf_hz : list of float or None
        Frequency of the dominant oscillation at or above ``cutoff_hz`` (Hz,
        :func:`dominant_oscillation`); None where no peak stands :data:`PEAK_FACTOR`
        times above its local floor ("no dominant oscillation"), or with no spectrum.
    dominant_hf_amplitude : list of float or None
        Amplitude of that oscillation (units of ``u``: the ``A`` of ``A sin(2 pi f t)``).
    max_step_jump : list of float or None
        Largest single-step change ``max_k |u[k+1] - u[k]|`` (units of ``u``), over the
        recorded steps (a step across a gap in ``t`` left out); None where the samples kept
        are every N-th (``save_every`` N > 1): no step between them is a step of the control.
    cutoff_hz : float
        The cut-off frequency the high-frequency figures use (Hz).
    detrend : str
        What each Welch segment lost before its spectrum: ``"constant"`` (its mean) or
        ``"linear"`` (its least-squares line).
    duration_s : float
        Length of the analysed window, last sample time minus first (s).
    spectrum_not_measured : str or None
        Why the spectral figures are None (every N-th sample kept, too few samples, uneven
        steps, a cut-off at or above the Nyquist frequency), or which signals have no power
        to share (``u1: no power above round-off ...``: their ``hf_power_fraction`` is
        None); None when they are all measured.
    save_every : int
        How many of the run's steps each kept sample stands for (1: every sample kept).
    tv_lower_bound : str or None
        Why ``tv`` (and ``tv_per_s``) is only a lower bound of the control's total
        variation: every N-th sample kept, or a gap in ``t`` (where); None: over every
        sample.
    max_step_not_measured : str or None
        Why ``max_step_jump`` is None (every N-th sample kept); None when it is measured.
    max_step_lower_bound : str or None
        Why ``max_step_jump`` is only a lower bound of the control's largest step (the
        steps across gaps in ``t`` left out, where); None: over every step.
    """

    tv: list[float]
    tv_per_s: list[float]
    hf_power_fraction: list[float | None]
    dominant_hf_hz: list[float | None]
    dominant_hf_amplitude: list[float | None]
    max_step_jump: list[float | None]
    cutoff_hz: float
    detrend: str
    duration_s: float
    spectrum_not_measured: str | None = None
    save_every: int = 1
    tv_lower_bound: str | None = None
    max_step_not_measured: str | None = None
    max_step_lower_bound: str | None = None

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

    Raises
    ------
    SignalError
        A ``cutoff_hz`` that is not a finite number > 0 below the spectrum's last bin (its
        Nyquist frequency), or ``f`` and ``psd`` of other lengths.
    """
    f, psd = _checked_spectrum(f, psd, cutoff_hz)
    return power_share(psd[band_start(f, cutoff_hz) :].sum(axis=0), psd.sum(axis=0))


def _checked_spectrum(f, psd, cutoff_hz: float) -> tuple[np.ndarray, np.ndarray]:
    """``f`` (1-D) and ``psd`` (bins along its first axis) of one spectrum, and a cut-off
    strictly inside it; else :class:`SignalError` naming what is wrong."""
    f, psd = np.asarray(f, float), np.asarray(psd, float)
    if f.ndim != 1 or psd.ndim < 1 or len(psd) != len(f) or len(f) < 2:
        raise SignalError(
            f"f of shape {f.shape} and psd of shape {psd.shape}: allowed f (F,) with F >= 2 "
            "and psd (F, ...) of the same spectrum (power_spectrum's)", parameter="psd"
        )  # fmt: skip
    top = float(f[-1])
    number(cutoff_hz, "cutoff_hz", low=0.0, low_open=True, high=top, high_open=True,
           allowed=f"a finite number > 0 below the spectrum's last bin, {top:g} Hz")  # fmt: skip
    return f, psd


def power_share(high: np.ndarray, total: np.ndarray) -> np.ndarray:
    """``high / total`` elementwise, 0 where ``total`` is 0 (no power, none of it high): the
    fraction of :func:`high_frequency_fraction` from sums made elsewhere (the lanes' loop)."""
    return np.where(total > 0, high / np.where(total > 0, total, 1), 0.0)


def dominant_oscillation(
    f: np.ndarray,
    psd: np.ndarray,
    cutoff_hz: float,
    *,
    factor: float = PEAK_FACTOR,
    min_amplitude: float = 0.0,
) -> tuple[float, float] | None:
    """The strongest oscillation at or above ``cutoff_hz`` that stands out of its floor.

    The candidates are the local maxima of ``psd`` at bins with ``f > cutoff - df`` (the
    peak bin of any tone at or above the cut-off). The local floor of a peak at bin ``k``
    is the median of ``psd`` over the :data:`FLOOR_BINS` bins on each side beyond its main
    lobe (``k +- MAIN_LOBE_BINS``); a peak counts only at ``factor`` times its floor or
    more, and with an amplitude of at least ``min_amplitude`` (a spectrum of a tone that
    is exact on its bins is round-off elsewhere, and round-off has peaks that stand out of
    a floor of round-off). Of those, the one with the most power in its main lobe is the
    dominant one.

    Parameters
    ----------
    f : ndarray, shape (F,)
        Frequencies (Hz), evenly spaced from 0.
    psd : ndarray, shape (F,) or (F, 1)
        One column's one-sided power spectral density (units of u squared per Hz; a
        single column of :func:`power_spectrum`'s is taken as it is).
    cutoff_hz : float
        The cut-off (Hz).
    factor : float
        How far above its floor a peak must stand (default :data:`PEAK_FACTOR`).
    min_amplitude : float
        The smallest amplitude a dominant oscillation has (units of u; default 0: any):
        :func:`chattering` gives :data:`PEAK_MIN_RELATIVE` times the signal's largest
        ``|u|``, below which a peak is float64 round-off.

    Returns
    -------
    (float, float) or None
        ``(frequency, amplitude)``: the power-weighted mean frequency of the peak's main
        lobe (Hz), and ``sqrt(2 df sum(psd - floor))`` over it, the amplitude of the sine
        whose power ``A^2 / 2`` the lobe holds above the floor (units of u). None: no
        dominant oscillation.

    Raises
    ------
    SignalError
        As :func:`high_frequency_fraction`; or a ``psd`` of more than one column.
    """
    f, psd = _checked_spectrum(f, psd, cutoff_hz)
    if psd.ndim == 2 and psd.shape[1] == 1:
        psd = psd[:, 0]
    if psd.ndim != 1:
        raise SignalError(f"psd of shape {psd.shape}: allowed one column, (F,) or (F, 1) "
                          "(pass psd[:, j] for column j)", parameter="psd")  # fmt: skip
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
        floor = median(around) if len(around) else 0.0
        if psd[k] < factor * floor:
            continue
        sl = slice(max(k - lobe, 0), k + lobe + 1)
        power = float(np.clip(psd[sl] - floor, 0.0, None).sum()) * df
        if np.sqrt(2.0 * power) < min_amplitude:  # round-off, however far above its floor
            continue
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
    save_every: int | None = None,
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
    save_every : int, optional
        How many of the control's steps each sample stands for (1: every sample kept).
        Default: the result's (:func:`samples_kept_every`: its ``save_every``, else its
        provenance's ``integration.save_every``), 1 for arrays.

    Returns
    -------
    Chattering
        Unevenly spaced samples, or fewer than
        :data:`~fivebar_smc.analysis.signals.MIN_SPECTRUM_SAMPLES`, leave the spectral
        figures None with the reason in ``spectrum_not_measured``; the others are measured.
        Every N-th sample kept (``save_every`` N > 1): no spectrum and no largest step, and
        TV a lower bound; a gap in ``t``: TV and the largest step lower bounds (the
        module's docstring), each with its reason.

    Raises
    ------
    SignalError
        Neither a result nor ``t`` and ``u``; non-finite samples, time not strictly
        increasing, lengths that differ; a window that is reversed or holds no sample,
        or fewer than 2 samples in it; ``cutoff_hz`` not above 0 and below the Nyquist
        frequency; a ``detrend`` not in :data:`DETRENDS`.
    """
    if save_every is None:
        save_every = 1 if result is None else samples_kept_every(result)
    t, u = get_time_and(result, t, "u", u)
    return chattering_of(t, u, cutoff_hz, window, strict=True, detrend=detrend,
                         save_every=save_every)  # fmt: skip


def save_every_of(provenance) -> int:
    """The ``integration.save_every`` a run's provenance records; 1 where it records none.

    Parameters
    ----------
    provenance : dict or None
        A ``SimulationResult.provenance`` (or the one a saved file's metadata holds).

    Returns
    -------
    int
        How many of the run's steps each kept sample stands for (1: every one kept).

    Raises
    ------
    SignalError
        A recorded value that is not a whole number >= 1.
    """
    integration = provenance.get("integration") if isinstance(provenance, dict) else None
    every = integration.get("save_every", 1) if isinstance(integration, dict) else 1
    return _whole_save_every(every, "provenance integration.save_every")


def _whole_save_every(every, name: str) -> int:
    """``every`` as a whole number >= 1 (a bool is not one); else :class:`SignalError`."""
    ok = isinstance(every, int | np.integer) and not isinstance(every, bool) and every >= 1
    if not ok:
        raise SignalError(f"{name}={every!r}: allowed a whole number >= 1", parameter="save_every")
    return int(every)


def samples_kept_every(result) -> int:
    """How many of the control's steps each sample of ``result`` stands for.

    ``result.save_every`` where it has one (:class:`~fivebar_smc.analysis.saved.SavedSignals`,
    :func:`~fivebar_smc.analysis.summary.windowed`), else its provenance's
    ``integration.save_every`` (a ``SimulationResult``), else 1 (every sample kept).

    Raises
    ------
    SignalError
        A value that is not a whole number >= 1.
    """
    every = getattr(result, "save_every", None)
    if every is not None:
        return _whole_save_every(every, "save_every")
    return save_every_of(getattr(result, "provenance", None))


def chattering_of(
    t: np.ndarray,
    u: np.ndarray,
    cutoff_hz: float,
    window=None,
    *,
    strict: bool = True,
    detrend: str = DETREND,
    save_every: int = 1,
) -> Chattering:
    """:func:`chattering` of checked arrays (from :func:`~.signals.get_time_and`).

    ``strict`` False (:func:`~fivebar_smc.analysis.summary.summarize`'s default cut-off
    on a coarsely sampled run): a cut-off at or above the Nyquist frequency leaves the
    high-frequency figures None (not measured) instead of raising. ``save_every``: how
    many of the control's steps each sample stands for (see :func:`chattering`).
    """
    if detrend not in DETRENDS:
        raise SignalError(f"detrend={detrend!r}: allowed one of {', '.join(DETRENDS)}",
                          parameter="detrend")  # fmt: skip
    save_every = _whole_save_every(save_every, "save_every")
    t, u = select(t, u, window)
    where = "" if window is None else " in the window"
    need_samples(len(t), 2, "u", "chattering (total variation, step jumps)", where)
    if strict:
        cutoff_hz = check_cutoff(cutoff_hz, t)
    else:
        cutoff_hz = number(cutoff_hz, "cutoff_hz", low=0.0, low_open=True)
    duration = float(t[-1] - t[0])
    # TV keeps the jumps across gaps: |u(b) - u(a)| <= the TV over [a, b], so the sum stays a
    # lower bound of the control's TV, and the tightest one the samples give.
    tv = total_variation(u)
    steps = np.abs(np.diff(u, axis=0))
    gaps = gap_steps(t)
    kept, lower, jump_not, jump_lower = _missing(t, gaps, save_every)
    # A jump across a gap is the change over the gap, no single step: left out of the largest.
    recorded = np.delete(steps, gaps, axis=0)
    n = u.shape[1]
    jump = None if jump_not or not len(recorded) else recorded.max(axis=0)
    frac: list[float | None] = [None] * n
    dominant: list[tuple[float, float] | None] = [None] * n
    why = kept or no_spectrum_reason(t, cutoff_hz)
    if why is None:
        f, psd = _spectrum(t, u, detrend=detrend)
        frac = high_frequency_fraction(f, psd, cutoff_hz).tolist()
        # Round-off scales with the largest magnitude (an offset included), not the RMS.
        top = np.abs(u).max(axis=0)
        dominant = [dominant_oscillation(f, psd[:, j], cutoff_hz,
                                         min_amplitude=PEAK_MIN_RELATIVE * float(top[j]))
                    for j in range(n)]  # fmt: skip
        # A signal the detrending leaves no power above round-off (a constant; a ramp,
        # detrended linearly) has no share of it in any band: 0 / 0 is not measured.
        rms = np.sqrt(psd.sum(axis=0) * float(f[1] - f[0]))
        silent = [j for j in range(n) if not rms[j] > PEAK_MIN_RELATIVE * top[j]]
        for j in silent:
            frac[j] = None
        if silent:
            kind = "a constant or linear signal" if detrend == "linear" else "a constant signal"
            why = (f"{', '.join(f'u{j + 1}' for j in silent)}: no power above round-off once "
                   f"detrended ({detrend}: {kind}), so no share of it is high")  # fmt: skip
    with np.errstate(over="ignore"):
        tv_per_s = tv / duration
    finite_figures("u", u, tv_per_s, jump, [x for x in frac if x is not None])
    return Chattering(
        tv=tv.tolist(),
        tv_per_s=tv_per_s.tolist(),
        hf_power_fraction=frac,
        dominant_hf_hz=[None if d is None else d[0] for d in dominant],
        dominant_hf_amplitude=[None if d is None else d[1] for d in dominant],
        max_step_jump=[None] * n if jump is None else jump.tolist(),
        cutoff_hz=cutoff_hz,
        detrend=detrend,
        duration_s=duration,
        spectrum_not_measured=why,
        save_every=save_every,
        tv_lower_bound=lower,
        max_step_not_measured=jump_not,
        max_step_lower_bound=jump_lower,
    )


def _ordinal(n: int) -> str:
    """``10th``, ``2nd``, ``3rd``, ``21st``, ``12th`` …"""
    tail = "th" if 10 <= n % 100 <= 20 else {1: "st", 2: "nd", 3: "rd"}.get(n % 10, "th")
    return f"{n}{tail}"


def _missing(t: np.ndarray, gaps: np.ndarray, save_every: int):
    """The reasons samples missing give the step figures, in words: ``(spectrum, tv, max
    step not measured, max step lower bound)``, each None where it does not apply.

    Every N-th sample kept (``save_every`` N > 1): no spectrum (power above the kept
    samples' Nyquist frequency folds onto lower frequencies, untold), no largest step (a
    step between kept samples spans N of the control's), TV a lower bound. A gap in ``t``:
    TV and the largest step lower bounds, naming where the gaps are.
    """
    spectrum = jump_not = jump_lower = None
    reasons = []
    if save_every > 1:
        kept = f"every {_ordinal(save_every)} sample kept (save_every {save_every})"
        spectrum = (f"{kept}: the control's power above the kept samples' Nyquist frequency "
                    f"{nyquist_hz(t):g} Hz folds onto lower frequencies")  # fmt: skip
        jump_not = f"{kept}: a step between kept samples spans {save_every} steps of the control"
        reasons.append(f"over every {_ordinal(save_every)} sample only (save_every {save_every})")
    if len(gaps):
        one = len(gaps) == 1
        reasons.append(f"spans {'a gap' if one else f'{len(gaps)} gaps'} in t {gap_text(t, gaps)}")
        if jump_not is None:
            jump_lower = ("the largest recorded step; the jump across the gap left out" if one
                          else f"the largest recorded step; the jumps across the {len(gaps)} gaps left out")  # fmt: skip
    return spectrum, "; ".join(reasons) or None, jump_not, jump_lower


def no_spectrum_reason(t: np.ndarray, cutoff_hz: float) -> str | None:
    """Why the samples ``t`` (s, increasing) give no chattering spectrum at ``cutoff_hz``
    (Hz): too few of them, uneven, or a cut-off not below their Nyquist frequency; None if
    they give one."""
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
