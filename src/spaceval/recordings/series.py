"""Recorded signals of a pool test as plain arrays, and their conditioning for the offline verdict.

A :class:`Recording` holds one :class:`Series` per *role*:

* ``pose`` (required): the executed pose ``[p_W (3) m, q_WB (4)]`` that δ and ρ are computed on (mocap);
* ``measurement`` (optional, default: the pose): the pose the EKF sees, with the body twist
  ``[v_B (3) m/s, ω_B (3) rad/s]`` when the recording has one (``nav_msgs/Odometry``); without a twist it is
  derived from the poses (:func:`twist_from_poses`);
* ``wrench`` (required): the applied body wrench ``[F_B (3) N, τ_B (3) N·m]`` (what the underwater EKF is
  driven with);
* ``space_wrench`` (optional): the spacecraft wrench before feedback equivalence (the space-equivalent EKF's
  input); without it, it is recovered from the applied wrench by inverting eq. 19.

Times are integer nanoseconds (``t_ns``: the message's own stamp; ``recv_ns``: when the recorder received it,
bags only). :func:`condition` turns a recording into mission-time arrays in seconds, handling — or refusing
with a message naming the file, topic and time — every kind of mess a real recording has; what it did is
listed in :attr:`Conditioned.notes` and its gaps in :attr:`Conditioned.gaps`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spaceval.errors import SpacevalError

# frames: NED/FRD ↔ ENU/FLU live in one place for the recordings, the PX4 bridge and the log readers
from spaceval.models.frames import BODY_FRAMES, WORLD_FRAMES, body_to_flu, pose_to_enu  # noqa: F401 (re-exported)
from spaceval.models.quaternion import quat_multiply, rotate_inverse

ROLES = ("pose", "measurement", "wrench", "space_wrench")
WIDTH = {"pose": 7, "measurement": 7, "wrench": 6, "space_wrench": 6}

# --- data ------------------------------------------------------------------------------------------------


@dataclass
class Series:
    """Samples of one role: ``t_ns`` (n,) int64 stamps, ``values`` (n, k), optional ``twist`` (n, 6) (the
    measurement role only) and ``recv_ns`` (n,) receive times. ``source`` names it in messages
    (``file:topic``); ``world``/``body`` the frames it was recorded in; ``stamped`` whether ``t_ns`` is the
    message's own stamp (False: the receive time)."""

    role: str
    source: str
    t_ns: np.ndarray
    values: np.ndarray
    twist: np.ndarray | None = None
    recv_ns: np.ndarray | None = None
    world: str = "enu"
    body: str = "flu"
    stamped: bool = True

    def __post_init__(self) -> None:
        self.t_ns = np.asarray(self.t_ns, np.int64).reshape(-1)
        self.values = np.asarray(self.values, float).reshape(self.t_ns.size, -1)
        if self.twist is not None:
            self.twist = np.asarray(self.twist, float).reshape(self.t_ns.size, 6)
        if self.recv_ns is not None:
            self.recv_ns = np.asarray(self.recv_ns, np.int64).reshape(self.t_ns.size)

    def __len__(self) -> int:
        return int(self.t_ns.size)

    def take(self, keep: np.ndarray) -> Series:
        """The samples selected by ``keep`` (boolean mask or indices)."""
        return Series(self.role, self.source, self.t_ns[keep], self.values[keep],
                      None if self.twist is None else self.twist[keep],
                      None if self.recv_ns is None else self.recv_ns[keep], self.world, self.body, self.stamped)


@dataclass
class Recording:
    """A recorded run: ``file`` it came from, ``format`` (``mcap``, ``sqlite3``, ``csv``), one :class:`Series`
    per role, and the mission start if the recording marks one (``start_ns``, on the clock of
    ``start_source``, and that source's receive time ``start_recv_ns``). ``notes``: what the reader did that
    the judgement should say (samples it dropped or could not pair, a cut final message); :func:`condition`
    puts them first in :attr:`Conditioned.notes`."""

    file: str
    format: str
    series: dict[str, Series]
    start_ns: int | None = None
    start_source: str | None = None
    start_recv_ns: int | None = None
    start_stamped: bool = True
    notes: list[str] = field(default_factory=list)

    def __getitem__(self, role: str) -> Series:
        return self.series[role]


