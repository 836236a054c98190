"""Rollouts as callables on NumPy arrays: compiled C by default, CasADi's virtual machine otherwise.

Compiled: CasADi's code generator writes C for one RK4 step of the closed loop
and for the outputs at the last sample; a small hand-written loop
(``toolbox/codegen/c/rollout_driver.c``) calls the step once per step, writing the states
and output signals straight into NumPy arrays. The C is compiled with the system
compiler, without fast-math, so results are bit-for-bit those of the virtual
machine's ``mapaccum`` of the same step (tested). Two things this avoids, each of
which cost more than the arithmetic: copying outputs through ``casadi.DM`` (a Python
object per number) and ``mapaccum``'s copies of its inputs and outputs.
The foreign call releases the GIL, so :meth:`CompiledRollout.batch` runs
independent rollouts on threads in parallel.

Libraries are cached under the toolbox cache, keyed by a hash of the C sources,
the compiler and its flags; a stale or corrupt entry is rebuilt (see
:mod:`fivebar_smc.toolbox.storage.cache`). Without a C compiler the virtual machine is used, and a
warning says so once.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import numbers
import os
import shutil
import tempfile
import threading
import warnings
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import ComputationError, InputError
from ..storage.cache import cached_build
from ..storage.memo import by_identity, memo
from .buffered_call import evaluated
from .graph_index import add_to_index, codegen_sources, graph_key, indexed
from .passes import PREPARE, lowered
from .schedule import scheduled_source
from .toolchain import (
    c_compiler,
    casadi_version,
    compile_shared,
    cpu_features,
    native_stderr_captured,
)

#: No fast-math (results stay those of the virtual machine). Hidden visibility and no
#: semantic interposition let the compiler inline CasADi's helpers (casadi_sq, casadi_sign ...)
#: instead of calling them through the PLT; no math errno lets it inline sqrt.
FLAGS = ("-O2", "-fno-math-errno", "-fvisibility=hidden", "-fno-semantic-interposition")
#: Where the CPU has AVX2 and FMA, the loop is built for them as well: 5-7 % faster on the
#: paper's rollout (two builds timed alternately in one process), the same bits, because
#: nothing is contracted into a fused multiply-add (which SSE2 alone never makes).
ISA_FLAGS = ("-mavx2", "-mfma", "-ffp-contract=off")
DRIVER = Path(__file__).with_name("c") / "rollout_driver.c"
#: The arithmetic of one run at a time (compiled C and the virtual machine, the same bits): a
#: result's ``arithmetic`` in its provenance names it, or the lanes' (:mod:`.lanes`), which
#: round libmvec's functions apart from it by a few ulp.
SCALAR_ARITHMETIC = "scalar"
_INT = ctypes.c_longlong  # CasADi's default casadi_int in generated code
_WARNED = memo("warnings given once", 8)


class CompilerMissingWarning(UserWarning):
    """No C compiler: rollouts run in CasADi's virtual machine (slower, same results)."""


def check_save_every(every: int, steps: int | None = None) -> int:
    """``every`` if it is a whole number >= 1 that divides ``steps`` (when given).

    Parameters
    ----------
    every : int
        Keep every ``every``-th sample.
    steps : int, optional
        Steps of the horizon.

    Raises
    ------
    InputError
        Naming the value and what is allowed.
    """
    if isinstance(every, bool) or not isinstance(every, int) or every < 1:
        raise InputError(f"save_every={every!r}: needs a whole number >= 1")
    if steps is not None and steps % every:
        raise InputError(f"save_every={every}: needs to divide the {steps} steps of the horizon")
    return every


def sample_times(steps: int, dt: float) -> np.ndarray:
    """The output samples ``t_k = k dt``, k = 0 .. steps; step ``k`` starts at ``t_k``."""
    return dt * np.arange(steps + 1)


