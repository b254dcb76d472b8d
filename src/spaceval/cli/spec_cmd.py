"""``spaceval spec check`` and ``spaceval spec robustness``."""

from __future__ import annotations

import argparse
import math

from spaceval.cli.args import real
from spaceval.cli.output import QUIET_RESULT_HELP, print_json
from spaceval.errors import SpacevalError
from spaceval.mission import Mission, load_mission
from spaceval.spec.formula import Formula, dims_used, horizon, regions_used, scale_intervals
from spaceval.spec.printer import num, to_text
from spaceval.spec.robustness import BOUNDARY, SATISFIED, Evaluator, Signal, assess


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("spec", help="check a mission's STL specification or evaluate a trajectory against it",
                       description="Work with a mission's Signal Temporal Logic specification: `spec check` "
                                   "parses and validates a mission and prints its full specification; `spec "
                                   "robustness` evaluates a trajectory or a recorded run against it (φ_uw with "
                                   "--plan). docs/stl.md.")
    ssub = p.add_subparsers(dest="spec_command", metavar="SUBCOMMAND")
    ssub.required = True

    c = ssub.add_parser("check", help="parse and validate a mission; print the formula, horizon and regions",
                        description="Parse and validate MISSION; print the normalised full specification "
                                    "(initial region, task, final region, obstacles), its horizon and regions.")
    c.add_argument("mission", metavar="MISSION", help="mission YAML file")
    c.add_argument("--json", action="store_true", help="print JSON (keys: formula, horizon, regions, ...)")
    c.set_defaults(func=cmd_check)
    c.add_argument("--quiet", action="store_true", help=QUIET_RESULT_HELP)
    c.set_defaults(silent_result=True)

    r = ssub.add_parser("robustness", help="robustness ρ of a trajectory CSV against the mission's specification",
                        description="Evaluate the spatial robustness ρ (paper eq. 2) of a trajectory against "
                                    "the mission's full specification at its first sample (or at --at T), with "
                                    "the sub-formula that decides the value. The trajectory is a recording: "
                                    "linear between samples, and every window also sees its two ends, so "
                                    "point intervals such as F[t_f,t_f] work on uneven logs (docs/stl.md). "
                                    "It may give the attitude as quaternions (qw, qx, qy, qz: the CSV of "
                                    "`spaceval export` and the CSV logs `spaceval judge` reads), and "
                                    "--plan DIR evaluates the underwater formula φ_uw of DIR's mapping. "
                                    "ρ > 0: satisfied, ρ < 0: violated, ρ = 0: boundary (undecided).")
    r.add_argument("mission", metavar="MISSION", help="mission YAML file")
    r.add_argument("--trajectory", "-t", required=True, metavar="FILE.csv",
                   help="CSV with a 't' column [s] and one column per state dimension; roll/pitch/yaw may be "
                        "given as the attitude qw, qx, qy, qz instead; rows whose used cells are all empty are "
                        "skipped (multi-rate logs)")
    r.add_argument("--task-only", action="store_true",
                   help="evaluate the task formula alone, without the initial/final/obstacle terms")
    r.add_argument("--at", metavar="T", default=None,
                   help="evaluation time on the trajectory's clock (its 't' column, e.g. Unix-epoch seconds) "
                        "[s]; default: the first sample. For a recorded pool test: the mission start")
    uw = r.add_mutually_exclusive_group()
    uw.add_argument("--plan", metavar="DIR",
                    help="evaluate the underwater formula φ_uw: the specification with every time interval "
                         "multiplied by the time scale of DIR/mapping.json (DIR written by `spaceval plan` + "
                         "`spaceval map`, or by `spaceval validate`: its plan/), as `spaceval judge` does")
    uw.add_argument("--time-scale", type=real(0.0, 1e6, lo_open=True, name="time scale"), metavar="S",
                    help="evaluate the specification with every time interval multiplied by S (φ_uw of a "
                         "mapping whose time scale is S = Δt_uw/Δt_sp)")
    r.add_argument("--sampled", action="store_true",
                   help="discrete-time semantics on the samples only (as on plan knots) instead of the "
                        "recording's interpolated semantics")
    r.add_argument("--json", action="store_true",
                   help="print JSON (keys: rho, satisfaction, satisfied, at, semantics, critical, time_scale, ...)")
    r.set_defaults(func=cmd_robustness)
    r.add_argument("--quiet", action="store_true", help=QUIET_RESULT_HELP)
    r.set_defaults(silent_result=True)


