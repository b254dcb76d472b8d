"""The verdict of a recorded pool test (``spaceval judge``): the same checks as a simulated run, offline.

Input: a :class:`~spaceval.recordings.series.Recording` (ROS 2 bag or CSV, see :mod:`spaceval.recordings`)
and the plan directory that ``spaceval plan``/``map`` or ``validate`` wrote. The recording is conditioned
(:func:`~spaceval.recordings.series.condition`: one clock, mission time, ENU/FLU, sorted, gaps found), then

1. the dual EKF (:class:`~spaceval.control.ekf.DualEKF`, the same settings as a simulated run) is replayed on
   the recorded measurements at their own stamps, from the first measurement on (so it has converged when the
   mission starts, as the pre-roll does in simulation). At a measurement at ``t`` both filters are driven with
   the last wrench commanded *before* ``t`` (the closed-loop runner's rule, so a log of a simulated run
   reproduces the in-process estimates; across a measurement gap holding two or more command changes the
   filters predict through each command's stretch); the space-equivalent filter with the recorded spacecraft wrench, or,
   without one, the applied wrench mapped back through eq. 19 (``u_sp = T⁻¹(u_uw − c(x))``,
   ``c(x) = u_{sp→uw}(x, 0)``) at the measured state;
2. δ, the executed robustness of φ_uw and the disturbance check are computed by the simulated run's own
   functions (:func:`~spaceval.validation.pipeline.run_metrics`) on the recorded pose over the mission window
   ``[0, t_f]`` (the first sample at or after ``t_f`` included, a sample at 0 interpolated if none falls there);
3. the gaps decide whether the verdict can be trusted (below).

Gaps and "inconclusive"
-----------------------
Between two pose samples ``g`` seconds apart the pose is not seen. With the platform's acceleration bound
``ā`` the trajectory can leave the straight line between the two samples by at most ``ā g²/8`` (the
interpolation error of a function with ``|ẍ| ≤ ā``), and with its speed bound ``v̄`` by at most ``v̄ g/2``;
``e(g) = min(v̄ g/2, ā g²/8)``. The bounds come from the platform: for each axis ``j`` the wrench that can act is
the input box plus the admissible disturbance, ``W_j = Ū_j + α*·D̄_j`` (the largest recorded command if that
is larger); ``v̄_j`` is the speed at which the platform's damping balances ``W_j`` (infinite without damping),
and ``ā_j = (W_j + damping_j(v̄_j)) / M_jj`` with ``M`` the mass matrix including added mass. Positions use the
norm over the force axes, roll/pitch/yaw the torque axes x/y/z (near-level attitudes). An excursion of ``e``
changes the robustness of φ by at most ``e`` (unit-row predicates, see :mod:`spaceval.validation.metrics`), so
the observed ``ρ_exec ≥ 0`` proves satisfaction only if ``e(g) < ρ_exec`` for the longest pose interval ``g`` in
the window. Otherwise a violation could hide in the gap and a PASS becomes ``INCONCLUSIVE`` (a FAIL stays a
FAIL: what was seen already violates; an UNDECIDED stays UNDECIDED). A time window of φ without any pose sample
(ρ = −∞) is INCONCLUSIVE too, unless d̂ left α*·D. The report lists every gap (interval longer than 1.5 nominal
periods) of every topic with its length, the longest interval, ``e`` and the longest admissible gap ``g*`` with
``e(g*) = ρ_exec``. An INCONCLUSIVE verdict's ``reason_code`` says which rule made it: ``inconclusive_gap``
(the pose unseen too long) or ``inconclusive_window`` (a window of φ holds no sample); every other verdict keeps
the code :func:`~spaceval.validation.judge.judge` gave it (``pass``, ``phi_violated``, ``premise_broken``,
``both``, ``boundary``).

A still pre-roll
----------------
Without a mission start (no ``--start``, no start marker) the first pose sample is t = 0. A recording that
begins with the robot waiting at the start (a pre-roll) then counts the wait as mission time and shifts the
verdict. :func:`still_at_start` detects it: the robot counts as *at the plan's start pose* while its position
(over the mission's position dimensions) is within :data:`STILL_POSITION_M` of the plan's first knot and each of
the mission's angle dimensions within :data:`STILL_ANGLE_RAD`; when it stays there at least :data:`STILL_HINT_S`
longer than the plan does (the plan linear between its knots), the summary's ``hints`` say so and suggest
``--start`` = the difference (``recording.still_at_start`` has the numbers).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import time
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.control.feedback_equivalence import FeedbackEquivalence
from spaceval.conventions import quat_slerp, wrap_angle
from spaceval.errors import SpacevalError
from spaceval.mission import Mission, load_mission
from spaceval.models.factory import nominal_model
from spaceval.npzio import open_npz
from spaceval.platforms import load_platform
from spaceval.platforms.loader import Platform, accept_platform_changes, check_platform_unchanged
from spaceval.recordings.series import (
    Conditioned,
    ConditionOptions,
    Plausibility,
    Recording,
    check_plausible,
    condition,
    dropouts,
    twist_from_poses,
)
from spaceval.sim.registry import disturbance_plant_config
from spaceval.sim.runner import RunLog, Stream
from spaceval.spec import scale_intervals
from spaceval.spec.formula import POSE_DIMS, regions_used
from spaceval.validation.consistency import held, motion_fit, motion_reason, nis_consistency
from spaceval.validation.metrics import disturbance_check

ANGLE_AXIS = {"roll": 3, "pitch": 4, "yaw": 5}

log = logging.getLogger(__name__)

#: the robot is at the plan's start pose while its position is within this of the first knot [m] ...
STILL_POSITION_M = 0.05
#: ... and each of the mission's angles within this [rad]
STILL_ANGLE_RAD = 0.1
#: a hint is given when the robot stays at the start pose this much longer than the plan does [s]
STILL_HINT_S = 1.0

# plausibility and coverage of a recording (docs/judge.md, "Plausibility and coverage")
#: a sample is plausible within this factor over the platform's speed and rate bounds v̄ (motion_bounds)
PLAUSIBLE_FACTOR = 3.0
#: ... and a command within this factor over the largest wrench that can act, max over the axes of Ū + α*·D̄
PLAUSIBLE_WRENCH_FACTOR = 10.0
#: a stretch without measurements or commands longer than this many nominal (median) periods is a dropout ...
DROPOUT_PERIODS = 10.0
#: ... or longer than this [s], whatever the rate
DROPOUT_MAX_S = {"measurement": 0.25, "pose": 0.25, "wrench": 0.5}
#: after a wrench dropout the estimate still carries what the held command got wrong for this long [s] (the
#: validation filters follow a step of their bound within about 1 s, docs/control.md)
HELD_SETTLE_S = 2.0


# --- the plan directory ------------------------------------------------------------------------------------


@dataclass
class PlanDir:
    """What judging needs from a plan directory: the mission, the space plan, the underwater plan."""

    path: Path
    mission: Mission
    plan: Any  # PlanResult
    t: np.ndarray | None  # underwater knot times [s] (None: the plan was not mapped)
    states: np.ndarray | None  # underwater knot states (13)
    inputs: np.ndarray | None  # underwater feed-forward wrench per knot (6), zero on the last
    mapping: dict[str, Any] | None  # mapping.json
    plan_summary: dict[str, Any]  # summary.json of the plan
    #: what was re-verified (spaceval.validation.integrity.Integrity.as_dict)
    integrity: dict[str, Any] | None = None

    @property
    def t_f(self) -> float:
        """The underwater plan's duration [s]."""
        return float(self.require_mapping().t[-1])

    def require_mapping(self) -> PlanDir:
        if self.mapping is None:
            raise SpacevalError(f"no underwater_plan.npz / mapping.json: run `spaceval map {self.path}` first",
                                where=str(self.path))
        return self


