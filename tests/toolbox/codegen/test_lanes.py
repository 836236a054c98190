"""SIMD lanes for batches (toolbox/sim/lanes.py): the scalar step's arithmetic, four or eight
runs per instruction, equal to it to rounding (libmvec's transcendental functions)."""

from __future__ import annotations

import numpy as np
import pytest

from fivebar_smc.toolbox import make_controller
from fivebar_smc.toolbox.codegen.lanes import compile_lanes, lane_isa
from fivebar_smc.toolbox.codegen.rollout import sample_times
from fivebar_smc.toolbox.sim.backend import build_rollout
from fivebar_smc.toolbox.sim.closed_loop import rk4_step
from fivebar_smc.toolbox.sim.experiment import batch_inputs, scenario_loop
from fivebar_smc.toolbox.sim.hardware import Actuator, Sampling, Sensors
from fivebar_smc.toolbox.sim.integration import Integration
from fivebar_smc.toolbox.sim.scenario import BUILTIN
from fivebar_smc.toolbox.studies.sweep import SWEEP_SIGNALS, _figures, sample_scenarios

pytestmark = [
    pytest.mark.skipif(lane_isa() is None, reason="needs AVX2, libmvec and a C compiler"),
    pytest.mark.filterwarnings("ignore::fivebar_smc.toolbox.errors.TheoryWarning"),
]


def _pair(controller: str, sc, functions, samples: int, seed: int = 0):
    """The scalar compiled rollout and the lanes of one loop, with the runs of ``samples`` plants."""
    ctrl = make_controller(controller)
    loop = scenario_loop(ctrl, sc, functions, SWEEP_SIGNALS)
    steps = sc.loop_steps
    integration = Integration(dt=sc.dt_s)
    scalar = build_rollout(loop, steps, integration=integration, names=SWEEP_SIGNALS)
    if sc.hardware.ideal:
        step, final = (
            rk4_step(loop, sc.dt_s, SWEEP_SIGNALS),
            loop.stacked_outputs(SWEEP_SIGNALS, "final_outputs"),
        )
        times, every = sample_times(steps, sc.dt_s), 1
    else:  # a plant step a call where a period has several (every substeps-th a sample)
        fixed = loop.fixed_step(sc.dt_s)
        step, final, times, every = fixed.step, fixed.final, fixed.step_times(steps), fixed.substeps
    lanes = compile_lanes(step, final, times, every)
    scenarios = sample_scenarios(sc, samples, seed)[0]
    x0s, ps = batch_inputs(ctrl, scenarios, functions, loop)
    inputs = loop.inputs(steps, sc.dt_s)
    runs = [(x0s[:, k], ps[:, k], *inputs.args) for k in range(samples)]
    return loop, scalar, lanes, runs, inputs


@pytest.mark.parametrize(
    ("controller", "name", "hardware"),
    [("ifotsmc", "paper", {}), ("smc", "smooth-friction", {}), ("ctc", "nominal", {}),
     ("sta", "paper", {"sampling": Sampling(control_rate_hz=500, delay_samples=1),
                       "sensors": Sensors(encoder_counts_per_rev=2**14, estimator="levant"),
                       "actuator": Actuator(torque_limit_Nm=(3.0,), lag_s=0.002)})],
    ids=["ifotsmc-paper", "smc-tanh", "ctc-nominal", "sta-sampled"],
)  # fmt: skip
def test_lanes_equal_the_scalar_step_to_rounding(controller, name, hardware, functions):
    from dataclasses import replace

    sc = replace(BUILTIN[name], duration_s=1.0, **hardware)
    _, scalar, lanes, runs, _ = _pair(controller, sc, functions, 9)  # two full groups and one lane
    for (xa, ya), (xb, yb) in zip(scalar.batch(runs), lanes.batch(runs), strict=True):
        assert xa.shape == xb.shape and ya.shape == yb.shape
        assert np.abs(xa[:4] - xb[:4]).max() <= 1e-12  # theta, dtheta at every sample
        np.testing.assert_allclose(yb, ya, rtol=1e-9, atol=1e-11)


