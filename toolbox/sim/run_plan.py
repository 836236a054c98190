"""A run's prepared rollout, stored by a key computed from its inputs (DESIGN §6).

A compiled run of :func:`~fivebar_smc.toolbox.sim.experiment.run_experiment` ends by
storing its :class:`~fivebar_smc.toolbox.sim.simulation.PreparedRun` in the cache: the
compiled library's entry, the initial state, the parameters, the sampled desired path, the
validity rule and the output layout. The key hashes what the run is made from: the
controller's and the scenario's records (a user's law's file and digest, a described
mechanism's text and file included), the
integration settings, the plant, the computing sources
(:func:`~fivebar_smc.toolbox.storage.provenance.sources_digest`), the library versions and
the C compiler. A later run with the same key loads the plan and calls the library: no
setup, no graph built or rewritten, no code generated. The result is the same to the bit
(tested), and its provenance is made anew.

What is not planned: a run on MuJoCo's plant, a run in CasADi's virtual machine or by a
variable-step solver, a run given its own generated functions, and a user's law whose
class is not in a file that can be hashed.
"""

from __future__ import annotations

import json
import os
from dataclasses import replace
from pathlib import Path

import numpy as np

from ..codegen.rollout import CompiledRollout, RolloutSizes, Validity, compiler_identity
from ..codegen.toolchain import c_compiler
from ..controllers import (
    Controller,
    controller_record,
    law_key,
    law_source_record,
)
from ..storage.cache import cached_build, cached_entry, hash_key
from ..storage.memo import memo
from ..storage.provenance import software, sources_digest
from ..storage.records import to_record
from .integration import Integration
from .prepared_run import PreparedRun
from .scenario import Scenario, scenario_key, scenario_record

#: The layout of a stored plan; part of its key, so a new layout never reads an old one.
PLAN_FORMAT = 2
#: The cache entries' name.
ENTRY = "run-plan"
_ARRAYS = "plan.npz"
_META = "plan.json"
#: The largest plan written to disk (bytes of its arrays). A longer horizon's plan is kept in
#: this process only: a 1000 s run at 1 ms holds 214 MB of sampled path, which takes longer
#: to write and read back than to sample again (the compiled rollout is cached either way).
PLAN_MAX_BYTES = 64 * 2**20
#: Loaded plans by key: a second run in a process reads nothing from disk.
_PLANS = memo("run plans by input key", 32)


def plan_key(
    controller: Controller, scenario: Scenario, integration: Integration, plant: str
) -> str | None:
    """The key of a run's plan, or None where the run is not planned (see the module).

    Parameters
    ----------
    controller : Controller
        The law as given (before it is taken for the mechanism's joints).
    scenario : Scenario
        The resolved scenario (its horizon and step included).
    integration : Integration
        The resolved integration settings.
    plant : str
        ``"model"`` is planned; MuJoCo's is not.
    """
    if plant != "model" or integration.method != "rk4" or integration.backend != "compiled":
        return None
    # A key is computed once per process for each law and scenario (by their keys: one
    # changed in place after a run gets a key of its own) and settings (a frozen value).
    memo_key = (law_key(controller), scenario_key(scenario), integration, os.environ.get("CC"))
    if memo_key not in _KEYS:
        _KEYS[memo_key] = _plan_key(controller, scenario, integration)
    return _KEYS[memo_key]


#: Plan keys by their inputs (:func:`plan_key`).
_KEYS = memo("run plan keys by their inputs", 64)


def _plan_key(controller: Controller, scenario: Scenario, integration: Integration) -> str | None:
    cc = c_compiler()
    law = law_source_record(controller)  # None for ours: the sources digest holds its code
    mechanism = _mechanism_text(scenario)
    if cc is None or (law is not None and law["sha256"] is None) or mechanism is None:
        return None
    parts = {
        "what": "run plan", "format": PLAN_FORMAT, "controller": controller_record(controller),
        # The law's file and digest, and the description's file beside its text: the run's
        # provenance names them, and a plan made in another folder would name that folder's.
        "law": law, "scenario": scenario_record(scenario), "mechanism": mechanism,
        "mechanism_file": _mechanism_file(scenario),
        "integration": to_record(integration), "plant": "model", "sources": sources_digest(),
        "software": {k: v for k, v in software().items() if k != "git_commit"},
        "compiler": compiler_identity(cc),
    }  # fmt: skip
    return hash_key(parts)


def _mechanism_file(scenario: Scenario) -> str | None:
    """The description file a scenario names, resolved (None: a built-in or recorded text)."""
    name = str(scenario.mechanism)
    if scenario.mechanism_text is not None or not name.endswith(".toml"):
        return None
    return str(Path(name).resolve())


