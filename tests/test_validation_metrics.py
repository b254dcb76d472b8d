"""δ_φ bounds the change of robustness; the disturbance check finds exceedances; the verdict logic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from spaceval.mission import load_mission
from spaceval.spec import Signal, robustness
from spaceval.spec.formula import regions_used
from spaceval.validation.metrics import deviation, disturbance_check, verdict

from .conftest import ROOT


@pytest.mark.parametrize("seed", range(20))
def test_delta_bounds_the_change_in_robustness(seed: int) -> None:
    """|ρ(exec) − ρ(plan)| ≤ δ_φ on a common grid, for the planar mission's full specification."""
    m = load_mission(ROOT / "missions" / "planar.yaml")
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 75, 301)
    plan = {"x": np.interp(t, [0, 20, 50, 75], [1.5, 2.25, 3.0, 4.0]),
            "y": np.interp(t, [0, 20, 50, 75], [0.0, -0.5, 0.5, 0.0]),
            "yaw": np.interp(t, [0, 20, 50, 75], [0.0, -math.pi / 2, math.pi / 2, 0.0])}
    scale = rng.uniform(0.01, 0.5)
    execd = {k: v + scale * np.cumsum(rng.normal(0, 0.05, t.size)) for k, v in plan.items()}
    dims = sorted({d for r in regions_used(m.spec) for d in m.regions[r].dims})
    dev = deviation(t, execd, t, plan, dims)
    r_plan = robustness(m.spec, Signal(t, plan), m.regions)[0]
    r_exec = robustness(m.spec, Signal(t, execd), m.regions)[0]
    assert abs(r_exec - r_plan) <= dev.delta + 1e-12
    assert dev.delta == max(dev.per_dim.values())


def test_deviation_interpolates_plan_and_wraps_angles() -> None:
    t_plan = np.array([0.0, 10.0])
    plan = {"x": np.array([0.0, 10.0]), "yaw": np.array([3.0, -3.0 + 2 * math.pi - 2 * math.pi])}
    t = np.array([0.0, 5.0, 10.0])
    execd = {"x": np.array([0.0, 5.5, 10.0]), "yaw": np.array([3.0 - 2 * math.pi, -math.pi + 0.1, -3.0])}
    dev = deviation(t, execd, t_plan, plan, ["x", "yaw"])
    # plan yaw goes 3 -> -3 the short way through ±π: at t=5 it is π (≡ -π); executed -π + 0.1
    assert dev.per_dim["yaw"] == pytest.approx(0.1, abs=1e-9)
    assert dev.per_dim["x"] == pytest.approx(0.5)
    assert dev.delta == pytest.approx(0.5) and dev.dim == "x" and dev.time == 5.0


def test_disturbance_check_reports_first_exceedance() -> None:
    t = np.linspace(0, 10, 101)
    d = np.zeros((t.size, 6))
    d[:, 0] = 0.5 * np.sin(t)
    bound = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])
    ok = disturbance_check(t, d, bound, alpha=1.0)
    assert ok.within_bounds and ok.first_exceedance_s is None and verdict(True, ok) == "PASS"
    assert verdict(False, ok) == "FAIL"
    d[60:, 4] = 0.2
    bad = disturbance_check(t, d, bound, alpha=1.5)
    assert not bad.within_bounds and bad.first_exceedance_s == pytest.approx(6.0)
    assert bad.first_exceedance_axis == "ty"
    assert bad.fraction_inside["ty"] == pytest.approx(60 / 101)
    assert bad.peak_ratio["ty"] == pytest.approx(0.2 / 0.15)
    assert verdict(True, bad) == "FAIL"
    assert disturbance_check(t, d, bound, alpha=2.0).within_bounds


def test_euler_branch_near_recovers_the_plan_branch() -> None:
    """Pitch beyond ±π/2 comes back from the quaternion in the other branch; the plan's branch is restored."""
    from spaceval.models.quaternion import quat_from_euler, quat_to_euler
    from spaceval.validation.metrics import euler_branch_near

    rng = np.random.default_rng(0)
    rpy = np.column_stack([rng.uniform(-3, 3, 200), rng.uniform(-2.5, 2.5, 200), rng.uniform(-6, 6, 200)])
    rpy = rpy[np.abs(np.abs(rpy[:, 1]) - np.pi / 2) > 0.2]  # away from gimbal lock
    back = np.asarray(quat_to_euler(quat_from_euler(rpy)))
    assert np.abs(back[:, 1]).max() <= np.pi / 2 + 1e-12
    near = euler_branch_near(back, rpy + rng.normal(0, 0.05, rpy.shape))
    np.testing.assert_allclose(near, rpy, atol=1e-9)
