"""A red-team suite for ``spaceval judge``: damaged recordings, built by an independent writer, never PASS.

The recordings are written here without spaceval's writers: bags directly with ``rosbags`` (its writer and type
store, messages built field by field), CSV logs as text by hand. Each case asserts its class (docs/judge.md,
"Plausibility and coverage"): a one-line error naming the topic and the stamp (exit code 2), INCONCLUSIVE with its
``reason_code``, or FAIL — never PASS. The samples are those of two simulated runs of the short test mission: one
that passes (S = 0.5) and one whose disturbance leaves α*·D_uw (S = 3, FAIL; at S = 1.5 this short
mission still passes).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.rosbag2 import Writer
from rosbags.typesys import Stores, get_typestore

from spaceval.cli import main
from spaceval.errors import SpacevalError
from spaceval.recordings.bag import BagTopics, read_bag
from spaceval.recordings.csvlog import read_csv
from spaceval.recordings.series import ConditionOptions
from spaceval.recordings.simulated import recording_from_runlog
from spaceval.validation.pipeline import ValidateOptions
from spaceval.validation.recorded import JudgeOptions, judge_recording, load_plan_dir

from .conftest import ROOT, validate_with_preroll

MISSION = ROOT / "tests" / "data" / "judge_small.yaml"
PREROLL = 2.0
TS = get_typestore(Stores.ROS2_HUMBLE)
T = TS.types
POSE, ODOM, WRENCH, START = "/mocap/pose", "/odom", "/cmd/wrench", "/mission/start"
TOPICS = BagTopics(pose=POSE, measurement=ODOM, wrench=WRENCH, start=START)
ARGS = ["--start-topic", START, "--measurement-topic", ODOM, "--no-figures"]


def _run(tmp_path_factory, scale: float, space_run: bool = False) -> dict:
    out = tmp_path_factory.mktemp(f"sim{scale}")
    opts = ValidateOptions(nonlinear_certificate=False, figures=False, logs=False, space_run=space_run,
                           compiled=False, preroll_s=PREROLL, disturbance_scale=scale)
    summary, full = validate_with_preroll(MISSION, out, opts)
    recs = {side: recording_from_runlog([lg for lg in full if lg.meta["platform"] == summary[side]["platform"]][-1],
                                        mission_start_s=PREROLL)
            for side in ("underwater", "space") if summary[side] is not None}
    return {"summary": summary, "rec": recs["underwater"], "rec_space": recs.get("space"), "plan": out,
            "pd": load_plan_dir(out)}


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    return _run(tmp_path_factory, 0.5, space_run=True)


@pytest.fixture(scope="module")
def bad(tmp_path_factory):
    return _run(tmp_path_factory, 3.0)


# --- an independent bag writer ---------------------------------------------------------------------------------


def _header(sec: int, nsec: int, frame: str):
    return T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec), frame_id=frame)


def _vec(v):
    return T["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _pose(v):
    return T["geometry_msgs/msg/Pose"](position=T["geometry_msgs/msg/Point"](x=float(v[0]), y=float(v[1]),
                                                                               z=float(v[2])),
                                       orientation=T["geometry_msgs/msg/Quaternion"](w=float(v[3]), x=float(v[4]),
                                                                                     y=float(v[5]), z=float(v[6])))


def _split(ns: int) -> tuple[int, int]:
    return int(ns // 1_000_000_000), int(ns % 1_000_000_000)


def messages(rec, pose=None, meas=None, wrench=None) -> list[tuple[str, str, int, object]]:
    """(topic, type, receive ns, message) of the recording ``rec``; ``pose``/``meas``/``wrench``: (t_ns, values[,
    twist]) replacing that role's samples; stamps may be given as (sec, nanosec) pairs in ``t_ns``."""
    out = []
    p = pose or (rec["pose"].t_ns, rec["pose"].values)
    for ns, v in zip(*p, strict=True):
        sec, nsec = ns if isinstance(ns, tuple) else _split(int(ns))
        recv = sec * 1_000_000_000 + nsec if sec >= 0 else 1
        out.append((POSE, "geometry_msgs/msg/PoseStamped", recv,
                    T["geometry_msgs/msg/PoseStamped"](header=_header(sec, nsec, "map"), pose=_pose(v))))
    m = meas or (rec["measurement"].t_ns, rec["measurement"].values, rec["measurement"].twist)
    for ns, v, tw in zip(*m, strict=True):
        sec, nsec = _split(int(ns))
        odo = T["nav_msgs/msg/Odometry"](
            header=_header(sec, nsec, "map"), child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=_pose(v), covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=_vec(tw[0:3]), angular=_vec(tw[3:6])),
                covariance=np.zeros(36)))
        out.append((ODOM, "nav_msgs/msg/Odometry", int(ns), odo))
    w = wrench or (rec["wrench"].t_ns, rec["wrench"].values)
    for ns, u in zip(*w, strict=True):
        sec, nsec = _split(int(ns))
        out.append((WRENCH, "geometry_msgs/msg/WrenchStamped", int(ns), T["geometry_msgs/msg/WrenchStamped"](
            header=_header(sec, nsec, "base_link"),
            wrench=T["geometry_msgs/msg/Wrench"](force=_vec(u[0:3]), torque=_vec(u[3:6])))))
    out.append((START, "std_msgs/msg/Header", int(rec.start_ns), _header(*_split(int(rec.start_ns)), "map")))
    return out


