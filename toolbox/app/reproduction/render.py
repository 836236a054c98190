"""The reproduction report's Markdown, from the data of its runs and its findings.

Nothing here runs or judges anything: :func:`render` lays out what
:func:`~.runs.run_experiments` produced and :func:`~.claims.judge` concluded, one helper per
section, each section of the background studies left out where it did not run.
"""

from __future__ import annotations

from pathlib import Path

from fivebar_smc.analysis.tracking import tracking_windows

from ...storage.provenance import regenerate_command
from .. import beyond_studies, fair_comparison, hardware_matrix, long_horizons, other_mechanisms
from ..report_tables import (
    ci_text,
    fmt,
    metric_row,
    metrics_lines,
    sweep_comparison_lines,
    window_max,
)
from .claims import Findings
from .runs import MAP_COULOMBS, MAP_DISTURBANCES, RUNS, Experiments, Runs

#: What the paper leaves ambiguous or gets wrong, and what the toolbox does: (paper, toolbox).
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


def _metrics_table(runs: Runs, metrics: dict) -> list[str]:
    return metrics_lines(
        [(sc, lb, metric_row(r, metrics[(sc, lb)])) for (sc, lb), r in runs.items()]
    )


def _plants_table(runs: Runs, mj_runs: Runs | None) -> list[str]:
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


def _opening(findings: Findings, provenance: str, T: float, again: str) -> list[str]:
    """Title, what ran (``again``: the command that makes it again), the summary and the
    claims table."""
    return [
        "# Reproduction: Adaptive Neural Integral Full-Order Terminal Sliding Mode Control",
        "",
        provenance + f" Regenerate with `{again}`.",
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
        "* Each verdict below is computed from the measured figures (thresholds in `toolbox/app/reproduction/claims.py`).",
        "",
        "## Claims of the paper against what we measured",
        "",
        "| claim | measured | verdict |",
        "|---|---|---|",
        *[f"| {c.claim} | {c.measured} | **{c.verdict}** |" for c in findings.claims],
        "",
    ]


def _figures(fig: dict[str, str]) -> list[str]:
    """The paper's figures regenerated, and three more."""
    return [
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
    ]


def _metrics_and_sliding(runs: Runs, findings: Findings, T: float) -> list[str]:
    """The metrics table of every run and the sliding dynamics of every surface."""
    return [
        "## Metrics",
        "",
        f"Windows: transient [0, 1) s, steady [1, 3) s, after the disturbance [3, {T:g}] s. Chattering over [1, 3) s. "
        "Reaching: |s| ≤ 0.01 for the rest of the run (re-reaching: from 3 s). V̇ ≤ −ϖ|s| is checked for the IFOTSMC "
        "laws, which claim it (ϖ = 0.1); — where a law claims no such bound or a window holds no sample. "
        "Power ≥ 50 Hz: the share of the control's Welch power (Hann, segments of 1024 samples, each one's mean "
        "removed) in the bins from 50 Hz less the window's main lobe (2 bins) on, so a tone at 50 Hz counts "
        "whole (DESIGN §7); the band is 2 bins wider than the earlier one (bins strictly above 50 Hz), so these "
        "shares and the chattering claim's read slightly higher than before, by the power of those 2 bins. It is a "
        "share of the detrended power: slow content within a segment enlarges the total and lowers it.",
        "",
        *_metrics_table(runs, findings.metrics),
        "",
        "## Sliding dynamics (on s = 0, linearised at μ = 1)",
        "",
        "| surface | dynamics on s = 0 | characteristic polynomial | roots (Table 2 gains) | Routh–Hurwitz |",
        "|---|---|---|---|---|",
        *[
            f"| {d.name} | ${d.dynamics_latex}$ | ${d.polynomial_latex}$ | "
            + ", ".join(f"{r.real:.3g}{r.imag:+.3g}i" for r in d.roots)
            + f" | {'stable' if d.stable else '**unstable**'} |"
            for d in findings.sliding
        ],
        "",
    ]


