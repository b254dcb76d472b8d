"""The STL formula tree.

Nodes are frozen dataclasses, so two formulas compare equal exactly when their trees are equal, and a
formula can be hashed and used as a dictionary key. Time bounds are in seconds and intervals are
closed: ``F[a,b]`` looks at every sample time in ``[t + a, t + b]``.

Dimension names (docs/stl.md): pose ``x y z roll pitch yaw`` and velocities
``vx vy vz wx wy wz``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

POSE_DIMS: tuple[str, ...] = ("x", "y", "z", "roll", "pitch", "yaw")
VELOCITY_DIMS: tuple[str, ...] = ("vx", "vy", "vz", "wx", "wy", "wz")
STATE_DIMS: tuple[str, ...] = POSE_DIMS + VELOCITY_DIMS
ANGLE_DIMS: frozenset[str] = frozenset({"roll", "pitch", "yaw"})


@dataclass(frozen=True)
class Interval:
    """Closed time interval ``[lo, hi]`` in seconds, ``0 <= lo <= hi``."""

    lo: float
    hi: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.lo) and math.isfinite(self.hi)):
            raise ValueError("interval bounds must be finite")
        if self.lo < 0:
            raise ValueError(f"interval lower bound {self.lo:g} is negative")
        if self.lo > self.hi:
            raise ValueError(f"interval [{self.lo:g},{self.hi:g}] has lower bound > upper bound")

    def scaled(self, s: float) -> Interval:
        return Interval(self.lo * s, self.hi * s)


class Formula:
    """Base class of every node."""

    __slots__ = ()

    def children(self) -> tuple[Formula, ...]:
        return ()

    def __str__(self) -> str:
        from spaceval.spec.printer import to_text

        return to_text(self)


@dataclass(frozen=True, eq=True)
class TrueF(Formula):
    pass


@dataclass(frozen=True, eq=True)
class FalseF(Formula):
    pass


@dataclass(frozen=True, eq=True)
class InRegion(Formula):
    """``in(name)``: the signal is inside the named region (robustness: min face margin)."""

    region: str


@dataclass(frozen=True, eq=True)
class Linear(Formula):
    """``sum_i coef_i * dim_i >= bound``; robustness ``a·s - b``. Coefficients kept in a sorted tuple."""

    coefs: tuple[tuple[str, float], ...]
    bound: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.bound) and all(math.isfinite(c) for _, c in self.coefs)):
            raise ValueError("comparison coefficients and bound must be finite")

    @staticmethod
    def make(coefs: dict[str, float], bound: float) -> Linear:
        items = tuple(sorted((k, float(v)) for k, v in coefs.items() if v != 0.0))
        return Linear(items, float(bound))


@dataclass(frozen=True, eq=True)
class Not(Formula):
    arg: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.arg,)


@dataclass(frozen=True, eq=True)
class And(Formula):
    """n-ary conjunction (the parser makes ``a & b & c`` one node with three args)."""

    args: tuple[Formula, ...]

    def children(self) -> tuple[Formula, ...]:
        return self.args


@dataclass(frozen=True, eq=True)
class Or(Formula):
    args: tuple[Formula, ...]

    def children(self) -> tuple[Formula, ...]:
        return self.args


@dataclass(frozen=True, eq=True)
class Implies(Formula):
    """``lhs -> rhs``, robustness ``max(-ρ_lhs, ρ_rhs)``."""

    lhs: Formula
    rhs: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.lhs, self.rhs)


@dataclass(frozen=True, eq=True)
class Eventually(Formula):
    interval: Interval
    arg: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.arg,)


@dataclass(frozen=True, eq=True)
class Always(Formula):
    interval: Interval
    arg: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.arg,)


@dataclass(frozen=True, eq=True)
class Until(Formula):
    """``lhs U[a,b] rhs`` with the paper's eq. (2): ``lhs`` must hold on the closed ``[t, τ]``."""

    lhs: Formula
    interval: Interval
    rhs: Formula

    def children(self) -> tuple[Formula, ...]:
        return (self.lhs, self.rhs)


TEMPORAL = (Eventually, Always, Until)


def horizon(phi: Formula) -> float:
    """Length of signal (seconds after t) that ``phi`` needs at time t: hrz(F[a,b]φ) = b + hrz(φ)."""
    if isinstance(phi, (Eventually, Always)):
        return phi.interval.hi + horizon(phi.arg)
    if isinstance(phi, Until):
        return phi.interval.hi + max(horizon(phi.lhs), horizon(phi.rhs))
    return max((horizon(c) for c in phi.children()), default=0.0)


def scale_intervals(phi: Formula, s: float) -> Formula:
    """Every time interval multiplied by ``s > 0`` (the underwater formula φ_uw = scale(φ_sp, Δt*/Δt))."""
    if not s > 0:
        raise ValueError(f"time scale must be positive, got {s}")
    if isinstance(phi, Eventually):
        return Eventually(phi.interval.scaled(s), scale_intervals(phi.arg, s))
    if isinstance(phi, Always):
        return Always(phi.interval.scaled(s), scale_intervals(phi.arg, s))
    if isinstance(phi, Until):
        return Until(scale_intervals(phi.lhs, s), phi.interval.scaled(s), scale_intervals(phi.rhs, s))
    if isinstance(phi, Not):
        return Not(scale_intervals(phi.arg, s))
    if isinstance(phi, And):
        return And(tuple(scale_intervals(a, s) for a in phi.args))
    if isinstance(phi, Or):
        return Or(tuple(scale_intervals(a, s) for a in phi.args))
    if isinstance(phi, Implies):
        return Implies(scale_intervals(phi.lhs, s), scale_intervals(phi.rhs, s))
    return phi


