"""The expression grammar: what it accepts equals sympy's reading, nothing else gets through,
nothing runs, and nothing it is given costs more than a moment."""

from __future__ import annotations

import math
import time

import pytest
import sympy as sp
from hypothesis import example, given, settings
from hypothesis import strategies as st

from fivebar_smc.derivation.description import parse_description
from fivebar_smc.derivation.description_files import DescriptionError
from fivebar_smc.derivation.expressions import (
    MAX_DEPTH,
    MAX_EXPONENT,
    MAX_LENGTH,
    ExpressionError,
    as_expression,
    parse_expression,
)

SYMBOLS = {n: sp.Symbol(n, positive=True) for n in ("m1", "l1", "l2", "g")}


def _grammar_text() -> st.SearchStrategy[str]:
    """Text inside the grammar: numbers, names, operators, functions, small exponents."""
    numbers = st.sampled_from(["2", "0.15", "1e-3", ".5", "12", "3.0", "7"])
    names = st.sampled_from([*SYMBOLS, "pi"])
    leaves = numbers | names

    def extend(inner):
        binary = st.tuples(inner, st.sampled_from(["+", "-", "*", "/"]), inner).map(
            lambda t: f"({t[0]} {t[1]} {t[2]})"
        )
        power = st.tuples(inner, st.sampled_from(["2", "3", "(1/2)", "-1"])).map(
            lambda t: f"({t[0]})**{t[1]}"
        )
        call = st.tuples(st.sampled_from(["sqrt", "sin", "cos", "atan", "abs"]), inner).map(
            lambda t: f"{t[0]}({t[1]})"
        )
        return binary | power | call | inner.map(lambda x: f"-{x}")

    return st.recursive(leaves, extend, max_leaves=8)


@settings(max_examples=300, deadline=None)
@given(_grammar_text(), st.booleans())
# Hypothesis found it: a constant that is 0 exactly, whose double is not (sin(pi) = 1.2e-16),
# at a domain's edge. It was refused; sympy reads 0.
@example("(-sin(pi))**(1/2)", False)
def test_what_the_grammar_accepts_is_what_sympy_reads(text, rational):
    # sympify is the oracle here only, on text the strategy built; the package never calls it.
    reference = sp.sympify(text, locals=SYMBOLS, rational=rational)
    try:
        ours = parse_expression(text, SYMBOLS, rational=rational)
    except ExpressionError as exc:
        # Refused only for a constant part that is not a finite real number (1/(2 - 2),
        # sqrt(-1)), or a whole that is not finite: sympy's reading says the same.
        if exc.part is None:  # sympy's infinities or NaN, or a number beyond a double
            beyond = reference.is_number and (
                reference.is_real is False or not math.isfinite(float(sp.re(reference)))
            )
            assert reference.has(sp.zoo, sp.nan, sp.oo, -sp.oo) or beyond, (text, exc)  # fmt: skip
        else:
            # The part is not finite: a division by a zero constant (of any numerator, a
            # parameter's too: zoo * (2 - m1)), or a constant that is not a finite real.
            bad = sp.sympify(exc.part, locals=SYMBOLS, rational=rational).evalf()
            assert bad.has(sp.zoo, sp.nan, sp.oo, -sp.oo) or (
                not bad.free_symbols and not (bad.is_real and bad.is_finite)), (text, exc)  # fmt: skip
        return
    assert sp.simplify(ours - reference) == 0, (text, ours, reference)


@pytest.mark.parametrize(
    ("text", "value"), [("(-sin(pi))**(1/2)", 0), ("sqrt(-cos(pi/2))", 0), ("abs(-sin(pi))", 0)]
)
def test_a_constant_at_a_domain_s_edge_is_its_exact_value(text, value):
    # Its double falls outside the domain (the root of -1.2e-16); the exact number is 0.
    assert parse_expression(text, SYMBOLS) == value


def test_a_divisor_that_is_zero_exactly_is_refused_though_its_double_is_not():
    with pytest.raises(ExpressionError, match=r"'m1 / sin\(pi\)': a division by zero"):
        parse_expression("m1 / sin(pi)", SYMBOLS)


