"""What the generated functions are: their names, inputs, outputs and meaning.

:data:`SIGNATURES` is the five-bar's (:mod:`fivebar_smc.toolbox.dynamics.functions`),
:func:`mechanism_signatures` any described mechanism's
(:mod:`fivebar_smc.toolbox.dynamics.mechanism_functions`), with its sizes. Both are the one
source of the exported C README, and what a cache entry's functions are loaded by; they
need no derivation, so loading the functions does not import sympy.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .mechanism_record import MechanismRecord

#: name -> (inputs with shapes, outputs with shapes, one-line meaning).
SIGNATURES: dict[str, tuple[str, str, str]] = {
    "fk": (
        "theta[2], p[17]",
        "P[2], passive[2], circle_gap",
        "forward kinematics in the working mode: end-effector P (m), passive angles "
        "(theta12, theta22); circle_gap < 0 where the distal links cannot meet",
    ),
    "ik": ("P[2], p[17]", "theta[2]", "inverse kinematics, elbows out"),
    "jacobian": ("theta[2], p[17]", "J[2x2]", "end-effector Jacobian, P_dot = J theta_dot"),
    "loop_closure": (
        "theta[2], p[17]",
        "phi[2]",
        "loop-closure residual B1 + l12 e(theta12) - B2 - l22 e(theta22) at fk(theta)",
    ),
    "M_a": ("theta[2], p[17]", "M[2x2]", "reduced mass matrix W^T M W"),
    "C_a": ("theta[2], dtheta[2], p[17]", "C[2x2]", "reduced Coriolis matrix W^T (M W_dot + C W)"),
    "mass_coriolis": (
        "theta[2], dtheta[2], p[17]",
        "M[2x2], C[2x2]",
        "M_a and C_a in one call, sharing their subexpressions",
    ),
    "forward_dynamics": (
        "theta[2], dtheta[2], tau[2], f[2], p[17]",
        "ddtheta[2]",
        "M_a^-1 (tau - C_a dtheta - f); f is friction or any other resisting torque",
    ),
    "kinetic_energy": ("theta[2], dtheta[2], p[17]", "T", "kinetic energy 1/2 dtheta^T M_a dtheta"),
    "gravity": ("theta[2], p[17]", "G[2]", "reduced gravity torques (zeros: the horizontal plane)"),
    "potential_energy": (
        "theta[2], p[17]",
        "V",
        "potential energy of gravity (0: the horizontal plane)",
    ),
    "singularity": (
        "theta[2], p[17]",
        "type1, type2",
        "distances to the singularities in [0, 1], 0 singular: type1 = min_i |sin(theta_i2 - "
        "theta_i1)| (a proximal and distal link aligned), type2 = |sin(theta12 - theta22)| "
        "(distal links aligned, M_a unbounded)",
    ),
}


def mechanism_signatures(record: MechanismRecord) -> dict[str, tuple[str, str, str]]:
    """The functions :func:`~fivebar_smc.toolbox.dynamics.mechanism_functions.mechanism_functions`
    builds: name -> (inputs, outputs, meaning), with the sizes of ``record``'s mechanism (the
    exported C README's source)."""
    n, k, m = record.n, len(record.passive_index), record.task_size
    n_p = len(record.defaults)
    th, p = f"theta[{n}]", f"p[{n_p}]"
    out = {
        "fk": (f"{th}, {p}", f"P[{m}], passive[{k}], closure_gap",
               "forward kinematics in the description's assembly mode: the end-effector P (m, "
               "and rad for an orientation), the passive angles (rad); closure_gap < 0 where "
               "the loop cannot close"),
        "jacobian": (f"{th}, {p}", f"J[{m}x{n}]", "end-effector Jacobian, P_dot = J theta_dot"),
        "loop_closure": (f"{th}, {p}", f"phi[{2 * record.closures}]",
                         "loop-closure residual at fk(theta)"),
        "M_a": (f"{th}, {p}", f"M[{n}x{n}]", "reduced mass matrix W^T M W"),
        "C_a": (f"{th}, dtheta[{n}], {p}", f"C[{n}x{n}]",
                "reduced Coriolis matrix W^T (M W_dot + C W)"),
        "gravity": (f"{th}, {p}", f"G[{n}]", "reduced gravity torques W^T dV/dq (N m)"),
        "mass_coriolis": (f"{th}, dtheta[{n}], {p}", f"M[{n}x{n}], C[{n}x{n}]",
                          "M_a and C_a in one call, sharing their subexpressions"),
        "forward_dynamics": (f"{th}, dtheta[{n}], tau[{n}], f[{n}], {p}", f"ddtheta[{n}]",
                             "M_a^-1 (tau - C_a dtheta - G_a - f); f is friction or any other "
                             "resisting torque"),
        "kinetic_energy": (f"{th}, dtheta[{n}], {p}", "T", "kinetic energy 1/2 dtheta^T M_a dtheta"),
        "potential_energy": (f"{th}, {p}", "V", "potential energy of gravity (J)"),
        "singularity": (f"{th}, {p}", "type1, type2",
                        "measures in [0, 1], 0 singular: type1 min_j 1 / (l_j |row_j(J^-1)|), l_j "
                        "the length of the link joint j drives (an orientation row times the end "
                        "link's length; 1 where the task is not square), type2 the Hadamard ratio "
                        "|det A| / prod |columns| of the passive block of Phi_q (1 without "
                        "closures)"),
    }  # fmt: skip
    if m == n:
        out["ik"] = (f"P[{m}], {p}", f"theta[{n}]",
                     "numeric inverse kinematics (Newton by continuation from the "
                     "description's ik_seed_rad, its branch; check fk(ik(P)) = P)")  # fmt: skip
    return out
