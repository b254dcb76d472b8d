"""M_uw invariants (BlueROV2 Heavy, von Benzon et al. 2022): passivity, righting, terminal velocity, current."""

from __future__ import annotations

import numpy as np
import pytest

from spaceval.models.backend import ConstMatrix
from spaceval.models.hydrodynamics import (
    UnderwaterModel,
    coriolis_c,
    coriolis_matrix,
    rigid_body_mass_matrix,
    skew,
)
from spaceval.models.integrators import compiled_rk4_step, rk4_step, rollout
from spaceval.models.params import HydroParams, RigidBodyParams
from spaceval.models.quaternion import quat_from_euler, quat_to_euler, rotate

G = 9.82
MASS = 13.5
RB = RigidBodyParams(mass=MASS, inertia=[0.26, 0.23, 0.37])
ADDED = [6.36, 7.12, 18.68, 0.189, 0.135, 0.222]
D_LIN = [13.7, 0.0, 33.0, 0.0, 0.8, 0.0]
D_QUAD = [141.0, 217.0, 190.0, 1.19, 0.47, 1.5]


def hydro(weight: float = MASS * G, buoyancy: float = MASS * G, r_g=(0.0, 0.0, 0.0), r_b=(0.0, 0.0, 0.01)) -> HydroParams:
    return HydroParams(ADDED, D_LIN, D_QUAD, weight, buoyancy, np.array(r_g), np.array(r_b))


NEUTRAL = UnderwaterModel(RB, hydro())


def _state(rpy=(0.0, 0.0, 0.0), nu=(0.0,) * 6, p=(0.0, 0.0, 0.0)) -> np.ndarray:
    return np.concatenate([p, quat_from_euler(np.array(rpy, float)), nu])


def test_mass_matrix_structure() -> None:
    M = NEUTRAL.mass_matrix
    assert np.allclose(M, M.T)
    assert np.allclose(np.diag(M), np.array([MASS] * 3 + [0.26, 0.23, 0.37]) + np.array(ADDED))
    assert np.allclose(NEUTRAL.rigid_body_mass_matrix + NEUTRAL.added_mass_matrix, M)
    # an offset CG couples translation and rotation (M_RB with r_g)
    MRB = rigid_body_mass_matrix(RB, np.array([0.0, 0.0, -0.02]))
    assert MRB[0, 4] == pytest.approx(-MASS * 0.02) and np.allclose(MRB, MRB.T)


@pytest.mark.parametrize("r_g", [(0.0, 0.0, 0.0), (0.01, -0.02, -0.03)])
def test_coriolis_skew_and_consistent(r_g) -> None:
    rng = np.random.default_rng(1)
    M = rigid_body_mass_matrix(RB, np.array(r_g)) + np.diag(ADDED)
    for _ in range(5):
        nu = rng.normal(size=6)
        C = coriolis_matrix(M, nu)
        assert np.allclose(C, -C.T)
        assert np.allclose(coriolis_c(ConstMatrix(M), list(nu)), C @ nu, atol=1e-13)


def test_rigid_body_coriolis_matches_velocity_independent_form() -> None:
    """Fossen's linear-velocity-independent C_RB(ν) gives the same vector C_RB(ν)ν (the physics is unique)."""
    rng = np.random.default_rng(2)
    r_g = np.array([0.01, -0.02, -0.03])
    Io = RB.inertia - MASS * skew(r_g) @ skew(r_g)
    MRB = rigid_body_mass_matrix(RB, r_g)
    for _ in range(5):
        nu = rng.normal(size=6)
        w = nu[3:]
        C_alt = np.block([[MASS * skew(w), -MASS * skew(w) @ skew(r_g)], [MASS * skew(r_g) @ skew(w), -skew(Io @ w)]])
        assert np.allclose(C_alt @ nu, coriolis_matrix(MRB, nu) @ nu, atol=1e-12)


@pytest.mark.parametrize("weight_ratio", [1.0, 1.02])
def test_mechanical_energy_never_increases(weight_ratio: float) -> None:
    model = UnderwaterModel(RB, hydro(weight=MASS * G * weight_ratio, r_g=(0.005, 0.0, -0.01)))
    x0 = _state(rpy=(0.5, -0.4, 0.3), nu=(0.4, -0.3, 0.2, 0.8, -0.6, 0.5))
    X = rollout(model.xdot, x0, np.zeros((1500, 6)), 0.01)
    E = model.mechanical_energy(X)
    assert np.all(np.diff(E) <= 1e-10 * abs(E[0]) + 1e-12)
    assert E[-1] < E[0] - 0.5  # and it really dissipates


