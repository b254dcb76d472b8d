"""Truth plant: the CubeSat deputy near a chief in a 700 km circular equatorial orbit, simulated in Basilisk.

Basilisk (``bsk``, the AVS Lab's astrodynamics framework) integrates the deputy in the Earth-centred inertial
frame N under **point-mass** Earth gravity (no SPICE kernels, gravity harmonics or atmosphere tables: nothing is
downloaded), a ``spacecraft.Spacecraft`` hub on Basilisk's RK4 integrator at the plant rate (100 Hz). The chief
only carries the Hill frame: its motion is the exact Keplerian circle :func:`chief_state`,
``r_c = a (cos nt, sin nt, 0)`` (a = R_E + altitude, n = √(μ/a³), μ from the platform file, so the orbit is the
one the controllers' CW model assumes), not a second spacecraft in Basilisk — Basilisk integrating it as a
translational point mass follows that circle to 1e-6 m over the mission (tested) and cost a third of each step.
spaceval reads the deputy's state after every step and expresses it relative to the chief's Hill frame H, which
is the world frame W of the space models (x radial, y along-track, z orbit normal; see
:mod:`spaceval.models.orbital`)::

    HN = [î_r; î_θ; î_h]  (rows: r_c/|r_c|, î_h × î_r, h/|h|),   ω_HN = h / |r_c|²   (Keplerian chief),
    p_W = HN (r_d − r_c),   ṗ_W = HN (v_d − v_c − ω_HN × (r_d − r_c)),
    R(q) = HN C_BNᵀ,   v_B = R(q)ᵀ ṗ_W,   ω_B = ω_BN,B − C_BN ω_HN,

the same relations as Basilisk's ``orbitalMotion.rv2hill`` (tested against it). The chief is at ``(a, 0, 0)``
with the circular speed along ``+y`` at t = 0; the deputy starts from the Hill-frame 13-state given to
:meth:`reset`. The relative pose and twist then go through the same motion-capture-like sensor as the other
plants (:class:`~spaceval.sim.sensors.MocapSensor`: noise, rate, differentiated twist).

Stepping from Python — one Basilisk step per 10 ms tick (the sensor samples and the runner logs every tick, and
the thrusters' 10 ms lag changes the wrench from tick to tick), at little more than Basilisk's own cost:

* the simulation is Basilisk's core (``SimModel``, one ``SysProcess``, one ``SysModelTask``) built the way
  ``SimulationBaseClass`` builds it, without that class (whose module imports ``matplotlib.pyplot``: ≈ 1 s);
* the step is ``SimModel.SingleStepProcesses`` on the calling thread — one pass of the task, what
  ``ConfigureStopTime`` + ``ExecuteSimulation`` (``StepUntilStop``) repeat, without handing the step to
  Basilisk's worker thread and waiting for it (a round trip that costs as much as the step on a busy machine);
* states and commands go through NumPy arrays laid over the messages' payloads in Basilisk's memory
  (:func:`payload_view`; the layouts are checked against Basilisk's API when the plant is built), instead of
  payload objects created by every ``.read()`` and set field by field for every ``.write()``;
* per control period (the runner advances the plant one period at a time) the allocation and two compiled CasADi
  calls: before the ticks, the thrusters' lag and true geometry over the period and every tick's effector
  commands (the disturbance, its force turned into N); after them, from the deputy's raw
  payloads of every tick, the Hill-frame states (the frame conversion above, written once on scalar components,
  also evaluated on floats for the tests against Basilisk's own conversions), the EKF's target and the sensor's
  samples. Between them Python only copies three commands in and one state payload out per tick.

The states are those of Basilisk's documented path (benchmarks/bench_basilisk.py steps both: 1e-11 apart).

Actuation — why Basilisk's ``extForceTorque`` and not its ``thrusterDynamicEffector``
-----------------------------------------------------------------------------------
Basilisk's thruster effectors model on/off valves commanded by *on-times*
(``THRArrayOnTimeCmdMsg``): a thruster delivers its full ``MaxThrust`` while on. spaceval's allocation (like
the paper's envelope and the ATMOS/BlueROV plants) commands *continuous* thrust levels in [0, 0.5375] N.
Turning those into on-times needs pulse-width modulation, and the effector samples the on/off state at the
integrator's stage times, so a pulse that ends inside a 10 ms step is integrated wrongly (e.g. 4 ms on gives
1/6 instead of 0.4 of the step's impulse); exact impulses need a 1 ms step, ten times the cost, or a
quantisation of 20 % of full thrust per 50 ms control period. So the thrusters stay on our side, the same
:class:`~spaceval.sim.plant.ThrusterStage` as the other plants — the platform's 24-thruster allocation with
per-thruster saturation at 0.5375 N, a first-order lag, per-thruster gain spread and the true lever arms
(CG offset) — and Basilisk receives the delivered body wrench through ``extForceTorque``'s command messages.
The effector runs before the spacecraft in the task (a higher priority), so a command written before a step
acts on that step (tested: the cross-check against the Hill-frame model finds no one-step delay).

Disturbance
-----------
:class:`SpaceDisturbance`: a seeded, smooth external force (Hill frame) and torque (body frame): per axis a
constant bias plus slow sinusoids, the absolute weights summing to one, times a per-axis peak — so each
component stays within ``±peak`` and comes close to it. :func:`basilisk_plant_config` sets the peaks to
``S·α·D̄`` (``S`` = ``--disturbance-scale``). The force enters Basilisk as an inertial-frame force
(``HNᵀ F_H`` with the Hill axes at mid-step), the torque with the thrusters' torque; both are evaluated at the
start of each step and held over it (they vary over tens of seconds). This is a synthetic test disturbance of the size of the
disturbance box, not a physical environment model: at 700 km the real ones (drag, solar pressure, gravity
gradient) are 10⁻⁶ N and below.

``StepInfo.disturbance_equivalent`` (the EKF's target) needs the true ν̇; it is evaluated from spaceval's own
Hill-frame model (CW + Hill rotation, see :mod:`spaceval.models.rigid_body`) with the plant's true mass and
inertia, the delivered wrench and the disturbance — the model that the cross-check test shows agrees with
Basilisk's integration to well below a millimetre over 90 s.
"""

from __future__ import annotations

import ctypes
import math
from dataclasses import dataclass, field, replace
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from spaceval.errors import SpacevalError
from spaceval.models.backend import CASADI, FLOAT, Backend, CompiledFunction, cross, matvec, sub
from spaceval.models.params import RigidBodyParams, params_key
from spaceval.models.quaternion import rotmat_c
from spaceval.models.rigid_body import SpaceRobotModel
from spaceval.platforms.loader import Platform, load_platform
from spaceval.sim.config import (
    MismatchConfig,
    PlantConfigBase,
    SensorConfig,
    ThrusterConfig,
    Vec3,
    _require,
)
from spaceval.sim.plant import BasePlant, StepBlock, equivalent_disturbance_c, lag_step
from spaceval.sim.sensors import Measurement

KIND = "cubesat_basilisk"

