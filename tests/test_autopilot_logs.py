"""``spaceval judge`` on the autopilot's own logs: PX4 ULog (``.ulg``), ArduPilot DataFlash (``.bin``) and MAVLink
tlogs (``.tlog``).

The oracle is a simulated ``validate`` run of the short test mission, written in each format by writers that do
not share spaceval's readers or its frame code: the ULog by :mod:`tests.ulog_writer` (PX4's documented file
format), the tlog with pymavlink's packers (8-byte big-endian µs prefix + packet), the DataFlash log by
:mod:`tests.mavlog_writer` (the documented FMT format). Frames are converted here with rotation matrices from
their definitions (NED = (N, E, D), FRD = (x, −y, −z) of FLU). Judged, each log reproduces the verdict, δ and ρ
of ``validate`` to the precision the format stores (float32, centidegrees, 1 µs PWM steps: the tolerances say
how close); damaged and truncated files, missing topics and options that do not apply are refused on one line
(exit code 2); red-team logs (NaN poses, overrides that stop) never PASS.
"""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from spaceval.cli import main
from spaceval.errors import SpacevalError
from spaceval.recordings.autopilot import LogTopics
from spaceval.recordings.simulated import EPOCH_NS, recording_from_runlog
from spaceval.recordings.ulog import read_ulog
from spaceval.validation.pipeline import ValidateOptions
from spaceval.validation.recorded import load_plan_dir

from .conftest import ROOT, validate_with_preroll
from .ulog_writer import PX4_FORMATS, ULogWriter

MISSION = ROOT / "tests" / "data" / "judge_small.yaml"
PREROLL = 2.0
BOOT_US = 7_000_000  # the autopilot booted 7 s before the recording starts
R_EN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])  # ENU <-> NED (x <-> y, z negated)
R_BF = np.diag([1.0, -1.0, -1.0])  # FLU <-> FRD


def _run(tmp_path_factory, scale: float) -> dict:
    out = tmp_path_factory.mktemp(f"sim{scale}")
    opts = ValidateOptions(nonlinear_certificate=False, figures=False, logs=False, space_run=False,
                           compiled=False, preroll_s=PREROLL, disturbance_scale=scale)
    summary, full = validate_with_preroll(MISSION, out, opts)
    log = [lg for lg in full if lg.meta["platform"] == summary["underwater"]["platform"]][-1]
    rec = recording_from_runlog(log, mission_start_s=PREROLL)
    pd = load_plan_dir(out)
    return {"summary": summary, "rec": rec, "plan": out, "pd": pd, "platform": pd.mission.underwater}


@pytest.fixture(scope="module")
def sim(tmp_path_factory):
    return _run(tmp_path_factory, 0.5)


# --- frames from their definitions (independent of spaceval.models.frames) --------------------------------------


def to_ned(pose: np.ndarray, twist: np.ndarray | None = None):
    """ENU/FLU poses (n, 7 ``[p, qw qx qy qz]``) and body twists as PX4 odometry: NED position, q FRD → NED
    ``[w, x, y, z]``, NED world velocity, FRD body rates."""
    p = pose[:, 0:3] @ R_EN.T
    R = Rotation.from_quat(pose[:, 3:7], scalar_first=True).as_matrix()
    R_ned = R_EN @ R @ R_BF  # FRD -> NED
    q = Rotation.from_matrix(R_ned).as_quat(scalar_first=True)
    q[q[:, 0] < 0] *= -1
    if twist is None:
        return p, q, None, None
    v_ned = np.einsum("ij,njk,nk->ni", R_EN, R, twist[:, 0:3])
    w_frd = twist[:, 3:6] @ R_BF.T
    return p, q, v_ned, w_frd


def to_frd(u: np.ndarray) -> np.ndarray:
    """FLU wrenches (n, 6) as FRD: y and z of force and torque negated."""
    return u * np.array([1.0, -1.0, -1.0, 1.0, -1.0, -1.0])


def boot_us(t_ns: np.ndarray) -> np.ndarray:
    """A recording's stamps as the autopilot's µs since boot."""
    return (np.asarray(t_ns, np.int64) - EPOCH_NS) // 1000 + BOOT_US


# --- the ULog of a run -------------------------------------------------------------------------------------------


class TimeOrdered:
    """Collects data messages and writes them to a :class:`ULogWriter` by timestamp, as PX4's logger interleaves
    its topics (so a cut file loses the end of every topic, not whole topics)."""

    def __init__(self, w: ULogWriter) -> None:
        self.w, self.rows = w, []

    def subscribe(self, name: str, multi_id: int = 0) -> None:
        self.w.subscribe(name, multi_id)

    def data(self, name: str, values: dict, multi_id: int = 0) -> None:
        self.rows.append((int(values["timestamp"]), len(self.rows), name, values, multi_id))

    def flush(self) -> None:
        for _, _, name, values, multi_id in sorted(self.rows, key=lambda r: r[:2]):
            self.w.data(name, values, multi_id)


def _odometry(w, topic: str, t_us, p, q, v=None, wv=None, pose_frame=1, velocity_frame=1, multi_id=0) -> None:
    nan3 = [math.nan] * 3
    for k in range(len(t_us)):
        w.data(topic, {"timestamp": int(t_us[k]) + 150, "timestamp_sample": int(t_us[k]), "position": p[k],
                       "q": q[k], "velocity": nan3 if v is None else v[k], "angular_velocity": nan3 if wv is None
                       else wv[k], "position_variance": nan3, "orientation_variance": nan3,
                       "velocity_variance": nan3, "pose_frame": pose_frame, "velocity_frame": velocity_frame,
                       "reset_counter": 0, "quality": 100}, multi_id)


def write_ulog(run: dict, path: Path, *, pose=None, meas=True, setpoints=True, motors=False, start=False,
               extra=None) -> Path:
    """The run as PX4 would log it: the mocap pose (x_true) as ``vehicle_mocap_odometry`` (pose only), the EKF's
    measurement (x_meas with its twist) as ``vehicle_odometry``, the wrench as normalised thrust and torque
    setpoints (and/or per-motor ``actuator_motors``), optionally ``offboard_control_mode`` at the mission start;
    the messages in time order. ``pose``: (t_ns, values) replacing the mocap samples; ``extra(w)`` writes more."""
    rec, plat = run["rec"], run["platform"]
    with ULogWriter(path, dict(PX4_FORMATS), start_us=BOOT_US, info={"sys_name": "PX4", "ver_hw": "SITL"}) as lw:
        w = TimeOrdered(lw)
        for name in ("vehicle_mocap_odometry", "vehicle_odometry", "vehicle_thrust_setpoint",
                     "vehicle_torque_setpoint", "actuator_motors", "offboard_control_mode"):
            w.subscribe(name)
        t_ns, values = pose or (rec["pose"].t_ns, rec["pose"].values)
        p, q, _, _ = to_ned(values)
        _odometry(w, "vehicle_mocap_odometry", boot_us(t_ns), p, q)
        if meas:
            m = rec["measurement"]
            p, q, v, wv = to_ned(m.values, m.twist)
            _odometry(w, "vehicle_odometry", boot_us(m.t_ns), p, q, v, wv)
        u = rec["wrench"]
        t_us = boot_us(u.t_ns)
        f_scale, t_scale = plat.setpoint_scales
        frd = to_frd(u.values)
        for k in range(len(u)):
            if setpoints:
                for name, v in (("vehicle_thrust_setpoint", frd[k, 0:3] / f_scale),
                                ("vehicle_torque_setpoint", frd[k, 3:6] / t_scale)):
                    w.data(name, {"timestamp": int(t_us[k]) + 80, "timestamp_sample": int(t_us[k]), "xyz": v})
            if motors:
                f = np.linalg.lstsq(plat.G, u.values[k], rcond=None)[0]
                c = np.where(f >= 0, f / plat.thrusters.max, f / np.abs(plat.thrusters.min))
                w.data("actuator_motors", {"timestamp": int(t_us[k]) + 90, "timestamp_sample": int(t_us[k]),
                                           "control": list(c) + [math.nan] * (12 - c.size),
                                           "reversible_flags": 0xFF})
        if start:
            w.data("offboard_control_mode", {"timestamp": int(boot_us([rec.start_ns])[0]), "position": False,
                                             "velocity": False, "thrust_and_torque": True})
        if extra:
            extra(w)
        w.flush()
    return path


