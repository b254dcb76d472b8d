"""ArduPilot's logs as a :class:`~spaceval.recordings.series.Recording`: the ground station's MAVLink telemetry log
(``.tlog``) and the autopilot's DataFlash log (``.bin``/``.BIN``), decoded with ``pymavlink``.

=========  ============  =====================================================================================
format     role          messages and fields
=========  ============  =====================================================================================
tlog       pose          [``ATT_POS_MOCAP``] ``time_usec``, ``q`` (w, x, y, z; FRD → NED), ``x y z`` NED m;
                         ``VISION_POSITION_ESTIMATE`` ``usec``, ``x y z`` NED m, ``roll pitch yaw`` rad;
                         ``LOCAL_POSITION_NED`` ``time_boot_ms``, ``x y z``, ``vx vy vz`` NED with the attitude of
                         ``ATTITUDE_QUATERNION`` (``q1..q4``, ``rollspeed pitchspeed yawspeed`` FRD rad/s) or
                         ``ATTITUDE`` (``roll pitch yaw`` rad and the speeds) of the same system, interpolated to
                         its stamps: pose and twist
           measurement   as pose [the pose]
           wrench        [``RC_CHANNELS_OVERRIDE``] ``chanN_raw`` µs on the six motion channels of the platform's
                         ``ardusub`` block (``channel_order``), through ArduSub's normalisation (``rc_to_wrench``)
           thrusters     ``SERVO_OUTPUT_RAW`` ``servoN_raw`` µs of each thruster's servo output, through the
                         thruster curve (``pwm_to_thrust``) and the allocation ``u = G f``
BIN        pose          [``VISP``] ``TimeUS``, ``PX PY PZ`` NED m, ``Roll Pitch Yaw`` deg (the vision position the
                         EKF received); ``XKF1`` ``TimeUS``, ``C`` (EKF3 core), ``PN PE PD`` m, ``Roll Pitch Yaw``
                         deg (the EKF's estimate; logged in centidegrees)
           measurement   as pose [the pose]
           wrench        [``RCIN``] ``C1..C14`` µs (the RC input ArduSub acts on: RC overrides replace the radio's
                         values in ``RC_Channel::update``), the motion channels through ``rc_to_wrench``
           thrusters     ``RCOU`` ``C1..C14`` µs of each thruster's servo output, through ``pwm_to_thrust`` and G
=========  ============  =====================================================================================

Field names are ArduPilot's (``libraries/AP_VisualOdom/LogStructure.h``, ``AP_NavEKF3/LogStructure.h``,
``AP_Logger/LogStructure.h``) and MAVLink's common message set. Instances: a tlog message sent by several
systems is one instance per system id (``ATT_POS_MOCAP.1``), an EKF message one per core (``XKF1.0``).

**Time.** A tlog record is an 8-byte big-endian µs-since-epoch receive time followed by the packet. A message with
its own stamp (``time_usec``, ``usec``, ``time_boot_ms``: the sender's clock) is stamped with it and carries the
receive time, so the conditioning's clock alignment (the median of receive − stamp per topic) puts every topic on
the pose topic's clock; ``RC_CHANNELS_OVERRIDE`` has no stamp and is timed by its receive time (a stamp of 0, not
filled by the sender, is replaced by the receive time too). A DataFlash log has one clock, ``TimeUS`` (µs since
the autopilot booted), and no receive times. The mission start is ``--start`` after the first pose sample, or the
first message of a start message type (``--start-topic``, e.g. ``MODE``).

**RC values.** An override's ``chanN_raw`` of UINT16_MAX (channels 1–8; 0 or UINT16_MAX on 9–18) leaves that
channel as it was (MAVLink: "ignore this field"); 0 (UINT16_MAX − 1 on 9–18) releases it to the RC radio, which a
log does not show: the command stream ends at the first release (fly releases after its neutral overrides, past
the mission's end; a release inside the mission leaves a wrench dropout, INCONCLUSIVE), and a log that releases
in its first override is refused. An ``RCIN`` sample with 0 on a motion channel (no input yet) is no command. A servo
output of 0 (not driven) is no thrust.

**Damage.** A tlog record that does not frame (no MAVLink start byte after its timestamp) or whose packet fails
its CRC, and DataFlash bytes that belong to no message, are refused naming the file and the byte offset; a file
cut inside its last record is read up to the cut, as pymavlink's readers do (the coverage check then decides).
"""

