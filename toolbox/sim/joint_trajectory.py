"""Desired trajectories: joint-space paths with exact derivatives (automatic differentiation).

A :class:`JointTrajectory` wraps one CasADi function of time,
``t -> (theta_d, dtheta_d, ddtheta_d, P_d)``, whose derivatives come from
differentiating the position expression, never from finite differences.
:func:`circle_trajectory` maps the paper's task-space circle through the
five-bar's inverse kinematics.
"""

from __future__ import annotations

import hashlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..codegen.buffered_call import BufferedCall
from ..codegen.compiled_function import compiled
from ..codegen.rollout import sample_times, worker_threads
from ..dynamics.model import SINGULARITY_TOLERANCE
from ..errors import InputError, TrajectoryError
from ..storage.memo import memo
from .desired_path import Circle, Trajectory, is_task_space, joint_path, task_path


@dataclass(frozen=True)
class JointTrajectory:
    """A desired joint path ``theta_d(t)`` and its task-space image ``P_d(t)``.

    Attributes
    ----------
    function : casadi.Function
        ``(t) -> (theta_d[n], dtheta_d[n], ddtheta_d[n], P_d[2])``.
    key : tuple, optional
        A hashable identity: two trajectories with equal keys are the same path,
        so their samples (:func:`stage_reference`) are computed once per process.
    """

    function: ca.Function
    key: tuple | None = None

    @property
    def n(self) -> int:
        """Number of joints."""
        return self.function.numel_out(0)

    @classmethod
    def from_expression(
        cls, t: ca.SX, theta_d: ca.SX, P_d: ca.SX | None = None, key: tuple | None = None
    ) -> JointTrajectory:
        """Build from an expression ``theta_d(t)``; derivatives by AD."""
        dtheta_d = ca.jacobian(theta_d, t)
        ddtheta_d = ca.jacobian(dtheta_d, t)
        P = P_d if P_d is not None else ca.SX.zeros(2)
        fn = ca.Function(
            "trajectory",
            [t],
            [theta_d, dtheta_d, ddtheta_d, P],
            ["t"],
            ["theta_d", "dtheta_d", "ddtheta_d", "P_d"],
        )
        return cls(fn, key)

    @classmethod
    def through_iterations(
        cls,
        t: ca.SX,
        point: ca.SX,
        functions: dict[str, ca.Function],
        p: np.ndarray,
        P_d: ca.SX,
        key: tuple | None = None,
    ) -> JointTrajectory:
        """Build ``theta_d(t) = ik(point(t))`` for an inverse kinematics that iterates (Newton's
        steps, unrolled), its derivatives by the implicit function theorem.

        AD through the iterations would differentiate every step, and a 2-DOF closed chain's
        path would grow to some 60,000 instructions a sample, whose C takes half a minute to
        build. At the solution, ``J theta_dot = point_dot`` and
        ``J theta_ddot = point_ddot - J_dot theta_dot`` with ``J`` the task Jacobian: the same
        derivatives (to rounding, where the iterations have converged) from the final angles.

        Parameters
        ----------
        t : casadi.SX
            Time (s), the path's one symbol.
        point : casadi.SX, shape (m,)
            The task-space path at ``t`` (m, and rad for an orientation), ``m`` the joints.
        functions : dict of casadi.Function
            The mechanism's ``ik`` and ``jacobian``.
        p : ndarray
            The geometry the kinematics use.
        P_d : casadi.SX, shape (2,)
            The end-effector point shown as the desired path (m).
        key : tuple, optional
            As in :class:`JointTrajectory`.
        """
        theta_d = functions["ik"](point, p)
        J_d = functions["jacobian"](theta_d, p)
        th, v = ca.SX.sym("theta", theta_d.numel()), ca.SX.sym("v", theta_d.numel())
        # J_dot v = d/dt (J(theta)) v = (d(J v)/d theta) theta_dot, at v = theta_dot.
        jdot_v = ca.Function(
            "jdot_v", [th, v], [ca.jtimes(functions["jacobian"](th, p) @ v, th, v)]
        )
        dpoint = ca.jacobian(point, t)
        dtheta_d = ca.solve(J_d, dpoint)
        ddtheta_d = ca.solve(J_d, ca.jacobian(dpoint, t) - jdot_v(theta_d, dtheta_d))
        fn = ca.Function("trajectory", [t], [theta_d, dtheta_d, ddtheta_d, P_d], ["t"],
                         ["theta_d", "dtheta_d", "ddtheta_d", "P_d"])  # fmt: skip
        return cls(fn, key)

    def __call__(self, t: ca.SX | float) -> tuple:
        """``(theta_d, dtheta_d, ddtheta_d, P_d)`` at ``t`` (symbolic or numeric)."""
        return self.function(t)

    def sample(self, times: np.ndarray) -> dict[str, np.ndarray]:
        """Numeric samples, each of shape (len(times), n)."""
        out = self.function.map(len(times))(np.asarray(times, float)[None, :])
        names = ("theta_d", "dtheta_d", "ddtheta_d", "P_d")
        return {n: np.array(v).T for n, v in zip(names, out, strict=True)}


