"""Computed-torque control: the law against its equation, its checks, and the closed loop.

The reference law is written in NumPy from the textbook form
``u = M_hat (xd_ddot - Kd e_dot - Kp e - Ki int e) + C_hat theta_dot`` with the generated
``M_a`` and ``C_a`` at the estimate's parameters, independently of the CasADi code
(which goes through ``Q^-1 (a - F)``). The exact-model runs are compared with the
solution of the linear error equation ``e_ddot + Kd e_dot + Kp e = 0``.
"""

from __future__ import annotations

import warnings
from dataclasses import replace

import numpy as np
import pytest
from laws import evaluate, random_values
from scipy.linalg import expm, solve_continuous_lyapunov

from fivebar_smc.analysis.tracking import WINDOWS, tracking_errors
from fivebar_smc.toolbox.controllers.ctc import CTC, CTCParams, pd_lyapunov_matrix
from fivebar_smc.toolbox.errors import InputError, TheoryWarning
from fivebar_smc.toolbox.sim.experiment import run_experiment
from fivebar_smc.toolbox.sim.integration import Integration
from fivebar_smc.toolbox.sim.scenario import BUILTIN
from fivebar_smc.toolbox.storage.records import from_record, to_record

#: The controllers' model is exact (r_hat = r), no friction, no disturbance; the robot
#: starts off the path in position (1 cm, the scenario's default) and in rate.
EXACT = replace(
    BUILTIN["nominal"], name="exact", estimate_com_scale=1.0, initial_velocity_rad_s=(0.5, -0.3)
)
PID = CTCParams(Ki=(9000.0, 4000.0))  # Ki < Kp Kd = 54000: Hurwitz


def M_C_hat(functions, theta, dtheta):
    p_hat = BUILTIN["paper"].estimated_plant().vector()
    return (
        np.array(functions["M_a"](theta, p_hat)),
        np.array(functions["C_a"](theta, dtheta, p_hat)),
    )


# ----------------------------------------------------------------------------- the law
@pytest.mark.parametrize(
    "params",
    [CTCParams(), CTCParams(Kp=(400.0, 1600.0), Kd=(25.0, 90.0)), PID],
    ids=["defaults", "per-joint", "integral"],
)
def test_law_against_numpy(functions, model, rng, params):
    ctrl = CTC(params=params)
    Kp, Kd, Ki = (np.array(g) for g in (params.Kp, params.Kd, params.Ki))
    nz = 2 if params.integral else 0
    assert ctrl.state_sizes(2) == ({"integral": 2} if params.integral else {})
    for _ in range(25):
        v = random_values(rng, functions, nz)
        u, zdot, sigs = evaluate(ctrl, model, v)
        e, de = v["theta"] - v["theta_d"], v["dtheta"] - v["dtheta_d"]
        integral = v["z"] if nz else np.zeros(2)
        M, C = M_C_hat(functions, v["theta"], v["dtheta"])
        a = v["ddtheta_d"] - Kd * de - Kp * e - Ki * integral
        np.testing.assert_allclose(u, M @ a + C @ v["dtheta"], rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(sigs["s"], de + (Kp * e + Ki * integral) / Kd, rtol=1e-12)
        np.testing.assert_array_equal(sigs["u_sw"], np.zeros(2))
        np.testing.assert_allclose(sigs["F_hat"], -np.linalg.solve(M, C @ v["dtheta"]), rtol=1e-12)
        np.testing.assert_allclose(zdot, e if nz else np.zeros(0), rtol=1e-15)


def test_interface_and_defaults():
    ctrl = CTC()
    assert ctrl.name == "ctc" and ctrl.surface is None and ctrl.lyapunov_varpi is None
    p = ctrl.params
    assert p.Kp == (900.0, 900.0) and p.Kd == (60.0, 60.0) and p.Ki == (0.0, 0.0)
    for kp, kd in zip(p.Kp, p.Kd, strict=True):
        assert kd / (2 * np.sqrt(kp)) == pytest.approx(1.0)  # critically damped
    assert ctrl.state_sizes(2) == {} and ctrl.initial_state(2).shape == (0,)
    assert CTC(params=PID).initial_state(2).tolist() == [0.0, 0.0]
    assert from_record(CTCParams, to_record(PID)) == PID  # what a rerun rebuilds
    assert hash(CTC()) == hash(CTC())  # a built loop is cached by the controller


def test_lyapunov_matrix_solves_the_lyapunov_equation():
    for kp, kd in [(900.0, 60.0), (400.0, 25.0), (2.0, 0.5)]:
        A = np.array([[0.0, 1.0], [-kp, -kd]])
        P = pd_lyapunov_matrix(kp, kd)
        np.testing.assert_allclose(P, solve_continuous_lyapunov(A.T, -np.eye(2)), rtol=1e-12)
        assert np.all(np.linalg.eigvalsh(P) > 0)
    with pytest.raises(InputError, match=r"Kd=0\.0"):
        pd_lyapunov_matrix(900.0, 0.0)


# ------------------------------------------------------------------------ validation
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"Kp": (0.0, 900.0)}, r"ctc: Kp=\(0.0, 900.0\): must be a finite number > 0"),
        ({"Kp": (-900.0, 900.0)}, r"Kp=\(-900.0, 900.0\)"),
        ({"Kd": (60.0, 0.0)}, r"ctc: Kd=\(60.0, 0.0\): must be a finite number > 0"),
        ({"Kd": (60.0, float("nan"))}, r"Kd=\(60.0, nan\)"),
        ({"Kd": (60.0, float("inf"))}, r"Kd=\(60.0, inf\)"),
        ({"Kp": (True, 900.0)}, r"Kp=\(True, 900.0\)"),
        ({"Ki": (-1.0, 0.0)}, r"ctc: Ki=\(-1.0, 0.0\): must be a finite number >= 0"),
        ({"Ki": (0.0, float("nan"))}, r"Ki=\(0.0, nan\)"),
        ({"Kp": 900.0}, r"ctc: Kp=900.0: needs one number per joint"),
        (
            {"Kp": (900.0, 800.0, 700.0), "Kd": (60.0, 50.0)},
            r"ctc: Kd=\[60.0, 50.0\]: needs 1 value \(every joint\) or 3",
        ),
    ],
)
def test_uncomputable_gains_are_errors_naming_the_field(kwargs, match):
    with pytest.raises(InputError, match=match):
        CTCParams(**kwargs)


