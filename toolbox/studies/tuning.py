"""Tuning a controller's gains on a scenario (``fivebar-smc tune``, DESIGN §14).

The loop is built once with the tuned gains as runtime parameters
(:mod:`fivebar_smc.toolbox.controllers.gains`) and compiled once, so an evaluation is
one run of the batched compiled rollout (SIMD lanes where the machine has them).

The search is SciPy's differential evolution, seeded, over the declared space (log10
coordinates on a log scale), with the whole population of a generation evaluated as
one batch (``vectorized=True``, ``updating="deferred"``). It needs nothing beyond
SciPy, handles the box bounds natively, and its generations map onto batches; CMA-ES
would need another package for no gain at five dimensions. No polishing: the local
step would spend the budget one run at a time.

The objective (:mod:`fivebar_smc.analysis.objectives`) is minimised under the budgets
a practitioner sets: peak ``|u|`` and ``TV(u)/s``. A run outside them, or one that
diverged, is infeasible: the search sees a penalty above every feasible value
(``INFEASIBLE`` plus the relative violation; ``DIVERGED`` for a diverged run), and the
result reports the best *feasible* gains, or none.
"""

from __future__ import annotations

import json
import math
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, field

import numpy as np
import scipy.optimize as so

from fivebar_smc.analysis.objectives import OBJECTIVES, feasible, tuning_figures

from ..codegen.lanes import LaneRollout, batch_arithmetic
from ..controllers import Controller, as_controller, controller_record
from ..controllers.base import for_joints
from ..controllers.gains import GainRange, gain_values, search_space, with_gains
from ..dynamics.model import SINGULARITY_TOLERANCE
from ..errors import InputError, TheoryWarning
from ..sim.backend import build_batch_rollout
from ..sim.experiment import (
    batch_inputs,
    run_provenance,
    scenario_loop,
)
from ..sim.integration import Integration
from ..sim.run_setup import check_path, run_identity, run_setup
from ..sim.scenario import Scenario, as_scenario
from ..storage.memo import memo
from ..storage.records import checked_seed
from .chunks import arithmetic_taken, chunk_runner, take_arithmetic

#: The signals a tuning rollout keeps (the states give the errors).
TUNING_SIGNALS = ("u", "margin")
#: The search's value of an infeasible run, plus its relative violation (above any error in rad).
INFEASIBLE = 1e3
#: The search's value of a diverged run.
DIVERGED = 1e6
#: Figures of a run, in :func:`evaluate_gains`' rows.
FIGURES = ("objective", "surrogate", "peak_abs_u_Nm", "max_tv_per_s")


@dataclass(frozen=True)
class TuningSettings:
    """What a tuning run minimises and under which budgets.

    Attributes
    ----------
    objective : {"max", "rms"}
        Largest (default) or root-mean-square joint error from ``transient_s`` on (rad).
    transient_s : float
        Start of the measured window (s), >= 0; default 1.0, the end of the report's
        transient window.
    torque_limit_Nm : float, optional
        Largest allowed peak ``|u|`` over the run (N m), > 0; None (default): no limit.
    tv_limit_Nm_s : float, optional
        Largest allowed ``TV(u)/s`` of either joint (N m/s), > 0; None (default): no limit.

    Raises
    ------
    InputError
        An unknown objective or a value out of range.
    """

    objective: str = "max"
    transient_s: float = 1.0
    torque_limit_Nm: float | None = None
    tv_limit_Nm_s: float | None = None

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise InputError(
                f"objective={self.objective!r}: allowed {', '.join(map(repr, OBJECTIVES))}"
            )
        if not (math.isfinite(self.transient_s) and self.transient_s >= 0):
            raise InputError(f"transient_s={self.transient_s!r}: needs a finite number >= 0")
        for key in ("torque_limit_Nm", "tv_limit_Nm_s"):
            v = getattr(self, key)
            if v is not None and not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
                raise InputError(f"{key}={v!r}: needs a finite number > 0, or none")


