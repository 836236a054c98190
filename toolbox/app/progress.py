"""Progress of long commands, as ``command [k/N] what (at t s)`` lines on stderr.

Library functions that take long (``build_report``, ``derive``, the bench) accept
``progress``, a callable ``(k, n, what)`` called as stage ``k`` of ``n`` starts;
the CLI passes :func:`stderr_progress`, whose line says when the stage starts, in seconds
since the command's (a stage's length is the next line's time less its own). Nothing goes
to stdout, so ``--json`` output stays one object.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable

#: ``(k, n, what)``: stage ``k`` of ``n`` starts, described by ``what``.
ProgressFn = Callable[[int, int, str], None]


def stderr_progress(command: str, quiet: bool = False) -> ProgressFn:
    """A progress callable that writes ``command [k/n] what (at t s)`` lines to stderr, ``t``
    the seconds since it was made as stage ``k`` starts.

    Parameters
    ----------
    command : str
        Prefix of every line, e.g. ``"report"``.
    quiet : bool
        Write nothing.
    """
    start = time.perf_counter()

    def report(k: int, n: int, what: str) -> None:
        if not quiet:
            elapsed = time.perf_counter() - start
            sys.stderr.write(f"{command} [{k}/{n}] {what} (at {elapsed:.1f} s)\n")
            sys.stderr.flush()

    return report


def no_progress(k: int, n: int, what: str) -> None:
    """The default ``progress``: say nothing."""
