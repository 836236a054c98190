"""The rollout a loop runs on: compiled C, SIMD lanes or CasADi's virtual machine.

The loop kinds (:class:`~fivebar_smc.toolbox.sim.closed_loop.ClosedLoop`,
:class:`~fivebar_smc.toolbox.sim.sampled_loop.SampledLoop`) each offer their fixed step
(``loop.fixed_step(dt, names)``); the backends of :mod:`fivebar_smc.toolbox.codegen`
run it. The variable-step solvers run in the virtual machine alone.
"""

from __future__ import annotations

from ..codegen.lanes import LaneRollout, compile_lanes
from ..codegen.rollout import Rollout, VMRollout, compile_rollout, fixed_step_rollout
from .closed_loop import ClosedLoop, rollout_function
from .integration import Integration
from .sampled_loop import SampledLoop


def _compiled(integration: Integration) -> bool:
    """Whether the settings ask for compiled code (RK4 on the compiled backend)."""
    return integration.method == "rk4" and integration.backend == "compiled"


def build_rollout(
    loop: ClosedLoop | SampledLoop,
    steps: int,
    *,
    integration: Integration,
    names: tuple[str, ...] = (),
) -> Rollout:
    """The rollout as a callable ``(x0, p, ref, ref_end) -> (x, y)`` on NumPy arrays.

    Parameters
    ----------
    loop : ClosedLoop or SampledLoop
        The closed loop to integrate.
    steps : int
        Steps of ``integration.dt`` in the horizon (control periods of a sampled loop; its
        rollout calls its step once a plant step, ``loop.fixed_step(...).substeps`` a period,
        and keeps the periods' samples).
    integration : Integration
        With ``rk4`` and ``backend="compiled"``: compiled C
        (:class:`~fivebar_smc.toolbox.codegen.rollout.CompiledRollout`), unless no C
        compiler is found; otherwise CasADi's virtual machine
        (:class:`~fivebar_smc.toolbox.codegen.rollout.VMRollout`). Both give the same bits.
        A sampled loop is always fixed-step (its plant by RK4 at its own step).
    names : tuple of str
        The output signals kept (default: every one of ``LOOP_SIGNALS``); a sampled
        loop keeps those it was built with.
    """
    if integration.method != "rk4" and not loop.always_fixed_step:
        fn = rollout_function(loop, steps, integration=integration, names=names)
        return VMRollout(fn, integration.save_every)
    fixed = loop.fixed_step(integration.dt, names)
    times, every = fixed.step_times(steps), integration.save_every * fixed.substeps
    roll = (
        compile_rollout(fixed.step, fixed.final, times, every) if _compiled(integration) else None
    )
    return roll or VMRollout(fixed_step_rollout(fixed.step, fixed.final, times), every)


def build_batch_rollout(
    loop: ClosedLoop | SampledLoop,
    steps: int,
    *,
    integration: Integration,
    names: tuple[str, ...] = (),
) -> Rollout | LaneRollout:
    """A rollout for batches: SIMD lanes (:mod:`fivebar_smc.toolbox.codegen.lanes`, several
    runs per instruction, equal to the scalar path to rounding) where this machine runs
    them, else :func:`build_rollout`'s. Both have ``batch(runs, threads, reduce)``.

    Parameters
    ----------
    loop : ClosedLoop or SampledLoop
        The closed loop to integrate.
    steps : int
        Steps of the horizon (control periods of a sampled loop).
    integration : Integration
        RK4 with the compiled backend for the lanes; anything else is the scalar path.
    names : tuple of str
        The output signals kept (a sampled loop keeps those it was built with).
    """
    if _compiled(integration):
        fixed = loop.fixed_step(integration.dt, names)
        every = integration.save_every * fixed.substeps
        lanes = compile_lanes(fixed.step, fixed.final, fixed.step_times(steps), every)
        if lanes is not None:
            return lanes
    return build_rollout(loop, steps, integration=integration, names=names)
