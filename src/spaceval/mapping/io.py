"""Map a written space plan (``plan.npz``) to the underwater robot and write the underwater plan files.

Files in the plan directory: ``underwater_plan.csv`` (one row per underwater knot: ``t``; pose ``x y z``
[m, W], ``roll pitch yaw`` [rad]; quaternion ``qw qx qy qz``; body velocities ``vx vy vz`` [m/s] and
rates ``wx wy wz`` [rad/s]; body wrench ``Fx Fy Fz tx ty tz`` applied from that knot, zero on the last
row), ``underwater_plan.npz`` and ``mapping.json``.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from spaceval.atomic import file_sha256
from spaceval.conventions import WRENCH_AXES
from spaceval.errors import SpacevalError
from spaceval.geometry import input_polytope
from spaceval.jsonio import to_json
from spaceval.mapping.time_scaling import TimeScaling, dynamics_residual, time_scale
from spaceval.mission import Mission
from spaceval.models.factory import nominal_model
from spaceval.models.quaternion import euler_rates_to_body, quat_from_euler, quat_to_euler, rotate_inverse
from spaceval.npzio import open_npz
from spaceval.platforms import Platform, load_platform
from spaceval.platforms.loader import check_platform_unchanged
from spaceval.spec import Signal, robustness, scale_intervals, to_text
from spaceval.spec.formula import POSE_DIMS
from spaceval.trajectory import write_trajectory

BODY_VEL = ("vx", "vy", "vz", "wx", "wy", "wz")
WRENCH = WRENCH_AXES
#: ``map`` (and the mapping stage of ``validate``) warns when the underwater plan is more than this many times as
#: long as the space plan: the robot then has almost no authority left for motion at α* somewhere along the plan
SLOWDOWN_WARN = 3.0
#: time scalings spent finding the α at which a plan that warns would map within :data:`SLOWDOWN_WARN` (each a few
#: milliseconds to a tenth of a second)
SLOWDOWN_BISECTIONS = 12


@dataclass
class Mapping:
    scaling: TimeScaling
    formula_underwater: str
    rho_space: float
    rho_underwater: float
    dynamics_residual: float
    platform: str
    #: the space plan's knot poses (k, 6: x y z roll pitch yaw), which the underwater run is compared with
    plan_pose: np.ndarray | None = None
    #: the underwater platform mapped for: name, resolved file, SHA-256 (:attr:`Platform.identity`; empty for a
    #: mapping written before platforms were hashed)
    platform_id: dict[str, Any] = field(default_factory=dict)
    #: warnings about this mapping (an underwater plan more than :data:`SLOWDOWN_WARN`× as long as the space plan)
    warnings: list[str] = field(default_factory=list)

    def check_platform(self, platform: Platform, where: str | None = None) -> None:
        """Refuse (:class:`SpacevalError`) unless this mapping was made for ``platform`` as its file is now."""
        check_platform_unchanged({**self.platform_id, "name": self.platform}, platform, "mapping", where)

    def summary(self) -> dict[str, Any]:
        s = self.scaling
        alpha_ok = abs(s.alpha_underwater - s.alpha) <= 0.01 * max(s.alpha, 1e-12)
        rho_ok = abs(self.rho_underwater - self.rho_space) <= 1e-6
        dyn_ok = self.dynamics_residual <= 1e-9
        return {
            "dt_space": s.dt_space, "dt_underwater": s.dt_underwater, "t_f_space": s.t_f_space,
            "t_f_underwater": s.t_f_underwater, "speedup": s.speedup, "time_scale": s.scale, "alpha": s.alpha,
            "alpha_underwater": s.alpha_underwater, "rho_space": self.rho_space,
            "rho_underwater": self.rho_underwater, "formula_underwater": self.formula_underwater,
            "platform": self.platform, "platform_id": self.platform_id, "binding": {"knot": s.binding_knot, "t": float(s.t[s.binding_knot]),
                                                   "face": s.binding_face},
            "certification": {"alpha_within_1pct": alpha_ok, "rho_equal": rho_ok, "dynamics_residual":
                              self.dynamics_residual, "dynamics_ok": dyn_ok},
            "certified": alpha_ok and rho_ok and dyn_ok, "warnings": list(self.warnings),
        }


class PlanLike(Protocol):
    """What the mapping needs of a space plan (a :class:`~spaceval.planning.planner.PlanResult` has it)."""

    dt: float
    alpha: float
    rho: float

    def pose(self) -> np.ndarray: ...

    def velocity(self) -> np.ndarray: ...


def map_plan(mission: Mission, plan: PlanLike, platform: Platform | str | None = None) -> Mapping:
    """Eq. (15): the space ``plan`` re-timed for the underwater robot at equal α* (``platform``: the robot, an
    object or a name; default the mission's underwater platform)."""
    return map_knots(mission, plan.pose(), plan.velocity(), plan.dt, plan.alpha, plan.rho, platform)


def map_knots(mission: Mission, pose: np.ndarray, velocity: np.ndarray, dt: float, alpha: float,
              rho_space: float, platform: Platform | str | None = None) -> Mapping:
    """Eq. (15) for a space plan given by its knot poses (n, 6: x y z roll pitch yaw) and velocities
    (n, 6: world velocity, Euler rates), knot spacing ``dt`` and robustness degree ``alpha``."""
    if platform is None:
        platform = mission.underwater
    elif not isinstance(platform, Platform):
        platform = load_platform(platform, base_dir=Path(mission.file).parent if mission.file else None)
    if platform.kind != "underwater":
        raise SpacevalError(f"platform '{platform.name}' is not an underwater platform")
    model = nominal_model(platform)
    H, b = input_polytope(platform)  # U ∩ the thrusters' zonotope: what the robot can really produce
    P = pose[:, :3]
    Q = np.asarray(quat_from_euler(pose[:, 3:6]))
    v_end_B = np.asarray(rotate_inverse(Q[-1], velocity[-1, :3]))
    # Euler rates at the last knot -> body rates (zero for plans that end at rest, as both missions do)
    end = np.concatenate([v_end_B, euler_rates_to_body(pose[-1, 3:6], velocity[-1, 3:6])])
    try:
        scaling = time_scale(dt, P, Q, model, H, b, platform.D_bar, alpha, end_twist=end)
    except SpacevalError as exc:
        raise SpacevalError(f"underwater platform '{platform.name}' ({platform.file}): {exc.message}",
                            where=exc.where) from None
    notes = []
    slow = slowdown_warning(scaling, platform.name,
                            lambda a: time_scale(dt, P, Q, model, H, b, platform.D_bar, a, end_twist=end),
                            capped=mission.planner.alpha_cap is not None)
    if slow is not None:
        warnings.warn(slow, stacklevel=3)
        notes.append(slow)
    phi_uw = scale_intervals(mission.spec, scaling.scale)
    sig = Signal(scaling.t, {d: pose[:, i] for i, d in enumerate(POSE_DIMS)})
    # ρ* is the planner's (widened-window) specification's; the same formula, scaled, on the underwater knots
    rho_uw = float(robustness(scale_intervals(mission.planning_spec(), scaling.scale), sig, mission.regions)[0])
    return Mapping(scaling, to_text(phi_uw), rho_space, rho_uw,
                   dynamics_residual(model, scaling.states, scaling.inputs, scaling.dt_underwater), platform.name,
                   np.asarray(pose, float), platform.identity.as_dict(), notes)


def slowdown_warning(scaling: TimeScaling, platform: str,
                     rescale: Callable[[float], TimeScaling] | None = None, capped: bool = False) -> str | None:
    """The warning for an underwater plan more than :data:`SLOWDOWN_WARN` times as long as the space plan (None
    otherwise). ``rescale(α)``: the same plan's time scaling at a smaller α, used to say at which α this plan
    would map within the factor (bisection, :data:`SLOWDOWN_BISECTIONS` time scalings; the duration only
    shrinks as α does, since U_uw ⊖ α·K·D_uw grows). ``capped``: the mission already caps α (the advice is then
    a lower number)."""
    s = scaling
    ratio = s.t_f_underwater / s.t_f_space
    if not ratio > SLOWDOWN_WARN:
        return None
    where = (f"knot {s.binding_knot} (t = {s.binding_knot * s.dt_space:.4g} s in the space plan), face "
             f"{s.binding_face}")
    hint, good = "", None
    if rescale is not None and s.alpha > 0:
        lo, hi = 0.0, s.alpha  # α = lo maps within the factor (or is 0), α = hi does not
        fits_at_zero = True
        try:
            fits_at_zero = rescale(0.0).t_f_underwater <= SLOWDOWN_WARN * s.t_f_space
        except SpacevalError:
            fits_at_zero = False
        if fits_at_zero:
            for _ in range(SLOWDOWN_BISECTIONS):
                mid = 0.5 * (lo + hi)
                try:
                    ok = rescale(mid).t_f_underwater <= SLOWDOWN_WARN * s.t_f_space
                except SpacevalError:
                    ok = False
                lo, hi = (mid, hi) if ok else (lo, mid)
            good = math.floor(lo * 1000) / 1000  # rounded down: a cap at it maps within the factor
            hint = (f"; this plan would map within {SLOWDOWN_WARN:g}× at α ≤ {good:.3f}" if good > 0 else
                    f"; even at α = 0.001 this plan takes more than {SLOWDOWN_WARN:g}× as long underwater")
        else:
            hint = f"; even at α = 0 this plan takes more than {SLOWDOWN_WARN:g}× as long underwater"
    cap = f"`alpha_cap: {good:.3f}`" if good else "`alpha_cap: <a number below α*>`"
    advice = (f"plan with a lower cap on α (planner option {cap})" if capped else
              f"plan with a cap on α that keeps a margin (planner option `alpha_cap: underwater`, or {cap})")
    return (f"the underwater plan takes {s.t_f_underwater:.4g} s, {ratio:.3g}× the space plan's {s.t_f_space:g} s: "
            f"at α* = {s.alpha:.4g} the underwater robot '{platform}' has almost no authority left for the motion "
            f"at {where}{hint}. To test at the space plan's pace, {advice}, or give the underwater robot more "
            "authority (U) or a smaller D̄ (docs/mapping.md)")


def write_mapping(m: Mapping, out_dir: str | Path) -> dict[str, Path]:
    d = Path(out_dir)
    s = m.scaling
    n = s.t.size
    u = np.vstack([s.inputs, np.zeros((1, 6))])
    rpy = np.asarray(quat_to_euler(s.states[:, 3:7]))
    rpy = np.unwrap(rpy, axis=0)
    cols: dict[str, np.ndarray] = {}
    for i, name in enumerate(("x", "y", "z")):
        cols[name] = s.states[:, i]
    for i, name in enumerate(("roll", "pitch", "yaw")):
        cols[name] = rpy[:, i]
    for i, name in enumerate(("qw", "qx", "qy", "qz")):
        cols[name] = s.states[:, 3 + i]
    for i, name in enumerate(BODY_VEL):
        cols[name] = s.states[:, 7 + i]
    for i, name in enumerate(WRENCH):
        cols[name] = u[:, i]
    paths = {"csv": d / "underwater_plan.csv", "npz": d / "underwater_plan.npz", "mapping": d / "mapping.json"}
    write_trajectory(paths["csv"], s.t, cols)
    np.savez(paths["npz"], t=s.t, states=s.states, inputs=u, dt=s.dt_underwater, alpha=s.alpha, n=n)
    summary = m.summary()
    # what judge and export re-verify (spaceval.validation.integrity): the plan mapped, the underwater plan written
    summary["plan_sha256"] = file_sha256(d / "plan.npz")
    summary["underwater_plan_sha256"] = file_sha256(paths["npz"])
    paths["mapping"].write_text(to_json(summary) + "\n", encoding="utf-8")
    return paths


def read_mapping(plan_dir: str | Path, plan_pose: np.ndarray | None = None) -> Mapping:
    """The :class:`Mapping` that :func:`write_mapping` wrote into ``plan_dir`` (``underwater_plan.npz`` and
    ``mapping.json``), exactly (floats round-trip through NPZ and JSON); ``plan_pose``: the space plan's knot
    poses (not stored with the mapping). A missing or damaged file is a :class:`SpacevalError` naming it."""
    import json

    from spaceval.jsonio import number

    d = Path(plan_dir)
    npz, meta = d / "underwater_plan.npz", d / "mapping.json"
    for f in (npz, meta):
        if not f.is_file():
            raise SpacevalError("no mapping here (map the plan with `spaceval map`)", where=str(f))
    try:
        with open_npz(npz) as z:
            t, states, inputs = (np.asarray(z[k], float) for k in ("t", "states", "inputs"))
            dt, alpha = float(z["dt"]), float(z["alpha"])
    except (OSError, ValueError, KeyError) as exc:
        raise SpacevalError(f"damaged mapping file ({type(exc).__name__}: {exc})", where=str(npz)) from None
    n = t.shape[0]
    if t.ndim != 1 or states.shape != (n, 13) or inputs.shape != (n, 6):
        raise SpacevalError(f"damaged mapping file: t {t.shape}, states {states.shape}, inputs {inputs.shape} "
                            f"(expected (n,), (n, 13), (n, 6))", where=str(npz))
    try:
        s = json.loads(meta.read_text(encoding="utf-8"))
        scaling = TimeScaling(dt_space=number(s["dt_space"]), dt_underwater=dt, alpha=alpha,
                              alpha_underwater=number(s["alpha_underwater"]), t=t, states=states,
                              inputs=inputs[:-1], binding_knot=int(s["binding"]["knot"]),
                              binding_face=int(s["binding"]["face"]))
        return Mapping(scaling, str(s["formula_underwater"]), number(s["rho_space"]), number(s["rho_underwater"]),
                       number(s["certification"]["dynamics_residual"]), str(s["platform"]),
                       None if plan_pose is None else np.asarray(plan_pose, float),
                       dict(s.get("platform_id") or {}), [str(w) for w in s.get("warnings") or []])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise SpacevalError(f"damaged mapping file ({type(exc).__name__}: {exc})", where=str(meta)) from None
