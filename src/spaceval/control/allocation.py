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
(finite termination on this piecewise-linear equation; warm-started from the previous call). Typical
cost: tens of µs for feasible wrenches; the saturated case solves a persistent, warm-started HiGHS LP
(≈ 0.1 ms; falls back to ``scipy.optimize.linprog``).

Planar platforms control (Fx, Fy, τz) only: the other components of the requested wrench are ignored
(reacted by the air bearings) and do not count as saturation; ``achieved`` is still the full G μ.
"""

from __future__ import annotations

import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass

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
        self._lam = np.zeros(r)
        self._highs: object | None = None
        self._highs_tried = False

    @classmethod
    def from_platform(cls, platform: Platform, weights: Sequence[float] | None = None) -> ThrusterAllocator:
        """Allocator for a :class:`~spaceval.platforms.Platform` (planar: axes Fx, Fy, τz)."""
        t = platform.thrusters
        return cls(platform.G, t.min, t.max, axes=platform.wrench_axes, weights=weights)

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

    # --- min-norm QP via the dual ---------------------------------------------------------------
    def _dual_obj(self, lam: np.ndarray, y: np.ndarray) -> float:
        t = self.Ar.T @ lam
        mu = np.clip(t, self.lo, self.hi)
        # ψ(t) = max_{μ∈[lo,hi]} tμ − μ²/2 = tμ* − μ*²/2 with μ* = clip(t)
        return float(np.sum(t * mu - 0.5 * mu * mu) - lam @ y)

    def _min_norm(self, y: np.ndarray, lam0: np.ndarray, max_iter: int = 60) -> tuple[np.ndarray, np.ndarray, int, bool]:
        Ar, lo, hi = self.Ar, self.lo, self.hi
        lam = lam0.copy()
        tol = self.tol * self.scale
        r = Ar.shape[0]
        f = self._dual_obj(lam, y)
        for it in range(max_iter):
            t = Ar.T @ lam
            mu = np.clip(t, lo, hi)
            res = y - Ar @ mu  # = −∇f
            if np.linalg.norm(res) <= tol:
                return mu, lam, it, True
            free = (t > lo) & (t < hi)
            Af = Ar[:, free]
            Hm = Af @ Af.T
            try:
                p = np.linalg.solve(Hm + 1e-14 * np.eye(r), res)
            except np.linalg.LinAlgError:
                p = np.linalg.lstsq(Hm + 1e-10 * np.eye(r), res, rcond=None)[0]
            if not np.all(np.isfinite(p)) or np.linalg.norm(p) > 1e12 * (1 + np.linalg.norm(lam)):
                p = res  # gradient step when the free set is too small
            g = float(res @ p)
            step = 1.0
            while True:
                lam_new = lam + step * p
                f_new = self._dual_obj(lam_new, y)
                if f_new <= f - 1e-4 * step * g or step < 1e-12:
                    break
                step *= 0.5
            if step < 1e-12:
                return mu, lam, it, False
            lam, f = lam_new, f_new
        mu = np.clip(Ar.T @ lam, lo, hi)
        return mu, lam, max_iter, bool(np.linalg.norm(y - Ar @ mu) <= tol)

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
        """Forces for the body ``wrench`` (6,) [N, N·m]: exact min-norm if feasible, else saturated."""
        w = np.asarray(wrench, dtype=float).reshape(-1)
        if w.shape != (self.G.shape[0],):
            raise ValueError(f"wrench must have {self.G.shape[0]} components")
        wa, y, perp = self._split(w)
        feasible = self._feasible_y(y, perp, 1e-9)
        method, iters = "pinv", 0
        mu = None
        if feasible:
            lam0 = self.pinv_dual @ y
            t0 = self.Ar.T @ lam0
            if np.all(t0 >= self.lo) and np.all(t0 <= self.hi):
                mu, lam = t0, lam0
            else:
                start = self._lam if warm_start else lam0
                mu, lam, iters, ok = self._min_norm(y, start)
                method = "newton"
                if not ok:
                    mu = None
            if mu is not None:
                self._lam = lam
        if mu is None:
            mu_lp = self._saturate_lp(wa)
            y_ach = self.Ar @ mu_lp
            lam0 = self.pinv_dual @ y_ach
            mu, lam, iters, ok = self._min_norm(y_ach, lam0)
            method = "lp"
            if not ok:
                mu, method = mu_lp, "lp-raw"
        achieved = self.G @ mu
        err = np.zeros_like(w)
        err[list(self.axes)] = achieved[list(self.axes)] - wa
        saturated = not feasible and bool(np.linalg.norm(err) > 1e-9 * self.scale)
        return AllocationResult(mu, achieved, w, err, saturated, method, iters)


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
