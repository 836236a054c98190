"""A CasADi function compiled to C and loaded back as a CasADi function (cached on disk).

CasADi's virtual machine evaluates an expression graph one instruction at a time; the same
graph as generated C runs several times faster. :func:`compiled` generates the C of a
function, compiles it once with the system's compiler (the entry is keyed by the generated
C and the compiler, :func:`~fivebar_smc.toolbox.codegen.rollout.compiler_identity`) and
loads it with ``casadi.external``: a function with the same inputs and outputs, which
``map`` and calls use as they use the original. Without a C compiler the original is
returned.
"""

from __future__ import annotations

import hashlib
import tempfile
from pathlib import Path

import casadi as ca

from ..storage.cache import cached_build
from ..storage.memo import by_identity, memo
from .rollout import compiler_identity
from .toolchain import c_compiler, compile_shared

#: Flags of the compiled functions: no contraction into fused multiply-adds (so the values
#: are the virtual machine's, to the bit: tested), the symbols CasADi looks up kept visible,
#: and -O1, whose build of a large path (a numeric inverse kinematics and its derivatives)
#: takes a third of -O2's for nearly the same speed.
FLAGS = ("-O1", "-fno-math-errno", "-ffp-contract=off")
_COMPILED = memo("functions compiled to C and loaded back", 32)


def compiled(fn: ca.Function) -> ca.Function:
    """``fn`` as compiled C, loaded back (``fn`` itself where no C compiler is found).

    Parameters
    ----------
    fn : casadi.Function
        An SX or MX function that CasADi can generate C for.

    Returns
    -------
    casadi.Function
        Called like ``fn``, with the same values (tested against the virtual machine);
        ``fn`` itself where CasADi cannot generate its C.
    """
    cc = c_compiler()
    if cc is None:
        return fn
    return by_identity(_COMPILED, fn, (cc,), lambda: _load(fn, cc))


def _load(fn: ca.Function, cc: str) -> ca.Function:
    name = fn.name()
    with tempfile.TemporaryDirectory() as tmp:
        gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
        try:
            gen.add(fn)
            gen.generate(tmp + "/")
        except RuntimeError:  # a function CasADi cannot write as C runs in its virtual machine
            return fn
        source = Path(tmp) / f"{name}.c"
        text = source.read_bytes()
        key = hashlib.sha256(text + compiler_identity(cc, FLAGS).encode()).hexdigest()[:20]

        def build(folder: Path) -> None:
            (folder / source.name).write_bytes(text)  # kept for readers; never edited
            compile_shared(source, folder / "lib.so", FLAGS)

        entry, _ = cached_build("function", key, build)
    return ca.external(name, str(entry / "lib.so"))
