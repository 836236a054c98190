"""The command line: the dynamics contract (DESIGN §8), one-line errors and exit codes (§9)."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest
from cli_runs import run

THETA = "2.4637736044465157,0.6778190491432778"  # ik of the circle centre (0.066, 0.17)


def test_dynamics_json_contract(capsys, model):
    code, out, err = run(capsys, "dynamics", "--theta", THETA, "--dtheta", "0.5,-0.2", "--json")
    assert code == 0 and err == ""
    d = json.loads(out)  # stdout is one JSON object and nothing else
    assert list(d) == ["theta", "dtheta", "M", "C", "G", "P", "passive"]
    assert d["G"] == [0.0, 0.0]  # the horizontal plane
    np.testing.assert_allclose(d["P"], [0.066, 0.17], atol=1e-12)
    theta = [float(x) for x in THETA.split(",")]
    np.testing.assert_allclose(d["M"], model.M_a(theta), rtol=1e-15)
    np.testing.assert_allclose(d["C"], model.C_a(theta, [0.5, -0.2]), rtol=1e-15)
    assert len(d["passive"]) == 2 and d["dtheta"] == [0.5, -0.2]


def test_dynamics_r_scale_gives_the_estimated_model(capsys, functions):
    from fivebar_smc.toolbox.dynamics.model import FiveBarModel
    from fivebar_smc.toolbox.dynamics.parameters import FiveBarParameters

    _, out, _ = run(capsys, "dynamics", "--theta", THETA, "--r-scale", "0.9", "--json")
    theta = [float(x) for x in THETA.split(",")]
    est = FiveBarModel(FiveBarParameters().with_com_scale(0.9), functions)
    np.testing.assert_allclose(json.loads(out)["M"], est.M_a(theta), rtol=1e-15)
    _, out1, _ = run(capsys, "dynamics", "--theta", THETA, "--json")
    assert json.loads(out1)["M"] != json.loads(out)["M"]


def test_dynamics_human_output(capsys):
    code, out, _ = run(capsys, "dynamics", "--theta", THETA)
    assert code == 0 and "M_a" in out and "passive" in out


@pytest.mark.parametrize(
    ("argv", "code", "pattern"),
    [
        (
            ["dynamics", "--theta", "a,b"],
            2,
            r"argument --theta: 'a,b': needs finite comma-separated",
        ),
        (
            ["dynamics", "--theta", "1,2,3"],
            2,
            r"--theta 1.0,2.0,3.0: five-bar has 2 actuated joint",
        ),
        (["dynamics", "--theta", "nan,1"], 2, r"--theta: 'nan,1'"),
        (["dynamics", "--theta", THETA, "--dtheta", "inf,0"], 2, r"--dtheta: 'inf,0'"),
        (
            ["dynamics", "--theta", THETA, "--r-scale", "-1"],
            2,
            r"--r-scale: '-1': needs a finite number > 0",
        ),
        (["dynamics"], 2, r"--theta"),
        (["nonsense"], 2, r"invalid choice: 'nonsense'"),
        # At the type-2 singularity (elbows together) and at full reach (type 1): the user's
        # own --theta, refused as a bad value.
        (["dynamics", "--theta", "0.86718,2.27462"], 2, r"--theta: .*singular: measure"),
        (["dynamics", "--theta", "1.33805,1.80354"], 2, r"--theta: .*type-1"),
    ],
)
def test_bad_input_is_one_line_with_its_exit_code(capsys, argv, code, pattern):
    got, out, err = run(capsys, *argv)
    assert got == code
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert re.search(pattern, lines[0]), lines[0]
    assert "Traceback" not in err


def test_exit_codes_through_the_console_script_process():
    bad = subprocess.run(
        [sys.executable, "-m", "fivebar_smc.toolbox", "dynamics", "--theta", "x"],
        capture_output=True,
        text=True,
    )
    assert bad.returncode == 2 and "Traceback" not in bad.stderr and bad.stdout == ""
    good = subprocess.run(
        [sys.executable, "-m", "fivebar_smc.toolbox", "dynamics", "--theta", THETA, "--json"],
        capture_output=True,
        text=True,
    )
    assert good.returncode == 0 and json.loads(good.stdout)["P"]


def test_derive_writes_the_report_with_equations_and_passing_checks(capsys, tmp_path):
    code, out, err = run(capsys, "derive", "--out", str(tmp_path), "--json")
    assert code == 0, err
    result = json.loads(out)
    assert result["failed_checks"] == []
    text = (tmp_path / "derivation.md").read_text()
    for heading in (
        "## 1. Coordinates",
        "## 2. Lagrangian",
        "## 3. Loop closure",
        "## 4. Reduced dynamics",
        "## 5. Checks",
    ):
        assert heading in text
    assert "\\theta_{11}" in text and "M_{a,11}" in text and "C_{a,12}" in text
    assert "**FAIL**" not in text and text.count("| pass |") >= 10
    assert "mj_forward" in text and "Made by fivebar-smc" in text


def test_derive_to_an_unwritable_place_is_an_input_error(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = run(capsys, "derive", "--out", str(blocker / "sub"))
    assert code == 2 and "cannot create folder" in err and len(err.strip().splitlines()) == 1


def test_export_over_a_file_is_an_input_error(capsys, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = run(capsys, "export", "--out", str(blocker))
    assert code == 2 and "exists and is not a folder" in err
    assert blocker.read_text() == "x"


def test_simulate_json_contract(capsys):
    code, out, _ = run(
        capsys,
        "simulate",
        "--controller",
        "ifotsmc",
        "--scenario",
        "nominal",
        "--duration",
        "3.5",
        "--json",
    )
    assert code == 0
    d = json.loads(out)
    for key in ("controller", "surface", "scenario", "diverged", "diverged_at_s", "tracking"):
        assert key in d
    assert (d["controller"], d["surface"], d["scenario"], d["diverged"]) == (
        "ifotsmc",
        "full-order",
        "nominal",
        False,
    )
    # The nominal scenario has no disturbance: no disturbed window, no re-reaching.
    assert list(d["tracking"]) == ["transient", "steady"] and "rereaching_time_s" not in d
    for window in ("transient", "steady"):
        w = d["tracking"][window]
        assert set(w) >= {
            "max_joint_error_rad",
            "rms_joint_error_rad",
            "max_ee_error_m",
            "rms_ee_error_m",
        }
        assert len(w["max_joint_error_rad"]) == 2
    assert max(d["tracking"]["steady"]["max_joint_error_rad"]) < 1e-5


def test_simulate_printed_surface_reports_divergence(capsys):
    code, out, err = run(
        capsys, "simulate", "--controller", "ifotsmc", "--surface", "printed", "--json"
    )
    d = json.loads(out)
    assert code == 0 and d["diverged"] is True and 0.5 < d["diverged_at_s"] < 3.0
    assert "Traceback" not in err
    code, out, err = run(capsys, "simulate", "--controller", "ifotsmc", "--surface", "printed")
    assert code == 1 and "diverged at t = " in err and "steady" in out
    # Its tracking was lost before it diverged: the warning does not deny the divergence.
    assert "did not diverge" not in err
    assert "tracking lost" not in err or "the run diverged later" in err


def test_simulate_writes_its_outputs(capsys, tmp_path):
    out = tmp_path / "run"
    code, _, _ = run(
        capsys, "simulate", "--controller", "smc", "--duration", "0.5", "--out", str(out)
    )
    assert code == 0
    assert {p.name for p in out.iterdir()} == {
        "result.npz",
        "result.csv",
        "result.png",
        "summary.json",
    }


@pytest.mark.parametrize(
    ("argv", "pattern"),
    [
        (["simulate", "--controller", "pid"], r"controller 'pid': allowed ifotsmc, smc"),
        (["simulate", "--controller", "smc", "--surface", "printed"], r"applies only to ifotsmc"),
        (["simulate", "--controller", "smc", "--surface", "flat"], r"invalid choice: 'flat'"),
        (["simulate", "--controller", "smc", "--dt", "0"], r"--dt: '0': needs a finite number > 0"),
        (["simulate", "--controller", "smc", "--duration", "-1"], r"--duration: '-1'"),
        (["simulate", "--controller", "smc", "--duration", "0.0005"], r"must not exceed"),
        (["simulate", "--controller", "smc", "--scenario", "moon"], r"scenario 'moon': allowed"),
        (["simulate", "--controller", "smc", "--plant", "simulink"], r"invalid choice: 'simulink'"),
    ],
)
def test_simulate_bad_input(capsys, argv, pattern):
    code, out, err = run(capsys, *argv)
    assert code == 2 and out == ""
    lines = [x for x in err.strip().splitlines() if "warning:" not in x]
    assert len(lines) == 1 and re.search(pattern, lines[0]), err


def test_simulate_bad_toml_is_one_line(capsys, tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[friction]\ncoulombb = 1\n")
    code, _, err = run(capsys, "simulate", "--controller", "smc", "--scenario", str(bad))
    assert code == 2 and "unknown scenario key 'friction.coulombb'" in err


@pytest.mark.slow
def test_a_cold_derive_shows_progress_on_stderr_only(capsys, tmp_path, monkeypatch):
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path / "cache"))  # cold: nothing cached
    code, out, err = run(capsys, "derive", "--out", str(tmp_path / "r"), "--json")
    assert code == 0
    json.loads(out)  # stdout: one JSON object and nothing else
    steps = re.findall(r"^derive \[(\d+)/(\d+)\] ", err, flags=re.M)
    assert [int(k) for k, _ in steps] == [1, 2, 3] and {n for _, n in steps} == {"3"}
    code, out, err = run(capsys, "derive", "--out", str(tmp_path / "r"), "--json")
    assert code == 0 and err == ""  # warm: well under a second, nothing to report
    code, out, err = run(capsys, "derive", "--out", str(tmp_path / "r"), "--force", "--quiet")
    assert code == 0 and err == ""


def test_a_short_run_that_takes_long_says_it_is_building(capsys, monkeypatch):
    # A first run of a new description builds for minutes; a short run says nothing up
    # front (it cannot tell a cached build from a cold one), so a run still going after
    # SLOW_RUN_S says why, once, on stderr; --quiet and --json's stdout keep their promises.
    import time

    from fivebar_smc.toolbox.app.cli import simulation
    from fivebar_smc.toolbox.sim import experiment

    real = experiment.run_experiment

    def slow(*args, **kwargs):
        time.sleep(0.3)
        return real(*args, **kwargs)

    monkeypatch.setattr(experiment, "run_experiment", slow)
    monkeypatch.setattr(simulation, "SLOW_RUN_S", 0.05)
    args = ("simulate", "--controller", "ctc", "--scenario", "paper", "--duration", "0.2", "--json")
    code, out, err = run(capsys, *args)
    assert code == 0 and json.loads(out)["controller"] == "ctc"
    assert err.count("still going after 0.05 s") == 1, err
    assert "derives and compiles its code" in err and "cached for the next run" in err
    code, out, err = run(capsys, *args, "--quiet")
    assert code == 0 and err == ""
    monkeypatch.setattr(simulation, "SLOW_RUN_S", 5.0)
    code, out, err = run(capsys, *args)
    assert code == 0 and err == ""  # done in well under 5 s: nothing said


def test_cli_defaults_are_the_api_defaults():
    import inspect

    from fivebar_smc.analysis import REACH_THRESHOLD, chattering, summarize
    from fivebar_smc.toolbox import Integration
    from fivebar_smc.toolbox.app.cli import build_parser

    sub = build_parser()._subparsers._group_actions[0].choices
    simulate, analyze = (
        {a.dest: a.default for a in sub[name]._actions} for name in ("simulate", "analyze")
    )
    api = Integration()
    assert (simulate["integrator"], simulate["rtol"], simulate["atol"], simulate["backend"]) == (
        api.method, api.rtol, api.atol, api.backend
    )  # fmt: skip
    summary = inspect.signature(summarize).parameters
    assert simulate["reach_threshold"] == analyze["reach_threshold"] == REACH_THRESHOLD
    assert summary["reach_threshold"].default == REACH_THRESHOLD
    # Without --onset, analyze takes the onset the file records, as summarize does by default.
    assert summary["disturbance_onset_s"].default == "recorded"
    assert analyze["onset"] == 3.0  # what recorded_onset assumes where a file records none
    assert analyze["cutoff"] == summary["cutoff_hz"].default
    assert inspect.signature(chattering).parameters["cutoff_hz"].default == analyze["cutoff"]


def test_simulate_json_reports_the_actuator(capsys, tmp_path):
    path = tmp_path / "limited.toml"
    path.write_text('base = "paper"\n[actuator]\ntorque_limit_Nm = [1.5, 1.0]\n')
    code, out, _ = run(capsys, "simulate", "--controller", "ctc", "--scenario", str(path),
                       "--duration", "4", "--json")  # fmt: skip
    act = json.loads(out)["actuator"]
    assert code == 0 and act["torque_limit_Nm"] == [1.5, 1.0] and act["lag_s"] == 0.0
    # below the 2 N m disturbance: the motors sit at their limits after 3 s
    assert act["peak_abs_u_Nm"] == [1.5, 1.0]
    assert all(0.2 < f < 1 for f in act["saturated_fraction"])
    assert all(c > u for c, u in zip(act["peak_abs_u_cmd_Nm"], act["peak_abs_u_Nm"], strict=True))
    code, out, _ = run(capsys, "simulate", "--controller", "ctc", "--duration", "1", "--json")
    act = json.loads(out)["actuator"]
    assert act["torque_limit_Nm"] is None and act["saturated_fraction"] == [0.0, 0.0]
    assert act["peak_abs_u_Nm"] == act["peak_abs_u_cmd_Nm"]


def test_analyze_gives_the_actuator_figures_simulate_gave_and_none_it_cannot_know(capsys, tmp_path):
    path = tmp_path / "limited.toml"
    path.write_text('base = "paper"\n[actuator]\ntorque_limit_Nm = [1.5, 1.0]\n')
    code, out, _ = run(capsys, "simulate", "--controller", "ctc", "--scenario", str(path),
                       "--duration", "4", "--out", str(tmp_path / "run"), "--json")  # fmt: skip
    assert code == 0
    want = json.loads(out)["actuator"]
    for saved in ("run", "run/result.npz", "run/result.csv"):
        code, out, _ = run(capsys, "analyze", str(tmp_path / saved), "--json")
        got = json.loads(out)["actuator"]
        assert code == 0 and got == want, saved
    code, out, _ = run(capsys, "analyze", str(tmp_path / "run"))
    assert "  actuator: peak |u| = [1.5, 1] N m, at the limit in " in out
    # Without the metadata line the file records no limit: the share is not a number.
    csv = (tmp_path / "run" / "result.csv").read_text().split("\n", 1)[1]
    (tmp_path / "bare.csv").write_text(csv)
    code, out, _ = run(capsys, "analyze", str(tmp_path / "bare.csv"), "--json")
    got = json.loads(out)["actuator"]
    assert got["saturated_fraction"] is None and got["peak_abs_u_Nm"] == [1.5, 1.0]
    assert got["saturation_not_measured"] == "the file records no torque limit"
    assert got["peak_abs_u_cmd_Nm"] == want["peak_abs_u_cmd_Nm"]


def test_main_leaves_the_warning_format_as_it_was(capsys, monkeypatch, tmp_path):
    # The one-line format holds while a command runs and is put back after, even when the
    # command fails: a caller of main() (a test, a notebook) keeps its own.
    import warnings

    from fivebar_smc.toolbox.errors import InputError

    before = warnings.formatwarning
    seen = []

    def command(args):
        seen.append(warnings.formatwarning("slow", UserWarning, "f.py", 1))
        raise InputError("bad on purpose")

    monkeypatch.setattr("fivebar_smc.toolbox.app.cli.analysis._cmd_analyze", command)
    code, _, err = run(capsys, "analyze", str(tmp_path / "run.npz"))
    assert code == 2 and "bad on purpose" in err
    assert seen == ["fivebar-smc: warning: slow\n"]
    assert warnings.formatwarning is before
    monkeypatch.undo()
    for argv in (["analyze", str(tmp_path / "missing.npz")], ["analyze", "--no-such-flag"]):
        code, _, _ = run(capsys, *argv)  # the real command; argparse's own exit
        assert code == 2 and warnings.formatwarning is before


def test_a_cold_run_says_each_warning_once(tmp_path):
    # A cold run builds its model (which warns of a centre of mass it cannot scale) and then
    # runs from the plan it stored (which says it again, for warm runs): Python shows a
    # warning once per place in the code, so the line came twice. In a new process, with an
    # empty cache of its own.
    from fivebar_smc.derivation.description_files import description_text

    text = description_text("two-link-arm")[0].replace('com = "r1"', "com = 0.15")
    (tmp_path / "arm.toml").write_text(re.sub(r"^r1 = .*$", "", text, flags=re.M))
    argv = ["simulate", "--mechanism", "arm.toml", "--controller", "smc", "--duration", "0.2",
            "--json"]  # fmt: skip
    done = subprocess.run([sys.executable, "-c", "import sys; from fivebar_smc.toolbox.app.cli "
                           "import main; sys.exit(main(sys.argv[1:]))", *argv], cwd=tmp_path,
                          env={**os.environ, "FIVEBAR_SMC_CACHE": str(tmp_path / "cache")},
                          capture_output=True, text=True, timeout=600)  # fmt: skip
    assert done.returncode == 0, done.stderr
    said = [line for line in done.stderr.splitlines() if "names no parameter of its own" in line]
    assert len(said) == 1, done.stderr
    assert "chains[0].links[0].com = '0.15'" in said[0]  # as the file wrote it
