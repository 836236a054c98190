"""Every built-in mechanism's reduced dynamics against independent numeric models, to 1e-9.

The symbolic derivation (Lagrangian, Christoffel Coriolis matrix, reduction through
``W = dq/dtheta_a``) is checked against models that share none of it
(``independent_models``): recursive Newton–Euler for the serial arms, and for every
mechanism a maximal-coordinate model whose joints are constraints solved as a KKT system,
with the closure solved by its own Newton iteration. Both sides use the description's
default parameters. Differences are norm-wise relative (``relative_difference``), per state,
and the worst over the states must not exceed ``TOL``.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
import sympy as sp
from independent_models import (
    Mechanism,
    constrained_accelerations,
    numeric_mechanism,
    passive_rates,
    point,
    relative_difference,
    rnea,
    rnea_coriolis,
    rnea_gravity,
    rnea_mass_matrix,
    solve_passive,
    two_link_ik,
    wrap,
)

from fivebar_smc.derivation.description import MechanismDescription, parse_description
from fivebar_smc.derivation.description_files import description_text

TOL = 1e-9
SERIAL = ("two-link-arm", "three-link-arm")
CLOSED = ("four-bar", "five-bar")
#: Vertical-plane variants of the closed chains (the built-ins are horizontal): the
#: built-in's text with a top-level gravity key, so that G_a is exercised with closures.
VERTICAL = {"four-bar-vertical": "four-bar", "five-bar-vertical": "five-bar"}
GRAVITY_KEY = "gravity_m_s2 = [0.0, -9.81]\n"
N_SERIAL_STATES, N_CLOSED_STATES = 30, 20
#: The five-bar's states: end-effector within this disc, far from its singularities (m).
FIVE_BAR_CENTRE, FIVE_BAR_RADIUS = np.array([0.066, 0.17]), 0.05


# --------------------------------------------------------------------------- the derivation
@dataclass(frozen=True)
class Derived:
    """One mechanism: its description, its independent numbers, and the derivation's reduced
    dynamics as numeric functions at the defaults."""

    description: MechanismDescription
    mech: Mechanism
    M_a: Callable[[np.ndarray], np.ndarray]  # q -> (n_a, n_a)
    C_a: Callable[[np.ndarray, np.ndarray], np.ndarray]  # q, dtheta_a -> (n_a, n_a)
    G_a: Callable[[np.ndarray], np.ndarray]  # q -> (n_a,)
    W: Callable[[np.ndarray], np.ndarray]  # q -> (n, n_a)
    phi: Callable[[np.ndarray], np.ndarray]  # q -> (2 n_closures,)

    def accelerations(self, q: np.ndarray, dtheta_a: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The derivation's ``theta_a'' = M_a^{-1} (tau - C_a theta_a' - G_a)`` (rad/s²)."""
        rhs = tau - self.C_a(q, dtheta_a) @ dtheta_a - self.G_a(q)
        return np.linalg.solve(self.M_a(q), rhs)


@functools.cache
def derived(name: str) -> Derived:
    """A built-in (or a ``VERTICAL`` variant) derived once per test session."""
    if name in VERTICAL:
        text, _ = description_text(VERTICAL[name])
        d = parse_description(GRAVITY_KEY + text, name)
    else:
        d = parse_description(*description_text(name))
    L = d.linkage.derive()
    p = [d.defaults[s.name] for s in L.parameters]
    args = (list(L.q), list(L.dtheta_a), list(L.parameters))

    no_rates = np.zeros(len(L.dtheta_a))  # for the expressions in q alone

    def numeric(expr: sp.Matrix) -> Callable:
        f = sp.lambdify(args, expr, "numpy")
        return lambda q, dtheta_a=no_rates: np.asarray(f(q, dtheta_a, p), dtype=float)

    M_a, C_a, G_a, W, phi = (numeric(e) for e in (L.M_a, L.C_a, L.G_a, L.W, L.phi))
    return Derived(
        description=d,
        mech=numeric_mechanism(d),
        M_a=lambda q: M_a(q),
        C_a=C_a,
        G_a=lambda q: G_a(q).ravel(),
        W=lambda q: W(q),
        phi=lambda q: phi(q).ravel(),
    )


# --------------------------------------------------------------------------- states
@dataclass(frozen=True)
class State:
    """An assembled state: all coordinates (rad), all rates (rad/s) and actuator torques
    (N m), plus, for the five-bar, the passive angles its inverse kinematics gave (rad)."""

    q: np.ndarray
    qd: np.ndarray
    tau: np.ndarray
    expected_passive: np.ndarray | None = None


