"""Property-based tests over random valid configurations, rates and torques (hypothesis)."""

from __future__ import annotations

import warnings

import casadi as ca
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fivebar_smc.toolbox.controllers import ControlContext, make_controller
from fivebar_smc.toolbox.errors import TheoryWarning
from fivebar_smc.toolbox.sim.plant import five_bar_control_model
from fivebar_smc.toolbox.sim.scenario import BUILTIN

SETTINGS = settings(
    max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)

# End-effector in a disc of 5 cm about the circle's centre: inside the regular workspace.
points = st.tuples(st.floats(0, 0.05), st.floats(0, 2 * np.pi)).map(
    lambda ra: np.array([0.066 + ra[0] * np.cos(ra[1]), 0.17 + ra[0] * np.sin(ra[1])])
)
pairs = st.tuples(st.floats(-5, 5), st.floats(-5, 5)).map(np.array)
torques = st.tuples(st.floats(-2, 2), st.floats(-2, 2)).map(np.array)
#: Torques for runs that CVODES integrates: it gives up (NaN in its own step-size estimate,
#: CV_TOO_MUCH_WORK) on a right-hand side of about 1e-150 from rest, which hypothesis once drew
#: (tau = (0, 1.6e-153) N m; 1e-100 and 0 integrate). A solver's limit, not the dynamics':
#: such a torque is taken as 0.
_solver_torque = st.floats(-2, 2).map(lambda v: 0.0 if abs(v) < 1e-100 else v)
solver_torques = st.tuples(_solver_torque, _solver_torque).map(np.array)
scales = st.floats(0.5, 1.5)


@SETTINGS
@given(P=points)
def test_kinematic_round_trips(functions, p, P):
    theta = np.array(functions["ik"](P, p)).ravel()
    back, _, gap = functions["fk"](theta, p)
    np.testing.assert_allclose(np.array(back).ravel(), P, atol=1e-14)
    assert float(gap) > 0
    again = np.array(functions["ik"](back, p)).ravel()
    np.testing.assert_allclose(again, theta, atol=1e-12)
    assert np.abs(np.array(functions["loop_closure"](theta, p))).max() < 1e-14


@SETTINGS
@given(P=points, scale=scales)
def test_mass_matrix_positive_definite(functions, params, P, scale):
    p = params.with_com_scale(scale).vector()
    M = np.array(functions["M_a"](functions["ik"](P, p), p))
    assert np.linalg.eigvalsh(M).min() > 0
    assert abs(M[0, 1] - M[1, 0]) <= 1e-15


@SETTINGS
@given(P=points, dtheta=pairs, tau=torques, fv=st.floats(0, 1))
def test_instantaneous_power_balance(functions, p, P, dtheta, tau, fv):
    # dT/dt (by AD of the kinetic energy along the motion) = power in - power dissipated.
    th, dth = ca.SX.sym("th", 2), ca.SX.sym("dth", 2)
    T = functions["kinetic_energy"](th, dth, p)
    f = fv * dth
    dd = functions["forward_dynamics"](th, dth, tau, f, p)
    dT = ca.jtimes(T, ca.vertcat(th, dth), ca.vertcat(dth, dd))
    fn = ca.Function("balance", [th, dth], [dT, ca.dot(dth, tau - f)])
    lhs, rhs = (float(v) for v in fn(functions["ik"](P, p), dtheta))
    assert abs(lhs - rhs) <= 1e-12 * max(1.0, abs(rhs))


@settings(
    max_examples=15, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(P=points, dtheta=st.tuples(st.floats(-1, 1), st.floats(-1, 1)).map(np.array),
       tau=solver_torques, fv=st.floats(0, 1))  # fmt: skip
def test_energy_balance_along_a_short_run(functions, p, P, dtheta, tau, fv):
    # T(t) - T(0) = integral of dtheta^T (tau - Fv dtheta): the work done, integrated as a state.
    x = ca.SX.sym("x", 5)
    th, dth = x[:2], x[2:4]
    f = fv * dth
    ode = ca.vertcat(dth, functions["forward_dynamics"](th, dth, tau, f, p), ca.dot(dth, tau - f))
    integ = ca.integrator(
        "run", "cvodes", {"x": x, "ode": ode}, 0.0, 0.05, {"abstol": 1e-13, "reltol": 1e-13}
    )
    x0 = np.concatenate([np.array(functions["ik"](P, p)).ravel(), dtheta, [0.0]])
    x1 = np.array(integ(x0=x0)["xf"]).ravel()
    T0 = float(functions["kinetic_energy"](x0[:2], x0[2:4], p))
    T1 = float(functions["kinetic_energy"](x1[:2], x1[2:4], p))
    # CVODES at tol 1e-13 accumulates up to a few 1e-9 relative over the run (hypothesis found
    # 2.3e-9; typical 1e-10) with an absolute floor near 1e-12 J for runs from rest. A wrong
    # Coriolis term or mass matrix misses by > 1e-3 relative: four orders above this bound.
    assert abs((T1 - T0) - x1[4]) <= 1e-7 * max(T0, T1, abs(x1[4])) + 1e-12


CONTROLLERS = [("ifotsmc", "full-order"), ("ifotsmc", "printed"), ("smc", None), ("tsmc", None),
               ("ifotsmc-model", "full-order")]  # fmt: skip


@SETTINGS
@given(P=points, dtheta=pairs, z_scale=st.floats(0, 10), seed=st.integers(0, 2**31 - 1),
       which=st.integers(0, len(CONTROLLERS) - 1))  # fmt: skip
def test_control_laws_are_finite_away_from_singularities(
    functions, p, P, dtheta, z_scale, seed, which
):
    name, surface = CONTROLLERS[which]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        ctrl = make_controller(name, surface=surface)
    model = five_bar_control_model(BUILTIN["paper"], functions)
    rng = np.random.default_rng(seed)
    nz = sum(ctrl.state_sizes(2).values())
    sym = [ca.SX.sym(k, 2) for k in ("th", "dth", "thd", "dthd", "ddthd", "dd")]
    t, z = ca.SX.sym("t"), ca.SX.sym("z", nz)
    ctx = ControlContext(t, *sym[:5], z, model)
    u = ctrl.control(ctx)
    zdot, signals = ctrl.update(ctx, u, sym[5])
    fn = ca.Function("law", [t, z, *sym, model.parameters], [u, zdot, signals["s"]])
    theta = np.array(functions["ik"](P, p)).ravel()
    vals = [theta, dtheta, theta + rng.uniform(-0.1, 0.1, 2), rng.uniform(-2, 2, 2), rng.uniform(-5, 5, 2),
            rng.uniform(-50, 50, 2)]  # fmt: skip
    # Exactly zero errors too: the signed powers x^[mu] with mu < 1 must stay finite at 0.
    if seed % 3 == 0:
        vals[2], vals[3] = theta, dtheta
    out = fn(1.0, z_scale * rng.uniform(-1, 1, nz), *vals, model.values)
    for v in out:
        assert np.all(np.isfinite(np.array(v)))
