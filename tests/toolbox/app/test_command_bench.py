"""``bench cli``'s measure: a whole process's wall time, its own peak memory and exit code."""

import sys
from pathlib import Path

from fivebar_smc.toolbox.app.command_bench import timed_process


def test_a_process_is_timed_with_its_own_peak_memory_and_exit_code(tmp_path):
    # A child that holds 200 MiB: its peak says so; one that holds nothing is far below.
    big = [
        sys.executable,
        "-c",
        "import sys; b = bytearray(200 * 2**20); b[::4096] = b'x' * len(b[::4096]); sys.exit(3)",
    ]
    small = [sys.executable, "-c", "pass"]
    wall, peak, code = timed_process(big, cwd=tmp_path, env={})
    assert code == 3 and wall > 0
    assert 200 * 2**20 <= peak < 400 * 2**20
    _, peak_small, code_small = timed_process(small, cwd=tmp_path, env={})
    assert code_small == 0 and peak_small < 100 * 2**20


def test_the_process_runs_in_the_given_folder(tmp_path):
    argv = [
        sys.executable,
        "-c",
        "import pathlib, sys; sys.exit(0 if pathlib.Path('here').exists() else 5)",
    ]
    assert timed_process(argv, cwd=tmp_path, env={})[2] == 5
    (tmp_path / "here").write_text("")
    assert timed_process(argv, cwd=tmp_path, env={})[2] == 0


def test_the_commands_run_with_bytecode_cached_as_by_default(monkeypatch):
    from fivebar_smc.toolbox.app.command_bench import user_environment

    monkeypatch.setenv("PYTHONDONTWRITEBYTECODE", "1")
    monkeypatch.setenv("FIVEBAR_SMC_CACHE", "/somewhere")
    env = user_environment()
    assert "PYTHONDONTWRITEBYTECODE" not in env
    assert env["FIVEBAR_SMC_CACHE"] == "/somewhere"  # the rest of the environment is kept


def test_the_warm_report_reads_what_the_cold_one_left_in_the_benchs_own_cache(
    tmp_path, monkeypatch
):
    # Warm whatever the user's cache holds (after a change of the sources it recomputes), and
    # nothing written into the user's cache: the cold report fills a folder of the bench's own.
    from fivebar_smc.toolbox.app.command_bench import _slow_commands

    monkeypatch.setenv("FIVEBAR_SMC_CACHE", str(tmp_path / "users-cache"))
    commands = {
        name: (argv, env) for name, _, argv, env in _slow_commands(["fivebar-smc"], tmp_path)
    }
    names = list(commands)
    assert names.index("report_cold") < names.index("report_warm")
    cold, warm = commands["report_cold"], commands["report_warm"]
    assert cold[0] == warm[0] and cold[0][1] == "report"
    assert cold[1]["FIVEBAR_SMC_CACHE"] == warm[1]["FIVEBAR_SMC_CACHE"]
    assert Path(cold[1]["FIVEBAR_SMC_CACHE"]).parent == tmp_path
    assert not (tmp_path / "users-cache").exists()
