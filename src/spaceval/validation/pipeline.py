"""The validation job end to end (paper §VII): plan → map → underwater run → space run → verdict → report.

Each stage is a function of plain data; :func:`validate` chains them and writes every stage's output into one
run directory:

    plan/plan.csv, plan.npz, summary.json, plan.png               (as `spaceval plan` writes them)
    plan/underwater_plan.csv/.npz, mapping.json                   (as `spaceval map` writes them)
    underwater.mcap/.npz, space.mcap/.npz                         (closed-loop runs)
    underwater.png, space.png, index.html, summary.json           (report; summary.json is the verdict's)

The verdict (§VI–VII): the underwater run is evidence of space operation iff it satisfies φ_uw (robustness at
the plant rate ≥ 0) and the underwater-model EKF's disturbance estimate stays inside α*·D_uw. The space run is
reported separately, with the same two checks against φ_sp and α*·D_sp.
"""

from __future__ import annotations

import dataclasses
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.cli.output import to_json
from spaceval.control.ekf import DisturbanceEKF, DualEKF, EKFSettings
from spaceval.control.nmpc import NMPCSettings, SpaceNMPC, UnderwaterNMPC
from spaceval.control.reference import Reference
from spaceval.errors import SpacevalError
from spaceval.geometry.polytope import box_to_hrep
from spaceval.geometry.tightening import tightening_coefficients
from spaceval.mapping.io import Mapping, map_plan, write_mapping
from spaceval.mission import Mission, load_mission
from spaceval.models.factory import nominal_model
from spaceval.models.quaternion import quat_to_euler, quat_to_rotmat, rotate
from spaceval.planning.certify import certify
from spaceval.planning.plan_io import write_plan
from spaceval.planning.planner import PlanResult, plan
from spaceval.platforms import load_platform
from spaceval.platforms.loader import Platform
from spaceval.report.figures import PanelData, platform_figure
from spaceval.report.html import write_report
from spaceval.report.log_io import write_mcap, write_npz
from spaceval.sim import make_plant
from spaceval.sim.config import PlantConfig, RunRates, disturbance_plant_config, plant_kind
from spaceval.sim.runner import RunLog, run
from spaceval.sim.sensors import twist_noise_std
from spaceval.spec import SATISFIED, VIOLATED, Signal, robustness, satisfaction, scale_intervals
from spaceval.spec.formula import POSE_DIMS, Formula, regions_used
from spaceval.validation.metrics import (
    deviation,
    disturbance_check,
    euler_branch_near,
    interpolate_plan,
    verdict,
)

Progress = Callable[[str, float, float], None]


class EstimatedVelocity:
    """A controller that sees the measured pose with an EKF's velocity estimate instead of the measured twist.

    The runner updates the estimators before the controller at each tick, so the estimate is current.
    """

    def __init__(self, controller: Any, ekf: Any) -> None:
        self.controller = controller
        self.ekf = ekf

    def step(self, t: float, x: np.ndarray, d_hat: np.ndarray) -> Any:
        xs = np.array(x, dtype=float)
        if getattr(self.ekf, "n_updates", 0) > 0:
            xs[7:13] = self.ekf.x[0:6]
        return self.controller.step(t, xs, d_hat)

    def reset(self) -> None:
        self.controller.reset()

    def __getattr__(self, name: str) -> Any:
        return getattr(self.controller, name)


def _with_velocity(ctrl: Any, ekf: Any, opts: ValidateOptions) -> Any:
    if opts.controller_velocity == "estimate":
        return EstimatedVelocity(ctrl, ekf)
    if opts.controller_velocity == "measured":
        return ctrl
    raise SpacevalError(f"controller_velocity must be 'estimate' or 'measured', not {opts.controller_velocity!r}")