def test_energy_balance_matches_input_power() -> None:
    """dE/dt = νᵀτ − νᵀD(ν)ν: checks that g(η) is the gradient of the potential and C does no work."""
    model = UnderwaterModel(RB, hydro(weight=MASS * G * 1.01, r_g=(0.004, -0.003, -0.01)))
    rng = np.random.default_rng(5)
    for _ in range(5):
        x = _state(rpy=rng.uniform(-1, 1, 3), nu=rng.normal(size=6), p=rng.normal(size=3))
        tau = rng.normal(size=6)
        h = 1e-6
        xp = rk4_step(model.xdot, x, tau, None, h, quat_slice=None)
        xm = rk4_step(model.xdot, x, tau, None, -h, quat_slice=None)
        dE = (model.mechanical_energy(xp) - model.mechanical_energy(xm)) / (2 * h)
        nu = x[7:13]
        damp = (np.array(D_LIN) + np.array(D_QUAD) * np.abs(nu)) * nu
        assert dE == pytest.approx(nu @ tau - nu @ damp, rel=1e-6, abs=1e-8)


def test_returns_to_level_when_cb_above_cg() -> None:
    step = compiled_rk4_step(NEUTRAL, 0.02)
    x = _state(rpy=(0.4, -0.3, 0.7))
    tilt = []
    for _ in range(6000):  # 120 s
        x = step(x, None, None)
        tilt.append(np.abs(quat_to_euler(x[3:7])[:2]).max())
    roll, pitch, _ = quat_to_euler(x[3:7])
    assert abs(roll) < 2e-3 and abs(pitch) < 1e-4
    assert max(tilt[-500:]) < 0.1 * 0.4  # settled, not just passing through level


def _world_vertical_angular_impulse(model: UnderwaterModel, x: np.ndarray) -> np.ndarray:
    """e_z · (R b + p × R a) with [a; b] = M ν (Kirchhoff impulse including added mass)."""
    ab = x[..., 7:13] @ model.mass_matrix.T
    a_W, b_W = rotate(x[..., 3:7], ab[..., :3]), rotate(x[..., 3:7], ab[..., 3:])
    return (b_W + np.cross(x[..., :3], a_W))[..., 2]


def test_vertical_angular_impulse_conserved_without_damping() -> None:
    """Restoring torques are horizontal in W, so without damping the vertical angular impulse is conserved."""
    h = HydroParams(ADDED, np.zeros(6), np.zeros(6), MASS * G, MASS * G, np.zeros(3), np.array([0.0, 0.0, 0.01]))
    model = UnderwaterModel(RB, h)
    x0 = _state(rpy=(0.4, -0.3, 0.7), nu=(0.1, -0.2, 0.05, 0.3, -0.2, 0.4), p=(1.0, -2.0, 0.5))
    X = rollout(model.xdot, x0, np.zeros((2000, 6)), 0.01)
    L = _world_vertical_angular_impulse(model, X)
    assert np.max(np.abs(L - L[0])) < 1e-8 * (1 + abs(L[0]))
    assert np.ptp(X[:, 12]) > 0.01  # yaw rate itself is not constant


def test_capsizes_when_cb_below_cg() -> None:
    """The same check with the metacentric height negative must fail to return to level (test can fail)."""
    model = UnderwaterModel(RB, hydro(r_b=(0.0, 0.0, -0.01)))
    step = compiled_rk4_step(model, 0.02)
    x = _state(rpy=(0.05, 0.0, 0.0))
    for _ in range(1500):
        x = step(x, None, None)
    assert np.abs(quat_to_euler(x[3:7])[:2]).max() > 0.5