def _json(path: Path) -> dict[str, Any]:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise SpacevalError("not found", where=str(path)) from None
    except json.JSONDecodeError as exc:
        raise SpacevalError(f"not valid JSON ({exc.msg}, line {exc.lineno})", where=str(path)) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise SpacevalError(f"not readable ({type(exc).__name__}: {exc})", where=str(path)) from None
    if not isinstance(doc, dict):
        raise SpacevalError(f"expected a JSON object, found a {type(doc).__name__}: is this a file spaceval wrote?",
                            where=str(path))
    return doc


def load_plan_dir(path: str | Path, mission_file: str | None = None, *, accept_changed: bool = False) -> PlanDir:
    """Read a directory written by ``spaceval plan`` + ``spaceval map`` (or ``validate``: its ``plan/``) and re-verify
    it (:func:`spaceval.validation.integrity.verify_plan_dir`: the files' hashes since planning — the mission, the
    plan files and the platform files; a change is refused unless ``accept_changed`` —, the plan certified
    against the mission as it is now, the mapping recomputed); ``PlanDir.integrity`` records what was checked
    and accepted."""
    if not accept_changed:
        return _load_plan_dir(path, mission_file, False)
    with accept_platform_changes() as platforms:
        pd = _load_plan_dir(path, mission_file, True)
    if platforms:
        pd.integrity["accepted_changes"] = [*pd.integrity["accepted_changes"], *platforms]
        pd.integrity["hashes"] = "changed"
    return pd


def _load_plan_dir(path: str | Path, mission_file: str | None, accept_changed: bool) -> PlanDir:
    from spaceval.planning.plan_io import read_plan
    from spaceval.validation.integrity import verify_plan_dir

    d = Path(path)
    if not d.is_dir():
        raise SpacevalError("plan directory not found", where=str(d))
    if not (d / "plan.npz").exists() and (d / "plan" / "plan.npz").exists():
        d = d / "plan"
    for f in ("plan.npz", "summary.json"):
        if not (d / f).exists():
            raise SpacevalError(f"no {f}: is this a directory written by `spaceval plan`?", where=str(d))
    summary = _json(d / "summary.json")
    mfile = mission_file or summary.get("mission_file")
    if not mfile:
        raise SpacevalError("the plan does not record its mission file: pass --mission", where=str(d / "summary.json"))
    mission = load_mission(mfile)
    plan = read_plan(d)
    if plan.mission != mission.name:
        raise SpacevalError(f"the plan is for mission '{plan.mission}', the mission file is '{mission.name}'",
                            where=str(mfile))
    for role, rec in plan.platforms.items():  # the platform files as they were when the plan was made
        check_platform_unchanged(rec, mission.platform(role), "plan", where=str(d / "plan.npz"))
    if not ((d / "underwater_plan.npz").exists() and (d / "mapping.json").exists()):
        # a space plan only: enough to judge the space platform (ATMOS on its floor)
        integrity = verify_plan_dir(d, mission, summary, None, accept_changed).as_dict()
        return PlanDir(d, mission, plan, None, None, None, None, summary, integrity)
    try:
        with open_npz(d / "underwater_plan.npz") as z:
            t, states, inputs = z["t"], z["states"], z["inputs"]
    except (OSError, EOFError, ValueError, KeyError, zipfile.BadZipFile) as exc:
        raise SpacevalError(f"not a readable underwater plan ({type(exc).__name__}: {exc}): map it again",
                            where=str(d / "underwater_plan.npz")) from None
    mapping = _json(d / "mapping.json")
    check_platform_unchanged(mapping.get("platform_id") or {"name": mapping.get("platform")}, mission.underwater,
                             "mapping", where=str(d / "mapping.json"))
    integrity = verify_plan_dir(d, mission, summary, mapping, accept_changed).as_dict()
    return PlanDir(d, mission, plan, t, states, inputs, mapping, summary, integrity)


