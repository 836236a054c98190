"""Each command loads only the libraries it uses (issue 26): MuJoCo, matplotlib, SciPy and
sympy cost up to a second each to import, importlib.metadata 20 ms. Every case runs the command in a new process
(warm: once before, in another) and lists the heavy modules it loaded."""

import importlib.util
import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from fivebar_smc.derivation.description_files import description_text

# importlib.metadata is not heavy, but at ~20 ms (it imports the email package) it is a
# twentieth of a warm run; versions are read from the dist-info folders' names instead.
HEAVY = ("mujoco", "matplotlib", "scipy", "sympy", "importlib.metadata")

PROBE = """
import contextlib, io, json, sys
from fivebar_smc.toolbox.app.cli import main
with contextlib.redirect_stdout(io.StringIO()), contextlib.redirect_stderr(io.StringIO()):
    try:
        code = main(json.loads(sys.argv[1]))
    except SystemExit as exc:
        code = exc.code
print(json.dumps({"code": code, "loaded": sorted(m for m in HEAVY if m in sys.modules)}))
""".replace("HEAVY", repr(HEAVY))


def _probe(script: str, *args: str, **run) -> dict:
    """Run ``script`` with ``args`` in a new Python process; the JSON object of its last line
    (``run``: :func:`subprocess.run`'s ``cwd`` or ``env``)."""
    out = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True,
                         timeout=600, check=True, **run)  # fmt: skip
    return json.loads(out.stdout.strip().splitlines()[-1])


def _loaded(args: list[str], cwd) -> tuple[int, set[str]]:
    record = _probe(PROBE, json.dumps(args), cwd=cwd)
    return record["code"], set(record["loaded"])


RUN = ["simulate", "--controller", "ifotsmc", "--scenario", "paper", "--duration", "0.3"]
ARM = ["--mechanism", "two-link-arm"]
MINE = ["--mechanism", "my-arm.toml"]  # a user's description file (the test writes it)
MUJOCO = [pytest.mark.mujoco,
          pytest.mark.skipif(importlib.util.find_spec("mujoco") is None, reason="needs MuJoCo")]  # fmt: skip
MINE_RUN = ["simulate", *MINE, "--controller", "smc", "--duration", "0.3"]
METADATA = ("importlib.metadata",)
SWEEP = ["sweep", "--controller", "smc", "--samples", "4", "--quiet", "--json"]


