"""Generated functions of described mechanisms: closed form against Newton, against the
five-bar's dedicated functions, inverse kinematics, singularity measures, the CLI."""

import json

import numpy as np
import pytest
from cli_runs import run

from fivebar_smc.derivation.description import parse_description
from fivebar_smc.derivation.description_files import description_text
from fivebar_smc.toolbox.dynamics.mechanism import load_mechanism
from fivebar_smc.toolbox.dynamics.mechanism_functions import mechanism_functions
from fivebar_smc.toolbox.dynamics.model import FiveBarModel, MechanismModel
from fivebar_smc.toolbox.errors import InputError, SingularConfigurationError

#: The issue's configurations, one per built-in.
CONFIGURATIONS = {
    "three-link-arm": ("0.3,-0.5,0.8", "0.1,0.2,-0.3"),
    "two-link-arm": ("0.3,-0.5", "0.1,0.2"),
    "four-bar": ("1.0", "0.5"),
}


@pytest.fixture(scope="module")
def four_bar():
    return load_mechanism("four-bar")


def test_newton_on_the_closure_equals_the_closed_form(four_bar):
    FOUR = description_text("four-bar")[0]
    closed = four_bar.functions()
    seed = '\n[assembly]\nsolver = "newton"\npassive_seed_rad = [0.6, 1.8]\n'
    newton = mechanism_functions(parse_description(FOUR + seed))
    p = four_bar.defaults
    worst = 0.0
    for crank in np.linspace(0.2, 1.6, 8):  # within Newton's basin from the seed
        for name, args in (("fk", ([crank], p)), ("M_a", ([crank], p)),
                           ("C_a", ([crank], [0.7], p))):  # fmt: skip
            a = np.array(closed[name](*args)[0] if name == "fk" else closed[name](*args))
            b = np.array(newton[name](*args)[0] if name == "fk" else newton[name](*args))
            worst = max(worst, float(np.abs(a - b).max() / np.abs(a).max()))
        assert float(newton["fk"]([crank], p)[2]) >= 0  # Newton's residual within tolerance
    assert worst < 1e-12, worst


def test_the_generic_generator_reproduces_the_five_bar_s_dedicated_functions(functions):
    described = load_mechanism("five-bar")
    generic = mechanism_functions(parse_description(described.text))
    reference = FiveBarModel(functions=functions)
    p = described.defaults
    rng = np.random.default_rng(3)
    worst = {"M_a": 0.0, "C_a": 0.0, "P": 0.0, "ik": 0.0, "type1": 0.0, "type2": 0.0}
    for _ in range(20):
        point = np.array([0.066, 0.17]) + rng.uniform(-0.03, 0.03, 2)
        theta, dtheta = reference.ik(point), rng.uniform(-3, 3, 2)
        for name, args in (("M_a", (theta, p)), ("C_a", (theta, dtheta, p))):
            a, b = np.array(functions[name](*args)), np.array(generic[name](*args))
            worst[name] = max(worst[name], float(np.abs(a - b).max() / np.abs(a).max()))
        worst["P"] = max(worst["P"], float(np.abs(np.array(generic["fk"](theta, p)[0]).ravel()
                                                  - point).max()))  # fmt: skip
        worst["ik"] = max(worst["ik"], float(np.abs(np.array(generic["ik"](point, p)).ravel()
                                                    - theta).max()))  # fmt: skip
        # The generic measures are the five-bar's own: min_i |sin(theta_i2 - theta_i1)| and
        # |sin(theta12 - theta22)|.
        for k, kind in enumerate(("type1", "type2")):
            worst[kind] = max(worst[kind], abs(float(generic["singularity"](theta, p)[k])
                                               - float(functions["singularity"](theta, p)[k])))  # fmt: skip
    assert max(worst.values()) < 1e-11, worst


