"""Saved results: what ``simulate --out`` writes (NPZ or CSV), or any CSV with columns
``t``, ``u…`` and ``s…`` (and optionally ``e…`` or ``theta…``/``theta_d…``), so the
analysis serves results that did not come from our simulator too."""

from __future__ import annotations

import json
import warnings
import zipfile
import zlib
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .chatter import save_every_of
from .signals import (
    SignalError,
    gap_steps,
    gap_text,
    resample_even,
    resampled_note,
    time_notes,
    uneven_steps,
)
from .tracking import WINDOWS, onset_of_provenance

#: What NumPy's NPZ reader raises on a damaged or foreign file (the toolbox's reader too).
NPZ_ERRORS = (OSError, KeyError, ValueError, EOFError, MemoryError, zipfile.BadZipFile,
              zlib.error)  # fmt: skip


def npz_refusal(exc: BaseException) -> str:
    """Why an NPZ could not be read, from what NumPy raised (one of :data:`NPZ_ERRORS`), in
    words: without NumPy's advice to unpickle the file, which is never done here."""
    if "pickled" in str(exc):
        return "not an NPZ archive, and NumPy would read it as a pickle, which is never loaded"
    return f"not a result NPZ ({type(exc).__name__}: {exc})"


class SavedResultError(SignalError):
    """A file that cannot be read as a result; the message says why.

    A :class:`~fivebar_smc.analysis.signals.SignalError`, so one ``except`` catches bad
    files and bad data alike.
    """


@dataclass(frozen=True)
class SavedSignals:
    """The arrays the metrics read (``None`` where the file has no such columns).

    Attributes
    ----------
    t : ndarray, shape (N,)
        Sample times (s).
    u : ndarray, shape (N, n)
        Control torques (N m), columns ``u`` or ``u_1 … u_n``.
    s : ndarray, shape (N, n)
        Sliding variable, columns ``s`` or ``s_1 … s_n``.
    e : ndarray, shape (N, n), optional
        Joint position errors (rad): columns ``e…``, else ``theta… - theta_d…``.
    ee_error : ndarray, shape (N, 2), optional
        End-effector errors ``P - P_d`` (m), where the file has both.
    varpi : float, optional
        The constant of the Lyapunov bound the controller claims, from the file's
        metadata (None: no claim or no metadata).
    label : str
        The controller's name from the metadata, else the file's stem.
    disturbance_onset_s : float or None
        The onset of the run's disturbance, from the scenario its metadata records
        (:func:`~fivebar_smc.analysis.tracking.disturbance_onset`: None for a scenario
        without one); the paper's 3.0 s when the file records no scenario.
    disturbance_onset_from : {"scenario", "assumed"}
        Where ``disturbance_onset_s`` came from: the scenario the file records, or
        assumed (the paper's 3.0 s: the file records no scenario, or none we can read).
        ``analyze`` says which, so a log without a disturbance is not read as one with it
        unawares.
    u_cmd : ndarray, shape (N, n), optional
        The law's command before the actuator (N m), columns ``u_cmd…``, where the file has
        them (a run saved by ``simulate --out``); what its share at a torque limit is read from.
    actuator : dict, optional
        The run's ``[actuator]`` as its metadata records it (``torque_limit_Nm``: None for
        unlimited, one limit for every joint or one each; ``lag_s``); None where the file
        records none (a log, a CSV of other origin): the limit is then not known.
    save_every : int
        How many of the run's steps each kept sample stands for (its provenance's
        ``integration.save_every``; 1: every sample kept, and for files that record none):
        the chattering figures read it (:func:`~fivebar_smc.analysis.chatter.chattering`).
    notes : tuple of str
        How the signals were read, one sentence each: the gaps and jitter of ``t``
        (:func:`~fivebar_smc.analysis.signals.time_notes`), a resampling; ``analyze``
        prints them as ``log:`` lines.
    """

    t: np.ndarray
    u: np.ndarray
    s: np.ndarray
    e: np.ndarray | None = None
    ee_error: np.ndarray | None = None
    varpi: float | None = None
    label: str = ""
    disturbance_onset_s: float | None = 3.0
    disturbance_onset_from: str = "assumed"
    u_cmd: np.ndarray | None = None
    actuator: dict | None = None
    save_every: int = 1
    notes: tuple[str, ...] = ()