def _actuated_angles(name: str, mech: Mechanism, rng: np.random.Generator) -> tuple:
    """Random reachable, non-singular actuated angles, and the passive angles expected."""
    if name == "four-bar":
        # Grashof crank-rocker: every crank angle assembles, the transmission angle stays
        # within about [55, 100] degrees, so no state is near a singularity.
        return np.array([rng.uniform(-np.pi, np.pi)]), None
    if name == "five-bar":
        rho, angle = FIVE_BAR_RADIUS * np.sqrt(rng.uniform()), rng.uniform(-np.pi, np.pi)
        target = FIVE_BAR_CENTRE + rho * np.array([np.cos(angle), np.sin(angle)])
        seed = derived(name).description.ik_seed  # elbows out: nearest the seed's angles
        angles = []
        for chain, s in zip(mech.chains, seed, strict=True):
            (b1, b2) = chain.bars
            options = [two_link_ik(chain.base, b1.length, b2.length, target, e) for e in (1, -1)]
            angles.append(min(options, key=lambda o: abs(wrap(o[0] - s))))
        return np.array([angles[0][0], angles[1][0]]), np.array([angles[0][1], angles[1][1]])
    raise KeyError(name)


@functools.cache
def closed_states(name: str) -> tuple[State, ...]:
    """``N_CLOSED_STATES`` assembled states of a closed chain (its geometry, so that the
    vertical variant shares its twin's states); passive angles and rates from the independent
    closure solution."""
    mech = derived(name).mech
    rng = np.random.default_rng(sum(map(ord, name)))
    states = []
    for _ in range(N_CLOSED_STATES):
        theta_a, expected = _actuated_angles(name, mech, rng)
        q = solve_passive(mech, theta_a)
        dtheta_a = rng.uniform(-2.0, 2.0, len(theta_a))
        states.append(
            State(
                q, passive_rates(mech, q, dtheta_a), rng.uniform(-0.5, 0.5, len(theta_a)), expected
            )
        )
    return tuple(states)


def serial_states(name: str) -> list[State]:
    """``N_SERIAL_STATES`` random states of a serial arm (any angles, rates up to 3 rad/s)."""
    n = derived(name).mech.n
    rng = np.random.default_rng(sum(map(ord, name)))
    return [
        State(rng.uniform(-np.pi, np.pi, n), rng.uniform(-3.0, 3.0, n), rng.uniform(-2.0, 2.0, n))
        for _ in range(N_SERIAL_STATES)
    ]


# --------------------------------------------------------------------------- measured figures
def serial_differences(name: str) -> dict[str, float]:
    """Worst relative differences over the states, RNEA vs the derivation: ``M`` (M_a),
    ``Cqd`` (C_a qd), ``G`` (G_a), ``bias`` (C_a qd + G_a from RNEA(q, qd, 0))."""
    D = derived(name)
    (chain,) = D.mech.chains
    worst = dict.fromkeys(("M", "Cqd", "G", "bias"), 0.0)
    for s in serial_states(name):
        figures = {
            "M": (D.M_a(s.q), rnea_mass_matrix(chain, s.q)),
            "Cqd": (D.C_a(s.q, s.qd) @ s.qd, rnea_coriolis(chain, s.q, s.qd)),
            "G": (D.G_a(s.q), rnea_gravity(chain, s.q, D.mech.gravity)),
            "bias": (
                D.C_a(s.q, s.qd) @ s.qd + D.G_a(s.q),
                rnea(chain, s.q, s.qd, np.zeros_like(s.q), D.mech.gravity),
            ),
        }
        for k, (a, b) in figures.items():
            worst[k] = max(worst[k], relative_difference(a, b))
    return worst


def constrained_difference(name: str, mech: Mechanism | None = None) -> float:
    """Worst relative difference of the actuated accelerations over the states, the
    maximal-coordinate model (``mech``, default the description's numbers) vs the
    derivation."""
    D = derived(name)
    mech = D.mech if mech is None else mech
    act = list(mech.actuated)
    if name in SERIAL:
        states = serial_states(name)
    else:
        states = closed_states(VERTICAL.get(name, name))
    worst = 0.0
    for s in states:
        independent = constrained_accelerations(mech, s.q, s.qd, s.tau)[act]
        worst = max(worst, relative_difference(D.accelerations(s.q, s.qd[act], s.tau), independent))
    return worst


# --------------------------------------------------------------------------- tests: serial arms
@pytest.mark.parametrize("name", SERIAL)
def test_serial_arm_matches_recursive_newton_euler(name):
    worst = serial_differences(name)
    assert max(worst.values()) <= TOL, worst


