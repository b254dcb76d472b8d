"""One closed-loop run as a value: :class:`Scenario`, built by :func:`underwater_scenario` / :func:`space_scenario`,
flown by :func:`fly`.

A scenario holds everything a run needs and nothing it must look up: the platform objects (not names), the
plant configuration, the plan it tracks (as knots), the controller and estimator settings, the rates, the
pre-roll and the seed, and what the run is judged against (the formula, the plan's knots, α*). It is frozen:
change one thing with :func:`dataclasses.replace`, e.g. the same underwater run with the current along y::

    sc = underwater_scenario(mission, mapping, alpha, disturbance_scale=0.5)
    cur = dataclasses.replace(sc.plant.current, velocity_w=(0.0, sc.plant.current.velocity_w[0], 0.0))
    sc_y = dataclasses.replace(sc, plant=dataclasses.replace(sc.plant, current=cur))
    log = fly(sc_y)

:func:`fly` builds the plant from the registry (:mod:`spaceval.sim.registry`, keyed by the platform), the
NMPC (the space NMPC, or underwater the feedback-equivalent one predicting with the space model), the EKFs
(underwater: the dual EKF, space-model filter fed to the NMPC, underwater-model filter for the verdict), runs
them in closed loop (:func:`spaceval.sim.runner.run`) and returns the :class:`~spaceval.sim.runner.RunLog` of
the mission (pre-roll dropped, the reference logged at the controller's times and kept in ``log.reference``).
No file is read or written. ``log.meta`` records the CPU time [s] of this thread spent building (``setup_cpu_s``:
controller, estimators, reference, plant) and in the closed loop (``loop_cpu_s``), and ``controller_reused``.

Many runs in one process (a campaign's worker) can keep their NMPCs in a :class:`ControllerPool`
(``fly(sc, pool=pool)``): a run takes an idle controller built for the same robots and settings, and
:func:`~spaceval.sim.runner.run` resets it (``reset()`` forgets the warm start and the counters;
``set_reference`` replaces the reference), so the run is the same as with a fresh build (tested) and skips the
NMPC's construction (its CasADi graphs and the compiled functions' loading, ≈ 0.2 s per robot).
"""

from __future__ import annotations

import dataclasses
import hashlib
import logging
import math
import pickle
import threading
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spaceval.control.ekf import DisturbanceEKF, DualEKF, EKFSettings
from spaceval.control.nmpc import NMPCSettings, SpaceNMPC, UnderwaterNMPC, planar_qp_exact
from spaceval.control.reference import Reference
from spaceval.errors import SpacevalError
from spaceval.mapping.io import Mapping
from spaceval.mission import Mission
from spaceval.models.factory import nominal_model
from spaceval.models.hydrodynamics import UnderwaterModel
from spaceval.models.quaternion import euler_rates_to_body, quat_from_euler, rotate
from spaceval.platforms.loader import Platform
from spaceval.sim.config import (
    MismatchConfig,
    PlantConfig,
    RunRates,
    SensorConfig,
    TetherConfig,
    ThrusterConfig,
)
from spaceval.sim.plant import BasePlant
from spaceval.sim.registry import disturbance_plant_config, make_plant, plant_entry
from spaceval.sim.runner import RunLog, run
from spaceval.sim.sensors import twist_noise_std
from spaceval.spec import scale_intervals
from spaceval.spec.formula import Formula
from spaceval.validation.controllers import (
    BUILTIN,
    ControllerContext,
    ControllerError,
    ControllerSpec,
    build,
)

logger = logging.getLogger(__name__)

#: ``progress(stage, t, total)``: mission time ``t`` of ``total`` [s] simulated in run ``stage`` (negative
#: during the pre-roll).
Progress = Callable[[str, float, float], None]

ROLES = ("underwater", "space")
CONTROLLER_VELOCITIES = ("estimate", "measured")


@dataclass(frozen=True, eq=False)
class Knots:
    """The plan a run tracks, as reference knots: times (n,) [s], positions (n, 3) [m, W], world velocities
    (n, 3) [m/s], attitudes (n, 4) ``[qw, qx, qy, qz]`` and body rates (n, 3) [rad/s]."""

    t: np.ndarray
    pos: np.ndarray
    vel_W: np.ndarray
    quat: np.ndarray
    omega_B: np.ndarray

    @classmethod
    def from_mapping(cls, mapping: Mapping) -> Knots:
        """The underwater plan (knots at Δt*) of a mapping."""
        s = mapping.scaling.states
        v_W = np.asarray(rotate(s[:, 3:7], s[:, 7:10]))
        return cls(mapping.scaling.t, s[:, 0:3], v_W, s[:, 3:7], s[:, 10:13])

    @classmethod
    def from_plan(cls, plan: Any) -> Knots:
        """The space plan's knots (``t``, ``pose()``, ``velocity()``: Euler angles and rates)."""
        pose6 = np.atleast_2d(np.asarray(plan.pose(), dtype=float))
        vel6 = np.atleast_2d(np.asarray(plan.velocity(), dtype=float))
        q = quat_from_euler(pose6[:, 3:6])
        w = euler_rates_to_body(pose6[:, 3:6], vel6[:, 3:6])
        return cls(np.asarray(plan.t, dtype=float), pose6[:, 0:3], vel6[:, 0:3], q, np.atleast_2d(w))

    def reference(self, **kwargs: Any) -> Reference:
        """These knots as a :class:`Reference` (``kwargs``: its interpolation settings)."""
        return Reference(self.t, self.pos, self.vel_W, self.quat, self.omega_B, **kwargs)


