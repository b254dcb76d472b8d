"""Disturbance-estimating extended Kalman filter (paper §VI-A).

Filter state ``s = [v_B (3) m/s, ω_B (3) rad/s, F_d (3) N (world), τ_d (3) N·m (body)]`` (12), measurement
``z = [v_B, ω_B]`` (6), input the commanded body wrench ``u = [F_B, τ_B]`` (assumed applied). The velocity
part follows the model's ``M ν̇ = φ(x) + u + F(η) d`` with the attitude ``q`` (and position, for orbital terms)
taken from the measured pose and held over a prediction step; the disturbances are random walks. The
discrete step is one RK4 step of the model's own ``xdot`` and its Jacobian comes from CasADi
(one ``ca.Function`` (s, u, q, p, dt) -> (s⁺, ∂s⁺/∂s), built once per model object).

Noise (defaults: the settings of the authors' experiments, docs/control.md; read as standard deviations *per step* of length dt):

* process, velocity: ``σ_v = σ_F / m · dt`` with ``σ_F = 0.6`` N (a force noise acting over the step);
* process, rate: ``σ_ω,i = σ_τ / J_ii · dt`` with ``σ_τ = 0.12`` N·m (J from the model's mass matrix);
* random walk of F_d: ``0.2 · dt`` N per step (×√15 for an underwater model: set automatically);
* random walk of τ_d: ``0.05 · dt`` N·m per step;
* or, with ``disturbance_rate = (k_F, k_τ)`` and ``disturbance_bound`` (6) set, the random walk of axis j is
  ``k · bound_j · dt`` per step: a bandwidth in units of the disturbance the filter must track (a validation
  sets the bound to what α*·D̄ looks like in the filter's model, :func:`spaceval.validation.scenario.estimator_settings`);
* measurement: ``σ_z,v = 0.01 · dt_meas`` m/s and ``σ_z,ω = 0.05 · dt_meas`` rad/s, with ``dt_meas`` the nominal
  EKF period (default 0.02 s, the paper's 50 Hz). These are very small (mocap-grade velocities); increase them
  for noisier sensors — every number is a field of :class:`EKFSettings`.
* ``P₀ = 5 · I`` (with a ``disturbance_bound``, the disturbance states start at bound_j²).
"""

from __future__ import annotations

import logging
import math
import weakref
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

from spaceval.control.codegen import compile_function
from spaceval.models.backend import CompiledFunction
from spaceval.models.control_affine import ControlAffineModel
from spaceval.models.hydrodynamics import UnderwaterModel
from spaceval.models.integrators import rk4_step
from spaceval.models.params import params_key

log = logging.getLogger(__name__)

NS, NZ = 12, 6

_STEP_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
#: the symbolic step and update functions per model *parameters* (:func:`_model_key`), kept per process: a
#: campaign builds its filters per run from equal nominal models (new objects each time)
_STEP_BY_KEY: dict[tuple[Any, ...], ca.Function] = {}
_UPDATE_BY_KEY: dict[tuple[Any, ...], ca.Function] = {}
_MAPPED_BY_KEY: dict[tuple[Any, ...], ca.Function] = {}


def _cached(by_key: dict[tuple[Any, ...], ca.Function], key: tuple[Any, ...] | None, build: Any) -> ca.Function:
    """``by_key[key]``, built with ``build()`` if missing (at most 32 kept; ``key=None``: not kept)."""
    fn = by_key.get(key) if key is not None else None
    if fn is None:
        fn = build()
        if key is not None:
            if len(by_key) >= 32:
                by_key.pop(next(iter(by_key)))
            by_key[key] = fn
    return fn


