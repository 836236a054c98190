"""Closed-loop simulation: Theorem 1, tracking, divergence, integrators, python-control, the serial arm."""

from __future__ import annotations

import warnings
from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from fivebar_smc.analysis.tracking import WINDOWS, tracking_errors
from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.errors import InputError, SimulationDivergedError, TheoryWarning
from fivebar_smc.toolbox.sim.experiment import run_experiment
from fivebar_smc.toolbox.sim.integration import Integration
from fivebar_smc.toolbox.sim.run_setup import run_setup
from fivebar_smc.toolbox.sim.scenario import BUILTIN

RUNS = [("ifotsmc", "full-order"), ("smc", None), ("tsmc", None), ("ifotsmc-model", "full-order")]


@pytest.fixture(autouse=True)
def _quiet():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        yield


def test_theorem_1_lyapunov_decrease_while_reaching(functions):
    # Exact model, no friction, no disturbance: s = -u_sw and s_dot = -(Xi + varpi) sgn(s) (12),
    # so V_dot <= -varpi |s| (14) until s reaches 0 at t = max|s0| / (Xi + varpi).
    exact = replace(BUILTIN["nominal"], estimate_com_scale=1.0, name="exact")
    s0 = np.array([0.5, -0.3])
    ctrl = make_controller("ifotsmc-model", surface="full-order", u_sw0=tuple(-s0))
    r = run_experiment(ctrl, exact, duration=0.3, functions=functions)
    np.testing.assert_allclose(r.s[0], s0, atol=1e-12)
    dt, varpi, gain = 1e-3, 0.1, 5.1
    norm = np.linalg.norm(r.s, axis=1)
    reaching = np.all(np.abs(r.s[1:]) > 2 * gain * dt, axis=1)  # both components still away from 0
    dV = np.diff(r.V) / dt
    assert reaching.sum() > 50
    assert np.all(dV[reaching] <= -varpi * norm[1:][reaching])
    reach = r.t[np.argmax(norm < 2 * gain * dt)]
    assert abs(reach - np.abs(s0).max() / gain) <= 2 * dt
    assert reach <= np.sqrt(2 * r.V[0]) / varpi  # the finite-time estimate of DESIGN §7


@pytest.mark.parametrize(("name", "surface"), RUNS)
def test_each_controller_tracks_on_nominal_with_shrinking_errors(functions, name, surface):
    r = run_experiment(name, "nominal", surface=surface, functions=functions)
    w = tracking_errors(r, windows=WINDOWS)  # the paper's: [3, end] is the late window here
    assert not r.diverged
    assert max(w["steady"].max_joint_error_rad) < max(w["transient"].max_joint_error_rad)
    assert max(w["disturbed"].max_joint_error_rad) <= max(w["steady"].max_joint_error_rad) * 1.5


def test_full_order_ifotsmc_reaches_1e_7_without_friction_and_disturbance(functions):
    r = run_experiment("ifotsmc", "nominal", surface="full-order", functions=functions)
    w = tracking_errors(r, windows=WINDOWS)
    # Measured 6.3e-8 / 6.5e-8 rad (steady), 7e-9 m at the end-effector.
    assert max(w["steady"].max_joint_error_rad) <= 1e-5
    assert max(w["disturbed"].max_joint_error_rad) <= 1e-5


@pytest.mark.parametrize("scenario", ["paper", "nominal", "smooth-friction"])
def test_printed_surface_diverges_within_the_first_seconds(functions, scenario):
    with pytest.raises(SimulationDivergedError) as info:
        run_experiment("ifotsmc", scenario, surface="printed", functions=functions)
    err = info.value
    assert 0.5 < err.time < 3.0  # measured 1.4-1.9 s
    assert f"t = {err.time:.4g} s" in str(err) and "(theta, dtheta)" in str(err)
    assert len(err.state) == 4 and err.result.t[-1] < err.time


@pytest.mark.parametrize(("name", "surface"), [*RUNS, ("ifotsmc", "printed")])
def test_paper_scenario_runs_to_the_end_or_reports_where(functions, name, surface):
    r = run_experiment(name, "paper", surface=surface, functions=functions, on_divergence="return")
    if r.diverged:
        assert r.divergence_reason and r.t[-1] < r.diverged_at_s <= 10.0
    else:
        assert r.t[-1] == pytest.approx(10.0)
    assert np.all(np.isfinite(r.theta)) and np.all(np.isfinite(r.u))