@dataclass(frozen=True, eq=False)
class Scenario:
    """One closed-loop run, complete (see the module docstring). Build it with :func:`underwater_scenario` or
    :func:`space_scenario`; change it with :func:`dataclasses.replace`; fly it with :func:`fly`.

    * ``role``: ``"underwater"`` (feedback-equivalent NMPC, dual EKF, judged by the underwater-model EKF) or
      ``"space"`` (space NMPC and EKF);
    * ``platform``: the robot flown (its plant simulates it); ``space_platform``: the spacecraft whose model the
      NMPC predicts with (the same object for a space run);
    * ``plant``: the truth plant's configuration (disturbances, mismatch, noise; :mod:`spaceval.sim.config`);
    * ``knots``: the plan tracked, in mission time; ``formula``: the φ the run is judged against (φ_uw: the
      mission's φ with its intervals scaled by Δt*/Δt); ``plan_t``, ``plan_pose`` (k, 6): the plan's knot
      times and poses (x y z roll pitch yaw) that δ and ρ at the knots compare with; ``alpha``: α*;
      ``plan_rho``: the plan's ρ* (for figures: δ against ρ*);
    * ``nmpc``, ``ekf``: controller and estimator settings; ``controller_velocity``: ``"estimate"`` (the EKF's
      filtered twist) or ``"measured"``; ``feedforward``: dynamically consistent references with the M_sp
      wrench fed forward (``corner_tol`` [m, rad]: their corner rounding);
    * ``rates``, ``preroll_s`` (the robot holds its start pose this long before the mission), ``seed``;
    * ``controller``: the :class:`~spaceval.validation.controllers.ControllerSpec` flown (entry and parameters;
      the built-in NMPC, configured by ``nmpc``, by default).

    Scenarios pickle (for campaigns that ship them to workers) and compare by identity (they hold arrays).
    """

    role: str
    mission: Mission
    platform: Platform
    space_platform: Platform
    plant: PlantConfig
    knots: Knots
    formula: Formula
    plan_t: np.ndarray
    plan_pose: np.ndarray
    alpha: float
    plan_rho: float | None = None
    nmpc: NMPCSettings = field(default_factory=NMPCSettings)
    ekf: EKFSettings = field(default_factory=EKFSettings)
    controller_velocity: str = "estimate"
    feedforward: bool = True
    corner_tol: float = 0.004
    rates: RunRates = field(default_factory=RunRates)
    preroll_s: float = 5.0
    seed: int = 0
    #: the controller flown (:mod:`spaceval.validation.controllers`; default the built-in NMPC with ``nmpc``)
    controller: ControllerSpec = field(default_factory=ControllerSpec)
    #: the disturbance scale S the run was asked for (its verdict reports the delivered one beside it); the
    #: plant may have been sized with another scale to deliver S (:mod:`spaceval.validation.delivery`)
    requested_scale: float | None = None

    def __post_init__(self) -> None:
        if self.role not in ROLES:
            raise SpacevalError(f"a scenario's role is 'underwater' or 'space', not {self.role!r}", where="role")
        if self.controller_velocity not in CONTROLLER_VELOCITIES:
            raise SpacevalError(f"controller_velocity must be 'estimate' or 'measured', not "
                                f"{self.controller_velocity!r}", where="controller_velocity")
        if not self.preroll_s >= 0:
            raise SpacevalError(f"the pre-roll must be ≥ 0 s, got {self.preroll_s:g}", where="preroll_s")
        if not self.alpha > 0:
            raise SpacevalError(f"α* must be positive, got {self.alpha:g}", where="alpha")
        if not self.corner_tol > 0:
            raise SpacevalError(f"corner_tol must be positive, got {self.corner_tol:g}", where="corner_tol")
        if abs(self.plant.sim_rate_hz - self.rates.sim_hz) > 1e-9 * self.rates.sim_hz:
            raise SpacevalError(f"the plant's rate {self.plant.sim_rate_hz:g} Hz differs from rates.sim_hz = "
                                f"{self.rates.sim_hz:g} Hz", where="plant")

    @property
    def estimator(self) -> str:
        """The estimator whose d̂ the verdict checks (``"underwater"`` or ``"space"``: the run's role)."""
        return self.role

    @property
    def duration_s(self) -> float:
        """The plan's duration rounded up to whole simulation steps [s]."""
        n = math.ceil(float(self.knots.t[-1]) * self.rates.sim_hz - 1e-9)
        return n / self.rates.sim_hz

    @property
    def run_duration_s(self) -> float:
        """What a run simulates: the pre-roll and the plan, rounded up to whole simulation steps [s] (the
        reference :func:`with_preroll` builds ends at the plan's last knot plus the pre-roll)."""
        t_end = float(self.knots.t[-1]) + self.preroll_s if self.preroll_s > 0 else float(self.knots.t[-1])
        return math.ceil(t_end * self.rates.sim_hz - 1e-9) / self.rates.sim_hz


