"""The derivation checks judge the model, not the built-ins' proportions (DESIGN §15,
"Allowances"): valid mechanisms a user writes pass every check (or say why one cannot
run), ``derive`` never crashes on them, and a wrong model still fails."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest
from hypothesis import HealthCheck, assume, example, given, settings
from hypothesis import strategies as st

from fivebar_smc.toolbox.app.cli import main
from fivebar_smc.toolbox.app.mechanism_report import render
from fivebar_smc.toolbox.dynamics.mechanism import Mechanism, load_mechanism
from fivebar_smc.toolbox.dynamics.mechanism_checks import run_all, verdicts

#: The paper's five-bar stood up in a vertical plane: it falls into a type-2 singularity
#: within 0.3 s, which once crashed `derive` (CVODES: CV_TOO_MUCH_WORK).
UPRIGHT_FIVE_BAR = """
name = "upright-five-bar"
summary = "The paper's five-bar in a vertical plane"
gravity_m_s2 = [0.0, -9.81]

[parameters]
l0 = 0.132
l11 = 0.102
l12 = 0.18
l21 = 0.102
l22 = 0.18
m11 = 0.8
m12 = 1.17
m21 = 0.78
m22 = 1.2

[[chains]]
name = "left"
links = [
  { name = "11", length = "l11", com = 0.05, mass = "m11", inertia = 0.0027, actuated = true },
  { name = "12", length = "l12", com = 0.09, mass = "m12", inertia = 0.0013 },
]

[[chains]]
name = "right"
base_m = ["l0", 0.0]
links = [
  { name = "21", length = "l21", com = 0.055, mass = "m21", inertia = 0.0031, actuated = true },
  { name = "22", length = "l22", com = 0.09, mass = "m22", inertia = 0.0013 },
]

[[closures]]
points = ["left", "right"]
branch = "left"

[end_effector]
point = "left"

[assembly]
ik_seed_rad = [1.9, 1.2]
"""

#: A closed chain of 3 DOF: a five-bar whose left chain has a second actuated link, in a
#: vertical plane. Its task space (a point) is not square: no ik.
THREE_DOF_CLOSED_CHAIN = """
name = "three-dof-five-bar"
gravity_m_s2 = [0.0, -9.81]

[parameters]
l0 = 0.2
l11 = 0.12
l13 = 0.08
l12 = 0.2
l21 = 0.15
l22 = 0.22
m = 0.5

[[chains]]
name = "left"
links = [
  { name = "11", length = "l11", com = "l11 / 2", mass = "m", inertia = "m * l11**2 / 12", actuated = true },
  { name = "13", length = "l13", com = "l13 / 2", mass = 0.3, inertia = "0.3 * l13**2 / 12", actuated = true },
  { name = "12", length = "l12", com = "l12 / 2", mass = 0.6, inertia = "0.6 * l12**2 / 12" },
]

[[chains]]
name = "right"
base_m = ["l0", 0.0]
links = [
  { name = "21", length = "l21", com = "l21 / 2", mass = "m", inertia = "m * l21**2 / 12", actuated = true },
  { name = "22", length = "l22", com = "l22 / 2", mass = 0.6, inertia = "0.6 * l22**2 / 12" },
]

[[closures]]
points = ["left", "right"]
branch = "left"

[end_effector]
point = "left"
"""

#: A serial 2R arm with absolute angles (each from +x), gravity a parameter.
ABSOLUTE_ANGLE_ARM = """
name = "absolute-arm"
gravity_m_s2 = [0.0, "-g"]

[parameters]
l1 = 0.4
l2 = 0.3
m1 = 1.5
m2 = 0.7
g = 9.81

[[chains]]
name = "arm"
angles = "absolute"
links = [
  { name = "1", length = "l1", com = "l1 / 2", mass = "m1", inertia = "m1 * l1**2 / 12", actuated = true },
  { name = "2", length = "l2", com = "0.4 * l2", mass = "m2", inertia = "m2 * l2**2 / 10", actuated = true },
]

[end_effector]
point = "arm"

