"""The runner's ``log_from``: a run that records nothing before a time (a pre-roll its caller drops) logs exactly
what the full run logs from there on.

Oracle: the same run logged from t = 0, its rows before ``log_from`` removed. Both estimator paths (one update per
call; the EKF's ``update_many`` over a controller period) and a first logged tick inside a plant block.
"""

from __future__ import annotations

import numpy as np
import pytest

from spaceval.control.ekf import DisturbanceEKF, EKFSettings
from spaceval.models.factory import nominal_model
from spaceval.models.quaternion import quat_from_euler
from spaceval.platforms import load_platform
from spaceval.sim import RunRates, disturbance_plant_config, make_plant, run
from tests.sim_doubles import LowPassEstimator, PDController


def _pose(x, y, yaw, z=0.0):
    return np.concatenate([[x, y, z], quat_from_euler(np.array([0.0, 0.0, yaw])), np.zeros(6)])


def _estimators(kind: str, platform: str):
    if kind == "double":
        return {"space": LowPassEstimator(), "underwater": LowPassEstimator(0.2)}
    p = load_platform(platform)
    return {"space": DisturbanceEKF(nominal_model(p, orbital=True), EKFSettings())}


@pytest.mark.parametrize(("platform", "kind", "log_from", "rates"), [
    ("atmos", "double", 0.5, RunRates()),
    ("atmos", "ekf", 0.37, RunRates(log_hz=50.0)),  # inside a controller period, every other tick logged
    ("bluerov2_heavy", "ekf", 1.0, RunRates()),
])
def test_log_from_logs_what_the_full_run_logs_from_there_on(platform, kind, log_from, rates):
    planar = platform == "atmos"
    z = 0.0 if planar else -0.5
    logs = []
    for lf in (0.0, log_from):
        plant = make_plant(disturbance_plant_config(platform, alpha=1.31, scale=1.0, seed=0))
        ctrl = PDController(_pose(2.0, 0.2, 0.3, z=z), planar=planar, bias=np.array([0.01, 0, 0, 0, 0, 0]))
        logs.append(run(plant, ctrl, _estimators(kind, platform), duration=2.0, x0=_pose(1.5, 0.0, 0.0, z=z),
                        seed=4, rates=rates, log_from=lf))
    full, lean = logs
    assert set(full.streams) == set(lean.streams)
    for name, st in full.streams.items():
        keep = st.t >= log_from - 1e-9
        got = lean.streams[name]
        assert keep.sum() == len(got) > 0 and not keep.all()
        np.testing.assert_array_equal(got.t, st.t[keep])
        for key, val in st.data.items():
            np.testing.assert_array_equal(got[key], np.asarray(val)[keep], err_msg=f"{name}/{key}")
