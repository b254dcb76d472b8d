"""spaceval fly against spaceval sil over DDS (loopback only, a random domain per test): the same run as in
process, and every way out of a live run sends zero setpoints first."""

from __future__ import annotations

import json
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from spaceval.bridge import px4_msgs as P
from spaceval.bridge.dds import Participant, take_all, use_loopback
from spaceval.bridge.supervisor import SafetyStop, Supervisor, SupervisorSettings
from spaceval.cli import main

from .conftest import ROOT

SMALL = ROOT / "tests" / "data" / "campaign_small.yaml"
PLANAR = ROOT / "missions" / "planar.yaml"
SPACEVAL = str(Path(sys.executable).with_name("spaceval"))

use_loopback()  # this process's participants (the listeners, fly in process) stay on lo


def _domain() -> int:
    return int(np.random.default_rng().integers(1, 230))


@pytest.fixture(scope="module")
def plans(tmp_path_factory) -> dict[str, Path]:
    out = {}
    for name, mission in (("small", SMALL), ("planar", PLANAR)):
        d = tmp_path_factory.mktemp("plans") / name
        assert main(["plan", str(mission), "-o", str(d), "--quiet"]) == 0
        assert main(["map", str(d), "--quiet"]) == 0
        out[name] = d
    return out


def _sil(mission: Path, plan: Path, domain: int, *extra: str, record: Path | None = None) -> subprocess.Popen:
    args = [SPACEVAL, "sil", str(mission), "--plan", str(plan), "--serve", "px4:rov", "--loopback", "--domain",
            str(domain), "--json", *extra]
    if record is not None:
        args += ["--record", str(record)]
    proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _STARTED.append(proc)
    return proc


#: the sil processes this module started (killed after each test if still running: never by name)
_STARTED: list[subprocess.Popen] = []


def _fly_args(mission: Path, plan: Path, domain: int, out: Path, *extra: str) -> list[str]:
    return ["fly", str(mission), "--plan", str(plan), "--robot", "px4:rov", "--arm", "--start", "now", "--loopback",
            "--domain", str(domain), "-o", str(out), "--json", "--no-compile", *extra]


class Listener:
    """The test's own DDS participant, recording every setpoint fly publishes and the odometry sil sends."""

    def __init__(self, domain: int) -> None:
        self.dp = Participant(domain)
        t = P.Px4Topics("rov")
        self.r_thrust = self.dp.reader(t.thrust, "VehicleThrustSetpoint", "px4_in")
        self.r_torque = self.dp.reader(t.torque, "VehicleTorqueSetpoint", "px4_in")
        self.r_odom = self.dp.reader(t.odometry, "VehicleOdometry", "px4_out")
        self.setpoints: list[tuple[float, np.ndarray]] = []
        self.odometry: list[float] = []
        self._stop = False
        self.thread = threading.Thread(target=self._loop, daemon=True)
        self.thread.start()

    def _loop(self) -> None:
        # thrust and torque of one setpoint share their stamps; they may arrive in different polls
        thrust: dict[tuple[int, int], np.ndarray] = {}
        torque: dict[tuple[int, int], np.ndarray] = {}
        while not self._stop:
            now = time.monotonic()
            for m in take_all(self.r_thrust):
                thrust[(m.timestamp, m.timestamp_sample)] = np.asarray(m.xyz)
            for m in take_all(self.r_torque):
                torque[(m.timestamp, m.timestamp_sample)] = np.asarray(m.xyz)
            for key in [k for k in thrust if k in torque]:
                self.setpoints.append((now, np.concatenate([thrust.pop(key), torque.pop(key)])))
            if take_all(self.r_odom):
                self.odometry.append(now)
            time.sleep(0.002)

    def close(self) -> None:
        self._stop = True
        self.thread.join(2)
        self.dp.close()


