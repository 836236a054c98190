"""Independent numeric models of planar linkages, to cross-check the symbolic derivation.

Nothing here uses the linkage's derived dynamics (``M``, ``C``, ``G``, ``W``, ``phi`` ...):
from a :class:`~fivebar_smc.derivation.description.MechanismDescription` it reads only the
structure (chains, links, closures, actuated joints, branches) and the numbers (each link's
length, centre of mass, mass and inertia and gravity, evaluated at the description's
defaults), and computes the dynamics from first principles, numerically:

* :func:`rnea` — recursive Newton–Euler inverse dynamics of a serial chain with relative
  angles (forces and moments passed link to link);
* :func:`constrained_accelerations` — the maximal-coordinate model: every link a free body
  ``(x, y, phi)`` with mass matrix ``diag(m, m, I)``, every revolute joint (base pins, joints
  along the chains, closures) two constraint equations, solved as a KKT system;
* :func:`solve_passive` — the closure solved by (damped) Newton iterations on the branch the
  description names, and :func:`passive_rates` from the constraint velocity equation.

Units: SI throughout (m, kg, kg m², rad, rad/s, N m).
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, replace

import numpy as np
import sympy as sp

from fivebar_smc.derivation.description import MechanismDescription


# --------------------------------------------------------------------------- data
@dataclass(frozen=True)
class Bar:
    """One rigid bar, in numbers.

    Attributes
    ----------
    name : str
        The link's name (its coordinate is ``theta<name>``).
    length : float
        Joint-to-joint length (m).
    com : float
        Distance of the centre of mass from the proximal joint along the bar (m).
    mass : float
        Mass (kg).
    inertia : float
        Moment of inertia about the centre of mass (kg m²).
    """

    name: str
    length: float
    com: float
    mass: float
    inertia: float


@dataclass(frozen=True)
class SerialChain:
    """An open chain of bars from a fixed base point, in numbers.

    Attributes
    ----------
    name : str
        The chain's name (a point name: its tip).
    base : numpy.ndarray, shape (2,)
        Position of the first joint (m).
    bars : tuple of Bar
        From the base outwards.
    relative : bool
        Whether the joint angles are relative (each from the previous bar's axis, the first
        from +x) rather than absolute (each from +x).
    """

    name: str
    base: np.ndarray
    bars: tuple[Bar, ...]
    relative: bool


@dataclass(frozen=True)
class Mechanism:
    """A planar linkage in numbers: what the independent models need, nothing derived.

    Attributes
    ----------
    chains : tuple of SerialChain
        The open chains; their coordinates, chain by chain, form ``q`` (as in the linkage).
    closures : tuple of (str, str)
        Pairs of points (a chain's tip or a link's distal end) joined by a revolute joint.
    branches : tuple of {"left", "right"}
        Per closure, the side of the directed line from the first point's known joint to
        the second's on which the closing joint lies.
    actuated : tuple of int
        Indices into ``q`` of the actuated coordinates, in the order of ``theta_a``.
    gravity : numpy.ndarray, shape (2,)
        Acceleration of gravity (m/s²).
    """

    chains: tuple[SerialChain, ...]
    closures: tuple[tuple[str, str], ...]
    branches: tuple[str, ...]
    actuated: tuple[int, ...]
    gravity: np.ndarray

    @property
    def bars(self) -> tuple[Bar, ...]:
        """Every bar, in the order of ``q``."""
        return tuple(b for c in self.chains for b in c.bars)

    @property
    def n(self) -> int:
        """Number of joint coordinates (the length of ``q``)."""
        return len(self.bars)

    @property
    def passive(self) -> tuple[int, ...]:
        """Indices into ``q`` of the passive coordinates."""
        return tuple(i for i in range(self.n) if i not in self.actuated)

    def with_bar(self, name: str, **fields: float) -> Mechanism:
        """A copy with the fields of bar ``name`` replaced (e.g. ``mass=0.5``)."""
        chains = tuple(
            replace(c, bars=tuple(replace(b, **fields) if b.name == name else b for b in c.bars))
            for c in self.chains
        )
        return replace(self, chains=chains)


def numeric_mechanism(description: MechanismDescription) -> Mechanism:
    """The numbers of a description at its default parameters.

    Parameters
    ----------
    description : MechanismDescription
        A parsed description; its linkage need not be derived (only its structure is read).

    Returns
    -------
    Mechanism
    """
    linkage = description.linkage
    values = {s: description.defaults[s.name] for s in linkage.parameters}

    def number(expr: object) -> float:
        return float(sp.sympify(expr).subs(values))

    chains = tuple(
        SerialChain(
            name=c.name,
            base=np.array([number(v) for v in c.base]),
            bars=tuple(
                Bar(lk.name, number(lk.length), number(lk.com), number(lk.mass), number(lk.inertia))
                for lk in c.links
            ),
            relative=c.angles == "relative",
        )
        for c in linkage.chains
    )
    names = [b.name for c in chains for b in c.bars]
    return Mechanism(
        chains=chains,
        closures=tuple(tuple(c) for c in linkage.closures),
        branches=tuple(description.branches),
        actuated=tuple(names.index(a) for a in linkage.actuated),
        gravity=np.array([number(g) for g in linkage.gravity]),
    )


# --------------------------------------------------------------------------- kinematics
def _unit(angle: float) -> np.ndarray:
    return np.array([np.cos(angle), np.sin(angle)])


def _normal(angle: float) -> np.ndarray:
    # d(unit)/d(angle): the unit vector turned +90 degrees.
    return np.array([-np.sin(angle), np.cos(angle)])


def _cross(a: np.ndarray, b: np.ndarray) -> float:
    """z-component of the planar cross product a x b."""
    return float(a[0] * b[1] - a[1] * b[0])


def wrap(angle: np.ndarray | float) -> np.ndarray:
    """Angles wrapped into [-pi, pi) (rad), same shape."""
    return (np.asarray(angle) + np.pi) % (2 * np.pi) - np.pi


def _slices(mech: Mechanism) -> list[slice]:
    out, start = [], 0
    for c in mech.chains:
        out.append(slice(start, start + len(c.bars)))
        start += len(c.bars)
    return out


def _to_absolute(chain: SerialChain) -> np.ndarray:
    """Matrix T with absolute angles = T @ (the chain's coordinates): lower-triangular ones
    for relative angles, identity for absolute ones. Rates and accelerations map alike."""
    k = len(chain.bars)
    return np.tril(np.ones((k, k))) if chain.relative else np.eye(k)


def _locate(mech: Mechanism, name: str) -> tuple[int, int]:
    """(chain index, bar index in it) of the bar whose distal end is point ``name``."""
    for ci, c in enumerate(mech.chains):
        if c.name == name:
            return ci, len(c.bars) - 1
        for k, b in enumerate(c.bars):
            if b.name == name:
                return ci, k
    raise ValueError(f"no chain or link named {name!r}")


def joint_positions(mech: Mechanism, q: np.ndarray, chain: int) -> np.ndarray:
    """Positions (m) of the base joint, every further joint and the tip of chain ``chain``.

    Returns
    -------
    numpy.ndarray, shape (k + 1, 2)
        For a chain of k bars.
    """
    c = mech.chains[chain]
    alpha = _to_absolute(c) @ q[_slices(mech)[chain]]
    steps = [b.length * _unit(a) for b, a in zip(c.bars, alpha, strict=True)]
    return np.vstack([c.base, c.base + np.cumsum(steps, axis=0)])


def point(mech: Mechanism, q: np.ndarray, name: str) -> np.ndarray:
    """Position (m), shape (2,), of point ``name`` (a chain's tip or a link's distal end)."""
    ci, k = _locate(mech, name)
    return joint_positions(mech, q, ci)[k + 1]


def known_joint(mech: Mechanism, q: np.ndarray, name: str) -> np.ndarray:
    """Position (m), shape (2,), of the proximal joint of the bar ending at point ``name``:
    the joint the branch convention measures from."""
    ci, k = _locate(mech, name)
    return joint_positions(mech, q, ci)[k]


def point_jacobian(mech: Mechanism, q: np.ndarray, name: str) -> np.ndarray:
    """d(point ``name``)/dq (m/rad), shape (2, n), analytic."""
    ci, k = _locate(mech, name)
    c, s = mech.chains[ci], _slices(mech)[ci]
    T = _to_absolute(c)
    alpha = T @ q[s]
    J = np.zeros((2, mech.n))
    # p = base + sum_j l_j u(alpha_j), alpha = T q_chain: dp/dq_chain = sum_j l_j n(alpha_j) T[j].
    J[:, s] = sum(
        (np.outer(c.bars[j].length * _normal(alpha[j]), T[j]) for j in range(k + 1)),
        np.zeros((2, len(c.bars))),
    )
    return J


def closure_residual(mech: Mechanism, q: np.ndarray) -> np.ndarray:
    """Closure residual (m), shape (2 * n_closures,): point a minus point b per closure."""
    if not mech.closures:
        return np.zeros(0)
    # Each chain's joints once (Newton calls this in its inner loop).
    joints = [joint_positions(mech, q, ci) for ci in range(len(mech.chains))]

    def at(name: str) -> np.ndarray:
        ci, k = _locate(mech, name)
        return joints[ci][k + 1]

    return np.concatenate([at(a) - at(b) for a, b in mech.closures])


def closure_jacobian(mech: Mechanism, q: np.ndarray) -> np.ndarray:
    """d(closure residual)/dq (m/rad), shape (2 * n_closures, n)."""
    if not mech.closures:
        return np.zeros((0, mech.n))
    return np.vstack(
        [point_jacobian(mech, q, a) - point_jacobian(mech, q, b) for a, b in mech.closures]
    )


def branch_sides(mech: Mechanism, q: np.ndarray) -> tuple[str, ...]:
    """Per closure, ``"left"`` or ``"right"``: the side of the directed line from the first
    point's known joint to the second's on which the closing joint lies, at ``q``."""
    sides = []
    for a, b in mech.closures:
        ka, kb = known_joint(mech, q, a), known_joint(mech, q, b)
        sides.append("left" if _cross(kb - ka, point(mech, q, a) - ka) > 0 else "right")
    return tuple(sides)


def _damped_newton(
    mech: Mechanism, x: np.ndarray, pas: list[int], tol: float, iterations: int = 50
) -> np.ndarray | None:
    """Newton on the closure over the passive angles, each step halved until the residual
    shrinks (plain Newton cycles from many far seeds); None where it does not converge."""
    r = closure_residual(mech, x)
    for _ in range(iterations):
        norm = np.linalg.norm(r)
        if np.max(np.abs(r)) < tol:
            return x
        try:
            step = np.linalg.solve(closure_jacobian(mech, x)[:, pas], r)
        except np.linalg.LinAlgError:
            return None
        for _ in range(30):
            trial = x.copy()
            trial[pas] -= step
            r_trial = closure_residual(mech, trial)
            if np.linalg.norm(r_trial) < norm or np.max(np.abs(r_trial)) < tol:
                break
            step = step / 2
        else:
            return None  # no descent: a stationary point of the residual, not a solution
        x, r = trial, r_trial
    return None


def solve_passive(
    mech: Mechanism, theta_a: np.ndarray, seeds_per_angle: int = 4, tol: float = 1e-14
) -> np.ndarray:
    """The full coordinates on the named branch, for given actuated angles, by Newton.

    Damped Newton on the closure residual over the passive angles, started from a grid of
    seeds; the converged solutions on the description's branches must all be one (else the
    branch does not pick one assembly, and this refuses).

    Parameters
    ----------
    mech : Mechanism
    theta_a : numpy.ndarray, shape (n_a,)
        Actuated coordinates (rad).
    seeds_per_angle : int
        Seeds per passive angle, evenly spaced over a turn (the grid has this to the power
        of the number of passive angles).
    tol : float
        Convergence: the residual's max-norm (m).

    Returns
    -------
    numpy.ndarray, shape (n,)
        ``q`` with the passive angles wrapped into [-pi, pi).

    Raises
    ------
    ValueError
        No seed converges on the branch, or distinct solutions lie on it.
    """
    act, pas = list(mech.actuated), list(mech.passive)
    q = np.zeros(mech.n)
    q[act] = theta_a
    if not pas:
        return q
    # Offset from round angles, so that no seed puts two bars exactly in line (singular).
    grid = np.linspace(-np.pi, np.pi, seeds_per_angle, endpoint=False) + 0.1
    found: list[np.ndarray] = []
    for seed in itertools.product(grid, repeat=len(pas)):
        x = q.copy()
        x[pas] = seed
        x = _damped_newton(mech, x, pas, tol)
        if x is None:
            continue
        if branch_sides(mech, x) == mech.branches:
            x[pas] = wrap(x[pas])
            found.append(x)
    if not found:
        raise ValueError(f"theta_a={theta_a}: no assembly on the branches {mech.branches}")
    for x in found[1:]:
        # Distinct assemblies on one branch would make the branch meaningless here.
        if np.max(np.abs(wrap(x[pas] - found[0][pas]))) > 1e-9:
            raise ValueError(f"theta_a={theta_a}: several assemblies on {mech.branches}")
    return found[0]


def passive_rates(mech: Mechanism, q: np.ndarray, dtheta_a: np.ndarray) -> np.ndarray:
    """All joint rates (rad/s), shape (n,), from the actuated ones, shape (n_a,).

    The passive rates solve the constraint velocity equation ``Phi_q q_dot = 0`` (with this
    module's own analytic Jacobian ``Phi_q``).
    """
    act, pas = list(mech.actuated), list(mech.passive)
    qd = np.zeros(mech.n)
    qd[act] = dtheta_a
    if pas:
        J = closure_jacobian(mech, q)
        qd[pas] = np.linalg.solve(J[:, pas], -J[:, act] @ qd[act])
    return qd


def two_link_ik(
    base: np.ndarray, l1: float, l2: float, target: np.ndarray, elbow: int
) -> tuple[float, float]:
    """Absolute angles (rad) of a two-bar chain from ``base`` whose tip reaches ``target``.

    Parameters
    ----------
    base, target : numpy.ndarray, shape (2,)
        The chain's first joint and the wanted tip (m).
    l1, l2 : float
        The bars' lengths (m).
    elbow : {+1, -1}
        +1: the elbow left of the line base -> target; -1: right of it.

    Returns
    -------
    tuple of float
        (first bar's angle, second bar's angle), both absolute.
    """
    d = target - base
    r = float(np.hypot(*d))
    cos_a = (l1**2 + r**2 - l2**2) / (2 * l1 * r)
    if not -1 < cos_a < 1:
        raise ValueError(f"target {target} out of reach of the chain at {base}")
    a1 = np.arctan2(d[1], d[0]) + elbow * np.arccos(cos_a)
    elbow_point = base + l1 * _unit(a1)
    e = target - elbow_point
    return float(a1), float(np.arctan2(e[1], e[0]))


# --------------------------------------------------------------------------- serial: RNEA
def rnea(
    chain: SerialChain,
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    gravity: np.ndarray,
) -> np.ndarray:
    """Inverse dynamics of a planar serial chain with relative angles, recursive Newton–Euler.

    Forward pass: absolute angular rates and accelerations, then the acceleration of each
    proximal joint and centre of mass; backward pass: the force and moment each bar receives
    from its predecessor at its proximal joint. A revolute joint transmits no moment but the
    actuator's, so the moment at joint k is the torque ``tau_k``, which (acting on bar k and,
    opposite, on bar k - 1) is the generalized force of the relative angle ``q_k``.

    Parameters
    ----------
    chain : SerialChain
        With ``relative`` true.
    q, qd, qdd : numpy.ndarray, shape (k,)
        Relative joint angles (rad), rates (rad/s) and accelerations (rad/s²).
    gravity : numpy.ndarray, shape (2,)
        Acceleration of gravity (m/s²); zeros to leave it out.

    Returns
    -------
    numpy.ndarray, shape (k,)
        Joint torques (N m).

    Raises
    ------
    ValueError
        The chain's angles are absolute.
    """
    if not chain.relative:
        raise ValueError(f"chain {chain.name!r}: rnea needs relative angles")
    alpha, omega, domega = np.cumsum(q), np.cumsum(qd), np.cumsum(qdd)
    # Gravity as an upward acceleration of the base: then m a_c is the net force of the
    # joints alone, and the weights need no separate term (equivalence principle).
    a_joint = -np.asarray(gravity, dtype=float)
    a_com = []
    for b, al, w, dw in zip(chain.bars, alpha, omega, domega, strict=True):
        # Point at distance s along a rotating bar: a = a_joint + s (dw n - w^2 u).
        tangential = dw * _normal(al) - w**2 * _unit(al)
        a_com.append(a_joint + b.com * tangential)
        a_joint = a_joint + b.length * tangential
    tau = np.zeros(len(chain.bars))
    f_next, tau_next = np.zeros(2), 0.0  # what bar k + 1 receives from bar k (none at the tip)
    for k in reversed(range(len(chain.bars))):
        b, u = chain.bars[k], _unit(alpha[k])
        f = b.mass * a_com[k] + f_next  # Newton: f_k - f_{k+1} = m a_c
        # Euler about the centre of mass: tau_k - tau_{k+1} + (p_k - c) x f_k
        #   - (p_{k+1} - c) x f_{k+1} = I dw_k, with p_k - c = -r u, p_{k+1} - c = (l - r) u.
        tau[k] = (
            b.inertia * domega[k]
            + tau_next
            - _cross(-b.com * u, f)
            + _cross((b.length - b.com) * u, f_next)
        )
        f_next, tau_next = f, tau[k]
    return tau


def rnea_mass_matrix(chain: SerialChain, q: np.ndarray) -> np.ndarray:
    """Mass matrix (kg m²), shape (k, k): column j is RNEA at unit acceleration j, zero
    rates and no gravity (inverse dynamics is linear in the accelerations)."""
    k = len(chain.bars)
    zero = np.zeros(k)
    return np.column_stack([rnea(chain, q, zero, e, np.zeros(2)) for e in np.eye(k)])


def rnea_coriolis(chain: SerialChain, q: np.ndarray, qd: np.ndarray) -> np.ndarray:
    """Coriolis and centrifugal torques ``C(q, qd) qd`` (N m), shape (k,): RNEA at zero
    acceleration without gravity."""
    return rnea(chain, q, qd, np.zeros(len(chain.bars)), np.zeros(2))


def rnea_gravity(chain: SerialChain, q: np.ndarray, gravity: np.ndarray) -> np.ndarray:
    """Gravity torques ``G(q)`` (N m), shape (k,): RNEA at rest."""
    zero = np.zeros(len(chain.bars))
    return rnea(chain, q, zero, zero, gravity)


# --------------------------------------------------------------------------- maximal coordinates
def _joints(mech: Mechanism) -> list[tuple[tuple[int, float], tuple[int, float] | np.ndarray]]:
    """Every revolute joint as ((body, s), other): a point at distance s from body's centre of
    mass along its axis, pinned to ``other``, another (body, s) or a ground point (m)."""
    bodies = {b.name: i for i, b in enumerate(mech.bars)}
    joints: list = []
    for c in mech.chains:
        first = c.bars[0]
        joints.append(((bodies[first.name], -first.com), c.base))  # the base pin
        for prev, nxt in itertools.pairwise(c.bars):
            joints.append(
                ((bodies[prev.name], prev.length - prev.com), (bodies[nxt.name], -nxt.com))
            )
    for a, b in mech.closures:
        ends = []
        for name in (a, b):
            ci, k = _locate(mech, name)
            bar = mech.chains[ci].bars[k]
            ends.append((bodies[bar.name], bar.length - bar.com))  # the bar's distal end
        joints.append(tuple(ends))
    return joints


def body_states(mech: Mechanism, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Maximal coordinates of every bar and their rates, from joint coordinates and rates.

    Parameters
    ----------
    q, qd : numpy.ndarray, shape (n,)
        All joint coordinates (rad) and rates (rad/s), passive ones included.

    Returns
    -------
    x, v : numpy.ndarray, shape (3 n,)
        Per bar ``(x_c, y_c, phi)`` (m, m, rad) and ``(vx_c, vy_c, omega)`` (m/s, m/s, rad/s).
    """
    x, v = np.zeros(3 * mech.n), np.zeros(3 * mech.n)
    i = 0
    for c, s in zip(mech.chains, _slices(mech), strict=True):
        T = _to_absolute(c)
        alpha, omega = T @ q[s], T @ qd[s]
        p, dp = c.base.astype(float), np.zeros(2)
        for b, al, w in zip(c.bars, alpha, omega, strict=True):
            x[3 * i : 3 * i + 3] = [*(p + b.com * _unit(al)), al]
            v[3 * i : 3 * i + 3] = [*(dp + b.com * w * _normal(al)), w]
            p, dp = p + b.length * _unit(al), dp + b.length * w * _normal(al)
            i += 1
    return x, v


