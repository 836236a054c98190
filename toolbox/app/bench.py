"""Benchmarks that print figures against their targets (never timed unit tests).

``fivebar-smc bench derivation`` measures:

* ``derive`` from a cold cache and warm, each as a fresh process (``python -m
  toolbox derive``), so import time counts as a user would feel it;
* one evaluation of M_a and C_a through the CasADi functions: single calls from
  Python with ``casadi.DM`` arguments (``mass_coriolis``, and ``M_a`` then
  ``C_a``), and the per-evaluation cost inside a ``map`` over many states (what
  a rollout pays).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
import timeit
import warnings
from collections.abc import Callable
from dataclasses import replace

import casadi as ca
import control
import numpy as np

from ..codegen.lanes import lane_isa
from ..codegen.rollout import compile_rollout, sample_times
from ..codegen.toolchain import c_compiler
from ..controllers import Adaptation, make_controller
from ..dynamics.model import load_functions
from ..dynamics.parameters import FiveBarParameters
from ..errors import TheoryWarning
from ..interop.c_controller import export_controller
from ..interop.jax_loop import JaxClosedLoop, jax_available, spread_over_cores
from ..interop.numba_loop import NumbaClosedLoop, numba_available
from ..interop.numpy_loop import NumpyClosedLoop, reference_samples
from ..interop.python_control import closed_loop_iosystem
from ..sim.backend import build_batch_rollout, build_rollout
from ..sim.closed_loop import rk4_step
from ..sim.experiment import batch_inputs, run_experiment, scenario_loop
from ..sim.hardware import Actuator, Sampling, Sensors
from ..sim.integration import Integration
from ..sim.joint_trajectory import stage_reference
from ..sim.plant import five_bar_control_model, five_bar_plant
from ..sim.run_setup import run_setup
from ..sim.scenario import BUILTIN
from ..studies.sweep import run_sweep, sample_scenarios
from .progress import ProgressFn, no_progress

TARGETS = {"derive_cold_s": 60.0, "derive_warm_s": 2.0, "eval_M_C_us": 20.0, "simulate_10s_s": 1.0,
           "compiled_10s_s": 0.015, "ratio_numpy": 150.0, "ratio_pc_discrete": 150.0,
           "ratio_pc_continuous": 10000.0, "ratio_sampled": 2.0, "c_controller_step_us": 5.0,
           "long_1000s_rollout_s": 1.0}  # fmt: skip
#: The long runs of :func:`bench_simulation`: 1000 s of ``paper`` keeping every 10th sample,
#: by laws that track to the end (the paper's own leaves the workspace at 284.5 s).
LONG_RUNS = [("ifotsmc", "full-order", {"sigma": 0.1}), ("smc", None, {})]

#: The sampled-data runs of :func:`bench_robot`: (label, hardware) on ``paper`` at 1 kHz.
ROBOT_RUNS = [
    ("ideal sensors", {}),
    ("2^16 encoder + differences", {"sensors": Sensors(encoder_counts_per_rev=2**16, estimator="difference")}),
    ("2^16 encoder + filtered", {"sensors": Sensors(encoder_counts_per_rev=2**16, estimator="filtered")}),
    ("2^16 encoder + Levant", {"sensors": Sensors(encoder_counts_per_rev=2**16, estimator="levant")}),
    ("everything: 500 Hz, delay, noise, Levant, 5 N m, 2 ms lag",
     {"sampling": Sampling(control_rate_hz=500, delay_samples=1),
      "sensors": Sensors(encoder_counts_per_rev=2**16, noise_rad=1e-5, estimator="levant"),
      "actuator": Actuator(torque_limit_Nm=(5.0,), lag_s=0.002)}),
]  # fmt: skip

#: The rates at which ``bench robot`` builds a sampled loop both ways (1 ms plant steps: 5, 20
#: and 50 of them a period).
BUILD_RATES_HZ = (200, 50, 20)

_TIMING_MAIN = r"""
#include <stdio.h>
#include <stdlib.h>
#include <time.h>
#include "SYMBOL.h"
/* Times SYMBOL_step over recorded samples: argv[1] a file of N rows of
 * theta_meas[n], theta_d[n], dtheta_d[n], ddtheta_d[n] (doubles), argv[2] repeats. */
