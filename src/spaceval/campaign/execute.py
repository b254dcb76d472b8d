"""One campaign run on both robots, as one flat table row: :func:`execute_run`.

The run's scenario is sampled (:func:`~spaceval.campaign.sampling.sample_run`), built with the stage API
(:func:`~spaceval.validation.scenario.underwater_scenario` and :func:`~spaceval.validation.scenario.space_scenario`
with the sampled plant options, the added wrench put into each plant configuration with
:func:`dataclasses.replace`), flown (:func:`~spaceval.validation.scenario.fly`) and judged
(:func:`~spaceval.validation.judge.judge`). The row holds the sample's parameters and, per robot (prefixes
``uw_`` and ``sp_``): the verdict, the three-valued satisfaction, executed ρ (dense and at the knots), δ, whether
d̂ stayed inside α*·D, the first exceedance time and axis, the per-axis peak ratios |d̂_j| / (α* D̄_j), the fault's
detection (first time d̂ leaves α*·D at or after the fault's start, and the delay), wall time and realtime factor,
and where this thread's CPU time went (``setup_cpu_s``: building the controller, estimators, reference and plant;
``loop_cpu_s``: the closed loop; ``judge_cpu_s``; the row's ``cpu_time_s``: the whole run). A worker process keeps
its NMPCs between runs in :data:`WORKER_POOL` (:class:`~spaceval.validation.scenario.ControllerPool`: reset
between runs, the same rows as fresh builds). A run that raises gives a row with ``status = "error"``, the error
and its traceback: never an exception. :func:`fly_pair` flies a run again with its logs (for a full report).
"""

from __future__ import annotations

import dataclasses
import logging
import threading
import time
import traceback
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import numpy as np

from spaceval.campaign.sampling import CampaignOptions, RunSample, plant_options, sample_run
from spaceval.conventions import WRENCH_AXES
from spaceval.mission import Mission
from spaceval.platforms.loader import Platform
from spaceval.validation.judge import Verdict, judge
from spaceval.validation.metrics import disturbance_check
from spaceval.validation.pipeline import Prepared
from spaceval.validation.scenario import ControllerPool, Scenario, fly, space_scenario, underwater_scenario

#: the phases of a run whose CPU time a row records, per robot (``uw_setup_cpu_s`` …)
PHASES = ("setup", "loop", "judge")
#: columns that measure the machine or the scheduling, not the run (left out when two campaigns' tables are
#: compared): times, and whether the worker had an idle NMPC for the run
TIMING_COLUMNS = ("wall_time_s", "cpu_time_s", "uw_wall_time_s", "sp_wall_time_s", "uw_realtime_factor",
                  "sp_realtime_factor", "uw_solver_median_ms", "sp_solver_median_ms", "worker",
                  "uw_controller_reused", "sp_controller_reused",
                  *(f"{side}_{ph}_cpu_s" for side in ("uw", "sp") for ph in PHASES))
#: this process's NMPCs, kept between the runs it executes (a Dask worker runs one run at a time per thread)
WORKER_POOL = ControllerPool()


@dataclass(frozen=True)
class CampaignContext:
    """What every run needs, computed once and shipped to the workers: the mission, the prepared plan and
    mapping, both platforms and the campaign's options."""

    mission: Mission
    prepared: Prepared
    underwater: Platform
    space: Platform
    options: CampaignOptions

    @property
    def alpha(self) -> float:
        return float(self.prepared.plan.alpha)


def scenarios(ctx: CampaignContext, sample: RunSample) -> tuple[Scenario, Scenario]:
    """The underwater and space scenarios of ``sample`` (the same normalised disturbance, seeds s and s + 1)."""
    o, prep = ctx.options, ctx.prepared
    res, mp = prep.plan, prep.mapping
    kw = {"compiled": o.compiled, "preroll_s": o.preroll_s, "controller_velocity": o.controller_velocity,
          "feedforward": o.feedforward}
    t_uw = float(mp.scaling.t[-1])
    t_sp = float(res.t[-1])
    popt, wrench = plant_options(sample, "underwater", ctx.underwater, ctx.alpha, t_uw, o.preroll_s,
                                 space=ctx.space, fault_match=o.fault_match)
    ctl = o.controllers
    uw = underwater_scenario(ctx.mission, mp, res.alpha, 0.0, seed=sample.seed, underwater_platform=ctx.underwater,
                             space_platform=ctx.space, plan_pose=res.pose(), controller=ctl.get("underwater"),
                             **kw, **popt)
    uw = dataclasses.replace(uw, plant=dataclasses.replace(uw.plant, wrench=wrench), requested_scale=sample.scale)
    popt, wrench = plant_options(sample, "space", ctx.space, ctx.alpha, t_sp, o.preroll_s,
                                 fault_match=o.fault_match)
    sp = space_scenario(ctx.mission, res, res.alpha, 0.0, seed=sample.seed + 1, space_platform=ctx.space,
                        controller=ctl.get("space"), **kw, **popt)
    sp = dataclasses.replace(sp, plant=dataclasses.replace(sp.plant, wrench=wrench), requested_scale=sample.scale)
    return uw, sp


