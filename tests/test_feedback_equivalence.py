"""Feedback equivalence (paper eq. 19): closed form equals the pseudo-inverse law and makes M_uw act as M_sp."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from spaceval.control.feedback_equivalence import FeedbackEquivalence, feedback_equivalence_pinv
from spaceval.models.hydrodynamics import UnderwaterModel
from spaceval.models.integrators import compiled_rk4_step
from spaceval.models.params import HydroParams, OrbitParams, RigidBodyParams
from spaceval.models.rigid_body import SpaceRobotModel

SPACE_RB = RigidBodyParams(mass=16.8, inertia=[0.1454, 0.1366, 0.1594])
UW_RB = RigidBodyParams(mass=13.5, inertia=[0.26, 0.23, 0.37])
HYDRO = HydroParams([6.36, 7.12, 18.68, 0.189, 0.135, 0.222], [13.7, 0, 33.0, 0, 0.8, 0],
                    [141, 217, 190, 1.19, 0.47, 1.5], 13.5 * 9.82, 1000 * 9.82 * 0.0134,
                    np.array([0.0, 0.0, -0.005]), np.array([0.0, 0.0, 0.01]))
PAIRS = {
    "plain": FeedbackEquivalence(SpaceRobotModel(SPACE_RB), UnderwaterModel(UW_RB, HYDRO)),
    "orbit_current": FeedbackEquivalence(SpaceRobotModel(SPACE_RB, OrbitParams()),
                                         UnderwaterModel(UW_RB, HYDRO, current_W=[0.1, -0.05, 0.0])),
}


def _samples(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = np.concatenate([rng.normal(scale=3.0, size=(n, 3)), rng.normal(size=(n, 4)), rng.normal(scale=0.5, size=(n, 6))], 1)
    X[:, 3:7] /= np.linalg.norm(X[:, 3:7], axis=1, keepdims=True)
    return X, rng.normal(scale=1.0, size=(n, 6))


@pytest.mark.parametrize("key", PAIRS)
def test_closed_form_equals_pseudo_inverse_law(key: str) -> None:
    fe = PAIRS[key]
    for x, u in zip(*_samples(10, 0), strict=True):
        assert np.allclose(fe(x, u), feedback_equivalence_pinv(fe.space, fe.underwater, x, u), rtol=1e-10, atol=1e-9)


@pytest.mark.parametrize("key", PAIRS)
def test_underwater_dynamics_become_space_dynamics(key: str) -> None:
    fe = PAIRS[key]
    sp, uw = fe.space, fe.underwater
    fn = fe.casadi_function()
    X, U = _samples(10, 1)
    U_uw = fe(X, U)  # batch path
    for i, (x, u) in enumerate(zip(X, U, strict=True)):
        target = sp.f(x) + sp.g(x) @ u
        for u_uw in (fe(x, u), np.asarray(fn(x, u)).ravel(), U_uw[i], fe.compiled()(x, u)):
            assert np.allclose(uw.f(x) + uw.g(x) @ u_uw, target, rtol=0, atol=1e-9)
    # symbolic expression, and MX
    xs, us = ca.MX.sym("x", 13), ca.MX.sym("u", 6)
    res = ca.Function("r", [xs, us], [uw.xdot(xs, fe(xs, us)) - sp.xdot(xs, us)])
    for x, u in zip(X[:3], U[:3], strict=True):
        assert np.abs(np.asarray(res(x, u))).max() < 1e-9


def test_identity_when_models_coincide() -> None:
    sp = SpaceRobotModel(SPACE_RB)
    fe = FeedbackEquivalence(sp, sp)
    X, U = _samples(5, 2)
    assert np.allclose(fe(X, U), U, rtol=0, atol=1e-12)


def test_closed_loop_underwater_plant_follows_space_trajectory() -> None:
    fe = PAIRS["plain"]
    sp_step = compiled_rk4_step(fe.space, 0.01)
    uw_step = compiled_rk4_step(fe.underwater, 0.01)
    x_sp = x_uw = np.concatenate([[0.0, 0.0, -1.0], [1.0, 0, 0, 0], [0.1, 0, 0], [0, 0, 0.2]])
    for k in range(500):
        u = np.array([0.5 * np.sin(0.01 * k), 0.3, -0.2, 0.01, -0.02, 0.03 * np.cos(0.02 * k)])
        # zero-order hold of the law at the step start: equal to first order, so compare loosely
        x_uw = uw_step(x_uw, fe(x_uw, u), None)
        x_sp = sp_step(x_sp, u, None)
    assert np.abs(x_uw[:3] - x_sp[:3]).max() < 5e-3
    assert np.abs(x_uw[:3] - x_sp[:3]).max() < 0.01 * np.abs(x_sp[:3] - [0, 0, -1]).max()