#: Default plant/model mismatch of the CubeSat: 3 % more mass than the planner's (propellant), inertia +5 %,
#: the CG 2 mm off the thruster layout's centre; cold-gas valves with a 10 ms lag and a 3 % thrust spread
#: (the ATMOS values: the CubeSat is "parameterised to match the space robot").
CUBESAT_MISMATCH = MismatchConfig(mass_scale=1.03, inertia_scale=1.05, cg_offset_m=(0.002, -0.001, 0.001))
CUBESAT_THRUSTERS = ThrusterConfig(lag_tau_s=0.01, gain_std=0.03)


def block_rows(a: np.ndarray, n: int) -> np.ndarray:
    """A block function's (w × n) output as n rows (n, w)."""
    return a.T if a.ndim == 2 else a.reshape(n, -1)


@dataclass(frozen=True)
class SpaceDisturbanceConfig:
    """External disturbance of the orbital plant (see :class:`SpaceDisturbance`).

    ``force_peak_n`` [N, Hill frame] and ``torque_peak_nm`` [N·m, body] per axis (0 = none); each component is
    ``peak · (b + Σ_k a_k sin(2π t / T_k + φ_k))`` with ``|b| = bias_fraction``, ``Σ a_k = 1 − bias_fraction``,
    ``n_modes`` periods drawn log-uniformly in ``periods_s`` [s], random signs, phases and split.
    """

    force_peak_n: Vec3 = (0.0, 0.0, 0.0)
    torque_peak_nm: Vec3 = (0.0, 0.0, 0.0)
    n_modes: int = 2
    periods_s: tuple[float, float] = (20.0, 120.0)
    bias_fraction: float = 0.5

    def __post_init__(self) -> None:
        for name in ("force_peak_n", "torque_peak_nm"):
            v = getattr(self, name)
            _require(all(math.isfinite(c) and c >= 0 for c in v), name, f"peaks must be finite and ≥ 0, got {v}")
        _require(0.0 <= self.bias_fraction <= 1.0, "bias_fraction", f"must be in [0, 1], got {self.bias_fraction:g}")
        _require(isinstance(self.n_modes, int) and self.n_modes >= 1, "n_modes",
                 f"must be an integer ≥ 1, got {self.n_modes!r}")
        lo, hi = self.periods_s
        _require(0 < lo <= hi, "periods_s", f"expected [low, high] with 0 < low <= high, got [{lo:g}, {hi:g}]")


class SpaceDisturbance:
    """Seeded smooth force [N, Hill] and torque [N·m, body] of time; see :class:`SpaceDisturbanceConfig`.

    The realisation is the matrix :attr:`params` (6 × (1 + 3k): per component its bias, then the k amplitudes,
    angular frequencies [rad/s] and phases); :func:`disturbance_expr` evaluates it — here, and inside the plant's
    compiled per-block commands, so both give the same numbers to the last bit."""

    def __init__(self, config: SpaceDisturbanceConfig, rng: np.random.Generator) -> None:
        self.config = config
        peaks = np.array([*config.force_peak_n, *config.torque_peak_nm], float)
        k = config.n_modes
        lo, hi = config.periods_s
        self.bias = peaks * config.bias_fraction * rng.choice([-1.0, 1.0], 6)
        split = rng.dirichlet(np.ones(k), 6)  # (6, k), rows sum to 1
        self.amp = peaks[:, None] * (1.0 - config.bias_fraction) * split
        self.omega = 2.0 * math.pi / np.exp(rng.uniform(math.log(lo), math.log(hi), (6, k)))
        self.phase = rng.uniform(0.0, 2.0 * math.pi, (6, k))
        self.params = np.hstack([self.bias[:, None], self.amp, self.omega, self.phase])
        self.params_flat = self.params.ravel(order="F")  # as the compiled functions take it
        self.active = bool(np.any(peaks > 0))
        self._fn = CompiledFunction(_disturbance_function(k)) if self.active else None
        self._last: tuple[float, list[float]] = (math.nan, [0.0] * 6)

    def wrench(self, t: float) -> list[float]:
        """``[F_H (3), τ_B (3)]`` at time ``t`` [s] — the d-convention of the space models (a new list)."""
        if self._fn is None:
            return [0.0] * 6
        if t != self._last[0]:  # the generic path asks for the same time up to three times per step
            self._last = (t, self._fn(t, self.params_flat).tolist())
        return list(self._last[1])


def disturbance_expr(t: Any, P: Any, k: int) -> list[Any]:
    """The six components ``P[i,0] + Σ_m P[i,1+m] sin(P[i,1+k+m] t + P[i,1+2k+m])`` of a
    :class:`SpaceDisturbance` realisation ``P`` (6 × (1 + 3k), CasADi) at the time ``t``."""
    out = []
    for i in range(6):
        acc = P[i, 0]
        for m in range(k):
            acc = acc + P[i, 1 + m] * ca.sin(P[i, 1 + k + m] * t + P[i, 1 + 2 * k + m])
        out.append(acc)
    return out


@lru_cache(maxsize=8)
def _disturbance_function(k: int) -> ca.Function:
    t, p = ca.SX.sym("t"), ca.SX.sym("P", 6 * (1 + 3 * k))
    expr = disturbance_expr(t, ca.reshape(p, 6, 1 + 3 * k), k)
    return ca.Function("space_disturbance", [t, p], [ca.densify(ca.vertcat(*expr))])


@dataclass(frozen=True, kw_only=True)
class BasiliskPlantConfig(PlantConfigBase):
    """Everything the Basilisk CubeSat plant needs; build it with :func:`make_basilisk_plant`. Plain data.

    The shared fields are :class:`~spaceval.sim.config.PlantConfigBase`'s (rates, seeds, mismatch — only
    ``mass_scale``, ``inertia_scale`` and ``cg_offset_m`` apply in orbit —, thrusters, sensor, the campaigns'
    added wrench), with this plant's kind and platform as defaults; ``space_disturbance`` is the orbital plant's
    external disturbance (YAML ``space_disturbance:``; ``disturbance: {scale, alpha}`` sizes it from S·α·D̄ as for
    the other plants).
    """

    kind: str = KIND
    platform: str = "cubesat"
    space_disturbance: SpaceDisturbanceConfig = field(default_factory=SpaceDisturbanceConfig)

    def __post_init__(self) -> None:
        _require(self.kind == KIND, "kind", f"a BasiliskPlantConfig has kind '{KIND}', not '{self.kind}'")
        super().__post_init__()
        mm = self.mismatch
        orbital = replace(MismatchConfig(), mass_scale=mm.mass_scale, inertia_scale=mm.inertia_scale,
                          cg_offset_m=mm.cg_offset_m)
        _require(mm == orbital, "mismatch", "the Basilisk plant takes mass_scale, inertia_scale and cg_offset_m "
                                            "mismatch only (no added mass, damping or buoyancy in orbit)")


