"""The paper's panels for one platform's run (Fig. 2–5): (b) planned and executed trajectory with the
regions, (c) position with δ, (d) commanded force and torque with limits, (e) attitude, (f) estimated
disturbances with ±α*·D.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from spaceval.mission import Mission  # noqa: E402
from spaceval.spec.formula import regions_used  # noqa: E402

AXES = ("Fx", "Fy", "Fz", "τx", "τy", "τz")


@dataclass
class PanelData:
    """Everything one platform's figure shows; arrays at the plant/controller rate unless noted."""

    title: str
    t: np.ndarray  # (n,) [s]
    pos: np.ndarray  # (n, 3) executed position [m, W]
    rpy: np.ndarray  # (n, 3) executed roll, pitch, yaw [rad]
    plan_t: np.ndarray  # (k,) knot times [s]
    plan_pos: np.ndarray  # (k, 3)
    plan_rpy: np.ndarray  # (k, 3)
    t_cmd: np.ndarray  # (m,) controller times [s]
    wrench: np.ndarray  # (m, 6) commanded body wrench [N, N·m]
    u_bar: np.ndarray  # (6,) |U| half-widths
    u_tight: np.ndarray  # (m, 6) attitude-dependent half-widths of U ⊖ α*·K(x)·D at t_cmd
    t_est: np.ndarray  # (e,) estimator times [s]
    d_hat: np.ndarray  # (e, 6) disturbance estimate [F_d (W), τ_d (B)]
    d_bound: np.ndarray  # (6,) α*·D̄
    delta: np.ndarray  # (n,) L∞ deviation from the plan
    rho: float  # the plan's ρ
    axes_used: tuple[int, ...] = (0, 1, 2, 3, 4, 5)
    notes: list[str] = field(default_factory=list)


def draw_regions(ax, mission: Mission, a: str, b: str, names: list[str] | None = None) -> None:
    """Draw the mission's regions (default: those the specification uses) in the ``a``–``b`` plane.

    Rectangles in the region's colour, obstacles hatched; a region that does not constrain ``b`` spans the
    workspace along it.
    """
    for name in names if names is not None else regions_used(mission.spec):
        r = mission.regions[name]
        if a not in r.dims:
            continue
        ia = r.dims.index(a)
        lo_a, w_a = r.lower[ia], r.widths[ia]
        if b in r.dims:
            ib = r.dims.index(b)
            lo_b, w_b = r.lower[ib], r.widths[ib]
        else:
            span = mission.workspace.get(b, (-1.0, 1.0))
            lo_b, w_b = span[0], float(span[1] - span[0])
        obst = name in mission.obstacles
        ax.add_patch(Rectangle((lo_a, lo_b), w_a, w_b, facecolor=r.color or "lightgray", alpha=0.35,
                               edgecolor="k", hatch="//" if obst else None, lw=0.8))
        ax.annotate(r.label or name, (lo_a + w_a / 2, lo_b + w_b / 2), ha="center", va="center", fontsize=8)


