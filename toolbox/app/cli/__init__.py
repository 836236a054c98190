"""The ``fivebar-smc`` command line (DESIGN §8).

Every subcommand takes ``--help``. Bad input prints one line naming the value
and what is allowed, and exits 2; a failed computation exits 1 (DESIGN §9).

Each family of commands is a module with its ``_cmd_*`` functions and an ``add_parsers``
that defines their options; here they are assembled and run. The commands import what
they compute with inside their functions, so ``--help`` loads none of it.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import signal
import sys
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path

from ...errors import FivebarError
from ...storage.atomic import check_output_folder
from . import analysis, cache, derivation, reports, simulation, studies
from .arguments import _join_signed_values, _list_in_order, _Parser
from .deferred_import import defer_import

#: The commands in the order ``--help`` lists them: the user's workflow.
COMMANDS = ("derive", "report", "dynamics", "simulate", "analyze", "sweep", "tune", "export",
            "bench", "cache")  # fmt: skip


#: The first line of ``fivebar-smc --help`` under its usage.
DESCRIPTION = (
    "Sliding-mode control toolbox: the paper's five-bar parallel manipulator, or a "
    "mechanism of your own."
)

#: The family of commands each command belongs to (the module that defines its options).
FAMILIES = {"derive": derivation, "dynamics": derivation, "export": derivation,
            "simulate": simulation, "analyze": analysis, "sweep": studies, "tune": studies,
            "report": reports, "bench": reports, "cache": cache}  # fmt: skip


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    """The argument parser of ``fivebar-smc``.

    Parameters
    ----------
    command : str, optional
        A name of :data:`COMMANDS`: only its family's subcommands are defined (what a run of
        that command reads; the others' options are not built). Default: every command.

    Returns
    -------
    argparse.ArgumentParser
        With one subcommand per name of :data:`COMMANDS` (or of ``command``'s family); a
        parsed command's ``run`` is the function that runs it and ``writes`` what it writes
        into ``--out``.
    """
    parser, sub = _root_parser()
    if command in FAMILIES:
        FAMILIES[command].add_parsers(sub)
        return parser
    for family in (derivation, simulation, analysis, studies, reports, cache):
        family.add_parsers(sub)
    _list_in_order(sub, COMMANDS)
    return parser


def _root_parser() -> tuple[argparse.ArgumentParser, argparse._SubParsersAction]:
    """``fivebar-smc``'s parser and its (still empty) subcommands."""
    parser = _Parser(prog="fivebar-smc", description=DESCRIPTION)
    return parser, parser.add_subparsers(dest="command", required=True, parser_class=_Parser)


def _command_list() -> argparse.ArgumentParser:
    """The parser of ``fivebar-smc`` with the commands' names and lines but none of their
    options: what ``fivebar-smc --help`` prints (the same text as :func:`build_parser`'s),
    without importing what the options list (controllers, integrators)."""
    parser, sub = _root_parser()
    lines = {name: line for family in set(FAMILIES.values()) for name, line in family.HELP.items()}
    for name in COMMANDS:
        sub.add_parser(name, help=lines[name])
    return parser


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    return f"fivebar-smc: warning: {message}\n"


@contextlib.contextmanager
def _one_line_warnings() -> Iterator[None]:
    """Warnings as one line each (``fivebar-smc: warning: ...``) while a command runs, each
    said once: Python shows a warning once per place in the code, and a cold run that builds
    its model where a warm one reads it from its plan says the same thing from two places.
    The format and the display are put back afterwards, since a caller of :func:`main` (a
    test, a notebook) keeps its own."""
    before_format, before_show = warnings.formatwarning, warnings.showwarning
    said: set[tuple[type, str]] = set()

    def show_once(message, category, filename, lineno, file=None, line=None) -> None:
        if (category, str(message)) in said:
            return
        said.add((category, str(message)))
        before_show(message, category, filename, lineno, file, line)

    warnings.formatwarning, warnings.showwarning = _one_line_warning, show_once
    try:
        yield
    finally:
        warnings.formatwarning, warnings.showwarning = before_format, before_show


def _made_by(args: argparse.Namespace) -> str:
    """The command as :func:`~fivebar_smc.toolbox.storage.outputs.written_by` names its files."""
    controller = args.command == "export" and getattr(args, "controller", None) is not None
    return "export --controller" if controller else args.command


def _run(args: argparse.Namespace) -> int:
    """Run the parsed command; an error is one line on stderr and its exit code."""
    try:
        if getattr(args, "out", None):  # every writing command: checked before any computation
            writes = getattr(args, "writes", ())
            writes = writes(args) if callable(writes) else writes  # what these options write
            check_output_folder(Path(args.out), writes, _made_by(args))
        return args.run(args)
    except FivebarError as exc:
        print(f"fivebar-smc {args.command}: error: {exc}", file=sys.stderr)
        return exc.exit_code
    except KeyboardInterrupt:
        print(f"fivebar-smc {args.command}: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if os.environ.get("FIVEBAR_SMC_DEBUG"):
            raise
        print(
            f"fivebar-smc {args.command}: internal error: {type(exc).__name__}: {exc} "
            "(set FIVEBAR_SMC_DEBUG=1 for the traceback)",
            file=sys.stderr,
        )
        return 1


def _one_blas_thread() -> None:
    """As a program, before NumPy loads: OpenBLAS on one thread, unless the user set it.

    The commands compute in compiled code and in threads of their own; NumPy's BLAS has no
    work worth a thread, yet its idle threads spin on the other cores once started (0.11 s of
    CPU in a warm 0.33 s ``simulate``, for no time gained). Worker processes inherit it.
    """
    if "numpy" not in sys.modules:
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after the program's name (default ``sys.argv[1:]``: run as a program).

    Returns
    -------
    int
        0 done, 1 a failed computation, 2 bad input, 130 interrupted (DESIGN §9). argparse's
        own errors and ``--help`` exit by ``SystemExit`` (2 and 0).
    """
    if argv is None:
        _one_blas_thread()
        # A warm run needs none of CasADi: it is loaded where a command first builds.
        defer_import("casadi")
    if argv is None and hasattr(signal, "SIGPIPE"):
        # As a command in a pipe (`... | head`): end quietly when the reader stops reading.
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    argv = _join_signed_values(list(sys.argv[1:] if argv is None else argv))
    # A command named first builds its own family's options alone; anything else (--help,
    # a typo, nothing) needs only the list of commands, whose options are not built.
    parser = build_parser(argv[0]) if argv and argv[0] in FAMILIES else _command_list()
    args = parser.parse_args(argv)
    with _one_line_warnings():
        return _run(args)


__all__ = ["COMMANDS", "FAMILIES", "build_parser", "main"]
