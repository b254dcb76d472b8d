"""Judging recorded runs (``spaceval judge``) and exporting plans (``spaceval export``).

The oracle is a simulated validate run of a short mission: written out as a ROS 2 bag (both storages, through
rosbags' writer) and as CSV, then judged offline — the verdict, δ and executed ρ must equal the in-process
ones, and the replayed dual EKF's estimates the in-process filter's. Messy variants of the same recording
(dropped samples, a gap, a clock offset, a NED-declared pose topic, out-of-order stamps) and corrupted bags
must give the behaviour docs/judge.md documents.
"""

from __future__ import annotations

import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from spaceval.cli import main
from spaceval.cli.output import verdict_rows
from spaceval.errors import SpacevalError
from spaceval.recordings.bag import BagTopics, read_bag, write_bag
from spaceval.recordings.csvlog import read_csv, write_csv
from spaceval.recordings.series import (
    ConditionOptions,
    Recording,
    Series,
    body_to_flu,
    condition,
    pose_to_enu,
)
from spaceval.recordings.simulated import recording_from_runlog
from spaceval.report.recorded import judge_to_dir
from spaceval.validation.pipeline import ValidateOptions
from spaceval.validation.recorded import (
    JudgeOptions,
    admissible_gap,
    excursion,
    judge_recording,
    load_plan_dir,
    replay_ekf,
)

from .conftest import ROOT, validate_with_preroll

MISSION = ROOT / "tests" / "data" / "judge_small.yaml"
PREROLL = 2.0
TOPICS = BagTopics(measurement="/odom", space_wrench="/cmd/wrench_space", start="/mission/start")
TOPIC_ARGS = ["--start-topic", "/mission/start", "--measurement-topic", "/odom", "--space-wrench-topic",
              "/cmd/wrench_space"]


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    """One simulated run (with its pre-roll, so the recording starts before the mission) and its plan dir."""
    out = tmp_path_factory.mktemp("sim")
    opts = ValidateOptions(nonlinear_certificate=False, figures=False, logs=False, space_run=True,
                           compiled=False, preroll_s=PREROLL)
    summary, full = validate_with_preroll(MISSION, out, opts)
    # the runs flown, the last per platform: the judged ones (the disturbance calibration flies a run per iteration)
    last = {lg.meta["platform"]: lg for lg in full}
    log = last[summary["underwater"]["platform"]]
    rec = recording_from_runlog(log, mission_start_s=PREROLL)
    return {"summary": summary, "log": log, "rec": rec, "plan": out, "pd": load_plan_dir(out), "tmp": out,
            "space_log": last[summary["space"]["platform"]]}


def _judge(rec: Recording, sim, **cond) -> dict:
    cond.setdefault("start_s", PREROLL if rec.start_ns is None else None)
    return judge_recording(rec, sim["pd"], JudgeOptions(figures=False, condition=ConditionOptions(**cond))).summary


def _assert_same_run(j: dict, s: dict, tol: float = 1e-9) -> None:
    a, b = s["underwater"], j["underwater"]
    assert b["verdict"] == a["verdict"]
    for k in ("delta", "robustness", "robustness_knots"):
        assert abs(b[k] - a[k]) <= tol, (k, a[k], b[k])
    for ax, v in a["disturbance"]["peak_ratio"].items():
        assert abs(b["disturbance"]["peak_ratio"][ax] - v) <= tol, ax
    assert b["disturbance"]["fraction_inside"] == a["disturbance"]["fraction_inside"]


def _replayed(rec: Recording, sim, **cond) -> dict:
    cond.setdefault("start_s", PREROLL if rec.start_ns is None else None)
    c = condition(rec, sim["pd"].t_f, ConditionOptions(**cond))

    m = sim["pd"].mission
    est = replay_ekf(c, m.space, m.underwater, sim["pd"].plan.alpha,
                     JudgeOptions())
    return est


def _in_process(sim, name: str) -> tuple[np.ndarray, np.ndarray]:
    e = sim["log"].streams[f"estimate/{name}"]
    return e.t - PREROLL, e["d_hat"]


def _with(rec: Recording, role: str, s: Series) -> Recording:
    series = dict(rec.series)
    series[role] = s
    return Recording(rec.file, rec.format, series, rec.start_ns, rec.start_source, rec.start_recv_ns,
                     rec.start_stamped)


# --- the oracle: a simulated run, recorded and judged ---------------------------------------------------------


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_a_bag_of_a_simulated_run_gives_its_verdict_and_estimates(sim, tmp_path: Path, storage: str) -> None:
    bag = write_bag(sim["rec"], tmp_path / "run", storage, TOPICS)
    rec = read_bag(bag, TOPICS)
    assert rec.format == storage and rec.start_ns == sim["rec"].start_ns
    j = _judge(rec, sim)
    _assert_same_run(j, sim["summary"])
    # the replayed dual EKF is the in-process one: same d̂ at the same times, both filters
    est = _replayed(rec, sim)
    for name in ("underwater", "space"):
        t, d = _in_process(sim, name)
        e = est[f"estimate/{name}"]
        assert np.max(np.abs(e.t - t)) < 1e-9
        assert np.max(np.abs(e["d_hat"] - d)) < 1e-9, name
    assert j["underwater"]["gaps"]["conclusive"] and j["recording"]["gaps_total"] == 0


def _printed(text: str, label: str) -> str:
    """The value of the row ``label`` of a table printed by :func:`spaceval.cli.output.print_rows`."""
    return next(ln[len(label):].strip() for ln in text.splitlines() if ln.startswith(label + " "))


