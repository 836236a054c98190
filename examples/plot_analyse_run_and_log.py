"""
Analyse a saved run and a robot's log
=====================================

The metrics take anything with the attributes they read (``t``, ``u``, ``s``, ``e`` …),
so a run saved to a file and a robot's ROS 2 bag are analysed as a fresh result is. Here
a run is saved as ``fivebar-smc simulate --out`` saves it and read back; then a small ROS
2 bag is written with rosbags' own writer, as a robot's ``/joint_states`` would be
recorded, and read by the toolbox's log reader with a mapping of topics and fields, as
``fivebar-smc analyze run.bag --map …`` does.
"""

# %%
# A saved run
# -----------
# ``to_npz`` and ``to_csv`` write a result with its provenance;
# :func:`~fivebar_smc.analysis.load_saved` reads either (or the folder ``simulate --out``
# wrote) as :class:`~fivebar_smc.analysis.SavedSignals`, and every metric takes it.
import tempfile
import textwrap
from dataclasses import replace
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from fivebar_smc.analysis import (
    chattering,
    load_log,
    load_saved,
    parse_map,
    reaching_time,
    tracking_errors,
)
from fivebar_smc.toolbox import BUILTIN, make_controller, run_experiment

folder = tempfile.TemporaryDirectory(
    prefix="analyse-"
)  # removed at the end
tmp = Path(folder.name)
# μ2 = 2/3, the surface's theorem's value for μ1 = 0.5 (Table 2: 0.6).
law = make_controller("ifotsmc", mu2=2 / 3)
run = run_experiment(law, replace(BUILTIN["nominal"], duration_s=4.0))
run.to_npz(tmp / "result.npz")
saved = load_saved(tmp / "result.npz")
print("saved:", saved.label, "-", len(saved.t), "samples")


def report(signals):
    """The figures both sources are judged by."""
    steady = tracking_errors(signals)["steady"].max_joint_error_rad
    print("  max |e| in [1, 3) s:", [f"{x:.2e}" for x in steady], "rad")
    print(
        "  TV(u)/s in [1, 3) s:",
        np.round(chattering(signals, window=(1.0, 3.0)).tv_per_s, 3),
        "N m/s",
    )
    reach = [
        None if x is None else round(x, 3)
        for x in reaching_time(signals)
    ]
    print(
        "  time until |s| stays below 1e-2 rad/s² (the default band):",
        reach,
        "s",
    )


report(saved)

# %%
# A robot's log
# -------------
# The robot here is the same run, recorded as a robot's drivers would record it: joint
# angles and torques as ``sensor_msgs/JointState`` on ``/joint_states`` at 500 Hz with
# ``header.stamp``, the desired angles on ``/reference`` and the law's sliding variable on
# ``/smc/s`` as ``std_msgs/Float64MultiArray`` at 250 Hz (no header: the reader takes the
# log's receive time). One ``/joint_states`` message, at 2 s, is lost.
store = get_typestore(Stores.ROS2_HUMBLE)
T = store.types
epoch_ns = 1_766_500_000 * 10**9  # stamps as a robot's clock gives them


def stamp(t):
    ns = epoch_ns + round(t * 1e9)
    return T["builtin_interfaces/msg/Time"](
        sec=ns // 10**9, nanosec=ns % 10**9
    )


def array(x):
    layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    return T["std_msgs/msg/Float64MultiArray"](
        layout=layout, data=np.asarray(x, float)
    )


JS, ARRAY = (
    "sensor_msgs/msg/JointState",
    "std_msgs/msg/Float64MultiArray",
)
bag = tmp / "robot_run"
with Writer(
    bag, version=9, storage_plugin=StoragePlugin.SQLITE3
) as writer:
    joints = writer.add_connection("/joint_states", JS, typestore=store)
    reference = writer.add_connection(
        "/reference", ARRAY, typestore=store
    )
    sliding = writer.add_connection("/smc/s", ARRAY, typestore=store)
    for k in range(0, len(run.t), 2):  # 500 Hz from the 1 kHz run
        t, ns = run.t[k], epoch_ns + round(run.t[k] * 1e9)
        if k != 2000:  # the lost message
            header = T["std_msgs/msg/Header"](
                stamp=stamp(t), frame_id=""
            )
            msg = T[JS](
                header=header,
                name=["j1", "j2"],
                position=run.theta[k],
                velocity=run.dtheta[k],
                effort=run.u[k],
            )
            writer.write(joints, ns, store.serialize_cdr(msg, JS))
        writer.write(
            reference,
            ns,
            store.serialize_cdr(array(run.theta_d[k]), ARRAY),
        )
        if k % 4 == 0:  # 250 Hz
            writer.write(
                sliding, ns, store.serialize_cdr(array(run.s[k]), ARRAY)
            )

# %%
# The mapping names each signal's topic, field and joints, as ``analyze --map`` does; the
# reader aligns the topics on the fastest one's stamps and says how, in its notes, with
# the lost message.
mapping = parse_map(
    [
        "theta=/joint_states:position:j1,j2",
        "u=/joint_states:effort:j1,j2",
        "theta_d=/reference:data:0,1",
        "s=/smc/s:data",
    ]
)
log = load_log(bag, mapping)
for note in log.notes:
    print(textwrap.fill("note: " + note, 68, subsequent_indent="  "))
print("log:", len(log.t), "samples over", f"{log.t[-1]:.3f} s")
report(log)

# %%
# Left, the sliding variable of joint 1 as saved (1 kHz) and as logged (recorded at
# 250 Hz, interpolated onto the 500 Hz time base). Right, the torque of joint 1 around the
# lost message at 2 s: the log's samples lie on the saved run's, with one step of 4 ms.
fig, (ax0, ax1) = plt.subplots(
    1, 2, figsize=(10, 4), layout="constrained"
)
ax0.semilogy(
    saved.t, np.abs(saved.s[:, 0]) + 1e-16, lw=1, label="saved run"
)
ax0.semilogy(
    log.t, np.abs(log.s[:, 0]) + 1e-16, "--", lw=1, label="robot log"
)
ax0.set(
    xlabel="t (s)",
    ylabel="|s₁| (rad/s²)",
    title="sliding variable of joint 1",
)
m = (saved.t >= 1.98) & (saved.t <= 2.02)
ax1.plot(
    saved.t[m], saved.u[m, 0], "-", lw=1, label="saved run (1 kHz)"
)
m = (log.t >= 1.98) & (log.t <= 2.02)
ax1.plot(
    log.t[m],
    log.u[m, 0],
    "o",
    ms=4,
    label="robot log (500 Hz, one lost)",
)
ax1.set(
    xlabel="t (s)",
    ylabel="u₁ (N m)",
    title="torque of joint 1 around 2 s",
)
for ax in (ax0, ax1):
    ax.legend(fontsize="small")

folder.cleanup()