# --- factories ---------------------------------------------------------------------------------------------


#: every validation filter's disturbance random walk per second, (k_F, k_τ) [1/s] in units of the disturbance it
#: must track (:func:`estimator_settings`): a filter on the space model, whose d̂ the NMPC feeds forward (the space
#: run's EKF, the feedback-equivalent run's space-model filter), and the underwater robot's own-model filter, which
#: gives the verdict its d̂ and the controller its velocity; docs/control.md has the measurements that chose them
SPACE_MODEL_RATE: tuple[float, float] = (0.24, 0.5)
ROBOT_MODEL_RATE: tuple[float, float] = (0.24, 0.12)


def ekf_settings(plant: PlantConfig, compiled: bool = False) -> EKFSettings:
    """EKF settings of the authors' experiments (docs/control.md) with the measurement noise matched to the plant's sensor.

    The paper's values (σ_v = 0.01·dt, σ_ω = 0.05·dt) describe mocap-grade velocities; the simulated
    sensor differentiates noisy poses, so the filter is told the derived-velocity noise it really gets
    (:func:`~spaceval.sim.sensors.twist_noise_std`), floored at the paper's values. The disturbance random walk
    is set per filter by :func:`estimator_settings`.
    """
    base = EKFSettings()
    sv, sw = twist_noise_std(plant.sensor)
    return dataclasses.replace(base, meas_v=max(base.meas_v, sv / base.dt), meas_w=max(base.meas_w, sw / base.dt),
                               compiled=compiled)


def nominal_plant_config(platform: Platform, alpha: float, seed: int = 0, sim_rate_hz: float = 100.0
                         ) -> PlantConfig:
    """A plant identical to the controllers' model: no disturbance, mismatch, actuator error or noise (tests)."""
    return disturbance_plant_config(platform, alpha, scale=0.0, seed=seed, mismatch=MismatchConfig(),
                                    thrusters=ThrusterConfig(), sensor=SensorConfig(enabled=False),
                                    tether=TetherConfig(enabled=False), sim_rate_hz=sim_rate_hz)


def reference_interpolation(feedforward: bool, corner_tol: float) -> dict[str, Any]:
    """How the knots become the controller's reference (:meth:`Knots.reference` keywords): blended corners with
    the feed-forward, Hermite without."""
    return {"interpolation": "blend", "corner_tol": corner_tol} if feedforward else {}


def plan_states(knots: Knots, feedforward: bool = True, corner_tol: float = 0.004,
                rates: RunRates | None = None) -> np.ndarray:
    """The states (n, 13) ``[p, q, v_B, ω_B]`` of the reference :func:`fly` builds from ``knots``, sampled at the
    control rate over the plan (both ends included): what the underwater current is sized on."""
    rates = rates or RunRates()
    t_end = float(knots.t[-1])
    n = max(2, int(math.ceil((t_end - float(knots.t[0])) * rates.control_hz)) + 1)
    return knots.reference(**reference_interpolation(feedforward, corner_tol)).states(
        np.linspace(float(knots.t[0]), t_end, n))


def _workspace(mission: Mission) -> tuple[list[float], list[float]]:
    lo = [mission.workspace.get(d, (-math.inf, math.inf))[0] for d in ("x", "y", "z")]
    hi = [mission.workspace.get(d, (-math.inf, math.inf))[1] for d in ("x", "y", "z")]
    return lo, hi


def nmpc_settings(mission: Mission, role: str, nmpc: NMPCSettings | None = None) -> NMPCSettings:
    """The built-in NMPC's settings of a run: ``nmpc`` as given, or (None) the defaults. The weights a mission sets
    for the built-in controller (its ``controllers`` block; the paper tunes Q, R, P per controller, §VII-A) are
    the ``nmpc`` entry's parameters, applied on top when the controller is built
    (:func:`controller_spec`, :func:`~spaceval.validation.controllers.nmpc`)."""
    return nmpc if nmpc is not None else NMPCSettings()


