"""Campaign throughput: runs per minute per worker with 1 and 2 Dask workers, the speed-up from 1 to 2, the time a
1000-run campaign would take at that rate (the issue's goal: 1000 planar runs in ≤ 10 min on 2 cores), and where
a run's CPU time goes (the rows' CPU columns, docs/campaigns.md).

    .venv/bin/python benchmarks/bench_campaign.py                       # tests/data/campaign_small.yaml, 6 runs
    .venv/bin/python benchmarks/bench_campaign.py --mission missions/planar.yaml --runs 4

Both campaigns run the same runs (same seed), each into a fresh directory, one after the other (no worst-run
reports). The elapsed time counts from before the cluster starts to the last run's row (plan, cluster start-up
and the workers' first builds included: what a user waits for); "outside the runs" is the elapsed time less the
rows' wall times divided by the workers (planning, start-up, shipping, a worker idle at the end). The CPU split is the medians over both campaigns' rows of the worker thread's CPU time:
per robot the setup (controller, estimators, reference, plant; with a newly built NMPC and with one reused from
the worker's pool), the closed loop and the judge.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import report  # noqa: E402
from spaceval.campaign.driver import run_campaign  # noqa: E402
from spaceval.campaign.sampling import CampaignOptions  # noqa: E402
from spaceval.campaign.store import read_table  # noqa: E402
from spaceval.campaign.summary import cpu_split  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def measure(mission: Path, runs: int, workers: int, preroll: float) -> tuple[float, float, list[dict]]:
    """(elapsed [s] from before the cluster starts to the last row, the time outside the runs [s], the rows)."""
    marks: list[float] = []

    def progress(done: int, failed: int, fe: int, passed: int, total: int) -> None:
        marks.append(time.perf_counter())

    with tempfile.TemporaryDirectory() as d:
        run_campaign(mission, Path(d) / "c", runs, CampaignOptions(seed=11, preroll_s=preroll), workers=workers,
                     worst=0, progress=progress)
        rows = [r for r in read_table(Path(d) / "c" / "runs.parquet") if r["status"] == "ok"]
    elapsed = marks[-1] - marks[0]
    return elapsed, elapsed - sum(r["wall_time_s"] for r in rows) / workers, rows


def _s(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.3f} s"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mission", type=Path, default=ROOT / "tests" / "data" / "campaign_small.yaml")
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--preroll", type=float, default=5.0)
    args = ap.parse_args()
    res = {w: measure(args.mission, args.runs, w, args.preroll) for w in (1, 2)}
    rate = {w: args.runs / (el / 60.0) for w, (el, _, _) in res.items()}
    rows = []
    for w, (el, start, rs) in res.items():
        name = f"{w} worker{'s' if w > 1 else ''}"
        rows += [(f"{name}: elapsed", f"{el:.1f} s for {args.runs} runs ({start:.1f} s outside the runs)"),
                 (f"{name}: runs/min/worker", f"{rate[w] / w:.2f}"),
                 (f"{name}: run wall / CPU median", f"{statistics.median(r['wall_time_s'] for r in rs):.2f} s / "
                                                    f"{statistics.median(r['cpu_time_s'] for r in rs):.2f} s")]
    rows += [("speed-up 1 -> 2 workers", f"{rate[2] / rate[1]:.2f}x"),
             ("1000 runs at the 2-worker rate", f"{1000 / rate[2]:.0f} min (goal <= 10 min)")]
    cpu = cpu_split(res[1][2] + res[2][2])
    rows.append(("CPU per run (median)", f"{_s(cpu['total'])} over {cpu['runs']} rows"))
    for side in ("underwater", "space"):
        c = cpu[side]
        rows.append((f"  {side}", f"setup {_s(c['setup'])} (new NMPC {_s(c['setup_fresh'])}, pooled "
                                  f"{_s(c['setup_reused'])}), loop {_s(c['loop'])}, judge {_s(c['judge'])}"))
    report(f"spaceval campaign {args.mission.name}", rows)


if __name__ == "__main__":
    main()
