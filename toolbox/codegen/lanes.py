"""Batches of rollouts four or eight runs per instruction: the step's SX algorithm in SIMD lanes.

A batch of runs shares the step's expression graph and differs in its numbers (the
initial state, the plant's and the model's parameters). So the step is written once
more, in C, from CasADi's own instruction list (``Function.instruction_id`` ...), as
a *structure of arrays*: every work variable is a vector of one value per run (4 with AVX2,
8 with AVX-512; GCC's vector types), and every instruction is one statement on such
vectors, so the compiler needs no loop vectoriser: -O2 builds it in a fraction of the time
a loop per instruction needs at -O3, for the same speed. The transcendental
functions go to glibc's vector math library (libmvec: ``_ZGVeN8v_exp`` ...), a vector a call.

The lanes compute what the scalar step computes, operation by operation, with differences
of rounding only: libmvec's ``exp``, ``sin``, ``cos``, ``pow``, ``tanh`` and ``atan2`` are
accurate to 4 ulp where glibc's scalar ones are below 1; a power to a constant ``c`` that is
not a whole number (``|s|^0.6`` of a terminal surface, where libmvec's ``pow`` took a quarter
of a batch) is the driver's ``exp(c ln a)`` with ``c ln a`` in double-double, within
``3 + |c| / 2`` ulp of ``pow`` in 0.8 of its time (CasADi makes ``a^0.5`` a square root, exact
in both); and nothing else (no fast-math, no contraction into fused multiply-adds). A test
bounds the effect over 10 s of ``paper`` on 1000 sampled plants. Single runs keep the
scalar, bit-exact path (:mod:`fivebar_smc.toolbox.codegen.rollout`); batches take the lanes
where the CPU has AVX2 and FMA and a C compiler is found, else the scalar path.
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shutil
import tempfile
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from ..errors import ComputationError, InputError
from ..storage.cache import cached_build
from .graph_index import add_to_index, codegen_sources, graph_key, indexed
from .guards import guarded_blocks
from .passes import lowered
from .replay import operand_sources
from .rollout import (
    SCALAR_ARITHMETIC,
    FixedStepRollout,
    RolloutSizes,
    check_input,
    compiler_identity,
    worker_threads,
)
from .schedule import depth_first_order
from .toolchain import c_compiler, compile_shared, cpu_features

#: The instruction sets the lanes are written for, in order of preference: CPU flags needed,
#: doubles a register, libmvec's name prefix, compiler flags. The widest first: more runs per instruction (``fivebar-smc bench simulation`` prints
#: the rate of each on the machine at hand; ``FIVEBAR_SMC_LANES=avx2`` picks the narrower).
ISAS = {
    "avx512": {"cpu": {"avx512f", "fma"}, "lanes": 8, "mvec": "_ZGVeN8",
               "flags": ("-mavx512f", "-mfma")},
    "avx2": {"cpu": {"avx2", "fma"}, "lanes": 4, "mvec": "_ZGVdN4", "flags": ("-mavx2", "-mfma")},
}  # fmt: skip
#: Without fast-math or contraction: the lanes round as the scalar step does (but libmvec's
#: functions). -O2 is enough: every operation is already one vector operation.
FLAGS = ("-O2", "-ffp-contract=off", "-fno-math-errno", "-fvisibility=hidden")
DRIVER = Path(__file__).with_name("c") / "lanes_driver.c"
#: What turns a loop's graph into its lanes' C besides the graph: the passes, this generator
#: and the driver (:mod:`~.graph_index`).
_CODEGEN_SOURCES = codegen_sources(Path(__file__), DRIVER)
_INT = ctypes.c_longlong

_OPS = {getattr(ca, n): n[3:] for n in dir(ca) if n.startswith("OP_")}
#: Each operation on whole vectors ``vd`` of the lanes (``{a}``, ``{b}`` the operands; the
#: helpers are the driver's), with the scalar C semantics CasADi's code generator writes:
#: comparisons give 1 or 0, ``fmin``/``fmax`` return the other operand of a NaN, ``sign``
#: keeps 0 and NaN.
_C = {
    "ADD": "{a} + {b}", "SUB": "{a} - {b}", "MUL": "{a} * {b}", "DIV": "{a} / {b}",
    "NEG": "-{a}", "SQ": "{a} * {a}", "TWICE": "2. * {a}", "INV": "1. / {a}",
    "SQRT": "lane_sqrt({a})", "FABS": "(vd)((vl){a} & LANE_ABS)",
    "SIGN": "lane_sign({a})", "NOT": "lane_truth({a} == LANE_ZERO)",
    "LT": "lane_truth({a} < {b})", "LE": "lane_truth({a} <= {b})",
    "EQ": "lane_truth({a} == {b})", "NE": "lane_truth({a} != {b})",
    "AND": "lane_truth(({a} != LANE_ZERO) & ({b} != LANE_ZERO))",
    "OR": "lane_truth(({a} != LANE_ZERO) | ({b} != LANE_ZERO))",
    "IF_ELSE_ZERO": "(vd)((vl){b} & ({a} != LANE_ZERO))",
    "FMIN": "lane_select(({a} < {b}) | ({b} != {b}), {a}, {b})",
    "FMAX": "lane_select(({a} > {b}) | ({b} != {b}), {a}, {b})",
    "FLOOR": "lane_floor({a})", "CEIL": "lane_ceil({a})",
    "ASSIGN": "{a}", "COPYSIGN": "(vd)(((vl){a} & LANE_ABS) | ((vl){b} & ~LANE_ABS))",
}  # fmt: skip
#: Operations through libmvec, a vector a call: name -> (symbol, operands).
_VECTOR = {"EXP": ("v_exp", 1), "SIN": ("v_sin", 1), "COS": ("v_cos", 1), "TANH": ("v_tanh", 1),
           "LOG": ("v_log", 1), "POW": ("vv_pow", 2), "CONSTPOW": ("vv_pow", 2),
           "ATAN2": ("vv_atan2", 2)}  # fmt: skip


def lane_isa() -> str | None:
    """The first of :data:`ISAS` this machine runs the lanes with (x86-64 Linux with glibc's
    libmvec and a C compiler), or None. ``FIVEBAR_SMC_LANES=NAME`` picks one (``off``: none;
    a name this CPU does not run: none either).

    Raises
    ------
    InputError
        ``FIVEBAR_SMC_LANES`` set to a name that is none of :data:`ISAS` nor ``off``.
    """
    wanted = os.environ.get("FIVEBAR_SMC_LANES")
    if wanted not in (None, "", "off", *ISAS):
        raise InputError(f"FIVEBAR_SMC_LANES={wanted!r}: allowed {', '.join(ISAS)} or off "
                         "(unset: the widest this CPU runs)")  # fmt: skip
    words = cpu_features()
    if not words or c_compiler() is None or _libmvec() is None:
        return None
    for name, isa in ISAS.items():
        if isa["cpu"] <= words and wanted in (None, "", name):
            return name
    return None


def lane_arithmetic(isa: str) -> str:
    """The ``arithmetic`` of lanes built for ``isa``: ``"avx512 lanes"``, ``"avx2 lanes"``.

    Their libmvec functions and ``lane_pow_fraction`` round a few ulp apart from the scalar
    path's libm (:data:`~.rollout.SCALAR_ARITHMETIC`), so a result that amplifies rounding (a
    search's selections) can differ from one arithmetic to another; a result records which.
    """
    return f"{isa} lanes"


def batch_arithmetic() -> str:
    """The arithmetic a batch built in this process would take (:func:`lane_isa`'s lanes, or
    :data:`~.rollout.SCALAR_ARITHMETIC` without them): part of the key of a cached result made
    of batches. A loop with an operation that has no lane form still runs scalar; the
    result's provenance names what ran."""
    isa = lane_isa()
    return SCALAR_ARITHMETIC if isa is None else lane_arithmetic(isa)