from __future__ import annotations

import struct
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.recordings.autopilot import (
    LogTopics,
    attitude_at,
    euler_ned_pose,
    ned_odometry_enu,
    pick_instance,
    quat_ned_pose,
    quiet,
    split_instance,
    us_to_ns,
)
from spaceval.recordings.series import Recording, Series

TLOG_DEFAULTS = LogTopics(pose="ATT_POS_MOCAP", wrench="RC_CHANNELS_OVERRIDE")
DATAFLASH_DEFAULTS = LogTopics(pose="VISP", wrench="RCIN")
TLOG_POSES = ("ATT_POS_MOCAP", "VISION_POSITION_ESTIMATE", "LOCAL_POSITION_NED")
TLOG_ATTITUDES = ("ATTITUDE_QUATERNION", "ATTITUDE")
DATAFLASH_POSES = ("VISP", "XKF1")
UINT16_MAX = 65535
#: a tlog receive time outside these years is not one (a record that is misaligned or damaged)
EPOCH_RANGE_US = (946_684_800 * 10**6, 4_102_444_800 * 10**6)  # 2000-01-01 .. 2100-01-01


# --- tlog ------------------------------------------------------------------------------------------------------


@dataclass
class _Msg:
    recv_us: int
    sysid: int
    msg: Any


def _messages(by_name: dict[str, list[Any]], seen: set[str], topic: str, role: str, path: Path
              ) -> tuple[str, list[Any]]:
    """The message name of ``topic`` (``NAME`` or ``NAME.N``) and every message of that name in a log, or a
    one-line error naming the messages the log has."""
    name, _ = split_instance(topic)
    msgs = by_name.get(name, [])
    if not msgs:
        have = ", ".join(sorted(seen)) or "none"
        raise SpacevalError(f"no {name} message for the {role} (messages in the log: {have})", where=str(path))
    return name, msgs


@dataclass
class _Tlog:
    path: Path
    by_name: dict[str, list[_Msg]] = field(default_factory=dict)
    seen: set[str] = field(default_factory=set)

    def instances(self, topic: str, role: str) -> tuple[str, list[_Msg]]:
        name, msgs = _messages(self.by_name, self.seen, topic, role, self.path)
        systems = sorted({m.sysid for m in msgs})
        k = pick_instance(topic, systems, str(self.path))
        shown = name if len(systems) == 1 else f"{name}.{k}"
        return shown, [m for m in msgs if m.sysid == k]


def _dialect() -> Any:
    from pymavlink.dialects.v20 import ardupilotmega

    return ardupilotmega


