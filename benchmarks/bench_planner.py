"""Wall time of the robust STL MILP (paper eq. 14) to proven optimality, planar and 3-D missions.

Usage: ``python benchmarks/bench_planner.py [--runs N] [--modes mission|lexicographic,weighted]
[--input-sets envelope,box] [--missions planar,inspection3d] [--time-limit S]`` (defaults: each mission's own
mode, the envelope input set, 3 runs).

Prints one row per (mission, input set, mode, solver): median wall time over N runs [s], the ratio to the
goal (planar ≤ 5 s, 3-D ≤ 60 s on a 2-core machine) and to HiGHS, α*, ρ, status, MIP gap and node count.
SCIP (pyscipopt) and Gurobi are included when importable.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from spaceval.mission import load_mission
from spaceval.planning import plan
from spaceval.planning.solvers import solver_available

ROOT = Path(__file__).resolve().parents[1]
GOALS = {"planar": 5.0, "inspection3d": 60.0}  # s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--missions", default="planar,inspection3d")
    ap.add_argument("--modes", default="mission",
                    help="comma list of weighted, lexicographic or mission (the mission file's own mode); the "
                         "3-D weighted solve takes minutes")
    ap.add_argument("--input-sets", default="envelope")
    ap.add_argument("--time-limit", type=float, default=300.0)
    args = ap.parse_args()
    solvers = [s for s in ("highs", "scip", "gurobi") if solver_available(s) is None]
    skipped = {s: solver_available(s) for s in ("scip", "gurobi") if s not in solvers}
    for s, why in skipped.items():
        print(f"# {s}: {why}")
    print(f"{'mission':<13} {'U':<9} {'mode':<14} {'solver':<7} {'median_s':>9} {'goal_ratio':>10} {'vs_highs':>8} "
          f"{'alpha':>8} {'rho':>9} {'status':<10} {'gap':>8} {'nodes':>7}")
    for name in args.missions.split(","):
        m = load_mission(ROOT / "missions" / f"{name}.yaml")
        for iset in args.input_sets.split(","):
            for mode in args.modes.split(","):
                mode = m.planner.mode if mode == "mission" else mode
                base = None
                for solver in solvers:
                    times, r = [], None
                    for _ in range(args.runs):
                        r = plan(m, solver=solver, mode=mode, input_set=iset, time_limit=args.time_limit)
                        times.append(r.solve_time_s)
                    med = statistics.median(times)
                    base = med if solver == "highs" else base
                    ratio = med / base if base else float("nan")
                    print(f"{name:<13} {iset:<9} {mode:<14} {solver:<7} {med:9.2f} {med / GOALS[name]:10.2f} "
                          f"{ratio:8.2f} {r.alpha:8.4f} {r.rho:9.6f} {r.status:<10} {r.mip_gap:8.1e} {r.nodes:7d}",
                          flush=True)


if __name__ == "__main__":
    main()
