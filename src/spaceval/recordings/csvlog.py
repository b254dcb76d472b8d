"""A recorded run as one plain CSV file (for stacks that do not record ROS 2 bags).

Columns (header row required; names exact; any order; extra columns are ignored):

============  =================================================================================  ==========
group         columns                                                                            required
============  =================================================================================  ==========
time          ``t`` — seconds on the recorder's clock (any origin; decimal text, read exactly to ns)  yes
pose          ``x y z`` [m, W] ``qw qx qy qz`` (body → world) — the executed pose (mocap)             yes
measurement   ``meas_x meas_y meas_z meas_qw meas_qx meas_qy meas_qz`` — the pose the EKF sees          no
twist         ``vx vy vz`` [m/s] ``wx wy wz`` [rad/s], body frame — on measurement rows (or pose rows    no
              without a measurement group); without it the twist is derived from the poses
wrench        ``Fx Fy Fz`` [N] ``tx ty tz`` [N·m], body frame — the applied wrench                    yes
space wrench  ``Fx_space … tz_space`` — the spacecraft wrench before feedback equivalence                no
============  =================================================================================  ==========

Each row is one time; a group's cells on a row are either all filled (a sample of that group at ``t``) or
all empty (no sample), so signals at different rates share one file (e.g. pose rows at 120 Hz, wrench cells
filled on every sixth). Frames are ENU/FLU unless declared otherwise on the command line; the CSV has no
receive times, so clock offsets between groups must be declared (``--clock-offset wrench=0.03``).

:func:`read_trajectory_signal` reads such a log (or any trajectory CSV, e.g. ``spaceval export --format csv``)
as the :class:`~spaceval.spec.robustness.Signal` that ``spaceval spec robustness`` evaluates: the pose rows only,
with the ZYX Euler angles derived from the quaternion columns when the file has no ``roll``/``pitch``/``yaw``
(the angles the judge's executed signal has, :func:`spaceval.validation.judge.executed_signal`).
"""

from __future__ import annotations

import csv
import io
import math
from collections.abc import Iterable
from decimal import Decimal
from pathlib import Path

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.models.quaternion import quat_to_euler
from spaceval.recordings.series import Recording, Series
from spaceval.spec.attitude import QUAT_DIMS
from spaceval.spec.robustness import Signal
from spaceval.trajectory import NUMBER, csv_header, csv_rows, trajectory_table
from spaceval.trajectory import csv_number as number  # a number as a CSV reader reads it (one definition)

GROUPS = {
    "pose": ("x", "y", "z", "qw", "qx", "qy", "qz"),
    "measurement": ("meas_x", "meas_y", "meas_z", "meas_qw", "meas_qx", "meas_qy", "meas_qz"),
    "twist": ("vx", "vy", "vz", "wx", "wy", "wz"),
    "wrench": ("Fx", "Fy", "Fz", "tx", "ty", "tz"),
    "space_wrench": ("Fx_space", "Fy_space", "Fz_space", "tx_space", "ty_space", "tz_space"),
}
REQUIRED = ("pose", "wrench")
#: the time column's name declares its unit (``t``: seconds); its value in nanoseconds per unit
TIME_COLUMNS = {"t": 1_000_000_000, "t_s": 1_000_000_000, "t_ms": 1_000_000, "t_us": 1_000, "t_ns": 1}
#: undeclared (``t``) times whose median pose interval falls outside this range [s] are not seconds: refused
SECONDS_PERIOD_RANGE = (1e-5, 0.5)


def _decimal(cell: str, column: str, where: str) -> Decimal:
    c = cell.strip()
    if not NUMBER.fullmatch(c):
        what = "not a finite number" if c.lower().lstrip("+-") in ("nan", "inf", "infinity") else "not a number"
        raise SpacevalError(f"column '{column}': '{c}' is {what}", where=where)
    return Decimal(c)


def _ns(cell: str, where: str, column: str = "t") -> int:
    d = _decimal(cell, column, where)
    return int((d * TIME_COLUMNS[column]).to_integral_value())


