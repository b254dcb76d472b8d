"""Truth plant: the CubeSat deputy near a chief in a 700 km circular equatorial orbit, simulated in Basilisk.

Basilisk (``bsk``, the AVS Lab's astrodynamics framework) integrates both spacecraft in the Earth-centred
inertial frame N under **point-mass** Earth gravity (no SPICE kernels, gravity harmonics or atmosphere
tables: nothing is downloaded), each a ``spacecraft.Spacecraft`` hub on its own RK4 integrator at the plant
rate (100 Hz). spaceval reads the states after every step and expresses the deputy relative to the chief's
Hill frame H, which is the world frame W of the space models (x radial, y along-track, z orbit normal; see
:mod:`spaceval.models.orbital`)::

    HN = [î_r; î_θ; î_h]  (rows: r_c/|r_c|, î_h × î_r, h/|h|),   ω_HN = h / |r_c|²   (Keplerian chief),
    p_W = HN (r_d − r_c),   ṗ_W = HN (v_d − v_c − ω_HN × (r_d − r_c)),
    R(q) = HN C_BNᵀ,   v_B = R(q)ᵀ ṗ_W,   ω_B = ω_BN,B − C_BN ω_HN,

the same relations as Basilisk's ``orbitalMotion.rv2hill`` (tested against it). The chief starts at
``(a, 0, 0)`` with the circular speed along ``+y`` (a = R_E + altitude, μ from the platform file, so the
orbit is the one the controllers' CW model assumes); the deputy from the Hill-frame 13-state given to
:meth:`reset`. The relative pose and twist then go through the same motion-capture-like sensor as the other
plants (:class:`~spaceval.sim.sensors.MocapSensor`: noise, rate, differentiated twist).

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

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.models.params import RigidBodyParams
from spaceval.models.quaternion import rotmat_c
from spaceval.models.rigid_body import SpaceRobotModel
from spaceval.platforms.loader import Platform, load_platform
from spaceval.sim.config import (
    MismatchConfig,
    PlantConfigBase,
    SensorConfig,
    ThrusterConfig,
    Vec3,
    WrenchProfileConfig,
    _is_multiple,
    _require,
)
from spaceval.sim.plant import BasePlant
from spaceval.sim.sensors import Measurement

KIND = "cubesat_basilisk"

#: Default plant/model mismatch of the CubeSat: 3 % more mass than the planner's (propellant), inertia +5 %,
#: the CG 2 mm off the thruster layout's centre; cold-gas valves with a 10 ms lag and a 3 % thrust spread
#: (the ATMOS values: the CubeSat is "parameterised to match the space robot").
CUBESAT_MISMATCH = MismatchConfig(mass_scale=1.03, inertia_scale=1.05, cg_offset_m=(0.002, -0.001, 0.001))
CUBESAT_THRUSTERS = ThrusterConfig(lag_tau_s=0.01, gain_std=0.03)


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
        if any(v < 0 for v in (*self.force_peak_n, *self.torque_peak_nm)):
            raise SpacevalError("disturbance peaks must be non-negative")
        if not 0.0 <= self.bias_fraction <= 1.0:
            raise SpacevalError(f"bias_fraction must be in [0, 1], got {self.bias_fraction:g}")
        if self.n_modes < 1 or not 0 < self.periods_s[0] <= self.periods_s[1]:
            raise SpacevalError("need n_modes >= 1 and 0 < periods_s[0] <= periods_s[1]")


class SpaceDisturbance:
    """Seeded smooth force [N, Hill] and torque [N·m, body] of time; see :class:`SpaceDisturbanceConfig`."""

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
        self.active = bool(np.any(peaks > 0))
        self._zero = [0.0] * 6
        self._last: tuple[float, list[float]] = (math.nan, self._zero)

    def wrench(self, t: float) -> list[float]:
        """``[F_H (3), τ_B (3)]`` at time ``t`` [s] — the d-convention of the space models (a new list)."""
        if not self.active:
            return list(self._zero)
        if t != self._last[0]:  # the plant asks for the same time up to three times per step
            self._last = (t, (self.bias + np.sum(self.amp * np.sin(self.omega * t + self.phase), axis=1)).tolist())
        return list(self._last[1])


@dataclass(frozen=True)
class BasiliskPlantConfig(PlantConfigBase):
    """Everything the Basilisk CubeSat plant needs; build it with :func:`make_basilisk_plant`. Plain data.

    The field names it shares with :class:`~spaceval.sim.config.PlantConfig` mean the same (rates, seeds,
    mismatch — ``mass_scale``, ``inertia_scale``, ``cg_offset_m``; the hydrodynamic scales do not apply —,
    thrusters, sensor); ``space_disturbance`` is the orbital plant's external disturbance (YAML
    ``space_disturbance:``; ``disturbance: {scale, alpha}`` sizes it from S·α·D̄ as for the other plants).
    """

    kind: str = KIND
    platform: str = "cubesat"
    sim_rate_hz: float = 100.0
    seed: int = 0
    environment_seed: int | None = None
    mismatch: MismatchConfig = field(default_factory=MismatchConfig)
    thrusters: ThrusterConfig = field(default_factory=ThrusterConfig)
    sensor: SensorConfig = field(default_factory=SensorConfig)
    space_disturbance: SpaceDisturbanceConfig = field(default_factory=SpaceDisturbanceConfig)
    wrench: WrenchProfileConfig = field(default_factory=WrenchProfileConfig)  # as PlantConfig's (campaigns)
    notes: tuple[tuple[str, Any], ...] = ()

    def __post_init__(self) -> None:
        if self.kind != KIND:
            raise SpacevalError(f"a BasiliskPlantConfig has kind '{KIND}', not '{self.kind}'")
        # the checks every plant configuration shares (sim/config.py)
        _require(self.sim_rate_hz >= 100.0, "sim_rate_hz", f"must be at least 100 Hz, got {self.sim_rate_hz:g}")
        _require(not self.sensor.enabled or _is_multiple(self.sim_rate_hz, self.sensor.rate_hz), "sensor",
                 f"sensor rate {self.sensor.rate_hz:g} Hz must divide the simulation rate {self.sim_rate_hz:g} Hz")
        if self.thrusters.lag_tau_s < 0 or self.thrusters.gain_std < 0:
            raise SpacevalError("thruster lag_tau_s and gain_std must be non-negative")
        mm = self.mismatch
        others = replace(MismatchConfig(), mass_scale=mm.mass_scale, inertia_scale=mm.inertia_scale,
                         cg_offset_m=mm.cg_offset_m)
        if mm != others:
            raise SpacevalError("the Basilisk plant takes mass_scale, inertia_scale and cg_offset_m mismatch only "
                                "(no added mass, damping or buoyancy in orbit)")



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


def _mrp_to_dcm(s: list[float]) -> list[list[float]]:
    """C_BN (3×3 rows) of the MRP σ_BN (Schaub & Junkins): ``I + (8[σ×]² − 4(1 − σ²)[σ×]) / (1 + σ²)²``."""
    s1, s2, s3 = s
    ss = s1 * s1 + s2 * s2 + s3 * s3
    d = 1.0 / (1.0 + ss) ** 2
    a = 1.0 - ss
    return [
        [(4 * (s1 * s1 - s2 * s2 - s3 * s3) + a * a) * d, 8 * (s1 * s2 + s3 * a / 2) * d, 8 * (s1 * s3 - s2 * a / 2) * d],
        [8 * (s2 * s1 - s3 * a / 2) * d, (4 * (-s1 * s1 + s2 * s2 - s3 * s3) + a * a) * d, 8 * (s2 * s3 + s1 * a / 2) * d],
        [8 * (s3 * s1 + s2 * a / 2) * d, 8 * (s3 * s2 - s1 * a / 2) * d, (4 * (-s1 * s1 - s2 * s2 + s3 * s3) + a * a) * d],
    ]


def _dcm_to_quat(R: list[list[float]]) -> list[float]:
    """Unit quaternion [qw, qx, qy, qz] (qw ≥ 0) whose rotation matrix (``rotmat_c``) is ``R`` (Shepperd)."""
    tr = R[0][0] + R[1][1] + R[2][2]
    cands = (tr, R[0][0], R[1][1], R[2][2])
    i = max(range(4), key=cands.__getitem__)
    if i == 0:
        w = 0.5 * math.sqrt(1.0 + tr)
        f = 0.25 / w
        q = [w, (R[2][1] - R[1][2]) * f, (R[0][2] - R[2][0]) * f, (R[1][0] - R[0][1]) * f]
    elif i == 1:
        x = 0.5 * math.sqrt(1.0 + 2 * R[0][0] - tr)
        f = 0.25 / x
        q = [(R[2][1] - R[1][2]) * f, x, (R[0][1] + R[1][0]) * f, (R[0][2] + R[2][0]) * f]
    elif i == 2:
        y = 0.5 * math.sqrt(1.0 + 2 * R[1][1] - tr)
        f = 0.25 / y
        q = [(R[0][2] - R[2][0]) * f, (R[0][1] + R[1][0]) * f, y, (R[1][2] + R[2][1]) * f]
    else:
        z = 0.5 * math.sqrt(1.0 + 2 * R[2][2] - tr)
        f = 0.25 / z
        q = [(R[1][0] - R[0][1]) * f, (R[0][2] + R[2][0]) * f, (R[1][2] + R[2][1]) * f, z]
    n = math.sqrt(sum(c * c for c in q))
    s = 1.0 / n if q[0] >= 0 else -1.0 / n
    return [c * s for c in q]


def _cross(a: list[float], b: list[float]) -> list[float]:
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _mv(M: list[list[float]], v: list[float]) -> list[float]:
    return [M[i][0] * v[0] + M[i][1] * v[1] + M[i][2] * v[2] for i in range(3)]


def _mtv(M: list[list[float]], v: list[float]) -> list[float]:
    return [M[0][j] * v[0] + M[1][j] * v[1] + M[2][j] * v[2] for j in range(3)]


def hill_frame(r_c: list[float], v_c: list[float]) -> tuple[list[list[float]], list[float]]:
    """``(HN, ω_HN,N)``: the chief's Hill frame as rows ``[î_r; î_θ; î_h]`` of the DCM from N to H, and its
    angular velocity [rad/s, N] ``h/|r|²`` (exact for a Keplerian chief: no out-of-plane acceleration)."""
    h = _cross(r_c, v_c)
    r2 = r_c[0] ** 2 + r_c[1] ** 2 + r_c[2] ** 2
    rn, hn = math.sqrt(r2), math.sqrt(h[0] ** 2 + h[1] ** 2 + h[2] ** 2)
    ir = [c / rn for c in r_c]
    ih = [c / hn for c in h]
    return [ir, _cross(ih, ir), ih], [c / r2 for c in h]


def relative_state(r_c: list[float], v_c: list[float], r_d: list[float], v_d: list[float],
                   sigma_BN: list[float], omega_BN_B: list[float]) -> list[float]:
    """The deputy's 13-state ``[p_W, q_WB, v_B, ω_B]`` in the chief's Hill frame (W = H) from the inertial
    states (positions [m], velocities [m/s], MRP σ_BN, body rate ω_BN [rad/s, B]); module docstring."""
    HN, w_HN = hill_frame(r_c, v_c)
    dr = [r_d[i] - r_c[i] for i in range(3)]
    dv = [v_d[i] - v_c[i] for i in range(3)]
    wxr = _cross(w_HN, dr)
    p = _mv(HN, dr)
    pdot = _mv(HN, [dv[i] - wxr[i] for i in range(3)])
    C_BN = _mrp_to_dcm(sigma_BN)
    # R = HN C_BNᵀ: R_ij = Σ_k HN_ik C_BN_jk
    R = [[HN[i][0] * C_BN[j][0] + HN[i][1] * C_BN[j][1] + HN[i][2] * C_BN[j][2] for j in range(3)]
         for i in range(3)]
    q = _dcm_to_quat(R)
    v_B = _mtv(R, pdot)
    wH_B = _mv(C_BN, w_HN)
    w_B = [omega_BN_B[i] - wH_B[i] for i in range(3)]
    return p + q + v_B + w_B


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


# --- the plant ----------------------------------------------------------------------------------------------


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
        rb = platform.rigid_body
        self.true_rigid_body = RigidBodyParams(mass=rb.mass * mm.mass_scale, inertia=rb.inertia * mm.inertia_scale)
        # the controllers' model (CW + Hill rotation) and the plant's own Hill-frame model (info only)
        self.nominal = SpaceRobotModel(rb, platform.orbit)
        self.model = SpaceRobotModel(self.true_rigid_body, platform.orbit)
        self._xdot = self.model.compiled("xdot")
        self._drift_nom = self.nominal.compiled("drift_wrench")
        self.disturbance: SpaceDisturbance | None = None
        self._bsk: dict[str, Any] | None = None
        self._d = [0.0] * 6

    # --- Basilisk ----------------------------------------------------------------------------------------
    def _build_basilisk(self, x0: np.ndarray) -> None:
        from Basilisk.architecture import messaging
        from Basilisk.simulation import extForceTorque, spacecraft
        from Basilisk.utilities import RigidBodyKinematics, SimulationBaseClass, macros, simIncludeGravBody

        orbit = self.orbit
        sim = SimulationBaseClass.SimBaseClass()
        proc = sim.CreateNewProcess("spaceval")
        dt_ns = int(macros.sec2nano(self.dt))
        if abs(dt_ns * 1e-9 - self.dt) > 1e-15:
            raise SpacevalError(f"the simulation step {self.dt:g} s is not a whole number of nanoseconds")
        proc.addTask(sim.CreateNewTask("dynamics", dt_ns))
        grav = simIncludeGravBody.gravBodyFactory()
        earth = grav.createEarth()
        earth.isCentralBody = True
        earth.mu = orbit.mu  # the platform's μ, so the orbit is the one the CW model assumes
        a = orbit.earth_radius + orbit.altitude
        r_c = np.array([a, 0.0, 0.0])
        v_c = np.array([0.0, math.sqrt(orbit.mu / a), 0.0])

        chief = spacecraft.Spacecraft()
        chief.ModelTag = "chief"
        chief.hub.r_CN_NInit = r_c.reshape(3, 1).tolist()
        chief.hub.v_CN_NInit = v_c.reshape(3, 1).tolist()
        deputy = spacecraft.Spacecraft()
        deputy.ModelTag = "deputy"
        rb = self.true_rigid_body
        deputy.hub.mHub = float(rb.mass)
        deputy.hub.IHubPntBc_B = np.asarray(rb.inertia, float).tolist()
        deputy.hub.r_BcB_B = [[0.0], [0.0], [0.0]]  # body origin at the CG (the CG offset moves the lever arms)
        r_d, v_d, C_BN, w_BN = inertial_state(r_c, v_c, x0)
        deputy.hub.r_CN_NInit = r_d.reshape(3, 1).tolist()
        deputy.hub.v_CN_NInit = v_d.reshape(3, 1).tolist()
        deputy.hub.sigma_BNInit = np.asarray(RigidBodyKinematics.C2MRP(C_BN), float).reshape(3, 1).tolist()
        deputy.hub.omega_BN_BInit = np.asarray(w_BN, float).reshape(3, 1).tolist()
        grav.addBodiesTo(chief)
        grav.addBodiesTo(deputy)

        ext = extForceTorque.ExtForceTorque()
        ext.ModelTag = "thrusters_and_disturbance"
        deputy.addDynamicEffector(ext)
        f_body, f_inertial, torque = (messaging.CmdForceBodyMsg(), messaging.CmdForceInertialMsg(),
                                      messaging.CmdTorqueBodyMsg())
        ext.cmdForceBodyInMsg.subscribeTo(f_body)
        ext.cmdForceInertialInMsg.subscribeTo(f_inertial)
        ext.cmdTorqueInMsg.subscribeTo(torque)
        # task order: the effector reads its commands before the spacecraft integrate over the step
        sim.AddModelToTask("dynamics", ext, 300)
        sim.AddModelToTask("dynamics", deputy, 200)
        sim.AddModelToTask("dynamics", chief, 100)
        payloads = (messaging.CmdForceBodyMsgPayload(), messaging.CmdForceInertialMsgPayload(),
                    messaging.CmdTorqueBodyMsgPayload())
        for msg, pl in zip((f_body, f_inertial, torque), payloads, strict=True):
            msg.write(pl)
        sim.InitializeSimulation()
        self._bsk = {"sim": sim, "dt_ns": dt_ns, "chief": chief, "deputy": deputy, "ext": ext, "msgs":
                     (f_body, f_inertial, torque), "payloads": payloads, "earth": earth, "grav": grav,
                     "chief_state": chief.scStateOutMsg.addSubscriber(),
                     "deputy_state": deputy.scStateOutMsg.addSubscriber()}
        self._read_chief()

    def _read_chief(self) -> None:
        cs = self._bsk["chief_state"]()
        self._rc, self._vc = list(cs.r_BN_N), list(cs.v_BN_N)

    def inertial_states(self) -> dict[str, np.ndarray]:
        """The Basilisk states now: chief and deputy ``r`` [m], ``v`` [m/s] (N), deputy ``sigma_BN`` (MRP) and
        ``omega_BN_B`` [rad/s] (for tests and logs)."""
        if self._bsk is None:
            raise SpacevalError("plant not reset")
        cs = self._bsk["chief"].scStateOutMsg.read()
        ds = self._bsk["deputy"].scStateOutMsg.read()
        return {"r_chief": np.array(cs.r_BN_N), "v_chief": np.array(cs.v_BN_N), "r_deputy": np.array(ds.r_BN_N),
                "v_deputy": np.array(ds.v_BN_N), "sigma_BN": np.array(ds.sigma_BN),
                "omega_BN_B": np.array(ds.omega_BN_B)}

    # --- Plant interface ---------------------------------------------------------------------------------
    def reset(self, x0: np.ndarray, seed: int | None = None) -> Measurement:
        """Restart at t = 0 from the Hill-frame state ``x0`` (13,): a new Basilisk simulation (both spacecraft
        initialised from it), every random stream from ``seed`` (see :meth:`BasePlant.reset`)."""
        meas = super().reset(x0, seed)
        self._build_basilisk(self._x)
        x = np.array(relative_state(self._rc, self._vc, *self._deputy_state()))
        self._x = self._continuous(x, self._x)
        return meas

    def _deputy_state(self) -> tuple[list[float], ...]:
        ds = self._bsk["deputy_state"]()
        return list(ds.r_BN_N), list(ds.v_BN_N), list(ds.sigma_BN), list(ds.omega_BN_B)

    @staticmethod
    def _continuous(x: np.ndarray, prev: np.ndarray) -> np.ndarray:
        if x[3] * prev[3] + x[4] * prev[4] + x[5] * prev[5] + x[6] * prev[6] < 0.0:
            x[3:7] = -x[3:7]
        return x

    def _build_environment(self, rng: np.random.Generator) -> None:
        self.disturbance = SpaceDisturbance(self.config.space_disturbance, rng)

    def _sim_step(self, x: np.ndarray, wrench_B: np.ndarray, t: float) -> np.ndarray:
        b = self._bsk
        d = self.disturbance.wrench(t)
        self._d = d
        pf, pn, pt = b["payloads"]
        mf, mn, mt = b["msgs"]
        w = wrench_B.tolist()
        pf.forceRequestBody = w[0:3]
        mf.write(pf)
        if self.disturbance.active:
            # the force is held in the Hill frame, which turns by n·dt ≈ 1e-5 rad over a step: take its axes at
            # mid-step, so that the impulse's direction is right to second order
            HN, w_HN = hill_frame(self._rc, self._vc)
            th = 0.5 * self.dt * math.sqrt(w_HN[0] ** 2 + w_HN[1] ** 2 + w_HN[2] ** 2)
            c, s = math.cos(th), math.sin(th)
            ir, it, ih = HN
            HN = [[c * ir[i] + s * it[i] for i in range(3)], [c * it[i] - s * ir[i] for i in range(3)], ih]
            pn.forceRequestInertial = _mtv(HN, d[0:3])
            mn.write(pn)
            pt.torqueRequestBody = [w[3] + d[3], w[4] + d[4], w[5] + d[5]]
        else:
            pt.torqueRequestBody = w[3:6]
        mt.write(pt)
        # one task step: what ``ConfigureStopTime`` + ``ExecuteSimulation`` do without events (none are
        # defined), minus that method's per-call progress-bar bookkeeping (≈ 0.1 ms, a third of a step)
        b["sim"].TotalSim.StepUntilStop((self._k + 1) * b["dt_ns"], -1)
        self._read_chief()
        xn = np.array(relative_state(self._rc, self._vc, *self._deputy_state()))
        return self._continuous(xn, x)

    def _external_disturbance(self, x: np.ndarray, t: float) -> np.ndarray:
        return np.array(self.disturbance.wrench(t))

    def _true_xdot(self, x: np.ndarray, wrench_B: np.ndarray, t: float) -> np.ndarray:
        return self._xdot(x, wrench_B, np.array(self.disturbance.wrench(t)))

    def _nominal_drift(self, x: np.ndarray) -> np.ndarray:
        return self._drift_nom(x)


def make_basilisk_plant(config: BasiliskPlantConfig, platform: Platform | None = None) -> CubeSatBasiliskPlant:
    """Build the Basilisk CubeSat plant (imports Basilisk on first use, ≈ 1 s)."""
    return CubeSatBasiliskPlant(config, platform)
