"""The derivation checks of :mod:`~fivebar_smc.toolbox.dynamics.checks`, for any described
mechanism (DESIGN §15). Each measures its figures *and* the allowance they must meet,
computed from the mechanism at hand (DESIGN §15, "Allowances"): the scale of the
quantities compared, the conditioning of the closure at the states, the solver's own
tolerance. A fixed number fitted to the built-ins would fail a valid mechanism of other
proportions; an allowance that follows the mechanism passes every valid one and still
fails a wrong model by orders of magnitude.

* M_a symmetric positive definite, and Ṁ_a − 2C_a skew-symmetric (AD), at random
  valid states;
* energy: T + V conserved in free motion (CVODES), with gravity and, where gravity
  is a parameter, without it (T alone), over the span that stays clear of type-2
  singularities;
* loop closure at fk(θ) and ik(fk(θ)) = θ where they apply;
* sympy ``lambdify`` against CasADi (M_a, C_a, G_a), compiled C against CasADi;
* MuJoCo, its model generated from the same description, soft and exact.

A check that cannot run reports ``{"not_run": reason}``; none raises.
"""

from __future__ import annotations

import math
import re
import tempfile
from pathlib import Path

import casadi as ca
import numpy as np

from ..codegen.toolchain import c_compiler, native_stderr_captured
from .checks import (
    States,
    Verdict,
    _batched,
    _g,
    _max_rel,
    compiled_functions,
    mass_matrix_figures,
    skew_symmetry_check,
    state_inputs,
)
from .mechanism import Mechanism
from .model import SINGULARITY_TOLERANCE
from .mujoco_mechanism import MujocoMechanism
from .mujoco_model import SOLIMP, SOLREF, routed_warnings

EPS = float(np.finfo(float).eps)
#: Roundings a computed figure may carry, each of the order of its scale: the generated
#: expressions have hundreds to thousands of operations (DESIGN §15, "Allowances").
ROUNDINGS = 1000
#: The free motion is integrated in pieces this long (s), each checked for the regular
#: workspace before the next starts.
ENERGY_PIECE_S = 0.05
#: A free motion that leaves the regular workspace sooner (s) is too short to judge.
MIN_ENERGY_SPAN_S = 0.02
#: Starts tried after the example configuration (the most regular of the random states).
ENERGY_STARTS = 3
#: Global error of the integrated energy, in units of CVODES' tolerance per step taken:
#: each step keeps its local error estimate below the tolerance, and the estimate may be
#: an order of magnitude optimistic; T and V add the position and rate errors.
ENERGY_STEP_FACTOR = 100
#: MuJoCo's soft accelerations may differ from ours by this times the soft-constraint
#: deviation predicted from its impedance (the prediction is first order in R; measured,
#: it holds to 1e-4 of itself).
SOFT_FACTOR = 2


def sample_states(mechanism: Mechanism, n: int = 200, seed: int = 0) -> States:
    """``n`` valid states: actuated angles uniform in [-pi, pi) wherever the loop closes and
    no singularity measure is below the tolerance, rates in [-5, 5] rad/s, torques in
    [-2, 2] N m (fewer than ``n`` where the valid region is small; possibly none)."""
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
    if not len(theta):  # the loop closes nowhere clear of singularities (CasADi maps no 0)
        return States(*(np.zeros((0, na)) for _ in range(4)))
    passive = np.array(F["fk"].map(len(theta))(theta.T, p)[1]).T.reshape(len(theta), -1)
    return States(theta, passive, rng.uniform(-5, 5, theta.shape), rng.uniform(-2, 2, theta.shape))


def _angles(theta: np.ndarray) -> str:
    """Angles (rad) as a reader writes them: ``(0.5, -1.2)``."""
    return "(" + ", ".join(f"{float(v):.3g}" for v in np.ravel(theta)) + ")"


def _first(states: States, k: int) -> States:
    return States(states.theta[:k], states.passive[:k], states.dtheta[:k], states.tau[:k])


def _type2(mechanism: Mechanism, theta: np.ndarray, p: np.ndarray) -> np.ndarray:
    """The type-2 measure at the configurations ``theta`` (columns, shape (n_a, k)), shape (k,)."""
    if theta.shape[1] == 0:  # CasADi maps over one element at least
        return np.zeros(0)
    return np.array(mechanism.functions()["singularity"].map(theta.shape[1])(theta, p)[1]).ravel()


def length_scale(mechanism: Mechanism, p: np.ndarray) -> float:
    """The mechanism's size (m): the sum of its link lengths and base distances at ``p``, the
    scale of every position it computes (so of their rounding)."""
    from fivebar_smc.derivation.expressions import as_expression  # where checks run: sympy

    linkage = mechanism.description.linkage
    subs = dict(zip(linkage.parameters, p, strict=True))
    size = 0.0
    for chain in linkage.chains:
        size += math.hypot(*(float(as_expression(b).subs(subs)) for b in chain.base))
        size += sum(float(as_expression(lk.length).subs(subs)) for lk in chain.links)
    return size


