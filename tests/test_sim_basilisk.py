"""The Basilisk CubeSat plant: frames against Basilisk's own conversions, and the open-loop cross-check of
Basilisk's relative motion against spaceval's Hill-frame model (CW + Hill rotation) over the 90 s mission."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from spaceval.errors import SpacevalError
from spaceval.models.integrators import compiled_rk4_step
from spaceval.models.quaternion import quat_angle_between, quat_from_euler, rotate, rotmat_c
from spaceval.models.rigid_body import SpaceRobotModel
from spaceval.platforms import load_platform
from spaceval.sim import disturbance_plant_config, make_plant
from spaceval.sim.config import MismatchConfig, SensorConfig, ThrusterConfig
from spaceval.sim.cubesat_basilisk import (
    BasiliskPlantConfig,
    CubeSatBasiliskPlant,
    SpaceDisturbance,
    SpaceDisturbanceConfig,
    _dcm_to_quat,
    _frame_functions,
    _mrp_to_dcm,
    basilisk_plant_config,
    hill_force_inertial,
    inertial_state,
    payload_view,
    relative_state,
)
from spaceval.sim.registry import plant_kind

pytest.importorskip("Basilisk")  # a required dependency: this only makes a broken install read clearly

CUBESAT = load_platform("cubesat")
IDEAL = {"thrusters": ThrusterConfig(), "sensor": SensorConfig(enabled=False), "mismatch": MismatchConfig()}


def _x0() -> np.ndarray:
    q = quat_from_euler(np.array([0.1, -0.2, 0.3]))
    return np.concatenate([[2.0, 0.5, -0.3], q, [0.01, -0.005, 0.002], [0.01, -0.02, 0.015]])


def _profile(t: float) -> np.ndarray:
    """A body-wrench command [N, N·m] that turns the CubeSat through large angles and moves it metres."""
    f = 0.3 * np.sin(2 * np.pi * t / np.array([30.0, 23.0, 37.0]) + np.array([0.0, 1.0, 2.0]))
    tau = 0.004 * np.sin(2 * np.pi * t / np.array([20.0, 17.0, 26.0]) + np.array([0.5, 1.5, 2.5]))
    return np.concatenate([f, tau])


def test_mrp_and_quaternion_conversions_agree_with_basilisk() -> None:
    from Basilisk.utilities import RigidBodyKinematics as rbk

    rng = np.random.default_rng(0)
    for _ in range(20):
        s = rng.uniform(-1, 1, 3) * rng.uniform(0.05, 1.0)
        C = np.array(_mrp_to_dcm(list(s)))
        assert np.allclose(C, rbk.MRP2C(s), atol=1e-14)
        # the quaternion of R = Cᵀ (body → N) has Basilisk's Euler parameters of C
        q = np.array(_dcm_to_quat(C.T.tolist()))
        ep = np.asarray(rbk.C2EP(C), float)
        assert np.allclose(q, ep * np.sign(ep[0]), atol=1e-12)


def test_relative_state_agrees_with_rv2hill_and_inverts() -> None:
    from Basilisk.utilities import RigidBodyKinematics as rbk
    from Basilisk.utilities import orbitalMotion

    mu, a = CUBESAT.orbit.mu, CUBESAT.orbit.earth_radius + CUBESAT.orbit.altitude
    # a chief somewhere on an inclined, slightly eccentric orbit: nothing about the frames is axis-aligned
    oe = orbitalMotion.ClassicElements()
    oe.a, oe.e, oe.i, oe.Omega, oe.omega, oe.f = a, 0.01, 0.7, 0.4, 1.1, 2.0
    r_c, v_c = orbitalMotion.elem2rv(mu, oe)
    x = _x0()
    r_d, v_d, C_BN, w_BN = inertial_state(r_c, v_c, x)
    rho, rho_dot = orbitalMotion.rv2hill(np.array(r_c), np.array(v_c), r_d, v_d)
    assert np.allclose(rho, x[0:3], atol=1e-8)
    xr = np.array(relative_state(list(r_c), list(v_c), list(r_d), list(v_d), list(rbk.C2MRP(C_BN)), list(w_BN)))
    assert np.allclose(xr[0:3], x[0:3], atol=1e-8) and np.allclose(xr[7:13], x[7:13], atol=1e-10)
    assert quat_angle_between(xr[3:7], x[3:7]) < 1e-10
    # rv2hill's Hill-frame velocity is the world-frame velocity R(q) v_B of the 13-state
    assert np.allclose(rotate(x[3:7], x[7:10]), rho_dot, atol=1e-10)


def test_the_compiled_frame_functions_agree_with_the_float_ones() -> None:
    """The plant converts Basilisk's payloads with the CasADi form of the frame functions (Shepperd's branches by
    ``if_else``): the same numbers as the float form, at random attitudes and at half-turns about each axis (each
    of Shepperd's four branches), with the quaternion's sign continued from the previous one."""
    from Basilisk.utilities import RigidBodyKinematics as rbk

    to_hill, force_N = _frame_functions()
    rng = np.random.default_rng(1)
    mu, a = CUBESAT.orbit.mu, CUBESAT.orbit.earth_radius + CUBESAT.orbit.altitude
    r_c, v_c = np.array([a, 10.0, -3.0]), np.array([1.0, math.sqrt(mu / a), 2.0])
    turns = [np.array([math.pi - 1e-3, 0.0, 0.0]), np.array([0.0, math.pi - 1e-3, 0.0]),
             np.array([0.0, 0.0, math.pi - 1e-3]), np.zeros(3)]
    branches = set()
    for k in range(24):
        rpy = turns[k] if k < 4 else rng.uniform(-math.pi, math.pi, 3)
        x = np.concatenate([rng.uniform(-50, 50, 3), quat_from_euler(rpy), rng.uniform(-0.1, 0.1, 3),
                            rng.uniform(-0.2, 0.2, 3)])
        r_d, v_d, C_BN, w_BN = inertial_state(r_c, v_c, x)
        sigma = np.asarray(rbk.C2MRP(C_BN), float)
        deputy = np.concatenate([r_d, v_d, rng.normal(size=6), sigma, w_BN])  # r_CN, v_CN: not read
        ref = np.array(relative_state(list(r_c), list(v_c), list(r_d), list(v_d), list(sigma), list(w_BN)))
        R = np.array(rotmat_c(list(x[3:7])))  # what relative_state converts back
        branches.add(int(np.argmax([np.trace(R), *np.diag(R)])))
        for q_prev, sign in ((ref[3:7], 1.0), (-ref[3:7], -1.0)):
            got = np.asarray(to_hill(np.concatenate([r_c, v_c]), deputy, q_prev)).ravel()
            assert np.allclose(got[[0, 1, 2, *range(7, 13)]], ref[[0, 1, 2, *range(7, 13)]], rtol=0, atol=1e-9)
            assert np.allclose(got[3:7], sign * ref[3:7], rtol=0, atol=1e-12)
        F = rng.normal(size=3)
        assert np.allclose(np.asarray(force_N(np.concatenate([r_c, v_c]), F, 0.005)).ravel(),
                           hill_force_inertial(list(r_c), list(v_c), list(F), 0.005), rtol=0, atol=1e-15)
    assert branches == {0, 1, 2, 3}


def test_the_plant_reads_what_basilisk_s_api_reads_and_keeps_its_clock() -> None:
    """The arrays over the message payloads give the states that ``.read()`` gives, after every step; the
    commands written into them reach the effector (the deputy accelerates as F/m); Basilisk's clock is the
    plant's (one task pass per tick)."""
    cfg = basilisk_plant_config(CUBESAT, alpha=1.2, scale=1.0, sensor=SensorConfig(enabled=False))
    plant = make_plant(cfg)
    x0 = _x0()
    plant.reset(x0, 0)
    b = plant._bsk
    for k in range(1, 31):
        plant.step(_profile(0.01 * k), 0.01)
        s = plant.inertial_states()
        x = np.array(relative_state(list(s["r_chief"]), list(s["v_chief"]), list(s["r_deputy"]),
                                    list(s["v_deputy"]), list(s["sigma_BN"]), list(s["omega_BN_B"])))
        xp = plant.state
        assert np.allclose(xp[[0, 1, 2, *range(7, 13)]], x[[0, 1, 2, *range(7, 13)]], rtol=0, atol=1e-9)
        assert quat_angle_between(xp[3:7], x[3:7]) < 1e-12
        assert b["total"].CurrentNanos == k * b["dt_ns"]
    with pytest.raises(SpacevalError, match="payload"):
        payload_view(b["msgs"][0], 100)


def test_the_analytic_chief_is_basilisk_s_point_mass_chief() -> None:
    """The plant takes the chief's orbit as its exact Keplerian solution (a circle at the mean motion) instead of
    integrating it: Basilisk's own point-mass chief, built and stepped through its documented API
    (SimulationBaseClass, ExecuteSimulation) from the same start, stays within 1e-6 m and 1e-9 m/s of it over
    95 s (the relative states inherit that: three orders below the cross-check's bound)."""
    from Basilisk.simulation import spacecraft
    from Basilisk.utilities import SimulationBaseClass, macros, simIncludeGravBody

    from spaceval.sim.cubesat_basilisk import chief_state

    o = CUBESAT.orbit
    a = o.earth_radius + o.altitude
    sim = SimulationBaseClass.SimBaseClass()
    proc = sim.CreateNewProcess("p")
    proc.addTask(sim.CreateNewTask("t", macros.sec2nano(0.01)))
    grav = simIncludeGravBody.gravBodyFactory()
    earth = grav.createEarth()
    earth.isCentralBody = True
    earth.mu = o.mu
    chief = spacecraft.Spacecraft()
    chief.pointMassTranslationalOnly = True
    r0, v0 = chief_state(0.0, a, o.mean_motion)
    chief.hub.r_CN_NInit = [[c] for c in r0]
    chief.hub.v_CN_NInit = [[c] for c in v0]
    grav.addBodiesTo(chief)
    sim.AddModelToTask("t", chief)
    sim.InitializeSimulation()
    worst_r = worst_v = 0.0
    for k in range(1, 20):
        sim.ConfigureStopTime(macros.sec2nano(5.0 * k))
        sim.ExecuteSimulation()
        s = chief.scStateOutMsg.read()
        r, v = chief_state(5.0 * k, a, o.mean_motion)
        worst_r = max(worst_r, float(np.abs(np.array(s.r_BN_N) - r).max()))
        worst_v = max(worst_v, float(np.abs(np.array(s.v_BN_N) - v).max()))
    assert math.isclose(s.r_BN_N[1], a * math.sin(o.mean_motion * 95.0), rel_tol=1e-9)  # it moved 710 km
    assert worst_r < 1e-6 and worst_v < 1e-9, (worst_r, worst_v)


def test_a_campaign_s_added_wrench_acts_on_the_basilisk_plant() -> None:
    """The campaigns' added wrench profile (``wrench:``) acts on the CubeSat as on the other plants: the block path
    gives what the generic tick-by-tick path gives, and the deputy accelerates by the added force over its mass."""
    from spaceval.sim.config import WrenchProfileConfig
    from spaceval.sim.plant import BasePlant

    amp = (0.2, -0.1, 0.05, 0.0, 0.0, 0.001)
    cfg = replace(basilisk_plant_config(CUBESAT, alpha=1.2, scale=0.0, **IDEAL),
                  wrench=WrenchProfileConfig(profile="constant", amplitude=amp))
    a, b, c = make_plant(cfg), make_plant(cfg), make_plant(replace(cfg, wrench=WrenchProfileConfig()))
    b.__class__ = type("TickByTick", (CubeSatBasiliskPlant,), {"_simulate": BasePlant._simulate})
    x0 = np.concatenate([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], np.zeros(6)])
    for p in (a, b, c):
        p.reset(x0, 0)
    for _ in range(20):
        A, B = a.advance(np.zeros(6), 5), b.advance(np.zeros(6), 5)
        c.advance(np.zeros(6), 5)
        for f in ("x", "x_meas", "applied", "disturbance"):
            assert np.array_equal(getattr(A, f), getattr(B, f)), f
    assert np.allclose(A.disturbance[-1], amp)
    # 1 s of the added force: F/m, up to the CW terms and the few mrad the added torque turns the body axes by
    dv = a.state[7:10] - c.state[7:10]
    assert np.allclose(dv, np.array(amp[:3]) / a.true_rigid_body.mass * 1.0, rtol=1e-2, atol=1e-6), dv


