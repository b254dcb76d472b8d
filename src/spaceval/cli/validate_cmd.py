"""``spaceval validate MISSION -o DIR``: the whole validation job, with its verdict and report."""

from __future__ import annotations

import argparse

from spaceval.cli.output import TqdmProgress, configure_logging, print_json, print_rows
from spaceval.errors import SpacevalError
from spaceval.mission import load_mission
from spaceval.report.writer import write_outputs
from spaceval.validation.pipeline import ValidateOptions, check_plants, run_validation


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("validate", help="plan, map, fly both robots in simulation, give the verdict and a report",
                       description="Plan the mission (eq. 14), time-scale it for the underwater robot (eq. 15), "
                                   "fly the underwater plant with the feedback-equivalent NMPC and the dual EKF "
                                   "and the space plant with the space NMPC, and decide whether the underwater "
                                   "run is evidence of space operation. Writes DIR/index.html, "
                                   "summary.json, figures, MCAP and NPZ logs.")
    p.add_argument("mission", metavar="MISSION", help="mission YAML file")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--seed", type=int, default=0, help="seed of every random stream (default 0)")
    p.add_argument("--disturbance-scale", type=float, default=0.5, metavar="S",
                   help="the plants' external disturbances peak at S·α*·D (default 0.5)")
    p.add_argument("--no-compile", action="store_true", help="do not compile the NMPC (slower, no C compiler)")
    p.add_argument("--no-space-run", action="store_true", help="skip the space (reference platform) run")
    p.add_argument("--mode", choices=("lexicographic", "weighted"),
                   help="planner objective (default: the mission's, lexicographic unless it says otherwise)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--json", action="store_true", help="print summary.json")
    p.set_defaults(func=cmd_validate)


def cmd_validate(args: argparse.Namespace) -> int:
    if args.disturbance_scale < 0:
        raise SpacevalError(f"--disturbance-scale must be ≥ 0, got {args.disturbance_scale:g}")
    opts = ValidateOptions(seed=args.seed, disturbance_scale=args.disturbance_scale, compiled=not args.no_compile,
                           space_run=not args.no_space_run, planner_mode=args.mode)
    quiet = args.quiet or args.json
    configure_logging(verbose=not quiet)
    mission = load_mission(args.mission)
    check_plants(mission, opts.space_run)
    with TqdmProgress(enabled=not quiet) as progress:
        result = run_validation(mission, opts, progress=progress)
    s = write_outputs(result, args.out)
    if args.json:
        print_json(s)
        return 0
    uw, sp = s["underwater"], s["space"]
    rows = [("", ""), ("VERDICT", f"{uw['verdict']}  (underwater run as evidence of space operation)")]
    if uw["reason"]:
        rows.append(("  why", uw["reason"]))
    rows += [
        ("alpha*", f"{s['alpha']:.4g}"), ("rho (plan)", f"{s['rho']:.4g}"),
        ("underwater", f"δ = {uw['delta']:.3f}, ρ executed = {uw['robustness']:.3f}, disturbances inside α*·D_uw: "
                       f"{'yes' if uw['disturbance_within_bounds'] else 'no'}"),
    ]
    if sp is not None:
        rows.append(("space", f"δ = {sp['delta']:.3f}, ρ executed = {sp['robustness']:.3f}, disturbances inside "
                              f"α*·D_sp: {'yes' if sp['disturbance_within_bounds'] else 'no'} "
                              f"(verdict {sp['verdict']})"))
    rows += [("wall time", f"{s['wall_time_s']:.1f} s"), ("report", f"{args.out}/index.html")]
    print_rows(rows)
    return 0
