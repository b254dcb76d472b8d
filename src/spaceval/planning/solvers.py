"""A solver-neutral sparse MILP and its hand-off to HiGHS (default), SCIP or Gurobi.

The planner builds one :class:`MilpModel` (columns with bounds and integrality, rows ``lo ≤ a·x ≤ hi``,
a linear objective to *minimise*) and :func:`solve` passes the very same arrays to the chosen backend, so
the three solvers see identical models. HiGHS comes through ``highspy`` (a dependency); SCIP
(``pyscipopt``) and Gurobi (``gurobipy``) are imported lazily and reported as "not installed" cleanly.
"""

from __future__ import annotations

import contextlib
import math
import os
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spaceval.errors import SolverError

SOLVERS = ("highs", "scip", "gurobi")
INF = math.inf


@dataclass
class MilpModel:
    """``min c·x + offset`` s.t. ``row_lo ≤ A x ≤ row_hi``, ``lb ≤ x ≤ ub``, ``x_j ∈ ℤ`` for integer columns."""

    lb: list[float] = field(default_factory=list)
    ub: list[float] = field(default_factory=list)
    cost: list[float] = field(default_factory=list)
    integer: list[bool] = field(default_factory=list)
    names: list[str] = field(default_factory=list)
    row_idx: list[list[int]] = field(default_factory=list)
    row_val: list[list[float]] = field(default_factory=list)
    row_lo: list[float] = field(default_factory=list)
    row_hi: list[float] = field(default_factory=list)
    offset: float = 0.0

    @property
    def n_cols(self) -> int:
        return len(self.lb)

    @property
    def n_rows(self) -> int:
        return len(self.row_lo)

    @property
    def n_integer(self) -> int:
        return int(sum(self.integer))

    def add_var(self, lb: float = 0.0, ub: float = INF, integer: bool = False, name: str = "") -> int:
        """A new column; returns its index."""
        if lb > ub:
            raise ValueError(f"variable {name or len(self.lb)}: lower bound {lb} > upper bound {ub}")
        self.lb.append(float(lb))
        self.ub.append(float(ub))
        self.cost.append(0.0)
        self.integer.append(bool(integer))
        self.names.append(name or f"c{len(self.lb) - 1}")
        return len(self.lb) - 1

    def add_row(self, coefs: dict[int, float], lo: float = -INF, hi: float = INF) -> int:
        """A new row ``lo ≤ Σ coefs[j] x_j ≤ hi`` (zero coefficients dropped); returns its index."""
        idx = [int(j) for j, v in coefs.items() if v != 0.0]
        val = [float(coefs[j]) for j in idx]
        self.row_idx.append(idx)
        self.row_val.append(val)
        self.row_lo.append(float(lo))
        self.row_hi.append(float(hi))
        return len(self.row_lo) - 1

    def set_objective(self, coefs: dict[int, float], offset: float = 0.0) -> None:
        """Replace the objective (minimised) by ``Σ coefs[j] x_j + offset``."""
        self.cost = [0.0] * self.n_cols
        for j, v in coefs.items():
            self.cost[j] += float(v)
        self.offset = float(offset)

    def csr(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Row-wise sparse matrix ``(start, index, value)``."""
        start = np.zeros(self.n_rows + 1, dtype=np.int32)
        start[1:] = np.cumsum([len(r) for r in self.row_idx])
        index = np.fromiter((j for r in self.row_idx for j in r), dtype=np.int32, count=int(start[-1]))
        value = np.fromiter((v for r in self.row_val for v in r), dtype=float, count=int(start[-1]))
        return start, index, value

    def max_violation(self, x: np.ndarray) -> float:
        """Largest violation of bounds, rows and integrality by ``x`` (0 if feasible)."""
        x = np.asarray(x, dtype=float)
        lb, ub = np.array(self.lb), np.array(self.ub)
        v = float(max(0.0, np.max(lb - x, initial=0.0), np.max(x - ub, initial=0.0)))
        for idx, val, lo, hi in zip(self.row_idx, self.row_val, self.row_lo, self.row_hi, strict=True):
            a = float(np.dot(val, x[idx])) if idx else 0.0
            v = max(v, lo - a, a - hi)
        ints = np.array(self.integer)
        if ints.any():
            v = max(v, float(np.max(np.abs(x[ints] - np.round(x[ints])))))
        return v


class SolverInterrupted(KeyboardInterrupt):
    """Ctrl-C during a MILP solve: the solver was stopped; the note says where it stood (status, gap, incumbent)."""


@dataclass
class SolveResult:
    """What a backend returned: ``status`` is one of ``optimal``, ``time_limit``, ``infeasible``,
    ``unbounded``, ``interrupted``, ``error``; ``status_text`` is the solver's own wording."""

    solver: str
    status: str
    status_text: str
    x: np.ndarray | None
    objective: float
    bound: float
    mip_gap: float
    nodes: int
    wall_time: float

    @property
    def has_solution(self) -> bool:
        return self.x is not None


def solver_available(name: str) -> str | None:
    """``None`` if solver ``name`` can be used, else the reason (e.g. "pyscipopt not installed")."""
    mod = {"highs": "highspy", "scip": "pyscipopt", "gurobi": "gurobipy"}.get(name)
    if mod is None:
        return f"unknown solver '{name}' (use {', '.join(SOLVERS)})"
    try:
        __import__(mod)
    except ImportError:
        return f"{mod} not installed"
    return None


def solve(
    model: MilpModel,
    solver: str = "highs",
    time_limit: float = 120.0,
    mip_gap: float = 1e-6,
    threads: int = 0,
    verbose: bool = False,
    initial: np.ndarray | None = None,
    node_limit: int | None = None,
    log_file: str | os.PathLike | None = None,
) -> SolveResult:
    """Solve ``model`` with ``solver``; ``time_limit`` [s] wall clock, ``mip_gap`` relative.

    ``initial`` is a full primal point used as a MIP start where the backend supports it. ``node_limit``
    bounds the branch-and-bound nodes: unlike a time limit it stops every run at the same point, so a stage
    that stops early still gives a reproducible result. Raises
    :class:`SolverError` if the solver is unavailable; a solver that stops without an incumbent is
    reported through ``status`` (the planner turns it into a diagnosis).

    ``log_file``: the solver's own log is appended to this file (and never printed); without it the log goes
    to the terminal if ``verbose``. Ctrl-C stops the solver within a fraction of a second (HiGHS runs in a
    worker thread and is cancelled through its interrupt callback; SCIP and Gurobi catch SIGINT themselves)
    and raises :class:`SolverInterrupted` whose note gives the status, gap and incumbent at that moment.
    """
    why = solver_available(solver)
    if why is not None:
        raise SolverError(f"solver {solver}: {why}")
    if not (math.isfinite(time_limit) and time_limit > 0):
        raise SolverError(f"solver {solver}: the time limit must be a positive number of seconds, got {time_limit}")
    if solver == "highs":
        res = _solve_highs(model, time_limit, mip_gap, threads, verbose, initial, node_limit, log_file)
    elif solver == "scip":
        res = _solve_scip(model, time_limit, mip_gap, threads, verbose, initial, node_limit, log_file)
    else:
        res = _solve_gurobi(model, time_limit, mip_gap, threads, verbose, initial, node_limit, log_file)
    if res.status == "interrupted":
        exc = SolverInterrupted()
        exc.add_note(describe_stop(res))
        raise exc
    return res


def describe_stop(res: SolveResult) -> str:
    """One line on where a solve stood when it stopped: status, gap, incumbent objective and bound."""
    inc = f"incumbent objective {res.objective:.6g}" if res.has_solution else "no incumbent"
    gap = f"gap {res.mip_gap:.3g}" if math.isfinite(res.mip_gap) else "gap unknown"
    return (f"the MILP solver ({res.solver}) stopped after {res.wall_time:.1f} s with status {res.status} "
            f"({res.status_text}): {gap}, {inc}, bound {res.bound:.6g}")


# --- HiGHS -------------------------------------------------------------------------------------------------


@contextlib.contextmanager
def _silenced_stdout(active: bool) -> Iterator[None]:
    """Redirect the process's fd 1 to /dev/null (C-level banners, e.g. HiGHS's, bypass Python's stdout)."""
    if not active:
        yield
        return
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _solve_highs(model: MilpModel, time_limit: float, mip_gap: float, threads: int, verbose: bool,
                 initial: np.ndarray | None, node_limit: int | None = None,
                 log_file: str | os.PathLike | None = None) -> SolveResult:
    import highspy

    with _silenced_stdout(not verbose or log_file is not None):
        h = highspy.Highs()
    log = open(log_file, "a", encoding="utf-8") if log_file is not None else None
    try:
        return _run_highs(h, highspy, model, time_limit, mip_gap, threads, verbose, initial, node_limit, log)
    finally:
        if log is not None:
            log.close()


def _wait_highs(h: Any) -> bool:
    """Wait for the worker thread's solve; True if it was interrupted by Ctrl-C (then cancelled)."""
    try:
        while not h.wait(0.05)[0]:
            pass
        return False
    except KeyboardInterrupt:
        h.cancelSolve()  # the interrupt callbacks stop simplex, IPM and branch-and-bound at their next check
        end = time.monotonic() + 5.0
        while not h.wait(0.05)[0]:
            if time.monotonic() > end:  # pragma: no cover - HiGHS did not react: give up on it
                raise
        return True


def _run_highs(h: Any, highspy: Any, model: MilpModel, time_limit: float, mip_gap: float, threads: int,
               verbose: bool, initial: np.ndarray | None, node_limit: int | None, log: Any) -> SolveResult:
    if log is not None:
        h.cbLogging += lambda e: log.write(e.message)
    h.setOptionValue("output_flag", bool(verbose or log is not None))
    h.setOptionValue("log_to_console", bool(verbose and log is None))
    h.setOptionValue("time_limit", float(time_limit))
    h.setOptionValue("mip_rel_gap", float(mip_gap))
    if node_limit is not None:
        h.setOptionValue("mip_max_nodes", int(node_limit))
    h.setOptionValue("mip_abs_gap", 1e-9)
    h.setOptionValue("primal_feasibility_tolerance", 1e-9)
    h.setOptionValue("mip_feasibility_tolerance", 1e-9)
    h.setOptionValue("random_seed", 0)
    if threads > 0:
        h.setOptionValue("threads", int(threads))
    lp = highspy.HighsLp()
    lp.num_col_ = model.n_cols
    lp.num_row_ = model.n_rows
    lp.col_cost_ = np.array(model.cost, dtype=float)
    lp.col_lower_ = np.array(model.lb, dtype=float)
    lp.col_upper_ = np.array(model.ub, dtype=float)
    lp.row_lower_ = np.array(model.row_lo, dtype=float)
    lp.row_upper_ = np.array(model.row_hi, dtype=float)
    lp.offset_ = float(model.offset)
    start, index, value = model.csr()
    lp.a_matrix_.format_ = highspy.MatrixFormat.kRowwise
    lp.a_matrix_.num_col_ = model.n_cols
    lp.a_matrix_.num_row_ = model.n_rows
    lp.a_matrix_.start_ = start
    lp.a_matrix_.index_ = index
    lp.a_matrix_.value_ = value
    if any(model.integer):
        lp.integrality_ = [highspy.HighsVarType.kInteger if i else highspy.HighsVarType.kContinuous
                           for i in model.integer]
    h.passModel(lp)
    if initial is not None:
        sol = highspy.HighsSolution()
        sol.col_value = [float(v) for v in initial]
        sol.value_valid = True
        h.setSolution(sol)
    h.HandleUserInterrupt = True
    t0 = time.perf_counter()
    h.startSolve()
    interrupted = _wait_highs(h)
    wall = time.perf_counter() - t0
    ms = h.getModelStatus()
    text = h.modelStatusToString(ms)
    info = h.getInfo()
    MS = highspy.HighsModelStatus
    status = {
        MS.kOptimal: "optimal",
        MS.kTimeLimit: "time_limit",
        MS.kInfeasible: "infeasible",
        MS.kUnbounded: "unbounded",
        MS.kUnboundedOrInfeasible: "infeasible",
        MS.kInterrupt: "interrupted",
        MS.kSolutionLimit: "node_limit",  # HiGHS reports mip_max_nodes as a solution limit
        MS.kIterationLimit: "iteration_limit",
    }.get(ms, "error")
    x = None
    if int(info.primal_solution_status) == 2:  # kSolutionStatusFeasible
        x = np.array(h.getSolution().col_value, dtype=float)
    is_mip = any(model.integer)
    gap = float(info.mip_gap) if is_mip else 0.0
    bound = float(info.mip_dual_bound) if is_mip else float(info.objective_function_value)
    nodes = int(info.mip_node_count) if is_mip else 0
    obj = float(info.objective_function_value) if x is not None else math.nan
    if status == "optimal" and x is None:
        status = "error"
    if interrupted:
        status = "interrupted"
    return SolveResult("highs", status, text, x, obj, bound, gap if math.isfinite(gap) else math.inf, max(nodes, 0),
                       wall)


# --- SCIP ------------------------------------------------------------------------------------------------


def _solve_scip(model: MilpModel, time_limit: float, mip_gap: float, threads: int, verbose: bool,
                initial: np.ndarray | None, node_limit: int | None = None,
                log_file: str | os.PathLike | None = None) -> SolveResult:
    import pyscipopt

    m = pyscipopt.Model()
    if not verbose or log_file is not None:
        m.hideOutput()
    if log_file is not None:
        m.setLogfile(str(log_file))
    m.setParam("limits/time", float(time_limit))
    m.setParam("limits/gap", float(mip_gap))
    if node_limit is not None:
        m.setParam("limits/nodes", int(node_limit))
    m.setParam("limits/absgap", 1e-9)
    xs = []
    for j in range(model.n_cols):
        lb = None if model.lb[j] == -INF else model.lb[j]
        ub = None if model.ub[j] == INF else model.ub[j]
        xs.append(m.addVar(name=model.names[j], vtype="I" if model.integer[j] else "C", lb=lb, ub=ub,
                           obj=model.cost[j]))
    for idx, val, lo, hi in zip(model.row_idx, model.row_val, model.row_lo, model.row_hi, strict=True):
        expr = pyscipopt.quicksum(v * xs[j] for j, v in zip(idx, val, strict=True))
        if lo == hi:
            m.addCons(expr == lo)
        else:
            if lo > -INF:
                m.addCons(expr >= lo)
            if hi < INF:
                m.addCons(expr <= hi)
    if model.offset:
        m.addObjoffset(model.offset)
    if initial is not None:
        sol = m.createSol()
        for j, v in enumerate(initial):
            m.setSolVal(sol, xs[j], float(v))
        m.addSol(sol, free=True)
    t0 = time.perf_counter()
    m.optimize()
    wall = time.perf_counter() - t0
    st = m.getStatus()
    status = {"optimal": "optimal", "timelimit": "time_limit", "gaplimit": "optimal", "nodelimit": "node_limit",
              "totalnodelimit": "node_limit", "infeasible": "infeasible",
              "unbounded": "unbounded", "inforunbd": "infeasible", "userinterrupt": "interrupted"}.get(st, "error")
    x = None
    if m.getNSols() > 0:
        best = m.getBestSol()
        x = np.array([m.getSolVal(best, v) for v in xs])
    obj = float(m.getObjVal()) if x is not None else math.nan
    return SolveResult("scip", status, st, x, obj, float(m.getDualbound()), float(m.getGap()), int(m.getNNodes()),
                       wall)


# --- Gurobi ------------------------------------------------------------------------------------------------


def _solve_gurobi(model: MilpModel, time_limit: float, mip_gap: float, threads: int, verbose: bool,
                  initial: np.ndarray | None, node_limit: int | None = None,
                  log_file: str | os.PathLike | None = None) -> SolveResult:
    import gurobipy as gp
    import scipy.sparse as sp

    env = gp.Env(empty=True)
    env.setParam("OutputFlag", 1 if (verbose or log_file is not None) else 0)
    if log_file is not None:
        env.setParam("LogToConsole", 0)
        env.setParam("LogFile", str(log_file))
    env.start()
    m = gp.Model(env=env)
    m.Params.TimeLimit = float(time_limit)
    m.Params.MIPGap = float(mip_gap)
    if node_limit is not None:
        m.Params.NodeLimit = float(node_limit)
    if threads > 0:
        m.Params.Threads = int(threads)
    vtype = np.array([gp.GRB.INTEGER if i else gp.GRB.CONTINUOUS for i in model.integer])
    x = m.addMVar(model.n_cols, lb=np.array(model.lb), ub=np.array(model.ub), obj=np.array(model.cost),
                  vtype=vtype)
    start, index, value = model.csr()
    A = sp.csr_matrix((value, index, start), shape=(model.n_rows, model.n_cols))
    lo, hi = np.array(model.row_lo), np.array(model.row_hi)
    fin_hi, fin_lo = np.isfinite(hi), np.isfinite(lo)
    if fin_hi.any():
        m.addMConstr(A[fin_hi], x, "<", hi[fin_hi])
    if fin_lo.any():
        m.addMConstr(A[fin_lo], x, ">", lo[fin_lo])
    m.ObjCon = model.offset
    if initial is not None:
        x.Start = np.asarray(initial, dtype=float)
    t0 = time.perf_counter()
    try:
        m.optimize()
    except gp.GurobiError as exc:
        raise SolverError(f"gurobi: {exc}") from None
    wall = time.perf_counter() - t0
    G = gp.GRB
    status = {G.OPTIMAL: "optimal", G.TIME_LIMIT: "time_limit", G.NODE_LIMIT: "node_limit", G.INFEASIBLE: "infeasible",
              G.INF_OR_UNBD: "infeasible", G.UNBOUNDED: "unbounded", G.INTERRUPTED: "interrupted"}.get(m.Status,
                                                                                                     "error")
    xv = np.array(x.X) if m.SolCount > 0 else None
    return SolveResult("gurobi", status, f"status {m.Status}", xv, float(m.ObjVal) if xv is not None else math.nan,
                       float(m.ObjBound) if m.IsMIP else math.nan, float(m.MIPGap) if m.IsMIP else 0.0,
                       int(m.NodeCount) if m.IsMIP else 0, wall)
