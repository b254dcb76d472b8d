"""A minimal PX4 ULog *writer* for the tests, written from PX4's documented file format and independent of pyulog
(which the reader under test uses).

Source: PX4 User Guide, "ULog File Format" (docs.px4.io, dev_log/ulog_file_format). What this writer uses of it:

* little-endian throughout; a 16-byte header: the magic ``55 4c 6f 67 01 12 35`` ("ULog" 01 12 35), the format
  version byte (1) and a ``uint64`` start timestamp [µs];
* then messages, each a 3-byte header ``uint16 msg_size`` (the payload's length, header excluded) and ``uint8
  msg_type``, then the payload;
* the definitions section: first the flag bits ``'B'`` (``uint8 compat_flags[8]``, ``uint8 incompat_flags[8]``,
  ``uint64 appended_offsets[3]``: all zero here), then information ``'I'`` (``uint8 key_len``, the key ``"type
  name"``, the value) and the formats ``'F'`` (``"message_name:type field;type field;..."``, the first field
  ``uint64_t timestamp``; arrays as ``float[3]``; padding fields named ``_padding…``);
* the data section: subscriptions ``'A'`` (``uint8 multi_id``, ``uint16 msg_id``, the message name) and data
  ``'D'`` (``uint16 msg_id``, then the fields packed in the format's order without alignment, a padding field at
  the end of the format not written); logged strings
  ``'L'`` (``uint8 log_level``, ``uint64 timestamp``, the text) and the sync message ``'S'`` (its 8 magic bytes
  ``2f 73 13 20 25 0c bb 12``).

The PX4 message layouts below (:data:`PX4_FORMATS`) follow PX4's uORB message definitions (msg/VehicleOdometry.msg,
VehicleThrustSetpoint.msg, VehicleTorqueSetpoint.msg, ActuatorMotors.msg, VehicleLocalPosition.msg (the fields
spaceval reads, plus a few), VehicleAttitude.msg), the fields ordered by size as PX4's generator lays them out.
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

MAGIC = bytes([0x55, 0x4C, 0x6F, 0x67, 0x01, 0x12, 0x35])
SYNC = bytes([0x2F, 0x73, 0x13, 0x20, 0x25, 0x0C, 0xBB, 0x12])
#: ULog type name -> struct code
CODES = {"int8_t": "b", "uint8_t": "B", "int16_t": "h", "uint16_t": "H", "int32_t": "i", "uint32_t": "I",
         "int64_t": "q", "uint64_t": "Q", "float": "f", "double": "d", "bool": "?", "char": "c"}

_ODOM = [("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"), ("float[3]", "position"), ("float[4]", "q"),
         ("float[3]", "velocity"), ("float[3]", "angular_velocity"), ("float[3]", "position_variance"),
         ("float[3]", "orientation_variance"), ("float[3]", "velocity_variance"), ("uint8_t", "pose_frame"),
         ("uint8_t", "velocity_frame"), ("uint8_t", "reset_counter"), ("int8_t", "quality"),
         ("uint8_t[4]", "_padding0")]
_SETPOINT = [("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"), ("float[3]", "xyz"),
             ("uint8_t[4]", "_padding0")]
PX4_FORMATS: dict[str, list[tuple[str, str]]] = {
    "vehicle_odometry": _ODOM,
    "vehicle_thrust_setpoint": _SETPOINT,
    "vehicle_torque_setpoint": _SETPOINT,
    "actuator_motors": [("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"), ("float[12]", "control"),
                        ("uint16_t", "reversible_flags"), ("uint8_t[6]", "_padding0")],
    "vehicle_local_position": [("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"), ("float", "x"),
                               ("float", "y"), ("float", "z"), ("float", "vx"), ("float", "vy"), ("float", "vz"),
                               ("float", "heading"), ("bool", "xy_valid"), ("bool", "z_valid"),
                               ("bool", "v_xy_valid"), ("bool", "v_z_valid"), ("uint8_t[4]", "_padding0")],
    "vehicle_attitude": [("uint64_t", "timestamp"), ("uint64_t", "timestamp_sample"), ("float[4]", "q"),
                         ("float[4]", "delta_q_reset"), ("uint8_t", "quat_reset_counter"),
                         ("uint8_t[7]", "_padding0")],
    "offboard_control_mode": [("uint64_t", "timestamp"), ("bool", "position"), ("bool", "velocity"),
                              ("bool", "thrust_and_torque"), ("uint8_t[5]", "_padding0")],
}
# PX4 logs the visual and mocap odometry with the odometry's own layout
PX4_FORMATS["vehicle_visual_odometry"] = PX4_FORMATS["vehicle_mocap_odometry"] = _ODOM


def _field(decl: str) -> tuple[str, int]:
    """``float[3]`` -> (``float``, 3); ``uint8_t`` -> (``uint8_t``, 0)."""
    if decl.endswith("]"):
        base, n = decl[:-1].split("[")
        return base, int(n)
    return decl, 0


class ULogWriter:
    """Writes a ULog file: ``fmt`` (message name -> [(type, field), ...]) defined up front, then
    :meth:`subscribe` and :meth:`data` in any order (every data message after its subscription)."""

    def __init__(self, path: str | Path, formats: dict[str, list[tuple[str, str]]], start_us: int = 0,
                 info: dict[str, str] | None = None) -> None:
        self.fh = Path(path).open("wb")
        self.formats = formats
        self.ids: dict[tuple[str, int], int] = {}
        self.fh.write(MAGIC + bytes([1]) + struct.pack("<Q", start_us))
        self._msg(b"B", bytes(16) + struct.pack("<3Q", 0, 0, 0))
        for key, value in (info or {}).items():
            k = f"char[{len(value)}] {key}".encode()
            self._msg(b"I", bytes([len(k)]) + k + value.encode())
        for name, fields in formats.items():
            self._msg(b"F", (name + ":" + "".join(f"{t} {f};" for t, f in fields)).encode())

    def _msg(self, kind: bytes, payload: bytes) -> None:
        self.fh.write(struct.pack("<H", len(payload)) + kind + payload)

    def subscribe(self, name: str, multi_id: int = 0) -> int:
        msg_id = len(self.ids)
        self.ids[(name, multi_id)] = msg_id
        self._msg(b"A", struct.pack("<BH", multi_id, msg_id) + name.encode())
        return msg_id

    def data(self, name: str, values: dict[str, Any], multi_id: int = 0) -> None:
        """One data message; ``values`` maps field names to numbers (arrays: sequences); padding is zero, a
        missing field is an error."""
        out = bytearray(struct.pack("<H", self.ids[(name, multi_id)]))
        fields = list(self.formats[name])
        while fields and fields[-1][1].startswith("_padding"):
            fields.pop()  # the spec: trailing padding is not logged
        for decl, field in fields:
            base, n = _field(decl)
            code = CODES[base]
            if field.startswith("_padding"):
                out += bytes(struct.calcsize(code) * max(n, 1))
                continue
            v = values[field]
            out += struct.pack(f"<{n}{code}", *v) if n else struct.pack(f"<{code}", v)
        self._msg(b"D", bytes(out))

    def log(self, level: int, timestamp_us: int, text: str) -> None:
        self._msg(b"L", struct.pack("<BQ", 48 + level, timestamp_us) + text.encode())

    def sync(self) -> None:
        self._msg(b"S", SYNC)

    def close(self) -> None:
        self.fh.close()

    def __enter__(self) -> ULogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