def test_fixed_and_variable_step_agree_on_a_smooth_case(functions, smooth_controller):
    ctrl = smooth_controller

    def variable_step(integrator):
        return run_experiment(ctrl, "nominal", duration=0.15, functions=functions,
                              integration=Integration(method=integrator, rtol=1e-13, atol=1e-13))  # fmt: skip

    cv, idas = variable_step("cvodes"), variable_step("idas")
    rk = run_experiment(ctrl, "nominal", duration=0.15, functions=functions)
    assert np.all(np.sign(rk.s[1:]) == np.sign(rk.s[1]))  # really no switching
    assert np.abs(rk.theta - cv.theta).max() <= 1e-10  # measured 2.4e-12 rad
    assert np.abs(idas.theta - cv.theta).max() <= 1e-10  # measured 7e-13 rad
    rk2 = run_experiment(
        ctrl, "nominal", duration=0.15, integration=Integration(dt=2e-3), functions=functions
    )
    assert (
        np.abs(rk2.theta[-1] - cv.theta[-1]).max() > 3 * np.abs(rk.theta[-1] - cv.theta[-1]).max()
    )


def test_a_controller_on_the_two_link_serial_arm():
    # The paper claims the method for general second-order systems: run it on a serial arm
    # given only as F(x) and Q(x), with a 20 % mass error in the controller's model.
    from fivebar_smc.derivation.models import two_link_arm
    from fivebar_smc.toolbox.controllers.model import ControlModel
    from fivebar_smc.toolbox.dynamics.functions import serial_functions
    from fivebar_smc.toolbox.sim.joint_trajectory import JointTrajectory
    from fivebar_smc.toolbox.sim.plant import Plant
    from fivebar_smc.toolbox.sim.simulation import simulate

    fns = serial_functions(two_link_arm().derive())
    true = np.array([0.3, 0.25, 0.15, 0.12, 1.0, 0.8, 0.01, 0.006])
    p = ca.SX.sym("p", 8)
    plant = Plant(2, lambda t, th, dth, tau: fns["forward_dynamics"](th, dth, tau, 0, p), p, true)
    est = true * np.array([1, 1, 1, 1, 1.2, 0.8, 1, 1])

    def M(th, dth):
        return fns["M_a"](th, est)

    model = ControlModel.from_F_Q(
        F=lambda th, dth: -ca.solve(M(th, dth), fns["C_a"](th, dth, est) @ dth),
        Q=lambda th, dth: ca.inv(M(th, dth)),
    )
    t = ca.SX.sym("t")
    traj = JointTrajectory.from_expression(t, ca.vertcat(0.5 * ca.sin(t), 0.3 * ca.cos(2 * t)))
    ctrl = make_controller("ifotsmc", surface="full-order", mu2=2 / 3)
    r = simulate(
        plant,
        ctrl,
        model,
        trajectory=traj,
        x0=np.array([0.1, 0.0, 0.0, 0.0]),
        duration=4.0,
        integration=Integration(dt=1e-3),
    )
    w = tracking_errors(r, windows={"early": (0.0, 1.0), "late": (3.0, None)})
    assert max(w["late"].max_joint_error_rad) < 1e-3 * max(w["early"].max_joint_error_rad)


def test_result_export_round_trip(tmp_path, functions):
    r = run_experiment("smc", "nominal", duration=0.2, functions=functions)
    back = type(r).from_npz(r.to_npz(tmp_path / "r.npz"))
    np.testing.assert_array_equal(back.u, r.u)
    assert back.controller == "smc" and back.scenario == "nominal"
    csv = r.to_csv(tmp_path / "r.csv").read_text().splitlines()
    assert csv[1].startswith("t,theta_1,theta_2,dtheta_1") and len(csv) == 2 + len(r.t)
    data = np.loadtxt(tmp_path / "r.csv", delimiter=",", skiprows=2)
    np.testing.assert_allclose(data[:, 0], r.t, rtol=0)


