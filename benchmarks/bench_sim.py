"""Truth-plant and closed-loop speed as multiples of real time; run-log writing time.

* plant alone: ``Plant.step`` at the simulation rate (100 Hz) with the default disturbance
  configuration (``disturbance_plant_config``, S = 1, α = 1.31: field / current + tether, mismatch,
  thruster lag and gains, mocap noise), one call per simulation step (what the runner does when it logs
  at the simulation rate) and one call per controller period;
* closed loop: :func:`spaceval.sim.run` for 75 s with the PD test double (tests/sim_doubles.py) and two
  EKF-shaped doubles — the runner + plant overhead that the real NMPC/EKF add to — and again with the real
  (compiled) EKFs of the validation job's loop: everything of that loop but the NMPC;
* logs: NPZ and MCAP writing of that 75 s run;
* the real closed loops of the validation job on the planar mission (``missions/planar.yaml``: ``prepare``
  (plan, certify, map), then ``space_scenario`` / ``underwater_scenario`` and ``fly``: 100 Hz plant with
  disturbances, 20 Hz NMPC, 50 Hz EKF / dual EKF, full logging at 100 Hz, 5 s pre-roll), second run of each (the
  first compiles / loads code), with
  the runner's time split, the NMPC's interior-point iterations per QP (median, p99) and, with ``--profile``, the
  functions that take the time (cProfile on CPU time);
* where the time of those loops goes besides the NMPC, on the process's CPU time with the run's own commands
  (the controller's logged ``u`` / ``u_space``): the thruster allocation per call, ``plant.advance`` per 50 ms,
  ``DisturbanceEKF.update_many`` per controller period, and the whole loop with the NMPC replaced by a replay
  of its commands (plant, estimators, runner and logging: everything but the NMPC).
Goals: plant alone ≥ 200× real time; the closed loops ≥ 50× (issue #14). Besides the wall-clock real-time factor
(what the runner records), each closed loop prints it on the process's CPU time: on a machine shared with other
jobs the wall clock also counts the time the process waited for a core.

    python benchmarks/bench_sim.py [--profile] [--no-mission]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(ROOT))
from tests.sim_doubles import LowPassEstimator, PDController  # noqa: E402

from common import report  # noqa: E402
from spaceval.control.ekf import DisturbanceEKF, EKFSettings  # noqa: E402
from spaceval.models.factory import nominal_model  # noqa: E402
from spaceval.models.quaternion import quat_from_euler  # noqa: E402
from spaceval.platforms.loader import load_platform  # noqa: E402
from spaceval.report.log_io import write_mcap, write_npz  # noqa: E402
from spaceval.sim import disturbance_plant_config, make_plant, run  # noqa: E402


def pose(x, y, z, yaw):
    return np.concatenate([[x, y, z], quat_from_euler(np.array([0.0, 0.0, yaw])), np.zeros(6)])


def plant_rtf(plant, x0, u, sim_seconds: float, chunk: float) -> float:
    plant.reset(x0, 0)
    n = int(round(sim_seconds / chunk))
    t0 = time.perf_counter()
    for _ in range(n):
        plant.step(u, chunk)
    return sim_seconds / (time.perf_counter() - t0)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--profile", action="store_true", help="profile the mission loops (cProfile on CPU time)")
    ap.add_argument("--no-mission", action="store_true", help="skip the validation job's closed loops")
    args = ap.parse_args()
    rows = []
    cases = {
        "atmos_floor": ("atmos", pose(1.5, 0.0, 0.0, 0.0), np.array([0.3, -0.2, 0, 0, 0, 0.02])),
        "bluerov_water": ("bluerov2_heavy", pose(1.0, 0.0, -0.5, 0.0), np.array([5.0, 2.0, -3.0, 0.2, 0.1, 0.5])),
    }
    logs = {}
    for name, (platform, x0, u) in cases.items():
        plant = make_plant(disturbance_plant_config(platform, alpha=1.31, scale=1.0, seed=0))
        plant_rtf(plant, x0, u, 1.0, 0.01)  # warm-up
        rows.append((f"{name}: plant alone, step per sim tick", f"{plant_rtf(plant, x0, u, 30.0, 0.01):8.0f}× real time"))
        rows.append((f"{name}: plant alone, step per 50 ms", f"{plant_rtf(plant, x0, u, 30.0, 0.05):8.0f}× real time"))
        planar = name == "atmos_floor"
        target = pose(2.0, 0.2, 0.0, 0.3) if planar else pose(1.3, 0.2, -0.5, 0.3)
        gains = {} if planar else {"kp": 20.0, "kd": 30.0, "kp_att": 5.0, "kd_att": 5.0}
        ctrl = PDController(target, planar=planar, **gains)
        ests = {"space": LowPassEstimator(), "underwater": LowPassEstimator(0.2)}
        c0 = time.process_time()
        log = run(plant, ctrl, ests, duration=75.0, x0=x0, seed=1)
        cpu = time.process_time() - c0
        logs[name] = log
        sp = log.meta["time_split_s"]
        rows.append((f"{name}: closed loop 75 s (PD + 2 EKF doubles)",
                     f"{log.meta['realtime_factor']:8.0f}× real time ({75.0 / cpu:.0f}× on CPU time) "
                     f"(plant {sp['plant']:.2f} s, ctrl {sp['controller']:.2f} s, est {sp['estimators']:.2f} s, "
                     f"runner {sp['runner']:.2f} s)"))
        # the same loop with the real filters of the validation job's loop (compiled EKFs: the space-model one on
        # ATMOS, the dual EKF underwater): all of it but the NMPC
        space_ekf = DisturbanceEKF(nominal_model(load_platform("atmos"), orbital=True), EKFSettings(compiled=True))
        ests = {"space": space_ekf}
        if not planar:
            ests["underwater"] = DisturbanceEKF(nominal_model(load_platform(platform)), EKFSettings(compiled=True))
        ctrl = PDController(target, planar=planar, **gains)
        run(plant, ctrl, ests, duration=1.0, x0=x0, seed=1)
        c0 = time.process_time()
        log = run(plant, ctrl, ests, duration=75.0, x0=x0, seed=1)
        cpu = time.process_time() - c0
        sp = log.meta["time_split_s"]
        rows.append((f"{name}: closed loop 75 s (PD double + the real EKF{'' if planar else 's'})",
                     f"{log.meta['realtime_factor']:8.0f}× real time ({75.0 / cpu:.0f}× on CPU time) "
                     f"(plant {sp['plant']:.2f} s, ctrl {sp['controller']:.2f} s, est {sp['estimators']:.2f} s, "
                     f"runner {sp['runner']:.2f} s)"))
    with tempfile.TemporaryDirectory() as tmp:
        log = logs["bluerov_water"]
        t0 = time.perf_counter()
        write_npz(log, Path(tmp) / "run.npz")
        rows.append(("NPZ write, 75 s run", f"{time.perf_counter() - t0:8.3f} s"))
        t0 = time.perf_counter()
        p = write_mcap(log, Path(tmp) / "run.mcap")
        rows.append(("MCAP write, 75 s run (zstd)",
                     f"{time.perf_counter() - t0:8.3f} s, {p.stat().st_size / 1e6:.1f} MB"))
    report("sim: truth plants and closed loop (100 Hz sim, 20 Hz control, 50 Hz estimators)", rows)
    if not args.no_mission:
        mission_loops(args.profile)


def mission_loops(profile: bool) -> None:
    """The validation job's two closed loops on the planar mission (see the module docstring)."""
    import cProfile
    import io
    import pstats

    import spaceval.validation.scenario as scenario_module
    from spaceval.mission.loader import load_mission
    from spaceval.validation.pipeline import ValidateOptions, prepare
    from spaceval.validation.scenario import fly, space_scenario, underwater_scenario

    controllers: list = []  # the NMPC that fly() builds, kept to read its QP iteration counts

    def keep(cls):
        class Kept(cls):
            def __init__(self, *args, **kwargs):
                super().__init__(*args, **kwargs)
                controllers.append(self)
        Kept.__name__ = cls.__name__
        return Kept

    scenario_module.SpaceNMPC = keep(scenario_module.SpaceNMPC)
    scenario_module.UnderwaterNMPC = keep(scenario_module.UnderwaterNMPC)

    opts = ValidateOptions(seed=0)
    m = load_mission(ROOT / "missions" / "planar.yaml")
    p = prepare(m, opts)
    kw = opts.scenario_settings()
    a = p.plan.alpha
    scenarios = {
        "space (ATMOS floor, NMPC + EKF)":
            space_scenario(m, p.plan, a, opts.disturbance_scale, seed=opts.seed + 1, **kw),
        "underwater (BlueROV2, FE-NMPC + dual EKF)":
            underwater_scenario(m, p.mapping, a, opts.disturbance_scale, seed=opts.seed,
                                plan_pose=p.plan.pose(), **kw),
    }
    rows, comp = [], []
    profiles = {}
    for name, sc in scenarios.items():
        fly(sc)  # compiles or loads the generated code
        c0 = time.process_time()
        log = fly(sc)
        cpu = time.process_time() - c0
        sp = log.meta["time_split_s"]
        sim = log.meta["duration_s"]  # the whole run, pre-roll included
        ctrl = log.control["solve_time_s"]
        nmpc = controllers[-1]
        qp_its = (f"QP iterations median {nmpc.qp_iteration_quantile(0.5):.0f}, p99 "
                  f"{nmpc.qp_iteration_quantile(0.99):.0f} ({nmpc.qp_interface})")
        if profile:  # a third run under the profiler (it slows Python-heavy code down)
            prof = cProfile.Profile(time.thread_time)
            prof.enable()
            fly(sc)
            prof.disable()
            profiles[name] = prof
        rows.append((name, f"{log.meta['realtime_factor']:6.1f}× real time (goal ≥ 50×; {sim / cpu:.1f}× on CPU "
                           f"time), {sim:.0f} s in "
                           f"{log.meta['wall_time_s']:.2f} s: plant {sp['plant']:.2f}, controller {sp['controller']:.2f} "
                           f"(NMPC step median {1e3 * float(np.median(ctrl)):.3f} ms, {qp_its}), estimators "
                           f"{sp['estimators']:.2f}, runner + logging {sp['runner']:.2f} s"))
        comp.extend(components(name.split(" ")[0], sc, log))
    report("closed loops of the validation job, planar mission (seed 0, S = 0.5)", rows)
    report("the same loops without the NMPC (its logged commands replayed; process CPU time, best of 3)", comp)
    for name, prof in profiles.items():
        buf = io.StringIO()
        pstats.Stats(prof, stream=buf).sort_stats("tottime").print_stats(20)
        print(f"\n-- profile (CPU time, own time per function), {name}")
        print("\n".join(line for line in buf.getvalue().splitlines()[4:] if line.strip()))


