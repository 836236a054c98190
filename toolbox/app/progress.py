"""Progress of long commands, as ``command [k/N] what (elapsed)`` lines on stderr.

Library functions that take long (``build_report``, ``derive``, the bench) accept
``progress``, a callable ``(k, n, what)`` called as stage ``k`` of ``n`` starts;
the CLI passes :func:`stderr_progress`. Nothing goes to stdout, so ``--json``
output stays one object.
"""

from __future__ import annotations

import contextlib
import sys
import threading
import time
from collections.abc import Callable, Iterator

#: ``(k, n, what)``: stage ``k`` of ``n`` starts, described by ``what``.
ProgressFn = Callable[[int, int, str], None]


def stderr_progress(command: str, quiet: bool = False) -> ProgressFn:
    """A progress callable that writes ``command [k/n] what (t s)`` lines to stderr.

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
            sys.stderr.write(f"{command} [{k}/{n}] {what} ({elapsed:.1f} s)\n")
            sys.stderr.flush()

    return report


def no_progress(k: int, n: int, what: str) -> None:
    """The default ``progress``: say nothing."""


@contextlib.contextmanager
def said_if_slow(line: str, after_s: float) -> Iterator[None]:
    """Write ``line`` to stderr once, if the block is still running after ``after_s`` s.

    For a step that is quick when its build is cached and long when it is not (a first run
    of a new description derives and compiles its code), where the command cannot tell
    beforehand which it will be: a silent minute reads as a hang.
    """
    timer = threading.Timer(after_s, lambda: (sys.stderr.write(line + "\n"), sys.stderr.flush()))
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()
