"""Logs from a robot: ROS 1 bags, ROS 2 bags (sqlite3 or mcap storage) and MCAP files read as
the signals the metrics take, through ``rosbags`` (pure Python, no ROS install; the
``logs`` extra), imported only when a log is read.

A mapping names, for each signal (``theta``, ``theta_d``, ``e``, ``u``, ``s``; ``u`` and
``s`` required, as in a CSV), a topic, a field and optionally which elements::

    [u]
    topic = "/joint_states"
    field = "effort"          # a dotted path for any message: "data", "wrench.force.x"
    select = ["j1", "j2"]     # joint names (a message with a ``name`` list, JointState)
                              # or indices into an array field: [0, 1]

or on the command line ``u=/joint_states:effort:j1,j2`` (:func:`parse_map`).

Time: a message's ``header.stamp`` where it has one, else the log's receive time; the
notes say which, per topic. Topics at different rates are put on one time base, the
fastest topic's stamps, by linear interpolation over the span all topics cover (no
extrapolation), and the notes say so. A step larger than
:data:`~fivebar_smc.analysis.signals.GAP_FACTOR` times a topic's median step is a dropped
message, reported with its time (:func:`~fivebar_smc.analysis.signals.time_notes`, which a
CSV's notes use too). Stamps that jitter (a
step off the median by more than ``UNIFORM_RTOL``) are kept as recorded: the figures that do
not need even steps use them, and the spectra refuse them unless ``resample`` puts every
signal on an even grid at the median step (linear interpolation, said in the notes).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .saved import SavedResultError, SavedSignals
from .signals import (
    GAP_FACTOR,  # noqa: F401 (still importable here, where it was defined before CSVs used it)
    UNIFORM_RTOL,
    even_grid,
    interpolate,
    median_step,
    resampled_note,
    time_notes,
)

#: The signals a mapping may name, and those it must.
SIGNALS = ("theta", "theta_d", "e", "u", "s")
REQUIRED = ("u", "s")
#: What :func:`load_log` reads: these suffixes, or a folder with ``metadata.yaml`` (ROS 2).
LOG_SUFFIXES = (".bag", ".mcap", ".db3")
#: The keys of a signal's table in a mapping.
_KEYS = {"topic", "field", "select"}
INSTALL = "reading a ROS bag or MCAP file needs rosbags: pip install 'fivebar-smc[logs]'"


@dataclass(frozen=True)
class LogSignals(SavedSignals):
    pass


# The saved signals' attributes, documented once in SavedSignals; a log's notes say more.
LogSignals.__doc__ = (
    (SavedSignals.__doc__ or "").rstrip()
    + """

    A log's ``notes`` say where each signal came from, its time source, how the topics were
    aligned, the dropped messages and the jitter found (one sentence each).
    """
)


@dataclass(frozen=True)
class Channel:
    """One signal's source in a log.

    Attributes
    ----------
    topic : str
        The topic, e.g. ``/joint_states``.
    field : str
        The message's field, dotted for a nested one, e.g. ``position`` or ``data``.
    select : tuple of str or int
        Joint names (matched against the message's ``name`` field) or indices into the
        field; empty: the whole field.
    """

    topic: str
    field: str
    select: tuple[str | int, ...] = ()


def is_log(path: str | Path) -> bool:
    """Whether ``path`` is a ROS bag or MCAP file (by suffix, or a ROS 2 bag's folder)."""
    path = Path(path)
    return path.suffix in LOG_SUFFIXES or (path.is_dir() and (path / "metadata.yaml").is_file())


def _select(items) -> tuple[str | int, ...]:
    return tuple(int(x) if isinstance(x, str) and x.lstrip("-").isdigit() else x for x in items)


def parse_map(specs: list[str]) -> dict[str, Channel]:
    """``NAME=TOPIC:FIELD[:SEL,SEL…]`` strings as a mapping (SEL: joint names or indices).

    Parameters
    ----------
    specs : list of str
        One per signal, as ``analyze --map`` takes them, e.g.
        ``"theta=/joint_states:position:j1,j2"``; NAME one of ``theta``, ``theta_d``,
        ``e``, ``u``, ``s``.

    Returns
    -------
    dict of str -> Channel
        Each named signal's source.

    Raises
    ------
    SavedResultError
        A spec not of that form, or an unknown NAME.
    """
    out = {}
    for spec in specs:
        name, _, rest = spec.partition("=")
        parts = rest.rsplit(":", 2) if rest.count(":") >= 2 else rest.split(":")
        if name not in SIGNALS or len(parts) < 2 or not parts[0] or not parts[1]:
            raise SavedResultError(f"--map {spec!r}: needs NAME=TOPIC:FIELD[:SEL,SEL...] with "
                                   f"NAME one of {list(SIGNALS)}")  # fmt: skip
        sel = [x for x in parts[2].split(",") if x] if len(parts) == 3 else []
        out[name] = Channel(parts[0], parts[1], _select(sel))
    return out


def mapping_from_table(table: dict, what: str) -> dict[str, Channel]:
    """A mapping from a TOML table ``{name: {topic, field, select}}`` (module docstring).

    Parameters
    ----------
    table : dict
        The table read from a mapping file (``analyze --mapping FILE.toml``).
    what : str
        The file's name, for the error messages.

    Returns
    -------
    dict of str -> Channel
        Each named signal's source.

    Raises
    ------
    SavedResultError
        An unknown signal or key, or a value of the wrong type, naming ``what``.
    """
    out = {}
    for name, entry in table.items():
        if name not in SIGNALS:
            raise SavedResultError(f"{what}: [{name}] is not a signal; allowed {list(SIGNALS)}")
        if (
            not isinstance(entry, dict)
            or set(entry) - _KEYS
            or not {"topic", "field"} <= set(entry)
        ):
            raise SavedResultError(f"{what}: [{name}] needs topic and field (and optionally "
                                   f"select); has {sorted(entry) if isinstance(entry, dict) else entry!r}")  # fmt: skip
        sel = entry.get("select", [])
        if not (isinstance(entry["topic"], str) and isinstance(entry["field"], str)
                and isinstance(sel, list) and all(isinstance(x, str | int) for x in sel)):  # fmt: skip
            raise SavedResultError(f"{what}: [{name}] topic and field are strings, select a list "
                                   "of joint names or indices")  # fmt: skip
        out[name] = Channel(entry["topic"], entry["field"], _select(sel))
    return out


def _fields(msg) -> list[str]:
    return list(getattr(msg, "__dataclass_fields__", None) or getattr(msg, "__slots__", ()))


def _value(msg, name: str, ch: Channel, typ: str) -> np.ndarray:
    """The selected elements of ``ch.field`` of one message, as a 1-D float array."""
    value = msg
    for part in ch.field.split("."):
        if not hasattr(value, part) or part.startswith("_"):
            raise SavedResultError(f"{name}: {ch.topic} ({typ}) has no field {ch.field!r}; "
                                   f"{part!r} not among {_fields(value)}")  # fmt: skip
        value = getattr(value, part)
    try:
        v = np.atleast_1d(np.asarray(value, dtype=float)).ravel()
    except (TypeError, ValueError):
        raise SavedResultError(f"{name}: {ch.topic} field {ch.field!r} is not numeric") from None
    if not ch.select:
        return v
    names = list(getattr(msg, "name", []) or [])
    idx = []
    for s in ch.select:
        if isinstance(s, str):
            if s not in names:
                raise SavedResultError(f"{name}: joint {s!r} not in {ch.topic}'s names {names}")
            idx.append(names.index(s))
        else:
            idx.append(s)
    if any(not -len(v) <= k < len(v) for k in idx):
        raise SavedResultError(f"{name}: select {list(ch.select)} out of range for {ch.topic} "
                               f"field {ch.field!r} of {len(v)} elements")  # fmt: skip
    return v[idx]


def _stamp_ns(msg) -> int | None:
    """``header.stamp`` in ns, None when the message has no header (or a zero stamp)."""
    stamp = getattr(getattr(msg, "header", None), "stamp", None)
    if stamp is None:
        return None
    ns = int(stamp.sec) * 10**9 + int(getattr(stamp, "nanosec", getattr(stamp, "nsec", 0)))
    return ns or None


def _open(path: Path):
    try:
        from rosbags.highlevel import AnyReader
        from rosbags.typesys import Stores, get_typestore
    except ImportError:
        raise SavedResultError(f"{str(path)!r}: {INSTALL}") from None
    # Bags without embedded definitions (ROS 2 sqlite3 before Iron) are read with Humble's types.
    return AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))


