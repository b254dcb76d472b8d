"""Missions as YAML files: regions, the STL task, horizon, knots, workspace, platforms, planner options."""

from spaceval.mission.loader import Mission, PlannerOptions, load_mission, parse_mission

__all__ = ["Mission", "PlannerOptions", "load_mission", "parse_mission"]
