"""Polytopes inscribed in a ball: vertices on the sphere of radius r, H-representation by convex hull.

A polytope whose vertices lie on a ball that is inside a convex set is itself inside that set, so these
shapes are conservative, tractable (linear) versions of the inscribed ball (paper, Space Plan Synthesis,
step iv).

Shapes by dimension: 3-D ``cube`` (8 vertices, the box ``|x_i| ≤ r/√3``), ``octahedron`` (6 vertices
``±r e_i``), ``icosahedron`` (12 vertices, 20 faces). In 2-D (planar platforms) ``cube`` is the square
``|x_i| ≤ r/√2``, ``octahedron`` the diamond ``|x| + |y| ≤ r`` and ``icosahedron`` the regular 12-gon (as
many vertices as the icosahedron). In 1-D every shape is the interval ``[−r, r]``.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.spatial import ConvexHull

from spaceval.geometry.polytope import Polytope

SHAPES: tuple[str, ...] = ("cube", "octahedron", "icosahedron")


def unit_shape_vertices(shape: str, dim: int) -> np.ndarray:
    """Vertices (n, dim) of ``shape`` inscribed in the unit sphere of R^dim (dim ∈ {1, 2, 3})."""
    if shape not in SHAPES:
        raise ValueError(f"unknown shape '{shape}' (expected one of: {', '.join(SHAPES)})")
    if dim == 1:
        return np.array([[1.0], [-1.0]])
    if dim == 2:
        if shape == "cube":
            V = np.array(list(itertools.product((-1.0, 1.0), repeat=2))) / np.sqrt(2.0)
        elif shape == "octahedron":
            V = np.array([[1.0, 0.0], [0.0, 1.0], [-1.0, 0.0], [0.0, -1.0]])
        else:
            a = 2 * np.pi * np.arange(12) / 12
            V = np.stack([np.cos(a), np.sin(a)], axis=1)
        return V
    if dim == 3:
        if shape == "cube":
            return np.array(list(itertools.product((-1.0, 1.0), repeat=3))) / np.sqrt(3.0)
        if shape == "octahedron":
            return np.vstack([np.eye(3), -np.eye(3)])
        phi = (1 + np.sqrt(5.0)) / 2
        V = []
        for s1, s2 in itertools.product((-1.0, 1.0), repeat=2):
            V += [[0.0, s1, s2 * phi], [s1, s2 * phi, 0.0], [s2 * phi, 0.0, s1]]
        V = np.array(V)
        return V / np.linalg.norm(V, axis=1, keepdims=True)
    raise ValueError(f"inscribed shapes exist for dimensions 1, 2, 3, not {dim}")


def hull_hrep(vertices: np.ndarray) -> Polytope:
    """H-representation (unit rows, merged coplanar facets) of the convex hull of points (n, d), d ≥ 2."""
    V = np.asarray(vertices, dtype=float)
    if V.shape[1] == 1:
        return Polytope(np.array([[1.0], [-1.0]]), np.array([V.max(), -V.min()]))
    hull = ConvexHull(V)
    eq = hull.equations
    H, b = eq[:, :-1], -eq[:, -1]
    n = np.linalg.norm(H, axis=1)
    H, b = H / n[:, None], b / n
    _, first = np.unique(np.round(np.hstack([H, b[:, None]]), 9), axis=0, return_index=True)
    first = np.sort(first)
    return Polytope(H[first], b[first])


def inscribed_shape(shape: str, radius: float, dim: int, center: np.ndarray | None = None) -> tuple[Polytope, np.ndarray]:
    """``shape`` with its vertices on the sphere of ``radius`` about ``center`` (default origin).

    Returns ``(polytope, vertices)``; units are those of ``radius``.
    """
    if not radius >= 0:
        raise ValueError(f"radius must be non-negative, got {radius}")
    c = np.zeros(dim) if center is None else np.asarray(center, dtype=float)
    V = radius * unit_shape_vertices(shape, dim) + c[None, :]
    if radius == 0:
        I = np.eye(dim)
        return Polytope(np.vstack([I, -I]), np.concatenate([c, -c])), V
    return hull_hrep(V), V