@pytest.mark.slow
def test_a_thousand_plants_over_ten_seconds_stay_within_1e_10_rad(functions):
    # The bound: 10 s of `paper`, 1000 sampled plants, final states only.
    _, scalar, lanes, runs, _ = _pair("ifotsmc", BUILTIN["paper"], functions, 1000)
    # Each run's final state kept as it finishes, copied (a view keeps its whole trajectory
    # alive): the 1000 trajectories held at once take gigabytes.
    a = np.array(scalar.batch(runs, reduce=lambda out: out[0][:, -1].copy()))
    b = np.array([x[:, -1] for x, _ in lanes.batch(runs, final_only=True)])
    assert np.abs(a[:, :4] - b[:, :4]).max() <= 1e-10
    assert np.abs(a[:, :4] - b[:, :4]).max() > 0  # libmvec rounds otherwise: not the scalar code


@pytest.mark.parametrize(
    ("controller", "name", "duration", "samples"),
    [
        ("tsmc", "paper", 6.5, 8),
        ("ifotsmc", "paper", 4.0, 9),
        ("ctc", "nominal", 0.9, 3),
        ("smc", "smooth-friction", 0.012, 3),
    ],
    ids=["diverging", "whole", "segment-not-a-power-of-two", "shorter-than-a-spectrum"],
)  # TSMC leaves the workspace near 5.9 s
def test_figures_reduced_in_the_loop_are_the_per_run_figures(
    controller, name, duration, samples, functions
):
    from dataclasses import replace

    from fivebar_smc.toolbox.studies.sweep import (
        _reduced_figures,
        scenario_windows,
        sweep_reduction,
        sweep_spans,
    )

    sc = replace(BUILTIN[name], duration_s=duration)
    loop, _, lanes, runs, inputs = _pair(controller, sc, functions, samples, seed=3)
    drawn = sample_scenarios(sc, samples, 3)[0]  # each run's own onset, so its own windows
    single = [_figures(x, y, loop, inputs.desired, inputs.times, scenario_windows(d))
              for (x, y), d in zip(lanes.batch(runs), drawn, strict=True)]  # fmt: skip
    reduction = sweep_reduction(loop, lanes.ny, inputs.desired, inputs.times)
    runs = [(*r, sweep_spans(d, inputs.times)) for r, d in zip(runs, drawn, strict=True)]
    reduced = lanes.batch(runs, reduction=reduction,
                          reduce_group=lambda acc, u: _reduced_figures(acc, u, inputs.times))  # fmt: skip
    if controller == "tsmc":
        assert any(s["diverged_at_s"] is not None for s in single)
    if duration == 4.0:  # the loop's own spectra, of a share well inside (0, 1)
        assert reduction.window is not None
        assert all(1e-6 < s["hf_power_fraction"] < 1 for s in single)
    for g, s in zip(reduced, single, strict=True):
        assert list(g) == list(s)
        for k in g:
            if s[k] is None or (isinstance(s[k], float) and np.isnan(s[k])):
                assert g[k] is None or np.isnan(g[k]), k
            else:
                # The spectra: our FFT against NumPy's, a share in [0, 1] to rounding.
                tol = {"abs": 1e-12} if k == "hf_power_fraction" else {"rel": 1e-12}
                assert g[k] == pytest.approx(s[k], **tol), k


def test_a_reduction_with_rows_or_references_that_do_not_fit_is_refused(functions):
    from dataclasses import replace

    from fivebar_smc.toolbox.errors import InputError
    from fivebar_smc.toolbox.studies.sweep import sweep_reduction

    sc = replace(BUILTIN["nominal"], duration_s=0.1)
    loop, _, lanes, runs, inputs = _pair("ctc", sc, functions, 1)
    x0, p, ref, ref_end = runs[0]
    good = sweep_reduction(loop, lanes.ny, inputs.desired, inputs.times)
    for bad, match in ((replace(good, margin_row=lanes.ny), "allowed"),
                       (replace(good, theta_d=good.theta_d[:-1]), "'theta_d' has shape")):  # fmt: skip
        with pytest.raises(InputError, match=match):
            lanes.run_lanes(x0[:, None], p[:, None], ref, ref_end, reduction=bad)