@pytest.mark.parametrize("scale, sensor_hz", [(1.0, 100.0), (0.0, 50.0)])
def test_a_block_of_ticks_gives_what_the_generic_tick_by_tick_path_gives(scale: float, sensor_hz: float) -> None:
    """The plant's own block path (Basilisk per tick; the disturbance, the equivalent disturbance and — sensor at
    every tick — the thrusters' lag and geometry and the sensor's samples of the block at once) against the base
    class's generic path (the thruster stage in NumPy, every signal tick by tick), from the same start: the same
    states, measurements and signals — to the bit with the sensor at every other tick (the thrusters then run in
    NumPy on both), to rounding with the sensor at every tick; with and without the disturbance."""
    from spaceval.sim.plant import BasePlant

    cfg = basilisk_plant_config(CUBESAT, alpha=1.2, scale=scale, seed=0, sensor=SensorConfig(rate_hz=sensor_hz))
    a, b = make_plant(cfg), make_plant(cfg)
    b.__class__ = type("TickByTick", (CubeSatBasiliskPlant,), {"_simulate": BasePlant._simulate,
                                                               "_advance": BasePlant._advance})
    a.reset(_x0(), 0)
    b.reset(_x0(), 0)
    exact = sensor_hz != cfg.sim_rate_hz
    rng = np.random.default_rng(0)
    for k in range(24):
        u = rng.uniform(-1, 1, 6) * np.array([0.5, 0.5, 0.5, 0.05, 0.05, 0.05])
        n = (5, 2, 3, 1)[k % 4]
        A, B = a.advance(u, n), b.advance(u, n)
        assert np.array_equal(A.t, B.t) and np.array_equal(A.thruster_forces, B.thruster_forces)
        for f in ("x", "x_meas", "applied", "disturbance"):
            if exact:
                assert np.array_equal(getattr(A, f), getattr(B, f)), f
            else:  # rounding: the compiled thruster stage sums G μ in another order than NumPy
                assert np.allclose(getattr(A, f), getattr(B, f), rtol=0, atol=1e-13), f
        assert np.allclose(A.disturbance_equivalent, B.disturbance_equivalent, rtol=0, atol=1e-12)
        assert np.allclose(a.state, b.state, rtol=0, atol=0 if exact else 1e-13) and a.t == b.t
    assert (np.abs(A.disturbance).max() > 0) == (scale > 0)  # the disturbance is on when asked for
    assert np.abs(A.x_meas - A.x).max() > 0  # the sensor is noisy


