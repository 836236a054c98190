"""Bad input, everywhere a user can give it (CLI flags, scenario TOML, saved files).

Each case: one line on stderr naming the value and what is allowed, exit code 2
(1 for a computation that fails on valid input), no traceback, nothing on
stdout, and nothing written.
"""

from __future__ import annotations

import re

import numpy as np
import pytest

from fivebar_smc.derivation.description_files import description_text
from fivebar_smc.toolbox.app.cli import main

T = "2.4637736044465157,0.6778190491432778"

TOML = {
    "unknown_key": ("durationn_s = 5", "unknown scenario key 'durationn_s'"),
    "mistyped_nested_key": ("[friction]\ncoulomb = 0.3", "unknown scenario key 'friction.coulomb'"),
    "wrong_type": ('duration_s = "ten"', "duration_s='ten': needs a number"),
    "wrong_vector_length": ("[disturbance]\ntorque_Nm = [1.0, 2.0, 3.0]",
                            r"disturbance.torque_Nm=\[1.0, 2.0, 3.0\]: needs 1 value \(every joint\) or 2"),
    "unknown_mechanism": ('mechanism = "six-bar"', "mechanism 'six-bar': allowed five-bar"),
    "plant_on_another_mechanism": ('mechanism = "two-link-arm"\n[plant]\nm11 = 1.0', r"parameters.m11: not a parameter of two-link-arm"),
    "unknown_mechanism_parameter": ('mechanism = "two-link-arm"\n[parameters]\nm9 = 1.0', r"parameters.m9: not a parameter of two-link-arm"),
    "unreachable_path": ('mechanism = "two-link-arm"\n[trajectory]\nkind = "line"\nstart_m = [0.3, 0.0]\nend_m = [0.9, 0.0]', r"desired path leaves the workspace at t = [0-9.]+ s, P = \([0-9.]+, 0\) m: the inverse kinematics' best configuration puts the end effector [0-9.e-]+ m from it in x or y \(out of reach"),
    "does_not_parse": ("duration_s = = 3", "not valid TOML"),
    "unknown_base": ('base = "papr"', "base='papr': allowed"),
    "negative_dt": ("dt_s = -0.001", "dt_s=-0.001: must be > 0"),
    "nan_in_number": ("[circle]\nradius_m = nan", "trajectory.radius_m=nan: must be finite"),
    "unreachable_circle": ("[circle]\nradius_m = 0.2", r"leaves the workspace at t = [0-9.]+ s, P = \([-0-9.]+, [-0-9.]+\) m: the inverse kinematics finds no configuration there, or one whose rates are not finite \(out of reach of the links, or at a singularity\)"),
    "circle_through_singularity": (
        "[circle]\ncentre_m = [0.066, 0.263855]\nradius_m = 0.01", "singularity at t = "),
    "unreachable_initial_position": ("initial_position_m = [0.5, 0.5]", r"initial_position_m=\[0.5, 0.5\]"),
    "negative_mass": ("[plant]\nm12 = -1.17", r"mass: 'm12' = -1.17 at these parameters: must be > 0"),
    "relative_span_of_one": ("[uncertainty]\nm11 = 1.0", r"uncertainty.m11=1.0: a relative span must be in \(0, 1\)"),
    "zero_control_rate": ("[sampling]\ncontrol_rate_hz = 0", r"sampling.control_rate_hz=0.0: must be > 0"),
    "delay_of_two": ("[sampling]\ndelay_samples = 2", r"sampling.delay_samples=2: allowed 0, 1"),
    "plant_step_not_dividing": ("[sampling]\ncontrol_rate_hz = 500\nplant_dt_s = 0.0003",
                                r"plant_dt_s=0.0003: must divide the control period"),
    "unknown_estimator": ('[sensors]\nestimator = "kalman"', r"sensors.estimator='kalman': allowed 'ideal'"),
    "fractional_encoder": ("[sensors]\nencoder_counts_per_rev = 4096.5", r"encoder_counts_per_rev=4096.5: needs a whole number"),
    "filter_above_nyquist": ('[sensors]\nestimator = "filtered"\nfilter_cutoff_hz = 700', r"must be below half the control rate"),
    "three_torque_limits": ("[actuator]\ntorque_limit_Nm = [5, 5, 5]", r"torque_limit_Nm=\[5.0, 5.0, 5.0\]: needs 1 value"),
    "negative_lag": ("[actuator]\nlag_s = -0.002", r"actuator.lag_s=-0.002: must be >= 0"),
    "misspelt_table": ("[sensor]\nnoise_rad = 1e-5", r"unknown scenario key 'sensor'"),
    "a_mechanism_for_a_scenario": ('name = "arm"\n[[chains]]\nname = "a"', r"is a mechanism description \(it has \[\[chains\]\]\), not a scenario; name it in a scenario \(mechanism = \"a_mechanism_for_a_scenario.toml\"\), or give it as --mechanism to the commands that take one \(simulate, derive, dynamics, export\)"),
    "step_not_dividing_the_horizon": ("dt_s = 0.0007", r"dt_s=0.0007: needs to divide duration_s=10.0 \(a whole number of steps; here 14285.7\)"),
    "default_circle_on_another_mechanism": (
        'mechanism = "two-link-arm"\n[parameters]\nl1 = 0.05\nl2 = 0.05\nr1 = 0.025\nr2 = 0.025',
        r"leaves the workspace .*scenario '.*' gives no \[trajectory\], so this is the default path, the paper's circle of radius 0.03 m about \(0.066, 0.17\) m: give a \[trajectory\] for mechanism 'two-link-arm'"),
}  # fmt: skip

