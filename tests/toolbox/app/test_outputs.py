"""Every writing command keeps what it did not write, and checks its output before computing."""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

import pytest
from cli_runs import run

from fivebar_smc.toolbox.errors import InputError
from fivebar_smc.toolbox.storage.outputs import SWEEP_COLUMNS, written_by

#: This package's provenance, as a record carries it.
OURS = '{"fivebar_smc": "0.1.0"}'
FOREIGN = {"notes.txt": "my notes", "thesis.tex": "my thesis", "data/raw.csv": "1,2,3"}

COMMANDS = {
    "simulate": ["simulate", "--controller", "smc", "--scenario", "nominal", "--duration", "0.2"],
    "sweep": ["sweep", "--controller", "smc", "--samples", "2", "--quiet"],
    "export": ["export"],
    "derive": ["derive", "--quiet"],
}
WRITES = {
    "simulate": {"result.npz", "result.csv", "result.png", "summary.json"},
    "sweep": {"samples.csv", "summary.json", "histograms.png"},
    "export": {"README.md"},
    "derive": {"derivation.md"},
}


def _foreign(folder):
    for name, text in FOREIGN.items():
        (folder / name).parent.mkdir(parents=True, exist_ok=True)
        (folder / name).write_text(text)


@pytest.mark.parametrize("command", [pytest.param(c, marks=pytest.mark.slow) if c == "sweep" else c
                                     for c in sorted(COMMANDS)])  # fmt: skip
def test_a_folder_holding_foreign_files_keeps_them(command, capsys, tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    _foreign(out)
    for _ in range(2):  # the second run replaces only its own files
        code, _, err = run(capsys, *COMMANDS[command], "--out", str(out))
        assert code == 0, err
        for name, text in FOREIGN.items():
            assert (out / name).read_text() == text, name
        assert WRITES[command] <= {p.name for p in out.iterdir()}


#: Every command that writes, with the function that would compute (never reached here),
#: in its command family's module of the CLI.
CLI = "fivebar_smc.toolbox.app.cli"
WRITING = {
    "report": (["report", "--quiet"], f"{CLI}.reports._cmd_report"),
    "derive": (["derive", "--quiet"], f"{CLI}.derivation._cmd_derive"),
    "derive --mechanism": (
        ["derive", "--mechanism", "four-bar", "--quiet"],
        f"{CLI}.derivation._cmd_derive",
    ),
    "simulate": (COMMANDS["simulate"], f"{CLI}.simulation._cmd_simulate"),
    "sweep": (COMMANDS["sweep"], f"{CLI}.studies._cmd_sweep"),
    "tune": (["tune", "--controller", "smc", "--quiet"], f"{CLI}.studies._cmd_tune"),
    "export": (["export"], f"{CLI}.derivation._cmd_export"),
    "export --controller": (["export", "--controller", "smc"], f"{CLI}.derivation._cmd_export"),
}


def _read_only_folder(tmp_path: Path) -> Path | None:
    """A folder on a read-only file system (a tmpfs mounted read-only), or None where this
    process may not mount one."""
    folder = tmp_path / "ro"
    folder.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(folder)],
                          capture_output=True)  # fmt: skip
    return folder if done.returncode == 0 else None


def _bad_outputs(tmp_path: Path) -> dict[str, Path]:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    bad = {"below a file": blocker / "sub", "below a file, deeper": blocker / "a" / "b"}
    if Path("/proc/self").exists():  # a file system that holds no folders, even for root
        bad["in /proc"] = Path("/proc/fivebar-smc-test/out")
    return bad


@pytest.mark.parametrize("command", sorted(WRITING))
def test_every_writing_command_refuses_a_folder_it_cannot_make_before_computing(
    command, capsys, tmp_path, monkeypatch
):
    argv, function = WRITING[command]

    def computed(args):
        raise AssertionError(f"{command} computed before refusing its output")

    monkeypatch.setattr(function, computed)
    cache = tmp_path / "cache"
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(cache))
    bad = _bad_outputs(tmp_path)
    read_only = _read_only_folder(tmp_path)
    if read_only is not None:
        bad["on a read-only file system"] = read_only / "out"
    try:
        for what, out in bad.items():
            code, _, err = run(capsys, *argv, "--out", str(out))
            assert code == 2, (what, err)
            assert len(err.strip().splitlines()) == 1 and "output" in err, (what, err)
        assert not cache.exists() or not any(cache.iterdir())
        assert (tmp_path / "file").read_text() == "x"
    finally:
        if read_only is not None:
            subprocess.run(["umount", str(read_only)], check=True)