def controller_spec(mission: Mission, role: str, controller: ControllerSpec | str | None = None) -> ControllerSpec:
    """The controller a run of ``role`` flies: ``controller`` (a spec, or an entry string), else the mission's
    ``controllers`` block for the role, else the built-in NMPC."""
    if isinstance(controller, ControllerSpec):
        return controller
    if isinstance(controller, str):
        return ControllerSpec(controller)
    c = mission.controllers.get(role)
    if not c:
        return ControllerSpec()
    return ControllerSpec(str(c.get("entry", BUILTIN)), dict(c.get("params", {})), c.get("base_dir"))


def _common(mission: Mission, platform: Platform, alpha: float, disturbance_scale: float, seed: int,
            rates: RunRates, nmpc: NMPCSettings | None, compiled: bool, nominal: bool,
            plant_options: dict[str, Any], role: str, controller: ControllerSpec | str | None) -> dict[str, Any]:
    if disturbance_scale < 0:
        raise SpacevalError(f"the disturbance scale must be ≥ 0, got {disturbance_scale:g}")
    plant_entry(platform)  # a clear error now if no truth plant simulates this platform
    if nominal:
        plant = nominal_plant_config(platform, alpha, seed, rates.sim_hz)
    else:
        plant = disturbance_plant_config(platform, alpha, scale=disturbance_scale, seed=seed,
                                         sim_rate_hz=rates.sim_hz, **plant_options)
    base = nmpc_settings(mission, role, nmpc)
    # the space NMPC of a planar platform poses its QP on the plane: the same OCP, 7 states and 3 inputs instead of
    # 13 and 6 (spaceval.control.subspace); settings given explicitly keep their own choice
    planar = base.planar if nmpc is not None else role == "space" and planar_qp_exact(platform)
    settings = dataclasses.replace(base, compiled=compiled, workspace=_workspace(mission),
                                   control_period=1.0 / rates.control_hz, planar=planar)
    return {"plant": plant, "nmpc": settings, "ekf": ekf_settings(plant, compiled), "rates": rates,
            "controller": controller_spec(mission, role, controller)}


def underwater_scenario(mission: Mission, mapping: Mapping, alpha: float, disturbance_scale: float = 0.5, *,
                        seed: int = 0, underwater_platform: Platform | None = None,
                        space_platform: Platform | None = None, rates: RunRates | None = None,
                        nmpc: NMPCSettings | None = None, compiled: bool = True, preroll_s: float = 5.0,
                        controller_velocity: str = "estimate", feedforward: bool = True,
                        corner_tol: float = 0.004, nominal_plant: bool = False,
                        plan_pose: np.ndarray | None = None, controller: ControllerSpec | str | None = None,
                        **plant_options: Any) -> Scenario:
    """The underwater run of a validation: the robot of ``mapping`` flies the mapped plan (eq. 15) with the
    feedback-equivalent NMPC and the dual EKF, its plant's external disturbance peaking at
    ``disturbance_scale``·α*·D_uw (:func:`~spaceval.sim.registry.disturbance_plant_config`; ``plant_options``
    go there, e.g. ``current_direction_w=(0, 1, 0)``, ``tether=TetherConfig()``), judged against φ_uw.
    The current is sized along the motion the robot is asked to fly: the reference built from the mapped
    knots, sampled at the control rate (:func:`plan_states`; ``plant_options["plan_states"]`` replaces it).

    ``plan_pose`` (k, 6): the space plan's knot poses (what δ compares with; default: those the mapping
    recorded). ``nominal_plant``: a plant identical to the models (no disturbance or noise).
    Platforms default to the mission's (resolved once, when it was loaded); the mapping must have been made for
    the underwater one as its file is now (else :class:`SpacevalError` naming the file).
    """
    uw = underwater_platform or mission.underwater
    mapping.check_platform(uw)  # the time scaling was computed for this robot, as its file is now
    sp = space_platform or mission.space
    rates = rates or RunRates()
    knots = Knots.from_mapping(mapping)
    if "plan_states" not in plant_options:  # the current is sized on the motion the robot will fly
        plant_options = {**plant_options, "plan_states": plan_states(knots, feedforward, corner_tol, rates)}
    common = _common(mission, uw, alpha, disturbance_scale, seed, rates, nmpc, compiled, nominal_plant,
                     plant_options, "underwater", controller)
    if plan_pose is None:
        plan_pose = mapping.plan_pose
    return Scenario(role="underwater", mission=mission, platform=uw, space_platform=sp,
                    knots=knots, formula=scale_intervals(mission.spec, mapping.scaling.scale),
                    plan_t=mapping.scaling.t, plan_pose=np.asarray(plan_pose, float), alpha=float(alpha),
                    plan_rho=float(mapping.rho_space),
                    controller_velocity=controller_velocity, feedforward=feedforward, corner_tol=corner_tol,
                    preroll_s=preroll_s, seed=seed, requested_scale=None if nominal_plant else float(disturbance_scale),
                    **common)


