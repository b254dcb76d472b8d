"""spaceval's plant as an ArduSub vehicle over MAVLink (``spaceval sil --serve mavlink:CONNECTION``): ``spaceval fly
--robot ardusub:…`` — or a lab's own MAVLink controller — flies against the simulated BlueROV2 as against the
robot. Served by :class:`~spaceval.bridge.served.ServedVehicle` (real time or lockstep, the run's length).

As ArduSub does (sources in docs/pool.md):

* it is system 1, component 1: ``HEARTBEAT`` at 1 Hz with ``MAV_TYPE_SUBMARINE``, ``MAV_AUTOPILOT_ARDUPILOTMEGA``,
  the armed flag and the custom mode; it boots disarmed in MANUAL (custom mode 19);
* ``COMMAND_LONG`` ``MAV_CMD_COMPONENT_ARM_DISARM`` arms and disarms, ``MAV_CMD_DO_SET_MODE`` (or ``SET_MODE``)
  sets the custom mode, each answered with a ``COMMAND_ACK``; only MANUAL is served (the modes that need
  ArduSub's attitude and depth controllers are answered ``MAV_RESULT_UNSUPPORTED``), other commands too, except
  ``MAV_CMD_SET_MESSAGE_INTERVAL`` for the pose's two messages (accepted; they go out every tick anyway);
* ``RC_CHANNELS_OVERRIDE`` from the ground station (system ``gcs_sysid``, ArduSub's ``SYSID_MYGCS``, 255; others
  are ignored and recorded once) sets the six motion channels (UINT16_MAX: unchanged; 0: released — the SIL
  vehicle has no RC radio, so a released channel reads neutral); armed in MANUAL, the body wrench is
  :func:`spaceval.platforms.ardusub.rc_to_wrench` of them (the platform's normalisation), otherwise the thrusters
  are off;
* the failsafe: armed, no override for ``failsafe_s`` (ArduSub's ``FS_PILOT_TIMEOUT``, 3 s; its overrides also
  expire after ``RC_OVERRIDE_TIME``, 3 s) neutralises the channels and disarms (``FS_PILOT_INPUT`` 2, the
  default), recorded as an event;
* the pose goes out every tick as the ``pose`` source fly reads (:mod:`spaceval.bridge.mavlink_pose`): by default
  ``ATTITUDE_QUATERNION`` then ``LOCAL_POSITION_NED`` with the same ``time_boot_ms``; or ``ATT_POS_MOCAP``,
  ``VISION_POSITION_ESTIMATE`` or ``ODOMETRY`` stamped in µs, on the same link, as a mocap bridge sends them; or
  ``VehicleOdometry`` on a DDS topic, as a ROS 2 mocap node publishes it — only that source (a real ArduSub also
  streams its own estimate). What goes out is the sensor's measurement in NED/FRD (noise, delay and all) at the
  simulated time.

Lockstep over MAVLink: ``RC_CHANNELS_OVERRIDE`` carries no stamp, so the override that answers the current pose is
the one right after a ``NAMED_VALUE_INT`` :data:`~spaceval.bridge.mavlink_io.SAMPLE_TAG` whose value is that pose's
``time_boot_ms`` (spaceval fly sends it before every control step's override; a controller that does not can be
served in real time only). The run counts from the first tagged override armed in MANUAL (an untagged one that
is not neutral, from another controller).
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from spaceval.bridge.mavlink_io import (
    GCS_SYSID,
    SAMPLE_TAG,
    SUB_MODE_MANUAL,
    connect,
    mavlink,
    pump,
    read_override,
    send_together,
)
from spaceval.bridge.mavlink_pose import DEFAULT, DdsPoseWriter, PoseSource, mavlink_pose_messages
from spaceval.bridge.served import ServedVehicle
from spaceval.errors import SpacevalError
from spaceval.platforms import ardusub

HEARTBEAT_S = 1.0


class MavlinkSilVehicle(ServedVehicle):
    """See the module docstring. ``device``: the connection (:func:`~spaceval.bridge.mavlink_io.parse_connection`);
    ``failsafe_s``: the pilot-input failsafe's timeout [s]; ``pose``: the pose source served (``participant``: the
    DDS participant of a ``dds:`` source). In real time it goes on for a second after the run (``tail_s``): the
    pose still streams, so that fly's recording and tlog cover the mission's end."""

    tail_s = 1.0

    def __init__(self, device: str, scenario: Any, x0: np.ndarray, *, lockstep: bool = False,
                 duration_s: float | None = None, failsafe_s: float = 3.0, sysid: int = 1, compid: int = 1,
                 gcs_sysid: int = GCS_SYSID, pose: PoseSource = DEFAULT,
                 participant: Any = None) -> None:
        super().__init__(scenario, x0, lockstep=lockstep, duration_s=duration_s)
        if not 0 < failsafe_s <= 120:
            raise SpacevalError(f"the failsafe timeout must be in (0, 120] s, got {failsafe_s:g}", where="--failsafe")
        if pose.kind == "dds" and participant is None:
            raise ValueError("a dds: pose source needs the DDS participant")
        self.pose = pose
        self.dds_pose = DdsPoseWriter(participant, pose.dds_topic) if pose.kind == "dds" else None
        self.channels = ardusub.channel_order(self.platform)  # refuses a platform without the ardusub block
        self.neutral = float(self.platform.ardusub.pwm_neutral)
        self.m = mavlink().mavlink
        self.conn = connect(device, sysid, compid, "--serve")
        self.sysid, self.gcs_sysid, self.failsafe_s = sysid, gcs_sysid, failsafe_s
        self.armed = False
        self.mode = SUB_MODE_MANUAL
        self.pwm = np.full(6, self.neutral)
        self._last_input: float | None = None
        self._tag: int | None = None
        self._sample = -1
        self._took_over = False
        self._ignored: set[int] = set()
        self._t = 0.0
        self._last_hb = -math.inf
        self._out: list[Any] = []  # messages published, sent together by flush()
        self.overrides = 0

    # --- the wire (spaceval.bridge.served) ---------------------------------------------------------------
    @property
    def active(self) -> bool:
        return self.armed and self.mode == SUB_MODE_MANUAL

    @property
    def sample_us(self) -> int:
        return self._sample

    @property
    def took_over(self) -> bool:
        return self._took_over

    def inputs(self, t: float) -> None:
        self._t = t
        self._pump(0.0)
        now = time.monotonic()
        if self.armed and self._last_input is not None and now - self._last_input > self.failsafe_s:
            self.pwm[:] = self.neutral
            self.armed = False
            self._event(t, "failsafe", f"no pilot input for {self.failsafe_s:g} s (FS_PILOT_TIMEOUT): controls "
                                       "neutral, disarmed (FS_PILOT_INPUT 2)")

    def command(self) -> np.ndarray:
        return ardusub.rc_to_wrench(self.platform, self.pwm) if self.active else np.zeros(6)

    def publish(self, t: float, x_meas: np.ndarray) -> None:
        if self.dds_pose is not None:
            self.dds_pose.write(t, x_meas)
            return
        self._out.extend(mavlink_pose_messages(self.pose.kind, self.conn.mav, t, x_meas))
        if len(self._out) >= 40:  # a datagram stays small (≈ 2 kB)
            self.flush()

    def flush(self) -> None:
        """The poses (and heartbeat) published since the last flush, in one datagram."""
        out, self._out = self._out, []
        send_together(self.conn, out)

    def status(self, t: float) -> None:
        now = time.monotonic()
        if now - self._last_hb < HEARTBEAT_S:
            return
        m = self.m
        base = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        if self.armed:
            base |= m.MAV_MODE_FLAG_SAFETY_ARMED
        self._out.append(self.conn.mav.heartbeat_encode(m.MAV_TYPE_SUBMARINE, m.MAV_AUTOPILOT_ARDUPILOTMEGA, base,
                                                        self.mode, m.MAV_STATE_ACTIVE if self.armed
                                                        else m.MAV_STATE_STANDBY))
        self._last_hb = now

    def wait(self, timeout_s: float) -> None:
        self._pump(timeout_s)

    # --- the vehicle's logic ------------------------------------------------------------------------------
    def _pump(self, timeout_s: float) -> None:
        pump(self.conn, self._handle, timeout_s)

    def _handle(self, msg: Any) -> None:
        kind = msg.get_type()
        src = msg.get_srcSystem()
        if kind == "RC_CHANNELS_OVERRIDE":
            self._override(msg, src)
        elif kind == "NAMED_VALUE_INT" and src == self.gcs_sysid:
            name = msg.name.decode() if isinstance(msg.name, bytes) else str(msg.name)
            if name.rstrip("\x00") == SAMPLE_TAG:
                self._tag = int(msg.value)
        elif kind == "COMMAND_LONG" and msg.target_system in (0, self.sysid):
            self._command_long(msg, src)
        elif kind == "SET_MODE" and msg.target_system in (0, self.sysid):
            self._set_mode(int(msg.custom_mode))

    def _override(self, msg: Any, src: int) -> None:
        if src != self.gcs_sysid:
            if src not in self._ignored:
                self._ignored.add(src)
                self._event(self._t, "override ignored", f"RC_CHANNELS_OVERRIDE from system {src}: only the ground "
                                                         f"station's ({self.gcs_sysid}, SYSID_MYGCS) is taken")
            return
        if msg.target_system not in (0, self.sysid):
            return
        for i, v in enumerate(read_override(msg, self.channels)):
            if v is not None:
                self.pwm[i] = self.neutral if v == 0 else float(v)
        self._last_input = time.monotonic()
        self.overrides += 1
        tag, self._tag = self._tag, None
        if tag is not None:
            self._sample = tag * 1000
        if self.active and not self._took_over:
            self._took_over = tag is not None or bool(np.any(self.pwm != self.neutral))

    def _ack(self, command: int, result: int, src: int, comp: int) -> None:
        self.conn.mav.command_ack_send(command, result, 0, 0, src, comp)

    def _command_long(self, msg: Any, src: int) -> None:
        m = self.m
        result = m.MAV_RESULT_ACCEPTED
        if msg.command == m.MAV_CMD_COMPONENT_ARM_DISARM:
            arm = msg.param1 >= 0.5
            if arm != self.armed:
                self.armed = arm
                if arm and self._last_input is None:
                    self._last_input = time.monotonic()  # the failsafe counts from arming
                self._event(self._t, "armed" if arm else "disarmed")
        elif msg.command == m.MAV_CMD_DO_SET_MODE:
            result = self._set_mode(int(msg.param2))
        elif msg.command == m.MAV_CMD_SET_MESSAGE_INTERVAL and int(msg.param1) in (
                m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, m.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
            pass  # accepted: the pose goes out every tick whatever the rate asked for
        else:
            result = m.MAV_RESULT_UNSUPPORTED
        self._ack(int(msg.command), result, src, msg.get_srcComponent())

    def _set_mode(self, mode: int) -> int:
        m = self.m
        if mode != SUB_MODE_MANUAL:
            self._event(self._t, "mode denied", f"custom mode {mode}: the SIL vehicle serves MANUAL (19) only")
            return m.MAV_RESULT_UNSUPPORTED
        if self.mode != mode:
            self.mode = mode
            self._event(self._t, "mode", "MANUAL")
        return m.MAV_RESULT_ACCEPTED

    def close(self) -> None:
        self.conn.close()
