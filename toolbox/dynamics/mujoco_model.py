"""The five-bar built in MuJoCo, as an independent check of our derivation.

Two hinged chains in the horizontal plane (gravity off), the loop closed by a
``connect`` equality constraint between the tips of the distal links. MuJoCo
measures the distal joint angle relative to the proximal link, so
``qpos = (theta11, theta12 - theta11, theta21, theta22 - theta21)``.

Two accelerations are offered:

* :meth:`MujocoFiveBar.soft_acceleration`: plain ``mj_forward``. MuJoCo's
  equality constraints are soft (a regularised, spring-damper-like solve), so
  this only approximates the rigid loop.
* :meth:`MujocoFiveBar.exact_acceleration`: the rigid constrained solve built
  from MuJoCo's own mass matrix, bias forces, constraint Jacobian and J_dot v::

      [ M   J^T ] [qacc]   [tau - bias ]
      [ J   0   ] [ lam] = [ -J_dot v  ]
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np

from .parameters import FiveBarParameters

#: Equality-constraint impedance: as stiff as MuJoCo allows (d -> 0.9999).
SOLIMP = "0.9999 0.9999 0.001 0.5 2"
SOLREF = "0.02 1"


def five_bar_mjcf(params: FiveBarParameters, timestep: float = 0.001) -> str:
    """MJCF text of the five-bar with parameters ``params``."""
    p = params

    def link(name: str, length: float, com: float, mass: float, iz: float, inner: str) -> str:
        return (
            f'<joint name="theta{name}" type="hinge" axis="0 0 1"/>'
            f'<inertial pos="{com!r} 0 0" mass="{mass!r}" diaginertia="{iz / 2!r} {iz / 2!r} {iz!r}"/>'
            f'<geom type="capsule" fromto="0 0 0 {length!r} 0 0" size="0.005" contype="0" '
            f'conaffinity="0" mass="0"/>{inner}'
        )

    left = link(
        "11", p.l11, p.r11, p.m11, p.Iz11,
        f'<body name="link12" pos="{p.l11!r} 0 0">'
        + link("12", p.l12, p.r12, p.m12, p.Iz12, f'<site name="tip1" pos="{p.l12!r} 0 0"/>')
        + "</body>",
    )  # fmt: skip
    right = link(
        "21", p.l21, p.r21, p.m21, p.Iz21,
        f'<body name="link22" pos="{p.l21!r} 0 0">'
        + link("22", p.l22, p.r22, p.m22, p.Iz22, f'<site name="tip2" pos="{p.l22!r} 0 0"/>')
        + "</body>",
    )  # fmt: skip
    return (
        '<mujoco model="five-bar">'
        f'<option gravity="0 0 0" timestep="{timestep!r}" integrator="RK4" solver="Newton" '
        'tolerance="1e-15" iterations="200"/>'
        f'<worldbody><body name="link11">{left}</body>'
        f'<body name="link21" pos="{p.l0!r} 0 0">{right}</body></worldbody>'
        f'<equality><connect site1="tip1" site2="tip2" solref="{SOLREF}" solimp="{SOLIMP}"/>'
        "</equality></mujoco>"
    )


@contextmanager
def routed_warnings() -> Iterator[list[str]]:
    """Collect MuJoCo's warnings in a list while inside, instead of MuJoCo's default.

    MuJoCo's default handler appends every warning (an unstable simulation, say) to
    ``MUJOCO_LOG.TXT`` in the working folder, a file the user did not ask for. Our
    loops detect instability themselves (:meth:`MujocoFiveBar.unstable`); the
    messages are kept here for a caller that wants them. The previous handler is
    restored on exit.

    Yields
    ------
    list of str
        MuJoCo's warning messages, in order.
    """
    import mujoco

    messages: list[str] = []
    previous = mujoco.get_mju_user_warning()
    mujoco.set_mju_user_warning(messages.append)
    try:
        yield messages
    finally:
        mujoco.set_mju_user_warning(previous)


def closure_jacobian(
    model, data, site_pairs: list[tuple[int, int]], with_dot: bool = False
) -> tuple[np.ndarray, np.ndarray | None]:
    """The in-plane closure Jacobian ``d(p_a - p_b)/dq`` of each pair of sites, in MuJoCo's dofs,
    shape (2 len(site_pairs), nv), and its time derivative (or None); the z row of a
    ``connect`` is identically zero in the plane. Needs the kinematics (and, for ``with_dot``,
    the velocities) computed."""
    import mujoco

    rows, rows_dot = [], []
    for pair in site_pairs:
        jac, jac_dot = [], []
        for site in pair:
            body = model.site_bodyid[site]
            jp, jpd = np.zeros((3, model.nv)), np.zeros((3, model.nv))
            mujoco.mj_jac(model, data, jp, None, data.site_xpos[site], body)
            jac.append(jp[:2])
            if with_dot:
                mujoco.mj_jacDot(model, data, jpd, None, data.site_xpos[site], body)
                jac_dot.append(jpd[:2])
        rows.append(jac[0] - jac[1])
        if with_dot:
            rows_dot.append(jac_dot[0] - jac_dot[1])
    J = np.vstack(rows) if rows else np.zeros((0, model.nv))
    if not with_dot:
        return J, None
    return J, (np.vstack(rows_dot) if rows_dot else np.zeros((0, model.nv)))


def full_mass_matrix(model, data) -> np.ndarray:
    """MuJoCo's joint-space mass matrix as a dense array, shape (nv, nv) (after ``mj_forward``)."""
    import mujoco

    M = np.zeros((model.nv, model.nv))
    if hasattr(data, "qM"):  # MuJoCo 3.x: mj_fullM(m, dst, qM)
        mujoco.mj_fullM(model, M, data.qM)
    else:  # MuJoCo >= 4: mj_fullM(m, d, dst)
        mujoco.mj_fullM(model, data, M)
    return M