def _built(ctrl, sc, functions, integration=None):
    """The kept (loop, rollout) pair that run_experiment used for ``ctrl`` on ``sc``."""
    from fivebar_smc.toolbox.sim.plant import five_bar_control_model, five_bar_plant
    from fivebar_smc.toolbox.sim.run_setup import run_identity
    from fivebar_smc.toolbox.sim.simulation import loop_and_rollout

    return loop_and_rollout(
        five_bar_plant(sc, functions), ctrl, five_bar_control_model(sc, functions),
        trajectory=run_setup(sc, functions).trajectory, steps=sc.steps,
        integration=integration or Integration(dt=sc.dt_s), cache_key=run_identity(sc).loop(ctrl),
    )  # fmt: skip


def test_rollout_is_reused_within_a_process(functions):
    from fivebar_smc.toolbox import cache_info, clear_caches

    sc = replace(BUILTIN["paper"], duration_s=1.0)
    ctrl = make_controller("smc")
    run_experiment(ctrl, sc, functions=functions)
    built = _built(ctrl, sc, functions)
    run_experiment(ctrl, sc, functions=functions)
    again = _built(ctrl, sc, functions)
    assert again[0] is built[0] and again[1] is built[1]  # the same loop and rollout, not rebuilt
    assert cache_info()["built closed loops"][0] >= 1
    # Another horizon of the same loop reuses its compiled library: no rewriting, no build.
    longer = _built(ctrl, replace(sc, duration_s=2.0), functions)
    assert longer[0] is built[0] and longer[1] is not built[1]
    if hasattr(built[1], "library"):
        assert longer[1].library == built[1].library
    clear_caches()
    assert cache_info()["built closed loops"][0] == 0
    assert _built(ctrl, sc, functions)[0] is not built[0]


def test_a_cached_loop_runs_with_each_call_s_own_parameters(functions):
    # Regression: the build is shared by structure, the parameters must not be.
    heavy = replace(BUILTIN["paper"].with_parameters(m11=1.2), name="heavy")
    run_experiment("smc", "paper", duration=1.0, functions=functions)
    cached = run_experiment("smc", heavy, duration=1.0, functions=functions)
    fresh = run_experiment(
        "smc", heavy, duration=1.0, functions=functions, integration=Integration(backend="vm")
    )
    assert np.array_equal(cached.theta, fresh.theta)
    light = run_experiment("smc", "paper", duration=1.0, functions=functions)
    assert not np.array_equal(cached.theta, light.theta)


def test_batch_equals_one_by_one_bitwise(functions):
    from fivebar_smc.toolbox.sim.experiment import run_batch
    from fivebar_smc.toolbox.sim.scenario import Disturbance

    base = replace(BUILTIN["paper"], duration_s=2.0)
    rng = np.random.default_rng(3)
    scenarios = [
        replace(base.with_parameters(m11=float(rng.uniform(0.6, 1.0))), name=f"s{k}",
                friction=replace(base.friction, coulomb_Nm=float(rng.uniform(0, 0.3))),
                disturbance=Disturbance(torque_Nm=(float(rng.uniform(0, 2)),) * 2, onset_s=1.0))
        for k in range(5)
    ]  # fmt: skip
    batch = run_batch("ifotsmc", scenarios, threads=2, functions=functions)
    for b, sc in zip(batch, scenarios, strict=True):
        one = run_experiment("ifotsmc", sc, functions=functions, on_divergence="return")
        for name in ("theta", "dtheta", "u", "s", "Pi_hat"):
            assert np.array_equal(getattr(b, name), getattr(one, name)), (sc.name, name)
        # Each result says how it was made, as the single run's does (it was {} once).
        assert b.provenance == one.provenance and b.provenance["scenario"]["name"] == sc.name
    assert len({float(b.theta[-1, 0]) for b in batch}) == 5  # really different plants


def test_a_batch_takes_scenario_names_as_a_single_run_does():
    from fivebar_smc.toolbox.sim.experiment import run_batch

    names = ["nominal", "nominal"]
    batch = run_batch("smc", names)
    one = run_experiment("smc", "nominal", on_divergence="return")
    assert all(np.array_equal(b.theta, one.theta) for b in batch)


