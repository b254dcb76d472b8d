"""The PX4 bridge: `spaceval fly` against `spaceval sil` over DDS on the loopback interface.

* lockstep, the planar mission's underwater run (85 s with the pre-roll): how fast the served vehicle runs
  (simulated / wall time of the served run; goal ≥ 20×), and fly's turnaround from taking an odometry sample to
  sending the setpoint that answers it, beyond the controller's own step (goal median ≤ 2 ms, p99 ≤ 10 ms);
* real time, the short test mission: the same turnaround at 20 Hz, and the odometry's arrival jitter.

Each run is repeated ``--repeat`` times; medians over the runs are printed (and every run's figures)."""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import report  # noqa: E402
from spaceval.bridge.dds import use_loopback  # noqa: E402
from spaceval.cli import main as cli  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SPACEVAL = str(Path(sys.executable).with_name("spaceval"))


def one(mission: Path, plan: Path, out: Path, domain: int, lockstep: bool) -> tuple[dict, dict]:
    sil = subprocess.Popen([SPACEVAL, "sil", str(mission), "--plan", str(plan), "--serve", "px4:bench", "--loopback",
                            "--domain", str(domain), "--json", *(["--lockstep"] if lockstep else [])],
                           stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        rc = cli(["fly", str(mission), "--plan", str(plan), "--robot", "px4:bench", "--arm", "--start", "now",
                  "--loopback", "--domain", str(domain), "-o", str(out), "--quiet"])
        so, _ = sil.communicate(timeout=120)
    finally:
        sil.kill()
    if rc != 0:
        raise SystemExit(f"fly exited with {rc}")
    return json.loads((out / "summary.json").read_text()), json.loads(so)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()
    use_loopback()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for name, mission, lockstep in (("lockstep, planar", ROOT / "missions" / "planar.yaml", True),
                                        ("real time, small", ROOT / "tests" / "data" / "campaign_small.yaml", False)):
            plan = d / f"plan-{name[:4]}"
            cli(["plan", str(mission), "-o", str(plan), "--quiet"])
            cli(["map", str(plan), "--quiet"])
            med, p99, rtf = [], [], []
            for i in range(args.repeat):
                s, served = one(mission, plan, d / f"{name[:4]}-{i}", 150 + i + (10 if lockstep else 0), lockstep)
                link = s["link"]
                med.append(link["beyond_controller_median_ms"])
                p99.append(link["beyond_controller_p99_ms"])
                rtf.append(served["realtime_factor"])
                print(f"  {name} run {i}: beyond the controller median {med[-1]:.3f} ms, p99 {p99[-1]:.3f} ms; "
                      f"turnaround median {link['turnaround_median_ms']:.3f} ms; served at {rtf[-1]:.1f}x real "
                      f"time; verdict {s['underwater']['verdict']}", flush=True)
            rows.append((f"{name}: fly beyond the controller", f"median {statistics.median(med):.3f} ms, p99 "
                                                               f"{statistics.median(p99):.3f} ms (goal ≤ 2 / ≤ 10)"))
            rows.append((f"{name}: sil speed", f"{statistics.median(rtf):.1f}x real time"
                         + (" (goal ≥ 20x in lockstep)" if lockstep else "")))
    report("spaceval fly / sil over DDS (loopback)", rows)


if __name__ == "__main__":
    main()
