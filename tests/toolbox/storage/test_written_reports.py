"""Reports rewritten only when their content changes, and ``+dirty`` only for changed sources."""

from __future__ import annotations

import shutil
import subprocess

import pytest

from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.storage.provenance import commit_of, stamp, write_report


def _report(body: str, seconds: float) -> str:
    return f"# A report\n\n{stamp(seconds, 'note')}\n\n{body}\n"


def test_a_report_differing_only_in_its_stamp_is_left_as_it_was(tmp_path):
    path = tmp_path / "report.md"
    assert write_report(path, _report("figures: 1.5", 3.0))
    first = path.read_text()
    inode, mtime = path.stat().st_ino, path.stat().st_mtime_ns
    assert not write_report(path, _report("figures: 1.5", 7.0))  # another run time
    assert path.read_text() == first
    assert (path.stat().st_ino, path.stat().st_mtime_ns) == (inode, mtime)


@pytest.mark.parametrize("note", ["from the cache", ""])
def test_a_stamp_inside_a_sentence_is_set_aside_too(tmp_path, note):
    # A mechanism report's stamp stands mid-line, between its summary and its
    # "Regenerate with" sentence; `derive --json` said "written": true on every warm run.
    path = tmp_path / "arm.md"

    def text(seconds, body="M11 = 0.25"):
        return f"# arm\n\nA 2R arm. {stamp(seconds, note)} Regenerate with `x`.\n\n{body}\n"

    assert write_report(path, text(1.6))
    assert not write_report(path, text(0.01))
    assert write_report(path, text(0.01, "M11 = 0.26"))  # content changed beside it
    assert write_report(path, text(0.01).replace("Regenerate with", "Made again with"))


def test_a_report_whose_content_changed_is_rewritten(tmp_path):
    path = tmp_path / "report.md"
    write_report(path, _report("figures: 1.5", 3.0))
    assert write_report(path, _report("figures: 1.6", 3.0))
    assert "figures: 1.6" in path.read_text()
    for mine in (b"\xff\xfe not text", b"my own notes\n"):  # not a report: the user's, kept
        path.write_bytes(mine)
        with pytest.raises(InputError, match="is not a report fivebar-smc wrote"):
            write_report(path, _report("figures: 1.6", 3.0))
        assert path.read_bytes() == mine


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_dirty_means_the_sources_changed(tmp_path):
    def git(*args):
        subprocess.run(["git", "-C", str(tmp_path), *args], check=True, capture_output=True)

    git("init", "-q")
    assert commit_of(tmp_path) is None  # a repository without a commit yet
    (tmp_path / "toolbox").mkdir()
    (tmp_path / "toolbox" / "law.py").write_text("x = 1\n")
    (tmp_path / "reports").mkdir()
    (tmp_path / "reports" / "report.md").write_text("made at 10:00\n")
    git("add", ".")
    git("-c", "user.name=t", "-c", "user.email=t@t", "commit", "-q", "-m", "first")
    clean = commit_of(tmp_path)
    assert clean and not clean.endswith("+dirty")
    (tmp_path / "reports" / "report.md").write_text("made at 11:00\n")  # a regenerated report
    assert commit_of(tmp_path) == clean
    (tmp_path / "toolbox" / "new.py").write_text("y = 2\n")  # an untracked source
    assert commit_of(tmp_path) == clean + "+dirty"
    (tmp_path / "toolbox" / "new.py").unlink()
    (tmp_path / "toolbox" / "law.py").write_text("x = 2\n")  # a changed source
    assert commit_of(tmp_path) == clean + "+dirty"
    assert commit_of(tmp_path / "toolbox") is None  # no repository there


@pytest.mark.parametrize(
    "args, line",
    [(["derive", "--quiet"], "`fivebar-smc derive --out OUT`"),
     (["derive", "--mechanism", "two-link-arm", "--quiet"],
      "`fivebar-smc derive --mechanism two-link-arm --out OUT`")],
    ids=["five-bar", "described"],
)  # fmt: skip
def test_a_report_names_the_command_that_writes_it_again_with_its_folder(
    args, line, capsys, tmp_path
):
    # The trial's case: a report written with --out said to regenerate it without, which
    # writes ./reports instead.
    from cli_runs import run

    out = tmp_path / "my reports"
    code, _, err = run(capsys, *args, "--out", str(out))
    assert code == 0, err
    written = out / ("derivation.md" if "--mechanism" not in args else "mechanisms/two-link-arm.md")
    assert line.replace("OUT", f"'{out}'") in written.read_text()


def test_the_regenerate_command_leaves_out_the_defaults_and_quotes_words():
    from fivebar_smc.toolbox.storage.provenance import regenerate_command

    assert regenerate_command("report") == "fivebar-smc report"
    assert regenerate_command("report", out="reports", duration=None) == "fivebar-smc report"
    assert (
        regenerate_command("report", out="r 2", duration=3.0)
        == "fivebar-smc report --out 'r 2' --duration 3"
    )


def test_a_derivation_reports_stamp_says_how_each_stage_was_made():
    # The trial's case: functions from the cache and checks run anew were stamped "derived
    # and checked afresh".
    from fivebar_smc.toolbox.app.mechanism_report import made_note

    assert made_note(True, True) == "derived and checked afresh"
    assert made_note(False, False) == "from the cache"
    assert made_note(False, True) == "derivation from the cache, checks run afresh"
    assert made_note(True, False) == "derived afresh, checks from the cache"