@dataclass
class EKFSettings:
    """Noise and initialisation of :class:`DisturbanceEKF` (units in the field comments).

    ``fd_scale=None`` picks √15 for an :class:`~spaceval.models.UnderwaterModel` and 1 otherwise.
    """

    dt: float = 0.02  # nominal EKF period [s] (scales the measurement noise)
    P0: float = 5.0  # initial covariance, P₀ = P0·I [mixed units²] (disturbance states: bound² if a bound is set)
    sigma_force: float = 0.6  # process force noise [N]: σ_v = sigma_force / m · dt
    sigma_torque: float = 0.12  # process torque noise [N·m]: σ_ω,i = sigma_torque / J_ii · dt
    sigma_Fd: float = 0.2  # F_d random-walk rate [N/s]: σ = sigma_Fd · dt per step
    sigma_taud: float = 0.05  # τ_d random-walk rate [N·m/s]: σ = sigma_taud · dt per step
    fd_scale: float | None = None  # multiplier on sigma_Fd (None: √15 underwater, 1 in space)
    #: (k_F, k_τ) [1/s]: the disturbance random walk per second in units of ``disturbance_bound`` (replaces
    #: sigma_Fd, fd_scale and sigma_taud when both are set)
    disturbance_rate: tuple[float, float] | None = None
    #: the disturbance the filter must track, per axis [N ×3, N·m ×3] (in the filter's own model)
    disturbance_bound: tuple[float, ...] | None = None
    meas_v: float = 0.01  # measurement std of v: meas_v · dt [m/s]
    meas_w: float = 0.05  # measurement std of ω: meas_w · dt [rad/s]
    compiled: bool = False  # compile the update's generated C code (cached, see control/codegen.py)


@dataclass(frozen=True)
class Estimate:
    """EKF output at one time: filter state ``x`` (12) = [v_B, ω_B, F_d (W), τ_d (B)], covariance ``P`` (12×12),
    the disturbance ``d_hat`` = [F_d [N, world], τ_d [N·m, body]] with covariance ``d_cov`` (6×6), and the
    normalised innovation squared ``nis`` of the last measurement update (NaN after a pure prediction)."""

    t: float
    x: np.ndarray
    P: np.ndarray
    d_hat: np.ndarray
    d_cov: np.ndarray
    nis: float


def discrete_step_function(model: ControlAffineModel) -> ca.Function:
    """``ca.Function`` ``ekf_step`` (s (12), u (6), q (4), p (3), dt) -> (s⁺ (12), A = ∂s⁺/∂s (12×12)).

    One RK4 step of ``model.xdot`` for the velocity states with p and q held, d a random walk. Cached per model
    object and per model parameters (:func:`_model_key`).
    """
    fn = _STEP_CACHE.get(model)
    if fn is None:
        fn = _STEP_CACHE[model] = _cached(_STEP_BY_KEY, _model_key(model), lambda: _step_function(model))
    return fn


def _step_function(model: ControlAffineModel) -> ca.Function:
    s, u, q, p, dt = ca.SX.sym("s", NS), ca.SX.sym("u", 6), ca.SX.sym("q", 4), ca.SX.sym("p", 3), ca.SX.sym("dt")
    d = s[6:12]

    def nu_dot(nu: Any, uu: Any, dd: Any) -> Any:
        x = ca.vertcat(p, q, nu)
        return model.xdot(x, uu, dd)[7:13]

    nu_next = rk4_step(nu_dot, s[0:6], u, d, dt, None)
    s_next = ca.vertcat(nu_next, d)
    return ca.Function("ekf_step", [s, u, q, p, dt], [s_next, ca.densify(ca.jacobian(s_next, s))],
                       ["s", "u", "q", "p", "dt"], ["s_next", "A"])


_UPDATE_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def update_function(model: ControlAffineModel) -> ca.Function:
    """``ca.Function`` ``ekf_update`` (s, P, u, q, p, dt, z, qvar (12), rvar (6)) -> (s⁺, P⁺, nis): one
    predict-and-correct step of :class:`DisturbanceEKF` (Joseph form) as a single compiled expression.

    ``qvar`` and ``rvar`` are the diagonals of the process and measurement noise covariances. With ``dt = 0``
    the prediction is the identity (the filter's first update). Cached per model object and parameters.
    """
    fn = _UPDATE_CACHE.get(model)
    if fn is None:
        fn = _UPDATE_CACHE[model] = _cached(_UPDATE_BY_KEY, _model_key(model), lambda: _update_function(model))
    return fn