def _libmvec() -> str | None:
    for folder in ("/lib/x86_64-linux-gnu", "/usr/lib/x86_64-linux-gnu", "/lib64", "/usr/lib64"):
        if os.path.exists(os.path.join(folder, "libmvec.so.1")):
            return folder
    return None


def _number(x: float) -> str:
    return (
        repr(float(x))
        if np.isfinite(x)
        else ("NAN" if np.isnan(x) else ("INFINITY" if x > 0 else "-INFINITY"))
    )


def _fractional_constant(fn: ca.Function, kinds: list[str], k: int) -> bool:
    """Whether instruction ``k`` of ``fn`` is a constant, finite and not a whole number: the
    exponents the driver's ``lane_pow_fraction`` takes (|s|^0.6 of a terminal surface)."""
    if kinds[k] != "CONST":
        return False
    c = fn.instruction_constant(k)
    return bool(np.isfinite(c)) and c != np.floor(c)


def lane_source(
    fn: ca.Function,
    name: str,
    shared: set[int],
    isa: str = "avx2",
    optional_outputs: frozenset[int] = frozenset(),
) -> str:
    """C of ``fn`` (an SX function) over the lanes of ``isa``, as ``static int name(arg, res)``:
    one statement per instruction, on whole vectors (GCC's vector types ``vd``), each value a
    constant of its own, in the order of :func:`~fivebar_smc.toolbox.codegen.schedule.depth_first_order`
    (fewer values live than in CasADi's; each output stored when computed), the values
    needed only under a condition fixed for the call in blocks skipped where it does not
    hold (:mod:`~fivebar_smc.toolbox.codegen.guards`): an output of ``optional_outputs``
    not wanted (a null pointer), or an input in ``shared`` that is zero.

    Inputs in ``shared`` are one value for every lane (``arg[i][nz]``); the others, and every
    output, hold lane ``l`` of nonzero ``nz`` at ``[nz * LANES + l]``.

    Raises
    ------
    InputError
        An operation without a lane form (the batch then stays scalar).
    """
    spec = ISAS[isa]
    lanes = spec["lanes"]
    sources = operand_sources(fn)
    kinds = [_OPS[fn.instruction_id(k)] for k in range(fn.n_instructions())]
    stores: dict[int, list[tuple[int, int]]] = {}
    for k, kind in enumerate(kinds):
        if kind == "OUTPUT":
            o = fn.instruction_output(k)
            stores.setdefault(sources[k][0], []).append((o[0], o[1]))
    # The outputs by argument and element: x_next of a step first, then its signals.
    roots = [
        v for v, _ in sorted(((v, d) for v, ds in stores.items() for d in ds), key=lambda x: x[1])
    ]
    operands = [() if kind == "OUTPUT" else src for kind, src in zip(kinds, sources, strict=True)]
    guarded = guarded_blocks(
        operands,
        depth_first_order(operands, roots),
        {k: {o for o, _ in ds} for k, ds in stores.items()},
        optional_outputs=set(optional_outputs),
        per_call_inputs={k for k, kind in enumerate(kinds)
                         if kind == "INPUT" and fn.instruction_input(k)[0] in shared},
        selects={k for k, kind in enumerate(kinds) if kind == "IF_ELSE_ZERO"},
        negations={k: sources[k][0] for k, kind in enumerate(kinds) if kind == "NOT"},
    )  # fmt: skip
    lines = [f"static int {name}(const double** arg, double** res) {{"]
    if guarded.guarded:

        def test(bit: tuple[str, int]) -> str:  # an output's pointer, or a shared input's value
            what, k = bit
            return (
                f"res[{k}]" if what == "output" else "arg[{}][{}]".format(*fn.instruction_input(k))
            )

        lines.append(f"  const unsigned long long g = {guarded.word(test)};")
    lines += [f"  vd v{k} = LANE_ZERO;" for k in sorted(guarded.declared)]
    for need, values in guarded.blocks:
        pad = "  " if need is None else "    "
        if need is not None:
            lines.append(f"  if (({guarded.mask_literal(need)} >> g) & 1) {{")
        for k in values:
            lines += [pad + line for line in _lane_statement(fn, kinds, sources, k, shared, isa,
                                                             k in guarded.declared)]  # fmt: skip
            for out, nz in stores.get(k, ()):
                store = f"__builtin_memcpy(res[{out}] + {nz * lanes}, &v{k}, sizeof(vd));"
                lines.append(
                    pad + (f"if (res[{out}]) {store}" if out in optional_outputs else store)
                )
        if need is not None:
            lines.append("  }")
    lines += ["  return 0;", "}"]
    return "\n".join(lines)


