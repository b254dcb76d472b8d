"""What the readers of autopilot logs (PX4 ULog: :mod:`spaceval.recordings.ulog`; ArduPilot DataFlash and MAVLink
tlogs: :mod:`spaceval.recordings.mavlog`) share: the topic choice, instance names, Euler attitudes, stamps, and
keeping the parsing libraries' own printing off the command line.

A log topic may carry several *instances* (PX4's ``multi_id``, ArduPilot's EKF core ``C``): ``NAME`` reads the
topic when it has a single instance, ``NAME.N`` instance N (``vehicle_odometry.1``, ``XKF1.0``); a topic with
several instances and no ``.N`` is refused naming them (which one is the vehicle's would be a guess).
"""

from __future__ import annotations

import contextlib
import io
import re
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.models.frames import pose_to_enu, state_from_ned
from spaceval.models.quaternion import quat_from_euler

_INSTANCE = re.compile(r"^(?P<name>.+)\.(?P<n>\d+)$")


@dataclass
class LogTopics:
    """Which topic (PX4) or message (MAVLink, DataFlash) of an autopilot log carries which role; None: the
    format's default (docs/judge.md, "Autopilot logs"). ``thrusters`` (per-thruster commands through the
    platform's allocation) replaces ``wrench`` when given; ``start``: a topic whose first message marks the
    mission start."""

    pose: str | None = None
    measurement: str | None = None
    wrench: str | None = None
    thrusters: str | None = None
    start: str | None = None


def split_instance(topic: str) -> tuple[str, int | None]:
    """``vehicle_odometry.1`` -> (``vehicle_odometry``, 1); ``vehicle_odometry`` -> (``vehicle_odometry``, None)."""
    m = _INSTANCE.match(topic)
    if m is None:
        return topic, None
    return m.group("name"), int(m.group("n"))


def pick_instance(topic: str, instances: list[int], where: str) -> int:
    """The instance ``topic`` names (``NAME.N``) among ``instances`` of its topic, or its only one."""
    name, n = split_instance(topic)
    have = sorted(instances)
    if n is not None:
        if n not in have:
            raise SpacevalError(f"topic {name} has no instance {n} (instances: {', '.join(map(str, have))})",
                                where=where)
        return n
    if len(have) > 1:
        raise SpacevalError(f"topic {name} has {len(have)} instances ({', '.join(map(str, have))}): name one, e.g. "
                            f"{name}.{have[0]}", where=where)
    return have[0]


def euler_ned_pose(position_ned: np.ndarray, rpy: np.ndarray) -> np.ndarray:
    """Positions in NED (n, 3) [m] and ZYX Euler angles (n, 3: roll, pitch, yaw [rad] of the FRD body in NED) as
    ENU/FLU poses ``[p_W, q_WB]`` (n, 7). A sample with a non-finite number is passed on unconverted (the
    conditioning refuses it, naming its stamp)."""
    position_ned = np.atleast_2d(np.asarray(position_ned, float))
    rpy = np.atleast_2d(np.asarray(rpy, float))
    out = np.column_stack([position_ned, np.full((position_ned.shape[0], 4), np.nan)])
    ok = np.isfinite(position_ned).all(axis=1) & np.isfinite(rpy).all(axis=1)
    out[~ok, 0:3] = position_ned[~ok]
    if ok.any():
        q_ned = np.asarray(quat_from_euler(rpy[ok]), float).reshape(-1, 4)
        out[ok] = pose_to_enu(np.column_stack([position_ned[ok], q_ned]))
    return out


def quat_ned_pose(position_ned: np.ndarray, q_ned: np.ndarray) -> np.ndarray:
    """Positions in NED (n, 3) and attitudes FRD → NED (n, 4, ``[w, x, y, z]``) as ENU/FLU poses (n, 7), the
    attitude's norm kept (the conditioning refuses one off by more than 10⁻³); a sample with a non-finite number
    or a zero quaternion is passed on unconverted."""
    position_ned = np.atleast_2d(np.asarray(position_ned, float))
    q_ned = np.atleast_2d(np.asarray(q_ned, float))
    out = np.column_stack([position_ned, q_ned])
    norm = np.linalg.norm(q_ned, axis=1)
    ok = np.isfinite(out).all(axis=1) & (norm > 0)
    if ok.any():
        conv = pose_to_enu(out[ok])
        conv[:, 3:7] *= norm[ok, None]
        out[ok] = conv
    return out