@dataclass
class ValidateOptions:
    """Options of :func:`validate`.

    ``disturbance_scale`` S sets the plants' external disturbances to S·α*·D (floor field peak for ATMOS, the
    current's drag for the BlueROV); model mismatch, thruster errors, the tether and sensor noise come on top.
    """

    seed: int = 0
    disturbance_scale: float = 0.5
    # the robot holds its start pose this long before the mission starts (as on hardware), so the EKFs have
    # converged at t = 0; metrics and checks cover the mission [0, t_f] only
    preroll_s: float = 5.0
    # what the controllers take as the robot's velocity: "estimate" (the EKF's filtered twist, as a flight
    # stack's state estimator would give) or "measured" (the sensor's differentiated poses)
    controller_velocity: str = "estimate"
    rates: RunRates = field(default_factory=RunRates)
    nmpc: NMPCSettings = field(default_factory=NMPCSettings)
    compiled: bool = True  # compile the NMPC's generated code (cached); False: CasADi VM
    nonlinear_certificate: bool = True
    figures: bool = True
    logs: bool = True  # MCAP + NPZ per run
    space_run: bool = True
    nominal_plants: bool = False  # plants identical to the models, no disturbance, no noise (tests)
    # NMPC input feed-forward: dynamically consistent references (knot polyline with blended corners) carrying
    # the M_sp wrench that follows them, u_ref = u_ff − K(x) d̂; False: Hermite references, u_ref = −K(x) d̂
    feedforward: bool = True
    feedforward_corner_tol: float = 0.004  # [m, rad] corner rounding of the references (Reference 'blend')


# --- stages -----------------------------------------------------------------------------------------------


def underwater_reference(mapping: Mapping, **kwargs: Any) -> Reference:
    """The underwater plan (knots at Δt*) as an NMPC reference: poses, world velocities, body rates.
    ``kwargs``: the interpolation settings of :class:`Reference`."""
    s = mapping.scaling.states
    v_W = np.asarray(rotate(s[:, 3:7], s[:, 7:10]))
    return Reference(mapping.scaling.t, s[:, 0:3], v_W, s[:, 3:7], s[:, 10:13], **kwargs)


def with_preroll(ref: Reference, preroll: float) -> Reference:
    """``ref`` delayed by ``preroll`` [s], holding its first pose at rest before it starts (inputs dropped)."""
    if preroll <= 0:
        return ref
    return ref.with_knots(np.concatenate([[0.0], ref.t + preroll]), np.vstack([ref.pos[:1], ref.pos]),
                          np.vstack([np.zeros((1, 3)), ref.vel_W]), np.vstack([ref.quat[:1], ref.quat]),
                          np.vstack([np.zeros((1, 3)), ref.omega_B]))


def _interpolation(opts: ValidateOptions) -> dict[str, Any]:
    return {"interpolation": "blend", "corner_tol": opts.feedforward_corner_tol} if opts.feedforward else {}


def nmpc_reference(ref: Reference, ctrl: SpaceNMPC | UnderwaterNMPC, opts: ValidateOptions) -> Reference:
    """``ref`` with the pre-roll and, with ``opts.feedforward``, the wrench of the NMPC's prediction model (M_sp,
    also for the underwater NMPC) that follows it; set as the controller's reference."""
    ref = with_preroll(ref, opts.preroll_s)
    if opts.feedforward:
        ref = ref.with_model_feedforward(ctrl.model)
    ctrl.set_reference(ref)
    return ref


def _log_reference(log: RunLog, ref: Reference) -> None:
    """Add the reference at the controller's times to the log (one vectorised evaluation after the run,
    instead of one per control step)."""
    log.control.data["reference"] = ref.states(log.control.t)


def drop_preroll(log: RunLog, preroll: float) -> RunLog:
    """The log from the mission start on, with times counted from it."""
    if preroll <= 0:
        return log
    streams = {}
    for name, st in log.streams.items():
        keep = st.t >= preroll - 1e-9
        streams[name] = type(st)(st.t[keep] - preroll, {k: v[keep] for k, v in st.data.items()}, st.rate_hz)
    meta = dict(log.meta)
    meta["preroll_s"] = preroll
    return RunLog(meta, streams)


