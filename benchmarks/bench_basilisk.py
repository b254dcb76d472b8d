"""The Basilisk CubeSat plant's cost per control step against spaceval's own (CasADi/NumPy) plants, as ratios
measured in one run, and the whole 3-D validation (`spaceval validate missions/inspection3d.yaml`): its wall time
and the space closed loop's speed as a multiple of real time, with where the time goes.

1. Plants, per control step (50 ms = 5 simulation ticks at 100 Hz), driven the way the closed-loop runner drives
   them: one ``Plant.advance`` per control period with the signals of every tick (the runner logs at the
   simulation rate); the command changes every control step (a new allocation), and again with the first command
   held (the allocation runs once: the plant without it). Default disturbance configurations (S = 1, α = 1.2);
   the repeats interleaved over the plants, so that the shared machine's load changes hit all alike.
   Besides the plant as it is, the same plant stepped through Basilisk's documented Python path (per tick:
   payload objects set and written, ``StepUntilStop`` as ``ExecuteSimulation`` calls it — which hands the step to
   Basilisk's worker thread —, the states read with ``.read()`` into payload objects and converted in Python,
   the signals of each tick computed at that tick); both give the same states (checked here).
2. The 3-D validate once (``--no-validate`` skips it; ``--plan DIR`` reuses an earlier validate's plan instead of
   solving the MILP): wall and CPU time of the whole job, the space closed loop's real-time factor and the runner's
   wall-time split (plant, controller, estimators, runner).
3. The space closed loop flown again from the same plan, the runner's clock switched to this thread's CPU time:
   the split in CPU seconds, which other jobs on a shared machine do not inflate (Basilisk now runs on this
   thread, so the plant's share includes it), with the plant's parts (allocation, Basilisk's task passes, the
   compiled thrusters-and-commands call) and the EKF timed by wrappers, and what 20x real time would leave for the
   NMPC.

4. The integration step (``--no-step`` skips it): could Basilisk step at the control period (50 ms) instead of
   the 10 ms tick with the same accuracy? spaceval's Hill-frame model (RK4, the model of the cross-check test)
   flies the cross-check's thrust profile (a new command every 50 ms) through the CubeSat's 10 ms first-order
   thruster lag: at 10 ms ticks holding the lag's value at the step's end (what the plants' thruster stage
   does), at 10 ms and at 50 ms holding the lag's exact mean over the step — against the continuous lag (1 ms
   steps, mean held). Largest errors over 90 s.

Goal (issue): the Basilisk run of the 90 s mission at ≥ 20× real time. All times [ms] are medians.
"""

from __future__ import annotations

import argparse
import os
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
from spaceval.sim.cubesat_basilisk import (  # noqa: E402
    CubeSatBasiliskPlant,
    hill_force_inertial,
    relative_state,
)
from spaceval.sim.plant import BasePlant  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


class BasiliskApiStepped(CubeSatBasiliskPlant):
    """The plant stepped through Basilisk's documented Python path, for comparison (module docstring, 1.): tick by
    tick through the base class's generic block (its signals computed per tick too)."""

    _advance = BasePlant._advance  # the generic block: the thruster stage in NumPy, then _simulate tick by tick
    _simulate = BasePlant._simulate

    def _sim_step(self, x: np.ndarray, wrench_B: np.ndarray, t: float) -> np.ndarray:
        b = self._bsk
        pf, pn, pt = b["payloads"]
        mf, mn, mt = b["msgs"]
        d = self.disturbance.wrench(t)
        pf.forceRequestBody = wrench_B[0:3].tolist()
        mf.write(pf)
        r_c, v_c = self.chief(t)
        if self.disturbance.active:
            pn.forceRequestInertial = hill_force_inertial(r_c, v_c, d[0:3], 0.5 * self.dt)
            mn.write(pn)
            pt.torqueRequestBody = (wrench_B[3:6] + d[3:6]).tolist()
        else:
            pt.torqueRequestBody = wrench_B[3:6].tolist()
        mt.write(pt)
        # what SimulationBaseClass.ExecuteSimulation does for one step: StepUntilStop, on Basilisk's worker thread
        b["total"].StepUntilStop((self._k + 1) * b["dt_ns"], -1)
        ds = b["deputy"].scStateOutMsg.read()
        r_c, v_c = self.chief(t + self.dt)
        xn = np.array(relative_state(r_c, v_c, list(ds.r_BN_N), list(ds.v_BN_N), list(ds.sigma_BN),
                                     list(ds.omega_BN_B)))
        if float(xn[3:7] @ x[3:7]) < 0.0:
            xn[3:7] = -xn[3:7]
        return xn