def judge_json(run: dict, path: Path, *args: str, capsys) -> dict:
    assert main(["judge", str(path), "--plan", str(run["plan"]), "-o", str(path.parent / f"{path.stem}_out"),
                 "--no-figures", "--json", *args]) == 0
    return json.loads(capsys.readouterr().out)


def refused(run: dict, path: Path, capsys, *fragments: str, args=("--start", "2")) -> str:
    """The CLI refuses ``path`` on one line (exit code 2) naming each of ``fragments``."""
    code = main(["judge", str(path), "--plan", str(run["plan"]), "-o", str(path.parent / "refused_out"),
                 "--no-figures", *args])
    err = capsys.readouterr().err
    assert code == 2 and "Traceback" not in err, err
    lines = err.strip().splitlines()
    # one error line; an error met after the output directory was locked adds the note that nothing was written
    assert lines[0].startswith("spaceval: error:") and all(ln.endswith("nothing written") for ln in lines[1:]), err
    for f in fragments:
        assert f in lines[0], (f, lines[0])
    assert not (path.parent / "refused_out").exists()
    return lines[0]


def assert_same_run(j: dict, s: dict, tol: float, d_tol: float | dict[str, float]) -> None:
    """The judged run ``j`` has ``validate``'s verdict, δ and ρ within ``tol`` and its disturbance peak ratios
    within ``d_tol`` (one number, or one per axis)."""
    a, b = s["underwater"], j["underwater"]
    assert b["verdict"] == a["verdict"], (a["verdict"], b["verdict"], b.get("reason"))
    for k in ("delta", "robustness", "robustness_knots"):
        assert abs(b[k] - a[k]) <= tol, (k, a[k], b[k])
    for ax, v in a["disturbance"]["peak_ratio"].items():
        t = d_tol[ax] if isinstance(d_tol, dict) else d_tol
        assert abs(b["disturbance"]["peak_ratio"][ax] - v) <= t, (ax, v, b["disturbance"]["peak_ratio"][ax], t)


# --- ULog: the oracle ----------------------------------------------------------------------------------------------


def test_a_ulog_of_a_simulated_run_gives_validates_verdict_and_delta(sim, tmp_path: Path, capsys) -> None:
    """float32 positions and attitudes (2⁻²⁴ relative: ≈ 1.5e-7 m at 2.5 m) move δ and ρ by < 1e-6 (measured:
    3.5e-8 and 5e-9); the twist and the setpoints are float32 too: d̂'s peak ratios move by < 1e-6 (measured 1e-8)."""
    path = write_ulog(sim, tmp_path / "run.ulg")
    j = judge_json(sim, path, "--pose-topic", "vehicle_mocap_odometry", "--measurement-topic", "vehicle_odometry",
                   "--start", str(PREROLL), capsys=capsys)
    assert_same_run(j, sim["summary"], 1e-6, 1e-6)
    assert j["judged"]["format"] == "ulog" and j["underwater"]["gaps"]["conclusive"]
    assert j["recording"]["topics"]["wrench"]["source"].endswith("run.ulg:vehicle_thrust_setpoint")
    # the mission start from a topic: offboard_control_mode's first message, at the mission start
    path2 = write_ulog(sim, tmp_path / "start.ulg", start=True)
    j2 = judge_json(sim, path2, "--pose-topic", "vehicle_mocap_odometry", "--measurement-topic", "vehicle_odometry",
                    "--start-topic", "offboard_control_mode", capsys=capsys)
    assert_same_run(j2, sim["summary"], 1e-6, 1e-6)


def test_motor_commands_through_the_allocation_give_the_same_verdict(sim, tmp_path: Path, capsys) -> None:
    path = write_ulog(sim, tmp_path / "motors.ulg", setpoints=False, motors=True)
    rec = read_ulog(path, LogTopics(pose="vehicle_mocap_odometry", measurement="vehicle_odometry",
                                    thrusters="actuator_motors"), lambda: sim["platform"])
    u = sim["rec"]["wrench"]
    assert np.array_equal(rec["wrench"].t_ns, u.t_ns - EPOCH_NS + BOOT_US * 1000)
    # float32 controls: the wrench to 1e-5 of the thrusters' range (≈ 5e-4 N)
    assert np.max(np.abs(rec["wrench"].values - u.values)) < 1e-3
    j = judge_json(sim, path, "--pose-topic", "vehicle_mocap_odometry", "--measurement-topic", "vehicle_odometry",
                   "--thruster-topic", "actuator_motors", "--start", str(PREROLL), capsys=capsys)
    assert_same_run(j, sim["summary"], 1e-6, 1e-6)


def test_ulog_frames_against_their_definitions(sim, tmp_path: Path) -> None:
    """One sample by hand: the robot 1 m north, 2 m east, 3 m down, facing east (yaw 90° in NED) is at ENU (2, 1, −3)
    facing +x (q = 1); moving forward at 0.5 m/s (NED velocity east 0.5) is v_B = (0.5, 0, 0); a yaw rate of
    0.1 rad/s clockwise seen from above (FRD z down) is −0.1 about FLU z. A thrust setpoint (0.5, 0.25, −0.1) FRD is
    (36, −18, 2.6) N FLU with the BlueROV2's scales (72, 72, 26) N; torque (0, 0, 0.5) FRD is −11 N·m about z."""
    def extra(w) -> None:
        s = math.sqrt(0.5)
        _odometry(w, "vehicle_odometry", [5_000_000], [[1.0, 2.0, 3.0]], [[s, 0.0, 0.0, s]], [[0.0, 0.5, 0.0]],
                  [[0.0, 0.0, 0.1]])
        for name, v in (("vehicle_thrust_setpoint", [0.5, 0.25, -0.1]), ("vehicle_torque_setpoint", [0, 0, 0.5])):
            w.data(name, {"timestamp": 5_000_000, "timestamp_sample": 5_000_000, "xyz": v})

    path = write_ulog(sim, tmp_path / "hand.ulg", meas=False, setpoints=False, extra=extra)
    rec = read_ulog(path, LogTopics(), lambda: sim["platform"])
    assert rec["pose"].t_ns.tolist() == [5_000_000_000]
    assert np.allclose(rec["pose"].values, [[2.0, 1.0, -3.0, 1.0, 0.0, 0.0, 0.0]], atol=1e-7)
    assert np.allclose(rec["measurement"].twist, [[0.5, 0.0, 0.0, 0.0, 0.0, -0.1]], atol=1e-7)
    assert np.allclose(rec["wrench"].values, [[36.0, -18.0, 2.6, 0.0, 0.0, -11.0]], atol=1e-5)
    assert rec.format == "ulog"


