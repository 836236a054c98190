"""Benchmarks that print figures against their targets (never timed unit tests).

``fivebar-smc bench derivation`` measures:

* ``derive`` from a cold cache and warm, each as a fresh process (``python -m
  toolbox derive``), so import time counts as a user would feel it;
* one evaluation of M_a and C_a through the CasADi functions: single calls from
  Python with ``casadi.DM`` arguments (``mass_coriolis``, and ``M_a`` then
  ``C_a``), and the per-evaluation cost inside a ``map`` over many states (what
  a rollout pays).
"""

from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time
import timeit

import casadi as ca
import numpy as np

TARGETS = {"derive_cold_s": 60.0, "derive_warm_s": 2.0, "eval_M_C_us": 20.0, "simulate_10s_s": 1.0}


def _derive_process(cache: str, out: str) -> float:
    env = dict(os.environ, FIVEBAR_SMC_CACHE=cache)
    start = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "toolbox", "derive", "--out", out, "--json"],
        env=env,
        check=True,
        capture_output=True,
    )
    return time.perf_counter() - start


def _per_call_us(fn, args: tuple, number: int, repeats: int) -> float:
    runs = timeit.repeat(lambda: fn(*args), number=number, repeat=repeats)
    return statistics.median(runs) / number * 1e6


def bench_derivation(repeats: int = 5) -> dict[str, object]:
    """Measure the derivation and evaluation figures; see the module docstring.

    Returns
    -------
    dict
        Figures (seconds, microseconds), their targets and ratios, and ``lines``
        (a human-readable summary).
    """
    from toolbox.five_bar_model import load_functions
    from toolbox.parameters import FiveBarParameters

    repeats = max(1, int(repeats))
    with tempfile.TemporaryDirectory() as tmp:
        cache, out = os.path.join(tmp, "cache"), os.path.join(tmp, "reports")
        cold = _derive_process(cache, out)
        warm = statistics.median(_derive_process(cache, out) for _ in range(repeats))

    F = load_functions()
    p = ca.DM(FiveBarParameters().vector())
    theta = F["ik"](ca.DM([0.066, 0.17]), p)
    dtheta = ca.DM([1.0, -0.5])
    number = 2000
    m_us = _per_call_us(F["M_a"], (theta, p), number, repeats)
    c_us = _per_call_us(F["C_a"], (theta, dtheta, p), number, repeats)
    both_us = _per_call_us(F["mass_coriolis"], (theta, dtheta, p), number, repeats)
    each_us = _per_call_us(
        lambda t, d, q: (F["M_a"](t, q), F["C_a"](t, d, q)), (theta, dtheta, p), number, repeats
    )
    n = 10000
    mapped = F["mass_coriolis"].map(n)
    rng = np.random.default_rng(0)
    thetas = np.array(theta) + rng.uniform(-0.05, 0.05, (2, n))
    dthetas = rng.uniform(-2, 2, (2, n))
    map_us = _per_call_us(mapped, (thetas, dthetas, p), 3, repeats) / n

    figures: dict[str, object] = {
        "derive_cold_s": cold,
        "derive_warm_s": warm,
        "eval_M_us": m_us,
        "eval_C_us": c_us,
        "eval_M_C_us": both_us,
        "eval_M_then_C_us": each_us,
        "eval_M_C_in_map_us": map_us,
        "targets": TARGETS,
        "ratios_to_target": {
            "derive_cold": cold / TARGETS["derive_cold_s"],
            "derive_warm": warm / TARGETS["derive_warm_s"],
            "eval_M_C": both_us / TARGETS["eval_M_C_us"],
        },
        "repeats": repeats,
    }
    figures["lines"] = [
        f"derive, cold cache (fresh process): {cold:8.2f} s   target <= {TARGETS['derive_cold_s']:g} s   ratio {cold / TARGETS['derive_cold_s']:.3f}",
        f"derive, warm cache (fresh process): {warm:8.2f} s   target <= {TARGETS['derive_warm_s']:g} s    ratio {warm / TARGETS['derive_warm_s']:.3f}",
        f"M_a, one call from Python (DM args): {m_us:7.2f} us",
        f"C_a, one call from Python (DM args): {c_us:7.2f} us",
        f"M_a + C_a, one mass_coriolis call:  {both_us:7.2f} us   target <= {TARGETS['eval_M_C_us']:g} us  ratio {both_us / TARGETS['eval_M_C_us']:.3f}",
        f"M_a + C_a, one M_a and one C_a call: {each_us:6.2f} us",
        f"M_a + C_a, per state in a map of {n}: {map_us:6.3f} us",
        f"(median of {repeats} repeats; warm derive median of {repeats} processes)",
    ]
    return figures


def bench_simulation(repeats: int = 5) -> dict[str, object]:
    """Time one 10 s, 1 ms default (``paper``) simulation of every controller, in-process.

    The first call of each controller includes building its CasADi functions;
    the figure against the target is the median of ``repeats`` calls after it.
    """
    import warnings

    from toolbox.errors import TheoryWarning
    from toolbox.experiment import run_experiment
    from toolbox.five_bar_model import load_functions

    functions = load_functions()
    repeats = max(1, int(repeats))
    runs = [("ifotsmc", "full-order"), ("ifotsmc", "printed"), ("smc", None), ("tsmc", None),
            ("ifotsmc-model", "full-order")]  # fmt: skip
    rows, lines = [], []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TheoryWarning)
        for name, surface in runs:
            start = time.perf_counter()
            run_experiment(
                name, "paper", surface=surface, functions=functions, on_divergence="return"
            )
            first = time.perf_counter() - start
            times = []
            for _ in range(repeats):
                start = time.perf_counter()
                r = run_experiment(
                    name, "paper", surface=surface, functions=functions, on_divergence="return"
                )
                times.append(time.perf_counter() - start)
            med = statistics.median(times)
            label = name + (f" ({surface})" if surface else "")
            rows.append({"controller": label, "first_s": first, "median_s": med, "rollout_s": r.wall_s,
                         "ratio_to_target": med / TARGETS["simulate_10s_s"]})  # fmt: skip
            lines.append(
                f"{label:26s} first (with build) {first:6.3f} s   then median {med:6.3f} s "
                f"(rollout {r.wall_s:.3f} s)   target <= {TARGETS['simulate_10s_s']:g} s  ratio {med:.3f}"
            )
    lines.append(
        f"(10 s of the paper scenario at 1 ms, RK4, CasADi virtual machine; median of {repeats})"
    )
    return {"simulate_10s": rows, "targets": TARGETS, "repeats": repeats, "lines": lines}