def test_the_type_1_measure_is_the_five_bar_s_own_everywhere_the_loop_closes(functions):
    # Not only near the circle: every closing configuration of the actuated angles, legs
    # folded and stretched among them, where a Hadamard ratio of J read the type-2 value.
    described = load_mechanism("five-bar")
    generic = mechanism_functions(parse_description(described.text))
    theta = np.random.default_rng(5).uniform(-np.pi, np.pi, (2, 2000))
    p = described.defaults
    closes = np.array(generic["fk"].map(2000)(theta, p)[2]).ravel() >= 0
    mine, theirs = (np.array(F["singularity"].map(2000)(theta, p)[0]).ravel()[closes]
                    for F in (generic, functions))  # fmt: skip
    assert closes.sum() > 1000 and (theirs < 0.05).sum() > 50  # near type-1 singularities
    np.testing.assert_allclose(mine, theirs, atol=1e-9)


def _type_1_by_finite_differences(F, theta, p, levers, scale):
    """min_j 1 / (l_j |row_j(J^-1)|) from a central-difference task Jacobian of ``fk``."""
    h, n = 1e-6, len(theta)
    J = np.column_stack([(np.array(F["fk"](theta + h * e, p)[0]).ravel()
                          - np.array(F["fk"](theta - h * e, p)[0]).ravel()) / (2 * h)
                         for e in np.eye(n)])  # fmt: skip
    rows = np.linalg.inv(np.diag(scale[: len(J)]) @ J)
    return min(1.0, 1.0 / max(levers[j] * np.linalg.norm(rows[j]) for j in range(n)))


OTHER_FIVE_BAR = description_text("five-bar")[0].replace(
    'name = "five-bar"', 'name = "other"\ngravity_m_s2 = [0.0, -9.81]'
).replace("l11 = 0.102", "l11 = 0.2").replace("l21 = 0.102", "l21 = 0.2").replace(
    "l12 = 0.18", "l12 = 0.35").replace("l22 = 0.18", "l22 = 0.35").replace(
    "l0 = 0.132", "l0 = 0.25")  # fmt: skip


@pytest.mark.parametrize("text", [OTHER_FIVE_BAR, "two-link-arm", "three-link-arm"],
                         ids=["five-bar-of-other-lengths", "two-link-arm", "three-link-arm"])  # fmt: skip
def test_the_type_1_measure_against_finite_differences(text):
    # An independent computation from fk alone, on a closed chain with gravity and two serial
    # arms in relative angles (one with an orientation row): equal wherever the loop closes,
    # and 0 on the way into a singularity.
    d = parse_description(description_text(text)[0] if "\n" not in text else text)
    F, p = mechanism_functions(d), np.array(list(d.defaults.values()))
    levers = [float(d.defaults[f"l{a}"]) for a in d.linkage.actuated]
    end = levers[-1]
    scale = np.array([1.0, 1.0, end])
    rng = np.random.default_rng(11)
    compared = 0
    for _ in range(300):
        theta = rng.uniform(-np.pi, np.pi, d.n)
        if float(F["fk"](theta, p)[2]) < 0 or float(F["singularity"](theta, p)[1]) < 0.05:
            continue
        t1 = float(F["singularity"](theta, p)[0])
        assert 0.0 <= t1 <= 1.0
        assert t1 == pytest.approx(_type_1_by_finite_differences(F, theta, p, levers, scale),
                                   rel=1e-5, abs=1e-7)  # fmt: skip
        compared += 1
    assert compared > 50


def test_a_five_bar_of_other_lengths_is_refused_at_a_folded_leg():
    # The trial's case: a described five-bar through min |sin(theta_i2 - theta_i1)| = 0.044.
    d = parse_description(OTHER_FIVE_BAR)
    model = MechanismModel(mechanism_functions(d), np.array(list(d.defaults.values())))
    rng = np.random.default_rng(2)
    for _ in range(2000):
        theta = rng.uniform(-np.pi, np.pi, 2)
        _, passive, gap = model.functions["fk"](theta, model.p)
        t1, t2 = (float(v) for v in model.functions["singularity"](theta, model.p))
        s1 = abs(np.sin(float(passive[0]) - theta[0]))
        if float(gap) >= 0 and t2 > 0.2 and 0.01 < s1 < 0.044:
            break
    else:
        pytest.fail("no configuration near a folded or stretched leg drawn")
    assert t1 <= s1 + 1e-12
    with pytest.raises(SingularConfigurationError, match="type-1"):
        model.check_configuration(theta)


