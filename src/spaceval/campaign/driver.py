"""A campaign on Dask distributed: :func:`run_campaign`; one run's full report: :func:`rerun`.

:func:`run_campaign` loads the mission, plans, certifies and maps it once (:func:`~spaceval.validation.pipeline.prepare`)
and keeps that in ``DIR/plan/`` (:func:`~spaceval.validation.pipeline.save_prepared`), which a resume reads instead of
planning again (:func:`~spaceval.validation.pipeline.load_prepared`: checked against the mission and the manifest),
ships it (:class:`~spaceval.campaign.execute.CampaignContext`, held on the cluster as a task's result and copied to
every worker: :func:`~spaceval.campaign.cluster.ship`) and submits one task per run not yet in the directory. By
default the tasks run on a :class:`distributed.LocalCluster` of ``workers`` processes with one thread each;
``scheduler`` (an address such as ``tcp://10.0.0.5:8786``) uses an existing cluster instead (workers started with
``dask worker ADDRESS`` on machines where the same spaceval is installed: reached, identified and its workers'
code checked before any work, :mod:`spaceval.campaign.cluster`). The
client writes each row as its task finishes (:class:`~spaceval.campaign.store.CampaignStore`), so whatever stops
the campaign (a worker killed — Dask reruns its task elsewhere —, Ctrl-C, ``kill -9`` of the command) loses only
the runs in flight, and the same command resumes. At the end: ``runs.parquet``, ``summary.json``, the figures,
the worst runs' full reports (``worst/<i>/``: flown again and drawn on the workers at once,
:func:`report_files`, written here with :func:`rerun`) and ``index.html``.
"""

from __future__ import annotations

import json
import logging
import shlex
import tempfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

from spaceval.atomic import atomic_write, check_output_target, output_dir
from spaceval.campaign.cluster import (
    WorkerWatch,
    as_they_finish,
    close,
    code_identity,
    connect,
    local_cluster,
    ship,
)
from spaceval.campaign.execute import WORKER_POOL, CampaignContext, execute_run, fly_pair
from spaceval.campaign.sampling import PROFILES, CampaignOptions, sample_run
from spaceval.campaign.store import MANIFEST, PLAN_DIR, TABLE, CampaignStore, identity, manifest
from spaceval.campaign.summary import summarise, worst_runs, write_figures, write_index
from spaceval.errors import SpacevalError
from spaceval.jsonio import to_json
from spaceval.mission import Mission, load_mission
from spaceval.report.writer import write_outputs
from spaceval.validation.pipeline import (
    ValidateOptions,
    ValidationResult,
    check_plants,
    load_prepared,
    prepare,
    save_prepared,
)

logger = logging.getLogger(__name__)

#: ``progress(done, failed, false_evidence, underwater_pass, total)`` after every finished run
CampaignProgress = Callable[[int, int, int, int, int], None]


def context(mission: Mission, options: CampaignOptions, saved: str | Path | None = None) -> CampaignContext:
    """The offline stages every run shares: read from ``saved`` (a campaign directory's ``plan/``, written by
    :func:`~spaceval.validation.pipeline.save_prepared`; checked against the mission) if it holds a plan, else
    planned, certified and mapped here. The options carry both robots' α geometry for that plan
    (:meth:`~spaceval.campaign.sampling.CampaignOptions.with_plan`: ``--fault-match alpha`` needs it, and with it
    every faulted run records both robots' α ratios)."""
    check_plants(mission)
    vopts = ValidateOptions(preroll_s=options.preroll_s, compiled=options.compiled)
    if saved is not None and (Path(saved) / "plan.npz").is_file():
        prepared = load_prepared(saved, mission, vopts)
    else:
        prepared = prepare(mission, vopts)
    options = options.with_plan(prepared, mission.underwater, mission.space)
    return CampaignContext(mission, prepared, mission.underwater, mission.space, options)


def saved_plan_dir(path: str | Path) -> Path:
    """The folder holding a saved plan (``plan.npz``): ``path`` itself, or ``path/plan`` (a campaign
    directory); a clear error if neither holds one."""
    p = Path(path)
    for d in (p / PLAN_DIR, p):
        if (d / "plan.npz").is_file():
            return d
    raise SpacevalError("holds no saved plan (no plan.npz, nor plan/plan.npz): give a campaign directory or the "
                        "output of `spaceval plan`/`spaceval validate` for this mission", where=str(p))


