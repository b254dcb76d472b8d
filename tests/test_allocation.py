"""Thruster allocation: exact for feasible wrenches, saturating (and saying so) otherwise."""

from __future__ import annotations

import numpy as np
import pytest

from spaceval.control.allocation import ThrusterAllocator
from spaceval.platforms import load_platform

NAMES = ["atmos", "cubesat", "bluerov2_heavy"]


@pytest.mark.parametrize("name", NAMES)
def test_feasible_wrenches_met_exactly(name: str) -> None:
    p = load_platform(name)
    al = ThrusterAllocator.from_platform(p)
    rng = np.random.default_rng(3)
    lo, hi = p.thrusters.min, p.thrusters.max
    ax = list(p.wrench_axes)
    for _ in range(150):
        mu = rng.uniform(lo, hi)
        if rng.random() < 0.3:  # push some onto the boundary
            mu = np.where(rng.random(mu.size) < 0.5, lo, hi)
        w = p.G @ mu
        r = al.allocate(w)
        assert not r.saturated
        assert np.all(r.forces >= lo - 1e-12) and np.all(r.forces <= hi + 1e-12)
        assert np.allclose(r.achieved, p.G @ r.forces, atol=0, rtol=0)
        assert np.max(np.abs(r.achieved[ax] - w[ax])) <= 1e-9


@pytest.mark.parametrize("name", NAMES)
def test_min_norm_not_beaten_by_the_generating_forces(name: str) -> None:
    p = load_platform(name)
    al = ThrusterAllocator.from_platform(p)
    rng = np.random.default_rng(5)
    for _ in range(50):
        mu = rng.uniform(p.thrusters.min, p.thrusters.max)
        r = al.allocate(p.G @ mu)
        assert np.linalg.norm(r.forces) <= np.linalg.norm(mu) + 1e-9


@pytest.mark.parametrize("name", NAMES)
def test_infeasible_wrenches_saturate(name: str) -> None:
    p = load_platform(name)
    al = ThrusterAllocator.from_platform(p)
    rng = np.random.default_rng(4)
    lo, hi = p.thrusters.min, p.thrusters.max
    ax = list(p.wrench_axes)
    n_sat = 0
    for _ in range(60):
        w = p.G @ rng.uniform(lo, hi) * 4.0
        r = al.allocate(w)
        assert np.all(r.forces >= lo - 1e-12) and np.all(r.forces <= hi + 1e-12)
        assert np.allclose(r.achieved, p.G @ r.forces)
        assert r.saturated == (not al.is_feasible(w))
        if r.saturated:
            n_sat += 1
            assert np.linalg.norm(r.error[ax]) > 0
            # the saturated result is not worse (weighted L1) than simply clipping the pseudo-inverse
            mu_clip = np.clip(np.linalg.pinv(p.G[ax]) @ w[ax], lo, hi)
            assert np.abs(r.error[ax]).sum() <= np.abs(p.G[ax] @ mu_clip - w[ax]).sum() + 1e-7
    assert n_sat > 30


def test_single_axis_saturation_value() -> None:
    p = load_platform("atmos")
    al = ThrusterAllocator.from_platform(p)
    r = al.allocate(np.array([5.0, 0, 0, 0, 0, 0]))
    assert r.saturated
    assert r.achieved[0] == pytest.approx(2 * 0.7167, abs=1e-7)
    assert abs(r.achieved[1]) < 1e-7 and abs(r.achieved[5]) < 1e-7


def test_planar_ignores_uncontrolled_axes() -> None:
    p = load_platform("atmos")
    al = ThrusterAllocator.from_platform(p)
    r = al.allocate(np.array([0.5, -0.3, 7.0, 1.0, 1.0, 0.1]))
    assert not r.saturated
    assert np.allclose(r.achieved[[0, 1, 5]], [0.5, -0.3, 0.1], atol=1e-12)