_DIGESTS = memo("function digests", 8)


def _digest(fn: ca.Function) -> str:
    """A hash of ``fn``'s serialized form, kept per function object (serializing costs
    0.25 ms, a fortieth of a run)."""
    if id(fn) not in _DIGESTS or _DIGESTS[id(fn)][0] is not fn:
        _DIGESTS[id(fn)] = (fn, hashlib.sha256(fn.serialize().encode()).hexdigest()[:16])
    return _DIGESTS[id(fn)][1]


def circle_trajectory(
    circle: Circle, functions: dict[str, ca.Function], p: np.ndarray, *, ik_iterates: bool = False
) -> JointTrajectory:
    """The desired circle of DESIGN §4 mapped to the five-bar's actuated angles.

    Built once per circle, geometry and ``ik`` function in a process; the
    trajectory's key names all three (the function by a hash of its serialized form).

    Parameters
    ----------
    circle : Circle
        Centre, radius, angular rate and start angle.
    functions : dict of casadi.Function
        The five-bar's generated functions (``ik``, ``fk``).
    p : ndarray, shape (17,)
        The geometry used for inverse kinematics (the lengths are known exactly).
    ik_iterates : bool
        Whether ``ik`` is Newton's steps (:meth:`JointTrajectory.through_iterations`), not a
        closed form differentiated by AD.

    Returns
    -------
    JointTrajectory
        ``theta_d(t)`` (rad) and its image ``P_d(t)`` (m) on the circle.
    """
    digest = _digest(functions["ik"])
    key = ("circle", circle, tuple(float(v) for v in p), digest, ik_iterates)
    if key in _CIRCLES:
        return _CIRCLES[key]
    t = ca.SX.sym("t")
    phi = circle.start_angle_rad + circle.rate_rad_s * t
    P_d = ca.vertcat(
        circle.centre_m[0] + circle.radius_m * ca.cos(phi),
        circle.centre_m[1] + circle.radius_m * ca.sin(phi),
    )
    traj = _through_ik(t, P_d, P_d, functions, p, key, ik_iterates)
    _CIRCLES[key] = traj
    return traj


def _through_ik(
    t: ca.SX,
    point: ca.SX,
    P_d: ca.SX,
    functions: dict[str, ca.Function],
    p: np.ndarray,
    key: tuple,
    ik_iterates: bool,
) -> JointTrajectory:
    """The task-space path ``point(t)`` through ``ik``: differentiated at the solution where
    ``ik`` iterates, by AD through its closed form otherwise."""
    if ik_iterates:
        return JointTrajectory.through_iterations(t, point, functions, p, P_d, key)
    return JointTrajectory.from_expression(t, functions["ik"](point, p), P_d, key)


_CIRCLES = memo("desired circles", 64)


def desired_path(
    trajectory: Trajectory,
    *,
    functions: dict[str, ca.Function],
    p: np.ndarray,
    ik_iterates: bool = False,
) -> JointTrajectory:
    """A scenario's desired path (:mod:`~fivebar_smc.toolbox.sim.desired_path`) in a mechanism's
    actuated angles.

    Task-space kinds go through the mechanism's inverse kinematics (``ik``: the five-bar's
    closed form, or Newton's steps of a described mechanism), with the orientation appended
    where the task space has one; the joint kind is the path itself, ``P_d`` its image by
    ``fk``. Derivatives are by AD in both, except through an inverse kinematics that
    iterates (``ik_iterates``: :meth:`JointTrajectory.through_iterations`). Built once per
    path, geometry and functions in a process.

    Parameters
    ----------
    trajectory : Trajectory
        The kind of path and its settings.
    functions : dict of casadi.Function
        The mechanism's generated functions (``fk``; ``ik`` for a task-space path).
    p : ndarray
        The geometry the kinematics use (the true parameters).
    ik_iterates : bool
        Whether ``ik`` is Newton's steps (a described mechanism's), not a closed form.

    Raises
    ------
    InputError
        A task-space path for a mechanism without inverse kinematics (a task space that is
        not square), or joint settings of another length than the joints.
    """
    if trajectory.kind == "circle" and functions["fk"].numel_out(0) == 2 and "ik" in functions:
        return circle_trajectory(trajectory.circle, functions, p, ik_iterates=ik_iterates)
    n, task = functions["fk"].numel_in(0), functions["fk"].numel_out(0)
    key = ("path", trajectory, tuple(float(v) for v in p),
           _digest(functions.get("ik", functions["fk"])), ik_iterates)  # fmt: skip
    if key in _CIRCLES:
        return _CIRCLES[key]
    t = ca.SX.sym("t")
    if is_task_space(trajectory):
        if "ik" not in functions:
            raise InputError(
                f"trajectory.kind={trajectory.kind!r}: this mechanism's task space ({task}) is not "
                f"square with its {n} actuated joint(s), so it has no inverse kinematics; use "
                "kind = 'joint'"
            )
        point = task_path(trajectory, t, size=task)
        traj = _through_ik(t, point, point[:2], functions, p, key, ik_iterates)
    else:
        theta_d = joint_path(trajectory, t, n)
        P_d = functions["fk"](theta_d, p)[0][:2] if task >= 2 else ca.repmat(ca.SX(np.nan), 2, 1)
        traj = JointTrajectory.from_expression(t, theta_d, P_d, key)
    _CIRCLES[key] = traj
    return traj


