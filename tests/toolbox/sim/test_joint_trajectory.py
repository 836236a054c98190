"""Desired trajectories: exact derivatives, the circle through IK, refusal of bad paths."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from fivebar_smc.toolbox.errors import TrajectoryError
from fivebar_smc.toolbox.sim.desired_path import Circle
from fivebar_smc.toolbox.sim.joint_trajectory import (
    JointTrajectory,
    circle_trajectory,
    validate_path,
)


def test_derivatives_are_exact_for_a_known_expression():
    t = ca.SX.sym("t")
    traj = JointTrajectory.from_expression(t, ca.vertcat(ca.sin(3 * t), t**3))
    s = traj.sample(np.array([0.0, 0.7]))
    np.testing.assert_allclose(s["dtheta_d"][1], [3 * np.cos(2.1), 3 * 0.49], rtol=1e-15)
    np.testing.assert_allclose(s["ddtheta_d"][1], [-9 * np.sin(2.1), 6 * 0.7], rtol=1e-15)


def test_circle_starts_at_the_top_and_fk_follows_it(functions, p):
    traj = circle_trajectory(Circle(), functions, p)
    times = np.linspace(0, 2, 201)
    s = traj.sample(times)
    np.testing.assert_allclose(s["P_d"][0], [0.066, 0.2], atol=1e-15)
    P = np.array(functions["fk"].map(len(times))(s["theta_d"].T, p)[0]).T
    np.testing.assert_allclose(P, s["P_d"], atol=1e-13)
    np.testing.assert_allclose(s["theta_d"][-1], s["theta_d"][0], atol=1e-12)  # period 2 s
    assert s["P_d"][50, 0] < 0.066  # counter-clockwise: left of centre after a quarter period


def test_circle_rates_match_finite_differences(functions, p):
    traj = circle_trajectory(Circle(), functions, p)
    h = 1e-5
    for t0 in (0.1, 0.9, 1.7):
        s = traj.sample(np.array([t0 - h, t0, t0 + h]))
        np.testing.assert_allclose(
            s["dtheta_d"][1], (s["theta_d"][2] - s["theta_d"][0]) / (2 * h), rtol=1e-7, atol=1e-9
        )
        np.testing.assert_allclose(
            s["ddtheta_d"][1], (s["dtheta_d"][2] - s["dtheta_d"][0]) / (2 * h), rtol=1e-6, atol=1e-8
        )


def test_a_circle_outside_the_workspace_is_refused_with_time_and_point(functions, p):
    traj = circle_trajectory(Circle(radius_m=0.2), functions, p)
    with pytest.raises(TrajectoryError, match=r"leaves the workspace at t = [0-9.]+ s, P = \("):
        validate_path(traj, functions, p, 2.0, 0.001)


def test_a_circle_through_a_singularity_is_refused(functions, p):
    # A circle whose farthest point from A1 lies 10 um inside the left chain's full reach
    # l11 + l12 = 0.282 m: reachable everywhere, but type-1 singular there (links aligned).
    r = 0.01
    dist = 0.102 + 0.18 - 1e-5 - r
    traj = circle_trajectory(
        Circle(centre_m=(0.066, float(np.sqrt(dist**2 - 0.066**2))), radius_m=r), functions, p
    )
    with pytest.raises(TrajectoryError, match="singularity at t = "):
        validate_path(traj, functions, p, 2.0, 0.001)


def test_the_paper_circle_passes(functions, p):
    validate_path(circle_trajectory(Circle(), functions, p), functions, p, 10.0, 0.001)


def test_stage_reference_is_the_path_at_every_rk4_stage(functions, p):
    from fivebar_smc.toolbox.sim.joint_trajectory import stage_reference

    traj = circle_trajectory(Circle(), functions, p)
    steps, dt = 50, 0.002
    ref = stage_reference(traj, steps, dt)
    assert ref.per_step.shape == (steps, 18) and ref.end.shape == (6,)
    for k in (0, 17, steps - 1):
        t = k * dt
        want = [
            np.concatenate([np.array(v).ravel() for v in traj(s)[:3]])
            for s in (t, t + dt / 2, t + dt)
        ]
        assert np.array_equal(ref.per_step[k], np.concatenate(want))  # same expressions, same bits
        assert np.array_equal(ref.samples["P_d"][k], np.array(traj(t)[3]).ravel())
    assert np.array_equal(
        ref.end, np.concatenate([np.array(v).ravel() for v in traj(steps * dt)[:3]])
    )
    assert stage_reference(circle_trajectory(Circle(), functions, p), steps, dt) is ref  # cached
    with pytest.raises(ValueError):
        ref.per_step[0, 0] = 1.0  # shared by every run: read-only


def test_stage_reference_over_several_chunks_is_every_stage_evaluated_at_its_own_time(functions, p):
    # A last stage t_k + dt is taken from the next sample where the two are one double, and
    # evaluated where they are not (dt = 1/300 s: one in four here); the chunks run on threads.
    from fivebar_smc.toolbox.sim.joint_trajectory import _STAGE_CHUNK, stage_reference

    traj = circle_trajectory(Circle(), functions, p)
    steps, dt = 2 * _STAGE_CHUNK + 77, 0.01 / 3
    ref = stage_reference(traj, steps, dt)
    t = dt * np.arange(steps + 1)
    assert 0.1 < np.mean(t[:-1] + dt != t[1:]) < 0.9  # both kinds of last stage occur
    stages = np.stack([t[:-1], t[:-1] + dt / 2, t[:-1] + dt], axis=1).ravel()
    # In the virtual machine: another evaluation of the same expressions, the same bits.
    out = [v.full().T for v in traj.function.map(len(stages))(stages)]
    want = np.hstack(out[:3]).reshape(steps, 18)
    assert np.array_equal(ref.per_step.view(np.int64), want.view(np.int64))
    for k, v in zip(("theta_d", "dtheta_d", "ddtheta_d", "P_d"), out, strict=True):
        assert np.array_equal(ref.samples[k][:-1], v[::3])


def test_the_samples_alone_are_the_stage_reference_s_own(functions, p):
    # A sampled loop and the workspace checks read the samples alone; the RK4 stages, where a
    # continuous loop asks for them, are built on the same arrays.
    from fivebar_smc.toolbox.sim.joint_trajectory import path_samples, stage_reference

    traj = circle_trajectory(Circle(), functions, p)
    steps, dt = 401, 0.0025
    alone = path_samples(traj, steps, dt)
    ref = stage_reference(traj, steps, dt)
    assert ref.samples is alone
    t = dt * np.arange(steps + 1)
    for k in (0, 200, steps):
        want = [np.array(v).ravel() for v in traj(t[k])]
        for name, v in zip(("theta_d", "dtheta_d", "ddtheta_d", "P_d"), want, strict=True):
            assert np.array_equal(alone[name][k], v)
    assert np.array_equal(ref.per_step[:, :6], np.hstack([alone[k][:-1] for k in
                                                          ("theta_d", "dtheta_d", "ddtheta_d")]))  # fmt: skip
    with pytest.raises(ValueError):
        alone["theta_d"][0, 0] = 1.0  # shared by every run: read-only


def test_a_path_into_a_singularity_is_refused_as_one_before_it_leaves_the_workspace(tmp_path):
    # A circle on the 2R arm (reach 0.55 m) out to 0.555 m: the numeric inverse kinematics
    # stops converging at the edge, but the arm stretches out (type 1) first, and that is
    # what the refusal names, with its time; a miss names the measure where it was last met.
    from fivebar_smc.toolbox.sim.experiment import run_experiment
    from fivebar_smc.toolbox.sim.scenario import scenario_from_toml

    path = tmp_path / "arm.toml"
    path.write_text('base = "nominal"\nmechanism = "two-link-arm"\nduration_s = 2.0\n[circle]\n'
                    "centre_m = [0.35, -0.35]\nradius_m = 0.06\nrate_rad_s = 3.14159\n")  # fmt: skip
    with pytest.raises(TrajectoryError, match=r"near a type-1 singularity at t = 1\.1\d* s, "
                       r"P = \(0\.3\d*, -0\.4\d*\) m: measure 0\.04\d* < 0\.05"):  # fmt: skip
        run_experiment("ctc", scenario_from_toml(path))


UPRIGHT = 'name = "upright"\ngravity_m_s2 = [0.0, -9.81]'
ROBOTS = {
    # A closed chain (dyads in closed form, inverse kinematics by Newton) and a serial arm.
    "upright-five-bar": ("five-bar", Circle(centre_m=(0.066, 0.17), radius_m=0.02)),
    "two-link-arm": ("two-link-arm", Circle(centre_m=(0.3, 0.25), radius_m=0.05)),
}


@pytest.mark.parametrize("robot", sorted(ROBOTS))
def test_a_path_through_newton_s_steps_has_the_derivatives_of_ad_through_them(robot):
    # The implicit function theorem at the solution gives what AD through every unrolled
    # step gives (to rounding: the steps have converged), from a far smaller function.
    from fivebar_smc.derivation.description_files import description_text
    from fivebar_smc.toolbox.dynamics.mechanism import mechanism_from_text

    builtin, circle = ROBOTS[robot]
    text = description_text(builtin)[0]
    if robot == "upright-five-bar":
        text = text.replace('name = "five-bar"', UPRIGHT)
    m = mechanism_from_text(text, f"{robot}.toml")
    assert m.implementation.ik_iterates
    F, p = m.functions(), m.defaults
    implicit = circle_trajectory(circle, F, p, ik_iterates=True)
    through = circle_trajectory(circle, F, p, ik_iterates=False)
    times = np.linspace(0.0, 2.0, 401)
    a, b = implicit.sample(times), through.sample(times)
    for name in ("theta_d", "dtheta_d", "ddtheta_d", "P_d"):
        scale = max(1.0, np.abs(b[name]).max())
        np.testing.assert_allclose(a[name], b[name], rtol=0, atol=1e-12 * scale, err_msg=name)
    # Against central differences of the angles themselves (h^2 error, about 1e-9).
    h = 1e-5
    for t0 in (0.3, 1.1):
        th = {dt: implicit.sample(np.array([t0 + dt]))["theta_d"][0] for dt in (-h, 0.0, h)}
        at = implicit.sample(np.array([t0]))
        np.testing.assert_allclose(at["dtheta_d"][0], (th[h] - th[-h]) / (2 * h), atol=1e-8)
        second = (th[h] - 2 * th[0.0] + th[-h]) / h**2
        np.testing.assert_allclose(at["ddtheta_d"][0], second, atol=1e-4)
    # What makes its C build in a second, not half a minute.
    assert implicit.function.n_instructions() * 4 < through.function.n_instructions()
