"""The five-bar's generated functions, loaded from the cache, behind validated calls.

:func:`load_functions` returns the CasADi functions of
:mod:`fivebar_smc.toolbox.dynamics.functions`, deriving them (sympy, ~1 s) only when the
cache holds no valid entry for the current derivation source and library
versions. :class:`FiveBarModel` binds them to a parameter set and refuses
unreachable or singular configurations with a clear error.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from fivebar_smc import derivation

from ..codegen.toolchain import casadi_version
from ..errors import InputError, SingularConfigurationError, UnreachableConfigurationError
from ..storage.cache import cached_build, hash_key
from ..storage.provenance import package_version
from .parameters import FiveBarParameters
from .signatures import SIGNATURES

#: Below this distance (see the ``singularity`` function) a configuration is refused.
SINGULARITY_TOLERANCE = 0.05

_HERE = Path(__file__).resolve().parent
#: Source files the generated functions are made from: a change in any rebuilds the cache.
GENERATION_SOURCES: tuple[Path, ...] = (
    *sorted(Path(derivation.__file__).resolve().parent.glob("*.py")),
    _HERE / "sympy_casadi.py",
    _HERE / "functions.py",
    _HERE / "signatures.py",
)


def derivation_versions() -> dict[str, str | None]:
    """The versions of the libraries a derivation's output depends on (sympy, CasADi), as the
    cache keys of what is derived name them (read without importing sympy)."""
    return {"sympy": package_version("sympy"), "casadi": casadi_version()}


def functions_key() -> str:
    """Cache key of the generated functions: derivation sources and library versions."""
    return hash_key({"what": "five-bar functions", **derivation_versions()}, GENERATION_SOURCES)


def _build_functions(folder: Path) -> None:
    # Imported here: deriving needs sympy, loading what it built does not.
    from fivebar_smc.derivation.models import five_bar, five_bar_kinematics
    from fivebar_smc.derivation.report_data import derivation_report_data

    from .functions import five_bar_functions

    linkage = five_bar().derive()
    for name, fn in five_bar_functions(linkage, five_bar_kinematics()).items():
        fn.save(str(folder / f"{name}.casadi"))
    (folder / "report_data.json").write_text(json.dumps(derivation_report_data(linkage), indent=1))


def functions_entry(force: bool = False) -> tuple[Path, bool]:
    """The cache folder of the generated functions, and whether this call built it."""
    return cached_build("five-bar", functions_key(), _build_functions, force=force)


def load_functions(force: bool = False) -> dict[str, ca.Function]:
    """The five-bar's CasADi functions (see :data:`fivebar_smc.toolbox.dynamics.signatures.SIGNATURES`).

    Parameters
    ----------
    force : bool
        Re-derive even if the cache holds a valid entry.
    """
    entry, _ = functions_entry(force)
    return {name: ca.Function.load(str(entry / f"{name}.casadi")) for name in SIGNATURES}


def _vector(name: str, value: object, size: int) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float).ravel()
    except (TypeError, ValueError):
        raise InputError(f"{name}={value!r}: needs exactly {size} numbers") from None
    if arr.shape != (size,):
        raise InputError(f"{name}={value!r}: needs exactly {size} numbers")
    if not np.all(np.isfinite(arr)):
        raise InputError(f"{name}={value!r}: every number must be finite")
    return arr


@dataclass
class MechanismModel:
    """A mechanism's generated functions with one parameter vector bound, behind validated calls.

    Parameters
    ----------
    functions : dict of str -> casadi.Function
        The generated functions (``fk``, ``singularity``, ``mass_coriolis``, ``gravity``,
        and ``ik`` where the task space is square), e.g. ``Mechanism.functions()``.
    p : ndarray, shape (n_p,)
        The parameter values.
    """

    functions: dict[str, ca.Function]
    p: np.ndarray

    @property
    def n(self) -> int:
        """Number of actuated joints."""
        return self.functions["fk"].numel_in(0)

    def _unreachable(self, theta: np.ndarray) -> str:
        return f"theta={theta.tolist()} rad: the loop cannot close there"

    def _singular_kind(self, type1: float, type2: float) -> str:
        return ("type-1 (the end-effector Jacobian loses rank)" if type1 <= type2
                else "type-2 (the passive block of the closure's Jacobian loses rank)")  # fmt: skip

    def check_configuration(self, theta: object) -> tuple[np.ndarray, np.ndarray]:
        """Validate the actuated angles ``theta`` (rad) and return ``(P, passive)``.

        Raises
        ------
        InputError
            Not ``n`` finite numbers.
        UnreachableConfigurationError
            The loop cannot close.
        SingularConfigurationError
            A singularity measure is below :data:`SINGULARITY_TOLERANCE`.
        """
        th = _vector("theta", theta, self.n)
        P, passive, gap = self.functions["fk"](th, self.p)
        if not float(gap) >= 0:
            raise UnreachableConfigurationError(self._unreachable(th))
        type1, type2 = (float(v) for v in self.functions["singularity"](th, self.p))
        worst = min(type1, type2)
        if worst < SINGULARITY_TOLERANCE or not math.isfinite(worst):
            raise SingularConfigurationError(
                f"theta={th.tolist()} rad is {self._singular_kind(type1, type2)} singular: "
                f"measure {worst:.3g} < allowed minimum {SINGULARITY_TOLERANCE}"
            )
        return np.array(P).ravel(), np.array(passive).ravel()

    def fk(self, theta: object) -> np.ndarray:
        """End-effector position P (m; and the orientation, rad, where the task space has it)
        of a valid configuration."""
        return self.check_configuration(theta)[0]

    def ik(self, point: object) -> np.ndarray:
        """Actuated angles (rad), shape (n,), that put the end-effector at ``point``.

        Raises
        ------
        InputError
            The mechanism's task space is not square (no inverse kinematics).
        UnreachableConfigurationError
            ``point`` is outside the workspace.
        SingularConfigurationError
            The solution is too near a singularity.
        """
        if "ik" not in self.functions:
            raise InputError("this mechanism's task space is not square: it has no inverse "
                             "kinematics; give the initial state in joint space")  # fmt: skip
        size = self.functions["ik"].numel_in(0)
        P = _vector("P", point, size)
        theta = np.array(self.functions["ik"](P, self.p)).ravel()
        reached = np.array(self.functions["fk"](theta, self.p)[0]).ravel()
        if not np.all(np.isfinite(theta)) or not np.allclose(reached, P, rtol=0, atol=1e-9):
            raise UnreachableConfigurationError(f"P={P.tolist()} is outside the workspace")
        self.check_configuration(theta)
        return theta

    def M_a(self, theta: object) -> np.ndarray:
        """Reduced mass matrix (kg m^2), shape (n, n)."""
        self.check_configuration(theta)
        return np.array(self.functions["M_a"](np.asarray(theta, float), self.p))

    def C_a(self, theta: object, dtheta: object) -> np.ndarray:
        """Reduced Coriolis matrix (kg m^2 / s), shape (n, n)."""
        self.check_configuration(theta)
        dth = _vector("dtheta", dtheta, self.n)
        return np.array(self.functions["C_a"](np.asarray(theta, float), dth, self.p))

    def dynamics(self, theta: object, dtheta: object = None) -> dict[str, list]:
        """Everything DESIGN §8's ``dynamics`` command prints, as plain lists: ``theta``,
        ``dtheta``, ``M``, ``C``, ``G`` (N m, zeros without gravity), ``P``, ``passive``."""
        th = _vector("theta", theta, self.n)
        dth = _vector("dtheta", np.zeros(self.n) if dtheta is None else dtheta, self.n)
        P, passive = self.check_configuration(th)
        M, C = self.functions["mass_coriolis"](th, dth, self.p)
        # "+ 0.0" turns IEEE -0.0 (C_a at rest) into 0.0 for the reader.
        return {
            "theta": th.tolist(),
            "dtheta": dth.tolist(),
            "M": (np.array(M) + 0.0).tolist(),
            "C": (np.array(C) + 0.0).tolist(),
            "G": (np.array(self.functions["gravity"](th, self.p)).ravel() + 0.0).tolist(),
            "P": P.tolist(),
            "passive": passive.tolist(),
        }


@dataclass(init=False)
class FiveBarModel(MechanismModel):
    """The five-bar with one parameter set bound, evaluated through CasADi.

    Parameters
    ----------
    params : FiveBarParameters
        Physical parameters (default: the true plant of Table 1).
    functions : dict of str -> casadi.Function, optional
        Generated functions; loaded from the cache when omitted.

    Examples
    --------
    >>> from fivebar_smc.toolbox.dynamics.model import FiveBarModel
    >>> model = FiveBarModel()
    >>> theta = model.ik([0.066, 0.17])
    >>> model.M_a(theta).shape
    (2, 2)
    """

    params: FiveBarParameters

    def __init__(
        self, params: FiveBarParameters | None = None, functions: dict | None = None
    ) -> None:
        self.params = params or FiveBarParameters()
        super().__init__(functions or load_functions(), ca.DM(self.params.vector()))

    def _unreachable(self, theta: np.ndarray) -> str:
        return (f"theta={theta.tolist()} rad: the distal links cannot meet (elbow distance "
                f"exceeds l12 + l22 = {self.params.l12 + self.params.l22} m)")  # fmt: skip

    def _singular_kind(self, type1: float, type2: float) -> str:
        return ("type-1 (a proximal and distal link aligned)" if type1 <= type2
                else "type-2 (distal links aligned)")  # fmt: skip