@dataclass(frozen=True)
class TuningProblem:
    """One controller's gains ``space`` on one scenario, under ``settings``.

    Attributes
    ----------
    controller : Controller
        The law; its values of the gains outside ``space`` stay as they are.
    scenario : Scenario
        Where it is tuned.
    space : tuple of GainRange
        The tuned gains and their bounds.
    settings : TuningSettings
        Objective and budgets.
    """

    controller: Controller
    scenario: Scenario
    space: tuple[GainRange, ...]
    settings: TuningSettings = field(default_factory=TuningSettings)

    @property
    def names(self) -> tuple[str, ...]:
        """The tuned gains, in the order of :attr:`space`."""
        return tuple(g.field for g in self.space)

    def penalised(self, rows: list[dict]) -> np.ndarray:
        """What the search minimises for each row (see the module docstring)."""
        s = self.settings
        out = []
        for r in rows:
            if not math.isfinite(r["objective"]):
                out.append(DIVERGED)
            elif r["feasible"]:
                out.append(r["objective"])
            else:
                over = 0.0
                for value, limit in ((r["peak_abs_u_Nm"], s.torque_limit_Nm),
                                     (r["max_tv_per_s"], s.tv_limit_Nm_s)):  # fmt: skip
                    if limit is not None:
                        over += max(0.0, value / limit - 1.0)
                out.append(INFEASIBLE * (1.0 + over))
        return np.array(out)


_ROLLOUTS = memo("tuning rollouts", 16)


def _tuning_key(problem: TuningProblem) -> tuple:
    """What the built tuning loop depends on: the loop's structure without the tuned gains'
    values, the tuned names, the horizon, the noise and the arithmetic its batches take."""
    record = controller_record(problem.controller)
    record["params"] = {k: v for k, v in record["params"].items() if k not in problem.names}
    sc = problem.scenario
    return (*run_identity(sc).batch(json.dumps(record, sort_keys=True)), problem.names,
            batch_arithmetic())  # fmt: skip


def _tuning_rollout(problem: TuningProblem, functions: dict):
    """The loop with runtime gains, its batch rollout, its inputs and one run's ``x0``, ``p``."""
    key = _tuning_key(problem)
    if key not in _ROLLOUTS:
        sc = problem.scenario
        loop = scenario_loop(problem.controller, sc, functions, TUNING_SIGNALS, problem.names)
        setup = run_setup(sc, functions)  # the mechanism's own functions and parameters
        check_path(setup, loop.trajectory, sc.duration_s, sc.dt_s)
        roll = build_batch_rollout(
            loop, sc.loop_steps, integration=Integration(dt=sc.dt_s), names=TUNING_SIGNALS
        )
        inputs = loop.inputs(sc.loop_steps, sc.dt_s)
        _ROLLOUTS[key] = (loop, roll, inputs)
    loop, roll, inputs = _ROLLOUTS[key]
    x0s, ps = batch_inputs(problem.controller, [problem.scenario], functions, loop)
    return loop, roll, inputs, x0s[:, 0], ps[:, 0]


def _rows(xs: np.ndarray, ys: np.ndarray, loop, inputs, settings: TuningSettings) -> list[dict]:
    """The figures of a group of runs: ``xs`` ``(runs, nx, K)``, ``ys`` ``(runs, ny, K)``."""
    split = [loop.split(y, TUNING_SIGNALS) for y in ys]
    u = np.stack([s["u"] for s in split])
    margin = np.stack([s["margin"][:, 0] for s in split])
    # A state that stops being finite stays so (RK4 carries NaN on), so a finite last
    # state means finite states throughout; the torques and the margin at every sample.
    with np.errstate(invalid="ignore"):
        valid = (np.isfinite(xs[:, :, -1]).all(axis=1) & np.isfinite(u).all(axis=(1, 2))
                 & (margin >= SINGULARITY_TOLERANCE).all(axis=1))  # fmt: skip
    e = xs[:, : loop.n, :].transpose(0, 2, 1) - inputs.desired["theta_d"][None]
    return _measured(inputs.times, e, u, valid, settings)


def _measured(t: np.ndarray, e: np.ndarray, u: np.ndarray, valid: np.ndarray,
              settings: TuningSettings) -> list[dict]:  # fmt: skip
    """One row per run of ``e``, ``u`` ``(runs, K, n)``: the figures of :data:`FIGURES` and
    ``feasible`` under ``settings`` (what both the tuner and :func:`rerun_figures` report)."""
    f = tuning_figures(t, e, u, valid=valid, transient_s=settings.transient_s,
                       objective=settings.objective)  # fmt: skip
    ok = feasible(f, settings.torque_limit_Nm, settings.tv_limit_Nm_s)
    return [{**{k: float(f[k][j]) for k in FIGURES}, "feasible": bool(ok[j])}
            for j in range(len(valid))]  # fmt: skip