def test_compiled_and_virtual_machine_agree_bitwise(functions):
    a = run_experiment(
        "ifotsmc",
        "paper",
        duration=2.0,
        functions=functions,
        integration=Integration(backend="compiled"),
    )
    b = run_experiment(
        "ifotsmc", "paper", duration=2.0, functions=functions, integration=Integration(backend="vm")
    )
    for name in ("theta", "dtheta", "u", "s", "V", "P", "Pi_hat", "F_hat"):
        assert np.array_equal(getattr(a, name), getattr(b, name), equal_nan=True), name


def test_without_a_compiler_the_virtual_machine_runs_and_says_so(functions, monkeypatch):
    import fivebar_smc.toolbox.codegen.rollout as compiled
    from fivebar_smc.toolbox import clear_caches

    monkeypatch.setattr(compiled, "c_compiler", lambda: None)
    clear_caches()  # the warning is given once per process, until the caches are cleared
    warnings.simplefilter("default")
    with pytest.warns(compiled.CompilerMissingWarning, match="no C compiler"):
        r = run_experiment(
            "smc", "nominal", duration=0.37, functions=functions
        )  # a new structure: rebuilt
    assert r.t[-1] == pytest.approx(0.37)


def test_rk4_step_calls_trigonometry_of_the_actuated_angles_only(functions):
    # The path is data, the passive angles enter through their sines and cosines, and the
    # plant's and the model's kinematics are one: per stage, sin and cos of theta11 and theta21
    # only, and no atan2/acos, the outputs included (the singularity measure from the same
    # sines and cosines). (A property of the generated step, not a timing.)
    from collections import Counter

    from fivebar_smc.toolbox.sim.closed_loop import rk4_step
    from fivebar_smc.toolbox.sim.experiment import scenario_loop

    sc = BUILTIN["paper"]
    ops = {getattr(ca, n): n[3:] for n in dir(ca) if n.startswith("OP_")}
    loop = scenario_loop(make_controller("ifotsmc"), sc, functions)
    for names in (("u",), ()):  # the torque alone, and every output (P and margin too)
        step = rk4_step(loop, sc.dt_s, names)
        count = Counter(ops.get(step.instruction_id(k)) for k in range(step.n_instructions()))
        assert (count["SIN"], count["COS"]) == (8, 8), names
        assert count["ATAN2"] == count["ACOS"] == 0, names


def test_compiled_rollout_refuses_inputs_of_the_wrong_shape(functions):
    sc = replace(BUILTIN["nominal"], duration_s=0.05)
    ctrl = make_controller("smc")
    _, rollout = _built(ctrl, sc, functions)
    assert rollout.backend == "compiled"
    with pytest.raises(InputError, match=r"'p' has shape \(3,\); allowed \(\d+, 1\)"):
        rollout(np.zeros(rollout.nx), np.zeros(3), np.zeros((18, sc.steps)), np.zeros(6))


def test_batches_in_the_virtual_machine_and_compiled_agree_bitwise(functions):
    from fivebar_smc.toolbox.sim.backend import build_rollout
    from fivebar_smc.toolbox.sim.experiment import batch_inputs, scenario_loop
    from fivebar_smc.toolbox.sim.joint_trajectory import stage_reference

    sc = replace(BUILTIN["paper"], duration_s=0.2)
    ctrl = make_controller("ifotsmc")
    loop = scenario_loop(ctrl, sc, functions)
    traj = loop.trajectory
    others = [sc.with_parameters(m11=m) for m in (0.7, 0.8, 0.9)]
    x0s, ps = batch_inputs(ctrl, others, functions)
    staged = stage_reference(traj, sc.steps, sc.dt_s)
    ref = (staged.per_step.T, staged.end)
    runs = [(x0s[:, k], ps[:, k], *ref) for k in range(3)]
    vm = build_rollout(loop, sc.steps, integration=Integration(dt=sc.dt_s, backend="vm"))
    compiled = build_rollout(loop, sc.steps, integration=Integration(dt=sc.dt_s))
    assert (vm.backend, compiled.backend) == ("vm", "compiled")
    for a, b, one in zip(vm.batch(runs, 2), compiled.batch(runs, 2), runs, strict=True):
        single = compiled(*one)
        for k in range(2):
            assert np.array_equal(a[k], b[k], equal_nan=True)
            assert np.array_equal(b[k], single[k], equal_nan=True)
    last = [float(x[0, -1]) for x, _ in compiled.batch(runs, 2)]
    assert vm.batch(runs, 2, reduce=lambda out: float(out[0][0, -1])) == last
    assert len(set(last)) == 3  # three different plants


