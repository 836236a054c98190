"""Closed loops on every built-in mechanism and on a user's description, the desired-path
kinds, controllers for any n and a user's controller (DESIGN §15)."""

import json
import re
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest
from cli_runs import run
from user_laws import PD_MODULE as PLUGIN

from fivebar_smc.derivation.description_files import description_text
from fivebar_smc.toolbox.controllers import make_controller
from fivebar_smc.toolbox.dynamics.mechanism import load_mechanism
from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.sim.experiment import RecordedMechanismWarning, rerun, run_experiment
from fivebar_smc.toolbox.sim.scenario import scenario_from_toml

#: A scenario per built-in: the path each can follow, in its workspace.
SCENARIOS = {
    "two-link-arm": """
        base = "nominal"
        mechanism = "two-link-arm"
        [trajectory]
        kind = "figure-eight"
        centre_m = [0.35, -0.2]
        size_m = [0.08, 0.05]
        period_s = 4.0
    """,
    "three-link-arm": """
        base = "nominal"
        mechanism = "three-link-arm"
        [trajectory]
        kind = "circle"
        centre_m = [0.4, 0.1]
        radius_m = 0.05
        rate_rad_s = 1.0
    """,
    "four-bar": """
        base = "nominal"
        mechanism = "four-bar"
        [trajectory]
        kind = "joint"
        offset_rad = [1.0]
        amplitude_rad = [0.5]
        frequency_hz = [0.5]
    """,
}


def _scenario(tmp_path, name: str, top: str = ""):
    path = tmp_path / f"{name}.toml"
    path.write_text(top + textwrap.dedent(SCENARIOS[name]))
    return scenario_from_toml(path)


@pytest.mark.parametrize("mechanism", [pytest.param(m, marks=pytest.mark.slow) if m == "three-link-arm" else m
                                       for m in sorted(SCENARIOS)])  # fmt: skip
def test_the_proposed_law_tracks_on_every_built_in(tmp_path, mechanism):
    sc = _scenario(tmp_path, mechanism)
    result = run_experiment("ifotsmc", sc, duration=4.0)
    assert not result.diverged
    n = {"two-link-arm": 2, "three-link-arm": 3, "four-bar": 1}[mechanism]
    assert result.theta.shape[1] == n and result.u.shape[1] == n and result.s.shape[1] == n
    late = result.t > 2.0
    error = np.abs(result.theta - result.theta_d)[late].max()
    assert error < 0.05, error  # converged, from the path's start
    # The record rebuilds the run bit for bit, the mechanism and path included.
    again = rerun(result.provenance)
    np.testing.assert_array_equal(again.theta, result.theta)


def test_model_error_and_gravity_enter_the_controllers_model(tmp_path):
    """With the model exact (estimate_com_scale = 1) the model-based law's s = D - u_sw (11) has
    D = 0 on the vertical arm, so |s| stays within the switching term's step (Xi + varpi) dt:
    F includes G_a (a model without it would leave D = -M^-1 G, about 10 rad/s²)."""
    sc = _scenario(tmp_path, "two-link-arm", "estimate_com_scale = 1.0\n")
    law = make_controller("ifotsmc-model", Xi=1e-6, varpi=1e-6)
    result = run_experiment(law, sc, duration=1.0)
    assert np.abs(result.s).max() < 4 * 2e-6 * sc.dt_s


@pytest.mark.mujoco
def test_mujoco_runs_the_same_loop_on_a_described_mechanism(tmp_path):
    pytest.importorskip("mujoco")
    sc = _scenario(tmp_path, "two-link-arm")
    ours = run_experiment("smc", sc, duration=1.0)
    theirs = run_experiment("smc", sc, duration=1.0, plant="mujoco")
    # MuJoCo holds u over each step (a sampled controller) where ours is continuous: the two
    # agree to the effect of that hold, not to rounding.
    assert np.abs(ours.theta - theirs.theta).max() < 2e-3
    assert not theirs.diverged


