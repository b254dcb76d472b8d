"""spaceval: validate space-robot planners and controllers on an underwater robot.

The pipeline (see ``docs/``; ``docs/api.md`` for this API)::

    mission file -> spec -> models + platforms -> envelopes -> plan -> map
                 -> control -> sim -> validation -> report

The public names below are imported on first use (``import spaceval`` stays light)::

    from spaceval import load_mission, plan, certify, map_plan, underwater_scenario, fly, judge
    from spaceval import run_validation, write_outputs, ValidateOptions
"""

from __future__ import annotations

import importlib
from typing import Any

__version__ = "0.1.0"

#: public name -> module that defines it
_PUBLIC = {
    # mission and specification
    "load_mission": "spaceval.mission",
    "Mission": "spaceval.mission",
    "parse_formula": "spaceval.spec",
    "robustness": "spaceval.spec",
    "Signal": "spaceval.spec",
    # platforms
    "load_platform": "spaceval.platforms",
    "Platform": "spaceval.platforms",
    # planning and mapping
    "plan": "spaceval.planning.planner",
    "PlanResult": "spaceval.planning.planner",
    "certify": "spaceval.planning.certify",
    "map_plan": "spaceval.mapping.io",
    "Mapping": "spaceval.mapping.io",
    # simulation
    "PlantConfig": "spaceval.sim.config",
    "RunRates": "spaceval.sim.config",
    "CurrentConfig": "spaceval.sim.config",
    "TetherConfig": "spaceval.sim.config",
    "disturbance_plant_config": "spaceval.sim.registry",
    "make_plant": "spaceval.sim.registry",
    "PLANTS": "spaceval.sim.registry",
    "PlantEntry": "spaceval.sim.registry",
    "Plant": "spaceval.sim.plant",
    "Controller": "spaceval.sim.plant",
    "Estimator": "spaceval.sim.plant",
    "RunLog": "spaceval.sim.runner",
    "run": "spaceval.sim.runner",
    # validation
    "Scenario": "spaceval.validation.scenario",
    "underwater_scenario": "spaceval.validation.scenario",
    "space_scenario": "spaceval.validation.scenario",
    "fly": "spaceval.validation.scenario",
    "judge": "spaceval.validation.judge",
    "Verdict": "spaceval.validation.judge",
    "ValidateOptions": "spaceval.validation.pipeline",
    "ValidationResult": "spaceval.validation.pipeline",
    "RunResult": "spaceval.validation.pipeline",
    "prepare": "spaceval.validation.pipeline",
    "run_validation": "spaceval.validation.pipeline",
    # report
    "write_outputs": "spaceval.report.writer",
    "validate": "spaceval.report.writer",
    "read_npz": "spaceval.report.log_io",
    "draw_plan": "spaceval.report.figures",
    "draw_run": "spaceval.report.figures",
    "plot_run": "spaceval.report.figures",
    # errors
    "SpacevalError": "spaceval.errors",
}

__all__ = ["__version__", *_PUBLIC]


def __getattr__(name: str) -> Any:
    module = _PUBLIC.get(name)
    if module is None:
        raise AttributeError(f"module 'spaceval' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name if name != "parse_formula" else "parse")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