def _update_function(model: ControlAffineModel) -> ca.Function:
    step = discrete_step_function(model)
    s, u, q, p, dt = ca.SX.sym("s", NS), ca.SX.sym("u", 6), ca.SX.sym("q", 4), ca.SX.sym("p", 3), ca.SX.sym("dt")
    P = ca.SX.sym("P", NS, NS)
    z, qv, rv = ca.SX.sym("z", NZ), ca.SX.sym("qvar", NS), ca.SX.sym("rvar", NZ)
    s_pred, A = step(s, u, q, p, dt)
    P_pred = ca.mtimes([A, P, A.T]) + ca.diag(qv)
    innov = z - s_pred[0:NZ]
    S = P_pred[0:NZ, 0:NZ] + ca.diag(rv)
    Sinv_PHt_T = ca.solve(S, P_pred[0:NZ, :])  # S⁻¹ H P (S symmetric), 6 × 12
    K = Sinv_PHt_T.T
    nis = ca.dot(innov, ca.solve(S, innov))
    s_new = s_pred + ca.mtimes(K, innov)
    IKH = ca.SX.eye(NS)
    IKH[:, 0:NZ] = IKH[:, 0:NZ] - K
    P_new = ca.mtimes([IKH, P_pred, IKH.T]) + ca.mtimes([K, ca.diag(rv), K.T])
    P_new = 0.5 * (P_new + P_new.T)
    return ca.Function("ekf_update", [s, P, u, q, p, dt, z, qv, rv], [s_new, P_new, nis],
                       ["s", "P", "u", "q", "p", "dt", "z", "qvar", "rvar"], ["s_next", "P_next", "nis"])


_COMPILED_CACHE: dict[tuple[Any, ...], ca.Function] = {}


def _model_key(model: ControlAffineModel) -> tuple[Any, ...] | None:
    """A key of the model's parameters (its public attributes), or None if one of them is not plain data."""
    key = (type(model).__name__, params_key(*(v for k, v in sorted(vars(model).items()) if not k.startswith("_"))))
    try:
        hash(key)
    except TypeError:
        return None
    return key


def compiled_update(model: ControlAffineModel, compiled: bool) -> ca.Function:
    """:func:`update_function` of ``model``, compiled (:func:`~spaceval.control.codegen.compile_function`) if
    ``compiled``; kept per process for models with the same parameters (a campaign builds its filters per run)."""
    key = _model_key(model)
    full = None if key is None else (key, compiled)
    fn = _COMPILED_CACHE.get(full) if full is not None else None
    if fn is None:
        fn = compile_function(update_function(model), compiled)
        if full is not None:
            if len(_COMPILED_CACHE) >= 32:
                _COMPILED_CACHE.pop(next(iter(_COMPILED_CACHE)))
            _COMPILED_CACHE[full] = fn
    return fn


