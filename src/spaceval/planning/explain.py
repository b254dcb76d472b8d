"""Why a mission has no satisfying plan: relax one part of its specification at a time and re-solve.

When the planner proves max ρ ≤ 0, the critical sub-formula of the best plan found (what
:func:`spaceval.spec.robustness.critical` names) is often not the cause: a plan that cannot reach region B by
3 s may as well sacrifice ``in(X0)`` or a later region, and the critical part is whichever that plan gave up.
:func:`explain` asks a different question, one relaxation at a time, each a *feasibility MILP* (max ρ with
α = 0, the planner's own encoding, dynamics and limits, a modest time limit):

* every **time window** of a temporal operator in the full specification (``Mission.spec``), relaxed by
  polarity (under an odd number of negations ``F`` acts as ``G`` and vice versa):

  - ``F[a,b] φ`` (and ``φ1 U[a,b] φ2``) → ``F[0,t_f] φ``: the window widened to the whole horizon (at any time);
  - ``G[a,b] φ`` → ``F[0,t_f−d] G[0,d] φ`` with d = b − a: the same duration, starting at any time;
  - windows that are already the whole horizon (``G[0,t_f] ¬in(Obj)``) have nothing to relax and are skipped;

* every **top-level conjunct** (each conjunct of the task, the final region, each obstacle): dropped. The
  initial condition ``in(X0)`` is dropped only if nothing else alone suffices: where the robot starts is a
  given of the mission, and a free start would "explain" every window the robot cannot reach in time.

A relaxation *suffices* when its max ρ is > 0 (a plan found: that is a proof). For each of the first
:data:`MAX_HINTS` sufficient ``F`` windows a bisection on the knots finds the earliest deadline b' ≥ b for
which ``F[a,b']`` suffices (or, if moving the deadline alone does not help, the latest start a' ≤ a), at most
:data:`HINT_SOLVES` solves each (max ρ is monotone in the window, so the bisection is exact on the knots). If
no single relaxation suffices, pairs of conjuncts are tried while the budget lasts.

Cost: at most :data:`MAX_SOLVES` feasibility solves, each limited to :data:`SOLVE_TIME_LIMIT` s, all of them
to :data:`TIME_BUDGET` s (and to the mission's ``time_limit``). A relaxation whose solve stopped at its time
limit without a plan with ρ > 0 and without a bound ρ ≤ 0 is reported as undecided, never as a cause.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import dataclass, field
from typing import Any

from spaceval.errors import SpacevalError
from spaceval.mission.loader import Mission, PlannerOptions
from spaceval.planning.solvers import solve
from spaceval.platforms.loader import Platform
from spaceval.spec.formula import (
    Always,
    And,
    Eventually,
    Formula,
    Implies,
    InRegion,
    Interval,
    Not,
    Or,
    Until,
)
from spaceval.spec.printer import num, to_text

MAX_SOLVES = 40  # feasibility MILPs per explanation, hints and pairs included
SOLVE_TIME_LIMIT = 10.0  # [s] per feasibility MILP
TIME_BUDGET = 90.0  # [s] for the whole explanation (also at most the mission's planner time_limit)
MAX_HINTS = 3  # F windows that get a bisection on their deadline
HINT_SOLVES = 8  # solves per bisection
MAX_PAIRS = 15  # pairs of conjuncts tried when no single relaxation suffices
MIP_GAP = 1e-4  # relative gap of the feasibility MILPs: the sign of max ρ and 3 digits are what is reported
SAT_EPS = 1e-6  # max ρ above this is "satisfiable" (a margin above the solver's tolerances)

Path = tuple[int, ...]


@dataclass
class Relaxation:
    """One relaxation of the specification and what the feasibility MILP said about it."""

    kind: str  # "window", "conjunct" or "conjuncts" (a pair dropped together)
    target: str  # the sub-formula relaxed, as written in the full specification (to_text)
    relaxed: str  # what replaced it ("" for a dropped conjunct)
    how: str  # in words
    rho: float | None = None  # max ρ found with it relaxed (None: no plan)
    bound: float = math.inf  # the solver's proven upper bound on max ρ
    status: str = ""
    hint: str | None = None
    path: Path = ()
    error: str | None = None  # the relaxed problem could not be built (e.g. its robustness is unbounded)

    @property
    def satisfiable(self) -> bool | None:
        """True: a plan with ρ > 0 exists (found); False: proven impossible; None: undecided."""
        if self.rho is not None and self.rho > SAT_EPS:
            return True
        if self.bound <= SAT_EPS or (self.status == "optimal" and self.error is None):
            return False
        return None

    def as_dict(self) -> dict[str, Any]:
        return {"kind": self.kind, "target": self.target, "relaxed": self.relaxed, "how": self.how,
                "max_rho": self.rho, "bound": self.bound, "status": self.status, "satisfiable": self.satisfiable,
                "hint": self.hint, "error": self.error}


@dataclass
class Explanation:
    """The relaxations tried and their outcome (:func:`explain`)."""

    tried: list[Relaxation] = field(default_factory=list)
    solves: int = 0
    wall_time: float = 0.0
    exhausted: bool = False  # the solve or time budget ran out before every relaxation was tried

    @property
    def causes(self) -> list[Relaxation]:
        """The single relaxations (window or conjunct) that alone make ρ > 0 possible."""
        return [r for r in self.tried if r.kind in ("window", "conjunct") and r.satisfiable]

    @property
    def pairs(self) -> list[Relaxation]:
        return [r for r in self.tried if r.kind == "conjuncts" and r.satisfiable]

    def lines(self) -> list[str]:
        """The explanation as short lines (no trailing newline), for the diagnosis."""
        out: list[str] = []
        singles = [r for r in self.tried if r.kind in ("window", "conjunct")]
        for r in self.causes:
            line = f"cause: {r.how}: then max ρ = {r.rho:.4g} > 0"
            if r.hint:
                line += f"; {r.hint}"
            out.append(line)
        if not self.causes:
            best = max((r for r in singles if r.rho is not None), key=lambda r: r.rho, default=None)
            text = "no single time window or conjunct, relaxed alone, makes ρ > 0 possible"
            if best is not None:
                text += f" (best: {best.how}, max ρ = {best.rho:.4g})"
            out.append(text)
            if self.pairs:
                out.extend(f"cause: {r.how}: then max ρ = {r.rho:.4g} > 0" for r in self.pairs)
            elif any(r.kind == "conjuncts" for r in self.tried):
                out.append("no pair of conjuncts, dropped together, suffices either")
        undecided = [r for r in singles if r.satisfiable is None]
        if undecided:
            out.append("undecided (solver stopped at its time limit): " + "; ".join(r.target for r in undecided))
        n = len(singles)
        out.append(f"({n} relaxation{'s' if n != 1 else ''} of windows and conjuncts tried, {self.solves} "
                   f"feasibility MILPs at α = 0, {self.wall_time:.1f} s"
                   + ("; budget exhausted, not all tried" if self.exhausted else "") + ")")
        return out

    def text(self) -> str:
        return "\n".join(self.lines())

    def as_dict(self) -> dict[str, Any]:
        return {"causes": [r.as_dict() for r in self.causes], "pairs": [r.as_dict() for r in self.pairs],
                "tried": [r.as_dict() for r in self.tried], "solves": self.solves, "wall_time_s": self.wall_time,
                "exhausted": self.exhausted}


# --- the specification's parts ------------------------------------------------------------------------------


def temporal_nodes(phi: Formula) -> list[tuple[Path, Formula, bool]]:
    """Every F, G and U node of ``phi`` with its path (child indices) and whether it sits under an odd number
    of negations (the left side of ``→`` counts as one)."""
    out: list[tuple[Path, Formula, bool]] = []

    def walk(f: Formula, path: Path, neg: bool) -> None:
        if isinstance(f, (Eventually, Always, Until)):
            out.append((path, f, neg))
        for i, c in enumerate(f.children()):
            flip = isinstance(f, Not) or (isinstance(f, Implies) and i == 0)
            walk(c, (*path, i), neg != flip)

    walk(phi, (), False)
    return out


def replace_at(phi: Formula, path: Path, new: Formula) -> Formula:
    """``phi`` with the node at ``path`` replaced by ``new``."""
    if not path:
        return new
    i, rest = path[0], path[1:]
    kids = list(phi.children())
    kids[i] = replace_at(kids[i], rest, new)
    if isinstance(phi, Not):
        return Not(kids[0])
    if isinstance(phi, And):
        return And(tuple(kids))
    if isinstance(phi, Or):
        return Or(tuple(kids))
    if isinstance(phi, Implies):
        return Implies(kids[0], kids[1])
    if isinstance(phi, (Eventually, Always)):
        return type(phi)(phi.interval, kids[0])
    if isinstance(phi, Until):
        return Until(kids[0], phi.interval, kids[1])
    raise TypeError(f"cannot descend into {type(phi).__name__}")


def relax_window(node: Formula, negated: bool, t_f: float) -> tuple[Formula, str] | None:
    """The relaxed node and what it means, in words; None if the window is already the whole horizon (or a
    negated Until, whose window has no relaxation that is simple to state)."""
    iv = node.interval  # type: ignore[attr-defined]
    whole = Interval(0.0, max(iv.hi, t_f))
    if isinstance(node, Until):
        if negated or (iv.lo <= 0 and iv.hi >= t_f):
            return None
        return Until(node.lhs, whole, node.rhs), "the whole horizon"
    eventually_like = isinstance(node, Eventually) != negated
    if eventually_like:
        if iv.lo <= 0 and iv.hi >= t_f:
            return None
        return type(node)(whole, node.arg), "at any time"  # type: ignore[call-arg]
    d = iv.hi - iv.lo
    if d >= t_f:
        return None
    outer = Eventually if isinstance(node, Always) else Always
    inner = type(node)(Interval(0.0, d), node.arg)  # type: ignore[call-arg, attr-defined]
    return outer(Interval(0.0, t_f - d), inner), f"the same {num(d)} s at any time"


def conjuncts(phi: Formula) -> tuple[Formula, ...]:
    return phi.args if isinstance(phi, And) else (phi,)


def _and(parts: list[Formula]) -> Formula:
    return parts[0] if len(parts) == 1 else And(tuple(parts))


# --- solving ------------------------------------------------------------------------------------------------


class _Budget:
    def __init__(self, options: PlannerOptions, max_solves: int, time_budget: float) -> None:
        self.t0 = time.perf_counter()
        self.deadline = self.t0 + min(time_budget, options.time_limit)
        self.left = max_solves
        self.solves = 0

    def take(self) -> float | None:
        """The time limit for one more solve, or None if the budget is spent."""
        remaining = self.deadline - time.perf_counter()
        if self.left <= 0 or remaining < 0.5:
            return None
        self.left -= 1
        self.solves += 1
        return min(SOLVE_TIME_LIMIT, remaining)


def max_rho(mission: Mission, options: PlannerOptions, spec: Formula, platform: Platform | None,
            time_limit: float, log_file: str | None = None) -> tuple[float | None, float, str]:
    """``(max ρ found or None, proven upper bound, status)`` of the planner's MILP for ``spec`` (a full
    specification, widened like the mission's) with α fixed at 0."""
    from spaceval.planning.planner import build_problem

    prob = build_problem(mission, options, platform, spec=spec)
    prob.milp.lb[prob.alpha] = prob.milp.ub[prob.alpha] = 0.0
    prob.milp.set_objective({prob.rho: -1.0})
    r = solve(prob.milp, options.solver, time_limit=time_limit, mip_gap=MIP_GAP, threads=options.threads,
              log_file=log_file)
    rho = float(r.x[prob.rho]) if r.has_solution else None
    bound = -r.bound if math.isfinite(r.bound) else math.inf
    if r.status == "infeasible":  # the hard constraints alone (not the specification) cannot be met
        bound = -math.inf
    return rho, bound, r.status


