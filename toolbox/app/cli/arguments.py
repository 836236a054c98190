"""What every command family shares: the parser, the argparse types, the options several
commands take, the controller those options name, and the line naming a default path."""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Callable, Sequence


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block) and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(2)


def _numbers(flag: str) -> Callable[[str], tuple[float, ...]]:
    """An argparse type: one or more finite comma-separated numbers (their count is checked
    against the mechanism's joints by the command)."""

    def parse(text: str) -> tuple[float, ...]:
        try:
            values = tuple(float(x) for x in text.split(","))
        except ValueError:
            values = ()
        if not values or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(
                f"{text!r}: needs finite comma-separated numbers, one per actuated joint, "
                f"e.g. {flag} 2.46,0.68"
            )
        return values

    return parse


def _positive(flag: str) -> Callable[[str], float]:
    """An argparse type: a finite number > 0, refused naming the value."""

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            v = float("nan")
        if not math.isfinite(v) or v <= 0:
            raise argparse.ArgumentTypeError(
                f"{text!r}: needs a finite number > 0, e.g. {flag} 0.9"
            )
        return v

    return parse


def _whole(flag: str, minimum: int = 1, example: int = 5) -> Callable[[str], int]:
    """An argparse type: a whole number >= ``minimum``, refused naming the value."""

    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            v = minimum - 1
        if v < minimum:
            raise argparse.ArgumentTypeError(
                f"{text!r}: needs a whole number >= {minimum}, e.g. {flag} {example}"
            )
        return v

    return parse


#: Flags whose value may start with a minus sign (a negative first component, e.g.
#: ``--theta -1.2,0.7``, or a window's start, ``--window -1:0.5``), which argparse would take
#: for an option.
_SIGNED_VALUE_FLAGS = ("--theta", "--dtheta", "--set", "--onset", "--window")


def _join_signed_values(argv: list[str]) -> list[str]:
    """``[--theta, -1.2,0.7]`` -> ``[--theta=-1.2,0.7]``, so argparse reads it as a value."""
    out: list[str] = []
    i = 0
    while i < len(argv):
        if (
            argv[i] in _SIGNED_VALUE_FLAGS
            and i + 1 < len(argv)
            and argv[i + 1][:1] == "-"
            and (argv[i + 1][1:2].isdigit() or argv[i + 1][1:2] == ".")
        ):
            out.append(f"{argv[i]}={argv[i + 1]}")
            i += 2
        else:
            out.append(argv[i])
            i += 1
    return out


def _list_in_order(sub: argparse._SubParsersAction, names: Sequence[str]) -> None:
    """List the subcommands in ``--help`` in ``names``' order (the user's workflow), not in
    the order their families added them (the code's grouping).

    argparse lists them as added and has no public way to reorder, so its two records of
    them (the choices and the help lines) are sorted here. Every command must be named once:
    a command added but not placed is a mistake caught the first time ``--help`` is built.
    """
    if sorted(sub.choices) != sorted(names):
        raise AssertionError(f"commands {sorted(sub.choices)} listed as {sorted(names)}")
    parsers = dict(sub.choices)
    sub.choices.clear()  # the same dict as argparse's name -> parser map: reordered in place
    sub.choices.update((name, parsers[name]) for name in names)
    sub._choices_actions.sort(key=lambda action: names.index(action.dest))


#: The mechanisms ``--mechanism`` takes (dynamics, simulate, export).
MECHANISM_HELP = ("five-bar (default), two-link-arm, three-link-arm, four-bar, or a "
                  "description FILE.toml (docs/mechanisms.md)")  # fmt: skip


def _add_json(p: argparse.ArgumentParser) -> None:
    """``--json``, the last option of every command."""
    p.add_argument("--json", action="store_true", help="print a JSON object and nothing else")


def _controller_of(args: argparse.Namespace, default: dict | None = None):
    """The controller of ``--controller``, ``--surface`` and ``--set`` (``surface=`` included),
    or, without ``--controller``, the scenario's ``[controller]`` table (``default``: its
    ``name`` and parameters, which ``--set`` overrides)."""
    from ...controllers import controller_classes, make_controller, parse_settings
    from ...errors import InputError

    base = dict(default or {})
    from_scenario = base.pop("name", None)
    name = args.controller or from_scenario
    if name is None:
        raise InputError("--controller NAME (or --from FILE, or a [controller] table in the "
                         "scenario file) is needed")  # fmt: skip
    if args.controller is None:  # named by the scenario file: imports only what the user allows
        controller_classes(name, getattr(args, "allow_import", ()))
    if args.controller and args.controller != from_scenario:
        base = {}  # another controller than the scenario's: its parameters do not apply
    settings = {**base, **(parse_settings(name, args.set) if args.set else {})}
    surface = settings.pop("surface", None)
    if surface is not None and args.surface is not None and surface != args.surface:
        raise InputError(f"--surface {args.surface} and --set surface={surface} disagree")
    return make_controller(name, surface=args.surface or surface, **settings)


def _add_reach_threshold(p: argparse.ArgumentParser) -> None:
    """``--reach-threshold``, the same for a run (simulate) and a saved one (analyze)."""
    from fivebar_smc.analysis.reaching import REACH_THRESHOLD

    p.add_argument("--reach-threshold", type=_positive("--reach-threshold"), default=REACH_THRESHOLD,
                   metavar="EPS", help=f"band |s| <= EPS for the reaching times (default {REACH_THRESHOLD:g}); "
                   "the Lyapunov threshold is n EPS^2 / 2")  # fmt: skip


def add_controller_option(p: argparse.ArgumentParser, what: str, *, required: bool = False) -> None:
    """``--controller``, the same for every command that takes one: a built-in name, an
    entry point's name or a user's ``package.module:Class`` (docs/controllers.md), checked
    when the command runs (exit 2 naming it and what is allowed).

    Parameters
    ----------
    p : argparse.ArgumentParser
        The command's parser.
    what : str
        What the command does with the law (the start of the help line).
    required : bool
        Whether the command needs one.
    """
    from ...controllers import CONTROLLERS

    p.add_argument("--controller", required=required, metavar="NAME|package.module:Class",
                   help=f"{what}: {', '.join(CONTROLLERS)}, or a user's controller "
                        "(docs/controllers.md)")  # fmt: skip


def print_path_note(scenario) -> None:
    """The line naming the default path a run or a study followed, where ``scenario`` gives
    none of its own for a mechanism other than the five-bar
    (:func:`~fivebar_smc.toolbox.sim.run_setup.default_path_note`); nothing otherwise."""
    from ...sim.run_setup import default_path_note

    note = default_path_note(scenario)
    if note:
        print(f"  path      {note}")
