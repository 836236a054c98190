"""The symbolic derivation: staging, construction errors, textbook and finite-difference checks."""

from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from fivebar_smc.derivation.linkage import Chain, Link, NotDerivedError, PlanarLinkage
from fivebar_smc.derivation.models import five_bar, two_link_arm, two_link_textbook
from fivebar_smc.toolbox.dynamics.checks import TOLERANCES, two_link_check


def test_results_refuse_to_answer_before_derive():
    linkage = five_bar()
    for name in ("M", "C", "W", "W_dot", "M_a", "C_a", "phi", "Phi_q", "lagrangian"):
        with pytest.raises(NotDerivedError):
            getattr(linkage, name)


def test_construction_errors_name_the_problem():
    a = sp.Symbol("a", positive=True)
    link = Link("1", a, a / 2, a, a)
    chain = Chain("c", (0, 0), (link,))
    with pytest.raises(ValueError, match="unknown point 'nope'"):
        PlanarLinkage([chain], closures=[("c", "nope")], actuated=["1"])
    with pytest.raises(ValueError, match="passive coordinates must equal"):
        PlanarLinkage([chain], actuated=[])
    with pytest.raises(ValueError, match="not links"):
        PlanarLinkage([chain], actuated=["9"])
    with pytest.raises(ValueError, match="angles='polar'"):
        Chain("c", (0, 0), (link,), angles="polar")


def test_two_link_arm_matches_textbook_symbolically():
    arm = two_link_arm().derive()
    M, C = two_link_textbook()
    assert sp.simplify(arm.M_a - M) == sp.zeros(2, 2)
    assert sp.simplify(arm.C_a - C) == sp.zeros(2, 2)
    # Without closures the machinery must reduce to the identity map.
    assert arm.W == sp.eye(2)
    assert arm.W_dot == sp.zeros(2, 2)


def test_two_link_arm_matches_textbook_numerically_through_casadi():
    figures = two_link_check(n=50)
    assert figures["symbolically_equal"]
    assert figures["max_relative_difference"] <= TOLERANCES["two_link"], figures


def test_five_bar_mass_matrix_is_symbolically_symmetric(linkage):
    assert sp.expand(linkage.M - linkage.M.T) == sp.zeros(4, 4)


def _numeric(linkage, kinematics, p):
    q, params = list(linkage.q), list(linkage.parameters)
    passive = sp.lambdify([*kinematics.theta_a, *params], list(kinematics.passive))
    W = sp.lambdify([*q, *params], linkage.W)
    W_dot = sp.lambdify([*q, *linkage.dtheta_a, *params], linkage.W_dot)
    Phi_q = sp.lambdify([*q, *params], linkage.Phi_q)

    def q_of(theta):
        pas = passive(*theta, *p)
        return np.array([theta[0], pas[0], theta[1], pas[1]])

    return q_of, W, W_dot, Phi_q


def test_W_lies_in_the_null_space_of_the_constraint_jacobian(linkage, kinematics, p, states):
    q_of, W, _, Phi_q = _numeric(linkage, kinematics, p)
    worst = max(
        np.abs(np.asarray(Phi_q(*q_of(th), *p)) @ np.asarray(W(*q_of(th), *p))).max()
        for th in states.theta[:50]
    )
    assert worst < 1e-14


def test_W_maps_actuated_rates_to_finite_difference_passive_rates(linkage, kinematics, p, states):
    q_of, W, _, _ = _numeric(linkage, kinematics, p)
    h = 1e-6
    for th, dth in zip(states.theta[:30], states.dtheta[:30], strict=True):
        fd = (q_of(th + h * dth) - q_of(th - h * dth)) / (2 * h)
        exact = np.asarray(W(*q_of(th), *p)) @ dth
        np.testing.assert_allclose(exact, fd, rtol=1e-7, atol=1e-8)


def test_W_dot_matches_central_differences_along_the_motion(linkage, kinematics, p, states):
    q_of, W, W_dot, _ = _numeric(linkage, kinematics, p)
    h = 1e-6
    for th, dth in zip(states.theta[:30], states.dtheta[:30], strict=True):
        fd = (np.asarray(W(*q_of(th + h * dth), *p)) - np.asarray(W(*q_of(th - h * dth), *p))) / (
            2 * h
        )
        exact = np.asarray(W_dot(*q_of(th), *dth, *p))
        np.testing.assert_allclose(exact, fd, rtol=1e-6, atol=1e-7)


def test_skew_symmetry_with_finite_difference_M_dot(functions, p, states):
    # Independent of CasADi's AD: M_a_dot by central differences along dtheta.
    h = 1e-6
    worst = 0.0
    for th, dth in zip(states.theta[:50], states.dtheta[:50], strict=True):
        Md = (
            np.array(functions["M_a"](th + h * dth, p))
            - np.array(functions["M_a"](th - h * dth, p))
        ) / (2 * h)
        N = Md - 2 * np.array(functions["C_a"](th, dth, p))
        worst = max(worst, np.abs(N + N.T).max())
    assert worst < 1e-8  # finite-difference truncation ~ h^2 |M'''| and rounding ~ eps/h


def test_derived_matrices_are_read_only(linkage):
    # An assignment into a derived matrix would corrupt every later stage silently.
    for name in ("M", "C", "Phi_q", "W", "W_dot", "M_a", "C_a"):
        m = getattr(linkage, name)
        assert isinstance(m, sp.ImmutableMatrix), name
        with pytest.raises(TypeError):
            m[0, 0] = 0
