"""Campaign throughput: runs per minute per worker with 1 and 2 Dask workers, the speed-up from 1 to 2, the time a
1000-run campaign would take at that rate (the issue's goal: 1000 planar runs in ≤ 10 min on 2 cores), and where
a run's CPU time goes (the rows' CPU columns, docs/campaigns.md).

    .venv/bin/python benchmarks/bench_campaign.py                       # tests/data/campaign_small.yaml, 6 runs
    .venv/bin/python benchmarks/bench_campaign.py --mission missions/planar.yaml --runs 4
    .venv/bin/python benchmarks/bench_campaign.py --mission missions/planar.yaml --plan DIR --builds 6 --no-campaigns

Both campaigns run the same runs (same seed), each into a fresh directory, one after the other (no worst-run
reports). The elapsed time counts from before the cluster starts to the last run's row (plan, cluster start-up
and the workers' first builds included: what a user waits for); "outside the runs" is the elapsed time less the
rows' wall times divided by the workers (planning, start-up, shipping, a worker idle at the end). The CPU split is the medians over both campaigns' rows of the worker thread's CPU time:
per robot the setup (controller, estimators, reference, plant; with a newly built NMPC and with one reused from
the worker's pool), the closed loop and the judge. First (``--builds K``, default 4): the per-run build costs
alone, the truth plants and the EKFs built for K runs in turn in this process (:func:`build_costs`).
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


def build_costs(mission: Path, runs: int, preroll: float, plan: Path | None) -> dict[str, list[float]]:
    """The per-run build costs alone, in this process, for runs 0..runs−1 one after the other (a worker's
    sequence): per robot the truth plant (construction, reset and its first block of 5 ticks: the CasADi block
    function) and the EKFs (construction and their first blocks of 2 and 3 updates), thread CPU time [s]."""
    import numpy as np

    from spaceval.campaign.execute import CampaignContext, scenarios
    from spaceval.campaign.sampling import sample_run
    from spaceval.control.ekf import DisturbanceEKF, DualEKF
    from spaceval.mission import load_mission
    from spaceval.models.factory import nominal_model
    from spaceval.sim.registry import make_plant
    from spaceval.validation.pipeline import ValidateOptions, prepare

    m = load_mission(mission)
    opts = CampaignOptions(seed=11, preroll_s=preroll)
    prep = prepare(m, ValidateOptions(preroll_s=preroll), saved_plan=plan)
    ctx = CampaignContext(m, prep, m.underwater, m.space, opts)
    out: dict[str, list[float]] = {}
    for i in range(runs):
        for sc in scenarios(ctx, sample_run(opts, i, m, ctx.underwater, ctx.space)):
            c0 = time.thread_time()
            plant = make_plant(sc.plant, sc.platform)
            plant.reset(sc.knots.reference().states(np.array([0.0]))[0], sc.seed)
            plant.advance(np.zeros(6), 5)
            c1 = time.thread_time()
            if sc.role == "underwater":
                d = DualEKF(nominal_model(sc.space_platform, orbital=True), nominal_model(sc.platform), sc.ekf, sc.ekf)
                ekfs = [d.space, d.underwater]
            else:
                ekfs = [DisturbanceEKF(nominal_model(sc.platform, orbital=True), sc.ekf)]
            for e in ekfs:
                for k in (2, 3):
                    e.update_many(0.02 * np.arange(k), np.zeros((k, 6)), np.zeros(6), np.tile([1.0, 0, 0, 0], (k, 1)))
            c2 = time.thread_time()
            out.setdefault(f"{sc.role} plant", []).append(c1 - c0)
            out.setdefault(f"{sc.role} EKFs", []).append(c2 - c1)
    return out


def _s(v: float | None) -> str:
    return "n/a" if v is None else f"{v:.3f} s"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mission", type=Path, default=ROOT / "tests" / "data" / "campaign_small.yaml")
    ap.add_argument("--runs", type=int, default=6)
    ap.add_argument("--preroll", type=float, default=5.0)
    ap.add_argument("--builds", type=int, default=4, metavar="K",
                    help="measure the per-run build costs alone over K runs in this process (0: not)")
    ap.add_argument("--plan", type=Path, default=None, metavar="DIR",
                    help="a saved plan of the mission (`spaceval plan -o DIR`) for the build costs (default: plan)")
    ap.add_argument("--no-campaigns", action="store_true", help="only the build costs")
    args = ap.parse_args()
    rows: list[tuple[str, str]] = []
    if args.builds:
        bc = build_costs(args.mission, args.builds, args.preroll, args.plan)
        for name, v in bc.items():
            later = statistics.median(v[1:]) if len(v) > 1 else None
            rows.append((f"build {name}", f"first run {v[0]:.3f} s, later runs median {_s(later)}"))
        total = [sum(v[i] for v in bc.values()) for i in range(args.builds)]
        rows.append(("build costs per run (both robots)", f"first {total[0]:.3f} s, later median "
                                                          f"{_s(statistics.median(total[1:]) if len(total) > 1 else None)}"))
    if args.no_campaigns:
        report(f"spaceval campaign build costs {args.mission.name}", rows)
        return
    res = {w: measure(args.mission, args.runs, w, args.preroll) for w in (1, 2)}
    rate = {w: args.runs / (el / 60.0) for w, (el, _, _) in res.items()}
    for w, (el, start, rs) in res.items():
        name = f"{w} worker{'s' if w > 1 else ''}"
        rows += [(f"{name}: elapsed", f"{el:.1f} s for {args.runs} runs ({start:.1f} s outside the runs)"),
                 (f"{name}: runs/min/worker", f"{rate[w] / w:.2f}"),
                 (f"{name}: run wall / CPU median", f"{statistics.median(r['wall_time_s'] for r in rs):.2f} s / "
                                                    f"{statistics.median(r['cpu_time_s'] for r in rs):.2f} s")]
    rows += [("speed-up 1 -> 2 workers", f"{rate[2] / rate[1]:.2f}x"),
             ("1000 runs at the 2-worker rate",
              f"{1000 / rate[2]:.0f} min" + (" (goal <= 10 min)" if Path(args.mission).name == "planar.yaml" else
                                             f" of {Path(args.mission).name}; the goal (<= 10 min) is for "
                                             "--mission missions/planar.yaml"))]
    cpu = cpu_split(res[1][2] + res[2][2])
    rows.append(("CPU per run (median)", f"{_s(cpu['total'])} over {cpu['runs']} rows"))
    for side in ("underwater", "space"):
        c = cpu[side]
        rows.append((f"  {side}", f"setup {_s(c['setup'])} (new NMPC {_s(c['setup_fresh'])}, pooled "
                                  f"{_s(c['setup_reused'])}), loop {_s(c['loop'])}, judge {_s(c['judge'])}"))
    report(f"spaceval campaign {args.mission.name}", rows)


if __name__ == "__main__":
    main()
