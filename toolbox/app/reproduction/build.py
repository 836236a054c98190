"""``fivebar-smc report``'s assembly: the runs, the findings, the figures and the Markdown, in order.

Writing is atomic: all runs, metrics and figures are made first (figures in a temporary
folder), then the figure folder is swapped into place and the Markdown written in one
rename, so a failed run leaves the previous report.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Callable
from pathlib import Path

from ...codegen.lanes import lane_isa
from ...storage.atomic import publish_folder
from ...storage.outputs import check_namesake
from ...storage.provenance import stamp, write_report
from .. import figures as figs
from .. import hardware_matrix, long_horizons
from ..derivation_report import derive
from ..figure_cache import FigureCache
from ..progress import ProgressFn, no_progress
from ..report_tables import CHATTER_WINDOW
from . import claims
from .claims import Findings
from .render import render
from .runs import (
    MAP_COULOMBS,
    MAP_DISTURBANCES,
    RUNS,
    SCENARIOS,
    Experiments,
    Runs,
    Stages,
    mujoco_available,
    run_experiments,
    stage_count,
)

#: The two IFOTSMC laws, whose adaptive gains and reversal the figures show.
_IFO = ["IFOTSMC printed", "IFOTSMC full-order"]


def _figure_files(with_reversal: bool) -> dict[str, str]:
    """File name of every figure of the report, by its role in the text."""
    names = {
        "paths": "fig4_paths.png", "errors_paper": "fig5_6_errors_paper.png",
        "errors_nominal": "errors_nominal.png", "controls": "fig7_controls.png", "gains": "fig8_adaptive_gains.png",
        "psd": "psd.png", "lyapunov": "lyapunov.png", "chattering": "chattering.png",
    }  # fmt: skip
    if with_reversal:
        names["reversal"] = "reversal_zoom.png"
    names["robustness"] = "robustness_map.png"
    names["long_horizons"] = "long_horizons.png"
    for sc in hardware_matrix.SCENARIOS:
        names[f"real_robot_{sc}"] = f"real_robot_{sc}.png"
    return names


def _draw_run_figures(figure: FigureCache, runs: Runs, names: dict[str, str]) -> None:
    """The figures drawn from the paper's runs alone (:func:`~.runs.run_all`'s)."""
    labels = [lb for lb, _, _ in RUNS]
    figure(figs.paths, runs, labels, ["paper", "nominal"], name=names["paths"])
    figure(figs.ee_errors, runs, labels, "paper", name=names["errors_paper"])
    figure(figs.ee_errors, runs, labels, "nominal", name=names["errors_nominal"])
    figure(figs.controls, runs, labels, "paper", name=names["controls"])
    figure(figs.adaptive_gains, runs, _IFO, SCENARIOS, name=names["gains"])
    figure(figs.spectra, runs, labels, "paper", name=names["psd"])
    figure(figs.lyapunov, runs, labels, ["paper", "nominal"], name=names["lyapunov"])
    figure(figs.chattering_bars, runs, labels, SCENARIOS, name=names["chattering"],
           window=CHATTER_WINDOW)  # fmt: skip


def _draw_paper_figures(
    figure: FigureCache, runs: Runs, grid: dict, findings: Findings, names: dict[str, str]
) -> None:
    """The figures of what this process computes itself: the paper's runs, the robustness
    map and the reversal at a velocity reversal (drawn while the background sections run)."""
    _draw_run_figures(figure, runs, names)
    labels = [lb for lb, _, _ in RUNS]
    figure(figs.robustness_map, grid, labels, MAP_DISTURBANCES, MAP_COULOMBS,
           name=names["robustness"])  # fmt: skip
    if findings.reversal is not None:
        figure(figs.reversal_zoom, runs[("paper", _IFO[1])], runs[("smooth-friction", _IFO[1])],
               findings.reversal["t0"], name=names["reversal"])  # fmt: skip


def _draw_section_figures(
    figure: FigureCache, section: str, data: object, names: dict[str, str]
) -> None:
    """The figures of the background section ``section`` (an :class:`~.runs.Experiments`
    field) from its ``data``: the long horizons' and the real-robot matrix's; the other
    sections have none."""
    if section == "long":
        figure(figs.long_horizons, data.rows, long_horizons.SCENARIOS, name=names["long_horizons"])
    elif section == "robot":
        robot_labels = [lb for lb, _, _ in hardware_matrix.CONTROLLERS]
        factors = hardware_matrix.factors()
        for sc in hardware_matrix.SCENARIOS:
            figure(figs.real_robot, data.cells, robot_labels, factors, sc,
                   name=names[f"real_robot_{sc}"])  # fmt: skip


#: The background sections that have figures (:func:`_draw_section_figures`).
_SECTIONS_WITH_FIGURES = ("long", "robot")


def _draw_figures(
    ex: Experiments, findings: Findings, names: dict[str, str], folder: Path
) -> list[str]:
    """Draw every figure of ``names`` (:func:`_figure_files`) into ``folder``, each copied
    from the cache where its data, code and matplotlib are those of a figure drawn before;
    return the names of those drawn anew."""
    figure = FigureCache(folder)
    _draw_paper_figures(figure, ex.runs, ex.grid, findings, names)
    for section in _SECTIONS_WITH_FIGURES:
        _draw_section_figures(figure, section, getattr(ex, section), names)
    return figure.drawn


def publish_report(
    out: Path,
    draw: Callable[[Path], object],
    finish: Callable[[], tuple[str, float]],
) -> tuple[Path, bool, float, list[str]]:
    """Publish a report in ``out``: its figures, then ``out/reproduction.md``, each atomically.

    ``draw`` fills a temporary folder with the figures; only then is ``out`` touched:
    ``finish`` (which may write beside the report, as the derivation report does) gives the
    Markdown, the figures that differ from those in ``out/figures`` are merged into it (each
    replaced in one rename; an unchanged one is not rewritten, files the report did not
    write kept) and the Markdown written in one rename. A failure in ``draw`` leaves ``out``
    as it was, with nothing temporary in it.

    Parameters
    ----------
    out : Path
        Folder of the report.
    draw : callable (Path) -> object
        Writes every figure into the folder it is given.
    finish : callable () -> (str, float)
        The report's Markdown and the seconds it took to make.

    Returns
    -------
    tuple of (Path, bool, float, list of str)
        The Markdown's path, whether it was written (:func:`~...storage.provenance.write_report`),
        ``finish``'s seconds and the names of the figures written (new or changed), sorted.

    Raises
    ------
    InputError
        ``out`` cannot be written.
    """
    with tempfile.TemporaryDirectory() as tmp:
        staged = Path(tmp) / "figures"
        staged.mkdir()
        # Everything that can fail happens before the old report is touched.
        draw(staged)
        text, seconds = finish()
        old = Path(out) / "figures"
        changed = sorted(
            p.name for p in staged.iterdir()
            if not (old / p.name).is_file() or (old / p.name).read_bytes() != p.read_bytes()
        )  # fmt: skip
        publish_folder(
            old,
            lambda folder: [(folder / n).write_bytes((staged / n).read_bytes()) for n in changed],
        )
    path = Path(out) / "reproduction.md"
    return path, write_report(path, text), seconds, changed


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
        Called as stage ``k`` of ``n`` starts (one stage per run of
        :func:`~.runs.run_all` and of :func:`~.runs.run_mujoco`, one for the MuJoCo
        comparison when MuJoCo is missing); the last call has ``k == n``. Silent by default.

    Returns
    -------
    dict
        ``path``, ``written`` (False: the file held the same report but for its stamp, and
        was left as it was), ``seconds``, ``figures`` (names), ``claims``,
        ``tuning_recomputed``, ``readings_recomputed`` (the readings of the paper's units),
        ``beyond_recomputed``, ``beyond_sweeps_recomputed``,
        ``beyond_tuning_recomputed``, ``long_horizons_recomputed``, ``robot_recomputed`` (the
        real-robot matrix's groups), ``mujoco_recomputed``,
        ``figures_drawn`` (the figures drawn anew; the others were copied from the cache),
        ``figures_changed`` (those whose file in ``out/figures`` was new or changed, and written).

    Raises
    ------
    InputError
        A ``duration`` shorter than :data:`~.claims.MIN_DURATION_S`, a
        ``FIVEBAR_SMC_LANES`` that names no instruction set, or a file of the user's in
        ``out/figures`` that bears a figure's name, before anything runs.
    """
    claims.check_duration(duration)
    # The report's batches (sweeps, tunings) start minutes in: their setting is read now.
    lane_isa()
    start = time.perf_counter()
    out = Path(out)
    for name in _figure_files(with_reversal=True).values():  # a user's namesake: before any run
        check_namesake(out / "figures" / name, "report")
    with_mujoco = mujoco_available()
    stage = Stages(stage_count(with_mujoco), progress)
    drawn: list[str] = []
    judged: list[Findings] = []

    def drawn_ahead(draw: Callable[[FigureCache], None]) -> None:
        # Into the cache (copied from it below, when the report's figures are made): drawn
        # while the background sections run, rather than after every one is done, on one core.
        with tempfile.TemporaryDirectory() as tmp:
            ahead = FigureCache(Path(tmp), cached_only=True)
            draw(ahead)
        drawn.extend(ahead.drawn)

    def while_waiting(runs: Runs, functions: dict, grid: dict) -> None:
        # This thread would wait for the workers: the step-halving runs, the claims and the
        # figures of this process's own results are made now.
        stage("metrics and claims (with the step-halving runs)")
        judged.append(claims.judge(runs, functions))
        names = _figure_files(judged[0].reversal is not None)
        drawn_ahead(lambda figure: _draw_paper_figures(figure, runs, grid, judged[0], names))

    def on_section(section: str, data: object) -> None:
        if section in _SECTIONS_WITH_FIGURES:
            names = _figure_files(False)  # the sections' figures' names do not depend on it
            drawn_ahead(lambda figure: _draw_section_figures(figure, section, data, names))

    ex = run_experiments(duration, stage, with_mujoco, while_waiting=while_waiting,
                         on_section=on_section)  # fmt: skip
    findings = judged[0]
    names = _figure_files(findings.reversal is not None)

    def draw(folder: Path) -> None:
        stage("figures")
        drawn.extend(d for d in _draw_figures(ex, findings, names, folder) if d not in drawn)

    def finish() -> tuple[str, float]:
        stage("writing the derivation and reproduction reports")
        derive(out)
        seconds = time.perf_counter() - start
        return render(ex, findings, names, stamp(seconds, f"{ex.run_count()} runs"), out), seconds

    path, written, seconds, changed = publish_report(out, draw, finish)
    return {"path": str(path), "written": written, "seconds": seconds, "figures": sorted(names.values()),
            "figures_changed": changed,
            "claims": [c.__dict__ for c in findings.claims], "tuning_recomputed": ex.fair.recomputed,
            "readings_recomputed": ex.fair.readings_recomputed,
            "beyond_recomputed": ex.beyond.recomputed,
            "beyond_sweeps_recomputed": ex.beyond_studies.sweeps_recomputed,
            "beyond_tuning_recomputed": ex.beyond_studies.tunings_recomputed,
            "long_horizons_recomputed": ex.long.recomputed, "robot_recomputed": ex.robot.recomputed,
            "mujoco_recomputed": ex.mujoco_recomputed, "figures_drawn": drawn}  # fmt: skip
