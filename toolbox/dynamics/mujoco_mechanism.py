"""Any described planar mechanism built in MuJoCo, as an independent check of its derivation.

:func:`mechanism_mjcf` turns a :class:`~fivebar_smc.derivation.description.MechanismDescription`
into MJCF: one body tree per chain, rooted at the chain's base, one hinge about z per
link, the link's mass and inertia at its centre of mass, massless non-colliding
geoms, the description's gravity, and one ``connect`` equality constraint per
closure between sites at the two closing points. :class:`MujocoMechanism` then
addresses that model in *our* coordinates, as
:class:`~fivebar_smc.toolbox.dynamics.mujoco_model.MujocoFiveBar` does for the
hand-written five-bar.

Coordinates
-----------
A MuJoCo hinge measures its angle from the parent body, i.e. *relative*. For a
chain with ``angles = "relative"`` our coordinate is the hinge angle. For an
*absolute* chain our ``theta_k`` (from +x) is the sum of the chain's hinge angles
up to link ``k``. Chain by chain, in the order of ``linkage.q``::

    q_ours = T q_mj,   q_mj = T^-1 q_ours,   dq_ours = T dq_mj,   ddq_ours = T ddq_mj

with ``T`` block diagonal (identity blocks for relative chains, lower-triangular
blocks of ones for absolute ones). A generalized force ``tau`` in our coordinates
does the same power as ``qfrc = T^T tau`` in MuJoCo's (``tau . dq_ours = (T^T tau) . dq_mj``).

Accelerations
-------------
* :meth:`MujocoMechanism.soft_acceleration`: plain ``mj_forward``; MuJoCo's equality
  constraints are soft, so this only approximates a rigid loop.
* :meth:`MujocoMechanism.exact_acceleration`: the rigid constrained solve from MuJoCo's
  own mass matrix, smooth forces, closure Jacobian and ``J_dot v``::

      [ M   J^T ] [qacc]   [qfrc_smooth]
      [ J   0   ] [ lam] = [ -J_dot v  ]

  Without closures there is nothing to make rigid: it is plain ``mj_forward``.

Layouts
-------
What a model needs of its description is data (:class:`MujocoLayout`: the MJCF, the hinges
in our order, ``T``, the actuated and passive indices, the closing sites), made from the
parsed description (sympy) and cached by its text and values
(:func:`described_mujoco`), so a run on a described mechanism's MuJoCo model parses
nothing once it has run before.

MuJoCo is optional: it is imported inside the functions that need it.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..storage.cache import cached_build, hash_key
from .mechanism import RECORD_SOURCES, Mechanism
from .model import derivation_versions
from .mujoco_model import SOLIMP, SOLREF, closure_jacobian, full_mass_matrix, instability_counters

if TYPE_CHECKING:  # the parsed description's types (sympy): used only where a layout is made
    import sympy as sp

    from fivebar_smc.derivation.description import MechanismDescription
    from fivebar_smc.derivation.linkage import Chain, PlanarLinkage

#: The layout of a cached :class:`MujocoLayout`: part of its key.
LAYOUT_FORMAT = 1
#: What a layout is made from: the parser and this module.
LAYOUT_SOURCES: tuple[Path, ...] = (*RECORD_SOURCES, Path(__file__).resolve())


def _values(
    description: MechanismDescription, values: Mapping[str, float] | None
) -> dict[str, float]:
    """The description's defaults overridden by ``values``; an unknown name is an error, not
    silently ignored (a typo would otherwise leave the default in force)."""
    given = dict(values or {})
    unknown = sorted(set(given) - set(description.defaults))
    if unknown:
        raise ValueError(f"values name unknown parameters {unknown}; parameters: "
                         f"{', '.join(description.defaults)}")  # fmt: skip
    return {**description.defaults, **{k: float(v) for k, v in given.items()}}


def _evaluator(linkage: PlanarLinkage, values: Mapping[str, float]):
    """A function turning a sympy expression of the parameters into a float, at ``values``."""
    from fivebar_smc.derivation.expressions import as_expression

    subs = {s: values[s.name] for s in linkage.parameters}

    def number(expr: sp.Expr, what: str) -> float:
        x = as_expression(expr).subs(subs)
        try:
            out = float(x)
        except TypeError:
            raise ValueError(f"{what} = {expr}: does not evaluate to a number ({x})") from None
        if not math.isfinite(out):
            raise ValueError(f"{what} = {expr}: evaluates to {out}, not a finite number")
        return out

    return number


def _end_link(linkage: PlanarLinkage, point: str) -> str:
    """The link whose distal end is ``point`` (a chain's tip is its last link's end)."""
    for chain in linkage.chains:
        if chain.name == point:
            return chain.links[-1].name
        if any(lk.name == point for lk in chain.links):
            return point
    raise ValueError(f"no chain or link named {point!r}")


def _site(link: str) -> str:
    # One site per link end, however many closures (or point names) refer to it.
    return f"end{link}"


def coordinate_transform(linkage: PlanarLinkage) -> np.ndarray:
    """The matrix ``T`` with ``q_ours = T q_mj`` (see the module docstring).

    Parameters
    ----------
    linkage : PlanarLinkage
        The mechanism; need not be derived.

    Returns
    -------
    numpy.ndarray, shape (n, n)
        Rows and columns in the order of ``linkage.q`` (MuJoCo's hinges likewise, one per
        link); identity blocks for relative chains, lower-triangular ones for absolute.
    """
    n = len(linkage.q)
    T = np.zeros((n, n))
    start = 0
    for chain in linkage.chains:
        k = len(chain.links)
        block = np.tril(np.ones((k, k))) if chain.angles == "absolute" else np.eye(k)
        T[start : start + k, start : start + k] = block
        start += k
    return T


def _chain_xml(chain: Chain, number, sites: dict[str, list[str]]) -> str:
    """The nested bodies of one chain, innermost last; ``sites`` maps a link to its end sites."""

    def body(k: int) -> str:
        lk = chain.links[k]
        where = f"chain {chain.name!r} link {lk.name!r}"
        length = number(lk.length, f"{where} length")
        com = number(lk.com, f"{where} com")
        mass = number(lk.mass, f"{where} mass")
        iz = number(lk.inertia, f"{where} inertia")
        if k == 0:
            x = number(chain.base[0], f"chain {chain.name!r} base x")
            y = number(chain.base[1], f"chain {chain.name!r} base y")
        else:
            # A child body sits at the parent link's distal end, along the parent's x axis:
            # the hinge angle is then the angle relative to the parent link.
            x, y = number(chain.links[k - 1].length, "length"), 0.0
        # Only Izz matters in the plane; Ixx = Iyy = Iz/2 satisfies the triangle inequality,
        # as in the hand-written five-bar, so both models carry identical inertias.
        inner = "".join(f'<site name="{s}" pos="{length!r} 0 0"/>' for s in sites.get(lk.name, []))
        if k + 1 < len(chain.links):
            inner += body(k + 1)
        return (
            f'<body name="link{lk.name}" pos="{x!r} {y!r} 0">'
            f'<joint name="theta{lk.name}" type="hinge" axis="0 0 1"/>'
            f'<inertial pos="{com!r} 0 0" mass="{mass!r}" '
            f'diaginertia="{iz / 2!r} {iz / 2!r} {iz!r}"/>'
            # Massless and non-colliding: the geom is for viewing only; the inertial above is
            # the whole of the body's mass, and no contact force can enter the comparison.
            f'<geom type="capsule" fromto="0 0 0 {length!r} 0 0" size="0.005" contype="0" '
            f'conaffinity="0" mass="0"/>{inner}</body>'
        )

    return body(0)


def mechanism_mjcf(
    description: MechanismDescription,
    values: Mapping[str, float] | None = None,
    timestep: float = 0.001,
) -> str:
    """MJCF text of a described mechanism.

    Parameters
    ----------
    description : MechanismDescription
        The mechanism (its linkage need not be derived).
    values : dict of str -> float, optional
        Parameter values (SI units) overriding ``description.defaults``; default: the defaults.
    timestep : float
        MuJoCo's time step (s).

    Returns
    -------
    str
        The MJCF: a body tree per chain, a hinge about z per link (named ``theta<link>``,
        bodies ``link<link>``), a site ``end<link>`` at each closing point, a ``connect``
        equality per closure with :data:`~.mujoco_model.SOLIMP` / :data:`~.mujoco_model.SOLREF`,
        gravity ``(gx, gy, 0)`` m/s² from the description.

    Raises
    ------
    ValueError
        ``values`` names an unknown parameter, or a length, mass ... does not evaluate to a
        finite number.
    """
    linkage = description.linkage
    number = _evaluator(linkage, _values(description, values))
    sites: dict[str, list[str]] = {}
    connects = []
    for a, b in linkage.closures:
        ends = [_end_link(linkage, p) for p in (a, b)]
        for link in ends:
            if _site(link) not in sites.setdefault(link, []):
                sites[link].append(_site(link))
        connects.append(
            f'<connect site1="{_site(ends[0])}" site2="{_site(ends[1])}" solref="{SOLREF}" '
            f'solimp="{SOLIMP}"/>'
        )
    gx = number(linkage.gravity[0], "gravity x")
    gy = number(linkage.gravity[1], "gravity y")
    bodies = "".join(_chain_xml(c, number, sites) for c in linkage.chains)
    equality = f"<equality>{''.join(connects)}</equality>" if connects else ""
    return (
        f'<mujoco model="{description.name}">'
        # The same solver settings as the hand-written five-bar (mujoco_model.py), so that the
        # generated five-bar reproduces it to rounding.
        f'<option gravity="{gx!r} {gy!r} 0" timestep="{float(timestep)!r}" integrator="RK4" '
        'solver="Newton" tolerance="1e-15" iterations="200"/>'
        f"<worldbody>{bodies}</worldbody>{equality}</mujoco>"
    )


@dataclass(frozen=True)
class MujocoLayout:
    """What a described mechanism's MuJoCo model is made from, as data (JSON).

    Attributes
    ----------
    xml : str
        The MJCF (:func:`mechanism_mjcf`).
    hinges : tuple of str
        The links, in the order of our coordinates (``linkage.q``); link ``k``'s hinge is
        ``theta<k>``.
    T : tuple of tuple of float, shape (n, n)
        ``q_ours = T q_mj`` (:func:`coordinate_transform`).
    active, passive : tuple of int
        Indices of the actuated and passive coordinates among ``hinges``.
    closure_sites : tuple of (str, str)
        The two sites of each closure.
    values : dict of str -> float
        The parameter values the MJCF holds (SI units).
    """

    xml: str
    hinges: tuple[str, ...]
    T: tuple[tuple[float, ...], ...]
    active: tuple[int, ...]
    passive: tuple[int, ...]
    closure_sites: tuple[tuple[str, str], ...]
    values: dict

    def to_json(self) -> dict:
        """JSON-ready (:meth:`from_json` reads it back equal)."""
        return {"format": LAYOUT_FORMAT, "xml": self.xml, "hinges": list(self.hinges),
                "T": [list(r) for r in self.T], "active": list(self.active),
                "passive": list(self.passive),
                "closure_sites": [list(p) for p in self.closure_sites],
                "values": dict(self.values)}  # fmt: skip

    @classmethod
    def from_json(cls, data: dict) -> MujocoLayout:
        """The layout :meth:`to_json` wrote."""
        return cls(data["xml"], tuple(data["hinges"]), tuple(tuple(r) for r in data["T"]),
                   tuple(data["active"]), tuple(data["passive"]),
                   tuple((a, b) for a, b in data["closure_sites"]),
                   {k: float(v) for k, v in data["values"].items()})  # fmt: skip


def mujoco_layout(
    description: MechanismDescription,
    values: Mapping[str, float] | None = None,
    timestep: float = 0.001,
) -> MujocoLayout:
    """The layout of ``description``'s MuJoCo model at ``values`` (see :func:`mechanism_mjcf`,
    which raises what this raises)."""
    linkage = description.linkage
    in_force = _values(description, values)
    ends = [(_end_link(linkage, a), _end_link(linkage, b)) for a, b in linkage.closures]
    return MujocoLayout(
        xml=mechanism_mjcf(description, in_force, timestep),
        hinges=tuple(lk.name for c in linkage.chains for lk in c.links),
        T=tuple(tuple(float(x) for x in row) for row in coordinate_transform(linkage)),
        active=tuple(int(i) for i in linkage.active_index),
        passive=tuple(int(i) for i in linkage.passive_index),
        closure_sites=tuple((_site(a), _site(b)) for a, b in ends),
        values=in_force,
    )


def described_mujoco(
    mechanism: Mechanism, values: Mapping[str, float] | None = None, timestep: float = 0.001
) -> MujocoMechanism:
    """``mechanism``'s MuJoCo model at ``values``: its layout read from the cache, or made from
    the parsed description (sympy) and stored there first (keyed by the description's text,
    the values, the step, the parser's and this module's sources and the library versions).

    Raises
    ------
    ValueError
        ``values`` names an unknown parameter, or a length, mass ... does not evaluate to a
        finite number (nothing is stored).
    """
    given = {k: float(v) for k, v in sorted((values or {}).items())}
    key = hash_key({"what": "mujoco layout", "text": mechanism.text, "values": given,
                    "timestep": float(timestep), "format": LAYOUT_FORMAT,
                    **derivation_versions()}, LAYOUT_SOURCES)  # fmt: skip

    def build(folder: Path) -> None:
        layout = mujoco_layout(mechanism.description, given, timestep)
        (folder / "layout.json").write_text(json.dumps(layout.to_json()))

    entry, _ = cached_build("mujoco-layout", key, build)
    return MujocoMechanism.from_layout(
        MujocoLayout.from_json(json.loads((entry / "layout.json").read_text()))
    )


class MujocoMechanism:
    """A described mechanism in MuJoCo, addressed in our coordinates.

    Parameters
    ----------
    description : MechanismDescription
        The mechanism.
    values : dict of str -> float, optional
        Parameter values (SI units) overriding ``description.defaults``.
    timestep : float
        MuJoCo's time step (s).

    Attributes
    ----------
    model, data : mujoco.MjModel, mujoco.MjData
        The MuJoCo model and its state.
    description : MechanismDescription or None
        The mechanism (None for a model made :meth:`from_layout`).
    linkage : PlanarLinkage or None
        ``description.linkage``; ``q`` gives our coordinates' order (None likewise).
    layout : MujocoLayout
        What the model was made from.
    values : dict of str -> float
        The parameter values in force.
    T : numpy.ndarray, shape (n, n)
        ``q_ours = T q_mj`` (:func:`coordinate_transform`), n = ``len(linkage.q)``.
    active, passive : numpy.ndarray of int
        Indices of the actuated and passive coordinates in ``linkage.q``.

    Notes
    -----
    ``tau`` is always the generalized force on the actuated coordinates *in our
    coordinates* (N m for angles), i.e. what enters ``M_a th_a'' + C_a th_a' + G_a = tau``.
    """

    def __init__(
        self,
        description: MechanismDescription,
        values: Mapping[str, float] | None = None,
        timestep: float = 0.001,
    ) -> None:
        self.description = description
        self.linkage = description.linkage
        self._load(mujoco_layout(description, values, timestep))

    @classmethod
    def from_layout(cls, layout: MujocoLayout) -> MujocoMechanism:
        """The model of ``layout`` (no description parsed: ``description`` and ``linkage``
        are None)."""
        mechanism = cls.__new__(cls)
        mechanism.description = mechanism.linkage = None
        mechanism._load(layout)
        return mechanism

    def _load(self, layout: MujocoLayout) -> None:
        import mujoco

        self._mj = mujoco
        self.layout = layout
        self.values = dict(layout.values)
        self.model = mujoco.MjModel.from_xml_string(layout.xml)
        self.data = mujoco.MjData(self.model)
        self._counters = instability_counters(self.data)
        # Our order is chain by chain; MuJoCo's is its own body order. Address every hinge by
        # name rather than rely on the two coinciding.
        joints = [self.model.joint(f"theta{n}") for n in layout.hinges]
        self._qadr = np.array([int(j.qposadr[0]) for j in joints])
        self._dof = np.array([int(j.dofadr[0]) for j in joints])
        self.n = len(layout.hinges)
        self.T = np.array(layout.T, dtype=float)
        self._T_inv = np.linalg.inv(self.T)  # exact: differences of integers
        self.active = np.array(layout.active, dtype=int)
        self.passive = np.array(layout.passive, dtype=int)
        self._closures = [tuple(self.model.site(s).id for s in pair)
                          for pair in layout.closure_sites]  # fmt: skip

    # ------------------------------------------------------------------ state
    def set_state(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Set the state from our coordinates.

        Parameters
        ----------
        q : array_like, shape (n,)
            All coordinates of ``linkage.q`` (rad), absolute or relative as each chain says;
            with closures they should satisfy the loop closure.
        dq : array_like, shape (n,)
            Their rates (rad/s); with closures, ``Phi_q dq = 0``.
        """
        q, dq = self._vector(q, "q"), self._vector(dq, "dq")
        self.data.qpos[self._qadr] = self._T_inv @ q
        self.data.qvel[self._dof] = self._T_inv @ dq

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """The current ``(q, dq)`` in our coordinates (rad, rad/s), shape (n,) each."""
        return self.T @ self.data.qpos[self._qadr], self.T @ self.data.qvel[self._dof]

    def set_active_state(self, theta: np.ndarray, dtheta: np.ndarray, passive: np.ndarray) -> None:
        """Set the state from the actuated angles and rates and the passive angles.

        The passive rates come from MuJoCo's own closure Jacobian (``J dq = 0``), so nothing
        of our velocity map ``W`` enters the check.

        Parameters
        ----------
        theta, dtheta : array_like, shape (n_a,)
            Actuated coordinates (rad) and rates (rad/s), in the order of ``linkage.actuated``.
        passive : array_like, shape (n - n_a,)
            Passive coordinates (rad), in the order of ``linkage.passive_index``, closing the
            loops; empty for a serial mechanism.
        """
        theta = np.asarray(theta, float).ravel()
        dtheta = np.asarray(dtheta, float).ravel()
        passive = np.asarray(passive, float).ravel()
        for name, v, size in (("theta", theta, len(self.active)), ("dtheta", dtheta, len(self.active)),
                              ("passive", passive, len(self.passive))):  # fmt: skip
            if v.shape != (size,):
                raise ValueError(f"{name}: shape {v.shape}, needs ({size},)")
        q = np.zeros(self.n)
        q[self.active], q[self.passive] = theta, passive
        dq = np.zeros(self.n)
        dq[self.active] = dtheta
        if len(self.passive):
            self.set_state(q, dq)
            mj, m, d = self._mj, self.model, self.data
            mj.mj_kinematics(m, d)
            mj.mj_comPos(m, d)
            # J_mj dq_mj = 0 with dq_mj = T^-1 dq_ours: the Jacobian in our rates is J_mj T^-1.
            J = self._closure_jacobian()[0][:, self._dof] @ self._T_inv
            dq[self.passive] = np.linalg.solve(J[:, self.passive], -J[:, self.active] @ dtheta)
        self.set_state(q, dq)

    def _vector(self, v: np.ndarray, name: str) -> np.ndarray:
        v = np.asarray(v, float).ravel()
        if v.shape != (self.n,):
            raise ValueError(f"{name}: shape {v.shape}, needs ({self.n},)")
        return v

    def _closure_jacobian(self, with_dot: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
        """Closure Jacobian in MuJoCo's dofs, shape (2 n_closures, nv), and its time derivative
        (:func:`~fivebar_smc.toolbox.dynamics.mujoco_model.closure_jacobian`)."""
        return closure_jacobian(self.model, self.data, self._closures, with_dot)

    # ------------------------------------------------------------------ dynamics
    def _apply(self, tau: np.ndarray) -> None:
        tau = np.asarray(tau, float).ravel()
        if tau.shape != (len(self.active),):
            raise ValueError(f"tau: shape {tau.shape}, needs ({len(self.active)},)")
        full = np.zeros(self.n)
        full[self.active] = tau
        # Same power in both coordinates: tau . dq_ours = (T^T tau) . dq_mj.
        self.data.qfrc_applied[:] = 0.0
        self.data.qfrc_applied[self._dof] = self.T.T @ full

    def accelerations_of_all(self, tau: np.ndarray, exact: bool = True) -> np.ndarray:
        """Accelerations of all coordinates, in ours.

        Parameters
        ----------
        tau : array_like, shape (n_a,)
            Generalized forces on the actuated coordinates (N m).
        exact : bool
            True: the rigid constrained solve (module docstring); False: plain ``mj_forward``
            with MuJoCo's soft constraints.

        Returns
        -------
        numpy.ndarray, shape (n,)
            ``ddq`` in the order of ``linkage.q`` (rad/s²).

        Raises
        ------
        numpy.linalg.LinAlgError
            ``exact`` at a configuration where the closure Jacobian loses rank (the KKT
            matrix is singular).
        """
        mj, m, d = self._mj, self.model, self.data
        self._apply(tau)
        mj.mj_forward(m, d)
        if not exact or not self._closures:
            qacc = d.qacc.copy()
        else:
            nv = m.nv
            M = full_mass_matrix(m, d)
            J, J_dot = self._closure_jacobian(with_dot=True)
            nc = J.shape[0]
            kkt = np.block([[M, J.T], [J, np.zeros((nc, nc))]])
            # qfrc_smooth = applied + passive + actuator - bias: every force but the constraints'.
            rhs = np.concatenate([d.qfrc_smooth, -J_dot @ d.qvel])
            qacc = np.linalg.solve(kkt, rhs)[:nv]
        return self.T @ qacc[self._dof]

    def soft_acceleration(self, tau: np.ndarray) -> np.ndarray:
        """Actuated accelerations from ``mj_forward`` (soft constraints), rad/s², shape (n_a,).

        ``tau``: generalized forces on the actuated coordinates (N m), shape (n_a,).
        """
        return self.accelerations_of_all(tau, exact=False)[self.active]

    def exact_acceleration(self, tau: np.ndarray) -> np.ndarray:
        """Actuated accelerations of the rigid constrained solve, rad/s², shape (n_a,).

        ``tau``: generalized forces on the actuated coordinates (N m), shape (n_a,). Without
        closures this is plain ``mj_forward``.
        """
        return self.accelerations_of_all(tau, exact=True)[self.active]

    def soft_constraint_terms(self, tau: np.ndarray) -> dict[str, np.ndarray | float]:
        """What MuJoCo's soft closures are predicted to change, from its own terms at the state.

        MuJoCo's constraint solver finds the force ``f = -(A + R)^-1 (J qacc_0 - aref)`` with
        ``A = J M^-1 J^T``, ``qacc_0 = M^-1 qfrc_smooth`` and the regularisation ``R =
        (1 - d)/d diag(A)`` of the impedance ``d`` (``solimp``; ``efc_R``), where the rigid
        solve takes ``f = -A^-1 (J qacc_0 + J_dot v)``. On a state that closes the loops
        (``J v = 0``, no position residual) ``aref = -J_dot v``, so the soft accelerations
        differ from the rigid ones by ``M^-1 J^T (A^-1 - (A + R)^-1) (J qacc_0 + J_dot v)``.

        Parameters
        ----------
        tau : array_like, shape (n_a,)
            Generalized forces on the actuated coordinates (N m).

        Returns
        -------
        dict
            ``deviation``: that difference on the actuated coordinates, in ours (rad/s²),
            shape (n_a,), zero without closures; ``kkt_condition``: the 2-norm condition
            number of the rigid solve's matrix (of ``M`` without closures);
            ``unconstrained``: ``qacc_0`` in our coordinates (rad/s²), shape (n,), the scale
            of the terms the constraint forces cancel.

        Raises
        ------
        ValueError
            MuJoCo holds other constraint rows than the closures' (3 per ``connect``).
        """
        mj, m, d = self._mj, self.model, self.data
        self._apply(tau)
        mj.mj_forward(m, d)
        M = full_mass_matrix(m, d)
        qacc0 = np.linalg.solve(M, d.qfrc_smooth)
        unconstrained = self.T @ qacc0[self._dof]
        if not self._closures:
            return {"deviation": np.zeros(len(self.active)), "kkt_condition": float(np.linalg.cond(M)),
                    "unconstrained": unconstrained}  # fmt: skip
        if d.nefc != 3 * len(self._closures):
            raise ValueError(f"{d.nefc} constraint rows, expected 3 per closure (no contacts, "
                             "no limits in a generated model)")  # fmt: skip
        J, J_dot = self._closure_jacobian(with_dot=True)
        # A connect's rows are x, y, z in order; the z row is empty in the plane.
        R = np.diag([d.efc_R[i] for i in range(d.nefc) if i % 3 != 2])
        A = J @ np.linalg.solve(M, J.T)
        b = J @ qacc0 + J_dot @ d.qvel
        df = np.linalg.solve(A, b) - np.linalg.solve(A + R, b)
        dq = np.linalg.solve(M, J.T @ df)
        nc = J.shape[0]
        kkt = np.block([[M, J.T], [J, np.zeros((nc, nc))]])
        return {"deviation": (self.T @ dq[self._dof])[self.active],
                "kkt_condition": float(np.linalg.cond(kkt)), "unconstrained": unconstrained}  # fmt: skip

    def step(self, tau: np.ndarray | None = None) -> None:
        """One ``mj_step`` with ``tau`` (N m, shape (n_a,)) or, if None, the torques last applied."""
        if tau is not None:
            self._apply(tau)
        self._mj.mj_step(self.model, self.data)

    def unstable(self) -> bool:
        """Whether MuJoCo has flagged a bad position, velocity or acceleration (it then resets)."""
        return any(c.number > 0 for c in self._counters)
