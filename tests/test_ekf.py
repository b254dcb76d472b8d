"""EKF (paper §VI-A): constant-disturbance estimation, innovation consistency, dual filter."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.stats import chi2

from spaceval.control.ekf import DisturbanceEKF, DualEKF, EKFSettings, discrete_step_function
from spaceval.control.feedback_equivalence import FeedbackEquivalence
from spaceval.models import SpaceRobotModel, UnderwaterModel
from spaceval.models.backend import CompiledFunction
from spaceval.models.integrators import compiled_rk4_step
from spaceval.models.quaternion import quat_from_euler
from spaceval.platforms import load_platform

DT = 0.02


@pytest.fixture(scope="module")
def space_model() -> SpaceRobotModel:
    p = load_platform("atmos")
    return SpaceRobotModel(p.rigid_body, p.orbit)


@pytest.fixture(scope="module")
def uw_model() -> UnderwaterModel:
    p = load_platform("bluerov2_heavy")
    return UnderwaterModel(p.rigid_body, p.hydro)


def _x0() -> np.ndarray:
    x = np.zeros(13)
    x[3:7] = quat_from_euler(np.array([0.0, 0.0, 0.7]))
    return x


def test_step_function_is_cached_and_jacobian_matches(space_model):
    fn = discrete_step_function(space_model)
    assert discrete_step_function(space_model) is fn
    s = np.r_[0.1, -0.05, 0.0, 0.02, 0.01, -0.03, 0.2, 0.1, 0.0, 0.0, 0.0, 0.005]
    q = _x0()[3:7]
    args = (np.ones(6) * 0.1, q, np.zeros(3), DT)
    s1, A = (np.asarray(v) for v in fn(s, *args))
    eps = 1e-6
    for j in range(12):
        e = np.zeros(12)
        e[j] = eps
        col = (np.asarray(fn(s + e, *args)[0]).ravel() - s1.ravel()) / eps
        assert np.allclose(col, A[:, j], atol=1e-5)


def test_constant_disturbance_estimated_within_5_percent_in_5_s(space_model):
    rng = np.random.default_rng(1)
    d_true = np.array([0.4, -0.3, 0.2, 0.008, -0.006, 0.01])  # inside the space D box
    ekf = DisturbanceEKF(space_model)
    plant = compiled_rk4_step(space_model, DT)
    x = _x0()
    std_z = np.sqrt(np.diag(ekf.R))
    u_prev = np.zeros(6)
    for k in range(int(5.0 / DT) + 1):
        t = k * DT
        z = x[7:13] + std_z * rng.standard_normal(6)
        est = ekf.update(t, z, u_prev, x[3:7])
        u = np.array([0.3 * np.sin(t), 0.2 * np.cos(0.5 * t), 0.0, 0.0, 0.0, 0.02 * np.sin(t)])  # excitation
        x = plant(x, u, d_true)
        u_prev = u
    err = np.abs(est.d_hat - d_true)
    assert np.all(err[:3] <= 0.05 * np.abs(d_true[:3]))
    assert np.all(err[3:] <= 0.05 * np.abs(d_true[3:]))
    assert est.d_cov.shape == (6, 6) and np.all(np.linalg.eigvalsh(est.d_cov) > 0)


@pytest.mark.parametrize("which", ["space", "underwater"])
def test_normalised_innovations_are_consistent(which, space_model, uw_model):
    """Simulate exactly the filter's stochastic model; the average NIS must lie in its 95 % χ² interval."""
    model = space_model if which == "space" else uw_model
    rng = np.random.default_rng(7)
    ekf = DisturbanceEKF(model)
    step = CompiledFunction(discrete_step_function(model))
    Q = ekf.process_noise(DT)
    std_q, std_r = np.sqrt(np.diag(Q)), np.sqrt(np.diag(ekf.R))
    q = _x0()[3:7]
    s = np.r_[np.zeros(6), 0.3, -0.2, 0.1, 0.005, 0.0, -0.004]
    ekf.reset(x0=s + np.sqrt(ekf.settings.P0) * rng.standard_normal(12) * 0.0)
    nis, n_skip, n = [], 50, 600
    for k in range(n):
        t = k * DT
        u = np.array([0.5 * np.sin(0.3 * t), 0.0, 0.0, 0.0, 0.0, 0.01])
        z = s[0:6] + std_r * rng.standard_normal(6)
        est = ekf.update(t, z, u, q)
        if k >= n_skip:
            nis.append(est.nis)
        s = step(s, u, q, np.zeros(3), DT)[0] + std_q * rng.standard_normal(12)
    m = len(nis)
    lo, hi = chi2.ppf(0.025, 6 * m) / m, chi2.ppf(0.975, 6 * m) / m
    assert lo <= float(np.mean(nis)) <= hi


