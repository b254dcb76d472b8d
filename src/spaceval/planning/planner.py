"""The robust STL planner of paper eq. (14) on the linear planning model M_spL, as one MILP.

Decision variables: knot states ``x_0..x_N`` (M_spL: planar ``[x, y, yaw, vx, vy, wz]``, 3-D
``[p_W, θ, v_W, θ̇]``), inputs ``u_0..u_{N−1}`` (``[F_W, τ]`` on the platform's wrench axes), the disturbance
scale ``α ≥ 0``, the robustness ``ρ`` (a lower-bound encoding of the full specification, see
:mod:`spaceval.planning.stl_milp`) and ``|u|`` auxiliaries for the fuel term.

Constraints:

* dynamics ``x_{k+1} = A x_k + B u_k`` (forward Euler, :class:`spaceval.models.linear.LinearPlanningModel`);
* ``u_k ∈ U_spL ⊖ α K D`` with ``K = I``: ``H u_k + α s ≤ b``, ``s = |H| D̄`` (exact support-function
  tightening, linear in α; :func:`spaceval.geometry.tightening_coefficients`). ``U_spL`` is the inscribed
  polytope of the thruster envelope (``input_set = envelope``) or the platform's box U (``box``);
* positions inside the workspace at every knot; ``|θ̇| ≤ rate_limit``; rest (zero velocities and rates) at
  t = 0 and t_f if asked; angles the specification never looks at (planar: roll, pitch implicitly; 3-D:
  roll in the paper's missions) are held at 0 with zero rate and torque. In the decoupled linear model such
  an angle influences nothing but the fuel and the torque used, both best at 0, so this loses no plan.

Objective: ``weighted`` — ``min −α − c1 ρ + c2 Σ_k Σ_j w_j |u_kj|`` (eq. 14 with the mission's weights);
``lexicographic`` — (1) ``max ρ``; (2) ``max α`` s.t. ``ρ ≥ ρ* − tol``; (3) ``min J`` s.t. also
``α ≥ α* − tol``; each stage warm-started from the previous one.

Bounds used for big-M values (all valid for every feasible point, so they cut off nothing):
positions — the workspace box (required for x, y (, z)); velocities — ``|v_k| ≤ Δt ū/m · min(k, N − k)``
with rest at both ends (ū the largest |u_j| in U_spL, from an LP); angles — with the rate limit,
``|θ_k − θ_0| ≤ rate·t_k``, and ``θ_0 ∈ [c_0 − π, c_0 + π]`` (c_0 the initial region's centre or 0), which
is without loss of generality when the angle appears only in wrapping regions: shifting a whole angle
trajectory by 2π changes no constraint and no robustness value.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.optimize import linprog

from spaceval.conventions import WRENCH_AXES
from spaceval.errors import SolverError, SpacevalError
from spaceval.geometry import (
    alpha_max,
    attitude_robust_coefficients,
    compute_envelopes,
    input_polytope,
    tightening_coefficients,
)
from spaceval.mission.loader import Mission, PlannerOptions
from spaceval.models.linear import LinearPlanningModel
from spaceval.planning.attitude import dims_of as attitude_dims
from spaceval.planning.solvers import MilpModel, SolveResult, solve
from spaceval.planning.stl_milp import Aff, EncodingStats, StlEncoder
from spaceval.platforms.loader import Platform
from spaceval.spec.attitude import ATTITUDE_NODES
from spaceval.spec.formula import (
    ANGLE_DIMS,
    POSE_DIMS,
    STATE_DIMS,
    VELOCITY_DIMS,
    Formula,
    dims_used,
    regions_used,
    widen_for_knots,
)
from spaceval.spec.robustness import Evaluator, Signal, critical

logger = logging.getLogger(__name__)

WRENCH_NAMES = WRENCH_AXES
RHO_TOL = 1e-7  # [m or rad] slack on ρ* when fixing it in later lexicographic stages
ALPHA_TOL = 1e-7  # slack on α* in the fuel stage
POSITION_DIMS = ("x", "y", "z")


@dataclass
class StageInfo:
    """One solver call: what was optimised and how it ended."""

    name: str
    status: str
    status_text: str
    objective: float
    mip_gap: float
    nodes: int
    wall_time: float

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class PlanProblem:
    """The assembled MILP with the column indices of every planner quantity."""

    mission: Mission
    options: PlannerOptions
    platform: Platform
    linear: LinearPlanningModel
    milp: MilpModel
    X: np.ndarray  # (N+1, nx) column indices of the states
    U: np.ndarray  # (N, nu) column indices of the inputs
    A_abs: dict[tuple[int, int], int]  # (k, j) -> column of |u_kj|
    alpha: int
    rho: int
    rho_term: Aff | float
    t: np.ndarray
    H: np.ndarray
    b: np.ndarray
    s: np.ndarray
    D_bar: np.ndarray
    axes: tuple[int, ...]
    fuel_weights: np.ndarray
    fixed_angles: tuple[str, ...]
    stats: EncodingStats
    spec: Formula
    rate_abs: dict[int, float] = field(default_factory=dict)  # column of |θ̇_k,i| -> weight rotation_weight·Δt
    log_file: str | None = None  # the solver's log is appended here (None: terminal if verbose)

    def objective_weighted(self) -> dict[int, float]:
        o = self.options
        obj = {self.alpha: -1.0, self.rho: -o.c1}
        for (_, j), c in self.A_abs.items():
            obj[c] = obj.get(c, 0.0) + o.c2 * self.fuel_weights[j]
        for c, w in self.rate_abs.items():
            obj[c] = obj.get(c, 0.0) + o.c2 * w
        return obj

    def fuel_objective(self) -> dict[int, float]:
        """J(u) (+ the rotation term ``rotation_weight · Σ_k Δt ‖θ̇_k‖₁`` if the mission asks for it)."""
        obj = {c: self.fuel_weights[j] for (_, j), c in self.A_abs.items()}
        obj.update(self.rate_abs)
        return obj


@dataclass
class PlanResult:
    """A plan and how it was obtained. Times [s], poses [m, rad], velocities world frame [m/s] and Euler
    rates [rad/s], inputs world-frame force [N] and Euler-axis torque [N·m] applied from each knot on."""

    mission: str
    t: np.ndarray  # (n_knots,)
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    X: np.ndarray  # (n_knots, nx)
    U: np.ndarray  # (n_knots, nu), last row zero
    alpha: float  # α of the returned inputs (≤ the MILP's α by at most the feasibility tolerance)
    alpha_milp: float
    rho: float  # exact recursive robustness of the returned knot trajectory
    rho_milp: float  # the MILP's optimal ρ (lexicographic: stage 1's max ρ)
    fuel: float  # J = Σ_k Σ_j w_j |u_kj| [N, N·m weighted sums]
    objective: float  # −α − c1 ρ + c2 J evaluated on the returned plan
    status: str
    mip_gap: float
    nodes: int
    solve_time_s: float
    solver: str
    mode: str
    input_set: str
    envelope_shape: str
    A: np.ndarray
    B: np.ndarray
    H: np.ndarray
    b: np.ndarray
    s: np.ndarray
    D_bar: np.ndarray
    axes: tuple[int, ...]
    dt: float
    t_f: float
    options: dict[str, Any]
    stages: list[StageInfo]
    encoding: dict[str, Any]
    critical: dict[str, Any]
    fixed_angles: tuple[str, ...] = ()
    diagnosis: str | None = None
    platform: str = ""
    extra: dict[str, Any] = field(default_factory=dict)
    #: the identities (name, file, SHA-256) of the platforms the plan was made with: ``{"space": …}`` and, for
    #: ``alpha_cap: underwater``, ``"underwater"`` (:attr:`~spaceval.platforms.Platform.identity`)
    platforms: dict[str, Any] = field(default_factory=dict)

    @property
    def satisfied(self) -> bool:
        """ρ > 0 (three-valued satisfaction: ρ = 0 is the boundary, not satisfied; docs/stl.md)."""
        return self.rho > 0

    def column(self, name: str) -> np.ndarray:
        """A state or input column by name (zeros for dimensions the model does not carry)."""
        if name in self.state_names:
            return self.X[:, self.state_names.index(name)]
        if name in self.input_names:
            return self.U[:, self.input_names.index(name)]
        return np.zeros(self.t.size)

    def pose(self) -> np.ndarray:
        """(n, 6): x y z [m], roll pitch yaw [rad]."""
        return np.column_stack([self.column(d) for d in POSE_DIMS])

    def velocity(self) -> np.ndarray:
        """(n, 6): vx vy vz world frame [m/s], wx wy wz = Euler-angle rates (roll, pitch, yaw) [rad/s]."""
        return np.column_stack([self.column(d) for d in VELOCITY_DIMS])

    def wrench(self) -> np.ndarray:
        """(n, 6): Fx Fy Fz [N] (world frame), tx ty tz [N·m]; zero on the last knot."""
        return np.column_stack([self.column(d) for d in WRENCH_NAMES])

    def signal(self) -> Signal:
        """The knot trajectory as a :class:`Signal` over every state dimension."""
        return Signal(self.t.copy(), {d: self.column(d).copy() for d in STATE_DIMS})

    def summary(self) -> dict[str, Any]:
        return {
            "mission": self.mission, "alpha": self.alpha, "rho": self.rho, "t_f": self.t_f,
            "status": self.status, "mip_gap": self.mip_gap, "solve_time_s": self.solve_time_s,
            "nodes": self.nodes, "solver": self.solver, "mode": self.mode, "objective": self.objective,
            "alpha_milp": self.alpha_milp, "rho_milp": self.rho_milp, "fuel": self.fuel,
            "input_set": self.input_set, "envelope_shape": self.envelope_shape, "dt": self.dt,
            "knots": int(self.t.size), "platform": self.platform, "platforms": self.platforms, "diagnosis": self.diagnosis,
            "critical": self.critical, "stages": [s.as_dict() for s in self.stages], "encoding": self.encoding,
            "fixed_angles": list(self.fixed_angles), "rotation": self.extra.get("rotation"),
            "alpha_cap": self.extra.get("alpha_cap"), "explanation": self.extra.get("explanation"),
        }


# --- building blocks --------------------------------------------------------------------------------------


def resolve_options(mission: Mission, **overrides: Any) -> PlannerOptions:
    """The mission's planner options with the non-None ``overrides`` applied (validated)."""
    clean = {k: v for k, v in overrides.items() if v is not None}
    unknown = set(clean) - {f.name for f in dataclasses.fields(PlannerOptions)}
    if unknown:
        raise SpacevalError(f"unknown planner option(s): {', '.join(sorted(unknown))}")
    o = dataclasses.replace(mission.planner, **clean)
    if o.mode not in ("weighted", "lexicographic"):
        raise SpacevalError(f"unknown mode '{o.mode}' (use weighted or lexicographic)")
    if o.input_set not in ("envelope", "box"):
        raise SpacevalError(f"unknown input set '{o.input_set}' (use envelope or box)")
    if o.solver not in ("highs", "scip", "gurobi"):
        raise SpacevalError(f"unknown solver '{o.solver}' (use highs, scip or gurobi)")
    alpha_cap_form(o.alpha_cap)
    return o


