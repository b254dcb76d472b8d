"""ArduSub over MAVLink: the RC normalisation against ArduSub's own mixer and a hand computation, the platform
file's ardusub block and its errors, bad connection strings, the SIL vehicle's protocol with the test's own
pymavlink client, and spaceval fly against spaceval sil on 127.0.0.1 (free ports): the in-process verdict, every
pose source (--pose-source: ArduSub's estimate, the mocap's ATT_POS_MOCAP, VISION_POSITION_ESTIMATE, ODOMETRY,
VehicleOdometry over DDS on lo) flying to the default source's verdict, and every trip of the supervisor (a stale
pose on each source among them) making the overrides neutral within 0.3 s, measured on the wire by a relay
between the two that decodes every datagram (and by a DDS listener for the DDS source)."""

from __future__ import annotations

import json
import math
import select
import signal
import socket
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from spaceval.bridge.dds import use_loopback
from spaceval.cli import main
from spaceval.errors import SpacevalError
from spaceval.platforms import ardusub as A
from spaceval.platforms import load_platform
from spaceval.platforms.loader import data_dir

from .conftest import ROOT

SMALL = ROOT / "tests" / "data" / "campaign_small.yaml"
SPACEVAL = str(Path(sys.executable).with_name("spaceval"))
ROV = load_platform("bluerov2_heavy")
S45 = math.sqrt(0.5)
DDS_POSE = "dds:/svtest/fmu/in/vehicle_visual_odometry"
#: per pose source, the MAVLink messages that carry it on the wire (none: over DDS)
POSE_MESSAGES = {"local_position_ned": ("LOCAL_POSITION_NED", "ATTITUDE_QUATERNION"),
                 "att_pos_mocap": ("ATT_POS_MOCAP",), "vision_position_estimate": ("VISION_POSITION_ESTIMATE",),
                 "odometry": ("ODOMETRY",), DDS_POSE: ()}
OTHER_SOURCES = ["att_pos_mocap", "vision_position_estimate", "odometry", DDS_POSE]

use_loopback()  # this process's DDS participants (fly in process, the test's listener) stay on lo

# --- the oracle: ArduSub's vectored-6DOF frame (libraries/AP_Motors/AP_Motors6DOF.cpp, SUB_FRAME_VECTORED_6DOF),
# per motor the factors (roll, pitch, yaw, throttle, forward, lateral), and ArduSub's axis signs in spaceval's FLU:
# forward +x, lateral + = right (−y), throttle + = up (+z), roll + = right side down (+τx), pitch + = nose up (−τy),
# yaw + = nose right (−τz); the T200 at 16 V (Blue Robotics' public performance data, 16 V sheet) in N
FRAME = np.array([[0, 0, 1, 0, -1, 1], [0, 0, -1, 0, -1, -1], [0, 0, -1, 0, 1, 1], [0, 0, 1, 0, 1, -1],
                  [1, -1, 0, -1, 0, 0], [-1, -1, 0, -1, 0, 0], [1, 1, 0, -1, 0, 0], [-1, 1, 0, -1, 0, 0]], float)
FRAME = FRAME[:, [4, 5, 3, 0, 1, 2]]  # -> forward, lateral, throttle, roll, pitch, yaw (spaceval's AXES)
AXIS_SIGN = {"forward": (0, 1), "lateral": (1, -1), "throttle": (2, 1), "roll": (3, 1), "pitch": (4, -1),
             "yaw": (5, -1)}
ROUNDED = 5e-4  # the file's full-stick wrenches are written to 3 decimals
T200_US = [28, 32, 40, 80, 120, 160, 200, 240, 280, 320, 360, 400]
T200_FWD = [0, 0.40, 0.76, 3.91, 8.01, 12.54, 17.88, 23.84, 30.47, 37.45, 45.59, 51.44]
T200_REV = [0, 0.36, 0.67, 3.16, 6.36, 10.01, 14.10, 19.04, 24.06, 29.36, 35.85, 39.91]


def _senses() -> np.ndarray:
    """Which way ArduSub's positive output pushes each thruster, from the frame and the geometry alone: the sign
    that makes a positive stick on every axis the motor serves push that axis its own way."""
    out = []
    for k in range(ROV.thrusters.count):
        signs = {np.sign(FRAME[k, j] * AXIS_SIGN[ax][1] * ROV.G[AXIS_SIGN[ax][0], k])
                 for j, ax in enumerate(A.AXES) if FRAME[k, j] != 0}
        assert len(signs) == 1 and 0 not in signs, (k, signs)  # every axis agrees: the frame fits the geometry
        out.append(signs.pop())
    return np.array(out)


def _t200(offset_us: float) -> float:
    """Thrust along a thruster's direction for an output ``offset_us`` µs towards it (negative: against)."""
    d = abs(offset_us)
    f = 0.0 if d <= 28 else float(np.interp(d, T200_US, T200_FWD if offset_us > 0 else T200_REV))
    return f if offset_us > 0 else -f


def _mixer_chain(sticks: np.ndarray) -> np.ndarray:
    """ArduSub's MANUAL mode by hand: the frame's mix per motor, each group (horizontal 1-4, vertical 5-8) scaled by
    its largest |mix| when above 1 (output_armed_stabilizing_vectored_6dof), 1500 + 400 µs × mix, the T200 per
    thruster, and the allocation G = [directions; positions × directions]."""
    mix = FRAME @ sticks
    for group in (slice(0, 4), slice(4, 8)):
        mix[group] /= max(1.0, np.abs(mix[group]).max())
    thrust = np.array([_t200(400 * mix[k] * s) for k, s in enumerate(_senses())])
    return ROV.G @ thrust


def test_the_platform_file_matches_ardusubs_frame_and_rcmap() -> None:
    m = ROV.ardusub
    assert A.channel_order(ROV) == (5, 6, 3, 2, 1, 4)  # RCMAP: 1 pitch, 2 roll, 3 throttle, 4 yaw, 5 fwd, 6 lat
    assert (m.pwm_min, m.pwm_neutral, m.pwm_max) == (1100, 1500, 1900)
    assert np.array_equal(m.sense, _senses())  # the senses in the file are the frame's
    assert m.outputs == tuple(range(1, 9))