static double now(void) { struct timespec t; clock_gettime(CLOCK_MONOTONIC, &t); return t.tv_sec + 1e-9 * t.tv_nsec; }
int main(int argc, char** argv) {
  static SYMBOL_state s;
  FILE* f = fopen(argv[1], "rb");
  long n = SYMBOL_UP_JOINTS, rows, k, r, repeats = atol(argv[2]);
  double *data, u[SYMBOL_UP_JOINTS], sink = 0, best = 1e300, t0, t;
  fseek(f, 0, SEEK_END); rows = ftell(f) / (long)(4 * n * sizeof(double)); fseek(f, 0, SEEK_SET);
  data = malloc(rows * 4 * n * sizeof(double));
  if (fread(data, sizeof(double), rows * 4 * n, f) != (size_t)(rows * 4 * n)) return 1;
  for (r = 0; r < repeats; ++r) {
    SYMBOL_init(&s, data, data + 2 * n);
    t0 = now();
    for (k = 0; k < rows; ++k) {
      double* row = data + k * 4 * n;
      if (SYMBOL_step(&s, row, row + n, row + 2 * n, row + 3 * n, u)) return 2;
      sink += u[0];
    }
    t = (now() - t0) / rows;
    printf("%.9g\n", t);
    if (t < best) best = t;
  }
  fprintf(stderr, "%g\n", sink);  /* keeps the calls */
  return 0;
}
"""


def _derive_process(cache: str, out: str) -> float:
    env = dict(os.environ, FIVEBAR_SMC_CACHE=cache)
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "fivebar_smc.toolbox", "derive", "--out", out, "--json"],
        env=env,
        check=True,
        capture_output=True,
    )
    return time.perf_counter() - start


def _per_call_us(fn, args: tuple, number: int, repeats: int) -> float:
    runs = timeit.repeat(lambda: fn(*args), number=number, repeat=repeats)
    return statistics.median(runs) / number * 1e6


def bench_derivation(repeats: int = 5, *, progress: ProgressFn = no_progress) -> dict[str, object]:
    """Measure the derivation and evaluation figures; see the module docstring.

    Returns
    -------
    dict
        Figures (seconds, microseconds), their targets and ratios, and ``lines``
        (a human-readable summary).
    """

    repeats = max(1, int(repeats))
    with tempfile.TemporaryDirectory() as tmp:
        cache, out = os.path.join(tmp, "cache"), os.path.join(tmp, "reports")
        progress(1, 3, "cold derive in a fresh process")
        cold = _derive_process(cache, out)
        progress(2, 3, f"warm derive, {repeats} processes")
        warm = statistics.median(_derive_process(cache, out) for _ in range(repeats))

    progress(3, 3, "M_a and C_a evaluations")
    F = load_functions()
    p = ca.DM(FiveBarParameters().vector())
    theta = F["ik"](ca.DM([0.066, 0.17]), p)
    dtheta = ca.DM([1.0, -0.5])
    number = 2000
    m_us = _per_call_us(F["M_a"], (theta, p), number, repeats)
    c_us = _per_call_us(F["C_a"], (theta, dtheta, p), number, repeats)
    both_us = _per_call_us(F["mass_coriolis"], (theta, dtheta, p), number, repeats)
    each_us = _per_call_us(
        lambda t, d, q: (F["M_a"](t, q), F["C_a"](t, d, q)), (theta, dtheta, p), number, repeats
    )
    n = 10000
    mapped = F["mass_coriolis"].map(n)
    rng = np.random.default_rng(0)
    thetas = np.array(theta) + rng.uniform(-0.05, 0.05, (2, n))
    dthetas = rng.uniform(-2, 2, (2, n))
    map_us = _per_call_us(mapped, (thetas, dthetas, p), 3, repeats) / n

    figures: dict[str, object] = {
        "derive_cold_s": cold,
        "derive_warm_s": warm,
        "eval_M_us": m_us,
        "eval_C_us": c_us,
        "eval_M_C_us": both_us,
        "eval_M_then_C_us": each_us,
        "eval_M_C_in_map_us": map_us,
        "targets": TARGETS,
        "ratios_to_target": {
            "derive_cold": cold / TARGETS["derive_cold_s"],
            "derive_warm": warm / TARGETS["derive_warm_s"],
            "eval_M_C": both_us / TARGETS["eval_M_C_us"],
        },
        "repeats": repeats,
    }
    figures["lines"] = [
        f"derive, cold cache (fresh process): {cold:8.2f} s   target <= {TARGETS['derive_cold_s']:g} s   ratio {cold / TARGETS['derive_cold_s']:.3f}",
        f"derive, warm cache (fresh process): {warm:8.2f} s   target <= {TARGETS['derive_warm_s']:g} s    ratio {warm / TARGETS['derive_warm_s']:.3f}",
        f"M_a, one call from Python (DM args): {m_us:7.2f} us",
        f"C_a, one call from Python (DM args): {c_us:7.2f} us",
        f"M_a + C_a, one mass_coriolis call:  {both_us:7.2f} us   target <= {TARGETS['eval_M_C_us']:g} us  ratio {both_us / TARGETS['eval_M_C_us']:.3f}",
        f"M_a + C_a, one M_a and one C_a call: {each_us:6.2f} us",
        f"M_a + C_a, per state in a map of {n}: {map_us:6.3f} us",
        f"(median of {repeats} repeats; warm derive median of {repeats} processes)",
    ]
    return figures


def bench_simulation(repeats: int = 5, *, progress: ProgressFn = no_progress) -> dict[str, object]:
    """Time one 10 s, 1 ms default (``paper``) simulation of every controller, in-process.

    The first call of each controller includes building its CasADi functions;
    the figure against the target is the median of ``repeats`` calls after it.
    """

    functions = load_functions()
    repeats = max(1, int(repeats))
    runs = [("ifotsmc", "full-order"), ("ifotsmc", "printed"), ("smc", None), ("tsmc", None),
            ("ifotsmc-model", "full-order")]  # fmt: skip
    rows, lines = [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        for i, (name, surface) in enumerate(runs, 1):
            progress(i, len(runs), f"{name}" + (f" ({surface})" if surface else ""))
            start = time.perf_counter()
            run_experiment(
                name, "paper", surface=surface, functions=functions, on_divergence="return"
            )
            first = time.perf_counter() - start
            times = []
            for _ in range(repeats):
                start = time.perf_counter()
                r = run_experiment(
                    name, "paper", surface=surface, functions=functions, on_divergence="return"
                )
                times.append(time.perf_counter() - start)
            med = statistics.median(times)
            label = name + (f" ({surface})" if surface else "")
            rows.append({"controller": label, "first_s": first, "median_s": med, "rollout_s": r.wall_s,
                         "ratio_to_target": med / TARGETS["simulate_10s_s"]})  # fmt: skip
            lines.append(
                f"{label:26s} first (with build) {first:6.3f} s   then median {med:6.3f} s "
                f"(rollout {r.wall_s:.3f} s)   target <= {TARGETS['simulate_10s_s']:g} s  ratio {med:.3f}"
            )
    lines.append(
        f"(10 s of the paper scenario at 1 ms, RK4, compiled C rollout; median of {repeats})"
    )
    long = _long_runs(functions, progress)
    lines += [row.pop("line") for row in long]
    return {"simulate_10s": rows, "long_1000s": long, "targets": TARGETS, "repeats": repeats,
            "lines": lines}  # fmt: skip


def _long_runs(functions: dict, progress: ProgressFn) -> list[dict]:
    """One 1000 s run of each of :data:`LONG_RUNS` (after a first that samples the path and
    builds), with ``save_every=10``: the rollout's compute against its target."""
    rows = []
    sc = replace(BUILTIN["paper"], duration_s=1000.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        for name, surface, options in LONG_RUNS:
            progress(1, 1, f"1000 s of {name}")
            controller = make_controller(name, surface=surface, adaptation=Adaptation(**options))
            integration = Integration(save_every=10)
            run_experiment(controller, sc, integration=integration, functions=functions,
                           on_divergence="return")  # fmt: skip
            start = time.perf_counter()
            r = run_experiment(controller, sc, integration=integration, functions=functions,
                               on_divergence="return")  # fmt: skip
            whole = time.perf_counter() - start
            label = name + (f" ({surface})" if surface else "") + "".join(
                f", {k}={v:g}" for k, v in options.items())  # fmt: skip
            target = TARGETS["long_1000s_rollout_s"]
            rows.append({"controller": label, "simulated_s": float(r.t[-1]), "rollout_s": r.wall_s,
                         "whole_s": whole, "ratio_to_target": r.wall_s / target,
                         "line": f"{label:26s} 1000 s of paper, --save-every 10: rollout "
                                 f"{r.wall_s:6.3f} s   target <= {target:g} s  ratio "
                                 f"{r.wall_s / target:.3f}   (the whole call {whole:.2f} s; "
                                 f"simulated {r.t[-1]:g} s)"})  # fmt: skip
    return rows


def bench_paths(
    repeats: int = 11,
    *,
    continuous_horizon: float = 0.02,
    batch: int = 1000,
    progress: ProgressFn = no_progress,
) -> dict[str, object]:
    """One 10 s default simulation (ARBFNN-IFOTSMC, full-order, ``paper``) by every path.

    (a) compiled C rollout, (a') CasADi virtual machine, each the median (and the
    fastest) of ``repeats`` end-to-end calls after a warm-up; (b) python-control: the
    closed loop as a ``NonlinearIOSystem`` (:func:`fivebar_smc.toolbox.interop.python_control.closed_loop_iosystem`),
    as a discrete system whose update is an RK4 step over its dynamics on the 1 ms
    grid, and as a continuous system with the default solver (RK45) on
    ``continuous_horizon`` seconds, extrapolated linearly to 10 s; (b') a discrete
    python-control system whose update is our whole RK4 step (python-control's own
    cost per step); (c) the independent NumPy RK4 loop (:mod:`fivebar_smc.toolbox.interop.numpy_loop`).
    Also a ``batch``-sample Monte-Carlo sweep on all cores, and :func:`bench_robot` and
    :func:`bench_peers` (their figures under ``"robot"`` and ``"peers"``, their lines after
    these).
    """

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        out = _bench_paths(repeats, continuous_horizon, batch, progress)
        robot = _bench_robot(max(1, int(repeats)), no_progress)
        peers = _bench_peers(max(1, int(repeats)), batch, no_progress)
    for name, part in (("robot", robot), ("peers", peers)):
        out[name] = {k: v for k, v in part.items() if k != "lines"}
        out["lines"] += part["lines"]
    return out


def _timed_runs(ctrl, sc, repeats: int, integration: Integration | None = None):
    """End-to-end times (s) and rollout times (s) of ``repeats`` runs, after one that builds
    (and compiles) the loop, and the last run's result: the call a user makes,
    ``run_experiment(ctrl, sc)``, which after the first runs from its plan (a run given its
    own ``functions`` is not planned)."""
    run_experiment(ctrl, sc, integration=integration)  # build (and compile) first
    times, walls = [], []
    for _ in range(repeats):
        start = time.perf_counter()
        r = run_experiment(ctrl, sc, integration=integration)
        times.append(time.perf_counter() - start)
        walls.append(r.wall_s)
    return times, walls, r


def _python_control_runs(ctrl, sc, F, traj, x0: np.ndarray, continuous_horizon: float,
                         progress: ProgressFn, n: int) -> dict:  # fmt: skip
    """Paths (b), (b') and (b) continuous of :func:`bench_paths`, as stages 3 - 5 of ``n``.

    Returns
    -------
    dict
        ``discrete``, ``casadi_step``, ``continuous`` (python-control's responses), their
        wall times ``discrete_s``, ``casadi_step_s``, ``continuous_short_s`` (s, the last
        over ``short``, the grid up to ``continuous_horizon``) and ``continuous_s`` (that
        time extrapolated to the scenario's horizon).
    """
    plant, model = five_bar_plant(sc, F), five_bar_control_model(sc, F)
    p = np.concatenate([plant.values, model.values])
    grid = sample_times(sc.steps, sc.dt_s)

    # (b) discrete: the closed-loop NonlinearIOSystem's own dynamics, four calls per RK4 step.
    cont = closed_loop_iosystem(plant, ctrl, model, trajectory=traj)
    h = sc.dt_s

    def rk4_update(t, x, u, params=None):
        f = cont.dynamics
        k1 = f(t, x, u)
        k2 = f(t + h / 2, x + h / 2 * k1, u)
        k3 = f(t + h / 2, x + h / 2 * k2, u)
        k4 = f(t + h, x + h * k3, u)
        return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)

    progress(3, n, "(b) python-control, discrete RK4 over the NonlinearIOSystem (~20 s)")
    disc = control.nlsys(rk4_update, None, states=len(x0), inputs=0, outputs=len(x0), dt=h)
    start = time.perf_counter()
    pc_disc = control.input_output_response(disc, grid, 0, x0)
    pc_disc_s = time.perf_counter() - start

    # (b') the same, with our whole RK4 step (one CasADi VM call) as the update: python-control's
    # own cost per step.
    step = rk4_step(scenario_loop(ctrl, sc, F), h)
    stages = stage_reference(traj, sc.steps, h).per_step
    last = len(stages) - 1  # python-control also updates past the final sample

    def step_update(t, x, u, params=None):
        return np.array(step(x, t, p, stages[min(round(t / h), last)])[0]).ravel()

    progress(4, n, "(b') python-control, discrete, our RK4 step as the update")
    disc_step = control.nlsys(step_update, None, states=len(x0), inputs=0, outputs=len(x0), dt=h)
    start = time.perf_counter()
    pc_step = control.input_output_response(disc_step, grid, 0, x0)
    pc_step_s = time.perf_counter() - start

    progress(5, n, f"(b) python-control, continuous RK45 over {continuous_horizon:g} s (~30 s)")
    short = grid[grid <= continuous_horizon + 1e-12]
    start = time.perf_counter()
    pc_cont = control.input_output_response(cont, short, 0, x0)
    pc_cont_short = time.perf_counter() - start
    return {"discrete": pc_disc, "discrete_s": pc_disc_s, "casadi_step": pc_step,
            "casadi_step_s": pc_step_s, "continuous": pc_cont, "short": short,
            "continuous_short_s": pc_cont_short,
            "continuous_s": pc_cont_short * sc.duration_s / short[-1]}  # fmt: skip


