"""Figures of a 3-D mission with attitude predicates: what was looked at, and when.

* :func:`trajectory_figure` — the plan (and the executed run) in a 3-D view and three projections, with the
  camera axis drawn as arrows along the path, the target (obstacles, hatched) and the view regions;
* :func:`attitude_figure` — the attitude as a quaternion (plan and executed), and for every view window of
  the specification the pointing angle ∠(camera, view direction) against the cone's half-angle θ, with the
  window shaded (the predicate holds where the angle is below θ and the position is in the box).

The plan's attitude between knots is the planner's (Euler angles linear between knots,
:func:`spaceval.planning.attitude.dense_attitudes`).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402

from spaceval.mission import Mission  # noqa: E402
from spaceval.planning.attitude import dense_attitudes  # noqa: E402
from spaceval.spec.attitude import Pointing, rotate_vectors, vector_angle  # noqa: E402
from spaceval.spec.formula import Always, And, Eventually, Formula, regions_used  # noqa: E402


@dataclass(frozen=True)
class ViewWindow:
    """A time window of the specification and the regions (with pointing conditions) it asks for."""

    label: str
    t0: float
    t1: float
    regions: tuple[str, ...]


def view_windows(mission: Mission, scale: float = 1.0) -> list[ViewWindow]:
    """The windows of the mission's top-level F/G conjuncts whose regions point the camera, plus the initial and
    final region (at 0 and t_f); times multiplied by ``scale`` (Δt*/Δt for the underwater run)."""
    out: list[ViewWindow] = []
    f: Formula = mission.formula
    parts = f.args if isinstance(f, And) else (f,)
    for p in parts:
        if isinstance(p, (Eventually, Always)):
            regs = tuple(r for r in regions_used(p.arg) if _pointing(mission, r))
            if regs:
                op = "F" if isinstance(p, Eventually) else "G"
                out.append(ViewWindow(f"{op}[{p.interval.lo * scale:.4g},{p.interval.hi * scale:.4g}] "
                                      f"{' | '.join(regs)}",
                                      p.interval.lo * scale, p.interval.hi * scale, regs))
    for role, name, t in (("start", mission.initial, 0.0), ("end", mission.final, mission.horizon * scale)):
        if name and _pointing(mission, name):
            out.append(ViewWindow(f"{role}: {name}", t, t, (name,)))
    return out


def _pointing(mission: Mission, region: str) -> list[Pointing]:
    return [a for a in mission.regions[region].attitude if isinstance(a, Pointing)]


def _boxes(ax, mission: Mission, names: list[str], a: int, b: int) -> None:
    """The regions that constrain both axes, labels placed so that none overlaps another
    (:func:`spaceval.report.labels.place_labels`)."""
    from spaceval.report.labels import Box2D, place_labels

    dims = ("x", "y", "z")
    da, db = dims[a], dims[b]
    drawn = []
    for name in names:
        r = mission.regions[name]
        if da not in r.dims or db not in r.dims:
            continue
        ia, ib = r.dims.index(da), r.dims.index(db)
        obst = name in mission.obstacles
        ax.add_patch(Rectangle((r.lower[ia], r.lower[ib]), r.widths[ia], r.widths[ib],
                               facecolor=r.color or "lightgray", alpha=0.3, edgecolor="k",
                               hatch="//" if obst else None, lw=0.7))
        drawn.append(Box2D(name, r.lower[ia], r.upper[ia], r.lower[ib], r.upper[ib]))
    if not drawn:
        return
    ws_a, ws_b = mission.workspace.get(da, ()), mission.workspace.get(db, ())
    span_a = (min([bx.lo_a for bx in drawn] + list(ws_a[:1])), max([bx.hi_a for bx in drawn] + list(ws_a[1:])))
    span_b = (min([bx.lo_b for bx in drawn] + list(ws_b[:1])), max([bx.hi_b for bx in drawn] + list(ws_b[1:])))
    for bx, p in zip(drawn, place_labels(drawn, span_a, span_b), strict=True):
        ax.annotate(bx.label, p, ha="center", va="center", fontsize=7)


def _box3d(ax, mission: Mission, name: str) -> None:
    r = mission.regions[name]
    if not all(d in r.dims for d in ("x", "y", "z")):
        return
    lo = np.array([r.lower[r.dims.index(d)] for d in "xyz"])
    hi = np.array([r.upper[r.dims.index(d)] for d in "xyz"])
    c = r.color or "gray"
    for i in range(3):
        for s1 in (0, 1):
            for s2 in (0, 1):
                p0, p1 = lo.copy(), lo.copy()
                j, k = [m for m in range(3) if m != i]
                p0[j] = p1[j] = (lo, hi)[s1][j]
                p0[k] = p1[k] = (lo, hi)[s2][k]
                p1[i] = hi[i]
                ax.plot(*zip(p0, p1, strict=True), color=c, lw=1.4 if name in mission.obstacles else 0.7)


def trajectory_figure(mission: Mission, plan_t: np.ndarray, plan_pose: np.ndarray, path: str | Path,
                      exec_t: np.ndarray | None = None, exec_pos: np.ndarray | None = None,
                      exec_q: np.ndarray | None = None, title: str = "", arrow_every: float = 3.0,
                      camera: tuple[float, float, float] = (1.0, 0.0, 0.0)) -> Path:
    """3-D view and x–y, x–z, y–z projections of the plan (black, camera arrows) and the executed run (blue)."""
    cam = np.asarray(camera, float)
    q_plan = dense_attitudes(plan_t, plan_pose[:, 3:6], substeps=1)[1]
    c_plan = rotate_vectors(q_plan, cam)
    stride = max(1, int(round(arrow_every / max(float(np.median(np.diff(plan_t))), 1e-9))))
    names = regions_used(mission.spec)
    fig = plt.figure(figsize=(13, 10), constrained_layout=True)
    ax3 = fig.add_subplot(2, 2, 1, projection="3d")
    for n in names:
        _box3d(ax3, mission, n)
    ax3.plot(plan_pose[:, 0], plan_pose[:, 1], plan_pose[:, 2], "k:", lw=1.2, label="plan")
    sl = slice(None, None, stride)
    ax3.quiver(plan_pose[sl, 0], plan_pose[sl, 1], plan_pose[sl, 2], c_plan[sl, 0], c_plan[sl, 1], c_plan[sl, 2],
               length=0.35, color="k", lw=0.8)
    if exec_pos is not None:
        ax3.plot(exec_pos[:, 0], exec_pos[:, 1], exec_pos[:, 2], "C0", lw=1.2, label="executed")
    ax3.set_xlabel("x [m]")
    ax3.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.set_title("3-D view (arrows: camera axis of the plan)")
    ax3.legend(fontsize=8)
    c_exec = None
    if exec_pos is not None and exec_q is not None and exec_t is not None:
        c_exec = rotate_vectors(np.asarray(exec_q, float) / np.linalg.norm(exec_q, axis=1, keepdims=True), cam)
        estep = max(1, int(round(arrow_every / max(float(np.median(np.diff(exec_t))), 1e-9))))
    for idx, (a, b) in enumerate(((0, 1), (0, 2), (1, 2))):
        ax = fig.add_subplot(2, 2, idx + 2)
        _boxes(ax, mission, names, a, b)
        ax.plot(plan_pose[:, a], plan_pose[:, b], "k:", lw=1.2, label="plan")
        ax.quiver(plan_pose[sl, a], plan_pose[sl, b], c_plan[sl, a], c_plan[sl, b], angles="xy", scale=18,
                  width=0.004, color="k", alpha=0.8)
        if exec_pos is not None:
            ax.plot(exec_pos[:, a], exec_pos[:, b], "C0", lw=1.2, label="executed")
            if c_exec is not None:
                es = slice(None, None, estep)
                ax.quiver(exec_pos[es, a], exec_pos[es, b], c_exec[es, a], c_exec[es, b], angles="xy", scale=18,
                          width=0.003, color="C0", alpha=0.7)
        ax.set_aspect("equal")
        ax.set_xlabel(f"{'xyz'[a]} [m]")
        ax.set_ylabel(f"{'xyz'[b]} [m]")
        ax.set_title(f"{'xyz'[a]}–{'xyz'[b]} projection (arrows: camera axis)", fontsize=9)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(title or f"{mission.name}: trajectory and camera axis")
    out = Path(path)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def pointing_angles(mission: Mission, window: ViewWindow, q: np.ndarray,
                    camera: tuple[float, float, float] = (1.0, 0.0, 0.0)) -> dict[str, np.ndarray]:
    """∠(R(q)·axis, d) [rad] for each pointing condition of the window's regions (key: region name)."""
    out = {}
    for r in window.regions:
        for p in _pointing(mission, r):
            if p.at_point:
                continue
            c = rotate_vectors(q, np.asarray(p.axis, float) / np.linalg.norm(p.axis))
            d = np.broadcast_to(np.asarray(p.target, float) / np.linalg.norm(p.target), c.shape)
            out[r] = vector_angle(c, d)
    return out