def _read_tlog(path: Path, wanted: set[str]) -> _Tlog:
    """Frame the records of ``path`` (8-byte big-endian µs + one MAVLink 1 or 2 packet) and decode the messages
    named in ``wanted`` with pymavlink's MAVLink 2 ``ardupilotmega`` dialect (which reads MAVLink 1 packets too)."""
    mavlink = _dialect()
    if not path.exists():
        raise SpacevalError("recording not found", where=str(path))
    if path.is_dir():
        raise SpacevalError("is a directory, not a tlog file", where=str(path))
    try:
        data = path.read_bytes()
    except OSError as exc:
        raise SpacevalError(f"cannot read the recording ({exc.strerror or exc})", where=str(path)) from None
    parser = mavlink.MAVLink(None)
    parser.robust_parsing = False
    names = {i: c.msgname for i, c in mavlink.mavlink_map.items()}
    log = _Tlog(path)
    pos, n = 0, len(data)
    while n - pos >= 8 + 8:  # a timestamp and the smallest packet's header; a shorter tail is a cut record
        (t_us,) = struct.unpack_from(">Q", data, pos)
        magic, length = data[pos + 8], data[pos + 9]
        if magic == 0xFD:
            size = 12 + length + (13 if data[pos + 10] & 0x01 else 0)
            if n - pos < 8 + 10:
                break
            sysid, msgid = data[pos + 13], int.from_bytes(data[pos + 15:pos + 18], "little")
        elif magic == 0xFE:
            size = 8 + length
            sysid, msgid = data[pos + 11], data[pos + 13]
        else:
            raise SpacevalError(f"the record at byte {pos} is not a MAVLink packet (0x{magic:02x} after its 8-byte "
                                "timestamp, not 0xfd or 0xfe): the file is damaged or not a tlog", where=str(path))
        if pos + 8 + size > n:
            break  # cut inside the last record
        if not EPOCH_RANGE_US[0] <= t_us <= EPOCH_RANGE_US[1]:
            raise SpacevalError(f"the record at byte {pos} has the receive time {t_us} µs, not a time since the "
                                "Unix epoch (2000-2100): the file is damaged or not a tlog", where=str(path))
        name = names.get(msgid, f"id {msgid}")
        log.seen.add(name)
        if name in wanted:
            try:
                msg = parser.decode(bytearray(data[pos + 8:pos + 8 + size]))
            except (mavlink.MAVError, struct.error, ValueError, IndexError) as exc:
                raise SpacevalError(f"the {name} record at byte {pos} does not decode ({exc}): the file is damaged",
                                    where=str(path)) from None
            log.by_name.setdefault(name, []).append(_Msg(int(t_us), sysid, msg))
        pos += 8 + size
    return log


def _stamp(msgs: list[_Msg], field_name: str, unit_ns: int) -> tuple[np.ndarray, np.ndarray, bool]:
    """(stamps [ns], receive times [ns], stamped): the messages' own ``field_name`` in ``unit_ns``, or, when the
    sender left it 0 everywhere, the receive times (unstamped)."""
    recv = us_to_ns(np.array([m.recv_us for m in msgs], np.int64))
    own = np.array([int(getattr(m.msg, field_name)) for m in msgs], np.int64)
    if not own.any():
        return recv, recv, False
    return own * unit_ns, recv, True


def _tlog_pose(log: _Tlog, topic: str, role: str) -> Series:
    name, _ = split_instance(topic)
    if name not in TLOG_POSES:
        raise SpacevalError(f"the {role} must be one of {', '.join(TLOG_POSES)}; not {name}", where=str(log.path))
    shown, msgs = log.instances(topic, role)
    src = f"{log.path}:{shown}"
    if name == "ATT_POS_MOCAP":
        t, recv, stamped = _stamp(msgs, "time_usec", 1000)
        p = np.array([[m.msg.x, m.msg.y, m.msg.z] for m in msgs], float)
        q = np.array([list(m.msg.q) for m in msgs], float)
        return Series(role, src, t, quat_ned_pose(p, q), recv_ns=recv, stamped=stamped)
    if name == "VISION_POSITION_ESTIMATE":
        t, recv, stamped = _stamp(msgs, "usec", 1000)
        p = np.array([[m.msg.x, m.msg.y, m.msg.z] for m in msgs], float)
        rpy = np.array([[m.msg.roll, m.msg.pitch, m.msg.yaw] for m in msgs], float)
        return Series(role, src, t, euler_ned_pose(p, rpy), recv_ns=recv, stamped=stamped)
    # LOCAL_POSITION_NED with the attitude of the same system
    t, recv, stamped = _stamp(msgs, "time_boot_ms", 1_000_000)
    sysid = msgs[0].sysid
    att_name = next((a for a in TLOG_ATTITUDES if any(m.sysid == sysid for m in log.by_name.get(a, []))), None)
    if att_name is None:
        raise SpacevalError(f"{shown} needs the attitude of its system ({' or '.join(TLOG_ATTITUDES)}), which the "
                            "log does not have", where=str(log.path))
    att = [m for m in log.by_name[att_name] if m.sysid == sysid]
    ta = np.array([int(m.msg.time_boot_ms) for m in att], np.int64) * 1_000_000
    rates = np.array([[m.msg.rollspeed, m.msg.pitchspeed, m.msg.yawspeed] for m in att], float)
    if att_name == "ATTITUDE_QUATERNION":
        qa = np.array([[m.msg.q1, m.msg.q2, m.msg.q3, m.msg.q4] for m in att], float)
    else:
        from spaceval.models.quaternion import quat_from_euler

        rpy = np.array([[m.msg.roll, m.msg.pitch, m.msg.yaw] for m in att], float)
        qa = np.asarray(quat_from_euler(rpy), float).reshape(-1, 4)
    inside, q, w = attitude_at(ta, qa, t, f"{log.path}:{att_name}", rates)
    if not inside.any():
        raise SpacevalError(f"no {shown} message within the {att_name} messages' time span", where=src)
    p = np.array([[m.msg.x, m.msg.y, m.msg.z] for m in msgs], float)[inside]
    v = np.array([[m.msg.vx, m.msg.vy, m.msg.vz] for m in msgs], float)[inside]
    pose, twist = ned_odometry_enu(p, q, v, w)
    return Series(role, f"{src}+{att_name}", t[inside], pose, twist, recv[inside], stamped=stamped)


