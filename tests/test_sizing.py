"""Sizing the BlueROV2's current for the motion it flies: the disturbance the current adds to still water peaks
at S·α·D̄ along the plan, checked against an independent oracle (the vehicle model built *with* a constant
current, and the plant's own reported disturbance)."""

from __future__ import annotations

import numpy as np
import pytest

from spaceval.errors import SpacevalError
from spaceval.models.quaternion import quat_from_euler, quat_to_rotmat, rotate_inverse
from spaceval.platforms import load_platform
from spaceval.sim import SensorConfig, TetherConfig, disturbance_plant_config, make_plant
from spaceval.sim.sizing import current_added_disturbance, rest_states

S, ALPHA = 0.5, 1.2


def motion(n: int = 240) -> np.ndarray:
    """A plan-like motion (n, 13): out along +x and back along −x at up to 0.15 m/s (world), a sway, a slow
    yaw turn and some pitch; body-frame velocities as the plant's state holds them."""
    t = np.linspace(0.0, 60.0, n)
    v_w = np.column_stack([0.15 * np.sin(2 * np.pi * t / 60.0), 0.05 * np.sin(2 * np.pi * t / 20.0),
                           0.03 * np.cos(2 * np.pi * t / 30.0)])
    rpy = np.column_stack([0.05 * np.sin(t / 7.0), 0.3 * np.sin(t / 11.0), 1.2 * np.sin(t / 19.0)])
    X = np.zeros((n, 13))
    X[:, 0:3] = np.cumsum(v_w, axis=0) * (t[1] - t[0])
    X[:, 3:7] = quat_from_euler(rpy)
    for i in range(n):
        X[i, 7:10] = rotate_inverse(X[i, 3:7], v_w[i])
    X[:, 12] = 1.2 / 19.0 * np.cos(t / 19.0)  # about the yaw rate (small angles)
    return X


def _sized(plan_states=None, **kw):
    return disturbance_plant_config("bluerov2_heavy", alpha=ALPHA, scale=S, seed=0, variation=0.0,
                                    tether=TetherConfig(enabled=False), sensor=SensorConfig(enabled=False),
                                    plan_states=plan_states, **kw)


def _oracle(plant, X: np.ndarray, current_w: np.ndarray) -> np.ndarray:
    """(n, 6) added disturbance [R Δφ_F, Δφ_τ]: the plant's vehicle model built with the constant current, minus
    the same model in still water (UnderwaterModel's own current path, not the plant's Δφ formula)."""
    model = plant.model
    wet = model.with_current(current_w)
    out = np.zeros((X.shape[0], 6))
    for i, x in enumerate(X):
        dphi = np.asarray(wet.drift_wrench(x), float).ravel() - np.asarray(model.drift_wrench(x), float).ravel()
        out[i, :3] = np.asarray(quat_to_rotmat(x[3:7])) @ dphi[:3]
        out[i, 3:] = dphi[3:]
    return out


def test_current_sized_on_the_plan_peaks_at_the_box_along_it():
    X = motion()
    cfg = _sized(X)
    notes = dict(cfg.notes)
    assert notes["current_sized_on"] == "plan"
    plant = make_plant(cfg)
    vc = np.asarray(cfg.current.velocity_w, float)  # no variation: the current is its peak
    D = load_platform("bluerov2_heavy").D_bar
    ratio = np.abs(_oracle(plant, X, vc)) / D
    assert ratio.max() == pytest.approx(S * ALPHA, rel=1e-6)  # one axis reaches S·α·D̄ …
    assert np.all(ratio.max(axis=0) <= S * ALPHA * (1 + 1e-6))  # … every axis stays inside
    j = int(np.argmax(ratio.max(axis=0)))
    assert ("Fx", "Fy", "Fz", "tx", "ty", "tz")[j] == notes["current_peak_axis"]
    # the plant itself reports that disturbance at the peak sample (current at t = 0 is the mean, = the peak)
    i = int(np.argmax(ratio[:, j]))
    plant.reset(X[i], seed=0)
    np.testing.assert_allclose(plant.info.disturbance, _oracle(plant, X[i:i + 1], vc)[0], atol=1e-9)
    # the same current meets the robot at rest with much less: sizing at rest would overstate the current
    at_rest = np.abs(_oracle(plant, rest_states(), vc))[0] / D
    assert at_rest.max() < 0.8 * S * ALPHA
    rest_cfg = _sized(None)
    assert dict(rest_cfg.notes)["current_sized_on"] == "rest"
    assert dict(rest_cfg.notes)["current_peak_speed_mps"] > 1.2 * notes["current_peak_speed_mps"]


def test_the_peak_grows_with_the_current_speed_and_scales_with_S():
    X = motion(120)
    plant = make_plant(_sized(X))
    D = load_platform("bluerov2_heavy").D_bar
    peaks = [float((np.abs(current_added_disturbance(plant.model, X, (s, 0.0, 0.0))) / D).max())
             for s in np.linspace(0.0, 0.4, 17)]
    assert peaks[0] == 0.0 and np.all(np.diff(peaks) > 0)
    s1 = dict(_sized(X).notes)["current_peak_speed_mps"]
    s2 = dict(disturbance_plant_config("bluerov2_heavy", alpha=ALPHA, scale=2 * S, variation=0.0,
                                       plan_states=X).notes)["current_peak_speed_mps"]
    assert s1 < s2 < 2 * s1  # quadratic drag: twice the force needs less than twice the speed


def test_a_current_along_y_is_sized_on_its_own_axis():
    X = motion()
    cfg = _sized(X, current_direction_w=(0.0, 1.0, 0.0))
    vc = np.asarray(cfg.current.velocity_w, float)
    assert vc[0] == 0.0 and vc[1] > 0
    ratio = np.abs(_oracle(make_plant(cfg), X, vc)) / load_platform("bluerov2_heavy").D_bar
    assert ratio.max() == pytest.approx(S * ALPHA, rel=1e-6)


def test_bad_plan_states_are_refused():
    with pytest.raises(SpacevalError, match=r"plan_states must be a finite \(n, 13\)"):
        _sized(np.zeros((5, 12)))
    bad = motion(10)
    bad[3, 8] = np.nan
    with pytest.raises(SpacevalError, match="plan_states"):
        _sized(bad)
