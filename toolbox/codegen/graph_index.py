"""Compiled libraries found by the graphs they are made of, not by their generated C.

A compiled rollout's or lanes' library is cached under a hash of its C, so finding it means
rewriting the graphs, generating the C and scheduling it: about a quarter of a second a
loop, repeated by every process that builds the loop, even where the library is on disk.
An index entry beside it maps a key of the graphs themselves (their serialisation, a few
ms) and of what turns them into C (the sources of the passes and of the generator, the
compiler and its flags) to the library's entry: a hit skips all of it. A graph that does
not serialise, an index whose library left the cache, or a changed source is a miss, and
the library is found or built by its C as before.
"""

from __future__ import annotations

import functools
import hashlib
import json
from collections.abc import Iterable
from pathlib import Path

import casadi as ca

from ..storage.cache import cached_build, cached_entry, hash_key

_INDEX_FILE = "index.json"


#: The passes every generator runs a loop's graph through (:mod:`~.passes` and its helpers).
_PASSES = ("passes", "hoisting", "reciprocals", "replay", "schedule", "guards")


def codegen_sources(generator: Path, driver: Path) -> tuple[Path, ...]:
    """What turns a loop's graph into a library's C besides the graph: the ``generator``
    module, the passes beside it and the C ``driver`` (for :func:`graph_key`)."""
    return (generator, *(generator.with_name(f"{m}.py") for m in _PASSES), driver)


@functools.cache
def _sources_digest(sources: tuple[Path, ...]) -> str:
    return hash_key({}, sources)


def graph_key(fns: Iterable[ca.Function], identity: str, sources: tuple[Path, ...]) -> str | None:
    """A key of the library made of ``fns`` by the code in ``sources`` with ``identity`` (the
    compiler, its flags, CasADi's version); None where a function does not serialise."""
    try:
        graphs = [hashlib.sha256(fn.serialize().encode()).hexdigest() for fn in fns]
    except RuntimeError:
        return None
    return hash_key({"graphs": graphs, "identity": identity, "code": _sources_digest(sources)})


def indexed(kind: str, key: str | None) -> tuple[Path, dict] | None:
    """The entry of library ``kind`` that ``key`` points to and what was indexed with it,
    where both are in the cache."""
    index = None if key is None else cached_entry(f"{kind}-index", key)
    if index is None:
        return None
    meta = json.loads((index / _INDEX_FILE).read_text())
    library = cached_entry(kind, meta["library_key"])
    return None if library is None else (library, meta)


def add_to_index(kind: str, key: str | None, library: Path, **meta) -> None:
    """Point ``key`` to the library entry ``library`` of ``kind``, with ``meta`` (JSON-ready)."""
    if key is None:
        return
    record = {"library_key": library.name.removeprefix(f"{kind}-"), **meta}
    cached_build(f"{kind}-index", key,
                 lambda folder: (folder / _INDEX_FILE).write_text(json.dumps(record)))  # fmt: skip