def test_underwater_scale_and_settings(space_model, uw_model):
    e_sp, e_uw = DisturbanceEKF(space_model), DisturbanceEKF(uw_model)
    r = np.sqrt(np.diag(e_uw.process_noise(0.1))[6] / np.diag(e_sp.process_noise(0.1))[6])
    assert r == pytest.approx(np.sqrt(15.0))
    e = DisturbanceEKF(space_model, EKFSettings(fd_scale=2.0, meas_v=1.0))
    assert np.sqrt(e.R[0, 0]) == pytest.approx(1.0 * e.settings.dt)


def test_dual_ekf_estimates_both_disturbances(space_model, uw_model):
    """The underwater filter (driven by u_uw) recovers d; the space filter (driven by u_sp) the space-equivalent
    disturbance: under feedback equivalence M_sp ν̇ = φ_sp + u_sp + M_sp M_uw⁻¹ F(η) d."""
    fe = FeedbackEquivalence(space_model, uw_model).compiled()
    plant = compiled_rk4_step(uw_model, DT)
    dual = DualEKF(space_model, uw_model)
    d_true = np.array([0.3, -0.4, 0.2, 0.0, 0.0, 0.0])
    x = _x0()
    u_sp_prev, u_uw_prev = np.zeros(6), np.zeros(6)
    for k in range(int(6.0 / DT)):
        t = k * DT
        est = dual.update(t, x[7:13], u_sp_prev, u_uw_prev, x[3:7])
        u_sp = np.array([0.05 * np.sin(t), 0.0, 0.0, 0.0, 0.0, 0.0])
        u_uw = fe(x, u_sp)
        x = plant(x, u_uw, d_true)
        u_sp_prev, u_uw_prev = u_sp, u_uw
    assert np.allclose(est.underwater.d_hat, d_true, atol=0.05 * np.abs(d_true).max())
    F = space_model.K(x)
    wrench_sp = space_model.mass_matrix @ np.linalg.solve(uw_model.mass_matrix, F @ d_true)
    d_sp_expected = np.linalg.solve(F, wrench_sp)
    assert np.allclose(est.space.d_hat[:3], d_sp_expected[:3], atol=0.1 * np.abs(d_sp_expected[:3]).max())


def test_compiled_update_equals_the_numpy_reference() -> None:
    """The one-call CasADi update and the written-out NumPy update give the same filter (1e-12)."""
    from spaceval.models.factory import nominal_model

    model = nominal_model(load_platform("bluerov2_heavy"))
    fast, ref = DisturbanceEKF(model), DisturbanceEKF(model)
    rng = np.random.default_rng(1)
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    for k in range(100):
        z, u = 0.1 * rng.normal(size=6), rng.normal(size=6)
        a = fast.update(0.02 * k + 0.001 * rng.random(), z, u, q)
        b = ref.update_reference(a.t, z, u, q)
        assert np.abs(a.x - b.x).max() < 1e-12 * max(1.0, np.abs(b.x).max())
        assert np.abs(a.P - b.P).max() < 1e-12 * max(1.0, np.abs(b.P).max())
        assert a.nis == pytest.approx(b.nis, rel=1e-9)