def constraint_system(
    mech: Mechanism, x: np.ndarray, v: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The joint constraints in maximal coordinates, their Jacobian and acceleration bias.

    For a point ``p = c + s u(phi)`` on a bar: ``p_ddot = c_ddot + s phi_ddot n - s omega² u``;
    a joint makes two points (or a point and a ground point) coincide.

    Parameters
    ----------
    x, v : numpy.ndarray, shape (3 n,)
        Body coordinates and rates (see :func:`body_states`).

    Returns
    -------
    residual : numpy.ndarray, shape (m,)
        Joint separations (m), zero on the mechanism; m = 2 x number of joints.
    A : numpy.ndarray, shape (m, 3 n)
        Constraint Jacobian.
    gamma : numpy.ndarray, shape (m,)
        Right side of ``A a = gamma`` (m/s²), the velocity-product terms.
    """
    joints = _joints(mech)
    residual = np.zeros(2 * len(joints))
    A = np.zeros((2 * len(joints), 3 * mech.n))
    gamma = np.zeros(2 * len(joints))
    for j, (end, other) in enumerate(joints):
        rows = slice(2 * j, 2 * j + 2)
        for (body, s), sign in [(end, 1.0)] + ([(other, -1.0)] if isinstance(other, tuple) else []):
            phi, w = x[3 * body + 2], v[3 * body + 2]
            residual[rows] += sign * (x[3 * body : 3 * body + 2] + s * _unit(phi))
            A[rows, 3 * body : 3 * body + 2] += sign * np.eye(2)
            A[rows, 3 * body + 2] += sign * s * _normal(phi)
            gamma[rows] += sign * s * w**2 * _unit(phi)
        if not isinstance(other, tuple):
            residual[rows] -= other
    return residual, A, gamma


def constrained_accelerations(
    mech: Mechanism, q: np.ndarray, qd: np.ndarray, tau: np.ndarray
) -> np.ndarray:
    """Joint accelerations (rad/s²), shape (n,), of the maximal-coordinate model.

    Each bar is a free body ``(x, y, phi)`` with mass matrix ``diag(m, m, I)`` and its weight;
    the joints are constraints with multipliers (their reaction forces), and the KKT system
    ``[[M, A^T], [A, 0]] [a; -lambda] = [F; gamma]`` gives the body accelerations ``a``.
    A torque on an actuated absolute angle acts on its bar (against ground); on a relative
    angle, on its bar and, opposite, on the previous bar (or ground for the first).

    Parameters
    ----------
    q, qd : numpy.ndarray, shape (n,)
        All joint coordinates (rad) and rates (rad/s), consistent with the closures
        (see :func:`solve_passive`, :func:`passive_rates`).
    tau : numpy.ndarray, shape (n_a,)
        Actuator torques (N m), in the order of the actuated coordinates.

    Returns
    -------
    numpy.ndarray, shape (n,)
        ``q_ddot``; its actuated entries are the reduced dynamics' ``theta_a_ddot``.

    Raises
    ------
    ValueError
        ``q``, ``qd`` violate the joints (the body states would be inconsistent).
    """
    x, v = body_states(mech, q, qd)
    residual, A, gamma = constraint_system(mech, x, v)
    # The closures hold only if q is assembled; the joints along chains hold by construction.
    if np.max(np.abs(residual), initial=0.0) > 1e-12 or np.max(np.abs(A @ v), initial=0.0) > 1e-10:
        raise ValueError("q, qd do not satisfy the joints")
    bars = mech.bars
    Mb = np.diag([val for b in bars for val in (b.mass, b.mass, b.inertia)])
    F = np.zeros(3 * mech.n)
    for i, b in enumerate(bars):
        F[3 * i : 3 * i + 2] = b.mass * mech.gravity
    previous = {}
    for c in mech.chains:
        names = [b.name for b in c.bars]
        for k, name in enumerate(names):
            previous[name] = names[k - 1] if (c.relative and k > 0) else None
    index = {b.name: i for i, b in enumerate(bars)}
    for t, i in zip(tau, mech.actuated, strict=True):
        F[3 * i + 2] += t
        if previous[bars[i].name] is not None:
            F[3 * index[previous[bars[i].name]] + 2] -= t
    m = A.shape[0]
    K = np.block([[Mb, A.T], [A, np.zeros((m, m))]])
    a = np.linalg.solve(K, np.concatenate([F, gamma]))[: 3 * mech.n]
    alpha_dd = a[2::3]
    # Back from absolute angular accelerations to the chains' coordinates.
    return np.concatenate(
        [
            np.linalg.solve(_to_absolute(c), alpha_dd[s])
            for c, s in zip(mech.chains, _slices(mech), strict=True)
        ]
    )


# --------------------------------------------------------------------------- comparison
def relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    """``||a - b|| / max(||a||, ||b||)`` (Frobenius norms); 0 when both are zero.

    Symmetric, and 1 when one side is zero and the other is not, so a vanishing result
    cannot pass for agreement.
    """
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    scale = max(np.linalg.norm(a), np.linalg.norm(b))
    return 0.0 if scale == 0 else float(np.linalg.norm(a - b) / scale)
