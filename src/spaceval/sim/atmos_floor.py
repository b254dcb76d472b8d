"""Truth plant: ATMOS on its air-bearing floor (planar rigid body in a 13-state interface).

Dynamics: the 6-DoF :class:`~spaceval.models.SpaceRobotModel` of the *true* rigid body (mass and inertia
scaled by the mismatch options), integrated by the compiled RK4 step at the simulation rate, with the
out-of-plane wrench removed: the air bearings react ``F_z, τ_x, τ_y``. For a level attitude and
ω = (0, 0, r) the model's drift is in-plane exactly (``ω × v`` is horizontal, ``ω × Jω = 0`` for the
diagonal inertia), so the projection after each step (``z = 0``, ``q_x = q_y = 0``, ``v_z = ω_x = ω_y = 0``)
only removes rounding; controllers see a full state with z = 0 and level attitude.

External disturbance: the floor field :class:`~spaceval.sim.disturbances.FloorField` (world-frame
horizontal force, ``d = [F_x, F_y, 0, 0, 0, 0]``), evaluated at the start of each simulation step and
held across its RK4 stages (the robot moves < 2 mm per 10 ms step, the field varies over ~0.5 m).

Thrusters: the 8 one-directional cold-gas thrusters through the allocation (see :mod:`spaceval.sim.plant`);
a CG offset (mismatch) moves their true lever arms ``(r_i − r_cg) × e_i``.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from spaceval.models.integrators import compiled_rk4_step
from spaceval.models.params import RigidBodyParams
from spaceval.models.rigid_body import SpaceRobotModel
from spaceval.platforms.loader import Platform, load_platform
from spaceval.sim.config import PlantConfig
from spaceval.sim.disturbances import FloorField
from spaceval.sim.plant import BasePlant

_IN_PLANE_NU_DOT = np.array([1.0, 1.0, 0.0, 0.0, 0.0, 1.0])


def true_rigid_body(nominal: RigidBodyParams, mass_scale: float, inertia_scale: float) -> RigidBodyParams:
    """The plant's rigid body: nominal mass [kg] and inertia [kg·m²] scaled."""
    return RigidBodyParams(mass=nominal.mass * mass_scale, inertia=nominal.inertia * inertia_scale)


class AtmosFloorPlant(BasePlant):
    """ATMOS on the floor; ``config.kind == "atmos_floor"`` (see the module docstring)."""

    name = "atmos_floor"
    default_platform = "atmos"

    def __init__(self, config: PlantConfig, platform: Platform | None = None) -> None:
        if config.kind != "atmos_floor" or not config.platform:
            config = replace(config, kind="atmos_floor", platform=config.platform or self.default_platform)
        platform = platform if platform is not None else load_platform(config.platform)
        mm = config.mismatch
        cg = np.asarray(mm.cg_offset_m, float)
        t = platform.thrusters
        G_true = np.vstack([t.directions.T, np.cross(t.positions - cg, t.directions).T])
        super().__init__(config, platform, G_true, planar=True)
        self.nominal = SpaceRobotModel(platform.rigid_body)
        self.model = SpaceRobotModel(true_rigid_body(platform.rigid_body, mm.mass_scale, mm.inertia_scale))
        self._step = compiled_rk4_step(self.model, self.dt)
        self._xdot = self.model.compiled("xdot")
        self._drift_nom = self.nominal.compiled("drift_wrench")
        self.field: FloorField | None = None
        self._d = np.zeros(6)

    def _build_environment(self, rng: np.random.Generator) -> None:
        self.field = FloorField(self.config.floor, rng)
        self._has_field = self.field.peak > 0.0

    def _project(self, x: np.ndarray) -> np.ndarray:
        x[2] = 0.0
        x[4] = x[5] = 0.0
        qw, qz = x[3], x[6]
        n = (qw * qw + qz * qz) ** 0.5
        x[3], x[6] = qw / n, qz / n
        x[9] = x[10] = x[11] = 0.0
        return x

    def _field_d(self, x: np.ndarray) -> np.ndarray:
        d = self._d
        if self._has_field:
            fx, fy = self.field.force(float(x[0]), float(x[1]))
            d[0], d[1] = fx, fy
        return d

    def _sim_step(self, x: np.ndarray, wrench_B: np.ndarray, t: float) -> np.ndarray:
        return self._project(self._step(x, wrench_B, self._field_d(x)))

    def _external_disturbance(self, x: np.ndarray, t: float) -> np.ndarray:
        return self._field_d(x).copy()

    def _true_xdot(self, x: np.ndarray, wrench_B: np.ndarray, t: float) -> np.ndarray:
        xd = self._xdot(x, wrench_B, self._field_d(x))
        xd[7:13] *= _IN_PLANE_NU_DOT  # the air bearings react the out-of-plane wrench
        return xd

    def _nominal_drift(self, x: np.ndarray) -> np.ndarray:
        return self._drift_nom(x)
