"""The closed loop as CasADi functions, and the graphs that integrate it (DESIGN §6).

The plant state ``(theta, dtheta)`` and the controller's states form one ODE.
Its right-hand side is built once in CasADi symbols: the controller's torque
``u`` comes from the states alone, the plant's acceleration under ``u`` follows,
and the controller's state derivatives use that acceleration (the full-order
surfaces need the acceleration error), so there is no algebraic loop.

:func:`rk4_step` is one fixed-step classical Runge-Kutta step of it;
:func:`rollout_function` the whole horizon as one CasADi function (a
``mapaccum`` of that step, or a SUNDIALS integrator), which
:mod:`fivebar_smc.toolbox.codegen.rollout` runs compiled or in the virtual machine.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import ClassVar

import casadi as ca
import numpy as np

from ..codegen.rollout import FixedStep, fixed_step_rollout, sample_times
from ..controllers.base import ControlContext, Controller, for_joints
from ..controllers.gains import gain_values, symbolic_gains
from ..controllers.model import ControlModel
from ..errors import FivebarError, InputError
from ..storage.memo import by_identity, memo
from .integration import MAX_SOLVER_STEPS, Integration
from .joint_trajectory import JointTrajectory, stage_reference
from .plant import Plant

_STEPS = memo("RK4 steps of built loops", 32)


class BindsStructure:
    """What both loops share: a built loop binds its ``bound`` entries of ``p`` to the
    values it was built with (its ``parameter_values``); the gains it was built to take at
    runtime (``tuned``) are the last entries of ``p``."""

    bound: tuple[int, ...]
    parameter_values: np.ndarray
    tuned: tuple[str, ...]

    def binds(self, p: np.ndarray) -> bool:
        """Whether ``p`` agrees with the built loop in every bound entry."""
        idx = list(self.bound)
        return bool(np.array_equal(np.asarray(p, float)[idx], self.parameter_values[idx]))

    @property
    def gain_slice(self) -> slice:
        """Where the runtime gains ``tuned`` sit in ``p`` (empty without them)."""
        n = len(self.parameter_values)
        return slice(n - len(self.tuned), n)

    def with_default_gains(self, p: np.ndarray) -> np.ndarray:
        """``p`` without its gains, completed with the gains the loop was built from."""
        return np.concatenate([p, self.parameter_values[self.gain_slice]])


def runtime_gains(
    controller: Controller, tuned: tuple[str, ...]
) -> tuple[Controller, ca.SX, np.ndarray]:
    """The law to build with the gains ``tuned`` as symbols, the symbols and their values
    (:func:`~fivebar_smc.toolbox.controllers.gains.symbolic_gains`); without ``tuned`` the
    controller itself and no symbols."""
    if not tuned:
        return controller, ca.SX(0, 1), np.zeros(0)
    law, symbols = symbolic_gains(controller, tuned)
    return law, symbols, gain_values(controller, tuned)


def structural_entries(plant: Plant, model: ControlModel) -> list[int]:
    """Entries of ``p = (plant parameters, model parameters)`` a built loop binds: the
    plant's and the model's ``structural`` ones (the link lengths)."""
    return [*plant.structural, *(len(plant.values) + i for i in model.structural)]


def bind_structural(exprs: list, p: ca.SX, values: np.ndarray, fixed: list[int]) -> list:
    """``exprs`` with the entries ``fixed`` of the symbol ``p`` replaced by their ``values``."""
    if not fixed:
        return exprs
    return ca.substitute(exprs, [p[i] for i in fixed], [ca.SX(values[i]) for i in fixed])


#: What every law reports, in order (:meth:`~fivebar_smc.toolbox.controllers.base.Controller.update`).
LAW_SIGNALS = ("s", "u_sw", "F_hat", "Pi_hat", "theta_hat_norm")


#: The signals a law must report: the sliding variable (what reaching times, the Lyapunov
#: function and the report's phase portraits read); the others are NaN where absent.
REQUIRED_SIGNALS = ("s",)


def law_signals(signals: dict, n: int, law: str = "the law") -> list[ca.SX]:
    """A law's signals in the order of :data:`LAW_SIGNALS`; NaN where it has none (a law
    without a switching term, an adaptive gain or a network).

    Raises
    ------
    InputError
        ``law`` omits a signal of :data:`REQUIRED_SIGNALS`, or gives one of another size
        than ``n`` (``theta_hat_norm``: 1), naming it.
    """
    missing = [k for k in REQUIRED_SIGNALS if k not in signals]
    if missing:
        raise InputError(f"controller {law!r}: update() returns no signal {missing[0]!r} "
                         f"(required: {', '.join(REQUIRED_SIGNALS)}; optional: "
                         f"{', '.join(k for k in LAW_SIGNALS if k not in REQUIRED_SIGNALS)})")  # fmt: skip
    nan = ca.SX(np.nan)
    absent = {"u_sw": ca.repmat(nan, n, 1), "F_hat": ca.repmat(nan, n, 1),
              "Pi_hat": ca.repmat(nan, n, 1), "theta_hat_norm": nan}  # fmt: skip
    out = []
    for k in LAW_SIGNALS:
        value = signals[k] if k in signals else absent[k]
        size = 1 if k == "theta_hat_norm" else n
        if value.numel() != size:
            raise InputError(f"controller {law!r}: signal {k!r} has {value.numel()} entries, "
                             f"not {size}")  # fmt: skip
        out.append(value)
    return out


def _laws_call(controller: Controller, name: str, method: str, *args):
    """``controller.method(*args)``; an exception raised in a user's law (a class defined
    outside this package) is an :class:`InputError` naming the law, the class and the method,
    not an internal error of the toolbox."""
    try:
        return getattr(controller, method)(*args)
    except FivebarError:
        raise
    except Exception as exc:
        cls = type(controller)
        if cls.__module__.partition(".")[0] == __name__.partition(".")[0]:
            raise  # a built-in law's failure is the toolbox's own
        raise InputError(f"controller {name!r} ({cls.__module__}:{cls.__qualname__}): its "
                         f"{method}() raised {type(exc).__name__}: {exc}") from exc  # fmt: skip


def checked_law(
    controller: Controller, ctx: ControlContext, n: int, acceleration
) -> tuple[ca.SX, ca.SX, ca.SX, dict]:
    """``(u, ddtheta, zdot, signals)`` of ``controller`` in ``ctx``, with ``ddtheta =
    acceleration(u)``, checked where a user's law could go wrong: the torque's size, the state
    derivatives' size and the signals (:func:`law_signals`).

    Raises
    ------
    InputError
        Naming the controller and what is wrong, at build time.
    """
    name = getattr(controller, "name", type(controller).__name__)
    u = _laws_call(controller, name, "control", ctx)
    if u.numel() != n:
        raise InputError(f"controller {name!r}: control() returns {u.numel()} torques, not {n}")
    ddtheta = acceleration(u)
    zdot, signals = _laws_call(controller, name, "update", ctx, u, ddtheta)
    if zdot.numel() != ctx.z.numel():
        raise InputError(f"controller {name!r}: update() returns {zdot.numel()} state "
                         f"derivatives for its {ctx.z.numel()} states (state_sizes)")  # fmt: skip
    return u, ddtheta, zdot, dict(zip(LAW_SIGNALS, law_signals(signals, n, name), strict=True))


def plant_signals(plant: Plant, theta: ca.SX) -> dict[str, ca.SX]:
    """The end-effector position ``P`` (NaN without one) and the singularity ``margin``."""
    return {
        "P": plant.end_effector(theta) if plant.end_effector else ca.repmat(ca.SX(np.nan), 2, 1),
        "margin": plant.margin(theta) if plant.margin else ca.SX(np.inf),
    }


@dataclass(frozen=True)
class LoopInputs:
    """What a rollout of ``steps`` steps reads besides the initial state and the parameters.

    Attributes
    ----------
    args : tuple of ndarray
        ``(ref, ref_end)``: the per-step inputs (columns) and the last sample's.
    desired : dict of str -> ndarray
        The desired path at the samples (``theta_d``, ``dtheta_d``, ``ddtheta_d``, ``P_d``).
    times : ndarray, shape (steps + 1,)
        The sample times (s).
    """

    args: tuple[np.ndarray, np.ndarray]
    desired: dict[str, np.ndarray]
    times: np.ndarray


@dataclass(frozen=True)
class ClosedLoop(BindsStructure):
    """The closed loop as CasADi functions.

    The desired path enters as data: ``r = (theta_d, dtheta_d, ddtheta_d)`` at
    the time of the call, sampled beforehand (:func:`fivebar_smc.toolbox.sim.joint_trajectory.stage_reference`).

    Attributes
    ----------
    rhs_ref : casadi.Function
        ``(t, x, p, r) -> xdot``; ``x = (theta, dtheta, controller states)``,
        ``p = (plant parameters, model parameters)``.
    rhs : casadi.Function
        ``(t, x, p) -> xdot`` with ``r`` from the trajectory (for variable-step solvers).
    outputs : casadi.Function
        ``(t, x, p, r) -> named signals`` (see :data:`LOOP_SIGNALS`).
    trajectory : JointTrajectory
        The desired path.
    n : int
        Joints.
    parameter_values : ndarray
        Values of ``p``.
    n_states : int
        Size of ``x``.
    bound : tuple of int
        Entries of ``p`` bound to their values when the loop was built (the plant's
        and the model's ``structural`` parameters); the functions ignore them in ``p``.
    tuned : tuple of str
        The controller's gains that are runtime parameters, the last entries of ``p``
        (:attr:`gain_slice`); empty: every gain is a constant of the built functions.
    """

    rhs_ref: ca.Function
    rhs: ca.Function
    outputs: ca.Function
    trajectory: JointTrajectory
    n: int
    parameter_values: np.ndarray
    n_states: int
    bound: tuple[int, ...] = ()
    tuned: tuple[str, ...] = ()

    #: The loop also runs under a variable-step solver (:func:`rollout_function`).
    always_fixed_step: ClassVar[bool] = False

    def fixed_step(self, dt: float, names: tuple[str, ...] = ()) -> FixedStep:
        """One RK4 step of ``dt`` (s) keeping the outputs ``names`` (:func:`rk4_step`), built once
        a process for each (loop, dt, names), so every horizon reuses one compiled library."""
        return by_identity(_STEPS, self, (dt, names), lambda: FixedStep(
            rk4_step(self, dt, names), self.stacked_outputs(names, "final_outputs"), dt))  # fmt: skip

    def initial_state(self, controller: Controller, theta0, dtheta0) -> np.ndarray:
        """``x`` at ``t = 0``: the plant at ``(theta0, dtheta0)`` (rad, rad/s), the law at its
        initial state."""
        return np.concatenate(
            [
                np.asarray(theta0, float),
                np.asarray(dtheta0, float),
                controller.initial_state(self.n),
            ]
        )

    def parameters(self, plant_values, model_values, hardware=None) -> np.ndarray:
        """``p`` of one run: the plant's values, then the model's, then the built gains
        (``hardware`` is unused: the continuous loop has none)."""
        return self.with_default_gains(np.concatenate([plant_values, model_values]))

    def inputs(self, steps: int, dt: float, hardware=None) -> LoopInputs:
        """The desired path at the RK4 stages of ``steps`` steps of ``dt`` (s)
        (:func:`~fivebar_smc.toolbox.sim.joint_trajectory.stage_reference`, not copied;
        ``hardware`` is unused)."""
        reference = stage_reference(self.trajectory, steps, dt)
        return LoopInputs((reference.per_step.T, reference.end), reference.samples,
                          sample_times(steps, dt))  # fmt: skip

    def stacked_outputs(
        self, names: tuple[str, ...] = (), name: str = "stacked_outputs"
    ) -> ca.Function:
        """``(t, x, p, r) -> y``: the signals ``names`` (default all of :data:`LOOP_SIGNALS`)
        in one column, as a function called ``name``."""
        names = names or LOOP_SIGNALS
        t, x, p, r = (
            ca.SX.sym("t"),
            ca.SX.sym("x", self.n_states),
            ca.SX.sym("p", len(self.parameter_values)),
            ca.SX.sym("r", 3 * self.n),
        )
        outs = dict(zip(LOOP_SIGNALS, self.outputs(t, x, p, r), strict=True))
        stacked = ca.vertcat(*[outs[k] for k in names])
        return ca.Function(name, [t, x, p, r], [stacked], ["t", "x", "p", "r"], ["y"])

    def split(self, y: np.ndarray, names: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
        """Stacked outputs (rows: signals, columns: samples) -> ``{signal: (samples, size)}``."""
        out, k = {}, 0
        for name in names or LOOP_SIGNALS:
            size = self._sizes[name]
            out[name] = y[k : k + size].T
            k += size
        return out

    @functools.cached_property
    def _sizes(self) -> dict[str, int]:
        """Entries of each of :data:`LOOP_SIGNALS` (asked of CasADi once, not every run)."""
        return {name: self.outputs.numel_out(i) for i, name in enumerate(LOOP_SIGNALS)}


#: Output signals of every closed loop, in order; absent ones are NaN.
SIGNALS = ("theta_d", "dtheta_d", "ddtheta_d", "P", "P_d", "u", "ddtheta", "s", "u_sw", "F_hat",
           "Pi_hat", "theta_hat_norm", "margin")  # fmt: skip
#: The signals that come from the desired path, not from the loop.
REFERENCE_SIGNALS = ("theta_d", "dtheta_d", "ddtheta_d", "P_d")
#: The signals a rollout computes.
LOOP_SIGNALS = tuple(k for k in SIGNALS if k not in REFERENCE_SIGNALS)


def build_closed_loop(
    plant: Plant,
    controller: Controller,
    model: ControlModel,
    *,
    trajectory: JointTrajectory,
    tuned: tuple[str, ...] = (),
) -> ClosedLoop:
    """Assemble the closed-loop ODE and its output signals.

    The plant's and the model's ``structural`` parameters (the link lengths) are
    bound to their values here, so the kinematics they share are computed once.

    Parameters
    ----------
    plant : Plant
        The true dynamics the controller acts on.
    controller : Controller
        The control law.
    model : ControlModel
        What the controller believes about the plant.
    trajectory : JointTrajectory
        The desired path.
    tuned : tuple of str
        Gains of ``controller`` to take at runtime, after the plant's and the model's
        parameters in ``p`` (default none: the gains are constants of the functions).

    Returns
    -------
    ClosedLoop
    """
    n = plant.n
    controller, gains, gain_defaults = runtime_gains(for_joints(controller, n), tuned)
    nz = sum(controller.state_sizes(n).values())
    t = ca.SX.sym("t")
    x = ca.SX.sym("x", 2 * n + nz)
    r = ca.SX.sym("r", 3 * n)
    theta, dtheta, z = x[:n], x[n : 2 * n], x[2 * n :]
    theta_d, dtheta_d, ddtheta_d = r[:n], r[n : 2 * n], r[2 * n :]
    ctx = ControlContext(t, theta, dtheta, theta_d, dtheta_d, ddtheta_d, z, model)
    u, ddtheta, zdot, signals = checked_law(
        controller, ctx, n, lambda u: plant.acceleration(t, theta, dtheta, u)
    )
    p = ca.vertcat(plant.parameters, model.parameters, gains)
    p_values = np.concatenate([plant.values, model.values, gain_defaults])
    fixed = structural_entries(plant, model)
    values = {"u": u, "ddtheta": ddtheta, **plant_signals(plant, theta), **signals}
    exprs = [ca.vertcat(dtheta, ddtheta, zdot), *(values[k] for k in LOOP_SIGNALS)]
    xdot, *outs = bind_structural(exprs, p, p_values, fixed)
    names = ["t", "x", "p", "r"]
    rhs_ref = ca.Function("closed_loop_ref", [t, x, p, r], [xdot], names, ["xdot"])
    rhs = ca.Function("closed_loop", [t, x, p], [rhs_ref(t, x, p, ca.vertcat(*trajectory(t)[:3]))],
                      names[:3], ["xdot"])  # fmt: skip
    outputs = ca.Function("outputs", [t, x, p, r], outs, names, list(LOOP_SIGNALS))
    return ClosedLoop(rhs_ref, rhs, outputs, trajectory, n, p_values, 2 * n + nz, tuple(fixed),
                      tuned)  # fmt: skip


@dataclass(frozen=True)
class SampledController:
    """A controller as two numeric CasADi functions, for loops run outside CasADi.

    Attributes
    ----------
    u : casadi.Function
        ``(t, x, z) -> u``; ``x = (theta, dtheta)``, ``z`` the controller states.
    rates : casadi.Function
        ``(t, x, z, ddtheta) -> (zdot, s, u_sw, F_hat, Pi_hat, theta_hat_norm,
        theta_d, dtheta_d, ddtheta_d, P_d)`` given the plant's acceleration under ``u``.
    """

    u: ca.Function
    rates: ca.Function
    n_states: int


def sampled_controller(
    controller: Controller, model: ControlModel, trajectory: JointTrajectory, n: int
) -> SampledController:
    """The controller's law with the model's parameter values bound (see :class:`SampledController`)."""
    controller = for_joints(controller, n)
    nz = sum(controller.state_sizes(n).values())
    t, x, z, dd = ca.SX.sym("t"), ca.SX.sym("x", 2 * n), ca.SX.sym("z", nz), ca.SX.sym("ddtheta", n)
    theta_d, dtheta_d, ddtheta_d, P_d = trajectory(t)
    ctx = ControlContext(t, x[:n], x[n:], theta_d, dtheta_d, ddtheta_d, z, model)
    u, _, zdot, sig = checked_law(controller, ctx, n, lambda u: dd)
    outs = [zdot, *sig.values(), theta_d, dtheta_d, ddtheta_d, P_d]
    values = ca.DM(model.values)

    def bind(e: ca.SX) -> ca.SX:
        return ca.substitute(e, model.parameters, values) if model.parameters.numel() else e

    u_fn = ca.Function("ctrl_u", [t, x, z], [bind(u)], ["t", "x", "z"], ["u"])
    names = [
        "zdot",
        "s",
        "u_sw",
        "F_hat",
        "Pi_hat",
        "theta_hat_norm",
        "theta_d",
        "dtheta_d",
        "ddtheta_d",
        "P_d",
    ]
    rates = ca.Function(
        "ctrl_rates", [t, x, z, dd], [bind(o) for o in outs], ["t", "x", "z", "ddtheta"], names
    )
    return SampledController(u_fn, rates, nz)


def rk4_step(loop: ClosedLoop, dt: float, names: tuple[str, ...] = ()) -> ca.Function:
    """One classical Runge-Kutta step ``(x, t, p, r3) -> (x_next, y)`` of the closed loop.

    ``r3`` is the desired path at ``t``, ``t + dt/2`` and ``t + dt`` (one row of
    :attr:`~fivebar_smc.toolbox.sim.joint_trajectory.StageReference.per_step`); ``y`` the stacked output
    signals at ``(t, x)`` (they share the first stage)."""
    nx, n_p, m = loop.n_states, len(loop.parameter_values), 3 * loop.n
    x, t, p, r3 = ca.SX.sym("x", nx), ca.SX.sym("t"), ca.SX.sym("p", n_p), ca.SX.sym("r3", 3 * m)
    r0, rh, r1 = r3[:m], r3[m : 2 * m], r3[2 * m :]
    rhs = loop.rhs_ref
    k1 = rhs(t, x, p, r0)
    k2 = rhs(t + dt / 2, x + dt / 2 * k1, p, rh)
    k3 = rhs(t + dt / 2, x + dt / 2 * k2, p, rh)
    k4 = rhs(t + dt, x + dt * k3, p, r1)
    y = loop.stacked_outputs(names)(t, x, p, r0)
    # cse: the stages and the outputs share subexpressions once inlined.
    step = ca.Function("rk4_step", [x, t, p, r3], [x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4), y],
                       ["x", "t", "p", "r3"], ["x_next", "y"], {"cse": True})  # fmt: skip
    return step


def rollout_function(
    loop: ClosedLoop, steps: int, *, integration: Integration, names: tuple[str, ...] = ()
) -> ca.Function:
    """A CasADi function ``(x0, p, ref, ref_end) -> (x, y)`` over the whole horizon.

    ``ref`` (9 n x steps) and ``ref_end`` (3 n) are the desired path at the RK4
    stages (:func:`fivebar_smc.toolbox.sim.joint_trajectory.stage_reference`, transposed); ``p`` is read
    except in the entries ``loop.bound``; ``x`` the states
    at samples 0 .. steps and ``y`` the stacked output signals ``names`` (default
    all of :data:`LOOP_SIGNALS`) there. The variable-step solvers evaluate the path
    inside their right-hand side and read ``ref`` only for the outputs."""
    integrator, dt = integration.method, integration.dt
    times = sample_times(steps, dt)
    final = loop.stacked_outputs(names)
    if integrator == "rk4":
        return fixed_step_rollout(rk4_step(loop, dt, names), final, times)
    nx, n_p, m = loop.n_states, len(loop.parameter_values), 3 * loop.n
    # MX, not SX: calling mapaccum/integrator with SX arguments would expand every
    # step into one enormous expression graph.
    x0, p = ca.MX.sym("x0", nx), ca.MX.sym("p", n_p)
    ref, ref_end = ca.MX.sym("ref", 3 * m, steps), ca.MX.sym("ref_end", m)
    t, x, q = ca.SX.sym("t"), ca.SX.sym("x", nx), ca.SX.sym("p", n_p)
    dae = {"t": t, "x": x, "p": q, "ode": loop.rhs(t, x, q)}
    # A law with sgn(s) or sign friction forces ever smaller steps: give up within a
    # fraction of a second rather than after a million steps (tens of seconds).
    opts = {"abstol": integration.atol, "reltol": integration.rtol,
            "max_num_steps": MAX_SOLVER_STEPS}  # fmt: skip
    xs = ca.integrator("closed_loop_sim", integrator, dae, 0.0, times[1:], opts)(x0=x0, p=p)["xf"]
    ys = final.map(steps + 1)(
        ca.DM(times).T, ca.horzcat(x0, xs), ca.repmat(p, 1, steps + 1),
        ca.horzcat(ref[:m, :], ref_end),
    )  # fmt: skip
    return ca.Function("rollout", [x0, p, ref, ref_end], [ca.horzcat(x0, xs), ys],
                       ["x0", "p", "ref", "ref_end"], ["x", "y"])  # fmt: skip