def test_full_stick_against_a_hand_computation() -> None:
    """Each axis alone at full stick: all four thrusters of its group at ±400 µs, two on the strong side
    (51.44 N) and two on the weak (39.91 N), through the [vB] geometry: half-widths 0.156/0.111 m (horizontal,
    0.085 m below the CG), 0.12/0.218 m (vertical)."""
    both = 2 * 51.44 + 2 * 39.91
    hand = {"forward": [S45 * both, 0, 0, 0, -0.085 * S45 * both, 0],
            "lateral": [0, -S45 * both, 0, -0.085 * S45 * both, 0, 0],
            "throttle": [0, 0, both, 0, 0, 0],
            "roll": [0, 0, 0, 0.218 * both, 0, 0],
            "pitch": [0, 0, 0, 0, -0.12 * both, 0],
            "yaw": [0, 0, 0, 0, 0, -(0.156 + 0.111) * S45 * both]}
    for j, ax in enumerate(A.AXES):
        for sign in (1, -1):
            pwm = np.full(6, 1500.0)
            pwm[j] += 400 * sign
            w = A.rc_to_wrench(ROV, pwm)
            assert np.allclose(w, sign * np.array(hand[ax]), atol=2e-3), (ax, sign, w)
            assert np.allclose(w, _mixer_chain((pwm - 1500) / 400), atol=1e-9)
            i, s = AXIS_SIGN[ax]
            assert np.sign(w[i]) == sign * s  # ArduSub's sign convention in FLU


def test_rc_to_wrench_is_ardusubs_mixer_thruster_by_thruster() -> None:
    """Any sticks, saturated groups included: the platform's chain equals the test's own (ArduSub's frame table and
    scaling by the largest |mix|, the senses from the geometry, the T200 table, G)."""
    rng = np.random.default_rng(7)
    for scale in (0.1, 0.4, 1.0, 2.5):
        for _ in range(60):
            pwm = np.clip(1500 + 400 * scale * rng.uniform(-1, 1, 6), 1100, 1900)
            assert np.allclose(A.rc_to_wrench(ROV, pwm), _mixer_chain((pwm - 1500) / 400), atol=1e-9), pwm
    assert np.allclose(ROV.ardusub.full_stick, A.mixer_full_stick(ROV.ardusub, ROV.G), atol=ROUNDED)


def test_wrench_to_rc_meets_the_box_u() -> None:
    """Random wrenches in the robot's box U: met exactly when every thruster is beyond its deadband, to a few mN
    (at worst tenths of a newton) when one sits inside it; beyond a mixer group's full output (Σ of mixes > 1),
    the nearest found. Figures printed (docs/platforms.md quotes them)."""
    rng = np.random.default_rng(1)
    W = rng.uniform(-1, 1, (300, 6)) * ROV.U_bar
    rc = A.wrench_to_rc(ROV, W)
    assert np.all((rc >= 1100) & (rc <= 1900))
    res = np.abs(A.rc_to_wrench(ROV, rc) - W).max(axis=1)
    sat = np.abs(((rc - 1500) / 400) @ ROV.ardusub.mix.T).max(axis=1) > 0.999
    ok = res[~sat]
    print(f"U box: {sat.sum()} of 300 beyond a group's output; the others' residual median {np.median(ok):.2g}, "
          f"p90 {np.quantile(ok, 0.9):.2g}, max {ok.max():.2g} N or N·m; met to 1e-6: {np.mean(ok < 1e-6):.0%}")
    assert np.median(ok) < 1e-9 and np.quantile(ok, 0.9) < 0.06 and ok.max() < 0.3
    assert 0 < sat.sum() < 60  # U's corners are beyond the vertical group (Fz 30 N, τx 20, τy 11 N·m together)


def test_the_mixer_scales_a_group_beyond_one() -> None:
    pwm = np.array([1900, 1500, 1500, 1500, 1500, 1100.0])  # forward and yaw at full: Σ|a| = 2 in one group
    assert np.allclose(A.sticks(ROV, pwm), [0.5, 0, 0, 0, 0, -0.5])  # the thrusters' largest mix is 2
    assert np.allclose(A.rc_to_wrench(ROV, pwm), _mixer_chain(np.array([1, 0, 0, 0, 0, -1.0])), atol=1e-9)
    w = A.rc_to_wrench(ROV, pwm)
    assert w[0] > 0 and w[5] > 0  # forward and yaw left (stick −1 = nose left = +τz)


def test_round_trips_deadband_and_clipping() -> None:
    rng = np.random.default_rng(3)
    a = rng.uniform(-0.45, 0.45, (100, 6))
    pwm = 1500 + 400 * a
    mix = a @ ROV.ardusub.mix.T
    # every thruster beyond its deadband (28 µs = 0.07) and below full output (no group scaled)
    out = np.all((np.abs(mix) > 0.08) & (np.abs(mix) < 1.0), axis=1)
    back = A.wrench_to_rc(ROV, A.rc_to_wrench(ROV, pwm[out]))
    assert out.sum() > 10 and np.allclose(A.rc_to_wrench(ROV, back), A.rc_to_wrench(ROV, pwm[out]), atol=1e-6)
    assert np.allclose(back, pwm[out], atol=1e-5)  # and the sticks are the same: the chain is one-to-one there
    assert np.array_equal(A.wrench_to_rc(ROV, np.zeros(6)), np.full(6, 1500.0))
    assert np.array_equal(A.rc_to_wrench(ROV, np.full(6, 1500 + 9.0)), np.zeros(6))  # every mix within 28 µs
    assert A.rc_to_wrench(ROV, np.array([1529.0, 1500, 1500, 1500, 1500, 1500]))[0] > 0
    big = A.wrench_to_rc(ROV, np.array([1e4, -1e4, 1e4, -1e4, 1e4, -1e4]))
    assert np.all((big >= 1100) & (big <= 1900))
    assert A.wrench_to_rc(ROV, np.ones((3, 6))).shape == (3, 6)


