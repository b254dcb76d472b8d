"""H-polytopes ``{x : H x ≤ b}``, boxes, inscribed balls and Chebyshev centres.

Units are those of the vectors the polytope lives in (N for forces, N·m for torques).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog

from spaceval.errors import SolverError


@dataclass(frozen=True)
class Polytope:
    """``{x ∈ R^d : H x ≤ b}`` with ``H`` (k×d) and ``b`` (k,)."""

    H: np.ndarray
    b: np.ndarray

    def __post_init__(self) -> None:
        H = np.atleast_2d(np.asarray(self.H, dtype=float))
        b = np.asarray(self.b, dtype=float).reshape(-1)
        if H.shape[0] != b.shape[0]:
            raise ValueError(f"H has {H.shape[0]} rows but b has {b.shape[0]} entries")
        object.__setattr__(self, "H", H)
        object.__setattr__(self, "b", b)

    @property
    def dim(self) -> int:
        """Dimension d of the ambient space."""
        return int(self.H.shape[1])

    @property
    def n_facets(self) -> int:
        """Number of inequalities (rows of H)."""
        return int(self.H.shape[0])

    def contains(self, x: np.ndarray, tol: float = 1e-9) -> np.ndarray | bool:
        """Whether the point(s) ``x`` ((d,) or (N, d)) satisfy ``H x ≤ b + tol``."""
        x = np.asarray(x, dtype=float)
        viol = x @ self.H.T - self.b
        return bool(np.all(viol <= tol)) if x.ndim == 1 else np.all(viol <= tol, axis=-1)

    def slack(self, x: np.ndarray) -> np.ndarray:
        """``b − H x`` (≥ 0 inside)."""
        return self.b - np.asarray(x, dtype=float) @ self.H.T

    def normalized(self) -> Polytope:
        """The same set with unit-norm rows of H (zero rows dropped)."""
        n = np.linalg.norm(self.H, axis=1)
        keep = n > 0
        return Polytope(self.H[keep] / n[keep, None], self.b[keep] / n[keep])

    def as_dict(self) -> dict[str, list]:
        """``{"H": [[...]], "b": [...]}`` (plain lists, for JSON)."""
        return {"H": self.H.tolist(), "b": self.b.tolist()}


def box_to_hrep(lower: Sequence[float] | np.ndarray, upper: Sequence[float] | np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """H-representation of the box ``lower ≤ x ≤ upper``: ``H = [I; −I]``, ``b = [upper; −lower]``."""
    lo = np.asarray(lower, dtype=float).reshape(-1)
    hi = np.asarray(upper, dtype=float).reshape(-1)
    if lo.shape != hi.shape:
        raise ValueError("lower and upper must have the same length")
    if np.any(lo > hi):
        raise ValueError("box has lower > upper")
    n = lo.size
    I = np.eye(n)
    return np.vstack([I, -I]), np.concatenate([hi, -lo])


def box_polytope(lower: Sequence[float] | np.ndarray, upper: Sequence[float] | np.ndarray) -> Polytope:
    """The box ``(lower, upper)`` as a :class:`Polytope`."""
    return Polytope(*box_to_hrep(lower, upper))


def inscribed_radius(H: np.ndarray, b: np.ndarray, center: np.ndarray | None = None) -> float:
    """Radius of the largest ball about ``center`` (default: the origin) inside ``{x : Hx ≤ b}``.

    ``min_i (b_i − h_iᵀ c) / ‖h_i‖`` (negative if ``center`` lies outside). Zero rows are ignored.
    """
    H = np.atleast_2d(np.asarray(H, dtype=float))
    b = np.asarray(b, dtype=float)
    c = np.zeros(H.shape[1]) if center is None else np.asarray(center, dtype=float)
    n = np.linalg.norm(H, axis=1)
    keep = n > 0
    if not np.any(keep):
        return float("inf")
    return float(np.min((b[keep] - H[keep] @ c) / n[keep]))


def chebyshev_center(H: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, float]:
    """Centre and radius of the largest ball inside ``{x : Hx ≤ b}`` (LP, HiGHS).

    maximise r s.t. ``h_iᵀ c + r ‖h_i‖ ≤ b_i``, r ≥ 0. Raises :class:`SolverError` if the LP fails
    (empty or unbounded polytope).
    """
    H = np.atleast_2d(np.asarray(H, dtype=float))
    b = np.asarray(b, dtype=float)
    d = H.shape[1]
    n = np.linalg.norm(H, axis=1)
    A = np.hstack([H, n[:, None]])
    cost = np.zeros(d + 1)
    cost[-1] = -1.0
    bounds = [(None, None)] * d + [(0, None)]
    res = linprog(cost, A_ub=A, b_ub=b, bounds=bounds, method="highs")
    if res.status != 0:
        raise SolverError(f"Chebyshev centre LP failed: {res.message}")
    return res.x[:d], float(res.x[-1])