def _region_rows(m: Mission) -> list[dict]:
    used = set(regions_used(m.spec))
    rows = []
    for r in m.regions.values():
        rows.append({"name": r.name, "dims": list(r.dims), "center": list(r.center), "widths": list(r.widths),
                     "label": r.label, "color": r.color, "used": r.name in used,
                     "attitude": [to_text(a) for a in r.attitude]})
    return rows


def cmd_check(args: argparse.Namespace) -> int:
    m = load_mission(args.mission)  # fields, platforms (name, kind), colours, sizes
    from spaceval.geometry import input_polytope
    from spaceval.planning.planner import check_geometry
    from spaceval.validation.pipeline import check_controllers, check_plants

    try:  # what `plan` would refuse before solving: workspace bounds, start/end regions inside it
        check_geometry(m)
    except SpacevalError as exc:
        raise SpacevalError(exc.message, where=exc.where or m.file) from None
    # what `validate` would refuse for a platform or controller reason: a robot without a truth plant or whose
    # thrusters do not span its wrench axes, a controller entry that does not resolve
    try:
        check_plants(m)
        input_polytope(m.underwater)
    except SpacevalError as exc:
        raise SpacevalError(exc.message, where=m.file) from None
    controllers = check_controllers(m)
    spec = m.spec
    out = {
        "mission": m.name,
        "formula": to_text(spec),
        "task": to_text(m.formula),
        "horizon": horizon(spec),
        "t_f": m.horizon,
        "dt": m.dt,
        "knots": m.n_knots,
        "dimensions": list(m.dims),
        "regions": _region_rows(m),
        "workspace": {k: list(v) for k, v in m.workspace.items()},
        "platforms": {role: m.platform(role).identity.as_dict() for role in ("space", "underwater")},
        "controllers": controllers,
        "current": m.current.as_dict(),
    }
    if args.json:
        print_json(out)
        return 0
    print(f"mission   {m.name}  ({m.file})")
    print(f"formula   {out['formula']}")
    print(f"horizon   {num(out['horizon'])} s   (t_f = {num(m.horizon)} s, {m.n_knots} knots every {num(m.dt)} s)")
    for role in ("space", "underwater"):
        ident = m.platform(role).identity
        print(f"platform  {role}: {ident.name} ({ident.file}, sha256 {ident.sha256[:12]}…)")
    for role, c in controllers.items():
        params = ", ".join(f"{k}={v}" for k, v in (c["params"] or {}).items())
        print(f"control   {role}: {c['entry']}" + (f" ({params})" if params else "")
              + (f"  [{c['file']}]" if c["entry"] != "nmpc" else ""))
    cur = m.current
    heading = f"{num(float(cur.heading))}°" if cur.mode == "fixed" else cur.mode
    print(f"current   heading {heading}, variation {num(cur.variation)}, periods {num(cur.periods_s[0])}–"
          f"{num(cur.periods_s[1])} s (its strength follows --disturbance-scale)")
    if m.workspace:
        print("workspace " + ", ".join(f"{k} ∈ [{num(a)}, {num(b)}]" for k, (a, b) in m.workspace.items()))
    print("regions")
    for row in out["regions"]:
        dims = ",".join(row["dims"])
        c = ", ".join(f"{v:.4g}" for v in row["center"])
        w = ", ".join(f"{v:.4g}" for v in row["widths"])
        flag = "" if row["used"] else "   (not used by the specification)"
        att = "".join(f"  and {a}" for a in row["attitude"])
        print(f"  {row['name']:<6} [{dims}]  center ({c})  widths ({w}){att}{flag}")
    return 0


def underwater_scale(m: Mission, plan_dir: str) -> tuple[float, str, object]:
    """(time scale, mapping.json path, the plan directory) of ``--plan DIR``: φ_uw = scale(φ, time scale)."""
    from spaceval.validation.recorded import load_plan_dir

    pd = load_plan_dir(plan_dir, m.file)  # checks that the plan is this mission's (and its platforms unchanged)
    pd.require_mapping()
    f = str(pd.path / "mapping.json")
    ts = pd.mapping.get("time_scale")
    if isinstance(ts, bool) or not isinstance(ts, (int, float)) or not (math.isfinite(ts) and ts > 0):
        raise SpacevalError(f"field time_scale: expected a positive number, got {ts!r}", where=f)
    return float(ts), f, pd


