"""Closed-loop runner with the PD test double: reproducibility, rates, log contents, ZOH, roles."""

from __future__ import annotations

import dataclasses
import pickle

import numpy as np
import pytest

from spaceval.errors import SpacevalError
from spaceval.models.quaternion import quat_from_euler
from spaceval.sim import (
    PlantConfig,
    RunRates,
    disturbance_plant_config,
    make_plant,
    plant_config_from_fields,
    run,
)
from spaceval.yamlio import Fields, parse_yaml
from tests.sim_doubles import LowPassEstimator, PDController


def pose(x, y, yaw, z=0.0):
    return np.concatenate([[x, y, z], quat_from_euler(np.array([0.0, 0.0, yaw])), np.zeros(6)])


@pytest.fixture(scope="module")
def atmos_plant():
    return make_plant(disturbance_plant_config("atmos", alpha=1.31, scale=1.0, seed=0))


@pytest.fixture(scope="module")
def rov_plant():
    return make_plant(disturbance_plant_config("bluerov2_heavy", alpha=1.31, scale=1.0, seed=0))


def atmos_run(plant, seed, duration=3.0, **kw):
    ctrl = PDController(pose(2.0, 0.2, 0.3), planar=True, bias=np.array([0.01, 0, 0, 0, 0, 0]))
    return run(plant, ctrl, {"space": LowPassEstimator()}, duration=duration, x0=pose(1.5, 0.0, 0.0),
               seed=seed, **kw)


def test_seed_reproduces_a_run_exactly(atmos_plant):
    a, b = atmos_run(atmos_plant, 11), atmos_run(atmos_plant, 11)
    c = atmos_run(atmos_plant, 12)
    for name, s in a.streams.items():
        for key, arr in s.data.items():
            np.testing.assert_array_equal(arr, b.streams[name].data[key], err_msg=f"{name}/{key}")
    assert not np.array_equal(a.plant["x_meas"], c.plant["x_meas"])
    assert a.meta["seed"] == 11


def test_rates_must_divide(atmos_plant):
    with pytest.raises(SpacevalError, match="must divide"):
        RunRates(sim_hz=100, control_hz=30)
    with pytest.raises(SpacevalError, match="must divide"):
        RunRates(sim_hz=100, control_hz=20, estimator_hz=40)
    with pytest.raises(SpacevalError):
        RunRates(sim_hz=50)
    with pytest.raises(SpacevalError, match="does not match"):
        atmos_run(atmos_plant, 0, rates=RunRates(sim_hz=200))
    with pytest.raises(SpacevalError, match="whole number"):
        atmos_run(atmos_plant, 0, duration=1.005)
    RunRates(sim_hz=200, control_hz=20, estimator_hz=50, log_hz=100)  # fine


def test_log_contains_every_signal_with_the_right_lengths(atmos_plant):
    calls = []
    log = atmos_run(atmos_plant, 1, duration=2.0, progress=lambda t, T: calls.append(t))
    p, c, e = log.plant, log.control, log.estimates["space"]
    assert len(p) == 201 and len(c) == 40 and len(e) == 101
    np.testing.assert_allclose(np.diff(p.t), 0.01)
    np.testing.assert_allclose(np.diff(c.t), 0.05)
    np.testing.assert_allclose(np.diff(e.t), 0.02)
    m = 8
    shapes = {"x_true": (13,), "x_meas": (13,), "t_meas": (), "u_cmd": (6,), "achieved": (6,), "applied": (6,),
              "thruster_commands": (m,), "thruster_forces": (m,), "saturated": (), "d_true": (6,),
              "d_equivalent": (6,)}
    assert set(p.data) == set(shapes)
    for k, sh in shapes.items():
        assert p[k].shape == (201, *sh), k
    assert p["saturated"].dtype == bool
    assert set(c.data) == {"x_meas", "d_hat", "u", "u_space", "status", "solve_time_s", "iterations",
                           "fallback", "reference"}
    assert c["reference"].shape == (40, 13) and c["status"][0] == "ok"
    assert set(e.data) == {"d_hat", "d_cov_diag", "nis", "x", "P_diag", "u_in"}
    assert e["d_cov_diag"].shape == (101, 6)
    assert calls[-1] == pytest.approx(2.0) and len(calls) >= 2
    meta = log.meta
    assert meta["realtime_factor"] > 0 and meta["rates"]["control_hz"] == 20
    assert meta["feed_estimator"] == "space" and meta["plant_config"]["kind"] == "atmos_floor"
    assert not np.any(np.isnan(p["x_true"])) and not np.any(np.isnan(c["u"]))