def pose(x, y, z, rpy):
    return np.concatenate([[x, y, z], quat_from_euler(np.asarray(rpy, float)), np.zeros(6)])


def per_control_step(plant, x0, u_scale, sim_seconds: float, held: bool = False) -> tuple[float, float, np.ndarray]:
    """Wall and CPU (process) time [s] of one control step (5 ticks with the signals of every tick, as the runner
    asks for them: one ``advance`` per control period), averaged over ``sim_seconds``; final state. ``held``: the
    first command held throughout (the allocation runs once: the plant without it)."""
    rng = np.random.default_rng(0)
    n = int(round(sim_seconds / 0.05))
    U = rng.uniform(-1, 1, (n, 6)) * u_scale
    plant.reset(x0, 0)
    t0, c0 = time.perf_counter(), time.process_time()
    for k in range(n):
        plant.advance(U[0] if held else U[k], 5)
    return (time.perf_counter() - t0) / n, (time.process_time() - c0) / n, plant.state


def plants(args: argparse.Namespace) -> None:
    cubesat = ("cubesat", pose(2.0, 0.0, 0.0, [0.1, 0.2, 0.3]), np.array([0.5, 0.5, 0.5, .05, .05, .05]))
    cases = {
        "basilisk (cubesat)": (CubeSatBasiliskPlant, *cubesat),
        "basilisk, Basilisk's Python API": (BasiliskApiStepped, *cubesat),
        "atmos_floor": (None, "atmos", pose(1.5, 0.0, 0.0, [0, 0, 0.2]), np.array([0.5, 0.5, 0, 0, 0, 0.05])),
        "bluerov_water": (None, "bluerov2_heavy", pose(1.0, 0.0, -0.5, [0, 0, 0.2]), np.array([5, 5, 5, .5, .5, .5])),
    }
    built = {}
    for name, (cls, platform, x0, us) in cases.items():
        cfg = disturbance_plant_config(platform, alpha=1.2, scale=1.0, seed=0)
        built[name] = (make_plant(cfg) if cls is None else cls(cfg), x0, us)
        per_control_step(*built[name], 1.0)  # warm-up (compiled functions, caches)
    # the repeats interleaved over the plants, so that a change of the machine's load hits all of them alike
    runs = [(name, held) for name in cases for held in (False, True) if not (held and "API" in name)]
    wall, cpu, final = {r: [] for r in runs}, {r: [] for r in runs}, {}
    for _ in range(args.repeat):
        for name, held in runs:
            w, c, final[(name, held)] = per_control_step(*built[name], args.seconds, held)
            wall[(name, held)].append(w)
            cpu[(name, held)].append(c)
    t_wall = {r: statistics.median(v) for r, v in wall.items()}
    t_cpu = {r: statistics.median(v) for r, v in cpu.items()}
    b, api = ("basilisk (cubesat)", False), ("basilisk, Basilisk's Python API", False)
    same = float(np.abs(final[b] - final[api]).max())
    rows = [(f"{k}: per control step" + (", command held" if held else ""),
             f"CPU {t_cpu[(k, held)] * 1e3:6.3f} ms ({0.05 / t_cpu[(k, held)]:5.0f}x real time), "
             f"wall {t_wall[(k, held)] * 1e3:6.3f} ms") for k, held in runs]
    for other in ("atmos_floor", "bluerov_water"):
        rows += [(f"ratio basilisk / {other} (CPU)", f"{t_cpu[b] / t_cpu[(other, False)]:.2f}; command held: "
                  f"{t_cpu[(b[0], True)] / t_cpu[(other, True)]:.2f}")]
    rows += [("basilisk: the allocation's share (new command - held)",
              f"{(t_cpu[b] - t_cpu[(b[0], True)]) * 1e3:.3f} ms ({100 * (1 - t_cpu[(b[0], True)] / t_cpu[b]):.0f} %)"),
             ("ratio Basilisk's Python API / basilisk (CPU)", f"{t_cpu[api] / t_cpu[b]:.2f}"),
             ("the two Basilisk paths' final states differ by", f"{same:.1e} (must be ~0)")]
    report(f"plants: time per 50 ms control step (median of {args.repeat} interleaved x {args.seconds:g} s "
           f"simulated; load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)", rows)
    if same > 1e-9:
        raise SystemExit("the plant and Basilisk's API path disagree: the comparison is void")


