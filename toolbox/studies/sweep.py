"""Monte-Carlo sweeps over uncertain plants (``fivebar-smc sweep``).

A scenario's ``uncertainty`` holds ranges ``(name, low, high)``, sampled
uniformly with a seed: any parameter of the mechanism that fixes neither its kinematics
nor gravity (the five-bar's ``m11``, ``Iz12``, ``r21`` …; a description's own names,
:func:`sweep_ranges`), ``coulomb_Nm``, ``viscous_Nms``, ``disturbance_Nm`` (every joint)
and ``onset_s``. In TOML::

    [uncertainty]
    m11 = [0.7, 0.9]
    coulomb_Nm = [0.0, 0.3]

``NAME = 0.1`` is +-10 % about the nominal value (the scenario's, or the description's
default). Without ranges, :func:`sweep_ranges` gives the defaults.
The controllers' model is built from each sampled plant (r_hat = 0.9 r of the sample's
centres of mass, the sample's masses and inertias), as ``run_experiment`` builds it from any
scenario: a sweep varies plant and model together, not the plant under a fixed model.

Samples run in chunks through one compiled rollout mapped over threads; each
chunk is reduced to one row of figures per sample (DESIGN §7 metrics) and its
signals are dropped, so memory stays bounded. Each sample's ``steady`` and ``disturbed``
windows are its own scenario's (:func:`scenario_windows`: steady [1, onset) s, disturbed
[onset, end] with the sample's own onset, as ``simulate`` measures that scenario). With a
Dask scheduler address the chunks run on the cluster's workers instead (same figures).
"""

from __future__ import annotations

import math
import numbers
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import partial

import numpy as np

from fivebar_smc.analysis.chatter import (
    CUTOFF_HZ,
    SEGMENT,
    band_start,
    chattering_of,
    hann_window,
    high_frequency_fraction,
    no_spectrum_reason,
    power_share,
    welch,
)
from fivebar_smc.analysis.intervals import (
    MIN_BOOTSTRAP_SAMPLES,
    describe,
    mean_interval,
    samples_for_width,
)
from fivebar_smc.analysis.signals import (
    MIN_SPECTRUM_SAMPLES,
    below_nyquist,
    get_time_and,
    sampling_rate_hz,
    window_mask,
)
from fivebar_smc.analysis.tracking import tracking_errors, tracking_windows

from ..codegen.lanes import LaneReduction, LaneRollout, batch_arithmetic
from ..codegen.rollout import sample_times
from ..controllers import as_controller
from ..controllers.base import for_joints
from ..dynamics.model import SINGULARITY_TOLERANCE
from ..errors import InputError
from ..sim.backend import build_batch_rollout
from ..sim.experiment import (
    batch_inputs,
    run_provenance,
    scenario_loop,
)
from ..sim.integration import Integration
from ..sim.prepared_run import check_fits, first_divergence
from ..sim.run_setup import RunSetup, check_path, run_identity, run_setup
from ..sim.scenario import (
    ENVIRONMENT_RANGES,
    RELATIVE_UNCERTAINTY,
    Disturbance,
    Scenario,
    as_scenario,
    check_uncertainty,
)
from ..storage.memo import memo
from ..storage.records import checked_seed, shown
from .chunks import arithmetic_taken, chunk_runner, take_arithmetic

#: The signals a sweep keeps from each rollout (the rest of the loop is not stored).
SWEEP_SIGNALS = ("u", "s", "P", "margin")
METRICS = ("steady_max_joint_error_rad", "disturbed_max_joint_error_rad", "steady_max_ee_error_m",
           "disturbed_max_ee_error_m", "tv_per_s", "hf_power_fraction")  # fmt: skip
#: Each metric's unit, for a reader of a figure (the names carry only some of them).
METRIC_UNITS = {"steady_max_joint_error_rad": "rad", "disturbed_max_joint_error_rad": "rad",
                "steady_max_ee_error_m": "m", "disturbed_max_ee_error_m": "m",
                "tv_per_s": "N m/s", "hf_power_fraction": "a fraction of the power"}  # fmt: skip


