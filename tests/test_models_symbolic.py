"""One definition, three evaluations: float, NumPy batch and CasADi agree; g K = C (Assumption 1)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from spaceval.models.backend import CompiledFunction
from spaceval.models.hydrodynamics import UnderwaterModel
from spaceval.models.integrators import casadi_rk4_step, rk4_step
from spaceval.models.params import HydroParams, OrbitParams, RigidBodyParams
from spaceval.models.rigid_body import SpaceRobotModel

RB = RigidBodyParams(mass=13.5, inertia=np.array([[0.26, 0.01, -0.02], [0.01, 0.23, 0.005], [-0.02, 0.005, 0.37]]))
HYDRO = HydroParams(
    [6.36, 7.12, 18.68, 0.189, 0.135, 0.222],
    [13.7, 0.0, 33.0, 0.0, 0.8, 0.0],
    [141.0, 217.0, 190.0, 1.19, 0.47, 1.5],
    13.5 * 9.82,
    1000 * 9.82 * 0.0134,
    np.array([0.003, -0.002, -0.01]),
    np.array([0.0, 0.0, 0.01]),
)
MODELS = {
    "sp": SpaceRobotModel(RB),
    "sp_cw": SpaceRobotModel(RB, OrbitParams()),
    "uw": UnderwaterModel(RB, HYDRO),
    "uw_current": UnderwaterModel(RB, HYDRO, current_W=[0.2, -0.1, 0.05]),
}
NAMES = ("f", "g", "C", "K", "drift_wrench")


def random_states(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    X = np.concatenate([rng.normal(scale=5.0, size=(n, 3)), rng.normal(size=(n, 4)), rng.normal(size=(n, 6))], axis=1)
    X[:, 3:7] /= np.linalg.norm(X[:, 3:7], axis=1, keepdims=True)
    return X


def close(a, b) -> bool:
    """Equal to 1e-12 (relative and absolute); CasADi columns compare with 1-D arrays."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    if a.shape != b.shape and a.size == b.size and min(a.ndim, b.ndim) == 1:
        a, b = a.ravel(), b.ravel()
    return a.shape == b.shape and np.allclose(a, b, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("key", MODELS)
def test_numpy_and_casadi_agree(key: str) -> None:
    model = MODELS[key]
    X = random_states(8)
    U = np.random.default_rng(1).normal(scale=10.0, size=(8, 6))
    Dd = np.random.default_rng(2).normal(scale=3.0, size=(8, 6))
    for sym in (ca.SX, ca.MX):
        fns = {n: model.casadi_function(n, sym) for n in NAMES}
        fx = model.casadi_function("xdot", sym)
        for x, u, d in zip(X, U, Dd, strict=True):
            for n in NAMES:
                assert close(getattr(model, n)(x), fns[n](x)), n
            assert close(model.xdot(x, u, d), fx(x, u, d))
    # symbolic expressions evaluate the same as the compiled Function
    xs = ca.SX.sym("x", 13)
    assert close(ca.Function("e", [xs], [model.f(xs)])(X[0]), model.f(X[0]))


@pytest.mark.parametrize("key", MODELS)
def test_batch_and_compiled_paths_agree(key: str) -> None:
    model = MODELS[key]
    X = random_states(6, seed=3)
    U = np.random.default_rng(4).normal(size=(6, 6))
    Dd = np.random.default_rng(5).normal(size=(6, 6))
    batch = {n: getattr(model, n)(X) for n in NAMES}
    xdot_batch = model.xdot(X, U, Dd)
    for i in range(6):
        for n in NAMES:
            assert close(batch[n][i], getattr(model, n)(X[i]))
            assert close(model.compiled(n)(X[i]), getattr(model, n)(X[i]))
        assert close(xdot_batch[i], model.xdot(X[i], U[i], Dd[i]))
        assert close(model.compiled("xdot")(X[i], U[i], Dd[i]), xdot_batch[i])


@pytest.mark.parametrize("key", MODELS)
def test_control_affine_decomposition(key: str) -> None:
    model = MODELS[key]
    rng = np.random.default_rng(6)
    for x in random_states(10, seed=7):
        u, d = rng.normal(size=6), rng.normal(size=6)
        g, C, K = model.g(x), model.C(x), model.K(x)
        assert np.allclose(g @ K, C, rtol=0, atol=1e-13)  # Assumption 1
        assert np.allclose(model.xdot(x, u, d), model.f(x) + g @ u + C @ d, rtol=1e-13, atol=1e-12)
        assert np.allclose(g[7:], np.linalg.inv(model.mass_matrix)) and not g[:7].any()
        assert np.allclose(K[:3, :3] @ K[:3, :3].T, np.eye(3))  # F(η) carries R(q)ᵀ
    # and symbolically
    xs = ca.SX.sym("x", 13)
    err = ca.Function("e", [xs], [ca.mtimes(model.g(xs), model.K(xs)) - model.C(xs)])
    for x in random_states(3, seed=8):
        assert np.abs(np.asarray(err(x))).max() < 1e-13


@pytest.mark.parametrize("key", ["sp_cw", "uw_current"])
def test_casadi_rk4_matches_numpy_rk4(key: str) -> None:
    model = MODELS[key]
    step = casadi_rk4_step(model, 0.1, substeps=2)
    for x in random_states(4, seed=9):
        u, d = np.ones(6), -0.5 * np.ones(6)
        ref = rk4_step(model.xdot, rk4_step(model.xdot, x, u, d, 0.05, None), u, d, 0.05)
        assert close(step(x, u, d), ref)


def test_casadi_jacobian_matches_finite_difference() -> None:
    model = MODELS["uw_current"]
    xs, us = ca.SX.sym("x", 13), ca.SX.sym("u", 6)
    jac = ca.Function("j", [xs, us], [ca.jacobian(model.xdot(xs, us), xs)])
    x, u = random_states(1, seed=10)[0], np.arange(6.0)
    J = np.asarray(jac(x, u))
    h = 1e-6
    J_fd = np.stack([(model.xdot(x + h * e, u) - model.xdot(x - h * e, u)) / (2 * h) for e in np.eye(13)], axis=1)
    assert np.allclose(J, J_fd, rtol=1e-6, atol=1e-6)


def test_compiled_function_fallback_without_buffer() -> None:
    """The plain-call fallback of CompiledFunction gives the same (column-major-correct) results."""
    model = MODELS["uw_current"]
    x = random_states(1, seed=11)[0]
    for name in ("C", "xdot"):
        fast = CompiledFunction(model.casadi_function(name))
        args = (x,) if name == "C" else (x, np.ones(6), None)
        ref = fast(*args)
        fast._trigger = None
        assert close(fast(*(a if a is not None else np.zeros(6) for a in args)), ref)
