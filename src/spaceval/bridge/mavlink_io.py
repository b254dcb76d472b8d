"""MAVLink plumbing shared by fly's ArduSub link (:mod:`spaceval.bridge.mavlink_link`) and the MAVLink SIL vehicle
(:mod:`spaceval.bridge.mavlink_sil`): connection strings, pymavlink connections (MAVLink 2, the ``ardupilotmega``
dialect: ArduSub's), and the RC override's per-channel values.

Connection strings are pymavlink's: ``udpin:HOST:PORT`` (listen; replies go to the last sender), ``udpout:HOST:PORT``
(send there; replies come back to the same socket), ``udp:`` (= ``udpin:``), ``tcp:HOST:PORT`` (connect) and
``tcpin:HOST:PORT`` (listen for one connection).
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

from spaceval.errors import SpacevalError

SCHEMES = ("udpin", "udpout", "udp", "tcp", "tcpin")
#: ArduSub accepts RC overrides only from its ground station's system id (``SYSID_MYGCS``, 255 by default)
GCS_SYSID = 255
GCS_COMPID = 190  # MAV_COMP_ID_MISSIONPLANNER, as ground stations identify themselves
#: spaceval's tag of a control step's override: a ``NAMED_VALUE_INT`` with the ``time_boot_ms`` of the pose the
#: override answers, sent just before it (what the SIL vehicle's lockstep waits for; ArduSub ignores it)
SAMPLE_TAG = "sv_sample"
SUB_MODE_MANUAL = 19  # ArduSub's custom mode MANUAL (ardupilotmega.xml SUB_MODE)
#: fly's mark of the mission start (the end of the pre-roll) in the tlog: a ``STATUSTEXT`` from fly's system
START_TEXT = "spaceval: mission start"
N_OVERRIDE = 18  # RC_CHANNELS_OVERRIDE's channels


def parse_connection(text: str, flag: str, example: str) -> str:
    """A connection string (see the module docstring) checked -> the pymavlink device string;
    :class:`SpacevalError` (naming ``flag``) otherwise."""
    scheme, sep, rest = text.partition(":")
    host, sep2, port = rest.rpartition(":")
    expected = f"expected {'|'.join(SCHEMES)}:HOST:PORT (e.g. {example})"
    if not sep or scheme not in SCHEMES or not sep2:
        raise SpacevalError(f"{flag} '{text}': {expected}", where=flag)
    if not host or any(c.isspace() for c in host):
        raise SpacevalError(f"{flag} '{text}': the host is missing or not a host name; {expected}", where=flag)
    try:
        p = int(port)
    except ValueError:
        raise SpacevalError(f"{flag} '{text}': the port '{port}' is not a number; {expected}", where=flag) from None
    if not 1 <= p <= 65535:
        raise SpacevalError(f"{flag} '{text}': the port must be in [1, 65535], got {p}", where=flag)
    return f"{scheme}:{host}:{p}"


def tag_value(stamp_us: int) -> int:
    """The :data:`SAMPLE_TAG` value of a pose stamped ``stamp_us`` [µs]: its ms, wrapped into the message's int32
    (a mocap's UNIX-time stamps do not fit; the SIL vehicle's simulated ms, under 24 days, are unchanged)."""
    return (int(stamp_us) // 1000 + 2**31) % 2**32 - 2**31


def mavlink() -> Any:
    """pymavlink's ``mavutil`` set to MAVLink 2 and the ``ardupilotmega`` dialect (RC overrides of 18 channels;
    a MAVLink 2 parser reads MAVLink 1 frames too)."""
    from pymavlink import mavutil

    if os.environ.get("MAVLINK20") != "1" or mavutil.current_dialect != "ardupilotmega":
        os.environ["MAVLINK20"] = "1"
        mavutil.set_dialect("ardupilotmega")
    return mavutil


def connect(device: str, source_system: int, source_component: int, flag: str) -> Any:
    """A pymavlink connection on ``device`` (from :func:`parse_connection`); a one-line :class:`SpacevalError`
    naming ``flag`` when it cannot be opened (address in use, unknown host, refused)."""
    mu = mavlink()
    try:
        conn = mu.mavlink_connection(device, source_system=source_system, source_component=source_component,
                                     dialect="ardupilotmega", retries=0)
    except OSError as exc:
        raise SpacevalError(f"{flag}: cannot open {device}: {exc.strerror or exc}", where=flag) from None
    return conn


def pump(conn: Any, handle: Callable[[Any], None], timeout_s: float = 0.0) -> None:
    """Hand every message waiting on ``conn`` now to ``handle`` (after at most ``timeout_s`` for the first)."""
    msg = conn.recv_match(blocking=timeout_s > 0, timeout=timeout_s if timeout_s > 0 else None)
    while msg is not None:
        handle(msg)
        msg = conn.recv_match(blocking=False)


def send_together(conn: Any, msgs: list[Any]) -> None:
    """``msgs`` packed one after the other into one write (one UDP datagram: the receiver wakes once for them;
    a MAVLink parser reads frames back to back), with the sequence numbers and counters ``mav.send`` keeps."""
    mav = conn.mav
    buf = b""
    for msg in msgs:
        b = msg.pack(mav)
        mav.seq = (mav.seq + 1) % 256
        mav.total_packets_sent += 1
        mav.total_bytes_sent += len(b)
        buf += b
    if buf:
        conn.write(buf)


def override_values(channels: tuple[int, ...], pwm: list[int] | None) -> list[int]:
    """The 18 values of an ``RC_CHANNELS_OVERRIDE``: ``pwm`` [µs] on ``channels`` (1-based), or, with ``pwm``
    None, those channels released back to the RC radio (0 on channels 1–8, UINT16_MAX−1 on 9–18); every other
    channel ignored (UINT16_MAX on 1–8, 0 on 9–18), as common.xml defines the message."""
    out = [65535] * 8 + [0] * (N_OVERRIDE - 8)
    for i, ch in enumerate(channels):
        out[ch - 1] = (0 if ch <= 8 else 65534) if pwm is None else int(pwm[i])
    return out


def read_override(msg: Any, channels: tuple[int, ...]) -> list[int | None]:
    """The values an ``RC_CHANNELS_OVERRIDE`` sets on ``channels``: µs, 0 for a release, None where it is ignored."""
    out: list[int | None] = []
    for ch in channels:
        v = int(getattr(msg, f"chan{ch}_raw", 0 if ch > 8 else 65535))
        if ch <= 8:
            out.append(None if v == 65535 else v)
        else:
            out.append(None if v in (0, 65535) else (0 if v == 65534 else v))
    return out
