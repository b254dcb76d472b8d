"""Thruster allocation: body wrench → per-thruster forces within their limits.

Problem, for the allocation matrix G (6×m, wrench [F_B (N); τ_B (N·m)] = G μ) and limits
``μ_min ≤ μ ≤ μ_max`` [N]:

* **feasible wrench** (w in the thruster zonotope ``{G μ}``): the *minimum-norm* forces
  ``argmin ½‖μ‖² s.t. G μ = w, μ_min ≤ μ ≤ μ_max``, met exactly (to rounding). The 2-norm spreads the
  effort and is unique; for one-directional thrusters it also never fires opposing pairs needlessly.
* **infeasible wrench**: saturation. First the achievable wrench nearest to w in the weighted L1 norm
  ``min Σ_j W_j |(G μ − w)_j|`` (LP, HiGHS), then the minimum-norm forces producing that wrench.
  ``saturated = True`` and ``achieved = G μ`` are reported.

Speed (plant loops at 20–100 Hz): the min-norm QP is solved through its dual,
``μ(λ) = clip(Gᵀλ, μ_min, μ_max)``, ``G μ(λ) = w``, by a semismooth Newton method (finite termination on this
piecewise-linear equation). The fast path (default) tries, in one compiled CasADi call (:func:`step_function`,
≈ 2000 VM instructions for the CubeSat's 24 thrusters), the unconstrained min-norm forces and one *full* Newton
step from the previous call's λ with the inverse Newton matrix ``(A_F A_Fᵀ + εI)⁻¹`` of that λ's free set F,
computed once per free set and kept: the dual equation is linear while the free set stays the same, so for a
slowly varying command that step is exact and the answer (in a closed loop, nearly every call: the CubeSat's
one-directional thrusters make the unconstrained solution infeasible, so every call is a Newton call). More full
steps in NumPy if the free set changed, the line-searched Python-float method (:meth:`ThrusterAllocator._min_norm`)
if they do not converge. A converged iterate proves the wrench feasible (``G μ = w`` to 1e-12 of the scale with μ
within the limits), so the feasibility test — a matrix–vector product with the precomputed exact H-representation
of the wrench zonotope — runs only when the steps fail; an infeasible wrench goes to the saturation LP, a
persistent, warm-started HiGHS model (≈ 0.1 ms; falls back to ``scipy.optimize.linprog``). Typical cost: one
compiled call and a few NumPy operations, ≈ 60–75 µs per call for the CubeSat on a loaded 2-core machine (the
previous fast path, two compiled calls with three unrolled Newton steps: 160–190 µs); 2–4× that inside a closed
loop, whose NMPC evicts the caches between the calls (docs/validation.md, "Speed of the Basilisk run").

Planar platforms control (Fx, Fy, τz) only: the other components of the requested wrench are ignored
(reacted by the air bearings) and do not count as saturation; ``achieved`` is still the full G μ.
"""

from __future__ import annotations