def test_zero_order_hold_and_measurements_not_truth(atmos_plant):
    log = atmos_run(atmos_plant, 2, duration=2.0)
    p, c = log.plant, log.control
    # plant tick k logs the command held over (t_{k-1}, t_k]: the controller output of the latest tick < t
    for i in range(1, len(p)):
        j = np.searchsorted(c.t, p.t[i] - 1e-9) - 1
        np.testing.assert_array_equal(p["u_cmd"][i], c["u"][j])
    # the controller sees the measurement, not the truth
    idx = np.searchsorted(p.t, c.t)
    np.testing.assert_array_equal(c["x_meas"], p["x_meas"][idx])
    assert np.abs(c["x_meas"] - p["x_true"][idx]).max() > 1e-5


def test_underwater_roles_space_filter_feeds_and_gets_u_space(rov_plant):
    ctrl = PDController(pose(1.2, 0.1, 0.2, z=-0.5), kp=20, kd=30, kp_att=5, kd_att=5,
                        bias=np.array([0.5, 0, 0, 0, 0, 0]))
    log = run(rov_plant, ctrl, {"space": LowPassEstimator(), "underwater": LowPassEstimator(0.2)},
              duration=1.0, x0=pose(1.0, 0.0, 0.0, z=-0.5), seed=3)
    assert log.meta["verdict_estimator"] == "underwater" and log.meta["feed_estimator"] == "space"
    c, es, eu = log.control, log.estimates["space"], log.estimates["underwater"]
    # estimator updates at t use the wrench held over the previous interval
    for i in range(1, len(es)):
        j = np.searchsorted(c.t, es.t[i] - 1e-9) - 1
        np.testing.assert_array_equal(es["u_in"][i], c["u_space"][j])
        np.testing.assert_array_equal(eu["u_in"][i], c["u"][j])
    # the controller got the space filter's estimate
    k = np.searchsorted(es.t, c.t + 1e-9) - 1  # latest estimate at or before each controller tick
    np.testing.assert_array_equal(c["d_hat"], es["d_hat"][k])
    with pytest.raises(SpacevalError):
        run(rov_plant, ctrl, {"space": LowPassEstimator()}, duration=0.1, feed="nope")


def test_pd_closed_loop_converges_on_the_floor(atmos_plant):
    ctrl = PDController(pose(2.0, 0.2, 0.3), kp=3.0, kd=6.0, kp_att=0.4, kd_att=0.5, planar=True)
    log = run(atmos_plant, ctrl, {}, duration=30.0, x0=pose(1.5, 0.0, 0.0), seed=0)
    x = log.plant["x_true"][-1]
    assert np.hypot(x[0] - 2.0, x[1] - 0.2) < 0.2  # reached despite field, mismatch, noise (no integral)
    assert np.all(log.plant["x_true"][:, 2] == 0.0)


def test_configs_and_logs_are_picklable(atmos_plant):
    cfg = disturbance_plant_config("bluerov2_heavy", alpha=1.31, scale=0.5, seed=3)
    assert pickle.loads(pickle.dumps(cfg)) == cfg
    rates = RunRates()
    assert pickle.loads(pickle.dumps(rates)) == rates
    log = atmos_run(atmos_plant, 0, duration=0.5)
    back = pickle.loads(pickle.dumps(log))
    np.testing.assert_array_equal(back.plant["x_true"], log.plant["x_true"])


def test_plant_config_from_yaml():
    doc = parse_yaml("""
plant:
  kind: bluerov_water
  seed: 7
  disturbance: {scale: 0.5, alpha: 1.31}
  mismatch: {mass_scale: 1.05, cb_offset_m: [0.01, 0, 0]}
  sensor: {position_std_m: 0.002}
  tether: {enabled: false}
""", file="run.yaml")
    cfg = plant_config_from_fields(Fields(doc).sub("plant"))
    assert cfg.seed == 7 and cfg.mismatch.mass_scale == 1.05 and cfg.sensor.position_std_m == 0.002
    assert not cfg.tether.enabled and cfg.current.velocity_w[0] > 0
    assert dict(cfg.notes)["disturbance_scale"] == 0.5
    bad = parse_yaml("plant:\n  kind: bluerov_water\n  mismatch: {mass_scal: 1.0}\n", file="bad.yaml")
    with pytest.raises(SpacevalError, match=r"bad.yaml:3.*mass_scal"):
        plant_config_from_fields(Fields(bad).sub("plant"))
    with pytest.raises(SpacevalError, match="sensor rate"):
        PlantConfig(kind="atmos_floor", sim_rate_hz=100, sensor=__import__("spaceval.sim", fromlist=["x"])
                    .SensorConfig(rate_hz=30))