def _paths_lines(out: dict, continuous_short_s: float) -> list[str]:
    """The printed lines of :func:`bench_paths`, from its figures (``continuous_short_s``: the
    continuous python-control run's own time over ``out["continuous_horizon_s"]``, s)."""
    sim, ratios, sweep = out["simulate_s"], out["ratios"], out["sweep"]
    compiled_s, compiled_min = sim["compiled"], out["compiled_fastest_s"]
    compiled_roll = out["rollout_only_s"]["compiled"]
    batch, batch_s = sweep["samples"], sweep["wall_s"]
    return [
        "One 10 s, 1 ms simulation of ARBFNN-IFOTSMC (full-order) on `paper`, in-process, end to end:",
        f"  (a)  compiled C                           {compiled_s * 1e3:8.1f} ms  (fastest {compiled_min * 1e3:.1f} ms; "
        f"rollout alone {compiled_roll * 1e3:.1f} ms; target <= {TARGETS['compiled_10s_s'] * 1e3:g} ms)",
        f"  (a') CasADi VM                            {sim['casadi_vm'] * 1e3:8.1f} ms  x{ratios['casadi_vm']:.1f}",
        f"  (b)  python-control, discrete RK4 update  {sim['python_control']:8.2f} s   x{ratios['python_control']:.0f} "
        f"(target x{TARGETS['ratio_pc_discrete']:g})",
        f"  (b') python-control, update = our RK4 step {sim['python_control_casadi_step']:7.2f} s   x{ratios['python_control_casadi_step']:.0f}",
        f"  (b)  python-control, continuous RK45      {sim['python_control_continuous_extrapolated']:8.0f} s   x{ratios['python_control_continuous_extrapolated']:.0f} "
        f"(target x{TARGETS['ratio_pc_continuous']:g}; {continuous_short_s:.2f} s for {out['continuous_horizon_s']:g} s, extrapolated)",
        f"  (c)  NumPy RK4 loop                       {sim['numpy_rk4']:8.2f} s   x{ratios['numpy_rk4']:.0f} "
        f"(target x{TARGETS['ratio_numpy']:g})",
        f"  sweep: {batch} Monte-Carlo simulations in {batch_s:.2f} s on {os.cpu_count()} cores = "
        f"{batch / batch_s:.1f} sims/s (target: 1000 in 15 s)",
        "  final states agree with (a): " + ", ".join(f"{k} {v:.2g}" for k, v in out["final_state_max_difference"].items()),
        f"(median of {out['repeats']} for (a) and (a'); one run each for the others; ratios are to (a)'s median)",
    ]  # fmt: skip


