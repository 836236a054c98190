"""Named CasADi functions generated from the symbolic derivation.

Every function takes the physical parameter vector ``p`` last; for the five-bar
its order is ``fivebar_smc.derivation.models.FIVE_BAR_PARAMETER_NAMES`` (see
:meth:`fivebar_smc.toolbox.dynamics.parameters.FiveBarParameters.vector`). Angles are absolute, in
radians, counter-clockwise from +x; ``theta = (theta11, theta21)`` are the
actuated base joints. :data:`~fivebar_smc.toolbox.dynamics.signatures.SIGNATURES` documents
each function and is the one source of the exported C README.
"""

from __future__ import annotations

from collections.abc import Mapping

import casadi as ca
import sympy as sp

from fivebar_smc.derivation.linkage import PlanarLinkage
from fivebar_smc.derivation.models import FiveBarKinematics

from .sympy_casadi import matrix_to_casadi, to_casadi


def reduced_dynamics(
    linkage: PlanarLinkage,
    q_of_theta: Mapping[sp.Symbol, ca.SX],
    dtheta: ca.SX,
    p: ca.SX,
    angles: Mapping[sp.Symbol, tuple[ca.SX, ca.SX]] | None = None,
) -> tuple[ca.SX, ca.SX]:
    """CasADi expressions of ``M_a`` and ``C_a`` of a derived linkage.

    Parameters
    ----------
    linkage : PlanarLinkage
        A derived linkage.
    q_of_theta : mapping
        Every coordinate symbol of ``linkage.q`` -> its CasADi expression in the
        actuated angles (the passive ones through forward kinematics).
    dtheta : casadi.SX, shape (n_a, 1)
        Actuated velocities.
    p : casadi.SX, shape (n_p, 1)
        Parameters in the order of ``linkage.parameters``.
    angles : mapping, optional
        ``(sin, cos)`` of coordinates, so that no trigonometric function of them is
        evaluated (see :func:`fivebar_smc.toolbox.dynamics.sympy_casadi.to_casadi`).

    Returns
    -------
    M_a, C_a : casadi.SX, shape (n_a, n_a)
    """
    symbols = dict(q_of_theta)
    symbols.update({s: p[i] for i, s in enumerate(linkage.parameters)})
    symbols.update({s: dtheta[i] for i, s in enumerate(linkage.dtheta_a)})
    return (
        matrix_to_casadi(linkage.M_a, symbols, angles),
        matrix_to_casadi(linkage.C_a, symbols, angles),
    )


def serial_functions(linkage: PlanarLinkage) -> dict[str, ca.Function]:
    """``M_a``, ``C_a`` and ``forward_dynamics`` of a derived linkage without closures.

    Parameters
    ----------
    linkage : PlanarLinkage
        A derived serial linkage, e.g. ``fivebar_smc.derivation.two_link_arm().derive()``;
        its coordinates ``linkage.q`` are the functions' ``theta``.

    Returns
    -------
    dict of str -> casadi.Function
        ``M_a(theta, p)``, ``C_a(theta, dtheta, p)`` and
        ``forward_dynamics(theta, dtheta, tau, f, p)``, with ``p`` in the order of
        ``linkage.parameters``; the same meaning as in :data:`~fivebar_smc.toolbox.dynamics.signatures.SIGNATURES`, for
        ``n = len(linkage.q)`` joints.

    Raises
    ------
    ValueError
        The linkage has loop closures.
    """
    if linkage.closures:
        raise ValueError("serial_functions needs a linkage without closures")
    n = len(linkage.q)
    theta, dtheta = ca.SX.sym("theta", n), ca.SX.sym("dtheta", n)
    tau, f = ca.SX.sym("tau", n), ca.SX.sym("f", n)
    p = ca.SX.sym("p", len(linkage.parameters))
    M, C = reduced_dynamics(linkage, {s: theta[i] for i, s in enumerate(linkage.q)}, dtheta, p)
    ddtheta = ca.solve(M, tau - C @ dtheta - f)
    return {
        "M_a": ca.Function("M_a", [theta, p], [M], ["theta", "p"], ["M"]),
        "C_a": ca.Function("C_a", [theta, dtheta, p], [C], ["theta", "dtheta", "p"], ["C"]),
        "forward_dynamics": ca.Function(
            "forward_dynamics",
            [theta, dtheta, tau, f, p],
            [ddtheta],
            ["theta", "dtheta", "tau", "f", "p"],
            ["ddtheta"],
        ),
    }