def test_a_user_s_mechanism_file_runs_from_a_scenario_beside_it(tmp_path):
    (tmp_path / "arm.toml").write_text(description_text("two-link-arm")[0].replace(
        'name = "two-link-arm"', 'name = "my-arm"').replace("m2 = 0.8", "m2 = 1.1"))  # fmt: skip
    text = SCENARIOS["two-link-arm"].replace('"two-link-arm"', '"arm.toml"')
    (tmp_path / "run.toml").write_text(textwrap.dedent(text))
    sc = scenario_from_toml(tmp_path / "run.toml")
    result = run_experiment("smc", sc, duration=1.0)
    assert not result.diverged and result.provenance["scenario"]["mechanism"].endswith("arm.toml")
    assert result.provenance["mechanism"]["name"] == "my-arm"
    # A description edited after the run: the record's text runs (the same run), and a warning
    # says the file here differs.
    (tmp_path / "arm.toml").write_text(
        (tmp_path / "arm.toml").read_text().replace("m1 = 1.0", "m1 = 1.2")
    )
    # The warning names the file it compared (a relative name is read from where one runs).
    compared = re.escape(f"({(tmp_path / 'arm.toml').resolve()}) differs from the one the run")
    with pytest.warns(RecordedMechanismWarning, match=compared):
        again = rerun(result.provenance)
    assert np.array_equal(again.theta, result.theta) and np.array_equal(again.u, result.u)
    # Gone (another folder, another machine): the record's text runs, without a warning.
    (tmp_path / "arm.toml").unlink()
    with warnings.catch_warnings():
        warnings.simplefilter("error", RecordedMechanismWarning)
        moved = rerun(result.provenance)
    assert np.array_equal(moved.theta, result.theta)
    assert moved.provenance["mechanism"]["text"] == result.provenance["mechanism"]["text"]


@pytest.mark.slow
def test_simulate_from_a_record_runs_from_another_folder(capsys, tmp_path, monkeypatch):
    # The record holds the description's whole text: `simulate --from` needs no file beside it.
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    monkeypatch.chdir(tmp_path / "a")
    Path("big.toml").write_text(description_text("five-bar")[0].replace(
        'name = "five-bar"', 'name = "big-five-bar"').replace("l11 = 0.102", "l11 = 0.12"))  # fmt: skip
    code, out, err = run(capsys, "simulate", "--controller", "smc", "--mechanism", "big.toml",
                         "--duration", "0.5", "--out", "run", "--json")  # fmt: skip
    assert code == 0, err
    monkeypatch.chdir(tmp_path / "b")
    code, again, err = run(capsys, "simulate", "--from", "../a/run", "--json")
    assert code == 0, err
    assert json.loads(again)["tracking"] == json.loads(out)["tracking"] and "warning" not in err


@pytest.mark.slow
def test_simulate_from_an_export_folder_replays_the_deployed_scenario(capsys, tmp_path,
                                                                       monkeypatch):  # fmt: skip
    # `export --controller`'s provenance.json records the scenario as deployed (its encoder
    # noise left out); `simulate --from` takes that folder from any other folder and runs
    # what the pure-C loop runs, on the description's text the record holds.
    from mechanism_scenarios import described_scenario

    def tracking(*args):
        code, out, err = run(capsys, "simulate", *args, "--json")
        assert code == 0 and "warning" not in err, err
        return json.loads(out)["tracking"]

    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
    monkeypatch.chdir(tmp_path / "a")
    described_scenario(Path("."), "upright-five-bar", 0.3,
                       '[sensors]\nestimator = "difference"\nnoise_rad = 1e-4\n')  # fmt: skip
    text = Path("upright-five-bar.toml").read_text()
    Path("deployed.toml").write_text(text.replace("noise_rad = 1e-4", "noise_rad = 0.0"))
    code, _, err = run(capsys, "export", "--controller", "ctc", "--scenario",
                       "upright-five-bar.toml", "--out", "exp", "--json")  # fmt: skip
    assert code == 0, err
    noisy = tracking("--controller", "ctc", "--scenario", "upright-five-bar.toml")
    deployed = tracking("--controller", "ctc", "--scenario", "deployed.toml")
    assert noisy != deployed
    monkeypatch.chdir(tmp_path / "b")
    assert tracking("--from", "../a/exp") == deployed
    assert tracking("--from", "../a/exp/provenance.json") == deployed


def test_per_joint_gains_follow_the_joints_and_unequal_ones_are_checked(tmp_path):
    sc = _scenario(tmp_path, "three-link-arm")
    result = run_experiment(make_controller("smc", K_V=(20.0, 20.0)), sc, duration=0.2)
    assert result.provenance["controller"]["params"]["K_V"] == [20.0, 20.0, 20.0]
    assert result.provenance["controller"]["params"]["rbf"]["inputs"] == 15
    with pytest.raises(InputError, match=r"smc: K_V=\[1.0, 2.0\]: needs 1 value .* or 3"):
        run_experiment(make_controller("smc", K_V=(1.0, 2.0)), sc, duration=0.2)