CASES = {
    # name: (argv, exit code, pattern on the one error line)
    "unknown_controller": (["simulate", "--controller", "pid"], 2, r"controller 'pid': allowed ifotsmc, smc"),
    "unknown_surface": (["simulate", "--controller", "ifotsmc", "--surface", "flat"], 2, r"invalid choice: 'flat'"),
    "surface_for_smc": (["simulate", "--controller", "smc", "--surface", "printed"], 2, r"applies only to ifotsmc"),
    "zero_step": (["simulate", "--controller", "smc", "--dt", "0"], 2, r"--dt: '0': needs a finite number > 0"),
    "negative_step": (["simulate", "--controller", "smc", "--dt", "-0.001"], 2, r"--dt: '-0.001'"),
    "duration_shorter_than_step": (["simulate", "--controller", "smc", "--duration", "0.0005"], 2, r"must not exceed"),
    "nan_duration": (["simulate", "--controller", "smc", "--duration", "nan"], 2, r"--duration: 'nan'"),
    "inf_duration": (["simulate", "--controller", "smc", "--duration", "inf"], 2, r"--duration: 'inf'"),
    "zero_rtol": (["simulate", "--controller", "smc", "--rtol", "0"], 2, r"--rtol: '0'"),
    "tolerance_of_rk4": (["simulate", "--controller", "smc", "--rtol", "1e-3", "--atol", "1e-9"], 2,
                         r"error: --rtol 0\.001 and --atol 1e-09: a tolerance of the variable-step integrators \(--integrator cvodes or idas\); rk4 takes a fixed step, --dt$"),
    "unknown_plant": (["simulate", "--controller", "smc", "--plant", "simulink"], 2, r"invalid choice: 'simulink'"),
    "unknown_scenario": (["simulate", "--controller", "smc", "--scenario", "moon"], 2, r"scenario 'moon': allowed"),
    "missing_toml": (["simulate", "--controller", "smc", "--scenario", "nope.toml"], 2, r"cannot be read"),
    "mu_zero": (["simulate", "--controller", "ifotsmc", "--set", "mu1=0"], 2, r"mu1=0.0: must be a finite number > 0"),
    "mu_negative": (["simulate", "--controller", "ifotsmc", "--set", "mu2=-0.6"], 2, r"mu2=-0.6"),
    "negative_gain": (["simulate", "--controller", "ifotsmc", "--set", "omega1=-20"], 2, r"omega1=-20.0"),
    "zero_gain_smc": (["simulate", "--controller", "smc", "--set", "K=0"], 2, r"K=0.0"),
    "zero_rbf_width": (["simulate", "--controller", "smc", "--set", "rbf.width=0"], 2, r"width=0.0"),
    "gain_vector_length": (["simulate", "--controller", "smc", "--set", "K_V=20,30,40"], 2, r"K_V=.*needs 1 value \(every joint\) or 2"),
    "gain_not_a_number": (["simulate", "--controller", "ifotsmc", "--set", "gamma=abc"], 2, r"gamma='abc': needs a finite number or a fraction"),
    "list_to_a_scalar_gain": (["simulate", "--controller", "ifotsmc", "--set", "varpi=0.1,5"], 2, r"varpi is one number, not a list"),
    "fraction_by_zero": (["simulate", "--controller", "ifotsmc", "--set", "mu2=1/0"], 2, r"mu2='1/0'"),
    "enum_value_unknown": (["simulate", "--controller", "ifotsmc", "--set", "surface=flat"], 2, r"surface='flat': allowed printed, full-order"),
    "enum_disagrees_with_flag": (["simulate", "--controller", "ifotsmc", "--surface", "full-order", "--set", "surface=printed"], 2, r"disagree"),
    "nested_key_unknown": (["simulate", "--controller", "smc", "--set", "rbf.widht=2"], 2, r"rbf.widht: unknown; allowed: rbf.inputs"),
    "nested_group_unknown": (["simulate", "--controller", "smc", "--set", "net.width=2"], 2, r"no parameter group 'net'"),
    "whole_number_field": (["simulate", "--controller", "smc", "--set", "rbf.nodes=2.5"], 2, r"rbf.nodes='2.5': needs a whole number"),
    "negative_seed": (["sweep", "--controller", "smc", "--samples", "2", "--seed", "-1"], 2, r"--seed: '-1': needs a whole number >= 0"),
    "report_too_short": (["report", "--duration", "2"], 2, r"duration=2.0: .*needs at least 3.5 s"),
    "list_params_without_controller": (["simulate", "--list-params"], 2, r"--list-params needs --controller"),
    "no_controller": (["simulate", "--duration", "1"], 2, r"--controller NAME \(or --from FILE, or a \[controller\] table in the scenario file\) is needed"),
    "from_missing_file": (["simulate", "--from", "nope.json"], 2,
                          r"^fivebar-smc simulate: error: --from 'nope.json': cannot be read \(No "
                          r"such file or directory\); needs what simulate --out or export "
                          r"--controller wrote$"),
    "from_empty_folder": (["simulate", "--from", "."], 2, r"--from '\.': a folder without "
                          r"summary\.json or result\.npz \(simulate --out's\) or provenance\.json"),
    "variable_step_on_a_switching_law": (["simulate", "--controller", "smc", "--scenario", "nominal", "--duration", "0.2", "--integrator", "cvodes"], 1, r"cvodes solver gave up \(CV_TOO_MUCH_WORK: more than 20000 steps.*use integrator rk4"),
    "unknown_gain": (["simulate", "--controller", "ifotsmc", "--set", "gama=0.05"], 2, r"unknown parameter\(s\) \['gama'\]"),
    "set_without_value": (["simulate", "--controller", "ifotsmc", "--set", "gamma"], 2, r"needs KEY=VALUE"),
    "theta_wrong_length": (["dynamics", "--theta", "1,2,3"], 2, r"--theta 1.0,2.0,3.0: five-bar has 2 actuated joint"),
    "theta_nan": (["dynamics", "--theta", "nan,1"], 2, r"--theta: 'nan,1'"),
    "dtheta_one_number": (["dynamics", "--theta", T, "--dtheta", "1"], 2, r"--dtheta 1.0: five-bar has 2 actuated joint\(s\), so 2 number"),
    "r_scale_zero": (["dynamics", "--theta", T, "--r-scale", "0"], 2, r"--r-scale: '0'"),
    "dtheta_overflows": (["dynamics", "--theta", T, "--dtheta", "1e308,1e308", "--json"], 2, r"--dtheta 1e\+308,1e\+308: C overflow\(s\) the floating-point range there"),
    "singular_configuration": (["dynamics", "--theta", "0.86718,2.27462"], 2, r"--theta: theta=.* type-2 .* singular: measure .* < allowed minimum 0.05"),
    "report_negative_duration": (["report", "--duration", "-1"], 2, r"--duration: '-1'"),
    "bench_zero_repeats": (["bench", "--repeats", "0"], 2, r"--repeats: '0'"),
    "analyze_missing_file": (["analyze", "none.npz"], 2, r"'none.npz': no such file"),
    "mujoco_with_a_variable_step_solver": (["simulate", "--controller", "smc", "--plant", "mujoco", "--integrator", "cvodes"], 2, r"integration method='cvodes': applies to plant 'model'; plant 'mujoco' steps MuJoCo's RK4"),
    "mujoco_in_the_virtual_machine": (["simulate", "--controller", "smc", "--plant", "mujoco", "--backend", "vm"], 2, r"integration backend='vm': applies to plant 'model'"),
    "mujoco_with_a_tolerance": (["simulate", "--controller", "smc", "--plant", "mujoco", "--rtol", "1e-3"], 2, r"integration rtol=0.001: applies to plant 'model'"),
    "sampled_loop_variable_step": (["simulate", "--controller", "ctc", "--scenario", "SAMPLED", "--integrator", "cvodes"], 2, r"integrator 'cvodes': a sampled-data loop"),
    # Refused before the line a long run says what it runs with (there was one before the error).
    "horizon_of_too_many_steps": (["simulate", "--controller", "ctc", "--duration", "1e9"], 2, r"^fivebar-smc simulate: error: duration_s / dt_s = 1e\+12 steps: at most 1e7 allowed$"),
    "step_of_too_many_steps": (["simulate", "--controller", "ctc", "--dt", "1e-9"], 2, r"^fivebar-smc simulate: error: duration_s / dt_s = 1e\+10 steps: at most 1e7 allowed$"),
    "step_the_sampling_leaves_unused": (["simulate", "--controller", "ctc", "--scenario", "SAMPLED", "--dt", "0.0002"], 2,
                                        r"^fivebar-smc simulate: error: integration dt=0.0002 \(--dt\): unused, since the scenario's sampling sets the control rate \(control_rate_hz=500\) and the plant's step \(sampling.plant_dt_s=0.0005 s\); leave it unset, or change sampling.plant_dt_s$"),
}  # fmt: skip


