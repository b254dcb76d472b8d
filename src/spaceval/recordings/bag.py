"""ROS 2 bags (sqlite3 ``.db3`` and ``.mcap`` storage) in and out, through ``rosbags`` (pure Python, no ROS).

Reading (:func:`read_bag`) takes a bag directory (with ``metadata.yaml``) or a single ``.db3``/``.mcap`` file
and the topic names of :class:`BagTopics`. Accepted message types per role:

=================  ==============================================================================
role               types
=================  ==============================================================================
pose, measurement  ``geometry_msgs/msg/PoseStamped``, ``nav_msgs/msg/Odometry`` (its twist is the body
                   twist, used by the EKF), ``geometry_msgs/msg/PoseWithCovarianceStamped``,
                   ``geometry_msgs/msg/TransformStamped``
wrench             ``geometry_msgs/msg/WrenchStamped`` (body wrench applied), ``geometry_msgs/msg/Wrench``
thrusters          ``std_msgs/msg/Float64MultiArray`` / ``Float32MultiArray``: thruster forces [N], turned
                   into the body wrench through the platform's allocation matrix ``G`` (``u = G f``)
space_wrench       as wrench (the spacecraft wrench before feedback equivalence, optional)
PX4 (``spaceval fly``'s ``recording.mcap``, or a bag of PX4's topics): ``px4_msgs/msg/VehicleOdometry`` as pose and
                   measurement (NED/FRD, stamps ``timestamp_sample`` µs; converted to ENU/FLU here), and
                   ``px4_msgs/msg/VehicleThrustSetpoint`` as the wrench, paired by ``timestamp_sample`` with the
                   ``vehicle_torque_setpoint`` topic beside it and scaled by the platform's setpoint scales
start              any type: the first message marks the mission start (its header stamp if it has one)
=================  ==============================================================================

Times are the header stamps (``header.stamp``); messages without a header use the bag's receive time.
Every failure (missing file or topic, wrong type, unreadable storage, a message that does not decode) is a
:class:`~spaceval.errors.SpacevalError` naming the file, the topic and, for a message, its receive time.

Writing (:func:`write_bag`) puts a :class:`~spaceval.recordings.series.Recording` into a new bag directory
(what the tests judge) and :func:`write_messages` any list of messages (the plan export).
"""

from __future__ import annotations

import sqlite3
import struct
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.recordings.series import Recording, Series

PX4_ODOMETRY = "px4_msgs/msg/VehicleOdometry"
PX4_THRUST, PX4_TORQUE = "px4_msgs/msg/VehicleThrustSetpoint", "px4_msgs/msg/VehicleTorqueSetpoint"
POSE_TYPES = ("geometry_msgs/msg/PoseStamped", "nav_msgs/msg/Odometry", "geometry_msgs/msg/PoseWithCovarianceStamped",
              "geometry_msgs/msg/TransformStamped", PX4_ODOMETRY)
WRENCH_TYPES = ("geometry_msgs/msg/WrenchStamped", "geometry_msgs/msg/Wrench", PX4_THRUST)
THRUSTER_TYPES = ("std_msgs/msg/Float64MultiArray", "std_msgs/msg/Float32MultiArray")
STORAGES = ("mcap", "sqlite3")


@dataclass
class BagTopics:
    """Which topics of a bag carry which role, and the frames they were recorded in.

    ``measurement=None``: the EKF uses the pose topic. Exactly one of ``wrench`` and ``thrusters`` is used
    (``thrusters`` wins when given). ``world``: ``enu`` or ``ned`` (pose and measurement topics, body frame
    FLU or FRD with it); ``body``: ``flu`` or ``frd`` (wrench topics).
    """

    pose: str = "/mocap/pose"
    measurement: str | None = None
    wrench: str | None = "/cmd/wrench"
    thrusters: str | None = None
    space_wrench: str | None = None
    start: str | None = None
    world: str = "enu"
    body: str = "flu"


def _typestore():
    from rosbags.typesys import Stores, get_typestore

    return get_typestore(Stores.ROS2_HUMBLE)


