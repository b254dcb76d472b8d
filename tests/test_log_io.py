"""Run logs: NPZ round trip (exact), MCAP round trip (channels, counts, times, schemas), write speed."""

from __future__ import annotations

import numpy as np
import pytest

from spaceval.models.quaternion import quat_from_euler
from spaceval.report.log_io import read_mcap, read_npz, write_mcap, write_npz
from spaceval.sim import disturbance_plant_config, make_plant, run
from spaceval.sim.runner import RunLog, Stream
from tests.sim_doubles import LowPassEstimator, PDController


def pose(x, y, yaw):
    return np.concatenate([[x, y, 0.0], quat_from_euler(np.array([0.0, 0.0, yaw])), np.zeros(6)])


@pytest.fixture(scope="module")
def log():
    plant = make_plant(disturbance_plant_config("atmos", alpha=1.31, scale=1.0, seed=0))
    ctrl = PDController(pose(2.0, 0.2, 0.3), planar=True)
    return run(plant, ctrl, {"space": LowPassEstimator(), "underwater": LowPassEstimator(0.3)}, duration=2.0,
               x0=pose(1.5, 0.0, 0.0), seed=5)


def test_npz_round_trip_is_exact(log, tmp_path):
    back = read_npz(write_npz(log, tmp_path / "run.npz"))
    assert set(back.streams) == set(log.streams)
    for name, s in log.streams.items():
        b = back.streams[name]
        np.testing.assert_array_equal(b.t, s.t)
        assert b.rate_hz == s.rate_hz and set(b.data) == set(s.data)
        for k, v in s.data.items():
            np.testing.assert_array_equal(b.data[k], v)
            assert b.data[k].dtype == v.dtype, k
    assert back.meta["seed"] == 5 and back.meta["plant_config"]["kind"] == "atmos_floor"


def test_mcap_round_trip(log, tmp_path):
    out = read_mcap(write_mcap(log, tmp_path / "run.mcap"))
    msgs = out["messages"]
    n_p, n_c = len(log.plant), len(log.control)
    expected = {"/state": n_p, "/measurement": n_p, "/pose/true": n_p, "/pose/measured": n_p,
                "/wrench/applied": n_p, "/thrusters": n_p, "/disturbance/true": n_p, "/wrench/command": n_c,
                "/reference": n_c, "/solver": n_c, "/estimate/space": len(log.estimates["space"]),
                "/estimate/underwater": len(log.estimates["underwater"])}
    assert {k: len(v) for k, v in msgs.items()} == expected
    assert all(enc == ("json", "jsonschema") for enc in out["encodings"].values())
    assert out["schemas"]["/pose/true"] == "foxglove.PoseInFrame"
    # log times in ns, values round-trip
    times = [t for t, _ in msgs["/state"]]
    np.testing.assert_array_equal(times, np.round(log.plant.t * 1e9).astype(np.int64))
    i = 57
    m = msgs["/state"][i][1]
    x = log.plant["x_true"][i]
    assert [m["position"]["x"], m["orientation"]["w"], m["angular_velocity"]["z"]] == [x[0], x[3], x[12]]
    e = msgs["/estimate/space"][10][1]
    assert e["d_hat"] == log.estimates["space"]["d_hat"][10].tolist()
    s = msgs["/solver"][3][1]
    assert s["status"] == "ok" and s["iterations"] == 1 and s["fallback"] is False
    assert msgs["/wrench/applied"][5][1]["saturated"] in (True, False)
    assert out["metadata"]["spaceval.run"]["seed"] == 5


def test_mcap_of_a_whole_75_s_run_holds_every_message(tmp_path):
    """A full-size log (75 s at the pipeline's rates) is written completely. Its speed is measured in
    benchmarks/bench_validate.py, not here: a timed unit test fails on a loaded machine."""
    n, nc, ne = 7501, 1500, 3751
    rng = np.random.default_rng(0)

    def stream(n, rate, shapes):
        return Stream(t=np.arange(n) / rate, data={k: rng.normal(size=(n, *s)) for k, s in shapes.items()},
                      rate_hz=rate)

    plant = stream(n, 100.0, {"x_true": (13,), "x_meas": (13,), "t_meas": (), "u_cmd": (6,), "achieved": (6,),
                              "applied": (6,), "thruster_commands": (8,), "thruster_forces": (8,),
                              "d_true": (6,), "d_equivalent": (6,)})
    plant.data["saturated"] = np.zeros(n, bool)
    ctrl = stream(nc, 20.0, {"x_meas": (13,), "d_hat": (6,), "u": (6,), "u_space": (6,), "solve_time_s": ()})
    ctrl.data.update(status=np.array(["ok"] * nc), iterations=np.ones(nc, np.int64), fallback=np.zeros(nc, bool))
    est = stream(ne, 50.0, {"d_hat": (6,), "d_cov_diag": (6,), "nis": ()})
    big = RunLog(meta={"seed": 0}, streams={"plant": plant, "control": ctrl, "estimate/space": est})
    write_mcap(big, tmp_path / "big.mcap")
    counts = {k: len(v) for k, v in read_mcap(tmp_path / "big.mcap")["messages"].items()}
    assert counts["/state"] == n and counts["/solver"] == nc and counts["/estimate/space"] == ne
