"""The paper's experiment: one controller on the five-bar of a scenario.

>>> from fivebar_smc.toolbox.sim.experiment import run_experiment
>>> result = run_experiment("ifotsmc", "nominal", duration=0.1)
>>> float(result.t[-1])
0.1
"""

from __future__ import annotations

import importlib.util
import warnings
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..codegen.rollout import worker_threads
from ..controllers import (
    Controller,
    ImportPolicy,
    as_controller,
    controller_from_record,
    controller_record,
    for_joints,
    law_source_record,
)
from ..errors import InputError, ModelWarning, SimulationDivergedError
from ..storage.provenance import software
from ..storage.records import from_record, to_record
from .desired_path import Trajectory
from .integration import Integration
from .prepared_run import (
    check_divergence,
    check_memory,
    check_on_divergence,
    run_prepared,
    signal_rows,
)
from .result import SimulationResult
from .run_plan import plan_key, store_run, stored_run
from .scenario import (
    Scenario,
    as_scenario,
    scenario_from_record,
    scenario_mechanism,
    scenario_record,
)

if TYPE_CHECKING:
    from .closed_loop import ClosedLoop
    from .sampled_loop import SampledLoop

PLANTS = ("model", "mujoco")


def run_experiment(
    controller: Controller | str,
    scenario: Scenario | str = "paper",
    *,
    surface: str | None = None,
    duration: float | None = None,
    integration: Integration | None = None,
    on_divergence: str = "raise",
    functions: dict | None = None,
    plant: str = "model",
) -> SimulationResult:
    """Simulate ``controller`` tracking the scenario's path on its mechanism.

    Parameters
    ----------
    controller : Controller or str
        A controller object, or a name for
        :func:`~fivebar_smc.toolbox.controllers.make_controller`.
    scenario : Scenario or str
        A scenario, a built-in name or a TOML path (default ``"paper"``).
    surface : {"printed", "full-order"}, optional
        With a controller name: the IFOTSMC surface.
    duration : float, optional
        Override the scenario's horizon (s).
    integration : Integration, optional
        Method, step, tolerances and backend (default: RK4, compiled, at the
        scenario's ``dt_s``; an ``Integration`` whose ``dt`` is ``None`` also takes
        the scenario's step).
    on_divergence : {"raise", "return"}
        See :func:`~fivebar_smc.toolbox.sim.simulation.simulate`.
    functions : dict, optional
        The mechanism's generated functions (loaded from the cache when omitted).
    plant : {"model", "mujoco"}
        Our derived dynamics integrated by CasADi, or the scenario's mechanism built in MuJoCo
        with the controller sampled at the step
        (:mod:`fivebar_smc.toolbox.sim.mujoco_loop`; it steps MuJoCo's RK4 at the step, and
        refuses other integration settings).

    Returns
    -------
    SimulationResult
        A run made before from the same inputs is not built again: its plan is loaded
        (:mod:`~fivebar_smc.toolbox.sim.run_plan`) and gives the same result to the bit.

    Raises
    ------
    InputError
        Bad controller, scenario or path (the path is checked before the run).
    SimulationDivergedError
        With ``on_divergence="raise"``, where the run stops being valid.
    """
    sc = as_scenario(scenario)
    _check_settings(plant, sc, integration)
    step = None if integration is None else integration.dt
    changes = {k: v for k, v in (("duration_s", duration), ("dt_s", step)) if v is not None}
    if changes:
        sc = replace(sc, **changes)
    # Made once, at the scenario's step (an Integration checks itself as it is made).
    integration = (
        Integration(dt=sc.dt_s) if integration is None else replace(integration, dt=sc.dt_s)
    )
    ctrl = as_controller(controller, surface)
    check_on_divergence(on_divergence)
    key = plan_key(ctrl, sc, integration, plant) if functions is None else None
    planned = None if key is None else stored_run(key)
    if planned is not None:  # made before from the same inputs: no setup, no graph, no code
        # The plan knows what its rollout keeps; the law is not asked again (its gains as
        # given, one for every joint, are the build's business).
        check_memory(planned.kept_rows, sc.steps, integration.save_every)
        # What building the model warned of, which its stored plan keeps (its build is skipped).
        for note in planned.labels.get("model_warnings", ()):
            warnings.warn(note, ModelWarning, stacklevel=2)
        return run_prepared(planned, on_divergence)
    return _built_run(ctrl, sc, integration, plant, functions, on_divergence, key)


