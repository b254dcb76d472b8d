"""A disturbance scale that means what it says: closed-loop calibration of a run's environment, and the current's
heading (fixed, along- or cross-track, or the adversarial one).

Why calibrate
-------------
``--disturbance-scale S`` asks for an environment whose true external disturbance peaks at ``S·α*·D̄`` in the
box norm (:func:`~spaceval.validation.metrics.delivered_scale`). The plants' disturbance builders
(:mod:`spaceval.sim.sizing`) size it *before* the run: the current on the planned motion, the floor field over the
whole floor. The executed motion differs from the plan (it lags, it is pushed), the floor's peak lies where the
robot may not go and the current varies slowly, so the delivered peak differed from S by up to −52 % / +3 % (S
= 0.5 on the planar mission; docs/validation.md). :func:`calibrate` closes the loop: fly with the builders'
scale ``s_k``, measure the delivered scale ``r_k`` on the executed run, and correct ``s_k`` until ``|r_k/S − 1|
≤ tol`` (default 1 %, so the ±3 % promise holds with room): first ``s₁ = s₀·S/r₀`` (exact if r is proportional
to s), then the secant through the last two points (r is close to affine in s: the tether adds an offset).
Every run is deterministic for a seed, so the iteration converges to the same run each time; the run judged is
the last one flown, whose delivered scale is reported with the whole history. Cost: one run per iteration,
typically 2–3 (docs/validation.md measures it); the NMPC is built once (:class:`ControllerPool`).

A tolerance that cannot be met (the tether alone exceeds S, or the delivered scale does not respond to s) is
not hidden: the run is judged, ``converged`` is False and the summary says so.

The current's heading
---------------------
:class:`~spaceval.mission.environment.CurrentSpec` gives it in degrees or by name: :func:`track_heading` is the
plan's main horizontal direction of travel; ``adversarial`` flies every one of ``search_headings`` evenly spaced
headings, each with up to two calibration runs (so that all are compared at the delivered S, within a few per
cent), and keeps the one whose run has the lowest executed ρ (ties: the larger δ), which :func:`search_heading`
returns with the table of all headings; its run is then calibrated to the tolerance (no further run when the
search already got there).
"""

from __future__ import annotations

import logging
import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.mission.environment import CurrentSpec
from spaceval.sim.runner import RunLog
from spaceval.validation.metrics import DeliveredScale, delivered_scale
from spaceval.validation.scenario import Knots, Scenario

logger = logging.getLogger(__name__)

#: the default tolerance of the calibration, |S_del/S − 1| (the promise is ±3 %)
DEFAULT_TOL = 0.01
#: the most runs a calibration flies
DEFAULT_MAX_ITER = 6


def delivered_of(sc: Scenario, log: RunLog, requested: float | None = None) -> DeliveredScale:
    """The delivered scale of a run ``log`` of ``sc`` (its plant's ``d_true`` over the mission)."""
    req = sc.requested_scale if requested is None else requested
    return delivered_scale(log.plant.t, log.plant["d_true"], sc.platform.D_bar, sc.alpha, req)


@dataclass
class Calibration:
    """The calibrated run: the scenario and log flown last, its delivered scale, and the iterations as
    ``(sizing scale, delivered scale)`` pairs."""

    scenario: Scenario
    log: RunLog
    delivered: DeliveredScale
    iterations: list[tuple[float, float]] = field(default_factory=list)
    #: delivered within the tolerance (None: nothing was asked, S = 0 or a nominal plant)
    converged: bool | None = True
    tolerance: float = DEFAULT_TOL
    calibrated: bool = True

    def as_dict(self) -> dict[str, Any]:
        """The run's ``delivered`` entry of ``summary.json``."""
        return {**self.delivered.as_dict(), "calibrated": self.calibrated, "converged": self.converged,
                "tolerance": self.tolerance,
                "iterations": [{"sizing_scale": s, "delivered": r} for s, r in self.iterations]}


