"""Truth plant: BlueROV2 Heavy in water (Fossen model with mismatched parameters, current, tether).

Dynamics: the same :class:`~spaceval.models.UnderwaterModel` class as the controllers, with **plant**
parameters (see :func:`true_params`): mass ×``mass_scale`` (weight with it), inertia, added mass and
damping scaled, buoyancy scaled, CG/CB offsets added. Integration: RK4 at the simulation rate, one
compiled CasADi step ``(x, u, d, v_c, a_c) -> x⁺``.

Water current (time-varying)
----------------------------
``UnderwaterModel`` takes a *constant* current at construction. To feed a slowly varying current without
rebuilding a model per step, the plant adds to the body wrench the exact difference between the model
with current ``v_c`` and without, written with the model's own public pieces::

    Δφ(x, v_c, a_c) = φ(x_r) − φ(x) + C_RB(ν_r)ν_r − C_RB(ν)ν − M_A [ω × v_c,B; 0]
                      + M_A [a_c,B; 0] + [ρ∇ a_c,B; r_b × ρ∇ a_c,B]

(evaluated as ``ẋ = model.xdot(x_r, u + c, d) + [v_c; 0]`` with ``c`` the last five terms — exact, see
:func:`water_xdot`)

with ``x_r`` the state whose velocity is the relative one, ``ν_r = ν − [R(q)ᵀ v_c; 0]``. The first line is
identical to ``UnderwaterModel(…, current_W=v_c)`` (checked in the tests); the second adds what a
time-varying current brings on top of the constant-current model: the added-mass reaction to the fluid
acceleration (``ν̇_r = ν̇ + [ω × v_c,B − a_c,B; 0]``) and the Froude–Krylov force of the pressure gradient
that accelerates the water (displaced mass ρ∇ = B m / W). ``v_c``, ``a_c`` are evaluated at mid-step and
held over the RK4 stages; the tether force at the step start.

Equivalent disturbance
----------------------
The EKF with the nominal model sees the current's effect ``Δφ``, the tether, and the mismatch together;
``StepInfo.disturbance`` reports the external part (current as ``[R Δφ_F, Δφ_τ]`` plus tether),
``disturbance_equivalent`` everything (see :class:`~spaceval.sim.plant.StepInfo`).
"""

from __future__ import annotations

from dataclasses import replace

import casadi as ca
import numpy as np

from spaceval.models.backend import CompiledFunction, ConstMatrix
from spaceval.models.hydrodynamics import UnderwaterModel, coriolis_c
from spaceval.models.integrators import renormalize_quaternion, rk4_step
from spaceval.models.params import HydroParams, RigidBodyParams, params_key
from spaceval.models.quaternion import rotmat_c
from spaceval.platforms.loader import Platform, load_platform
from spaceval.sim.config import MismatchConfig, PlantConfig
from spaceval.sim.disturbances import (
    SlowCurrent,
    Tether,
    current_acceleration,
    current_modes,
    current_velocity,
    tether_wrench,
)
from spaceval.sim.plant import BasePlant, equivalent_disturbance_c


def true_params(rigid_body: RigidBodyParams, hydro: HydroParams,
                mm: MismatchConfig) -> tuple[RigidBodyParams, HydroParams]:
    """Plant rigid-body and hydrodynamic parameters from the nominal ones and the mismatch options."""
    rb = RigidBodyParams(mass=rigid_body.mass * mm.mass_scale, inertia=rigid_body.inertia * mm.inertia_scale)
    h = HydroParams(
        added_mass=hydro.added_mass * mm.added_mass_scale,
        linear_damping=hydro.linear_damping * mm.linear_damping_scale,
        quadratic_damping=hydro.quadratic_damping * mm.quadratic_damping_scale,
        weight=hydro.weight * mm.mass_scale,
        buoyancy=hydro.buoyancy * mm.buoyancy_scale,
        r_g=hydro.r_g + np.asarray(mm.cg_offset_m, float),
        r_b=hydro.r_b + np.asarray(mm.cb_offset_m, float),
    )
    return rb, h


def _current_terms(model: UnderwaterModel, x: ca.SX, vc_W: ca.SX, ac_W: ca.SX) -> tuple[ca.SX, ca.SX]:
    """(x_r, c): the state with the relative velocity ``v − R(q)ᵀ v_c`` and the body wrench ``c`` with
    ``φ_current(x) = φ(x_r) + c`` (see the module docstring)."""
    q = x[3:7]
    R = ca.vertcat(*[ca.horzcat(*row) for row in rotmat_c(ca.vertsplit(q))])
    vcB = R.T @ vc_W
    acB = R.T @ ac_W
    v, w = x[7:10], x[10:13]
    vr = v - vcB
    xr = ca.vertcat(x[0:7], vr, w)
    MRB = ConstMatrix(model.rigid_body_mass_matrix)
    crb = ca.vertcat(*coriolis_c(MRB, ca.vertsplit(ca.vertcat(vr, w)))) - ca.vertcat(*coriolis_c(MRB, ca.vertsplit(x[7:13])))
    MA = model.added_mass_matrix
    h = model.hydro
    rho_vol = h.buoyancy * model.rigid_body.mass / h.weight if h.weight > 0 else 0.0
    fk = rho_vol * acB
    c = (crb + ca.mtimes(MA, ca.vertcat(acB - ca.cross(w, vcB), ca.SX.zeros(3)))
         + ca.vertcat(fk, ca.cross(ca.DM(h.r_b), fk)))
    return xr, c


