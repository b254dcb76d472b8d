"""ArduSub over MAVLink: the RC normalisation against ArduSub's own mixer and a hand computation, the platform
file's ardusub block and its errors, bad connection strings, the SIL vehicle's protocol with the test's own
pymavlink client, and spaceval fly against spaceval sil on 127.0.0.1 (free ports): the in-process verdict, and
every trip of the supervisor making the overrides neutral within 0.3 s, measured on the wire by a relay between
the two that decodes every datagram."""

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
from pathlib import Path

import numpy as np
import pytest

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
    (["--robot", "ardusub:udpin:0.0.0.0"], "expected udpin|udpout"),
    (["--robot", "ardusub:udpin:0.0.0.0:port"], "the port 'port' is not a number"),
    (["--robot", "ardusub:tcp:127.0.0.1:70000"], "the port must be in [1, 65535]"),
    (["--robot", "ardusub:serial:/dev/ttyACM0"], "expected udpin|udpout"),
    (["--robot", "mavros:/x"], "expected px4:NAMESPACE (e.g. px4:itrl_rov_1) or ardusub:CONNECTION"),
    (["--robot", "ardusub:udpin:127.0.0.1:14550", "--mavlink-sysid", "0"], "must be a whole number in [1, 255]"),
])
def test_fly_refuses_bad_connections_on_one_line(tmp_path: Path, capsys, args: list[str], fragment: str) -> None:
    rc = main(["fly", str(SMALL), "--plan", str(tmp_path / "no-plan"), "-o", str(tmp_path / "x"), *args])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and fragment in err and "\n" not in err and "Traceback" not in err, err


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