def _side(prefix: str, sc: Scenario, log: Any, v: Verdict, sample: RunSample, duration_s: float,
          judge_cpu_s: float) -> dict[str, Any]:
    d = v.disturbance
    out: dict[str, Any] = {
        "verdict": v.verdict, "satisfaction": v.satisfaction, "robustness": v.robustness,
        "robustness_knots": v.robustness_knots, "delta": v.delta, "within_bounds": d.within_bounds,
        "first_exceedance_s": d.first_exceedance_s, "first_exceedance_axis": d.first_exceedance_axis,
        "peak_ratio_max": max(d.peak_ratio.values()),
    }
    out.update({f"peak_ratio_{a}": d.peak_ratio[a] for a in WRENCH_AXES})
    # what the environment applied (the added profile, the tether): the delivered scale beside the sampled one
    dl = v.delivered
    if dl is not None:
        out["delivered_scale"] = dl.delivered
        out["delivered_axis"] = dl.peak_axis
        out.update({f"delivered_{a}": dl.per_axis.get(a) for a in WRENCH_AXES})
    # why a run failed, from the rows alone (campaign.misses): what set δ and when, the verdict's reason, how often
    # the thrusters saturated, and how far d̂ was from the true disturbance (max over time and axes, in α*·D̄)
    out.update({"deviation_dim": v.deviation.dim, "deviation_time_s": v.deviation.time, "reason_code": v.reason_code})
    plant = log.plant
    mission = (plant.t >= 0.0) & (plant.t <= duration_s + 1e-9)
    out["saturated_fraction"] = (float(np.mean(np.asarray(plant["saturated"], float)[mission]))
                                 if "saturated" in plant and mission.any() else None)
    est = log.streams[f"estimate/{sc.estimator}"]
    if "d_true" in plant and est.t.size:
        d_true = np.column_stack([np.interp(est.t, plant.t, plant["d_true"][:, j]) for j in range(6)])
        scale = sc.alpha * np.asarray(sc.platform.D_bar, float)
        axes = [j for j in sc.platform.wrench_axes if scale[j] > 0]
        err = np.abs(np.asarray(est["d_hat"], float)[:, axes] - d_true[:, axes]) / scale[axes]
        out["dhat_error_max"] = float(err.max()) if err.size else None
    if v.space_equivalent is not None:  # underwater: the space-model EKF's d̂ (what the NMPC fed) against α*·D_sp
        out["space_equivalent_peak_ratio_max"] = max(v.space_equivalent.peak_ratio.values())
    if sample.fault != "none":
        onset = sample.fault_onset * duration_s  # mission time (the log's clock)
        est = log.streams[f"estimate/{sc.estimator}"]
        after = disturbance_check(est.t, est["d_hat"], sc.platform.D_bar, sc.alpha, t_start=onset)
        before = disturbance_check(est.t[est.t < onset], est["d_hat"][est.t < onset], sc.platform.D_bar, sc.alpha)
        thruster = sc.plant.thrusters.fault.thruster  # what the plant was given (fault_thruster)
        out.update({"fault_thruster": thruster, "fault_onset_s": onset,
                    "fault_flagged": not after.within_bounds, "fault_first_exceedance_s": after.first_exceedance_s,
                    "fault_delay_s": (after.first_exceedance_s - onset) if not after.within_bounds else None,
                    "outside_before_fault": not before.within_bounds})
    out.update({"wall_time_s": v.wall_time_s, "realtime_factor": v.realtime_factor,
                "solver_median_ms": v.solver.median_ms, "solver_fallbacks": v.solver.fallbacks,
                "solver_restarts": v.solver.restarts,
                "setup_cpu_s": log.meta.get("setup_cpu_s"), "loop_cpu_s": log.meta.get("loop_cpu_s"),
                "judge_cpu_s": judge_cpu_s, "controller_reused": log.meta.get("controller_reused")})
    prov = log.meta.get("controller_provenance") or {}
    out.update({"controller": prov.get("entry"), "controller_sha256": prov.get("sha256"),
                "platform": sc.platform.name, "platform_file": sc.platform.file,
                "platform_sha256": sc.platform.sha256})
    return {f"{prefix}_{k}": val for k, val in out.items()}


