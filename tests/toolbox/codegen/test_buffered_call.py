"""A CasADi function called on buffers gives the plain call's values, to the bit."""

import casadi as ca
import numpy as np
import pytest

from fivebar_smc.toolbox.codegen.buffered_call import BufferedCall, evaluated
from fivebar_smc.toolbox.codegen.compiled_function import compiled


def _function() -> ca.Function:
    t, x = ca.SX.sym("t"), ca.SX.sym("x", 3)
    # A structurally sparse output (its middle entry is zero) and a matrix output.
    sparse = ca.vertcat(ca.sin(t) * x[0], ca.SX(1, 1), x[2] / t)
    matrix = ca.horzcat(x, 2 * x) * ca.cos(x[1])
    return ca.Function("f", [t, x], [sparse, matrix, ca.sumsqr(x)])


@pytest.mark.parametrize("how", ["virtual machine", "compiled C"])
def test_the_buffered_call_gives_the_plain_call_s_values_to_the_bit(how):
    fn = _function() if how == "virtual machine" else compiled(_function())
    call = BufferedCall(fn)
    rng = np.random.default_rng(0)
    for _ in range(5):
        t, x = rng.uniform(0.5, 2.0), rng.normal(size=3)
        plain = [np.asarray(v) for v in fn(t, x)]
        got = call(t, x)
        assert [a.size for a in got] == [3, 6, 1]  # the sparse output made dense
        for flat, want in zip(got, plain, strict=True):
            np.testing.assert_array_equal(flat, want.ravel(order="F"))


def test_a_mapped_function_reads_its_samples_column_by_column_and_shares_an_input():
    theta, p = ca.SX.sym("theta", 2), ca.SX.sym("p", 3)
    fn = ca.Function("g", [theta, p], [ca.vertcat(p[0] * theta[0], theta[1] + p[2])])
    samples = np.arange(10.0).reshape(5, 2)  # row k: sample k
    mapped = fn.map("g_map", "serial", 5, [1], [])
    out = BufferedCall(mapped)(samples.T, np.array([2.0, 0.0, 1.0]))[0]
    np.testing.assert_array_equal(out.reshape(5, 2), samples * [2.0, 1.0] + [0.0, 1.0])


def test_a_call_overwrites_the_last_call_s_outputs_and_refuses_a_wrong_size():
    x = ca.SX.sym("x", 2)
    call = BufferedCall(ca.Function("h", [x], [2 * x]))
    first = call([1.0, 2.0])[0]
    second = call([3.0, 4.0])[0]
    assert first is second and second.tolist() == [6.0, 8.0]
    assert call(np.array([5.0, 6.0]))[0].tolist() == [10.0, 12.0]  # a vector, copied as it is
    assert call(np.float64(0.5))[0].tolist() == [1.0, 1.0]  # a number fills the input
    for wrong in ([1.0, 2.0, 3.0], np.array([1.0, 2.0, 3.0])):
        with pytest.raises(ValueError):
            call(wrong)


@pytest.mark.parametrize("how", ["virtual machine", "compiled C"])
def test_evaluated_gives_the_plain_call_s_arrays_to_the_bit(how):
    fn = _function() if how == "virtual machine" else compiled(_function())
    rng = np.random.default_rng(1)
    for _ in range(3):
        t, x = rng.uniform(0.5, 2.0), rng.normal(size=3)
        got = evaluated(fn, [np.array(t), x])
        want = [v.full() for v in fn(t, x)]
        assert [a.shape for a in got] == [(3, 1), (3, 2), (1, 1)]  # the sparse output dense
        for a, b in zip(got, want, strict=True):
            np.testing.assert_array_equal(a, b)


def test_evaluated_refuses_a_wrong_size_and_raises_the_plain_call_s_failure():
    x = ca.SX.sym("x", 2)
    with pytest.raises(ValueError, match=r"allowed \[2\]"):
        evaluated(ca.Function("h", [x], [2 * x]), [np.ones(3)])
    # An integrator that gives up: the buffer's return code says so, and the plain call's
    # error is what the caller sees.
    y = ca.SX.sym("y")
    ode = {"x": y, "ode": -1e6 * (y - ca.cos(1e3 * y))}
    solver = ca.integrator("F", "cvodes", ode, 0, 10.0, {"max_num_steps": 5})
    with pytest.raises(RuntimeError):
        solver(x0=1.0)
    with pytest.raises(RuntimeError):
        evaluated(solver, [np.ones(solver.numel_in(i)) for i in range(solver.n_in())])
