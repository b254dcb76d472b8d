"""Zonotopes ``Z = {c + Σ_i ξ_i g_i : |ξ_i| ≤ 1}`` and their exact H-representation.

Facet enumeration (no vertices): for a full-dimensional zonotope in R^d every facet normal is orthogonal
to d−1 linearly independent generators, and every hyperplane spanned by d−1 generators carries exactly
two facets (±n). So we (1) drop zero generators and merge parallel ones (a sum of collinear segments is
one segment), (2) take the normal of every (d−1)-subset of the merged generators (d = 2: the
perpendicular, d = 3: the cross product, general d: signed (d−1)-minors), (3) drop dependent subsets and
de-duplicate parallel normals, (4) put both ±n with ``b = h(n) = nᵀc + Σ_i |nᵀg_i|`` (support function).
The cost is C(k, d−1) small determinants for k merged generators, not 2^k vertices.

Lower-dimensional zonotopes (generators spanning r < d dimensions) are handled in their affine hull:
the facets are computed in an orthonormal basis of the span and the orthogonal complement becomes
equality constraints (each as two opposite inequalities).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from spaceval.geometry.polytope import Polytope

MAX_SUBSETS = 5_000_000


@dataclass(frozen=True)
class Zonotope:
    """Centre ``center`` (d,) and generator matrix ``generators`` (d×k, columns = half-segments)."""

    center: np.ndarray
    generators: np.ndarray

    def __post_init__(self) -> None:
        c = np.asarray(self.center, dtype=float).reshape(-1)
        Gz = np.asarray(self.generators, dtype=float).reshape(c.size, -1)
        object.__setattr__(self, "center", c)
        object.__setattr__(self, "generators", Gz)

    @classmethod
    def from_box_image(cls, A: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> Zonotope:
        """Image ``{A μ : lower ≤ μ ≤ upper}`` of a box under the linear map A (d×m)."""
        A = np.atleast_2d(np.asarray(A, dtype=float))
        lo = np.asarray(lower, dtype=float)
        hi = np.asarray(upper, dtype=float)
        return cls(A @ (0.5 * (lo + hi)), A * (0.5 * (hi - lo))[None, :])

    @property
    def dim(self) -> int:
        """Ambient dimension d."""
        return int(self.center.size)

    def support(self, n: np.ndarray) -> np.ndarray | float:
        """Support function ``h(n) = nᵀc + Σ_i |nᵀ g_i|`` for one direction (d,) or many (N, d)."""
        n = np.asarray(n, dtype=float)
        val = n @ self.center + np.abs(n @ self.generators).sum(axis=-1)
        return float(val) if n.ndim == 1 else val

    @cached_property
    def hrep(self) -> ZonotopeHRep:
        """Exact H-representation (computed once)."""
        return zonotope_hrep(self.center, self.generators)

    def vertices_bruteforce(self) -> np.ndarray:
        """All 2^k points ``c + G ξ``, ξ ∈ {−1, 1}^k (for validation only: exponential in k)."""
        k = self.generators.shape[1]
        if k > 22:
            raise ValueError(f"{k} generators: 2^{k} points is too many for brute force")
        signs = np.array(list(itertools.product((-1.0, 1.0), repeat=k)))
        return self.center[None, :] + signs @ self.generators.T


@dataclass(frozen=True)
class ZonotopeHRep:
    """``{x : H x ≤ b}`` with unit rows; the last ``n_equalities`` row pairs encode the affine hull."""

    polytope: Polytope
    n_facets: int
    n_equalities: int
    rank: int

    @property
    def H(self) -> np.ndarray:
        """Rows of unit normals (n_facets + 2·n_equalities, d)."""
        return self.polytope.H

    @property
    def b(self) -> np.ndarray:
        """Offsets (support values)."""
        return self.polytope.b


def merge_generators(Gz: np.ndarray, tol: float = 1e-12) -> np.ndarray:
    """Drop zero generators and merge parallel/antiparallel ones (columns of the d×k matrix ``Gz``)."""
    Gz = np.asarray(Gz, dtype=float)
    if Gz.size == 0:
        return Gz.reshape(Gz.shape[0], 0)
    norms = np.linalg.norm(Gz, axis=0)
    scale = max(float(norms.max()), 1.0)
    keep = norms > tol * scale
    Gz, norms = Gz[:, keep], norms[keep]
    if Gz.shape[1] == 0:
        return Gz
    U = _canonical_sign(Gz / norms).T  # (k, d) unit, canonical sign
    keys = np.round(U, 9)
    _, inv = np.unique(keys, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    merged = []
    for g in range(inv.max() + 1):
        idx = np.nonzero(inv == g)[0]
        u = U[idx[0]]
        merged.append(u * norms[idx].sum())
    return np.array(merged).T


def _canonical_sign(V: np.ndarray, axis: int = 0, tol: float = 1e-9) -> np.ndarray:
    """Flip columns (axis=0) or rows (axis=1) so that the first entry with |v| > tol is positive."""
    W = V if axis == 0 else V.T
    big = np.abs(W) > tol
    first = np.argmax(big, axis=0)
    sgn = np.sign(W[first, np.arange(W.shape[1])])
    sgn[sgn == 0] = 1.0
    W = W * sgn[None, :]
    return W if axis == 0 else W.T


def _subset_normals(Gm: np.ndarray) -> np.ndarray:
    """Unit normals (N, d) of the hyperplanes spanned by (d−1)-subsets of the columns of Gm (d×k)."""
    d, k = Gm.shape
    n_sub = math.comb(k, d - 1)
    if n_sub > MAX_SUBSETS:
        raise ValueError(f"{n_sub} generator subsets exceed the limit {MAX_SUBSETS}")
    idx = np.array(list(itertools.combinations(range(k), d - 1)), dtype=int)
    S = np.transpose(Gm[:, idx], (1, 2, 0))  # (N, d-1, d): rows = generators of the subset
    if d == 2:
        N = np.stack([-S[:, 0, 1], S[:, 0, 0]], axis=1)
    elif d == 3:
        N = np.cross(S[:, 0, :], S[:, 1, :])
    else:
        cols = [np.delete(np.arange(d), i) for i in range(d)]
        minors = np.stack([np.linalg.det(S[:, :, c]) for c in cols], axis=1)  # (N, d)
        N = minors * ((-1.0) ** np.arange(d))[None, :]
    norms = np.linalg.norm(N, axis=1)
    scale = np.prod(np.linalg.norm(S, axis=2), axis=1)
    ok = norms > 1e-10 * np.maximum(scale, 1e-300)
    return N[ok] / norms[ok, None]


def _dedupe_directions(N: np.ndarray) -> np.ndarray:
    """Unique lines among unit vectors (rows), with canonical sign."""
    if N.shape[0] == 0:
        return N
    N = _canonical_sign(N, axis=1)
    _, first = np.unique(np.round(N, 9), axis=0, return_index=True)
    N = N[np.sort(first)]
    if N.shape[0] <= 4000:  # catch rounding splits
        C = np.abs(N @ N.T)
        dup = np.triu(C > 1.0 - 1e-10, k=1).any(axis=0)
        N = N[~dup]
    return N


def zonotope_hrep(center: np.ndarray, generators: np.ndarray) -> ZonotopeHRep:
    """Exact H-representation of the zonotope (see the module docstring for the method).

    Returns unit-normal rows; facets come in ± pairs. Raises ``ValueError`` if the number of generator
    subsets is beyond :data:`MAX_SUBSETS`.
    """
    c = np.asarray(center, dtype=float).reshape(-1)
    d = c.size
    Gm = merge_generators(np.asarray(generators, dtype=float).reshape(d, -1))
    k = Gm.shape[1]
    if k == 0:
        I = np.eye(d)
        return ZonotopeHRep(Polytope(np.vstack([I, -I]), np.concatenate([c, -c])), 0, d, 0)
    U_, s, _ = np.linalg.svd(Gm, full_matrices=True)
    r = int(np.sum(s > 1e-10 * s[0]))
    if r < d:
        Q, Qp = U_[:, :r], U_[:, r:]
        sub = zonotope_hrep(np.zeros(r), Q.T @ Gm)
        Hs = sub.H[: sub.n_facets] @ Q.T
        bs = sub.b[: sub.n_facets] + Hs @ c
        H = np.vstack([Hs, Qp.T, -Qp.T])
        b = np.concatenate([bs, Qp.T @ c, -(Qp.T @ c)])
        return ZonotopeHRep(Polytope(H, b), sub.n_facets, d - r, r)
    if d == 1:
        w = float(np.abs(Gm).sum())
        return ZonotopeHRep(Polytope(np.array([[1.0], [-1.0]]), np.array([c[0] + w, -c[0] + w])), 2, 0, 1)
    N = _dedupe_directions(_subset_normals(Gm))
    H = np.vstack([N, -N])
    b = H @ c + np.abs(H @ Gm).sum(axis=1)
    return ZonotopeHRep(Polytope(H, b), H.shape[0], 0, d)


def bruteforce_hrep(zono: Zonotope) -> Polytope:
    """H-representation from all 2^k vertices via ``scipy.spatial.ConvexHull`` (validation only)."""
    from scipy.spatial import ConvexHull

    pts = zono.vertices_bruteforce()
    hull = ConvexHull(pts)
    eq = hull.equations  # n·x + off ≤ 0
    return Polytope(eq[:, :-1], -eq[:, -1])
