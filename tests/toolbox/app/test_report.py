"""The reproduction report builder: its publishing, and the report itself on a short horizon.

The tests that read the report share one, built once per session (``short_report`` in
``tests/conftest.py``, marked slow there); the publishing properties are tested on
:func:`~fivebar_smc.toolbox.app.reproduction.build.publish_report` itself."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import numpy as np
import pytest
from matplotlib.figure import Figure
from short_report import FIGURE_FUNCTIONS

from fivebar_smc.toolbox.app import figures as report_figures
from fivebar_smc.toolbox.app.report_tables import CHATTER_WINDOW
from fivebar_smc.toolbox.app.reproduction import build, build_report
from fivebar_smc.toolbox.app.reproduction.build import publish_report
from fivebar_smc.toolbox.storage.provenance import stamp

#: Reports as the report writes them: stamped (a file without a stamp is the user's, kept).
OLD_REPORT = f"# reproduction\n\n{stamp(1.0)}\n\nold report\n"
NEW_REPORT = f"# reproduction\n\n{stamp(2.0)}\n\nnew report\n"
VERDICTS = ("holds", "does not hold", "holds only")


def test_report_links_only_to_figures_that_exist(short_report):
    out, result = short_report.out, short_report.result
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


def test_a_bad_lanes_setting_is_refused_before_the_report_runs(tmp_path, monkeypatch):
    from fivebar_smc.toolbox import InputError

    monkeypatch.setenv("FIVEBAR_SMC_LANES", "avx9")
    with pytest.raises(InputError, match=r"FIVEBAR_SMC_LANES='avx9': allowed avx512, avx2 or off"):
        build_report(tmp_path / "r")
    assert not (tmp_path / "r").exists()


def test_report_keeps_the_files_it_did_not_write(short_report):
    out = short_report.out
    assert (out / "thesis.tex").read_text() == "my thesis"
    assert (out / "figures" / "my_sketch.png").read_bytes() == b"mine"


def test_report_has_every_section_and_computed_verdicts(short_report):
    out, result = short_report.out, short_report.result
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


def _previous_report(out: Path) -> dict[Path, bytes]:
    """A report published in ``out`` with a user's own files beside it; every file's bytes."""
    (out / "figures").mkdir(parents=True)
    (out / "thesis.tex").write_text("my thesis")
    (out / "figures" / "my_sketch.png").write_bytes(b"mine")

    def draw(folder):
        (folder / "a.png").write_bytes(b"old a")
        (folder / "b.png").write_bytes(b"old b")

    publish_report(out, draw, lambda: (OLD_REPORT, 1.0))
    return _files(out)


def _files(out: Path) -> dict[Path, bytes]:
    return {p: p.read_bytes() for p in sorted(out.rglob("*")) if p.is_file()}


def test_publishing_replaces_the_report_s_files_and_keeps_the_user_s(tmp_path):
    out = tmp_path / "reports"
    before = _previous_report(out)
    assert before[out / "reproduction.md"] == OLD_REPORT.encode()
    assert before[out / "figures" / "a.png"] == b"old a"

    def draw(folder):
        (folder / "a.png").write_bytes(b"new a")

    path, written, seconds, changed = publish_report(out, draw, lambda: (NEW_REPORT, 2.0))
    assert (path, written, seconds, changed) == (out / "reproduction.md", True, 2.0, ["a.png"])
    after = _files(out)
    assert after[out / "reproduction.md"] == NEW_REPORT.encode()
    assert after[out / "figures" / "a.png"] == b"new a"
    # What this publication did not write stays as it was.
    for kept in ("thesis.tex", "figures/my_sketch.png", "figures/b.png"):
        assert after[out / kept] == before[out / kept], kept
    assert set(after) == set(before)
    assert [p.name for p in tmp_path.iterdir()] == ["reports"]  # nothing temporary beside it


def test_the_same_report_again_is_not_rewritten(tmp_path):
    out = tmp_path / "reports"
    _previous_report(out)
    stamp = (out / "reproduction.md").stat().st_mtime_ns
    figure = (out / "figures" / "a.png").stat().st_mtime_ns

    def draw(folder):  # the same figures again, and one changed
        (folder / "a.png").write_bytes(b"old a")
        (folder / "b.png").write_bytes(b"new b")

    _, written, _, changed = publish_report(out, draw, lambda: (OLD_REPORT, 1.0))
    assert written is False and (out / "reproduction.md").stat().st_mtime_ns == stamp
    assert changed == ["b.png"] and (out / "figures" / "b.png").read_bytes() == b"new b"
    assert (out / "figures" / "a.png").stat().st_mtime_ns == figure  # not rewritten


@pytest.mark.parametrize("fails_in", ["draw", "finish"])
def test_a_failed_report_leaves_the_previous_one(tmp_path, fails_in):
    out = tmp_path / "reports"
    before = _previous_report(out)
    finished = []

    def draw(folder):
        (folder / "a.png").write_bytes(b"half-drawn a")
        if fails_in == "draw":
            raise RuntimeError("interrupted while drawing")

    def finish():
        finished.append(True)
        raise RuntimeError("interrupted while writing")

    with pytest.raises(RuntimeError, match="interrupted"):
        publish_report(out, draw, finish)
    assert finished == ([] if fails_in == "draw" else [True])  # a failed drawing writes nothing
    assert _files(out) == before
    assert not [p for p in out.rglob(".*")]  # no temporary file or folder left in the report
    assert [p.name for p in tmp_path.iterdir()] == ["reports"]


def test_the_report_is_written_only_through_its_publishing_function():
    # So the properties above hold for build_report: it touches its folder in no other way.
    tree = ast.parse(Path(build.__file__).read_text())
    (fn,) = [n for n in tree.body if isinstance(n, ast.FunctionDef) and n.name == "build_report"]
    called = {ast.unparse(n.func) for n in ast.walk(fn) if isinstance(n, ast.Call)}
    assert "publish_report" in called
    writers = {"publish_folder", "write_report", "write_text_atomic", "write_text", "write_bytes"}
    assert not [c for c in called if c.split(".")[-1] in writers]
    # The derivation report, written beside it, is refreshed only once the figures are drawn.
    (finish,) = [n for n in ast.walk(fn) if isinstance(n, ast.FunctionDef) and n.name == "finish"]
    assert "derive" in {ast.unparse(n.func) for n in ast.walk(finish) if isinstance(n, ast.Call)}


@pytest.mark.slow
def test_a_report_made_again_from_unchanged_code_rewrites_nothing(short_report):
    # The main job on an unchanged checkout leaves every tracked file as it was: the reports
    # are rewritten only when their content changes (their stamp line aside), the figures are
    # the same bytes, and nothing in the text changes from run to run (no timings).
    out = short_report.out
    files = [out / "reproduction.md", out / "derivation.md", *sorted((out / "figures").iterdir())]
    before = {p: p.read_bytes() for p in files}
    stamps = {p: p.stat().st_mtime_ns for p in files[:2]}
    again = build_report(out, duration=short_report.duration)
    assert again["written"] is False
    assert {p: p.read_bytes() for p in files} == before
    assert {p: p.stat().st_mtime_ns for p in files[:2]} == stamps
    # Every stage is kept by its inputs: this report read every section back, the real-robot
    # matrix's groups included.
    counts = {k: v for k, v in again.items() if k.endswith("_recomputed")}
    assert "robot_recomputed" in counts and len(counts) >= 7
    assert counts == dict.fromkeys(counts, 0)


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


def test_every_markdown_table_row_has_its_header_s_cells(short_report):
    out = short_report.out
    for name in ("reproduction.md", "derivation.md"):
        assert _table_rows_match_their_header((out / name).read_text()) == [], name


def test_every_report_figure_is_a_figure_with_every_axis_labelled(short_report):
    result, drawn = short_report.result, short_report.drawn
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


def test_the_chattering_chart_uses_the_table_s_window(short_report):
    drawn = short_report.drawn
    (fig,) = drawn["chattering_bars"]
    ax = fig.axes[0]
    window = f"[{CHATTER_WINDOW[0]:g}, {CHATTER_WINDOW[1]:g}) s"
    assert window in ax.get_title() + ax.get_xlabel() + ax.get_ylabel()


def test_the_robustness_colour_scale_spans_the_plotted_values(short_report):
    drawn = short_report.drawn
    (fig,) = drawn["robustness_map"]
    images = [im for ax in fig.axes for im in ax.get_images()]
    values = np.concatenate([np.ma.filled(im.get_array(), np.nan).ravel() for im in images])
    values = values[np.isfinite(values)]
    norm = images[0].norm
    assert norm.vmin == pytest.approx(values.min()) and norm.vmax == pytest.approx(values.max())


def test_progress_counts_every_stage_once_and_ends_at_n(short_report):
    calls = short_report.calls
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


def test_the_background_sections_run_in_processes_even_on_one_core(monkeypatch):
    # CasADi graphs may not be built from two threads at once: on one core, "one worker"
    # would run the real-robot matrix and the tuned comparison in the report's own process.
    from concurrent.futures import ThreadPoolExecutor

    from fivebar_smc.toolbox.app import (
        beyond_studies,
        fair_comparison,
        hardware_matrix,
        long_horizons,
    )
    from fivebar_smc.toolbox.app.reproduction import runs

    asked = {}

    def stub(name):
        def run(*args, workers=None, **kwargs):
            asked[name] = workers

        return run

    monkeypatch.setattr("os.cpu_count", lambda: 1)
    monkeypatch.setattr(hardware_matrix, "run_matrix", stub("robot"))
    monkeypatch.setattr(fair_comparison, "run_comparison", stub("fair"))
    monkeypatch.setattr(long_horizons, "run_section", stub("long"))
    monkeypatch.setattr(beyond_studies, "run_studies", stub("beyond_studies"))
    with ThreadPoolExecutor(4) as pool:
        for future in runs._start_background(pool, 0.5, lambda *a: None).values():
            future.result()
    assert asked["robot"] >= 2 and asked["fair"] >= 2  # 1 would mean this process
    assert asked["long"] >= 1 and asked["beyond_studies"] in (None, 1)  # 0 would mean this one