def _utf8_lines(p: Path) -> io.StringIO:
    """The file as text; a byte that is not UTF-8 is a ``SpacevalError`` naming its line."""
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise SpacevalError("recording not found", where=str(p)) from None
    except IsADirectoryError:
        raise SpacevalError("is a directory, not a CSV log", where=str(p)) from None
    except OSError as exc:
        raise SpacevalError(f"cannot read the recording ({exc.strerror or exc})", where=str(p)) from None
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise SpacevalError(f"not UTF-8 text: byte 0x{raw[exc.start]:02x} cannot be decoded (save the log as UTF-8)",
                            where=f"{p}:{line}") from None
    return io.StringIO(text, newline="")


def _check_seconds(t_ns: list[int], column: str, where: str) -> None:
    """Refuse undeclared times that are not seconds: the pose rows' median interval must be a mocap's."""
    if column != "t" or len(t_ns) < 3:
        return
    per = float(np.median(np.diff(np.sort(np.asarray(t_ns, np.int64))))) / 1e9
    lo, hi = SECONDS_PERIOD_RANGE
    if lo <= per <= hi:
        return
    guesses = "; ".join(f"as {u} {1.0 / (per * TIME_COLUMNS[c] / 1e9):.4g} Hz" for u, c in
                        (("ms", "t_ms"), ("µs", "t_us"), ("ns", "t_ns")))
    raise SpacevalError(f"column 't' is in seconds, but the pose rows are a median {per:g} s apart ({1 / per:.4g} Hz, "
                        f"{guesses}): if the times are in ms, µs or ns name the column t_ms, t_us or t_ns",
                        where=where)


def read_csv(path: str | Path, world: str = "enu", body: str = "flu") -> Recording:
    """Read a CSV log (module docstring). Errors name the file and line."""
    p = Path(path)
    fh = _utf8_lines(p)
    with fh:
        reader = csv.reader(fh)
        header = csv_header(reader, p, "the CSV file is empty")
        tcols = [h for h in header if h in TIME_COLUMNS]
        if len(tcols) != 1:
            raise SpacevalError(("no time column" if not tcols else f"{len(tcols)} time columns ({', '.join(tcols)})")
                                + f": one of {', '.join(TIME_COLUMNS)} (t and t_s in seconds) (columns: "
                                f"{', '.join(header)})", where=f"{p}:1")
        if len(set(header)) != len(header):
            raise SpacevalError("repeated column names", where=f"{p}:1")
        tcol = tcols[0]
        col = {h: i for i, h in enumerate(header)}
        groups = {}
        for g, names in GROUPS.items():
            have = [n in col for n in names]
            if all(have):
                groups[g] = [col[n] for n in names]
            elif any(have):
                missing = [n for n, h in zip(names, have, strict=True) if not h]
                raise SpacevalError(f"the {g} columns are incomplete: missing {', '.join(missing)}", where=f"{p}:1")
        for g in REQUIRED:
            if g not in groups:
                raise SpacevalError(f"missing the {g} columns {' '.join(GROUPS[g])}", where=f"{p}:1")
        rows: dict[str, tuple[list[int], list[list[float]]]] = {g: ([], []) for g in groups}
        it = 1
        try:
            for it, row in enumerate(reader, start=2):
                if not row or all(not c.strip() for c in row):
                    continue
                where = f"{p}:{it}"
                if len(row) != len(header):
                    raise SpacevalError(f"expected {len(header)} values, got {len(row)}", where=where)
                t = _ns(row[col[tcol]], where, tcol)
                for g, idx in groups.items():
                    cells = [row[i].strip() for i in idx]
                    filled = [c != "" for c in cells]
                    if not any(filled):
                        continue
                    if not all(filled):
                        empty = [GROUPS[g][k] for k, f in enumerate(filled) if not f]
                        raise SpacevalError(f"the {g} group is partly filled (empty: {', '.join(empty)})",
                                            where=where)
                    vals = [number(c, GROUPS[g][k], where) for k, c in enumerate(cells)]
                    rows[g][0].append(t)
                    rows[g][1].append(vals)
        except csv.Error as exc:
            raise SpacevalError(f"not a CSV file ({exc})", where=f"{p}:{it}") from None
    if rows["pose"][0]:
        _check_seconds(rows["pose"][0], tcol, f"{p}:1")
    series: dict[str, Series] = {}
    meas_role = "measurement" if "measurement" in groups and rows["measurement"][0] else "pose"
    tw_t, tw_v = rows.get("twist", ([], []))
    for g in ("pose", "measurement", "wrench", "space_wrench"):
        if g not in groups:
            continue
        t, v = rows[g]
        if not t:
            if g in REQUIRED:
                raise SpacevalError(f"no {g} samples (every {g} cell is empty)", where=str(p))
            continue
        series[g] = Series(g, f"{p}:{g}", np.asarray(t, np.int64), np.asarray(v, float), world=world, body=body)
    if tw_t:
        owner = series[meas_role]
        if tw_t != owner.t_ns.tolist():
            raise SpacevalError(f"the twist columns must be filled on exactly the {meas_role} rows", where=str(p))
        m = series.get("measurement") or Series("measurement", f"{p}:pose", owner.t_ns, owner.values, world=world,
                                                body=body)
        series["measurement"] = Series("measurement", m.source, m.t_ns, m.values, np.asarray(tw_v, float),
                                       world=world, body=body)
    return Recording(str(p), "csv", series)


