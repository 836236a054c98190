"""The paper's experiment: one controller on the five-bar of a scenario.

>>> from toolbox.experiment import run_experiment
>>> result = run_experiment("ifotsmc", "nominal", duration=0.1)
>>> result.t[-1]
0.1
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from toolbox.controllers import Controller, make_controller
from toolbox.errors import ComputationError, InputError
from toolbox.five_bar_model import FiveBarModel, load_functions
from toolbox.plant import five_bar_control_model, five_bar_plant
from toolbox.result import SimulationResult
from toolbox.scenario import Scenario, load_scenario
from toolbox.simulation import simulate
from toolbox.trajectory import circle_trajectory, validate_five_bar_path

PLANTS = ("model", "mujoco")


def run_experiment(
    controller: Controller | str,
    scenario: Scenario | str = "paper",
    surface: str | None = None,
    duration: float | None = None,
    dt: float | None = None,
    integrator: str = "rk4",
    rtol: float = 1e-8,
    atol: float = 1e-10,
    on_divergence: str = "raise",
    functions: dict | None = None,
    plant: str = "model",
) -> SimulationResult:
    """Simulate ``controller`` tracking the scenario's circle.

    Parameters
    ----------
    controller : Controller or str
        A controller object, or a name for :func:`toolbox.controllers.make_controller`.
    scenario : Scenario or str
        A scenario, a built-in name or a TOML path (default ``"paper"``).
    surface : {"printed", "full-order"}, optional
        With a controller name: the IFOTSMC surface.
    duration, dt : float, optional
        Override the scenario's horizon and step.
    integrator, rtol, atol, on_divergence
        See :func:`toolbox.simulation.simulate`.
    functions : dict, optional
        The generated five-bar functions (loaded from the cache when omitted).
    plant : {"model", "mujoco"}
        Our derived dynamics integrated by CasADi, or the five-bar built in MuJoCo
        with the controller sampled at the step (``toolbox.mujoco_closed_loop``).

    Raises
    ------
    InputError
        Bad controller, scenario or path (the path is checked before the run).
    SimulationDivergedError
        With ``on_divergence="raise"``, where the run stops being valid.
    """
    if plant not in PLANTS:
        raise InputError(f"plant {plant!r}: allowed {', '.join(PLANTS)}")
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    changes = {k: v for k, v in (("duration_s", duration), ("dt_s", dt)) if v is not None}
    if changes:
        sc = replace(sc, **changes)
    ctrl = (
        make_controller(controller, surface=surface) if isinstance(controller, str) else controller
    )
    functions = functions or load_functions()
    p_true = sc.plant.vector()
    trajectory = circle_trajectory(sc.circle, functions, p_true)
    validate_five_bar_path(trajectory, functions, p_true, sc.duration_s, sc.dt_s)
    try:
        theta0 = FiveBarModel(sc.plant, functions).ik(sc.initial_position_m)
    except ComputationError as exc:
        raise InputError(f"initial_position_m={list(sc.initial_position_m)!r}: {exc}") from None
    if plant == "mujoco":
        from toolbox.mujoco_closed_loop import simulate_mujoco

        return simulate_mujoco(sc, ctrl, trajectory, functions, theta0, on_divergence=on_divergence)
    x0 = np.concatenate([theta0, sc.initial_velocity_rad_s])
    lengths = tuple(p_true[:5])
    return simulate(
        five_bar_plant(sc, functions),
        ctrl,
        five_bar_control_model(sc, functions),
        trajectory,
        x0,
        sc.duration_s,
        sc.dt_s,
        integrator=integrator,
        rtol=rtol,
        atol=atol,
        on_divergence=on_divergence,
        labels={
            "controller": ctrl.name,
            "surface": ctrl.surface,
            "scenario": sc.name,
            "varpi": ctrl.lyapunov_varpi,
            "plant": "model",
        },
        cache_key=("five-bar", ctrl, sc.circle, sc.friction.model, lengths),
    )