def test_pwm_to_thrust_by_hand() -> None:
    s = ROV.ardusub.sense  # -1 for T1: a PWM above neutral pushes against its direction
    pwm = np.full(8, 1500.0)
    assert np.array_equal(A.pwm_to_thrust(ROV, pwm), np.zeros(8))
    pwm[0], pwm[5] = 1900, 1560  # T1 (sense −1) full above neutral: its weak side; T6 (sense +1): 60 µs forward
    t = A.pwm_to_thrust(ROV, pwm)
    assert s[0] == -1 and s[5] == 1
    assert t[0] == pytest.approx(-39.91) and t[5] == pytest.approx(0.76 + (3.91 - 0.76) * 20 / 40)
    assert A.pwm_to_thrust(ROV, np.full((2, 8), 1100.0))[:, 0] == pytest.approx([51.44, 51.44])
    assert A.pwm_to_thrust(ROV, np.full(8, 1530.0))[5] == pytest.approx(0.40 * 2 / 4)  # 28 → 32 µs: 0 → 0.40 N
    assert np.allclose(A.pwm_to_thrust(ROV, np.full(8, 2500.0)), A.pwm_to_thrust(ROV, np.full(8, 1900.0)))


def test_a_platform_without_the_block_is_refused() -> None:
    with pytest.raises(SpacevalError, match="no ardusub block"):
        A.rc_to_wrench(load_platform("atmos"), np.full(6, 1500.0))
    with pytest.raises(SpacevalError, match=r"expected shape \(n, 6\)"):
        A.rc_to_wrench(ROV, np.zeros(5))


SHIPPED = (data_dir() / "bluerov2_heavy.yaml").read_text()


@pytest.mark.parametrize("old,new,field,fragment", [
    ("yaw: 4}", "yaw: 5}", "ardusub.channels.yaw", "already forward's"),
    ("forward: 5, lateral", "forward: 0, lateral", "ardusub.channels.forward", "whole number in [1, 18]"),
    ("max: 1900}", "max: 1950}", "ardusub.pwm.max", "symmetric about neutral"),
    ("neutral: 1500", "neutral: 2000", "ardusub.pwm.neutral", "min < neutral < max"),
    ("throttle: [0.0, 0.0, 182.70, 0.0, 0.0, 0.0]", "throttle: [129.188, 0.0, 0.0, 0.0, -10.981, 0.0]",
     "ardusub.full_stick", "not independent"),
    ("[throttle, roll, pitch]]", "[throttle, roll, pitch, yaw]]", "ardusub.mixer_groups[1][3]", "in two groups"),
    ("[throttle, roll, pitch]]", "[throttle, roll, heave]]", "ardusub.mixer_groups[1][2]", "unknown axis 'heave'"),
    ("    - {output: 8, sense: -1, mix: {throttle: -1, roll: -1, pitch: 1}}\n", "", "ardusub.motors",
     "one entry {output, sense, mix} per thruster (8)"),
    ("{output: 8, sense: -1,", "{output: 8, sense: 2,", "ardusub.motors[7].sense", "expected 1 or -1"),
    ("{output: 8, sense: -1,", "{output: 7, sense: -1,", "ardusub.motors[7].output", "drives thruster 7"),
    ("{output: 8, sense: -1, mix: {throttle: -1,", "{output: 8, sense: -1, mix: {throttle: -2,",
     "ardusub.motors[7].mix.throttle", "in [-1, 1]"),
    ("{output: 8, sense: -1, mix: {throttle: -1,", "{output: 8, sense: 1, mix: {throttle: -1,",
     "ardusub.full_stick.throttle", "full stick on throttle gives"),
    ("forward:  [129.188,", "forward:  [120.0,", "ardusub.full_stick.forward", "not [120.0,"),
    ("[80, 3.91]", "[80, 0.5]", "ardusub.thruster_curve.forward[2][1]", "not below the point before"),
    ("[360, 35.85], [400, 39.91]]", "[360, 35.85]]", "ardusub.thruster_curve.reverse", "must end at full output"),
    ("deadband: 28", "deadband: 400", "ardusub.thruster_curve.deadband", "below full output"),
    ("deadband: 28", "deadband: 28\n    expo: 0.5", "ardusub.thruster_curve.expo", "unknown field"),
])
def test_bad_ardusub_blocks_name_file_and_field(tmp_path: Path, old: str, new: str, field: str, fragment: str) -> None:
    assert SHIPPED.count(old) == 1, old
    f = tmp_path / "rov.yaml"
    f.write_text(SHIPPED.replace(old, new))
    with pytest.raises(SpacevalError) as e:
        load_platform(f)
    msg = str(e.value)
    assert str(f) in msg and f"field {field}" in msg and fragment in msg, msg
    assert "\n" not in msg


def test_a_bad_platform_file_is_one_line_on_the_command_line(tmp_path: Path, capsys) -> None:
    f = tmp_path / "rov.yaml"
    f.write_text(SHIPPED.replace("{output: 3, sense: -1,", "{output: 3, sense: 0,"))
    assert main(["platform", "show", str(f)]) == 2
    err = capsys.readouterr().err.strip()
    assert "ardusub.motors[2].sense" in err and "\n" not in err and "Traceback" not in err


@pytest.mark.parametrize("args,fragment", [
    (["--robot", "ardusub:x"], "expected udpin|udpout|udp|tcp|tcpin:HOST:PORT"),
    (["--robot", "ardusub:udpin:127.0.0.1"], "expected udpin|udpout"),
    (["--robot", "ardusub:udpin:127.0.0.1:port"], "the port 'port' is not a number"),
    (["--robot", "ardusub:tcp:127.0.0.1:70000"], "the port must be in [1, 65535]"),
    (["--robot", "ardusub:serial:/dev/ttyACM0"], "expected udpin|udpout"),
    (["--robot", "mavros:/x"], "expected px4:NAMESPACE (e.g. px4:itrl_rov_1) or ardusub:CONNECTION"),
    (["--robot", "ardusub:udpin:127.0.0.1:14550", "--mavlink-sysid", "0"], "must be a whole number in [1, 255]"),
])
def test_fly_refuses_bad_connections_on_one_line(tmp_path: Path, capsys, args: list[str], fragment: str) -> None:
    rc = main(["fly", str(SMALL), "--plan", str(tmp_path / "no-plan"), "-o", str(tmp_path / "x"), *args])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and fragment in err and "\n" not in err and "Traceback" not in err, err