class _MappedUpdate:
    """The compiled update mapped over ``k`` updates (CasADi ``mapaccum`` on (s, P)), wrapped so that it returns
    per update only what the filter reports — ``[s (12), diag P (12), nis]`` as one (25 × k) result — and the last
    covariance, called through a buffer whose argument and result arrays are filled and read in place: a CasADi
    (rows × k) matrix is stored column by column, i.e. as a C-ordered NumPy (k, rows) array, so the per-update
    rows go in and out without reshaping."""

    def __init__(self, update: ca.Function, k: int, rvar: np.ndarray, key: tuple[Any, ...] | None = None) -> None:
        # the mapped function is kept per process for the same update (``key``: the model's parameters and
        # whether it is compiled) and k; the buffers below are this filter's
        self.function = _cached(_MAPPED_BY_KEY, None if key is None else (key, k), lambda: self.mapped(update, k))
        self.s, self.P = np.zeros(NS), np.zeros((NS, NS))
        self.u, self.q, self.p = np.zeros((k, 6)), np.zeros((k, 4)), np.zeros((k, 3))
        self.dt, self.z, self.qv = np.zeros(k), np.zeros((k, NZ)), np.zeros((k, NS))
        self.rv = np.tile(rvar, (k, 1))
        self.out, self.P_out = np.zeros((k, 2 * NS + 1)), np.zeros((NS, NS))
        buf, self._trigger = self.function.buffer()
        for i, a in enumerate((self.s, self.P, self.u, self.q, self.p, self.dt, self.z, self.qv, self.rv)):
            buf.set_arg(i, memoryview(a.reshape(-1)))
        for i, a in enumerate((self.out, self.P_out)):
            buf.set_res(i, memoryview(a.reshape(-1)))
        self._buf = buf

    @staticmethod
    def mapped(update: ca.Function, k: int) -> ca.Function:
        """The update mapped over ``k`` updates, returning ``[s, diag P, nis]`` per update and the last P."""
        mapped = update.mapaccum(f"ekf_update_{k}", k, [0, 1], [0, 1])
        ins = [ca.MX.sym(mapped.name_in(i), mapped.sparsity_in(i)) for i in range(mapped.n_in())]
        S, P, nis = mapped(*ins)
        diag = ca.vertcat(*[P[i, i::NS] for i in range(NS)])  # row i: P_ii of each update (P is 12 × 12k)
        return ca.Function(f"ekf_updates_{k}", ins, [ca.vertcat(S, diag, nis), P[:, (k - 1) * NS:]])

    def __call__(self, s: np.ndarray, P: np.ndarray, u: np.ndarray, Q: np.ndarray, p: np.ndarray | None,
                 dt: np.ndarray, Z: np.ndarray, qv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """-> ``[s, diag P, nis]`` per update (k, 25) and the last covariance (12, 12) (CasADi's column order, its
        transpose: the update symmetrises it, so the same numbers); copies."""
        self.s[:] = s
        self.P[:] = P.T
        self.u[:] = u
        self.q[:] = Q
        if p is None:
            self.p.fill(0.0)
        else:
            self.p[:] = p
        self.dt[:] = dt
        self.z[:] = Z
        self.qv[:] = qv
        self._trigger()
        return self.out.copy(), self.P_out.copy()


@dataclass(frozen=True)
class EstimateBlock:
    """The estimates of :meth:`DisturbanceEKF.update_many`, one row per update: times ``t`` (k,) [s], states
    ``x`` (k, 12), the covariances' diagonals ``P_diag`` (k, 12) and ``nis`` (k,); ``d_hat`` and ``d_cov_diag``
    are their disturbance parts."""

    t: np.ndarray
    x: np.ndarray
    P_diag: np.ndarray
    nis: np.ndarray

    @property
    def d_hat(self) -> np.ndarray:
        return self.x[:, 6:12]

    @property
    def d_cov_diag(self) -> np.ndarray:
        return self.P_diag[:, 6:12]


class DisturbanceEKF:
    """EKF on ``[v, ω, F_d, τ_d]`` for any :class:`~spaceval.models.ControlAffineModel` (M_sp or M_uw).

    Usage: ``update(t, z, u, q)`` predicts from the previous update time to ``t`` [s] with the wrench ``u``
    that was applied over that interval, then corrects with ``z``; ``predict(dt, u, q)`` advances without a
    measurement. The first ``update`` only corrects (it starts the clock).
    """

    def __init__(self, model: ControlAffineModel, settings: EKFSettings | None = None) -> None:
        self.model = model
        self.settings = settings or EKFSettings()
        self._step = CompiledFunction(discrete_step_function(model))
        self._update_fn = compiled_update(model, self.settings.compiled)
        key = _model_key(model)
        self._key = None if key is None else (key, bool(self.settings.compiled))
        self._update = CompiledFunction(self._update_fn)
        self._many: dict[int, CompiledFunction] = {}
        self._qvar_cache: dict[float, np.ndarray] = {}
        M = model.mass_matrix
        self._mass = float(np.mean(np.diag(M)[0:3]))
        self._J = np.diag(M)[3:6].copy()
        st = self.settings
        fd_scale = st.fd_scale if st.fd_scale is not None else (
            np.sqrt(15.0) if isinstance(model, UnderwaterModel) else 1.0)
        self._fd_scale = float(fd_scale)
        # the process noise's standard deviations per second of step: σ = _qstd · dt (module docstring)
        self._qstd = np.r_[np.full(3, st.sigma_force / self._mass), st.sigma_torque / self._J,
                           self._random_walk(st)]
        self.R = np.diag(np.r_[np.full(3, st.meas_v * st.dt), np.full(3, st.meas_w * st.dt)] ** 2)
        self._rvar = np.ascontiguousarray(np.diag(self.R))
        self.reset()

    # --- noise -------------------------------------------------------------------------------------

    def _random_walk(self, st: EKFSettings) -> np.ndarray:
        """The disturbance random walk per second (6) [N/s, N·m/s] (module docstring); an axis whose bound is 0 (a
        platform that expects no disturbance there) keeps the fixed rate, so a disturbance on it is still seen."""
        fixed = np.r_[np.full(3, st.sigma_Fd * self._fd_scale), np.full(3, st.sigma_taud)]
        bound = self._bound(st)
        if st.disturbance_rate is None or bound is None:
            return fixed
        k = np.asarray(st.disturbance_rate, dtype=float)
        if k.shape != (2,) or not (np.all(k > 0) and np.all(np.isfinite(k))):
            raise ValueError(f"disturbance_rate (k_F, k_τ) must be two positive numbers, got {st.disturbance_rate!r}")
        return np.where(bound > 0, np.repeat(k, 3) * bound, fixed)

    @staticmethod
    def _bound(st: EKFSettings) -> np.ndarray | None:
        """``disturbance_bound`` (6) checked, or None."""
        if st.disturbance_bound is None:
            return None
        bound = np.asarray(st.disturbance_bound, dtype=float)
        if bound.shape != (6,) or not (np.all(bound >= 0) and np.all(np.isfinite(bound))):
            raise ValueError(f"disturbance_bound must be 6 non-negative numbers, got {st.disturbance_bound!r}")
        return bound

    def process_noise(self, dt: float) -> np.ndarray:
        """Q (12×12) of one step of length ``dt`` [s] (see the module docstring)."""
        return np.diag((self._qstd * dt) ** 2)

    # --- state ----------------------------------------------------------------------------------------

    def initial_covariance(self) -> np.ndarray:
        """P₀ (12×12): ``P0·I``, except that with a ``disturbance_bound`` the disturbance states start at bound_j²
        (the prior: the disturbance somewhere in the bound; P0 where the bound is 0). A space robot's torque bound
        is about 0.013 N·m; P0 = 5 (σ 2.2 N·m) started its τ̂ at up to 300× the bound, and with the slow torque walk
        it was still above the bound at the mission start, 5 s later, in a fifth of the planar campaign's space
        runs."""
        st = self.settings
        bound = self._bound(st)
        d0 = np.full(6, st.P0) if bound is None else np.where(bound > 0, bound ** 2, st.P0)
        return np.diag(np.r_[np.full(6, st.P0), d0])

    def reset(self, x0: np.ndarray | None = None, P0: np.ndarray | None = None) -> None:
        """Restart with state ``x0`` (12; default zero) and covariance ``P0`` (default :meth:`initial_covariance`)."""
        self.x = np.zeros(NS) if x0 is None else np.asarray(x0, dtype=float).reshape(NS).copy()
        self.P = self.initial_covariance() if P0 is None else np.asarray(P0, dtype=float).copy()
        self.t: float | None = None
        self.n_updates = 0

    def estimate(self, nis: float = float("nan")) -> Estimate:
        """The current estimate (copies)."""
        return Estimate(t=float("nan") if self.t is None else self.t, x=self.x.copy(), P=self.P.copy(),
                        d_hat=self.x[6:12].copy(), d_cov=self.P[6:12, 6:12].copy(), nis=nis)

    def predict(self, dt: float, u: np.ndarray, q: np.ndarray, p: np.ndarray | None = None) -> Estimate:
        """Advance ``dt`` [s] with body wrench ``u`` (6) [N, N·m] at attitude ``q`` (4) (position ``p`` [m, W])."""
        if dt < 0:
            raise ValueError("dt must be non-negative")
        if dt > 0:
            pp = np.zeros(3) if p is None else p
            s_next, A = self._step(self.x, u, q, pp, float(dt))
            self.x = s_next
            self.P = A @ self.P @ A.T + self.process_noise(dt)
            if self.t is not None:
                self.t += dt
        return self.estimate()

    def update(self, t: float, z: np.ndarray, u: np.ndarray, q: np.ndarray, p: np.ndarray | None = None) -> Estimate:
        """Predict to time ``t`` [s] with the applied wrench ``u`` (6), then correct with ``z = [v_B, ω_B]`` (6).

        ``q`` is the measured attitude (4) ``[qw, qx, qy, qz]``; ``p`` the measured position [m] (only orbital
        models use it). Returns the posterior :class:`Estimate` with the measurement's NIS. One call of a
        compiled CasADi function (:func:`update_function`); :meth:`update_reference` is the same in NumPy.
        """
        dt = 0.0 if self.t is None or not t > self.t else float(t - self.t)
        qvar = self._qvar(dt)
        pp = np.zeros(3) if p is None else p
        x, P, nis = self._update(self.x, self.P, u, q, pp, dt, z, qvar, self._rvar)
        self.t = float(t)
        self.x, self.P = x, P.reshape(NS, NS)
        nis = float(np.asarray(nis).reshape(-1)[0])
        self.n_updates += 1
        if not (np.all(np.isfinite(self.x)) and np.isfinite(nis)):
            log.warning("EKF state became non-finite at t=%.3f s; resetting", t)
            self.reset()
            self.t = float(t)
        return self.estimate(nis)

    def update_many(self, t: np.ndarray, Z: np.ndarray, u: np.ndarray, Q: np.ndarray, p: np.ndarray | None = None
                    ) -> EstimateBlock:
        """:meth:`update` at each of the times ``t`` (k,) [s] in turn, with the measurements ``Z`` (k, 6), the
        attitudes ``Q`` (k, 4) and positions ``p`` (k, 3) and one wrench ``u`` (6) held throughout -> the
        estimates after each update. One call of the compiled update mapped over the k updates (CasADi
        ``mapaccum``): the same numbers as k calls of :meth:`update`."""
        t = np.asarray(t, dtype=float)
        k = t.shape[0]
        if k <= 1:
            rows = [self.update(float(t[i]), Z[i], u, Q[i], None if p is None else p[i]) for i in range(k)]
            return EstimateBlock(t.copy(), np.array([r.x for r in rows]).reshape(k, NS),
                                 np.array([np.diag(r.P) for r in rows]).reshape(k, NS), np.array([r.nis for r in rows]))
        dts = np.empty(k)
        prev = self.t
        for i, ti in enumerate(t.tolist()):
            dts[i] = 0.0 if prev is None or not ti > prev else ti - prev
            prev = ti
        mapped = self._many.get(k)
        if mapped is None:
            mapped = self._many[k] = _MappedUpdate(self._update_fn, k, self._rvar, self._key)
        qv = (self._qstd * dts[:, None]) ** 2  # = diag(process_noise(dt)) row by row (the same arithmetic)
        out, P = mapped(self.x, self.P, u, Q, p, dts, Z, qv)
        if not math.isfinite(float(out.sum())):  # one by one, with update()'s reset
            rows = [self.update(float(t[i]), Z[i], u, Q[i], None if p is None else p[i]) for i in range(k)]
            return EstimateBlock(t.copy(), np.array([r.x for r in rows]), np.array([np.diag(r.P) for r in rows]),
                                 np.array([r.nis for r in rows]))
        self.t = float(t[-1])
        self.x, self.P = out[-1, 0:NS].copy(), P
        self.n_updates += k
        return EstimateBlock(t.copy(), out[:, 0:NS], out[:, NS:2 * NS], out[:, 2 * NS])

    def _qvar(self, dt: float) -> np.ndarray:
        qvar = self._qvar_cache.get(dt)
        if qvar is None:
            qvar = np.ascontiguousarray(np.diag(self.process_noise(dt))) if dt > 0 else np.zeros(NS)
            if len(self._qvar_cache) < 64:
                self._qvar_cache[dt] = qvar
        return qvar

    def update_reference(self, t: float, z: np.ndarray, u: np.ndarray, q: np.ndarray,
                         p: np.ndarray | None = None) -> Estimate:
        """:meth:`update` written out in NumPy (the reference the compiled update is tested against).

        ``q`` is the measured attitude (4) ``[qw, qx, qy, qz]``; ``p`` the measured position [m] (only orbital
        models use it). Returns the posterior :class:`Estimate` with the measurement's NIS.
        """
        z = np.asarray(z, dtype=float).reshape(NZ)
        q = np.asarray(q, dtype=float).reshape(4)
        u = np.asarray(u, dtype=float).reshape(6)
        if self.t is not None and t > self.t:
            self.predict(t - self.t, u, q, p)
        self.t = float(t)
        innov = z - self.x[0:6]
        S = self.P[0:6, 0:6] + self.R
        PHt = self.P[:, 0:6]
        L = np.linalg.cholesky(S)
        Sinv_innov = np.linalg.solve(L.T, np.linalg.solve(L, innov))
        nis = float(innov @ Sinv_innov)
        K = np.linalg.solve(L.T, np.linalg.solve(L, PHt.T)).T  # P Hᵀ S⁻¹
        self.x = self.x + K @ innov
        IKH = np.eye(NS)
        IKH[:, 0:6] -= K
        self.P = IKH @ self.P @ IKH.T + K @ self.R @ K.T  # Joseph form
        self.P = 0.5 * (self.P + self.P.T)
        self.n_updates += 1
        if not np.all(np.isfinite(self.x)):
            log.warning("EKF state became non-finite at t=%.3f s; resetting", t)
            self.reset()
            self.t = float(t)
        return self.estimate(nis)


@dataclass(frozen=True)
class DualEstimate:
    """The two estimates of an underwater run: ``space`` (the space-equivalent disturbance, fed to the NMPC)
    and ``underwater`` (the disturbance on M_uw, compared against α·D_uw)."""

    space: Estimate
    underwater: Estimate


class DualEKF:
    """Two filters on the same measurements (paper §VI-D): the space-model filter driven by the spacecraft
    wrench ``u_sp`` and the underwater-model filter driven by the applied wrench ``u_uw``."""

    def __init__(self, space_model: ControlAffineModel, underwater_model: ControlAffineModel,
                 space_settings: EKFSettings | None = None, underwater_settings: EKFSettings | None = None) -> None:
        self.space = DisturbanceEKF(space_model, space_settings)
        self.underwater = DisturbanceEKF(underwater_model, underwater_settings)

    def reset(self) -> None:
        """Restart both filters."""
        self.space.reset()
        self.underwater.reset()

    def update(self, t: float, z: np.ndarray, u_space: np.ndarray, u_applied: np.ndarray, q: np.ndarray,
               p: np.ndarray | None = None) -> DualEstimate:
        """Update both filters at ``t`` [s] with ``z = [v_B, ω_B]``; ``u_space`` (6) is the spacecraft wrench
        before feedback equivalence, ``u_applied`` (6) the wrench applied to the underwater robot."""
        return DualEstimate(self.space.update(t, z, u_space, q, p), self.underwater.update(t, z, u_applied, q, p))

    def predict(self, dt: float, u_space: np.ndarray, u_applied: np.ndarray, q: np.ndarray,
                p: np.ndarray | None = None) -> DualEstimate:
        """Advance both filters by ``dt`` [s] without a measurement."""
        return DualEstimate(self.space.predict(dt, u_space, q, p), self.underwater.predict(dt, u_applied, q, p))


__all__ = ["DisturbanceEKF", "DualEKF", "DualEstimate", "EKFSettings", "Estimate", "EstimateBlock",
           "discrete_step_function"]
