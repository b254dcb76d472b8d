"""Spatial robustness (paper eq. 2) and three-valued satisfaction on sampled signals, vectorised.

A signal is sampled at increasing times ``t_0 < t_1 < ...`` (the planner's knots or a recording,
uniform or not). All window arithmetic is done on the times relative to the first sample,
``τ_k = t_k − t_0``, so a recording stamped in Unix-epoch seconds (~1.7·10⁹) gives the same answers as
the same recording starting at 0. A sample ``j`` is inside the window ``t_k + [a, b]`` when
``τ_k + a − g ≤ τ_j ≤ τ_k + b + g`` with a guard ``g`` of 4 ulp of ``τ_end + b`` (≈ 6·10⁻¹⁴ s on a
75 s mission): enough for knot times ``k·Δt`` against interval bounds written in decimal, far below any
sampling period. Windows that run past the end of the signal are truncated.

Two semantics, chosen by :attr:`Signal.interpolate` (docs/stl.md, "Recorded signals"):

* **samples** (default; the planner's knots): eq. (2) in discrete time, an operator ranges over the samples
  in its window; an empty window gives ``−inf`` for F and U and ``+inf`` for G (rtamt's convention).
* **interpolated** (recorded trajectories, which are continuous in time): the trajectory is the
  piecewise-linear interpolation of the samples (Euler angles the short way; the attitude ``qw..qz`` by slerp,
  the geodesic of SO(3) between two samples), and a window ``t + [a, b]``
  ranges over the samples inside it *and its two ends* ``t + a``, ``t + b`` (as far as the signal
  reaches). A point window ``F[t_f, t_f]`` is the interpolated value at ``t_f``; a window is empty only
  when it starts after the last sample. On a grid whose windows end on samples (knots, or uniform
  sampling with intervals that are multiples of the period) both semantics agree exactly.

Every operator computes its values at all the times it is asked for in one pass, with no Python loop per
sample. Each sub-formula is evaluated on a sorted set of times (its *grid*): the samples, plus, in
interpolated mode, the window ends its parents need.

* F and G: range-max/min queries on a sparse table over the samples (O(n log n) build, O(1) per query,
  any window lengths), combined with the two window ends.
* Until: ``max_{τ} min(ρ2(τ), min_{s∈[t,τ]} ρ1(s))`` (the paper's closed ``[t, τ]``) is split as
  ``min(min_{s∈[t, t+a)} ρ1(s), V)`` where ``V`` composes the clamp maps
  ``c_k(x) = min(ρ1_k, max(ρ2_k, x))`` of the window's points right to left, starting from ``−∞``. The
  maps are closed under composition (``(A1,B1)∘(A2,B2) = (min(A1, max(B1, A2)), max(B1, B2))``), so
  windowed compositions over the samples come from a doubling table in O(n log w). Only min and max are
  used: results are exact, not approximate.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from decimal import Decimal, InvalidOperation

import numpy as np

from spaceval.conventions import quat_interp, wrap_angle  # wrap_angle: also spec.robustness.wrap_angle
from spaceval.errors import SpacevalError
from spaceval.spec.attitude import ATTITUDE_NODES, QUAT_DIMS, attitude_rho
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
from spaceval.spec.printer import to_text

INF = np.inf

#: interpolated evaluation refuses formulas whose grids would exceed this many points per sample
MAX_GRID_FACTOR = 64


@dataclass
class Signal:
    """A sampled signal: strictly increasing times ``t`` [s] and one array per named dimension.

    ``interpolate``: the signal is a recording of a trajectory that is continuous in time (see the module
    docstring); False (default) keeps the discrete-time semantics of the planner's knots.
    ``origin``: the clock time of ``t = 0`` (exact, a :class:`~decimal.Decimal`); the times reported to a
    user are ``origin + t``. :func:`spaceval.trajectory.read_trajectory` stores times relative to the first
    stamp of the file (subtracted exactly in decimal) and the first stamp as the origin.
    """

    t: np.ndarray
    values: dict[str, np.ndarray]
    interpolate: bool = False
    origin: Decimal = Decimal(0)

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
        self.origin = Decimal(self.origin)
        #: times relative to the first sample (exact for epoch stamps: Sterbenz)
        self.tau = self.t - self.t[0]

    def __len__(self) -> int:
        return int(self.t.size)

    def __getitem__(self, name: str) -> np.ndarray:
        try:
            return self.values[name]
        except KeyError:
            raise SpacevalError(
                f"the signal has no dimension '{name}' (it has: {', '.join(self.values) or 'none'})"
            ) from None

    def clock(self, offset: float) -> float:
        """The clock time (``origin + t``) of a time ``offset`` seconds after the first sample."""
        if self.origin == 0:
            return float(self.t[0] + offset)
        return float(self.origin + Decimal(float(self.t[0])) + Decimal(float(offset)))

    def offset_of(self, clock_time: float | str | Decimal) -> float:
        """Seconds after the first sample of a clock time (given as text it is converted exactly)."""
        try:
            c = Decimal(clock_time) if isinstance(clock_time, str) else Decimal(clock_time)
        except (InvalidOperation, ValueError):
            raise SpacevalError(f"'{clock_time}' is not a time in seconds") from None
        if not c.is_finite():
            raise SpacevalError(f"time {clock_time} is not finite")
        return float(c - self.origin - Decimal(float(self.t[0])))


# --- window machinery ---------------------------------------------------------------------------------


def _guard(tau_end: float, iv: Interval) -> float:
    return 4.0 * float(np.spacing(abs(tau_end) + iv.hi))


def _sample_window(tau: np.ndarray, p: np.ndarray, iv: Interval) -> tuple[np.ndarray, np.ndarray]:
    """Index bounds (inclusive) of the samples ``tau`` inside ``p + [a, b]`` for every query time ``p``."""
    g = _guard(float(tau[-1]), iv)
    lo = np.searchsorted(tau, p + iv.lo - g, side="left")
    hi = np.searchsorted(tau, p + iv.hi + g, side="right") - 1
    return lo, hi


def window_bounds(t: np.ndarray, iv: Interval) -> tuple[np.ndarray, np.ndarray]:
    """Index bounds ``lo, hi`` (inclusive) of the samples in ``t_k + [a, b]`` for every k; empty if lo > hi.

    Decided on the times relative to ``t[0]`` with a guard of a few ulp (module docstring): the same
    windows for a signal and the same signal shifted in time.
    """
    t = np.asarray(t, dtype=float)
    tau = t - t[0]
    return _sample_window(tau, tau, iv)


def _snap(tau: np.ndarray, p: np.ndarray, iv: Interval) -> np.ndarray:
    """Window ends ``p`` replaced by the sample time they fall on (within the guard)."""
    g = _guard(float(tau[-1]), iv)
    j = np.clip(np.searchsorted(tau, p), 1, tau.size - 1) if tau.size > 1 else np.zeros(p.shape, np.int64)
    out = p.copy()
    for jj in (j - 1, j):
        near = np.abs(tau[jj] - p) <= g
        out[near] = tau[jj][near]
    return out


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


def _clamp_compose(r1: np.ndarray, r2: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The clamp composition ``(A, B)`` of the samples ``lo..hi`` for every query (identity if empty)."""
    n = r1.size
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
    accA = np.full(lo.shape, INF)  # identity clamp
    accB = np.full(lo.shape, -INF)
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
    return accA, accB