def _topic_list(path: Path) -> str:
    """The log's topics and their types, in words, for a message."""
    reader = _open(path)
    try:
        with reader:
            return (
                ", ".join(sorted(f"{c.topic} ({c.msgtype})" for c in reader.connections)) or "none"
            )
    except Exception as exc:  # rosbags' errors have no common base: a damaged or foreign file
        raise SavedResultError(f"{str(path)!r}: not a readable log ({type(exc).__name__}: "
                               f"{exc})") from None  # fmt: skip


def _read_topics(path: Path, mapping: dict[str, Channel]) -> dict[str, dict]:
    """Per topic: ``t_ns`` (int array), ``header`` (stamps used), and each signal's samples."""
    topics = list(dict.fromkeys(mapping[n].topic for n in SIGNALS if n in mapping))  # in order
    try:
        reader = _open(path)
        with reader:
            have = {c.topic: c for c in reader.connections}
            for name, ch in mapping.items():
                if ch.topic not in have:
                    raise SavedResultError(f"{name}: topic {ch.topic!r} not in {str(path)!r}; "
                                           f"has {sorted(have)}")  # fmt: skip
            out = {tp: {"t": [], "header": True, "type": have[tp].msgtype, "rows": {}}
                   for tp in topics}  # fmt: skip
            conns = [c for c in reader.connections if c.topic in topics]
            for conn, log_ns, raw in reader.messages(connections=conns):
                msg = reader.deserialize(raw, conn.msgtype)
                rec = out[conn.topic]
                stamp = _stamp_ns(msg)
                rec["header"] &= stamp is not None
                rec["t"].append((stamp, log_ns))
                for name, ch in mapping.items():
                    if ch.topic == conn.topic:
                        rec["rows"].setdefault(name, []).append(_value(msg, name, ch, conn.msgtype))
    except SavedResultError:
        raise
    except Exception as exc:  # rosbags' errors have no common base: a damaged or foreign file
        raise SavedResultError(f"{str(path)!r}: not a readable log ({type(exc).__name__}: "
                               f"{exc})") from None  # fmt: skip
    return out


