"""``spaceval validate MISSION -o DIR``: the whole validation job, with its verdict and report."""

from __future__ import annotations

import argparse
import dataclasses

from spaceval.atomic import check_output_target, output_dir
from spaceval.cli.args import DISTURBANCE_SCALE_MAX, add_controller_args, controllers_from_args, real, seed
from spaceval.cli.output import (
    TqdmProgress,
    command_wall_time,
    configure_logging,
    print_json,
    print_verdict,
    stderr_to,
)
from spaceval.errors import SpacevalError
from spaceval.mission import load_mission
from spaceval.mission.environment import HEADING_MODES, CurrentSpec
from spaceval.report.writer import write_outputs
from spaceval.validation.pipeline import (
    ValidateOptions,
    check_controllers,
    check_plants,
    prepare,
    run_validation,
)


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("validate", help="plan, map, fly both robots in simulation, give the verdict and a report",
                       description="Plan the mission (eq. 14), time-scale it for the underwater robot (eq. 15), "
                                   "fly the underwater plant with the feedback-equivalent NMPC and the dual EKF "
                                   "and the space plant with the space NMPC, and decide whether the underwater "
                                   "run is evidence of space operation (or fly your own controller: "
                                   "--controller). Writes DIR/index.html, "
                                   "summary.json, figures, MCAP and NPZ logs.")
    p.add_argument("mission", metavar="MISSION", help="mission YAML file")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--seed", type=seed, default=0, help="seed of every random stream, 0 to 2^32 − 1 (default 0)")
    p.add_argument("--disturbance-scale", type=real(0.0, DISTURBANCE_SCALE_MAX), default=0.5, metavar="S",
                   help="the true external disturbance (water current and tether on the underwater robot, the "
                        "floor field, the CubeSat's force and torque) peaks at S·α*·D̄ (box norm: max over the axes "
                        "of |d_j|/(α*·D̄_j)) on the executed run: each run is flown, measured and rescaled until it "
                        "delivers S within ±1 %% (the summary records the delivered peak per axis); mismatch and "
                        f"noise come on top. 0 ≤ S ≤ {DISTURBANCE_SCALE_MAX:g} (default 0.5; docs/validation.md)")
    p.add_argument("--no-calibrate", action="store_true",
                   help="size the disturbances once before each run (on the planned motion) instead of calibrating "
                        "them on the executed run; the delivered scale is still measured and reported")
    p.add_argument("--current-heading", metavar="DEG|MODE",
                   help="where the water current flows to: degrees (world, from +x towards +y), or "
                        f"{', '.join(HEADING_MODES)} (the plan's main direction of travel, that turned by +90°, or "
                        "the worst of the mission's search_headings headings by executed ρ); default: the "
                        "mission's environment: current: heading, else 0")
    p.add_argument("--current-variation", type=real(0.0, 1.0), metavar="F",
                   help="the current's slow variation as a share of its mean speed, 0 (steady) to 1 (default: "
                        "the mission's, else 0.1)")
    p.add_argument("--plan", metavar="DIR",
                   help="reuse the plan of an earlier `spaceval plan -o DIR` or `spaceval validate -o DIR` of this "
                        "mission instead of solving the MILP again (checked against the mission, then certified "
                        "and mapped again)")
    add_controller_args(p)
    p.add_argument("--no-compile", action="store_true", help="do not compile the NMPC (slower, no C compiler)")
    p.add_argument("--no-space-run", action="store_true", help="skip the space (reference platform) run")
    p.add_argument("--mode", choices=("lexicographic", "weighted"),
                   help="planner objective (default: the mission's, lexicographic unless it says otherwise)")
    p.add_argument("--quiet", action="store_true",
                   help="no progress output (the MILP solver's log always goes to DIR/solver.log)")
    p.add_argument("--json", action="store_true", help="print summary.json")
    p.set_defaults(func=cmd_validate)


def cmd_validate(args: argparse.Namespace) -> int:
    quiet = args.quiet or args.json
    configure_logging(verbose=not quiet)
    mission = load_mission(args.mission)
    controllers = controllers_from_args(args, mission)
    current = current_from_args(args, mission.current)
    check_output_target(args.out, "validate", [args.mission, args.plan])  # -o over its own inputs loses them
    # the whole job runs under DIR's lock and writes into a staging directory that replaces DIR when complete
    with output_dir(args.out, command="validate") as stage, stderr_to(stage / "solver.log" if quiet else None):
        opts = ValidateOptions(seed=args.seed, disturbance_scale=args.disturbance_scale,
                               compiled=not args.no_compile, space_run=not args.no_space_run,
                               planner_mode=args.mode, solver_log=str(stage / "solver.log"),
                               controllers=controllers, current=current, calibrate=not args.no_calibrate)
        check_plants(mission, opts.space_run)
        check_controllers(mission, controllers, opts.space_run)
        prepared = prepare(mission, opts, saved_plan=args.plan) if args.plan else None
        with TqdmProgress(enabled=not quiet) as progress:
            result = run_validation(mission, opts, progress=progress, prepared=prepared)
        # the command's own time so far (imports, loading, planning, runs; not the report's writing), beside the
        # job's wall_time_s (planning to verdicts)
        result.extra["command_wall_time_s"] = command_wall_time()
        s = write_outputs(result, stage)
    if args.json:
        print_json(s)
        return 0
    print_verdict(s, args.out)
    return 0


def current_from_args(args: argparse.Namespace, base: CurrentSpec) -> CurrentSpec:
    """The mission's current with ``--current-heading`` / ``--current-variation`` applied (checked)."""
    changes: dict = {}
    if getattr(args, "current_heading", None) is not None:
        changes["heading"] = CurrentSpec.parse_heading(args.current_heading)
    if getattr(args, "current_variation", None) is not None:
        changes["variation"] = args.current_variation
    try:
        return dataclasses.replace(base, **changes)
    except SpacevalError as exc:
        raise SpacevalError(exc.message, where="--current-heading") from None
