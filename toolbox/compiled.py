"""Compiled closed-loop rollouts: CasADi-generated C, compiled once, cached, loaded back.

The whole-horizon rollout function ``(x0, p) -> x`` (RK4 steps in a ``mapaccum``)
is written to C by CasADi's code generator, compiled with the system C compiler
(``-O2``, no fast-math, so results are bit-for-bit those of the CasADi virtual
machine) and loaded with ``casadi.external``. Libraries are cached under the
toolbox cache, keyed by a hash of the generated C source, the compiler and its
flags; a stale or corrupt entry is rebuilt (see :mod:`toolbox.cache`). Without a
C compiler the virtual machine is used, and a warning says so once.
"""

from __future__ import annotations

import hashlib
import shutil
import tempfile
import warnings
from pathlib import Path

import casadi as ca

from toolbox.c_export import c_compiler, compile_shared
from toolbox.cache import cached_build
from toolbox.errors import ComputationError

FLAGS = ("-O2",)
_warned = False


class CompilerMissingWarning(UserWarning):
    """No C compiler: rollouts run in CasADi's virtual machine (slower, same results)."""


def compile_function(fn: ca.Function) -> ca.Function:
    """``fn`` compiled to a shared library (cached), or ``fn`` itself without a compiler.

    Parameters
    ----------
    fn : casadi.Function
        Any CasADi function (SX or MX, with maps and mapaccums).

    Returns
    -------
    casadi.Function
        An ``external`` function with the same inputs and outputs.
    """
    global _warned
    cc = c_compiler()
    if cc is None:
        if not _warned:
            warnings.warn(
                "no C compiler found (set CC, or install cc/gcc/clang): rollouts run in CasADi's "
                "virtual machine",
                CompilerMissingWarning,
                stacklevel=2,
            )
            _warned = True
        return fn
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{fn.name()}.c", {"with_header": False})
        gen.add(fn)
        gen.generate(tmp + "/")
        source = Path(tmp) / f"{fn.name()}.c"
        identity = f"{shutil.which(cc)} {' '.join(FLAGS)} casadi {ca.__version__}".encode()
        key = hashlib.sha256(source.read_bytes() + identity).hexdigest()[:20]

        def build(folder: Path) -> None:
            compile_shared(source, folder / "lib.so", FLAGS)

        entry, _ = cached_build(f"rollout-{fn.name()}", key, build)
        try:
            return ca.external(fn.name(), str(entry / "lib.so"))
        except RuntimeError as exc:  # a library that will not load is rebuilt once
            entry, _ = cached_build(f"rollout-{fn.name()}", key, build, force=True)
            try:
                return ca.external(fn.name(), str(entry / "lib.so"))
            except RuntimeError:
                raise ComputationError(f"compiled rollout {entry} does not load: {exc}") from None