def space_scenario(mission: Mission, plan: Any, alpha: float | None = None, disturbance_scale: float = 0.5, *,
                   seed: int = 1, space_platform: Platform | None = None, rates: RunRates | None = None,
                   nmpc: NMPCSettings | None = None, compiled: bool = True, preroll_s: float = 5.0,
                   controller_velocity: str = "estimate", feedforward: bool = True, corner_tol: float = 0.004,
                   nominal_plant: bool = False, controller: ControllerSpec | str | None = None,
                   **plant_options: Any) -> Scenario:
    """The space run: the mission's space platform flies ``plan`` (a :class:`~spaceval.planning.planner.PlanResult`)
    with the space NMPC and its EKF, on a plant whose external disturbance peaks at ``disturbance_scale``·α*·D_sp,
    judged against φ. ``alpha`` defaults to the plan's α*. (The validation job seeds it with its seed + 1.)"""
    sp = space_platform or mission.space
    alpha = plan.alpha if alpha is None else alpha
    rates = rates or RunRates()
    common = _common(mission, sp, alpha, disturbance_scale, seed, rates, nmpc, compiled, nominal_plant,
                     plant_options, "space", controller)
    return Scenario(role="space", mission=mission, platform=sp, space_platform=sp, knots=Knots.from_plan(plan),
                    formula=mission.spec, plan_t=np.asarray(plan.t, float), plan_pose=np.asarray(plan.pose(), float),
                    alpha=float(alpha), plan_rho=float(plan.rho), controller_velocity=controller_velocity, feedforward=feedforward,
                    corner_tol=corner_tol, preroll_s=preroll_s, seed=seed,
                    requested_scale=None if nominal_plant else float(disturbance_scale), **common)


# --- flying ----------------------------------------------------------------------------------------------------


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


def with_preroll(ref: Reference, preroll: float) -> Reference:
    """``ref`` delayed by ``preroll`` [s], holding its first pose at rest before it starts (inputs dropped)."""
    if preroll <= 0:
        return ref
    return ref.with_knots(np.concatenate([[0.0], ref.t + preroll]), np.vstack([ref.pos[:1], ref.pos]),
                          np.vstack([np.zeros((1, 3)), ref.vel_W]), np.vstack([ref.quat[:1], ref.quat]),
                          np.vstack([np.zeros((1, 3)), ref.omega_B]))


#: signals of a log that are themselves times [s] (shifted with the stream's clock)
TIME_SIGNALS = ("t_meas",)


def drop_preroll(log: RunLog, preroll: float) -> RunLog:
    """The log from the mission start on, with every time counted from it: the streams' ``t`` and the
    signals that are times (:data:`TIME_SIGNALS`, e.g. the plant's ``t_meas``) — one clock per log."""
    if preroll <= 0:
        return log
    streams = {}
    for name, st in log.streams.items():
        keep = st.t >= preroll - 1e-9
        data = {k: (v[keep] - preroll if k in TIME_SIGNALS else v[keep]) for k, v in st.data.items()}
        streams[name] = type(st)(st.t[keep] - preroll, data, st.rate_hz)
    meta = dict(log.meta)
    meta["preroll_s"] = preroll
    return RunLog(meta, streams, reference=log.reference)


def _x0(reference: Reference) -> np.ndarray:
    x = reference.states(np.array([0.0]))[0].copy()
    x[7:] = 0.0
    return x


class ControllerPool:
    """Idle built-in NMPCs of finished runs, by what they are built from (the role, both platforms, the NMPC
    settings), for the next run in the same process (see the module docstring). Thread-safe: a controller in use
    is out of the pool, so two concurrent runs never share one; at most ``max_keys`` kinds are kept (oldest
    dropped). A run that raises does not return its controller. Plugin controllers are built by their factory for
    every run; those that wrap ``context.default_controller()`` get its NMPC from the pool too."""

    def __init__(self, max_keys: int = 8) -> None:
        self.max_keys = max_keys
        self._idle: OrderedDict[str, list[Any]] = OrderedDict()
        self._lock = threading.Lock()
        self.built = 0  # controllers built because none was idle
        self.reused = 0

    @staticmethod
    def key(sc: Scenario, settings: NMPCSettings | None = None) -> str:
        """What the built-in NMPC of ``sc`` (with ``settings``, default ``sc.nmpc``) is built from, as a digest
        (equal settings and platforms: equal keys)."""
        data = pickle.dumps((sc.role, sc.platform, sc.space_platform, settings or sc.nmpc),
                            protocol=pickle.HIGHEST_PROTOCOL)
        return hashlib.sha256(data).hexdigest()

    def take(self, sc: Scenario, settings: NMPCSettings | None = None) -> tuple[str, Any, bool]:
        """(key, an idle NMPC for ``sc`` or a newly built one, whether it was idle)."""
        key = self.key(sc, settings)
        with self._lock:
            idle = self._idle.get(key)
            if idle:
                self.reused += 1
                return key, idle.pop(), True
            self.built += 1
        return key, build_controller(sc, settings), False

    def give(self, key: str, ctrl: Any) -> None:
        """Return ``ctrl`` (built for ``key``) after a run that finished."""
        with self._lock:
            self._idle.setdefault(key, []).append(ctrl)
            self._idle.move_to_end(key)
            while len(self._idle) > self.max_keys:
                self._idle.popitem(last=False)