def _built_run(
    ctrl: Controller,
    sc: Scenario,
    integration: Integration,
    plant: str,
    functions: dict | None,
    on_divergence: str,
    key: str | None,
) -> SimulationResult:
    """:func:`run_experiment`'s run where no plan holds it: set up, built, run, and its plan
    stored under ``key`` (None: not planned)."""
    # What builds a run, imported where one is built: a planned run needs none of it.
    from .run_setup import check_path, run_setup
    from .simulation import prepare_run

    setup = run_setup(sc, functions)
    ctrl = for_joints(ctrl, setup.n)
    # Before the path is sampled and checked over the whole horizon (memory grows with it).
    check_memory(signal_rows(ctrl, setup.n), sc.steps, integration.save_every)
    check_path(setup, setup.trajectory, sc.duration_s, sc.dt_s)
    theta0, dtheta0 = setup.initial_state()
    provenance = run_provenance(ctrl, sc, integration, plant, setup.path)
    # What building the model warns of, kept in the plan for the runs that read it.
    note = setup.mechanism.unscaled_com_note(sc.estimate_com_scale)
    warned = [note] if note else []
    if plant == "mujoco":
        from .mujoco_loop import simulate_mujoco

        try:
            result = simulate_mujoco(setup, ctrl, theta0, dtheta0, on_divergence=on_divergence)
        except SimulationDivergedError as exc:
            exc.result = replace(exc.result, provenance=provenance)
            raise
        return replace(result, provenance=provenance)
    prepared = prepare_run(
        setup.plant(),
        ctrl,
        setup.model(),
        trajectory=setup.trajectory,
        x0=np.concatenate([theta0, dtheta0]),
        duration=sc.duration_s,
        integration=integration,
        labels={**_labels(ctrl, sc), "provenance": provenance, "model_warnings": warned},
        cache_key=setup.identity.loop(ctrl),
        hardware=sc.hardware,
    )
    if key is not None:
        store_run(key, prepared)
    return run_prepared(prepared, on_divergence)


def check_run(scenario: Scenario, integration: Integration | None = None,
              plant: str = "model") -> None:  # fmt: skip
    """What :func:`run_experiment` checks before it builds anything, for a caller that says
    what it is about to run first (the CLI's long runs): the plant against the scenario and
    the integration settings, and the scenario's parameters on its mechanism.

    Raises
    ------
    InputError
        Naming the value and what is allowed.
    """
    from .run_setup import scenario_values  # what builds a run: a planned run needs none of it

    _check_settings(plant, scenario, integration)
    scenario_values(scenario, scenario_mechanism(scenario))


def _check_settings(plant: str, sc: Scenario, integration: Integration | None) -> None:
    """The plant and the integration against the scenario, before anything is built
    (:func:`_check_plant`, :func:`_check_step`): what :func:`run_experiment` and
    :func:`check_run` both refuse."""
    _check_plant(plant, sc, integration)
    _check_step(sc, integration)


def _check_step(sc: Scenario, integration: Integration | None) -> None:
    """Refuse a step the run would not take, which its record would state: ``integration.dt``
    other than the scenario's where its sampling sets both the control rate and the plant's
    step (the two things the step is otherwise used for).

    Raises
    ------
    InputError
        Naming the step and what sets the run's own.
    """
    dt = None if integration is None else integration.dt
    sampling = sc.hardware.sampling
    if dt is None or dt == sc.dt_s or None in (sampling.control_rate_hz, sampling.plant_dt_s):
        return
    raise InputError(
        f"integration dt={dt!r} (--dt): unused, since the scenario's sampling sets the control "
        f"rate (control_rate_hz={sampling.control_rate_hz:g}) and the plant's step "
        f"(sampling.plant_dt_s={sampling.plant_dt_s:g} s); leave it unset, or change "
        "sampling.plant_dt_s"
    )


