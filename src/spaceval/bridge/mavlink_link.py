"""The controller's end of an ArduSub vehicle over MAVLink (pymavlink): :class:`MavlinkLink`, the link a
:class:`~spaceval.bridge.link_vehicle.LinkVehicle` drives for ``spaceval fly --robot ardusub:CONNECTION``.

As a ground station (system :data:`~spaceval.bridge.mavlink_io.GCS_SYSID`, ArduSub's ``SYSID_MYGCS``) it:

* sends its ``HEARTBEAT`` (``MAV_TYPE_GCS``) at 1 Hz and takes the vehicle from the first heartbeat of an
  ArduPilot submarine (``MAV_TYPE_SUBMARINE``): its armed flag and custom mode are the status;
* arms and switches to MANUAL on request (``COMMAND_LONG`` ``MAV_CMD_DO_SET_MODE`` custom mode 19, then
  ``MAV_CMD_COMPONENT_ARM_DISARM``), recording the ``COMMAND_ACK``\\ s;
* sends the body wrench as ``RC_CHANNELS_OVERRIDE`` on the six motion channels (the platform's ``ardusub``
  normalisation: :func:`spaceval.platforms.ardusub.wrench_to_rc`, rounded to whole µs), once per control step,
  after a ``NAMED_VALUE_INT`` :data:`~spaceval.bridge.mavlink_io.SAMPLE_TAG` naming the pose it answers; while
  fly waits it streams neutral (1500 µs) overrides at 10 Hz, so that ArduSub's pilot-input failsafe
  (``FS_PILOT_TIMEOUT``, 3 s: neutral and disarm) does not fire; with the command that answers the pose at the
  end of the pre-roll (``preroll_s`` after the run's first) goes a ``STATUSTEXT``
  :data:`~spaceval.bridge.mavlink_io.START_TEXT`: the mission start in the tlog (``judge --start-topic
  STATUSTEXT.255``), in ArduSub's DataFlash log (it logs a ground station's text as ``MSG``) and on QGroundControl;
* reads the pose from its ``pose`` source (:mod:`spaceval.bridge.mavlink_pose`): by default the vehicle's
  ``LOCAL_POSITION_NED`` with the latest ``ATTITUDE_QUATERNION`` — ArduSub's estimate, fed with the lab's motion
  capture — for which it asks at ``pose_hz`` with ``MAV_CMD_SET_MESSAGE_INTERVAL`` (once a second while fly
  waits, until the vehicle accepts); or the mocap's own ``ATT_POS_MOCAP``, ``VISION_POSITION_ESTIMATE`` or
  ``ODOMETRY`` on the same link, or ``VehicleOdometry`` on a DDS topic; converted to ENU/FLU by
  :mod:`spaceval.models.frames`, stamped with the source's stamp;
* counts the vehicle as gone when its heartbeat has been silent for :data:`HEARTBEAT_LOST_S` (not in control: the
  supervisor trips ``vehicle``), which a pose from elsewhere (the mocap) would not show.

:meth:`zero` sends neutral overrides (three times: UDP drops datagrams); :meth:`release` gives the channels back
(0 on channels 1–8, as common.xml defines ``RC_CHANNELS_OVERRIDE``), after neutral. Everything sent and
received is kept for ``DIR/mavlink.tlog`` and ``DIR/recording.mcap`` (:mod:`spaceval.bridge.recording`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.bridge.mavlink_io import (
    GCS_COMPID,
    GCS_SYSID,
    SAMPLE_TAG,
    START_TEXT,
    SUB_MODE_MANUAL,
    connect,
    mavlink,
    override_values,
    pump,
    send_together,
    tag_value,
)
from spaceval.bridge.mavlink_pose import DEFAULT, PoseSource, make_reader
from spaceval.platforms import ardusub
from spaceval.platforms.loader import Platform

HEARTBEAT_S = 1.0
#: the vehicle is gone after this long without its heartbeat (ArduSub sends it at 1 Hz) [s]
HEARTBEAT_LOST_S = 3.0


@dataclass
class VehicleStatus:
    """The vehicle's last heartbeat: system and component, armed, custom mode, MAV_STATE."""

    system: int
    component: int
    armed: bool
    custom_mode: int
    system_status: int