@dataclass(frozen=True, eq=False)
class FixedStep:
    """What a loop gives a fixed-step backend: its step, its last sample's outputs, its period.

    Attributes
    ----------
    step : casadi.Function
        ``(x, t, p, r) -> (x_next, y)``: one step from the state ``x`` at time ``t`` with
        the parameters ``p`` and the per-step input ``r``; ``y`` the outputs at ``(t, x)``.
    final : casadi.Function
        ``final_outputs`` ``(t, x, p, r) -> y`` at the last sample.
    period : float
        The time between two samples (s).
    substeps : int
        Steps per sample: 1, or a sampled loop's plant steps per control period, where the
        step is one plant step and the samples are every ``substeps``-th of its calls
        (:mod:`fivebar_smc.toolbox.sim.sampled_loop`).
    """

    step: ca.Function
    final: ca.Function
    period: float
    substeps: int = 1

    def times(self, steps: int) -> np.ndarray:
        """The sample times of ``steps`` periods (s), shape ``(steps + 1,)``."""
        return sample_times(steps, self.period)

    def step_times(self, steps: int) -> np.ndarray:
        """When the step is called over ``steps`` periods, then the last sample's time (s),
        shape ``(steps * substeps + 1,)``: ``t_k + j h`` for ``j < substeps``, ``h`` the period
        over ``substeps``, each time the sum a period's unrolled steps would compute."""
        t = self.times(steps)
        if self.substeps == 1:
            return t
        offsets = np.arange(self.substeps) * (self.period / self.substeps)
        return np.append((t[:-1, None] + offsets).ravel(), t[-1])


def worker_threads(threads: int | None, runs: int) -> int:
    """Threads for ``runs`` runs: ``threads`` (default: the CPU cores), at most one a run.

    Raises
    ------
    InputError
        ``threads`` neither None nor a whole number >= 1.
    """
    if threads is not None and (isinstance(threads, bool)
                                or not isinstance(threads, numbers.Integral) or threads < 1):  # fmt: skip
        raise InputError(f"threads={threads!r}: needs a whole number >= 1, or None (every core)")
    return max(1, min(int(threads or os.cpu_count() or 1), runs))


def check_input(name: str, value, shape: tuple[int, int]) -> np.ndarray:
    """``value`` as a Fortran-ordered float array of ``shape`` (column vectors may be 1-D)."""
    a = np.asarray(value, dtype=float)
    if a.ndim == 1 and shape[1] == 1 and a.size == shape[0]:
        a = a.reshape(shape)
    if a.shape != shape:
        raise InputError(f"rollout input {name!r} has shape {a.shape}; allowed {shape}")
    return np.asfortranarray(a)


def first_invalid_sample(
    states: np.ndarray, finite: list[np.ndarray], margin: np.ndarray | None, tolerance: float
) -> int | None:
    """The first sample that is not valid, or None: where a state or a signal of ``finite`` is
    not finite, or ``margin`` is below ``tolerance`` (a NaN margin is not valid).

    Parameters
    ----------
    states : ndarray, shape (N, nx)
        The states at the samples.
    finite : list of ndarray, each shape (N,) or (N, m)
        Signals that must be finite.
    margin : ndarray, shape (N,) or (N, 1), optional
        The singularity measure; None: not checked.
    tolerance : float
        Its least valid value.
    """
    margin = None if margin is None else np.ravel(margin)
    # The common case in whole-array reductions: a sum is finite only if every term is (a
    # NaN or an infinity carries through; an overflow of finite terms only sends it to the
    # exact per-sample check below), and a sum costs a fifth of isfinite().all().
    with np.errstate(over="ignore", invalid="ignore"):
        if (margin is None or margin.min() >= tolerance) and all(
            np.isfinite(a.sum()) for a in (states, *finite)
        ):
            return None
    good = np.all(np.isfinite(states), axis=1)
    for a in finite:
        good &= np.isfinite(a) if a.ndim == 1 else np.all(np.isfinite(a), axis=1)
    if margin is not None:
        good &= margin >= tolerance
    return None if good.all() else int(np.argmin(good))