#: ``alpha_cap: underwater`` keeps α* at most this fraction of what the underwater robot can reject at the plan's
#: own knot attitudes (a 5 % margin; ``alpha_cap: {underwater: f}`` sets another f ∈ (0, 1], 1 = no margin).
#: Without a margin a plan at the cap leaves the robot no authority for motion at its worst knot, and the time
#: scaling of eq. 15 stretches the whole plan (75 → 3756 s on the planar mission flown by a BlueROV2 with
#: D̄_F = 15 N). docs/planner.md, "alpha_cap: underwater"
UNDERWATER_CAP_FRACTION = 0.95


def alpha_cap_form(cap: Any) -> tuple[str, float] | None:
    """``options.alpha_cap`` checked and normalised: None (no cap), ``("number", value)`` or
    ``("underwater", f)`` (``"underwater"`` gives f = :data:`UNDERWATER_CAP_FRACTION`, ``{"underwater": f}``
    any f ∈ (0, 1]). A bad value is a :class:`SpacevalError` naming the option."""
    if cap is None:
        return None
    if isinstance(cap, str):
        if cap == "underwater":
            return ("underwater", UNDERWATER_CAP_FRACTION)
        raise SpacevalError(f"'{cap}' is not an α cap (use a number > 0, underwater, or {{underwater: f}} with "
                            "f in (0, 1])", where="planner option alpha_cap")
    if isinstance(cap, dict):
        if set(cap) != {"underwater"}:
            raise SpacevalError(f"expected {{underwater: f}} with f in (0, 1], got the keys {sorted(map(str, cap))}",
                                where="planner option alpha_cap")
        f = cap["underwater"]
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not (0.0 < float(f) <= 1.0):
            raise SpacevalError(f"alpha_cap: {{underwater: f}} needs a fraction f in (0, 1] of the α the underwater "
                                f"robot can reject (1: no margin), got {f!r}", where="planner option alpha_cap")
        return ("underwater", float(f))
    if isinstance(cap, bool) or not isinstance(cap, (int, float)) or not (math.isfinite(cap) and cap > 0):
        raise SpacevalError(f"expected a number > 0, underwater, or {{underwater: f}}, got {cap!r}",
                            where="planner option alpha_cap")
    return ("number", float(cap))