def _t_text(ns: int) -> str:
    sign = "-" if ns < 0 else ""
    a = abs(int(ns))
    return f"{sign}{a // 1_000_000_000}.{a % 1_000_000_000:09d}"


def write_csv(rec: Recording, path: str | Path) -> Path:
    """Write ``rec`` as a CSV log (module docstring); times exactly to the nanosecond."""
    p = Path(path)
    groups = [g for g in ("pose", "measurement", "wrench", "space_wrench") if g in rec.series]
    meas = rec.series.get("measurement")
    with_twist = meas is not None and meas.twist is not None
    header = ["t"] + [c for g in groups for c in GROUPS[g]] + (list(GROUPS["twist"]) if with_twist else [])
    table: dict[int, dict[str, list[float]]] = {}
    for g in groups:
        s = rec.series[g]
        for i, ns in enumerate(s.t_ns.tolist()):
            row = table.setdefault(ns, {})
            if g in row:
                raise SpacevalError(f"two {g} samples at stamp {ns / 1e9:.9f} s cannot share a CSV row")
            row[g] = s.values[i].tolist()
            if g == "measurement" and with_twist:
                row["twist"] = s.twist[i].tolist()
    with p.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for ns in sorted(table):
            row = table[ns]
            out = [_t_text(ns)]
            for g in [*groups, *(["twist"] if with_twist else [])]:
                vals = row.get(g)
                out += [repr(float(v)) if math.isfinite(v) else str(v) for v in vals] if vals else [""] * len(GROUPS[g])
            w.writerow(out)
    return p


# --- a trajectory CSV as a signal (``spaceval spec robustness``) ----------------------------------------------

EULER_DIMS = ("roll", "pitch", "yaw")
#: a quaternion whose norm is off by more than this is refused (as by the judge's conditioning), others normalised
MAX_QUAT_NORM_ERROR = 1e-3


def _used_columns(header: list[str], required: Iterable[str], where: str) -> tuple[list[str], bool]:
    """The columns to read for ``required`` dimensions, and whether the Euler angles come from the quaternion."""
    have = set(header)
    quat = all(q in have for q in QUAT_DIMS)
    derive = False
    used: list[str] = []
    for r in required:
        if r in have:
            used.append(r)
        elif r in EULER_DIMS and quat:
            derive = True
        else:
            alt = " (or the attitude columns qw, qx, qy, qz)" if r in EULER_DIMS else ""
            raise SpacevalError(f"missing column '{r}'{alt} (columns: {', '.join(header)})", where=where)
    if quat:  # the attitude itself: attitude predicates read it, and slerp interpolates it
        used += [q for q in QUAT_DIMS if q not in used]
    return used, derive


