"""The paper's claims against what the runs measured, and the evidence for DESIGN §4's findings.

Every verdict is computed from the measured figures with the thresholds below; nothing is
tuned to look like the paper. :func:`judge` turns the paper's runs (those of
:func:`~.runs.run_all`) into the :class:`Findings` the report's text prints.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fivebar_smc.analysis.chatter import chattering
from fivebar_smc.analysis.stability import SlidingDynamics, controller_surfaces

from ...errors import InputError
from ...sim.run_setup import run_setup
from ...sim.scenario import BUILTIN
from ...storage.memo import memo
from ..report_tables import CHATTER_WINDOW, fmt, report_metrics, window_max
from .runs import SCENARIOS, Runs, continuity_ratios

#: The paper's accuracy claim (end-effector, m): "on the order of 1e-6 - 1e-7".
CLAIMED_ACCURACY_M = 1e-6
#: Continuity test: halve the step; the largest step-to-step change of a continuous
#: control shrinks (x 0.5 if Lipschitz, x 0.66 for the |e_dot|^0.6 term), that of a
#: discontinuous one does not (x 1). Below this ratio the control counts as continuous.
CONTINUITY_RATIO = 0.75
#: Adaptive gains have "converged" when they grew by less than this share over the last second.
CONVERGED_GROWTH = 0.01
#: Shortest horizon whose runs hold every window a verdict reads (steady [1, 3) s, and
#: 0.5 s after the disturbance at 3 s).
MIN_DURATION_S = 3.5

P, N = "paper", "nominal"
PROPOSED, PRINTED = "IFOTSMC full-order", "IFOTSMC printed"
RIVALS = ("RBFNN-SMC", "RBFNN-TSMC")
#: The verdict of a claim that the corrected surface meets only on ``nominal``.
ONLY_CORRECTED_NOMINAL = (
    "holds only with the corrected surface and without friction and disturbance"
)


@dataclass(frozen=True)
class Claim:
    """One row of the claims table."""

    claim: str
    measured: str
    verdict: str


def check_duration(duration: float | None) -> None:
    """Refuse a horizon too short for the verdicts' windows (:data:`MIN_DURATION_S`).

    Raises
    ------
    InputError
        ``duration`` (s) is given and shorter than :data:`MIN_DURATION_S`.
    """
    if duration is not None and not duration >= MIN_DURATION_S:
        raise InputError(
            f"duration={duration!r}: the verdicts read the steady window [1, 3) s and the "
            f"response to the disturbance at 3 s; needs at least {MIN_DURATION_S:g} s"
        )


def _worst_ee(runs: Runs, sc: str, lb: str) -> float | None:
    """Largest end-effector error (m) over the steady and after-disturbance windows."""
    vals = [window_max(runs[(sc, lb)], "ee", w) for w in ("steady", "disturbed")]
    vals = [v for v in vals if v is not None]
    return max(vals) if vals else None


def _accuracy_claim(runs: Runs) -> Claim:
    acc_p, acc_n = _worst_ee(runs, P, PROPOSED), _worst_ee(runs, N, PROPOSED)
    if runs[(P, PROPOSED)].diverged:
        verdict = "does not hold"
    elif acc_p is not None and acc_p <= CLAIMED_ACCURACY_M:
        verdict = "holds"
    elif acc_n is not None and acc_n <= CLAIMED_ACCURACY_M and not runs[(N, PROPOSED)].diverged:
        verdict = ONLY_CORRECTED_NOMINAL
    else:
        verdict = "does not hold"
    return Claim(
        "End-effector errors of 1e-6 – 1e-7 m under model error, friction and the disturbance",
        f"full-order IFOTSMC, max over [1, end]: {fmt(acc_p, ' m')} on `paper`, {fmt(acc_n, ' m')} on `nominal`; "
        f"printed surface: diverged at {fmt(runs[(P, PRINTED)].diverged_at_s, ' s')} on `paper`",
        verdict,
    )  # fmt: skip


_RATIOS = memo("step-halving ratios by horizon", 4)


def step_halving_ratios(runs: Runs) -> dict[str, float]:
    """:func:`~.runs.continuity_ratios` at the horizon of ``runs``' proposed run on ``paper``,
    run once a process (the report runs them while its workers still run)."""
    horizon = float(runs[(P, PROPOSED)].t[-1])
    if horizon not in _RATIOS:
        _RATIOS[horizon] = continuity_ratios(horizon)
    return dict(_RATIOS[horizon])


def _continuity_claims(runs: Runs) -> list[Claim]:
    """The proposed control is continuous, the rivals' chatter: from the step-halving runs."""
    ratios = step_halving_ratios(runs)
    rp, rs, rt = ratios[PROPOSED], ratios["RBFNN-SMC"], ratios["RBFNN-TSMC"]
    continuous = Claim(
        "The proposed method gives a continuous control signal",
        f"largest step-to-step change of u on `paper` in [1, 3) s shrinks by x{rp:.2f} when the step is halved "
        f"(continuous: < {CONTINUITY_RATIO}; SMC x{rs:.2f}, TSMC x{rt:.2f})",
        "holds" if rp < CONTINUITY_RATIO else "does not hold",
    )  # fmt: skip
    hf = {(sc, lb): max(chattering(runs[(sc, lb)], window=CHATTER_WINDOW).hf_power_fraction)
          for sc in (P, N) for lb in (PROPOSED, *RIVALS)}  # fmt: skip
    chatter = Claim(
        "RBFNN-SMC and RBFNN-TSMC chatter (discontinuous control)",
        f"step-change ratio when the step is halved: SMC x{rs:.2f}, TSMC x{rt:.2f}; power at and above 50 Hz in "
        f"[1, 3) s on `nominal` / `paper`: SMC {fmt(hf[(N, 'RBFNN-SMC')])} / {fmt(hf[(P, 'RBFNN-SMC')])}, TSMC "
        f"{fmt(hf[(N, 'RBFNN-TSMC')])} / {fmt(hf[(P, 'RBFNN-TSMC')])}, proposed {fmt(hf[(N, PROPOSED)])} / {fmt(hf[(P, PROPOSED)])}",
        "holds" if rs >= CONTINUITY_RATIO and rt >= CONTINUITY_RATIO else "does not hold",
    )  # fmt: skip
    return [continuous, chatter]