def _bench_paths(repeats: int, continuous_horizon: float, batch: int, progress: ProgressFn) -> dict:
    n = 7
    progress(1, n, "(a) compiled C")
    F = load_functions()
    sc = BUILTIN["paper"]
    ctrl = make_controller("ifotsmc")
    repeats = max(1, int(repeats))

    def timed(backend: str):
        times, walls, r = _timed_runs(ctrl, sc, repeats, Integration(backend=backend))
        return statistics.median(times), min(times), statistics.median(walls), r

    compiled_s, compiled_min, compiled_roll, ref = timed("compiled")
    progress(2, n, "(a') CasADi VM")
    vm_s, _, vm_roll, vm_r = timed("vm")
    x0 = np.concatenate([ref.theta[0], ref.dtheta[0], ctrl.initial_state(2)])
    traj = run_setup(sc, F).trajectory
    pc = _python_control_runs(ctrl, sc, F, traj, x0, continuous_horizon, progress, n)
    short = pc["short"]

    progress(6, n, "(c) NumPy RK4 loop")
    numpy_loop = NumpyClosedLoop(sc, ctrl.params)
    refs = reference_samples(traj, sc.steps, sc.dt_s)
    start = time.perf_counter()
    x_np = numpy_loop.simulate(x0, refs, sc.dt_s)
    numpy_s = time.perf_counter() - start

    progress(7, n, f"sweep of {batch} samples")
    run_sweep(ctrl, sc, 4, seed=1)  # compiles and loads the sweep's lean rollout
    start = time.perf_counter()
    run_sweep(ctrl, sc, batch, seed=0)
    batch_s = time.perf_counter() - start

    final = np.concatenate([ref.theta[-1], ref.dtheta[-1]])
    k_short = len(short) - 1
    agree = {
        "casadi_vm": float(np.abs(np.concatenate([vm_r.theta[-1], vm_r.dtheta[-1]]) - final).max()),
        "python_control_discrete": float(np.abs(pc["discrete"].states[:4, -1] - final).max()),
        "python_control_discrete_casadi_step": float(np.abs(pc["casadi_step"].states[:4, -1] - final).max()),
        "numpy_rk4": float(np.abs(x_np[:4] - final).max()),
        "python_control_continuous_at_horizon": float(
            np.abs(pc["continuous"].outputs[:4, -1] - np.concatenate([ref.theta[k_short], ref.dtheta[k_short]])).max()),
    }  # fmt: skip
    sim = {"compiled": compiled_s, "casadi_vm": vm_s, "python_control": pc["discrete_s"],
           "python_control_casadi_step": pc["casadi_step_s"],
           "python_control_continuous_extrapolated": pc["continuous_s"], "numpy_rk4": numpy_s}  # fmt: skip
    ratios = {k: v / compiled_s for k, v in sim.items() if k != "compiled"}
    out = {
        "simulate_s": sim,
        "rollout_only_s": {"compiled": compiled_roll, "casadi_vm": vm_roll},
        "compiled_fastest_s": compiled_min,
        "ratios": ratios,
        "sweep_sims_per_s": batch / batch_s,
        "sweep": {"samples": batch, "wall_s": batch_s, "threads": os.cpu_count()},
        "final_state_max_difference": agree,
        "continuous_horizon_s": float(short[-1]),
        "targets": {
            k: TARGETS[k]
            for k in ("compiled_10s_s", "ratio_numpy", "ratio_pc_discrete", "ratio_pc_continuous")
        },
        "repeats": repeats,
    }
    out["lines"] = _paths_lines(out, pc["continuous_short_s"])
    return out