@pytest.mark.slow
@pytest.mark.parametrize(
    "args, allowed",
    [
        (["--help"], set()),
        (["simulate", "--help"], set()),
        ([*RUN, "--json"], set()),  # warm: the run's plan is loaded, nothing is built
        ([*RUN, "--out", "run"], {"matplotlib"}),  # the figure
        ([*RUN, "--backend", "vm", "--json"], set()),
        # The five-bar's MuJoCo model is hand-written; a described one's layout is cached.
        # MuJoCo and SciPy import importlib.metadata themselves.
        pytest.param([*RUN, "--plant", "mujoco", "--json"], {"mujoco", *METADATA}, marks=MUJOCO),
        pytest.param(
            [*MINE_RUN, "--plant", "mujoco", "--json"], {"mujoco", *METADATA}, marks=MUJOCO
        ),
        (["simulate", *ARM, "--controller", "smc", "--duration", "0.3", "--json"], set()),
        (["simulate", *MINE, "--controller", "smc", "--duration", "0.3", "--json"], set()),
        (["analyze", "saved.csv", "--json"], set()),
        (["derive", "--help"], set()),
        (["derive", "--out", "reports", "--quiet"], set()),  # the five-bar's, from the cache
        (["derive", *MINE, "--out", "reports", "--quiet"], set()),  # a user's, from the cache
        # The histograms' matplotlib only with --out.
        (SWEEP, set()),
        (["sweep", "--scenario", "my-arm.scenario.toml", *SWEEP[1:]], set()),
        (
            ["tune", "--controller", "smc", "--budget", "41", "--duration", "1.5", "--json"],
            {"scipy", *METADATA},
        ),  # its search is SciPy's differential evolution
        (["dynamics", "--theta=0.3,-0.5", "--json"], set()),
        (["dynamics", *MINE, "--theta=0.3,-0.5", "--json"], set()),
        (["export", "--out", "c"], set()),
        (["export", *MINE, "--out", "c"], set()),
    ],
    ids=[
        "help",
        "simulate-help",
        "simulate-warm",
        "simulate-out",
        "simulate-vm",
        "simulate-mujoco",
        "simulate-my-arm-mujoco",
        "simulate-built-in-arm",
        "simulate-my-arm",
        "analyze",
        "derive-help",
        "derive",
        "derive-my-arm",
        "sweep-json",
        "sweep-my-arm",
        "tune",
        "dynamics",
        "dynamics-my-arm",
        "export",
        "export-my-arm",
    ],
)
def test_a_command_loads_only_the_libraries_it_uses(tmp_path, args, allowed):
    (tmp_path / "my-arm.toml").write_text(
        description_text("two-link-arm")[0].replace('"two-link-arm"', '"my-arm"')
    )
    (tmp_path / "my-arm.scenario.toml").write_text(
        'base = "nominal"\nmechanism = "my-arm.toml"\nduration_s = 0.3\n'
    )
    t = np.arange(0, 2, 1e-3)
    rows = [[f"{v:.6f}" for v in (ti, np.sin(ti), np.cos(ti), 0.1 * np.sign(np.sin(300 * ti)))]
            for ti in t]  # fmt: skip
    (tmp_path / "saved.csv").write_text("t,e_1,s_1,u_1\n" + "\n".join(",".join(r) for r in rows))
    # Warm: the run's plan, and what this command caches (a described mechanism's record and
    # functions, parsed with sympy on the first run); the same command writing elsewhere.
    elsewhere = [f"{a}-warm" if before == "--out" else a
                 for before, a in zip(["", *args[:-1]], args, strict=True)]  # fmt: skip
    for warm in ([*RUN, "--json"], elsewhere):
        code, _ = _loaded(warm, tmp_path)
        assert code == 0, warm
    code, loaded = _loaded(args, tmp_path)
    assert code == 0, args
    assert loaded <= allowed, f"{' '.join(args)} loaded {sorted(loaded - allowed)}"


LIST_PROBE = """
import contextlib, io, json, sys
from fivebar_smc.toolbox.app.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out):
    try:
        main(["--help"])
    except SystemExit:
        pass
print(json.dumps({"help": out.getvalue(), "loaded": sorted(sys.modules)}))
"""


def test_the_command_list_is_the_full_parsers_and_builds_none_of_the_options(monkeypatch):
    # `fivebar-smc --help` lists the commands from their one-line texts alone: the same text
    # the full parser prints, without numpy, CasADi or the package metadata behind it.
    from fivebar_smc.toolbox.app.cli import build_parser

    monkeypatch.setenv("COLUMNS", "80")  # one width for both (argparse reads the terminal's)
    record = _probe(LIST_PROBE)
    assert record["help"] == build_parser().format_help()
    heavy = {"numpy", "casadi", "importlib.metadata", *HEAVY}
    assert not heavy & set(record["loaded"]), sorted(heavy & set(record["loaded"]))


BLAS_PROBE = """
import json, os, sys
sys.argv = ["fivebar-smc", "--help"]
from fivebar_smc.toolbox.app.cli import main
try:
    main()
except SystemExit:
    pass
print(json.dumps({"threads": os.environ.get("OPENBLAS_NUM_THREADS"), "numpy": "numpy" in sys.modules}))
"""


