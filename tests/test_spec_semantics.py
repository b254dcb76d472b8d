"""Hand-worked robustness values for every operator, nested operators, regions and the critical path."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spaceval.spec import (
    Evaluator,
    Region,
    Signal,
    critical,
    horizon,
    parse,
    robustness,
    satisfied,
    scale_intervals,
)

T = np.arange(6.0)
X = np.array([0.0, 1.0, 3.0, -1.0, 2.0, 5.0])
Y = np.array([2.0, -1.0, 0.5, 4.0, -3.0, 0.0])
SIG = Signal(T, {"x": X, "y": Y})


def rho(text: str, sig: Signal = SIG, regions=None) -> np.ndarray:
    return robustness(parse(text), sig, regions)


def test_predicates_and_boolean_operators() -> None:
    np.testing.assert_array_equal(rho("x >= 1"), X - 1)
    np.testing.assert_array_equal(rho("x <= 1"), 1 - X)
    np.testing.assert_array_equal(rho("2*x - y >= 0.5"), 2 * X - Y - 0.5)
    np.testing.assert_array_equal(rho("!(x >= 1)"), 1 - X)
    np.testing.assert_array_equal(rho("x >= 0 & y >= 0"), np.minimum(X, Y))
    np.testing.assert_array_equal(rho("x >= 0 | y >= 0"), np.maximum(X, Y))
    np.testing.assert_array_equal(rho("x >= 0 -> y >= 0"), np.maximum(-X, Y))
    assert np.all(rho("true") == np.inf) and np.all(rho("false") == -np.inf)


def test_eventually_always_windows() -> None:
    # F[1,2] x>=0 at t=0 looks at t=1,2 -> max(1, 3) = 3; at t=3 -> max(2, 5); at t=4 -> 5 (truncated); t=5 empty
    np.testing.assert_array_equal(rho("F[1,2] x >= 0"), [3, 3, 2, 5, 5, -np.inf])
    np.testing.assert_array_equal(rho("G[0,2] x >= 0"), [0, -1, -1, -1, 2, 5])
    np.testing.assert_array_equal(rho("G[0,0] x >= 0"), X)


def test_until_uses_closed_interval_for_left_operand() -> None:
    # x>=0 U[1,3] y>=1 at t=0: τ=1: min(y1=-1, min x0..x1=0) = -1; τ=2: min(-0.5, 0) = -0.5; τ=3: min(3, -1) = -1
    r = rho("x >= 0 U[1,3] y >= 1")
    assert r[0] == -0.5
    # at t=1: τ ∈ {2,3,4}: τ=2: min(-0.5, min(1,3)) = -0.5; τ=3: min(3, -1) = -1; τ=4: min(-4, -1) = -4
    assert r[1] == -0.5
    # U[0,0] is just min(φ1, φ2) at t
    np.testing.assert_array_equal(rho("x >= 0 U[0,0] y >= 0"), np.minimum(X, Y))


def test_nested_temporal_operators() -> None:
    # x-2 = [-2,-1,1,-3,0,3]; F[0,1] of it = [-1,1,1,0,3,3]; G[0,1] of that = [-1,1,0,0,3,3]
    np.testing.assert_array_equal(rho("G[0,1] F[0,1] x >= 2"), [-1, 1, 0, 0, 3, 3])
    r = rho("F[0,2] (x >= 0 U[0,1] y >= 0)")
    inner = rho("x >= 0 U[0,1] y >= 0")
    assert r[0] == max(inner[0:3])


def test_region_robustness_is_min_face_margin() -> None:
    A = Region("A", ("x", "y"), (1.0, 0.0), (2.0, 1.0))
    r = rho("in(A)", regions={"A": A})
    expected = np.minimum(1.0 - np.abs(X - 1.0), 0.5 - np.abs(Y))
    np.testing.assert_allclose(r, expected, atol=1e-15)
    # outside: negative; the not-in margin is the largest face violation
    np.testing.assert_allclose(rho("!in(A)", regions={"A": A}), -expected, atol=1e-15)


def test_region_on_angles_wraps_on_the_circle() -> None:
    R = Region("R", ("yaw",), (math.pi,), (math.pi / 4,))
    assert R.wrap == (True,)
    sig = Signal(np.arange(3.0), {"yaw": np.array([math.pi, -math.pi + 0.1, 3 * math.pi])})
    r = robustness(parse("in(R)"), sig, {"R": R})
    np.testing.assert_allclose(r, [math.pi / 8, math.pi / 8 - 0.1, math.pi / 8], atol=1e-12)
    no_wrap = Region("R", ("yaw",), (math.pi,), (math.pi / 4,), wrap=(False,))
    r2 = robustness(parse("in(R)"), sig, {"R": no_wrap})
    assert r2[1] < -5


def test_planar_region_half_width_caps_rho() -> None:
    X0 = Region("X0", ("x", "y", "yaw"), (1.5, 0.0, 0.0), (0.5, 0.5, math.pi / 4))
    sig = Signal(np.array([0.0]), {"x": np.array([1.5]), "y": np.array([0.0]), "yaw": np.array([0.0])})
    assert robustness(parse("in(X0)"), sig, {"X0": X0})[0] == 0.25


def test_non_uniform_sampling() -> None:
    t = np.array([0.0, 0.3, 1.0, 1.1, 2.5, 4.0])
    x = np.array([5.0, 1.0, 2.0, -3.0, 4.0, 0.0])
    r = robustness(parse("G[1,2.5] x >= 0"), Signal(t, {"x": x}))
    # t=0: samples in [1, 2.5] -> 2, -3, 4 -> -3 ; t=0.3: [1.3, 2.8] -> 4 ; t=1: [2, 3.5] -> 4
    assert r[0] == -3 and r[1] == 4 and r[2] == 4
    # against a direct per-sample evaluation
    for k in range(t.size):
        w = x[(t >= t[k] + 1 - 1e-12) & (t <= t[k] + 2.5 + 1e-12)]
        assert r[k] == (w.min() if w.size else np.inf)


def test_satisfaction_and_horizon_and_scaling() -> None:
    f = parse("F[20,25] x >= 0 & G[0,37] (y >= 0 U[1,2] x >= 1)")
    assert horizon(f) == 39
    g = scale_intervals(f, 0.5)
    assert horizon(g) == 19.5
    assert str(g) == "F[10,12.5] (x >= 0) & G[0,18.5] ((y >= 0) U[0.5,1] (x >= 1))"
    assert satisfied(parse("x >= -5"), SIG) and not satisfied(parse("x >= 0.5"), SIG)
    with pytest.raises(ValueError):
        scale_intervals(f, 0.0)


def test_critical_points_to_the_deciding_predicate_and_time() -> None:
    A = Region("A", ("x", "y"), (3.0, 0.5), (1.0, 1.0))
    f = parse("F[0,5] in(A) & G[0,5] x >= -2")
    ev = Evaluator(SIG, {"A": A})
    c = critical(f, ev)
    assert c.value == ev.rho(f)[0]
    assert c.formula == "in(A)" and c.time == 2.0  # x=3, y=0.5 is the centre: margin 0.5
    assert c.face is not None
    g = parse("F[0,5] x >= -10 & G[0,5] x >= -2")
    c2 = critical(g, Evaluator(SIG))
    assert c2.formula == "x >= -2" and c2.time == 3.0 and c2.value == 1.0


def test_dense_signal_equals_brute_force() -> None:
    rng = np.random.default_rng(3)
    n = 400
    t = np.cumsum(rng.uniform(0.01, 0.2, n))
    x = rng.normal(size=n)
    y = rng.normal(size=n)
    sig = Signal(t, {"x": x, "y": y})
    r = robustness(parse("x >= 0 U[0.5,2] y >= 0.5"), sig)
    for k in range(0, n, 7):
        best = -np.inf
        for j in range(k, n):
            if t[j] > t[k] + 2 + 1e-9:
                break
            if t[j] >= t[k] + 0.5 - 1e-9:
                best = max(best, min(y[j] - 0.5, x[k : j + 1].min()))
        assert r[k] == best


def test_widen_for_knots_widens_always_windows_outward_with_polarity() -> None:
    from spaceval.spec.formula import widen_for_knots

    f = parse("G[50,55] in(C) & F[20,25] in(A) & !F[1,2] in(B) & (in(A) -> G[0.5,1] in(B))")
    w = widen_for_knots(f, 1.5)
    assert str(w) == ("G[49.5,55.5] in(C) & F[20,25] in(A) & !F[0,3] in(B) & (in(A) -> G[0,1.5] in(B))")
    # windows already on the grid do not move, and the result never looks before t
    assert str(widen_for_knots(parse("G[3,6] in(A)"), 1.5)) == "G[3,6] in(A)"
    assert str(widen_for_knots(parse("G[75,75] in(A)"), 1.5)) == "G[75,75] in(A)"


def test_widened_plan_holds_between_knots_for_convex_predicates() -> None:
    """Knots satisfying the widened G keep the straight segments between them inside a box region."""
    from spaceval.spec.formula import widen_for_knots

    A = Region("A", ("x",), (1.0,), (1.0,))
    knots = np.arange(0.0, 10.01, 1.5)
    # a knot trajectory that is in A exactly on the widened window's knots [3, 7.5] and far outside elsewhere
    x = np.where((knots >= 3 - 1e-9) & (knots <= 7.5 + 1e-9), 1.0, 5.0)
    phi = parse("G[4,7] in(A)")
    dense_t = np.union1d(np.arange(0, 10.01, 0.01), knots)
    dense = Signal(dense_t, {"x": np.interp(dense_t, knots, x)})
    rho_knots_widened = robustness(widen_for_knots(phi, 1.5), Signal(knots, {"x": x}), {"A": A})[0]
    rho_dense = robustness(phi, dense, {"A": A})[0]
    assert rho_knots_widened == pytest.approx(0.5)
    assert rho_dense >= rho_knots_widened - 1e-12
    # without widening the knots in [4, 7] (4.5, 6) are not enough: the segment from 3 to 4.5 is outside at 4 s
    x_narrow = np.where((knots >= 4 - 1e-9) & (knots <= 7 + 1e-9), 1.0, 5.0)
    assert robustness(phi, Signal(knots, {"x": x_narrow}), {"A": A})[0] == pytest.approx(0.5)
    assert robustness(phi, Signal(dense_t, {"x": np.interp(dense_t, knots, x_narrow)}), {"A": A})[0] < 0