def test_filters_share_their_functions_per_model_parameters_and_each_estimate_with_their_own() -> None:
    """A campaign builds its filters per run from new (equal) nominal models: they share the step, update and
    mapped-update functions, built once per process; a model with other parameters gets its own, and each
    filter's block of updates is its own model's NumPy update (the cache never hands over another model)."""
    from spaceval.models.factory import nominal_model
    from spaceval.models.params import RigidBodyParams

    plat = load_platform("atmos")
    a, b = nominal_model(plat), nominal_model(plat)  # equal parameters, two objects
    heavy = SpaceRobotModel(RigidBodyParams(mass=1.3 * plat.rigid_body.mass, inertia=plat.rigid_body.inertia))
    ea, eb, eh = (DisturbanceEKF(m) for m in (a, b, heavy))
    assert discrete_step_function(a) is discrete_step_function(b)
    assert ea._update_fn is eb._update_fn and ea._update_fn is not eh._update_fn
    rng = np.random.default_rng(4)
    q = np.array([0.9, 0.0, 0.0, 0.1]) / np.linalg.norm([0.9, 0.0, 0.0, 0.1])
    refs = [DisturbanceEKF(m) for m in (a, heavy)]
    out = {}
    for name, ekf, ref in (("a", ea, refs[0]), ("heavy", eh, refs[1])):
        for blk in range(10):
            t = 0.02 * (3 * blk + np.arange(3))
            Z, u = 0.05 * rng.normal(size=(3, 6)), rng.normal(size=6)
            got = ekf.update_many(t, Z, u, np.tile(q, (3, 1)))
            for i in range(3):
                want = ref.update_reference(float(t[i]), Z[i], u, q)
                assert np.abs(got.x[i] - want.x).max() < 1e-12 * max(1.0, np.abs(want.x).max())
        out[name] = ekf.x.copy()
        rng = np.random.default_rng(4)  # the same measurements for the other model
    eb.update_many(np.arange(3) * 0.02, np.zeros((3, 6)), np.zeros(6), np.tile(q, (3, 1)))
    assert eb._many[3].function is ea._many[3].function and eh._many[3].function is not ea._many[3].function
    assert np.abs(out["a"] - out["heavy"]).max() > 1e-6  # other parameters, another estimate


def test_disturbance_rate_sets_the_random_walk_in_units_of_the_bound(space_model):
    bound = (1.0, 2.0, 3.0, 0.1, 0.2, 0.3)
    e = DisturbanceEKF(space_model, EKFSettings(disturbance_rate=(0.5, 4.0), disturbance_bound=bound))
    q = np.sqrt(np.diag(e.process_noise(0.1)))[6:12]
    assert q == pytest.approx(np.r_[0.5 * np.array(bound[:3]), 4.0 * np.array(bound[3:])] * 0.1)
    legacy = DisturbanceEKF(space_model, EKFSettings(disturbance_rate=(0.5, 4.0)))  # no bound: the fixed rates
    assert np.sqrt(np.diag(legacy.process_noise(0.1)))[6:12] == pytest.approx(np.r_[[0.02] * 3, [0.005] * 3])
    with pytest.raises(ValueError, match="two positive numbers"):
        DisturbanceEKF(space_model, EKFSettings(disturbance_rate=(0.5, -1.0), disturbance_bound=bound))
    with pytest.raises(ValueError, match="6 non-negative numbers"):
        DisturbanceEKF(space_model, EKFSettings(disturbance_rate=(0.5, 4.0), disturbance_bound=(1.0, -1.0) * 3))
    # an axis the platform expects no disturbance on (bound 0) keeps the fixed walk and P0: a disturbance there is
    # still estimated (and leaves the bound)
    z = DisturbanceEKF(space_model, EKFSettings(disturbance_rate=(0.5, 4.0), disturbance_bound=(1.0, 2.0, 0.0) * 2))
    q = np.sqrt(np.diag(z.process_noise(0.1)))[6:12]
    assert q == pytest.approx(np.array([0.05, 0.1, 0.02, 0.4, 0.8, 0.005]))
    assert np.diag(z.P)[6:12] == pytest.approx([1.0, 4.0, 5.0, 1.0, 4.0, 5.0])


def _yaw_step_rise_time(model, settings) -> float:
    """Time [s] for d̂_τz to reach 63 % of a 1 N·m yaw torque step that starts after 10 s at rest (the filter's
    covariance settled; noise-free measurements)."""
    ekf = DisturbanceEKF(model, settings)
    plant = compiled_rk4_step(model, DT)
    x, t_step = _x0(), 10.0
    for k in range(int(40.0 / DT)):
        t = k * DT
        est = ekf.update(t, x[7:13], np.zeros(6), x[3:7])
        if t > t_step and est.d_hat[5] >= 0.63:
            return t - t_step
        x = plant(x, np.zeros(6), np.array([0.0, 0.0, 0.0, 0.0, 0.0, 1.0 if t >= t_step else 0.0]))
    return np.inf


