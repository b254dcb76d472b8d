"""Spatial robustness (paper eq. 2) and Boolean satisfaction on sampled signals, vectorised.

Time is discrete: a signal is sampled at increasing times ``t_0 < t_1 < ...`` (the planner's knots
or a plant's dense samples, uniform or not), and a temporal operator with interval ``[a, b]`` at
sample ``k`` ranges over the samples ``j`` with ``t_k + a <= t_j <= t_k + b`` (a tolerance of
1e-9 relative absorbs rounding in the knot times). Windows that run past the end of the signal are
truncated; an empty window gives ``-inf`` for F and Until and ``+inf`` for G (the conventions of
rtamt's discrete-time offline monitor, the test oracle).

Every operator computes the whole robustness time series in one pass, with no Python loop per
sample:

* F and G: range-max/min queries on a sparse table (O(n log n) build, O(1) per query, any window
  lengths, so non-uniform sampling works too).
* Until: ``max_{τ∈t+[a,b]} min(ρ2(τ), min_{s∈[t,τ]} ρ1(s))`` (the paper's closed ``[t, τ]``) is split
  as ``min(min_{s∈[t, t+a)} ρ1(s), V(t+a, t+b))`` where ``V(i, j) = (c_i ∘ … ∘ c_j)(−∞)`` with
  ``c_k(x) = min(ρ1_k, max(ρ2_k, x))``. These clamp maps are closed under composition
  (``(A1,B1)∘(A2,B2) = (min(A1, max(B1, A2)), max(B1, B2))``), so windowed compositions come from
  a doubling table in O(n log w). Only min and max are used: results are exact, not approximate.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.spec.attitude import ATTITUDE_NODES, attitude_rho
from spaceval.spec.formula import (
    Always,
    And,
    Eventually,
    FalseF,
    Formula,
    Implies,
    InRegion,
    Interval,
    Linear,
    Not,
    Or,
    Region,
    TrueF,
    Until,
)
from spaceval.spec.printer import num, to_text

INF = np.inf


@dataclass
class Signal:
    """A sampled signal: strictly increasing times ``t`` [s] and one array per named dimension."""

    t: np.ndarray
    values: dict[str, np.ndarray]

    def __post_init__(self) -> None:
        self.t = np.asarray(self.t, dtype=float)
        if self.t.ndim != 1 or self.t.size == 0:
            raise SpacevalError("signal time must be a non-empty 1-D array")
        if not np.all(np.isfinite(self.t)):
            raise SpacevalError("signal time contains NaN or infinite values")
        if self.t.size > 1 and not np.all(np.diff(self.t) > 0):
            k = int(np.argmax(np.diff(self.t) <= 0)) + 1
            raise SpacevalError(f"signal time is not strictly increasing at sample {k} (t = {self.t[k]:g})")
        vals = {}
        for k, v in self.values.items():
            a = np.asarray(v, dtype=float)
            if a.shape != self.t.shape:
                raise SpacevalError(f"signal '{k}' has {a.size} samples, time has {self.t.size}")
            vals[k] = a
        self.values = vals

    def __len__(self) -> int:
        return int(self.t.size)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.values[name]
        except KeyError:
            raise SpacevalError(
                f"the signal has no dimension '{name}' (it has: {', '.join(self.values) or 'none'})"
            ) from None


# --- window machinery ---------------------------------------------------------------------------------


def window_bounds(t: np.ndarray, iv: Interval) -> tuple[np.ndarray, np.ndarray]:
    """Index bounds ``lo, hi`` (inclusive) of the samples in ``t_k + [a, b]`` for every k; empty if lo > hi."""
    tol = 1e-9 * max(1.0, float(np.abs(t).max()))
    lo = np.searchsorted(t, t + iv.lo - tol, side="left")
    hi = np.searchsorted(t, t + iv.hi + tol, side="right") - 1
    return lo, hi


class _SparseTable:
    """Range max (or min) queries over a fixed array."""

    def __init__(self, x: np.ndarray, op: np.ufunc, identity: float) -> None:
        n = x.size
        levels = [x]
        k = 1
        while (1 << k) <= n:
            prev = levels[-1]
            half = 1 << (k - 1)
            nxt = np.full(n, identity)
            nxt[: n - (1 << k) + 1] = op(prev[: n - (1 << k) + 1], prev[half : half + n - (1 << k) + 1])
            levels.append(nxt)
            k += 1
        self.table = np.vstack(levels)
        self.op = op
        self.identity = identity

    def query(self, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        out = np.full(lo.shape, self.identity)
        ok = lo <= hi
        if not ok.any():
            return out
        l, h = lo[ok], hi[ok]
        k = np.floor(np.log2(h - l + 1)).astype(np.int64)
        out[ok] = self.op(self.table[k, l], self.table[k, h - (1 << k) + 1])
        return out


def _windowed(x: np.ndarray, t: np.ndarray, iv: Interval, op: np.ufunc, identity: float) -> np.ndarray:
    lo, hi = window_bounds(t, iv)
    return _SparseTable(x, op, identity).query(lo, hi)


def _until(r1: np.ndarray, r2: np.ndarray, t: np.ndarray, iv: Interval) -> np.ndarray:
    n = t.size
    lo, hi = window_bounds(t, iv)
    idx = np.arange(n)
    # min of r1 over [t, t+a): samples idx .. lo-1
    pre = _SparseTable(r1, np.minimum, INF).query(idx, np.minimum(lo, n) - 1)
    # doubling table of clamp compositions (A, B) over blocks of length 2^k starting at i
    As, Bs = [r1.copy()], [r2.copy()]
    k = 1
    while (1 << k) <= n:
        A, B = As[-1], Bs[-1]
        half = 1 << (k - 1)
        m = n - (1 << k) + 1
        nA = np.full(n, INF)
        nB = np.full(n, -INF)
        A1, B1, A2, B2 = A[:m], B[:m], A[half : half + m], B[half : half + m]
        nA[:m] = np.minimum(A1, np.maximum(B1, A2))
        nB[:m] = np.maximum(B1, B2)
        As.append(nA)
        Bs.append(nB)
        k += 1
    accA = np.full(n, INF)  # identity clamp
    accB = np.full(n, -INF)
    length = np.where(lo <= hi, hi - lo + 1, 0)
    pos = lo.copy()
    for k in range(len(As) - 1, -1, -1):
        take = (length >> k) & 1 == 1
        if not take.any():
            continue
        p = pos[take]
        A2, B2 = As[k][p], Bs[k][p]
        A1, B1 = accA[take], accB[take]
        accA[take] = np.minimum(A1, np.maximum(B1, A2))
        accB[take] = np.maximum(B1, B2)
        pos[take] = p + (1 << k)
    V = np.where(length > 0, np.minimum(accA, accB), -INF)
    return np.minimum(pre, V)


# --- evaluation ---------------------------------------------------------------------------------------


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angle(s) [rad] mapped to (-π, π]."""
    w = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