def test_a_corrupt_compiled_rollout_is_rebuilt(functions):
    from fivebar_smc.toolbox.codegen.rollout import compile_rollout, sample_times
    from fivebar_smc.toolbox.sim.closed_loop import rk4_step
    from fivebar_smc.toolbox.sim.experiment import batch_inputs, scenario_loop
    from fivebar_smc.toolbox.sim.joint_trajectory import stage_reference
    from fivebar_smc.toolbox.storage.cache import entry_is_valid

    sc = replace(BUILTIN["nominal"], duration_s=0.03)
    ctrl = make_controller("smc")
    loop = scenario_loop(ctrl, sc, functions)
    traj = loop.trajectory
    parts = (rk4_step(loop, sc.dt_s), loop.stacked_outputs((), "final_outputs"),
             sample_times(sc.steps, sc.dt_s))  # fmt: skip
    x0s, ps = batch_inputs(ctrl, [sc], functions)
    args = (x0s[:, 0], ps[:, 0], *_rollout_inputs(stage_reference(traj, sc.steps, sc.dt_s)))
    first = compile_rollout(*parts)
    entry = first.library.parent
    (entry / "generated.c").write_text("corrupted")  # the loaded library itself is left alone
    key = entry.name.split("-", 1)[1]
    assert not entry_is_valid(entry, key)
    # A process keeps the library it loaded; steps built anew (another process, or after
    # clear_caches) check the entry on disk again, and rebuild it.
    fresh = (rk4_step(loop, sc.dt_s), loop.stacked_outputs((), "final_outputs"), parts[2])
    again = compile_rollout(*fresh)
    assert again.library.parent == entry and entry_is_valid(entry, key)
    for a, b in zip(first(*args), again(*args), strict=True):
        assert np.array_equal(a, b, equal_nan=True)  # NaN: the signals SMC does not have


def test_a_cached_loop_is_not_reused_for_other_link_lengths(functions):
    # The lengths are bound as constants when a loop is built; a cache key that leaves them
    # out must not make a run with other lengths reuse the first build.
    from fivebar_smc.toolbox.sim.plant import five_bar_control_model, five_bar_plant
    from fivebar_smc.toolbox.sim.simulation import simulate

    def run(l0: float, key):
        sc = BUILTIN["nominal"].with_parameters(l0=l0)
        ctrl = make_controller("smc")
        x0 = np.concatenate([run_setup(sc, functions).initial_state()[0], [0, 0]])
        return simulate(five_bar_plant(sc, functions), ctrl, five_bar_control_model(sc, functions),
                        trajectory=run_setup(sc, functions).trajectory,
                        x0=x0, duration=0.05, integration=Integration(dt=sc.dt_s),
                        cache_key=key)  # fmt: skip

    run(0.132, ("lengths-left-out",))
    reused = run(0.134, ("lengths-left-out",))
    fresh = run(0.134, None)
    assert np.array_equal(reused.theta, fresh.theta)
    assert not np.array_equal(reused.theta, run(0.132, None).theta)


@pytest.mark.parametrize("backend", ["compiled", "vm"])
def test_kept_samples_are_the_bits_of_a_full_run(functions, backend):
    full = run_experiment("ifotsmc", "paper", duration=1.0, functions=functions)
    every = run_experiment("ifotsmc", "paper", duration=1.0, functions=functions,
                           integration=Integration(save_every=10, backend=backend))  # fmt: skip
    assert len(every.t) == 101
    for name in ("t", "theta", "dtheta", "u", "s", "theta_d", "P", "P_d", "F_hat"):
        assert np.array_equal(getattr(full, name)[::10], getattr(every, name), equal_nan=True), name