def basilisk_plant_config(platform: Platform | str, alpha: float, d_bar: Any = None, scale: float = 1.0,
                          seed: int = 0, *, mismatch: MismatchConfig | None = None,
                          thrusters: ThrusterConfig | None = None, sensor: SensorConfig | None = None,
                          sim_rate_hz: float = 100.0, environment_seed: int | None = None,
                          bias_fraction: float = 0.5) -> BasiliskPlantConfig:
    """A Basilisk plant whose external disturbance peaks per axis at ``S·α·D̄`` (``S = scale``): force along
    the Hill axes, torque about the body axes. Mismatch and actuator errors default to
    :data:`CUBESAT_MISMATCH` and :data:`CUBESAT_THRUSTERS` and come on top; ``d_bar`` defaults to the
    platform's D̄ (6,)."""
    p = platform if isinstance(platform, Platform) else load_platform(platform)
    pname = platform if isinstance(platform, str) else (p.file or p.name)
    if p.orbit is None or p.kind != "space":
        raise SpacevalError(f"platform '{p.name}' has no orbit block: the Basilisk plant needs a space platform "
                            "with an orbit")
    if not alpha > 0 or scale < 0:
        raise SpacevalError(f"need alpha > 0 and scale >= 0, got alpha={alpha:g}, scale={scale:g}")
    D = np.asarray(p.D_bar if d_bar is None else d_bar, float).reshape(6)
    peak = scale * alpha * D
    dist = SpaceDisturbanceConfig(force_peak_n=tuple(float(v) for v in peak[:3]),
                                  torque_peak_nm=tuple(float(v) for v in peak[3:]), bias_fraction=bias_fraction)
    notes = (("disturbance_scale", float(scale)), ("alpha", float(alpha)), ("d_bar", tuple(float(v) for v in D)),
             ("disturbance_peak", tuple(float(v) for v in peak)))
    return BasiliskPlantConfig(platform=str(pname), sim_rate_hz=sim_rate_hz, seed=int(seed),
                               environment_seed=environment_seed, mismatch=mismatch or CUBESAT_MISMATCH,
                               thrusters=thrusters or CUBESAT_THRUSTERS, sensor=sensor or SensorConfig(),
                               space_disturbance=dist, notes=notes)



def basilisk_sized_config(platform: Platform, D: np.ndarray, scale: float, alpha: float, common: dict[str, Any],
                          notes: list[tuple[str, Any]], *, mismatch: MismatchConfig | None = None,
                          thrusters: ThrusterConfig | None = None, sensor: SensorConfig | None = None,
                          **_: Any) -> BasiliskPlantConfig:
    """The plant registry's disturbance builder for the CubeSat (the signature of :mod:`spaceval.sim.sizing`):
    :func:`basilisk_plant_config` with the fields every plant shares taken from ``common``. The BlueROV's
    current and tether options do not apply in orbit and are ignored."""
    cfg = basilisk_plant_config(platform, alpha, D, scale, common["seed"], mismatch=mismatch, thrusters=thrusters,
                                sensor=sensor, sim_rate_hz=common["sim_rate_hz"],
                                environment_seed=common["environment_seed"])
    return replace(cfg, platform=common["platform"])

# --- frames -------------------------------------------------------------------------------------------------
# Written once on scalar components (spaceval.models.backend): evaluated on floats (tests, set-up) and compiled
# into one CasADi function that the plant evaluates after every Basilisk step.


def _mrp_to_dcm(s: list[Any]) -> list[list[Any]]:
    """C_BN (3×3 rows) of the MRP σ_BN (Schaub & Junkins): ``I + (8[σ×]² − 4(1 − σ²)[σ×]) / (1 + σ²)²``."""
    s1, s2, s3 = s
    ss = s1 * s1 + s2 * s2 + s3 * s3
    d = 1.0 / ((1.0 + ss) * (1.0 + ss))
    a = 1.0 - ss
    return [
        [(4 * (s1 * s1 - s2 * s2 - s3 * s3) + a * a) * d, 8 * (s1 * s2 + s3 * a / 2) * d, 8 * (s1 * s3 - s2 * a / 2) * d],
        [8 * (s2 * s1 - s3 * a / 2) * d, (4 * (-s1 * s1 + s2 * s2 - s3 * s3) + a * a) * d, 8 * (s2 * s3 + s1 * a / 2) * d],
        [8 * (s3 * s1 + s2 * a / 2) * d, 8 * (s3 * s2 - s1 * a / 2) * d, (4 * (-s1 * s1 - s2 * s2 + s3 * s3) + a * a) * d],
    ]


def _shepperd(R: list[list[Any]], i: int, be: Backend) -> list[Any]:
    """Shepperd's quaternion of ``R`` from its ``i``-th candidate (0: trace, 1–3: diagonal entry), not normalised.
    Symbolic: the square root's argument is kept positive, since every candidate is evaluated."""
    tr = R[0][0] + R[1][1] + R[2][2]
    arg = (1.0 + tr, 1.0 + 2 * R[0][0] - tr, 1.0 + 2 * R[1][1] - tr, 1.0 + 2 * R[2][2] - tr)[i]
    c = 0.5 * be.sqrt(ca.fmax(arg, 1e-12) if be is CASADI else arg)
    f = 0.25 / c
    if i == 0:
        return [c, (R[2][1] - R[1][2]) * f, (R[0][2] - R[2][0]) * f, (R[1][0] - R[0][1]) * f]
    if i == 1:
        return [(R[2][1] - R[1][2]) * f, c, (R[0][1] + R[1][0]) * f, (R[0][2] + R[2][0]) * f]
    if i == 2:
        return [(R[0][2] - R[2][0]) * f, (R[0][1] + R[1][0]) * f, c, (R[1][2] + R[2][1]) * f]
    return [(R[1][0] - R[0][1]) * f, (R[0][2] + R[2][0]) * f, (R[1][2] + R[2][1]) * f, c]


def _dcm_to_quat(R: list[list[Any]], be: Backend = FLOAT) -> list[Any]:
    """Unit quaternion [qw, qx, qy, qz] (qw ≥ 0) whose rotation matrix (``rotmat_c``) is ``R`` (Shepperd: from the
    largest of the trace and the diagonal entries)."""
    cands = (R[0][0] + R[1][1] + R[2][2], R[0][0], R[1][1], R[2][2])
    if be is CASADI:  # every candidate, then the first largest one (as ``max`` picks it)
        q, best = _shepperd(R, 0, be), cands[0]
        for i in (1, 2, 3):
            take = cands[i] > best
            q = [ca.if_else(take, a, b) for a, b in zip(_shepperd(R, i, be), q, strict=True)]
            best = ca.if_else(take, cands[i], best)
        n = be.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
        s = ca.if_else(q[0] >= 0, 1.0 / n, -1.0 / n)
    else:
        q = _shepperd(R, max(range(4), key=cands.__getitem__), be)
        n = math.sqrt(sum(c * c for c in q))
        s = 1.0 / n if q[0] >= 0 else -1.0 / n
    return [c * s for c in q]


def _mtv(M: list[list[Any]], v: list[Any]) -> list[Any]:
    return [M[0][j] * v[0] + M[1][j] * v[1] + M[2][j] * v[2] for j in range(3)]


def hill_frame(r_c: list[Any], v_c: list[Any], be: Backend = FLOAT) -> tuple[list[list[Any]], list[Any]]:
    """``(HN, ω_HN,N)``: the chief's Hill frame as rows ``[î_r; î_θ; î_h]`` of the DCM from N to H, and its
    angular velocity [rad/s, N] ``h/|r|²`` (exact for a Keplerian chief: no out-of-plane acceleration)."""
    h = cross(r_c, v_c)
    r2 = r_c[0] * r_c[0] + r_c[1] * r_c[1] + r_c[2] * r_c[2]
    rn, hn = be.sqrt(r2), be.sqrt(h[0] * h[0] + h[1] * h[1] + h[2] * h[2])
    ir = [c / rn for c in r_c]
    ih = [c / hn for c in h]
    return [ir, cross(ih, ir), ih], [c / r2 for c in h]