def evaluate_gains(
    problem: TuningProblem, gains: np.ndarray, threads: int | None = None
) -> list[dict]:
    """Run the problem's loop at each row of ``gains`` and measure it (a top-level function,
    so Dask workers can run it).

    Parameters
    ----------
    problem : TuningProblem
        The controller, scenario, tuned gains and settings.
    gains : ndarray, shape (S, len(problem.space))
        Gain values (in their units, not search coordinates), one run per row.
    threads : int, optional
        Worker threads (default: every core).

    Returns
    -------
    list of dict
        One per row: the figures of :data:`FIGURES` (NaN for a diverged run), ``feasible``
        and ``arithmetic``, what rounded it (the rollout's: ``"scalar"`` or the lanes').

    Raises
    ------
    InputError
        The scenario's path or initial position cannot be run.
    """
    functions = run_setup(problem.scenario).functions
    loop, roll, inputs, x0, p = _tuning_rollout(problem, functions)
    runs = []
    for g in np.atleast_2d(np.asarray(gains, float)):
        pk = p.copy()
        pk[loop.gain_slice] = g
        runs.append((x0, pk, *inputs.args))
    s = problem.settings
    if isinstance(roll, LaneRollout):
        rows = roll.batch(runs, threads,
                          reduce_group=lambda xs, ys: _rows(xs, ys, loop, inputs, s))  # fmt: skip
    else:
        rows = roll.batch(runs, threads,
                          reduce=lambda out: _rows(out[0][None], out[1][None], loop, inputs, s)[0])  # fmt: skip
    for row in rows:  # where the rows were made: this process's or a Dask worker's
        row["arithmetic"] = roll.arithmetic
    return rows


@dataclass(frozen=True)
class TuningResult:
    """The best feasible gains a tuning run found, beside the controller's own.

    Attributes
    ----------
    controller, scenario : str
        Their names.
    settings : TuningSettings
        Objective and budgets.
    space : tuple of GainRange
        The searched gains and bounds.
    best_params : dict of str -> float, or None
        The best feasible gains of the space searched (for ``simulate --set``), the baseline
        among the candidates where it lies in that space; None: no candidate was feasible.
    best : dict, or None
        Their figures (``objective`` rad, ``surrogate`` rad² s, ``peak_abs_u_Nm`` N m,
        ``max_tv_per_s`` N m/s, ``feasible``).
    baseline_params : dict of str -> float
        The controller's own values of the tuned gains.
    baseline : dict
        Their figures.
    evaluations : int
        Simulations run, the baseline's included.
    generations : int
        Generations of the search that ran, the initial population's included: those the
        budget pays for (:func:`planned_generations`), or fewer where the search converged
        first (every member of a population at the same objective).
    wall_s : float
        Wall time (s), the build included.
    seed : int
        The search's seed.
    provenance : dict
        How the run was made (software, the controller, the scenario, settings, space,
        budget, seed, population, and the ``arithmetic`` its runs took: ``"avx512 lanes"``,
        ``"avx2 lanes"`` or ``"scalar"``).
    """

    controller: str
    scenario: str
    settings: TuningSettings
    space: tuple[GainRange, ...]
    best_params: dict[str, float] | None
    best: dict | None
    baseline_params: dict[str, float]
    baseline: dict
    evaluations: int
    generations: int
    wall_s: float
    seed: int
    provenance: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        """The result as ``tune --json`` prints it."""
        return {
            "controller": self.controller,
            "scenario": self.scenario,
            "objective": self.settings.objective,
            "settings": asdict(self.settings),
            "space": [asdict(g) for g in self.space],
            "best": None if self.best is None else {"params": self.best_params, **self.best},
            "baseline": {"params": self.baseline_params, **self.baseline},
            "evaluations": self.evaluations,
            "generations": self.generations,
            "wall_s": self.wall_s,
            "seed": self.seed,
            "provenance": self.provenance,
        }


def population_size(space: tuple[GainRange, ...], population: int) -> int:
    """Runs per generation: ``population`` per tuned gain (SciPy's ``popsize``), at least 5
    (SciPy's own minimum: its mutation strategies draw up to five distinct members)."""
    return max(5, population * len(space))


def planned_generations(space: tuple[GainRange, ...], budget: int, population: int) -> int:
    """Generations a ``budget`` of simulations pays for, the initial population's included:
    the baseline takes one, each generation :func:`population_size`."""
    return (budget - 1) // population_size(space, population)