def ned_odometry_enu(position: np.ndarray, q: np.ndarray, velocity: np.ndarray, angular_velocity: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Odometry samples (n, 3 NED), (n, 4 ``[w, x, y, z]`` FRD → NED), (n, 3 NED world velocity) and (n, 3 FRD body
    rates) as the ENU/FLU pose (n, 7) and body twist (n, 6) (:func:`spaceval.models.frames.state_from_ned`). The
    attitude keeps its norm (the conditioning refuses one off by more than 10⁻³); a sample with a non-finite number
    or a zero quaternion is passed on as it is, unconverted, for the conditioning to refuse naming its stamp."""
    position, q = np.atleast_2d(np.asarray(position, float)), np.atleast_2d(np.asarray(q, float))
    velocity = np.atleast_2d(np.asarray(velocity, float))
    angular_velocity = np.atleast_2d(np.asarray(angular_velocity, float))
    pose, twist = np.column_stack([position, q]), np.column_stack([velocity, angular_velocity])
    norm = np.linalg.norm(q, axis=1)
    ok = np.isfinite(pose).all(axis=1) & np.isfinite(twist).all(axis=1) & (norm > 0)
    for k in np.flatnonzero(ok):
        x = state_from_ned(position[k], q[k], velocity[k], angular_velocity[k])
        pose[k], twist[k] = x[0:7], x[7:13]
        pose[k, 3:7] *= norm[k]
    return pose, twist


def attitude_at(t_att: np.ndarray, q_att: np.ndarray, t: np.ndarray, src: str, rates: np.ndarray | None = None
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """The attitudes ``q_att`` (k, 4) stamped ``t_att`` (k,) [ns] at the stamps ``t`` (n,) of a position topic:
    slerp between the two attitude samples around each time (body ``rates`` (k, 3), if given, linearly), only
    inside the attitude's span (no extrapolation). Returns the mask of ``t`` inside, the attitudes there and the
    rates there. An attitude that is not finite or not a unit quaternion (10⁻³) is refused naming its stamp."""
    from spaceval.conventions import quat_interp

    t_att, q_att = np.asarray(t_att, np.int64), np.asarray(q_att, float)
    n = np.linalg.norm(q_att, axis=1)
    bad = ~np.isfinite(q_att).all(axis=1) | (np.abs(n - 1.0) > 1e-3)
    if rates is not None:
        bad |= ~np.isfinite(rates).all(axis=1)
    if bad.any():
        k = int(np.argmax(bad))
        raise SpacevalError(f"attitude at stamp {t_att[k] / 1e9:.6f} s is not a finite unit quaternion "
                            f"({', '.join(f'{v:g}' for v in q_att[k])})", where=src)
    order = np.argsort(t_att, kind="stable")
    t_att, q_att = t_att[order], q_att[order]
    inside = (t >= t_att[0]) & (t <= t_att[-1])
    tt = np.asarray(t, np.int64)[inside]
    base = t_att[0]  # interpolate in float seconds from the first attitude: exact at ns over days
    q = quat_interp((t_att - base) / 1e9, q_att, (tt - base) / 1e9)
    w = None
    if rates is not None:
        r = np.asarray(rates, float)[order]
        w = np.column_stack([np.interp((tt - base) / 1e9, (t_att - base) / 1e9, r[:, i]) for i in range(3)])
    return inside, q, w


def us_to_ns(us: np.ndarray) -> np.ndarray:
    """Integer microseconds as integer nanoseconds (int64, exact)."""
    return np.asarray(us, np.int64) * 1000


@contextlib.contextmanager
def quiet() -> Iterator[io.StringIO]:
    """Collect what a parsing library prints (pyulog and pymavlink print warnings on stdout and stderr) instead of
    letting it reach the command line; the text is yielded for the reader to inspect."""
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf), contextlib.redirect_stderr(buf):
        yield buf
