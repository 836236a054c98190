"""``simulate``: one closed-loop run, its metrics, and its files (or ``--list-params``)."""

from __future__ import annotations

import argparse
import contextlib
import dataclasses
import json
import sys
import textwrap
import threading
import time
from collections.abc import Iterator
from pathlib import Path

from .arguments import (
    MECHANISM_HELP,
    _add_json,
    _add_reach_threshold,
    _controller_of,
    _positive,
    _whole,
    add_controller_option,
    print_path_note,
)

#: Each command's line in ``fivebar-smc --help`` (listed there without building its options).
HELP = {"simulate": "simulate one controller tracking the scenario's path"}


def _print_params(controller: str, as_json: bool) -> int:
    """Print every ``--set`` field of ``controller``: name, type, default, description."""
    from ...controllers import parameter_table

    rows = parameter_table(controller)
    if as_json:
        print(json.dumps({"controller": controller, "params": rows}, default=list))
        return 0
    print(f"--set KEY=VALUE for {controller} (fractions such as 2/3 are accepted):")
    for r in rows:
        print(f"  {r['name']:16s} {r['type']:26s} default {r['default']!s}")
        if r["description"]:
            print(
                textwrap.fill(
                    r["description"], 100, initial_indent=" " * 6, subsequent_indent=" " * 6
                )
            )
    return 0


#: The makers of a record ``--from`` takes, and of those it refuses (why, in words).
_RUNS = ("simulate", "export --controller")
_NOT_RUNS = {
    "tune": "a tuning's record (its provenance is the law at the gains it started from; "
            "run the tuned gains with the re-run line tune prints)",
    "sweep": "a sweep's record (its provenance is the sweep's, not one run's)",
}  # fmt: skip


def _provenance_file(path: Path) -> dict:
    """The provenance of a ``simulate --out`` folder (its ``summary.json`` or
    ``result.npz``) or of an ``export --controller`` folder (its ``provenance.json``, the
    scenario as deployed), or of one of those files."""
    from ...errors import InputError
    from ...sim.result import read_npz_metadata
    from ...storage.outputs import written_by
    from ...storage.reading import parse_json, read_settings_text

    made_by = "what simulate --out or export --controller wrote"
    if path.is_dir():  # the first of the files that record a run, in the order they are kept
        found = [path / n for n in ("summary.json", "result.npz", "provenance.json")]
        path = next((f for f in found if f.is_file() and written_by(f) in _RUNS), None)
        if path is None:
            folder = found[0].parent
            others = sorted({m for f in folder.iterdir() if (m := written_by(f)) in _NOT_RUNS})
            if others:  # a folder of another command's: say whose, not that the names are missing
                raise InputError(f"--from {str(folder)!r}: holds {others[0]}'s files, "
                                 f"{_NOT_RUNS[others[0]]}; needs {made_by}")  # fmt: skip
            raise InputError(f"--from {str(folder)!r}: a folder without summary.json "
                             "or result.npz (simulate --out's) or provenance.json (export "
                             "--controller's)")  # fmt: skip
    maker = written_by(path) if path.is_file() else None
    if maker in _NOT_RUNS:  # its provenance is of the runs it made, not one run to make again
        raise InputError(f"--from {str(path)!r}: {_NOT_RUNS[maker]}; needs {made_by}")
    what = f"--from {str(path)!r}"
    try:
        if path.suffix == ".npz":
            record = read_npz_metadata(path)
        else:
            record = parse_json(read_settings_text(path, "--from"), what)
    except InputError as exc:  # its own message names the file once, with the reason
        raise InputError(f"{exc if str(exc).startswith('--from') else f'--from: {exc}'}; "
                         f"needs {made_by}") from None  # fmt: skip
    if isinstance(record, dict) and "provenance" not in record and "scenario" in record:
        return record  # an export's provenance.json is the provenance itself
    if not isinstance(record, dict) or not record.get("provenance"):
        raise InputError(f"--from {str(path)!r}: holds no provenance (made by an older version?)")
    return record["provenance"]