def build_controller(sc: Scenario, settings: NMPCSettings | None = None) -> Any:
    """The built-in NMPC of a run of ``sc`` (underwater: the feedback-equivalent one predicting with M_sp) with
    ``settings`` (default ``sc.nmpc``); its reference is not set."""
    st = settings or sc.nmpc
    if sc.role == "underwater":
        return UnderwaterNMPC(sc.space_platform, sc.platform, st)
    return SpaceNMPC(sc.platform, st)


def nmpc_overrides(base: NMPCSettings, overrides: dict[str, Any], entry: str = BUILTIN) -> NMPCSettings:
    """``base`` with the fields ``overrides`` names replaced (lists become tuples), checked: an unknown field or a
    bad value is a :class:`~spaceval.validation.controllers.ControllerError` naming it."""
    if not overrides:
        return base
    names = {f.name for f in dataclasses.fields(NMPCSettings)}
    bad = sorted(set(overrides) - names)
    if bad:
        raise ControllerError(f"controller '{entry}': unknown NMPC parameter(s) {', '.join(bad)} (NMPCSettings "
                              f"fields: {', '.join(sorted(names))})")
    clean = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
    st = dataclasses.replace(base, **clean)
    try:
        st.validate()
    except (ValueError, TypeError) as exc:
        raise ControllerError(f"controller '{entry}': {exc}") from None
    return st


#: (role, platforms, α*, planar) digest -> the context's models, feedback equivalence and input sets
_PARTS: OrderedDict[str, dict[str, Any]] = OrderedDict()
_PARTS_LOCK = threading.Lock()


def _context_parts(sc: Scenario) -> dict[str, Any]:
    """The parts of a :class:`ControllerContext` that depend only on the robots and α* (cached per process: a
    campaign's runs share them)."""
    from spaceval.control.feedback_equivalence import FeedbackEquivalence
    from spaceval.geometry import attitude_robust_coefficients, input_polytope

    key = hashlib.sha256(pickle.dumps((sc.role, sc.platform, sc.space_platform, sc.alpha, sc.mission.planar),
                                      protocol=pickle.HIGHEST_PROTOCOL)).hexdigest()
    with _PARTS_LOCK:
        hit = _PARTS.get(key)
    if hit is not None:
        return hit
    space_model = nominal_model(sc.space_platform, orbital=True)  # M_sp as the NMPCs predict with it
    uw_model = nominal_model(sc.platform) if sc.role == "underwater" else None
    fe = FeedbackEquivalence(space_model, uw_model).compiled() if uw_model is not None else None
    H, b = input_polytope(sc.platform)
    s = attitude_robust_coefficients(H, sc.platform.D_bar, planar=sc.mission.planar)
    parts = {"space_model": space_model, "underwater_model": uw_model, "feedback_equivalence": fe,
             "U_polytope": (H, b), "U_tightened": (H, b - sc.alpha * s)}
    with _PARTS_LOCK:
        _PARTS[key] = parts
        while len(_PARTS) > 16:
            _PARTS.popitem(last=False)
    return parts


def _spec_of(sc: Scenario, controller: Any) -> ControllerSpec:
    if controller is None:
        return sc.controller
    if isinstance(controller, (ControllerSpec, str)):
        return controller_spec(sc.mission, sc.role, controller)
    if callable(controller):  # a factory given in Python
        return ControllerSpec.of_factory(controller)
    raise SpacevalError(f"controller must be a ControllerSpec, an entry string or a factory, not "
                        f"{type(controller).__name__}", where="controller")