def test_fly_against_sil_in_lockstep_is_the_in_process_run(plans, tmp_path: Path) -> None:
    """Transport adds no error in lockstep: the vehicle's true path equals the in-process run's to float32
    rounding (odometry and setpoints are float32 on the wire: 2⁻²⁴ relative, ≈ 2.4e-7 m at 4 m; allowed 1e-5),
    and fly's verdict and δ (on the measured pose, what a live run has) equal the in-process run's on the same
    measured pose within the same bound."""
    from spaceval.bridge.live import flight_scenario
    from spaceval.validation.judge import judge
    from spaceval.validation.pipeline import ValidateOptions, load_prepared
    from spaceval.validation.scenario import fly

    dom = _domain()
    truth = tmp_path / "truth.npz"
    sil = _sil(PLANAR, plans["planar"], dom, "--lockstep", record=truth)
    out = tmp_path / "fly"
    try:
        assert main(_fly_args(PLANAR, plans["planar"], dom, out)) == 0
        so, se = sil.communicate(timeout=60)
    finally:
        sil.kill()
    s = json.loads((out / "summary.json").read_text())
    assert s["stopped"] is None and s["supervisor_events"][-1]["cause"] == "end"
    assert "Live run on <code>px4:rov</code>" in (out / "index.html").read_text()
    served = json.loads(so)
    assert served["end"] == "duration" and [e["event"] for e in served["events"]][:2] == ["offboard", "armed"]
    # the same scenario in process
    m = load_mission_()
    prep = load_prepared(plans["planar"], m, ValidateOptions(compiled=False))
    sc = flight_scenario(prep, "underwater", 0, compiled=False)
    log = fly(sc)
    z = np.load(truth)
    xt = z["x_true"][z["t"] >= sc.preroll_s - 1e-9]
    assert xt.shape == log.plant["x_true"].shape
    assert np.max(np.abs(xt - log.plant["x_true"])) < 1e-5
    log.plant.data["x_true"] = log.plant["x_meas"]  # judged on the measured pose, as the live run is
    v = judge(sc, log)
    uw = s["underwater"]
    assert uw["verdict"] == v.verdict
    assert abs(uw["delta"] - v.delta) < 1e-5 and abs(uw["robustness"] - v.robustness) < 1e-5
    # the recording holds what was sent and received, in ROS 2 CDR
    from mcap.reader import make_reader

    with open(out / "recording.mcap", "rb") as f:
        topics = {c.topic for c in make_reader(f).get_summary().channels.values()}
    assert {"/rov/fmu/out/vehicle_odometry", "/rov/fmu/in/vehicle_thrust_setpoint",
            "/rov/fmu/in/offboard_control_mode", "/rov/fmu/in/vehicle_command", "/spaceval/mission_start"} <= topics
    # ... and `spaceval judge` reads it (PX4 odometry and setpoints, the start marker) to the same verdict
    judged = tmp_path / "judged"
    assert main(["judge", str(out / "recording.mcap"), "--plan", str(plans["planar"]), "-o", str(judged),
                 "--pose-topic", "/rov/fmu/out/vehicle_odometry", "--wrench-topic",
                 "/rov/fmu/in/vehicle_thrust_setpoint", "--start-topic", "/spaceval/mission_start", "--no-figures",
                 "--no-align-clocks", "--json"]) == 0  # lockstep: the stamps are simulated time, not the receive clock
    j = json.loads((judged / "summary.json").read_text())["underwater"]
    assert j["verdict"] == uw["verdict"] and abs(j["delta"] - uw["delta"]) < 0.01, (j["delta"], uw["delta"])


def load_mission_():
    from spaceval.mission import load_mission

    return load_mission(PLANAR)


def test_real_time_on_a_healthy_link_the_supervisor_never_trips(plans, tmp_path: Path) -> None:
    dom = _domain()
    sil = _sil(SMALL, plans["small"], dom)
    out = tmp_path / "fly"
    lst = Listener(dom)
    try:
        t0 = time.monotonic()
        assert main(_fly_args(SMALL, plans["small"], dom, out)) == 0
        wall = time.monotonic() - t0
        so, _ = sil.communicate(timeout=60)
    finally:
        sil.kill()
        lst.close()
    s = json.loads((out / "summary.json").read_text())
    assert s["stopped"] is None and [e["cause"] for e in s["supervisor_events"]] == ["end"]
    assert s["underwater"]["verdict"] in ("PASS", "FAIL")
    t_sp = [t for t, _ in lst.setpoints]
    odom = np.array([t for t in lst.odometry if t_sp[0] <= t <= t_sp[-1]])  # while the controller flew
    gaps = np.diff(odom)
    print(f"real time: {wall:.1f} s wall; odometry gaps median {np.median(gaps) * 1e3:.2f} ms, "
          f"p99 {np.quantile(gaps, 0.99) * 1e3:.2f} ms, max {gaps.max() * 1e3:.2f} ms")
    # the link stayed healthy as fly saw it: its supervisor never tripped on stale odometry (above). The gaps are
    # the test's own listener's, a thread of this process that a loaded machine starves: printed, not asserted
    assert np.allclose(lst.setpoints[-1][1], 0.0)  # the mission's end: zeros