def bench_robot(repeats: int = 11, *, progress: ProgressFn = no_progress) -> dict[str, object]:
    """The sampled-data loop against the continuous compiled run, and the exported C step.

    Every row is one 10 s ARBFNN-IFOTSMC (full-order) run on ``paper``, in-process, end to
    end, the median of ``repeats`` after a warm-up, against the continuous compiled run
    timed the same way in the same call (target: at most ×2). Then the controller exported
    by ``fivebar-smc export --controller ifotsmc --estimator levant`` is compiled (``-O2``)
    and its ``step`` timed in C over the 10 000 recorded samples of that run (target: at
    most 5 µs; min and median of ``repeats``).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        return _bench_robot(max(1, int(repeats)), progress)


def _median_run(ctrl, sc, repeats: int):
    times, _, r = _timed_runs(ctrl, sc, repeats)
    return statistics.median(times), r


def _bench_robot(repeats: int, progress: ProgressFn) -> dict:
    F = load_functions()
    ctrl, base = make_controller("ifotsmc"), BUILTIN["paper"]
    n = len(ROBOT_RUNS) + 2
    progress(1, n, "continuous compiled run (the reference)")
    continuous_s, _ = _median_run(ctrl, base, repeats)
    rows, lines = (
        [],
        [
            f"One 10 s ARBFNN-IFOTSMC (full-order) run on `paper`, end to end, median of {repeats}:",
            f"  continuous loop, compiled (today's run)      {continuous_s * 1e3:7.2f} ms",
        ],
    )
    for i, (label, hw) in enumerate(ROBOT_RUNS, 2):
        progress(i, n, f"sampled-data run: {label}")
        sc = replace(base, **{"sampling": Sampling(control_rate_hz=1000), **hw})
        med, r = _median_run(ctrl, sc, repeats)
        ratio = med / continuous_s
        rows.append({"run": label, "median_s": med, "rollout_s": r.wall_s, "ratio": ratio})
        lines.append(f"  sampled: {label:55s} {med * 1e3:7.2f} ms  x{ratio:.2f} "
                     f"(target <= x{TARGETS['ratio_sampled']:g})")  # fmt: skip
    lines.append(
        "First build of a sampled loop's rollout (2 s, 16-bit encoder, 1 ms plant steps; "
        "C generation, passes, gcc; each on an empty cache):"
    )
    builds = []
    for rate in BUILD_RATES_HZ:
        progress(n, n, f"sampled-data build at {rate} Hz, both forms")
        row = _build_times(ctrl, base, F, rate)
        builds.append(row)
        if row is None:
            lines.append(f"  {rate:4d} Hz: skipped (no C compiler)")
            continue
        head = f"  {rate:4d} Hz ({row['substeps']:2d} plant steps a period):"
        lines.append(f"{head} a plant step a call {row['plant_step_s']:6.2f} s   the period "
                     f"unrolled {row['unrolled_s']:6.2f} s   ratio "
                     f"{row['plant_step_s'] / row['unrolled_s']:.2f}")  # fmt: skip
    progress(n, n, "exported C controller: step time")
    step = _c_step_times(ctrl, base, F, repeats)
    if step is None:
        lines.append("  exported C controller: skipped (no C compiler)")
    else:
        lines.append(
            f"  exported C controller (fivebar_ifotsmc_step, Levant, 2^16 encoder): "
            f"{step['min_us']:.2f} us per step (median {step['median_us']:.2f} us; target <= "
            f"{TARGETS['c_controller_step_us']:g} us)"
        )
    return {"continuous_s": continuous_s, "sampled": rows, "builds": builds,
            "c_controller_step": step,
            "targets": {k: TARGETS[k] for k in ("ratio_sampled", "c_controller_step_us")},
            "repeats": repeats, "lines": lines}  # fmt: skip


def _build_times(ctrl, base, F, rate: float) -> dict | None:
    """Seconds to compile one sampled loop's rollout at ``rate`` (Hz) as the toolbox runs it,
    a plant step a call, and as the period unrolled into one function (what it ran before),
    each from the loop's CasADi functions on an empty cache; the unrolled period's SX is built
    before its clock starts. None without a C compiler."""
    sc = replace(base, duration_s=2.0, sampling=Sampling(control_rate_hz=rate, plant_dt_s=1e-3),
                 sensors=Sensors(encoder_counts_per_rev=2**16, estimator="difference"))  # fmt: skip
    loop = scenario_loop(ctrl, sc, F)
    steps, held, unrolled = sc.loop_steps, loop.fixed_step(sc.dt_s), loop.unrolled_step()
    forms = {"plant_step_s": (held.step, held.final, held.step_times(steps), held.substeps),
             "unrolled_s": (unrolled.step, unrolled.final, unrolled.times(steps), 1)}  # fmt: skip
    out: dict = {"rate_hz": rate, "substeps": held.substeps}
    previous = os.environ.get("FIVEBAR_SMC_CACHE")
    try:
        for name, args in forms.items():
            with tempfile.TemporaryDirectory() as tmp:
                os.environ["FIVEBAR_SMC_CACHE"] = tmp
                start = time.perf_counter()
                if compile_rollout(*args) is None:
                    return None
                out[name] = time.perf_counter() - start
    finally:
        if previous is None:
            os.environ.pop("FIVEBAR_SMC_CACHE", None)
        else:
            os.environ["FIVEBAR_SMC_CACHE"] = previous
    return out


def _c_step_times(ctrl, base, F, repeats: int) -> dict | None:
    """Min and median microseconds of the exported controller's ``step`` in C."""
    cc = c_compiler()
    if cc is None:
        return None
    sensors = Sensors(encoder_counts_per_rev=2**16, estimator="levant")
    with tempfile.TemporaryDirectory() as tmp:
        exp = export_controller(ctrl, replace(base, sensors=sensors), tmp, functions=F)
        r = run_experiment(ctrl, exp.scenario, functions=F)
        q = sensors.quantum_rad
        measured = q * np.floor(r.theta / q + 0.5)  # what the encoders read
        np.hstack([measured, r.theta_d, r.dtheta_d, r.ddtheta_d]).astype(float).tofile(
            os.path.join(tmp, "samples.bin")
        )
        sym = exp.symbol
        main = _TIMING_MAIN.replace("SYMBOL_UP", sym.upper()).replace("SYMBOL", sym)
        with open(os.path.join(tmp, "timing.c"), "w") as fh:
            fh.write(main)
        subprocess.run([cc, "-O2", "timing.c", f"{sym}.c", f"{sym}_law.c", "-o", "timing", "-lm"],
                       cwd=tmp, check=True, capture_output=True)  # fmt: skip
        out = subprocess.run(["./timing", "samples.bin", str(repeats)], cwd=tmp, check=True,
                             capture_output=True, text=True).stdout  # fmt: skip
    times = [float(v) * 1e6 for v in out.split()]
    return {"min_us": min(times), "median_us": statistics.median(times), "samples": len(r.t)}