@pytest.mark.parametrize(
    "text, part",
    [
        ("(__import__('os').system('touch PWNED')) * 0 + 0.2", "__import__('os').system"),
        ("(lambda: __import__('os').system('touch PWNED'))()", "lambda"),
        ("m1.__class__", "m1.__class__"),
        ("((2 - m1) / (2 - 2))", "(2 - m1) / (2 - 2)"),  # hypothesis found it: the division named
        ("[x for x in ().__class__.__bases__]", "["),
        ("l1[0]", "l1[0]"),
        ("'text'", "'text'"),
        ("l1 if l1 else l2", "l1 if l1 else l2"),
        ("l1 < l2", "l1 < l2"),
        ("eval('1')", "eval"),
        ("sqrt(x=1)", "sqrt(x=1)"),
        ("sqrt(*l1)", "sqrt(*l1)"),
        ("sqrt(l1, l2)", "sqrt(l1, l2)"),
        ("x + 1", "x"),
        ("sin", "sin"),
        ("1j", "1j"),
        ("True", "True"),
        ("0x10", "0x10"),
        ("l1^2", "l1^2"),
        ("l1 @ l2", "l1 @ l2"),
        ("l1 // 2", "l1 // 2"),
        ("f'{l1}'", "f'{l1}'"),
        ("l1; l2", None),
        ("", None),
    ],
)
def test_text_outside_the_grammar_is_refused_naming_the_part(text, part):
    with pytest.raises(ExpressionError) as info:
        parse_expression(text, SYMBOLS)
    if part is not None:
        assert info.value.part is not None and info.value.part.startswith(part)


@pytest.mark.parametrize(
    "text",
    [
        "9**9**9**9",
        "10**400",
        "2**17",
        "l1**l2",
        "l1**(2**5)",
        "((l1*1e300)**16)**16",
        "((((l1*99999999)**16)**16)**16)**16",
        "exp(exp(exp(9)))",
        "1e309",
        "9" * 400,
        "1/0",
        "l1/(l1-l1)",
        "log(0)",
        "sqrt(-1)",
        "(-8)**(1/3)",
        "asin(2)",
        "sqrt(" * 40 + "l1" + ")" * 40,
        "-" * 250 + "1",
        "+".join(["l1"] * 120),
        "l1 + " * 200 + "1",
    ],
)
def test_costly_or_unbounded_expressions_are_refused_at_once(text):
    start = time.perf_counter()
    with pytest.raises(ExpressionError):
        parse_expression(text, SYMBOLS, rational=True)
    assert time.perf_counter() - start < 1.0, text


@pytest.mark.parametrize(("text", "said"), [
    ("m1 / (l1 - l1)", "divides by zero (sympy reads it as zoo)"),
    ("(l1 - l1) / (l1 - l1)", "is undefined (such as 0/0 or 0 * infinity) (sympy reads it as nan)"),
])  # fmt: skip
def test_a_value_that_is_not_finite_is_said_in_words(text, said):
    with pytest.raises(ExpressionError) as caught:
        parse_expression(text, SYMBOLS)
    assert str(caught.value) == f"{said}: needs a finite value"


def test_the_bounds_are_what_the_docs_say():
    assert (MAX_LENGTH, MAX_DEPTH, MAX_EXPONENT) == (500, 32, 16)
    assert parse_expression("l1**16", SYMBOLS) == SYMBOLS["l1"] ** 16
    assert parse_expression("l1**-16", SYMBOLS) == SYMBOLS["l1"] ** -16
    with pytest.raises(ExpressionError, match="exponent of at most 16"):
        parse_expression("l1**17", SYMBOLS)
    with pytest.raises(ExpressionError, match="at most 500"):
        parse_expression("1+" * 250 + "1", SYMBOLS)


def test_literals_are_exact_where_asked():
    assert parse_expression("0.15", {}, rational=True) == sp.Rational(3, 20)
    assert parse_expression("1e-3", {}, rational=True) == sp.Rational(1, 1000)
    assert parse_expression("0.15", {}) == sp.Float("0.15")
    assert parse_expression("2/3", {}) == sp.Rational(2, 3)


