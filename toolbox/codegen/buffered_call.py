"""A CasADi function called on NumPy arrays it holds, for loops that call it once a step.

A plain call (``fn(t, x)``) converts every argument to a ``casadi.DM`` and every result
back, about 26 µs on this project's machine whatever the function computes; CasADi's buffer
interface (``Function.buffer``) evaluates on memory given once, in about 0.3 µs. A loop
that runs in Python, as MuJoCo's does, calls its law a few times a step: there the
conversions, not the law, were the cost.
"""

from __future__ import annotations

import casadi as ca
import numpy as np


def _dense(fn: ca.Function) -> ca.Function:
    """``fn`` with every input and output dense (a buffer holds only the structural nonzeros)."""
    dense_in = all(fn.sparsity_in(i).is_dense() for i in range(fn.n_in()))
    dense_out = all(fn.sparsity_out(j).is_dense() for j in range(fn.n_out()))
    if dense_in and dense_out:
        return fn
    xs = [ca.MX.sym(fn.name_in(i), fn.size1_in(i), fn.size2_in(i)) for i in range(fn.n_in())]
    ys = fn.call(xs)
    return ca.Function(fn.name(), xs, [ca.densify(y) for y in ys], fn.name_in(), fn.name_out())


class BufferedCall:
    """``fn`` evaluated on arrays allocated once: :meth:`__call__` copies the arguments in
    and returns the result arrays, which the next call overwrites.

    Parameters
    ----------
    fn : casadi.Function
        Any CasADi function; sparse inputs and outputs are made dense (column-major, as
        ``casadi.DM`` stores them).

    Attributes
    ----------
    outputs : list of ndarray
        One flat float array per output, of ``fn.numel_out(j)`` values; read them (or copy
        them) before the next call.
    """

    def __init__(self, fn: ca.Function) -> None:
        fn = _dense(fn)
        self._inputs = [np.zeros(fn.numel_in(i)) for i in range(fn.n_in())]
        self.outputs = [np.zeros(fn.numel_out(j)) for j in range(fn.n_out())]
        # The buffer keeps pointers into the arrays above: both live as long as this object.
        self._buffer, self._evaluate = fn.buffer()
        for i, a in enumerate(self._inputs):
            self._buffer.set_arg(i, memoryview(a))
        for j, a in enumerate(self.outputs):
            self._buffer.set_res(j, memoryview(a))

    def __call__(self, *args) -> list[np.ndarray]:
        """Evaluate at ``args`` (numbers or arrays of each input's size, column-major)."""
        for a, value in zip(self._inputs, args, strict=True):
            # A number or a vector is copied as it is; anything else read column-major. (The
            # test is cheaper than np.ravel's own, which cost a loop a microsecond an argument.)
            if not (isinstance(value, float) or (type(value) is np.ndarray and value.ndim == 1)):
                value = np.ravel(value, order="F")
            a[:] = value
        self._evaluate()
        return self.outputs
