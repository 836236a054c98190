"""The reproduction report builder, on a short horizon."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure

from fivebar_smc.toolbox.app import figures as report_figures
from fivebar_smc.toolbox.app.report_tables import CHATTER_WINDOW
from fivebar_smc.toolbox.app.reproduction import build_report, claims

VERDICTS = ("holds", "does not hold", "holds only")
#: Every figure function of the report.
FIGURE_FUNCTIONS = ("paths", "ee_errors", "controls", "adaptive_gains", "spectra", "lyapunov",
                    "chattering_bars", "reversal_zoom", "robustness_map", "real_robot",
                    "long_horizons")  # fmt: skip


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """The report on a short horizon, with the figures it drew and its progress calls."""
    out = tmp_path_factory.mktemp("reports")
    # A user's own files in the output folder and in its figures/: the report keeps them.
    (out / "thesis.tex").write_text("my thesis")
    (out / "figures").mkdir()
    (out / "figures" / "my_sketch.png").write_bytes(b"mine")
    drawn: dict[str, list[Figure]] = {}
    calls: list[tuple[int, int, str]] = []

    def recording(name, fn):
        def wrapper(*args, **kwargs):
            fig = fn(*args, **kwargs)
            drawn.setdefault(name, []).append(fig)
            return fig

        return wrapper

    with pytest.MonkeyPatch.context() as mp:
        for name in FIGURE_FUNCTIONS:
            mp.setattr(report_figures, name, recording(name, getattr(report_figures, name)))
        result = build_report(
            out, duration=3.5, progress=lambda k, n, what: calls.append((k, n, what))
        )
    return out, result, drawn, calls


def test_report_links_only_to_figures_that_exist(report):
    out, result, _, _ = report
    text = (out / "reproduction.md").read_text()
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", text)
    assert len(links) == len(result["figures"]) >= 8
    for link in links:
        png = out / link
        assert png.is_file() and png.read_bytes()[:4] == b"\x89PNG", link
    assert (out / "derivation.md").is_file()


def test_a_report_too_short_for_its_verdicts_is_refused_before_running(tmp_path):
    from fivebar_smc.toolbox import InputError

    with pytest.raises(InputError, match=r"needs at least 3\.5 s"):
        build_report(tmp_path / "r", duration=3.0)
    assert not (tmp_path / "r").exists()


def test_report_keeps_the_files_it_did_not_write(report):
    out, *_ = report
    assert (out / "thesis.tex").read_text() == "my thesis"
    assert (out / "figures" / "my_sketch.png").read_bytes() == b"mine"


def test_report_has_every_section_and_computed_verdicts(report):
    out, result, _, _ = report
    text = (out / "reproduction.md").read_text()
    for heading in ("## Claims of the paper", "## Metrics", "## Sliding dynamics", "## Evidence for the findings",
                    "## Toward the real robot", "## Where the paper is ambiguous",
                    "## A fair comparison", "## Which reading reproduces the paper",
                    "## Long horizons", "### The standard remedies"):  # fmt: skip
        assert heading in text
    assert len(result["claims"]) == 6
    assert all(c["verdict"].startswith(VERDICTS) for c in result["claims"])
    assert "**unstable**" in text  # the printed surface's sliding dynamics
    # Five controllers in the metrics table, and again in the model-vs-MuJoCo table.
    assert text.count("| paper |") == 10 and text.count("| nominal |") == 10
    assert text.count("| smooth-friction |") == 5
    assert "## The same experiment on an independent plant: MuJoCo" in text
    assert "Made by fivebar-smc" in text and "runs" in text


def test_a_failed_report_leaves_the_previous_one(report, monkeypatch):
    out, *_ = report
    before = (out / "reproduction.md").read_text()
    figures_before = sorted(p.name for p in (out / "figures").iterdir())

    def boom(*args, **kwargs):
        raise RuntimeError("interrupted while drawing")

    monkeypatch.setattr(report_figures, "chattering_bars", boom)
    # A short horizon keeps this test quick; the shortest the verdicts accept is 3.5 s.
    monkeypatch.setattr(claims, "MIN_DURATION_S", 1.5)
    with pytest.raises(RuntimeError):
        build_report(out, duration=1.5)
    assert (out / "reproduction.md").read_text() == before
    assert sorted(p.name for p in (out / "figures").iterdir()) == figures_before
    assert not [p for p in Path(out).iterdir() if p.name.startswith(".")]


@pytest.mark.slow
def test_a_report_made_again_from_unchanged_code_rewrites_nothing(report):
    # The main job on an unchanged checkout leaves every tracked file as it was: the reports
    # are rewritten only when their content changes (their stamp line aside), the figures are
    # the same bytes, and nothing in the text changes from run to run (no timings).
    out, *_ = report
    files = [out / "reproduction.md", out / "derivation.md", *sorted((out / "figures").iterdir())]
    before = {p: p.read_bytes() for p in files}
    stamps = {p: p.stat().st_mtime_ns for p in files[:2]}
    again = build_report(out, duration=3.5)
    assert again["written"] is False
    assert {p: p.read_bytes() for p in files} == before
    assert {p: p.stat().st_mtime_ns for p in files[:2]} == stamps


def _table_rows_match_their_header(text: str) -> list[str]:
    bad, ncols = [], None
    for line in text.splitlines():
        if not line.startswith("|"):
            ncols = None
            continue
        if line.startswith("|---"):
            continue
        n = line.count("|") - line.count("\\|")
        ncols = n if ncols is None else ncols
        if n != ncols:
            bad.append(line[:100])
    return bad


def test_every_markdown_table_row_has_its_header_s_cells(report):
    out, *_ = report
    for name in ("reproduction.md", "derivation.md"):
        assert _table_rows_match_their_header((out / name).read_text()) == [], name


def test_every_report_figure_is_a_figure_with_every_axis_labelled(report):
    _, result, drawn, _ = report
    assert sum(len(v) for v in drawn.values()) == len(result["figures"])
    assert set(drawn) >= set(FIGURE_FUNCTIONS) - {"reversal_zoom"}
    unlabelled = []
    for name, fig_list in drawn.items():
        for fig in fig_list:
            assert isinstance(fig, Figure), name
            for ax in fig.axes:
                cbar = getattr(ax, "_colorbar", None)
                if cbar is not None:  # a colour bar: its long axis says what and which unit
                    label = ax.get_ylabel() if cbar.orientation == "vertical" else ax.get_xlabel()
                    if not label.strip() or "(" not in label:
                        unlabelled.append((name, "colorbar"))
                    continue
                for which, label in (("x", ax.get_xlabel()), ("y", ax.get_ylabel())):
                    if not label.strip():
                        unlabelled.append((name, ax.get_title(), which))
    assert unlabelled == []


def test_the_figures_use_no_global_matplotlib_state():
    tree = ast.parse(Path(report_figures.__file__).read_text())
    imported = [
        a.name for node in ast.walk(tree) if isinstance(node, ast.Import) for a in node.names
    ]
    imported += [
        f"{node.module}.{a.name}"
        for node in ast.walk(tree)
        if isinstance(node, ast.ImportFrom)
        for a in node.names
    ]
    assert not [m for m in imported if "pyplot" in m]
    calls = [ast.unparse(node.func) for node in ast.walk(tree) if isinstance(node, ast.Call)]
    assert "matplotlib.use" not in calls and not [c for c in calls if c.startswith("plt.")]


def test_the_chattering_chart_uses_the_table_s_window(report):
    _, _, drawn, _ = report
    (fig,) = drawn["chattering_bars"]
    ax = fig.axes[0]
    window = f"[{CHATTER_WINDOW[0]:g}, {CHATTER_WINDOW[1]:g}) s"
    assert window in ax.get_title() + ax.get_xlabel() + ax.get_ylabel()


def test_the_robustness_colour_scale_spans_the_plotted_values(report):
    _, _, drawn, _ = report
    (fig,) = drawn["robustness_map"]
    images = [im for ax in fig.axes for im in ax.get_images()]
    values = np.concatenate([np.ma.filled(im.get_array(), np.nan).ravel() for im in images])
    values = values[np.isfinite(values)]
    norm = images[0].norm
    assert norm.vmin == pytest.approx(values.min()) and norm.vmax == pytest.approx(values.max())


def test_progress_counts_every_stage_once_and_ends_at_n(report):
    _, _, _, calls = report
    n = calls[0][1]
    assert [k for k, _, _ in calls] == list(range(1, n + 1))
    assert {total for _, total, _ in calls} == {n}
    assert all(what.strip() for _, _, what in calls)
    assert any("running" in what for _, _, what in calls)


def test_the_cached_studies_key_covers_every_module_their_numbers_come_from():
    # A change to any computing module recomputes the cached tunings, rows and long runs.
    from pathlib import Path

    from fivebar_smc.toolbox.app.stage_cache import SIMULATION_SOURCES

    root = Path(__file__).resolve().parents[3]
    need = [p for part in ("codegen", "dynamics", "controllers", "sim", "studies")
            for p in (root / "toolbox" / part).rglob("*.py")]  # fmt: skip
    need += [*(root / "toolbox" / "codegen" / "c").glob("*.c"), *(root / "analysis").glob("*.py")]
    kept = {p.resolve() for p in SIMULATION_SOURCES}
    assert need and not [p for p in need if p.resolve() not in kept]
