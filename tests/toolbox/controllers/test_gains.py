"""Gains as runtime parameters: the same loop as with constant gains, bit for bit (DESIGN §14)."""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest

from fivebar_smc.toolbox.controllers import CONTROLLERS, make_controller
from fivebar_smc.toolbox.controllers.gains import (
    SEARCH_SPACES,
    GainRange,
    gain_values,
    symbolic_gains,
    with_gains,
)
from fivebar_smc.toolbox.errors import InputError, TheoryWarning
from fivebar_smc.toolbox.sim.backend import build_rollout
from fivebar_smc.toolbox.sim.experiment import batch_inputs, run_experiment, scenario_loop
from fivebar_smc.toolbox.sim.integration import Integration
from fivebar_smc.toolbox.sim.scenario import load_scenario

SHORT = replace(load_scenario("paper"), duration_s=0.4)


def test_every_built_in_controller_declares_a_space_of_its_own_gains():
    assert set(SEARCH_SPACES) == set(CONTROLLERS)
    for name, space in SEARCH_SPACES.items():
        c = make_controller(name)
        names = tuple(g.field for g in space)
        assert len(set(names)) == len(names)
        values = gain_values(c, names)  # every field is a numeric gain of the class
        assert np.all(np.isfinite(values))
        for g in space:  # both bounds are values the parameter class accepts
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", TheoryWarning)
                with_gains(c, {g.field: g.low})
                with_gains(c, {g.field: g.high})


@pytest.mark.parametrize("name", sorted(SEARCH_SPACES))
def test_a_loop_with_runtime_gains_is_the_constant_loop_to_rounding(name, functions):
    """Built once with symbols, fed random in-bounds gains, the VM rollout gives what the loop
    built with those gains as constants gives: the same graph and operations, except that a
    division by a constant gain becomes a multiplication by its reciprocal in the constant
    loop (:mod:`~fivebar_smc.toolbox.codegen.reciprocals`) and stays a division with a runtime
    gain, one rounding apart per step (measured over 0.4 s: 1e-14 relative)."""
    rng = np.random.default_rng(sum(map(ord, name)))
    base = make_controller(name)
    space = SEARCH_SPACES[name]
    names = tuple(g.field for g in space)
    loop = scenario_loop(base, SHORT, functions, (), names)
    vm = Integration(dt=SHORT.dt_s, backend="vm")
    roll = build_rollout(loop, SHORT.steps, integration=vm)
    inputs = loop.inputs(SHORT.steps, SHORT.dt_s)
    x0s, ps = batch_inputs(base, [SHORT], functions, loop)
    g = np.array([float(gr.from_search(rng.uniform(gr.to_search(gr.low), gr.to_search(gr.high))))
                  for gr in space])  # fmt: skip
    p = ps[:, 0].copy()
    p[loop.gain_slice] = g
    xs, _ = roll(x0s[:, 0], p, *inputs.args)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        tuned = with_gains(base, dict(zip(names, g, strict=True)))
    ref = run_experiment(tuned, SHORT, integration=vm, on_divergence="return")
    k = len(ref.t)
    assert k > 1
    np.testing.assert_allclose(xs[:2, :k].T, ref.theta, rtol=1e-11, atol=1e-14)
    np.testing.assert_allclose(xs[2:4, :k].T, ref.dtheta, rtol=1e-11, atol=1e-13)


def test_the_default_p_carries_the_built_gains(functions):
    c = make_controller("ctc", Kp=(400.0, 400.0))
    loop = scenario_loop(c, SHORT, functions, (), ("Kp", "Kd"))
    assert loop.tuned == ("Kp", "Kd")
    np.testing.assert_array_equal(loop.parameter_values[loop.gain_slice], [400.0, 60.0])


def test_a_symbolic_copy_leaves_the_controller_as_it_was():
    c = make_controller("smc")
    copy, symbols = symbolic_gains(c, ("K_V", "alpha"))
    assert symbols.numel() == 2
    assert c.params.K_V == (20.0, 20.0) and c.params.alpha == 10.0
    assert copy.params.K_V[0] is not None and str(copy.params.alpha) == "gains_1"


@pytest.mark.parametrize(
    "names, message",
    [
        (("K_X",), "'K_X' is not a numeric gain"),
        (("rbf",), "'rbf' is not a numeric gain"),
    ],
)
def test_a_name_that_is_not_a_gain_is_refused(names, message):
    with pytest.raises(InputError, match=message):
        gain_values(make_controller("smc"), names)


def test_per_joint_gains_that_differ_cannot_be_tuned_as_one():
    with pytest.raises(InputError, match="per-joint values differ"):
        gain_values(make_controller("smc", K_V=(20.0, 30.0)), ("K_V",))


@pytest.mark.parametrize(
    "args, message",
    [
        (("k", 2.0, 1.0), "need finite low < high"),
        (("k", 0.0, 1.0), "a log scale needs low > 0"),
        (("k", 1.0, float("inf")), "need finite low < high"),
        (("k", 1.0, 2.0, "cubic"), "allowed 'log', 'linear'"),
    ],
)
def test_bad_bounds_are_refused_naming_the_gain(args, message):
    with pytest.raises(InputError, match=message):
        GainRange(*args)


def test_with_gains_checks_the_values_as_the_parameter_class_does():
    with pytest.raises(InputError, match="Kp"):
        with_gains(make_controller("ctc"), {"Kp": -1.0})
    assert with_gains(make_controller("ctc"), {"Kp": 4.0}).params.Kp == (4.0, 4.0)
