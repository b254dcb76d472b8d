"""Certification of a plan, independent of the MILP that produced it.

Checks (each reported with its numbers in a :class:`CheckResult`; ``certified`` = all pass):

1. ``robustness`` — ρ of the plan's knot trajectory recomputed by :mod:`spaceval.spec.robustness` (attitude
   predicates on the plan's quaternions) equals the reported ρ, and the MILP's ρ equals it — or, when the
   specification has attitude predicates, whose MILP encoding is a linear inner approximation
   (:mod:`spaceval.planning.attitude`), does not exceed it (tolerance 1e-6);
2. ``inputs`` — every input lies in ``U ⊖ α* K D`` (K = I for M_spL): ``alpha_max(u_k) ≥ α* − 1e-6``
   (:func:`spaceval.geometry.alpha_max`, the set rebuilt from the platform, not taken from the plan);
3. ``dynamics`` — the inputs rolled out through a freshly built M_spL reproduce the states (1e-6);
4. ``nonlinear`` — tracking feasibility on the nonlinear quaternion model M_sp
   (:class:`spaceval.models.rigid_body.SpaceRobotModel`, with the platform's orbit if any): a CasADi/IPOPT NLP
   finds body-frame wrenches ``u_k ∈ U ⊖ α* K(x_k) D``, ``K(x) = blkdiag(R(q)ᵀ, I)`` (world-frame force
   disturbance), held over each Δt and integrated with RK4 sub-steps, that minimise the pose deviation from
   the plan at the knots. It passes if IPOPT converges and the largest deviation δ (positions [m] and the
   specification's Euler angles [rad], ∞-norm over the dimensions the specification uses) is ≤ ρ*: face
   margins are 1-Lipschitz in that norm, so the nonlinear knots then still satisfy the specification.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from spaceval.conventions import euler_branch_near, wrap_angle
from spaceval.geometry import alpha_max
from spaceval.mission.loader import Mission, PlannerOptions
from spaceval.models.integrators import rk4_step
from spaceval.models.linear import LinearPlanningModel
from spaceval.models.quaternion import euler_rates_to_body, quat_from_euler, quat_to_euler, quat_to_rotmat
from spaceval.models.rigid_body import SpaceRobotModel
from spaceval.planning.planner import PlanResult, attitude_predicates, input_set, resolve_options
from spaceval.platforms.loader import Platform
from spaceval.spec.attitude import QUAT_DIMS
from spaceval.spec.formula import Formula, regions_used
from spaceval.spec.robustness import Evaluator, Signal

RHO_TOL = 1e-6
ALPHA_TOL = 1e-6
DYN_TOL = 1e-6


@dataclass
class CheckResult:
    """One certification check: pass/fail, the measured value, the tolerance and a one-line explanation."""

    name: str
    passed: bool
    value: float
    tolerance: float
    detail: str
    data: dict[str, Any] = field(default_factory=dict)

    def as_dict(self) -> dict[str, Any]:
        return {"name": self.name, "passed": self.passed, "value": self.value, "tolerance": self.tolerance,
                "detail": self.detail, **self.data}


@dataclass
class CertificationReport:
    """All checks of one plan."""

    checks: list[CheckResult]

    @property
    def certified(self) -> bool:
        return bool(self.checks) and all(c.passed for c in self.checks)

    def check(self, name: str) -> CheckResult:
        for c in self.checks:
            if c.name == name:
                return c
        raise KeyError(name)

    def as_dict(self) -> dict[str, Any]:
        return {"certified": self.certified, "checks": {c.name: c.as_dict() for c in self.checks}}


def certify(plan: PlanResult, mission: Mission, platform: Platform | None = None, nonlinear: bool = True,
            substeps: int = 2, verbose: bool = False) -> CertificationReport:
    """Run the checks of the module docstring on ``plan`` for ``mission``."""
    platform = platform or mission.space
    opts = resolve_options(mission, input_set=plan.input_set, envelope_shape=plan.envelope_shape)
    sound = bool(plan.options.get("sound_between_knots", opts.sound_between_knots))
    spec = mission.planning_spec(dataclasses.replace(opts, sound_between_knots=sound))
    checks = [_check_rho(plan, mission, spec), _check_between_knots(plan, mission),
              _check_inputs(plan, platform, opts, mission.planar), _check_dynamics(plan, platform, mission)]
    if not mission.planar or attitude_predicates(mission, spec):
        checks.append(_check_rotation(plan, mission))
    if nonlinear:
        checks.append(_check_nonlinear(plan, mission, platform, opts, substeps, verbose))
    return CertificationReport(checks)


# --- 1. robustness -----------------------------------------------------------------------------------------


def _check_rho(plan: PlanResult, mission: Mission, spec: Formula) -> CheckResult:
    rho = float(Evaluator(plan.signal(), mission.regions).rho(spec)[0])
    lower = bool(attitude_predicates(mission, spec))
    # with attitude predicates the MILP's ρ is a lower bound of the true ρ; otherwise the encoding is exact
    milp_err = max(plan.rho_milp - rho, 0.0) if lower else abs(rho - plan.rho_milp)
    err = max(milp_err, abs(rho - plan.rho))
    ok = bool(err <= RHO_TOL)
    rel = "≤" if lower else "="
    return CheckResult("robustness", ok, err, RHO_TOL,
                       f"recomputed ρ = {rho:.9g}, MILP ρ = {plan.rho_milp:.9g} (must be {rel} ρ), reported ρ = "
                       f"{plan.rho:.9g}",
                       {"rho_recomputed": rho, "rho_milp": plan.rho_milp, "rho_reported": plan.rho,
                        "milp_is_lower_bound": lower})


def _check_between_knots(plan: PlanResult, mission: Mission, step: float = 0.01) -> CheckResult:
    """The mission's specification on the plan interpolated linearly between knots, sampled every ``step`` [s]
    (with the knots): it must be satisfied. With ``sound_between_knots`` and convex predicates its robustness
    is ρ*; non-convex ones (obstacle avoidance) may lose margin on a segment, which this check reports."""
    from spaceval.spec.formula import ANGLE_DIMS, POSE_DIMS

    t = np.union1d(np.arange(0.0, plan.t[-1] + 1e-9, step), plan.t)
    pose = plan.pose()
    cols = {d: np.interp(t, plan.t, np.unwrap(pose[:, i]) if d in ANGLE_DIMS else pose[:, i])
            for i, d in enumerate(POSE_DIMS)}
    rho = float(Evaluator(Signal(t, cols), mission.regions).rho(mission.spec)[0])
    return CheckResult("between knots", bool(rho >= 0), rho, 0.0,
                       f"ρ of the mission's specification on the straight-line plan sampled every {step:g} s = "
                       f"{rho:.6g} (knots: {plan.rho:.6g})", {"rho_dense": rho, "step_s": step})


def _check_rotation(plan: PlanResult, mission: Mission) -> CheckResult:
    """The plan turns no more than the geodesic path through its own view attitudes needs, by the margin of
    :mod:`spaceval.planning.attitude` (``ROTATION_FACTOR``, ``ROTATION_SLACK``): a needless turn is a defect."""
    from spaceval.planning.attitude import ROTATION_FACTOR, ROTATION_SLACK, plan_rotation

    st = plan_rotation(plan, mission)
    limit = ROTATION_FACTOR * st.shortest_rad + ROTATION_SLACK
    return CheckResult("rotation", st.within_bound, st.total_rad, limit,
                       f"total rotation ∫‖ω‖dt = {st.total_rad:.4g} rad (largest rate {st.max_rate_rad_s:.3g} rad/s) "
                       f"vs the geodesic through its views {st.shortest_rad:.4g} rad (limit {limit:.4g} rad; any "
                       f"plan with these views turns ≥ {st.cone_lower_bound_rad:.4g} rad)", st.as_dict())


# --- 2. inputs ---------------------------------------------------------------------------------------------


def _check_inputs(plan: PlanResult, platform: Platform, opts: PlannerOptions, planar: bool) -> CheckResult:
    H, b, axes = input_set(platform, opts, planar)
    D_bar = platform.D_bar[list(axes)]
    N = plan.t.size - 1
    U = plan.U[:N]
    if N == 0:
        return CheckResult("inputs", True, math.inf, ALPHA_TOL, "no inputs")
    per_knot = np.array([alpha_max(U[k], H, b, np.eye(len(axes)), D_bar) for k in range(N)])
    a_min = float(per_knot.min())
    worst = int(np.argmin(per_knot))
    ok = bool(a_min >= plan.alpha - ALPHA_TOL) and np.all(plan.U[N] == 0)
    return CheckResult("inputs", ok, a_min, ALPHA_TOL,
                       f"min_k alpha_max(u_k) = {a_min:.9g} (knot {worst}) vs α* = {plan.alpha:.9g}",
                       {"alpha_max": a_min, "alpha": plan.alpha, "worst_knot": worst})


# --- 3. dynamics -------------------------------------------------------------------------------------------


def _check_dynamics(plan: PlanResult, platform: Platform, mission: Mission) -> CheckResult:
    lin = LinearPlanningModel(platform.rigid_body, mission.dt, planar=mission.planar)
    N = plan.t.size - 1
    X = lin.rollout(plan.X[0], plan.U[:N])
    err = float(np.max(np.abs(X - plan.X)))
    ab = float(max(np.max(np.abs(lin.A - plan.A)), np.max(np.abs(lin.B - plan.B))))
    times = float(np.max(np.abs(plan.t - np.arange(N + 1) * mission.dt)))
    ok = bool(err <= DYN_TOL and ab <= 1e-12 and times <= 1e-9)
    return CheckResult("dynamics", ok, err, DYN_TOL,
                       f"max |rollout − states| = {err:.3g}; |A, B − M_spL| = {ab:.3g}",
                       {"max_state_error": err, "model_error": ab})


# --- 4. nonlinear tracking -----------------------------------------------------------------------------------


def plan_to_nonlinear_states(plan: PlanResult) -> np.ndarray:
    """(n, 13) ``[p_W, q, v_B, ω_B]`` of the plan's knots (Euler ZYX → quaternion, world → body)."""
    pose, vel = plan.pose(), plan.velocity()
    q = quat_from_euler(pose[:, 3:6])
    out = np.zeros((plan.t.size, 13))
    out[:, 0:3] = pose[:, 0:3]
    out[:, 3:7] = q
    for k in range(plan.t.size):
        out[k, 7:10] = quat_to_rotmat(q[k]).T @ vel[k, 0:3]
    out[:, 10:13] = euler_rates_to_body(pose[:, 3:6], vel[:, 3:6])
    return out




