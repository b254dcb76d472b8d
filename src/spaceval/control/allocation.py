"""Thruster allocation: body wrench → per-thruster forces within their limits.

Problem, for the allocation matrix G (6×m, wrench [F_B (N); τ_B (N·m)] = G μ) and limits
``μ_min ≤ μ ≤ μ_max`` [N]:

* **feasible wrench** (w in the thruster zonotope ``{G μ}``): the *minimum-norm* forces
  ``argmin ½‖μ‖² s.t. G μ = w, μ_min ≤ μ ≤ μ_max``, met exactly (to rounding). The 2-norm spreads the
  effort and is unique; for one-directional thrusters it also never fires opposing pairs needlessly.
* **infeasible wrench**: saturation. First the achievable wrench nearest to w in the weighted L1 norm
  ``min Σ_j W_j |(G μ − w)_j|`` (LP, HiGHS), then the minimum-norm forces producing that wrench.
  ``saturated = True`` and ``achieved = G μ`` are reported.

Speed (plant loops at 20–100 Hz): feasibility is a matrix–vector product with the precomputed exact
H-representation of the wrench zonotope; the min-norm QP is solved through its dual,
``μ(λ) = clip(Gᵀλ, μ_min, μ_max)``, ``G μ(λ) = w``, by a semismooth Newton method with line search
(finite termination on this piecewise-linear equation; warm-started from the previous call, so a slowly
varying command usually needs one step). The problem is tiny (r ≤ 6 dual variables, m ≤ 24 thrusters), so
the Newton iterations run on Python floats: a NumPy call costs 2–30 µs here whatever its size, a float
operation ≈ 0.05 µs. The Newton matrix ``A_F A_Fᵀ`` (F = the thrusters strictly inside their limits) is
factorised once per free set (Cholesky, cached). Typical cost: 10–30 µs per call for feasible wrenches;
the saturated case solves a persistent, warm-started HiGHS LP (≈ 0.1 ms; falls back to
``scipy.optimize.linprog``).

Planar platforms control (Fx, Fy, τz) only: the other components of the requested wrench are ignored
(reacted by the air bearings) and do not count as saturation; ``achieved`` is still the full G μ.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
from scipy.optimize import linprog

from spaceval.errors import SolverError
from spaceval.geometry.zonotope import zonotope_hrep
from spaceval.platforms.loader import Platform


@dataclass(frozen=True)
class AllocationResult:
    """Per-thruster forces ``forces`` (m,) [N]; ``achieved = G μ`` and ``requested`` wrenches (6,) [N, N·m].

    ``saturated`` is True when the requested wrench (on the controlled axes) is outside the thrusters'
    reach; ``error = achieved − requested`` (controlled axes, zero elsewhere). ``method`` is one of
    ``"pinv"`` (unconstrained min-norm was within limits), ``"newton"`` (dual semismooth Newton),
    ``"lp"`` (saturation LP + min-norm polish), ``"lp-raw"`` (LP solution without polish).
    """

    forces: np.ndarray
    achieved: np.ndarray
    requested: np.ndarray
    error: np.ndarray
    saturated: bool
    method: str
    iterations: int


class ThrusterAllocator:
    """Exact, fast thruster allocation for one allocation matrix and set of limits.

    ``G`` (6×m), ``lower``/``upper`` (m,) [N], ``axes``: controlled wrench components (default all six),
    ``weights`` (len(axes),): weights of the L1 wrench error used when saturating (default: ones).
    """

    def __init__(
        self,
        G: np.ndarray,
        lower: np.ndarray,
        upper: np.ndarray,
        axes: Sequence[int] | None = None,
        weights: Sequence[float] | None = None,
        tol: float = 1e-12,
        compiled: bool = True,
    ) -> None:
        self.G = np.asarray(G, dtype=float)
        self.lo = np.asarray(lower, dtype=float)
        self.hi = np.asarray(upper, dtype=float)
        self.m = self.G.shape[1]
        if self.lo.shape != (self.m,) or self.hi.shape != (self.m,) or np.any(self.lo > self.hi):
            raise ValueError("limits must be m-vectors with lower <= upper")
        self.axes = tuple(range(self.G.shape[0])) if axes is None else tuple(axes)
        A = self.G[list(self.axes)]
        self.A = A
        self.weights = np.ones(len(self.axes)) if weights is None else np.asarray(weights, dtype=float)
        if self.weights.shape != (len(self.axes),) or np.any(self.weights <= 0):
            raise ValueError("weights must be positive, one per controlled axis")
        U, s, _ = np.linalg.svd(A, full_matrices=False)
        r = int(np.sum(s > 1e-10 * s[0]))
        self.Q = U[:, :r]  # orthonormal basis of range(A)
        self.Ar = self.Q.T @ A  # (r, m), full row rank
        self.scale = max(float(np.abs(A).sum(axis=1).max() * max(np.abs(self.lo).max(), np.abs(self.hi).max())), 1.0)
        self.tol = tol
        self.pinv_dual = np.linalg.inv(self.Ar @ self.Ar.T)  # λ for the unconstrained min-norm
        c = self.Ar @ (0.5 * (self.lo + self.hi))
        hrep = zonotope_hrep(c, self.Ar * (0.5 * (self.hi - self.lo))[None, :])
        self.Hz, self.bz = hrep.H, hrep.b  # zonotope in range coordinates
        self._lam = [0.0] * r
        self._highs: object | None = None
        self._highs_tried = False
        # plain-float copies for the Newton iterations (see the module docstring)
        self._r = r
        self._ax = np.array(self.axes, dtype=np.intp)
        self._all_axes = self.axes == tuple(range(self.G.shape[0]))
        self._square = r == len(self.axes)  # range(A) is all of the controlled axes: no component off it
        self._ar_rows = self.Ar.tolist()  # Ar (r × m) by rows
        self._lo_f, self._hi_f = self.lo.tolist(), self.hi.tolist()
        self._bz_feas = self.bz + 1e-9 * self.scale  # allocate()'s feasibility bound (tolerance 1e-9)
        self._chol: dict[int, list[list[float]] | None] = {}  # free-set bit mask -> Cholesky factor of A_F A_Fᵀ + εI
        self.compiled = compiled  # feasible wrenches through the compiled fast path (fast_function)
        self._fast: tuple[_Buffered, _Buffered] | None = None

    @classmethod
    def from_platform(cls, platform: Platform, weights: Sequence[float] | None = None,
                      compiled: bool = True) -> ThrusterAllocator:
        """Allocator for a :class:`~spaceval.platforms.Platform` (planar: axes Fx, Fy, τz)."""
        t = platform.thrusters
        return cls(platform.G, t.min, t.max, axes=platform.wrench_axes, weights=weights, compiled=compiled)

    # --- feasibility -----------------------------------------------------------------------------
    def _split(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        wa = w[list(self.axes)]
        y = self.Q.T @ wa
        perp = float(np.linalg.norm(wa - self.Q @ y))
        return wa, y, perp

    def is_feasible(self, wrench: np.ndarray, tol: float = 1e-9) -> bool:
        """Whether ``wrench`` (6,) [N, N·m] is producible on the controlled axes (relative tolerance)."""
        _, y, perp = self._split(np.asarray(wrench, dtype=float))
        return self._feasible_y(y, perp, tol)

    def _feasible_y(self, y: np.ndarray, perp: float, tol: float) -> bool:
        t = tol * self.scale
        return perp <= t and bool(np.all(self.Hz @ y <= self.bz + t))

    # --- min-norm QP via the dual (Python floats: see the module docstring) ---------------------
    def _t_of(self, lam: list[float]) -> list[float]:
        """t = Arᵀ λ (m)."""
        rows = self._ar_rows
        t = [rows[0][i] * lam[0] for i in range(self.m)]
        for k in range(1, self._r):
            lk = lam[k]
            t = [ti + a * lk for ti, a in zip(t, rows[k], strict=True)]
        return t

    def _clip(self, t: list[float]) -> list[float]:
        return [lo if ti < lo else (hi if ti > hi else ti) for ti, lo, hi in zip(t, self._lo_f, self._hi_f, strict=True)]

    def _dual_obj(self, lam: list[float], y: list[float]) -> float:
        # ψ(t) = max_{μ∈[lo,hi]} tμ − μ²/2 = tμ* − μ*²/2 with μ* = clip(t)
        t = self._t_of(lam)
        s = 0.0
        for ti, mi in zip(t, self._clip(t), strict=True):
            s += ti * mi - 0.5 * mi * mi
        return s - sum(lk * yk for lk, yk in zip(lam, y, strict=True))

    def _factor(self, mask: int, free: list[bool]) -> list[list[float]] | None:
        """The Cholesky factor (lower, by rows) of ``A_F A_Fᵀ + 1e-14 I`` for the free set ``free`` (bit mask
        ``mask``), or None if it is not numerically positive definite; cached per free set."""
        if mask in self._chol:
            return self._chol[mask]
        r = self._r
        cols = [[row[i] for i in range(self.m) if free[i]] for row in self._ar_rows]
        H = [[sum(a * b for a, b in zip(cols[j], cols[k], strict=True)) + (1e-14 if j == k else 0.0)
              for k in range(r)] for j in range(r)]
        L: list[list[float]] | None = [[0.0] * r for _ in range(r)]
        for j in range(r):
            s = H[j][j] - sum(L[j][k] * L[j][k] for k in range(j))
            if not s > 1e-300:
                L = None
                break
            L[j][j] = d = math.sqrt(s)
            for i in range(j + 1, r):
                L[i][j] = (H[i][j] - sum(L[i][k] * L[j][k] for k in range(j))) / d
        if len(self._chol) < 4096:
            self._chol[mask] = L
        return L

    @staticmethod
    def _chol_solve(L: list[list[float]], b: list[float]) -> list[float]:
        r = len(b)
        z = [0.0] * r
        for i in range(r):
            z[i] = (b[i] - sum(L[i][k] * z[k] for k in range(i))) / L[i][i]
        x = [0.0] * r
        for i in range(r - 1, -1, -1):
            x[i] = (z[i] - sum(L[k][i] * x[k] for k in range(i + 1, r))) / L[i][i]
        return x

    def _min_norm(self, y: list[float], lam0: list[float], max_iter: int = 60
                  ) -> tuple[list[float], list[float], int, bool]:
        """μ = clip(Arᵀλ) with Ar μ = y: semismooth Newton on the dual from ``lam0`` -> (μ, λ, iterations, converged)."""
        lo, hi, rows = self._lo_f, self._hi_f, self._ar_rows
        lam = list(lam0)
        tol = self.tol * self.scale
        f = self._dual_obj(lam, y)
        for it in range(max_iter):
            t = self._t_of(lam)
            mu = self._clip(t)
            res = [yk - sum(a * b for a, b in zip(row, mu, strict=True)) for yk, row in zip(y, rows, strict=True)]
            if math.sqrt(sum(v * v for v in res)) <= tol:
                return mu, lam, it, True
            free = [lo_i < ti < hi_i for ti, lo_i, hi_i in zip(t, lo, hi, strict=True)]
            mask = sum(1 << i for i, fr in enumerate(free) if fr)
            L = self._factor(mask, free)
            p = self._chol_solve(L, res) if L is not None else None
            if p is None or not all(math.isfinite(v) for v in p) or (
                    math.sqrt(sum(v * v for v in p)) > 1e12 * (1 + math.sqrt(sum(v * v for v in lam)))):
                p = res  # gradient step when the free set is too small
            g = sum(a * b for a, b in zip(res, p, strict=True))
            step = 1.0
            while True:
                lam_new = [lk + step * pk for lk, pk in zip(lam, p, strict=True)]
                f_new = self._dual_obj(lam_new, y)
                if f_new <= f - 1e-4 * step * g or step < 1e-12:
                    break
                step *= 0.5
            if step < 1e-12:
                return mu, lam, it, False
            lam, f = lam_new, f_new
        mu = self._clip(self._t_of(lam))
        res = [yk - sum(a * b for a, b in zip(row, mu, strict=True)) for yk, row in zip(y, rows, strict=True)]
        return mu, lam, max_iter, math.sqrt(sum(v * v for v in res)) <= tol

    # --- saturation LP ---------------------------------------------------------------------------
    def _build_highs(self) -> object | None:
        """A persistent HiGHS model of the saturation LP (only the row bounds change per call)."""
        try:
            import highspy
            import scipy.sparse as sp
        except ImportError:  # pragma: no cover
            return None
        na, m = self.A.shape
        inf = highspy.kHighsInf
        lp = highspy.HighsLp()
        lp.num_col_ = m + 2 * na
        lp.num_row_ = na
        lp.col_cost_ = np.concatenate([np.zeros(m), self.weights, self.weights])
        lp.col_lower_ = np.concatenate([self.lo, np.zeros(2 * na)])
        lp.col_upper_ = np.concatenate([self.hi, np.full(2 * na, inf)])
        M = sp.csc_matrix(np.hstack([self.A, -np.eye(na), np.eye(na)]))
        lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
        lp.a_matrix_.start_ = M.indptr
        lp.a_matrix_.index_ = M.indices
        lp.a_matrix_.value_ = M.data
        lp.row_lower_ = np.zeros(na)
        lp.row_upper_ = np.zeros(na)
        h = _quiet_highs(highspy)
        h.setOptionValue("output_flag", False)
        h.passModel(lp)
        self._rows = np.arange(na, dtype=np.int32)
        self._ok_status = highspy.HighsModelStatus.kOptimal
        return h

    def _saturate_lp(self, wa: np.ndarray) -> np.ndarray:
        na, m = self.A.shape
        if self._highs is None and not self._highs_tried:
            self._highs_tried = True
            try:
                self._highs = self._build_highs()
            except (RuntimeError, ValueError, TypeError, AttributeError, OSError):  # pragma: no cover
                self._highs = None
        h = self._highs
        if h is not None:
            h.changeRowsBounds(na, self._rows, wa, wa)
            h.run()
            if h.getModelStatus() == self._ok_status:
                return np.clip(np.asarray(h.getSolution().col_value)[:m], self.lo, self.hi)
        c = np.concatenate([np.zeros(m), self.weights, self.weights])
        A_eq = np.hstack([self.A, -np.eye(na), np.eye(na)])
        bounds = [*zip(self.lo, self.hi, strict=True)] + [(0, None)] * (2 * na)
        res = linprog(c, A_eq=A_eq, b_eq=wa, bounds=bounds, method="highs")
        if res.status != 0:
            raise SolverError(f"saturation LP failed: {res.message}")
        return np.clip(res.x[:m], self.lo, self.hi)

    # --- public ----------------------------------------------------------------------------------
    def allocate(self, wrench: np.ndarray, warm_start: bool = True) -> AllocationResult:
        """Forces for the body ``wrench`` (6,) [N, N·m]: exact min-norm if feasible, else saturated.

        With ``compiled`` (the default) a feasible wrench costs one call of :func:`fast_function`; the
        Python-float Newton method (:meth:`_min_norm`) takes over when its full steps do not converge."""
        w = np.asarray(wrench, dtype=float).reshape(-1)
        if w.shape != (self.G.shape[0],):
            raise ValueError(f"wrench must have {self.G.shape[0]} components")
        if self.compiled:
            if self._fast is None:
                self._fast = tuple(_Buffered(f) for f in fast_functions(self))
            return self._allocate_fast(w, warm_start)
        wa = w if self._all_axes else w[self._ax]
        y = self.Q.T @ wa
        # off range(A) only by rounding when A has full row rank (then the check cannot fail)
        feasible = bool((self.Hz @ y <= self._bz_feas).all()) and (
            self._square or float(np.linalg.norm(wa - self.Q @ y)) <= 1e-9 * self.scale)
        mu, method, iters = None, "pinv", 0
        if feasible:
            lam0 = self.pinv_dual @ y
            t0 = self.Ar.T @ lam0
            if all(lo <= v <= hi for v, lo, hi in zip(t0.tolist(), self._lo_f, self._hi_f, strict=True)):
                mu, self._lam = t0, lam0.tolist()
            else:
                mu, method, iters = self._newton(y.tolist(), self._lam if warm_start else lam0.tolist())
        return self._finish(w, wa, feasible, mu, method, iters)

    def _allocate_fast(self, w: np.ndarray, warm_start: bool) -> AllocationResult:
        r, m = self._r, self.m
        check, newton = self._fast
        o = check(w)
        feasible = o[0] <= 0.0 and o[1] <= 1e-9 * self.scale
        mu, method, iters = None, "pinv", 0
        if feasible:
            y, lam0 = o[3:3 + r], o[3 + r:3 + 2 * r]
            if o[2] <= 0.0:  # the unconstrained min-norm forces are within the limits
                mu, self._lam = np.array(o[3 + 2 * r:]), lam0
            else:
                method = "newton"
                start = self._lam if warm_start else lam0
                o = newton(y, start)
                tol, i = self.tol * self.scale, 0
                for k in range(FAST_NEWTON_STEPS + 1):
                    if o[i] <= tol:
                        mu, self._lam, iters = np.array(o[i + 1 + r:i + 1 + r + m]), o[i + 1:i + 1 + r], k
                        break
                    i += 1 + r + m
                if mu is None:  # full Newton steps did not converge: the line-searched method
                    mu, method, iters = self._newton(y, start)
        return self._finish(w, w if self._all_axes else w[self._ax], feasible, mu, method, iters)

    def _newton(self, y: list[float], lam0: list[float]) -> tuple[np.ndarray | None, str, int]:
        mu_f, lam, iters, ok = self._min_norm(y, lam0)
        if not ok:
            return None, "newton", iters
        self._lam = lam
        return np.array(mu_f), "newton", iters

    def _finish(self, w: np.ndarray, wa: np.ndarray, feasible: bool, mu: np.ndarray | None, method: str,
                iters: int) -> AllocationResult:
        """The saturated case if ``mu`` is None; the result."""
        if mu is None:
            mu_lp = self._saturate_lp(wa)
            y_ach = self.Ar @ mu_lp
            lam0 = self.pinv_dual @ y_ach
            mu_f, lam, iters, ok = self._min_norm(y_ach.tolist(), lam0.tolist())
            mu, method = np.array(mu_f), "lp"
            if not ok:
                mu, method = mu_lp, "lp-raw"
        achieved = self.G @ mu
        err = np.zeros(w.shape[0])
        err[self._ax] = achieved[self._ax] - wa
        saturated = not feasible and bool(np.linalg.norm(err) > 1e-9 * self.scale)
        return AllocationResult(mu, achieved, w, err, saturated, method, iters)


#: full Newton steps unrolled in the compiled fast path (a slowly varying command converges in one)
FAST_NEWTON_STEPS = 3

_FAST_CACHE: dict[bytes, tuple[ca.Function, ca.Function]] = {}


def fast_functions(al: ThrusterAllocator, steps: int = FAST_NEWTON_STEPS) -> tuple[ca.Function, ca.Function]:
    """What :meth:`ThrusterAllocator.allocate` needs for a feasible wrench as two CasADi expressions (evaluated by
    the VM through a buffer, a few µs each), each returning one packed column:

    * ``alloc_check`` (w (6)) -> ``[margin, perp, viol, y (r), λ₀ (r), t₀ (m)]``: ``margin = max(H_z y − b_z − tol)``
      (feasible iff ≤ 0 and ``perp`` ≤ tol), ``λ₀, t₀ = Arᵀλ₀`` the unconstrained min-norm solution and ``viol``
      its worst bound violation (≤ 0: within the limits, the answer);
    * ``alloc_newton`` (y (r), λ_warm (r)) -> ``[‖res_k‖, λ_k (r), μ_k (m)]`` for k = 0..steps: the iterates of
      ``steps`` *full* semismooth Newton steps from ``λ_warm`` (``λ_{k+1} = λ_k + (A_F A_Fᵀ + εI)⁻¹ res_k``, F
      the free thrusters of λ_k, ``μ_k = clip(Arᵀλ_k)``, ``res_k = y − Ar μ_k``). The caller takes the first
      iterate with ``‖res_k‖ ≤ tol``: the iterate the line-searched Newton method of
      :meth:`ThrusterAllocator._min_norm` returns whenever it takes full steps; it falls back to that method
      otherwise.

    Cached per allocation problem (G, limits, axes)."""
    key = b"|".join([al.G.tobytes(), al.lo.tobytes(), al.hi.tobytes(), al._ax.tobytes(), str(steps).encode()])
    fns = _FAST_CACHE.get(key)
    if fns is not None:
        return fns
    r = al._r
    lo, hi = ca.DM(al.lo), ca.DM(al.hi)
    ArT, Ar = ca.DM(al.Ar.T), ca.DM(al.Ar)
    w = ca.SX.sym("w", al.G.shape[0])
    wa = w[list(al.axes)]
    y = ca.mtimes(ca.DM(al.Q.T), wa)
    perp = ca.SX(0.0) if al._square else ca.norm_2(wa - ca.mtimes(ca.DM(al.Q), y))
    margin = ca.mmax(ca.mtimes(ca.DM(al.Hz), y) - ca.DM(al._bz_feas))
    lam0 = ca.mtimes(ca.DM(al.pinv_dual), y)
    t0 = ca.mtimes(ArT, lam0)
    viol = ca.fmax(ca.mmax(lo - t0), ca.mmax(t0 - hi))
    check = ca.Function("alloc_check", [w], [ca.vertcat(margin, perp, viol, y, lam0, t0)])
    ys, lam_warm = ca.SX.sym("y", r), ca.SX.sym("lam", r)
    eps = 1e-14 * ca.DM.eye(r)
    lam, outs = lam_warm, []
    for k in range(steps + 1):
        t = ca.mtimes(ArT, lam)
        mu = ca.fmin(ca.fmax(t, lo), hi)
        res = ys - ca.mtimes(Ar, mu)
        outs += [ca.norm_2(res), lam, mu]
        if k < steps:
            free = (t > lo) * (t < hi)
            H = ca.mtimes([Ar, ca.diag(free), ArT]) + eps
            lam = lam + ca.solve(H, res)
    newton = ca.Function("alloc_newton", [ys, lam_warm], [ca.vertcat(*outs)])
    return _FAST_CACHE.setdefault(key, (check, newton))


class _Buffered:
    """A one-output CasADi function behind a buffer: ``(*vectors) ->`` its output as a list of floats."""

    def __init__(self, fn: ca.Function) -> None:
        self._ins = [np.zeros(fn.size1_in(i)) for i in range(fn.n_in())]
        self._out = np.zeros(fn.size1_out(0))
        buf, self._trigger = fn.buffer()
        for i, a in enumerate(self._ins):
            buf.set_arg(i, memoryview(a))
        buf.set_res(0, memoryview(self._out))
        self._buf = buf

    def __call__(self, *args: object) -> list[float]:
        for a, v in zip(self._ins, args, strict=True):
            a[:] = v
        self._trigger()
        return self._out.tolist()


def _quiet_highs(highspy: object) -> object:
    """``highspy.Highs()`` without its start-up banner on stdout (printed by the C++ library)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        with open(os.devnull, "w") as devnull:
            os.dup2(devnull.fileno(), 1)
            h = highspy.Highs()
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    return h


def allocate(platform: Platform, wrench: np.ndarray) -> AllocationResult:
    """One-off allocation for ``platform`` (builds a :class:`ThrusterAllocator`; reuse one in loops)."""
    return ThrusterAllocator.from_platform(platform).allocate(wrench)
