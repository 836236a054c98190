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

from ...storage.atomic import publish_folder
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


def _draw_figures(
    ex: Experiments, findings: Findings, names: dict[str, str], folder: Path
) -> list[str]:
    """Draw every figure of ``names`` (:func:`_figure_files`) into ``folder``, each copied
    from the cache where its data, code and matplotlib are those of a figure drawn before;
    return the names of those drawn anew."""
    runs, labels = ex.runs, [lb for lb, _, _ in RUNS]
    figure = FigureCache(folder)
    _draw_run_figures(figure, runs, names)
    figure(figs.long_horizons, ex.long.rows, long_horizons.SCENARIOS, name=names["long_horizons"])
    figure(figs.robustness_map, ex.grid, labels, MAP_DISTURBANCES, MAP_COULOMBS,
           name=names["robustness"])  # fmt: skip
    robot_labels = [lb for lb, _, _ in hardware_matrix.CONTROLLERS]
    factors = hardware_matrix.factors()
    for sc in hardware_matrix.SCENARIOS:
        figure(figs.real_robot, ex.robot, robot_labels, factors, sc,
               name=names[f"real_robot_{sc}"])  # fmt: skip
    if findings.reversal is not None:
        figure(figs.reversal_zoom, runs[("paper", _IFO[1])], runs[("smooth-friction", _IFO[1])],
               findings.reversal["t0"], name=names["reversal"])  # fmt: skip
    return figure.drawn


def publish_report(
    out: Path,
    draw: Callable[[Path], object],
    finish: Callable[[], tuple[str, float]],
) -> tuple[Path, bool, float]:
    """Publish a report in ``out``: its figures, then ``out/reproduction.md``, each atomically.

    ``draw`` fills a temporary folder with the figures; only then is ``out`` touched:
    ``finish`` (which may write beside the report, as the derivation report does) gives the
    Markdown, the figure folder is merged into ``out/figures`` (each figure replaced in one
    rename, files the report did not write kept) and the Markdown written in one rename.
    A failure in ``draw`` leaves ``out`` as it was, with nothing temporary in it.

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
    tuple of (Path, bool, float)
        The Markdown's path, whether it was written (:func:`~...storage.provenance.write_report`)
        and ``finish``'s seconds.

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
        publish_folder(
            out / "figures",
            lambda folder: [
                (folder / p.name).write_bytes(p.read_bytes()) for p in staged.iterdir()
            ],
        )
    path = Path(out) / "reproduction.md"
    return path, write_report(path, text), seconds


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
        ``tuning_recomputed``, ``beyond_recomputed``, ``beyond_sweeps_recomputed``,
        ``beyond_tuning_recomputed``, ``long_horizons_recomputed``, ``mujoco_recomputed``,
        ``figures_drawn`` (the figures drawn anew; the others were copied from the cache).

    Raises
    ------
    InputError
        A ``duration`` shorter than :data:`~.claims.MIN_DURATION_S`, before anything runs.
    """
    claims.check_duration(duration)
    start = time.perf_counter()
    out = Path(out)
    with_mujoco = mujoco_available()
    stage = Stages(stage_count(with_mujoco), progress)
    drawn: list[str] = []

    def while_waiting(runs: Runs) -> None:
        # This thread would wait for the workers: the step-halving runs and the figures of
        # the paper's runs are made now (the figures into the cache, copied from it below),
        # rather than after every worker is done, on one core.
        claims.step_halving_ratios(runs)
        with tempfile.TemporaryDirectory() as tmp:
            early = FigureCache(Path(tmp), cached_only=True)
            _draw_run_figures(early, runs, _figure_files(False))
        drawn.extend(early.drawn)

    ex = run_experiments(duration, stage, with_mujoco, while_waiting=while_waiting)
    stage("metrics and claims (with the step-halving runs)")
    findings = claims.judge(ex)
    names = _figure_files(findings.reversal is not None)

    def draw(folder: Path) -> None:
        stage("figures")
        drawn.extend(d for d in _draw_figures(ex, findings, names, folder) if d not in drawn)

    def finish() -> tuple[str, float]:
        stage("writing the derivation and reproduction reports")
        derive(out)
        seconds = time.perf_counter() - start
        return render(ex, findings, names, stamp(seconds, f"{ex.run_count()} runs")), seconds

    path, written, seconds = publish_report(out, draw, finish)
    return {"path": str(path), "written": written, "seconds": seconds, "figures": sorted(names.values()),
            "claims": [c.__dict__ for c in findings.claims], "tuning_recomputed": ex.fair.recomputed,
            "beyond_recomputed": ex.beyond.recomputed,
            "beyond_sweeps_recomputed": ex.beyond_studies.sweeps_recomputed,
            "beyond_tuning_recomputed": ex.beyond_studies.tunings_recomputed,
            "long_horizons_recomputed": ex.long.recomputed,
            "mujoco_recomputed": ex.mujoco_recomputed, "figures_drawn": drawn}  # fmt: skip