def _recorded(path: Path, meta: dict) -> dict:
    """What the metadata ``meta`` records beyond the arrays, as :class:`SavedSignals`'
    keywords: the varpi, label, onset (and its source), the actuator and ``save_every``."""
    onset, source = onset_of_provenance(meta.get("provenance"))
    try:
        every = save_every_of(meta.get("provenance"))
    except SignalError as exc:  # a damaged record: one line naming the file
        raise SavedResultError(f"{str(path)!r}: {exc}") from None
    provenance = meta.get("provenance")
    scenario = provenance.get("scenario") if isinstance(provenance, dict) else None
    actuator = scenario.get("actuator") if isinstance(scenario, dict) else None
    return {"varpi": meta.get("varpi"), "label": meta.get("controller", path.stem),
            "disturbance_onset_s": onset, "disturbance_onset_from": source, "save_every": every,
            "actuator": actuator if isinstance(actuator, dict) else None}  # fmt: skip


#: The signals a CSV's columns are read as: ``name``, or ``name_1 …`` / ``name1 …``.
_SIGNALS = ("t", "u", "s", "e", "theta", "theta_d", "P", "P_d", "u_cmd")
#: The signals with one column per joint, which must agree in their count.
_PER_JOINT = ("u", "s", "e", "theta", "theta_d", "u_cmd")


def _numbered(names: list[str], prefix: str) -> dict[str, list[int]]:
    """The numbers of ``prefix``'s columns in ``names``, by separator (``"_"`` or ``""``)."""
    found: dict[str, list[int]] = {}
    for n in names:
        for sep in ("_", ""):
            rest = n[len(prefix) + len(sep) :] if n.startswith(prefix + sep) else ""
            if rest.isdigit() and rest[0] != "0":
                found.setdefault(sep, []).append(int(rest))
    return found


def _check_header(path: Path, names: list[str]) -> None:
    """Refuse a header the columns would be misread from: a name twice, a signal's columns
    numbered with a gap, per-joint signals of different counts, or a signal's name in
    another case (names are case-sensitive: ``U2`` would be left out)."""
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise SavedResultError(f"{str(path)!r}: columns {twice} appear twice; needs each once")
    counts = {}
    for prefix in _SIGNALS:
        for sep, numbers in _numbered(names, prefix).items():
            if sorted(numbers) != list(range(1, len(numbers) + 1)):
                shown = ", ".join(f"{prefix}{sep}{k}" for k in sorted(numbers))
                raise SavedResultError(f"{str(path)!r}: columns {shown}: numbered with a gap; "
                                       f"needs {prefix}{sep}1 … {prefix}{sep}n")  # fmt: skip
        idx = _columns(names, prefix)
        if idx and prefix in _PER_JOINT:
            counts[prefix] = len(idx)
    if len(set(counts.values())) > 1:
        shown = ", ".join(f"{k} {v}" for k, v in counts.items())
        raise SavedResultError(f"{str(path)!r}: columns per joint differ ({shown}); needs one "
                               "per joint of each signal")  # fmt: skip
    known = {names[i] for prefix in _SIGNALS for i in _columns(names, prefix)}
    for n in names:
        if n in known:
            continue
        for prefix in _SIGNALS:
            if n.lower() == prefix.lower() or _numbered([n.lower()], prefix.lower()):
                if n.lower() != n or prefix.lower() != prefix:
                    named = ("the time column is named t" if prefix == "t" else f"the {prefix} "
                             f"columns are named {prefix}, or {prefix}_1 …/{prefix}1 …")  # fmt: skip
                    raise SavedResultError(
                        f"{str(path)!r}: column {n!r}: names are case-sensitive; {named}"
                    )


def _columns(names: list[str], prefix: str) -> list[int]:
    """Indices of ``prefix`` or ``prefix_1, prefix_2 …`` / ``prefix1, prefix2 …``, in order."""
    if prefix in names:
        return [names.index(prefix)]
    found = []
    for sep in ("_", ""):
        k = 1
        while f"{prefix}{sep}{k}" in names:
            found.append(names.index(f"{prefix}{sep}{k}"))
            k += 1
        if found:
            return found
    return []


