"""The fast closed-loop path equals the step-by-step one it replaced (fixed seeds, tight tolerances).

* plant blocks: one compiled call per controller period (CasADi: thruster lag and geometry, the ticks, the
  sensor inlined) against the plants' own per-tick Python path (``ThrusterStage.advance_many``, ``_sim_step`` /
  ``_external_disturbance`` / ``_true_xdot`` with the disturbance models on floats, one sensor sample per call);
* the sensor's CasADi sample against the scalar algorithm written out here (the previous implementation);
* the EKF's ``update_many`` against ``update`` one by one;
* the runner's block loop against a plant that only implements the ``Plant`` protocol (one step per tick).
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
import pytest

from spaceval.control.ekf import DisturbanceEKF, EKFSettings
from spaceval.models.factory import nominal_model
from spaceval.models.quaternion import qmul_c, quat_from_euler, rotmat_c
from spaceval.platforms.loader import load_platform
from spaceval.sim import SensorConfig, disturbance_plant_config, make_plant, run
from spaceval.sim.sensors import MocapSensor
from tests.sim_doubles import LowPassEstimator, PDController

CASES = {"atmos": (1.5, 0.0, 0.0, 0.3), "bluerov2_heavy": (1.0, 0.0, -0.5, 5.0)}


def _x0(x, y, z):
    return np.concatenate([[x, y, z], quat_from_euler(np.array([0.0, 0.0, 0.2])), np.zeros(6)])


def _stepwise(plant):
    """The same plant on the per-tick Python path."""
    plant.compiled_step = False
    plant._inline_sensor = False
    return plant


@pytest.mark.parametrize("platform", list(CASES))
def test_compiled_block_equals_the_step_by_step_plant(platform):
    x, y, z, scale = CASES[platform]
    cfg = disturbance_plant_config(platform, alpha=1.31, scale=1.0, seed=0)
    fast, slow = make_plant(cfg), _stepwise(make_plant(cfg))
    assert fast.compiled_step and fast._inline_sensor
    fast.reset(_x0(x, y, z), 4)
    slow.reset(_x0(x, y, z), 4)
    rng = np.random.default_rng(1)
    for i in range(120):  # 6 s in blocks of 5 ticks, a few odd-sized ones
        u = scale * rng.uniform(-1.0, 1.0, 6)
        n = (1, 3, 7)[i % 3] if i % 10 == 0 else 5
        a, b = fast.advance(u, n), slow.advance(u, n)
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.x_meas, b.x_meas, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(a.t_meas, b.t_meas)
        np.testing.assert_array_equal(a.thruster_forces, b.thruster_forces)  # the lag: the same arithmetic
        np.testing.assert_allclose(a.applied, b.applied, rtol=0, atol=1e-14)  # G μ summed in another order
        np.testing.assert_allclose(a.disturbance, b.disturbance, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.disturbance_equivalent, b.disturbance_equivalent, rtol=0, atol=1e-9)
    assert np.abs(a.disturbance).max() > 0.01  # the field / current and tether were on
    ia, ib = fast.info, slow.info
    np.testing.assert_allclose(ia.disturbance_equivalent, ib.disturbance_equivalent, atol=1e-9)
    assert ia.t == ib.t == pytest.approx(fast.t)



@pytest.mark.parametrize("platform", list(CASES))
@pytest.mark.parametrize("kind", ["stuck_on", "weakened"])
def test_compiled_block_with_a_fault_and_an_added_wrench_equals_the_step_by_step_plant(platform, kind):
    """The fault starts inside a block (μ_cmd changes from that step on) and a gust profile is added."""
    import dataclasses

    from spaceval.sim.config import ThrusterFaultConfig, WrenchProfileConfig

    x, y, z, scale = CASES[platform]
    cfg = disturbance_plant_config(platform, alpha=1.31, scale=1.0, seed=0)
    thr = dataclasses.replace(cfg.thrusters, fault=ThrusterFaultConfig(kind=kind, thruster=2, t_start_s=0.93,
                                                                        factor=0.4))
    wrench = WrenchProfileConfig(profile="gusts", amplitude=(0.3, -0.2, 0.1, 0.01, 0.02, 0.03), start_s=0.2,
                                 period_s=1.0, width_s=0.5)
    cfg = dataclasses.replace(cfg, thrusters=thr, wrench=wrench)
    fast, slow = make_plant(cfg), _stepwise(make_plant(cfg))
    fast.reset(_x0(x, y, z), 5)
    slow.reset(_x0(x, y, z), 5)
    rng = np.random.default_rng(2)
    for _ in range(40):  # 2 s
        u = scale * rng.uniform(-1.0, 1.0, 6)
        a, b = fast.advance(u, 5), slow.advance(u, 5)
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.x_meas, b.x_meas, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(a.thruster_forces, b.thruster_forces)
        np.testing.assert_array_equal(a.thruster_commands, b.thruster_commands)
        np.testing.assert_allclose(a.applied, b.applied, rtol=0, atol=1e-14)
        np.testing.assert_allclose(a.disturbance, b.disturbance, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.disturbance_equivalent, b.disturbance_equivalent, rtol=0, atol=1e-9)
    assert fast.thrusters.fault_active and slow.thrusters.fault_active


def _scalar_mocap(cfg, planar, X, t, rng):
    """The previous sensor, sample by sample on floats (sensors.py before the compiled sample)."""
    h = 1.0 / cfg.rate_hz
    w = max(1, int(round(cfg.velocity_window_s / h))) if cfg.velocity_window_s > 0 else 1
    beta = 1.0 if cfg.lowpass_tau_s <= 0 else 1.0 - math.exp(-h / cfg.lowpass_tau_s)
    noise = rng.standard_normal((2048, 6))
    hist, nu, out = deque(maxlen=w + 1), list(X[0, 7:13]), []
    for k in range(X.shape[0]):
        xs, n = X[k].tolist(), noise[k].tolist()
        sp, sa = cfg.position_std_m, cfg.attitude_std_rad
        p = [xs[0] + sp * n[0], xs[1] + sp * n[1], xs[2] if planar else xs[2] + sp * n[2]]
        dth = [0.0, 0.0, sa * n[5]] if planar else [sa * n[3], sa * n[4], sa * n[5]]
        ang = math.sqrt(sum(v * v for v in dth))
        q = xs[3:7]
        if ang > 0:
            s = math.sin(0.5 * ang) / ang
            q = qmul_c(q, [math.cos(0.5 * ang), s * dth[0], s * dth[1], s * dth[2]])
        nq = math.sqrt(sum(v * v for v in q))
        q = [v / nq for v in q]
        q = [-v for v in q] if q[0] < 0 else q
        hist.append((p, q))
        m = len(hist) - 1
        if k > 0 and m >= 1:
            p0, q0 = hist[0]
            dt = m * h
            vW = [(p[i] - p0[i]) / dt for i in range(3)]
            R = rotmat_c(hist[m // 2 + m % 2][1] if m > 1 else q)
            vB = [R[0][j] * vW[0] + R[1][j] * vW[1] + R[2][j] * vW[2] for j in range(3)]
            dq = qmul_c([q0[0], -q0[1], -q0[2], -q0[3]], q)
            sg = 2.0 / dt if dq[0] >= 0 else -2.0 / dt
            raw = [*vB, sg * dq[1], sg * dq[2], sg * dq[3]]
            if planar:
                raw[2] = raw[3] = raw[4] = 0.0
            nu = [a + beta * (r - a) for a, r in zip(nu, raw, strict=True)]
        out.append(p + q + nu)
    return np.array(out)


@pytest.mark.parametrize("planar", [False, True])
@pytest.mark.parametrize("cfg", [SensorConfig(), SensorConfig(velocity_window_s=0.05, lowpass_tau_s=0.0),
                                 SensorConfig(attitude_std_rad=0.0)])
def test_compiled_sensor_sample_equals_the_scalar_algorithm(cfg, planar):
    rng = np.random.default_rng(3)
    n = 200
    X = np.zeros((n, 13))
    X[:, 0:3] = np.cumsum(0.01 * rng.standard_normal((n, 3)), axis=0)
    yaw = np.cumsum(0.02 * rng.standard_normal(n))
    q = np.array([quat_from_euler(np.array([0.0 if planar else 0.1 * np.sin(a), 0.0, a])) for a in yaw])
    X[:, 3:7] = q
    X[:, 7:13] = rng.standard_normal((n, 6))
    if planar:
        X[:, 2] = 0.0
    t = 0.01 * np.arange(n)
    expected = _scalar_mocap(cfg, planar, X, t, np.random.default_rng(9))
    sensor = MocapSensor(cfg, planar)
    sensor.reset(0.0, X[0], np.random.default_rng(9))
    got = [sensor.latest().x]
    k = 1
    while k < n:  # chopped into uneven blocks: the realisation does not depend on it
        c = min(n - k, 1 + k % 4)
        got.extend(sensor.update_many(t[k:k + c], X[k:k + c])[0])
        k += c
    np.testing.assert_allclose(np.array(got), expected, rtol=0, atol=1e-12)


@pytest.mark.parametrize("platform", ["bluerov2_heavy", "atmos"])
def test_ekf_update_many_equals_updates_one_by_one(platform):
    model = nominal_model(load_platform(platform), orbital=True)
    a, b = DisturbanceEKF(model, EKFSettings()), DisturbanceEKF(model, EKFSettings())
    rng = np.random.default_rng(2)
    t0 = 0.0
    for i in range(30):
        k = 1 + i % 3
        t = t0 + 0.02 * np.arange(k)
        t0 = t[-1] + 0.02
        Z, u, P = 0.1 * rng.standard_normal((k, 6)), rng.standard_normal(6), rng.standard_normal((k, 3))
        Q = np.array([quat_from_euler(np.array([0.0, 0.0, v])) for v in rng.uniform(-3, 3, k)])
        one = [a.update(t[j], Z[j], u, Q[j], p=P[j]) for j in range(k)]
        blk = b.update_many(t, Z, u, Q, p=P)
        np.testing.assert_array_equal(blk.x, np.array([e.x for e in one]))
        np.testing.assert_array_equal(blk.P_diag, np.array([np.diag(e.P) for e in one]))
        np.testing.assert_array_equal(blk.nis, np.array([e.nis for e in one]))
    np.testing.assert_array_equal(a.P, b.P)
    assert a.n_updates == b.n_updates == 60 and a.t == b.t


class _ProtocolOnly:
    """A plant seen only through the ``Plant`` protocol (no ``advance``): the runner steps it tick by tick."""

    def __init__(self, plant):
        self._p = plant
        self.name, self.dt, self.config, self.platform = plant.name, plant.dt, plant.config, plant.platform

    t = property(lambda self: self._p.t)
    state = property(lambda self: self._p.state)
    info = property(lambda self: self._p.info)
    n_thrusters = property(lambda self: self._p.n_thrusters)

    def reset(self, x0, seed=None):
        return self._p.reset(x0, seed)

    def step(self, u, duration):
        self._p.step(u, duration)

    def measure(self):
        return self._p.measure()


def test_runner_blocks_equal_ticking_one_by_one():
    cfg = disturbance_plant_config("bluerov2_heavy", alpha=1.31, scale=1.0, seed=0)
    target = np.concatenate([[1.3, 0.2, -0.5], quat_from_euler(np.array([0.0, 0.0, 0.3])), np.zeros(6)])
    logs = []
    for plant in (make_plant(cfg), _ProtocolOnly(make_plant(cfg))):
        ctrl = PDController(target, kp=20.0, kd=30.0, kp_att=5.0, kd_att=5.0)
        ests = {"space": LowPassEstimator(), "underwater": LowPassEstimator(0.2)}
        logs.append(run(plant, ctrl, ests, duration=2.0, x0=_x0(1.0, 0.0, -0.5), seed=3))
    a, b = logs
    for name, st in a.streams.items():
        np.testing.assert_array_equal(st.t, b.streams[name].t)
        for key, arr in st.data.items():
            if arr.dtype.kind in "fc":
                np.testing.assert_allclose(arr, b.streams[name].data[key], rtol=0, atol=1e-9, err_msg=f"{name}/{key}")
            else:
                np.testing.assert_array_equal(arr, b.streams[name].data[key], err_msg=f"{name}/{key}")
    assert len(a.plant) == 201 and len(a.control) == 40


def test_slower_sensor_is_sampled_and_held_within_blocks():
    import dataclasses

    cfg = disturbance_plant_config("atmos", alpha=1.31, scale=1.0, seed=0)
    cfg = dataclasses.replace(cfg, sensor=dataclasses.replace(cfg.sensor, rate_hz=50.0))
    fast, slow = make_plant(cfg), make_plant(cfg)
    assert not fast._inline_sensor
    fast.reset(_x0(1.5, 0.0, 0.0), 2)
    slow.reset(_x0(1.5, 0.0, 0.0), 2)
    u = np.array([0.3, -0.2, 0.0, 0.0, 0.0, 0.02])
    for _ in range(6):  # blocks of 5 ticks start on even and odd ticks in turn
        blk = fast.advance(u, 5)
        for j in range(5):
            slow.step(u, slow.dt)
            m = slow.measure()
            assert blk.t_meas[j] == pytest.approx(m.t) and m.t == pytest.approx(0.02 * math.floor(slow.t / 0.02 + 1e-9))
            np.testing.assert_allclose(blk.x_meas[j], m.x, rtol=0, atol=1e-12)
