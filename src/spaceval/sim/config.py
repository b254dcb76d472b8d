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

Validation: every dataclass checks its own fields in ``__post_init__`` (raising :class:`SpacevalError` whose
``where`` names the field), so a configuration built in Python and one read from YAML pass the same checks.
:func:`config_from_fields` reads any of these dataclasses from a YAML mapping, driven by the dataclass's fields
and their types; errors then name file, line and field. The disturbance sizing (``disturbance:`` below) and the
plant registry live in :mod:`spaceval.sim.sizing` and :mod:`spaceval.sim.registry`.

YAML (every field optional except ``kind``; units as in the dataclasses; a section overrides only the fields
it names, of the defaults or of the sized configuration when ``disturbance:`` is given)::

    plant:
      kind: bluerov_water            # or atmos_floor, or cubesat_basilisk (no floor/current/tether; see
                                     # spaceval.sim.cubesat_basilisk: space_disturbance, mass/inertia/CG mismatch)
      platform: bluerov2_heavy       # shipped name or path (default per kind)
      sim_rate_hz: 100
      seed: 7
      environment_seed: 3
      disturbance: {scale: 1.0, alpha: 1.31}    # sizes field / current from S·α·D̄ (see builders)
      mismatch: {mass_scale: 1.02, cb_offset_m: [0.005, 0, 0], linear_damping_scale: 1.2, ...}
      thrusters: {lag_tau_s: 0.05, gain_std: 0.02}
      sensor: {position_std_m: 0.001, attitude_std_rad: 0.0035, ...}
      floor: {peak_force_n: 0.84, n_bumps: 8, length_scale_m: 0.6}
      current: {velocity_w: [0.2, 0, 0], variation: 0.15, periods_s: [40, 90]}
      tether: {enabled: true, anchor_w: [-1, 0, 1], ...}
    rates: {sim_hz: 100, control_hz: 20, estimator_hz: 50}
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import asdict, dataclass, field, replace
from typing import Any, TypeVar

from spaceval.errors import SpacevalError
from spaceval.yamlio import Fields, to_number

Vec3 = tuple[float, float, float]
C = TypeVar("C")


def _require(ok: bool, name: str, message: str) -> None:
    if not ok:
        raise SpacevalError(message, where=name)


