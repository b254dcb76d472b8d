"""BlueROV2 water plant: current formulation, mismatch, exactness without mismatch, current sizing, tether."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spaceval.models.integrators import compiled_rk4_step
from spaceval.models.quaternion import quat_from_euler
from spaceval.platforms import load_platform
from spaceval.sim import (
    CurrentConfig,
    MismatchConfig,
    PlantConfig,
    SensorConfig,
    TetherConfig,
    disturbance_plant_config,
    make_plant,
)
from spaceval.sim.bluerov_water import water_functions
from spaceval.sim.disturbances import SlowCurrent, Tether

IDEAL = {"sensor": SensorConfig(enabled=False)}


def state(p=(1.0, 0.0, -0.5), rpy=(0.0, 0.0, 0.0), v=(0, 0, 0), w=(0, 0, 0)) -> np.ndarray:
    return np.concatenate([p, quat_from_euler(np.array(rpy, float)), v, w])


def inputs(k: int) -> np.ndarray:
    """A deterministic, feasible, time-varying wrench sequence [N, N·m]."""
    s = 0.1 * k
    return np.array([8 * math.sin(s), 5 * math.cos(0.7 * s), 6 * math.sin(0.3 * s), 0.5, -1.0, 2 * math.sin(s)])


@pytest.fixture(scope="module")
def nominal_plant():
    return make_plant(PlantConfig(kind="bluerov_water", **IDEAL))


def test_current_formulation_equals_model_with_constant_current(nominal_plant):
    model = nominal_plant.model
    fn = water_functions(model, 0.01)
    rng = np.random.default_rng(0)
    for _ in range(20):
        xx = rng.normal(size=13)
        xx[3:7] /= np.linalg.norm(xx[3:7])
        u, d, vc = rng.normal(size=6), rng.normal(size=6), rng.normal(size=3)
        np.testing.assert_allclose(fn["xdot"](xx, u, d, vc, np.zeros(3)), model.with_current(vc).xdot(xx, u, d),
                                   atol=1e-11)
        np.testing.assert_allclose(fn["current"](xx, vc, np.zeros(3)),
                                   model.with_current(vc).drift_wrench(xx) - model.drift_wrench(xx), atol=1e-11)


def test_without_mismatch_equals_nominal_model_exactly(nominal_plant):
    plant = nominal_plant
    x0 = state(rpy=(0.1, -0.05, 0.4), v=(0.2, 0.0, 0.05), w=(0.0, 0.1, -0.1))
    plant.reset(x0, seed=0)
    step = compiled_rk4_step(plant.nominal, plant.dt)
    x = x0.copy()
    for k in range(300):
        u = inputs(k)
        plant.step(u, plant.dt)
        assert not plant.info.saturated
        x = step(x, plant.info.applied, None)
    np.testing.assert_allclose(plant.state, x, atol=1e-9, rtol=0)
    # and the truth is what the controller would see with the sensor off
    np.testing.assert_array_equal(plant.measure().x, plant.state)
    # with a perfect model the equivalent disturbance is zero (to rounding)
    assert np.abs(plant.info.disturbance_equivalent).max() < 1e-9


def test_mismatch_changes_the_trajectory():
    cfg = PlantConfig(kind="bluerov_water", mismatch=MismatchConfig(
        mass_scale=1.02, added_mass_scale=0.9, linear_damping_scale=1.2, quadratic_damping_scale=1.2,
        cb_offset_m=(0.005, 0.0, 0.0)), **IDEAL)
    plant = make_plant(cfg)
    x0 = state()
    plant.reset(x0, seed=0)
    step = compiled_rk4_step(plant.nominal, plant.dt)
    x = x0.copy()
    for k in range(500):
        plant.step(inputs(k), plant.dt)
        x = step(x, plant.info.applied, None)
    diff = np.abs(plant.state - x)
    assert diff[0:3].max() > 1e-2  # metres apart after 5 s
    # the equivalent disturbance is acceleration-based: M_nom M_true⁻¹ φ_true − φ_nom
    plant.reset(state(), seed=0)
    nu_dot = np.linalg.solve(plant.model.mass_matrix, plant.model.drift_wrench(plant.state))
    expected = plant.nominal.mass_matrix @ nu_dot - plant.nominal.drift_wrench(plant.state)
    np.testing.assert_allclose(plant.info.disturbance_equivalent, expected, atol=1e-10)


def test_cb_offset_gives_the_pitch_torque_and_mass_the_heave_force():
    # the CB moved forward gives a pitch torque the EKF must see (τ_y, paper §VII-B)
    plant = make_plant(PlantConfig(kind="bluerov_water", mismatch=MismatchConfig(cb_offset_m=(0.005, 0, 0)), **IDEAL))
    plant.reset(state(), seed=0)
    d_eq = plant.info.disturbance_equivalent
    B = plant.model.hydro.buoyancy
    assert d_eq[4] == pytest.approx(-B * 0.005, rel=1e-9)  # −(−B r_b) × k = B r_b × k: −B·Δx about y
    np.testing.assert_allclose(d_eq[[0, 1, 2, 3, 5]], 0.0, atol=1e-12)
    plant = make_plant(PlantConfig(kind="bluerov_water", mismatch=MismatchConfig(mass_scale=1.02), **IDEAL))
    plant.reset(state(), seed=0)
    dW = plant.model.hydro.weight - plant.nominal.hydro.weight
    assert plant.info.disturbance_equivalent[2] == pytest.approx(-dW, rel=0.05)  # heavier: pulls down


@pytest.mark.parametrize("direction, heading", [((1.0, 0.0, 0.0), 0.0), ((1.0, 1.0, 0.0), 0.0),
                                                ((0.0, 1.0, 0.0), 0.3)])
def test_current_steady_drag_equals_target(direction, heading):
    S, alpha = 0.8, 1.31
    cfg = disturbance_plant_config("bluerov2_heavy", alpha=alpha, scale=S, seed=2, variation=0.0,
                                   current_direction_w=direction, heading_rad=heading,
                                   tether=TetherConfig(enabled=False), sensor=SensorConfig(enabled=False))
    plant = make_plant(cfg)
    plant.reset(state(rpy=(0.0, 0.0, heading)), seed=2)
    e = np.asarray(direction, float) / np.linalg.norm(direction)
    D = load_platform("bluerov2_heavy").D_bar
    drag = plant.info.disturbance  # what the current adds on the vehicle at rest [N world, N·m body]
    ratio = np.abs(drag) / D
    # sized without a plan: on the robot at rest, the largest axis at S·α·D̄, every other axis inside
    assert ratio.max() == pytest.approx(S * alpha, rel=1e-6)
    j = int(np.argmax(ratio))
    assert dict(cfg.notes)["current_target_drag_n"] == pytest.approx(S * alpha * D[j])
    assert dict(cfg.notes)["current_sized_on"] == "rest"
    assert float(drag[:3] @ e) > 0.95 * np.linalg.norm(drag[:3])  # the drag pushes along the current


def test_current_variation_is_slow_seeded_and_within_peak():
    cfg = disturbance_plant_config("bluerov2_heavy", alpha=1.31, scale=1.0, seed=0, variation=0.2)
    peak = dict(cfg.notes)["current_peak_speed_mps"]
    cur = SlowCurrent(cfg.current, np.random.default_rng(9))
    ts = np.arange(0.0, 300.0, 0.1)
    V = np.array([cur.velocity(t) for t in ts])
    speed = np.linalg.norm(V, axis=1)
    assert speed.max() <= peak * (1 + 1e-9)
    assert speed.std() > 0.01 * peak  # it varies
    A = np.array([cur.acceleration(t) for t in ts])
    np.testing.assert_allclose(A[1:-1], (V[2:] - V[:-2]) / 0.2, atol=1e-4)
    assert SlowCurrent(cfg.current, np.random.default_rng(9)).velocity(12.3) == cur.velocity(12.3)


def test_vehicle_drifts_with_the_current():
    cfg = PlantConfig(kind="bluerov_water", current=CurrentConfig(velocity_w=(0.2, 0.0, 0.0)), **IDEAL)
    plant = make_plant(cfg)
    plant.reset(state(), seed=0)
    plant.step(np.zeros(6), 30.0)
    v_W = plant.state[7:10]  # level, yaw 0: body = world
    assert v_W[0] == pytest.approx(0.2, abs=0.02)


def test_tether_model():
    t = Tether(TetherConfig(enabled=True, anchor_w=(0.0, 0.0, 0.0), attach_b=(0.0, 0.0, 0.0), drag_coeff=1.5,
                            pull_n_per_m=0.3, slack_m=3.0))
    I = [[1.0, 0, 0], [0, 1.0, 0], [0, 0, 1.0]]
    F, tau = t.wrench([5.0, 0.0, 0.0], I, [0.0, 0.0, 0.0], [0.0] * 3, (0.0, 0.0, 0.0))
    assert F[0] == pytest.approx(-0.3 * 2.0) and F[1] == 0.0 and tau == [0.0, 0.0, 0.0]
    F, _ = t.wrench([2.0, 0.0, 0.0], I, [0.0, 0.5, 0.0], [0.0] * 3, (0.0, 0.0, 0.0))
    assert F[1] == pytest.approx(-1.5 * 2.0 * 0.5 * 0.5) and F[0] == 0.0  # inside slack: drag only
    off = Tether(TetherConfig(enabled=False))
    assert off.wrench([5.0, 0, 0], I, [1.0, 0, 0], [0.0] * 3, (0.0, 0.0, 0.0)) == ([0.0] * 3, [0.0] * 3)


def test_equivalent_disturbance_equals_external_for_a_perfect_model():
    cfg = PlantConfig(kind="bluerov_water", current=CurrentConfig(velocity_w=(0.15, -0.05, 0.0), variation=0.2),
                      tether=TetherConfig(enabled=True), **IDEAL)
    plant = make_plant(cfg)
    plant.reset(state(rpy=(0.05, 0.02, 0.7), v=(0.1, 0.0, 0.0)), seed=3)
    for k in range(100):
        plant.step(inputs(k), plant.dt)
    info = plant.info
    np.testing.assert_allclose(info.disturbance_equivalent, info.disturbance, atol=1e-9)
    assert np.abs(info.disturbance[:3]).max() > 0.1


def test_thruster_limits_and_saturation():
    cfg = PlantConfig(kind="bluerov_water", **IDEAL)
    plant = make_plant(cfg)
    plant.reset(state(), seed=0)
    plant.step(np.array([200.0, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.01)
    info = plant.info
    assert info.saturated
    assert np.all(info.thruster_forces <= 51.5 + 1e-9) and np.all(info.thruster_forces >= -40.2 - 1e-9)
    assert info.achieved[0] < 200.0