def test_local_position_with_the_attitude_is_the_odometrys_pose(sim, tmp_path: Path) -> None:
    """``vehicle_local_position`` (x y z) at 100 Hz with ``vehicle_attitude`` at 50 Hz (slerped): at the attitude's
    own stamps the pose is the odometry's exactly (to float32)."""
    rec = sim["rec"]
    pose = rec["pose"]

    def extra(w) -> None:
        w.subscribe("vehicle_local_position")
        w.subscribe("vehicle_attitude")
        p, q, _, _ = to_ned(pose.values)
        t = boot_us(pose.t_ns)
        for k in range(len(pose)):
            w.data("vehicle_local_position", {"timestamp": int(t[k]), "timestamp_sample": int(t[k]),
                                              "x": p[k, 0], "y": p[k, 1], "z": p[k, 2], "vx": 0.0, "vy": 0.0,
                                              "vz": 0.0, "heading": 0.0, "xy_valid": True, "z_valid": True,
                                              "v_xy_valid": True, "v_z_valid": True})
            if k % 2 == 1:
                w.data("vehicle_attitude", {"timestamp": int(t[k]), "timestamp_sample": int(t[k]), "q": q[k],
                                            "delta_q_reset": [1, 0, 0, 0], "quat_reset_counter": 0})

    path = write_ulog(sim, tmp_path / "lpos.ulg", extra=extra)
    a = read_ulog(path, LogTopics(pose="vehicle_local_position"), lambda: sim["platform"])
    b = read_ulog(path, LogTopics(pose="vehicle_mocap_odometry"), lambda: sim["platform"])
    assert a["pose"].source.endswith("vehicle_local_position+vehicle_attitude") and a["pose"].twist is None
    # the attitude spans samples 1 .. 2k+1 of the positions: those outside it are not extrapolated
    last = len(pose) - 1 if len(pose) % 2 == 0 else len(pose) - 2
    assert np.array_equal(a["pose"].t_ns, b["pose"].t_ns[1:last + 1])
    assert np.max(np.abs(a["pose"].values[::2] - b["pose"].values[1:last + 1:2])) < 1e-6
    # between attitude samples the slerp stays within the attitude's change over 20 ms
    assert np.max(np.abs(a["pose"].values[1::2, 3:7] - b["pose"].values[2:last + 1:2, 3:7])) < 1e-3


def test_the_same_run_as_a_px4_bag_reads_to_the_same_signals(sim, tmp_path: Path) -> None:
    """bag.py and ulog.py share the PX4 decoding (recordings/px4.py): a ROS 2 bag of px4_msgs (what `spaceval fly`
    records) and the ULog of the same samples give the same pose, twist and wrench."""
    from rosbags.rosbag2 import Writer
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    from spaceval.bridge.px4_msgs import msg_text
    from spaceval.recordings.bag import BagTopics, read_bag

    ts = get_typestore(Stores.ROS2_HUMBLE)
    for name in ("VehicleOdometry", "VehicleThrustSetpoint", "VehicleTorqueSetpoint"):
        ts.register(get_types_from_msg(msg_text(name), f"px4_msgs/msg/{name}"))
    T = ts.types
    rec = sim["rec"]
    m, u = rec["measurement"], rec["wrench"]
    p, q, v, wv = (np.asarray(a, np.float32) for a in to_ned(m.values, m.twist))
    f_scale, t_scale = sim["platform"].setpoint_scales
    frd = to_frd(u.values)
    bag = tmp_path / "px4bag"
    with Writer(bag, version=9) as w:
        c_odo = w.add_connection("/fmu/out/vehicle_odometry", "px4_msgs/msg/VehicleOdometry", typestore=ts)
        c_th = w.add_connection("/fmu/in/vehicle_thrust_setpoint", "px4_msgs/msg/VehicleThrustSetpoint", typestore=ts)
        c_tq = w.add_connection("/fmu/in/vehicle_torque_setpoint", "px4_msgs/msg/VehicleTorqueSetpoint", typestore=ts)
        msgs = []
        for k, t in enumerate(boot_us(m.t_ns)):
            nan3 = np.full(3, np.nan, np.float32)
            msgs.append((int(t), c_odo, "px4_msgs/msg/VehicleOdometry", T["px4_msgs/msg/VehicleOdometry"](
                timestamp=int(t), timestamp_sample=int(t), pose_frame=1, position=p[k], q=q[k], velocity_frame=1,
                velocity=v[k], angular_velocity=wv[k], position_variance=nan3, orientation_variance=nan3,
                velocity_variance=nan3, reset_counter=0, quality=100)))
        for k, t in enumerate(boot_us(u.t_ns)):
            for c, typ, vec in ((c_th, "px4_msgs/msg/VehicleThrustSetpoint", frd[k, 0:3] / f_scale),
                                (c_tq, "px4_msgs/msg/VehicleTorqueSetpoint", frd[k, 3:6] / t_scale)):
                msgs.append((int(t), c, typ, T[typ](timestamp=int(t), timestamp_sample=int(t),
                                                    xyz=np.asarray(vec, np.float32))))
        for t, c, typ, msg in sorted(msgs, key=lambda x: x[0]):
            w.write(c, t * 1000, ts.serialize_cdr(msg, typ))
    from_bag = read_bag(bag, BagTopics(pose="/fmu/out/vehicle_odometry", wrench="/fmu/in/vehicle_thrust_setpoint"),
                        None, sim["platform"].setpoint_scales)
    from_ulog = read_ulog(write_ulog(sim, tmp_path / "same.ulg"), LogTopics(), lambda: sim["platform"])
    for role in ("pose", "measurement", "wrench"):
        a, b = from_bag[role], from_ulog[role]
        assert np.array_equal(a.t_ns, b.t_ns), role
        assert np.array_equal(a.values, b.values), role
    assert np.array_equal(from_bag["measurement"].twist, from_ulog["measurement"].twist)


# --- ULog: refusals and red team ------------------------------------------------------------------------------------


