"""Clohessy–Wiltshire option of M_sp against the closed-form CW solution."""

from __future__ import annotations

import numpy as np
import pytest

from spaceval.models.integrators import compiled_rk4_step, rollout
from spaceval.models.orbital import cw_acceleration, cw_closed_form, cw_state_transition
from spaceval.models.params import OrbitParams, RigidBodyParams
from spaceval.models.quaternion import quat_from_euler, rotate
from spaceval.models.rigid_body import SpaceRobotModel

ORBIT = OrbitParams()  # 700 km circular
INERTIA = np.array([[0.26, 0.01, 0.0], [0.01, 0.23, -0.012], [0.0, -0.012, 0.37]])
MODEL = SpaceRobotModel(RigidBodyParams(mass=16.8, inertia=INERTIA), orbit=ORBIT)
PERIOD = 2 * np.pi / ORBIT.mean_motion


def test_mean_motion_and_period() -> None:
    assert PERIOD == pytest.approx(5926.0, abs=2.0)


def test_transition_matrix_solves_cw_ode() -> None:
    n = ORBIT.mean_motion
    s0 = np.array([10.0, -5.0, 3.0, 0.01, -0.02, 0.005])
    t, h = 1234.5, 1e-2
    s = lambda tt: cw_state_transition(tt, n) @ s0  # noqa: E731
    ds = (s(t + h) - s(t - h)) / (2 * h)
    assert np.allclose(ds[:3], s(t)[3:], atol=1e-9)
    assert np.allclose(ds[3:], cw_acceleration(s(t)[:3], s(t)[3:], n), atol=1e-10)
    assert np.allclose(cw_state_transition(0.0, n), np.eye(6))


@pytest.mark.parametrize("spin", [False, True])
def test_rk4_matches_closed_form_over_one_orbit(spin: bool) -> None:
    p0 = np.array([10.0, -20.0, 5.0])
    v0_W = np.array([0.01, -0.015, 0.004])
    q0 = quat_from_euler(np.array([0.2, 0.3, -0.5]))
    w0 = np.array([0.02, -0.03, 0.04]) if spin else np.zeros(3)
    x0 = np.concatenate([p0, q0, rotate(q0 * [1, -1, -1, -1], v0_W), w0])
    dt = 2.0 if not spin else 0.1  # the spin (≈0.05 rad/s) needs the finer step for 1e-6 m
    N = int(round(PERIOD / dt))
    step = compiled_rk4_step(MODEL, dt)
    x = x0
    worst = 0.0
    for k in range(1, N + 1):
        x = step(x, None, None)
        if k % 500 == 0 or k == N:
            p_ref, v_ref = cw_closed_form(p0, v0_W, k * dt, ORBIT.mean_motion)
            worst = max(worst, np.abs(x[:3] - p_ref).max())
    p_ref, v_ref = cw_closed_form(p0, v0_W, N * dt, ORBIT.mean_motion)
    assert worst < 1e-6
    assert np.allclose(rotate(x[3:7], x[7:10]), v_ref, atol=1e-9)
    # the orbit actually moves the target: a non-trivial check
    assert np.abs(p_ref - p0).max() > 1.0


def test_cw_terms_vanish_without_orbit() -> None:
    plain = SpaceRobotModel(RigidBodyParams(mass=16.8, inertia=INERTIA))
    x = np.concatenate([[100.0, 0, 0], [1.0, 0, 0, 0], [0, 0, 0], [0, 0, 0]])
    assert np.allclose(plain.xdot(x)[7:10], 0.0)
    assert MODEL.xdot(x)[7] == pytest.approx(3 * ORBIT.mean_motion**2 * 100.0)


def test_numpy_rollout_agrees_with_compiled() -> None:
    x0 = np.concatenate([[10.0, -20.0, 5.0], quat_from_euler(np.array([0.2, 0.3, -0.5])), [0.01, 0, 0], [0.0, 0.02, 0.0]])
    X = rollout(MODEL.xdot, x0, np.zeros((20, 6)), 5.0)
    step = compiled_rk4_step(MODEL, 5.0)
    x = x0
    for _ in range(20):
        x = step(x, None, None)
    assert np.allclose(X[-1], x, rtol=0, atol=1e-12)
