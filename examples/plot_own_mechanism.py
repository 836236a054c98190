"""
A mechanism of your own
=======================

A mechanism is a TOML description of planar links on revolute joints (see
:doc:`/mechanisms` for every key). Here a reader describes a two-joint arm of their own in
a vertical plane, a forearm carrying a gripper near its tip, lets the toolbox derive its
dynamics from the Lagrangian, evaluates them at one configuration, and has the paper's
proposed law draw a figure-eight with it.
"""

# %%
# The description
# ---------------
# Absolute angles (each from +x, counter-clockwise), gravity along -y, the forearm's
# centre of mass at 70 % of its length (the gripper), and the payload as a parameter of
# its own so that a scenario can change it. The description is data: its expressions are
# read by the toolbox's own small grammar, nothing in it runs.
import tempfile
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from fivebar_smc.analysis import tracking_errors
from fivebar_smc.toolbox import (
    BUILTIN,
    MechanismModel,
    Trajectory,
    load_mechanism,
    make_controller,
    run_experiment,
)

DESCRIPTION = """
name = "gripper-arm"
summary = "2R arm, vertical plane, a gripper near the forearm's tip"
gravity_m_s2 = [0.0, "-g"]

[parameters]
l1 = 0.35
l2 = 0.30
m1 = 1.2
m2 = 0.6
payload = 0.3  # kg, at the forearm's centre of mass
r1 = "l1 / 2"
r2 = "0.7 * l2"
I1 = "m1 * l1**2 / 12"
I2 = "(m2 + payload) * l2**2 / 12"
g = 9.81

[[chains]]
name = "arm"
angles = "absolute"

[[chains.links]]                  # from the base outwards
name = "upper"
length = "l1"
com = "r1"
mass = "m1"
inertia = "I1"
actuated = true

[[chains.links]]
name = "fore"
length = "l2"
com = "r2"
mass = "m2 + payload"
inertia = "I2"
actuated = true

[end_effector]
point = "arm"

[assembly]
ik_seed_rad = [-0.3, 1.2]  # the inverse kinematics' branch: elbow low
"""

folder = tempfile.TemporaryDirectory(
    prefix="arm-"
)  # removed at the end
path = Path(folder.name) / "gripper-arm.toml"
path.write_text(DESCRIPTION)
arm = load_mechanism(path)
print(f"{arm.name}: {arm.n} actuated joints")
print("parameters:", ", ".join(arm.parameter_names))

# %%
# Its dynamics at one configuration
# ---------------------------------
# ``arm.functions()`` derives the dynamics (sympy), generates the CasADi functions and
# caches them, keyed by the description's text. ``M`` (kg m²) and ``G`` (N m) are the
# mass matrix and the gravity torques of ``M_a(q) θ̈ + C_a(q, θ̇) θ̇ + G_a(q) = τ`` at the
# actuated angles ``theta`` (rad) and rates ``dtheta`` (rad/s), ``P`` the end-effector
# (m); ``d["C"]`` holds ``C_a`` (kg m²/s).
model = MechanismModel(arm.functions(), arm.values())
d = model.dynamics([-0.2, 1.1], [0.5, -0.3])
print("P =", np.round(d["P"], 4), "m")
print("M =", np.round(d["M"], 5).tolist(), "kg m^2")
print("G =", np.round(d["G"], 4).tolist(), "N m")

# %%
# A figure-eight with the proposed law
# ------------------------------------
# The scenario names the description's file and changes one parameter: the true arm
# carries a heavier payload than its default, and the controllers' model scales every
# centre of mass by 0.9 (the paper's model error). ``size_m`` are the eight's half-widths:
# it spans ``centre_m ± size_m`` in x and y. The scenario starts from the built-in
# ``nominal`` one: no friction and no disturbance.
eight = Trajectory(
    kind="figure-eight",
    centre_m=(0.30, 0.25),
    size_m=(0.08, 0.04),
    period_s=4.0,
)
scenario = replace(
    BUILTIN["nominal"],
    name="gripper-arm, heavier payload",
    mechanism=str(path),
    parameters=(("payload", 0.5),),
    trajectory=eight,
    duration_s=6.0,
)
# μ2 = 2/3, the surface's theorem's value for μ1 = 0.5 (Table 2 prints
# 0.6, which the toolbox runs as printed, with a warning).
law = make_controller("ifotsmc", mu2=2 / 3)
result = run_experiment(law, scenario)
# The metrics' windows: transient [0, 1) s, steady [1, 3) s, and from
# 3 s to the end (named after the paper's disturbance at 3 s; there is
# none here).
for window, errors in tracking_errors(result).items():
    largest = [f"{x:.2e}" for x in errors.max_joint_error_rad]
    print(f"max joint error, {window}:", largest, "rad")

# %%
# The arm starts at rest at the eight's centre while the path leaves it at speed, so the
# first two seconds are the law's reaching transient; after it the joint errors ``e =
# theta - theta_d`` (rad) stay near 1e-6 rad. Left, the arm drawn at eight instants of
# its last period.
fig, (ax0, ax1) = plt.subplots(
    1, 2, figsize=(10, 4.2), layout="constrained"
)
values = dict(zip(arm.parameter_names, arm.values(), strict=True))
l1, l2 = values["l1"], values["l2"]
for k in np.searchsorted(result.t, np.linspace(2.0, 5.5, 8)):
    th1, th2 = result.theta[k]
    elbow = l1 * np.array([np.cos(th1), np.sin(th1)])
    tip = elbow + l2 * np.array([np.cos(th2), np.sin(th2)])
    ax0.plot(
        [0, elbow[0], tip[0]],
        [0, elbow[1], tip[1]],
        "o-",
        color="0.7",
        lw=1,
        ms=3,
    )
ax0.plot(
    result.P_d[:, 0], result.P_d[:, 1], "k--", lw=2, label="desired"
)
ax0.plot(result.P[:, 0], result.P[:, 1], lw=1, label="actual")
ax0.set(
    title="gripper-arm", xlabel="x (m)", ylabel="y (m)", aspect="equal"
)
ax0.legend(fontsize="small")
ax1.semilogy(
    result.t, np.abs(result.e) + 1e-16, label=["joint 1", "joint 2"]
)
ax1.set(title="joint errors", xlabel="t (s)", ylabel="|e| (rad)")
ax1.legend(fontsize="small")

folder.cleanup()
