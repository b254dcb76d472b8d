"""What a live run records: ``DIR/recording.mcap`` (ROS 2 CDR with ``ros2msg`` schemas: Foxglove and ``ros2 bag``
open it, ``spaceval judge`` reads it) and, for ArduSub, ``DIR/mavlink.tlog`` (every MAVLink message sent and
received, as a ground station logs them).

* PX4 (:func:`write_px4`): every ``px4_msgs`` sample fly sent and every odometry sample it received, on their
  ROS 2 topics;
* ArduSub (:func:`write_mavlink`): the vehicle's pose as ``nav_msgs/msg/Odometry`` (ENU/FLU, the body twist) on
  :data:`ARDUSUB_ODOMETRY_TOPIC` and the wrench each RC override is expected to produce
  (:func:`spaceval.platforms.ardusub.rc_to_wrench`) as ``geometry_msgs/msg/WrenchStamped`` (FLU) on
  :data:`ARDUSUB_WRENCH_TOPIC`, both stamped on the vehicle's clock; the raw messages go to the tlog.

Both mark the mission start, when known, with a ``std_msgs/msg/Header`` on :data:`MISSION_START_TOPIC` stamped on
the vehicle's clock, so that ``spaceval judge recording.mcap --start-topic /spaceval/mission_start`` finds it.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.bridge import px4_msgs as P

#: the recording's marker of the mission start
MISSION_START_TOPIC = "/spaceval/mission_start"
ARDUSUB_ODOMETRY_TOPIC = "/ardusub/odometry"
ARDUSUB_WRENCH_TOPIC = "/ardusub/wrench"
_HEADER_MSG = ("builtin_interfaces/Time stamp\nstring frame_id\n" + "=" * 80 +
               "\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n")


def _typestore() -> Any:
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _vec(T: Any, a: np.ndarray) -> Any:
    return T["geometry_msgs/msg/Vector3"](x=float(a[0]), y=float(a[1]), z=float(a[2]))


def _stamp(ts: Any, seconds: float) -> Any:
    sec = int(seconds // 1)
    return ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=min(999_999_999, int(round((seconds - sec) * 1e9))))


class _Mcap:
    """An MCAP writer with one schema per type and one channel per topic (ROS 2 profile, CDR)."""

    def __init__(self, f: Any) -> None:
        from mcap.writer import Writer

        self.wr = Writer(f)
        self.wr.start(profile="ros2", library="spaceval")
        self.schemas: dict[str, int] = {}
        self.channels: dict[str, int] = {}

    def add(self, topic: str, type_name: str, msgdef: str, raw: bytes, wall_ns: int) -> None:
        if type_name not in self.schemas:
            self.schemas[type_name] = self.wr.register_schema(name=type_name, encoding="ros2msg", data=msgdef.encode())
        if topic not in self.channels:
            self.channels[topic] = self.wr.register_channel(topic=topic, message_encoding="cdr",
                                                            schema_id=self.schemas[type_name])
        self.wr.add_message(self.channels[topic], log_time=wall_ns, data=raw, publish_time=wall_ns)

    def mission_start(self, seconds: float, wall_ns: int) -> None:
        ts = _typestore()
        raw = bytes(ts.serialize_cdr(ts.types["std_msgs/msg/Header"](stamp=_stamp(ts, seconds), frame_id="mission_start"),
                                     "std_msgs/msg/Header"))
        self.add(MISSION_START_TOPIC, "std_msgs/msg/Header", _HEADER_MSG, raw, wall_ns)

    def finish(self) -> None:
        self.wr.finish()


def _start_wall_ns(received: list[tuple[float, int, np.ndarray, Any]], seconds: float, fallback: int) -> int:
    """The wall time [ns] at which the vehicle clock read ``seconds``: that of the pose received with the
    nearest stamp (µs), moved by the difference. The marker then has the poses' own receive-minus-stamp offset, so
    ``judge``'s clock alignment keeps it where it is (stamped with the file's first receive time it was moved to
    the first pose: a false FAIL)."""
    if not received:
        return fallback
    stamps = np.array([r[1] for r in received], float) * 1e-6
    k = int(np.argmin(np.abs(stamps - seconds)))
    return int(round((received[k][0] + (seconds - stamps[k])) * 1e9))


def _write_mcap(path: Path, entries: list[tuple[float, str, str, str, bytes]],
                received: list[tuple[float, int, np.ndarray, Any]], mission_start_s: float | None) -> None:
    """``entries`` (wall time [s], topic, ROS type, its ``.msg`` text, CDR bytes) into one MCAP file by wall time,
    after the mission-start marker (:func:`_start_wall_ns`) when the start is known."""
    entries = sorted(entries, key=lambda e: e[0])
    with open(path, "wb") as f:
        out = _Mcap(f)
        if mission_start_s is not None:
            out.mission_start(mission_start_s, _start_wall_ns(received, mission_start_s,
                                                              int(entries[0][0] * 1e9) - 1 if entries else 0))
        for wall, topic, type_name, msgdef, raw in entries:
            out.add(topic, type_name, msgdef, raw, int(wall * 1e9))
        out.finish()


def write_px4(path: Path, link: Any, received: list[tuple[float, int, np.ndarray, Any]],
              mission_start_s: float | None = None) -> None:
    """Every sample ``link`` (a :class:`~spaceval.bridge.vehicle.Px4Link`) sent (``link.sent``) and every odometry
    sample received (each stamp once: a waiting lockstep vehicle repeats its current one) into one MCAP file by
    wall time, with the ``.msg`` text of :mod:`spaceval.bridge.px4_msgs` as schemas."""
    entries = [(w, topic, s) for w, topic, s in link.sent]
    last = -1
    for w, stamp, _, msg in received:
        if stamp > last:
            entries.append((w, link.topics.odometry, msg))
            last = stamp
    rows = []
    for wall, topic, sample in entries:
        key = type(sample).__name__.rstrip("_")
        table = key if key in P.FIELDS else next(k for k in P.FIELDS if P.dds_type(k).endswith(f"::{key}_"))
        rows.append((wall, "/" + topic[3:], P.ros_type(table), P.msg_text(table), sample.serialize()))
    _write_mcap(path, rows, received, mission_start_s)


def write_mavlink(path: Path, received: list[tuple[float, int, np.ndarray, Any]],
                  wrenches: list[tuple[float, int, np.ndarray]], mission_start_s: float | None = None) -> None:
    """The pose samples ``received`` (``(wall, stamp µs, 13-state ENU/FLU, raw)``, each stamp once) as
    ``nav_msgs/msg/Odometry`` and the expected wrenches ``(wall, stamp µs of the pose answered, FLU wrench (6,))``
    as ``geometry_msgs/msg/WrenchStamped`` into one MCAP file by wall time (see the module docstring)."""
    ts = _typestore()
    T = ts.types
    odom_def, _ = ts.generate_msgdef("nav_msgs/msg/Odometry", ros_version=2)
    wrench_def, _ = ts.generate_msgdef("geometry_msgs/msg/WrenchStamped", ros_version=2)
    zeros36 = np.zeros(36)
    entries: list[tuple[float, str, str, str, bytes]] = []
    last = -1
    for wall, stamp, x, _ in received:
        if stamp <= last:
            continue
        last = stamp
        header = T["std_msgs/msg/Header"](stamp=_stamp(ts, stamp * 1e-6), frame_id="world")
        pose = T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(x[0]), y=float(x[1]), z=float(x[2])),
            orientation=T["geometry_msgs/msg/Quaternion"](x=float(x[4]), y=float(x[5]), z=float(x[6]), w=float(x[3])))
        msg = T["nav_msgs/msg/Odometry"](
            header=header, child_frame_id="base_link",
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=zeros36),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](
                twist=T["geometry_msgs/msg/Twist"](linear=_vec(T, x[7:10]), angular=_vec(T, x[10:13])), covariance=zeros36))
        entries.append((wall, ARDUSUB_ODOMETRY_TOPIC, "nav_msgs/msg/Odometry", odom_def,
                        bytes(ts.serialize_cdr(msg, "nav_msgs/msg/Odometry"))))
    for wall, stamp, w in wrenches:
        header = T["std_msgs/msg/Header"](stamp=_stamp(ts, stamp * 1e-6), frame_id="base_link")
        msg = T["geometry_msgs/msg/WrenchStamped"](header=header, wrench=T["geometry_msgs/msg/Wrench"](
            force=_vec(T, w[0:3]), torque=_vec(T, w[3:6])))
        entries.append((wall, ARDUSUB_WRENCH_TOPIC, "geometry_msgs/msg/WrenchStamped", wrench_def,
                        bytes(ts.serialize_cdr(msg, "geometry_msgs/msg/WrenchStamped"))))
    _write_mcap(path, entries, received, mission_start_s)


def write_tlog(path: Path, messages: list[tuple[float, Any]]) -> None:
    """MAVLink messages ``(wall time [s], pymavlink message)`` as a telemetry log (``.tlog``: each message's
    bytes after its 64-bit big-endian receive time in µs since the epoch, as MAVProxy and QGroundControl write
    it), in time order."""
    with open(path, "wb") as f:
        for wall, msg in sorted(messages, key=lambda e: e[0]):
            buf = msg.get_msgbuf()
            if buf:
                f.write(struct.pack(">Q", int(wall * 1e6)) + bytes(buf))