def _regular(mechanism: Mechanism, theta: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Per configuration (columns of ``theta``, shape (n_a, k)): finite, the loop closes and
    the type-2 measure is at least :data:`~.model.SINGULARITY_TOLERANCE`."""
    F, k = mechanism.functions(), theta.shape[1]
    if k == 0:  # CasADi maps over one element at least
        return np.zeros(0, dtype=bool)
    gap = np.array(F["fk"].map(k)(theta, p)[2]).ravel()
    return (
        np.isfinite(theta).all(axis=0)
        & (gap >= 0)
        & (_type2(mechanism, theta, p) >= SINGULARITY_TOLERANCE)
    )


def _solver_failure(exc: Exception) -> str:
    """CVODES' flag (``CV_TOO_MUCH_WORK`` ...) from CasADi's message, else its first line."""
    flag = re.search(r'"(CV_[A-Z_]+)"', str(exc))
    return flag.group(1) if flag else str(exc).splitlines()[0][:120]


def free_motion(
    mechanism: Mechanism, p: np.ndarray, x0: np.ndarray, duration: float, tol: float
) -> tuple[np.ndarray, int, str | None]:
    """Free motion (no torque, no friction) from ``x0`` by CVODES on a 1 ms grid, in pieces
    of :data:`ENERGY_PIECE_S`, up to ``duration`` s or until it leaves the regular workspace.

    Parameters
    ----------
    mechanism : Mechanism
    p : numpy.ndarray, shape (n_p,)
        Parameter values.
    x0 : numpy.ndarray, shape (2 n_a,)
        Actuated angles (rad) and rates (rad/s), a regular configuration.
    duration : float
        The span asked for (s).
    tol : float
        CVODES' absolute and relative tolerance.

    Returns
    -------
    states : numpy.ndarray, shape (2 n_a, k)
        The samples kept, 1 ms apart, ``x0`` first; every one regular.
    steps : int
        CVODES' steps over the pieces kept.
    stopped : str or None
        Why the motion stopped before ``duration`` (None: it ran the whole span): the first
        sample where the loop would open or the type-2 measure falls below the tolerance
        (near it the dynamics grow without bound and no integrator keeps its tolerance),
        or the solver's failure. The piece that met it is cut just before.
    """
    F, na = mechanism.functions(), mechanism.n
    x, ps = ca.SX.sym("x", 2 * na), ca.SX.sym("p", len(p))
    zero = np.zeros(na)
    rhs = ca.vertcat(x[na:], F["forward_dynamics"](x[:na], x[na:], zero, zero, ps))
    per = round(ENERGY_PIECE_S * 1000)
    opts = {"abstol": tol, "reltol": tol, "max_num_steps": 50000}
    dae = {"x": x, "p": ps, "ode": rhs}
    piece = ca.integrator("free", "cvodes", dae, 0, np.arange(1, per + 1) / 1000, opts)
    # A piece that fails is run again 1 ms at a time: what CVODES fails on is most often a
    # singularity it met inside the piece, which the samples before it then show.
    fine = ca.integrator("free_ms", "cvodes", dae, 0, [1e-3], opts)
    pieces, steps = [np.asarray(x0, float)[:, None]], 0
    with native_stderr_captured():  # SUNDIALS prints its failures (mxstep ...) to stderr
        for k in range(round(duration / ENERGY_PIECE_S)):
            failure = None
            try:
                xs = np.array(piece(x0=pieces[-1][:, -1], p=p)["xf"])
                steps += int(piece.stats()["nsteps"])
            except RuntimeError:
                xs, n, failure = _millisecond_steps(mechanism, fine, pieces[-1][:, -1], p, per)
                steps += n
            ok = _regular(mechanism, xs[:na], p)
            if not ok.all():
                j = int(np.argmin(ok))
                pieces.append(xs[:, :j])
                gap = float(np.array(F["fk"](xs[:na, j], p)[2]).ravel()[0])
                why = ("the loop would open" if gap < 0 or not np.isfinite(gap) else
                       f"the type-2 measure falls below {SINGULARITY_TOLERANCE:g}")  # fmt: skip
                return (
                    np.hstack(pieces),
                    steps,
                    f"stopped at {(k * per + j + 1) / 1000:.3g} s: {why}",
                )
            pieces.append(xs)
            if failure is not None:
                t = (k * per + xs.shape[1]) / 1000
                return np.hstack(pieces), steps, f"CVODES failed after {t:.3g} s ({failure})"
    return np.hstack(pieces), steps, None


def _millisecond_steps(
    mechanism: Mechanism, fine: ca.Function, x: np.ndarray, p: np.ndarray, n: int
) -> tuple[np.ndarray, int, str | None]:
    """Up to ``n`` steps of 1 ms by ``fine`` from ``x``, stopping after the first that leaves
    the regular workspace or before the first the solver fails on: the samples (shape
    (2 n_a, k)), CVODES' steps, and its failure (None if it did not fail)."""
    out, steps, na = [], 0, mechanism.n
    for _ in range(n):
        try:
            x = np.array(fine(x0=x, p=p)["xf"]).ravel()
        except RuntimeError as exc:
            return np.array(out).reshape(-1, 2 * na).T, steps, _solver_failure(exc)
        steps += int(fine.stats()["nsteps"])
        out.append(x)
        if not _regular(mechanism, x[:na, None], p)[0]:
            break
    return np.array(out).reshape(-1, 2 * na).T, steps, None


def energy_check(
    mechanism: Mechanism,
    p: np.ndarray,
    duration: float = 2.0,
    tol: float = 1e-13,
    fallback: np.ndarray | None = None,
) -> dict[str, object]:
    """Relative drift of T + V in free motion from the example configuration, rates 0.3
    rad/s (:func:`free_motion`), relative to the largest kinetic energy reached (V's zero is
    arbitrary; by conservation V's range is at most T's), and the drift CVODES allows
    (:data:`ENERGY_STEP_FACTOR` × ``tol`` × its steps). ``{"not_run": reason}`` where the
    example configuration is not regular or the motion leaves the regular workspace within
    :data:`MIN_ENERGY_SPAN_S`.

    ``fallback`` (rad, shape (n_a,) or (k, n_a)): other starts, tried where the example
    configuration (the description's ``ik_seed_rad``, which a user may leave out or fit to
    other lengths) is not regular or its motion nears a singularity within
    :data:`MIN_ENERGY_SPAN_S` (``run_all`` passes its random valid states: the
    :data:`ENERGY_STARTS` most regular of them, by their type-2 measure, are tried in turn)."""
    F, na = mechanism.functions(), mechanism.n
    starts = [np.array(mechanism.example_theta(), float)]
    if fallback is not None:
        others = np.atleast_2d(np.asarray(fallback, float))
        order = np.argsort(-_type2(mechanism, others.T, p), kind="stable")
        starts += list(others[order[:ENERGY_STARTS]])
    tried = []
    for start in starts:
        x0 = np.concatenate([start, np.full(na, 0.3)])
        if not _regular(mechanism, x0[:na, None], p)[0]:
            tried.append(f"{_angles(start)} rad is not regular")
            continue
        xs, steps, stopped = free_motion(mechanism, p, x0, duration, tol)
        k = xs.shape[1]
        span = (k - 1) / 1000
        if span >= MIN_ENERGY_SPAN_S:
            break
        tried.append(f"from {_angles(start)} rad it ran only {span:g} s ({stopped})")
    else:
        return {"not_run": "no start gives a free motion of " f"{MIN_ENERGY_SPAN_S:g} s clear of "
                f"singularities (type-2 measure {SINGULARITY_TOLERANCE:g}): " + "; ".join(tried)}  # fmt: skip
    T = np.array(F["kinetic_energy"].map(k)(xs[:na], xs[na:], p)).ravel()
    V = np.array(F["potential_energy"].map(k)(xs[:na], p)).ravel()
    E = T + V
    return {"requested_s": duration, "duration_s": span, "stopped": stopped,
            "integrator_tolerance": tol, "integrator_steps": steps,
            "max_kinetic_energy_J": float(T.max()), "potential_energy_range_J": float(np.ptp(V)),
            "max_relative_drift": float(np.abs(E - E[0]).max() / T.max()),
            "allowed_drift": ENERGY_STEP_FACTOR * tol * max(steps, 1),
            "start_rad": [float(v) for v in x0[:na]],
            "min_type2_measure": float(_type2(mechanism, xs[:na], p).min()),
            "joint_travel_rad": float(np.abs(xs[:na] - x0[:na, None]).max())}  # fmt: skip


def _ik_allowances(
    mechanism: Mechanism, theta: np.ndarray, residual: np.ndarray, p: np.ndarray
) -> np.ndarray:
    """Per state (rows of ``theta``), the angle error ik may leave (rad). ik runs a fixed
    number of Newton steps, not to a tolerance: what it leaves is its residual fk(ik(P)) − P
    at the state (``residual``, rows; at most 1e-9 m, the acceptance validation applies),
    which the inverse of the task Jacobian maps to the angles (twice, for the
    linearisation); plus :data:`ROUNDINGS` roundings of the positions (ε × the length scale;
    ε π for an orientation) through that inverse and of the angles themselves (ε π)."""
    jac = _batched(mechanism.functions()["jacobian"], len(theta), theta.T, p)
    scale = np.diag([length_scale(mechanism, p)] * 2 + [math.pi] * (mechanism.task_size - 2))
    out = []
    for J, r in zip(jac, residual, strict=True):
        inv = np.linalg.inv(J)
        rounding = ROUNDINGS * EPS * (np.linalg.norm(inv @ scale, 2) + math.pi)
        out.append(2 * np.linalg.norm(inv, 2) * np.linalg.norm(r) + rounding)
    return np.array(out)


def kinematics_check(mechanism: Mechanism, states: States) -> dict[str, object]:
    """Loop-closure residual at fk(θ) (m) and |wrap(ik(fk(θ)) − θ)| (rad), each against its
    per-state allowance; a figure is None where it does not apply (no closures, no square
    task space).

    The closure's allowance is :data:`ROUNDINGS` × ε × the length scale over the state's
    type-2 measure (the closure's solve amplifies the positions' rounding by the inverse of
    its passive block). ik's branch is its seed's: only states on that branch (where ik
    lands near θ, with the same sign of det J) can return θ, so the states it maps to another branch, and those its
    continuation does not reach (fk(ik(P)) more than 1e-9 m from P), are counted, not
    compared; each compared state meets :func:`_ik_allowances` (from its residual)."""
    F, p, theta = mechanism.functions(), mechanism.defaults, states.theta
    k = len(theta)
    out: dict[str, object] = {"states": k, "max_loop_closure_m": None, "max_ik_fk_error_rad": None,
                              "ik_other_branch": None, "ik_not_reached": None}  # fmt: skip
    if mechanism.description.linkage.closures:
        from .mechanism_functions import CLOSURE_TOLERANCE, solves_by_newton  # sympy: checks run

        residual = np.abs(np.array(F["loop_closure"].map(k)(theta.T, p))).max(axis=0)
        rounding = ROUNDINGS * EPS * length_scale(mechanism, p) / _type2(mechanism, theta.T, p)
        newton = solves_by_newton(mechanism.description)
        # Newton's steps are accepted up to CLOSURE_TOLERANCE (fk refuses beyond it).
        allowed = rounding + (CLOSURE_TOLERANCE if newton else 0.0)
        out.update(newton=newton, newton_acceptance_m=CLOSURE_TOLERANCE,
                   short_of_rounding=int((residual > rounding).sum()),
                   max_loop_closure_m=float(residual.max()),
                   max_loop_closure_allowed_m=float(allowed.max()),
                   loop_closure_worst_ratio=float((residual / allowed).max()))  # fmt: skip
    if "ik" in F:
        P = F["fk"].map(k)(theta.T, p)[0]
        back = np.array(F["ik"].map(k)(P, p))
        residual = np.array(F["fk"].map(k)(back, p)[0]) - np.array(P)  # (task size, k)
        reached = np.abs(residual).max(axis=0) <= 1e-9
        wrapped = np.abs(np.angle(np.exp(1j * (back - theta.T)))).max(axis=0)
        # Branches meet at type-1 singularities, where det J changes sign: near one, the
        # other branch's solution may lie within 1e-3 rad, so the sign tells them apart.
        with np.errstate(invalid="ignore"):  # ik gives NaN where it fails: not reached
            det = [np.linalg.det(_batched(F["jacobian"], k, x, p)) for x in (theta.T, back)]
        same = reached & (wrapped < 1e-3) & (np.sign(det[0]) == np.sign(det[1]))
        out["ik_other_branch"] = int((reached & ~same).sum())
        out["ik_not_reached"] = int((~reached).sum())
        if same.any():
            allowed = _ik_allowances(mechanism, theta[same], residual[:, same].T, p)
            out.update(max_ik_fk_error_rad=float(wrapped[same].max()),
                       max_ik_fk_allowed_rad=float(allowed.max()),
                       ik_fk_worst_ratio=float((wrapped[same] / allowed).max()))  # fmt: skip
    return out


def _c_relative(
    functions: dict[str, ca.Function], compiled: dict[str, ca.Function], args: list[dict]
) -> float:
    """Largest difference between ``functions`` and their ``compiled`` twins, each output
    relative to its own largest entry (0 where both are zero), over every dict of ``args``."""
    worst = 0.0
    for values in args:
        for name, fn in functions.items():
            ins = [values[fn.name_in(i)] for i in range(fn.n_in())]
            for x, y in zip(fn.call(ins), compiled[name].call(ins), strict=True):
                a, b = np.array(x), np.array(y)
                scale = max(np.abs(a).max(initial=0), np.abs(b).max(initial=0))
                if scale > 0:
                    worst = max(worst, float(np.abs(a - b).max() / scale))
    return worst


def backend_check(mechanism: Mechanism, states: States) -> dict[str, object]:
    """sympy ``lambdify`` of M_a, C_a, G_a against CasADi, and compiled C against CasADi over
    every output of every exported function (None without a compiler), both relative; and
    their allowance, :data:`ROUNDINGS` × ε over the square of the smallest type-2 measure
    at the states (W's passive rows solve the passive block, Ẇ differentiates that solve:
    two evaluation orders of C_a differ by rounding amplified up to twice by it)."""
    import sympy as sp  # where the checks run: a warm report reads their verdicts without it

    from fivebar_smc.derivation.description import parse_description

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
    s2 = float(_type2(mechanism, states.theta.T, p).min())
    out: dict[str, object] = {"states": len(states.theta), "sympy_vs_casadi": worst,
                              "min_type2_measure": s2, "allowed": ROUNDINGS * EPS / s2**2,
                              "c_vs_casadi": None}  # fmt: skip
    if c_compiler() is None:
        return out
    with tempfile.TemporaryDirectory() as tmp:
        compiled = compiled_functions(F, Path(tmp), mechanism.c_target())
        out["c_vs_casadi"] = _c_relative(F, compiled, state_inputs(F, p, states))
    return out


def mujoco_check(mechanism: Mechanism, states: States) -> dict[str, object]:
    """θ̈_a against MuJoCo's model of the same description: soft (``mj_forward``) and the exact
    rigid solve, each against its per-state allowance; ``{"not_run": ...}`` without MuJoCo.

    The exact solve's allowance is :data:`ROUNDINGS` × ε × the condition number of its
    matrix × the larger of θ̈ and the unconstrained accelerations (the terms the constraint
    forces cancel). The soft one adds :data:`SOFT_FACTOR` × the deviation MuJoCo's own
    impedance predicts (:meth:`~.mujoco_mechanism.MujocoMechanism.soft_constraint_terms`)."""
    try:
        import mujoco
    except ImportError:
        return {"not_run": "mujoco not installed"}
    F, p = mechanism.functions(), mechanism.defaults
    mj = MujocoMechanism(mechanism.description)  # its parse, made once (it derives nothing)
    soft = exact = soft_ratio = exact_ratio = soft_allowed = exact_allowed = kkt = 0.0
    with routed_warnings():
        for th, pas, dth, tau in zip(states.theta, states.passive, states.dtheta, states.tau,
                                     strict=True):  # fmt: skip
            ours = np.array(F["forward_dynamics"](th, dth, tau, np.zeros(len(th)), p)).ravel()
            mj.set_active_state(th, dth, pas)
            terms = mj.soft_constraint_terms(tau)
            size = max(np.abs(ours).max(), 1e-300)
            scale = max(size, float(np.abs(terms["unconstrained"]).max()))
            a_exact = ROUNDINGS * EPS * terms["kkt_condition"] * scale
            a_soft = SOFT_FACTOR * float(np.abs(terms["deviation"]).max()) + a_exact
            d_soft = float(np.abs(mj.soft_acceleration(tau) - ours).max())
            d_exact = float(np.abs(mj.exact_acceleration(tau) - ours).max())
            soft, exact = max(soft, d_soft / size), max(exact, d_exact / size)
            soft_ratio, exact_ratio = (
                max(soft_ratio, d_soft / a_soft),
                max(exact_ratio, d_exact / a_exact),
            )
            soft_allowed, exact_allowed = (
                max(soft_allowed, a_soft / size),
                max(exact_allowed, a_exact / size),
            )
            kkt = max(kkt, terms["kkt_condition"])
    return {"mujoco": mujoco.__version__, "states": len(states.theta),
            "soft_max_relative": soft, "exact_max_relative": exact,
            "soft_worst_ratio": soft_ratio, "exact_worst_ratio": exact_ratio,
            "soft_allowed_relative": soft_allowed, "exact_allowed_relative": exact_allowed,
            "max_kkt_condition": kkt, "solref": SOLREF, "solimp": SOLIMP,
            "closed": bool(mechanism.description.linkage.closures)}  # fmt: skip


def _subset(states: States, keep: np.ndarray) -> States:
    return States(states.theta[keep], states.passive[keep], states.dtheta[keep], states.tau[keep])


def _closed_to_rounding(mechanism: Mechanism, states: States, p: np.ndarray) -> np.ndarray:
    """Per state, whether the loop closes to rounding (Rε × length scale / type-2 measure;
    every state of a serial mechanism). Newton's steps may stop short of it, within their
    acceptance: there Ṁ_a by AD differentiates the unfinished steps, not the constrained
    motion, so the skew-symmetry identity is not the model's to meet."""
    if not mechanism.description.linkage.closures:
        return np.ones(len(states.theta), bool)
    k, F = len(states.theta), mechanism.functions()
    residual = np.abs(np.array(F["loop_closure"].map(k)(states.theta.T, p))).max(axis=0)
    rounding = ROUNDINGS * EPS * length_scale(mechanism, p) / _type2(mechanism, states.theta.T, p)
    return residual <= rounding


def _guarded(check, *args) -> dict[str, object]:
    """``check(*args)``, or ``{"not_run": reason}`` where it raises: a check that cannot run on
    a mechanism is reported as such in its report, and ``derive`` goes on to the others."""
    try:
        with native_stderr_captured():
            return check(*args)
    except Exception as exc:  # any failure of one check is that check's, reported
        first = (str(exc).splitlines() or [""])[0][:200]
        return {"not_run": f"{type(exc).__name__}: {first}"}


def run_all(mechanism: Mechanism) -> dict[str, object]:
    """Every check of this module on the mechanism at its default parameters (energy also with
    the gravity parameters at zero, where gravity is a parameter)."""
    p, F = mechanism.defaults, mechanism.functions()
    none = {"not_run": "no valid state: the loop closes nowhere clear of singularities"}
    try:
        states = sample_states(mechanism)
    except Exception as exc:  # as in _guarded: reported, so that derive still writes its report
        none = {"not_run": f"no valid state could be drawn ({type(exc).__name__}: {exc})"[:240]}
        states = States(*(np.zeros((0, mechanism.n)) for _ in range(4)))
    fallback = states.theta if len(states.theta) else None
    gravity = list(mechanism.gravity_index)
    no_gravity = None
    if gravity:
        p0 = p.copy()
        p0[gravity] = 0.0
        no_gravity = _guarded(energy_check, mechanism, p0, 2.0, 1e-13, fallback)
    out: dict[str, object] = {"energy": _guarded(energy_check, mechanism, p, 2.0, 1e-13, fallback),
                              "energy_without_gravity": no_gravity}  # fmt: skip
    if not len(states.theta):
        return {**out, **{k: none for k in ("mass_matrix", "skew_symmetry", "kinematics",
                                             "backends", "mujoco")}}  # fmt: skip
    s2 = float(_type2(mechanism, states.theta.T, p).min())
    mm = _guarded(mass_matrix_figures, F, p, states.theta.T)
    rounded = _closed_to_rounding(mechanism, states, p)
    skew_states = _first(_subset(states, rounded), 100)
    sk = _guarded(skew_symmetry_check, F, p, skew_states)
    if "not_run" not in sk:
        sk["not_closed_to_rounding"] = int((~rounded).sum())
        sk["min_type2_measure"] = float(_type2(mechanism, skew_states.theta.T, p).min())
    return {"mass_matrix": mm if "not_run" in mm else {**mm, "min_type2_measure": s2},
            "skew_symmetry": sk,
            **out, "kinematics": _guarded(kinematics_check, mechanism, states),
            "backends": _guarded(backend_check, mechanism, _first(states, 50)),
            "mujoco": _guarded(mujoco_check, mechanism, _first(states, 50))}  # fmt: skip


#: What a failure of each check would mean, shown under the report's table for a failed one.
MEANINGS: dict[str, str] = {
    "mass_matrix": "a wrong model: the kinetic energy is not a positive quadratic form of the "
    "rates (a mass, an inertia or the velocity map W wrong)",
    "skew_symmetry": "a wrong model: C_a is not the Christoffel form of M_a (the Coriolis "
    "terms do not follow from the kinetic energy)",
    "energy": "a wrong model (the forces are not those of T and V: M_a, C_a and G_a "
    "inconsistent), unless the span says the motion neared a singularity, where the "
    "integrator's error grows past its allowance (a numerical limit)",
    "loop_closure": "wrong passive angles (the closure is not solved), or a numerical limit: "
    "a state so near a type-2 singularity that rounding exceeds the allowance",
    "ik_fk": "a numerical limit of the numeric inverse kinematics (its Newton steps stopped "
    "short on an ill-conditioned Jacobian), not a wrong dynamic model",
    "sympy_vs_casadi": "the code generation changed the expressions (a wrong generated model), "
    "or cancellation beyond rounding near a singularity (a numerical limit)",
    "c_vs_casadi": "the C export computes something else than CasADi (an export bug), or the "
    "compiler's floating-point contraction exceeds rounding (a numerical limit)",
    "mujoco_soft": "our dynamics and MuJoCo's model of the same description disagree by more "
    "than its soft constraint explains: a wrong model (ours or the generated MJCF)",
    "mujoco_exact": "a wrong model: θ̈_a is not the rigid solve of MuJoCo's own terms; or a "
    "numerical limit where the rigid solve's matrix is near singular",
}


def _verdict(name: str, description: str, figures: dict, measured, required, passed) -> Verdict:
    """A verdict, or ``not run: reason`` where the figures say the check could not run
    (``measured``, ``required``, ``passed`` are then not evaluated: callables of nothing)."""
    meaning = MEANINGS[name.removesuffix("_without_gravity")]
    if "not_run" in figures:
        return Verdict(name, description, f"not run: {figures['not_run']}", "", None, meaning)
    # bool(): a NumPy comparison gives np.bool_, which `passed is False` would not catch.
    return Verdict(name, description, measured(), required(), bool(passed()), meaning)


def _matrix_verdicts(c: dict) -> list[Verdict]:
    mm, sk = c["mass_matrix"], c["skew_symmetry"]

    def skew_allowed() -> float:
        return ROUNDINGS * EPS * sk["max_abs_M_dot"] / sk["min_type2_measure"] ** 2

    def mm_floor() -> float:
        return ROUNDINGS * EPS * mm["max_eigenvalue"]

    return [
        _verdict("mass_matrix", f"M_a symmetric positive definite, {mm.get('points', 0)} random valid states", mm,
                 lambda: f"min eigenvalue {_g(mm['min_eigenvalue'])} kg m², asymmetry {_g(mm['max_asymmetry'])}",
                 lambda: f"min eigenvalue > {_g(mm_floor())}, asymmetry ≤ {_g(mm_floor())} "
                         f"({ROUNDINGS} ε × max eigenvalue {_g(mm['max_eigenvalue'])})",
                 lambda: mm["min_eigenvalue"] > mm_floor() and mm["max_asymmetry"] <= mm_floor()),
        _verdict("skew_symmetry", f"Ṁ_a − 2C_a skew-symmetric (Ṁ_a by AD), {sk.get('states', 0)} states"
                 + (f" where the loop closes to rounding ({sk['not_closed_to_rounding']} sampled states, where "
                    "Newton's steps stopped short of it within their acceptance, left out: there AD differentiates "
                    "the unfinished steps)" if sk.get("not_closed_to_rounding") else ""), sk,
                 lambda: f"max abs(N + Nᵀ) = {_g(sk['max_abs_symmetric_part'])}",
                 lambda: f"≤ {_g(skew_allowed())} ({ROUNDINGS} ε × max abs Ṁ_a {_g(sk['max_abs_M_dot'])} / "
                         f"min type-2 measure {_g(sk['min_type2_measure'])}²)",
                 lambda: sk["max_abs_symmetric_part"] <= skew_allowed()),
    ]  # fmt: skip


def _energy_verdicts(c: dict) -> list[Verdict]:
    out = []
    for key, label in (("energy", "T + V conserved in free motion"),
                       ("energy_without_gravity", "T conserved in free motion, gravity set to 0")):  # fmt: skip
        e = c.get(key)
        if e is None:
            continue
        span = ("" if "not_run" in e else
                f" from θa = ({', '.join(f'{v:.3g}' for v in e['start_rad'])}) rad, {e['duration_s']:g} s of {e['requested_s']:g} "
                f"({'the whole span' if e['stopped'] is None else e['stopped']}), CVODES tol {e['integrator_tolerance']:g}")  # fmt: skip
        out.append(_verdict(
            "energy" if key == "energy" else key, label + span, e,
            lambda e=e: f"drift {_g(e['max_relative_drift'])} of max T {_g(e['max_kinetic_energy_J'])} J "
                        f"(V range {_g(e['potential_energy_range_J'])} J, travel {_g(e['joint_travel_rad'])} rad, "
                        f"min type-2 measure {_g(e['min_type2_measure'])})",
            lambda e=e: f"≤ {_g(e['allowed_drift'])} ({ENERGY_STEP_FACTOR} × tol × {e['integrator_steps']} steps)",
            lambda e=e: e["max_relative_drift"] <= e["allowed_drift"]))  # fmt: skip
    return out


def _kinematics_verdicts(c: dict) -> list[Verdict]:
    kin, out = c["kinematics"], []
    if "not_run" in kin or kin["max_loop_closure_m"] is not None:
        out.append(_verdict("loop_closure", f"loop closure at fk(θa), {kin.get('states', 0)} states", kin,
                            lambda: f"max residual {_g(kin['max_loop_closure_m'])} m "
                                    f"({_g(kin['loop_closure_worst_ratio'])} of its state's allowance at worst)",
                            lambda: f"each ≤ {ROUNDINGS} ε × length scale / type-2 measure"
                                    + (f" + {kin['newton_acceptance_m']:g} m (Newton's acceptance; {kin['short_of_rounding']} "
                                       "states short of rounding)" if kin["newton"] else "")
                                    + f", up to {_g(kin['max_loop_closure_allowed_m'])} m",
                            lambda: kin["loop_closure_worst_ratio"] <= 1))  # fmt: skip
    if "not_run" in kin or kin["ik_other_branch"] is not None:
        err = kin.get("max_ik_fk_error_rad")
        desc = ("ik(fk(θa)) = θa" if "not_run" in kin else
                f"ik(fk(θa)) = θa (numeric ik, its seed's branch: of {kin['states']} states "
                f"{kin['ik_other_branch']} lie on another branch and {kin['ik_not_reached']} are not "
                "reached from the seed, a path that validation refuses; neither is compared)")  # fmt: skip
        if err is None and "not_run" not in kin:
            out.append(
                Verdict(
                    "ik_fk",
                    desc,
                    "not run: no state on the seed's branch (a description's ik_seed_rad sets it)",
                    "",
                    None,
                    MEANINGS["ik_fk"],
                )
            )
        else:
            out.append(_verdict("ik_fk", desc, kin,
                                lambda: f"max error {_g(err)} rad ({_g(kin['ik_fk_worst_ratio'])} of its "
                                        "state's allowance at worst)",
                                lambda: f"each ≤ 2 ‖J⁻¹‖ × its residual fk(ik) − P + {ROUNDINGS} ε (‖J⁻¹‖ × position scale + π), up to "
                                        f"{_g(kin['max_ik_fk_allowed_rad'])} rad",
                                lambda: kin["ik_fk_worst_ratio"] <= 1))  # fmt: skip
    return out


def _backend_verdicts(c: dict) -> list[Verdict]:
    be = c["backends"]

    def required() -> str:
        return (f"≤ {_g(be['allowed'])} ({ROUNDINGS} ε / min type-2 measure "
                f"{_g(be['min_type2_measure'])}²)")  # fmt: skip

    c_fig = be if "not_run" in be or be["c_vs_casadi"] is not None else {"not_run": "no C compiler"}
    return [
        _verdict("sympy_vs_casadi", f"sympy lambdify vs CasADi (M_a, C_a, G_a), {be.get('states', 0)} states", be,
                 lambda: f"max relative difference {_g(be['sympy_vs_casadi'])}", required,
                 lambda: be["sympy_vs_casadi"] <= be["allowed"]),
        _verdict("c_vs_casadi", "compiled C export vs CasADi (every output of every exported function)", c_fig,
                 lambda: f"max relative difference {_g(be['c_vs_casadi'])}", required,
                 lambda: be["c_vs_casadi"] <= be["allowed"]),
    ]  # fmt: skip


def _mujoco_verdicts(c: dict) -> list[Verdict]:
    mj = c["mujoco"]
    if "not_run" in mj and mj["not_run"] == "mujoco not installed":
        return [Verdict("mujoco", "MuJoCo cross-check", "not run: mujoco not installed", "", None)]
    version = f" {mj['mujoco']}" if mj.get("mujoco") else ""

    def exact_rule() -> str:
        return (f"each state ≤ {ROUNDINGS} ε × condition of the rigid solve (up to "
                f"{_g(mj['max_kkt_condition'])}) × acceleration scale, up to "
                f"{_g(mj['exact_allowed_relative'])} relative")  # fmt: skip

    def soft_rule() -> str:
        rule = (f"each state ≤ {SOFT_FACTOR} × the soft-constraint deviation its impedance predicts "
                f"(solref {mj['solref']}, solimp {mj['solimp']}) + the exact allowance"
                if mj["closed"] else "no closure, nothing soft: the exact allowance")  # fmt: skip
        return f"{rule}, up to {_g(mj['soft_allowed_relative'])} relative"

    return [
        _verdict("mujoco_soft", f"θ̈a vs MuJoCo{version} `mj_forward` (model generated from the "
                 f"description), {mj.get('states', 0)} states", mj,
                 lambda: f"max relative difference {_g(mj['soft_max_relative'])} "
                         f"({_g(mj['soft_worst_ratio'])} of its state's allowance at worst)",
                 soft_rule, lambda: mj["soft_worst_ratio"] <= 1),
        _verdict("mujoco_exact", "θ̈a vs the exact rigid solve from MuJoCo's own terms", mj,
                 lambda: f"max relative difference {_g(mj['exact_max_relative'])} "
                         f"({_g(mj['exact_worst_ratio'])} of its state's allowance at worst)",
                 exact_rule, lambda: mj["exact_worst_ratio"] <= 1),
    ]  # fmt: skip


def verdicts(c: dict) -> list[Verdict]:
    """Judge the figures of :func:`run_all`, each against the allowance computed for this
    mechanism (DESIGN §15, "Allowances"); a check that could not run is ``passed=None``."""
    return [*_matrix_verdicts(c), *_energy_verdicts(c), *_kinematics_verdicts(c),
            *_backend_verdicts(c), *_mujoco_verdicts(c)]  # fmt: skip
