"""ATMOS floor plant: planarity, momentum, allocation/saturation, floor field, lag, sensor."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spaceval.errors import SpacevalError
from spaceval.models.quaternion import quat_from_euler
from spaceval.platforms import load_platform
from spaceval.sim import (
    FloorFieldConfig,
    MismatchConfig,
    PlantConfig,
    SensorConfig,
    ThrusterConfig,
    disturbance_plant_config,
    make_plant,
)
from spaceval.sim.disturbances import FloorField

IDEAL_SENSOR = SensorConfig(enabled=False)


def ideal_config(**kw) -> PlantConfig:
    return PlantConfig(kind="atmos_floor", sensor=kw.pop("sensor", IDEAL_SENSOR), **kw)


def state(p=(1.5, 0.0, 0.0), yaw=0.0, v=(0.0, 0.0, 0.0), w=(0.0, 0.0, 0.0)) -> np.ndarray:
    return np.concatenate([p, quat_from_euler(np.array([0.0, 0.0, yaw])), v, w])


def test_free_drift_is_planar_and_conserves_momentum():
    plant = make_plant(ideal_config())
    x0 = state(yaw=0.3, v=(0.1, -0.05, 0.0), w=(0.0, 0.0, 0.2))
    plant.reset(x0, seed=0)
    m, Jz = plant.model.rigid_body.mass, plant.model.rigid_body.inertia[2, 2]
    p0 = plant.model.linear_momentum_world(plant.state)
    for _ in range(50):
        plant.step(np.zeros(6), 0.2)
        x = plant.state
        assert x[2] == 0.0 and x[4] == 0.0 and x[5] == 0.0  # z, roll, pitch held by the bearings
        assert x[9] == 0.0 and x[10] == 0.0 and x[11] == 0.0
        assert abs(np.linalg.norm(x[3:7]) - 1.0) < 1e-14
    x = plant.state
    np.testing.assert_allclose(plant.model.linear_momentum_world(x), p0, atol=1e-12)
    assert abs(Jz * x[12] - Jz * 0.2) < 1e-14
    v_W0 = p0 / m
    np.testing.assert_allclose(x[0:3], x0[0:3] + 10.0 * v_W0, atol=1e-9)
    assert math.isclose(plant.t, 10.0)


def test_out_of_plane_command_is_reacted():
    plant = make_plant(ideal_config())
    plant.reset(state(), seed=0)
    plant.step(np.array([0.0, 0.0, 5.0, 1.0, 1.0, 0.0]), 1.0)
    x = plant.state
    assert np.all(x[[2, 4, 5, 9, 10, 11]] == 0.0)
    np.testing.assert_allclose(x[[0, 1]], [1.5, 0.0], atol=1e-15)
    assert not plant.info.saturated  # the allocator ignores Fz, τx, τy on a planar platform


def test_feasible_wrench_is_achieved_and_infeasible_saturates():
    plant = make_plant(ideal_config())
    plant.reset(state(), seed=0)
    u = np.array([0.4, -0.3, 0.0, 0.0, 0.0, 0.05])
    plant.step(u, 0.01)
    info = plant.info
    assert not info.saturated
    np.testing.assert_allclose(info.achieved[[0, 1, 5]], u[[0, 1, 5]], atol=1e-12)
    np.testing.assert_allclose(info.applied, info.achieved * [1, 1, 0, 0, 0, 1], atol=0)
    p = load_platform("atmos")
    assert np.all(info.thruster_forces >= 0) and np.all(info.thruster_forces <= p.thrusters.max + 1e-12)
    plant.step(np.array([5.0, 0.0, 0.0, 0.0, 0.0, 0.0]), 0.01)
    info = plant.info
    assert info.saturated
    assert info.achieved[0] <= 2 * 0.7167 + 1e-9 and info.achieved[0] > 1.4
    assert np.all(info.thruster_forces <= p.thrusters.max + 1e-12)


def test_applied_wrench_moves_the_body_as_m_a():
    plant = make_plant(ideal_config())
    plant.reset(state(yaw=0.0), seed=0)
    plant.step(np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0]), 1.0)
    m = plant.model.rigid_body.mass
    assert math.isclose(plant.state[7], 0.5 / m, rel_tol=1e-12)
    assert math.isclose(plant.state[0], 1.5 + 0.5 * 0.5 / m, rel_tol=1e-10)


def test_field_peak_equals_configuration_and_is_smooth():
    cfg = FloorFieldConfig(peak_force_n=0.84, n_bumps=8, length_scale_m=0.6)
    field = FloorField(cfg, np.random.default_rng(3))
    xs = np.linspace(0.0, 5.0, 1001)
    ys = np.linspace(-1.0, 1.0, 401)
    X, Y = np.meshgrid(xs, ys, indexing="ij")
    Fx, Fy = field.force_grid(X, Y)
    mag = np.hypot(Fx, Fy)
    assert mag.max() <= 0.84 * (1 + 1e-6)
    assert mag.max() >= 0.84 * (1 - 1e-3)
    # zero-mean-ish: the mean force is well below the peak
    assert np.hypot(Fx.mean(), Fy.mean()) < 0.5 * 0.84
    # smooth: the analytic Jacobian matches finite differences and is bounded by ~peak/ℓ
    for px, py in [(1.0, 0.2), (3.3, -0.7), (4.5, 0.9)]:
        J = field.gradient(px, py)
        h = 1e-6
        fd = np.column_stack([
            (np.array(field.force(px + h, py)) - np.array(field.force(px - h, py))) / (2 * h),
            (np.array(field.force(px, py + h)) - np.array(field.force(px, py - h))) / (2 * h)])
        np.testing.assert_allclose(J, fd, atol=1e-6)
        np.testing.assert_allclose(J, J.T, atol=1e-12)  # a gradient field: curl-free
    dFx = np.abs(np.diff(Fx, axis=0)).max() / (xs[1] - xs[0])
    assert dFx < 10 * 0.84 / 0.6
    # the scalar evaluation matches the grid one
    assert np.allclose(field.force(2.0, 0.5), [v[0] for v in field.force_grid(np.array([2.0]), np.array([0.5]))])


def test_field_is_seeded():
    cfg = FloorFieldConfig(peak_force_n=0.5)
    a = FloorField(cfg, np.random.default_rng(1)).force(2.0, 0.3)
    b = FloorField(cfg, np.random.default_rng(1)).force(2.0, 0.3)
    c = FloorField(cfg, np.random.default_rng(2)).force(2.0, 0.3)
    assert a == b and a != c


def test_disturbance_config_sets_field_peak_from_s_alpha_dbar():
    cfg = disturbance_plant_config("atmos", alpha=1.31, scale=0.5, seed=4)
    assert cfg.kind == "atmos_floor"
    assert math.isclose(cfg.floor.peak_force_n, 0.5 * 1.31 * 0.64)
    plant = make_plant(cfg)
    plant.reset(state(), seed=4)
    assert math.isclose(plant.field.peak, 0.5 * 1.31 * 0.64)
    d = plant.info.disturbance
    assert np.linalg.norm(d[:2]) <= 0.5 * 1.31 * 0.64 * (1 + 1e-9) and np.all(d[2:] == 0.0)
    assert not cfg.mismatch.is_nominal  # realistic default mismatch
    with pytest.raises(SpacevalError):
        disturbance_plant_config("atmos", alpha=0.0)


def test_equivalent_disturbance_includes_mismatch_and_field():
    cfg = ideal_config(floor=FloorFieldConfig(peak_force_n=0.3), mismatch=MismatchConfig(mass_scale=1.1))
    plant = make_plant(cfg)
    plant.reset(state(), seed=1)
    u = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    plant.step(u, 0.01)
    info = plant.info
    # nominal model: m_nom a = u + d_eq; true: 1.1 m_nom a = u + F_field
    m_nom = plant.nominal.rigid_body.mass
    a = (info.applied[0] + info.disturbance[0]) / (1.1 * m_nom)  # yaw 0: body = world
    assert math.isclose(info.disturbance_equivalent[0], m_nom * a - u[0], rel_tol=1e-9, abs_tol=1e-12)
    assert np.all(info.disturbance_equivalent[2:5] == 0.0)


def test_thruster_lag_is_first_order():
    cfg = ideal_config(thrusters=ThrusterConfig(lag_tau_s=0.1))
    plant = make_plant(cfg)
    plant.reset(state(), seed=0)
    u = np.array([0.6, 0.0, 0.0, 0.0, 0.0, 0.0])
    plant.step(u, 0.1)
    assert math.isclose(plant.info.applied[0], 0.6 * (1 - math.exp(-1.0)), rel_tol=1e-9)
    plant.step(u, 0.9)
    assert math.isclose(plant.info.applied[0], 0.6 * (1 - math.exp(-10.0)), rel_tol=1e-9)


def test_sensor_noise_and_derived_velocity():
    sensor = SensorConfig(position_std_m=1e-3, attitude_std_rad=math.radians(0.2))
    plant = make_plant(ideal_config(sensor=sensor))
    plant.reset(state(v=(0.1, 0.0, 0.0)), seed=5)
    errs, yaw_errs, vel = [], [], []
    for _ in range(2000):
        plant.step(np.zeros(6), 0.01)
        m, x = plant.measure(), plant.state
        assert m.t == pytest.approx(plant.t)
        errs.append(m.p[:2] - x[:2])
        yaw_errs.append(2 * math.atan2(m.q[3], m.q[0]) - 2 * math.atan2(x[6], x[3]))
        assert m.p[2] == 0.0 and m.q[1] == 0.0 and m.q[2] == 0.0 and np.all(m.nu[2:5] == 0.0)
        vel.append(m.nu[0] - x[7])
    assert np.std(errs) == pytest.approx(1e-3, rel=0.1)
    assert np.std(yaw_errs) == pytest.approx(math.radians(0.2), rel=0.1)
    assert abs(np.mean(vel)) < 5e-3 and 1e-3 < np.std(vel) < 0.05  # derived, noisy, unbiased
    # noise-free differentiation of a constant velocity is exact
    plant = make_plant(ideal_config(sensor=SensorConfig(position_std_m=0.0, attitude_std_rad=0.0)))
    plant.reset(state(v=(0.1, 0.05, 0.0), w=(0, 0, 0.0)), seed=0)
    plant.step(np.zeros(6), 1.0)
    np.testing.assert_allclose(plant.measure().nu, plant.state[7:13], atol=1e-9)


def test_plant_rejects_fractional_durations():
    plant = make_plant(ideal_config())
    plant.reset(state(), seed=0)
    with pytest.raises(SpacevalError):
        plant.step(np.zeros(6), 0.015)
    with pytest.raises(SpacevalError):
        plant.step(np.array([np.nan, 0, 0, 0, 0, 0]), 0.01)