def _lane_statement(fn: ca.Function, kinds: list[str], sources: list[tuple[int, ...]], k: int,
                    shared: set[int], isa: str, declared: bool) -> list[str]:  # fmt: skip
    """The C that computes instruction ``k`` of ``fn`` into ``v{k}`` (:func:`lane_source`),
    assigned to the variable declared before the blocks if ``declared``, else a constant."""
    spec = ISAS[isa]
    kind, i = kinds[k], fn.instruction_input(k)
    v = [f"v{o}" for o in sources[k]]  # the operands' names
    if kind == "INPUT" and i[0] not in shared:  # the caller's arrays need not be aligned
        copy = f"__builtin_memcpy(&v{k}, arg[{i[0]}] + {i[1] * spec['lanes']}, sizeof(vd));"
        return [copy] if declared else [f"vd v{k};", copy]
    if kind == "INPUT":
        value = f"LANE_ZERO + arg[{i[0]}][{i[1]}]"
    elif kind == "CONST":
        value = f"LANE_ZERO + {_number(fn.instruction_constant(k))}"
    elif kind in ("POW", "CONSTPOW") and _fractional_constant(fn, kinds, sources[k][1]):
        value = f"lane_pow_fraction({v[0]}, {v[1]})"
    elif kind in _VECTOR:
        symbol, arity = _VECTOR[kind]
        value = f"{spec['mvec']}{symbol}({', '.join(v[j] for j in range(arity))})"
    elif kind in _C:
        value = _C[kind].format(a=v[0], b=v[1] if len(v) > 1 else None)
    else:
        raise InputError(f"{fn.name()}: operation {kind} has no lane form")
    return [f"v{k} = {value};" if declared else f"const vd v{k} = {value};"]


