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

import hashlib
import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from spaceval.control.allocation import AllocationResult, ThrusterAllocator
from spaceval.control.codegen import PORTABLE_FLAGS, compile_function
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
_LIFTED_CACHE: dict[str, ca.Function] = {}
_STEP_CACHE: dict[tuple[Any, ...], ca.Function] = {}


def lift_constants(fn: ca.Function) -> tuple[str, np.ndarray, Any]:
    """``(digest, constants, structure)`` of an SX function: the values of its algorithm's constants in order, and
    its algorithm without them (``structure``, hashable; ``digest`` its SHA-256): two functions with equal digests
    compute the same operations on the same operands and differ only in their constants' values.

    A plant's step function embeds its physical parameters (the sampled model mismatch) as such constants;
    :func:`lifted_function` turns the structure into one function that takes them as an input, evaluating the
    same operations in the same order: the same numbers, bit for bit, for every parameter value."""
    consts: list[float] = []
    instr: list[tuple[Any, ...]] = []
    for k in range(fn.n_instructions()):
        op = fn.instruction_id(k)
        if op == ca.OP_CONST:
            consts.append(fn.instruction_constant(k))
            instr.append((op, fn.instruction_output(k)[0]))
        else:
            a = tuple(fn.instruction_input(k))
            if op in (ca.OP_CALL, ca.OP_PARAMETER) or not 1 <= len(a) <= 2:  # not an elementwise SX operation
                raise ValueError(f"lift_constants: {fn.name()} has an operation it cannot replay (op {op})")
            instr.append((op, a, tuple(fn.instruction_output(k))))

    def sp(s: ca.Sparsity) -> tuple[Any, ...]:
        return (s.size1(), s.size2(), tuple(s.colind()), tuple(s.row()))

    structure = (fn.name(), tuple(fn.name_in()), tuple(sp(fn.sparsity_in(i)) for i in range(fn.n_in())),
                 tuple(fn.name_out()), tuple(sp(fn.sparsity_out(i)) for i in range(fn.n_out())), tuple(instr))
    digest = hashlib.sha256(repr(structure).encode()).hexdigest()
    return digest, np.array(consts, dtype=float), structure


def lifted_function(digest: str, structure: Any) -> ca.Function:
    """The function of :func:`lift_constants`' ``structure`` with its constants as one more, last input ``c``
    (kept per process by ``digest``)."""
    fn = _LIFTED_CACHE.get(digest)
    if fn is not None:
        return fn
    name, names_in, sp_in, names_out, sp_out, instr = structure

    def sparsity(t: tuple[Any, ...]) -> ca.Sparsity:
        return ca.Sparsity(t[0], t[1], list(t[2]), list(t[3]))

    ins = [ca.SX.sym(n, sparsity(t)) for n, t in zip(names_in, sp_in, strict=True)]
    n_const = sum(1 for i in instr if i[0] == ca.OP_CONST)
    C = ca.SX.sym("c", n_const)
    outs: list[list[Any]] = [[None] * len(t[3]) for t in sp_out]
    w: dict[int, Any] = {}
    j = 0
    for ins_k in instr:
        op = ins_k[0]
        if op == ca.OP_CONST:
            w[ins_k[1]] = C[j]
            j += 1
            continue
        a, o = ins_k[1], ins_k[2]
        if op == ca.OP_INPUT:
            w[o[0]] = ins[a[0]].nz[a[1]]
        elif op == ca.OP_OUTPUT:
            outs[o[0]][o[1]] = w[a[0]]
        elif len(a) == 1:
            w[o[0]] = ca.SX.unary(op, w[a[0]])
        else:
            w[o[0]] = ca.SX.binary(op, w[a[0]], w[a[1]])
    res = [ca.SX(sparsity(t), ca.vertcat(*nz)) if nz else ca.SX(sparsity(t)) for t, nz in zip(sp_out, outs, strict=True)]
    fn = ca.Function(name, [*ins, C], res, [*names_in, "c"], list(names_out))
    if len(_LIFTED_CACHE) >= 32:
        _LIFTED_CACHE.pop(next(iter(_LIFTED_CACHE)))
    _LIFTED_CACHE[digest] = fn
    return fn


