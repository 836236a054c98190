"""The closed loop against the mechanism built in MuJoCo (``--plant mujoco``).

The paper's plant was a SimMechanics multibody model, separate from the
controller's equations; this backend offers the same separation. MuJoCo
integrates the plant (its RK4 at the step ``dt``, loops closed by equality
constraints, gravity as the description says; the five-bar's hand-written model,
any other mechanism's generated from its description). The controller is sampled at the step with a
zero-order hold, like a digital controller:

1. measure ``theta``, ``dtheta`` from MuJoCo's state at ``t_k``;
2. ``u_k`` from the controller's states ``z_k``;
3. apply ``u_k + d(t_k) - f(dtheta_k)`` as joint torques; MuJoCo's forward
   dynamics give the acceleration the full-order surfaces need;
4. ``z_{k+1} = z_k + dt * z_dot_k`` (forward Euler), then one MuJoCo step with the
   torques held.
"""

from __future__ import annotations

import time

import casadi as ca
import numpy as np

from ..codegen.buffered_call import BufferedCall
from ..controllers.base import Controller
from ..dynamics.model import SINGULARITY_TOLERANCE
from ..dynamics.mujoco_mechanism import described_mujoco
from ..dynamics.mujoco_model import MujocoFiveBar, routed_warnings
from .closed_loop import SIGNALS, SampledController, sampled_controller
from .plant import disturbance_torque, environment_values, friction_torque
from .prepared_run import check_divergence
from .result import SimulationResult
from .run_setup import RunSetup
from .scenario import Scenario


def _environment(scenario: Scenario, n: int) -> ca.Function:
    """``(t, dtheta) -> d(t) - f(dtheta)``, the torques the world adds to the control."""
    t, w = ca.SX.sym("t"), ca.SX.sym("w", n)
    env = ca.DM(environment_values(scenario, n))
    world = disturbance_torque(t, env) - friction_torque(scenario.friction, w, env)
    return ca.Function("environment", [t, w], [world])


def _step_functions(
    setup: RunSetup, sc: SampledController, scenario: Scenario, n: int
) -> tuple[BufferedCall, BufferedCall, int]:
    """What the loop evaluates each step, as two calls on buffers (:class:`BufferedCall`: a
    call's conversions, not its arithmetic, are the cost, about 4 µs a call):

    * ``before`` ``(t, x, z) -> (margin, u, tau)``: the plant's own singularity measure at
      ``theta`` (its parameters bound: where the CasADi path stops too), the law's torque
      and the torque applied, ``u + d(t) - f(dtheta)``;
    * ``rates`` ``(t, x, z, ddtheta) -> (packed,)``: the outputs of ``sc.rates`` (``z_dot``
      and the law's signals) stacked, given MuJoCo's acceleration under ``tau``;

    and the length of ``packed``."""
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 2 * n)
    z, dd = ca.SX.sym("z", sc.n_states), ca.SX.sym("ddtheta", n)
    plant = setup.plant()
    margin = ca.substitute(plant.margin(x[:n]), plant.parameters, ca.DM(plant.values))
    u = sc.u(t, x, z)
    tau = u + _environment(scenario, n)(t, x[n:])
    before = ca.Function("before_step", [t, x, z], [margin, u, tau])
    packed = ca.vertcat(*sc.rates(t, x, z, dd))
    rates = ca.Function("law_rates", [t, x, z, dd], [packed])
    return BufferedCall(before), BufferedCall(rates), packed.numel()


class _FiveBarPlant:
    """The five-bar's hand-written MuJoCo model, read as the loop reads any plant."""

    def __init__(self, setup: RunSetup, dt: float) -> None:
        self.mj = MujocoFiveBar(setup.scenario.plant, timestep=dt)
        self._tip = self.mj.model.site("tip1").id

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        active = list(MujocoFiveBar.ACTIVE)
        return self.mj.data.qpos[active], self.mj.data.qvel[active]

    def position(self, theta: np.ndarray) -> np.ndarray:
        return self.mj.data.site_xpos[self._tip][:2]


class _DescribedPlant:
    """A described mechanism's MuJoCo model (generated from its description, cached)."""

    def __init__(self, setup: RunSetup, dt: float) -> None:
        m = setup.mechanism
        values = dict(zip(m.parameter_names, setup.p_true, strict=True))
        # From its cached layout: the description is parsed (sympy) only for the first run.
        self.mj = described_mujoco(m, values, timestep=dt)
        # Called every step: on buffers, not through casadi.DM (see BufferedCall).
        self._fk, self._p = BufferedCall(setup.functions["fk"]), setup.p_true

    def measure(self) -> tuple[np.ndarray, np.ndarray]:
        q, dq = self.mj.state()
        return q[self.mj.active], dq[self.mj.active]

    def position(self, theta: np.ndarray) -> np.ndarray:
        return self._fk(theta, self._p)[0][:2].copy()


