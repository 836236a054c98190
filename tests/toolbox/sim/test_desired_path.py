"""Kinds of desired path: exact derivatives, the spline's knots and ends, clear refusals."""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.sim.desired_path import (
    KIND_FIELDS,
    Circle,
    Trajectory,
    is_task_space,
    joint_path,
    task_path,
    trajectory_start,
)
from fivebar_smc.toolbox.sim.joint_trajectory import JointTrajectory, circle_trajectory
from fivebar_smc.toolbox.storage.records import coerce, from_record, to_record

WAYPOINTS = Trajectory(
    kind="waypoints",
    points_m=((0.046, 0.16), (0.066, 0.19), (0.086, 0.16), (0.07, 0.15), (0.05, 0.17)),
    duration_s=4.0,
)
JOINT_SINES = Trajectory(
    kind="joint",
    offset_rad=(1.2, 1.9),
    amplitude_rad=(0.1, 0.2),
    frequency_hz=(0.5,),
    phase_rad=(0.0, 0.3),
)
JOINT_SPLINE = Trajectory(
    kind="joint", points_rad=((1.2, 1.9), (1.4, 1.7), (1.0, 2.0)), duration_s=2.0
)
KINDS = {
    "circle": Trajectory(),
    "line": Trajectory(kind="line", start_m=(0.04, 0.15), end_m=(0.09, 0.19), period_s=3.0),
    "figure-eight": Trajectory(kind="figure-eight", period_s=2.5),
    "waypoints": WAYPOINTS,
    "joint-sines": JOINT_SINES,
    "joint-spline": JOINT_SPLINE,
    "oriented": Trajectory(kind="line", orientation_rad=0.4),
}


def _traj(trajectory: Trajectory, n: int = 2, size: int = 2) -> JointTrajectory:
    """``trajectory`` through ``JointTrajectory``'s AD (``theta_d`` = the path itself)."""
    t = ca.SX.sym("t")
    if is_task_space(trajectory):
        expr = task_path(trajectory, t, size=size)
    else:
        expr = joint_path(trajectory, t, n)
    return JointTrajectory.from_expression(t, expr)


def _knots(tr: Trajectory) -> np.ndarray:
    pts = tr.points_m or tr.points_rad
    return np.linspace(0.0, tr.duration_s, len(pts))


@pytest.mark.parametrize("name", sorted(KINDS))
def test_derivatives_by_ad_equal_central_differences(name):
    tr = KINDS[name]
    traj = _traj(tr, size=3 if name == "oriented" else 2)
    h = 1e-5
    # Away from the spline's knots and ends (where the jerk jumps), inside its duration.
    times = np.array([0.13, 0.61, 1.37, 1.77, 2.29, 3.11, 3.83])
    if tr.kind == "joint" and tr.points_rad:
        times = times[times < tr.duration_s]
    s, plus, minus = (traj.sample(times + d) for d in (0.0, h, -h))
    for value, rate in (("theta_d", "dtheta_d"), ("dtheta_d", "ddtheta_d")):
        fd = (plus[value] - minus[value]) / (2 * h)
        scale = np.abs(s[rate]).max()
        assert scale > 0
        np.testing.assert_allclose(s[rate], fd, rtol=0, atol=1e-6 * scale)
    # and the second derivative from the values alone
    dd = (plus["theta_d"] - 2 * s["theta_d"] + minus["theta_d"]) / h**2
    np.testing.assert_allclose(s["ddtheta_d"], dd, rtol=0, atol=1e-4 * np.abs(dd).max() + 1e-12)


@pytest.mark.parametrize("tr", [WAYPOINTS, JOINT_SPLINE], ids=["waypoints", "joint"])
def test_spline_passes_every_point_at_its_time_and_is_c2(tr):
    pts = np.array(tr.points_m or tr.points_rad)
    knots = _knots(tr)
    s = _traj(tr).sample(knots)
    np.testing.assert_allclose(s["theta_d"], pts, rtol=0, atol=1e-14)
    # Left and right limits at the interior knots: each side's own piece.
    left = _traj(tr).sample(np.nextafter(knots[1:-1], -np.inf))
    right = _traj(tr).sample(knots[1:-1])
    for key in ("theta_d", "dtheta_d", "ddtheta_d"):
        scale = np.abs(_traj(tr).sample(np.linspace(0, tr.duration_s, 401))[key]).max()
        np.testing.assert_allclose(left[key], right[key], rtol=0, atol=1e-12 * scale)
    assert np.abs(right["dtheta_d"]).max() > 1e-3  # it does not stop at the interior points