def _plan_branch(sig: Signal, derived: list[str], pd: object, offset: float) -> None:
    """Euler angles derived from quaternions put in the plan's branch (as the judge's executed signal has them),
    with the mission starting ``offset`` seconds after the first sample."""
    import numpy as np

    from spaceval.conventions import euler_branch_near
    from spaceval.validation.metrics import interpolate_plan

    if not derived:
        return
    pose = pd.plan.pose()  # type: ignore[attr-defined]
    t = sig.t - sig.t[0] - offset
    ref = np.column_stack([interpolate_plan(pd.t, pose[:, 3 + i], t, True) for i in range(3)])  # type: ignore[attr-defined]
    rpy = euler_branch_near(np.column_stack([sig[d] for d in ("roll", "pitch", "yaw")]), ref)
    for i, d in enumerate(("roll", "pitch", "yaw")):
        sig.values[d] = rpy[:, i]


def evaluate(m: Mission, phi: Formula, path: str, at: str | None = None, sampled: bool = False,
             plan: object = None) -> dict:
    """ρ of ``phi`` on the trajectory file ``path`` (at ``at`` on its clock), with the critical sub-formula.
    ``plan``: a :class:`~spaceval.validation.recorded.PlanDir` whose plan gives the branch of Euler angles
    derived from quaternions (the judge's)."""
    from spaceval.recordings.csvlog import read_trajectory_signal

    dims = sorted({d for r in regions_used(phi) for d in m.regions[r].dims} | set(dims_used(phi)))
    sig, derived = read_trajectory_signal(path, required=dims, interpolate=not sampled)
    offset = None
    if at is not None:
        try:
            offset = Evaluator(sig).point(sig.offset_of(at.strip()))
        except SpacevalError as exc:
            raise SpacevalError(exc.message, where=f"--at {at}") from None
    if plan is not None:
        _plan_branch(sig, derived, plan, offset or 0.0)
    a = assess(phi, sig, m.regions, offset)
    return {**a.as_dict(), "formula": to_text(phi), "samples": len(sig), "duration": float(sig.tau[-1]),
            "derived": derived, "_critical": a.critical, "_signal": sig, "_offset": a.offset}


def cmd_robustness(args: argparse.Namespace) -> int:
    m = load_mission(args.mission)
    phi = m.formula if args.task_only else m.spec
    scale, source, pd = 1.0, None, None
    if args.plan is not None:
        scale, source, pd = underwater_scale(m, args.plan)
    elif args.time_scale is not None:
        scale, source = args.time_scale, "--time-scale"
    if source is not None:
        phi = scale_intervals(phi, scale)  # φ_uw
    res = evaluate(m, phi, args.trajectory, args.at, args.sampled, pd)
    res["underwater"] = source is not None
    res["time_scale"] = scale
    res["time_scale_source"] = source
    crit = res.pop("_critical")
    sig = res.pop("_signal")
    offset = res.pop("_offset")
    hrz = horizon(phi)
    covered = float(sig.tau[-1]) - offset
    if covered < hrz * (1 - 1e-12):
        res["warning"] = (f"the trajectory covers {covered:g} s after the evaluation time, less than the "
                          f"formula's horizon {hrz:g} s: windows past its end are truncated")
    if args.json:
        print_json(res)
        return 0
    verdict = {SATISFIED: "satisfied", BOUNDARY: "BOUNDARY: rho = 0, undecided"}.get(res["satisfaction"],
                                                                                   "VIOLATED")
    print(f"rho        {res['rho']:.6g}   ({verdict})")
    first = "the first sample" if offset == 0 else f"{offset:.15g} s after the first sample"
    print(f"at         t = {res['at']:.15g} s ({first})")
    print(f"decided by {crit.describe()}")
    if source is not None:
        print(f"formula    φ_uw: the {'task' if args.task_only else 'specification'} with its time intervals × "
              f"{scale:.6g} ({source})")
    how = "interpolated between samples" if res["semantics"] == "interpolated" else "at the samples only"
    att = f"; {', '.join(res['derived'])} from the quaternion qw, qx, qy, qz" if res["derived"] else ""
    print(f"trajectory {args.trajectory}: {res['samples']} samples over {res['duration']:g} s, {how}{att}")
    if "warning" in res:
        print(f"warning    {res['warning']}")
    return 0
