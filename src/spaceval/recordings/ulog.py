"""PX4's own flight log (ULog, ``.ulg``) as a :class:`~spaceval.recordings.series.Recording`, read with ``pyulog``.

Topics per role (defaults in brackets; docs/judge.md, "Autopilot logs", has the full map):

=================  ===========================================================================================
role               topics and fields
=================  ===========================================================================================
pose               [``vehicle_odometry``] or any topic of its layout (``vehicle_mocap_odometry``,
                   ``vehicle_visual_odometry``): ``position[3]`` NED m, ``q[4]`` FRD → NED, ``velocity[3]`` NED
                   m/s and ``angular_velocity[3]`` FRD rad/s (the twist, used when every sample has one; else it is
                   derived from the poses), ``pose_frame``/``velocity_frame`` must be NED (1);
                   or ``vehicle_local_position`` (``x y z`` NED m) with the attitude ``q[4]`` of
                   ``vehicle_attitude`` interpolated (slerp) to its stamps (no twist: derived)
measurement        as pose [the pose topic]
wrench             [``vehicle_thrust_setpoint``] ``xyz[3]`` with ``vehicle_torque_setpoint`` ``xyz[3]`` of the
                   same ``timestamp_sample``, normalised FRD, times the platform's setpoint scales
thrusters          ``actuator_motors`` ``control[12]`` (normalised thrust per motor, NaN: stopped) → thruster
                   forces through the platform's thruster limits → the wrench ``u = G f``
start              any topic: its first message's ``timestamp`` marks the mission start
=================  ===========================================================================================

Stamps are ``timestamp_sample`` where the topic has it (when the data was sampled), else ``timestamp``; both are
µs since the autopilot booted, one clock for the whole log (a ULog has no receive times: clock offsets between
topics cannot be estimated, ``--clock-offset`` declares them). The mission start is ``--start`` seconds after the
first pose sample, or a start topic's first message. Every failure (no such file, not a ULog, a damaged file, a
missing topic or field, a topic with several instances and no ``.N``, odometry in another frame) is a
:class:`~spaceval.errors.SpacevalError` naming the file and the topic.
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.recordings.autopilot import (
    LogTopics,
    attitude_at,
    pick_instance,
    quat_ned_pose,
    quiet,
    split_instance,
    us_to_ns,
)
from spaceval.recordings.px4 import FRAME_NED, motor_forces, odometry_enu, pair_setpoints
from spaceval.recordings.series import Recording, Series

DEFAULTS = LogTopics(pose="vehicle_odometry", wrench="vehicle_thrust_setpoint")
ATTITUDE = "vehicle_attitude"
ODOMETRY_FIELDS = ("position", "q", "velocity", "angular_velocity")


def _errors() -> tuple[type[BaseException], ...]:
    from pyulog.core import ULogException

    return (ULogException, struct.error, ValueError, IndexError, KeyError, OverflowError, UnicodeDecodeError,
            OSError, EOFError)


class _Log:
    """The parsed log: datasets by (name, multi_id), and how to name them in errors."""

    def __init__(self, path: Path, names: list[str] | None) -> None:
        from pyulog import ULog

        self.path = path
        if not path.exists():
            raise SpacevalError("recording not found", where=str(path))
        if path.is_dir():
            raise SpacevalError("is a directory, not a ULog file", where=str(path))
        try:
            with path.open("rb") as fh, quiet():
                ulog = ULog(fh, names, disable_str_exceptions=True)
        except _errors() as exc:
            raise SpacevalError(f"not a readable ULog ({type(exc).__name__}: {exc})", where=str(path)) from None
        if ulog.file_corruption:
            raise SpacevalError("the ULog is damaged: pyulog found corrupt data (a message of the wrong size, "
                                "an unknown message id, or bytes skipped to the next sync marker)", where=str(path))
        self.data = {(d.name, d.multi_id): d for d in ulog.data_list}
        self.filtered = names is not None

    def topics_text(self) -> str:
        """The topics in the file, for an error message (parses the file again, unfiltered)."""
        log = _Log(self.path, None) if self.filtered else self
        names = sorted({n for n, _ in log.data})
        return ", ".join(names) if names else "none"

    def dataset(self, topic: str, role: str) -> tuple[str, Any]:
        """(the topic's display name, its pyulog dataset) for ``topic`` (``NAME`` or ``NAME.N``)."""
        name, _ = split_instance(topic)
        inst = [m for n, m in self.data if n == name]
        if not inst:
            raise SpacevalError(f"no topic {name} for the {role} (topics in the log: {self.topics_text()})",
                                where=str(self.path))
        k = pick_instance(topic, inst, str(self.path))
        shown = name if len(inst) == 1 else f"{name}.{k}"
        return shown, self.data[(name, k)]


def _field(d: Any, name: str, src: str, size: int = 0) -> np.ndarray:
    """Field ``name`` of dataset ``d`` as floats ((n,) or, with ``size``, the array ``name[0..size-1]`` as (n, size))."""
    keys = [f"{name}[{i}]" for i in range(size)] if size else [name]
    missing = [k for k in keys if k not in d.data]
    if missing:
        have = sorted({k.split("[")[0] for k in d.data})
        raise SpacevalError(f"no field '{missing[0]}' (fields: {', '.join(have)})", where=src)
    cols = [np.asarray(d.data[k], float) for k in keys]
    return np.column_stack(cols) if size else cols[0]


def _stamps(d: Any) -> np.ndarray:
    """``timestamp_sample`` where the topic has it, else ``timestamp`` [µs] -> ns."""
    key = "timestamp_sample" if "timestamp_sample" in d.data else "timestamp"
    return us_to_ns(np.asarray(d.data[key], np.int64))


def _is_odometry(d: Any) -> bool:
    return all(f"{f}[0]" in d.data for f in ("position", "q"))


def _pose_series(log: _Log, topic: str, role: str) -> Series:
    """The pose (or measurement) of ``topic``: an odometry topic, or ``vehicle_local_position`` + attitude."""
    shown, d = log.dataset(topic, role)
    src = f"{log.path}:{shown}"
    t = _stamps(d)
    if _is_odometry(d):
        position, q = _field(d, "position", src, 3), _field(d, "q", src, 4)
        vel, rates = _field(d, "velocity", src, 3), _field(d, "angular_velocity", src, 3)
        with_twist = bool(np.isfinite(vel).all() and np.isfinite(rates).all())
        frames = [f for f in ("pose_frame", "velocity_frame") if with_twist or f == "pose_frame"]
        for f in frames:
            v = _field(d, f, src)
            bad = v != FRAME_NED
            if bad.any():
                k = int(np.argmax(bad))
                raise SpacevalError(f"{f} = {int(v[k])} at timestamp {t[k] // 1000} µs: spaceval reads NED pose and "
                                    "NED velocity (frames 1 and 1)", where=src)
        if not with_twist:  # a mocap odometry without velocity: the pose only, the twist derived from it
            return Series(role, src, t, quat_ned_pose(position, q))
        pose, twist = odometry_enu(position, q, vel, rates)
        return Series(role, src, t, pose, twist)
    if not all(k in d.data for k in ("x", "y", "z")):
        have = sorted({k.split("[")[0] for k in d.data})
        raise SpacevalError(f"topic {shown} is neither an odometry (position[3], q[4]) nor a local position (x, y, z) "
                            f"(fields: {', '.join(have)})", where=str(log.path))
    position = np.column_stack([_field(d, k, src) for k in ("x", "y", "z")])
    att_shown, a = log.dataset(ATTITUDE, f"attitude of {shown}")
    inside, q, _ = attitude_at(_stamps(a), _field(a, "q", f"{log.path}:{att_shown}", 4), t,
                               f"{log.path}:{att_shown}")
    if not inside.any():
        raise SpacevalError(f"no {shown} sample within the {att_shown} samples' time span", where=src)
    return Series(role, f"{src}+{att_shown}", t[inside], quat_ned_pose(position[inside], q))


def _wrench_series(log: _Log, topics: LogTopics, platform: Callable[[], Any]) -> Series:
    if topics.thrusters:
        shown, d = log.dataset(topics.thrusters, "thrusters")
        src = f"{log.path}:{shown}"
        plat = platform()
        m = plat.thrusters.count
        ncols = sum(1 for k in d.data if k.startswith("control["))
        control = _field(d, "control", src, ncols) if ncols else _field(d, "control", src, 1)
        t = _stamps(d)
        try:
            f = motor_forces(control, plat.thrusters.min, plat.thrusters.max)
        except ValueError as exc:
            raise SpacevalError(f"{exc} ({m} thrusters in {plat.name}'s file, in its order)", where=src) from None
        return Series("wrench", src, t, f @ plat.G.T)
    topic = topics.wrench or DEFAULTS.wrench
    name, inst = split_instance(topic)
    if "thrust" not in name:
        raise SpacevalError(f"the wrench must be a thrust setpoint topic (vehicle_thrust_setpoint), paired with its "
                            f"torque setpoint; not {name} (per-motor commands: --thruster-topic)", where=str(log.path))
    shown, d = log.dataset(topic, "wrench")
    src = f"{log.path}:{shown}"
    partner = name.replace("thrust", "torque") + ("" if inst is None else f".{inst}")
    _, dq = log.dataset(partner, "torque setpoints")
    t_th, t_tq = _stamps(d), _stamps(dq)
    th, tq = _field(d, "xyz", src, 3), _field(dq, "xyz", f"{log.path}:{partner}", 3)
    keep, w = pair_setpoints(t_th, th, t_tq, tq, platform().setpoint_scales)
    if not keep:
        raise SpacevalError(f"no thrust setpoint has a torque setpoint ({partner}) of the same timestamp_sample",
                            where=src)
    return Series("wrench", src, t_th[keep], w)


def read_ulog(path: str | Path, topics: LogTopics | None = None, platform: Callable[[], Any] | None = None
              ) -> Recording:
    """Read a ULog (module docstring). ``platform``: a function returning the tested
    :class:`~spaceval.platforms.Platform` (its setpoint scales and thrusters; called only when needed)."""
    topics = topics or LogTopics()
    p = Path(path)
    pose_t = topics.pose or DEFAULTS.pose
    meas_t = topics.measurement if topics.measurement and topics.measurement != pose_t else None
    names = [split_instance(x)[0] for x in (pose_t, meas_t, topics.thrusters, topics.start) if x]
    if not topics.thrusters:
        w = split_instance(topics.wrench or DEFAULTS.wrench)[0]
        names += [w, w.replace("thrust", "torque")]
    names.append(ATTITUDE)
    log = _Log(p, sorted(set(names)))

    def tested() -> Any:
        if platform is None:
            raise SpacevalError("PX4 setpoints and motor commands need the tested platform", where=str(p))
        return platform()

    pose = _pose_series(log, pose_t, "pose")
    series = {"pose": Series("pose", pose.source, pose.t_ns, pose.values)}  # δ and ρ: the pose alone
    if meas_t:
        series["measurement"] = _pose_series(log, meas_t, "measurement")
    elif pose.twist is not None:  # an odometry pose topic: its twist feeds the EKF
        series["measurement"] = Series("measurement", pose.source, pose.t_ns, pose.values, pose.twist)
    series["wrench"] = _wrench_series(log, topics, tested)
    for r, s in series.items():
        if len(s) == 0:
            raise SpacevalError(f"no messages on the {r} topic", where=s.source)
    rec = Recording(str(p), "ulog", series)
    if topics.start:
        shown, d = log.dataset(topics.start, "start")
        ts = np.asarray(d.data["timestamp"], np.int64)
        rec.start_ns, rec.start_source = int(ts.min()) * 1000, f"{p}:{shown}"
    return rec