def _errors() -> tuple[type[BaseException], ...]:
    from rosbags.rosbag2 import ReaderError
    from rosbags.serde import SerdeError
    from rosbags.typesys import TypesysError

    # a damaged record (bytes flipped in a chunk, a corrupt length field) surfaces from the readers and the
    # deserialiser as any of these; MemoryError and OverflowError come from a length that asks for more than exists
    return (ReaderError, SerdeError, TypesysError, sqlite3.Error, struct.error, ValueError, KeyError, OSError,
            UnicodeDecodeError, EOFError, AssertionError, OverflowError, MemoryError, IndexError)


def _what(exc: BaseException) -> str:
    """The reader's complaint in a few words (a MemoryError carries none: a damaged length field)."""
    if isinstance(exc, MemoryError):
        return "a record's length field asks for more memory than the machine has: the file is damaged"
    return f"{type(exc).__name__}: {exc}"


def _stamp_ns(header: Any) -> int:
    """The header stamp [ns]; a stamp ROS 2 cannot hold (``nanosec`` outside [0, 10⁹), negative ``sec``) is a
    ``ValueError``."""
    sec, nsec = int(header.stamp.sec), int(header.stamp.nanosec)
    if not 0 <= nsec < 1_000_000_000:
        raise ValueError(f"invalid header stamp: nanosec = {nsec} (must be in [0, 999999999])")
    if sec < 0:
        raise ValueError(f"invalid header stamp: sec = {sec} is negative")
    return sec * 1_000_000_000 + nsec


def _pose_of(msg: Any, msgtype: str) -> tuple[list[float], list[float] | None, str]:
    """(pose [p, q], twist or None, frame_id) of a pose-carrying message."""
    twist = None
    if msgtype == "geometry_msgs/msg/TransformStamped":
        tr, r = msg.transform.translation, msg.transform.rotation
        return [tr.x, tr.y, tr.z, r.w, r.x, r.y, r.z], None, msg.header.frame_id
    if msgtype == "geometry_msgs/msg/PoseStamped":
        pose = msg.pose
    else:  # Odometry, PoseWithCovarianceStamped
        pose = msg.pose.pose
    if msgtype == "nav_msgs/msg/Odometry":
        lin, ang = msg.twist.twist.linear, msg.twist.twist.angular
        twist = [lin.x, lin.y, lin.z, ang.x, ang.y, ang.z]
    p, q = pose.position, pose.orientation
    return [p.x, p.y, p.z, q.w, q.x, q.y, q.z], twist, msg.header.frame_id


def _open(path: Path):
    from rosbags.rosbag2 import Reader

    if not path.exists():
        raise SpacevalError("recording not found", where=str(path))
    try:
        reader = Reader(path)
        reader.open()
    except _errors() as exc:
        raise SpacevalError(f"not a readable ROS 2 bag ({_what(exc)})", where=str(path)) from None
    return reader


def bag_format(path: Path) -> str:
    """``mcap`` or ``sqlite3`` by the storage files of ``path``."""
    if path.is_dir():
        files = [p.suffix for p in path.iterdir()]
        return "mcap" if ".mcap" in files else "sqlite3"
    return "mcap" if path.suffix == ".mcap" else "sqlite3"


def _px4_pose(msg: Any) -> tuple[list[float], list[float]]:
    """A ``VehicleOdometry`` (NED/FRD) as ([p, q], [v_B, ω_B]) in ENU/FLU (:mod:`spaceval.recordings.px4`)."""
    from spaceval.recordings.px4 import check_odometry_frames, odometry_enu

    check_odometry_frames(msg.pose_frame, msg.velocity_frame)
    pose, twist = odometry_enu(msg.position, msg.q, msg.velocity, msg.angular_velocity)
    return pose[0].tolist(), twist[0].tolist()