def load_csv(path: Path) -> SavedSignals:
    """The signals of a CSV (see the module docstring).

    Parameters
    ----------
    path : Path
        The file.

    Raises
    ------
    SavedResultError
        Not UTF-8 text, no header row, not numeric, or missing columns.
    """
    try:
        lines = path.read_text(encoding="utf-8").splitlines()
    except UnicodeDecodeError as exc:
        raise SavedResultError(
            f"{str(path)!r}: not UTF-8 text (byte {exc.start}); a CSV file is needed"
        ) from None
    meta = {}
    if lines and lines[0].startswith("#"):
        try:
            meta = json.loads(lines[0][1:])
        except (ValueError, RecursionError):  # not JSON, or nested too deep: no metadata
            meta = {}
        meta = meta if isinstance(meta, dict) else {}
        lines = lines[1:]
    if not lines:
        raise SavedResultError(f"{str(path)!r}: no header row")
    names = [n.strip() for n in lines[0].split(",")]
    _check_header(path, names)
    try:
        with warnings.catch_warnings():  # no rows: refused just below, without NumPy's warning
            warnings.simplefilter("ignore", UserWarning)
            data = np.loadtxt(lines[1:], delimiter=",", ndmin=2)
    except ValueError as exc:  # NumPy's advice to pass `usecols` is for its callers, not ours
        reason = str(exc).split("; use `usecols`")[0]
        raise SavedResultError(f"{str(path)!r}: not numeric CSV ({reason})") from None
    if data.shape[0] < 2:
        raise SavedResultError(f"{str(path)!r}: needs at least 2 rows of data")

    def cols(prefix: str) -> np.ndarray | None:
        idx = _columns(names, prefix)
        return data[:, idx] if idx else None

    t, u, s = cols("t"), cols("u"), cols("s")
    missing = [n for n, v in (("t", t), ("u", u), ("s", s)) if v is None]
    if missing:
        raise SavedResultError(f"{str(path)!r}: missing columns {missing}; has {names}")
    e = cols("e")
    theta, theta_d = cols("theta"), cols("theta_d")
    if e is None and theta is not None and theta_d is not None:
        e = _difference(path, "theta", theta, "theta_d", theta_d)
    P, P_d = cols("P"), cols("P_d")
    ee = _difference(path, "P", P, "P_d", P_d) if P is not None and P_d is not None else None
    return SavedSignals(t[:, 0], u, s, e, ee, u_cmd=cols("u_cmd"), **_recorded(path, meta))


def load_npz(path: Path) -> SavedSignals:
    """The arrays of an NPZ written by ``SimulationResult.to_npz`` (read by name, so the
    analysis needs nothing of the simulator)."""
    names = ("metadata", "t", "u", "s", "theta", "theta_d")
    try:
        with np.load(path, allow_pickle=False) as data:
            missing = [k for k in names if k not in data]
            if not missing:
                meta = json.loads(str(data["metadata"]))
                arrays = {k: np.asarray(data[k], float) for k in names[1:]}
                P, P_d, u_cmd = (np.asarray(data[k], float) if k in data else None
                                 for k in ("P", "P_d", "u_cmd"))  # fmt: skip
    except (*NPZ_ERRORS, RecursionError) as exc:
        raise SavedResultError(f"{str(path)!r}: {npz_refusal(exc)}") from None
    if missing:
        raise SavedResultError(f"{str(path)!r}: holds no {', '.join(missing)}; not a result "
                               "that simulate --out or to_npz wrote")  # fmt: skip
    if not isinstance(meta, dict):
        raise SavedResultError(f"{str(path)!r}: not a saved result (metadata is not a JSON object)")
    e = _difference(path, "theta", arrays["theta"], "theta_d", arrays["theta_d"])
    ee = _difference(path, "P", P, "P_d", P_d) if P is not None and P_d is not None else None
    return SavedSignals(arrays["t"], arrays["u"], arrays["s"], e, ee, u_cmd=u_cmd,
                        **_recorded(path, meta))  # fmt: skip


def _difference(path: Path, a_name: str, a: np.ndarray, b_name: str, b: np.ndarray) -> np.ndarray:
    """``a - b`` of arrays of one shape; else :class:`SavedResultError` naming both."""
    if np.shape(a) != np.shape(b):
        raise SavedResultError(
            f"{str(path)!r}: {a_name} has shape {np.shape(a)}, {b_name} has {np.shape(b)}; "
            "needs one shape"
        )
    return a - b