# --- evaluation ---------------------------------------------------------------------------------------


def region_view_dims(region: Region) -> tuple[str, ...] | None:
    """The signal columns a region's robustness reads: its box dimensions, or every column (None) when it has
    attitude conditions (the attitude and, for cones toward a point, the position)."""
    return None if region.attitude else region.dims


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


_TEMPORAL = (Eventually, Always, Until)
_BOOLEAN = (Not, And, Or, Implies)


def _nodes_top_down(root: Formula) -> list[Formula]:
    """The distinct sub-formulas of ``root``, every node after all of its parents (iterative)."""
    parents: dict[Formula, int] = {root: 0}
    stack = [root]
    seen = {root}
    while stack:
        f = stack.pop()
        for c in f.children():
            parents[c] = parents.get(c, 0) + 1
            if c not in seen:
                seen.add(c)
                stack.append(c)
    order: list[Formula] = []
    ready = [root]
    while ready:
        f = ready.pop()
        order.append(f)
        for c in f.children():
            parents[c] -= 1
            if parents[c] == 0:
                ready.append(c)
    return order


@dataclass
class Evaluator:
    """Robustness of every sub-formula of a formula on one signal (memoised).

    :meth:`rho` gives the series at the samples, :meth:`value` the value at any time of the signal's span
    (interpolated signals) or at a sample (sampled signals).
    """

    signal: Signal
    regions: Mapping[str, Region] = field(default_factory=dict)
    cache: dict[Formula, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)

    # --- public
    def rho(self, f: Formula) -> np.ndarray:
        """ρ_f at every sample (array of the signal's length)."""
        self._ensure(f, None)
        grid, vals = self.cache[f]
        if grid is self.signal.tau:
            return vals
        return vals[np.searchsorted(grid, self.signal.tau)]

    def value(self, f: Formula, offset: float) -> float:
        """ρ_f at ``offset`` seconds after the first sample."""
        p = self.point(offset)
        self._ensure(f, np.array([p]))
        return float(self._at(f, p))

    def region(self, name: str) -> Region:
        try:
            return self.regions[name]
        except KeyError:
            raise SpacevalError(
                f"unknown region '{name}' (defined: {', '.join(self.regions) or 'none'})"
            ) from None

    # --- times
    def point(self, offset: float) -> float:
        """The evaluation time ``offset`` (s after the first sample) as used: a sample within a few ulp
        becomes that sample; elsewhere in the span it is kept (interpolated signals) or refused (sampled)."""
        tau = self.signal.tau
        if not np.isfinite(offset):
            raise SpacevalError(f"evaluation time {offset} is not finite")
        g = 4.0 * float(np.spacing(abs(float(tau[-1])) + abs(offset)))
        j = int(np.clip(np.searchsorted(tau, offset), 0, tau.size - 1))
        for jj in (j - 1, j):
            if 0 <= jj < tau.size and abs(tau[jj] - offset) <= g:
                return float(tau[jj])
        span = f"[{self.signal.clock(0.0):.15g}, {self.signal.clock(float(tau[-1])):.15g}] s"
        if offset < 0 or offset > tau[-1]:
            raise SpacevalError(f"evaluation time t = {self.signal.clock(offset):.15g} s is outside the signal "
                                f"{span}")
        if not self.signal.interpolate:
            lo, hi = self.signal.clock(float(tau[max(j - 1, 0)])), self.signal.clock(float(tau[j]))
            raise SpacevalError(f"no sample at t = {self.signal.clock(offset):.15g} s (nearest: {lo:.15g} and "
                                f"{hi:.15g} s): a sampled signal is evaluated at its samples only")
        return float(offset)

    def _at(self, f: Formula, p: float) -> float:
        grid, vals = self.cache[f]
        i = int(np.searchsorted(grid, p))
        if i >= grid.size or grid[i] != p:  # pragma: no cover - a bookkeeping error, not a user error
            raise AssertionError(f"no value of {to_text(f)} at {p!r}")
        return float(vals[i])

    def _take(self, f: Formula, points: np.ndarray) -> np.ndarray:
        grid, vals = self.cache[f]
        if grid is points:
            return vals
        return vals[np.searchsorted(grid, points)]

    # --- grids
    def _ends(self, grid: np.ndarray, iv: Interval) -> tuple[np.ndarray, np.ndarray]:
        """The window ends ``grid + a`` and ``grid + b`` (snapped to samples; NaN where past the end)."""
        tau = self.signal.tau
        ends = []
        for c in (iv.lo, iv.hi):
            e = _snap(tau, grid + c, iv)
            e[e > tau[-1]] = np.nan
            ends.append(e)
        return ends[0], ends[1]

    def _grids(self, root: Formula, extra: np.ndarray | None) -> dict[Formula, np.ndarray]:
        tau = self.signal.tau
        order = _nodes_top_down(root)
        if not self.signal.interpolate:
            return {f: tau for f in order}
        need: dict[Formula, list[np.ndarray]] = {root: [tau] if extra is None else [tau, extra]}
        for f in order:
            cached = self.cache.get(f)
            if cached is not None:
                need.setdefault(f, []).append(cached[0])
        grids: dict[Formula, np.ndarray] = {}
        limit = MAX_GRID_FACTOR * tau.size + 1000
        for f in order:
            parts = need.get(f, [tau])
            g = parts[0] if len(parts) == 1 else np.unique(np.concatenate(parts))
            if g.size == tau.size:
                g = tau
            if g.size > limit:
                raise SpacevalError(
                    f"interpolated evaluation of {to_text(f)[:60]} needs {g.size} time points for {tau.size} "
                    f"samples (nested windows multiply the window ends): nest fewer temporal operators")
            grids[f] = g
            if isinstance(f, _TEMPORAL):
                ea, eb = self._ends(g, f.interval)
                add = [tau, ea[~np.isnan(ea)], eb[~np.isnan(eb)]]
                if isinstance(f, Until):
                    add.append(g)
                for c in f.children():
                    need.setdefault(c, []).extend(add)
            else:
                for c in f.children():
                    need.setdefault(c, []).append(g)
        return grids

    def _ensure(self, root: Formula, extra: np.ndarray | None) -> None:
        cached = self.cache.get(root)
        if cached is not None:
            if extra is None or np.all(np.isin(extra, cached[0])):
                return
        grids = self._grids(root, extra)
        for f in reversed(list(grids)):  # children before parents
            g = grids[f]
            c = self.cache.get(f)
            if c is not None and c[0].size == g.size:
                continue
            self.cache[f] = (g, self._node(f, g))

    # --- operators
    def _node(self, f: Formula, g: np.ndarray) -> np.ndarray:
        if isinstance(f, Not):
            return -self._take(f.arg, g)
        if isinstance(f, And):
            return np.minimum.reduce([self._take(a, g) for a in f.args])
        if isinstance(f, Or):
            return np.maximum.reduce([self._take(a, g) for a in f.args])
        if isinstance(f, Implies):
            return np.maximum(-self._take(f.lhs, g), self._take(f.rhs, g))
        if isinstance(f, (Eventually, Always)):
            return self._f_or_g(f, g)
        if isinstance(f, Until):
            return self._until(f, g)
        if g is self.signal.tau:
            return self._eval(f)
        dims: tuple[str, ...] | None = None
        circle: frozenset[str] = frozenset()  # the angles this predicate compares on the circle
        if isinstance(f, Linear):
            dims = tuple(k for k, _ in f.coefs)  # raw values, angles included (wrap_angles: false)
        elif isinstance(f, InRegion):
            reg = self.region(f.region)
            dims = region_view_dims(reg)
            circle = frozenset(d for d, w in zip(reg.dims, reg.wrap, strict=True) if w)
        return Evaluator(self._view(g, dims, circle), self.regions)._eval(f)

    def _view(self, g: np.ndarray, dims: tuple[str, ...] | None = None,
              circle: frozenset[str] = frozenset()) -> Signal:
        """The interpolated signal at the times ``g`` (relative to the first sample; all columns, or ``dims``):
        the angles in ``circle`` (those the predicate compares on the circle) linearly the short way (a step taken
        in (−π, π]), every other column — raw angles included — linearly, the attitude ``qw..qz`` by slerp
        (:func:`~spaceval.conventions.quat_interp`: the geodesic between the two samples, whatever their signs).
        A raw angle is thus piecewise linear like a position (a step 3.0 → −3.0 passes through 0), so the
        exactness of F and G over linear predicates holds for it too; a recording whose angles come from a
        quaternion is made continuous in time before (the judge's executed signal, ``spec robustness`` on
        ``qw..qz``), so a turn through π is seen as yaw > π there."""
        s = self.signal
        tau = s.tau
        j = np.clip(np.searchsorted(tau, g, side="right") - 1, 0, max(tau.size - 2, 0))
        wanted = tuple(s.values) if dims is None else dims
        cols = {}
        if all(d in s.values for d in QUAT_DIMS) and any(d in QUAT_DIMS for d in wanted):
            q = quat_interp(tau, np.column_stack([s[d] for d in QUAT_DIMS]), g)
            cols.update({d: q[:, i] for i, d in enumerate(QUAT_DIMS) if d in wanted})
        for d in wanted:
            if d in cols:
                continue
            v = s[d]
            if tau.size == 1:
                cols[d] = np.full(g.size, v[0])
                continue
            step = np.diff(v)
            if d in circle:
                step = wrap_angle(step)
            frac = (g - tau[j]) / (tau[j + 1] - tau[j])
            val = v[j] + frac * step[j]
            exact = g == tau[np.minimum(j + 1, tau.size - 1)]
            val[exact] = v[np.minimum(j + 1, tau.size - 1)][exact]
            val[g == tau[j]] = v[j][g == tau[j]]
            cols[d] = val
        return Signal(g, cols)

    def _f_or_g(self, f: Eventually | Always, g: np.ndarray) -> np.ndarray:
        tau = self.signal.tau
        op, ident = (np.maximum, -INF) if isinstance(f, Eventually) else (np.minimum, INF)
        x = self._take(f.arg, tau)
        lo, hi = _sample_window(tau, g, f.interval)
        out = _SparseTable(x, op, ident).query(lo, hi)
        if self.signal.interpolate:
            for e in self._ends(g, f.interval):
                ok = ~np.isnan(e)
                out[ok] = op(out[ok], self._take(f.arg, e[ok]))
        return out

    def _until(self, f: Until, g: np.ndarray) -> np.ndarray:
        tau = self.signal.tau
        n = tau.size
        r1s, r2s = self._take(f.lhs, tau), self._take(f.rhs, tau)
        lo, hi = _sample_window(tau, g, f.interval)
        start = _sample_window(tau, g, Interval(0.0, 0.0))[0]  # first sample at or after t
        # min of ρ1 over [t, t+a): samples start .. lo-1, and t itself
        pre = _SparseTable(r1s, np.minimum, INF).query(start, np.minimum(lo, n) - 1)
        A, B = _clamp_compose(r1s, r2s, lo, hi)
        if not self.signal.interpolate:
            V = np.where(lo <= hi, np.minimum(A, B), -INF)
            return np.minimum(pre, V)
        pre = np.minimum(pre, self._take(f.lhs, g))
        ea, eb = self._ends(g, f.interval)
        V = np.full(g.size, -INF)
        okb = ~np.isnan(eb)
        V[okb] = np.minimum(self._take(f.lhs, eb[okb]), self._take(f.rhs, eb[okb]))  # c_{t+b}(−∞)
        V = np.minimum(A, np.maximum(B, V))  # the samples' clamp
        oka = ~np.isnan(ea)
        V[oka] = np.minimum(self._take(f.lhs, ea[oka]), np.maximum(self._take(f.rhs, ea[oka]), V[oka]))
        V[~oka] = -INF
        return np.minimum(pre, V)

    def _eval(self, f: Formula) -> np.ndarray:
        """A predicate's robustness at every sample of ``self.signal``."""
        t = self.signal.t
        if isinstance(f, TrueF):
            return np.full(t.size, INF)
        if isinstance(f, FalseF):
            return np.full(t.size, -INF)
        if isinstance(f, Linear):
            acc = np.full(t.size, -f.bound)
            for name, c in f.coefs:
                acc = acc + c * self.signal[name]
            if not np.all(np.isfinite(acc)):
                raise SpacevalError(f"the comparison {to_text(f)} overflows (not finite) on this signal")
            return acc
        if isinstance(f, InRegion):
            return region_margins(self.region(f.region), self.signal).min(axis=0)
        if isinstance(f, ATTITUDE_NODES):
            return attitude_rho(f, self.signal)
        raise TypeError(f"not a formula node: {f!r}")


