"""CasADi functions of any described mechanism, open or closed chain (DESIGN §15).

:func:`mechanism_functions` gives a mechanism from its description
(:mod:`fivebar_smc.derivation.description`) the functions the five-bar has
(:data:`~fivebar_smc.toolbox.dynamics.signatures.SIGNATURES`), with the same names and
meanings, for ``n`` actuated joints, ``k`` passive coordinates and a task space of
size ``m`` (2 for a point, 3 with the orientation):

* the passive angles solve the loop closure. Where every closure is a *dyad* (each
  side ends in one passive link hanging from a joint the actuated angles place: the
  five-bar, a four-bar) they come in closed form, as the intersection of two
  circles on the side of the description's ``branch``; otherwise by Newton's
  method, a fixed number of steps from the description's seed;
* the inverse kinematics is numeric: Newton's method on ``fk(theta) = P`` by
  continuation from the description's ``ik_seed_rad`` (the seed's branch), unrolled into
  an SX expression, so that a desired path through it is an SX function of time with
  derivatives by AD;
* the singularity measures are in [0, 1], 0 singular: ``type2`` (parallel) the Hadamard
  ratio ``|det A| / prod_j |a_j|`` of the passive block of ``Phi_q`` (the sine of the angle
  between the columns for a 2 x 2 block: for the five-bar, its own
  ``|sin(theta12 - theta22)|``), ``type1`` (serial) the smallest ratio of the tip speed
  that turns a joint at unit rate to the joint's own lever (:func:`_singularity_measures`;
  for the five-bar, its own ``min_i |sin(theta_i2 - theta_i1)|``). They need no
  eigen-solver, so they are CasADi expressions of any size.
"""

from __future__ import annotations

import casadi as ca

from fivebar_smc.derivation.description import MechanismDescription
from fivebar_smc.derivation.expressions import as_expression
from fivebar_smc.derivation.linkage import Link, PlanarLinkage

from .functions import reduced_dynamics
from .mechanism_record import LINK_FIELDS, MechanismRecord
from .sympy_casadi import to_casadi

#: Newton steps on the loop closure where no closed form applies (quadratic convergence:
#: from a seed within the branch's basin, 12 steps reach rounding).
NEWTON_STEPS = 12
#: The numeric inverse kinematics' continuation: stages from the seed's point to the target,
#: Newton steps per stage, and steps at the target (quadratic convergence: about 6 reach
#: rounding; the rest cost nothing at run time, a path is sampled once).
IK_STAGES = 8
IK_STEPS_PER_STAGE = 3
IK_FINAL_STEPS = 12
#: A closure residual above this (m) after Newton's steps means the loop cannot close.
CLOSURE_TOLERANCE = 1e-9


def _dyads(linkage: PlanarLinkage) -> list[tuple[tuple[str, str], tuple[str, str]]] | None:
    """Per closure, for each side, ``(passive link, link before it or None)``, where every
    closure is a dyad covering each passive coordinate once; None otherwise."""
    names = [s.name.removeprefix("theta") for s in linkage.q]
    passive = {names[i] for i in linkage.passive_index}
    out, covered = [], []
    for a, b in linkage.closures:
        sides = []
        for point in (a, b):
            for chain in linkage.chains:
                links = [lk.name for lk in chain.links]
                end = len(links) - 1 if chain.name == point else (
                    links.index(point) if point in links else None)  # fmt: skip
                if end is None:
                    continue
                before = links[:end]
                if links[end] not in passive or any(x in passive for x in before):
                    return None
                sides.append((links[end], before[-1] if before else None))
        out.append(tuple(sides))
        covered += [s[0] for s in sides]
    if sorted(covered) != sorted(passive):
        return None
    return out


def solves_by_newton(description: MechanismDescription) -> bool:
    """Whether the passive angles come from Newton's steps (not in closed form): a closed
    chain whose closures are not all dyads, or whose description asks for ``newton``."""
    linkage = description.linkage
    if not linkage.passive_index:
        return False
    return description.solver != "auto" or _dyads(linkage) is None