def test_two_link_gravity_matches_the_textbook():
    # Spong, Hutchinson & Vidyasagar, relative angles, gravity (0, -g):
    #   G1 = (m1 r1 + m2 l1) g cos q1 + m2 r2 g cos(q1 + q2),  G2 = m2 r2 g cos(q1 + q2).
    D = derived("two-link-arm")
    v = D.description.defaults
    m1, m2, l1, r1, r2, g = (v[k] for k in ("m1", "m2", "l1", "r1", "r2", "g"))
    (chain,) = D.mech.chains
    worst_linkage = worst_rnea = 0.0
    for s in serial_states("two-link-arm"):
        q1, q2 = s.q
        book = np.array(
            [
                (m1 * r1 + m2 * l1) * g * np.cos(q1) + m2 * r2 * g * np.cos(q1 + q2),
                m2 * r2 * g * np.cos(q1 + q2),
            ]
        )
        worst_linkage = max(worst_linkage, relative_difference(D.G_a(s.q), book))
        worst_rnea = max(
            worst_rnea, relative_difference(rnea_gravity(chain, s.q, D.mech.gravity), book)
        )
    assert worst_linkage <= TOL and worst_rnea <= TOL, (worst_linkage, worst_rnea)


@pytest.mark.parametrize("name", SERIAL)
def test_the_two_independent_models_agree_on_serial_arms(name):
    # RNEA and the KKT model share no code beyond the bars' numbers: their agreement is what
    # makes either a reference.
    mech = derived(name).mech
    (chain,) = mech.chains
    worst = 0.0
    for s in serial_states(name):
        M = rnea_mass_matrix(chain, s.q)
        bias = rnea(chain, s.q, s.qd, np.zeros_like(s.q), mech.gravity)
        worst = max(
            worst,
            relative_difference(
                np.linalg.solve(M, s.tau - bias), constrained_accelerations(mech, s.q, s.qd, s.tau)
            ),
        )
    assert worst <= TOL, worst


# --------------------------------------------------------------------------- tests: closed chains
@pytest.mark.parametrize("name", CLOSED)
def test_closure_solution_lies_on_the_named_branch(name):
    # The independent assembly must be the derivation's mechanism and its working mode:
    # the derivation's closure residual vanishes there, its W maps actuated rates to the
    # passive rates of the constraint velocity equation, and the five-bar's assembly is the
    # elbows-out inverse kinematics' (the four-bar's C lies above the ground line).
    D = derived(name)
    act, pas = list(D.mech.actuated), list(D.mech.passive)
    worst_phi = worst_rates = worst_angles = 0.0
    for s in closed_states(name):
        worst_phi = max(worst_phi, float(np.max(np.abs(D.phi(s.q)))))
        worst_rates = max(worst_rates, relative_difference(D.W(s.q) @ s.qd[act], s.qd))
        if s.expected_passive is not None:
            worst_angles = max(
                worst_angles, float(np.max(np.abs(wrap(s.q[pas] - s.expected_passive))))
            )
        else:
            assert point(D.mech, s.q, D.description.end_effector)[1] > 0
    assert worst_phi <= 1e-12 and worst_rates <= TOL and worst_angles <= 1e-9, (
        worst_phi,
        worst_rates,
        worst_angles,
    )


@pytest.mark.parametrize("name", [*CLOSED, *VERTICAL, *SERIAL])
def test_reduced_dynamics_match_the_constrained_model(name):
    worst = constrained_difference(name)
    assert worst <= TOL, worst


@pytest.mark.parametrize("name", VERTICAL)
def test_vertical_variants_exercise_gravity(name):
    # The vertical check must not pass on dynamics gravity leaves unchanged: its
    # accelerations differ from its horizontal twin's by far more than TOL.
    vertical, horizontal = derived(name), derived(VERTICAL[name])
    act = list(vertical.mech.actuated)
    assert np.linalg.norm(vertical.mech.gravity) > 9
    smallest = min(
        relative_difference(
            vertical.accelerations(s.q, s.qd[act], s.tau),
            horizontal.accelerations(s.q, s.qd[act], s.tau),
        )
        for s in closed_states(VERTICAL[name])
    )
    assert smallest > 1e-3, smallest


@pytest.mark.parametrize(
    ("name", "bar", "field"),
    [
        ("four-bar", "BC", "mass"),
        ("five-bar", "12", "com"),
        ("five-bar-vertical", "22", "com"),
        ("three-link-arm", "3", "inertia"),
    ],
)
def test_the_cross_check_sees_a_one_ppm_error(name, bar, field):
    # One part per million in one bar's number must show through the tolerance: the check
    # is sharp enough to see an error far smaller than any a wrong term would make.
    mech = derived(name).mech
    (value,) = [getattr(b, field) for b in mech.bars if b.name == bar]
    wrong = mech.with_bar(bar, **{field: value * (1 + 1e-6)})
    assert constrained_difference(name, wrong) > 10 * TOL
