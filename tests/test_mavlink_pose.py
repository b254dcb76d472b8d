"""fly's ArduSub pose sources (spaceval.bridge.mavlink_pose) without a vehicle: each MAVLink message read against
hand geometry (NED/FRD written out, not through spaceval's frames), the SIL vehicle's messages read back through
pymavlink's own parser, the derived twist against the judge's batch differentiation, the DDS source on loopback,
what a reader drops and refuses, and the one-line errors of --pose-source. fly ↔ sil with each source:
tests/test_mavlink_bridge.py."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from spaceval.bridge.derived_twist import DerivedTwist
from spaceval.bridge.mavlink_pose import (
    MAVLINK_SOURCES,
    PoseSource,
    make_reader,
    mavlink_pose_messages,
    parse_pose_source,
)
from spaceval.cli import main
from spaceval.errors import SpacevalError
from spaceval.models.quaternion import quat_exp
from spaceval.recordings.series import twist_from_poses

S45 = math.sqrt(0.5)


def _mav(system: int = 1, component: int = 1):
    from pymavlink.dialects.v20 import ardupilotmega as m

    return m.MAVLink(None, srcSystem=system, srcComponent=component)


def _wire(mav, msgs) -> list:
    """The messages packed as on the wire and parsed back by pymavlink's own parser (a fresh one)."""
    from pymavlink.dialects.v20 import ardupilotmega as m

    buf = b"".join(msg.pack(mav) for msg in msgs)
    return m.MAVLink(None).parse_buffer(buf) or []


def _reader(kind: str):
    return make_reader(PoseSource(kind), "test", 0.04, 0.05)


# --- hand geometry: ENU/FLU (1, 2, 3) m, nose along ENU +y, is NED (2, 1, −3) with the nose north (yaw 0) ----------
def test_att_pos_mocap_against_hand_geometry() -> None:
    r = _reader("att_pos_mocap")
    mav = _mav()
    # yaw 0 in NED (nose north = ENU +y): ENU yaw +90°, q = (cos 45°, 0, 0, sin 45°)
    for msg in _wire(mav, [mav.att_pos_mocap_encode(1_000_000, [1, 0, 0, 0], 2.0, 1.0, -3.0)]):
        r.handle(msg, None)
    (stamp, x, _), = r.take()
    assert stamp == 1_000_000
    assert np.allclose(x[0:3], [1, 2, 3]) and np.allclose(x[3:7], [S45, 0, 0, S45])
    assert np.array_equal(x[7:13], np.zeros(6))  # one sample: the derived twist starts at rest


def test_vision_position_estimate_against_hand_geometry() -> None:
    r = _reader("vision_position_estimate")
    mav = _mav()
    # yaw +90° in NED (nose east = ENU +x): ENU yaw 0; then roll +30° (FRD: right side down) = FLU roll +30°
    msgs = [mav.vision_position_estimate_encode(2_000, 0.5, -1.0, 0.25, 0.0, 0.0, math.pi / 2),
            mav.vision_position_estimate_encode(12_000, 0.5, -1.0, 0.25, math.radians(30), 0.0, math.pi / 2)]
    for msg in _wire(mav, msgs):
        r.handle(msg, None)
    (s0, x0, _), (s1, x1, _) = r.take()
    assert (s0, s1) == (2_000, 12_000)
    assert np.allclose(x0[0:3], [-1.0, 0.5, -0.25]) and np.allclose(x0[3:7], [1, 0, 0, 0], atol=1e-7)
    c, s = math.cos(math.radians(15)), math.sin(math.radians(15))
    assert np.allclose(x1[3:7], [c, s, 0, 0], atol=1e-7)
    # 30° of roll in 10 ms, through the low-pass's first step β = 1 − exp(−0.01/0.05): about +x FLU
    beta = 1 - math.exp(-0.2)
    assert np.allclose(x1[10:13], [beta * 2 * s / 0.01, 0, 0], rtol=1e-6)


def test_odometry_against_hand_geometry() -> None:
    r = _reader("odometry")
    mav = _mav()
    # nose north (ENU +y); FRD body velocity 1 m/s forward, 0.5 right, 0.25 down; rates 0.1 roll, 0.2 pitch,
    # 0.3 yaw (nose right): in FLU (1, −0.5, −0.25) and (0.1, −0.2, −0.3)
    msg = mav.odometry_encode(5_000, 20, 12, 2.0, 1.0, -3.0, [1, 0, 0, 0], 1.0, 0.5, 0.25, 0.1, 0.2, 0.3,
                              [math.nan] + [0.0] * 20, [math.nan] + [0.0] * 20, 0, 6, 100)
    for m in _wire(mav, [msg]):
        r.handle(m, None)
    (stamp, x, _), = r.take()
    assert stamp == 5_000 and np.allclose(x[0:3], [1, 2, 3]) and np.allclose(x[3:7], [S45, 0, 0, S45])
    assert np.allclose(x[7:10], [1, -0.5, -0.25]) and np.allclose(x[10:13], [0.1, -0.2, -0.3])


