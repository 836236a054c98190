"""Checks of the derived dynamics that could fail, each returning its measured figures.

The tests assert tolerances on these figures; the derivation report prints them.
No check asserts anything itself: each measures.

* :func:`mass_matrix_check`: M_a symmetric positive definite over a grid of
  configurations.
* :func:`skew_symmetry_check`: M_a_dot - 2 C_a skew-symmetric, M_a_dot by
  automatic differentiation.
* :func:`energy_check`: kinetic energy conserved in free motion (no torque, no
  friction) under a tight-tolerance variable-step integrator (CVODES).
* :func:`kinematics_check`: loop closure at fk(theta), and ik(fk(theta)) = theta.
* :func:`backend_check`: sympy-lambdify, CasADi and compiled C agree.
* :func:`two_link_check`: the two-link arm against its textbook M and C.
* :func:`mujoco_check`: theta_a_ddot against MuJoCo, soft and exact.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from ..codegen.toolchain import c_compiler, compile_shared
from .c_export import CTarget, five_bar_target, write_c
from .model import SINGULARITY_TOLERANCE
from .mujoco_model import MujocoFiveBar, routed_warnings
from .parameters import FiveBarParameters

#: Tolerance each figure must meet: the tests assert these, the report prints them.
TOLERANCES: dict[str, float] = {
    "symmetry": 1e-14,  # max |M_a - M_a^T|, kg m^2 (entries ~0.02: a few ulp)
    "skew_symmetry": 1e-10,  # max |N + N^T|, kg m^2/s
    "energy_drift": 1e-8,  # relative, over 2 s
    "loop_closure": 1e-12,  # m
    "ik_fk": 1e-12,  # rad
    "sympy_vs_casadi": 1e-12,  # relative
    "c_vs_casadi": 1e-12,  # absolute
    "two_link": 1e-12,  # relative
    "mujoco_soft": 5e-5,  # relative: MuJoCo's equality constraints are soft
    "mujoco_exact": 1e-9,  # relative: rigid solve from MuJoCo's own terms
}

#: Centre of the sampled region: the paper's circle (DESIGN §4).
REGION_CENTRE = (0.066, 0.17)
REGION_RADIUS = 0.05


@dataclass(frozen=True)
class States:
    """Random valid states: actuated angles, rates and torques of shape (k, n_a) each,
    passive angles (k, n_passive)."""

    theta: np.ndarray
    passive: np.ndarray
    dtheta: np.ndarray
    tau: np.ndarray


def sample_states(
    functions: dict[str, ca.Function], p: np.ndarray, n: int = 200, seed: int = 0
) -> States:
    """``n`` states with the end-effector uniform in a disc about the paper's circle.

    Angular rates are uniform in [-5, 5] rad/s, torques in [-2, 2] N m.
    """
    rng = np.random.default_rng(seed)
    r = REGION_RADIUS * np.sqrt(rng.uniform(0, 1, n))
    a = rng.uniform(0, 2 * np.pi, n)
    pts = np.stack([REGION_CENTRE[0] + r * np.cos(a), REGION_CENTRE[1] + r * np.sin(a)])
    theta = np.array(functions["ik"].map(n)(pts, p)).T
    passive = np.array(functions["fk"].map(n)(theta.T, p)[1]).T
    return States(theta, passive, rng.uniform(-5, 5, (n, 2)), rng.uniform(-2, 2, (n, 2)))


def _batched(fn: ca.Function, n: int, *args: np.ndarray, out: int = 0) -> np.ndarray:
    """Evaluate ``fn`` on ``n`` column-stacked inputs; output shape (n, rows, cols)."""
    res = fn.map(n)(*args)
    res = res[out] if isinstance(res, tuple | list) else res
    rows, cols = fn.size_out(out)
    # map() concatenates the n outputs horizontally: column k * cols + c is entry c of output k.
    return np.array(res).reshape(rows, n, cols).transpose(1, 0, 2)


def mass_matrix_check(
    functions: dict[str, ca.Function], p: np.ndarray, grid: int = 72
) -> dict[str, float]:
    """Eigenvalues and asymmetry of M_a over a grid of the actuated angles.

    The grid covers the whole torus [0, 2 pi)^2; configurations where the distal
    links cannot meet or that are within the singularity tolerance are dropped.
    """

    g = np.linspace(0, 2 * np.pi, grid, endpoint=False)
    theta = np.array(np.meshgrid(g, g)).reshape(2, -1)
    n = theta.shape[1]
    gap = np.array(functions["fk"].map(n)(theta, p)[2]).ravel()
    t1, t2 = (np.array(v).ravel() for v in functions["singularity"].map(n)(theta, p))
    keep = (gap >= 0) & (np.minimum(t1, t2) >= SINGULARITY_TOLERANCE)
    return mass_matrix_figures(functions, p, theta[:, keep])


def mass_matrix_figures(
    functions: dict[str, ca.Function], p: np.ndarray, theta: np.ndarray
) -> dict[str, float]:
    """Eigenvalues and asymmetry of M_a at the configurations ``theta`` (columns, shape
    (n_a, k)): ``points``, ``min_eigenvalue``, ``max_eigenvalue``, ``max_asymmetry``."""
    M = _batched(functions["M_a"], theta.shape[1], theta, p)
    eig = np.linalg.eigvalsh(M)
    return {
        "points": int(theta.shape[1]),
        "min_eigenvalue": float(eig.min()),
        "max_eigenvalue": float(eig.max()),
        "max_asymmetry": float(np.abs(M - M.transpose(0, 2, 1)).max()),
    }


def skew_symmetry_check(
    functions: dict[str, ca.Function], p: np.ndarray, states: States
) -> dict[str, float]:
    """max |N + N^T| for N = M_a_dot - 2 C_a, with M_a_dot = dM_a/dtheta . dtheta (AD)."""
    na = functions["M_a"].numel_in(0)
    th, dth, ps = ca.SX.sym("theta", na), ca.SX.sym("dtheta", na), ca.SX.sym("p", len(p))
    M = functions["M_a"](th, ps)
    N = ca.jtimes(M, th, dth) - 2 * functions["C_a"](th, dth, ps)
    n_fn = ca.Function("N", [th, dth, ps], [N, ca.jtimes(M, th, dth)])
    n = states.theta.shape[0]
    Ns = _batched(n_fn, n, states.theta.T, states.dtheta.T, p)
    Md = _batched(n_fn, n, states.theta.T, states.dtheta.T, p, out=1)
    sym = np.abs(Ns + Ns.transpose(0, 2, 1)).max()
    return {
        "states": n,
        "max_abs_symmetric_part": float(sym),
        "max_abs_M_dot": float(np.abs(Md).max()),
    }


def energy_check(
    functions: dict[str, ca.Function],
    p: np.ndarray,
    duration: float = 2.0,
    dtheta0: tuple[float, float] = (0.4, -0.3),
    tol: float = 1e-13,
) -> dict[str, float]:
    """Relative kinetic-energy drift in free motion from the circle's centre.

    The motion is integrated by CVODES (abstol = reltol = ``tol``) on a 1 ms
    output grid; the check also reports the smallest singularity measure met, so
    a reader sees the motion stayed in the regular workspace.
    """
    x = ca.SX.sym("x", 4)
    ps = ca.SX.sym("p", len(p))
    rhs = ca.vertcat(x[2:], functions["forward_dynamics"](x[:2], x[2:], 0, 0, ps))
    grid = np.linspace(0, duration, round(duration * 1000) + 1)
    integ = ca.integrator("free", "cvodes", {"x": x, "p": ps, "ode": rhs}, 0, grid[1:],
                          {"abstol": tol, "reltol": tol, "max_num_steps": 100000})  # fmt: skip
    theta0 = np.array(functions["ik"](REGION_CENTRE, p)).ravel()
    x0 = np.concatenate([theta0, dtheta0])
    xs = np.hstack([x0[:, None], np.array(integ(x0=x0, p=p)["xf"])])
    n = xs.shape[1]
    T = np.array(functions["kinetic_energy"].map(n)(xs[:2], xs[2:], p)).ravel()
    t1, t2 = (np.array(v).ravel() for v in functions["singularity"].map(n)(xs[:2], p))
    return {
        "duration_s": duration,
        "integrator_tolerance": tol,
        "initial_energy_J": float(T[0]),
        "max_relative_drift": float(np.abs(T - T[0]).max() / T[0]),
        "min_singularity_measure": float(min(t1.min(), t2.min())),
        "joint_travel_rad": float(np.abs(xs[:2] - x0[:2, None]).max()),
    }


def kinematics_check(
    functions: dict[str, ca.Function], p: np.ndarray, states: States
) -> dict[str, float]:
    """Loop-closure residual at fk(theta) (m) and |wrap(ik(fk(theta)) - theta)| (rad)."""
    n = states.theta.shape[0]
    phi = np.array(functions["loop_closure"].map(n)(states.theta.T, p))
    P = functions["fk"].map(n)(states.theta.T, p)[0]
    back = np.array(functions["ik"].map(n)(P, p))
    wrapped = np.angle(np.exp(1j * (back - states.theta.T)))
    return {
        "states": n,
        "max_loop_closure_m": float(np.abs(phi).max()),
        "max_ik_fk_error_rad": float(np.abs(wrapped).max()),
    }


def sympy_backend(linkage, kin) -> dict[str, object]:
    """NumPy functions of ``M_a`` and ``C_a`` by ``sympy.lambdify``, the checking backend.

    Returns
    -------
    dict
        ``passive(theta11, theta21, *p)``, ``M_a(theta11, theta12, theta21, theta22, *p)``,
        ``C_a(theta11, theta12, theta21, theta22, dtheta11, dtheta21, *p)``.
    """
    import sympy as sp  # here: a warm report reads the checks' verdicts without sympy

    q, params = list(linkage.q), list(linkage.parameters)
    return {
        "passive": sp.lambdify([*kin.theta_a, *params], list(kin.passive), "numpy", cse=True),
        "M_a": sp.lambdify([*q, *params], linkage.M_a, "numpy", cse=True),
        "C_a": sp.lambdify([*q, *linkage.dtheta_a, *params], linkage.C_a, "numpy", cse=True),
    }


def _max_rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


def compiled_functions(
    functions: dict[str, ca.Function], folder: Path, target: CTarget | None = None
) -> dict[str, ca.Function]:
    """Export ``functions`` to C in ``folder`` exactly as ``export`` does (the ``target``'s
    names, default the five-bar's ``fivebar_``), compile with the system compiler and load
    them under their own names."""
    target = target or five_bar_target()
    source = write_c(functions, folder, prefix=target.prefix, target=target)
    lib = compile_shared(source, folder / f"lib{target.basename}.so")
    return {name: ca.external(target.prefix + name, str(lib)) for name in functions}


def c_difference(
    functions: dict[str, ca.Function], compiled: dict[str, ca.Function], args: list[dict]
) -> float:
    """Largest absolute difference between ``functions`` and their ``compiled`` twins over
    every output, each called with the inputs it names from every dict of ``args``."""
    worst = 0.0
    for values in args:
        for name, fn in functions.items():
            ins = [values[fn.name_in(i)] for i in range(fn.n_in())]
            for x, y in zip(fn.call(ins), compiled[name].call(ins), strict=True):
                worst = max(worst, float(np.abs(np.array(x) - np.array(y)).max(initial=0)))
    return worst


def state_inputs(functions: dict[str, ca.Function], p: np.ndarray, states: States) -> list[dict]:
    """Every input a generated function may name, per state: ``theta``, ``dtheta``, ``tau``,
    zero ``f``, ``p`` and ``P = fk(theta)`` (what ``ik`` takes)."""
    return [{"theta": th, "dtheta": dth, "tau": tau, "f": np.zeros(len(th)), "p": p,
             "P": np.array(functions["fk"](th, p)[0]).ravel()}
            for th, dth, tau in zip(states.theta, states.dtheta, states.tau, strict=True)]  # fmt: skip


def backend_check(
    functions: dict[str, ca.Function], p: np.ndarray, states: States, linkage, kin
) -> dict[str, float | None]:
    """Largest relative differences between backends on ``states``.

    ``sympy_vs_casadi`` compares lambdify (with its own closed-form passive
    angles) with CasADi for M_a and C_a; ``c_vs_casadi`` is the largest absolute
    difference between the compiled C export and CasADi over every output of
    every function (None when no C compiler is found).
    """

    ref = sympy_backend(linkage, kin)
    worst = 0.0
    for th, dth in zip(states.theta, states.dtheta, strict=True):
        pas = ref["passive"](*th, *p)
        q = (th[0], pas[0], th[1], pas[1])
        worst = max(
            worst, _max_rel(np.asarray(ref["M_a"](*q, *p)), np.array(functions["M_a"](th, p)))
        )
        worst = max(
            worst,
            _max_rel(np.asarray(ref["C_a"](*q, *dth, *p)), np.array(functions["C_a"](th, dth, p))),
        )
    out: dict[str, float | None] = {
        "states": len(states.theta),
        "sympy_vs_casadi": worst,
        "c_vs_casadi": None,
    }
    if c_compiler() is None:
        return out
    with tempfile.TemporaryDirectory() as tmp:
        out["c_vs_casadi"] = c_difference(
            functions, compiled_functions(functions, Path(tmp)), state_inputs(functions, p, states)
        )
    return out


def two_link_check(n: int = 50, seed: int = 1) -> dict[str, float | bool]:
    """The two-link arm's derived M and C against the textbook, symbolically and numerically."""
    import sympy as sp

    from fivebar_smc.derivation.models import two_link_arm, two_link_textbook

    from .functions import serial_functions

    arm = two_link_arm().derive()
    M_ref, C_ref = two_link_textbook()
    exact = bool(
        all(sp.simplify(e) == 0 for e in (arm.M_a - M_ref))
        and all(sp.simplify(e) == 0 for e in (arm.C_a - C_ref))
    )
    fns = serial_functions(arm)
    rng = np.random.default_rng(seed)
    syms = [*arm.q, *arm.qd, *arm.parameters]
    m_ref = sp.lambdify(syms, M_ref, "numpy")
    c_ref = sp.lambdify(syms, C_ref, "numpy")
    worst = 0.0
    for _ in range(n):
        q, qd = rng.uniform(-np.pi, np.pi, 2), rng.uniform(-5, 5, 2)
        pv = rng.uniform(0.1, 2.0, len(arm.parameters))
        worst = max(
            worst, _max_rel(np.array(fns["M_a"](q, pv)), np.asarray(m_ref(*q, *qd, *pv), float))
        )
        worst = max(
            worst, _max_rel(np.array(fns["C_a"](q, qd, pv)), np.asarray(c_ref(*q, *qd, *pv), float))
        )
    return {"symbolically_equal": exact, "samples": n, "max_relative_difference": worst}


def mujoco_check(
    functions: dict[str, ca.Function], params: FiveBarParameters, states: States
) -> dict[str, float | str] | None:
    """theta_a_ddot against MuJoCo: plain ``mj_forward`` (soft constraint) and the exact
    constrained solve from MuJoCo's own M, bias, constraint Jacobian and J_dot v.

    Returns None when MuJoCo is not installed.
    """
    try:
        import mujoco
    except ImportError:
        return None

    mj = MujocoFiveBar(params)
    p = params.vector()
    soft = exact = 0.0
    with routed_warnings():
        for th, pas, dth, tau in zip(
            states.theta, states.passive, states.dtheta, states.tau, strict=True
        ):
            ours = np.array(functions["forward_dynamics"](th, dth, tau, np.zeros(2), p)).ravel()
            mj.set_active_state(th, dth, pas)
            soft = max(soft, _max_rel(mj.soft_acceleration(tau), ours))
            exact = max(exact, _max_rel(mj.exact_acceleration(tau), ours))
    return {
        "mujoco": mujoco.__version__,
        "states": len(states.theta),
        "soft_max_relative": soft,
        "exact_max_relative": exact,
    }


def run_all(
    functions: dict[str, ca.Function], params: FiveBarParameters | None = None
) -> dict[str, object]:
    """Every check on the true plant (and M_a also on the r_hat = 0.9 r model)."""
    from fivebar_smc.derivation.models import five_bar, five_bar_kinematics

    params = params or FiveBarParameters()
    p = params.vector()
    states = sample_states(functions, p)
    return {
        "mass_matrix": mass_matrix_check(functions, p),
        "mass_matrix_estimated": mass_matrix_check(functions, params.with_com_scale(0.9).vector()),
        "skew_symmetry": skew_symmetry_check(functions, p, states),
        "energy": energy_check(functions, p),
        "kinematics": kinematics_check(functions, p, states),
        "backends": backend_check(functions, p, states, five_bar().derive(), five_bar_kinematics()),
        "two_link": two_link_check(),
        "mujoco": mujoco_check(functions, params, states),
    }


@dataclass(frozen=True)
class Verdict:
    """One check's outcome: ``passed`` is None when the check could not run."""

    name: str
    description: str
    measured: str
    required: str
    passed: bool | None
    #: What a failure would mean (a wrong model, or a numerical limit met): the report says it.
    meaning: str = ""


def _g(x: float) -> str:
    return f"{x:.3g}"


def verdicts(c: dict) -> list[Verdict]:
    """Compare the figures of :func:`run_all` with :data:`TOLERANCES`."""
    T = TOLERANCES
    mm, mme, sk, en = c["mass_matrix"], c["mass_matrix_estimated"], c["skew_symmetry"], c["energy"]
    kin, be, tl, mj = c["kinematics"], c["backends"], c["two_link"], c["mujoco"]
    out = [
        Verdict("mass_matrix", "M_a symmetric positive definite (true plant), "
                f"{mm['points']} grid points of [0, 2π)² away from singularities",
                f"min eigenvalue {_g(mm['min_eigenvalue'])} kg m², asymmetry {_g(mm['max_asymmetry'])}",
                f"min eigenvalue > 0, asymmetry ≤ {T['symmetry']:g}",
                mm["min_eigenvalue"] > 0 and mm["max_asymmetry"] <= T["symmetry"]),
        Verdict("mass_matrix_estimated", f"M_a symmetric positive definite (r̂ = 0.9 r), {mme['points']} points",
                f"min eigenvalue {_g(mme['min_eigenvalue'])} kg m²", "> 0", mme["min_eigenvalue"] > 0),
        Verdict("skew_symmetry", f"Ṁ_a − 2C_a skew-symmetric (Ṁ_a by AD), {sk['states']} random states",
                f"max abs(N + Nᵀ) = {_g(sk['max_abs_symmetric_part'])} (max abs Ṁ_a {_g(sk['max_abs_M_dot'])})",
                f"≤ {T['skew_symmetry']:g}", sk["max_abs_symmetric_part"] <= T["skew_symmetry"]),
        Verdict("energy", f"kinetic energy conserved in free motion, {en['duration_s']:g} s, "
                f"CVODES tol {en['integrator_tolerance']:g}",
                f"relative drift {_g(en['max_relative_drift'])} (travel {_g(en['joint_travel_rad'])} rad, "
                f"min singularity measure {_g(en['min_singularity_measure'])})",
                f"≤ {T['energy_drift']:g}", en["max_relative_drift"] <= T["energy_drift"]),
        Verdict("loop_closure", f"loop closure at fk(θa), {kin['states']} random states",
                f"max residual {_g(kin['max_loop_closure_m'])} m", f"≤ {T['loop_closure']:g}",
                kin["max_loop_closure_m"] <= T["loop_closure"]),
        Verdict("ik_fk", "ik(fk(θa)) = θa", f"max error {_g(kin['max_ik_fk_error_rad'])} rad",
                f"≤ {T['ik_fk']:g}", kin["max_ik_fk_error_rad"] <= T["ik_fk"]),
        Verdict("sympy_vs_casadi", f"sympy lambdify vs CasADi (M_a, C_a), {be['states']} states",
                f"max relative difference {_g(be['sympy_vs_casadi'])}", f"≤ {T['sympy_vs_casadi']:g}",
                be["sympy_vs_casadi"] <= T["sympy_vs_casadi"]),
        Verdict("c_vs_casadi", "compiled C export vs CasADi (every output of every function)",
                "not run: no C compiler" if be["c_vs_casadi"] is None
                else f"max absolute difference {_g(be['c_vs_casadi'])}", f"≤ {T['c_vs_casadi']:g}",
                None if be["c_vs_casadi"] is None else be["c_vs_casadi"] <= T["c_vs_casadi"]),
        Verdict("two_link", "two-link serial arm vs textbook M, C (Spong et al. §7.4.1)",
                f"symbolically equal: {'yes' if tl['symbolically_equal'] else 'no'}; "
                f"max relative difference {_g(tl['max_relative_difference'])}", f"≤ {T['two_link']:g}",
                tl["symbolically_equal"] and tl["max_relative_difference"] <= T["two_link"]),
    ]  # fmt: skip
    if mj is None:
        out.append(
            Verdict("mujoco", "MuJoCo cross-check", "not run: mujoco not installed", "", None)
        )
    else:
        out += [
            Verdict("mujoco_soft", f"θ̈a vs MuJoCo {mj['mujoco']} `mj_forward` (soft equality "
                    f"constraint), {mj['states']} states", f"max relative difference {_g(mj['soft_max_relative'])}",
                    f"≤ {T['mujoco_soft']:g}", mj["soft_max_relative"] <= T["mujoco_soft"]),
            Verdict("mujoco_exact", "θ̈a vs exact constrained solve from MuJoCo's M, bias, "
                    "constraint Jacobian and J̇v", f"max relative difference {_g(mj['exact_max_relative'])}",
                    f"≤ {T['mujoco_exact']:g}", mj["exact_max_relative"] <= T["mujoco_exact"]),
        ]  # fmt: skip
    return out
