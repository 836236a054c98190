"""``fivebar-smc report``: the paper reproduction, ``reports/reproduction.md`` (the main job).

It runs the paper's experiment for every controller on every built-in scenario,
analyses each run, and writes the report with its figures. Every verdict in the
claims table is computed from the measured figures with the thresholds below;
nothing is tuned to look like the paper.

Writing is atomic: all runs, metrics and figures are made first (figures in a
temporary folder), then the figure folder is swapped into place and the Markdown
written in one rename, so a failed run leaves the previous report.
"""

from __future__ import annotations

import tempfile
import threading
import time
import warnings
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from fivebar_smc.analysis.chatter import chattering
from fivebar_smc.analysis.stability import controller_surfaces
from fivebar_smc.analysis.summary import summarize

from ..controllers import make_controller
from ..dynamics.model import load_functions
from ..errors import InputError, TheoryWarning
from ..sim.experiment import run_experiment
from ..sim.integration import Integration
from ..sim.joint_trajectory import circle_trajectory
from ..sim.scenario import BUILTIN, Disturbance
from ..storage.atomic import publish_folder
from ..storage.provenance import stamp, write_report
from ..studies.sweep import run_sweep, sweep_chunk
from . import fair_comparison, hardware_matrix, long_horizons, other_mechanisms
from . import figures as figs
from .derivation_report import checks_entry, derive
from .laws import PAPER_LAWS
from .progress import ProgressFn, no_progress
from .report_tables import CHATTER_WINDOW, fmt, metric_row, metrics_lines, window_max

#: (label, controller, surface) of every run, in the report's order.
RUNS = PAPER_LAWS
SCENARIOS = ["paper", "nominal", "smooth-friction"]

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


@dataclass(frozen=True)
class Claim:
    """One row of the claims table."""

    claim: str
    measured: str
    verdict: str


def run_all(
    duration: float | None = None,
    functions: dict | None = None,
    *,
    progress: ProgressFn = no_progress,
) -> dict[tuple[str, str], object]:
    """Every controller of :data:`RUNS` on every scenario of :data:`SCENARIOS`.

    ``progress(k, n, what)`` is called as each of the ``n = len(RUNS) * len(SCENARIOS)``
    runs starts.
    """

    functions = functions or load_functions()
    runs = {}
    n = len(RUNS) * len(SCENARIOS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)  # the report lists them instead
        for sc in SCENARIOS:
            for label, name, surface in RUNS:
                progress(len(runs) + 1, n, f"running {label} on {sc}")
                runs[(sc, label)] = run_experiment(
                    name,
                    sc,
                    surface=surface,
                    duration=duration,
                    functions=functions,
                    on_divergence="return",
                )
    return runs


#: Scenarios run on both plants for the model-vs-MuJoCo comparison.
PLANT_SCENARIOS = ["paper", "nominal"]


def mujoco_available() -> bool:
    """Whether MuJoCo imports (the model-vs-MuJoCo comparison runs only then)."""
    try:
        import mujoco  # noqa: F401
    except ImportError:
        return False
    return True