@pytest.mark.parametrize("given, expected", [(None, "1"), ("2", "2")])
def test_the_program_runs_blas_on_one_thread_unless_the_user_chose(monkeypatch, given, expected):
    # NumPy's OpenBLAS threads would only spin beside the commands' own compiled code; a
    # value the user set is theirs.
    env = {k: v for k, v in os.environ.items() if k != "OPENBLAS_NUM_THREADS"}
    if given is not None:
        env["OPENBLAS_NUM_THREADS"] = given
    record = _probe(BLAS_PROBE, env=env)
    assert record == {"threads": expected, "numpy": False}


PROGRAM_PROBE = """
import contextlib, io, json, sys
sys.argv = ["fivebar-smc", *json.loads(sys.argv[1])]
from fivebar_smc.toolbox.app.cli import main
out = io.StringIO()
with contextlib.redirect_stdout(out), contextlib.redirect_stderr(io.StringIO()):
    try:
        code = main() if sys.argv[1:2] != ["--in-process"] else main(sys.argv[2:])
    except SystemExit as exc:
        code = exc.code
print(json.dumps({"code": code, "out": out.getvalue(), "casadi_ran": "casadi.casadi" in sys.modules}))
"""


def _as_program(args: list[str], in_process: bool = False, cache=None, cwd=None) -> dict:
    argv = ["--in-process", *args] if in_process else args
    env = {**os.environ, **({} if cache is None else {"FIVEBAR_SMC_CACHE": str(cache)})}
    return _probe(PROGRAM_PROBE, json.dumps(argv), env=env, cwd=cwd)


#: The text output's timing phrase (a run's wall time and the command's own).
_TIMING_TEXT = re.compile(
    r"in [0-9.]+ s wall \(the loop; [0-9.]+ s the command's work, its imports aside\)"
)


def _without_timing(out: str) -> dict | str:
    """The output without its timings: a JSON record's timing keys, or the text's phrase."""
    if not out.lstrip().startswith("{"):
        timed = _TIMING_TEXT.subn("in (timing) s", out)
        assert timed[1] == 1, out  # the phrase this leaves out is there, once
        return timed[0]
    record = json.loads(out)
    for timing in ("wall_s", "sims_per_s"):
        record.pop(timing, None)
    return record


@pytest.mark.parametrize(
    "args, casadi_runs, cold",
    [([*RUN, "--json"], False, False), (RUN, False, False), ([*MINE_RUN, "--json"], False, False),
     (["dynamics", "--theta=0.3,-0.5", "--json"], True, False), (SWEEP, True, True)],
    ids=["simulate-warm", "simulate-warm-text", "simulate-warm-described", "dynamics",
         "sweep-builds-its-lanes"],
)  # fmt: skip
def test_the_program_runs_casadi_only_where_a_command_uses_it(tmp_path, args, casadi_runs, cold):
    # As a program, CasADi's import is deferred to its first use: a warm run loads its plan
    # and never uses it (as text too: the paper's five-bar is told by its description's
    # source, not by its record, whose functions are CasADi's); a command that evaluates the
    # dynamics does, and one that builds its loop and SIMD lanes on an empty cache (their op
    # table is read off dir(casadi) at import); each prints what it prints when CasADi was
    # imported first (main(argv), as a script calling it does). A described mechanism's
    # record is read for its names and sizes; its CasADi functions wait for their first use.
    (tmp_path / "my-arm.toml").write_text(
        description_text("two-link-arm")[0].replace('"two-link-arm"', '"my-arm"')
    )
    if not cold:
        _as_program(args, cwd=tmp_path)  # warm: the run's plan is on disk
    program = _as_program(args, cache=tmp_path / "cache" if cold else None, cwd=tmp_path)
    in_process = _as_program(args, in_process=True, cwd=tmp_path)
    assert program["code"] == in_process["code"] == 0
    assert program["casadi_ran"] is casadi_runs
    assert in_process["casadi_ran"] is True
    assert _without_timing(program["out"]) == _without_timing(in_process["out"])