@dataclass
class ConditionOptions:
    """How :func:`condition` treats a recording.

    ``start_s``: mission start [s] after the first pose sample (None: the recording's start marker, else the
    first pose sample). ``clock_offsets``: ``{role: seconds}`` added to that role's stamps to put them on the
    pose clock (declared offsets override the automatic alignment). ``align_clocks``: estimate each topic's
    clock offset against the pose topic from the bag's receive times and correct it when it exceeds
    ``align_tolerance_s``. ``gap_factor``: an interval longer than this many nominal periods is a gap.
    """

    start_s: float | None = None
    clock_offsets: dict[str, float] = field(default_factory=dict)
    align_clocks: bool = True
    align_tolerance_s: float = 0.005
    gap_factor: float = 1.5
    max_quat_norm_error: float = 1e-3


@dataclass(frozen=True)
class Gap:
    role: str
    source: str
    start_s: float  # mission time of the last sample before the gap [s]
    end_s: float  # mission time of the first sample after it [s]

    @property
    def length_s(self) -> float:
        return self.end_s - self.start_s

    def as_dict(self) -> dict[str, Any]:
        return {"role": self.role, "source": self.source, "start_s": self.start_s, "end_s": self.end_s,
                "length_s": self.length_s}


@dataclass
class Conditioned:
    """A recording on one clock, in seconds of mission time (0 = mission start), ENU/FLU, sorted.

    ``t[role]`` (n,) and ``values[role]`` (n, k); ``twist`` (n, 6) for the measurement when recorded
    (None: derive it); ``period_s[role]`` the median sampling interval; ``offsets_s[role]`` the clock
    correction applied; ``gaps`` every interval longer than ``gap_factor`` periods inside the mission window;
    ``longest_s[role]`` the longest interval between samples there; ``notes`` what was done, in words.
    """

    file: str
    format: str
    t: dict[str, np.ndarray]
    values: dict[str, np.ndarray]
    twist: np.ndarray | None
    sources: dict[str, str]
    period_s: dict[str, float]
    offsets_s: dict[str, float]
    start_epoch_s: float
    gaps: list[Gap]
    longest_s: dict[str, float]
    notes: list[str]
    #: each role's own stamps [ns] (sorted, before any clock correction): how errors name a sample
    stamps_ns: dict[str, np.ndarray] = field(default_factory=dict)

    def report(self) -> dict[str, Any]:
        """The summary's ``recording`` section: sources, rates, clock corrections, gaps and notes."""
        by_role: dict[str, Any] = {}
        for role in self.t:
            g = [x for x in self.gaps if x.role == role]
            by_role[role] = {"source": self.sources[role], "samples": int(self.t[role].size),
                             "period_s": self.period_s[role], "clock_offset_s": self.offsets_s.get(role, 0.0),
                             "gaps": len(g), "gap_time_s": float(sum(x.length_s for x in g)),
                             "longest_interval_s": self.longest_s.get(role)}
        longest = sorted(self.gaps, key=lambda x: -x.length_s)[:100]
        return {"file": self.file, "format": self.format, "mission_start_epoch_s": self.start_epoch_s,
                "topics": by_role, "gaps": [x.as_dict() for x in sorted(longest, key=lambda x: x.start_s)],
                "gaps_total": len(self.gaps), "notes": list(self.notes)}


# --- conditioning ------------------------------------------------------------------------------------------


def _where(s: Series, t_ns: int | None = None) -> str:
    return s.source if t_ns is None else f"{s.source} at stamp {t_ns / 1e9:.9f} s"