def test_gain_lengths_are_checked_against_the_joints():
    three = CTCParams(Kp=(900.0,) * 3, Kd=(60.0,) * 3, Ki=(0.0,) * 3)
    with pytest.raises(InputError, match=r"ctc: Kp=\(900.0, 900.0, 900.0\): needs 2 numbers"):
        CTC(params=three).state_sizes(2)
    assert CTC(params=three).state_sizes(3) == {}
    assert CTCParams(Kp=[900, 900]).Kp == (900, 900)  # lists (TOML, JSON) become tuples


def test_integral_gain_beyond_routh_hurwitz_warns():
    with pytest.warns(TheoryWarning, match=r"Ki\[1\]=54000.0 >= Kp\[1\] Kd\[1\] = 54000"):
        CTCParams(Ki=(0.0, 54000.0))
    with warnings.catch_warnings():
        warnings.simplefilter("error", TheoryWarning)
        CTCParams()
        CTCParams(Ki=(53999.0, 0.0))


# ---------------------------------------------------------------------- closed loop
def pd_solution(t, e0, de0, kp, kd, ki=0.0):
    """e(t) of ``e_ddot + Kd e_dot + Kp e (+ Ki int e) = 0`` from (e0, de0, int e = 0),
    by the matrix exponential (exact for the linear error equation)."""
    if ki:
        A, x0, k = np.array([[0, 1, 0], [0, 0, 1], [-ki, -kp, -kd]]), np.array([0, e0, de0]), 1
    else:
        A, x0, k = np.array([[0, 1], [-kp, -kd]]), np.array([e0, de0]), 0
    return np.array([(expm(A * tk) @ x0)[k] for tk in t])


def rk4_solution(steps, h, e0, de0, kp, kd, ki=0.0):
    """The same equation stepped by classical RK4 at ``h``: ``x_{k+1} = R(hA) x_k``."""
    if ki:
        A, x, k = np.array([[0, 1, 0], [0, 0, 1], [-ki, -kp, -kd]]), np.array([0, e0, de0]), 1
    else:
        A, x, k = np.array([[0, 1], [-kp, -kd]]), np.array([e0, de0]), 0
    H = h * A
    R = np.eye(len(A)) + H + H @ H / 2 + H @ H @ H / 6 + H @ H @ H @ H / 24
    out = []
    for _ in range(steps):
        out.append(x[k])
        x = R @ x
    return np.array(out)


def exact_run(functions, params, dt=1e-3):
    r = run_experiment(
        CTC(params=params), EXACT, duration=2.0, integration=Integration(dt=dt), functions=functions
    )
    assert not r.diverged
    return r, r.e, r.dtheta - r.dtheta_d


