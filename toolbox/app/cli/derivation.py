"""``derive``, ``dynamics`` and ``export``: the symbolic model, its values at one
configuration, and its C (or a deployable C controller)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from .arguments import (
    MECHANISM_HELP,
    _add_json,
    _controller_of,
    _numbers,
    _positive,
    add_controller_option,
)

#: Each command's line in ``fivebar-smc --help`` (listed there without building its options).
HELP = {
    "derive": "derive (or load) a mechanism's dynamics, run the checks, write its derivation report",
    "dynamics": "M_a, C_a, G_a, P and passive angles at one configuration",
    "export": "write C of the dynamics functions, or (--controller) a deployable C controller "
    "with its simulated robot",
}


def _cmd_derive(args: argparse.Namespace) -> int:
    from ..derivation_report import derive, is_derived
    from ..progress import stderr_progress

    # A warm derive takes under a second: no progress.
    cold = args.force or not is_derived(args.mechanism)
    result = derive(Path(args.out), force=args.force, mechanism=args.mechanism,
                    progress=stderr_progress("derive", args.quiet or not cold))  # fmt: skip
    failed, not_run, passed = (result["failed_checks"], result["not_run_checks"],
                               result["passed_checks"])  # fmt: skip
    if args.json:
        print(json.dumps({"report": result["path"], "written": result["written"],
                          "seconds": result["seconds"], "checks": result["checks"],
                          "failed_checks": failed, "not_run_checks": not_run}))  # fmt: skip
    else:
        how = (
            f"derivation {'derived' if result['functions_built'] else 'from cache'}, "
            f"checks {'run' if result['checks_built'] else 'from cache'}"
        )
        what = "wrote" if result["written"] else "unchanged (not rewritten):"
        print(f"{what} {result['path']} in {result['seconds']:.2f} s ({how})")
        print(_verdict_line(failed, not_run, passed))
    # Nothing verified is not a pass: a mechanism no check could run on (its loop closes
    # nowhere, say) exits 1, as a failed check does; the report says why each did not run.
    return 1 if failed or not passed else 0


def _verdict_line(failed: list[str], not_run: list[str], passed: int) -> str:
    """What derive's checks found, in one line: a pass only for the checks that ran."""
    if failed:
        return f"FAILED checks: {', '.join(failed)}"
    if not passed:
        return f"no check could run (see the report for why): {', '.join(not_run)}"
    if not_run:
        return f"{passed} checks pass; not run (see the report): {', '.join(not_run)}"
    return "all checks pass"


def _cmd_dynamics(args: argparse.Namespace) -> int:
    import numpy as np

    from ...dynamics.mechanism import load_mechanism
    from ...errors import InputError, SingularConfigurationError, UnreachableConfigurationError

    mechanism = load_mechanism(args.mechanism)
    for flag, value in (("--theta", args.theta), ("--dtheta", args.dtheta)):
        if value is not None and len(value) != mechanism.n:
            raise InputError(f"{flag} {','.join(map(repr, value))}: {mechanism.name} has "
                             f"{mechanism.n} actuated joint(s), so {mechanism.n} number(s)")  # fmt: skip
    model = mechanism.model(mechanism.estimated(mechanism.defaults, args.r_scale))
    try:
        out = model.dynamics(args.theta, args.dtheta)
    except (SingularConfigurationError, UnreachableConfigurationError) as exc:
        # The configuration is the user's own --theta: refused like any bad value (exit 2).
        raise InputError(f"--theta: {exc}") from None
    # Rates far beyond any machine's overflow C_a (|dtheta| ~ 1e308): say so, not inf or NaN.
    overflowed = [k for k in ("P", "passive", "M", "C", "G")
                  if k in out and not np.isfinite(np.asarray(out[k], float)).all()]  # fmt: skip
    if overflowed:
        raise InputError(
            f"--theta {','.join(map(repr, out['theta']))} --dtheta "
            f"{','.join(map(repr, out['dtheta']))}: {', '.join(overflowed)} overflow(s) the "
            "floating-point range there (not finite); give smaller values"
        )
    if args.json:
        print(json.dumps(out))
    else:
        record = mechanism.record
        passive = [record.coordinates[i] for i in record.passive_index]
        print(f"{mechanism.name}: theta = {out['theta']} rad, dtheta = {out['dtheta']} rad/s")
        print(f"P       = {out['P']} (m; rad for an orientation)")
        if passive:
            print(f"passive ({', '.join(passive)}) = {out['passive']} rad")
        print(f"M_a     = {out['M']} kg m^2")
        print(f"C_a     = {out['C']} kg m^2/s")
        print(f"G_a     = {out['G']} N m")
    return 0


def _check_it_closes(mechanism) -> None:
    """Refuse a mechanism whose loop closes nowhere clear of singularities at its default
    parameters (:func:`~fivebar_smc.toolbox.dynamics.mechanism_checks.sample_states` draws
    none): its exported functions would have no configuration to be evaluated at.

    Raises
    ------
    InputError
        Naming the mechanism and what to check.
    """
    from ...dynamics.mechanism_checks import sample_states
    from ...errors import InputError

    if not len(sample_states(mechanism).theta):
        raise InputError(
            f"mechanism {mechanism.name!r}: its loop closes nowhere clear of singularities at "
            "its default parameters (no valid configuration among the angles drawn); check its "
            "lengths and bases (derive's report says the same)"
        )