def run_mujoco(
    duration: float | None, functions: dict, *, progress: ProgressFn = no_progress
) -> dict[tuple[str, str], object] | None:
    """Every controller on :data:`PLANT_SCENARIOS` against the MuJoCo five-bar (None without MuJoCo).

    ``progress(k, n, what)`` is called as each of the ``n = len(RUNS) * len(PLANT_SCENARIOS)``
    runs starts.
    """
    if not mujoco_available():
        return None

    runs = {}
    n = len(RUNS) * len(PLANT_SCENARIOS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        for sc in PLANT_SCENARIOS:
            for label, name, surface in RUNS:
                progress(len(runs) + 1, n, f"MuJoCo comparison: running {label} on {sc}")
                runs[(sc, label)] = run_experiment(name, sc, surface=surface, duration=duration, functions=functions,
                                                   on_divergence="return", plant="mujoco")  # fmt: skip
    return runs


#: The robustness map's grid (DESIGN: disturbance 0 - 2 N m x Coulomb friction 0 - 0.3 N m).
MAP_DISTURBANCES = (0.0, 0.5, 1.0, 1.5, 2.0)
MAP_COULOMBS = (0.0, 0.1, 0.2, 0.3)
#: Samples of the report's Monte-Carlo line (default uncertainty ranges, seed 0).
REPORT_SWEEP_SAMPLES = 64


def robustness_grid(duration: float | None) -> dict[tuple[str, float, float], dict]:
    """Each controller's figures over the disturbance x Coulomb grid, batched per controller."""

    base = BUILTIN["paper"] if duration is None else replace(BUILTIN["paper"], duration_s=duration)
    cells = [(d, c) for d in MAP_DISTURBANCES for c in MAP_COULOMBS]
    scenarios = [replace(base, name=f"d{d}-c{c}", friction=replace(base.friction, coulomb_Nm=c),
                         disturbance=Disturbance(torque_Nm=(d, d), onset_s=base.disturbance.onset_s))
                 for d, c in cells]  # fmt: skip
    grid = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        for label, name, surface in RUNS:
            rows = sweep_chunk(make_controller(name, surface=surface), scenarios)
            grid.update({(label, d, c): row for (d, c), row in zip(cells, rows, strict=True)})
    return grid


def report_sweep(duration: float | None):
    """A seeded Monte-Carlo sweep of the proposed method over the default uncertainty."""

    base = BUILTIN["paper"] if duration is None else replace(BUILTIN["paper"], duration_s=duration)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        return run_sweep(make_controller("ifotsmc"), base, REPORT_SWEEP_SAMPLES, seed=0)


def _plants_table(runs, mj_runs) -> list[str]:
    if mj_runs is None:
        return ["Not run: MuJoCo is not installed (`pip install mujoco`)."]
    lines = ["| scenario | controller | steady max abs(e), model / MuJoCo (rad) | after-disturbance max abs(e), "
             "model / MuJoCo (rad) | diverged at, model / MuJoCo (s) |", "|---|---|---|---|---|"]  # fmt: skip
    for (sc, lb), m in mj_runs.items():
        r = runs[(sc, lb)]
        lines.append(
            f"| {sc} | {lb} | {fmt(window_max(r, 'joint', 'steady'))} / {fmt(window_max(m, 'joint', 'steady'))} "
            f"| {fmt(window_max(r, 'joint', 'disturbed'))} / {fmt(window_max(m, 'joint', 'disturbed'))} "
            f"| {fmt(r.diverged_at_s)} / {fmt(m.diverged_at_s)} |"
        )
    return lines


def evaluate_claims(runs, metrics) -> list[Claim]:
    """The paper's claims against what we measured, each verdict from the figures."""
    P, N = "paper", "nominal"
    prop, prn = "IFOTSMC full-order", "IFOTSMC printed"

    def worst_ee(sc, lb):
        vals = [window_max(runs[(sc, lb)], "ee", w) for w in ("steady", "disturbed")]
        vals = [v for v in vals if v is not None]
        return max(vals) if vals else None

    claims = []
    acc_p, acc_n = worst_ee(P, prop), worst_ee(N, prop)
    if runs[(P, prop)].diverged:
        verdict = "does not hold"
    elif acc_p is not None and acc_p <= CLAIMED_ACCURACY_M:
        verdict = "holds"
    elif acc_n is not None and acc_n <= CLAIMED_ACCURACY_M and not runs[(N, prop)].diverged:
        verdict = "holds only with the corrected surface and without friction and disturbance"
    else:
        verdict = "does not hold"
    claims.append(Claim(
        "End-effector errors of 1e-6 – 1e-7 m under model error, friction and the disturbance",
        f"full-order IFOTSMC, max over [1, end]: {fmt(acc_p, ' m')} on `paper`, {fmt(acc_n, ' m')} on `nominal`; "
        f"printed surface: diverged at {fmt(runs[(P, prn)].diverged_at_s, ' s')} on `paper`",
        verdict,
    ))  # fmt: skip

    ratios = continuity_ratios(runs[(P, prop)].t[-1])
    rp, rs, rt = ratios[prop], ratios["RBFNN-SMC"], ratios["RBFNN-TSMC"]
    claims.append(Claim(
        "The proposed method gives a continuous control signal",
        f"largest step-to-step change of u on `paper` in [1, 3) s shrinks by x{rp:.2f} when the step is halved "
        f"(continuous: < {CONTINUITY_RATIO}; SMC x{rs:.2f}, TSMC x{rt:.2f})",
        "holds" if rp < CONTINUITY_RATIO else "does not hold",
    ))  # fmt: skip
    hf = {(sc, lb): max(chattering(runs[(sc, lb)], window=CHATTER_WINDOW).hf_power_fraction)
          for sc in (P, N) for lb in (prop, "RBFNN-SMC", "RBFNN-TSMC")}  # fmt: skip
    claims.append(Claim(
        "RBFNN-SMC and RBFNN-TSMC chatter (discontinuous control)",
        f"step-change ratio when the step is halved: SMC x{rs:.2f}, TSMC x{rt:.2f}; power above 50 Hz in "
        f"[1, 3) s on `nominal` / `paper`: SMC {fmt(hf[(N, 'RBFNN-SMC')])} / {fmt(hf[(P, 'RBFNN-SMC')])}, TSMC "
        f"{fmt(hf[(N, 'RBFNN-TSMC')])} / {fmt(hf[(P, 'RBFNN-TSMC')])}, proposed {fmt(hf[(N, prop)])} / {fmt(hf[(P, prop)])}",
        "holds" if rs >= CONTINUITY_RATIO and rt >= CONTINUITY_RATIO else "does not hold",
    ))  # fmt: skip

    def better(sc):
        mine = [window_max(runs[(sc, prop)], "joint", w) for w in ("steady", "disturbed")]
        rivals = [
            [window_max(runs[(sc, lb)], "joint", w) for w in ("steady", "disturbed")]
            for lb in ("RBFNN-SMC", "RBFNN-TSMC")
        ]
        if runs[(sc, prop)].diverged or None in mine:
            return False, mine
        ok = all(
            m < r for other in rivals for m, r in zip(mine, other, strict=True) if r is not None
        )
        return ok, mine

    b_p, m_p = better(P)
    b_n, _ = better(N)
    claims.append(Claim(
        "Better accuracy and robustness than RBFNN-SMC and RBFNN-TSMC",
        f"max joint error steady / after the disturbance on `paper`: proposed {fmt(m_p[0])} / {fmt(m_p[1])} rad, "
        f"SMC {fmt(window_max(runs[(P, 'RBFNN-SMC')], 'joint', 'steady'))} / "
        f"{fmt(window_max(runs[(P, 'RBFNN-SMC')], 'joint', 'disturbed'))} rad, TSMC "
        f"{fmt(window_max(runs[(P, 'RBFNN-TSMC')], 'joint', 'steady'))} / "
        f"{fmt(window_max(runs[(P, 'RBFNN-TSMC')], 'joint', 'disturbed'))} rad"
        + (f" (TSMC diverged at {fmt(runs[(P, 'RBFNN-TSMC')].diverged_at_s, ' s')})" if runs[(P, 'RBFNN-TSMC')].diverged else ""),
        "holds" if b_p else ("holds only with the corrected surface and without friction and disturbance" if b_n else "does not hold"),
    ))  # fmt: skip

    growth = {}
    for sc in SCENARIOS:
        r = runs[(sc, prop)]
        if r.t[-1] < 2.0 or r.diverged:
            growth[sc] = None
            continue
        k = np.searchsorted(r.t, r.t[-1] - 1.0)
        growth[sc] = float(
            np.max((r.Pi_hat[-1] - r.Pi_hat[k]) / np.maximum(np.abs(r.Pi_hat[-1]), 1e-300))
        )
    conv = {sc: g is not None and g < CONVERGED_GROWTH for sc, g in growth.items()}
    claims.append(Claim(
        "The adaptive gains Π̂ converge to constants",
        "growth of Π̂ over the last second (full-order IFOTSMC): "
        + ", ".join(f"`{sc}` {fmt(g)}" for sc, g in growth.items()),
        "holds" if all(conv.values()) else ("holds only without friction and disturbance" if conv.get(N) else "does not hold"),
    ))  # fmt: skip

    printed_sd = controller_surfaces()[0]
    ly_n = metrics[(N, prop)]["lyapunov"]
    ly_p = metrics[(P, prop)]["lyapunov"]
    bound_ok = ly_n["bound_holds"] and ly_p["bound_holds"]
    settled_n = ly_n["settled_below_threshold_s"] is not None and not runs[(N, prop)].diverged
    settled_p = ly_p["settled_below_threshold_s"] is not None and not runs[(P, prop)].diverged
    if bound_ok and settled_p:
        verdict = "holds only with the corrected surface"
    elif settled_n:
        verdict = ("does not hold as stated: the printed surface diverges and V̇ ≤ −ϖ‖s‖ is broken; "
                   "V → 0 only with the corrected surface and without friction and disturbance")  # fmt: skip
    else:
        verdict = "does not hold"
    claims.append(Claim(
        "Lyapunov stability: V̇ ≤ −ϖ‖s‖ and the tracking errors go to zero (Theorems 1, 2)",
        f"printed surface: sliding dynamics unstable (roots with real part up to "
        f"{max(r.real for r in printed_sd.roots):.3g}), diverges on every scenario; full-order: bound broken in "
        f"{fmt(ly_n['bound_violation_fraction'])} of the reaching samples on `nominal`, "
        f"{fmt(ly_p['bound_violation_fraction'])} on `paper`; V stays below {ly_n['threshold']:g} from "
        f"{fmt(ly_n['settled_below_threshold_s'], ' s')} on `nominal`, {fmt(ly_p['settled_below_threshold_s'], ' s')} on `paper`",
        verdict,
    ))  # fmt: skip
    return claims


def continuity_ratios(horizon: float) -> dict[str, float]:
    """Largest step change of u at dt / 2 over that at dt, on ``paper`` in [1, 3) s (or the horizon)."""

    duration = min(3.0, float(horizon))
    window = (min(CHATTER_WINDOW[0], duration / 3), duration)
    out = {}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        for label, name, surface in RUNS[1:4]:
            jumps = []
            for dt in (1e-3, 5e-4):
                r = run_experiment(
                    name,
                    "paper",
                    surface=surface,
                    duration=duration,
                    integration=Integration(dt=dt),
                    on_divergence="return",
                )
                jumps.append(max(chattering(r, window=window).max_step_jump))
            out[label] = jumps[1] / jumps[0]
    return out


def scale_evidence(functions) -> dict[str, float]:
    """How large the disturbance and the friction are against M_a along the paper's path."""

    sc = BUILTIN["paper"]
    p = sc.plant.vector()
    s = circle_trajectory(sc.circle, functions, p).sample(np.linspace(0, 2, 201))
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
    """What ``sign`` friction does to the acceleration-level surface at a velocity reversal."""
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


def _metrics_table(runs, metrics) -> list[str]:
    return metrics_lines(
        [(sc, lb, metric_row(r, metrics[(sc, lb)])) for (sc, lb), r in runs.items()]
    )


INCONSISTENCIES = [
    (
        "The IFOTSM surface (4), s = ë + ∫(ω1 e^[μ1] + ω2 ė^[μ2]) dt, has sliding dynamics e‴ = −ω1 e^[μ1] − ω2 ė^[μ2] "
        "whose linearisation λ³ + ω2 λ + ω1 lacks the λ² term: never Hurwitz.",
        "Implemented as printed (`--surface printed`) and shown to diverge; the full-order surface of Feng, Han & Yu "
        "(2014), s = ë + ω2 ė^[μ2] + ω1 e^[μ1], is offered (`--surface full-order`, the default).",
    ),
    (
        "Table 2 gives μ2 = 0.6, but the surface's theorem needs μ2 = 2μ1/(1+μ1) = 2/3 for μ1 = 0.5.",
        "Default 0.6 as printed, with a warning; `mu2=2/3` gives the consistent value.",
    ),
    (
        "Table 2 gives the TSMC exponent α = 0.8, but Appendix B requires 1 < α < 2.",
        "Default 0.8 as printed (computable), with a warning that finite-time convergence is then not guaranteed.",
    ),
    (
        '(25)–(26) print "Π̂ = γ⁻¹‖s‖" and "θ̂ = κ⁻¹ sΨ"; the proof (33)–(34) needs them as derivative laws.',
        "Implemented as Π̂̇ = γ⁻¹‖s‖ and θ̂̇ = κ⁻¹ Ψ sᵀ.",
    ),
    (
        "Appendix A gives no adaptive law for the SMC network weights.",
        "θ̂̇ = κ⁻¹ Ψ sᵀ, the law that cancels the weight error in V = sᵀs/2 + κ tr(θ̃ᵀθ̃)/2.",
    ),
    (
        "The RBF network's centres, widths and the meaning of its ten inputs are not given; (16) divides by d², "
        "not 2d².",
        "Inputs z = (e, ė, θd, θ̇d, θ̈d), 7 centres evenly spaced on [−1.5, 1.5] in every input, "
        "Ψ = exp(−‖z − c‖²/(2d²)) with d = 3; all parameters.",
    ),
    (
        "The desired circle (centre, radius, speed) is not given.",
        "Centre (l0/2, 0.17) m, radius 0.03 m, π rad/s, from the top, counter-clockwise; the robot starts 1 cm above it.",
    ),
    (
        'The disturbance "d_a = [2 2]ᵀ at t = 3.0 s" could be an impulse or a step.',
        "A step of 2 N m on both joints from 3 s on.",
    ),
    (
        "(36) writes ΔM_a θ̇_a where the modelling error of the inertia acts on θ̈_a; (37) writes M̂⁻¹ for the plant; "
        'the proof of Theorem 2 defines Π̃ = Π̃ − Π and ends with "Theorem 3 is proven".',
        "The plant is the true model with r = Table 1 and friction; the controllers use r̂ = 0.9 r (DESIGN §4).",
    ),
]


def render(
    runs,
    metrics,
    claims,
    sliding,
    scale,
    reversal,
    figures: dict[str, str],
    provenance: str,
    duration,
    mj_runs=None,
    sweep=None,
    grid=None,
    robot=None,
    fair=None,
    beyond=None,
    long=None,
) -> str:
    """The Markdown of the reproduction report (``robot``: the matrix of
    :func:`~fivebar_smc.toolbox.app.hardware_matrix.run_matrix`; ``fair``: the tuned comparison
    of :func:`~fivebar_smc.toolbox.app.fair_comparison.run_comparison`; ``long``: the
    section of :func:`~fivebar_smc.toolbox.app.long_horizons.run_section`; each section left
    out when None)."""
    fig = {k: f"figures/{v}" for k, v in figures.items()}
    T = duration or 10.0
    lines = [
        "# Reproduction: Adaptive Neural Integral Full-Order Terminal Sliding Mode Control",
        "",
        provenance + " Regenerate with `fivebar-smc report`.",
        "",
        f"Every controller ({', '.join(lb for lb, _, _ in RUNS)}) ran {T:g} s of the experiment at a 1 ms RK4 "
        "step on each built-in scenario: `paper` (Table-1 plant, controllers' model r̂ = 0.9 r, Coulomb + viscous "
        "friction with `sign`, 2 N m disturbance step at 3 s), `nominal` (no friction, no disturbance, still r̂ = "
        "0.9 r) and `smooth-friction` (`tanh` friction, the disturbance). Gains: the paper's Table 2.",
        "",
        "## Summary",
        "",
        "* The surface as printed (4) has unstable sliding dynamics and diverges on every scenario.",
        "* With the full-order surface the method tracks to the paper's accuracy **only without friction and "
        "disturbance**; with them, no controller at the paper's gains rejects them.",
        "* Each verdict below is computed from the measured figures (thresholds in `toolbox/app/reproduction_report.py`).",
        "",
        "## Claims of the paper against what we measured",
        "",
        "| claim | measured | verdict |",
        "|---|---|---|",
        *[f"| {c.claim} | {c.measured} | **{c.verdict}** |" for c in claims],
        "",
        "## Figures (the paper's, regenerated)",
        "",
        f"Fig. 4 — desired and actual end-effector paths: ![paths]({fig['paths']})",
        "",
        f"Figs. 5–6 — x and y errors on `paper`, linear and log scale: ![errors]({fig['errors_paper']})",
        "",
        f"The same on `nominal`, where the 1e-7 band is reached: ![errors nominal]({fig['errors_nominal']})",
        "",
        f"Fig. 7 — control inputs on `paper`: ![controls]({fig['controls']})",
        "",
        f"Fig. 8 — adaptive gains Π̂: ![gains]({fig['gains']})",
        "",
        "## Beyond the paper",
        "",
        f"Power spectral density of each control on `paper`: ![psd]({fig['psd']})",
        "",
        f"V(t) = sᵀs/2 on a log scale: ![lyapunov]({fig['lyapunov']})",
        "",
        f"Chattering, total variation per second: ![chattering]({fig['chattering']})",
        "",
        "## Metrics",
        "",
        f"Windows: transient [0, 1) s, steady [1, 3) s, after the disturbance [3, {T:g}] s. Chattering over [1, 3) s. "
        "Reaching: |s| ≤ 0.01 for the rest of the run (re-reaching: from 3 s). V̇ ≤ −ϖ|s| is checked for the IFOTSMC "
        "laws, which claim it (ϖ = 0.1); — where a law claims no such bound or a window holds no sample.",
        "",
        *_metrics_table(runs, metrics),
        "",
        "## Sliding dynamics (on s = 0, linearised at μ = 1)",
        "",
        "| surface | dynamics on s = 0 | characteristic polynomial | roots (Table 2 gains) | Routh–Hurwitz |",
        "|---|---|---|---|---|",
        *[
            f"| {d.name} | ${d.dynamics_latex}$ | ${d.polynomial_latex}$ | "
            + ", ".join(f"{r.real:.3g}{r.imag:+.3g}i" for r in d.roots)
            + f" | {'stable' if d.stable else '**unstable**'} |"
            for d in sliding
        ],
        "",
        "## Evidence for the findings of DESIGN §4",
        "",
        f"**Scale.** Along the desired path the true M_a has eigenvalues {scale['M_eig_min']:.4f} – "
        f"{scale['M_eig_max']:.4f} kg m². The 2 N m disturbance step is {scale['disturbance_acc_min']:.0f} – "
        f"{scale['disturbance_acc_max']:.0f} rad/s² of joint acceleration, the 0.3 N m Coulomb term "
        f"{scale['coulomb_acc_min']:.1f} – {scale['coulomb_acc_max']:.1f} rad/s², against at most "
        f"{scale['desired_acc_max']:.1f} rad/s² that the desired motion needs. The switching terms at the paper's "
        "gains (ϖ + Π̂, Ξ + ϖ = 5.1, K = 5, in acceleration units after the model's M̂) are far smaller than the "
        "disturbance, so the adaptive and integral terms must absorb it.",
        "",
    ]
    if reversal is None:
        lines += [
            "**Velocity reversals.** No velocity reversal of joint 1 in [1, 3) s of this horizon.",
            "",
        ]
    else:
        sg, th = reversal["sign"], reversal["tanh"]
        lines += [
            f"**`sign` friction at velocity reversals.** Joint 1 of the full-order IFOTSMC reverses at "
            f"t = {reversal['t0']:.3f} s on `paper`. Within ±50 ms, s₁ changes sign at "
            f"{sg['sign_changes_of_s_per_step']:.2f} of the steps with `sign` friction against "
            f"{th['sign_changes_of_s_per_step']:.2f} with `tanh`; the largest step-to-step change of the measured "
            f"acceleration is {sg['max_step_change_of_ddtheta']:.3g} rad/s² against {th['max_step_change_of_ddtheta']:.3g} "
            f"(the Coulomb term flipping sign is 2 × {scale['coulomb_acc_min']:.1f} – {scale['coulomb_acc_max']:.1f} "
            "rad/s²). The acceleration-level surface sees that jump directly: s₁ jumps with it, the joint sticks "
            "near zero velocity, and the switching term u_sw stops building (below, left) where with `tanh` it "
            "keeps its slope (right):",
            "",
            f"![reversal]({fig['reversal']})",
            "",
        ]
    if sweep is not None and grid is not None:
        st = sweep.summary()
        sj, dj = st["steady_max_joint_error_rad"], st["disturbed_max_joint_error_rad"]
        lines += [
            "## Robustness",
            "",
            f"Each controller over a grid of disturbance size {MAP_DISTURBANCES[0]:g} – {MAP_DISTURBANCES[-1]:g} N m × "
            f"Coulomb friction {MAP_COULOMBS[0]:g} – {MAP_COULOMBS[-1]:g} N m (the rest as `paper`); colour: log10 of "
            "the max joint error; ×: diverged. The paper's 1e-6 – 1e-7 would be the far blue end of the scale:",
            "",
            f"![robustness]({fig['robustness']})",
            "",
            f"The viscous friction (0.7 N m s) stays on in every cell, so the corner (0, 0) is not `nominal`: "
            f"viscous friction alone leaves the full-order IFOTSMC at "
            f"{fmt(grid[('IFOTSMC full-order', 0.0, 0.0)]['steady_max_joint_error_rad'])} rad in [1, 3) s, against "
            f"{fmt(window_max(runs[('nominal', 'IFOTSMC full-order')], 'joint', 'steady'))} rad on `nominal` "
            f"(0.7 N m s at the path's joint rates is {scale['viscous_acc_max']:.0f} rad/s² at most).",
            "",
            f"Monte-Carlo (`fivebar-smc sweep`, the default ranges: ±10 % on every mass, inertia and centre of mass, "
            f"Coulomb 0 – 0.3 N m, viscous 0.5 – 0.9 N m s, disturbance 0 – 2 N m from 2.5 – 3.5 s; seed 0): "
            f"{sweep.samples} samples of the full-order IFOTSMC (its speed: `fivebar-smc bench`); diverged "
            f"{st['diverged_fraction']:.0%}; max joint error in [1, 3) s median {fmt(sj.get('p50'))} rad "
            f"(95 % below {fmt(sj.get('p95'))}), after the disturbance median {fmt(dj.get('p50'))} rad "
            f"(95 % below {fmt(dj.get('p95'))}).",
            "",
        ]
    if robot is not None:
        lines += hardware_matrix.render(
            robot, {sc: fig[f"real_robot_{sc}"] for sc in hardware_matrix.SCENARIOS}, duration
        )
    if fair is not None:
        lines += fair_comparison.render(fair, duration)
    if beyond is not None:
        lines += other_mechanisms.render(beyond)
    if long is not None:
        lines += long_horizons.render(long, fig["long_horizons"])
    lines += [
        "## The same experiment on an independent plant: MuJoCo",
        "",
        "The paper's plant was a SimMechanics model, separate from the controllers' equations. Here every "
        "controller also ran against the five-bar built in MuJoCo (two hinged chains, the loop closed by an "
        "equality constraint, gravity off, friction and the disturbance as joint torques), with the controller "
        "sampled at 1 ms with a zero-order hold (`--plant mujoco`):",
        "",
        *_plants_table(runs, mj_runs),
        "",
        "## Where the paper is ambiguous or inconsistent, and what we did",
        "",
        "| the paper | what the toolbox does |",
        "|---|---|",
        *[f"| {a} | {b} |" for a, b in INCONSISTENCIES],
        "",
        "The network barely changes the results at this size: compare the network-based and the model-based "
        "IFOTSMC rows above.",
        "",
    ]
    return "\n".join(lines)


#: Stages of :func:`build_report` besides the runs of :func:`run_all` and :func:`run_mujoco`
#: and the groups of "Toward the real robot": the dynamics, the robustness map, the sweep,
#: metrics and claims, figures, writing.
_OTHER_STAGES = 6


def build_report(
    out: Path = Path("reports"),
    duration: float | None = None,
    *,
    progress: ProgressFn = no_progress,
) -> dict[str, object]:
    """Run, analyse and write ``out/reproduction.md`` with ``out/figures/``; refresh the derivation report.

    Parameters
    ----------
    out : Path
        Folder of the report.
    duration : float, optional
        Horizon of every run (s); the scenarios' own (10 s) by default.
    progress : callable ``(k, n, what)``
        Called as stage ``k`` of ``n`` starts (one stage per run of :func:`run_all` and
        of :func:`run_mujoco`, one for the MuJoCo comparison when MuJoCo is missing);
        the last call has ``k == n``. Silent by default.

    Returns
    -------
    dict
        ``path``, ``written`` (False: the file held the same report but for its stamp, and
        was left as it was), ``seconds``, ``figures`` (names), ``claims``.

    Raises
    ------
    InputError
        A ``duration`` shorter than :data:`MIN_DURATION_S`, before anything runs.
    """
    if duration is not None and not duration >= MIN_DURATION_S:
        raise InputError(
            f"duration={duration!r}: the verdicts read the steady window [1, 3) s and the "
            f"response to the disturbance at 3 s; needs at least {MIN_DURATION_S:g} s"
        )
    start = time.perf_counter()
    out = Path(out)
    with_mujoco = mujoco_available()
    n_mujoco = len(RUNS) * len(PLANT_SCENARIOS) if with_mujoco else 1
    n_robot = len(hardware_matrix.SCENARIOS) * len(hardware_matrix.CONTROLLERS)
    n_fair = fair_comparison.group_count()
    n_beyond = other_mechanisms.run_count()
    n_long = long_horizons.run_count()
    n = (len(RUNS) * len(SCENARIOS) + n_mujoco + n_robot + n_fair + n_beyond + n_long
         + _OTHER_STAGES)  # fmt: skip
    done, lock = 0, threading.Lock()  # stages started; the tuned comparison reports from its thread

    def stage(what: str) -> None:
        nonlocal done
        with lock:
            done += 1
            progress(done, n, what)

    def run_stage(_i: int, _of: int, what: str) -> None:  # one run of run_all / run_mujoco
        stage(what)

    stage("deriving the dynamics (or loading them from the cache)")
    functions = load_functions()
    # The real-robot matrix's and the tuned comparison's worker processes run beside the
    # stages below, which leave a core idle much of the time (MuJoCo's Python loop,
    # single-threaded C builds); they need only the derived dynamics, cached by now.
    with ThreadPoolExecutor(4) as background:
        robot_future = background.submit(hardware_matrix.run_matrix, duration, progress=run_stage)
        fair_future = background.submit(fair_comparison.run_comparison, duration,
                                        progress=run_stage)  # fmt: skip
        beyond_future = background.submit(other_mechanisms.run_section, duration,
                                          progress=run_stage, workers=1)  # fmt: skip
        # A short report (the tests') runs the long horizons over 10 of its horizons.
        horizon = long_horizons.HORIZON_S if duration is None else 10 * duration
        long_future = background.submit(long_horizons.run_section, horizon, progress=run_stage,
                                        workers=1)  # fmt: skip
        runs = run_all(duration, functions, progress=run_stage)
        if with_mujoco:
            mj_runs = run_mujoco(duration, functions, progress=run_stage)
        else:
            stage("MuJoCo comparison: skipped, MuJoCo is not installed")
            mj_runs = None
        stage("robustness map")
        grid = robustness_grid(duration)
        stage("Monte-Carlo sweep")
        sweep = report_sweep(duration)
        # The derivation report's checks (cached) while the workers still run: this thread is
        # otherwise idle until they finish, and the report ends by writing that report.
        checks_entry()
        robot = robot_future.result()
        fair = fair_future.result()
        beyond = beyond_future.result()
        long = long_future.result()
        stage("metrics and claims (with the step-halving runs)")
        metrics = {k: summarize(r) for k, r in runs.items()}
        claims = evaluate_claims(runs, metrics)
        sliding = controller_surfaces()
        scale = scale_evidence(functions)
        reversal = reversal_evidence(
            runs[("paper", "IFOTSMC full-order")], runs[("smooth-friction", "IFOTSMC full-order")]
        )
        labels = [lb for lb, _, _ in RUNS]
        ifo = ["IFOTSMC printed", "IFOTSMC full-order"]
        names = {
            "paths": "fig4_paths.png", "errors_paper": "fig5_6_errors_paper.png",
            "errors_nominal": "errors_nominal.png", "controls": "fig7_controls.png", "gains": "fig8_adaptive_gains.png",
            "psd": "psd.png", "lyapunov": "lyapunov.png", "chattering": "chattering.png",
        }  # fmt: skip
        if reversal is not None:
            names["reversal"] = "reversal_zoom.png"
        names["robustness"] = "robustness_map.png"
        names["long_horizons"] = "long_horizons.png"
        for sc in hardware_matrix.SCENARIOS:
            names[f"real_robot_{sc}"] = f"real_robot_{sc}.png"

        def fill(folder: Path) -> None:
            stage("figures")
            figs.paths(runs, labels, ["paper", "nominal"], folder / names["paths"])
            figs.ee_errors(runs, labels, "paper", folder / names["errors_paper"])
            figs.ee_errors(runs, labels, "nominal", folder / names["errors_nominal"])
            figs.controls(runs, labels, "paper", folder / names["controls"])
            figs.adaptive_gains(runs, ifo, SCENARIOS, folder / names["gains"])
            figs.spectra(runs, labels, "paper", folder / names["psd"])
            figs.lyapunov(runs, labels, ["paper", "nominal"], folder / names["lyapunov"])
            figs.chattering_bars(
                runs, labels, SCENARIOS, folder / names["chattering"], window=CHATTER_WINDOW
            )
            figs.long_horizons(long.rows, long_horizons.SCENARIOS, folder / names["long_horizons"])
            figs.robustness_map(
                grid, labels, MAP_DISTURBANCES, MAP_COULOMBS, folder / names["robustness"]
            )
            robot_labels, factors = (
                [lb for lb, _, _ in hardware_matrix.CONTROLLERS],
                hardware_matrix.factors(),
            )
            for sc in hardware_matrix.SCENARIOS:
                figs.real_robot(
                    robot, robot_labels, factors, sc, folder / names[f"real_robot_{sc}"]
                )
            if reversal is not None:
                figs.reversal_zoom(runs[("paper", ifo[1])], runs[("smooth-friction", ifo[1])], reversal["t0"],
                                   folder / names["reversal"])  # fmt: skip

        with tempfile.TemporaryDirectory() as tmp:
            staged = Path(tmp) / "figures"
            staged.mkdir()
            fill(staged)  # everything that can fail happens before the old report is touched
            stage("writing the derivation and reproduction reports")
            derive(out)
            seconds = time.perf_counter() - start
            n_runs = (len(runs) + (len(mj_runs) if mj_runs else 0) + len(grid) + sweep.samples
                      + hardware_matrix.run_count() + fair_comparison.run_count(fair)
                      + other_mechanisms.run_count() + 2 * long_horizons.run_count())  # fmt: skip
            text = render(runs, metrics, claims, sliding, scale, reversal, names, stamp(seconds, f"{n_runs} runs"),
                          duration, mj_runs, sweep, grid, robot, fair, beyond, long)  # fmt: skip
            publish_folder(
                out / "figures",
                lambda folder: [
                    (folder / p.name).write_bytes(p.read_bytes()) for p in staged.iterdir()
                ],
            )
        path = out / "reproduction.md"
        written = write_report(path, text)
        return {"path": str(path), "written": written, "seconds": seconds, "figures": sorted(names.values()),
                "claims": [c.__dict__ for c in claims], "tuning_recomputed": fair.recomputed,
                "beyond_recomputed": beyond.recomputed,
                "long_horizons_recomputed": long.recomputed}  # fmt: skip


__all__ = ["RUNS", "SCENARIOS", "Claim", "build_report", "evaluate_claims", "run_all"]
