"""
Reproduce Fig. 4 and the claims table
=====================================

The paper's Fig. 4 shows the end-effector of the five-bar following its circle under the
proposed ARBFNN-IFOTSMC and the two rivals, RBFNN-SMC and RBFNN-TSMC. Here the same
experiment runs as ``fivebar-smc report`` runs it: every law of the report on every
built-in scenario over the paper's full 10 s at its 1 ms RK4 step (nothing is shortened),
and the claims table is judged by the report's own code from the measured figures.
"""

# %%
# The report's runs
# -----------------
# ``run_all``, from the report's own module ``fivebar_smc.toolbox.app.reproduction``,
# runs the five laws of the report (the printed and the full-order IFOTSMC surface,
# RBFNN-SMC, RBFNN-TSMC and the model-based IFOTSMC) on ``paper``, ``nominal`` and
# ``smooth-friction``: 15 runs of 10 s, each a compiled rollout, keyed by
# ``(scenario, label)``. A run that leaves the workspace is returned up to that
# point, with ``diverged_at_s`` set.
import textwrap

import matplotlib.pyplot as plt

from fivebar_smc.analysis import summarize
from fivebar_smc.toolbox.app.reproduction import (
    RUNS,
    evaluate_claims,
    run_all,
)

runs = run_all()
for (scenario, label), r in runs.items():
    if r.diverged:
        at = round(r.diverged_at_s, 3)
        print(f"{label} on {scenario}: diverged at {at} s")

# %%
# Fig. 4: the end-effector paths
# ------------------------------
# ``P`` and ``P_d`` are the actual and desired end-effector positions (m), one row per
# sample. With the paper's friction and disturbance (left) no law stays on the circle;
# without them (right) the full-order IFOTSMC's path lies on the desired one.
labels = ["IFOTSMC full-order", "RBFNN-SMC", "RBFNN-TSMC"]
fig, axes = plt.subplots(1, 2, figsize=(10, 4.6), layout="constrained")
for ax, scenario in zip(axes, ["paper", "nominal"], strict=True):
    ref = runs[(scenario, labels[0])]
    ax.plot(ref.P_d[:, 0], ref.P_d[:, 1], "k--", lw=2, label="desired")
    for label in labels:
        r = runs[(scenario, label)]
        ax.plot(
            r.P[:, 0],
            r.P[:, 1],
            lw=1,
            label=label + (" (diverged)" if r.diverged else ""),
        )
    ax.set(
        title=f"end-effector path, {scenario}",
        xlabel="x (m)",
        ylabel="y (m)",
    )
    ax.set(xlim=(0.0, 0.132), ylim=(0.11, 0.23), aspect="equal")
    ax.legend(fontsize=7)

# %%
# The claims table
# ----------------
# ``evaluate_claims``, the report's judge, rules on each of the paper's claims from
# the metrics of these runs (:func:`~fivebar_smc.analysis.summarize`, in the report's
# windows: re-reaching from 3 s on every scenario) with the thresholds of the report;
# the continuity claim runs six more 3 s runs at dt and dt / 2.
metrics = {
    key: summarize(r, disturbance_onset_s=3.0)
    for key, r in runs.items()
}


def wrapped(label, text):
    """``text`` after ``label``, wrapped to the page's width."""
    return textwrap.fill(
        text, 68, initial_indent=label, subsequent_indent="    "
    )


for claim in evaluate_claims(runs, metrics):
    print(wrapped("* ", claim.claim))
    print(wrapped("  measured: ", claim.measured))
    print(wrapped("  verdict: ", claim.verdict), end="\n\n")

print("laws of the report:", ", ".join(label for label, _, _ in RUNS))