#: The MuJoCo model of each kind a mechanism names
#: (:attr:`~fivebar_smc.toolbox.dynamics.mechanism.Implementation.mujoco`).
_PLANTS = {"five-bar": _FiveBarPlant, "described": _DescribedPlant}


def simulate_mujoco(
    setup: RunSetup,
    controller: Controller,
    theta0: np.ndarray,
    dtheta0: np.ndarray,
    on_divergence: str = "raise",
) -> SimulationResult:
    """Run ``controller`` on the MuJoCo model of ``setup``'s mechanism; see the module docstring.

    Parameters
    ----------
    setup : RunSetup
        The scenario resolved against its mechanism (functions, true parameters, path).
    controller : Controller
        The control law, for the mechanism's joints.
    theta0, dtheta0 : ndarray, shape (n,)
        The initial actuated angles (rad) and rates (rad/s).
    on_divergence : {"raise", "return"}
        See :func:`~fivebar_smc.toolbox.sim.simulation.simulate`.
    """
    scenario, functions, p, n = setup.scenario, setup.functions, setup.p_true, setup.n
    dt, steps = scenario.dt_s, scenario.steps
    plant = _PLANTS[setup.mechanism.implementation.mujoco](setup, dt)
    mj = plant.mj
    sc = sampled_controller(controller, setup.model(), setup.trajectory, n)
    passive0 = np.array(functions["fk"](theta0, p)[1]).ravel()
    mj.set_active_state(theta0, np.asarray(dtheta0, float), passive0)
    z = controller.initial_state(n)
    times = dt * np.arange(steps + 1)
    xs = np.full((2 * n + sc.n_states, steps + 1), np.nan)
    cols = {k: np.full((steps + 1, w), np.nan) for k, w in
            (("u", n), ("ddtheta", n), ("s", n), ("u_sw", n), ("F_hat", n), ("Pi_hat", n), ("theta_hat_norm", 1),
             ("theta_d", n), ("dtheta_d", n), ("ddtheta_d", n), ("P_d", 2), ("P", 2))}  # fmt: skip
    margin = np.full(steps + 1, np.nan)
    before, rates, packed_rows = _step_functions(setup, sc, scenario, n)
    packed = np.full((steps + 1, packed_rows), np.nan)  # z_dot and the law's signals, a row a step
    start = time.perf_counter()
    with routed_warnings():  # instability is detected below, not logged to a file
        for k, t in enumerate(times):
            x = np.concatenate(plant.measure())
            margin_k, u, tau = before(t, x, z)
            margin[k] = margin_k[0]
            if mj.unstable() or not np.isfinite(x).all() or not np.isfinite(z).all():
                break  # MuJoCo resets its state on instability: nothing after this is the run
            if not margin[k] >= SINGULARITY_TOLERANCE:
                xs[:, k] = np.concatenate([x, z])
                break  # left the workspace: stop here, as the CasADi path does
            ddtheta = mj.soft_acceleration(tau)  # also leaves qfrc_applied = tau for the step
            packed[k] = rates(t, x, z, ddtheta)[0]
            xs[:, k] = np.concatenate([x, z])
            cols["u"][k], cols["ddtheta"][k], cols["P"][k] = u, ddtheta, plant.position(x[:n])
            if k == steps:
                break
            z = z + dt * packed[k, : sc.n_states]
            mj.step()
    wall = time.perf_counter() - start
    offset = 0
    for j, name in enumerate(sc.rates.name_out()):  # z_dot, then the law's signals
        width = sc.rates.numel_out(j)
        if j:
            cols[name] = packed[:, offset : offset + width]
        offset += width
    signals = {**cols, "margin": margin[:, None]}
    signals = {k: signals[k] for k in SIGNALS}
    labels = {"controller": controller.name, "surface": controller.surface, "scenario": scenario.name,
              "varpi": controller.lyapunov_varpi, "plant": "mujoco"}  # fmt: skip
    result = SimulationResult.from_arrays(
        times, xs[:n].T, xs[n : 2 * n].T, signals, n, labels, "mujoco-rk4", wall
    )
    return check_divergence(result, xs, signals, SINGULARITY_TOLERANCE, on_divergence)
