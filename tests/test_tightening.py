"""Robust tightening U ⊖ αKD by support functions, alpha_max, state-dependent K(q), CasADi = NumPy."""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest

from spaceval.errors import SpacevalError
from spaceval.geometry import (
    alpha_max,
    box_to_hrep,
    compute_envelopes,
    disturbance_map,
    rotation_matrix,
    rotation_robust_coefficients,
    tighten,
    tightening_coefficients,
)
from spaceval.platforms import load_platform

rng = np.random.default_rng(11)


def _U_polytope() -> tuple[np.ndarray, np.ndarray]:
    envs = compute_envelopes(load_platform("cubesat"), shape="icosahedron")
    P, _ = envs.wrench_polytope()
    return P.H, P.b


def _random_q() -> np.ndarray:
    q = rng.normal(size=4)
    return q / np.linalg.norm(q)


def _box_vertices(D_bar: np.ndarray) -> np.ndarray:
    return np.array(list(itertools.product(*[(-d, d) for d in D_bar])))


def _points_on_tightened(H: np.ndarray, bt: np.ndarray, n: int) -> np.ndarray:
    """Random points of {Hu ≤ bt} (which contains the origin): random rays, random fractions, some on the boundary."""
    assert np.all(bt > 0)
    d = rng.normal(size=(n, H.shape[1]))
    hd = d @ H.T
    t = np.min(np.where(hd > 0, bt / np.where(hd > 0, hd, 1.0), np.inf), axis=1)
    frac = rng.uniform(0, 1, n)
    frac[: n // 4] = 1.0
    return d * (t * frac)[:, None]


def test_box_helper() -> None:
    H, b = box_to_hrep([-1, -2], [3, 4])
    assert np.allclose(H @ [3, 4], [3, 4, -3, -4]) and np.allclose(b, [3, 4, 1, 2])


@pytest.mark.parametrize("state_dependent", [False, True])
def test_tightened_plus_disturbance_stays_in_U(state_dependent: bool) -> None:
    H, b = _U_polytope()
    D_bar = np.array([0.64, 0.64, 0.64, 0.01, 0.01, 0.01])
    alpha = 0.3
    for _ in range(5):
        K = disturbance_map(_random_q()) if state_dependent else rng.normal(size=(6, 6)) * 0.2
        bt = tighten(H, b, K, D_bar, alpha)
        pts = _points_on_tightened(H, bt, 200)
        assert np.all(pts @ H.T <= bt + 1e-12)
        KD = alpha * _box_vertices(D_bar) @ K.T
        for u in pts[:50]:
            assert np.all((u + KD) @ H.T <= b + 1e-9)


@pytest.mark.parametrize("state_dependent", [False, True])
def test_every_tightened_face_is_touched(state_dependent: bool) -> None:
    H, b = _U_polytope()
    D_bar = np.array([0.64, 0.64, 0.64, 0.01, 0.01, 0.01])
    alpha = 0.25
    K = disturbance_map(_random_q()) if state_dependent else rng.normal(size=(6, 6)) * 0.3
    bt = tighten(H, b, K, D_bar, alpha)
    for i in range(H.shape[0]):
        h = H[i]
        u = h * bt[i] / (h @ h)  # on tightened face i
        d_star = D_bar * np.sign(K.T @ h)  # maximiser of hᵀ K d over the box
        assert h @ (u + alpha * K @ d_star) == pytest.approx(b[i], abs=1e-12)


def test_casadi_matches_numpy() -> None:
    H, b = _U_polytope()
    D_bar = np.array([0.64, 0.64, 0.64, 0.01, 0.01, 0.01])
    qs = ca.SX.sym("q", 4)
    al = ca.SX.sym("alpha")
    expr = tighten(H, b, disturbance_map(qs), D_bar, al)
    f = ca.Function("bt", [qs, al], [expr])
    qm = ca.MX.sym("q", 4)
    fm = ca.Function("btm", [qm], [tightening_coefficients(H, disturbance_map(qm), D_bar)])
    for _ in range(5):
        q = _random_q()
        a = rng.uniform(0, 2)
        assert np.allclose(np.array(f(q, a)).ravel(), tighten(H, b, disturbance_map(q), D_bar, a), atol=1e-12)
        assert np.allclose(np.array(fm(q)).ravel(), tightening_coefficients(H, disturbance_map(q), D_bar))
        assert np.allclose(np.array(ca.Function("R", [qs], [rotation_matrix(qs)])(q)), rotation_matrix(q))


def test_rotation_matrix_convention() -> None:
    q = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])  # +90° about z
    assert np.allclose(rotation_matrix(q) @ [1, 0, 0], [0, 1, 0])


def test_rotation_robust_coefficients_bound_all_attitudes() -> None:
    H, _ = _U_polytope()
    D_bar = np.array([0.64, 0.5, 0.3, 0.01, 0.02, 0.01])
    s_rob = rotation_robust_coefficients(H, D_bar)
    worst = np.zeros(H.shape[0])
    for _ in range(300):
        worst = np.maximum(worst, tightening_coefficients(H, disturbance_map(_random_q()), D_bar))
    assert np.all(worst <= s_rob + 1e-12)
    assert np.all(worst >= 0.9 * s_rob)


def test_alpha_max_on_boundary_and_consistent() -> None:
    H, b = _U_polytope()
    D_bar = np.array([0.64, 0.64, 0.64, 0.01, 0.01, 0.01])
    for _ in range(10):
        K = disturbance_map(_random_q())
        alpha = rng.uniform(0.05, 0.5)
        bt = tighten(H, b, K, D_bar, alpha)
        i = rng.integers(H.shape[0])
        # a point of the tightened set on its face i: scale an interior direction to the boundary
        d = rng.normal(size=6)
        t = np.min(np.where(H @ d > 0, bt / np.where(H @ d > 0, H @ d, 1), np.inf))
        u = t * d
        assert alpha_max(u, H, b, K, D_bar) == pytest.approx(alpha, rel=1e-9)
        # consistency: u is in U ⊖ a K D exactly for a ≤ alpha_max
        am = alpha_max(u, H, b, K, D_bar)
        assert np.all(H @ u <= tighten(H, b, K, D_bar, am * (1 - 1e-9)) + 1e-12)
        assert not np.all(H @ u <= tighten(H, b, K, D_bar, am * 1.01))
        del i


def test_alpha_max_trajectory_and_edge_cases() -> None:
    H, b = box_to_hrep([-1, -1], [1, 1])
    K = np.eye(2)
    D_bar = np.array([0.5, 0.25])
    U = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, 0.5]])
    assert alpha_max(U, H, b, K, D_bar) == pytest.approx(1.0)  # 0.5/0.5 and 0.5/0.25 = 2
    assert alpha_max(np.zeros(2), H, b, K, np.zeros(2)) == np.inf
    assert alpha_max(np.array([1.5, 0.0]), H, b, K, D_bar) < 0  # outside U: negative (documented)
    with pytest.raises(SpacevalError):
        alpha_max(np.array([1.5, 0.0]), H, b, K, D_bar, strict=True)
    Ks = np.stack([np.eye(2), 2 * np.eye(2), np.eye(2)])
    assert alpha_max(U, H, b, Ks, D_bar) == pytest.approx(0.5)  # knot 1 with K = 2I