@dataclass(frozen=True)
class StageReference:
    """The desired path sampled where a fixed-step RK4 rollout reads it.

    A rollout takes the path as data rather than computing the inverse
    kinematics and its derivatives inside every stage: the values are the same
    (the same expressions at the same times), computed once per path.

    Attributes
    ----------
    per_step : ndarray, shape (steps, 9 n)
        Row ``k``: ``r(t_k)``, ``r(t_k + dt/2)``, ``r(t_k + dt)`` with
        ``r = (theta_d, dtheta_d, ddtheta_d)`` and ``t_k = k dt``.
    end : ndarray, shape (3 n,)
        ``r`` at the end of the horizon.
    samples : dict of ndarray
        ``theta_d``, ``dtheta_d``, ``ddtheta_d``, ``P_d`` at the output samples
        ``t_0 .. t_steps``, each of shape (steps + 1, size).
    """

    per_step: np.ndarray
    end: np.ndarray
    samples: dict[str, np.ndarray]


_STAGES = memo("paths sampled at the RK4 stages", 8)
_PIECE_MAPS = memo("maps of functions over a piece of samples", 16)
#: Steps of a horizon sampled by one task of :func:`stage_reference` (and output samples
#: checked by one of :func:`validate_path`): the chunks run on a thread each, and a long
#: horizon never holds more than a chunk's intermediate arrays per thread.
_STAGE_CHUNK = 32768
#: Samples one mapped call evaluates: its work arrays grow with its length (about 1 kB a
#: sample), and building a map costs about as much as 2000 of its samples whatever its length
#: (1.6 ms for 4096, 51 ms for 98304).
_PIECE = 4096


def _evaluated(fn: ca.Function, varying: np.ndarray, *fixed: np.ndarray) -> list[np.ndarray]:
    """``fn`` at every sample (column) of ``varying`` ``(m,)`` or ``(rows, m)``, its other
    inputs ``fixed`` the same for all: one array ``(m, size)`` per output.

    Evaluated as compiled C mapped over pieces of :data:`_PIECE` samples (the last padded
    with its last sample), called on buffers of this call's own (so threads may share the
    map): the outputs land in NumPy arrays without passing through ``casadi.DM``, whose
    conversion of a long horizon's samples (a Python list of every number) cost more than
    evaluating them. Each sample is evaluated by itself: the values of one whole evaluation."""
    key = (fn, len(fixed))
    if key not in _PIECE_MAPS:
        shared = list(range(1, 1 + len(fixed)))
        _PIECE_MAPS[key] = compiled(fn).map(f"{fn.name()}_map", "serial", _PIECE, shared, [])
    call = BufferedCall(_PIECE_MAPS[key])
    m = varying.shape[-1]
    outs = [np.empty((m, fn.numel_out(j))) for j in range(fn.n_out())]
    for a in range(0, m, _PIECE):
        piece = varying[..., a : a + _PIECE]
        if piece.shape[-1] < _PIECE:
            pad = np.repeat(piece[..., -1:], _PIECE - piece.shape[-1], axis=-1)
            piece = np.concatenate([piece, pad], axis=-1)
        for out, flat in zip(outs, call(piece, *fixed), strict=True):
            out[a : a + _PIECE] = flat.reshape(_PIECE, -1)[: len(out) - a]
    return outs


