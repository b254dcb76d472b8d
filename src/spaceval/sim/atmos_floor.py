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

import math
from dataclasses import replace

import casadi as ca
import numpy as np

from spaceval.models.backend import CompiledFunction
from spaceval.models.integrators import casadi_rk4_step, compiled_rk4_step
from spaceval.models.params import RigidBodyParams
from spaceval.models.rigid_body import SpaceRobotModel
from spaceval.platforms.loader import Platform, load_platform
from spaceval.sim.config import PlantConfig
from spaceval.sim.disturbances import FloorField, floor_force_params
from spaceval.sim.plant import BasePlant, equivalent_disturbance_c

_IN_PLANE_NU_DOT = np.array([1.0, 1.0, 0.0, 0.0, 0.0, 1.0])


def _project_c(x: ca.SX) -> ca.SX:
    """:meth:`AtmosFloorPlant._project` in CasADi."""
    qw, qz = x[3], x[6]
    n = ca.sqrt(qw * qw + qz * qz)
    return ca.vertcat(x[0], x[1], 0.0, qw / n, 0.0, 0.0, qz / n, x[7], x[8], 0.0, 0.0, 0.0, x[12])


def true_rigid_body(nominal: RigidBodyParams, mass_scale: float, inertia_scale: float) -> RigidBodyParams:
    """The plant's rigid body: nominal mass [kg] and inertia [kg·m²] scaled."""
    return RigidBodyParams(mass=nominal.mass * mass_scale, inertia=nominal.inertia * inertia_scale)


class AtmosFloorPlant(BasePlant):
    """ATMOS on the floor; ``config.kind == "atmos_floor"`` (see the module docstring)."""

    name = "atmos_floor"
    compiled_step = True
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
        self.field: FloorField | None = None
        self._d = np.zeros(6)
        self._fns: dict[str, CompiledFunction] = {}

    def _fn(self, name: str) -> CompiledFunction:
        """The numeric step, ẋ and nominal drift, built when first needed: the compiled blocks (the closed loop)
        use none of them, the initial signals use ẋ and the drift once."""
        f = self._fns.get(name)
        if f is None:
            f = self._fns[name] = (compiled_rk4_step(self.model, self.dt) if name == "step" else
                                   self.model.compiled("xdot") if name == "xdot" else
                                   self.nominal.compiled("drift_wrench"))
        return f

    def _build_environment(self, rng: np.random.Generator) -> None:
        self.field = FloorField(self.config.floor, rng)
        self._has_field = self.field.peak > 0.0
        self._field_params = self.field.params

    def _block_inputs(self, k0: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        return np.empty((n, 0)), self._field_params

    def _tick_function(self) -> ca.Function:
        """``atmos_tick`` (x, w, u_cmd, e (0), field) -> (x⁺, D, D_eq): the field at the step start, one RK4 step
        of the true model, the planar projection; then at the new state the field and the equivalent
        disturbance with the wrench just applied. ``field``: :attr:`FloorField.params`."""
        nb = self.config.floor.n_bumps
        x, w, u, e = ca.SX.sym("x", 13), ca.SX.sym("w", 6), ca.SX.sym("u_cmd", 6), ca.SX.sym("e", 0)
        P = ca.SX.sym("field", 3 + 3 * nb)

        def field(xx: ca.SX) -> ca.SX:
            fx, fy = floor_force_params(xx[0], xx[1], P, nb, ca.exp)
            return ca.vertcat(fx, fy, 0.0, 0.0, 0.0, 0.0)

        step = casadi_rk4_step(self.model, self.dt)
        xn = _project_c(step(x, w, field(x)))
        d = field(xn)
        nd = self.model.xdot(xn, w, d)[7:13]
        nu_dot = ca.vertcat(nd[0], nd[1], 0.0, 0.0, 0.0, nd[5])  # the air bearings react the rest
        deq = equivalent_disturbance_c(self.nominal, xn, nu_dot, u, planar=True)
        return ca.Function("atmos_tick", [x, w, u, e, P], [xn, d, deq])

    def _project(self, x: np.ndarray) -> np.ndarray:
        x[2] = 0.0
        x[4] = x[5] = 0.0
        qw, qz = x[3], x[6]
        n = math.sqrt(qw * qw + qz * qz)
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
        return self._project(self._fn("step")(x, wrench_B, self._field_d(x)))

    def _external_disturbance(self, x: np.ndarray, t: float) -> np.ndarray:
        return self._field_d(x).copy()

    def _true_xdot(self, x: np.ndarray, wrench_B: np.ndarray, t: float) -> np.ndarray:
        xd = self._fn("xdot")(x, wrench_B, self._field_d(x))
        xd[7:13] *= _IN_PLANE_NU_DOT  # the air bearings react the out-of-plane wrench
        return xd

    def _nominal_drift(self, x: np.ndarray) -> np.ndarray:
        return self._fn("drift")(x)