def _positive(obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        _require(v > 0, n, f"must be positive, got {v:g}")


def _nonneg(obj: Any, *names: str) -> None:
    for n in names:
        v = getattr(obj, n)
        _require(v >= 0, n, f"must be non-negative, got {v:g}")


def _finite_vector(obj: Any, name: str, n: int) -> None:
    v = getattr(obj, name)
    _require(len(v) == n and all(math.isfinite(float(x)) for x in v), name, f"expected {n} finite numbers, got {v}")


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

    def __post_init__(self) -> None:
        _positive(self, "mass_scale", "inertia_scale", "added_mass_scale", "linear_damping_scale",
                  "quadratic_damping_scale", "buoyancy_scale")
        _finite_vector(self, "cg_offset_m", 3)
        _finite_vector(self, "cb_offset_m", 3)

    @property
    def is_nominal(self) -> bool:
        """True if the plant parameters equal the nominal ones exactly."""
        return self == MismatchConfig()


FAULT_KINDS = ("none", "stuck_off", "weakened", "stuck_on")


@dataclass(frozen=True)
class ThrusterFaultConfig:
    """One thruster fault from plant time ``t_start_s`` [s] on (campaigns inject them; the default is none).

    ``kind``: ``stuck_off`` (thruster ``thruster`` delivers 0 N), ``weakened`` (it delivers ``factor`` times its
    allocated force), ``stuck_on`` (it delivers ``factor`` times its maximal force whatever is allocated).
    The allocator does not know: it keeps allocating with the healthy thruster model, as on board before a
    fault is diagnosed.
    """

    kind: str = "none"
    thruster: int = 0
    t_start_s: float = 0.0
    factor: float = 0.5

    def __post_init__(self) -> None:
        _require(self.kind in FAULT_KINDS, "kind", f"must be one of {', '.join(FAULT_KINDS)}, got {self.kind!r}")
        _require(isinstance(self.thruster, int) and self.thruster >= 0, "thruster",
                 f"must be a thruster index ≥ 0, got {self.thruster!r}")
        _nonneg(self, "t_start_s")
        _require(0.0 <= self.factor <= 1.0, "factor", f"must be in [0, 1], got {self.factor:g}")


@dataclass(frozen=True)
class ThrusterConfig:
    """Actuator imperfections between the allocated and the delivered thruster forces.

    ``lag_tau_s``: first-order lag time constant of every thruster [s] (0 = none), discretised exactly
    per simulation step. ``gain_std``: std of a per-thruster multiplicative thrust gain drawn once per
    environment (``1 + gain_std·N(0, 1)``, clipped to [0.5, 1.5]); 0 = ideal thrusters. ``fault``: an
    optional thruster fault (:class:`ThrusterFaultConfig`).
    """

    lag_tau_s: float = 0.0
    gain_std: float = 0.0
    fault: ThrusterFaultConfig = field(default_factory=ThrusterFaultConfig)

    def __post_init__(self) -> None:
        _nonneg(self, "lag_tau_s", "gain_std")


WRENCH_PROFILES = ("none", "constant", "drift", "gusts", "switching")


@dataclass(frozen=True)
class WrenchProfileConfig:
    """An additional external wrench ``d(t) = amplitude · p(t − start_s)`` in the d-convention (force [N] in the
    world frame, torque [N·m] in the body frame, applied at the CG), on top of the plant's own environment.
    Campaigns use it to apply one normalised disturbance to both robots (see
    :class:`~spaceval.sim.disturbances.WrenchProfile`); the default is none.

    ``p`` is 0 before ``start_s`` [s, plant time] and then, by ``profile``: ``constant`` 1; ``drift`` a ramp
    ``min(τ / ramp_s, 1)``; ``gusts`` raised-cosine pulses ``sin²(π φ / width_s)`` for ``φ = τ mod period_s <
    width_s`` (else 0); ``switching`` ±1, starting at +1 and reversing sign at each of ``switch_times_s``
    [s, plant time; ``inf``: unused]. So ``|d_j(t)| ≤ |amplitude_j|`` always, with equality reached.
    """

    profile: str = "none"
    amplitude: tuple[float, float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    start_s: float = 0.0
    ramp_s: float = 1.0
    period_s: float = 10.0
    width_s: float = 2.0
    switch_times_s: tuple[float, float, float, float] = (math.inf, math.inf, math.inf, math.inf)

    def __post_init__(self) -> None:
        _require(self.profile in WRENCH_PROFILES, "profile",
                 f"must be one of {', '.join(WRENCH_PROFILES)}, got {self.profile!r}")
        _finite_vector(self, "amplitude", 6)
        _nonneg(self, "start_s")
        _positive(self, "ramp_s", "period_s", "width_s")
        _require(self.width_s <= self.period_s, "width_s",
                 f"a gust ({self.width_s:g} s) must fit its period ({self.period_s:g} s)")
        _require(len(self.switch_times_s) == 4 and all(v >= 0 for v in self.switch_times_s), "switch_times_s",
                 f"expected 4 times ≥ 0 (inf: unused), got {self.switch_times_s}")

    @property
    def active(self) -> bool:
        return self.profile != "none" and any(a != 0.0 for a in self.amplitude)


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

    def __post_init__(self) -> None:
        _positive(self, "rate_hz")
        _nonneg(self, "position_std_m", "attitude_std_rad", "velocity_window_s", "lowpass_tau_s")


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

    def __post_init__(self) -> None:
        _nonneg(self, "peak_force_n", "tilt_fraction")
        _positive(self, "length_scale_m")
        _require(self.n_bumps >= 1, "n_bumps", f"must be at least 1, got {self.n_bumps}")
        ext = self.extent_m
        _require(len(ext) == 2 and all(len(e) == 2 and e[0] < e[1] for e in ext), "extent_m",
                 f"expected [[x_min, x_max], [y_min, y_max]] with min < max, got {ext}")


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

    def __post_init__(self) -> None:
        _finite_vector(self, "velocity_w", 3)
        _nonneg(self, "variation")
        _require(self.n_modes >= 1, "n_modes", f"must be at least 1, got {self.n_modes}")
        lo, hi = self.periods_s
        _require(0 < lo <= hi, "periods_s", f"expected [low, high] with 0 < low <= high, got [{lo:g}, {hi:g}]")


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

    def __post_init__(self) -> None:
        _finite_vector(self, "anchor_w", 3)
        _finite_vector(self, "attach_b", 3)
        _nonneg(self, "drag_coeff", "pull_n_per_m", "slack_m")


@dataclass(frozen=True, kw_only=True)
class PlantConfigBase:
    """The fields and checks every plant configuration shares (:class:`PlantConfig` of the CasADi plants and the
    Basilisk plant's :class:`~spaceval.sim.cubesat_basilisk.BasiliskPlantConfig` add their environments): which
    plant (``kind``) of which platform file (``platform``: shipped name or path; empty: the kind's default, filled
    in by the registry), the simulation rate [Hz], the seeds (see "Randomness" above), every way the plant differs
    from the controllers' model (``mismatch``, ``thrusters``, ``sensor``), the campaigns' added wrench (``wrench``)
    and provenance (``notes``, not read from YAML). Keyword-only; frozen, plain data, picklable. Its step
    :attr:`dt`, a reseeded copy and a JSON-friendly dict."""

    kind: str
    platform: str = ""
    sim_rate_hz: float = 100.0
    seed: int = 0
    environment_seed: int | None = None
    mismatch: MismatchConfig = field(default_factory=MismatchConfig)
    thrusters: ThrusterConfig = field(default_factory=ThrusterConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    wrench: WrenchProfileConfig = field(default_factory=WrenchProfileConfig)
    notes: tuple[tuple[str, Any], ...] = ()  # provenance, e.g. (("disturbance_scale", 1.0), ("alpha", 1.31))

    def __post_init__(self) -> None:
        _require(isinstance(self.kind, str) and bool(self.kind.strip()), "kind",
                 f"expected the name of a plant kind, got {self.kind!r}")
        _require(isinstance(self.platform, str), "platform", f"expected a platform name or path, got {self.platform!r}")
        _require(self.sim_rate_hz >= 100.0, "sim_rate_hz", f"must be at least 100 Hz, got {self.sim_rate_hz:g}")
        _require(isinstance(self.seed, int) and not isinstance(self.seed, bool), "seed",
                 f"expected an integer, got {self.seed!r}")
        _require(self.environment_seed is None or (isinstance(self.environment_seed, int)
                                                    and not isinstance(self.environment_seed, bool)),
                 "environment_seed", f"expected an integer or nothing, got {self.environment_seed!r}")
        _require(not self.sensor.enabled or _is_multiple(self.sim_rate_hz, self.sensor.rate_hz), "sensor",
                 f"sensor rate {self.sensor.rate_hz:g} Hz must divide the simulation rate {self.sim_rate_hz:g} Hz")

    @property
    def dt(self) -> float:
        """Simulation step [s]."""
        return 1.0 / self.sim_rate_hz

    def with_seed(self: C, seed: int, environment_seed: int | None = None) -> C:
        """A copy with another run seed (and optionally environment seed)."""
        return replace(self, seed=int(seed), environment_seed=environment_seed)  # type: ignore[type-var]

    def as_dict(self) -> dict[str, Any]:
        """JSON-friendly nested dict (for run metadata)."""
        d = asdict(self)
        d["notes"] = dict(self.notes)
        return d


@dataclass(frozen=True, kw_only=True)
class PlantConfig(PlantConfigBase):
    """Everything one of spaceval's own (CasADi) plants needs; build it with
    :func:`~spaceval.sim.registry.make_plant`. The shared fields are :class:`PlantConfigBase`'s (``kind`` names the
    truth plant, a key of :data:`spaceval.sim.registry.PLANTS`' entries, e.g. ``atmos_floor``); the environment:
    the ATMOS floor field, the BlueROV's water current and tether."""

    floor: FloorFieldConfig = field(default_factory=FloorFieldConfig)
    current: CurrentConfig = field(default_factory=CurrentConfig)
    tether: TetherConfig = field(default_factory=TetherConfig)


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
        _require(self.sim_hz >= 100.0, "sim_hz", f"simulation rate must be at least 100 Hz, got {self.sim_hz:g}")
        for name in ("control_hz", "estimator_hz", "log_hz"):
            r = getattr(self, name)
            if r is None:
                continue
            _require(r > 0, name, f"rate {name} must be positive, got {r:g}")
            _require(_is_multiple(self.sim_hz, r), name,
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


# --- YAML: one parser for every configuration dataclass, driven by its fields --------------------------------

#: Fields that are not read from YAML (provenance, set by the builders).
_NOT_FROM_YAML = {"notes"}


def config_from_fields(cls: type[C], f: Fields, base: C | None = None, skip: set[str] | frozenset = frozenset()
                       ) -> C:
    """Read the dataclass ``cls`` from the YAML mapping ``f``: every field is optional, typed by its annotation
    (numbers, integers, booleans, strings, fixed-length lists, optional values, nested configuration sections);
    fields not given keep the value of ``base`` (default: the dataclass defaults). The dataclass's own checks
    (``__post_init__``) then run; every error names file, line and field. ``skip``: fields read by the caller.
    """
    hints = typing.get_type_hints(cls)
    names = {fl.name for fl in dataclasses.fields(cls)} - _NOT_FROM_YAML
    f.reject_unknown(names)
    kw: dict[str, Any] = {}
    for name in sorted(names - set(skip)):
        if name in f.node:
            sub_base = getattr(base, name) if base is not None else None
            kw[name] = _value(f, name, hints[name], sub_base)
    try:
        return replace(base, **kw) if base is not None else cls(**kw)
    except SpacevalError as exc:
        key = exc.where if exc.where in f.node else ()
        raise f.error(key, exc.message) from None


def _value(f: Fields, key: str | int, tp: Any, base: Any = None, raw: Any = None, path: tuple = ()) -> Any:
    """One value of type ``tp`` at ``key`` of ``f`` (``raw``/``path``: an element inside a list)."""
    where = (key, *path)
    if raw is None and not path:
        raw = f.node.get(key)
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (typing.Union, types.UnionType):
        if raw is None:
            if type(None) in args:
                return None
            raise f.error(where, "missing value")
        tp = next(a for a in args if a is not type(None))
        origin, args = typing.get_origin(tp), typing.get_args(tp)
    if raw is None:
        raise f.error(where, "missing value (write the field out or leave it away)")
    if dataclasses.is_dataclass(tp):
        if path or not isinstance(raw, dict):
            raise f.error(where, "expected a mapping")
        return config_from_fields(tp, f.sub(str(key)), base)
    if tp is bool:
        if not isinstance(raw, bool):
            raise f.error(where, f"expected true or false, got {raw!r}")
        return raw
    if tp is int:
        if isinstance(raw, bool) or not isinstance(raw, int):
            raise f.error(where, f"expected an integer, got {raw!r}")
        return int(raw)
    if tp is float:
        try:
            return to_number(raw)
        except ValueError as exc:
            raise f.error(where, str(exc)) from None
    if tp is str:
        if not isinstance(raw, str) or not raw.strip():
            raise f.error(where, f"expected a non-empty string, got {raw!r}")
        return raw
    if origin is tuple:
        if not isinstance(raw, list) or len(raw) != len(args):
            raise f.error(where, f"expected a list of {len(args)} values, got {raw!r}")
        return tuple(_value(f, key, a, None, r, (*path, i)) for i, (a, r) in enumerate(zip(args, raw, strict=True)))
    raise f.error(where, f"cannot be set from YAML ({tp})")  # pragma: no cover - a new field type


def run_rates_from_fields(f: Fields) -> RunRates:
    """Validate a ``rates:`` mapping into :class:`RunRates`."""
    return config_from_fields(RunRates, f)