def _with_mechanism(scenario, mechanism: str):
    """``scenario`` on ``mechanism`` (``--mechanism``), checked now: the parameter table
    (named by the scenario's mechanism) does not carry over to another mechanism, which
    starts from its own defaults."""
    from dataclasses import replace

    from ...dynamics.mechanism import load_mechanism

    load_mechanism(mechanism)  # a bad name or file: one line, exit 2, before anything runs
    if mechanism == scenario.mechanism:
        return scenario
    return replace(scenario, mechanism=mechanism, parameters=())


def _run_parts(args: argparse.Namespace) -> tuple:
    """The controller, scenario, integration settings and plant of ``--from`` or of the
    other options."""
    from ...errors import InputError
    from ...sim.experiment import parts_of
    from ...sim.integration import Integration
    from ...sim.scenario import load_scenario

    if args.from_file:
        given = [f for f, v in (("--controller", args.controller), ("--surface", args.surface),
                                ("--set", args.set), ("--duration", args.duration), ("--dt", args.dt))
                 if v]  # fmt: skip
        if given:
            raise InputError(f"--from replaces {', '.join(given)}: the file names the whole run")
        return parts_of(_provenance_file(Path(args.from_file)), args.allow_import)
    scenario = load_scenario(args.scenario)
    controller = _controller_of(args, dict(scenario.controller or ()))
    if args.mechanism is not None:
        scenario = _with_mechanism(scenario, args.mechanism)
    defaults = Integration()
    tolerances = [f"--{k} {getattr(args, k):g}" for k in ("rtol", "atol")
                  if getattr(args, k) != getattr(defaults, k)]  # fmt: skip
    # A tolerance rk4 would ignore (MuJoCo's plant refuses any, naming itself, later).
    if tolerances and args.integrator == "rk4" and args.plant == "model":
        raise InputError(f"{' and '.join(tolerances)}: a tolerance of the variable-step "
                         "integrators (--integrator cvodes or idas); rk4 takes a fixed step, "
                         "--dt")  # fmt: skip
    integration = Integration(method=args.integrator, dt=args.dt, rtol=args.rtol, atol=args.atol,
                              backend=args.backend, save_every=args.save_every)  # fmt: skip
    return controller, scenario, integration, args.plant


def _summary(result, scenario, integrator: str, reach_threshold: float) -> dict:
    """The run's ``summary.json``, with the scenario's onset and actuator."""
    from fivebar_smc.analysis.summary import run_summary

    return run_summary(
        result,
        integrator=integrator,
        disturbance_onset_s=scenario.disturbance.metrics_onset_s,
        reach_threshold=reach_threshold,
        torque_limit_Nm=scenario.actuator.limits(result.n),
        lag_s=scenario.actuator.lag_s,
        tracking_tube_rad=scenario.tracking_tube_rad,
    )


def _write_simulation(out: Path, result, summary: dict) -> None:
    from ...storage.atomic import publish_folder
    from ..figures import plot_result

    def fill(folder: Path) -> None:
        result.to_npz(folder / "result.npz")
        result.to_csv(folder / "result.csv")
        plot_result(result, folder / "result.png")
        (folder / "summary.json").write_text(json.dumps(summary, indent=1))

    publish_folder(out, fill)