def _mechanism_text(scenario: Scenario) -> str | None:
    """The description a scenario runs on, as the key sees it: its recorded text, a
    built-in's name (its file is among the computing sources) or the bytes of its file;
    None where the file cannot be read (the run then says why)."""
    if scenario.mechanism_text is not None:
        return scenario.mechanism_text
    name = str(scenario.mechanism)
    if not name.endswith(".toml"):
        return name
    try:
        return Path(name).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError):
        return None


def stored_run(key: str) -> PreparedRun | None:
    """The plan stored for ``key`` with this process's provenance, or None (none stored, its
    library gone from the cache, or it does not load)."""
    if key not in _PLANS:
        plan = _load(key)
        if plan is None:
            return None
        _keep(key, plan)
    # The plan itself, made once and kept with its bound call: its result gets labels of
    # its own (PreparedRun.own_labels).
    return _PLANS[key]


def _keep(key: str, plan: PreparedRun) -> None:
    """Keep ``plan`` in this process, with this process's software in its provenance (a
    later commit of the same sources, say), its labels as JSON gives them (lists, not
    tuples), so a plan kept from its build reads as one loaded from disk."""
    labels = {**plan.labels, "provenance": {**plan.labels.get("provenance", {}), **software()}}
    _PLANS[key] = replace(plan, labels=json.loads(json.dumps(labels, default=_plain)))


def _load(key: str) -> PreparedRun | None:
    entry = cached_entry(ENTRY, key)
    if entry is None:
        return None
    meta = json.loads((entry / _META).read_text())
    library = cached_entry("rollout", meta["library_key"])
    if library is None:
        return None
    with np.load(entry / _ARRAYS, allow_pickle=False) as arrays:
        data = {name: arrays[name] for name in arrays.files}
    times = data["times"]
    try:
        rollout = CompiledRollout(library / "lib.so", RolloutSizes(**meta["sizes"]),
                                  data["rollout_times"], meta["rollout_every"],
                                  meta["n_hoisted"])  # fmt: skip
    except (OSError, AttributeError):
        return None
    v = meta["validity"]
    return PreparedRun(
        rollout=rollout,
        x0=data["x0"],
        p=data["p"],
        args=tuple(data[f"arg{i}"] for i in range(meta["args"])),
        validity=Validity(tuple(v["rows"]), v["margin_row"], v["tolerance"]),
        layout=tuple((name, size) for name, size in meta["layout"]),
        desired={name: data[f"desired_{name}"] for name in meta["desired"]},
        times=times,
        n=meta["n"],
        every=meta["every"],
        method=meta["method"],
        margin_tolerance=meta["margin_tolerance"],
        labels=meta["labels"],
    )


def store_run(key: str, run: PreparedRun) -> None:
    """Store ``run`` as the plan of ``key`` (a run in the virtual machine is not stored; a plan
    over :data:`PLAN_MAX_BYTES` is kept in this process only).

    Parameters
    ----------
    key : str
        From :func:`plan_key`.
    run : PreparedRun
        The prepared run, as :func:`~fivebar_smc.toolbox.sim.simulation.prepare_run` made it.
    """
    rollout = run.rollout
    if not isinstance(rollout, CompiledRollout):
        return
    v = run.validity
    meta = {
        "library_key": rollout.library.parent.name.removeprefix("rollout-"),
        "sizes": to_record(rollout.sizes), "n_hoisted": rollout.n_hoisted,
        "every": run.every, "rollout_every": rollout.every, "args": len(run.args),
        "desired": list(run.desired),
        "validity": {"rows": list(v.rows), "margin_row": v.margin_row, "tolerance": v.tolerance},
        "layout": [list(item) for item in run.layout], "n": run.n, "method": run.method,
        "margin_tolerance": run.margin_tolerance, "labels": run.labels,
    }  # fmt: skip

    arrays = {"x0": run.x0, "p": run.p, "times": run.times, "rollout_times": rollout.times,
              **{f"arg{i}": a for i, a in enumerate(run.args)},
              **{f"desired_{k}": a for k, a in run.desired.items()}}  # fmt: skip

    def build(folder: Path) -> None:
        np.savez(folder / _ARRAYS, **arrays)
        (folder / _META).write_text(json.dumps(meta, default=_plain))

    if sum(np.asarray(a).nbytes for a in arrays.values()) <= PLAN_MAX_BYTES:
        cached_build(ENTRY, key, build)
    _keep(key, run)


def _plain(value: object) -> object:
    """NumPy scalars and arrays in the labels, as JSON."""
    if isinstance(value, np.generic | np.ndarray):
        return value.tolist()
    raise TypeError(f"{type(value).__name__} is not JSON")
