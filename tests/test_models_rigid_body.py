"""M_sp invariants: torque-free motion conserves energy and momenta; input/disturbance channels."""

from __future__ import annotations

import numpy as np
import pytest

from spaceval.models.integrators import rk4_step, rollout
from spaceval.models.params import RigidBodyParams
from spaceval.models.quaternion import quat_from_euler, rotate
from spaceval.models.rigid_body import SpaceRobotModel

# asymmetric, with products of inertia (principal axes not aligned with the body axes)
INERTIA = np.array([[0.26, 0.012, -0.02], [0.012, 0.23, 0.015], [-0.02, 0.015, 0.37]])
MODEL = SpaceRobotModel(RigidBodyParams(mass=16.8, inertia=INERTIA))


def _x0(v_B: np.ndarray, w_B: np.ndarray) -> np.ndarray:
    q0 = quat_from_euler(np.array([0.3, -0.4, 1.1]))
    return np.concatenate([[0.5, -1.0, 2.0], q0, v_B, w_B])


@pytest.fixture(scope="module")
def torque_free_run() -> np.ndarray:
    # spin near the intermediate axis, plus translation: exercises ω×Jω and ω×v
    x0 = _x0(np.array([0.2, -0.1, 0.05]), np.array([0.4, 0.6, -0.3]))
    n = 10_000  # 100 s at dt = 0.01 s
    return rollout(MODEL.xdot, x0, np.zeros((n, 6)), 0.01)


def test_kinetic_energy_conserved(torque_free_run: np.ndarray) -> None:
    E = MODEL.kinetic_energy(torque_free_run)
    assert np.max(np.abs(E - E[0])) / E[0] < 1e-8


def test_world_angular_momentum_conserved(torque_free_run: np.ndarray) -> None:
    H = MODEL.angular_momentum_world(torque_free_run)
    assert np.max(np.linalg.norm(H - H[0], axis=1)) / np.linalg.norm(H[0]) < 1e-8
    # the body rates really do change (a non-trivial test)
    w = torque_free_run[:, 10:13]
    assert np.ptp(w, axis=0).max() > 0.1


def test_world_linear_momentum_conserved_while_rotating(torque_free_run: np.ndarray) -> None:
    P = MODEL.linear_momentum_world(torque_free_run)
    assert np.max(np.linalg.norm(P - P[0], axis=1)) / np.linalg.norm(P[0]) < 1e-8
    # the body-frame velocity rotates, so only the ω×v term keeps the world momentum fixed
    assert np.ptp(torque_free_run[:, 7:10], axis=0).max() > 0.05
    # straight-line motion of the centre of mass
    t = np.arange(torque_free_run.shape[0]) * 0.01
    v_W = P[0] / MODEL.rigid_body.mass
    assert np.allclose(torque_free_run[:, :3], torque_free_run[0, :3] + t[:, None] * v_W, atol=1e-8)


def test_quaternion_stays_unit(torque_free_run: np.ndarray) -> None:
    assert np.max(np.abs(np.linalg.norm(torque_free_run[:, 3:7], axis=1) - 1.0)) < 1e-12


def test_body_force_and_world_disturbance_channels() -> None:
    x = _x0(np.zeros(3), np.zeros(3))
    F_B = np.array([1.0, -2.0, 0.5])
    acc_u = MODEL.xdot(x, np.concatenate([F_B, np.zeros(3)]))[7:10]
    assert np.allclose(acc_u, F_B / 16.8)
    # a world-frame disturbance force accelerates the body along R(q)ᵀ F_d
    F_W = np.array([0.0, 0.0, 1.0])
    acc_d = MODEL.xdot(x, None, np.concatenate([F_W, np.zeros(3)]))[7:10]
    assert np.allclose(rotate(x[3:7], acc_d), F_W / 16.8)
    tau = np.array([0.1, 0.0, -0.2])
    wdot = MODEL.xdot(x, np.concatenate([np.zeros(3), tau]))[10:13]
    assert np.allclose(INERTIA @ wdot, tau)


def test_single_step_matches_batch() -> None:
    rng = np.random.default_rng(3)
    X = rng.normal(size=(5, 13))
    X[:, 3:7] /= np.linalg.norm(X[:, 3:7], axis=1, keepdims=True)
    U = rng.normal(size=(5, 6))
    batch = rk4_step(MODEL.xdot, X, U, None, 0.05)
    single = np.stack([rk4_step(MODEL.xdot, X[i], U[i], None, 0.05) for i in range(5)])
    assert np.allclose(batch, single, rtol=0, atol=1e-14)