def _check(capsys, argv, code, pattern, tmp_path):
    before = sorted(p.name for p in tmp_path.iterdir())
    try:
        got = main(argv)
    except SystemExit as exc:
        got = exc.code
    out, err = capsys.readouterr()
    # Warnings and progress lines (`simulate [1/2] ...`, and the notice of a first run still
    # going after SLOW_RUN_S, which a loaded machine reaches before a path check refuses) are
    # not the error line.
    lines = [x for x in err.strip().splitlines()
             if ": warning:" not in x and not re.match(r"^\w+ \[\d+/\d+\] ", x)
             and not re.match(r"^\w+: .*: still going after \d", x)]  # fmt: skip
    assert got == code, err
    assert out == ""
    assert "Traceback" not in err
    assert len(lines) == 1, err
    assert re.search(pattern, lines[0]), lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written


@pytest.mark.parametrize("name", sorted(CASES))
def test_cli_bad_input(name, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    argv, code, pattern = CASES[name]
    if "SAMPLED" in argv:  # a scenario file outside tmp_path, which must stay empty
        sampled = tmp_path.parent / f"{tmp_path.name}-sampled.toml"
        sampled.write_text("[sampling]\ncontrol_rate_hz = 500\nplant_dt_s = 0.0005\n")
        argv = [str(sampled) if a == "SAMPLED" else a for a in argv]
    _check(capsys, argv, code, pattern, tmp_path)


@pytest.mark.parametrize("name", sorted(TOML))
def test_toml_bad_input(name, capsys, tmp_path, monkeypatch):
    text, pattern = TOML[name]
    scen = tmp_path / "scen"
    scen.mkdir()
    (scen / f"{name}.toml").write_text(text + "\n")
    monkeypatch.chdir(tmp_path)
    _check(capsys, ["simulate", "--controller", "smc", "--duration", "1", "--scenario", f"scen/{name}.toml",
                    "--out", "run"], 2, pattern, tmp_path)  # fmt: skip


def test_unwritable_output_folder(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "file").write_text("x")
    _check(capsys, ["simulate", "--controller", "smc", "--duration", "0.1", "--out", "file/run"], 2,
           r"cannot create folder", tmp_path)  # fmt: skip


def test_analyze_csv_without_sliding_variable(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "r.csv").write_text("t,u1,u2\n0,1,2\n0.001,1,2\n")
    _check(capsys, ["analyze", "r.csv"], 2, r"missing columns \['s'\]", tmp_path)


def test_binary_and_non_utf8_files_are_input_errors(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bin.toml").write_bytes(bytes(range(256)))
    _check(
        capsys,
        ["simulate", "--controller", "smc", "--scenario", "bin.toml"],
        2,
        r"not UTF-8",
        tmp_path,
    )
    (tmp_path / "latin.toml").write_bytes("name = 'caf\xe9'".encode("latin-1"))
    _check(
        capsys,
        ["simulate", "--controller", "smc", "--scenario", "latin.toml"],
        2,
        r"not UTF-8",
        tmp_path,
    )


def test_negative_first_components_are_values(capsys, tmp_path):
    for argv in (["dynamics", "--theta", "-1.2,0.7", "--json"],
                 ["dynamics", "--theta", T, "--dtheta", "-0.5,0.2", "--json"]):  # fmt: skip
        assert main(argv) == 0
        assert capsys.readouterr().err == ""
    # A window that starts before the data do: a value, not an unknown option.
    t = np.arange(0, 1.5, 1e-3)
    rows = "\n".join(f"{x:.3f},{np.sin(x)},{np.cos(x)},{0.01 * np.sin(x)}" for x in t)
    (tmp_path / "log.csv").write_text("t,u,s,e\n" + rows + "\n")
    assert main(["analyze", str(tmp_path / "log.csv"), "--window", "-1:0.5"]) == 0
    out = capsys.readouterr().out
    assert "(the data start at t = 0 s, inside the window: 500 samples)" in out


def test_an_unwritable_cache_falls_back_and_says_so(capsys, tmp_path, monkeypatch):
    (tmp_path / "file").write_text("x")
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path / "file" / "cache"))  # cannot be made
    from fivebar_smc.toolbox import clear_caches
    from fivebar_smc.toolbox.storage.cache import CacheFallbackWarning

    clear_caches()
    with pytest.warns(CacheFallbackWarning, match="cannot be made .*is a file\\); using"):
        assert main(["dynamics", "--theta", T, "--json"]) == 0
    assert capsys.readouterr().err == ""
    clear_caches()


