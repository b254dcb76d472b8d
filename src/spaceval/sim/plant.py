"""The truth-plant interface and the machinery every plant shares (actuators, sensor, time stepping).

A *plant* is the simulated reality a controller is validated against. It is deliberately **not** the
controllers' model: its parameters, actuators, disturbances and sensors differ (see
:mod:`spaceval.sim.config`). The interface (:class:`Plant`) is what the closed-loop runner and any other
backend (e.g. a Basilisk CubeSat) implement:

* ``reset(x0, seed) -> Measurement``: truth state ``x0`` (13,) at t = 0, all randomness from ``seed``;
* ``step(u_cmd, duration)``: hold the commanded body wrench ``u_cmd`` = [F_B (N), τ_B (N·m)] for
  ``duration`` [s], a whole number of simulation steps (else :class:`SpacevalError`);
* ``measure() -> Measurement``: the latest noisy measurement (pose + derived twist);
* ``state``: the true 13-state; ``t``: time [s]; ``info``: :class:`StepInfo` at the current time.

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
from typing import Protocol, runtime_checkable

import numpy as np

from spaceval.control.allocation import AllocationResult, ThrusterAllocator
from spaceval.errors import SpacevalError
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

    # --- a thruster fault (ThrusterFaultConfig), kept apart from the healthy chain above ---------------------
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
        self.seed: int | None = None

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
        return self.sensor.latest()

    def step(self, u_cmd: np.ndarray, duration: float) -> None:
        """Hold the body wrench ``u_cmd`` (6,) [N, N·m] for ``duration`` [s] (whole simulation steps)."""
        n = steps_in(duration, self.dt)
        u = np.asarray(u_cmd, dtype=float).reshape(6)
        if not math.isfinite(float(u.sum())):
            raise SpacevalError(f"commanded wrench is not finite at t = {self.t:.3f} s: {u}")
        thr = self.thrusters
        thr.command(u)
        every = self._sensor_every
        fault, added = thr.fault, self.added.active
        for _ in range(n):
            if fault is not None and not thr.fault_active and self._k * self.dt >= fault.t_start_s - 1e-9:
                thr.start_fault()
            w = thr.advance()
            if added:
                w = w + self._added_body(self._x, self._k * self.dt)
            self._x = self._sim_step(self._x, w, self._k * self.dt)
            self._k += 1
            if self._k % every == 0:
                self.sensor.update(self._k * self.dt, self._x)
        self._info = None

    def measure(self) -> Measurement:
        """Latest noisy measurement (sample-and-hold between sensor samples)."""
        return self.sensor.latest()

    @property
    def info(self) -> StepInfo:
        """Actuator and disturbance signals at the current time (computed on demand, cached)."""
        if self._info is None:
            thr = self.thrusters
            x, t = self._x, self.t
            d_ext = self._external_disturbance(x, t)
            applied = thr.applied
            if self.added.active:
                d_ext = d_ext + self.added.d(t) * (1.0 if self._mask6 is None else self._mask6)
                applied = applied + self._added_body(x, t)
            xdot = self._true_xdot(x, applied, t)
            d_eq = self._equivalent_disturbance(x, xdot, thr.commanded)
            self._info = StepInfo(t=t, commanded=thr.commanded.copy(), achieved=np.array(thr.achieved),
                                  applied=np.array(thr.applied), thruster_commands=np.array(thr.mu_cmd),
                                  thruster_forces=np.array(thr.mu), saturated=thr.saturated,
                                  disturbance=d_ext, disturbance_equivalent=d_eq)
        return self._info

    # --- helpers -------------------------------------------------------------------------------------
    def _added_body(self, x: np.ndarray, t: float) -> np.ndarray:
        """The added wrench profile as a body wrench (planar plants: the air bearings react its out-of-plane part)."""
        w = self.added.body_wrench(x, t)
        return w if self._mask6 is None else w * self._mask6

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