def test_odometry_in_another_frame_is_refused_on_one_line() -> None:
    r = _reader("odometry")
    mav = _mav()
    msg = mav.odometry_encode(5_000, 8, 12, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0, 0, 0, 0, [0.0] * 21, [0.0] * 21)
    with pytest.raises(SpacevalError) as e:
        for m in _wire(mav, [msg]):
            r.handle(m, None)
    text = str(e.value)
    assert "frame_id 8 / child_frame_id 12" in text and "LOCAL_NED" in text and "\n" not in text


def test_local_position_ned_against_hand_geometry_from_the_vehicle_only() -> None:
    r = _reader("local_position_ned")
    vehicle, other = _mav(1), _mav(7)
    # nose north, NED velocity 1 m/s north (= forward), yaw rate 0.5 rad/s (nose right = −z FLU)
    msgs = [vehicle.attitude_quaternion_encode(100, 1, 0, 0, 0, 0, 0, 0.5),
            vehicle.local_position_ned_encode(100, 2.0, 1.0, -3.0, 1.0, 0.0, 0.0)]
    for m in _wire(other, msgs) + _wire(vehicle, msgs):
        r.handle(m, 1)  # the vehicle is system 1: system 7's pair is not read
    (stamp, x, _), = r.take()
    assert stamp == 100_000 and np.allclose(x[0:3], [1, 2, 3]) and np.allclose(x[7:10], [1, 0, 0])
    assert np.allclose(x[10:13], [0, 0, -0.5])
    for m in _wire(vehicle, [vehicle.local_position_ned_encode(200, 0, 0, 0, 0, 0, 0)]):
        r.handle(m, 1)  # 100 ms after its attitude: not paired
    assert r.take() == [] and r.unpaired == 1


# --- the SIL vehicle's messages read back -------------------------------------------------------------------
def _states(n: int, seed: int = 4) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    t = 2.0 + 0.01 * np.arange(n)
    p = np.array([1.5, -0.3, -0.8]) + np.cumsum(rng.normal(0, 3e-3, (n, 3)), 0)
    q = np.array([quat_exp(r) for r in np.array([0.1, -0.2, 2.5]) + np.cumsum(rng.normal(0, 0.01, (n, 3)), 0)])
    q = np.where(q[:, :1] < 0, -q, q)
    nu = rng.normal(0, 0.3, (n, 6))
    return t, np.column_stack([p, q, nu])


@pytest.mark.parametrize("kind", MAVLINK_SOURCES)
def test_what_the_sil_sends_reads_back_in_every_source(kind: str) -> None:
    """The pose to float32; the twist given where the message has one, else the judge's differentiation of the
    poses read (twist_from_poses: the oracle, a batch function written separately)."""
    t, X = _states(40)
    mav = _mav()
    r = _reader(kind)
    for k in range(len(t)):
        for m in _wire(mav, mavlink_pose_messages(kind, mav, t[k], X[k])):
            r.handle(m, 1)
    got = r.take()
    stamps = np.array([s for s, _, _ in got])
    Y = np.array([x for _, x, _ in got])
    scale = 1e3 if kind == "local_position_ned" else 1e6
    assert np.array_equal(stamps, np.round(t * scale).astype(int) * (1000 if scale == 1e3 else 1))
    assert np.allclose(Y[:, 0:3], X[:, 0:3], atol=1e-6)
    assert np.allclose(Y[:, 3:7], X[:, 3:7], atol=1e-6)
    if kind in ("att_pos_mocap", "vision_position_estimate"):
        assert np.allclose(Y[:, 7:13], twist_from_poses(stamps * 1e-6, Y[:, 0:7]), atol=1e-12)
    else:
        assert np.allclose(Y[:, 7:13], X[:, 7:13], atol=2e-6)


def test_repeats_are_dropped_and_a_second_mocap_sender_is_not_read() -> None:
    r = _reader("att_pos_mocap")
    first, second = _mav(1, 197), _mav(2, 1)
    t, X = _states(3)
    for k in (0, 1, 1, 0, 2):  # a waiting lockstep vehicle repeats its pose; an older stamp is history
        for m in _wire(first, mavlink_pose_messages("att_pos_mocap", first, t[k], X[k])):
            r.handle(m, None)
        for m in _wire(second, mavlink_pose_messages("att_pos_mocap", second, t[k] + 1, X[k])):
            r.handle(m, None)
    got = r.take()
    assert [s for s, _, _ in got] == [int(round(v * 1e6)) for v in t]
    assert r.sender == (1, 197) and r.ignored == 5
    for m in _wire(first, [first.att_pos_mocap_encode(9_000_000, [math.nan, 0, 0, 0], 0, 0, 0)]):
        r.handle(m, None)
    assert r.take() == [] and r.dropped == 1
    assert "from system 1 component 197" in r.describe() and "5 from other senders ignored" in r.describe()