def _print_run(result, summary: dict, out: str | None, command_s: float) -> None:
    """The summary in words: tracking per window, actuator usage, the files written; the
    loop's wall time and the command's (``command_s``, s: setting up, the path's checks, the
    metrics and the files too, of which a long horizon's path can make the most)."""
    from fivebar_smc.analysis.actuation import usage_text
    from fivebar_smc.analysis.tracking import window_note
    from fivebar_smc.derivation.description_files import builtin_source

    from ...dynamics.mechanism import FIVE_BAR, is_papers_mechanism

    label = result.controller + (f" ({result.surface})" if result.surface else "")
    recorded = result.provenance.get("mechanism") or {"source": builtin_source(FIVE_BAR)}
    source = recorded["source"]  # a built-in's, or the description's file
    where = "" if source == builtin_source(recorded["name"]) else f" ({source})"
    on = result.scenario + ("" if is_papers_mechanism(source) else
                            f", mechanism {recorded['name']!r}{where}")  # fmt: skip
    print(
        f"{label} on {on}: {summary['simulated_s']:.4g} s simulated in "
        f"{result.wall_s:.3f} s wall (the loop; {command_s:.2f} s the command's work, its "
        "imports aside)"
    )
    if summary["tracking_lost"]:
        print(f"  tracking  LOST at t = {summary['tracking_lost_at_s']:.4g} s "
              f"(|e| > {summary['tracking_tube_rad']:g} rad)")  # fmt: skip
    if "not_measured" in summary:
        print(f"  metrics not measured: {summary['not_measured']}")
    for name, w in summary.get("tracking", {}).items():
        mx = ", ".join("-" if v is None else f"{v:.3g}" for v in w["max_joint_error_rad"])
        units = summary.get("ee_error_units")  # "m", or "m and rad" with an orientation
        ee = (
            ""
            if units is None
            else ", max |P - Pd| = "
            + ("-" if w["max_ee_error_m"] is None else f"{w['max_ee_error_m']:.3g} {units}")
        )
        print(f"  {name:9s} max |e| = [{mx}] rad{ee}{window_note(w)}")
    if "peak_abs_u_Nm" in summary["actuator"]:
        print(f"  actuator  {usage_text(summary['actuator'])}")
    if out:
        print(f"  wrote {out}/result.npz, result.csv, result.png, summary.json")


def _silent(k: int, n: int, what: str) -> None:
    """The progress of a short run: none."""


#: A short run still going after this long (s) says it is building (:func:`said_if_slow`).
SLOW_RUN_S = 5.0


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


