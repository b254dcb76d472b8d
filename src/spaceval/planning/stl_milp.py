"""STL robustness as mixed-integer linear constraints over the knots ``t_k = k·Δt`` (lower-bound encoding).

For every (sub-formula, knot) the encoder returns a *term*: a constant (``±inf`` allowed) or an affine
expression :class:`Aff` in the model's columns together with bounds ``[lo, hi]`` that hold for every point
of the model (derived by interval arithmetic from the column bounds). Negations are pushed to the
predicates on the fly (negation normal form): the encoder is called with a polarity flag, and

* ``¬(a ∧ b) = ¬a ∨ ¬b``, ``¬F_I φ = G_I ¬φ``, ``¬(φ₁ U_I φ₂)`` = ``min_τ max(−ρ₂(τ), max_{s∈[t,τ]} −ρ₁(s))``,
  ``a → b = ¬a ∨ b``; ``¬in(R)`` is the disjunction over faces of the negated face margins.

After NNF only ``min`` (∧, G, a region's faces) and ``max`` (∨, F, Until's choice of τ) remain, with
affine leaves. The encoding introduces a variable ``r`` per non-trivial node:

* ``r = min(e_1..e_n)``:  ``r ≤ e_i`` for all i — no binaries;
* ``r = max(e_1..e_n)``:  ``r ≤ e_i + M_i (1 − b_i)``, ``Σ b_i = 1``, ``b_i ∈ {0, 1}``, with the tight
  ``M_i = max_j hi(e_j) − lo(e_i)`` (the largest amount by which ``r`` may exceed ``e_i``).

Every node's ``r`` is then a *lower bound* of the node's exact robustness, for every assignment, and the
exact value is attainable (pick ``r`` = exact, ``b`` = the argmax). Since every node is monotone
non-decreasing in its children, ``max r_top`` over (x, r, b) equals ``max_x ρ(x)``: the encoding neither
cuts off a trajectory (it adds no constraint on x) nor overstates ρ. At an optimum where ρ is maximised
first (lexicographic stage 1, or weighted with c1 ≫ the other terms), ``r_top = ρ(x*)`` exactly; the
planner checks this against :func:`spaceval.spec.robustness.robustness` on the returned trajectory.

Wrapping angle dimensions: the exact semantics use ``δ = wrap(s − c) ∈ (−π, π]`` (the representative
nearest the region centre). The encoder introduces one integer ``n`` per (dimension, centre, knot) that is
actually evaluated, with ``−π ≤ s − c − 2π n ≤ π``, and uses the affine ``δ = s − c − 2π n``; ``n`` is fixed
(no integer) when the angle's bounds already keep ``|s − c| ≤ π``. This is exact for any planned angle range.
Windows are those of :func:`spaceval.spec.robustness.window_bounds` (truncated at the last knot; an empty
window is ``−inf`` for F/U and ``+inf`` for G), so the MILP and the recursive semantics agree sample by sample.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.planning.solvers import MilpModel
from spaceval.spec.attitude import ATTITUDE_NODES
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
from spaceval.spec.robustness import window_bounds

INF = math.inf
TWO_PI = 2.0 * math.pi


@dataclass
class Aff:
    """``Σ coefs[j]·x_j + const`` with bounds ``lo ≤ value ≤ hi`` valid on the whole model."""

    coefs: dict[int, float]
    const: float
    lo: float
    hi: float

    def neg(self) -> Aff:
        return Aff({j: -v for j, v in self.coefs.items()}, -self.const, -self.hi, -self.lo)

    def shift(self, c: float) -> Aff:
        return Aff(dict(self.coefs), self.const + c, self.lo + c, self.hi + c)

    def value(self, x: np.ndarray) -> float:
        return float(self.const + sum(v * x[j] for j, v in self.coefs.items()))


Term = Aff | float


def lo_of(t: Term) -> float:
    return t.lo if isinstance(t, Aff) else float(t)


def hi_of(t: Term) -> float:
    return t.hi if isinstance(t, Aff) else float(t)


@dataclass
class EncodingStats:
    """Sizes of the STL part of the MILP."""

    nodes: int = 0  # continuous node variables r
    binaries: int = 0
    wrap_integers: int = 0
    rows: int = 0
    max_big_m: float = 0.0
    pruned: int = 0  # children dropped by bound dominance

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class StlEncoder:
    """Encodes formulas into ``model`` (see module docstring).

    ``dim_term(name, k)`` gives the affine term of signal dimension ``name`` at knot ``k`` (a state column
    or a constant for dimensions the model does not carry); ``t`` are the knot times [s].
    """

    model: MilpModel
    t: np.ndarray
    regions: Mapping[str, Region]
    dim_term: Callable[[str, int], Aff]
    stats: EncodingStats = field(default_factory=EncodingStats)
    cache: dict[tuple[Formula, int, bool], Term] = field(default_factory=dict)
    _windows: dict[Interval, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    _deltas: dict[tuple[str, float, int], Aff] = field(default_factory=dict)

    # --- public -----------------------------------------------------------------------------------------

    def encode(self, phi: Formula, k: int = 0, neg: bool = False) -> Term:
        """Term whose value is a lower bound of ``ρ_φ(t_k)`` (``−ρ_φ`` if ``neg``), tight at the optimum."""
        key = (phi, k, neg)
        got = self.cache.get(key)
        if got is None:
            got = self._enc(phi, k, neg)
            self.cache[key] = got
        return got

    def aff_bounds(self, coefs: dict[int, float], const: float) -> tuple[float, float]:
        lo = hi = const
        for j, v in coefs.items():
            a, b = self.model.lb[j], self.model.ub[j]
            if v > 0:
                lo += v * a
                hi += v * b
            else:
                lo += v * b
                hi += v * a
        return lo, hi

    # --- node constructors ------------------------------------------------------------------------------

    def _min(self, items: list[Term]) -> Term:
        terms: list[Aff] = []
        cmin = INF
        for it in items:
            if isinstance(it, Aff):
                terms.append(it)
            else:
                cmin = min(cmin, float(it))
        if cmin == -INF:
            return -INF
        if cmin < INF:
            terms.append(Aff({}, cmin, cmin, cmin))
        if not terms:
            return INF
        # drop children that can never be the minimum
        best_hi = min(t.hi for t in terms)
        keep = [t for t in terms if t.lo < best_hi or t.hi == best_hi]
        self.stats.pruned += len(terms) - len(keep)
        keep = _dedupe(keep)
        if len(keep) == 1:
            return keep[0] if keep[0].coefs else keep[0].const
        lo, hi = min(t.lo for t in keep), min(t.hi for t in keep)
        r = self.model.add_var(lo, hi, name=f"rmin{self.stats.nodes}")
        self.stats.nodes += 1
        for t in keep:
            # r − e ≤ const(e)
            row = {r: 1.0}
            for j, v in t.coefs.items():
                row[j] = row.get(j, 0.0) - v
            self.model.add_row(row, hi=t.const)
            self.stats.rows += 1
        return Aff({r: 1.0}, 0.0, lo, hi)

    def _max(self, items: list[Term]) -> Term:
        terms: list[Aff] = []
        cmax = -INF
        for it in items:
            if isinstance(it, Aff):
                terms.append(it)
            else:
                cmax = max(cmax, float(it))
        if cmax == INF:
            return INF
        if cmax > -INF:
            terms.append(Aff({}, cmax, cmax, cmax))
        if not terms:
            return -INF
        best_lo = max(t.lo for t in terms)
        keep = [t for t in terms if t.hi > best_lo or t.lo == best_lo]
        self.stats.pruned += len(terms) - len(keep)
        keep = _dedupe(keep)
        if len(keep) == 1:
            return keep[0] if keep[0].coefs else keep[0].const
        lo, hi = max(t.lo for t in keep), max(t.hi for t in keep)
        if not (math.isfinite(hi) and all(math.isfinite(t.lo) for t in keep)):
            raise SpacevalError("a disjunction has an unbounded child: every state dimension used in a "
                                "disjunction needs finite bounds (workspace, rate limits)")
        r = self.model.add_var(lo, hi, name=f"rmax{self.stats.nodes}")
        self.stats.nodes += 1
        bins = []
        for t in keep:
            b = self.model.add_var(0.0, 1.0, integer=True, name=f"b{self.stats.binaries}")
            self.stats.binaries += 1
            bins.append(b)
            M = hi - t.lo
            self.stats.max_big_m = max(self.stats.max_big_m, M)
            # r − e + M b ≤ const(e) + M
            row = {r: 1.0, b: M}
            for j, v in t.coefs.items():
                row[j] = row.get(j, 0.0) - v
            self.model.add_row(row, hi=t.const + M)
            self.stats.rows += 1
        self.model.add_row({b: 1.0 for b in bins}, lo=1.0, hi=1.0)
        self.stats.rows += 1
        return Aff({r: 1.0}, 0.0, lo, hi)

    # --- predicates -----------------------------------------------------------------------------------

    def _delta(self, dim: str, c: float, k: int) -> Aff:
        """``δ = s − c − 2πn ∈ [−π, π]``: the wrapped difference of angle ``dim`` at knot k to centre ``c``."""
        key = (dim, float(c), k)
        got = self._deltas.get(key)
        if got is not None:
            return got
        s = self.dim_term(dim, k)
        n_lo = math.ceil((s.lo - c - math.pi) / TWO_PI - 1e-12)
        n_hi = math.floor((s.hi - c + math.pi) / TWO_PI + 1e-12)
        if not (math.isfinite(n_lo) and math.isfinite(n_hi)):
            raise SpacevalError(f"angle '{dim}' has no finite bounds at knot {k}")
        if n_lo >= n_hi:  # one representative serves the whole range: every s has a valid n, so it is n_lo
            d = s.shift(-c - TWO_PI * n_lo)
            got = Aff(d.coefs, d.const, max(d.lo, -math.pi), min(d.hi, math.pi))
        else:
            nv = self.model.add_var(n_lo, n_hi, integer=True, name=f"n_{dim}{k}")
            self.stats.wrap_integers += 1
            coefs = dict(s.coefs)
            coefs[nv] = coefs.get(nv, 0.0) - TWO_PI
            const = s.const - c
            self.model.add_row(coefs, lo=-math.pi - const, hi=math.pi - const)
            self.stats.rows += 1
            got = Aff(coefs, const, -math.pi, math.pi)
        self._deltas[key] = got
        return got

    def _faces(self, region: Region, k: int) -> list[Aff]:
        """Face margins ``b_i − H_i s`` of ``region`` at knot k (two per dimension)."""
        out = []
        for d, c, w, wrap in zip(region.dims, region.center, region.widths, region.wrap, strict=True):
            if wrap:
                delta = self._delta(d, c, k)
                out.append(delta.neg().shift(w / 2))  # w/2 − δ
                out.append(delta.shift(w / 2))  # w/2 + δ
            else:
                s = self.dim_term(d, k)
                out.append(s.neg().shift(c + w / 2))  # upper − s
                out.append(s.shift(-(c - w / 2)))  # s − lower
        for a in region.attitude:
            out.extend(self._attitude_terms(a, k))
        return out

    def _attitude_terms(self, f: Formula, k: int) -> list[Aff]:
        """Affine lower bounds of an attitude predicate (their min; :mod:`spaceval.planning.attitude`)."""
        from spaceval.planning.attitude import lower_bound_terms

        return lower_bound_terms(f, k, self.dim_term, self._delta, lambda c: Aff({}, c, c, c))

    def _linear(self, f: Linear, k: int) -> Aff:
        coefs: dict[int, float] = {}
        const = -f.bound
        for name, a in f.coefs:
            s = self.dim_term(name, k)
            const += a * s.const
            for j, v in s.coefs.items():
                coefs[j] = coefs.get(j, 0.0) + a * v
        lo, hi = self.aff_bounds(coefs, const)
        return Aff(coefs, const, lo, hi)

    # --- recursion --------------------------------------------------------------------------------------

    def _window(self, iv: Interval, k: int) -> range:
        w = self._windows.get(iv)
        if w is None:
            w = window_bounds(self.t, iv)
            self._windows[iv] = w
        lo, hi = int(w[0][k]), int(w[1][k])
        return range(lo, hi + 1)

    def _enc(self, f: Formula, k: int, neg: bool) -> Term:
        if isinstance(f, TrueF):
            return -INF if neg else INF
        if isinstance(f, FalseF):
            return INF if neg else -INF
        if isinstance(f, Linear):
            a = self._linear(f, k)
            return a.neg() if neg else a
        if isinstance(f, InRegion):
            region = self.regions.get(f.region)
            if region is None:
                raise SpacevalError(f"unknown region '{f.region}' (defined: {', '.join(self.regions)})")
            if neg and region.attitude:
                raise SpacevalError(f"¬in({f.region}): the planner cannot encode an attitude condition under "
                                    "negation (its inner approximation is a lower bound only)")
            faces = self._faces(region, k)
            return self._max([e.neg() for e in faces]) if neg else self._min(faces)
        if isinstance(f, ATTITUDE_NODES):
            if neg:
                raise SpacevalError(f"¬{f}: the planner cannot encode an attitude predicate under negation "
                                    "(its inner approximation is a lower bound only)")
            return self._min(self._attitude_terms(f, k))
        if isinstance(f, Not):
            return self.encode(f.arg, k, not neg)
        if isinstance(f, And):
            kids = [self.encode(a, k, neg) for a in f.args]
            return self._max(kids) if neg else self._min(kids)
        if isinstance(f, Or):
            kids = [self.encode(a, k, neg) for a in f.args]
            return self._min(kids) if neg else self._max(kids)
        if isinstance(f, Implies):
            kids = [self.encode(f.lhs, k, not neg), self.encode(f.rhs, k, neg)]
            return self._min(kids) if neg else self._max(kids)
        if isinstance(f, Eventually):
            kids = [self.encode(f.arg, j, neg) for j in self._window(f.interval, k)]
            return self._min(kids) if neg else self._max(kids)
        if isinstance(f, Always):
            kids = [self.encode(f.arg, j, neg) for j in self._window(f.interval, k)]
            return self._max(kids) if neg else self._min(kids)
        if isinstance(f, Until):
            return self._until(f, k, neg)
        raise TypeError(f"not a formula node: {f!r}")

    def _until(self, f: Until, k: int, neg: bool) -> Term:
        """``max_{τ∈window} min(ρ₂(τ), min_{s∈[k,τ]} ρ₁(s))`` with a running prefix min over ρ₁ (negated: dual)."""
        window = self._window(f.interval, k)
        if len(window) == 0:
            return INF if neg else -INF
        inner, outer = (self._max, self._min) if neg else (self._min, self._max)
        prefix: Term = INF if not neg else -INF
        choices: list[Term] = []
        s = k
        for tau in window:
            while s <= tau:
                prefix = inner([prefix, self.encode(f.lhs, s, neg)])
                s += 1
            choices.append(inner([self.encode(f.rhs, tau, neg), prefix]))
        return outer(choices)


def _dedupe(terms: list[Aff]) -> list[Aff]:
    seen: set[tuple] = set()
    out = []
    for t in terms:
        key = (tuple(sorted(t.coefs.items())), t.const)
        if key not in seen:
            seen.add(key)
            out.append(t)
    return out