def write(path: Path, msgs, extra_conns=()) -> Path:
    """A bag (mcap) of ``msgs`` written with rosbags alone; ``extra_conns``: (topic, type) added connections."""
    with Writer(path, version=9) as w:
        conns = {}
        for topic, typ in extra_conns:
            conns[(topic, typ)] = w.add_connection(topic, typ, typestore=TS)
        for topic, typ, ns, msg in sorted(msgs, key=lambda m: m[2]):
            c = conns.get((topic, typ))
            if c is None:
                c = conns[(topic, typ)] = w.add_connection(topic, typ, typestore=TS)
            w.write(c, int(ns), TS.serialize_cdr(msg, typ))
    return path


def judged(run: dict, path: Path, body: str = "flu", platform: str | None = None) -> dict:
    rec = read_bag(path, BagTopics(pose=POSE, measurement=ODOM, wrench=WRENCH, start=START, body=body))
    return judge_recording(rec, run["pd"], JudgeOptions(figures=False, condition=ConditionOptions(),
                                                        platform=platform)).summary


def refused(run: dict, path: Path, capsys, *fragments: str) -> str:
    """The CLI refuses ``path`` on one line (exit code 2) naming each of ``fragments``."""
    args = ["--start", "1.0", "--no-figures"] if path.suffix == ".csv" else ARGS
    code = main(["judge", str(path), "--plan", str(run["plan"]), "-o", str(path.parent / "out"), *args])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err, err
    line = err.strip().splitlines()[0]
    assert line.startswith("spaceval: error:"), err
    for f in fragments:
        assert f in line, (f, line)
    return line


def _mission_t(run: dict, t_ns: np.ndarray) -> np.ndarray:
    return (np.asarray(t_ns, np.int64) - run["rec"].start_ns) / 1e9


# --- the baselines --------------------------------------------------------------------------------------------


def test_the_independent_writer_reproduces_both_verdicts(good, bad, tmp_path: Path) -> None:
    assert good["summary"]["underwater"]["verdict"] == "PASS"
    assert bad["summary"]["underwater"]["verdict"] == "FAIL"
    for run, name in ((good, "good"), (bad, "bad")):
        s = judged(run, write(tmp_path / name, messages(run["rec"])))
        assert s["underwater"]["verdict"] == run["summary"]["underwater"]["verdict"]
        assert abs(s["underwater"]["robustness"] - run["summary"]["underwater"]["robustness"]) < 1e-9
        assert not s["underwater"]["coverage"]["dropouts"] and not s["underwater"]["coverage"]["unexplained_wrench"]


# --- 1. non-finite and impossible samples, invalid stamps ---------------------------------------------------------