def test_the_sample_tag_wraps_a_mocaps_unix_time_into_int32() -> None:
    from spaceval.bridge.mavlink_io import tag_value

    assert tag_value(5_000_000) == 5_000 and tag_value(0) == 0
    unix_us = 1_798_194_981_971_256  # ATT_POS_MOCAP from a mocap PC stamping UNIX time: its ms overflow int32
    v = tag_value(unix_us)
    assert -2**31 <= v < 2**31 and (v - unix_us // 1000) % 2**32 == 0


def test_a_silent_heartbeat_takes_the_vehicle_out_of_control_whatever_the_pose_does() -> None:
    """With the pose from the mocap, poses keep coming when the vehicle's link is gone: fly counts the vehicle as
    out of control (the supervisor's ``vehicle`` trip) once its heartbeat has been silent for 3 s."""
    from pymavlink import mavutil

    from spaceval.bridge.mavlink_link import HEARTBEAT_LOST_S, MavlinkLink
    from spaceval.bridge.mavlink_pose import parse_pose_source

    port = _free_port()
    link = MavlinkLink(f"udpin:127.0.0.1:{port}", ROV, pose=parse_pose_source("att_pos_mocap"))
    vehicle = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=1, source_component=1)
    try:
        deadline = time.monotonic() + 10
        while link.poll_status() is None and time.monotonic() < deadline:
            vehicle.mav.heartbeat_send(12, 3, 128 | 1, 19, 4)  # a submarine, ArduPilot, armed, MANUAL
            time.sleep(0.02)
        assert link.in_control and link.heartbeat_age_s < 1
        link._vehicle_hb -= HEARTBEAT_LOST_S + 0.1  # 3.1 s later, without a heartbeat
        assert not link.in_control
        assert link.control_state().startswith("no heartbeat for 3.1 s"), link.control_state()
    finally:
        vehicle.close()
        link.close()


@pytest.mark.parametrize("serve,fragment", [
    ("mavlink:udpout:127.0.0.1", "expected udpin|udpout"),
    ("mavlink:udpout:127.0.0.1:0", "the port must be in [1, 65535]"),
    ("ardusub:udpout:127.0.0.1:14550", "expected px4:NAMESPACE (e.g. px4:rov) or mavlink:CONNECTION"),
])
def test_sil_refuses_bad_connections_on_one_line(tmp_path: Path, capsys, serve: str, fragment: str) -> None:
    rc = main(["sil", str(SMALL), "--plan", str(tmp_path / "no-plan"), "--serve", serve])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and fragment in err and "\n" not in err and "Traceback" not in err, err


def test_an_address_in_use_is_one_line() -> None:
    from spaceval.bridge.mavlink_io import connect

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        with pytest.raises(SpacevalError, match=f"--robot: cannot open udpin:127.0.0.1:{port}: .*in use"):
            connect(f"udpin:127.0.0.1:{port}", 255, 190, "--robot")


# --- on the wire: spaceval sil and spaceval fly over MAVLink on 127.0.0.1 -------------------------------------------
#: the processes this module started (killed after each test if still running: never by name)
_STARTED: list[subprocess.Popen] = []


