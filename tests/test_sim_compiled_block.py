"""A plant block through the tick compiled to C (``BasePlant.compiled``) equals the CasADi VM's block bit for bit.

Oracle: the VM's block of the same plant (itself tested against the per-tick Python path in test_sim_fastpath).
The compiled tick is built with the portable flags (no FMA contraction), so every operation rounds as in the VM:
the states, measurements, forces and disturbances must be equal, not close — also with a thruster fault starting
inside a block, an added gust profile, and blocks of other lengths. Compiles two small functions (≈ 1–3 s each the
first time on a machine; cached afterwards in the codegen cache).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from spaceval.models.quaternion import quat_from_euler
from spaceval.sim import disturbance_plant_config, make_plant
from spaceval.sim.config import ThrusterFaultConfig, WrenchProfileConfig

CASES = {"atmos": (1.5, 0.0, 0.0, 0.3), "bluerov2_heavy": (1.0, 0.0, -0.5, 5.0)}


def _x0(x, y, z):
    return np.concatenate([[x, y, z], quat_from_euler(np.array([0.0, 0.0, 0.2])), np.zeros(6)])


@pytest.mark.parametrize("platform", list(CASES))
def test_compiled_tick_blocks_equal_the_vm_blocks(platform):
    x, y, z, scale = CASES[platform]
    cfg = disturbance_plant_config(platform, alpha=1.31, scale=1.0, seed=0)
    thr = dataclasses.replace(cfg.thrusters, fault=ThrusterFaultConfig(kind="weakened", thruster=2, t_start_s=0.93,
                                                                        factor=0.4))
    wrench = WrenchProfileConfig(profile="gusts", amplitude=(0.3, -0.2, 0.1, 0.01, 0.02, 0.03), start_s=0.2,
                                 period_s=1.0, width_s=0.5)
    cfg = dataclasses.replace(cfg, thrusters=thr, wrench=wrench)
    vm, cc = make_plant(cfg), make_plant(cfg)
    cc.compiled = True
    for p in (vm, cc):
        p.reset(_x0(x, y, z), 4)
    rng = np.random.default_rng(1)
    for i in range(60):  # 3 s, a few odd-sized blocks
        u = scale * rng.uniform(-1.0, 1.0, 6)
        n = (1, 3, 7)[i % 3] if i % 10 == 0 else 5
        a, b = vm.advance(u, n), cc.advance(u, n)
        for f in ("t", "x", "x_meas", "t_meas", "applied", "thruster_forces", "disturbance", "disturbance_equivalent"):
            np.testing.assert_array_equal(getattr(b, f), getattr(a, f), err_msg=f)
    assert cc.thrusters.fault_active and np.abs(a.disturbance).max() > 0.01
    # the compiled path was taken: its block calls the C function (not the VM's SX block)
    fn = cc._block_fns[5].function
    assert fn.is_a("MXFunction") and not vm._block_fns[5].function.is_a("MXFunction")