def test_one_validation_path_per_configuration():
    """The same check fires whether a configuration is built in Python or read from YAML (where the error names
    file, line and field), and a YAML section changes only the fields it names."""
    from spaceval.sim import MismatchConfig, TetherConfig

    with pytest.raises(SpacevalError, match="mass_scale: must be positive"):
        MismatchConfig(mass_scale=0.0)
    bad = parse_yaml("plant:\n  kind: bluerov_water\n  mismatch:\n    mass_scale: -1\n", file="m.yaml")
    with pytest.raises(SpacevalError, match=r"m.yaml:4.*mass_scale.*must be positive"):
        plant_config_from_fields(Fields(bad).sub("plant"))
    bad = parse_yaml("plant:\n  kind: atmos_floor\n  floor: {n_bumps: 1.5}\n", file="f.yaml")
    with pytest.raises(SpacevalError, match=r"f.yaml:3.*n_bumps.*integer"):
        plant_config_from_fields(Fields(bad).sub("plant"))
    bad = parse_yaml("plant:\n  kind: atmos_floor\n  floor: {extent_m: [[0, 5], [1, -1]]}\n", file="e.yaml")
    with pytest.raises(SpacevalError, match=r"e.yaml:3.*extent_m"):
        plant_config_from_fields(Fields(bad).sub("plant"))
    # a tether section without `enabled` keeps the dataclass default (off), as TetherConfig() does
    doc = parse_yaml("plant:\n  kind: bluerov_water\n  tether: {slack_m: 2.0}\n")
    cfg = plant_config_from_fields(Fields(doc).sub("plant"))
    assert cfg.tether == TetherConfig(slack_m=2.0) and not cfg.tether.enabled
    # with a sized disturbance, a section overrides only its fields of the sized configuration
    doc = parse_yaml("plant:\n  kind: bluerov_water\n  disturbance: {scale: 1.0, alpha: 1.2}\n"
                     "  mismatch: {mass_scale: 1.05}\n  tether: {slack_m: 2.0}\n")
    cfg = plant_config_from_fields(Fields(doc).sub("plant"))
    sized = disturbance_plant_config("bluerov2_heavy", alpha=1.2, scale=1.0)
    assert cfg.mismatch == dataclasses.replace(sized.mismatch, mass_scale=1.05)
    assert cfg.tether == dataclasses.replace(sized.tether, slack_m=2.0) and cfg.tether.enabled
    assert cfg.current == sized.current
    with pytest.raises(SpacevalError, match="unknown plant kind 'sub'"):
        make_plant(PlantConfig(kind="sub"))


def test_plant_registry_is_keyed_by_platform():
    from spaceval.platforms import load_platform
    from spaceval.sim import PLANTS, plant_kind

    assert plant_kind(load_platform("atmos")) == PLANTS["atmos"].kind == "atmos_floor"
    assert plant_kind(load_platform("bluerov2_heavy")) == "bluerov_water"
    assert plant_kind(load_platform("cubesat")) == PLANTS["cubesat"].kind == "cubesat_basilisk"


def test_runner_refuses_objects_that_are_not_controllers(atmos_plant):
    with pytest.raises(SpacevalError, match="Controller protocol"):
        run(atmos_plant, object(), {}, duration=0.1)
    with pytest.raises(SpacevalError, match="Estimator protocol"):
        run(atmos_plant, PDController(pose(0, 0, 0), planar=True), {"space": object()}, duration=0.1)
class _PositionRecorder(LowPassEstimator):
    """An estimator whose ``update`` takes the measured position (as the orbital EKF's does)."""

    def __init__(self) -> None:
        super().__init__()
        self.positions: list[np.ndarray] = []

    def update(self, t, z, u, q, p=None):
        self.positions.append(np.array(p))
        return super().update(t, z, u, q)


def test_estimators_that_take_a_position_get_the_measured_one(atmos_plant):
    rec, plain = _PositionRecorder(), LowPassEstimator()
    log = run(atmos_plant, PDController(pose(2.0, 0.2, 0.3), planar=True), {"space": rec, "other": plain},
              duration=1.0, x0=pose(1.5, 0.0, 0.0), seed=3)
    P = np.array(rec.positions)
    assert P.shape == (len(log.streams["estimate/space"]), 3)
    # the measured (noisy) position at the estimator ticks: the plant log holds it at the same times
    t_est = log.streams["estimate/space"].t
    idx = np.searchsorted(log.plant.t, t_est)
    np.testing.assert_array_equal(P, log.plant["x_meas"][idx, 0:3])