def _try(rel: Relaxation, spec: Formula, mission: Mission, options: PlannerOptions, platform: Platform | None,
         budget: _Budget, log_file: str | None) -> bool:
    """Solve ``rel``'s feasibility MILP (fills it in); False if the budget is spent."""
    tl = budget.take()
    if tl is None:
        return False
    try:
        rel.rho, rel.bound, rel.status = max_rho(mission, options, spec, platform, tl, log_file)
    except SpacevalError as exc:  # e.g. dropping a conjunct left a trivially true or empty-window formula
        rel.error, rel.status = exc.message, "not built"
    return True


def _window_hint(node: Eventually, path: Path, mission: Mission, options: PlannerOptions,
                 platform: Platform | None, budget: _Budget, log_file: str | None) -> str | None:
    """The earliest knot deadline b' > b with ``F[a,b'] φ`` satisfiable, else the latest start a' < a with
    ``F[a',b] φ`` satisfiable (bisections on the knots)."""
    spec, dt, t_f = mission.spec, mission.dt, mission.horizon
    a, b = node.interval.lo, node.interval.hi
    k_end = int(round(t_f / dt))
    solves = [0]

    def sat(lo: float, hi: float) -> bool | None:
        if solves[0] >= HINT_SOLVES:
            return None
        tl = budget.take()
        if tl is None:
            return None
        solves[0] += 1
        rel = Relaxation("window", "", "", "")
        try:
            rel.rho, rel.bound, rel.status = max_rho(
                mission, options, replace_at(spec, path, Eventually(Interval(lo, hi), node.arg)), platform, tl,
                log_file)
        except SpacevalError:
            return False
        return rel.satisfiable  # None (undecided at the time limit) stops the bisection where it stands


    def window(lo: float, hi: float) -> str:
        return to_text(Eventually(Interval(lo, hi), node.arg))

    # later deadline: F[a, t_f] first (the widening to [0, t_f] also moved a when a > 0)
    k_lo = int(math.floor(b / dt + 1e-9))  # F[a, k_lo·dt] sees the same knots as F[a,b]: not satisfiable
    if k_lo < k_end:
        ok_end = True if a <= 0 else sat(a, t_f)
        if ok_end:
            lo, hi = k_lo, k_end
            while hi - lo > 1:
                mid = (lo + hi) // 2
                r = sat(a, round(mid * dt, 9))
                if r is None:
                    break
                lo, hi = (lo, mid) if r else (mid, hi)
            b_new = round(hi * dt, 9)
            exact = hi - lo <= 1
            return (f"{'earliest' if exact else 'a'} deadline that works: {window(a, b_new)}"
                    + ("" if exact else " (bisection cut short by the budget)"))
        if ok_end is None:
            return None
    # earlier start
    k_hi = int(math.ceil(a / dt - 1e-9))  # F[k_hi·dt, b] sees the same knots as F[a,b]: not satisfiable
    if k_hi > 0 and sat(0.0, b):
        lo, hi = 0, k_hi
        while hi - lo > 1:
            mid = (lo + hi) // 2
            r = sat(round(mid * dt, 9), b)
            if r is None:
                break
            lo, hi = (mid, hi) if r else (lo, mid)
        a_new = round(lo * dt, 9)
        exact = hi - lo <= 1
        return (f"{'latest' if exact else 'a'} start that works: {window(a_new, b)}"
                + ("" if exact else " (bisection cut short by the budget)"))
    return None


