"""Robust STL planning (paper §V): the MILP of eq. (14) on M_spL, its certification, and plan files."""

from spaceval.planning.certify import CertificationReport, CheckResult, certify
from spaceval.planning.plan_io import read_plan, write_plan
from spaceval.planning.planner import PlanProblem, PlanResult, StageInfo, build_problem, plan, resolve_options

__all__ = [
    "CertificationReport",
    "CheckResult",
    "PlanProblem",
    "PlanResult",
    "StageInfo",
    "build_problem",
    "certify",
    "plan",
    "read_plan",
    "resolve_options",
    "write_plan",
]
