"""Expressions of a description's parameters, parsed by a small grammar and never run.

A mechanism description writes a link's mass or a parameter's default as text
(``"m1 * l1**2 / 12"``). Descriptions travel between people like URDF files, so that
text is data: :func:`sympy.sympify` would run it as Python
(``"__import__('os').system(...)"``), and ``"9**9**9**9"`` would compute for ever.
Here the text is parsed by Python's :mod:`ast` (which builds a tree and runs nothing),
every node is checked against an allow-list, and our code builds the sympy expression.

The grammar (``docs/mechanisms.md`` gives it to users)::

    expression := number | name | expression OP expression | ("-" | "+") expression
                | "(" expression ")" | FUNCTION "(" expression ["," expression] ")"
    OP         := "+" | "-" | "*" | "/" | "**"
    number     := a decimal literal: 2, 0.15, 1e-3, .5
    name       := one of the caller's parameters, or the constant pi
    FUNCTION   := sqrt sin cos tan asin acos atan atan2 exp log abs

Bounds, each so that no accepted expression costs more than a few milliseconds:

* at most :data:`MAX_LENGTH` characters (a description's longest is under 40), checked
  before parsing, which also bounds the parser's own recursion;
* at most :data:`MAX_DEPTH` levels of nesting and :data:`MAX_NODES` nodes, which bound
  our recursion and the size of the sympy tree;
* an exponent is a constant of absolute value at most :data:`MAX_EXPONENT`: a power of a
  parameter is what a mechanism needs (squares, cubes, square roots), and a symbolic or
  large exponent is what makes exact arithmetic explode;
* every constant part is also evaluated in floating point as it is built, and must stay
  finite and in its function's domain (``1/0``, ``log(0)``, ``sqrt(-1)``, ``10**400`` are
  refused), so that exact integers can grow only to about 1e308.

Anything else is an :class:`ExpressionError` naming the offending part.
"""

from __future__ import annotations

import ast
import math
import re
from collections.abc import Callable, Mapping

import sympy as sp

#: Longest expression accepted, in characters.
MAX_LENGTH = 500
#: Deepest nesting of the expression tree.
MAX_DEPTH = 32
#: Most nodes of the expression tree.
MAX_NODES = 200
#: Largest absolute value of an exponent.
MAX_EXPONENT = 16

#: The functions of the grammar: sympy's function, its floating-point twin for constant
#: arguments (raises ValueError outside its domain), and its number of arguments.
FUNCTIONS: dict[str, tuple[Callable, Callable, int]] = {
    "sqrt": (sp.sqrt, math.sqrt, 1),
    "sin": (sp.sin, math.sin, 1),
    "cos": (sp.cos, math.cos, 1),
    "tan": (sp.tan, math.tan, 1),
    "asin": (sp.asin, math.asin, 1),
    "acos": (sp.acos, math.acos, 1),
    "atan": (sp.atan, math.atan, 1),
    "atan2": (sp.atan2, math.atan2, 2),
    "exp": (sp.exp, math.exp, 1),
    "log": (sp.log, math.log, 1),
    "abs": (sp.Abs, abs, 1),
}
#: The named constants of the grammar.
CONSTANTS: dict[str, tuple[sp.Expr, float]] = {"pi": (sp.pi, math.pi)}
#: Names a description may not give its parameters: the grammar's own.
RESERVED = frozenset(FUNCTIONS) | frozenset(CONSTANTS)

_DECIMAL = re.compile(r"^(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$")
_MAX_BITS = 1024  # 2**1024 is about 1.8e308, the floating-point range
_OPERATORS = {ast.Add: "+", ast.Sub: "-", ast.Mult: "*", ast.Div: "/", ast.Pow: "**"}


class ExpressionError(ValueError):
    """Text that is not an expression of the grammar.

    Attributes
    ----------
    part : str or None
        The offending part of the text (None: the text as a whole).
    why : str
        What is wrong with it.
    """

    def __init__(self, why: str, part: str | None = None) -> None:
        super().__init__(f"{part!r}: {why}" if part is not None else why)
        self.part, self.why = part, why

    def within(self, text: str) -> str:
        """The message for ``text`` shown in full: the part named only where it is not all."""
        shown = repr(text) if len(text) <= 80 else f"{text[:60]!r}... ({len(text)} characters)"
        if self.part is None or self.part == text.strip():
            return f"{shown}: {self.why}"
        return f"{shown}: {self.part!r}: {self.why}"