def split_row(split: dict[str, float], total: float) -> str:
    return ", ".join(f"{k} {v:.2f} s ({100 * v / total:.0f} %)" for k, v in split.items())


class _PartTimer:
    """Thread-CPU time spent in named methods while active (wrappers set on the classes, removed on exit)."""

    def __init__(self, targets: list[tuple[type, str, str]]) -> None:
        self.targets, self.seconds, self.calls, self._saved = targets, {}, {}, []

    def __enter__(self) -> _PartTimer:
        for cls, name, label in self.targets:
            f = cls.__dict__[name]
            self._saved.append((cls, name, f))
            self.seconds[label], self.calls[label] = 0.0, 0

            def timed(*a, _f=f, _label=label, **k):
                c0 = time.thread_time()
                try:
                    return _f(*a, **k)
                finally:
                    self.seconds[_label] += time.thread_time() - c0
                    self.calls[_label] += 1
            setattr(cls, name, timed)
        return self

    def __exit__(self, *exc: object) -> None:
        for cls, name, f in self._saved:
            setattr(cls, name, f)


def validate3d(plan: str | None) -> None:
    from spaceval.control.allocation import ThrusterAllocator
    from spaceval.control.ekf import DisturbanceEKF
    from spaceval.mission import load_mission
    from spaceval.report.writer import write_outputs
    from spaceval.sim import cubesat_basilisk as cb
    from spaceval.sim import runner
    from spaceval.validation.pipeline import ValidateOptions, prepare, run_validation
    from spaceval.validation.scenario import fly

    load0 = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as d:
        t0, c0 = time.perf_counter(), time.process_time()
        mission = load_mission(ROOT / "missions" / "inspection3d.yaml")
        opts = ValidateOptions(seed=0)
        prepared = prepare(mission, opts, saved_plan=plan) if plan else None
        res = run_validation(mission, opts, prepared=prepared)
        write_outputs(res, d)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    sp, uw = res.space, res.underwater
    m = sp.log.meta
    rt = m["realtime_factor"]
    report(f"spaceval validate missions/inspection3d.yaml (one run, seed 0{', plan reused' if plan else ''}; load "
           f"average {load0:.1f} -> {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores)", [
        ("whole validate" + (" (without the MILP)" if plan else ""), f"wall {wall:.1f} s, CPU {cpu:.1f} s"),
        ("space closed loop (basilisk), wall clock", f"{rt:.1f}x real time (goal >= 20x: "
                                                     f"{'met' if rt >= 20 else 'NOT met'}), {m['wall_time_s']:.1f} s "
                                                     f"wall for {m['duration_s']:.0f} s"),
        ("  its wall-time split", split_row(m["time_split_s"], m["wall_time_s"])),
        ("underwater closed loop", f"{uw.log.meta['realtime_factor']:.1f}x real time, "
                                   f"{uw.log.meta['wall_time_s']:.1f} s wall"),
        ("space NMPC solve", f"median {1e3 * float(np.nanmedian(sp.log.control['solve_time_s'])):.2f} ms"),
        ("verdicts", f"underwater {uw.verdict.verdict}, space {sp.verdict.verdict}"),
    ])

    # the space closed loop again, on this thread's CPU clock (the runner times its parts with perf_counter), the
    # plant's and the estimator's parts timed by wrappers
    clock = getattr(runner, "time", None)
    if clock is None or not hasattr(clock, "perf_counter"):
        print("  (the runner no longer times with time.perf_counter: no CPU split)")
        return
    parts = [(ThrusterAllocator, "allocate", "allocation"),
             (cb.CubeSatBasiliskPlant, "_write_and_tick", "Basilisk's task passes (+ payload copies)"),
             (cb._Buffer, "__call__", "compiled: thrusters + commands"),
             (DisturbanceEKF, "update_many", "EKF updates")]
    runner.time = type("CpuClock", (), {"perf_counter": staticmethod(time.thread_time)})
    try:
        with _PartTimer(parts) as pt:
            log = fly(sp.scenario)
    finally:
        runner.time = clock
    m = log.meta
    loop = m["wall_time_s"]
    total = m["duration_s"]  # the closed loop's, pre-roll included
    ticks = round(total * 100)
    ctrl = m["time_split_s"]["controller"]
    rows = [("real-time factor on CPU time", f"{m['realtime_factor']:.1f}x ({loop:.2f} s CPU for the closed loop's "
                                             f"{total:.0f} s, {m.get('preroll_s', 0.0):.0f} s of them pre-roll)"),
            ("CPU split", split_row(m["time_split_s"], loop)),
            ("plant alone", f"{m['plant_realtime_factor']:.1f}x real time")]
    for label, sec in pt.seconds.items():
        n = max(pt.calls[label], 1)
        rows.append((f"  {label}", f"{sec:.3f} s, {pt.calls[label]} calls, {1e6 * sec / n:.1f} µs per call"))
    rows.append(("  Basilisk per tick", f"{1e6 * pt.seconds[parts[1][2]] / max(ticks, 1):.1f} µs ({ticks} ticks)"))
    rows.append(("everything but the NMPC", f"{loop - ctrl:.2f} s; 20x real time leaves {total / 20:.2f} s in all, "
                                           f"i.e. {total / 20 - (loop - ctrl):.2f} s for the NMPC (it took {ctrl:.2f} s)"))
    report("the space closed loop again, timed on CPU (thread) time", rows)


