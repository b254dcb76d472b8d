"""The truth-plant interface and the machinery every plant shares (actuators, sensor, time stepping).

A *plant* is the simulated reality a controller is validated against. It is deliberately **not** the
controllers' model: its parameters, actuators, disturbances and sensors differ (see
:mod:`spaceval.sim.config`). The interface (:class:`Plant`) is what the closed-loop runner and any other
backend (e.g. a Basilisk CubeSat) implement:

* ``reset(x0, seed) -> Measurement``: truth state ``x0`` (13,) at t = 0, all randomness from ``seed``;
* ``step(u_cmd, duration)``: hold the commanded body wrench ``u_cmd`` = [F_B (N), τ_B (N·m)] for
  ``duration`` [s], a whole number of simulation steps (else :class:`SpacevalError`);
* ``measure() -> Measurement``: the latest noisy measurement (pose + derived twist);
* ``state``: the true 13-state; ``t``: time [s]; ``info``: :class:`StepInfo` at the current time;
* optional, and what the runner uses when it is there: ``advance(u_cmd, n) -> StepBlock``, ``n`` steps with
  the signals at every tick (:class:`BasePlant` has it; the CasADi plants run a block in one compiled call).

Actuator chain (per simulation step): the commanded wrench is allocated to thruster forces by the
platform's :class:`~spaceval.control.allocation.ThrusterAllocator` with the *nominal* allocation matrix
(what the on-board software knows; forces clipped to the per-thruster limits, infeasible wrenches
saturate), the forces pass a first-order lag and per-thruster gain errors, and the delivered wrench is
``G_true μ`` (true lever arms). The allocator runs once per new command (zero-order hold).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from spaceval.control.allocation import AllocationResult, ThrusterAllocator
from spaceval.errors import SpacevalError
from spaceval.models.backend import CompiledFunction
from spaceval.models.quaternion import rotmat_c
from spaceval.platforms.loader import Platform
from spaceval.sim.config import PlantConfig, ThrusterConfig
from spaceval.sim.disturbances import WrenchProfile
from spaceval.sim.sensors import Measurement, MocapSensor


@dataclass(frozen=True)
class StepInfo:
    """Plant signals at time ``t`` [s] for logging (all wrenches [N, N·m]).

    * ``commanded`` (6,): body wrench requested by the controller (held);
    * ``achieved`` (6,): ``G μ_cmd`` of the allocated (clipped) forces, body frame;
    * ``applied`` (6,): wrench actually delivered after lag / gain errors / true lever arms, body frame
      (planar plants: out-of-plane components removed, the air bearings react them);
    * ``thruster_commands``, ``thruster_forces`` (m,) [N]: allocated and delivered forces;
    * ``saturated``: the commanded wrench was outside the thrusters' reach;
    * ``disturbance`` (6,): the true *external* disturbance in the d-convention [F_d (world), τ_d (body)]
      (floor field; tether + current for the BlueROV, the current expressed as the body wrench it adds to
      the model without current);
    * ``disturbance_equivalent`` (6,): the d (same convention) that makes the platform's **nominal** model
      driven by ``commanded`` reproduce the true acceleration now, i.e. the EKF's target:
      ``F(η)⁻¹ (M_nom ν̇_true − φ_nom(x) − u_cmd)``; contains the external disturbance plus model mismatch
      plus actuator errors (lag, saturation, gains).
    """

    t: float
    commanded: np.ndarray
    achieved: np.ndarray
    applied: np.ndarray
    thruster_commands: np.ndarray
    thruster_forces: np.ndarray
    saturated: bool
    disturbance: np.ndarray
    disturbance_equivalent: np.ndarray


@dataclass(frozen=True)
class StepBlock:
    """The plant's signals at each of ``n`` consecutive simulation ticks, from one :meth:`BasePlant.advance` call
    (row ``j``: the tick after the ``j+1``-th step). Same meaning and units as :class:`StepInfo`; ``x`` (n, 13) is
    the true state, ``x_meas`` (n, 13) and ``t_meas`` (n,) the latest measurement at each tick (sample-and-hold).
    The held command's signals ``commanded``, ``achieved`` (6,), ``thruster_commands`` (m,) and ``saturated``
    are one value for the whole block."""

    t: np.ndarray
    x: np.ndarray
    x_meas: np.ndarray
    t_meas: np.ndarray
    applied: np.ndarray
    thruster_forces: np.ndarray
    disturbance: np.ndarray
    disturbance_equivalent: np.ndarray
    commanded: np.ndarray
    achieved: np.ndarray
    thruster_commands: np.ndarray
    saturated: bool

    def __len__(self) -> int:
        return int(self.t.shape[0])


@runtime_checkable
class Plant(Protocol):
    """What the closed-loop runner needs from a truth simulator (see the module docstring)."""

    name: str
    dt: float

    @property
    def t(self) -> float: ...

    @property
    def state(self) -> np.ndarray: ...

    @property
    def info(self) -> StepInfo: ...

    @property
    def n_thrusters(self) -> int: ...

    def reset(self, x0: np.ndarray, seed: int | None = None) -> Measurement: ...

    def step(self, u_cmd: np.ndarray, duration: float) -> None: ...

    def measure(self) -> Measurement: ...


class ControlStep(Protocol):
    """What a controller returns per step: the applied body wrench ``u`` (6,) [N, N·m]; optionally
    ``u_space`` (6,), ``status``, ``solve_time_s``, ``iterations``, ``fallback`` (the runner logs them and fills
    missing ones with ``u``, ``""``, NaN, −1, False). :class:`~spaceval.control.nmpc.ControlOutput` is one."""

    u: np.ndarray


@runtime_checkable
class Controller(Protocol):
    """What the closed-loop runner needs from a controller (the NMPCs implement it).

    ``step(t, x, d_hat)``: the measured 13-state ``x`` and the fed disturbance estimate ``d_hat`` (6,) at time
    ``t`` [s] -> a :class:`ControlStep`; ``reset()``: forget everything from a previous run.
    """

    def step(self, t: float, x: np.ndarray, d_hat: np.ndarray) -> ControlStep: ...

    def reset(self) -> None: ...


class EstimateStep(Protocol):
    """What an estimator returns per update: filter state ``x``, covariance ``P``, the disturbance estimate
    ``d_hat`` (6,) with covariance ``d_cov`` (6×6) and ``nis`` (NaN after a pure prediction).
    :class:`~spaceval.control.ekf.Estimate` is one."""

    x: np.ndarray
    P: np.ndarray
    d_hat: np.ndarray
    d_cov: np.ndarray
    nis: float


@runtime_checkable
class Estimator(Protocol):
    """What the closed-loop runner needs from a disturbance estimator (the EKFs implement it).

    ``update(t, z, u, q)``: the measured twist ``z`` (6,), the wrench ``u`` (6,) held over the interval ending
    at ``t`` and the measured attitude ``q`` (4,) -> an :class:`EstimateStep`; ``reset()``: back to the prior.
    """

    def update(self, t: float, z: np.ndarray, u: np.ndarray, q: np.ndarray) -> EstimateStep: ...

    def reset(self) -> None: ...


def steps_in(duration: float, dt: float) -> int:
    """Number of whole steps of ``dt`` in ``duration`` [s]; :class:`SpacevalError` if not a whole number."""
    n = duration / dt
    k = int(round(n))
    if k < 0 or abs(n - k) > 1e-6 * max(1.0, n):
        raise SpacevalError(f"duration {duration:g} s is not a whole number of simulation steps of {dt:g} s")
    return k


def equivalent_disturbance_c(nominal: Any, x: ca.SX, nu_dot: ca.SX, u_cmd: ca.SX, planar: bool) -> ca.SX:
    """:attr:`StepInfo.disturbance_equivalent` as a CasADi expression: ``F(η)⁻¹ (M_nom ν̇ − φ_nom(x) − u_cmd)``
    for the true ``ν̇`` (6) at the state ``x`` (13) (what :meth:`BasePlant._equivalent_disturbance` computes)."""
    wr = ca.vertsplit(ca.mtimes(ca.DM(nominal.mass_matrix), nu_dot) - nominal.drift_wrench(x) - u_cmd)
    R = rotmat_c(ca.vertsplit(x[3:7]))
    d = [R[i][0] * wr[0] + R[i][1] * wr[1] + R[i][2] * wr[2] for i in range(3)] + wr[3:6]
    if planar:
        d[2] = d[3] = d[4] = 0.0
    return ca.vertcat(*d)


_BLOCK_CACHE: dict[tuple[Any, ...], ca.Function] = {}


def block_columns(a: np.ndarray) -> np.ndarray:
    """Rows (n, k) of per-step inputs as a block function's (k × n) argument."""
    return a.T if a.shape[0] > 1 else a[0]


