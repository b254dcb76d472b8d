"""Envelopes: exact facet enumeration equals brute-force vertex enumeration; paper radii; shapes inside."""

from __future__ import annotations

import time

import numpy as np
import pytest

from spaceval.geometry import (
    Zonotope,
    bruteforce_hrep,
    compute_envelopes,
    gyroscopic_torque_bound,
    inscribed_radius,
    inscribed_shape,
    zonotope_hrep,
)
from spaceval.geometry.zonotope import merge_generators
from spaceval.platforms import load_platform


def _same_polytope(hrep_H: np.ndarray, hrep_b: np.ndarray, Z: Zonotope) -> None:
    """Every facet of the exact H-rep supports the zonotope (h(n) = b) and vertices satisfy it."""
    P = Z.vertices_bruteforce()
    assert np.all(P @ hrep_H.T <= hrep_b + 1e-9)
    assert np.allclose(Z.support(hrep_H), hrep_b)
    bf = bruteforce_hrep(Z).normalized()
    # the unique facet normals agree with the hull's (up to rounding)
    a = {tuple(np.round(h, 6)) for h in np.round(hrep_H, 6)}
    b = {tuple(np.round(h, 6)) for h in bf.H}
    assert a == b


@pytest.mark.parametrize("name", ["atmos", "bluerov2_heavy"])
def test_radii_equal_bruteforce(name: str) -> None:
    p = load_platform(name)
    envs = compute_envelopes(p)
    for env in (envs.force, envs.torque):
        Z = env.zonotope
        if Z.dim == 1:
            lo = (Z.center - np.abs(Z.generators).sum())[0]
            hi = (Z.center + np.abs(Z.generators).sum())[0]
            assert env.radius == pytest.approx(min(-lo, hi))
            continue
        bf = bruteforce_hrep(Z)
        assert env.radius == pytest.approx(inscribed_radius(bf.H, bf.b), rel=1e-10)
        _same_polytope(env.hrep.H, env.hrep.b, Z)


def test_paper_radii() -> None:
    atm = compute_envelopes(load_platform("atmos"))
    assert atm.force.radius == pytest.approx(1.433, abs=1e-3)
    # the inscribed square ±1.0135 N per axis (the authors' envelope layout)
    assert np.max(atm.force.inscribed.b / np.linalg.norm(atm.force.inscribed.H, axis=1)) == pytest.approx(1.0135, abs=1e-4)
    cs = compute_envelopes(load_platform("cubesat"))
    assert cs.force.radius == pytest.approx(2.15, abs=1e-9)


def test_cubesat_24_thrusters_fast_and_exact() -> None:
    p = load_platform("cubesat")
    t = time.perf_counter()
    envs = compute_envelopes(p, shape="icosahedron")
    assert time.perf_counter() - t < 5.0
    # brute force on the merged generators (collinear generators add up): same set, few vertices
    for env in (envs.force, envs.torque):
        Gm = merge_generators(env.zonotope.generators)
        Zm = Zonotope(env.zonotope.center, Gm)
        bf = bruteforce_hrep(Zm)
        assert env.radius == pytest.approx(inscribed_radius(bf.H, bf.b), rel=1e-10)
        # and random points of the full 24-generator zonotope satisfy the exact H-rep
        rng = np.random.default_rng(0)
        xi = rng.uniform(-1, 1, (2000, env.zonotope.generators.shape[1]))
        xi[:500] = np.sign(xi[:500])
        pts = env.zonotope.center + xi @ env.zonotope.generators.T
        assert np.all(pts @ env.hrep.H.T <= env.hrep.b + 1e-9)


def test_random_zonotopes_match_bruteforce() -> None:
    rng = np.random.default_rng(7)
    for d in (2, 3, 4):
        for _ in range(4):
            k = rng.integers(d, d + 5)
            Z = Zonotope(rng.normal(size=d), rng.normal(size=(d, k)))
            h = Z.hrep
            hull_normals = {tuple(r) for r in np.round(bruteforce_hrep(Z).normalized().H, 6)}
            assert h.n_facets == len(hull_normals)  # the hull triangulates facets: count unique normals
            _same_polytope(h.H, h.b, Z)


def test_degenerate_zonotope_affine_hull() -> None:
    # ATMOS forces seen in 3-D: Fz ≡ 0, a flat square
    p = load_platform("atmos")
    Z = Zonotope.from_box_image(p.G[:3], p.thrusters.min, p.thrusters.max)
    h = zonotope_hrep(Z.center, Z.generators)
    assert h.rank == 2 and h.n_equalities == 1 and h.n_facets == 4
    assert np.all(Z.vertices_bruteforce() @ h.H.T <= h.b + 1e-12)
    assert not np.all(np.array([0.0, 0.0, 1e-3]) @ h.H.T <= h.b + 1e-9)


@pytest.mark.parametrize("shape", ["cube", "octahedron", "icosahedron"])
@pytest.mark.parametrize("name", ["atmos", "cubesat", "bluerov2_heavy"])
def test_inscribed_shapes_inside_zonotope(shape: str, name: str) -> None:
    envs = compute_envelopes(load_platform(name), shape=shape)
    for env in (envs.force, envs.torque):
        V = env.shape_vertices
        assert np.allclose(np.linalg.norm(V, axis=1), env.radius)
        assert np.all(V @ env.hrep.H.T <= env.hrep.b + 1e-9)
        assert np.all(env.inscribed.contains(V, tol=1e-9))
        # the shape's facets touch its vertices, and the shape is inside the ball
        assert np.all(env.inscribed.b <= env.radius + 1e-12)


def test_cube_shape_is_box() -> None:
    P, _ = inscribed_shape("cube", np.sqrt(3.0), 3)
    assert P.n_facets == 6 and np.allclose(np.sort(P.b), 1.0)
    P2, _ = inscribed_shape("icosahedron", 1.0, 3)
    assert P2.n_facets == 20


def test_gyroscopic_margin() -> None:
    J = np.diag([0.1454, 0.1366, 0.1594])
    w = 0.4
    m = gyroscopic_torque_bound(J, w)
    rng = np.random.default_rng(1)
    om = rng.normal(size=(20000, 3))
    om *= w / np.linalg.norm(om, axis=1, keepdims=True)
    sampled = np.linalg.norm(np.cross(om, om @ J.T), axis=1).max()
    assert sampled <= m + 1e-15 and sampled >= 0.99 * m
    envs = compute_envelopes(load_platform("cubesat"), omega_max=w)
    assert envs.torque.radius == pytest.approx(envs.torque.radius_zonotope - m)


def test_6d_wrench_zonotope_support_matches_lp() -> None:
    """No facet missing in 6-D (24 generators): the H-rep's support equals the zonotope's in random directions."""
    from scipy.optimize import linprog

    p = load_platform("cubesat")
    Z = Zonotope.from_box_image(p.G, p.thrusters.min, p.thrusters.max)
    h = Z.hrep
    rng = np.random.default_rng(2)
    for _ in range(25):
        n = rng.normal(size=6)
        res = linprog(-n, A_ub=h.H, b_ub=h.b, bounds=[(None, None)] * 6, method="highs")
        assert res.status == 0
        assert -res.fun == pytest.approx(Z.support(n), rel=1e-7)