import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from operator import mul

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
        fast: bool = True,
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
        self.fast = fast  # the fast path (_allocate_fast); False: the Python-float method throughout
        self._QT = np.ascontiguousarray(self.Q.T)
        self._ArT = np.ascontiguousarray(self.Ar.T)
        self._P0 = self._ArT @ self.pinv_dual  # y -> the unconstrained min-norm forces
        self._inv: dict[int, np.ndarray | None] = {}  # free set (bit mask) -> (A_F A_Fᵀ + εI)⁻¹ (_full_steps)
        self._key: int | None = None  # the free set of the warm start λ (self._lam), if known
        # the compiled first step (step_function); its free-set keys are exact in a double up to 53 thrusters
        self._step = _Buffered(step_function(self)) if fast and self.m <= 53 else None

    @classmethod
    def from_platform(cls, platform: Platform, weights: Sequence[float] | None = None,
                      fast: bool = True) -> ThrusterAllocator:
        """Allocator for a :class:`~spaceval.platforms.Platform` (planar: axes Fx, Fy, τz)."""
        t = platform.thrusters
        return cls(platform.G, t.min, t.max, axes=platform.wrench_axes, weights=weights, fast=fast)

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
        l0 = lam[0]
        t = [a * l0 for a in rows[0]]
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
        return s - sum(map(mul, lam, y))  # (sum over map: the same additions in the same order as over a generator)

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
            res = [yk - sum(map(mul, row, mu)) for yk, row in zip(y, rows, strict=True)]
            if math.sqrt(sum(map(mul, res, res))) <= tol:
                return mu, lam, it, True
            free = [lo_i < ti < hi_i for ti, lo_i, hi_i in zip(t, lo, hi, strict=True)]
            mask = sum(1 << i for i, fr in enumerate(free) if fr)
            L = self._factor(mask, free)
            p = self._chol_solve(L, res) if L is not None else None
            if p is None or not all(map(math.isfinite, p)) or (
                    math.sqrt(sum(map(mul, p, p))) > 1e12 * (1 + math.sqrt(sum(map(mul, lam, lam))))):
                p = res  # gradient step when the free set is too small
            g = sum(map(mul, res, p))
            step = 1.0
            lam_new = [lk + pk for lk, pk in zip(lam, p, strict=True)]  # (lk + 1.0 * pk: the same number)
            f_new = self._dual_obj(lam_new, y)
            if not f_new <= f - 1e-4 * g:  # backtrack: the halved steps at once (_backtrack)
                step, lam_new, f_new = self._backtrack(lam, p, y, f, g)
            if step < 1e-12:
                return mu, lam, it, False
            lam, f = lam_new, f_new
        mu = self._clip(self._t_of(lam))
        res = [yk - sum(map(mul, row, mu)) for yk, row in zip(y, rows, strict=True)]
        return mu, lam, max_iter, math.sqrt(sum(map(mul, res, res))) <= tol

    def _backtrack(self, lam: list[float], p: list[float], y: list[float], f: float, g: float
                   ) -> tuple[float, list[float], float]:
        """The Armijo backtracking of :meth:`_min_norm` after the full step failed: the first of the steps
        ``2⁻¹, 2⁻², …`` with ``ψ(λ + step·p) ≤ f − 1e-4·step·g``, else the first below 1e-12 (2⁻⁴⁰) -> (step,
        λ + step·p, ψ there). All 40 steps are evaluated at once in NumPy with the scalar loop's operations in its
        order (elementwise IEEE products and sums, the sums over thrusters and axes accumulated one term at a time
        as Python's ``sum`` does), so the result is the loop's bit for bit (tested) — near the boundary of the
        thrusters' reach, where the saturation's polish lands, the scalar loop took ≈ 25 evaluations per iteration
        for 60 iterations."""
        steps = _HALVINGS
        lam_k = [lk + steps * pk for lk, pk in zip(lam, p, strict=True)]  # (40,) each
        Ar = self.Ar
        t = lam_k[0][:, None] * Ar[0]  # (40, m): t_i = Σ_k a_ki λ_k, summed over k in order
        for k in range(1, self._r):
            t = t + lam_k[k][:, None] * Ar[k]
        mu = np.minimum(np.maximum(t, self.lo), self.hi)
        s = np.cumsum(t * mu - 0.5 * mu * mu, axis=1)[:, -1]  # a running sum over the thrusters (not pairwise)
        dot = lam_k[0] * y[0]  # sum(): 0 + a₀ = a₀ exactly
        for k in range(1, self._r):
            dot = dot + lam_k[k] * y[k]
        f_k = s - dot
        ok = (f_k <= f - 1e-4 * steps * g) | (steps < 1e-12)
        j = int(np.argmax(ok))
        return float(steps[j]), [float(v[j]) for v in lam_k], float(f_k[j])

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

        With ``fast`` (the default) through :meth:`_allocate_fast` (one compiled call with the first full Newton
        step from the warm start, further full steps in NumPy, the Newton matrices' inverses kept per free set);
        the Python-float, line-searched Newton method (:meth:`_min_norm`) takes over when the full steps do not
        converge, and is the whole method without ``fast``."""
        w = np.asarray(wrench, dtype=float).reshape(-1)
        if w.shape != (self.G.shape[0],):
            raise ValueError(f"wrench must have {self.G.shape[0]} components")
        if self.fast:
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
        """The fast path of :meth:`allocate`: the unconstrained min-norm forces if they are within the limits, else
        full semismooth Newton steps from the warm start (:meth:`_full_steps`) — the first one, from the previous
        call's λ, in the same compiled call (:func:`step_function`) as the unconstrained solution; the feasibility
        check (the zonotope's facets) only when the steps do not converge: a converged iterate is itself the proof
        that the wrench is feasible (``Ar μ = y`` to 1e-12 of the scale, μ within the limits)."""
        wa = w if self._all_axes else w[self._ax]
        key = self._key if warm_start and self._step is not None else None
        M = self._inverse_of(key) if key is not None else None
        if M is None:  # a cold start, or no Newton matrix on the warm start's free set
            return self._allocate_numpy(w, wa, warm_start)
        r, m = self._r, self.m
        o = self._step(w, self._lam, M)
        if o[1] > 1e-9 * self.scale:  # off the thrusters' range: saturate
            return self._finish(w, wa, False, None, "pinv", 0)
        i = 5  # o = [viol, perp, ‖res0‖, ‖res1‖, key(t0), key(t1), y, λ_p, t0, λ1, μ1]
        if o[0] <= 0.0:  # the unconstrained min-norm forces t0 are within the limits
            self._lam, self._key = np.array(o[i + 1 + r:i + 1 + 2 * r]), int(o[4])
            return self._finish(w, wa, True, np.array(o[i + 1 + 2 * r:i + 1 + 2 * r + m]), "pinv", 0)
        tol = self.tol * self.scale
        if o[2] <= tol:  # the warm start solves it already
            return self._finish(w, wa, True, np.minimum(np.maximum(self._ArT @ self._lam, self.lo), self.hi),
                                "newton", 0)
        j = i + 1 + 2 * r + m
        lam1 = np.array(o[j:j + r])
        if o[3] <= tol:
            self._lam, self._key = lam1, int(o[5])
            return self._finish(w, wa, True, np.array(o[j + r:j + r + m]), "newton", 1)
        y = np.array(o[i + 1:i + 1 + r])
        lam0 = np.asarray(self._lam)
        mu, iters = self._full_steps(y, lam1, FAST_NEWTON_STEPS - 1)
        return self._after_steps(w, wa, y, lam0, mu, iters + 1)

    def _allocate_numpy(self, w: np.ndarray, wa: np.ndarray, warm_start: bool) -> AllocationResult:
        """:meth:`_allocate_fast` in NumPy alone (a cold start, a warm start whose free set has no Newton matrix)."""
        y = self._QT @ wa
        if not self._square and float(np.linalg.norm(wa - self.Q @ y)) > 1e-9 * self.scale:
            return self._finish(w, wa, False, None, "pinv", 0)  # off the thrusters' range: saturate
        t0 = self._P0 @ y  # the unconstrained min-norm forces Arᵀ (Ar Arᵀ)⁻¹ y
        if (t0 - self.lo).min() >= 0.0 and (self.hi - t0).min() >= 0.0:
            self._lam, self._key = self.pinv_dual @ y, self._key_of(t0)
            return self._finish(w, wa, True, t0, "pinv", 0)
        lam = np.asarray(self._lam, dtype=float) if warm_start else self.pinv_dual @ y
        mu, iters = self._full_steps(y, lam, FAST_NEWTON_STEPS)
        return self._after_steps(w, wa, y, lam, mu, iters)

    def _after_steps(self, w: np.ndarray, wa: np.ndarray, y: np.ndarray, lam0: np.ndarray, mu: np.ndarray | None,
                     iters: int) -> AllocationResult:
        if mu is not None:
            return self._finish(w, wa, True, mu, "newton", iters)
        feasible = bool((self.Hz @ y <= self._bz_feas).all())
        if feasible:  # full steps did not converge: the line-searched method from the same start
            mu, method, iters = self._newton(y.tolist(), lam0.tolist())
        else:
            mu, method, iters = None, "pinv", 0
        return self._finish(w, wa, feasible, mu, method, iters)

    def _key_of(self, t: np.ndarray) -> int:
        """The free set of ``t = Arᵀλ`` (thrusters strictly inside their limits) as the bit mask ``Σ 2^i``; its
        Newton matrix's inverse is computed and kept on the way (see :meth:`_full_steps`)."""
        free = (t > self.lo) & (t < self.hi)
        key = int.from_bytes(np.packbits(free, bitorder="little").tobytes(), "little")
        if key not in self._inv and len(self._inv) < 4096:
            self._inv[key] = self._inverse(free)
        return key

    def _inverse_of(self, key: int) -> np.ndarray | None:
        """The kept inverse Newton matrix of the free set ``key`` (bit mask), computed now if it is not kept yet."""
        M = self._inv.get(key, _MISSING)
        if M is _MISSING:
            M = self._inverse(np.array([(key >> i) & 1 for i in range(self.m)], dtype=bool))
            if len(self._inv) < 4096:
                self._inv[key] = M
        return M

    def _full_steps(self, y: np.ndarray, lam: np.ndarray, steps: int) -> tuple[np.ndarray | None, int]:
        """Up to ``steps`` *full* semismooth Newton steps on the dual from ``lam``:
        ``λ_{k+1} = λ_k + (A_F A_Fᵀ + εI)⁻¹ res_k`` with ``μ_k = clip(Arᵀλ_k)``, ``res_k = y − Ar μ_k`` and F the
        thrusters strictly inside their limits at ``Arᵀλ_k`` — the steps that the line-searched method
        (:meth:`_min_norm`) takes whenever a full step decreases the dual objective enough. Returns the first
        iterate with ``‖res_k‖ ≤ tol`` and its k (its λ and free set kept as the next call's warm start), or
        ``(None, steps)``.

        ``(A_F A_Fᵀ + εI)⁻¹`` is computed once per free set and kept (a closed loop's free sets repeat: a slowly
        varying command stays on one, so the step from the previous command's λ is exact — the dual equation is
        linear there — and one step converges)."""
        lo, hi, Ar, ArT, inv = self.lo, self.hi, self.Ar, self._ArT, self._inv
        tol2 = (self.tol * self.scale) ** 2
        for k in range(steps + 1):
            t = ArT @ lam
            mu = np.minimum(np.maximum(t, lo), hi)
            res = y - Ar @ mu
            key = self._key_of(t)
            if res @ res <= tol2:
                self._lam, self._key = lam, key
                return mu, k
            M = inv.get(key)
            if k == steps or M is None:
                break
            lam = lam + M @ res
        return None, steps

    def _inverse(self, free: np.ndarray) -> np.ndarray | None:
        """``(A_F A_Fᵀ + 1e-14 I)⁻¹`` for the free set ``free`` (bool (m,)), or None if that matrix is not
        numerically positive definite (too few free thrusters: the line-searched method's gradient step)."""
        Af = self.Ar[:, free]
        H = Af @ Af.T + 1e-14 * np.eye(self._r)
        try:
            L = np.linalg.cholesky(H)
        except np.linalg.LinAlgError:
            return None
        Li = np.linalg.inv(L)
        M = Li.T @ Li
        return M if np.all(np.isfinite(M)) else None

    def _newton(self, y: list[float], lam0: list[float]) -> tuple[np.ndarray | None, str, int]:
        mu_f, lam, iters, ok = self._min_norm(y, lam0)
        if not ok:
            return None, "newton", iters
        self._lam, self._key = lam, None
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
        if self._all_axes:
            err = achieved - wa
        else:
            err = np.zeros(w.shape[0])
            err[self._ax] = achieved[self._ax] - wa
        saturated = not feasible and bool(np.linalg.norm(err) > 1e-9 * self.scale)
        return AllocationResult(mu, achieved, w, err, saturated, method, iters)


#: full Newton steps of the fast path before the line-searched method takes over (a slowly varying command
#: converges in one)
FAST_NEWTON_STEPS = 3
#: the backtracking's steps after the full one: 2⁻¹ … 2⁻⁴⁰ (the first below 1e-12 ends it)
_HALVINGS = 0.5 ** np.arange(1, 41)

_STEP_CACHE: dict[bytes, ca.Function] = {}
_MISSING = object()


def step_function(al: ThrusterAllocator) -> ca.Function:
    """The fast path's one compiled call (:meth:`ThrusterAllocator._allocate_fast`), evaluated by CasADi's VM
    through a buffer: ``alloc_step(w (6), λ (r), M (r×r)) -> [viol, perp, ‖res₀‖, ‖res₁‖, key(t₀), key(t₁),
    y (r), λ_p (r), t₀ (m), λ₁ (r), μ₁ (m)]`` with ``y = Qᵀ w_axes``, ``perp`` its distance from range(A) (0 for
    a full-rank A), ``λ_p = (Ar Arᵀ)⁻¹ y`` and ``t₀ = Arᵀ λ_p`` the unconstrained min-norm forces and ``viol`` their
    worst bound violation (≤ 0: within the limits, the answer); then one full semismooth Newton step from ``λ``
    with ``M = (A_F A_Fᵀ + εI)⁻¹`` of λ's free set F: ``res₀ = y − Ar clip(Arᵀλ)``, ``λ₁ = λ + M res₀``,
    ``μ₁ = clip(Arᵀλ₁)``, ``res₁ = y − Ar μ₁``. ``key(t) = Σ_{lo_i < t_i < hi_i} 2^i`` (the free set of the forces
    ``t``, exact in a double for up to 53 thrusters). Cached per allocation problem (G, limits, axes)."""
    key = b"|".join([al.G.tobytes(), al.lo.tobytes(), al.hi.tobytes(), al._ax.tobytes()])
    fn = _STEP_CACHE.get(key)
    if fn is not None:
        return fn
    r, m = al._r, al.m
    lo, hi = ca.DM(al.lo), ca.DM(al.hi)
    ArT, Ar = ca.DM(al.Ar.T), ca.DM(al.Ar)
    bits = ca.DM([2.0 ** i for i in range(m)])
    w, lam, M = ca.SX.sym("w", al.G.shape[0]), ca.SX.sym("lam", r), ca.SX.sym("M", r, r)
    wa = w[list(al.axes)]
    y = ca.mtimes(ca.DM(al.Q.T), wa)
    perp = ca.SX(0.0) if al._square else ca.norm_2(wa - ca.mtimes(ca.DM(al.Q), y))
    lam_p = ca.mtimes(ca.DM(al.pinv_dual), y)
    t0 = ca.mtimes(ArT, lam_p)
    viol = ca.fmax(ca.mmax(lo - t0), ca.mmax(t0 - hi))

    def key_of(t: ca.SX) -> ca.SX:
        return ca.dot(bits, (t > lo) * (t < hi))

    res0 = y - ca.mtimes(Ar, ca.fmin(ca.fmax(ca.mtimes(ArT, lam), lo), hi))
    lam1 = lam + ca.mtimes(M, res0)
    t1 = ca.mtimes(ArT, lam1)
    mu1 = ca.fmin(ca.fmax(t1, lo), hi)
    res1 = y - ca.mtimes(Ar, mu1)
    out = ca.vertcat(viol, perp, ca.norm_2(res0), ca.norm_2(res1), key_of(t0), key_of(t1), y, lam_p, t0, lam1, mu1)
    fn = ca.Function("alloc_step", [w, lam, M], [out], {"cse": True})
    return _STEP_CACHE.setdefault(key, fn)


class _Buffered:
    """A one-output CasADi function behind a buffer: ``(*arguments) ->`` its output as a list of floats. A matrix
    argument is an (n2, n1) C-ordered array of the (n1 × n2) CasADi matrix (its transpose: CasADi stores by
    columns), so a symmetric matrix goes in as it is."""

    def __init__(self, fn: ca.Function) -> None:
        self._ins = [np.zeros(fn.size1_in(i)) if fn.size2_in(i) == 1 else np.zeros((fn.size2_in(i), fn.size1_in(i)))
                     for i in range(fn.n_in())]
        self._out = np.zeros(fn.size1_out(0))
        buf, self._trigger = fn.buffer()
        for i, a in enumerate(self._ins):
            buf.set_arg(i, memoryview(a.reshape(-1)))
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