def block_rows(a: np.ndarray, n: int) -> np.ndarray:
    """A block function's (w × n) output as n rows (n, w)."""
    return a.T if a.ndim == 2 else a.reshape(n, -1)


class ThrusterStage:
    """Allocation (nominal G, limits), per-thruster gains, first-order lag, true lever arms."""

    def __init__(self, platform: Platform, config: ThrusterConfig, dt: float, G_true: np.ndarray,
                 wrench_mask: np.ndarray | None) -> None:
        self.allocator = ThrusterAllocator.from_platform(platform)
        self.m = platform.thrusters.count
        self.G_true = np.asarray(G_true, float)
        self.lo, self.hi = platform.thrusters.min, platform.thrusters.max
        self.config = config
        self.alpha = 1.0 if config.lag_tau_s <= 0.0 else 1.0 - math.exp(-dt / config.lag_tau_s)
        self.mask = wrench_mask
        self.ideal_geometry = bool(np.array_equal(self.G_true, platform.G))
        self.fault = config.fault if config.fault.kind != "none" else None
        if self.fault is not None and self.fault.thruster >= self.m:
            raise SpacevalError(f"thruster fault on thruster {self.fault.thruster}, but the platform has "
                                f"{self.m} thrusters (0 to {self.m - 1})", where="thrusters.fault.thruster")
        self.fault_active = False

    def reset(self, rng: np.random.Generator) -> None:
        """New gain realisation from ``rng``; thrusters off; no command."""
        if self.config.gain_std > 0.0:
            self.gains = np.clip(1.0 + self.config.gain_std * rng.standard_normal(self.m), 0.5, 1.5)
        else:
            self.gains = None
        self.mu = np.zeros(self.m)  # delivered forces [N]
        self._u: np.ndarray | None = None
        self._ukey = b""
        self.result: AllocationResult | None = None
        self.mu_cmd = np.zeros(self.m)
        self.commanded = np.zeros(6)
        self.achieved = np.zeros(6)
        self.applied = np.zeros(6)
        self.saturated = False
        self.fault_active = False

    def command(self, u_cmd: np.ndarray) -> None:
        """Allocate a new commanded body wrench (skipped when unchanged)."""
        key = u_cmd.tobytes()
        if key == self._ukey:
            return
        self._ukey = key
        self._u = u_cmd.copy()
        self.commanded = self._u
        res = self.allocator.allocate(u_cmd)
        self.result = res
        self.mu_cmd = np.clip(res.forces, self.lo, self.hi)
        if self.gains is not None:
            self.mu_cmd = self.mu_cmd * self.gains  # gains act on what the thruster produces
        if self.fault_active:
            self.mu_cmd = self._faulted(self.mu_cmd)
        self.achieved = res.achieved
        self.saturated = bool(res.saturated)

    def advance(self) -> np.ndarray:
        """One simulation step of the lag; returns the delivered body wrench (6,)."""
        if self.alpha >= 1.0:
            if self.mu is not self.mu_cmd:
                self.mu = self.mu_cmd
                self.applied = self._wrench(self.mu)
        else:
            self.mu = self.mu + self.alpha * (self.mu_cmd - self.mu)
            self.applied = self._wrench(self.mu)
        return self.applied

    def advance_many(self, n: int, fault_at: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``n`` steps of :meth:`advance`: the delivered forces (n, m) [N] and body wrenches (n, 6) after each.
        ``fault_at``: the configured fault starts before that step (see :meth:`start_fault`)."""
        mus, ws = np.empty((n, self.m)), np.empty((n, 6))
        for j in range(n):
            if j == fault_at:
                self.start_fault()
            ws[j] = self.advance()
            mus[j] = self.mu
        return mus, ws

    # --- a thruster fault (ThrusterFaultConfig), kept apart from the healthy chain above ---------------------
    def fault_step(self, k0: int, n: int, dt: float) -> int | None:
        """The step (0..n−1) of the block of ``n`` steps from tick ``k0`` before which the fault starts, if any."""
        if self.fault is None or self.fault_active:
            return None
        k = max(0, math.ceil(self.fault.t_start_s / dt - 1e-9))
        return k - k0 if k < k0 + n else None

    def start_fault(self) -> None:
        """The configured fault starts now: it acts on the forces commanded from here on."""
        self.fault_active = True
        self.mu_cmd = self._faulted(self.mu_cmd)

    def _faulted(self, mu_cmd: np.ndarray) -> np.ndarray:
        f = self.fault
        mu = np.array(mu_cmd, dtype=float)
        i = f.thruster
        if f.kind == "stuck_off":
            mu[i] = 0.0
        elif f.kind == "weakened":
            mu[i] *= f.factor
        else:  # stuck_on: a fraction of its largest force (of its largest magnitude for a reversible thruster)
            mu[i] = f.factor * (self.hi[i] if abs(self.hi[i]) >= abs(self.lo[i]) else self.lo[i])
        return mu

    def _wrench(self, mu: np.ndarray) -> np.ndarray:
        if (self.ideal_geometry and self.gains is None and self.result is not None
                and mu is self.mu_cmd and self.alpha >= 1.0 and not self.fault_active):
            w = self.result.achieved.copy()  # bit-identical to the allocator's G μ
        else:
            w = self.G_true @ mu
        if self.mask is not None:
            w = w * self.mask
        return w


class BasePlant(ABC):
    """Time stepping, actuators, sensor and info shared by the concrete plants.

    Subclasses set ``self.platform``, ``self.nominal`` (the controllers' model of this platform),
    ``self.planar`` and implement :meth:`_sim_step` (one RK4 step with the applied wrench and the
    plant's own disturbances), :meth:`_external_disturbance` and :meth:`_true_xdot`.
    """

    name = "plant"
    #: whether the subclass's whole step is CasADi (:meth:`_tick_function`, :meth:`_block_inputs`)
    compiled_step = False

    def __init__(self, config: PlantConfig, platform: Platform, G_true: np.ndarray, planar: bool) -> None:
        self.config = config
        self.platform = platform
        self.dt = config.dt
        self.planar = planar
        mask = np.array([1.0, 1.0, 0.0, 0.0, 0.0, 1.0]) if planar else None
        self.thrusters = ThrusterStage(platform, config.thrusters, self.dt, G_true, mask)
        self.sensor = MocapSensor(config.sensor, planar)
        self.added = WrenchProfile(config.wrench)  # campaigns' added wrench profile (inactive by default)
        self._mask6 = mask
        self._sensor_every = max(1, int(round(config.sim_rate_hz / config.sensor.rate_hz)))
        self._x = np.zeros(13)
        self._x[3] = 1.0
        self._k = 0
        self._info: StepInfo | None = None
        self._last_block: StepBlock | None = None
        self.seed: int | None = None
        self._block_fns: dict[int, CompiledFunction] = {}
        # a compiled step samples the sensor itself when the sensor samples at every tick
        self._inline_sensor = self.compiled_step and config.sensor.enabled and self._sensor_every == 1

    # --- interface ---------------------------------------------------------------------------------
    @property
    def t(self) -> float:
        """Simulation time [s] (a whole number of steps)."""
        return self._k * self.dt

    @property
    def state(self) -> np.ndarray:
        """True state (13,) ``[p_W, q, v_B, ω_B]`` (a copy)."""
        return self._x.copy()

    @property
    def n_thrusters(self) -> int:
        return self.thrusters.m

    def reset(self, x0: np.ndarray, seed: int | None = None) -> Measurement:
        """Restart at t = 0 from the true state ``x0`` (13,); every random stream from ``seed``.

        ``seed=None`` uses ``config.seed``. The environment (field, current, gains) uses
        ``config.environment_seed`` if set, else the same seed (see :mod:`spaceval.sim.config`).
        """
        x = np.array(x0, dtype=float).reshape(13)
        if not np.all(np.isfinite(x)):
            raise SpacevalError("initial state must be finite")
        nq = np.linalg.norm(x[3:7])
        if nq == 0:
            raise SpacevalError("initial quaternion must be non-zero")
        x[3:7] /= nq
        self.seed = int(self.config.seed if seed is None else seed)
        env_seed = self.config.environment_seed if self.config.environment_seed is not None else self.seed
        env_rng, thr_rng = (np.random.default_rng(s) for s in np.random.SeedSequence([env_seed, 1]).spawn(2))
        sensor_rng = np.random.default_rng(np.random.SeedSequence([self.seed, 2]))
        self._x = self._project(x)
        self._k = 0
        self._build_environment(env_rng)
        self.thrusters.reset(thr_rng)
        self.thrusters.command(np.zeros(6))
        self.thrusters.advance()
        self.sensor.reset(0.0, self._x, sensor_rng)
        self._info = None
        self._last_block = None
        return self.sensor.latest()

    def step(self, u_cmd: np.ndarray, duration: float) -> None:
        """Hold the body wrench ``u_cmd`` (6,) [N, N·m] for ``duration`` [s] (whole simulation steps)."""
        self._advance(u_cmd, steps_in(duration, self.dt), signals=False)

    def advance(self, u_cmd: np.ndarray, n: int) -> StepBlock:
        """Hold the body wrench ``u_cmd`` (6,) [N, N·m] for ``n`` simulation steps; the signals at every tick.

        The same simulation as ``step(u_cmd, n·dt)``; what the closed-loop runner calls once per controller
        period instead of one ``step`` and one ``info`` per tick."""
        block = self._advance(u_cmd, int(n), signals=True)
        assert block is not None
        return block

    def _advance(self, u_cmd: np.ndarray, n: int, signals: bool) -> StepBlock | None:
        u = np.asarray(u_cmd, dtype=float).reshape(6)
        if not math.isfinite(float(u.sum())):
            raise SpacevalError(f"commanded wrench is not finite at t = {self.t:.3f} s: {u}")
        thr = self.thrusters
        thr.command(u)
        self._info = None
        self._last_block = None
        if n <= 0:
            return None if not signals else self._empty_block()
        k0 = self._k
        mus, ws = thr.advance_many(n, thr.fault_step(k0, n, self.dt))
        every = self._sensor_every
        prev = self.sensor.latest() if every > 1 else None
        X, D, DEQ, Z = self._simulate(self._x, ws, k0, thr.commanded, signals)
        self._k = k0 + n
        self._x = X[-1].copy()
        ticks = k0 + 1 + np.arange(n)
        t = ticks * self.dt
        sel = np.flatnonzero(ticks % every == 0) if every > 1 else np.arange(n)
        if Z is not None:  # the compiled step took the samples
            xm, tm = Z, t
        elif sel.size:
            xm, tm = self.sensor.update_many(t[sel], X[sel])
        if not signals:
            return None
        if every == 1:
            x_meas, t_meas = xm, tm
        else:  # sample-and-hold: the latest sample at or before each tick
            assert prev is not None
            idx = np.searchsorted(sel, np.arange(n), side="right")  # 0: none yet in this block
            rows = np.vstack([prev.x[None, :], xm]) if sel.size else prev.x[None, :]
            times = np.concatenate([[prev.t], tm]) if sel.size else np.array([prev.t])
            x_meas, t_meas = rows[idx], times[idx]
        block = StepBlock(t=t, x=X, x_meas=x_meas, t_meas=t_meas, applied=ws, thruster_forces=mus, disturbance=D,
                          disturbance_equivalent=DEQ, commanded=thr.commanded.copy(), achieved=np.array(thr.achieved),
                          thruster_commands=np.array(thr.mu_cmd), saturated=thr.saturated)
        self._last_block = block  # Plant.info reads its last tick
        return block

    def _empty_block(self) -> StepBlock:
        thr, m = self.thrusters, self.thrusters.m
        e6, e13 = np.empty((0, 6)), np.empty((0, 13))
        return StepBlock(t=np.empty(0), x=e13, x_meas=e13, t_meas=np.empty(0), applied=e6,
                         thruster_forces=np.empty((0, m)), disturbance=e6, disturbance_equivalent=e6,
                         commanded=thr.commanded.copy(), achieved=np.array(thr.achieved),
                         thruster_commands=np.array(thr.mu_cmd), saturated=thr.saturated)

    def _simulate(self, x: np.ndarray, wrenches: np.ndarray, k0: int, u_cmd: np.ndarray, signals: bool
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """Steps from tick ``k0`` with the delivered body wrenches ``wrenches`` (n, 6), one per step -> the states
        (n, 13) after each step, the external and the equivalent disturbance (n, 6) there (zeros if not
        ``signals`` on the generic path) and, if the step took the sensor's samples itself, the measurements
        (n, 13) (else ``None``: the caller samples).

        Plants whose step is CasADi (``compiled_step``) run the whole block in one call of the unrolled
        :meth:`_tick_function` (with the sensor inlined when it samples every tick); the others step
        :meth:`_sim_step` one tick at a time (keeping ``self._k`` current for plants that read it)."""
        n, dt = wrenches.shape[0], self.dt
        if self.compiled_step:
            E, P = self._block_inputs(k0, n)
            inline = self._inline_sensor
            args = [x, block_columns(wrenches), u_cmd, block_columns(E), P]
            if inline:
                args += [self.sensor.memory, block_columns(self.sensor.noise.take(n))]
            if self.added.active:  # the added wrench at each step's start (d-convention), last: at the end
                args.append(np.array([self.added.d((k0 + j) * dt) for j in range(n + 1)]).T)  # 6 × (n + 1)
            out = self._block_function(n)(*args)
            X, D, DEQ = (block_rows(o, n) for o in out[:3])
            if not inline:
                return X, D, DEQ, None
            Z = block_rows(out[3], n)
            self.sensor.set_memory(out[4], (k0 + n) * dt, Z[-1])
            return X, D, DEQ, Z
        X, D, DEQ = np.empty((n, 13)), np.zeros((n, 6)), np.zeros((n, 6))
        added = self.added.active
        for j in range(n):
            w = wrenches[j] + self._added_body(x, (k0 + j) * dt) if added else wrenches[j]
            x = self._sim_step(x, w, (k0 + j) * dt)
            self._k = k0 + j + 1
            X[j] = x
            if signals:
                t = self._k * dt
                D[j] = self._external_disturbance(x, t)
                if added:  # the equivalent disturbance with the wrench just applied (as the compiled ticks)
                    D[j] += self._added_d(t)
                DEQ[j] = self._equivalent_disturbance(x, self._true_xdot(x, w, t), u_cmd)
        return X, D, DEQ, None

    def measure(self) -> Measurement:
        """Latest noisy measurement (sample-and-hold between sensor samples)."""
        return self.sensor.latest()

    @property
    def info(self) -> StepInfo:
        """Actuator and disturbance signals at the current time (computed on demand, cached)."""
        b = self._last_block
        if self._info is None and b is not None:
            self._info = StepInfo(t=float(b.t[-1]), commanded=b.commanded.copy(), achieved=b.achieved.copy(),
                                  applied=b.applied[-1].copy(), thruster_commands=b.thruster_commands.copy(),
                                  thruster_forces=b.thruster_forces[-1].copy(), saturated=b.saturated,
                                  disturbance=b.disturbance[-1].copy(),
                                  disturbance_equivalent=b.disturbance_equivalent[-1].copy())
        if self._info is None:
            thr = self.thrusters
            x, t = self._x, self.t
            d_ext = self._external_disturbance(x, t)
            applied = thr.applied
            if self.added.active:
                d_ext = d_ext + self._added_d(t)
                applied = applied + self._added_body(x, t)
            xdot = self._true_xdot(x, applied, t)
            d_eq = self._equivalent_disturbance(x, xdot, thr.commanded)
            self._info = StepInfo(t=t, commanded=thr.commanded.copy(), achieved=np.array(thr.achieved),
                                  applied=np.array(thr.applied), thruster_commands=np.array(thr.mu_cmd),
                                  thruster_forces=np.array(thr.mu), saturated=thr.saturated,
                                  disturbance=d_ext, disturbance_equivalent=d_eq)
        return self._info

    # --- helpers -------------------------------------------------------------------------------------
    def _added_d(self, t: float) -> np.ndarray:
        """The added wrench profile in the d-convention (planar plants: without its out-of-plane part)."""
        d = self.added.d(t)
        return d if self._mask6 is None else d * self._mask6

    def _added_body(self, x: np.ndarray, t: float) -> np.ndarray:
        """The added wrench profile as a body wrench on ``x`` (planar plants: the bearings react its out-of-plane part)."""
        w = self.added.body_wrench(x, t)
        return w if self._mask6 is None else w * self._mask6

    def _block_function(self, n: int) -> CompiledFunction:
        """The ``n``-step function of :meth:`_build_block` behind a buffer. Built once per process for the same
        physics (:meth:`_block_key`, the sensor) and ``n``: a campaign that builds a plant per run pays it once."""
        fn = self._block_fns.get(n)
        if fn is None:
            sensor = (self.config.sensor, self.planar) if self._inline_sensor else None
            key = (type(self).__name__, self.dt, n, sensor, self.added.active, *self._block_key())
            f = _BLOCK_CACHE.get(key)
            if f is None:
                f = self._build_block(n)
                if len(_BLOCK_CACHE) >= 64:
                    _BLOCK_CACHE.pop(next(iter(_BLOCK_CACHE)))
                _BLOCK_CACHE[key] = f
            fn = self._block_fns[n] = CompiledFunction(f)
        return fn

    def _build_block(self, n: int) -> ca.Function:
        """``n`` steps of :meth:`_tick_function` unrolled into one function (x (13), w (6×n), u_cmd (6), e (k×n),
        p) -> (X (13×n), D (6×n), D_eq (6×n)) (inlined by CasADi; evaluated by its virtual machine). With the
        sensor inlined, also (sensor memory s, standard normal draws (6×n)) -> (…, Z (13×n), s⁺): a sample of
        :func:`~spaceval.sim.sensors.sensor_function` after each step."""
        tick = self._tick_function()
        x0, W, u = ca.SX.sym("x", 13), ca.SX.sym("w", 6, n), ca.SX.sym("u_cmd", 6)
        E, P = ca.SX.sym("e", tick.size1_in(3), n), ca.SX.sym("p", tick.size1_in(4))
        ins = [x0, W, u, E, P]
        sample = self.sensor.function if self._inline_sensor else None
        if sample is not None:
            S, NZ = ca.SX.sym("s", sample.size1_in(0)), ca.SX.sym("noise", 6, n)
            ins += [S, NZ]
        # the added wrench (d-convention) at each step's start and, in the last column, at the block's end
        A = ca.SX.sym("added", 6, n + 1) if self.added.active else None
        if A is not None:
            ins.append(A)
        mask = ca.DM(self._mask6 if self._mask6 is not None else np.ones(6))
        xs, ds, deqs, zs = [], [], [], []
        xk = x0
        for j in range(n):
            wj = W[:, j]
            if A is not None:  # [R(q)ᵀ F_W; τ_B] at the step start, added to the thrusters' wrench
                R = rotmat_c(ca.vertsplit(xk[3:7]))
                FB = [R[0][i] * A[0, j] + R[1][i] * A[1, j] + R[2][i] * A[2, j] for i in range(3)]
                wj = wj + mask * ca.vertcat(*FB, A[3:6, j])
            xk, d, deq = tick(xk, wj, u, E[:, j], P)
            if A is not None:
                d = d + mask * A[:, j + 1]  # reported at the tick after the step, as the environment's
            xs.append(xk)
            ds.append(d)
            deqs.append(deq)
            if sample is not None:
                S, z = sample(S, xk, NZ[:, j])
                zs.append(z)
        outs = [ca.horzcat(*xs), ca.horzcat(*ds), ca.horzcat(*deqs)]
        if sample is not None:
            outs += [ca.horzcat(*zs), S]
        return ca.Function(f"{self.name}_block_{n}", ins, outs)

    def _block_inputs(self, k0: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """For :meth:`_tick_function`: the environment's inputs of the steps from tick ``k0`` (n, k) and the
        realisation's constants ``p``."""
        raise NotImplementedError

    def _tick_function(self) -> ca.Function:
        """For plants whose whole step is CasADi: one simulation step (x (13), w (6), u_cmd (6), e (k), p) ->
        (x⁺, D (6), D_eq (6)): the state after the step with the delivered wrench ``w``, and the external and the
        equivalent disturbance there (:class:`StepInfo`); ``e``: the environment's inputs of this step, ``p``:
        the realisation's constants."""
        raise NotImplementedError

    def _block_key(self) -> tuple[Any, ...]:
        """Everything besides the step and ``n`` that :meth:`_build_block`'s function depends on (hashable)."""
        raise NotImplementedError

    def _equivalent_disturbance(self, x: np.ndarray, xdot: np.ndarray, u_cmd: np.ndarray) -> np.ndarray:
        nom = self.nominal
        wrench = nom.mass_matrix @ xdot[7:13] - self._nominal_drift(x) - u_cmd
        R = np.array(rotmat_c(x[3:7].tolist()))
        d = np.concatenate([R @ wrench[:3], wrench[3:]])
        if self.planar:
            d[2] = d[3] = d[4] = 0.0
        return d

    def _project(self, x: np.ndarray) -> np.ndarray:
        return x

    @abstractmethod
    def _build_environment(self, rng: np.random.Generator) -> None:
        """Draw the environment realisation (field, current, …)."""

    @abstractmethod
    def _sim_step(self, x: np.ndarray, wrench_B: np.ndarray, t: float) -> np.ndarray:
        """One simulation step from ``x`` at time ``t`` with the delivered body wrench held."""

    @abstractmethod
    def _external_disturbance(self, x: np.ndarray, t: float) -> np.ndarray:
        """True external disturbance (6,) in the d-convention at (x, t)."""

    @abstractmethod
    def _true_xdot(self, x: np.ndarray, wrench_B: np.ndarray, t: float) -> np.ndarray:
        """The plant's true ẋ (13,) at (x, t) with the delivered wrench."""

    @abstractmethod
    def _nominal_drift(self, x: np.ndarray) -> np.ndarray:
        """φ_nom(x) (6,) of the controllers' nominal model."""