def robustness(
    phi: Formula, signal: Signal, regions: Mapping[str, Region] | None = None
) -> np.ndarray:
    """The robustness time series ρ_φ(t_k, s) for every sample k (array of the signal's length)."""
    return Evaluator(signal, regions or {}).rho(phi)


# --- three-valued satisfaction ----------------------------------------------------------------------------

SATISFIED, VIOLATED, BOUNDARY = "satisfied", "violated", "boundary"


def satisfaction(rho: float) -> str:
    """``'satisfied'`` iff ρ > 0, ``'violated'`` iff ρ < 0, ``'boundary'`` at ρ = 0 (undecided).

    ρ > 0 implies satisfaction and ρ < 0 violation (paper, §II); at ρ = 0 the signal is on the boundary of
    the predicate and neither φ nor ¬φ is claimed (ρ_¬φ = −ρ_φ = 0 too).
    """
    r = float(rho)
    if np.isnan(r):
        raise SpacevalError("robustness is NaN")
    return SATISFIED if r > 0 else VIOLATED if r < 0 else BOUNDARY


def satisfied(phi: Formula, signal: Signal, regions: Mapping[str, Region] | None = None, k: int = 0) -> bool:
    """True iff φ is satisfied at sample ``k`` with ρ > 0 (:func:`satisfaction`; false at the boundary)."""
    return satisfaction(robustness(phi, signal, regions)[k]) == SATISFIED


