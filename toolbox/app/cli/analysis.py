"""``analyze``: the metrics of a saved result (a ``simulate --out`` folder, its NPZ or CSV,
or any CSV with ``t``, ``u…``, ``s…``), or of a robot's log (a ROS bag or MCAP file, through
a mapping from topics and fields to the signals)."""

from __future__ import annotations

import argparse
import json
import math
import pathlib

from .arguments import _add_json, _add_reach_threshold, _positive

#: Each command's line in ``fivebar-smc --help`` (listed there without building its options).
HELP = {
    "analyze": "metrics of a saved result (NPZ/CSV from simulate --out, or any CSV with t, u…, s…)",
}


class _Given(argparse.Action):
    """Store the value and note the flag in ``args.given``: a value the user gave is held to
    the data more strictly than the default is."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        namespace.given = (*namespace.given, self.dest)


#: The flag of each option of :func:`~fivebar_smc.analysis.summary.summarize`, for messages.
_FLAGS = {"disturbance_onset_s": "--onset", "reach_threshold": "--reach-threshold",
          "cutoff_hz": "--cutoff", "window": "--window", "detrend": "--detrend"}  # fmt: skip


def _onset(text: str) -> float | None:
    """``--onset S`` (s; its range is checked with the data), or ``none``: no disturbance."""
    if text.strip().lower() == "none":
        return None
    try:
        value = float(text)
    except ValueError:
        value = float("nan")
    if not math.isfinite(value):  # in the CLI's words (the API's would name None)
        raise argparse.ArgumentTypeError(f"{text!r}: needs a finite time in s, or none")
    return value


def _window(text: str) -> tuple[float, float | None]:
    """``--window A:B`` (s), ``B`` empty for the last sample: ``start <= t < end``."""
    a, sep, b = text.partition(":")
    try:
        start = float(a)
        end = None if b.strip() == "" else float(b)
    except ValueError:
        start = float("nan")
    ok = sep and math.isfinite(start) and (end is None or (math.isfinite(end) and start < end))
    if not ok:
        raise argparse.ArgumentTypeError(f"{text!r}: needs A:B in s with A < B (B empty: "
                                         "to the last sample), e.g. --window 1:3")  # fmt: skip
    return start, end


def _load(args: argparse.Namespace):
    """The signals of ``args.file``: a log by its mapping (``--mapping`` file, then ``--map``
    flags), else a saved result."""
    from fivebar_smc.analysis.logs import (
        LOG_SUFFIXES,
        is_log,
        load_log,
        mapping_from_table,
        parse_map,
    )
    from fivebar_smc.analysis.saved import SAVED_READERS, load_saved

    from ...errors import InputError
    from ...storage.reading import parse_toml, read_settings_text

    if not is_log(args.file):
        path = pathlib.Path(args.file)
        if path.is_file() and path.suffix not in SAVED_READERS:  # said with the logs too
            raise InputError(f"{str(path)!r}: allowed a {' or '.join(SAVED_READERS)} file, a "
                             "folder simulate --out wrote, or a robot's log "
                             f"({', '.join(LOG_SUFFIXES)}, or a ROS 2 bag's folder)")  # fmt: skip
        return load_saved(path, resample=args.resample)
    mapping = {}
    if args.mapping:
        what = f"mapping file {args.mapping!r}"
        mapping = mapping_from_table(
            parse_toml(read_settings_text(args.mapping, "mapping file"), what), what
        )
    return load_log(args.file, {**mapping, **parse_map(args.map)}, resample=args.resample)


#: Where ``analyze``'s disturbance onset came from (``disturbance_onset_from`` in JSON), in words.
_ONSET_FROM = {
    "--onset": "given: --onset",
    "scenario": "the scenario the file records",
    "assumed": "assumed: the paper's, as the file records no scenario; --onset S or none sets it",
}


def _measured(args: argparse.Namespace) -> tuple[object, dict]:
    """The saved result of ``args.file`` and its metrics, with the onset used and where it
    came from (``disturbance_onset_from``: ``--onset``, ``scenario`` or ``assumed``); bad
    data or options exit 2, named by their flags."""
    from fivebar_smc.analysis.chatter import chattering
    from fivebar_smc.analysis.signals import SignalError
    from fivebar_smc.analysis.summary import recorded_usage, summarize
    from fivebar_smc.analysis.tracking import recorded_onset

    from ...errors import InputError

    result = None
    try:
        result = _load(args)
        source = "--onset"
        if "onset" not in args.given:  # the run's own scenario, where the file records it
            args.onset, source = recorded_onset(result)
        metrics = summarize(result, disturbance_onset_s=args.onset, reach_threshold=args.reach_threshold,
                            cutoff_hz=args.cutoff, window=args.window, detrend=args.detrend)  # fmt: skip
        try:
            metrics["actuator"] = recorded_usage(result, args.window)
        except SignalError as exc:  # torques it cannot read (not finite): said, not a number
            metrics["actuator"] = {"not_measured": str(exc)}
        if "cutoff" in args.given:  # a given cut-off must suit the data (the default: not measured)
            chattering(result, cutoff_hz=args.cutoff, window=args.window)
    except SignalError as exc:  # bad file or data (SavedResultError is one): exit 2
        message, name = str(exc), exc.parameter
        if name in _FLAGS and message.startswith(f"{name}="):
            message = f"{_FLAGS[name]} {message[len(name) + 1 :]}"
        if "not evenly spaced" in message and result is not None and not args.resample:
            message += "; --resample does (a log or a saved file)"
        raise InputError(message) from None
    # Said even when it was a default: a log with no disturbance is not read as one with it.
    metrics["disturbance_onset_from"] = source
    end = float(result.t[-1])
    if "onset" not in args.given or args.onset is None:
        return result, metrics
    if args.onset < float(result.t[0]):
        raise InputError(
            f"--onset {args.onset:g}: before the data start (t = {float(result.t[0]):g} s)"
        )
    if args.onset > end:  # the default past a short run: not measured
        raise InputError(f"--onset {args.onset:g}: past the end of the data (t ends at {end:g} s); "
                         f"allowed at most {end:g}")  # fmt: skip
    return result, metrics


def _show(v, unit: str = "", none: str = "not measured") -> str:
    """A figure in words; None is a figure the data cannot give (``none`` says how)."""
    if isinstance(v, list):
        if all(x is None for x in v):
            return none
        return "[" + ", ".join(_show(x, none=none) for x in v) + "]" + (f" {unit}" if unit else "")
    if v is None:
        return none
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v:.4g}" + (f" {unit}" if unit else "")


def _reaching(times: list, status: list) -> str:
    """Reaching times with their statuses: a time, ``not reached`` or ``not measured``."""
    if all(x is not None for x in times):
        return _show(times if len(times) > 1 else times[0], "s")
    words = [f"{x:.4g} s" if x is not None else st for x, st in zip(times, status, strict=True)]
    same = len(set(words)) == 1 and times[0] is None  # one word for every joint
    return words[0] if len(words) == 1 or same else "[" + ", ".join(words) + "]"


def _chattering_lines(ch: dict) -> list[str]:
    """The chattering figures in words: the spectrum's, or why there is none; TV and the
    largest step with what samples missing (every N-th kept, gaps) make of them."""

    def why(text: str | None, lead: str = "") -> str:
        return "" if text is None else f" ({lead}{text})"

    tv = _show(ch["tv_per_s"], "N m/s") + why(ch.get("tv_lower_bound"), "a lower bound: ")
    step = (_show(ch["max_step_jump"], "N m") + why(ch.get("max_step_not_measured"))
            + why(ch.get("max_step_lower_bound"), "a lower bound: "))  # fmt: skip
    lines = [f"  chattering: TV/s = {tv}, largest step = {step}"]
    why_not = ch["spectrum_not_measured"]
    if why_not is not None and all(x is None for x in ch["hf_power_fraction"]):
        lines.append(f"  spectrum: not measured ({why_not})")
        return lines
    dominant = [
        "no dominant oscillation" if f is None else f"{f:.4g} Hz of amplitude {a:.4g} N m"
        for f, a in zip(ch["dominant_hf_hz"], ch["dominant_hf_amplitude"], strict=True)
    ]
    lines.append(f"  power at and above {ch['cutoff_hz']:g} Hz = {_show(ch['hf_power_fraction'])} "
                 f"(detrend {ch['detrend']}); dominant oscillation = "
                 + (dominant[0] if len(dominant) == 1 else "[" + ", ".join(dominant) + "]"))  # fmt: skip
    if why_not is not None:  # some signals measured, the others without power to share
        lines.append(f"  spectrum: not measured for {why_not}")
    return lines


def _cmd_analyze(args: argparse.Namespace) -> int:
    from fivebar_smc.analysis.actuation import usage_text
    from fivebar_smc.analysis.tracking import window_note

    result, metrics = _measured(args)
    notes = list(getattr(result, "notes", ()))  # how a log's signals were made
    if args.json:
        print(json.dumps({**metrics, "log_notes": notes} if notes else metrics))
        return 0
    ch = metrics["chattering"]
    w = metrics["window"]
    over = "" if w is None else f" over [{w[0]:g}, {'end' if w[1] is None else f'{w[1]:g}'}) s"
    print(f"{args.file}{over}:")
    for note in notes:
        print(f"  log: {note}")
    onset = metrics["disturbance_onset_s"]
    print(f"  disturbance onset = {'none' if onset is None else f'{onset:g} s'} "
          f"({_ONSET_FROM[metrics['disturbance_onset_from']]})")  # fmt: skip
    ee_units = metrics.get("ee_error_units")
    for name, tw in metrics.get("tracking", {}).items():
        path = (
            "" if ee_units is None else f", max |P - Pd| = {_show(tw['max_ee_error_m'], ee_units)}"
        )
        print(f"  tracking {name:9s} max |e| = {_show(tw['max_joint_error_rad'], 'rad')}{path}"
              f"{window_note(tw)}")  # fmt: skip
    print("\n".join(_chattering_lines(ch)))
    print(f"  actuator: {usage_text(metrics['actuator'])}")
    line = f"  reaching time = {_reaching(metrics['reaching_time_s'], metrics['reaching_status'])}"
    if "rereaching_time_s" in metrics:
        line += (", after the disturbance = "
                 f"{_reaching(metrics['rereaching_time_s'], metrics['rereaching_status'])}")  # fmt: skip
    print(line)
    ly = metrics["lyapunov"]
    print(f"  Lyapunov: V(0) = {_show(ly['V0'])}, time to V <= {ly['threshold']:g} = "
          f"{_show(ly['time_below_threshold_s'], 's', 'not reached')}, bound V' <= -varpi|s| holds: "
          f"{_show(ly['bound_holds'])}")  # fmt: skip
    return 0


def add_parsers(sub: argparse._SubParsersAction) -> None:
    """Add ``analyze`` to the subcommands ``sub``.

    Parameters
    ----------
    sub : argparse._SubParsersAction
        What ``add_subparsers`` returned for ``fivebar-smc``.
    """
    p = sub.add_parser(
        "analyze",
        help=HELP["analyze"],
    )
    p.add_argument("file", help="result.npz, a CSV file, a folder simulate --out wrote, or a robot's "
                                "log: a ROS 1 .bag, a ROS 2 bag (folder, .db3, .mcap) or an MCAP file")  # fmt: skip
    p.add_argument("--onset", type=_onset, default=3.0, action=_Given, metavar="S",
                   help="disturbance onset for re-reaching and the 'disturbed' window (s; default: the "
                        "scenario's the file records, else 3, the paper's; 'none': no disturbance; a run that ends before the default gets "
                        "'not measured', a given S past the end is an error)")  # fmt: skip
    p.add_argument("--window", type=_window, default=None, metavar="A:B",
                   help="every figure from the samples with A <= t < B only (s; B empty: to the "
                        "end); reaching times count from A. Default: the whole file")  # fmt: skip
    p.add_argument(
        "--detrend",
        choices=("constant", "linear"),
        default="constant",
        help="what each spectrum segment loses first: its mean (default) or its line",
    )
    _add_reach_threshold(p)
    p.add_argument("--cutoff", type=_positive("--cutoff"), default=50.0, action=_Given, metavar="HZ",
                   help="chattering cut-off (Hz; default 50; at or above the data's Nyquist frequency "
                        "the default gets 'not measured', a given HZ is an error)")  # fmt: skip
    p.add_argument("--map", action="append", default=[], metavar="NAME=TOPIC:FIELD[:SEL,...]",
                   help="a log's signal NAME (theta, theta_d, e, u, s) from TOPIC's FIELD (a dotted "
                        "path), SEL joint names or indices, e.g. u=/joint_states:effort:j1,j2 "
                        "(repeatable; over --mapping's)")  # fmt: skip
    p.add_argument("--mapping", metavar="FILE.toml",
                   help="a log's mapping as TOML: a table per signal with topic, field, select")  # fmt: skip
    p.add_argument("--resample", action="store_true",
                   help="put the signals of a log or saved file on an even grid at the median "
                        "step (linear interpolation) so uneven stamps can have spectra; "
                        "default: stamps as recorded")  # fmt: skip
    _add_json(p)
    p.set_defaults(run=_cmd_analyze, given=())