# --- options -------------------------------------------------------------------------------------------------


@dataclass
class JudgeOptions:
    """Options of :func:`judge_recording`. ``platform``: the tested robot (default: the one the plan was mapped
    for); ``velocity_window_s``/``lowpass_tau_s``: the twist derivation when the recording has no twist;
    ``pose_noise``: the measured pose's noise ``(σ_position [m], σ_attitude [rad])`` the replayed EKF assumes
    (default: the simulated mocap's, :class:`~spaceval.sim.config.SensorConfig`)."""

    condition: ConditionOptions = field(default_factory=ConditionOptions)
    platform: str | None = None
    velocity_window_s: float = 0.04
    lowpass_tau_s: float = 0.05
    compiled: bool = False
    figures: bool = True
    pose_noise: tuple[float, float] | None = None


def judge_plant_config(tested: Platform, alpha: float, opts: JudgeOptions) -> Any:
    """The plant configuration whose sensor the replayed EKF's noise settings come from (no disturbance: only
    the sensor model is used), with ``opts.pose_noise`` if given."""
    cfg = disturbance_plant_config(tested, alpha, scale=0.0, seed=0)
    if opts.pose_noise is None:
        return cfg
    sp, sa = opts.pose_noise
    return dataclasses.replace(cfg, sensor=dataclasses.replace(cfg.sensor, position_std_m=float(sp),
                                                               attitude_std_rad=float(sa)))


# --- motion bounds -------------------------------------------------------------------------------------------