def integration_step() -> None:
    import math

    from spaceval.models.integrators import compiled_rk4_step
    from spaceval.models.quaternion import quat_angle_between
    from spaceval.models.rigid_body import SpaceRobotModel
    from spaceval.platforms import load_platform

    p = load_platform("cubesat")
    model, tau, period, n_cmd = SpaceRobotModel(p.rigid_body, p.orbit), 0.01, 0.05, 1800
    x0 = np.concatenate([[2.0, 0.5, -0.3], quat_from_euler(np.array([0.1, -0.2, 0.3])), [0.01, -0.005, 0.002],
                         [0.01, -0.02, 0.015]])

    def command(t: float) -> np.ndarray:  # the cross-check test's profile (tests/test_sim_basilisk.py)
        f = 0.3 * np.sin(2 * np.pi * t / np.array([30.0, 23.0, 37.0]) + np.array([0.0, 1.0, 2.0]))
        tau_ = 0.004 * np.sin(2 * np.pi * t / np.array([20.0, 17.0, 26.0]) + np.array([0.5, 1.5, 2.5]))
        return np.concatenate([f, tau_])

    def fly(h: float, mean: bool) -> np.ndarray:
        step, x, w, z = compiled_rk4_step(model, h), x0.copy(), np.zeros(6), np.zeros(6)
        e, out = math.exp(-h / tau), [x0.copy()]
        for i in range(n_cmd):
            u = command(i * period)
            for _ in range(round(period / h)):
                w_end = u + (w - u) * e
                x = step(x, u + (w - u) * tau / h * (1 - e) if mean else w_end, z)
                w = w_end
            out.append(x.copy())
        return np.array(out)

    truth = fly(0.001, True)
    rows = []
    for name, h, mean in (("10 ms ticks, end value held (the plant)", 0.01, False),
                          ("10 ms ticks, exact mean held", 0.01, True), ("50 ms steps, exact mean held", 0.05, True)):
        X = fly(h, mean)
        att = max(float(quat_angle_between(a[3:7], b[3:7])) for a, b in zip(X, truth, strict=True))
        rows.append((name, f"position {np.abs(X[:, :3] - truth[:, :3]).max():.1e} m, velocity "
                           f"{np.abs(X[:, 7:10] - truth[:, 7:10]).max():.1e} m/s, attitude {att:.1e} rad"))
    report("integration step: largest errors over 90 s against the continuous thruster lag (1 ms steps); the "
           "cross-check test's bound is 1e-3 m and 1e-5 rad", rows)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per plant measurement")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--no-validate", action="store_true", help="skip the whole 3-D validate")
    ap.add_argument("--no-plants", action="store_true", help="skip the plant comparison")
    ap.add_argument("--no-step", action="store_true", help="skip the integration-step study")
    ap.add_argument("--plan", metavar="DIR", help="reuse the plan of an earlier `spaceval validate -o DIR` of the 3-D "
                                                  "mission (skips the MILP, ≈ 200 s)")
    args = ap.parse_args()
    if not args.no_plants:
        plants(args)
    if not args.no_step:
        integration_step()
    if not args.no_validate:
        validate3d(args.plan)


if __name__ == "__main__":
    main()