[assembly]
ik_seed_rad = [-0.6, 0.4]
"""

#: A 3-DOF closed chain whose closure is not a dyad (two passive links on one side): the
#: passive angles come from Newton's steps, which stop short of rounding at a few states.
NEWTON_CLOSED_CHAIN = """
name = "newton-chain"
gravity_m_s2 = [0.0, -9.81]

[parameters]
l0 = 0.25
m = 0.4

[[chains]]
name = "left"
links = [
  { name = "11", length = 0.15, com = 0.075, mass = "m", inertia = 0.001, actuated = true },
  { name = "12", length = 0.12, com = 0.06, mass = "m", inertia = 0.0008 },
  { name = "13", length = 0.12, com = 0.06, mass = "m", inertia = 0.0008 },
]

[[chains]]
name = "right"
base_m = ["l0", 0.0]
links = [
  { name = "21", length = 0.15, com = 0.075, mass = "m", inertia = 0.001, actuated = true },
  { name = "22", length = 0.12, com = 0.06, mass = "m", inertia = 0.0008, actuated = true },
]

[[closures]]
points = ["left", "right"]

[end_effector]
point = "left"

[assembly]
passive_seed_rad = [0.6, -0.3]
"""

USER_MECHANISMS = {"upright": UPRIGHT_FIVE_BAR, "three-dof": THREE_DOF_CLOSED_CHAIN,
                   "absolute-arm": ABSOLUTE_ANGLE_ARM}  # fmt: skip


def _load(tmp_path, text: str, name: str = "mechanism") -> Mechanism:
    path = tmp_path / f"{name}.toml"
    path.write_text(text)
    return load_mechanism(str(path))


def _judge(checks: dict) -> list:
    """The verdicts, each passed or not run with its reason (what a valid mechanism gives)."""
    judged = verdicts(checks)
    bad = [(v.name, v.measured) for v in judged if v.passed is False]
    assert not bad, bad
    for v in judged:
        assert v.passed is True or (v.passed is None and v.measured.startswith("not run: ")), v
    return judged


@pytest.mark.slow
@pytest.mark.parametrize("key", [*USER_MECHANISMS, "newton"])
def test_a_user_s_valid_mechanism_passes_every_check(tmp_path, key):
    mechanism = _load(tmp_path, {**USER_MECHANISMS, "newton": NEWTON_CLOSED_CHAIN}[key])
    checks = run_all(mechanism)
    judged = {v.name: v for v in _judge(checks)}
    # Every check ran on these (MuJoCo and a C compiler are installed for the tests) but
    # ik on the 3-DOF chain, which has none.
    for name in ("mass_matrix", "skew_symmetry", "energy", "sympy_vs_casadi", "mujoco_exact"):
        assert judged[name].passed is True, judged[name]
    assert ("ik_fk" in judged) == (key not in ("three-dof", "newton"))
    assert ("loop_closure" in judged) == (key != "absolute-arm")
    # The allowance is the mechanism's own: shown in the required column with its figures.
    assert "1000 ε" in judged["skew_symmetry"].required
    if key == "upright":
        # It falls into a type-2 singularity: the energy check ran up to just before it and
        # says so (this once crashed derive: CVODES' CV_TOO_MUCH_WORK).
        energy = checks["energy"]
        assert 0.1 < energy["duration_s"] < 2 and "type-2 measure falls below" in energy["stopped"]
        assert "stopped at" in judged["energy"].description


@pytest.mark.slow
@pytest.mark.parametrize("key", list(USER_MECHANISMS))
def test_derive_exits_0_on_a_user_s_valid_mechanism(tmp_path, capfd, key):
    path = tmp_path / f"{key}.toml"
    path.write_text(USER_MECHANISMS[key])
    code = main(["derive", "--mechanism", str(path), "--out", str(tmp_path), "--json", "--quiet"])
    out, err = capfd.readouterr()  # file-descriptor level: SUNDIALS prints there, not via Python
    assert code == 0, err
    assert "mxstep" not in err and "At t =" not in err and "internal error" not in err
    result = json.loads(out)
    assert result["failed_checks"] == []
    _judge(result["checks"])
    name = load_mechanism(str(path)).name
    assert "**FAIL**" not in (tmp_path / "mechanisms" / f"{name}.md").read_text()


@dataclasses.dataclass(frozen=True)
class _WrongMass(Mechanism):
    """A mechanism whose mass matrix (and so its forward dynamics) is another's: what a
    derivation with a wrong inertia would give, beside the right kinetic energy."""

    wrong: Mechanism | None = None

    def functions(self, force: bool = False):
        right, wrong = dict(super().functions(force)), self.wrong.functions(force)
        for name in ("M_a", "mass_coriolis", "forward_dynamics"):
            right[name] = wrong[name]
        return right


@pytest.mark.slow
def test_a_wrong_mass_matrix_fails_the_checks_that_would_see_it(tmp_path):
    right = _load(tmp_path, UPRIGHT_FIVE_BAR, "right")
    # The distal links' inertia 30 % too large: a mis-specified description's mass matrix.
    wrong_text = UPRIGHT_FIVE_BAR.replace("inertia = 0.0013", "inertia = 0.00169")
    wrong = _load(tmp_path, wrong_text.replace("upright-five-bar", "wrong-five-bar"), "wrong")
    bad = _WrongMass(right.record, right.text, right.source, wrong=wrong)
    checks = run_all(bad)
    judged = {v.name: v for v in verdicts(checks)}
    failed = {name for name, v in judged.items() if v.passed is False}
    assert {"energy", "skew_symmetry", "sympy_vs_casadi", "mujoco_soft", "mujoco_exact"} <= failed
    # A failure says what it would mean, in the report too.
    assert "wrong model" in judged["mujoco_exact"].meaning
    entry, _ = right.functions_entry()
    data = json.loads((entry / "report_data.json").read_text())
    text = render(bad, data, checks, "Made for a test.")
    assert "**FAIL**" in text and "What the failures mean:" in text
    assert "* `mujoco_exact`: a wrong model" in text
    # The checks that do not read M_a still pass.
    assert judged["loop_closure"].passed is True


def _elbows_out(l0: float, l11: float, l12: float, l21: float, l22: float):
    """Actuated angles (rad) placing P above the base's midpoint with both elbows out (the
    `left` branch), or None where no such P is comfortably reachable."""
    lo = max(abs(l11 - l12), abs(l21 - l22), l0 / 2)
    hi = min(l11 + l12, l21 + l22)
    if hi - lo < 0.05 * hi:
        return None
    d = (lo + hi) / 2
    h = math.sqrt(d * d - l0 * l0 / 4)
    a1 = math.acos((l11**2 + d * d - l12**2) / (2 * l11 * d))
    a2 = math.acos((l21**2 + d * d - l22**2) / (2 * l21 * d))
    return math.atan2(h, l0 / 2) + a1, math.atan2(h, -l0 / 2) - a2


def five_bar_text(lengths, masses, inertia_factors, com_fractions, gravity, seed) -> str:
    """A five-bar's description: lengths (l0, l11, l12, l21, l22) m, per link (11, 12, 21,
    22) its mass (kg), inertia as a factor of m l²/12, centre of mass as a fraction of l."""
    l0, *links = (float(v) for v in lengths)
    names = ("11", "12", "21", "22")
    params = [f"l0 = {l0!r}"]
    for k, length, m, f, c in zip(
        names, links, masses, inertia_factors, com_fractions, strict=True
    ):
        m, f, c = float(m), float(f), float(c)
        params += [f"l{k} = {length!r}", f"r{k} = {c * length!r}", f"m{k} = {m!r}",
                   f"I{k} = {f * m * length**2 / 12!r}"]  # fmt: skip

    def link(k: str, actuated: bool) -> str:
        return (f'{{ name = "{k}", length = "l{k}", com = "r{k}", mass = "m{k}", inertia = "I{k}"'
                + (", actuated = true }" if actuated else " }"))  # fmt: skip

    nl = "\n"
    return f"""name = "drawn-five-bar"
