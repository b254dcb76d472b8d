"""Delivered disturbance scale, old (sized once before the run) against new (calibrated on the executed run):
the table of docs/validation.md ("A disturbance scale that means what it says").

    .venv/bin/python scripts/measure_delivery.py [--out DIR] [--missions planar inspection3d] [--scales 0.5 1 1.2 1.5]
                                                 [--heading along-track cross-track]

Plans each mission once (``spaceval plan``), then runs ``spaceval validate --plan`` for every scale and heading,
with ``--no-calibrate`` (old) and without (new), seed 0, and prints one Markdown row per run: the delivered
scale per side, the verdicts and δ, the number of runs the calibration flew and the command's wall time.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SPACEVAL = [str(Path(sys.executable).with_name("spaceval"))]  # the venv's console script


def _run(args: list[str]) -> float:
    t0 = time.perf_counter()
    subprocess.run(SPACEVAL + args, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - t0


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default="out/delivery", help="work directory (default out/delivery)")
    ap.add_argument("--missions", nargs="+", default=["planar", "inspection3d"])
    ap.add_argument("--scales", nargs="+", type=float, default=[0.5, 1.0, 1.2, 1.5])
    ap.add_argument("--heading", nargs="+", default=["0"], help="current headings (degrees or a mode)")
    a = ap.parse_args()
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    print("| mission | heading | S | side | delivered old → new | verdict old → new | δ old → new | reason (new) "
          "| runs | wall old → new [s] |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for name in a.missions:
        mission = ROOT / "missions" / f"{name}.yaml"
        plan_dir = out / f"{name}-plan"
        if not (plan_dir / "plan.npz").exists():
            _run(["plan", str(mission), "-o", str(plan_dir), "--quiet"])
        for heading in a.heading:
            for S in a.scales:
                res = {}
                for tag, extra in (("old", ["--no-calibrate"]), ("new", [])):
                    d = out / f"{name}-{heading}-{S:g}-{tag}"
                    if d.exists():
                        subprocess.run(["rm", "-rf", str(d)], check=True)
                    wall = _run(["validate", str(mission), "-o", str(d), "--plan", str(plan_dir), "--quiet",
                                 "--disturbance-scale", f"{S:g}", "--current-heading", heading, *extra])
                    res[tag] = (json.loads((d / "summary.json").read_text()), wall)
                (so, wo), (sn, wn) = res["old"], res["new"]
                for side in ("underwater", "space"):
                    o, n = so[side], sn[side]
                    print(f"| {name} | {heading} | {S:g} | {side} | {o['delivered']['delivered']:.3f} → "
                          f"{n['delivered']['delivered']:.3f} | {o['verdict']} → {n['verdict']} | {o['delta']:.3f} → "
                          f"{n['delta']:.3f} | {n['reason_code']} | {len(n['delivered']['iterations'])} | "
                          f"{wo:.1f} → {wn:.1f} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