@pytest.mark.slow
@pytest.mark.parametrize(
    "params", [CTCParams(), CTCParams(Kp=(400.0, 1600.0), Kd=(20.0, 100.0)), PID],
    ids=["defaults", "per-joint", "integral"],
)  # fmt: skip
def test_exact_model_error_follows_the_linear_error_dynamics(functions, params):
    r, e, de = exact_run(functions, params)
    assert np.all(np.abs(e[0]) > 0.06) and np.all(np.abs(de[0]) > 0.1)  # really off the path
    for j in range(2):
        gains = (params.Kp[j], params.Kd[j], params.Ki[j])
        exact = pd_solution(r.t, e[0, j], de[0, j], *gains)
        rk4 = rk4_solution(len(r.t), 1e-3, e[0, j], de[0, j], *gains)
        # Measured at 1 ms: |e - exact| <= 8.3e-10 rad (|e0| = 0.069 rad), and RK4 stepping
        # the linear equation itself reproduces e to <= 7.4e-11 rad (RK4 integrates theta,
        # not e, and the path is not polynomial in t): the loop's e is the RK4 solution of
        # the PD (PID) error equation; margins 2e-10 and 5e-9 rad.
        assert np.abs(e[:, j] - rk4).max() <= 2e-10
        assert np.abs(e[:, j] - exact).max() <= np.abs(rk4 - exact).max() + 2e-10
        assert np.abs(e[:, j] - exact).max() <= 5e-9
        assert abs(e[-1, j]) <= 1e-7  # converged (measured 1e-11 PD, 1.1e-8 with Ki)


@pytest.mark.slow
def test_exact_model_difference_is_fourth_order_in_the_step(functions):
    # Halving the step divides |e - exact| by 2^4 (measured 16.3 and 16.3): RK4's truncation,
    # not a model error (which would not shrink with the step).
    errs = []
    for dt in (1e-3, 5e-4):
        r, e, de = exact_run(functions, CTCParams(), dt)
        ref = np.column_stack([pd_solution(r.t, e[0, j], de[0, j], 900.0, 60.0) for j in range(2)])
        errs.append(np.abs(e - ref).max(axis=0))
    ratio = errs[0] / errs[1]
    assert np.all((ratio > 12) & (ratio < 20)), ratio


def test_exact_model_lyapunov_function_decreases(functions):
    _, e, de = exact_run(functions, CTCParams())
    P = pd_lyapunov_matrix(900.0, 60.0)
    for j in range(2):
        x = np.column_stack([e[:, j], de[:, j]])
        V = 0.5 * np.einsum("ki,ij,kj->k", x, P, x)
        live = V[1:] > 1e-16  # above the RK4 and rounding floor
        assert live.sum() > 500
        assert np.all(np.diff(V)[live] < 0)
        # V_dot = -|x|^2 / 2, by central differences on the 1 ms grid (to 1 % of its peak).
        Vdot = (V[2:] - V[:-2]) / 2e-3
        ref = -0.5 * np.sum(x[1:-1] ** 2, axis=1)
        assert np.abs(Vdot - ref).max() <= 1e-2 * np.abs(ref).max()


def test_nominal_converges_despite_the_model_error(functions):
    # r_hat = 0.9 r: no longer exact, the error settles to a small bound (UUB).
    r = run_experiment(CTC(), "nominal", functions=functions)
    w = tracking_errors(r, windows=WINDOWS)  # the paper's: the late window [3, end] too
    assert not r.diverged and r.t[-1] == pytest.approx(10.0)
    # Measured: transient 7.1e-2 / 6.9e-2 rad (the 1 cm start), steady 1.68e-4 / 1.67e-4 rad,
    # the same after 3 s (no disturbance in nominal), 2.0e-5 m at the end-effector.
    assert max(w["steady"].max_joint_error_rad) <= 3e-4
    assert max(w["disturbed"].max_joint_error_rad) <= 3e-4
    assert w["steady"].max_ee_error_m <= 4e-5
    assert np.all(r.u_sw == 0) and np.all(np.isfinite(r.F_hat))

    # More gain, smaller bound (measured 9.5e-5 rad at omega_n = 40 rad/s); integral action
    # at Ki = 9000 /s^3 removes most of what is left (measured 6.3e-5 rad).
    def steady(params):
        run = run_experiment(CTC(params=params), "nominal", duration=3.0, functions=functions)
        return max(tracking_errors(run)["steady"].max_joint_error_rad)

    stiff = steady(CTCParams(Kp=(1600.0, 1600.0), Kd=(80.0, 80.0)))
    pid = steady(CTCParams(Ki=(9000.0, 9000.0)))
    assert stiff < 0.7 * max(w["steady"].max_joint_error_rad)
    assert pid < 0.7 * max(w["steady"].max_joint_error_rad)


def test_paper_scenario_stays_bounded(functions):
    # Unmodelled friction and the 2 N m step from 3 s: bounded, not small (measured 7.2e-2 rad
    # steady, 2.4e-1 rad after the step; max |u| 3.1 N m).
    r = run_experiment(CTC(), "paper", functions=functions)
    w = tracking_errors(r)
    assert not r.diverged and r.t[-1] == pytest.approx(10.0)
    assert max(w["steady"].max_joint_error_rad) <= 0.1
    assert max(w["disturbed"].max_joint_error_rad) <= 0.35