def _clean(s: Series, opts: ConditionOptions, notes: list[str]) -> Series:
    """Non-finite samples dropped, quaternions checked and normalised, sorted, exact duplicates dropped."""
    if len(s) == 0:
        raise SpacevalError(f"no messages on the {s.role} topic", where=s.source)
    if s.values.shape[1] != WIDTH[s.role]:
        raise SpacevalError(f"{s.role} samples have {s.values.shape[1]} values, expected {WIDTH[s.role]}",
                            where=s.source)
    ok = np.isfinite(s.values).all(axis=1)
    if s.twist is not None:
        ok &= np.isfinite(s.twist).all(axis=1)
    if not ok.all():
        # refused, not dropped: a sample that is NaN or infinite says the pipeline failed there, and dropping it
        # would hide what happened (docs/judge.md, "Plausibility")
        k = int(np.argmax(~ok))
        bad = s.values[k] if not np.isfinite(s.values[k]).all() else s.twist[k]
        raise SpacevalError(f"{s.role} sample is not finite ({', '.join(f'{v:g}' for v in bad)}); "
                            f"{int((~ok).sum())} such samples", where=_where(s, int(s.t_ns[k])))
    if s.role in ("pose", "measurement"):
        n = np.linalg.norm(s.values[:, 3:7], axis=1)
        bad = np.abs(n - 1.0) > opts.max_quat_norm_error
        if bad.any():
            k = int(np.argmax(bad))
            raise SpacevalError(f"orientation is not a unit quaternion (norm {n[k]:.6g})",
                                where=_where(s, int(s.t_ns[k])))
        v = s.values.copy()
        v[:, 3:7] /= n[:, None]
        v[:, 3:7] = np.where(v[:, 3:4] < 0, -v[:, 3:7], v[:, 3:7])
        s = Series(s.role, s.source, s.t_ns, v, s.twist, s.recv_ns, s.world, s.body, s.stamped)
    back = np.diff(s.t_ns) < 0
    if back.any():
        k = int(np.argmax(back)) + 1
        notes.append(f"{s.source}: {int(back.sum())} stamps out of order (first at stamp {s.t_ns[k] / 1e9:.9f} s);"
                     " samples sorted by stamp")
        s = s.take(np.argsort(s.t_ns, kind="stable"))
    same = np.diff(s.t_ns) == 0
    if same.any():
        a, b = s.values[:-1][same], s.values[1:][same]
        differ = ~np.all(a == b, axis=1)
        if s.twist is not None:
            differ |= ~np.all(s.twist[:-1][same] == s.twist[1:][same], axis=1)
        if differ.any():
            k = int(np.flatnonzero(same)[np.argmax(differ)])
            raise SpacevalError("two messages with the same stamp carry different values",
                                where=_where(s, int(s.t_ns[k])))
        notes.append(f"{s.source}: dropped {int(same.sum())} duplicated messages")
        s = s.take(np.r_[True, ~same])
    return s


def _to_project_frames(s: Series) -> Series:
    v, tw = s.values, s.twist
    if s.role in ("pose", "measurement"):
        if s.world not in WORLD_FRAMES:
            raise SpacevalError(f"unknown world frame '{s.world}' (expected enu or ned)", where=s.source)
        if s.world == "ned":
            v = pose_to_enu(v)
            if tw is not None:
                tw = body_to_flu(tw)
    else:
        if s.body not in BODY_FRAMES:
            raise SpacevalError(f"unknown body frame '{s.body}' (expected flu or frd)", where=s.source)
        if s.body == "frd":
            v = body_to_flu(v)
    return Series(s.role, s.source, s.t_ns, v, tw, s.recv_ns, "enu", "flu", s.stamped)


def _recv_offset(s: Series) -> float | None:
    """Median (receive time − stamp) [ns] of a stamped series with receive times."""
    if s.recv_ns is None or not s.stamped:
        return None
    return float(np.median((s.recv_ns - s.t_ns).astype(float)))


def _period(t: np.ndarray) -> float:
    d = np.diff(t)
    return float(np.median(d)) if d.size else math.nan