def cli_command(mission_path: str | Path, options: CampaignOptions, index: int, out: str | Path,
                plan: str | Path | None = None) -> str:
    """The ``spaceval campaign … --rerun I [--plan DIR] -o OUT`` command that re-creates run ``index``'s full
    report (``plan``: the campaign's directory, whose saved plan it reuses)."""
    d = CampaignOptions()
    parts = ["spaceval", "campaign", str(mission_path), "--seed", str(options.seed)]
    if options.max_scale != d.max_scale:
        parts += ["--max-scale", repr(options.max_scale)]
    if options.fault_probability != d.fault_probability:
        parts += ["--fault-probability", repr(options.fault_probability)]
    if tuple(options.profiles) != PROFILES:
        parts += ["--profiles", ",".join(options.profiles)]
    if options.preroll_s != d.preroll_s:
        parts += ["--preroll", repr(options.preroll_s)]
    if not options.compiled:
        parts.append("--no-compile")
    if options.fault_match != d.fault_match:
        parts += ["--fault-match", options.fault_match]
    if options.scale_distribution != d.scale_distribution:
        parts += ["--scale-distribution", options.scale_distribution]
        if options.premise_share != d.premise_share:
            parts += ["--premise-share", repr(options.premise_share)]
    for role, spec in sorted(options.controllers.items()):
        entry = spec.entry
        target, sep, attr = entry.rpartition(":")
        if sep and target.endswith(".py") and spec.base_dir and not Path(target).is_absolute():
            entry = f"{Path(spec.base_dir) / target}:{attr}"  # the command works from any folder
        parts += ["--controller", f"{role}={entry}"]
        if spec.params:
            parts += ["--controller-params", f"{role}={json.dumps(dict(spec.params), sort_keys=True)}"]
    parts += ["--rerun", str(index)]
    if plan is not None:
        parts += ["--plan", str(plan)]
    parts += ["-o", str(out)]
    return shlex.join(parts)


def report_files(ctx: CampaignContext, index: int, logs: bool = False, pool: Any = WORKER_POOL) -> dict[str, Any]:
    """Fly run ``index`` of the campaign again (same sample, same seeds: the same result as its row) and write
    its full report (:func:`~spaceval.report.writer.write_outputs`, MCAP/NPZ logs only with ``logs``, and
    ``campaign_run.json``: the sample) into a temporary directory; returns ``{"summary": …, "files": {relative
    path: bytes}}``. A Dask task: the figures are drawn on the workers, in parallel, and the client only writes
    the files (the workers need no shared file system)."""
    o = ctx.options
    sample = sample_run(o, index, ctx.mission, ctx.underwater, ctx.space)
    flown = fly_pair(ctx, index, pool=pool)
    runs = {role: flown[role] for role in ("underwater", "space")}
    vopts = ValidateOptions(seed=sample.seed, disturbance_scale=sample.scale, preroll_s=o.preroll_s,
                            compiled=o.compiled, controller_velocity=o.controller_velocity, feedforward=o.feedforward,
                            logs=logs)
    prep = ctx.prepared
    result = ValidationResult(ctx.mission, vopts, prep.plan, prep.certification, prep.mapping, runs,
                              wall_time_s=float(flown["wall_time_s"]))
    with tempfile.TemporaryDirectory(prefix="spaceval_worst_") as tmp:
        stage = Path(tmp)
        summary = write_outputs(result, stage)
        (stage / "campaign_run.json").write_text(to_json({"index": index, "campaign_options": o.as_dict(),
                                                          "sample": sample.row()}) + "\n", encoding="utf-8")
        files = {p.relative_to(stage).as_posix(): p.read_bytes() for p in sorted(stage.rglob("*")) if p.is_file()}
    return {"summary": summary, "files": files}


def rerun(ctx: CampaignContext, index: int, out_dir: str | Path, logs: bool = False,
          report: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write run ``index``'s full report into ``out_dir`` (atomically): ``report`` from :func:`report_files` (e.g.
    made on a worker), else flown and drawn here. Returns the report's summary."""
    if report is None:
        check_output_target(out_dir, command="campaign --rerun")  # before the run is flown
        report = report_files(ctx, index, logs, pool=None)
    with output_dir(out_dir, command="campaign --rerun") as stage:
        for rel, data in report["files"].items():
            path = stage / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(data)
    return report["summary"]