def read_bag(path: str | Path, topics: BagTopics | None = None, thruster_allocation: np.ndarray | None = None,
             setpoint_scales: Any = None) -> Recording:
    """Read the roles of ``topics`` from the bag at ``path`` (see the module docstring); ``setpoint_scales``: the
    platform's PX4 setpoint scales (thrust (3) N, torque (3) N·m), or a function returning them (called only for
    a PX4 setpoint wrench topic)."""
    topics = topics or BagTopics()
    path = Path(path)
    ts = _typestore()
    reader = _open(path)
    errors = _errors()
    try:
        conns = {c.topic: c for c in reader.connections}
        all_conns: dict[str, list[Any]] = {}
        for c in reader.connections:
            all_conns.setdefault(c.topic, []).append(c)
        available = ", ".join(f"{t} ({c.msgtype})" for t, c in sorted(conns.items())) or "none"
        wanted: dict[str, tuple[str, tuple[str, ...] | None]] = {"pose": (topics.pose, POSE_TYPES)}
        if topics.measurement and topics.measurement != topics.pose:
            wanted["measurement"] = (topics.measurement, POSE_TYPES)
        if topics.thrusters:
            if thruster_allocation is None:
                raise SpacevalError("thruster commands need the platform's allocation matrix", where=str(path))
            wanted["thrusters"] = (topics.thrusters, THRUSTER_TYPES)
        elif topics.wrench:
            wanted["wrench"] = (topics.wrench, WRENCH_TYPES)
        if topics.space_wrench:
            wanted["space_wrench"] = (topics.space_wrench, WRENCH_TYPES)
        if topics.start:
            wanted["start"] = (topics.start, None)
        wc = conns.get(topics.wrench or "")
        if "wrench" in wanted and wc is not None and wc.msgtype == PX4_THRUST:
            if setpoint_scales is None:
                raise SpacevalError("PX4 setpoints need the platform's setpoint scales", where=str(path))
            if callable(setpoint_scales):
                setpoint_scales = setpoint_scales()
            wanted["torque"] = (topics.wrench.replace("vehicle_thrust_setpoint", "vehicle_torque_setpoint"),
                                (PX4_TORQUE,))
        for role, (topic, types) in wanted.items():
            c = conns.get(topic)
            if c is None:
                raise SpacevalError(f"no topic {topic} for the {role} (topics in the bag: {available})",
                                    where=str(path))
            kinds = sorted({x.msgtype for x in all_conns[topic]})
            if len(kinds) > 1:
                # one topic, one type: which of them is the pose (or the wrench) would be a guess
                raise SpacevalError(f"topic {topic} has {len(all_conns[topic])} connections of different types "
                                    f"({', '.join(kinds)}): one topic must carry one message type", where=str(path))
            if types is not None and c.msgtype not in types:
                raise SpacevalError(f"topic {topic} has type {c.msgtype}; the {role} must be one of "
                                    f"{', '.join(types)}", where=str(path))
            if c.msgtype not in ts.types:
                try:
                    from rosbags.typesys import get_types_from_msg

                    ts.register(get_types_from_msg(c.msgdef.data, c.msgtype))
                except errors as exc:
                    raise SpacevalError(f"cannot decode type {c.msgtype} of topic {topic} ({exc})",
                                        where=str(path)) from None
        by_topic: dict[str, list[str]] = {}
        for role, (topic, _) in wanted.items():
            by_topic.setdefault(topic, []).append(role)
        rows: dict[str, dict[str, list]] = {r: {"t": [], "recv": [], "v": [], "tw": []} for r in wanted}
        frames: dict[str, str] = {}
        stamped: dict[str, bool] = {}
        start_done = False
        sel = [c for t in by_topic for c in all_conns[t]]  # every connection of the topic (one type)
        it = reader.messages(connections=sel)
        while True:
            try:
                item = next(it)
            except StopIteration:
                break
            except errors as exc:
                raise SpacevalError(f"the bag's storage is corrupt ({_what(exc)})",
                                    where=str(path)) from None
            conn, recv, raw = item
            try:
                msg = ts.deserialize_cdr(raw, conn.msgtype)
            except errors as exc:
                raise SpacevalError(f"message at receive time {recv / 1e9:.9f} s does not decode as {conn.msgtype} "
                                    f"({exc})", where=f"{path}:{conn.topic}") from None
            # a std_msgs/msg/Header is its own header (the start markers of write_bag and spaceval fly)
            header = msg if conn.msgtype == "std_msgs/msg/Header" else getattr(msg, "header", None)
            px4_us = getattr(msg, "timestamp_sample", None) if conn.msgtype.startswith("px4_msgs/") else None
            try:
                if header is not None:
                    _stamp_ns(header)
            except ValueError as exc:
                raise SpacevalError(f"message at receive time {recv / 1e9:.9f} s: {exc}",
                                    where=f"{path}:{conn.topic}") from None
            for role in by_topic[conn.topic]:
                r = rows[role]
                if role == "start":
                    if start_done:
                        continue
                    start_done = True
                    stamped[role] = header is not None
                    r["t"].append(_stamp_ns(header) if header is not None else recv)
                    r["recv"].append(recv)
                    continue
                stamped[role] = header is not None or px4_us is not None
                r["t"].append(_stamp_ns(header) if header is not None else
                              int(px4_us) * 1000 if px4_us is not None else recv)
                r["recv"].append(recv)
                if role in ("pose", "measurement") and conn.msgtype == PX4_ODOMETRY:
                    try:
                        v, tw = _px4_pose(msg)
                    except ValueError as exc:
                        raise SpacevalError(f"message at receive time {recv / 1e9:.9f} s: {exc}",
                                            where=f"{path}:{conn.topic}") from None
                    frames[role] = "px4_ned_converted"
                    r["v"].append(v)
                    r["tw"].append(tw)
                elif role in ("pose", "measurement"):
                    v, tw, frame = _pose_of(msg, conn.msgtype)
                    frames.setdefault(role, frame)
                    r["v"].append(v)
                    r["tw"].append(tw)
                elif role == "wrench" and conn.msgtype == PX4_THRUST or role == "torque":
                    r["v"].append([float(v) for v in msg.xyz])
                elif role == "thrusters":
                    f = np.asarray(msg.data, float)
                    if f.size != thruster_allocation.shape[1]:
                        raise SpacevalError(f"message at receive time {recv / 1e9:.9f} s has {f.size} thruster "
                                            f"values, the platform has {thruster_allocation.shape[1]} thrusters",
                                            where=f"{path}:{conn.topic}")
                    r["v"].append((thruster_allocation @ f).tolist())
                else:
                    w = msg.wrench if header is not None else msg
                    r["v"].append([w.force.x, w.force.y, w.force.z, w.torque.x, w.torque.y, w.torque.z])
    finally:
        reader.close()

    fmt = bag_format(path)
    series: dict[str, Series] = {}
    start = None
    if "torque" in rows:  # PX4 setpoints: thrust and torque paired by stamp, scaled, FRD -> FLU
        _pair_px4_setpoints(rows, setpoint_scales, f"{path}:{wanted['wrench'][0]}")
        del rows["torque"]
    for role, r in rows.items():
        topic = wanted[role][0]
        src = f"{path}:{topic}"
        if not r["t"]:
            raise SpacevalError(f"no messages on topic {topic} (the {role})", where=str(path))
        if role == "start":
            start = (r["t"][0], r["recv"][0], stamped[role], topic)
            continue
        frame = frames.get(role, "")
        world = topics.world if role in ("pose", "measurement") else "enu"
        body = "flu" if r.get("px4") else topics.body  # PX4 setpoints: converted from FRD above
        if frame == "px4_ned_converted":
            world, frame = "enu", ""  # converted from NED/FRD above
        if role in ("pose", "measurement") and world == "enu" and frame.lower().endswith("ned"):
            raise SpacevalError(f"frame_id '{frame}' says NED but the topic is declared ENU: pass the NED "
                                f"declaration (--world-frame ned)", where=src)
        tw = None
        if role in ("pose", "measurement") and all(x is not None for x in r["tw"]):
            tw = np.asarray(r["tw"], float)
        name = "wrench" if role == "thrusters" else role
        series[name] = Series(name, src, np.asarray(r["t"], np.int64), np.asarray(r["v"], float),
                              tw if role == "measurement" or (role == "pose" and "measurement" not in rows) else None,
                              np.asarray(r["recv"], np.int64), world, body, stamped[role])
    if "wrench" not in series:
        raise SpacevalError("no wrench topic given (--wrench-topic or --thruster-topic)", where=str(path))
    if "measurement" not in series and series["pose"].twist is not None:
        # an Odometry pose topic: its twist feeds the EKF
        p = series["pose"]
        series["measurement"] = Series("measurement", p.source, p.t_ns, p.values, p.twist, p.recv_ns, p.world,
                                       p.body, p.stamped)
        series["pose"] = Series("pose", p.source, p.t_ns, p.values, None, p.recv_ns, p.world, p.body, p.stamped)
    rec = Recording(str(path), fmt, series)
    if start is not None:
        rec.start_ns, rec.start_recv_ns, rec.start_stamped, rec.start_source = start[0], start[1], start[2], \
            f"{path}:{start[3]}"
    return rec