def test_a_task_space_path_on_a_one_dof_mechanism_is_refused_and_the_default_is_a_joint_path(
    capsys, tmp_path
):
    from dataclasses import replace

    from fivebar_smc.toolbox.sim.desired_path import Trajectory

    sc = _scenario(tmp_path, "four-bar")
    line = Trajectory(kind="line", start_m=(0.3, 0.3), end_m=(0.32, 0.3))
    with pytest.raises(InputError, match="no inverse kinematics; use kind = 'joint'"):
        run_experiment("smc", replace(sc, trajectory=line), duration=0.2)
    # Without a [trajectory] the four-bar swings its crank 0.3 rad about its example angle.
    code, out, err = run(capsys, "simulate", "--controller", "ifotsmc", "--mechanism", "four-bar",
                         "--scenario", "nominal", "--duration", "2", "--json")  # fmt: skip
    assert code == 0, err
    assert max(json.loads(out)["tracking"]["steady"]["max_joint_error_rad"]) < 0.05


def test_a_run_on_the_default_path_of_another_mechanism_names_that_path(capsys, tmp_path):
    # A run that succeeds on a path the user never gave says whose path it tracked: the
    # paper's circle on an arm with inverse kinematics, a joint swing on the 1-DOF four-bar.
    _scenario(tmp_path, "two-link-arm")  # with a [trajectory] of its own
    lines = {}
    for argv in (["--mechanism", "two-link-arm"], ["--mechanism", "four-bar"], [],
                 ["--scenario", str(tmp_path / "two-link-arm.toml")]):  # fmt: skip
        code, out, err = run(capsys, "simulate", "--controller", "ifotsmc", "--duration", "0.5",
                             *argv)  # fmt: skip
        assert code == 0, err
        lines[" ".join(argv)] = [ln for ln in out.splitlines() if ln.startswith("  path")]
    assert lines["--mechanism two-link-arm"] == [
        "  path      the default path, the paper's circle of radius 0.03 m about (0.066, 0.17) m "
        "(scenario 'paper' gives no [trajectory])"]  # fmt: skip
    (swing,) = lines["--mechanism four-bar"]
    assert re.fullmatch(r"  path      the default joint path, every joint 0.3 rad either side of "
                        r"\[0.5\] rad \(0.5 rad each, the description giving no ik_seed_rad\) at "
                        r"0.25 Hz \(scenario 'paper' gives no \[trajectory\]\)", swing)  # fmt: skip
    assert lines[""] == []  # the five-bar, for which the circle was made
    # The record says it too, where the scenario's own record (no [trajectory]) cannot.
    code, out, _ = run(capsys, "simulate", "--controller", "ctc", "--duration", "0.5",
                       "--mechanism", "four-bar", "--json")  # fmt: skip
    recorded = json.loads(out)["provenance"]
    assert recorded["scenario"]["trajectory"] is None
    assert (recorded["path"]["kind"], recorded["path"]["amplitude_rad"]) == ("joint", [0.3])
    # A user's copy named five-bar is not the paper's: its first line and path line say so.
    (tmp_path / "copy.toml").write_text(description_text("five-bar")[0])
    code, out, err = run(capsys, "simulate", "--controller", "ctc", "--duration", "0.5",
                         "--mechanism", str(tmp_path / "copy.toml"))  # fmt: skip
    assert code == 0, err
    first, *_, last = out.splitlines()
    assert first.startswith(f"ctc on paper, mechanism 'five-bar' ({tmp_path / 'copy.toml'}): ")
    assert last.startswith("  path      the default path, the paper's circle")
    # A sweep and a tuning say it as a run does.
    arm = tmp_path / "arm.toml"
    arm.write_text('base = "nominal"\nmechanism = "two-link-arm"\nduration_s = 1.5\n')
    for argv in (["sweep", "--samples", "2"], ["tune", "--budget", "11", "--population", "2"]):
        code, out, err = run(capsys, *argv, "--controller", "ctc", "--scenario", str(arm))
        assert code == 0, err
        assert out.splitlines()[-1] == lines["--mechanism two-link-arm"][0].replace(
            "'paper'", "'arm'"), argv  # fmt: skip
    assert [k for k, v in lines.items() if v] == [
        "--mechanism two-link-arm",
        "--mechanism four-bar",
    ]


