"""STL on recordings: exact windows at any clock origin, interpolated window ends, three-valued satisfaction and a
critical sub-formula that attains ρ.

The interpolated semantics is checked against a naive, point-by-point evaluator of its definition (docs/stl.md,
"Recorded signals"), written here independently of the vectorised one; identities (shift invariance,
U[0,0] = ∧, G = ¬F¬) are checked on uneven and epoch-scale samples in both semantics. The discrete semantics
keeps its rtamt oracle (tests/test_spec_oracle.py).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spaceval.errors import SpacevalError
from spaceval.spec import (
    BOUNDARY,
    SATISFIED,
    VIOLATED,
    Always,
    And,
    Evaluator,
    Eventually,
    FalseF,
    Formula,
    Implies,
    InRegion,
    Interval,
    Linear,
    Not,
    Or,
    Region,
    Signal,
    TrueF,
    Until,
    assess,
    critical,
    parse,
    robustness,
    satisfaction,
    satisfied,
    to_text,
)
from spaceval.trajectory import read_trajectory

from .formula_strategies import formula_trees

EPOCH = 1.7e9
DIMS = ("x", "y")
REGIONS = {"A": Region("A", ("x", "y"), (0.5, 0.0), (2.0, 3.0)), "B": Region("B", ("x",), (-1.0,), (1.5,))}

# --- strategies: dyadic times and bounds, so that t + 1.7e9 and every window end are exact floats ------------

dyadic = st.integers(0, 12).map(lambda k: k / 4)  # interval bounds 0 .. 3 s in quarter seconds
intervals = st.tuples(dyadic, dyadic).map(lambda ab: Interval(min(ab), max(ab)))
points = dyadic.map(lambda a: Interval(a, a))


@st.composite
def linear(draw) -> Formula:
    coefs = {d: draw(st.integers(-3, 3)) / 2 for d in draw(st.sets(st.sampled_from(DIMS), min_size=1))}
    if all(v == 0 for v in coefs.values()):
        coefs = {"x": 1.0}
    return Linear.make(coefs, draw(st.integers(-4, 4)) / 4)


leaves = st.one_of(linear(), linear(), st.sampled_from([InRegion("A"), InRegion("B"), TrueF(), FalseF()]))


def formulas() -> st.SearchStrategy[Formula]:
    iv = st.one_of(intervals, points)
    return formula_trees(leaves, iv, max_leaves=5)


@st.composite
def uneven(draw) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    n = draw(st.integers(1, 8))
    steps = draw(st.lists(st.integers(1, 12), min_size=n - 1, max_size=n - 1))  # gaps 1/8 .. 1.5 s
    tau = np.concatenate([[0.0], np.cumsum(np.array(steps, float) / 8)])
    vals = {d: np.array(draw(st.lists(st.integers(-300, 300), min_size=n, max_size=n)), float) / 100 for d in DIMS}
    return tau, vals


# --- a naive evaluator of the stated semantics ---------------------------------------------------------------


def naive(f: Formula, tau: np.ndarray, vals: dict[str, np.ndarray], p: float, interp: bool) -> float:
    memo: dict[tuple[Formula, float], float] = {}

    def state(d: str, q: float) -> float:
        return float(np.interp(q, tau, vals[d]))

    def window(q: float, iv: Interval) -> list[float]:
        inside = [float(s) for s in tau if q + iv.lo <= s <= q + iv.hi]
        if not interp:
            return inside
        ends = [e for e in (q + iv.lo, q + iv.hi) if e <= tau[-1]]
        return ends[:1] + inside + ends[1:]

    def rho(g: Formula, q: float) -> float:
        key = (g, q)
        if key in memo:
            return memo[key]
        if isinstance(g, TrueF):
            v = math.inf
        elif isinstance(g, FalseF):
            v = -math.inf
        elif isinstance(g, Linear):
            v = sum(c * state(d, q) for d, c in g.coefs) - g.bound
        elif isinstance(g, InRegion):
            r = REGIONS[g.region]
            v = min(w / 2 - abs(state(d, q) - c) for d, c, w in zip(r.dims, r.center, r.widths, strict=True))
        elif isinstance(g, Not):
            v = -rho(g.arg, q)
        elif isinstance(g, And):
            v = min(rho(a, q) for a in g.args)
        elif isinstance(g, Or):
            v = max(rho(a, q) for a in g.args)
        elif isinstance(g, Implies):
            v = max(-rho(g.lhs, q), rho(g.rhs, q))
        elif isinstance(g, Eventually):
            v = max((rho(g.arg, s) for s in window(q, g.interval)), default=-math.inf)
        elif isinstance(g, Always):
            v = min((rho(g.arg, s) for s in window(q, g.interval)), default=math.inf)
        elif isinstance(g, Until):
            before = [float(s) for s in tau if q <= s < q + g.interval.lo]
            if interp:
                before = [q, *before]
            pts = window(q, g.interval)
            v = -math.inf
            for i, s in enumerate(pts):
                m = min(rho(g.lhs, r) for r in before + pts[: i + 1])
                v = max(v, min(rho(g.rhs, s), m))
        else:
            raise TypeError(g)
        memo[key] = v
        return v

    return rho(f, p)


def same(a: np.ndarray, b: np.ndarray, atol: float = 0.0) -> bool:
    a, b = np.asarray(a, float), np.asarray(b, float)
    inf = np.isinf(a) | np.isinf(b)
    with np.errstate(invalid="ignore"):
        return bool(np.all(np.where(inf, a == b, np.abs(a - b) <= atol)))


SETTINGS = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@SETTINGS
@given(f=formulas(), sig=uneven(), interp=st.booleans())
def test_vectorised_semantics_equal_the_naive_definition(f: Formula, sig, interp: bool) -> None:
    tau, vals = sig
    ours = robustness(f, Signal(tau, vals, interpolate=interp), REGIONS)
    theirs = np.array([naive(f, tau, vals, float(p), interp) for p in tau])
    assert same(ours, theirs, atol=1e-9), (to_text(f), ours, theirs)


@SETTINGS
@given(f=formulas(), sig=uneven(), interp=st.booleans(), at=st.integers(0, 40))
def test_value_between_samples_equals_the_naive_definition(f: Formula, sig, interp: bool, at: int) -> None:
    tau, vals = sig
    s = Signal(tau, vals, interpolate=True)
    p = min(at / 16, float(tau[-1]))
    assert same([Evaluator(s, REGIONS).value(f, p)], [naive(f, tau, vals, p, True)], atol=1e-9)


@SETTINGS
@given(f=formulas(), sig=uneven(), interp=st.booleans())
def test_shift_to_epoch_scale_changes_nothing(f: Formula, sig, interp: bool) -> None:
    tau, vals = sig
    a = Evaluator(Signal(tau, vals, interpolate=interp), REGIONS)
    b = Evaluator(Signal(EPOCH + tau, vals, interpolate=interp), REGIONS)
    assert np.array_equal(a.rho(f), b.rho(f))  # bitwise, ±inf included
    for k in range(tau.size):
        ca, cb = critical(f, a, k), critical(f, b, k)
        assert (ca.formula, ca.value, ca.offset, ca.path, ca.negated) == (cb.formula, cb.value, cb.offset, cb.path,
                                                                          cb.negated)
        assert cb.time == EPOCH + tau[k] or cb.time == pytest.approx(EPOCH + ca.offset, abs=1e-6)


@SETTINGS
@given(f=formulas(), g=formulas(), iv=st.one_of(intervals, points), sig=uneven(), interp=st.booleans(),
       t0=st.sampled_from([0.0, 1216.0, EPOCH]))
def test_identities_until_point_and_always_not_eventually_not(f, g, iv, sig, interp, t0) -> None:
    tau, vals = sig
    s = Signal(t0 + tau, vals, interpolate=interp)
    assert np.array_equal(robustness(Until(f, Interval(0, 0), g), s, REGIONS), robustness(And((f, g)), s, REGIONS))
    assert np.array_equal(robustness(Always(iv, f), s, REGIONS), robustness(Not(Eventually(iv, Not(f))), s, REGIONS))
    assert np.array_equal(robustness(Eventually(iv, f), s, REGIONS), robustness(Not(Always(iv, Not(f))), s, REGIONS))


@SETTINGS
@given(f=formulas(), sig=uneven(), interp=st.booleans(), at=st.integers(0, 40))
def test_critical_attains_rho_and_re_evaluates(f: Formula, sig, interp: bool, at: int) -> None:
    tau, vals = sig
    s = Signal(tau, vals, interpolate=interp)
    ev = Evaluator(s, REGIONS)
    offsets = [float(p) for p in tau] + ([min(at / 16, float(tau[-1]))] if interp else [])
    for p in offsets:
        rho = ev.value(f, p)
        c = critical(f, ev, offset=p)
        assert (-c.value if c.negated else c.value) == rho, (to_text(f), p, c)
        # the leaf (or the operator with an empty window) re-evaluated alone, on a fresh evaluator
        leaf = parse(c.formula)
        assert Evaluator(s, REGIONS).value(leaf, c.offset) == c.value
        if c.face == "empty time window":
            assert math.isinf(c.value)


def test_issue_examples_at_epoch_scale() -> None:
    A = {"A": Region("A", ("x",), (0.0,), (2.0,)), "B": Region("B", ("x",), (3.0,), (2.0,))}
    for interp in (False, True):
        for t0 in (0.0, 1700000000.0):
            two = Signal(t0 + np.array([0.0, 0.5]), {"x": np.zeros(2)}, interpolate=interp)
            assert robustness(parse("F[1,1] in(A)"), two, A)[0] == -np.inf  # no signal at t0 + 1
            out = Signal(t0 + np.array([0.0, 1.5]), {"x": np.array([0.0, 5.0])}, interpolate=interp)
            assert robustness(parse("G[0,0] in(A)"), out, A)[0] == 1.0
            five = Signal(t0 + np.array([0, 0.75, 1.25, 2.25, 3.0]), {"x": np.array([0, 1, 2.5, 3, 0.5])},
                          interpolate=interp)
            f = parse("F[0,3] (in(A) U[0,1] in(B))")
            ev = Evaluator(five, A)
            c = critical(f, ev)
            assert c.value == ev.rho(f)[0]
            f = parse("false U[0,1] in(A)")
            c = critical(f, Evaluator(five, A))
            assert c.formula == "false" and c.value == -np.inf


def test_windows_are_exact_near_t_1216_and_on_decimal_knots() -> None:
    # a sample 1 µs later is not part of a point window
    s = Signal(np.array([1216.0, 1216.000001]), {"x": np.array([1.0, -1.0])})
    assert robustness(parse("G[0,0] x >= 0"), s)[0] == 1.0
    assert robustness(parse("F[0,0.0000005] x <= 0"), s)[0] == -1.0
    # knots k·0.1 against bounds written in decimal: 3·0.1 != 0.3 in binary, the guard of a few ulp absorbs it
    knots = Signal(np.arange(11) * 0.1, {"x": np.arange(11.0)})
    assert robustness(parse("F[0.3,0.3] x >= 0"), knots)[0] == 3.0
    assert robustness(parse("G[0.7,0.7] x >= 0"), knots)[0] == 7.0


def test_point_interval_between_samples_of_an_uneven_log() -> None:
    """F[t_f,t_f] in(Xf) on a log with no sample at t_f: interpolated, it sees the robot sitting in Xf."""
    Xf = {"Xf": Region("Xf", ("x",), (4.0,), (0.5,))}
    rng = np.random.default_rng(1)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(1 / 150, 1 / 90, 12000))])  # uneven ~120 Hz
    t = t[t < 80]
    assert not np.any(np.isclose(t, 75.0, rtol=0, atol=1e-6))
    x = np.where(t < 70, 1.0, 4.0) + 0.01 * np.sin(t)
    f = parse("F[75,75] in(Xf)")
    rec = Signal(t, {"x": x}, interpolate=True)
    k = int(np.searchsorted(t, 75.0))
    expected = 0.25 - abs(np.interp(75.0, t, x) - 4.0)
    assert robustness(f, rec, Xf)[0] == pytest.approx(expected, abs=1e-12)
    assert robustness(f, Signal(t, {"x": x}), Xf)[0] == -np.inf  # the sample semantics see no sample
    assert t[k - 1] < 75 < t[k] and expected > 0.2


def test_three_valued_satisfaction_at_the_boundary() -> None:
    s = Signal(np.arange(3.0), {"x": np.array([1.0, 2.0, 0.0])})
    assert satisfaction(0.25) == SATISFIED and satisfaction(-1e-300) == VIOLATED and satisfaction(0.0) == BOUNDARY
    assert satisfaction(-0.0) == BOUNDARY and satisfaction(np.inf) == SATISFIED
    for text in ("x >= 1", "!(x >= 1)", "x <= 1"):
        assert satisfaction(robustness(parse(text), s)[0]) == BOUNDARY
        assert not satisfied(parse(text), s)  # never φ and ¬φ at once
    a = assess(parse("F[0,2] x >= 2"), s)
    assert a.satisfaction == BOUNDARY and a.rho == 0.0 and not a.satisfied
    assert assess(parse("F[0,2] x >= 1.5"), s).satisfied
    with pytest.raises(SpacevalError):
        satisfaction(float("nan"))


def test_verdict_carries_the_boundary() -> None:
    from spaceval.validation.metrics import disturbance_check, verdict

    inside = disturbance_check(np.arange(3.0), np.zeros((3, 6)), np.ones(6), 1.0)
    outside = disturbance_check(np.arange(3.0), np.full((3, 6), 2.0), np.ones(6), 1.0)
    assert verdict(SATISFIED, inside) == "PASS" and verdict(True, inside) == "PASS"
    assert verdict(BOUNDARY, inside) == "UNDECIDED"
    assert verdict(VIOLATED, inside) == "FAIL" and verdict(BOUNDARY, outside) == "FAIL"
    assert verdict(satisfaction(0.0), inside) == "UNDECIDED"


def test_evaluation_time_inside_the_span_only() -> None:
    s = Signal(EPOCH + np.array([0.0, 1.0, 2.5]), {"x": np.array([0.0, 1.0, 4.0])}, interpolate=True)
    ev = Evaluator(s, {})
    assert ev.value(parse("x >= 0"), s.offset_of("1700000001.75")) == pytest.approx(2.5)
    assert ev.value(parse("x >= 0"), s.offset_of(EPOCH + 1.0)) == 1.0
    with pytest.raises(SpacevalError, match="outside the signal"):
        ev.value(parse("x >= 0"), 3.0)
    with pytest.raises(SpacevalError, match="no sample at"):
        Evaluator(Signal(s.t, s.values), {}).value(parse("x >= 0"), 0.5)


def test_angles_are_interpolated_the_short_way() -> None:
    s = Signal(np.array([0.0, 1.0]), {"yaw": np.array([3.0, -3.0])}, interpolate=True)
    R = {"R": Region("R", ("yaw",), (math.pi,), (0.5,))}
    # half way the yaw is ±π (the short way through π), the centre of R: margin 0.25
    assert Evaluator(s, R).value(parse("in(R)"), 0.5) == pytest.approx(0.25, abs=1e-12)


def test_raw_angles_are_interpolated_linearly_like_positions() -> None:
    """With ``wrap_angles: false`` (comparisons on the raw value) an angle is interpolated as a position is: a
    step 3.0 -> -3.0 passes through 0, not through π, so G over a linear predicate is attained at the samples
    (checked against a dense evaluation of the same piecewise-linear signal) and a point window is continuous in
    the sample times (moving the second sample by 1 µs moves the value by ~1 µs·6 rad/s, it does not flip)."""
    yaw = np.array([3.0, -3.0])
    s = Signal(np.array([0.0, 1.0]), {"yaw": yaw}, interpolate=True)
    g = robustness(parse("G[0,1] yaw <= 3.1", ("yaw",)), s)[0]
    dense = np.linspace(0.0, 1.0, 100001)
    assert g == pytest.approx(float(np.min(3.1 - np.interp(dense, [0.0, 1.0], yaw))), abs=1e-12)
    f = parse("F[1,1] yaw <= 3.1", ("yaw",))
    moved = Signal(np.array([0.0, 1.0 + 1e-6]), {"yaw": yaw}, interpolate=True)
    assert robustness(f, s)[0] == pytest.approx(6.1, abs=1e-12)
    assert robustness(f, moved)[0] == pytest.approx(6.1 - 6e-6, abs=1e-9)
    # half way the raw yaw is 0, not ±π
    assert Evaluator(s, {}).value(parse("yaw <= 0.5", ("yaw",)), 0.5) == pytest.approx(0.5, abs=1e-12)
    # a region compared on the circle (wrap) still takes the short way on the same samples
    R = {"R": Region("R", ("yaw",), (0.0,), (1.0,))}
    assert Evaluator(s, R).value(parse("in(R)", ("yaw",), regions=R), 0.5) == pytest.approx(0.5 - math.pi, abs=1e-12)
    # the same region with wrap off compares raw values: half way the raw yaw is 0, the centre
    Rr = {"R": Region("R", ("yaw",), (0.0,), (1.0,), wrap=(False,))}
    assert Evaluator(s, Rr).value(parse("in(R)", ("yaw",), regions=Rr), 0.5) == pytest.approx(0.5, abs=1e-12)


def test_epoch_csv_and_zero_based_csv_give_identical_signals(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    ns = np.cumsum(rng.integers(7_000_000, 10_000_000, 400))  # nanoseconds, uneven ~120 Hz
    x = np.round(np.sin(ns * 1e-9), 6)
    for name, sec0 in (("zero.csv", 0), ("epoch.csv", 1_700_000_000)):
        rows = [f"{sec0 + n // 10**9}.{n % 10**9:09d},{float(v)!r},0" for n, v in zip(ns.tolist(), x, strict=True)]
        (tmp_path / name).write_text("t,x,y\n" + "\n".join(rows) + "\n")
    a = read_trajectory(tmp_path / "zero.csv")
    b = read_trajectory(tmp_path / "epoch.csv")
    assert np.array_equal(a.t, b.t) and a.interpolate and b.interpolate
    assert b.origin - a.origin == 1_700_000_000
    f = parse("F[0,1.234567] x >= 0.5 & G[0.5,0.5] x >= -1 & (x >= 0 U[0.1,2] x >= 0.9)")
    assert np.array_equal(robustness(f, a), robustness(f, b))