def test_ulog_instances_topics_and_fields_are_named_when_wrong(sim, tmp_path: Path, capsys) -> None:
    rec = sim["rec"]

    def second(w) -> None:  # a second instance of vehicle_odometry, 5 cm off
        w.subscribe("vehicle_odometry", multi_id=1)
        m = rec["measurement"]
        p, q, v, wv = to_ned(m.values, m.twist)
        _odometry(w, "vehicle_odometry", boot_us(m.t_ns), p + 0.05, q, v, wv, multi_id=1)

    path = write_ulog(sim, tmp_path / "multi.ulg", extra=second)
    refused(sim, path, capsys, "multi.ulg", "topic vehicle_odometry has 2 instances (0, 1)", "vehicle_odometry.0")
    a = read_ulog(path, LogTopics(pose="vehicle_odometry.1"), lambda: sim["platform"])
    b = read_ulog(path, LogTopics(pose="vehicle_odometry.0"), lambda: sim["platform"])
    assert a["pose"].source.endswith(":vehicle_odometry.1")
    assert np.allclose(a["pose"].values[:, [0, 1]] - b["pose"].values[:, [0, 1]], 0.05, atol=1e-6)  # N, E -> y, x
    refused(sim, path, capsys, "no instance 4 (instances: 0, 1)", args=("--pose-topic", "vehicle_odometry.4"))
    refused(sim, path, capsys, "no topic vehicle_gps_position for the pose", "vehicle_mocap_odometry",
            args=("--pose-topic", "vehicle_gps_position"))
    # setpoints without their torque partner; a wrench topic that is not a thrust setpoint
    nosp = write_ulog(sim, tmp_path / "nosp.ulg", setpoints=False, motors=True)
    refused(sim, nosp, capsys, "no topic vehicle_thrust_setpoint for the wrench")
    plain = write_ulog(sim, tmp_path / "plain.ulg")
    refused(sim, plain, capsys, "the wrench must be a thrust setpoint topic", args=("--wrench-topic",
                                                                                       "actuator_motors"))
    # a local position without vehicle_attitude; a topic that is no pose at all
    def lpos(w) -> None:
        w.subscribe("vehicle_local_position")
        w.data("vehicle_local_position", {"timestamp": 1, "timestamp_sample": 1, "x": 0.0, "y": 0.0, "z": 0.0,
                                          "vx": 0.0, "vy": 0.0, "vz": 0.0, "heading": 0.0, "xy_valid": True,
                                          "z_valid": True, "v_xy_valid": True, "v_z_valid": True})

    refused(sim, write_ulog(sim, tmp_path / "lpos.ulg", extra=lpos), capsys,
            "no topic vehicle_attitude for the attitude of vehicle_local_position",
            args=("--pose-topic", "vehicle_local_position"))
    refused(sim, plain, capsys, "topic vehicle_thrust_setpoint is neither an odometry",
            args=("--pose-topic", "vehicle_thrust_setpoint"))
    refused(sim, plain, capsys, "no field 'control[0]'", args=("--thruster-topic", "vehicle_thrust_setpoint",
                                                               "--start", "2"))