def test_the_narrower_instruction_set_gives_the_same_runs(functions, monkeypatch):
    # The widest ISA this CPU has is taken by default; the other ones must agree too.
    from dataclasses import replace

    from fivebar_smc.toolbox.codegen.lanes import ISAS

    words = set(open("/proc/cpuinfo").read().split())
    isas = [name for name, spec in ISAS.items() if spec["cpu"] <= words]
    if len(isas) < 2:
        pytest.skip("one instruction set only on this CPU")
    sc = replace(BUILTIN["paper"], duration_s=1.0)
    results = {}
    for isa in isas:
        monkeypatch.setenv("FIVEBAR_SMC_LANES", isa)
        _, scalar, lanes, runs, _ = _pair("ifotsmc", sc, functions, 5)
        assert lanes.lanes == ISAS[isa]["lanes"]
        results[isa] = [x for x, _ in lanes.batch(runs)]
    reference = [x for x, _ in scalar.batch(runs)]
    for isa, xs in results.items():
        for a, b in zip(reference, xs, strict=True):
            assert np.abs(a[:4] - b[:4]).max() <= 1e-12, isa


def test_inputs_of_the_wrong_shape_are_refused_before_the_c_reads_them(functions):
    from dataclasses import replace

    from fivebar_smc.toolbox.errors import InputError

    sc = replace(BUILTIN["nominal"], duration_s=0.1)
    _, _, lanes, runs, _ = _pair("ctc", sc, functions, 2)
    x0, p, ref, ref_end = runs[0]
    with pytest.raises(InputError, match=r"'x0' has shape"):
        lanes.run_lanes(np.zeros((3, 1)), p[:, None], ref, ref_end)
    with pytest.raises(InputError, match=r"'p' has shape"):
        lanes.run_lanes(x0[:, None], p[:-1, None], ref, ref_end)
    with pytest.raises(InputError, match=r"'ref_end' has"):
        lanes.run_lanes(x0[:, None], p[:, None], ref, ref_end[:-1])
    with pytest.raises(InputError, match=r"runs; allowed 1 to"):
        lanes.run_lanes(np.zeros((len(x0), 0)), np.zeros((len(p), 0)), ref, ref_end)


def test_every_operation_of_the_lanes_is_the_scalar_one_bit_for_bit_on_special_values():
    # One statement per instruction on whole vectors: each operation's C semantics
    # (comparisons as 1 or 0, fmin/fmax around NaN, sign of 0 and NaN, signed zeros) must
    # be the scalar code's, lane by lane.
    import casadi as ca

    from fivebar_smc.toolbox.codegen.lanes import _C, _OPS

    x = ca.SX.sym("x", 2)
    a, b = x[0], x[1]
    t, p, r = ca.SX.sym("t"), ca.SX.sym("p"), ca.SX.sym("r")
    ops = {"add": a + b, "sub": a - b, "mul": a * b, "div": a / b, "neg": -a,
           "sq": ca.SX.unary(ca.OP_SQ, a), "twice": 2 * a, "inv": 1 / a, "sqrt": ca.sqrt(a),
           "fabs": ca.fabs(a), "sign": ca.sign(a), "not": ca.logic_not(a), "lt": a < b,
           "le": a <= b, "eq": a == b, "ne": a != b, "and": ca.logic_and(a, b),
           "or": ca.logic_or(a, b), "if_else_zero": ca.if_else(a, b, 0), "fmin": ca.fmin(a, b),
           "fmax": ca.fmax(a, b), "floor": ca.floor(a), "ceil": ca.ceil(a),
           "copysign": ca.copysign(a, b)}  # fmt: skip
    minmax = [list(ops).index("fmin"), list(ops).index("fmax")]
    y = ca.vertcat(*ops.values()) + 0 * p + 0 * r
    step = ca.Function("s", [x, t, p, r], [x, y], ["x", "t", "p", "r"], ["x_next", "y"])
    final = ca.Function("final_outputs", [t, x, p, r], [y], ["t", "x", "p", "r"], ["y"])
    used = {_OPS[step.instruction_id(k)] for k in range(step.n_instructions())}
    assert set(_C) - {"ASSIGN"} <= used
    lanes = compile_lanes(step, final, np.array([0.0, 1.0]))
    special = [0.0, -0.0, 1.5, -2.25, 0.5, np.inf, -np.inf, np.nan]
    pairs = np.array([(u, v) for u in special for v in special]).T  # (2, 64)
    for k in range(0, pairs.shape[1], lanes.lanes):
        x0 = pairs[:, k : k + lanes.lanes]
        _, ys = lanes.run_lanes(x0, np.zeros((1, x0.shape[1])), np.zeros((1, 1)), np.zeros((1, 1)))
        with np.errstate(all="ignore"):
            want = np.column_stack([np.array(step(x0[:, j], 0, 0, 0)[1]).ravel()
                                    for j in range(x0.shape[1])])  # fmt: skip
        got = ys[:, :, 0].T
        same = (got == want) | (np.isnan(got) & np.isnan(want))
        # C leaves the sign of fmin(0, -0) and fmax(0, -0) open: either zero is right.
        either = np.zeros_like(same)
        either[minmax] = (got[minmax] == 0) & (want[minmax] == 0)
        same &= (np.signbit(got) == np.signbit(want)) | either
        assert same.all(), [(i, x0[:, j].tolist(), got[i, j], want[i, j])
                            for i, j in zip(*np.nonzero(~same), strict=True)][:5]  # fmt: skip


