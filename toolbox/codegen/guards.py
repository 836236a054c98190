"""The values a step needs only under a condition its caller fixes for the call, in blocks
that are skipped where it does not hold (DESIGN §13, *Guarded blocks*).

Two kinds of condition are fixed for a whole call of a compiled step:

- *an output is wanted*: the rollout drivers pass a null pointer for the outputs ``y`` of a
  step whose sample is not kept (a batch of final states, ``save_every`` > 1, the calls
  between a sampled loop's samples), and CasADi's own C then stores nothing there;
- *an input is nonzero*: ``if_else(c, a, b)`` is, in CasADi's SX, ``(c ? a : 0) + (!c ? b :
  0)``; where ``c`` is an input that is one number for the whole call (a sampled loop's
  sample flag, the last entry of the step's per-step input), the values only ``a`` needs
  are needed only where ``c`` is nonzero: the law's operations at a sample, which SX
  otherwise computes at every plant step.

:func:`guarded_blocks` finds, for each value of a function's instruction list, under which of
those conditions it is needed, and groups the values into blocks of one such need each, in
an order every value's operands precede. The code generators write each block under one
test of a word of condition bits computed once per call. Every value a block computes is
computed by the same operation on the same operands as before: the results are the same
bits; only values no output reads are left out.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

#: Conditions at most (optional outputs and inputs together): a need is a mask over every
#: assignment of them, one bit each of a 64-bit word in the C.
MAX_BITS = 6


@dataclass(frozen=True)
class Guarded:
    """The values of a function in blocks, each computed under one need.

    Attributes
    ----------
    bits : tuple of (str, int)
        The conditions, bit ``i`` of the word ``g`` the C computes once a call:
        ``("output", o)``, output ``o`` is wanted (its pointer is not null), or
        ``("input", k)``, the input that value ``k`` reads is nonzero.
    blocks : tuple of (int or None, tuple of int)
        Each block's need, a mask over the ``2 ** len(bits)`` values of ``g`` (bit ``g`` set
        where the block runs; None: always), and its values in the order to compute them.
    declared : frozenset of int
        The values to declare before the blocks, as zero: those of guarded blocks that
        another block reads, and those no block computes that a select reads (where its
        condition masks them out). A value its block skipped is then a defined number, which
        nothing reads but the masked operand of a select, whose result does not depend on it.
    """

    bits: tuple[tuple[str, int], ...]
    blocks: tuple[tuple[int | None, tuple[int, ...]], ...]
    declared: frozenset[int]

    @property
    def guarded(self) -> bool:
        """Whether any block is guarded (else the function is one block, as it was)."""
        return any(need is not None for need, _ in self.blocks)

    def mask_literal(self, need: int) -> str:
        """``need`` as a C literal for a test ``(mask >> g) & 1``."""
        return f"{need:#x}ull"

    def word(self, test: Callable[[tuple[str, int]], str]) -> str:
        """The C of the word ``g``: bit ``i`` set where ``test(bits[i])``, a C expression
        (an output's pointer, an input's value), is nonzero."""
        return " | ".join(f"((unsigned long long)(({test(b)}) != 0) << {i})"
                          for i, b in enumerate(self.bits))  # fmt: skip


def guarded_blocks(
    operands: list[tuple[int, ...]],
    order: list[int],
    stores: dict[int, set[int]],
    *,
    optional_outputs: set[int],
    per_call_inputs: set[int],
    selects: set[int],
    negations: dict[int, int],
) -> Guarded:
    """The values of ``order`` in blocks by the conditions under which an output needs them.

    Parameters
    ----------
    operands : list of tuple of int
        For each value, the values it reads (each before it in the list).
    order : list of int
        The values to compute, operands first (e.g. :func:`~.schedule.depth_first_order`).
    stores : dict of int -> set of int
        The outputs each value is stored to.
    optional_outputs : set of int
        Outputs the caller may not want in a call (a null pointer): each is a condition.
    per_call_inputs : set of int
        Values that read an input one number for the whole call; such an input, or its
        negation, as the condition of a select is a condition.
    selects : set of int
        Values that are ``c ? a : 0`` of their operands ``(c, a)`` (CasADi's ``if_else_zero``).
    negations : dict of int -> int
        Values that are ``!v`` of a value ``v``.

    Returns
    -------
    Guarded
        One unguarded block of ``order`` where no value is needed under a condition.
    """
    literal: dict[int, tuple[int, bool]] = {}  # select -> (input value, negated)
    inputs: list[int] = []
    for k in order:
        if k not in selects:
            continue
        c = operands[k][0]
        negated = c in negations and negations[c] in per_call_inputs
        source = negations[c] if negated else c
        if source not in per_call_inputs or source == operands[k][1]:
            continue
        if source not in inputs:
            if len(optional_outputs) + len(inputs) >= MAX_BITS:
                continue
            inputs.append(source)
        literal[k] = (source, negated)
    bits = (*(("output", o) for o in sorted(optional_outputs)), *(("input", c) for c in inputs))
    everything = (1 << (1 << len(bits))) - 1
    holds = [sum(1 << g for g in range(1 << len(bits)) if g >> i & 1) for i in range(len(bits))]
    bit_of = {b: i for i, b in enumerate(bits)}
    users: dict[int, list[tuple[int, int]]] = {}
    for k in order:
        for slot, o in enumerate(operands[k]):
            users.setdefault(o, []).append((k, slot))
    need: dict[int, int] = {}
    for k in reversed(order):
        n = 0
        for out in stores.get(k, ()):
            n |= holds[bit_of["output", out]] if out in optional_outputs else everything
        for u, slot in users.get(k, ()):
            if u in literal and slot == 1:  # the value a select takes where its condition holds
                source, negated = literal[u]
                when = holds[bit_of["input", source]]
                n |= need[u] & (everything ^ when if negated else when)
            else:
                n |= need[u]
        need[k] = n
    # Each value in the first block of its need at or after its operands' blocks: blocks are
    # made as the walk first needs them, so their order keeps every operand before its use.
    blocks: list[tuple[int, list[int]]] = []
    level: dict[int, int] = {}
    for k in order:
        if need[k] == 0:  # read only where a select masks it out: never needed
            continue
        start = max((level[o] for o in operands[k] if o in level), default=0)
        b = next((b for b in range(start, len(blocks)) if blocks[b][0] == need[k]), None)
        if b is None:
            blocks.append((need[k], []))
            b = len(blocks) - 1
        blocks[b][1].append(k)
        level[k] = b
    declared = frozenset(
        o
        for b, (_, values) in enumerate(blocks)
        for k in values
        for o in operands[k]
        if o not in level or (level[o] != b and blocks[level[o]][0] != everything)
    )
    return Guarded(bits, tuple((None if n == everything else n, tuple(v)) for n, v in blocks),
                   declared)  # fmt: skip