def _in_chunks(task, total: int) -> None:
    """``task(c0, c1)`` for each chunk ``[c0, c1)`` of :data:`_STAGE_CHUNK` in ``range(total)``:
    the first on this thread, which builds what the others share (the compiled function and
    its map, on first use), then the rest on a thread each (every core; the compiled calls
    release the GIL)."""
    bounds = [(c0, min(c0 + _STAGE_CHUNK, total)) for c0 in range(0, total, _STAGE_CHUNK)]
    if not bounds:
        return
    task(*bounds[0])
    rest = bounds[1:]
    threads = worker_threads(None, len(rest))
    if threads == 1:
        for c0, c1 in rest:
            task(c0, c1)
        return
    with ThreadPoolExecutor(threads) as pool:
        for done in [pool.submit(task, c0, c1) for c0, c1 in rest]:
            done.result()  # an exception in a chunk is raised here


_VALID = memo("paths checked against the workspace", 4096)
#: Farthest (m) ``fk`` of a desired path's angles may be from the desired point.
REACH_TOLERANCE = 1e-9


_SAMPLES = memo("paths sampled at their samples", 8)
#: The path's outputs, by name, as :attr:`StageReference.samples` holds them.
_NAMES = ("theta_d", "dtheta_d", "ddtheta_d", "P_d")


def path_samples(trajectory: JointTrajectory, steps: int, dt: float) -> dict[str, np.ndarray]:
    """The path at the samples ``t_k = k dt``, ``k = 0 .. steps`` (cached by its key): what
    a sampled-data loop reads and what :func:`validate_path` checks, without the RK4
    stages between (:attr:`StageReference.samples`, the same numbers).

    Returns
    -------
    dict of str -> ndarray
        ``theta_d``, ``dtheta_d``, ``ddtheta_d``, ``P_d``, each of shape (steps + 1, size),
        read-only (shared by every run of this path).
    """
    key = None if trajectory.key is None else (trajectory.key, steps, dt)
    if key in _SAMPLES:
        return _SAMPLES[key]
    grid = sample_times(steps, dt)
    sizes = [trajectory.function.numel_out(i) for i in range(4)]
    samples = {k: np.empty((steps + 1, size)) for k, size in zip(_NAMES, sizes, strict=True)}

    def chunk(c0: int, c1: int) -> None:
        for k, v in zip(_NAMES, _evaluated(trajectory.function, grid[c0:c1]), strict=True):
            samples[k][c0:c1] = v

    _in_chunks(chunk, steps)
    # The last sample in the virtual machine (one evaluation; the same bits as the C).
    for k, v in zip(_NAMES, trajectory.function(grid[-1]), strict=True):
        samples[k][steps] = np.asarray(v).ravel()
    for a in samples.values():
        a.flags.writeable = False
    if key is not None:
        _SAMPLES[key] = samples
    return samples


def stage_reference(trajectory: JointTrajectory, steps: int, dt: float) -> StageReference:
    """Sample ``trajectory`` at every RK4 stage of ``steps`` steps of ``dt`` (cached by its key).

    A step's first stage is its sample (:func:`path_samples`, shared); its last, ``t_k + dt``,
    is the next sample ``t_(k+1)`` where the two times are the same double (four steps in
    five at 1 ms): its values are taken from there rather than evaluated again. Elsewhere
    it, and every midpoint, is evaluated at its own time, as the rollout's stage reads it.
    """
    key = None if trajectory.key is None else (trajectory.key, steps, dt)
    if key in _STAGES:
        return _STAGES[key]
    samples = path_samples(trajectory, steps, dt)
    at_samples = [samples[k] for k in _NAMES[:3]]  # theta_d, dtheta_d, ddtheta_d at t_k
    grid = sample_times(steps, dt)
    n = trajectory.n
    per_step = np.empty((steps, 9 * n))

    def chunk(c0: int, c1: int) -> None:
        length, starts = c1 - c0, grid[c0:c1]
        ends = starts + dt
        own = np.flatnonzero(ends != grid[c0 + 1 : c1 + 1])  # last stages off the grid
        out = _evaluated(trajectory.function, np.concatenate([starts + dt / 2, ends[own]]))
        # A view: stage, then theta_d, dtheta_d, ddtheta_d, in each row of 9 n.
        stages = per_step[c0:c1].reshape(length, 3, 3, n)
        for j, (sample, evaluated) in enumerate(zip(at_samples, out[:3], strict=True)):
            stages[:, 0, j] = sample[c0:c1]
            stages[:, 1, j] = evaluated[:length]
            stages[:, 2, j] = sample[c0 + 1 : c1 + 1]
            stages[own, 2, j] = evaluated[length:]

    _in_chunks(chunk, steps)
    per_step.flags.writeable = False  # shared by every run of this path
    end = np.concatenate([a[steps] for a in at_samples])
    end.flags.writeable = False
    ref = StageReference(per_step=per_step, end=end, samples=samples)
    if key is not None:
        _STAGES[key] = ref
    return ref


