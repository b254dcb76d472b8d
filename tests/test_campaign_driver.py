"""The campaign driver's own wiring, without a cluster of processes (a LocalCluster of one thread here)."""

from __future__ import annotations

import json
from pathlib import Path

from spaceval.campaign.driver import run_campaign
from spaceval.campaign.sampling import CampaignOptions
from spaceval.campaign.store import read_table

from .conftest import ROOT

SMALL = ROOT / "tests" / "data" / "campaign_small.yaml"


def test_a_campaign_matches_faults_by_alpha(tmp_path: Path) -> None:
    """`--fault-match alpha` needs the plan's α geometry (CampaignOptions.with_plan): run_campaign gives it to
    every run, so a faulted run flies (it was an error row: "needs the campaign's plan") and records both robots'
    α ratios under the fault."""
    out = tmp_path / "alpha"
    opts = CampaignOptions(seed=3, preroll_s=1.0, fault_match="alpha", fault_probability=1.0)
    s = run_campaign(SMALL, out, 1, opts, workers=1, worst=0, processes=False)
    assert (s["completed"], s["failed"]) == (1, 0), s["failed_runs"]
    (row,) = read_table(out / "runs.parquet")
    assert row["status"] == "ok" and row["fault"] != "none" and row["fault_match"] == "alpha"
    assert 0.0 < row["fault_sp_alpha_ratio"] <= 1.0 and row["fault_uw_alpha_ratio"] > 0.0
    assert json.loads((out / "campaign.json").read_text())["options"]["fault_match"] == "alpha"
