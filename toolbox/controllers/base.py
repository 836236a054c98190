"""What every controller shares: the signals it sees, signed powers, parameter checks.

A controller is a small frozen object that knows its parameters, its states and
its law, and nothing about integration or plotting. Its law is written once, in
CasADi symbols, in two phases so that no algebraic loop arises (DESIGN §5):

1. :meth:`Controller.control` gives the torque ``u`` from the measured state and
   the controller's own states only;
2. :meth:`Controller.update` gives the controller's state derivatives and its
   signals (``s``, ``u_sw`` ...) once the plant's acceleration under that ``u``
   is known (the full-order surfaces need the acceleration error).
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from abc import ABC, abstractmethod
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..errors import InputError, TheoryWarning
from ..storage.records import joint_values
from .model import ControlModel


def sig(x: ca.SX, mu: float) -> ca.SX:
    """Signed power ``x^[mu] = |x|^mu sgn(x)``, elementwise (5)."""
    return ca.sign(x) * ca.fabs(x) ** mu


def per_joint(values: tuple) -> ca.SX | ca.DM:
    """A per-joint gain tuple as a column: numbers (a ``DM``) or, in a loop built with
    runtime gains (:mod:`fivebar_smc.toolbox.controllers.gains`), symbols (an ``SX``)."""
    return ca.vertcat(*values)


@dataclass(frozen=True)
class ControlContext:
    """The symbols a control law may read.

    The argument ``c`` of :meth:`Controller.control` and :meth:`Controller.update`. Every
    joint signal is a CasADi column of ``n`` rows, one per actuated joint; errors are
    measured minus desired (``e = theta - theta_d``), so a law's feedback enters with a
    minus sign (``- kp * c.e``).

    Attributes
    ----------
    t : SX, shape (1, 1)
        Time (s).
    theta, dtheta : SX, shape (n, 1)
        Measured joint angles (rad) and rates (rad/s): the plant's state in a continuous
        loop, what the sensors and estimators give in a sampled one.
    theta_d, dtheta_d, ddtheta_d : SX, shape (n, 1)
        Desired angles (rad), rates (rad/s) and accelerations (rad/s²).
    z : SX, shape (n_z, 1)
        The controller's own states, in the order of :meth:`Controller.state_sizes`
        (``n_z`` is their total size; cut them with :meth:`Controller.split`).
    model : ControlModel
        The controller's model of the plant, ``x_ddot = F + Q u``.
    e : SX, shape (n, 1)
        Position error ``theta - theta_d`` (rad); a property.
    de : SX, shape (n, 1)
        Velocity error ``dtheta - dtheta_d`` (rad/s); a property.
    """

    t: ca.SX
    theta: ca.SX
    dtheta: ca.SX
    theta_d: ca.SX
    dtheta_d: ca.SX
    ddtheta_d: ca.SX
    z: ca.SX
    model: ControlModel

    @property
    def e(self) -> ca.SX:
        """Position error ``theta - theta_d`` (rad), shape (n, 1)."""
        return self.theta - self.theta_d

    @property
    def de(self) -> ca.SX:
        """Velocity error ``dtheta - dtheta_d`` (rad/s), shape (n, 1)."""
        return self.dtheta - self.dtheta_d


class Controller(ABC):
    """Interface of a control law (see the module docstring).

    Subclasses are frozen dataclasses with a ``params`` field.
    """

    name: str
    surface: str | None = None

    @property
    def lyapunov_varpi(self) -> float | None:
        """The ``varpi`` of the bound ``V_dot <= -varpi |s|`` this law claims, if any."""
        return None

    @abstractmethod
    def state_sizes(self, n: int) -> dict[str, int]:
        """Names and sizes of the controller's states for ``n`` joints, in order."""

    def initial_state(self, n: int) -> np.ndarray:
        """Initial controller states (zeros unless a subclass says otherwise)."""
        return np.zeros(sum(self.state_sizes(n).values()))

    def split(self, z: ca.SX, n: int) -> dict[str, ca.SX]:
        """The controller state vector cut into its named parts."""
        out, k = {}, 0
        for name, size in self.state_sizes(n).items():
            out[name] = z[k : k + size]
            k += size
        return out

    @abstractmethod
    def control(self, c: ControlContext) -> ca.SX:
        """Joint torques ``u`` (N m), a CasADi column of shape (n, 1), from the context ``c``
        (:class:`ControlContext`) alone."""

    @abstractmethod
    def update(self, c: ControlContext, u: ca.SX, ddtheta: ca.SX) -> tuple[ca.SX, dict[str, ca.SX]]:
        """State derivatives and named signals (``s``, ``u_sw``, ``F_hat`` and, where the
        law has them, ``Pi_hat``, ``theta_hat_norm``).

        Parameters
        ----------
        c : ControlContext
            What the law reads.
        u : SX, shape (n, 1)
            The torque :meth:`control` gave (N m).
        ddtheta : SX, shape (n, 1)
            The plant's acceleration under ``u`` (rad/s²).

        Returns
        -------
        zdot : SX, shape (n_z, 1)
            The derivatives of the controller's states, in the order of :meth:`state_sizes`.
        signals : dict of str -> SX
            Each of shape (n, 1); ``s`` is required.
        """


