"""What a user waits for, timed as whole processes (``fivebar-smc bench cli``).

Each command runs in a new process, as a user types it: the interpreter's start, the
imports, the work and the exit are all in the figure. "Warm" means the cache already holds
what the command builds (one untimed run first); "cold" runs on a fresh cache folder. Each
figure is the median of ``repeats`` runs, with the least and the most, and the peak
resident memory of the process (its own ``ru_maxrss``). The report and the test suite take
minutes: they are timed with ``every=True`` (``bench cli --all``) only.
"""

from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import textwrap
from pathlib import Path

from .progress import ProgressFn, no_progress

#: The targets of issue 26 on an idle 2-core host (s, and GiB for the quick tests' peak).
CLI_TARGETS = {
    "simulate": 0.35, "simulate_described": 0.6, "help": 0.15, "report_warm": 15.0,
    "report_cold": 75.0, "tests_quick": 150.0, "tests_quick_peak_gib": 1.5, "tests_full": 480.0,
}  # fmt: skip
#: A described mechanism with a task-space path (its inverse kinematics sampled every step).
DESCRIBED_SCENARIO = """\
base = "nominal"
mechanism = "two-link-arm"
[trajectory]
kind = "figure-eight"
centre_m = [0.35, -0.2]
size_m = [0.08, 0.05]
period_s = 4.0
"""
#: The repository's root, where the test suite lives in a source checkout.
_ROOT = Path(__file__).resolve().parents[2]


def timed_process(
    argv: list[str], *, cwd: Path, env: dict[str, str], tree: bool = False
) -> tuple[float, int, int]:
    """Run ``argv`` in ``cwd`` to its end: ``(wall s, peak resident bytes, exit code)``.

    The wall time is from the start of the process to its exit. The memory is the process's
    own peak (``os.wait4``); with ``tree``, the larger of that and the peak of the process
    and all its descendants together (their proportional set sizes summed, sampled every
    0.2 s from ``/proc``, so pages they share count once): a test run's workers. A small
    launcher interpreter starts it and measures both: a process forked from this one (the
    bench, with the toolbox loaded) would count this process's pages in its peak.
    """
    out = subprocess.run([sys.executable, "-c", _LAUNCHER, str(cwd), str(int(tree)), *argv],
                         env=env, capture_output=True, text=True, check=True)  # fmt: skip
    wall, peak, code = json.loads(out.stdout)
    return float(wall), int(peak), int(code)


#: Forks, runs ``argv[3:]`` in the folder ``argv[1]`` with its output discarded (sampling the
#: process tree's memory where ``argv[2]`` is 1), and prints ``[wall s, peak resident bytes,
#: exit code]`` of that process.
_LAUNCHER = """\
import json, os, sys, time
def tree_pss(root):
    children = {}
    for name in os.listdir("/proc"):
        if name.isdigit():
            try:
                with open(f"/proc/{name}/stat") as f:
                    ppid = int(f.read().rsplit(")", 1)[1].split()[1])
                children.setdefault(ppid, []).append(int(name))
            except (OSError, ValueError, IndexError):
                pass
    total, todo = 0, [root]
    while todo:
        pid = todo.pop()
        todo += children.get(pid, [])
        try:
            with open(f"/proc/{pid}/smaps_rollup") as f:
                total += sum(int(line.split()[1]) for line in f if line.startswith("Pss:"))
        except (OSError, ValueError):
            pass
    return total * 1024
start = time.perf_counter()
pid = os.fork()
if pid == 0:
    os.chdir(sys.argv[1])
    null = os.open(os.devnull, os.O_WRONLY)
    os.dup2(null, 1)
    os.dup2(null, 2)
    os.execvp(sys.argv[3], sys.argv[3:])
sampled = 0
if sys.argv[2] == "1" and os.path.isdir("/proc"):
    while os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is None:
        sampled = max(sampled, tree_pss(pid))
        time.sleep(0.2)
_, status, usage = os.wait4(pid, 0)
print(json.dumps([time.perf_counter() - start, max(usage.ru_maxrss * 1024, sampled),
                  os.waitstatus_to_exitcode(status)]))
"""