# --- the deciding sub-formula -----------------------------------------------------------------------------


@dataclass
class Critical:
    """Where the value of ρ comes from: the predicate (leaf), the time and, for regions, the face.

    ``value`` is the leaf's own robustness at ``time``; ρ_φ = −value when ``negated`` (an odd number of
    negations, implication premises included, on the path), else ρ_φ = value.
    """

    formula: str
    time: float
    value: float
    face: str | None
    path: list[str]
    negated: bool = False
    offset: float = 0.0  # seconds after the first sample

    def as_dict(self) -> dict:
        return {"formula": self.formula, "time": self.time, "value": self.value, "face": self.face,
                "path": self.path, "negated": self.negated, "offset": self.offset}

    def describe(self) -> str:
        face = f", face {self.face}" if self.face else ""
        neg = ", under negation" if self.negated else ""
        return f"{self.formula} at t = {self.time:.15g} s (value {self.value:.6g}{face}{neg})"


def critical(phi: Formula, ev: Evaluator, k: int = 0, offset: float | None = None) -> Critical:
    """Follow the min/max choices from ``phi`` at sample ``k`` (or at ``offset`` s after the first sample)
    down to the sub-formula whose value is ρ: a predicate, or a temporal operator with an empty window.

    The returned leaf attains ρ exactly (``±value``, ±∞ included), ties going to the first candidate.
    """
    sig = ev.signal
    tau = sig.tau
    if offset is None:
        p = float(tau[k])
        ev.rho(phi)
    else:
        p = ev.point(offset)
        ev._ensure(phi, np.array([p]))
    path: list[str] = []
    neg = False
    f = phi

    def done(f: Formula, face: str | None = None) -> Critical:
        return Critical(to_text(f), sig.clock(p), ev._at(f, p), face, path, neg, p)

    while True:
        path.append(to_text(f))
        if isinstance(f, Not):
            f, neg = f.arg, not neg
            continue
        if isinstance(f, (And, Or)):
            vals = np.array([ev._at(a, p) for a in f.args])
            f = f.args[int(np.argmin(vals) if isinstance(f, And) else np.argmax(vals))]
            continue
        if isinstance(f, Implies):
            if -ev._at(f.lhs, p) >= ev._at(f.rhs, p):
                f, neg = f.lhs, not neg
            else:
                f = f.rhs
            continue
        if isinstance(f, _TEMPORAL):
            iv = f.interval
            lo, hi = (int(v[0]) for v in _sample_window(tau, np.array([p]), iv))
            pts = [float(x) for x in tau[lo : hi + 1]]
            if sig.interpolate:
                ea, eb = (float(e[0]) for e in ev._ends(np.array([p]), iv))
                pts = ([] if np.isnan(ea) else [ea]) + pts + ([] if np.isnan(eb) else [eb])
            if not pts:
                return Critical(to_text(f), sig.clock(p), ev._at(f, p), "empty time window", path, neg, p)
            if isinstance(f, (Eventually, Always)):
                w = np.array([ev._at(f.arg, q) for q in pts])
                p = pts[int(np.argmax(w) if isinstance(f, Eventually) else np.argmin(w))]
                f = f.arg
                continue
            # Until: the points of [t, t+b] in order, the candidates τ those of the window
            start = int(_sample_window(tau, np.array([p]), Interval(0.0, 0.0))[0][0])
            before = [float(x) for x in tau[start:lo]]
            if sig.interpolate:
                before = [p, *before]
            seq = before + pts
            r1 = np.array([ev._at(f.lhs, q) for q in seq])
            r2 = np.array([ev._at(f.rhs, q) for q in pts])
            pref = np.minimum.accumulate(r1)[len(before):]
            v = np.minimum(r2, pref)
            i = int(np.argmax(v))
            if r2[i] <= pref[i]:
                f, p = f.rhs, pts[i]
            else:
                f, p = f.lhs, seq[int(np.argmin(r1[: len(before) + i + 1]))]
            continue
        face = None
        if isinstance(f, InRegion):
            region = ev.region(f.region)
            margins = region_margins(region, ev._view(np.array([p]), region_view_dims(region)))[:, 0]
            i = int(np.argmin(margins))
            if i >= 2 * len(region.dims):
                face = to_text(region.attitude[i - 2 * len(region.dims)])
            else:
                d = region.dims[i // 2]
                face = (f"{d} <= {region.upper[i // 2]:.6g}" if i % 2 == 0
                        else f"{d} >= {region.lower[i // 2]:.6g}")
        return done(f, face)


@dataclass
class Assessment:
    """ρ of a formula at one time of a signal, its three-valued satisfaction and the deciding sub-formula."""

    rho: float
    satisfaction: str  # 'satisfied' | 'violated' | 'boundary' (:func:`satisfaction`)
    critical: Critical
    offset: float  # evaluation time, seconds after the first sample
    time: float  # evaluation time on the signal's clock
    semantics: str  # 'interpolated' | 'samples'

    @property
    def satisfied(self) -> bool:
        return self.satisfaction == SATISFIED

    def as_dict(self) -> dict:
        return {"rho": self.rho, "satisfaction": self.satisfaction, "satisfied": self.satisfied,
                "at": self.time, "at_offset": self.offset, "semantics": self.semantics,
                "critical": self.critical.as_dict()}


def assess(phi: Formula, signal: Signal, regions: Mapping[str, Region] | None = None,
           offset: float | None = None) -> Assessment:
    """ρ_φ at ``offset`` seconds after the first sample (default: the first sample), with
    :func:`satisfaction` and :func:`critical`; the one call the validation verdict and ``spec robustness`` use."""
    ev = Evaluator(signal, regions or {})
    p = 0.0 if offset is None else ev.point(offset)
    crit = critical(phi, ev, 0, p)
    rho = ev.value(phi, p)
    return Assessment(rho=rho, satisfaction=satisfaction(rho), critical=crit, offset=p, time=signal.clock(p),
                      semantics="interpolated" if signal.interpolate else "samples")