def _cmd_simulate(args: argparse.Namespace) -> int:
    from ...errors import InputError
    from ...sim.experiment import check_run, run_experiment
    from ..progress import stderr_progress

    if args.list_params:
        if not args.controller:
            raise InputError("--list-params needs --controller NAME")
        return _print_params(args.controller, args.json)
    start = time.perf_counter()
    controller, scenario, integration, plant = _run_parts(args)
    # The horizon and the step as run: too many steps is refused here, before any line is
    # said. The scenario keeps its own step: the run checks a --dt against its sampling.
    if args.duration:
        scenario = dataclasses.replace(scenario, duration_s=args.duration)
    as_run = dataclasses.replace(scenario, dt_s=integration.dt) if integration.dt else scenario
    steps = as_run.steps
    # A long run (over 1e5 steps, a variable-step solver or MuJoCo's Python loop) says what it does.
    long = steps > 100_000 or integration.method != "rk4" or plant == "mujoco"
    if long:  # refused before it says what it runs: one line for bad input
        check_run(scenario, integration, plant)
    progress = stderr_progress("simulate") if long and not args.quiet else _silent
    stages = 3 if args.out else 2
    what = f"{steps} steps of {controller.name} on {scenario.name} ({plant}, {integration.method})"
    progress(1, stages, what)
    building = (f"simulate: {what}: still going after {SLOW_RUN_S:g} s: a first run of a "
                "mechanism, law or scenario derives and compiles its code (minutes for a new "
                "description; cached for the next run)")  # fmt: skip
    # A long run has its own progress lines; --quiet wants none.
    with contextlib.nullcontext() if long or args.quiet else said_if_slow(building, SLOW_RUN_S):
        result = run_experiment(controller, scenario, duration=args.duration,
                                integration=integration, on_divergence="return", plant=plant)  # fmt: skip
    progress(2, stages, "metrics")
    summary = _summary(result, scenario, integration.method, args.reach_threshold)
    if args.out:
        progress(3, stages, f"writing {args.out}")
        _write_simulation(Path(args.out), result, summary)
    if summary["tracking_lost"]:  # a verdict on the law, not a failure of the computation
        after = ("; the run diverged later" if summary["diverged"]
                 else "; the run itself did not diverge")  # fmt: skip
        print(f"fivebar-smc simulate: warning: tracking lost at t = {summary['tracking_lost_at_s']:.4g} s: "
              f"a joint error left the scenario's tube of {summary['tracking_tube_rad']:g} rad "
              f"(tracking_tube_rad){after}", file=sys.stderr)  # fmt: skip
    if args.json:
        print(json.dumps(summary))
        return 0
    _print_run(result, summary, args.out, time.perf_counter() - start)
    print_path_note(scenario)
    if summary["diverged"]:
        print(
            f"fivebar-smc simulate: error: diverged at t = {summary['diverged_at_s']:.4g} s: "
            f"{summary['divergence_reason']}",
            file=sys.stderr,
        )
        return 1
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``simulate`` to the subcommands ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        What ``add_subparsers`` returned for ``fivebar-smc``.
    """
    from ...controllers.ifotsmc import SURFACES
    from ...sim.integration import BACKENDS, INTEGRATORS, Integration

    defaults = Integration()

    p = sub.add_parser("simulate", help=HELP["simulate"])
    add_controller_option(p, "the control law (or --from)")
    p.add_argument("--from", dest="from_file", metavar="FILE",
                   help="run again what a simulate --out made (its folder, summary.json or result.npz) "
                        "or what an export --controller deployed (its folder or provenance.json): "
                        "the whole run, controller, parameters, scenario, integration, plant")  # fmt: skip
    p.add_argument("--allow-import", action="append", default=[], metavar="MODULE",
                   help="let a user controller (package.module:Class) named by --from's record or "
                        "the scenario file import MODULE, which runs its code (repeatable)")  # fmt: skip
    p.add_argument("--surface", choices=list(SURFACES),
                   help="IFOTSMC sliding surface (default full-order); only for ifotsmc and ifotsmc-model")  # fmt: skip
    p.add_argument("--scenario", default="paper", metavar="NAME|FILE.toml",
                   help="built-in paper (default), nominal, smooth-friction, or a TOML file")  # fmt: skip
    p.add_argument("--mechanism", default=None, metavar="NAME|FILE.toml",
                   help="run on this mechanism instead of the scenario's: " + MECHANISM_HELP)  # fmt: skip
    p.add_argument("--backend", default=defaults.backend, choices=list(BACKENDS),
                   help="rk4 rollout as compiled C (default, cached; falls back to the VM without a C "
                        "compiler) or in CasADi's virtual machine; same results to the bit")  # fmt: skip
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a controller parameter, e.g. --set mu2=2/3 --set K_V=20,20 --set rbf.width=2 "
                        "--set surface=printed (repeatable; --list-params shows them all)")  # fmt: skip
    p.add_argument("--list-params", action="store_true",
                   help="list the --set parameters of --controller with type and default, and exit")  # fmt: skip
    p.add_argument("--plant", default="model", choices=["model", "mujoco"],
                   help="model: our derived dynamics through CasADi (default); mujoco: the mechanism "
                        "built in MuJoCo, controller sampled at the step")  # fmt: skip
    p.add_argument(
        "--duration", type=_positive("--duration"), metavar="S", help="override the horizon (s)"
    )
    p.add_argument("--dt", type=_positive("--dt"), metavar="S", help="override the step (s)")
    p.add_argument("--save-every", type=_whole("--save-every"), default=defaults.save_every,
                   metavar="N", help="keep every N-th sample (default 1); for long horizons: the "
                   "compiled rollout never holds the others. Then TV(u) is a lower bound and the "
                   "largest step and the spectrum are not measured")  # fmt: skip
    p.add_argument("--integrator", default=defaults.method, choices=list(INTEGRATORS),
                   help="rk4 (fixed step, default) or a variable-step SUNDIALS solver")  # fmt: skip
    p.add_argument("--rtol", type=_positive("--rtol"), default=defaults.rtol,
                   help=f"variable-step relative tolerance (default {defaults.rtol:g})")  # fmt: skip
    p.add_argument("--atol", type=_positive("--atol"), default=defaults.atol,
                   help=f"variable-step absolute tolerance (default {defaults.atol:g})")  # fmt: skip
    _add_reach_threshold(p)
    p.add_argument(
        "--out", metavar="DIR", help="write result.npz, result.csv, result.png, summary.json"
    )
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines on stderr (shown only for long runs)")  # fmt: skip
    _add_json(p)
    p.set_defaults(run=_cmd_simulate,
                   writes=("result.npz", "result.csv", "result.png", "summary.json"))  # fmt: skip
