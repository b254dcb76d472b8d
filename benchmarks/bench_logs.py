"""Writing a run's logs: MCAP and NPZ for a full-size 75 s run at the pipeline's rates (100 Hz plant log,
20 Hz controller, 50 Hz estimator). Prints medians and the MCAP/NPZ ratio measured in one run.

    python benchmarks/bench_logs.py [--repeat 3]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import median_time, report  # noqa: E402
from spaceval.report.log_io import write_mcap, write_npz  # noqa: E402
from spaceval.sim.runner import RunLog, Stream  # noqa: E402


def full_size_log(duration_s: float = 75.0) -> RunLog:
    rng = np.random.default_rng(0)

    def stream(rate: float, shapes: dict[str, tuple[int, ...]]) -> Stream:
        n = int(duration_s * rate) + 1
        return Stream(t=np.arange(n) / rate, data={k: rng.normal(size=(n, *s)) for k, s in shapes.items()},
                      rate_hz=rate)

    plant = stream(100.0, {"x_true": (13,), "x_meas": (13,), "t_meas": (), "u_cmd": (6,), "achieved": (6,),
                           "applied": (6,), "thruster_commands": (8,), "thruster_forces": (8,),
                           "d_true": (6,), "d_equivalent": (6,)})
    plant.data["saturated"] = np.zeros(plant.t.size, bool)
    ctrl = stream(20.0, {"x_meas": (13,), "d_hat": (6,), "u": (6,), "u_space": (6,), "solve_time_s": ()})
    nc = ctrl.t.size
    ctrl.data.update(status=np.array(["ok"] * nc), iterations=np.ones(nc, np.int64), fallback=np.zeros(nc, bool))
    est = stream(50.0, {"d_hat": (6,), "d_cov_diag": (6,), "nis": ()})
    return RunLog(meta={"seed": 0}, streams={"plant": plant, "control": ctrl, "estimate/space": est})


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    log = full_size_log()
    with tempfile.TemporaryDirectory() as d:
        t_mcap = median_time(lambda: write_mcap(log, Path(d) / "run.mcap"), repeat=args.repeat)
        t_npz = median_time(lambda: write_npz(log, Path(d) / "run.npz"), repeat=args.repeat)
    report(f"logs of a 75 s run (median of {args.repeat})", [
        ("write_mcap", f"{t_mcap:.3f} s"), ("write_npz", f"{t_npz:.3f} s"), ("ratio mcap / npz", f"{t_mcap / t_npz:.1f}"),
    ])


if __name__ == "__main__":
    main()