@pytest.mark.parametrize("tr", [WAYPOINTS, JOINT_SPLINE], ids=["waypoints", "joint"])
def test_spline_starts_and_ends_at_rest_and_holds_the_ends(tr):
    pts = np.array(tr.points_m or tr.points_rad)
    d = tr.duration_s
    s = _traj(tr).sample(np.array([-1.0, 0.0, np.nextafter(d, 0), d, d + 0.5, d + 10]))
    np.testing.assert_allclose(s["theta_d"][:2], pts[[0, 0]], rtol=0, atol=1e-15)
    np.testing.assert_allclose(s["theta_d"][2:], pts[[-1] * 4], rtol=0, atol=1e-14)
    np.testing.assert_allclose(s["dtheta_d"], 0.0, atol=1e-13)
    np.testing.assert_allclose(s["ddtheta_d"], 0.0, atol=1e-12)


def test_two_waypoints_give_the_minimum_jerk_segment():
    tr = Trajectory(kind="waypoints", points_m=((0.0, 0.1), (1.0, 0.3)), duration_s=2.0)
    times = np.linspace(0, 2, 9)
    u = times / 2
    shape = 10 * u**3 - 15 * u**4 + 6 * u**5
    s = _traj(tr).sample(times)
    np.testing.assert_allclose(s["theta_d"][:, 0], shape, atol=1e-14)
    np.testing.assert_allclose(s["theta_d"][:, 1], 0.1 + 0.2 * shape, atol=1e-14)


def test_line_goes_to_each_end_at_rest():
    tr = KINDS["line"]
    T = tr.period_s
    s = _traj(tr).sample(np.array([0.0, T / 2, T, 1.5 * T]))
    np.testing.assert_allclose(
        s["theta_d"], [tr.start_m, tr.end_m, tr.start_m, tr.end_m], atol=1e-15
    )
    np.testing.assert_allclose(s["dtheta_d"], 0.0, atol=1e-15)
    inside = _traj(tr).sample(np.linspace(0, T, 101))["theta_d"]
    lo, hi = np.minimum(tr.start_m, tr.end_m), np.maximum(tr.start_m, tr.end_m)
    assert np.all(inside >= lo - 1e-15) and np.all(inside <= hi + 1e-15)


def test_figure_eight_starts_at_the_centre_and_repeats_each_period():
    tr = KINDS["figure-eight"]
    T, (a, b) = tr.period_s, tr.size_m
    traj = _traj(tr)
    s = traj.sample(np.array([0.0, T / 4, T / 2, T]))
    c = np.array(tr.centre_m)
    np.testing.assert_allclose(s["theta_d"][[0, 2, 3]], [c, c, c], atol=1e-15)
    np.testing.assert_allclose(
        s["theta_d"][1], c + np.array([a, 0.0]), atol=1e-15
    )  # the right lobe
    w = 2 * math.pi / T
    np.testing.assert_allclose(s["dtheta_d"][0], [a * w, 2 * b * w], rtol=1e-15)
    np.testing.assert_allclose(s["dtheta_d"][3], s["dtheta_d"][0], rtol=1e-12)
    # through the centre twice a period, with x in centre +- a and y in centre +- b
    many = traj.sample((np.arange(2000) + 0.5) * T / 2000)["theta_d"] - c  # no sample at 0
    np.testing.assert_allclose(np.abs(many).max(axis=0), [a, b], rtol=1e-5)
    crossings = np.count_nonzero(many[:-1] * many[1:] < 0, axis=0)
    assert tuple(crossings) == (1, 3)  # x once (the centre at T/2), y three times


def test_joint_sinusoids_and_broadcast_entries():
    s = _traj(JOINT_SINES).sample(np.array([0.7]))
    w = 2 * math.pi * 0.5
    want = [1.2 + 0.1 * math.sin(w * 0.7), 1.9 + 0.2 * math.sin(w * 0.7 + 0.3)]
    np.testing.assert_allclose(s["theta_d"][0], want, rtol=1e-15)
    one = Trajectory(kind="joint", amplitude_rad=(0.1,), frequency_hz=(1.0,))
    t = ca.SX.sym("t")
    assert joint_path(one, t, 3).shape == (3, 1)
    np.testing.assert_allclose(trajectory_start(one, n=3), [0.0, 0.0, 0.0])


