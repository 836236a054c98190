"""``report`` and ``bench``: the paper's reproduction written to ``reports/``, and the
benchmarks that print figures."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .arguments import _add_json, _positive, _whole

#: Each command's line in ``fivebar-smc --help`` (listed there without building its options).
HELP = {
    "report": "the main job: run the paper's experiment, analyse, write reports/",
    "bench": "benchmarks that print figures (not timed tests)",
}


def _cmd_report(args: argparse.Namespace) -> int:
    from ..progress import stderr_progress
    from ..reproduction import build_report

    result = build_report(Path(args.out), duration=args.duration,
                          progress=stderr_progress("report", args.quiet))  # fmt: skip
    if args.json:
        print(json.dumps(result))
    else:
        what = "wrote" if result["written"] else "unchanged (not rewritten):"
        changed, n = result["figures_changed"], len(result["figures"])
        if not changed:
            figures = f"{n} figures unchanged"
        elif len(changed) < n:
            figures = f"{len(changed)} of {n} figures new or changed ({', '.join(changed)})"
        else:
            figures = f"{n} figures written"
        print(f"{what} {result['path']}; {figures}; in {result['seconds']:.1f} s")
        print(f"  MuJoCo comparison: {result['mujoco_recomputed']} run(s) recomputed, the others "
              "read from the cache")  # fmt: skip
        n = result["tuning_recomputed"]
        print(f"  tuned comparison: {n} tuning run(s) recomputed, the others read from the cache")
        print(f"  readings of the paper's units: {result['readings_recomputed']} run(s) recomputed, "
              "the others read from the cache")  # fmt: skip
        print(f"  beyond the five-bar: {result['beyond_recomputed']} run(s) recomputed, the others "
              "read from the cache")  # fmt: skip
        print(f"  beyond the five-bar, sweeps and tunings: {result['beyond_sweeps_recomputed']} "
              f"sweep(s) and {result['beyond_tuning_recomputed']} tuning run(s) recomputed, the "
              "others read from the cache")  # fmt: skip
        print(f"  long horizons: {result['long_horizons_recomputed']} row(s) recomputed, the "
              "others read from the cache")  # fmt: skip
        print(f"  toward the real robot: {result['robot_recomputed']} group(s) of runs recomputed, "
              "the others read from the cache")  # fmt: skip
        print(f"  figures: {len(result['figures_drawn'])} drawn, the others copied from the cache")
        for c in result["claims"]:
            print(f"  {c['claim']}\n      -> {c['verdict']}")
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    if args.page:  # its markers checked first: a bad page costs neither a bench nor its imports
        from ..bench_page import read_page

        read_page(Path(args.page), args.target)
    from ..bench import bench_derivation, bench_paths, bench_peers, bench_robot, bench_simulation
    from ..call_trace import bench_layout
    from ..progress import stderr_progress
    from . import main

    if args.target == "layout":  # a count, not a timing: no repeats, no progress
        figures = bench_layout(main)
    elif args.target == "mechanisms":
        from ..mechanism_bench import bench_mechanisms

        progress = stderr_progress("bench mechanisms", args.quiet)
        figures = bench_mechanisms(args.repeats or 5, progress=progress)
    elif args.target == "cli":
        from ..command_bench import bench_cli

        progress = stderr_progress("bench cli", args.quiet)
        figures = bench_cli(args.repeats or 7, every=args.all, progress=progress)
    else:
        run = {"paths": bench_paths, "derivation": bench_derivation, "simulation": bench_simulation,
               "robot": bench_robot, "peers": bench_peers}[args.target]  # fmt: skip
        progress = stderr_progress(f"bench {args.target}", args.quiet)
        figures = run(args.repeats, progress=progress) if args.repeats else run(progress=progress)
    if args.page:
        from ..bench_page import write_section

        write_section(Path(args.page), args.target, figures["lines"], _bench_command(args))
    if args.json:
        print(json.dumps(figures))
    else:
        for line in figures["lines"]:
            print(line)
        if args.page:
            print(f"wrote these figures into {args.page} (its 'bench {args.target}' section)")
    return 0


def _bench_command(args: argparse.Namespace) -> str:
    """The bench command that ran, as a user types it (without ``--page``, ``--quiet`` and
    ``--json``, which do not change the figures)."""
    words = ["fivebar-smc", "bench", args.target]
    if args.repeats:
        words += ["--repeats", str(args.repeats)]
    if args.all:
        words.append("--all")
    return " ".join(words)


def _add_report(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("report", help=HELP["report"])
    p.add_argument("--out", default="reports", help="folder of the reports (default: reports)")
    p.add_argument(
        "--duration",
        type=_positive("--duration"),
        metavar="S",
        help="horizon of every run (default 10 s)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    _add_json(p)
    p.set_defaults(run=_cmd_report, writes=("reproduction.md", "derivation.md", "figures/"))


def _add_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help=HELP["bench"])
    p.add_argument("target", nargs="?", default="paths",
                   choices=["paths", "derivation", "simulation", "robot", "peers", "layout", "cli",
                            "mechanisms"],
                   help="paths (default): one simulation by every path (DESIGN §8), and robot's "
                        "figures; derivation; simulation: every controller; robot: sampled-data "
                        "runs against the continuous one, and the exported C controller's step; "
                        "peers: ours against numba and JAX ports (pip install '.[bench]'); "
                        "layout: the files and re-entries of one warm simulate call; cli: the "
                        "commands a user waits for, as whole processes; mechanisms: a run, a "
                        "1000-run sweep and a 600-simulation tuning on the 3R arm and the four-bar "
                        "(issue 25's targets)")  # fmt: skip
    p.add_argument(
        "--repeats",
        default=None,
        type=_whole("--repeats"),
        help="repeats of each timing (median; default 11 for paths, 7 for cli, 5 otherwise)",
    )
    p.add_argument("--all", action="store_true",
                   help="cli: also the report (warm and cold) and the test commands (minutes)")  # fmt: skip
    p.add_argument("--page", metavar="FILE.md", default=None,
                   help="also write the printed figures into FILE.md between its lines "
                        "'<!-- bench TARGET: start -->' and '<!-- bench TARGET: end -->' "
                        "(e.g. docs/benchmarks.md); a page without them is refused")  # fmt: skip
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    _add_json(p)
    p.set_defaults(run=_cmd_bench)


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``report`` and ``bench`` to the subcommands ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        What ``add_subparsers`` returned for ``fivebar-smc``.
    """
    _add_report(sub)
    _add_bench(sub)