@pytest.fixture
def plugins(tmp_path, monkeypatch):
    (tmp_path / "my_laws.py").write_text(PLUGIN.replace("SIGNAL", '"s"'))
    (tmp_path / "bad_laws.py").write_text(PLUGIN.replace("SIGNAL", '"sliding"'))
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


def test_a_user_s_controller_runs_from_the_cli_and_reruns_from_its_record(
    capsys, plugins, tmp_path
):
    (tmp_path / "sc.toml").write_text(textwrap.dedent(SCENARIOS["two-link-arm"]))
    code, out, err = run(capsys, "simulate", "--controller", "my_laws:PD", "--set", "kp=900",
                         "--scenario", str(tmp_path / "sc.toml"), "--duration", "2",
                         "--out", str(tmp_path / "run"), "--json")  # fmt: skip
    assert code == 0, err
    summary = json.loads(out)
    assert summary["provenance"]["controller"] == {"name": "my_laws:PD",
                                                   "params": {"kp": 900.0, "kd": 40.0}}  # fmt: skip
    code, out2, _ = run(capsys, "simulate", "--from", str(tmp_path / "run"), "--allow-import",
                        "my_laws", "--json")  # fmt: skip
    assert code == 0
    assert json.loads(out2)["tracking"] == summary["tracking"]


def test_a_controller_that_omits_a_required_signal_is_refused_naming_it(capsys, plugins):
    code, _, err = run(capsys, "simulate", "--controller", "bad_laws:PD", "--duration", "0.1")
    assert code == 2 and "update() returns no signal 's'" in err and len(err.splitlines()) == 1


@pytest.mark.parametrize(
    ("spec", "message"),
    [("no_such_module:PD", "cannot import module 'no_such_module'"),
     ("my_laws:Nope", "module 'my_laws' has no 'Nope'"),
     ("my_laws:PDParams", "is not a concrete subclass"),
     ("pid", "allowed ifotsmc, smc")],
)  # fmt: skip
def test_bad_controller_specs_exit_2_naming_them(capsys, plugins, spec, message):
    code, _, err = run(capsys, "simulate", "--controller", spec, "--duration", "0.1")
    assert code == 2 and message in err and len(err.splitlines()) == 1


def test_initial_angles_start_a_run_and_a_batch_alike(functions):
    from dataclasses import replace

    from fivebar_smc.toolbox.sim.experiment import batch_inputs
    from fivebar_smc.toolbox.sim.scenario import BUILTIN

    sc = replace(BUILTIN["nominal"], initial_theta_rad=(2.4, 0.7))
    result = run_experiment("smc", sc, duration=0.1, functions=functions)
    np.testing.assert_array_equal(result.theta[0], [2.4, 0.7])
    x0s, _ = batch_inputs(make_controller("smc"), [sc], functions)
    np.testing.assert_array_equal(x0s[:2, 0], [2.4, 0.7])
    with pytest.raises(InputError, match=r"initial_theta_rad=\[2.4\]: needs 2 angles"):
        run_experiment("smc", replace(sc, initial_theta_rad=(2.4,)), duration=0.1)


def test_a_scenario_file_may_name_its_controller(capsys, plugins, tmp_path):
    (tmp_path / "sc.toml").write_text(textwrap.dedent(SCENARIOS["two-link-arm"]) + textwrap.dedent("""
        [controller]
        name = "my_laws:PD"
        kp = 900.0
    """))  # fmt: skip
    code, out, err = run(capsys, "simulate", "--scenario", str(tmp_path / "sc.toml"), "--set",
                         "kd=50", "--duration", "1", "--allow-import", "my_laws", "--json")  # fmt: skip
    assert code == 0, err
    assert json.loads(out)["provenance"]["controller"] == {"name": "my_laws:PD",
                                                           "params": {"kp": 900.0, "kd": 50.0}}  # fmt: skip
    # --controller names another law: the file's parameters are not its.
    code, out, err = run(capsys, "simulate", "--scenario", str(tmp_path / "sc.toml"),
                         "--controller", "smc", "--duration", "1", "--json")  # fmt: skip
    assert code == 0 and json.loads(out)["provenance"]["controller"]["name"] == "smc"