def _hadamard_ratio(A: ca.SX) -> ca.SX:
    """``|det A| / prod_j |A[:, j]|`` of a square ``A``: in [0, 1], 0 exactly where ``A`` loses
    rank, 1 where its columns are orthogonal, and unchanged by scaling a column (so the
    lengths of the links do not enter). For the five-bar's passive block it is
    ``|sin(theta12 - theta22)|``, the five-bar's own type-2 measure."""
    norms = [ca.norm_2(A[:, j]) for j in range(A.shape[1])]
    product = norms[0]
    for v in norms[1:]:
        product = product * v
    return ca.fabs(ca.det(A)) / ca.fmax(product, 1e-300)


def _singularity_measures(
    linkage: PlanarLinkage,
    description: MechanismDescription,
    theta: ca.SX,
    params: dict,
    passive: ca.SX,
    n: int,
) -> tuple[ca.SX, ca.SX]:
    """The type-1 (serial) and type-2 (parallel) measures at the solved configuration.

    Type 2 is the Hadamard ratio of the passive block ``Phi_p`` of the closure's Jacobian: 0
    where the passive angles cannot be solved from the actuated ones.

    Type 1 is ``min_j 1 / (l_j |row_j(J^-1)|)``, at most 1: ``1 / |row_j(J^-1)|`` is the
    smallest tip speed that turns actuated joint ``j`` at 1 rad/s, and ``l_j``, the length of
    the link the joint drives, the speed it gives that link's end; 0 exactly where the task
    Jacobian ``J`` loses rank (some motion of the joints leaves the tip still: a leg stretched
    out or folded). ``J^-1`` is read from the inverse kinematics' own Jacobian
    ``K = d(phi, P) / d(theta, q_p)``, ``theta_dot = K^-1 (0, P_dot)``, which stays finite at
    a type-2 singularity (where ``J`` itself blows up), so the two kinds are told apart. For
    the five-bar it is its own ``min_i |sin(theta_i2 - theta_i1)|``, and for a two-link arm
    in absolute angles the sine of the angle between its links. The Hadamard ratio of
    ``J`` would not do: at the five-bar's type-1 singularity a column of ``J`` vanishes with
    its determinant and the ratio keeps the type-2 value. An orientation row (rad) beside
    position rows (m) is scaled by the end link's length, the tip's speed per unit of its
    rate, so that the measure does not depend on the units.
    """
    passive_syms = [linkage.q[i] for i in linkage.passive_index]
    qp = ca.SX.sym("qp", len(passive_syms))
    symbols = {
        **params,
        **{linkage.q[i]: theta[c] for c, i in enumerate(linkage.active_index)},
        **{s: qp[c] for c, s in enumerate(passive_syms)},
    }
    task = _task_point(linkage, description, symbols)
    type1, type2 = ca.SX(1.0), ca.SX(1.0)
    phi = _closure_residual(linkage, symbols)
    if passive_syms:
        type2 = _hadamard_ratio(ca.jacobian(phi, qp))
    if task.numel() == n:
        scale = ca.vertcat(1, 1, _end_link_length(linkage, description, symbols))[:n]
        coordinates = ca.vertcat(theta, qp)
        K = ca.vertcat(
            ca.jacobian(phi, coordinates), ca.diag(scale) @ ca.jacobian(task, coordinates)
        )
        k = len(passive_syms)
        inverse = ca.solve(K, ca.vertcat(ca.SX(k, n), ca.SX.eye(n)))[:n, :]  # J^-1, rows theta
        lever = [to_casadi([_link(linkage, a).length], symbols)[0] for a in linkage.actuated]
        worst = ca.mmax(ca.vertcat(*[lever[j] * ca.norm_2(inverse[j, :]) for j in range(n)]))
        type1 = ca.fmin(1.0, 1.0 / ca.fmax(worst, 1e-300))
    at = (lambda e: ca.substitute(e, qp, passive)) if passive_syms else (lambda e: e)
    return at(type1), at(type2)


def _link(linkage: PlanarLinkage, name: str) -> Link:
    """The link called ``name``."""
    return next(lk for chain in linkage.chains for lk in chain.links if lk.name == name)


def _closure_residual(linkage: PlanarLinkage, symbols: dict) -> ca.SX:
    return ca.vertcat(*to_casadi(linkage.phi, symbols)) if linkage.closures else ca.SX(0, 1)


