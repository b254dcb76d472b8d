"""Figures: the paper's panels for one platform's run (Fig. 2–5) and the plan with its regions (Fig. 3b).

Run panels: (b) planned and executed trajectory with the regions, (c) position with δ, (d) commanded force and
torque with limits, (e) attitude, (f) estimated disturbances with ±α*·D.

Every drawing function takes the Matplotlib ``ax`` (or ``fig``) to draw into — ``None`` makes a new figure
with :mod:`matplotlib.pyplot`, so it shows inline in a notebook — and returns the figure. Nothing here picks a
backend or saves: :func:`spaceval.report.writer.write_outputs` (and the CLI) do.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.patches import Rectangle

from spaceval.conventions import wrench_label
from spaceval.geometry.polytope import box_to_hrep
from spaceval.geometry.tightening import tightening_coefficients
from spaceval.mission import Mission
from spaceval.models.quaternion import quat_to_rotmat
from spaceval.sim.runner import RunLog
from spaceval.spec.formula import POSE_DIMS
from spaceval.validation.judge import Verdict, executed_signal, judge
from spaceval.validation.scenario import Scenario

if TYPE_CHECKING:
    from matplotlib.figure import Figure

    from spaceval.planning.planner import PlanResult

AXES = tuple(wrench_label(i) for i in range(6))


def _new_figure(**kw: Any) -> Figure:
    import matplotlib.pyplot as plt

    return plt.figure(**kw)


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
    q: np.ndarray | None = None  # (n, 4) executed attitude [qw qx qy qz], each sample signed like the plan's
    plan_q: np.ndarray | None = None  # (n, 4) the plan's attitude at ``t`` (Euler angles linear between knots)
    attitude_error_deg: np.ndarray | None = None  # (n,) geodesic angle between the two [deg]


def attitude_against_plan(t: np.ndarray, q: np.ndarray, plan_t: np.ndarray, plan_pose: np.ndarray
                          ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(executed q signed like the plan's, the plan's q at ``t``, the geodesic angle between them [deg]). The
    plan's attitude between knots is the one δ measures against (Euler angles linear between knots,
    :func:`spaceval.validation.metrics.deviation`); the angle is defined at every attitude (no Euler singularity)."""
    from spaceval.models.quaternion import quat_from_euler
    from spaceval.spec.attitude import geodesic_angle
    from spaceval.validation.metrics import interpolate_plan

    rpy = np.column_stack([interpolate_plan(plan_t, plan_pose[:, 3 + i], t, True) for i in range(3)])
    qp = np.array(np.asarray(quat_from_euler(rpy), float).reshape(-1, 4))
    if qp.shape[0] > 1:  # sign-continuous, so that the components are continuous curves
        qp[1:] *= np.cumprod(np.where(np.sum(qp[1:] * qp[:-1], axis=1) < 0, -1.0, 1.0))[:, None]
    qe = np.asarray(q, float) / np.linalg.norm(q, axis=1, keepdims=True)
    qe = qe * np.where(np.sum(qe * qp, axis=1) < 0, -1.0, 1.0)[:, None]
    return qe, qp, np.degrees(geodesic_angle(qe, qp))


def draw_regions(ax, mission: Mission, a: str, b: str, names: list[str] | None = None) -> None:
    """Draw the mission's regions (default: those the specification uses) in the ``a``–``b`` plane.

    Rectangles in the region's colour, obstacles hatched; a region that does not constrain ``b`` spans the
    workspace along it. Labels are placed so that no two overlap (:func:`spaceval.report.labels.place_labels`).
    """
    from spaceval.report.interactive import region_boxes, region_label_positions

    pos = region_label_positions(mission, a, b)
    for name, bx in region_boxes(mission, a, b, names):
        r = mission.regions[name]
        obst = name in mission.obstacles
        ax.add_patch(Rectangle((bx.lo_a, bx.lo_b), bx.hi_a - bx.lo_a, bx.hi_b - bx.lo_b,
                               facecolor=r.color or "lightgray", alpha=0.35, edgecolor="k",
                               hatch="//" if obst else None, lw=0.8))
        ax.annotate(bx.label, pos.get(name, ((bx.lo_a + bx.hi_a) / 2, (bx.lo_b + bx.hi_b) / 2)), ha="center",
                    va="center", fontsize=8)


def draw_run(p: PanelData, mission: Mission, fig: Figure | None = None) -> Figure:
    """The five-panel figure of one run (module docstring) drawn into ``fig`` (None: a new one); returns it."""
    if fig is None:
        fig = _new_figure(figsize=(15, 8.5), layout="constrained")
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
    # (e) attitude: planar missions their yaw; 3-D missions the quaternion and the rotation angle to the plan
    # (Euler angles are singular at pitch ±π/2, where the 3-D mission's top view looks)
    axe = fig.add_subplot(gs[2, :2])
    if mission.planar or p.q is None:
        for i, n in enumerate(("roll", "pitch", "yaw")):
            axe.plot(p.t, np.unwrap(p.rpy[:, i]), f"C{i}", label=n)
            axe.plot(p.plan_t, p.plan_rpy[:, i], f"C{i}:", lw=1)
        axe.set_title("(e) attitude (plan dotted)")
        axe.set_ylabel("[rad]")
    else:
        for i, n in enumerate(("qw", "qx", "qy", "qz")):
            axe.plot(p.t, p.q[:, i], f"C{i}", lw=1, label=n)
            axe.plot(p.t, p.plan_q[:, i], f"C{i}:", lw=1)
        axe.set_ylim(-1.05, 1.05)
        axe.set_ylabel("quaternion")
        axr = axe.twinx()
        axr.plot(p.t, p.attitude_error_deg, "k", lw=1.2, label="∠(executed, plan)")
        axr.set_ylabel("rotation angle to the plan [deg]")
        axr.legend(fontsize=7, loc="upper right")
        axe.set_title("(e) attitude quaternion (plan dotted) and its rotation angle to the plan (black)")
    axe.set_xlabel("t [s]")
    axe.legend(fontsize=7, ncol=4, loc="upper left")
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
    return fig