def underwater_cap_fraction(options: PlannerOptions) -> float | None:
    """f of ``alpha_cap: underwater`` / ``{underwater: f}``; None for any other cap."""
    form = alpha_cap_form(options.alpha_cap)
    return form[1] if form is not None and form[0] == "underwater" else None


def alpha_cap_value(mission: Mission, options: PlannerOptions) -> float | None:
    """The hard upper bound on α from ``options.alpha_cap``: the number, or for ``underwater`` the largest α the
    underwater platform can reject at *every* attitude while holding its restoring wrench (no margin; the
    margin is applied at the plan's own attitudes by :func:`plan`, see :data:`UNDERWATER_CAP_FRACTION`)."""
    form = alpha_cap_form(options.alpha_cap)
    if form is None:
        return None
    if form[0] == "number":
        return form[1]
    uw = mission.underwater
    H, b = input_polytope(uw)
    s_rot = attitude_robust_coefficients(H, uw.D_bar, planar=mission.planar)
    # the robot must also hold its restoring wrench g(η) = [(W−B) k; (W r_g − B r_b) × k], k = R(q)ᵀ e_z:
    # for face i, h_iᵀ g = kᵀ v_i with v_i = (W−B) h_F + h_τ × (W r_g − B r_b); max over unit k is ‖v_i‖
    # (planar: the robot stays level, k = e_z, so |v_i,z|)
    hold = np.zeros(H.shape[0])
    if uw.hydro is not None:
        hp = uw.hydro
        c = hp.weight * hp.r_g - hp.buoyancy * hp.r_b
        v = (hp.weight - hp.buoyancy) * H[:, :3] + np.cross(H[:, 3:], c)
        hold = np.abs(v[:, 2]) if mission.planar else np.linalg.norm(v, axis=1)
    pos = s_rot > 0
    return float(np.min((b[pos] - hold[pos]) / s_rot[pos])) if pos.any() else None


def underwater_alpha_at(mission: Mission, pose: np.ndarray) -> np.ndarray:
    """(n,): the largest α the mission's underwater robot can reject at each of ``pose``'s attitudes (n, 6:
    x y z [m], roll pitch yaw [rad]) while holding its restoring wrench at rest: ``min_i (b_i − h_iᵀ g(q)) /
    s_i(q)`` over U_uw = U ∩ the thruster zonotope, with the exact tightening ``s_i(q) = Σ_j |(H K(q))_ij| D̄_j``
    of eq. 15 (``K = blkdiag(R(q)ᵀ, I)``) and g(q) the hold that the time scaling needs at that knot (+inf
    where no face tightens). Never below :func:`alpha_cap_value`'s every-attitude bound."""
    from spaceval.models.factory import nominal_model
    from spaceval.models.quaternion import quat_from_euler

    uw = mission.underwater
    pose = np.atleast_2d(np.asarray(pose, float))
    n = pose.shape[0]
    H, b = input_polytope(uw)
    model = nominal_model(uw)
    Q = np.asarray(quat_from_euler(pose[:, 3:6]), float).reshape(n, 4)
    X = np.hstack([pose[:, :3], Q, np.zeros((n, 6))])
    K = np.asarray(model.K(X), float).reshape(n, 6, 6)
    s = tightening_coefficients(H, K, uw.D_bar)  # (n, faces)
    hold = (-np.asarray(model.drift_wrench(X), float).reshape(n, 6)) @ H.T  # input that holds the robot at rest
    tight = s > 1e-12
    with np.errstate(divide="ignore", invalid="ignore"):
        a = np.where(tight, (b[None, :] - hold) / np.where(tight, s, 1.0), np.inf)
    return a.min(axis=1)


def _platform_ids(mission: Mission, options: PlannerOptions, space: Platform) -> dict[str, Any]:
    """What :attr:`PlanResult.platforms` records: the space platform planned with and, when α is capped by the
    underwater robot, the underwater one."""
    ids: dict[str, Any] = {"space": space.identity.as_dict()}
    if underwater_cap_fraction(options) is not None:
        ids["underwater"] = mission.underwater.identity.as_dict()
    return ids