def test_killing_the_vehicle_mid_run_sends_zeros_within_0_3_s(plans, tmp_path: Path) -> None:
    dom = _domain()
    sil = _sil(SMALL, plans["small"], dom)
    out = tmp_path / "fly"
    lst = Listener(dom)
    killed: list[float] = []

    def kill_when_flying() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            if len(lst.setpoints) > 40:  # flying: 2 s of setpoints at 20 Hz
                killed.append(time.monotonic())
                sil.kill()
                return
            time.sleep(0.01)

    th = threading.Thread(target=kill_when_flying, daemon=True)
    th.start()
    try:
        rc = main(_fly_args(SMALL, plans["small"], dom, out))
    finally:
        sil.kill()
        th.join(5)
        time.sleep(0.2)
        lst.close()
    assert rc == 0 or rc == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["stopped"]["cause"] == "stale" and s["verdict"] == "ABORTED"
    last_odom = max(t for t in lst.odometry if t <= killed[0] + 0.05)
    zeros = [t for t, v in lst.setpoints if t > last_odom and np.allclose(v, 0.0)]
    assert zeros and zeros[0] - last_odom < 0.3, (zeros[:1], last_odom)
    assert np.allclose(lst.setpoints[-1][1], 0.0)


def test_a_controller_that_raises_stops_the_robot_and_is_reported(plans, tmp_path: Path) -> None:
    bad = tmp_path / "bad.py"
    bad.write_text("import numpy as np\n"
                   "from spaceval.validation.controllers import Wrench\n"
                   "class C:\n"
                   "    def reset(self): pass\n"
                   "    def step(self, t, x, d):\n"
                   "        if t > 1.0: raise RuntimeError('thruster map missing')\n"
                   "        return Wrench(np.zeros(6))\n"
                   "def make(ctx): return C()\n")
    dom = _domain()
    sil = _sil(SMALL, plans["small"], dom, "--lockstep")
    out = tmp_path / "fly"
    lst = Listener(dom)
    try:
        rc = main(_fly_args(SMALL, plans["small"], dom, out, "--controller", f"underwater={bad}:make"))
    finally:
        sil.kill()
        time.sleep(0.2)
        lst.close()
    assert rc == 0 or rc == 1
    s = json.loads((out / "summary.json").read_text())
    assert s["stopped"]["cause"] == "controller" and "thruster map missing" in s["stopped"]["detail"]
    assert np.allclose(lst.setpoints[-1][1], 0.0)


def test_leaving_the_geofence_aborts(plans, tmp_path: Path) -> None:
    """A 150 N push along +y (7× the BlueROV2's 21 N of Fy) carries the robot out of the workspace (y ≤ 1 m)."""
    dom = _domain()
    sil = _sil(SMALL, plans["small"], dom, "--lockstep", "--push", "0,150,0")
    out = tmp_path / "fly"
    lst = Listener(dom)
    try:
        main(_fly_args(SMALL, plans["small"], dom, out, "--geofence-margin", "0.2"))
    finally:
        sil.kill()
        time.sleep(0.2)
        lst.close()
    s = json.loads((out / "summary.json").read_text())
    assert s["stopped"]["cause"] == "geofence" and "y = " in s["stopped"]["detail"], s["stopped"]
    assert np.allclose(lst.setpoints[-1][1], 0.0)