class LaneRollout(FixedStepRollout):
    """Fixed-step rollouts of ``lanes`` runs at once, called like a batch of
    :class:`~fivebar_smc.toolbox.codegen.rollout.CompiledRollout` (same inputs, same outputs).

    Parameters
    ----------
    library : Path
        The compiled lanes (from :func:`compile_lanes`).
    isa : str
        The instruction set they were built for, a key of :data:`ISAS`: it sets ``lanes``,
        the runs per instruction (4 with AVX2, 8 with AVX-512), and ``arithmetic``
        (:func:`lane_arithmetic`).
    step, final : casadi.Function
        The scalar step ``(x, t, p, r) -> (x_next, y)`` and ``final_outputs`` they came from.
    times : ndarray, shape (steps + 1,)
        The sample times (s).
    every : int
        Keep every ``every``-th sample.
    """

    backend = "lanes"

    def __init__(self, library: Path, isa: str, step: ca.Function, final: ca.Function,
                 times: np.ndarray, every: int = 1, n_hoisted: int = 0) -> None:  # fmt: skip
        super().__init__(RolloutSizes.of(step, final), times, every)
        self.lanes, self.n_hoisted = ISAS[isa]["lanes"], n_hoisted
        self.arithmetic = lane_arithmetic(isa)
        lib = ctypes.CDLL(str(library))
        self._loop, self._lib, self.library = lib.lanes_loop, lib, library
        self._loop.restype = ctypes.c_int

    def run_lanes(self, x0s: np.ndarray, ps: np.ndarray, ref: np.ndarray, ref_end: np.ndarray,
                  final_only: bool = False, reduction: LaneReduction | None = None,
                  spans: np.ndarray | None = None):  # fmt: skip
        """Up to ``lanes`` runs sharing ``ref``: states ``(runs, nx, kept)`` and outputs
        ``(runs, ny, kept)`` (with ``final_only``, the last sample alone); with a
        ``reduction``, each run's figures ``(runs, 5 + n)`` (``5 + 3 n`` with the spectra)
        and controls ``(runs, n, kept)`` instead (:class:`LaneReduction`), over each run's
        own two error windows ``spans`` ``(runs, 2, 2)``: ``[start, stop)`` kept-sample
        indices, ``(0, 0)`` for a window the run does not have."""
        runs, LANES = np.shape(x0s)[1] if np.ndim(x0s) == 2 else 0, self.lanes
        if not 1 <= runs <= LANES:
            raise InputError(f"run_lanes: {runs} runs; allowed 1 to {LANES}")
        x0s = check_input("x0", x0s, (self.nx, runs))
        ps = check_input("p", ps, (self.n_p, runs))
        ref = check_input("ref", ref, (self.n_w, self.steps))
        ref_end = np.ascontiguousarray(check_input("ref_end", ref_end, (self.n_w_end, 1))).ravel()
        pad = lambda a: np.concatenate([a, np.repeat(a[:, -1:], LANES - runs, 1)], 1)  # noqa: E731
        x0 = np.ascontiguousarray(pad(x0s))  # (nx, LANES): lane-minor rows
        p = np.ascontiguousarray(pad(ps))
        every = self.steps if final_only else self.every
        kept = self.steps // every + 1
        ptr = lambda a: ctypes.c_void_p(a.ctypes.data)  # noqa: E731
        scratch = np.empty((2 * self.nx + self.ny + self.n_p + self.n_hoisted) * LANES)
        if reduction is None:
            xs, ys = np.empty((kept, self.nx, LANES)), np.empty((kept, self.ny, LANES))
            tail = (None, None, ctypes.c_double(0.0), None, None, None)
        else:
            n = reduction.joints
            reduction.check(self.nx, self.ny, kept)
            bounds = _lane_spans(spans, runs, kept, LANES)
            xs, ys = np.empty(0), np.empty((kept, n, LANES))  # ys: the controls only
            acc = np.zeros((5 + n, LANES))
            acc[0], acc[1:5] = kept, -1.0  # valid throughout; no sample in either window yet
            tail = (ptr(reduction.spec), ptr(bounds), ctypes.c_double(reduction.tolerance),
                    ptr(reduction.theta_d), ptr(reduction.p_d), ptr(acc))  # fmt: skip
        status = self._loop(ptr(x0), ptr(p), ptr(self._times), ptr(ref), ptr(ref_end),
                            _INT(self.steps), _INT(self.nx), _INT(self.ny), _INT(self.n_w),
                            _INT(self.n_p), _INT(every), ptr(xs), ptr(ys), ptr(scratch), *tail)  # fmt: skip
        if status:
            raise ComputationError(f"lane rollout returned status {status}")
        if reduction is not None:
            if reduction.window is not None:
                acc = np.concatenate([acc, self._spectra(ys, reduction)])
            return acc.T[:runs], ys.transpose(2, 1, 0)[:runs]
        if final_only:
            xs, ys = xs[-1:], ys[-1:]
        return xs.transpose(2, 1, 0)[:runs], ys.transpose(2, 1, 0)[:runs]

    def _spectra(self, us: np.ndarray, reduction: LaneReduction) -> np.ndarray:
        """Welch's power sums of the controls ``us`` ``(kept, n, LANES)``: from
        ``reduction.first_high`` on, then in all, ``(2 n, LANES)``."""
        n, segment = reduction.joints, len(reduction.window)
        sums = np.zeros((2, n, self.lanes))
        scratch = np.empty((2, segment, self.lanes))
        twiddle = np.empty(segment)
        ptr = lambda a: ctypes.c_void_p(a.ctypes.data)  # noqa: E731
        if self._lib.lanes_spectra(ptr(us), _INT(len(us)), _INT(n), _INT(segment),
                                   ptr(reduction.window), _INT(reduction.first_high),
                                   ptr(sums[0]), ptr(sums[1]), ptr(scratch[0]), ptr(scratch[1]),
                                   ptr(twiddle)):  # fmt: skip
            raise InputError(f"spectra: segment {segment}: allowed a power of two >= 2")
        return sums.reshape(2 * n, self.lanes)

    def batch(self, runs: list, threads: int | None = None, reduce=None, final_only: bool = False,
              reduce_group=None, reduction: LaneReduction | None = None,
              prepare=None) -> list:  # fmt: skip
        """Every ``(x0, p, ref, ref_end)`` of ``runs``, ``lanes`` at a time on a pool of
        threads (the call releases the GIL); consecutive runs that share ``ref`` share lanes.
        Each result is ``(x, y)`` as a scalar rollout gives it (to rounding), passed
        through ``reduce`` if given; or ``reduce_group`` takes what :meth:`run_lanes` returns
        for a whole lane group and returns one result per run (to reduce them with
        whole-array operations): its states ``(runs, nx, kept)`` and outputs
        ``(runs, ny, kept)``, or with a ``reduction`` (the loop then reduces each lane group
        itself) its figures and controls. With a ``reduction`` each run is
        ``(x0, p, ref, ref_end, spans)``: ``spans`` ``(2, 2)`` its own two error windows
        (:meth:`run_lanes`), so runs of different windows (their own disturbance onsets)
        still share lanes.

        With ``prepare``, ``runs`` are anything that ``prepare(group)`` turns into such
        tuples sharing one ``ref``, ``lanes`` at a time, on the worker threads: one group's
        Python preparation overlaps another's rollout."""
        groups, k = [], 0
        while k < len(runs):
            j = k + 1
            while (
                j < len(runs)
                and j - k < self.lanes
                and (prepare is not None or (runs[j][2] is runs[k][2] and runs[j][3] is runs[k][3]))
            ):
                j += 1
            groups.append(runs[k:j])
            k = j

        def task(group: list) -> list:
            group = prepare(group) if prepare is not None else group
            x0s = np.column_stack([g[0] for g in group])
            ps = np.column_stack([g[1] for g in group])
            spans = None if reduction is None else np.array([g[4] for g in group])
            out = self.run_lanes(x0s, ps, group[0][2], group[0][3], final_only, reduction, spans)
            if reduce_group is not None:
                return reduce_group(*out)
            out = list(zip(*out, strict=True))
            return [reduce(o) for o in out] if reduce else out

        k = worker_threads(threads, len(groups))
        if k == 1:
            return [r for g in groups for r in task(g)]
        with ThreadPoolExecutor(k) as pool:
            return [r for part in pool.map(task, groups) for r in part]