class MavlinkLink:
    """See the module docstring. ``device``: a pymavlink connection string
    (:func:`~spaceval.bridge.mavlink_io.parse_connection`); ``platform``: the robot (its ``ardusub`` block);
    ``pose``: where the pose comes from (``twist``: the sensor's velocity window and low-pass [s] for a source
    without velocities; ``participant``: the DDS participant of a ``dds:`` source)."""

    control_mode = "MANUAL"
    #: after a finished mission fly records the poses for this long more, with neutral overrides (the tlog's mark of
    #: the mission start is timed by its receive time, a few ms after the pose it answers)
    record_tail_s = 0.5

    def __init__(self, device: str, platform: Platform, sysid: int = GCS_SYSID, compid: int = GCS_COMPID,
                 pose_hz: float = 100.0, pose: PoseSource = DEFAULT,
                 twist: tuple[float, float] = (0.04, 0.05), participant: Any = None, preroll_s: float = 0.0) -> None:
        self.platform = platform
        self.channels = ardusub.channel_order(platform)  # refuses a platform without the ardusub block
        self.mu = mavlink()
        self.m = self.mu.mavlink
        self.name = f"ardusub:{device}"
        self.pose = make_reader(pose, device, *twist, participant=participant)
        self.conn = connect(device, sysid, compid, "--robot")
        self.sysid = sysid
        self.status: VehicleStatus | None = None
        self.others: set[tuple[int, int, int]] = set()  # (system, MAV_TYPE, autopilot) of heartbeats not taken
        self.acks: list[tuple[float, int, int]] = []  # (wall, command, result)
        self.sent: list[tuple[float, Any]] = []
        self.received: list[tuple[float, Any]] = []
        #: per control step: (wall, stamp µs of the pose answered, the wrench the override is expected to produce)
        self.wrenches: list[tuple[float, int, np.ndarray]] = []
        self._last_hb = -math.inf
        self._vehicle_hb = -math.inf  # time.monotonic() of the vehicle's last heartbeat
        self._pwm = [int(round(platform.ardusub.pwm_neutral))] * 6
        self._applied = np.zeros(6)  # what the last override is expected to produce (neutral: nothing)
        self.preroll_s = preroll_s
        self._t0_us: int | None = None  # the stamp of the pose the run's first command answered
        self.start_marked = False
        self.pose_hz = pose_hz
        self._intervals_set = False
        self._last_interval_request = -math.inf

    # --- receiving --------------------------------------------------------------------------------------------
    def _pump(self, timeout_s: float = 0.0) -> None:
        """Handle every message waiting now (after at most ``timeout_s`` for the first)."""
        pump(self.conn, self._handle, timeout_s)

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        self.received.append((time.time(), msg))
        src = msg.get_srcSystem()
        if kind == "HEARTBEAT":
            self._heartbeat(msg, src)
        elif kind in self.pose.messages and src != self.sysid:
            self.pose.handle(msg, None if self.status is None else self.status.system)
        elif self.status is None or src != self.status.system:
            return
        elif kind == "COMMAND_ACK":
            self.acks.append((time.time(), int(msg.command), int(msg.result)))
            if int(msg.command) == self.m.MAV_CMD_SET_MESSAGE_INTERVAL and int(msg.result) == self.m.MAV_RESULT_ACCEPTED:
                self._intervals_set = True

    def _heartbeat(self, msg: Any, src: int) -> None:
        m = self.m
        if msg.autopilot == m.MAV_AUTOPILOT_INVALID or src == self.sysid:
            return
        if msg.type != m.MAV_TYPE_SUBMARINE or (self.status is not None and src != self.status.system):
            self.others.add((src, int(msg.type), int(msg.autopilot)))
            return
        self.status = VehicleStatus(src, msg.get_srcComponent(), bool(msg.base_mode & m.MAV_MODE_FLAG_SAFETY_ARMED),
                                    int(msg.custom_mode), int(msg.system_status))
        self._vehicle_hb = time.monotonic()

    # --- sending ----------------------------------------------------------------------------------------------
    def _send(self, msg: Any) -> None:
        self.conn.mav.send(msg)
        self.sent.append((time.time(), msg))

    def _tick(self) -> None:
        """The GCS heartbeat, at 1 Hz."""
        now = time.monotonic()
        if now - self._last_hb >= HEARTBEAT_S:
            m = self.m
            self._send(self.conn.mav.heartbeat_encode(m.MAV_TYPE_GCS, m.MAV_AUTOPILOT_INVALID, 0, 0,
                                                      m.MAV_STATE_ACTIVE))
            self._last_hb = now

    def _target(self) -> tuple[int, int]:
        s = self.status
        return (1, 1) if s is None else (s.system, s.component)

    def _override_msg(self, pwm: list[int] | None) -> Any:
        return self.conn.mav.rc_channels_override_encode(*self._target(), *override_values(self.channels, pwm))

    def _override(self, pwm: list[int] | None) -> None:
        self._send(self._override_msg(pwm))

    def setpoint(self, u_flu: np.ndarray, stamp_us: int, sample_us: int) -> None:
        """The override of the FLU wrench ``u_flu``, tagged with the pose stamp ``sample_us`` it answers."""
        self._tick()
        pwm = [int(round(v)) for v in ardusub.wrench_to_rc(self.platform, np.asarray(u_flu, float))]
        mav = self.conn.mav
        tag = mav.named_value_int_encode(int(stamp_us // 1000) & 0xFFFFFFFF, SAMPLE_TAG.encode(), tag_value(sample_us))
        msgs = [tag, self._override_msg(pwm)]
        if self._t0_us is None:
            self._t0_us = int(sample_us)
        if not self.start_marked and sample_us >= self._t0_us + self.preroll_s * 1e6 - 500:
            msgs.append(mav.statustext_encode(self.m.MAV_SEVERITY_NOTICE, START_TEXT.encode()))
            self.start_marked = True
        send_together(self.conn, msgs)  # one datagram: the vehicle wakes once per control step
        now = time.time()
        self.sent.extend((now, m) for m in msgs)
        self._pwm = pwm
        self._applied = ardusub.rc_to_wrench(self.platform, np.array(pwm, float))
        self.wrenches.append((now, int(sample_us), self._applied))

    def applied(self, u_flu: np.ndarray) -> np.ndarray:
        """The wrench the last override is expected to produce (whole µs, clipped, ArduSub's mixer scaling)."""
        return self._applied.copy()

    def zero(self, *_: Any) -> None:
        """Neutral (1500 µs) on the six channels, three times."""
        neutral = [int(round(self.platform.ardusub.pwm_neutral))] * 6
        for _ in range(3):
            self._override(neutral)
        self._pwm = neutral
        self._applied = np.zeros(6)
        self._tick()

    def release(self) -> None:
        """Give the six channels back to the RC radio (three times; send :meth:`zero` first)."""
        for _ in range(3):
            self._override(None)

    def keepalive(self) -> None:
        """While fly waits: the heartbeat, neutral overrides, and the pose's rate asked for until accepted."""
        self._tick()
        self._override([int(round(self.platform.ardusub.pwm_neutral))] * 6)
        now = time.monotonic()
        if (self.pose.intervals and self.status is not None and not self._intervals_set
                and now - self._last_interval_request >= 1.0):
            m = self.m
            for msg_id in self.pose.intervals:
                self.command(m.MAV_CMD_SET_MESSAGE_INTERVAL, float(msg_id), 1e6 / self.pose_hz)
            self._last_interval_request = now
        self._pump()

    def command(self, command: int, *params: float) -> None:
        p = [*params, *[0.0] * (7 - len(params))]
        self._send(self.conn.mav.command_long_encode(*self._target(), command, 0, *p))

    def arm(self) -> None:
        """MANUAL (``MAV_CMD_DO_SET_MODE`` with the custom-mode flag and mode 19), then arm."""
        m = self.m
        self.command(m.MAV_CMD_DO_SET_MODE, float(m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(SUB_MODE_MANUAL))
        self.command(m.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    # --- status and poses -------------------------------------------------------------------------------------
    def poll_status(self) -> VehicleStatus | None:
        self._pump()
        return self.status

    @property
    def pose_name(self) -> str:
        """Where the pose comes from (for messages: the source, its sender, what was not read)."""
        return self.pose.describe()

    @property
    def heartbeat_age_s(self) -> float:
        return time.monotonic() - self._vehicle_hb

    @property
    def in_control(self) -> bool:
        s = self.status
        return (s is not None and s.armed and s.custom_mode == SUB_MODE_MANUAL
                and self.heartbeat_age_s <= HEARTBEAT_LOST_S)

    def control_state(self) -> str:
        """Armed or not, the custom mode, and the vehicle's last answer to each command fly sent."""
        s = self.status
        if s is None:
            return "no heartbeat"
        if self.heartbeat_age_s > HEARTBEAT_LOST_S:
            return f"no heartbeat for {self.heartbeat_age_s:.1f} s (the vehicle's link is lost)"
        m = self.m
        names = {m.MAV_CMD_COMPONENT_ARM_DISARM: "arm", m.MAV_CMD_DO_SET_MODE: "set mode",
                 m.MAV_CMD_SET_MESSAGE_INTERVAL: "message interval"}
        results = m.enums["MAV_RESULT"]
        answers = ""
        for cmd, res in {cmd: res for _, cmd, res in self.acks}.items():  # the last answer to each command
            answers += f"; {names.get(cmd, cmd)}: {results[res].name if res in results else res}"
        return f"{'armed' if s.armed else 'disarmed'}, custom mode {s.custom_mode}{answers}"

    def take_poses(self) -> list[tuple[int, np.ndarray, Any]]:
        self._pump()
        return self.pose.take()

    def wait_pose(self, timeout_s: float) -> None:
        if self.pose.wait(timeout_s):  # a DDS source: its wait set, then what came on the link meanwhile
            self._pump()
        else:
            self._pump(timeout_s)

    def describe_others(self) -> str:
        """The heartbeats seen that were not an ArduPilot submarine (for the no-vehicle message)."""
        return ", ".join(f"system {s} MAV_TYPE {t} autopilot {a}" for s, t, a in sorted(self.others)) or "none"

    # --- the recording ----------------------------------------------------------------------------------------
    def write_recording(self, path: Path, received: list[tuple[float, int, np.ndarray, Any]],
                        mission_start_s: float | None) -> list[str]:
        """``recording.mcap`` (the pose and the expected wrench) and ``mavlink.tlog`` beside it; the files."""
        from spaceval.bridge.recording import write_mavlink, write_tlog

        write_mavlink(path, received, self.wrenches, mission_start_s)
        tlog = path.with_name("mavlink.tlog")
        write_tlog(tlog, [*self.sent, *self.received])
        return [path.name, tlog.name]

    def close(self) -> None:
        self.conn.close()
