"""The super-twisting law against its equations, its parameter checks, its stability
statement, and the closed loop it makes on ``nominal`` (converging, continuous u).

The reference is written from the module docstring's (STA-1)-(STA-4) in NumPy,
independently of the CasADi implementation.
"""

from __future__ import annotations

import numpy as np
import pytest
from laws import evaluate

from fivebar_smc.analysis.chatter import chattering
from fivebar_smc.analysis.tracking import tracking_errors
from fivebar_smc.toolbox.app.reproduction.claims import CONTINUITY_RATIO
from fivebar_smc.toolbox.controllers.sta import STA, STAParams
from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.sim.experiment import run_experiment
from fivebar_smc.toolbox.sim.integration import Integration
from fivebar_smc.toolbox.sim.scenario import BUILTIN
from fivebar_smc.toolbox.storage.records import from_record, to_record

#: Gains that differ per joint, so a mix-up of joints shows.
GAINS = STAParams(lam=(8.0, 12.0), k1=(30.0, 55.0), k2=(700.0, 1300.0), w0=(0.3, -0.2))


def sig(x, mu):
    return np.sign(x) * np.abs(x) ** mu


def model_terms(functions, theta, dtheta):
    """The controllers' model: M_hat (= Q^-1) and F = -M_hat^-1 C_hat dtheta."""
    M, C = (
        np.array(x)
        for x in functions["mass_coriolis"](
            theta, dtheta, BUILTIN["paper"].estimated_plant().vector()
        )
    )
    return M, -np.linalg.solve(M, C @ dtheta)


# ------------------------------------------------------------------------------ the law
@pytest.mark.parametrize("gains", [STAParams(), GAINS], ids=["defaults", "per-joint"])
def test_law_matches_its_equations(functions, states, model, gains):
    rng = np.random.default_rng(7)
    ctrl = STA(params=gains)
    lam, k1, k2 = (np.array(getattr(gains, k)) for k in ("lam", "k1", "k2"))
    for k in range(24):
        theta, dtheta = states.theta[k], states.dtheta[k]
        v = {
            "theta": theta, "dtheta": dtheta, "theta_d": theta + rng.uniform(-0.05, 0.05, 2),
            "dtheta_d": dtheta + rng.uniform(-1, 1, 2), "ddtheta_d": rng.uniform(-3, 3, 2),
            "ddtheta": rng.uniform(-5, 5, 2), "z": rng.uniform(-2, 2, 2),
        }  # fmt: skip
        if k % 6 == 0:  # on the surface: sgn(s) = 0 and |s|^(1/2) at 0
            v["dtheta_d"] = dtheta + lam * (theta - v["theta_d"])
        u, zdot, sigs = evaluate(ctrl, model, v)
        w = v["z"]
        e, de = theta - v["theta_d"], dtheta - v["dtheta_d"]
        s = de + lam * e  # (STA-1)
        acc = v["ddtheta_d"] - lam * de - k1 * sig(s, 0.5) + w  # (STA-2)
        M_hat, F = model_terms(functions, theta, dtheta)
        np.testing.assert_allclose(u, M_hat @ (acc - F), rtol=1e-12, atol=1e-14)  # (STA-4)
        np.testing.assert_allclose(zdot, -k2 * np.sign(s), rtol=1e-15)  # (STA-3)
        np.testing.assert_allclose(sigs["s"], s, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(sigs["u_sw"], k1 * sig(s, 0.5) - w, rtol=1e-12, atol=1e-14)
        np.testing.assert_allclose(sigs["F_hat"], F, rtol=1e-12, atol=1e-14)
        # On the model itself (x_ddot = F + M_hat^-1 u) the sliding variable obeys the STA.
        s_dot = F + np.linalg.solve(M_hat, u) - v["ddtheta_d"] + lam * de
        np.testing.assert_allclose(s_dot, -k1 * sig(s, 0.5) + w, rtol=1e-9, atol=1e-9)


def test_identity_states_and_records():
    ctrl = STA(params=GAINS)
    assert (ctrl.name, ctrl.surface, ctrl.lyapunov_varpi) == ("sta", None, None)
    assert ctrl.state_sizes(2) == {"w": 2}
    np.testing.assert_array_equal(ctrl.initial_state(2), [0.3, -0.2])
    np.testing.assert_array_equal(STA().initial_state(2), [0.0, 0.0])
    assert hash(ctrl) == hash(STA(params=GAINS))  # built loops are cached by the controller
    assert from_record(STAParams, to_record(GAINS)) == GAINS
    assert STAParams(k1=[50.0, 50.0]) == STAParams()  # a list is taken as the tuple


# --------------------------------------------------------------------------- validation
@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"lam": (0.0, 10.0)}, r"sta: lam=\(0.0, 10.0\): must be a finite number > 0"),
        ({"k1": (50.0, -1.0)}, r"sta: k1=\(50.0, -1.0\)"),
        ({"k2": (float("nan"), 1000.0)}, r"sta: k2=\(nan, 1000.0\)"),
        ({"k2": (float("inf"), 1000.0)}, r"sta: k2=\(inf, 1000.0\)"),
        ({"k1": (True, 50.0)}, r"sta: k1=\(True, 50.0\)"),
        ({"k1": 50.0}, r"sta: k1=50.0: needs a sequence of numbers, one per joint"),
        ({"w0": (0.0, float("nan"))}, r"sta: w0=\(0.0, nan\): must be finite numbers"),
    ],
)
def test_uncomputable_parameters_are_errors(kwargs, match):
    with pytest.raises(InputError, match=match):
        STAParams(**kwargs)


