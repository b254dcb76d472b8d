"""M_spL: Euler discretisation, input/disturbance matrices, rollouts, and consistency with M_sp at rest."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from spaceval.models.linear import LinearPlanningModel
from spaceval.models.params import RigidBodyParams
from spaceval.models.rigid_body import SpaceRobotModel

RB = RigidBodyParams(mass=16.8, inertia=[0.1454, 0.1366, 0.1594])


@pytest.mark.parametrize("planar", [True, False])
def test_matrices_follow_euler_definition(planar: bool) -> None:
    dt = 1.5
    lin = LinearPlanningModel(RB, dt, planar=planar)
    n, m = lin.nx, lin.nu
    assert (n, m) == ((6, 3) if planar else (12, 6))
    rng = np.random.default_rng(0)
    x, u = rng.normal(size=n), rng.normal(size=m)
    # continuous matrices are the Jacobians of xdot (finite differences; xdot is linear)
    Ac_fd = np.stack([lin.xdot(x + e, u) - lin.xdot(x, u) for e in np.eye(n)], axis=1)
    Bc_fd = np.stack([lin.xdot(x, u + e) - lin.xdot(x, u) for e in np.eye(m)], axis=1)
    assert np.allclose(Ac_fd, lin.Ac) and np.allclose(Bc_fd, lin.Bc)
    assert np.allclose(lin.step(x, u), x + dt * lin.xdot(x, u))
    assert np.allclose(lin.A, np.eye(n) + dt * lin.Ac) and np.allclose(lin.B, dt * lin.Bc)
    # double integrators: position gets dt·velocity, velocity gets dt·F/m (or τ/J)
    gains = [1 / 16.8, 1 / 16.8, 1 / 0.1594] if planar else [1 / 16.8] * 3 + [1 / 0.1454, 1 / 0.1366, 1 / 0.1594]
    assert np.allclose(lin.B[m:], dt * np.diag(gains)) and not lin.B[:m].any()
    assert np.allclose(lin.E, lin.B) and np.allclose(lin.K, np.eye(m))
    d = rng.normal(size=m)
    assert np.allclose(lin.step(x, u, d), lin.A @ x + lin.B @ u + lin.E @ d)


@pytest.mark.parametrize("planar", [True, False])
def test_rollout_equals_repeated_steps(planar: bool) -> None:
    lin = LinearPlanningModel(RB, 0.5, planar=planar)
    rng = np.random.default_rng(1)
    N, Bn = 25, 4
    x0 = rng.normal(size=(Bn, lin.nx))
    U = rng.normal(size=(N, Bn, lin.nu))
    D = rng.normal(size=(N, Bn, lin.nu))
    X = lin.rollout(x0, U, D)
    assert X.shape == (N + 1, Bn, lin.nx)
    for b in range(Bn):
        x = x0[b]
        for k in range(N):
            x = lin.step(x, U[k, b], D[k, b])
            assert np.allclose(X[k + 1, b], x, rtol=1e-12, atol=1e-12)
    # shared inputs for a batch, and the stacked prediction matrices
    X1 = lin.rollout(x0[0], U[:, 0])
    Phi, Gam = lin.prediction_matrices(N)
    assert np.allclose(X1[1:].ravel(), Phi @ x0[0] + Gam @ U[:, 0].ravel())


def test_symbolic_step() -> None:
    lin = LinearPlanningModel(RB, 1.5, planar=True)
    xs, us = ca.SX.sym("x", 6), ca.SX.sym("u", 3)
    f = ca.Function("s", [xs, us], [lin.step(xs, us)])
    x, u = np.arange(6.0), np.array([0.3, -0.2, 0.1])
    assert np.allclose(np.asarray(f(x, u)).ravel(), lin.step(x, u))


def test_linear_model_is_linearisation_of_space_model_at_rest() -> None:
    """At rest with identity attitude, M_sp linearised in (p, v, ω, u) gives M_spL's translational and rate blocks."""
    sp = SpaceRobotModel(RB)
    lin = LinearPlanningModel(RB, 1.0)
    xs, us = ca.SX.sym("x", 13), ca.SX.sym("u", 6)
    xd = sp.xdot(xs, us)
    x0 = np.concatenate([np.zeros(3), [1.0, 0, 0, 0], np.zeros(6)])
    Jx = np.asarray(ca.Function("jx", [xs, us], [ca.jacobian(xd, xs)])(x0, np.zeros(6)))
    Ju = np.asarray(ca.Function("ju", [xs, us], [ca.jacobian(xd, us)])(x0, np.zeros(6)))
    assert np.allclose(Jx[0:3, 7:10], lin.Ac[0:3, 6:9])  # ṗ = v
    assert np.allclose(2 * Jx[4:7, 10:13], lin.Ac[3:6, 9:12])  # θ̇ ≈ ω (q̇_vec = ω/2)
    assert np.allclose(Ju[7:13], lin.Bc[6:12])  # v̇ = F/m, ω̇ = J⁻¹τ