def condition(rec: Recording, t_f: float, opts: ConditionOptions | None = None) -> Conditioned:
    """The recording on the pose clock, in mission time, ENU/FLU, sorted, with its gaps (module docstring).

    ``t_f`` is the mission's duration [s] (the underwater plan's last knot). Refused (``SpacevalError`` naming
    file, topic and time): missing roles, empty topics, non-unit quaternions, one stamp with two different
    values, a recording that does not cover the mission ``[0, t_f]`` on the pose or measurement topic, no
    wrench in the mission window.
    """
    opts = opts or ConditionOptions()
    notes: list[str] = list(rec.notes)
    for role in ("pose", "wrench"):
        if role not in rec.series:
            raise SpacevalError(f"the recording has no {role} signal", where=rec.file)
    series = {r: _to_project_frames(_clean(s, opts, notes)) for r, s in rec.series.items()}
    for r, s in series.items():
        if rec.series[r].world == "ned" and r in ("pose", "measurement"):
            notes.append(f"{s.source}: converted from NED/FRD to ENU/FLU")
        if rec.series[r].body == "frd" and r in ("wrench", "space_wrench"):
            notes.append(f"{s.source}: converted from FRD to FLU")

    # clocks: every stamp onto the pose topic's clock
    pose_off = _recv_offset(series["pose"])
    offsets: dict[str, float] = {"pose": 0.0}
    for r, s in series.items():
        if r == "pose":
            continue
        if r in opts.clock_offsets:
            offsets[r] = float(opts.clock_offsets[r])
            notes.append(f"{s.source}: declared clock offset {offsets[r] * 1e3:+.3f} ms applied")
            continue
        offsets[r] = 0.0
        if not opts.align_clocks or pose_off is None or s.recv_ns is None:
            continue
        own = _recv_offset(s) if s.stamped else 0.0
        d = (own - pose_off) / 1e9  # this topic's stamps + d = pose-clock stamps
        if abs(d) > opts.align_tolerance_s:
            offsets[r] = d
            notes.append(f"{s.source}: stamps are {d * 1e3:+.1f} ms off the pose topic's clock (median receive-time "
                         f"difference); corrected")
        else:
            notes.append(f"{s.source}: clock within {opts.align_tolerance_s * 1e3:g} ms of the pose topic "
                         f"({d * 1e3:+.2f} ms); not corrected")
    for r in opts.clock_offsets:
        if r not in series and r != "pose":
            raise SpacevalError(f"clock offset declared for '{r}', which the recording does not have "
                                f"(roles: {', '.join(series)})")
    if "pose" in opts.clock_offsets and opts.clock_offsets["pose"] != 0.0:
        raise SpacevalError("the pose topic is the reference clock: declare offsets of the other topics")
    t_abs = {r: s.t_ns + int(round(offsets[r] * 1e9)) for r, s in series.items()}

    # mission start
    first = int(t_abs["pose"][0])
    if opts.start_s is not None:
        start = first + int(round(opts.start_s * 1e9))
        notes.append(f"mission start: {opts.start_s:g} s after the first pose sample (--start)")
    elif rec.start_ns is not None:
        if rec.start_stamped:
            start = int(rec.start_ns)
            if opts.align_clocks and pose_off is not None and rec.start_recv_ns is not None:
                d = (rec.start_recv_ns - rec.start_ns - pose_off) / 1e9
                if abs(d) > opts.align_tolerance_s:
                    start += int(round(d * 1e9))
        else:
            start = int(rec.start_ns) - (int(round(pose_off)) if pose_off is not None else 0)
        notes.append(f"mission start: the first message on {rec.start_source}, "
                     f"{(start - first) / 1e9:.3f} s after the first pose sample")
    else:
        start = first
        notes.append("mission start: the first pose sample (no --start or --start-topic given)")

    t = {r: (v - start) / 1e9 for r, v in t_abs.items()}
    values = {r: s.values for r, s in series.items()}
    twist = series["measurement"].twist if "measurement" in series else None
    sources = {r: s.source for r, s in series.items()}
    period = {r: _period(t[r]) for r in t}

    # coverage of the mission window on the pose and measurement clocks
    for r in ("pose", "measurement"):
        if r not in t:
            continue
        # the pose must be seen at 0 and at t_f (the formula's first and last instants); the EKF's
        # measurements may start or end within 1.5 periods of them
        tol = 1.5 * period[r] if r == "measurement" and math.isfinite(period[r]) else 1e-9
        src = sources[r]
        if t[r][0] > tol:
            raise SpacevalError(f"the first {r} sample is at mission time {t[r][0]:.4f} s: the recording starts "
                                f"after the mission start", where=src)
        if t[r][-1] < t_f - tol:
            raise SpacevalError(f"the last {r} sample is at mission time {t[r][-1]:.3f} s, before the mission "
                                f"ends at t_f = {t_f:.3f} s", where=src)
    tp = t["pose"]
    if not np.any((tp > 0) & (tp < t_f)):
        # samples before 0 and after t_f only: the mission itself was not seen
        raise SpacevalError(f"no pose sample inside the mission window (0, {t_f:.3f}) s (samples up to "
                            f"{tp[tp <= 0].max():.3f} s and from {tp[tp >= t_f].min():.3f} s mission time)",
                            where=sources["pose"])
    tw = t["wrench"]
    if not np.any((tw >= 0) & (tw <= t_f)):
        raise SpacevalError(f"no wrench message inside the mission window [0, {t_f:.3f}] s (messages from "
                            f"{tw[0]:.3f} to {tw[-1]:.3f} s mission time)", where=sources["wrench"])

    gaps: list[Gap] = []
    longest: dict[str, float] = {}
    for r in t:
        tt = t[r]
        # the mission window from the last sample at or before 0 to the first at or after t_f, so a gap across
        # 0 or t_f counts (and one over the whole mission, when no sample falls inside it)
        lo = max(0, int(np.searchsorted(tt, 0.0, side="right")) - 1)
        hi = min(tt.size - 1, int(np.searchsorted(tt, t_f, side="left")))
        hi = max(hi, lo)
        w = tt[lo:hi + 1]
        d = np.diff(w)
        if r == "wrench":
            # commands are held: the last one before t_f covers the rest of the mission
            d = np.r_[d, max(0.0, t_f - w[-1])] if w[-1] < t_f else d
        longest[r] = float(d.max()) if d.size else math.nan
        if not math.isfinite(period[r]):
            continue
        big = np.flatnonzero(d > opts.gap_factor * period[r])
        for k in big:
            a = float(w[k])
            b = float(w[k + 1]) if k + 1 < w.size else t_f
            gaps.append(Gap(r, sources[r], a, b))
    for r in t:
        g = [x for x in gaps if x.role == r]
        if g:
            m = max(g, key=lambda x: x.length_s)
            notes.append(f"{sources[r]}: {len(g)} gaps (intervals > {opts.gap_factor:g} × the "
                         f"{period[r] * 1e3:.1f} ms period), {sum(x.length_s for x in g):.3f} s in all, the longest "
                         f"{m.length_s:.3f} s from t = {m.start_s:.3f} s")
    return Conditioned(rec.file, rec.format, t, values, twist, sources, period, offsets, start / 1e9, gaps,
                       longest, notes, {r: s.t_ns for r, s in series.items()})