def current_wrench(model: UnderwaterModel, x: ca.SX, vc_W: ca.SX, ac_W: ca.SX) -> ca.SX:
    """Δφ (6, body) [N, N·m]: what a current ``v_c`` [m/s, W] with acceleration ``a_c`` [m/s², W] adds to
    the drift wrench of ``model`` (built without current); see the module docstring. CasADi in and out."""
    xr, c = _current_terms(model, x, vc_W, ac_W)
    return model.drift_wrench(xr) - model.drift_wrench(x) + c


def water_xdot(model: UnderwaterModel, x: ca.SX, u: ca.SX, d: ca.SX, vc_W: ca.SX, ac_W: ca.SX) -> ca.SX:
    """ẋ of ``model`` in the current: ``model.xdot(x_r, u + c, d) + [v_c; 0]``.

    Exact: the kinematics at ``x_r`` differ only by ``ṗ = R v = R v_r + v_c``; q̇ and F(η) depend on q and
    ω alone. One drift evaluation instead of two (``φ(x) + Δφ``)."""
    xr, c = _current_terms(model, x, vc_W, ac_W)
    return model.xdot(xr, u + c, d) + ca.vertcat(vc_W, ca.SX.zeros(10))


_WATER_CACHE: dict[tuple, dict[str, ca.Function]] = {}


def water_functions(model: UnderwaterModel, dt: float) -> dict[str, CompiledFunction]:
    """Compiled ``step`` (x, u, d, v_c, a_c) -> x⁺ (RK4, dt [s]), ``xdot`` (same args) -> ẋ and
    ``current`` (x, v_c, a_c) -> Δφ for a model built without current. The CasADi functions are kept per process
    for the same parameters (a campaign builds a plant per run); each call gets its own buffers."""
    key = (params_key(model.rigid_body, model.hydro), dt)
    fns = _WATER_CACHE.get(key)
    if fns is None:
        fns = _water_functions(model, dt)
        if len(_WATER_CACHE) >= 32:
            _WATER_CACHE.pop(next(iter(_WATER_CACHE)))
        _WATER_CACHE[key] = fns
    return {k: CompiledFunction(f) for k, f in fns.items()}


def _water_functions(model: UnderwaterModel, dt: float) -> dict[str, ca.Function]:
    x, u, d = ca.SX.sym("x", 13), ca.SX.sym("u", 6), ca.SX.sym("d", 6)
    vc, ac = ca.SX.sym("vc", 3), ca.SX.sym("ac", 3)

    def xdot(xx: ca.SX, uu: ca.SX, dd: ca.SX) -> ca.SX:
        return water_xdot(model, xx, uu, dd, vc, ac)

    xn = renormalize_quaternion(rk4_step(xdot, x, u, d, dt, None))
    fns = {
        "step": ca.Function("water_step", [x, u, d, vc, ac], [xn]),
        "xdot": ca.Function("water_xdot", [x, u, d, vc, ac], [xdot(x, u, d)]),
        "current": ca.Function("water_current", [x, vc, ac], [current_wrench(model, x, vc, ac)]),
    }
    return fns


