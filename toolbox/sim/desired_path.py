"""The kinds of desired path a scenario's ``[trajectory]`` table can name.

A :class:`Trajectory` says which path the end-effector (or the joints) should follow;
:func:`task_path` and :func:`joint_path` write it as a CasADi expression of time ``t``,
so that :meth:`~fivebar_smc.toolbox.sim.joint_trajectory.JointTrajectory.from_expression`
differentiates it exactly (automatic differentiation, never finite differences).

Kinds (``kind = "..."``), and the fields each reads:

* ``"circle"`` (the default): ``P_d = centre_m + radius_m (cos phi, sin phi)``,
  ``phi = start_angle_rad + rate_rad_s t`` (:class:`Circle`), exactly as
  :func:`~fivebar_smc.toolbox.sim.joint_trajectory.circle_trajectory` writes it;
* ``"line"``: back and forth between ``start_m`` and ``end_m``,
  ``P_d = start + s(t) (end - start)`` with ``s = (1 - cos(2 pi t / period_s)) / 2``:
  at rest at ``start_m`` at t = 0, at ``end_m`` at ``period_s / 2``, back at ``period_s``;
* ``"figure-eight"``: a Gerono lemniscate about ``centre_m``,
  ``P_d = centre + (a sin(w t), b sin(2 w t))`` with ``(a, b) = size_m`` and
  ``w = 2 pi / period_s``: it starts at the centre heading up and right (velocity
  ``(a w, 2 b w)``), spans ``centre +- a`` in x and ``centre +- b`` in y, and draws one
  whole eight per period (the right lobe first, counter-clockwise);
* ``"waypoints"``: a quintic spline through ``points_m`` at evenly spaced times over
  ``duration_s`` (:func:`spline`): at rest (zero velocity and acceleration) at the first
  and last point, holding the last point after ``duration_s``;
* ``"joint"``: in joint space, sinusoids
  ``offset_rad + amplitude_rad sin(2 pi frequency_hz t + phase_rad)`` (one entry per
  joint, or one for all), or the same spline as ``"waypoints"`` through ``points_rad``.

The task-space kinds also read ``orientation_rad``, the constant orientation of the last
link, for a mechanism whose task space has one (size 3, e.g. a three-joint serial arm).
A field the kind does not read must stay at its default, so a typo is refused rather than
ignored::

    [trajectory]
    kind = "waypoints"
    points_m = [[0.046, 0.16], [0.066, 0.19], [0.086, 0.16]]
    duration_s = 3.0

>>> import casadi as ca
>>> from fivebar_smc.toolbox.sim.desired_path import Trajectory, task_path
>>> t = ca.SX.sym("t")
>>> line = Trajectory(kind="line", start_m=(0.0, 0.1), end_m=(0.2, 0.1), period_s=4.0)
>>> f = ca.Function("P", [t], [task_path(line, t)])
>>> [round(float(v), 12) for v in f(2.0).full().ravel()]
[0.2, 0.1]
>>> Trajectory(kind="line", size_m=(0.01, 0.01))
Traceback (most recent call last):
...
fivebar_smc.toolbox.errors.InputError: trajectory.size_m=(0.01, 0.01): not read by ...
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Literal

import casadi as ca
import numpy as np

from ..errors import InputError
from ..storage.records import checked_number, number_tuple


@dataclass(frozen=True)
class Circle:
    """Desired end-effector circle (our choice, DESIGN §4): centre, radius, angular rate
    (positive: counter-clockwise) and the angle of the start point (pi/2: the top).

    ``P_d(t) = centre_m + radius_m (cos phi, sin phi)`` with
    ``phi = start_angle_rad + rate_rad_s t``, in the base frame (origin at A1,
    +x towards A2).

    Attributes
    ----------
    centre_m : tuple of (float, float)
        Centre (x, y) (m); default (0.066, 0.17), above the middle of the base.
    radius_m : float
        Radius (m), > 0; default 0.03.
    rate_rad_s : float
        Angular rate of ``phi`` (rad/s); default pi, one turn in 2 s.
    start_angle_rad : float
        ``phi`` at t = 0 (rad), from +x; default pi/2.
    """

    centre_m: tuple[float, float] = (0.066, 0.17)
    radius_m: float = 0.03
    rate_rad_s: float = math.pi
    start_angle_rad: float = math.pi / 2

    def __post_init__(self) -> None:
        for k, v in enumerate(self.centre_m):
            checked_number(f"circle.centre_m[{k}]", v)
        checked_number("circle.radius_m", self.radius_m, positive=True)
        checked_number("circle.rate_rad_s", self.rate_rad_s)
        checked_number("circle.start_angle_rad", self.start_angle_rad)


#: The kinds of path, and the fields of :class:`Trajectory` each reads (besides ``kind``).
KIND_FIELDS: dict[str, tuple[str, ...]] = {
    "circle": ("centre_m", "radius_m", "rate_rad_s", "start_angle_rad", "orientation_rad"),
    "line": ("start_m", "end_m", "period_s", "orientation_rad"),
    "figure-eight": ("centre_m", "size_m", "period_s", "orientation_rad"),
    "waypoints": ("points_m", "duration_s", "orientation_rad"),
    "joint": (
        "offset_rad",
        "amplitude_rad",
        "frequency_hz",
        "phase_rad",
        "points_rad",
        "duration_s",
    ),
}
#: The fields of the two forms of a ``"joint"`` path.
_SINUSOID = ("offset_rad", "amplitude_rad", "frequency_hz", "phase_rad")
_JOINT_SPLINE = ("points_rad", "duration_s")


def _points(key: str, value: object, size: int | None = None) -> tuple[tuple[float, ...], ...]:
    """``value`` as a tuple of points of equal length (``size``, if given), at least two."""
    if not isinstance(value, list | tuple | np.ndarray) or len(value) < 2:
        raise InputError(f"{key}={value!r}: needs a list of at least 2 points")
    pts = tuple(number_tuple(f"{key}[{i}]", v, size) for i, v in enumerate(value))
    if any(len(q) != len(pts[0]) for q in pts) or not pts[0]:
        raise InputError(f"{key}={value!r}: every point needs the same number (>= 1) of entries")
    return pts


@dataclass(frozen=True)
class Trajectory:
    """The desired path of a scenario: its ``kind`` and the fields that kind reads.

    See the module docstring for each kind's formula. A field the kind does not read
    (:data:`KIND_FIELDS`) must keep its default value.

    Attributes
    ----------
    kind : {"circle", "line", "figure-eight", "waypoints", "joint"}
        Which path (default ``"circle"``).
    radius_m, rate_rad_s, start_angle_rad : float
        ``"circle"``: radius (m, > 0; default 0.03), angular rate (rad/s, positive
        counter-clockwise; default pi, one turn in 2 s) and start angle from +x (rad;
        default pi/2, the top), about ``centre_m`` (:class:`Circle`).
    start_m, end_m : tuple of (float, float)
        ``"line"``: its two ends (x, y) (m), distinct; default (0.036, 0.17) and
        (0.096, 0.17), the default circle's horizontal diameter.
    period_s : float
        ``"line"``: time there and back; ``"figure-eight"``: time of one whole eight (s),
        > 0; default 2.0.
    centre_m : tuple of (float, float)
        ``"circle"``: its centre; ``"figure-eight"``: its centre and start point (x, y) (m);
        default (0.066, 0.17), above the middle of the five-bar's base.
    size_m : tuple of (float, float)
        ``"figure-eight"``: half-widths (a, b) in x and in y (m), each > 0: the eight
        spans ``centre_m[0] +- a`` and ``centre_m[1] +- b``, so it is ``2 a`` wide and
        ``2 b`` tall; default (0.03, 0.015), inside the default circle.
    points_m : tuple of (float, float) tuples
        ``"waypoints"``: at least two points (x, y) (m), passed in order.
    duration_s : float
        ``"waypoints"`` and ``"joint"`` with ``points_rad``: time from the first point to
        the last (s), > 0; default 5.0. The last point is held after it.
    offset_rad, amplitude_rad, phase_rad : tuple of float
        ``"joint"`` sinusoids: per joint (or one entry for every joint) (rad);
        ``amplitude_rad`` is needed, ``offset_rad`` and ``phase_rad`` empty read as 0.
    frequency_hz : tuple of float
        ``"joint"`` sinusoids: per joint (or one for every joint) (Hz), >= 0; needed with
        ``amplitude_rad``.
    points_rad : tuple of float tuples
        ``"joint"`` spline instead of sinusoids: at least two joint-space points (rad),
        each of one entry per joint, passed in order over ``duration_s``.
    orientation_rad : float
        Task-space kinds, on a mechanism whose task space has an orientation (size 3):
        the constant desired orientation of the last link (rad); default 0.0.

    Raises
    ------
    InputError
        An unknown kind, a value out of range, or a field the kind does not read set,
        naming the key as ``trajectory.FIELD``.
    """

    kind: Literal["circle", "line", "figure-eight", "waypoints", "joint"] = "circle"
    start_m: tuple[float, float] = (0.036, 0.17)
    end_m: tuple[float, float] = (0.096, 0.17)
    period_s: float = 2.0
    centre_m: tuple[float, float] = (0.066, 0.17)
    size_m: tuple[float, float] = (0.03, 0.015)
    points_m: tuple[tuple[float, float], ...] = ()
    duration_s: float = 5.0
    offset_rad: tuple[float, ...] = ()
    amplitude_rad: tuple[float, ...] = ()
    frequency_hz: tuple[float, ...] = ()
    phase_rad: tuple[float, ...] = ()
    points_rad: tuple[tuple[float, ...], ...] = ()
    orientation_rad: float = 0.0
    radius_m: float = 0.03
    rate_rad_s: float = math.pi
    start_angle_rad: float = math.pi / 2

    def __post_init__(self) -> None:
        if not isinstance(self.kind, str) or self.kind not in KIND_FIELDS:
            raise InputError(
                f"trajectory.kind={self.kind!r}: allowed {', '.join(map(repr, KIND_FIELDS))}"
            )
        set_ = object.__setattr__  # normalise to tuples of floats: hashable, equal to a record's
        for name in ("start_m", "end_m", "centre_m", "size_m"):
            set_(self, name, number_tuple(f"trajectory.{name}", getattr(self, name), 2))
        for name in ("period_s", "duration_s", "orientation_rad", "radius_m", "rate_rad_s",
                     "start_angle_rad"):  # fmt: skip
            set_(self, name, checked_number(f"trajectory.{name}", getattr(self, name)))
        for name in _SINUSOID:
            set_(self, name, number_tuple(f"trajectory.{name}", getattr(self, name)))
        for name, size in (("points_m", 2), ("points_rad", None)):
            value = getattr(self, name)
            if not isinstance(value, list | tuple | np.ndarray) or len(value):
                set_(self, name, _points(f"trajectory.{name}", value, size))
            else:
                set_(self, name, ())
        reads = KIND_FIELDS[self.kind]
        for f in fields(self):
            if f.name != "kind" and f.name not in reads and getattr(self, f.name) != f.default:
                raise InputError(
                    f"trajectory.{f.name}={getattr(self, f.name)!r}: not read by "
                    f"trajectory.kind={self.kind!r}, which reads {', '.join(reads)}; "
                    "remove it or change the kind"
                )
        getattr(self, "_check_" + self.kind.replace("-", "_"))()

    def _given(self, name: str) -> bool:
        return getattr(self, name) != next(f.default for f in fields(self) if f.name == name)

    def _check_circle(self) -> None:
        checked_number("trajectory.radius_m", self.radius_m, positive=True)

    @property
    def circle(self) -> Circle:
        """The circle of kind ``"circle"`` (its centre, radius, rate and start angle)."""
        return Circle(self.centre_m, self.radius_m, self.rate_rad_s, self.start_angle_rad)

    def _check_line(self) -> None:
        checked_number("trajectory.period_s", self.period_s, positive=True)
        if self.start_m == self.end_m:
            raise InputError(
                f"trajectory.end_m={self.end_m!r}: equals trajectory.start_m; the line needs "
                "two distinct ends"
            )

    def _check_figure_eight(self) -> None:
        checked_number("trajectory.period_s", self.period_s, positive=True)
        number_tuple("trajectory.size_m", self.size_m, 2, positive=True)

    def _check_waypoints(self) -> None:
        if not self.points_m:
            raise InputError(
                "trajectory.points_m=(): trajectory.kind='waypoints' needs at least 2 points"
            )
        checked_number("trajectory.duration_s", self.duration_s, positive=True)

    def _check_joint(self) -> None:
        sinusoid = [n for n in _SINUSOID if self._given(n)]
        spline_only = [n for n in _JOINT_SPLINE if self._given(n)]
        if self.points_rad:
            if sinusoid:
                raise InputError(
                    f"trajectory.{sinusoid[0]}={getattr(self, sinusoid[0])!r}: not read with "
                    "trajectory.points_rad (a joint spline); give either sinusoids "
                    f"({', '.join(_SINUSOID)}) or points_rad"
                )
            checked_number("trajectory.duration_s", self.duration_s, positive=True)
            return
        if spline_only:
            name = spline_only[0]
            raise InputError(
                f"trajectory.{name}={getattr(self, name)!r}: read only with "
                "trajectory.points_rad (a joint spline), which is not given"
            )
        if not self.amplitude_rad:
            raise InputError(
                "trajectory.amplitude_rad=(): trajectory.kind='joint' needs sinusoids "
                "(amplitude_rad and frequency_hz, optionally offset_rad and phase_rad) "
                "or points_rad"
            )
        if not self.frequency_hz:
            raise InputError(
                "trajectory.frequency_hz=(): needed with trajectory.amplitude_rad (sinusoids)"
            )
        number_tuple("trajectory.frequency_hz", self.frequency_hz, nonnegative=True)
        lengths = {n: len(getattr(self, n)) for n in _SINUSOID if len(getattr(self, n)) > 1}
        if len(set(lengths.values())) > 1:
            raise InputError(
                "trajectory: the sinusoids' lists need one entry per joint (or one for every "
                f"joint); got {', '.join(f'{n}: {k}' for n, k in lengths.items())}"
            )


def is_task_space(trajectory: Trajectory) -> bool:
    """Whether ``trajectory`` is a task-space path (:func:`task_path`), not a joint one.

    Parameters
    ----------
    trajectory : Trajectory
        The desired path.
    """
    return trajectory.kind != "joint"


def spline(points: np.ndarray, duration: float, t: ca.SX) -> ca.SX:
    """The quintic spline through ``points`` at evenly spaced times, at rest at both ends.

    Point ``k`` of ``N`` is reached at ``t_k = k duration / (N - 1)``. Each of the
    ``N - 1`` pieces is a quintic; value and derivatives 1 to 4 are continuous at the
    interior points; velocity and acceleration are zero at the first and last point.
    That is the interpolant of least integrated squared jerk with those end conditions
    (a quintic "clamped" spline). Before ``t = 0`` the first point is held, after
    ``duration`` the last: the path is C2 for every ``t``.

    Parameters
    ----------
    points : array_like, shape (N, d)
        ``N >= 2`` points of ``d`` coordinates (m or rad), passed in order.
    duration : float
        Time from the first point to the last (s), > 0.
    t : casadi.SX
        The time symbol (scalar).

    Returns
    -------
    casadi.SX, shape (d, 1)
        The path as a piecewise polynomial of ``t`` (``casadi.if_else`` on the pieces),
        so automatic differentiation gives its exact derivatives.
    """
    y = np.asarray(points, float)
    coeffs = _quintic_spline(y)
    m = len(y) - 1
    h = duration / m
    held = ca.DM(y[-1])
    expr = held
    for i in reversed(range(m)):
        u = (t - i * h) / h
        piece = ca.vertcat(*(_horner(coeffs[i, :, j], u) for j in range(y.shape[1])))
        expr = ca.if_else(t < (i + 1) * h if i < m - 1 else t < duration, piece, expr)
    return ca.if_else(t < 0, ca.DM(y[0]), expr)


def _horner(c: np.ndarray, u: ca.SX) -> ca.SX:
    out = ca.SX(float(c[-1]))
    for a in c[-2::-1]:
        out = out * u + float(a)
    return out


def _quintic_spline(y: np.ndarray) -> np.ndarray:
    """Coefficients ``c[i, j, :]`` of ``u^j`` of piece ``i``, ``u`` in [0, 1] on each piece."""
    m, d = len(y) - 1, y.shape[1]
    powers = np.arange(6)

    def row(u: float, order: int) -> np.ndarray:  # d^order/du^order of (1, u, .., u^5)
        fall = np.array([math.perm(j, order) for j in powers], float)
        return fall * np.where(powers >= order, float(u) ** np.maximum(powers - order, 0), 0.0)

    A, b = np.zeros((6 * m, 6 * m)), np.zeros((6 * m, d))
    r = 0

    def put(piece: int, u: float, order: int, sign: float = 1.0) -> None:
        A[r, 6 * piece : 6 * piece + 6] += sign * row(u, order)

    for i in range(m):
        for u, k in ((0.0, i), (1.0, i + 1)):
            put(i, u, 0)
            b[r] = y[k]
            r += 1
    for i in range(1, m):
        for order in range(1, 5):
            put(i - 1, 1.0, order)
            put(i, 0.0, order, -1.0)
            r += 1
    for piece, u in ((0, 0.0), (m - 1, 1.0)):
        for order in (1, 2):
            put(piece, u, order)
            r += 1
    c = np.linalg.solve(A, b).reshape(m, 6, d)
    c[:, 0, :] = y[:-1]  # exactly what the rows say, rounding aside: the points,
    c[0, 1:3, :] = 0.0  # and rest at the start
    return c


def task_path(trajectory: Trajectory, t: ca.SX, *, size: int = 2) -> ca.SX:
    """The desired task-space point ``P_d(t)`` of a task-space kind.

    Parameters
    ----------
    trajectory : Trajectory
        A path of kind ``"circle"``, ``"line"``, ``"figure-eight"`` or ``"waypoints"``.
    t : casadi.SX
        The time symbol (s), scalar.
    size : {2, 3}
        The task space's size: the point (x, y) (m), or with the orientation
        ``trajectory.orientation_rad`` (rad) appended.

    Returns
    -------
    casadi.SX, shape (size, 1)

    Raises
    ------
    InputError
        A joint-space kind, or a non-zero ``orientation_rad`` with ``size = 2``.
    """
    if size not in (2, 3):
        raise ValueError(f"size={size!r}: a task space has 2 (a point) or 3 entries")
    kind = trajectory.kind
    if kind == "joint":
        raise InputError("trajectory.kind='joint' is a joint-space path; it has no task-space P_d")
    if size == 2 and trajectory.orientation_rad != 0.0:
        raise InputError(
            f"trajectory.orientation_rad={trajectory.orientation_rad!r}: the mechanism's task "
            "space is a point (size 2), with no orientation; leave it at 0"
        )
    if kind == "circle":  # exactly circle_trajectory's expression
        circle = trajectory.circle
        phi = circle.start_angle_rad + circle.rate_rad_s * t
        P_d = ca.vertcat(
            circle.centre_m[0] + circle.radius_m * ca.cos(phi),
            circle.centre_m[1] + circle.radius_m * ca.sin(phi),
        )
    elif kind == "line":
        s = (1 - ca.cos(2 * math.pi / trajectory.period_s * t)) / 2
        a, b = trajectory.start_m, trajectory.end_m
        P_d = ca.vertcat(a[0] + s * (b[0] - a[0]), a[1] + s * (b[1] - a[1]))
    elif kind == "figure-eight":
        w = 2 * math.pi / trajectory.period_s
        (cx, cy), (a, b) = trajectory.centre_m, trajectory.size_m
        P_d = ca.vertcat(cx + a * ca.sin(w * t), cy + b * ca.sin(2 * w * t))
    else:
        P_d = spline(np.array(trajectory.points_m), trajectory.duration_s, t)
    if size == 3:
        P_d = ca.vertcat(P_d, trajectory.orientation_rad)
    return P_d


def _per_joint(trajectory: Trajectory, name: str, n: int, empty: float) -> np.ndarray:
    value = getattr(trajectory, name)
    if not value:
        return np.full(n, empty)
    if len(value) not in (1, n):
        raise InputError(
            f"trajectory.{name}={value!r}: has {len(value)} entries; needs one per joint "
            f"(n = {n}) or one for every joint"
        )
    return np.broadcast_to(np.asarray(value, float), (n,))


def joint_path(trajectory: Trajectory, t: ca.SX, n: int) -> ca.SX:
    """The desired joint path ``theta_d(t)`` of kind ``"joint"``.

    Parameters
    ----------
    trajectory : Trajectory
        A path of kind ``"joint"``: sinusoids, or a spline through ``points_rad``.
    t : casadi.SX
        The time symbol (s), scalar.
    n : int
        Number of joints the path drives.

    Returns
    -------
    casadi.SX, shape (n, 1)
        The joint angles (rad).

    Raises
    ------
    InputError
        A task-space kind, or lists whose lengths do not fit ``n`` joints, naming the field
        and ``n``.
    """
    if trajectory.kind != "joint":
        raise InputError(
            f"trajectory.kind={trajectory.kind!r} is a task-space path; map it through the "
            "inverse kinematics (task_path) instead"
        )
    if trajectory.points_rad:
        for k, q in enumerate(trajectory.points_rad):
            if len(q) != n:
                raise InputError(
                    f"trajectory.points_rad[{k}]={q!r}: has {len(q)} entries; needs one per "
                    f"joint (n = {n})"
                )
        return spline(np.array(trajectory.points_rad), trajectory.duration_s, t)
    offset = _per_joint(trajectory, "offset_rad", n, 0.0)
    amplitude = _per_joint(trajectory, "amplitude_rad", n, 0.0)
    frequency = _per_joint(trajectory, "frequency_hz", n, 0.0)
    phase = _per_joint(trajectory, "phase_rad", n, 0.0)
    return ca.vertcat(
        *(
            offset[j] + amplitude[j] * ca.sin(2 * math.pi * frequency[j] * t + phase[j])
            for j in range(n)
        )
    )


def trajectory_start(
    trajectory: Trajectory,
    *,
    size: int = 2,
    n: int | None = None,
) -> np.ndarray:
    """The path's value at ``t = 0``: ``P_d(0)`` of a task-space kind, ``theta_d(0)`` of a
    joint one (e.g. to start the robot on the path).

    Parameters
    ----------
    trajectory : Trajectory
        The desired path.
    size : {2, 3}
        Task-space size (see :func:`task_path`).
    n : int, optional
        Number of joints, needed by kind ``"joint"``.

    Returns
    -------
    ndarray, shape (size,) or (n,)
        In m (and rad for an orientation), or rad.
    """
    t = ca.SX.sym("t")
    if is_task_space(trajectory):
        expr = task_path(trajectory, t, size=size)
    elif n is None:
        raise ValueError("trajectory_start: a joint path needs n, the number of joints")
    else:
        expr = joint_path(trajectory, t, n)
    return np.array(ca.Function("start", [t], [expr])(0.0)).ravel()