def _next_scale(hist: list[tuple[float, float]], target: float) -> float:
    """The next sizing scale. Once runs below and above the target are known, the linear interpolation between
    the closest of each (kept strictly inside them: a closed loop with saturation is not smooth, so a secant of
    the last two points can run off); before that the secant through the last two points, or the proportional
    correction — kept positive and within a factor of 4 of the last scale."""
    s, r = hist[-1]
    below = [p for p in hist if p[1] < target]
    above = [p for p in hist if p[1] > target]
    if below and above:
        (s0, r0), (s1, r1) = max(below, key=lambda p: p[1]), min(above, key=lambda p: p[1])
        lo, hi = sorted((s0, s1))
        nxt = s0 + (target - r0) * (s1 - s0) / (r1 - r0)
        if not lo < nxt < hi or any(abs(nxt - p[0]) <= 1e-9 * max(1.0, nxt) for p in hist):
            nxt = 0.5 * (s0 + s1)
        return float(nxt)
    nxt = s * target / r
    if len(hist) >= 2:
        s0, r0 = hist[-2]
        if abs(r - r0) > 1e-12 * max(r, r0) and abs(s - s0) > 0:
            slope = (r - r0) / (s - s0)
            if slope > 0:
                nxt = s + (target - r) / slope
    return float(min(max(nxt, s / 4.0), s * 4.0))


def calibrate(make: Callable[[float], Scenario], requested: float, fly_fn: Callable[[Scenario], RunLog], *,
              tol: float = DEFAULT_TOL, max_iter: int = DEFAULT_MAX_ITER, enabled: bool = True,
              history: list[tuple[float, float]] | None = None, warn: bool = True) -> Calibration:
    """Fly ``make(s)`` (a scenario whose plant is sized with scale ``s``) with ``fly_fn`` until its delivered
    scale is within ``tol`` of ``requested`` (module docstring). ``enabled=False`` (or S = 0) flies once with
    ``s = S`` and only measures. ``history``: ``(s, delivered)`` pairs already flown (an earlier, shorter
    calibration of the same runs): the iteration goes on from them; ``max_iter`` counts them. ``warn``: warn
    when S cannot be delivered (the heading search's short calibrations do not: their runs are recorded)."""
    if not (tol > 0 and max_iter >= 1):
        raise SpacevalError(f"calibration needs tol > 0 and max_iter ≥ 1, got {tol:g}, {max_iter}")
    S = float(requested)
    hist: list[tuple[float, float]] = list(history or [])
    s = _next_scale(hist, S) if hist and hist[-1][1] > 0 else S

    def build(scale: float) -> Scenario:
        sc = make(scale)  # a nominal plant asks for no scale (requested_scale None): it stays so
        return sc if sc.requested_scale is None else replace(sc, requested_scale=S)

    while True:
        sc = build(s)
        log = fly_fn(sc)
        d = delivered_of(sc, log)
        hist.append((s, d.delivered))
        logger.debug("calibrate %s: sizing scale %.6g → delivered %.6g (asked %.6g)", sc.role, s, d.delivered, S)
        if not enabled or S == 0.0 or sc.requested_scale is None:
            # not calibrated: converged says whether S was met anyway (None when nothing was asked: S = 0, nominal)
            met = None if (S == 0.0 or sc.requested_scale is None) else abs(d.delivered / S - 1) <= tol
            return Calibration(sc, log, d, hist, converged=met, tolerance=tol, calibrated=False)
        if abs(d.delivered / S - 1.0) <= tol:
            return Calibration(sc, log, d, hist, True, tol)
        if len(hist) >= max_iter or d.delivered <= 0.0:
            break
        s = _next_scale(hist, S)
    # not converged: keep the run closest to S (the last one flown is judged only if it is that run)
    best = min(range(len(hist)), key=lambda i: abs(hist[i][1] / S - 1.0))
    if best != len(hist) - 1:
        sc = build(hist[best][0])
        log = fly_fn(sc)
        d = delivered_of(sc, log)
    why = ("no disturbance was delivered" if d.delivered <= 0.0 else
           f"after {len(hist)} runs the closest is {d.delivered:.4g} ({100 * (d.delivered / S - 1):+.1f} %)")
    if warn:
        warnings.warn(f"{sc.role} run: the disturbance scale {S:g} could not be delivered within ±{100 * tol:g} % "
                      f"({why}); the run is judged with the delivered scale it had", stacklevel=2)
    return Calibration(sc, log, d, hist, converged=False, tolerance=tol)