def widen_for_knots(phi: Formula, dt: float) -> Formula:
    """The formula a knot planner should satisfy so that the straight-line plan *between* knots satisfies
    ``phi`` too (for convex predicates).

    A planner only sees the knots ``t_k = k·dt``. ``G[a,b]`` at a knot covers the knots inside ``[t+a, t+b]``,
    but the straight segment from the last knot before ``t+a`` to the first knot inside is not covered, and
    a dense evaluation of the plan sees it. Widening every ``G`` interval outward to whole knot steps
    (``a ↓ dt``, ``b ↑ dt``) makes the predicate hold at both ends of every segment that meets the window; a
    box region or a half-space is convex, and its margin ``min_i (b_i − H_i s)`` is concave, so on the
    segment the margin is at least the smaller end value. The same holds for ``F`` under negation (it is a
    ``G`` of the negated argument). ``F`` needs no change (a knot inside the window is a sample), nor do
    points already on the grid. ``U`` is left as it is. Non-convex predicates (``¬in(R)``, obstacle
    avoidance) can still be cut between knots: the planner's certification reports the dense robustness.
    """
    if not dt > 0:
        raise ValueError("dt must be positive")

    def out(iv: Interval) -> Interval:
        lo = math.floor(iv.lo / dt + 1e-9) * dt
        hi = math.ceil(iv.hi / dt - 1e-9) * dt
        return Interval(max(0.0, lo), max(hi, max(0.0, lo)))

    def walk(f: Formula, neg: bool) -> Formula:
        if isinstance(f, Always):
            return Always(f.interval if neg else out(f.interval), walk(f.arg, neg))
        if isinstance(f, Eventually):
            return Eventually(out(f.interval) if neg else f.interval, walk(f.arg, neg))
        if isinstance(f, Until):
            return Until(walk(f.lhs, neg), f.interval, walk(f.rhs, neg))
        if isinstance(f, Not):
            return Not(walk(f.arg, not neg))
        if isinstance(f, And):
            return And(tuple(walk(a, neg) for a in f.args))
        if isinstance(f, Or):
            return Or(tuple(walk(a, neg) for a in f.args))
        if isinstance(f, Implies):
            return Implies(walk(f.lhs, not neg), walk(f.rhs, neg))
        return f

    return walk(phi, False)


def regions_used(phi: Formula) -> list[str]:
    """Region names in order of first appearance."""
    out: list[str] = []

    def walk(f: Formula) -> None:
        if isinstance(f, InRegion) and f.region not in out:
            out.append(f.region)
        for c in f.children():
            walk(c)

    walk(phi)
    return out


def dims_used(phi: Formula) -> list[str]:
    """Dimension names used by linear predicates (regions name their own dimensions)."""
    out: list[str] = []

    def walk(f: Formula) -> None:
        if isinstance(f, Linear):
            for k, _ in f.coefs:
                if k not in out:
                    out.append(k)
        for c in f.children():
            walk(c)

    walk(phi)
    return out


def intervals(phi: Formula) -> list[Interval]:
    out: list[Interval] = []

    def walk(f: Formula) -> None:
        if isinstance(f, TEMPORAL):
            out.append(f.interval)
        for c in f.children():
            walk(c)

    walk(phi)
    return out


@dataclass(frozen=True)
class Region:
    """An axis-aligned box over named dimensions: centre and **full** widths (docs/conventions.md).

    As an H-polytope ``H s <= b`` it has two faces per dimension; the robustness of ``in(region)`` is
    ``min_i (b_i - H_i s)`` = ``min_d (w_d/2 - |s_d - c_d|)``. On angle dimensions with ``wrap`` the
    difference ``s_d - c_d`` is taken on the circle, in (-π, π] (the face margin of the representative
    of ``s_d`` nearest the centre; equivalently the best of the copies of the region shifted by 2πk).
    """

    name: str
    dims: tuple[str, ...]
    center: tuple[float, ...]
    widths: tuple[float, ...]
    label: str = ""
    color: str = ""
    wrap: tuple[bool, ...] = field(default=())
    # attitude conditions on SO(3) (spec.attitude: Pointing, AttitudeNear) that hold together with the box:
    # in(region) is the min of the box's face margins and these predicates' robustness
    attitude: tuple[Formula, ...] = field(default=())

    def __post_init__(self) -> None:
        if not (len(self.dims) == len(self.center) == len(self.widths)):
            raise ValueError("region dims, center and widths must have the same length")
        if not self.wrap:
            object.__setattr__(self, "wrap", tuple(d in ANGLE_DIMS for d in self.dims))

    @property
    def lower(self) -> tuple[float, ...]:
        return tuple(c - w / 2 for c, w in zip(self.center, self.widths, strict=True))

    @property
    def upper(self) -> tuple[float, ...]:
        return tuple(c + w / 2 for c, w in zip(self.center, self.widths, strict=True))

    def halfspaces(self) -> tuple[list[list[float]], list[float], list[str]]:
        """``(H, b, face_names)`` over ``self.dims``: faces ``d <= upper`` and ``-d <= -lower`` per dim."""
        H: list[list[float]] = []
        b: list[float] = []
        names: list[str] = []
        n = len(self.dims)
        for i, d in enumerate(self.dims):
            row = [0.0] * n
            row[i] = 1.0
            H.append(row)
            b.append(self.upper[i])
            names.append(f"{d} <= {self.upper[i]:g}")
            row = [0.0] * n
            row[i] = -1.0
            H.append(row)
            b.append(-self.lower[i])
            names.append(f"{d} >= {self.lower[i]:g}")
        return H, b, names
