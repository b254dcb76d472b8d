"""Disturbance builders: the plant configuration parts whose *external* disturbance peaks at ``S·α·D̄``.

One function per plant kind sizes that kind's external disturbance (the plant registry,
:mod:`spaceval.sim.registry`, names it for each platform):

* :func:`floor_plant_config` — ATMOS (planar space platform): the floor field's peak force ``max |F|`` over the
  floor equals ``S·α·min(D̄_Fx, D̄_Fy)`` [N] (a horizontal vector of that length fits the box in every direction).
* :func:`current_plant_config` — BlueROV2 (underwater platform): a current along ``current_direction_w``
  (horizontal, world) sized **for the motion the robot will fly**: its peak speed ``s*`` is the smallest speed
  at which the disturbance the current adds to still water — on the plant's (mismatched) hydrodynamics, at the
  states of ``plan_states`` (the mapped underwater plan: pose and body twist per sample) — peaks, over the
  samples and over the six axes of the box, at exactly ``S·α·D̄_j`` on one axis j and within ``S·α·D̄`` on every
  other (:func:`current_speed_for_peak`). The added disturbance is the plant's own ``Δφ`` (drag, Coriolis and
  added-mass terms of the velocity relative to the water, :func:`~spaceval.sim.bluerov_water.current_wrench`)
  in the d-convention (force in the world frame, torque in the body frame, as the EKF estimates it), for a
  steady current. Because quadratic drag grows with the speed through the water, a robot moving upstream at
  0.15 m/s meets ≈ 2.7× the drag of the same current at rest (the 3-D plan, docs/validation.md). Without
  ``plan_states`` the same rule is applied to the robot at rest, level, with heading ``heading_rad`` (plant
  files sized without a plan: YAML ``plant: {disturbance: …}``). The mean current is ``s*/(1 + variation)`` and
  the slow variation stays within ``s*``.

Model mismatch, actuator errors, tether and sensor noise come *on top* (defaults: :data:`ATMOS_MISMATCH` …
:data:`BLUEROV_THRUSTERS`; the tether is on by default for the BlueROV): the EKFs see all of it, which is
what a real validation run faces.

Every builder has the signature ``(platform, D, scale, alpha, common, notes, **options) -> PlantConfig`` with
``common`` the fields every plant configuration shares (kind, platform file, rate, seeds) and ``notes`` the
provenance so far; ``options`` are the keyword options of
:func:`~spaceval.sim.registry.disturbance_plant_config`.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from scipy.optimize import brentq

from spaceval.conventions import WRENCH_AXES
from spaceval.errors import SpacevalError
from spaceval.models.hydrodynamics import UnderwaterModel
from spaceval.models.quaternion import quat_from_euler, rotmat_c
from spaceval.platforms.loader import Platform
from spaceval.sim.bluerov_water import current_wrench, true_params
from spaceval.sim.config import (
    CurrentConfig,
    FloorFieldConfig,
    MismatchConfig,
    PlantConfig,
    SensorConfig,
    TetherConfig,
    ThrusterConfig,
)

#: Default plant/model mismatch of the ATMOS plant: full tanks (17.8 kg vs the planner's 16.8 kg),
#: inertia +5 %; valves with a 10 ms lag and 3 % thrust spread.
ATMOS_MISMATCH = MismatchConfig(mass_scale=17.8 / 16.8, inertia_scale=1.05)
ATMOS_THRUSTERS = ThrusterConfig(lag_tau_s=0.01, gain_std=0.03)
#: Default mismatch of the BlueROV2 plant (brief / paper §VII: CB/CG mismatch drives τ_y): CB 5 mm
#: forward, damping ×1.2, added mass ×0.9, mass +2 %; T200 spin-up lag 50 ms, 2 % thrust spread.
BLUEROV_MISMATCH = MismatchConfig(mass_scale=1.02, added_mass_scale=0.9, linear_damping_scale=1.2,
                                  quadratic_damping_scale=1.2, cb_offset_m=(0.005, 0.0, 0.0))
BLUEROV_THRUSTERS = ThrusterConfig(lag_tau_s=0.05, gain_std=0.02)


def floor_plant_config(platform: Platform, D: np.ndarray, scale: float, alpha: float, common: dict[str, Any],
                       notes: list[tuple[str, Any]], *, mismatch: MismatchConfig | None = None,
                       thrusters: ThrusterConfig | None = None, sensor: SensorConfig | None = None,
                       tether: TetherConfig | None = None, **_: Any) -> PlantConfig:
    """ATMOS on its floor: the floor field peaks at ``S·α·min(D̄_Fx, D̄_Fy)`` (module docstring)."""
    peak = scale * alpha * float(min(D[0], D[1]))
    notes.append(("floor_peak_force_n", peak))
    return PlantConfig(
        **common, mismatch=mismatch or ATMOS_MISMATCH, thrusters=thrusters or ATMOS_THRUSTERS,
        sensor=sensor or SensorConfig(), floor=FloorFieldConfig(peak_force_n=peak),
        tether=tether or TetherConfig(enabled=False), notes=tuple(notes))


def rest_states(heading_rad: float = 0.0) -> np.ndarray:
    """One state (1, 13) of the robot at rest, level, at the origin with heading ``heading_rad`` [rad]."""
    x = np.zeros((1, 13))
    x[0, 3:7] = quat_from_euler(np.array([[0.0, 0.0, float(heading_rad)]]))[0]
    return x


def _added_function(model: UnderwaterModel, n: int) -> ca.Function:
    """(x (13, n), v_c (3, 1)) -> the added disturbance (6, n) of :func:`current_added_disturbance`."""
    x, vc = ca.SX.sym("x", 13), ca.SX.sym("vc", 3)
    dphi = ca.vertsplit(current_wrench(model, x, vc, ca.SX.zeros(3)))
    R = rotmat_c(ca.vertsplit(x[3:7]))
    d = ca.vertcat(*[R[i][0] * dphi[0] + R[i][1] * dphi[1] + R[i][2] * dphi[2] for i in range(3)], *dphi[3:6])
    f = ca.Function("current_added", [x, vc], [d])
    return f.map(n)


def current_added_disturbance(model: UnderwaterModel, states: Any, current_w: Any) -> np.ndarray:
    """What a steady current ``current_w`` [m/s, world] adds to the disturbance on the vehicle ``model`` (built
    without current) at each state of ``states`` (n, 13) ``[p, q, v_B, ω_B]`` (velocities over ground): (n, 6)
    in the d-convention, ``[R(q) Δφ_F, Δφ_τ]`` [N world, N·m body], with ``Δφ`` the plant's own current wrench
    (:func:`~spaceval.sim.bluerov_water.current_wrench`; no current acceleration)."""
    X = np.atleast_2d(np.asarray(states, float))
    f = _added_function(model, X.shape[0])
    return np.asarray(f(X.T, np.asarray(current_w, float).reshape(3, 1))).T


def current_speed_for_peak(model: UnderwaterModel, states: Any, direction_w: Any, d_bar: Any,
                           fraction: float) -> tuple[float, int, int]:
    """The smallest current speed ``s`` [m/s] along the unit ``direction_w`` (world) at which the disturbance it
    adds (:func:`current_added_disturbance`) at ``states`` peaks at ``fraction``·D̄ on some axis of the box
    ``d_bar`` (6,): ``max_{i,j} |d_ij(s)| / D̄_j = fraction`` (axes with D̄_j = 0 are left out).

    Returns ``(s, i, j)``: the speed, and the sample and axis where the peak is reached. The peak ratio is 0 at
    s = 0 and grows with s (checked in the tests; drag grows with the relative speed): the bracket is doubled
    from 0.05 m/s until it passes ``fraction``, an 8-interval scan finds the first crossing and Brent's method
    refines it (to 1e-9 m/s): ≈ 20 evaluations of all samples, ≈ 1 s for the 3-D plan's 1892 samples.
    """
    e = np.asarray(direction_w, float)
    e = e / np.linalg.norm(e)
    D = np.asarray(d_bar, float).reshape(6)
    axes = np.flatnonzero(D > 0)
    if fraction <= 0.0:
        return 0.0, 0, int(axes[0])
    X = np.atleast_2d(np.asarray(states, float))
    f = _added_function(model, X.shape[0])
    XT = ca.DM(X.T)  # converted once (a NumPy argument is converted on every call)

    def ratios(s: float) -> np.ndarray:
        return np.abs(f(XT, ca.DM(s * e)).full().T[:, axes]) / D[axes]

    def g(s: float) -> float:
        return float(ratios(s).max()) - fraction

    hi = 0.05
    while g(hi) < 0.0:
        hi *= 2.0
        if hi > 100.0:
            raise SpacevalError(f"no current below 100 m/s makes a disturbance of {fraction:g}·D̄ on this robot")
    grid = np.linspace(0.0, hi, 9)
    k = next(i for i in range(1, grid.size) if g(grid[i]) >= 0.0)
    s = float(grid[k]) if g(grid[k]) == 0.0 else float(brentq(g, grid[k - 1], grid[k], xtol=1e-9))
    r = ratios(s)
    i, jj = np.unravel_index(int(np.argmax(r)), r.shape)
    return float(s), int(i), int(axes[jj])


def current_plant_config(platform: Platform, D: np.ndarray, scale: float, alpha: float, common: dict[str, Any],
                         notes: list[tuple[str, Any]], *, current_direction_w: Any = (1.0, 0.0, 0.0),
                         heading_rad: float = 0.0, variation: float = 0.1, plan_states: Any = None,
                         periods_s: tuple[float, float] | None = None,
                         mismatch: MismatchConfig | None = None, thrusters: ThrusterConfig | None = None,
                         sensor: SensorConfig | None = None, tether: TetherConfig | None = None) -> PlantConfig:
    """BlueROV2 in water: a current whose added disturbance peaks at ``S·α·D̄`` over ``plan_states`` (n, 13)
    (None: the robot at rest with heading ``heading_rad``); see the module docstring."""
    if platform.hydro is None:
        raise SpacevalError(f"platform '{platform.name}' has no hydrodynamic block (not an underwater platform)")
    mm = mismatch or BLUEROV_MISMATCH
    rb, hydro = true_params(platform.rigid_body, platform.hydro, mm)
    e_w = np.asarray(current_direction_w, float)
    if abs(e_w[2]) > 1e-12 or np.linalg.norm(e_w) == 0:
        raise SpacevalError("current_direction_w must be a non-zero horizontal vector")
    e_w = e_w / np.linalg.norm(e_w)
    if plan_states is None:
        states, sized_on = rest_states(heading_rad), "rest"
    else:
        states, sized_on = np.atleast_2d(np.asarray(plan_states, float)), "plan"
        if states.ndim != 2 or states.shape[1] != 13 or states.shape[0] == 0 or not np.all(np.isfinite(states)):
            raise SpacevalError(f"plan_states must be a finite (n, 13) array of states, got shape {states.shape}")
    fraction = scale * alpha
    s_peak, i, j = current_speed_for_peak(UnderwaterModel(rb, hydro), states, e_w, D, fraction)
    mean = s_peak / (1.0 + variation)
    notes += [("current_sized_on", sized_on), ("current_peak_axis", WRENCH_AXES[j]),
              ("current_target_drag_n", fraction * float(D[j])), ("current_peak_speed_mps", s_peak),
              ("current_mean_speed_mps", mean), ("current_heading_rad", float(heading_rad)),
              ("current_direction_w", tuple(float(v) for v in e_w))]
    if sized_on == "plan":
        notes += [("current_peak_sample", i), ("current_peak_sample_speed_mps", float(np.linalg.norm(states[i, 7:10])))]
    cur = CurrentConfig(velocity_w=tuple(float(v) for v in mean * e_w), variation=float(variation),
                        **({"periods_s": tuple(float(v) for v in periods_s)} if periods_s is not None else {}))
    return PlantConfig(
        **common, mismatch=mm, thrusters=thrusters or BLUEROV_THRUSTERS, sensor=sensor or SensorConfig(),
        current=cur, tether=tether or TetherConfig(enabled=True), notes=tuple(notes))
