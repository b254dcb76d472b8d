"""The space NMPC's QP on the plane (``NMPCSettings.planar``, :mod:`spaceval.control.subspace`): the same OCP as the
full 13-state / 6-input one for a planar platform.

Oracle: the full QP itself. On planar states, disturbances and references the full model keeps the plane exactly
(an invariant checked first), so the full OCP's solution has zero out-of-plane inputs and its planar part is the
reduced OCP's solution: the two controllers must give the same inputs to the QP tolerance, step after step, from
random planar states. Runs on the CasADi VM (``compiled=False``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from spaceval.control.nmpc import NMPCSettings, SpaceNMPC, UnderwaterNMPC, planar_qp_exact
from spaceval.control.reference import Reference
from spaceval.control.subspace import PLANAR
from spaceval.models.integrators import compiled_rk4_step
from spaceval.models.quaternion import quat_from_euler
from spaceval.platforms import load_platform

DT = 0.1
OUT_X = list(PLANAR.x_out)  # z, q_x, q_y, v_z, ω_x, ω_y
OUT_U = list(PLANAR.u_out)  # F_z, τ_x, τ_y


@pytest.fixture(scope="module")
def atmos():
    return load_platform("atmos")


def _settings(**kw) -> NMPCSettings:
    kw.setdefault("compiled", False)
    kw.setdefault("N", 20)
    kw.setdefault("workspace", ((0.0, -1.0, -np.inf), (5.0, 1.0, np.inf)))
    kw.setdefault("control_period", 0.05)
    return NMPCSettings(**kw)


def _planar_state(rng: np.random.Generator) -> np.ndarray:
    x = np.zeros(13)
    x[0:2] = rng.uniform([0.5, -0.8], [4.5, 0.8])
    x[3:7] = quat_from_euler(np.array([0.0, 0.0, rng.uniform(-np.pi, np.pi)]))
    x[7:9] = rng.normal(0.0, 0.1, 2)
    x[12] = rng.normal(0.0, 0.1)
    return x


def _planar_d(rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
    d = np.zeros(6)
    d[[0, 1, 5]] = rng.normal(0.0, [0.4 * scale, 0.4 * scale, 0.008 * scale])
    return d


def _reference() -> Reference:
    t = np.linspace(0.0, 30.0, 16)
    pose = np.zeros((16, 6))
    pose[:, 0] = np.linspace(1.0, 4.0, 16)
    pose[:, 1] = 0.6 * np.sin(t / 5.0)
    pose[:, 5] = np.linspace(0.0, 2.5, 16)
    vel = np.gradient(pose, t, axis=0)
    return Reference.from_knots(t, pose, vel, interpolation="blend", corner_tol=0.004)


def test_the_full_model_keeps_the_plane_and_the_reduced_step_is_its_restriction(atmos):
    rng = np.random.default_rng(3)
    full = SpaceNMPC(atmos, _settings())
    red = SpaceNMPC(atmos, _settings(planar=True))
    F = compiled_rk4_step(full.model, DT)
    xs, us = list(PLANAR.xs), list(PLANAR.us)
    for _ in range(50):
        x = _planar_state(rng)
        x[12] = rng.normal(0.0, 2.0)  # fast turns too
        u = np.zeros(6)
        u[us] = rng.uniform(-1.0, 1.0, 3) * np.asarray(atmos.U[1])[us]
        d = _planar_d(rng, 3.0)
        xn = F(x, u, d)
        assert np.all(xn[OUT_X] == 0.0)  # exactly: every out-of-plane term is a product with an exact zero
        assert np.array_equal(red._F(x[xs], u[us], d), np.asarray(full._F(x, u, d))[xs])


@pytest.mark.parametrize("mode", ["sqp", "rti"])
def test_reduced_qp_gives_the_full_qps_inputs(atmos, mode):
    """Random planar states and d̂ (SQP: each step solved to convergence from a cold start; RTI: a closed loop of
    one QP per step, both controllers stepped on the same measurements)."""
    rng = np.random.default_rng(7)
    kw = ({"mode": mode, "sqp_tol": 1e-9, "qp_tol": 1e-8, "init_iterations": 100, "sqp_max_iter": 100}
          if mode == "sqp" else {})
    full = SpaceNMPC(atmos, _settings(**kw))
    red = SpaceNMPC(atmos, _settings(planar=True, **kw))
    assert (red.ocp.nx, red.ocp.nu, red.ocp.nz) == (7, 3, 4) and (full.ocp.nx, full.ocp.nz) == (13, 7)
    ref = _reference()
    for c in (full, red):
        c.set_reference(ref)
    plant = compiled_rk4_step(full.model, 0.05)
    x = ref.states(np.array([0.0]))[0]
    diffs = []
    for k in range(20 if mode == "sqp" else 60):
        if mode == "sqp":
            for c in (full, red):
                c.reset()
            x = _planar_state(rng)
        d = _planar_d(rng)
        of, orr = full.step(0.05 * k, x, d), red.step(0.05 * k, x, d)
        assert not of.fallback and not orr.fallback
        assert np.all(of.u[OUT_U] == 0.0) and np.all(orr.u[OUT_U] == 0.0)  # the full QP keeps the plane too
        assert np.all(of.x_pred[:, OUT_X] == 0.0)
        diffs.append(float(np.abs(of.u - orr.u).max()))
        if mode == "rti":
            x = plant(x, of.u, d)
            x[[0, 1]] += rng.normal(0.0, 0.002, 2)  # measurement noise in the plane
    # SQP: the same OCP solution (measured ≤ 6e-7 N). RTI: one interior-point solve per step, stopped at residuals
    # of 1e-5 over other sets of inequalities (the full QP has the out-of-plane boxes too), so the iterates differ
    # where input bounds are active and the QP takes several iterations (measured: 1.75e-4 N at one such step,
    # median 1e-11) [N, N·m]
    assert max(diffs) < (1e-5 if mode == "sqp" else 5e-4)
    assert np.median(diffs) < 1e-8
    assert red.n_offplane == 0


def test_planar_qp_only_where_it_is_the_same_problem(atmos):
    bluerov = load_platform("bluerov2_heavy")
    assert planar_qp_exact(atmos) and not planar_qp_exact(bluerov)
    with pytest.raises(ValueError, match="planar platform"):
        SpaceNMPC(bluerov, _settings(planar=True))
    with pytest.raises(ValueError, match="space NMPC"):
        UnderwaterNMPC(atmos, bluerov, _settings(planar=True))
    with pytest.raises(ValueError, match="workspace excludes z"):
        SpaceNMPC(atmos, _settings(planar=True, workspace=((0.0, -1.0, 0.5), (5.0, 1.0, 1.0))))


def test_an_off_plane_state_is_counted(atmos, caplog):
    red = SpaceNMPC(atmos, _settings(planar=True))
    red.set_reference(_reference())
    x = _reference().states(np.array([0.0]))[0]
    red.step(0.0, x, np.zeros(6))
    assert red.n_offplane == 0
    x2 = x.copy()
    x2[2] = 0.01
    with caplog.at_level("WARNING"):
        out = red.step(0.05, x2, np.zeros(6))
        red.step(0.1, x, np.r_[0.0, 0.0, 0.1, 0.0, 0.0, 0.0])
    assert red.n_offplane == 2 and "leaves the planar subspace" in caplog.text
    assert np.all(out.u[OUT_U] == 0.0)


def test_validation_scenarios_pose_the_space_qp_on_the_plane():
    from spaceval.mission import load_mission
    from spaceval.sim.config import RunRates
    from spaceval.validation.scenario import _common

    m = load_mission("missions/planar.yaml")
    sp = _common(m, m.space, 1.0, 0.5, 0, RunRates(), None, False, True, {}, "space", None)["nmpc"]
    uw = _common(m, m.underwater, 1.0, 0.5, 0, RunRates(), None, False, True, {}, "underwater", None)["nmpc"]
    assert sp.planar and not uw.planar
    given = dataclasses.replace(NMPCSettings(), planar=False)
    assert not _common(m, m.space, 1.0, 0.5, 0, RunRates(), given, False, True, {}, "space", None)["nmpc"].planar
