"""Time scaling (eq. 15): analytic model pairs, minimality against a direct evaluation, and certification."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spaceval.errors import SpacevalError
from spaceval.geometry import alpha_max, box_to_hrep
from spaceval.mapping import dynamics_residual, lie_euler_rollout, time_scale
from spaceval.mapping.time_scaling import body_displacements
from spaceval.models.factory import nominal_model
from spaceval.models.params import RigidBodyParams
from spaceval.models.quaternion import quat_from_euler
from spaceval.models.rigid_body import SpaceRobotModel
from spaceval.platforms import load_platform
from spaceval.spec import Signal, parse, robustness, scale_intervals

U_BAR = np.array([1.42, 1.42, 1.42, 0.24, 0.24, 0.24])
D_BAR = np.array([0.64, 0.64, 0.64, 0.01, 0.01, 0.01])
H, B = box_to_hrep(-U_BAR, U_BAR)


def linear_plan(mass: float, dt: float, n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray, float]:
    """A translation-only plan of the forward-Euler double integrator, and its α* against the box."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(-0.5, 0.5, (n, 3))
    u[-2:] = 0.0
    p, v = np.zeros(3), np.zeros(3)
    P = [p]
    for k in range(n):
        p = p + dt * v
        v = v + dt * u[k] / mass
        P.append(p)
    P = np.array(P)
    # stop: the last two knots have the velocity the Euler plan reaches; make the plan rest at the end
    wrench = np.hstack([u, np.zeros((n, 3))])
    a_star = min(alpha_max(w, H, B, np.eye(6), D_BAR) for w in wrench)
    return P, np.hstack([v, np.zeros(3)]), a_star


@pytest.mark.parametrize("mass_ratio", [1.0, 2.0, 0.5, 3.7])
def test_known_authority_ratio(mass_ratio: float) -> None:
    """Same limits, mass m₂ = c·m₁: inputs scale with c/Δt², so Δt* = Δt·√c (c = 1: identical models)."""
    m1, dt, n = 16.8, 1.5, 30
    P, v_end, a_star = linear_plan(m1, dt, n)
    Q = np.tile([1.0, 0, 0, 0], (n + 1, 1))
    rb = RigidBodyParams(m1 * mass_ratio, np.diag([0.15, 0.14, 0.16]))
    ts = time_scale(dt, P, Q, SpaceRobotModel(rb), H, B, D_BAR, a_star,
                    end_twist=np.hstack([v_end[:3], np.zeros(3)]))
    assert ts.dt_underwater == pytest.approx(dt * math.sqrt(mass_ratio), rel=1e-9)
    assert ts.alpha_underwater == pytest.approx(a_star, rel=1e-9)
    if mass_ratio != 1.0:
        assert (ts.speedup > 1) == (mass_ratio < 1)


def _bluerov_plan():
    t = np.linspace(0, 75, 51)
    s = t / 75
    x = 1.5 + 2.5 * s**2 * (3 - 2 * s)
    y = 0.5 * np.sin(2 * np.pi * s) ** 2
    yaw = np.sin(2 * np.pi * s)
    P = np.c_[x, y, 0 * x]
    Q = quat_from_euler(np.c_[0 * x, 0.2 * np.sin(np.pi * s), yaw])
    return t, P, Q


def _alpha_direct(model, P, Q, dt: float, H, b, D_bar) -> float:
    """α of the underwater plan at time step dt, computed directly from finite differences."""
    n = P.shape[0] - 1
    w = np.vstack([body_displacements(P, Q), np.zeros(6)])
    nu = w / dt
    K = model.K(np.hstack([P, Q, np.zeros((n + 1, 6))]))
    out = np.inf
    for k in range(n):
        x = np.concatenate([P[k], Q[k], nu[k]])
        u = model.mass_matrix @ (nu[k + 1] - nu[k]) / dt - np.asarray(model.drift_wrench(x))
        out = min(out, alpha_max(u, H, b, K[k], D_bar))
    return out


def test_bluerov_mapping_is_minimal_and_certified() -> None:
    uw = load_platform("bluerov2_heavy")
    model = nominal_model(uw)
    Hu, bu = box_to_hrep(*uw.U)
    t, P, Q = _bluerov_plan()
    alpha = 1.31
    ts = time_scale(1.5, P, Q, model, Hu, bu, uw.D_bar, alpha)
    # α recomputed from the underwater inputs equals α* (the issue asks for 1 %; it is exact)
    assert ts.alpha_underwater == pytest.approx(alpha, rel=1e-6)
    # minimal: a slightly shorter step violates the tightened limits, the optimum does not
    a_opt = _alpha_direct(model, P, Q, ts.dt_underwater, Hu, bu, uw.D_bar)
    a_faster = _alpha_direct(model, P, Q, ts.dt_underwater * (1 - 1e-4), Hu, bu, uw.D_bar)
    assert a_opt >= alpha - 1e-6 and a_faster < alpha
    # the underwater plan obeys the discretised dynamics knot by knot and has the space plan's poses
    assert dynamics_residual(model, ts.states, ts.inputs, ts.dt_underwater) < 1e-12
    assert np.abs(ts.states[:, :3] - P).max() == 0 and np.abs(ts.states[:, 3:7] - Q).max() == 0
    # an input perturbed by 1 mN breaks it
    bad = ts.inputs.copy()
    bad[7, 0] += 1e-3
    assert dynamics_residual(model, ts.states, bad, ts.dt_underwater) > 1e-5
    # a short open-loop rollout stays on the plan (long ones amplify round-off: forward Euler, stiff heave)
    xs = lie_euler_rollout(model, ts.states[0], ts.inputs[:10], ts.dt_underwater)
    assert np.abs(xs[:, :3] - P[:11]).max() < 1e-9
    # ρ of φ_uw on the underwater plan equals ρ of φ_sp on the space plan
    phi = parse("F[20,25] x >= 2.2 & G[50,55] (y <= 0.6) & (x >= 1.4 U[0,30] y >= 0.3)")
    rho_sp = robustness(phi, Signal(t, {"x": P[:, 0], "y": P[:, 1]}))[0]
    rho_uw = robustness(scale_intervals(phi, ts.scale), Signal(ts.t, {"x": P[:, 0], "y": P[:, 1]}))[0]
    assert rho_uw == pytest.approx(rho_sp, abs=1e-12)


def test_underwater_is_slower_when_alpha_eats_its_authority() -> None:
    uw = load_platform("bluerov2_heavy")
    model = nominal_model(uw)
    Hu, bu = box_to_hrep(*uw.U)
    _, P, Q = _bluerov_plan()
    fast = time_scale(1.5, P, Q, model, Hu, bu, uw.D_bar, 0.5)
    slow = time_scale(1.5, P, Q, model, Hu, bu, uw.D_bar, 1.2)
    assert slow.dt_underwater > fast.dt_underwater


def test_alpha_beyond_underwater_authority_is_a_clear_error() -> None:
    uw = load_platform("bluerov2_heavy")
    model = nominal_model(uw)
    Hu, bu = box_to_hrep(*uw.U)
    _, P, Q = _bluerov_plan()
    with pytest.raises(SpacevalError, match="empty"):
        time_scale(1.5, P, Q, model, Hu, bu, uw.D_bar, 5.0)
