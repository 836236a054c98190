"""Lagrangian dynamics of a planar linkage: open revolute chains plus holonomic closure.

A :class:`PlanarLinkage` is a staged object, in the manner of
``sympy.physics.mechanics``: construct it from its chains, closures and actuated
joints, call :meth:`PlanarLinkage.derive`, then read the results (``M``, ``C``,
``W`` ...) as read-only properties, which refuse to answer before ``derive``.

Conventions
-----------
* Every link is a rigid bar in the plane. Its centre of mass lies on the bar's
  axis at distance ``com`` from the proximal joint, and ``inertia`` is its moment
  of inertia about that centre of mass.
* ``gravity`` is the acceleration vector of gravity in the plane (default zero,
  the horizontal plane of the five-bar); the potential energy is
  ``V = -sum_i m_i g . c_i`` and the Lagrangian ``L = T - V``.
* A chain's joint coordinates are either *absolute* (each angle measured
  counter-clockwise from +x) or *relative* (each angle measured from the
  previous link's axis, the first one from +x).
* A closure says that two points coincide (a revolute joint between them): two
  scalar equations ``phi(q) = 0``. A point is named by a chain (its tip) or by a
  link (its distal end).
* ``q`` stacks the joint coordinates of all chains, chain by chain. The actuated
  coordinates ``theta_a`` are a chosen subset, the others are passive; the
  passive velocities follow from ``Phi_q q_dot = 0``.

The reduced dynamics on the actuated coordinates are (DESIGN §3)::

    M_a = W^T M W,   C_a = W^T (M W_dot + C W),   G_a = W^T G,   M_a th_a'' + C_a th_a' + G_a = tau_a

with ``W = dq/dtheta_a`` and ``C`` the Christoffel-consistent Coriolis matrix,
so that ``M_a_dot - 2 C_a`` is skew-symmetric, and ``G = dV/dq``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import sympy as sp
from sympy.simplify.fu import TR8

from .expressions import as_expression


class NotDerivedError(RuntimeError):
    """Raised when a result of a :class:`PlanarLinkage` is read before ``derive()``."""


@dataclass(frozen=True)
class Link:
    """One rigid planar bar.

    Parameters
    ----------
    name : str
        Label used for the joint coordinate (``theta<name>``), e.g. ``"11"``.
    length, com, mass, inertia : sympy.Expr
        Length, distance of the centre of mass from the proximal joint, mass,
        and moment of inertia about the centre of mass (SI units).
    """

    name: str
    length: sp.Expr
    com: sp.Expr
    mass: sp.Expr
    inertia: sp.Expr


@dataclass(frozen=True)
class Chain:
    """An open chain of revolute joints starting at a fixed base point.

    Parameters
    ----------
    name : str
        Label of the chain.
    base : tuple of sympy.Expr, shape (2,)
        Position of the first joint in the base frame.
    links : tuple of Link
        The links from the base outwards.
    angles : {"absolute", "relative"}
        How the joint coordinates are measured (see module docstring).
    """

    name: str
    base: tuple[sp.Expr, sp.Expr]
    links: tuple[Link, ...]
    angles: Literal["absolute", "relative"] = "absolute"

    def __post_init__(self) -> None:
        if self.angles not in ("absolute", "relative"):
            raise ValueError(
                f"chain {self.name!r}: angles={self.angles!r}; allowed: 'absolute', 'relative'"
            )
        if not self.links:
            raise ValueError(f"chain {self.name!r} has no links")


def _unit(angle: sp.Expr) -> sp.Matrix:
    return sp.Matrix([sp.cos(angle), sp.sin(angle)])


class PlanarLinkage:
    """Symbolic dynamics of a planar linkage from its Lagrangian.

    Parameters
    ----------
    chains : sequence of Chain
        The open chains; their joint coordinates, in order, form ``q``.
    closures : sequence of tuple(str, str)
        Pairs of points that coincide, each a chain name (its tip) or a link name
        (its distal end). Empty for a serial mechanism.
    actuated : sequence of str
        Names of the links whose joint coordinates are actuated (``theta_a``).
        With closures, ``len(q) - len(actuated)`` must equal the number of
        closure equations.
    parameters : tuple of sympy.Symbol, optional
        The order of the physical parameters in generated functions. Default:
        every free symbol of the links, bases and gravity, sorted by name.
    gravity : tuple of sympy.Expr, shape (2,), optional
        Acceleration of gravity in the plane (m/s²), e.g. ``(0, -9.81)`` for a
        vertical plane with y up; default ``(0, 0)``.

    Examples
    --------
    >>> from fivebar_smc.derivation.models import two_link_arm
    >>> arm = two_link_arm().derive()
    >>> arm.M_a.shape
    (2, 2)
    """

    def __init__(
        self,
        chains: list[Chain] | tuple[Chain, ...],
        closures: list[tuple[str, str]] | tuple[tuple[str, str], ...] = (),
        actuated: list[str] | tuple[str, ...] = (),
        parameters: tuple[sp.Symbol, ...] | None = None,
        gravity: tuple[sp.Expr, sp.Expr] = (sp.Integer(0), sp.Integer(0)),
    ) -> None:
        self.chains = tuple(chains)
        self.closures = tuple(closures)
        self.gravity = tuple(as_expression(g) for g in gravity)
        if len(self.gravity) != 2:
            raise ValueError(f"gravity={gravity!r}: needs 2 components (x, y)")
        by_name = {c.name: c for c in self.chains}
        if len(by_name) != len(self.chains):
            raise ValueError("chain names must be unique")
        self._links = [lk for c in self.chains for lk in c.links]
        names = [lk.name for lk in self._links]
        if len(set(names)) != len(names):
            raise ValueError("link names must be unique")
        if set(names) & set(by_name):
            raise ValueError(
                f"names {sorted(set(names) & set(by_name))} are both a chain and a link: a "
                "point's name must say which it is"
            )
        for a, b in self.closures:
            for n in (a, b):
                if n not in by_name and n not in names:
                    raise ValueError(
                        f"closure names unknown point {n!r}; chains: {sorted(by_name)}, "
                        f"links: {names}"
                    )
        unknown = [a for a in actuated if a not in names]
        if unknown:
            raise ValueError(f"actuated joints {unknown} are not links; links: {names}")
        self.actuated = tuple(actuated)
        n_constraints = 2 * len(self.closures)
        if len(names) - len(self.actuated) != n_constraints:
            raise ValueError(
                f"{len(names)} coordinates, {len(self.actuated)} actuated and {n_constraints} "
                "closure equations: the passive coordinates must equal the closure equations"
            )
        self.q = sp.ImmutableMatrix([sp.Symbol(f"theta{n}", real=True) for n in names])
        self.qd = sp.ImmutableMatrix([sp.Symbol(f"dtheta{n}", real=True) for n in names])
        self.active_index = tuple(names.index(a) for a in self.actuated)
        self.passive_index = tuple(i for i in range(len(names)) if i not in self.active_index)
        free = self._free_parameters()
        if parameters is None:
            parameters = tuple(sorted(free, key=lambda s: s.name))
        missing = free - set(parameters)
        if missing:
            raise ValueError(f"parameters omit symbols {sorted(m.name for m in missing)}")
        self.parameters = tuple(parameters)
        self._derived = False

    # ------------------------------------------------------------------ geometry
    def absolute_angles(self) -> dict[str, sp.Expr]:
        """Absolute angle of every link in terms of ``q``."""
        out: dict[str, sp.Expr] = {}
        for chain in self.chains:
            acc = sp.Integer(0)
            for lk in chain.links:
                qi = self.q[[x.name for x in self._links].index(lk.name)]
                acc = acc + qi if chain.angles == "relative" else qi
                out[lk.name] = acc
        return out

    def joint_positions(self, chain: Chain) -> list[sp.Matrix]:
        """Positions of the base joint, every further joint and the tip of ``chain``."""
        ang = self.absolute_angles()
        p = sp.Matrix(chain.base)
        points = [p]
        for lk in chain.links:
            p = p + lk.length * _unit(ang[lk.name])
            points.append(p)
        return points

    def has_point(self, name: str) -> bool:
        """Whether ``name`` names a point: a chain (its tip) or a link (its distal end)."""
        return any(name == chain.name or any(name == lk.name for lk in chain.links)
                   for chain in self.chains)  # fmt: skip

    def point(self, name: str) -> sp.Matrix:
        """Position, shape (2, 1), of the tip of chain ``name`` or the distal end of link ``name``."""
        if not self.has_point(name):
            raise ValueError(f"no chain or link named {name!r}")
        for chain in self.chains:
            joints = self.joint_positions(chain)
            if chain.name == name:
                return joints[-1]
            for k, lk in enumerate(chain.links):
                if lk.name == name:
                    return joints[k + 1]
        raise ValueError(f"no chain or link named {name!r}")

    def com_positions(self) -> dict[str, sp.Matrix]:
        """Centre-of-mass position of every link, shape (2, 1) each."""
        ang = self.absolute_angles()
        out = {}
        for chain in self.chains:
            joints = self.joint_positions(chain)
            for lk, j in zip(chain.links, joints, strict=False):
                out[lk.name] = j + lk.com * _unit(ang[lk.name])
        return out

    # ------------------------------------------------------------------ stages
    def derive(self) -> PlanarLinkage:
        """Form the Lagrangian, ``M``, ``C``, the closure and the reduced dynamics.

        Returns
        -------
        PlanarLinkage
            ``self``, so that ``linkage.derive().M_a`` reads naturally.
        """
        q, qd = self.q, self.qd
        ang = self.absolute_angles()
        coms = self.com_positions()
        T = sp.Integer(0)
        for lk in self._links:
            v = coms[lk.name].jacobian(q) * qd
            w = sp.Matrix([ang[lk.name]]).jacobian(q) * qd
            T += (
                sp.Rational(1, 2) * lk.mass * (v.T * v)[0]
                + sp.Rational(1, 2) * lk.inertia * w[0] ** 2
            )
        self._T = sp.expand(T)
        g = sp.Matrix(self.gravity)
        self._V = sp.expand(-sum((lk.mass * (g.T * coms[lk.name])[0] for lk in self._links),
                                 sp.Integer(0)))  # fmt: skip
        self._lagrangian = self._T - self._V
        n = len(q)
        hess = sp.hessian(self._lagrangian, qd)
        # Entries are sums of products of two unit vectors' components: product-to-sum
        # (Fu's TR8) turns cos a cos b + sin a sin b into cos(a - b) directly. It gives the
        # same expressions as trigsimp (identical for the five-bar and the two-link arm) about
        # 100 times faster (a 3R arm: 0.1 s against 10 s).
        self._M = sp.Matrix(n, n, lambda i, j: sp.expand(TR8(sp.expand(hess[i, j]))))
        self._C = self._christoffel_coriolis(self._M)
        self._G = sp.Matrix([sp.diff(self._V, qi) for qi in q])
        self._derive_closure()
        # Results are read-only: an assignment into a derived matrix would silently
        # corrupt every later stage and generated function.
        for name in ("_M", "_C", "_G", "_phi", "_Phi_q", "_Jp", "_W", "_W_dot", "_M_a", "_C_a",
                     "_G_a", "theta_a", "dtheta_a"):  # fmt: skip
            setattr(self, name, sp.ImmutableMatrix(getattr(self, name)))
        self._derived = True
        return self

    def _christoffel_coriolis(self, M: sp.Matrix) -> sp.Matrix:
        q, qd = self.q, self.qd
        n = len(q)
        dM = [M.diff(q[i]) for i in range(n)]
        C = sp.zeros(n, n)
        for k in range(n):
            for j in range(n):
                C[k, j] = sum(
                    sp.Rational(1, 2) * (dM[i][k, j] + dM[j][k, i] - dM[k][i, j]) * qd[i]
                    for i in range(n)
                )
        return C

    def _derive_closure(self) -> None:
        q = self.q
        phi = []
        for a, b in self.closures:
            phi.extend(list(self.point(a) - self.point(b)))
        self._phi = sp.Matrix(phi) if phi else sp.zeros(0, 1)
        n, na = len(q), len(self.active_index)
        self.theta_a = sp.Matrix([q[i] for i in self.active_index])
        self.dtheta_a = sp.Matrix([self.qd[i] for i in self.active_index])
        W = sp.zeros(n, na)
        for col, i in enumerate(self.active_index):
            W[i, col] = 1
        if phi:
            self._Phi_q = self._phi.jacobian(q)
            Jp = self._Phi_q.extract(list(range(len(phi))), list(self.passive_index))
            Ja = self._Phi_q.extract(list(range(len(phi))), list(self.active_index))
            Wp = -(Jp.adjugate() * Ja) / Jp.det()
            Wp = Wp.applyfunc(lambda e: sp.trigsimp(sp.factor_terms(sp.expand_trig(sp.expand(e)))))
            self._Jp = Jp
            for r, i in enumerate(self.passive_index):
                for col in range(na):
                    W[i, col] = Wp[r, col]
        else:
            self._Phi_q = sp.zeros(0, n)
            self._Jp = sp.zeros(0, 0)
        self._W = W
        # W_dot = sum_i dW/dq_i * q_dot_i with q_dot = W theta_a_dot (the constraint manifold).
        qdot_on_manifold = W * self.dtheta_a
        self._W_dot = sum((W.diff(q[i]) * qdot_on_manifold[i] for i in range(n)), sp.zeros(n, na))
        C_on_manifold = self._C.subs(dict(zip(self.qd, qdot_on_manifold, strict=True)))
        self._M_a = W.T * self._M * W
        self._C_a = W.T * (self._M * self._W_dot + C_on_manifold * W)
        self._G_a = W.T * self._G

    # ------------------------------------------------------------------ results
    @property
    def derived(self) -> bool:
        """Whether :meth:`derive` has run."""
        return self._derived

    def _need(self, value):
        if not self._derived:
            raise NotDerivedError("call derive() before reading the derived results")
        return value

    @property
    def kinetic_energy(self) -> sp.Expr:
        """Kinetic energy ``T(q, q_dot)``."""
        return self._need(getattr(self, "_T", None))

    @property
    def potential_energy(self) -> sp.Expr:
        """Potential energy of gravity ``V(q) = -sum_i m_i g·c_i`` (0 without gravity)."""
        return self._need(getattr(self, "_V", None))

    @property
    def lagrangian(self) -> sp.Expr:
        """Lagrangian ``L = T - V``."""
        return self._need(getattr(self, "_lagrangian", None))

    @property
    def M(self) -> sp.ImmutableMatrix:
        """Mass matrix of the open chains, ``ImmutableMatrix, shape(n, n)``, n = len(q)."""
        return self._need(getattr(self, "_M", None))

    @property
    def C(self) -> sp.ImmutableMatrix:
        """Christoffel Coriolis matrix of the open chains, ``ImmutableMatrix, shape(n, n)``."""
        return self._need(getattr(self, "_C", None))

    @property
    def G(self) -> sp.ImmutableMatrix:
        """Gravity torques of the open chains ``dV/dq``, ``ImmutableMatrix, shape(n, 1)``."""
        return self._need(getattr(self, "_G", None))

    @property
    def G_a(self) -> sp.ImmutableMatrix:
        """Reduced gravity torques ``W^T G``, ``ImmutableMatrix, shape(n_a, 1)``, in ``q``."""
        return self._need(getattr(self, "_G_a", None))

    @property
    def phi(self) -> sp.ImmutableMatrix:
        """Loop-closure residual ``phi(q)``, ``ImmutableMatrix, shape(2 * n_closures, 1)``."""
        return self._need(getattr(self, "_phi", None))

    @property
    def Phi_q(self) -> sp.ImmutableMatrix:
        """Constraint Jacobian ``d phi / d q``, ``ImmutableMatrix, shape(2 * n_closures, n)``."""
        return self._need(getattr(self, "_Phi_q", None))

    @property
    def J_passive(self) -> sp.ImmutableMatrix:
        """Constraint Jacobian for the passive coordinates (singular at type-2 singularities)."""
        return self._need(getattr(self, "_Jp", None))

    @property
    def W(self) -> sp.ImmutableMatrix:
        """``W = dq / d theta_a``, ``ImmutableMatrix, shape(n, n_a)``, a function of ``q``."""
        return self._need(getattr(self, "_W", None))

    @property
    def W_dot(self) -> sp.ImmutableMatrix:
        """Time derivative of ``W`` on the constraint manifold, ``ImmutableMatrix, shape(n, n_a)``."""
        return self._need(getattr(self, "_W_dot", None))

    @property
    def M_a(self) -> sp.ImmutableMatrix:
        """Reduced mass matrix ``W^T M W``, ``ImmutableMatrix, shape(n_a, n_a)``, in ``q``."""
        return self._need(getattr(self, "_M_a", None))

    @property
    def C_a(self) -> sp.ImmutableMatrix:
        """Reduced Coriolis matrix ``W^T (M W_dot + C W)``, in ``q`` and ``dtheta_a``."""
        return self._need(getattr(self, "_C_a", None))

    def _free_parameters(self) -> set[sp.Symbol]:
        syms: set[sp.Symbol] = set()
        for lk in self._links:
            for e in (lk.length, lk.com, lk.mass, lk.inertia):
                syms |= as_expression(e).free_symbols
        for c in self.chains:
            for e in c.base:
                syms |= as_expression(e).free_symbols
        for e in self.gravity:
            syms |= e.free_symbols
        return syms