def _check_plant(plant: str, sc: Scenario, integration: Integration | None) -> None:
    """Refuse a plant that is unknown, or MuJoCo's where the run asks what it does not model.

    Raises
    ------
    InputError
        Naming the value and what is allowed.
    """
    if plant not in PLANTS:
        raise InputError(f"plant {plant!r}: allowed {', '.join(PLANTS)}")
    if plant != "mujoco":
        return
    if integration is not None and integration.save_every != 1:
        raise InputError("save_every applies to the model plant; MuJoCo's loop keeps every sample")
    if integration is not None:
        # MuJoCo's loop steps MuJoCo's own RK4 at the scenario's step (dt applies): a run that
        # asked for another integrator would be recorded as one it did not use.
        default = Integration()
        for name in ("method", "backend", "rtol", "atol"):
            value = getattr(integration, name)
            if value != getattr(default, name):
                raise InputError(
                    f"integration {name}={value!r}: applies to plant 'model'; plant 'mujoco' "
                    f"steps MuJoCo's RK4 at the scenario's step (allowed: {name}="
                    f"{getattr(default, name)!r}, or plant 'model')"
                )
    if importlib.util.find_spec("mujoco") is None:
        raise InputError("plant 'mujoco' needs MuJoCo, which is not installed: pip install mujoco")
    if not sc.as_torques:
        raise InputError(
            f"scenario {sc.name!r}: friction.enters and disturbance.enters other than 'torque' "
            "apply to plant 'model'; MuJoCo's model applies them as joint torques"
        )
    if not sc.hardware.ideal:
        raise InputError(
            f"scenario {sc.name!r}: [sampling], [sensors] and [actuator] apply to plant 'model'; "
            "MuJoCo's loop runs the ideal controller"
        )


def _labels(ctrl: Controller, sc: Scenario) -> dict:
    return {"controller": ctrl.name, "surface": ctrl.surface, "scenario": sc.name,
            "varpi": ctrl.lyapunov_varpi, "plant": "model"}  # fmt: skip


def run_provenance(
    controller: Controller,
    scenario: Scenario,
    integration: Integration,
    plant: str = "model",
    path: Trajectory | None = None,
) -> dict:
    """Everything a run of :func:`run_experiment` is made from, JSON-ready (see :func:`rerun`).

    Parameters
    ----------
    controller : Controller
        The controller, with every parameter after overrides.
    scenario : Scenario
        The resolved scenario (its horizon and step included).
    integration : Integration
        The resolved integration settings (``dt`` set).
    plant : {"model", "mujoco"}
        Which plant ran.
    path : Trajectory, optional
        The desired path the run follows, where the caller has set the run up already
        (default: the scenario's, resolved against its mechanism).

    Returns
    -------
    dict
        Package and library versions, the git commit when run from a checkout, and
        ``controller``, ``scenario``, ``integration``, ``plant``, ``mechanism`` and ``path``
        (the desired path followed: the scenario's, or the default it gives none).
    """
    if path is None:
        from .run_setup import run_setup

        path = run_setup(scenario).path
    mechanism = scenario_mechanism(scenario)
    law = law_source_record(controller)
    return {
        **software(),
        "controller": controller_record(controller),
        # A user's law's code as it was (its file and digest): a re-run of changed code says so.
        **({} if law is None else {"law_source": law}),
        "scenario": scenario_record(scenario),
        "integration": to_record(integration),
        "plant": plant,
        # The description as it was: a file that changes afterwards cannot silently re-run.
        "mechanism": {"name": mechanism.name, "source": mechanism.source, "text": mechanism.text},
        # What was tracked, said where the scenario does not say it (a default path).
        "path": to_record(path),
    }


def rerun(
    provenance: dict, *, functions: dict | None = None, allow_import: ImportPolicy = False
) -> SimulationResult:
    """Run again the experiment a result's ``provenance`` describes.

    With the same software, the result equals the original bit for bit (tested).

    Parameters
    ----------
    provenance : dict
        ``SimulationResult.provenance``, or the ``provenance`` of ``simulate --out``'s
        ``summary.json``.
    functions : dict, optional
        The generated five-bar functions (loaded from the cache when omitted).
    allow_import : bool or collection of str
        The modules a user controller's ``package.module:Class`` in the record may import
        (:func:`~fivebar_smc.toolbox.controllers.controller_classes`); none by default: a
        provenance is data, often from someone else's file.

    Returns
    -------
    SimulationResult
        Divergence is returned, not raised.

    Raises
    ------
    InputError
        A provenance that is incomplete or names an unknown controller, key or value.
    """
    controller, scenario, integration, plant = parts_of(provenance, allow_import)
    return run_experiment(controller, scenario, integration=integration, plant=plant,
                          on_divergence="return", functions=functions)  # fmt: skip


