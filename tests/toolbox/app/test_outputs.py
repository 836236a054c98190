"""Every writing command keeps what it did not write, and checks its output before computing."""

from __future__ import annotations

import pytest
from cli_runs import run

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


@pytest.mark.parametrize("command", sorted(COMMANDS))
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