def test_fractions_and_enums_reach_the_controller(capsys, tmp_path):
    import json

    argv = ["simulate", "--controller", "ifotsmc", "--scenario", "nominal", "--duration", "0.1",
            "--set", "mu2=2/3", "--set", "surface=printed", "--set", "u_sw0=0.1", "--json"]  # fmt: skip
    assert main(argv) == 0
    out = json.loads(capsys.readouterr().out)
    params = out["provenance"]["controller"]["params"]
    assert (
        params["mu2"] == 2 / 3 and params["surface"] == "printed" and params["u_sw0"] == [0.1, 0.1]
    )


def test_list_params_names_every_field_with_its_default(capsys):
    import json

    assert main(["simulate", "--controller", "ifotsmc", "--list-params", "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["params"]
    names = {r["name"] for r in rows}
    assert {"omega1", "mu2", "surface", "rbf.width", "gamma"} <= names
    assert next(r for r in rows if r["name"] == "mu2")["default"] == 0.6
    assert all(r["description"] for r in rows)


def test_count_of_distinct_bad_inputs():
    assert len(CASES) + len(TOML) + 2 >= 25


def test_friction_that_would_have_no_effect_is_refused(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "f.toml").write_text('base = "nominal"\n[friction]\ncoulomb_Nm = 0.3\n')
    _check(capsys, ["simulate", "--controller", "smc", "--scenario", "f.toml"], 2,
           r"friction.coulomb_Nm=0.3 has no effect with friction.model='none'", tmp_path)  # fmt: skip
    (tmp_path / "u.toml").write_text('base = "nominal"\n[uncertainty]\nviscous_Nms = [0.5, 0.9]\n')
    _check(capsys, ["sweep", "--controller", "smc", "--samples", "2", "--scenario", "u.toml"], 2,
           r"uncertainty.viscous_Nms: has no effect", tmp_path)  # fmt: skip


def test_binary_csv_is_an_input_error(capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "b.csv").write_bytes(bytes(range(256)) * 4)
    _check(capsys, ["analyze", "b.csv"], 2, r"not UTF-8 text", tmp_path)


def test_a_run_too_short_for_its_metrics_says_not_measured(capsys):
    import json

    assert (
        main(["simulate", "--controller", "smc", "--dt", "0.5", "--duration", "3", "--json"]) == 0
    )
    out = json.loads(capsys.readouterr().out)
    assert out["diverged"] and "needs at least 2" in out["not_measured"]


def test_a_long_run_is_refused_before_it_says_what_it_runs(capsys, tmp_path, monkeypatch):
    # MuJoCo's loop (a long run) prints what it runs: bad parameters in the scenario file are
    # refused first, in one line naming the scenario and the table.
    monkeypatch.chdir(tmp_path)
    (tmp_path / "heavy.toml").write_text(
        'base = "nominal"\nduration_s = 0.5\n[parameters]\nm12 = -1.0\n'
    )
    for plant in ("mujoco", "model"):
        code = main(
            ["simulate", "--controller", "smc", "--scenario", "heavy.toml", "--plant", plant]
        )
        out, err = capsys.readouterr()
        assert code == 2 and out == ""
        lines = [x for x in err.strip().splitlines() if ": warning:" not in x]
        assert len(lines) == 1, lines
        assert re.search(r"scenario 'heavy': parameters: .*mass: 'm12' = -1 at these parameters: "
                         r"must be > 0", lines[0]), lines[0]  # fmt: skip


def test_a_fifo_as_a_description_is_refused_without_blocking(capsys, tmp_path, monkeypatch):
    import os

    monkeypatch.chdir(tmp_path)
    os.mkfifo(tmp_path / "pipe.toml")  # opening it for reading would wait for a writer
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main(["derive", "--mechanism", "pipe.toml"]) == 2
    assert "mechanism file 'pipe.toml': not a regular file" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_an_exception_in_a_users_law_names_the_law(capsys, tmp_path, monkeypatch):
    pkg = tmp_path / "mylaws"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "boom.py").write_text(
        "from dataclasses import dataclass\n"
        "from fivebar_smc.toolbox import Controller\n\n"
        "@dataclass(frozen=True)\n"
        "class Boom(Controller):\n"
        "    name = 'boom'\n"
        "    def state_sizes(self, n):\n"
        "        return {}\n"
        "    def control(self, c):\n"
        "        raise RuntimeError('my bug')\n"
        "    def update(self, c, u, ddtheta):\n"
        "        return None, {}\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    _check(capsys, ["simulate", "--controller", "mylaws.boom:Boom", "--duration", "1"], 2,
           r"controller 'boom' \(mylaws.boom:Boom\): its control\(\) raised RuntimeError: my bug",
           work)  # fmt: skip


def test_an_uncertainty_range_whose_end_the_links_refuse_is_refused_before_any_draw(
    capsys, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "u.toml").write_text(
        'mechanism = "two-link-arm"\n[uncertainty]\nm1 = [-3.0, 2.0]\n'
    )
    _check(capsys, ["sweep", "--controller", "smc", "--samples", "2", "--scenario", "u.toml"], 2,
           r"uncertainty.m1=\[-3, 2\]: its end m1 = -3 is refused: parameters: "
           r"chains\[0\].links\[0\].mass: 'm1' = -3 at these parameters: must be > 0",
           tmp_path)  # fmt: skip


@pytest.mark.parametrize(
    ("table", "pattern"),
    [("coulomb_Nm = [-0.3, 0.3]", r"uncertainty.coulomb_Nm=\[-0.3, 0.3\]: its end coulomb_Nm = "
      r"-0.3 is refused: friction.coulomb_Nm=-0.3: must be >= 0"),
     ("onset_s = [-1.0, 2.0]", r"uncertainty.onset_s=\[-1, 2\]: its end onset_s = -1 is refused: "
      r"disturbance.onset_s=-1.0: must be >= 0")],
)  # fmt: skip
def test_a_friction_or_onset_range_whose_end_is_refused_is_refused_before_any_draw(
    table, pattern, capsys, tmp_path, monkeypatch
):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "u.toml").write_text(f'base = "paper"\n[uncertainty]\n{table}\n')
    _check(capsys, ["sweep", "--controller", "smc", "--samples", "2", "--scenario", "u.toml"], 2,
           pattern, tmp_path)  # fmt: skip