def test_orientation_is_appended_for_a_task_space_of_three():
    tr = KINDS["oriented"]
    s = _traj(tr, size=3).sample(np.array([0.0, 0.5]))
    np.testing.assert_allclose(s["theta_d"][:, 2], 0.4)
    np.testing.assert_allclose(s["dtheta_d"][:, 2], 0.0)
    t = ca.SX.sym("t")
    assert task_path(
        Trajectory(kind="waypoints", points_m=WAYPOINTS.points_m), t, size=3
    ).shape == (3, 1)
    np.testing.assert_allclose(trajectory_start(Trajectory(), size=3), [0.066, 0.2, 0.0])
    with pytest.raises(InputError, match=r"trajectory\.orientation_rad=0\.4.*size 2"):
        task_path(tr, t)


def test_circle_kind_is_circle_trajectorys_expression():
    circle = Circle(centre_m=(0.05, 0.18), radius_m=0.02, rate_rad_s=2.3, start_angle_rad=0.4)
    P, p = ca.SX.sym("P", 2), ca.SX.sym("p", 17)
    identity = {"ik": ca.Function("ik", [P, p], [P])}  # theta_d = P_d: compare P_d only
    theirs = circle_trajectory(circle, identity, np.zeros(17))
    t = ca.SX.sym("t")
    kind = Trajectory(kind="circle", centre_m=circle.centre_m, radius_m=circle.radius_m,
                      rate_rad_s=circle.rate_rad_s, start_angle_rad=circle.start_angle_rad)  # fmt: skip
    assert kind.circle == circle
    ours = ca.Function("ours", [t], [task_path(kind, t)])
    times = np.linspace(-1.0, 7.0, 97)
    got = np.array(ours.map(len(times))(times[None, :])).T
    np.testing.assert_array_equal(got, theirs.sample(times)["P_d"])  # bit for bit
    phi = circle.start_angle_rad + circle.rate_rad_s * t
    written = ca.vertcat(0.05 + 0.02 * ca.cos(phi), 0.18 + 0.02 * ca.sin(phi))
    assert ca.is_equal(task_path(kind, t), written, 10)


def test_starts_and_kinds():
    np.testing.assert_allclose(trajectory_start(KINDS["line"]), KINDS["line"].start_m)
    np.testing.assert_allclose(trajectory_start(WAYPOINTS), WAYPOINTS.points_m[0])
    np.testing.assert_allclose(trajectory_start(KINDS["figure-eight"]), (0.066, 0.17))
    np.testing.assert_allclose(trajectory_start(JOINT_SPLINE, n=2), JOINT_SPLINE.points_rad[0])
    assert [is_task_space(KINDS[k]) for k in ("circle", "waypoints", "joint-sines")] == [
        True,
        True,
        False,
    ]
    assert set(KIND_FIELDS) == {"circle", "line", "figure-eight", "waypoints", "joint"}
    assert len({hash(tr) for tr in KINDS.values()}) == len(KINDS)  # hashable: a memo key
    with pytest.raises(InputError, match="joint-space"):
        task_path(JOINT_SINES, ca.SX.sym("t"))
    with pytest.raises(InputError, match="task-space"):
        joint_path(WAYPOINTS, ca.SX.sym("t"), 2)


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"kind": "spiral"}, r"trajectory\.kind='spiral': allowed 'circle'"),
        ({"kind": "line", "period_s": -1.0}, r"trajectory\.period_s=-1\.0: must be > 0"),
        ({"kind": "figure-eight", "period_s": 0.0}, r"trajectory\.period_s=0\.0: must be > 0"),
        ({"kind": "figure-eight", "size_m": (0.02, -0.01)}, r"trajectory\.size_m\[1\]=-0\.01"),
        ({"kind": "line", "start_m": (0.1, 0.2), "end_m": (0.1, 0.2)}, r"trajectory\.end_m"),
        ({"kind": "line", "start_m": (0.1, math.nan)}, r"trajectory\.start_m\[1\]=nan"),
        ({"kind": "waypoints", "points_m": ((0.05, 0.16),)}, r"trajectory\.points_m=.*at least 2"),
        ({"kind": "waypoints"}, r"trajectory\.points_m=\(\).*at least 2"),
        (
            {"kind": "waypoints", "points_m": ((0.05, 0.16), (0.06,))},
            r"trajectory\.points_m\[1\]=\(0\.06,\): needs a list of 2",
        ),
        (
            {"kind": "waypoints", "points_m": ((0.0, 0.1), (0.1, 0.1)), "duration_s": -2.0},
            r"trajectory\.duration_s=-2\.0: must be > 0",
        ),
        (
            {"kind": "line", "size_m": (0.01, 0.01)},
            r"trajectory\.size_m=\(0\.01, 0\.01\): not read by trajectory\.kind='line'",
        ),
        ({"period_s": 3.0}, r"trajectory\.period_s=3\.0: not read by trajectory\.kind='circle'"),
        (
            {"kind": "waypoints", "points_m": ((0, 0.1), (0.1, 0.1)), "period_s": 3.0},
            r"trajectory\.period_s=3\.0: not read by trajectory\.kind='waypoints'",
        ),
        (
            {
                "kind": "joint",
                "amplitude_rad": (0.1,),
                "frequency_hz": (1.0,),
                "orientation_rad": 1.0,
            },
            r"trajectory\.orientation_rad=1\.0: not read by trajectory\.kind='joint'",
        ),
        ({"kind": "joint"}, r"trajectory\.amplitude_rad=\(\): .*or points_rad"),
        ({"kind": "joint", "amplitude_rad": (0.1,)}, r"trajectory\.frequency_hz=\(\): needed"),
        (
            {"kind": "joint", "amplitude_rad": (0.1,), "frequency_hz": (-1.0,)},
            r"trajectory\.frequency_hz\[0\]=-1\.0: must be >= 0",
        ),
        (
            {"kind": "joint", "amplitude_rad": (0.1, 0.2), "frequency_hz": (1.0, 2.0, 3.0)},
            r"amplitude_rad: 2, frequency_hz: 3",
        ),
        (
            {"kind": "joint", "points_rad": ((1.0, 2.0), (1.1, 2.1)), "amplitude_rad": (0.1,)},
            r"trajectory\.amplitude_rad=\(0\.1,\): not read with trajectory\.points_rad",
        ),
        (
            {"kind": "joint", "amplitude_rad": (0.1,), "frequency_hz": (1.0,), "duration_s": 3.0},
            r"trajectory\.duration_s=3\.0: read only with trajectory\.points_rad",
        ),
        (
            {"kind": "joint", "points_rad": ((1.0, 2.0), (1.1,))},
            r"trajectory\.points_rad=.*same number",
        ),
    ],
)
def test_bad_inputs_name_the_key(kwargs, match):
    with pytest.raises(InputError, match=match):
        Trajectory(**kwargs)