def test_cli_judges_a_bag_and_a_csv_log_into_the_validate_report(sim, tmp_path: Path, capsys) -> None:
    bag = write_bag(sim["rec"], tmp_path / "run.bag", "mcap", TOPICS)
    out = tmp_path / "judged"
    assert main(["judge", str(bag / "run.bag.mcap"), "--plan", str(sim["plan"]), "-o", str(out),
                 "--start-topic", "/mission/start", "--measurement-topic", "/odom",
                 "--space-wrench-topic", "/cmd/wrench_space"]) == 0
    text = capsys.readouterr().out
    # the verdict table has validate's format and, for this recording of a simulated run, validate's numbers
    ref = dict(verdict_rows(sim["summary"], "sim"))
    assert ref["space"].endswith(f"(verdict {sim['summary']['space']['verdict']})") and "wall time" in ref
    for label in ("alpha*", "rho (plan)", "underwater"):
        assert _printed(text, label) == ref[label], label
    assert _printed(text, "VERDICT").split()[0] == ref["VERDICT"].split()[0] == sim["summary"]["underwater"]["verdict"]
    assert _printed(text, "gaps").startswith("0 (longest pose interval")
    assert _printed(text, "report") == f"{out}/index.html"
    for f in ("summary.json", "index.html", "underwater.png"):
        assert (out / f).exists(), f
    s = json.loads((out / "summary.json").read_text())
    assert set(sim["summary"]) <= set(s)
    assert set(sim["summary"]["underwater"]) <= set(s["underwater"])
    # the claim and the formulas are validate's; what only a simulation sets is None
    assert s["claim"] == sim["summary"]["claim"]
    for k in ("spec", "spec_underwater_exact", "time_scale", "regions", "mission"):
        assert s["inputs"][k] == sim["summary"]["inputs"][k], k
    assert s["inputs"]["seed"] is None and s["inputs"]["recording"].endswith("run.bag.mcap")
    _assert_same_run(s, sim["summary"])
    html = (out / "index.html").read_text()
    assert "Recording" in html and s["underwater"]["verdict"] in html
    # the same run as a CSV log
    csv = write_csv(sim["rec"], tmp_path / "run.csv")
    assert main(["judge", str(csv), "--plan", str(sim["plan"]), "-o", str(out), "--start", str(PREROLL),
                 "--no-figures", "--json"]) == 0
    s2 = json.loads(capsys.readouterr().out)
    _assert_same_run(s2, sim["summary"])
    assert not (out / "index.html").exists()  # the output directory was replaced as a whole


def test_csv_log_round_trip_is_exact(sim, tmp_path: Path) -> None:
    rec = read_csv(write_csv(sim["rec"], tmp_path / "r.csv"))
    for role, s in sim["rec"].series.items():
        assert np.array_equal(rec[role].t_ns, s.t_ns) and np.array_equal(rec[role].values, s.values), role
    assert np.array_equal(rec["measurement"].twist, sim["rec"]["measurement"].twist)


# --- messy recordings ------------------------------------------------------------------------------------------


def test_five_percent_dropped_pose_samples_are_reported_and_keep_the_verdict(sim) -> None:
    rec = sim["rec"]
    rng = np.random.default_rng(3)
    pose = rec["pose"]
    drop = rng.random(len(pose)) < 0.05
    drop[[0, -1]] = False
    j = _judge(_with(rec, "pose", pose.take(~drop)), sim)
    assert j["underwater"]["verdict"] == sim["summary"]["underwater"]["verdict"] == "PASS"
    # the oracle for the gaps: maximal runs of dropped samples inside the mission window
    t = (pose.t_ns - rec.start_ns) / 1e9
    t_f = sim["pd"].t_f
    kept = np.flatnonzero(~drop)
    lo = kept[np.searchsorted(t[kept], 0.0, side="right") - 1]
    hi = kept[np.searchsorted(t[kept], t_f, side="left")]
    runs, longest, k = 0, 0, lo
    while k < hi:
        if drop[k]:
            n = 0
            while drop[k]:
                n, k = n + 1, k + 1
            runs, longest = runs + 1, max(longest, n)
        k += 1
    topic = j["recording"]["topics"]["pose"]
    assert topic["gaps"] == runs > 0
    assert j["underwater"]["gaps"]["longest_pose_interval_s"] == pytest.approx((longest + 1) * 0.01, abs=1e-9)
    # fewer samples of the same trajectory: δ can only shrink, ρ only grow (up to the knots' interpolation)
    assert j["underwater"]["delta"] <= sim["summary"]["underwater"]["delta"] + 1e-3
    assert abs(j["underwater"]["robustness"] - sim["summary"]["underwater"]["robustness"]) < 1e-3


def test_a_gap_that_could_hide_a_violation_makes_the_verdict_inconclusive(sim) -> None:
    rec = sim["rec"]

    def gapped(a: float, b: float) -> Recording:
        out = rec
        for role in ("pose", "measurement"):
            s = rec[role]
            t = (s.t_ns - rec.start_ns) / 1e9
            out = _with(out, role, s.take(~((t > a + 1e-6) & (t < b - 1e-6))))
        return out

    j = _judge(gapped(3.0, 3.2), sim)
    uw = j["underwater"]
    assert uw["verdict"] == "INCONCLUSIVE" and "could hide" in uw["reason"]
    assert uw["reason_code"] == "inconclusive_gap"
    g = uw["gaps"]
    assert g["longest_pose_interval_s"] == pytest.approx(0.2, abs=1e-9)
    assert [x["length_s"] for x in j["recording"]["gaps"] if x["role"] == "pose"] == pytest.approx([0.2])
    # the rule, recomputed from the reported bounds: e(g) = min(v̄ g/2, ā g²/8) ≥ ρ_exec, g* below the gap
    e = max(excursion(0.2, b["v_bar"], b["a_bar"]) for b in g["motion_bounds"].values())
    assert e == pytest.approx(g["hidden_excursion_max"]) and e >= uw["robustness"]
    assert g["admissible_gap_s"] < 0.2
    # a gap shorter than the admissible one keeps the PASS
    short = 0.8 * g["admissible_gap_s"]
    j2 = _judge(gapped(3.0, 3.0 + short), sim)
    assert j2["underwater"]["verdict"] == "PASS" and j2["underwater"]["gaps"]["conclusive"]
    assert j2["underwater"]["reason_code"] != "inconclusive_gap"