def mechanism_functions(description: MechanismDescription) -> dict[str, ca.Function]:
    """Every function of :func:`~fivebar_smc.toolbox.dynamics.signatures.mechanism_signatures`
    for ``description``'s mechanism.

    Parameters
    ----------
    description : MechanismDescription
        The mechanism; its linkage is derived here if it was not.

    Returns
    -------
    dict of str -> casadi.Function
        ``p`` last, in the order of ``description.defaults``.
    """
    linkage = description.linkage
    if not linkage.derived:
        linkage.derive()
    n, n_p = description.n, len(linkage.parameters)
    theta, dtheta = ca.SX.sym("theta", n), ca.SX.sym("dtheta", n)
    tau, f, p = ca.SX.sym("tau", n), ca.SX.sym("f", n), ca.SX.sym("p", n_p)
    params = {s: p[i] for i, s in enumerate(linkage.parameters)}
    q_of = {linkage.q[i]: theta[c] for c, i in enumerate(linkage.active_index)}
    angles: dict = {}
    passive_syms = [linkage.q[i] for i in linkage.passive_index]
    dyads = _dyads(linkage) if description.solver == "auto" else None
    if not passive_syms:
        passive, gap = ca.SX(0, 1), ca.SX(1.0)
    elif dyads is not None:
        passive, gap, angles = _closed_form(linkage, description, dyads, {**params, **q_of})
    else:
        passive, gap = _newton(linkage, description, {**params, **q_of}, passive_syms)
    q_of.update({s: passive[c] for c, s in enumerate(passive_syms)})
    for s in linkage.q:  # the actuated angles' sines and cosines, shared with the passive ones'
        if s not in angles and angles:
            angles[s] = (ca.sin(q_of[s]), ca.cos(q_of[s]))
    M, C = reduced_dynamics(linkage, q_of, dtheta, p, angles or None)
    symbols = {**params, **q_of}
    G = ca.vertcat(*to_casadi(linkage.G_a, {**symbols}, angles or None))
    V = to_casadi([linkage.potential_energy], symbols, angles or None)[0]
    phi = _closure_residual(linkage, symbols)
    task = _task_point(linkage, description, symbols)
    J = ca.jacobian(task, theta) if task.numel() else ca.SX(0, n)
    type1, type2 = _singularity_measures(linkage, description, theta, params, passive, n)
    ddtheta = ca.solve(M, tau - C @ dtheta - G - f)
    energy = 0.5 * ca.dot(dtheta, M @ dtheta)

    def fn(name: str, ins: dict[str, ca.SX], outs: dict[str, ca.SX]) -> ca.Function:
        return ca.Function(name, list(ins.values()), list(outs.values()), list(ins), list(outs))

    out = {
        "fk": fn("fk", {"theta": theta, "p": p},
                 {"P": task, "passive": passive, "closure_gap": gap}),
        "jacobian": fn("jacobian", {"theta": theta, "p": p}, {"J": J}),
        "loop_closure": fn("loop_closure", {"theta": theta, "p": p}, {"phi": phi}),
        "M_a": fn("M_a", {"theta": theta, "p": p}, {"M": M}),
        "C_a": fn("C_a", {"theta": theta, "dtheta": dtheta, "p": p}, {"C": C}),
        "gravity": fn("gravity", {"theta": theta, "p": p}, {"G": G}),
        "mass_coriolis": fn("mass_coriolis", {"theta": theta, "dtheta": dtheta, "p": p},
                            {"M": M, "C": C}),
        "forward_dynamics": fn("forward_dynamics", {"theta": theta, "dtheta": dtheta, "tau": tau,
                                                    "f": f, "p": p}, {"ddtheta": ddtheta}),
        "kinetic_energy": fn("kinetic_energy", {"theta": theta, "dtheta": dtheta, "p": p},
                             {"T": energy}),
        "potential_energy": fn("potential_energy", {"theta": theta, "p": p}, {"V": V}),
        "singularity": fn("singularity", {"theta": theta, "p": p},
                          {"type1": type1, "type2": type2}),
    }  # fmt: skip
    if task.numel() == n:
        out["ik"] = _numeric_ik(out["fk"], description, n, n_p)
    return out