@pytest.fixture(autouse=True)
def _no_stray_processes():
    yield
    while _STARTED:
        proc = _STARTED.pop()
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)
        for f in (proc.stdout, proc.stderr):
            if f is not None:
                f.close()


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def plan(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("plans") / "small"
    assert main(["plan", str(SMALL), "-o", str(d), "--quiet"]) == 0
    assert main(["map", str(d), "--quiet"]) == 0
    return d


def _domain() -> int:
    return int(np.random.default_rng().integers(1, 230))


def _source_args(source: str | None, domain: int) -> list[str]:
    if source is None:
        return []
    return ["--pose-source", source, *(["--loopback", "--domain", str(domain)] if source.startswith("dds:") else [])]


def _sil(plan: Path, connection: str, *extra: str, record: Path | None = None, source: str | None = None,
         domain: int = 0) -> subprocess.Popen:
    args = [SPACEVAL, "sil", str(SMALL), "--plan", str(plan), "--serve", f"mavlink:{connection}", "--json", *extra,
            *_source_args(source, domain)]
    if record is not None:
        args += ["--record", str(record)]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _STARTED.append(proc)
    return proc


def _fly_args(plan: Path, connection: str, out: Path, *extra: str, source: str | None = None,
              domain: int = 0) -> list[str]:
    return ["fly", str(SMALL), "--plan", str(plan), "--robot", f"ardusub:{connection}", "--arm", "--start", "now",
            "-o", str(out), "--json", "--no-compile", "--no-figures", *extra, *_source_args(source, domain)]


@dataclass
class Flight:
    """A lockstep run of fly against sil: fly's summary, sil's, the served truth and fly's output directory."""

    summary: dict
    served: dict
    truth: Path
    out: Path


def _fly_lockstep(plan: Path, d: Path, source: str | None = None) -> Flight:
    port, domain = _free_port(), _domain()
    truth = d / "truth.npz"
    sil = _sil(plan, f"udpout:127.0.0.1:{port}", "--lockstep", record=truth, source=source, domain=domain)
    out = d / "fly"
    try:
        rc = main(_fly_args(plan, f"udpin:127.0.0.1:{port}", out, source=source, domain=domain))
        so, se = sil.communicate(timeout=60)
    finally:
        sil.kill()
    assert rc == 0, (out / "summary.json").read_text()
    s = json.loads((out / "summary.json").read_text())
    assert s["stopped"] is None and [e["cause"] for e in s["supervisor_events"]] == ["end"]
    served = json.loads(so)
    assert served["end"] == "duration" and [e["event"] for e in served["events"]] == ["armed"], se
    return Flight(s, served, truth, out)


@pytest.fixture(scope="module")
def default_flight(plan: Path, tmp_path_factory) -> Flight:
    """fly against sil in lockstep with the default pose source (ArduSub's LOCAL_POSITION_NED + ATTITUDE_QUATERNION)."""
    return _fly_lockstep(plan, tmp_path_factory.mktemp("default-flight"))


class Relay:
    """The test's listener on the wire: fly (udpin on ``fly_port``) ↔ relay ↔ sil (udpout to ``sil_port``), every
    datagram forwarded and decoded with pymavlink's own parser, with its arrival time (time.monotonic). ``poses``:
    the sil's messages of ``pose_kinds`` forwarded; with ``drop_poses`` set, those are no longer forwarded (the rest
    of each datagram is: the vehicle stays alive, only its pose stops)."""

    def __init__(self, pose_kinds: tuple[str, ...] = ("LOCAL_POSITION_NED",)) -> None:
        from pymavlink.dialects.v20 import ardupilotmega as mav2

        self.pose_kinds = frozenset(pose_kinds)
        self.drop_poses = False

        self.from_sil = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.from_sil.bind(("127.0.0.1", 0))
        self.sil_port = self.from_sil.getsockname()[1]
        self.to_fly = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.to_fly.bind(("127.0.0.1", 0))
        self.fly_port = _free_port()
        self.sil_addr = None
        self.parsers = {"sil": mav2.MAVLink(None), "fly": mav2.MAVLink(None)}
        for p in self.parsers.values():
            p.robust_parsing = True
        ch = A.channel_order(ROV)
        self.channels = ch
        self.overrides: list[tuple[float, list[int]]] = []  # fly's RC overrides: the six motion channels
        self.tagged = 0
        self.poses: list[tuple[float, float]] = []  # sil's pose messages forwarded: (arrival, y ENU = x NED)
        self._stop = False
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _decode(self, who: str, data: bytes, now: float, drop: bool = False) -> bytes:
        """Record what ``data`` holds; the bytes to forward (without the poses if ``drop``)."""
        msgs = self.parsers[who].parse_buffer(data) or []
        kept = [m for m in msgs if not (drop and m.get_type() in self.pose_kinds)]
        for msg in kept:
            kind = msg.get_type()
            if who == "fly" and kind == "RC_CHANNELS_OVERRIDE":
                self.overrides.append((now, [getattr(msg, f"chan{c}_raw") for c in self.channels]))
            elif who == "fly" and kind == "NAMED_VALUE_INT":
                self.tagged += 1
            elif who == "sil" and kind in self.pose_kinds and kind != "ATTITUDE_QUATERNION":
                self.poses.append((now, float(msg.x)))
        return data if len(kept) == len(msgs) else b"".join(bytes(m.get_msgbuf()) for m in kept)

    def _loop(self) -> None:
        while not self._stop:
            ready, _, _ = select.select([self.from_sil, self.to_fly], [], [], 0.05)
            for sock in ready:
                try:
                    data, addr = sock.recvfrom(65535)
                except OSError:  # the sil is gone: its port refuses what was forwarded
                    continue
                now = time.monotonic()
                if sock is self.from_sil:
                    self.sil_addr = addr
                    drop = self.drop_poses
                    if not drop:  # forwarded first, decoded after: the relay adds no parsing delay
                        self.to_fly.sendto(data, ("127.0.0.1", self.fly_port))
                        self._decode("sil", data, now)
                    elif data := self._decode("sil", data, now, drop=True):
                        self.to_fly.sendto(data, ("127.0.0.1", self.fly_port))
                else:
                    if self.sil_addr is not None:
                        try:
                            self.from_sil.sendto(data, self.sil_addr)
                        except OSError:
                            pass  # the sil is gone; the datagram is still recorded
                    self._decode("fly", data, now)

    def neutral_after(self, t: float) -> float | None:
        """The arrival of fly's first all-neutral override after ``t``."""
        return next((w for w, v in self.overrides if w > t and v == [1500] * 6), None)

    def close(self) -> None:
        self._stop = True
        self.thread.join(2)
        self.from_sil.close()
        self.to_fly.close()


def test_the_sil_speaks_ardusub_to_a_plain_pymavlink_client(plan: Path) -> None:
    """A lab's own controller, written with pymavlink alone: heartbeat, modes, arming with COMMAND_ACK, overrides
    from the ground station's system only, the wrench they give, and the pilot-input failsafe."""
    from pymavlink import mavutil

    port = _free_port()
    truth = Path(plan.parent / "client-truth.npz")
    sil = _sil(plan, f"udpin:127.0.0.1:{port}", "--failsafe", "0.5", "--duration", "30", record=truth)
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=255, source_component=190)
    other = mavutil.mavlink_connection(f"udpout:127.0.0.1:{port}", source_system=7, source_component=1)
    m = gcs.mav
    try:
        hb = None
        deadline = time.monotonic() + 30
        while hb is None and time.monotonic() < deadline:
            gcs.mav.heartbeat_send(6, 8, 0, 0, 4)
            hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
        assert hb is not None and hb.type == 12 and hb.autopilot == 3 and hb.custom_mode == 19  # sub, ArduPilot, MANUAL
        assert not hb.base_mode & 128  # disarmed

        def command(cmd: int, *p: float) -> int:
            m.command_long_send(1, 1, cmd, 0, *p, *[0.0] * (7 - len(p)))
            ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
            assert ack is not None and ack.command == cmd
            return ack.result

        assert command(176, 1, 0) == 3  # DO_SET_MODE STABILIZE: MAV_RESULT_UNSUPPORTED
        assert command(176, 1, 19) == 0  # MANUAL: accepted
        assert command(400, 1) == 0  # armed
        t_end = time.monotonic() + 1.0
        while time.monotonic() < t_end:  # forward 1700 µs from the ground station, 1900 from another system
            m.rc_channels_override_send(1, 1, 1500, 1500, 1500, 1500, 1700, 1500, 65535, 65535)
            other.mav.rc_channels_override_send(1, 1, 1500, 1500, 1500, 1500, 1900, 1500, 65535, 65535)
            time.sleep(0.05)
        armed = True
        deadline = time.monotonic() + 5  # no more overrides: the failsafe disarms within 0.5 s (+ a heartbeat)
        while armed and time.monotonic() < deadline:
            hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1.5)
            armed = hb is not None and bool(hb.base_mode & 128)
        assert not armed
    finally:
        sil.send_signal(signal.SIGINT)
        so, se = sil.communicate(timeout=30)
        gcs.close()
        other.close()
    s = json.loads(so)
    events = [e["event"] for e in s["events"]]
    assert events[:4] == ["mode denied", "armed", "override ignored", "failsafe"], s["events"]
    assert "system 7" in s["events"][2]["detail"] and s["end"] == "signal"
    z = np.load(truth)
    u = z["u"]
    moving = u[np.abs(u[:, 0]) > 0]
    expect = A.rc_to_wrench(ROV, np.array([1700.0, 1500, 1500, 1500, 1500, 1500]))  # forward 1700 µs: not 1900
    assert len(moving) > 50 and np.allclose(moving, expect)
    t_fail = s["events"][3]["t"]
    assert np.all(u[z["t"] > t_fail + 0.011] == 0)  # disarmed: thrusters off