def test_a_window_without_samples_is_inconclusive_with_its_reason_code(sim, monkeypatch) -> None:
    """ρ = −∞ (a window of φ holds no pose sample) with d̂ inside α*·D: INCONCLUSIVE, ``inconclusive_window``."""
    import dataclasses

    import spaceval.validation.judge as judge_mod

    real = judge_mod.judge

    def no_sample(scenario, log):
        v = real(scenario, log)
        return dataclasses.replace(v, robustness=-math.inf, verdict="FAIL", reason="φ violated (ρ = -inf)")

    monkeypatch.setattr(judge_mod, "judge", no_sample)
    uw = _judge(sim["rec"], sim)["underwater"]
    assert uw["disturbance_within_bounds"]
    assert uw["verdict"] == "INCONCLUSIVE" and uw["reason_code"] == "inconclusive_window"
    assert "holds no pose sample" in uw["reason"] and not uw["gaps"]["conclusive"]


def test_admissible_gap_inverts_the_excursion_bound() -> None:
    for v, a, m in ((0.7, 5.0, 0.2), (3.9, 76.0, 0.187), (math.inf, 2.0, 0.1), (0.1, 100.0, 0.05)):
        g = admissible_gap(m, v, a)
        assert excursion(g, v, a) == pytest.approx(m)
        assert excursion(1.01 * g, v, a) > m
    assert admissible_gap(-0.1, 1.0, 1.0) == 0.0


def test_a_30_ms_clock_offset_is_found_from_receive_times_and_corrected(sim, tmp_path: Path) -> None:
    rec = sim["rec"]
    w = rec["wrench"]
    late = Series("wrench", w.source, w.t_ns - 30_000_000, w.values, recv_ns=w.t_ns)  # its clock runs 30 ms behind
    bag = read_bag(write_bag(_with(rec, "wrench", late), tmp_path / "b", "mcap", TOPICS), TOPICS)
    j = _judge(bag, sim)
    assert j["recording"]["topics"]["wrench"]["clock_offset_s"] == pytest.approx(0.030, abs=1e-9)
    _assert_same_run(j, sim["summary"])
    # without the alignment the 30 ms shift reaches the estimates (and the report says nothing was corrected)
    j0 = _judge(bag, sim, align_clocks=False)
    assert j0["recording"]["topics"]["wrench"]["clock_offset_s"] == 0.0
    assert j0["underwater"]["disturbance"]["peak_ratio"] != j["underwater"]["disturbance"]["peak_ratio"]
    # a CSV has no receive times: the offset is declared
    csv = read_csv(write_csv(_with(rec, "wrench", late), tmp_path / "late.csv"))
    _assert_same_run(_judge(csv, sim, start_s=PREROLL, clock_offsets={"wrench": 0.030}), sim["summary"])


def test_a_ned_declared_pose_topic_is_converted(sim, tmp_path: Path) -> None:
    rec = sim["rec"]
    ned = rec
    for role in ("pose", "measurement"):
        s = rec[role]
        tw = None if s.twist is None else body_to_flu(s.twist)
        ned = _with(ned, role, Series(role, s.source, s.t_ns, pose_to_enu(s.values), tw))
    bag = write_bag(ned, tmp_path / "ned", "sqlite3", TOPICS, frame="map_ned")
    with pytest.raises(SpacevalError, match="says NED"):
        read_bag(bag, TOPICS)
    topics = BagTopics(**{**TOPICS.__dict__, "world": "ned"})
    j = _judge(read_bag(bag, topics), sim)
    _assert_same_run(j, sim["summary"], tol=1e-9)
    assert any("NED" in n for n in j["recording"]["notes"])


def test_ned_frd_conversion_is_the_rep103_one() -> None:
    # facing north, level, in NED/FRD (identity) is yaw +π/2 in ENU/FLU; a point 1 m north, 2 m down
    p = pose_to_enu(np.array([[1.0, 0.0, 2.0, 1.0, 0.0, 0.0, 0.0]]))
    assert np.allclose(p[0, :3], [0.0, 1.0, -2.0])
    assert np.allclose(p[0, 3:], [math.cos(math.pi / 4), 0, 0, math.sin(math.pi / 4)])
    rng = np.random.default_rng(0)
    q = rng.normal(size=(20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 0] < 0] *= -1
    x = np.column_stack([rng.normal(size=(20, 3)), q])
    assert np.allclose(pose_to_enu(pose_to_enu(x)), x)  # an involution


def test_out_of_order_stamps_and_duplicates_are_sorted_and_reported(sim) -> None:
    rec = sim["rec"]
    p = rec["pose"]
    order = np.arange(len(p))
    order[100:110] = order[100:110][::-1]
    shuffled = Series("pose", p.source, np.r_[p.t_ns[order], p.t_ns[:5]], np.vstack([p.values[order], p.values[:5]]))
    j = _judge(_with(rec, "pose", shuffled), sim)
    _assert_same_run(j, sim["summary"])
    notes = " ".join(j["recording"]["notes"])
    assert "out of order" in notes and "dropped 5 duplicated" in notes
    bad = p.values[:5].copy()
    bad[:, 0] += 0.1
    clash = Series("pose", p.source, np.r_[p.t_ns, p.t_ns[:5]], np.vstack([p.values, bad]))
    with pytest.raises(SpacevalError, match="same stamp carry different values"):
        _judge(_with(rec, "pose", clash), sim)


def test_a_pose_only_recording_derives_the_twist_like_the_simulated_sensor(sim) -> None:
    """Without a twist the EKF's velocities come from the poses, with the simulated sensor's differentiation."""
    from spaceval.recordings.series import twist_from_poses
    from spaceval.sim.config import SensorConfig
    from spaceval.sim.sensors import MocapSensor

    x = sim["log"].plant["x_true"]
    t = sim["log"].plant.t
    sensor = MocapSensor(SensorConfig(position_std_m=0.0, attitude_std_rad=0.0), planar=False)
    sensor.reset(0.0, np.r_[x[0, :7], np.zeros(6)], np.random.default_rng(0))
    ref = [np.zeros(6)]
    for k in range(1, t.size):
        sensor.update(t[k], x[k])
        ref.append(sensor.latest().nu)
    assert np.max(np.abs(twist_from_poses(t, x[:, :7]) - np.array(ref))) < 1e-9
    rec = sim["rec"]
    pose_only = Recording(rec.file, rec.format, {"pose": rec["pose"], "wrench": rec["wrench"]}, rec.start_ns,
                          rec.start_source, rec.start_recv_ns)
    j = _judge(pose_only, sim)
    uw, ref_uw = j["underwater"], sim["summary"]["underwater"]
    assert uw["delta"] == pytest.approx(ref_uw["delta"], abs=1e-12)
    # the estimate differs (noise-free poses, the space wrench recovered through eq. 19) but agrees closely
    for ax, v in ref_uw["disturbance"]["peak_ratio"].items():
        assert abs(uw["disturbance"]["peak_ratio"][ax] - v) < 0.15, ax