def _checked_space(
    controller: Controller, space: tuple[GainRange, ...] | None
) -> tuple[GainRange, ...]:
    """``space`` (default: the controller's declared one), refused if empty, if a gain appears
    twice, is not a numeric gain of the law, or has a bound its parameter class refuses."""
    space = tuple(space) if space is not None else search_space(controller)
    if not space:
        raise InputError("tune: the search space is empty")
    names = tuple(g.field for g in space)
    if len(set(names)) != len(names):
        raise InputError(f"tune: a gain appears twice in the space {list(names)}")
    gain_values(controller, names)  # each a numeric gain of the law, before a bound is tried
    for g in space:  # both bounds must be values the parameter class accepts
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", TheoryWarning)
            for bound in (g.low, g.high):
                try:
                    with_gains(controller, {g.field: bound})
                except InputError as exc:
                    raise InputError(
                        f"gain {g.field}: bound {bound!r} is not allowed: {exc}"
                    ) from None
    return space


def _checked_budget(space: tuple[GainRange, ...], budget: int, seed: int, population: int) -> int:
    """The runs of one generation, after refusing a population, budget or seed that is not
    allowed (naming it)."""
    if isinstance(population, bool) or not isinstance(population, int) or population < 1:
        raise InputError(f"population={population!r}: needs a whole number >= 1")
    size = population_size(space, population)
    if isinstance(budget, bool) or not isinstance(budget, int) or budget < 1 + size:
        raise InputError(
            f"budget={budget!r}: needs a whole number >= {1 + size} (the baseline and one "
            f"generation of {size} runs: {population} per tuned gain, at least 5)"
        )
    checked_seed(seed)
    return size


def _search(
    problem: TuningProblem,
    baseline_values: np.ndarray,
    generations: int,
    population: int,
    seed: int,
    scheduler: str | None,
    progress: Callable[[int, int, str], None] | None,
) -> tuple[dict, dict]:
    """The differential evolution of :func:`tune`: ``(state, baseline figures)``, where
    ``state`` holds the ``evaluations`` run, the last ``generation``, the ``best``
    ``(gains, figures)`` among the feasible runs (None: none was feasible) and the set of
    ``arithmetic`` the runs took."""
    space = problem.space
    state: dict = {"evaluations": 0, "generation": 0, "best": None, "arithmetic": set()}

    with chunk_runner(scheduler) as run:

        def measure(gains: np.ndarray, candidates: bool = True) -> list[dict]:
            chunks = [(problem, gains[i : i + 8]) for i in range(0, len(gains), 8)]
            rows = [r for part in run(evaluate_gains, chunks if scheduler else [(problem, gains)])
                    for r in part]  # fmt: skip
            state["evaluations"] += len(rows)
            take_arithmetic(rows, state["arithmetic"])
            for g, r in zip(gains, rows, strict=True):
                if (
                    candidates
                    and r["feasible"]
                    and (state["best"] is None or r["objective"] < state["best"][1]["objective"])
                ):
                    state["best"] = (g, r)
            return rows

        # The baseline is a candidate where it lies in the space searched: tuned gains are
        # always gains of that space (a baseline outside it is compared, not returned).
        inside = all(g.low <= v <= g.high for g, v in zip(space, baseline_values, strict=True))
        baseline = measure(baseline_values[None], candidates=inside)[0]

        def energy(x: np.ndarray) -> np.ndarray:  # x: (dims, S) search coordinates; a generation
            gains = np.column_stack([g.from_search(x[k]) for k, g in enumerate(space)])
            values = problem.penalised(measure(gains))
            state["generation"] += 1
            if progress:
                best = state["best"]
                what = f"best {best[1]['objective']:.4g} rad" if best else "no feasible run yet"
                progress(state["generation"], generations,
                         f"generation: {what}, {state['evaluations']} simulations")  # fmt: skip
            return values

        bounds = [(g.to_search(g.low), g.to_search(g.high)) for g in space]
        x0 = np.clip([g.to_search(v) for g, v in zip(space, baseline_values, strict=True)],
                     [b[0] for b in bounds], [b[1] for b in bounds])  # fmt: skip
        so.differential_evolution(
            energy, bounds, maxiter=generations - 1, popsize=population, tol=0.0,
            rng=np.random.default_rng(seed), polish=False, init="latinhypercube",
            updating="deferred", vectorized=True, x0=x0,
        )  # fmt: skip

    return state, baseline


