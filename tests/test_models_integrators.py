"""Integrators: step definitions, convergence order, rollouts vs repeated steps, compiled vs NumPy."""

from __future__ import annotations

import numpy as np
import pytest

from spaceval.models.hydrodynamics import UnderwaterModel
from spaceval.models.integrators import (
    compiled_rk4_step,
    euler_step,
    renormalize_quaternion,
    rk4_step,
    rollout,
)
from spaceval.models.params import HydroParams, RigidBodyParams

RB = RigidBodyParams(mass=13.5, inertia=[0.26, 0.23, 0.37])
MODEL = UnderwaterModel(
    RB,
    HydroParams([6.36, 7.12, 18.68, 0.189, 0.135, 0.222], [13.7, 0, 33.0, 0, 0.8, 0], [141, 217, 190, 1.19, 0.47, 1.5],
                13.5 * 9.82, 13.5 * 9.82, np.zeros(3), np.array([0, 0, 0.01])),
    current_W=[0.1, 0.0, 0.0],
)


def _states(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 13))
    X[:, 3:7] /= np.linalg.norm(X[:, 3:7], axis=1, keepdims=True)
    return X


def test_euler_step_definition() -> None:
    x, u = _states(1, 0)[0], np.arange(6.0)
    assert np.allclose(euler_step(MODEL.xdot, x, u, None, 0.01), renormalize_quaternion(x + 0.01 * MODEL.xdot(x, u)))


def test_rk4_is_fourth_order() -> None:
    x0, u = _states(1, 1)[0], np.array([5.0, -3.0, 2.0, 0.5, -0.2, 0.3])
    T = 1.0
    ref = rollout(MODEL.xdot, x0, np.tile(u, (1024, 1)), T / 1024)[-1]
    err = []
    for n in (16, 32, 64):
        err.append(np.abs(rollout(MODEL.xdot, x0, np.tile(u, (n, 1)), T / n)[-1] - ref).max())
    ratios = np.array(err[:-1]) / np.array(err[1:])
    assert np.all(ratios > 13) and np.all(ratios < 19)  # 2⁴ = 16


def test_batched_rollout_equals_repeated_single_steps() -> None:
    X0 = _states(3, 2)
    rng = np.random.default_rng(3)
    U = rng.normal(size=(15, 3, 6))
    D = rng.normal(size=(15, 3, 6))
    X = rollout(MODEL.xdot, X0, U, 0.05, D=D)
    assert X.shape == (16, 3, 13)
    for b in range(3):
        x = X0[b]
        for k in range(15):
            x = rk4_step(MODEL.xdot, x, U[k, b], D[k, b], 0.05)
        assert np.allclose(X[-1, b], x, rtol=1e-12, atol=1e-12)
    assert np.allclose(np.linalg.norm(X[..., 3:7], axis=-1), 1.0, atol=1e-14)


def test_compiled_step_equals_numpy_step() -> None:
    step = compiled_rk4_step(MODEL, 0.02)
    u, d = np.arange(6.0), -np.ones(6)
    for x in _states(4, 4):
        assert np.allclose(step(x, u, d), rk4_step(MODEL.xdot, x, u, d, 0.02), rtol=1e-12, atol=1e-12)


def test_unknown_method_rejected() -> None:
    with pytest.raises(ValueError, match="unknown method"):
        rollout(MODEL.xdot, _states(1, 5)[0], np.zeros((2, 6)), 0.1, method="midpoint")
