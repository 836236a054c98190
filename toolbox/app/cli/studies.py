"""``sweep`` and ``tune``: many runs of one controller, over the scenario's uncertainty or
over its gains."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .arguments import (
    _add_json,
    _controller_of,
    _positive,
    _whole,
    add_controller_option,
    print_path_note,
)

#: Each command's line in ``fivebar-smc --help`` (listed there without building its options).
HELP = {
    "sweep": "Monte-Carlo over the scenario's uncertainty ranges",
    "tune": "tune a controller's gains on a scenario (differential evolution over batched "
    "compiled runs)",
}


def _sweep_progress(quiet: bool):
    """The sweep's progress: a bar redrawn in place on a terminal, a line per tenth in a log."""
    tty = sys.stderr.isatty()
    shown = [0]

    def progress(done: int, total: int, elapsed: float) -> None:
        if quiet:
            return
        if tty:  # a bar redrawn in place on a terminal
            bar = "#" * round(30 * done / total)
            sys.stderr.write(f"\rsweep [{bar:<30}] {done}/{total} samples, {elapsed:.1f} s")
            if done == total:
                sys.stderr.write("\n")
        elif done == total or done - shown[0] >= max(total // 10, 1):  # lines in a log
            shown[0] = done
            sys.stderr.write(f"sweep [{done}/{total}] samples ({elapsed:.1f} s)\n")
        sys.stderr.flush()

    return progress


def _cmd_sweep(args: argparse.Namespace) -> int:
    from ...errors import InputError
    from ...sim.scenario import load_scenario
    from ...studies.sweep import METRICS, run_sweep, sweep_for_width

    if args.ci_metric not in METRICS:
        raise InputError(f"--ci-metric {args.ci_metric!r}: allowed {', '.join(METRICS)}")
    from ...controllers import make_controller

    controller = _controller_of(args)
    scenario = load_scenario(args.scenario)
    # Made before anything runs: a name that is not a law is refused before the first sweep.
    other_law = make_controller(args.compare) if args.compare else None

    def run(samples: int):
        return run_sweep(controller, scenario, samples, seed=args.seed, scheduler=args.scheduler,
                         chunk=args.chunk, progress=_sweep_progress(args.quiet))  # fmt: skip

    chosen = None
    if args.ci_width:  # --samples is the pilot's size; the sweep's is chosen from its spread
        text = args.ci_width
        width = float(text[:-1]) / 100 if text.endswith("%") else float(text)
        result, chosen = sweep_for_width(run, args.samples, width, args.ci_metric,
                                         relative=text.endswith("%"), max_samples=args.max_samples)  # fmt: skip
    else:
        result = run(args.samples)
    compared = _compared(args, result, scenario, other_law) if other_law is not None else None
    if chosen:
        result.provenance["samples_chosen"] = chosen
    if args.out:
        from ..sweep_output import write_sweep  # matplotlib (the histograms): only to write them

        write_sweep(result, Path(args.out))
    out = {"samples": result.samples, "seed": result.seed, "wall_s": result.wall_s,
           "sims_per_s": result.samples / result.wall_s, "metrics": result.summary(),
           "not_measured": result.not_measured,
           # Where the ranges came from, as the text says: a sweep should not surprise.
           "ranges": {"from": "defaults" if scenario.uncertainty is None else "scenario",
                      "drawn": result.provenance["ranges"]}}  # fmt: skip
    if chosen:
        out["samples_chosen"] = chosen
    if compared:
        out["compared"] = compared
    if args.json:
        print(json.dumps(out))
        return 0
    print(
        f"{result.controller}: {result.samples} sample{'s' * (result.samples != 1)} in "
        f"{result.wall_s:.2f} s ({out['sims_per_s']:.1f} sims/s)"
    )
    if chosen:
        print(f"  samples chosen: {chosen['why']}")
    # What was drawn, and from where: the defaults are documented, but a sweep should not
    # surprise (they replace the scenario's own friction and disturbance where it has them).
    source = ("the defaults, the scenario names none ([uncertainty]; docs/guide/sweeps.md)"
              if scenario.uncertainty is None else "the scenario's [uncertainty]")  # fmt: skip
    drawn = ", ".join(f"{n} [{lo:.4g}, {hi:.4g}]" for n, lo, hi in out["ranges"]["drawn"])
    print(f"  ranges: {source}: {drawn}")
    print(f"  diverged: {out['metrics']['diverged_fraction']:.1%}")
    for m, st in out["metrics"].items():
        if isinstance(st, dict) and st:
            # Over fewer samples than drawn (a window some samples lack, a diverged run): said.
            some = "" if st.get("n", result.samples) == result.samples else (
                f"  (of {st['n']} of the {result.samples} samples)")  # fmt: skip
            print(f"  {m:32s} mean {st['mean']:.3g} {_ci(st['mean_ci'])}  median {st['p50']:.3g} "
                  f"{_ci(st['p50_ci'])}  p95 {st['p95']:.3g} {_ci(st['p95_ci'])}  max {st['max']:.3g}"
                  f"{some}")  # fmt: skip
        elif isinstance(st, dict):
            why = result.not_measured.get(m, "no sample gave a finite value (a window none has, "
                                              "or every run diverged before it)")  # fmt: skip
            print(f"  {m:32s} not measured: {why}")
    print(
        "  [low, high]: 95 % intervals (mean: bootstrap, seeded with --seed; quantiles: exact "
        "order statistics; '-': too few samples)"
    )
    if compared:
        print(f"  against {compared['controller']} on the same {result.samples} plants (mean(A) - mean(B), "
              "paired bootstrap):")  # fmt: skip
        for m, c in compared["metrics"].items():
            d = c.get("difference")
            print(f"  {m:32s} " + (f"{d['estimate']:.3g} {_ci([d['low'], d['high']])}  {c['verdict']}"
                                   if d else f"not computed: {c['why']}"))  # fmt: skip
    if args.out:
        print(f"  wrote {args.out}/samples.csv, summary.json, histograms.png")
    print_path_note(scenario)
    return 0


def _compared(args: argparse.Namespace, result, scenario, law) -> dict:
    """``--compare NAME``: that law (``law``) swept over the same plants (seed and count), and
    each metric's paired comparison with ``result``'s (A: ``--controller``, B: ``NAME``)."""
    from fivebar_smc.analysis.intervals import IntervalError, compare_means

    from ...studies.sweep import METRICS, paired_figures, run_sweep

    other = run_sweep(law, scenario, result.samples, seed=args.seed,
                      scheduler=args.scheduler, chunk=args.chunk, progress=_sweep_progress(args.quiet))  # fmt: skip
    metrics = {}
    for m in METRICS:
        a, b, paired = paired_figures(result, other, m)
        try:
            metrics[m] = compare_means(a, b, names=(result.controller, other.controller),
                                       paired=paired, seed=args.seed).to_json()  # fmt: skip
        except IntervalError as exc:
            metrics[m] = {"why": str(exc), "verdict": "not computed"}
    return {"controller": other.controller, "metrics": metrics}


def _ci(ci: list[float] | None) -> str:
    return "[-]" if ci is None else f"[{ci[0]:.3g}, {ci[1]:.3g}]"


def _width(text: str) -> str:
    """``--ci-width``: a number > 0 in the metric's units, or a percentage of its pilot mean."""
    try:
        x = float(text[:-1] if text.endswith("%") else text)
    except ValueError:
        x = float("nan")
    if not (x > 0 and x < float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r}: allowed a number > 0 (the metric's units) or "
                                         "a percentage of the pilot's mean, e.g. 10%")  # fmt: skip
    return text


def _gain_range(text: str):
    """``--gain FIELD=LOW:HIGH[:log|linear]`` as a :class:`GainRange`."""
    from ...controllers.gains import GainRange
    from ...controllers.settings import parse_number
    from ...errors import InputError

    field, _, spec = text.partition("=")
    parts = spec.split(":")
    if not field or len(parts) not in (2, 3):
        raise InputError(f"--gain {text!r}: needs FIELD=LOW:HIGH or FIELD=LOW:HIGH:linear")
    try:
        low, high = parse_number(field, parts[0]), parse_number(field, parts[1])
    except ValueError:
        raise InputError(f"--gain {text!r}: LOW and HIGH must be finite numbers") from None
    return GainRange(field, low, high, parts[2] if len(parts) == 3 else "log")


def _print_tuning(args: argparse.Namespace, controller, result, settings, space) -> None:
    """The tuning in words: the search, each gain before and after, and the re-run line."""
    from ...controllers import controller_name
    from ...studies.tuning import planned_generations

    rate = result.evaluations / result.wall_s
    plural = "s" * (result.generations != 1)
    print(f"{result.controller} on {result.scenario}: {result.evaluations} simulations in "
          f"{result.wall_s:.1f} s ({rate:.0f} sims/s), {result.generations} generation{plural}, "
          f"seed {result.seed}")  # fmt: skip
    planned = planned_generations(space, args.budget, args.population)
    if result.generations < planned:
        print(f"  the search converged after {result.generations} of the {planned} generations "
              f"the budget pays for: every member of its population had the same objective")  # fmt: skip
    limits = [f"peak |u| <= {settings.torque_limit_Nm:g} N m" if settings.torque_limit_Nm else "",
              f"TV(u)/s <= {settings.tv_limit_Nm_s:g} N m/s" if settings.tv_limit_Nm_s else ""]  # fmt: skip
    print(f"  objective: {settings.objective} joint error from {settings.transient_s:g} s (rad); "
          f"budgets: {', '.join(x for x in limits if x) or 'none'}")  # fmt: skip
    best = result.best_params or {}
    print(f"  {'gain':10s} {'baseline':>12s} {'tuned':>12s}   bounds")
    for g in space:
        tuned = best.get(g.field)
        edge = "  (at a bound)" if tuned is not None and g.at_bound(tuned, 1e-3) else ""
        shown = "-" if tuned is None else f"{tuned:.5g}"
        print(f"  {g.field:10s} {result.baseline_params[g.field]:12.5g} {shown:>12s}   "
              f"[{g.low:g}, {g.high:g}] {g.scale}{edge}")  # fmt: skip
    for label, fig in (("baseline", result.baseline), ("tuned", result.best)):
        if fig is None:  # feasible: ran to the end, within the budgets where there are any
            print(f"  {label:9s} no feasible candidate: each diverged"
                  + (" or broke a budget" if any(limits) else " (there are no budgets)"))  # fmt: skip
            continue
        verdict = "feasible" if fig["feasible"] else "infeasible"
        print(f"  {label:9s} objective {fig['objective']:.4g} rad, peak |u| {fig['peak_abs_u_Nm']:.3g} N m, "
              f"TV(u)/s {fig['max_tv_per_s']:.3g} N m/s ({verdict})")  # fmt: skip
    base, tuned = result.baseline, result.best
    if base and tuned and base["feasible"] and base["objective"] < tuned["objective"]:
        # Only a baseline outside the bounds can beat the best of them (else it is a candidate).
        print("  the baseline, outside the bounds, beats every tuned candidate inside them: "
              "widen the bounds (--gain NAME=LOW:HIGH) to search where it lies")  # fmt: skip
    if best:
        sets = " ".join(f"--set {k}={v!r}" for k, v in best.items())
        kept = [x for x in args.set if x.partition("=")[0] not in best]
        given = [f"--surface {args.surface}" if args.surface else "", *(f"--set {x}" for x in kept),
                 f"--duration {args.duration!r}" if args.duration else "", sets]  # fmt: skip
        # The name that rebuilds the law (a user's package.module:Class, not its label).
        print(f"  re-run: fivebar-smc simulate --controller {controller_name(controller)} --scenario "
              f"{args.scenario} " + " ".join(x for x in given if x))  # fmt: skip
    if args.out:
        print(f"  wrote {args.out}/tuning.json")


def _cmd_tune(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from ...controllers.gains import gain_values, search_space
    from ...sim.scenario import load_scenario
    from ...storage.atomic import publish_folder
    from ...studies.tuning import TuningSettings, tune
    from ..progress import stderr_progress

    controller = _controller_of(args)
    scenario = load_scenario(args.scenario)
    if args.duration:
        scenario = replace(scenario, duration_s=args.duration)
    space = tuple(_gain_range(g) for g in args.gain) if args.gain else search_space(controller)
    gain_values(controller, tuple(g.field for g in space))  # every field a gain, before the build
    settings = TuningSettings(args.objective, args.transient, args.torque_limit, args.tv_limit)
    result = tune(controller, scenario, space=space, settings=settings, budget=args.budget,
                  seed=args.seed, population=args.population, scheduler=args.scheduler,
                  progress=stderr_progress("tune", args.quiet))  # fmt: skip
    out = result.to_json()
    if args.out:
        publish_folder(Path(args.out), lambda folder: (folder / "tuning.json").write_text(
            json.dumps(out, indent=2) + "\n"))  # fmt: skip
    if args.json:
        print(json.dumps(out))
        return 0
    _print_tuning(args, controller, result, settings, space)
    print_path_note(scenario)
    return 0


def _add_controller(p: argparse.ArgumentParser) -> None:
    """``--controller`` (required) and ``--surface``, as sweep and tune take them."""
    from ...controllers.ifotsmc import SURFACES

    add_controller_option(p, "the control law", required=True)
    p.add_argument(
        "--surface", choices=list(SURFACES), help="IFOTSMC sliding surface (default full-order)"
    )


def _add_scheduler(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scheduler", metavar="ADDRESS", help="a Dask distributed scheduler, e.g. tcp://host:8786"
    )


def _add_sweep(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sweep", help=HELP["sweep"])
    _add_controller(p)
    p.add_argument("--samples", required=True, type=_whole("--samples"), metavar="N",
                   help="samples to draw; with --ci-width, the pilot's")  # fmt: skip
    p.add_argument("--ci-width", type=_width, metavar="W|P%",
                   help="choose the sample count so the 95 %% interval of --ci-metric's mean is W wide "
                        "(its units) or P %% of the pilot's mean: a pilot of --samples runs first, then sweeps "
                        "sized from the last one's spread until it is (at most 4)")  # fmt: skip
    p.add_argument("--compare", metavar="NAME",
                   help="also sweep this law over the same plants and give each metric's difference "
                        "of means with its 95 %% interval and verdict (stdout and JSON only)")  # fmt: skip
    p.add_argument("--ci-metric", default="steady_max_joint_error_rad", metavar="METRIC",
                   help="the metric --ci-width is for, one of the sweep's (default "
                        "steady_max_joint_error_rad)")  # fmt: skip
    p.add_argument("--max-samples", type=_whole("--max-samples"), default=10_000, metavar="N",
                   help="most samples --ci-width may choose (default 10000)")  # fmt: skip
    p.add_argument(
        "--seed",
        type=_whole("--seed", minimum=0, example=7),
        default=0,
        help="random seed, a whole number >= 0 (default 0): same seed, same samples",
    )
    p.add_argument("--scenario", default="paper", metavar="NAME|FILE.toml",
                   help="the base scenario; its [uncertainty] table gives the ranges (default ranges otherwise)")  # fmt: skip
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="a controller parameter"
    )
    _add_scheduler(p)
    p.add_argument(
        "--chunk",
        type=_whole("--chunk"),
        default=256,
        help="samples per batched rollout, and per task on a Dask cluster (default 256; each lane "
        "group is reduced as it finishes, so memory does not grow with it)",
    )
    p.add_argument("--out", metavar="DIR", help="write samples.csv, summary.json, histograms.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    _add_json(p)
    p.set_defaults(run=_cmd_sweep, writes=("samples.csv", "summary.json", "histograms.png"))


def _add_tune(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("tune", help=HELP["tune"])
    _add_controller(p)
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a controller parameter (the tuned gains' values are the baseline)")  # fmt: skip
    p.add_argument("--scenario", default="paper", metavar="NAME|FILE.toml", help="default paper")
    p.add_argument("--duration", type=_positive("--duration"), metavar="S",
                   help="override the scenario's horizon (s)")  # fmt: skip
    p.add_argument("--gain", action="append", default=[], metavar="FIELD=LOW:HIGH[:linear]",
                   help="a tuned gain and its bounds, log scale unless ':linear' (repeatable; "
                        "replaces the controller's declared space)")  # fmt: skip
    p.add_argument("--objective", choices=["max", "rms"], default="max",
                   help="largest (default) or RMS joint error after the transient")  # fmt: skip
    p.add_argument("--transient", type=float, default=1.0, metavar="S",
                   help="the objective's window starts here (s; default 1)")  # fmt: skip
    p.add_argument("--torque-limit", type=_positive("--torque-limit"), metavar="NM",
                   help="infeasible above this peak |u| (N m; default: no limit)")  # fmt: skip
    p.add_argument("--tv-limit", type=_positive("--tv-limit"), metavar="NM_S",
                   help="infeasible above this TV(u)/s of either joint (N m/s; default: no limit)")  # fmt: skip
    p.add_argument("--budget", type=_whole("--budget", example=2000), default=2000, metavar="N",
                   help="most simulations, the baseline's included (default 2000)")  # fmt: skip
    p.add_argument("--population", type=_whole("--population", example=10), default=10, metavar="K",
                   help="runs per generation per tuned gain (default 10)")  # fmt: skip
    p.add_argument("--seed", type=_whole("--seed", minimum=0, example=7), default=0,
                   help="seed of the search (default 0)")  # fmt: skip
    _add_scheduler(p)
    p.add_argument(
        "--out", metavar="DIR", help="write tuning.json (the result with its provenance)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    _add_json(p)
    p.set_defaults(run=_cmd_tune, writes=("tuning.json",))


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``sweep`` and ``tune`` to the subcommands ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        What ``add_subparsers`` returned for ``fivebar-smc``.
    """
    _add_sweep(sub)
    _add_tune(sub)
