"""Disturbance builders: the plant configuration parts whose *external* disturbance peaks at ``S·α·D̄``.

One function per plant kind sizes that kind's external disturbance (the plant registry,
:mod:`spaceval.sim.registry`, names it for each platform):

* :func:`floor_plant_config` — ATMOS (planar space platform): the floor field's peak force ``max |F|`` over the
  floor equals ``S·α·min(D̄_Fx, D̄_Fy)`` [N] (a horizontal vector of that length fits the box in every direction).
* :func:`current_plant_config` — BlueROV2 (underwater platform): a current along ``current_direction_w``
  (horizontal, world) whose *peak* speed ``s*`` gives, on the plant's (mismatched) damping, a steady drag on the
  vehicle at rest with heading ``heading_rad`` equal to ``S·α·D̄_along`` along the current, with ``D̄_along`` the
  extent of the force box along that direction (``D̄_Fx`` for a current along x). The damping balance is solved
  for ``s*`` (:func:`~spaceval.sim.disturbances.current_speed_for_drag`); the mean current is ``s*/(1 +
  variation)`` and the slow variation stays within ``s*``.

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

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.platforms.loader import Platform
from spaceval.sim.bluerov_water import true_params
from spaceval.sim.config import (
    CurrentConfig,
    FloorFieldConfig,
    MismatchConfig,
    PlantConfig,
    SensorConfig,
    TetherConfig,
    ThrusterConfig,
)
from spaceval.sim.disturbances import current_speed_for_drag

#: Default plant/model mismatch of the ATMOS plant: full tanks (17.8 kg vs the planner's 16.8 kg),
#: inertia +5 %; valves with a 10 ms lag and 3 % thrust spread.
ATMOS_MISMATCH = MismatchConfig(mass_scale=17.8 / 16.8, inertia_scale=1.05)
ATMOS_THRUSTERS = ThrusterConfig(lag_tau_s=0.01, gain_std=0.03)
#: Default mismatch of the BlueROV2 plant (brief / paper §VII: CB/CG mismatch drives τ_y): CB 5 mm
#: forward, damping ×1.2, added mass ×0.9, mass +2 %; T200 spin-up lag 50 ms, 2 % thrust spread.
BLUEROV_MISMATCH = MismatchConfig(mass_scale=1.02, added_mass_scale=0.9, linear_damping_scale=1.2,
                                  quadratic_damping_scale=1.2, cb_offset_m=(0.005, 0.0, 0.0))
BLUEROV_THRUSTERS = ThrusterConfig(lag_tau_s=0.05, gain_std=0.02)


def box_extent_along(d_bar: Any, direction: Any) -> float:
    """Largest s with ``s·e`` inside the box ``[−D̄, D̄]`` (e a unit vector; D̄ per axis) [same unit as D̄]."""
    e = np.asarray(direction, float)
    e = e / np.linalg.norm(e)
    b = np.asarray(d_bar, float)
    nz = np.abs(e) > 1e-12
    return float(np.min(b[nz] / np.abs(e[nz])))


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


def current_plant_config(platform: Platform, D: np.ndarray, scale: float, alpha: float, common: dict[str, Any],
                         notes: list[tuple[str, Any]], *, current_direction_w: Any = (1.0, 0.0, 0.0),
                         heading_rad: float = 0.0, variation: float = 0.1,
                         mismatch: MismatchConfig | None = None, thrusters: ThrusterConfig | None = None,
                         sensor: SensorConfig | None = None, tether: TetherConfig | None = None) -> PlantConfig:
    """BlueROV2 in water: a current whose steady drag at rest is ``S·α·D̄_along`` (module docstring)."""
    if platform.hydro is None:
        raise SpacevalError(f"platform '{platform.name}' has no hydrodynamic block (not an underwater platform)")
    mm = mismatch or BLUEROV_MISMATCH
    _, hydro = true_params(platform.rigid_body, platform.hydro, mm)
    e_w = np.asarray(current_direction_w, float)
    if abs(e_w[2]) > 1e-12 or np.linalg.norm(e_w) == 0:
        raise SpacevalError("current_direction_w must be a non-zero horizontal vector")
    e_w = e_w / np.linalg.norm(e_w)
    target = scale * alpha * box_extent_along(D[:3], e_w)
    c, s = np.cos(heading_rad), np.sin(heading_rad)
    e_b = np.array([c * e_w[0] + s * e_w[1], -s * e_w[0] + c * e_w[1], 0.0])  # R_z(ψ)ᵀ e_W
    s_peak = current_speed_for_drag(hydro, target, e_b)
    mean = s_peak / (1.0 + variation)
    notes += [("current_target_drag_n", target), ("current_peak_speed_mps", s_peak),
              ("current_mean_speed_mps", mean), ("current_heading_rad", float(heading_rad))]
    cur = CurrentConfig(velocity_w=tuple(float(v) for v in mean * e_w), variation=float(variation))
    return PlantConfig(
        **common, mismatch=mm, thrusters=thrusters or BLUEROV_THRUSTERS, sensor=sensor or SensorConfig(),
        current=cur, tether=tether or TetherConfig(enabled=True), notes=tuple(notes))