def sweep_ranges(base: Scenario, setup: RunSetup) -> tuple[tuple[str, float, float], ...]:
    """The ranges a sweep of ``base`` draws from: its ``uncertainty``, checked against its
    mechanism, or by default +-10 % on every parameter of the mechanism that does not fix
    its kinematics or gravity, about the scenario's value (Table 1's masses, inertias and
    centres of mass for the five-bar), and the friction and disturbance spans
    (:data:`~fivebar_smc.toolbox.sim.scenario.ENVIRONMENT_RANGES`).

    Raises
    ------
    InputError
        A range that names a length, gravity or no parameter of the mechanism.
    """
    m = setup.mechanism
    if base.uncertainty is not None:
        return check_uncertainty(base.uncertainty, m)
    own = m.uncertain_names
    values = dict(zip(m.parameter_names, map(float, setup.p_true), strict=True))
    r = RELATIVE_UNCERTAINTY
    spans = ((n, values[n] * (1 - r), values[n] * (1 + r)) for n in own if values[n] != 0)
    default = [(n, min(a, b), max(a, b)) for n, a, b in spans]
    return check_uncertainty((*default, *ENVIRONMENT_RANGES), m)


def sample_count(n: object) -> int:
    """``n`` as a count of samples: a whole number >= 1 (NumPy's integers too); else
    :class:`InputError` naming it."""
    if isinstance(n, bool) or not isinstance(n, numbers.Integral) or n < 1:
        raise InputError(f"samples={shown(n)}: needs a whole number >= 1")
    return int(n)


#: Bytes a sweep holds per sample, about: its drawn scenario (2.1 KB kept, 2.9 KB at the
#: peak of drawing, measured on `nominal`'s 5,000) and its row of metrics.
BYTES_PER_SAMPLE = 4096


def sample_scenarios(
    base: Scenario, n: int, seed: int
) -> tuple[list[Scenario], np.ndarray, list[str]]:
    """``n`` scenarios drawn from ``base.uncertainty`` (or the default ranges).

    Returns
    -------
    scenarios : list of Scenario
    values : ndarray, shape (n, k)
        The sampled values, one column per range.
    names : list of str

    Raises
    ------
    InputError
        ``n`` is not a whole number >= 1; a range's end is refused (:func:`_check_range_ends`);
        a drawn sample's parameters are refused by the mechanism (its links, its frame),
        named by its index and values, before any run.
    """
    n = sample_count(n)
    check_fits(n * BYTES_PER_SAMPLE, f"samples={shown(n)}",
               "sweep fewer samples (a sweep holds every drawn scenario and its row)")  # fmt: skip
    setup = run_setup(base)
    ranges = sweep_ranges(base, setup)
    if base.uncertainty:  # the user's ranges: one that cannot act is refused
        _check_ranges_act(base, ranges)
    else:  # the defaults: only what has an effect is drawn
        ranges = _acting_defaults(base, ranges)
    own = set(setup.mechanism.parameter_names)
    _check_range_ends(base, setup, ranges, own)
    rng = np.random.default_rng(seed)
    values = np.column_stack([rng.uniform(lo, hi, n) for _, lo, hi in ranges])
    names = [r[0] for r in ranges]
    out = [_drawn(base, setup, own, dict(zip(names, values[k], strict=True)), f"{base.name}#{k}")
           for k in range(n)]  # fmt: skip
    if own & set(names):
        _check_draws(base, setup, out, values, names, seed)
    return out, values, names


_FRICTION_RANGES = ("coulomb_Nm", "viscous_Nms")


def _check_ranges_act(base: Scenario, ranges) -> None:
    """Refuse a user's range that cannot act (what :func:`_acting_defaults` leaves out of the
    defaults): friction on a frictionless scenario, an onset drawn for a torque of 0, onsets
    all at or after the horizon, or a torque drawn for a disturbance that starts at or after
    it. Its samples would all run the same plant and read as a spread of zero.

    Raises
    ------
    InputError
        Naming the range and why it has no effect.
    """
    drawn = {name: (lo, hi) for name, lo, hi in ranges}
    friction = [n for n in drawn if n in _FRICTION_RANGES]
    if friction and base.friction.model == "none":
        raise InputError(
            f"uncertainty.{friction[0]}: has no effect with friction.model='none' in "
            f"{base.name!r}; set [friction] model = 'sign' or 'tanh'"
        )
    d, horizon = base.disturbance, base.duration_s
    if "onset_s" in drawn:
        lo, hi = drawn["onset_s"]
        if "disturbance_Nm" not in drawn and not any(d.torque_Nm):
            raise InputError(f"uncertainty.onset_s: has no effect: the disturbance's torque is 0 "
                             f"in {base.name!r} and disturbance_Nm is not drawn")  # fmt: skip
        if lo >= horizon:
            raise InputError(f"uncertainty.onset_s=[{lo:g}, {hi:g}]: has no "
                             f"effect: every onset is at or after the {horizon:g} s horizon")  # fmt: skip
    elif "disturbance_Nm" in drawn and d.onset_s >= horizon:
        raise InputError(f"uncertainty.disturbance_Nm: has no effect: the disturbance starts at "
                         f"onset_s = {d.onset_s:g} s in {base.name!r}, at or after its "
                         f"{horizon:g} s horizon")  # fmt: skip