@dataclass(frozen=True)
class LaneReduction:
    """What the lanes reduce each run to inside their compiled loop, instead of keeping its
    samples (the sweep's figures, DESIGN §13): the first kept sample that is not valid (a
    state or control not finite, or the singularity measure below ``tolerance``), and over
    the valid samples before it the largest joint error and squared end-effector error in
    each of two windows, and each control's total variation. Every kept sample's control is
    kept too, for its spectrum. The windows are each run's own, given with the run
    (:meth:`LaneRollout.run_lanes` ``spans``): a sweep's runs may differ in their
    disturbance onset, so in where their windows start and end.

    Parameters
    ----------
    joints : int
        Joints ``n``: the state's first ``n`` rows are the angles (rad).
    u_row, p_row, margin_row : int
        First output row of the controls (``n`` rows), of the end-effector position
        (``p_size`` rows) and the row of the singularity measure.
    p_size : int
        Rows of the end-effector position.
    tolerance : float
        Smallest valid singularity measure.
    theta_d : ndarray, shape (kept, joints)
        The desired angles at the kept samples (rad).
    p_d : ndarray, shape (kept, p_size)
        The desired end-effector position there (m).
    window : ndarray, shape (segment,), optional
        With it, each control's Welch spectrum over the whole run is summed too, in
        segments of its length (a power of two) weighted by it: the power from bin
        ``first_high`` on and in all, two more columns per joint of the figures.
    first_high : int
        The first bin of the high-frequency sum.
    """

    joints: int
    u_row: int
    p_row: int
    p_size: int
    margin_row: int
    tolerance: float
    theta_d: np.ndarray
    p_d: np.ndarray
    window: np.ndarray | None = None
    first_high: int = 0
    spec: np.ndarray = field(init=False, repr=False)

    def __post_init__(self) -> None:
        ints = (self.joints, self.u_row, self.p_row, self.p_size, self.margin_row)
        object.__setattr__(self, "spec", np.array(ints, dtype=np.int64))
        object.__setattr__(self, "theta_d", np.ascontiguousarray(self.theta_d, dtype=float))
        object.__setattr__(self, "p_d", np.ascontiguousarray(self.p_d, dtype=float))
        if self.window is not None:
            object.__setattr__(self, "window", np.ascontiguousarray(self.window, dtype=float))

    def check(self, nx: int, ny: int, kept: int) -> None:
        """Refuse rows outside a state of ``nx`` and outputs of ``ny``, or references that
        are not ``kept`` samples long, before the C reads them."""
        rows = max(self.u_row + self.joints, self.p_row + self.p_size, self.margin_row + 1)
        if self.joints > nx or rows > ny or min(self.u_row, self.p_row, self.margin_row) < 0:
            raise InputError(f"reduction rows up to {rows}: allowed {ny} outputs, {nx} states")
        for name, a, width in (("theta_d", self.theta_d, self.joints),
                               ("p_d", self.p_d, self.p_size)):  # fmt: skip
            if a.shape != (kept, width):
                raise InputError(f"reduction {name!r} has shape {a.shape}: allowed {(kept, width)}")
        if self.window is not None:
            segment = len(self.window)
            if segment < 2 or segment & (segment - 1) or segment > kept:
                raise InputError(f"reduction window of {segment} samples: allowed a power of two "
                                 f"from 2 to {kept}")  # fmt: skip
            if not 0 <= self.first_high <= segment // 2 + 1:
                raise InputError(f"reduction first_high={self.first_high}: allowed 0 to "
                                 f"{segment // 2 + 1}")  # fmt: skip