def test_a_recording_that_ends_before_the_mission_does_is_refused(sim) -> None:
    rec = sim["rec"]
    p = rec["pose"]
    t = (p.t_ns - rec.start_ns) / 1e9
    with pytest.raises(SpacevalError, match="before the mission ends") as exc:
        _judge(_with(rec, "pose", p.take(t < 3.0)), sim)
    assert "pose" in str(exc.value)
    q = p.values.copy()
    q[50, 3:7] *= 1.5
    with pytest.raises(SpacevalError, match="not a unit quaternion") as exc:
        _judge(_with(rec, "pose", Series("pose", "x.bag:/mocap/pose", p.t_ns, q)), sim)
    assert "x.bag:/mocap/pose at stamp" in str(exc.value)


# --- corrupted bags ----------------------------------------------------------------------------------------------


def test_corrupted_and_wrong_bags_give_clear_errors(sim, tmp_path: Path, capsys) -> None:
    bag = write_bag(sim["rec"], tmp_path / "ok", "mcap", TOPICS)
    f = bag / "ok.mcap"
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    db = write_bag(sim["rec"], tmp_path / "db", "sqlite3", TOPICS) / "db.db3"
    junk = tmp_path / "junk.db3"
    junk.write_bytes(b"SQLite format 3\x00" + bytes(range(256)) * 20)
    trunc = tmp_path / "trunc.db3"
    trunc.write_bytes(db.read_bytes()[:4096])
    plan = str(sim["plan"])
    cases = [
        (str(cut), [], "cut.mcap"),
        (str(junk), [], "junk.db3"),
        (str(trunc), [], "trunc.db3"),
        (str(tmp_path / "missing.mcap"), [], "not found"),
        (str(f), ["--pose-topic", "/nope"], "no topic /nope"),
        (str(f), ["--pose-topic", "/cmd/wrench"], "must be one of"),
        (str(f), ["--wrench-topic", "/odom"], "must be one of"),
        (str(f), ["--clock-offset", "wrench:3"], "ROLE=SECONDS"),
    ]
    for path, extra, msg in cases:
        code = main(["judge", path, "--plan", plan, "-o", str(tmp_path / "o"), "--no-figures", *extra])
        err = capsys.readouterr().err
        assert code == 2, (path, extra, err)
        assert err.startswith("spaceval: error:") and msg in err and "Traceback" not in err, (msg, err)
        assert len(err.strip().splitlines()) == 1
    assert not (tmp_path / "o").exists()
    # the output directory: one mechanism (spaceval.atomic.output_dir) for the check, the lock and the write
    foreign = tmp_path / "foreign"
    foreign.mkdir()
    (foreign / "keep.txt").write_text("x")
    for out, msg in ((foreign, "exists, is not empty and was not written by spaceval"),
                     (cut, "exists and is not a directory")):
        code = main(["judge", str(f), "--plan", plan, "-o", str(out), "--no-figures", *TOPIC_ARGS])
        err = capsys.readouterr().err
        assert code == 2 and err.startswith(f"spaceval: error: {out}: {msg}") and "Traceback" not in err, err
    assert (foreign / "keep.txt").read_text() == "x"
    # a plan directory that is not one: refused (it is verified before any work), nothing written
    code = main(["judge", str(f), "--plan", str(tmp_path / "noplan"), "-o", str(tmp_path / "o"), "--no-figures",
                 *TOPIC_ARGS])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and err == [f"spaceval: error: {tmp_path / 'noplan'}: plan directory not found"], err
    assert not (tmp_path / "o").exists()


def test_a_bad_csv_log_names_file_and_line(tmp_path: Path) -> None:
    p = tmp_path / "bad.csv"
    p.write_text("t,x,y,z,qw,qx,qy,qz,Fx,Fy,Fz,tx,ty,tz\n0.0,0,0,0,1,0,0,0,,,,,,\n0.1,0,0,0,1,0,0,0,1,2,,,,\n")
    with pytest.raises(SpacevalError, match=r"bad\.csv:3.*partly filled"):
        read_csv(p)
    p.write_text("t,x,y,z,qw,qx,qy,qz\n0,0,0,0,1,0,0,0\n")
    with pytest.raises(SpacevalError, match="wrench columns"):
        read_csv(p)