def _acting_defaults(base: Scenario, ranges) -> tuple:
    """The default ``ranges`` less what cannot act on ``base``: no friction on a frictionless
    scenario, no disturbance where every default onset is at or after the horizon."""
    if base.friction.model == "none":
        ranges = tuple(r for r in ranges if r[0] not in _FRICTION_RANGES)
    onset = next((r for r in ranges if r[0] == "onset_s"), None)
    if onset is not None and onset[1] >= base.duration_s:
        ranges = tuple(r for r in ranges if r[0] not in ("disturbance_Nm", "onset_s"))
    return tuple(ranges)


def _check_draws(base: Scenario, setup: RunSetup, drawn: list[Scenario], values: np.ndarray,
                 names: list[str], seed: int) -> None:  # fmt: skip
    """Refuse, before any run, a sample whose drawn parameters the mechanism refuses (a link
    value or a base that is not allowed between the ranges' ends, which are allowed): named
    as the user knows it, by its index and values, not by the sample scenario's name."""
    m = setup.mechanism
    at_base = {**m.record.defaults, **dict(base.parameters)}
    ps = np.tile(list(at_base.values()), (len(drawn), 1))
    for j, name in enumerate(names):  # the drawn columns, as _drawn sets them
        if name in at_base:
            ps[:, list(at_base).index(name)] = values[:, j]
    k = m.record.first_refused(ps)
    if k is not None:
        try:  # the message of the one refused
            m.values(dict(drawn[k].parameters))
        except InputError as exc:
            what = ", ".join(f"{p} = {v:.6g}" for p, v in zip(names, values[k], strict=True))
            raise InputError(f"uncertainty of {base.name!r}: sample {k} of {len(drawn)} (seed "
                             f"{seed}) draws {what}, which is refused: {exc}; the ranges pass "
                             "through values the mechanism refuses, though their ends are "
                             "allowed: narrow them") from None  # fmt: skip


def _drawn(base: Scenario, setup: RunSetup, own: set, v: dict, name: str) -> Scenario:
    """``base`` with the drawn values ``v`` (by range name): the mechanism's parameters of
    ``own``, the friction's, the disturbance's size (every joint's) and onset."""
    friction = replace(
        base.friction, **{f: float(v[f]) for f in ("coulomb_Nm", "viscous_Nms") if f in v}
    )
    d = v.get("disturbance_Nm")
    disturbance = Disturbance(
        torque_Nm=(float(d),) * setup.n if d is not None else base.disturbance.torque_Nm,
        onset_s=float(v.get("onset_s", base.disturbance.onset_s)),
    )
    drawn = {p: float(x) for p, x in v.items() if p in own}
    return replace(base.with_parameters(**drawn), name=name, friction=friction,
                   disturbance=disturbance)  # fmt: skip


def _check_range_ends(base: Scenario, setup: RunSetup, ranges, own: set) -> None:
    """Refuse, before anything is drawn, a range whose end the scenario refuses (a friction
    coefficient or an onset below 0), or the mechanism's links do (a mass that is not > 0, a
    centre of mass off its link), the others at ``base``'s values: a sweep would otherwise
    fail at the first sample drawn there, or pass where none happened to be.

    Raises
    ------
    InputError
        Naming the range, the end and what is allowed.
    """
    for name, lo, hi in ranges:
        for end in (lo, hi):
            try:
                sc = _drawn(base, setup, own, {name: end}, f"{base.name}: {name} = {end:g}")
                if name in own:
                    setup.mechanism.values(dict(sc.parameters))
            except InputError as exc:
                raise InputError(f"uncertainty.{name}=[{lo:g}, {hi:g}]: its end {name} = "
                                 f"{end:g} is refused: {exc}") from None  # fmt: skip


_LEAN = memo("sweep rollouts", 32)


