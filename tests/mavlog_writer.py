"""Writers of ArduPilot's logs for the tests, independent of the readers under test.

* **tlog** (:class:`TlogWriter`): what a ground station records, one record per MAVLink packet: the receive time as
  an 8-byte big-endian ``uint64`` of µs since the Unix epoch, then the packet as sent. The packets are packed by
  pymavlink's generated MAVLink 2 encoders (``pymavlink.dialects.v20.ardupilotmega``: header, payload, CRC);
  the reader frames the records itself and decodes with the same dialect.
* **DataFlash** (:class:`DataFlashWriter`): ArduPilot's binary log (``.BIN``), written from its documented format
  (ArduPilot's ``libraries/AP_Logger/LogStructure.h``: every message starts with the bytes ``A3 95`` and its type
  id; the ``FMT`` message (type 128, ``"BBnNZ"``: ``Type, Length, Name, Format, Columns``, 89 bytes) declares each
  other type's length (header included), 4-character name, format string and comma-separated column names; the
  format characters ``Q`` uint64, ``I`` uint32, ``i`` int32, ``H`` uint16, ``h`` int16, ``B`` uint8, ``b`` int8,
  ``f`` float, ``d`` double, ``c`` int16 × 100, ``C`` uint16 × 100, ``e`` int32 × 100, ``L`` int32 × 10⁷ (lat/lng),
  ``n``/``N``/``Z`` char[4]/[16]/[64]; little endian, packed). pymavlink has no DataFlash writer.

The message layouts (:data:`DF_FORMATS`) are ArduPilot's (``AP_VisualOdom/LogStructure.h`` VISP, ``AP_NavEKF3/
LogStructure.h`` XKF1, ``AP_AHRS/LogStructure.h`` ATT, ``AP_Logger/LogStructure.h`` RCIN and RCOU).
"""

from __future__ import annotations

import struct
from pathlib import Path
from typing import Any

HEAD = bytes([0xA3, 0x95])
FMT_TYPE = 128
_CODES = {"Q": "Q", "q": "q", "I": "I", "i": "i", "H": "H", "h": "h", "B": "B", "b": "b", "M": "B", "f": "f",
          "d": "d", "c": "h", "C": "H", "e": "i", "E": "I", "L": "i", "n": "4s", "N": "16s", "Z": "64s"}
_SCALE = {"c": 100.0, "C": 100.0, "e": 100.0, "E": 100.0, "L": 1e7}

#: name -> (type id, format, columns), as ArduPilot declares them
DF_FORMATS: dict[str, tuple[int, str, str]] = {
    "VISP": (60, "QQIffffffffBB", "TimeUS,RTimeUS,CTimeMS,PX,PY,PZ,Roll,Pitch,Yaw,PErr,AErr,Rst,Ign"),
    "XKF1": (61, "QBccCfffffffccce", "TimeUS,C,Roll,Pitch,Yaw,VN,VE,VD,dPD,PN,PE,PD,GX,GY,GZ,OH"),
    "ATT": (62, "QffffffB", "TimeUS,DesRoll,Roll,DesPitch,Pitch,DesYaw,Yaw,AEKF"),
    "RCIN": (63, "QHHHHHHHHHHHHHH", "TimeUS,C1,C2,C3,C4,C5,C6,C7,C8,C9,C10,C11,C12,C13,C14"),
    "RCOU": (64, "QHHHHHHHHHHHHHH", "TimeUS,C1,C2,C3,C4,C5,C6,C7,C8,C9,C10,C11,C12,C13,C14"),
    "MODE": (65, "QMBB", "TimeUS,Mode,ModeNum,Rsn"),
}


class DataFlashWriter:
    """Writes a DataFlash log: :meth:`define` a message type (writes its FMT), then :meth:`write` messages with
    physical values (scaled formats such as ``c`` are multiplied and rounded here, as the logger stores them)."""

    def __init__(self, path: str | Path) -> None:
        self.fh = Path(path).open("wb")
        self.types: dict[str, tuple[int, str, list[str]]] = {}
        # the FMT message's own format first, as ArduPilot writes it
        self._fmt(FMT_TYPE, "FMT", "BBnNZ", "Type,Length,Name,Format,Columns")

    def _struct(self, fmt: str) -> str:
        return "<" + "".join(_CODES[c] for c in fmt)

    def _fmt(self, type_id: int, name: str, fmt: str, columns: str) -> None:
        length = 3 + struct.calcsize(self._struct(fmt))
        body = struct.pack("<BB4s16s64s", type_id, length, name.encode(), fmt.encode(), columns.encode())
        self.fh.write(HEAD + bytes([FMT_TYPE]) + body)

    def define(self, name: str, type_id: int | None = None, fmt: str | None = None, columns: str | None = None
               ) -> None:
        tid, f, cols = DF_FORMATS[name] if type_id is None else (type_id, fmt, columns)
        self.types[name] = (tid, f, cols.split(","))
        self._fmt(tid, name, f, cols)

    def write(self, name: str, values: dict[str, Any]) -> None:
        tid, fmt, cols = self.types[name]
        out = []
        for c, col in zip(fmt, cols, strict=True):
            v = values.get(col, 0)
            if c in _SCALE:
                v = int(round(float(v) * _SCALE[c]))
            elif c in "nNZ":
                v = str(v).encode()
            elif c not in "fd":
                v = int(v)
            out.append(v)
        self.fh.write(HEAD + bytes([tid]) + struct.pack(self._struct(fmt), *out))

    def raw(self, data: bytes) -> None:
        self.fh.write(data)

    def close(self) -> None:
        self.fh.close()

    def __enter__(self) -> DataFlashWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class TlogWriter:
    """Writes a tlog: :meth:`send` packs a message with pymavlink's MAVLink 2 encoder for the system ``sysid``
    (one sequence counter per system) and records it with the receive time ``t_us`` [µs since the epoch]."""

    def __init__(self, path: str | Path) -> None:
        from pymavlink.dialects.v20 import ardupilotmega

        self.mavlink = ardupilotmega
        self.fh = Path(path).open("wb")
        self.systems: dict[int, Any] = {}

    def _mav(self, sysid: int) -> Any:
        if sysid not in self.systems:
            self.systems[sysid] = self.mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1 if sysid != 255 else 190)
        return self.systems[sysid]

    def send(self, t_us: int, sysid: int, name: str, *fields: Any) -> None:
        mav = self._mav(sysid)
        msg = getattr(mav, f"{name.lower()}_encode")(*fields)
        self.fh.write(struct.pack(">Q", int(t_us)) + msg.pack(mav))

    def raw(self, data: bytes) -> None:
        self.fh.write(data)

    def close(self) -> None:
        self.fh.close()

    def __enter__(self) -> TlogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
