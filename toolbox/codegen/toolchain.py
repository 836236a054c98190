"""The system's C compiler: finding it and building a shared library with it; keeping what
native code (a compiled library, SUNDIALS inside CasADi) prints off the user's terminal; and
CasADi's version, which what it generates is keyed by."""

from __future__ import annotations

import contextlib
import functools
import io
import os
import shutil
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import casadi as ca

from ..errors import ComputationError
from ..storage.provenance import package_version


def casadi_version() -> str:
    """CasADi's version: the name of its dist-info folder says it, the same string as its
    ``__version__``, without loading CasADi (a warm command never does, DESIGN §8); its
    ``__version__`` where no such folder is on the path."""
    return package_version("casadi") or ca.__version__


def c_compiler() -> str | None:
    """The C compiler to use: ``$CC``, else ``cc``/``gcc``/``clang`` on the PATH, else None."""
    for cand in (os.environ.get("CC"), "cc", "gcc", "clang"):
        if cand and shutil.which(cand):
            return cand
    return None


@functools.cache
def cpu_features() -> frozenset[str]:
    """The CPU's feature flags as Linux lists them (``avx2``, ``fma`` ...); empty where
    ``/proc/cpuinfo`` cannot be read (another OS: the builds then assume none)."""
    try:
        return frozenset(Path("/proc/cpuinfo").read_text().split())
    except OSError:
        return frozenset()


def compile_shared(
    source: Path, library: Path, flags: tuple[str, ...] = ("-O2",), libraries: tuple[str, ...] = ()
) -> Path:
    """Compile ``source`` into the shared library ``library``, linked with ``-lm`` and
    ``libraries`` (after the source, where linkers look for them).

    Raises
    ------
    ComputationError
        No C compiler is found, or it fails (its message is included).
    """
    cc = c_compiler()
    if cc is None:
        raise ComputationError("no C compiler found (set CC, or install cc/gcc/clang)")
    cmd = [cc, *flags, "-fPIC", "-shared", str(source), "-o", str(library), "-lm", *libraries]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise ComputationError(f"{' '.join(cmd)} failed: {done.stderr.strip()[:2000]}")
    return library


@contextlib.contextmanager
def native_stderr_captured() -> Iterator[None]:
    """Keep what native code writes to the process's stderr (file descriptor 2) from the
    user's terminal while inside; the failure itself reaches the caller as an exception."""
    with contextlib.redirect_stderr(io.StringIO()):  # CasADi prints through Python's sys.stderr
        try:
            saved = os.dup(2)
        except OSError:  # no stderr to protect
            yield
            return
        with tempfile.TemporaryFile() as sink:  # and native code straight to the descriptor
            os.dup2(sink.fileno(), 2)
            try:
                yield
            finally:
                os.dup2(saved, 2)
                os.close(saved)