def _beats_rivals(runs: Runs, sc: str) -> tuple[bool, list[float | None]]:
    """Whether the proposed law's max joint errors (rad; steady, after the disturbance) on
    ``sc`` are below both rivals' where theirs are measured, and those errors."""
    mine = [window_max(runs[(sc, PROPOSED)], "joint", w) for w in ("steady", "disturbed")]
    rivals = [
        [window_max(runs[(sc, lb)], "joint", w) for w in ("steady", "disturbed")] for lb in RIVALS
    ]
    if runs[(sc, PROPOSED)].diverged or None in mine:
        return False, mine
    ok = all(m < r for other in rivals for m, r in zip(mine, other, strict=True) if r is not None)
    return ok, mine


def _rivals_claim(runs: Runs) -> Claim:
    b_p, m_p = _beats_rivals(runs, P)
    b_n, _ = _beats_rivals(runs, N)
    return Claim(
        "Better accuracy and robustness than RBFNN-SMC and RBFNN-TSMC",
        f"max joint error steady / after the disturbance on `paper`: proposed {fmt(m_p[0])} / {fmt(m_p[1])} rad, "
        f"SMC {fmt(window_max(runs[(P, 'RBFNN-SMC')], 'joint', 'steady'))} / "
        f"{fmt(window_max(runs[(P, 'RBFNN-SMC')], 'joint', 'disturbed'))} rad, TSMC "
        f"{fmt(window_max(runs[(P, 'RBFNN-TSMC')], 'joint', 'steady'))} / "
        f"{fmt(window_max(runs[(P, 'RBFNN-TSMC')], 'joint', 'disturbed'))} rad"
        + (f" (TSMC diverged at {fmt(runs[(P, 'RBFNN-TSMC')].diverged_at_s, ' s')})" if runs[(P, 'RBFNN-TSMC')].diverged else ""),
        "holds" if b_p else (ONLY_CORRECTED_NOMINAL if b_n else "does not hold"),
    )  # fmt: skip


