"""The site's autodoc hooks: constants' doc comments, module docstrings where referred to."""

from __future__ import annotations

import pytest

pytest.importorskip(
    "sphinx", reason='the site\'s tests need the docs extra: pip install -e ".[docs]"'
)

from site_extensions import load

import fivebar_smc.toolbox as toolbox

constants = load("public_constants")
notes = load("module_notes")


def test_a_constant_gets_the_comment_of_the_module_that_defines_it():
    assert "paper" in toolbox.BUILTIN  # loads its module, as autodoc's import does
    assert constants.comment("fivebar_smc.toolbox.BUILTIN")[0].startswith("The built-in scenarios")
    assert constants.comment("fivebar_smc.toolbox.NO_SUCH_NAME") == []


def test_a_long_mapping_is_shown_by_its_keys_and_a_short_value_whole():
    assert constants.value_lines((0.05,)) == ["", "Value: ``(0.05,)``"]
    [_, keys] = constants.value_lines(toolbox.BUILTIN)
    assert keys == "A dict with the keys ``'paper'``, ``'nominal'``, ``'smooth-friction'``."
    assert constants.value_lines(list(range(100))) == []


def test_the_module_docstring_follows_an_object_that_refers_to_it():
    lines = notes.module_lines("fivebar_smc.toolbox.Trajectory", toolbox.Trajectory)
    assert "The module docstring, from fivebar_smc.toolbox.sim.desired_path" in lines[1]
    assert any("Gerono lemniscate" in line for line in lines)
    # Not for one that does not refer to it, nor for a name outside the public namespaces.
    assert "module docstring" not in (toolbox.run_experiment.__doc__ or "")
    assert notes.module_lines("fivebar_smc.toolbox.run_experiment", toolbox.run_experiment) == []
    assert (
        notes.module_lines("fivebar_smc.toolbox.sim.desired_path.Trajectory", toolbox.Trajectory)
        == []
    )


xrefs = load("public_xrefs")


def test_a_reference_by_module_path_links_to_the_public_name():
    assert (
        xrefs.public_target("fivebar_smc.toolbox.sim.experiment.rerun")
        == "fivebar_smc.toolbox.rerun"
    )
    assert (
        xrefs.public_target("fivebar_smc.toolbox.errors.InputError")
        == "fivebar_smc.toolbox.InputError"
    )
    assert (xrefs.public_target("fivebar_smc.toolbox.sim.result.SimulationResult.to_npz")
            == "fivebar_smc.toolbox.SimulationResult.to_npz")  # fmt: skip
    assert (
        xrefs.public_target("fivebar_smc.analysis.summary.summarize")
        == "fivebar_smc.analysis.summarize"
    )


def test_modules_private_names_and_other_packages_have_no_public_target():
    assert xrefs.public_target("fivebar_smc.toolbox.sim.desired_path") is None  # a module
    assert xrefs.public_target("fivebar_smc.toolbox.sim.run_setup.default_joint_path") is None
    assert xrefs.public_target("numpy.ndarray") is None
    assert xrefs.public_target("fivebar_smc.toolbox.sim.no_such_module.thing") is None