def _lean_rollout(controller, sc: Scenario, functions: dict):
    """The compiled rollout that keeps only :data:`SWEEP_SIGNALS`, with its sampled path (one
    per arithmetic a batch would take: ``FIVEBAR_SMC_LANES`` may change within a process)."""

    key = (run_identity(sc).batch(controller), batch_arithmetic())
    if key not in _LEAN:
        loop = scenario_loop(controller, sc, functions, SWEEP_SIGNALS)
        setup = run_setup(sc, functions)
        check_path(setup, loop.trajectory, sc.duration_s, sc.dt_s)
        roll = build_batch_rollout(
            loop, sc.loop_steps, integration=Integration(dt=sc.dt_s), names=SWEEP_SIGNALS
        )
        _LEAN[key] = (loop, roll, loop.inputs(sc.loop_steps, sc.dt_s))
    return _LEAN[key]


def scenario_windows(sc: Scenario) -> dict[str, tuple[float, float | None]]:
    """The tracking windows of ``sc``'s runs, as ``simulate`` measures them (DESIGN §7):
    :func:`~fivebar_smc.analysis.tracking.tracking_windows` of its disturbance's
    ``metrics_onset_s``.

    Parameters
    ----------
    sc : Scenario
        One sample of a sweep (or any scenario).

    Returns
    -------
    dict of str -> (float, float or None)
        name -> ``[start, end)`` in s: transient [0, 1), steady [1, onset), disturbed
        [onset, end] (None: to the last sample); without a disturbance (a step of zero
        torque) steady [1, end] and no disturbed window.
    """
    return tracking_windows(sc.disturbance.metrics_onset_s)


def sweep_spans(sc: Scenario, t: np.ndarray) -> np.ndarray:
    """Where the ``steady`` and ``disturbed`` windows of ``sc`` (:func:`scenario_windows`)
    lie in its kept samples: what the lanes' reduction measures the run over
    (:class:`~fivebar_smc.toolbox.codegen.lanes.LaneReduction`).

    Parameters
    ----------
    sc : Scenario
        One sample of a sweep.
    t : ndarray, shape (kept,)
        The kept sample times (s), increasing.

    Returns
    -------
    ndarray of int64, shape (2, 2)
        ``[start, stop)`` sample indices of ``steady``, then of ``disturbed``: the samples
        with ``start_s <= t < end_s``, the mask
        :func:`~fivebar_smc.analysis.tracking.tracking_errors` takes; ``(0, 0)`` for a
        window the scenario does not have.
    """
    windows = scenario_windows(sc)
    out = np.zeros((2, 2), dtype=np.int64)
    for k, name in enumerate(("steady", "disturbed")):
        # The mask itself, whose samples of the increasing t are contiguous: [first, last + 1).
        inside = np.flatnonzero(window_mask(t, windows[name])) if name in windows else ()
        if len(inside):
            out[k] = (inside[0], inside[-1] + 1)
    return out


def _figures(xs: np.ndarray, ys: np.ndarray, loop, ref: dict, t: np.ndarray, windows: dict) -> dict:
    """One sample's DESIGN §7 figures from its rollout (the signals are dropped after this),
    the tracking errors over the sample's own ``windows`` (:func:`scenario_windows`); a
    window the sample does not have (``disturbed`` without a disturbance) gives NaN."""

    sig = loop.split(ys, SWEEP_SIGNALS)
    first = first_divergence(xs, sig, SINGULARITY_TOLERANCE)
    end = len(t) if first is None else first
    e = xs[:2, :end].T - ref["theta_d"][:end]
    w = (
        tracking_errors(t=t[:end], e=e, ee_error=sig["P"][:end] - ref["P_d"][:end],
                        windows=windows)
        if end > 1
        else None
    )  # fmt: skip
    tv, frac = _chattering_figures(t[:end], sig["u"][:end]) if end > 16 else (math.nan, math.nan)

    def worst(window: str, key: str) -> float:
        if w is None or window not in w:
            return float("nan")
        v = np.asarray(
            w[window].max_joint_error_rad if key == "joint" else [w[window].max_ee_error_m], float
        )
        return float(np.nanmax(v)) if np.isfinite(v).any() else float("nan")

    return {
        "diverged_at_s": None if end == len(t) else float(t[end]),
        "steady_max_joint_error_rad": worst("steady", "joint"), "disturbed_max_joint_error_rad": worst("disturbed", "joint"),
        "steady_max_ee_error_m": worst("steady", "ee"), "disturbed_max_ee_error_m": worst("disturbed", "ee"),
        "tv_per_s": tv, "hf_power_fraction": frac,
    }  # fmt: skip


