"""Where a run stops being valid: found by the compiled loop as it runs
(CompiledRollout.checked) and by NumPy (first_invalid_sample), the same sample either way."""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np
import pytest

from fivebar_smc.toolbox import run_experiment
from fivebar_smc.toolbox.codegen.rollout import (
    Validity,
    VMRollout,
    compile_rollout,
    first_invalid_sample,
    sample_times,
)
from fivebar_smc.toolbox.sim.closed_loop import fixed_step_rollout
from fivebar_smc.toolbox.sim.integration import Integration
from fivebar_smc.toolbox.sim.scenario import BUILTIN

pytestmark = pytest.mark.filterwarnings("ignore::fivebar_smc.toolbox.errors.TheoryWarning")

STEPS = 24


def _toy(every: int):
    """A step whose state, one checked output and the margin go bad where the input says:
    x_next = x + r0 (NaN or inf in r0 poisons the state), y = (p0 x0, r1, p1 - x1,
    sqrt(p0 p1) x0): row 1 is checked, row 2 is the margin, rows 0 and 3 are not checked."""
    x, t, p, r = ca.SX.sym("x", 2), ca.SX.sym("t"), ca.SX.sym("p", 2), ca.SX.sym("r", 2)
    y = ca.vertcat(p[0] * x[0], r[1], p[1] - x[1], ca.sqrt(p[0] * p[1]) * x[0])
    step = ca.Function("toy_step", [x, t, p, r], [x + r[0] * ca.DM([1.0, 0.5]), y],
                       ["x", "t", "p", "r"], ["x_next", "y"])  # fmt: skip
    final = ca.Function("final_outputs", [t, x, p, r], [y], ["t", "x", "p", "r"], ["y"])
    times = sample_times(STEPS, 0.1)
    compiled = compile_rollout(step, final, times, every)
    if compiled is None:
        pytest.skip("no C compiler")
    return compiled, VMRollout(fixed_step_rollout(step, final, times), every)


@pytest.mark.parametrize("every", [1, 3, 4])
def test_the_loop_finds_the_first_invalid_sample_where_numpy_does(every):
    compiled, vm = _toy(every)
    rng = np.random.default_rng(every)
    bad = (np.nan, np.inf, -np.inf)
    seen = set()
    for trial in range(60):
        ref = np.vstack([rng.uniform(0, 0.1, STEPS), rng.normal(0, 1, STEPS)])
        ref_end = np.array([0.0, float(rng.normal())])
        for _ in range(int(rng.integers(0, 3))):  # poison a state or a checked output
            ref[int(rng.integers(0, 2)), int(rng.integers(0, STEPS))] = rng.choice(bad)
        if rng.random() < 0.3:
            ref_end[1] = rng.choice(bad)  # the last sample's checked output
        p = np.array([1.5, float(rng.uniform(0.5, 2.5))])  # the margin falls as x1 grows
        x0 = np.array([0.1, float(rng.uniform(0, 0.6))])
        validity = Validity((1,), 2 if trial % 4 else None, float(rng.uniform(0.2, 1.0)))
        xs, ys, first = compiled.checked(x0, p, ref, ref_end, validity=validity)
        vx, vy, vfirst = vm.checked(x0, p, ref, ref_end, validity=validity)
        assert np.array_equal(xs, vx, equal_nan=True) and np.array_equal(ys, vy, equal_nan=True)
        assert first == vfirst == validity.first_invalid(xs, ys)
        # The rule itself, sample by sample.
        ok = [np.all(np.isfinite(xs[:, j])) and np.isfinite(ys[1, j])
              and (validity.margin_row is None or ys[2, j] >= validity.tolerance)
              for j in range(xs.shape[1])]  # fmt: skip
        assert first == (None if all(ok) else ok.index(False))
        assert np.array_equal(compiled(x0, p, ref, ref_end)[1], ys, equal_nan=True)
        # Keeping the first state alone: the same rows and the same verdict.
        for rollout in (compiled, vm):
            x1, y1, f1 = rollout.checked(x0, p, ref, ref_end, validity=validity, states=1)
            assert x1.shape == (1, xs.shape[1]) and f1 == first
            assert np.array_equal(x1, xs[:1], equal_nan=True)
            assert np.array_equal(y1, ys, equal_nan=True)
        seen.add("none" if first is None else "last" if first == xs.shape[1] - 1 else "some")
    assert seen == {"none", "some", "last"}  # every kind of case was drawn


def test_first_invalid_sample_sees_what_a_sum_would_hide():
    states = np.zeros((5, 2))
    big = np.full((5, 1), 1e308)  # the sum overflows, every sample is finite
    assert first_invalid_sample(states, [big], np.ones(5), 0.5) is None
    big[3] = np.nan
    assert first_invalid_sample(states, [big], np.ones(5), 0.5) == 3
    assert first_invalid_sample(states, [], np.array([1, 1, np.nan, 1, 1.0]), 0.5) == 2
    assert first_invalid_sample(states, [], None, 0.5) is None


def test_a_diverging_run_stops_at_the_same_sample_compiled_and_in_the_virtual_machine(functions):
    sc = replace(BUILTIN["paper"], duration_s=3.0)
    runs = [run_experiment("ifotsmc", sc, surface="printed", functions=functions,
                           on_divergence="return", integration=Integration(backend=backend))
            for backend in ("compiled", "vm")]  # fmt: skip
    a, b = runs
    assert a.diverged and a.diverged_at_s == b.diverged_at_s
    assert a.divergence_reason == b.divergence_reason
    assert np.array_equal(a.theta, b.theta) and len(a.t) == len(b.t)


def test_rows_outside_the_outputs_and_bad_state_counts_are_refused():
    from fivebar_smc.toolbox.errors import InputError

    compiled, vm = _toy(1)
    args = (np.zeros(2), np.ones(2), np.zeros((2, STEPS)), np.zeros(2))
    for rollout in (compiled, vm):
        for bad in (Validity((4,), 2, 0.5), Validity((1,), -1, 0.5), Validity((0,), 9, 0.5)):
            with pytest.raises(InputError, match=r"validity: output row -?\d+; allowed 0 to 3"):
                rollout.checked(*args, validity=bad)
        for states in (-1, 3, 1.5):
            with pytest.raises(InputError, match=r"states=.*: allowed a whole number from 0 to 2"):
                rollout.checked(*args, validity=Validity((1,), 2, 0.5), states=states)


def test_finite_values_whose_sum_overflows_are_valid_in_the_loop():
    compiled, vm = _toy(1)
    x0 = np.array([1.5e308, 0.1])  # finite, and so is every checked output
    ref = np.vstack([np.zeros(STEPS), np.full(STEPS, 1.5e308)])
    ref_end = np.array([0.0, 1.5e308])
    validity = Validity((1,), 2, 0.5)
    for rollout in (compiled, vm):
        xs, ys, first = rollout.checked(x0, np.array([1.5, 2.0]), ref, ref_end, validity=validity)
        assert first is None and np.all(np.isfinite(xs)) and np.all(np.isfinite(ys[1]))
    ref[1, 5] = np.inf  # then one infinity among them is found where it is
    assert compiled.checked(x0, np.array([1.5, 2.0]), ref, ref_end, validity=validity)[2] == 5