def relative_state(r_c: list[Any], v_c: list[Any], r_d: list[Any], v_d: list[Any], sigma_BN: list[Any],
                   omega_BN_B: list[Any], be: Backend = FLOAT) -> list[Any]:
    """The deputy's 13-state ``[p_W, q_WB, v_B, ω_B]`` in the chief's Hill frame (W = H) from the inertial
    states (positions [m], velocities [m/s], MRP σ_BN, body rate ω_BN [rad/s, B]); module docstring."""
    HN, w_HN = hill_frame(r_c, v_c, be)
    dr = sub(r_d, r_c)
    wxr = cross(w_HN, dr)
    p = matvec(HN, dr)
    pdot = matvec(HN, [v_d[i] - v_c[i] - wxr[i] for i in range(3)])
    C_BN = _mrp_to_dcm(sigma_BN)
    # R = HN C_BNᵀ: R_ij = Σ_k HN_ik C_BN_jk
    R = [[HN[i][0] * C_BN[j][0] + HN[i][1] * C_BN[j][1] + HN[i][2] * C_BN[j][2] for j in range(3)]
         for i in range(3)]
    q = _dcm_to_quat(R, be)
    v_B = _mtv(R, pdot)
    wH_B = matvec(C_BN, w_HN)
    return p + q + v_B + [omega_BN_B[i] - wH_B[i] for i in range(3)]


def hill_force_inertial(r_c: list[Any], v_c: list[Any], F_H: list[Any], half_dt: Any,
                        be: Backend = FLOAT) -> list[Any]:
    """A force given along the Hill axes [N] in the inertial frame N, with the axes taken ``half_dt`` [s] after
    the chief state ``(r_c, v_c)`` (mid-step: the Hill frame turns by n·dt ≈ 1e-5 rad over a step, so the
    impulse's direction held in N over the step is right to second order)."""
    (ir, it, ih), w_HN = hill_frame(r_c, v_c, be)
    th = half_dt * be.sqrt(w_HN[0] * w_HN[0] + w_HN[1] * w_HN[1] + w_HN[2] * w_HN[2])
    c, s = be.cos(th), be.sin(th)
    HN = [[c * ir[i] + s * it[i] for i in range(3)], [c * it[i] - s * ir[i] for i in range(3)], ih]
    return _mtv(HN, F_H)


def chief_state(t: Any, a: Any, n: Any, be: Backend = FLOAT) -> tuple[list[Any], list[Any]]:
    """The chief on its circular equatorial orbit of radius ``a`` [m] and mean motion ``n`` [rad/s] at time ``t``
    [s]: ``r_c = a (cos nt, sin nt, 0)``, ``v_c = a n (−sin nt, cos nt, 0)`` (N; at (a, 0, 0) with the circular
    speed along +y at t = 0) — the exact Keplerian motion under point-mass gravity."""
    th = n * t
    c, s = be.cos(th), be.sin(th)
    an = a * n
    return [a * c, a * s, 0.0], [-an * s, an * c, 0.0]


def _to_hill_expr(chief: list[Any], dep: list[Any], q_prev: Any) -> list[Any]:
    """:func:`relative_state` (CasADi) from the chief ``[r, v]`` and the deputy's raw ``SCStatesMsgPayload`` (18
    doubles: r, v, r_CN, v_CN, σ_BN, ω_BN_B), the quaternion's sign continued from ``q_prev`` (4)."""
    x = relative_state(chief[0:3], chief[3:6], dep[0:3], dep[3:6], dep[12:15], dep[15:18], CASADI)
    flip = ca.if_else(x[3] * q_prev[0] + x[4] * q_prev[1] + x[5] * q_prev[2] + x[6] * q_prev[3] < 0, -1.0, 1.0)
    return x[0:3] + [flip * v for v in x[3:7]] + x[7:13]


@lru_cache(maxsize=1)
def _frame_functions() -> tuple[ca.Function, ca.Function]:
    """The frame conversions of the plant's compiled blocks as functions of their own (for the tests against the
    float forms):

    * ``to_hill(chief (6), deputy (18), q_prev (4)) -> x (13)``: :func:`relative_state` from the chief's
      ``[r, v]`` and the deputy's ``SCStatesMsgPayload``, the quaternion's sign continued from ``q_prev``;
    * ``force_N(chief (6), F_H (3), half_dt) -> F_N (3)``: :func:`hill_force_inertial`.
    """
    chief, dep, q_prev = ca.SX.sym("chief", 6), ca.SX.sym("deputy", 18), ca.SX.sym("q_prev", 4)
    F_H, half_dt = ca.SX.sym("F_H", 3), ca.SX.sym("half_dt")
    c = ca.vertsplit(chief)
    x = _to_hill_expr(c, ca.vertsplit(dep), ca.vertsplit(q_prev))
    F_N = hill_force_inertial(c[0:3], c[3:6], ca.vertsplit(F_H), half_dt, CASADI)
    to_hill = ca.Function("bsk_to_hill", [chief, dep, q_prev], [ca.densify(ca.vertcat(*x))])
    force_N = ca.Function("hill_force_N", [chief, F_H, half_dt], [ca.densify(ca.vertcat(*F_N))])
    return to_hill, force_N


@lru_cache(maxsize=32)
def _commands_function(n: int, k: int) -> ca.Function:
    """The commands of ``n`` steps with the disturbance on: ``(t (n+1), W (6×n), P (6×(1+3k)), orbit [a, n_mean],
    half_dt) -> (C (9×n), D (6×n))``. ``t``: the steps' start times and the last one's end; ``W``: the delivered body
    wrench of each step; ``P``: the disturbance realisation (:class:`SpaceDisturbance`). Column ``j`` of ``C`` is
    what step ``j`` writes into the effector's messages: ``[F_B; F_N; τ_B + τ_d]`` with the disturbance at the
    step's start (the force along the Hill axes at mid-step, :func:`hill_force_inertial`); ``D[:, j]`` is the
    disturbance at the step's end (the tick's signal)."""
    # matrix arguments as flat columns (column-major), the cheapest to pass from NumPy
    t, w, p = ca.SX.sym("t", n + 1), ca.SX.sym("W", 6 * n), ca.SX.sym("P", 6 * (1 + 3 * k))
    W, P = ca.reshape(w, 6, n), ca.reshape(p, 6, 1 + 3 * k)
    orbit, half_dt = ca.SX.sym("orbit", 2), ca.SX.sym("half_dt")
    ds = [disturbance_expr(t[j], P, k) for j in range(n + 1)]
    cols = []
    for j in range(n):
        r_c, v_c = chief_state(t[j], orbit[0], orbit[1], CASADI)
        F_N = hill_force_inertial(r_c, v_c, ds[j][0:3], half_dt, CASADI)
        cols.append(ca.vertcat(W[0:3, j], *F_N, *[W[3 + i, j] + ds[j][3 + i] for i in range(3)]))
    D = ca.horzcat(*[ca.vertcat(*d) for d in ds[1:]])
    return ca.Function(f"bsk_commands_{n}", [t, w, p, orbit, half_dt], [ca.densify(ca.horzcat(*cols)), ca.densify(D)],
                       {"cse": True})