class BlueRovWaterPlant(BasePlant):
    """BlueROV2 Heavy in water; ``config.kind == "bluerov_water"`` (see the module docstring)."""

    name = "bluerov_water"
    compiled_step = True
    default_platform = "bluerov2_heavy"

    def __init__(self, config: PlantConfig, platform: Platform | None = None) -> None:
        if config.kind != "bluerov_water" or not config.platform:
            config = replace(config, kind="bluerov_water", platform=config.platform or self.default_platform)
        platform = platform if platform is not None else load_platform(config.platform)
        if platform.hydro is None:
            raise ValueError(f"platform {platform.name!r} has no hydrodynamic parameters")
        super().__init__(config, platform, platform.G, planar=False)
        self.nominal = UnderwaterModel(platform.rigid_body, platform.hydro)
        rb, hydro = true_params(platform.rigid_body, platform.hydro, config.mismatch)
        self.model = UnderwaterModel(rb, hydro)
        self._fns: dict[str, CompiledFunction] | None = None
        self.tether = Tether(config.tether)
        self.current: SlowCurrent | None = None

    @property
    def _fn(self) -> dict[str, CompiledFunction]:
        """:func:`water_functions` of the true model, built when first needed: the compiled blocks (the closed
        loop) use none of them, the initial signals use ``xdot`` and ``current`` once."""
        if self._fns is None:
            self._fns = water_functions(self.model, self.dt)
        return self._fns

    def _build_environment(self, rng: np.random.Generator) -> None:
        self.current = SlowCurrent(self.config.current, rng)
        self._current_params = self.current.params

    def _block_inputs(self, k0: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """The steps' middle and end times [s] and the current's realisation (see :meth:`_tick_function`)."""
        dt = self.dt
        k = k0 + np.arange(n)
        E = np.empty((n, 2))
        E[:, 0] = k * dt + 0.5 * dt
        E[:, 1] = (k + 1) * dt
        return E, self._current_params

    def _tick_function(self) -> ca.Function:
        """``water_tick`` (x, w, u_cmd, e (2), current) -> (x⁺, D, D_eq): the tether at the step start, one RK4
        step in the current at mid-step (``e[0]``: that time [s]), then at the new state (``e[1]``: the step's
        end) the external and the equivalent disturbance. ``current``: :attr:`SlowCurrent.params`."""
        nm = self.config.current.n_modes
        x, w, u, e = ca.SX.sym("x", 13), ca.SX.sym("w", 6), ca.SX.sym("u_cmd", 6), ca.SX.sym("e", 2)
        p = ca.SX.sym("current", 3 + 4 * nm)
        model, tc = self.model, self.config.tether
        mean, modes = current_modes(p, nm)

        def current(t: ca.SX) -> tuple[ca.SX, ca.SX]:
            return (ca.vertcat(*current_velocity(t, mean, modes, ca.sin)),
                    ca.vertcat(*current_acceleration(t, modes, ca.cos)))

        (vcm, acm), (vce, ace) = current(e[0]), current(e[1])

        def tether(xx: ca.SX, vc: ca.SX) -> ca.SX:
            if not tc.enabled:
                return ca.SX.zeros(6)
            xs = ca.vertsplit(xx)
            F, tau = tether_wrench(tc, xs[0:3], rotmat_c(xs[3:7]), xs[7:10], xs[10:13], ca.vertsplit(vc), ca.sqrt,
                                   lambda excess, L: ca.if_else(excess > 0.0, tc.pull_n_per_m * excess / L, 0.0))
            return ca.vertcat(*F, *tau)

        # the true model's ẋ in the current and Δφ as SX functions, built once and expanded at each use (CasADi
        # replays their operations: the same expression graph as writing the model out at every RK4 stage, for a
        # fraction of the Python work a campaign pays per run)
        xs, us, ds, vs, as_ = (ca.SX.sym(n, k) for n, k in (("x", 13), ("u", 6), ("d", 6), ("vc", 3), ("ac", 3)))
        wxd = ca.Function("water_xdot", [xs, us, ds, vs, as_], [water_xdot(model, xs, us, ds, vs, as_)])
        cwr = ca.Function("water_current", [xs, vs, as_], [current_wrench(model, xs, vs, as_)])

        def xdot(xx: ca.SX, uu: ca.SX, dd: ca.SX) -> ca.SX:
            return wxd(xx, uu, dd, vcm, acm)

        xn = renormalize_quaternion(rk4_step(xdot, x, w, tether(x, vcm), self.dt, None))
        te = tether(xn, vce)
        dphi = ca.vertsplit(cwr(xn, vce, ace))
        R = rotmat_c(ca.vertsplit(xn[3:7]))
        d_ext = ca.vertcat(*[R[i][0] * dphi[0] + R[i][1] * dphi[1] + R[i][2] * dphi[2] for i in range(3)],
                           *dphi[3:6]) + te
        nu_dot = wxd(xn, w, te, vce, ace)[7:13]
        deq = equivalent_disturbance_c(self.nominal, xn, nu_dot, u, planar=False)
        return ca.Function("water_tick", [x, w, u, e, p], [xn, d_ext, deq])

    def _tether_d(self, x: np.ndarray, vc: tuple[float, float, float]) -> list[float]:
        if not self.tether.enabled:
            return [0.0] * 6
        xs = x.tolist()
        F, tau = self.tether.wrench(xs[0:3], rotmat_c(xs[3:7]), xs[7:10], xs[10:13], vc)
        return F + tau

    def _sim_step(self, x: np.ndarray, wrench_B: np.ndarray, t: float) -> np.ndarray:
        cur = self.current
        tm = t + 0.5 * self.dt
        vc, ac = cur.velocity(tm), cur.acceleration(tm)
        return self._fn["step"](x, wrench_B, self._tether_d(x, vc), vc, ac)

    def _external_disturbance(self, x: np.ndarray, t: float) -> np.ndarray:
        cur = self.current
        vc, ac = cur.velocity(t), cur.acceleration(t)
        dphi = self._fn["current"](x, vc, ac)
        R = np.array(rotmat_c(x[3:7].tolist()))
        return np.concatenate([R @ dphi[:3], dphi[3:]]) + np.array(self._tether_d(x, vc))

    def _true_xdot(self, x: np.ndarray, wrench_B: np.ndarray, t: float) -> np.ndarray:
        cur = self.current
        vc, ac = cur.velocity(t), cur.acceleration(t)
        return self._fn["xdot"](x, wrench_B, self._tether_d(x, vc), vc, ac)

    def _nominal_drift(self, x: np.ndarray) -> np.ndarray:
        return self.nominal.compiled("drift_wrench")(x)
