"""Parser, printer round trip and the parse-error catalogue (column, offending token, expectation)."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from spaceval.spec import (
    And,
    Eventually,
    FalseF,
    Implies,
    InRegion,
    Interval,
    Linear,
    Not,
    Or,
    STLSyntaxError,
    TrueF,
    Until,
    parse,
    to_text,
)

from .formula_strategies import formula_trees


def test_precedence_and_associativity() -> None:
    f = parse("F[0,1] in(A) & in(B) | in(C) -> in(D) -> in(E)")
    assert f == Implies(
        Or((And((Eventually(Interval(0, 1), InRegion("A")), InRegion("B"))), InRegion("C"))),
        Implies(InRegion("D"), InRegion("E")),
    )
    assert parse("in(A) & in(B) & in(C)") == And((InRegion("A"), InRegion("B"), InRegion("C")))
    assert parse("in(A) U[0,2] in(B) & in(C)") == And((Until(InRegion("A"), Interval(0, 2), InRegion("B")),
                                                      InRegion("C")))
    assert parse("!F[1,2] true") == Not(Eventually(Interval(1, 2), TrueF()))


def test_unicode_and_alternative_forms() -> None:
    a = parse("◇[20,25] in(A) ∧ □[0,5] ¬in(B) ∨ false")
    b = parse("F[20,25] in(A) && G[0,5] !in(B) || false")
    assert a == b
    assert parse("x ≥ 1 → y ≤ 2") == parse("x >= 1 => y <= 2")


def test_linear_predicates_are_normalised() -> None:
    assert parse("2*x - y >= 0.5") == Linear.make({"x": 2, "y": -1}, 0.5)
    assert parse("x <= 3") == Linear.make({"x": -1}, -3)
    assert parse("x + 1 >= y") == Linear.make({"x": 1, "y": -1}, -1)
    assert parse("3 < 2 yaw") == Linear.make({"yaw": 2}, 3)
    assert parse("vx >= 0.1") == Linear.make({"vx": 1}, 0.1)


def test_paper_formula_round_trips() -> None:
    text = "F[20,25] in(A) & F[0,37] in(B) & (G[50,55] in(C1) | G[50,55] in(C2))"
    f = parse(text)
    assert to_text(f) == text
    assert parse(to_text(f)) == f


names = st.sampled_from(["A", "B", "C1"])
dims = st.sampled_from(["x", "y", "yaw", "vx"])
nums = st.floats(-100, 100, allow_nan=False, allow_infinity=False)
ivals = st.tuples(st.floats(0, 50), st.floats(0, 50)).map(lambda p: Interval(min(p), max(p)))


def _lin(d: dict, b: float):
    return Linear.make(d, b) if any(v != 0 for v in d.values()) else Linear.make({"x": 1.0}, b)


atoms = st.one_of(
    names.map(InRegion), st.just(TrueF()), st.just(FalseF()),
    st.builds(_lin, st.dictionaries(dims, nums, min_size=1, max_size=3), nums),
)
trees = formula_trees(atoms, ivals, max_leaves=8)


@settings(max_examples=400, deadline=None)
@given(trees)
def test_print_parse_round_trip(f) -> None:
    assert parse(to_text(f)) == f


@pytest.mark.parametrize(
    ("text", "column", "fragment"),
    [
        ("", 1, "empty formula"),
        ("   ", 1, "empty formula"),
        ("(in(A) & in(B)", 1, "'(' is never closed"),
        ("in(A) & in(B))", 14, "')' without a matching '('"),
        ("F[5,2] in(A)", 2, "lower bound > upper bound"),
        ("F[-1,2] in(A)", 2, "negative bound"),
        ("F[0 2] in(A)", 5, "expected ',' between the interval bounds"),
        ("F in(A)", 3, "expected '[' after 'F'"),
        ("in(A) &", 8, "unexpected end of formula"),
        ("in(A) in(B)", 7, "unexpected 'in'"),
        ("speed >= 3", 1, "unknown dimension 'speed'"),
        ("x >= ", 6, "expected a number or a state dimension"),
        ("x $ 3", 3, "unexpected character '$'"),
        ("in(A) U[0,1] in(B) U[0,1] in(C)", 20, "not associative"),
        ("x + 3", 6, "expected a comparison operator"),
        ("3 >= 2", 6, "does not involve any state dimension"),
    ],
)
def test_parse_errors_name_column_token_and_expectation(text: str, column: int, fragment: str) -> None:
    with pytest.raises(STLSyntaxError) as ei:
        parse(text)
    assert ei.value.column == column, str(ei.value)
    assert fragment in str(ei.value)
    assert f"column {column}" in str(ei.value)


# --- input hygiene: finite numbers, nesting, regions and angles at their column ---------------------------------


@pytest.mark.parametrize(
    ("text", "column", "fragment"),
    [
        ("1e999*x >= 0", 1, "number '1e999' is not finite"),
        ("x >= 1e999", 6, "not finite"),
        ("F[0,1e999] x >= 0", 5, "not finite"),
        ("1e308*x + 1e308*x >= 0", 1, "comparison overflows"),
        ("x - 1e308 >= 1e308", 1, "comparison overflows"),
    ],
)
def test_non_finite_numbers_are_refused_at_their_column(text: str, column: int, fragment: str) -> None:
    with pytest.raises(STLSyntaxError) as ei:
        parse(text)
    assert ei.value.column == column and fragment in str(ei.value)


def test_linear_nodes_hold_finite_numbers_only_so_printing_parses_back() -> None:
    with pytest.raises(ValueError):
        Linear.make({"x": float("inf")}, 0.0)
    with pytest.raises(ValueError):
        Linear.make({"x": 1.0}, float("nan"))
    f = parse("1e300*x - 2.5e-300*y >= -1e308")
    assert parse(to_text(f)) == f


def test_unknown_region_and_angle_comparisons_are_reported_at_their_column() -> None:
    with pytest.raises(STLSyntaxError, match="unknown region 'Q' in in\\(Q\\) \\(defined: A, B\\)") as ei:
        parse("in(A) & F[0,1] in(Q)", regions={"A": 1, "B": 2})
    assert ei.value.column == 19
    assert parse("in(A)", regions=["A"]) == InRegion("A")
    for text, col in (("in(A) & yaw >= 1", 9), ("x + 2*pitch <= 0.5", 1)):
        with pytest.raises(STLSyntaxError, match="comparison on the angle") as ei:
            parse(text, wrapped={"roll", "pitch", "yaw"})
        assert ei.value.column == col
    assert parse("yaw >= 1") == Linear.make({"yaw": 1.0}, 1.0)  # not wrapped: an ordinary comparison
    assert parse("x + 0*yaw >= 1", wrapped={"yaw"}) == Linear.make({"x": 1.0}, 1.0)


def _nested(kind: str, k: int) -> str:
    return {"paren": "(" * k + "x >= 0" + ")" * k, "not": "!" * k + "x >= 0", "F": "F[0,1] " * k + "x >= 0",
            "implies": " -> ".join(["x >= 0"] * (k + 1)), "mixed": "(!G[0,1] " * k + "x >= 0" + ")" * k}[kind]


@pytest.mark.parametrize("kind", ["paren", "not", "F", "implies", "mixed"])
def test_nesting_limit_is_a_clear_error_never_a_recursion_error(kind: str) -> None:
    import numpy as np

    from spaceval.spec import Signal, critical, horizon, robustness
    from spaceval.spec.parser import MAX_NESTING
    from spaceval.spec.robustness import Evaluator

    levels = MAX_NESTING // 2 if kind == "mixed" else MAX_NESTING  # '!' and 'G' are two levels of the tree
    f = parse(_nested(kind, levels))  # at the limit: parses, prints back, evaluates, explains
    assert parse(to_text(f)) == f
    sig = Signal(np.arange(4.0), {"x": np.array([1.0, -1.0, 2.0, 0.5])}, interpolate=True)
    r = robustness(f, sig)
    c = critical(f, Evaluator(sig), 0)
    assert (-c.value if c.negated else c.value) == r[0]
    assert horizon(f) >= 0
    for k in (levels + 1, 5000):  # far past the recursion limit (1000 frames)
        with pytest.raises(STLSyntaxError, match=f"nested too deeply \\(more than {MAX_NESTING} levels of"):
            parse(_nested(kind, k))