def _pair_px4_setpoints(rows: dict[str, dict[str, list]], scales: Any, src: str) -> None:
    """Replace the wrench rows (PX4 thrust setpoints) by full FLU body wrenches: each thrust setpoint with the
    torque setpoint of the same ``timestamp_sample`` (the last of repeats), times the setpoint scales
    (:func:`spaceval.recordings.px4.pair_setpoints`)."""
    from spaceval.recordings.px4 import pair_setpoints

    th, tq = rows["wrench"], rows["torque"]
    keep, w = pair_setpoints(th["t"], th["v"], tq["t"], tq["v"], scales)
    if not keep:
        raise SpacevalError("no thrust setpoint has a torque setpoint of the same timestamp_sample", where=src)
    rows["wrench"] = {"t": [th["t"][i] for i in keep], "recv": [th["recv"][i] for i in keep], "v": w.tolist(),
                      "tw": [None] * len(keep), "px4": True}


# --- writing -------------------------------------------------------------------------------------------------


class MessageFactory:
    """Builds the few message types spaceval writes, from plain numbers (rosbags' Humble type store)."""

    def __init__(self) -> None:
        self.ts = _typestore()
        self.T = self.ts.types

    def time(self, ns: int) -> Any:
        return self.T["builtin_interfaces/msg/Time"](sec=int(ns // 1_000_000_000), nanosec=int(ns % 1_000_000_000))

    def duration(self, ns: int) -> Any:
        return self.T["builtin_interfaces/msg/Duration"](sec=int(ns // 1_000_000_000),
                                                         nanosec=int(ns % 1_000_000_000))

    def header(self, ns: int, frame: str) -> Any:
        return self.T["std_msgs/msg/Header"](stamp=self.time(ns), frame_id=frame)

    def vector3(self, v: Sequence[float]) -> Any:
        return self.T["geometry_msgs/msg/Vector3"](x=float(v[0]), y=float(v[1]), z=float(v[2]))

    def pose(self, v: Sequence[float]) -> Any:
        T = self.T
        return T["geometry_msgs/msg/Pose"](
            position=T["geometry_msgs/msg/Point"](x=float(v[0]), y=float(v[1]), z=float(v[2])),
            orientation=self.quaternion(v[3:7]))

    def quaternion(self, q: Sequence[float]) -> Any:
        return self.T["geometry_msgs/msg/Quaternion"](x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0]))

    def twist(self, v: Sequence[float]) -> Any:
        return self.T["geometry_msgs/msg/Twist"](linear=self.vector3(v[0:3]), angular=self.vector3(v[3:6]))

    def pose_stamped(self, ns: int, frame: str, v: Sequence[float]) -> Any:
        return self.T["geometry_msgs/msg/PoseStamped"](header=self.header(ns, frame), pose=self.pose(v))

    def odometry(self, ns: int, frame: str, child: str, v: Sequence[float], tw: Sequence[float]) -> Any:
        T = self.T
        return T["nav_msgs/msg/Odometry"](
            header=self.header(ns, frame), child_frame_id=child,
            pose=T["geometry_msgs/msg/PoseWithCovariance"](pose=self.pose(v), covariance=np.zeros(36)),
            twist=T["geometry_msgs/msg/TwistWithCovariance"](twist=self.twist(tw), covariance=np.zeros(36)))

    def wrench_stamped(self, ns: int, frame: str, u: Sequence[float]) -> Any:
        T = self.T
        return T["geometry_msgs/msg/WrenchStamped"](
            header=self.header(ns, frame),
            wrench=T["geometry_msgs/msg/Wrench"](force=self.vector3(u[0:3]), torque=self.vector3(u[3:6])))


def write_messages(path: str | Path, storage: str, messages: Iterable[tuple[str, str, int, Any]],
                   factory: MessageFactory | None = None) -> Path:
    """Write ``(topic, msgtype, receive time ns, message)`` tuples into a new bag directory ``path``.

    ``storage``: ``mcap`` or ``sqlite3``. Refuses an existing ``path`` (bags are never overwritten).
    """
    from rosbags.rosbag2 import StoragePlugin, Writer, WriterError

    if storage not in STORAGES:
        raise SpacevalError(f"unknown bag storage '{storage}' (expected one of {', '.join(STORAGES)})")
    path = Path(path)
    if path.exists():
        raise SpacevalError("exists already; bags are never overwritten", where=str(path))
    factory = factory or MessageFactory()
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    try:
        with Writer(path, version=9, storage_plugin=plugin) as w:
            conns: dict[str, Any] = {}
            for topic, msgtype, ns, msg in messages:
                c = conns.get(topic)
                if c is None:
                    c = conns[topic] = w.add_connection(topic, msgtype, typestore=factory.ts)
                w.write(c, int(ns), factory.ts.serialize_cdr(msg, msgtype))
    except WriterError as exc:
        raise SpacevalError(f"cannot write the bag ({exc})", where=str(path)) from None
    return path


def write_bag(rec: Recording, path: str | Path, storage: str = "mcap", topics: BagTopics | None = None,
              frame: str = "map", child_frame: str = "base_link") -> Path:
    """Write ``rec`` as a bag: pose as ``PoseStamped``, measurement as ``Odometry`` (with its twist), wrenches
    as ``WrenchStamped``, the start marker as a ``std_msgs/msg/Header``; stamps ``t_ns``, receive times
    ``recv_ns`` (default the stamps). Values are written as they are (no frame conversion)."""
    topics = topics or BagTopics(measurement="/odom", space_wrench="/cmd/wrench_space", start="/mission/start")
    f = MessageFactory()
    names = {"pose": topics.pose, "measurement": topics.measurement, "wrench": topics.wrench,
             "space_wrench": topics.space_wrench}
    msgs: list[tuple[int, int, str, str, Any]] = []
    for role, s in rec.series.items():
        topic = names[role]
        if topic is None:
            continue
        recv = s.t_ns if s.recv_ns is None else s.recv_ns
        for i in range(len(s)):
            ns, v = int(s.t_ns[i]), s.values[i]
            if role == "pose":
                m, typ = f.pose_stamped(ns, frame, v), "geometry_msgs/msg/PoseStamped"
            elif role == "measurement":
                tw = s.twist[i] if s.twist is not None else np.zeros(6)
                m, typ = f.odometry(ns, frame, child_frame, v, tw), "nav_msgs/msg/Odometry"
            else:
                m, typ = f.wrench_stamped(ns, child_frame, v), "geometry_msgs/msg/WrenchStamped"
            msgs.append((int(recv[i]), len(msgs), topic, typ, m))
    if rec.start_ns is not None and topics.start:
        recv = rec.start_recv_ns if rec.start_recv_ns is not None else rec.start_ns
        msgs.append((int(recv), len(msgs), topics.start, "std_msgs/msg/Header", f.header(int(rec.start_ns), frame)))
    msgs.sort(key=lambda m: (m[0], m[1]))
    return write_messages(path, storage, ((m[2], m[3], m[0], m[4]) for m in msgs), f)
