"""The verdict of one run (paper §VI–VII) as a value: :func:`judge` -> :class:`Verdict`.

A run is evidence of space operation iff it satisfies its formula (robustness of the executed pose at the
plant rate > 0; UNDECIDED at ρ = 0) and its verdict estimator's disturbance estimate stays inside α*·D of the platform flown
(:mod:`spaceval.validation.metrics`). :meth:`Verdict.as_dict` gives the run's entry of ``summary.json``.
Judging reads only the log and the scenario, so a recorded log (read back with
:func:`spaceval.report.log_io.read_npz`) is judged the same way as a fresh one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from spaceval.conventions import euler_branch_near, quat_interp
from spaceval.models.quaternion import quat_to_euler
from spaceval.planning.planner import attitude_predicates
from spaceval.sim.runner import RunLog
from spaceval.spec import Signal, robustness
from spaceval.spec.attitude import QUAT_DIMS
from spaceval.spec.formula import POSE_DIMS, regions_used
from spaceval.spec.printer import short_numbers
from spaceval.spec.robustness import Critical, assess
from spaceval.validation.metrics import (
    DeliveredScale,
    Deviation,
    DisturbanceCheck,
    delivered_scale,
    deviation,
    disturbance_check,
    interpolate_plan,
    verdict_reason,
)
from spaceval.validation.metrics import verdict as verdict_of
from spaceval.validation.scenario import Scenario


def executed_signal(log: RunLog, extra_times: np.ndarray | None = None, plan_t: np.ndarray | None = None,
                    plan_pose: np.ndarray | None = None) -> Signal:
    """The true pose at the log rate as a :class:`Signal` (angles ZYX from the quaternion).

    ``extra_times`` (e.g. the scaled knot times of φ_uw, which need not fall on the log grid) are added
    with interpolated values (positions linear; the attitude by slerp, its Euler angles those of the slerped
    attitude), so that point intervals such as ``F[t_f,t_f]`` see a sample. With the
    plan (``plan_t``, ``plan_pose``) the Euler angles are expressed in the plan's branch
    (:func:`~spaceval.conventions.euler_branch_near`). The signal is a recording (``interpolate=True``,
    docs/stl.md), so a window that falls between log samples sees the interpolated pose at its ends.
    """
    s = log.plant
    x = s["x_true"]
    rpy = np.asarray(quat_to_euler(x[:, 3:7]))
    if plan_t is not None and plan_pose is not None:
        ref = np.column_stack([interpolate_plan(plan_t, plan_pose[:, 3 + i], s.t, True) for i in range(3)])
        rpy = euler_branch_near(rpy, ref)
    cols = {"x": x[:, 0], "y": x[:, 1], "z": x[:, 2], "roll": rpy[:, 0], "pitch": rpy[:, 1], "yaw": rpy[:, 2]}
    # the attitude itself (for predicates on SO(3)), sign-continuous so that it interpolates the short way
    q = np.asarray(x[:, 3:7], float).copy()
    flip = np.cumprod(np.where(np.sum(q[1:] * q[:-1], axis=1) < 0, -1.0, 1.0))
    q[1:] *= flip[:, None]
    cols.update({d: q[:, i] for i, d in enumerate(QUAT_DIMS)})
    t = s.t
    if extra_times is not None and len(extra_times):
        tol = 1e-9 * max(1.0, float(t[-1]))
        j = np.clip(np.searchsorted(t, extra_times), 1, t.size - 1)
        near = np.minimum(np.abs(t[j] - extra_times), np.abs(t[j - 1] - extra_times)) <= tol
        new_t = np.asarray(extra_times, float)[~near & (extra_times >= t[0]) & (extra_times <= t[-1])]
        if new_t.size:
            tt = np.concatenate([t, new_t])
            order = np.argsort(tt, kind="stable")
            merged = {}
            q_new = quat_interp(t, q, new_t)  # the attitude by slerp, as the interpolated semantics reads it
            # the Euler angles of the slerped attitude (not a linear blend of the neighbours' angles, which is
            # another attitude), in the branch of the neighbours' angles
            near_rpy = np.column_stack([np.interp(new_t, t, np.unwrap(cols[d])) for d in ("roll", "pitch", "yaw")])
            rpy_new = euler_branch_near(np.asarray(quat_to_euler(q_new)), near_rpy)
            for d, v in cols.items():
                if d in QUAT_DIMS:
                    extra = q_new[:, QUAT_DIMS.index(d)]
                elif d in ("roll", "pitch", "yaw"):
                    extra = rpy_new[:, ("roll", "pitch", "yaw").index(d)]
                else:
                    extra = np.interp(new_t, t, v)
                merged[d] = np.concatenate([v, extra])[order]
            return Signal(tt[order], merged, interpolate=True)
    return Signal(t, cols, interpolate=True)


def short_critical(c: Critical) -> str:
    """The deciding sub-formula for a sentence: its text with short numbers, the time to 10 ms, the face."""
    face = f", face {short_numbers(c.face)}" if c.face else ""
    return f"{short_numbers(c.formula)} at t = {c.time:.2f} s{face}" + (", under negation" if c.negated else "")


@dataclass(frozen=True)
class SolverStats:
    """The controller's solves over a run: count, median and 99th percentile time [ms], fallbacks (steps whose
    QP failed and that flew a fallback input) and restarts (steps whose QP failed at the warm start and was solved
    again from the reference, status ``restarted:…``)."""

    steps: int
    median_ms: float | None
    p99_ms: float | None
    fallbacks: int
    restarts: int = 0

    @classmethod
    def of(cls, log: RunLog) -> SolverStats:
        c = log.control
        st = np.asarray(c["solve_time_s"], float)
        restarts = sum(str(s).startswith("restarted:") for s in c["status"]) if "status" in c else 0
        return cls(int(st.size), float(np.median(st) * 1e3) if st.size else None,
                   float(np.percentile(st, 99) * 1e3) if st.size else None, int(np.count_nonzero(c["fallback"])),
                   int(restarts))

    def as_dict(self) -> dict[str, Any]:
        return {"steps": self.steps, "median_ms": self.median_ms, "p99_ms": self.p99_ms, "fallbacks": self.fallbacks,
                "restarts": self.restarts}


@dataclass(frozen=True)
class Verdict:
    """The judgement of one run.

    ``deviation``: δ (L∞ distance of the executed pose from the plan, over the dimensions φ's predicates use);
    ``robustness``: ρ of the executed pose at the plant rate (``robustness_knots``: at the plan's knots);
    ``satisfaction``: three-valued (``satisfied`` ρ > 0, ``violated`` ρ < 0, ``boundary`` ρ = 0; docs/stl.md),
    ``satisfied`` its first value;
    ``disturbance``: the verdict estimator's d̂ against α*·D; ``space_equivalent``: underwater runs only, the
    space-model EKF's d̂ (what the NMPC fed forward) against α*·D_sp, for information; ``verdict``: ``PASS`` iff
    φ is satisfied and d̂ stayed inside, ``UNDECIDED`` at ρ = 0 with d̂ inside, else ``FAIL``; ``reason_code`` and
    ``reason``: why (:func:`~spaceval.validation.metrics.verdict_reason`: ``pass``, ``phi_violated``,
    ``premise_broken``, ``both``, ``boundary``); ``critical``: the sub-formula, time and face that decide ρ;
    ``delivered``: the disturbance the plant's environment applied against the scale asked for (None for a
    log without ``d_true``). The rest describes the run (plant, seed, speed, solver).
    """

    deviation: Deviation
    robustness: float
    robustness_knots: float
    satisfied: bool
    satisfaction: str
    disturbance: DisturbanceCheck
    verdict: str
    reason: str
    plant: str
    platform: str
    plant_config: Any
    seed: Any
    realtime_factor: Any
    wall_time_s: Any
    solver: SolverStats
    space_equivalent: DisturbanceCheck | None = None
    reason_code: str = ""
    critical: Critical | None = None
    delivered: DeliveredScale | None = None

    @property
    def delta(self) -> float:
        """δ, the maximal spatial deviation from the plan."""
        return self.deviation.delta

    @property
    def passed(self) -> bool:
        return self.verdict == "PASS"

    def as_dict(self) -> dict[str, Any]:
        """The run's entry of ``summary.json`` (the keys and order the report and tools read)."""
        d = self.disturbance
        out = {
            "delta": self.deviation.delta, "delta_detail": self.deviation.as_dict(), "robustness": self.robustness,
            "robustness_knots": self.robustness_knots, "satisfied": self.satisfied,
            "satisfaction": self.satisfaction,
            "disturbance_within_bounds": d.within_bounds, "first_exceedance_s": d.first_exceedance_s,
            "first_exceedance_axis": d.first_exceedance_axis, "disturbance": d.as_dict(), "verdict": self.verdict,
            "plant": self.plant, "platform": self.platform, "plant_config": self.plant_config, "seed": self.seed,
            "realtime_factor": self.realtime_factor, "wall_time_s": self.wall_time_s,
            "solver": self.solver.as_dict(), "reason": self.reason, "reason_code": self.reason_code,
            "critical": self.critical.as_dict() if self.critical is not None else None,
            "delivered": self.delivered.as_dict() if self.delivered is not None else None,
        }
        if self.space_equivalent is not None:
            out["space_equivalent_disturbance"] = self.space_equivalent.as_dict()
        return out


def judge(scenario: Scenario, log: RunLog) -> Verdict:
    """Judge the run ``log`` of ``scenario`` (see the module docstring)."""
    sc = scenario
    mission, phi, plan_t, plan_pose = sc.mission, sc.formula, sc.plan_t, sc.plan_pose
    sig = executed_signal(log, plan_t, plan_t, plan_pose)
    dims = sorted({d for r in regions_used(phi) for d in mission.regions[r].dims}, key=POSE_DIMS.index)
    if attitude_predicates(mission, phi):
        dims.append("attitude")  # the geodesic angle to the plan's attitude (validation.metrics)
    plan_cols = {d: plan_pose[:, i] for i, d in enumerate(POSE_DIMS)}
    dev = deviation(sig.t, sig.values, plan_t, plan_cols, dims)
    a = assess(phi, sig, mission.regions)  # ρ at the plant rate and the sub-formula that decides it
    rho_dense = float(a.rho)
    # at the knots: the executed pose at the knot times (nearest log sample; the log is at ≥ 50 Hz)
    idx = np.clip(np.searchsorted(sig.t, plan_t - 1e-9), 0, sig.t.size - 1)
    knots = Signal(plan_t, {d: v[idx] for d, v in sig.values.items()})
    rho_knots = float(robustness(phi, knots, mission.regions)[0])
    est = log.streams[f"estimate/{sc.estimator}"]
    dchk = disturbance_check(est.t, est["d_hat"], sc.platform.D_bar, sc.alpha)
    status = a.satisfaction  # three-valued: ρ > 0 satisfied, ρ < 0 violated, ρ = 0 boundary
    code, reason = verdict_reason(status, dchk, rho_dense, short_critical(a.critical), sc.role)
    delivered = None
    if "d_true" in log.plant:
        delivered = delivered_scale(log.plant.t, log.plant["d_true"], sc.platform.D_bar, sc.alpha,
                                    sc.requested_scale)
    space_eq = None
    if sc.role == "underwater" and "estimate/space" in log.streams:
        e = log.streams["estimate/space"]
        space_eq = disturbance_check(e.t, e["d_hat"], sc.space_platform.D_bar, sc.alpha)
    return Verdict(deviation=dev, robustness=rho_dense, robustness_knots=rho_knots, satisfied=a.satisfied,
                   satisfaction=status, disturbance=dchk, verdict=verdict_of(status, dchk), reason=reason,
                   reason_code=code, critical=a.critical, delivered=delivered,
                   plant=log.meta.get("plant"), platform=sc.platform.name,
                   plant_config=log.meta.get("plant_config"), seed=log.meta.get("seed"),
                   realtime_factor=log.meta.get("realtime_factor"), wall_time_s=log.meta.get("wall_time_s"),
                   solver=SolverStats.of(log), space_equivalent=space_eq)
