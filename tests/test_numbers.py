"""The number parser (unit and property tests): bounded, and right when it answers.

Random arithmetic trees are checked against CPython's own float arithmetic
(the same expression written with float literals and ``eval``-ed with no
builtins, an independent evaluator); random and repeated text must give a
float or a ``ValueError``, nothing else, in bounded time.
"""

from __future__ import annotations

import contextlib
import math
import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from trajscale._numbers import (
    MAX_EXPRESSION_CHARS,
    MAX_EXPRESSION_DEPTH,
    parse_number,
)

NAMES = {"pi": math.pi, "e": math.e, "inf": math.inf}

leaf = st.one_of(
    st.integers(0, 10**6).map(str),
    st.floats(0, 1e300, allow_nan=False, allow_infinity=False).map(repr),
    st.sampled_from(["pi", "e", "inf", "0", "1", "2", "9", "64", "1e308"]),
)


def _combine(children):
    binary = st.tuples(children, st.sampled_from("+-*/") | st.just("**"), children)
    return st.one_of(
        binary.map(lambda t: f"({t[0]}){t[1]}({t[2]})"),
        children.map(lambda c: f"-({c})"),
        children.map(lambda c: f"+{c}"),
    )


trees = st.recursive(leaf, _combine, max_leaves=40)
#: Trees, and trees wrapped in up to 120 levels (past the depth bound, and
#: past the length bound).
expressions = st.one_of(
    trees,
    st.tuples(
        trees, st.sampled_from(["-(", "1+(", "2*(", "(1)/("]), st.integers(0, 120)
    ).map(lambda t: t[1] * t[2] + t[0] + ")" * t[2]),
)


def _depth(text: str) -> int:
    """Nodes on the longest root-to-leaf path of the expression."""
    import ast

    def depth(node) -> int:
        if isinstance(node, ast.BinOp):
            return 1 + max(depth(node.left), depth(node.right))
        if isinstance(node, ast.UnaryOp):
            return 1 + depth(node.operand)
        return 1

    return depth(ast.parse(text, mode="eval").body)


def reference(text: str) -> float | None:
    """CPython's float value of ``text``, or None where ours must refuse."""
    import ast

    tree = ast.parse(text, mode="eval")

    class Floats(ast.NodeTransformer):
        def visit_Constant(self, node):
            return ast.copy_location(ast.Constant(float(node.value)), node)

    tree = ast.fix_missing_locations(Floats().visit(tree))
    try:
        value = eval(compile(tree, "<ref>", "eval"), {"__builtins__": {}}, NAMES)
    except (OverflowError, ZeroDivisionError):
        return None
    return value


def _refusable(text: str) -> bool:
    """Whether some intermediate value is NaN, complex, or overflows."""
    import ast

    tree = ast.parse(text, mode="eval")
    bad = False

    def ev(node):
        nonlocal bad
        if isinstance(node, ast.Constant):
            return float(node.value)
        if isinstance(node, ast.Name):
            return NAMES[node.id]
        if isinstance(node, ast.UnaryOp):
            v = ev(node.operand)
            return -v if isinstance(node.op, ast.USub) else v
        a, b = ev(node.left), ev(node.right)
        op = type(node.op)
        try:
            out = {
                ast.Add: lambda: a + b,
                ast.Sub: lambda: a - b,
                ast.Mult: lambda: a * b,
                ast.Div: lambda: a / b,
                ast.Pow: lambda: a**b,
            }[op]()
        except (OverflowError, ZeroDivisionError):
            bad = True
            return math.nan
        if isinstance(out, complex) or out != out:
            bad = True
            return math.nan
        if math.isinf(out) and math.isfinite(a) and math.isfinite(b):
            bad = True
        return out

    ev(tree.body)
    return bad


@pytest.mark.slow
@settings(max_examples=600)
@given(text=expressions)
def test_expressions_match_float_arithmetic_or_are_refused(text):
    within = len(text) <= MAX_EXPRESSION_CHARS and _depth(text) <= MAX_EXPRESSION_DEPTH
    try:
        value = parse_number(text)
    except ValueError as exc:
        assert str(exc).startswith("expected a number"), exc
        assert not within or _refusable(text), text
        return
    assert within, text
    assert not _refusable(text), text
    expected = reference(text)
    assert isinstance(value, float)
    assert value == expected or (value != value and expected != expected), text


@pytest.mark.slow
@settings(max_examples=400)
@given(text=st.text(max_size=300))
def test_any_text_is_a_float_or_a_value_error(text):
    with contextlib.suppress(ValueError):
        assert isinstance(parse_number(text), float)


@settings(max_examples=60)
@given(
    unit=st.sampled_from(["1+", "(", "[", "-", "9**", "7", "((9**64)**64)*", "2*pi/"]),
    count=st.integers(1, 200_000),
)
def test_repeated_text_is_refused_or_parsed_at_once(unit, count):
    text = unit * count + ("1" if not unit[-1].isdigit() else "")
    start = time.perf_counter()
    with contextlib.suppress(ValueError):
        parse_number(text)
    assert time.perf_counter() - start < 1.0  # bounded: no hang, no recursion


@pytest.mark.parametrize(
    "text, reason",
    [
        ("(((((9**64)**64)**64)**64)**64)", "overflows"),
        ("1+" * 100_000 + "1", "characters"),
        ("[" * 100_000, "characters"),
        ("7" * 5000, "characters"),
        ("1e308*10", "overflows"),
        ("inf-inf", "NaN"),
        ("(-8)**(1/3)", "not a real number"),
        ("1/0", "division by zero"),
        ("-" * 100 + "1", "deep"),
    ],
)
def test_the_issue_expressions_say_why(text, reason):
    with pytest.raises(ValueError, match=reason):
        parse_number(text)


def test_integers_and_floats_pass_through():
    assert parse_number(3) == 3.0 and parse_number(-2.5) == -2.5
    assert parse_number(10**400) == math.inf  # the caller refuses non-finite
    assert parse_number("-inf") == -math.inf
    with pytest.raises(ValueError):
        parse_number(True)
    with pytest.raises(ValueError):
        parse_number([1.0])