def test_ctrl_c_sends_zeros_before_fly_exits(plans, tmp_path: Path) -> None:
    dom = _domain()
    sil = _sil(SMALL, plans["small"], dom)
    out = tmp_path / "fly"
    lst = Listener(dom)
    fly = subprocess.Popen([SPACEVAL, *_fly_args(SMALL, plans["small"], dom, out)], stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while len(lst.setpoints) < 40 and time.monotonic() < deadline:
            time.sleep(0.01)
        fly.send_signal(signal.SIGINT)
        so, se = fly.communicate(timeout=30)
    finally:
        fly.kill()
        sil.kill()
        time.sleep(0.2)
        lst.close()
    s = json.loads((out / "summary.json").read_text())
    assert s["stopped"]["cause"] == "signal", se
    assert np.allclose(lst.setpoints[-1][1], 0.0)


def test_the_supervisor_sends_zeros_before_it_records_or_raises() -> None:
    order: list[str] = []
    sup = Supervisor(SupervisorSettings(geofence_margin_m=0.5), (np.zeros(3), np.ones(3)),
                     (-np.ones(6), np.ones(6)), lambda: order.append(f"zeros after {len(sup.events)} events"))
    sup.check_state(0.0, np.r_[0.5, 0.5, 0.5, 1, 0, 0, 0, np.zeros(6)])  # inside: nothing
    assert order == []
    with pytest.raises(SafetyStop) as e:
        sup.check_state(1.5, np.r_[1.6, 0.5, 0.5, 1, 0, 0, 0, np.zeros(6)])
    assert order == ["zeros after 0 events"] and e.value.cause == "geofence" and "x = 1.600 m" in str(e.value)
    assert sup.events[-1]["cause"] == "geofence" and sup.events[-1]["t"] == 1.5
    assert np.allclose(sup.cap(2.0, np.array([2.0, 0, 0, 0, 0, -3.0])), [1, 0, 0, 0, 0, -1])
    assert sup.events[-1]["cause"] == "cap"
    with pytest.raises(SafetyStop):
        sup.cap(2.1, np.array([np.nan, 0, 0, 0, 0, 0]))
    assert len(order) == 2  # zeros again, first
    with pytest.raises(SpacevalError_):
        SupervisorSettings(stale_s=0.0)


from spaceval.errors import SpacevalError as SpacevalError_  # noqa: E402


def test_fly_refuses_bad_input_on_one_line(plans, tmp_path: Path, capsys) -> None:
    for args, fragment in ((["--robot", "mavros:x"], "expected px4:NAMESPACE"),
                           (["--wait", "0"], "must be >")):
        base = ["fly", str(SMALL), "--plan", str(plans["small"]), "-o", str(tmp_path / "x"), "--loopback",
                "--robot", "px4:rov"]
        rc = main(base + args)
        err = capsys.readouterr().err
        assert rc == 2 and fragment in err and "Traceback" not in err


@pytest.fixture(autouse=True)
def _no_stray_processes():
    yield
    while _STARTED:
        proc = _STARTED.pop()
        if proc.poll() is None:
            proc.kill()
            proc.wait(timeout=10)


assert shutil.which(SPACEVAL) or Path(SPACEVAL).exists()


def test_the_live_foxglove_view_serves_while_flying(plans, tmp_path: Path) -> None:
    """`--foxglove 127.0.0.1:PORT`: a WebSocket server accepts connections while the robot flies (loopback)."""
    import socket

    with socket.socket() as s:  # a free port on loopback
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    dom = _domain()
    sil = _sil(SMALL, plans["small"], dom, "--lockstep")
    out = tmp_path / "fly"
    connected: list[bool] = []

    def probe() -> None:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not connected:
            try:
                with socket.create_connection(("127.0.0.1", port), timeout=0.2) as c:
                    c.sendall(b"GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
                              b"Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n"
                              b"Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n")
                    connected.append(b"101" in c.recv(200))
            except OSError:
                time.sleep(0.05)

    th = threading.Thread(target=probe, daemon=True)
    th.start()
    try:
        assert main(_fly_args(SMALL, plans["small"], dom, out, "--foxglove", f"127.0.0.1:{port}")) == 0
    finally:
        sil.kill()
        th.join(5)
    assert connected and connected[0], "the Foxglove server did not answer the WebSocket upgrade"
