"""A CasADi function compiled to C and loaded back gives the virtual machine's values to
the bit, inside a map as in a call (the desired path is sampled this way)."""

import casadi as ca
import numpy as np
import pytest

from fivebar_smc.toolbox.codegen import compiled_function
from fivebar_smc.toolbox.codegen.toolchain import c_compiler

pytestmark = pytest.mark.skipif(c_compiler() is None, reason="no C compiler")


def _path() -> ca.Function:
    """A path with a numeric solve in it (Newton steps on x^3 + x = t) and its derivatives."""
    t = ca.SX.sym("t")
    x = t
    for _ in range(6):
        x = x - (x**3 + x - ca.sin(t) - 2 * t) / (3 * x**2 + 1)
    dx = ca.jacobian(x, t)
    return ca.Function(
        "path", [t], [x, dx, ca.jacobian(dx, t), ca.vertcat(ca.cos(x), ca.sqrt(1 + x**2))]
    )


def test_the_compiled_function_equals_the_virtual_machine_to_the_bit():
    fn = _path()
    c = compiled_function.compiled(fn)
    assert c is not fn and c.n_in() == fn.n_in() and c.n_out() == fn.n_out()
    t = np.linspace(-3.0, 7.0, 2001)[None, :]
    for a, b in zip(fn.map(t.shape[1])(t), c.map(t.shape[1])(t), strict=True):
        assert np.array_equal(np.asarray(a), np.asarray(b))
    assert float(c(0.3)[0]) == float(fn(0.3)[0])
    assert compiled_function.compiled(fn) is c  # once a process


def test_without_a_compiler_the_function_itself_is_used(monkeypatch):
    monkeypatch.setattr(compiled_function, "c_compiler", lambda: None)
    fn = _path()
    assert compiled_function.compiled(fn) is fn
