"""The deployable C controller (DESIGN §12): a pure-C closed loop of the exported controller
and the exported plant retraces the Python run, and the C is what a target needs."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from mechanism_scenarios import JOINTS, SCENARIOS, described_scenario

from fivebar_smc.derivation.description_files import description_text
from fivebar_smc.toolbox import make_controller, run_experiment
from fivebar_smc.toolbox.codegen.toolchain import c_compiler
from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.interop.c_controller import deployable_scenario, export_controller
from fivebar_smc.toolbox.sim.hardware import Actuator, Sampling, Sensors
from fivebar_smc.toolbox.sim.prepared_run import FINITE_SIGNALS
from fivebar_smc.toolbox.sim.scenario import BUILTIN

pytestmark = [
    pytest.mark.skipif(c_compiler() is None, reason="needs a C compiler"),
    pytest.mark.filterwarnings("ignore::fivebar_smc.toolbox.errors.TheoryWarning"),
]


def c_loop_run(folder: Path, exported, robot_flags: tuple[str, ...] = ("-O2",)):
    """Build and run the exported ``closed_loop.c``: the finished process. The controller is
    built at -O2, as it deploys; the simulated robot and the loop with ``robot_flags`` (a
    described mechanism's robot compiles for minutes at -O2)."""
    cc, symbol, plant = c_compiler(), exported.symbol, exported.plant

    def build(*args: str) -> None:
        subprocess.run([cc, *args], cwd=folder, check=True, capture_output=True)

    build("-O2", "-c", f"{symbol}.c", f"{symbol}_law.c")
    build(*robot_flags, "-c", f"{plant}.c", "closed_loop.c")
    build("closed_loop.o", f"{symbol}.o", f"{symbol}_law.o", f"{plant}.o", "-o",
          "closed_loop", "-lm")  # fmt: skip
    return subprocess.run(["./closed_loop"], cwd=folder, capture_output=True, text=True)


def c_loop(folder: Path, exported, robot_flags: tuple[str, ...] = ("-O2",)) -> np.ndarray:
    """The rows ``t, theta..., dtheta...`` of a C loop that ran to its end (status 0)."""
    out = c_loop_run(folder, exported, robot_flags)
    assert out.returncode == 0, out.stderr
    return np.loadtxt(out.stdout.splitlines())


@pytest.mark.parametrize(
    ("name", "estimator", "hardware"),
    [("ifotsmc", "levant", {}), ("ctc", "difference", {}),
     ("sta", "filtered", {"sensors": Sensors(encoder_counts_per_rev=2**16, noise_rad=1e-5),
                          "actuator": Actuator(torque_limit_Nm=(2.5,), lag_s=0.003)})],
    ids=["ifotsmc-levant", "ctc-difference", "sta-filtered-encoder-limit-lag"],
)  # fmt: skip
def test_the_c_closed_loop_matches_the_python_run(name, estimator, hardware, tmp_path, functions):
    # The paper's scenario, 10 s at 1 kHz: every sample's state to 1e-12 rad.
    exported = export_controller(make_controller(name), replace(BUILTIN["paper"], **hardware),
                                 tmp_path / "c", estimator=estimator, functions=functions)  # fmt: skip
    c = c_loop(tmp_path / "c", exported)
    r = run_experiment(name, exported.scenario, functions=functions)
    assert c.shape[0] == len(r.t) == 10_001
    np.testing.assert_array_equal(c[:, 0], r.t)
    assert np.abs(c[:, 1:3] - r.theta).max() <= 1e-12
    assert np.abs(c[:, 3:5] - r.dtheta).max() <= 1e-10  # rad/s
    if "actuator" in hardware:  # the motor's torque is the plant's third state pair
        assert np.abs(c[:, 5:7] - r.u).max() <= 1e-10
        # The scenario's encoder noise is left out of the loop it retraces, and said so.
        assert exported.scenario.sensors.noise_rad == 0.0
        assert "1e-05 rad of encoder noise is left out" in (tmp_path / "c/README.md").read_text()
    assert np.abs(r.e).max() > 1e-4  # a run that moved: nothing trivially equal


@pytest.mark.parametrize(
    "option",
    [{"sigma": 0.1}, {"e_mod": 0.01}, {"dead_zone": 0.05}, {"band": 0.1},
     {"gain_bound": 200.0, "weight_bound": 5.0}],
    ids=["sigma", "e_mod", "dead_zone", "band", "projection"],
)  # fmt: skip
def test_the_c_closed_loop_runs_the_robust_adaptation_options(option, tmp_path, functions):
    # The options are CasADi expressions of the law, so the exported C runs them too.
    from fivebar_smc.toolbox import Adaptation

    controller = make_controller("ifotsmc", adaptation=Adaptation(**option))
    exported = export_controller(controller, BUILTIN["paper"], tmp_path / "c",
                                 estimator="difference", functions=functions)  # fmt: skip
    c = c_loop(tmp_path / "c", exported)
    r = run_experiment(controller, exported.scenario, functions=functions)
    assert np.abs(c[:, 1:3] - r.theta).max() <= 1e-12
    assert np.nanmax(r.Pi_hat) <= option.get("gain_bound", np.inf)


def test_the_controller_is_self_contained_c(tmp_path, functions):
    exported = export_controller(make_controller("ifotsmc"), BUILTIN["paper"], tmp_path / "c",
                                 estimator="levant", functions=functions)  # fmt: skip
    folder, symbol = tmp_path / "c", exported.symbol
    assert symbol == "fivebar_ifotsmc"
    api = (folder / f"{symbol}.h").read_text() + (folder / f"{symbol}.c").read_text()
    for needed in (f"{symbol}_state", f"int {symbol}_init(", f"int {symbol}_step("):
        assert needed in api
    controller_sources = [folder / f"{symbol}.c", folder / f"{symbol}_law.c"]
    text = "".join(p.read_text() for p in controller_sources)
    assert not re.search(r"\b(malloc|calloc|realloc|free)\s*\(", text)  # no allocation
    # The wrapper compiles cleanly as C99; then no mutable global, every symbol prefixed.
    cc = c_compiler()
    subprocess.run([cc, "-std=c99", "-Wall", "-Wextra", "-pedantic", "-Werror", "-c",
                    f"{symbol}.c"], cwd=folder, check=True, capture_output=True)  # fmt: skip
    subprocess.run([cc, "-O2", "-c", f"{symbol}_law.c"], cwd=folder, check=True)
    if shutil.which("nm") is None:
        pytest.skip("needs nm")
    table = subprocess.run(["nm", f"{symbol}.o", f"{symbol}_law.o"], cwd=folder, check=True,
                           capture_output=True, text=True).stdout  # fmt: skip
    kinds = [line.split()[-2:] for line in table.splitlines() if len(line.split()) >= 2]
    defined = [(k, s) for k, s in kinds if k not in ("U",) and not s.endswith(".o:")]
    assert not [s for k, s in defined if k in "BDGSbdgs"], table  # no data, no bss
    assert all(s.startswith(symbol) for k, s in defined if k.isupper()), table
    readme = (folder / "README.md").read_text()
    assert f"{symbol}_init(&ctrl" in readme and f"{symbol}_step(&ctrl" in readme
    prov = json.loads((folder / "provenance.json").read_text())
    assert prov["estimator"] == "levant" and prov["controller"]["name"] == "ifotsmc"
    # Its sliding variable, exported to watch the sliding mode, is the run's s: at the first
    # sample, from the measured angles, the path and the initial states.
    import casadi as ca

    from fivebar_smc.toolbox.codegen.toolchain import compile_shared

    lib = str(compile_shared(folder / f"{symbol}_law.c", tmp_path / "law.so"))
    r = run_experiment("ifotsmc", replace(exported.scenario, duration_s=0.01), functions=functions)
    c0 = ca.external(f"{symbol}_initial", lib)(r.theta[0], r.dtheta[0])
    ref = np.concatenate([r.theta_d[0], r.dtheta_d[0], r.ddtheta_d[0]])
    s0 = ca.external(f"{symbol}_sliding", lib)(r.theta[0], ref, c0).full().ravel()
    assert np.abs(s0).min() > 1e-3 and np.abs(s0 - r.s[0]).max() <= 1e-12 * np.abs(s0).max()


def test_the_deployed_controller_reads_only_measured_angles():
    sc = deployable_scenario(BUILTIN["paper"])
    assert sc.sensors.estimator == "difference" and sc.sampling.control_rate_hz == 1000
    own = replace(BUILTIN["paper"], sensors=Sensors(estimator="levant"),
                  sampling=Sampling(control_rate_hz=500))  # fmt: skip
    sc = deployable_scenario(own)
    assert sc.sensors.estimator == "levant" and sc.sampling.control_rate_hz == 500
    noisy = replace(own, sensors=Sensors(estimator="levant", noise_rad=1e-4, noise_seed=3))
    assert deployable_scenario(noisy).sensors.noise_rad == 0.0  # its loop has no random source
    with pytest.raises(InputError, match=r"estimator 'ideal' \(it reads the true velocity"):
        deployable_scenario(own, "ideal")


def test_export_controller_cli(tmp_path):
    out = tmp_path / "ctrl"
    (tmp_path / "ctrl").mkdir()
    (out / "mine.txt").write_text("keep")  # not ours: left alone
    done = subprocess.run(
        [sys.executable, "-m", "fivebar_smc.toolbox", "export", "--controller", "ctc",
         "--set", "Kp=400", "--set", "Ki=100", "--out", str(out), "--json"],
        capture_output=True, text=True, check=False,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    d = json.loads(done.stdout)
    assert d["symbol"] == "fivebar_ctc" and d["estimator"] == "difference"
    assert (out / "mine.txt").read_text() == "keep"
    assert {Path(f).name for f in d["files"]} >= {"fivebar_ctc.h", "closed_loop.c", "README.md"}
    prov = json.loads((out / "provenance.json").read_text())
    assert prov["controller"]["params"]["Kp"] == [400.0, 400.0] and d["states"] == 2 + 4


#: A user's law with a state of its own (an integral of the error): computed torque with PID
#: feedback, written as docs/controllers.md says.
USER_LAW = """
from dataclasses import dataclass, field

import casadi as ca

from fivebar_smc.toolbox.controllers import Controller


@dataclass(frozen=True)
class PIDParams:
    kp: float = 400.0
    kd: float = 40.0
    ki: float = 800.0


@dataclass(frozen=True)
class PID(Controller):
    Params = PIDParams
    params: PIDParams = field(default_factory=PIDParams)
    name = "user-pid"

    def state_sizes(self, n):
        return {"integral": n}

    def control(self, c):
        p = self.params
        v = c.ddtheta_d - p.kd * c.de - p.kp * c.e - p.ki * c.z - c.model.F(c.theta, c.dtheta)
        return c.model.Q_inv_times(c.theta, c.dtheta, v)

    def update(self, c, u, ddtheta):
        return c.e, {"s": c.de + self.params.kd / 2 * c.e}
"""


#: The C prefix of each mechanism of the tests (the upright five-bar's description is "upright").
PREFIXES = {"five-bar": "fivebar_", "upright-five-bar": "upright_",
            "three-link-arm": "three_link_arm_", "four-bar": "four_bar_"}  # fmt: skip


def external_symbols(folder: Path, objects: list[str]) -> list[str]:
    """The external symbols the objects define (``nm``; skips the test without it)."""
    if shutil.which("nm") is None:
        pytest.skip("needs nm")
    table = subprocess.run(["nm", *objects], cwd=folder, check=True, capture_output=True,
                           text=True).stdout  # fmt: skip
    rows = [line.split() for line in table.splitlines()]
    return [row[-1] for row in rows if len(row) >= 2 and row[-2].isupper() and row[-2] != "U"]


@pytest.fixture
def user_law(tmp_path, monkeypatch):
    (tmp_path / "export_laws.py").write_text(USER_LAW)
    monkeypatch.syspath_prepend(str(tmp_path))
    return "export_laws:PID"


@pytest.mark.parametrize("mechanism", ["five-bar", *sorted(SCENARIOS)])
@pytest.mark.parametrize("law", ["ctc", "user"])
def test_the_c_closed_loop_matches_the_python_run_on_any_mechanism(mechanism, law, user_law,
                                                                    tmp_path):  # fmt: skip
    # 1 s at 1 kHz, the difference estimator, a torque limit and a motor lag: every sample's
    # state to 1e-12 rad, on 1, 2 and 3 joints, a built-in law and a user's with a state.
    from fivebar_smc.toolbox import Integration

    hardware = {"actuator": Actuator(torque_limit_Nm=(40.0,), lag_s=0.002)}
    sc = (replace(BUILTIN["nominal"], duration_s=1.0) if mechanism == "five-bar"
          else described_scenario(tmp_path, mechanism, 1.0))  # fmt: skip
    sc = replace(sc, **hardware)
    controller = make_controller(user_law if law == "user" else law)
    exported = export_controller(controller, sc, tmp_path / "c", estimator="difference")
    c = c_loop(tmp_path / "c", exported, robot_flags=("-O0",))
    # Every external symbol the controller and the robot define takes the mechanism's prefix,
    # as the export of its dynamics does: two robots' controllers link into one program.
    prefix = PREFIXES[mechanism]
    assert (exported.symbol, exported.plant) == (prefix + controller.name.replace("-", "_"),
                                                 prefix + "plant")  # fmt: skip
    objects = [f"{exported.symbol}.o", f"{exported.symbol}_law.o", f"{exported.plant}.o"]
    names = external_symbols(tmp_path / "c", objects)
    assert names and all(name.startswith(prefix) for name in names), names
    # The virtual machine runs the loop the compiled rollout runs, bit for bit (tested in
    # test_sampled_loop); it needs no C build of the period here.
    r = run_experiment(controller, exported.scenario, integration=Integration(backend="vm"))
    n = r.n
    assert n == {**JOINTS, "five-bar": 2}[mechanism]
    assert c.shape == (len(r.t), 1 + 3 * n) and len(r.t) == 1001  # t, theta, dtheta, motor
    np.testing.assert_array_equal(c[:, 0], r.t)
    assert np.abs(c[:, 1 : 1 + n] - r.theta).max() <= 1e-12
    assert np.abs(c[:, 1 + n : 1 + 2 * n] - r.dtheta).max() <= 1e-10  # rad/s
    assert np.abs(c[:, 1 + 2 * n :] - r.u).max() <= 1e-10  # N m, the motors' lagged torque
    assert np.abs(r.e).max() > 1e-4 and not r.diverged  # a run that moved
    prov = json.loads((tmp_path / "c" / "provenance.json").read_text())
    assert prov["mechanism"]["name"] == (
        "upright" if mechanism.startswith("upright") else mechanism
    )
    assert f"{n} joint(s)" in (tmp_path / "c" / "README.md").read_text()


def test_export_controller_cli_on_another_mechanism(capsys, user_law, tmp_path):
    # --mechanism with --controller: the scenario on that mechanism; a user's law by module:Class.
    from cli_runs import run

    code, out, err = run(capsys, "export", "--controller", user_law, "--mechanism", "four-bar",
                         "--scenario", "nominal", "--out", str(tmp_path / "c"), "--json")  # fmt: skip
    assert code == 0, err
    d = json.loads(out)
    prov = json.loads((tmp_path / "c" / "provenance.json").read_text())
    # The four-bar's prefix, as its dynamics' export has: two robots' controllers link together.
    assert d["symbol"] == "four_bar_user_pid" and d["plant"] == "four_bar_plant"
    assert d["states"] == 1 + 2  # integral, 2 differences
    assert prov["scenario"]["mechanism"] == "four-bar" and prov["controller"]["name"] == user_law
    assert d["mechanism"] == "four-bar"
    # A per-joint torque limit of the wrong length: one line, exit 2, before any build.
    (tmp_path / "bad.toml").write_text('base = "nominal"\nmechanism = "three-link-arm"\n'
                                       "[actuator]\ntorque_limit_Nm = [5.0, 4.0]\n")  # fmt: skip
    code, _, err = run(capsys, "export", "--controller", "ctc", "--scenario",
                       str(tmp_path / "bad.toml"), "--out", str(tmp_path / "c2"))  # fmt: skip
    assert code == 2 and len(err.splitlines()) == 1, err
    assert "actuator.torque_limit_Nm=[5.0, 4.0]: needs 1 value (every joint) or 3" in err
    assert not (tmp_path / "c2").exists()
    # A path the mechanism cannot follow (a task-space line on the 1-DOF four-bar): the same.
    (tmp_path / "line.toml").write_text('base = "nominal"\n[trajectory]\nkind = "line"\n'
                                        "start_m = [0.3, 0.3]\nend_m = [0.32, 0.3]\n")  # fmt: skip
    code, _, err = run(capsys, "export", "--controller", "ctc", "--mechanism", "four-bar",
                       "--scenario", str(tmp_path / "line.toml"), "--out", str(tmp_path / "c3"))  # fmt: skip
    assert code == 2 and len(err.splitlines()) == 1 and "use kind = 'joint'" in err, err
    assert not (tmp_path / "c3").exists()


#: A vertical 2R arm with gravity, the built-in two-link arm's description made heavier and
#: longer (so that gravity dominates its torques), for the sampled-hardware case below.
VERTICAL_ARM = (
    description_text("two-link-arm")[0]
    .replace('name = "two-link-arm"', 'name = "vertical-arm"')
    .replace("l1 = 0.3\n", "l1 = 0.35\n")
    .replace("l2 = 0.25\n", "l2 = 0.3\n")
    .replace("m1 = 1.0\n", "m1 = 1.5\n")
    .replace("m2 = 0.8\n", "m2 = 1.0\n")
)

#: Sampled-data hardware of a new user's trial: the loop runs at 500 Hz, reads a 16-bit
#: encoder (no noise) through Levant's differentiator, and drives lagged, limited motors.
SAMPLED_HARDWARE = """
[sampling]
control_rate_hz = 500
[sensors]
encoder_counts_per_rev = 65536
estimator = "levant"
[actuator]
torque_limit_Nm = 40.0
lag_s = 0.002
"""


def gravity_scenario(folder: Path, mechanism: str, duration: float):
    """The upright five-bar of :mod:`mechanism_scenarios`, or :data:`VERTICAL_ARM` on a joint
    path, with :data:`SAMPLED_HARDWARE`."""
    from fivebar_smc.toolbox.sim.scenario import scenario_from_toml

    if mechanism == "upright-five-bar":
        return described_scenario(folder, mechanism, duration, SAMPLED_HARDWARE)
    (folder / "vertical-arm.toml").write_text(VERTICAL_ARM)
    path = folder / "arm-scenario.toml"
    path.write_text(f'duration_s = {duration}\nbase = "nominal"\nmechanism = "vertical-arm.toml"\n'
                    '[trajectory]\nkind = "joint"\noffset_rad = [-0.6, 1.2]\n'
                    "amplitude_rad = [0.3, 0.3]\nfrequency_hz = [0.5, 0.5]\n"
                    + SAMPLED_HARDWARE)  # fmt: skip
    return scenario_from_toml(path)


@pytest.mark.parametrize(
    ("mechanism", "torque", "kd", "reason"),
    [("five-bar", 20.0, None, "left the workspace"),
     ("upright-five-bar", 20.0, None, "left the workspace"),
     ("upright-five-bar", 50.0, None, "non-finite state or signal"),
     ("five-bar", None, 2500.0, "non-finite state or signal"),
     ("three-link-arm", None, 2500.0, "non-finite state or signal")],
    ids=["five-bar-workspace", "upright-workspace", "upright-pushed-to-overflow",
         "five-bar-gain-blows-up", "3r-arm-gain-blows-up"],
)  # fmt: skip
def test_the_c_closed_loop_stops_where_the_run_stops(mechanism, torque, kd, reason, tmp_path):
    # A disturbance the torque limit cannot hold pushes the robot through a singularity, or on
    # until its state overflows; or a derivative gain too large for the control rate blows the
    # loop up, where the acceleration overflows a sample before the state. The C loop prints
    # the samples the run keeps, equal to 1e-12 rad, and stops at the sample where the run
    # stopped, for the run's reason, in its words.
    from fivebar_smc.toolbox.sim.scenario import Disturbance

    sc = (replace(BUILTIN["paper"], duration_s=1.0) if mechanism == "five-bar"
          else described_scenario(tmp_path, mechanism, 1.0))  # fmt: skip
    if torque is not None:
        sc = replace(sc, disturbance=Disturbance(torque_Nm=(torque,), onset_s=0.2),
                     actuator=Actuator(torque_limit_Nm=(2.0,)))  # fmt: skip
    law = make_controller("ctc", **({} if kd is None else {"Kd": (kd,)}))
    exported = export_controller(law, sc, tmp_path / "c")
    run = c_loop_run(tmp_path / "c", exported, robot_flags=("-O0",))
    r = run_experiment(law, exported.scenario, on_divergence="return")
    assert r.diverged and reason in r.divergence_reason and 0.05 < r.diverged_at_s < 1.0
    assert run.returncode == 6, run.stderr
    k = len(r.t)  # the sample where the run stopped: the C prints the ones before it
    said = re.fullmatch(r"closed_loop: stopped at t = (\S+) s \(sample (\d+)\): (.+)\n", run.stderr)
    assert said, run.stderr
    assert (float(said[1]), int(said[2]), said[3]) == (r.diverged_at_s, k, r.divergence_reason)
    # What the C loop checks beside the states and the margin: the command, s and the
    # acceleration, the rule's signals (a signal added to the rule wants its cut in the C).
    assert FINITE_SIGNALS == ("u", "s", "ddtheta")
    c = np.loadtxt(run.stdout.splitlines())
    assert c.shape[0] == k
    np.testing.assert_array_equal(c[:, 0], r.t)
    assert np.abs(c[:, 1 : 1 + r.n] - r.theta).max() <= 1e-12


def test_a_controller_exports_on_a_mechanism_of_any_valid_name(tmp_path):
    # "arm-" gave the law's function the name "arm__ctc_law", which CasADi's code generator
    # refused ("Function name is not valid"): the names are C names (c_name), and build.
    (tmp_path / "arm.toml").write_text(description_text("two-link-arm")[0].replace(
        'name = "two-link-arm"', 'name = "2r-arm-"'))  # fmt: skip
    (tmp_path / "run.toml").write_text('base = "nominal"\nmechanism = "arm.toml"\nduration_s = 0.2\n'
                                       '[trajectory]\nkind = "joint"\noffset_rad = [0.5, 0.5]\n'
                                       "amplitude_rad = [0.1, 0.1]\nfrequency_hz = [0.5, 0.5]\n")  # fmt: skip
    from fivebar_smc.toolbox.sim.scenario import scenario_from_toml

    exported = export_controller(make_controller("ctc"),
                                 scenario_from_toml(tmp_path / "run.toml"), tmp_path / "c")  # fmt: skip
    assert (exported.symbol, exported.plant) == ("m2r_arm_ctc", "m2r_arm_plant")
    c = c_loop(tmp_path / "c", exported, robot_flags=("-O0",))
    assert c.shape == (201, 5)


def test_a_law_whose_s_reads_time_exports_without_its_sliding_variable(tmp_path, monkeypatch):
    # A user's law may report an s that reads time (its command does not): a deployed
    # controller has no clock to compute it with, so the export leaves NAME_sliding out, the
    # C loop checks the rest of the rule, and the README says so.
    # A module name of its own: test_a_law_that_reads_time_is_refused imports "timed_laws",
    # and a worker that ran it first would hand this test that module from sys.modules.
    (tmp_path / "timed_s_laws.py").write_text(USER_LAW.replace(
        '{"s": c.de + self.params.kd / 2 * c.e}', '{"s": c.de + 1e-9 * ca.sin(c.t)}'))  # fmt: skip
    monkeypatch.syspath_prepend(str(tmp_path))
    law = make_controller("timed_s_laws:PID")
    exported = export_controller(law, replace(BUILTIN["nominal"], duration_s=0.3), tmp_path / "c")
    assert "_sliding" not in (tmp_path / "c" / f"{exported.symbol}_law.h").read_text()
    assert "not the sliding variable" in (tmp_path / "c" / "README.md").read_text()
    c = c_loop(tmp_path / "c", exported)
    r = run_experiment(law, exported.scenario)
    assert c.shape[0] == len(r.t) == 301 and np.abs(c[:, 1:3] - r.theta).max() <= 1e-12


def test_a_slow_controller_exports_its_robot_as_one_plant_step_that_the_c_loop_repeats(tmp_path):
    # 50 Hz over 1 ms plant steps, 20 a period: the robot's C is one plant step, called 20 times
    # a period at t + j h as the simulation steps it; every sample's state to 1e-12 rad.
    from fivebar_smc.toolbox import Integration

    sc = replace(gravity_scenario(tmp_path, "vertical-arm", 2.0),
                 sampling=Sampling(control_rate_hz=50, plant_dt_s=1e-3),
                 sensors=Sensors(encoder_counts_per_rev=2**16, estimator="difference"))  # fmt: skip
    controller = make_controller("ctc")
    exported = export_controller(controller, sc, tmp_path / "c")
    assert "for (j = 0; j < 20; ++j)" in (tmp_path / "c" / "closed_loop.c").read_text()
    c = c_loop(tmp_path / "c", exported, robot_flags=("-O0",))
    r = run_experiment(controller, exported.scenario, integration=Integration(backend="vm"))
    assert c.shape[0] == len(r.t) == 101
    np.testing.assert_array_equal(c[:, 0], r.t)
    assert np.abs(c[:, 1:3] - r.theta).max() <= 1e-12
    assert np.abs(c[:, 3:5] - r.dtheta).max() <= 1e-10
    assert np.abs(r.e).max() > 1e-3 and not r.diverged  # a run that moved


@pytest.mark.parametrize(
    "mechanism",
    # The described five-bar is derived and its unrolled period built: slow; the arm is quick.
    [pytest.param("upright-five-bar", marks=pytest.mark.slow), "vertical-arm"],
)
@pytest.mark.parametrize("law", ["ctc", "ifotsmc", "user"])
def test_the_c_closed_loop_matches_the_python_run_with_sampled_hardware_under_gravity(
    mechanism, law, user_law, tmp_path
):
    # Under gravity with a 16-bit encoder and Levant's differentiator the loop amplifies a
    # rounding about tenfold every 0.3-0.5 s (IFOTSMC loses the path here): over 3 s only C that
    # does the simulation's operations retraces it. Every sample's state to 1e-12 rad.
    from fivebar_smc.toolbox import Integration

    sc = gravity_scenario(tmp_path, mechanism, 3.0)
    controller = make_controller(user_law if law == "user" else law)
    exported = export_controller(controller, sc, tmp_path / "c")
    assert exported.scenario.sampling.control_rate_hz == 500
    assert exported.scenario.sensors.estimator == "levant"
    c = c_loop(tmp_path / "c", exported, robot_flags=("-O0",))
    r = run_experiment(controller, exported.scenario, integration=Integration(backend="vm"))
    n = r.n
    assert n == 2 and c.shape == (len(r.t), 1 + 3 * n) and len(r.t) == 1501  # 3 s at 500 Hz
    np.testing.assert_array_equal(c[:, 0], r.t)
    assert np.abs(c[:, 1 : 1 + n] - r.theta).max() <= 1e-12
    assert np.abs(c[:, 1 + n : 1 + 2 * n] - r.dtheta).max() <= 1e-10  # rad/s
    assert np.abs(c[:, 1 + 2 * n :] - r.u).max() <= 1e-10  # N m, the motors' lagged torque
    assert np.abs(r.e).max() > 1e-3 and not r.diverged  # a run that moved


def test_a_law_that_reads_time_is_refused(tmp_path, monkeypatch):
    # The law is cut from the simulated period: what it reads besides the reading, the path
    # and its states shows there, and a deployed controller has no clock of the simulation.
    timed = USER_LAW.replace("v = c.ddtheta_d", "v = c.ddtheta_d + 0.1 * c.t")
    (tmp_path / "timed_laws.py").write_text(timed)
    monkeypatch.syspath_prepend(str(tmp_path))
    with pytest.raises(InputError, match=r"controller 'user-pid' reads time: a deployed"):
        export_controller(make_controller("timed_laws:PID"), BUILTIN["nominal"], tmp_path / "c")
    assert not (tmp_path / "c").exists()


ABSOLUTE_ARM = """name = "absarm"
summary = "3R vertical arm, absolute angles, the hand's orientation in the task space"
gravity_m_s2 = [0.0, -9.81]

[parameters]
l1 = 0.35
l2 = 0.28
l3 = 0.12
c1 = 0.16
c2 = 0.15
c3 = 0.09
m1 = 1.4
m2 = 0.9
m3 = 0.7
I1 = 0.015
I2 = 0.006
I3 = 0.0012

[[chains]]
name = "arm"
angles = "absolute"
links = [
  { name = "1", length = "l1", com = "c1", mass = "m1", inertia = "I1", actuated = true },
  { name = "2", length = "l2", com = "c2", mass = "m2", inertia = "I2", actuated = true },
  { name = "3", length = "l3", com = "c3", mass = "m3", inertia = "I3", actuated = true },
]

[end_effector]
point = "arm"
orientation = true

[assembly]
ik_seed_rad = [0.3, -0.4, -1.2]
"""


@pytest.mark.slow
def test_the_c_closed_loop_retraces_the_run_to_the_bit_on_a_path_with_a_constant_orientation(
    tmp_path,
):
    # The trial's case: absolute angles and the hand held at -1 rad make the last joint's
    # desired rate zero by its form. The exported path wrote 2 of its 3 rates (a sparse
    # output), and its graph, built with CasADi's cse, differed from the one the run samples
    # by an ulp at t = 0.082 s; the C loop then left the run by 6e-7 rad.
    (tmp_path / "absarm.toml").write_text(ABSOLUTE_ARM)
    (tmp_path / "line.toml").write_text(
        'base = "nominal"\nmechanism = "absarm.toml"\nduration_s = 1.0\n'
        '[trajectory]\nkind = "line"\nstart_m = [0.55, -0.15]\nend_m = [0.45, 0.10]\n'
        "period_s = 3.0\norientation_rad = -1.0\n"
        "[sampling]\ncontrol_rate_hz = 500\n"
    )
    from fivebar_smc.toolbox import Integration
    from fivebar_smc.toolbox.sim.scenario import load_scenario

    sc = load_scenario(str(tmp_path / "line.toml"))
    exported = export_controller(make_controller("ctc"), sc, tmp_path / "c", estimator="difference")
    source = (tmp_path / "c" / f"{exported.plant}.c").read_text()
    assert (
        "dtheta_d[3x1,2nz]" not in source and "(t)->(theta_d[3],dtheta_d[3],ddtheta_d[3])" in source
    )
    c = c_loop(tmp_path / "c", exported, robot_flags=("-O0",))
    r = run_experiment(
        make_controller("ctc"), exported.scenario, integration=Integration(backend="vm")
    )
    assert np.abs(r.e).max() > 1e-4 and not r.diverged
    np.testing.assert_array_equal(c[:, 1:4], r.theta)
    np.testing.assert_array_equal(c[:, 4:7], r.dtheta)


def test_the_c_dynamics_fill_every_entry_of_a_jacobian_with_zeros_by_its_form(tmp_path):
    # The same arm's Jacobian is zero by its form in two entries (the hand's orientation is
    # the last link's angle): its C wrote the 7 others into the first 7 of the 9 numbers.
    from fivebar_smc.toolbox import export_c, load_mechanism

    (tmp_path / "absarm.toml").write_text(ABSOLUTE_ARM)
    mechanism = load_mechanism(str(tmp_path / "absarm.toml"))
    functions = mechanism.functions()
    assert functions["jacobian"].sparsity_out(0).nnz() == 7  # the case this test is about
    export_c(functions, tmp_path / "c", mechanism.c_target())
    header = next((tmp_path / "c").glob("*.h")).read_text()
    assert re.search(r"jacobian", header)
    source = next((tmp_path / "c").glob("*.c")).read_text()
    assert "J[3x3,7nz]" not in source and re.search(r"->\(J\[3x3\]\)", source), source[:2000]
