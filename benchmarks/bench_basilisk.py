"""The Basilisk CubeSat plant's cost per control step against spaceval's own (CasADi/NumPy) plants, as ratios
measured in one run, and the wall time of the whole 3-D validation (`spaceval validate missions/inspection3d.yaml`).

Per control step (50 ms = 5 simulation ticks at 100 Hz) each plant is driven the way the closed-loop runner
drives it when it logs at the simulation rate: one ``Plant.step`` per tick and its ``info`` read each tick; the
command changes every control step (a new allocation). Default disturbance configurations (S = 1, α = 1.2).
The 3-D validate runs once (``--no-validate`` skips it): its wall time and the closed loops' speed as
multiples of real time. Goal (issue): the Basilisk run of the 90 s mission at ≥ 20× real time.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import report  # noqa: E402
from spaceval.models.quaternion import quat_from_euler  # noqa: E402
from spaceval.sim import disturbance_plant_config, make_plant  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def pose(x, y, z, rpy):
    return np.concatenate([[x, y, z], quat_from_euler(np.asarray(rpy, float)), np.zeros(6)])


def per_control_step(plant, x0, u_scale, sim_seconds: float, repeat: int) -> float:
    """Median wall time [s] of one control step (5 ticks, ``info`` each tick)."""
    rng = np.random.default_rng(0)
    n = int(round(sim_seconds / 0.05))
    U = rng.uniform(-1, 1, (n, 6)) * u_scale
    times = []
    for _ in range(repeat):
        plant.reset(x0, 0)
        t0 = time.perf_counter()
        for k in range(n):
            for _ in range(5):
                plant.step(U[k], 0.01)
                plant.info  # noqa: B018 - the runner reads it at every logged tick
        times.append((time.perf_counter() - t0) / n)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per plant measurement")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-validate", action="store_true", help="skip the whole 3-D validate")
    args = ap.parse_args()
    cases = {
        "basilisk (cubesat)": ("cubesat", pose(2.0, 0.0, 0.0, [0.1, 0.2, 0.3]), np.array([0.5, 0.5, 0.5, .05, .05, .05])),
        "atmos_floor": ("atmos", pose(1.5, 0.0, 0.0, [0, 0, 0.2]), np.array([0.5, 0.5, 0, 0, 0, 0.05])),
        "bluerov_water": ("bluerov2_heavy", pose(1.0, 0.0, -0.5, [0, 0, 0.2]), np.array([5, 5, 5, .5, .5, .5])),
    }
    t_step = {}
    for name, (platform, x0, us) in cases.items():
        plant = make_plant(disturbance_plant_config(platform, alpha=1.2, scale=1.0, seed=0))
        per_control_step(plant, x0, us, 1.0, 1)  # warm-up (Basilisk import, compiled functions)
        t_step[name] = per_control_step(plant, x0, us, args.seconds, args.repeat)
    b = t_step["basilisk (cubesat)"]
    rows = [(f"{k}: per control step", f"{v * 1e3:7.3f} ms  ({0.05 / v:6.0f}x real time, plant alone)")
            for k, v in t_step.items()]
    rows += [("ratio basilisk / atmos_floor", f"{b / t_step['atmos_floor']:.2f}"),
             ("ratio basilisk / bluerov_water", f"{b / t_step['bluerov_water']:.2f}")]
    report(f"plants: time per 50 ms control step (median of {args.repeat} x {args.seconds:g} s simulated)", rows)

    if args.no_validate:
        return
    from spaceval.report.writer import validate
    from spaceval.validation.pipeline import ValidateOptions

    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        s = validate(ROOT / "missions" / "inspection3d.yaml", d, ValidateOptions(seed=0))
        wall = time.perf_counter() - t0
    sp, uw = s["space"], s["underwater"]
    rt = sp["realtime_factor"]
    report("spaceval validate missions/inspection3d.yaml (one run, seed 0)", [
        ("wall time", f"{wall:.1f} s"),
        ("space closed loop (basilisk)", f"{rt:.1f}x real time (goal >= 20x: {'met' if rt >= 20 else 'NOT met'}), "
                                         f"{sp['wall_time_s']:.1f} s wall"),
        ("underwater closed loop", f"{uw['realtime_factor']:.1f}x real time, {uw['wall_time_s']:.1f} s wall"),
        ("space NMPC solve", f"median {sp['solver']['median_ms']:.2f} ms"),
        ("verdicts", f"underwater {uw['verdict']}, space {sp['verdict']}"),
    ])


if __name__ == "__main__":
    main()