def instability_counters(data) -> tuple:
    """MuJoCo's counters of a bad position, velocity and acceleration in ``data`` (after one,
    it resets the state): live views, taken once and read every step (``number > 0``: flagged),
    since looking each up again costs as much as a loop's arithmetic."""
    import mujoco

    w = mujoco.mjtWarning
    bad = (w.mjWARN_BADQPOS, w.mjWARN_BADQVEL, w.mjWARN_BADQACC)
    return tuple(data.warning[int(k)] for k in bad)


class MujocoFiveBar:
    """The five-bar in MuJoCo, addressed in our coordinates.

    Parameters
    ----------
    params : FiveBarParameters
        Physical parameters.
    """

    ACTIVE = (0, 2)

    def __init__(self, params: FiveBarParameters | None = None, timestep: float = 0.001) -> None:
        import mujoco

        self._mj = mujoco
        self.params = params or FiveBarParameters()
        self.model = mujoco.MjModel.from_xml_string(five_bar_mjcf(self.params, timestep))
        self.data = mujoco.MjData(self.model)
        self._tips = [self.model.site(n).id for n in ("tip1", "tip2")]
        self._counters = instability_counters(self.data)

    def set_state(self, q: np.ndarray, dq: np.ndarray) -> None:
        """Set the state from absolute angles ``q = (theta11, theta12, theta21, theta22)``
        and their rates ``dq`` (both satisfying the loop closure)."""
        rel = np.array([[1, 0, 0, 0], [-1, 1, 0, 0], [0, 0, 1, 0], [0, 0, -1, 1]], dtype=float)
        self.data.qpos[:] = rel @ np.asarray(q, float)
        self.data.qvel[:] = rel @ np.asarray(dq, float)

    def set_active_state(self, theta: np.ndarray, dtheta: np.ndarray, passive: np.ndarray) -> None:
        """Set the state from the actuated angles and rates and the passive angles.

        The passive rates come from MuJoCo's own constraint Jacobian (J dq = 0),
        so nothing of our velocity map W enters the check.
        """
        q = np.array([theta[0], passive[0], theta[1], passive[1]], dtype=float)
        self.set_state(q, np.zeros(4))
        mj, m, d = self._mj, self.model, self.data
        mj.mj_kinematics(m, d)
        mj.mj_comPos(m, d)
        J = self._closure_jacobian()
        rel = np.array([[1, 0, 0, 0], [-1, 1, 0, 0], [0, 0, 1, 0], [0, 0, -1, 1]], dtype=float)
        active, passive_idx = list(self.ACTIVE), [1, 3]
        qvel = np.zeros(4)
        qvel[active] = rel[np.ix_(active, active)] @ np.asarray(dtheta, float)
        qvel[passive_idx] = np.linalg.solve(J[:, passive_idx], -J[:, active] @ qvel[active])
        d.qvel[:] = qvel

    def _closure_jacobian(self, with_dot: bool = False):
        J, J_dot = closure_jacobian(self.model, self.data, [tuple(self._tips)], with_dot)
        return (J, J_dot) if with_dot else J

    def step(self) -> None:
        """One ``mj_step`` with the torques last applied."""
        self._mj.mj_step(self.model, self.data)

    def unstable(self) -> bool:
        """Whether MuJoCo has flagged a bad position, velocity or acceleration (it then resets)."""
        return any(c.number > 0 for c in self._counters)

    def _apply(self, tau: np.ndarray) -> None:
        self.data.qfrc_applied[:] = 0.0
        self.data.qfrc_applied[list(self.ACTIVE)] = np.asarray(tau, float)

    def soft_acceleration(self, tau: np.ndarray) -> np.ndarray:
        """Active-joint accelerations from ``mj_forward`` (soft constraint), shape (2,)."""
        self._apply(tau)
        self._mj.mj_forward(self.model, self.data)
        return self.data.qacc[list(self.ACTIVE)].copy()

    def exact_acceleration(self, tau: np.ndarray) -> np.ndarray:
        """Active-joint accelerations of the rigid constrained solve, shape (2,)."""
        mj, m, d = self._mj, self.model, self.data
        self._apply(tau)
        mj.mj_forward(m, d)
        nv = m.nv
        M = full_mass_matrix(m, d)
        J, J_dot = self._closure_jacobian(with_dot=True)
        Jdot_v = J_dot @ d.qvel
        kkt = np.block([[M, J.T], [J, np.zeros((2, 2))]])
        rhs = np.concatenate([d.qfrc_applied - d.qfrc_bias, -Jdot_v])
        qacc = np.linalg.solve(kkt, rhs)[:nv]
        return qacc[list(self.ACTIVE)]