def run_panel(scenario: Scenario, log: RunLog, verdict: Verdict | None = None, title: str | None = None
              ) -> PanelData:
    """The data of :func:`draw_run` for the run ``log`` of ``scenario`` (``verdict``: default judged here)."""
    sc, v = scenario, verdict if verdict is not None else judge(scenario, log)
    plan_rho = sc.plan_rho if sc.plan_rho is not None else float("nan")
    plat, alpha = sc.platform, sc.alpha
    sig = executed_signal(log, sc.plan_t, sc.plan_t, sc.plan_pose)
    c = log.control
    q = c["x_meas"][:, 3:7]
    H, _ = box_to_hrep(*plat.U)
    K = np.zeros((q.shape[0], 6, 6))
    for k, qq in enumerate(q):
        K[k, :3, :3] = np.asarray(quat_to_rotmat(qq)).T
        K[k, 3:, 3:] = np.eye(3)
    s = tightening_coefficients(H, K, plat.D_bar)  # (m, 12): faces +e_j, -e_j alternate per box_to_hrep
    u_bar = plat.U_bar
    tight = np.column_stack([u_bar[j] - alpha * s[:, _face(H, j)] for j in range(6)])
    est = log.streams[f"estimate/{sc.estimator}"]
    axes_used = plat.wrench_axes if sc.role == "space" else (0, 1, 2, 3, 4, 5)
    if title is None:
        title = (f"{sc.role}: {plat.name} — verdict {v.verdict}, δ = {v.delta:.3f}, ρ(plan) = {plan_rho:.3f}, "
                 f"α* = {alpha:.3f}")
    qe, qp, err = attitude_against_plan(sig.t, np.column_stack([sig[d] for d in ("qw", "qx", "qy", "qz")]),
                                        sc.plan_t, sc.plan_pose)
    return PanelData(
        q=qe, plan_q=qp, attitude_error_deg=err,
        title=title, t=sig.t, pos=np.column_stack([sig["x"], sig["y"], sig["z"]]),
        rpy=np.column_stack([sig["roll"], sig["pitch"], sig["yaw"]]), plan_t=sc.plan_t,
        plan_pos=sc.plan_pose[:, :3], plan_rpy=sc.plan_pose[:, 3:6], t_cmd=c.t, wrench=c["u"], u_bar=u_bar,
        u_tight=tight, t_est=est.t, d_hat=est["d_hat"], d_bound=alpha * plat.D_bar, delta=v.deviation.series,
        rho=plan_rho, axes_used=tuple(axes_used))


def plot_run(scenario: Scenario, log: RunLog, verdict: Verdict | None = None, fig: Figure | None = None,
             title: str | None = None) -> Figure:
    """The five-panel figure (:func:`draw_run`) of the run ``log`` of ``scenario``; returns the figure."""
    return draw_run(run_panel(scenario, log, verdict, title), scenario.mission, fig)


def _face(H: np.ndarray, j: int) -> int:
    """Index of the face ``+e_j`` of a box H-representation."""
    e = np.zeros(H.shape[1])
    e[j] = 1.0
    return int(np.argmax(H @ e))


def draw_plan(plan: PlanResult, mission: Mission, ax: Any = None) -> Figure:
    """The plan with its regions (like the paper's Fig. 3b): x–y plane, plus x–z for 3-D missions.

    Regions are rectangles in their colour (obstacles hatched), the plan a line through its knots with
    heading arrows (yaw). ``ax``: one axes, or one per plane (None: a new figure with one per plane); with
    fewer axes than planes the first planes are drawn.
    """
    planes = [("x", "y")] if mission.planar else [("x", "y"), ("x", "z")]
    if ax is None:
        fig = _new_figure(figsize=(7 * len(planes), 4.2))
        axs = [fig.add_subplot(1, len(planes), i + 1) for i in range(len(planes))]
    else:
        axs = list(np.ravel(ax)) if isinstance(ax, (list, tuple, np.ndarray)) else [ax]
        fig = axs[0].figure
    pose = plan.pose()
    idx = {d: i for i, d in enumerate(POSE_DIMS)}
    for a_, (a, b) in zip(axs, planes, strict=False):
        draw_regions(a_, mission, a, b)
        a_.plot(pose[:, idx[a]], pose[:, idx[b]], "-", color="k", lw=1.2)
        a_.plot(pose[:, idx[a]], pose[:, idx[b]], ".", color="tab:orange", ms=4)
        if (a, b) == ("x", "y"):
            yaw = pose[:, idx["yaw"]]
            a_.quiver(pose[:, 0], pose[:, 1], np.cos(yaw), np.sin(yaw), angles="xy", scale=30, width=0.003,
                      color="tab:purple")
        if a in mission.workspace:
            a_.set_xlim(*mission.workspace[a])
        if b in mission.workspace:
            a_.set_ylim(*mission.workspace[b])
        a_.set_aspect("equal")
        a_.set_xlabel(f"{a} [m]")
        a_.set_ylabel(f"{b} [m]")
        a_.grid(alpha=0.3)
    fig.suptitle(f"{plan.mission}: α* = {plan.alpha:.3f}, ρ = {plan.rho:.3f} ({plan.input_set} U, {plan.mode})")
    if ax is None:
        fig.tight_layout()
    return fig