def _override_pwm(msgs: list[_Msg], channels: tuple[int, ...], src: str) -> np.ndarray:
    """(k, 6) µs of the motion channels from the ``RC_CHANNELS_OVERRIDE`` messages ``msgs`` up to the first that
    releases a motion channel to the RC radio (module docstring, "RC values"): the commands after it are the
    radio's, which the log does not have, so the command stream ends there (``k`` the number kept; a release
    before the mission's end is then a wrench dropout, which the coverage check makes INCONCLUSIVE)."""
    out = np.zeros((len(msgs), len(channels)))
    last: list[float | None] = [None] * len(channels)
    for i, m in enumerate(msgs):
        for j, ch in enumerate(channels):
            v = int(getattr(m.msg, f"chan{ch}_raw"))
            ignore = v == UINT16_MAX if ch <= 8 else v in (0, UINT16_MAX)
            release = v == 0 if ch <= 8 else v == UINT16_MAX - 1
            if release:
                if i == 0:
                    raise SpacevalError(f"the first override (received at {m.recv_us / 1e6:.6f} s) releases channel "
                                        f"{ch} to the RC radio, whose values the log does not have", where=src)
                return out[:i]
            if ignore:
                if last[j] is None:
                    raise SpacevalError(f"the first override (received at {m.recv_us / 1e6:.6f} s) leaves channel "
                                        f"{ch} unset (UINT16_MAX: ignore), so its value is not known", where=src)
                v = last[j]
            last[j] = v
            out[i, j] = v
    return out


def _unwrap_us32(t: np.ndarray) -> np.ndarray:
    """A uint32 µs counter (SERVO_OUTPUT_RAW.time_usec wraps every 71.6 min) made monotonic."""
    t = np.asarray(t, np.int64)
    wraps = np.cumsum(np.r_[0, np.diff(t) < -(1 << 31)])
    return t + wraps * (1 << 32)


def _thrusts(plat: Any, pwm: np.ndarray) -> np.ndarray:
    """Per-thruster PWM (n, m) -> thrust (n, m) [N] through the platform's thruster curve; 0 (an output that is
    not driven) is no thrust."""
    from spaceval.platforms.ardusub import pwm_to_thrust

    f = pwm_to_thrust(plat, np.where(pwm == 0, plat.ardusub.pwm_neutral, pwm))
    return np.where(pwm == 0, 0.0, f)