def test_fly_against_sil_in_lockstep_is_the_in_process_run(plan: Path, default_flight: Flight, tmp_path: Path) -> None:
    """Lockstep over MAVLink adds nothing beyond the RC normalisation and float32: the served truth follows an
    in-process run whose plant gets each command through the override (wrench_to_rc, whole µs, rc_to_wrench) and
    whose pose goes through the wire's float32 to 1 cm. Not to rounding: a command within 1e-15 of a whole µs (or of
    the inverse's choice of start) rounds the other way and the two runs part by up to a few mm. The verdict
    equals the plain in-process run's (the wrench applied as commanded) and δ is within 0.01 of it (printed);
    judge reads the recording back to the same δ and ρ, and the tlog holds every override."""
    import dataclasses

    from spaceval.bridge.live import flight_scenario
    from spaceval.mission import load_mission
    from spaceval.models.frames import state_from_ned, state_to_ned
    from spaceval.sim.registry import make_plant
    from spaceval.sim.runner import run
    from spaceval.validation.judge import judge
    from spaceval.validation.pipeline import ValidateOptions, load_prepared
    from spaceval.validation.scenario import fly, prepare_flight

    s, served, truth, out = default_flight.summary, default_flight.served, default_flight.truth, default_flight.out
    assert s["link"]["pose"].startswith("LOCAL_POSITION_NED + ATTITUDE_QUATERNION on udpin:127.0.0.1:")
    assert not (out / "index.html").exists()  # --no-figures
    prep = load_prepared(plan, load_mission(SMALL), ValidateOptions(compiled=False))
    sc = flight_scenario(prep, "underwater", 0, compiled=False)

    def wire(x: np.ndarray) -> np.ndarray:  # NED/FRD in float32 and back, as LOCAL_POSITION_NED + ATTITUDE_QUATERNION
        return state_from_ned(*(np.float32(a).astype(float) for a in state_to_ned(x)))

    class ThroughTheOverride:  # the simulated plant as fly sees it over MAVLink
        def __init__(self, plant):
            self.plant = plant

        def __getattr__(self, name):
            return getattr(self.plant, name)

        def measure(self):
            m = self.plant.measure()
            x = wire(m.x)
            return dataclasses.replace(m, p=x[0:3], q=x[3:7], nu=x[7:13])

        def advance(self, u, n):
            pwm = np.rint(A.wrench_to_rc(sc.platform, np.asarray(u, float)))
            blk = self.plant.advance(A.rc_to_wrench(sc.platform, pwm), n)
            return dataclasses.replace(blk, x_meas=np.array([wire(x) for x in blk.x_meas]))

    fl = prepare_flight(sc)
    rlog = fl.finish(run(ThroughTheOverride(make_plant(sc.plant, sc.platform)), fl.controller, fl.estimators,
                         **fl.run_kwargs()), None, (0.0, 0.0))
    z = np.load(truth)
    xt = z["x_true"][z["t"] >= sc.preroll_s - 1e-9]
    assert xt.shape == rlog.plant["x_true"].shape
    apart = float(np.max(np.abs(xt[:, 0:3] - rlog.plant["x_true"][:, 0:3])))
    plain = fly(sc)
    plain.plant.data["x_true"] = plain.plant["x_meas"]  # judged on the measured pose, as the live run is
    v = judge(sc, plain)
    uw = s["underwater"]
    print(f"ArduSub lockstep: {uw['verdict']} δ {uw['delta']:.5f} ρ {uw['robustness']:.5f}; in process, the wrench "
          f"as commanded: {v.verdict} δ {v.delta:.5f} ρ {v.robustness:.5f}; the served path {apart * 1e3:.2f} mm "
          "from the in-process one through the override")
    assert apart < 0.01
    assert uw["verdict"] == v.verdict and abs(uw["delta"] - v.delta) < 0.01
    # the recording: judge reads it like any bag
    judged = tmp_path / "judged"
    assert main(["judge", str(out / "recording.mcap"), "--plan", str(plan), "-o", str(judged), "--pose-topic",
                 "/ardusub/odometry", "--wrench-topic", "/ardusub/wrench", "--start-topic", "/spaceval/mission_start",
                 "--no-figures", "--no-align-clocks", "--json"]) == 0
    j = json.loads((judged / "summary.json").read_text())["underwater"]
    assert abs(j["delta"] - uw["delta"]) < 1e-6 and abs(j["robustness"] - uw["robustness"]) < 1e-6
    # judging a recording also checks the EKF's consistency: this fast mission's mean NIS (≈ 19, in process too)
    # is above the χ²(6) band (≈ 9) but not far above it (4×), so the verdict read back is the live run's
    nis = j["coverage"]["nis"]
    assert nis["consistent"] and nis["band"] < nis["mean"] < nis["bound"], nis
    assert j["verdict"] == uw["verdict"], (j["verdict"], j["reason"])
    from pymavlink import mavutil

    tlog = mavutil.mavlink_connection(str(out / "mavlink.tlog"))
    kinds: dict[str, int] = {}
    marks, last_tag = [], None
    while (msg := tlog.recv_match()) is not None:
        kinds[msg.get_type()] = kinds.get(msg.get_type(), 0) + 1
        if msg.get_type() == "NAMED_VALUE_INT":
            last_tag = msg.value
        elif msg.get_type() == "STATUSTEXT" and msg.get_srcSystem() == 255:
            marks.append((msg.text, last_tag))
    tlog.close()
    assert kinds["NAMED_VALUE_INT"] == s["link"]["setpoints"] and kinds["RC_CHANNELS_OVERRIDE"] > kinds["NAMED_VALUE_INT"]
    # the mission start in the tlog: one STATUSTEXT from fly, with the command answering the pose at its stamp
    assert marks == [("spaceval: mission start", round(s["link"]["mission_start_s"] * 1e3))], marks
    assert kinds["LOCAL_POSITION_NED"] >= served["ticks"] - 10 and kinds["HEARTBEAT"] >= 2