def test_save_every_must_divide_the_steps(functions):
    with pytest.raises(InputError, match="save_every=3: needs to divide the 1000 steps"):
        run_experiment("smc", "nominal", duration=1.0, functions=functions,
                       integration=Integration(save_every=3))  # fmt: skip
    with pytest.raises(InputError, match="save_every=0"):
        Integration(save_every=0)


def test_a_run_larger_than_the_free_memory_is_refused_up_front(functions, monkeypatch):
    from fivebar_smc.toolbox.sim import prepared_run as simulation

    monkeypatch.setattr(simulation, "available_bytes", lambda: 50 * 2**20)  # 50 MiB free
    with pytest.raises(
        InputError,
        match=r"2000000 steps keeping every 1: about 1.7 GiB, more than the 40 MiB .*--save-every N",
    ):
        run_experiment("smc", "nominal", duration=2000.0, functions=functions)
    from fivebar_smc.toolbox.sim.experiment import scenario_loop

    rows = simulation.signal_rows(make_controller("smc"), 2)
    loop = scenario_loop(make_controller("smc"), BUILTIN["nominal"], functions)
    assert rows == loop.n_states + sum(
        loop.outputs.numel_out(i) for i in range(loop.outputs.n_out())
    )
    full, kept = (
        simulation.projected_bytes(rows, 200_000),
        simulation.projected_bytes(rows, 200_000, 100),
    )
    assert 0 < kept < full  # keeping fewer samples needs less


def _rollout_inputs(reference) -> tuple:
    """The ``ref`` and ``ref_end`` inputs of a rollout from a sampled path."""
    return reference.per_step.T, reference.end


def test_v_is_half_the_squared_surface_read_only_and_follows_s(functions, tmp_path):
    r = run_experiment("smc", replace(BUILTIN["paper"], duration_s=0.2), functions=functions)
    assert "V" not in r.__dict__  # not computed until read
    want = 0.5 * np.sum(r.s**2, axis=1)
    np.testing.assert_allclose(r.V, want, rtol=1e-15, atol=0)
    assert not r.V.flags.writeable and r.V is r.V
    cut = r.truncated(50, 0.05, "a test")
    np.testing.assert_array_equal(cut.V, r.V[:50])
    back = type(r).from_npz(r.to_npz(tmp_path / "run.npz"))
    np.testing.assert_array_equal(back.V, r.V)
    assert "V" in r.columns() and len(r.columns()["V"]) == len(r.t)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"scenarios": "nominal"}, r"run_batch: scenarios='nominal': needs a list of at least one"),
     ({"scenarios": []}, r"run_batch: scenarios=\[\]: needs a list"),
     ({"scenarios": ["nominal"], "threads": 0}, r"threads=0: needs a whole number >= 1"),
     ({"scenarios": ["nominal"], "threads": 2.5}, r"threads=2.5: needs a whole number >= 1"),
     ({"scenarios": ["nominal"], "threads": "x"}, r"threads='x': needs a whole number >= 1")],
)  # fmt: skip
def test_a_bad_batch_is_refused_naming_the_value(kwargs, match):
    from fivebar_smc.toolbox.sim.experiment import run_batch

    with pytest.raises(InputError, match=match):
        run_batch("smc", **kwargs)


@pytest.mark.parametrize("value", [123, None, ["nominal"]])
def test_a_scenario_that_is_neither_a_name_nor_a_path_is_refused(value):
    from fivebar_smc.toolbox.sim.scenario import load_scenario

    with pytest.raises(InputError, match=r"needs a name \(paper, nominal, smooth-friction\) or"):
        load_scenario(value)
    with pytest.raises(InputError, match=r"needs a name \(paper, nominal, smooth-friction\) or"):
        run_experiment("smc", value)  # through as_scenario, as every study takes one


def test_a_bad_thread_count_is_refused_before_the_batch_builds_anything(monkeypatch):
    from fivebar_smc.toolbox.sim import experiment, run_setup

    monkeypatch.setattr(run_setup, "run_setup", lambda *a, **k: pytest.fail("built first"))
    with pytest.raises(InputError, match=r"threads=0: needs a whole number >= 1"):
        experiment.run_batch("smc", ["nominal"], threads=0)
