"""The result of one closed-loop simulation: named signals over time (DESIGN §6)."""

from __future__ import annotations

import functools
import json
import typing
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np

from fivebar_smc.analysis.lyapunov import lyapunov_function
from fivebar_smc.analysis.saved import NPZ_ERRORS, npz_refusal

from ..errors import InputError
from ..storage.atomic import writable_folder
from ..storage.reading import parse_json
from ..storage.records import coerce

#: The arrays of a result, each of shape (samples,) or (samples, k): its fields, and ``V``,
#: computed from ``s`` (exported with them; a file's is not read back).
ARRAYS = ("t", "theta", "dtheta", "theta_d", "dtheta_d", "ddtheta_d", "P", "P_d", "u", "ddtheta",
          "s", "V", "u_sw", "F_hat", "Pi_hat", "theta_hat_norm", "u_cmd")  # fmt: skip
FIELD_ARRAYS = tuple(name for name in ARRAYS if name != "V")


@dataclass(frozen=True)
class SimulationResult:
    """Named signals of one run, one row per sample.

    Every array has one row per saved sample: ``N`` rows (the samples kept, every
    ``save_every``-th step, up to a divergence) and, for a joint signal, one column per
    actuated joint, ``n`` columns (``n = 2`` for the five-bar). Errors are measured minus
    desired: ``e = theta - theta_d`` (positive when a joint is ahead of its reference).

    Attributes
    ----------
    t : ndarray, shape (N,)
        Time of each sample (s), from 0.
    theta, dtheta : ndarray, shape (N, n)
        Actuated joint angles (rad) and rates (rad/s) of the plant (the true state, not
        what a sensor measured).
    theta_d, dtheta_d, ddtheta_d : ndarray, shape (N, n)
        Desired angles (rad), rates (rad/s) and accelerations (rad/s²).
    P, P_d : ndarray, shape (N, 2)
        End-effector and desired end-effector position ``(x, y)`` in the base frame (m);
        NaN for plants without an end effector.
    u : ndarray, shape (N, n)
        Torques at the joints (N m): the law's, or, on a sampled loop with an actuator,
        the saturated and lagged command.
    ddtheta : ndarray, shape (N, n)
        Plant accelerations under ``u`` (rad/s²).
    s : ndarray, shape (N, n)
        The law's sliding variable, one per joint, zero on the surface; each law defines
        its surface and so its units (SMC's ``s = de + alpha e`` is a rate, rad/s; the
        IFOTSMC surfaces are accelerations, rad/s²).
    V : ndarray, shape (N,)
        Lyapunov function ``V = s^T s / 2`` of each sample (the units of ``s``, squared);
        read-only (a property, computed from ``s`` when first read).
    u_sw : ndarray, shape (N, n)
        The law's switching (robust) term, before ``Q^-1`` maps it to torque: an
        acceleration (rad/s²) for the built-in laws.
    F_hat : ndarray, shape (N, n)
        The controller's estimate of the drift ``F`` in its model ``x_ddot = F + Q u``
        (rad/s²).
    Pi_hat : ndarray, shape (N, n)
        Adaptive switching gain (NaN where the law has none).
    theta_hat_norm : ndarray, shape (N,)
        Frobenius norm of the network weights (NaN where there is no network).
    u_cmd : ndarray, shape (N, n)
        The law's torque command (N m); ``u`` itself (the same array) unless an
        actuator saturates or lags it.
    n : int
        Number of actuated joints (default 2).
    controller : str
        The law's name (``"ifotsmc"``, ``"smc"``, … or a user law's ``name``).
    surface : str or None
        The IFOTSMC sliding surface (``"printed"`` or ``"full-order"``); None for the
        other laws.
    scenario : str
        The scenario's name (or the file it was read from).
    integrator : str
        ``"rk4"`` (fixed step), ``"cvodes"`` or ``"idas"``.
    wall_s : float
        Wall time of the rollout (s), excluding the build.
    diverged_at_s : float or None
        Time (s) at which the run stopped being valid; the arrays end before it.
        None: the run reached its duration.
    divergence_reason : str or None
        Why it stopped (a non-finite state, a singular configuration …); None if it
        did not.
    varpi : float or None
        The constant of the Lyapunov bound ``V_dot <= -varpi |s|`` the controller
        claims (None: no claim).
    plant : str
        ``"model"`` (our derived dynamics) or ``"mujoco"``.
    provenance : dict
        How the run was made, enough to make it again
        (:func:`~fivebar_smc.toolbox.rerun`): package version and git commit, the
        controller with every parameter, the whole resolved scenario, the integration
        settings, the plant (empty for runs not made by ``run_experiment``).
    e : ndarray, shape (N, n)
        Joint position error ``theta - theta_d`` (rad); read-only (a property).
    ee_error : ndarray, shape (N, 2)
        End-effector error ``P - P_d`` (m); read-only (a property).
    diverged : bool
        Whether the run stopped early (``diverged_at_s is not None``; a property).

    See Also
    --------
    fivebar_smc.toolbox.run_experiment : Makes one.
    fivebar_smc.toolbox.plot_result : One run at a glance.
    """

    t: np.ndarray
    theta: np.ndarray
    dtheta: np.ndarray
    theta_d: np.ndarray
    dtheta_d: np.ndarray
    ddtheta_d: np.ndarray
    P: np.ndarray
    P_d: np.ndarray
    u: np.ndarray
    ddtheta: np.ndarray
    s: np.ndarray
    u_sw: np.ndarray
    F_hat: np.ndarray
    Pi_hat: np.ndarray
    theta_hat_norm: np.ndarray
    u_cmd: np.ndarray
    n: int = 2
    controller: str = ""
    surface: str | None = None
    scenario: str = ""
    integrator: str = "rk4"
    wall_s: float = 0.0
    diverged_at_s: float | None = None
    divergence_reason: str | None = None
    varpi: float | None = None
    plant: str = "model"
    provenance: dict = field(default_factory=dict)

    @classmethod
    def from_arrays(
        cls, t, theta, dtheta, signals: dict, n: int, labels: dict, integrator: str, wall: float
    ):
        """Assemble from the simulator's arrays."""
        s = signals["s"]
        return cls(
            t=t, theta=theta, dtheta=dtheta,
            theta_d=signals["theta_d"], dtheta_d=signals["dtheta_d"], ddtheta_d=signals["ddtheta_d"],
            P=signals["P"], P_d=signals["P_d"], u=signals["u"], ddtheta=signals["ddtheta"], s=s,
            u_sw=signals["u_sw"], F_hat=signals["F_hat"],
            Pi_hat=signals["Pi_hat"], theta_hat_norm=np.reshape(signals["theta_hat_norm"], -1),
            u_cmd=signals.get("u_cmd", signals["u"]), n=n,
            controller=labels.get("controller", ""), surface=labels.get("surface"),
            scenario=labels.get("scenario", ""), integrator=integrator, wall_s=wall,
            varpi=labels.get("varpi"), plant=labels.get("plant", "model"),
            provenance=labels.get("provenance", {}),
        )  # fmt: skip

    @property
    def diverged(self) -> bool:
        """Whether the run stopped early."""
        return self.diverged_at_s is not None

    @functools.cached_property
    def V(self) -> np.ndarray:
        """Lyapunov function ``V = s^T s / 2``, shape (N,); computed when first read (a run's
        caller often reads none of it), read-only."""
        with np.errstate(over="ignore", invalid="ignore"):  # samples past a divergence
            return _read_only(lyapunov_function(self.s))

    @functools.cached_property
    def e(self) -> np.ndarray:
        """Joint position error ``theta - theta_d`` (rad), shape (N, n); computed once, read-only
        (every metric reads it)."""
        return _read_only(self.theta - self.theta_d)

    @functools.cached_property
    def ee_error(self) -> np.ndarray:
        """End-effector error ``P - P_d`` (m), shape (N, 2); computed once, read-only."""
        return _read_only(self.P - self.P_d)

    def truncated(self, k: int, diverged_at_s: float, reason: str) -> SimulationResult:
        """The first ``k`` samples, marked as diverged there."""
        arrays = {name: getattr(self, name)[:k] for name in FIELD_ARRAYS}
        return replace(self, **arrays, diverged_at_s=diverged_at_s, divergence_reason=reason)

    def metadata(self) -> dict:
        """The non-array fields."""
        d = asdict(self)
        return {k: v for k, v in d.items() if k not in ARRAYS}

    # ------------------------------------------------------------------ export
    def columns(self) -> dict[str, np.ndarray]:
        """Flat named columns (``theta_1``, ``u_2``, ...), each shape (N,)."""
        cols: dict[str, np.ndarray] = {}
        for name in ARRAYS:
            a = getattr(self, name)
            if a.ndim == 1:
                cols[name] = a
            else:
                for j in range(a.shape[1]):
                    cols[f"{name}_{j + 1}"] = a[:, j]
        return cols

    def to_csv(self, path: str | Path) -> Path:
        """Write the columns as CSV with a header row; metadata in a ``#`` first line."""
        path = Path(path)
        writable_folder(path)
        cols = self.columns()
        data = np.column_stack(list(cols.values()))
        header = "# " + json.dumps(self.metadata()) + "\n" + ",".join(cols)
        np.savetxt(path, data, delimiter=",", header=header, comments="", fmt="%.17g")
        return path

    def to_npz(self, path: str | Path) -> Path:
        """Write every array and the metadata (as JSON) to a NumPy ``.npz``."""
        path = Path(path)
        writable_folder(path)
        np.savez_compressed(
            path, **{n: getattr(self, n) for n in ARRAYS}, metadata=json.dumps(self.metadata())
        )
        return path

    @classmethod
    def from_npz(cls, path: str | Path) -> SimulationResult:
        """Read what :meth:`to_npz` wrote (``V`` is computed again from ``s``, as for a run).

        Parameters
        ----------
        path : str or Path
            The ``.npz`` file (from anywhere: it is read as data, no array is unpickled).

        Raises
        ------
        InputError
            Not such a file: unreadable, not an NPZ, an array missing, pickled, not numeric
            or of another length than ``t``, or metadata with an unknown key or a value of the
            wrong type; naming the file and what is wrong.
        """
        path = Path(path)
        arrays, meta = _read_npz(path, ARRAYS)
        where = f"result {str(path)!r}"
        hints = typing.get_type_hints(cls)
        allowed = [k for k in hints if k not in ARRAYS]  # what metadata() writes
        unknown = sorted(set(meta) - set(allowed))
        if unknown:
            raise InputError(f"{where}: unknown metadata key {unknown[0]!r}; allowed: "
                             f"{', '.join(allowed)}")  # fmt: skip
        values = {k: coerce(f"{where}: metadata.{k}", v, hints[k]) for k, v in meta.items()}
        if not isinstance(values.get("provenance", {}), dict):
            raise InputError(f"{where}: metadata.provenance needs a table")
        arrays.setdefault("u_cmd", arrays.get("u"))  # written before the command was kept
        missing = [n for n in FIELD_ARRAYS if arrays.get(n) is None]
        if missing:
            raise InputError(f"{where}: no array {missing[0]!r}; not a result of to_npz")
        rows = arrays["t"].shape[0] if arrays["t"].ndim == 1 else None
        for name, a in arrays.items():
            if a.ndim > 2 or (name == "t" and a.ndim != 1) or a.shape[:1] != (rows,):
                raise InputError(f"{where}: array {name!r} has shape {a.shape}; needs "
                                 f"({rows}, ...) like t, one row per sample")  # fmt: skip
        arrays.pop("V", None)  # a function of s: computed from the file's s when read
        return cls(**arrays, **values)


