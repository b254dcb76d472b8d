"""Figures of the control envelopes: zonotope, inscribed sphere and inscribed shape (matplotlib).

3-D envelopes are drawn as translucent hulls (zonotope), a wireframe sphere and the shape's edges;
planar (2-D) force envelopes as filled polygons with the circle; 1-D torque envelopes as intervals.
"""

from __future__ import annotations

import itertools
from typing import TYPE_CHECKING

import numpy as np
from scipy.spatial import ConvexHull

from spaceval.geometry.envelope import Envelope, Envelopes
from spaceval.geometry.zonotope import merge_generators

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def zonotope_vertices(env: Envelope, max_generators: int = 16) -> np.ndarray:
    """Points whose hull is the envelope's zonotope (from its merged generators; sampled if too many)."""
    Z = env.zonotope
    Gm = merge_generators(Z.generators)
    k = Gm.shape[1]
    if k <= max_generators:
        signs = np.array(list(itertools.product((-1.0, 1.0), repeat=k)))
    else:
        rng = np.random.default_rng(0)
        signs = np.sign(rng.standard_normal((20000, k)))
    return Z.center[None, :] + signs @ Gm.T


def _plot3d(ax, env: Envelope) -> None:  # noqa: ANN001
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    P = zonotope_vertices(env)
    hull = ConvexHull(P)
    ax.add_collection3d(
        Poly3DCollection(P[hull.simplices], alpha=0.12, facecolor="tab:blue", edgecolor="none")
    )
    u, v = np.mgrid[0 : 2 * np.pi : 30j, 0 : np.pi : 15j]
    r = env.radius
    ax.plot_wireframe(r * np.cos(u) * np.sin(v), r * np.sin(u) * np.sin(v), r * np.cos(v), color="tab:green",
                      linewidth=0.4, alpha=0.6)
    V = env.shape_vertices
    sh = ConvexHull(V)
    ax.add_collection3d(Poly3DCollection(V[sh.simplices], alpha=0.35, facecolor="tab:orange", edgecolor="k",
                                         linewidth=0.3))
    lim = float(np.abs(P).max()) * 1.05
    ax.set_xlim(-lim, lim)
    ax.set_ylim(-lim, lim)
    ax.set_zlim(-lim, lim)
    lab = env.labels
    ax.set_xlabel(lab[0])
    ax.set_ylabel(lab[1])
    ax.set_zlabel(lab[2])


def _plot2d(ax, env: Envelope) -> None:  # noqa: ANN001
    P = zonotope_vertices(env)
    hull = ConvexHull(P)
    ring = P[np.append(hull.vertices, hull.vertices[0])]
    ax.fill(ring[:, 0], ring[:, 1], alpha=0.2, color="tab:blue", label="zonotope")
    t = np.linspace(0, 2 * np.pi, 200)
    ax.plot(env.radius * np.cos(t), env.radius * np.sin(t), color="tab:green", label="inscribed circle")
    V = env.shape_vertices
    order = np.argsort(np.arctan2(V[:, 1], V[:, 0]))
    ring = V[np.append(order, order[0])]
    ax.plot(ring[:, 0], ring[:, 1], color="tab:orange", label=env.shape)
    ax.set_aspect("equal")
    ax.set_xlabel(env.labels[0])
    ax.set_ylabel(env.labels[1])
    ax.legend(fontsize=7, loc="upper right")


def _plot1d(ax, env: Envelope) -> None:  # noqa: ANN001
    lo, hi = -env.hrep.b[1], env.hrep.b[0]
    ax.plot([lo, hi], [0, 0], linewidth=8, alpha=0.3, color="tab:blue", label="zonotope")
    ax.plot([-env.radius, env.radius], [0, 0], linewidth=3, color="tab:orange", label="inscribed")
    ax.set_yticks([])
    ax.set_xlabel(env.labels[0])
    ax.legend(fontsize=7)


def draw_envelopes(envs: Envelopes, fig: Figure | None = None) -> Figure:
    """The force and torque envelopes side by side, drawn into ``fig`` (None: a new pyplot figure); returns it.
    Nothing here picks a backend or saves (``spaceval envelope --plot`` does)."""
    if fig is None:
        import matplotlib.pyplot as plt

        fig = plt.figure(figsize=(11, 5))
    for i, env in enumerate((envs.force, envs.torque)):
        d = env.zonotope.dim
        ax = fig.add_subplot(1, 2, i + 1, projection="3d" if d == 3 else None)
        {3: _plot3d, 2: _plot2d, 1: _plot1d}[d](ax, env)
        unit = "N" if env.kind == "force" else "N·m"
        ax.set_title(f"{envs.platform}: {env.kind} zonotope, r = {env.radius:.4g} {unit}, {env.shape}")
    fig.tight_layout()
    return fig
