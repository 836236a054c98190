"""The ``fivebar-smc`` command line (DESIGN §8).

Every subcommand takes ``--help``. Bad input prints one line naming the value
and what is allowed, and exits 2; a failed computation exits 1 (DESIGN §9).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

from ..errors import FivebarError
from ..storage.atomic import check_output_folder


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


def _numbers(flag: str):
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


def _whole(flag: str, minimum: int = 1, example: int = 5):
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
#: ``--theta -1.2,0.7``), which argparse would take for an option.
_SIGNED_VALUE_FLAGS = ("--theta", "--dtheta", "--set", "--onset")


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


def _cmd_derive(args: argparse.Namespace) -> int:
    from .derivation_report import derive, is_derived
    from .progress import stderr_progress

    # A warm derive takes under a second: no progress.
    cold = args.force or not is_derived(args.mechanism)
    result = derive(Path(args.out), force=args.force, mechanism=args.mechanism,
                    progress=stderr_progress("derive", args.quiet or not cold))  # fmt: skip
    failed = result["failed_checks"]
    if args.json:
        print(json.dumps({"report": result["path"], "written": result["written"],
                          "seconds": result["seconds"],
                          "checks": result["checks"], "failed_checks": failed}))  # fmt: skip
    else:
        how = (
            f"derivation {'derived' if result['functions_built'] else 'from cache'}, "
            f"checks {'run' if result['checks_built'] else 'from cache'}"
        )
        what = "wrote" if result["written"] else "unchanged (not rewritten):"
        print(f"{what} {result['path']} in {result['seconds']:.2f} s ({how})")
        print("all checks pass" if not failed else f"FAILED checks: {', '.join(failed)}")
    return 1 if failed else 0


def _cmd_dynamics(args: argparse.Namespace) -> int:
    from ..dynamics.mechanism import load_mechanism
    from ..dynamics.model import FiveBarModel, MechanismModel
    from ..dynamics.parameters import FiveBarParameters
    from ..errors import InputError

    mechanism = load_mechanism(args.mechanism)
    for flag, value in (("--theta", args.theta), ("--dtheta", args.dtheta)):
        if value is not None and len(value) != mechanism.n:
            raise InputError(f"{flag} {','.join(map(repr, value))}: {mechanism.name} has "
                             f"{mechanism.n} actuated joint(s), so {mechanism.n} number(s)")  # fmt: skip
    if mechanism.is_five_bar:
        model = FiveBarModel(FiveBarParameters().with_com_scale(args.r_scale))
    else:
        p = mechanism.estimated(mechanism.defaults, args.r_scale)
        model = MechanismModel(mechanism.functions(), p)
    out = model.dynamics(args.theta, args.dtheta)
    if args.json:
        print(json.dumps(out))
    else:
        names = [s.name for s in mechanism.description.linkage.q]
        passive = [names[i] for i in mechanism.description.linkage.passive_index]
        print(f"{mechanism.name}: theta = {out['theta']} rad, dtheta = {out['dtheta']} rad/s")
        print(f"P       = {out['P']} (m; rad for an orientation)")
        if passive:
            print(f"passive ({', '.join(passive)}) = {out['passive']} rad")
        print(f"M_a     = {out['M']} kg m^2")
        print(f"C_a     = {out['C']} kg m^2/s")
        print(f"G_a     = {out['G']} N m")
    return 0


def _cmd_export(args: argparse.Namespace) -> int:
    from ..dynamics.c_export import export_c
    from ..dynamics.mechanism import load_mechanism
    from ..errors import InputError
    from ..interop.c_controller import export_controller
    from ..sim.scenario import load_scenario

    summary: dict = {"out": str(args.out)}
    if args.controller is None:
        given = [f for f, v in (("--surface", args.surface), ("--set", args.set),
                                ("--estimator", args.estimator)) if v]  # fmt: skip
        if given or args.scenario is not None:
            raise InputError(f"{', '.join(given) or '--scenario'} needs --controller NAME")
        mechanism = load_mechanism(args.mechanism or "five-bar")
        files = export_c(mechanism.functions(), Path(args.out), mechanism.c_target())
        summary["mechanism"] = mechanism.name
    else:
        if args.mechanism not in (None, "five-bar"):
            raise InputError(f"--mechanism {args.mechanism} with --controller: the deployable C "
                             "controller is exported for the five-bar only")  # fmt: skip
        controller = _controller_of(args)
        scenario = load_scenario(args.scenario or "paper")
        exported = export_controller(controller, scenario, Path(args.out), estimator=args.estimator)
        files = exported.files
        sc = exported.scenario
        summary.update({
            "controller": controller.name, "surface": controller.surface, "scenario": sc.name,
            "symbol": exported.symbol, "estimator": sc.sensors.estimator,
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


def _simulation_summary(result, scenario, integrator: str, reach_threshold: float) -> dict:
    from fivebar_smc.analysis.actuation import actuator_usage
    from fivebar_smc.analysis.signals import SignalError
    from fivebar_smc.analysis.summary import summarize

    onset_s = scenario.disturbance.onset_s

    head = {
        "controller": result.controller,
        "surface": result.surface,
        "scenario": result.scenario,
        "diverged": result.diverged,
        "diverged_at_s": result.diverged_at_s,
        "divergence_reason": result.divergence_reason,
    }
    try:
        metrics = summarize(result, disturbance_onset_s=onset_s, reach_threshold=reach_threshold)
    except SignalError as exc:  # too little of a run (it diverged at once): say so, not a number
        metrics = {"not_measured": str(exc)}
    try:
        limits = scenario.actuator.limits(result.n)
        metrics["actuator"] = {
            **actuator_usage(result, torque_limit_Nm=limits).as_dict(),
            "lag_s": scenario.actuator.lag_s,
        }
    except SignalError as exc:
        metrics["actuator"] = {"not_measured": str(exc)}
    tail = {
        "integrator": integrator,
        "simulated_s": float(result.t[-1]) if len(result.t) else 0.0,
        "wall_s": result.wall_s,
        "provenance": result.provenance,  # `simulate --from` this file runs it again
    }
    return {**head, **metrics, **tail}


def _write_simulation(out: Path, result, summary: dict) -> None:
    from ..storage.atomic import publish_folder

    def fill(folder: Path) -> None:
        result.to_npz(folder / "result.npz")
        result.to_csv(folder / "result.csv")
        result.plot(folder / "result.png")
        (folder / "summary.json").write_text(json.dumps(summary, indent=1))

    publish_folder(out, fill)


def _number(key: str, text: str) -> float:
    """A finite number, or a fraction ``a/b`` (``mu2=2/3``)."""
    num, slash, den = text.strip().partition("/")
    try:
        v = float(num) / float(den) if slash else float(num)
    except (ValueError, ZeroDivisionError):
        v = math.nan
    if not math.isfinite(v):
        raise ValueError(f"--set {key}={text!r}: needs a finite number or a fraction like 2/3")
    return v


def _setting(key: str, text: str, hint: object) -> object:
    """One ``--set KEY=VALUE`` read by the field's type: an enum by name, a scalar from one
    number, a per-joint field from one number (every joint) or one per joint (their count is
    checked against the mechanism's joints, :func:`~fivebar_smc.toolbox.controllers.for_joints`);
    an optional field takes ``none`` (or ``off``) for unset."""
    import types
    import typing

    from ..errors import InputError

    origin, args = typing.get_origin(hint), typing.get_args(hint)
    if origin in (typing.Union, types.UnionType) and type(None) in args:  # an option: off or one
        if text.strip().lower() in ("none", "off"):
            return None
        hint = next(a for a in args if a is not type(None))
        origin, args = typing.get_origin(hint), typing.get_args(hint)
    parts = text.split(",")
    try:
        if origin is typing.Literal:
            if text not in args:
                raise ValueError(f"--set {key}={text!r}: allowed {', '.join(map(str, args))}")
            return text
        if origin is tuple:  # per joint: checked against the mechanism's joints when it is built
            return tuple(_number(key, v) for v in parts)
        if len(parts) != 1:
            raise ValueError(f"--set {key}={text!r}: {key} is one number, not a list")
        if hint is int:
            v = _number(key, text)
            if not v.is_integer():
                raise ValueError(f"--set {key}={text!r}: needs a whole number")
            return int(v)
        return _number(key, text)
    except ValueError as exc:
        raise InputError(str(exc)) from None


def _controller_settings(controller: str, items: list[str]) -> dict[str, object]:
    """``KEY=VALUE`` pairs of ``--set``, read by the types of the controller's parameter
    class (see ``--list-params``); ``GROUP.FIELD`` for a group's (``rbf.width``,
    ``adaptation.sigma``)."""
    import dataclasses
    import typing

    from ..controllers import controller_classes
    from ..errors import InputError

    pcls = controller_classes(controller)[1]
    if pcls is None:
        if items:
            raise InputError(f"--set: controller {controller!r} takes no parameters")
        return {}
    hints = typing.get_type_hints(pcls)
    nested = {k: (h, typing.get_type_hints(h)) for k, h in hints.items()  # rbf., adaptation.
              if dataclasses.is_dataclass(h)}  # fmt: skip
    params: dict[str, object] = {}
    sub: dict[str, dict[str, object]] = {}
    for item in items:
        key, sep, text = item.partition("=")
        if not sep or not key:
            raise InputError(f"--set {item!r}: needs KEY=VALUE, e.g. --set mu2=2/3")
        head, dot, field = key.partition(".")
        if dot:
            if head not in nested:
                raise InputError(f"--set {key}: {controller} has no parameter group {head!r}"
                                 + (f"; allowed: {', '.join(nested)}" if nested else ""))  # fmt: skip
            sub_hints = nested[head][1]
            if field not in sub_hints:
                raise InputError(f"--set {key}: unknown; allowed: "
                                 + ", ".join(f"{head}.{f}" for f in sub_hints))  # fmt: skip
            sub.setdefault(head, {})[field] = _setting(key, text, sub_hints[field])
        elif key in hints and key not in nested:
            params[key] = _setting(key, text, hints[key])
        else:
            params[key] = text  # unknown or a group: make_controller names what is allowed
    params.update(sub)  # a group as a table: make_controller reads it as its dataclass
    return params


def _controller_of(args: argparse.Namespace, default: dict | None = None):
    """The controller of ``--controller``, ``--surface`` and ``--set`` (``surface=`` included),
    or, without ``--controller``, the scenario's ``[controller]`` table (``default``: its
    ``name`` and parameters, which ``--set`` overrides)."""
    from ..controllers import controller_classes, make_controller
    from ..errors import InputError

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
    settings = {**base, **_controller_settings(name, args.set)}
    surface = settings.pop("surface", None)
    if surface is not None and args.surface is not None and surface != args.surface:
        raise InputError(f"--surface {args.surface} and --set surface={surface} disagree")
    return make_controller(name, surface=args.surface or surface, **settings)


def _field_docs(cls: type) -> dict[str, str]:
    """First line of each field's entry in the class's numpydoc Attributes/Parameters."""
    import inspect
    import re

    doc = inspect.getdoc(cls) or ""
    out: dict[str, str] = {}
    for section in ("Attributes", "Parameters"):
        m = re.search(rf"^{section}\n-+\n(.*?)(?=^\w[\w ]*\n-{{3,}}|\Z)", doc, re.M | re.S)
        if not m:
            continue
        names: list[str] = []
        for line in m.group(1).splitlines():
            if line and not line.startswith(" "):
                names = [n.strip() for n in line.split(" : ")[0].split(",")]
                for name in names:
                    out.setdefault(name, "")
            elif line.strip():
                for name in names:
                    out[name] = (out[name] + " " + line.strip()).strip()
    return out


def _list_params(controller: str, as_json: bool) -> int:
    """Print every ``--set`` field of ``controller``: name, type, default, description."""
    import dataclasses
    import textwrap
    import typing
    import warnings as _w

    from ..controllers import controller_classes
    from ..errors import InputError

    pcls = controller_classes(controller)[1]
    if pcls is None:
        raise InputError(f"--list-params: controller {controller!r} takes no parameters")
    with _w.catch_warnings():
        _w.simplefilter("ignore")  # Table 2's defaults warn; listing them should not
        defaults = pcls()
    rows = []
    groups = [f.name for f in dataclasses.fields(pcls)
              if dataclasses.is_dataclass(typing.get_type_hints(pcls)[f.name])]  # fmt: skip
    for cls, obj, prefix in (
        (pcls, defaults, ""),
        *((type(getattr(defaults, g)), getattr(defaults, g), f"{g}.") for g in groups),
    ):
        docs, hints = _field_docs(cls), typing.get_type_hints(cls)
        for f in dataclasses.fields(cls):
            if f.name in groups and cls is pcls:
                continue
            hint = hints[f.name]
            kind = ("one of " + ", ".join(map(str, typing.get_args(hint)))
                    if typing.get_origin(hint) is typing.Literal
                    else "per joint: 1 or n numbers" if typing.get_origin(hint) is tuple
                    else getattr(hint, "__name__", str(hint)))  # fmt: skip
            rows.append({"name": prefix + f.name, "type": kind, "default": getattr(obj, f.name),
                         "description": docs.get(f.name, "")})  # fmt: skip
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


def _provenance_file(path: Path) -> dict:
    """The ``provenance`` of a ``simulate --out`` folder, its ``summary.json`` or ``result.npz``."""
    from ..errors import InputError
    from ..sim.result import read_npz_metadata
    from ..storage.reading import parse_json, read_settings_text

    path = path / "summary.json" if path.is_dir() else path
    what = f"--from {str(path)!r}"
    try:
        if path.suffix == ".npz":
            record = read_npz_metadata(path)
        else:
            record = parse_json(read_settings_text(path, "--from"), what)
    except InputError as exc:
        raise InputError(f"{what}: not a result of simulate --out ({exc})") from None
    if not isinstance(record, dict) or not record.get("provenance"):
        raise InputError(f"--from {str(path)!r}: holds no provenance (made by an older version?)")
    return record["provenance"]


def _cmd_simulate(args: argparse.Namespace) -> int:
    from ..errors import InputError
    from ..sim.experiment import parts_of, run_experiment
    from ..sim.integration import Integration
    from ..sim.scenario import load_scenario
    from .progress import stderr_progress

    if args.list_params:
        if not args.controller:
            raise InputError("--list-params needs --controller NAME")
        return _list_params(args.controller, args.json)
    if args.from_file:
        given = [f for f, v in (("--controller", args.controller), ("--surface", args.surface),
                                ("--set", args.set), ("--duration", args.duration), ("--dt", args.dt))
                 if v]  # fmt: skip
        if given:
            raise InputError(f"--from replaces {', '.join(given)}: the file names the whole run")
        controller, scenario, integration, plant = parts_of(
            _provenance_file(Path(args.from_file)), args.allow_import
        )
    else:
        scenario = load_scenario(args.scenario)
        controller = _controller_of(args, dict(scenario.controller))
        if args.mechanism is not None:
            scenario = _with_mechanism(scenario, args.mechanism)
        integration = Integration(method=args.integrator, dt=args.dt, rtol=args.rtol, atol=args.atol,
                                  backend=args.backend, save_every=args.save_every)  # fmt: skip
        plant = args.plant
    steps = round((args.duration or scenario.duration_s) / (integration.dt or scenario.dt_s))
    # A long run (over 1e5 steps, a variable-step solver or MuJoCo's Python loop) says what it does.
    long = steps > 100_000 or integration.method != "rk4" or plant == "mujoco"
    progress = stderr_progress("simulate", args.quiet or not long)
    stages = 3 if args.out else 2
    what = f"{steps} steps of {controller.name} on {scenario.name} ({plant}, {integration.method})"
    progress(1, stages, what)
    result = run_experiment(controller, scenario, duration=args.duration, integration=integration,
                            on_divergence="return", plant=plant)  # fmt: skip
    progress(2, stages, "metrics")
    summary = _simulation_summary(result, scenario, integration.method, args.reach_threshold)
    if args.out:
        progress(3, stages, f"writing {args.out}")
        _write_simulation(Path(args.out), result, summary)
    if args.json:
        print(json.dumps(summary))
        return 0
    label = result.controller + (f" ({result.surface})" if result.surface else "")
    print(
        f"{label} on {result.scenario}: {summary['simulated_s']:.4g} s simulated in {result.wall_s:.3f} s wall"
    )
    if "not_measured" in summary:
        print(f"  metrics not measured: {summary['not_measured']}")
    for name, w in summary.get("tracking", {}).items():
        mx = ", ".join("-" if v is None else f"{v:.3g}" for v in w["max_joint_error_rad"])
        ee = "-" if w["max_ee_error_m"] is None else f"{w['max_ee_error_m']:.3g}"
        print(f"  {name:9s} max |e| = [{mx}] rad, max |P - Pd| = {ee} m")
    act = summary["actuator"]
    if "peak_abs_u_Nm" in act:
        peak = ", ".join(f"{v:.3g}" for v in act["peak_abs_u_Nm"])
        limit = act["torque_limit_Nm"]
        at = (", at the limit in " + ", ".join(f"{v:.1%}" for v in act["saturated_fraction"])
              + " of samples") if limit else " (unlimited)"  # fmt: skip
        print(f"  actuator  peak |u| = [{peak}] N m{at}")
    if args.out:
        print(f"  wrote {args.out}/result.npz, result.csv, result.png, summary.json")
    if result.diverged:
        print(
            f"fivebar-smc simulate: error: diverged at t = {result.diverged_at_s:.4g} s: {result.divergence_reason}",
            file=sys.stderr,
        )
        return 1
    return 0


def _with_mechanism(scenario, mechanism: str):
    """``scenario`` on ``mechanism`` (``--mechanism``), checked now: a five-bar ``[plant]``
    does not carry over to another mechanism, which starts from its own defaults."""
    from dataclasses import replace

    from ..dynamics.mechanism import load_mechanism
    from ..dynamics.parameters import FiveBarParameters

    load_mechanism(mechanism)  # a bad name or file: one line, exit 2, before anything runs
    if mechanism == scenario.mechanism:
        return scenario
    return replace(scenario, mechanism=mechanism, plant=FiveBarParameters(), parameters=())


def _cmd_sweep(args: argparse.Namespace) -> int:
    from ..sim.scenario import load_scenario
    from ..studies.sweep import run_sweep
    from .sweep_output import write_sweep

    controller = _controller_of(args)
    scenario = load_scenario(args.scenario)

    tty = sys.stderr.isatty()
    shown = [0]

    def progress(done: int, total: int, elapsed: float) -> None:
        if args.quiet:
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

    result = run_sweep(controller, scenario, args.samples, seed=args.seed, scheduler=args.scheduler,
                       chunk=args.chunk, progress=progress)  # fmt: skip
    if args.out:
        write_sweep(result, Path(args.out))
    out = {"samples": result.samples, "seed": result.seed, "wall_s": result.wall_s,
           "sims_per_s": result.samples / result.wall_s, "metrics": result.summary()}  # fmt: skip
    if args.json:
        print(json.dumps(out))
        return 0
    print(
        f"{result.controller}: {result.samples} samples in {result.wall_s:.2f} s ({out['sims_per_s']:.1f} sims/s)"
    )
    print(f"  diverged: {out['metrics']['diverged_fraction']:.1%}")
    for m, st in out["metrics"].items():
        if isinstance(st, dict) and st:
            print(f"  {m:32s} median {st['p50']:.3g}  p95 {st['p95']:.3g}  max {st['max']:.3g}")
    if args.out:
        print(f"  wrote {args.out}/samples.csv, summary.json, histograms.png")
    return 0


def _gain_range(text: str):
    """``--gain FIELD=LOW:HIGH[:log|linear]`` as a :class:`GainRange`."""
    from ..controllers.gains import GainRange
    from ..errors import InputError

    field, _, spec = text.partition("=")
    parts = spec.split(":")
    if not field or len(parts) not in (2, 3):
        raise InputError(f"--gain {text!r}: needs FIELD=LOW:HIGH or FIELD=LOW:HIGH:linear")
    try:
        low, high = _number(field, parts[0]), _number(field, parts[1])
    except ValueError:
        raise InputError(f"--gain {text!r}: LOW and HIGH must be finite numbers") from None
    return GainRange(field, low, high, parts[2] if len(parts) == 3 else "log")


def _cmd_tune(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from ..controllers.gains import gain_values, search_space
    from ..sim.scenario import load_scenario
    from ..storage.atomic import publish_folder
    from ..studies.tuning import TuningSettings, tune
    from .progress import stderr_progress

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
    rate = result.evaluations / result.wall_s
    print(f"{result.controller} on {result.scenario}: {result.evaluations} simulations in "
          f"{result.wall_s:.1f} s ({rate:.0f} sims/s), {result.generations} generations, seed {result.seed}")  # fmt: skip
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
        if fig is None:
            print(f"  {label:9s} no feasible run within the budgets")
            continue
        verdict = "feasible" if fig["feasible"] else "infeasible"
        print(f"  {label:9s} objective {fig['objective']:.4g} rad, peak |u| {fig['peak_abs_u_Nm']:.3g} N m, "
              f"TV(u)/s {fig['max_tv_per_s']:.3g} N m/s ({verdict})")  # fmt: skip
    if best:
        sets = " ".join(f"--set {k}={v!r}" for k, v in best.items())
        kept = [x for x in args.set if x.partition("=")[0] not in best]
        given = [f"--surface {args.surface}" if args.surface else "", *(f"--set {x}" for x in kept),
                 f"--duration {args.duration!r}" if args.duration else "", sets]  # fmt: skip
        print(f"  re-run: fivebar-smc simulate --controller {controller.name} --scenario "
              f"{args.scenario} " + " ".join(x for x in given if x))  # fmt: skip
    if args.out:
        print(f"  wrote {args.out}/tuning.json")
    return 0


def _cmd_report(args: argparse.Namespace) -> int:
    from .progress import stderr_progress
    from .reproduction_report import build_report

    result = build_report(Path(args.out), duration=args.duration,
                          progress=stderr_progress("report", args.quiet))  # fmt: skip
    if args.json:
        print(json.dumps(result))
    else:
        what = "wrote" if result["written"] else "unchanged (not rewritten):"
        print(f"{what} {result['path']} and {len(result['figures'])} figures in "
              f"{result['seconds']:.1f} s")  # fmt: skip
        n = result["tuning_recomputed"]
        print(f"  tuned comparison: {n} tuning run(s) recomputed, the others read from the cache")
        print(f"  beyond the five-bar: {result['beyond_recomputed']} run(s) recomputed, the others "
              "read from the cache")  # fmt: skip
        print(f"  long horizons: {result['long_horizons_recomputed']} row(s) recomputed, the "
              "others read from the cache")  # fmt: skip
        for c in result["claims"]:
            print(f"  {c['claim']}\n      -> {c['verdict']}")
    return 0


def _cmd_analyze(args: argparse.Namespace) -> int:
    from fivebar_smc.analysis.chatter import chattering
    from fivebar_smc.analysis.saved import load_saved
    from fivebar_smc.analysis.signals import SignalError
    from fivebar_smc.analysis.summary import summarize

    from ..errors import InputError

    flags = {"disturbance_onset_s": "--onset", "reach_threshold": "--reach-threshold",
             "cutoff_hz": "--cutoff"}  # fmt: skip
    try:
        result = load_saved(args.file)
        metrics = summarize(result, disturbance_onset_s=args.onset, reach_threshold=args.reach_threshold,
                            cutoff_hz=args.cutoff)  # fmt: skip
        if "cutoff" in args.given:  # a given cut-off must suit the data (the default: not measured)
            chattering(result, cutoff_hz=args.cutoff)
    except SignalError as exc:  # bad file or data (SavedResultError is one): exit 2
        message, name = str(exc), exc.parameter
        if name in flags and message.startswith(f"{name}="):
            message = f"{flags[name]} {message[len(name) + 1 :]}"
        raise InputError(message) from None
    end = float(result.t[-1])
    if "onset" in args.given and args.onset < float(result.t[0]):
        raise InputError(
            f"--onset {args.onset:g}: before the data start (t = {float(result.t[0]):g} s)"
        )
    if "onset" in args.given and args.onset > end:  # the default past a short run: not measured
        raise InputError(f"--onset {args.onset:g}: past the end of the data (t ends at {end:g} s); "
                         f"allowed at most {end:g}")  # fmt: skip
    if args.json:
        print(json.dumps(metrics))
        return 0

    def show(v, unit: str = "") -> str:  # None: a figure the data cannot give
        if isinstance(v, list):
            if all(x is None for x in v):
                return "not measured"
            return "[" + ", ".join(show(x) for x in v) + "]" + (f" {unit}" if unit else "")
        if v is None:
            return "not measured"
        if isinstance(v, bool):
            return "yes" if v else "no"
        return f"{v:.4g}" + (f" {unit}" if unit else "")

    ch = metrics["chattering"]
    print(f"{args.file}:")
    for name, w in metrics.get("tracking", {}).items():
        print(f"  tracking {name:9s} max |e| = {show(w['max_joint_error_rad'], 'rad')}, "
              f"max |P - Pd| = {show(w['max_ee_error_m'], 'm')}")  # fmt: skip
    print(f"  chattering: TV/s = {show(ch['tv_per_s'], 'N m/s')}, power above {ch['cutoff_hz']:g} Hz = "
          f"{show(ch['hf_power_fraction'])}, dominant = {show(ch['dominant_hf_hz'], 'Hz')}")  # fmt: skip
    print(f"  reaching time = {show(metrics['reaching_time_s'], 's')}, "
          f"after the disturbance = {show(metrics['rereaching_time_s'], 's')}")  # fmt: skip
    ly = metrics["lyapunov"]
    print(f"  Lyapunov: V(0) = {show(ly['V0'])}, time to V <= {ly['threshold']:g} = "
          f"{show(ly['time_below_threshold_s'], 's')}, bound V' <= -varpi|s| holds: "
          f"{show(ly['bound_holds'])}")  # fmt: skip
    return 0


def _cmd_bench(args: argparse.Namespace) -> int:
    from .bench import bench_derivation, bench_paths, bench_peers, bench_robot, bench_simulation
    from .progress import stderr_progress

    run = {"paths": bench_paths, "derivation": bench_derivation, "simulation": bench_simulation,
           "robot": bench_robot, "peers": bench_peers}[args.target]  # fmt: skip
    progress = stderr_progress(f"bench {args.target}", args.quiet)
    figures = run(args.repeats, progress=progress) if args.repeats else run(progress=progress)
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
    p.add_argument("--mechanism", default=None, metavar="NAME|FILE.toml",
                   help="write OUT/mechanisms/NAME.md for this mechanism instead: five-bar, "
                        "two-link-arm, three-link-arm, four-bar, or a description FILE.toml")  # fmt: skip
    p.add_argument(
        "--force", action="store_true", help="re-derive and re-check, ignoring the cache"
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--json", action="store_true", help="print a JSON object and nothing else")
    p.set_defaults(run=_cmd_derive, writes=("derivation.md", "mechanisms/"))

    p = sub.add_parser(
        "report", help="the main job: run the paper's experiment, analyse, write reports/"
    )
    p.add_argument("--out", default="reports", help="folder of the reports (default: reports)")
    p.add_argument(
        "--duration",
        type=_positive("--duration"),
        metavar="S",
        help="horizon of every run (default 10 s)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--json", action="store_true", help="print a JSON object and nothing else")
    p.set_defaults(run=_cmd_report, writes=("reproduction.md", "derivation.md", "figures/"))

    mechanism_help = ("five-bar (default), two-link-arm, three-link-arm, four-bar, or a "
                      "description FILE.toml (docs/mechanisms.md)")  # fmt: skip
    p = sub.add_parser("dynamics", help="M_a, C_a, G_a, P and passive angles at one configuration")
    p.add_argument("--mechanism", default="five-bar", metavar="NAME|FILE.toml", help=mechanism_help)
    p.add_argument("--theta", required=True, type=_numbers("--theta"), metavar="T1,T2,...",
                   help="actuated angles (rad), one per actuated joint, in the description's "
                        "convention (the five-bar's: absolute, counter-clockwise from +x)")  # fmt: skip
    p.add_argument("--dtheta", default=None, type=_numbers("--dtheta"), metavar="W1,W2,...",
                   help="actuated rates (rad/s), default zeros")  # fmt: skip
    p.add_argument("--r-scale", default=1.0, type=_positive("--r-scale"), metavar="S",
                   help="scale of every centre-of-mass distance (0.9: the controllers' model)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print a JSON object and nothing else")
    p.set_defaults(run=_cmd_dynamics)

    from fivebar_smc.analysis.reaching import REACH_THRESHOLD

    from ..controllers import CONTROLLERS
    from ..controllers.ifotsmc import SURFACES
    from ..sim.integration import BACKENDS, INTEGRATORS, Integration

    defaults = Integration()

    p = sub.add_parser("simulate", help="simulate one controller tracking the circle")
    p.add_argument("--controller", metavar="NAME|package.module:Class",
                   help=f"the control law (or --from): {', '.join(CONTROLLERS)}, a user's "
                        "controller (docs/controllers.md)")  # fmt: skip
    p.add_argument("--from", dest="from_file", metavar="FILE",
                   help="run again what a simulate --out made: its folder, summary.json or result.npz "
                        "(the whole run: controller, parameters, scenario, integration, plant)")  # fmt: skip
    p.add_argument("--allow-import", action="append", default=[], metavar="MODULE",
                   help="let a user controller (package.module:Class) named by --from's record or "
                        "the scenario file import MODULE, which runs its code (repeatable)")  # fmt: skip
    p.add_argument("--surface", choices=list(SURFACES),
                   help="IFOTSMC sliding surface (default full-order); only for ifotsmc and ifotsmc-model")  # fmt: skip
    p.add_argument("--scenario", default="paper", metavar="NAME|FILE.toml",
                   help="built-in paper (default), nominal, smooth-friction, or a TOML file")  # fmt: skip
    p.add_argument("--mechanism", default=None, metavar="NAME|FILE.toml",
                   help="run on this mechanism instead of the scenario's: " + mechanism_help)  # fmt: skip
    p.add_argument("--backend", default=defaults.backend, choices=list(BACKENDS),
                   help="rk4 rollout as compiled C (default, cached; falls back to the VM without a C "
                        "compiler) or in CasADi's virtual machine; same results to the bit")  # fmt: skip
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a controller parameter, e.g. --set mu2=2/3 --set K_V=20,20 --set rbf.width=2 "
                        "--set surface=printed (repeatable; --list-params shows them all)")  # fmt: skip
    p.add_argument("--list-params", action="store_true",
                   help="list the --set parameters of --controller with type and default, and exit")  # fmt: skip
    p.add_argument("--plant", default="model", choices=["model", "mujoco"],
                   help="model: our derived dynamics through CasADi (default); mujoco: the five-bar "
                        "built in MuJoCo, controller sampled at the step")  # fmt: skip
    p.add_argument(
        "--duration", type=_positive("--duration"), metavar="S", help="override the horizon (s)"
    )
    p.add_argument("--dt", type=_positive("--dt"), metavar="S", help="override the step (s)")
    p.add_argument("--save-every", type=_whole("--save-every"), default=defaults.save_every,
                   metavar="N", help="keep every N-th sample (default 1); for long horizons: the "
                   "compiled rollout never holds the others")  # fmt: skip
    p.add_argument("--integrator", default=defaults.method, choices=list(INTEGRATORS),
                   help="rk4 (fixed step, default) or a variable-step SUNDIALS solver")  # fmt: skip
    p.add_argument("--rtol", type=_positive("--rtol"), default=defaults.rtol,
                   help=f"variable-step relative tolerance (default {defaults.rtol:g})")  # fmt: skip
    p.add_argument("--atol", type=_positive("--atol"), default=defaults.atol,
                   help=f"variable-step absolute tolerance (default {defaults.atol:g})")  # fmt: skip
    p.add_argument("--reach-threshold", type=_positive("--reach-threshold"), default=REACH_THRESHOLD,
                   metavar="EPS", help=f"band |s| <= EPS for the reaching times (default {REACH_THRESHOLD:g}); "
                   "the Lyapunov threshold is n EPS^2 / 2")  # fmt: skip
    p.add_argument(
        "--out", metavar="DIR", help="write result.npz, result.csv, result.png, summary.json"
    )
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines on stderr (shown only for long runs)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print a JSON object and nothing else")
    p.set_defaults(run=_cmd_simulate,
                   writes=("result.npz", "result.csv", "result.png", "summary.json"))  # fmt: skip

    p = sub.add_parser(
        "analyze",
        help="metrics of a saved result (NPZ/CSV from simulate --out, or any CSV with t, u…, s…)",
    )
    p.add_argument("file", help="result.npz, a CSV file, or a folder simulate --out wrote")

    class _Given(argparse.Action):  # notes the flags given, not defaulted, in args.given
        def __call__(self, parser, namespace, values, option_string=None):
            setattr(namespace, self.dest, values)
            namespace.given = (*namespace.given, self.dest)

    p.add_argument("--onset", type=float, default=3.0, action=_Given, metavar="S",
                   help="disturbance onset for re-reaching (s; default 3, the paper's; a run that ends "
                        "before the default gets 'not measured', a given S past the end is an error)")  # fmt: skip
    p.add_argument("--reach-threshold", type=_positive("--reach-threshold"), default=REACH_THRESHOLD,
                   metavar="EPS", help=f"band |s| <= EPS for the reaching times (default {REACH_THRESHOLD:g}); "
                   "the Lyapunov threshold is n EPS^2 / 2")  # fmt: skip
    p.add_argument("--cutoff", type=_positive("--cutoff"), default=50.0, action=_Given, metavar="HZ",
                   help="chattering cut-off (Hz; default 50; at or above the data's Nyquist frequency "
                        "the default gets 'not measured', a given HZ is an error)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print a JSON object and nothing else")
    p.set_defaults(run=_cmd_analyze, given=())

    p = sub.add_parser("sweep", help="Monte-Carlo over the scenario's uncertainty ranges")
    p.add_argument("--controller", required=True, choices=list(CONTROLLERS))
    p.add_argument(
        "--surface", choices=list(SURFACES), help="IFOTSMC sliding surface (default full-order)"
    )
    p.add_argument("--samples", required=True, type=_whole("--samples"), metavar="N")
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
    p.add_argument(
        "--scheduler", metavar="ADDRESS", help="a Dask distributed scheduler, e.g. tcp://host:8786"
    )
    p.add_argument(
        "--chunk",
        type=_whole("--chunk"),
        default=256,
        help="samples per batched rollout, and per task on a Dask cluster (default 256; each lane "
        "group is reduced as it finishes, so memory does not grow with it)",
    )
    p.add_argument("--out", metavar="DIR", help="write samples.csv, summary.json, histograms.png")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    p.add_argument("--json", action="store_true", help="print a JSON object and nothing else")
    p.set_defaults(run=_cmd_sweep, writes=("samples.csv", "summary.json", "histograms.png"))

    p = sub.add_parser("tune", help="tune a controller's gains on a scenario (differential "
                                    "evolution over batched compiled runs)")  # fmt: skip
    p.add_argument("--controller", required=True, choices=list(CONTROLLERS))
    p.add_argument(
        "--surface", choices=list(SURFACES), help="IFOTSMC sliding surface (default full-order)"
    )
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
    p.add_argument(
        "--scheduler", metavar="ADDRESS", help="a Dask distributed scheduler, e.g. tcp://host:8786"
    )
    p.add_argument(
        "--out", metavar="DIR", help="write tuning.json (the result with its provenance)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--json", action="store_true", help="print a JSON object and nothing else")
    p.set_defaults(run=_cmd_tune, writes=("tuning.json",))

    p = sub.add_parser("export", help="write C of the dynamics functions, or (--controller) a "
                                      "deployable C controller with its simulated robot")  # fmt: skip
    p.add_argument("--out", required=True, help="folder to write (its files replaced atomically)")
    p.add_argument("--mechanism", default=None, metavar="NAME|FILE.toml",
                   help="whose dynamics to export: " + mechanism_help)  # fmt: skip
    p.add_argument("--controller", choices=list(CONTROLLERS),
                   help="export this law as a sampled-data C controller (state struct, init, step)")  # fmt: skip
    p.add_argument("--surface", choices=list(SURFACES), help="IFOTSMC surface (with --controller)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="a controller parameter, as for simulate")  # fmt: skip
    p.add_argument("--scenario", default=None, metavar="NAME|FILE.toml",
                   help="the controllers' model, the hardware and the simulated robot (default paper)")  # fmt: skip
    p.add_argument("--estimator", choices=["difference", "filtered", "levant"],
                   help="velocity/acceleration estimator inside the controller (default: the "
                        "scenario's, or difference where its sensors are ideal)")  # fmt: skip
    p.add_argument("--json", action="store_true", help="print a JSON object and nothing else")
    p.set_defaults(run=_cmd_export)

    p = sub.add_parser("bench", help="benchmarks that print figures (not timed tests)")
    p.add_argument("target", nargs="?", default="paths",
                   choices=["paths", "derivation", "simulation", "robot", "peers"],
                   help="paths (default): one simulation by every path (DESIGN §8), and robot's "
                        "figures; derivation; simulation: every controller; robot: sampled-data "
                        "runs against the continuous one, and the exported C controller's step; "
                        "peers: ours against numba and JAX ports (pip install '.[bench]')")  # fmt: skip
    p.add_argument(
        "--repeats",
        default=None,
        type=_whole("--repeats"),
        help="repeats of each timing (median; default 11 for paths, 5 otherwise)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress lines on stderr")
    p.add_argument("--json", action="store_true", help="print a JSON object and nothing else")
    p.set_defaults(run=_cmd_bench)
    return parser


def _one_line_warning(message, category, filename, lineno, line=None) -> str:
    return f"fivebar-smc: warning: {message}\n"


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    if argv is None and hasattr(signal, "SIGPIPE"):
        # As a command in a pipe (`... | head`): end quietly when the reader stops reading.
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    warnings.formatwarning = _one_line_warning
    argv = _join_signed_values(list(sys.argv[1:] if argv is None else argv))
    args = build_parser().parse_args(argv)
    try:
        if getattr(args, "out", None):  # every writing command: checked before any computation
            check_output_folder(Path(args.out), getattr(args, "writes", ()))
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
