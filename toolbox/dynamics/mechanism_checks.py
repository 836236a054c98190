"""The derivation checks of :mod:`~fivebar_smc.toolbox.dynamics.checks`, for any described
mechanism (DESIGN §15). Each measures and returns its figures; the verdicts compare
them with the same :data:`~fivebar_smc.toolbox.dynamics.checks.TOLERANCES`.

* M_a symmetric positive definite, and Ṁ_a − 2C_a skew-symmetric (AD), at random
  valid states;
* energy: T + V conserved in free motion (CVODES), with gravity and, where gravity
  is a parameter, without it (T alone);
* loop closure at fk(θ) and ik(fk(θ)) = θ where they apply;
* sympy ``lambdify`` against CasADi (M_a, C_a, G_a), compiled C against CasADi;
* MuJoCo, its model generated from the same description, soft and exact.
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import casadi as ca
import numpy as np
import sympy as sp

from fivebar_smc.derivation.description import parse_description

from ..codegen.toolchain import c_compiler
from .checks import (
    TOLERANCES,
    States,
    Verdict,
    _g,
    _max_rel,
    c_difference,
    compiled_functions,
    mass_matrix_figures,
    skew_symmetry_check,
    state_inputs,
)
from .mechanism import Mechanism
from .model import SINGULARITY_TOLERANCE
from .mujoco_mechanism import MujocoMechanism
from .mujoco_model import routed_warnings


def sample_states(mechanism: Mechanism, n: int = 200, seed: int = 0) -> States:
    """``n`` valid states: actuated angles uniform in [-pi, pi) wherever the loop closes and
    no singularity measure is below the tolerance, rates in [-5, 5] rad/s, torques in
    [-2, 2] N m."""
    F, p, na = mechanism.functions(), mechanism.defaults, mechanism.n
    rng = np.random.default_rng(seed)
    kept = np.zeros((0, na))
    for _ in range(50):  # rejection sampling; 50 rounds of 4n draws is plenty for any linkage
        theta = rng.uniform(-np.pi, np.pi, (4 * n, na))
        gap = np.array(F["fk"].map(len(theta))(theta.T, p)[2]).ravel()
        t1, t2 = (np.array(v).ravel() for v in F["singularity"].map(len(theta))(theta.T, p))
        ok = (gap >= 0) & (np.minimum(t1, t2) >= SINGULARITY_TOLERANCE)
        kept = np.vstack([kept, theta[ok]])
        if len(kept) >= n:
            break
    theta = kept[:n]
    passive = np.array(F["fk"].map(len(theta))(theta.T, p)[1]).T.reshape(len(theta), -1)
    return States(theta, passive, rng.uniform(-5, 5, theta.shape), rng.uniform(-2, 2, theta.shape))


def _first(states: States, k: int) -> States:
    return States(states.theta[:k], states.passive[:k], states.dtheta[:k], states.tau[:k])


def energy_check(
    mechanism: Mechanism, p: np.ndarray, duration: float = 2.0, tol: float = 1e-13
) -> dict[str, float]:
    """Relative drift of T + V in free motion from the example configuration, rates 0.3
    rad/s, by CVODES (abstol = reltol = ``tol``) on a 1 ms grid; relative to the largest
    kinetic energy reached (V's zero is arbitrary)."""
    F, na = mechanism.functions(), mechanism.n
    x, ps = ca.SX.sym("x", 2 * na), ca.SX.sym("p", len(p))
    zero = np.zeros(na)
    rhs = ca.vertcat(x[na:], F["forward_dynamics"](x[:na], x[na:], zero, zero, ps))
    grid = np.linspace(0, duration, round(duration * 1000) + 1)
    integ = ca.integrator("free", "cvodes", {"x": x, "p": ps, "ode": rhs}, 0, grid[1:],
                          {"abstol": tol, "reltol": tol, "max_num_steps": 200000})  # fmt: skip
    x0 = np.concatenate([mechanism.example_theta(), np.full(na, 0.3)])
    xs = np.hstack([x0[:, None], np.array(integ(x0=x0, p=p)["xf"])])
    k = xs.shape[1]
    T = np.array(F["kinetic_energy"].map(k)(xs[:na], xs[na:], p)).ravel()
    V = np.array(F["potential_energy"].map(k)(xs[:na], p)).ravel()
    E = T + V
    t2 = np.array(F["singularity"].map(k)(xs[:na], p)[1]).ravel()
    return {"duration_s": duration, "integrator_tolerance": tol,
            "max_kinetic_energy_J": float(T.max()), "potential_energy_range_J": float(np.ptp(V)),
            "max_relative_drift": float(np.abs(E - E[0]).max() / T.max()),
            "min_type2_measure": float(t2.min()),
            "joint_travel_rad": float(np.abs(xs[:na] - x0[:na, None]).max())}  # fmt: skip


def kinematics_check(
    mechanism: Mechanism, states: dict[str, np.ndarray]
) -> dict[str, float | None]:
    """Loop-closure residual at fk(θ) (m; None without closures) and |wrap(ik(fk(θ)) − θ)|
    (rad; None without a square task space). ik's branch is its seed's: only states on
    that branch (where ik lands near θ) can return θ, so the states it maps to another
    branch, and those its continuation does not reach (fk(ik(P)) more than 1e-9 m from P),
    are counted, not compared."""
    F, p, theta = mechanism.functions(), mechanism.defaults, states.theta
    k = len(theta)
    out: dict[str, float | None] = {"states": k, "max_loop_closure_m": None,
                                    "max_ik_fk_error_rad": None, "ik_other_branch": None,
                                    "ik_not_reached": None}  # fmt: skip
    if mechanism.description.linkage.closures:
        out["max_loop_closure_m"] = float(
            np.abs(np.array(F["loop_closure"].map(k)(theta.T, p))).max()
        )
    if "ik" in F:
        P = F["fk"].map(k)(theta.T, p)[0]
        back = np.array(F["ik"].map(k)(P, p))
        reached = np.abs(np.array(F["fk"].map(k)(back, p)[0]) - np.array(P)).max(axis=0) <= 1e-9
        wrapped = np.abs(np.angle(np.exp(1j * (back - theta.T)))).max(axis=0)
        same = reached & (wrapped < 1e-3)
        out["max_ik_fk_error_rad"] = float(wrapped[same].max()) if same.any() else None
        out["ik_other_branch"] = int((reached & ~same).sum())
        out["ik_not_reached"] = int((~reached).sum())
    return out


def backend_check(mechanism: Mechanism, states: States) -> dict[str, float | None]:
    """sympy ``lambdify`` of M_a, C_a, G_a against CasADi (relative), and compiled C against
    CasADi over every output of every exported function (absolute; None without a compiler)."""
    linkage = parse_description(mechanism.text, mechanism.source).linkage.derive()
    F, p = mechanism.functions(), mechanism.defaults
    q, params, dq = list(linkage.q), list(linkage.parameters), list(linkage.dtheta_a)
    ref = {
        "M_a": sp.lambdify([*q, *params], linkage.M_a, "numpy", cse=True),
        "C_a": sp.lambdify([*q, *dq, *params], linkage.C_a, "numpy", cse=True),
        "gravity": sp.lambdify([*q, *params], linkage.G_a, "numpy", cse=True),
    }
    worst = 0.0
    for th, pas, dth in zip(states.theta, states.passive, states.dtheta, strict=True):
        full = np.zeros(len(q))
        full[list(linkage.active_index)], full[list(linkage.passive_index)] = th, pas
        for name, args, ours in (("M_a", (*full, *p), (th, p)), ("C_a", (*full, *dth, *p), (th, dth, p)),
                                 ("gravity", (*full, *p), (th, p))):  # fmt: skip
            b = np.array(F[name](*ours))
            a = np.asarray(ref[name](*args), float).reshape(b.shape)
            # Without gravity G_a is zero in both: then the absolute difference is the figure.
            worst = max(worst, _max_rel(a, b) if np.abs(b).max() > 0 else float(np.abs(a).max()))
    out: dict[str, float | None] = {"states": len(states.theta), "sympy_vs_casadi": worst,
                                    "c_vs_casadi": None}  # fmt: skip
    if c_compiler() is None:
        return out
    with tempfile.TemporaryDirectory() as tmp:
        compiled = compiled_functions(F, Path(tmp), mechanism.c_target())
        out["c_vs_casadi"] = c_difference(F, compiled, state_inputs(F, p, states))
    return out


def mujoco_check(mechanism: Mechanism, states: States) -> dict | None:
    """θ̈_a against MuJoCo's model of the same description: soft (``mj_forward``) and the exact
    rigid solve; None without MuJoCo."""
    try:
        import mujoco
    except ImportError:
        return None
    F, p = mechanism.functions(), mechanism.defaults
    mj = MujocoMechanism(parse_description(mechanism.text, mechanism.source))
    soft = exact = 0.0
    with routed_warnings():
        for th, pas, dth, tau in zip(states.theta, states.passive, states.dtheta, states.tau,
                                     strict=True):  # fmt: skip
            ours = np.array(F["forward_dynamics"](th, dth, tau, np.zeros(len(th)), p)).ravel()
            mj.set_active_state(th, dth, pas)
            soft = max(soft, _max_rel(mj.soft_acceleration(tau), ours))
            exact = max(exact, _max_rel(mj.exact_acceleration(tau), ours))
    return {"mujoco": mujoco.__version__, "states": len(states.theta),
            "soft_max_relative": soft, "exact_max_relative": exact,
            "closed": bool(mechanism.description.linkage.closures)}  # fmt: skip


def run_all(mechanism: Mechanism) -> dict[str, object]:
    """Every check of this module on the mechanism at its default parameters (energy also with
    the gravity parameters at zero, where gravity is a parameter)."""
    states = sample_states(mechanism)
    p = mechanism.defaults
    gravity = [i for i, n in enumerate(mechanism.parameter_names)
               if mechanism.description.roles[n] == {"gravity"}]  # fmt: skip
    no_gravity = None
    if gravity:
        p0 = p.copy()
        p0[gravity] = 0.0
        no_gravity = energy_check(mechanism, p0)
    return {
        "mass_matrix": mass_matrix_figures(mechanism.functions(), p, states.theta.T),
        "skew_symmetry": skew_symmetry_check(mechanism.functions(), p, _first(states, 100)),
        "energy": energy_check(mechanism, p),
        "energy_without_gravity": no_gravity,
        "kinematics": kinematics_check(mechanism, states),
        "backends": backend_check(mechanism, _first(states, 50)),
        "mujoco": mujoco_check(mechanism, _first(states, 50)),
    }


def verdicts(c: dict) -> list[Verdict]:
    """Compare the figures of :func:`run_all` with :data:`TOLERANCES`."""
    T = TOLERANCES
    mm, sk, kin, be, mj = (c[k] for k in ("mass_matrix", "skew_symmetry",
                                              "kinematics", "backends", "mujoco"))  # fmt: skip
    out = [
        Verdict("mass_matrix", f"M_a symmetric positive definite, {mm['points']} random valid states",
                f"min eigenvalue {_g(mm['min_eigenvalue'])} kg m², asymmetry {_g(mm['max_asymmetry'])}",
                f"min eigenvalue > 0, asymmetry ≤ {T['symmetry']:g}",
                mm["min_eigenvalue"] > 0 and mm["max_asymmetry"] <= T["symmetry"]),
        Verdict("skew_symmetry", f"Ṁ_a − 2C_a skew-symmetric (Ṁ_a by AD), {sk['states']} states",
                f"max abs(N + Nᵀ) = {_g(sk['max_abs_symmetric_part'])} (max abs Ṁ_a {_g(sk['max_abs_M_dot'])})",
                f"≤ {T['skew_symmetry']:g}", sk["max_abs_symmetric_part"] <= T["skew_symmetry"]),
    ]  # fmt: skip
    for key, label in (("energy", "T + V conserved in free motion"),
                       ("energy_without_gravity", "T conserved in free motion, gravity set to 0")):  # fmt: skip
        e = c.get(key)
        if e is None:
            continue
        out.append(Verdict(key, f"{label}, {e['duration_s']:g} s, CVODES tol {e['integrator_tolerance']:g}",
                           f"drift {_g(e['max_relative_drift'])} of max T {_g(e['max_kinetic_energy_J'])} J "
                           f"(V range {_g(e['potential_energy_range_J'])} J, travel {_g(e['joint_travel_rad'])} rad)",
                           f"≤ {T['energy_drift']:g}", e["max_relative_drift"] <= T["energy_drift"]))  # fmt: skip
    if kin["max_loop_closure_m"] is not None:
        out.append(Verdict("loop_closure", f"loop closure at fk(θa), {kin['states']} states",
                           f"max residual {_g(kin['max_loop_closure_m'])} m", f"≤ {T['loop_closure']:g}",
                           kin["max_loop_closure_m"] <= T["loop_closure"]))  # fmt: skip
    if kin["ik_other_branch"] is not None:
        err = kin["max_ik_fk_error_rad"]
        out.append(Verdict("ik_fk", f"ik(fk(θa)) = θa (numeric ik, its seed's branch: of {kin['states']} "
                           f"states {kin['ik_other_branch']} lie on another branch and "
                           f"{kin['ik_not_reached']} are not reached from the seed, a path that "
                           "validation refuses; neither is compared)",
                           "no state on the seed's branch" if err is None else f"max error {_g(err)} rad",
                           f"≤ {T['ik_fk']:g}", None if err is None else err <= T["ik_fk"]))  # fmt: skip
    out.append(Verdict("sympy_vs_casadi", f"sympy lambdify vs CasADi (M_a, C_a, G_a), {be['states']} states",
                       f"max relative difference {_g(be['sympy_vs_casadi'])}", f"≤ {T['sympy_vs_casadi']:g}",
                       be["sympy_vs_casadi"] <= T["sympy_vs_casadi"]))  # fmt: skip
    out.append(Verdict("c_vs_casadi", "compiled C export vs CasADi (every output of every exported function)",
                       "not run: no C compiler" if be["c_vs_casadi"] is None
                       else f"max absolute difference {_g(be['c_vs_casadi'])}", f"≤ {T['c_vs_casadi']:g}",
                       None if be["c_vs_casadi"] is None else be["c_vs_casadi"] <= T["c_vs_casadi"]))  # fmt: skip
    if mj is None:
        out.append(
            Verdict("mujoco", "MuJoCo cross-check", "not run: mujoco not installed", "", None)
        )
    else:
        soft_tol = T["mujoco_soft"] if mj["closed"] else T["mujoco_exact"]
        out += [
            Verdict("mujoco_soft", f"θ̈a vs MuJoCo {mj['mujoco']} `mj_forward` (model generated from the "
                    f"description), {mj['states']} states", f"max relative difference {_g(mj['soft_max_relative'])}",
                    f"≤ {soft_tol:g}", mj["soft_max_relative"] <= soft_tol),
            Verdict("mujoco_exact", "θ̈a vs the exact rigid solve from MuJoCo's own terms",
                    f"max relative difference {_g(mj['exact_max_relative'])}", f"≤ {T['mujoco_exact']:g}",
                    mj["exact_max_relative"] <= T["mujoco_exact"]),
        ]  # fmt: skip
    return out
