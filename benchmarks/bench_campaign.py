"""Campaign cost per run, before and after, in one run: CPU per run (median and mean, per robot and phase), the
ratio, and the projected wall time of a 1000-run campaign on 2 workers (the issue's goal: 1000 planar runs in
≤ 6 min on 2 cores, i.e. a mean of ≤ 0.72 s of CPU per run).

    .venv/bin/python benchmarks/bench_campaign.py --mission missions/planar.yaml --runs 24
    .venv/bin/python benchmarks/bench_campaign.py --mission missions/planar.yaml --before c3e2200 --runs 24
    .venv/bin/python benchmarks/bench_campaign.py --mission missions/planar.yaml --runs 6 --cluster --no-ab
    .venv/bin/python benchmarks/bench_campaign.py --mission missions/planar.yaml --builds 6 --no-ab

**Before and after in one run** (default): the code of ``--before REV`` (a git revision, default
:data:`BEFORE`: the commit before issue #27's speed work) is checked out into a temporary ``git worktree`` (no
network) and the working tree's code is the "after"; each runs in its own worker process
(``python bench_campaign.py --worker``, ``PYTHONPATH`` its ``src``), which plans the mission once, flies one warm-up
run and then executes the campaign's runs ``0..R−1`` (``campaign.execute.execute_run``, the function a Dask worker
runs, with the worker's NMPC pool) one by one as it is told, returning each row. The two workers run the same run
at the same time, one per core — the load of a 2-worker campaign, and whatever else the machine does hits both
alike. The rows' CPU columns (worker thread CPU time: ``cpu_time_s`` for the whole run, per robot ``setup``,
``loop``, ``judge``) give medians, means and the ratio of the means; the projected campaign wall time is
``1000 × mean / 2`` (the 1000-run planar campaign of 24 Dec 2026 took 1.04× that: 17.0 min at a mean of 1.96 s).
The two codes must sample the same runs: the outcome columns of their rows are compared and the differences
printed (a ρ that moved by rounding is expected; a verdict that flips is not).

``--cluster``: the Dask measurement (the working tree's code): the same runs as a campaign with 1 and with 2
LocalCluster workers, runs per minute per worker and the elapsed time (plan, cluster start and the workers' first
builds included). ``--builds K``: the per-run build costs alone (truth plants and EKFs) over K runs in this process.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import report  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
#: the code before issue #27's speed work (part 1): the default "before" of the A/B
BEFORE = "c3e2200"
#: the CPU columns of a row compared (per robot: uw_…, sp_…)
PHASES = ("setup", "loop", "judge")


def measure(mission: Path, runs: int, workers: int, preroll: float) -> tuple[float, float, list[dict]]:
    """(elapsed [s] from before the cluster starts to the last row, the time outside the runs [s], the rows)."""
    from spaceval.campaign.driver import run_campaign
    from spaceval.campaign.sampling import CampaignOptions
    from spaceval.campaign.store import read_table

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
    from spaceval.campaign.sampling import CampaignOptions, sample_run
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


# --- before and after in one run -------------------------------------------------------------------------------


def worker(mission: Path, preroll: float, seed: int) -> None:
    """``--worker``: plan ``mission`` once, fly one warm-up run (its index far beyond the measured ones), then for
    every run index read from stdin execute the run and write its row as one JSON line (stdout); the first line
    says which spaceval this is."""
    import spaceval
    from spaceval.campaign.driver import context
    from spaceval.campaign.execute import execute_run
    from spaceval.campaign.sampling import CampaignOptions
    from spaceval.mission import load_mission

    out = sys.stdout
    sys.stdout = sys.stderr  # whatever the code prints does not reach the protocol
    ctx = context(load_mission(mission), CampaignOptions(seed=seed, preroll_s=preroll))
    execute_run(ctx, 10**6)
    print(json.dumps({"spaceval": str(Path(spaceval.__file__).resolve().parent)}), file=out, flush=True)
    for line in sys.stdin:
        row = execute_run(ctx, int(line))
        print(json.dumps(row, default=str), file=out, flush=True)


class _Worker:
    """A ``--worker`` subprocess on the spaceval of ``src``."""

    def __init__(self, src: Path, mission: Path, preroll: float, seed: int, log: Path) -> None:
        env = {**os.environ, "PYTHONPATH": str(src)}
        self._log = open(log, "w")  # noqa: SIM115 (closed in close())
        self.proc = subprocess.Popen([sys.executable, str(Path(__file__).resolve()), "--worker", "--mission",
                                      str(mission), "--preroll", repr(preroll), "--seed", str(seed)],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=self._log, text=True,
                                     env=env, cwd=str(src.parent))
        self.tree = Path(self.read()["spaceval"])
        if not self.tree.is_relative_to(src):
            raise SystemExit(f"the worker for {src} imported spaceval from {self.tree}")

    def send(self, index: int) -> None:
        self.proc.stdin.write(f"{index}\n")
        self.proc.stdin.flush()

    def read(self) -> dict:
        line = self.proc.stdout.readline()
        if not line:
            raise SystemExit(f"a worker stopped (its log: {self._log.name})")
        return json.loads(line)

    def close(self) -> None:
        self.proc.stdin.close()
        self.proc.wait(timeout=60)
        self._log.close()


def ab(mission: Path, runs: int, preroll: float, seed: int, before: str) -> tuple[list[dict], list[dict]]:
    """The rows of runs 0..runs−1 on the code of ``before`` and on the working tree's, the two workers running the
    same run at the same time (see the module docstring)."""
    with tempfile.TemporaryDirectory() as d:
        tree = Path(d) / "before"
        subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", "-q", str(tree), before], check=True)
        try:
            print(f"before: {before} in {tree}; after: the working tree {ROOT}; planning in both workers",
                  file=sys.stderr)
            ws = {"before": _Worker(tree / "src", mission, preroll, seed, Path(d) / "before.log"),
                  "after": _Worker(ROOT / "src", mission, preroll, seed, Path(d) / "after.log")}
            rows: dict[str, list[dict]] = {"before": [], "after": []}
            for i in range(runs):
                for w in ws.values():
                    w.send(i)
                for name, w in ws.items():
                    rows[name].append(w.read())
                b, a = rows["before"][-1], rows["after"][-1]
                print(f"run {i}: scale {a.get('scale', math.nan):.2f}, CPU {b['cpu_time_s']:.2f} -> "
                      f"{a['cpu_time_s']:.2f} s", file=sys.stderr)
            for w in ws.values():
                w.close()
        finally:
            subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], check=False)
    return rows["before"], rows["after"]


def _stats(rows: list[dict], col: str) -> tuple[float, float]:
    v = [float(r[col]) for r in rows if r.get(col) is not None]
    return (statistics.median(v), statistics.mean(v)) if v else (math.nan, math.nan)


def _differences(before: list[dict], after: list[dict]) -> list[tuple[str, str]]:
    """The outcome columns that differ between the two codes' rows (timing columns left out)."""
    skip = ("wall_time_s", "cpu_time_s", "realtime_factor", "solver_median_ms", "_cpu_s", "controller_reused",
            "sha256", "_file", "worker")
    verdicts, moved, only = 0, {}, set()
    for b, a in zip(before, after, strict=True):
        only |= set(a) ^ set(b)
        for k in sorted(set(a) & set(b)):
            if any(x in k for x in skip):
                continue
            vb, va = b.get(k), a.get(k)
            if vb == va:
                continue
            if isinstance(vb, (int, float)) and isinstance(va, (int, float)) and not isinstance(va, bool):
                moved[k] = max(moved.get(k, 0.0), abs(float(va) - float(vb)))
            else:
                verdicts += k.endswith(("verdict", "satisfaction", "within_bounds", "fault_flagged"))
                moved.setdefault(k, math.inf)
    rows = [("rows compared", f"{len(after)} (verdicts / satisfactions / bounds that differ: {verdicts})")]
    if only:
        rows.append(("columns of one code only", ", ".join(sorted(only))))
    if moved:
        worst = sorted(moved.items(), key=lambda kv: -kv[1])[:8]
        rows.append(("largest differences", ", ".join(f"{k} {v:.2g}" for k, v in worst)))
    else:
        rows.append(("largest differences", "none: every outcome column equal"))
    for col in ("uw_robustness", "sp_robustness", "uw_delta", "sp_delta", "uw_delivered_scale", "sp_delivered_scale"):
        d = sorted(abs(float(a[col]) - float(b[col])) for b, a in zip(before, after, strict=True)
                   if isinstance(a.get(col), (int, float)) and isinstance(b.get(col), (int, float)))
        if d:
            rows.append((f"  |Δ {col}|", f"median {statistics.median(d):.2g}, max {d[-1]:.2g}, "
                                         f"{sum(v > 1e-6 for v in d)} of {len(d)} runs above 1e-6"))
    return rows