def _lane_spans(spans: np.ndarray | None, runs: int, kept: int, lanes: int) -> np.ndarray:
    """The C's ``bounds`` ``(4, lanes)`` (lane-minor: start and stop of the first window,
    then of the second) of ``runs`` runs' ``spans`` ``(runs, 2, 2)``, the padding lanes
    repeating the last run's; refused before the C reads them where not ``0 <= start <=
    stop <= kept``."""
    if spans is None:
        raise InputError("run_lanes: a reduction needs each run's spans")
    a = np.asarray(spans)
    if a.shape != (runs, 2, 2) or not np.issubdtype(a.dtype, np.integer):
        raise InputError(f"reduction spans of shape {a.shape} ({a.dtype}): allowed "
                         f"{(runs, 2, 2)} whole numbers")  # fmt: skip
    if (a < 0).any() or (a[:, :, 0] > a[:, :, 1]).any() or (a > kept).any():
        raise InputError(f"reduction spans {a.tolist()}: allowed [start, stop) with "
                         f"0 <= start <= stop <= {kept}")  # fmt: skip
    bounds = a.reshape(runs, 4).T
    return np.ascontiguousarray(
        np.concatenate([bounds, np.repeat(bounds[:, -1:], lanes - runs, 1)], 1), dtype=np.int64
    )