@pytest.mark.parametrize("key", ["lam", "k1", "k2", "w0"])
def test_wrong_vector_length_is_an_error(key):
    ctrl = STA(params=STAParams(**{key: (1.0, 2.0, 3.0)}))
    with pytest.raises(InputError, match=rf"sta: {key}=\(1.0, 2.0, 3.0\): needs 2 numbers"):
        ctrl.state_sizes(2)
    with pytest.raises(InputError, match=rf"{key}=.*needs 2 numbers"):
        ctrl.initial_state(2)


# ------------------------------------------------------------------- stability statement
def lyapunov_Q(k1, k2, omega):
    """``Q = -(A^T P + P A)`` of the module docstring at the perturbation rate omega."""
    P = 0.5 * np.array([[4 * k2 + k1**2, -k1], [-k1, 2.0]])
    A = np.array([[-k1 / 2, 0.5], [-(k2 - omega), 0.0]])
    return -(A.T @ P + P @ A)


def certified(k1, k2, L):
    """Whether V = zeta^T P zeta decreases for every |Delta_dot| <= L."""
    return all(np.linalg.eigvalsh(lyapunov_Q(k1, k2, om)).min() > 0 for om in (-L, L))


def levant(k1, k2, L):
    return k2 > L and k1**2 >= 4 * L * (k2 + L) / (k2 - L)


def moreno_osorio(k1, k2, L, delta1=0.0):
    return k1 > 2 * delta1 and k2 > k1 * (5 * delta1 * k1 + 6 * L + 4 * (delta1 + L / k1) ** 2) / (
        2 * (k1 - 2 * delta1)
    )


def test_the_stated_lyapunov_conditions():
    rng = np.random.default_rng(3)
    P = 0.5 * np.array([[4 * 3.0 + 2.0**2, -2.0], [-2.0, 2.0]])
    z = rng.normal(size=(100, 2))
    V = np.einsum("ki,ij,kj->k", z, P, z)
    s, x = np.sign(z[:, 0]) * z[:, 0] ** 2, z[:, 1]  # zeta = (|s|^(1/2) sgn(s), x)
    np.testing.assert_allclose(
        V, 2 * 3.0 * np.abs(s) + x**2 / 2 + (2.0 * sig(s, 0.5) - x) ** 2 / 2, rtol=1e-12
    )
    for _ in range(2000):
        L, k1 = rng.uniform(0.1, 500), rng.uniform(0.5, 200)
        exact = L + 2 * L**2 / k1**2
        # Q > 0 for all |omega| <= L exactly when k2 > L + 2 L^2 / k1^2.
        assert certified(k1, exact * 1.001, L) and not certified(k1, exact * 0.999, L)
        # Either published condition implies it.
        for k2 in rng.uniform(L, 10 * L, 5):
            if levant(k1, k2, L) or moreno_osorio(k1, k2, L):
                assert certified(k1, k2, L)
    # Moreno & Osorio's condition with delta1 > 0 (rho1 = omega1 zeta_1) is sufficient too.
    for _ in range(500):
        d1, L = rng.uniform(0, 5), rng.uniform(0.1, 100)
        k1 = 2 * d1 + rng.uniform(0.1, 50)
        k2 = 1.001 * k1 * (5 * d1 * k1 + 6 * L + 4 * (d1 + L / k1) ** 2) / (2 * (k1 - 2 * d1))
        P = 0.5 * np.array([[4 * k2 + k1**2, -k1], [-k1, 2.0]])
        for o1 in (-d1, d1):
            for o2 in (-L, L):
                A = np.array([[-(k1 - o1) / 2, 0.5], [-(k2 - o2), 0.0]])
                assert np.linalg.eigvalsh(A.T @ P + P @ A).max() < 0


def test_defaults_meet_both_conditions_for_their_design_rate():
    p, L = STAParams(), 250.0
    for k1, k2 in zip(p.k1, p.k2, strict=True):
        assert levant(k1, k2, L) and moreno_osorio(k1, k2, L) and certified(k1, k2, L)
        assert not moreno_osorio(k1, k2, 1.5 * L)  # and not with much margin beyond it


# -------------------------------------------------------------------------- closed loop
@pytest.fixture(scope="module")
def nominal_runs(functions):
    """The default STA on ``nominal`` for 3 s at the 1 ms step and at half of it."""
    return {
        dt: run_experiment(
            STA(), "nominal", duration=3.0, integration=Integration(dt=dt), functions=functions
        )
        for dt in (1e-3, 5e-4)
    }


def test_converges_on_nominal(nominal_runs):
    r = nominal_runs[1e-3]
    assert not r.diverged and r.varpi is None and r.controller == "sta"
    errs = tracking_errors(r, windows={"start": (0.0, 0.2), "steady": (1.0, 3.0)})
    start, steady = max(errs["start"].max_joint_error_rad), max(errs["steady"].max_joint_error_rad)
    # Measured: 0.072 rad (the start, 1 cm off the circle) and 6.2e-6 rad in [1, 3) s.
    assert start > 0.05
    assert steady < 1e-4 and steady < 1e-3 * start
    assert errs["steady"].max_ee_error_m < 1e-5  # measured 1.0e-6 m
    assert np.all(np.isfinite(r.u_sw)) and np.all(np.isfinite(r.F_hat))
    assert np.all(np.isnan(r.Pi_hat))  # the law has no adaptive gain


def test_control_is_continuous(nominal_runs):
    # Halving the step about halves the largest step-to-step change of a continuous u
    # (measured x0.58); a switching u keeps its jump (x1, RBFNN-SMC x0.98 in the report).
    window = (1.0, 3.0)
    jump = {dt: max(chattering(r, window=window).max_step_jump) for dt, r in nominal_runs.items()}
    ratio = jump[5e-4] / jump[1e-3]
    assert 0.35 < ratio < CONTINUITY_RATIO
    assert jump[1e-3] < 0.05  # N m per 1 ms step; measured 0.023