class _Replay:
    """A controller that returns the logged commands of a run in order (the NMPC's outputs, replayed)."""

    def __init__(self, u: np.ndarray, u_space: np.ndarray) -> None:
        self.u, self.u_space, self.i = u, u_space, 0

    def reset(self) -> None:
        self.i = 0

    def step(self, t: float, x: np.ndarray, d_hat: np.ndarray) -> SimpleNamespace:
        i, self.i = self.i, self.i + 1
        return SimpleNamespace(u=self.u[i], u_space=self.u_space[i])


def _cpu_best(fn, repeat: int = 3) -> float:
    best = float("inf")
    for _ in range(repeat):
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return best


def components(role: str, sc, log) -> list[tuple[str, str]]:
    """Allocator, plant, EKF and the loop without the NMPC on the commands of ``log`` (a run of scenario ``sc``)."""
    from spaceval.control.allocation import ThrusterAllocator
    from spaceval.control.ekf import DualEKF

    U, Us = log.control["u"], log.control["u_space"]
    n = len(U)
    x0 = log.plant["x_true"][0]
    rows = []
    al = ThrusterAllocator.from_platform(sc.platform)
    cpu = _cpu_best(lambda: [al.allocate(u) for u in U])
    rows.append((f"{role}: thruster allocation", f"{1e6 * cpu / n:8.1f} µs per call ({n} commands)"))
    plant = make_plant(sc.plant, sc.platform)

    def advance():
        plant.reset(x0, sc.seed)
        for u in U:
            plant.advance(u, 5)

    cpu = _cpu_best(advance)
    rows.append((f"{role}: plant.advance(u, 5), 50 ms", f"{1e6 * cpu / n:8.1f} µs per call"))
    if sc.role == "underwater":
        dual = DualEKF(nominal_model(sc.space_platform, orbital=True), nominal_model(sc.platform), sc.ekf, sc.ekf)
        ests = {"space": dual.space, "underwater": dual.underwater}
    else:
        ests = {"space": DisturbanceEKF(nominal_model(sc.platform, orbital=True), sc.ekf)}
    ekf = ests["space"]
    t, X = log.plant.t, log.plant["x_meas"]
    blocks = [np.arange(5 * j + 2 - (j % 2), 5 * j + 6, 2) for j in range(len(t) // 5 - 1)]  # 50 Hz in 20 Hz periods

    def updates():
        ekf.reset()
        for ks in blocks:
            xm = X[ks]
            ekf.update_many(t[ks], xm[:, 7:13], U[0], xm[:, 3:7], p=xm[:, 0:3])

    cpu = _cpu_best(updates)
    rows.append((f"{role}: EKF update_many (2–3 updates)", f"{1e6 * cpu / len(blocks):8.1f} µs per call"))
    rates = sc.rates
    duration = n * 0.05
    run(plant, _Replay(U, Us), ests, duration=duration, rates=rates, x0=x0, seed=sc.seed, feed="space")
    out = {}

    def loop():
        out["log"] = run(plant, _Replay(U, Us), ests, duration=duration, rates=rates, x0=x0, seed=sc.seed,
                         feed="space")

    cpu = _cpu_best(loop)
    sp = out["log"].meta["time_split_s"]
    rows.append((f"{role}: loop without the NMPC, {duration:.0f} s",
                 f"{duration / cpu:8.0f}× real time on CPU time ({cpu:.2f} s; wall split: plant {sp['plant']:.2f}, "
                 f"estimators {sp['estimators']:.2f}, runner + logging {sp['runner']:.2f} s)"))
    return rows


if __name__ == "__main__":
    main()