def explain(mission: Mission, options: PlannerOptions, platform: Platform | None = None,
            log_file: str | None = None, max_solves: int = MAX_SOLVES, time_budget: float = TIME_BUDGET
            ) -> Explanation:
    """Which single time window or top-level conjunct of ``mission``'s full specification, relaxed alone, makes
    ρ > 0 possible (module docstring). Meant for a mission whose max ρ was proven ≤ 0."""
    spec, t_f = mission.spec, mission.horizon
    budget = _Budget(options, max_solves, time_budget)
    ex = Explanation()
    todo: list[tuple[Relaxation, Formula]] = []
    for path, node, neg in temporal_nodes(spec):
        relaxed = relax_window(node, neg, t_f)
        if relaxed is None:
            continue
        new, how = relaxed
        target = to_text(node)
        todo.append((Relaxation("window", target, to_text(new), f"the time window of {target}, relaxed to "
                                f"{to_text(new)} ({how})", path=path), replace_at(spec, path, new)))
    parts = list(conjuncts(spec))
    start = InRegion(mission.initial) if mission.initial else None
    last: list[tuple[Relaxation, Formula]] = []
    if len(parts) > 1:
        for i, p in enumerate(parts):
            target = to_text(p)
            item = (Relaxation("conjunct", target, "", f"the conjunct {target}, dropped", path=(i,)),
                    _and(parts[:i] + parts[i + 1:]))
            if p == start:  # where the robot starts is a given: dropping it explains any unreachable window
                item[0].how = f"the initial condition {target}, dropped (the robot would start elsewhere)"
                last.append(item)
            else:
                todo.append(item)
    for group in (todo, last):
        if ex.exhausted or (group is last and ex.causes):
            break
        for rel, relaxed_spec in group:
            if not _try(rel, relaxed_spec, mission, options, platform, budget, log_file):
                ex.exhausted = True
                break
            ex.tried.append(rel)
    hints = 0
    for rel in ex.causes:
        if hints >= MAX_HINTS:
            break
        node = _node_at(spec, rel.path)
        negated = next(neg for p, _, neg in temporal_nodes(spec) if p == rel.path) if rel.kind == "window" else True
        if rel.kind == "window" and isinstance(node, Eventually) and not negated:
            hints += 1
            rel.hint = _window_hint(node, rel.path, mission, options, platform, budget, log_file)
    if not ex.causes and not ex.exhausted and len(parts) - (start in parts) > 2:
        decided = all(r.satisfiable is not None for r in ex.tried)
        free = [i for i, p in enumerate(parts) if p != start]
        for n, (i, j) in enumerate(itertools.combinations(free, 2)):
            if n >= MAX_PAIRS or not decided:
                break
            a, b = to_text(parts[i]), to_text(parts[j])
            rel = Relaxation("conjuncts", f"{a} ; {b}", "", f"the conjuncts {a} and {b}, both dropped",
                             path=(i, j))
            rest = [p for k, p in enumerate(parts) if k not in (i, j)]
            if not _try(rel, _and(rest), mission, options, platform, budget, log_file):
                ex.exhausted = True
                break
            ex.tried.append(rel)
    ex.solves = budget.solves
    ex.wall_time = time.perf_counter() - budget.t0
    return ex


def _node_at(phi: Formula, path: Path) -> Formula:
    for i in path:
        phi = phi.children()[i]
    return phi


__all__ = ["Explanation", "Relaxation", "explain", "max_rho", "relax_window", "replace_at", "temporal_nodes"]