def test_huge_positions_are_refused_with_topic_and_stamp(good, tmp_path: Path, capsys) -> None:
    p = good["rec"]["pose"]
    v = p.values.copy()
    k = np.flatnonzero(_mission_t(good, p.t_ns) > 3.0)[:10]
    v[k, 0] = 1e308
    path = write(tmp_path / "huge", messages(good["rec"], pose=(p.t_ns, v)))
    stamp = f"{p.t_ns[k[0]] // 1_000_000_000}.{p.t_ns[k[0]] % 1_000_000_000:09d}"
    refused(good, path, capsys, POSE, stamp, "x = 1e+308")


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_a_non_finite_pose_sample_is_refused(good, tmp_path: Path, capsys, value: float) -> None:
    p = good["rec"]["pose"]
    v = p.values.copy()
    k = int(np.flatnonzero(_mission_t(good, p.t_ns) > 4.0)[0])
    v[k, 1] = value
    path = write(tmp_path / "nan", messages(good["rec"], pose=(p.t_ns, v)))
    refused(good, path, capsys, POSE, "not finite", f"{p.t_ns[k] // 1_000_000_000}.")


def test_a_jump_the_platform_cannot_make_is_refused(good, tmp_path: Path, capsys) -> None:
    p = good["rec"]["pose"]
    v = p.values.copy()
    k = int(np.flatnonzero(_mission_t(good, p.t_ns) > 5.0)[0])
    v[k, 0] += 0.5  # 0.5 m in one 10 ms sample: 50 m/s
    path = write(tmp_path / "jump", messages(good["rec"], pose=(p.t_ns, v)))
    refused(good, path, capsys, POSE, "moves 0.5", "the platform cannot")


def test_a_wild_command_is_refused(good, tmp_path: Path, capsys) -> None:
    w = good["rec"]["wrench"]
    u = w.values.copy()
    u[40, 0] = 1e6
    path = write(tmp_path / "wild", messages(good["rec"], wrench=(w.t_ns, u)))
    refused(good, path, capsys, WRENCH, "Fx = 1e+06", "not a plausible command")


@pytest.mark.parametrize("stamp, fragment", [((1_765_000_003, 1_000_000_000), "nanosec = 1000000000"),
                                             ((-5, 0), "sec = -5 is negative")])
def test_invalid_stamps_are_refused(good, tmp_path: Path, capsys, stamp, fragment) -> None:
    p = good["rec"]["pose"]
    t = [_split(int(x)) for x in p.t_ns]
    t[300] = stamp
    path = write(tmp_path / "stamp", messages(good["rec"], pose=(t, p.values)))
    refused(good, path, capsys, POSE, fragment)


# --- 2. coverage ------------------------------------------------------------------------------------------------


def test_a_pose_topic_without_a_sample_in_the_mission_is_refused(good, tmp_path: Path, capsys) -> None:
    p = good["rec"]["pose"]
    t = _mission_t(good, p.t_ns)
    keep = (t <= -0.02) | (t > good["pd"].t_f)
    path = write(tmp_path / "nopose", messages(good["rec"], pose=(p.t_ns[keep], p.values[keep])))
    refused(good, path, capsys, POSE, "no pose sample inside the mission window")


def _without(run: dict, role: str, a: float, b: float):
    s = run["rec"][role]
    t = _mission_t(run, s.t_ns)
    keep = ~((t > a) & (t < b))
    return (s.t_ns[keep], s.values[keep]) + ((s.twist[keep],) if s.twist is not None else ())


def test_a_measurement_dropout_makes_a_pass_inconclusive(good, tmp_path: Path) -> None:
    path = write(tmp_path / "meas", messages(good["rec"], meas=_without(good, "measurement", 3.0, 4.0)))
    u = judged(good, path)["underwater"]
    assert u["verdict"] == "INCONCLUSIVE" and u["reason_code"] == "inconclusive_measurements", u["reason"]
    d = u["coverage"]["dropouts"]
    assert [x["role"] for x in d] == ["measurement"] and d[0]["length_s"] == pytest.approx(1.0, abs=0.03)
    # a dropout under the threshold (10 periods, at most 0.25 s) keeps the PASS
    path = write(tmp_path / "meas_short", messages(good["rec"], meas=_without(good, "measurement", 3.0, 3.15)))
    assert judged(good, path)["underwater"]["verdict"] == "PASS"


def test_a_wrench_dropout_makes_a_pass_inconclusive(good, tmp_path: Path) -> None:
    path = write(tmp_path / "wr", messages(good["rec"], wrench=_without(good, "wrench", 2.0, 3.5)))
    u = judged(good, path)["underwater"]
    assert u["verdict"] == "INCONCLUSIVE" and u["reason_code"] == "inconclusive_wrench", u["reason"]


