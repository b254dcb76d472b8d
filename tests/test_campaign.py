"""`spaceval campaign` end to end on a 7.5 s planar mission: 8 runs on 2 Dask workers through the CLI, the same
table with 1 worker, resume after a kill -9, a run that raises, a full report of a worst run re-created.

Kept cheap without weakening them: one 8-run campaign (2 worker processes, through the CLI) is shared; one
3-run campaign on 1 worker (a LocalCluster of one thread in this process: the same tasks, no worker process to
start) gives the 1-worker table and, in run 2, the run that raises; the killed campaign flies 2 runs on 1
worker process (a run is in flight when the first row appears)."""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from spaceval.campaign.driver import run_campaign
from spaceval.campaign.execute import TIMING_COLUMNS, run_sample
from spaceval.campaign.sampling import CampaignOptions
from spaceval.campaign.store import read_table
from spaceval.cli import main

from .conftest import ROOT

SMALL = ROOT / "tests" / "data" / "campaign_small.yaml"
ARGS = ["--preroll", "1", "--seed", "3"]


def _comparable(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in TIMING_COLUMNS}


@pytest.fixture(scope="module")
def eight(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("campaign") / "c8"
    assert main(["campaign", str(SMALL), "--runs", "8", "--workers", "2", "-o", str(out), "--worst", "1",
                 "--quiet", *ARGS]) == 0
    return out


def test_eight_runs_through_the_cli(eight: Path, capsys) -> None:
    s = json.loads((eight / "summary.json").read_text())
    rows = read_table(eight / "runs.parquet")
    assert [r["index"] for r in rows] == list(range(8))
    assert s["runs"] == 8 and s["completed"] + s["failed"] == 8 and s["failed"] == 0
    assert sum(sum(v.values()) for v in s["confusion"].values()) == s["completed"]
    # the rates are what the rows say
    passed = [r for r in rows if r["uw_verdict"] == "PASS"]
    fe = s["false_evidence_rate"]
    assert (fe["k"], fe["n"]) == (sum(r["sp_satisfaction"] == "violated" for r in passed), len(passed))
    sat = [r for r in rows if r["sp_satisfaction"] == "satisfied"]
    assert (s["miss_rate"]["k"], s["miss_rate"]["n"]) == (sum(r["uw_verdict"] == "FAIL" for r in sat), len(sat))
    for r in rows:  # a verdict is PASS iff φ held and d̂ stayed inside α*·D (the judge's rule, from the row)
        for side in ("uw", "sp"):
            assert (r[f"{side}_verdict"] == "PASS") == (r[f"{side}_satisfaction"] == "satisfied"
                                                        and r[f"{side}_within_bounds"])
            assert r[f"{side}_within_bounds"] == (r[f"{side}_peak_ratio_max"] <= 1.0 + 1e-9)
        if r["fault"] != "none" and r["uw_fault_flagged"]:
            assert r["uw_fault_delay_s"] >= 0
    for f in ("index.html", "verdicts.png", "robustness.png", "campaign.json", ".spaceval"):
        assert (eight / f).is_file(), f
    assert '"complete": true' in (eight / ".spaceval").read_text()
    # the worst run's full report, re-created from its seed, reproduces its row exactly
    w = s["worst_runs"][0]
    assert w["report"] == f"worst/{w['index']}/index.html" and (eight / w["report"]).is_file()
    assert f"--rerun {w['index']}" in w["command"] and "--seed 3" in w["command"]
    assert f"--plan {eight}" in w["command"]
    rep = json.loads((eight / "worst" / str(w["index"]) / "summary.json").read_text())
    row = rows[w["index"]]
    assert rep["underwater"]["verdict"] == row["uw_verdict"]
    assert rep["underwater"]["robustness"] == row["uw_robustness"]
    assert rep["space"]["robustness"] == row["sp_robustness"]
    assert "worst/" in (eight / "index.html").read_text()


def _raise_on_two(ctx, sample):
    if sample.index == 2:
        raise ValueError("injected failure in run 2")
    return run_sample(ctx, sample)


@pytest.fixture(scope="module")
def one(tmp_path_factory) -> tuple[Path, dict]:
    """3 runs on 1 worker (a LocalCluster of one thread here), run 2 raising."""
    out = tmp_path_factory.mktemp("campaign") / "c1"
    s = run_campaign(SMALL, out, 3, CampaignOptions(seed=3, preroll_s=1.0), workers=1, worst=0, processes=False,
                     runner=_raise_on_two)
    return out, s


def test_one_worker_gives_the_same_table(eight: Path, one: tuple[Path, dict]) -> None:
    rows1 = read_table(one[0] / "runs.parquet")[:2]
    rows2 = read_table(eight / "runs.parquet")[:2]
    assert [r["status"] for r in rows1] == ["ok", "ok"]
    assert [_comparable(r) for r in rows1] == [_comparable(r) for r in rows2]


def test_a_run_that_raises_is_recorded_with_its_traceback(one: tuple[Path, dict]) -> None:
    out, s = one
    assert (s["completed"], s["failed"]) == (2, 1)
    assert s["failed_runs"] == [{"index": 2, "error": "ValueError: injected failure in run 2"}]
    rows = read_table(out / "runs.parquet")
    bad = rows[2]
    assert bad["status"] == "error" and "_raise_on_two" in bad["traceback"] and bad["scale"] is not None
    assert rows[0]["status"] == "ok" and rows[0]["uw_verdict"] in ("PASS", "FAIL", "UNDECIDED")
    assert json.loads((out / "runs" / "run-000002.json").read_text())["error"] == bad["error"]


def _no_milp(*args, **kwargs):
    raise AssertionError("the resumed campaign solved the MILP")


def test_resume_after_kill_loses_and_duplicates_nothing(tmp_path: Path, capsys, monkeypatch, eight: Path) -> None:
    out = tmp_path / "ck"
    cmd = [sys.executable, "-c", "import sys; from spaceval.cli import main; sys.exit(main(sys.argv[1:]))",
           "campaign", str(SMALL), "--runs", "2", "--workers", "1", "-o", str(out), "--worst", "0", "--quiet", *ARGS]
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    deadline = time.monotonic() + 300
    try:
        while time.monotonic() < deadline and not list((out / "runs").glob("run-*.json")):
            assert proc.poll() is None, proc.stderr.read().decode()
            time.sleep(0.2)
    finally:
        os.killpg(proc.pid, signal.SIGKILL)  # the command and its Dask workers
        proc.wait()
    before = {p.name: p.read_bytes() for p in (out / "runs").glob("run-*.json")}
    assert len(before) == 1  # run 1 was in flight
    assert not (out / "runs.parquet").exists()
    assert '"complete": false' in (out / ".spaceval").read_text()
    # another campaign into the same directory is refused (before planning)
    assert main(["campaign", str(SMALL), "--runs", "2", "-o", str(out), "--quiet", "--max-scale", "1", *ARGS]) == 2
    assert "differs in: options.max_scale" in capsys.readouterr().err
    # the same command resumes from the saved plan (the MILP is never solved): every run once, the finished one
    # untouched, the rows those of the uninterrupted campaign
    assert (out / "plan" / "plan.npz").is_file() and (out / "plan" / "underwater_plan.npz").is_file()
    monkeypatch.setattr("spaceval.planning.solvers._solve_highs", _no_milp)
    assert main(["campaign", str(SMALL), "--runs", "2", "--workers", "1", "-o", str(out), "--worst", "0", "--quiet",
                 *ARGS]) == 0
    rows = read_table(out / "runs.parquet")
    assert [r["index"] for r in rows] == [0, 1]
    after = {p.name: p.read_bytes() for p in (out / "runs").glob("run-*.json")}
    assert len(after) == 2 and all(after[k] == v for k, v in before.items())
    assert json.loads((out / "summary.json").read_text())["completed"] == 2
    assert [_comparable(r) for r in rows] == [_comparable(r) for r in read_table(eight / "runs.parquet")[:2]]


def _saved_plan_meta(plan_npz: Path, **changes) -> None:
    """Rewrite ``plan.npz`` with its metadata's entries changed."""
    with np.load(plan_npz, allow_pickle=False) as z:
        arrays = {k: z[k] for k in z.files}
    meta = json.loads(str(arrays["meta"]))
    for k, v in changes.items():
        meta["options"][k] = v
    arrays["meta"] = np.array(json.dumps(meta))
    np.savez(plan_npz, **arrays)


def test_a_campaign_from_before_the_saved_plan_plans_once_then_resumes_from_it(eight: Path, tmp_path: Path,
                                                                                monkeypatch, capsys) -> None:
    out = tmp_path / "old"
    shutil.copytree(eight, out, ignore=shutil.ignore_patterns("plan", "worst"))  # the directory format before plan/
    import spaceval.planning.solvers as solvers

    solves = []
    real = solvers._solve_highs
    monkeypatch.setattr(solvers, "_solve_highs", lambda *a, **k: solves.append(1) or real(*a, **k))
    cmd = ["campaign", str(SMALL), "--runs", "8", "--workers", "1", "-o", str(out), "--worst", "0", "--quiet", *ARGS]
    assert main(cmd) == 0
    assert solves and (out / "plan" / "plan.npz").is_file()  # planned once, then saved
    rows = read_table(out / "runs.parquet")
    assert [_comparable(r) for r in rows] == [_comparable(r) for r in read_table(eight / "runs.parquet")]
    n = len(solves)
    assert main(cmd) == 0 and len(solves) == n  # the next resume reads it
    # a saved plan that does not match the mission is refused, naming the file and the field
    _saved_plan_meta(out / "plan" / "plan.npz", rotation_weight=123.0)
    capsys.readouterr()
    assert main(cmd) == 2
    err = capsys.readouterr().err
    assert "plan.npz" in err and "rotation_weight" in err and "Traceback" not in err


def test_rerun_with_the_campaigns_plan(eight: Path, tmp_path: Path, capsys, monkeypatch) -> None:
    """`--rerun I --plan CAMPAIGN_DIR` flies the campaign's saved plan (no MILP) and reproduces the row; `-o` the
    campaign's own directory is refused and leaves it intact; `--plan` alone or without a plan is a clear error."""
    rows = read_table(eight / "runs.parquet")
    monkeypatch.setattr("spaceval.planning.solvers._solve_highs", _no_milp)
    out = tmp_path / "r1"
    assert main(["campaign", str(SMALL), "--rerun", "1", "--plan", str(eight), "-o", str(out), "--quiet",
                 *ARGS]) == 0
    rep = json.loads((out / "summary.json").read_text())
    assert rep["underwater"]["robustness"] == rows[1]["uw_robustness"]
    assert rep["space"]["robustness"] == rows[1]["sp_robustness"]
    before = sorted(p.name for p in (eight / "runs").iterdir())
    capsys.readouterr()
    assert main(["campaign", str(SMALL), "--rerun", "1", "--plan", str(eight), "-o", str(eight), "--quiet",
                 *ARGS]) == 2
    assert "refusing to replace" in capsys.readouterr().err
    assert sorted(p.name for p in (eight / "runs").iterdir()) == before and (eight / "runs.parquet").is_file()
    assert main(["campaign", str(SMALL), "--runs", "2", "--plan", str(eight), "-o", str(tmp_path / "x"),
                 "--quiet", *ARGS]) == 2
    assert "--plan goes with --rerun" in capsys.readouterr().err
    assert main(["campaign", str(SMALL), "--rerun", "1", "--plan", str(tmp_path), "-o", str(tmp_path / "y"),
                 "--quiet", *ARGS]) == 2
    assert "holds no saved plan" in capsys.readouterr().err


def test_a_campaign_flies_a_plugin_controller_on_its_workers_and_records_it(tmp_path: Path, capsys) -> None:
    """Two runs with the example PD controller on a local cluster of worker processes: every row names the
    controller and its file's hash; resuming the directory with the built-in NMPC is refused."""
    pd = ROOT / "examples" / "controllers" / "pd.py"
    out = tmp_path / "pd"
    assert main(["campaign", str(SMALL), "--runs", "2", "--workers", "2", "-o", str(out), "--worst", "0", "--quiet",
                 "--controller", f"underwater={pd}:make", "--controller", f"space={pd}:make",
                 "--controller-params", "space={zeta: 0.8}", *ARGS]) == 0
    rows = read_table(out / "runs.parquet")
    digest = hashlib.sha256(pd.read_bytes()).hexdigest()
    assert len(rows) == 2 and all(r["status"] == "ok" for r in rows)
    for r in rows:
        assert r["uw_controller"] == r["sp_controller"] == f"{pd}:make"
        assert r["uw_controller_sha256"] == r["sp_controller_sha256"] == digest
        assert r["uw_platform"] == "bluerov2_heavy" and len(r["uw_platform_sha256"]) == 64
    man = json.loads((out / "campaign.json").read_text())
    assert man["controllers"]["space"]["params"] == {"zeta": 0.8}
    capsys.readouterr()
    assert main(["campaign", str(SMALL), "--runs", "3", "--workers", "1", "-o", str(out), "--quiet", *ARGS]) == 2
    assert "differs in: controllers" in capsys.readouterr().err