def validate_path(
    trajectory: JointTrajectory,
    functions: dict[str, ca.Function],
    p: np.ndarray,
    duration: float,
    dt: float,
) -> None:
    """Refuse a path that leaves the workspace or comes near a singularity.

    The path is checked at every output sample of the horizon (the samples of
    :func:`stage_reference`), by the mechanism's functions compiled to C and mapped over the
    samples: its angles finite, the loop closing, ``fk`` reaching the
    desired point (a numeric inverse kinematics that did not converge does not), every
    singularity measure at least ``SINGULARITY_TOLERANCE``. A path that passed is not
    checked again in this process.

    Raises
    ------
    TrajectoryError
        Naming the first time and point where the path is unreachable, or where
        a singularity measure falls below ``SINGULARITY_TOLERANCE``.
    """
    steps = round(duration / dt)
    checked = (
        None if trajectory.key is None else (trajectory.key, tuple(np.asarray(p, float)), steps, dt)
    )
    if checked in _VALID:
        return
    times = sample_times(steps, dt)
    s = path_samples(trajectory, steps, dt)
    theta, P = s["theta_d"], s["P_d"]
    lost = ~np.all(np.isfinite(theta), axis=1) | ~np.all(np.isfinite(s["ddtheta_d"]), axis=1)
    gap, t1, t2, miss = (np.zeros(len(times)) for _ in range(4))
    p = np.asarray(p, dtype=float)

    def chunk(c0: int, c1: int) -> None:
        th = theta[c0:c1].T
        P_fk, _, g = _evaluated(functions["fk"], th, p)
        gap[c0:c1] = g[:, 0]
        if np.isfinite(P[c0:c1]).all() and functions["fk"].numel_out(0) >= 2:
            miss[c0:c1] = np.abs(P_fk[:, :2] - P[c0:c1]).max(axis=1)
        m1, m2 = _evaluated(functions["singularity"], th, p)
        t1[c0:c1], t2[c0:c1] = m1[:, 0], m2[:, 0]

    _in_chunks(chunk, len(times))
    # Whichever comes first along the path: a numeric inverse kinematics fails to converge
    # near a singularity, so a path into one often misses a point before its measure falls.
    unreached = lost | ~(miss <= REACH_TOLERANCE)
    margin = np.minimum(t1, t2)
    bad = ((margin < SINGULARITY_TOLERANCE) | (gap < 0)) & ~unreached
    first_miss = int(np.argmax(unreached)) if unreached.any() else len(times)
    if bad.any() and int(np.argmax(bad)) < first_miss:
        k = int(np.argmax(bad))
        if gap[k] < 0:  # no configuration there at all: its singularity measure means nothing
            raise TrajectoryError(
                f"desired path leaves the workspace at t = {times[k]:.4g} s, P = ({P[k, 0]:.4g}, "
                f"{P[k, 1]:.4g}) m: the loop cannot close there"
            )
        kind = "type-1" if t1[k] <= t2[k] else "type-2"
        raise TrajectoryError(
            f"desired path comes near a {kind} singularity at t = {times[k]:.4g} s, "
            f"P = ({P[k, 0]:.4g}, {P[k, 1]:.4g}) m: measure {margin[k]:.3g} < {SINGULARITY_TOLERANCE}"
        )
    if unreached.any():
        k = first_miss
        reached = np.flatnonzero(~unreached[:k])
        last = (f"; the singularity measure is {margin[reached[-1]]:.3g} at the last point "
                f"reached (t = {times[reached[-1]]:.4g} s)" if len(reached) else "")  # fmt: skip
        # The solver's leftover, not the distance beyond reach: its best configuration need
        # not be the reachable point nearest the target.
        how = (": the inverse kinematics finds no configuration there, or one whose rates are "
               "not finite (out of reach of the links, or at a singularity)" if lost[k] else
               f": the inverse kinematics' best configuration puts the end "
               f"effector {miss[k]:.3g} m from it in x or y (out of reach, near a singularity, "
               "or another branch than its seed's)")  # fmt: skip
        raise TrajectoryError(
            f"desired path leaves the workspace at t = {times[k]:.4g} s, P = ({P[k, 0]:.4g}, "
            f"{P[k, 1]:.4g}) m{how}{last}"
        )
    if checked is not None:
        _VALID[checked] = True