def test_a_failing_run_with_its_measurements_dropped_where_it_fails_does_not_pass(bad, tmp_path: Path) -> None:
    u0 = bad["summary"]["underwater"]
    assert u0["reason_code"] == "premise_broken" and u0["first_exceedance_s"] is not None
    t_f = bad["pd"].t_f
    for a, b in ((0.05, t_f - 0.05), (1.0, 5.0)):
        path = write(tmp_path / f"hide{a}", messages(bad["rec"], meas=_without(bad, "measurement", a, b)))
        u = judged(bad, path)["underwater"]
        assert u["verdict"] != "PASS", u
        assert u["verdict"] == "FAIL" or u["reason_code"] == "inconclusive_measurements", u


def test_a_wrench_dropout_does_not_excuse_an_exceedance_seen_with_commands_flowing(bad, tmp_path: Path) -> None:
    """d̂ that leaves α*·D after a wrench dropout is excused (INCONCLUSIVE) only if it is outside nowhere else: a
    short dropout early on, or one where the wrench topic starts late, leaves the FAIL of a run whose d̂ is out for
    most of the mission a FAIL."""
    u0 = bad["summary"]["underwater"]
    assert u0["reason_code"] == "premise_broken" and u0["first_exceedance_s"] is not None
    t_ex = float(u0["first_exceedance_s"])
    late_start = _without(bad, "wrench", 0.0, 1.0)  # the commands start at t = 1 s: a dropout from the start
    for name, wrench in (("short", _without(bad, "wrench", max(t_ex - 0.3, 0.05), t_ex + 0.6)),
                         ("late_start", late_start)):
        u = judged(bad, write(tmp_path / name, messages(bad["rec"], wrench=wrench)))["underwater"]
        assert any(d["role"] == "wrench" for d in u["coverage"]["dropouts"]), (name, u["coverage"]["dropouts"])
        assert u["verdict"] == "FAIL" and u["reason_code"] == "premise_broken", (name, u["reason"])


@pytest.mark.parametrize("case", ["zeros", "single"])
def test_a_failing_run_with_an_empty_wrench_topic_does_not_pass(bad, good, tmp_path: Path, case: str) -> None:
    for run in (bad, good):
        w = run["rec"]["wrench"]
        if case == "zeros":
            wr = (w.t_ns, np.zeros_like(w.values))
        else:
            k = int(np.searchsorted(w.t_ns, run["rec"].start_ns))
            wr = (w.t_ns[k:k + 1], w.values[k:k + 1])
        u = judged(run, write(tmp_path / f"{case}{id(run)}", messages(run["rec"], wrench=wr)))["underwater"]
        assert u["verdict"] in ("INCONCLUSIVE", "FAIL"), u
        if u["robustness"] >= 0:
            assert u["verdict"] == "INCONCLUSIVE" and u["reason_code"] == "inconclusive_wrench", u


# --- 2b. a wrench that cannot explain the motion, an EKF whose innovations do not fit ---------------------------


def test_the_body_frame_frd_on_an_flu_recording_is_found(good, tmp_path: Path, capsys) -> None:
    """``--body-frame frd`` on an FLU bag flips the wrench's y and z (docs/judge.md, "A wrench that explains the
    motion"). ATMOS's space run moves beyond what α*·D could do alone on Fx and Fy: the flipped commands push
    against the motion there (INCONCLUSIVE). The BlueROV2's motion on this short mission stays within what
    α*·D_uw could do alone, so the motion cannot tell; the flipped vertical command (against buoyancy) drives d̂
    out of α*·D_uw instead (FAIL)."""
    sp = write(tmp_path / "sp_flu", messages(good["rec_space"]))
    s = judged(good, sp, body="frd", platform="atmos")["space"]
    assert s["verdict"] == "INCONCLUSIVE" and s["reason_code"] == "inconclusive_wrench", s["reason"]
    f = {x["axis"]: x for x in s["coverage"]["unexplained_wrench"]}
    assert f["Fy"]["finding"] == "opposes" and f["Fy"]["correlation"] < -0.9, f
    assert "Fx" not in f and "--body-frame" in s["reason"]
    # the right frame: the exercised axes follow the motion
    axes = judged(good, sp, platform="atmos")["space"]["coverage"]["motion_fit"]["axes"]
    assert axes["Fx"]["exercised"] and axes["Fy"]["exercised"]
    assert all(a["correlation"] > 0.9 for a in axes.values() if a["exercised"]), axes
    uw = write(tmp_path / "flu", messages(good["rec"]))
    assert judged(good, uw, body="frd")["underwater"]["verdict"] in ("FAIL", "INCONCLUSIVE")
    # from the command line: the verdict is printed (exit code 0 whatever the verdict, docs/judge.md)
    code = main(["judge", str(sp), "--plan", str(good["plan"]), "-o", str(tmp_path / "out"), *ARGS,
                 "--body-frame", "frd", "--platform", "atmos", "--quiet"])
    assert code == 0 and "INCONCLUSIVE" in capsys.readouterr().out