@pytest.mark.parametrize("name", ["two-link-arm", "three-link-arm"])
def test_numeric_inverse_kinematics_inverts_forward_kinematics(name):
    mechanism = load_mechanism(name)
    model = MechanismModel(mechanism.functions(), mechanism.defaults)
    theta = np.array(mechanism.example_theta())
    point = model.fk(theta)
    np.testing.assert_allclose(model.ik(point), theta, atol=1e-10)


def test_a_stretched_arm_is_refused_as_singular():
    mechanism = load_mechanism("two-link-arm")
    model = MechanismModel(mechanism.functions(), mechanism.defaults)
    with pytest.raises(SingularConfigurationError, match="type-1"):
        model.dynamics([0.3, 0.0])
    with pytest.raises(InputError, match="needs exactly 2 numbers"):
        model.dynamics([0.3])


@pytest.mark.parametrize("name", sorted(CONFIGURATIONS))
def test_dynamics_json_of_every_built_in(capsys, name):
    theta, dtheta = CONFIGURATIONS[name]
    code, out, err = run(capsys, "dynamics", "--mechanism", name, f"--theta={theta}",
                         f"--dtheta={dtheta}", "--json")  # fmt: skip
    assert code == 0 and err == ""
    d = json.loads(out)
    assert list(d) == ["theta", "dtheta", "M", "C", "G", "P", "passive"]
    mechanism = load_mechanism(name)
    n = mechanism.n
    M = np.array(d["M"])
    assert M.shape == (n, n) and np.allclose(M, M.T, rtol=0, atol=1e-15)
    assert np.all(np.linalg.eigvalsh(M) > 0)
    assert len(d["G"]) == n and len(d["P"]) == mechanism.task_size
    assert len(d["passive"]) == len(mechanism.description.linkage.passive_index)
    gravity = "gravity_m_s2" in mechanism.text
    assert (np.abs(d["G"]).max() > 0.1) == gravity  # the arms hang in a vertical plane


def test_a_user_description_file_works_everywhere(capsys, tmp_path):
    mine = tmp_path / "my-arm.toml"
    mine.write_text(description_text("two-link-arm")[0].replace('name = "two-link-arm"',
                                                                'name = "my-arm"'))  # fmt: skip
    code, out, _ = run(capsys, "dynamics", "--mechanism", str(mine), "--theta=0.3,-0.5", "--json")
    assert code == 0
    builtin = MechanismModel(load_mechanism("two-link-arm").functions(),
                             load_mechanism("two-link-arm").defaults).dynamics([0.3, -0.5])  # fmt: skip
    assert json.loads(out)["M"] == builtin["M"]
    code, out, _ = run(capsys, "export", "--mechanism", str(mine), "--out", str(tmp_path / "c"),
                       "--json")  # fmt: skip
    assert code == 0 and {"my_arm_dynamics.c", "my_arm_dynamics.h", "README.md"} <= {
        p.name for p in (tmp_path / "c").iterdir()}  # fmt: skip