def _scale(scale: dict[str, float]) -> list[str]:
    """DESIGN §4's first finding: the disturbance and friction dwarf the switching terms."""
    return [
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


def _reversal(reversal: dict | None, scale: dict[str, float], fig: dict[str, str]) -> list[str]:
    """DESIGN §4's second finding: ``sign`` friction at a velocity reversal."""
    if reversal is None:
        return [
            "**Velocity reversals.** No velocity reversal of joint 1 in [1, 3) s of this horizon.",
            "",
        ]
    sg, th = reversal["sign"], reversal["tanh"]
    return [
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


def _robustness(ex: Experiments, scale: dict[str, float], fig: dict[str, str]) -> list[str]:
    """The robustness map and the Monte-Carlo line (empty without the grid or the sweep)."""
    if ex.sweep is None or ex.grid is None:
        return []
    return [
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
        f"{fmt(ex.grid[('IFOTSMC full-order', 0.0, 0.0)]['steady_max_joint_error_rad'])} rad from 1 s to the end "
        "(a cell without a disturbance has no other window), against "
        f"{fmt(window_max(ex.runs[('nominal', 'IFOTSMC full-order')], 'joint', 'steady', tracking_windows(None)))} rad on `nominal` "
        f"(0.7 N m s at the path's joint rates is {scale['viscous_acc_max']:.0f} rad/s² at most).",
        "",
        *monte_carlo(ex.sweep, ex.sweeps),
    ]


def monte_carlo(sweep, sweeps: dict | None) -> list[str]:
    """The Monte-Carlo paragraph of the proposed method's ``sweep`` with its 95 % intervals,
    and, where several laws were swept over the same plants (``sweeps``, by label), their
    comparison with computed verdicts (:func:`~..report_tables.sweep_comparison_lines`)."""
    st = sweep.summary()
    sj, dj = st["steady_max_joint_error_rad"], st["disturbed_max_joint_error_rad"]
    lines = [
        f"Monte-Carlo (`fivebar-smc sweep`, the default ranges: ±10 % on every mass, inertia and centre of mass, "
        f"Coulomb 0 – 0.3 N m, viscous 0.5 – 0.9 N m s, disturbance 0 – 2 N m from 2.5 – 3.5 s; seed {sweep.seed}): "
        f"{sweep.samples} samples of the full-order IFOTSMC (its speed: `fivebar-smc bench`); diverged "
        f"{st['diverged_fraction']:.0%}; max joint error from 1 s to the sample's own onset median {fmt(sj.get('p50'))} rad "
        f"{ci_text(sj.get('p50_ci'))} (95 % below {fmt(sj.get('p95'))} {ci_text(sj.get('p95_ci'))}), "
        f"after the disturbance median {fmt(dj.get('p50'))} rad {ci_text(dj.get('p50_ci'))} "
        f"(95 % below {fmt(dj.get('p95'))} {ci_text(dj.get('p95_ci'))}); in brackets each figure's "
        "95 % interval (exact, from the order statistics; — where the samples are too few).",
        "",
    ]
    if not sweeps or len(sweeps) < 2:
        return lines
    lines += [f"The laws over the same {sweep.samples} drawn plants (one seed), max joint error from "
              "1 s to each sample's onset: means with 95 % bootstrap intervals (seeded, 2000 resamples), medians and "
              "95th percentiles with exact intervals; each pair's difference of means by a paired "
              "bootstrap, and the verdict it allows:", ""]  # fmt: skip
    lines += sweep_comparison_lines(sweeps, "steady_max_joint_error_rad", "rad",
                                    "max joint error from 1 s to the onset")  # fmt: skip
    return [*lines, ""]


def _background_sections(ex: Experiments, fig: dict[str, str]) -> list[str]:
    """The sections of the studies that ran beside the paper's runs, each where it ran."""
    lines = []
    if ex.robot is not None:
        lines += hardware_matrix.render(
            ex.robot.cells,
            {sc: fig[f"real_robot_{sc}"] for sc in hardware_matrix.SCENARIOS},
            ex.duration,
        )
    if ex.fair is not None:
        lines += fair_comparison.render(ex.fair, ex.duration)
    if ex.beyond is not None:
        lines += other_mechanisms.render(ex.beyond)
    if ex.beyond_studies is not None:
        lines += beyond_studies.render(ex.beyond_studies, ex.duration)
    if ex.long is not None:
        lines += long_horizons.render(ex.long, fig["long_horizons"])
    return lines


def _closing(ex: Experiments) -> list[str]:
    """The model-vs-MuJoCo table and the paper's ambiguities."""
    return [
        "## The same experiment on an independent plant: MuJoCo",
        "",
        "The paper's plant was a SimMechanics model, separate from the controllers' equations. Here every "
        "controller also ran against the five-bar built in MuJoCo (two hinged chains, the loop closed by an "
        "equality constraint, gravity off, friction and the disturbance as joint torques), with the controller "
        "sampled at 1 ms with a zero-order hold (`--plant mujoco`):",
        "",
        *_plants_table(ex.runs, ex.mj_runs),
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


def render(
    experiments: Experiments, findings: Findings, figures: dict[str, str], provenance: str,
    out: Path = Path("reports"),
) -> str:  # fmt: skip
    """The Markdown of the reproduction report.

    Parameters
    ----------
    experiments : Experiments
        The runs; each section of a background study (``robot``, ``fair``, ``beyond``,
        ``long``), the robustness section (``grid`` and ``sweep``) and the MuJoCo table
        (``mj_runs``) are left out, or say so, where None.
    findings : Findings
        The metrics, claims and evidence of :func:`~.claims.judge`.
    figures : dict of str -> str
        File name of each figure, by role; linked under ``figures/``.
    provenance : str
        The stamp line's text (:func:`~fivebar_smc.toolbox.storage.provenance.stamp`).
    out : Path
        The report's folder (``report --out``), named in the line that regenerates it.
    """
    fig = {k: f"figures/{v}" for k, v in figures.items()}
    T = experiments.duration or 10.0
    lines = [
        *_opening(
            findings,
            provenance,
            T,
            regenerate_command("report", out=out, duration=experiments.duration),
        ),
        *_figures(fig),
        *_metrics_and_sliding(experiments.runs, findings, T),
        *_scale(findings.scale),
        *_reversal(findings.reversal, findings.scale, fig),
        *_robustness(experiments, findings.scale, fig),
        *_background_sections(experiments, fig),
        *_closing(experiments),
    ]
    return "\n".join(lines)