# --- export ---------------------------------------------------------------------------------------------------------


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_export_writes_the_underwater_plan_as_a_bag(sim, tmp_path: Path, storage: str) -> None:
    from rosbags.rosbag2 import Reader
    from rosbags.typesys import Stores, get_typestore

    out = tmp_path / "plan_bag"
    assert main(["export", str(sim["plan"]), "--format", "ros2-bag", "--storage", storage, "-o", str(out),
                 "--t0", "100"]) == 0
    with np.load(sim["pd"].path / "underwater_plan.npz") as z:
        t, states, inputs = z["t"], z["states"], z["inputs"]
    ts = get_typestore(Stores.ROS2_HUMBLE)
    msgs: dict[str, list] = {}
    with Reader(out) as r:
        for c, _, raw in r.messages():
            msgs.setdefault(c.topic, []).append(ts.deserialize_cdr(raw, c.msgtype))
    (path,) = msgs["/plan/path"]
    pos = np.array([[p.pose.position.x, p.pose.position.y, p.pose.position.z] for p in path.poses])
    quat = np.array([[p.pose.orientation.w, p.pose.orientation.x, p.pose.orientation.y, p.pose.orientation.z]
                     for p in path.poses])
    stamps = np.array([p.header.stamp.sec + p.header.stamp.nanosec * 1e-9 for p in path.poses])
    assert np.array_equal(pos, states[:, 0:3]) and np.array_equal(quat, states[:, 3:7])
    assert np.allclose(stamps, 100 + t, atol=1e-9)
    (traj,) = msgs["/plan/trajectory"]
    tfs = np.array([p.time_from_start.sec + p.time_from_start.nanosec * 1e-9 for p in traj.points])
    assert np.allclose(tfs, t - t[0], atol=1e-9)
    vel = np.array([[v.linear.x, v.linear.y, v.linear.z, v.angular.x, v.angular.y, v.angular.z]
                    for p in traj.points for v in p.velocities])
    assert np.array_equal(vel, states[:, 7:13])
    wr = np.array([[m.wrench.force.x, m.wrench.force.y, m.wrench.force.z, m.wrench.torque.x, m.wrench.torque.y,
                    m.wrench.torque.z] for m in msgs["/plan/wrench"]])
    assert np.array_equal(wr, inputs)
    assert main(["export", str(sim["plan"]), "-o", str(out)]) == 2  # never overwritten


def test_export_csv_in_ned_converts_back(sim, tmp_path: Path) -> None:
    from spaceval.trajectory import read_trajectory

    out = tmp_path / "plan_ned.csv"
    assert main(["export", str(sim["plan"]), "--format", "csv", "--frame", "ned", "-o", str(out)]) == 0
    s = read_trajectory(out)
    with np.load(sim["pd"].path / "underwater_plan.npz") as z:
        states = z["states"]
    pose = np.column_stack([s[c] for c in ("x", "y", "z", "qw", "qx", "qy", "qz")])
    assert np.allclose(pose_to_enu(pose), states[:, 0:7], atol=1e-12)
    tw = np.column_stack([s[c] for c in ("vx", "vy", "vz", "wx", "wy", "wz")])
    assert np.allclose(body_to_flu(tw), states[:, 7:13], atol=1e-12)


def test_shutil_is_not_left_with_temp_dirs(sim, tmp_path: Path, monkeypatch) -> None:
    import spaceval.report.recorded as recorded_mod

    out = tmp_path / "j"
    judge_to_dir(sim["rec"], sim["pd"], out, JudgeOptions(figures=False,
                                                              condition=ConditionOptions(start_s=PREROLL)))
    assert sorted(p.name for p in tmp_path.iterdir() if not p.name.endswith(".lock")) == ["j"]
    # an output that may not be replaced is refused before any work (the judge is never called)
    calls = []
    monkeypatch.setattr(recorded_mod, "judge_recording", lambda *a, **k: calls.append(a))
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "keep.txt").write_text("x")
    with pytest.raises(SpacevalError, match="other: exists, is not empty and was not written by spaceval"):
        judge_to_dir(sim["rec"], sim["pd"], tmp_path / "other", JudgeOptions(figures=False))
    assert (tmp_path / "other" / "keep.txt").exists()
    (tmp_path / "file").write_text("x")
    with pytest.raises(SpacevalError, match="file: exists and is not a directory"):
        judge_to_dir(sim["rec"], sim["pd"], tmp_path / "file", JudgeOptions(figures=False))
    assert calls == []
    shutil.rmtree(out)