def attitude_figure(mission: Mission, plan_t: np.ndarray, plan_pose: np.ndarray, path: str | Path,
                    exec_t: np.ndarray | None = None, exec_q: np.ndarray | None = None, scale: float = 1.0,
                    title: str = "") -> Path:
    """Quaternion (plan dotted, executed solid) and the pointing angle against θ in every view window."""
    tt, q_plan, _ = dense_attitudes(plan_t, plan_pose[:, 3:6])
    q_plan = _continuous(q_plan)
    wins = view_windows(mission, scale)
    ncol = max(1, len(wins))
    fig = plt.figure(figsize=(max(12, 3.2 * ncol), 8), constrained_layout=True)
    gs = fig.add_gridspec(2, ncol)
    axq = fig.add_subplot(gs[0, :])
    qe = None
    if exec_q is not None and exec_t is not None:
        qe = _continuous(np.asarray(exec_q, float) / np.linalg.norm(exec_q, axis=1, keepdims=True))
        qe = qe * np.sign(np.sum(qe[:1] * q_plan[:1])) if np.sum(qe[:1] * q_plan[:1]) != 0 else qe
    for i, n in enumerate(("qw", "qx", "qy", "qz")):
        axq.plot(tt, q_plan[:, i], f"C{i}:", lw=1.2)
        if qe is not None:
            axq.plot(exec_t, qe[:, i], f"C{i}", lw=1, label=n)
        else:
            axq.plot([], [], f"C{i}", label=n)
    for w in wins:
        axq.axvspan(w.t0, max(w.t1, w.t0 + 1e-3 * max(1.0, float(tt[-1]))), color="0.85", zorder=0)
    axq.set_title("attitude quaternion [qw, qx, qy, qz] (plan dotted, executed solid; view windows shaded)")
    axq.set_xlabel("t [s]")
    axq.legend(fontsize=8, ncol=4)
    for j, w in enumerate(wins):
        ax = fig.add_subplot(gs[1, j])
        ang_p = pointing_angles(mission, w, q_plan)
        ang_e = pointing_angles(mission, w, qe) if qe is not None else {}
        for i, (r, a) in enumerate(ang_p.items()):
            ax.plot(tt, np.degrees(a), f"C{i}:", lw=1.2)
            if r in ang_e:
                ax.plot(exec_t, np.degrees(ang_e[r]), f"C{i}", lw=1, label=r)
            else:
                ax.plot([], [], f"C{i}", label=r)
            theta = _pointing(mission, r)[0].angle
            ax.axhline(np.degrees(theta), color=f"C{i}", ls="--", lw=0.8)
        pad = max(2.0, 0.15 * (w.t1 - w.t0) + 2.0)
        ax.axvspan(w.t0, max(w.t1, w.t0 + 0.05), color="0.85", zorder=0)
        ax.set_xlim(w.t0 - pad, w.t1 + pad)
        ax.set_ylim(0, 60)
        ax.set_title(f"{w.label}\n∠(camera, view direction), θ dashed", fontsize=8)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("[deg]")
        ax.legend(fontsize=7)
    fig.suptitle(title or f"{mission.name}: attitude and pointing")
    out = Path(path)
    fig.savefig(out, dpi=100)
    plt.close(fig)
    return out


def _continuous(q: np.ndarray) -> np.ndarray:
    """The same attitudes with signs chosen so that consecutive quaternions have a non-negative dot product."""
    q = np.array(q, float)
    flip = np.cumprod(np.where(np.sum(q[1:] * q[:-1], axis=1) < 0, -1.0, 1.0))
    q[1:] *= flip[:, None]
    return q