def _tlog_wrench(log: _Tlog, topics: LogTopics, platform: Callable[[], Any]) -> Series:
    from spaceval.platforms.ardusub import channel_order, rc_to_wrench

    if topics.thrusters:
        name, _ = split_instance(topics.thrusters)
        if name != "SERVO_OUTPUT_RAW":
            raise SpacevalError(f"the thruster commands must be SERVO_OUTPUT_RAW; not {name}", where=str(log.path))
        shown, msgs = log.instances(topics.thrusters, "thrusters")
        src = f"{log.path}:{shown}"
        plat = platform()
        outputs = _outputs(plat, 16, src)
        t = us_to_ns(_unwrap_us32([int(m.msg.time_usec) for m in msgs]))
        pwm = np.array([[int(getattr(m.msg, f"servo{o}_raw")) for o in outputs] for m in msgs], float)
        recv = us_to_ns(np.array([m.recv_us for m in msgs], np.int64))
        return Series("wrench", src, t, _thrusts(plat, pwm) @ plat.G.T, recv_ns=recv)
    topic = topics.wrench or TLOG_DEFAULTS.wrench
    name, _ = split_instance(topic)
    if name != "RC_CHANNELS_OVERRIDE":
        raise SpacevalError(f"the wrench must be RC_CHANNELS_OVERRIDE (per-thruster outputs: --thruster-topic "
                            f"SERVO_OUTPUT_RAW); not {name}", where=str(log.path))
    shown, msgs = log.instances(topic, "wrench")
    src = f"{log.path}:{shown}"
    plat = platform()
    pwm = _override_pwm(msgs, channel_order(plat), src)
    recv = us_to_ns(np.array([m.recv_us for m in msgs[:len(pwm)]], np.int64))
    return Series("wrench", src, recv, rc_to_wrench(plat, pwm), recv_ns=recv, stamped=False)


def _outputs(plat: Any, available: int, src: str) -> tuple[int, ...]:
    """The servo output (1-based) of each of the platform's thrusters, from its ``ardusub`` block."""
    if plat.ardusub is None:
        raise SpacevalError(f"platform '{plat.name}' has no ardusub block (its servo outputs and thruster curve: "
                            "docs/platforms.md)", where=plat.file or None)
    outs = tuple(plat.ardusub.outputs)
    if max(outs) > available:
        raise SpacevalError(f"the platform's thrusters use servo outputs up to {max(outs)}; the log has "
                            f"{available}", where=src)
    return outs


def read_tlog(path: str | Path, topics: LogTopics | None = None, platform: Callable[[], Any] | None = None
              ) -> Recording:
    """Read a MAVLink tlog (module docstring). ``platform``: a function returning the tested
    :class:`~spaceval.platforms.Platform` (its ArduSub normalisation; called only when needed)."""
    topics = topics or LogTopics()
    p = Path(path)
    pose_t = topics.pose or TLOG_DEFAULTS.pose
    meas_t = topics.measurement if topics.measurement and topics.measurement != pose_t else None
    wanted = {split_instance(x)[0] for x in (pose_t, meas_t, topics.start) if x}
    wanted |= {split_instance(topics.thrusters)[0]} if topics.thrusters else {
        split_instance(topics.wrench or TLOG_DEFAULTS.wrench)[0]}
    if "LOCAL_POSITION_NED" in {split_instance(x)[0] for x in (pose_t, meas_t) if x}:
        wanted |= set(TLOG_ATTITUDES)
    log = _read_tlog(p, wanted)
    rec = _recording(p, "tlog", lambda t, r: _tlog_pose(log, t, r), lambda: _tlog_wrench(log, topics,
                                                                                          _need(platform, p)),
                     pose_t, meas_t)
    if topics.start:
        shown, msgs = log.instances(topics.start, "start")
        first = min(msgs, key=lambda m: m.recv_us)
        rec.start_ns = rec.start_recv_ns = first.recv_us * 1000
        rec.start_stamped, rec.start_source = False, f"{p}:{shown}"
    return rec


# --- DataFlash ---------------------------------------------------------------------------------------------------