def test_a_real_time_flight_judges_back_from_its_tlog(plan: Path, tmp_path: Path) -> None:
    """Real time (a tlog's overrides carry no stamp: their receive times are their times, on the pose clock only in
    real time): fly marks the mission start in the tlog (a STATUSTEXT from system 255) and records past the
    mission's end (the sil goes on for a second); judge reads the tlog (LOCAL_POSITION_NED + ATTITUDE_QUATERNION,
    RC_CHANNELS_OVERRIDE, --start-topic STATUSTEXT.255) to the live verdict, δ within 0.01, fly's releases after the
    mission included (the command stream ends there); the MCAP recording too, with the default clock alignment."""
    port = _free_port()
    sil = _sil(plan, f"udpout:127.0.0.1:{port}")
    out = tmp_path / "fly"
    try:
        assert main(_fly_args(plan, f"udpin:127.0.0.1:{port}", out)) == 0
        so, _ = sil.communicate(timeout=60)
    finally:
        sil.kill()
    uw = json.loads((out / "summary.json").read_text())["underwater"]
    judged = tmp_path / "judged"
    assert main(["judge", str(out / "mavlink.tlog"), "--plan", str(plan), "-o", str(judged), "--pose-topic",
                 "LOCAL_POSITION_NED", "--start-topic", "STATUSTEXT.255", "--no-figures", "--json"]) == 0
    j = json.loads((judged / "summary.json").read_text())["underwater"]
    print(f"real time: live {uw['verdict']} δ {uw['delta']:.5f}; from the tlog {j['verdict']} δ {j['delta']:.5f}")
    assert j["verdict"] == uw["verdict"] and abs(j["delta"] - uw["delta"]) < 0.01, (j["verdict"], j["reason"])
    # the MCAP recording with the judge's default clock alignment (its mission-start marker on the poses' clock
    # offset: stamped with the file's first receive time it was moved to the first pose, a false FAIL)
    judged = tmp_path / "judged_mcap"
    assert main(["judge", str(out / "recording.mcap"), "--plan", str(plan), "-o", str(judged), "--pose-topic",
                 "/ardusub/odometry", "--wrench-topic", "/ardusub/wrench", "--start-topic", "/spaceval/mission_start",
                 "--no-figures", "--json"]) == 0
    m = json.loads((judged / "summary.json").read_text())["underwater"]
    assert m["verdict"] == uw["verdict"] and abs(m["delta"] - uw["delta"]) < 0.01, (m["verdict"], m["reason"])


def _flying(relay: Relay, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while relay.tagged < 40 and time.monotonic() < deadline:  # 2 s of the controller's overrides at 20 Hz
        time.sleep(0.01)
    assert relay.tagged >= 40, "fly never flew"


def _released_after_neutral(relay: Relay, t_neutral: float) -> None:
    """After the neutral overrides, the channels are given back (0 on channels 1-8), and nothing moves again."""
    after = [v for w, v in relay.overrides if w >= t_neutral]
    assert after[-1] == [0] * 6
    first_release = after.index([0] * 6)
    assert all(v == [1500] * 6 for v in after[:first_release])


@pytest.mark.parametrize("source", OTHER_SOURCES)
def test_each_pose_source_flies_to_the_default_sources_verdict(plan: Path, default_flight: Flight, tmp_path: Path,
                                                               source: str) -> None:
    """The sil sends only the source's messages (or only VehicleOdometry on DDS), fly reads only them: the same
    verdict as the default source, δ within 0.01 and the served path within 1 cm (the twist of ATT_POS_MOCAP and
    VISION_POSITION_ESTIMATE is fly's differentiation of the poses, the sensor's own elsewhere: at most a whole-µs
    rounding apart)."""
    f = _fly_lockstep(plan, tmp_path, source)
    assert f.served["pose_source"] == source
    uw, ref = f.summary["underwater"], default_flight.summary["underwater"]
    xt, xt_ref = np.load(f.truth)["x_true"], np.load(default_flight.truth)["x_true"]
    n = min(len(xt), len(xt_ref))
    apart = float(np.max(np.abs(xt[:n, 0:3] - xt_ref[:n, 0:3])))
    print(f"{source}: {uw['verdict']} δ {uw['delta']:.5f} (default source {ref['verdict']} δ {ref['delta']:.5f}); "
          f"served path {apart * 1e3:.2f} mm from the default source's; pose {f.summary['link']['pose']}")
    assert uw["verdict"] == ref["verdict"] and abs(uw["delta"] - ref["delta"]) < 0.01
    assert abs(len(xt) - len(xt_ref)) <= 1 and apart < 0.01
    name = {"att_pos_mocap": "ATT_POS_MOCAP on", "vision_position_estimate": "VISION_POSITION_ESTIMATE on",
            "odometry": "ODOMETRY on", DDS_POSE: "VehicleOdometry on DDS /svtest/"}[source]
    assert f.summary["link"]["pose"].startswith(name), f.summary["link"]["pose"]


class DdsListener:
    """The test's own reader of the DDS pose (best effort, volatile): each sample's arrival (time.monotonic)."""

    def __init__(self, domain: int, topic: str) -> None:
        from spaceval.bridge.dds import Participant, Waiter

        self.dp = Participant(domain)
        self.reader = self.dp.reader("rt" + topic, "VehicleOdometry", "px4_in")
        self.waiter = Waiter(self.dp, [self.reader])
        self.arrivals: list[float] = []
        self._stop = False
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self) -> None:
        from spaceval.bridge.dds import take_all

        while not self._stop:
            self.waiter.wait(0.02)
            got = take_all(self.reader)
            if got:
                self.arrivals.extend([time.monotonic()] * len(got))

    def close(self) -> None:
        self._stop = True
        self.thread.join(2)
        self.dp.close()


