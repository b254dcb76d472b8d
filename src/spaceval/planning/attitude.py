"""The planner's attitude model, the linear inner approximations of the attitude predicates, and the plan's
rotation statistics.

Attitude model
--------------
The MILP keeps the paper's M_spL: ZYX Euler angles ``Θ = (roll, pitch, yaw)`` as decoupled double
integrators, the attitude at a knot being ``R(Θ) = Rz(yaw) Ry(pitch) Rx(roll)``. This map from R³ to SO(3) is
smooth everywhere and well defined for any angles (only its inverse is singular, at pitch ±π/2), so every
plan is a valid attitude trajectory, also through the top view where the camera looks straight down. Between
knots the plan moves on the straight segment of Θ (what the double integrator does in one forward-Euler step),
whose body rate ``ω_B = E(roll, pitch) Θ̇`` is bounded and continuous. Pitch is bounded to [−π/2, π/2] in
3-D missions: this covers every attitude (any attitude has Euler angles with pitch in that range) and keeps
the plan from reaching a view by turning pitch past the vertical. Roll and yaw are circular coordinates of
this map (``R(Θ + 2π e_i) = R(Θ)``): their wrapped differences to an aim use the encoder's integer
``n`` (``spaceval.planning.stl_milp``), which is exact. Angles that no predicate uses are held at 0.

Inner approximations (``ρ_MILP ≤ ρ_true``, proved here; tested on random plans)
-----------------------------------------------------------------------------
* ``point(+x, dir d, θ)``: let ``(θ_d, ψ_d)`` with ``Rz(ψ_d) Ry(θ_d) e_x = d`` (:func:`aim_euler`). The camera
  ``c(Θ) = Rz(ψ) Ry(θ) e_x`` does not depend on roll. Turning pitch from θ to θ_d moves c along a great circle
  by exactly ``|θ − θ_d|``; turning yaw by ``δψ = wrap(ψ_d − ψ)`` then moves it along the parallel of latitude
  θ_d, an arc of length ``cos θ_d·|δψ|``, which is at least the great-circle distance. So
  ``∠(c, d) ≤ |θ − θ_d| + cos θ_d |δψ|`` for every Θ, and ``θ − |θ − θ_d| − cos θ_d |δψ|`` — a minimum of four
  affine terms (no binaries) — is a lower bound of the robustness; it is exact when the plan aims exactly, and
  at the poles (``cos θ_d = 0``: looking straight down or up) it is exact for any yaw.
* ``point(b, dir d, θ)`` with another body axis b, and ``near(q_ref, θ)``: with an aim attitude
  ``R_a = R(Θ_a)`` (``R_a b = d``: the shortest rotation taking b to d; or ``q_ref``), the triangle inequality of
  the geodesic metric and its bi-invariance give ``∠(R(Θ), R_a) ≤ |δroll| + |δpitch| + |δyaw|``
  (``R(Θ) = Rz Ry Rx`` changes one factor at a time, each change a rotation by that angle), and
  ``∠(R b, d) ≤ ∠(R, R_a)``: ``θ − Σ|δ|`` (eight affine terms) is a lower bound.

Both bounds are concave in Θ, so on the straight segment between two knots the bound is at least the smaller
end value: with :func:`~spaceval.spec.formula.widen_for_knots` the MILP's ρ is also a lower bound of the true
robustness *between* the knots (what the certification's dense check measures).

Not encoded (clear errors): attitude predicates under negation (a lower bound of ``angle − θ`` would need an
upper bound of the angle's complement, which is not concave), and ``point(..., at p, θ)`` (the line of sight
depends on the position nonlinearly); both are evaluated exactly by :mod:`spaceval.spec.attitude`.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from itertools import product
from typing import Any

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.models.quaternion import euler_rates_to_body, quat_from_euler, quat_to_euler
from spaceval.spec.attitude import AttitudeNear, Pointing, aim_euler, geodesic_angle, signal_quaternions
from spaceval.spec.formula import Formula

Aff = Any  # spaceval.planning.stl_milp.Aff (not imported: that module imports this one)


def dims_of(f: Formula) -> set[str]:
    """The Euler angles the MILP's inner approximation of ``f`` uses."""
    if isinstance(f, Pointing):
        return {"pitch", "yaw"} if _is_x(f.axis) else {"roll", "pitch", "yaw"}
    if isinstance(f, AttitudeNear):
        return {"roll", "pitch", "yaw"}
    return set()


def _is_x(axis: tuple[float, ...]) -> bool:
    a = np.asarray(axis, float)
    a = a / np.linalg.norm(a)
    return bool(abs(a[0] - 1.0) < 1e-12)