def _cmd_export(args: argparse.Namespace) -> int:
    from ...dynamics.c_export import export_c
    from ...dynamics.mechanism import load_mechanism
    from ...errors import InputError
    from ...interop.c_controller import export_controller
    from ...sim.scenario import load_scenario
    from .simulation import _with_mechanism

    summary: dict = {"out": str(args.out)}
    if args.controller is None:
        given = [f for f, v in (("--surface", args.surface), ("--set", args.set),
                                ("--estimator", args.estimator)) if v]  # fmt: skip
        if given or args.scenario is not None:
            raise InputError(f"{', '.join(given) or '--scenario'} needs --controller NAME")
        mechanism = load_mechanism(args.mechanism or "five-bar")
        _check_it_closes(mechanism)
        files = export_c(mechanism.functions(), Path(args.out), mechanism.c_target())
        summary["mechanism"] = mechanism.name
    else:
        scenario = load_scenario(args.scenario or "paper")
        controller = _controller_of(args, dict(scenario.controller or ()))
        if args.mechanism is not None:
            scenario = _with_mechanism(scenario, args.mechanism)
        exported = export_controller(controller, scenario, Path(args.out), estimator=args.estimator)
        files = exported.files
        sc = exported.scenario
        summary.update({
            "controller": controller.name, "surface": controller.surface, "scenario": sc.name,
            "mechanism": exported.provenance["mechanism"]["name"],
            "symbol": exported.symbol, "plant": exported.plant, "estimator": sc.sensors.estimator,
            "control_rate_hz": sc.sampling.control_rate_hz, "states": exported.n_states,
        })  # fmt: skip
    summary["files"] = [str(f) for f in files]
    if args.json:
        print(json.dumps(summary))
    else:
        print(f"wrote {len(files)} files to {args.out}: " + ", ".join(f.name for f in files))
        if args.controller is not None:
            print(f"  {summary['symbol']}_step at {summary['control_rate_hz']:g} Hz, estimator "
                  f"{summary['estimator']}; README.md has the call sequence")  # fmt: skip
    return 0


def _add_derive(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("derive", help=HELP["derive"])
    p.add_argument("--out", default="reports", help="folder of the report (default: reports)")
    p.add_argument("--mechanism", default=None, metavar="NAME|FILE.toml",
                   help="write OUT/mechanisms/NAME.md for this mechanism instead: five-bar, "
                        "two-link-arm, three-link-arm, four-bar, or a description FILE.toml")  # fmt: skip
    p.add_argument(
        "--force", action="store_true", help="re-derive and re-check, ignoring the cache"
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    _add_json(p)
    # The five-bar's derivation.md, or a named mechanism's mechanisms/NAME.md (only one).
    p.set_defaults(run=_cmd_derive, writes=lambda args: ("derivation.md",) if args.mechanism is None
                   else ("mechanisms/",))  # fmt: skip


def _add_dynamics(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("dynamics", help=HELP["dynamics"])
    p.add_argument("--mechanism", default="five-bar", metavar="NAME|FILE.toml", help=MECHANISM_HELP)
    p.add_argument("--theta", required=True, type=_numbers("--theta"), metavar="T1,T2,...",
                   help="actuated angles (rad), one per actuated joint, in the description's "
                        "convention (the five-bar's: absolute, counter-clockwise from +x)")  # fmt: skip
    p.add_argument("--dtheta", default=None, type=_numbers("--dtheta"), metavar="W1,W2,...",
                   help="actuated rates (rad/s), default zeros")  # fmt: skip
    p.add_argument("--r-scale", default=1.0, type=_positive("--r-scale"), metavar="S",
                   help="scale of every centre-of-mass distance (0.9: the controllers' model)")  # fmt: skip
    _add_json(p)
    p.set_defaults(run=_cmd_dynamics)


def _add_export(sub: argparse._SubParsersAction) -> None:
    from ...controllers.ifotsmc import SURFACES

    p = sub.add_parser("export", help=HELP["export"])
    p.add_argument("--out", required=True, help="folder to write (its files replaced atomically)")
    p.add_argument("--mechanism", default=None, metavar="NAME|FILE.toml",
                   help="whose dynamics to export (with --controller: the mechanism the "
                        "controller and its simulated robot are cut for, instead of the "
                        "scenario's): " + MECHANISM_HELP)  # fmt: skip
    add_controller_option(
        p, "export this law as a sampled-data C controller (state struct, init, step)"
    )
    p.add_argument("--surface", choices=list(SURFACES), help="IFOTSMC surface (with --controller)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a controller parameter, as for simulate")  # fmt: skip
    p.add_argument("--scenario", default=None, metavar="NAME|FILE.toml",
                   help="the controllers' model, the hardware and the simulated robot (default paper)")  # fmt: skip
    p.add_argument("--estimator", choices=["difference", "filtered", "levant"],
                   help="velocity/acceleration estimator inside the controller (default: the "
                        "scenario's, or difference where its sensors are ideal)")  # fmt: skip
    _add_json(p)
    p.set_defaults(run=_cmd_export, writes=("README.md",))


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``derive``, ``dynamics`` and ``export`` to the subcommands ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        What ``add_subparsers`` returned for ``fivebar-smc``.
    """
    _add_derive(sub)
    _add_dynamics(sub)
    _add_export(sub)
