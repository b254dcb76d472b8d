"""Truth plants (simulated reality, deliberately different from the controllers' models) and the
closed-loop runner.

* :mod:`~spaceval.sim.config` – :class:`PlantConfig` (+ parts), :class:`RunRates`, each validated in
  ``__post_init__``; one YAML parser driven by the dataclass fields
* :mod:`~spaceval.sim.sizing` – the disturbance builders (external disturbance from S·α·D̄)
* :mod:`~spaceval.sim.registry` – which plant simulates which platform: :func:`make_plant`,
  :func:`disturbance_plant_config`, YAML ``plant:`` sections
* :mod:`~spaceval.sim.plant` – the :class:`Plant`, :class:`Controller` and :class:`Estimator` protocols,
  :class:`StepInfo`, shared actuator chain
* :mod:`~spaceval.sim.atmos_floor` – ATMOS on its air-bearing floor
* :mod:`~spaceval.sim.bluerov_water` – BlueROV2 Heavy in water
* :mod:`~spaceval.sim.cubesat_basilisk` – the CubeSat in orbit, in Basilisk (Hill frame of a chief)
* :mod:`~spaceval.sim.disturbances` – floor field, slow current, tether
* :mod:`~spaceval.sim.sensors` – motion-capture-like measurements
* :mod:`~spaceval.sim.runner` – :func:`run` -> :class:`RunLog`
"""

from __future__ import annotations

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
    config_from_fields,
    run_rates_from_fields,
)
from spaceval.sim.plant import BasePlant, Controller, Estimator, Plant, StepInfo
from spaceval.sim.registry import (
    PLANTS,
    PlantEntry,
    disturbance_plant_config,
    load_plant_config,
    make_plant,
    plant_config_from_fields,
    plant_kind,
)
from spaceval.sim.runner import RunLog, Stream, run
from spaceval.sim.sensors import Measurement

__all__ = [
    "PLANTS",
    "AtmosFloorPlant",
    "BasePlant",
    "BlueRovWaterPlant",
    "Controller",
    "CurrentConfig",
    "Estimator",
    "FloorFieldConfig",
    "Measurement",
    "MismatchConfig",
    "Plant",
    "PlantConfig",
    "PlantEntry",
    "RunLog",
    "RunRates",
    "SensorConfig",
    "Stream",
    "StepInfo",
    "TetherConfig",
    "ThrusterConfig",
    "config_from_fields",
    "disturbance_plant_config",
    "load_plant_config",
    "make_plant",
    "plant_config_from_fields",
    "plant_kind",
    "run",
    "run_rates_from_fields",
]
