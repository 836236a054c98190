"""The five-bar is one mechanism among many (issue 25, item 1): no stage asks which mechanism
it has. Its closed-form implementation is chosen in one place,
``toolbox/dynamics/mechanism.py`` (``IMPLEMENTATIONS``); every other module asks the
``Mechanism`` (its functions, parameters, model, start, MuJoCo model, report).
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("derivation", "analysis", "toolbox")
#: Where the five-bar's implementation is chosen, the one module that may test for it.
THE_ONE_PLACE = "toolbox/dynamics/mechanism.py"
#: A test of which mechanism a stage has: the old flags, the implementation's names, a
#: comparison of a mechanism's name with the five-bar's.
KIND_TEST = re.compile(
    r"\bis_five_bar\b|\brequire_five_bar\b|\bFIVE_BAR_CLOSED_FORM\b|five_bar_closed_form"
    r"|mechanism\s*[!=]=\s*[\"']five-bar[\"']"
    r"|mechanism\s+(not\s+)?in\s*\([^)]*[\"']five-bar[\"']"
)


def _sites() -> dict[str, list[str]]:
    out: dict[str, list[str]] = {}
    for pkg in PACKAGES:
        for path in sorted((ROOT / pkg).rglob("*.py")):
            rel = path.relative_to(ROOT).as_posix()
            for k, line in enumerate(path.read_text().splitlines(), 1):
                if KIND_TEST.search(line):
                    out.setdefault(rel, []).append(f"{rel}:{k}: {line.strip()}")
    return out


def test_no_stage_tests_which_mechanism_it_has():
    sites = _sites()
    stray = [line for rel, lines in sites.items()
             if rel != THE_ONE_PLACE for line in lines]  # fmt: skip
    assert not stray, "a branch on the mechanism's kind outside the one place:\n" + "\n".join(stray)


def test_the_one_place_chooses_the_implementation():
    assert THE_ONE_PLACE in _sites()
    from fivebar_smc.toolbox.dynamics.mechanism import (
        FIVE_BAR_CLOSED_FORM,
        GENERATED,
        IMPLEMENTATIONS,
        load_mechanism,
    )

    assert IMPLEMENTATIONS == {"built-in five-bar": FIVE_BAR_CLOSED_FORM}
    assert load_mechanism("five-bar").implementation is FIVE_BAR_CLOSED_FORM
    for name in ("two-link-arm", "three-link-arm", "four-bar"):
        assert load_mechanism(name).implementation is GENERATED


@pytest.mark.parametrize(
    "line",
    ['if sc.is_five_bar:', 'require_five_bar(sc, "x")', 'if mechanism == "five-bar":',
     "if sc.mechanism != 'five-bar':", 'if args.mechanism not in (None, "five-bar"):'],
)  # fmt: skip
def test_the_grep_sees_each_form_of_kind_test(line):
    assert KIND_TEST.search(line)


def test_the_five_bars_helpers_are_its_run_setup():
    import numpy as np

    from fivebar_smc.toolbox.sim.plant import five_bar_control_model, five_bar_plant
    from fivebar_smc.toolbox.sim.run_setup import run_setup
    from fivebar_smc.toolbox.sim.scenario import BUILTIN

    sc = BUILTIN["paper"].with_parameters(m11=0.9, r21=0.05)
    setup = run_setup(sc)
    plant, model = five_bar_plant(sc, setup.functions), five_bar_control_model(sc, setup.functions)
    np.testing.assert_array_equal(plant.values, setup.plant().values)
    np.testing.assert_array_equal(model.values, setup.model().values)
    assert plant.structural == setup.plant().structural == (0, 1, 2, 3, 4)  # the lengths
    # r_hat = 0.9 r on the five-bar's centres of mass, the rest exact
    np.testing.assert_array_equal(model.values[5:9], 0.9 * setup.p_true[5:9])
    assert sc.plant.m11 == 0.9 and sc.plant.r21 == 0.05


@pytest.mark.parametrize(
    ("name", "overrides", "match"),
    [
        (
            "five-bar",
            {"r12": 0.5},
            r"links\[1\]\.com: 'r12' = 0\.5 at these parameters: the centre",
        ),
        ("five-bar", {"Iz21": -1e-3}, r"links\[0\]\.inertia: 'Iz21' = -0\.001 at these parameters"),
        ("two-link-arm", {"l2": 0.0}, r"links\[1\]\.length: 'l2' = 0 at these parameters"),
        ("two-link-arm", {"m1": -1.0}, r"links\[0\]\.mass: 'm1' = -1 at these parameters"),
    ],
)
def test_a_mechanisms_values_are_checked_link_by_link(name, overrides, match):
    from fivebar_smc.toolbox.dynamics.mechanism import load_mechanism
    from fivebar_smc.toolbox.errors import InputError

    mechanism = load_mechanism(name)
    with pytest.raises(InputError, match=match):
        mechanism.values(overrides)
    for _ in range(2):  # a refusal is not kept
        with pytest.raises(InputError):
            mechanism.values(overrides)
    good = mechanism.values()
    good[0] = -99.0  # a copy: the kept vector does not change through it
    assert mechanism.values()[0] == mechanism.defaults[0]