def region_margins(region: Region, signal: Signal) -> np.ndarray:
    """Face margins ``b_i - H_i s`` as an array (2·ndims, n): rows ``upper - s_d`` and ``s_d - lower``.

    On wrapping angle dimensions the margins are taken for the representative of ``s_d`` nearest the
    region's centre.
    """
    rows = []
    for d, c, w, wrap in zip(region.dims, region.center, region.widths, region.wrap, strict=True):
        s = signal[d]
        if wrap:
            delta = wrap_angle(s - c)
            rows.append(w / 2 - delta)
            rows.append(w / 2 + delta)
        else:
            rows.append((c + w / 2) - s)
            rows.append(s - (c - w / 2))
    rows.extend(attitude_rho(a, signal) for a in region.attitude)
    return np.vstack(rows)


@dataclass
class Evaluator:
    """Robustness time series of every sub-formula of a formula on one signal (memoised)."""

    signal: Signal
    regions: Mapping[str, Region] = field(default_factory=dict)
    cache: dict[Formula, np.ndarray] = field(default_factory=dict)

    def rho(self, f: Formula) -> np.ndarray:
        got = self.cache.get(f)
        if got is None:
            got = self._eval(f)
            self.cache[f] = got
        return got

    def region(self, name: str) -> Region:
        try:
            return self.regions[name]
        except KeyError:
            raise SpacevalError(
                f"unknown region '{name}' (defined: {', '.join(self.regions) or 'none'})"
            ) from None

    def _eval(self, f: Formula) -> np.ndarray:
        t = self.signal.t
        if isinstance(f, TrueF):
            return np.full(t.size, INF)
        if isinstance(f, FalseF):
            return np.full(t.size, -INF)
        if isinstance(f, Linear):
            acc = np.full(t.size, -f.bound)
            for name, c in f.coefs:
                acc = acc + c * self.signal[name]
            return acc
        if isinstance(f, InRegion):
            return region_margins(self.region(f.region), self.signal).min(axis=0)
        if isinstance(f, ATTITUDE_NODES):
            return attitude_rho(f, self.signal)
        if isinstance(f, Not):
            return -self.rho(f.arg)
        if isinstance(f, And):
            return np.minimum.reduce([self.rho(a) for a in f.args])
        if isinstance(f, Or):
            return np.maximum.reduce([self.rho(a) for a in f.args])
        if isinstance(f, Implies):
            return np.maximum(-self.rho(f.lhs), self.rho(f.rhs))
        if isinstance(f, Eventually):
            return _windowed(self.rho(f.arg), t, f.interval, np.maximum, -INF)
        if isinstance(f, Always):
            return _windowed(self.rho(f.arg), t, f.interval, np.minimum, INF)
        if isinstance(f, Until):
            return _until(self.rho(f.lhs), self.rho(f.rhs), t, f.interval)
        raise TypeError(f"not a formula node: {f!r}")


