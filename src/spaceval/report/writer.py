"""The one writer of a validation's run directory: :func:`write_outputs` (a :class:`ValidationResult` in,
files out), and :func:`validate`, the job from a mission file to a written directory.

Files written into the directory it is given (``spaceval validate`` creates it):

    plan/plan.csv, plan.npz, summary.json, plan.png               (as `spaceval plan` writes them)
    plan/underwater_plan.csv/.npz, mapping.json                   (as `spaceval map` writes them)
    underwater.mcap/.npz, space.mcap/.npz                         (closed-loop runs; ``options.logs``)
    underwater.png, space.png                                     (Matplotlib panels; ``options.figures``)
    index.html                                                    (the standalone interactive report:
                                                                   plotly.js and every figure embedded)
    summary.json                                                  (the verdict's, last)

Figures are drawn on :class:`matplotlib.figure.Figure` objects that are not registered with pyplot, so
writing never picks or switches a backend (a notebook keeps its inline plots).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from spaceval.errors import SpacevalError
from spaceval.jsonio import to_json
from spaceval.mapping.io import write_mapping
from spaceval.mission import Mission, load_mission
from spaceval.planning.plan_io import write_plan
from spaceval.planning.planner import PlanResult, attitude_predicates
from spaceval.report.figures import draw_plan, draw_run, run_panel
from spaceval.report.html import run_plots, write_report
from spaceval.report.log_io import write_mcap, write_npz
from spaceval.validation.pipeline import (
    Prepared,
    RunResult,
    ValidateOptions,
    ValidationResult,
    run_validation,
)
from spaceval.validation.scenario import Progress


def save_plan_figure(plan: PlanResult, mission: Mission, path: str | Path) -> Path:
    """Save :func:`~spaceval.report.figures.draw_plan` to ``path`` (format from the suffix)."""
    n = 1 if mission.planar else 2
    fig = Figure(figsize=(7 * n, 4.2))
    draw_plan(plan, mission, fig.subplots(1, n, squeeze=False)[0])
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    return Path(path)


def save_run_figure(run: RunResult, path: str | Path) -> Path:
    """Save the five-panel figure of one run (:func:`~spaceval.report.figures.draw_run`) to ``path``."""
    fig = Figure(figsize=(15, 8.5), layout="constrained")
    draw_run(run_panel(run.scenario, run.log, run.verdict), run.scenario.mission, fig)
    fig.savefig(path, dpi=110)
    return Path(path)


def _figures3d(result: ValidationResult, out: Path, files: list[str]) -> dict[str, str]:
    """The 3-D trajectory and attitude figures (spaceval.report.figures3d) of the plan and of each run."""
    from spaceval.report.figures3d import attitude_figure, trajectory_figure

    mission, res = result.mission, result.plan
    figs = {}
    pose = res.pose()
    trajectory_figure(mission, res.t, pose, out / "plan" / "plan3d.png", title=f"{mission.name}: space plan")
    figs["Space plan in 3-D with the camera axis"] = "plan/plan3d.png"
    files.append("plan/plan3d.png")
    for name, run in result.runs.items():
        x = run.log.plant["x_true"]
        t_plan = run.scenario.plan_t
        scale = result.mapping.scaling.scale if name == "underwater" else 1.0
        v = run.verdict.as_dict()
        head = (f"{name}: {run.scenario.platform.name} — verdict {v['verdict']}, δ = {v['delta']:.3f}, "
                f"ρ(plan) = {res.rho:.3f}")
        trajectory_figure(mission, t_plan, pose, out / f"{name}3d.png", run.log.plant.t, x[:, 0:3], x[:, 3:7],
                          title=head)
        attitude_figure(mission, t_plan, pose, out / f"{name}_attitude.png", run.log.plant.t, x[:, 3:7], scale,
                        title=head)
        figs[f"{name.capitalize()} run in 3-D"] = f"{name}3d.png"
        figs[f"{name.capitalize()} run: attitude and pointing per view window"] = f"{name}_attitude.png"
        files += [f"{name}3d.png", f"{name}_attitude.png"]
    return figs


def write_outputs(result: ValidationResult, out_dir: str | Path) -> dict[str, Any]:
    """Write ``result`` into ``out_dir`` (created if missing; see the module docstring); returns the summary
    written to ``summary.json`` (``result.summary()`` with the list of files)."""
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SpacevalError(f"cannot create the output directory ({exc})", where=str(out)) from None
    opts, mission, res = result.options, result.mission, result.plan
    plan_dir = out / "plan"
    fig_writer = (lambda p: save_plan_figure(res, mission, p)) if opts.figures else None
    write_plan(res, plan_dir, mission, result.certification.as_dict(), figure=fig_writer)
    write_mapping(result.mapping, plan_dir)
    files = [f"plan/{f}" for f in ("plan.csv", "plan.npz", "summary.json", "underwater_plan.csv",
                                   "underwater_plan.npz", "mapping.json")]
    figures: dict[str, str] = {}
    if opts.figures:
        files.append("plan/plan.png")
        figures["Space plan (eq. 14) with its regions"] = "plan/plan.png"
    for name, run in result.runs.items():
        if opts.logs:
            write_npz(run.log, out / f"{name}.npz")
            write_mcap(run.log, out / f"{name}.mcap")
            files += [f"{name}.npz", f"{name}.mcap"]
        if opts.figures:
            p = save_run_figure(run, out / f"{name}.png")
            figures[f"{name.capitalize()} run ({run.scenario.platform.name})"] = p.name
            files.append(p.name)
    if opts.figures and (not mission.planar or attitude_predicates(mission, mission.spec)):
        figures.update(_figures3d(result, out, files))
    summary = result.summary()
    summary["files"] = [*files, "summary.json"] + (["index.html"] if opts.figures else [])
    if opts.figures:
        plots = run_plots(mission, res.t, res.pose(), [(r.scenario, r.log, r.verdict) for r in result.runs.values()],
                          summary)
        write_report(summary, figures, out, plots)
    (out / "summary.json").write_text(to_json(summary) + "\n", encoding="utf-8")
    return summary


def validate(mission_path: str | Path, out_dir: str | Path, opts: ValidateOptions | None = None,
             progress: Progress | None = None, prepared: Prepared | None = None) -> dict[str, Any]:
    """Load the mission, :func:`~spaceval.validation.pipeline.run_validation`, :func:`write_outputs`; returns the
    summary written to ``out_dir/summary.json``. ``prepared`` reuses the offline stages of an earlier call."""
    mission = prepared.mission if prepared is not None else load_mission(mission_path)
    result = run_validation(mission, opts, progress=progress, prepared=prepared)
    return write_outputs(result, out_dir)
