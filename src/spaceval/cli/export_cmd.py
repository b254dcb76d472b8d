"""``spaceval export DIR --format ros2-bag|csv -o OUT``: the underwater plan for the robot's own stack."""

from __future__ import annotations

import argparse

from spaceval.cli.args import real
from spaceval.recordings.export import FORMATS, check_new_output, export_plan

#: the latest first-knot stamp: ROS 2 stamps hold whole seconds in an int32 (2³¹ − 1 s), with room for the plan
T0_MAX = 2.0e9


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("export", help="write the underwater plan as a ROS 2 bag or CSV for the robot",
                       description="Write the underwater plan of DIR (poses, body twists, feed-forward wrench, "
                                   "knot times) as a ROS 2 bag (nav_msgs/Path on /plan/path, "
                                   "trajectory_msgs/MultiDOFJointTrajectory on /plan/trajectory, WrenchStamped on "
                                   "/plan/wrench) or as CSV. OUT must not exist (a bag may go into an empty "
                                   "directory): nothing is ever overwritten, and OUT appears complete or not at "
                                   "all. See docs/judge.md.")
    p.add_argument("plan_dir", metavar="DIR", help="directory written by `spaceval map` (or `spaceval validate`)")
    p.add_argument("--format", choices=FORMATS, default="ros2-bag", help="ros2-bag (default) or csv")
    p.add_argument("-o", "--out", required=True, metavar="OUT",
                   help="bag directory or CSV file to create (never overwritten)")
    p.add_argument("--storage", choices=("mcap", "sqlite3"), default="mcap", help="bag storage (default mcap)")
    p.add_argument("--frame", choices=("enu", "ned"), default="enu",
                   help="enu: ENU world / FLU body (default); ned: NED world / FRD body")
    p.add_argument("--t0", type=real(0.0, T0_MAX, name="stamp"), default=0.0, metavar="SECONDS",
                   help=f"stamp of the first knot [s], 0 to {T0_MAX:g} (default 0)")
    p.add_argument("--mission", metavar="MISSION", help="mission file (default: the one the plan records)")
    p.add_argument("--accept-changed", action="store_true",
                   help="export even if the mission, plan or mapping files changed since planning (SHA-256 "
                        "differs); a plan that no longer certifies or a mapping that is not the plan's is refused "
                        "anyway")
    p.add_argument("--quiet", action="store_true", help="print nothing on success (errors still go to stderr)")
    p.set_defaults(func=cmd_export)


def cmd_export(args: argparse.Namespace) -> int:
    from spaceval.validation.recorded import load_plan_dir

    check_new_output(args.out, args.format)  # a target that may not be written is refused before any work
    # what the robot will fly is re-verified: hashes since planning, certification, the mapping recomputed
    load_plan_dir(args.plan_dir, args.mission, accept_changed=args.accept_changed).require_mapping()
    out = export_plan(args.plan_dir, args.out, args.format, args.storage, args.frame, args.t0)
    if not args.quiet:
        print(f"wrote {out}")
    return 0
