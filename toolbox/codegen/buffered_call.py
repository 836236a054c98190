"""A CasADi function called on NumPy arrays it holds, for loops that call it once a step.

A plain call (``fn(t, x)``) converts every argument to a ``casadi.DM`` and every result
back, about 26 µs on this project's machine whatever the function computes; CasADi's buffer
interface (``Function.buffer``) evaluates on memory given once, in about 0.3 µs. A loop
that runs in Python, as MuJoCo's does, calls its law a few times a step: there the
conversions, not the law, were the cost. A large result costs the same way: a rollout's
states and outputs over 10 000 steps took ``DM.full()`` longer than a third of the run
(:func:`evaluated`).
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


def _bound(fn: ca.Function, inputs: list[np.ndarray], outputs: list[np.ndarray]) -> tuple:
    """``fn.buffer()`` bound to the flat arrays ``inputs`` and ``outputs`` (one per input and
    output, of their numbers of values): ``(buffer, evaluate)``. The buffer keeps pointers
    into the arrays, so the caller keeps them alive as long as it uses the buffer."""
    buffer, evaluate = fn.buffer()
    for i, a in enumerate(inputs):
        buffer.set_arg(i, memoryview(a))
    for j, a in enumerate(outputs):
        buffer.set_res(j, memoryview(a))
    return buffer, evaluate


def evaluated(fn: ca.Function, args: list[np.ndarray]) -> list[np.ndarray]:
    """``fn`` at ``args``, its results written by CasADi straight into new NumPy arrays.

    The same numbers as ``[y.full() for y in fn(*args)]``, without the ``casadi.DM`` in
    between: on a 10 s rollout of the five-bar in the virtual machine (states and outputs
    of 10 001 samples) 58 ms against 88 ms (2026-12-25). Each call makes its own buffer, so
    calls from several threads do not share one. Where the evaluation fails (SUNDIALS gives
    up) the plain call is made, so the failure is raised as a plain call raises it.

    Parameters
    ----------
    fn : casadi.Function
        Any CasADi function; sparse inputs and outputs are made dense.
    args : list of ndarray
        One array per input, of that input's shape (or its number of values, column-major).

    Returns
    -------
    list of ndarray
        One array per output, shape ``(fn.size1_out(j), fn.size2_out(j))`` (a column-major
        view, as CasADi stores it).

    Raises
    ------
    ValueError
        An argument has not its input's number of values (the buffer would read past it,
        or stop short of its end without a word).
    RuntimeError
        The evaluation failed (CasADi's own error, from the plain call).
    """
    fn = _dense(fn)
    # Column-major, as a DM holds them: the buffer reads and writes flat memory.
    inputs = [np.ravel(np.asarray(a, dtype=float), order="F") for a in args]
    if [a.size for a in inputs] != [fn.numel_in(i) for i in range(fn.n_in())]:
        raise ValueError(f"{fn.name()}: arguments of {[a.size for a in inputs]} values; "
                         f"allowed {[fn.numel_in(i) for i in range(fn.n_in())]}")  # fmt: skip
    outputs = [np.empty((fn.size2_out(j), fn.size1_out(j))) for j in range(fn.n_out())]
    buffer, evaluate = _bound(fn, inputs, [a.reshape(-1) for a in outputs])  # views of them
    evaluate()
    if buffer.ret() != 0:
        return [y.full() for y in fn(*args)]
    return [a.T for a in outputs]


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
        self._buffer, self._evaluate = _bound(fn, self._inputs, self.outputs)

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
