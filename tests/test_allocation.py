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
def test_compiled_fast_path_equals_the_python_newton_method(name: str) -> None:
    """The compiled path (alloc_check / alloc_newton, full Newton steps) against the line-searched Python-float
    method, on a command sequence that varies slowly (warm starts), jumps, and saturates now and then."""
    p = load_platform(name)
    fast, slow = ThrusterAllocator.from_platform(p), ThrusterAllocator.from_platform(p, compiled=False)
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
    fast, slow = ThrusterAllocator.from_platform(p), ThrusterAllocator.from_platform(p, compiled=False)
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