def _gain_growth(runs: Runs) -> dict[str, float | None]:
    """Relative growth of the proposed law's Π̂ over the last second, per scenario (None:
    diverged, or a run shorter than 2 s)."""
    growth = {}
    for sc in SCENARIOS:
        r = runs[(sc, PROPOSED)]
        if r.t[-1] < 2.0 or r.diverged:
            growth[sc] = None
            continue
        k = np.searchsorted(r.t, r.t[-1] - 1.0)
        growth[sc] = float(
            np.max((r.Pi_hat[-1] - r.Pi_hat[k]) / np.maximum(np.abs(r.Pi_hat[-1]), 1e-300))
        )
    return growth


def _gains_claim(runs: Runs) -> Claim:
    growth = _gain_growth(runs)
    conv = {sc: g is not None and g < CONVERGED_GROWTH for sc, g in growth.items()}
    return Claim(
        "The adaptive gains Π̂ converge to constants",
        "growth of Π̂ over the last second (full-order IFOTSMC): "
        + ", ".join(f"`{sc}` {fmt(g)}" for sc, g in growth.items()),
        "holds" if all(conv.values()) else ("holds only without friction and disturbance" if conv.get(N) else "does not hold"),
    )  # fmt: skip


def _lyapunov_claim(runs: Runs, metrics: dict) -> Claim:
    printed_sd = controller_surfaces()[0]
    ly_n = metrics[(N, PROPOSED)]["lyapunov"]
    ly_p = metrics[(P, PROPOSED)]["lyapunov"]
    bound_ok = ly_n["bound_holds"] and ly_p["bound_holds"]
    settled_n = ly_n["settled_below_threshold_s"] is not None and not runs[(N, PROPOSED)].diverged
    settled_p = ly_p["settled_below_threshold_s"] is not None and not runs[(P, PROPOSED)].diverged
    if bound_ok and settled_p:
        verdict = "holds only with the corrected surface"
    elif settled_n:
        verdict = ("does not hold as stated: the printed surface diverges and V̇ ≤ −ϖ‖s‖ is broken; "
                   "V → 0 only with the corrected surface and without friction and disturbance")  # fmt: skip
    else:
        verdict = "does not hold"
    return Claim(
        "Lyapunov stability: V̇ ≤ −ϖ‖s‖ and the tracking errors go to zero (Theorems 1, 2)",
        f"printed surface: sliding dynamics unstable (roots with real part up to "
        f"{max(r.real for r in printed_sd.roots):.3g}), diverges on every scenario; full-order: bound broken in "
        f"{fmt(ly_n['bound_violation_fraction'])} of the reaching samples on `nominal`, "
        f"{fmt(ly_p['bound_violation_fraction'])} on `paper`; V stays below {ly_n['threshold']:g} from "
        f"{fmt(ly_n['settled_below_threshold_s'], ' s')} on `nominal`, {fmt(ly_p['settled_below_threshold_s'], ' s')} on `paper`",
        verdict,
    )  # fmt: skip


def evaluate_claims(runs: Runs, metrics: dict) -> list[Claim]:
    """The paper's claims against what we measured, each verdict from the figures.

    Parameters
    ----------
    runs : dict
        :func:`~.runs.run_all`'s ``{(scenario, label): result}``.
    metrics : dict
        ``{(scenario, label): report_metrics(result)}`` of the same runs.

    Returns
    -------
    list of Claim
        Accuracy, continuity, the rivals' chattering, accuracy against the rivals, the
        adaptive gains' convergence, Lyapunov stability; in the report's order.
    """
    return [_accuracy_claim(runs), *_continuity_claims(runs), _rivals_claim(runs),
            _gains_claim(runs), _lyapunov_claim(runs, metrics)]  # fmt: skip