@dataclass
class _DataFlash:
    path: Path
    rows: dict[str, list[Any]] = field(default_factory=dict)
    names: set[str] = field(default_factory=set)

    def instances(self, topic: str, role: str) -> tuple[str, list[Any]]:
        name, msgs = _messages(self.rows, self.names, topic, role, self.path)
        col = _instance_column(msgs[0])
        if col is None:
            if split_instance(topic)[1] is not None:
                raise SpacevalError(f"{name} has no instances", where=str(self.path))
            return name, msgs
        ids = sorted({int(getattr(m, col)) for m in msgs})
        k = pick_instance(topic, ids, str(self.path))
        shown = name if len(ids) == 1 else f"{name}.{k}"
        return shown, [m for m in msgs if int(getattr(m, col)) == k]


def _instance_column(m: Any) -> str | None:
    """The column that numbers a DataFlash message's instances: the one its format declares (FMTU's ``#`` unit),
    else ``C`` (the EKF core of XKF1 and the other EKF messages)."""
    inst = getattr(m.fmt, "instance_field", None)
    if inst:
        return inst
    return "C" if "C" in m.fmt.columns else None


def _read_dataflash(path: Path, wanted: set[str]) -> _DataFlash:
    from pymavlink import DFReader

    if not path.exists():
        raise SpacevalError("recording not found", where=str(path))
    if path.is_dir():
        raise SpacevalError("is a directory, not a DataFlash log", where=str(path))
    if path.stat().st_size == 0:
        raise SpacevalError("the file is empty: not a DataFlash log", where=str(path))
    log = _DataFlash(path)
    errors = (struct.error, ValueError, KeyError, IndexError, TypeError, OSError, EOFError, AssertionError,
              UnicodeDecodeError)
    reader = None
    try:
        with quiet():
            reader = DFReader.DFReader_binary(str(path), zero_time_base=True)
            _check_framing(reader, path)
            log.names = {f.name for t, f in reader.formats.items() if reader.counts[t] > 0 and f.name != "FMT"}
            while True:
                m = reader.recv_match(type=sorted(wanted))
                if m is None:
                    break
                log.rows.setdefault(m.get_type(), []).append(m)
    except errors as exc:
        raise SpacevalError(f"not a readable DataFlash log ({type(exc).__name__}: {exc})", where=str(path)) from None
    finally:
        if reader is not None:
            reader.close()
    return log


def _check_framing(reader: Any, path: Path) -> None:
    """Every byte belongs to a message (``A3 95``, the type, the type's declared length): bytes the reader had to
    skip are damage. The last message may be cut (read up to the cut)."""
    accounted = sum(reader.counts[t] * reader.formats[t].len for t in range(256)
                    if reader.counts[t] > 0 and t in reader.formats)
    if not any(reader.counts[t] for t in reader.formats if reader.formats[t].name != "FMT"):
        raise SpacevalError("no DataFlash message in the file (messages start with the bytes A3 95): not a "
                            "DataFlash log", where=str(path))
    skipped = reader.data_len - accounted
    if skipped > 0:
        raise SpacevalError(f"{skipped} of the file's {reader.data_len} bytes belong to no DataFlash message (a "
                            "message starts with A3 95 and its type's FMT length): the file is damaged",
                            where=str(path))


def _df_pose(log: _DataFlash, topic: str, role: str) -> Series:
    name, _ = split_instance(topic)
    if name not in DATAFLASH_POSES:
        raise SpacevalError(f"the {role} must be one of {', '.join(DATAFLASH_POSES)}; not {name}",
                            where=str(log.path))
    shown, msgs = log.instances(topic, role)
    src = f"{log.path}:{shown}"
    t = us_to_ns(np.array([int(m.TimeUS) for m in msgs], np.int64))
    cols = ("PX", "PY", "PZ") if name == "VISP" else ("PN", "PE", "PD")
    p = np.array([[getattr(m, c) for c in cols] for m in msgs], float)
    rpy = np.radians(np.array([[m.Roll, m.Pitch, m.Yaw] for m in msgs], float))
    return Series(role, src, t, euler_ned_pose(p, rpy))