@pytest.mark.parametrize(
    ("old", "new", "pattern"),
    [("[parameters]", 'gravity_m_s2 = [0.0, "-9.81/(g - 1)"]\n\n[parameters]',
      r"gravity_m_s2\[1\]: '-9.81/\(g - 1\)' = -inf at these parameters: needs a finite value"),
     ('base_m = ["l0", 0.0]', 'base_m = ["l0/(g - 1)", 0.0]',
      r"chains\[1\]\.base_m\[0\]: 'l0/\(g - 1\)' = inf at these parameters: needs a finite value")],
    ids=["gravity", "base"],
)  # fmt: skip
def test_a_frame_value_that_divides_by_zero_at_the_scenario_s_parameters_is_refused(
    old, new, pattern, capsys, tmp_path, monkeypatch
):
    # Finite at the defaults (g = 2), so the description is accepted; not at the scenario's
    # g = 1, where the run used to start and diverge at t = 0 instead of being refused. The
    # message shows the value as the file wrote it, not as sympy prints it.
    text = description_text("five-bar")[0]
    assert text.count(old) == 1
    text = text.replace(old, new).replace("[parameters]", "[parameters]\ng = 2.0", 1)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "mine.toml").write_text(text)
    (tmp_path / "s.toml").write_text(
        'mechanism = "mine.toml"\nduration_s = 0.3\n[parameters]\ng = 1.0\n'
    )
    _check(capsys, ["simulate", "--controller", "smc", "--scenario", "s.toml"], 2,
           rf"scenario 's': parameters: {pattern}", tmp_path)  # fmt: skip