def _duration(reference: Reference, opts: ValidateOptions) -> float:
    """The plan's duration rounded up to whole simulation steps [s]."""
    n = math.ceil(reference.t_end * opts.rates.sim_hz - 1e-9)
    return n / opts.rates.sim_hz


def _x0(reference: Reference) -> np.ndarray:
    x = reference.states(np.array([0.0]))[0].copy()
    x[7:] = 0.0
    return x


def _workspace(mission: Mission) -> tuple[list[float], list[float]]:
    lo = [mission.workspace.get(d, (-math.inf, math.inf))[0] for d in ("x", "y", "z")]
    hi = [mission.workspace.get(d, (-math.inf, math.inf))[1] for d in ("x", "y", "z")]
    return lo, hi


def _plant_config(platform: Platform, alpha: float, opts: ValidateOptions, seed: int):
    if opts.nominal_plants:
        from spaceval.sim.config import MismatchConfig, SensorConfig, TetherConfig, ThrusterConfig

        return disturbance_plant_config(platform, alpha, scale=0.0, seed=seed, mismatch=MismatchConfig(),
                                        thrusters=ThrusterConfig(), sensor=SensorConfig(enabled=False),
                                        tether=TetherConfig(enabled=False), sim_rate_hz=opts.rates.sim_hz)
    return disturbance_plant_config(platform, alpha, scale=opts.disturbance_scale, seed=seed,
                                    sim_rate_hz=opts.rates.sim_hz)


def run_underwater(mission: Mission, mapping: Mapping, alpha: float, opts: ValidateOptions,
                   progress: Progress | None = None) -> tuple[RunLog, Reference]:
    sp = load_platform(mission.space_platform)
    uw = load_platform(mapping.platform)
    settings = _settings(mission, opts)
    ctrl = UnderwaterNMPC(sp, uw, settings)
    ref = nmpc_reference(underwater_reference(mapping, **_interpolation(opts)), ctrl, opts)
    cfg = _plant_config(uw, alpha, opts, opts.seed)
    es = ekf_settings(cfg, opts.compiled)
    dual = DualEKF(nominal_model(sp), nominal_model(uw), es, es)
    plant = make_plant(cfg, uw)
    log = run(plant, _with_velocity(ctrl, dual.underwater, opts), {"space": dual.space, "underwater": dual.underwater},
              duration=_duration(ref, opts),
              rates=opts.rates, x0=_x0(ref), seed=opts.seed, feed="space", verdict_estimator="underwater",
              reference=False,
              progress=None if progress is None else _mission_clock(progress, "underwater", opts.preroll_s))
    _log_reference(log, ref)
    return drop_preroll(log, opts.preroll_s), ref


def run_space(mission: Mission, plan_res: PlanResult, alpha: float, opts: ValidateOptions,
              progress: Progress | None = None) -> tuple[RunLog, Reference]:
    sp = load_platform(mission.space_platform)
    ctrl = SpaceNMPC(sp, _settings(mission, opts))
    ref = nmpc_reference(Reference.from_plan(plan_res, **_interpolation(opts)), ctrl, opts)
    cfg = _plant_config(sp, alpha, opts, opts.seed + 1)
    ekf = DisturbanceEKF(nominal_model(sp), ekf_settings(cfg, opts.compiled))
    plant = make_plant(cfg, sp)
    log = run(plant, _with_velocity(ctrl, ekf, opts), {"space": ekf}, duration=_duration(ref, opts),
              rates=opts.rates, x0=_x0(ref),
              seed=opts.seed + 1, feed="space", verdict_estimator="space", reference=False,
              progress=None if progress is None else _mission_clock(progress, "space", opts.preroll_s))
    _log_reference(log, ref)
    return drop_preroll(log, opts.preroll_s), ref