def _chattering_figures(t: np.ndarray, u: np.ndarray) -> tuple[float, float]:
    """TV(u)/s, the joints' mean, and the largest share of power above the cut-off of the
    controls ``u`` ``(samples, joints)`` at ``t`` (a run's valid part): the share NaN where
    those samples give no spectrum at it (too few, or a control rate whose Nyquist frequency
    is not above it), as :func:`~fivebar_smc.analysis.chatter.chattering` leaves it None
    there rather than raise when not strict."""
    ch = chattering_of(*get_time_and(None, t, "u", u), CUTOFF_HZ, strict=False)
    shares = ch.hf_power_fraction  # every joint's, or None for every one (the samples decide)
    return float(np.mean(ch.tv_per_s)), math.nan if None in shares else float(max(shares))


def _rows_of(loop, ny: int) -> dict[str, slice]:
    """Where each of :data:`SWEEP_SIGNALS` sits in the ``ny`` stacked output rows (read off
    the loop's own split of the row numbers)."""
    split = loop.split(np.arange(ny)[:, None], SWEEP_SIGNALS)
    return {name: slice(int(r[0, 0]), int(r[0, -1]) + 1) for name, r in split.items()}


def sweep_reduction(loop, ny: int, ref: dict, t: np.ndarray) -> LaneReduction:
    """What the lanes reduce a sweep's run to in their loop: the validity that
    :func:`_figures` checks, the errors of the ``steady`` and ``disturbed`` windows and the
    controls' total variation; and, where a whole run's spectrum is measured in segments of
    a power of two (10 s at 1 ms: 1024), its Welch power above the chattering cut-off and
    in all. The windows are not in it: each run brings its own (:func:`sweep_spans`)."""
    rows = _rows_of(loop, ny)
    segment = min(SEGMENT, len(t))
    spectra = (len(t) >= MIN_SPECTRUM_SAMPLES and below_nyquist(CUTOFF_HZ, t)
               and not segment & (segment - 1))  # fmt: skip
    f = np.fft.rfftfreq(segment, 1.0 / sampling_rate_hz(t)) if spectra else None
    return LaneReduction(
        joints=loop.n, u_row=rows["u"].start, p_row=rows["P"].start,
        p_size=rows["P"].stop - rows["P"].start, margin_row=rows["margin"].start,
        tolerance=SINGULARITY_TOLERANCE, theta_d=ref["theta_d"], p_d=ref["P_d"],
        window=hann_window(segment) if spectra else None,
        first_high=band_start(f, CUTOFF_HZ) if spectra else 0,
    )  # fmt: skip


def _reduced_figures(acc: np.ndarray, u: np.ndarray, t: np.ndarray) -> list[dict]:
    """:func:`_figures` of a lane group from what its loop reduced (:class:`LaneReduction`):
    ``acc`` ``(runs, 5 + n)``, or ``(runs, 5 + 3 n)`` with the spectra, and the controls
    ``u`` ``(runs, n, kept)``. A run that stayed valid throughout takes its share of
    high-frequency power from the spectra (else one Welch call for the group's whole runs);
    a diverged run's figures of its valid part come from
    :func:`_chattering_figures`, as in :func:`_figures`."""
    kept, n = len(t), u.shape[1]
    ends = acc[:, 0].astype(int)
    whole = np.flatnonzero(ends == kept)
    hf = np.full(len(acc), np.nan)  # the share above the cut-off of the runs valid throughout
    if acc.shape[1] == 5 + 3 * n:  # the loop's spectra: power from the cut-off on, in all
        high, total = acc[whole, 5 + n : 5 + 2 * n], acc[whole, 5 + 2 * n :]
        hf[whole] = power_share(high, total).max(axis=1)
    elif len(whole) and kept > 16:
        U = u.transpose(2, 1, 0)  # a view in the lanes' own layout, (kept, n, runs)
        spectra = _hf_fraction(t, U if len(whole) == len(u) else U[:, :, whole])
        if spectra is not None:
            hf[whole] = spectra.max(axis=0)
    out = []
    for k, end in enumerate(ends.tolist()):
        # -1: no valid sample in the window (a run that diverged before it)
        e = [float(v) if v >= 0 else float("nan") for v in acc[k, 1:5:2]]
        ee = [float(np.sqrt(v)) if v >= 0 else float("nan") for v in acc[k, 2:5:2]]
        row = {"diverged_at_s": None if end == kept else float(t[end]),
               "steady_max_joint_error_rad": e[0], "disturbed_max_joint_error_rad": e[1],
               "steady_max_ee_error_m": ee[0], "disturbed_max_ee_error_m": ee[1]}  # fmt: skip
        tv = frac = float("nan")
        if end > 16 and end == kept:
            tv, frac = float(np.mean(acc[k, 5 : 5 + n] / (t[-1] - t[0]))), float(hf[k])
        elif end > 16:
            tv, frac = _chattering_figures(t[:end], u[k, :, :end].T)
        out.append({**row, "tv_per_s": tv, "hf_power_fraction": frac})
    return out


