"""The compiled step's statements in an order that keeps fewer values live (DESIGN §13).

CasADi writes an SX function's C in its own order, a depth-first walk from the outputs in
their order, reusing a few hundred local variables. For an RK4 step that order keeps most of
k1, k2 and k3 alive until ``x_next`` is summed at the end: the IFOTSMC step holds up to 130
values at once against the CPU's 16 registers, and about a third of its machine
instructions were spills to the stack and reloads.

:func:`scheduled_source` rewrites the body of one generated function: each statement becomes
a constant of its own, and they are emitted by a depth-first walk that takes the operand
with the larger expression first (the Sethi–Ullman order, with shared subexpressions counted
up to a cap), each output stored as soon as it is computed. Every right-hand side is
CasADi's own text on the same operands, so the operations are those CasADi wrote and the
results are the same bits in any order (tested against the virtual machine). A body with a
statement of any other form is left as CasADi wrote it.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from .guards import guarded_blocks

#: Operand subtrees count at most this many statements towards the order (shared
#: subexpressions would otherwise be counted once per use, exponentially).
SIZE_CAP = 50

_ASSIGN = re.compile(r"^  (a\d+)=(.*);$")
_OUTPUT = re.compile(r"^  if \((res\[\d+\])!=0\) (res\[\d+\]\[\d+\])=(a\d+);$")
_DECLARE = re.compile(r"^  casadi_real a\d+(, a\d+)*;$")
_VARIABLE = re.compile(r"\ba\d+\b")
_INPUT = re.compile(r"^arg\[(\d+)\]\? arg\[\1\]\[\d+\] : 0$")


@dataclass(frozen=True)
class _Statement:
    """One value: its right-hand side with ``{0}``, ``{1}`` ... for its operands."""

    text: str
    operands: tuple[int, ...]


def _parse(body: list[str]) -> tuple[list[_Statement], list[tuple[str, str, int]]] | None:
    """The statements of a generated body in single assignment, and its outputs as
    ``(pointer, element, statement)``; None if a line is of no known form."""
    current: dict[str, int] = {}  # CasADi's variable -> the statement it holds now
    statements: list[_Statement] = []
    outputs: list[tuple[str, str, int]] = []
    for line in body:
        if _DECLARE.match(line) or line == "  return 0;":
            continue
        if m := _ASSIGN.match(line):
            rhs = m.group(2).replace("{", "{{").replace("}", "}}")
            names = _VARIABLE.findall(rhs)
            if any(name not in current for name in names):
                return None  # read before it is written: not a body this module knows
            pieces = _VARIABLE.split(rhs)  # the text around the operands
            text = pieces[0] + "".join(f"{{{i}}}{piece}" for i, piece in enumerate(pieces[1:]))
            statements.append(_Statement(text, tuple(current[name] for name in names)))
            current[m.group(1)] = len(statements) - 1
        elif m := _OUTPUT.match(line):
            if m.group(3) not in current:
                return None
            outputs.append((m.group(1), m.group(2), current[m.group(3)]))
        else:
            return None
    return statements, outputs


def depth_first_order(operands: list[tuple[int, ...]], roots: list[int]) -> list[int]:
    """Every value the ``roots`` need, operands first, the larger operand first.

    Parameters
    ----------
    operands : list of tuple of int
        For each value, the values it reads (each before it in the list).
    roots : list of int
        The values wanted, in the order to walk them (a step's ``x_next`` first).

    Returns
    -------
    list of int
        The values in the order to compute them, each once.
    """
    size: list[int] = []
    for ops in operands:
        size.append(1 + sum(min(size[o], SIZE_CAP) for o in ops))
    done = [False] * len(operands)
    order: list[int] = []
    for root in roots:
        stack = [(root, False)]
        while stack:  # an iterative depth-first walk: chains are deeper than Python's stack
            k, expanded = stack.pop()
            if done[k]:
                continue
            if expanded:
                done[k] = True
                order.append(k)
                continue
            stack.append((k, True))
            # Pushed smallest first, so the largest is walked first.
            for o in sorted(set(operands[k]), key=lambda o: size[o]):
                if not done[o]:
                    stack.append((o, False))
    return order


def _order(statements: list[_Statement], outputs: list[tuple[str, str, int]]) -> list[int]:
    """:func:`depth_first_order` of a parsed body, its outputs by argument and element."""
    ranked = sorted(outputs, key=lambda o: [int(v) for v in re.findall(r"\d+", o[1])])
    return depth_first_order([s.operands for s in statements], [k for _, _, k in ranked])


def function_body(source: str, function: str) -> tuple[int, int] | None:
    """The line range ``[start, end)`` of the body of the generated ``function`` (by the
    comment CasADi writes before it, ``/* function:(...`` ), or None."""
    lines = source.split("\n")
    for i, line in enumerate(lines):
        if line.startswith(f"/* {function}:(") and i + 1 < len(lines):
            if not lines[i + 1].startswith("static int casadi_f"):
                return None
            for j in range(i + 2, len(lines)):
                if lines[j] == "}":
                    return i + 2, j
    return None


def scheduled_source(
    source: str, function: str, optional_outputs: frozenset[int] = frozenset()
) -> tuple[str, bool]:
    """``source`` (CasADi's generated C) with the body of ``function`` reordered, and its
    values needed only under a condition fixed for the call in blocks skipped where it does
    not hold (:mod:`~fivebar_smc.toolbox.codegen.guards`).

    Parameters
    ----------
    source : str
        A file from ``casadi.CodeGenerator``.
    function : str
        The CasADi function whose body to reorder, e.g. ``"rk4_step"``.
    optional_outputs : frozenset of int
        Outputs a caller may leave out (a null pointer): the values only they read are
        computed where their pointer is not null.

    Returns
    -------
    source : str
        The rewritten C, or ``source`` itself.
    scheduled : bool
        Whether the body was rewritten (False: not found, or a line of an unknown form).
    """
    span = function_body(source, function)
    lines = source.split("\n")
    parsed = None if span is None else _parse(lines[span[0] : span[1]])
    if parsed is None:
        return source, False
    statements, outputs = parsed
    stores: dict[int, list[tuple[str, str]]] = {}
    for pointer, element, k in outputs:
        stores.setdefault(k, []).append((pointer, element))
    guarded = guarded_blocks(
        [s.operands for s in statements],
        _order(statements, outputs),
        {k: {_output_index(p) for p, _ in ps} for k, ps in stores.items()},
        optional_outputs=set(optional_outputs),
        per_call_inputs={k for k, s in enumerate(statements) if _INPUT.match(s.text)},
        selects={k for k, s in enumerate(statements) if s.text == "({0}?{1}:0)"},
        negations={k: s.operands[0] for k, s in enumerate(statements) if s.text == "(!{0})"},
    )
    body = [f"  /* reordered by fivebar_smc.toolbox.codegen.schedule: {len(statements)} values */"]
    if guarded.guarded:
        body.append(
            f"  const unsigned long long g={guarded.word(lambda b: _bit_text(b, statements))};"
        )
    if guarded.declared:
        body.append(f"  casadi_real {', '.join(f'v{k}=0' for k in sorted(guarded.declared))};")
    for need, values in guarded.blocks:
        pad = "  " if need is None else "    "
        if need is not None:
            body.append(f"  if (({guarded.mask_literal(need)} >> g) & 1) {{")
        for k in values:
            s = statements[k]
            value = s.text.format(*(f"v{o}" for o in s.operands))
            kind = "" if k in guarded.declared else "const casadi_real "
            body.append(f"{pad}{kind}v{k}={value};")
            body += [f"{pad}if ({p}!=0) {e}=v{k};" for p, e in stores.get(k, ())]
        if need is not None:
            body.append("  }")
    body.append("  return 0;")
    return "\n".join([*lines[: span[0]], *body, *lines[span[1] :]]), True


def _output_index(pointer: str) -> int:
    """``1`` of ``res[1]``."""
    return int(pointer[4:-1])


def _bit_text(bit: tuple[str, int], statements: list[_Statement]) -> str:
    """The C of a condition of :class:`~.guards.Guarded` ``bits``: an output's pointer, or
    the input a value reads (its own text: ``arg[3]? arg[3][8] : 0``)."""
    kind, k = bit
    return f"res[{k}]" if kind == "output" else statements[k].text