def make_controller(sc: Scenario, reference: Reference, spec: ControllerSpec, pool: ControllerPool | None = None
                    ) -> tuple[Any, dict[str, Any], list[tuple[str, Any]], list[bool]]:
    """The guarded controller of a run (:func:`~spaceval.validation.controllers.build`), its provenance, the
    pooled NMPCs it took (to give back after the run) and whether each was reused."""
    taken: list[tuple[str, Any]] = []
    reused: list[bool] = []

    def default_controller(**overrides: Any) -> Any:
        settings = nmpc_overrides(sc.nmpc, overrides, spec.entry)
        if pool is not None:
            key, ctrl, was_idle = pool.take(sc, settings)
            taken.append((key, ctrl))
            reused.append(was_idle)
        else:
            ctrl = build_controller(sc, settings)
        ctrl.set_reference(reference)
        return ctrl

    parts = _context_parts(sc)
    ctx = ControllerContext(
        role=sc.role, platform=sc.platform, space_platform=sc.space_platform, U=sc.platform.U,
        D=sc.platform.D, alpha=sc.alpha, rates=sc.rates, reference=reference, knots=sc.knots,
        preroll_s=sc.preroll_s, mission=sc.mission, formula=sc.formula, plan_t=sc.plan_t, plan_pose=sc.plan_pose,
        seed=sc.seed, params=dict(spec.params), nmpc=sc.nmpc, default_controller=default_controller,
        entry=spec.entry, **parts)
    ctrl, prov = build(spec, ctx)
    return ctrl, prov, taken, reused


@dataclass
class Flight:
    """Everything a run of a scenario needs besides its plant (:func:`prepare_flight`): the reference (run time,
    pre-roll included), the guarded controller and what the velocity source wraps it in, the estimators, the
    start state, the duration, and the controller's provenance and pooled NMPCs. :func:`fly` flies it on the
    scenario's simulated plant; the PX4 bridge (:mod:`spaceval.bridge`) flies it on a vehicle over DDS."""

    scenario: Scenario
    reference: Reference
    guarded: Any
    controller: Any
    estimators: dict[str, Any]
    x0: np.ndarray
    duration: float
    provenance: dict[str, Any]
    taken: list[tuple[str, Any]]
    reused: list[bool]
    setup_start_cpu_s: float

    def run_kwargs(self) -> dict[str, Any]:
        """The keyword arguments of :func:`~spaceval.sim.runner.run` for this flight (besides plant and
        controller)."""
        sc = self.scenario
        # the pre-roll is not logged: finish() drops it (drop_preroll), so the runner need not record it
        return {"duration": self.duration, "rates": sc.rates, "x0": self.x0, "seed": sc.seed, "feed": "space",
                "verdict_estimator": sc.role, "reference": False, "log_from": sc.preroll_s}

    def finish(self, rlog: RunLog, pool: ControllerPool | None, loop_cpu: tuple[float, float]) -> RunLog:
        """The run's log as :func:`fly` returns it: pooled NMPCs given back, the reference and the provenance
        logged, the pre-roll dropped."""
        sc = self.scenario
        if pool is not None:
            for key, nmpc in self.taken:
                pool.give(key, nmpc)
        rlog.control.data["reference"] = self.reference.states(rlog.control.t)
        rlog.reference = self.reference
        rlog.meta["controller"] = type(self.guarded.inner).__name__
        rlog.meta["controller_provenance"] = self.provenance
        rlog.meta["platforms"] = {"robot": sc.platform.identity.as_dict(),
                                  "space_model": sc.space_platform.identity.as_dict()}
        rlog.meta["setup_cpu_s"] = loop_cpu[0] - self.setup_start_cpu_s
        rlog.meta["loop_cpu_s"] = loop_cpu[1] - loop_cpu[0]
        rlog.meta["controller_reused"] = bool(self.reused) and all(self.reused)
        return drop_preroll(rlog, sc.preroll_s)


def estimator_settings(base: EKFSettings, model: Any, robot: Platform, robot_model: Any, alpha: float
                       ) -> EKFSettings:
    """``base`` for a filter that estimates with ``model`` on ``robot`` (whose own model is ``robot_model``): its
    disturbance bound is what α*·D̄ of the robot looks like in the filter's model — ``α*·D̄`` for the robot's own
    model, ``diag(M_model) / diag(M_robot) ⊙ α*·D̄`` for the space-model filter of a feedback-equivalent run (the
    same acceleration) — and its random walk :data:`SPACE_MODEL_RATE` (a space model's filter: the one whose d̂
    the NMPC feeds forward) or :data:`ROBOT_MODEL_RATE` (an underwater robot's own model), per second in units of
    that bound. So the same normalised disturbance is tracked alike by both robots' controllers (docs/control.md)."""
    ratio = np.diag(model.mass_matrix) / np.diag(robot_model.mass_matrix)
    bound = ratio * float(alpha) * np.asarray(robot.D_bar, dtype=float)
    rate = ROBOT_MODEL_RATE if isinstance(model, UnderwaterModel) else SPACE_MODEL_RATE
    return dataclasses.replace(base, disturbance_bound=tuple(float(b) for b in bound), disturbance_rate=rate)


def dual_ekf(space_model: Any, robot_model: Any, robot: Platform, base: EKFSettings, alpha: float) -> DualEKF:
    """The dual EKF of a run on ``robot`` (simulated, or replayed by the judge): the space-model and the robot-model
    filter, each with :func:`estimator_settings`."""
    return DualEKF(space_model, robot_model, estimator_settings(base, space_model, robot, robot_model, alpha),
                   estimator_settings(base, robot_model, robot, robot_model, alpha))