def _hf_fraction(t: np.ndarray, u: np.ndarray) -> np.ndarray | None:
    """Share of each control's power above the chattering cut-off, ``(joints, runs)`` of
    ``u`` ``(samples, joints, runs)``, by one Welch call over every run and joint (as
    :func:`~fivebar_smc.analysis.chatter.chattering` computes it per run); None where the
    run is too short or too coarse for it."""
    if len(t) < MIN_SPECTRUM_SAMPLES or not below_nyquist(CUTOFF_HZ, t):
        return None
    f, psd = welch(u, sampling_rate_hz(t), min(SEGMENT, len(t)))
    return high_frequency_fraction(f, psd, CUTOFF_HZ)


def sweep_chunk(controller, scenarios: list[Scenario], threads: int | None = None) -> list[dict]:
    """One row of figures per scenario (a top-level function, so Dask workers can run it),
    with its ``scenario``'s name and the ``arithmetic`` that rounded it (the rollout's:
    ``"scalar"`` or the lanes').

    Each worker thread prepares a lane group's inputs, runs it and reduces it to figures,
    so one thread's Python and NumPy work overlaps another's rollout and no chunk's signals
    pile up. The first scenario's inputs are prepared here first: a start that cannot be
    reached is refused before any rollout. Each row's tracking windows are its scenario's
    own (:func:`scenario_windows`), on either path (the lanes' or the scalar rollout's).
    """

    first = scenarios[0]
    functions = run_setup(first).functions  # the mechanism's, shared by the chunk
    loop, roll, inputs = _lean_rollout(controller, first, functions)

    def prepare(group: list[Scenario]) -> list[tuple]:
        x0s, ps = batch_inputs(controller, group, functions, loop)
        return [(x0s[:, k], ps[:, k], *inputs.args) for k in range(len(group))]

    prepare(scenarios[:1])
    t = inputs.times
    if isinstance(roll, LaneRollout):  # the loop reduces each lane group to its figures

        def prepare_reduced(group: list[Scenario]) -> list[tuple]:
            # Each run with its own windows: the lanes of one group may differ in their onset.
            runs = prepare(group)
            return [(*r, sweep_spans(sc, t)) for r, sc in zip(runs, group, strict=True)]

        reduction = sweep_reduction(loop, roll.ny, inputs.desired, t)
        rows = roll.batch(scenarios, threads, reduction=reduction, prepare=prepare_reduced,
                          reduce_group=lambda acc, u: _reduced_figures(acc, u, t))  # fmt: skip
    else:
        # Each run reduced over its own windows, as it finishes (its signals dropped).
        reducers = [partial(_reduced_run, loop=loop, ref=inputs.desired, t=t,
                            windows=scenario_windows(sc)) for sc in scenarios]  # fmt: skip
        rows = roll.batch(prepare(scenarios), threads, reduce=reducers)
    return [{"scenario": sc.name, "arithmetic": roll.arithmetic, **row}
            for sc, row in zip(scenarios, rows, strict=True)]  # fmt: skip


def _reduced_run(out: tuple, *, loop, ref: dict, t: np.ndarray, windows: dict) -> dict:
    """:func:`_figures` of one run's rollout output ``out`` (``(xs, ys)``)."""
    return _figures(*out, loop, ref, t, windows)


