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
#: Left to the branch that makes ``export --controller`` and the sampled-data hardware loop
#: run on any mechanism (issue 25, item 2), which removes them; nothing may be added here.
PENDING = {
    "toolbox/sim/experiment.py": 2,  # require_five_bar, used by export --controller only
    "toolbox/interop/c_controller.py": 2,  # export --controller
    "toolbox/app/cli/derivation.py": 1,  # export --mechanism with --controller
    "toolbox/sim/scenario.py": 1,  # the hardware tables on another mechanism
}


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
             if rel != THE_ONE_PLACE and rel not in PENDING for line in lines]  # fmt: skip
    assert not stray, "a branch on the mechanism's kind outside the one place:\n" + "\n".join(stray)
    grown = {rel: len(sites.get(rel, [])) for rel in PENDING
             if len(sites.get(rel, [])) > PENDING[rel]}  # fmt: skip
    assert not grown, f"more kind tests than were left to the other branch: {grown}"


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