def _open_loop(plant: CubeSatBasiliskPlant, models: dict[str, SpaceRobotModel], duration: float = 90.0,
               chunk: float = 0.05) -> dict[str, dict[str, float]]:
    """Fly the profile open loop on Basilisk and on each of ``models`` (RK4 at the plant step) with the same
    delivered wrench and disturbance per step; return the largest errors per model."""
    x0 = _x0()
    plant.reset(x0, 0)
    steps = {k: compiled_rk4_step(m, plant.dt) for k, m in models.items()}
    xs = {k: x0.copy() for k in models}
    worst = {k: {"position_m": 0.0, "attitude_rad": 0.0, "velocity_mps": 0.0, "rate_radps": 0.0} for k in models}
    n_chunks = int(round(duration / chunk))
    per = int(round(chunk / plant.dt))
    moved = 0.0
    for i in range(n_chunks):
        u = _profile(i * chunk)
        for _ in range(per):
            d = np.array(plant.disturbance.wrench(plant.t))
            plant.step(u, plant.dt)
            for k, step in steps.items():
                xs[k] = step(xs[k], plant.thrusters.applied, d)
        xb = plant.state
        for k, x in xs.items():
            w = worst[k]
            w["position_m"] = max(w["position_m"], float(np.abs(xb[0:3] - x[0:3]).max()))
            w["attitude_rad"] = max(w["attitude_rad"], float(quat_angle_between(xb[3:7], x[3:7])))
            w["velocity_mps"] = max(w["velocity_mps"], float(np.abs(xb[7:10] - x[7:10]).max()))
            w["rate_radps"] = max(w["rate_radps"], float(np.abs(xb[10:13] - x[10:13]).max()))
        moved = max(moved, float(np.abs(xb[0:3] - x0[0:3]).max()))
    turned = float(quat_angle_between(plant.state[3:7], x0[3:7]))
    for w in worst.values():
        w["moved_m"], w["turned_rad"] = moved, turned
    return worst


