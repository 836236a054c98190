"""``analyze``: the metrics of a saved result (a ``simulate --out`` folder, its NPZ or CSV,
or any CSV with ``t``, ``u…``, ``s…``), or of a robot's log (a ROS bag or MCAP file, through
a mapping from topics and fields to the signals)."""

from __future__ import annotations

import argparse
import json

from .arguments import _add_json, _add_reach_threshold, _positive


class _Given(argparse.Action):
    """Store the value and note the flag in ``args.given``: a value the user gave is held to
    the data more strictly than the default is."""

    def __call__(self, parser, namespace, values, option_string=None):
        setattr(namespace, self.dest, values)
        namespace.given = (*namespace.given, self.dest)


#: The flag of each option of :func:`~fivebar_smc.analysis.summary.summarize`, for messages.
_FLAGS = {"disturbance_onset_s": "--onset", "reach_threshold": "--reach-threshold",
          "cutoff_hz": "--cutoff"}  # fmt: skip


def _load(args: argparse.Namespace):
    """The signals of ``args.file``: a log by its mapping (``--mapping`` file, then ``--map``
    flags), else a saved result."""
    from fivebar_smc.analysis.logs import is_log, load_log, mapping_from_table, parse_map
    from fivebar_smc.analysis.saved import load_saved

    from ...storage.reading import parse_toml, read_settings_text

    if not is_log(args.file):
        return load_saved(args.file)
    mapping = {}
    if args.mapping:
        what = f"mapping file {args.mapping!r}"
        mapping = mapping_from_table(
            parse_toml(read_settings_text(args.mapping, "mapping file"), what), what
        )
    return load_log(args.file, {**mapping, **parse_map(args.map)}, resample=args.resample)


def _measured(args: argparse.Namespace) -> tuple[object, dict]:
    """The saved result of ``args.file`` and its metrics; bad data or options exit 2, named
    by their flags."""
    from fivebar_smc.analysis.chatter import chattering
    from fivebar_smc.analysis.signals import SignalError
    from fivebar_smc.analysis.summary import summarize

    from ...errors import InputError

    result = None
    try:
        result = _load(args)
        metrics = summarize(result, disturbance_onset_s=args.onset, reach_threshold=args.reach_threshold,
                            cutoff_hz=args.cutoff)  # fmt: skip
        if "cutoff" in args.given:  # a given cut-off must suit the data (the default: not measured)
            chattering(result, cutoff_hz=args.cutoff)
    except SignalError as exc:  # bad file or data (SavedResultError is one): exit 2
        message, name = str(exc), exc.parameter
        if name in _FLAGS and message.startswith(f"{name}="):
            message = f"{_FLAGS[name]} {message[len(name) + 1 :]}"
        if "not evenly spaced" in message and result is not None and hasattr(result, "notes"):
            message += "; for a log, --resample does"
        raise InputError(message) from None
    end = float(result.t[-1])
    if "onset" in args.given and args.onset < float(result.t[0]):
        raise InputError(
            f"--onset {args.onset:g}: before the data start (t = {float(result.t[0]):g} s)"
        )
    if "onset" in args.given and args.onset > end:  # the default past a short run: not measured
        raise InputError(f"--onset {args.onset:g}: past the end of the data (t ends at {end:g} s); "
                         f"allowed at most {end:g}")  # fmt: skip
    return result, metrics


def _show(v, unit: str = "") -> str:
    """A figure in words; None is a figure the data cannot give."""
    if isinstance(v, list):
        if all(x is None for x in v):
            return "not measured"
        return "[" + ", ".join(_show(x) for x in v) + "]" + (f" {unit}" if unit else "")
    if v is None:
        return "not measured"
    if isinstance(v, bool):
        return "yes" if v else "no"
    return f"{v:.4g}" + (f" {unit}" if unit else "")


def _cmd_analyze(args: argparse.Namespace) -> int:
    result, metrics = _measured(args)
    notes = list(getattr(result, "notes", ()))  # how a log's signals were made
    if args.json:
        print(json.dumps({**metrics, "log_notes": notes} if notes else metrics))
        return 0
    ch = metrics["chattering"]
    print(f"{args.file}:")
    for note in notes:
        print(f"  log: {note}")
    for name, w in metrics.get("tracking", {}).items():
        print(f"  tracking {name:9s} max |e| = {_show(w['max_joint_error_rad'], 'rad')}, "
              f"max |P - Pd| = {_show(w['max_ee_error_m'], 'm')}")  # fmt: skip
    print(f"  chattering: TV/s = {_show(ch['tv_per_s'], 'N m/s')}, power above {ch['cutoff_hz']:g} Hz = "
          f"{_show(ch['hf_power_fraction'])}, dominant = {_show(ch['dominant_hf_hz'], 'Hz')}")  # fmt: skip
    print(f"  reaching time = {_show(metrics['reaching_time_s'], 's')}, "
          f"after the disturbance = {_show(metrics['rereaching_time_s'], 's')}")  # fmt: skip
    ly = metrics["lyapunov"]
    print(f"  Lyapunov: V(0) = {_show(ly['V0'])}, time to V <= {ly['threshold']:g} = "
          f"{_show(ly['time_below_threshold_s'], 's')}, bound V' <= -varpi|s| holds: "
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
        help="metrics of a saved result (NPZ/CSV from simulate --out, or any CSV with t, u…, s…)",
    )
    p.add_argument("file", help="result.npz, a CSV file, a folder simulate --out wrote, or a robot's "
                                "log: a ROS 1 .bag, a ROS 2 bag (folder, .db3, .mcap) or an MCAP file")  # fmt: skip
    p.add_argument("--onset", type=float, default=3.0, action=_Given, metavar="S",
                   help="disturbance onset for re-reaching (s; default 3, the paper's; a run that ends "
                        "before the default gets 'not measured', a given S past the end is an error)")  # fmt: skip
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
                   help="put a log's signals on an even grid (linear interpolation) so uneven "
                        "stamps can have spectra; default: stamps as recorded")  # fmt: skip
    _add_json(p)
    p.set_defaults(run=_cmd_analyze, given=())