@dataclass(frozen=True)
class SweepResult:
    """Rows of figures per sample, the sampled values, and their summary.

    Attributes
    ----------
    controller : str
        The controller's name, with its surface in parentheses where it has one,
        e.g. ``"ifotsmc (full-order)"``.
    samples : int
        Number of sampled scenarios.
    seed : int
        Seed of the random generator that drew them.
    names : list of str
        Names of the sampled ranges, one per column of ``values``.
    values : ndarray, shape (samples, k)
        The sampled values, in the units of the named quantities.
    rows : list of dict
        One per sample, in order: ``scenario``, ``diverged_at_s`` (s, or None) and
        the figures of :data:`METRICS` (rad, m, N m/s; NaN where not computable).
    wall_s : float
        Wall time of the whole sweep (s).
    provenance : dict
        How the sweep was made: package and library versions, git commit, the
        controller with every parameter, the whole base scenario (with its ranges),
        seed, samples and chunk size.
    not_measured : dict of str -> str
        Why a metric was measured on no sample, where the sweep's samples say so before
        any run: ``hf_power_fraction`` where their times give no spectrum at the cut-off
        (too few, or a control rate whose Nyquist frequency is not above it).
    """

    controller: str
    samples: int
    seed: int
    names: list[str]
    values: np.ndarray
    rows: list[dict]
    wall_s: float
    provenance: dict = field(default_factory=dict)
    not_measured: dict = field(default_factory=dict)

    def metric(self, m: str) -> np.ndarray:
        """The finite values of metric ``m`` over the samples, in sample order (NaN dropped)."""
        v = np.array([r[m] for r in self.rows], float)
        return v[np.isfinite(v)]

    def summary(self) -> dict:
        """Each metric's mean, standard deviation, extremes, median and 95 % quantile with
        95 % intervals (:func:`~fivebar_smc.analysis.intervals.describe`: the mean's by a
        bootstrap seeded with the sweep's seed, the quantiles' exact); the diverged share.
        A metric no sample could measure is ``{}``."""
        out = {
            "diverged_fraction": float(np.mean([r["diverged_at_s"] is not None for r in self.rows]))
        }
        for m in METRICS:
            v = self.metric(m)
            out[m] = describe(v, seed=self.seed) if len(v) else {}
        return out


def run_sweep(
    controller,
    base: Scenario,
    samples: int,
    *,
    seed: int = 0,
    scheduler: str | None = None,
    chunk: int = 256,
    progress: Callable[[int, int, float], None] | None = None,
) -> SweepResult:
    """Monte-Carlo sweep of one controller over ``base``'s uncertainty (see the module docstring).

    Parameters
    ----------
    controller : Controller or str
        The control law, e.g. ``make_controller("ifotsmc")``, or its name.
    base : Scenario or str
        The nominal scenario (or its name or TOML path); its ``uncertainty`` ranges (or
        :func:`sweep_ranges`'s defaults) are sampled.
    samples : int
        Number of scenarios to draw, >= 1.
    seed : int
        Seed of NumPy's default generator (default 0): the same seed draws the
        same scenarios.
    scheduler : str, optional
        Address of a Dask distributed scheduler; without it the sweep runs locally.
    chunk : int
        Samples per batched rollout and per Dask task (default 256). Each lane group is
        reduced to its figures as it finishes, so memory does not grow with it; a larger
        chunk leaves fewer idle threads at chunk ends (``fivebar-smc bench simulation``
        measures the rate).
    progress : callable(done, total, elapsed), optional
        Called after each chunk with the samples done, ``samples`` and the
        elapsed wall time (s).

    Returns
    -------
    SweepResult

    Raises
    ------
    InputError
        ``samples`` not a whole number >= 1, a range that cannot be swept, or a
        scheduler that cannot be reached (or Dask not installed).
    """
    samples, seed = sample_count(samples), checked_seed(seed)
    base = as_scenario(base)
    setup = run_setup(base)
    controller = for_joints(as_controller(controller), setup.n)  # gains given for another count
    scenarios, values, names = sample_scenarios(base, samples, seed)
    chunks = [scenarios[i : i + chunk] for i in range(0, len(scenarios), chunk)]
    start = time.perf_counter()
    rows: list[dict] = []
    finished: list[int] = []
    arithmetic: set[str] = set()

    def on_done(k: int) -> None:
        finished.append(len(chunks[k]))
        if progress:
            progress(sum(finished), samples, time.perf_counter() - start)

    with chunk_runner(scheduler) as run:
        for chunk_rows in run(sweep_chunk, [(controller, c) for c in chunks], on_done):
            rows.extend(take_arithmetic(chunk_rows, arithmetic))
    drawn = [list(r) for r in sweep_ranges(base, setup) if r[0] in names]
    # What one of its runs is made from (the rollout is RK4 at the base's step), and the draw.
    provenance = {**run_provenance(controller, base, Integration(dt=base.dt_s)), "ranges": drawn,
                  "seed": seed, "samples": samples, "chunk": chunk,
                  "arithmetic": arithmetic_taken(arithmetic)}  # fmt: skip
    # Every run's samples are the base's (the rate and the horizon are not drawn); the control
    # period is dt_s where no rate is set, the continuous loop's included.
    samples_t = sample_times(base.loop_steps, base.hardware.control_period(base.dt_s))
    why = no_spectrum_reason(samples_t, CUTOFF_HZ)
    return SweepResult(controller.name + (f" ({controller.surface})" if controller.surface else ""),
                       samples, seed, names, values, rows, time.perf_counter() - start, provenance,
                       {"hf_power_fraction": why} if why else {})  # fmt: skip


