"""The ``fivebar-smc`` command line (DESIGN §8).

Every subcommand takes ``--help``. Bad input prints one line naming the value
and what is allowed, and exits 2; a failed computation exits 1 (DESIGN §9).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from collections.abc import Sequence
from pathlib import Path

from toolbox.errors import FivebarError


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors (no usage block) and exit code 2."""

    def error(self, message: str) -> None:  # type: ignore[override]
        sys.stderr.write(f"{self.prog}: error: {message} (see {self.prog} --help)\n")
        raise SystemExit(2)


def _pair(flag: str):
    def parse(text: str) -> tuple[float, float]:
        parts = text.split(",")
        try:
            values = tuple(float(x) for x in parts)
        except ValueError:
            values = ()
        if len(values) != 2 or not all(math.isfinite(v) for v in values):
            raise argparse.ArgumentTypeError(
                f"{text!r}: needs two finite comma-separated numbers, e.g. {flag} 2.46,0.68"
            )
        return values  # type: ignore[return-value]

    return parse


def _positive(flag: str):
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


def _cmd_derive(args: argparse.Namespace) -> int:
    from toolbox.derivation_report import derive

    result = derive(Path(args.out), force=args.force)
    failed = _failed_checks(result["checks"])
    if args.json:
        print(json.dumps({"report": result["path"], "seconds": result["seconds"],
                          "checks": result["checks"], "failed_checks": failed}))  # fmt: skip
    else:
        how = (
            f"derivation {'derived' if result['functions_built'] else 'from cache'}, "
            f"checks {'run' if result['checks_built'] else 'from cache'}"
        )
        print(f"wrote {result['path']} in {result['seconds']:.2f} s ({how})")
        print("all checks pass" if not failed else f"FAILED checks: {', '.join(failed)}")
    return 1 if failed else 0


def _failed_checks(checks: dict) -> list[str]:
    from toolbox.checks import verdicts

    return [v.name for v in verdicts(checks) if v.passed is False]


def _cmd_dynamics(args: argparse.Namespace) -> int:
    from toolbox.five_bar_model import FiveBarModel
    from toolbox.parameters import FiveBarParameters

    model = FiveBarModel(FiveBarParameters().with_com_scale(args.r_scale))
    out = model.dynamics(args.theta, args.dtheta)
    if args.json:
        print(json.dumps(out))
    else:
        print(f"theta   = {out['theta']} rad, dtheta = {out['dtheta']} rad/s")
        print(f"P       = {out['P']} m, passive (theta12, theta22) = {out['passive']} rad")
        print(f"M_a     = {out['M']} kg m^2")
        print(f"C_a     = {out['C']} kg m^2/s")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from toolbox.c_export import export_c
    from toolbox.five_bar_model import load_functions

    files = export_c(load_functions(), Path(args.out))
    if args.json:
        print(json.dumps({"out": str(args.out), "files": [str(f) for f in files]}))
    else:
        print(f"wrote {len(files)} files to {args.out}: " + ", ".join(f.name for f in files))
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from toolbox.bench import bench_derivation

    figures = bench_derivation(repeats=args.repeats)
    if args.json:
        print(json.dumps(figures))
    else:
        for line in figures["lines"]:
            print(line)
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``fivebar-smc``."""
    parser = _Parser(
        prog="fivebar-smc",
        description="Sliding-mode control toolbox for the five-bar parallel manipulator.",
    )
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)

    p = sub.add_parser(
        "derive", help="derive (or load) the dynamics, run the checks, write reports/derivation.md"
    )
    p.add_argument("--out", default="reports", help="folder of the report (default: reports)")
    p.add_argument(
        "--force", action="store_true", help="re-derive and re-check, ignoring the cache"
    )
    p.add_argument("--json", action="store_true", help="print a JSON object and nothing else")
    p.set_defaults(run=_cmd_derive)

    p = sub.add_parser("dynamics", help="M_a, C_a, P and passive angles at one configuration")
    p.add_argument("--theta", required=True, type=_pair("--theta"), metavar="T11,T21",
                   help="actuated angles (rad), absolute, counter-clockwise from +x")  # fmt: skip
    p.add_argument("--dtheta", default=(0.0, 0.0), type=_pair("--dtheta"), metavar="W11,W21",
                   help="actuated rates (rad/s), default 0,0")  # fmt: skip
    p.add_argument("--r-scale", default=1.0, type=_positive("--r-scale"), metavar="S",
                   help="scale of every centre-of-mass distance (0.9: the controllers' model)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print a JSON object and nothing else")
    p.set_defaults(run=_cmd_dynamics)

    p = sub.add_parser("export", help="write C source and header of the dynamics functions")
    p.add_argument("--out", required=True, help="folder to write (replaced atomically)")
    p.add_argument("--json", action="store_true", help="print a JSON object and nothing else")
    p.set_defaults(run=_cmd_export)

    p = sub.add_parser("bench", help="benchmarks that print figures (not timed tests)")
    p.add_argument("target", nargs="?", default="derivation", choices=["derivation"],
                   help="what to benchmark (default: derivation)")  # fmt: skip
    p.add_argument("--repeats", default=5, type=int, help="repeats of each timing (median)")
    p.add_argument("--json", action="store_true", help="print a JSON object and nothing else")
    p.set_defaults(run=_cmd_bench)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    args = build_parser().parse_args(argv)
    try:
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


if __name__ == "__main__":
    sys.exit(main())