@pytest.fixture(scope="module")
def cross_check() -> dict[str, dict[str, float]]:
    """One Basilisk run with mismatched mass and inertia, a CG offset and the disturbance force (Hill) and
    torque (body) at S = 1 on top of the thrust profile, against the plant's true Hill-frame model with and
    without the Hill frame's rotation in the attitude equation."""
    cfg = basilisk_plant_config(CUBESAT, alpha=1.2, scale=1.0, thrusters=ThrusterConfig(),
                                sensor=SensorConfig(enabled=False))
    plant = make_plant(cfg)
    rb = plant.true_rigid_body
    out = _open_loop(plant, {"hill": SpaceRobotModel(rb, CUBESAT.orbit),
                             "no_hill_rotation": SpaceRobotModel(rb, CUBESAT.orbit, hill_rotation=False)})
    print({k: {kk: f"{vv:.3g}" for kk, vv in v.items()} for k, v in out.items()})
    return out


def test_basilisk_matches_the_hill_frame_model_over_90_s(cross_check) -> None:
    """Bound: 1 mm and 1e-5 rad (the issue's 1 cm, tightened). Derivation (docs/validation.md): the CW equations
    drop terms of order n² |ρ|² / a ≈ 2.5e-9 m/s² at the |ρ| ≈ 130 m this run reaches (≈ 1e-5 m over 90 s);
    both sides integrate with RK4 at 10 ms with the wrench held over each step (Basilisk holds the disturbance force fixed in N, the model
    in H: with the Hill axes taken at mid-step the difference is second order in n·dt); |r| ≈ 7e6 m carries
    ~1e-9 m of rounding. A wrench landing one step late would already give F/m·dt·90 s ≈ 1.6 cm."""
    w = cross_check["hill"]
    assert w["moved_m"] > 0.5 and w["turned_rad"] > 0.3, w  # the profile exercises the dynamics
    assert w["position_m"] < 1e-3, w
    assert w["velocity_mps"] < 1e-4, w
    assert w["attitude_rad"] < 1e-5, w
    assert w["rate_radps"] < 1e-6, w


