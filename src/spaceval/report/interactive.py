"""The interactive (Plotly) figures of a report, built from the run logs (pan, zoom, hover; no network).

:func:`run_data` takes what one run produced (its :class:`~spaceval.validation.scenario.Scenario`, its
:class:`~spaceval.sim.runner.RunLog` — ``plant``: ``t``, ``x_true`` (p, q wxyz, v_B, ω_B), ``d_true``;
``control``: ``u``; ``estimate/<role>``: ``d_hat`` — and its :class:`~spaceval.validation.judge.Verdict`) into
the arrays the figures show (:class:`RunData`). Then:

* :func:`paths_figure` — the plan and the executed paths over the regions in a plane (x–y; x–z for 3-D
  missions too), with the heading along the path for planar missions; region labels never overlap
  (:mod:`spaceval.report.labels`);
* :func:`paths3d_figure` — 3-D missions: the regions as boxes (``mesh3d``), the plan with its camera axis and the
  executed paths (``scatter3d``);
* :func:`pose_figure` — per run, the executed pose against the plan: position; the yaw for planar missions, for
  3-D missions the rotation angle between the executed and the planned attitude (geodesic, degrees) and the
  quaternion components (never Euler angles, which spike near pitch ±π/2); δ(t) against ρ*;
* :func:`estimate_figure` — per run, the verdict estimator's d̂ against ±α*·D̄ per axis (the bound shaded);
* :func:`true_disturbance_figure` — per simulated run, the true external disturbance d_true against ±S·α*·D̄;
* :func:`inputs_figure` — per run, the applied wrench against U (dotted) and U ⊖ α*·K(x)·D (dashed).

Every trace holds at most :data:`MAX_POINTS` points (:func:`decimate` keeps each bucket's minimum and maximum,
so peaks survive) as float32, which keeps a report of two 80 s runs at 100 Hz near 1 MB of data.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from spaceval.conventions import WRENCH_AXES
from spaceval.models.quaternion import quat_from_euler
from spaceval.report.labels import Box2D, place_labels
from spaceval.spec.attitude import QUAT_DIMS, rotate_vectors
from spaceval.spec.formula import POSE_DIMS, regions_used

if TYPE_CHECKING:
    from spaceval.mission import Mission

MAX_POINTS = 2000
COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b")
RUN_COLORS = {"underwater": "#1f77b4", "space": "#ff7f0e"}
UNITS = ("N", "N", "N", "N·m", "N·m", "N·m")
AXIS_LABEL = {"Fx": "F_x", "Fy": "F_y", "Fz": "F_z", "tx": "τ_x", "ty": "τ_y", "tz": "τ_z"}


def decimate(y: np.ndarray, n: int = MAX_POINTS) -> np.ndarray:
    """Indices of at most ``n`` samples of ``y`` (1-D, or 2-D: per row the max |y| decides) that keep the first
    and last sample and each bucket's minimum and maximum (min–max decimation: a peak is never dropped)."""
    y = np.asarray(y, float)
    m = y.shape[0]
    if m <= n:
        return np.arange(m)
    v = y if y.ndim == 1 else np.max(np.where(np.isnan(y), -np.inf, np.abs(y)), axis=1)
    buckets = max(1, (n - 2) // 2)
    edges = np.unique(np.linspace(0, m, buckets + 1).astype(int))
    starts = edges[:-1]
    bid = np.repeat(np.arange(starts.size), np.diff(edges))
    picks = [np.array([0, m - 1])]
    for vv, red in ((np.where(np.isnan(v), -np.inf, v), np.maximum), (np.where(np.isnan(v), np.inf, v), np.minimum)):
        ext = red.reduceat(vv, starts)
        hit = np.flatnonzero(vv == ext[bid])
        _, first = np.unique(bid[hit], return_index=True)  # the first sample of each bucket at its extreme
        picks.append(hit[first])
    return np.unique(np.concatenate(picks))


def _f32(a: Any) -> np.ndarray:
    return np.asarray(a, dtype=np.float32)


@dataclass
class RunData:
    """One run's arrays for the figures (times on the run's own mission clock)."""

    role: str
    platform: str
    planar: bool
    t: np.ndarray  # (n,) executed pose times [s]
    pos: np.ndarray  # (n, 3) [m]
    q: np.ndarray  # (n, 4) executed attitude [qw qx qy qz], signed like the plan's
    yaw: np.ndarray  # (n,) [rad], in the plan's branch
    plan_t: np.ndarray  # (k,) knot times [s]
    plan_pose: np.ndarray  # (k, 6) x y z roll pitch yaw
    plan_q: np.ndarray  # (n, 4) the plan's attitude at ``t`` (Euler angles linear between knots, as δ takes it)
    attitude_error_deg: np.ndarray  # (n,) geodesic angle between executed and planned attitude [deg]
    delta: np.ndarray  # (n,) L∞ deviation over φ's dimensions (δ is its maximum)
    rho: float  # the plan's ρ*
    t_cmd: np.ndarray  # (m,) controller times
    u: np.ndarray  # (m, 6) applied body wrench
    u_bar: np.ndarray  # (6,) |U| half-widths
    u_tight: np.ndarray  # (m, 6) U ⊖ α*·K(x)·D half-widths
    axes_used: tuple[int, ...]
    t_est: np.ndarray  # (e,) estimator times
    d_hat: np.ndarray  # (e, 6) the verdict estimator's d̂
    d_bound: np.ndarray  # (6,) α*·D̄
    alpha: float
    t_true: np.ndarray | None = None  # plant times of d_true (None: not simulated, e.g. a recording)
    d_true: np.ndarray | None = None  # (n', 6) true external disturbance (d-convention: F world, τ body)
    scale: float | None = None  # the disturbance scale S asked for
    marks: list[tuple[float, str]] = field(default_factory=list)  # (t, label): vertical lines

    @property
    def label(self) -> str:
        return f"{self.role} ({self.platform})"


def run_data(scenario: Any, log: Any, verdict: Any, scale: float | None = None) -> RunData:
    """The figures' data of one run (module docstring); ``scale``: S when the scenario does not record it."""
    from spaceval.report.figures import run_panel

    sc = scenario
    p = run_panel(sc, log, verdict)
    t = np.asarray(p.t, float)
    plant = log.plant
    d_true = np.asarray(plant["d_true"], float) if "d_true" in plant else None
    s = getattr(sc, "requested_scale", None)
    return RunData(
        role=sc.role, platform=sc.platform.name, planar=bool(sc.mission.planar), t=t, pos=p.pos, q=p.q,
        yaw=np.asarray(p.rpy[:, 2], float), plan_t=np.asarray(sc.plan_t, float),
        plan_pose=np.asarray(sc.plan_pose, float), plan_q=p.plan_q, attitude_error_deg=p.attitude_error_deg,
        delta=np.asarray(p.delta, float), rho=float(p.rho), t_cmd=np.asarray(p.t_cmd, float),
        u=np.asarray(p.wrench, float), u_bar=np.asarray(p.u_bar, float), u_tight=np.asarray(p.u_tight, float),
        axes_used=tuple(p.axes_used), t_est=np.asarray(p.t_est, float), d_hat=np.asarray(p.d_hat, float),
        d_bound=np.asarray(p.d_bound, float), alpha=float(sc.alpha),
        t_true=None if d_true is None else np.asarray(plant.t, float), d_true=d_true,
        scale=s if s is not None else scale)


# --- regions ----------------------------------------------------------------------------------------------------


def _rgb(color: str, default: str = "lightgray") -> tuple[int, int, int]:
    from matplotlib.colors import to_rgb

    try:
        r, g, b = to_rgb(color or default)
    except ValueError:
        r, g, b = to_rgb(default)
    return int(r * 255), int(g * 255), int(b * 255)


def _rgba(color: str, alpha: float) -> str:
    r, g, b = _rgb(color)
    return f"rgba({r},{g},{b},{alpha})"


def region_boxes(mission: Mission, a: str, b: str, names: Sequence[str] | None = None) -> list[tuple[str, Box2D]]:
    """(name, box) of the regions (default: those φ uses) in the ``a``–``b`` plane; a region that does not
    constrain ``b`` spans the workspace along it (as the Matplotlib figures draw it)."""
    out = []
    for name in names if names is not None else regions_used(mission.spec):
        r = mission.regions[name]
        if a not in r.dims:
            continue
        ia = r.dims.index(a)
        if b in r.dims:
            ib = r.dims.index(b)
            lo_b, hi_b = r.lower[ib], r.upper[ib]
        else:
            lo_b, hi_b = mission.workspace.get(b, (-1.0, 1.0))
        out.append((name, Box2D(r.label or name, float(r.lower[ia]), float(r.upper[ia]), float(lo_b),
                                float(hi_b))))
    return out


def _spans(boxes: Sequence[Box2D], mission: Mission, a: str, b: str, extra: Sequence[np.ndarray] = ()
           ) -> tuple[tuple[float, float], tuple[float, float]]:
    los_a = [bx.lo_a for bx in boxes] + [float(np.nanmin(e[:, 0])) for e in extra if len(e)]
    his_a = [bx.hi_a for bx in boxes] + [float(np.nanmax(e[:, 0])) for e in extra if len(e)]
    los_b = [bx.lo_b for bx in boxes] + [float(np.nanmin(e[:, 1])) for e in extra if len(e)]
    his_b = [bx.hi_b for bx in boxes] + [float(np.nanmax(e[:, 1])) for e in extra if len(e)]
    if a in mission.workspace:
        los_a.append(mission.workspace[a][0])
        his_a.append(mission.workspace[a][1])
    if b in mission.workspace:
        los_b.append(mission.workspace[b][0])
        his_b.append(mission.workspace[b][1])
    return (min(los_a, default=0.0), max(his_a, default=1.0)), (min(los_b, default=0.0), max(his_b, default=1.0))


def region_label_positions(mission: Mission, a: str, b: str, extra: Sequence[np.ndarray] = ()
                           ) -> dict[str, tuple[float, float]]:
    """Where each region's label goes in the ``a``–``b`` plane (no two overlap; :func:`place_labels`)."""
    named = region_boxes(mission, a, b)
    boxes = [bx for _, bx in named]
    span_a, span_b = _spans(boxes, mission, a, b, extra)
    return {n: p for (n, _), p in zip(named, place_labels(boxes, span_a, span_b), strict=True)}


# --- figures ----------------------------------------------------------------------------------------------------


def _go() -> Any:
    import plotly.graph_objects as go

    return go


def _layout(fig: Any, title: str, height: int, legend_top: bool = False) -> Any:
    """Title, size, style; the legend above the plot (``legend_top``) or below it (figures with subplots, whose
    titles sit where a legend above would go)."""
    # no named template (building "plotly_white" costs more than the figure): its few settings by hand
    fig.update_layout(title={"text": title, "x": 0.01, "xanchor": "left", "font": {"size": 15}}, height=height,
                      template="none", plot_bgcolor="white", paper_bgcolor="white",
                      font={"family": "system-ui, sans-serif", "size": 12, "color": "#2a3f5f"},
                      margin={"l": 60, "r": 20, "t": 60, "b": 45 if legend_top else 105},
                      legend=({"orientation": "h", "yanchor": "bottom", "y": 1.0, "x": 1.0, "xanchor": "right"}
                              if legend_top else
                              {"orientation": "h", "yanchor": "top", "y": -72 / height, "x": 0.0, "xanchor": "left"}),
                      hovermode="closest")
    grid = {"gridcolor": "#e8e8e8", "zerolinecolor": "#c8c8c8", "linecolor": "#bbb", "showline": True}
    fig.update_xaxes(**grid)
    fig.update_yaxes(**grid)
    return fig


def paths_figure(mission: Mission, plan_pose: np.ndarray, runs: Sequence[RunData], plane: tuple[str, str] = ("x", "y"),
                 plan_t: np.ndarray | None = None) -> Any:
    """The plan and the executed paths over the regions in one plane (module docstring)."""
    go = _go()
    a, b = plane
    ia, ib = POSE_DIMS.index(a), POSE_DIMS.index(b)
    fig = go.Figure()
    named = region_boxes(mission, a, b)
    boxes = [bx for _, bx in named]
    paths = [plan_pose[:, [ia, ib]]] + [r.pos[:, [ia, ib]] for r in runs]
    span_a, span_b = _spans(boxes, mission, a, b, paths)
    pos = place_labels(boxes, span_a, span_b)
    for (name, bx), (lx, ly) in zip(named, pos, strict=True):
        reg = mission.regions[name]
        obst = name in mission.obstacles
        fig.add_shape(type="rect", x0=bx.lo_a, x1=bx.hi_a, y0=bx.lo_b, y1=bx.hi_b, layer="below",
                      fillcolor=_rgba(reg.color, 0.45 if obst else 0.28),
                      line={"color": "black" if obst else "rgba(0,0,0,0.6)", "width": 1.6 if obst else 0.8,
                            "dash": "dash" if obst else "solid"})
        fig.add_annotation(x=lx, y=ly, text=bx.label + (" (obstacle)" if obst else ""), showarrow=False,
                           font={"size": 11}, bgcolor="rgba(255,255,255,0.65)")
    if a in mission.workspace and b in mission.workspace:
        (x0, x1), (y0, y1) = mission.workspace[a], mission.workspace[b]
        fig.add_shape(type="rect", x0=x0, x1=x1, y0=y0, y1=y1, layer="below",
                      line={"color": "gray", "dash": "dot", "width": 1})
    hover = f"{a} = %{{x:.3f}} m<br>{b} = %{{y:.3f}} m<br>t = %{{customdata:.2f}} s<extra>%{{fullData.name}}</extra>"
    pt = plan_t if plan_t is not None else np.arange(plan_pose.shape[0], dtype=float)
    plan_marker: dict[str, Any] = {"size": 5, "color": "black"}
    if mission.planar and plane == ("x", "y"):  # heading arrows at the knots (marker angle: clockwise from up)
        plan_marker = {"size": 9, "color": "black", "symbol": "arrow", "angle": _f32(90 - np.degrees(plan_pose[:, 5]))}
    fig.add_trace(go.Scatter(x=_f32(plan_pose[:, ia]), y=_f32(plan_pose[:, ib]), customdata=_f32(pt),
                             mode="lines+markers", name="plan (knots)", line={"color": "black", "dash": "dot"},
                             marker=plan_marker, hovertemplate=hover))
    for r in runs:
        k = decimate(r.pos[:, [ia, ib]])
        c = RUN_COLORS.get(r.role, COLORS[2])
        fig.add_trace(go.Scatter(x=_f32(r.pos[k, ia]), y=_f32(r.pos[k, ib]), customdata=_f32(r.t[k]), mode="lines",
                                 name=f"executed, {r.label}", line={"color": c, "width": 2}, hovertemplate=hover,
                                 legendgroup=r.role))
        if mission.planar and plane == ("x", "y"):
            step = max(1, int(round(2.0 / max(float(np.median(np.diff(r.t))) if r.t.size > 1 else 1.0, 1e-6))))
            h = slice(None, None, step)
            fig.add_trace(go.Scatter(x=_f32(r.pos[h, 0]), y=_f32(r.pos[h, 1]), customdata=_f32(r.t[h]),
                                     mode="markers", name=f"heading, {r.role}", legendgroup=r.role,
                                     showlegend=False, hovertemplate=hover,
                                     marker={"symbol": "arrow", "size": 8, "color": c,
                                             "angle": _f32(90 - np.degrees(r.yaw[h]))}))
    _layout(fig, f"Plan and executed paths over the regions ({a}–{b})", 520, legend_top=True)
    fig.update_xaxes(title_text=f"{a} [m]", range=_pad(span_a))
    fig.update_yaxes(title_text=f"{b} [m]", range=_pad(span_b), scaleanchor="x", scaleratio=1)
    return fig


def _pad(span: tuple[float, float], frac: float = 0.04) -> list[float]:
    w = span[1] - span[0]
    return [span[0] - frac * w, span[1] + frac * w]


def _box_vertices(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """The 8 corners, index = 4·(z high) + 2·(y high) + (x high)."""
    return np.array([[(lo, hi)[(i >> 0) & 1][0], (lo, hi)[(i >> 1) & 1][1], (lo, hi)[(i >> 2) & 1][2]]
                     for i in range(8)])


def box_faces() -> tuple[list[int], list[int], list[int]]:
    """Triangles (i, j, k) of a box's six faces over :func:`_box_vertices`' corners."""
    # faces: z-low (0,1,3,2), z-high (4,5,7,6), y-low (0,1,5,4), y-high (2,3,7,6), x-low (0,2,6,4), x-high (1,3,7,5)
    quads = [(0, 1, 3, 2), (4, 5, 7, 6), (0, 1, 5, 4), (2, 3, 7, 6), (0, 2, 6, 4), (1, 3, 7, 5)]
    i, j, k = [], [], []
    for q0, q1, q2, q3 in quads:
        i += [q0, q0]
        j += [q1, q2]
        k += [q2, q3]
    return i, j, k


def paths3d_figure(mission: Mission, plan_pose: np.ndarray, runs: Sequence[RunData],
                   plan_t: np.ndarray | None = None, camera: tuple[float, float, float] = (1.0, 0.0, 0.0)) -> Any:
    """3-D view: the regions as boxes, the plan with its camera axis, the executed paths (module docstring)."""
    go = _go()
    fig = go.Figure()
    fi, fj, fk = box_faces()
    labels_x, labels_y, labels_z, labels = [], [], [], []
    for name in regions_used(mission.spec):
        r = mission.regions[name]
        if not all(d in r.dims for d in ("x", "y", "z")):
            continue
        lo = np.array([r.lower[r.dims.index(d)] for d in "xyz"])
        hi = np.array([r.upper[r.dims.index(d)] for d in "xyz"])
        v = _box_vertices(lo, hi)
        obst = name in mission.obstacles
        rgb = "rgb({},{},{})".format(*_rgb(r.color))
        fig.add_trace(go.Mesh3d(x=_f32(v[:, 0]), y=_f32(v[:, 1]), z=_f32(v[:, 2]), i=fi, j=fj, k=fk, color=rgb,
                                opacity=0.55 if obst else 0.22, name=f"{r.label or name}{' (obstacle)' if obst else ''}",
                                flatshading=True, showlegend=False,
                                hovertemplate=(f"{name}: x [{lo[0]:.3g}, {hi[0]:.3g}], y [{lo[1]:.3g}, {hi[1]:.3g}], "
                                               f"z [{lo[2]:.3g}, {hi[2]:.3g}]<extra></extra>")))
        labels_x.append(float((lo[0] + hi[0]) / 2))
        labels_y.append(float((lo[1] + hi[1]) / 2))
        labels_z.append(float(hi[2] + 0.08))
        labels.append(r.label or name)
    if labels:
        fig.add_trace(go.Scatter3d(x=labels_x, y=labels_y, z=labels_z, text=labels, mode="text", name="regions",
                                   showlegend=False, hoverinfo="skip", textfont={"size": 11}))
    pt = plan_t if plan_t is not None else np.arange(plan_pose.shape[0], dtype=float)
    hover = "x %{x:.3f}, y %{y:.3f}, z %{z:.3f} m<br>t = %{customdata:.2f} s<extra>%{fullData.name}</extra>"
    fig.add_trace(go.Scatter3d(x=_f32(plan_pose[:, 0]), y=_f32(plan_pose[:, 1]), z=_f32(plan_pose[:, 2]),
                               customdata=_f32(pt), mode="lines+markers", name="plan (knots)",
                               line={"color": "black", "width": 3, "dash": "dot"}, marker={"size": 2, "color": "black"},
                               hovertemplate=hover))
    q_plan = np.asarray(quat_from_euler(plan_pose[:, 3:6]), float).reshape(-1, 4)
    cam = rotate_vectors(q_plan, np.asarray(camera, float))
    step = max(1, plan_pose.shape[0] // 30)
    s = slice(None, None, step)
    ext = np.ptp(plan_pose[:, :3], axis=0).max() if plan_pose.shape[0] > 1 else 1.0
    arrow = 0.05 * max(float(ext), 1.0)  # cone length [m] ("raw": the vector's own length in data units)
    fig.add_trace(go.Cone(x=_f32(plan_pose[s, 0]), y=_f32(plan_pose[s, 1]), z=_f32(plan_pose[s, 2]),
                          u=_f32(arrow * cam[s, 0]), v=_f32(arrow * cam[s, 1]), w=_f32(arrow * cam[s, 2]), anchor="tail",
                          sizemode="raw", sizeref=1.0, showscale=False, colorscale=[[0, "black"], [1, "black"]],
                          name="plan camera axis (body +x)", showlegend=True, hoverinfo="skip"))
    for r in runs:
        k = decimate(r.pos)
        fig.add_trace(go.Scatter3d(x=_f32(r.pos[k, 0]), y=_f32(r.pos[k, 1]), z=_f32(r.pos[k, 2]), customdata=_f32(r.t[k]),
                                   mode="lines", name=f"executed, {r.label}",
                                   line={"color": RUN_COLORS.get(r.role, COLORS[2]), "width": 4}, hovertemplate=hover))
    _layout(fig, "Plan and executed paths in 3-D (regions as boxes; drag to rotate)", 640, legend_top=True)
    fig.update_layout(scene={"aspectmode": "data", "xaxis": {"title": {"text": "x [m]"}},
                             "yaxis": {"title": {"text": "y [m]"}}, "zaxis": {"title": {"text": "z [m]"}}},
                      margin={"l": 0, "r": 0, "t": 60, "b": 0})
    return fig


def _subplots(rows: int, cols: int, titles: Sequence[str], shared_x: bool = True) -> Any:
    from plotly.subplots import make_subplots

    return make_subplots(rows=rows, cols=cols, shared_xaxes=shared_x, subplot_titles=list(titles),
                         vertical_spacing=0.09 if rows > 2 else 0.14, horizontal_spacing=0.07)


def _line(go: Any, t: np.ndarray, y: np.ndarray, name: str, color: str, unit: str, dash: str | None = None,
          group: str | None = None, show: bool = True, width: float = 1.5) -> Any:
    k = decimate(y)
    return go.Scatter(x=_f32(t[k]), y=_f32(y[k]), mode="lines", name=name, legendgroup=group or name,
                      showlegend=show, line={"color": color, "dash": dash, "width": width},
                      hovertemplate=f"t = %{{x:.2f}} s<br>{name} = %{{y:.4g}} {unit}<extra></extra>")


def _band(go: Any, t0: float, t1: float, bound: float, name: str, color: str, show: bool) -> Any:
    return go.Scatter(x=[t0, t1, t1, t0, t0], y=[bound, bound, -bound, -bound, bound], mode="lines", fill="toself",
                      fillcolor=color, line={"width": 0}, name=name, legendgroup=name, showlegend=show,
                      hoverinfo="skip")


def _hlines(go: Any, t0: float, t1: float, bound: float, name: str, color: str, dash: str, show: bool) -> Any:
    """±bound as one trace (two segments)."""
    return go.Scatter(x=[t0, t1, None, t0, t1], y=[bound, bound, None, -bound, -bound], mode="lines", name=name,
                      legendgroup=name, showlegend=show, line={"color": color, "dash": dash, "width": 1.2},
                      hovertemplate=f"{name}: ±{bound:.4g}<extra></extra>")


def _marks(fig: Any, r: RunData) -> None:
    for t, text in r.marks:
        if t is None or not np.isfinite(t):
            continue
        fig.add_vline(x=float(t), line={"color": "#c00", "dash": "dash", "width": 1}, row="all", col="all")
        fig.add_annotation(x=float(t), y=1.0, yref="paper", text=text, showarrow=False, xanchor="left",
                           font={"size": 10, "color": "#c00"}, bgcolor="rgba(255,255,255,0.7)")


def pose_figure(r: RunData) -> Any:
    """The executed pose against the plan, and δ(t) against ρ* (module docstring)."""
    go = _go()
    if r.planar:
        titles = ["position x, y [m] (plan dotted)", "yaw [rad] (plan dotted)", "δ(t): L∞ deviation from the plan over φ's dimensions, against ρ*"]
    else:
        titles = ["position x, y, z [m] (plan dotted)",
                  "attitude error: rotation angle between executed and planned attitude [deg]",
                  "attitude quaternion qw, qx, qy, qz (plan dotted)",
                  "δ(t): L∞ deviation from the plan over φ's dimensions, against ρ*"]
    fig = _subplots(len(titles), 1, titles)
    names = ("x", "y") if r.planar else ("x", "y", "z")
    for i, n in enumerate(names):
        fig.add_trace(_line(go, r.t, r.pos[:, i], n, COLORS[i], "m", group=n), row=1, col=1)
        fig.add_trace(go.Scatter(x=_f32(r.plan_t), y=_f32(r.plan_pose[:, i]), mode="lines+markers", name=f"{n} plan",
                                 legendgroup=n, showlegend=False, line={"color": COLORS[i], "dash": "dot", "width": 1},
                                 marker={"size": 3},
                                 hovertemplate=f"t = %{{x:.2f}} s<br>{n} plan = %{{y:.4g}} m<extra></extra>"), row=1, col=1)
    row = 2
    if r.planar:
        fig.add_trace(_line(go, r.t, r.yaw, "yaw", COLORS[3], "rad"), row=2, col=1)
        fig.add_trace(go.Scatter(x=_f32(r.plan_t), y=_f32(r.plan_pose[:, 5]), mode="lines+markers", name="yaw plan",
                                 legendgroup="yaw", showlegend=False, line={"color": COLORS[3], "dash": "dot", "width": 1},
                                 marker={"size": 3},
                                 hovertemplate="t = %{x:.2f} s<br>yaw plan = %{y:.4g} rad<extra></extra>"), row=2, col=1)
        row = 3
    else:
        fig.add_trace(_line(go, r.t, r.attitude_error_deg, "attitude error", COLORS[3], "°"), row=2, col=1)
        for i, n in enumerate(QUAT_DIMS):
            fig.add_trace(_line(go, r.t, r.q[:, i], n, COLORS[i], ""), row=3, col=1)
            fig.add_trace(_line(go, r.t, r.plan_q[:, i], f"{n} plan", COLORS[i], "", dash="dot", group=n, show=False,
                                width=1), row=3, col=1)
        fig.update_yaxes(range=[-1.05, 1.05], row=3, col=1)
        row = 4
    fig.add_trace(_line(go, r.t, r.delta, "δ(t)", "#9467bd", "m or rad"), row=row, col=1)
    if np.isfinite(r.rho) and r.t.size:
        fig.add_trace(go.Scatter(x=[float(r.t[0]), float(r.t[-1])], y=[r.rho, r.rho], mode="lines", name="ρ* (plan)",
                                 line={"color": "black", "dash": "dot", "width": 1.2},
                                 hovertemplate=f"ρ* = {r.rho:.4g}<extra></extra>"), row=row, col=1)
    if r.delta.size:
        k = int(np.argmax(r.delta))
        fig.add_trace(go.Scatter(x=[float(r.t[k])], y=[float(r.delta[k])], mode="markers", name="δ (max)",
                                 marker={"color": "#9467bd", "size": 9, "symbol": "x"},
                                 hovertemplate="δ = %{y:.4g} at t = %{x:.2f} s<extra></extra>"), row=row, col=1)
    fig.update_xaxes(title_text="t [s]", row=row, col=1)
    _marks(fig, r)
    return _layout(fig, f"{r.label}: executed pose against the plan", 260 * row + 60)


def _wrench_grid() -> Any:
    return _subplots(2, 3, [f"{AXIS_LABEL[a]} [{u}]" for a, u in zip(WRENCH_AXES, UNITS, strict=True)])


def estimate_figure(r: RunData) -> Any:
    """d̂ of the verdict's estimator against ±α*·D̄ per axis (bound shaded)."""
    go = _go()
    fig = _wrench_grid()
    t0, t1 = (float(r.t_est[0]), float(r.t_est[-1])) if r.t_est.size else (0.0, 1.0)
    for j, ax in enumerate(WRENCH_AXES):
        row, col = j // 3 + 1, j % 3 + 1
        fig.add_trace(_band(go, t0, t1, float(r.d_bound[j]), "inside ±α*·D̄", "rgba(44,160,44,0.16)", j == 0),
                      row=row, col=col)
        fig.add_trace(_line(go, r.t_est, r.d_hat[:, j], f"d̂ {AXIS_LABEL[ax]}", COLORS[j % 3], UNITS[j],
                            group="d̂", show=j == 0).update(name="d̂" if j == 0 else f"d̂ {AXIS_LABEL[ax]}"),
                      row=row, col=col)
        fig.update_xaxes(title_text="t [s]", row=2, col=col)
    _marks(fig, r)
    return _layout(fig, f"{r.label}: estimated disturbance d̂ against ±α*·D̄ (shaded; F world frame, τ body)", 560)


def true_disturbance_figure(r: RunData) -> Any | None:
    """The true external disturbance against ±S·α*·D̄ (dashed) and ±α*·D̄ (shaded); None without d_true."""
    if r.d_true is None or r.t_true is None:
        return None
    go = _go()
    fig = _wrench_grid()
    t0, t1 = (float(r.t_true[0]), float(r.t_true[-1])) if r.t_true.size else (0.0, 1.0)
    for j, ax in enumerate(WRENCH_AXES):
        row, col = j // 3 + 1, j % 3 + 1
        fig.add_trace(_band(go, t0, t1, float(r.d_bound[j]), "±α*·D̄", "rgba(44,160,44,0.10)", j == 0),
                      row=row, col=col)
        if r.scale is not None:
            fig.add_trace(_hlines(go, t0, t1, float(r.scale * r.d_bound[j]), f"±S·α*·D̄ (S = {r.scale:.3g})",
                                  "#555", "dash", j == 0), row=row, col=col)
        fig.add_trace(_line(go, r.t_true, r.d_true[:, j], "d_true" if j == 0 else f"d_true {AXIS_LABEL[ax]}",
                            COLORS[j % 3], UNITS[j], group="d_true", show=j == 0), row=row, col=col)
        fig.update_xaxes(title_text="t [s]", row=2, col=col)
    return _layout(fig, f"{r.label}: true external disturbance d_true against ±S·α*·D̄ (dashed)", 560)


def inputs_figure(r: RunData) -> Any:
    """The applied wrench against U (dotted) and U ⊖ α*·K(x)·D (dashed), per axis the run uses."""
    go = _go()
    fig = _wrench_grid()
    t0, t1 = (float(r.t_cmd[0]), float(r.t_cmd[-1])) if r.t_cmd.size else (0.0, 1.0)
    first = True
    for j, ax in enumerate(WRENCH_AXES):
        row, col = j // 3 + 1, j % 3 + 1
        if j not in r.axes_used:
            fig.add_annotation(text="not used by this platform", showarrow=False, row=row, col=col,
                               x=(t0 + t1) / 2, y=0, font={"color": "#888"})
            continue
        fig.add_trace(_hlines(go, t0, t1, float(r.u_bar[j]), "±Ū (U)", "black", "dot", first), row=row, col=col)
        tight = np.concatenate([r.u_tight[:, j], [np.nan], -r.u_tight[:, j]])
        tt = np.concatenate([r.t_cmd, [np.nan], r.t_cmd])
        k = np.concatenate([decimate(r.u_tight[:, j], MAX_POINTS // 2),
                            r.t_cmd.size + 1 + decimate(r.u_tight[:, j], MAX_POINTS // 2)])
        k = np.sort(np.concatenate([k, [r.t_cmd.size]]))
        fig.add_trace(go.Scatter(x=_f32(tt[k]), y=_f32(tight[k]), mode="lines", name="±(U ⊖ α*·K·D)",
                                 legendgroup="tight", showlegend=first, line={"color": "#888", "dash": "dash", "width": 1},
                                 hovertemplate="t = %{x:.2f} s<br>U ⊖ α*KD: %{y:.4g}<extra></extra>"),
                      row=row, col=col)
        fig.add_trace(_line(go, r.t_cmd, r.u[:, j], "u" if first else f"u {AXIS_LABEL[ax]}", COLORS[j % 3], UNITS[j],
                            group="u", show=first), row=row, col=col)
        first = False
        fig.update_xaxes(title_text="t [s]", row=2, col=col)
    return _layout(fig, f"{r.label}: applied wrench u against U (dotted) and U ⊖ α*·K(x)·D (dashed)", 560)



@dataclass(frozen=True)
class Plot:
    """One figure of a report: its element id, caption (HTML), the Plotly figure and ``2d`` or ``3d`` (WebGL)."""

    id: str
    caption: str
    figure: Any
    kind: str = "2d"


def _run_marks(r: RunData, entry: dict[str, Any] | None) -> None:
    """Vertical lines at the deciding time of a failed φ and at the first exceedance of α*·D."""
    if not entry:
        return
    crit = entry.get("critical") or {}
    if entry.get("verdict") != "PASS" and isinstance(crit.get("time"), (int, float)) and entry.get("satisfied") is False:
        r.marks.append((float(crit["time"]), f"φ decided: {crit.get('formula', '')}"))
    t = entry.get("first_exceedance_s")
    if isinstance(t, (int, float)):
        r.marks.append((float(t), f"d̂ leaves α*·D ({entry.get('first_exceedance_axis')})"))


def report_plots(mission: Mission, plan_t: np.ndarray, plan_pose: np.ndarray, runs: dict[str, RunData],
                 summary: dict[str, Any] | None = None) -> dict[str, list[Plot]]:
    """Every figure of a run report: ``paths`` (the planes, and the 3-D view of a 3-D mission) and per run role
    its pose, d̂, d_true (simulated runs) and inputs figures. ``summary`` (``summary.json``) marks the deciding
    time of a violated φ and the first exceedance in the time series."""
    out: dict[str, list[Plot]] = {"paths": []}
    rs = list(runs.values())
    for r in rs:
        _run_marks(r, (summary or {}).get(r.role))
    planes = [("x", "y")] if mission.planar else [("x", "y"), ("x", "z")]
    for a, b in planes:
        out["paths"].append(Plot(f"paths-{a}{b}", f"The plan (knots, black) and the executed paths over the regions, "
                                 f"{a}–{b} plane. Hover for the time; drag to zoom, double-click to reset.",
                                 paths_figure(mission, plan_pose, rs, (a, b), plan_t)))
    if not mission.planar:
        out["paths"].append(Plot("paths-3d", "3-D view: regions as boxes (the obstacle darker), the plan with its "
                                 "camera axis (cones), the executed paths. Drag to rotate, scroll to zoom.",
                                 paths3d_figure(mission, plan_pose, rs, plan_t), "3d"))
    for role, r in runs.items():
        figs = [Plot(f"{role}-pose", "Executed pose against the plan; last panel δ(t), whose maximum is δ, against "
                     "the plan's ρ*." + ("" if r.planar else " The attitude is shown as the rotation angle between the "
                                         "executed and the planned attitude and as quaternion components (no Euler "
                                         "angles: they are singular at pitch ±π/2)."), pose_figure(r)),
                Plot(f"{role}-dhat", "The verdict estimator's disturbance estimate d̂ per axis against the claim's "
                     "bound ±α*·D̄ (shaded): the premise holds while every axis stays inside.", estimate_figure(r))]
        true = true_disturbance_figure(r)
        if true is not None:
            figs.append(Plot(f"{role}-dtrue", "The true external disturbance the plant applied (d-convention: force in "
                             "the world frame, torque in the body frame) against ±S·α*·D̄ (dashed) and ±α*·D̄ (shaded).",
                             true))
        figs.append(Plot(f"{role}-inputs", "The applied body wrench per axis against the input set U (dotted) and "
                         "the attitude-dependent tightened set U ⊖ α*·K(x)·D (dashed).", inputs_figure(r)))
        out[role] = figs
    return out
