"""The live bridges: `spaceval fly` against `spaceval sil`, PX4 over DDS on the loopback interface and ArduSub over
MAVLink on 127.0.0.1, in the same run, the two interleaved (PX4, ArduSub, PX4, ArduSub, …: the same load for both).

* lockstep, the planar mission's underwater run (85 s with the pre-roll): how fast the served vehicle runs
  (simulated / wall time of the served run; goal ≥ 20×), and fly's step overhead — the turnaround from taking a
  pose sample to sending the command that answers it, beyond the controller's own step (PX4's goal median ≤ 2 ms,
  p99 ≤ 10 ms) — with ArduSub's as a ratio to PX4's (its overhead adds the RC normalisation, ``wrench_to_rc``, and
  pymavlink's encoding and parsing);
* real time, the short test mission: the same turnaround at 20 Hz.

``--ardusub-pose SOURCE`` flies the ArduSub case with another pose source (``fly/sil --pose-source``; ``dds:TOPIC``
goes over DDS on lo). Each case runs ``--repeat`` times; every run's figures and the medians over the runs are
printed."""

from __future__ import annotations

import argparse
import contextlib
import io
import json
import socket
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
CASES = {"lockstep": (ROOT / "missions" / "planar.yaml", True),
         "realtime": (ROOT / "tests" / "data" / "campaign_small.yaml", False)}


def _free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def one(robot: str, mission: Path, plan: Path, out: Path, domain: int, lockstep: bool,
        pose: str = "local_position_ned") -> tuple[dict, dict]:
    """One fly (in this process) against one sil (a subprocess): fly's summary and sil's."""
    dds = ["--loopback", "--domain", str(domain)]
    if robot == "px4":
        serve, fly = ["--serve", "px4:bench", *dds], ["--robot", "px4:bench", *dds]
    else:
        port = _free_port()
        source = ["--pose-source", pose, *(dds if pose.startswith("dds:") else [])]
        serve = ["--serve", f"mavlink:udpout:127.0.0.1:{port}", *source]
        fly = ["--robot", f"ardusub:udpin:127.0.0.1:{port}", *source]
    sil = subprocess.Popen([SPACEVAL, "sil", str(mission), "--plan", str(plan), *serve, "--json",
                            *(["--lockstep"] if lockstep else [])], stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
                           text=True)
    try:
        with contextlib.redirect_stdout(io.StringIO()):  # fly's result table: the figures below say it
            rc = cli(["fly", str(mission), "--plan", str(plan), *fly, "--arm", "--start", "now", "-o", str(out),
                      "--quiet", "--no-figures"])
        so, _ = sil.communicate(timeout=300)
    finally:
        sil.kill()
        sil.wait()
    if rc != 0:
        raise SystemExit(f"fly ({robot}) exited with {rc}: {(out / 'summary.json').read_text()}")
    return json.loads((out / "summary.json").read_text()), json.loads(so)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--cases", default="lockstep,realtime", help="lockstep, realtime or both (default)")
    ap.add_argument("--ardusub-pose", default="local_position_ned", metavar="SOURCE",
                    help="the ArduSub case's pose source (default local_position_ned)")
    args = ap.parse_args()
    use_loopback()
    rows = []
    with tempfile.TemporaryDirectory() as d:
        d = Path(d)
        for case in args.cases.split(","):
            mission, lockstep = CASES[case]
            plan = d / f"plan-{case}"
            cli(["plan", str(mission), "-o", str(plan), "--quiet"])
            cli(["map", str(plan), "--quiet"])
            fig: dict[str, dict[str, list[float]]] = {r: {"median": [], "p99": [], "rtf": []} for r in ("px4", "ardusub")}
            for i in range(args.repeat):
                for robot in ("px4", "ardusub"):
                    s, served = one(robot, mission, plan, d / f"{case}-{robot}-{i}", 150 + i + (10 if lockstep else 0),
                                    lockstep, args.ardusub_pose)
                    link, f = s["link"], fig[robot]
                    f["median"].append(link["beyond_controller_median_ms"])
                    f["p99"].append(link["beyond_controller_p99_ms"])
                    f["rtf"].append(served["realtime_factor"])
                    print(f"  {case} {robot} run {i}: beyond the controller median {f['median'][-1]:.3f} ms, p99 "
                          f"{f['p99'][-1]:.3f} ms; turnaround median {link['turnaround_median_ms']:.3f} ms; served at "
                          f"{f['rtf'][-1]:.1f}x real time; verdict {s['underwater']['verdict']} δ "
                          f"{s['underwater']['delta']:.4f}; pose {link['pose']}", flush=True)
            med = {r: {k: statistics.median(v) for k, v in f.items()} for r, f in fig.items()}
            px, ar = med["px4"], med["ardusub"]
            goal = " (goal ≤ 2 / ≤ 10)"
            rows.append((f"{case}: PX4 beyond the controller", f"median {px['median']:.3f} ms, p99 {px['p99']:.3f} ms"
                         + goal))
            rows.append((f"{case}: ArduSub beyond the controller",
                         f"median {ar['median']:.3f} ms, p99 {ar['p99']:.3f} ms ({args.ardusub_pose}); ratio to PX4 "
                         f"{ar['median'] / px['median']:.2f} / {ar['p99'] / px['p99']:.2f}"))
            rows.append((f"{case}: sil speed", f"PX4 {px['rtf']:.1f}x, ArduSub {ar['rtf']:.1f}x real time"
                         + (" (goal ≥ 20x in lockstep)" if lockstep else "")))
    report("spaceval fly / sil: PX4 over DDS and ArduSub over MAVLink (loopback)", rows)


if __name__ == "__main__":
    main()
