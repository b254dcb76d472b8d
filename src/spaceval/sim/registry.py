"""The plant registry: which truth plant simulates which platform, how it is built and how its external
disturbance is sized. Nothing else in spaceval chooses a plant.

:data:`PLANTS` maps a **platform name** (``Platform.name``, e.g. ``atmos``) to a :class:`PlantEntry`: the plant
kind's name (``PlantConfig.kind``), the class that builds it from ``(PlantConfig, Platform | None)`` (anything
implementing :class:`~spaceval.sim.plant.Plant`), and the disturbance builder of :mod:`spaceval.sim.sizing`
style that sizes its external disturbance from ``S·α·D̄``. A new plant plugs in with one entry::

    # src/spaceval/sim/registry.py
    PLANTS["cubesat"] = PlantEntry("cubesat_basilisk", make_basilisk_plant, basilisk_sized_config,
                                   config=BasiliskPlantConfig)

after which :func:`plant_kind`, :func:`make_plant`, :func:`disturbance_plant_config`, the YAML ``plant:``
sections, :func:`spaceval.validation.scenario.underwater_scenario` / ``space_scenario`` and ``spaceval
validate`` all know it. A platform file not named in :data:`PLANTS` (a modified copy of a shipped one) gets the
first entry whose ``accepts(platform)`` is true.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.platforms.loader import Platform, load_platform
from spaceval.sim.atmos_floor import AtmosFloorPlant
from spaceval.sim.bluerov_water import BlueRovWaterPlant
from spaceval.sim.config import (
    MismatchConfig,
    PlantConfig,
    SensorConfig,
    TetherConfig,
    ThrusterConfig,
    Vec3,
    _value,
    config_from_fields,
)
from spaceval.sim.cubesat_basilisk import BasiliskPlantConfig, basilisk_sized_config, make_basilisk_plant
from spaceval.sim.plant import Plant
from spaceval.sim.sizing import current_plant_config, floor_plant_config
from spaceval.yamlio import Fields, load_yaml


@dataclass(frozen=True)
class PlantEntry:
    """One truth plant: its kind name, its class and its disturbance builder (see the module docstring)."""

    kind: str
    build: Callable[[PlantConfig, Platform | None], Plant]
    size: Callable[..., PlantConfig]
    # for platform files not named in PLANTS: does this plant simulate ``platform``?
    accepts: Callable[[Platform], bool] | None = None
    # the configuration dataclass of this plant kind (YAML ``plant:`` sections are read into it)
    config: type = PlantConfig


#: Platform name -> the truth plant that simulates it.
PLANTS: dict[str, PlantEntry] = {
    "atmos": PlantEntry("atmos_floor", AtmosFloorPlant, floor_plant_config,
                        accepts=lambda p: p.hydro is None and p.planar),
    "bluerov2_heavy": PlantEntry("bluerov_water", BlueRovWaterPlant, current_plant_config,
                                 accepts=lambda p: p.hydro is not None),
    # the CubeSat in orbit: Basilisk (imported when the first plant is built)
    "cubesat": PlantEntry("cubesat_basilisk", make_basilisk_plant, basilisk_sized_config,
                          accepts=lambda p: p.hydro is None and not p.planar and p.orbit is not None,
                          config=BasiliskPlantConfig),
}


def plant_kinds() -> tuple[str, ...]:
    """The registered plant kinds."""
    return tuple(dict.fromkeys(e.kind for e in PLANTS.values()))


def entry_for_kind(kind: str) -> PlantEntry:
    """The registry entry of a plant kind; :class:`SpacevalError` if unknown."""
    for e in PLANTS.values():
        if e.kind == kind:
            return e
    raise SpacevalError(f"unknown plant kind '{kind}' (expected one of: {', '.join(plant_kinds())})")


def default_platform(kind: str) -> str:
    """The shipped platform a plant kind simulates by default."""
    entry_for_kind(kind)
    return next(name for name, e in PLANTS.items() if e.kind == kind)


def plant_entry(platform: Platform) -> PlantEntry:
    """The registry entry of ``platform``; :class:`SpacevalError` (one line) if no plant simulates it."""
    e = PLANTS.get(platform.name)
    if e is not None and (e.accepts is None or e.accepts(platform)):
        return e
    for e in PLANTS.values():
        if e.accepts is not None and e.accepts(platform):
            return e
    hint = (" a 3-D space platform needs an orbit block for the Basilisk CubeSat plant (or run the underwater "
            "side alone with --no-space-run)" if platform.kind == "space" else "")
    raise SpacevalError(f"no truth plant for platform '{platform.name}' yet:{hint or ' register one in PLANTS'}")


def plant_kind(platform: Platform) -> str:
    """The truth plant kind that simulates ``platform``; raises :class:`SpacevalError` if there is none."""
    return plant_entry(platform).kind


def make_plant(config: PlantConfig, platform: Platform | None = None) -> Plant:
    """Build the truth plant a :class:`PlantConfig` describes (``platform`` overrides loading its file)."""
    return entry_for_kind(config.kind).build(config, platform)


def disturbance_plant_config(
    platform: Platform | str,
    alpha: float,
    d_bar: Any = None,
    scale: float = 1.0,
    seed: int = 0,
    kind: str | None = None,
    *,
    current_direction_w: Vec3 = (1.0, 0.0, 0.0),
    heading_rad: float = 0.0,
    variation: float = 0.1,
    plan_states: Any = None,
    periods_s: tuple[float, float] | None = None,
    mismatch: MismatchConfig | None = None,
    thrusters: ThrusterConfig | None = None,
    sensor: SensorConfig | None = None,
    tether: TetherConfig | None = None,
    sim_rate_hz: float = 100.0,
    environment_seed: int | None = None,
) -> PlantConfig:
    """A plant configuration whose *external* disturbance peaks at ``S·α·D̄`` (``S = scale``), sized by the
    platform's disturbance builder (:mod:`spaceval.sim.sizing`); ``d_bar`` defaults to the platform's D̄ (6,).

    ``plan_states`` (n, 13) ``[p, q, v_B, ω_B]``: samples of the motion the robot will fly (the underwater
    plan; :func:`spaceval.validation.scenario.underwater_scenario` passes them): the BlueROV's current is sized so
    that the disturbance it adds to still water peaks at ``S·α·D̄`` *along that motion* (quadratic drag grows
    with the speed through the water); None sizes it on the robot at rest (``heading_rad``). The floor field
    and the CubeSat's disturbance do not depend on the motion and ignore it. ``current_direction_w``,
    ``heading_rad``, ``variation`` and ``periods_s`` (of the slow variation) shape the BlueROV's current; ``mismatch`` … ``tether`` replace the
    plant's default imperfections (which the builders document).
    """
    p = platform if isinstance(platform, Platform) else load_platform(platform)
    pname = platform if isinstance(platform, str) else (p.file or p.name)
    entry = entry_for_kind(kind) if kind else plant_entry(p)
    if not alpha > 0 or scale < 0:
        raise SpacevalError(f"need alpha > 0 and scale >= 0, got alpha={alpha:g}, scale={scale:g}")
    D = np.asarray(p.D_bar if d_bar is None else d_bar, float).reshape(6)
    notes: list[tuple[str, Any]] = [("disturbance_scale", float(scale)), ("alpha", float(alpha)),
                                    ("d_bar", tuple(float(v) for v in D))]
    common = {"kind": entry.kind, "platform": str(pname), "sim_rate_hz": sim_rate_hz, "seed": int(seed),
              "environment_seed": environment_seed}
    return entry.size(p, D, scale, alpha, common, notes, current_direction_w=current_direction_w,
                      heading_rad=heading_rad, variation=variation, plan_states=plan_states, periods_s=periods_s, mismatch=mismatch,
                      thrusters=thrusters, sensor=sensor, tether=tether)


def plant_config_from_fields(f: Fields) -> PlantConfig:
    """Validate a ``plant:`` mapping (see :mod:`spaceval.sim.config`) into the configuration class of its ``kind``
    (:attr:`PlantEntry.config`): one field-driven parser for every kind (:func:`config_from_fields`), so the
    fields they share (:class:`~spaceval.sim.config.PlantConfigBase`) are read and checked alike; errors name file,
    line and field.

    With ``disturbance: {scale: S, alpha: α}`` the external disturbance is sized by
    :func:`disturbance_plant_config` and the sections given override the fields they name.
    """
    kind = f.string("kind")
    if kind not in plant_kinds():
        raise f.error("kind", f"unknown plant kind '{kind}' (expected one of: {', '.join(plant_kinds())})")
    platform = f.string("platform", default_platform(kind))
    entry = entry_for_kind(kind)
    base = entry.config(kind=kind, platform=platform)
    if f.has("disturbance"):
        ds = f.sub("disturbance")
        ds.reject_unknown({"scale", "alpha"})
        seed = _value(f, "seed", int) if f.has("seed") else 0  # the parser's own check of the field
        try:
            base = disturbance_plant_config(platform, alpha=ds.number("alpha", positive=True),
                                            scale=ds.number("scale", 1.0, nonneg=True), seed=seed, kind=kind)
        except SpacevalError as exc:
            raise f.error("disturbance", exc.message) from None
    sub = Fields(f.doc, f.path)
    sub.node = {k: v for k, v in f.node.items() if k != "disturbance"}
    return config_from_fields(entry.config, sub, replace(base, kind=kind, platform=platform))


def load_plant_config(path: str | Path, key: str | None = "plant") -> PlantConfig:
    """Read a plant configuration from a YAML file (under ``key``; ``None``: the whole document)."""
    doc = load_yaml(path)
    f = Fields(doc)
    return plant_config_from_fields(f.sub(key) if key else f)