@pytest.mark.parametrize(
    ("name", "content", "pattern"),
    [("ragged.csv", "t,u,s\n0,1,2\n0.001,1\n",
      r"^fivebar-smc analyze: error: 'ragged\.csv': not numeric CSV \(the number of columns "
      r"changed from 3 to 2 at row 2\)$"),  # not NumPy's advice to pass usecols
     ("run.json", "{}", r"'run\.json': allowed a \.npz or \.csv file, a folder simulate --out "
      r"wrote, or a robot's log \(\.bag, \.mcap, \.db3, or a ROS 2 bag's folder\)$"),
     ("text.npz", "t,u,s\n0,1,2\n", r"'text\.npz': not an NPZ archive, and NumPy would read it "
      r"as a pickle, which is never loaded$")],
)  # fmt: skip
def test_analyze_names_what_it_reads_and_not_numpy_s_advice(capsys, tmp_path, monkeypatch,
                                                            name, content, pattern):  # fmt: skip
    monkeypatch.chdir(tmp_path)
    (tmp_path / name).write_text(content)
    _check(capsys, ["analyze", name], 2, pattern, tmp_path)


@pytest.mark.parametrize("flags", [["--duration", "1e9"], ["--dt", "1e-9"]])
def test_a_horizon_of_too_many_steps_is_refused_before_any_progress_line(flags, capsys):
    # A long run says what it runs before it starts: the refusal comes before that line.
    code = main(["simulate", "--controller", "ctc", *flags])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1 and "at most 1e7 allowed" in err


def test_export_of_a_mechanism_that_never_closes_is_refused_and_writes_nothing(
    capsys, tmp_path, monkeypatch
):
    # The five-bar with its bases 2 m apart: no configuration closes its loop (derive's
    # checks cannot run on it either); export wrote C for it, exit 0.
    text = description_text("five-bar")[0]
    assert text.count("l0 = 0.132") == 1
    monkeypatch.chdir(tmp_path)
    (tmp_path / "apart.toml").write_text(text.replace("l0 = 0.132", "l0 = 2.0"))
    _check(capsys, ["export", "--mechanism", "apart.toml", "--out", "c"], 2,
           r"mechanism 'five-bar': its loop closes nowhere clear of singularities at its default "
           r"parameters", tmp_path)  # fmt: skip
