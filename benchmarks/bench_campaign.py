"""Campaign throughput: runs per minute per worker with 1 and 2 Dask workers, the speed-up from 1 to 2, and the
time a 1000-run campaign would take at that rate (the issue's goal: 1000 planar runs in ≤ 10 min on 2 cores).

    .venv/bin/python benchmarks/bench_campaign.py                       # tests/data/campaign_small.yaml, 6 runs
    .venv/bin/python benchmarks/bench_campaign.py --mission missions/planar.yaml --runs 4

Both campaigns run the same runs (same seed), each into a fresh directory, one after the other. The elapsed time
counts from before the cluster starts to the last run's row (plan, cluster start-up and the workers' first
compile included: what a user waits for); the per-run median is the rows' own wall time (one run, both robots).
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

ROOT = Path(__file__).resolve().parents[1]


def measure(mission: Path, runs: int, workers: int, preroll: float) -> tuple[float, list[float]]:
    """(elapsed [s] from before the cluster starts to the last row, the rows' wall times [s])."""
    marks: list[float] = []

    def progress(done: int, failed: int, fe: int, passed: int, total: int) -> None:
        marks.append(time.perf_counter())

    with tempfile.TemporaryDirectory() as d:
        run_campaign(mission, Path(d) / "c", runs, CampaignOptions(seed=11, preroll_s=preroll), workers=workers,
                     worst=0, progress=progress)
        rows = read_table(Path(d) / "c" / "runs.parquet")
    return marks[-1] - marks[0], [r["wall_time_s"] for r in rows if r["status"] == "ok"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mission", type=Path, default=ROOT / "tests" / "data" / "campaign_small.yaml")
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--preroll", type=float, default=5.0)
    args = ap.parse_args()
    res = {w: measure(args.mission, args.runs, w, args.preroll) for w in (1, 2)}
    rate = {w: args.runs / (el / 60.0) for w, (el, _) in res.items()}
    rows = []
    for w, (el, walls) in res.items():
        rows += [(f"{w} worker{'s' if w > 1 else ''}: elapsed", f"{el:.1f} s for {args.runs} runs"),
                 (f"{w} worker{'s' if w > 1 else ''}: runs/min/worker", f"{rate[w] / w:.2f}"),
                 (f"{w} worker{'s' if w > 1 else ''}: run wall median", f"{statistics.median(walls):.1f} s")]
    rows += [("speed-up 1 -> 2 workers", f"{rate[2] / rate[1]:.2f}x"),
             ("1000 runs at the 2-worker rate", f"{1000 / rate[2]:.0f} min (goal <= 10 min)")]
    report(f"spaceval campaign {args.mission.name}", rows)


if __name__ == "__main__":
    main()
