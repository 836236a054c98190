"""Saved results: what ``simulate --out`` writes (NPZ or CSV), or any CSV with columns
``t``, ``u…`` and ``s…`` (and optionally ``e…`` or ``theta…``/``theta_d…``), so the
analysis serves results that did not come from our simulator too."""

from __future__ import annotations

import json
import warnings
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .signals import SignalError
from .tracking import disturbance_onset

#: What NumPy's NPZ reader raises on a damaged or foreign file (the toolbox's reader too).
NPZ_ERRORS = (OSError, KeyError, ValueError, EOFError, MemoryError, zipfile.BadZipFile,
              zlib.error)  # fmt: skip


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
    """

    t: np.ndarray
    u: np.ndarray
    s: np.ndarray
    e: np.ndarray | None = None
    ee_error: np.ndarray | None = None
    varpi: float | None = None
    label: str = ""
    disturbance_onset_s: float | None = 3.0


def _onset(meta: dict) -> float | None:
    """The disturbance onset of the scenario ``meta`` records (see :class:`SavedSignals`)."""
    provenance = meta.get("provenance")
    scenario = provenance.get("scenario") if isinstance(provenance, dict) else None
    d = scenario.get("disturbance") if isinstance(scenario, dict) else None
    try:
        return disturbance_onset(d["torque_Nm"], d["onset_s"])
    except (TypeError, KeyError, ValueError):  # no scenario recorded, or not one we can read
        return 3.0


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
    try:
        with warnings.catch_warnings():  # no rows: refused just below, without NumPy's warning
            warnings.simplefilter("ignore", UserWarning)
            data = np.loadtxt(lines[1:], delimiter=",", ndmin=2)
    except ValueError as exc:
        raise SavedResultError(f"{str(path)!r}: not numeric CSV ({exc})") from None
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
    return SavedSignals(t[:, 0], u, s, e, ee, meta.get("varpi"), meta.get("controller", path.stem),
                        _onset(meta))  # fmt: skip


def load_npz(path: Path) -> SavedSignals:
    """The arrays of an NPZ written by ``SimulationResult.to_npz`` (read by name, so the
    analysis needs nothing of the simulator)."""
    try:
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["metadata"]))
            arrays = {k: np.asarray(data[k], float) for k in ("t", "u", "s", "theta", "theta_d")}
            P, P_d = (np.asarray(data[k], float) if k in data else None for k in ("P", "P_d"))
    except (*NPZ_ERRORS, RecursionError) as exc:
        raise SavedResultError(f"{str(path)!r}: not a saved result ({type(exc).__name__}: "
                               f"{exc})") from None  # fmt: skip
    if not isinstance(meta, dict):
        raise SavedResultError(f"{str(path)!r}: not a saved result (metadata is not a JSON object)")
    e = _difference(path, "theta", arrays["theta"], "theta_d", arrays["theta_d"])
    ee = _difference(path, "P", P, "P_d", P_d) if P is not None and P_d is not None else None
    return SavedSignals(
        arrays["t"], arrays["u"], arrays["s"], e, ee, meta.get("varpi"),
        meta.get("controller", path.stem), _onset(meta),
    )  # fmt: skip


def _difference(path: Path, a_name: str, a: np.ndarray, b_name: str, b: np.ndarray) -> np.ndarray:
    """``a - b`` of arrays of one shape; else :class:`SavedResultError` naming both."""
    if np.shape(a) != np.shape(b):
        raise SavedResultError(
            f"{str(path)!r}: {a_name} has shape {np.shape(a)}, {b_name} has {np.shape(b)}; "
            "needs one shape"
        )
    return a - b


def load_saved(path: str | Path) -> SavedSignals:
    """A result from an NPZ written by ``SimulationResult.to_npz`` or a CSV (see module doc).

    Parameters
    ----------
    path : str or Path
        A ``.npz`` or ``.csv`` file, or a folder ``simulate --out`` wrote (its
        ``result.npz`` is read). A CSV may start with a ``#`` line of JSON metadata
        (``controller``, ``varpi``), as ``SimulationResult.to_csv`` writes.

    Returns
    -------
    SavedSignals
        The arrays as stored; the metrics check them (finite, increasing time …) when
        they read them.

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
    if path.suffix == ".npz":
        return load_npz(path)
    if path.suffix == ".csv":
        return load_csv(path)
    raise SavedResultError(f"{str(path)!r}: allowed .npz or .csv")