def test_damaged_and_truncated_ulogs_are_refused_on_one_line(sim, tmp_path: Path, capsys) -> None:
    good = write_ulog(sim, tmp_path / "good.ulg")
    raw = good.read_bytes()
    half = tmp_path / "half.ulg"
    half.write_bytes(raw[: len(raw) // 2 + 7])  # cut inside a message
    refused(sim, half, capsys, "half.ulg:vehicle_odometry", "before the mission ends")
    junk = tmp_path / "junk.ulg"
    junk.write_bytes(b"not a ulog at all" * 10)
    refused(sim, junk, capsys, "junk.ulg", "not a readable ULog", "Failed to parse header")
    short = tmp_path / "short.ulg"
    short.write_bytes(raw[:9])
    refused(sim, short, capsys, "short.ulg", "Header too short")
    bad = bytearray(raw)
    mid = len(bad) // 2
    bad[mid:mid + 64] = bytes([0xFF]) * 64  # a run of garbage inside the data section
    broken = tmp_path / "broken.ulg"
    broken.write_bytes(bytes(bad))
    refused(sim, broken, capsys, "broken.ulg", "the ULog is damaged")
    refused(sim, tmp_path / "missing.ulg", capsys, "missing.ulg: recording not found")
    flags = bytearray(raw)
    flags[16 + 3 + 8] = 0x02  # an incompatible flag this reader does not know: the spec says refuse
    (tmp_path / "flags.ulg").write_bytes(bytes(flags))
    refused(sim, tmp_path / "flags.ulg", capsys, "flags.ulg", "not a readable ULog", "incompatible flag")


def test_a_ulog_with_nan_poses_or_another_frame_is_refused(sim, tmp_path: Path, capsys) -> None:
    rec = sim["rec"]
    p = rec["pose"]
    v = p.values.copy()
    t = (p.t_ns - rec.start_ns) / 1e9
    k = int(np.flatnonzero(t > 4.0)[0])
    v[k:k + 5, 0] = np.nan
    path = write_ulog(sim, tmp_path / "nan.ulg", pose=(p.t_ns, v))
    stamp_s = int(boot_us(p.t_ns[k:k + 1])[0]) // 1_000_000
    refused(sim, path, capsys, "nan.ulg:vehicle_mocap_odometry", "not finite", f"at stamp {stamp_s}.",
            "5 such samples", args=("--pose-topic", "vehicle_mocap_odometry", "--start", "2"))

    def frd_frame(w) -> None:
        w.subscribe("vehicle_visual_odometry")
        m = rec["measurement"]
        pp, q, vv, wv = to_ned(m.values, m.twist)
        _odometry(w, "vehicle_visual_odometry", boot_us(m.t_ns), pp, q, vv, wv, pose_frame=2)

    path = write_ulog(sim, tmp_path / "frd.ulg", extra=frd_frame)
    refused(sim, path, capsys, "frd.ulg:vehicle_visual_odometry", "pose_frame = 2", "NED pose",
            args=("--measurement-topic", "vehicle_visual_odometry", "--start", "2"))


def test_options_that_do_not_apply_are_refused_before_any_work(sim, tmp_path: Path, capsys) -> None:
    path = write_ulog(sim, tmp_path / "opt.ulg")
    refused(sim, path, capsys, "--space-wrench-topic does not apply to opt.ulg",
            args=("--space-wrench-topic", "/x"))
    refused(sim, path, capsys, "--world-frame does not apply to opt.ulg", "NED/FRD", args=("--world-frame", "ned"))
    refused(sim, path, capsys, "--body-frame does not apply", args=("--body-frame", "flu"))
    csv = tmp_path / "run.csv"
    csv.write_text("t,x\n")
    refused(sim, csv, capsys, "--pose-topic does not apply to run.csv", "fixed columns",
            args=("--pose-topic", "/mocap/pose"))
    refused(sim, csv, capsys, "--start-topic does not apply to run.csv", "give --start T",
            args=("--start-topic", "/s"))
    with pytest.raises(SpacevalError, match="need the tested platform"):
        read_ulog(path, LogTopics())


# --- MAVLink tlog and DataFlash: writing a run -------------------------------------------------------------------

#: ArduSub's RCMAP defaults (ArduSub/joystick.cpp, RCMAP_*): the RC channel of forward, lateral, throttle, roll,
#: pitch, yaw; written here from ArduSub's documentation, not read from the platform file
RCMAP = (5, 6, 3, 2, 1, 4)
MOCAP_CLOCK_US = 3_000_000  # the mocap PC's clock (ATT_POS_MOCAP.time_usec) started 3 s before the recording


def rc_pwm(run: dict, u: np.ndarray) -> np.ndarray:
    """Integer PWM [µs] on RC channels 1..8 (index 0..7) that make ArduSub produce the FLU wrenches ``u`` (n, 6) as
    the platform's normalisation models it: ``rc_to_wrench`` inverted here by Newton steps (numerical Jacobian) from
    ``wrench_to_rc``'s guess, then rounded to whole µs; the two channels that are not motion channels are
    UINT16_MAX (ignore)."""
    from spaceval.platforms.ardusub import rc_to_wrench, wrench_to_rc

    plat = run["platform"]
    pwm = np.asarray(wrench_to_rc(plat, u), float)

    def err(p: np.ndarray) -> np.ndarray:
        return np.abs(rc_to_wrench(plat, p) - u).max(axis=1)

    for _ in range(10):  # damped: a sample takes a step (or a halved one) only if it lowers its error
        w = rc_to_wrench(plat, pwm)
        jac = np.stack([(rc_to_wrench(plat, pwm + 0.5 * np.eye(6)[i]) - w) / 0.5 for i in range(6)], axis=2)
        step = np.einsum("nij,nj->ni", np.linalg.pinv(jac, rcond=1e-6), u - w)
        e0 = err(pwm)
        for scale in (1.0, 0.5, 0.25, 0.125):
            cand = np.clip(pwm + scale * step, 1100.0, 1900.0)
            better = err(cand) < e0
            pwm[better] = cand[better]
            step[better] = 0.0
    axes = np.rint(pwm).astype(int)
    out = np.full((u.shape[0], 8), 65535, int)
    for j, ch in enumerate(RCMAP):
        out[:, ch - 1] = axes[:, j]
    return out


def rc_tolerance(run: dict) -> dict[str, float]:
    """How far d̂'s peak ratios may move when the commands are RC PWM: the wrench that the whole-µs PWM of
    :func:`rc_pwm` makes ArduSub produce differs from the simulation's by ``e_j`` on axis j, which the disturbance
    estimate may absorb: ``e_j / (α* D̄_j)``, plus 2·10⁻³ for the rest (float32, the replay)."""
    from spaceval.platforms.ardusub import rc_to_wrench

    u = run["rec"]["wrench"].values
    pwm = rc_pwm(run, u)[:, [c - 1 for c in RCMAP]]
    e = np.abs(rc_to_wrench(run["platform"], pwm) - u).max(axis=0)
    bound = run["pd"].plan.alpha * run["platform"].D_bar
    return {a: float(e[j] / bound[j]) + 2e-3 for j, a in enumerate(("Fx", "Fy", "Fz", "tx", "ty", "tz"))}


def epoch_us(t_ns: np.ndarray) -> np.ndarray:
    return np.asarray(t_ns, np.int64) // 1000


def write_tlog(run: dict, path: Path, *, pose=None, wrench_keep=None, v1=False, start=False,
               release_at: float | None = None) -> Path:
    """The run as a ground station records it: the mocap pose (x_true) as ATT_POS_MOCAP stamped on the mocap PC's
    clock, the vehicle's estimate (x_meas and its twist) as LOCAL_POSITION_NED + ATTITUDE_QUATERNION stamped in ms
    since the vehicle booted, and the commands as RC_CHANNELS_OVERRIDE (no stamp); every record with its receive
    time (µs since the epoch), in time order. ``wrench_keep``: a mask of the commands written; ``start``: a
    COMMAND_LONG (MAV_CMD_DO_SET_MODE) sent at the mission start; ``release_at``: mission time [s] at which the
    GCS gives the channels back to the RC radio (an override of zeros on channels 1–8) and stops overriding."""
    from .mavlog_writer import TlogWriter

    rec = run["rec"]
    rows = []
    t_ns, values = pose or (rec["pose"].t_ns, rec["pose"].values)
    p, q, _, _ = to_ned(values)
    own = boot_us(t_ns) - BOOT_US + MOCAP_CLOCK_US
    for k in range(len(t_ns)):
        rows.append((int(epoch_us(t_ns[k:k + 1])[0]), 0, 255, "ATT_POS_MOCAP",
                     (int(own[k]), list(q[k]), p[k, 0], p[k, 1], p[k, 2])))
    m = rec["measurement"]
    p, q, v, wv = to_ned(m.values, m.twist)
    ms = boot_us(m.t_ns) // 1000
    for k in range(len(m)):
        t = int(epoch_us(m.t_ns[k:k + 1])[0])
        rows.append((t, 1, 1, "LOCAL_POSITION_NED", (int(ms[k]), *p[k], *v[k])))
        rows.append((t, 2, 1, "ATTITUDE_QUATERNION", (int(ms[k]), *q[k], *wv[k])))
    u = rec["wrench"]
    pwm = rc_pwm(run, u.values)
    keep = np.ones(len(u), bool) if wrench_keep is None else wrench_keep
    if release_at is not None:
        t_rel = rec.start_ns + int(release_at * 1e9)
        keep = keep & (u.t_ns < t_rel)
        rows.append((int(epoch_us([t_rel])[0]), 3, 255, "RC_CHANNELS_OVERRIDE", (1, 1, *([0] * 8))))
    for k in np.flatnonzero(keep):
        rows.append((int(epoch_us(u.t_ns[k:k + 1])[0]), 3, 255, "RC_CHANNELS_OVERRIDE", (1, 1, *pwm[k])))
    if start:
        rows.append((int(epoch_us([rec.start_ns])[0]), 4, 255, "COMMAND_LONG", (1, 1, 176, 0, 1, 19, 0, 0, 0, 0, 0)))
    if v1:
        from pymavlink.dialects.v10 import ardupilotmega as v1mav

        mav = v1mav.MAVLink(None, srcSystem=255, srcComponent=190)
        with path.open("wb") as fh:
            for t, _, _, name, fields in sorted(rows, key=lambda r: r[:2]):
                fh.write(struct.pack(">Q", t) + getattr(mav, f"{name.lower()}_encode")(*fields).pack(mav))
        return path
    with TlogWriter(path) as w:
        for t, _, sysid, name, fields in sorted(rows, key=lambda r: r[:2]):
            w.send(t, sysid, name, *fields)
    return path


def write_bin(run: dict, path: Path, *, rcin_zero=None, cores=1, garbage_at=None) -> Path:
    """The run as ArduSub logs it on its SD card: the EKF's pose (x_true) as XKF1 (one row per core; attitude in
    centidegrees, yaw in [0, 360)), the vision position (x_meas) as VISP, the RC input (the overrides) as RCIN,
    everything stamped TimeUS (µs since boot), in time order. ``rcin_zero``: a mask of commands logged as 0 (no
    input); ``garbage_at``: a fraction of the file at which 32 stray bytes are written."""
    from .mavlog_writer import DataFlashWriter

    rec = run["rec"]
    rows = []
    pose = rec["pose"]
    p, q, _, _ = to_ned(pose.values)
    rpy = np.degrees(Rotation.from_quat(q, scalar_first=True).as_euler("ZYX")[:, ::-1])  # roll, pitch, yaw
    for k, t in enumerate(boot_us(pose.t_ns)):
        for c in range(cores):
            rows.append((int(t), 0, "XKF1", {"TimeUS": int(t), "C": c, "Roll": rpy[k, 0], "Pitch": rpy[k, 1],
                                             "Yaw": rpy[k, 2] % 360.0, "PN": p[k, 0] + 0.1 * c, "PE": p[k, 1],
                                             "PD": p[k, 2]}))
    m = rec["measurement"]
    p, q, _, _ = to_ned(m.values)
    rpy = np.degrees(Rotation.from_quat(q, scalar_first=True).as_euler("ZYX")[:, ::-1])
    for k, t in enumerate(boot_us(m.t_ns)):
        rows.append((int(t), 1, "VISP", {"TimeUS": int(t), "RTimeUS": int(t) - 500, "CTimeMS": int(t) // 1000,
                                         "PX": p[k, 0], "PY": p[k, 1], "PZ": p[k, 2], "Roll": rpy[k, 0],
                                         "Pitch": rpy[k, 1], "Yaw": rpy[k, 2]}))
    u = rec["wrench"]
    pwm = rc_pwm(run, u.values)
    for k, t in enumerate(boot_us(u.t_ns)):
        vals = {"TimeUS": int(t), **{f"C{i + 1}": int(pwm[k, i]) if pwm[k, i] != 65535 else 1500 for i in range(8)}}
        if rcin_zero is not None and rcin_zero[k]:
            vals.update({f"C{i + 1}": 0 for i in range(8)})
        rows.append((int(t), 2, "RCIN", vals))
    rows.sort(key=lambda r: r[:2])
    with DataFlashWriter(path) as w:
        for name in ("XKF1", "VISP", "RCIN", "MODE"):
            w.define(name)
        w.write("MODE", {"TimeUS": int(boot_us([rec.start_ns])[0]), "Mode": 19, "ModeNum": 19, "Rsn": 0})
        for i, (_, _, name, vals) in enumerate(rows):
            if garbage_at is not None and i == int(garbage_at * len(rows)):
                w.raw(bytes(range(100, 132)))
            w.write(name, vals)
    return path


# --- tlog ----------------------------------------------------------------------------------------------------------


def test_a_tlog_of_a_simulated_run_gives_validates_verdict_and_delta(sim, tmp_path: Path, capsys) -> None:
    """Three clocks (mocap PC, vehicle boot in ms, the GCS's receive times) put on the pose clock by the receive
    times; float32 poses keep δ and ρ within 1e-6 (measured 3.5e-8); the overrides' whole-µs PWM moves the wrench
    ArduSub produces by up to ≈ 0.3 N, which the disturbance estimate may absorb (:func:`rc_tolerance`; measured:
    the peak ratios move by 3e-3 to 1.3e-2 as the ArduSub model changed)."""
    path = write_tlog(sim, tmp_path / "run.tlog")
    j = judge_json(sim, path, "--measurement-topic", "LOCAL_POSITION_NED", "--start", str(PREROLL), capsys=capsys)
    assert_same_run(j, sim["summary"], 1e-6, rc_tolerance(sim))
    topics = j["recording"]["topics"]
    assert topics["measurement"]["source"].endswith("run.tlog:LOCAL_POSITION_NED+ATTITUDE_QUATERNION")
    # the clocks found from the receive times: vehicle boot (7 s) vs mocap clock (3 s), the overrides on the GCS clock
    assert abs(topics["measurement"]["clock_offset_s"] - (MOCAP_CLOCK_US - BOOT_US) / 1e6) < 1e-9
    # the mission start from the COMMAND_LONG received at it (no own stamp: its receive time, on the pose clock)
    j2 = judge_json(sim, write_tlog(sim, tmp_path / "start.tlog", start=True), "--measurement-topic",
                    "LOCAL_POSITION_NED", "--start-topic", "COMMAND_LONG", capsys=capsys)
    assert abs(j2["underwater"]["delta"] - j["underwater"]["delta"]) < 1e-12
    # MAVLink 1 packets are read by the same framing
    j1 = judge_json(sim, write_tlog(sim, tmp_path / "v1.tlog", v1=True), "--measurement-topic",
                    "LOCAL_POSITION_NED", "--start", str(PREROLL), capsys=capsys)
    assert j1["underwater"]["delta"] == j["underwater"]["delta"]


def test_rc_overrides_against_the_platforms_full_stick_wrench(sim, tmp_path: Path) -> None:
    """Full forward stick on channel 5 (ArduSub's RCMAP forward) alone is the platform file's full-stick forward
    wrench (129.188 N, −10.981 N·m of pitch); neutral everywhere is no wrench; UINT16_MAX keeps a channel's value."""
    from spaceval.recordings.mavlog import read_tlog

    from .mavlog_writer import TlogWriter

    t0 = 1_765_000_000_000_000
    path = tmp_path / "hand.tlog"
    with TlogWriter(path) as w:
        for k in range(3):
            w.send(t0 + 10_000 * k, 255, "ATT_POS_MOCAP", 1000 + k, [1, 0, 0, 0], 0.0, 0.0, 0.0)
        w.send(t0, 255, "RC_CHANNELS_OVERRIDE", 1, 1, *[1500] * 8)
        w.send(t0 + 10_000, 255, "RC_CHANNELS_OVERRIDE", 1, 1, 1500, 1500, 1500, 1500, 1900, 1500, 1500, 1500)
        w.send(t0 + 20_000, 255, "RC_CHANNELS_OVERRIDE", 1, 1, *[65535] * 8)
    rec = read_tlog(path, LogTopics(), lambda: sim["platform"])
    full = [129.188, 0.0, 0.0, 0.0, -10.981, 0.0]
    assert np.allclose(rec["wrench"].values, [[0.0] * 6, full, full], atol=1e-9)
    assert rec["wrench"].stamped is False and np.array_equal(rec["wrench"].t_ns, rec["wrench"].recv_ns)
    # ATT_POS_MOCAP in NED: q = 1 is facing north, which is +90° about ENU z
    assert np.allclose(rec["pose"].values[0, 3:7], [math.sqrt(0.5), 0, 0, math.sqrt(0.5)])


def test_a_tlog_whose_overrides_stop_mid_mission_is_inconclusive(sim, tmp_path: Path, capsys) -> None:
    u = sim["rec"]["wrench"]
    t = (u.t_ns - sim["rec"].start_ns) / 1e9
    keep = ~((t > 3.0) & (t < 4.0))  # the GCS stops sending for a second
    j = judge_json(sim, write_tlog(sim, tmp_path / "gap.tlog", wrench_keep=keep), "--measurement-topic",
                   "LOCAL_POSITION_NED", "--start", str(PREROLL), capsys=capsys)
    uw = j["underwater"]
    assert sim["summary"]["underwater"]["verdict"] == "PASS"
    assert uw["verdict"] == "INCONCLUSIVE" and uw["reason_code"] == "inconclusive_wrench", uw["reason"]
    d = max(uw["coverage"]["dropouts"], key=lambda x: x["length_s"])
    assert d["role"] == "wrench" and abs(d["start_s"] - 3.0) < 1e-6 and abs(d["end_s"] - 4.0) < 1e-6, d


def test_overrides_released_to_the_radio_end_the_command_stream(sim, tmp_path: Path, capsys) -> None:
    """A release (0 on the motion channels) gives the robot to the RC radio, whose values the log does not have:
    the commands end there. After the mission (as fly releases, after its neutral overrides) the verdict is
    validate's; inside the mission the rest of it is a wrench dropout: INCONCLUSIVE, never a PASS, and not a FAIL
    either — the filter, fed the last command held, drives d̂ out of α*·D after the release, which says nothing
    about the disturbance."""
    t_f = sim["pd"].t_f
    args = ("--measurement-topic", "LOCAL_POSITION_NED", "--start", str(PREROLL))
    after = judge_json(sim, write_tlog(sim, tmp_path / "after.tlog", release_at=t_f + 0.3), *args, capsys=capsys)
    assert after["underwater"]["verdict"] == sim["summary"]["underwater"]["verdict"] == "PASS"
    inside = judge_json(sim, write_tlog(sim, tmp_path / "inside.tlog", release_at=t_f - 2.0), *args,
                        capsys=capsys)["underwater"]
    assert (inside["verdict"], inside["reason_code"]) == ("INCONCLUSIVE", "inconclusive_wrench"), inside["reason"]
    d = max(inside["coverage"]["dropouts"], key=lambda x: x["length_s"])
    assert d["role"] == "wrench" and abs(d["start_s"] - (t_f - 2.0)) < 0.02, d
    if inside["disturbance_within_bounds"]:  # a PASS but for the dropout
        assert inside["reason"].startswith("no wrench command from t = "), inside["reason"]
    else:  # d̂ left only after the release: the reason says so
        assert inside["first_exceedance_s"] >= d["start_s"] and "after the wrench commands stopped" in inside["reason"]


def test_damaged_and_truncated_tlogs_are_refused_on_one_line(sim, tmp_path: Path, capsys) -> None:
    good = write_tlog(sim, tmp_path / "good.tlog")
    raw = good.read_bytes()
    args = ("--measurement-topic", "LOCAL_POSITION_NED", "--start", "2")
    half = tmp_path / "half.tlog"
    half.write_bytes(raw[: len(raw) // 2 + 5])  # cut inside a record: read up to the cut
    refused(sim, half, capsys, "half.tlog:ATT_POS_MOCAP", "before the mission ends", args=args)
    bad = bytearray(raw)
    bad[len(bad) // 2: len(bad) // 2 + 40] = bytes(40)  # zeros over a record boundary
    (tmp_path / "zeros.tlog").write_bytes(bytes(bad))
    refused(sim, tmp_path / "zeros.tlog", capsys, "zeros.tlog", "at byte", "damaged", args=args)
    # one payload byte flipped in the first ATT_POS_MOCAP record: its CRC fails
    flip = bytearray(raw)
    flip[8 + 10 + 5] ^= 0xFF
    (tmp_path / "crc.tlog").write_bytes(bytes(flip))
    refused(sim, tmp_path / "crc.tlog", capsys, "crc.tlog", "the ATT_POS_MOCAP record at byte 0 does not decode",
            args=args)
    (tmp_path / "junk.tlog").write_bytes(b"\x00" * 3 + b"definitely not a tlog" * 5)
    refused(sim, tmp_path / "junk.tlog", capsys, "junk.tlog", "byte 0 is not a MAVLink packet", args=args)
    (tmp_path / "t0.tlog").write_bytes(bytes(8) + raw[8:])  # a receive time of 0: not a tlog's
    refused(sim, tmp_path / "t0.tlog", capsys, "t0.tlog", "byte 0 has the receive time 0 µs", args=args)
    refused(sim, good, capsys, "no VISION_POSITION_ESTIMATE message for the pose", "ATT_POS_MOCAP",
            args=("--pose-topic", "VISION_POSITION_ESTIMATE", "--start", "2"))
    refused(sim, good, capsys, "the pose must be one of ATT_POS_MOCAP", args=("--pose-topic", "HEARTBEAT"))
    refused(sim, good, capsys, "no SERVO_OUTPUT_RAW message for the thrusters",
            args=("--thruster-topic", "SERVO_OUTPUT_RAW"))
    refused(sim, good, capsys, "--space-wrench-topic does not apply to good.tlog", args=("--space-wrench-topic", "x"))


# --- DataFlash -----------------------------------------------------------------------------------------------------


def test_a_dataflash_log_of_a_simulated_run_gives_validates_verdict_and_delta(sim, tmp_path: Path, capsys) -> None:
    """XKF1's attitude in centidegrees (±0.005°, 8.7e-5 rad) moves δ and ρ by < 1e-4 (measured 6e-5 and 5e-5); the
    vision position (float degrees) has no twist: the EKF derives it from the poses, as the simulated sensor does;
    with the RCIN's whole-µs PWM the peak ratios move within :func:`rc_tolerance` (measured 5e-3 to 1.3e-2)."""
    path = write_bin(sim, tmp_path / "run.BIN")
    j = judge_json(sim, path, "--pose-topic", "XKF1", "--measurement-topic", "VISP", "--start", str(PREROLL),
                   capsys=capsys)
    assert_same_run(j, sim["summary"], 1e-4, rc_tolerance(sim))
    assert j["judged"]["format"] == "dataflash"
    # the mission start from a message: the MODE change logged at the mission start
    j2 = judge_json(sim, path, "--pose-topic", "XKF1", "--measurement-topic", "VISP", "--start-topic", "MODE",
                    capsys=capsys)
    assert j2["underwater"]["delta"] == j["underwater"]["delta"]
    # the same file with a lower-case suffix
    low = tmp_path / "low.bin"
    low.write_bytes(path.read_bytes())
    j3 = judge_json(sim, low, "--pose-topic", "XKF1", "--measurement-topic", "VISP", "--start", "2", capsys=capsys)
    assert j3["underwater"]["delta"] == j["underwater"]["delta"]


def test_dataflash_cores_damage_and_missing_messages_are_refused(sim, tmp_path: Path, capsys) -> None:
    two = write_bin(sim, tmp_path / "two.BIN", cores=2)
    refused(sim, two, capsys, "topic XKF1 has 2 instances (0, 1)", "XKF1.0", args=("--pose-topic", "XKF1"))
    from spaceval.recordings.mavlog import read_dataflash

    a = read_dataflash(two, LogTopics(pose="XKF1.1"), lambda: sim["platform"])
    b = read_dataflash(two, LogTopics(pose="XKF1.0"), lambda: sim["platform"])
    assert a["pose"].source.endswith(":XKF1.1")
    assert np.allclose(a["pose"].values[:, 1] - b["pose"].values[:, 1], 0.1, atol=1e-6)  # core 1 is 10 cm north
    damaged = write_bin(sim, tmp_path / "stray.BIN", garbage_at=0.5)
    refused(sim, damaged, capsys, "stray.BIN", "32 of the file's", "belong to no DataFlash message")
    raw = write_bin(sim, tmp_path / "full.BIN").read_bytes()
    (tmp_path / "half.BIN").write_bytes(raw[: len(raw) // 2 + 11])
    refused(sim, tmp_path / "half.BIN", capsys, "half.BIN:VISP", "before the mission ends")
    (tmp_path / "junk.BIN").write_bytes(b"no dataflash here" * 40)
    refused(sim, tmp_path / "junk.BIN", capsys, "junk.BIN", "not a DataFlash log")
    (tmp_path / "empty.BIN").write_bytes(b"")
    refused(sim, tmp_path / "empty.BIN", capsys, "empty.BIN", "empty")
    refused(sim, tmp_path / "full.BIN", capsys, "no RCOU message for the thrusters", "RCIN",
            args=("--thruster-topic", "RCOU"))
    refused(sim, tmp_path / "full.BIN", capsys, "the wrench must be RCIN", args=("--wrench-topic", "RCOU"))
    refused(sim, tmp_path / "full.BIN", capsys, "--world-frame does not apply to full.BIN",
            args=("--world-frame", "ned"))


def test_a_dataflash_log_whose_rc_input_drops_to_zero_is_inconclusive(sim, tmp_path: Path, capsys) -> None:
    u = sim["rec"]["wrench"]
    t = (u.t_ns - sim["rec"].start_ns) / 1e9
    zero = (t > 2.0) & (t < 3.0)  # no RC input for a second: no command is known there
    j = judge_json(sim, write_bin(sim, tmp_path / "rc0.BIN", rcin_zero=zero), "--pose-topic", "XKF1",
                   "--measurement-topic", "VISP", "--start", str(PREROLL), capsys=capsys)
    uw = j["underwater"]
    assert uw["verdict"] == "INCONCLUSIVE" and uw["reason_code"] == "inconclusive_wrench", uw["reason"]


# --- per-thruster PWM and the other pose messages, by hand ---------------------------------------------------------


def test_servo_outputs_through_the_thruster_curve(sim, tmp_path: Path) -> None:
    """Servo output 1 alone at 1900 µs drives thruster T1, whose sense is −1 (PWM above neutral pushes against its
    direction: the weak side, 39.91 N at 400 µs on the platform's T200 curve): the wrench is −39.91 · G[:, 0]. An
    output of 0 (not driven) is no thrust. The same from a tlog's SERVO_OUTPUT_RAW and a DataFlash RCOU."""
    from spaceval.recordings.mavlog import read_dataflash, read_tlog

    from .mavlog_writer import DataFlashWriter, TlogWriter

    plat = sim["platform"]
    expect = -39.91 * plat.G[:, 0]
    t0 = 1_765_000_000_000_000
    with TlogWriter(tmp_path / "servo.tlog") as w:
        for k in range(2):
            w.send(t0 + 10_000 * k, 255, "ATT_POS_MOCAP", 1000 + k, [1, 0, 0, 0], 0.0, 0.0, 0.0)
        w.send(t0, 1, "SERVO_OUTPUT_RAW", 4_000_000, 0, 1900, *[1500] * 7)
        w.send(t0 + 10_000, 1, "SERVO_OUTPUT_RAW", 4_010_000, 0, *[0] * 8)
    a = read_tlog(tmp_path / "servo.tlog", LogTopics(thrusters="SERVO_OUTPUT_RAW"), lambda: plat)
    assert np.allclose(a["wrench"].values, [expect, np.zeros(6)], atol=1e-9)
    assert a["wrench"].t_ns.tolist() == [4_000_000_000, 4_010_000_000] and a["wrench"].stamped
    with DataFlashWriter(tmp_path / "servo.BIN") as w:
        w.define("VISP")
        w.define("RCOU")
        for k in range(2):
            w.write("VISP", {"TimeUS": 1000 + k, "PX": 0.0})
        w.write("RCOU", {"TimeUS": 1000, "C1": 1900, **{f"C{i}": 1500 for i in range(2, 15)}})
    b = read_dataflash(tmp_path / "servo.BIN", LogTopics(thrusters="RCOU"), lambda: plat)
    assert np.allclose(b["wrench"].values, [expect], atol=1e-9)


def test_a_dataflash_run_with_per_thruster_outputs_gives_the_same_verdict(sim, tmp_path: Path, capsys) -> None:
    """The commands as RCOU: each thruster's force (G f = u) through the inverse of the platform's T200 curve,
    written here from the curve's table, rounded to whole µs."""
    from .mavlog_writer import DataFlashWriter

    plat = sim["platform"]
    m = plat.ardusub
    u = sim["rec"]["wrench"]
    f = np.linalg.lstsq(plat.G, u.values.T, rcond=None)[0].T  # (n, 8) along each thruster's direction

    def offset(thrust: np.ndarray, curve: np.ndarray) -> np.ndarray:  # µs from neutral giving |thrust| on a side
        return np.interp(thrust, np.r_[0.0, curve[:, 1]], np.r_[m.deadband_us, curve[:, 0]])

    d = np.where(f >= 0, offset(np.abs(f), m.forward), -offset(np.abs(f), m.reverse))  # µs along the direction
    pwm = np.rint(m.pwm_neutral + d * m.sense).astype(int)
    path = write_bin(sim, tmp_path / "rcou.BIN")
    raw = path.read_bytes()
    with DataFlashWriter(tmp_path / "extra.BIN") as w:
        w.define("RCOU")
        for k, t in enumerate(boot_us(u.t_ns)):
            w.write("RCOU", {"TimeUS": int(t), **{f"C{o}": int(pwm[k, i]) for i, o in enumerate(m.outputs)}})
    path.write_bytes(raw + (tmp_path / "extra.BIN").read_bytes()[89:])  # the RCOU messages after the run's
    j = judge_json(sim, path, "--pose-topic", "XKF1", "--measurement-topic", "VISP", "--thruster-topic", "RCOU",
                   "--start", str(PREROLL), capsys=capsys)
    assert_same_run(j, sim["summary"], 1e-4, 0.02)


def test_vision_position_and_euler_attitude_against_their_definitions(sim, tmp_path: Path) -> None:
    """VISION_POSITION_ESTIMATE 1 m north, 2 m east, 3 m down, yaw +90° (facing east) is ENU (2, 1, −3) facing +x;
    LOCAL_POSITION_NED with ATTITUDE (Euler) at yaw 90°, moving east at 0.5 m/s and turning at +0.1 rad/s (FRD,
    clockwise from above) is v_B = (0.5, 0, 0), ω_B = (0, 0, −0.1); the attitude's samples at 10 and 30 ms are
    interpolated to the position's 20 ms."""
    from spaceval.recordings.mavlog import read_tlog

    from .mavlog_writer import TlogWriter

    t0 = 1_765_000_000_000_000
    with TlogWriter(tmp_path / "vis.tlog") as w:
        w.send(t0, 255, "VISION_POSITION_ESTIMATE", 5_000_000, 1.0, 2.0, 3.0, 0.0, 0.0, math.pi / 2)
        w.send(t0 + 10_000, 1, "ATTITUDE", 10, 0.0, 0.0, math.pi / 2 - 0.001, 0.0, 0.0, 0.1)
        w.send(t0 + 20_000, 1, "LOCAL_POSITION_NED", 20, 1.0, 2.0, 3.0, 0.0, 0.5, 0.0)
        w.send(t0 + 30_000, 1, "ATTITUDE", 30, 0.0, 0.0, math.pi / 2 + 0.001, 0.0, 0.0, 0.1)
        w.send(t0, 255, "RC_CHANNELS_OVERRIDE", 1, 1, *[1500] * 8)
    a = read_tlog(tmp_path / "vis.tlog", LogTopics(pose="VISION_POSITION_ESTIMATE"), lambda: sim["platform"])
    assert np.allclose(a["pose"].values, [[2.0, 1.0, -3.0, 1.0, 0.0, 0.0, 0.0]], atol=1e-7)
    assert a["pose"].t_ns.tolist() == [5_000_000_000] and a["pose"].recv_ns.tolist() == [t0 * 1000]
    b = read_tlog(tmp_path / "vis.tlog", LogTopics(pose="LOCAL_POSITION_NED"), lambda: sim["platform"])
    assert b["pose"].source.endswith("LOCAL_POSITION_NED+ATTITUDE")
    assert np.allclose(b["pose"].values, [[2.0, 1.0, -3.0, 1.0, 0.0, 0.0, 0.0]], atol=1e-6)
    assert np.allclose(b["measurement"].twist, [[0.5, 0.0, 0.0, 0.0, 0.0, -0.1]], atol=1e-6)