def test_joint_lists_are_checked_against_n():
    t = ca.SX.sym("t")
    two = Trajectory(kind="joint", amplitude_rad=(0.1, 0.2), frequency_hz=(1.0,))
    with pytest.raises(InputError, match=r"trajectory\.amplitude_rad=\(0\.1, 0\.2\).*n = 3"):
        joint_path(two, t, 3)
    with pytest.raises(InputError, match=r"trajectory\.offset_rad=\(1\.2, 1\.9\).*n = 1"):
        joint_path(JOINT_SINES, t, 1)
    with pytest.raises(InputError, match=r"trajectory\.points_rad\[0\]=\(1\.2, 1\.9\).*n = 3"):
        joint_path(JOINT_SPLINE, t, 3)


@pytest.mark.parametrize("name", sorted(KINDS))
def test_records_round_trip(name):
    tr = KINDS[name]
    record = to_record(tr)
    assert from_record(Trajectory, record, "trajectory.") == tr
    assert coerce("trajectory", record, Trajectory) == tr


def test_a_toml_like_table_reads_lists_and_bare_numbers():
    table = {
        "kind": "joint",
        "amplitude_rad": 0.1,  # one value for every joint
        "frequency_hz": [0.5, 1],
        "phase_rad": [0, 0.2],
    }
    tr = from_record(Trajectory, table, "trajectory.")
    assert tr.amplitude_rad == (0.1,) and tr.frequency_hz == (0.5, 1.0)
    tr = from_record(Trajectory, {"kind": "waypoints", "points_m": [[0, 0.1], [0.1, 0.2]]})
    assert tr.points_m == ((0.0, 0.1), (0.1, 0.2))
    with pytest.raises(InputError, match=r"trajectory\.points_m\[1\]=\[0\.1\]: needs a list of 2"):
        from_record(Trajectory, {"kind": "waypoints", "points_m": [[0, 0.1], [0.1]]}, "trajectory.")
    with pytest.raises(InputError, match=r"unknown key trajectory\.'diameter_m'"):
        from_record(Trajectory, {"diameter_m": 0.1}, "trajectory.")
    with pytest.raises(
        InputError, match=r"trajectory\.radius_m=0\.1: not read by trajectory\.kind='line'"
    ):
        from_record(Trajectory, {"kind": "line", "radius_m": 0.1}, "trajectory.")
    direct = Trajectory(kind="waypoints", points_m=[[0, 0.1], [0.1, 0.2]])  # lists, as tuples
    assert direct == tr and hash(direct) == hash(tr)
