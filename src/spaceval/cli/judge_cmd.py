"""``spaceval judge RUN_LOG --plan DIR -o OUT``: the verdict of a recorded pool test (docs/judge.md)."""

from __future__ import annotations

import argparse
import logging
import math
from pathlib import Path
from typing import Any

from spaceval.atomic import check_output_target
from spaceval.cli.args import real
from spaceval.cli.output import configure_logging, print_json, print_rows, verdict_rows
from spaceval.errors import SpacevalError

ROLES = ("measurement", "wrench", "space_wrench")

log = logging.getLogger("spaceval.cli.judge")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("judge", help="the verdict of a recorded run (ROS 2 bag or CSV) against a plan",
                       description="Read a recorded pool test (a ROS 2 bag directory, .mcap or .db3 file, or a "
                                   "CSV log), replay the dual EKF on its measurements, and write the same "
                                   "summary.json, figure and index.html as `spaceval validate` does for a "
                                   "simulated run. Gaps in the recording that could hide a violation make the "
                                   "verdict INCONCLUSIVE; a recording that begins with the robot still at the "
                                   "start (a pre-roll) without --start gets a hint. See docs/judge.md.")
    p.add_argument("run_log", metavar="RUN_LOG", help="bag directory, .mcap, .db3 or .csv file")
    p.add_argument("--plan", required=True, metavar="DIR",
                   help="directory written by `spaceval plan` + `spaceval map` (or by `spaceval validate`)")
    p.add_argument("-o", "--out", required=True, metavar="OUT",
                   help="output directory (replaced atomically; a directory another command wrote, e.g. a plan, a "
                        "validate run or a fly recording, is refused)")
    p.add_argument("--mission", metavar="MISSION", help="mission file (default: the one the plan records)")
    p.add_argument("--platform", metavar="NAME", help="the tested robot (default: the plan's underwater platform)")
    g = p.add_mutually_exclusive_group()
    g.add_argument("--start", type=real(0.0, 1e6, name="start"), metavar="T",
                   help="mission start, seconds after the first pose sample (default: the first pose sample)")
    g.add_argument("--start-topic", metavar="TOPIC", help="topic whose first message marks the mission start")
    p.add_argument("--pose-topic", default="/mocap/pose", metavar="TOPIC",
                   help="executed pose: PoseStamped, Odometry, PoseWithCovarianceStamped or TransformStamped "
                        "(default /mocap/pose)")
    p.add_argument("--measurement-topic", metavar="TOPIC",
                   help="what the EKF sees (default: the pose topic); an Odometry topic's twist is used as is")
    p.add_argument("--wrench-topic", default="/cmd/wrench", metavar="TOPIC",
                   help="applied body wrench, WrenchStamped (default /cmd/wrench)")
    p.add_argument("--thruster-topic", metavar="TOPIC",
                   help="thruster forces [N] (Float64MultiArray) instead of a wrench: u = G f of the platform")
    p.add_argument("--space-wrench-topic", metavar="TOPIC",
                   help="spacecraft wrench before feedback equivalence (default: recovered from the applied wrench)")
    p.add_argument("--world-frame", choices=("enu", "ned"), default="enu",
                   help="frame of the pose topics: enu (with FLU body, default) or ned (with FRD body)")
    p.add_argument("--body-frame", choices=("flu", "frd"), default="flu", help="frame of the wrench topics")
    p.add_argument("--clock-offset", action="append", default=[], metavar="ROLE=SECONDS",
                   help="add SECONDS to the stamps of ROLE (measurement, wrench, space_wrench) to put them on the "
                        "pose clock; repeatable; overrides the automatic alignment")
    p.add_argument("--no-align-clocks", action="store_true",
                   help="do not estimate clock offsets between topics from the bag's receive times")
    p.add_argument("--no-figures", action="store_true", help="summary.json only")
    p.add_argument("--accept-changed", action="store_true",
                   help="judge even if the mission, plan or mapping files changed since planning (their SHA-256 "
                        "differs from the one recorded then); the summary records what was accepted. A plan that "
                        "no longer certifies against the mission, or a mapping that is not the plan's, is refused "
                        "anyway")
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines and no hints: only the verdict table (or errors); hints stay in "
                        "summary.json")
    p.add_argument("--json", action="store_true", help="print summary.json")
    p.set_defaults(func=cmd_judge)


