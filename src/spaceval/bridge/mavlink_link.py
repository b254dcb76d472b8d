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
  (``FS_PILOT_TIMEOUT``, 3 s: neutral and disarm) does not fire;
* reads the pose from the vehicle's ``LOCAL_POSITION_NED`` (NED position and velocity) with the latest
  ``ATTITUDE_QUATERNION`` (FRD → NED attitude, FRD body rates) — ArduSub's estimate, fed with the lab's motion
  capture (``VISION_POSITION_ESTIMATE`` / ``ATT_POS_MOCAP`` into the autopilot) — converted to ENU/FLU by
  :mod:`spaceval.models.frames`, stamped ``time_boot_ms``; it asks for both at ``pose_hz`` with
  ``MAV_CMD_SET_MESSAGE_INTERVAL`` (once a second while fly waits, until the vehicle accepts).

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
    SUB_MODE_MANUAL,
    connect,
    mavlink,
    override_values,
    send_together,
)
from spaceval.models.frames import state_from_ned
from spaceval.platforms import ardusub
from spaceval.platforms.loader import Platform

HEARTBEAT_S = 1.0
#: the largest gap [ms] between a LOCAL_POSITION_NED and the ATTITUDE_QUATERNION it is paired with
MAX_SKEW_MS = 50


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
    (:func:`~spaceval.bridge.mavlink_io.parse_connection`); ``platform``: the robot (its ``ardusub`` block)."""

    control_mode = "MANUAL"

    def __init__(self, device: str, platform: Platform, sysid: int = GCS_SYSID, compid: int = GCS_COMPID,
                 pose_hz: float = 100.0) -> None:
        self.platform = platform
        self.channels = ardusub.channel_order(platform)  # refuses a platform without the ardusub block
        self.mu = mavlink()
        self.m = self.mu.mavlink
        self.name = f"ardusub:{device}"
        self.pose_name = f"LOCAL_POSITION_NED + ATTITUDE_QUATERNION on {device}"
        self.conn = connect(device, sysid, compid, "--robot")
        self.sysid = sysid
        self.status: VehicleStatus | None = None
        self.others: set[tuple[int, int, int]] = set()  # (system, MAV_TYPE, autopilot) of heartbeats not taken
        self.acks: list[tuple[float, int, int]] = []  # (wall, command, result)
        self.sent: list[tuple[float, Any]] = []
        self.received: list[tuple[float, Any]] = []
        #: per control step: (wall, stamp µs of the pose answered, the wrench the override is expected to produce)
        self.wrenches: list[tuple[float, int, np.ndarray]] = []
        self._att: Any = None
        self._poses: list[tuple[int, np.ndarray, Any]] = []
        self._last_hb = -math.inf
        self._pwm = [int(round(platform.ardusub.pwm_neutral))] * 6
        self.unpaired = 0  # LOCAL_POSITION_NED without an ATTITUDE_QUATERNION within MAX_SKEW_MS
        self.pose_hz = pose_hz
        self._intervals_set = False
        self._last_interval_request = -math.inf

    # --- receiving --------------------------------------------------------------------------------------------
    def _pump(self, timeout_s: float = 0.0) -> None:
        """Handle every message waiting now (after at most ``timeout_s`` for the first)."""
        msg = self.conn.recv_match(blocking=timeout_s > 0, timeout=timeout_s if timeout_s > 0 else None)
        while msg is not None:
            self._handle(msg)
            msg = self.conn.recv_match(blocking=False)

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        self.received.append((time.time(), msg))
        src = msg.get_srcSystem()
        if kind == "HEARTBEAT":
            self._heartbeat(msg, src)
        elif self.status is None or src != self.status.system:
            return
        elif kind == "ATTITUDE_QUATERNION":
            self._att = msg
        elif kind == "LOCAL_POSITION_NED":
            a = self._att
            if a is None or abs(int(msg.time_boot_ms) - int(a.time_boot_ms)) > MAX_SKEW_MS:
                self.unpaired += 1
                return
            x = state_from_ned(np.array([msg.x, msg.y, msg.z]), np.array([a.q1, a.q2, a.q3, a.q4]),
                               np.array([msg.vx, msg.vy, msg.vz]), np.array([a.rollspeed, a.pitchspeed, a.yawspeed]))
            if np.all(np.isfinite(x)):
                self._poses.append((int(msg.time_boot_ms) * 1000, x, (msg, a)))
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
        tag = self.conn.mav.named_value_int_encode(int(stamp_us // 1000) & 0xFFFFFFFF, SAMPLE_TAG.encode(),
                                                   int(sample_us // 1000))
        msgs = [tag, self._override_msg(pwm)]
        send_together(self.conn, msgs)  # one datagram: the vehicle wakes once per control step
        now = time.time()
        self.sent.extend((now, m) for m in msgs)
        self._pwm = pwm
        self.wrenches.append((time.time(), int(sample_us), ardusub.rc_to_wrench(self.platform, np.array(pwm, float))))

    def applied(self, u_flu: np.ndarray) -> np.ndarray:
        """The wrench the last override is expected to produce (whole µs, clipped, ArduSub's mixer scaling)."""
        return ardusub.rc_to_wrench(self.platform, np.array(self._pwm, float))

    def zero(self, *_: Any) -> None:
        """Neutral (1500 µs) on the six channels, three times."""
        neutral = [int(round(self.platform.ardusub.pwm_neutral))] * 6
        for _ in range(3):
            self._override(neutral)
        self._pwm = neutral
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
        if self.status is not None and not self._intervals_set and now - self._last_interval_request >= 1.0:
            m = self.m
            for msg_id in (m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, m.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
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
    def in_control(self) -> bool:
        s = self.status
        return s is not None and s.armed and s.custom_mode == SUB_MODE_MANUAL

    def control_state(self) -> str:
        """Armed or not, the custom mode, and the vehicle's last answer to each command fly sent."""
        s = self.status
        if s is None:
            return "no heartbeat"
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
        out, self._poses = self._poses, []
        return out

    def wait_pose(self, timeout_s: float) -> None:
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