def parts_of(
    provenance: dict, allow_import: ImportPolicy = False
) -> tuple[Controller, Scenario, Integration, str]:
    """The controller, scenario, integration settings and plant a ``provenance`` names.

    Parameters
    ----------
    provenance : dict
        As :func:`run_provenance` made it.
    allow_import : bool or collection of str
        As for :func:`rerun`.

    Raises
    ------
    InputError
        A provenance that is incomplete or names an unknown controller, key or value.
    """
    if not isinstance(provenance, dict):
        raise InputError(f"provenance={provenance!r}: needs a table")
    missing = [k for k in ("controller", "scenario", "integration", "plant") if k not in provenance]
    if missing:
        raise InputError(
            f"provenance: missing {', '.join(missing)}; not a record of run_experiment"
        )
    scenario = _with_recorded_mechanism(scenario_from_record(provenance["scenario"]),
                                        provenance.get("mechanism"))  # fmt: skip
    controller = controller_from_record(provenance["controller"], allow_import)
    _check_recorded_law(controller, provenance.get("law_source"))
    return (
        controller,
        scenario,
        from_record(Integration, provenance["integration"], "integration."),
        provenance["plant"],
    )


class RecordedLawWarning(UserWarning):
    """A re-run found a user's law whose code differs from the one its record names."""


def _check_recorded_law(controller: Controller, recorded: object) -> None:
    """Warn (:class:`RecordedLawWarning`) where the law's code here is not the code the run
    was made with (``provenance.law_source``: its file and digest): the record holds no code
    (files are data), so the re-run is made with this code, and its result may differ."""
    if not isinstance(recorded, dict) or recorded.get("sha256") is None:
        return
    now = law_source_record(controller)
    if now is None or now.get("sha256") != recorded["sha256"]:
        where = (now or {}).get("file") or "this process"
        warnings.warn(f"law {controller_record(controller)['name']!r}: its code here ({where}) "
                      f"differs from the code the run was made with ({recorded.get('file')}, "
                      f"sha256 {recorded['sha256'][:12]}); the re-run runs the code here",
                      RecordedLawWarning, stacklevel=4)  # fmt: skip


class RecordedMechanismWarning(UserWarning):
    """A re-run found a description of the mechanism's name that differs from its record's."""


def _with_recorded_mechanism(scenario: Scenario, recorded: object) -> Scenario:
    """``scenario`` on the description text its record holds (``provenance.mechanism``): from
    any folder, whatever is there now. Where a description of that name can be read here and
    differs, a :class:`RecordedMechanismWarning` says so (the record's text runs)."""
    from ..dynamics.mechanism import load_mechanism

    if not isinstance(recorded, dict) or scenario.mechanism_text is not None:
        return scenario
    text = recorded.get("text")
    if not isinstance(text, str):
        raise InputError("provenance.mechanism.text: needs the description's TOML text")
    try:
        found = load_mechanism(scenario.mechanism)
    except InputError:
        found = None  # not readable here (another folder or machine): the record's text runs
    if found is not None and found.text == text:
        return scenario
    if found is not None:
        # Which file was compared: a relative name is read from the current folder.
        where = Path(found.source).resolve() if found.source.endswith(".toml") else found.source
        warnings.warn(f"mechanism {scenario.mechanism!r}: the description here ({where}) "
                      "differs from the one the run was made with; running the recorded text "
                      "(provenance.mechanism)", RecordedMechanismWarning, stacklevel=3)  # fmt: skip
    return replace(scenario, mechanism_text=text)


def scenario_loop(
    controller: Controller,
    sc: Scenario,
    functions: dict | None = None,
    names: tuple[str, ...] = (),
    tuned: tuple[str, ...] = (),
) -> ClosedLoop | SampledLoop:
    """The closed loop of ``controller`` on the scenario's mechanism, tracking its path
    (the loop :func:`run_experiment` simulates; the path is not validated here): the
    continuous one, or the sampled-data one when the scenario's hardware is not ideal
    (then ``names`` are the signals it outputs; a continuous loop picks them at its rollout).
    The gains ``tuned`` are runtime parameters, the last entries of ``p``."""
    from .closed_loop import build_closed_loop
    from .run_setup import run_setup
    from .sampled_loop import build_sampled_loop

    setup = run_setup(sc, functions)
    parts = (setup.plant(), for_joints(controller, setup.n), setup.model())
    if sc.hardware.ideal:
        return build_closed_loop(*parts, trajectory=setup.trajectory, tuned=tuned)
    return build_sampled_loop(*parts, trajectory=setup.trajectory, hardware=sc.hardware,
                              dt=sc.dt_s, names=names, tuned=tuned)  # fmt: skip


