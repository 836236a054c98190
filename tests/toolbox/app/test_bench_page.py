"""``bench --page``: the printed figures go between the target's markers, nothing else moves,
and a page without the markers is refused before any bench runs."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from cli_runs import run

from fivebar_smc.toolbox.app import bench_page, call_trace

PAGE = """\
# Benchmarks

Prose the user wrote, kept byte for byte.

<!-- bench layout: start -->
old figures
<!-- bench layout: end -->

More prose.   Trailing spaces kept.
<!-- bench peers: start -->
the peers' figures, untouched
<!-- bench peers: end -->
"""
LINES = ["files entered: 22", "re-entries: 50 (target <= 50)"]


@pytest.fixture
def stub_bench(monkeypatch):
    """A layout bench that returns fixed lines at once, counting its calls."""
    calls = []

    def fake(main):
        calls.append(main)
        return {"lines": list(LINES)}

    monkeypatch.setattr(call_trace, "bench_layout", fake)
    return calls


def test_the_figures_replace_the_target_s_section_only(capsys, tmp_path, stub_bench):
    page = tmp_path / "benchmarks.md"
    page.write_text(PAGE)
    code, out, err = run(capsys, "bench", "layout", "--page", str(page))
    assert code == 0, err
    assert len(stub_bench) == 1
    text = page.read_text()
    start, end = bench_page.markers("layout")
    a, b = text.index(start), text.index(end)
    before, section, after = text[:a], text[a + len(start) : b], text[b:]
    assert before == PAGE[: PAGE.index(start)]
    assert after == PAGE[PAGE.index(end) :]  # the other target's section included
    assert "old figures" not in section
    assert "```text\n" + "\n".join(LINES) + "\n```" in section
    assert "`fivebar-smc bench layout` on " in section and " UTC, fivebar-smc " in section
    # The printed lines are the same as without --page, and the page is named.
    assert out.splitlines()[: len(LINES)] == LINES
    assert str(page) in out.splitlines()[-1]


def test_a_second_run_rewrites_the_same_section(capsys, tmp_path, stub_bench):
    page = tmp_path / "benchmarks.md"
    page.write_text(PAGE)
    for _ in range(2):
        code, _, err = run(capsys, "bench", "layout", "--page", str(page), "--json")
        assert code == 0, err
    text = page.read_text()
    assert text.count("files entered: 22") == 1
    assert text.count(bench_page.markers("layout")[0]) == 1


@pytest.mark.parametrize(
    "text",
    [
        "# My notes\n\nno markers here\n",
        PAGE.replace("<!-- bench layout: end -->\n", ""),  # a start without its end
        PAGE + "<!-- bench layout: start -->\n",  # twice
        "<!-- bench layout: end -->\nx\n<!-- bench layout: start -->\n",  # out of order
    ],
    ids=["none", "no-end", "twice", "reversed"],
)
def test_a_page_without_the_target_s_markers_is_refused_before_the_bench_runs(
    capsys, tmp_path, stub_bench, text
):
    page = tmp_path / "notes.md"
    page.write_text(text)
    code, out, err = run(capsys, "bench", "layout", "--page", str(page))
    assert code == 2
    assert "--page" in err and "<!-- bench layout: start -->" in err
    assert stub_bench == []  # refused before any computation
    assert page.read_text() == text  # the user's file is untouched
    assert out == ""


REFUSAL_PROBE = """
import contextlib, io, json, sys
from fivebar_smc.toolbox.app.cli import main
err = io.StringIO()
with contextlib.redirect_stderr(err):
    try:
        code = main(["bench", "cli", "--page", sys.argv[1]])
    except SystemExit as exc:
        code = exc.code
print(json.dumps({"code": code, "err": err.getvalue(), "loaded": sorted(sys.modules)}))
"""


def test_a_bad_page_is_refused_before_the_bench_s_modules_load(tmp_path):
    # The refusal costs what reading a page costs: none of the bench's own modules (CasADi,
    # the experiment, the peers) load first. They took 2.3 s before the page was read.
    page = tmp_path / "dup.md"
    text = "<!-- bench cli: start -->\n<!-- bench cli: end -->\n" * 2
    page.write_text(text)
    out = subprocess.run([sys.executable, "-c", REFUSAL_PROBE, str(page)], capture_output=True,
                         text=True, timeout=600, check=True)  # fmt: skip
    record = json.loads(out.stdout.strip().splitlines()[-1])
    assert record["code"] == 2 and "found 2 and 2" in record["err"]
    heavy = {
        "casadi",
        "numpy",
        "fivebar_smc.toolbox.app.bench",
        "fivebar_smc.toolbox.app.command_bench",
    }
    assert not heavy & set(record["loaded"]), sorted(heavy & set(record["loaded"]))
    assert page.read_text() == text


def test_a_missing_page_is_refused(capsys, tmp_path, stub_bench):
    code, _, err = run(capsys, "bench", "layout", "--page", str(tmp_path / "absent.md"))
    assert code == 2 and "cannot be read" in err
    assert stub_bench == []


def test_the_recorded_command_names_the_options_that_change_the_figures():
    from argparse import Namespace

    from fivebar_smc.toolbox.app.cli.reports import _bench_command

    args = Namespace(target="cli", repeats=3, all=True, page="x.md", quiet=True, json=True)
    assert _bench_command(args) == "fivebar-smc bench cli --repeats 3 --all"
    args = Namespace(target="paths", repeats=None, all=False)
    assert _bench_command(args) == "fivebar-smc bench paths"


def test_the_project_s_benchmarks_page_holds_every_section_once():
    # Each section the page carries can be rewritten by its bench: its markers once each.
    import re
    from pathlib import Path

    page = Path(__file__).resolve().parents[3] / "docs" / "benchmarks.md"
    text = page.read_text(encoding="utf-8")
    targets = set(re.findall(r"<!-- bench (\w+): start -->", text))
    assert {"paths", "peers", "cli", "layout"} <= targets
    for target in targets:
        a, b = bench_page.section_span(text, target, str(page))
        assert a < b