def test_as_expression_refuses_text():
    assert as_expression(2) == sp.Integer(2) and as_expression(0.5) == sp.Float(0.5)
    with pytest.raises(TypeError, match="parse_expression"):
        as_expression("__import__('os')")


_FOUR_BAR = """
name = "tiny"
[parameters]
l = 0.3
m = 0.2
I = "m * l**2 / 12"
[[chains]]
name = "arm"
links = [{ name = "1", length = "l", com = "l / 2", mass = "m", inertia = "I", actuated = true }]
"""


@pytest.mark.parametrize(
    "old, new, key",
    [
        ('m = 0.2', '''m = "(__import__('os').system('touch PWNED')) * 0 + 0.2"''', "parameters.m"),
        ('mass = "m"', '''mass = "(__import__('os').system('touch PWNED')) * 0 + m"''',
         r"chains\[0\]\.links\[0\]\.mass"),
        ('com = "l / 2"', '''com = "(lambda: __import__('os').system('touch PWNED'))()"''',
         r"chains\[0\]\.links\[0\]\.com"),
        ('name = "arm"', '''name = "arm"\nbase_m = ["__import__('os').system('touch PWNED')", 0]''',
         r"chains\[0\]\.base_m\[0\]"),
        ('name = "tiny"', '''name = "tiny"\ngravity_m_s2 = [0, "__import__('os').system('touch PWNED')"]''',
         r"gravity_m_s2\[1\]"),
        ('m = 0.2', 'm = "9**9**9**9"', "parameters.m"),
        ('mass = "m"', 'mass = "9**9**9**9 * m"', r"chains\[0\]\.links\[0\]\.mass"),
    ],
)  # fmt: skip
def test_a_description_never_runs_its_text(tmp_path, monkeypatch, old, new, key):
    monkeypatch.chdir(tmp_path)
    assert old in _FOUR_BAR
    start = time.perf_counter()
    with pytest.raises(DescriptionError, match=f"^description: {key}: "):
        parse_description(_FOUR_BAR.replace(old, new, 1))
    assert time.perf_counter() - start < 1.0
    assert not (tmp_path / "PWNED").exists()


def test_a_parameter_may_not_take_a_name_of_the_grammar():
    with pytest.raises(DescriptionError, match=r"parameters\.pi: reserved name"):
        parse_description(_FOUR_BAR.replace("l = 0.3", "pi = 0.1\nl = 0.3"))


def test_the_built_in_descriptions_read_as_before():
    # The grammar gives the same expressions sympify gave: the derivations (and their cache
    # keys, and every report figure) are unchanged.
    from fivebar_smc.derivation.description_files import BUILTIN_FOLDER

    for path in sorted(BUILTIN_FOLDER.glob("*.toml")):
        description = parse_description(path.read_text())
        import tomllib

        table = tomllib.loads(path.read_text())
        symbols = {s.name: s for s in description.linkage.parameters}
        links = [lk for c in description.linkage.chains for lk in c.links]
        written = [lk for c in table["chains"] for lk in c["links"]]
        for link, raw in zip(links, written, strict=True):
            for field in ("length", "com", "mass", "inertia"):
                value = raw[field]
                expected = (
                    sp.sympify(value, locals=symbols, rational=True)
                    if isinstance(value, str)
                    else as_expression(value)
                )
                assert getattr(link, field) == expected, (path.name, field)


def test_parentheses_group_and_add_no_nesting_but_the_parser_has_a_limit_said_as_such():
    # The trial's cases: 40 parentheses around a name are one level (the 32 levels are of
    # operations and calls); 240 stop Python's parser, which was said as a syntax error.
    x = sp.Symbol("x")
    assert parse_expression("(" * 40 + "x" + ")" * 40, {"x": x}) == x
    with pytest.raises(ExpressionError, match=r"nested more than 32 deep"):
        parse_expression("-" * 40 + "x", {"x": x})
    with pytest.raises(ExpressionError, match=r"^parentheses nested deeper than the parser reads"):
        parse_expression("(" * 240 + "x" + ")" * 240, {"x": x})