#: What the peers must reproduce before they are timed: ours to this (rad, on theta).
PEER_AGREEMENT_RAD = 1e-12
#: Issue 26's targets against the peers (printed, never asserted): one 10 s run end to end
#: against the numba port (times faster), what our run spends outside its rollout (ms), and
#: a batch against the best peer (times the runs per second).
PEER_TARGETS = {"single_vs_numba": 1.4, "outside_rollout_ms": 0.3, "batch_vs_best_peer": 5.0}
#: Warm runs whose median is our time outside the rollout: a few tenths of a millisecond
#: beside a rollout of 7 - 12 ms, it moves with the host over a handful of runs.
OUTSIDE_RUNS = 41
#: Batches of ours and of each peer timed in turn (:func:`_in_turn`): a batch takes seconds,
#: long enough for the machine's speed to drift between two timed minutes apart.
BATCH_PAIRS = 3
PEERS = {"numba": (numba_available, NumbaClosedLoop), "jax": (jax_available, JaxClosedLoop)}


def bench_peers(
    repeats: int = 7, *, batch: int = 1000, progress: ProgressFn = no_progress
) -> dict[str, object]:
    """Our compiled loop against the tools a user would pick instead: numba and JAX.

    Each peer is an honest port of the same closed loop (full-order ARBFNN-IFOTSMC on
    ``paper``, 10 s at 1 ms, RK4; :mod:`fivebar_smc.toolbox.interop.numba_loop`,
    :mod:`~fivebar_smc.toolbox.interop.jax_loop`), verified against our run to
    :data:`PEER_AGREEMENT_RAD` before it is timed, and skipped (said so) when not installed
    (``pip install ".[bench]"``). Rows: one run (ours end to end and rollout alone; min and
    median of ``repeats`` after a warm-up) and a ``batch`` of sampled plants, final states
    only, on every core (ours: scalar compiled rollouts on threads, and the SIMD lanes).
    Each peer's run and batch are timed in turn with ours (``repeats`` runs,
    :data:`BATCH_PAIRS` batches), and each ratio is the median of the pairs' ratios.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        return _bench_peers(max(1, int(repeats)), batch, progress)


def _stats(times: list[float]) -> dict[str, float]:
    return {"min_s": min(times), "median_s": statistics.median(times)}


def _our_batch(ctrl, sc, F, batch: int) -> dict:
    """Our ``batch`` of sampled plants, final states only: scalar compiled rollouts on
    threads, then the SIMD lanes where the machine has them.

    Returns
    -------
    dict
        ``x0s``, ``ps`` (the batch's initial states and parameter columns), ``finals`` (the
        scalar path's final states), ``scalar_s`` and ``lanes_s`` (wall times, s; None
        without lanes), ``lane_diff`` (the lanes' largest difference from the scalar
        path, rad; None without lanes) and ``run`` (runs the batch again, on the lanes where
        the machine has them: what a peer's batch is timed in turn with).
    """
    loop = scenario_loop(ctrl, sc, F)
    scenarios = sample_scenarios(sc, batch, 0)[0]
    x0s, ps = batch_inputs(ctrl, scenarios, F, loop)
    inputs = loop.inputs(sc.steps, sc.dt_s)
    runs = [(x0s[:, k], ps[:, k], *inputs.args) for k in range(batch)]
    only_final = Integration(dt=sc.dt_s, save_every=sc.steps)
    scalar = build_rollout(loop, sc.steps, integration=only_final)
    scalar.batch(runs[:4])
    start = time.perf_counter()
    scalar_out = scalar.batch(runs)
    scalar_s = time.perf_counter() - start
    lanes = build_batch_rollout(loop, sc.steps, integration=Integration(dt=sc.dt_s))
    lanes_s, lane_diff, again = None, None, lambda: scalar.batch(runs)
    if lanes.backend == "lanes":
        again = lambda: lanes.batch(runs, final_only=True)  # noqa: E731
        lanes.batch(runs[:4], final_only=True)
        start = time.perf_counter()
        lane_out = lanes.batch(runs, final_only=True)
        lanes_s = time.perf_counter() - start
        lane_diff = max(float(np.abs(a[0][:4, -1] - b[0][:4, -1]).max())
                        for a, b in zip(scalar_out, lane_out, strict=True))  # fmt: skip
    return {"x0s": x0s, "ps": ps, "finals": [x[:, -1] for x, _ in scalar_out],
            "scalar_s": scalar_s, "lanes_s": lanes_s, "lane_diff": lane_diff, "run": again}  # fmt: skip


def _final_difference(got: np.ndarray, want: np.ndarray) -> float:
    """Largest difference of the final angles (rad) of runs ``got`` (rows of states) and
    ``want`` (rows whose first entries are the angles)."""
    return max(float(np.abs(g[:2] - w[:2]).max()) for g, w in zip(got, want, strict=True))


def _in_turn(ours: Callable[[], object], theirs: Callable[[], object], repeats: int) -> dict:
    """``repeats`` pairs of one call of ``ours`` and one of ``theirs``, the order alternating:
    a drift of the machine's speed falls on both of a pair, so the median of the pairs' ratios
    (theirs over ours) holds where a ratio of two medians taken minutes apart does not.
    Returns ``ours`` and ``theirs`` (:func:`_stats` of their seconds) and ``ratio``."""
    mine, peer = [], []
    for k in range(repeats):
        for which in ((mine, ours), (peer, theirs))[:: 1 if k % 2 == 0 else -1]:
            start = time.perf_counter()
            which[1]()
            which[0].append(time.perf_counter() - start)
    ratios = [t / o for t, o in zip(peer, mine, strict=True)]
    return {"ours": _stats(mine), "theirs": _stats(peer), "ratio": statistics.median(ratios)}


def _time_peer(port, sc, ctrl, single: dict, ours: dict, repeats: int, batch: int,
               our_run: Callable[[], object] | None = None) -> dict:  # fmt: skip
    """One peer's row: verified against our run (``single``: its ``x0``, ``refs`` and
    ``final`` state) and on four runs of our batch (``ours``: :func:`_our_batch`'s) to
    :data:`PEER_AGREEMENT_RAD`, then timed on one run (``repeats``; with ``our_run``, our
    end-to-end run, in turn with it: ``paired``, :func:`_in_turn`) and on the batch; where it
    disagrees, only ``skipped`` (with the disagreement) and the agreements so far."""
    x0, refs = single["x0"], single["refs"]
    loop_p = port(sc, ctrl.params)
    agree = _final_difference([loop_p.simulate(x0, refs, sc.dt_s)], [single["final"]])
    row: dict = {"agreement_rad": agree, "compile_s": dict(loop_p.compile_s)}
    if not agree <= PEER_AGREEMENT_RAD:
        return {**row, "skipped": f"one run disagrees with ours by {agree:.3g} rad "
                f"(allowed {PEER_AGREEMENT_RAD:g}): not timed"}  # fmt: skip
    if our_run is not None:  # its runs timed in turn with ours are its single runs' figures
        row["paired"] = _in_turn(our_run, lambda: loop_p.simulate(x0, refs, sc.dt_s), repeats)
        one_run = row["paired"]["theirs"]
    else:
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            loop_p.simulate(x0, refs, sc.dt_s)
            times.append(time.perf_counter() - start)
        one_run = _stats(times)
    x0s, ps = ours["x0s"].T, ours["ps"].T
    plants, models = ps[:, :23], ps[:, 23:40]
    first = loop_p.simulate_batch(x0s[:4], plants[:4], models[:4], refs, sc.dt_s)  # compiles
    row["batch_agreement_rad"] = _final_difference(first, ours["finals"][:4])
    row["compile_s"] = dict(loop_p.compile_s)
    if not row["batch_agreement_rad"] <= PEER_AGREEMENT_RAD:
        return {**row, "single": one_run, "skipped": "its batch disagrees with ours by "
                f"{row['batch_agreement_rad']:.3g} rad (allowed {PEER_AGREEMENT_RAD:g}): not timed"}  # fmt: skip
    finals = []

    def their_batch() -> None:
        finals[:] = [loop_p.simulate_batch(x0s, plants, models, refs, sc.dt_s)]

    if ours.get("run") is not None:  # in turn with ours: the machine's drift falls on both
        pairs = _in_turn(ours["run"], their_batch, BATCH_PAIRS)
        row["batch_paired"] = {**pairs, "batches": BATCH_PAIRS,
                               "ours_runs_per_s": batch / pairs["ours"]["median_s"]}  # fmt: skip
        batch_s = pairs["theirs"]["median_s"]
    else:
        start = time.perf_counter()
        their_batch()
        batch_s = time.perf_counter() - start
    row["batch_agreement_rad"] = _final_difference(finals[0], ours["finals"])
    return {**row, "single": one_run, "batch_runs_per_s": batch / batch_s}


def _ratio(ours: float | None, peer: float | None) -> float | None:
    return None if ours is None or peer is None else ours / peer


def _peer_ratios(ours: dict, peers: dict) -> dict:
    """Each timed peer's ratios (one run: the median of the ratios of runs timed in turn
    with ours where it has them, ``paired``, else its median over ours; batch: the same of
    batches timed in turn, ``batch_paired``, else our runs per second over its), and those
    against the issue's targets: one run against numba, the batch against the best peer (the
    most runs per second), and our run's time outside its rollout (ms, median)."""
    ours_batch = ours["batch_lanes_runs_per_s"] or ours["batch_scalar_runs_per_s"]
    per_peer = {
        name: {"single": v["paired"]["ratio"] if "paired" in v
               else _ratio(v["single"]["median_s"], ours["single"]["median_s"]),
               "batch": v["batch_paired"]["ratio"] if "batch_paired" in v
               else _ratio(ours_batch, v.get("batch_runs_per_s"))}
        for name, v in peers.items() if "single" in v
    }  # fmt: skip
    batches = {k: v["batch_runs_per_s"] for k, v in peers.items() if "batch_runs_per_s" in v}
    best = max(batches, key=batches.get, default=None)
    return {
        "per_peer": per_peer,
        "single_vs_numba": per_peer.get("numba", {}).get("single"),
        "best_batch_peer": best,
        "batch_vs_best_peer": None if best is None else per_peer[best]["batch"],
        "outside_rollout_ms": ours["outside_rollout_ms"],
    }