def ekf_settings(cfg: PlantConfig, compiled: bool = False) -> EKFSettings:
    """EKF settings of parameters.md §5 with the measurement noise matched to the plant's sensor.

    The paper's values (σ_v = 0.01·dt, σ_ω = 0.05·dt) describe mocap-grade velocities; the simulated
    sensor differentiates noisy poses, so the filter is told the derived-velocity noise it really gets
    (:func:`~spaceval.sim.sensors.twist_noise_std`), floored at the paper's values.
    """
    base = EKFSettings()
    sv, sw = twist_noise_std(cfg.sensor)
    return dataclasses.replace(base, meas_v=max(base.meas_v, sv / base.dt), meas_w=max(base.meas_w, sw / base.dt),
                               compiled=compiled)


def _settings(mission: Mission, opts: ValidateOptions) -> NMPCSettings:
    return dataclasses.replace(opts.nmpc, compiled=opts.compiled, workspace=_workspace(mission),
                               control_period=1.0 / opts.rates.control_hz)


# --- metrics ------------------------------------------------------------------------------------------------


def executed_signal(log: RunLog, extra_times: np.ndarray | None = None, plan_t: np.ndarray | None = None,
                    plan_pose: np.ndarray | None = None) -> Signal:
    """The true pose at the log rate as a :class:`Signal` (angles ZYX from the quaternion).

    ``extra_times`` (e.g. the scaled knot times of φ_uw, which need not fall on the log grid) are added
    with linearly interpolated values, so that point intervals such as ``F[t_f,t_f]`` see a sample. With the
    plan (``plan_t``, ``plan_pose``) the Euler angles are expressed in the plan's branch
    (:func:`~spaceval.validation.metrics.euler_branch_near`). The signal is a recording (``interpolate=True``,
    docs/stl.md), so a window that falls between log samples sees the interpolated pose at its ends.
    """
    s = log.plant
    x = s["x_true"]
    rpy = np.asarray(quat_to_euler(x[:, 3:7]))
    if plan_t is not None and plan_pose is not None:
        ref = np.column_stack([interpolate_plan(plan_t, plan_pose[:, 3 + i], s.t, True) for i in range(3)])
        rpy = euler_branch_near(rpy, ref)
    cols = {"x": x[:, 0], "y": x[:, 1], "z": x[:, 2], "roll": rpy[:, 0], "pitch": rpy[:, 1], "yaw": rpy[:, 2]}
    t = s.t
    if extra_times is not None and len(extra_times):
        tol = 1e-9 * max(1.0, float(t[-1]))
        j = np.clip(np.searchsorted(t, extra_times), 1, t.size - 1)
        near = np.minimum(np.abs(t[j] - extra_times), np.abs(t[j - 1] - extra_times)) <= tol
        new_t = np.asarray(extra_times, float)[~near & (extra_times >= t[0]) & (extra_times <= t[-1])]
        if new_t.size:
            tt = np.concatenate([t, new_t])
            order = np.argsort(tt, kind="stable")
            merged = {}
            for d, v in cols.items():
                vv = np.unwrap(v) if d in ("roll", "pitch", "yaw") else v
                merged[d] = np.concatenate([v, np.interp(new_t, t, vv)])[order]
            return Signal(tt[order], merged, interpolate=True)
    return Signal(t, cols, interpolate=True)