def test_thruster_commands_through_the_allocation_give_the_same_verdict(sim, tmp_path: Path) -> None:
    """Thruster forces (Float64MultiArray, no header: the receive time is the stamp) mapped by u = G f."""
    from spaceval.platforms import load_platform
    from spaceval.recordings.bag import MessageFactory, write_messages

    rec = sim["rec"]
    G = load_platform("bluerov2_heavy").G
    f = MessageFactory()
    T = f.T
    layout = T["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0)
    w = rec["wrench"]
    forces = np.linalg.lstsq(G, w.values.T, rcond=None)[0].T  # G has full row rank: G f = u exactly (to rounding)
    msgs = [("/thrusters", "std_msgs/msg/Float64MultiArray", int(ns),
             T["std_msgs/msg/Float64MultiArray"](layout=layout, data=np.ascontiguousarray(fi, float)))
            for ns, fi in zip(w.t_ns, forces, strict=True)]
    for role, topic in (("pose", "/mocap/pose"), ("measurement", "/odom"), ("space_wrench", "/cmd/wrench_space")):
        s = rec[role]
        for i in range(len(s)):
            ns = int(s.t_ns[i])
            if role == "pose":
                m, typ = f.pose_stamped(ns, "map", s.values[i]), "geometry_msgs/msg/PoseStamped"
            elif role == "measurement":
                m, typ = f.odometry(ns, "map", "base_link", s.values[i], s.twist[i]), "nav_msgs/msg/Odometry"
            else:
                m, typ = f.wrench_stamped(ns, "base_link", s.values[i]), "geometry_msgs/msg/WrenchStamped"
            msgs.append((topic, typ, ns, m))
    msgs.sort(key=lambda m: m[2])
    bag = write_messages(tmp_path / "thr", "mcap", msgs, f)
    topics = BagTopics(measurement="/odom", wrench=None, thrusters="/thrusters", space_wrench="/cmd/wrench_space")
    rec2 = read_bag(bag, topics, G)
    assert rec2["wrench"].stamped is False
    assert np.max(np.abs(rec2["wrench"].values - w.values)) < 1e-9
    j = _judge(Recording(rec2.file, rec2.format, rec2.series, rec.start_ns, "start", rec.start_ns), sim)
    _assert_same_run(j, sim["summary"], tol=1e-6)
    with pytest.raises(SpacevalError, match="2 thruster values"):
        bad = [("/thrusters", "std_msgs/msg/Float64MultiArray", 1, T["std_msgs/msg/Float64MultiArray"](layout=layout, data=np.zeros(2))), *msgs]
        read_bag(write_messages(tmp_path / "thr2", "mcap", bad, f), topics, G)


def test_uneven_120_hz_mocap_with_20_hz_commands(sim) -> None:
    """The pose resampled onto jittered 120 Hz stamps (no twist: derived), commands at 20 Hz: judged, PASS."""
    rec = sim["rec"]
    p = rec["pose"]
    t = (p.t_ns - p.t_ns[0]) / 1e9
    rng = np.random.default_rng(5)
    tt = np.arange(0.0, t[-1], 1 / 120) + rng.uniform(-1e-3, 1e-3, size=int(np.ceil(t[-1] * 120)))
    tt = np.r_[np.clip(np.sort(tt), 0.0, t[-1]), t[-1]]
    pos = np.column_stack([np.interp(tt, t, p.values[:, i]) for i in range(3)])
    q = np.column_stack([np.interp(tt, t, p.values[:, 3 + i]) for i in range(4)])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    ns = p.t_ns[0] + np.round(tt * 1e9).astype(np.int64)
    pose = Series("pose", "mocap:120Hz", ns, np.column_stack([pos, q]))
    j = _judge(Recording("r", "memory", {"pose": pose, "wrench": rec["wrench"]}, rec.start_ns, "s",
                         rec.start_ns), sim)
    uw, ref = j["underwater"], sim["summary"]["underwater"]
    assert uw["verdict"] == "PASS"
    assert j["recording"]["topics"]["pose"]["period_s"] == pytest.approx(1 / 120, rel=0.05)
    assert j["recording"]["topics"]["wrench"]["period_s"] == pytest.approx(1 / 20, rel=1e-6)
    assert abs(uw["delta"] - ref["delta"]) < 2e-3 and abs(uw["robustness"] - ref["robustness"]) < 2e-3
    assert max(uw["disturbance"]["peak_ratio"].values()) < 1.0


def test_the_space_platform_on_its_floor_is_judged_against_the_space_plan(sim, tmp_path: Path) -> None:
    """ATMOS flying the space plan (φ_sp, α*·D_sp, one space-model EKF): the simulated space run's verdict."""
    rec = recording_from_runlog(sim["space_log"], mission_start_s=PREROLL)
    bag = write_bag(rec, tmp_path / "atmos", "mcap", TOPICS)
    out = tmp_path / "judged"
    assert main(["judge", str(bag), "--plan", str(sim["plan"]), "-o", str(out), "--platform", "atmos",
                 "--start-topic", "/mission/start", "--measurement-topic", "/odom"]) == 0
    s = json.loads((out / "summary.json").read_text())
    assert s["underwater"] is None and s["judged"]["run"] == "space"
    a, b = sim["summary"]["space"], s["space"]
    assert b["verdict"] == a["verdict"]
    for k in ("delta", "robustness", "robustness_knots"):
        assert abs(b[k] - a[k]) <= 1e-9, k
    for ax, v in a["disturbance"]["peak_ratio"].items():
        assert abs(b["disturbance"]["peak_ratio"][ax] - v) <= 1e-9, ax
    assert (out / "space.png").exists() and "space platform" in (out / "index.html").read_text()


def test_a_message_that_does_not_decode_is_named_by_topic_and_time(tmp_path: Path) -> None:
    from rosbags.rosbag2 import StoragePlugin, Writer

    from spaceval.recordings.bag import MessageFactory

    f = MessageFactory()
    p = tmp_path / "bad"
    with Writer(p, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        c = w.add_connection("/mocap/pose", "geometry_msgs/msg/PoseStamped", typestore=f.ts)
        cw = w.add_connection("/cmd/wrench", "geometry_msgs/msg/WrenchStamped", typestore=f.ts)
        w.write(c, 1_000_000_000, f.ts.serialize_cdr(f.pose_stamped(1_000_000_000, "map", [0, 0, 0, 1, 0, 0, 0]),
                                                     "geometry_msgs/msg/PoseStamped"))
        w.write(c, 2_500_000_000, bytes(f.ts.serialize_cdr(f.pose_stamped(2, "map", [0, 0, 0, 1, 0, 0, 0]),
                                                           "geometry_msgs/msg/PoseStamped"))[:20])
        w.write(cw, 3_000_000_000, f.ts.serialize_cdr(f.wrench_stamped(3, "b", [0] * 6),
                                                      "geometry_msgs/msg/WrenchStamped"))
    with pytest.raises(SpacevalError, match=r"bad:/mocap/pose: message at receive time 2\.500000000 s does not decode"):
        read_bag(p)


# --- spec robustness on the judge's CSV logs and the exported plan: φ_uw -------------------------------------------


def _epoch_plus(path: Path, seconds: float) -> str:
    """The first stamp of the CSV ``path`` plus ``seconds``, as exact decimal text (the file's clock)."""
    from decimal import Decimal

    first = path.read_text().splitlines()[1].split(",")[0]
    return str(Decimal(first) + Decimal(repr(seconds)))


def test_spec_robustness_of_a_judged_csv_log_is_the_judges_underwater_rho(sim, tmp_path: Path, capsys) -> None:
    """The CSV log judged (quaternion columns, multi-rate rows with empty cells) read back by `spec robustness
    --plan`: φ_uw, evaluated at the mission start, gives the ρ executed the judge reported."""
    csv = write_csv(sim["rec"], tmp_path / "run.csv")
    assert main(["judge", str(csv), "--plan", str(sim["plan"]), "-o", str(tmp_path / "j"), "--start", str(PREROLL),
                 "--no-figures", "--json"]) == 0
    judged = json.loads(capsys.readouterr().out)["underwater"]
    at = _epoch_plus(csv, PREROLL)
    assert main(["spec", "robustness", str(MISSION), "-t", str(csv), "--plan", str(sim["plan"]), "--at", at,
                 "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    mapping = json.loads((sim["pd"].path / "mapping.json").read_text())
    assert res["underwater"] is True and res["time_scale"] == mapping["time_scale"]
    assert res["formula"] == mapping["formula_underwater"]  # φ_uw, the formula the judge evaluates
    assert res["derived"] == ["roll", "pitch", "yaw"]  # from qw, qx, qy, qz
    assert res["samples"] == len(sim["rec"]["pose"])  # the pose rows only
    assert res["rho"] == pytest.approx(judged["robustness"], abs=1e-9)
    assert res["satisfaction"] == judged["satisfaction"]
    # the same with --time-scale; and the space formula on the same log is another number (the scale matters)
    assert main(["spec", "robustness", str(MISSION), "-t", str(csv), "--time-scale", repr(mapping["time_scale"]),
                 "--at", at, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["rho"] == pytest.approx(res["rho"], abs=1e-12)  # the same instant by its stamp
    assert main(["spec", "robustness", str(MISSION), "-t", str(csv), "--at", at, "--json"]) == 0
    phi_sp = json.loads(capsys.readouterr().out)
    # φ_sp's F[12,12] in(Xf) looks past the 9 s log of the 7.06 s underwater mission: an empty window
    assert phi_sp["underwater"] is False and phi_sp["time_scale"] == 1.0
    assert phi_sp["rho"] == "-inf" and "warning" in phi_sp
    # the text output names the scaled formula and the derived angles
    assert main(["spec", "robustness", str(MISSION), "-t", str(csv), "--plan", str(sim["plan"]), "--at", at]) == 0
    out = capsys.readouterr().out
    assert "φ_uw" in out and "mapping.json" in out and "roll, pitch, yaw from the quaternion" in out


def test_spec_robustness_of_the_exported_plan_is_the_mappings_rho(sim, tmp_path: Path, capsys) -> None:
    out = tmp_path / "plan.csv"
    assert main(["export", str(sim["plan"]), "--format", "csv", "-o", str(out), "--quiet"]) == 0
    assert capsys.readouterr().out == ""
    mapping = json.loads((sim["pd"].path / "mapping.json").read_text())
    for extra in ([], ["--sampled"]):
        assert main(["spec", "robustness", str(MISSION), "-t", str(out), "--plan", str(sim["plan"]), "--json",
                     *extra]) == 0
        res = json.loads(capsys.readouterr().out)
        assert res["rho"] == pytest.approx(mapping["rho_underwater"], abs=1e-12), extra
    # --plan and --time-scale are one choice; a plan without a mapping has no φ_uw
    code = main(["spec", "robustness", str(MISSION), "-t", str(out), "--plan", str(sim["plan"]), "--time-scale", "1"])
    err = capsys.readouterr().err
    assert code == 2 and "not allowed with argument" in err
    space_only = tmp_path / "space_plan"
    shutil.copytree(sim["pd"].path, space_only)
    (space_only / "mapping.json").unlink()
    (space_only / "underwater_plan.npz").unlink()
    code = main(["spec", "robustness", str(MISSION), "-t", str(out), "--plan", str(space_only)])
    err = capsys.readouterr().err
    assert code == 2 and "run `spaceval map" in err and len(err.strip().splitlines()) == 1, err


# --- a still pre-roll without --start: the hint; --quiet ---------------------------------------------------------


def test_a_still_pre_roll_without_start_gives_a_hint(sim, tmp_path: Path, capsys) -> None:
    csv = write_csv(sim["rec"], tmp_path / "run.csv")  # a CSV has no start marker: t = 0 is the first pose sample
    out = tmp_path / "j"
    assert main(["judge", str(csv), "--plan", str(sim["plan"]), "-o", str(out), "--no-figures"]) == 0
    text = capsys.readouterr().out
    assert text.startswith(f"verifying {sim['plan']} against the mission")  # progress lines without --quiet
    assert f"reading {csv}\n" in text
    assert "replaying the dual EKF" in text
    s = json.loads((out / "summary.json").read_text())
    (hint,) = s["hints"]
    still = s["recording"]["still_at_start"]
    # the robot waits PREROLL s at the start, then follows the plan: the suggested start is the pre-roll
    assert still["left"] and still["still_s"] > still["plan_still_s"] + 1.0
    assert still["suggested_start_s"] == pytest.approx(PREROLL, abs=0.15)
    assert f"pass --start {still['suggested_start_s']:.1f}" in hint
    assert _printed(text, "hint") == hint
    # --quiet: the verdict table only (no progress, no hint line); the hint stays in summary.json
    assert main(["judge", str(csv), "--plan", str(sim["plan"]), "-o", str(out), "--no-figures", "--quiet"]) == 0
    quiet = capsys.readouterr().out
    assert "reading" not in quiet and "replaying" not in quiet and "hint" not in quiet
    assert _printed(quiet, "VERDICT") == _printed(text, "VERDICT")
    assert json.loads((out / "summary.json").read_text())["hints"] == [hint]
    # with the start given there is nothing to hint
    assert main(["judge", str(csv), "--plan", str(sim["plan"]), "-o", str(out), "--no-figures", "--start",
                 str(PREROLL)]) == 0
    assert "hint" not in capsys.readouterr().out
    s = json.loads((out / "summary.json").read_text())
    assert s["hints"] == [] and s["recording"]["still_at_start"] is None


def test_no_hint_when_the_recording_starts_with_the_mission(sim) -> None:
    """The same run cut at the mission start: the robot leaves the start pose when the plan does."""
    rec = sim["rec"]
    series = {r: x.take(x.t_ns >= rec.start_ns) for r, x in rec.series.items()}
    cut = Recording(rec.file, rec.format, series)  # no start marker, the first pose sample is the start
    j = judge_recording(cut, sim["pd"], JudgeOptions(figures=False))
    still = j.summary["recording"]["still_at_start"]
    assert still is not None and abs(still["suggested_start_s"]) < 0.5
    assert j.summary["hints"] == []
    assert j.summary["underwater"]["verdict"] == sim["summary"]["underwater"]["verdict"]


def test_still_at_start_against_a_plan_by_hand() -> None:
    from spaceval.validation.recorded import STILL_HINT_S, STILL_POSITION_M, still_at_start, still_hint

    plan_t = np.array([0.0, 1.0, 2.0, 3.0])
    plan_pose = np.zeros((4, 6))
    plan_pose[:, 0] = [0.0, 0.0, 1.0, 2.0]  # at rest for 1 s, then 1 m/s along x: leaves 5 cm after 1.05 s
    t = np.arange(0.0, 8.0, 0.01)
    x = np.clip(t - 4.0, 0.0, None)  # waits 3 s longer than the plan, then follows it
    pose = np.column_stack([x, np.zeros((t.size, 2)), np.ones(t.size), np.zeros((t.size, 3))])
    info = still_at_start(t, pose, plan_t, plan_pose, ["x", "y", "yaw"])
    assert info["still_s"] == pytest.approx(4.0 + STILL_POSITION_M, abs=0.011)
    assert info["plan_still_s"] == pytest.approx(1.0 + STILL_POSITION_M, abs=0.011)
    assert info["suggested_start_s"] == pytest.approx(3.0, abs=0.02)
    assert "pass --start 3.0" in still_hint(info)
    # a wait shorter than the threshold is no hint; a robot that starts elsewhere is not "at the start"
    x2 = np.clip(t - (1.0 + 0.5 * STILL_HINT_S), 0.0, None)
    info2 = still_at_start(t, np.column_stack([x2, pose[:, 1:]]), plan_t, plan_pose, ["x", "y", "yaw"])
    assert info2["suggested_start_s"] == pytest.approx(0.5 * STILL_HINT_S, abs=0.02) and still_hint(info2) is None
    assert still_at_start(t, np.column_stack([x + 0.2, pose[:, 1:]]), plan_t, plan_pose, ["x", "y"]) is None
    # the yaw counts when the mission has it: turned 0.2 rad, the robot is not at the start pose
    turned = pose.copy()
    turned[:, 3], turned[:, 6] = math.cos(0.1), math.sin(0.1)
    assert still_at_start(t, turned, plan_t, plan_pose, ["x", "y", "yaw"]) is None
    assert still_at_start(t, turned, plan_t, plan_pose, ["x", "y"]) is not None
    # never leaving while the plan does: a hint without a start to suggest
    info3 = still_at_start(t, np.column_stack([np.zeros(t.size), pose[:, 1:]]), plan_t, plan_pose, ["x"])
    assert not info3["left"] and "whole recording" in still_hint(info3)


# --- outputs: judge/fly never replace another command's directory -------------------------------------------------


def test_judge_and_fly_refuse_another_commands_output_directory(sim, tmp_path: Path, capsys) -> None:
    csv = write_csv(sim["rec"], tmp_path / "run.csv")
    other = tmp_path / "validate_run"
    other.mkdir()
    (other / ".spaceval").write_text(json.dumps({"command": "validate", "complete": True}))
    (other / "summary.json").write_text("{}")
    holder = tmp_path / "pool"
    holder.mkdir()
    inside = write_csv(sim["rec"], holder / "run.csv")
    (holder / ".spaceval").write_text(json.dumps({"command": "judge", "complete": True}))
    cases = [(other, csv, "holds the output of `spaceval validate`"), (holder, inside, "which this command reads"),
             (sim["plan"], csv, "which this command reads"),
             (sim["plan"] / "judged", csv, "lies inside"),  # a judgement inside the plan directory it reads
             (sim["plan"] / "plan" / "judged", csv, "lies inside")]
    for out, log, msg in cases:
        code = main(["judge", str(log), "--plan", str(sim["plan"]), "-o", str(out), "--start", "2", "--no-figures"])
        err = capsys.readouterr().err
        assert code == 2 and err.startswith(f"spaceval: error: {out}: ") and msg in err, err
        assert len(err.strip().splitlines()) == 1
    assert (other / "summary.json").read_text() == "{}" and inside.exists()
    assert (sim["plan"] / "plan" / "mapping.json").exists() and not (sim["plan"] / "judged").exists()
    code = main(["fly", str(MISSION), "--plan", str(sim["plan"]), "--robot", "px4:rov", "-o", str(other)])
    err = capsys.readouterr().err
    assert code == 2 and "holds the output of `spaceval validate`" in err and "refusing to replace" in err, err
    code = main(["fly", str(MISSION), "--plan", str(sim["plan"]), "--robot", "px4:rov", "-o", str(sim["plan"])])
    assert code == 2 and "which this command reads" in capsys.readouterr().err


@pytest.mark.parametrize("argv, fragment", [
    (["--start", "nan"], "argument --start: must be a finite number"),
    (["--start", "-1"], "argument --start: must be ≥ 0"),
    (["--clock-offset", "wrench=nan"], "must be a finite number of seconds"),
    (["--clock-offset", "wrench=1e9"], "within ±3600"),
])
def test_judge_numbers_are_checked_where_they_enter(sim, tmp_path: Path, capsys, argv, fragment) -> None:
    csv = write_csv(sim["rec"], tmp_path / "run.csv")
    code = main(["judge", str(csv), "--plan", str(sim["plan"]), "-o", str(tmp_path / "o"), *argv])
    err = capsys.readouterr().err
    assert code == 2 and fragment in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    assert not (tmp_path / "o").exists()


def test_a_measurement_gap_over_several_commands_replays_each_with_the_space_wrench(sim) -> None:
    """Where the EKF's measurements stop over several commands, the filter predicts through each command's own
    stretch, the space-model filter with the recorded spacecraft wrench of that stretch (the branch that reads
    the space wrench topic there)."""
    rec = sim["rec"]
    assert "space_wrench" in rec.series
    m = rec["measurement"]
    t = (m.t_ns - rec.start_ns) / 1e9
    keep = ~((t > 2.0) & (t < 2.3))  # 0.3 s: three control periods of commands, a dropout (threshold 0.1 s)
    j = _judge(_with(rec, "measurement", m.take(keep)), sim)["underwater"]
    d = [x for x in j["coverage"]["dropouts"] if x["role"] == "measurement"]
    assert d and d[0]["length_s"] == pytest.approx(0.31, abs=0.011)
    assert j["verdict"] != "PASS" and np.isfinite(j["disturbance"]["peak_ratio"]["Fx"])