@dataclass(frozen=True)
class Validity:
    """Which kept samples of a rollout are valid (:func:`first_invalid_sample`).

    Attributes
    ----------
    rows : tuple of int
        Rows of the stacked outputs ``y`` that must be finite (every state must be).
    margin_row : int or None
        The row of the singularity measure, if checked.
    tolerance : float
        The measure's least valid value.
    """

    rows: tuple[int, ...]
    margin_row: int | None
    tolerance: float

    def first_invalid(self, xs: np.ndarray, ys: np.ndarray) -> int | None:
        """The first invalid sample of a rollout's ``xs`` ``(nx, N)`` and ``ys`` ``(ny, N)``, or None."""
        self.check(len(ys))
        margin = None if self.margin_row is None else ys[self.margin_row]
        return first_invalid_sample(xs.T, [ys[r] for r in self.rows], margin, self.tolerance)

    def check(self, ny: int) -> None:
        """Refuse rows that are not rows of ``ny`` outputs (the C loop would read past them).

        Raises
        ------
        InputError
            Naming the row and what is allowed.
        """
        rows = (*self.rows, *(() if self.margin_row is None else (self.margin_row,)))
        for r in rows:
            if not (isinstance(r, int | np.integer) and 0 <= r < ny):
                raise InputError(f"validity: output row {r!r}; allowed 0 to {ny - 1}")


def kept_state_rows(states: int | None, nx: int) -> int:
    """How many of ``nx`` state rows a rollout keeps when asked for ``states`` (None: all).

    Raises
    ------
    InputError
        ``states`` not a whole number from 0 to ``nx``.
    """
    if states is None:
        return nx
    if not (isinstance(states, int | np.integer) and 0 <= states <= nx):
        raise InputError(f"states={states!r}: allowed a whole number from 0 to {nx}")
    return int(states)


class VMRollout:
    """A rollout function ``(x0, p, ref, ref_end) -> (x, y)`` in CasADi's virtual machine.

    Parameters
    ----------
    fn : casadi.Function
        From :func:`fivebar_smc.toolbox.sim.closed_loop.rollout_function`.
    every : int
        Keep every ``every``-th sample (the whole horizon is computed, then decimated:
        the compiled rollout is the one that bounds memory).
    """

    backend = "vm"
    #: What rounds the results: the scalar step with C's libm, bit for bit the compiled C's.
    arithmetic = SCALAR_ARITHMETIC

    def __init__(self, fn: ca.Function, every: int = 1) -> None:
        self.casadi = fn
        self.shapes_in = [fn.size_in(i) for i in range(fn.n_in())]
        self.ny = fn.size1_out(1)
        self.every = check_save_every(every, fn.size2_out(0) - 1)

    def _inputs(self, args) -> list[np.ndarray]:
        if len(args) != len(self.shapes_in):
            raise InputError(f"rollout: {len(args)} inputs given; allowed {len(self.shapes_in)}")
        names = self.casadi.name_in()
        return [check_input(n, a, s) for n, a, s in zip(names, args, self.shapes_in, strict=True)]

    def __call__(self, *args) -> tuple[np.ndarray, np.ndarray]:
        """States ``(nx, steps + 1)`` and stacked outputs ``(ny, steps + 1)``."""
        inputs = self._inputs(args)
        with native_stderr_captured():  # SUNDIALS' failures dump the inputs to stderr
            xs, ys = evaluated(self.casadi, inputs)
        return xs[:, :: self.every], ys[:, :: self.every]

    def checked(
        self, *args, validity: Validity, states: int | None = None
    ) -> tuple[np.ndarray, np.ndarray, int | None]:
        """As a call, and the first kept sample that is not valid (None: none); with
        ``states``, only the first ``states`` rows of the states are returned."""
        xs, ys = self(*args)
        return xs[: kept_state_rows(states, len(xs))], ys, validity.first_invalid(xs, ys)

    def bind(
        self, *args, validity: Validity, states: int | None = None
    ) -> Callable[[], tuple[np.ndarray, np.ndarray, int | None]]:
        """:meth:`checked` of these inputs, as a call of no arguments."""
        return functools.partial(self.checked, *args, validity=validity, states=states)

    def batch(self, runs: list[tuple], threads: int | None = None, reduce=None) -> list:
        """Every argument tuple in ``runs`` as one CasADi ``map`` over threads;
        each result bit-for-bit what a single call gives (then passed through
        ``reduce``, if given: one function for every run, or a list of one per run)."""
        if not runs:
            return []
        reducers = _per_run(reduce, len(runs))
        stacked = [np.hstack(col) for col in zip(*(self._inputs(a) for a in runs), strict=True)]
        mapped = thread_map(self.casadi, len(runs), worker_threads(threads, len(runs)))
        outs = evaluated(mapped, stacked)
        width = [self.casadi.size2_out(i) for i in range(2)]
        split = [
            tuple(o[:, j * c : (j + 1) * c : self.every] for o, c in zip(outs, width, strict=True))
            for j in range(len(runs))
        ]
        return [f(o) for f, o in zip(reducers, split, strict=True)] if reduce else split


