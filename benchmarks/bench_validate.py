"""Wall time of the whole `spaceval validate missions/planar.yaml` job (goal ≤ 60 s on this machine) and the
closed-loop simulation speed as a multiple of real time (goal ≥ 20×)."""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import report  # noqa: E402
from spaceval.report.writer import validate  # noqa: E402
from spaceval.validation.pipeline import ValidateOptions  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    walls, rt_uw, rt_sp = [], [], []
    for i in range(args.repeat):
        with tempfile.TemporaryDirectory() as d:
            t0 = time.perf_counter()
            s = validate(ROOT / "missions" / "planar.yaml", d, ValidateOptions(seed=i))
            walls.append(time.perf_counter() - t0)
            rt_uw.append(s["underwater"]["realtime_factor"])
            rt_sp.append(s["space"]["realtime_factor"])
    med = statistics.median(walls)
    report("spaceval validate missions/planar.yaml", [
        ("runs", str(args.repeat)),
        ("wall time median", f"{med:.1f} s  (goal <= 60 s: {'met' if med <= 60 else 'NOT met'})"),
        ("underwater closed loop", f"{statistics.median(rt_uw):.1f}x real time (goal >= 20x)"),
        ("space closed loop", f"{statistics.median(rt_sp):.1f}x real time (goal >= 20x)"),
        ("simulated time", f"{s['t_f_underwater'] + 2 * s['preroll_s'] + s['t_f_space']:.1f} s per job"),
    ])


if __name__ == "__main__":
    main()
