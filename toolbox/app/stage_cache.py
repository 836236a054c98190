"""The report's stages, cached by their inputs: a warm report recomputes only what changed.

A stage's key hashes what it is made from: its own inputs (the law, the scenario, the
horizon, the plant), the code its numbers come from (:data:`SIMULATION_SOURCES`) and the
libraries' versions. The cached studies (tunings, the other mechanisms, the long horizons)
and the runs on MuJoCo's plant are kept this way; a run on the model plant loads its plan
(:mod:`fivebar_smc.toolbox.sim.run_plan`) and takes milliseconds.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from ..codegen.lanes import batch_arithmetic
from ..sim.result import SimulationResult
from ..storage.cache import cached_build, hash_key
from ..storage.provenance import computing_sources, software

#: The code a cached stage's numbers come from (the generated code and its drivers, the
#: dynamics, the laws, the loops, the studies, the measures, the report's table row): part of
#: every such key, so a change to any of it recomputes what it made (tested to cover them).
SIMULATION_SOURCES = (*computing_sources(), Path(__file__).with_name("report_tables.py"))


def stage_key(parts: dict[str, object], *, batches: bool = False) -> str:
    """The key of a stage made from ``parts`` (JSON-ready), the sources and the libraries'
    versions (not the git commit: a commit that changes none of the sources keeps it).

    With ``batches``, a stage whose runs are batches keys the arithmetic they take here too
    (:func:`~fivebar_smc.toolbox.codegen.lanes.batch_arithmetic`): the SIMD lanes round a
    few ulp apart from the scalar path, which a search amplifies into other gains, so a
    cache made on the lanes is not served to a run without them.
    """
    versions = {k: v for k, v in software().items() if k != "git_commit"}
    arithmetic = {"arithmetic": batch_arithmetic()} if batches else {}
    return hash_key({**parts, **arithmetic, "software": versions}, SIMULATION_SOURCES)


def cached_result(
    name: str, parts: dict[str, object], run: Callable[[], SimulationResult]
) -> tuple[SimulationResult, bool]:
    """The result of ``run()``, from the cache entry ``name`` of ``parts`` if made before.

    Parameters
    ----------
    name : str
        What the entries hold, e.g. ``"mujoco-run"``.
    parts : dict
        The run's own inputs, JSON-ready.
    run : callable
        Makes the result where the cache does not hold it.

    Returns
    -------
    result : SimulationResult
        As :meth:`~fivebar_smc.toolbox.sim.result.SimulationResult.from_npz` reads it back
        (every array to the bit, its provenance as recorded).
    computed : bool
        Whether this call ran it.
    """

    def build(folder: Path) -> None:
        run().to_npz(folder / "result.npz")

    entry, built = cached_build(name, stage_key({"stage": name, **parts}), build)
    return SimulationResult.from_npz(entry / "result.npz"), built
