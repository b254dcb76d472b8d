"""Truth plants (simulated reality, deliberately different from the controllers' models) and the
closed-loop runner.

* :mod:`~spaceval.sim.config` – :class:`PlantConfig` (+ parts), :class:`RunRates`, YAML loading,
  :func:`disturbance_plant_config` (sizes the disturbances from S·α·D̄)
* :mod:`~spaceval.sim.plant` – the :class:`Plant` protocol, :class:`StepInfo`, shared actuator chain
* :mod:`~spaceval.sim.atmos_floor` – ATMOS on its air-bearing floor
* :mod:`~spaceval.sim.bluerov_water` – BlueROV2 Heavy in water
* :mod:`~spaceval.sim.cubesat_basilisk` – the CubeSat in orbit, in Basilisk (Hill frame of a chief)
* :mod:`~spaceval.sim.disturbances` – floor field, slow current, tether
* :mod:`~spaceval.sim.sensors` – motion-capture-like measurements
* :mod:`~spaceval.sim.runner` – :func:`run` -> :class:`RunLog`
"""

from __future__ import annotations

from spaceval.platforms.loader import Platform
from spaceval.sim.atmos_floor import AtmosFloorPlant
from spaceval.sim.bluerov_water import BlueRovWaterPlant
from spaceval.sim.config import (
    CurrentConfig,
    FloorFieldConfig,
    MismatchConfig,
    PlantConfig,
    RunRates,
    SensorConfig,
    TetherConfig,
    ThrusterConfig,
    disturbance_plant_config,
    load_plant_config,
    plant_config_from_fields,
    run_rates_from_fields,
)
from spaceval.sim.plant import BasePlant, Plant, StepInfo
from spaceval.sim.runner import RunLog, Stream, run
from spaceval.sim.sensors import Measurement


def make_plant(config: PlantConfig, platform: Platform | None = None) -> BasePlant:
    """Build the truth plant a :class:`PlantConfig` (or a
    :class:`~spaceval.sim.cubesat_basilisk.BasiliskPlantConfig`) describes (``platform`` overrides loading its
    file)."""
    if config.kind == "cubesat_basilisk":
        from spaceval.sim.cubesat_basilisk import make_basilisk_plant

        return make_basilisk_plant(config, platform)
    if config.kind == "atmos_floor":
        return AtmosFloorPlant(config, platform)
    return BlueRovWaterPlant(config, platform)


__all__ = [
    "AtmosFloorPlant",
    "BasePlant",
    "BlueRovWaterPlant",
    "CurrentConfig",
    "FloorFieldConfig",
    "Measurement",
    "MismatchConfig",
    "Plant",
    "PlantConfig",
    "RunLog",
    "RunRates",
    "SensorConfig",
    "Stream",
    "StepInfo",
    "TetherConfig",
    "ThrusterConfig",
    "disturbance_plant_config",
    "load_plant_config",
    "make_plant",
    "plant_config_from_fields",
    "run",
    "run_rates_from_fields",
]