def scale_evidence(functions: dict) -> dict[str, float]:
    """How large the disturbance and the friction are against M_a along the paper's path.

    Returns
    -------
    dict of str -> float
        The extremes of M_a's eigenvalues (kg m²) and of the joint accelerations (rad/s²)
        that the disturbance, the Coulomb and the viscous friction cause and that the
        desired motion needs.
    """

    sc = BUILTIN["paper"]
    setup = run_setup(sc, functions)
    p = setup.p_true
    s = setup.trajectory.sample(np.linspace(0, 2, 201))
    Ms = [np.array(functions["M_a"](th, p)) for th in s["theta_d"]]
    eig = np.array([np.linalg.eigvalsh(M) for M in Ms])
    d = np.array(sc.disturbance.torque_Nm)
    fc = np.full(2, sc.friction.coulomb_Nm)
    acc_d = np.array([np.abs(np.linalg.solve(M, d)).max() for M in Ms])
    acc_c = np.array([np.abs(np.linalg.solve(M, fc)).max() for M in Ms])
    return {
        "M_eig_min": float(eig.min()), "M_eig_max": float(eig.max()),
        "disturbance_acc_min": float(acc_d.min()), "disturbance_acc_max": float(acc_d.max()),
        "coulomb_acc_min": float(acc_c.min()), "coulomb_acc_max": float(acc_c.max()),
        "desired_acc_max": float(np.abs(s["ddtheta_d"]).max()),
        "viscous_acc_max": float(max(np.abs(np.linalg.solve(M, sc.friction.viscous_Nms * w)).max()
                                     for M, w in zip(Ms, s["dtheta_d"], strict=True))),
    }  # fmt: skip


def reversal_evidence(sign_run, smooth_run, half_width: float = 0.05) -> dict | None:
    """What ``sign`` friction does to the acceleration-level surface at a velocity reversal.

    Parameters
    ----------
    sign_run, smooth_run : SimulationResult
        The same law with ``sign`` and with ``tanh`` friction.
    half_width : float
        Half the window around the first reversal of joint 1 in [1, 3) s (s).

    Returns
    -------
    dict or None
        ``t0`` (s) and, per run (``sign``, ``tanh``), the share of steps at which s₁ changes
        sign and the largest step change of joint 1's acceleration (rad/s²); None without a
        reversal in the window.
    """
    r = sign_run
    m = (r.t >= CHATTER_WINDOW[0]) & (r.t < CHATTER_WINDOW[1])
    w = r.dtheta[m, 0]
    cross = np.flatnonzero(np.sign(w[1:]) != np.sign(w[:-1]))
    if len(cross) == 0:
        return None
    t0 = float(r.t[m][cross[0]])

    def around(run):
        k = (run.t >= t0 - half_width) & (run.t <= t0 + half_width)
        s = run.s[k, 0]
        flips = int(np.sum(np.sign(s[1:]) != np.sign(s[:-1])))
        return {"sign_changes_of_s_per_step": flips / max(len(s) - 1, 1),
                "max_step_change_of_ddtheta": float(np.abs(np.diff(run.ddtheta[k, 0])).max())}  # fmt: skip

    return {"t0": t0, "sign": around(sign_run), "tanh": around(smooth_run)}


@dataclass(frozen=True)
class Findings:
    """What the report concludes from its runs.

    Attributes
    ----------
    metrics : dict
        ``{(scenario, label): report_metrics(result)}`` of the paper's runs.
    claims : list of Claim
        :func:`evaluate_claims`'s.
    sliding : list of SlidingDynamics
        Every surface's sliding dynamics at Table-2 gains.
    scale : dict
        :func:`scale_evidence`'s.
    reversal : dict or None
        :func:`reversal_evidence`'s for the full-order IFOTSMC on ``paper`` and
        ``smooth-friction``.
    """

    metrics: dict
    claims: list[Claim]
    sliding: list[SlidingDynamics]
    scale: dict[str, float]
    reversal: dict | None


def judge(runs: Runs, functions: dict) -> Findings:
    """The metrics, the claims' verdicts (with their step-halving runs) and the evidence, from
    the paper's runs (:func:`~.runs.run_all`'s) and the five-bar's ``functions`` alone: the
    report judges them while its background sections still run."""
    metrics = {k: report_metrics(r) for k, r in runs.items()}
    return Findings(
        metrics=metrics,
        claims=evaluate_claims(runs, metrics),
        sliding=controller_surfaces(),
        scale=scale_evidence(functions),
        reversal=reversal_evidence(runs[(P, PROPOSED)], runs[("smooth-friction", PROPOSED)]),
    )