def test_terminal_surge_velocity_matches_damping_balance() -> None:
    F = 20.0
    step = compiled_rk4_step(NEUTRAL, 0.01)
    x = _state()
    u = np.array([F, 0, 0, 0, 0, 0])
    for _ in range(3000):  # 30 s; surge time constant ≈ 0.2 s
        x = step(x, u, None)
    Xu, Xuu = D_LIN[0], D_QUAD[0]
    u_inf = (-Xu + np.sqrt(Xu**2 + 4 * Xuu * F)) / (2 * Xuu)
    assert x[7] == pytest.approx(u_inf, rel=1e-9)
    assert np.allclose(x[8:13], 0.0, atol=1e-12)


def test_vehicle_drifts_with_constant_world_current() -> None:
    v_c = np.array([0.2, -0.1, 0.05])
    model = NEUTRAL.with_current(v_c)
    step = compiled_rk4_step(model, 0.02)
    # moving with the water is an equilibrium …
    q = quat_from_euler(np.array([0.0, 0.0, 1.0]))
    x = np.concatenate([[0.0, 0.0, 0.0], q, rotate(q * [1, -1, -1, -1], v_c), [0.0, 0.0, 0.0]])
    assert np.allclose(model.xdot(x)[7:13], 0.0, atol=1e-14)
    # … that a vehicle starting at rest approaches (algebraically: sway has only quadratic damping)
    x = _state(rpy=(0.0, 0.0, 1.0))
    for _ in range(3000):  # 60 s
        x = step(x, None, None)
    assert np.allclose(rotate(x[3:7], x[7:10]), v_c, atol=5e-3)
    assert np.linalg.norm(rotate(x[3:7], x[7:10]) - v_c) < 0.02 * np.linalg.norm(v_c)


def test_current_without_rotation_is_galilean() -> None:
    """For ω = 0 and r_g = 0 the wrench depends only on the relative velocity ν_r = ν − [R(q)ᵀ v_c; 0]."""
    v_c = np.array([0.3, -0.2, 0.1])
    model = NEUTRAL.with_current(v_c)
    rng = np.random.default_rng(4)
    for _ in range(5):
        x = _state(rpy=rng.uniform(-1, 1, 3), nu=np.concatenate([rng.normal(size=3), np.zeros(3)]))
        x_rel = x.copy()
        x_rel[7:10] -= rotate(x[3:7] * [1, -1, -1, -1], v_c)
        assert np.allclose(model.drift_wrench(x), NEUTRAL.drift_wrench(x_rel), atol=1e-12)
    # and with rotation it is not (the Coriolis terms see the absolute velocity)
    x = _state(nu=(0.1, 0.0, 0.0, 0.0, 0.0, 0.5))
    x_rel = x.copy()
    x_rel[7:10] -= v_c
    assert not np.allclose(model.drift_wrench(x), NEUTRAL.drift_wrench(x_rel), atol=1e-6)


def test_current_obeys_relative_velocity_form() -> None:
    """Fossen Property 8.1: M ν̇_r + C*(ν_r)ν_r + D(ν_r)ν_r + g = τ with the velocity-independent C*_RB."""
    r_g = np.array([0.01, -0.02, -0.03])
    model = UnderwaterModel(RB, hydro(weight=MASS * G * 1.01, r_g=tuple(r_g))).with_current([0.3, -0.2, 0.1])
    Io = RB.inertia - MASS * skew(r_g) @ skew(r_g)
    M, MA = model.mass_matrix, model.added_mass_matrix
    rng = np.random.default_rng(7)
    for _ in range(5):
        x = _state(rpy=rng.uniform(-1, 1, 3), nu=rng.normal(size=6))
        tau = rng.normal(size=6)
        nu_dot = model.xdot(x, tau)[7:13]
        vc_B = rotate(x[3:7] * [1, -1, -1, -1], model.current_W)
        nu = x[7:13]
        w = nu[3:]
        nu_r = nu - np.concatenate([vc_B, np.zeros(3)])
        nu_r_dot = nu_dot + np.concatenate([np.cross(w, vc_B), np.zeros(3)])
        C_rb = np.block([[MASS * skew(w), -MASS * skew(w) @ skew(r_g)], [MASS * skew(r_g) @ skew(w), -skew(Io @ w)]])
        damp = (np.array(D_LIN) + np.array(D_QUAD) * np.abs(nu_r)) * nu_r
        lhs = M @ nu_r_dot + C_rb @ nu_r + coriolis_matrix(MA, nu_r) @ nu_r + damp + model.restoring_wrench(x)
        assert np.allclose(lhs, tau, atol=1e-10)
