"""Which gains matter: the gradient of the tracking surrogate by automatic differentiation.

The surrogate is ``J = int_{t >= transient_s} |theta - theta_d|^2 dt`` (rad² s), summed
over the samples by the rectangle rule (:func:`~fivebar_smc.analysis.objectives.tuning_figures`
sums it the same way). The loop is built with the gains as runtime parameters; one
step of the rollout gains the running sum as one more state, and CasADi's reverse mode
through the ``mapaccum`` of the steps gives ``dJ/dg`` for every gain at the cost of a
few rollouts, in the virtual machine (DESIGN §14).

A law with ``sgn(s)`` makes the discrete-time map piecewise smooth: AD gives the
derivative of the piece the run is on, the one a finite difference small enough to
stay on it measures (the tests compare the two). On a scenario with ``sign`` friction
the pieces are small and a finite-difference step crosses many: use ``nominal`` or
``smooth-friction`` for gradients.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from fivebar_smc.analysis.objectives import after_transient

from ..codegen.passes import lowered
from ..codegen.rollout import accumulated
from ..controllers import Controller, as_controller
from ..controllers.gains import GainRange, gain_values, search_space
from ..sim.experiment import batch_inputs, scenario_loop
from ..sim.run_setup import check_path, run_setup
from ..sim.scenario import Scenario, as_scenario
from .tuning import TuningProblem, TuningSettings, evaluate_gains


@dataclass(frozen=True)
class Sensitivity:
    """The surrogate and its gradient at the controller's gains.

    Attributes
    ----------
    names : tuple of str
        The gains.
    values : ndarray, shape (k,)
        Their values.
    surrogate : float
        ``J`` (rad² s).
    gradient : ndarray, shape (k,)
        ``dJ/dg`` (rad² s per unit of each gain).
    central_differences : ndarray, shape (k,), or None
        The same by central differences, where asked for.
    """

    names: tuple[str, ...]
    values: np.ndarray
    surrogate: float
    gradient: np.ndarray
    central_differences: np.ndarray | None = None

    @property
    def disagreement(self) -> float | None:
        """Largest ``|AD - FD| / max(|FD|, tiny)`` over the gains; None without differences.
        Large where the run crosses a kink of the law (``|s|^(1/2)``, ``sgn(s)``) within the
        step: the gradient then describes no neighbourhood and is not a sensitivity."""
        if self.central_differences is None:
            return None
        fd, ad = self.central_differences, self.gradient
        scale = np.maximum(np.abs(fd), np.finfo(float).tiny)
        with np.errstate(invalid="ignore", over="ignore"):
            worst = np.max(np.abs(ad - fd) / scale)
        return float(worst) if np.isfinite(worst) else float("inf")

    @property
    def elasticity(self) -> np.ndarray:
        """``(g / J) dJ/dg``: the relative change of ``J`` per relative change of each gain
        (dimensionless; comparable across gains)."""
        return self.values * self.gradient / self.surrogate


def surrogate_function(
    controller: Controller,
    scenario: Scenario,
    names: tuple[str, ...],
    *,
    transient_s: float = 1.0,
    functions: dict | None = None,
) -> tuple[ca.Function, ca.Function]:
    """``g -> (J, dJ/dg)`` and ``g -> J`` for the gains ``names`` of ``controller`` on ``scenario``.

    Parameters
    ----------
    controller : Controller
        The law; its other gains stay at their values.
    scenario : Scenario
        Plant, path, horizon and step (hardware tables included).
    names : tuple of str
        The gains to differentiate with respect to.
    transient_s : float
        Start of the measured window (s).
    functions : dict, optional
        The mechanism's functions (loaded from the cache when omitted).

    Returns
    -------
    gradient : casadi.Function
        ``(g) -> (J, grad)``, in CasADi's virtual machine.
    value : casadi.Function
        ``(g) -> J`` (no reverse sweep).
    """
    sc = scenario
    functions = functions or run_setup(sc).functions
    loop = scenario_loop(controller, sc, functions, ("u",), names)
    setup = run_setup(sc, functions)  # the mechanism's own functions and parameters
    check_path(setup, loop.trajectory, sc.duration_s, sc.dt_s)
    inputs = loop.inputs(sc.loop_steps, sc.dt_s)
    x0s, ps = batch_inputs(controller, [sc], functions, loop)
    fixed = loop.fixed_step(sc.dt_s, ("u",))
    # The step's calls (a sampled loop's plant steps); the samples, every substeps-th, weigh.
    times = fixed.step_times(sc.loop_steps)
    weights = np.zeros(len(times))
    samples = inputs.times
    weights[:: fixed.substeps][after_transient(samples, transient_s)] = samples[1] - samples[0]
    # The arithmetic every backend runs (:func:`~fivebar_smc.toolbox.codegen.passes.lowered`).
    step = lowered(fixed.step).step
    n, nx = loop.n, loop.n_states
    # One step that also adds its sample's term: the desired angles are the first n
    # entries of the step's path input (at t_k) for both loops.
    x, J, t, w = ca.SX.sym("x", nx), ca.SX.sym("J"), ca.SX.sym("t"), ca.SX.sym("w")
    p, r = ca.SX.sym("p", step.numel_in(2)), ca.SX.sym("r", step.numel_in(3))
    x_next = step(x, t, p, r)[0]
    term = w * ca.sumsqr(x[:n] - r[:n])
    acc = ca.Function("surrogate_step", [ca.vertcat(x, J), ca.vertcat(t, w), p, r],
                      [ca.vertcat(x_next, J + term)])  # fmt: skip
    steps = len(times) - 1
    scan = accumulated(acc, steps, "surrogate")
    g = ca.MX.sym("g", len(names))
    p_mx = ca.vertcat(ca.DM(ps[: loop.gain_slice.start, 0]), g)
    ref, ref_end = inputs.args
    tw = ca.DM(np.vstack([times[:-1], weights[:-1]]))
    final = scan(ca.vertcat(ca.DM(x0s[:, 0]), 0), tw, ca.repmat(p_mx, 1, steps), ca.DM(ref))[:, -1]
    J_total = final[-1] + weights[-1] * ca.sumsqr(final[:n] - ca.DM(ref_end[:n]))
    # The value alone is a second function: evaluating the one with the gradient for it
    # would run the reverse sweep too (central differences call it twice per gain).
    value = ca.Function("surrogate", [g], [J_total], ["g"], ["J"])
    return ca.Function("surrogate_gradient", [g], [J_total, ca.gradient(J_total, g)],
                       ["g"], ["J", "grad"]), value  # fmt: skip


#: Relative step of :func:`sensitivity`'s central differences (absolute for a gain of 0).
FD_STEP = 1e-6


def _central_differences(
    controller: Controller, scenario: Scenario, names: tuple[str, ...], values: np.ndarray,
    transient_s: float,
) -> np.ndarray:  # fmt: skip
    """``dJ/dg`` by central differences: the ``2 len(names)`` runs in one batch of the tuner's
    rollout (the SIMD lanes where the machine has them) and ``J`` summed by the tuner's
    measure (:func:`~fivebar_smc.analysis.objectives.tuning_figures`' surrogate), a second
    implementation of ``J`` beside the AD graph's. On the five-bar's ``smooth-friction`` a
    law's differences take 0.04 to 0.11 s this way, against 0.16 to 0.52 s as one VM rollout of the
    AD graph per difference (2026-12-25). They run on the scenario's own mechanism."""
    steps = FD_STEP * np.where(values != 0, np.abs(values), 1.0)
    space = tuple(
        GainRange(n, v - h, v + h, "linear") for n, v, h in zip(names, values, steps, strict=True)
    )
    problem = TuningProblem(controller, scenario, space, TuningSettings(transient_s=transient_s))
    gains = np.repeat(values[None], 2 * len(names), axis=0)
    for k, h in enumerate(steps):
        gains[2 * k, k] += h
        gains[2 * k + 1, k] -= h
    J = np.array([row["surrogate"] for row in evaluate_gains(problem, gains)])
    return (J[0::2] - J[1::2]) / (2 * steps)


def sensitivity(
    controller: Controller | str,
    scenario: Scenario | str,
    names: tuple[str, ...] | None = None,
    *,
    transient_s: float = 1.0,
    functions: dict | None = None,
    central_differences: bool = False,
) -> Sensitivity:
    """The surrogate's gradient with respect to the gains ``names`` at their values.

    Parameters
    ----------
    controller : Controller or str
        The law (or its name), at the gains to differentiate at.
    scenario : Scenario or str
        Plant, path, horizon and step (or a scenario's name or TOML path).
    names : tuple of str, optional
        The gains (default: the controller's declared search space).
    transient_s : float
        Start of the measured window (s).
    functions : dict, optional
        The mechanism's functions for the AD graph (loaded from the cache when omitted); the
        central differences run on the scenario's own.
    central_differences : bool
        Also difference the surrogate centrally, with a step of :data:`FD_STEP` times each
        gain, to check the gradient: two more runs per gain, all in one batch of the tuner's
        rollout, ``J`` summed by the tuner's measure (so the check does not share the AD
        graph).

    Returns
    -------
    Sensitivity
    """
    controller = as_controller(controller)
    scenario = as_scenario(scenario)
    names = names or tuple(g.field for g in search_space(controller))
    values = gain_values(controller, names)
    fn, _ = surrogate_function(controller, scenario, names, transient_s=transient_s,
                               functions=functions)  # fmt: skip
    J, grad = fn(values)
    fd = (
        _central_differences(controller, scenario, names, values, transient_s)
        if central_differences
        else None
    )
    return Sensitivity(names, values, float(J), np.asarray(grad, float).ravel(), fd)