# --- plausibility and coverage ------------------------------------------------------------------------------


@dataclass(frozen=True)
class Plausibility:
    """What a recorded sample may be (docs/judge.md, "Plausibility"): positions within ``position_m`` of the
    origin; between consecutive pose samples ``dt`` apart a move of at most ``speed·dt + jump_m`` [m] and a turn of
    at most ``rate·dt + jump_rad`` [rad]; a recorded twist of at most ``speed + twist_tol`` [m/s] and ``rate +
    twist_tol`` [rad/s]; a command of at most ``wrench[j]`` on axis ``j``. ``speed``/``rate``/``wrench`` already
    hold the generous factor over the platform's bounds (:func:`spaceval.validation.recorded.plausibility`)."""

    speed: float
    rate: float
    wrench: np.ndarray
    position_m: float = 1000.0
    jump_m: float = 0.05
    jump_rad: float = 0.1
    twist_tol: float = 0.1


def _stamp_text(c: Conditioned, role: str, k: int) -> str:
    """``source at stamp S s (mission time T s)`` of sample ``k`` of ``role`` (S on the topic's own clock)."""
    tm = float(c.t[role][k])
    if role in c.stamps_ns:
        ns = int(c.stamps_ns[role][k])
        sign, a = ("-" if ns < 0 else ""), abs(ns)
        return (f"{c.sources[role]} at stamp {sign}{a // 1_000_000_000}.{a % 1_000_000_000:09d} s (mission time "
                f"{tm:.3f} s)")
    raw = c.start_epoch_s + tm - c.offsets_s.get(role, 0.0)
    return f"{c.sources[role]} at stamp {raw:.9f} s (mission time {tm:.3f} s)"