def for_joints(controller: Controller, n: int) -> Controller:
    """``controller`` for a mechanism of ``n`` actuated joints (every law is written for the
    general second-order system (1)): each per-joint gain with one value, or values all
    equal (Table 2's, written for the five-bar's two joints), repeated for every joint, and
    the RBF network's input size ``5 n`` (``z = (e, de, theta_d, dtheta_d, ddtheta_d)``).

    Parameters
    ----------
    controller : Controller
        A controller whose ``params`` is a dataclass (a user's without ``params`` is
        returned as it is).
    n : int
        Number of joints.

    Raises
    ------
    InputError
        A per-joint gain of unequal values and another count than ``n``, or a network
        whose ``inputs`` is neither its default nor ``5 n``; naming it.
    """
    params = getattr(controller, "params", None)
    if params is None or not dataclasses.is_dataclass(params):
        return controller
    changes: dict[str, object] = {}
    for f in dataclasses.fields(params):
        value = getattr(params, f.name)
        if isinstance(value, tuple) and value and all(isinstance(v, int | float) for v in value):
            resized = joint_values(f"{controller.name}: {f.name}", value, n)
            if resized != value:
                changes[f.name] = resized
    rbf = getattr(params, "rbf", None)
    if rbf is not None and rbf.inputs != 5 * n:
        if rbf.inputs != type(rbf)().inputs:
            raise InputError(f"{controller.name}: rbf.inputs={rbf.inputs!r}: the network's input "
                             f"z = (e, de, theta_d, dtheta_d, ddtheta_d) has 5 n = {5 * n} entries")  # fmt: skip
        changes["rbf"] = dataclasses.replace(rbf, inputs=5 * n)
    if not changes:
        return controller
    return dataclasses.replace(controller, params=dataclasses.replace(params, **changes))


# --------------------------------------------------------------------- parameter checks
def require_positive(controller: str, **values: float | tuple[float, ...]) -> None:
    """Raise :class:`InputError` for any value that is not a finite number > 0."""
    for key, value in values.items():
        items = value if isinstance(value, tuple) else (value,)
        for v in items:
            if (
                isinstance(v, bool)
                or not isinstance(v, int | float)
                or not math.isfinite(v)
                or v <= 0
            ):
                raise InputError(f"{controller}: {key}={value!r}: must be a finite number > 0")


def require_length(controller: str, key: str, value: tuple, n: int) -> None:
    """Raise :class:`InputError` unless ``value`` has ``n`` entries."""
    if not isinstance(value, tuple | list) or len(value) != n:
        raise InputError(f"{controller}: {key}={value!r}: needs {n} numbers, one per joint")


def warn_theory(controller: str, message: str) -> None:
    """A :class:`TheoryWarning`: computable, but outside a theorem's assumptions."""
    warnings.warn(f"{controller}: {message}", TheoryWarning, stacklevel=4)


def check_full_order_exponents(controller: str, mu1: float, mu2: float) -> None:
    """Warn where (mu1, mu2) leave Feng, Han & Yu's finite-time conditions."""
    if not 0 < mu1 < 1:
        warn_theory(
            controller, f"mu1={mu1!r} is outside (0, 1): finite-time convergence is not guaranteed"
        )
    consistent = 2 * mu1 / (1 + mu1)
    if abs(mu2 - consistent) > 1e-12:
        warn_theory(
            controller,
            f"mu2={mu2!r} differs from 2 mu1 / (1 + mu1) = {consistent:.6g} required by the surface's "
            "theorem (the paper's Table 2 prints 0.6 for mu1 = 0.5); pass mu2=2/3 for the consistent value",
        )