@pytest.mark.parametrize(
    "command, inside", [("report", "figures"), ("derive --mechanism", "mechanisms")]
)
def test_a_file_where_a_command_writes_a_folder_is_refused_first(
    command, inside, capsys, tmp_path, monkeypatch
):
    argv, function = WRITING[command]
    monkeypatch.setattr(function, lambda args: pytest.fail("computed first"))
    (tmp_path / inside).write_text("a file of the user's")
    code, _, err = run(capsys, *argv, "--out", str(tmp_path))
    assert code == 2 and f"{inside}" in err and "not a folder" in err, err
    assert (tmp_path / inside).read_text() == "a file of the user's"


def test_the_trial_leaves_nothing_behind(tmp_path):
    from fivebar_smc.toolbox.storage.atomic import check_output_folder

    check_output_folder(tmp_path / "a" / "b" / "c")
    check_output_folder(tmp_path)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.skipif(os.geteuid() == 0, reason="root writes anywhere permission bits forbid")
def test_a_folder_without_write_permission_is_refused(tmp_path):
    from fivebar_smc.toolbox import InputError
    from fivebar_smc.toolbox.storage.atomic import check_output_folder

    locked = tmp_path / "locked"
    locked.mkdir(mode=0o500)
    with pytest.raises(InputError, match="cannot write"):
        check_output_folder(locked / "out")


@pytest.mark.parametrize("command", sorted(COMMANDS))
def test_an_unwritable_output_is_refused_before_any_computation(
    command, capsys, tmp_path, monkeypatch
):
    # With an empty cache, any computation would write into it: refused first, it stays empty.
    cache = tmp_path / "cache"
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(cache))
    blocker = tmp_path / "file"
    blocker.write_text("x")
    code, _, err = run(capsys, *COMMANDS[command], "--out", str(blocker / "sub"))
    assert code == 2 and len(err.strip().splitlines()) == 1 and "output" in err, err
    assert not cache.exists() or not any(cache.iterdir())
    assert blocker.read_text() == "x"