def ab_report(mission: Path, before_rev: str, before: list[dict], after: list[dict]) -> None:
    rows: list[tuple[str, str]] = []
    for name, rs in (("before", before), ("after", after)):
        med, mean = _stats(rs, "cpu_time_s")
        rows.append((f"{name}: CPU per run", f"median {med:.3f} s, mean {mean:.3f} s over {len(rs)} runs; 1000 runs on "
                                            f"2 workers ≈ {1000 * mean / 2 / 60:.1f} min"))
        for side, label in (("uw", "underwater"), ("sp", "space")):
            parts = []
            for ph in PHASES:
                m_, a_ = _stats(rs, f"{side}_{ph}_cpu_s")
                parts.append(f"{ph} {m_:.3f} ({a_:.3f})")
            rows.append((f"  {label} median (mean)", ", ".join(parts)))
    (mb, ab_), (ma, aa) = _stats(before, "cpu_time_s"), _stats(after, "cpu_time_s")
    rows.append(("ratio before / after", f"mean {ab_ / aa:.2f}x, median {mb / ma:.2f}x (goal: mean >= 2.7x, "
                                         "<= 0.72 s, 1000 runs <= 6 min)"))
    for side, label in (("uw", "underwater"), ("sp", "space")):
        (_, lb), (_, la) = _stats(before, f"{side}_loop_cpu_s"), _stats(after, f"{side}_loop_cpu_s")
        rows.append((f"  {label} loop ratio (means)", f"{lb / la:.2f}x"))
    rows += _differences(before, after)
    report(f"spaceval campaign {mission.name}: {before_rev} -> working tree, CPU per run", rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--mission", type=Path, default=ROOT / "tests" / "data" / "campaign_small.yaml")
    ap.add_argument("--runs", type=int, default=24, help="runs 0..R-1 of the campaign (seed --seed)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--preroll", type=float, default=5.0)
    ap.add_argument("--before", default=BEFORE, metavar="REV", help=f"the code before (git revision; default {BEFORE})")
    ap.add_argument("--no-ab", action="store_true", help="skip the before/after comparison")
    ap.add_argument("--no-campaigns", action="store_true",
                    help="the earlier spelling of --no-ab (e.g. with --builds K: only the build costs)")
    ap.add_argument("--cluster", action="store_true", help="also the Dask campaigns with 1 and 2 workers")
    ap.add_argument("--builds", type=int, default=0, metavar="K",
                    help="measure the per-run build costs alone over K runs in this process (0: not)")
    ap.add_argument("--plan", type=Path, default=None, metavar="DIR",
                    help="a saved plan of the mission (`spaceval plan -o DIR`) for the build costs (default: plan)")
    ap.add_argument("--rows", type=Path, default=None, metavar="FILE", help="write both codes' rows (JSON) here")
    ap.add_argument("--worker", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args()
    mission = args.mission.resolve()
    if args.worker:
        worker(mission, args.preroll, args.seed)
        return
    if not (args.no_ab or args.no_campaigns):
        before, after = ab(mission, args.runs, args.preroll, args.seed, args.before)
        if args.rows is not None:
            args.rows.write_text(json.dumps({"before": before, "after": after, "before_rev": args.before}))
        ab_report(mission, args.before, before, after)
    rows: list[tuple[str, str]] = []
    if args.builds:
        bc = build_costs(mission, args.builds, args.preroll, args.plan)
        for name, v in bc.items():
            later = statistics.median(v[1:]) if len(v) > 1 else None
            rows.append((f"build {name}", f"first run {v[0]:.3f} s, later runs median {_s(later)}"))
        total = [sum(v[i] for v in bc.values()) for i in range(args.builds)]
        rows.append(("build costs per run (both robots)", f"first {total[0]:.3f} s, later median "
                                                          f"{_s(statistics.median(total[1:]) if len(total) > 1 else None)}"))
    if args.cluster:
        from spaceval.campaign.summary import cpu_split

        runs = min(args.runs, 8)
        res = {w: measure(mission, runs, w, args.preroll) for w in (1, 2)}
        rate = {w: runs / (el / 60.0) for w, (el, _, _) in res.items()}
        for w, (el, start, rs) in res.items():
            name = f"{w} worker{'s' if w > 1 else ''}"
            rows += [(f"{name}: elapsed", f"{el:.1f} s for {runs} runs ({start:.1f} s outside the runs)"),
                     (f"{name}: runs/min/worker", f"{rate[w] / w:.2f}"),
                     (f"{name}: run wall / CPU median", f"{statistics.median(r['wall_time_s'] for r in rs):.2f} s / "
                                                        f"{statistics.median(r['cpu_time_s'] for r in rs):.2f} s")]
        rows += [("speed-up 1 -> 2 workers", f"{rate[2] / rate[1]:.2f}x"),
                 ("1000 runs at the 2-worker rate", f"{1000 / rate[2]:.0f} min")]
        cpu = cpu_split(res[1][2] + res[2][2])
        rows.append(("CPU per run (median)", f"{_s(cpu['total'])} over {cpu['runs']} rows"))
        for side in ("underwater", "space"):
            c = cpu[side]
            rows.append((f"  {side}", f"setup {_s(c['setup'])} (new NMPC {_s(c['setup_fresh'])}, pooled "
                                      f"{_s(c['setup_reused'])}), loop {_s(c['loop'])}, judge {_s(c['judge'])}"))
    if rows:
        report(f"spaceval campaign {mission.name} (working tree)", rows)


if __name__ == "__main__":
    main()
