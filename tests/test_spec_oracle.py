"""The robustness semantics against an independent oracle: rtamt's discrete-time offline monitor.

Random formulas (every operator, nested) on random signals must agree with rtamt to 1e-9 over the
whole time series. rtamt's until requires the left operand on [t, τ) while the paper's eq. (2) takes
[t, τ]; we compare through the identity φ1 U_I φ2 (paper) = φ1 U_I (φ1 ∧ φ2) (rtamt).
"""

from __future__ import annotations

import logging
import warnings

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spaceval.spec import (
    Always,
    And,
    Eventually,
    Formula,
    Implies,
    Interval,
    Linear,
    Not,
    Or,
    Signal,
    Until,
    parse,
    robustness,
    to_text,
)

from .formula_strategies import formula_trees

rtamt = pytest.importorskip("rtamt")
logging.getLogger().setLevel(logging.ERROR)

DIMS = ("x", "y")


def to_rtamt(f: Formula) -> str:
    if isinstance(f, Linear):
        terms = " + ".join(f"{c!r}*{d}" for d, c in f.coefs)
        return f"({terms} >= {f.bound!r})"
    if isinstance(f, Not):
        return f"(not {to_rtamt(f.arg)})"
    if isinstance(f, And):
        return "(" + " and ".join(to_rtamt(a) for a in f.args) + ")"
    if isinstance(f, Or):
        return "(" + " or ".join(to_rtamt(a) for a in f.args) + ")"
    if isinstance(f, Implies):
        return f"({to_rtamt(f.lhs)} implies {to_rtamt(f.rhs)})"
    if isinstance(f, Eventually):
        return f"(eventually[{int(f.interval.lo)},{int(f.interval.hi)}] {to_rtamt(f.arg)})"
    if isinstance(f, Always):
        return f"(always[{int(f.interval.lo)},{int(f.interval.hi)}] {to_rtamt(f.arg)})"
    if isinstance(f, Until):
        a, b = to_rtamt(f.lhs), to_rtamt(f.rhs)
        return f"({a} until[{int(f.interval.lo)},{int(f.interval.hi)}] ({a} and {b}))"
    raise TypeError(f)


def rtamt_series(f: Formula, t: np.ndarray, sig: dict[str, np.ndarray]) -> np.ndarray:
    spec = rtamt.StlDiscreteTimeSpecification()
    for d in DIMS:
        spec.declare_var(d, "float")
    spec.declare_var("out", "float")
    spec.spec = f"out = {to_rtamt(f)}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec.parse()
        res = spec.evaluate({"time": t.tolist(), **{d: v.tolist() for d, v in sig.items()}})
    return np.array([v for _, v in res], dtype=float)


coef = st.floats(-3, 3, allow_nan=False).map(lambda v: round(v, 3))
intervals = st.tuples(st.integers(0, 4), st.integers(0, 4)).map(lambda ab: Interval(min(ab), max(ab)))


@st.composite
def linear(draw) -> Linear:
    coefs = {d: draw(coef) for d in draw(st.sets(st.sampled_from(DIMS), min_size=1))}
    if all(v == 0 for v in coefs.values()):
        coefs = {"x": 1.0}
    return Linear.make(coefs, draw(coef))


def formulas() -> st.SearchStrategy[Formula]:
    return formula_trees(linear(), intervals, max_leaves=6)


@settings(max_examples=550, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(f=formulas(), n=st.integers(2, 16), seed=st.integers(0, 2**31 - 1))
def test_random_formulas_agree_with_rtamt(f: Formula, n: int, seed: int) -> None:
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=float)
    sig = {d: np.round(rng.normal(0, 2, n), 3) for d in DIMS}
    ours = robustness(f, Signal(t, sig))
    theirs = rtamt_series(f, t, sig)
    assert ours.shape == theirs.shape
    both_inf = np.isinf(ours) & np.isinf(theirs) & (np.sign(ours) == np.sign(theirs))
    close = np.isclose(ours, theirs, rtol=0, atol=1e-9)
    assert np.all(both_inf | close), (to_text(f), ours, theirs)
    # every window ends on a sample here, so the interpolated semantics of recordings must agree exactly
    assert np.array_equal(robustness(f, Signal(t, sig, interpolate=True)), ours)


def test_until_differs_from_rtamt_left_open_definition() -> None:
    """The identity is needed: the paper's closed [t, τ] differs from rtamt's [t, τ) on this signal."""
    f = parse("x >= 0 U[1,1] y >= 0")
    t = np.arange(3.0)
    sig = {"x": np.array([1.0, -2.0, 0.0]), "y": np.array([0.0, 3.0, 0.0])}
    ours = robustness(f, Signal(t, sig))[0]
    assert ours == -2.0  # x must hold at τ = 1 too
    spec = rtamt.StlDiscreteTimeSpecification()
    spec.declare_var("x", "float")
    spec.declare_var("y", "float")
    spec.declare_var("out", "float")
    spec.spec = "out = (x >= 0) until[1,1] (y >= 0)"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        spec.parse()
        plain = spec.evaluate({"time": t.tolist(), **{k: v.tolist() for k, v in sig.items()}})[0][1]
    assert plain == 1.0  # rtamt ignores x at τ


def test_sampling_period_other_than_one() -> None:
    """Intervals are seconds: at 0.5 s sampling F[1,2] looks at samples 2..4 ahead."""
    t = np.arange(0, 5, 0.5)
    x = np.arange(t.size, dtype=float)
    r = robustness(parse("F[1,2] x >= 0"), Signal(t, {"x": x}))
    assert r[0] == 4.0 and r[1] == 5.0
    assert r[-1] == -np.inf