def batch_inputs(
    controller: Controller,
    scenarios: list[Scenario],
    functions: dict,
    loop: ClosedLoop | SampledLoop | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Initial states and parameter vectors of ``scenarios`` as columns, for a mapped rollout
    of ``loop`` (default: the continuous loop's layout).

    Raises
    ------
    InputError
        A scenario's initial position is unreachable or singular.
    """
    from .run_setup import run_setup

    x0s, ps = [], []
    for sc in scenarios:
        setup = run_setup(sc, functions)
        try:
            theta0, dtheta0 = setup.initial_state()
        except InputError as exc:
            raise InputError(f"{sc.name}: {exc}") from None
        plant, model = setup.plant_values(), setup.model_values()
        if loop is None:
            x0s.append(np.concatenate([theta0, dtheta0, controller.initial_state(setup.n)]))
            ps.append(np.concatenate([plant, model]))
        else:
            x0s.append(loop.initial_state(controller, theta0, dtheta0))
            ps.append(loop.parameters(plant, model, sc.hardware))
    return np.array(x0s).T, np.array(ps).T


def run_batch(
    controller: Controller | str,
    scenarios: list[Scenario],
    *,
    surface: str | None = None,
    threads: int | None = None,
    functions: dict | None = None,
) -> list[SimulationResult]:
    """Simulate one controller on many scenarios at once (compiled rollouts on threads).

    The scenarios may differ in everything the rollout takes as parameters (masses,
    inertias, centre-of-mass distances, the controllers' model, friction and
    disturbance values, the initial state), not in its structure (circle, friction
    model, lengths, horizon, step). Each result is bit-for-bit what
    :func:`run_experiment` gives for that scenario. Divergence is returned, not raised.

    Parameters
    ----------
    controller : Controller or str
        A controller object, or a name for
        :func:`~fivebar_smc.toolbox.controllers.make_controller`.
    scenarios : list of Scenario or str
        At least one (scenarios, built-in names or TOML paths); all of one structure.
    surface : {"printed", "full-order"}, optional
        With a controller name: the IFOTSMC surface.
    threads : int, optional
        Worker threads (default: the number of CPU cores).
    functions : dict, optional
        The generated five-bar functions (loaded from the cache when omitted).

    Returns
    -------
    list of SimulationResult
        One per scenario, in order, each with the provenance :func:`run_experiment` gives it.
    """
    from .run_setup import check_path, run_identity, run_setup
    from .simulation import loop_and_rollout

    if isinstance(scenarios, str | Scenario) or not scenarios:
        raise InputError(f"run_batch: scenarios={scenarios!r}: needs a list of at least one "
                         "scenario (a Scenario, a name or a FILE.toml)")  # fmt: skip
    scenarios = [as_scenario(sc) for sc in scenarios]
    worker_threads(threads, len(scenarios))  # a bad count refused before anything is built
    shapes = {run_identity(sc).batch() for sc in scenarios}
    if len(shapes) != 1:
        raise InputError(
            "run_batch: the scenarios differ in mechanism, path, friction model, lengths, hardware, "
            "horizon or step"
        )
    ctrl = as_controller(controller, surface)
    first = scenarios[0]
    setup = run_setup(first, functions)
    functions, ctrl = setup.functions, for_joints(ctrl, setup.n)
    check_path(setup, setup.trajectory, first.duration_s, first.dt_s)
    integration = Integration(dt=first.dt_s)  # every scenario's: one structure, one step
    loop, rollout = loop_and_rollout(
        setup.plant(), ctrl, setup.model(),
        trajectory=setup.trajectory, steps=first.loop_steps, integration=integration,
        hardware=first.hardware, cache_key=setup.identity.loop(ctrl),
    )  # fmt: skip
    inputs = loop.inputs(first.loop_steps, first.dt_s)
    x0s, ps = batch_inputs(ctrl, scenarios, functions, loop)
    outs = rollout.batch(
        [(x0s[:, k], ps[:, k], *inputs.args) for k in range(len(scenarios))], threads
    )
    times, n, tolerance = inputs.times, loop.n, setup.plant().margin_tolerance
    results = []
    for sc, (xs, ys) in zip(scenarios, outs, strict=True):
        signals = {**inputs.desired, **loop.split(ys)}
        labels = {**_labels(ctrl, sc),
                  "provenance": run_provenance(ctrl, sc, integration, "model", setup.path)}  # fmt: skip
        r = SimulationResult.from_arrays(
            times, xs[:n].T, xs[n : 2 * n].T, signals, n, labels, "rk4", 0.0
        )
        results.append(check_divergence(r, xs, signals, tolerance, "return"))
    return results
