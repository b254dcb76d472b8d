"""Quaternion helpers: algebra, rotation matrices, Euler ZYX, NumPy/CasADi agreement."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from spaceval.models.quaternion import (
    quat_angle_between,
    quat_canonical,
    quat_conjugate,
    quat_from_euler,
    quat_multiply,
    quat_normalize,
    quat_rate,
    quat_to_euler,
    quat_to_rotmat,
    rotate,
    rotate_inverse,
)

RNG = np.random.default_rng(0)
Q = quat_normalize(RNG.normal(size=(20, 4)))


def _rx(a: float) -> np.ndarray:
    return np.array([[1, 0, 0], [0, np.cos(a), -np.sin(a)], [0, np.sin(a), np.cos(a)]])


def _ry(a: float) -> np.ndarray:
    return np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])


def _rz(a: float) -> np.ndarray:
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])


def test_rotation_matrix_is_proper_and_composes_with_product() -> None:
    R = quat_to_rotmat(Q)
    assert np.allclose(R @ np.swapaxes(R, -1, -2), np.eye(3))
    assert np.allclose(np.linalg.det(R), 1.0)
    R12 = quat_to_rotmat(quat_multiply(Q[:-1], Q[1:]))
    assert np.allclose(R12, R[:-1] @ R[1:])
    v = RNG.normal(size=3)
    assert np.allclose(rotate(Q[0], v), R[0] @ v)
    assert np.allclose(rotate_inverse(Q[0], rotate(Q[0], v)), v)
    assert np.allclose(quat_multiply(Q[0], quat_conjugate(Q[0])), [1, 0, 0, 0])


def test_body_to_world_convention() -> None:
    # yaw of +90°: body x (forward) points along world +y
    q = quat_from_euler(np.array([0.0, 0.0, np.pi / 2]))
    assert np.allclose(rotate(q, np.array([1.0, 0, 0])), [0, 1, 0])
    assert np.allclose(q, [np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])


@pytest.mark.parametrize("rpy", [(0.3, -0.4, 2.5), (-2.9, 1.2, -0.1), (0.0, 0.0, 0.0), (1.0, -1.5, 3.0)])
def test_euler_zyx_round_trip_and_matrix(rpy) -> None:
    rpy = np.array(rpy)
    q = quat_from_euler(rpy)
    assert np.allclose(quat_to_rotmat(q), _rz(rpy[2]) @ _ry(rpy[1]) @ _rx(rpy[0]))
    assert np.allclose(quat_to_euler(q), rpy)
    assert np.allclose(quat_to_euler(-q), rpy)  # −q is the same attitude


def test_canonical_form_and_angle() -> None:
    c = quat_canonical(-Q)
    assert np.all(c[:, 0] >= 0) and np.allclose(quat_to_rotmat(c), quat_to_rotmat(Q))
    q1 = quat_from_euler(np.array([0.0, 0.0, 0.2]))
    q2 = quat_from_euler(np.array([0.0, 0.0, -0.3]))
    assert quat_angle_between(q1, -q2) == pytest.approx(0.5)


def test_quaternion_rate_matches_finite_rotation() -> None:
    q, w, h = Q[3], np.array([0.3, -0.7, 1.1]), 1e-6
    angle = np.linalg.norm(w) * h
    dq = np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * w / np.linalg.norm(w)])
    fd = (quat_multiply(q, dq) - q) / h  # body-frame rate: right multiplication
    assert np.allclose(quat_rate(q, w), fd, atol=1e-6)


def test_numpy_and_casadi_agree() -> None:
    qs, vs, rs = ca.SX.sym("q", 4), ca.SX.sym("v", 3), ca.SX.sym("r", 3)
    fns = {
        "R": (ca.Function("R", [qs], [quat_to_rotmat(qs)]), quat_to_rotmat),
        "eul": (ca.Function("e", [qs], [quat_to_euler(qs)]), quat_to_euler),
        "can": (ca.Function("c", [qs], [quat_canonical(qs)]), quat_canonical),
        "nrm": (ca.Function("n", [qs], [quat_normalize(qs)]), quat_normalize),
    }
    f_rot = ca.Function("r", [qs, vs], [rotate(qs, vs), rotate_inverse(qs, vs), quat_rate(qs, vs)])
    f_mul = ca.Function("m", [qs, rs], [quat_multiply(qs, quat_from_euler(rs))])
    for q in Q[:5] * np.array([1, 1, -1, 1]):
        for fn, ref in fns.values():
            assert np.allclose(np.asarray(fn(q)).reshape(np.shape(ref(q))), ref(q), rtol=1e-12, atol=1e-12)
        v = RNG.normal(size=3)
        out = f_rot(q, v)
        for o, ref in zip(out, (rotate(q, v), rotate_inverse(q, v), quat_rate(q, v)), strict=True):
            assert np.allclose(np.asarray(o).ravel(), ref, rtol=1e-12, atol=1e-12)
        assert np.allclose(np.asarray(f_mul(q, v)).ravel(), quat_multiply(q, quat_from_euler(v)), atol=1e-12)