def five_bar_functions(linkage: PlanarLinkage, kin: FiveBarKinematics) -> dict[str, ca.Function]:
    """Build every function of :data:`~fivebar_smc.toolbox.dynamics.signatures.SIGNATURES` for the derived five-bar.

    Parameters
    ----------
    linkage : PlanarLinkage
        ``fivebar_smc.derivation.models.five_bar()``, derived.
    kin : FiveBarKinematics
        ``fivebar_smc.derivation.models.five_bar_kinematics()``.

    Returns
    -------
    dict of str -> casadi.Function
    """
    theta, dtheta = ca.SX.sym("theta", 2), ca.SX.sym("dtheta", 2)
    tau, f = ca.SX.sym("tau", 2), ca.SX.sym("f", 2)
    p, P = ca.SX.sym("p", len(linkage.parameters)), ca.SX.sym("P", 2)
    params = {s: p[i] for i, s in enumerate(linkage.parameters)}

    base = dict(params)
    base.update({kin.theta_a[0]: theta[0], kin.theta_a[1]: theta[1]})
    kinematics = to_casadi(
        [*kin.passive, *kin.end_effector, kin.circle_gap, *kin.passive_directions], base
    )
    passive = ca.vertcat(*kinematics[:2])
    end_effector = ca.vertcat(*kinematics[2:4])
    gap = kinematics[4]
    cos12, sin12, cos22, sin22 = kinematics[5:9]

    names = [s.name for s in linkage.q]
    q_of_theta = {
        linkage.q[names.index("theta11")]: theta[0],
        linkage.q[names.index("theta12")]: passive[0],
        linkage.q[names.index("theta21")]: theta[1],
        linkage.q[names.index("theta22")]: passive[1],
    }
    # The dynamics read the passive angles through their sines and cosines only, and
    # those are the elbow-to-P directions: no atan2 and no trigonometric call for them.
    angles = {
        linkage.q[names.index("theta11")]: (ca.sin(theta[0]), ca.cos(theta[0])),
        linkage.q[names.index("theta12")]: (sin12, cos12),
        linkage.q[names.index("theta21")]: (ca.sin(theta[1]), ca.cos(theta[1])),
        linkage.q[names.index("theta22")]: (sin22, cos22),
    }
    M, C = reduced_dynamics(linkage, q_of_theta, dtheta, p, angles)
    phi = ca.vertcat(*to_casadi(linkage.phi, {**params, **q_of_theta}))
    ik_theta = ca.vertcat(
        *to_casadi(kin.inverse, {**params, kin.point[0]: P[0], kin.point[1]: P[1]})
    )
    ddtheta = ca.solve(M, tau - C @ dtheta - f)
    # The measures |sin(theta12 - theta11)|, |sin(theta22 - theta21)|, |sin(theta12 - theta22)|
    # from the same sines and cosines, by sin(a - b) = sin a cos b - cos a sin b: a loop that
    # checks them every step then calls no atan2 and no sin for them (DESIGN §13).
    s11, c11, s21, c21 = ca.sin(theta[0]), ca.cos(theta[0]), ca.sin(theta[1]), ca.cos(theta[1])
    type1 = ca.fmin(ca.fabs(sin12 * c11 - cos12 * s11), ca.fabs(sin22 * c21 - cos22 * s21))
    type2 = ca.fabs(sin12 * cos22 - cos12 * sin22)
    energy = 0.5 * ca.dot(dtheta, M @ dtheta)

    def fn(name: str, ins: dict[str, ca.SX], outs: dict[str, ca.SX]) -> ca.Function:
        return ca.Function(name, list(ins.values()), list(outs.values()), list(ins), list(outs))

    return {
        "fk": fn(
            "fk",
            {"theta": theta, "p": p},
            {"P": end_effector, "passive": passive, "circle_gap": gap},
        ),
        "ik": fn("ik", {"P": P, "p": p}, {"theta": ik_theta}),
        "jacobian": fn(
            "jacobian", {"theta": theta, "p": p}, {"J": ca.jacobian(end_effector, theta)}
        ),
        "loop_closure": fn("loop_closure", {"theta": theta, "p": p}, {"phi": phi}),
        "M_a": fn("M_a", {"theta": theta, "p": p}, {"M": M}),
        "C_a": fn("C_a", {"theta": theta, "dtheta": dtheta, "p": p}, {"C": C}),
        "mass_coriolis": fn(
            "mass_coriolis", {"theta": theta, "dtheta": dtheta, "p": p}, {"M": M, "C": C}
        ),
        "forward_dynamics": fn(
            "forward_dynamics",
            {"theta": theta, "dtheta": dtheta, "tau": tau, "f": f, "p": p},
            {"ddtheta": ddtheta},
        ),
        "kinetic_energy": fn(
            "kinetic_energy", {"theta": theta, "dtheta": dtheta, "p": p}, {"T": energy}
        ),
        # The five-bar moves in the horizontal plane; these keep its set of functions that of
        # every described mechanism (mechanism_functions.py).
        "gravity": fn("gravity", {"theta": theta, "p": p}, {"G": ca.SX.zeros(2)}),
        "potential_energy": fn("potential_energy", {"theta": theta, "p": p}, {"V": ca.SX(0)}),
        "singularity": fn(
            "singularity", {"theta": theta, "p": p}, {"type1": type1, "type2": type2}
        ),
    }