def test_a_faster_random_walk_tracks_a_yaw_torque_step_sooner(uw_model):
    """The trade the validation's disturbance rates make: underwater the paper's 0.05 N·m/s walk needs seconds to
    follow a 1 N·m torque step; the same filter with the walk at 0.12 · 5 N·m/s follows it several times sooner."""
    slow = _yaw_step_rise_time(uw_model, EKFSettings())
    fast = _yaw_step_rise_time(uw_model, EKFSettings(disturbance_rate=(0.24, 0.12),
                                                     disturbance_bound=(10.0,) * 3 + (5.0,) * 3))
    assert np.isfinite(slow) and fast < slow / 5


def test_each_validation_filter_tracks_the_disturbance_in_its_own_model(space_model, uw_model):
    """The space-model filter of a feedback-equivalent run sees the BlueROV2's α*·D̄ as the acceleration it gives:
    its bound is diag(M_sp)/diag(M_uw) ⊙ α*·D̄_uw, walked at the space-model rate (its d̂ is fed forward); the
    robot's own filter's bound is α*·D̄_uw, walked at the robot-model rate; the space run's filter: α*·D̄_sp."""
    from spaceval.validation.scenario import (
        ROBOT_MODEL_RATE,
        SPACE_MODEL_RATE,
        ekf_settings,
        estimator_settings,
        nominal_plant_config,
    )

    uw, sp_platform = load_platform("bluerov2_heavy"), load_platform("atmos")
    base = ekf_settings(nominal_plant_config(uw, 1.3))
    own = estimator_settings(base, uw_model, uw, uw_model, 1.3)
    sp = estimator_settings(base, space_model, uw, uw_model, 1.3)
    assert own.disturbance_bound == pytest.approx(1.3 * uw.D_bar) and own.disturbance_rate == ROBOT_MODEL_RATE
    ratio = np.diag(space_model.mass_matrix) / np.diag(uw_model.mass_matrix)
    assert sp.disturbance_bound == pytest.approx(ratio * 1.3 * uw.D_bar) and sp.disturbance_rate == SPACE_MODEL_RATE
    space_run = estimator_settings(base, space_model, sp_platform, space_model, 1.3)
    assert space_run.disturbance_bound == pytest.approx(1.3 * sp_platform.D_bar)
    assert space_run.disturbance_rate == SPACE_MODEL_RATE


def test_with_a_bound_the_disturbance_prior_is_the_bound_and_the_start_stays_tame(space_model):
    """P₀ of the disturbance states is bound² once a bound is set. ATMOS at rest, no disturbance, measurement
    noise as the filter assumes it (the simulated sensor's derived twist: 0.011 m/s, 0.039 rad/s, as
    validation.scenario.ekf_settings tells the filter): with P0 = 5 (σ 2.2 N·m against a 0.013 N·m torque bound)
    the first estimates of τ_z reach tens of bounds; with the bound as the prior they stay inside it."""
    bound = 1.318 * load_platform("atmos").D_bar
    st = EKFSettings(disturbance_rate=(0.24, 0.5), disturbance_bound=tuple(bound), meas_v=0.011 / DT,
                     meas_w=0.039 / DT)
    e = DisturbanceEKF(space_model, st)
    assert np.diag(e.P) == pytest.approx(np.r_[np.full(6, st.P0), bound ** 2])
    plant = compiled_rk4_step(space_model, DT)
    std_z = np.sqrt(np.diag(e.R))

    def peak(P0) -> float:
        rng = np.random.default_rng(4)
        ekf = DisturbanceEKF(space_model, st)
        ekf.reset(P0=P0)
        x, worst = _x0(), 0.0
        for k in range(int(0.5 / DT)):
            est = ekf.update(k * DT, x[7:13] + std_z * rng.standard_normal(6), np.zeros(6), x[3:7])
            worst = max(worst, abs(est.d_hat[5]) / bound[5])
            x = plant(x, np.zeros(6), np.zeros(6))
        return worst

    assert peak(None) < 1.0 < 10.0 < peak(st.P0 * np.eye(12))