def compile_lanes(
    step: ca.Function, final: ca.Function, times: np.ndarray, every: int = 1
) -> LaneRollout | None:
    """The lanes of ``step`` and ``final`` compiled (cached), or None where they cannot run
    (:func:`lane_isa`) or an operation has no lane form."""
    isa = lane_isa()
    if isa is None:
        return None
    spec = ISAS[isa]
    cc = c_compiler()
    flags = (*FLAGS, *spec["flags"])
    identity = compiler_identity(cc, flags)
    key = graph_key((step, final), f"{identity} {isa}", _CODEGEN_SOURCES)
    found = indexed("lanes", key)
    if found is not None:
        entry, meta = found
        return LaneRollout(entry / "lib.so", isa, step, final, times, every,
                           int(meta["n_hoisted"]))  # fmt: skip
    hoisted = lowered(step).hoisted
    try:
        body = "\n\n".join([lane_source(hoisted.step, "lane_step", {1, 3}, isa, frozenset({1})),
                            lane_source(final, "lane_final", {0, 3}, isa),
                            lane_source(hoisted.prepare, "lane_prepare", set(), isa)])  # fmt: skip
    except InputError:
        return None
    config = f"#define LANES {spec['lanes']}\n#define LANE_MVEC_{isa.upper()} 1\n"
    c_key = hashlib.sha256(
        (config + body).encode() + DRIVER.read_bytes() + identity.encode()
    ).hexdigest()[:20]

    def build(folder: Path) -> None:
        with tempfile.TemporaryDirectory() as tmp:
            for name, text in (("lanes_config.h", config), ("lanes.c", body)):
                (Path(tmp) / name).write_text(text)
                shutil.copy(Path(tmp) / name, folder / name)  # kept for readers; never edited
            shutil.copy(DRIVER, Path(tmp) / "lanes_driver.c")
            compile_shared(Path(tmp) / "lanes_driver.c", folder / "lib.so", flags,
                           (f"-L{_libmvec()}", "-l:libmvec.so.1"))  # fmt: skip

    entry, _ = cached_build("lanes", c_key, build)
    add_to_index("lanes", key, entry, n_hoisted=hoisted.n_hoisted)
    return LaneRollout(entry / "lib.so", isa, step, final, times, every, hoisted.n_hoisted)