def check_plausible(c: Conditioned, lim: Plausibility) -> None:
    """Refuse (``SpacevalError`` naming topic and stamp) a sample the platform cannot produce: a position beyond
    ``lim.position_m``, a jump or turn between consecutive pose (or measurement) samples beyond the speed and rate
    bounds, a recorded twist beyond them, a command beyond ``lim.wrench``."""
    for role in ("pose", "measurement"):
        if role not in c.t:
            continue
        t, v = c.t[role], c.values[role]
        far = np.abs(v[:, 0:3]) > lim.position_m
        if far.any():
            k = int(np.flatnonzero(far.any(axis=1))[0])
            j = int(np.argmax(far[k]))
            raise SpacevalError(f"{'xyz'[j]} = {v[k, j]:g} m is not a plausible position (beyond ±{lim.position_m:g} m "
                                f"of the origin)", where=_stamp_text(c, role, k))
        if t.size >= 2:
            dt = np.diff(t)
            step = np.linalg.norm(np.diff(v[:, 0:3], axis=0), axis=1)
            cosang = np.clip(np.abs(np.sum(v[1:, 3:7] * v[:-1, 3:7], axis=1)), 0.0, 1.0)
            turn = 2.0 * np.arccos(cosang)
            jump = step > lim.speed * dt + lim.jump_m
            spin = turn > lim.rate * dt + lim.jump_rad
            if jump.any() or spin.any():
                kj = int(np.argmax(jump)) if jump.any() else t.size
                ks = int(np.argmax(spin)) if spin.any() else t.size
                k = min(kj, ks)
                what = (f"the position moves {step[k]:.4g} m in {dt[k]:.4g} s" if k == kj else
                        f"the attitude turns {turn[k]:.4g} rad in {dt[k]:.4g} s")
                lim_text = (f"{lim.speed * dt[k] + lim.jump_m:.4g} m" if k == kj else
                            f"{lim.rate * dt[k] + lim.jump_rad:.4g} rad")
                raise SpacevalError(f"{what} from the previous {role} sample: the platform cannot (at most "
                                    f"{lim_text}: {lim.speed:.3g} m/s, {lim.rate:.3g} rad/s and "
                                    f"{lim.jump_m:g} m / {lim.jump_rad:g} rad of sensor noise)",
                                    where=_stamp_text(c, role, k + 1))
    if c.twist is not None and "measurement" in c.t:
        sp = np.linalg.norm(c.twist[:, 0:3], axis=1)
        rt = np.linalg.norm(c.twist[:, 3:6], axis=1)
        bad = (sp > lim.speed + lim.twist_tol) | (rt > lim.rate + lim.twist_tol)
        if bad.any():
            k = int(np.argmax(bad))
            raise SpacevalError(f"the recorded twist ({sp[k]:.4g} m/s, {rt[k]:.4g} rad/s) is beyond what the platform "
                                f"can reach ({lim.speed:.3g} m/s, {lim.rate:.3g} rad/s)",
                                where=_stamp_text(c, "measurement", k))
    for role in ("wrench", "space_wrench"):
        if role not in c.t:
            continue
        big = np.abs(c.values[role]) > lim.wrench
        if big.any():
            k = int(np.flatnonzero(big.any(axis=1))[0])
            j = int(np.argmax(big[k]))
            raise SpacevalError(f"{('Fx', 'Fy', 'Fz', 'tx', 'ty', 'tz')[j]} = {c.values[role][k, j]:g} is not a "
                                f"plausible command (beyond {lim.wrench[j]:.4g}, ten times what the platform's "
                                "thrusters and the admissible disturbance can give)", where=_stamp_text(c, role, k))