def estimators_for(sc: Scenario) -> dict[str, Any]:
    """The run's disturbance EKFs: underwater the dual EKF (the space-model filter fed to the controller, the
    underwater-model filter for the verdict), in space one space-model EKF (with the CW terms of an orbit)."""
    if sc.role == "underwater":
        dual = dual_ekf(nominal_model(sc.space_platform, orbital=True), nominal_model(sc.platform), sc.platform,
                        sc.ekf, sc.alpha)
        return {"space": dual.space, "underwater": dual.underwater}
    m = nominal_model(sc.platform, orbital=True)
    return {"space": DisturbanceEKF(m, estimator_settings(sc.ekf, m, sc.platform, m, sc.alpha))}


def start_state(sc: Scenario) -> np.ndarray:
    """The state (13,) a run of ``sc`` starts from: the plan's first pose, at rest."""
    ref = with_preroll(sc.knots.reference(**reference_interpolation(sc.feedforward, sc.corner_tol)), sc.preroll_s)
    return _x0(ref)


def prepare_flight(scenario: Scenario, pool: ControllerPool | None = None,
                   controller: ControllerSpec | str | Callable[[ControllerContext], Any] | None = None) -> Flight:
    """Build what a run of ``scenario`` needs besides its plant (see :class:`Flight`): the reference with the M_sp
    feed-forward, the controller from its factory (checked with a dry call), the velocity source, the EKFs."""
    sc = scenario
    c0 = time.thread_time()
    spec = _spec_of(sc, controller)
    interp = reference_interpolation(sc.feedforward, sc.corner_tol)
    ref = with_preroll(sc.knots.reference(**interp), sc.preroll_s)
    if sc.feedforward:
        ref = ref.with_model_feedforward(_context_parts(sc)["space_model"])
    ctrl, prov, taken, reused = make_controller(sc, ref, spec, pool)
    estimators = estimators_for(sc)
    x0 = _x0(ref)
    ctrl.dry_run(x0)
    wrapped = EstimatedVelocity(ctrl, estimators[sc.role]) if sc.controller_velocity == "estimate" else ctrl
    duration = sc.run_duration_s
    logger.debug("fly %s: %s, %s (%s), %.1f s (pre-roll %.1f s)", sc.role, sc.plant.kind, spec.entry,
                 type(ctrl.inner).__name__, duration, sc.preroll_s)
    return Flight(sc, ref, ctrl, wrapped, estimators, x0, duration, prov, taken, reused, c0)


def fly(scenario: Scenario, progress: Progress | None = None, pool: ControllerPool | None = None,
        controller: ControllerSpec | str | Callable[[ControllerContext], Any] | None = None,
        lean: bool = False) -> RunLog:
    """Fly ``scenario`` in closed loop (see the module docstring); ``progress(role, t, total)`` in mission time;
    ``pool``: take the built-in NMPCs from it and give them back after the run (:class:`ControllerPool`);
    ``controller``: fly this instead of ``scenario.controller`` (a spec, an entry string or a factory
    ``context -> controller``; :mod:`spaceval.validation.controllers`).

    The controller is built by its factory from the run's :class:`ControllerContext` (the built-in NMPC through
    the same path), checked with a dry call, and guarded during the run: a protocol error or a failure ends the
    run with a :class:`~spaceval.validation.controllers.ControllerError`. The framework wires the reference with
    the M_sp feed-forward, the velocity source (``controller_velocity``), the fed disturbance estimate, the
    pre-roll and the logging (:func:`prepare_flight`).

    The returned log covers the mission ``[0, t_f]`` (the pre-roll dropped, ``meta["preroll_s"]`` records it);
    ``log.reference`` is the reference the controller tracked, in the run's time (pre-roll included);
    ``log.meta["controller_provenance"]`` names the controller (entry, module, file hash, version, parameters)
    and ``log.meta["platforms"]`` the platforms' identities. ``lean``: record only what the verdict reads
    (:func:`~spaceval.sim.runner.run`'s ``lean``: a campaign's runs; no report can be drawn from such a log).
    """
    sc = scenario
    fl = prepare_flight(sc, pool, controller)
    plant = make_plant(sc.plant, sc.platform)
    if isinstance(plant, BasePlant):  # its blocks through the tick compiled to C (the same numbers as the VM's)
        plant.compiled = bool(sc.ekf.compiled)
    clock = None
    if progress is not None:
        def clock(t: float, total: float) -> None:
            progress(sc.role, t - sc.preroll_s, total - sc.preroll_s)
    c1 = time.thread_time()
    rlog = run(plant, fl.controller, fl.estimators, progress=clock, lean=lean, **fl.run_kwargs())
    return fl.finish(rlog, pool, (c1, time.thread_time()))