@dataclass(frozen=True)
class RolloutSizes:
    """The sizes a fixed-step rollout's functions have: the state ``nx``, the outputs
    ``ny``, the parameters ``n_p``, the per-step input ``n_w`` and the last sample's
    ``n_w_end``."""

    nx: int
    ny: int
    n_p: int
    n_w: int
    n_w_end: int

    @classmethod
    def of(cls, step: ca.Function, final: ca.Function) -> RolloutSizes:
        """The sizes of ``step`` ``(x, t, p, r) -> (x_next, y)`` and ``final``."""
        return cls(step.numel_out(0), step.numel_out(1), step.numel_in(2), step.numel_in(3),
                   final.numel_in(3))  # fmt: skip


class FixedStepRollout:
    """What a compiled fixed-step rollout knows of its functions: their :class:`RolloutSizes`
    (as attributes ``nx``, ``ny``, ``n_p``, ``n_w``, ``n_w_end``), the ``steps`` of the horizon
    and the kept samples' stride ``every``.

    Parameters
    ----------
    sizes : RolloutSizes
        The sizes of the step and final functions.
    times : ndarray, shape (steps + 1,)
        The sample times (s).
    every : int
        Keep every ``every``-th sample (it must divide the steps).
    """

    #: What rounds the results (:data:`SCALAR_ARITHMETIC`; the lanes name their own).
    arithmetic = SCALAR_ARITHMETIC

    def __init__(self, sizes: RolloutSizes, times: np.ndarray, every: int = 1):
        self.sizes = sizes
        self.nx, self.ny, self.n_p, self.n_w, self.n_w_end = (
            sizes.nx, sizes.ny, sizes.n_p, sizes.n_w, sizes.n_w_end)  # fmt: skip
        self.steps = len(times) - 1
        self.every = check_save_every(every, self.steps)
        self._times = np.ascontiguousarray(times, dtype=float)

    @property
    def times(self) -> np.ndarray:
        """The sample times ``t_0 .. t_steps`` (s)."""
        return self._times