def _rate(t: np.ndarray) -> str:
    fs = float(f"{1.0 / median_step(t):.4g}") if len(t) > 1 else float("nan")
    return f"{fs / 1e3:.4g} kHz" if fs >= 1e3 else f"{fs:.4g} Hz"


def _base(times: dict, mapping: dict[str, Channel]) -> str:
    """The fastest topic (smallest median step; within ``UNIFORM_RTOL`` of it, the first
    topic in :data:`SIGNALS` order, so a topic with a dropped message is not passed over)."""
    h = {tp: median_step(t) if len(t) > 1 else np.inf for tp, (t, _) in times.items()}
    fastest = min(h.values())
    order = [mapping[n].topic for n in SIGNALS if n in mapping]
    return next(tp for tp in order if h[tp] <= fastest * (1 + UNIFORM_RTOL))


def _align(path: Path, topics: dict, mapping: dict[str, Channel], resample: bool):
    """The signals on one time base (s from its first sample), with the notes."""
    times, notes = {}, []
    for tp, rec in topics.items():
        if not rec["t"]:
            raise SavedResultError(f"{str(path)!r}: topic {tp!r} has no messages")
        ns = np.array([s if rec["header"] else log for s, log in rec["t"]], dtype=np.int64)
        order = np.argsort(ns, kind="stable")  # header stamps need not arrive in order
        same = np.flatnonzero(np.diff(ns[order]) == 0)
        if len(same):  # interpolation and the metrics need one sample per instant
            raise SavedResultError(f"{str(path)!r}: topic {tp!r} has {len(same)} message(s) with the "
                                   f"stamp of another (first at {int(ns[order][same[0]])} ns); "
                                   "needs one message per stamp")  # fmt: skip
        times[tp] = (ns[order], order)
        notes.append(f"{tp} ({rec['type']}): {len(ns)} messages, time from "
                     + ("header.stamp" if rec["header"] else "the log's receive time (no header)"))  # fmt: skip
    t0 = max(int(t[0]) for t, _ in times.values())
    t1 = min(int(t[-1]) for t, _ in times.values())
    if t1 <= t0:
        raise SavedResultError(f"{str(path)!r}: the topics {sorted(topics)} share no time span")
    base = _base(times, mapping)
    sec = {tp: (t - t0) * 1e-9 for tp, (t, _) in times.items()}  # int ns first: no rounding
    for tp in topics:
        notes += time_notes(tp, sec[tp], resampled=resample)
    tb = sec[base][(sec[base] >= 0) & (sec[base] <= (t1 - t0) * 1e-9)]
    if len(tb) < 2:
        raise SavedResultError(f"{str(path)!r}: {base} has {len(tb)} message(s) in the span every "
                               "topic covers; needs at least 2")  # fmt: skip
    if resample:
        h = median_step(tb)
        grid = even_grid(0.0, float(tb[-1]), h)
        notes.append(resampled_note(h, base, tb))
        tb = grid
    data = {}
    for name, ch in mapping.items():
        rows = np.array(topics[ch.topic]["rows"][name], dtype=float)[times[ch.topic][1]]
        ts = sec[ch.topic]
        inside = (ts >= tb[0]) & (ts <= tb[-1])
        if np.array_equal(ts[inside], tb):  # on the base's stamps already: taken as they are
            data[name] = rows[inside]
            continue
        data[name] = interpolate(tb, ts, rows)
        if ch.topic != base and not resample:  # resampled: one note says so for all
            notes.append(f"{name} resampled from {ch.topic}'s {_rate(sec[ch.topic])} onto "
                         f"{base}'s {_rate(sec[base])} by linear interpolation")  # fmt: skip
    if len(topics) > 1:
        notes.append(f"time base: {base}, over the span every topic covers; t = 0 at stamp {t0} ns")
    else:
        notes.append(f"t = 0 at stamp {t0} ns")
    return tb, data, notes


