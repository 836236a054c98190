"""The controllers' model of the plant, in the paper's form (1): ``x_ddot = F(x) + Q(x) u``.

This is the interface a control law needs from a plant model and nothing more:
what the controllers believe, not what the plant does
(:class:`fivebar_smc.toolbox.sim.plant.Plant`). Its numeric parameters travel
as a CasADi symbol vector with values, so one built simulation serves many
parameter sets.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import casadi as ca
import numpy as np


@dataclass(frozen=True)
class ControlModel:
    """A controller's model ``x_ddot = F(x) + Q(x) u`` of the plant.

    Attributes
    ----------
    F : callable (theta, dtheta) -> SX
    Q_inv_times : callable (theta, dtheta, v) -> SX
        ``Q(x)^-1 v``; for a mechanism ``Q^-1 = M`` so no inverse is formed.
    parameters : SX
    values : ndarray
    structural : tuple of int
        As for :class:`Plant`: parameters a built loop binds to their values.
    """

    F: Callable[[ca.SX, ca.SX], ca.SX]
    Q_inv_times: Callable[[ca.SX, ca.SX, ca.SX], ca.SX]
    parameters: ca.SX
    values: np.ndarray
    structural: tuple[int, ...] = ()

    @classmethod
    def from_F_Q(
        cls, F: Callable, Q: Callable, parameters: ca.SX | None = None, values=None
    ) -> ControlModel:
        """From any ``F(theta, dtheta)`` and ``Q(theta, dtheta)`` (the paper's general class)."""
        return cls(
            F=F,
            Q_inv_times=lambda th, dth, v: ca.solve(Q(th, dth), v),
            parameters=parameters if parameters is not None else ca.SX.zeros(0),
            values=np.asarray(values if values is not None else [], float),
        )

    @classmethod
    def from_mass_coriolis(
        cls,
        mass_coriolis: ca.Function,
        values: np.ndarray,
        structural: tuple[int, ...] = (),
        gravity: ca.Function | None = None,
    ) -> ControlModel:
        """From a mechanism's ``mass_coriolis(theta, dtheta, p) -> (M, C)`` and, where it has
        gravity, ``gravity(theta, p) -> G``: ``F = -M^-1 (C dtheta + G)``, ``Q = M^-1``;
        ``structural`` as in the class."""
        p = ca.SX.sym("p_model", len(values))

        def F(th: ca.SX, dth: ca.SX) -> ca.SX:
            M, C = mass_coriolis(th, dth, p)
            if gravity is None:
                return -ca.solve(M, C @ dth)
            return -ca.solve(M, C @ dth + gravity(th, p))

        def Q_inv_times(th: ca.SX, dth: ca.SX, v: ca.SX) -> ca.SX:
            return mass_coriolis(th, dth, p)[0] @ v

        return cls(F, Q_inv_times, p, np.asarray(values, float), tuple(structural))