class CompiledRollout(FixedStepRollout):
    """A fixed-step rollout compiled to C: the generated step called by the C driver loop.

    Called like :class:`VMRollout`; outputs are Fortran-ordered, so ``xs.T`` is a
    contiguous ``(samples, rows)`` array. ``library`` is the shared library; its
    folder also holds the generated C it was compiled from. The step's
    parameter-only values (``n_hoisted`` of them) are computed once per call
    (:mod:`fivebar_smc.toolbox.codegen.hoisting`).
    """

    backend = "compiled"

    def __init__(
        self,
        library: Path,
        sizes: RolloutSizes,
        times: np.ndarray,
        every: int = 1,
        n_hoisted: int = 0,
    ):
        super().__init__(sizes, times, every)
        lib = ctypes.CDLL(str(library))
        self.library = library
        self.n_hoisted = n_hoisted
        self._loop = lib.rollout_loop
        self._loop.restype = ctypes.c_int
        sizes = [_INT() for _ in range(4)]
        if lib.rollout_loop_work(*(ctypes.byref(v) for v in sizes)):
            raise ComputationError(f"{library}: rollout_loop_work failed")
        self._sz = [v.value for v in sizes]
        self._lib = lib  # kept alive with this object
        self._local = threading.local()

    def _work(self) -> tuple[np.ndarray, tuple]:
        """This thread's scratch arrays (reused: fresh ones would page-fault every call): the
        one the loop writes its first invalid sample to, and the loop's arguments that pass
        the others (kept with them)."""
        w = getattr(self._local, "work", None)
        if w is None:
            sz_arg, sz_res, sz_iw, sz_w = (max(int(v), 1) for v in self._sz)
            arg, res = (ctypes.c_void_p * sz_arg)(), (ctypes.c_void_p * sz_res)()
            iw, work = np.zeros(sz_iw, dtype=np.int64), np.zeros(sz_w)
            scratch = np.zeros(2 * self.nx + self.n_p + self.n_hoisted)
            first = np.zeros(1, dtype=np.int64)
            pointers = (ctypes.c_void_p(scratch.ctypes.data), arg, res,
                        ctypes.c_void_p(iw.ctypes.data), ctypes.c_void_p(work.ctypes.data))  # fmt: skip
            w = self._local.work = (first, pointers, (iw, work, scratch))
        return w[0], w[1]

    def __call__(self, x0, p, ref, ref_end) -> tuple[np.ndarray, np.ndarray]:
        """States ``(nx, kept)`` and stacked outputs ``(ny, kept)`` at the kept samples
        ``0, every, ..., steps`` (``kept = steps / every + 1``)."""
        xs, ys, _ = self.bind(x0, p, ref, ref_end, validity=None)()
        return xs, ys

    def checked(
        self, x0, p, ref, ref_end, *, validity: Validity, states: int | None = None
    ) -> tuple[np.ndarray, np.ndarray, int | None]:
        """As a call, and the first kept sample that is not valid (None: none), found in
        the loop as it writes the sample (the same rule as :meth:`Validity.first_invalid`,
        on every state). With ``states``, only the first ``states`` rows of the states are
        kept (a run's result holds the plant's; the rest need not be written)."""
        return self.bind(x0, p, ref, ref_end, validity=validity, states=states)()

    def bind(
        self, x0, p, ref, ref_end, *, validity: Validity | None, states: int | None = None
    ) -> Callable[[], tuple[np.ndarray, np.ndarray, int | None]]:
        """:meth:`checked` of these inputs (without ``validity``: a call's, and None for the
        sample), as a call of no arguments: the inputs checked and the loop's arguments made
        once, for a caller that runs the same inputs again (a run's plan).

        Each call reads the arrays as they are then (the checked ones: a copy, where an input
        needed one) and writes new output arrays.
        """
        x0 = check_input("x0", x0, (self.nx, 1))
        p = check_input("p", p, (self.n_p, 1))
        ref = check_input("ref", ref, (self.n_w, self.steps))
        ref_end = check_input("ref_end", ref_end, (self.n_w_end, 1))
        kept_rows = kept_state_rows(states, self.nx)
        if validity is None:
            rows = None
            check = (None, _INT(-1), _INT(-1), ctypes.c_double(0.0))
        else:
            validity.check(self.ny)
            rows = np.array(validity.rows, dtype=np.int64)  # alive with the call
            margin_row = -1 if validity.margin_row is None else validity.margin_row
            check = (ctypes.c_void_p(rows.ctypes.data), _INT(len(rows)), _INT(margin_row),
                     ctypes.c_double(validity.tolerance))  # fmt: skip
        head = (*(ctypes.c_void_p(a.ctypes.data) for a in (x0, p, self._times, ref, ref_end)),
                *(_INT(v) for v in (self.steps, self.nx, self.ny, self.n_w, self.n_p,
                                    self.every, kept_rows)))  # fmt: skip
        return _BoundCall(self, (x0, p, ref, ref_end, rows), head, check, kept_rows,
                          validity is not None)  # fmt: skip

    def batch(self, runs: list[tuple], threads: int | None = None, reduce=None) -> list:
        """Every argument tuple in ``runs`` on a pool of threads; each result bit-for-bit
        what a single call gives.

        With ``reduce`` (one function for every run, or a list of one per run), each worker
        passes its result through it at once and keeps only what it returns (one run's
        signals in memory per thread, and one thread's Python reduction overlaps another's
        rollout, which holds no GIL).
        """
        reducers = _per_run(reduce, len(runs))

        def task(j: int):
            out = self(*runs[j])
            return reducers[j](out) if reduce else out

        k = worker_threads(threads, len(runs))
        if k == 1:
            return [task(j) for j in range(len(runs))]
        with ThreadPoolExecutor(k) as pool:
            return list(pool.map(task, range(len(runs))))