def test_the_hill_frame_rotation_matters_in_the_attitude_equation(cross_check) -> None:
    """Neglecting the Hill frame's rotation (n ≈ 1.06e-3 rad/s) in the attitude equation — as spaceval's model
    did before — leaves an attitude error far above the cross-check's bound over 90 s."""
    w = cross_check["no_hill_rotation"]
    assert w["attitude_rad"] > 100 * max(cross_check["hill"]["attitude_rad"], 1e-6)


def test_disturbance_stays_inside_its_peaks_and_reaches_them() -> None:
    cfg = SpaceDisturbanceConfig(force_peak_n=(0.4, 0.3, 0.2), torque_peak_nm=(0.01, 0.005, 0.0))
    peaks = np.array([*cfg.force_peak_n, *cfg.torque_peak_nm])
    d = SpaceDisturbance(cfg, np.random.default_rng(3))
    W = np.array([d.wrench(t) for t in np.arange(0.0, 600.0, 0.5)])
    assert np.all(np.abs(W) <= peaks + 1e-12)
    assert np.all(np.abs(W[:, :5]).max(axis=0) > 0.6 * peaks[:5])
    assert np.all(W[:, 5] == 0.0)
    with pytest.raises(SpacevalError):
        SpaceDisturbanceConfig(force_peak_n=(-1.0, 0.0, 0.0))