def shortest_rotation(b: np.ndarray, d: np.ndarray) -> np.ndarray:
    """Unit quaternion of the shortest rotation taking unit vector ``b`` to unit vector ``d``."""
    b = b / np.linalg.norm(b)
    d = d / np.linalg.norm(d)
    c = float(np.dot(b, d))
    if c < -1 + 1e-12:  # opposite: rotate by π about any axis orthogonal to b
        axis = np.cross(b, [1.0, 0.0, 0.0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(b, [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return np.array([0.0, *axis])
    q = np.array([1.0 + c, *np.cross(b, d)])
    return q / np.linalg.norm(q)


def lower_bound_terms(f: Formula, k: int, dim_term: Callable[[str, int], Aff],
                      delta: Callable[[str, float, int], Aff], aff_const: Callable[[float], Aff]) -> list[Aff]:
    """Affine terms whose minimum is a lower bound of ρ_f at knot k (module docstring).

    ``dim_term(name, k)`` is the Euler angle's term, ``delta(name, c, k)`` its wrapped difference ``s − c``
    (circular roll and yaw), ``aff_const(c)`` a constant term.
    """
    if isinstance(f, Pointing):
        if f.at_point:
            raise SpacevalError(f"the planner cannot encode {f} (pointing at a point depends on the position "
                                "nonlinearly): use a world direction, point(b, dir d, θ), in the mission")
        d = np.asarray(f.target, float)
        if _is_x(f.axis):
            pitch_d, yaw_d = aim_euler(d)
            dp = dim_term("pitch", k).shift(-pitch_d)
            cy = math.cos(pitch_d)
            parts = [dp]
            if cy > 1e-12:
                dy = delta("yaw", yaw_d, k)
                parts.append(_scale(dy, cy))
            return _abs_sum_terms(f.angle, parts, aff_const)
        q_aim = shortest_rotation(np.asarray(f.axis, float), d)
        return _near_terms(f.angle, q_aim, k, dim_term, delta, aff_const)
    if isinstance(f, AttitudeNear):
        q = np.asarray(f.q, float)
        return _near_terms(f.angle, q / np.linalg.norm(q), k, dim_term, delta, aff_const)
    raise TypeError(f"not an attitude predicate: {f!r}")


def _near_terms(theta: float, q_aim: np.ndarray, k: int, dim_term, delta, aff_const) -> list[Aff]:
    roll_a, pitch_a, yaw_a = (float(v) for v in np.asarray(quat_to_euler(q_aim)))
    parts = [delta("roll", roll_a, k), dim_term("pitch", k).shift(-pitch_a), delta("yaw", yaw_a, k)]
    return _abs_sum_terms(theta, parts, aff_const)


def _scale(a: Aff, c: float) -> Aff:
    lo, hi = sorted((c * a.lo, c * a.hi))
    return type(a)({j: c * v for j, v in a.coefs.items()}, c * a.const, lo, hi)


def _abs_sum_terms(theta: float, parts: list[Aff], aff_const) -> list[Aff]:
    """``θ − Σ_i |e_i|`` as the affine terms ``θ − Σ_i s_i e_i`` over every sign vector s (their min). Constant
    parts are folded in as |const|."""
    const = theta
    var = []
    for p in parts:
        if p.coefs:
            var.append(p)
        else:
            const -= abs(p.const)
    if not var:
        return [aff_const(const)]
    out = []
    for signs in product((1.0, -1.0), repeat=len(var)):
        acc = aff_const(const)
        for s, p in zip(signs, var, strict=True):
            acc = _add(acc, _scale(p, -s))
        out.append(acc)
    return out


def _add(a: Aff, b: Aff) -> Aff:
    coefs = dict(a.coefs)
    for j, v in b.coefs.items():
        coefs[j] = coefs.get(j, 0.0) + v
    return type(a)(coefs, a.const + b.const, a.lo + b.lo, a.hi + b.hi)


# --- rotation statistics of a plan ----------------------------------------------------------------------------


# a plan is a defect if it turns more than this factor times (plus ROTATION_SLACK) the geodesic path through its
# own view attitudes: the Euler-straight segments of the model are not geodesics (about 5 % longer on the 3-D
# mission's diagonal turns), and the plan may drift inside a cone; a needless full turn adds 2π
ROTATION_FACTOR = 1.25
ROTATION_SLACK = 0.1  # [rad]


@dataclass(frozen=True)
class RotationStats:
    total_rad: float  # ∫ |ω_B| dt of the plan (straight Euler segments between knots) [rad]
    max_rate_rad_s: float  # max |ω_B| [rad/s]
    shortest_rad: float  # geodesic path through the plan's start, view and end attitudes [rad]
    cone_lower_bound_rad: float  # what any plan visiting the same views in the same order must turn [rad]
    waypoints: list[dict[str, Any]]
    within_bound: bool  # total ≤ ROTATION_FACTOR · shortest + ROTATION_SLACK

    def as_dict(self) -> dict[str, Any]:
        return {"total_rotation_rad": self.total_rad, "max_rate_rad_s": self.max_rate_rad_s,
                "shortest_path_rad": self.shortest_rad, "cone_lower_bound_rad": self.cone_lower_bound_rad,
                "bound": f"total ≤ {ROTATION_FACTOR:g} × shortest + {ROTATION_SLACK:g} rad",
                "within_bound": self.within_bound, "waypoints": self.waypoints}


def dense_attitudes(t: np.ndarray, rpy: np.ndarray, substeps: int = 20) -> tuple[np.ndarray, np.ndarray,
                                                                                   np.ndarray]:
    """The plan's attitude between knots: times, quaternions and body rates on ``substeps`` points per segment
    (Euler angles linear between knots, ``ω_B = E(roll, pitch) Θ̇``)."""
    rpy = np.asarray(rpy, float)
    n = t.size
    if n < 2:
        return t.copy(), np.asarray(quat_from_euler(rpy)).reshape(-1, 4), np.zeros((n, 3))
    s = np.linspace(0.0, 1.0, substeps, endpoint=False)
    tt = (t[:-1, None] + s[None, :] * np.diff(t)[:, None]).ravel()
    tt = np.append(tt, t[-1])
    ang = np.column_stack([np.interp(tt, t, rpy[:, i]) for i in range(3)])
    rates = np.diff(rpy, axis=0) / np.diff(t)[:, None]
    seg = np.minimum(np.searchsorted(t, tt, side="right") - 1, n - 2)
    w = np.asarray(euler_rates_to_body(ang, rates[seg]))
    return tt, np.asarray(quat_from_euler(ang)), w


def rotation_stats(t: np.ndarray, rpy: np.ndarray, waypoint_knots: list[tuple[int, str]],
                   cone_bound: float) -> RotationStats:
    """Rotation of a plan (knot times ``t``, Euler angles ``rpy`` (n, 3)) against the geodesic through its
    ``waypoint_knots`` ((knot, label), in time order)."""
    tt, _, w = dense_attitudes(t, rpy)
    # midpoint rule on every sub-interval, with the rate of the segment it lies in (exact for pure turns)
    rpy = np.asarray(rpy, float)
    rates = np.diff(rpy, axis=0) / np.diff(t)[:, None]
    tm = 0.5 * (tt[1:] + tt[:-1])
    seg = np.minimum(np.searchsorted(t, tm, side="right") - 1, t.size - 2)
    ang = np.column_stack([np.interp(tm, t, rpy[:, i]) for i in range(3)])
    wm = np.linalg.norm(np.asarray(euler_rates_to_body(ang, rates[seg])), axis=1)
    total = float(np.sum(wm * np.diff(tt)))
    speed = np.concatenate([np.linalg.norm(w, axis=1), wm])
    q = np.asarray(quat_from_euler(np.asarray(rpy, float)))
    ks = [k for k, _ in waypoint_knots]
    shortest = float(sum(geodesic_angle(q[a][None], q[b])[0] for a, b in zip(ks[:-1], ks[1:], strict=True)))
    wps = [{"knot": int(k), "t": float(t[k]), "label": lab} for k, lab in waypoint_knots]
    return RotationStats(total, float(speed.max(initial=0.0)), shortest, cone_bound, wps,
                         bool(total <= ROTATION_FACTOR * shortest + ROTATION_SLACK))


def plan_rotation(plan: Any, mission: Any) -> RotationStats:
    """:func:`rotation_stats` of a :class:`~spaceval.planning.planner.PlanResult`: waypoints are the first and last
    knot and the middle knot of every visit (a run of knots where the region holds) of each region with an
    attitude condition; the cone bound sums ``∠(d_i, d_j) − θ_i − θ_j`` over consecutive visits' pointing
    directions (start and end count as visits of their region)."""
    from spaceval.spec.formula import InRegion, regions_used
    from spaceval.spec.robustness import Evaluator

    ev = Evaluator(plan.signal(), mission.regions)
    visits: list[tuple[int, str]] = []
    for name in regions_used(mission.spec):
        reg = mission.regions[name]
        if not reg.attitude:
            continue
        ok = ev.rho(InRegion(name)) >= 0
        k = 0
        while k < ok.size:
            if ok[k]:
                j = k
                while j + 1 < ok.size and ok[j + 1]:
                    j += 1
                visits.append(((k + j) // 2, name))
                k = j + 1
            else:
                k += 1
    visits.sort()
    n = plan.t.size
    wps = [(0, "start")] + [v for v in visits if 0 < v[0] < n - 1] + [(n - 1, "end")]
    # cone lower bound on the camera's travel between consecutive pointing visits
    cones = []
    for k, name in [(0, mission.initial), *visits, (n - 1, mission.final)]:
        reg = mission.regions.get(name) if name else None
        pts = [a for a in (reg.attitude if reg else ()) if isinstance(a, Pointing) and not a.at_point]
        if pts:
            cones.append((k, pts[0]))
    cones.sort(key=lambda c: c[0])
    lb = 0.0
    for (_, a), (_, b) in zip(cones[:-1], cones[1:], strict=True):
        da, db = np.asarray(a.target, float), np.asarray(b.target, float)
        ang = math.atan2(np.linalg.norm(np.cross(da, db)), float(np.dot(da, db)))
        lb += max(0.0, ang - a.angle - b.angle)
    return rotation_stats(plan.t, plan.pose()[:, 3:6], wps, lb)


__all__ = ["RotationStats", "dims_of", "lower_bound_terms", "plan_rotation", "rotation_stats", "dense_attitudes",
           "signal_quaternions", "shortest_rotation"]
