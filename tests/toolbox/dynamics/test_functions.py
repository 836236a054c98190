"""The generated CasADi functions of the five-bar: properties and independent checks."""

from __future__ import annotations

import numpy as np
import pytest

from fivebar_smc.toolbox.dynamics.checks import (
    TOLERANCES,
    backend_check,
    energy_check,
    kinematics_check,
    mass_matrix_check,
    skew_symmetry_check,
)
from fivebar_smc.toolbox.dynamics.model import SINGULARITY_TOLERANCE, FiveBarModel
from fivebar_smc.toolbox.dynamics.parameters import FiveBarParameters
from fivebar_smc.toolbox.dynamics.signatures import SIGNATURES
from fivebar_smc.toolbox.errors import (
    InputError,
    SingularConfigurationError,
    UnreachableConfigurationError,
)


def test_every_documented_function_exists_with_named_io(functions):
    assert set(functions) == set(SIGNATURES)
    for name, fn in functions.items():
        ins, outs, _ = SIGNATURES[name]
        assert [fn.name_in(i) for i in range(fn.n_in())] == [
            s.split("[")[0] for s in ins.split(", ")
        ]
        assert [fn.name_out(i) for i in range(fn.n_out())] == [
            s.split("[")[0] for s in outs.split(", ")
        ]


@pytest.mark.parametrize("scale", [1.0, 0.9])
def test_mass_matrix_symmetric_positive_definite_over_the_workspace(functions, params, scale):
    figures = mass_matrix_check(functions, params.with_com_scale(scale).vector())
    assert figures["points"] > 4000  # the grid really covered the workspace
    assert figures["min_eigenvalue"] > 0, figures
    assert figures["max_asymmetry"] <= TOLERANCES["symmetry"], figures


def test_mass_matrix_is_about_0_02_on_the_paper_circle(model):
    # DESIGN §4: "M_a ≈ 0.02 kg m² along the path".
    M = model.M_a(model.ik([0.066, 0.17]))
    assert 0.015 < M[0, 0] < 0.025 and 0.015 < M[1, 1] < 0.025


def test_M_dot_minus_2C_is_skew_symmetric(functions, p, states):
    figures = skew_symmetry_check(functions, p, states)
    assert figures["max_abs_M_dot"] > 1e-3  # the test is not vacuous: M_a does change
    assert figures["max_abs_symmetric_part"] <= TOLERANCES["skew_symmetry"], figures


def test_kinetic_energy_is_conserved_in_free_motion(functions, p):
    figures = energy_check(functions, p, duration=2.0)
    assert figures["joint_travel_rad"] > 0.1  # it moved
    assert figures["min_singularity_measure"] > SINGULARITY_TOLERANCE  # in the regular workspace
    assert figures["max_relative_drift"] <= TOLERANCES["energy_drift"], figures


def test_energy_check_detects_a_wrong_coriolis_matrix(functions, p):
    # A forward dynamics that drops C_a must fail the same check: the check can fail.
    import casadi as ca

    th, dth, tau, f, ps = (
        ca.SX.sym(n, k) for n, k in (("t", 2), ("d", 2), ("u", 2), ("f", 2), ("p", 17))
    )
    wrong = ca.Function(
        "forward_dynamics", [th, dth, tau, f, ps], [ca.solve(functions["M_a"](th, ps), tau - f)]
    )
    broken = dict(functions, forward_dynamics=wrong)
    assert energy_check(broken, p, duration=2.0)["max_relative_drift"] > 1e-4


def test_loop_closure_and_ik_fk_round_trip(functions, p, states):
    figures = kinematics_check(functions, p, states)
    assert figures["max_loop_closure_m"] <= TOLERANCES["loop_closure"], figures
    assert figures["max_ik_fk_error_rad"] <= TOLERANCES["ik_fk"], figures


def test_ik_returns_the_elbows_out_working_mode(model):
    theta = model.ik([0.066, 0.17])
    P = model.fk(theta)
    b1 = 0.102 * np.array([np.cos(theta[0]), np.sin(theta[0])])
    b2 = np.array([0.132, 0]) + 0.102 * np.array([np.cos(theta[1]), np.sin(theta[1])])

    def cross(u, v):
        return u[0] * v[1] - u[1] * v[0]

    assert cross(P - 0, b1) > 0  # B1 left of A1 -> P
    assert cross(P - np.array([0.132, 0]), b2 - np.array([0.132, 0])) < 0  # B2 right of A2 -> P
    assert cross(b2 - b1, P - b1) > 0  # P above B1 B2


def test_sympy_and_casadi_backends_agree(functions, p, states, linkage, kinematics):
    figures = backend_check(functions, p, states, linkage, kinematics)
    assert figures["sympy_vs_casadi"] <= TOLERANCES["sympy_vs_casadi"], figures