def _snapshot(folder: Path) -> dict:
    return {p.relative_to(folder): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


def _second_refused(capsys, out: Path, first: list[str], second: list[str]) -> str:
    """Run ``first`` into ``out``, then ``second``: its one line of refusal (exit 2), after
    checking that it wrote nothing."""
    code, _, err = run(capsys, *first, "--out", str(out))
    assert code == 0, err
    before = _snapshot(out)
    code, _, err = run(capsys, *second, "--out", str(out))
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert _snapshot(out) == before  # nothing written
    return err


@pytest.mark.parametrize(
    "first, second",
    [("simulate", "sweep"), ("sweep", "simulate"), ("export --controller", "export")],
    ids=["sweep-over-simulate", "simulate-over-sweep", "export-over-controller-export"],
)
def test_a_command_never_replaces_another_commands_file(first, second, capsys, tmp_path):
    # A sweep's summary.json over a run's would leave the run's result.npz beside another
    # command's record of something else (and `simulate --from` would run the sweep's law).
    commands = {**COMMANDS, "export --controller": ["export", "--controller", "ctc"]}
    err = _second_refused(capsys, tmp_path / "out", commands[first], commands[second])
    assert "was written by " + first in err and f"give {second} another folder" in err, err
    code, _, err = run(capsys, *commands[second], "--out", str(tmp_path / "elsewhere"))
    assert code == 0, err


def test_publishing_refuses_another_commands_namesake_from_python(tmp_path):
    # The same rule holds below the command line: the C export of the dynamics, from
    # Python, into a controller's export folder.
    from fivebar_smc.toolbox import export_c, load_functions
    from fivebar_smc.toolbox.errors import InputError

    (tmp_path / "README.md").write_text(
        "# vfive_ctc: a deployable ctc controller\n\nGenerated by `fivebar-smc export "
        "--controller ctc` from scenario\n"
    )
    (tmp_path / "provenance.json").write_text("{}")
    with pytest.raises(InputError, match=r"its README\.md was written by export --controller"):
        export_c(load_functions(), tmp_path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["README.md", "provenance.json"]
    # A README of the user's own, which tells of no command, is not replaced either.
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "README.md").write_text("my own notes\n")
    with pytest.raises(
        InputError, match=r"its README\.md is not a file a fivebar-smc command wrote"
    ):
        export_c(load_functions(), mine)
    assert (mine / "README.md").read_text() == "my own notes\n"
    assert sorted(p.name for p in mine.iterdir()) == ["README.md"]


@pytest.mark.parametrize(
    "name, text, maker",
    [("summary.json", '{"simulated_s": 1, "integrator": "rk4", "provenance": ' + OURS + "}", "simulate"),
     ("summary.json", '{"samples": 8, "summary": {}, "provenance": ' + OURS + "}", "sweep"),
     # Keys like ours without this package's provenance: the user's own.
     ("summary.json", '{"samples": 50, "summary": "my own notes"}', None),
     ("summary.json", '{"simulated_s": 1, "integrator": "rk4", "provenance": {}}', None),
     ("summary.json", '{"mine": 1}', None), ("summary.json", "not json", None),
     ("summary.json", "[1, 2]", None), ("summary.json", b"\xff\xfe", None),
     ("README.md", "# fivebar_dynamics: C code of the five-bar's dynamics\n\nGenerated by "
      "`fivebar-smc export` with CasADi 3.8.2; do not edit, export again.\n", "export"),
     ("README.md", "# sta: a deployable sta controller\n\nGenerated by `fivebar-smc export "
      "--controller sta` from scenario\n", "export --controller"),
     ("README.md", "# myarm: C code of my own hand-written dynamics\n", None),
     ("README.md", "# Lab notes: a deployable controller for our arm\n", None),
     ("README.md", "# my project\n", None),
     ("tuning.json", '{"space": [], "best": {}, "baseline": {}, "provenance": ' + OURS + "}", "tune"),
     ("tuning.json", '{"space": [], "best": {}, "baseline": {}, "provenance": {}}', None),
     ("tuning.json", "{}", None), ("notes.txt", "x", None),
     # A name one command writes is its file only where the content says so too.
     ("result.npz", b"", None), ("result.csv", "precious\n", None),
     ("result.csv", '# {"n": 2, "integrator": "rk4", "provenance": ' + OURS + "}\nt,theta1\n", "simulate"),
     ("result.csv", '# {"n": 2, "integrator": "rk4"}\nt,theta1\n', None),
     # A run's metadata line grows with its description: read whole, however long.
     ("result.csv", '# {"integrator": "rk4", "text": "' + "x" * 200_000 + '", "provenance": '
      + OURS + "}\nt\n", "simulate"),
     ("samples.csv", "sample,m11," + ",".join(sorted(SWEEP_COLUMNS)) + "\n0,1,\n", "sweep"),
     ("samples.csv", "sample,diverged_at_s,my_measured_error\n", None),
     ("samples.csv", "sample,value\n", None), ("result.png", b"\x89PNG\r\n\x1a\n", None),
     ("closed_loop.c", "int main(void) { return 0; }\n", None),
     ("closed_loop.c", "/* Written by fivebar-smc export --controller: x */\n", "export --controller"),
     ("arm_dynamics.c", "/* Written by fivebar-smc export: x */\n", "export"),
     ("arm_dynamics.h", "/* This file was automatically generated by CasADi */\n", None),
     ("provenance.json", '{"fivebar_smc": "0.1.0", "controller": {}, "estimator": "x"}',
      "export --controller"), ("provenance.json", '{"mine": 1}', None)],
)  # fmt: skip
def test_a_file_tells_which_command_wrote_it(tmp_path, name, text, maker):
    from fivebar_smc.toolbox.storage.outputs import written_by

    path = tmp_path / name
    (path.write_bytes if isinstance(text, bytes) else path.write_text)(text)
    assert written_by(path) == maker


@pytest.mark.parametrize(
    "record, why",
    [("tuning.json", "a tuning's record"), ("summary.json", "a sweep's record")],
    ids=["tuning", "sweep"],
)
def test_from_refuses_a_record_that_is_not_one_run(record, why, capsys, tmp_path):
    # A tuning's provenance is its starting law: running it would not run the tuned gains.
    provenance = '{"fivebar_smc": "0.1.0", "controller": {"name": "smc"}}'
    text = ('{"space": [], "best": {}, "baseline": {}, "evaluations": 1, "provenance": '
            + provenance + "}" if record == "tuning.json"
            else '{"samples": 2, "summary": {}, "provenance": ' + provenance + "}")  # fmt: skip
    (tmp_path / record).write_text(text)
    code, _, err = run(capsys, "simulate", "--from", str(tmp_path / record))
    assert code == 2 and len(err.strip().splitlines()) == 1 and why in err, err
    code, _, err = run(capsys, "simulate", "--from", str(tmp_path))  # the folder holds no run
    maker = "tune" if record == "tuning.json" else "sweep"
    assert code == 2 and f"holds {maker}'s files, {why}" in err, err


def test_from_a_folder_takes_its_run_not_another_commands_record(capsys, tmp_path):
    # A folder an older version let a sweep write into: the sweep's summary.json beside the
    # run's result.npz. --from takes the run, as analyze does.
    out = tmp_path / "out"
    code, _, err = run(capsys, *COMMANDS["simulate"], "--out", str(out), "--json")
    assert code == 0, err
    (out / "summary.json").write_text(
        '{"samples": 2, "summary": {}, "provenance": {"controller": {"name": "ctc"}}}'
    )
    code, again, err = run(capsys, "simulate", "--from", str(out), "--json")
    assert code == 0, err
    import json

    assert json.loads(again)["controller"] == "smc"


@pytest.mark.parametrize(
    "first, second",
    [("export --controller", "simulate"), ("simulate", "export --controller"), ("sweep", "tune")],
    ids=["run-into-an-export", "export-into-a-run", "tuning-into-a-sweep"],
)
def test_a_command_never_mixes_its_files_with_another_commands(first, second, capsys, tmp_path):
    # The second trial's case: no name collides, but `simulate --from` of an export's folder
    # then ran the other command's run (the README says it re-runs the deployed loop).
    commands = {**COMMANDS, "export --controller": ["export", "--controller", "ctc"],
                "tune": ["tune", "--controller", "smc", "--budget", "11", "--population", "5",
                         "--duration", "0.3", "--transient", "0.1", "--quiet"]}  # fmt: skip
    err = _second_refused(capsys, tmp_path / "out", commands[first], commands[second])
    assert f"holds {first}'s files" in err and f"give {second} another folder" in err, err


@pytest.mark.parametrize(
    "command, name, text",
    [("export", "README.md", "# My project\n"), ("simulate", "summary.json", '{"my": "config"}')],
)  # fmt: skip
def test_a_users_own_file_of_a_commands_name_is_never_replaced(
    command, name, text, capsys, tmp_path
):
    out = tmp_path / "out"
    out.mkdir()
    (out / name).write_text(text)
    code, _, err = run(capsys, *COMMANDS[command], "--out", str(out))
    assert code == 2 and f"its {name} is not a file a fivebar-smc command wrote" in err, err
    assert (out / name).read_text() == text and sorted(p.name for p in out.iterdir()) == [name]


def test_a_png_tells_its_command_by_its_software_text(tmp_path):
    from matplotlib.figure import Figure

    from fivebar_smc.toolbox.storage.outputs import png_software, written_by

    for name, command, metadata in (("psd.png", "report", png_software("report")),
                                    ("result.png", "simulate", png_software("simulate")),
                                    ("histograms.png", "sweep", png_software("sweep")),
                                    ("result.png", None, None),  # Matplotlib's own text
                                    ("histograms.png", None, png_software("simulate"))):  # fmt: skip
        fig = Figure(figsize=(1, 1))
        fig.subplots().plot([0, 1])
        fig.savefig(tmp_path / name, metadata=metadata)
        assert written_by(tmp_path / name) == command, (name, metadata)


@pytest.mark.parametrize(
    "argv, name",
    [(["simulate", "--controller", "ctc", "--scenario", "nominal", "--duration", "0.2"], "result.csv"),
     (["simulate", "--controller", "ctc", "--scenario", "nominal", "--duration", "0.2"], "result.png"),
     (["sweep", "--controller", "ctc", "--samples", "3", "--quiet"], "samples.csv"),
     (["sweep", "--controller", "ctc", "--samples", "3", "--quiet"], "histograms.png"),
     (["tune", "--controller", "ctc", "--budget", "21", "--quiet"], "tuning.json"),
     (["export"], "fivebar_dynamics.c"),
     (["export", "--controller", "ctc"], "closed_loop.c")],
)  # fmt: skip
def test_no_command_replaces_a_file_of_the_user_s_that_bears_one_of_its_names(
    argv, name, tmp_path, capsys
):
    from fivebar_smc.toolbox.app.cli import main

    out = tmp_path / "out"
    out.mkdir()
    (out / name).write_text("precious")
    assert main([*argv, "--out", str(out)]) == 2
    assert f"{name} is not a file a fivebar-smc command wrote" in capsys.readouterr().err
    assert (out / name).read_text() == "precious"
    assert sorted(p.name for p in out.iterdir()) == [name]


def test_a_command_replaces_its_own_files_in_its_folder(tmp_path):
    from fivebar_smc.toolbox.app.cli import main

    argv = ["export", "--controller", "ctc", "--out", str(tmp_path / "c")]
    assert main(argv) == 0
    first = sorted(p.name for p in (tmp_path / "c").iterdir())
    assert main(argv) == 0  # every file it wrote tells it wrote it: each is replaced
    assert sorted(p.name for p in (tmp_path / "c").iterdir()) == first


def test_a_report_never_replaces_a_file_of_the_user_s(tmp_path):
    from fivebar_smc.toolbox.storage.provenance import stamp, write_report

    mine = tmp_path / "derivation.md"
    for text in ("my notes\n", b"\xff\xfe"):
        (mine.write_bytes if isinstance(text, bytes) else mine.write_text)(text)
        with pytest.raises(InputError, match=r"is not a report fivebar-smc wrote"):
            write_report(mine, f"# a report\n\n{stamp(0.1)}\n")
    mine.write_text(f"# a report\n\n{stamp(0.1)}\nold\n")  # a report it wrote: replaced
    assert write_report(mine, f"# a report\n\n{stamp(0.2)}\nnew\n")
    assert mine.read_text().endswith("new\n")


@pytest.mark.parametrize(
    "argv, name",
    [(["report"], "derivation.md"), (["report"], "reproduction.md"), (["report"], "figures/psd.png"),
     (["derive"], "derivation.md"),
     (["derive", "--mechanism", "two-link-arm"], "mechanisms/two-link-arm.md")],
)  # fmt: skip
def test_a_report_of_the_user_s_own_is_never_replaced(argv, name, tmp_path, capsys):
    from fivebar_smc.toolbox.app.cli import main

    mine = tmp_path / name
    mine.parent.mkdir(parents=True, exist_ok=True)
    mine.write_text("my own notes\n")
    assert main([*argv, "--out", str(tmp_path)]) == 2
    told = "is not a file a fivebar-smc command wrote" if name.endswith(".png") else (
        "is not a report fivebar-smc wrote")  # fmt: skip
    assert told in capsys.readouterr().err
    assert mine.read_text() == "my own notes\n"


@pytest.mark.parametrize(
    "argv, folder",
    [(["export"], "build_fivebar_dynamics.c"),
     (["export", "--controller", "ctc"], "owc_fivebar_plant.c")],
)  # fmt: skip
def test_an_export_folder_may_bear_a_generated_file_s_name(argv, folder, tmp_path, capsys):
    # CasADi's code generator refuses a path that holds one of its file names: it writes in a
    # folder of its own first.
    from fivebar_smc.toolbox.app.cli import main

    out = tmp_path / folder
    assert main([*argv, "--out", str(out)]) == 0, capsys.readouterr().err
    assert all(written_by(f) is not None for f in out.iterdir())


def test_the_columns_a_sweep_s_csv_is_told_by_are_the_sweep_s_own():
    from fivebar_smc.toolbox.studies.sweep import METRICS

    assert SWEEP_COLUMNS <= {"diverged_at_s", *METRICS}


def test_derive_of_a_named_mechanism_leaves_a_derivation_md_it_does_not_write(tmp_path):
    from fivebar_smc.toolbox.app.cli import main

    (tmp_path / "derivation.md").write_text("my own notes\n")
    assert main(["derive", "--mechanism", "two-link-arm", "--out", str(tmp_path)]) == 0
    assert (tmp_path / "derivation.md").read_text() == "my own notes\n"
    assert (tmp_path / "mechanisms" / "two-link-arm.md").is_file()


@pytest.mark.parametrize(
    "first, second",
    [(["export", "--mechanism", "two-link-arm"], ["export"]),
     (["export", "--controller", "ctc"], ["export", "--controller", "smc"])],
)  # fmt: skip
def test_a_folder_holds_one_export(first, second, tmp_path, capsys):
    # Two exports in one folder left both's C files under one README, of the second alone.
    from fivebar_smc.toolbox.app.cli import main

    out = tmp_path / "c"
    assert main([*first, "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    capsys.readouterr()
    assert main([*second, "--out", str(out)]) == 2
    assert "would mix its files with them; give it another folder (a folder holds one export)" in (
        capsys.readouterr().err
    )
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert main([*first, "--out", str(out)]) == 0  # the same export again replaces its own


def test_a_readme_whose_first_bytes_cut_a_character_still_tells_its_export(tmp_path):
    # The heading is read from the first 4096 bytes: a user's path in Cyrillic, repeated in the
    # README's text, may put a two-byte character across that cut.
    head = ("# arm3: C code of the arm3's dynamics\n\nGenerated by `fivebar-smc export` "
            "with CasADi 3.8.2; do not edit, export again.\n\n")  # fmt: skip
    text = head + "x" * (4095 - len(head.encode())) + "ж" + " the rest\n"
    assert text.encode()[4095:4097] == "ж".encode()  # the cut falls inside it
    (tmp_path / "README.md").write_text(text)
    assert written_by(tmp_path / "README.md") == "export"