def test_a_centre_of_mass_without_a_parameter_of_its_own_is_said_to_stay_unscaled():
    import warnings

    from fivebar_smc.toolbox.dynamics.mechanism import mechanism_from_text
    from fivebar_smc.toolbox.errors import ModelWarning

    text = description_text("two-link-arm")[0]
    arm = mechanism_from_text(text, "built-in two-link-arm")
    mine_text = text.replace('com = "r1"', 'com = "l1/2"').replace('r1 = "l1 / 2"\n', "")
    mine = mechanism_from_text(mine_text, "mine.toml")
    assert arm.unscaled_com == ()
    assert mine.unscaled_com == (("chains[0].links[0]", "l1/2"),)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the arm's model scales every centre of mass: no warning
        scaled = arm.estimated(arm.defaults, 0.9)
    assert np.count_nonzero(scaled != arm.defaults) == 2  # r1 and r2
    with pytest.warns(ModelWarning, match=r"chains\[0\].links\[0\].com = 'l1/2' names no "
                      r"parameter of its own, so estimate_com_scale=0.9 leaves it"):  # fmt: skip
        ours = mine.estimated(mine.defaults, 0.9)
    assert np.count_nonzero(ours != mine.defaults) == 1  # r2 alone
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # an exact model asked for: nothing to say
        mine.estimated(mine.defaults, 1.0)


def test_a_run_read_from_its_stored_plan_warns_of_an_unscaled_centre_of_mass(tmp_path):
    # The second run of the same inputs builds no model (its plan is stored): it warns alike.
    from fivebar_smc.toolbox.controllers import make_controller
    from fivebar_smc.toolbox.errors import ModelWarning
    from fivebar_smc.toolbox.sim.experiment import run_experiment
    from fivebar_smc.toolbox.sim.integration import Integration
    from fivebar_smc.toolbox.sim.run_plan import plan_key, stored_run
    from fivebar_smc.toolbox.sim.scenario import scenario_from_toml

    text = description_text("two-link-arm")[0]
    (tmp_path / "mine.toml").write_text(
        text.replace('com = "r1"', 'com = "l1/2"').replace('r1 = "l1 / 2"\n', ""))  # fmt: skip
    (tmp_path / "run.toml").write_text('base = "nominal"\nmechanism = "mine.toml"\n'
                                       "duration_s = 0.2\n[trajectory]\nkind = \"joint\"\n"
                                       "offset_rad = [0.3, 1.0]\namplitude_rad = [0.1]\n"
                                       "frequency_hz = [0.5]\n")  # fmt: skip
    sc = scenario_from_toml(tmp_path / "run.toml")
    with pytest.warns(ModelWarning, match=r"'l1/2' names no parameter of its own"):
        first = run_experiment("ctc", sc)  # builds the model and stores the run's plan
    assert stored_run(plan_key(make_controller("ctc"), sc, Integration(dt=sc.dt_s), "model"))
    with pytest.warns(ModelWarning, match=r"'l1/2' names no parameter of its own"):
        again = run_experiment("ctc", sc)  # read from that plan
    assert np.array_equal(first.theta, again.theta)


def test_a_parameter_s_unit_comes_from_where_it_stands_alone():
    from fivebar_smc.toolbox.dynamics.mechanism import mechanism_from_text

    text = description_text("two-link-arm")[0]
    assert load_mechanism("two-link-arm").unit("g") == "m/s^2"  # gravity = [0, "-g"]
    tilted = text.replace('gravity_m_s2 = [0.0, "-g"]',
                          'gravity_m_s2 = ["g * sin(tilt)", "-g * cos(tilt)"]').replace(
        "g = 9.81", "g = 9.81\ntilt = 0.2")  # fmt: skip
    # Its inertia an expression of its mass and length: still kg and m, as the links say.
    arm = mechanism_from_text(tilted, "tilted.toml")
    units = {p: arm.unit(p) for p in arm.parameter_names}
    assert units["tilt"] == "rad" and units["g"] == "m/s^2"  # inside the sine, and outside it
    assert (units["l1"], units["m1"], units["Iz1"], units["r1"]) == ("m", "kg", "kg m^2", "m")


def test_bad_mechanism_input_exits_2_naming_it(capsys, tmp_path):
    code, _, err = run(capsys, "dynamics", "--mechanism", "six-bar", "--theta=1")
    assert code == 2 and "mechanism 'six-bar': allowed" in err and len(err.splitlines()) == 1
    bad = tmp_path / "bad.toml"
    bad.write_text(description_text("four-bar")[0].replace('mass = "m_BC"', "mass = 0"))
    code, _, err = run(capsys, "dynamics", "--mechanism", str(bad), "--theta=1")
    assert code == 2 and "chains[0].links[1].mass" in err and len(err.splitlines()) == 1


