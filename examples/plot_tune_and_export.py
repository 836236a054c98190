"""
Tune a law's gains, then export it as C
=======================================

The real robot's question: which gains, and what runs on the robot's computer. Here
computed-torque control (``ctc``) is tuned for a robot that samples at 500 Hz, reads a
16-bit encoder through Levant's differentiator and drives 5 N m motors; the tuned law is
then exported as a deployable C controller, and the exported closed loop (the controller
on the exported simulated robot, in C alone) is compiled and run against the Python run.
"""

# %%
# The robot and the search
# ------------------------
# :func:`~fivebar_smc.toolbox.tune` runs seeded differential evolution over the law's
# declared gains (``Kp`` in 1/s², ``Kd`` in 1/s, each one value for both joints); each
# generation is one batched compiled rollout with the gains as runtime parameters. It
# minimises the largest joint error after 1 s (rad); a run whose torque exceeds 3 N m
# anywhere is infeasible (a budget below the motors' 5 N m, which would clip any torque
# anyway). 3 s of the paper's scenario, so with its friction but before its 2 N m
# disturbance, which starts at 3 s; 200 simulations, a small budget for a gallery.
import subprocess
import tempfile
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from fivebar_smc.analysis import tracking_errors
from fivebar_smc.toolbox import (
    BUILTIN,
    Actuator,
    Sampling,
    Sensors,
    TuningSettings,
    export_controller,
    for_joints,
    make_controller,
    parse_settings,
    run_experiment,
    search_space,
    tune,
)

robot = replace(
    BUILTIN["paper"],
    name="robot",
    duration_s=3.0,
    sampling=Sampling(control_rate_hz=500),
    sensors=Sensors(encoder_counts_per_rev=2**16, estimator="levant"),
    actuator=Actuator(torque_limit_Nm=(5.0,)),
)
baseline = make_controller("ctc")
print(
    "searched:",
    [(g.field, g.low, g.high) for g in search_space(baseline)],
)
tuning = tune(
    baseline,
    robot,
    settings=TuningSettings(torque_limit_Nm=3.0),
    budget=200,
    seed=0,
)
print(f"{tuning.evaluations} simulations in {tuning.wall_s:.1f} s")
print(
    "baseline:",
    tuning.baseline_params,
    f"max |e| after 1 s {tuning.baseline['objective']:.3g} rad",
)
print(
    "tuned:   ",
    {k: round(v, 1) for k, v in tuning.best_params.items()},
    f"max |e| after 1 s {tuning.best['objective']:.3g} rad",
)

# %%
# The tuned law, as ``simulate --set`` would build it
# ---------------------------------------------------
# :func:`~fivebar_smc.toolbox.parse_settings` reads ``KEY=VALUE`` settings as the command
# line does (a per-joint gain given once is set on every joint); the gains to six digits.
settings = [f"{k}={v:.6g}" for k, v in tuning.best_params.items()]
print(
    "fivebar-smc simulate --controller ctc --set",
    " --set ".join(settings),
)
# for_joints writes each gain out for the five-bar's two joints.
tuned = for_joints(
    make_controller("ctc", **parse_settings("ctc", settings)), 2
)
runs = {
    "baseline": run_experiment(baseline, robot),
    "tuned": run_experiment(tuned, robot),
}
for label, r in runs.items():
    print(
        f"{label}: max |e| in [1, 3) s",
        [
            f"{x:.2e}"
            for x in tracking_errors(r)["steady"].max_joint_error_rad
        ],
        f"rad; peak |u| {np.abs(r.u).max():.2f} N m",
    )

# %%
# The C controller
# ----------------
# :func:`~fivebar_smc.toolbox.export_controller` writes the law with its estimator and
# torque limit as C (a state struct, ``init`` and ``step``; no allocation, no globals), the
# scenario's simulated robot and the closed loop in C, into a temporary folder here.
folder = tempfile.TemporaryDirectory(
    prefix="ctc-c-"
)  # removed at the end
exported = export_controller(tuned, robot, Path(folder.name) / "ctc")
print(exported.symbol, "-", exported.n_states, "numbers of state")
for f in exported.files:
    print(f"  {f.name:24s} {f.stat().st_size:>9,d} bytes")

# %%
# The exported closed loop, compiled and run: it prints ``t``, the angles and the rates
# at every control period (2 ms). The robot's C is built at ``-O0``, as its README advises
# for a quick build (the toolbox needs a C compiler anyway: its rollouts are compiled C);
# the angles agree with the Python run of the same tuned law.
src, sym = exported.folder, exported.symbol
objects = []
for name, opt in (
    (f"{sym}.c", "-O2"),
    (f"{sym}_law.c", "-O2"),
    (f"{exported.plant}.c", "-O0"),
):
    subprocess.run(["cc", opt, "-c", name], cwd=src, check=True)
    objects.append(name.replace(".c", ".o"))
build = [
    "cc",
    "-O2",
    "closed_loop.c",
    *objects,
    "-o",
    "closed_loop",
    "-lm",
]
subprocess.run(build, cwd=src, check=True)
out = subprocess.run(
    ["./closed_loop"],
    cwd=src,
    check=True,
    capture_output=True,
    text=True,
)
c_run = np.loadtxt(
    out.stdout.splitlines()
)  # t, theta (2), dtheta (2) per row

py = runs["tuned"]
# The Python run's rows at the C loop's times.
k = np.searchsorted(py.t, c_run[:, 0] - 1e-9)
gap = np.abs(c_run[:, 1:3] - py.theta[k]).max()
print(
    f"C closed loop: {len(c_run)} samples;",
    f"largest angle gap to Python {gap:.1e} rad",
)

fig, ax = plt.subplots(figsize=(8, 3.6), layout="constrained")
for label, r in runs.items():
    ax.semilogy(
        r.t,
        np.abs(r.e).max(axis=1) + 1e-16,
        lw=1,
        label=f"{label} (Python)",
    )
c_error = np.abs(c_run[:, 1:3] - py.theta_d[k]).max(axis=1)
ax.semilogy(
    c_run[:, 0],
    c_error + 1e-16,
    "k:",
    lw=1.5,
    label="tuned, exported C loop",
)
ax.set(
    xlabel="t (s)",
    ylabel="max |e| (rad)",
    title="ctc on the sampled robot, 500 Hz",
)
ax.legend(fontsize="small")

folder.cleanup()