def test_fast_enough_for_a_plant_loop() -> None:
    import time

    p = load_platform("bluerov2_heavy")
    al = ThrusterAllocator.from_platform(p)
    rng = np.random.default_rng(0)
    W = [p.G @ rng.uniform(p.thrusters.min, p.thrusters.max) for _ in range(200)]
    al.allocate(W[0])
    t = time.perf_counter()
    for w in W:
        al.allocate(w)
    per_call = (time.perf_counter() - t) / len(W)
    assert per_call < 5e-3  # loose; real numbers in benchmarks/bench_envelope.py


@pytest.mark.parametrize("name", NAMES)
def test_fast_path_equals_the_python_newton_method(name: str) -> None:
    """The fast path (one compiled call: the unconstrained solution and the first full Newton step from the warm
    start; NumPy full steps after it) against the line-searched Python-float method, on a command sequence that
    varies slowly (warm starts), jumps, and saturates now and then."""
    p = load_platform(name)
    fast, slow = ThrusterAllocator.from_platform(p), ThrusterAllocator.from_platform(p, fast=False)
    rng = np.random.default_rng(11)
    lo, hi = p.thrusters.min, p.thrusters.max
    mu = rng.uniform(lo, hi)
    methods = set()
    for i in range(300):
        mu = np.clip(mu + 0.05 * (hi - lo) * rng.standard_normal(mu.size), lo, hi)
        w = p.G @ mu
        if i % 37 == 0:
            w = w * 3.0  # mostly out of reach
        if i % 50 == 0:
            w = p.G @ rng.uniform(lo, hi)  # a jump: a cold warm start
        a, b = fast.allocate(w), slow.allocate(w)
        methods.add(a.method)
        assert a.method == b.method and a.saturated == b.saturated
        np.testing.assert_allclose(a.forces, b.forces, rtol=0, atol=1e-12 * max(1.0, float(np.abs(hi).max())))
        np.testing.assert_array_equal(a.achieved, p.G @ a.forces)
    assert "lp" in methods and ("newton" in methods or name == "bluerov2_heavy")


@pytest.mark.parametrize("name", ["atmos", "cubesat"])
def test_fast_path_falls_back_to_the_line_searched_method_when_full_steps_do_not_converge(name: str) -> None:
    """Unrelated feasible wrenches in a row (a poor warm start each time): now and then three full Newton steps
    are not enough and the Python method takes over; the forces are the same either way."""
    p = load_platform(name)
    fast, slow = ThrusterAllocator.from_platform(p), ThrusterAllocator.from_platform(p, fast=False)
    calls = []
    newton = fast._newton
    fast._newton = lambda y, lam0: calls.append(1) or newton(y, lam0)
    rng = np.random.default_rng(11)
    for _ in range(600):
        w = p.G @ rng.uniform(p.thrusters.min, p.thrusters.max)
        a, b = fast.allocate(w), slow.allocate(w)
        assert not a.saturated and a.method == b.method == "newton"
        np.testing.assert_allclose(a.forces, b.forces, rtol=0, atol=1e-12)
    assert 0 < len(calls) < 60