def mechanism_record(description: MechanismDescription) -> MechanismRecord:
    """What a run needs of ``description``'s mechanism, as data (its linkage not derived).

    Parameters
    ----------
    description : MechanismDescription
        The parsed description.

    Returns
    -------
    MechanismRecord
        Its :attr:`~MechanismRecord.link_values` evaluates every link's length, centre of
        mass, mass and inertia from ``p``, in the order of ``description.defaults``.
    """
    linkage = description.linkage
    links = [(f"chains[{i}].links[{k}]", lk)
             for i, chain in enumerate(linkage.chains)
             for k, lk in enumerate(chain.links)]  # fmt: skip
    exprs = [[as_expression(getattr(lk, f)) for f in LINK_FIELDS] for _, lk in links]
    names = tuple(description.defaults)
    p = ca.SX.sym("p", len(names))
    symbols = {s: p[names.index(s.name)] for s in linkage.parameters}
    flat = to_casadi([e for row in exprs for e in row], symbols)
    texts = description.texts
    shown = tuple((key, {f: texts.get(f"{key}.{f}", str(e))
                         for f, e in zip(LINK_FIELDS, row, strict=True)})
                  for (key, _), row in zip(links, exprs, strict=True))  # fmt: skip
    frame = [
        (f"chains[{i}].base_m[{j}]", as_expression(x))
        for i, chain in enumerate(linkage.chains)
        for j, x in enumerate(chain.base)
    ]
    frame += [(f"gravity_m_s2[{j}]", as_expression(g)) for j, g in enumerate(linkage.gravity)]
    frame_flat = to_casadi([e for _, e in frame], symbols)
    return MechanismRecord(
        name=description.name,
        defaults=dict(description.defaults),
        roles=dict(description.roles),
        geometry=tuple(description.geometry),
        com=tuple(description.com),
        task_size=description.task_size,
        coordinates=tuple(s.name for s in linkage.q),
        active_index=tuple(linkage.active_index),
        passive_index=tuple(linkage.passive_index),
        closures=len(linkage.closures),
        ik_seed=tuple(description.ik_seed),
        links=shown,
        link_values_data=ca.Function("links", [p], [ca.vertcat(*flat)]).serialize(),
        frame=tuple((key, texts.get(key, str(e))) for key, e in frame),
        frame_values_data=ca.Function("frame", [p], [ca.vertcat(*frame_flat)]).serialize(),
    )


def _task_point(linkage: PlanarLinkage, description: MechanismDescription, symbols: dict) -> ca.SX:
    """The end-effector's position (and the absolute angle of its link) as CasADi."""
    if description.end_effector is None:
        return ca.SX(0, 1)
    exprs = list(linkage.point(description.end_effector))
    if description.orientation:
        link = description.end_effector
        for chain in linkage.chains:
            if chain.name == link:
                link = chain.links[-1].name
        exprs.append(linkage.absolute_angles()[link])
    return ca.vertcat(*to_casadi(exprs, symbols))


def _end_link_length(
    linkage: PlanarLinkage, description: MechanismDescription, symbols: dict
) -> ca.SX:
    """The length of the end-effector's link (m): the tip's speed per unit of its angular rate."""
    point = description.end_effector
    for chain in linkage.chains:
        names = [lk.name for lk in chain.links]
        if chain.name == point or point in names:
            link = chain.links[-1] if chain.name == point else chain.links[names.index(point)]
            return to_casadi([link.length], symbols)[0]
    raise ValueError(f"no chain or link named {point!r}")