def input_set(platform: Platform, options: PlannerOptions, planar: bool) -> tuple[np.ndarray, np.ndarray,
                                                                                   tuple[int, ...]]:
    """``(H, b, axes)``: U_spL = {u : H u ≤ b} over the wrench components ``axes`` (indices into
    [Fx, Fy, Fz, τx, τy, τz]); planar missions use (Fx, Fy, τz)."""
    axes = (0, 1, 5) if planar else (0, 1, 2, 3, 4, 5)
    if not planar and platform.planar:
        raise SpacevalError(f"platform '{platform.name}' is planar but the mission plans in 3-D")
    if options.input_set == "box":
        lo, hi = platform.U[0][list(axes)], platform.U[1][list(axes)]
        n = len(axes)
        H = np.vstack([np.eye(n), -np.eye(n)])
        return H, np.concatenate([hi, -lo]), axes
    env = compute_envelopes(platform, options.envelope_shape)
    P, paxes = env.wrench_polytope()
    cols = [paxes.index(a) if a in paxes else None for a in axes]
    if any(c is None for c in cols):
        raise SpacevalError(f"the envelope of '{platform.name}' does not cover the wrench axes {axes}")
    H = P.H[:, cols]
    keep = np.linalg.norm(H, axis=1) > 1e-12
    return H[keep], P.b[keep], axes


