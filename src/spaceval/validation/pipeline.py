"""The validation job end to end (paper §VII): plan → certify → map → underwater run → space run → verdicts.

:func:`run_validation` chains the stages on values and returns a :class:`ValidationResult` (plan,
certification, mapping, and per platform the scenario, log, verdict and reference); it reads nothing but the
platform files and writes nothing. :func:`spaceval.report.writer.write_outputs` writes a result into a run
directory (the only writer); ``spaceval validate`` calls the two in turn. Each stage is callable alone:

    mission = load_mission("missions/planar.yaml")
    prep = prepare(mission)                                    # plan (eq. 14), certify, map (eq. 15)
    sc = underwater_scenario(mission, prep.mapping, prep.plan.alpha, 0.5, plan_pose=prep.plan.pose())
    log = fly(sc)
    verdict = judge(sc, log)

The verdict (§VI–VII): the underwater run is evidence of space operation iff it satisfies φ_uw (robustness at
the plant rate ≥ 0) and the underwater-model EKF's disturbance estimate stays inside α*·D_uw. The space run is
reported separately, with the same two checks against φ_sp and α*·D_sp.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spaceval.atomic import file_sha256
from spaceval.control.nmpc import NMPCSettings
from spaceval.control.reference import Reference
from spaceval.conventions import WRENCH_AXES
from spaceval.errors import SpacevalError
from spaceval.jsonio import number, to_json
from spaceval.mapping.io import Mapping, map_plan, read_mapping, write_mapping
from spaceval.mission import Mission
from spaceval.mission.environment import CurrentSpec
from spaceval.planning.attitude import plan_rotation
from spaceval.planning.certify import CertificationReport, CheckResult, certify
from spaceval.planning.plan_io import read_plan, write_plan
from spaceval.planning.planner import RHO_TOL, PlanResult, attitude_predicates, plan, resolve_options
from spaceval.platforms.loader import check_platform_unchanged
from spaceval.sim.config import RunRates
from spaceval.sim.registry import plant_entry
from spaceval.sim.runner import RunLog
from spaceval.spec import scale_intervals
from spaceval.spec.printer import short_numbers, to_text
from spaceval.validation.controllers import ControllerSpec
from spaceval.validation.delivery import (
    DEFAULT_TOL,
    Calibration,
    HeadingTrial,
    calibrate,
    current_options,
    fixed_heading,
    search_heading,
)
from spaceval.validation.judge import Verdict, judge
from spaceval.validation.scenario import (
    CONTROLLER_VELOCITIES,
    ControllerPool,
    Knots,
    Progress,
    Scenario,
    fly,
    space_scenario,
    underwater_scenario,
)

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class ValidateOptions:
    """Options of :func:`run_validation` (checked when built: a bad value is a :class:`SpacevalError`).

    ``disturbance_scale`` S sets the plants' external disturbances to peak at S·α*·D̄ (box norm) on the executed
    run: each run is calibrated in closed loop until its delivered scale is within ``calibration_tol`` of S
    (:mod:`spaceval.validation.delivery`; ``calibrate=False``: sized once before the run and only measured).
    The floor field for ATMOS, the current and tether for the BlueROV (``current``: its heading and profile,
    default the mission's ``environment: current:``), the CubeSat's force and torque; model mismatch, thruster
    errors and sensor noise come on top.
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
    # NMPC settings of both runs; None: the defaults with the weights of the mission's ``controllers`` block
    nmpc: NMPCSettings | None = None
    compiled: bool = True  # compile the NMPC's generated code (cached); False: CasADi VM
    nonlinear_certificate: bool = True
    figures: bool = True  # for the writer: figures and index.html
    logs: bool = True  # for the writer: MCAP + NPZ per run
    space_run: bool = True
    nominal_plants: bool = False  # plants identical to the models, no disturbance, no noise (tests)
    # NMPC input feed-forward: dynamically consistent references (knot polyline with blended corners) carrying
    # the M_sp wrench that follows them, u_ref = u_ff − K(x) d̂; False: Hermite references, u_ref = −K(x) d̂
    feedforward: bool = True
    feedforward_corner_tol: float = 0.004  # [m, rad] corner rounding of the references (Reference 'blend')
    # planner objective (None: the mission's, whose default is lexicographic; docs/planner.md)
    planner_mode: str | None = None
    solver_log: str | None = None  # the MILP solver's log is appended to this file (None: not logged)
    # the controller per run role ("underwater", "space") overriding the mission's controllers block (None or a
    # missing role: the mission's, else the built-in NMPC); see spaceval.validation.controllers
    controllers: dict[str, ControllerSpec] | None = None
    #: the underwater current's heading and profile (None: the mission's ``environment: current:``)
    current: CurrentSpec | None = None
    #: fly, measure and rescale until the delivered scale is within ``calibration_tol`` of S
    calibrate: bool = True
    calibration_tol: float = DEFAULT_TOL

    def __post_init__(self) -> None:
        if not (math.isfinite(self.disturbance_scale) and self.disturbance_scale >= 0):
            raise SpacevalError(f"the disturbance scale must be a finite number ≥ 0, got {self.disturbance_scale:g}",
                                where="disturbance_scale")
        if not (isinstance(self.seed, int) and self.seed >= 0):
            raise SpacevalError(f"the seed must be a whole number ≥ 0, got {self.seed!r}", where="seed")
        if not self.preroll_s >= 0:
            raise SpacevalError(f"the pre-roll must be ≥ 0 s, got {self.preroll_s:g}", where="preroll_s")
        if self.controller_velocity not in CONTROLLER_VELOCITIES:
            raise SpacevalError(f"controller_velocity must be 'estimate' or 'measured', not "
                                f"{self.controller_velocity!r}", where="controller_velocity")
        if self.planner_mode not in (None, "weighted", "lexicographic"):
            raise SpacevalError(f"planner_mode must be 'weighted' or 'lexicographic', not {self.planner_mode!r}",
                                where="planner_mode")
        bad = sorted(set(self.controllers or {}) - {"underwater", "space"})
        if bad:
            raise SpacevalError(f"controllers are given per run role (underwater, space), not {', '.join(bad)}",
                                where="controllers")
        if not (math.isfinite(self.calibration_tol) and 0 < self.calibration_tol <= 0.5):
            raise SpacevalError(f"calibration_tol must be in (0, 0.5], got {self.calibration_tol:g}",
                                where="calibration_tol")
        if not self.feedforward_corner_tol > 0:
            raise SpacevalError(f"feedforward_corner_tol must be positive, got {self.feedforward_corner_tol:g}",
                                where="feedforward_corner_tol")

    def scenario_settings(self) -> dict[str, Any]:
        """The keyword arguments of the scenario factories these options imply."""
        return {"rates": self.rates, "nmpc": self.nmpc, "compiled": self.compiled, "preroll_s": self.preroll_s,
                "controller_velocity": self.controller_velocity, "feedforward": self.feedforward,
                "corner_tol": self.feedforward_corner_tol, "nominal_plant": self.nominal_plants}


@dataclass
class Prepared:
    """The offline stages of a validation: the certified space plan and its underwater mapping.
    ``plan_source``: the plan file it was read from (None: planned here)."""

    mission: Mission
    plan: PlanResult
    certification: Any
    mapping: Mapping
    plan_source: str | None = None


def load_saved_plan(path: str | Path) -> tuple[PlanResult, Path]:
    """The plan of a directory written by ``spaceval plan`` (``plan.npz``) or ``spaceval validate`` (its
    ``plan/plan.npz``), or of a ``plan.npz`` file; returns it with the file it came from."""
    d = Path(path)
    f = d / "plan.npz" if d.is_dir() else d
    if d.is_dir() and not f.exists() and (d / "plan" / "plan.npz").exists():
        f = d / "plan" / "plan.npz"
    if not f.exists():
        raise SpacevalError("no plan.npz here: pass a directory written by `spaceval plan` or `spaceval validate`",
                            where=str(d))
    return read_plan(f), f


def check_plan_matches(res: PlanResult, mission: Mission, planner_mode: str | None = None,
                       where: str | None = None) -> None:
    """Raise :class:`SpacevalError` (one line) unless the saved plan ``res`` was made for ``mission`` as it is
    now: the same mission name, space platform, Δt and t_f, and the same planner options (with the
    ``planner_mode`` override). The specification and regions are not stored with a plan; :func:`prepare` checks
    them by recomputing the plan's ρ on the mission's specification."""
    where = where or "plan"
    sp = mission.space.name
    if res.mission != mission.name:
        raise SpacevalError(f"the plan is for mission '{res.mission}', not '{mission.name}'", where=where)
    for role, rec in res.platforms.items():
        check_platform_unchanged(rec, mission.platform(role), "plan", where)
    for what, theirs, ours in (("space platform", res.platform, sp), ("Δt", res.dt, mission.dt),
                               ("t_f", res.t_f, mission.horizon)):
        if theirs != ours:
            raise SpacevalError(f"the plan's {what} is {theirs}, the mission's {ours}: plan it again", where=where)
    ours = json.loads(to_json(dataclasses.asdict(resolve_options(mission, mode=planner_mode))))
    diff = sorted(k for k in set(ours) | set(res.options) if ours.get(k) != res.options.get(k))
    if diff:
        k = diff[0]
        raise SpacevalError(f"the plan was made with other planner options ({', '.join(diff)}; e.g. {k}: plan "
                            f"{res.options.get(k)!r}, mission {ours.get(k)!r}): plan it again", where=where)


def _saved_plan(path: str | Path, mission: Mission, opts: ValidateOptions) -> tuple[PlanResult, str]:
    """A saved plan (:func:`load_saved_plan`) checked against ``mission`` (:func:`check_plan_matches`), with the
    rotation summary that :func:`plan` reports (not saved) restored; and the file it came from."""
    res, f = load_saved_plan(path)
    source = str(f)
    check_plan_matches(res, mission, opts.planner_mode, where=source)
    options = resolve_options(mission, mode=opts.planner_mode)
    if not mission.planar or attitude_predicates(mission, mission.planning_spec(options)):
        res.extra["rotation"] = plan_rotation(res, mission).as_dict()
    return res, source


def _check_saved_rho(cert: CertificationReport, res: PlanResult, source: str) -> None:
    """A saved plan's ρ recomputed on this mission's specification (``cert``'s robustness check) must be the one
    it records."""
    rob = next(c for c in cert.checks if c.name == "robustness")
    if abs(rob.data["rho_recomputed"] - res.rho) > RHO_TOL:
        raise SpacevalError(f"the plan's ρ on this mission's specification is {rob.data['rho_recomputed']:.6g}, "
                            f"it records {res.rho:.6g}: it was made for another version of the mission "
                            "(formula or regions changed); plan it again", where=source)


def prepare(mission: Mission, opts: ValidateOptions | None = None, saved_plan: str | Path | None = None) -> Prepared:
    """Plan (eq. 14), certify, and map (eq. 15); raises if the mission has no satisfying plan.

    ``saved_plan``: reuse the plan written by an earlier ``spaceval plan``/``validate`` of this mission (a
    directory or ``plan.npz``; :func:`load_saved_plan`) instead of solving the MILP again: it is checked against
    the mission (:func:`check_plan_matches`, and its ρ recomputed on the mission's specification must be the
    one it records), then certified and mapped as a fresh plan would be."""
    opts = opts or ValidateOptions()
    source = None
    if saved_plan is not None:
        res, source = _saved_plan(saved_plan, mission, opts)
        logger.info("plan      %s: reused from %s", mission.name, source)
    else:
        logger.info("plan      %s: robust MILP (eq. 14)", mission.name)
        res = plan(mission, mode=opts.planner_mode, log_file=opts.solver_log)
    cert = certify(res, mission, nonlinear=opts.nonlinear_certificate)
    if source is not None:
        _check_saved_rho(cert, res, source)
    if res.rho < 0:
        raise SpacevalError(f"mission '{mission.name}' has no satisfying plan: {res.diagnosis}")
    if res.status != "optimal":
        warnings.warn(f"mission '{mission.name}': the plan is not proven optimal (MILP status {res.status}, gap "
                      f"{res.mip_gap:.3g}): α* and ρ are those of the best plan found", stacklevel=2)
    logger.info("          α* = %.4g, ρ = %.4g, certified: %s", res.alpha, res.rho,
                "yes" if cert.certified else "NO")
    logger.info("map       time scaling for the underwater robot (eq. 15)")
    mp = map_plan(mission, res)
    ms = mp.summary()
    logger.info("          Δt %g → %.4g s, t_f %g → %.4g s (speed-up %.3f×)", res.dt, ms["dt_underwater"],
                ms["t_f_space"], ms["t_f_underwater"], ms["speedup"])
    return Prepared(mission, res, cert, mp, source)


def save_prepared(prepared: Prepared, out_dir: str | Path) -> Path:
    """Write the offline stages into ``out_dir`` atomically (a staging directory put in place when complete;
    :func:`spaceval.atomic.output_dir`): the plan files with the certification (:func:`write_plan`) and the
    mapping (:func:`write_mapping`) — the layout of ``spaceval validate``'s ``plan/`` directory, which
    :func:`load_prepared` and ``spaceval validate --plan`` read."""
    from spaceval.atomic import output_dir

    with output_dir(out_dir, command="save plan") as stage:
        write_plan(prepared.plan, stage, prepared.mission, prepared.certification.as_dict())
        write_mapping(prepared.mapping, stage)
    return Path(out_dir)


def _certification(summary_file: Path) -> CertificationReport:
    """The certification :func:`write_plan` recorded in ``summary.json`` (``CertificationReport.as_dict``)."""
    try:
        checks = json.loads(summary_file.read_text(encoding="utf-8"))["certification"]["checks"]
        fields = ("name", "passed", "value", "tolerance", "detail")
        return CertificationReport([CheckResult(c["name"], bool(c["passed"]), number(c["value"]),
                                                number(c["tolerance"]), str(c["detail"]),
                                                {k: v for k, v in c.items() if k not in fields})
                                    for c in checks.values()])
    except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
        raise SpacevalError(f"no readable certification ({type(exc).__name__}: {exc}): plan it again",
                            where=str(summary_file)) from None


def _recorded_checks(summary_file: Path) -> list[CheckResult]:
    """The checks a saved plan's certification recorded; none for a plan written without one (``certification:
    null``, e.g. ``write_plan`` from Python): then nothing passed at planning that must pass again."""
    try:
        if json.loads(summary_file.read_text(encoding="utf-8")).get("certification") is None:
            return []
    except (OSError, ValueError, AttributeError):
        pass  # _certification says what is wrong with the file
    return _certification(summary_file).checks


def check_saved_plan(path: str | Path, mission: Mission, opts: ValidateOptions | None = None
                     ) -> tuple[PlanResult, str, CertificationReport]:
    """A saved plan (:func:`load_saved_plan`) checked against ``mission`` (:func:`check_plan_matches`, its ρ
    recomputed on the mission's specification, and every cheap check that passed at certification passing
    again): the plan, the file it came from and its cheap certification now (ρ, inputs, dynamics; no NLP)."""
    res, source = _saved_plan(path, mission, opts or ValidateOptions())
    quick = certify(res, mission, nonlinear=False)
    _check_saved_rho(quick, res, source)
    # one rule for every reader of a saved plan: a check that passed when the plan was certified must pass now
    # (one that failed then is carried as it was: the plan is uncertified, and says so)
    recorded = {c.name: c.passed for c in _recorded_checks(Path(source).parent / "summary.json")}
    for c in quick.checks:
        if not c.passed and recorded.get(c.name, False):
            raise SpacevalError(f"the plan fails its '{c.name}' check now ({c.detail}), its certification says it "
                                "passed: it was made for another version of the mission or platform; plan it again",
                                where=source)
    return res, source, quick


def load_prepared(path: str | Path, mission: Mission, opts: ValidateOptions | None = None) -> Prepared:
    """The offline stages :func:`save_prepared` wrote into ``path`` (or a ``spaceval validate`` run's ``plan/``),
    for ``mission``, without planning, certifying or mapping again. Checked as ``spaceval validate --plan``
    checks a saved plan (:func:`check_plan_matches`; its ρ recomputed on the mission's specification with the
    certification's cheap checks, which must pass) and the mapping against the plan and the mission's
    underwater platform: a mismatch is a :class:`SpacevalError` naming the file and the field."""
    opts = opts or ValidateOptions()
    res, source, _ = check_saved_plan(path, mission, opts)
    f = Path(source)
    cert = _certification(f.parent / "summary.json")
    mp = read_mapping(f.parent, plan_pose=res.pose())
    where = str(f.parent / "mapping.json")
    mp.check_platform(mission.underwater, where)
    for what, theirs, ours in (("dt_space", mp.scaling.dt_space, res.dt),
                               ("alpha", mp.scaling.alpha, res.alpha), ("rho_space", mp.rho_space, res.rho),
                               ("knots", mp.scaling.t.shape[0], res.t.shape[0])):
        if theirs != ours:
            raise SpacevalError(f"the mapping's {what} is {theirs}, the plan's (mission's) {ours}: it maps another "
                                "plan; plan and map it again", where=where)
    logger.info("plan      %s: reused from %s (α* = %.4g, ρ = %.4g, certified: %s)", mission.name, source,
                res.alpha, res.rho, "yes" if cert.certified else "NO")
    return Prepared(mission, res, cert, mp, source)


@dataclass(frozen=True)
class RunResult:
    """One platform's run: the scenario flown, its log, its verdict and the reference the controller tracked."""

    scenario: Scenario
    log: RunLog
    verdict: Verdict
    #: how the run's environment was calibrated to deliver S (None: not calibrated, e.g. a live run)
    calibration: Calibration | None = None

    @property
    def reference(self) -> Reference:
        return self.log.reference

    def entry(self) -> dict[str, Any]:
        """The run's entry of ``summary.json``: its verdict, controller and platforms, and the delivered scale
        with the calibration's history."""
        out = {**self.verdict.as_dict(), **run_provenance(self)}
        if self.calibration is not None:
            out["delivered"] = self.calibration.as_dict()
        return out


@dataclass
class ValidationResult:
    """Everything a validation produced (no files): see :func:`run_validation`."""

    mission: Mission
    options: ValidateOptions
    plan: PlanResult
    certification: Any
    mapping: Mapping
    runs: dict[str, RunResult]
    wall_time_s: float = 0.0
    plan_source: str | None = None  # the saved plan reused (None: planned in this job)
    #: more entries for summary.json (a live run: the robot, the supervisor's events, the link's timing)
    extra: dict[str, Any] = field(default_factory=dict)
    #: the underwater current flown: heading [deg], its mode, profile and mean speed (None: no current)
    current: dict[str, Any] | None = None
    #: the adversarial heading search's trials (empty unless ``heading: adversarial``)
    heading_trials: list[HeadingTrial] = field(default_factory=list)

    @property
    def underwater(self) -> RunResult:
        return self.runs["underwater"]

    @property
    def space(self) -> RunResult | None:
        return self.runs.get("space")

    def summary(self) -> dict[str, Any]:
        """The validation's ``summary.json`` without its file list (the writer adds ``files``)."""
        ms = self.mapping.summary()
        o = self.options
        inputs = self.inputs()
        return {
            "mission": self.mission.name, "mission_file": str(Path(self.mission.file).resolve()),
            "alpha": self.plan.alpha, "rho": self.plan.rho, "t_f_space": ms["t_f_space"],
            "t_f_underwater": ms["t_f_underwater"], "speedup": ms["speedup"],
            "disturbance_scale": inputs["disturbance_scale"],
            "seed": o.seed, "preroll_s": o.preroll_s, "plan_certified": self.certification.certified,
            "mapping_certified": ms["certified"], "plan_rotation": self.plan.extra.get("rotation"),
            "plan_source": self.plan_source,
            "platforms": {role: self.mission.platform(role).identity.as_dict() for role in ("underwater", "space")},
            "inputs": inputs, "claim": self.claim(),
            "underwater": self.underwater.entry() if "underwater" in self.runs else None,
            "space": self.space.entry() if self.space is not None else None,
            "current_search": [t.as_dict() for t in self.heading_trials] or None,
            "wall_time_s": self.wall_time_s,
            **self.extra,
        }

    def claim(self) -> dict[str, Any]:
        """What a PASS claims, in physical units: α*·D̄ per axis [N, N·m] of both platforms (:func:`claim_of`)."""
        return claim_of(self.mission, self.plan.alpha)

    def inputs(self) -> dict[str, Any]:
        """Everything the verdict was computed from, for a standalone record: mission (file and hash), φ and
        φ_uw, regions, S, seed, the current, the controllers, the platforms and spaceval's version."""
        return run_inputs(self.mission, self.mapping, self.options, self.runs, self.current)


def spaceval_version() -> str:
    """The installed spaceval's version (``importlib.metadata``; the package's own without an installation)."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("spaceval")
    except PackageNotFoundError:
        from spaceval import __version__

        return __version__


def mission_inputs(mission: Mission, time_scale: float | None) -> dict[str, Any]:
    """What any verdict of ``mission`` was computed from, for a standalone record: the mission file and its hash,
    φ, φ_uw (its intervals scaled by ``time_scale``; shortened for reading and exact), the regions, the platforms
    and spaceval's version (validate's and judge's ``inputs`` blocks)."""
    phi_uw = to_text(scale_intervals(mission.spec, float(time_scale))) if time_scale else None
    return {
        "mission": {"name": mission.name, "file": str(Path(mission.file).resolve()), "sha256": file_sha256(mission.file)},
        "spec": to_text(mission.spec), "spec_underwater": short_numbers(phi_uw) if phi_uw else None,
        "spec_underwater_exact": phi_uw, "time_scale": float(time_scale) if time_scale else None,
        "regions": {n: {"dims": list(r.dims), "lower": [float(v) for v in r.lower], "upper": [float(v) for v in r.upper],
                        "label": r.label, "attitude": [to_text(a) for a in r.attitude]}
                    for n, r in mission.regions.items()},
        "platforms": {role: mission.platform(role).identity.as_dict() for role in ("underwater", "space")},
        "spaceval_version": spaceval_version(),
    }


def claim_of(mission: Mission, alpha: float) -> dict[str, Any]:
    """What a PASS claims, in physical units: α*·D̄ per axis [N, N·m] of both platforms."""
    a = float(alpha)
    return {"alpha": a, **{role: {ax: a * float(v) for ax, v in zip(WRENCH_AXES, mission.platform(role).D_bar,
                                                                     strict=True)}
                           for role in ("space", "underwater")}}


def run_inputs(mission: Mission, mapping: Mapping, opts: ValidateOptions, runs: dict[str, RunResult],
               current: dict[str, Any] | None) -> dict[str, Any]:
    """The ``inputs`` block of a validation's ``summary.json`` (:meth:`ValidationResult.inputs`)."""
    # a run flown here in simulation records what it was asked for; a live run (spaceval fly) met the pool's
    simulated = any(run.calibration is not None for run in runs.values())
    return {
        **mission_inputs(mission, mapping.scaling.scale),
        "disturbance_scale": opts.disturbance_scale if simulated else None, "seed": opts.seed,
        "calibrated": (opts.calibrate and not opts.nominal_plants) if simulated else None,
        "calibration_tol": opts.calibration_tol if simulated else None, "current": current,
        "controllers": {role: run.log.meta.get("controller_provenance") for role, run in runs.items()},
    }


def check_plants(mission: Mission, space_run: bool = True) -> None:
    """Raise :class:`SpacevalError` now if a platform the job would fly has no truth plant."""
    plant_entry(mission.underwater)
    if space_run:
        plant_entry(mission.space)


def check_controllers(mission: Mission, overrides: dict[str, ControllerSpec] | None = None,
                      space_run: bool = True) -> dict[str, dict[str, Any]]:
    """Resolve every controller the job would fly (``overrides`` per role, else the mission's) now: an entry that
    cannot be imported or is not a factory is a :class:`SpacevalError` before any work. Returns their provenance
    per role."""
    from spaceval.validation.controllers import resolve
    from spaceval.validation.scenario import controller_spec

    out = {}
    for role in ("underwater", "space") if space_run else ("underwater",):
        spec = controller_spec(mission, role, (overrides or {}).get(role))
        out[role] = resolve(spec)[1]
    return out


def _controller_text(sc: Scenario) -> str:
    if sc.controller.is_builtin:
        return "feedback-equivalent NMPC" if sc.role == "underwater" else "space NMPC"
    return f"controller {sc.controller.entry}"


def run_provenance(run: RunResult) -> dict[str, Any]:
    """What a summary records of the run's controller and platforms (:func:`~spaceval.validation.scenario.fly`'s
    log metadata)."""
    return {"controller": run.log.meta.get("controller_provenance"), "platforms": run.log.meta.get("platforms")}


def run_validation(mission: Mission, options: ValidateOptions | None = None, *, progress: Progress | None = None,
                   prepared: Prepared | None = None) -> ValidationResult:
    """The whole validation job on values (see the module docstring).

    ``progress(role, t, total)`` reports simulated mission time; ``prepared`` reuses the offline stages of an
    earlier call (same mission): campaigns of many runs plan and map once. Progress messages go to the
    ``spaceval`` logger.
    """
    opts = options or ValidateOptions()
    t0 = time.perf_counter()
    check_plants(mission, opts.space_run)  # fail before any work
    prepared = prepared or prepare(mission, opts)
    res, mp = prepared.plan, prepared.mapping
    kw = opts.scenario_settings()
    sp, uw = mission.space, mission.underwater
    runs: dict[str, RunResult] = {}
    ctl = opts.controllers or {}
    pool = ControllerPool()  # calibration and heading search fly the same robots again: build each NMPC once
    S = opts.disturbance_scale
    calibrating = opts.calibrate and not opts.nominal_plants
    flown = [0]

    def fly_fn(sc: Scenario) -> RunLog:
        flown[0] += 1
        if progress is None:
            return fly(sc, None, pool)
        label = sc.role if flown[0] == 1 else f"{sc.role} #{flown[0]}"
        return fly(sc, lambda _role, t, total: progress(label, t, total), pool)

    cur = opts.current or mission.current
    heading = fixed_heading(cur, Knots.from_mapping(mp))

    def make_uw(scale: float, h: float) -> Scenario:
        return underwater_scenario(mission, mp, res.alpha, scale, seed=opts.seed, underwater_platform=uw,
                                   space_platform=sp, plan_pose=res.pose(), controller=ctl.get("underwater"),
                                   **current_options(cur, h), **kw)

    trials: list[HeadingTrial] = []
    tol = opts.calibration_tol
    searched: Calibration | None = None
    if heading is None:  # every heading at the delivered S (two calibration runs each), the worst kept
        logger.info("current   adversarial heading: %d headings, the worst run's is kept", cur.search_headings)

        def fly_at(h: float) -> Calibration:
            return calibrate(lambda s: make_uw(s, h), S, fly_fn, tol=tol, max_iter=2, enabled=calibrating,
                             warn=False)

        heading, trials, searched = search_heading(fly_at, cur.search_headings, judge)
    first = make_uw(S, heading)
    logger.info("run       underwater: %s plant, %s, dual EKF", uw.name, _controller_text(first))
    if searched is not None and searched.converged is not False:
        cal = searched  # the search's run of this heading already delivered S (or was not to be calibrated)
    else:
        cal = calibrate(lambda s: first if s == S else make_uw(s, heading), S, fly_fn, tol=tol,
                        enabled=calibrating, history=searched.iterations if searched is not None else None)
    runs["underwater"] = RunResult(cal.scenario, cal.log, judge(cal.scenario, cal.log), cal)
    _log_delivery(cal)
    if opts.space_run:
        def make_sp(scale: float) -> Scenario:
            return space_scenario(mission, res, res.alpha, scale, seed=opts.seed + 1, space_platform=sp,
                                  controller=ctl.get("space"), **kw)

        first_sp = make_sp(S)
        logger.info("run       space: %s plant, %s, EKF", sp.name, _controller_text(first_sp))
        flown[0] = 0
        cal = calibrate(lambda s: first_sp if s == S else make_sp(s), S, fly_fn, tol=tol, enabled=calibrating)
        runs["space"] = RunResult(cal.scenario, cal.log, judge(cal.scenario, cal.log), cal)
        _log_delivery(cal)
    current = _current_record(runs["underwater"].scenario, cur, heading)
    return ValidationResult(mission, opts, res, prepared.certification, mp, runs,
                            wall_time_s=time.perf_counter() - t0, plan_source=prepared.plan_source, current=current,
                            heading_trials=trials)


def _log_delivery(cal: Calibration) -> None:
    d = cal.delivered
    if d.requested:
        logger.info("          disturbance delivered %.4g of %.4g asked (%+.1f %%, peak on %s at t = %.1f s; %d run%s)",
                    d.delivered, d.requested, 100 * (d.error or 0.0), d.peak_axis, d.peak_time_s or 0.0,
                    len(cal.iterations), "" if len(cal.iterations) == 1 else "s")


def _current_record(sc: Scenario, spec: CurrentSpec, heading: float) -> dict[str, Any] | None:
    """The current the underwater run flew (None if its plant has none)."""
    c = getattr(sc.plant, "current", None)
    if c is None or sc.requested_scale is None:  # no current, or a nominal plant (nothing asked for)
        return None
    mean = float(math.hypot(*c.velocity_w[:2]))
    return {"heading_deg": math.degrees(heading) % 360.0, "heading_mode": spec.mode, "mean_speed_mps": mean,
            "peak_speed_mps": mean * (1.0 + c.variation), "variation": c.variation, "periods_s": list(c.periods_s)}