def test_a_frozen_wrench_is_found(good, tmp_path: Path) -> None:
    w = good["rec"]["wrench"]
    frozen = (w.t_ns, np.tile(w.values.mean(axis=0), (len(w.t_ns), 1)))
    u = judged(good, write(tmp_path / "frozen", messages(good["rec"], wrench=frozen)))["underwater"]
    assert u["verdict"] == "INCONCLUSIVE" and u["reason_code"] == "inconclusive_wrench", u["reason"]
    f = {x["axis"]: x["finding"] for x in u["coverage"]["unexplained_wrench"]}
    assert f and set(f.values()) == {"constant"}, f


@pytest.mark.parametrize("case", ["zeros", "frozen", "flipped"])
def test_atmos_without_hydrodynamics_checks_its_wrench_too(good, tmp_path: Path, case: str) -> None:
    """ATMOS (no damping to explain the motion) is checked by its inertia: the space run of the same mission."""
    rec = good["rec_space"]
    w, m = rec["wrench"], rec["measurement"]
    s0 = judged(good, write(tmp_path / "sp_ok", messages(rec)), platform="atmos")["space"]
    # the valid recording passes, as its simulation does, and its wrench explains the motion (with P₀ = 5 on the
    # disturbance states ATMOS's τ̂ was still at 1.01 × α*·D̄ 2 s after the start, and both FAILed)
    assert s0["verdict"] == good["summary"]["space"]["verdict"] == "PASS", s0["reason"]
    assert not s0["coverage"]["unexplained_wrench"], s0["coverage"]
    vals = {"zeros": np.zeros_like(w.values), "frozen": np.tile(w.values.mean(axis=0), (len(w.t_ns), 1)),
            "flipped": w.values * np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])}[case]
    u = judged(good, write(tmp_path / f"sp_{case}", messages(rec, meas=(m.t_ns, m.values, m.twist),
                                                             wrench=(w.t_ns, vals))), platform="atmos")["space"]
    assert u["verdict"] == "INCONCLUSIVE" and u["reason_code"] == "inconclusive_wrench", u["reason"]


def test_measurements_noisier_than_the_filter_assumes_make_a_pass_inconclusive(good, tmp_path: Path) -> None:
    """The EKF's NIS far above its χ² band: the measurement topic carries 8 mm / 0.08 m/s of noise the filter
    does not assume (the pose topic, from which the motion is checked, is clean)."""
    m = good["rec"]["measurement"]
    rng = np.random.default_rng(3)
    noisy_p = m.values.copy()
    noisy_p[:, 0:3] += rng.normal(0.0, 0.008, (len(m.t_ns), 3))
    noisy_tw = m.twist + np.c_[rng.normal(0.0, 0.08, (len(m.t_ns), 3)), np.zeros((len(m.t_ns), 3))]
    u = judged(good, write(tmp_path / "noisy", messages(good["rec"], meas=(m.t_ns, noisy_p, noisy_tw))))["underwater"]
    # never a PASS: the noise either drives d̂ out of α*·D (FAIL) or leaves it inside with a NIS out of its band
    assert u["verdict"] in ("INCONCLUSIVE", "FAIL"), u["reason"]
    assert u["verdict"] == "FAIL" or u["reason_code"] == "inconclusive_estimator", u["reason"]
    nis = u["coverage"]["nis"]
    assert not nis["consistent"] and nis["mean"] > nis["bound"] and nis["dof"] == 6
    # told the recording's real noise (--pose-noise), the filter's innovations fit again: the PASS comes back
    rec = read_bag(tmp_path / "noisy", BagTopics(pose=POSE, measurement=ODOM, wrench=WRENCH, start=START))
    told = judge_recording(rec, good["pd"], JudgeOptions(figures=False, pose_noise=(0.008, 0.0035))).summary
    assert told["underwater"]["coverage"]["nis"]["consistent"], told["underwater"]["coverage"]["nis"]
    assert told["underwater"]["coverage"]["nis"]["mean"] < nis["mean"] / 5
    assert told["judged"]["pose_noise"] == {"position_std_m": 0.008, "attitude_std_rad": 0.0035, "given": True}
    # the clean recording is inside its band
    clean = judged(good, write(tmp_path / "clean", messages(good["rec"])))["underwater"]["coverage"]["nis"]
    assert clean["consistent"] and clean["mean"] < clean["bound"], clean