def tune(
    controller: Controller | str,
    scenario: Scenario | str,
    *,
    space: tuple[GainRange, ...] | None = None,
    settings: TuningSettings | None = None,
    budget: int = 2000,
    seed: int = 0,
    population: int = 10,
    scheduler: str | None = None,
    progress: Callable[[int, int, str], None] | None = None,
) -> TuningResult:
    """Tune ``controller``'s gains on ``scenario`` (see the module docstring).

    Parameters
    ----------
    controller : Controller or str
        The law (or its name); the values of its gains are the baseline and the search's
        first member.
    scenario : Scenario or str
        Where it is tuned (its horizon and step; hardware tables included), or its name or
        TOML path.
    space : tuple of GainRange, optional
        The gains and bounds (default: the controller's declared space,
        :data:`~fivebar_smc.toolbox.controllers.gains.SEARCH_SPACES`).
    settings : TuningSettings, optional
        Objective and budgets (default: max joint error after 1 s, no budgets).
    budget : int
        Most simulations to run, the baseline's included, >= 1 + one generation.
    seed : int
        Seed of the search (default 0): the same seed gives the same result on the same
        arithmetic (``provenance["arithmetic"]``: the SIMD lanes or the scalar path).
    population : int
        Runs per generation per tuned gain (default 10).
    scheduler : str, optional
        Address of a Dask distributed scheduler to spread each generation over.
    progress : callable(k, n, what), optional
        Called after generation ``k`` of ``n`` (the first: the initial population).

    Returns
    -------
    TuningResult

    Raises
    ------
    InputError
        A budget below one generation, bad settings or space, a scenario that cannot be run.
    """
    start = time.perf_counter()
    scenario = as_scenario(scenario)
    controller = for_joints(as_controller(controller), run_setup(scenario).n)  # for its joints
    space = _checked_space(controller, space)
    settings = settings or TuningSettings()
    names = tuple(g.field for g in space)
    baseline_values = gain_values(controller, names)
    size = _checked_budget(space, budget, seed, population)
    if settings.transient_s >= scenario.duration_s:  # before any build: the window holds samples
        raise InputError(
            f"transient_s={settings.transient_s!r}: must be below the horizon "
            f"duration_s={scenario.duration_s!r}"
        )
    problem = TuningProblem(controller, scenario, space, settings)
    generations = planned_generations(space, budget, population)
    if generations == 1:  # said before the runs: a budget that buys no evolution
        warnings.warn(
            f"budget={budget} pays for the baseline and the initial population only ({size} "
            f"runs: {population} per tuned gain, {len(space)} gain(s)), a random search; "
            f"differential evolution needs budget >= {1 + 2 * size} (or a smaller population)",
            UserWarning,
            stacklevel=2,
        )
    state, baseline = _search(problem, baseline_values, generations, population, seed, scheduler,
                              progress)  # fmt: skip
    best = state["best"]
    provenance = {**run_provenance(controller, scenario, Integration(dt=scenario.dt_s)),
                  "tuning": {"settings": asdict(settings), "space": [asdict(g) for g in space],
                             "budget": budget, "seed": seed, "population": population},
                  # The search's selections amplify rounding: another arithmetic can end at
                  # other gains (DESIGN §14), so the result names the one its runs took.
                  "arithmetic": arithmetic_taken(state["arithmetic"])}  # fmt: skip
    return TuningResult(
        controller.name, scenario.name, settings, space,
        None if best is None else dict(zip(names, map(float, best[0]), strict=True)),
        None if best is None else best[1],
        dict(zip(names, map(float, baseline_values), strict=True)), baseline,
        state["evaluations"], state["generation"], time.perf_counter() - start, seed,
        provenance,
    )  # fmt: skip


def rerun_figures(result, settings: TuningSettings) -> dict:
    """The tuning figures of one :class:`~fivebar_smc.toolbox.sim.result.SimulationResult`
    (or a saved one): the same measure a tuning run applies, for checking its gains.

    Parameters
    ----------
    result : SimulationResult or SavedSignals
        With ``t``, ``e``, ``u`` and ``diverged_at_s``.
    settings : TuningSettings
        Objective, transient and budgets.
    """
    valid = np.array([getattr(result, "diverged_at_s", None) is None])
    return _measured(np.asarray(result.t), np.asarray(result.e)[None], np.asarray(result.u)[None],
                     valid, settings)[0]  # fmt: skip
