"""The fuzz suite's tally: cases run per reader, how many the reader refused, and their time,
printed at the end of the run by ``tests/conftest.py``. Importable as ``fuzz_cases`` (pytest
puts ``tests/`` on the path)."""

from __future__ import annotations

#: reader -> [cases, refused, seconds in all, slowest case's seconds]
CASES: dict[str, list] = {}


def count(reader: str, seconds: float, refused: bool) -> None:
    """One more case of ``reader``, which took ``seconds`` and ended in a result or, if
    ``refused``, in the reader's input error."""
    tally = CASES.setdefault(reader, [0, 0, 0.0, 0.0])
    tally[0] += 1
    tally[1] += refused
    tally[2] += seconds
    tally[3] = max(tally[3], seconds)