def robustness(
    phi: Formula, signal: Signal, regions: Mapping[str, Region] | None = None
) -> np.ndarray:
    """The robustness time series ρ_φ(t_k, s) for every sample k (array of the signal's length)."""
    return Evaluator(signal, regions or {}).rho(phi)


def satisfied(phi: Formula, signal: Signal, regions: Mapping[str, Region] | None = None, k: int = 0) -> bool:
    """Boolean satisfaction at sample ``k``: ρ ≥ 0 (the predicate convention μ(x) ≥ 0 ⇒ ⊤)."""
    return bool(robustness(phi, signal, regions)[k] >= 0)


# --- the deciding sub-formula -----------------------------------------------------------------------------


@dataclass
class Critical:
    """Where the value of ρ comes from: the predicate (leaf), the sample and, for regions, the face."""

    formula: str
    time: float
    value: float
    face: str | None
    path: list[str]

    def as_dict(self) -> dict:
        return {"formula": self.formula, "time": self.time, "value": self.value, "face": self.face,
                "path": self.path}

    def describe(self) -> str:
        face = f", face {self.face}" if self.face else ""
        return f"{self.formula} at t = {num(round(self.time, 9))} s (value {self.value:.6g}{face})"


def critical(phi: Formula, ev: Evaluator, k: int = 0) -> Critical:
    """Follow the min/max choices from ``phi`` at sample ``k`` down to the predicate that sets ρ."""
    t = ev.signal.t
    path: list[str] = []
    f = phi
    while True:
        path.append(to_text(f))
        if isinstance(f, Not):
            f = f.arg
            continue
        if isinstance(f, (And, Or)):
            vals = np.array([ev.rho(a)[k] for a in f.args])
            f = f.args[int(np.argmin(vals) if isinstance(f, And) else np.argmax(vals))]
            continue
        if isinstance(f, Implies):
            f = f.lhs if -ev.rho(f.lhs)[k] >= ev.rho(f.rhs)[k] else f.rhs
            continue
        if isinstance(f, (Eventually, Always)):
            lo, hi = window_bounds(t, f.interval)
            l, h = int(lo[k]), int(hi[k])
            if l > h:
                return Critical(to_text(f), float(t[k]), float(ev.rho(f)[k]), "empty time window", path)
            w = ev.rho(f.arg)[l : h + 1]
            k = l + int(np.argmax(w) if isinstance(f, Eventually) else np.argmin(w))
            f = f.arg
            continue
        if isinstance(f, Until):
            lo, hi = window_bounds(t, f.interval)
            l, h = int(lo[k]), int(hi[k])
            if l > h:
                return Critical(to_text(f), float(t[k]), float(ev.rho(f)[k]), "empty time window", path)
            r1, r2 = ev.rho(f.lhs), ev.rho(f.rhs)
            best, arg = -INF, (f.rhs, l)
            for tau in range(l, h + 1):  # a single window at a single time: a scalar scan is fine
                s = k + int(np.argmin(r1[k : tau + 1]))
                cand = (f.rhs, tau) if r2[tau] <= r1[s] else (f.lhs, s)
                v = min(r2[tau], r1[s])
                if v > best:
                    best, arg = v, cand
            f, k = arg
            continue
        face = None
        if isinstance(f, InRegion):
            region = ev.region(f.region)
            margins = region_margins(region, ev.signal)[:, k]
            i = int(np.argmin(margins))
            if i >= 2 * len(region.dims):
                face = to_text(region.attitude[i - 2 * len(region.dims)])
            else:
                d = region.dims[i // 2]
                face = (f"{d} <= {region.upper[i // 2]:.6g}" if i % 2 == 0
                        else f"{d} >= {region.lower[i // 2]:.6g}")
        return Critical(to_text(f), float(t[k]), float(ev.rho(f)[k]), face, path)