def track_heading(knots: Knots) -> float:
    """The plan's main horizontal direction of travel [rad, world, from +x towards +y]: the principal axis of its
    horizontal positions, pointing from the start towards the end (or towards the farthest point of a closed
    path). 0 for a plan that does not move horizontally."""
    p = np.asarray(knots.pos, float)[:, :2]
    c = p - p.mean(axis=0)
    if not np.any(np.abs(c) > 1e-9):
        return 0.0
    w, v = np.linalg.eigh(c.T @ c)
    e = v[:, int(np.argmax(w))]
    ahead = p[-1] - p[0]
    if np.linalg.norm(ahead) < 1e-6:
        ahead = p[int(np.argmax(np.linalg.norm(p - p[0], axis=1)))] - p[0]
    if float(e @ ahead) < 0:
        e = -e
    return float(math.atan2(e[1], e[0]))


def fixed_heading(spec: CurrentSpec, knots: Knots) -> float | None:
    """The heading [rad] a spec names without a search (degrees, along- or cross-track); None for adversarial."""
    if spec.mode == "fixed":
        return math.radians(float(spec.heading))
    if spec.mode == "adversarial":
        return None
    along = track_heading(knots)
    return along if spec.mode == "along-track" else along + math.pi / 2.0


def current_options(spec: CurrentSpec, heading_rad: float) -> dict[str, Any]:
    """The plant options (:func:`~spaceval.sim.registry.disturbance_plant_config`) of a current along
    ``heading_rad`` with the spec's profile."""
    return {"current_direction_w": (math.cos(heading_rad), math.sin(heading_rad), 0.0), "heading_rad": heading_rad,
            "variation": spec.variation, "periods_s": spec.periods_s}


@dataclass(frozen=True)
class HeadingTrial:
    """One heading of the adversarial search and how its run scored (at its delivered scale)."""

    heading_deg: float
    rho: float
    delta: float
    verdict: str
    delivered: float
    runs: int

    def as_dict(self) -> dict[str, Any]:
        return {"heading_deg": self.heading_deg, "rho": self.rho, "delta": self.delta, "verdict": self.verdict,
                "delivered": self.delivered, "runs": self.runs}


def search_heading(fly_at: Callable[[float], Calibration], n: int, judge_fn: Callable[[Scenario, RunLog], Any]
                   ) -> tuple[float, list[HeadingTrial], Calibration]:
    """The adversarial heading [rad] of ``n`` evenly spaced ones: ``fly_at(heading_rad)`` flies a run along it
    (the pipeline gives each heading up to two runs of :func:`calibrate`, so the headings are compared at the same
    delivered scale, not at whatever their sizing happened to deliver); the lowest executed ρ wins, ties broken
    by the larger δ. Returns the heading, every heading's trial and the winner's calibrated run (the run judged
    when it delivered S, so the winner is not flown again)."""
    trials: list[HeadingTrial] = []
    cals: list[Calibration] = []
    for k in range(n):
        h = 2.0 * math.pi * k / n
        cal = fly_at(h)
        v = judge_fn(cal.scenario, cal.log)
        cals.append(cal)
        trials.append(HeadingTrial(round(math.degrees(h), 6), float(v.robustness), float(v.delta), v.verdict,
                                   cal.delivered.delivered, len(cal.iterations)))
        logger.info("          heading %5.1f°: ρ = %.4g, δ = %.4g, %s (delivered %.3g)", trials[-1].heading_deg,
                    v.robustness, v.delta, v.verdict, cal.delivered.delivered)
    worst = min(range(n), key=lambda i: (trials[i].rho, -trials[i].delta))
    return math.radians(trials[worst].heading_deg), trials, cals[worst]