def run_metrics(mission: Mission, phi: Formula, log: RunLog, plan_t: np.ndarray, plan_pose: np.ndarray,
                alpha: float, d_bar: np.ndarray, estimator: str, plant: Platform) -> dict[str, Any]:
    sig = executed_signal(log, plan_t, plan_t, plan_pose)
    dims = sorted({d for r in regions_used(phi) for d in mission.regions[r].dims}, key=POSE_DIMS.index)
    plan_cols = {d: plan_pose[:, i] for i, d in enumerate(POSE_DIMS)}
    dev = deviation(sig.t, sig.values, plan_t, plan_cols, dims)
    rho_dense = float(robustness(phi, sig, mission.regions)[0])
    # at the knots: the executed pose at the knot times (nearest log sample; the log is at ≥ 50 Hz)
    idx = np.clip(np.searchsorted(sig.t, plan_t - 1e-9), 0, sig.t.size - 1)
    knots = Signal(plan_t, {d: v[idx] for d, v in sig.values.items()})
    rho_knots = float(robustness(phi, knots, mission.regions)[0])
    est = log.streams[f"estimate/{estimator}"]
    dchk = disturbance_check(est.t, est["d_hat"], d_bar, alpha)
    status = satisfaction(rho_dense)  # three-valued: ρ > 0 satisfied, ρ < 0 violated, ρ = 0 boundary
    sat = status == SATISFIED
    out = {
        "delta": dev.delta, "delta_detail": dev.as_dict(), "robustness": rho_dense, "robustness_knots": rho_knots,
        "satisfied": sat, "satisfaction": status, "disturbance_within_bounds": dchk.within_bounds,
        "first_exceedance_s": dchk.first_exceedance_s, "first_exceedance_axis": dchk.first_exceedance_axis,
        "disturbance": dchk.as_dict(), "verdict": verdict(status, dchk), "plant": plant.name,
        "plant_config": log.meta.get("plant"), "seed": log.meta.get("seed"),
        "realtime_factor": log.meta.get("realtime_factor"), "wall_time_s": log.meta.get("wall_time_s"),
        "solver": _solver_stats(log),
    }
    reasons = []
    if status != SATISFIED:
        reasons.append(f"φ violated (ρ = {rho_dense:.3g})" if status == VIOLATED
                       else "ρ = 0: the run is on the boundary of φ (undecided)")
    if not dchk.within_bounds:
        reasons.append(f"estimated disturbance left α*·D at t = {dchk.first_exceedance_s:.2f} s "
                       f"on {dchk.first_exceedance_axis}")
    out["reason"] = "; ".join(reasons)
    return out, dev


def _solver_stats(log: RunLog) -> dict[str, Any]:
    c = log.control
    st = np.asarray(c["solve_time_s"], float)
    return {"steps": int(st.size), "median_ms": float(np.median(st) * 1e3) if st.size else None,
            "p99_ms": float(np.percentile(st, 99) * 1e3) if st.size else None,
            "fallbacks": int(np.count_nonzero(c["fallback"]))}


def _panel(title: str, log: RunLog, plan_t, plan_pose, plat: Platform, alpha: float, estimator: str,
           dev, rho: float, axes_used) -> PanelData:
    sig = executed_signal(log, plan_t, plan_t, plan_pose)
    c = log.control
    q = c["x_meas"][:, 3:7]
    H, _ = box_to_hrep(*plat.U)
    K = np.zeros((q.shape[0], 6, 6))
    for k, qq in enumerate(q):
        K[k, :3, :3] = np.asarray(quat_to_rotmat(qq)).T
        K[k, 3:, 3:] = np.eye(3)
    s = tightening_coefficients(H, K, plat.D_bar)  # (m, 12): faces +e_j, -e_j alternate per box_to_hrep
    u_bar = plat.U_bar
    tight = np.column_stack([u_bar[j] - alpha * s[:, _face(H, j)] for j in range(6)])
    est = log.streams[f"estimate/{estimator}"]
    return PanelData(
        title=title, t=sig.t, pos=np.column_stack([sig["x"], sig["y"], sig["z"]]),
        rpy=np.column_stack([sig["roll"], sig["pitch"], sig["yaw"]]), plan_t=plan_t, plan_pos=plan_pose[:, :3],
        plan_rpy=plan_pose[:, 3:6], t_cmd=c.t, wrench=c["u"], u_bar=u_bar, u_tight=tight, t_est=est.t,
        d_hat=est["d_hat"], d_bound=alpha * plat.D_bar, delta=dev.series, rho=rho, axes_used=axes_used)


def _face(H: np.ndarray, j: int) -> int:
    """Index of the face ``+e_j`` of a box H-representation."""
    e = np.zeros(H.shape[1])
    e[j] = 1.0
    return int(np.argmax(H @ e))


