"""Plant and run configuration: small frozen dataclasses (picklable, plain data), loadable from YAML.

A :class:`PlantConfig` describes one truth simulator completely: which plant (``atmos_floor`` or
``bluerov_water``), which platform data file, the simulation rate and every way in which the plant
*differs* from the controllers' nominal model (parameter mismatch, thruster gains and lag, floor field,
water current, tether, sensor noise). :func:`make_plant` builds the plant from it, so a Monte Carlo
campaign ships configs (not plants, which hold compiled CasADi functions) to its workers.

Randomness
----------
Everything random derives from one integer seed through :class:`numpy.random.SeedSequence`:

* the **environment** realisation (floor bumps, current phases, thruster gains) uses
  ``environment_seed`` if it is set, else the run seed given to ``Plant.reset(x0, seed)``;
* the **sensor noise** always uses the run seed (``reset``'s, or ``PlantConfig.seed`` if ``None``).

So a fixed ``environment_seed`` keeps one floor / one current for a set of noise realisations, and
leaving it unset makes each run seed a new environment as well.

YAML (every field optional except ``kind``; units as in the dataclasses)::

    plant:
      kind: bluerov_water            # or atmos_floor, or cubesat_basilisk (no floor/current/tether; see
                                     # spaceval.sim.cubesat_basilisk: space_disturbance, mass/inertia/CG mismatch)
      platform: bluerov2_heavy       # shipped name or path (default per kind)
      sim_rate_hz: 100
      seed: 7
      environment_seed: 3
      disturbance: {scale: 1.0, alpha: 1.31}    # sizes field / current from S·α·D̄ (see builders)
      mismatch: {mass_scale: 1.02, cb_offset: [0.005, 0, 0], linear_damping_scale: 1.2, ...}
      thrusters: {lag_tau_s: 0.05, gain_std: 0.02}
      sensor: {position_std_m: 0.001, attitude_std_rad: 0.0035, ...}
      floor: {peak_force_n: 0.84, n_bumps: 8, length_scale_m: 0.6}
      current: {velocity_w: [0.2, 0, 0], variation: 0.15, periods_s: [40, 90]}
      tether: {enabled: true, anchor_w: [-1, 0, 1], ...}
    rates: {sim_hz: 100, control_hz: 20, estimator_hz: 50}
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

from spaceval.errors import SpacevalError
from spaceval.yamlio import Fields, load_yaml

PLANT_KINDS = ("atmos_floor", "bluerov_water")
DEFAULT_PLATFORM = {"atmos_floor": "atmos", "bluerov_water": "bluerov2_heavy"}

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class MismatchConfig:
    """Plant parameters relative to the platform's nominal ones (the controllers' model).

    Scales multiply the nominal value (1 = no mismatch). ``mass_scale`` also scales the weight W = m g;
    ``buoyancy_scale`` scales B. ``cg_offset_m`` / ``cb_offset_m`` [m, body FLU] are *added* to the
    nominal r_g / r_b (underwater); for ATMOS ``cg_offset_m`` moves the true CG relative to the thruster
    layout (changes the thrusters' lever arms). Damping and added-mass scales act on all six entries.
    """

    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    added_mass_scale: float = 1.0
    linear_damping_scale: float = 1.0
    quadratic_damping_scale: float = 1.0
    buoyancy_scale: float = 1.0
    cg_offset_m: Vec3 = (0.0, 0.0, 0.0)
    cb_offset_m: Vec3 = (0.0, 0.0, 0.0)

    @property
    def is_nominal(self) -> bool:
        """True if the plant parameters equal the nominal ones exactly."""
        return self == MismatchConfig()


@dataclass(frozen=True)
class ThrusterConfig:
    """Actuator imperfections between the allocated and the delivered thruster forces.

    ``lag_tau_s``: first-order lag time constant of every thruster [s] (0 = none), discretised exactly
    per simulation step. ``gain_std``: std of a per-thruster multiplicative thrust gain drawn once per
    environment (``1 + gain_std·N(0, 1)``, clipped to [0.5, 1.5]); 0 = ideal thrusters.
    """

    lag_tau_s: float = 0.0
    gain_std: float = 0.0


@dataclass(frozen=True)
class SensorConfig:
    """Motion-capture-like pose sensor with derived velocities (see :mod:`spaceval.sim.sensors`).

    ``enabled=False`` returns the true state (perfect measurement). Otherwise poses are sampled at
    ``rate_hz`` with Gaussian position noise ``position_std_m`` [m, world, per axis] and attitude noise
    ``attitude_std_rad`` [rad, small body-frame rotation per axis; only yaw for planar plants], and the
    twist is derived from the noisy poses by a finite difference over ``velocity_window_s`` followed by a
    first-order low-pass with time constant ``lowpass_tau_s`` [s] (0 = none).
    """

    enabled: bool = True
    rate_hz: float = 100.0
    position_std_m: float = 1e-3
    attitude_std_rad: float = math.radians(0.2)
    velocity_window_s: float = 0.04
    lowpass_tau_s: float = 0.05


@dataclass(frozen=True)
class FloorFieldConfig:
    """Floor imperfections of the ATMOS air-bearing floor: a smooth, seeded, world-frame force field.

    The field is ``F(p) = −∇h(p)`` of a virtual height map ``h`` made of ``n_bumps`` Gaussian bumps of
    width ``length_scale_m`` [m] with random centres over ``extent_m`` ((x_min, x_max), (y_min, y_max)) [m]
    and random signs, scaled so that ``max |F|`` over the extent equals ``peak_force_n`` [N]
    (0 disables the field). ``tilt_fraction`` adds a constant force (a floor tilt) of that fraction of the
    peak in a random direction before scaling (0 = zero-mean-ish field).
    """

    peak_force_n: float = 0.0
    n_bumps: int = 8
    length_scale_m: float = 0.6
    extent_m: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 5.0), (-1.0, 1.0))
    tilt_fraction: float = 0.0


@dataclass(frozen=True)
class CurrentConfig:
    """Water current: constant world-frame velocity plus a slow, seeded variation.

    ``v_c(t) = velocity_w + Σ_k a_k e_k sin(2π t / T_k + φ_k)`` with ``n_modes`` modes, periods ``T_k``
    drawn log-uniformly in ``periods_s`` [s], horizontal random unit directions ``e_k``, random phases and
    amplitudes summing to ``variation·|velocity_w|`` (so ``|v_c| ≤ (1 + variation)|velocity_w|``).
    """

    velocity_w: Vec3 = (0.0, 0.0, 0.0)
    variation: float = 0.0
    n_modes: int = 3
    periods_s: tuple[float, float] = (30.0, 120.0)


@dataclass(frozen=True)
class TetherConfig:
    """Lumped tether model (see :class:`spaceval.sim.disturbances.Tether`).

    ``anchor_w`` [m, world]: where the tether leaves the water / is fixed; ``attach_b`` [m, body FLU]: the
    attachment point on the vehicle (forces there also give a torque). ``drag_coeff`` [N·s²/m³]: quadratic
    drag per metre of paid-out tether (½ ρ C_d d / 3 for a tether whose velocity grows linearly from the
    anchor to the vehicle: ½·1000·1.2·7.6 mm / 3 ≈ 1.5); ``pull_n_per_m`` [N/m]: pull toward the anchor per
    metre paid out beyond ``slack_m`` [m].
    """

    enabled: bool = False
    anchor_w: Vec3 = (-1.0, 0.0, 1.0)
    attach_b: Vec3 = (-0.2, 0.0, 0.05)
    drag_coeff: float = 1.5
    pull_n_per_m: float = 0.3
    slack_m: float = 3.0


@dataclass(frozen=True)
class PlantConfig:
    """Everything a plant needs; build it with :func:`make_plant`. Plain data, picklable."""

    kind: str
    platform: str = ""
    sim_rate_hz: float = 100.0
    seed: int = 0
    environment_seed: int | None = None
    mismatch: MismatchConfig = field(default_factory=MismatchConfig)
    thrusters: ThrusterConfig = field(default_factory=ThrusterConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    floor: FloorFieldConfig = field(default_factory=FloorFieldConfig)
    current: CurrentConfig = field(default_factory=CurrentConfig)
    tether: TetherConfig = field(default_factory=TetherConfig)
    notes: tuple[tuple[str, Any], ...] = ()  # provenance, e.g. (("disturbance_scale", 1.0), ("alpha", 1.31))

    def __post_init__(self) -> None:
        if self.kind not in PLANT_KINDS:
            raise SpacevalError(f"unknown plant kind '{self.kind}' (expected one of: {', '.join(PLANT_KINDS)})")
        if not self.platform:
            object.__setattr__(self, "platform", DEFAULT_PLATFORM[self.kind])
        if not self.sim_rate_hz >= 100.0:
            raise SpacevalError(f"sim_rate_hz must be at least 100 Hz, got {self.sim_rate_hz:g}")
        if self.sensor.enabled and not _is_multiple(self.sim_rate_hz, self.sensor.rate_hz):
            raise SpacevalError(
                f"sensor rate {self.sensor.rate_hz:g} Hz must divide the simulation rate {self.sim_rate_hz:g} Hz")
        if self.thrusters.lag_tau_s < 0 or self.thrusters.gain_std < 0:
            raise SpacevalError("thruster lag_tau_s and gain_std must be non-negative")

    @property
    def dt(self) -> float:
        """Simulation step [s]."""
        return 1.0 / self.sim_rate_hz

    def with_seed(self, seed: int, environment_seed: int | None = None) -> PlantConfig:
        """A copy with another run seed (and optionally environment seed)."""
        return replace(self, seed=int(seed), environment_seed=environment_seed)

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly nested dict (for run metadata)."""
        d = asdict(self)
        d["notes"] = dict(self.notes)
        return d


@dataclass(frozen=True)
class RunRates:
    """Rates of the closed loop [Hz]: simulation, controller, estimators, logging (``None`` = sim rate).

    Every rate must divide ``sim_hz`` (each event falls on a simulation tick); controller and estimator
    rates need not divide each other (20 Hz and 50 Hz on a 100 Hz simulation is the default).
    """

    sim_hz: float = 100.0
    control_hz: float = 20.0
    estimator_hz: float = 50.0
    log_hz: float | None = None

    def __post_init__(self) -> None:
        if not self.sim_hz >= 100.0:
            raise SpacevalError(f"simulation rate must be at least 100 Hz, got {self.sim_hz:g}")
        for name in ("control_hz", "estimator_hz", "log_hz"):
            r = getattr(self, name)
            if r is None:
                continue
            if not r > 0:
                raise SpacevalError(f"rate {name} must be positive, got {r:g}")
            if not _is_multiple(self.sim_hz, r):
                raise SpacevalError(
                    f"rate {name} = {r:g} Hz must divide the simulation rate {self.sim_hz:g} Hz "
                    f"(sim_hz / {name} = {self.sim_hz / r:g} is not an integer)")

    def divisor(self, rate: float | None) -> int:
        """Simulation ticks per period of ``rate`` (``None``: 1)."""
        return 1 if rate is None else round(self.sim_hz / rate)

    @property
    def ticks(self) -> dict[str, int]:
        """Simulation ticks per period for ``control``, ``estimator`` and ``log``."""
        return {"control": self.divisor(self.control_hz), "estimator": self.divisor(self.estimator_hz),
                "log": self.divisor(self.log_hz)}


def _is_multiple(big: float, small: float) -> bool:
    if not small > 0:
        return False
    ratio = big / small
    return abs(ratio - round(ratio)) <= 1e-9 * max(1.0, ratio) and round(ratio) >= 1


# --- YAML ------------------------------------------------------------------------------------------


def _vec3(f: Fields, key: str, default: Vec3) -> Vec3:
    v = f.vector(key, 3, list(default))
    return (float(v[0]), float(v[1]), float(v[2]))


def _pair(f: Fields, key: str, default: tuple[float, float]) -> tuple[float, float]:
    v = f.vector(key, 2, list(default))
    if v[0] > v[1]:
        raise f.error(key, f"expected [low, high] with low <= high, got {v}")
    return (float(v[0]), float(v[1]))


def _int(f: Fields, key: str, default: int | None, minimum: int | None = None) -> int | None:
    raw = f.raw(key, default)
    if raw is default:
        return default
    if isinstance(raw, bool) or not isinstance(raw, int):
        raise f.error(key, f"expected an integer, got {raw!r}")
    if minimum is not None and raw < minimum:
        raise f.error(key, f"must be at least {minimum}, got {raw}")
    return int(raw)


def _mismatch(f: Fields) -> MismatchConfig:
    d = MismatchConfig()
    f.reject_unknown(set(d.__dataclass_fields__))
    kw: dict[str, Any] = {}
    for k in ("mass_scale", "inertia_scale", "added_mass_scale", "linear_damping_scale",
              "quadratic_damping_scale", "buoyancy_scale"):
        kw[k] = f.number(k, getattr(d, k), positive=True)
    kw["cg_offset_m"] = _vec3(f, "cg_offset_m", d.cg_offset_m)
    kw["cb_offset_m"] = _vec3(f, "cb_offset_m", d.cb_offset_m)
    return MismatchConfig(**kw)


def _thrusters(f: Fields) -> ThrusterConfig:
    d = ThrusterConfig()
    f.reject_unknown(set(d.__dataclass_fields__))
    return ThrusterConfig(lag_tau_s=f.number("lag_tau_s", d.lag_tau_s, nonneg=True),
                          gain_std=f.number("gain_std", d.gain_std, nonneg=True))


def _sensor(f: Fields) -> SensorConfig:
    d = SensorConfig()
    f.reject_unknown(set(d.__dataclass_fields__))
    return SensorConfig(
        enabled=f.boolean("enabled", d.enabled),
        rate_hz=f.number("rate_hz", d.rate_hz, positive=True),
        position_std_m=f.number("position_std_m", d.position_std_m, nonneg=True),
        attitude_std_rad=f.number("attitude_std_rad", d.attitude_std_rad, nonneg=True),
        velocity_window_s=f.number("velocity_window_s", d.velocity_window_s, nonneg=True),
        lowpass_tau_s=f.number("lowpass_tau_s", d.lowpass_tau_s, nonneg=True),
    )


def _floor(f: Fields) -> FloorFieldConfig:
    d = FloorFieldConfig()
    f.reject_unknown(set(d.__dataclass_fields__))
    ext = d.extent_m
    if f.has("extent_m"):
        raw = f.raw("extent_m")
        if not (isinstance(raw, list) and len(raw) == 2):
            raise f.error("extent_m", "expected [[x_min, x_max], [y_min, y_max]]")
        ext = (_pair_list(f, raw, 0), _pair_list(f, raw, 1))
    return FloorFieldConfig(
        peak_force_n=f.number("peak_force_n", d.peak_force_n, nonneg=True),
        n_bumps=_int(f, "n_bumps", d.n_bumps, minimum=1),
        length_scale_m=f.number("length_scale_m", d.length_scale_m, positive=True),
        extent_m=ext,
        tilt_fraction=f.number("tilt_fraction", d.tilt_fraction, nonneg=True),
    )


def _pair_list(f: Fields, raw: list, i: int) -> tuple[float, float]:
    item = raw[i]
    if not (isinstance(item, list) and len(item) == 2):
        raise f.error(("extent_m", i), "expected [low, high]")
    try:
        lo, hi = float(item[0]), float(item[1])
    except (TypeError, ValueError):
        raise f.error(("extent_m", i), "expected two numbers") from None
    if lo >= hi:
        raise f.error(("extent_m", i), f"expected low < high, got [{lo:g}, {hi:g}]")
    return (lo, hi)


def _current(f: Fields) -> CurrentConfig:
    d = CurrentConfig()
    f.reject_unknown(set(d.__dataclass_fields__))
    return CurrentConfig(
        velocity_w=_vec3(f, "velocity_w", d.velocity_w),
        variation=f.number("variation", d.variation, nonneg=True),
        n_modes=_int(f, "n_modes", d.n_modes, minimum=1),
        periods_s=_pair(f, "periods_s", d.periods_s),
    )


def _tether(f: Fields) -> TetherConfig:
    d = TetherConfig()
    f.reject_unknown(set(d.__dataclass_fields__))
    return TetherConfig(
        enabled=f.boolean("enabled", True),
        anchor_w=_vec3(f, "anchor_w", d.anchor_w),
        attach_b=_vec3(f, "attach_b", d.attach_b),
        drag_coeff=f.number("drag_coeff", d.drag_coeff, nonneg=True),
        pull_n_per_m=f.number("pull_n_per_m", d.pull_n_per_m, nonneg=True),
        slack_m=f.number("slack_m", d.slack_m, nonneg=True),
    )


def plant_config_from_fields(f: Fields) -> PlantConfig:
    """Validate a ``plant:`` mapping (see the module docstring); errors name file, line and field.

    With ``disturbance: {scale: S, alpha: α}`` the floor peak / current speed are sized by
    :func:`disturbance_plant_config` and the explicit sections override the rest.
    """
    if f.raw("kind", None) == "cubesat_basilisk":
        return _basilisk_config_from_fields(f)
    f.reject_unknown({"kind", "platform", "sim_rate_hz", "seed", "environment_seed", "disturbance",
                      "mismatch", "thrusters", "sensor", "floor", "current", "tether"})
    kind = f.string("kind")
    if kind not in PLANT_KINDS:
        raise f.error("kind", f"unknown plant kind '{kind}' (expected one of: "
                              f"{', '.join((*PLANT_KINDS, 'cubesat_basilisk'))})")
    platform = f.string("platform", DEFAULT_PLATFORM[kind])
    seed = _int(f, "seed", 0)
    env_seed = _int(f, "environment_seed", None)
    rate = f.number("sim_rate_hz", 100.0, positive=True)
    if rate < 100.0:
        raise f.error("sim_rate_hz", f"must be at least 100 Hz, got {rate:g}")
    if f.has("disturbance"):
        ds = f.sub("disturbance")
        ds.reject_unknown({"scale", "alpha"})
        try:
            base = disturbance_plant_config(platform, alpha=ds.number("alpha", positive=True),
                                            scale=ds.number("scale", 1.0, nonneg=True), seed=seed, kind=kind)
        except SpacevalError as exc:
            raise f.error("disturbance", exc.message) from None
    else:
        base = PlantConfig(kind=kind, platform=platform)
    kw: dict[str, Any] = {"sim_rate_hz": rate, "seed": seed, "environment_seed": env_seed}
    parsers = {"mismatch": _mismatch, "thrusters": _thrusters, "sensor": _sensor, "floor": _floor,
               "current": _current, "tether": _tether}
    for key, parse in parsers.items():
        if f.has(key):
            kw[key] = parse(f.sub(key))
    try:
        return replace(base, **kw)
    except SpacevalError as exc:
        raise f.error((), exc.message) from None


def _basilisk_config_from_fields(f: Fields) -> Any:
    """``plant: {kind: cubesat_basilisk, ...}``: the Basilisk CubeSat plant
    (:class:`~spaceval.sim.cubesat_basilisk.BasiliskPlantConfig`). Same keys as the other plants, except
    ``floor``/``current``/``tether``; ``space_disturbance: {force_peak_n: [3], torque_peak_nm: [3], n_modes,
    periods_s: [lo, hi], bias_fraction}`` sets the external disturbance explicitly."""
    from spaceval.sim.cubesat_basilisk import (
        BasiliskPlantConfig,
        SpaceDisturbanceConfig,
        basilisk_plant_config,
    )

    f.reject_unknown({"kind", "platform", "sim_rate_hz", "seed", "environment_seed", "disturbance",
                      "space_disturbance", "mismatch", "thrusters", "sensor"})
    platform = f.string("platform", "cubesat")
    seed = _int(f, "seed", 0)
    kw: dict[str, Any] = {"sim_rate_hz": f.number("sim_rate_hz", 100.0, positive=True), "seed": seed,
                          "environment_seed": _int(f, "environment_seed", None)}
    try:
        if f.has("disturbance"):
            ds = f.sub("disturbance")
            ds.reject_unknown({"scale", "alpha"})
            base = basilisk_plant_config(platform, alpha=ds.number("alpha", positive=True),
                                         scale=ds.number("scale", 1.0, nonneg=True), seed=seed)
        else:
            base = BasiliskPlantConfig(platform=platform)
        if f.has("space_disturbance"):
            sd = f.sub("space_disturbance")
            d = SpaceDisturbanceConfig()
            sd.reject_unknown(set(d.__dataclass_fields__))
            kw["disturbance"] = SpaceDisturbanceConfig(
                force_peak_n=_vec3(sd, "force_peak_n", d.force_peak_n),
                torque_peak_nm=_vec3(sd, "torque_peak_nm", d.torque_peak_nm),
                n_modes=_int(sd, "n_modes", d.n_modes, minimum=1), periods_s=_pair(sd, "periods_s", d.periods_s),
                bias_fraction=sd.number("bias_fraction", d.bias_fraction, nonneg=True))
        for key, parse in {"mismatch": _mismatch, "thrusters": _thrusters, "sensor": _sensor}.items():
            if f.has(key):
                kw[key] = parse(f.sub(key))
        return replace(base, **kw)
    except SpacevalError as exc:
        if exc.where:
            raise
        raise f.error((), exc.message) from None


def run_rates_from_fields(f: Fields) -> RunRates:
    """Validate a ``rates:`` mapping into :class:`RunRates`."""
    f.reject_unknown({"sim_hz", "control_hz", "estimator_hz", "log_hz"})
    d = RunRates()
    log = f.number("log_hz", None, positive=True) if f.has("log_hz") else None
    try:
        return RunRates(sim_hz=f.number("sim_hz", d.sim_hz, positive=True),
                        control_hz=f.number("control_hz", d.control_hz, positive=True),
                        estimator_hz=f.number("estimator_hz", d.estimator_hz, positive=True), log_hz=log)
    except SpacevalError as exc:
        raise f.error((), exc.message) from None


def load_plant_config(path: str | Path, key: str | None = "plant") -> PlantConfig:
    """Read a plant configuration from a YAML file (under ``key``; ``None``: the whole document)."""
    doc = load_yaml(path)
    f = Fields(doc)
    return plant_config_from_fields(f.sub(key) if key else f)



# --- builders: disturbance magnitudes from S·α·D̄ ----------------------------------------------------

#: Default plant/model mismatch of the ATMOS plant: full tanks (17.8 kg vs the planner's 16.8 kg),
#: inertia +5 %; valves with a 10 ms lag and 3 % thrust spread.
ATMOS_MISMATCH = MismatchConfig(mass_scale=17.8 / 16.8, inertia_scale=1.05)
ATMOS_THRUSTERS = ThrusterConfig(lag_tau_s=0.01, gain_std=0.03)
#: Default mismatch of the BlueROV2 plant (brief / paper §VII: CB/CG mismatch drives τ_y): CB 5 mm
#: forward, damping ×1.2, added mass ×0.9, mass +2 %; T200 spin-up lag 50 ms, 2 % thrust spread.
BLUEROV_MISMATCH = MismatchConfig(mass_scale=1.02, added_mass_scale=0.9, linear_damping_scale=1.2,
                                  quadratic_damping_scale=1.2, cb_offset_m=(0.005, 0.0, 0.0))
BLUEROV_THRUSTERS = ThrusterConfig(lag_tau_s=0.05, gain_std=0.02)


def plant_kind(platform: Any) -> str:
    """The truth plant that simulates ``platform``; raises :class:`SpacevalError` if there is none."""
    return _kind_of(platform)


def _kind_of(platform: Any) -> str:
    if platform.hydro is not None:
        return "bluerov_water"
    if platform.planar:
        return "atmos_floor"
    if getattr(platform, "orbit", None) is not None:
        return "cubesat_basilisk"  # spaceval.sim.cubesat_basilisk (its own config class)
    raise SpacevalError(f"no truth plant for platform '{platform.name}': a 3-D space platform needs an orbit "
                        "block for the Basilisk CubeSat plant (or run the underwater side alone with "
                        "--no-space-run)")


def box_extent_along(d_bar: Any, direction: Any) -> float:
    """Largest s with ``s·e`` inside the box ``[−D̄, D̄]`` (e a unit vector; D̄ per axis) [same unit as D̄]."""
    import numpy as np

    e = np.asarray(direction, float)
    e = e / np.linalg.norm(e)
    b = np.asarray(d_bar, float)
    nz = np.abs(e) > 1e-12
    return float(np.min(b[nz] / np.abs(e[nz])))


def disturbance_plant_config(
    platform: Any,
    alpha: float,
    d_bar: Any = None,
    scale: float = 1.0,
    seed: int = 0,
    kind: str | None = None,
    *,
    current_direction_w: Vec3 = (1.0, 0.0, 0.0),
    heading_rad: float = 0.0,
    variation: float = 0.1,
    mismatch: MismatchConfig | None = None,
    thrusters: ThrusterConfig | None = None,
    sensor: SensorConfig | None = None,
    tether: TetherConfig | None = None,
    sim_rate_hz: float = 100.0,
    environment_seed: int | None = None,
) -> PlantConfig:
    """A plant configuration whose *external* disturbance peaks at ``S·α·D̄`` (``S = scale``).

    * ATMOS (planar space platform): the floor field's peak force ``max |F|`` over the floor equals
      ``S·α·min(D̄_Fx, D̄_Fy)`` [N] (a horizontal vector of that length fits the box in every direction).
    * BlueROV2 (underwater platform): a current along ``current_direction_w`` (horizontal, world) whose
      *peak* speed ``s*`` gives, on the plant's (mismatched) damping, a steady drag on the vehicle at rest
      with heading ``heading_rad`` equal to ``S·α·D̄_along`` along the current, with ``D̄_along`` the extent
      of the force box along that direction (``D̄_Fx`` for a current along x). The damping balance is solved
      for ``s*`` (:func:`~spaceval.sim.disturbances.current_speed_for_drag`); the mean current is
      ``s*/(1 + variation)`` and the slow variation stays within ``s*``.
    * CubeSat (3-D space platform with an orbit): a Basilisk plant whose external force (Hill frame) and torque
      (body) peak per axis at ``S·α·D̄`` (returns a
      :class:`~spaceval.sim.cubesat_basilisk.BasiliskPlantConfig`, see
      :func:`~spaceval.sim.cubesat_basilisk.basilisk_plant_config`).

    Model mismatch, actuator errors, tether and sensor noise come *on top* (defaults: :data:`ATMOS_MISMATCH`
    … :data:`BLUEROV_THRUSTERS`; the tether is on by default for the BlueROV): the EKFs see all of it,
    which is what a real validation run faces. ``d_bar`` defaults to the platform's D̄ (6,).
    """
    import numpy as np

    from spaceval.platforms.loader import Platform, load_platform

    p = platform if isinstance(platform, Platform) else load_platform(platform)
    pname = platform if isinstance(platform, str) else (p.file or p.name)
    kind = kind or _kind_of(p)
    if kind == "cubesat_basilisk":
        from spaceval.sim.cubesat_basilisk import basilisk_plant_config

        return basilisk_plant_config(platform, alpha, d_bar, scale, seed, mismatch=mismatch, thrusters=thrusters,
                                     sensor=sensor, sim_rate_hz=sim_rate_hz, environment_seed=environment_seed)
    if kind not in PLANT_KINDS:
        raise SpacevalError(f"unknown plant kind '{kind}'")
    if not alpha > 0 or scale < 0:
        raise SpacevalError(f"need alpha > 0 and scale >= 0, got alpha={alpha:g}, scale={scale:g}")
    D = np.asarray(p.D_bar if d_bar is None else d_bar, float).reshape(6)
    notes: list[tuple[str, Any]] = [("disturbance_scale", float(scale)), ("alpha", float(alpha)),
                                    ("d_bar", tuple(float(v) for v in D))]
    common = {"kind": kind, "platform": str(pname), "sim_rate_hz": sim_rate_hz, "seed": int(seed),
              "environment_seed": environment_seed}
    if kind == "atmos_floor":
        peak = scale * alpha * float(min(D[0], D[1]))
        notes.append(("floor_peak_force_n", peak))
        return PlantConfig(
            **common, mismatch=mismatch or ATMOS_MISMATCH, thrusters=thrusters or ATMOS_THRUSTERS,
            sensor=sensor or SensorConfig(), floor=FloorFieldConfig(peak_force_n=peak),
            tether=tether or TetherConfig(enabled=False), notes=tuple(notes))
    from spaceval.sim.bluerov_water import true_params
    from spaceval.sim.disturbances import current_speed_for_drag

    if p.hydro is None:
        raise SpacevalError(f"platform '{p.name}' has no hydrodynamic block (not an underwater platform)")
    mm = mismatch or BLUEROV_MISMATCH
    _, hydro = true_params(p.rigid_body, p.hydro, mm)
    e_w = np.asarray(current_direction_w, float)
    if abs(e_w[2]) > 1e-12 or np.linalg.norm(e_w) == 0:
        raise SpacevalError("current_direction_w must be a non-zero horizontal vector")
    e_w = e_w / np.linalg.norm(e_w)
    target = scale * alpha * box_extent_along(D[:3], e_w)
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    e_b = np.array([c * e_w[0] + s * e_w[1], -s * e_w[0] + c * e_w[1], 0.0])  # R_z(ψ)ᵀ e_W
    s_peak = current_speed_for_drag(hydro, target, e_b)
    mean = s_peak / (1.0 + variation)
    notes += [("current_target_drag_n", target), ("current_peak_speed_mps", s_peak),
              ("current_mean_speed_mps", mean), ("current_heading_rad", float(heading_rad))]
    cur = CurrentConfig(velocity_w=tuple(float(v) for v in mean * e_w), variation=float(variation))
    return PlantConfig(
        **common, mismatch=mm, thrusters=thrusters or BLUEROV_THRUSTERS, sensor=sensor or SensorConfig(),
        current=cur, tether=tether or TetherConfig(enabled=True), notes=tuple(notes))