@lru_cache(maxsize=32)
def _thrusters_and_commands_function(n: int, k: int, m: int, lag: bool) -> ca.Function:
    """The thrusters of ``n`` steps and their commands, in one call: ``(t (n+1), μ₀ (m), μ_cmd (m), G (6×m), α,
    P, orbit, half_dt) -> out ((9 + 6 + m + 6) × n)``. Per step j the delivered forces
    ``μ_j = μ_{j−1} + α (μ_cmd − μ_{j−1})`` (``= μ_cmd`` without a lag), the wrench ``w_j = G μ_j`` (G: the true
    geometry) — :meth:`~spaceval.sim.plant.ThrusterStage.advance`'s arithmetic, the same forces to the bit —, then
    :func:`_commands_function` of those wrenches; column j of ``out`` is ``[C_j (9), D_j (6), μ_j (m), w_j (6)]``."""
    t, mu0, mu_cmd = ca.SX.sym("t", n + 1), ca.SX.sym("mu0", m), ca.SX.sym("mu_cmd", m)
    G, alpha, p = ca.SX.sym("G", 6, m), ca.SX.sym("alpha"), ca.SX.sym("P", 6 * (1 + 3 * k))
    orbit, half_dt = ca.SX.sym("orbit", 2), ca.SX.sym("half_dt")
    mus, ws, mu = [], [], mu0
    for _ in range(n):
        mu = lag_step(mu, mu_cmd, alpha) if lag else mu_cmd
        mus.append(mu)
        ws.append(ca.mtimes(G, mu))
    W = ca.horzcat(*ws)
    C, D = _commands_function(n, k)(t, ca.reshape(W, 6 * n, 1), p, orbit, half_dt)
    out = ca.vertcat(C, D, ca.horzcat(*mus), W)
    return ca.Function(f"bsk_thrusters_commands_{n}", [t, mu0, mu_cmd, G, alpha, p, orbit, half_dt],
                       [ca.densify(out)], {"cse": True})


class _Buffer:
    """A one-output CasADi function behind a buffer: its arguments as preallocated flat arrays (``ins``, filled in
    place by the caller; a matrix argument column by column), its (r × n) output as the C-ordered (n, r) array
    ``out`` (row j: column j), refreshed by :meth:`__call__`."""

    def __init__(self, fn: ca.Function) -> None:
        self.ins = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.out = np.zeros((fn.size2_out(0), fn.size1_out(0)))
        buf, self._trigger = fn.buffer()
        for i, a in enumerate(self.ins):
            buf.set_arg(i, memoryview(a))
        buf.set_res(0, memoryview(self.out.reshape(-1)))
        self._buf = buf

    def __call__(self) -> np.ndarray:
        self._trigger()
        return self.out


def inertial_state(r_c: np.ndarray, v_c: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray,
                                                                                 np.ndarray, np.ndarray]:
    """Inverse of :func:`relative_state`: ``(r_d, v_d, C_BN, ω_BN,B)`` of a deputy with Hill-frame 13-state
    ``x`` relative to the chief ``(r_c, v_c)`` [m, m/s, N]."""
    HN, w_HN = (np.array(a) for a in hill_frame(list(r_c), list(v_c)))
    x = np.asarray(x, float)
    R = np.array(rotmat_c(list(x[3:7] / np.linalg.norm(x[3:7]))))
    dr = HN.T @ x[0:3]
    r_d = np.asarray(r_c, float) + dr
    v_d = np.asarray(v_c, float) + HN.T @ (R @ x[7:10]) + np.cross(w_HN, dr)
    C_BN = R.T @ HN
    return r_d, v_d, C_BN, x[10:13] + C_BN @ w_HN


# --- Basilisk's messages as arrays ---------------------------------------------------------------------------


def _basilisk() -> dict[str, Any]:
    """The Basilisk modules the plant uses, imported on first use: the simulation core (``sim_model``,
    ``sys_model_task``), the spacecraft, its gravity and the effector, the messages. ``import Basilisk`` itself loads
    every message type (≈ 1 s); the plant avoids ``SimulationBaseClass`` (which imports ``matplotlib.pyplot``) and
    ``simIncludeGravBody`` (SPICE and data-fetching helpers), ≈ 1.7 s more on top."""
    from Basilisk.architecture import messaging, sim_model, sys_model_task
    from Basilisk.simulation import extForceTorque, gravityEffector, spacecraft
    from Basilisk.utilities import RigidBodyKinematics

    return {"messaging": messaging, "sim_model": sim_model, "sys_model_task": sys_model_task,
            "extForceTorque": extForceTorque, "gravityEffector": gravityEffector, "spacecraft": spacecraft,
            "RigidBodyKinematics": RigidBodyKinematics}


def payload_view(msg: Any, n: int) -> np.ndarray:
    """The first ``n`` doubles of a Basilisk message's payload as a NumPy array over the message's own memory:
    reading it gives what the message holds now (no payload object, no copy), writing it is what the message's
    subscribers read at their next update. The message must outlive the array (keep a reference)."""
    size = int(msg.getPayloadSize())
    if size < 8 * n:
        raise SpacevalError(f"a {type(msg).__name__} payload holds {size} bytes, not the {8 * n} expected")
    return np.ctypeslib.as_array((ctypes.c_double * n).from_address(int(msg.getPayloadAddress())))


@lru_cache(maxsize=1)
def _check_payload_layouts() -> None:
    """The plant reads and writes payloads as arrays of doubles in the order of their C structs: check that the
    installed Basilisk lays them out so (a message written through Basilisk's API, read through the array)."""
    m = _basilisk()["messaging"]
    fields = ("r_BN_N", "v_BN_N", "r_CN_N", "v_CN_N", "sigma_BN", "omega_BN_B")
    pl = m.SCStatesMsgPayload()
    for i, name in enumerate(fields):
        setattr(pl, name, [3.0 * i + 1.0, 3.0 * i + 2.0, 3.0 * i + 3.0])
    cases = [(m.SCStatesMsg(), pl, np.arange(1.0, 19.0))]
    for msg, pay, name in ((m.CmdForceBodyMsg(), m.CmdForceBodyMsgPayload(), "forceRequestBody"),
                           (m.CmdForceInertialMsg(), m.CmdForceInertialMsgPayload(), "forceRequestInertial"),
                           (m.CmdTorqueBodyMsg(), m.CmdTorqueBodyMsgPayload(), "torqueRequestBody")):
        setattr(pay, name, [1.0, 2.0, 3.0])
        cases.append((msg, pay, np.array([1.0, 2.0, 3.0])))
    for msg, pay, expect in cases:
        msg.write(pay)
        got = payload_view(msg, expect.size)
        if not np.array_equal(got, expect):
            raise SpacevalError(f"this Basilisk lays out {type(pay).__name__} differently from what the CubeSat "
                                f"plant reads ({got.tolist()} instead of {expect.tolist()}): update the plant")


# --- the plant ----------------------------------------------------------------------------------------------


def _rows(a: np.ndarray, n: int) -> np.ndarray:
    """A compiled block function's (w × n) result as n rows (n, w) (a one-column result comes back 1-D)."""
    return a.T if a.ndim == 2 else a.reshape(n, -1)

