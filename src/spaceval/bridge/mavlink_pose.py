"""Where ``spaceval fly --robot ardusub:…`` takes the robot's pose from (``--pose-source``), and what the MAVLink SIL
vehicle sends for each source (``spaceval sil --serve mavlink:… --pose-source``), in one place:

==========================  =================================================================  ===============  ==========
source                      messages (frames on the wire)                                      stamp            twist
==========================  =================================================================  ===============  ==========
``local_position_ned``      the vehicle's ``LOCAL_POSITION_NED`` (NED position and velocity)    ``time_boot_ms`` given
(default)                   paired with its ``ATTITUDE_QUATERNION`` (q FRD → NED, FRD rates)
                            within 50 ms: ArduSub's own estimate
``att_pos_mocap``           ``ATT_POS_MOCAP`` (NED position, ``q`` w, x, y, z FRD → NED)        ``time_usec``    derived
``vision_position_estimate`` ``VISION_POSITION_ESTIMATE`` (NED position, ZYX Euler angles of    ``usec``         derived
                            the FRD body in NED)
``odometry``                ``ODOMETRY`` with ``frame_id`` ``MAV_FRAME_LOCAL_NED`` (1) or       ``time_usec``    given
                            ``MAV_FRAME_LOCAL_FRD`` (20, read as NED: the frame ArduPilot's
                            ``handle_odometry`` accepts), ``child_frame_id`` ``MAV_FRAME_BODY_FRD``
                            (12): q FRD → local, velocity and rates in the FRD body
``dds:TOPIC``               ``px4_msgs/msg/VehicleOdometry`` on the ROS 2 topic TOPIC over      ``timestamp_     given
                            Cyclone DDS (NED pose, NED velocity, FRD rates: the PX4 path's      sample``
                            conversion), e.g. a mocap node's ``/NS/fmu/in/vehicle_visual_odometry``
==========================  =================================================================  ===============  ==========

Whatever the source, the pose is converted to spaceval's ENU/FLU by :mod:`spaceval.models.frames` (origins and
axes are the lab's to align: NED is the mission frame's REP-103 twin, x north = the mission's y), stamped with the
source's own stamp in µs (the run's clock; a repeated stamp is dropped) and supervised the same way (the link's
stale-pose limit, :class:`~spaceval.bridge.link_vehicle.LinkVehicle`). "Derived": the message has no velocity, so
the twist is differentiated from the poses as the simulated mocap sensor and ``spaceval judge`` do
(:class:`~spaceval.bridge.derived_twist.DerivedTwist`). The vehicle's estimate is taken from the vehicle's system
only; the mocap messages (a mocap bridge sends them to the autopilot, BlueOS's router forwards them to every
endpoint: a message without a target system goes to all) from the first system and component that sends them
(others are counted, not read).

Readers (fly's side) expose ``name``, ``messages`` (the MAVLink types they read), ``intervals`` (the message ids fly
asks the vehicle to stream at the simulation rate), ``handle(msg, vehicle_system)``, ``take()`` and ``wait()``.
Writers (the SIL vehicle's side): :func:`mavlink_pose_messages` and :class:`DdsPoseWriter`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from spaceval.bridge.derived_twist import DerivedTwist
from spaceval.errors import SpacevalError
from spaceval.models.frames import body_to_flu, quat_to_enu, state_from_ned, state_to_ned, world_to_enu
from spaceval.models.quaternion import quat_from_euler, quat_to_euler

#: the MAVLink sources, in the order the help lists them
MAVLINK_SOURCES = ("local_position_ned", "att_pos_mocap", "vision_position_estimate", "odometry")
DEFAULT_SOURCE = "local_position_ned"
SOURCES_HELP = "local_position_ned (default), att_pos_mocap, vision_position_estimate, odometry or dds:TOPIC"
#: the largest gap [ms] between a LOCAL_POSITION_NED and the ATTITUDE_QUATERNION it is paired with
MAX_SKEW_MS = 50
MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_FRD, MAV_FRAME_BODY_FRD = 1, 20, 12
MAV_ESTIMATOR_TYPE_MOCAP = 6
NAN21 = [math.nan] + [0.0] * 20  # a covariance of MAVLink's: unknown (NaN in its first element)


@dataclass(frozen=True)
class PoseSource:
    """A parsed ``--pose-source``: ``kind`` (one of :data:`MAVLINK_SOURCES` or ``dds``) and, for ``dds``, the ROS 2
    ``topic`` (``/…``) and its DDS name ``dds_topic`` (``rt/…``)."""

    kind: str
    topic: str = ""

    @property
    def dds_topic(self) -> str:
        return "rt" + self.topic

    @property
    def label(self) -> str:
        return f"dds:{self.topic}" if self.kind == "dds" else self.kind


#: the default source (ArduSub's own estimate)
DEFAULT = PoseSource(DEFAULT_SOURCE)


def parse_pose_source(text: str, flag: str = "--pose-source") -> PoseSource:
    """``local_position_ned`` | ``att_pos_mocap`` | ``vision_position_estimate`` | ``odometry`` (MAVLink message
    names, any case) | ``dds:TOPIC`` (a ROS 2 topic, e.g. ``dds:/rov/fmu/in/vehicle_visual_odometry``)."""
    kind, sep, rest = text.partition(":")
    if sep and kind == "dds":
        topic = "/" + rest.strip("/")
        if topic == "/" or any(c.isspace() for c in rest) or "//" in topic:
            raise SpacevalError(f"{flag} '{text}': expected dds:TOPIC with a ROS 2 topic, e.g. "
                                "dds:/rov/fmu/in/vehicle_visual_odometry", where=flag)
        return PoseSource("dds", topic)
    if not sep and text.lower() in MAVLINK_SOURCES:
        return PoseSource(text.lower())
    raise SpacevalError(f"{flag} '{text}': expected {SOURCES_HELP}", where=flag)


# --- fly's side: readers ------------------------------------------------------------------------------------
class _Reader:
    """Stamps in order (a repeated or older stamp is dropped: a waiting lockstep vehicle repeats its pose) and the
    first sender of a mocap message locked in (``sender``; others counted in ``ignored``)."""

    messages: frozenset[str] = frozenset()
    intervals: tuple[int, ...] = ()
    from_vehicle = False  # the vehicle's own estimate: from the vehicle's system only

    def __init__(self, name: str) -> None:
        self.name = name
        self._out: list[tuple[int, np.ndarray, Any]] = []
        self._last_us = -1
        self.sender: tuple[int, int] | None = None
        self.ignored = 0
        self.dropped = 0  # samples that were not finite

    def _accept(self, msg: Any, vehicle_system: int | None) -> bool:
        src = (msg.get_srcSystem(), msg.get_srcComponent())
        if self.from_vehicle:
            return vehicle_system is not None and src[0] == vehicle_system
        if self.sender is None:
            self.sender = src
        if src != self.sender:
            self.ignored += 1
            return False
        return True

    def _put(self, stamp_us: int, x: np.ndarray, raw: Any) -> None:
        if stamp_us <= self._last_us:
            return
        if not np.all(np.isfinite(x)):
            self.dropped += 1
            return
        self._last_us = stamp_us
        self._out.append((stamp_us, x, raw))

    def handle(self, msg: Any, vehicle_system: int | None) -> None:
        """Take one MAVLink message of :attr:`messages`."""

    def take(self) -> list[tuple[int, np.ndarray, Any]]:
        """The pose samples since the last call ``(stamp µs, 13-state ENU/FLU, message)``, oldest first."""
        out, self._out = self._out, []
        return out

    def wait(self, timeout_s: float) -> bool:
        """Block until a sample may have arrived (False: the link's own socket is where to wait)."""
        return False

    def describe(self) -> str:
        extra = []
        if self.sender is not None:
            extra.append(f"from system {self.sender[0]} component {self.sender[1]}")
        if self.ignored:
            extra.append(f"{self.ignored} from other senders ignored")
        if self.dropped:
            extra.append(f"{self.dropped} not finite dropped")
        return self.name + (f" ({', '.join(extra)})" if extra else "")


class LocalPositionReader(_Reader):
    """ArduSub's estimate: ``LOCAL_POSITION_NED`` with the latest ``ATTITUDE_QUATERNION`` within
    :data:`MAX_SKEW_MS` (``unpaired`` counts those without)."""

    messages = frozenset({"LOCAL_POSITION_NED", "ATTITUDE_QUATERNION"})
    from_vehicle = True

    def __init__(self, name: str) -> None:
        super().__init__(name)
        from pymavlink.dialects.v20 import ardupilotmega as m

        self.intervals = (m.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, m.MAVLINK_MSG_ID_LOCAL_POSITION_NED)
        self._att: Any = None
        self.unpaired = 0

    def handle(self, msg: Any, vehicle_system: int | None) -> None:
        if not self._accept(msg, vehicle_system):
            return
        if msg.get_type() == "ATTITUDE_QUATERNION":
            self._att = msg
            return
        a = self._att
        if a is None or abs(int(msg.time_boot_ms) - int(a.time_boot_ms)) > MAX_SKEW_MS:
            self.unpaired += 1
            return
        x = state_from_ned(np.array([msg.x, msg.y, msg.z]), np.array([a.q1, a.q2, a.q3, a.q4]),
                           np.array([msg.vx, msg.vy, msg.vz]), np.array([a.rollspeed, a.pitchspeed, a.yawspeed]))
        self._put(int(msg.time_boot_ms) * 1000, x, (msg, a))


class MocapReader(_Reader):
    """``ATT_POS_MOCAP`` or ``VISION_POSITION_ESTIMATE``: the pose, the twist derived."""

    def __init__(self, name: str, kind: str, window_s: float, lowpass_tau_s: float) -> None:
        super().__init__(name)
        self.kind = kind
        self.messages = frozenset({kind.upper()})
        self._twist = DerivedTwist(window_s, lowpass_tau_s)

    def handle(self, msg: Any, vehicle_system: int | None) -> None:
        if not self._accept(msg, vehicle_system):
            return
        p_ned = np.array([msg.x, msg.y, msg.z], float)
        if self.kind == "att_pos_mocap":
            stamp, q_ned = int(msg.time_usec), np.asarray(msg.q, float)
        else:
            stamp = int(msg.usec)
            q_ned = np.asarray(quat_from_euler(np.array([msg.roll, msg.pitch, msg.yaw], float)), float)
        if stamp <= self._last_us:  # a repeat (a waiting lockstep vehicle) or older: not a new sample
            return
        if not (np.all(np.isfinite(p_ned)) and np.all(np.isfinite(q_ned)) and np.linalg.norm(q_ned) > 0):
            self.dropped += 1  # not a pose: kept out of the derived twist too
            return
        pose = np.concatenate([world_to_enu(p_ned), quat_to_enu(q_ned)])
        self._put(stamp, np.concatenate([pose, self._twist.update(stamp * 1e-6, pose)]), msg)


class OdometryReader(_Reader):
    """``ODOMETRY`` (see the module docstring for the frames it reads)."""

    messages = frozenset({"ODOMETRY"})

    def handle(self, msg: Any, vehicle_system: int | None) -> None:
        if not self._accept(msg, vehicle_system):
            return
        frame, child = int(msg.frame_id), int(msg.child_frame_id)
        if frame not in (MAV_FRAME_LOCAL_NED, MAV_FRAME_LOCAL_FRD) or child != MAV_FRAME_BODY_FRD:
            raise SpacevalError(f"ODOMETRY at {int(msg.time_usec)} µs in frame_id {frame} / child_frame_id {child}: "
                                f"spaceval reads frame_id {MAV_FRAME_LOCAL_NED} (LOCAL_NED) or {MAV_FRAME_LOCAL_FRD} "
                                f"(LOCAL_FRD) with child_frame_id {MAV_FRAME_BODY_FRD} (BODY_FRD)", where="--pose-source")
        q = np.asarray(msg.q, float)
        if not (np.all(np.isfinite(q)) and np.linalg.norm(q) > 0):
            self._put(int(msg.time_usec), np.full(13, math.nan), msg)
            return
        x = np.concatenate([world_to_enu(np.array([msg.x, msg.y, msg.z], float)), quat_to_enu(q),
                            body_to_flu(np.array([msg.vx, msg.vy, msg.vz, msg.rollspeed, msg.pitchspeed, msg.yawspeed],
                                                 float))])
        self._put(int(msg.time_usec), x, msg)


class DdsOdometryReader(_Reader):
    """``px4_msgs/msg/VehicleOdometry`` on a DDS topic (best effort, volatile: it matches any writer's QoS), read
    with the PX4 path's conversion (:func:`spaceval.bridge.vehicle.odometry_state`)."""

    def __init__(self, name: str, participant: Any, dds_topic: str) -> None:
        from spaceval.bridge.dds import Waiter

        super().__init__(name)
        self.reader = participant.reader(dds_topic, "VehicleOdometry", "px4_in")
        self._waiter = Waiter(participant, [self.reader])

    def take(self) -> list[tuple[int, np.ndarray, Any]]:
        from spaceval.bridge.dds import take_all
        from spaceval.bridge.vehicle import odometry_state

        for m in take_all(self.reader):
            self._put(int(m.timestamp_sample), odometry_state(m), m)
        return super().take()

    def wait(self, timeout_s: float) -> bool:
        self._waiter.wait(timeout_s)
        return True


def make_reader(source: PoseSource, device: str, window_s: float, lowpass_tau_s: float,
                participant: Any = None) -> _Reader:
    """fly's reader of ``source`` on the link ``device`` (``participant``: the DDS participant, for ``dds``)."""
    if source.kind == "local_position_ned":
        return LocalPositionReader(f"LOCAL_POSITION_NED + ATTITUDE_QUATERNION on {device}")
    if source.kind in ("att_pos_mocap", "vision_position_estimate"):
        return MocapReader(f"{source.kind.upper()} on {device} (twist derived)", source.kind, window_s, lowpass_tau_s)
    if source.kind == "odometry":
        return OdometryReader(f"ODOMETRY on {device}")
    return DdsOdometryReader(f"VehicleOdometry on DDS {source.topic}", participant, source.dds_topic)


# --- the SIL vehicle's side: writers ------------------------------------------------------------------------
def mavlink_pose_messages(kind: str, mav: Any, t: float, x: np.ndarray) -> list[Any]:
    """The messages of the MAVLink source ``kind`` for the 13-state ``x`` (ENU/FLU) at ``t`` [s] (stamped in ms or
    µs of ``t``), encoded with ``mav`` (a pymavlink ``MAVLink``)."""
    p, q, v, w = state_to_ned(x)
    ms, us = int(round(t * 1e3)), int(round(t * 1e6))
    f = [float(c) for c in p]
    if kind == "local_position_ned":
        return [mav.attitude_quaternion_encode(ms, *(float(c) for c in q), *(float(c) for c in w)),
                mav.local_position_ned_encode(ms, *f, *(float(c) for c in v))]
    if kind == "att_pos_mocap":
        return [mav.att_pos_mocap_encode(us, [float(c) for c in q], *f, NAN21)]
    if kind == "vision_position_estimate":
        rpy = np.asarray(quat_to_euler(q), float)
        return [mav.vision_position_estimate_encode(us, *f, *(float(c) for c in rpy), NAN21, 0)]
    if kind == "odometry":
        v_frd = body_to_flu(np.asarray(x[7:10], float))  # the body velocity, FLU -> FRD
        return [mav.odometry_encode(us, MAV_FRAME_LOCAL_FRD, MAV_FRAME_BODY_FRD, *f, [float(c) for c in q],
                                    *(float(c) for c in v_frd), *(float(c) for c in w), NAN21, NAN21, 0,
                                    MAV_ESTIMATOR_TYPE_MOCAP, 100)]
    raise ValueError(f"not a MAVLink pose source: {kind!r}")


class DdsPoseWriter:
    """The SIL vehicle's pose as ``VehicleOdometry`` on a DDS topic (best effort, volatile), as a mocap node
    publishes it (:func:`spaceval.bridge.vehicle.odometry_sample`)."""

    def __init__(self, participant: Any, dds_topic: str) -> None:
        self.writer = participant.writer(dds_topic, "VehicleOdometry", "px4_in")
        self.written = 0

    def write(self, t: float, x: np.ndarray) -> None:
        from spaceval.bridge.vehicle import odometry_sample

        self.writer.write(odometry_sample(x, int(round(t * 1e6))))
        self.written += 1