def _peers_lines(ours: dict, peers: dict, ratios: dict, batch: int, repeats: int) -> list[str]:
    """The printed lines of :func:`bench_peers`, from its figures: every ratio with both
    of its figures, and the issue's targets (:data:`PEER_TARGETS`)."""
    t = PEER_TARGETS
    one, roll = ours["single"], ours["rollout"]
    ours_batch = ours["batch_lanes_runs_per_s"] or ours["batch_scalar_runs_per_s"]
    lines = [
        f"One 10 s run of ARBFNN-IFOTSMC (full-order) on `paper`, and a batch of {batch} sampled plants "
        f"(final states only, {os.cpu_count()} cores); one run: min / median of {repeats}:",
        f"  ours, end to end             {one['min_s'] * 1e3:7.2f} / {one['median_s'] * 1e3:7.2f} ms "
        f"(rollout alone {roll['min_s'] * 1e3:.2f} / {roll['median_s'] * 1e3:.2f} ms; outside it "
        f"{ratios['outside_rollout_ms']:.2f} ms, the median of {OUTSIDE_RUNS} warm runs, target <= "
        f"{t['outside_rollout_ms']:g} ms)",
        f"  ours, batch, scalar C        {ours['batch_scalar_runs_per_s']:7.1f} runs/s",
    ]
    if ours["batch_lanes_runs_per_s"] is not None:
        lines.append(f"  ours, batch, {lane_isa()} lanes      {ours['batch_lanes_runs_per_s']:7.1f} runs/s "
                     f"(within {ours['lanes_vs_scalar_rad']:.2g} rad of the scalar path)")  # fmt: skip
    for name, v in peers.items():
        if "skipped" in v:
            lines.append(f"  {name}: skipped: {v['skipped']}")
            continue
        compile_text = ", ".join(f"{k} {s:.2f} s" for k, s in v["compile_s"].items())
        r = ratios["per_peer"][name]
        if "paired" in v:
            pair = v["paired"]
            against = (f"ours {pair['ours']['median_s'] * 1e3:.2f} ms against its "
                       f"{pair['theirs']['median_s'] * 1e3:.2f} ms (medians of {repeats} runs each, "
                       f"timed in turn), x{r['single']:.2f} (the median of the pairs' ratios)")  # fmt: skip
        else:
            against = (f"ours {one['median_s'] * 1e3:.2f} ms against its "
                       f"{v['single']['median_s'] * 1e3:.2f} ms (medians), x{r['single']:.2f}")  # fmt: skip
        if "batch_paired" in v:
            pairs = v["batch_paired"]
            batch_against = (f"ours {pairs['ours_runs_per_s']:.1f} against its "
                             f"{v['batch_runs_per_s']:.1f} runs/s (medians of {pairs['batches']} "
                             f"batches each, timed in turn), x{r['batch']:.2f} (the median of the "
                             "pairs' ratios)")  # fmt: skip
        else:
            batch_against = (f"ours {ours_batch:.1f} against its {v['batch_runs_per_s']:.1f} "
                             f"runs/s, x{r['batch']:.2f}")  # fmt: skip
        lines += [
            f"  {name:5s} one run {v['single']['min_s'] * 1e3:7.2f} / {v['single']['median_s'] * 1e3:7.2f} ms: "
            + against,
            f"        batch {v['batch_runs_per_s']:7.1f} runs/s: " + batch_against,
            f"        agrees with ours to {v['agreement_rad']:.2g} rad (one run), {v['batch_agreement_rad']:.2g} rad "
            f"(batch); compile {compile_text}" + (f"; devices {v['devices']}" if "devices" in v else ""),
        ]  # fmt: skip
    single, best = ratios["single_vs_numba"], ratios["batch_vs_best_peer"]
    lines.append(
        "  targets: one run against numba "
        + ("(not timed)" if single is None else f"x{single:.2f}") + f" (target >= x{t['single_vs_numba']:g}); "
        + "batch against the best peer "
        + ("(none timed)" if best is None else f"({ratios['best_batch_peer']}) x{best:.2f}")
        + f" (target >= x{t['batch_vs_best_peer']:g})"
    )  # fmt: skip
    return lines