def _check_nonlinear(plan: PlanResult, mission: Mission, platform: Platform, opts: PlannerOptions,
                     substeps: int, verbose: bool) -> CheckResult:
    model = SpaceRobotModel(platform.rigid_body, platform.orbit)
    f = model.casadi_function("xdot")
    H, b, axes = input_set(platform, opts, mission.planar)
    nrow = H.shape[0]
    H6 = np.zeros((nrow, 6))
    H6[:, list(axes)] = H
    D6 = np.zeros(6)
    D6[list(axes)] = platform.D_bar[list(axes)]
    alpha = max(plan.alpha, 0.0)
    N = plan.t.size - 1
    dt = mission.dt
    ref = plan_to_nonlinear_states(plan)
    h = dt / substeps
    # envelope sets are inscribed in the origin-centred ball, which every attitude maps into the body-frame
    # thruster zonotope: the body wrench may use the world-frame set rotated into the body (u_B ∈ R(q)ᵀ U_spL,
    # disturbance K(q) D = R(q)ᵀ D_W, i.e. R(q) F_B ∈ U_spL ⊖ α D). A box U is a body-frame actuator limit.
    world_force = opts.input_set == "envelope"

    opti = ca.Opti()
    Xv = opti.variable(13, N + 1)
    Uv = opti.variable(len(axes), N)
    force_rows = [r for r in range(nrow) if np.any(H6[r, :3] != 0)]
    S = opti.variable(max(len(force_rows), 1), 3 * N) if force_rows and not world_force else None
    opti.subject_to(Xv[:, 0] == ref[0])
    cost = 0
    for k in range(N):
        u6 = ca.MX.zeros(6, 1)
        for j, a in enumerate(axes):
            u6[a] = Uv[j, k]
        x = Xv[:, k]
        for _ in range(substeps):
            x = rk4_step(lambda xx, uu, dd: f(xx, uu, dd), x, u6, ca.DM.zeros(6, 1), h)
        opti.subject_to(Xv[:, k + 1] == x)
        # u_k ∈ U ⊖ α K(q_k) D with slacks S ≥ |(H_F R(q)^T)_j| ... written as |(R(q) h_F)_j|
        q = Xv[3:7, k]
        R = quat_to_rotmat(q)
        for r in range(nrow):
            tight = float(np.abs(H6[r, 3:]) @ D6[3:])
            expr = ca.mtimes(ca.DM(H6[r][None, :]), u6)
            if r in force_rows and world_force:
                # R(q) F_B ∈ U_spL ⊖ α D: the world-frame force of the plan's set, rotated into the body
                hF = ca.mtimes(ca.DM(H6[r, :3][None, :]), ca.mtimes(R, u6[:3]))
                expr = hF + ca.mtimes(ca.DM(H6[r, 3:][None, :]), u6[3:])
                tight = tight + float(np.abs(H6[r, :3]) @ D6[:3])
            elif r in force_rows:
                ii = force_rows.index(r)
                hv = ca.mtimes(R, ca.DM(H6[r, :3]))  # (H_F R(q)^T)^T = R(q) h_F
                for j in range(3):
                    opti.subject_to(S[ii, 3 * k + j] >= hv[j])
                    opti.subject_to(S[ii, 3 * k + j] >= -hv[j])
                    tight = tight + S[ii, 3 * k + j] * float(D6[j])
            opti.subject_to(expr + alpha * tight <= float(b[r]))
        du = Uv[:, k]
        cost = cost + 1e-6 * ca.sumsqr(du)
    for k in range(1, N + 1):
        dp = Xv[0:3, k] - ref[k, 0:3]
        qd = ca.dot(Xv[3:7, k], ca.DM(ref[k, 3:7]))
        cost = cost + ca.sumsqr(dp) + (1 - qd * qd)
    opti.minimize(cost)
    opti.set_initial(Xv, ref.T)
    u0 = np.zeros((len(axes), N))
    for k in range(N):
        Rk = quat_to_rotmat(ref[k, 3:7])
        w = plan.wrench()[k]
        w[:3] = Rk.T @ w[:3]
        u0[:, k] = w[list(axes)]
    opti.set_initial(Uv, u0)
    if S is not None:
        opti.set_initial(S, 1.0)
    opti.solver("ipopt", {"print_time": False}, {"print_level": 5 if verbose else 0, "sb": "yes", "max_iter": 1000,
                                                 "tol": 1e-9, "acceptable_tol": 1e-7})
    try:
        sol = opti.solve()
        Xs, Us, ok_solver = np.array(sol.value(Xv)).T, np.array(sol.value(Uv)), True
        stat = sol.stats().get("return_status", "")
    except RuntimeError as exc:
        if "nterrupt" in str(exc) or "User_Requested_Stop" in str(exc):  # Ctrl-C inside IPOPT: not a failed check
            raise KeyboardInterrupt from exc
        Xs, Us, ok_solver = np.array(opti.debug.value(Xv)).T, np.array(opti.debug.value(Uv)), False
        stat = str(exc).splitlines()[-1][:120]
    q = Xs[:, 3:7] / np.linalg.norm(Xs[:, 3:7], axis=1, keepdims=True)
    pose = plan.pose()
    rpy = euler_branch_near(np.asarray(quat_to_euler(q)), pose[:, 3:6])  # the plan's branch (pitch may pass π/2)
    sig_vals = {"x": Xs[:, 0], "y": Xs[:, 1], "z": Xs[:, 2], "roll": rpy[:, 0], "pitch": rpy[:, 1],
                "yaw": rpy[:, 2]}
    used = sorted({d for r in regions_used(mission.spec) for d in mission.regions[r].dims}
                  | ({"attitude"} if attitude_predicates(mission, mission.spec) else set()))
    devs = {}
    for i, d in enumerate(("x", "y", "z", "roll", "pitch", "yaw")):
        diff = sig_vals[d] - pose[:, i]
        if i >= 3:
            diff = wrap_angle(diff)
        devs[d] = float(np.max(np.abs(diff)))
    # pose deviation: L∞ over the positions the specification uses, and the geodesic attitude angle (Euler
    # differences are meaningless near pitch ±π/2, where roll and yaw are not separately defined)
    qang = float(np.max(2 * np.arccos(np.clip(np.abs(np.sum(q * ref[:, 3:7], axis=1)), 0, 1))))
    pos_used = [d for d in used if d in ("x", "y", "z")]
    delta = max([devs[d] for d in pos_used] + ([qang] if len(pos_used) < len(used) else []) or [0.0])
    sig = Signal(plan.t.copy(), {**sig_vals, **{d: np.zeros(plan.t.size) for d in
                                                ("vx", "vy", "vz", "wx", "wy", "wz")},
                                 **{d: q[:, i] for i, d in enumerate(QUAT_DIMS)}})
    rho_nl = float(Evaluator(sig, mission.regions).rho(mission.spec)[0])
    feas = float(_input_violation(Xs, Us, axes, H6, b, D6, alpha, world_force))
    ok = bool(ok_solver and delta <= plan.rho and feas <= 1e-6)
    return CheckResult("nonlinear", ok, delta, plan.rho,
                       f"IPOPT {stat}: max pose deviation δ = {delta:.3g} (positions {','.join(pos_used)} [m], "
                       f"attitude angle {qang:.3g} rad) vs ρ* = {plan.rho:.3g}; ρ on nonlinear knots = {rho_nl:.3g}"
                       + (" (Euler angles near pitch ±π/2: roll and yaw are ill-conditioned there, so this ρ is "
                          "indicative only)" if float(np.min(np.abs(np.cos(pose[:, 4])))) < 0.1
                          and any(d in used for d in ("roll", "yaw")) else ""),
                       {"solver_status": stat, "max_deviation": delta, "deviation_per_dim": devs,
                        "max_attitude_angle": qang, "rho_nonlinear_knots": rho_nl, "input_violation": feas,
                        "substeps": substeps, "input_frame": "world (rotated U_spL)" if world_force else "body"})


def _input_violation(Xs: np.ndarray, Us: np.ndarray, axes: tuple[int, ...], H6: np.ndarray, b: np.ndarray,
                     D6: np.ndarray, alpha: float, world_force: bool) -> float:
    """Largest violation of the NLP's input set by its wrenches (recomputed exactly): body frame
    ``H u + α |H K(q)| D̄ ≤ b``, or with ``world_force`` ``H [R(q) F_B; τ_B] + α |H| D̄ ≤ b``."""
    worst = 0.0
    Us = np.atleast_2d(Us)
    for k in range(Us.shape[1]):
        u6 = np.zeros(6)
        u6[list(axes)] = Us[:, k]
        q = Xs[k, 3:7] / np.linalg.norm(Xs[k, 3:7])
        K = np.eye(6)
        K[:3, :3] = quat_to_rotmat(q).T
        if world_force:
            u6[:3] = quat_to_rotmat(q) @ u6[:3]
            K = np.eye(6)
        slack = b - H6 @ u6 - alpha * (np.abs(H6 @ K) @ D6)
        worst = max(worst, float(-slack.min()))
    return worst