def run_campaign(mission_path: str | Path, out_dir: str | Path, runs: int, options: CampaignOptions | None = None,
                 *, workers: int = 2, scheduler: str | None = None, worst: int = 3,
                 progress: CampaignProgress | None = None, retry_failed: bool = False, processes: bool = True,
                 dashboard: str | None = None, worker_wait_s: float | None = None,
                 runner: Callable[..., dict[str, Any]] | None = None) -> dict[str, Any]:
    """Run (or resume) a campaign of ``runs`` runs into ``out_dir`` (see the module docstring); returns the summary.

    ``worst``: how many of the worst runs get a full report in ``worst/<i>/``; ``retry_failed``: run again the
    runs whose row records an error; ``processes=False``: a LocalCluster of threads (tests); ``dashboard``: the
    address of the LocalCluster's Dask dashboard (e.g. ``:8787``; default none); ``worker_wait_s``: how long the
    runs wait while no worker is connected (at the start or after all left) before the campaign stops (default
    :data:`~spaceval.campaign.cluster.WORKER_WAIT_S`); ``runner``: replaces
    :func:`~spaceval.campaign.execute.run_sample` (tests).

    With ``scheduler`` the address is reached (within :data:`~spaceval.campaign.cluster.CONNECT_TIMEOUT_S`), and
    the scheduler and its workers checked for this spaceval, before the directory is touched or the mission
    planned."""
    options = options or CampaignOptions()
    if not 1 <= runs <= 10**6:
        raise SpacevalError(f"the number of runs must be in [1, 10^6], got {runs}", where="runs")
    if scheduler is None and not 1 <= workers <= 1024:
        raise SpacevalError(f"the number of workers must be in [1, 1024], got {workers}", where="workers")
    if scheduler and dashboard:
        raise SpacevalError("--dashboard applies to the local cluster; an existing scheduler serves its own "
                            "(dask scheduler --dashboard-address)", where="dashboard")
    if worker_wait_s is not None and not worker_wait_s > 0:
        raise SpacevalError(f"the wait for workers must be positive, got {worker_wait_s} s", where="worker_wait_s")
    mission = load_mission(mission_path)
    from spaceval.atomic import resumable_dir

    # an existing scheduler is reached, and it and its workers checked, before the directory is touched or the
    # mission planned (unreachable, not a scheduler, another spaceval: one line at once)
    client = connect(scheduler) if scheduler else None
    expected = code_identity() if scheduler else None  # a LocalCluster's workers are this installation
    cluster = None
    try:
        with resumable_dir(out_dir, command="campaign", kind_file=MANIFEST) as root:
            store = CampaignStore(root)
            store.precheck(identity(mission, options))  # another campaign's directory: refused before planning
            saved = root / PLAN_DIR  # the plan, certification and mapping of the first start (a resume reads them)
            ctx = context(mission, options, saved)
            man = manifest(mission, ctx.prepared, options)
            resumed = store.open(man)  # the plan's hash must be the manifest's
            if ctx.prepared.plan_source is None:  # planned here: a new campaign, or one from before plan/ was saved
                save_prepared(ctx.prepared, saved)
            done = store.rows()
            todo = [i for i in range(runs)
                    if i not in done or (retry_failed and done[i].get("status") != "ok")]
            logger.info("campaign  %d runs: %d done%s, %d to run", runs, runs - len(todo),
                        " (resumed)" if resumed else "", len(todo))
            rows = {i: r for i, r in done.items() if i < runs and i not in todo}

            def report() -> None:
                if progress is not None:
                    ok = [r for r in rows.values() if r.get("status") == "ok"]
                    passed = [r for r in ok if r["uw_verdict"] == "PASS"]
                    fe = sum(r["sp_satisfaction"] == "violated" for r in passed)
                    progress(len(rows), len(rows) - len(ok), fe, len(passed), runs)

            report()
            if todo or worst:
                if client is None:
                    cluster, client = local_cluster(workers, processes, dashboard)
                watch = WorkerWatch(client, scheduler or "workers", worker_wait_s)
                shipped = ship(client, ctx, f"spaceval-context-{man['hash'][:16]}", watch)
            if todo:
                for i, row, exc in as_they_finish(client, execute_run, shipped, todo,
                                                  f"spaceval-run-{man['hash'][:8]}", watch, runner,
                                                  expected=expected, tag=True):
                    if exc is not None:  # the task itself failed: it killed every worker that tried it
                        row = {"index": i, "status": "error", "error": f"{type(exc).__name__}: {exc}",
                               "traceback": None, "wall_time_s": None}
                    store.write_row(row)
                    rows[i] = row
                    report()
            table_rows = [rows[i] for i in sorted(rows)]
            store.write_table(table_rows)
            summary = summarise(table_rows, runs, man)
            figures = write_figures(table_rows, root, ctx.alpha)
            bad = worst_runs(table_rows, max(worst, 10))
            commands = {r["index"]: cli_command(mission_path, options, r["index"],
                                                Path(out_dir) / "worst" / str(r["index"]), plan=out_dir)
                        for r in bad}
            reports: dict[int, str] = {}
            report_errors: dict[int, str] = {}
            chosen = [b["index"] for b in bad if b.get("status") == "ok"][:worst]
            if chosen:  # flown again on the workers at once; the reports are written here as they come back
                why = {r["index"]: r["why"] for r in bad}
                logger.info("worst     runs %s: full reports in worst/<i>/", ", ".join(map(str, chosen)))
                for i, made, exc in as_they_finish(client, report_files, shipped, chosen,
                                                   f"spaceval-worst-{man['hash'][:8]}", watch, expected=expected):
                    if exc is not None:  # recorded in summary.json; the rows are kept
                        report_errors[i] = f"{type(exc).__name__}: {exc}"
                        logger.warning("worst     run %d: its full report failed (%s)", i, report_errors[i])
                        continue
                    logger.info("worst     run %d (%s): worst/%d/", i, why[i], i)
                    rerun(ctx, i, root / "worst" / str(i), report=made)
                    reports[i] = f"worst/{i}/index.html"
            summary["worst_runs"] = [{"index": r["index"], "why": r["why"], "command": commands[r["index"]],
                                      "report": reports.get(r["index"]),
                                      **({"report_error": report_errors[r["index"]]} if r["index"] in report_errors
                                         else {})} for r in bad]
            summary["files"] = [TABLE, "summary.json", *figures, "index.html", MANIFEST, "runs/", f"{PLAN_DIR}/"]
            write_index(summary, bad, figures, root, commands, reports)
            atomic_write(root / "summary.json", to_json(summary) + "\n")
    finally:
        close(client, cluster)
    return summary