def motion_bounds(plat: Platform, alpha: float, u_peak: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Per wrench axis the speed bound ``v̄`` [m/s, rad/s] and acceleration bound ``ā`` [m/s², rad/s²] of the
    module docstring; ``u_peak`` (6) the largest recorded |command| per axis."""
    W = plat.U_bar + alpha * plat.D_bar
    if u_peak is not None:
        W = np.maximum(W, np.asarray(u_peak, float))
    M = np.diag(nominal_model(plat).mass_matrix)
    v = np.full(6, math.inf)
    damp = np.zeros(6)
    if plat.hydro is not None:
        lin, quad = np.asarray(plat.hydro.linear_damping, float), np.asarray(plat.hydro.quadratic_damping, float)
        for j in range(6):
            if quad[j] > 0:
                v[j] = (-lin[j] + math.sqrt(lin[j] ** 2 + 4 * quad[j] * W[j])) / (2 * quad[j])
            elif lin[j] > 0:
                v[j] = W[j] / lin[j]
            if math.isfinite(v[j]):
                damp[j] = lin[j] * v[j] + quad[j] * v[j] ** 2
    return v, (W + damp) / M


def dim_bounds(plat: Platform, alpha: float, dims: list[str], u_peak: np.ndarray | None = None
               ) -> dict[str, tuple[float, float]]:
    """``{dim: (v̄, ā)}`` for the pose dimensions ``dims`` (positions: norm over the force axes)."""
    v, a = motion_bounds(plat, alpha, u_peak)
    fa = list(plat.force_axes)
    out = {}
    for d in dims:
        if d in ANGLE_AXIS:
            j = ANGLE_AXIS[d]
            out[d] = (float(v[j]), float(a[j]))
        else:
            out[d] = (float(np.sqrt(np.sum(v[fa] ** 2))), float(np.sqrt(np.sum(a[fa] ** 2))))
    return out


def excursion(g: float, v_bar: float, a_bar: float) -> float:
    """``e(g) = min(v̄ g/2, ā g²/8)``: how far the pose can leave the chord over an unobserved ``g`` [s]."""
    return min(v_bar * g / 2.0, a_bar * g * g / 8.0)


def admissible_gap(margin: float, v_bar: float, a_bar: float) -> float:
    """The longest ``g`` with ``e(g) ≤ margin`` (0 for a non-positive margin)."""
    if not margin > 0:
        return 0.0
    g_a = math.sqrt(8.0 * margin / a_bar) if a_bar > 0 else math.inf
    g_v = 2.0 * margin / v_bar if v_bar > 0 else math.inf
    return max(g_a, g_v)


# --- a still pre-roll --------------------------------------------------------------------------------------


def still_at_start(t: np.ndarray, pose: np.ndarray, plan_t: np.ndarray, plan_pose: np.ndarray,
                   dims: list[str]) -> dict[str, Any] | None:
    """How long the recorded robot stays at the plan's start pose from the first pose sample on, against how
    long the plan stays there (module docstring, "A still pre-roll"); None if the first sample is not there.

    ``t``, ``pose`` (n, 7: position, quaternion): the recorded pose on the mission clock; ``plan_t``,
    ``plan_pose`` (k, 6: x y z roll pitch yaw): the plan's knots; ``dims``: the mission's pose dimensions.
    Returns ``still_s`` (when the robot first leaves the start pose, seconds after the first pose sample; the
    recording's length if it never does), ``plan_still_s`` (when the plan leaves it), ``left`` (whether the
    robot left), ``suggested_start_s`` (``still_s − plan_still_s``) and the tolerances."""
    from spaceval.models.quaternion import quat_to_euler

    t = np.asarray(t, float)
    pos = [i for i, d in enumerate(("x", "y", "z")) if d in dims]
    ang = [i for i, d in enumerate(("roll", "pitch", "yaw")) if d in dims]
    start = np.asarray(plan_pose[0], float)

    def at_start(p: np.ndarray, rpy: np.ndarray) -> np.ndarray:
        ok = np.linalg.norm(p[:, pos] - start[pos], axis=1) <= STILL_POSITION_M if pos else np.ones(len(p), bool)
        for i in ang:
            ok &= np.abs(wrap_angle(rpy[:, i] - start[3 + i])) <= STILL_ANGLE_RAD
        return ok

    rpy = np.asarray(quat_to_euler(np.asarray(pose[:, 3:7], float)), float).reshape(-1, 3)
    here = at_start(np.asarray(pose[:, 0:3], float), rpy)
    if not here.size or not here[0] or t.size < 2:
        return None
    off = np.flatnonzero(~here)
    left = bool(off.size)
    still = float(t[off[0]] - t[0]) if left else float(t[-1] - t[0])
    # the plan, linear between its knots (angles the short way), on a 10 ms grid
    tg = np.arange(float(plan_t[0]), float(plan_t[-1]) + 5e-3, 0.01)
    pp = np.column_stack([np.interp(tg, plan_t, plan_pose[:, i]) for i in range(3)])
    pa = np.column_stack([np.interp(tg, plan_t, np.unwrap(plan_pose[:, 3 + i])) for i in range(3)])
    plan_here = at_start(pp, pa)
    plan_off = np.flatnonzero(~plan_here)
    plan_still = float(tg[plan_off[0]] - plan_t[0]) if plan_off.size else math.inf
    return {"still_s": still, "left": left, "plan_still_s": plan_still,
            "suggested_start_s": still - plan_still if math.isfinite(plan_still) else None,
            "position_tolerance_m": STILL_POSITION_M, "angle_tolerance_rad": STILL_ANGLE_RAD,
            "hint_threshold_s": STILL_HINT_S}


def still_hint(info: dict[str, Any] | None) -> str | None:
    """The hint of :func:`still_at_start`'s result, or None when the robot did not wait noticeably longer than
    the plan (less than :data:`STILL_HINT_S`)."""
    if info is None or info["suggested_start_s"] is None or info["suggested_start_s"] < STILL_HINT_S:
        return None
    s, w = info["suggested_start_s"], info["still_s"]
    if not info["left"]:
        return (f"the robot stays at the plan's start pose for the whole recording ({w:.1f} s), while the plan "
                f"leaves it after {info['plan_still_s']:.1f} s: did the mission start?")
    return (f"the robot is still at the start for the first {w:.1f} s of the recording, {s:.1f} s longer than the "
            f"plan stays there: pass --start {s:.1f} if the mission started then (without --start or "
            f"--start-topic the first pose sample is taken as the start)")


# --- plausibility and coverage ----------------------------------------------------------------------------


def plausibility(plat: Platform, alpha: float, span_s: float) -> Plausibility:
    """The limits a recorded sample of ``plat`` must keep (docs/judge.md, "Plausibility and coverage"): the speed
    and rate bounds ``v̄`` of :func:`motion_bounds` (without the recorded commands: a wild command must not widen
    them) times :data:`PLAUSIBLE_FACTOR` — where damping does not bound the speed (``v̄ = ∞``), the speed
    reached at ``ā`` over the recording's ``span_s`` — and commands up to :data:`PLAUSIBLE_WRENCH_FACTOR` times
    the largest force (torque) that can act on any axis."""
    v, a = motion_bounds(plat, alpha)
    v = np.minimum(v, a * max(span_s, 1.0))
    fa, ta = [j for j in range(3)], [j for j in range(3, 6)]
    speed = PLAUSIBLE_FACTOR * float(np.sqrt(np.sum(v[fa] ** 2)))
    rate = PLAUSIBLE_FACTOR * float(np.max(v[ta]))
    W = plat.U_bar + alpha * plat.D_bar
    wr = np.r_[np.full(3, float(np.max(W[fa]))), np.full(3, float(np.max(W[ta])))] * PLAUSIBLE_WRENCH_FACTOR
    return Plausibility(speed=speed, rate=rate, wrench=wr)


def stream_coverage(c: Conditioned, t_f: float, plat: Platform, alpha: float) -> dict[str, Any]:
    """Whether the measurements and commands cover the mission (docs/judge.md): ``dropouts`` (stretches of
    ``[0, t_f]`` without a measurement or a command longer than the role's threshold
    ``min(DROPOUT_PERIODS × median period, DROPOUT_MAX_S)``), ``single_wrench`` (one command in the whole
    recording), ``motion_fit`` (the recorded wrench against the recorded motion, per axis:
    :func:`~spaceval.validation.consistency.motion_fit`), ``unexplained_wrench`` (its findings: the axes the
    commands do not explain) and ``wrench_reason`` (the sentence)."""
    out: dict[str, Any] = {"dropouts": [], "thresholds_s": {}, "single_wrench": False, "unexplained_wrench": [],
                           "wrench_reason": None}
    meas = "measurement" if "measurement" in c.t else "pose"
    for role in (meas, "wrench"):
        per = c.period_s[role]
        thr = min(DROPOUT_PERIODS * per, DROPOUT_MAX_S[role]) if math.isfinite(per) else DROPOUT_MAX_S[role]
        out["thresholds_s"][role] = thr
        out["dropouts"] += [{**d.as_dict(), "threshold_s": thr} for d in dropouts(c, role, t_f, thr)]
    tc, uc = c.t["wrench"], c.values["wrench"]
    if tc.size < 2:
        out["single_wrench"] = True
        out["wrench_reason"] = (f"the wrench topic holds a single command (at t = {tc[0]:.3f} s): the commands that "
                                "drove the robot are not recorded, so the disturbance estimate means nothing")
        return out
    tp, xp = mission_window(c.t["pose"], c.values["pose"], t_f)
    if tp.size < 3:
        return out
    x = np.column_stack([xp[:, 0:7], twist_from_poses(tp, xp)])
    out["motion_fit"] = fit = motion_fit(tp, x, tc, uc, plat, alpha)
    out["unexplained_wrench"] = fit["findings"]
    out["wrench_reason"] = motion_reason(fit["findings"])
    return out


# --- the judge ------------------------------------------------------------------------------------------------


def mission_window(t: np.ndarray, x: np.ndarray, t_f: float) -> tuple[np.ndarray, np.ndarray]:
    """Samples ``x`` (n, 7+) at ``t`` over ``[0, first sample ≥ t_f]``, with a sample at exactly 0 (interpolated
    between its neighbours if the recording has none there: linearly, the attitude by slerp)."""
    i_end = int(np.searchsorted(t, t_f - 1e-9, side="left"))
    i_end = min(i_end, t.size - 1)
    i0 = int(np.searchsorted(t, -1e-9, side="left"))
    tt, xx = t[i0:i_end + 1], x[i0:i_end + 1]
    if tt.size and abs(tt[0]) > 1e-9 and i0 > 0:
        a, b = t[i0 - 1], t[i0]
        s = (0.0 - a) / (b - a)
        x0 = (1 - s) * x[i0 - 1] + s * x[i0]
        x0[3:7] = quat_slerp(x[i0 - 1, 3:7], x[i0, 3:7], s)[0]
        tt, xx = np.r_[0.0, tt], np.vstack([x0, xx])
    return tt, xx


def _inconclusive(metrics: dict[str, Any], code: str, reason: str) -> None:
    """Make ``metrics``' verdict INCONCLUSIVE with ``code`` (an ``inconclusive_…`` reason code) and ``reason``."""
    metrics["verdict"], metrics["reason_code"], metrics["reason"] = "INCONCLUSIVE", code, reason


def _outside_only_without_commands(est: Stream, coverage: dict[str, Any], robot: Platform, alpha: float,
                                   first_exceedance_s: float | None) -> dict[str, Any] | None:
    """The wrench dropout (:func:`stream_coverage`) in which the verdict's d̂ (``est``) first left α*·D, if it left
    it only during wrench dropouts or within :data:`HELD_SETTLE_S` after one (the verdict's own check,
    :func:`disturbance_check`, on the other samples); None if it also left with commands flowing (or never)."""
    ds = [d for d in coverage["dropouts"] if d["role"] == "wrench"]
    if not ds or first_exceedance_s is None:
        return None
    held = np.zeros(est.t.size, bool)
    for d in ds:
        held |= (est.t >= d["start_s"]) & (est.t <= d["end_s"] + HELD_SETTLE_S)
    if not disturbance_check(est.t[~held], est["d_hat"][~held], robot.D_bar, alpha).within_bounds:
        return None
    return min((d for d in ds if d["start_s"] <= first_exceedance_s), key=lambda d: first_exceedance_s - d["start_s"])


def replay_ekf(c: Conditioned, space: Platform, tested: Platform, alpha: float, opts: JudgeOptions
               ) -> dict[str, Stream]:
    """The dual EKF on the recorded measurements: ``{"estimate/space": …, "estimate/underwater": …}``."""
    from spaceval.validation.scenario import dual_ekf, ekf_settings

    role = "measurement" if "measurement" in c.t else "pose"
    t = c.t[role]
    pose = c.values[role]
    tw = c.twist if role == "measurement" and c.twist is not None else None
    if tw is None:
        tw = twist_from_poses(t, pose, opts.velocity_window_s, opts.lowpass_tau_s)
    u = held(c.t["wrench"], c.values["wrench"], t, strict=True)
    x = np.column_stack([pose, tw])
    if "space_wrench" in c.t:
        us = held(c.t["space_wrench"], c.values["space_wrench"], t, strict=True)
    elif tested.name == space.name:
        us = u  # the space platform itself: its applied wrench is the spacecraft wrench
    # the models the simulated runs estimate with (validation.scenario): M_sp with its orbit's CW terms
    space_model = nominal_model(space, orbital=True)
    fe = FeedbackEquivalence(space_model, nominal_model(tested, orbital=True))
    if "space_wrench" not in c.t and tested.name != space.name:
        c0 = np.asarray(fe(x, np.zeros((t.size, 6))))
        us = np.linalg.solve(fe.T, (u - c0).T).T
    es = ekf_settings(judge_plant_config(tested, alpha, opts), opts.compiled)
    dual = dual_ekf(space_model, nominal_model(tested, orbital=True), tested, es, alpha)
    out = {}
    rec = {name: {"d_hat": [], "d_cov_diag": [], "nis": [], "x": [], "P_diag": []} for name in ("space", "underwater")}
    tc, uc = c.t["wrench"], c.values["wrench"]

    def space_of(u_seg: np.ndarray, tt: float, x_prev: np.ndarray) -> np.ndarray:
        if "space_wrench" in c.t:
            return held(c.t["space_wrench"], c.values["space_wrench"], np.array([tt]), strict=True)[0]
        if tested.name == space.name:
            return u_seg
        return np.linalg.solve(fe.T, u_seg - np.asarray(fe(x_prev, np.zeros(6))).reshape(6))

    for i in range(t.size):
        if i > 0:
            # an interval holding two or more command changes (a measurement gap): predict through each
            # command's own stretch, so the filter sees the wrench that acted there
            a, b = np.searchsorted(tc, [t[i - 1], t[i]], side="left")
            if b - a >= 2:
                for k in range(a + 1, b):
                    dt = float(tc[k] - max(tc[k - 1], t[i - 1])) if k > a + 1 else float(tc[k] - t[i - 1])
                    u_k = uc[k - 1]
                    dual.predict(dt, space_of(u_k, float(tc[k]), x[i - 1]), u_k, pose[i, 3:7], pose[i, 0:3])
        e = dual.update(float(t[i]), tw[i], us[i], u[i], pose[i, 3:7], pose[i, 0:3])
        for name, est in (("space", e.space), ("underwater", e.underwater)):
            r = rec[name]
            r["d_hat"].append(est.d_hat)
            r["d_cov_diag"].append(np.diag(est.d_cov))
            r["nis"].append(est.nis)
            r["x"].append(est.x)
            r["P_diag"].append(np.diag(est.P))
    rate = 1.0 / c.period_s[role] if c.period_s[role] > 0 else math.nan
    for name, r in rec.items():
        data = {k: np.asarray(v, float) for k, v in r.items()}
        data["u_in"] = us if name == "space" else u
        out[f"estimate/{name}"] = Stream(t.copy(), data, rate)
    return out


def recorded_log(c: Conditioned, estimates: dict[str, Stream], t_f: float, meta: dict[str, Any]) -> RunLog:
    """A :class:`RunLog` of the mission window built from the recording (plant = the recorded pose, control =
    the recorded commands, estimates = the replayed EKF), for the simulated run's metric and figure code."""
    tp, xp = mission_window(c.t["pose"], c.values["pose"], t_f)
    t_end = float(tp[-1])
    x13 = np.column_stack([xp, np.zeros((tp.size, 6))])
    plant = Stream(tp, {"x_true": x13, "x_meas": x13, "t_meas": tp.copy()}, 1.0 / c.period_s["pose"])
    tc, uc = c.t["wrench"], c.values["wrench"]
    keep = (tc >= -1e-9) & (tc <= t_end + 1e-9)
    tc, uc = tc[keep], uc[keep]
    k = np.clip(np.searchsorted(c.t["pose"], tc, side="right") - 1, 0, c.t["pose"].size - 1)
    xc = np.column_stack([c.values["pose"][k], np.zeros((tc.size, 6))])
    us = held(c.t["space_wrench"], c.values["space_wrench"], tc + 1e-12, strict=True) if "space_wrench" in c.t else uc
    control = Stream(tc, {"x_meas": xc, "u": uc, "u_space": us, "solve_time_s": np.full(tc.size, math.nan),
                          "fallback": np.zeros(tc.size, bool), "iterations": np.full(tc.size, -1, np.int64),
                          "status": np.array([""] * tc.size)}, 1.0 / c.period_s["wrench"])
    streams = {"plant": plant, "control": control}
    for name, s in estimates.items():
        m = (s.t >= -1e-9) & (s.t <= t_end + 1e-9)
        streams[name] = Stream(s.t[m], {k: v[m] for k, v in s.data.items()}, s.rate_hz)
    return RunLog(meta, streams)


@dataclass
class Judgement:
    """A judged recording: ``summary`` (``summary.json``: validate's keys, plus ``recording`` and ``judged``) and
    what the report draws (the recording as a :class:`RunLog` of the mission window, the plan, the platform,
    the deviation series, which run ``role`` — underwater or space — and the plan's knot times)."""

    summary: dict[str, Any]
    log: RunLog
    plan: PlanDir
    platform: Platform
    deviation: Any
    role: str
    plan_t: np.ndarray
    figures: bool = True
    scenario: Any = None  # the Scenario judged (spaceval.validation.scenario)
    verdict: Any = None  # its Verdict (before the gap rule; summary[role]["verdict"] is final)


def tested_platform(mission: Mission, platform: str | None = None) -> Platform:
    """The robot a recording is judged as: the mission's underwater platform by default; ``platform`` (a shipped
    name or a file) must be one of the mission's two, as their files are now (a recording of another robot has no
    plan to be judged against: map the plan for it first)."""
    if platform is None:
        return mission.underwater
    p = load_platform(platform)
    for role in ("underwater", "space"):
        m = mission.platform(role)
        if p.identity.name == m.identity.name and p.identity.sha256 == m.identity.sha256:
            return m
    raise SpacevalError(f"platform '{p.name}' ({p.file}) is neither the mission's underwater platform "
                        f"'{mission.underwater.name}' ({mission.underwater.file}) nor its space platform "
                        f"'{mission.space.name}' ({mission.space.file}) as their files are now", where="--platform")


def recording_inputs(mission: Mission, pd: PlanDir, rec: Recording, phi: Any, alpha: float
                     ) -> tuple[dict[str, Any], dict[str, Any]]:
    """The ``inputs`` and ``claim`` blocks of a judged recording's summary, with validate's keys
    (:meth:`~spaceval.validation.pipeline.ValidationResult.inputs`): what a simulated run sets (the disturbance
    scale, the seed, the calibration, the current, the controllers) is None, the pool's; ``recording`` names the
    file and ``formula_judged`` the formula evaluated (φ_uw, or φ for the space platform)."""
    from spaceval.spec.printer import to_text
    from spaceval.validation.pipeline import claim_of, mission_inputs

    ts = (pd.mapping or {}).get("time_scale")
    inputs = {
        **mission_inputs(mission, float(ts) if ts else None),
        "disturbance_scale": None, "seed": None, "calibrated": None, "calibration_tol": None, "current": None,
        "controllers": None, "recording": rec.file, "formula_judged": to_text(phi),
    }
    claim = claim_of(mission, alpha)
    return inputs, claim


def judge_recording(rec: Recording, plan_dir: str | Path | PlanDir, opts: JudgeOptions | None = None,
                    mission_file: str | None = None) -> Judgement:
    """Judge ``rec`` against the plan in ``plan_dir`` (module docstring); no files are written
    (:func:`spaceval.report.recorded.write_judgement` writes them)."""
    from spaceval.models.quaternion import rotate
    from spaceval.validation.judge import judge
    from spaceval.validation.scenario import Knots, Scenario, ekf_settings

    t0 = time.perf_counter()
    opts = opts or JudgeOptions()
    pd = plan_dir if isinstance(plan_dir, PlanDir) else load_plan_dir(plan_dir, mission_file)
    mission, plan = pd.mission, pd.plan
    sp = mission.space
    tested = tested_platform(mission, opts.platform)
    alpha, rho_plan = float(plan.alpha), float(plan.rho)
    # the space platform (ATMOS on its floor) flies the space plan against φ_sp and α*·D_sp; any other the
    # underwater plan against φ_uw and α*·D_uw
    run = "space" if tested is sp else "underwater"
    if run == "space":
        phi, plan_t, t_f = mission.spec, np.asarray(plan.t, float), float(plan.t[-1])
    else:
        pd.require_mapping()
        phi = scale_intervals(mission.spec, float(pd.mapping["time_scale"]))
        plan_t, t_f = pd.t, pd.t_f
    c = condition(rec, t_f, opts.condition)
    check_plausible(c, plausibility(tested, alpha, float(c.t["pose"][-1] - c.t["pose"][0])))
    start_note = next((n for n in c.notes if n.startswith("mission start")), "mission start")
    log.info("recording %s: %d pose samples; %s; mission window [0, %.3f] s", Path(rec.file).name, c.t["pose"].size,
             start_note, t_f)
    role = "measurement" if "measurement" in c.t else "pose"
    log.info("replaying the dual EKF on %d measurements", c.t[role].size)
    est = replay_ekf(c, sp, tested, alpha, opts)
    meta = {"plant": f"recording {Path(rec.file).name}", "seed": None, "realtime_factor": None,
            "wall_time_s": None, "platform": tested.name}
    run_log = recorded_log(c, est, t_f, meta)
    plan_pose = plan.pose()
    if run == "space":
        knots = Knots.from_plan(plan)
    else:
        st = pd.states
        knots = Knots(pd.t, st[:, 0:3], np.asarray(rotate(st[:, 3:7], st[:, 7:10])), st[:, 3:7], st[:, 10:13])
    cfg = judge_plant_config(tested, alpha, opts)
    scenario = Scenario(role=run, mission=mission, platform=tested, space_platform=sp, plant=cfg, knots=knots,
                        formula=phi, plan_t=plan_t, plan_pose=plan_pose, alpha=alpha, plan_rho=rho_plan,
                        ekf=ekf_settings(cfg, opts.compiled), preroll_s=0.0)
    log.info("judging the %s run: δ, ρ of %s, d̂ against α*·D", run, "φ_uw" if run == "underwater" else "φ")
    verdict = judge(scenario, run_log)
    metrics, dev = verdict.as_dict(), verdict.deviation
    metrics["solver"] = None
    metrics["plant"] = tested.name
    metrics["plant_config"] = None
    metrics["controller"] = None  # a recording: the controller that flew is the robot's stack, not ours
    metrics["platforms"] = {"robot": tested.identity.as_dict(), "space_model": sp.identity.as_dict()}

    # gaps: can the verdict be trusted?
    dims = sorted({d for r in regions_used(phi) for d in mission.regions[r].dims}, key=POSE_DIMS.index)
    u_peak = np.abs(c.values["wrench"]).max(axis=0)
    bounds = dim_bounds(tested, alpha, dims, u_peak)
    g = c.longest_s["pose"]
    exc = {d: excursion(g, *bounds[d]) for d in dims}
    worst = max(exc, key=exc.get)
    rho_exec = float(metrics["robustness"])
    g_star = min(admissible_gap(rho_exec, *bounds[d]) for d in dims)
    conclusive = exc[worst] < rho_exec
    gap_info = {"longest_pose_interval_s": g, "hidden_excursion": exc, "hidden_excursion_max": exc[worst],
                "hidden_excursion_dim": worst, "admissible_gap_s": g_star,
                "motion_bounds": {d: {"v_bar": bounds[d][0], "a_bar": bounds[d][1]} for d in dims},
                "conclusive": bool(conclusive or metrics["verdict"] == "FAIL")}
    metrics["gaps"] = gap_info
    if not math.isfinite(rho_exec) and metrics["disturbance_within_bounds"]:
        # a time window of φ holds no pose sample: nothing was observed there, so nothing is decided
        gap_info["conclusive"] = False
        _inconclusive(metrics, "inconclusive_window",
                      "a time window of φ holds no pose sample (ρ = -inf): the recording does not show it")
    elif metrics["verdict"] == "PASS" and not conclusive:
        _inconclusive(metrics, "inconclusive_gap", (
            f"the pose was not seen for {g:.3f} s (longest interval between samples); in that time "
            f"the robot can leave the observed path by up to {exc[worst]:.3g} "
            f"{'rad' if worst in ANGLE_AXIS else 'm'} ({worst}), which is not below the executed "
            f"robustness ρ = {rho_exec:.3g}: a violation could hide in the gap (gaps up to "
            f"{g_star:.3f} s are admissible)"))
    metrics["coverage"] = coverage = stream_coverage(c, t_f, tested, alpha)
    e_run = est[f"estimate/{scenario.estimator}"]  # the filter whose d̂ the verdict checked, over the mission
    coverage["nis"] = nis_check = nis_consistency(e_run.data["nis"][(e_run.t >= 0.0) & (e_run.t <= t_f)])
    if coverage["unexplained_wrench"] or coverage["single_wrench"]:
        # the commands do not say what drove the robot: d̂ means nothing, only a violation seen stays a FAIL
        if not rho_exec < 0:
            _inconclusive(metrics, "inconclusive_wrench", coverage["wrench_reason"])
    elif (metrics["verdict"] == "FAIL" and rho_exec > 0
          and (d_w := _outside_only_without_commands(run_log.streams[f"estimate/{scenario.estimator}"], coverage,
                                                     tested, alpha, metrics["first_exceedance_s"])) is not None):
        # φ held and d̂ left α*·D only while no commands came (and shortly after): the filter ran on the last
        # command held, so its d̂ took up whatever the robot was really commanded (an RC radio, a lost link) — not a
        # disturbance seen. An exceedance with commands flowing keeps the FAIL.
        _inconclusive(metrics, "inconclusive_wrench", (
            f"the estimated disturbance left α*·D on {metrics['first_exceedance_axis']} at t = "
            f"{metrics['first_exceedance_s']:.3f} s, after the wrench commands stopped at t = "
            f"{d_w['start_s']:.3f} s (none until {d_w['end_s']:.3f} s), and nowhere else: the "
            "estimate ran on the last command held, so it does not show the disturbance; φ held "
            f"(ρ = {rho_exec:.3g})"))
    elif metrics["verdict"] == "PASS" and coverage["dropouts"]:
        d0 = max(coverage["dropouts"], key=lambda x: x["length_s"])
        code = "inconclusive_wrench" if d0["role"] == "wrench" else "inconclusive_measurements"
        what = "wrench command" if d0["role"] == "wrench" else "measurement for the EKF"
        _inconclusive(metrics, code, (
            f"no {what} from t = {d0['start_s']:.3f} s to {d0['end_s']:.3f} s "
            f"({d0['length_s']:.3f} s, more than the {d0['threshold_s']:.3f} s dropout threshold): "
            "the disturbance estimate is not checked there, so it is not known to stay inside α*·D"))
    elif metrics["verdict"] == "PASS" and not nis_check["consistent"]:
        _inconclusive(metrics, "inconclusive_estimator", (
            f"the EKF's innovations do not fit its model: their mean NIS over the mission is "
            f"{nis_check['mean']:.3g}, more than {nis_check['far']:g}× the {nis_check['quantile']:g} "
            f"band {nis_check['band']:.3g} of χ²({nis_check['dof']}) — the recorded wrench or the "
            "measurement noise is not what the filter assumes (--pose-noise sets the latter), so d̂ "
            "is not an estimate of the disturbance"))
    metrics["recording"] = c.report()
    # a still pre-roll counted as mission time (only when the start is the first pose sample)
    hints: list[str] = []
    still = None
    if opts.condition.start_s is None and rec.start_ns is None:
        still = still_at_start(c.t["pose"], c.values["pose"], plan_t, plan_pose, list(mission.dims))
        hint = still_hint(still)
        if hint is not None:
            hints.append(hint)
    metrics["recording"]["still_at_start"] = still

    ms = pd.mapping or {}
    figure = f"{run}.png"
    inputs, claim = recording_inputs(mission, pd, rec, phi, alpha)
    summary: dict[str, Any] = {
        "mission": mission.name, "mission_file": str(Path(mission.file).resolve()), "alpha": alpha,
        "rho": rho_plan, "t_f_space": ms.get("t_f_space", float(plan.t[-1])), "t_f_underwater": ms.get("t_f_underwater"),
        "speedup": ms.get("speedup"), "disturbance_scale": None, "seed": None, "preroll_s": None,
        "plan_certified": pd.plan_summary.get("certified"), "mapping_certified": ms.get("certified"),
        "plan_rotation": getattr(plan, "extra", {}).get("rotation"), "plan_source": str(pd.path / "plan.npz"),
        "integrity": pd.integrity,
        "platforms": {role: mission.platform(role).identity.as_dict() for role in ("underwater", "space")},
        "inputs": inputs, "claim": claim,
        "underwater": metrics if run == "underwater" else None, "space": metrics if run == "space" else None,
        "current_search": None,  # the water current is the pool's, not searched
        "recording": metrics["recording"], "hints": hints, "wall_time_s": None,
        "files": ["summary.json"] + ([figure, "index.html"] if opts.figures else []),
        "judged": {"recording": rec.file, "format": rec.format, "plan_dir": str(pd.path), "platform": tested.name,
                   "platform_id": tested.identity.as_dict(),
                   "run": run,
                   "pose_noise": {"position_std_m": cfg.sensor.position_std_m,
                                  "attitude_std_rad": cfg.sensor.attitude_std_rad,
                                  "given": opts.pose_noise is not None}},
    }
    summary["wall_time_s"] = time.perf_counter() - t0
    return Judgement(summary, run_log, pd, tested, dev, run, plan_t, opts.figures, scenario, verdict)
