"""
A Monte-Carlo sweep on a local Dask cluster
===========================================

A sweep draws plants from the scenario's uncertainty ranges (seeded), runs the law on
each in batched compiled rollouts, and summarises every metric with 95 % intervals. The
same call runs here or on a cluster: give it a Dask scheduler's address and its chunks
go to the workers, with the same numbers as a local run. Here the cluster is a
``LocalCluster`` of two workers on this machine; on a real cluster, start ``dask
scheduler`` on one machine and ``dask worker tcp://HOST:8786`` on each (every machine
with ``pip install "fivebar-smc[dask]"`` and a C compiler), and pass
``scheduler="tcp://HOST:8786"``, or ``--scheduler tcp://HOST:8786`` to ``fivebar-smc
sweep`` and ``fivebar-smc tune``.
"""

# %%
# The sweep
# ---------
# 200 plants drawn from the default ranges of ``paper`` (±10 % on every mass, inertia and
# centre of mass, Coulomb friction 0–0.3 N m, viscous 0.5–0.9 N m s, a 0–2 N m
# disturbance from 2.5–3.5 s), over 4 s instead of the paper's 10, in chunks of 50 so
# that both workers get some. The workers are threads of this process
# (``processes=False``): the compiled rollout releases the GIL, so two threads use two
# cores, and a script that starts worker processes would need the ``if __name__ ==
# "__main__":`` guard that multiprocessing asks for, since each process re-imports it.
import textwrap
from dataclasses import replace

import matplotlib.pyplot as plt
import numpy as np
from distributed import LocalCluster

from fivebar_smc.toolbox import BUILTIN, make_controller, run_sweep

base = replace(BUILTIN["paper"], duration_s=4.0)
# μ2 = 2/3, the surface's theorem's value for μ1 = 0.5 (Table 2: 0.6).
law = make_controller("ifotsmc", mu2=2 / 3)
cluster = LocalCluster(
    n_workers=2,
    threads_per_worker=1,
    processes=False,
    dashboard_address=":0",  # its dashboard on any free port
)
with cluster:  # closed at the end of the block
    sweep = run_sweep(
        law,
        base,
        200,
        seed=0,
        scheduler=cluster.scheduler_address,
        chunk=50,
    )
print(
    f"{sweep.samples} runs in {sweep.wall_s:.1f} s:", sweep.controller
)
drawn = "drawn: " + ", ".join(sweep.names)
print(textwrap.fill(drawn, 68, subsequent_indent="  "))

# %%
# The same seed here, without the cluster, draws the same plants and gives the same
# figures, to the bit.
here = run_sweep(law, base, 200, seed=0, chunk=50)
print("the same plants:", np.array_equal(here.values, sweep.values))
same = here.summary() == sweep.summary()
print("the same summary, to the bit:", same)

# %%
# The summary
# -----------
# Each metric's mean with its 95 % interval (a bootstrap seeded by the sweep's seed) and
# its median and 95th percentile with their exact intervals (order statistics). The
# errors are the largest in the steady window [1, 3) s and after the disturbance (rad);
# ``tv_per_s`` is the total variation of the torque per second (N m/s).
summary = sweep.summary()
print(f"diverged: {summary['diverged_fraction']:.1%}")


def estimate(d, key):
    """An estimate of the summary with its 95 % interval, as text."""
    low, high = d[f"{key}_ci"]
    return f"{d[key]:.3g} [{low:.3g}, {high:.3g}]"


for metric in (
    "steady_max_joint_error_rad",
    "disturbed_max_joint_error_rad",
    "tv_per_s",
):
    d = summary[metric]
    print(metric)
    print(f"  mean {estimate(d, 'mean')}, median {estimate(d, 'p50')},")
    print(f"  95th percentile {estimate(d, 'p95')}")

# %%
# Left, the steady errors of the 200 plants, the mean's 95 % interval shaded; right, each
# plant's steady error against the Coulomb friction drawn for it: friction is what the law
# does not reject.
error = np.array([r["steady_max_joint_error_rad"] for r in sweep.rows])
fig, (ax0, ax1) = plt.subplots(
    1, 2, figsize=(10, 4), layout="constrained"
)
ax0.hist(
    sweep.metric("steady_max_joint_error_rad"), bins=25, color="0.6"
)
low, high = summary["steady_max_joint_error_rad"]["mean_ci"]
ax0.axvspan(
    low, high, color="C1", alpha=0.4, label="mean, 95 % interval"
)
ax0.set(
    xlabel="max joint error in [1, 3) s (rad)",
    ylabel="plants",
    title="steady error",
)
ax0.legend(fontsize="small")
k = sweep.names.index("coulomb_Nm")
ax1.scatter(sweep.values[:, k], error, s=8)
ax1.set(
    xlabel="Coulomb friction drawn (N m)",
    ylabel="max joint error in [1, 3) s (rad)",
    title="error against friction",
)