def test_disturbance_scale_sizes_the_peaks_and_the_registry_picks_basilisk() -> None:
    assert plant_kind(CUBESAT) == "cubesat_basilisk"
    cfg = disturbance_plant_config("cubesat", alpha=1.3, scale=0.5, seed=2)
    assert isinstance(cfg, BasiliskPlantConfig)
    assert np.allclose(cfg.space_disturbance.force_peak_n, 0.5 * 1.3 * CUBESAT.D_bar[:3])
    assert np.allclose(cfg.space_disturbance.torque_peak_nm, 0.5 * 1.3 * CUBESAT.D_bar[3:])
    assert cfg.mismatch.mass_scale != 1.0 and cfg.thrusters.gain_std > 0  # mismatch on top, as for the others
    assert cfg.as_dict()["notes"]["disturbance_scale"] == 0.5
    with pytest.raises(SpacevalError, match="mass_scale, inertia_scale and cg_offset_m"):
        BasiliskPlantConfig(mismatch=MismatchConfig(linear_damping_scale=1.2))
    with pytest.raises(SpacevalError, match="orbit"):
        basilisk_plant_config("atmos", alpha=1.0)


def test_mismatch_reaches_basilisk_and_the_equivalent_disturbance_sees_it() -> None:
    """A 10 % heavier plant: Basilisk's hub accelerates 1/1.1 as fast, and the EKF's target (the equivalent
    disturbance of the nominal model) is the missing force, ≈ −0.1/1.1 · F in the world frame."""
    F = np.array([0.5, 0.0, 0.0, 0.0, 0.0, 0.0])
    x0 = np.concatenate([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0, 0.0], np.zeros(6)])  # at the chief: CW terms ≈ 0
    v = {}
    for scale in (1.0, 1.1):
        plant = make_plant(BasiliskPlantConfig(thrusters=ThrusterConfig(), sensor=SensorConfig(enabled=False),
                                               mismatch=MismatchConfig(mass_scale=scale)))
        plant.reset(x0, 0)
        plant.step(F, 1.0)
        v[scale] = plant.state[7]
        if scale != 1.0:
            d_eq = plant.info.disturbance_equivalent
            assert d_eq[0] == pytest.approx(-F[0] * 0.1 / 1.1, rel=1e-3)
    assert v[1.0] == pytest.approx(F[0] / CUBESAT.rigid_body.mass * 1.0, rel=1e-5)
    assert v[1.1] / v[1.0] == pytest.approx(1 / 1.1, rel=1e-5)


def test_sensor_and_reset_are_seeded_like_the_other_plants() -> None:
    cfg = basilisk_plant_config(CUBESAT, alpha=1.2, scale=0.5, seed=0)
    plant = make_plant(cfg)
    meas = []
    for seed in (4, 4, 5):
        plant.reset(_x0(), seed)
        plant.step(np.array([0.2, 0, 0, 0, 0.001, 0]), 0.5)
        meas.append(plant.measure().x)
    assert np.array_equal(meas[0], meas[1]) and not np.array_equal(meas[0], meas[2])
    assert np.abs(meas[0][0:3] - plant.state[0:3]).max() < 0.01  # mm-level pose noise, Hill frame
    assert math.isclose(plant.t, 0.5)