def _box_of(H: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Largest |u_j| over {H u ≤ b} for each component (LP), [units of u]."""
    n = H.shape[1]
    out = np.zeros(n)
    for j in range(n):
        for sgn in (1.0, -1.0):
            c = np.zeros(n)
            c[j] = -sgn
            r = linprog(c, A_ub=H, b_ub=b, bounds=[(None, None)] * n, method="highs")
            if r.status != 0:
                raise SpacevalError("the input set U_spL is empty or unbounded")
            out[j] = max(out[j], -r.fun)
    return out


def attitude_predicates(mission: Mission, spec: Formula) -> list[Formula]:
    """The attitude predicates (spec.attitude) of ``spec``: in its formula and in the regions it uses."""
    out: list[Formula] = []

    def walk(f: Formula) -> None:
        if isinstance(f, ATTITUDE_NODES) and f not in out:
            out.append(f)
        for c in f.children():
            walk(c)

    walk(spec)
    for r in regions_used(spec):
        out.extend(a for a in mission.regions[r].attitude if a not in out)
    return out


def _used_dims(mission: Mission, spec: Formula) -> set[str]:
    used = set(dims_used(spec))
    for r in regions_used(spec):
        used.update(mission.regions[r].dims)
    for a in attitude_predicates(mission, spec):
        used.update(attitude_dims(a))
    return used


def _wrap_only(mission: Mission, spec: Formula, dim: str) -> bool:
    """Whether angle ``dim`` appears only in wrapping regions (then a 2π shift changes nothing)."""
    if dim in dims_used(spec):
        return False
    for r in regions_used(spec):
        reg = mission.regions[r]
        if dim in reg.dims and not reg.wrap[reg.dims.index(dim)]:
            return False
    return True


def check_geometry(mission: Mission) -> None:
    """Pure geometry checks before solving: start/end regions and the workspace must overlap."""
    missing = [d for d in POSITION_DIMS if d in mission.dims and d not in mission.workspace]
    if missing:
        raise SpacevalError(f"mission '{mission.name}': the workspace must bound every position dimension "
                            f"(missing: {', '.join(missing)}); the MILP's big-M values are derived from it")
    for role, name in (("initial", mission.initial), ("final", mission.final)):
        if not name:
            continue
        reg = mission.regions[name]
        for d, lo, hi in zip(reg.dims, reg.lower, reg.upper, strict=True):
            if d in mission.workspace:
                wlo, whi = mission.workspace[d]
                if hi < wlo or lo > whi:
                    raise SpacevalError(
                        f"{role} region {name} lies outside the workspace: {d} ∈ [{lo:g}, {hi:g}] "
                        f"vs workspace [{wlo:g}, {whi:g}]")


def build_problem(mission: Mission, options: PlannerOptions, platform: Platform | None = None,
                  relax: frozenset[str] = frozenset(), spec: Formula | None = None) -> PlanProblem:
    """Assemble the MILP of eq. (14) (``relax`` drops hard constraint groups, for diagnosis only:
    ``rate``, ``rest``, ``workspace``). ``spec``: a full specification to plan for instead of
    :attr:`Mission.spec` (the infeasibility explanation's relaxed ones), widened like
    :meth:`Mission.planning_spec` when ``sound_between_knots``."""
    platform = platform or mission.space
    planar = mission.planar
    lin = LinearPlanningModel(platform.rigid_body, mission.dt, planar=planar)
    H, b, axes = input_set(platform, options, planar)
    D_bar = platform.D_bar[list(axes)]
    s = tightening_coefficients(H, np.eye(len(axes)), D_bar)
    umax = _box_of(H, b)
    if spec is None:
        spec = mission.planning_spec(options)
    elif options.sound_between_knots:
        spec = widen_for_knots(spec, mission.dt)
    used = _used_dims(mission, spec)
    N = mission.n_knots - 1
    t = np.arange(N + 1) * mission.dt
    names = lin.state_names
    nx, nu = lin.nx, lin.nu
    k_half = nx // 2
    gains = np.diag(lin.Bc[k_half:, :])  # 1/m or 1/J_ii per input
    m = MilpModel()

    fixed_angles = tuple(d for d in names[:k_half] if d in ANGLE_DIMS and d not in used)
    att_preds = attitude_predicates(mission, spec)
    rest_start = options.rest_at_start and "rest" not in relax
    rest_end = options.rest_at_end and "rest" not in relax
    rate = options.rate_limit if "rate" not in relax else math.inf

    X = np.zeros((N + 1, nx), dtype=int)
    for k in range(N + 1):
        for i, d in enumerate(names):
            if i < k_half:  # pose
                if d in POSITION_DIMS:
                    lo, hi = mission.workspace[d] if "workspace" not in relax else (-1e4, 1e4)
                elif d in fixed_angles:
                    lo = hi = 0.0
                elif d == "pitch":
                    # every attitude has ZYX angles with pitch in [−π/2, π/2]; pitch is not circular
                    # (spaceval.planning.attitude)
                    lo, hi = -math.pi / 2, math.pi / 2
                else:
                    c0 = 0.0
                    if mission.initial and d in mission.regions[mission.initial].dims:
                        reg = mission.regions[mission.initial]
                        c0 = reg.center[reg.dims.index(d)]
                    if not _wrap_only(mission, spec, d):
                        c0 = 0.0
                    reach = rate * t[k] if math.isfinite(rate) else 1e4
                    if att_preds:
                        # attitude predicates: a circular angle winds at most 1.5 turns' range (a plan that
                        # needs more has turned needlessly: spaceval.planning.attitude, rotation check)
                        reach = min(reach, math.pi / 2)
                    lo, hi = c0 - math.pi - reach, c0 + math.pi + reach
            else:  # velocity / rate
                j = i - k_half
                pose_d = names[j]
                if pose_d in fixed_angles:
                    lo = hi = 0.0
                else:
                    steps = []
                    if rest_start:
                        steps.append(k)
                    if rest_end:
                        steps.append(N - k)
                    vb = min(steps) * mission.dt * gains[j] * umax[j] if steps else math.inf
                    if pose_d in POSITION_DIMS and "workspace" not in relax:
                        wlo, whi = mission.workspace[pose_d]
                        vb = min(vb, (whi - wlo) / mission.dt + mission.dt * gains[j] * umax[j])
                    if pose_d in ANGLE_DIMS:
                        vb = min(vb, rate)
                    if not math.isfinite(vb):
                        vb = 1e4
                    lo, hi = -vb, vb
            X[k, i] = m.add_var(lo, hi, name=f"{d}{k}")
    input_names = [WRENCH_NAMES[a] for a in axes]
    torque_of = {"roll": "tx", "pitch": "ty", "yaw": "tz"}
    fixed_inputs = {torque_of[a] for a in fixed_angles}
    Ucols = np.zeros((N, nu), dtype=int)
    for k in range(N):
        for j, nm in enumerate(input_names):
            ub = 0.0 if nm in fixed_inputs else umax[j]
            Ucols[k, j] = m.add_var(-ub, ub, name=f"{nm}{k}")
    a_ub = float(np.min(b[s > 1e-12] / s[s > 1e-12])) if np.any(s > 1e-12) else 1e3
    cap = alpha_cap_value(mission, options)
    if cap is not None:
        a_ub = min(a_ub, cap)
    alpha = m.add_var(0.0, max(a_ub, 0.0), name="alpha")

    # dynamics x_{k+1} − A x_k − B u_k = 0
    A, B = lin.A, lin.B
    for k in range(N):
        for i in range(nx):
            row = {int(X[k + 1, i]): 1.0}
            for j in np.nonzero(A[i])[0]:
                row[int(X[k, j])] = row.get(int(X[k, j]), 0.0) - A[i, j]
            for j in np.nonzero(B[i])[0]:
                row[int(Ucols[k, j])] = -B[i, j]
            m.add_row(row, 0.0, 0.0)
    # u_k ∈ U ⊖ α D:  H u + s α ≤ b
    for k in range(N):
        for r in range(H.shape[0]):
            row = {int(Ucols[k, j]): float(H[r, j]) for j in range(nu) if H[r, j] != 0.0}
            row[alpha] = float(s[r])
            m.add_row(row, hi=float(b[r]))
    # fuel auxiliaries a ≥ |u|
    w_all = np.asarray(options.input_weights, dtype=float)
    fuel_w = w_all[list(axes)]
    A_abs: dict[tuple[int, int], int] = {}
    if options.c2 > 0 or options.mode == "lexicographic":
        for k in range(N):
            for j, nm in enumerate(input_names):
                if fuel_w[j] <= 0 or nm in fixed_inputs:
                    continue
                c = m.add_var(0.0, umax[j], name=f"abs_{nm}{k}")
                A_abs[(k, j)] = c
                m.add_row({c: 1.0, int(Ucols[k, j]): -1.0}, lo=0.0)
                m.add_row({c: 1.0, int(Ucols[k, j]): 1.0}, lo=0.0)
    # rotation term: |θ̇_k,i| auxiliaries of the planned angles. ∫‖ω_B‖ dt ≤ Σ_k Δt ‖θ̇_k‖₁ (each column of the
    # Euler-rate map E has unit norm), so this bounds the plan's total rotation; fuel alone does not (turning at
    # a constant rate costs torque only to start and stop)
    rate_abs: dict[int, float] = {}
    if options.rotation_weight > 0:
        for k in range(N):
            for i, d in enumerate(names[:k_half]):
                if d in ANGLE_DIMS and d not in fixed_angles:
                    col = int(X[k, k_half + i])
                    c = m.add_var(0.0, max(abs(m.lb[col]), abs(m.ub[col])), name=f"abs_w{d}{k}")
                    m.add_row({c: 1.0, col: -1.0}, lo=0.0)
                    m.add_row({c: 1.0, col: 1.0}, lo=0.0)
                    rate_abs[c] = options.rotation_weight * mission.dt
    # rest at start / end
    for k, on in ((0, rest_start), (N, rest_end)):
        if on:
            for i in range(k_half, nx):
                m.lb[X[k, i]] = m.ub[X[k, i]] = 0.0

    def dim_term(name: str, k: int) -> Aff:
        if name in names:
            c = int(X[k, names.index(name)])
            return Aff({c: 1.0}, 0.0, m.lb[c], m.ub[c])
        return Aff({}, 0.0, 0.0, 0.0)

    enc = StlEncoder(m, t, mission.regions, dim_term)
    term = enc.encode(spec, 0)
    lo, hi = (term.lo, term.hi) if isinstance(term, Aff) else (float(term), float(term))
    if hi == math.inf:
        raise SpacevalError("the specification's robustness is unbounded (+inf): it is trivially true")
    if lo == -math.inf and hi == -math.inf:
        raise SpacevalError("the specification's robustness is −inf for every plan: an eventually/until "
                            "window lies entirely past the last knot")
    rho = m.add_var(max(lo, -1e6), hi, name="rho")
    if isinstance(term, Aff):
        row = {rho: 1.0}
        for j, v in term.coefs.items():
            row[j] = row.get(j, 0.0) - v
        m.add_row(row, hi=term.const)
    return PlanProblem(mission, options, platform, lin, m, X, Ucols, A_abs, alpha, rho, term, t, H, b, s, D_bar,
                       axes, fuel_w, fixed_angles, enc.stats, spec, rate_abs)


# --- solving ------------------------------------------------------------------------------------------------


def _run(prob: PlanProblem, name: str, objective: dict[int, float], stages: list[StageInfo], verbose: bool,
         initial: np.ndarray | None, deadline: float, mip_gap: float | None = None,
         node_limit: int | None = None) -> SolveResult:
    o = prob.options
    prob.milp.set_objective(objective)
    remaining = max(deadline - time.perf_counter(), 1.0)
    gap = o.mip_gap if mip_gap is None else mip_gap
    if verbose:
        logger.info("[plan] stage '%s': %d columns (%d integer), %d rows, solver %s", name, prob.milp.n_cols,
                    prob.milp.n_integer, prob.milp.n_rows, o.solver)
    res = solve(prob.milp, o.solver, time_limit=remaining, mip_gap=gap, threads=o.threads,
                verbose=verbose, initial=initial, node_limit=node_limit, log_file=prob.log_file)
    stages.append(StageInfo(name, res.status, res.status_text, res.objective, res.mip_gap, res.nodes,
                            res.wall_time))
    return res


def plan(mission: Mission, platform: Platform | None = None, verbose: bool = False, diagnose: bool = True,
         log_file: str | None = None, **overrides: Any) -> PlanResult:
    """Solve eq. (14) for ``mission`` (options from the mission file, ``overrides`` e.g. ``mode=``,
    ``input_set=``, ``solver=``, ``time_limit=`` [s]). Raises :class:`SolverError` if no plan is found
    (with a diagnosis of which part of the mission fails); a plan with ρ < 0 is returned with
    ``diagnosis`` set. The diagnosis calls the mission unsatisfiable only when the solver proved it (optimal
    status, or a proven bound ρ < 0), and then explains it (:func:`spaceval.planning.explain.explain`: which
    single time window or conjunct, relaxed, makes ρ > 0 possible); a solve stopped by its time limit is
    reported with its status, gap and incumbent instead. ``log_file``: the solver's log is appended there
    instead of the terminal. Ctrl-C raises :class:`~spaceval.planning.solvers.SolverInterrupted` within a
    fraction of a second.

    ``alpha_cap: underwater`` (fraction f, :data:`UNDERWATER_CAP_FRACTION`): α is bounded by what the underwater
    robot can reject at every attitude, and the plan found must keep α* ≤ f · (what it can reject at the plan's
    own knot attitudes); if it does not, the α and fuel stages are solved again with α ≤ f · the every-attitude
    bound, which keeps that margin at any attitude (``PlanResult.extra["alpha_cap"]`` records which)."""
    opts = resolve_options(mission, **overrides)
    check_geometry(mission)
    t_start = time.perf_counter()
    prob = build_problem(mission, opts, platform)
    prob.log_file = None if log_file is None else str(log_file)
    deadline = t_start + opts.time_limit
    stages: list[StageInfo] = []
    max_rho: SolveResult | None = None  # the max-ρ stage (lexicographic), whose status proves or not
    margin = _UnderwaterMargin.of(mission, opts, prob)
    if opts.mode == "weighted":
        res = _run(prob, "weighted", prob.objective_weighted(), stages, verbose, None, deadline)
        _require(res, prob, diagnose)
        x = res.x
        if margin is not None and margin.lower_cap_for(prob, x):
            res2 = _run(prob, "weighted (underwater margin)", prob.objective_weighted(), stages, verbose,
                        margin.start(prob, x), deadline)
            x = res2.x if res2.has_solution else margin.start(prob, x)
            res = res2 if res2.has_solution else res
        rho_milp = float(x[prob.rho])
        final = res
    else:
        r1 = _run(prob, "max rho", {prob.rho: -1.0}, stages, verbose, None, deadline)
        _require(r1, prob, diagnose)
        rho_star = float(r1.x[prob.rho])
        prob.milp.add_row({prob.rho: 1.0}, lo=rho_star - RHO_TOL)
        alpha_row: list[int] = []  # the row α ≥ α* − tol, added after the α stage (freed for a second one)

        def alpha_then_fuel(start: np.ndarray, tag: str = "") -> tuple[np.ndarray, SolveResult]:
            if alpha_row:
                prob.milp.row_lo[alpha_row[0]] = -math.inf
            r2 = _run(prob, "max alpha" + tag, {prob.alpha: -1.0}, stages, verbose, start, deadline)
            x2 = r2.x if r2.has_solution else start
            alpha_star = float(x2[prob.alpha])
            if alpha_row:
                prob.milp.row_lo[alpha_row[0]] = alpha_star - ALPHA_TOL
            else:
                alpha_row.append(prob.milp.add_row({prob.alpha: 1.0}, lo=alpha_star - ALPHA_TOL))
            # the fuel stage is the last tie-break: ρ* and α* are already proven; it stops at its own gap or node
            # limit (reproducible on any machine), the time limit being only a safety net
            fuel_deadline = min(deadline, time.perf_counter() + opts.fuel_time_limit)
            # first the best fuel with the discrete choices of the α stage kept (an LP: fast, exact for that
            # choice), then branch-and-bound from it; the better of the two is kept
            x_lp = _fuel_with_choices_fixed(prob, x2, stages, verbose, fuel_deadline, tag)
            fuel_start = x_lp if x_lp is not None else x2
            r3 = None
            if opts.fuel_node_limit > 0:  # 0: the fixed-choice stage only
                r3 = _run(prob, "min fuel" + tag, prob.fuel_objective(), stages, verbose, fuel_start, fuel_deadline,
                          opts.fuel_mip_gap, opts.fuel_node_limit)
            fuel_of = prob.fuel_objective()
            candidates = [c for c in (r3.x if r3 is not None and r3.has_solution else None, x_lp, x2)
                          if c is not None]
            return min(candidates, key=lambda c: sum(v * float(c[j]) for j, v in fuel_of.items())), r2

        x, r2 = alpha_then_fuel(r1.x)
        if margin is not None and margin.lower_cap_for(prob, x):
            x, r2 = alpha_then_fuel(margin.start(prob, x), " (underwater margin)")
        rho_milp = rho_star
        final = r1 if r1.status != "optimal" else r2
        max_rho = r1
    wall = time.perf_counter() - t_start
    res = _result(prob, x, rho_milp, stages, final, wall, diagnose, verbose, max_rho)
    if margin is not None:
        res.extra["alpha_cap"] = margin.record(mission, res)
    return res


@dataclass
class _UnderwaterMargin:
    """``alpha_cap: underwater`` with fraction f: the bound used for α and whether the plan had to be re-solved
    under the margin at every attitude."""

    fraction: float
    every_attitude: float  # [–] what the underwater robot can reject at every attitude (the hard bound)
    cap: float  # the bound on α the returned plan was solved with
    first: dict[str, Any] | None = None  # the plan at the every-attitude bound, when it lacked the margin

    @staticmethod
    def of(mission: Mission, options: PlannerOptions, prob: PlanProblem) -> _UnderwaterMargin | None:
        f = underwater_cap_fraction(options)
        every = alpha_cap_value(mission, options) if f is not None else None
        if f is None or every is None:
            return None
        return _UnderwaterMargin(f, every, float(prob.milp.ub[prob.alpha]))

    def lower_cap_for(self, prob: PlanProblem, x: np.ndarray) -> bool:
        """Whether the plan ``x`` lacks the margin at its own attitudes; if so the MILP's α bound is lowered to
        f · the every-attitude bound (which keeps it at any attitude) and True is returned."""
        if self.fraction >= 1.0:
            return False
        alpha = float(x[prob.alpha])
        at = underwater_alpha_at(prob.mission, _poses_of(prob, x))
        k = int(np.argmin(at))
        if alpha <= self.fraction * float(at[k]) * (1 + 1e-9):
            return False
        self.first = {"alpha": alpha, "at_plan_attitudes": float(at[k]), "knot": k,
                      "margin": 1.0 - alpha / float(at[k])}
        self.cap = min(self.cap, self.fraction * self.every_attitude)
        prob.milp.ub[prob.alpha] = self.cap
        return True

    def start(self, prob: PlanProblem, x: np.ndarray) -> np.ndarray:
        """``x`` with α lowered to the new bound: still feasible (U ⊖ α D grows as α shrinks)."""
        y = np.array(x, float)
        y[prob.alpha] = min(float(y[prob.alpha]), self.cap)
        return y

    def record(self, mission: Mission, res: PlanResult) -> dict[str, Any]:
        at = underwater_alpha_at(mission, res.pose())
        k = int(np.argmin(at))
        return {"mode": "underwater", "fraction": self.fraction, "every_attitude": self.every_attitude,
                "cap": self.cap, "at_plan_attitudes": float(at[k]), "knot": k,
                "margin": 1.0 - res.alpha / float(at[k]) if math.isfinite(at[k]) and at[k] > 0 else None,
                "replanned": self.first is not None, "first_plan": self.first}


def _poses_of(prob: PlanProblem, x: np.ndarray) -> np.ndarray:
    """(N+1, 6) knot poses x y z roll pitch yaw of the MILP solution ``x`` (zeros for absent dimensions)."""
    names = prob.linear.state_names
    out = np.zeros((prob.X.shape[0], len(POSE_DIMS)))
    for i, d in enumerate(POSE_DIMS):
        if d in names:
            out[:, i] = np.asarray(x)[prob.X[:, names.index(d)]]
    return out


def _fuel_with_choices_fixed(prob: PlanProblem, x: np.ndarray, stages: list[StageInfo], verbose: bool,
                             deadline: float, tag: str = "") -> np.ndarray | None:
    """Min fuel with every integer variable fixed at its value in ``x`` (ρ*, α* rows already in the model)."""
    m = prob.milp
    # the disjunctions' choices are fixed; the integers that pick an angle's 2π representative (n_*) stay free
    # (a small MILP): fixing them at the α stage's values would keep any needless turn that stage took
    ints = [j for j, flag in enumerate(m.integer) if flag and not m.names[j].startswith("n_")]
    saved = [(m.lb[j], m.ub[j]) for j in ints]
    for j in ints:
        v = float(np.round(x[j]))
        m.lb[j] = m.ub[j] = v
    try:
        r = _run(prob, "min fuel (choices fixed)" + tag, prob.fuel_objective(), stages, verbose, x, deadline)
    finally:
        for j, (lo, hi) in zip(ints, saved, strict=True):
            m.lb[j], m.ub[j] = lo, hi
    return r.x if r.has_solution else None


def _require(res: SolveResult, prob: PlanProblem, diagnose: bool) -> None:
    if res.has_solution:
        return
    if res.status == "infeasible":
        msg = diagnose_infeasible(prob) if diagnose else "the MILP is infeasible"
        raise SolverError(f"{prob.options.solver}: {res.status_text}: {msg}")
    if res.status == "time_limit":
        raise SolverError(f"{prob.options.solver}: {res.status_text} after {res.wall_time:.1f} s without a "
                          "feasible plan (raise --time-limit)")
    raise SolverError(f"{prob.options.solver}: {res.status_text}: no plan")


def diagnose_infeasible(prob: PlanProblem) -> str:
    """Which hard constraint group makes the MILP infeasible: re-solve with one group relaxed at a time."""
    mission, opts = prob.mission, prob.options
    for group, text in (("rate", f"the angular rate limit |θ̇| ≤ {opts.rate_limit:g} rad/s"),
                        ("rest", "rest (zero velocity) at the start and end"),
                        ("workspace", "the workspace bounds")):
        relaxed = build_problem(mission, opts, prob.platform, relax=frozenset({group}))
        relaxed.milp.set_objective({})
        r = solve(relaxed.milp, opts.solver, time_limit=min(opts.time_limit, 30.0), mip_gap=1.0,
                  log_file=prob.log_file)
        if r.has_solution:
            return f"infeasible because of {text} (feasible without it)"
    return "infeasible even without rate limits, rest conditions and workspace bounds"


def _result(prob: PlanProblem, x: np.ndarray, rho_milp: float, stages: list[StageInfo], final: SolveResult,
            wall: float, diagnose: bool, verbose: bool, max_rho: SolveResult | None = None) -> PlanResult:
    mission, opts, lin = prob.mission, prob.options, prob.linear
    N = mission.n_knots - 1
    U = np.zeros((N + 1, lin.nu))
    U[:N] = x[prob.U]
    # the plan's states are the exact roll-out of its inputs (removes the solver's feasibility tolerance)
    X = lin.rollout(x[prob.X[0]], U[:N])
    alpha_milp = float(x[prob.alpha])
    a_in = alpha_max(U[:N], prob.H, prob.b, np.eye(lin.nu), prob.D_bar) if N > 0 else math.inf
    alpha = float(min(alpha_milp, a_in))
    fuel = float(np.sum(np.abs(U[:N]) * prob.fuel_weights[None, :]))
    res = PlanResult(
        mission=mission.name, t=prob.t.copy(), state_names=tuple(lin.state_names),
        input_names=tuple(WRENCH_NAMES[a] for a in prob.axes), X=X, U=U, alpha=alpha, alpha_milp=alpha_milp,
        rho=math.nan, rho_milp=rho_milp, fuel=fuel, objective=math.nan, status=final.status,
        mip_gap=max((s.mip_gap for s in stages if math.isfinite(s.mip_gap) and not s.name.startswith("min fuel")),
                    default=math.nan),
        nodes=sum(s.nodes for s in stages), solve_time_s=wall, solver=opts.solver, mode=opts.mode,
        input_set=opts.input_set, envelope_shape=opts.envelope_shape, A=lin.A.copy(), B=lin.B.copy(),
        H=prob.H.copy(), b=prob.b.copy(), s=np.asarray(prob.s, float).copy(), D_bar=prob.D_bar.copy(),
        axes=prob.axes, dt=mission.dt, t_f=float(prob.t[-1]), options=dataclasses.asdict(opts), stages=stages,
        encoding={**prob.stats.as_dict(), "columns": prob.milp.n_cols, "rows": prob.milp.n_rows,
                  "integers": prob.milp.n_integer},
        critical={}, fixed_angles=prob.fixed_angles, platform=prob.platform.name,
        platforms=_platform_ids(mission, opts, prob.platform),
    )
    ev = Evaluator(res.signal(), mission.regions)
    res.rho = float(ev.rho(prob.spec)[0])
    res.critical = critical(prob.spec, ev, 0).as_dict()
    res.objective = -res.alpha - opts.c1 * res.rho + opts.c2 * fuel
    if not mission.planar or attitude_predicates(mission, prob.spec):
        from spaceval.planning.attitude import plan_rotation

        res.extra["rotation"] = plan_rotation(res, mission).as_dict()
    if res.rho < 0 or res.rho == 0:
        res.diagnosis = _diagnose_rho(prob, res, diagnose, max_rho)
    return res


def _max_rho_bound(r: SolveResult) -> float:
    """The upper bound on ρ that a ``min −ρ`` solve proved (+inf if none)."""
    return -r.bound if math.isfinite(r.bound) else math.inf


def _diagnose_rho(prob: PlanProblem, res: PlanResult, diagnose: bool, max_rho: SolveResult | None = None) -> str:
    """Why ρ ≤ 0. "Unsatisfiable" only with a proof: a max-ρ solve that ended optimal, or whose proven bound
    on ρ is itself < 0; otherwise the solver's status, gap, incumbent and bound are reported."""
    crit = res.critical
    where = f"critical: {crit['formula']} at t = {crit['time']:g} s" + (f", face {crit['face']}"
                                                                       if crit.get("face") else "")
    best = res.rho_milp
    proof = max_rho
    if proof is None and diagnose and prob.options.mode == "weighted":  # confirm with a pure max-ρ solve at α = 0
        a_ub = prob.milp.ub[prob.alpha]
        prob.milp.ub[prob.alpha] = 0.0
        prob.milp.set_objective({prob.rho: -1.0})
        try:
            proof = solve(prob.milp, prob.options.solver, time_limit=prob.options.time_limit,
                          mip_gap=prob.options.mip_gap, log_file=prob.log_file)
        finally:
            prob.milp.ub[prob.alpha] = a_ub
        if proof.has_solution:
            best = max(best, float(proof.x[prob.rho]))
    ub = _max_rho_bound(proof) if proof is not None else math.inf
    proven = proof is not None and (proof.status == "optimal" or ub < 0)
    if proven:
        ub = min(ub, best) if proof.status == "optimal" else ub
        if best < 0 or ub < 0:
            head = (f"unsatisfiable even with α = 0: max ρ = {best:.6g} < 0 with these dynamics and limits, "
                    f"proven by {proof.solver} (status {proof.status}, ρ ≤ {ub:.6g})")
        else:
            head = f"ρ > 0 impossible: max ρ = {best:.6g}, proven by {proof.solver} (status {proof.status})"
        if not diagnose:
            return f"{head} ({where})"
        from spaceval.planning.explain import explain

        logger.info("[plan] %s; explaining it: each time window and conjunct relaxed alone (feasibility MILPs)",
                    head.split(":")[0])
        ex = explain(prob.mission, prob.options, prob.platform, log_file=prob.log_file)
        res.extra["explanation"] = ex.as_dict()
        lines = ex.lines()
        if not ex.causes:  # the best plan's weakest part is then all there is to point at
            lines.insert(1, f"the best plan found fails first at {where.removeprefix('critical: ')}")
        return "\n".join([head, *("  " + line for line in lines)])
    status = proof.status if proof is not None else res.status
    gap = proof.mip_gap if proof is not None else res.mip_gap
    bound = f"; the solver proved only ρ ≤ {ub:.6g}" if math.isfinite(ub) else ""
    return (f"no plan with ρ > 0 found, but none is ruled out: the MILP stopped with status {status} "
            f"(gap {gap:.3g}) and its best plan has ρ = {best:.6g}{bound}; give the solver more time "
            f"(--time-limit or the mission's planner.time_limit) ({where})")


__all__ = [
    "PlanProblem",
    "PlanResult",
    "StageInfo",
    "build_problem",
    "check_geometry",
    "diagnose_infeasible",
    "input_set",
    "plan",
    "resolve_options",
]