class _BoundCall:
    """A :class:`CompiledRollout`'s call on inputs checked once (:meth:`CompiledRollout.bind`):
    it holds the arrays its pointers point into, and gives each call new output arrays and
    its thread's scratch."""

    __slots__ = ("_check", "_checks", "_head", "_inputs", "_kept_rows", "_rollout")

    def __init__(self, rollout, inputs, head, check, kept_rows, checks) -> None:
        self._rollout, self._inputs, self._head, self._check = rollout, inputs, head, check
        self._kept_rows, self._checks = kept_rows, checks

    def __call__(self) -> tuple[np.ndarray, np.ndarray, int | None]:
        roll = self._rollout
        kept = roll.steps // roll.every + 1
        xs, ys = np.empty((kept, self._kept_rows)).T, np.empty((kept, roll.ny)).T
        first, work = roll._work()
        status = roll._loop(*self._head, ctypes.c_void_p(xs.ctypes.data),
                            ctypes.c_void_p(ys.ctypes.data), *work, *self._check,
                            ctypes.c_void_p(first.ctypes.data))  # fmt: skip
        if status:
            raise ComputationError(f"compiled rollout returned status {status}")
        return xs, ys, None if not self._checks or first[0] < 0 else int(first[0])


def _per_run(reduce, runs: int) -> list:
    """``reduce`` for each of ``runs`` runs: one function for all, or a list of one per run.

    Raises
    ------
    InputError
        A list of another length than ``runs``.
    """
    if isinstance(reduce, list | tuple):
        if len(reduce) != runs:
            raise InputError(f"batch: {len(reduce)} reductions for {runs} runs; allowed one "
                             "function, or one per run")  # fmt: skip
        return list(reduce)
    return [reduce] * runs


#: Either kind of rollout: both are called as ``(x0, p, ref, ref_end) -> (x, y)``.
Rollout = VMRollout | CompiledRollout


def _warn_no_compiler() -> None:
    if "no compiler" not in _WARNED:  # once per process, until clear_caches()
        warnings.warn(
            "no C compiler found (set CC, or install cc/gcc/clang): rollouts run in CasADi's "
            "virtual machine",
            CompilerMissingWarning,
            stacklevel=3,
        )
        _WARNED["no compiler"] = True


def compile_rollout(
    step: ca.Function, final: ca.Function, times: np.ndarray, every: int = 1
) -> CompiledRollout | None:
    """Compile a fixed-step rollout (cached); ``None``, after one warning, without a C compiler.

    Parameters
    ----------
    step : casadi.Function
        ``(x, t, p, r) -> (x_next, y)``: :func:`fivebar_smc.toolbox.sim.closed_loop.rk4_step`,
        or a sampled-data loop's ``sampled_step``.
    final : casadi.Function
        ``final_outputs``: ``(t, x, p, r) -> y`` at the last sample.
    times : ndarray
        The sample times ``t_0 .. t_steps``; step ``k`` starts at ``t_k``.
    every : int
        Keep the samples ``0, every, 2 every, ..., steps`` (it must divide the steps).
    """
    if c_compiler() is None:
        _warn_no_compiler()
        return None
    library, n_hoisted = by_identity(_LIBRARIES, step, (final,), lambda: _library(step, final))
    try:
        return CompiledRollout(library, RolloutSizes.of(step, final), times, every, n_hoisted)
    except (OSError, AttributeError) as exc:  # a library that will not load is rebuilt once
        library, n_hoisted = _library(step, final, force=True)  # in place: the kept path holds
        try:
            return CompiledRollout(library, RolloutSizes.of(step, final), times, every, n_hoisted)
        except (OSError, AttributeError):
            raise ComputationError(f"compiled rollout {library} does not load: {exc}") from None