def test_the_c_export_of_a_mechanism_agrees_with_casadi(tmp_path):
    from fivebar_smc.toolbox.codegen.toolchain import c_compiler, compile_shared
    from fivebar_smc.toolbox.dynamics.c_export import export_c

    if c_compiler() is None:
        pytest.skip("no C compiler")
    import casadi as ca

    mechanism = load_mechanism("three-link-arm")
    target = mechanism.c_target()
    export_c(mechanism.functions(), tmp_path / "c", target)
    lib = compile_shared(tmp_path / "c" / f"{target.basename}.c", tmp_path / "lib.so")
    F = mechanism.functions()
    theta, dtheta, p = [0.3, -0.5, 0.8], [0.1, 0.2, -0.3], mechanism.defaults
    for name, args in (("M_a", (theta, p)), ("C_a", (theta, dtheta, p)), ("gravity", (theta, p))):
        c = np.array(ca.external(target.prefix + name, str(lib))(*args))
        np.testing.assert_allclose(c, np.array(F[name](*args)), rtol=1e-13, atol=1e-16)


@pytest.mark.parametrize(("name", "prefix"), [("2r-arm.v2", "m2r_arm_v2_"), ("_arm--x.", "arm_x_")])
def test_any_name_a_description_may_have_exports_valid_c_names(name, prefix, tmp_path):
    # A description's name may start with a digit or hold runs of '-', '_' and '.', and
    # neither C nor CasADi's code generator takes such a name ("arm-" made the export fail
    # in CasADi's name check): the prefix keeps single underscores, none at either end, and
    # an "m" before a digit, in the dynamics' export and the deployed controller's alike.
    from fivebar_smc.toolbox.codegen.toolchain import c_compiler, compile_shared
    from fivebar_smc.toolbox.dynamics.c_export import c_name, export_c

    if c_compiler() is None:
        pytest.skip("no C compiler")
    import casadi as ca

    path = tmp_path / "arm.toml"
    path.write_text(description_text("two-link-arm")[0].replace(
        'name = "two-link-arm"', f'name = "{name}"'))  # fmt: skip
    mechanism = load_mechanism(str(path))
    assert mechanism.c_prefix == prefix
    assert load_mechanism("three-link-arm").c_prefix == "three_link_arm_"
    assert load_mechanism("five-bar").c_prefix == "fivebar_"
    assert [c_name(t) for t in ("user-pid", "a__b", "9", "-", "ifotsmc")] == [
        "user_pid", "a_b", "m9", "m", "ifotsmc"]  # fmt: skip
    target = mechanism.c_target()
    assert (target.prefix, target.basename) == (prefix, f"{prefix}dynamics")
    export_c(mechanism.functions(), tmp_path / "c", target)
    lib = compile_shared(tmp_path / "c" / f"{target.basename}.c", tmp_path / "lib.so")
    theta, p = [0.3, -0.5], mechanism.defaults
    c = np.array(ca.external(f"{prefix}M_a", str(lib))(theta, p))
    np.testing.assert_allclose(c, np.array(mechanism.functions()["M_a"](theta, p)), rtol=1e-13)


def test_derive_writes_a_mechanism_s_report_whose_checks_pass(capsys, tmp_path):
    code, out, _ = run(capsys, "derive", "--mechanism", "four-bar", "--out", str(tmp_path),
                       "--json", "--quiet")  # fmt: skip
    result = json.loads(out)
    assert code == 0 and result["failed_checks"] == []
    text = (tmp_path / "mechanisms" / "four-bar.md").read_text()
    for section in ("## 1. The description", "## 4. Loop closure", "G_a", "## 6. Checks"):
        assert section in text
    checks = result["checks"]
    assert checks["kinematics"]["max_loop_closure_m"] < 1e-12
    assert checks["energy"]["max_relative_drift"] < 1e-8