def load_saved(path: str | Path, *, resample: bool = False) -> SavedSignals:
    """A result from an NPZ written by ``SimulationResult.to_npz`` or a CSV (see module doc).

    Parameters
    ----------
    path : str or Path
        A ``.npz`` or ``.csv`` file, or a folder ``simulate --out`` wrote (its
        ``result.npz`` is read). A CSV may start with a ``#`` line of JSON metadata
        (``controller``, ``varpi``), as ``SimulationResult.to_csv`` writes.
    resample : bool
        Put every signal on an even grid at the median step of ``t`` by linear
        interpolation (:func:`~fivebar_smc.analysis.signals.resample_even`), as a log's
        ``resample`` does, so jittered stamps can have spectra; said in ``notes``.
        Default: the samples as stored.

    Returns
    -------
    SavedSignals
        The arrays as stored (or resampled); the metrics check them (finite, increasing
        time …) when they read them. ``notes`` say where ``t`` has gaps or jitter.

    Raises
    ------
    SavedResultError
        Missing file, a folder without ``result.npz``, unknown format, unreadable
        contents, or missing columns.
    """
    path = Path(path)
    if path.is_dir():
        if not (path / "result.npz").is_file():
            raise SavedResultError(
                f"{str(path)!r}: a folder without result.npz; allowed a folder simulate --out "
                "wrote, or a .npz or .csv file"
            )
        path = path / "result.npz"
    if not path.is_file():
        raise SavedResultError(f"{str(path)!r}: no such file")
    if path.suffix not in SAVED_READERS:
        raise SavedResultError(f"{str(path)!r}: allowed {' or '.join(SAVED_READERS)}")
    return _as_read(SAVED_READERS[path.suffix](path), resample)


#: The files :func:`load_saved` reads, by suffix, and the reader of each.
SAVED_READERS = {".npz": load_npz, ".csv": load_csv}


def _late_start(t: np.ndarray) -> list[str]:
    """A note where ``t`` starts after the first window ends (a log stamped by a clock that
    ran before it): the windows and the onset are times of ``t``, not of the log's start."""
    t = np.asarray(t, float)
    first = float(t[0]) if t.ndim == 1 and len(t) and np.isfinite(t[0]) else 0.0
    if first < WINDOWS["transient"][1]:
        return []
    return [f"t starts at {first:g} s: the windows (transient from 0 s, steady from 1 s, "
            "disturbed from the onset) and the onset are times of t, so the windows before "
            f"{first:g} s hold no sample; give --window and --onset in the log's time, or "
            "shift t to start at 0"]  # fmt: skip


def _as_read(saved: SavedSignals, resample: bool) -> SavedSignals:
    """``saved`` with the notes on its time steps, and resampled if asked.

    A gap in ``t`` (rows missing from a CSV) is said here, as a bag's dropped message is,
    with where it is and how many samples it misses: the step-based figures span it.
    """
    notes = time_notes("t", saved.t, "gap(s) in the rows", resampled=resample)
    notes += _late_start(saved.t)
    if not resample:
        return replace(saved, notes=(*saved.notes, *notes))
    t = np.asarray(saved.t, float)
    if len(t) > 2 and np.all(np.isfinite(t)) and np.all(np.diff(t) > 0):
        gaps = gap_steps(t)
        if len(gaps):  # the line across a gap would be read as data by every figure
            raise SavedResultError(
                f"--resample: t has {len(gaps)} gap(s) in the rows ({gap_text(t, gaps)}): a "
                "resampled signal would draw a straight line across it, which the figures would "
                "read as data; analyze the spans on either side with --window A:B instead"
            )
        if not len(uneven_steps(t)):  # already even: a new grid would only move the samples
            return replace(saved, notes=(*saved.notes, "t already evenly spaced: not resampled"))
    grid, out, h = resample_even(saved.t, {"u": saved.u, "s": saved.s, "e": saved.e,
                                           "ee_error": saved.ee_error, "u_cmd": saved.u_cmd})  # fmt: skip
    notes.append(resampled_note(h, "t", np.asarray(saved.t, float)))
    return replace(saved, t=grid, **out, notes=(*saved.notes, *notes))
