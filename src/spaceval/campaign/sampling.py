"""What a campaign samples, run by run: :class:`CampaignOptions` and :func:`sample_run`.

Run ``i`` of a campaign with seed ``S`` draws everything from ``numpy.random.SeedSequence(S, spawn_key=(i,))``
(the i-th child of the campaign's seed sequence), so its scenario depends on ``(S, i)`` only — not on the number
of workers or the order in which runs finish. A :class:`RunSample` holds the draw in *normalised* form (one
disturbance for both robots); :func:`plant_options` turns it into each robot's plant configuration:

* **external disturbance** ``d(t) = s·α*·D̄ ⊙ e · p(t)`` with the scale ``s ~ U[0, max_scale]`` (or, with
  ``scale_distribution = "premise"``, from a mixture that favours the claim's premise s ≤ 1, each run weighted
  back to the uniform: :func:`draw_scale`), a direction ``e``
  (a Gaussian direction over the axes the space platform moves in, divided by its largest component, so
  ``max_j |e_j| = 1`` and the peak of ``|d_j| / (α* D̄_j)`` over the axes is exactly ``s``) and a time profile
  ``p`` (:class:`~spaceval.sim.config.WrenchProfileConfig`): constant, slow drift (a ramp to the peak), gusts
  (raised-cosine pulses), or switching (sign reversals at *adversarial* times: the ends of φ's time intervals,
  when a region must be reached or held). Times are drawn as fractions of the mission and mapped to each robot's
  clock (the underwater mission is the time-scaled one, eq. 15), so both robots see the same normalised
  disturbance at the same phase of the mission. Each robot gets its own D̄ (``D̄_uw``, ``D̄_sp``). The plants'
  physical environments (floor field, water current) are off; the tether, mismatch, thruster errors and
  sensor noise of the plants stay on;
* **model mismatch** around each plant's defaults (mass, inertia, added mass, damping, CG/CB offsets);
* **sensor noise** (position and attitude standard deviations, the same on both robots);
* **a thruster fault** with probability ``fault_probability``: stuck off, weakened (×0.2–0.7) or stuck on
  (0.2–0.6 of full thrust) on a random thruster from a random time in [10 %, 70 %] of the mission, on both robots.
  Which thruster (``fault_match``): ``index`` — thruster ⌊u·m⌋ on each robot (the same index; not the same
  difficulty: thruster 7 is one of ATMOS's +y thrusters but one of the BlueROV2's vertical ones); ``authority`` —
  thruster ⌊u·m_sp⌋ in space and, underwater, the thruster whose loss leaves the closest share of the inscribed
  force and torque envelope radii (:func:`authority_losses`; ties split by the same u), so that both robots lose
  about the same share of their control authority; ``alpha`` — the underwater fault (thruster, and for a weakened
  fault its factor if needed) whose α under the fault, relative to the healthy α along the plan from the fault's
  start on, is closest to the space robot's (:mod:`~spaceval.campaign.fault_match`; needs the campaign's plan:
  :meth:`CampaignOptions.with_plan`). With the plan, every faulted run records both robots' α ratios, whatever
  the match.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from spaceval.campaign.fault_match import FaultAlphas, FaultMatch
from spaceval.conventions import WRENCH_AXES
from spaceval.errors import SpacevalError
from spaceval.mission import Mission
from spaceval.platforms.loader import Platform
from spaceval.sim.config import (
    MismatchConfig,
    SensorConfig,
    ThrusterFaultConfig,
    WrenchProfileConfig,
)
from spaceval.sim.cubesat_basilisk import CUBESAT_THRUSTERS
from spaceval.sim.registry import plant_entry
from spaceval.sim.sizing import ATMOS_THRUSTERS, BLUEROV_THRUSTERS

PROFILES = ("constant", "drift", "gusts", "switching")
FAULT_MATCHES = ("index", "authority", "alpha")
#: how the disturbance scale is drawn: ``uniform`` on [0, max_scale]; ``premise``: the mixture of
#: :func:`premise_scale` (a share on [0, min(1, max_scale)], the rest uniform on [0, max_scale]), weighted
SCALE_DISTRIBUTIONS = ("uniform", "premise")
FAULTS = ("stuck_off", "weakened", "stuck_on")
#: the axes a planar space platform moves in (Fx, Fy, τz); a 3-D one uses all six
PLANAR_AXES = (0, 1, 5)


@dataclass(frozen=True)
class CampaignOptions:
    """What every run of a campaign shares (part of the campaign's manifest: a resume must match it).

    ``max_scale``: disturbance scales ``s ~ U[0, max_scale]`` (×α*·D̄); ``fault_probability``: share of runs
    with a thruster fault; ``profiles``: the time profiles drawn from (uniformly); ``preroll_s``, ``compiled``,
    ``controller_velocity``, ``feedforward``: as for ``spaceval validate``; ``scale_distribution`` and
    ``premise_share``: :func:`draw_scale`; ``fault_match``: the module docstring; ``fault_alphas``: both robots'
    α geometry for the plan (:meth:`with_plan`; derived from the plan, so not part of the manifest).
    """

    seed: int = 0
    max_scale: float = 2.0
    fault_probability: float = 0.3
    profiles: tuple[str, ...] = PROFILES
    preroll_s: float = 5.0
    compiled: bool = True
    controller_velocity: str = "estimate"
    feedforward: bool = True
    fault_match: str = "index"
    #: the controller per run role overriding the mission's (``--controller``; empty: the mission's, else the
    #: built-in NMPC); every worker resolves the entry itself (a file, or a module it can import)
    controllers: dict[str, Any] = dataclasses.field(default_factory=dict)
    scale_distribution: str = "uniform"
    premise_share: float = 0.8
    fault_alphas: FaultAlphas | None = dataclasses.field(default=None, compare=False, repr=False)

    def __post_init__(self) -> None:
        if not (isinstance(self.seed, int) and 0 <= self.seed < 2**32):
            raise SpacevalError(f"the seed must be a whole number in [0, 2^32 − 1], got {self.seed!r}", where="seed")
        if not (math.isfinite(self.max_scale) and 0 <= self.max_scale <= 10):
            raise SpacevalError(f"max_scale must be in [0, 10], got {self.max_scale:g}", where="max_scale")
        if self.fault_match not in FAULT_MATCHES:
            raise SpacevalError(f"fault_match must be one of {', '.join(FAULT_MATCHES)}, got {self.fault_match!r}",
                                where="fault_match")
        if not 0 <= self.fault_probability <= 1:
            raise SpacevalError(f"fault_probability must be in [0, 1], got {self.fault_probability:g}",
                                where="fault_probability")
        bad = [p for p in self.profiles if p not in PROFILES]
        if bad or not self.profiles:
            raise SpacevalError(f"profiles must be a non-empty selection of {', '.join(PROFILES)}, got "
                                f"{', '.join(self.profiles) or 'none'}", where="profiles")
        if not self.preroll_s >= 0:
            raise SpacevalError(f"the pre-roll must be ≥ 0 s, got {self.preroll_s:g}", where="preroll_s")
        if self.scale_distribution not in SCALE_DISTRIBUTIONS:
            raise SpacevalError(f"scale_distribution must be one of {', '.join(SCALE_DISTRIBUTIONS)}, got "
                                f"{self.scale_distribution!r}", where="scale_distribution")
        if not (isinstance(self.premise_share, (int, float)) and 0 <= self.premise_share < 1):
            raise SpacevalError(f"premise_share must be in [0, 1) (the rest of the runs keeps every scale up to "
                                f"max_scale covered), got {self.premise_share!r}", where="premise_share")

    def as_dict(self) -> dict[str, Any]:
        skip = {"controllers", "fault_alphas"}  # controllers: in the manifest's "controllers" (store.identity)
        if self.fault_match == "index":  # the default, left out: manifests written before the option still match
            skip.add("fault_match")
        if self.scale_distribution == "uniform":  # likewise
            skip |= {"scale_distribution", "premise_share"}
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name not in skip}
        d["profiles"] = list(self.profiles)
        return d

    def with_plan(self, prepared: Any, underwater: Platform, space: Platform) -> CampaignOptions:
        """These options with both robots' α geometry for ``prepared``'s plan and mapping (computed once per
        campaign, shipped with the options): needed by ``fault_match = "alpha"``, and with it every faulted run
        records both robots' α ratios."""
        return dataclasses.replace(self, fault_alphas=FaultAlphas.of(prepared, underwater, space))


@dataclass(frozen=True)
class RunSample:
    """The normalised scenario of one run (see the module docstring). Times are fractions of the mission."""

    index: int
    seed: int  # the plants' seed (underwater; the space plant gets seed + 1, as in spaceval validate)
    scale: float
    direction: tuple[float, ...]  # (6,), max |e_j| = 1 over the active axes, 0 elsewhere
    profile: str
    onset: float  # constant and drift start at the mission start; gusts at this fraction
    ramp: float  # drift: fraction of the mission to reach the peak
    gust_period: float
    gust_width: float
    switches: tuple[float, ...]  # (4,) fractions of the mission (inf: unused)
    sensor_position_std_m: float
    sensor_attitude_std_rad: float
    mismatch_uw: dict[str, Any]
    mismatch_sp: dict[str, Any]
    fault: str  # "none" or one of FAULTS
    fault_onset: float
    fault_thruster_u: float  # uniform in [0, 1): picks the thruster (fault_thruster)
    fault_factor: float
    #: p(s)/q(s): the uniform density of the scale over the density it was drawn from (1 for ``uniform``)
    weight: float = 1.0
    #: the fault's match (with the campaign's α geometry; None without a fault or without it)
    matched: FaultMatch | None = None
    fault_match: str = "index"

    def row(self) -> dict[str, Any]:
        """The sample as flat table columns."""
        out: dict[str, Any] = {"index": self.index, "seed": self.seed, "scale": self.scale, "weight": self.weight,
                               "profile": self.profile}
        for j, a in enumerate(WRENCH_AXES):
            out[f"dir_{a}"] = self.direction[j]
        out.update({"onset": self.onset, "ramp": self.ramp, "gust_period": self.gust_period,
                    "gust_width": self.gust_width,
                    "switches": ",".join(f"{s:.4f}" for s in self.switches if math.isfinite(s)),
                    "sensor_position_std_m": self.sensor_position_std_m,
                    "sensor_attitude_std_rad": self.sensor_attitude_std_rad,
                    "fault": self.fault, "fault_onset": self.fault_onset if self.fault != "none" else None,
                    "fault_factor": self.fault_factor if self.fault != "none" else None})
        out.update(self.matched.row() if self.matched is not None else
                   {"fault_match": self.fault_match, "fault_sp_thruster": None, "fault_uw_thruster": None,
                    "fault_uw_factor": None, "fault_sp_alpha_ratio": None, "fault_uw_alpha_ratio": None})
        for side, mm in (("uw", self.mismatch_uw), ("sp", self.mismatch_sp)):
            for k, v in mm.items():
                out[f"mismatch_{side}_{k}"] = list(v) if isinstance(v, tuple) else v
        return out


def interval_ends(phi: Any) -> list[float]:
    """The end points of every time interval in φ [s] (top-level offsets; the adversarial switching times)."""
    out: list[float] = []
    iv = getattr(phi, "interval", None)
    if iv is not None:
        out += [float(iv.lo), float(iv.hi)]
    for name in ("arg", "lhs", "rhs"):
        sub = getattr(phi, name, None)
        if sub is not None:
            out += interval_ends(sub)
    for sub in getattr(phi, "args", ()) or ():
        out += interval_ends(sub)
    return out


def _mismatch(kind: str, rng: np.random.Generator) -> dict[str, Any]:
    """Plant/model mismatch around the plant's defaults (sim/sizing.py), by plant kind."""
    u = rng.uniform
    if kind == "bluerov_water":  # defaults: mass +2 %, added mass ×0.9, damping ×1.2, CB 5 mm forward
        damping = float(u(1.0, 1.3))
        return {"mass_scale": float(u(0.99, 1.03)), "added_mass_scale": float(u(0.85, 1.0)),
                "linear_damping_scale": damping, "quadratic_damping_scale": damping,
                "cb_offset_m": (float(u(0.0, 0.008)), float(u(-0.002, 0.002)), 0.0)}
    if kind == "atmos_floor":  # tanks between empty (16.8 kg) and full (17.8 kg); inertia; CG ±2 mm (D̄_τ = 0.01 N·m)
        return {"mass_scale": float(u(1.0, 17.8 / 16.8)), "inertia_scale": float(u(0.97, 1.08)),
                "cg_offset_m": (float(u(-0.002, 0.002)), float(u(-0.002, 0.002)), 0.0)}
    # the orbital CubeSat (mass, inertia, CG only)
    return {"mass_scale": float(u(0.97, 1.03)), "inertia_scale": float(u(0.95, 1.05)),
            "cg_offset_m": tuple(float(v) for v in u(-0.005, 0.005, 3))}


def premise_scale(u: float, max_scale: float, share: float) -> tuple[float, float]:
    """``(s, weight)`` for the uniform draw ``u`` ∈ [0, 1): s from the mixture ``q = share·U[0, a] + (1 −
    share)·U[0, S]`` (``a = min(1, S)``, ``S = max_scale``) by its inverse distribution function, and ``weight =
    p(s)/q(s)`` with p = U[0, S] (the uniform campaign's density): ``(1/S) / (share/a + (1 − share)/S)`` for s ≤ a,
    ``1/(1 − share)`` above. The uniform part keeps every scale up to S drawn (a defensive mixture: the weights
    stay bounded by 1/(1 − share)); S ≤ 1 gives the uniform itself (weight 1)."""
    S = float(max_scale)
    if S <= 0:
        return 0.0, 1.0
    a = min(1.0, S)
    low = share / a + (1.0 - share) / S  # q on [0, a]
    cut = low * a  # q's mass on [0, a]
    if u < cut:
        return float(u / low), float((1.0 / S) / low)
    return float(min(S, (u - share) * S / (1.0 - share))), float(1.0 / (1.0 - share))


def draw_scale(opts: CampaignOptions, rng: np.random.Generator) -> tuple[float, float]:
    """``(s, weight)``: ``uniform`` — s ~ U[0, max_scale], weight 1 (the draw of campaigns before the option);
    ``premise`` — :func:`premise_scale` of one uniform draw, so the rest of the run's sample is the same as in the
    uniform campaign of the same seed (only s moves, monotonically in the same draw)."""
    if opts.scale_distribution == "uniform":
        return float(rng.uniform(0.0, opts.max_scale)), 1.0
    return premise_scale(float(rng.uniform()), opts.max_scale, opts.premise_share)


def sample_run(opts: CampaignOptions, index: int, mission: Mission, underwater: Platform,
               space: Platform) -> RunSample:
    """The normalised scenario of run ``index`` (see the module docstring); a function of (seed, index) only."""
    ss = np.random.SeedSequence(opts.seed, spawn_key=(index,))
    rng = np.random.default_rng(ss)
    seed = int(ss.generate_state(1, np.uint32)[0]) % (2**32 - 1)  # seed + 1 stays a uint32
    scale, weight = draw_scale(opts, rng)
    axes = PLANAR_AXES if space.planar else tuple(range(6))
    g = rng.standard_normal(len(axes))
    g = g / np.max(np.abs(g))
    direction = [0.0] * 6
    for j, a in enumerate(axes):
        direction[a] = float(g[j])
    profile = str(opts.profiles[int(rng.integers(len(opts.profiles)))])
    onset = float(rng.uniform(0.0, 0.3))
    ramp = float(rng.uniform(0.3, 1.0))
    gust_period = float(rng.uniform(0.1, 0.3))
    gust_width = float(rng.uniform(0.2, 0.6)) * gust_period
    horizon = float(mission.horizon)
    ends = sorted({round(e / horizon, 6) for e in interval_ends(mission.spec) if 0 < e < horizon})
    k = int(rng.integers(1, 5))
    if ends:
        picks = rng.choice(len(ends), size=min(k, len(ends)), replace=False)
        sw = sorted(float(ends[int(p)]) for p in picks)
    else:
        sw = sorted(float(v) for v in rng.uniform(0.1, 0.9, k))
    switches = tuple(sw + [math.inf] * (4 - len(sw)))
    pos_std = float(rng.uniform(0.5e-3, 3e-3))
    att_std = float(math.radians(rng.uniform(0.1, 0.6)))
    mm_uw = _mismatch(plant_entry(underwater).kind, rng)
    mm_sp = _mismatch(plant_entry(space).kind, rng)
    has_fault = bool(rng.uniform() < opts.fault_probability)
    fault = str(FAULTS[int(rng.integers(len(FAULTS)))])
    fault_onset = float(rng.uniform(0.1, 0.7))
    fault_u = float(rng.uniform())
    factor = float(rng.uniform(0.2, 0.7) if fault == "weakened" else rng.uniform(0.2, 0.6))
    if fault == "stuck_off":
        factor = 0.0
    matched = None
    if has_fault and opts.fault_alphas is not None:
        j = (underwater_thruster(fault_u, underwater, space, opts.fault_match) if opts.fault_match != "alpha"
             else -1)
        matched = opts.fault_alphas.match(opts.fault_match, fault, fault_u, factor, fault_onset, j)
    elif has_fault and opts.fault_match == "alpha":
        raise SpacevalError("fault_match 'alpha' needs the campaign's plan: CampaignOptions.with_plan(prepared, "
                            "underwater, space)", where="fault_match")
    return RunSample(index=index, seed=seed, scale=scale, direction=tuple(direction), profile=profile,
                     onset=onset, ramp=ramp, gust_period=gust_period, gust_width=gust_width, switches=switches,
                     sensor_position_std_m=pos_std, sensor_attitude_std_rad=att_std, mismatch_uw=mm_uw,
                     mismatch_sp=mm_sp, fault=fault if has_fault else "none", fault_onset=fault_onset,
                     fault_thruster_u=fault_u, fault_factor=factor, weight=weight, matched=matched,
                     fault_match=opts.fault_match)


def authority_losses(platform: Platform) -> np.ndarray:
    """(m, 2): per thruster, the share of the inscribed force and torque envelope radii
    (:func:`~spaceval.geometry.envelope.compute_envelopes`, cube) that the platform keeps with that thruster off."""
    key = (platform.name, platform.thrusters.count, tuple(np.asarray(platform.thrusters.max, float)))
    hit = _AUTHORITY.get(key)
    if hit is not None:
        return hit
    from spaceval.geometry.envelope import compute_envelopes

    thr = platform.thrusters
    full = compute_envelopes(platform)
    out = np.empty((thr.count, 2))
    for i in range(thr.count):
        lo, hi = np.array(thr.min, float), np.array(thr.max, float)
        lo[i] = hi[i] = 0.0
        e = compute_envelopes(dataclasses.replace(platform, thrusters=dataclasses.replace(thr, min=lo, max=hi)))
        out[i] = (e.force.radius / full.force.radius, e.torque.radius / full.torque.radius)
    _AUTHORITY[key] = out
    return out


_AUTHORITY: dict[tuple[Any, ...], np.ndarray] = {}


def underwater_thruster(u: float, platform: Platform, space: Platform | None, match: str) -> int:
    """The underwater thruster of the ``index`` or ``authority`` match for the uniform draw ``u``."""
    m = platform.thrusters.count
    if match == "index":
        return min(int(u * m), m - 1)
    if space is None:
        raise ValueError("fault_match 'authority' needs the space platform")
    target = authority_losses(space)[min(int(u * space.thrusters.count), space.thrusters.count - 1)]
    dist = np.abs(authority_losses(platform) - target).sum(axis=1)
    ties = np.flatnonzero(dist <= dist.min() + 1e-9)
    return int(ties[min(int(u * ties.size), ties.size - 1)])


def fault_thruster(sample: RunSample, platform: Platform, role: str = "space", space: Platform | None = None,
                   match: str = "index") -> int:
    """The faulty thruster's index on ``platform`` (the robot of ``role``): ⌊u·m⌋, or underwater with ``match`` =
    ``authority`` the thruster whose loss is closest to the space thruster's, with ``alpha`` the sample's α match
    (see the module docstring; ``space``: the space platform)."""
    u = sample.fault_thruster_u
    m = platform.thrusters.count
    if role == "space":
        return min(int(u * m), m - 1)
    if match == "alpha":
        if sample.matched is None:
            raise SpacevalError("fault_match 'alpha' needs the campaign's plan: CampaignOptions.with_plan",
                                where="fault_match")
        return sample.matched.underwater_thruster
    return underwater_thruster(u, platform, space, match)


def plant_options(sample: RunSample, role: str, platform: Platform, alpha: float, duration_s: float,
                  preroll_s: float, space: Platform | None = None, fault_match: str = "index"
                  ) -> tuple[dict[str, Any], WrenchProfileConfig]:
    """The plant options of one robot (``role`` ``underwater`` or ``space``) for the scenario factories, and the
    added wrench profile to put into its plant configuration. ``duration_s``: that robot's mission length [s]
    (the mission clock starts after ``preroll_s``); ``space``, ``fault_match``: see :func:`fault_thruster`."""
    kind = plant_entry(platform).kind
    mm = sample.mismatch_uw if role == "underwater" else sample.mismatch_sp
    default_thr = {"bluerov_water": BLUEROV_THRUSTERS, "cubesat_basilisk": CUBESAT_THRUSTERS}.get(kind, ATMOS_THRUSTERS)
    fault = ThrusterFaultConfig()
    if sample.fault != "none":
        factor = sample.fault_factor
        if role == "underwater" and fault_match == "alpha" and sample.matched is not None:
            factor = sample.matched.underwater_factor  # solved for a weakened fault if no thruster matched
        fault = ThrusterFaultConfig(kind=sample.fault,
                                    thruster=fault_thruster(sample, platform, role, space, fault_match),
                                    t_start_s=preroll_s + sample.fault_onset * duration_s,
                                    factor=factor)
    opts: dict[str, Any] = {
        "mismatch": MismatchConfig(**mm),
        "sensor": SensorConfig(position_std_m=sample.sensor_position_std_m,
                               attitude_std_rad=sample.sensor_attitude_std_rad),
    }
    opts["thrusters"] = dataclasses.replace(default_thr, fault=fault)  # the plant's default lag and gain spread
    amp = tuple(float(sample.scale * alpha * platform.D_bar[j] * sample.direction[j]) for j in range(6))

    def at(frac: float) -> float:
        return preroll_s + frac * duration_s if math.isfinite(frac) else math.inf

    if sample.profile == "constant":
        wrench = WrenchProfileConfig(profile="constant", amplitude=amp, start_s=0.0)
    elif sample.profile == "drift":
        wrench = WrenchProfileConfig(profile="drift", amplitude=amp, start_s=preroll_s,
                                     ramp_s=sample.ramp * duration_s)
    elif sample.profile == "gusts":
        wrench = WrenchProfileConfig(profile="gusts", amplitude=amp, start_s=at(sample.onset),
                                     period_s=sample.gust_period * duration_s,
                                     width_s=sample.gust_width * duration_s)
    else:
        wrench = WrenchProfileConfig(profile="switching", amplitude=amp, start_s=0.0,
                                     switch_times_s=tuple(at(s) for s in sample.switches))
    return opts, wrench