def platform_figure(p: PanelData, mission: Mission, path: str | Path) -> Path:
    """Write the five-panel figure for one run; returns its path."""
    fig = plt.figure(figsize=(15, 8.5), constrained_layout=True)
    gs = fig.add_gridspec(3, 4)
    # (b) trajectory
    axb = fig.add_subplot(gs[:2, :2])
    draw_regions(axb, mission, "x", "y")
    axb.plot(p.plan_pos[:, 0], p.plan_pos[:, 1], "k:", lw=1.2, label="plan")
    axb.plot(p.pos[:, 0], p.pos[:, 1], "C0", lw=1.5, label="executed")
    step = max(1, len(p.t) // 40)
    axb.quiver(p.pos[::step, 0], p.pos[::step, 1], np.cos(p.rpy[::step, 2]), np.sin(p.rpy[::step, 2]),
               angles="xy", scale=30, width=0.003, color="C0", alpha=0.7)
    if mission.workspace:
        (x0, x1), (y0, y1) = mission.workspace.get("x", (None, None)), mission.workspace.get("y", (None, None))
        if x0 is not None and y0 is not None:
            axb.add_patch(Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, ls="--", ec="0.5"))
    axb.set_aspect("equal")
    axb.set_xlabel("x [m]")
    axb.set_ylabel("y [m]")
    axb.set_title("(b) planned and executed trajectory")
    axb.legend(loc="best", fontsize=8)
    # (c) position and δ
    axc = fig.add_subplot(gs[0, 2])
    for i, n in enumerate("xyz"):
        axc.plot(p.t, p.pos[:, i], f"C{i}", label=n)
        axc.plot(p.plan_t, p.plan_pos[:, i], f"C{i}:", lw=1)
    axc.set_title(f"(c) position; δ = {np.max(p.delta):.3f} vs ρ = {p.rho:.3f}", fontsize=9)
    axc.set_ylabel("[m]")
    axc.legend(fontsize=7, ncol=3)
    axc2 = fig.add_subplot(gs[0, 3])
    axc2.plot(p.t, p.delta, "C3")
    axc2.axhline(p.rho, color="k", ls=":", label="ρ of the plan")
    axc2.set_title("δ(t): L∞ deviation from the plan")
    axc2.legend(fontsize=7)
    # (d) wrench
    for col, (sl, name, unit) in enumerate(((slice(0, 3), "force", "N"), (slice(3, 6), "torque", "N·m"))):
        ax = fig.add_subplot(gs[1, 2 + col])
        for j in range(sl.start, sl.stop):
            if j not in p.axes_used:
                continue
            c = f"C{j - sl.start}"
            ax.plot(p.t_cmd, p.wrench[:, j], c, lw=1, label=AXES[j])
            ax.axhline(p.u_bar[j], color=c, ls=":", lw=0.8)
            ax.axhline(-p.u_bar[j], color=c, ls=":", lw=0.8)
            ax.plot(p.t_cmd, p.u_tight[:, j], color=c, ls="--", lw=0.6)
            ax.plot(p.t_cmd, -p.u_tight[:, j], color=c, ls="--", lw=0.6)
        ax.set_title(f"(d) commanded {name} (U dotted, U⊖α*KD dashed)", fontsize=9)
        ax.set_ylabel(f"[{unit}]")
        ax.legend(fontsize=7, ncol=3)
    # (e) attitude
    axe = fig.add_subplot(gs[2, :2])
    for i, n in enumerate(("roll", "pitch", "yaw")):
        axe.plot(p.t, np.unwrap(p.rpy[:, i]), f"C{i}", label=n)
        axe.plot(p.plan_t, p.plan_rpy[:, i], f"C{i}:", lw=1)
    axe.set_title("(e) attitude (plan dotted)")
    axe.set_ylabel("[rad]")
    axe.set_xlabel("t [s]")
    axe.legend(fontsize=7, ncol=3)
    # (f) disturbances
    for col, (sl, name, unit) in enumerate(((slice(0, 3), "force", "N"), (slice(3, 6), "torque", "N·m"))):
        ax = fig.add_subplot(gs[2, 2 + col])
        for j in range(sl.start, sl.stop):
            c = f"C{j - sl.start}"
            ax.plot(p.t_est, p.d_hat[:, j], c, lw=1, label=AXES[j])
            ax.axhline(p.d_bound[j], color=c, ls=":", lw=0.8)
            ax.axhline(-p.d_bound[j], color=c, ls=":", lw=0.8)
        ax.set_title(f"(f) estimated {name} disturbance (±α*D dotted)", fontsize=9)
        ax.set_ylabel(f"[{unit}]")
        ax.set_xlabel("t [s]")
        ax.legend(fontsize=7, ncol=3)
    fig.suptitle(p.title)
    out = Path(path)
    fig.savefig(out, dpi=110)
    plt.close(fig)
    return out
