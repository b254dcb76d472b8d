"""A campaign run's row from its lean log (``fly(lean=True)``: only what the verdict reads) equals the row from the
full log, and what the lean log leaves out is not there.

Oracle: the same run flown with the full log and judged by the same code (``campaign.execute._side`` on
``validation.judge.judge``); every column but the timing ones must be equal. Runs with a fault and an added
wrench are among the sampled ones (seed 3 of the small test mission).
"""

from __future__ import annotations

import time

from spaceval.campaign.execute import TIMING_COLUMNS, _side, run_sample, scenarios
from spaceval.campaign.sampling import CampaignOptions, sample_run
from spaceval.mission import load_mission
from spaceval.sim.runner import LEAN_ESTIMATE_KEYS, LEAN_PLANT_KEYS
from spaceval.validation.judge import judge
from spaceval.validation.scenario import fly

from .conftest import ROOT

SMALL = ROOT / "tests" / "data" / "campaign_small.yaml"


def _full_row(ctx, sample):
    row = {}
    durations = (float(ctx.prepared.mapping.scaling.t[-1]), float(ctx.prepared.plan.t[-1]))
    for prefix, sc, dur in zip(("uw", "sp"), scenarios(ctx, sample), durations, strict=True):
        log = fly(sc)
        c0 = time.thread_time()
        row.update(_side(prefix, sc, log, judge(sc, log), sample, dur, time.thread_time() - c0))
    return row


def test_a_lean_run_gives_the_full_runs_row():
    from spaceval.campaign.driver import context

    ctx = context(load_mission(SMALL), CampaignOptions(seed=3, preroll_s=0.5, fault_probability=0.5))
    faults = 0
    for i in (0, 1, 2):
        sample = sample_run(ctx.options, i, ctx.mission, ctx.underwater, ctx.space)
        faults += sample.fault != "none"
        lean, full = run_sample(ctx, sample, None), _full_row(ctx, sample)
        assert set(lean) == set(full)
        assert {k: v for k, v in lean.items() if k not in TIMING_COLUMNS} == \
            {k: v for k, v in full.items() if k not in TIMING_COLUMNS}
    assert faults >= 1
    sc = scenarios(ctx, sample)[0]
    log = fly(sc, lean=True)
    assert set(log.plant.data) == set(LEAN_PLANT_KEYS) and log.meta["lean"] is True
    assert all(set(s.data) == set(LEAN_ESTIMATE_KEYS) for s in log.estimates.values())
    assert "u" in log.control and "x_meas" not in log.plant


def test_the_row_says_why_a_run_failed():
    """The cause columns the miss breakdown reads (campaign.misses): what set δ and when (the verdict's own
    deviation), the reason code, the thrusters' saturated share over the mission and d̂'s largest error against
    the true disturbance in units of α*·D̄ — recomputed here from the full log by hand."""
    import numpy as np

    from spaceval.campaign.driver import context

    ctx = context(load_mission(SMALL), CampaignOptions(seed=3, preroll_s=0.5, fault_probability=0.5))
    sample = sample_run(ctx.options, 1, ctx.mission, ctx.underwater, ctx.space)
    row = run_sample(ctx, sample, None)
    sc = scenarios(ctx, sample)[0]
    log = fly(sc)
    v = judge(sc, log)
    assert row["uw_deviation_dim"] == v.deviation.dim in ("x", "y", "yaw")
    assert row["uw_deviation_time_s"] == v.deviation.time and row["uw_reason_code"] == v.reason_code
    t = log.plant.t
    m = (t >= 0) & (t <= float(ctx.prepared.mapping.scaling.t[-1]) + 1e-9)
    assert row["uw_saturated_fraction"] == float(np.mean(log.plant["saturated"][m]))
    est = log.streams["estimate/underwater"]
    worst = 0.0
    for j in sc.platform.wrench_axes:
        truth = np.interp(est.t, t, log.plant["d_true"][:, j])
        worst = max(worst, float(np.max(np.abs(est["d_hat"][:, j] - truth))) / (sc.alpha * sc.platform.D_bar[j]))
    assert row["uw_dhat_error_max"] == worst > 0
    assert row["sp_reason_code"] in ("pass", "phi_violated", "premise_broken", "both", "boundary")