def _read_only(a: np.ndarray) -> np.ndarray:
    a.flags.writeable = False
    return a


def _read_npz(path: Path, names: Sequence[str]) -> tuple[dict[str, np.ndarray], dict]:
    """The float arrays ``names`` present in an NPZ and its JSON metadata (a table);
    :class:`InputError` naming the file for anything else (no array is ever unpickled)."""
    where = f"result {str(path)!r}"
    try:
        with np.load(path, allow_pickle=False) as data:
            text = str(data["metadata"]) if "metadata" in data else None
            arrays = {n: data[n] for n in names if n in data}
    except NPZ_ERRORS as exc:
        raise InputError(f"{where}: {npz_refusal(exc)}") from None
    if text is None:
        raise InputError(f"{where}: holds no metadata; not a result of to_npz")
    meta = parse_json(text, f"{where}: metadata")
    if not isinstance(meta, dict):
        raise InputError(f"{where}: metadata is not a JSON object")
    for name, a in arrays.items():
        if a.dtype.kind not in "fiu":
            raise InputError(f"{where}: array {name!r} holds {a.dtype}, not numbers")
        arrays[name] = a.astype(float, copy=False)
    return arrays, meta


def read_npz_metadata(path: str | Path) -> dict:
    """The JSON metadata of a result NPZ (with its ``provenance``), read as data.

    Raises
    ------
    InputError
        Not a result NPZ, naming the file.
    """
    return _read_npz(Path(path), ())[1]
