"""Metrics of a closed-loop run against its plan, and the validation verdict (paper §VI–VII).

δ_φ, the maximal spatial deviation
----------------------------------
``δ_φ = max_t max_d |s_d(t) − s*_d(t)|`` over the pose dimensions ``d`` that the formula's predicates
use (positions in metres, angles in radians, angle differences on the circle), with the plan ``s*``
interpolated to the executed sample times. This is the L∞ deviation, chosen because every region
predicate's robustness ``min_i (b_i − H_i s)`` has unit rows of ``H`` and so changes by at most the L∞
deviation; min and max preserve that bound, so on a common time grid
``|ρ_φ(exec) − ρ_φ(plan)| ≤ δ_φ``: ``δ_φ < ρ_φ(plan)`` *guarantees* that the executed trajectory
satisfies φ. (The paper's figures show the same comparison, δ ≤ ρ.) Linear predicates with general
coefficients scale the bound by ``‖a‖₁``; :func:`deviation` reports the per-dimension maxima too.

Attitude predicates on SO(3) (:mod:`spaceval.spec.attitude`: pointing cones along world directions,
attitude neighbourhoods) are 1-Lipschitz in the geodesic angle between two attitudes. For them the pseudo-
dimension ``attitude`` measures that angle between the executed quaternion and the plan's (the plan's Euler
angles interpolated linearly between knots, as the planner's model moves, then mapped to SO(3)), so
``δ_φ = max(position L∞ deviation, attitude angle) < ρ`` still implies satisfaction. (A cone around the direction
to a world point, ``point(b, at p, θ)``, also turns with the position, by up to π/(2r) rad per metre at distance r:
for it the implication needs δ scaled by that factor; the 3-D mission uses world directions.)

Disturbance check
-----------------
Per axis j, the estimate ``d̂_j(t)`` is inside ``α·D`` when ``|d̂_j(t)| ≤ α·D̄_j``; reported with the
fraction of time inside and the first exceedance time.

Delivered disturbance scale
---------------------------
What ``--disturbance-scale S`` promises is measured on the executed run, from the plant's true *external*
disturbance ``d_true`` (the environment's wrench in the d-convention: floor field, current and tether, a
campaign's added profile; not model mismatch): per axis ``r_j = max_t |d_true_j(t)| / (α*·D̄_j)`` over the
mission ``[0, t_f]`` (axes with ``D̄_j = 0`` left out), and the delivered scale ``S_del = max_j r_j`` — the
box norm the claim ``d ∈ α*·D`` is stated in (:func:`delivered_scale`). The validation calibrates its plants
in closed loop until ``S_del`` is within a tolerance of S (:mod:`spaceval.validation.delivery`).

Verdict reasons
---------------
:func:`verdict_reason` gives every verdict a code and a sentence: ``pass``; ``phi_violated`` (φ violated while
d̂ stayed inside α*·D — a failure *under the premise*); ``premise_broken`` (d̂ left α*·D: the claim does not
cover the run, whatever φ did); ``both``; ``boundary`` (ρ = 0 with d̂ inside: UNDECIDED).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from spaceval.conventions import WRENCH_AXES as AXES
from spaceval.conventions import euler_branch_near, wrap_angle  # noqa: F401  (re-exported)
from spaceval.models.quaternion import quat_from_euler
from spaceval.spec.attitude import QUAT_DIMS, geodesic_angle
from spaceval.spec.formula import ANGLE_DIMS
from spaceval.spec.robustness import BOUNDARY, SATISFIED, VIOLATED


def interpolate_plan(t_plan: np.ndarray, values: np.ndarray, t: np.ndarray, angle: bool) -> np.ndarray:
    """Plan values at times ``t`` (linear; angles unwrapped first so interpolation takes the short way).

    Times outside the plan are clamped to its first and last knot.
    """
    v = np.unwrap(values) if angle else values
    return np.interp(np.clip(t, t_plan[0], t_plan[-1]), t_plan, v)


@dataclass(frozen=True)
class Deviation:
    delta: float  # δ_φ: max over time of the L∞ deviation over ``dims`` [m or rad]
    time: float  # when it is reached [s]
    dim: str  # which dimension sets it
    per_dim: dict[str, float]  # max |deviation| per dimension
    series: np.ndarray  # L∞ deviation at every executed sample

    def as_dict(self) -> dict:
        return {"delta": self.delta, "time": self.time, "dim": self.dim, "per_dim": self.per_dim}


def deviation(
    t: np.ndarray,
    executed: dict[str, np.ndarray],
    t_plan: np.ndarray,
    plan: dict[str, np.ndarray],
    dims: Sequence[str],
) -> Deviation:
    """δ_φ of an executed trajectory against the plan over ``dims`` (see the module docstring)."""
    if not dims:
        raise ValueError("deviation needs at least one dimension")
    rows = []
    for d in dims:
        if d == "attitude":
            rpy = np.column_stack([interpolate_plan(np.asarray(t_plan), np.asarray(plan[a]), np.asarray(t), True)
                                   for a in ("roll", "pitch", "yaw")])
            q_ref = np.asarray(quat_from_euler(rpy), float).reshape(-1, 4)
            q = np.column_stack([np.asarray(executed[c], float) for c in QUAT_DIMS])
            rows.append(geodesic_angle(q / np.linalg.norm(q, axis=1, keepdims=True), q_ref))
            continue
        ref = interpolate_plan(np.asarray(t_plan), np.asarray(plan[d]), np.asarray(t), d in ANGLE_DIMS)
        diff = np.asarray(executed[d]) - ref
        if d in ANGLE_DIMS:
            diff = wrap_angle(diff)
        rows.append(np.abs(diff))
    dev = np.vstack(rows)
    series = dev.max(axis=0)
    k = int(np.argmax(series))
    return Deviation(
        delta=float(series[k]), time=float(t[k]), dim=dims[int(np.argmax(dev[:, k]))],
        per_dim={d: float(dev[i].max()) for i, d in enumerate(dims)}, series=series,
    )


@dataclass(frozen=True)
class DisturbanceCheck:
    within_bounds: bool  # every axis inside α·D̄ at every sample
    first_exceedance_s: float | None  # earliest time any axis leaves α·D (None if never)
    first_exceedance_axis: str | None
    fraction_inside: dict[str, float]  # per axis, fraction of samples inside
    peak_ratio: dict[str, float]  # per axis, max |d̂_j| / (α D̄_j)
    bound: np.ndarray  # α·D̄ per axis

    def as_dict(self) -> dict:
        return {"within_bounds": self.within_bounds, "first_exceedance_s": self.first_exceedance_s,
                "first_exceedance_axis": self.first_exceedance_axis, "fraction_inside": self.fraction_inside,
                "peak_ratio": self.peak_ratio, "bound": self.bound.tolist()}


def disturbance_check(
    t: np.ndarray, d_hat: np.ndarray, d_bar: np.ndarray, alpha: float, axes: Sequence[str] = AXES,
    t_start: float | None = None,
) -> DisturbanceCheck:
    """Compare estimates ``d_hat`` (n × m) with the box ``α·[−D̄, D̄]`` axis by axis.

    ``t_start`` (optional) ignores samples before it, e.g. the EKF's convergence transient; the report
    says what was checked, the caller decides and records it.
    """
    t = np.asarray(t, float)
    d_hat = np.atleast_2d(np.asarray(d_hat, float))
    bound = alpha * np.asarray(d_bar, float)
    if d_hat.shape[1] != bound.size:
        raise ValueError(f"estimates have {d_hat.shape[1]} axes, the bound {bound.size}")
    mask = np.ones(t.size, bool) if t_start is None else t >= t_start
    tt, dd = t[mask], d_hat[mask]
    inside = np.abs(dd) <= bound[None, :] * (1 + 1e-12)
    all_in = inside.all(axis=1)
    first = None
    first_axis = None
    if not all_in.all():
        k = int(np.argmax(~all_in))
        first = float(tt[k])
        j = int(np.argmax(np.abs(dd[k]) / np.where(bound > 0, bound, np.inf)))
        first_axis = axes[j]
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(bound > 0, np.abs(dd).max(axis=0, initial=0.0) / bound, np.inf)
    return DisturbanceCheck(
        within_bounds=bool(all_in.all()), first_exceedance_s=first, first_exceedance_axis=first_axis,
        fraction_inside={a: float(inside[:, j].mean()) if inside.size else 1.0 for j, a in enumerate(axes)},
        peak_ratio={a: float(ratio[j]) for j, a in enumerate(axes)}, bound=bound,
    )


@dataclass(frozen=True)
class DeliveredScale:
    """The disturbance a run's environment actually applied, against the scale asked for (module docstring):
    ``per_axis`` r_j, ``peak`` max |d_true_j| [N, N·m], ``delivered`` max_j r_j, reached on ``peak_axis`` at
    ``peak_time_s``; ``requested`` S (None: not asked, e.g. a recorded run)."""

    requested: float | None
    delivered: float
    per_axis: dict[str, float]
    peak: dict[str, float]
    peak_axis: str | None
    peak_time_s: float | None

    @property
    def error(self) -> float | None:
        """``S_del / S − 1`` (None when S was not asked or is 0)."""
        if not self.requested:
            return None
        return self.delivered / self.requested - 1.0

    def as_dict(self) -> dict:
        return {"requested": self.requested, "delivered": self.delivered, "per_axis": self.per_axis,
                "peak": self.peak, "peak_axis": self.peak_axis, "peak_time_s": self.peak_time_s,
                "error": self.error}


def delivered_scale(t: np.ndarray, d_true: np.ndarray, d_bar: np.ndarray, alpha: float,
                    requested: float | None = None, axes: Sequence[str] = AXES) -> DeliveredScale:
    """The delivered scale of the true external disturbance ``d_true`` (n, 6) at times ``t`` (n,) against
    ``α·D̄`` (module docstring); ``t`` should cover the mission only (a log with the pre-roll dropped)."""
    t = np.asarray(t, float)
    d = np.atleast_2d(np.asarray(d_true, float))
    D = np.asarray(d_bar, float).reshape(-1)
    if d.shape[1] != D.size or t.shape[0] != d.shape[0]:
        raise ValueError(f"d_true is {d.shape}, t {t.shape}, D̄ {D.shape}: they do not match")
    if not alpha > 0:
        raise ValueError(f"α must be positive, got {alpha:g}")
    peak = np.abs(d).max(axis=0, initial=0.0)
    use = D > 0
    ratio = np.where(use, peak / np.where(use, alpha * D, 1.0), 0.0)
    if not use.any() or d.shape[0] == 0 or not np.any(ratio > 0):  # nothing applied: no peak to name
        return DeliveredScale(None if requested is None else float(requested), 0.0,
                              {a: float(ratio[i]) for i, a in enumerate(axes) if use[i]},
                              {a: float(v) for a, v in zip(axes, peak, strict=True)}, None, None)
    j = int(np.argmax(ratio))
    k = int(np.argmax(np.abs(d[:, j])))
    return DeliveredScale(
        requested=None if requested is None else float(requested), delivered=float(ratio[j]),
        per_axis={a: float(ratio[i]) for i, a in enumerate(axes) if use[i]},
        peak={a: float(v) for a, v in zip(axes, peak, strict=True)}, peak_axis=axes[j], peak_time_s=float(t[k]))


#: verdict reason codes (:func:`verdict_reason`; a recorded run adds ``inconclusive_window`` and
#: ``inconclusive_gap``, :mod:`spaceval.validation.recorded`)
REASON_CODES = ("pass", "phi_violated", "premise_broken", "both", "boundary", "inconclusive_window",
                "inconclusive_gap", "inconclusive_measurements", "inconclusive_wrench")


def verdict_reason(satisfied: bool | str, disturbances: DisturbanceCheck, rho: float,
                   critical: str | None = None, role: str = "underwater") -> tuple[str, str]:
    """(code, sentence) of a run's verdict (module docstring). ``critical``: the deciding sub-formula as text
    (:meth:`spaceval.spec.robustness.Critical.describe`), named in the sentence of a violation."""
    status = satisfied if isinstance(satisfied, str) else (SATISFIED if satisfied else VIOLATED)
    d = disturbances
    phi = "φ_uw" if role == "underwater" else "φ"
    where = f"; decided by {critical}" if critical else ""
    broken = (f"the estimated disturbance left α*·D on {d.first_exceedance_axis} at t = "
              f"{d.first_exceedance_s:.2f} s (peak {max(d.peak_ratio.values(), default=0.0):.3g}× α*·D̄)"
              if not d.within_bounds else "")
    if status == VIOLATED and d.within_bounds:
        return "phi_violated", (f"{phi} violated under the premise (ρ = {rho:.3g} with d̂ inside α*·D throughout): "
                                f"the controller failed a disturbance the claim covers{where}")
    if status == VIOLATED:
        return "both", (f"{phi} violated (ρ = {rho:.3g}){where}, and {broken}: the run is outside the claim's "
                        "premise, so it says nothing about the space mission under α*·D_sp")
    if not d.within_bounds:
        sat = f"{phi} satisfied (ρ = {rho:.3g})" if status == SATISFIED else f"ρ = 0 ({phi} on its boundary)"
        return "premise_broken", (f"premise broken: {broken}; {sat}, but the claim is not covered: the run "
                                  "met more than α*·D")
    if status == BOUNDARY:
        return "boundary", f"ρ = 0: the run is on the boundary of {phi}, neither {phi} nor its negation holds{where}"
    return "pass", (f"{phi} satisfied (ρ = {rho:.3g}) with d̂ inside α*·D throughout: evidence that the space "
                    "mission succeeds under α*·D_sp")


def verdict(satisfied: bool | str, disturbances: DisturbanceCheck) -> str:
    """``PASS`` iff the run satisfied its specification (ρ > 0) and its estimated disturbances stayed within
    α·D; ``UNDECIDED`` when they stayed within α·D but ρ = 0 exactly (``satisfied == 'boundary'``, see
    :func:`spaceval.spec.robustness.satisfaction`: neither φ nor ¬φ is claimed); ``FAIL`` otherwise.
    ``satisfied`` is the three-valued satisfaction or a bool (True: satisfied, False: violated)."""
    status = satisfied if isinstance(satisfied, str) else (SATISFIED if satisfied else VIOLATED)
    if status not in (SATISFIED, VIOLATED, BOUNDARY):
        raise ValueError(f"unknown satisfaction {status!r}")
    if not disturbances.within_bounds or status == VIOLATED:
        return "FAIL"
    return "PASS" if status == SATISFIED else "UNDECIDED"
