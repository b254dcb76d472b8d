"""Time-scaling (eq. 15) wall time for both missions' plans (goal ≤ 2 s), median of repeated runs."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_time, report  # noqa: E402
from spaceval.mapping.io import map_plan  # noqa: E402
from spaceval.mission import load_mission  # noqa: E402
from spaceval.planning.planner import plan  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    rows = []
    for name in ("planar", "inspection3d"):
        m = load_mission(ROOT / "missions" / f"{name}.yaml")
        r = plan(m)
        t = median_time(lambda m=m, r=r: map_plan(m, r), repeat=7)
        mp = map_plan(m, r)
        rows.append((name, f"{t * 1e3:.1f} ms median (goal <= 2 s); Δt {r.dt:g} -> {mp.scaling.dt_underwater:.4g} s, "
                           f"α {r.alpha:.4g}, certified {mp.summary()['certified']}"))
    report("time scaling (eq. 15)", rows)


if __name__ == "__main__":
    main()