def parse_expression(
    text: str, symbols: Mapping[str, sp.Symbol], rational: bool = False
) -> sp.Expr:
    """The sympy expression written in ``text`` (see the module docstring for the grammar).

    Parameters
    ----------
    text : str
        The expression, e.g. ``"m1 * l1**2 / 12"``.
    symbols : mapping of str -> sympy.Symbol
        The names the expression may use, with their symbols.
    rational : bool
        Decimal literals as exact rationals (``0.15`` -> ``3/20``, what a derivation wants)
        instead of floats.

    Returns
    -------
    sympy.Expr
        Finite: never ``zoo``, ``oo`` or ``nan``.

    Raises
    ------
    ExpressionError
        Text outside the grammar or its bounds, naming the part.

    Examples
    --------
    >>> import sympy as sp
    >>> from fivebar_smc.derivation.expressions import parse_expression
    >>> m, l = sp.symbols("m l", positive=True)
    >>> parse_expression("m * l**2 / 12", {"m": m, "l": l})
    l**2*m/12
    """
    if not isinstance(text, str):
        raise ExpressionError(f"{text!r}: needs text")
    if len(text) > MAX_LENGTH:
        raise ExpressionError(f"{len(text)} characters: at most {MAX_LENGTH} are allowed")
    try:
        tree = ast.parse(text.strip(), mode="eval")
    except (SyntaxError, ValueError, MemoryError, RecursionError) as exc:
        if "too many nested parentheses" in str(exc):  # Python's parser stops at 200 levels
            raise ExpressionError("parentheses nested deeper than the parser reads (200 "
                                  "levels); write it with fewer") from None  # fmt: skip
        raise ExpressionError("not an expression (a syntax error)") from None
    nodes = sum(1 for _ in ast.walk(tree))
    if nodes > MAX_NODES:
        raise ExpressionError(f"{nodes} parts: at most {MAX_NODES} are allowed")
    builder = _Builder(text, symbols, rational)
    expr, _ = builder.build(tree.body, 1)
    problem = not_finite(expr)
    if problem:
        raise ExpressionError(f"{problem} (sympy reads it as {expr}): needs a finite value")
    return expr


def not_finite(expr: sp.Expr) -> str | None:
    """What keeps ``expr`` from being finite, in words, or None: it holds sympy's infinities
    or NaN (``zoo``, its complex infinity, is what a division by zero gives), or, a number,
    it is not real or overflows a double."""
    if expr.has(sp.zoo):
        return "divides by zero"
    if expr.has(sp.nan):
        return "is undefined (such as 0/0 or 0 * infinity)"
    if expr.has(sp.oo, -sp.oo):
        return "is infinite"
    if expr.is_number:
        if expr.is_real is False:
            return "is not a real number"
        if not math.isfinite(float(expr)):
            return "overflows the floating-point range"
    return None


def as_expression(value: object) -> sp.Expr:
    """A number or sympy expression as a sympy expression, without reading any text.

    Parameters
    ----------
    value : int, float or sympy.Expr
        What a linkage was given (a description's expressions are parsed already).

    Raises
    ------
    TypeError
        Text (parse it with :func:`parse_expression`) or anything else.
    """
    if isinstance(value, sp.Basic):
        return value
    if isinstance(value, bool):
        raise TypeError(f"{value!r}: needs a number or a sympy expression")
    if isinstance(value, int):
        return sp.Integer(value)
    if isinstance(value, float):
        return sp.Float(value)
    raise TypeError(f"{value!r}: needs a number or a sympy expression (text: parse_expression)")