# --- the job ---------------------------------------------------------------------------------------------------


def _mission_clock(progress: Progress, stage: str, preroll: float) -> Callable[[float, float], None]:
    """The runner's progress callback in mission time (the pre-roll shown as negative time)."""
    return lambda t, total: progress(stage, t - preroll, total - preroll)


_last_progress: dict[str, float] = {}


def stderr_progress(stage: str, t: float, total: float) -> None:
    """A progress bar on stderr (a line every 25 % when stderr is not a terminal)."""
    frac = 0.0 if total <= 0 else min(1.0, max(0.0, t) / total)
    if not sys.stderr.isatty():
        last = _last_progress.get(stage, -1.0)
        if t >= 0 and (frac >= 1.0 or frac - last >= 0.25):
            _last_progress[stage] = frac if frac < 1.0 else -1.0
            print(f"[{stage:>10}] {t:6.1f}/{total:.1f} s simulated", file=sys.stderr, flush=True)
        return
    width = 30
    bar = "#" * int(width * frac) + "." * (width - int(width * frac))
    end = "\n" if frac >= 1.0 else ""
    print(f"\r[{stage:>10}] [{bar}] {t:6.1f}/{total:.1f} s", end=end, file=sys.stderr, flush=True)


@dataclass
class Prepared:
    """The offline stages of a validation: the certified space plan and its underwater mapping."""

    mission: Mission
    plan: PlanResult
    certification: Any
    mapping: Mapping


def prepare(mission: Mission, opts: ValidateOptions, say: Callable[[str], None] | None = None) -> Prepared:
    """Plan (eq. 14), certify, and map (eq. 15); raises if the mission has no satisfying plan."""
    say = say or (lambda s: None)
    say(f"plan      {mission.name}: robust MILP (eq. 14)")
    res = plan(mission)
    cert = certify(res, mission, nonlinear=opts.nonlinear_certificate)
    if res.rho < 0:
        raise SpacevalError(f"mission '{mission.name}' has no satisfying plan: {res.diagnosis}")
    say(f"          α* = {res.alpha:.4g}, ρ = {res.rho:.4g}, certified: {'yes' if cert.certified else 'NO'}")
    say("map       time scaling for the underwater robot (eq. 15)")
    mp = map_plan(mission, res.pose(), res.velocity(), res.dt, res.alpha, res.rho)
    ms = mp.summary()
    say(f"          Δt {res.dt:g} → {ms['dt_underwater']:.4g} s, t_f {ms['t_f_space']:g} → "
        f"{ms['t_f_underwater']:.4g} s (speed-up {ms['speedup']:.3f}×)")
    return Prepared(mission, res, cert, mp)