def _min_norm_qp(A: np.ndarray, y: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray | None:
    """An independent solve of ``min ½‖μ‖² s.t. A μ = y, lo ≤ μ ≤ hi``: HiGHS's QP solver (None if it reports a
    solve error, as it does now and then on these degenerate problems)."""
    import highspy

    m = A.shape[1]
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    for opt in ("primal_feasibility_tolerance", "dual_feasibility_tolerance"):
        h.setOptionValue(opt, 1e-10)
    h.addVars(m, lo, hi)
    cols = np.arange(m, dtype=np.int32)
    for i in range(A.shape[0]):
        h.addRow(y[i], y[i], m, cols, A[i])
    hess = highspy.HighsHessian()
    hess.dim_, hess.format_ = m, highspy.HessianFormat.kTriangular
    hess.start_, hess.index_, hess.value_ = np.arange(m + 1, dtype=np.int32), cols, np.ones(m)
    h.passHessian(hess)
    h.run()
    if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return None
    return np.array(h.getSolution().col_value)


def _is_min_norm(A: np.ndarray, mu: np.ndarray, lo: np.ndarray, hi: np.ndarray, tol: float = 1e-9) -> bool:
    """Whether ``mu`` satisfies the optimality conditions of ``min ½‖μ‖² s.t. A μ = A mu, lo ≤ μ ≤ hi``: μ is the
    minimiser iff ``μ = clip(Aᵀλ, lo, hi)`` for some λ, i.e. ``A_Fᵀλ = μ_F`` on the free thrusters,
    ``(Aᵀλ)_i ≤ lo_i`` where ``μ_i = lo_i`` and ``≥ hi_i`` where ``μ_i = hi_i`` — a feasibility LP for λ (scipy's
    HiGHS; λ need not be unique when few thrusters are free)."""
    from scipy.optimize import linprog

    at_lo, at_hi = mu <= lo + 1e-12, mu >= hi - 1e-12
    free = ~(at_lo | at_hi)
    r = A.shape[0]
    A_ub = np.vstack([A[:, at_lo].T, -A[:, at_hi].T])
    b_ub = np.concatenate([lo[at_lo] + tol, -hi[at_hi] + tol])
    # the free equations as two inequalities with the same tolerance
    A_ub = np.vstack([A_ub, A[:, free].T, -A[:, free].T])
    b_ub = np.concatenate([b_ub, mu[free] + tol, -mu[free] + tol])
    res = linprog(np.zeros(r), A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * r, method="highs")
    return res.status == 0


@pytest.mark.parametrize("name", NAMES)
def test_solutions_against_independent_solvers(name: str) -> None:
    """Every answer of the (fast) allocator re-checked independently: the forces satisfy the min-norm QP's
    optimality conditions (a multiplier found by an LP) for the requested wrench if feasible, for the
    achieved one if saturated, and equal HiGHS's QP solution wherever HiGHS solves it; a saturated wrench's
    weighted-L1 error is scipy's LP optimum — over a closed-loop-like command sequence (small steps: warm
    starts), jumps and wrenches out of reach."""
    from scipy.optimize import linprog

    p = load_platform(name)
    al = ThrusterAllocator.from_platform(p)
    lo, hi, ax = p.thrusters.min, p.thrusters.max, list(p.wrench_axes)
    A = p.G[ax]
    na, m = A.shape
    rng = np.random.default_rng(21)
    mu = rng.uniform(lo, hi)
    n_sat = n_newton = n_qp = 0
    for i in range(120):
        mu = np.clip(mu + 0.03 * (hi - lo) * rng.standard_normal(m), lo, hi)
        w = p.G @ mu
        if i % 10 == 0:
            w = p.G @ rng.uniform(lo, hi)  # a jump
        if i % 7 == 0:
            w = 3.0 * w  # mostly out of reach
        r = al.allocate(w)
        assert np.all(r.forces >= lo) and np.all(r.forces <= hi)
        assert _is_min_norm(A, r.forces, lo, hi)
        if r.saturated:
            n_sat += 1
            lp = linprog(np.concatenate([np.zeros(m), np.ones(2 * na)]), A_eq=np.hstack([A, -np.eye(na), np.eye(na)]),
                         b_eq=w[ax], bounds=[*zip(lo, hi, strict=True)] + [(0, None)] * (2 * na), method="highs-ds")
            assert lp.status == 0
            assert np.abs(r.error[ax]).sum() <= lp.fun + 1e-8
            continue
        n_newton += r.method == "newton"
        assert np.abs(A @ r.forces - w[ax]).max() <= 1e-11
        qp = _min_norm_qp(A, w[ax], lo, hi)
        if qp is not None:
            n_qp += 1
            np.testing.assert_allclose(r.forces, qp, rtol=0, atol=1e-7)
    assert n_sat >= 5 and n_newton >= 20 and n_qp >= 0.9 * (120 - n_sat)