class _Builder:
    """Walks an allowed tree, building each node's sympy expression and, for a constant,
    its floating-point value (``None`` where it depends on a name)."""

    def __init__(self, text: str, symbols: Mapping[str, sp.Symbol], rational: bool) -> None:
        self.text, self.symbols, self.rational = text, symbols, rational

    def part(self, node: ast.AST) -> str:
        return ast.get_source_segment(self.text.strip(), node) or type(node).__name__

    def fail(self, node: ast.AST, why: str) -> ExpressionError:
        return ExpressionError(why, self.part(node))

    def build(self, node: ast.AST, depth: int) -> tuple[sp.Expr, float | None]:
        if depth > MAX_DEPTH:
            raise self.fail(node, f"nested more than {MAX_DEPTH} deep")
        if isinstance(node, ast.Constant):
            return self.number(node)
        if isinstance(node, ast.Name):
            return self.name(node)
        if isinstance(node, ast.UnaryOp) and isinstance(node.op, ast.USub | ast.UAdd):
            expr, value = self.build(node.operand, depth + 1)
            if isinstance(node.op, ast.UAdd):
                return expr, value
            return -expr, None if value is None else -value
        if isinstance(node, ast.BinOp) and type(node.op) in _OPERATORS:
            return self.operation(node, depth)
        if isinstance(node, ast.BinOp) and isinstance(node.op, ast.BitXor):
            raise self.fail(node, "'^' is not a power here; write '**'")
        if isinstance(node, ast.Call):
            return self.call(node, depth)
        raise self.fail(node, "not allowed; an expression holds numbers, parameters, "
                        "+ - * / **, parentheses and the functions "
                        f"{', '.join(FUNCTIONS)}")  # fmt: skip

    def number(self, node: ast.Constant) -> tuple[sp.Expr, float]:
        literal = self.part(node)
        if isinstance(node.value, bool) or not isinstance(node.value, int | float):
            raise self.fail(node, "not a number")
        if not _DECIMAL.match(literal):
            raise self.fail(node, "write a plain decimal number (such as 2, 0.15 or 1e-3)")
        try:
            value = float(node.value)
        except OverflowError:  # an integer literal of more than 308 digits
            value = math.inf
        if not math.isfinite(value):
            raise self.fail(node, "beyond the floating-point range")
        if isinstance(node.value, int):
            return sp.Integer(node.value), value
        return (sp.Rational(literal) if self.rational else sp.Float(literal)), value

    def name(self, node: ast.Name) -> tuple[sp.Expr, float | None]:
        if node.id in self.symbols:
            return self.symbols[node.id], None
        if node.id in CONSTANTS:
            return CONSTANTS[node.id]
        if node.id in FUNCTIONS:
            raise self.fail(node, "a function: call it, e.g. sqrt(x)")
        allowed = ", ".join([*self.symbols, *CONSTANTS])
        raise self.fail(
            node, f"names {node.id}, which is not a parameter; allowed names: {allowed}"
        )

    def operation(self, node: ast.BinOp, depth: int) -> tuple[sp.Expr, float | None]:
        left, a = self.build(node.left, depth + 1)
        right, b = self.build(node.right, depth + 1)
        op = _OPERATORS[type(node.op)]
        if op == "**":
            self.check_power(node, left, b)
        # A constant divisor that is zero exactly (sin(pi)) though its double is not (1.2e-16)
        # is one too (a symbolic one that cancels, l1 - l1, is said of the whole below).
        if op == "/" and (b == 0 or (b is not None and right.is_zero)):
            raise self.fail(node, "a division by zero")
        value, built = None, _OPS[op](left, right)
        if a is not None and b is not None:
            value = self.evaluate(node, lambda: _OPS[op](a, b), built)
        return built, value

    def check_power(self, node: ast.BinOp, base: sp.Expr, exponent: float | None) -> None:
        """Refuse a symbolic or large exponent, and one that would raise the exact numbers
        in the base beyond about 1e308 (``((l*10**300)**16)**16`` would compute integers of
        millions of digits)."""
        if exponent is None:
            raise self.fail(node.right, "an exponent must be a constant number")
        if abs(exponent) > MAX_EXPONENT:
            raise self.fail(node.right, f"an exponent of at most {MAX_EXPONENT} in size is allowed")
        bits = max((max(n.p.bit_length(), n.q.bit_length())
                    for n in base.atoms(sp.Rational)), default=0)  # fmt: skip
        if bits * abs(exponent) > _MAX_BITS:
            raise self.fail(node, "a power whose numbers would exceed 1e308")

    def call(self, node: ast.Call, depth: int) -> tuple[sp.Expr, float | None]:
        if not isinstance(node.func, ast.Name) or node.func.id not in FUNCTIONS:
            raise self.fail(node.func, f"not a function of the grammar; allowed: "
                            f"{', '.join(FUNCTIONS)}")  # fmt: skip
        function, twin, arity = FUNCTIONS[node.func.id]
        if (
            node.keywords
            or len(node.args) != arity
            or any(isinstance(a, ast.Starred) for a in node.args)
        ):
            raise self.fail(node, f"{node.func.id} takes {arity} argument{'s' * (arity > 1)}")
        built = [self.build(a, depth + 1) for a in node.args]
        values = [v for _, v in built]
        value, expression = None, function(*(e for e, _ in built))
        if all(v is not None for v in values):
            value = self.evaluate(node, lambda: twin(*values), expression)
        return expression, value

    def evaluate(self, node: ast.AST, compute: Callable[[], float], exact: sp.Expr) -> float:
        """The double of a constant part, computed on its parts' doubles; where that fails
        (at a domain's edge: ``sqrt(-sin(pi))``, whose double is the root of -1.2e-16), the
        double of the exact number ``exact`` the part is, if that is a finite real."""
        try:
            value = float(compute())
        except (OverflowError, ZeroDivisionError):
            return self.exactly(node, exact, "beyond the floating-point range")
        except (ValueError, TypeError):  # TypeError: a complex power, (-8) ** (1/3)
            return self.exactly(node, exact, "outside the function's domain")
        if not math.isfinite(value):
            return self.exactly(node, exact, "beyond the floating-point range")
        return value

    def exactly(self, node: ast.AST, exact: sp.Expr, why: str) -> float:
        """The double of the constant ``exact``, or the refusal ``why`` where it is not a
        finite real number or its double is not finite."""
        number = exact.evalf() if exact.is_number else None
        if number is None or not (number.is_real and number.is_finite):
            raise self.fail(node, why)
        value = float(number)
        if not math.isfinite(value):
            raise self.fail(node, why)
        return value


#: The operators, for floats and sympy expressions alike.
_OPS: dict[str, Callable] = {
    "+": lambda a, b: a + b,
    "-": lambda a, b: a - b,
    "*": lambda a, b: a * b,
    "/": lambda a, b: a / b,
    "**": lambda a, b: a**b,
}
