"""The sampled-data loop (DESIGN §12): it converges to the continuous loop, and each piece of
hardware (hold, delay, encoder, noise, saturation, lag) does exactly what it says."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from mechanism_scenarios import JOINTS, SCENARIOS, described_scenario

from fivebar_smc.toolbox import Integration, rerun, run_batch, run_experiment
from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.sim.backend import build_rollout
from fivebar_smc.toolbox.sim.experiment import batch_inputs, scenario_loop
from fivebar_smc.toolbox.sim.hardware import Actuator, Sampling, Sensors
from fivebar_smc.toolbox.sim.scenario import BUILTIN

pytestmark = pytest.mark.filterwarnings("ignore::fivebar_smc.toolbox.errors.TheoryWarning")

#: Every piece of hardware at once, at 500 Hz with two plant steps a period.
REAL = {
    "sampling": Sampling(control_rate_hz=500, delay_samples=1),
    "sensors": Sensors(encoder_counts_per_rev=2**14, noise_rad=2e-5, estimator="levant"),
    "actuator": Actuator(torque_limit_Nm=(3.0,), lag_s=0.004),
}


def scenario(name="paper", duration=2.0, **changes):
    return replace(BUILTIN[name], duration_s=duration, **changes)


def max_error(r, start=0.5):
    return float(np.abs(r.e[r.t >= start]).max())


def test_an_ideal_table_is_the_continuous_loop_bit_for_bit():
    sc = scenario()
    a = run_experiment("ifotsmc", sc)
    b = run_experiment(
        "ifotsmc", replace(sc, sampling=Sampling(), sensors=Sensors(), actuator=Actuator())
    )
    np.testing.assert_array_equal(a.theta, b.theta)
    assert a.u_cmd is a.u  # the continuous loop's command is its torque


@pytest.mark.slow
@pytest.mark.parametrize("controller", ["ctc", "ifotsmc", "sta"])
def test_the_sampled_loop_converges_to_the_continuous_one_at_first_order(controller):
    # A zero-order hold and Euler-updated law states are first-order in the period: each
    # fourfold rate cuts the gap to the continuous loop (at the same plant step) about fourfold.
    gaps = []
    for rate in (1000, 4000, 16000):
        sc = scenario("nominal", 1.0, dt_s=1 / rate)
        c = run_experiment(controller, sc)
        s = run_experiment(controller, replace(sc, sampling=Sampling(control_rate_hz=rate)))
        assert np.all(np.diff(s.t) == pytest.approx(1 / rate))
        gaps.append(np.abs(c.theta - s.theta).max())
    assert gaps[0] < 1e-3  # already close at 1 kHz
    assert gaps[1] < gaps[0] / 3 and gaps[2] < gaps[1] / 3, gaps


def test_at_the_scenario_rate_the_smooth_laws_keep_their_figures():
    # At 1/dt with ideal sensors the figures a reader compares are the continuous loop's
    # for the laws with a continuous torque (the switching laws chatter at the sample rate).
    for controller, name, rel in [("ctc", "nominal", 0.01), ("ctc", "paper", 0.01),
                                  ("ifotsmc", "nominal", 0.01), ("sta", "paper", 0.02)]:  # fmt: skip
        sc = scenario(name, 4.0)
        c = run_experiment(controller, sc)
        s = run_experiment(controller, replace(sc, sampling=Sampling(control_rate_hz=1000)))
        assert max_error(s, 1.0) == pytest.approx(max_error(c, 1.0), rel=rel), (controller, name)


def test_vm_and_compiled_sampled_loops_agree_bit_for_bit():
    sc = scenario(**REAL)
    a = run_experiment("ifotsmc", sc)
    b = run_experiment("ifotsmc", sc, integration=Integration(backend="vm"))
    for name in ("theta", "dtheta", "u", "u_cmd", "s", "F_hat"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)


@pytest.mark.parametrize("rate", [500, 125])
def test_a_period_of_several_plant_steps_is_the_unrolled_period_bit_for_bit(rate, functions):
    # Where a period has several plant steps, the loop's step is one of them and the law runs
    # where w's last entry says a sample is: its samples (states, signals, the last sample's)
    # are those of the whole period unrolled into one function, in the virtual machine.
    from fivebar_smc.toolbox.codegen.rollout import VMRollout, fixed_step_rollout

    sc = scenario(duration=0.4, **{**REAL, "sampling": Sampling(rate, delay_samples=1)})
    ctrl = make_controller("ifotsmc")
    loop = scenario_loop(ctrl, sc, functions)
    steps, substeps, n = sc.loop_steps, loop.substeps, loop.n
    assert substeps == 1000 // rate and steps == round(0.4 * rate)
    x0s, ps = batch_inputs(ctrl, [sc], functions, loop)
    w, w_end = loop.inputs(steps, sc.dt_s).args
    assert w.shape == (4 * n + 1, steps * substeps) and w_end[-1] == 1.0
    assert w[-1].tolist() == ([1.0] + [0.0] * (substeps - 1)) * steps
    xs, ys = build_rollout(loop, steps, integration=Integration(dt=sc.dt_s))(
        x0s[:, 0], ps[:, 0], w, w_end
    )
    unrolled = loop.unrolled_step()
    period = VMRollout(fixed_step_rollout(unrolled.step, unrolled.final, unrolled.times(steps)))
    # The period's state is the step's without the held command, its last n entries.
    xu, yu = period(x0s[:-n, 0], ps[:, 0], w[: 4 * n, ::substeps], w_end[: 4 * n])
    assert xs.shape == (loop.n_states, steps + 1) and yu.shape == ys.shape
    np.testing.assert_array_equal(xs[:-n], xu)
    np.testing.assert_array_equal(ys, yu)
    assert np.abs(xs[:2, -1] - xs[:2, 0]).max() > 1e-3  # a run that moved


def test_the_compiled_step_does_not_grow_with_the_plant_steps_a_period(functions):
    # One plant step a call, whatever the rate: the step is the same size at 500 and 20 Hz (to
    # the constants that fold), where the period unrolled into one function grows with its 2
    # and 50 plant steps.
    ctrl = make_controller("ifotsmc")
    loops = [scenario_loop(ctrl, scenario(sampling=Sampling(rate)), functions)
             for rate in (500, 20)]  # fmt: skip
    assert [loop.substeps for loop in loops] == [2, 50]
    sizes = [loop.step.n_instructions() for loop in loops]
    assert abs(sizes[0] - sizes[1]) <= 0.01 * sizes[0], sizes
    assert loops[1].unrolled_step().step.n_instructions() > 10 * sizes[1]


def test_a_slow_loop_of_many_plant_steps_runs():
    # 1000 plant steps a period (50 Hz, 20 us): refused while the period was unrolled into one
    # function; a plant step a call takes it.
    sc = scenario("nominal", 1.0, sampling=Sampling(control_rate_hz=50, plant_dt_s=2e-5))
    r = run_experiment("ctc", sc)
    np.testing.assert_allclose(r.t, np.arange(51) * 0.02, rtol=0, atol=1e-15)  # the samples
    assert np.isfinite(r.theta).all() and np.abs(r.theta[-1] - r.theta[0]).max() > 1e-3


def test_saturation_clips_the_command_and_nothing_else():
    sc = scenario(actuator=Actuator(torque_limit_Nm=(0.6, 0.4)))  # the law asks for 0.83 N m
    r = run_experiment("smc", sc, on_divergence="return")
    limits = np.array([0.6, 0.4])
    np.testing.assert_array_equal(r.u, np.clip(r.u_cmd, -limits, limits))
    assert np.abs(r.u).max(axis=0).tolist() == limits.tolist()  # it did saturate
    assert (np.abs(r.u_cmd) > limits).any(axis=0).all()


def test_a_one_sample_delay_applies_the_previous_command():
    sc = scenario(sampling=Sampling(control_rate_hz=500, delay_samples=1))
    r = run_experiment("ctc", sc)
    np.testing.assert_array_equal(r.u[0], [0.0, 0.0])
    np.testing.assert_array_equal(r.u[1:], r.u_cmd[:-1])
    assert np.all(np.diff(r.t) == pytest.approx(2e-3))


def test_the_motor_lag_is_first_order():
    # Over one period the command c is held, so tau(T) = c + (tau(0) - c) exp(-T / lag);
    # RK4 at h / lag = 0.1 is exact to about (h / lag)^5 / 120 = 1e-7 of |tau - c|.
    lag, T = 0.01, 1e-3
    sc = scenario(actuator=Actuator(torque_limit_Nm=(4.0,), lag_s=lag))
    r = run_experiment("ctc", sc)
    c = np.clip(r.u_cmd[:-1], -4, 4)
    want = c + (r.u[:-1] - c) * math.exp(-T / lag)
    np.testing.assert_allclose(r.u[1:], want, atol=2e-7 * np.abs(r.u[:-1] - c).max())
    np.testing.assert_array_equal(r.u[0], [0.0, 0.0])  # the motors start at rest


def test_the_law_reads_the_quantised_angles(functions):
    # The controller alone, evaluated at the encoder's reading of each state of a run,
    # gives the command the loop recorded (u_law: no actuator here); at the exact
    # angles it gives another.
    sc = scenario(
        duration=0.5, sensors=Sensors(encoder_counts_per_rev=2**10, estimator="difference")
    )
    ctrl = make_controller("ctc")
    loop = scenario_loop(ctrl, sc, functions)
    roll = build_rollout(loop, sc.loop_steps, integration=Integration(dt=sc.dt_s))
    x0s, ps = batch_inputs(ctrl, [sc], functions, loop)
    inputs = loop.inputs(sc.loop_steps, sc.dt_s)
    xs, ys = roll(x0s[:, 0], ps[:, 0], *inputs.args)
    u_cmd = loop.split(ys)["u_cmd"]
    q = 2 * math.pi / 2**10
    lay = loop.layout
    for k in (0, 7, 100, 400):
        theta = xs[lay["theta"], k]
        c = np.concatenate([xs[lay["z"], k], xs[lay["estimator"], k], xs[lay["held"], k]])
        r_k = inputs.args[0][:6, k]
        rest = (xs[lay["dtheta"], k], r_k, c, np.zeros(2), ps[:, 0])
        u = loop.controller_step(0.0, q * np.floor(theta / q + 0.5), *rest)[0]
        np.testing.assert_allclose(np.asarray(u).ravel(), u_cmd[k], rtol=1e-12, atol=1e-12)
        exact = loop.controller_step(0.0, theta, *rest)[0]
        assert np.abs(np.asarray(exact).ravel() - u_cmd[k]).max() > 1e-9


def test_noise_is_seeded():
    base = scenario(duration=1.0)
    runs = [run_experiment("ctc", replace(base, sensors=Sensors(noise_rad=1e-4, noise_seed=s,
                                                                estimator="difference")))
            for s in (0, 0, 1)]  # fmt: skip
    np.testing.assert_array_equal(runs[0].theta, runs[1].theta)
    assert np.abs(runs[0].theta - runs[2].theta).max() > 1e-8
    quiet = run_experiment("ctc", replace(base, sensors=Sensors(estimator="difference")))
    assert np.abs(quiet.theta - runs[0].theta).max() > 1e-8


def test_estimators_degrade_accuracy_in_the_order_a_reader_expects():
    # On the nominal plant, the proposed law with an ideal sensor tracks to 1e-7 rad;
    # differenced 16-bit encoder readings cost it orders of magnitude, and the filter or
    # Levant's differentiator (with an L of 1e3 rad/s³, enough for this law) win much of
    # that back.
    err = {}
    for est in ("ideal", "difference", "filtered", "levant"):
        counts = None if est == "ideal" else 2**16
        sensors = Sensors(encoder_counts_per_rev=counts, estimator=est, levant_lipschitz=1e3)
        sc = scenario("nominal", 3.0, sensors=sensors)
        err[est] = max_error(run_experiment("ifotsmc", sc), 1.0)
    assert err["ideal"] < 1e-6
    assert err["difference"] > 100 * err["ideal"]
    assert err["filtered"] < err["difference"] / 5 and err["levant"] < err["difference"] / 5


def test_a_sampled_run_is_rerun_bit_for_bit_from_its_provenance():
    r = run_experiment("ifotsmc", scenario(**REAL))
    assert r.provenance["scenario"]["sensors"]["estimator"] == "levant"
    again = rerun(r.provenance)
    np.testing.assert_array_equal(r.theta, again.theta)
    np.testing.assert_array_equal(r.u_cmd, again.u_cmd)


def test_a_batch_of_sampled_scenarios_is_each_run_bit_for_bit():
    # The limits are values of the built loop: one build serves both.
    scs = [
        replace(scenario(), name=f"lim{v}", actuator=Actuator(torque_limit_Nm=(v,)))
        for v in (2.0, 3.5)
    ]
    for single, batched in zip([run_experiment("ctc", s) for s in scs], run_batch("ctc", scs),
                               strict=True):  # fmt: skip
        np.testing.assert_array_equal(single.theta, batched.theta)
        np.testing.assert_array_equal(single.u, batched.u)
    assert np.abs(run_batch("ctc", scs)[0].u).max() <= 2.0


def test_sampled_loops_refuse_variable_step_solvers():
    with pytest.raises(InputError, match=r"integrator 'cvodes': a sampled-data loop"):
        run_experiment("ctc", scenario(**REAL), integration=Integration(method="cvodes"))


# The sampled-data hardware on any mechanism (DESIGN §12, §15): 1, 2 and 3 joints, closed chains
# and a serial arm, with gravity or without. The virtual machine runs them (it runs the loop
# the compiled rollout runs, bit for bit: test_vm_and_compiled_sampled_loops_agree_bit_for_bit).
VM = Integration(backend="vm")


@pytest.mark.parametrize("mechanism", sorted(SCENARIOS))
def test_on_any_mechanism_the_sampled_loop_converges_to_the_continuous_one(mechanism, tmp_path):
    # Ideal sensors and actuator, the controller sampled at the plant's step: the hold and the
    # Euler-updated integral are first-order in the period T, so each fourfold rate cuts the
    # gap to the continuous loop about fourfold (3x allowed), on every joint count.
    base = described_scenario(tmp_path, mechanism, 0.5)  # no friction, no disturbance
    law = make_controller("ctc", Ki=(400.0,))  # a state of its own, advanced by Euler
    gaps = []
    for rate in (1000, 4000, 16000):
        sc = replace(base, dt_s=1 / rate)
        c = run_experiment(law, sc, integration=VM)
        s = run_experiment(law, replace(sc, sampling=Sampling(control_rate_hz=rate)),
                           integration=VM)  # fmt: skip
        assert s.theta.shape == c.theta.shape == (round(0.5 * rate) + 1, JOINTS[mechanism])
        gaps.append(np.abs(c.theta - s.theta).max())
    assert gaps[0] < 1e-3 and np.abs(c.e).max() > 10 * gaps[0]  # close, on a run that moved
    assert gaps[1] < gaps[0] / 3 and gaps[2] < gaps[1] / 3, gaps


@pytest.mark.parametrize("mechanism", sorted(SCENARIOS))
def test_on_any_mechanism_the_torque_limit_is_per_joint_or_broadcast(mechanism, tmp_path):
    # A limit per joint at half what the law asks clips exactly that joint's command; one
    # number applies to every joint; a list of another length is refused naming it.
    sc = described_scenario(tmp_path, mechanism, 0.5)
    hardware = {"sampling": Sampling(control_rate_hz=1000, delay_samples=1),
                "sensors": Sensors(encoder_counts_per_rev=2**16, noise_rad=1e-5,
                                   estimator="levant")}  # fmt: skip
    free = run_experiment("smc", replace(sc, **hardware), integration=VM)
    n = JOINTS[mechanism]
    limits = tuple(0.5 * np.abs(free.u_cmd).max(axis=0))
    assert len(limits) == n and min(limits) > 0
    for given, want in ((limits, np.array(limits)), ((min(limits),), np.full(n, min(limits)))):
        limited = replace(sc, **hardware, actuator=Actuator(torque_limit_Nm=given))
        r = run_experiment("smc", limited, integration=VM, on_divergence="return")
        np.testing.assert_array_equal(r.u[1:], np.clip(r.u_cmd[:-1], -want, want))  # delayed
        assert (np.abs(r.u_cmd) > want).any(axis=0).all()  # every joint saturated
        np.testing.assert_array_equal(rerun(r.provenance).theta, r.theta)  # its record re-runs it
    wrong = (1.0,) * (n + 1)
    with pytest.raises(InputError, match=rf"torque_limit_Nm=\[{', '.join(['1.0'] * (n + 1))}\]: "
                                         rf"needs 1 value \(every joint\) or {n}$"):  # fmt: skip
        run_experiment("smc", replace(sc, actuator=Actuator(torque_limit_Nm=wrong)))


def test_a_torque_limit_list_of_the_wrong_length_exits_2_in_one_line(capsys, tmp_path):
    from cli_runs import run

    described_scenario(
        tmp_path, "three-link-arm", 1.0, tables="[actuator]\ntorque_limit_Nm = [5.0, 4.0]\n"
    )
    code, out, err = run(capsys, "simulate", "--controller", "ctc", "--scenario",
                         str(tmp_path / "three-link-arm.toml"))  # fmt: skip
    assert code == 2 and not out and len(err.splitlines()) == 1, err
    assert "actuator.torque_limit_Nm=[5.0, 4.0]: needs 1 value (every joint) or 3" in err


def test_a_batch_of_sampled_scenarios_on_a_described_mechanism_is_each_run_bit_for_bit(tmp_path):
    # The compiled rollout of the sampled loop on another mechanism (the four-bar: its C builds
    # in seconds): scenarios differing in a mass and the torque limit, one build, each result
    # the single run's.
    base = described_scenario(tmp_path, "four-bar", 1.0)
    hardware = {"sampling": Sampling(control_rate_hz=500),
                "sensors": Sensors(encoder_counts_per_rev=2**14, estimator="difference")}  # fmt: skip
    scs = [replace(base, name=f"s{k}", parameters=(("m_BC", 0.5 + 0.3 * k),), **hardware,
                   actuator=Actuator(torque_limit_Nm=(0.05 + 0.05 * k,))) for k in range(2)]  # fmt: skip
    batch = run_batch("ctc", scs)
    for sc, batched in zip(scs, batch, strict=True):
        single = run_experiment("ctc", sc)
        np.testing.assert_array_equal(single.theta, batched.theta)
        np.testing.assert_array_equal(single.u, batched.u)
    assert np.abs(batch[0].u).max() == 0.05 and np.abs(batch[1].u).max() <= 0.1  # limits reached
    assert not np.array_equal(batch[0].theta, batch[1].theta)