def _offsets(items: list[str]) -> dict[str, float]:
    out = {}
    for it in items:
        role, sep, val = it.partition("=")
        role = role.strip().replace("-", "_")
        if not sep or role not in ROLES:
            raise SpacevalError(f"--clock-offset '{it}': expected ROLE=SECONDS with ROLE one of {', '.join(ROLES)}")
        try:
            v = float(val)
        except ValueError:
            raise SpacevalError(f"--clock-offset '{it}': '{val}' is not a number") from None
        if not (math.isfinite(v) and abs(v) <= 3600.0):
            raise SpacevalError(f"--clock-offset '{it}': the offset must be a finite number of seconds within "
                                "±3600")
        out[role] = v
    return out


def read_recording(args: argparse.Namespace, pd: Any):
    """The recording named by ``args.run_log`` (bag or CSV) with the topics and frames of ``args``; ``pd``: the
    verified plan directory (its mission names the tested robot, whose allocation and setpoint scales a bag may
    need)."""
    from spaceval.recordings.bag import BagTopics, read_bag
    from spaceval.recordings.csvlog import read_csv

    path = Path(args.run_log)
    if path.suffix.lower() == ".csv":
        return read_csv(path, world=args.world_frame, body=args.body_frame)
    from spaceval.validation.recorded import tested_platform

    def tested():  # only when the recording needs it (thruster forces, PX4 setpoints)
        return tested_platform(pd.mission, args.platform)

    topics = BagTopics(pose=args.pose_topic, measurement=args.measurement_topic, wrench=args.wrench_topic,
                       thrusters=args.thruster_topic, space_wrench=args.space_wrench_topic, start=args.start_topic,
                       world=args.world_frame, body=args.body_frame)
    # the allocation turns thruster forces into a wrench; the setpoint scales turn PX4's normalised setpoints into one
    return read_bag(path, topics, tested().G if args.thruster_topic else None, lambda: tested().setpoint_scales)


def cmd_judge(args: argparse.Namespace) -> int:
    from spaceval.recordings.series import ConditionOptions
    from spaceval.report.recorded import judge_to_dir
    from spaceval.validation.recorded import JudgeOptions

    quiet = args.quiet or args.json
    configure_logging(verbose=not quiet)
    if args.start_topic and Path(args.run_log).suffix.lower() == ".csv":
        raise SpacevalError("--start-topic needs a bag; give --start T for a CSV log")
    copts = ConditionOptions(start_s=args.start, clock_offsets=_offsets(args.clock_offset),
                             align_clocks=not args.no_align_clocks)
    # a plan, a validate run, a recording of `spaceval fly`, or the directory of one of its inputs
    check_output_target(args.out, "judge", [args.run_log, args.plan, args.mission])
    from spaceval.validation.recorded import load_plan_dir

    log.info("verifying %s against the mission (hashes, certification, mapping recomputed)", args.plan)
    pd = load_plan_dir(args.plan, args.mission, accept_changed=args.accept_changed)
    log.info("reading %s", args.run_log)
    rec = read_recording(args, pd)
    opts = JudgeOptions(condition=copts, platform=args.platform, figures=not args.no_figures)
    s = judge_to_dir(rec, pd, args.out, opts, args.mission)
    if args.json:
        print_json(s)
        return 0
    rows = verdict_rows(s, args.out)
    if not quiet:
        rows += [("hint", h) for h in s.get("hints", [])]
    print_rows(rows)
    return 0