def test_closed_loop_ekf_on_basilisk_recovers_the_disturbance() -> None:
    """Runner + PD double + the pipeline's orbital EKF (M_sp with CW terms, fed the measured position) on the
    Basilisk plant with a constant disturbance and nothing else, the CubeSat held at an attitude 0.37 rad away
    from the Hill axes: the estimate converges to the true force (Hill frame) and torque (body). Mixing up the
    body and Hill frames anywhere would leave ≈ 0.37·|F| ≈ 0.25 N of error."""
    from spaceval.control.ekf import DisturbanceEKF
    from spaceval.models.factory import nominal_model
    from spaceval.sim import run
    from spaceval.validation.scenario import ekf_settings

    from .sim_doubles import PDController

    cfg = basilisk_plant_config(CUBESAT, alpha=1.2, scale=0.5, seed=0, mismatch=MismatchConfig(),
                                thrusters=ThrusterConfig(), bias_fraction=1.0)
    plant = make_plant(cfg)
    x0 = _x0()
    x0[7:] = 0.0
    ctrl = PDController(x0, kp=4.0, kd=8.0, kp_att=0.5, kd_att=0.6)
    ekf = DisturbanceEKF(nominal_model(CUBESAT, orbital=True), ekf_settings(cfg))
    assert ekf.model.mean_motion is not None
    log = run(plant, ctrl, {"space": ekf}, duration=30.0, x0=x0, seed=1)
    est = log.streams["estimate/space"]
    keep = est.t >= 10.0  # after the filter's convergence
    d_true = np.array([plant.disturbance.wrench(t) for t in est.t[keep]])
    # the estimate is noisy (differentiated mocap poses): compare 1 s averages (50 samples)
    e = est["d_hat"][keep] - d_true
    n = e.shape[0] // 50 * 50
    err = np.abs(e[:n].reshape(-1, 50, 6).mean(axis=1)).max(axis=0)
    peaks = 0.5 * 1.2 * CUBESAT.D_bar
    assert np.allclose(np.abs(d_true), peaks)  # constant, at the peaks
    assert np.all(err[:3] < 0.05 * peaks[:3]), err
    assert np.all(err[3:] < 0.2 * peaks[3:]), err
    assert np.abs(log.plant["x_true"][:, 0:3] - x0[0:3]).max() < 0.1  # the PD holds the pose


def test_yaml_plant_config_for_basilisk() -> None:
    from spaceval.sim import plant_config_from_fields
    from spaceval.yamlio import Fields, parse_yaml

    doc = parse_yaml("plant:\n  kind: cubesat_basilisk\n  seed: 3\n  disturbance: {scale: 0.5, alpha: 1.2}\n"
                     "  mismatch: {mass_scale: 1.05}\n  thrusters: {gain_std: 0.0}\n"
                     "  space_disturbance: {force_peak_n: [0.1, 0.2, 0.3], bias_fraction: 0.2}\n", "p.yaml")
    cfg = plant_config_from_fields(Fields(doc).sub("plant"))
    assert isinstance(cfg, BasiliskPlantConfig) and cfg.seed == 3
    assert cfg.mismatch.mass_scale == 1.05 and cfg.thrusters.gain_std == 0.0
    assert cfg.space_disturbance.force_peak_n == (0.1, 0.2, 0.3) and cfg.space_disturbance.bias_fraction == 0.2
    assert cfg.as_dict()["notes"]["disturbance_scale"] == 0.5
    bad = parse_yaml("plant:\n  kind: cubesat_basilisk\n  floor: {peak_force_n: 1}\n", "bad.yaml")
    with pytest.raises(SpacevalError, match="floor"):
        plant_config_from_fields(Fields(bad).sub("plant"))
    bad = parse_yaml("plant:\n  kind: cubesat_basilisk\n  mismatch: {buoyancy_scale: 1.1}\n", "bad2.yaml")
    with pytest.raises(SpacevalError, match="bad2.yaml.*mass_scale"):
        plant_config_from_fields(Fields(bad).sub("plant"))