def paired_figures(
    a: SweepResult, b: SweepResult, metric: str
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Metric ``metric`` of sweeps ``a`` and ``b``, and whether they pair.

    They pair when both drew the same plants (one seed, equal sampled values): then the
    samples either sweep could not measure are dropped from both, so ``a[k]`` and ``b[k]``
    stay one plant's; else each sweep's finite values.
    """
    va = np.array([r[metric] for r in a.rows], float)
    vb = np.array([r[metric] for r in b.rows], float)
    if (
        a.seed == b.seed
        and np.shape(a.values) == np.shape(b.values)
        and np.array_equal(a.values, b.values)
    ):
        keep = np.isfinite(va) & np.isfinite(vb)
        return va[keep], vb[keep], True
    return va[np.isfinite(va)], vb[np.isfinite(vb)], False


#: Most sweeps :func:`sweep_for_width` runs after its pilot: a pilot's spread is itself a
#: sample, so the first choice may fall short; each round re-estimates from a larger one.
WIDTH_ROUNDS = 4


def sweep_for_width(run: Callable[[int], SweepResult], pilot: int, width: float, metric: str, *,
                    relative: bool = False, max_samples: int = 10_000) -> tuple[SweepResult, dict]:  # fmt: skip
    """A sweep whose 95 % interval of ``metric``'s mean is at most ``width`` wide, its sample
    count chosen from a pilot.

    The width falls as 1/√n (:func:`~fivebar_smc.analysis.intervals.samples_for_width`);
    each round runs the count the last sweep's spread asks for, until the interval is
    narrow enough, the count reaches ``max_samples``, or :data:`WIDTH_ROUNDS` sweeps ran
    (a sweep with one seed draws its scenarios afresh for each count, so each round is a
    whole sweep).

    Parameters
    ----------
    run : callable(samples) -> SweepResult
        One sweep of that many samples (the controller, scenario and seed bound).
    pilot : int
        The pilot's samples, >= :data:`~fivebar_smc.analysis.intervals.MIN_BOOTSTRAP_SAMPLES`.
    width : float
        The target width, > 0: in ``metric``'s units, or with ``relative`` a fraction of
        the pilot's mean.
    metric : str
        One of :data:`METRICS`.
    max_samples : int
        The most samples chosen.

    Returns
    -------
    (SweepResult, dict)
        The last sweep, and ``{metric, width, pilot, samples, achieved_width, reached,
        rounds, why}``: what was chosen and why, in numbers and words.

    Raises
    ------
    InputError
        A sweep that measured ``metric`` fewer than
        :data:`~fivebar_smc.analysis.intervals.MIN_BOOTSTRAP_SAMPLES` times.
    """
    result = run(pilot)
    counts, why = [pilot], []
    for k in range(WIDTH_ROUNDS + 1):
        v = result.metric(metric)
        if len(v) < MIN_BOOTSTRAP_SAMPLES:
            raise InputError(f"--ci-width: a sweep of {result.samples} samples measured {metric} "
                             f"{len(v)} times; needs at least {MIN_BOOTSTRAP_SAMPLES} for an "
                             "interval of its mean (raise --samples)")  # fmt: skip
        if k == 0 and relative:
            width *= abs(float(v.mean()))
        achieved = mean_interval(v, seed=result.seed).width
        n, reason = samples_for_width(v, width, seed=result.seed, at_most=max_samples)
        n = min(n, max_samples)
        if achieved <= width or n <= result.samples or k == WIDTH_ROUNDS:
            break
        why.append(reason + (f" (at most {max_samples})" if n == max_samples else ""))
        result = run(n)
        counts.append(n)
    reached = achieved <= width
    why.append(f"{result.samples} samples give {achieved:.3g}" + (
        f" <= {width:.3g}" if reached else f", not {width:.3g}: "
        + ("--max-samples reached" if result.samples >= max_samples else f"after {len(counts)} sweeps")))  # fmt: skip
    return result, {"metric": metric, "width": width, "pilot": pilot, "samples": result.samples,
                    "achieved_width": achieved, "reached": reached, "rounds": counts,
                    "why": f"{metric}: " + "; ".join(why)}  # fmt: skip