def validate(mission_path: str | Path, out_dir: str | Path, opts: ValidateOptions | None = None,
             progress: Progress | None = None, say: Callable[[str], None] | None = None,
             prepared: Prepared | None = None) -> dict[str, Any]:
    """Run the whole validation job; returns the summary written to ``out_dir/summary.json``.

    ``prepared`` reuses the offline stages of an earlier call (same mission) — campaigns of many runs
    plan and map once.
    """
    opts = opts or ValidateOptions()
    if opts.disturbance_scale < 0:
        raise SpacevalError(f"the disturbance scale must be ≥ 0, got {opts.disturbance_scale:g}")
    if opts.preroll_s < 0:
        raise SpacevalError(f"the pre-roll must be ≥ 0 s, got {opts.preroll_s:g}")
    say = say or (lambda s: None)
    t0 = time.perf_counter()
    mission = prepared.mission if prepared is not None else load_mission(mission_path)
    # fail before any work if a platform has no truth plant
    plant_kind(load_platform(mission.underwater_platform))
    if opts.space_run:
        plant_kind(load_platform(mission.space_platform))
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SpacevalError(f"cannot create the output directory ({exc})", where=str(out)) from None
    prepared = prepared or prepare(mission, opts, say)
    res, cert, mp = prepared.plan, prepared.certification, prepared.mapping
    plan_dir = out / "plan"
    write_plan(res, plan_dir, mission, cert.as_dict(), figure=opts.figures)
    write_mapping(mp, plan_dir)
    alpha = res.alpha
    ms = mp.summary()

    sp = load_platform(mission.space_platform)
    uw = load_platform(mp.platform)
    phi_uw = scale_intervals(mission.spec, mp.scaling.scale)
    plan_pose = res.pose()

    say(f"run       underwater: {uw.name} plant, feedback-equivalent NMPC, dual EKF")
    log_uw, _ = run_underwater(mission, mp, alpha, opts, progress)
    uw_metrics, uw_dev = run_metrics(mission, phi_uw, log_uw, mp.scaling.t, plan_pose, alpha, uw.D_bar,
                                     "underwater", uw)
    # the space-equivalent estimate (what the NMPC fed forward), checked against α*·D_sp for information
    est_sp = log_uw.streams["estimate/space"]
    uw_metrics["space_equivalent_disturbance"] = disturbance_check(est_sp.t, est_sp["d_hat"], sp.D_bar,
                                                                   alpha).as_dict()
    runs = {"underwater": (log_uw, uw_metrics, uw_dev, mp.scaling.t, uw, "underwater")}

    if opts.space_run:
        say(f"run       space: {sp.name} plant, space NMPC, EKF")
        log_sp, _ = run_space(mission, res, alpha, opts, progress)
        sp_metrics, sp_dev = run_metrics(mission, mission.spec, log_sp, res.t, plan_pose, alpha, sp.D_bar,
                                         "space", sp)
        runs["space"] = (log_sp, sp_metrics, sp_dev, res.t, sp, "space")

    files = [f"plan/{f}" for f in ("plan.csv", "plan.npz", "summary.json", "underwater_plan.csv",
                                   "underwater_plan.npz", "mapping.json")]
    figures: dict[str, str] = {}
    if opts.figures:
        files.append("plan/plan.png")
        figures["Space plan (eq. 14) with its regions"] = "plan/plan.png"
    for name, (log, met, dev, t_plan, plat, est) in runs.items():
        if opts.logs:
            write_npz(log, out / f"{name}.npz")
            write_mcap(log, out / f"{name}.mcap")
            files += [f"{name}.npz", f"{name}.mcap"]
        if opts.figures:
            axes = plat.wrench_axes if name == "space" else (0, 1, 2, 3, 4, 5)
            title = (f"{name}: {plat.name} — verdict {met['verdict']}, δ = {met['delta']:.3f}, ρ(plan) = "
                     f"{res.rho:.3f}, α* = {alpha:.3f}")
            p = platform_figure(_panel(title, log, t_plan, plan_pose, plat, alpha, est, dev, res.rho, axes),
                                mission, out / f"{name}.png")
            figures[f"{name.capitalize()} run ({plat.name})"] = p.name
            files.append(p.name)

    summary: dict[str, Any] = {
        "mission": mission.name, "mission_file": str(Path(mission.file).resolve()), "alpha": alpha,
        "rho": res.rho, "t_f_space": ms["t_f_space"], "t_f_underwater": ms["t_f_underwater"],
        "speedup": ms["speedup"], "disturbance_scale": opts.disturbance_scale, "seed": opts.seed,
        "preroll_s": opts.preroll_s,
        "plan_certified": cert.certified, "mapping_certified": ms["certified"],
        "underwater": uw_metrics, "space": runs["space"][1] if "space" in runs else None,
        "wall_time_s": None, "files": [*files, "summary.json"] + (["index.html"] if opts.figures else []),
    }
    summary["wall_time_s"] = time.perf_counter() - t0
    if opts.figures:
        write_report(summary, figures, out)
    (out / "summary.json").write_text(to_json(summary) + "\n", encoding="utf-8")
    return summary