#: Compiled libraries by the step and final functions they were made of (their rewriting and
#: code generation, which a cache hit on disk would otherwise repeat, done once a process).
_LIBRARIES = memo("compiled rollout libraries", 64)


def rollout_flags() -> tuple[str, ...]:
    """A rollout's compiler flags on this machine: :data:`FLAGS`, and :data:`ISA_FLAGS`
    where the CPU has AVX2 and FMA."""
    return (*FLAGS, *ISA_FLAGS) if {"avx2", "fma"} <= cpu_features() else FLAGS


def compiler_identity(cc: str, flags: tuple[str, ...] | None = None) -> str:
    """The compiler ``cc`` (its full path), the ``flags`` (default: a rollout's,
    :func:`rollout_flags`) and CasADi's version: what a compiled library is made with
    besides its C source."""
    flags = rollout_flags() if flags is None else flags
    return f"{shutil.which(cc)} {' '.join(flags)} casadi {casadi_version()}"


#: What turns a loop's graph into its C besides the graph: the passes and the driver.
_CODEGEN_SOURCES = codegen_sources(Path(__file__), DRIVER)


def _library(step: ca.Function, final: ca.Function, force: bool = False) -> tuple[Path, int]:
    """The shared library of ``step`` and ``final`` (from the disk cache, built if needed) and
    the number of parameter-only values its prepare function hoists; found by the graphs
    where an earlier process indexed them (:mod:`~.graph_index`)."""
    cc = c_compiler()
    key = graph_key((step, final), compiler_identity(cc), _CODEGEN_SOURCES)
    found = None if force else indexed("rollout", key)
    if found is not None:
        entry, meta = found
        return entry / "lib.so", int(meta["n_hoisted"])
    library, n_hoisted = _built_library(step, final, cc, force)
    add_to_index("rollout", key, library.parent, n_hoisted=n_hoisted)
    return library, n_hoisted


def _built_library(step: ca.Function, final: ca.Function, cc: str, force: bool) -> tuple[Path, int]:
    """:func:`_library`'s entry keyed by the generated C: rewritten, generated and scheduled
    here, compiled where the cache does not hold it."""
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator("generated.c", {"with_header": False})
        taken = ("final_outputs", "rollout_loop", PREPARE)
        if final.name() != "final_outputs" or step.name() in taken:
            raise InputError(
                f"compile_rollout: functions {step.name()!r}, {final.name()!r}: the second must be "
                f"named 'final_outputs', the first none of {', '.join(map(repr, taken))}"
            )
        hoisted = lowered(step).hoisted
        for fn in (hoisted.step, final, hoisted.prepare):
            gen.add(fn)
        gen.generate(tmp + "/")
        generated = Path(tmp) / "generated.c"
        # The step's statements in an order that keeps fewer values live, those only the
        # outputs y need computed where the driver keeps them: the same bits.
        text, _ = scheduled_source(generated.read_text(), step.name(), frozenset({1}))
        generated.write_text(text)
        names = Path(tmp) / "loop_names.h"  # which generated function the driver calls
        names.write_text(
            f"#define LOOP_STEP {step.name()}\n#define LOOP_STEP_WORK {step.name()}_work\n"
        )
        shutil.copy(DRIVER, Path(tmp) / "rollout_driver.c")
        sources = generated.read_bytes() + names.read_bytes() + DRIVER.read_bytes()
        key = hashlib.sha256(sources + compiler_identity(cc).encode()).hexdigest()[:20]

        def build(folder: Path) -> None:
            for kept in (generated, names):  # kept for readers; never edited
                shutil.copy(kept, folder / kept.name)
            compile_shared(Path(tmp) / "rollout_driver.c", folder / "lib.so", rollout_flags())

        entry, _ = cached_build("rollout", key, build, force=force)
        return entry / "lib.so", hoisted.n_hoisted


_MAPPED = memo("thread maps of rollouts", 32)


def thread_map(fn: ca.Function, n: int, threads: int | None = None) -> ca.Function:
    """``fn.map(n, "thread", threads)``, built once per (fn, n, threads): building a map costs
    about as much as running it."""
    threads = threads or os.cpu_count() or 1
    key = (fn, n, threads)
    if key not in _MAPPED:
        _MAPPED[key] = fn.map(n, "thread", threads)
    return _MAPPED[key]