def read_trajectory_signal(path: str | Path, required: Iterable[str] = (), interpolate: bool = True
                           ) -> tuple[Signal, list[str]]:
    """A trajectory CSV as the :class:`Signal` that ``spaceval spec robustness`` evaluates, and the names of the
    columns derived rather than read.

    The file has a ``t`` column [s, any origin: subtracted from the first stamp exactly in decimal] and the
    ``required`` dimensions, or, for ``roll``/``pitch``/``yaw``, the attitude ``qw qx qy qz`` (body → world): then
    all three Euler angles are derived (ZYX, :func:`~spaceval.models.quaternion.quat_to_euler`, made continuous
    in time), as the judge derives them. Quaternions whose norm is off by more than 10⁻³ are refused, others
    normalised and made sign-continuous (so they interpolate the short way); they are kept as ``qw..qz``.
    Only ``t`` and the columns used are read: a row whose used cells are all empty carries no sample (a
    multi-rate log of :func:`write_csv` fills the pose cells on the pose rows only) and is skipped; a row with
    some of them empty is refused. Errors name the file, line and column (not UTF-8, no ``t``, repeated or
    missing columns, a value that is not a number, NaN or infinite, time not strictly increasing).
    """
    p = Path(path)
    with trajectory_table(p) as (reader, header):
        used, derive = _used_columns(header, [r for r in required if r != "t"], f"{p}:1")
        idx = [header.index(c) for c in used]
        it = header.index("t")
        rows: list[list[float]] = []
        times: list[float] = []
        first: Decimal | None = None
        for row in csv_rows(reader, p):
            where = f"{p}:{reader.line_num}"
            if not row or all(not c.strip() for c in row):
                continue
            if len(row) != len(header):
                raise SpacevalError(f"expected {len(header)} values, got {len(row)}", where=where)
            cells = [row[i].strip() for i in idx]
            if used and not any(cells):
                continue  # no sample of the used columns on this row (another group's row of a multi-rate log)
            empty = [c for c, v in zip(used, cells, strict=True) if not v]
            if empty:
                raise SpacevalError(f"column '{empty[0]}' is empty on a row where "
                                    f"{', '.join(c for c, v in zip(used, cells, strict=True) if v)} are filled",
                                    where=where)
            vals = []
            for name, cell in zip(used, cells, strict=True):
                if cell.lower().lstrip("+-") in ("nan", "inf", "infinity"):
                    raise SpacevalError(f"column '{name}' is {cell} (NaN or infinite)", where=where)
                vals.append(number(cell, name, where))
            cell = row[it].strip()
            if cell.lower().lstrip("+-") in ("nan", "inf", "infinity"):
                raise SpacevalError(f"column 't' is {cell} (NaN or infinite)", where=where)
            stamp = _decimal(cell, "t", where)
            if first is None:
                first = stamp
            tau = float(stamp - first)  # exact in decimal, one rounding
            if times and tau <= times[-1]:
                raise SpacevalError(f"time is not increasing: t = {cell} after {float(first) + times[-1]:.15g}",
                                    where=where)
            times.append(tau)
            rows.append(vals)
    if not rows:
        raise SpacevalError("trajectory has no samples", where=str(p))
    data = np.array(rows, float).reshape(len(rows), len(used))
    cols = {c: data[:, i] for i, c in enumerate(used)}
    derived: list[str] = []
    if all(q in cols for q in QUAT_DIMS):
        q = np.column_stack([cols[d] for d in QUAT_DIMS])
        n = np.linalg.norm(q, axis=1)
        bad = np.abs(n - 1.0) > MAX_QUAT_NORM_ERROR
        if bad.any():
            k = int(np.argmax(bad))
            raise SpacevalError(f"qw, qx, qy, qz is not a unit quaternion (norm {n[k]:.6g}) at t = "
                                f"{float(first) + times[k]:.15g}", where=str(p))
        q = q / n[:, None]
        q[q[:, 0] < 0] *= -1.0  # canonical, as the judge's conditioning, then sign-continuous (executed_signal)
        flip = np.cumprod(np.where(np.sum(q[1:] * q[:-1], axis=1) < 0, -1.0, 1.0))
        q[1:] *= flip[:, None]
        cols.update({d: q[:, i] for i, d in enumerate(QUAT_DIMS)})
        if derive:
            rpy = np.asarray(quat_to_euler(q), float).reshape(-1, 3)
            rpy[:, 0], rpy[:, 2] = np.unwrap(rpy[:, 0]), np.unwrap(rpy[:, 2])  # continuous in time
            for i, d in enumerate(EULER_DIMS):
                if d not in cols:
                    cols[d] = rpy[:, i]
                    derived.append(d)
    sig = Signal(np.asarray(times, float), cols, interpolate=interpolate,
                 origin=first if first is not None else Decimal(0))
    return sig, derived
