"""Trajectories as CSV files: a ``t`` column [s] and one column per state dimension (docs/stl.md names).

A trajectory read from a file is a recording: its :class:`Signal` is ``interpolate=True`` (continuous in time,
docs/stl.md "Recorded signals"), its times are relative to the file's first stamp, subtracted exactly in
decimal (so a log stamped in Unix-epoch seconds gives the same signal as the same log starting at 0), and
the first stamp is the signal's ``origin``.
"""

from __future__ import annotations

import contextlib
import csv
import io
import math
import re
from collections.abc import Iterable, Iterator, Sequence
from decimal import Decimal, InvalidOperation
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.spec.robustness import Signal
from spaceval.yamlio import read_text

MAX_TRAJECTORY_BYTES = 200_000_000  # a 1 kHz log of 13 columns for an hour is ~ 60 MB


def read_trajectory(path: str | Path, required: Iterable[str] = (), interpolate: bool = True) -> Signal:
    """Read a trajectory CSV into a :class:`Signal` (a recording: ``interpolate``, times from the first stamp).

    The file is UTF-8 (a byte-order mark is dropped). Errors (each a :class:`SpacevalError` naming the file
    and line): missing file, not UTF-8, no ``t`` column,
    a required column missing, a value that is not a number, NaN or infinite values, time not
    strictly increasing.
    """
    p = Path(path)
    with trajectory_table(p) as (reader, header):
        for r in required:
            if r not in header:
                raise SpacevalError(f"missing column '{r}' (columns: {', '.join(header)})", where=f"{p}:1")
        rows: list[list[float]] = []
        it = header.index("t")
        first: Decimal | None = None
        for row in csv_rows(reader, p):
            lineno = reader.line_num
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise SpacevalError(f"expected {len(header)} values, got {len(row)}", where=f"{p}:{lineno}")
            vals = []
            for name, cell in zip(header, row, strict=True):
                c = cell.strip()
                if c.lower().lstrip("+-") in ("nan", "inf", "infinity"):
                    raise SpacevalError(f"column '{name}' is {c} (NaN or infinite)", where=f"{p}:{lineno}")
                vals.append(csv_number(cell, name, f"{p}:{lineno}"))
            try:
                stamp = Decimal(row[it].strip())
            except InvalidOperation:  # pragma: no cover - float() accepted it
                raise SpacevalError(f"column 't': '{row[it].strip()}' is not a number", where=f"{p}:{lineno}") from None
            if first is None:
                first = stamp
            vals[it] = float(stamp - first)  # exact in decimal, one rounding
            if rows and vals[it] <= rows[-1][it]:
                raise SpacevalError(
                    f"time is not increasing: t = {row[it].strip()} after {float(first) + rows[-1][it]:.15g}",
                    where=f"{p}:{lineno}")
            rows.append(vals)
    if not rows:
        raise SpacevalError("trajectory has no samples", where=str(p))
    data = np.array(rows)
    cols = {h: data[:, i] for i, h in enumerate(header) if h != "t"}
    return Signal(data[:, it], cols, interpolate=interpolate, origin=first if first is not None else Decimal(0))


#: a number as a CSV reader reads it: optional sign, digits with an optional decimal point, optional exponent
#: (no ``1_5``, which Python's float() reads as 15, no hex, no ``nan``/``inf``)
NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]+)?")


def csv_number(cell: str, column: str, where: str) -> float:
    """``cell`` as a finite float, if it is a plain decimal number (:data:`NUMBER`); else a ``SpacevalError``
    naming the column (``where``: file and line)."""
    c = cell.strip()
    if not NUMBER.fullmatch(c):
        what = "not a finite number" if c.lower().lstrip("+-") in ("nan", "inf", "infinity") else "not a number"
        raise SpacevalError(f"column '{column}': '{c}' is {what}", where=where)
    v = float(c)
    if not math.isfinite(v):
        raise SpacevalError(f"column '{column}': '{c}' is out of range", where=where)
    return v


@contextlib.contextmanager
def trajectory_table(p: Path) -> Iterator[tuple[Any, list[str]]]:
    """``(reader, header)`` of the trajectory CSV ``p`` (UTF-8, at most :data:`MAX_TRAJECTORY_BYTES`), its header
    checked: a ``t`` column, no name repeated (errors name the file and line)."""
    text = read_text(p, max_bytes=MAX_TRAJECTORY_BYTES, what="trajectory file")
    with io.StringIO(text, newline="") as fh:
        reader = csv.reader(fh)
        header = csv_header(reader, p, "trajectory file is empty")
        if "t" not in header:
            raise SpacevalError(f"no 't' column (columns: {', '.join(header)})", where=f"{p}:1")
        if len(set(header)) != len(header):
            raise SpacevalError("repeated column names", where=f"{p}:1")
        yield reader, header


def csv_header(reader: Any, p: Path, empty: str = "the CSV file is empty") -> list[str]:
    """The first row of a :mod:`csv` reader of ``p``, stripped; an empty file (``empty``) or a malformed row is a
    :class:`SpacevalError`."""
    try:
        return [h.strip() for h in next(reader)]
    except StopIteration:
        raise SpacevalError(empty, where=str(p)) from None
    except csv.Error as exc:
        raise SpacevalError(f"not a CSV file ({exc})", where=f"{p}:1") from None


def csv_rows(reader: Any, p: Path) -> Iterator[list[str]]:
    """The rows of a :mod:`csv` reader of the file ``p``; a malformed row is a :class:`SpacevalError` naming
    its line."""
    while True:
        try:
            row = next(reader)
        except StopIteration:
            return
        except csv.Error as exc:
            raise SpacevalError(f"not a valid CSV row ({exc})", where=f"{p}:{reader.line_num}") from None
        yield row


def write_trajectory(path: str | Path, t: np.ndarray, columns: dict[str, np.ndarray],
                     order: Sequence[str] | None = None) -> None:
    """Write ``t`` and ``columns`` as CSV (full float precision, so reading back is exact)."""
    names = list(order) if order is not None else list(columns)
    data = np.column_stack([np.asarray(t, float)] + [np.asarray(columns[n], float) for n in names])
    with Path(path).open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(["t", *names])
        for row in data:
            w.writerow([repr(float(v)) for v in row])