def test_a_file_cannot_import_code_the_user_did_not_allow(capsys, tmp_path, monkeypatch):
    # A scenario file or a record names a controller as package.module:Class: importing
    # it would run that module's code, so only a module the user allows is imported.
    marker = tmp_path / "IMPORTED"
    (tmp_path / "planted_laws.py").write_text(
        f"open({str(marker)!r}, 'w').close()\n" + PLUGIN.replace("SIGNAL", '"s"')
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    scenario = tmp_path / "sc.toml"
    scenario.write_text(textwrap.dedent(SCENARIOS["two-link-arm"])
                        + '\n[controller]\nname = "planted_laws:PD"\n')  # fmt: skip
    code, _, err = run(capsys, "simulate", "--scenario", str(scenario), "--duration", "0.5")
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert "--allow-import planted_laws" in err and not marker.exists()
    code, _, err = run(capsys, "simulate", "--scenario", str(scenario), "--duration", "0.5",
                       "--allow-import", "other_module")  # fmt: skip
    assert code == 2 and not marker.exists()
    code, _, err = run(capsys, "simulate", "--scenario", str(scenario), "--duration", "0.5",
                       "--allow-import", "planted_laws", "--out", str(tmp_path / "run"))  # fmt: skip
    assert code == 0 and marker.exists(), err
    # Its record names the module too: --from refuses it the same way.
    code, _, err = run(capsys, "simulate", "--from", str(tmp_path / "run"))
    assert code == 2 and "--allow-import planted_laws" in err, err
    code, _, err = run(capsys, "simulate", "--from", str(tmp_path / "run"), "--allow-import",
                       "planted_laws")  # fmt: skip
    assert code == 0, err
    with pytest.raises(InputError, match="allow_import"):
        rerun(json.loads((tmp_path / "run" / "summary.json").read_text())["provenance"])


@pytest.mark.parametrize("name", ["five-bar", "two-link-arm", "three-link-arm", "four-bar"])
def test_the_kinematics_read_the_geometry_alone(name):
    # RunSetup.initial_state is kept per geometry (its RunIdentity.kinematics), not per mass or inertia:
    # the functions it calls must read no other parameter.
    from fivebar_smc.toolbox.dynamics.mechanism import load_mechanism
    from fivebar_smc.toolbox.dynamics.model import load_functions

    mechanism = load_mechanism(name)
    functions = load_functions() if name == "five-bar" else mechanism.functions()
    geometry = set(range(5)) if name == "five-bar" else set(mechanism.geometry_index)
    for key in ("fk", "ik", "singularity"):
        if key not in functions:
            continue
        fn = functions[key]
        read = set()
        for k in range(fn.n_out()):
            read |= set(np.flatnonzero(np.array(fn.sparsity_jac(1, k), dtype=float).any(axis=0)))
        assert read and read <= geometry, (key, sorted(read - geometry))


def test_a_sweep_of_masses_shares_one_initial_state_and_keeps_its_errors():
    from dataclasses import replace

    from fivebar_smc.toolbox.sim.run_setup import run_setup
    from fivebar_smc.toolbox.sim.scenario import BUILTIN

    base = BUILTIN["paper"]
    heavy = base.with_parameters(m11=base.plant.m11 * 2)
    a, b = run_setup(base).initial_state(), run_setup(heavy).initial_state()
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    a[0][0] = 99.0  # a copy: the kept state is not changed through it
    assert run_setup(base).initial_state()[0][0] != 99.0
    far = replace(base, initial_position_m=(5.0, 5.0))
    for _ in range(2):  # a failure is not kept as a state
        with pytest.raises(InputError, match="initial_position_m"):
            run_setup(far).initial_state()


TUNABLE = """

from fivebar_smc.toolbox.controllers.gains import GainRange


@dataclass(frozen=True)
class TunablePD(PD):
    SEARCH_SPACE = (GainRange("kp", 100.0, 2000.0), GainRange("kd", 5.0, 100.0))
"""


@pytest.mark.slow
def test_a_user_s_controller_runs_in_every_command_that_takes_one(capsys, plugins, tmp_path):
    # sweep, tune (its gains by --gain, or the class's SEARCH_SPACE) and export --controller take
    # package.module:Class as simulate does.
    # A module of its own: an earlier test's my_laws stays imported for the session.
    (plugins / "tunable_laws.py").write_text((plugins / "my_laws.py").read_text() + TUNABLE)
    code, out, err = run(capsys, "sweep", "--controller", "my_laws:PD", "--samples", "8", "--out",
                         str(tmp_path / "sweep"))  # fmt: skip
    assert code == 0, err
    summary = json.loads((tmp_path / "sweep" / "summary.json").read_text())
    assert summary["provenance"]["controller"]["name"] == "my_laws:PD"
    code, out, err = run(capsys, "tune", "--controller", "my_laws:PD", "--gain", "kp=100:2000",
                         "--budget", "11", "--duration", "2")  # fmt: skip
    assert code == 0, err
    assert "re-run: fivebar-smc simulate --controller my_laws:PD " in out
    code, out, err = run(capsys, "tune", "--controller", "tunable_laws:TunablePD", "--budget", "21",
                         "--duration", "2")  # fmt: skip
    assert code == 0, err
    assert "kp" in out and "kd" in out
    code, _, err = run(capsys, "tune", "--controller", "my_laws:PD", "--budget", "11")
    assert code == 2 and "SEARCH_SPACE" in err and "--gain" in err
    code, out, err = run(capsys, "export", "--controller", "my_laws:PD", "--out",
                         str(tmp_path / "c"), "--json")  # fmt: skip
    assert code == 0, err
    assert json.loads(out)["controller"] == "pd" and (tmp_path / "c" / "fivebar_pd.c").exists()


@pytest.mark.slow
def test_a_run_that_loses_its_path_says_so_apart_from_a_divergence(capsys, tmp_path):
    # The paper's law on the five-bar stood upright (gravity) falls away from its path: the run
    # is sound (no divergence), its tracking is lost; the scenario's tube decides.
    (tmp_path / "upright.toml").write_text(description_text("five-bar")[0].replace(
        'name = "five-bar"', 'name = "upright"\ngravity_m_s2 = [0.0, -9.81]'))  # fmt: skip
    code, out, err = run(capsys, "simulate", "--controller", "ifotsmc", "--mechanism",
                         str(tmp_path / "upright.toml"), "--duration", "2", "--json")  # fmt: skip
    summary = json.loads(out)
    assert code == 0 and not summary["diverged"]
    assert summary["tracking_lost"] and 0 < summary["tracking_lost_at_s"] < 2
    assert summary["tracking_tube_rad"] == 0.5
    assert "tracking lost at t = " in err and "did not diverge" in err
    # The same law on the paper's (horizontal) five-bar without friction and disturbance tracks.
    code, out, err = run(capsys, "simulate", "--controller", "ifotsmc", "--scenario", "nominal",
                         "--duration", "2", "--json")  # fmt: skip
    assert code == 0 and json.loads(out)["tracking_lost"] is False and "tracking lost" not in err


def test_a_scenario_sets_its_tube_and_a_bad_one_is_refused():
    from dataclasses import replace

    from fivebar_smc.toolbox.sim.scenario import BUILTIN

    assert replace(BUILTIN["paper"], tracking_tube_rad=0.1).tracking_tube_rad == 0.1
    with pytest.raises(InputError, match="tracking_tube_rad"):
        replace(BUILTIN["paper"], tracking_tube_rad=0.0)


@pytest.mark.parametrize("mechanism", sorted(SCENARIOS))
def test_a_batch_on_a_described_mechanism_equals_its_single_runs(tmp_path, mechanism):
    # run_batch on any mechanism (1, 2 or 3 joints, gravity or not): each result bit for bit
    # what run_experiment gives, the scenarios differing in masses and the disturbance.
    from dataclasses import replace

    from fivebar_smc.toolbox.sim.experiment import run_batch

    base = replace(_scenario(tmp_path, mechanism), duration_s=1.0)
    masses = [n for n in load_mechanism(base.mechanism).parameter_names if n.startswith("m")]
    scenarios = [replace(base, name=f"s{k}", parameters=((masses[0], 0.5 + 0.3 * k),),
                         disturbance=replace(base.disturbance, torque_Nm=(0.1 * k,)))
                 for k in range(3)]  # fmt: skip
    batch = run_batch("smc", scenarios)
    for sc, r in zip(scenarios, batch, strict=True):
        single = run_experiment("smc", sc)
        assert np.array_equal(r.theta, single.theta) and np.array_equal(r.u, single.u)
    assert not np.array_equal(batch[0].theta, batch[2].theta)  # the parameters reached the runs
