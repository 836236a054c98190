"""A deployable controller in C: the sampled law with its estimator, from the graph we simulate.

:func:`export_controller` writes into one folder:

``<m>_<law>.h``, ``<m>_<law>.c``
    the controller a real robot runs once per control period: a state struct, and
    ``<m>_<law>_init(state, theta0, dtheta0)`` and ``<m>_<law>_step(state,
    theta_meas, theta_d, dtheta_d, ddtheta_d, u)``. No allocation, no mutable globals:
    every number it keeps, and CasADi's work arrays, live in the caller's struct.
``<m>_<law>_law.c``, ``.h``
    what those two call: CasADi's C of the law with its estimator and its torque
    limit (``<m>_<law>_law``), of its initial state (``<m>_<law>_initial``) and, to watch
    the sliding mode, of its sliding variable (``<m>_<law>_sliding``, where the law's ``s``
    reads only what the law reads).
``<m>_plant.c``, ``.h``
    the scenario's simulated robot, for testing the controller in C: the true mechanism
    (any description, any number of joints) with friction, disturbance and motor over one
    plant step (``<m>_plant_step``), its encoders (``<m>_plant_measure``), its singularity
    measure (``<m>_plant_margin``), its acceleration under a command
    (``<m>_plant_acceleration``) and the desired path (``<m>_plant_reference``).
``closed_loop.c``
    the whole loop in C: the plant, its encoders and the controller in turn, printing
    every sample's state, and stopping where the simulation stops a run (DESIGN §12);
    ``README.md`` gives the call sequence and builds.

``<m>_`` is the mechanism's prefix (:attr:`~fivebar_smc.toolbox.dynamics.mechanism.Mechanism.c_prefix`:
``fivebar_`` for the paper's five-bar, ``three_link_arm_`` for the 3R arm), as in the export
of its dynamics, so that two mechanisms' controllers link into one program.

Every function is cut from the very graph the simulation runs
(:attr:`~fivebar_smc.toolbox.sim.sampled_loop.SampledLoop.cut_step` after the passes of
:mod:`fivebar_smc.toolbox.codegen.passes`), its parameters held as a constant array rather than
folded into it, so the C does the simulation's operations on the same numbers and the C loop
retraces it sample for sample (tested to 1e-12 rad, every sample, also where the loop amplifies
a rounding: gravity, a 16-bit encoder, Levant's differentiator, 500 Hz, over 3 s). The C is
generated: never edit it, export again.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, replace
from pathlib import Path

import casadi as ca
import numpy as np

from ..codegen.dense import dense_outputs
from ..codegen.hoisting import hoist_parameters
from ..codegen.passes import lowered
from ..codegen.replay import output_sources, replay
from ..controllers import Controller, for_joints
from ..dynamics.c_export import c_name
from ..errors import InputError
from ..sim import estimators
from ..sim.experiment import run_provenance, scenario_loop
from ..sim.hardware import ESTIMATORS
from ..sim.integration import Integration
from ..sim.run_setup import check_path, run_setup
from ..sim.sampled_loop import SampledLoop
from ..sim.scenario import Scenario
from ..storage.atomic import publish_folder
from ..storage.outputs import c_header, write_generated_c

#: The command these files tell they were written by (:mod:`~fivebar_smc.toolbox.storage.outputs`).
EXPORTED_BY = "export --controller"

#: Estimators a deployed controller can run (it reads only the measured angles).
DEPLOYABLE_ESTIMATORS = tuple(e for e in ESTIMATORS if e != "ideal")
#: Used when the scenario's sensors are ideal and no estimator is named.
DEFAULT_ESTIMATOR = "difference"


@dataclass(frozen=True)
class ExportedController:
    """What :func:`export_controller` wrote.

    Attributes
    ----------
    folder : Path
    files : list of Path
        Every file written, sorted.
    symbol : str
        The C prefix of the controller's API, e.g. ``"fivebar_ifotsmc"``.
    plant : str
        The C prefix of the simulated robot's functions and the stem of its files, e.g.
        ``"fivebar_plant"``.
    scenario : Scenario
        The scenario the controller and the plant were cut from (its sensors with the
        estimator exported, its sampling at the control rate).
    n_states : int
        Numbers the controller keeps between samples.
    provenance : dict
        How the export was made (as a run's), with ``"estimator"``.
    """

    folder: Path
    files: list[Path]
    symbol: str
    plant: str
    scenario: Scenario
    n_states: int
    provenance: dict


def deployable_scenario(scenario: Scenario, estimator: str | None = None) -> Scenario:
    """``scenario`` as the deployed controller sees it: an estimator that reads only the
    angles (``estimator``, else the scenario's, else :data:`DEFAULT_ESTIMATOR`), a control
    rate (the scenario's, else ``1 / dt_s``), and no sensor noise: the C loop's encoders have
    no random source (its ``noise[]`` is zero), so the scenario it retraces has none.

    Raises
    ------
    InputError
        ``estimator`` is ``"ideal"`` or unknown.
    """
    if estimator is not None and estimator not in DEPLOYABLE_ESTIMATORS:
        why = (
            " (it reads the true velocity, which a real controller cannot)"
            if estimator == "ideal"
            else ""
        )
        raise InputError(
            f"estimator {estimator!r}{why}: allowed {', '.join(DEPLOYABLE_ESTIMATORS)}"
        )
    chosen = estimator or (
        scenario.sensors.estimator if scenario.sensors.estimator != "ideal" else DEFAULT_ESTIMATOR
    )
    rate = scenario.sampling.control_rate_hz or 1.0 / scenario.dt_s
    return replace(
        scenario,
        sensors=replace(scenario.sensors, estimator=chosen, noise_rad=0.0),
        sampling=replace(scenario.sampling, control_rate_hz=rate),
    )


def cut_functions(loop: SampledLoop, law: str) -> dict[str, ca.Function]:
    """The encoders, the controller and the plant, cut from the period the simulation runs.

    The virtual machine and the compiled rollout run the sampled step after the passes of
    :mod:`fivebar_smc.toolbox.codegen.passes` (divisions as products), with the parameters
    ``p`` as values at run time. Each part here is that graph's own instructions, replayed
    (:func:`~fivebar_smc.toolbox.codegen.replay.replay`) with the encoders' reading or the
    held command made an input where it is cut, and ``p`` left an input: binding it to numbers
    would let CasADi's simplifier fold and reorder (``(x c1) c2`` as ``x (c1 c2)``, ``(x y) / y``
    as ``x``), and the C would round otherwise than the run it retraces.

    Parameters
    ----------
    loop : SampledLoop
        Built with the signals :func:`~fivebar_smc.toolbox.sim.experiment.run_experiment`
        builds it with (the default): the passes' decisions read the whole graph.
    law : str
        The controller's name, for the error.

    Returns
    -------
    dict of str -> casadi.Function
        ``"measure"`` ``(theta, noise, p) -> y`` (rad, ``(n,)`` each); ``"law"``
        ``(y, r, c, p) -> (u, c_next)``, the command the plant holds (N m) and the
        controller's next states; ``"plant"`` ``(t, x, u, p) -> x_next``, the plant's state
        (``theta, dtheta[, motor torque]``) over one plant step under ``u`` (one period where
        a period has one; else one of its ``loop.substeps``); ``"margin"`` ``(theta, p) ->
        margin``, the singularity measure the run keeps above the plant's tolerance;
        ``"acceleration"`` ``(t, x, u, p) -> ddtheta`` (rad/s², ``(n,)``) under ``u``; and,
        where the law's sliding variable reads only what the law reads, ``"sliding"``
        ``(y, r, c, p) -> s`` (``(n,)``). These three are what the divergence rule reads
        beside the states and the command (DESIGN §6); a signal the loop was built without
        is ``inf`` (the margin) or zero.

    Raises
    ------
    InputError
        The law reads time or the true state (a law the export cannot deploy).
    """
    fn = lowered(loop.cut_step).step
    n, nxp, held = loop.n, loop.layout["tau"].stop, loop.substeps > 1
    nc = loop.layout["applied"].start - nxp  # the law's and the estimator's, the delayed command
    t, theta, rest = ca.SX.sym("t"), ca.SX.sym("theta", n), ca.SX.sym("rest", nxp - n)
    c, r, noise = ca.SX.sym("c", nc), ca.SX.sym("r", 3 * n), ca.SX.sym("noise", n)
    p, y, u = ca.SX.sym("p", fn.numel_in(2)), ca.SX.sym("y", n), ca.SX.sym("u", n)
    xp = ca.vertcat(theta, rest)
    # A period of several plant steps is a plant step a call: cut at a sample (w's last entry
    # 1), where the held command in x is not read, the law is the period's own operations (its
    # if_else folds to them) and the plant is one plant step, which the C loop calls each one.
    if held:
        inputs = [ca.vertcat(xp, c, ca.SX.zeros(n)), t, p, ca.vertcat(r, noise, 1)]
    else:
        inputs = [ca.vertcat(xp, c), t, p, ca.vertcat(r, noise)]

    def cut(at: dict[int, ca.SX]) -> list[ca.SX]:
        return replay(fn, inputs, lambda k, op, operands: at.get(k))[0]

    reading = dict(zip(output_sources(fn, 2), ca.vertsplit(y), strict=True))
    command = dict(zip(output_sources(fn, 3), ca.vertsplit(u), strict=True))
    slices = loop.signal_slices()

    def signal(values: ca.SX, name: str, absent: ca.SX) -> ca.SX:
        return values[slices[name]] if name in slices else absent

    _, signals, measured, _ = cut({})
    margin = signal(signals, "margin", ca.SX(np.inf))
    law_x_next, law_signals, _, law_u = cut(reading)
    plant_x_next, plant_signals = cut(command)[:2]
    plant_x_next = plant_x_next[:nxp]
    ddtheta = signal(plant_signals, "ddtheta", ca.SX.zeros(n))
    s = signal(law_signals, "s", ca.SX.zeros(n))
    law_out = [law_u, law_x_next[nxp : nxp + nc]]
    _refuse_what_a_robot_lacks(law, law_out, ((t, "time"), (theta, "the true joint angles"),
        (rest, "the true joint rates or motor torques"), (noise, "the encoder noise")))  # fmt: skip
    if (
        any(ca.depends_on(e, ca.vertcat(c, r, noise)) for e in (plant_x_next, ddtheta))
        or ca.depends_on(measured, ca.vertcat(rest, c, r))
        or ca.depends_on(margin, ca.vertcat(t, rest, c, r, noise))
    ):
        raise RuntimeError("the sampled step does not cut at the reading and the command")
    cse = {"cse": True}
    # A user's law may report an s that reads time or the true state: the C loop cannot
    # compute that one, and checks the rest of the rule.
    deployable_s = not ca.depends_on(s, ca.vertcat(t, xp, noise))
    sliding = {"sliding": ca.Function("sliding", [y, r, c, p], [s], ["y", "r", "c", "p"],
                                      ["s"], cse)} if deployable_s else {}  # fmt: skip
    return {
        **sliding,
        "acceleration": ca.Function("acceleration", [t, xp, u, p], [ddtheta],
                                    ["t", "x", "u", "p"], ["ddtheta"], cse),
        "measure": ca.Function("measure", [theta, noise, p], [measured],
                               ["theta", "noise", "p"], ["y"], cse),
        "law": ca.Function("law", [y, r, c, p], law_out, ["y", "r", "c", "p"],
                           ["u", "c_next"], cse),
        "plant": ca.Function("plant", [t, xp, u, p], [plant_x_next], ["t", "x", "u", "p"],
                             ["x_next"], cse),
        "margin": ca.Function("margin", [theta, p], [margin], ["theta", "p"], ["margin"], cse),
    }  # fmt: skip


def _refuse_what_a_robot_lacks(law: str, law_out: list[ca.SX], reads) -> None:
    """Raise :class:`InputError` where the law's command or states (``law_out``) depend on a
    symbol of ``reads`` (``(symbol, what it is)`` pairs)."""
    for sym, what in reads:
        if any(ca.depends_on(e, sym) for e in law_out):
            raise InputError(
                f"controller {law!r} reads {what}: a deployed controller reads "
                "only the measured angles and the desired path"
            )


def _with_values(fn: ca.Function, p: np.ndarray, name: str, names_in: list[str],
                 names_out: list[str]) -> ca.Function:  # fmt: skip
    """``fn`` with its last input given the values ``p``, held apart as a constant array in
    the C, not folded into its graph: the C does the operations of ``fn`` itself. What depends
    on ``p`` alone is computed here, once, by the same operations
    (:func:`~fivebar_smc.toolbox.codegen.hoisting.hoist_parameters`, as the compiled rollout
    does once a run), and held in that array too."""
    hoisted = hoist_parameters(fn, fn.n_in() - 1)
    values = np.concatenate([p, np.asarray(hoisted.prepare(p)).ravel()])
    args = [ca.MX.sym(name_in, fn.sparsity_in(i)) for i, name_in in enumerate(names_in)]
    outputs = hoisted.step.call([*args, ca.DM(values)])
    return ca.Function(name, args, outputs, names_in, names_out)


def controller_functions(
    loop: SampledLoop, controller: Controller, symbol: str, cut: dict[str, ca.Function]
) -> dict[str, ca.Function]:
    """The law and its initial state with the loop's values, as ``symbol + "_law"``
    ``(theta_meas, r, c) -> (u, c_next)`` and ``symbol + "_initial"`` ``(theta0, dtheta0) -> c0``,
    and, where ``cut`` has it, its sliding variable ``symbol + "_sliding"`` ``(theta_meas, r,
    c) -> s`` at the states ``c`` of this sample; ``cut`` is :func:`cut_functions` of ``loop``."""
    n = loop.n
    law = _with_values(cut["law"], loop.parameter_values, f"{symbol}_law",
                       ["theta_meas", "r", "c"], ["u", "c_next"])  # fmt: skip
    extra = {}
    if "sliding" in cut:  # for monitoring the sliding mode, and the C loop's check
        extra["sliding"] = _with_values(cut["sliding"], loop.parameter_values,
                                        f"{symbol}_sliding", ["theta_meas", "r", "c"], ["s"])  # fmt: skip
    theta0, dtheta0 = ca.SX.sym("theta0", n), ca.SX.sym("dtheta0", n)
    parts = [ca.SX(controller.initial_state(n)),
             estimators.initial_state(loop.hardware.sensors, theta0, dtheta0, loop.period)]  # fmt: skip
    if loop.hardware.sampling.delay_samples:
        parts.append(ca.SX.zeros(n))
    initial = ca.Function(f"{symbol}_initial", [theta0, dtheta0], [ca.vertcat(*parts)],
                          ["theta0", "dtheta0"], ["c0"])  # fmt: skip
    return {"law": law, "initial": initial, **extra}


def plant_functions(
    loop: SampledLoop, cut: dict[str, ca.Function], plant: str
) -> dict[str, ca.Function]:
    """The simulated robot with the loop's values: ``plant + "_step"`` ``(t, x, u) -> x_next``
    over one plant step, ``plant + "_measure"`` ``(theta, noise) -> y``, ``plant + "_margin"``
    ``(theta) -> margin``, ``plant + "_acceleration"`` ``(t, x, u) -> ddtheta`` and ``plant +
    "_reference"`` ``(t) -> (theta_d, dtheta_d, ddtheta_d)``; ``cut`` is :func:`cut_functions`
    of ``loop``."""
    p = loop.parameter_values
    ts = ca.SX.sym("t")
    return {
        "step": _with_values(cut["plant"], p, f"{plant}_step", ["t", "x", "u"], ["x_next"]),
        "measure": _with_values(cut["measure"], p, f"{plant}_measure", ["theta", "noise"],
                                ["y"]),
        "margin": _with_values(cut["margin"], p, f"{plant}_margin", ["theta"], ["margin"]),
        "acceleration": _with_values(cut["acceleration"], p, f"{plant}_acceleration",
                                     ["t", "x", "u"], ["ddtheta"]),
        # The graph the simulation samples the path with, as it is: with CasADi's cse the
        # graph was another (1283 instructions against 2354 on a 3R arm holding its hand's
        # orientation), and its rates left the simulation's by 6.7e-16 rad/s at t = 0.082 s.
        "reference": ca.Function(f"{plant}_reference", [ts], loop.trajectory(ts)[:3],
                                 ["t"], ["theta_d", "dtheta_d", "ddtheta_d"]),
    }  # fmt: skip


def _generate(functions: list[ca.Function], folder: Path, basename: str, prefix: str) -> None:
    gen = ca.CodeGenerator(f"{basename}.c", {"with_header": True, "prefix": prefix})
    for fn in functions:
        gen.add(fn)
    write_generated_c(gen.generate, folder, EXPORTED_BY)


def _sizes(functions: list[ca.Function]) -> dict[str, int]:
    return {k: max(1, *(int(getattr(f, f"sz_{k}")()) for f in functions))
            for k in ("arg", "res", "iw", "w")}  # fmt: skip


def _c(x: float) -> str:
    return repr(float(x))


def _wrapper(symbol: str, n: int, nc: int, period: float, sizes: dict[str, int]) -> tuple[str, str]:
    """The controller's API (header, source): generated from this template, never edited."""
    up = symbol.upper()
    header = f"""/* {symbol}.h: a deployable sampled-data controller (generated by fivebar-smc
 * export --controller; do not edit, export again). See README.md. */
#ifndef {up}_H
#define {up}_H
#include "{symbol}_law.h"

#define {up}_JOINTS {n}
#define {up}_STATES {nc}
#define {up}_PERIOD_S {_c(period)}

/* Everything the controller keeps: its states and CasADi's work arrays. */
typedef struct {{
  casadi_real c[{nc}];      /* the law's states, then the estimator's */
  casadi_real c_next[{nc}];
  casadi_real r[{3 * n}];      /* theta_d, dtheta_d, ddtheta_d */
  const casadi_real* arg[{sizes["arg"]}];
  casadi_real* res[{sizes["res"]}];
  casadi_int iw[{sizes["iw"]}];
  casadi_real w[{sizes["w"]}];
}} {symbol}_state;

/* Start at the robot's known angles (rad) and rates (rad/s). 0 on success. */
int {symbol}_init({symbol}_state* s, const casadi_real theta0[{n}], const casadi_real dtheta0[{n}]);

/* One control period: measured angles (rad) and the desired angles, rates and
 * accelerations (rad, rad/s, rad/s^2) at this sample in, torques (N m) out, to hold
 * until the next call. 0 on success. */
int {symbol}_step({symbol}_state* s, const casadi_real theta_meas[{n}],
                  const casadi_real theta_d[{n}], const casadi_real dtheta_d[{n}],
                  const casadi_real ddtheta_d[{n}], casadi_real u[{n}]);
#endif
"""
    source = f"""/* {symbol}.c: generated by fivebar-smc export --controller; do not edit. */
#include "{symbol}.h"

int {symbol}_init({symbol}_state* s, const casadi_real theta0[{n}], const casadi_real dtheta0[{n}]) {{
  s->arg[0] = theta0;
  s->arg[1] = dtheta0;
  s->res[0] = s->c;
  return {symbol}_initial(s->arg, s->res, s->iw, s->w, 0);
}}

int {symbol}_step({symbol}_state* s, const casadi_real theta_meas[{n}],
                  const casadi_real theta_d[{n}], const casadi_real dtheta_d[{n}],
                  const casadi_real ddtheta_d[{n}], casadi_real u[{n}]) {{
  int i;
  for (i = 0; i < {n}; ++i) {{
    s->r[i] = theta_d[i];
    s->r[{n} + i] = dtheta_d[i];
    s->r[{2 * n} + i] = ddtheta_d[i];
  }}
  s->arg[0] = theta_meas;
  s->arg[1] = s->r;
  s->arg[2] = s->c;
  s->res[0] = u;
  s->res[1] = s->c_next;
  if ({symbol}_law(s->arg, s->res, s->iw, s->w, 0)) return 1;
  for (i = 0; i < {nc}; ++i) s->c[i] = s->c_next[i];
  return 0;
}}
"""
    return header, source


def _closed_loop_c(symbol: str, plant: str, n: int, nxp: int, steps: int, period: float,
                   substeps: int, x0: np.ndarray, tolerance: float, sliding: bool,
                   sizes: dict[str, int]) -> str:  # fmt: skip
    """``closed_loop.c``: the plant, its encoders and the controller in turn, in C; the plant
    ``substeps`` steps a period, at ``t + j h`` as the simulation steps it. It stops at the
    first sample the simulation's divergence rule rejects (DESIGN §6): the plant's or the
    controller's state, the command, the acceleration or (``sliding``: the law exports it)
    the sliding variable not finite, or the singularity measure below ``tolerance``."""
    x0_text = ", ".join(_c(v) for v in x0)
    tol = _c(tolerance)
    check_s = (f"""
    arg[0] = y; arg[1] = ref; arg[2] = ctrl.c; res[0] = s;  /* the law's s, at c_k */
    if ({symbol}_sliding(arg, res, iw, w, 0)) return 4;
    finite = finite && all_finite(s, {n});""" if sliding else "")  # fmt: skip
    return f"""/* closed_loop.c: the exported controller on the exported plant, in C alone
 * (generated by fivebar-smc export --controller; do not edit).
 * Build: cc -O2 closed_loop.c {symbol}.c {symbol}_law.c {plant}.c -o closed_loop -lm
 * Run:   ./closed_loop [samples]   (default {steps}); prints t and the plant state
 *        (theta, dtheta[, motor torque]) at every sample, as %.17g. Where the simulation
 *        stops a run (a state, the command, the acceleration{" or s" if sliding else ""} not
 *        finite, or the robot out of its workspace: its singularity measure below {tol}),
 *        it stops at that sample, unprinted, says why on stderr and exits with 6. */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include "{symbol}.h"
#include "{plant}.h"

static int all_finite(const casadi_real* v, int size) {{
  int i;
  for (i = 0; i < size; ++i) if (!isfinite(v[i])) return 0;
  return 1;
}}

int main(int argc, char** argv) {{
  static {symbol}_state ctrl;          /* static: large work arrays, off the stack */
  casadi_real x[{nxp}] = {{{x0_text}}}, x_next[{nxp}], y[{n}], u[{n}], noise[{n}] = {{0}};
  casadi_real ref[{3 * n}], ddtheta[{n}],{f" s[{n}]," if sliding else ""} t, t_j, margin;
  const casadi_real* arg[{sizes["arg"]}];
  casadi_real* res[{sizes["res"]}];
  casadi_int iw[{sizes["iw"]}];
  static casadi_real w[{sizes["w"]}];
  long k, i, j, samples = argc > 1 ? atol(argv[1]) : {steps};
  int finite;
  if ({symbol}_init(&ctrl, x, x + {n})) return 1;
  for (k = 0; k <= samples; ++k) {{
    t = k * {_c(period)};
    arg[0] = x; res[0] = &margin;                           /* the workspace */
    if ({plant}_margin(arg, res, iw, w, 0)) return 2;
    finite = all_finite(x, {nxp}) && all_finite(ctrl.c, {symbol.upper()}_STATES);
    arg[0] = x; arg[1] = noise; res[0] = y;                 /* the encoders */
    if ({plant}_measure(arg, res, iw, w, 0)) return 2;
    arg[0] = &t; res[0] = ref; res[1] = ref + {n}; res[2] = ref + {2 * n};  /* the path */
    if ({plant}_reference(arg, res, iw, w, 0)) return 3;{check_s}
    if ({symbol}_step(&ctrl, y, ref, ref + {n}, ref + {2 * n}, u)) return 4;
    arg[0] = &t; arg[1] = x; arg[2] = u; res[0] = ddtheta;  /* the robot's acceleration */
    if ({plant}_acceleration(arg, res, iw, w, 0)) return 5;
    finite = finite && all_finite(u, {n}) && all_finite(ddtheta, {n});
    if (!finite || !(margin >= {tol})) {{
      if (isfinite(margin) && margin < {tol})  /* the simulation's reasons, in its words */
        fprintf(stderr, "closed_loop: stopped at t = %.17g s (sample %ld): left the workspace "
                "(singularity measure %.3g < {tol})\\n", t, k, margin);
      else
        fprintf(stderr, "closed_loop: stopped at t = %.17g s (sample %ld): non-finite state "
                "or signal\\n", t, k);
      return 6;
    }}
    printf("%.17g", t);
    for (i = 0; i < {nxp}; ++i) printf(" %.17g", x[i]);
    printf("\\n");
    if (k == samples) break;
    for (j = 0; j < {substeps}; ++j) {{                   /* the robot, one period */
      t_j = t + j * {_c(period / substeps)};
      arg[0] = &t_j; arg[1] = x; arg[2] = u; res[0] = x_next;
      if ({plant}_step(arg, res, iw, w, 0)) return 5;
      for (i = 0; i < {nxp}; ++i) x[i] = x_next[i];
    }}
  }}
  return 0;
}}
"""


def _noise_note(noise_rad: float) -> str:
    return ("" if not noise_rad else
            f"; the scenario's {noise_rad:g} rad of encoder noise is left out: put your own "
            "numbers there to add it")  # fmt: skip


def _monitor_note(exp: dict) -> str:
    if not exp["sliding"]:
        return ""
    n = exp["n"]
    return (f"; `{exp['symbol']}_sliding(arg, res, iw, w, 0)`, `(theta_meas[{n}], r[{3 * n}], "
            f"c[{exp['nc']}]) -> s[{n}]`, gives the law's sliding variable at the states `c` "
            f"(`ctrl.c`) before `{exp['symbol']}_step` advances them, to watch the sliding mode "
            "on the robot")  # fmt: skip


def _sliding_note(exp: dict) -> str:
    if exp["sliding"]:
        return f"or the sliding variable (`{exp['symbol']}_sliding`) "
    return ("(not the sliding variable: this law's reads time or the true state, which a "
            "deployed controller does not have) ")  # fmt: skip


def _readme(exp: dict) -> str:
    s, plant, n = exp["symbol"], exp["plant"], exp["n"]
    return f"""# {s}: a deployable {exp["controller"]} controller

Generated by `fivebar-smc export --controller {exp["controller"]}` from scenario
`{exp["scenario"]}` with CasADi {ca.__version__}; do not edit, export again. `provenance.json`
records everything it was made from.

- Control period **{exp["period"]:g} s** ({1 / exp["period"]:g} Hz): call `{s}_step` once a
  period and hold its torques until the next call.
- Estimator **{exp["estimator"]}**: the law's joint velocity and acceleration come from the
  measured angles alone (DESIGN §12 of fivebar-smc).
- Torque limit: {exp["limit"]}. Computation delay emulated: {exp["delay"]} sample(s) (set
  `delay_samples = 0` for a controller whose hardware delays by itself).
- {exp["nc"]} numbers of state; no allocation, no mutable globals, every symbol starts with
  `{s}_` (the simulated robot's with `{plant}_`).

## Call sequence

```c
#include "{s}.h"

{s}_state ctrl;                       /* one per controller; keep it alive */
{s}_init(&ctrl, theta0, dtheta0);     /* the robot's angles (rad) and rates (rad/s) now */
for (;;) {{                            /* every {exp["period"]:g} s */
  read_encoders(theta_meas);           /* rad, {n} joints */
  desired(t, theta_d, dtheta_d, ddtheta_d);
  {s}_step(&ctrl, theta_meas, theta_d, dtheta_d, ddtheta_d, u);  /* returns 0 on success */
  write_motors(u);                     /* N m, held for one period */
}}
```

Build with your sources: `cc -O2 -c {s}.c {s}_law.c`. The functions underneath follow
CasADi's calling convention (`{s}_law(arg, res, iw, w, 0)`: `(theta_meas[{n}], r[{3 * n}],
c[{exp["nc"]}]) -> (u[{n}], c_next[{exp["nc"]}])`){_monitor_note(exp)}.

## The closed loop in C

`{plant}.c` is the scenario's simulated robot (the true {exp["mechanism"]}, {n} joint(s),
with its friction, disturbance, motor and encoders) and `closed_loop.c` runs the controller on it:

```sh
cc -O2 closed_loop.c {s}.c {s}_law.c {plant}.c -o closed_loop -lm && ./closed_loop > states.txt
```

It prints `t theta... dtheta...` at every sample; `fivebar-smc simulate --from .` (this
folder, from anywhere: it runs the scenario as deployed) gives the same states: the C does the
simulation's own operations (the test suite
checks 1e-12 rad, every sample, on mechanisms of 1, 2 and 3 joints). Where the simulation
stops a run, the C loop stops at the same sample: a state of the robot or the controller, the
command, the robot's acceleration (`{plant}_acceleration`) {_sliding_note(exp)}not finite, or
the robot out of its workspace (`{plant}_margin`, its singularity measure, below
{exp["tolerance"]:g}). It then prints nothing for that sample, says why on stderr in the words
`simulate` uses, and exits with status 6. As deployed means: the estimator above at the control rate
above, and no sensor noise (the loop's `noise[]` is zero{_noise_note(exp["noise"])}); the
scenario's record in `provenance.json` is that scenario. The robot's C is one plant step of
its dynamics (`closed_loop.c` calls it {exp["substeps"]} time(s) a period) and grows with the
mechanism: where `-O2` compiles it slowly, build `{plant}.c` at `-O1` or `-O0` (the
suite's check builds it at `-O0`).
"""


def export_controller(
    controller: Controller,
    scenario: Scenario,
    out: str | Path,
    *,
    estimator: str | None = None,
    functions: dict | None = None,
) -> ExportedController:
    """Write the deployable C controller, the simulated robot and the C closed loop.

    Parameters
    ----------
    controller : Controller
        The law, with its parameters: a built-in or a user's
        (:class:`~fivebar_smc.toolbox.controllers.Controller`), taken for the mechanism's joints.
    scenario : Scenario
        Gives the mechanism (any description, any number of joints), the controllers' model,
        the hardware (rate, encoder, estimator settings, torque limit, delay), the desired
        path, the initial state and the simulated robot.
    out : str or Path
        The folder; files of other names in it are left alone.
    estimator : {"difference", "filtered", "levant"}, optional
        Overrides the scenario's estimator (default: the scenario's, or
        ``"difference"`` where it is ideal).
    functions : dict, optional
        The five-bar's generated functions (loaded from the cache when omitted); another
        mechanism's come from its description (:func:`~fivebar_smc.toolbox.sim.run_setup.run_setup`).

    Returns
    -------
    ExportedController

    Raises
    ------
    InputError
        An estimator a deployed controller cannot run, a law that reads time or the true
        state, a path the mechanism cannot follow, an unreachable start; ``out`` not writable.
    """
    sc = deployable_scenario(scenario, estimator)
    setup = run_setup(sc, functions)
    controller = for_joints(controller, setup.n)  # the mechanism's joints; what the record names
    # The path and the start run_experiment takes, checked before anything is built.
    check_path(setup, setup.trajectory, sc.duration_s, sc.dt_s)
    theta0, dtheta0 = setup.initial_state()
    loop = scenario_loop(controller, sc, setup.functions)
    prefix = setup.mechanism.c_prefix
    symbol = prefix + c_name(controller.name)
    plant_name = f"{prefix}plant"
    cut = cut_functions(loop, controller.name)
    # Dense, before their work sizes are read: a structural zero of an output (a rate that
    # is constant by construction) is written, as 0, where the caller's array has its slot.
    law = {
        k: dense_outputs(f) for k, f in controller_functions(loop, controller, symbol, cut).items()
    }
    plant = {k: dense_outputs(f) for k, f in plant_functions(loop, cut, plant_name).items()}
    nxp = plant["step"].numel_in(1)
    x0 = np.concatenate([theta0, dtheta0, np.zeros(nxp - 2 * loop.n)])
    nc = law["law"].numel_in(2)
    sizes = _sizes(list(law.values()))
    all_sizes = _sizes([*law.values(), *plant.values()])
    limit = sc.actuator.torque_limit_Nm
    tolerance = setup.plant().margin_tolerance
    sliding = "sliding" in law  # exported where the law's s reads only what the law reads
    info = {"symbol": symbol, "plant": plant_name, "n": loop.n, "tolerance": tolerance,
            "sliding": sliding, "nc": nc, "period": loop.period,
            "substeps": loop.substeps,
            "controller": controller.name, "scenario": sc.name, "mechanism": setup.mechanism.name,
            "estimator": sc.sensors.estimator,
            "limit": "none" if limit is None else f"{list(sc.actuator.limits(loop.n))} N m",
            "delay": sc.sampling.delay_samples,
            "noise": scenario.sensors.noise_rad}  # fmt: skip
    provenance = {**run_provenance(controller, sc, Integration(dt=sc.dt_s)),
                  "estimator": sc.sensors.estimator}  # fmt: skip

    def fill(folder: Path) -> None:
        _generate(list(law.values()), folder, f"{symbol}_law", symbol)
        _generate(list(plant.values()), folder, plant_name, plant_name)
        header, source = _wrapper(symbol, loop.n, nc, loop.period, sizes)
        (folder / f"{symbol}.h").write_text(c_header(EXPORTED_BY) + header)
        (folder / f"{symbol}.c").write_text(c_header(EXPORTED_BY) + source)
        loop_c = _closed_loop_c(symbol, plant_name, loop.n, nxp, sc.loop_steps, loop.period,
                                loop.substeps, x0, tolerance, sliding, all_sizes)  # fmt: skip
        (folder / "closed_loop.c").write_text(c_header(EXPORTED_BY) + loop_c)
        (folder / "README.md").write_text(_readme(info))
        (folder / "provenance.json").write_text(json.dumps(provenance, indent=1))

    out = Path(out)
    files = publish_folder(out, fill)
    return ExportedController(out, files, symbol, plant_name, sc, nc, provenance)