def lag_step(mu: Any, mu_cmd: Any, alpha: Any) -> Any:
    """One step of the thrusters' first-order lag, ``μ + α (μ_cmd − μ)`` with ``α = 1 − e^(−dt/τ)`` (the exact
    discretisation of τ μ̇ = μ_cmd − μ for a command held over the step), for floats, NumPy arrays and CasADi
    symbols alike: :class:`ThrusterStage`, the plants' compiled blocks and the Basilisk plant's compiled thruster
    call all use it, so their forces agree to the bit."""
    return mu + alpha * (mu_cmd - mu)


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
        self.mu_cmd = np.minimum(np.maximum(res.forces, self.lo), self.hi)  # = np.clip, without its wrapper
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
            self.mu = lag_step(self.mu, self.mu_cmd, self.alpha)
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


class _BlockBuffer:
    """A plant block function (:meth:`BasePlant._build_block`) behind a CasADi buffer: its arguments and results
    as preallocated arrays that the caller fills and reads in place. A CasADi (k × n) matrix is stored column by
    column, i.e. as a C-ordered NumPy (n, k) array, so per-step rows go in and out without transposing."""

    def __init__(self, fn: ca.Function, n: int) -> None:
        def arr(shape: tuple[int, int]) -> np.ndarray:
            rows, cols = shape
            return np.zeros(rows) if cols == 1 else np.zeros((cols, rows))

        self.function = fn
        names = fn.name_in()
        self._ins = [arr(fn.size_in(i)) for i in range(fn.n_in())]
        by = dict(zip(names, self._ins, strict=True))
        self.x0, self.mu0, self.mu_cmd, self.G = by["x"], by["mu0"], by["mu_cmd"], by["G"]
        self.alpha, self.u, self.e, self.p = by["alpha"], by["u_cmd"], by["e"], by["p"]
        self.s, self.noise, self.added = by.get("s"), by.get("noise"), by.get("added")
        # the step's and the sensor's constants (physical parameters, noise levels: :func:`lift_constants`)
        self.c, self.cs = by.get("c"), by.get("cs")
        self.out = np.zeros((n, fn.size1_out(0)))
        self.ticks = 1 + np.arange(n)  # the block's ticks after its first one's predecessor
        self.s_out = np.zeros(fn.size1_out(1)) if fn.n_out() > 1 else None
        buf, self.trigger = fn.buffer()
        for i, a in enumerate(self._ins):
            buf.set_arg(i, memoryview(a.reshape(-1)))
        buf.set_res(0, memoryview(self.out.reshape(-1)))
        if self.s_out is not None:
            buf.set_res(1, memoryview(self.s_out))
        self._buf = buf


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
        self._block_fns: dict[int, _BlockBuffer] = {}
        self._lifted_fns: dict[str, tuple[str, np.ndarray, ca.Function]] = {}
        # a compiled step samples the sensor itself when the sensor samples at every tick
        self._inline_sensor = self.compiled_step and config.sensor.enabled and self._sensor_every == 1
        #: run the blocks of a CasADi step through the tick compiled to C (:meth:`_compiled_block`; set before the
        #: first block, e.g. by :func:`spaceval.validation.scenario.fly` for a compiled scenario); False: the
        #: CasADi VM. The same numbers either way (portable flags: no FMA contraction)
        self.compiled = False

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
        if self.compiled_step:
            return self._advance_compiled(n, k0, signals)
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

    def _advance_compiled(self, n: int, k0: int, signals: bool) -> StepBlock | None:
        """:meth:`_advance` of a plant whose step is CasADi: the thruster lag and true geometry, ``n`` ticks of
        :meth:`_tick_function` and (sampling every tick) the sensor in one call of :meth:`_build_block`'s
        function, its inputs written into and its outputs read from preallocated arrays (:class:`_BlockBuffer`)."""
        thr, dt = self.thrusters, self.dt
        b = self._block_buffer(n)
        b.x0[:] = self._x
        b.mu0[:] = thr.mu
        b.mu_cmd[:] = thr.mu_cmd
        j = thr.fault_step(k0, n, dt)
        if j is not None:  # the fault starts before step j of the block
            thr.start_fault()
            b.mu_cmd[j:] = thr.mu_cmd
        b.u[:] = thr.commanded
        E, P = self._block_inputs(k0, n)
        if E.shape[1]:
            b.e[:] = E
        b.p[:] = P
        if b.s is not None:
            b.s[:] = self.sensor.memory
            b.noise[:] = self.sensor.noise.take(n)
        if b.added is not None:  # the added wrench at each step's start (d-convention), last: at the end
            b.added[:] = self.added.d_many([(k0 + i) * dt for i in range(n + 1)])
        b.trigger()
        out = b.out.copy()
        m = thr.m
        X, D, DEQ = out[:, 0:13], out[:, 13:19], out[:, 19:25]
        mus, ws = out[:, 25:25 + m], out[:, 25 + m:31 + m]
        thr.mu, thr.applied = mus[-1].copy(), ws[-1].copy()
        self._k = k0 + n
        self._x = X[-1].copy()
        t = (k0 + b.ticks) * dt
        if b.s is not None:
            Z = out[:, 31 + m:44 + m]
            self.sensor.set_memory(b.s_out.copy(), t[-1], Z[-1])
            x_meas, t_meas = Z, t
        else:  # a slower sensor: samples on its ticks, held in between
            every = self._sensor_every
            prev = self.sensor.latest()
            ticks = k0 + 1 + np.arange(n)
            sel = np.flatnonzero(ticks % every == 0)
            if sel.size:
                xm, tm = self.sensor.update_many(t[sel], X[sel])
            if not signals:
                return None
            idx = np.searchsorted(sel, np.arange(n), side="right")  # 0: none yet in this block
            rows = np.vstack([prev.x[None, :], xm]) if sel.size else prev.x[None, :]
            times = np.concatenate([[prev.t], tm]) if sel.size else np.array([prev.t])
            x_meas, t_meas = rows[idx], times[idx]
        if not signals:
            return None
        block = StepBlock(t=t, x=X, x_meas=x_meas, t_meas=t_meas, applied=ws, thruster_forces=mus, disturbance=D,
                          disturbance_equivalent=DEQ, commanded=thr.commanded.copy(), achieved=thr.achieved.copy(),
                          thruster_commands=thr.mu_cmd.copy(), saturated=thr.saturated)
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

        Steps :meth:`_sim_step` one tick at a time (keeping ``self._k`` current for plants that read it); plants
        whose step is CasADi (``compiled_step``) run the whole block, thrusters included, in one call instead
        (:meth:`_advance_compiled`)."""
        n, dt = wrenches.shape[0], self.dt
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

    def _block_buffer(self, n: int) -> _BlockBuffer:
        """The ``n``-step function of :meth:`_build_block` behind a buffer (:class:`_BlockBuffer`). The function is
        built once per process for the same structure of the step (:meth:`_lifted_tick`: the physics without its
        parameters' values), the sensor, the thrusters' count and ``n``: a campaign that builds a plant per run,
        with its own sampled mismatch, pays it once. The step's constants (the true and nominal parameters), the
        true thruster geometry and the lag factor are inputs (set here, per plant)."""
        buf = self._block_fns.get(n)
        if buf is None:
            digest, consts, tick = self._lifted("tick")
            sdigest, sconsts, sensor = self._lifted("sensor") if self._inline_sensor else (None, None, None)
            key = (type(self).__name__, self.dt, n, sdigest, self.added.active, self.thrusters.m, digest,
                   self.compiled)
            f = _BLOCK_CACHE.get(key)
            if f is None:
                f = (self._compiled_block(n, key[:3] + key[4:7], tick, sensor) if self.compiled else
                     self._build_block(n, tick, sensor))
                if len(_BLOCK_CACHE) >= 64:
                    _BLOCK_CACHE.pop(next(iter(_BLOCK_CACHE)))
                _BLOCK_CACHE[key] = f
            buf = self._block_fns[n] = _BlockBuffer(f, n)
            thr = self.thrusters
            buf.G[:] = (thr.G_true if thr.mask is None else thr.G_true * thr.mask[:, None]).T
            buf.alpha[:] = thr.alpha
            buf.c[:] = consts
            if buf.cs is not None:
                buf.cs[:] = sconsts
        return buf

    def _lifted(self, which: str) -> tuple[str, np.ndarray, ca.Function]:
        """(digest, constants, function) of :meth:`_tick_function` (``which="tick"``) or of the sensor's sample
        function (``"sensor"``) with its constants lifted to a last input (:func:`lift_constants`,
        :func:`lifted_function`): the block functions are kept per process by the digests, so plants whose
        parameters differ (a campaign samples the model mismatch and the sensor noise per run) share them and
        pass their own constants."""
        out = self._lifted_fns.get(which)
        if out is None:
            digest, consts, structure = lift_constants(self._tick_function() if which == "tick"
                                                       else self.sensor.function)
            out = self._lifted_fns[which] = (digest, consts, lifted_function(digest, structure))
        return out

    def _build_block(self, n: int, tick: ca.Function | None = None, sensor: ca.Function | None = None
                     ) -> ca.Function:
        """``n`` steps of the thrusters and of :meth:`_tick_function` unrolled into one function (inlined by CasADi;
        evaluated by its virtual machine)::

            (x (13), μ₀ (m), μ_cmd (m×n), G (6×m), α, u_cmd (6), e (k×n), p[, s, noise (6×n)][, added (6×(n+1))])
              -> (out (r×n)[, s⁺])

        Per step j: the delivered forces ``μ_j = μ_{j−1} + α (μ_cmd,j − μ_{j−1})`` (``= μ_cmd,j`` for α ≥ 1: no
        lag; :meth:`ThrusterStage.advance`), the thrusters' wrench ``w_j = G μ_j`` (G: the true geometry, rows of
        uncontrolled axes zeroed on planar plants), then the tick. Column j of ``out`` is the tick's
        ``[x (13), D (6), D_eq (6), μ_j (m), w_j (6)]`` and, with the sensor inlined (memory ``s``, standard normal
        draws), ``z (13)``: a sample of :func:`~spaceval.sim.sensors.sensor_function` after the step.

        ``tick``, ``sensor``: the step and the sensor's sample function with their constants lifted to a last
        input (:meth:`_lifted`; the block then takes them as its last inputs ``c`` and ``cs``); None:
        :meth:`_tick_function` and the sensor's function as they are, their constants inlined (the same numbers;
        what the tests compare the lifted blocks with)."""
        lifted = tick is not None
        tick = tick if lifted else self._tick_function()
        m = self.thrusters.m
        x0, u = ca.SX.sym("x", 13), ca.SX.sym("u_cmd", 6)
        mu0, MU, G, alpha = ca.SX.sym("mu0", m), ca.SX.sym("mu_cmd", m, n), ca.SX.sym("G", 6, m), ca.SX.sym("alpha")
        E, P = ca.SX.sym("e", tick.size1_in(3), n), ca.SX.sym("p", tick.size1_in(4))
        ins = [x0, mu0, MU, G, alpha, u, E, P]
        names = ["x", "mu0", "mu_cmd", "G", "alpha", "u_cmd", "e", "p"]
        sample = (sensor if lifted else self.sensor.function) if self._inline_sensor else None
        CS = ca.SX.sym("cs", sample.size1_in(3)) if lifted and sample is not None else None
        if sample is not None:
            S, NZ = ca.SX.sym("s", sample.size1_in(0)), ca.SX.sym("noise", 6, n)
            ins += [S, NZ]
            names += ["s", "noise"]
        # the added wrench (d-convention) at each step's start and, in the last column, at the block's end
        A = ca.SX.sym("added", 6, n + 1) if self.added.active else None
        if A is not None:
            ins.append(A)
            names.append("added")
        C = ca.SX.sym("c", tick.size1_in(5)) if lifted else None
        cols = []
        xk, mu = x0, mu0
        for j in range(n):
            xk, mu, S, col = self._tick_ops(tick, sample, xk, mu, S if sample is not None else None, MU[:, j], G, alpha,
                                            u, E[:, j], P, NZ[:, j] if sample is not None else None,
                                            A[:, j] if A is not None else None,
                                            A[:, j + 1] if A is not None else None, C, CS)
            cols.append(col)
        outs = [ca.horzcat(*cols)]
        if sample is not None:
            outs.append(S)
        for sym, nm in ((C, "c"), (CS, "cs")):
            if sym is not None:
                ins.append(sym)
                names.append(nm)
        # common subexpressions (e.g. the drift at the new state, shared by the disturbance outputs) evaluated once:
        # the same numbers, a third fewer VM instructions for the BlueROV
        return ca.Function(f"{self.name}_block_{n}", ins, outs, names, ["out", "s_next"][:len(outs)], {"cse": True})

    def _tick_ops(self, tick: ca.Function, sample: ca.Function | None, xk: Any, mu: Any, S: Any, MU_j: Any, G: Any,
                  alpha: Any, u: Any, E_j: Any, P: Any, NZ_j: Any, A_j: Any, A_j1: Any, C: Any, CS: Any
                  ) -> tuple[Any, Any, Any, Any]:
        """One tick of a block (CasADi SX): the thrusters' lag and wrench, the added wrench at the step start
        (``A_j``, d-convention; ``A_j1`` at its end), :meth:`_tick_function` (``C``: its lifted constants, None: not
        lifted) and the sensor's sample (``sample``, memory ``S``, draws ``NZ_j``, constants ``CS``) -> (x⁺, μ, S⁺,
        the tick's column of the block's output)."""
        mask = ca.DM(self._mask6 if self._mask6 is not None else np.ones(6))
        mu = ca.if_else(alpha >= 1.0, MU_j, lag_step(mu, MU_j, alpha))
        w_thr = ca.mtimes(G, mu)
        wj = w_thr
        if A_j is not None:  # [R(q)ᵀ F_W; τ_B] at the step start, added to the thrusters' wrench
            R = rotmat_c(ca.vertsplit(xk[3:7]))
            FB = [R[0][i] * A_j[0] + R[1][i] * A_j[1] + R[2][i] * A_j[2] for i in range(3)]
            wj = wj + mask * ca.vertcat(*FB, A_j[3:6])
        xk, d, deq = tick(xk, wj, u, E_j, P, C) if C is not None else tick(xk, wj, u, E_j, P)
        if A_j1 is not None:
            d = d + mask * A_j1  # reported at the tick after the step, as the environment's
        col = [xk, d, deq, mu, w_thr]
        if sample is not None:
            S, z = sample(S, xk, NZ_j, CS) if CS is not None else sample(S, xk, NZ_j)
            col.append(z)
        return xk, mu, S, ca.vertcat(*col)

    def _compiled_block(self, n: int, key: tuple[Any, ...], tick: ca.Function, sensor: ca.Function | None
                        ) -> ca.Function:
        """:meth:`_build_block` (lifted) with each tick one call of the tick compiled to C: the function
        ``(x, μ, μ_cmd,j, G, α, u_cmd, e_j, p, c[, s, noise_j, cs][, added_j, added_j+1]) -> (x⁺, μ, column[, s⁺])``
        of :meth:`_tick_ops`, built with CasADi's code generator and the portable flags
        (:data:`~spaceval.control.codegen.PORTABLE_FLAGS`: each operation rounded as the VM rounds it, no FMA
        contraction, so the same numbers as the VM's block) once per machine for the same structure (its constants
        are inputs: cached on disk by the generated source), then called n times in an MX function with the block's
        inputs and outputs. ``key``: the structure (:meth:`_block_buffer`'s key without n and the flag)."""
        step = _STEP_CACHE.get(key)
        m = self.thrusters.m
        sample = sensor if self._inline_sensor else None
        has_a = self.added.active
        if step is None:
            x, mu, MUj = ca.SX.sym("x", 13), ca.SX.sym("mu", m), ca.SX.sym("mu_cmd", m)
            G, alpha, u = ca.SX.sym("G", 6, m), ca.SX.sym("alpha"), ca.SX.sym("u_cmd", 6)
            Ej, P, C = ca.SX.sym("e", tick.size1_in(3)), ca.SX.sym("p", tick.size1_in(4)), ca.SX.sym("c", tick.size1_in(5))
            ins = [x, mu, MUj, G, alpha, u, Ej, P, C]
            S = NZj = CS = A0 = A1 = None
            if sample is not None:
                S, NZj, CS = ca.SX.sym("s", sample.size1_in(0)), ca.SX.sym("noise", 6), ca.SX.sym("cs", sample.size1_in(3))
                ins += [S, NZj, CS]
            if has_a:
                A0, A1 = ca.SX.sym("a0", 6), ca.SX.sym("a1", 6)
                ins += [A0, A1]
            xn, mun, Sn, col = self._tick_ops(tick, sample, x, mu, S, MUj, G, alpha, u, Ej, P, NZj, A0, A1, C, CS)
            outs = [xn, mun, col] + ([Sn] if sample is not None else [])
            fn = ca.Function(f"{self.name}_tick_step", ins, outs, {"cse": True})
            step = compile_function(fn, True, PORTABLE_FLAGS)
            if len(_STEP_CACHE) >= 32:
                _STEP_CACHE.pop(next(iter(_STEP_CACHE)))
            _STEP_CACHE[key] = step
        X0, MU0, MU = ca.MX.sym("x", 13), ca.MX.sym("mu0", m), ca.MX.sym("mu_cmd", m, n)
        G, alpha, u = ca.MX.sym("G", 6, m), ca.MX.sym("alpha"), ca.MX.sym("u_cmd", 6)
        E, P, C = ca.MX.sym("e", tick.size1_in(3), n), ca.MX.sym("p", tick.size1_in(4)), ca.MX.sym("c", tick.size1_in(5))
        ins, names = [X0, MU0, MU, G, alpha, u, E, P], ["x", "mu0", "mu_cmd", "G", "alpha", "u_cmd", "e", "p"]
        if sample is not None:
            S, NZ, CS = ca.MX.sym("s", sample.size1_in(0)), ca.MX.sym("noise", 6, n), ca.MX.sym("cs", sample.size1_in(3))
            ins += [S, NZ]
            names += ["s", "noise"]
        if has_a:
            A = ca.MX.sym("added", 6, n + 1)
            ins.append(A)
            names.append("added")
        ins.append(C)
        names.append("c")
        if sample is not None:
            ins.append(CS)
            names.append("cs")
        xk, muk, cols = X0, MU0, []
        for j in range(n):
            args = [xk, muk, MU[:, j], G, alpha, u, E[:, j], P, C]
            if sample is not None:
                args += [S, NZ[:, j], CS]
            if has_a:
                args += [A[:, j], A[:, j + 1]]
            res = step(*args)
            xk, muk = res[0], res[1]
            cols.append(res[2])
            if sample is not None:
                S = res[3]
        outs = [ca.horzcat(*cols)] + ([S] if sample is not None else [])
        return ca.Function(f"{self.name}_block_{n}", ins, outs, names, ["out", "s_next"][:len(outs)])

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