@dataclass(frozen=True)
class Dropout:
    """A stretch of the mission window without samples of ``role`` longer than the dropout threshold."""

    role: str
    start_s: float
    end_s: float

    def as_dict(self) -> dict[str, Any]:
        return {"role": self.role, "start_s": self.start_s, "end_s": self.end_s, "length_s": self.end_s - self.start_s}


def dropouts(c: Conditioned, role: str, t_f: float, threshold_s: float) -> list[Dropout]:
    """The stretches of ``[0, t_f]`` longer than ``threshold_s`` without a sample of ``role`` (from 0 to the first
    sample, between samples, from the last sample to ``t_f``)."""
    tt = c.t[role]
    inside = tt[(tt > 0) & (tt < t_f)]
    before, after = tt[tt <= 0], tt[tt >= t_f]
    # for held commands (the wrench) the last command before 0 covers 0 onwards; for a measurement the one at or
    # before 0 does; the stretch ends at the first sample at or after t_f
    # without a sample at or before 0 the stretch starts at 0; without one at or after t_f it ends at t_f
    pts = np.r_[before[-1:] if before.size else [0.0], inside, after[:1] if after.size else [t_f]]
    out = []
    for k in np.flatnonzero(np.diff(pts) > threshold_s):
        out.append(Dropout(role, max(0.0, float(pts[k])), min(t_f, float(pts[k + 1]))))
    return out


# --- derived twist -----------------------------------------------------------------------------------------


def twist_from_poses(t: np.ndarray, pose: np.ndarray, window_s: float = 0.04, lowpass_tau_s: float = 0.05
                     ) -> np.ndarray:
    """Body twist ``[v_B, ω_B]`` (n, 6) from poses ``[p, q]`` (n, 7) at times ``t`` (n,) [s].

    The differentiation of :mod:`spaceval.sim.sensors` (the mocap pipeline the simulated runs use), written
    for uneven stamps: at sample k, the window starts at the latest sample j with ``t_k − t_j ≥ window_s``
    (less half a median period; the first sample while the window fills), ``v_W = (p_k − p_j)/(t_k − t_j)``
    rotated into the body with the attitude of the window's middle sample, ``ω_B = 2 vec(q_j* ⊗ q_k)/(t_k −
    t_j)``; then a first-order low-pass with ``β_k = 1 − exp(−(t_k − t_{k−1})/τ)``. Starts at rest. On even
    stamps this is exactly the simulated sensor's twist.
    """
    t = np.asarray(t, float)
    pose = np.asarray(pose, float)
    n = t.size
    out = np.zeros((n, 6))
    if n < 2:
        return out
    h = float(np.median(np.diff(t)))
    j = np.searchsorted(t, t - window_s + 0.5 * h, side="right") - 1
    j = np.minimum(np.maximum(j, 0), np.arange(n) - 1)
    j[0] = 0
    k = np.arange(n)
    m = k - j
    mid = j + m // 2 + (m % 2)
    mid = np.where(m > 1, mid, k)
    dt = t - t[j]
    dt[0] = 1.0
    p, q = pose[:, 0:3], pose[:, 3:7]
    vW = (p - p[j]) / dt[:, None]
    vB = np.asarray(rotate_inverse(q[mid], vW))
    qj = q[j] * np.array([1.0, -1.0, -1.0, -1.0])
    dq = np.asarray(quat_multiply(qj, q))
    sgn = np.where(dq[:, 0] >= 0, 2.0, -2.0) / dt
    raw = np.column_stack([vB, sgn[:, None] * dq[:, 1:4]])
    beta = np.ones(n) if lowpass_tau_s <= 0 else 1.0 - np.exp(-np.r_[0.0, np.diff(t)] / lowpass_tau_s)
    nu = np.zeros(6)
    for i in range(1, n):
        nu = nu + beta[i] * (raw[i] - nu)
        out[i] = nu
    return out
