"""The report's stages, cached by their inputs: a warm report recomputes only what changed.

A stage's key hashes what it is made from: its own inputs (the law, the scenario, the
horizon, the plant), the code its numbers come from (:data:`SIMULATION_SOURCES`) and the
libraries' versions. The cached studies (tunings, sweeps, the other mechanisms, the long
horizons, the real-robot matrix, the readings, the continuity test) keep their JSON record
this way (:func:`cached_record`), and the runs on MuJoCo's plant their result
(:func:`cached_result`); a run on the model plant loads its plan
(:mod:`fivebar_smc.toolbox.sim.run_plan`) and takes milliseconds.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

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


def cached_record(
    name: str, parts: dict[str, object], compute: Callable[[], Any], *, batches: bool = False
) -> tuple[Any, bool]:
    """The JSON-ready record ``compute()`` makes, from the cache entry ``name`` of ``parts``
    if made before.

    Parameters
    ----------
    name : str
        What the entries hold, e.g. ``"long-horizon"``; part of the key.
    parts : dict
        The record's own inputs, JSON-ready (:func:`stage_key`'s ``parts``).
    compute : callable () -> object
        Makes the record (JSON-ready) where the cache does not hold it.
    batches : bool
        Whether its runs are batches (:func:`stage_key`).

    Returns
    -------
    record : object
        As read back from the entry's JSON, also when this call made it (so a first and a
        later report read the same values).
    computed : bool
        Whether this call made it.
    """

    def build(folder: Path) -> None:
        (folder / "record.json").write_text(json.dumps(compute(), indent=1))

    key = stage_key({"stage": name, **parts}, batches=batches)
    entry, built = cached_build(name, key, build)
    return json.loads((entry / "record.json").read_text()), built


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
