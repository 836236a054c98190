"""Mechanism descriptions: every built-in parses, and a bad key is refused by name."""

import re

import pytest
import sympy as sp

from fivebar_smc.derivation.description import parse_description
from fivebar_smc.derivation.description_files import (
    DescriptionError,
    builtin_mechanisms,
    description_text,
)
from fivebar_smc.derivation.models import five_bar

FOUR_BAR = description_text("four-bar")[0]


def test_the_built_ins_are_the_issue_s_four():
    assert builtin_mechanisms() == ("five-bar", "four-bar", "three-link-arm", "two-link-arm")


def test_the_five_bar_description_gives_the_paper_s_linkage():
    described = parse_description(*description_text("five-bar")).linkage.derive()
    reference = five_bar().derive()
    same = dict(zip(reference.parameters, described.parameters, strict=True))
    for name in ("M_a", "C_a"):
        difference = getattr(reference, name).xreplace(same) - getattr(described, name)
        assert difference.applyfunc(sp.expand) == sp.zeros(2, 2), name
    assert described.G_a == sp.zeros(2, 1)  # the horizontal plane


def test_defaults_may_be_arithmetic_of_earlier_parameters():
    d = parse_description(*description_text("two-link-arm"))
    assert d.defaults["Iz2"] == pytest.approx(0.8 * 0.25**2 / 12, rel=1e-15)
    assert d.defaults["r1"] == 0.15
    assert d.geometry == ("l1", "l2") and d.com == ("r1", "r2")
    assert d.roles["g"] == {"gravity"}


def _edited(old: str, new: str) -> str:
    assert old in FOUR_BAR, old
    return FOUR_BAR.replace(old, new, 1)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('name = "four-bar"', 'name = "four-bar"\ncolour = "red"', r"colour: unknown key"),
        (
            'mass = "m_BC"',
            'mass = "m_XY"',
            r"chains\[0\]\.links\[1\]\.mass: 'm_XY': names m_XY, which is not a parameter",
        ),
        ('mass = "m_BC"', "mass = -1.0", r"chains\[0\]\.links\[1\]\.mass: .* must be > 0"),
        (
            'com = "r_DC"',
            'com = "2 * l_DC"',
            r"chains\[1\]\.links\[0\]\.com: .* must lie on the link",
        ),
        (
            'name = "crank"',
            'name = "crank"\nangles = "sideways"',
            r"chains\[0\]\.angles: 'sideways': allowed 'absolute', 'relative'",
        ),
        (
            'branch = "left"',
            'branch = "up"',
            r"closures\[0\]\.branch: 'up': allowed 'left', 'right'",
        ),
        (
            'points = ["crank", "rocker"]',
            'points = ["crank", "nowhere"]',
            r"closures: .*unknown point 'nowhere'",
        ),
        ('point = "crank"', 'point = "nowhere"', r"end_effector\.point: 'nowhere'"),
        ("d = 0.4", "d = inf", r"parameters\.d: inf: needs a finite number"),
        (
            "d = 0.4",
            "d = 10000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000",
            r"parameters\.d: 100000000000\.\.\. \(too large\): needs a finite",
        ),
        (
            'mass = "m_BC"',
            "mass = 10000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000",
            r"links\[1\]\.mass: 100000000000\.\.\. \(too large\): needs a finite",
        ),
        ('I_AB = "m_AB * l_AB**2 / 12"', 'I_AB = "m_AB * l_XX"', r"parameters\.I_AB: .*names l_XX"),
        ("[[closures]]", "[[closures]]\nwhat = 1", r"closures\[0\]\.what: unknown key"),
        (
            "actuated = true",
            "actuated = 1",
            r"chains\[0\]\.links\[0\]\.actuated: 1: needs true or false",
        ),
        (
            "actuated = true",
            "actuated = false",
            r"chains: .*passive coordinates must equal the closure",
        ),
    ],
)
def test_a_bad_key_is_refused_naming_it(old, new, message):
    text = _edited(old, new)
    with pytest.raises(DescriptionError, match=message):
        parse_description(text, "four-bar.toml")


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ('inertia = "I_BC"', 'inertia = "1/(m_BC - 0.5)"',
         r"links\[1\]\.inertia: '1/\(m_BC - 0.5\)' divides by zero at the defaults"),
        ('mass = "m_BC"', 'mass = "sqrt(d - 1)"',
         r"links\[1\]\.mass: 'sqrt\(d - 1\)' is not a real number at the defaults"),
        ('mass = "m_BC"', 'mass = "m_BC * exp(800 * d / 0.4)"',
         r"links\[1\]\.mass: .* overflows the floating-point range at the defaults"),
        ('base_m = ["d", 0.0]', 'base_m = ["1/(d - 0.4)", 0.0]',
         r"chains\[1\]\.base_m\[0\]: '1/\(d - 0.4\)' divides by zero at the defaults"),
        ('summary = "Crank', 'gravity_m_s2 = [0.0, "(d - 0.4) * log(d - 0.4)"]\nsummary = "Crank',
         r"gravity_m_s2\[1\]: .* is undefined \(such as 0/0 or 0 \* infinity\) at the defaults"),
        ('r_AB = "l_AB / 2"', 'r_AB = "l_AB / (d - 0.4)"',
         r"parameters\.r_AB: 'l_AB / \(d - 0.4\)' divides by zero \(sympy: zoo\)"),
    ],
    ids=["inertia-by-zero", "mass-complex", "mass-overflow", "base-by-zero", "gravity-0/0",
         "default-by-zero"],
)  # fmt: skip
def test_a_value_no_run_could_take_at_the_defaults_is_refused_in_words(old, new, message):
    # Each was an internal error (float of sympy's zoo or of a complex) or an accepted inf.
    with pytest.raises(DescriptionError, match=message):
        parse_description(_edited(old, new), "four-bar.toml")


def test_errors_name_the_source_and_unreadable_files(tmp_path):
    with pytest.raises(DescriptionError, match=r"^mine\.toml: not valid TOML"):
        parse_description("name = ", "mine.toml")
    with pytest.raises(DescriptionError, match=re.escape("mechanism 'six-bar': allowed five-bar")):
        description_text("six-bar")
    with pytest.raises(DescriptionError, match="cannot be read"):
        description_text(str(tmp_path / "absent.toml"))


def test_newton_needs_its_seed():
    text = FOUR_BAR + '\n[assembly]\nsolver = "newton"\n'
    with pytest.raises(DescriptionError, match=r"assembly\.passive_seed_rad: missing"):
        parse_description(text)


def test_a_description_of_more_links_than_the_derivation_can_take_is_refused_at_once():
    # The trial's case: a 40-link arm ran sympy for over 300 s, at 1.2 GB and rising.
    from fivebar_smc.derivation.description import MAX_LINKS, description_from_table

    link = {"length": 0.1, "com": 0.05, "mass": 0.1, "inertia": 0.001, "actuated": True}
    table = {"name": "long", "chains": [
        {"name": "a", "links": [{**link, "name": f"a{k}"} for k in range(8)]},
        {"name": "b", "links": [{**link, "name": f"b{k}"} for k in range(MAX_LINKS - 7)]},
    ]}  # fmt: skip
    with pytest.raises(
        DescriptionError, match=rf"chains: {MAX_LINKS + 1} links: at most {MAX_LINKS}"
    ):
        description_from_table(table)
