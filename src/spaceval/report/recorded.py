"""The report of a judged recording (``spaceval judge``): ``summary.json``, the run's figure and ``index.html`` —
validate's standalone interactive report (:mod:`spaceval.report.html`) of the recorded run, with its Recording
section."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from matplotlib.figure import Figure

from spaceval.atomic import output_dir
from spaceval.jsonio import to_json
from spaceval.recordings.series import Recording
from spaceval.report.figures import draw_run, run_panel
from spaceval.report.html import run_plots, write_report
from spaceval.validation.recorded import Judgement, JudgeOptions, PlanDir, judge_recording


def _write_into(j: Judgement, d: Path) -> dict[str, Any]:
    """The report of ``j`` (figure, ``index.html``, ``summary.json``) written into the directory ``d``."""
    s = j.summary
    if j.figures:
        m = s[j.role]
        title = (f"recorded run: {j.platform.name} — verdict {m['verdict']}, δ = {m['delta']:.3f}, ρ(plan) = "
                 f"{s['rho']:.3f}, α* = {s['alpha']:.3f}")
        fig = Figure(figsize=(15, 8.5), layout="constrained")
        draw_run(run_panel(j.scenario, j.log, j.verdict, title), j.plan.mission, fig)
        p = d / f"{j.role}.png"
        fig.savefig(p, dpi=110)
        plan = j.plan.plan
        plots = run_plots(j.plan.mission, plan.t, plan.pose(), [(j.scenario, j.log, j.verdict)], s)
        write_report(s, {f"Recorded run ({j.platform.name})": p.name}, d, plots)
    (d / "summary.json").write_text(to_json(s) + "\n", encoding="utf-8")
    return s


def write_judgement(j: Judgement, out: str | Path) -> dict[str, Any]:
    """Write ``j`` into ``out`` through :func:`spaceval.atomic.output_dir` (locked, built in a staging directory
    and put in place whole, so ``out`` never holds a half-written report); returns the summary written."""
    with output_dir(out, command="judge") as stage:
        return _write_into(j, stage)


def judge_to_dir(rec: Recording, plan_dir: str | Path | PlanDir, out: str | Path, opts: JudgeOptions | None = None,
                 mission_file: str | None = None) -> dict[str, Any]:
    """:func:`~spaceval.validation.recorded.judge_recording` into ``out``. The whole job runs under
    :func:`spaceval.atomic.output_dir` (as ``validate`` does), so an ``out`` that may not be replaced (a file, a
    foreign non-empty directory) or that another process is writing is refused before any work."""
    with output_dir(out, command="judge") as stage:
        return _write_into(judge_recording(rec, plan_dir, opts, mission_file), stage)