@pytest.mark.parametrize("c", [0.6, -0.4, 1 / 3, 2 / 3, 2.5, -2.5, 7.3, 33.3])
def test_a_power_to_a_fraction_is_pow_on_special_values_and_within_its_bound(c):
    # The lanes take a^c for a constant c that is no whole number as exp(c ln a) in
    # double-double: its zeros, infinities, NaNs and subnormals must be pow's, its other
    # values within 3 + |c| / 2 ulp, over the whole range.
    # The same power to an exponent that is an input stays libmvec's pow.
    import casadi as ca

    x = ca.SX.sym("x", 1)
    t, p, r = ca.SX.sym("t"), ca.SX.sym("p"), ca.SX.sym("r")
    y = ca.vertcat(x[0] ** c, x[0] ** p) + 0 * r
    step = ca.Function("s", [x, t, p, r], [x, y], ["x", "t", "p", "r"], ["x_next", "y"])
    final = ca.Function("final_outputs", [t, x, p, r], [y], ["t", "x", "p", "r"], ["y"])
    lanes = compile_lanes(step, final, np.array([0.0, 1.0]))
    source = (lanes.library.parent / "lanes.c").read_text()
    assert "lane_pow_fraction(" in source and "vv_pow(" in source
    special = [0.0, -0.0, np.inf, -np.inf, np.nan, 1.0, -1.5, -1e-300, 5e-324, 1e-310]
    a = np.concatenate([special, np.geomspace(1e-300, 1e300, 20001)])
    a = np.concatenate([a, np.repeat(a[-1:], -len(a) % lanes.lanes)])
    got = np.empty((2, len(a)))
    for k in range(0, len(a), lanes.lanes):
        block = a[None, k : k + lanes.lanes]
        exponent = np.full((1, block.shape[1]), c)
        _, ys = lanes.run_lanes(block, exponent, np.zeros((1, 1)), np.zeros((1, 1)))
        got[:, k : k + lanes.lanes] = ys[:, :, 0].T
    with np.errstate(all="ignore"):
        want = np.power(a, c)
    n = len(special)
    fraction, libmvec = got
    same = (fraction[:n] == want[:n]) & (np.signbit(fraction[:n]) == np.signbit(want[:n]))
    assert (same | (np.isnan(fraction[:n]) & np.isnan(want[:n]))).all(), (fraction[:n], want[:n])
    normal = np.isfinite(want) & (want >= np.finfo(float).tiny)
    normal[:n] = False
    ulps = np.abs(fraction[normal] - want[normal]) / np.spacing(want[normal])
    assert 0 < ulps.max() <= 3 + abs(c) / 2, ulps.max()  # the driver's, not glibc's pow
    assert np.allclose(libmvec[normal], want[normal], rtol=1e-15, atol=0)


def test_an_unknown_instruction_set_is_refused_naming_it(monkeypatch):
    from fivebar_smc.toolbox.errors import InputError

    monkeypatch.setenv("FIVEBAR_SMC_LANES", "avx1024")
    with pytest.raises(
        InputError, match=r"FIVEBAR_SMC_LANES='avx1024': allowed avx512, avx2 or off"
    ):
        lane_isa()
    monkeypatch.setenv("FIVEBAR_SMC_LANES", "off")
    assert lane_isa() is None