def _closed_form(linkage, description, dyads, symbols):
    """Passive angles of dyad closures: each closing joint is where two circles meet."""
    names = [s.name.removeprefix("theta") for s in linkage.q]
    by_link = {lk.name: (chain, lk) for chain in linkage.chains for lk in chain.links}
    absolute = linkage.absolute_angles()

    def proximal(link: str) -> ca.SX:  # the joint the passive link hangs from, known
        chain, _ = by_link[link]
        joints = linkage.joint_positions(chain)
        k = [x.name for x in chain.links].index(link)
        return ca.vertcat(*to_casadi(list(joints[k]), symbols))

    values, gaps, angles = {}, [], {}
    for (side_a, side_b), branch in zip(dyads, description.branches, strict=True):
        (la_name, _), (lb_name, _) = side_a, side_b
        ka, kb = proximal(la_name), proximal(lb_name)
        la = to_casadi([by_link[la_name][1].length], symbols)[0]
        lb = to_casadi([by_link[lb_name][1].length], symbols)[0]
        d = kb - ka
        dist2 = ca.dot(d, d)
        dist = ca.sqrt(dist2)
        a = (la**2 - lb**2 + dist2) / (2 * dist)
        h = ca.sqrt(ca.fmax(la**2 - a**2, 0))
        sign = 1.0 if branch == "left" else -1.0
        perp = ca.vertcat(-d[1], d[0])
        joint = ka + (a * d + sign * h * perp) / dist
        gaps += [(la + lb) ** 2 - dist2, dist2 - (la - lb) ** 2]
        for link, k, length in ((la_name, ka, la), (lb_name, kb, lb)):
            direction = (joint - k) / length
            angle = ca.atan2(direction[1], direction[0])
            chain, _ = by_link[link]
            sym = linkage.q[names.index(link)]
            if chain.angles == "relative":
                before = absolute[link] - sym  # the absolute angle of the link before it
                angle = angle - to_casadi([before], symbols)[0]
            else:  # the dynamics read sin/cos of it: the direction, no trigonometric call
                angles[sym] = (direction[1], direction[0])
            values[sym] = angle
    passive = ca.vertcat(*[values[linkage.q[i]] for i in linkage.passive_index])
    gap = gaps[0]
    for g in gaps[1:]:
        gap = ca.fmin(gap, g)
    return passive, gap, angles


def _newton(linkage, description, symbols, passive_syms):
    """Passive angles by :data:`NEWTON_STEPS` Newton steps on ``phi = 0`` from the seed."""
    qp = ca.SX.sym("qp", len(passive_syms))
    phi = _closure_residual(linkage, {**symbols, **{s: qp[c] for c, s in enumerate(passive_syms)}})
    newton = qp - ca.solve(ca.jacobian(phi, qp), phi)
    x = ca.SX(ca.DM(description.passive_seed))
    for _ in range(NEWTON_STEPS):
        x = ca.substitute(newton, qp, x)
    residual = ca.substitute(phi, qp, x)
    return x, CLOSURE_TOLERANCE - ca.mmax(ca.fabs(residual))


def _numeric_ik(fk: ca.Function, description: MechanismDescription, n: int, n_p: int):
    """``ik(P, p) -> theta``: Newton's method on ``fk(theta) = P`` by continuation from the
    description's ``ik_seed_rad``, unrolled into one SX expression.

    The target moves from ``fk(seed)`` to ``P`` in :data:`IK_STAGES` equal steps with
    :data:`IK_STEPS_PER_STAGE` Newton steps each, then :data:`IK_FINAL_STEPS` at ``P``: so the
    solution follows the seed's branch along a straight line in task space (plain Newton
    from a fixed seed converges only near it). A desired path through it is an SX function
    of time whose derivatives (by AD through the converged steps) are exact to rounding; it
    runs wherever SX runs and exports to C. Where the line leaves the workspace or crosses a
    singularity the result does not reach ``P``: callers check ``fk(ik(P)) = P``."""
    theta, P, p = ca.SX.sym("theta", n), ca.SX.sym("P", n), ca.SX.sym("p", n_p)
    target = ca.SX.sym("target", n)
    residual = fk(theta, p)[0] - target
    newton = theta - ca.solve(ca.jacobian(residual, theta), residual)
    seed = ca.SX(ca.DM(description.ik_seed or (0.5,) * n))
    start = fk(seed, p)[0]
    x = seed
    stages = [start + (k / IK_STAGES) * (P - start) for k in range(1, IK_STAGES + 1)]
    for goal, steps in [*((g, IK_STEPS_PER_STAGE) for g in stages), (P, IK_FINAL_STEPS)]:
        for _ in range(steps):
            x = ca.substitute(newton, ca.vertcat(theta, target), ca.vertcat(x, goal))
    return ca.Function("ik", [P, p], [x], ["P", "p"], ["theta"])