# --- 2c. a damaged MCAP file -------------------------------------------------------------------------------------


def _mcap(path: Path, msgs) -> Path:
    from rosbags.rosbag2 import StoragePlugin

    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as w:
        conns = {}
        for topic, typ, ns, msg in sorted(msgs, key=lambda m: m[2]):
            c = conns.get((topic, typ)) or conns.setdefault((topic, typ), w.add_connection(topic, typ, typestore=TS))
            w.write(c, int(ns), TS.serialize_cdr(msg, typ))
    return next(path.glob("*.mcap"))


@pytest.mark.parametrize("damage", ["flipped_chunk", "zeroed_chunk", "corrupt_summary", "truncated"])
def test_a_damaged_mcap_is_one_line_or_not_a_pass(good, tmp_path: Path, capsys, damage: str) -> None:
    """Bytes flipped or zeroed inside a chunk, a corrupt length field near the end, a truncated file: a one-line
    error (exit code 2) or a verdict that is not PASS — never a traceback (a flipped chunk raised OverflowError,
    a corrupt length MemoryError, reported as 'out of memory')."""
    f = _mcap(tmp_path / "b", messages(good["rec"]))
    data = f.read_bytes()
    n = len(data)
    f.write_bytes({"flipped_chunk": data[:n // 3] + bytes(b ^ 0xFF for b in data[n // 3:n // 3 + 64]) + data[n // 3 + 64:],
                   "zeroed_chunk": data[:n // 2] + bytes(200) + data[n // 2 + 200:],
                   "corrupt_summary": data[:n - 300] + bytes(b ^ 0x5A for b in data[n - 300:n - 200]) + data[n - 200:],
                   "truncated": data[:int(0.6 * n)]}[damage])
    code = main(["judge", str(f), "--plan", str(good["plan"]), "-o", str(tmp_path / "out"), *ARGS, "--quiet"])
    cap = capsys.readouterr()
    assert "Traceback" not in cap.err and "out of memory" not in cap.err, cap.err
    if code == 2:
        assert cap.err.strip().splitlines()[0].startswith("spaceval: error:") and str(f.parent) in cap.err, cap.err
    else:
        assert code == 0 and "PASS" not in cap.out.split("VERDICT", 1)[-1].splitlines()[0], cap.out


# --- 3. one topic, one type -----------------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["0.002", "a,b", "0,0.2", "-1,1", "nan,1", "2,1"])
def test_a_bad_pose_noise_is_one_line(good, tmp_path: Path, capsys, text: str) -> None:
    path = write(tmp_path / "b", messages(good["rec"]))
    code = main(["judge", str(path), "--plan", str(good["plan"]), "-o", str(tmp_path / "out"), *ARGS,
                 f"--pose-noise={text}"])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) <= 2, err
    assert "--pose-noise" in err and "METRES,DEGREES" in err and not (tmp_path / "out").exists(), err


def test_two_types_on_the_pose_topic_are_refused(good, tmp_path: Path, capsys) -> None:
    path = write(tmp_path / "twotypes", messages(good["rec"]),
                 extra_conns=[(POSE, "geometry_msgs/msg/TransformStamped")])
    refused(good, path, capsys, POSE, "different types", "PoseStamped", "TransformStamped")


# --- 4. CSV numbers, units and bytes -------------------------------------------------------------------------------


def _csv_text(run: dict, unit: str = "t", scale: float = 1.0, edit=None) -> str:
    """The run as a CSV log written by hand: pose rows, measurement rows, wrench cells (multi-rate)."""
    rec = run["rec"]
    rows: dict[int, dict[str, list[str]]] = {}
    for role in ("pose", "measurement", "wrench"):
        s = rec[role]
        for i, ns in enumerate(s.t_ns.tolist()):
            cells = [repr(float(x)) for x in s.values[i]]
            if role == "measurement":
                cells += [repr(float(x)) for x in s.twist[i]]
            rows.setdefault(ns, {})[role] = cells
    head = [unit, "x", "y", "z", "qw", "qx", "qy", "qz", "meas_x", "meas_y", "meas_z", "meas_qw", "meas_qx",
            "meas_qy", "meas_qz", "vx", "vy", "vz", "wx", "wy", "wz", "Fx", "Fy", "Fz", "tx", "ty", "tz"]
    lines = [",".join(head)]
    t0 = min(rows)
    for ns in sorted(rows):
        r = rows[ns]
        t = (ns - t0) / 1e9 * scale
        line = [f"{t:.9f}", *r.get("pose", [""] * 7), *r.get("measurement", [""] * 13), *r.get("wrench", [""] * 6)]
        lines.append(",".join(edit(len(lines), line) if edit else line))
    return "\n".join(lines) + "\n"


def _csv_start(run: dict) -> float:
    return (run["rec"].start_ns - min(int(run["rec"][r].t_ns[0]) for r in ("pose", "measurement", "wrench"))) / 1e9


def test_a_hand_written_csv_log_is_judged_as_the_bag(good, tmp_path: Path, capsys) -> None:
    path = tmp_path / "run.csv"
    path.write_text(_csv_text(good))
    rec = read_csv(path)
    s = judge_recording(rec, good["pd"], JudgeOptions(figures=False, condition=ConditionOptions(
        start_s=_csv_start(good) - (rec["pose"].t_ns[0] - min(rec[r].t_ns[0] for r in rec.series)) / 1e9))).summary
    assert s["underwater"]["verdict"] == "PASS"
    # the same log in milliseconds, declared by the column name: the same verdict
    ms = tmp_path / "run_ms.csv"
    ms.write_text(_csv_text(good, "t_ms", 1e3))
    rec2 = read_csv(ms)
    assert np.array_equal(rec2["pose"].t_ns - rec2["pose"].t_ns[0], rec["pose"].t_ns - rec["pose"].t_ns[0])


@pytest.mark.parametrize("scale, unit", [(1e3, "ms"), (1e6, "µs"), (1e9, "ns")])
def test_csv_times_in_other_units_are_refused_unless_declared(good, tmp_path: Path, capsys, scale, unit) -> None:
    path = tmp_path / "units.csv"
    path.write_text(_csv_text(good, "t", scale))
    line = refused(good, path, capsys, str(path), "t_ms, t_us or t_ns", f"as {unit} 100 Hz")
    assert len(line) < 400


def _set_cell(row: int, col: int, value: str):
    """A ``_csv_text`` edit writing ``value`` into column ``col`` of line ``row`` (if that cell holds a number:
    the time column always does)."""
    def edit(n: int, line: list[str]) -> list[str]:
        if n == row and line[col]:
            line[col] = value
        return line
    return edit


def test_underscored_numbers_are_not_read_as_numbers(good, tmp_path: Path, capsys) -> None:
    path = tmp_path / "underscore.csv"
    path.write_text(_csv_text(good, edit=_set_cell(50, 1, "1_5")))
    with pytest.raises(SpacevalError, match=r"column 'x': '1_5' is not a number"):
        read_csv(path)
    refused(good, path, capsys, f"{path}:51", "'1_5' is not a number")

    path.write_text(_csv_text(good, edit=_set_cell(60, 0, "0_5")))
    with pytest.raises(SpacevalError, match=r"column 't': '0_5' is not a number"):
        read_csv(path)


def test_a_latin1_byte_is_one_line_naming_the_line(good, tmp_path: Path, capsys) -> None:
    text = _csv_text(good).split("\n")
    text[20] = text[20] + ",\xe9"
    path = tmp_path / "latin1.csv"
    path.write_bytes("\n".join(text).encode("latin-1"))
    refused(good, path, capsys, f"{path}:21", "not UTF-8")


def test_nan_in_a_csv_log_is_refused_with_its_line(good, tmp_path: Path, capsys) -> None:
    path = tmp_path / "nan.csv"
    path.write_text(_csv_text(good, edit=_set_cell(70, 2, "nan")))
    refused(good, path, capsys, f"{path}:71", "'nan' is not a finite number")
