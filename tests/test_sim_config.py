"""Plant configurations of every kind: one base of shared fields (PlantConfigBase) and one field-driven YAML parser,
so a bad shared field gives the same one-line error (file, line, field) whatever the kind, and each kind refuses
the other kinds' sections."""

from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import pytest

from spaceval.errors import SpacevalError
from spaceval.sim import PlantConfig, load_plant_config
from spaceval.sim.config import PlantConfigBase
from spaceval.sim.cubesat_basilisk import BasiliskPlantConfig, SpaceDisturbanceConfig

KINDS = ("atmos_floor", "bluerov_water", "cubesat_basilisk")


def _load(tmp_path: Path, kind: str, body: str) -> PlantConfigBase:
    path = tmp_path / f"{kind}.yaml"
    path.write_text(f"plant:\n  kind: {kind}\n{body}")
    return load_plant_config(path)


def test_the_shared_fields_are_declared_once() -> None:
    base = {f.name for f in dataclasses.fields(PlantConfigBase)}
    assert {"kind", "platform", "sim_rate_hz", "seed", "environment_seed", "mismatch", "thrusters", "sensor",
            "wrench", "notes"} == base
    own = {cls: {f.name for f in dataclasses.fields(cls)} - base for cls in (PlantConfig, BasiliskPlantConfig)}
    assert own[PlantConfig] == {"floor", "current", "tether"}
    assert own[BasiliskPlantConfig] == {"space_disturbance"}
    # the same field, the same declaration (type and default) in both
    for name in base:
        a, b = (next(f for f in dataclasses.fields(c) if f.name == name) for c in (PlantConfig, BasiliskPlantConfig))
        assert a.type == b.type, name
    with pytest.raises(TypeError):
        PlantConfig("atmos_floor")  # keyword-only: no silent positional mix-ups between the kinds


@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("body, line, field, says", [
    ("  sim_rate_hz: 50\n", 3, "sim_rate_hz", "at least 100 Hz"),
    ("  seed: 1.5\n", 3, "seed", "integer"),
    ("  environment_seed: true\n", 3, "environment_seed", "integer"),
    ("  sensor: {rate_hz: 30}\n", 3, "sensor", "must divide the simulation rate"),
    ("  mismatch:\n    mass_scale: -1\n", 4, "mass_scale", "must be positive"),
    ("  thrusters: {lag_tau_s: -0.1}\n", 3, "lag_tau_s", "non-negative"),
    ("  wrench: {profile: sideways}\n", 3, "profile", "must be one of"),
    ("  notes: {a: 1}\n", 3, "notes", "unknown"),
])
def test_a_bad_shared_field_reads_the_same_in_every_kind(tmp_path: Path, kind: str, body: str, line: int,
                                                          field: str, says: str) -> None:
    with pytest.raises(SpacevalError) as exc:
        _load(tmp_path, kind, body)
    msg = str(exc.value)
    assert "\n" not in msg
    assert re.search(rf"{kind}\.yaml:{line}\b", msg), msg
    assert field in msg and says in msg, msg


@pytest.mark.parametrize("kind, body, line, field, says", [
    ("cubesat_basilisk", "  floor: {peak_force_n: 1}\n", 3, "floor", "unknown"),
    ("cubesat_basilisk", "  tether: {enabled: true}\n", 3, "tether", "unknown"),
    ("cubesat_basilisk", "  mismatch: {buoyancy_scale: 1.1}\n", 3, "mismatch", "mass_scale, inertia_scale"),
    ("cubesat_basilisk", "  space_disturbance: {bias_fraction: 2}\n", 3, "bias_fraction", "[0, 1]"),
    ("cubesat_basilisk", "  space_disturbance: {force_peak_n: [0.1, -0.2, 0]}\n", 3, "force_peak_n", "≥ 0"),
    ("cubesat_basilisk", "  space_disturbance: {periods_s: [30, 10]}\n", 3, "periods_s", "0 < low <= high"),
    ("cubesat_basilisk", "  platform: atmos\n", None, "platform", "orbit"),
    ("bluerov_water", "  space_disturbance: {bias_fraction: 0.2}\n", 3, "space_disturbance", "unknown"),
    ("atmos_floor", "  space_disturbance: {bias_fraction: 0.2}\n", 3, "space_disturbance", "unknown"),
    ("atmos_floor", "  floor: {n_bumps: 0}\n", 3, "n_bumps", "at least 1"),
])
def test_each_kind_checks_its_own_fields_and_refuses_the_others(tmp_path: Path, kind: str, body: str,
                                                                 line: int | None, field: str, says: str) -> None:
    with pytest.raises(SpacevalError) as exc:
        cfg = _load(tmp_path, kind, body)
        if kind == "cubesat_basilisk":  # the platform is checked where the plant is built
            from spaceval.sim import make_plant
            make_plant(cfg)
    msg = str(exc.value)
    assert "\n" not in msg and says in msg, msg
    if line is not None:
        assert re.search(rf"{kind}\.yaml:{line}\b", msg) and field in msg, msg


def test_both_kinds_read_the_same_shared_values(tmp_path: Path) -> None:
    body = ("  sim_rate_hz: 200\n  seed: 5\n  environment_seed: 9\n  mismatch: {mass_scale: 1.04}\n"
            "  thrusters: {lag_tau_s: 0.02}\n  sensor: {rate_hz: 100, position_std_m: 0.002}\n"
            "  wrench: {profile: constant, amplitude: [0.1, 0, 0, 0, 0, 0]}\n")
    a = _load(tmp_path, "bluerov_water", body)
    b = _load(tmp_path, "cubesat_basilisk", body + "  space_disturbance: {force_peak_n: [0.1, 0.2, 0.3]}\n")
    assert isinstance(a, PlantConfig) and isinstance(b, BasiliskPlantConfig)
    for name in ("sim_rate_hz", "seed", "environment_seed", "mismatch", "thrusters", "sensor", "wrench"):
        assert getattr(a, name) == getattr(b, name), name
    assert a.mismatch.mass_scale == 1.04 and b.dt == a.dt == 0.005
    assert b.space_disturbance == SpaceDisturbanceConfig(force_peak_n=(0.1, 0.2, 0.3))
    assert b.with_seed(3).seed == 3 and b.as_dict()["space_disturbance"]["force_peak_n"] == (0.1, 0.2, 0.3)