def test_forward_dynamics_satisfies_the_equation_of_motion(functions, p, states):
    for th, dth, tau in zip(states.theta[:50], states.dtheta[:50], states.tau[:50], strict=True):
        f = np.array([0.3, -0.1])
        dd = np.array(functions["forward_dynamics"](th, dth, tau, f, p)).ravel()
        M, C = (np.array(x) for x in functions["mass_coriolis"](th, dth, p))
        np.testing.assert_allclose(M @ dd + C @ dth, tau - f, atol=1e-13)


def test_jacobian_matches_finite_differences_of_fk(functions, p, states):
    h = 1e-7
    for th in states.theta[:30]:
        J = np.array(functions["jacobian"](th, p))
        fd = np.column_stack(
            [
                (
                    np.array(functions["fk"](th + h * e, p)[0])
                    - np.array(functions["fk"](th - h * e, p)[0])
                ).ravel()
                / (2 * h)
                for e in np.eye(2)
            ]
        )
        np.testing.assert_allclose(J, fd, rtol=1e-6, atol=1e-9)


def test_paper_circle_is_far_from_both_singularities(functions, p):
    # DESIGN §4: the circle of centre (l0/2, 0.17), radius 0.03, stays far from both.
    a = np.linspace(0, 2 * np.pi, 73)
    pts = np.stack([0.066 + 0.03 * np.cos(a), 0.17 + 0.03 * np.sin(a)])
    theta = np.array(functions["ik"].map(73)(pts, p))
    t1, t2 = (np.array(v).ravel() for v in functions["singularity"].map(73)(theta, p))
    assert min(t1.min(), t2.min()) > 0.5
    conds = [np.linalg.cond(np.array(functions["jacobian"](theta[:, k], p))) for k in range(73)]
    assert max(conds) < 2.0


def test_singularity_measures_are_the_sines_of_the_angle_differences(functions, p):
    # The measures come from the passive directions (no atan2); against the passive angles
    # fk gives by atan2, on configurations across the workspace.
    rng = np.random.default_rng(5)
    theta = rng.uniform(-np.pi, 2 * np.pi, (2, 400))  # across and beyond the workspace
    passive = np.array(functions["fk"].map(400)(theta, p)[1])
    t1, t2 = (np.array(v).ravel() for v in functions["singularity"].map(400)(theta, p))
    want1 = np.minimum(np.abs(np.sin(passive[0] - theta[0])), np.abs(np.sin(passive[1] - theta[1])))
    want2 = np.abs(np.sin(passive[0] - passive[1]))
    ok = np.isfinite(want1) & np.isfinite(want2)
    assert ok.sum() > 100 and want2[ok].min() < 0.1 and want1[ok].min() < 0.1  # near both kinds
    np.testing.assert_allclose(t1[ok], want1[ok], rtol=0, atol=1e-14)
    np.testing.assert_allclose(t2[ok], want2[ok], rtol=0, atol=1e-14)


def test_type1_singularity_at_full_reach_is_refused(model):
    reach = 0.102 + 0.18
    y = np.sqrt(reach**2 - 0.066**2)
    with pytest.raises(SingularConfigurationError, match="type-1"):
        model.ik([0.066, y - 1e-9])
    with pytest.raises(UnreachableConfigurationError, match="outside the workspace"):
        model.ik([0.066, 0.4])


def test_type2_singularity_with_the_elbows_together_is_refused(model):
    # B1 = B2 at (l0/2, h): the distal links can only fold onto each other.
    h = np.sqrt(0.102**2 - 0.066**2)
    theta = np.array([np.arctan2(h, 0.066), np.arctan2(h, -0.066)])
    with pytest.raises(SingularConfigurationError):
        model.check_configuration(theta + 1e-4)


def test_distal_links_that_cannot_meet_are_unreachable(functions):
    model = FiveBarModel(FiveBarParameters(l0=0.5), functions)
    with pytest.raises(UnreachableConfigurationError, match="cannot meet"):
        model.check_configuration([np.pi, 0.0])


@pytest.mark.parametrize("bad", [[1.0], [1.0, 2.0, 3.0], [np.nan, 1.0], [1.0, np.inf], "ab"])
def test_bad_vectors_are_input_errors(model, bad):
    with pytest.raises(InputError, match="theta="):
        model.check_configuration(bad)


def test_dynamics_contract_values(model):
    theta = model.ik([0.066, 0.17])
    out = model.dynamics(theta, [0.5, -0.2])
    assert set(out) == {"theta", "dtheta", "P", "M", "C", "G", "passive"}
    assert out["G"] == [0.0, 0.0]  # the horizontal plane
    np.testing.assert_allclose(out["P"], [0.066, 0.17], atol=1e-14)
    assert np.array(out["M"]).shape == (2, 2) and np.array(out["C"]).shape == (2, 2)