def _df_wrench(log: _DataFlash, topics: LogTopics, platform: Callable[[], Any]) -> Series:
    from spaceval.platforms.ardusub import channel_order, rc_to_wrench

    if topics.thrusters:
        name, _ = split_instance(topics.thrusters)
        if name != "RCOU":
            raise SpacevalError(f"the thruster commands must be RCOU; not {name}", where=str(log.path))
        shown, msgs = log.instances(topics.thrusters, "thrusters")
        src = f"{log.path}:{shown}"
        plat = platform()
        outputs = _outputs(plat, 14, src)
        t = us_to_ns(np.array([int(m.TimeUS) for m in msgs], np.int64))
        pwm = np.array([[int(getattr(m, f"C{o}")) for o in outputs] for m in msgs], float)
        return Series("wrench", src, t, _thrusts(plat, pwm) @ plat.G.T)
    topic = topics.wrench or DATAFLASH_DEFAULTS.wrench
    name, _ = split_instance(topic)
    if name != "RCIN":
        raise SpacevalError(f"the wrench must be RCIN (per-thruster outputs: --thruster-topic RCOU); not {name}",
                            where=str(log.path))
    shown, msgs = log.instances(topic, "wrench")
    src = f"{log.path}:{shown}"
    plat = platform()
    chans = channel_order(plat)
    t = us_to_ns(np.array([int(m.TimeUS) for m in msgs], np.int64))
    pwm = np.array([[int(getattr(m, f"C{c}")) for c in chans] for m in msgs], float)
    live = (pwm > 0).all(axis=1)  # 0: no input on the channel yet, no command
    if not live.any():
        raise SpacevalError("every RCIN sample has 0 (no input) on a motion channel", where=src)
    return Series("wrench", src, t[live], rc_to_wrench(plat, pwm[live]))


def read_dataflash(path: str | Path, topics: LogTopics | None = None, platform: Callable[[], Any] | None = None
                   ) -> Recording:
    """Read an ArduPilot DataFlash log (module docstring). ``platform``: a function returning the tested
    :class:`~spaceval.platforms.Platform` (its ArduSub normalisation; called only when needed)."""
    topics = topics or LogTopics()
    p = Path(path)
    pose_t = topics.pose or DATAFLASH_DEFAULTS.pose
    meas_t = topics.measurement if topics.measurement and topics.measurement != pose_t else None
    wanted = {split_instance(x)[0] for x in (pose_t, meas_t, topics.start) if x}
    wanted.add(split_instance(topics.thrusters or topics.wrench or DATAFLASH_DEFAULTS.wrench)[0])
    log = _read_dataflash(p, wanted)
    rec = _recording(p, "dataflash", lambda t, r: _df_pose(log, t, r),
                     lambda: _df_wrench(log, topics, _need(platform, p)), pose_t, meas_t)
    if topics.start:
        shown, msgs = log.instances(topics.start, "start")
        rec.start_ns, rec.start_source = int(min(int(m.TimeUS) for m in msgs)) * 1000, f"{p}:{shown}"
    return rec


# --- shared --------------------------------------------------------------------------------------------------------


def _need(platform: Callable[[], Any] | None, p: Path) -> Callable[[], Any]:
    def tested() -> Any:
        if platform is None:
            raise SpacevalError("RC and servo commands need the tested platform (its ardusub block)", where=str(p))
        return platform()

    return tested


def _recording(p: Path, fmt: str, pose_of: Callable[[str, str], Series], wrench_of: Callable[[], Series],
               pose_t: str, meas_t: str | None) -> Recording:
    pose = pose_of(pose_t, "pose")
    series = {"pose": Series("pose", pose.source, pose.t_ns, pose.values, None, pose.recv_ns, stamped=pose.stamped)}
    if meas_t:
        series["measurement"] = pose_of(meas_t, "measurement")
    elif pose.twist is not None:  # a pose with a twist (LOCAL_POSITION_NED + attitude) feeds the EKF with it
        series["measurement"] = Series("measurement", pose.source, pose.t_ns, pose.values, pose.twist, pose.recv_ns,
                                       stamped=pose.stamped)
    series["wrench"] = wrench_of()
    return Recording(str(p), fmt, series)