def user_environment() -> dict[str, str]:
    """This process's environment as a user's Python runs with it: modules' bytecode cached
    (``PYTHONDONTWRITEBYTECODE`` removed). With it set, every process would compile every
    module from source again, a cost no user of a default Python pays after the first run."""
    return {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def _command() -> list[str]:
    """How a user starts the command line: the installed script beside this interpreter."""
    script = Path(sys.executable).with_name("fivebar-smc")
    return [str(script)] if script.exists() else [sys.executable, "-m", "fivebar_smc.toolbox"]


def _row(name: str, what: str, runs: list[tuple[float, int, int]], target: float) -> dict:
    walls = [r[0] for r in runs]
    failed = [r[2] for r in runs if r[2] != 0]
    med = statistics.median(walls)
    return {"name": name, "command": what, "median_s": med, "min_s": min(walls),
            "max_s": max(walls), "peak_mib": max(r[1] for r in runs) / 2**20, "runs": len(runs),
            "target_s": target, "ratio": med / target, "exit_codes": sorted(set(failed))}  # fmt: skip


def bench_cli(
    repeats: int = 7, *, every: bool = False, progress: ProgressFn = no_progress
) -> dict[str, object]:
    """Time the commands a user waits for, against :data:`CLI_TARGETS`.

    Parameters
    ----------
    repeats : int
        Runs of each quick command (median, min, max).
    every : bool
        Also the report (warm and cold, once each) and the two test commands of the README
        (once each, in a source checkout only).
    progress : callable
        ``(k, n, what)``, as each command starts.

    Returns
    -------
    dict
        ``rows`` (one per command: median/min/max s, peak MiB, target, ratio, any failed
        exit codes), ``targets``, ``repeats`` and ``lines`` to print.
    """
    cli = _command()
    with tempfile.TemporaryDirectory(prefix="fivebar-smc-bench-cli-") as tmp:
        work = Path(tmp)
        (work / "arm.toml").write_text(DESCRIBED_SCENARIO)
        env = user_environment()
        quick = [
            ("simulate", "simulate --controller ifotsmc --scenario paper --json",
             [*cli, "simulate", "--controller", "ifotsmc", "--scenario", "paper", "--json"]),
            ("simulate_described", "simulate on a 2R arm, figure-eight in task space, --json",
             [*cli, "simulate", "--controller", "ifotsmc", "--scenario", "arm.toml", "--json"]),
            ("help", "--help", [*cli, "--help"]),
        ]  # fmt: skip
        slow = _slow_commands(cli, work) if every else []
        rows = []
        total = len(quick) + len(slow)
        for k, (name, what, argv) in enumerate(quick, 1):
            progress(k, total, what)
            timed_process(argv, cwd=work, env=env)  # warm: the cache holds what it builds
            runs = [timed_process(argv, cwd=work, env=env) for _ in range(repeats)]
            rows.append(_row(name, what, runs, CLI_TARGETS[name]))
        for k, (name, what, argv, run_env) in enumerate(slow, len(quick) + 1):
            progress(k, total, what)
            run = timed_process(argv, cwd=work, env=run_env or env, tree=name.startswith("tests"))
            rows.append(_row(name, what, [run], CLI_TARGETS[name]))
    return {"rows": rows, "targets": CLI_TARGETS, "repeats": repeats,
            "lines": _lines(rows, repeats, every)}  # fmt: skip


def _slow_commands(cli: list[str], work: Path) -> list[tuple]:
    """The report cold, on a cache folder of this bench's own, then warm on that folder as the
    cold run left it (both into a folder of the bench's own), and the README's two test
    commands where the suite is there.

    The warm run reads what the cold one computed, so it is warm whatever state the user's
    own cache is in (after a change of the sources, that cache recomputes most stages: 91 s
    on 2026-12-24), and the bench writes nothing into it."""
    cache = {**user_environment(), "FIVEBAR_SMC_CACHE": str(work / "report-cache")}
    out = ["--out", str(work / "reports"), "--quiet"]
    commands = [
        ("report_cold", "report (fresh cache)", [*cli, "report", *out], cache),
        ("report_warm", "report (warm cache)", [*cli, "report", *out], cache),
    ]
    if (_ROOT / "tests").is_dir() and shutil.which(sys.executable):
        pytest = [
            sys.executable,
            "-m",
            "pytest",
            "-q",
            "-p",
            "no:cacheprovider",
            str(_ROOT / "tests"),
        ]
        commands += [
            (
                "tests_quick",
                "python -m pytest -q -m 'not slow' -n 2",
                [*pytest, "-m", "not slow", "-n", "2"],
                None,
            ),
            ("tests_full", "python -m pytest -q -n 2", [*pytest, "-n", "2"], None),
        ]
    return commands


def _lines(rows: list[dict], repeats: int, every: bool) -> list[str]:
    lines = [f"commands as whole processes (median of {repeats}, min-max; peak resident memory; "
             "bytecode cached, as Python does by default):"]  # fmt: skip
    for r in rows:
        spread = f"{r['min_s']:.3f}-{r['max_s']:.3f}" if r["runs"] > 1 else "once"
        failed = f"  EXIT {r['exit_codes']}" if r["exit_codes"] else ""
        lines.append(f"  {r['command']:58s} {r['median_s']:8.3f} s ({spread})  "
                     f"{r['peak_mib']:6.0f} MiB   target <= {r['target_s']:g} s  "
                     f"ratio {r['ratio']:.2f}{failed}")  # fmt: skip
        if r["name"] == "tests_quick":
            gib = r["peak_mib"] / 1024
            lines.append(f"  {'  its peak memory':58s} {gib:8.2f} GiB   target <= "
                         f"{CLI_TARGETS['tests_quick_peak_gib']:g} GiB")  # fmt: skip
    if not every:
        lines.append(textwrap.fill("not timed: the report (warm, cold) and the test commands; "
                                   "`bench cli --all` times them (minutes)", 100))  # fmt: skip
    return lines