def load_log(
    path: str | Path, mapping: dict[str, Channel], *, resample: bool = False
) -> LogSignals:
    """The signals of a ROS bag or MCAP file, by ``mapping`` (module docstring).

    Parameters
    ----------
    path : str or Path
        A ROS 1 ``.bag``, a ROS 2 bag (its folder, or its ``.db3``/``.mcap`` file) or an
        MCAP file.
    mapping : dict of str -> Channel
        Each signal's topic, field and selection (:func:`parse_map`,
        :func:`mapping_from_table`); ``u`` and ``s`` required; ``e``, or ``theta`` with
        ``theta_d``, for the tracking figures.
    resample : bool
        Put every signal on an even grid at the base topic's median step (default: keep
        the stamps as recorded).

    Returns
    -------
    LogSignals
        ``t`` (s, from the first aligned stamp), ``u`` (N m), ``s``, ``e`` (rad) with shape
        (N, n) each; ``notes`` say how they were made.

    Raises
    ------
    SavedResultError
        rosbags not installed (how to install it), an unreadable file, a mapping that names
        a missing topic, field or joint, or signals of different widths, in one line.
    """
    path = Path(path)
    if not path.exists():
        raise SavedResultError(f"{str(path)!r}: no such file")
    missing = [n for n in REQUIRED if n not in mapping]
    if missing:
        raise SavedResultError(f"{str(path)!r}: the mapping names no {missing}; a log needs "
                               f"{list(REQUIRED)} (e.g. --map u=/joint_states:effort:j1,j2); "
                               f"its topics: {_topic_list(path)}")  # fmt: skip
    if ("theta" in mapping) != ("theta_d" in mapping):
        raise SavedResultError(f"{str(path)!r}: the mapping names one of theta and theta_d; the "
                               "tracking error needs both (or e)")  # fmt: skip
    t, data, notes = _align(path, _read_topics(path, mapping), mapping, resample)
    widths = {n: x.shape[1] for n, x in data.items()}
    if len(set(widths.values())) > 1:
        raise SavedResultError(f"{str(path)!r}: the signals have different widths {widths}; "
                               "needs one per joint each")  # fmt: skip
    e = data.get("e")
    if e is None and "theta" in data:
        e = data["theta"] - data["theta_d"]
    return LogSignals(t, data["u"], data["s"], e, None, None, label=path.stem, notes=tuple(notes))