#: The blocks of :func:`accumulated`: 1, 10, 100 ... steps, CasADi's ``mapaccum`` default.
TOWER_BASE = 10


def _chained(step: ca.Function, chain: list[ca.Function], name: str) -> ca.Function:
    """The functions of ``chain`` called one after the other, each from the carried state
    (first input and output; the last column of a block's) the one before left: CasADi's
    own chaining of a ``mapaccum``, the other inputs and the outputs side by side."""
    arg = step.mx_in()
    inputs, outputs = (
        [[arg[0]]] + [[] for _ in range(step.n_in() - 1)],
        [[] for _ in range(step.n_out())],
    )
    width = step.size2_in(0)
    for f in chain:
        for i in range(1, step.n_in()):
            arg[i] = ca.MX.sym(f"{step.name_in(i)}_{i}", f.sparsity_in(i))
            inputs[i].append(arg[i])
        res = f.call(arg)
        for i, r in enumerate(res):
            outputs[i].append(r)
        arg[0] = res[0][:, f.size2_out(0) - width :] if f.size2_out(0) > width else res[0]
    return ca.Function(name, [ca.horzcat(*v) for v in inputs], [ca.horzcat(*v) for v in outputs],
                       step.name_in(), step.name_out())  # fmt: skip


def accumulated(step: ca.Function, steps: int, name: str) -> ca.Function:
    """``step`` repeated ``steps`` times, its first input and output the carried state:
    ``step.mapaccum(name, steps)``, the same calls in the same order (the same bits).

    CasADi builds blocks of 10, 100, ... steps and chains as many of each as the digits of
    ``steps`` say, but it also builds the block one size up, which it never calls: at 10,000
    steps a block of 100,000, 0.46 of the 0.49 s the whole takes (11.5 s at 100,000 steps,
    against 0.58 s here).

    Parameters
    ----------
    step : casadi.Function
        ``(x, ...) -> (x_next, ...)``.
    steps : int
        How many times (>= 1).
    name : str
        The function's name.

    Returns
    -------
    casadi.Function
        Inputs ``x0`` and the others side by side (``steps`` columns of each); outputs the
        ``steps`` states after each step and the others side by side.
    """
    if steps < 1:
        raise InputError(f"accumulated: steps={steps!r}; allowed a whole number >= 1")
    chain, block, left = [], step, steps
    while True:
        left, r = divmod(left, TOWER_BASE)
        chain += [block] * r
        if left == 0:
            break
        block = _chained(step, [block] * TOWER_BASE, f"{block.name()}_acc{TOWER_BASE}")
    return _chained(step, chain, name)


def fixed_step_rollout(step: ca.Function, final: ca.Function, times: np.ndarray) -> ca.Function:
    """``(x0, p, ref, ref_end) -> (x, y)``: ``step`` ``(x, t, p, r) -> (x_next, y)`` accumulated
    over the samples ``times`` (:func:`accumulated`: a ``mapaccum`` of its
    :func:`~.passes.lowered` form), and
    ``final`` ``(t, x, p, r) -> y`` at the last.

    The compiled rollout's C driver makes the same calls on the same numbers."""
    steps = len(times) - 1
    x0, p = ca.MX.sym("x0", step.numel_in(0)), ca.MX.sym("p", step.numel_in(2))
    ref, ref_end = (
        ca.MX.sym("ref", step.numel_in(3), steps),
        ca.MX.sym("ref_end", final.numel_in(3)),
    )
    roll = accumulated(lowered(step).step, steps, "rollout")
    xs, ys = roll(x0, ca.DM(times[:-1]).T, ca.repmat(p, 1, steps), ref)
    ys = ca.horzcat(ys, final(times[-1], xs[:, -1], p, ref_end))
    return ca.Function("rollout", [x0, p, ref, ref_end], [ca.horzcat(x0, xs), ys],
                       ["x0", "p", "ref", "ref_end"], ["x", "y"])  # fmt: skip
