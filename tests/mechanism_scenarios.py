"""Scenarios on one mechanism of each kind, for the tests that run a stage on any mechanism
(DESIGN §15): the paper's five-bar stood upright (a described closed chain with gravity,
2 joints), the built-in 3R arm (serial, gravity, 3 joints) and the four-bar (closed, 1 joint),
each with a path it can follow.

Importable as ``mechanism_scenarios``: pytest puts the folder of ``tests/conftest.py`` on the
path.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

from fivebar_smc.derivation.description_files import description_text
from fivebar_smc.toolbox.sim.scenario import Scenario, scenario_from_toml

#: Scenario text per mechanism (a file ``upright.toml`` beside it holds the upright five-bar).
SCENARIOS = {
    "upright-five-bar": """
        base = "nominal"
        mechanism = "upright.toml"
    """,
    "three-link-arm": """
        base = "nominal"
        mechanism = "three-link-arm"
        [circle]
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

#: Actuated joints of each.
JOINTS = {"upright-five-bar": 2, "three-link-arm": 3, "four-bar": 1}


def described_scenario(folder: Path, name: str, duration: float, tables: str = "") -> Scenario:
    """The scenario ``name`` of :data:`SCENARIOS` over ``duration`` (s), written into
    ``folder`` as ``NAME.toml`` (with the upright five-bar's description) and read back;
    ``tables`` is TOML put after it (e.g. an ``[actuator]`` table)."""
    (folder / "upright.toml").write_text(description_text("five-bar")[0].replace(
        'name = "five-bar"', 'name = "upright"\ngravity_m_s2 = [0.0, -9.81]'))  # fmt: skip
    path = folder / f"{name}.toml"
    path.write_text(f"duration_s = {duration}\n" + textwrap.dedent(SCENARIOS[name]) + tables)
    return scenario_from_toml(path)