@pytest.mark.parametrize("source", OTHER_SOURCES)
def test_a_stale_pose_on_each_source_makes_the_overrides_neutral_within_0_3_s(plan: Path, tmp_path: Path,
                                                                              source: str) -> None:
    """Flying in lockstep, the pose stops: on MAVLink the relay stops forwarding the source's messages (the
    vehicle's heartbeat goes on: only the pose is stale); over DDS the sil is killed (the test's own DDS reader
    times the last pose). From the last pose to fly's neutral overrides on the wire, then released."""
    relay = Relay(POSE_MESSAGES[source])
    domain = _domain()
    listener = DdsListener(domain, DDS_POSE[4:]) if source == DDS_POSE else None
    sil = _sil(plan, f"udpout:127.0.0.1:{relay.sil_port}", "--lockstep", source=source, domain=domain)
    out = tmp_path / "fly"
    stopped: list[float] = []

    def stop_the_pose_when_flying() -> None:
        _flying(relay)
        stopped.append(time.monotonic())
        if listener is not None:
            sil.kill()
        else:
            relay.drop_poses = True

    th = threading.Thread(target=stop_the_pose_when_flying, daemon=True)
    th.start()
    try:
        rc = main(_fly_args(plan, f"udpin:127.0.0.1:{relay.fly_port}", out, source=source, domain=domain))
    finally:
        sil.kill()
        th.join(5)
        time.sleep(0.2)
        relay.close()
        if listener is not None:
            listener.close()
    assert rc == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["stopped"]["cause"] == "stale" and s["verdict"] == "ABORTED", s["stopped"]
    last_pose = max(listener.arrivals) if listener is not None else max(w for w, _ in relay.poses)
    t_n = relay.neutral_after(last_pose)
    print(f"stale {source}: neutral overrides {(t_n - last_pose) * 1e3:.0f} ms after the last pose")
    assert t_n is not None and t_n - last_pose < 0.3 and last_pose < stopped[0] + 0.05
    assert source in s["stopped"]["detail"] or "no pose for 0.2 s" in s["stopped"]["detail"]
    _released_after_neutral(relay, t_n)


def test_a_stale_pose_makes_the_overrides_neutral_within_0_3_s(plan: Path, tmp_path: Path) -> None:
    """The vehicle is gone (the sil killed, in lockstep): from its last pose on the wire to fly's neutral overrides."""
    relay = Relay()
    sil = _sil(plan, f"udpout:127.0.0.1:{relay.sil_port}", "--lockstep")
    out = tmp_path / "fly"
    killed: list[float] = []

    def kill_when_flying() -> None:
        _flying(relay)
        killed.append(time.monotonic())
        sil.kill()

    th = threading.Thread(target=kill_when_flying, daemon=True)
    th.start()
    try:
        rc = main(_fly_args(plan, f"udpin:127.0.0.1:{relay.fly_port}", out))
    finally:
        sil.kill()
        th.join(5)
        time.sleep(0.2)
        relay.close()
    assert rc == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["stopped"]["cause"] == "stale" and s["verdict"] == "ABORTED"
    last_pose = max(w for w, _ in relay.poses)
    t_n = relay.neutral_after(last_pose)
    print(f"stale: neutral overrides {(t_n - last_pose) * 1e3:.0f} ms after the last pose on the wire")
    assert t_n is not None and t_n - last_pose < 0.3 and last_pose < killed[0] + 0.05
    _released_after_neutral(relay, t_n)


def test_leaving_the_geofence_makes_the_overrides_neutral_within_0_3_s(plan: Path, tmp_path: Path) -> None:
    """A 150 N push along +y carries the robot out of the workspace (y ≤ 1 m, margin 0.2 m): from the first pose
    beyond y = 1.2 m on the wire (decoded by the relay: y ENU = x NED) to fly's neutral overrides."""
    relay = Relay()
    sil = _sil(plan, f"udpout:127.0.0.1:{relay.sil_port}", "--lockstep", "--push", "0,150,0")
    out = tmp_path / "fly"
    try:
        rc = main(_fly_args(plan, f"udpin:127.0.0.1:{relay.fly_port}", out, "--geofence-margin", "0.2"))
    finally:
        sil.kill()
        time.sleep(0.2)
        relay.close()
    assert rc == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["stopped"]["cause"] == "geofence" and "y = " in s["stopped"]["detail"], s["stopped"]
    t_out = next(w for w, y in relay.poses if y > 1.2)
    t_n = relay.neutral_after(t_out)
    print(f"geofence: neutral overrides {(t_n - t_out) * 1e3:.0f} ms after the first pose outside on the wire")
    assert t_n is not None and t_n - t_out < 0.3
    _released_after_neutral(relay, t_n)


def test_ctrl_c_makes_the_overrides_neutral_within_0_3_s(plan: Path, tmp_path: Path) -> None:
    relay = Relay()
    sil = _sil(plan, f"udpout:127.0.0.1:{relay.sil_port}", "--lockstep")
    out = tmp_path / "fly"
    fly = subprocess.Popen([SPACEVAL, *_fly_args(plan, f"udpin:127.0.0.1:{relay.fly_port}", out)],
                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _STARTED.append(fly)
    try:
        _flying(relay)
        t_sig = time.monotonic()
        fly.send_signal(signal.SIGINT)
        so, se = fly.communicate(timeout=60)
    finally:
        fly.kill()
        sil.kill()
        time.sleep(0.2)
        relay.close()
    s = json.loads((out / "summary.json").read_text())
    assert s["stopped"]["cause"] == "signal", se
    t_n = relay.neutral_after(t_sig)
    print(f"Ctrl-C: neutral overrides {(t_n - t_sig) * 1e3:.0f} ms after SIGINT")
    assert t_n is not None and t_n - t_sig < 0.3
    _released_after_neutral(relay, t_n)


def test_without_arm_fly_waits_for_the_operator_and_says_what_the_vehicle_answered(plan: Path, tmp_path: Path) -> None:
    """fly never arms by itself: without --arm it waits for the operator (here --wait 2 s), streaming neutral
    overrides, and the stop names the vehicle's state and its answers (the pose's message interval accepted)."""
    relay = Relay()
    sil = _sil(plan, f"udpout:127.0.0.1:{relay.sil_port}")
    out = tmp_path / "fly"
    args = [a for a in _fly_args(plan, f"udpin:127.0.0.1:{relay.fly_port}", out, "--wait", "2") if a != "--arm"]
    try:
        deadline = time.monotonic() + 60
        while not relay.poses and time.monotonic() < deadline:  # the sil serves (its start is not fly's 2 s)
            time.sleep(0.05)
        rc = main(args)
    finally:
        sil.kill()
        time.sleep(0.2)
        relay.close()
    s = json.loads((out / "summary.json").read_text())
    assert rc == 1 and s["verdict"] == "ABORTED" and s["stopped"]["cause"] == "error"
    detail = s["stopped"]["detail"]
    assert "waited 2 s for the vehicle armed and in MANUAL" in detail, detail
    assert "disarmed, custom mode 19; message interval: MAV_RESULT_ACCEPTED" in detail, detail
    assert relay.tagged == 0 and len(relay.overrides) >= 10  # neutral overrides while waiting, then released
    assert all(v == [1500] * 6 for _, v in relay.overrides[:-3]) and relay.overrides[-1][1] == [0] * 6