# --- the derived twist --------------------------------------------------------------------------------------
def test_the_derived_twist_is_the_judges_differentiation_sample_by_sample() -> None:
    """On even stamps, with a 12-sample dropout and with the window and low-pass of another sensor: the same
    numbers as twist_from_poses on the whole series."""
    t, X = _states(300, seed=9)
    keep = np.ones(300, bool)
    keep[150:162] = False
    for tt, pose, window, tau in ((t, X[:, 0:7], 0.04, 0.05), (t[keep], X[keep, 0:7], 0.04, 0.05),
                                  (t, X[:, 0:7], 0.1, 0.0)):
        d = DerivedTwist(window, tau)
        online = np.array([d.update(a, b) for a, b in zip(tt, pose, strict=True)])
        assert np.allclose(online, twist_from_poses(tt, pose, window, tau), atol=1e-12, rtol=0)


# --- the DDS source -----------------------------------------------------------------------------------------
def test_the_dds_source_reads_the_sils_vehicle_odometry_on_loopback() -> None:
    from spaceval.bridge.dds import Participant, use_loopback
    from spaceval.bridge.mavlink_pose import DdsPoseWriter

    use_loopback()
    domain = int(np.random.default_rng().integers(1, 230))
    source = parse_pose_source("dds:/rov/fmu/in/vehicle_visual_odometry")
    assert source.dds_topic == "rt/rov/fmu/in/vehicle_visual_odometry"
    dp = Participant(domain)
    try:
        r = make_reader(source, "test", 0.04, 0.05, participant=dp)
        w = DdsPoseWriter(dp, source.dds_topic)
        t, X = _states(20)
        got: list = []
        deadline = time.monotonic() + 10
        while len(got) < 5 and time.monotonic() < deadline:  # until the two have matched
            w.write(t[0], X[0])
            r.wait(0.05)
            got += r.take()
        for k in range(1, 20):
            w.write(t[k], X[k])
            w.write(t[k], X[k])  # repeated: dropped
        deadline = time.monotonic() + 5
        while (not got or got[-1][0] < int(round(t[-1] * 1e6))) and time.monotonic() < deadline:
            r.wait(0.05)
            got += r.take()
    finally:
        dp.close()
    stamps = [s for s, _, _ in got]
    assert stamps == sorted(set(stamps)) and stamps[-1] == int(round(t[-1] * 1e6))
    assert len(stamps) == 20  # the first (written until matched) once, then every stamp once
    Y = np.array([x for _, x, _ in got])
    assert np.allclose(Y, X, atol=2e-6)
    assert r.name == "VehicleOdometry on DDS /rov/fmu/in/vehicle_visual_odometry"


# --- errors -------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("text,fragment", [
    ("mocap", "expected local_position_ned (default), att_pos_mocap"),
    ("dds:", "expected dds:TOPIC with a ROS 2 topic"),
    ("dds:/a b", "expected dds:TOPIC"),
    ("odometry:1", "expected local_position_ned"),
])
def test_bad_pose_sources_are_one_line(text: str, fragment: str) -> None:
    with pytest.raises(SpacevalError) as e:
        parse_pose_source(text)
    assert fragment in str(e.value) and "--pose-source" in str(e.value) and "\n" not in str(e.value)
    assert parse_pose_source("ATT_POS_MOCAP").kind == "att_pos_mocap"


@pytest.mark.parametrize("args,fragment", [
    (["fly", "--robot", "ardusub:udpin:127.0.0.1:14550", "--pose-source", "vicon"], "expected local_position_ned"),
    (["fly", "--robot", "px4:rov", "--pose-source", "att_pos_mocap"], "only for ardusub: robots"),
    (["sil", "--serve", "px4:rov", "--pose-source", "odometry"], "only with --serve mavlink:CONNECTION"),
])
def test_the_commands_refuse_bad_pose_sources_on_one_line(tmp_path, capsys, args: list[str], fragment: str) -> None:
    from .conftest import ROOT

    mission = ROOT / "tests" / "data" / "campaign_small.yaml"
    extra = ["-o", str(tmp_path / "out")] if args[0] == "fly" else []
    assert main([args[0], str(mission), "--plan", str(tmp_path / "no-plan"), *args[1:], *extra]) == 2
    err = capsys.readouterr().err.strip()
    assert fragment in err and len(err.splitlines()) == 1 and "Traceback" not in err, err