gravity_m_s2 = [{float(gravity[0])!r}, {float(gravity[1])!r}]
[parameters]
{nl.join(params)}
[[chains]]
name = "left"
links = [{link("11", True)}, {link("12", False)}]
[[chains]]
name = "right"
base_m = ["l0", 0.0]
links = [{link("21", True)}, {link("22", False)}]
[[closures]]
points = ["left", "right"]
branch = "left"
[end_effector]
point = "left"
[assembly]
ik_seed_rad = [{seed[0]!r}, {seed[1]!r}]
"""


@pytest.mark.slow
# Derandomized: CI draws the same mechanisms every run (a new failure is found by running
# with derandomize=False and kept below as an @example).
@settings(
    max_examples=8,
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
@given(
    scale=st.floats(0.1, 2.0),
    # l0, l11, l12, l21, l22 (m), before the scale
    shape=st.tuples(
        *(
            st.floats(lo, hi)
            for lo, hi in ((0.05, 0.4), (0.05, 0.4), (0.1, 0.6), (0.05, 0.4), (0.1, 0.6))
        )
    ),
    masses=st.lists(st.floats(0.05, 5.0), min_size=4, max_size=4),
    inertia_factors=st.lists(st.floats(0.2, 2.0), min_size=4, max_size=4),
    com_fractions=st.lists(st.floats(0.1, 0.9), min_size=4, max_size=4),
    gravity_angle=st.floats(0, 2 * math.pi),
    g=st.sampled_from([0.0, 9.81]),
)
# Found in CI: its example configuration moves into a type-2 singularity within 6 ms (the
# energy check then starts from the most regular of the random states).
@example(scale=1.3400628112853366,
         shape=(1 / 3, 0.3479388918899236, 0.18022260934792594, 0.2800069554166622,
                0.2788581572512669),
         masses=[1.407491298960206, 0.5893195544700918, 0.6657106383089073, 0.7828519893656785],
         inertia_factors=[1.9831821520036284, 1.0, 1.0, 1.0], com_fractions=[0.5] * 4,
         gravity_angle=0.0, g=0.0)  # fmt: skip
def test_every_drawn_valid_five_bar_passes_every_check(
    tmp_path, scale, shape, masses, inertia_factors, com_fractions, gravity_angle, g
):
    lengths = [scale * v for v in shape]
    seed = _elbows_out(*lengths)
    assume(seed is not None)
    gravity = (g * math.cos(gravity_angle), g * math.sin(gravity_angle))
    text = five_bar_text(lengths, masses, inertia_factors, com_fractions, gravity, seed)
    judged = {v.name: v for v in _judge(run_all(_load(tmp_path, text)))}
    # Each ran: the seed is regular, so the energy check has a start and ik a branch.
    for name in ("mass_matrix", "energy", "loop_closure", "ik_fk", "mujoco_soft", "mujoco_exact"):
        assert judged[name].passed is True, judged[name]


def test_a_mechanism_whose_loop_closes_nowhere_is_not_called_a_pass(tmp_path, capsys):
    # A four-bar whose coupler and rocker (0.1 m each) cannot span the smallest gap between
    # the crank's tip and the rocker's pivot (0.3 m): no state exists, so no check can run.
    from fivebar_smc.derivation.description_files import description_text

    text = description_text("four-bar")[0].replace('"four-bar"', '"no-close"')
    text = text.replace("l_BC = 0.35", "l_BC = 0.1").replace("l_DC = 0.3", "l_DC = 0.1")
    path = tmp_path / "no-close.toml"
    path.write_text(text)
    code = main(["derive", "--mechanism", str(path), "--out", str(tmp_path), "--quiet"])
    out, _ = capsys.readouterr()
    assert code == 1
    assert "no check could run" in out and "all checks pass" not in out
    report = (tmp_path / "mechanisms" / "no-close.md").read_text()
    assert "the loop closes nowhere" in report
    assert "Assertion" not in report and "np.float64" not in report and "MuJoCo  `" not in report
    code = main(["derive", "--mechanism", str(path), "--out", str(tmp_path), "--quiet", "--json"])
    result = json.loads(capsys.readouterr()[0])
    assert code == 1 and result["failed_checks"] == [] and "mass_matrix" in result["not_run_checks"]
    # A run on it says why: the loop cannot close, not a singularity.
    code = main(["simulate", "--mechanism", str(path), "--controller", "smc", "--duration", "0.5"])
    err = capsys.readouterr()[1]
    assert code == 2 and "the loop cannot close there" in err and "singularity" not in err
