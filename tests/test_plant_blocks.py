"""The CasADi plants' block functions are built once per process and shared by plants whose parameters differ
(a campaign samples the model mismatch and the sensor noise per run): their constants are inputs
(:func:`spaceval.sim.plant.lift_constants`). A cache that handed a plant another plant's parameters would corrupt
a campaign silently, so: two plants with different mismatch share one function, and each flies its own
trajectory — the one of its own step-by-step Python path — and the shared function gives, bit for bit, what the
function with that plant's constants inlined gives (what keeps a campaign's table the same)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from spaceval.sim import disturbance_plant_config
from spaceval.sim.config import MismatchConfig, SensorConfig
from spaceval.sim.registry import make_plant

MISMATCH = {
    "atmos": (MismatchConfig(mass_scale=1.05, inertia_scale=0.98, cg_offset_m=(0.002, -0.001, 0.0)),
              MismatchConfig(mass_scale=1.01, inertia_scale=1.07, cg_offset_m=(-0.0015, 0.002, 0.0))),
    "bluerov2_heavy": (MismatchConfig(mass_scale=1.02, added_mass_scale=0.9, linear_damping_scale=1.2,
                                      quadratic_damping_scale=1.2, cb_offset_m=(0.006, 0.001, 0.0)),
                       MismatchConfig(mass_scale=0.995, added_mass_scale=0.97, linear_damping_scale=1.05,
                                      quadratic_damping_scale=1.05, cb_offset_m=(0.001, -0.002, 0.0))),
}
SENSORS = (SensorConfig(position_std_m=0.002, attitude_std_rad=0.004),
           SensorConfig(position_std_m=0.0007, attitude_std_rad=0.0015))


def _plants(platform: str, i: int):
    cfg = disturbance_plant_config(platform, alpha=1.0, scale=0.5, seed=i, mismatch=MISMATCH[platform][i],
                                   sensor=SENSORS[i])
    fast, slow = make_plant(cfg), make_plant(cfg)
    slow.compiled_step = False  # the per-tick Python path with the same parameters: the oracle
    slow._inline_sensor = False
    return fast, slow


@pytest.mark.parametrize("platform", ["atmos", "bluerov2_heavy"])
def test_plants_with_other_parameters_share_the_block_function_and_fly_their_own_trajectories(platform: str) -> None:
    x0 = np.array([1.5, 0.5, 0.0 if platform == "atmos" else -0.5, 1.0, 0, 0, 0, 0, 0, 0, 0, 0, 0], float)
    (fa, sa), (fb, sb) = _plants(platform, 0), _plants(platform, 1)
    for p in (fa, sa, fb, sb):
        p.reset(x0, 3)  # the same seed: only the parameters differ
    assert fa._block_buffer(5).function is fb._block_buffer(5).function  # one function, built once
    rng = np.random.default_rng(5)
    xa, xb = [], []
    for _ in range(40):  # 2 s in blocks of 5 ticks
        u = 0.3 * rng.uniform(-1.0, 1.0, 6)
        for fast, slow, xs in ((fa, sa, xa), (fb, sb, xb)):
            a, b = fast.advance(u, 5), slow.advance(u, 5)
            np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)
            np.testing.assert_allclose(a.x_meas, b.x_meas, rtol=0, atol=1e-12)
            np.testing.assert_allclose(a.disturbance_equivalent, b.disturbance_equivalent, rtol=0, atol=1e-9)
            xs.append(a.x)
    # the two parameter sets fly visibly different trajectories (the shared function did not mix them up)
    assert np.abs(np.array(xa) - np.array(xb)).max() > 1e-4


@pytest.mark.parametrize("platform", ["atmos", "bluerov2_heavy"])
def test_the_shared_block_equals_the_block_with_the_constants_inlined_bit_for_bit(platform: str) -> None:
    rng = np.random.default_rng(11)
    for i in range(2):
        fast, _ = _plants(platform, i)
        buf = fast._block_buffer(5)
        inlined = fast._build_block(5)  # the plant's own constants in the graph (the function before lifting)
        extra = [buf.c] + ([buf.cs] if buf.cs is not None else [])
        for _ in range(3):
            args = [rng.standard_normal(inlined.size_in(k)) * 0.2 for k in range(inlined.n_in())]
            x = args[inlined.index_in("x")]
            x[3:7, 0] = [1.0, 0.02, -0.03, 0.1]
            args[inlined.index_in("alpha")] = np.array([[0.6]])
            want = [np.asarray(o) for o in inlined.call(args)]
            got = [np.asarray(o) for o in buf.function.call(args + extra)]
            assert all(np.array_equal(w, g) for w, g in zip(want, got, strict=True))


def test_a_structurally_different_step_gets_its_own_function() -> None:
    """No mismatch (all scales 1, no offsets) simplifies the step's graph: another structure, another function."""
    nominal = dataclasses.replace(disturbance_plant_config("atmos", alpha=1.0, scale=0.5, seed=0),
                                  mismatch=MismatchConfig())
    a, b = make_plant(nominal), _plants("atmos", 0)[0]
    assert a._lifted("tick")[0] != b._lifted("tick")[0]
    assert a._block_buffer(5).function is not b._block_buffer(5).function