def _jax_devices(spread: bool) -> str:
    """How many devices the JAX batch ran on, and why."""
    import jax

    how = (
        "one per core, set by the bench" if spread else "XLA_FLAGS as found, or JAX already started"
    )
    return f"{jax.device_count()} ({how})"


def _bench_peers(repeats: int, batch: int, progress: ProgressFn) -> dict:
    n = 3 + len(PEERS)
    progress(1, n, "ours: one run")
    F = load_functions()
    ctrl, sc = make_controller("ifotsmc"), BUILTIN["paper"]
    ends, rolls, r = _timed_runs(ctrl, sc, repeats)
    traj = run_setup(sc, F).trajectory
    single = {"x0": np.concatenate([r.theta[0], r.dtheta[0], ctrl.initial_state(2)]),
              "final": np.concatenate([r.theta[-1], r.dtheta[-1]]),
              "refs": reference_samples(traj, sc.steps, sc.dt_s)}  # fmt: skip

    progress(2, n, f"ours: a batch of {batch} sampled plants (scalar, then lanes)")
    mine = _our_batch(ctrl, sc, F, batch)

    # As a JAX user with a batch would: one XLA device per core (before JAX starts).
    spread = spread_over_cores()
    peers = {}
    for i, (name, (available, port)) in enumerate(PEERS.items(), 3):
        progress(i, n, f"peer: {name}")
        if not available():
            peers[name] = {"skipped": f"{name} is not installed (pip install '.[bench]')"}
            continue
        peers[name] = _time_peer(port, sc, ctrl, single, mine, repeats, batch,
                                 our_run=lambda: run_experiment(ctrl, sc))  # fmt: skip
        if name == "jax":
            peers[name]["devices"] = _jax_devices(spread)

    progress(n, n, "ratios")
    lanes_s = mine["lanes_s"]
    # What a run spends outside its rollout (inputs, result, provenance): per run, then the
    # median of OUTSIDE_RUNS warm runs.
    o_ends, o_rolls, _ = _timed_runs(ctrl, sc, OUTSIDE_RUNS)
    outside_ms = statistics.median(e - r for e, r in zip(o_ends, o_rolls, strict=True)) * 1e3
    ours = {"single": _stats(ends), "rollout": _stats(rolls), "outside_rollout_ms": outside_ms,
            "batch_scalar_runs_per_s": batch / mine["scalar_s"],
            "batch_lanes_runs_per_s": None if lanes_s is None else batch / lanes_s,
            "lanes": lane_isa(), "lanes_vs_scalar_rad": mine["lane_diff"]}  # fmt: skip
    ratios = _peer_ratios(ours, peers)
    return {"ours": ours, "peers": peers, "ratios": ratios, "targets": PEER_TARGETS,
            "agreement_required_rad": PEER_AGREEMENT_RAD, "batch": batch, "repeats": repeats,
            "lines": _peers_lines(ours, peers, ratios, batch, repeats)}  # fmt: skip