def _fly_and_judge(prefix: str, sc: Scenario, sample: RunSample, duration_s: float,
                   pool: ControllerPool | None) -> dict[str, Any]:
    log = fly(sc, pool=pool, lean=True)  # only what the verdict and the row read (the same row: tested)
    c0 = time.thread_time()
    v = judge(sc, log)
    return _side(prefix, sc, log, v, sample, duration_s, time.thread_time() - c0)


def run_sample(ctx: CampaignContext, sample: RunSample, pool: ControllerPool | None = WORKER_POOL) -> dict[str, Any]:
    """Fly and judge both robots for ``sample``; the outcome columns of its row (raises on error). ``pool``:
    where the NMPCs come from and go back to (default: this process's :data:`WORKER_POOL`; None: fresh builds)."""
    uw, sp = scenarios(ctx, sample)
    row = _fly_and_judge("uw", uw, sample, float(ctx.prepared.mapping.scaling.t[-1]), pool)
    row.update(_fly_and_judge("sp", sp, sample, float(ctx.prepared.plan.t[-1]), pool))
    return row


def fly_pair(ctx: CampaignContext, index: int, pool: ControllerPool | None = WORKER_POOL) -> dict[str, Any]:
    """Fly run ``index`` again on both robots (same sample, same seeds: the same result as its row) and return
    ``{"underwater": RunResult, "space": RunResult, "wall_time_s": …}`` with the logs, for a full report (a Dask
    task: the client writes the report, so the workers need no shared file system)."""
    from spaceval.validation.pipeline import RunResult

    t0 = time.perf_counter()
    sample = sample_run(ctx.options, index, ctx.mission, ctx.underwater, ctx.space)
    out: dict[str, Any] = {}
    for role, sc in zip(("underwater", "space"), scenarios(ctx, sample), strict=True):
        log = fly(sc, pool=pool)
        out[role] = RunResult(sc, log, judge(sc, log))
    out["wall_time_s"] = time.perf_counter() - t0
    return out


class _NotCountedHere(logging.Filter):
    """Drops the records of the thread that made it which its run counts (``COUNTED_IN_SUMMARY``); passes the rest."""

    def __init__(self) -> None:
        super().__init__()
        self.thread = threading.get_ident()

    def filter(self, record: logging.LogRecord) -> bool:
        return record.thread != self.thread or not getattr(record, "counted_in_summary", False)


@contextmanager
def _solver_notes_in_the_row() -> Iterator[None]:
    """While this thread flies a run, the NMPC's notes of failed and restarted solves are not logged: the row
    counts them (``uw_solver_fallbacks``, ``uw_solver_restarts``, …) and the summary reports the runs that had any,
    while a line per run from every worker buried the campaign's progress. Every other record (a non-finite
    estimate, a solver path's fallback) and other threads' notes are logged as before."""
    not_counted = _NotCountedHere()
    nmpc_log = logging.getLogger("spaceval.control.nmpc")
    nmpc_log.addFilter(not_counted)
    try:
        yield
    finally:
        nmpc_log.removeFilter(not_counted)


def execute_run(ctx: CampaignContext, index: int,
                runner: Callable[[CampaignContext, RunSample], dict[str, Any]] | None = None) -> dict[str, Any]:
    """Run ``index`` of the campaign -> its row (``status`` ``ok`` or ``error`` with ``error``, ``traceback``).

    ``runner`` replaces :func:`run_sample` (tests inject failures through it)."""
    t0, c0 = time.perf_counter(), time.thread_time()
    row: dict[str, Any] = {"index": int(index)}
    try:
        sample = sample_run(ctx.options, index, ctx.mission, ctx.underwater, ctx.space)
        row.update(sample.row())
        with _solver_notes_in_the_row():
            row.update((runner or run_sample)(ctx, sample))
        row.update({"status": "ok", "error": None, "traceback": None})
    except Exception as exc:  # noqa: BLE001  (recorded in the row with its traceback; the campaign goes on)
        row.update({"status": "error", "error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()})
    row["wall_time_s"] = time.perf_counter() - t0
    row["cpu_time_s"] = time.thread_time() - c0
    return row