#: The plants' compiled block functions by (kind, n, …, physics): built once per process (see ``_fn``).
_FUNCTION_CACHE: dict[tuple[Any, ...], ca.Function] = {}


class CubeSatBasiliskPlant(BasePlant):
    """The CubeSat deputy in Basilisk, seen in the chief's Hill frame (see the module docstring)."""

    name = "basilisk"

    def __init__(self, config: BasiliskPlantConfig, platform: Platform | None = None) -> None:
        platform = platform if platform is not None else load_platform(config.platform)
        if platform.orbit is None or platform.kind != "space":
            raise SpacevalError(f"platform '{platform.name}' has no orbit block: the Basilisk plant needs one")
        if platform.planar:
            raise SpacevalError(f"platform '{platform.name}' is planar: the Basilisk plant flies 3-D platforms")
        mm = config.mismatch
        cg = np.asarray(mm.cg_offset_m, float)
        t = platform.thrusters
        G_true = np.vstack([t.directions.T, np.cross(t.positions - cg, t.directions).T])
        super().__init__(config, platform, G_true, planar=False)
        self.orbit = platform.orbit
        self._orbit = np.array([self.orbit.earth_radius + self.orbit.altitude, self.orbit.mean_motion])
        rb = platform.rigid_body
        self.true_rigid_body = RigidBodyParams(mass=rb.mass * mm.mass_scale, inertia=rb.inertia * mm.inertia_scale)
        # the controllers' model (CW + Hill rotation) and the plant's own Hill-frame model (info only)
        self.nominal = SpaceRobotModel(rb, platform.orbit)
        self.model = SpaceRobotModel(self.true_rigid_body, platform.orbit)
        self._xdot = self.model.compiled("xdot")
        self._drift_nom = self.nominal.compiled("drift_wrench")
        self.disturbance: SpaceDisturbance | None = None
        self._bsk: dict[str, Any] | None = None
        self._fns: dict[tuple[Any, ...], CompiledFunction] = {}
        self._pre: dict[tuple[int, bytes], _Buffer] = {}  # _pre_buffer's, by block length and realisation
        self._half_dt = 0.5 * self.dt
        self._physics_key = params_key(self.true_rigid_body, self.nominal.rigid_body, self.orbit, config.sensor)
        # the block's signals take the sensor's samples too when it samples at every tick
        self._sample_inline = config.sensor.enabled and self._sensor_every == 1
        # Basilisk is imported here, with the plant, not at the first reset inside a timed closed loop
        self._modules = _basilisk()
        _check_payload_layouts()

    def chief(self, t: float) -> tuple[list[float], list[float]]:
        """The chief's inertial position [m] and velocity [m/s] at plant time ``t`` [s] (:func:`chief_state`)."""
        return chief_state(t, float(self._orbit[0]), float(self._orbit[1]))

    # --- Basilisk ----------------------------------------------------------------------------------------
    def _build_basilisk(self, x0: np.ndarray) -> None:
        bsk = self._modules
        messaging, rbk = bsk["messaging"], bsk["RigidBodyKinematics"]
        orbit = self.orbit
        dt_ns = round(self.dt * 1e9)
        if abs(dt_ns * 1e-9 - self.dt) > 1e-15:
            raise SpacevalError(f"the simulation step {self.dt:g} s is not a whole number of nanoseconds")
        # Basilisk's simulation core as SimulationBaseClass builds it (one process, one task), without the class
        total = bsk["sim_model"].SimModel()
        proc = bsk["sim_model"].SysProcess("spaceval")
        total.addNewProcess(proc)
        task = bsk["sys_model_task"].SysModelTask(dt_ns, 0)
        task.TaskName = "dynamics"
        proc.addNewTask(task, -1)
        earth = bsk["gravityEffector"].GravBodyData()  # point mass: no SPICE, no harmonics
        earth.planetName = "earth"
        earth.mu = orbit.mu  # the platform's μ, so the orbit is the one the CW model assumes
        earth.radEquator = orbit.earth_radius
        earth.isCentralBody = True

        deputy = bsk["spacecraft"].Spacecraft()
        deputy.ModelTag = "deputy"
        rb = self.true_rigid_body
        deputy.hub.mHub = float(rb.mass)
        deputy.hub.IHubPntBc_B = np.asarray(rb.inertia, float).tolist()
        deputy.hub.r_BcB_B = [[0.0], [0.0], [0.0]]  # body origin at the CG (the CG offset moves the lever arms)
        r_c, v_c = self.chief(0.0)
        r_d, v_d, C_BN, w_BN = inertial_state(np.array(r_c), np.array(v_c), x0)
        deputy.hub.r_CN_NInit = r_d.reshape(3, 1).tolist()
        deputy.hub.v_CN_NInit = v_d.reshape(3, 1).tolist()
        deputy.hub.sigma_BNInit = np.asarray(rbk.C2MRP(C_BN), float).reshape(3, 1).tolist()
        deputy.hub.omega_BN_BInit = np.asarray(w_BN, float).reshape(3, 1).tolist()
        deputy.gravField.setGravBodies(bsk["gravityEffector"].GravBodyVector([earth]))

        ext = bsk["extForceTorque"].ExtForceTorque()
        ext.ModelTag = "thrusters_and_disturbance"
        deputy.addDynamicEffector(ext)
        f_body, f_inertial, torque = (messaging.CmdForceBodyMsg(), messaging.CmdForceInertialMsg(),
                                      messaging.CmdTorqueBodyMsg())
        ext.cmdForceBodyInMsg.subscribeTo(f_body)
        ext.cmdForceInertialInMsg.subscribeTo(f_inertial)
        ext.cmdTorqueInMsg.subscribeTo(torque)
        # task order: the effector reads its commands before the spacecraft integrates over the step
        task.AddNewObject(ext, 300)
        task.AddNewObject(deputy, 200)
        payloads = (messaging.CmdForceBodyMsgPayload(), messaging.CmdForceInertialMsgPayload(),
                    messaging.CmdTorqueBodyMsgPayload())
        for msg, pl in zip((f_body, f_inertial, torque), payloads, strict=True):
            msg.write(pl)  # once through the API (marks them written); then through their arrays
        # SimulationBaseClass.InitializeSimulation's calls
        total.assignRemainingProcs()
        total.ResetSimulation()
        total.selfInitSimulation()
        total.resetInitSimulation()
        # One task step per call, on this thread: SimModel.SingleStepProcesses is what StepUntilStop (and so
        # ExecuteSimulation) repeats, minus the hand-over to Basilisk's worker thread and back, which costs more
        # than a step of the spacecraft on a busy machine. The first call is the task's t = 0 update (the
        # spacecraft writes its initial state, nothing moves); each later one integrates one step dt.
        total.SingleStepProcesses(-1)
        self._bsk = {"total": total, "process": proc, "task": task, "dt_ns": dt_ns, "deputy": deputy, "ext": ext,
                     "msgs": (f_body, f_inertial, torque), "payloads": payloads, "earth": earth}
        self._tick = total.SingleStepProcesses
        self._deputy = payload_view(deputy.scStateOutMsg, 18)
        self._f_body, self._f_inertial, self._torque = (payload_view(m, 3) for m in (f_body, f_inertial, torque))

    def inertial_states(self) -> dict[str, np.ndarray]:
        """The states now: the chief's ``r`` [m], ``v`` [m/s] (N, :meth:`chief`) and the deputy's, read through
        Basilisk's message API (``r``, ``v``, ``sigma_BN`` (MRP), ``omega_BN_B`` [rad/s]); for tests and logs."""
        if self._bsk is None:
            raise SpacevalError("plant not reset")
        r_c, v_c = self.chief(self.t)
        ds = self._bsk["deputy"].scStateOutMsg.read()
        return {"r_chief": np.array(r_c), "v_chief": np.array(v_c), "r_deputy": np.array(ds.r_BN_N),
                "v_deputy": np.array(ds.v_BN_N), "sigma_BN": np.array(ds.sigma_BN),
                "omega_BN_B": np.array(ds.omega_BN_B)}

    # --- Plant interface ---------------------------------------------------------------------------------
    def reset(self, x0: np.ndarray, seed: int | None = None) -> Measurement:
        """Restart at t = 0 from the Hill-frame state ``x0`` (13,): a new Basilisk simulation (the deputy
        initialised from it), every random stream from ``seed`` (see :meth:`BasePlant.reset`)."""
        meas = super().reset(x0, seed)
        self._build_basilisk(self._x)
        self._x = self._states(1)(np.zeros(1), self._deputy, self._x[3:7], self._orbit)
        return meas

    def _build_environment(self, rng: np.random.Generator) -> None:
        self.disturbance = SpaceDisturbance(self.config.space_disturbance, rng)

    def _advance(self, u_cmd: np.ndarray, n: int, signals: bool) -> StepBlock | None:
        """:meth:`BasePlant._advance` for a block of ``n`` ticks in three steps: the allocation (the thruster stage's
        ``command``); one compiled call for the thrusters' lag and true geometry over the block and the effector
        commands of every tick (:func:`_thrusters_and_commands_function`); Basilisk tick by tick; one compiled call
        for the states, the signals and the sensor's samples (:meth:`_signals`). The same simulation as the generic
        path (tested). Blocks that need more — a campaign's added wrench, a thruster fault starting in the block, a
        sensor slower than the ticks, a plant without its sensor — take the generic path."""
        thr = self.thrusters
        if (n <= 0 or self.added.active or not self._sample_inline
                or thr.fault_step(self._k, n, self.dt) is not None):
            return BasePlant._advance(self, u_cmd, n, signals)
        u = np.asarray(u_cmd, dtype=float).reshape(6)
        if not math.isfinite(float(u.sum())):
            raise SpacevalError(f"commanded wrench is not finite at t = {self.t:.3f} s: {u}")
        thr.command(u)
        self._info = None
        self._last_block = None
        k0, m, dt = self._k, thr.m, self.dt
        b = self._pre_buffer(n)
        t_in = b.ins[0]
        t_in[:] = b.ticks
        t_in += k0
        t_in *= dt
        b.ins[1][:] = thr.mu
        b.ins[2][:] = thr.mu_cmd
        out = b().copy()  # the buffer is refilled by the next block
        DEP = self._write_and_tick(out, None, n).ravel()
        D, MU, W = out[:, 9:15], out[:, 15:15 + m], out[:, 15 + m:21 + m]
        thr.mu, thr.applied = MU[-1].copy(), W[-1].copy()
        self._k = k0 + n
        t = t_in[1:].copy()
        sensor = self.sensor
        X, DEQ, Z, memory = self._signals(n, True)(t, DEP, self._x[3:7], self._orbit, W.ravel(), D.ravel(),
                                                   thr.commanded, sensor.memory, sensor.noise.take(n).ravel())
        X, Z = _rows(X, n), _rows(Z, n)
        sensor.set_memory(memory, t[-1], Z[-1])
        self._x = X[-1].copy()
        if not signals:
            self._last_block = None
            return None
        block = StepBlock(t=t, x=X, x_meas=Z, t_meas=t, applied=W, thruster_forces=MU, disturbance=D,
                          disturbance_equivalent=_rows(DEQ, n), commanded=thr.commanded.copy(),
                          achieved=thr.achieved.copy(), thruster_commands=thr.mu_cmd.copy(), saturated=thr.saturated)
        self._last_block = block  # Plant.info reads its last tick
        return block

    def _pre_buffer(self, n: int) -> _Buffer:
        """:func:`_thrusters_and_commands_function` of ``n`` ticks behind a buffer, its per-plant inputs set (the
        true geometry, the lag factor, the disturbance realisation, the orbit, dt/2); ``ticks``: 0..n."""
        key = (n, self.disturbance.params_flat.tobytes())
        b = self._pre.get(key)
        if b is None:
            thr = self.thrusters
            f = _thrusters_and_commands_function(n, self.disturbance.config.n_modes, thr.m, thr.alpha < 1.0)
            b = _Buffer(f)
            for i, v in ((3, thr.G_true.ravel(order="F")), (4, thr.alpha), (5, self.disturbance.params_flat),
                         (6, self._orbit), (7, self._half_dt)):
                b.ins[i][:] = v
            b.ticks = np.arange(n + 1, dtype=float)
            if len(self._pre) > 16:
                self._pre.clear()
            self._pre[key] = b
        return b

    def _write_and_tick(self, C: np.ndarray | None, wrenches: np.ndarray, n: int) -> np.ndarray:
        """Steps ``n`` ticks of Basilisk: each writes its commands (``C`` (n, ≥ 9) rows ``[F_B, F_N, τ, …]``, or
        with no disturbance the wrenches (n, 6) alone) straight into the messages' payloads, takes one task pass
        and copies the deputy's raw state payload out -> (n, 18)."""
        f_body, f_inertial, torque, dep, tick = self._f_body, self._f_inertial, self._torque, self._deputy, self._tick
        DEP = np.empty((n, 18))
        if C is not None:
            for j in range(n):
                c = C[j]
                f_body[:] = c[0:3]
                f_inertial[:] = c[3:6]
                torque[:] = c[6:9]
                tick(-1)
                DEP[j] = dep
        else:
            for j in range(n):
                w = wrenches[j]
                f_body[:] = w[0:3]
                torque[:] = w[3:6]
                tick(-1)
                DEP[j] = dep
        return DEP

    def _commands(self, wrenches: np.ndarray, t: np.ndarray) -> tuple[np.ndarray | None, np.ndarray]:
        """The effector commands (n, 9) of the steps starting at ``t[:-1]`` and the disturbance (n, 6) at their ends
        (:func:`_commands_function`); without a disturbance ``(None, zeros)``."""
        n, dist = wrenches.shape[0], self.disturbance
        if not dist.active:
            return None, np.zeros((n, 6))
        C, D = self._fn(("commands", n), lambda: _commands_function(n, dist.config.n_modes))(
            t, wrenches.ravel(), dist.params_flat, self._orbit, self._half_dt)
        return _rows(C, n), _rows(D, n)

    def _sim_step(self, x: np.ndarray, wrench_B: np.ndarray, t: float) -> np.ndarray:
        # the generic tick-by-tick path (BasePlant._simulate, which keeps self._k at this step's index): the same
        # compiled functions as a block of one tick
        tt = np.array([self._k, self._k + 1]) * self.dt
        w = wrench_B.reshape(1, 6)
        C, _ = self._commands(w, tt)
        DEP = self._write_and_tick(C, w, 1)
        return self._states(1)(tt[1:], DEP.ravel(), x[3:7], self._orbit)

    def _simulate(self, x: np.ndarray, wrenches: np.ndarray, k0: int, u_cmd: np.ndarray, signals: bool
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray | None]:
        """A block of ticks (see :meth:`BasePlant._simulate`): the commands of every tick of the block in one
        compiled call (:func:`_commands_function`), Basilisk stepped tick by tick with them, then in one compiled
        call over the block the Hill-frame states, the equivalent disturbance (the plant's true Hill-frame model,
        as ``info`` has it) and — when the sensor samples every tick — its samples. The same numbers as the generic
        tick-by-tick path (tested). A campaign's added wrench (``wrench:``) depends on the state at each step's
        start: that block goes tick by tick through the generic path."""
        if self.added.active:
            return BasePlant._simulate(self, x, wrenches, k0, u_cmd, signals)
        n = wrenches.shape[0]
        t = (k0 + np.arange(n + 1)) * self.dt
        C, D = self._commands(wrenches, t)
        DEP = self._write_and_tick(C, wrenches, n).ravel()
        self._k = k0 + n
        q0 = x[3:7]
        if not signals:
            X = self._states(n)(t[1:], DEP, q0, self._orbit)
            return _rows(X, n), np.zeros((n, 6)), np.zeros((n, 6)), None
        args = [t[1:], DEP, q0, self._orbit, wrenches.ravel(), D.ravel(), u_cmd]
        if not self._sample_inline:
            X, DEQ = self._signals(n, False)(*args)
            return _rows(X, n), D, _rows(DEQ, n), None
        sensor = self.sensor
        X, DEQ, Z, memory = self._signals(n, True)(*args, sensor.memory, sensor.noise.take(n).ravel())
        Z = _rows(Z, n)
        sensor.set_memory(memory, t[-1], Z[-1])
        return _rows(X, n), D, _rows(DEQ, n), Z

    # --- the compiled block functions ----------------------------------------------------------------------
    def _fn(self, key: tuple[Any, ...], build: Any) -> CompiledFunction:
        """The compiled function ``key`` of this plant, built by ``build()`` once per process for the same physics
        (true and nominal rigid body, orbit, sensor): a campaign that builds a plant per run pays it once."""
        fn = self._fns.get(key)
        if fn is None:
            full = (*key, self._physics_key)
            f = _FUNCTION_CACHE.get(full)
            if f is None:
                f = build()
                if len(_FUNCTION_CACHE) >= 64:
                    _FUNCTION_CACHE.pop(next(iter(_FUNCTION_CACHE)))
                _FUNCTION_CACHE[full] = f
            fn = self._fns[key] = CompiledFunction(f)
        return fn

    def _hill_states(self, t: ca.SX, DEP: ca.SX, q0: ca.SX, orbit: ca.SX, n: int) -> list[ca.SX]:
        """The 13-states after each of ``n`` ticks (columns) from the deputy's raw payloads and the chief at
        ``t``, the quaternion's sign continued from ``q0``."""
        xs, q = [], ca.vertsplit(q0)
        for j in range(n):
            r_c, v_c = chief_state(t[j], orbit[0], orbit[1], CASADI)
            x = _to_hill_expr(r_c + v_c, ca.vertsplit(DEP[:, j]), q)
            q = x[3:7]
            xs.append(ca.vertcat(*x))
        return xs

    def _states(self, n: int) -> CompiledFunction:
        """``(t (n), DEP (18×n), q0 (4), orbit (2)) -> X (13×n)``: :meth:`_hill_states`."""
        def build() -> ca.Function:
            t, dep, q0, orbit = ca.SX.sym("t", n), ca.SX.sym("dep", 18 * n), ca.SX.sym("q0", 4), ca.SX.sym("orbit", 2)
            X = ca.horzcat(*self._hill_states(t, ca.reshape(dep, 18, n), q0, orbit, n))
            return ca.Function(f"bsk_states_{n}", [t, dep, q0, orbit], [ca.densify(X)], {"cse": True})
        return self._fn(("states", n), build)

    def _signals(self, n: int, sample: bool) -> CompiledFunction:
        """``(t, DEP, q0, orbit, W (6×n), D (6×n), u_cmd (6)) -> (X (13×n), D_eq (6×n))``: the states of
        :meth:`_states` and the equivalent disturbance (:attr:`StepInfo.disturbance_equivalent`) at each with the
        delivered wrench and the disturbance there, the true ν̇ from the plant's true Hill-frame model; with
        ``sample``, also ``(…, s, noise (6×n)) -> (…, Z (13×n), s⁺)``: the sensor's sample of each state in turn
        (its :func:`sensor_function`)."""
        def build() -> ca.Function:
            x, w, d, u = ca.SX.sym("x", 13), ca.SX.sym("w", 6), ca.SX.sym("d", 6), ca.SX.sym("u_cmd", 6)
            xdot = self.model.casadi_function("xdot")(x, w, d)
            one = ca.Function("deq", [x, w, d, u], [equivalent_disturbance_c(self.nominal, x, xdot[7:13], u, False)])
            # matrix arguments as flat columns (column-major), the cheapest to pass from NumPy
            t, dep, q0, orbit = ca.SX.sym("t", n), ca.SX.sym("dep", 18 * n), ca.SX.sym("q0", 4), ca.SX.sym("orbit", 2)
            w_, d_ = ca.SX.sym("W", 6 * n), ca.SX.sym("D", 6 * n)
            W, D = ca.reshape(w_, 6, n), ca.reshape(d_, 6, n)
            xs = self._hill_states(t, ca.reshape(dep, 18, n), q0, orbit, n)
            X = ca.horzcat(*xs)
            ins = [t, dep, q0, orbit, w_, d_, u]
            outs = [ca.densify(X), ca.densify(ca.horzcat(*[one(xs[j], W[:, j], D[:, j], u) for j in range(n)]))]
            if sample:
                f = self.sensor.function
                S, nz = ca.SX.sym("s", f.size1_in(0)), ca.SX.sym("noise", 6 * n)
                NZ = ca.reshape(nz, 6, n)
                ins += [S, nz]
                zs, s = [], S
                for j in range(n):
                    s, z = f(s, xs[j], NZ[:, j])
                    zs.append(z)
                outs += [ca.densify(ca.horzcat(*zs)), ca.densify(s)]
            return ca.Function(f"{self.name}_signals_{n}", ins, outs, {"cse": True})
        return self._fn(("signals", n, sample), build)

    def _external_disturbance(self, x: np.ndarray, t: float) -> np.ndarray:
        return np.array(self.disturbance.wrench(t))

    def _true_xdot(self, x: np.ndarray, wrench_B: np.ndarray, t: float) -> np.ndarray:
        return self._xdot(x, wrench_B, np.array(self.disturbance.wrench(t)))

    def _nominal_drift(self, x: np.ndarray) -> np.ndarray:
        return self._drift_nom(x)


def make_basilisk_plant(config: BasiliskPlantConfig, platform: Platform | None = None) -> CubeSatBasiliskPlant:
    """Build the Basilisk CubeSat plant (imports Basilisk on first use, ≈ 1 s)."""
    return CubeSatBasiliskPlant(config, platform)
