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
    p = sub.add_parser("judge", help="the verdict of a recorded run (ROS 2 bag, CSV, PX4 ULog, ArduPilot .BIN or "
                                     ".tlog) against a plan",
                       description="Read a recorded pool test (a ROS 2 bag directory, .mcap or .db3 file, a CSV "
                                   "log, or an autopilot's own log: PX4 .ulg, ArduPilot DataFlash .bin, MAVLink "
                                   ".tlog), replay the dual EKF on its measurements, and write the same "
                                   "summary.json, figure and index.html as `spaceval validate` does for a "
                                   "simulated run. Gaps in the recording that could hide a violation make the "
                                   "verdict INCONCLUSIVE; a recording that begins with the robot still at the "
                                   "start (a pre-roll) without --start gets a hint. See docs/judge.md.")
    p.add_argument("run_log", metavar="RUN_LOG",
                   help="bag directory, .mcap, .db3, .csv, .ulg (PX4), .bin (ArduPilot DataFlash) or .tlog file; "
                        "the format is told by the suffix")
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
    g.add_argument("--start-topic", metavar="TOPIC",
                   help="topic (log: topic or message) whose first message marks the mission start; not for CSV")
    p.add_argument("--pose-topic", metavar="TOPIC",
                   help="executed pose. Bag: PoseStamped, Odometry, PoseWithCovarianceStamped, TransformStamped "
                        "or px4_msgs VehicleOdometry (default /mocap/pose); ULog: an odometry topic or "
                        "vehicle_local_position (default vehicle_odometry); tlog: ATT_POS_MOCAP, "
                        "VISION_POSITION_ESTIMATE or LOCAL_POSITION_NED (default ATT_POS_MOCAP); BIN: VISP or "
                        "XKF1 (default VISP). NAME.N picks instance (core) N. Not for CSV")
    p.add_argument("--measurement-topic", metavar="TOPIC",
                   help="what the EKF sees, of the pose topic's kinds (default: the pose topic); an odometry's twist "
                        "is used as is. Not for CSV")
    p.add_argument("--wrench-topic", metavar="TOPIC",
                   help="applied body wrench. Bag: WrenchStamped or px4_msgs VehicleThrustSetpoint (default "
                        "/cmd/wrench); ULog: vehicle_thrust_setpoint (+ its torque setpoint, the default); tlog: "
                        "RC_CHANNELS_OVERRIDE (default); BIN: RCIN (default), through the ArduSub normalisation. "
                        "Not for CSV")
    p.add_argument("--thruster-topic", metavar="TOPIC",
                   help="per-thruster commands instead of a wrench, u = G f of the platform. Bag: forces [N] "
                        "(Float64MultiArray); ULog: actuator_motors; tlog: SERVO_OUTPUT_RAW; BIN: RCOU (PWM through "
                        "the thruster curve). Not for CSV")
    p.add_argument("--space-wrench-topic", metavar="TOPIC",
                   help="spacecraft wrench before feedback equivalence (default: recovered from the applied wrench); "
                        "bags only")
    p.add_argument("--world-frame", choices=("enu", "ned"),
                   help="frame of the pose topics: enu (with FLU body, default) or ned (with FRD body); bags and CSV "
                        "(autopilot logs are NED/FRD by definition)")
    p.add_argument("--body-frame", choices=("flu", "frd"),
                   help="frame of the wrench topics: flu (default) or frd; bags and CSV")
    p.add_argument("--clock-offset", action="append", default=[], metavar="ROLE=SECONDS",
                   help="add SECONDS to the stamps of ROLE (measurement, wrench, space_wrench) to put them on the "
                        "pose clock; repeatable; overrides the automatic alignment")
    p.add_argument("--no-align-clocks", action="store_true",
                   help="do not estimate clock offsets between topics from the bag's receive times")
    p.add_argument("--pose-noise", metavar="METRES,DEGREES", default=None,
                   help="the measured pose's noise (1σ position [m], attitude [deg]) the replayed EKF assumes "
                        "(default 0.001,0.2: the simulated mocap's); a mocap noisier than the filter assumes makes "
                        "a PASS INCONCLUSIVE (NIS above its band)")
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


#: the recording's format by its suffix (a bag otherwise: a directory, .mcap or .db3)
FORMATS = {".csv": "csv", ".ulg": "ulog", ".bin": "dataflash", ".tlog": "tlog"}
#: the options each format takes besides the common ones (docs/judge.md, "Autopilot logs")
_TOPIC_OPTIONS = ("pose_topic", "measurement_topic", "wrench_topic", "thruster_topic", "start_topic")
_APPLIES = {
    "bag": (*_TOPIC_OPTIONS, "space_wrench_topic", "world_frame", "body_frame"),
    "csv": ("world_frame", "body_frame"),
    "ulog": _TOPIC_OPTIONS, "dataflash": _TOPIC_OPTIONS, "tlog": _TOPIC_OPTIONS,
}
_WHY = {"csv": "a CSV log has fixed columns (docs/judge.md, \"The CSV log\")",
        "ulog": "a PX4 ULog is NED/FRD and has no spacecraft wrench",
        "dataflash": "an ArduPilot log is NED/FRD and has no spacecraft wrench",
        "tlog": "a MAVLink tlog is NED/FRD and has no spacecraft wrench"}


def recording_format(run_log: str) -> str:
    """``bag``, ``csv``, ``ulog``, ``dataflash`` or ``tlog`` by the suffix of ``run_log`` (case-insensitive)."""
    return FORMATS.get(Path(run_log).suffix.lower(), "bag")


def check_options(args: argparse.Namespace) -> None:
    """Refuse (one line) an option that does not apply to the recording's format."""
    fmt = recording_format(args.run_log)
    for opt in ("pose_topic", "measurement_topic", "wrench_topic", "thruster_topic", "start_topic",
                "space_wrench_topic", "world_frame", "body_frame"):
        if getattr(args, opt) is not None and opt not in _APPLIES[fmt]:
            hint = "; give --start T" if opt == "start_topic" else ""
            raise SpacevalError(f"--{opt.replace('_', '-')} does not apply to {Path(args.run_log).name}: "
                                f"{_WHY[fmt]}{hint}")


def _pose_noise(text: str | None) -> tuple[float, float] | None:
    """``--pose-noise METRES,DEGREES`` -> (σ position [m], σ attitude [rad])."""
    if text is None:
        return None
    parts = text.split(",")
    try:
        vals = [float(p) for p in parts]
    except ValueError:
        vals = []
    if len(vals) != 2 or not all(math.isfinite(v) and v > 0 for v in vals) or vals[0] > 1.0 or vals[1] > 30.0:
        raise SpacevalError(f"--pose-noise '{text}': expected METRES,DEGREES, two positive numbers (at most 1 m and "
                            "30°), e.g. 0.002,0.3", where="--pose-noise")
    return vals[0], math.radians(vals[1])


def read_recording(args: argparse.Namespace, pd: Any):
    """The recording named by ``args.run_log`` (bag, CSV, ULog, DataFlash or tlog, by its suffix) with the topics
    and frames of ``args``; ``pd``: the verified plan directory (its mission names the tested robot, whose
    allocation, setpoint scales and ArduSub normalisation a recording may need)."""
    from spaceval.validation.recorded import tested_platform

    check_options(args)
    path = Path(args.run_log)
    fmt = recording_format(args.run_log)

    def tested():  # only when the recording needs it (thruster commands, PX4 setpoints, RC overrides)
        return tested_platform(pd.mission, args.platform)

    if fmt == "csv":
        from spaceval.recordings.csvlog import read_csv

        return read_csv(path, world=args.world_frame or "enu", body=args.body_frame or "flu")
    if fmt in ("ulog", "dataflash", "tlog"):
        from spaceval.recordings.autopilot import LogTopics

        topics = LogTopics(pose=args.pose_topic, measurement=args.measurement_topic, wrench=args.wrench_topic,
                           thrusters=args.thruster_topic, start=args.start_topic)
        if fmt == "ulog":
            from spaceval.recordings.ulog import read_ulog

            return read_ulog(path, topics, tested)
        from spaceval.recordings.mavlog import read_dataflash, read_tlog

        return (read_tlog if fmt == "tlog" else read_dataflash)(path, topics, tested)
    from spaceval.recordings.bag import BagTopics, read_bag

    topics = BagTopics(pose=args.pose_topic or "/mocap/pose", measurement=args.measurement_topic,
                       wrench=args.wrench_topic or "/cmd/wrench", thrusters=args.thruster_topic,
                       space_wrench=args.space_wrench_topic, start=args.start_topic,
                       world=args.world_frame or "enu", body=args.body_frame or "flu")
    # the allocation turns thruster forces into a wrench; the setpoint scales turn PX4's normalised setpoints into one
    return read_bag(path, topics, tested().G if args.thruster_topic else None, lambda: tested().setpoint_scales)


def cmd_judge(args: argparse.Namespace) -> int:
    from spaceval.recordings.series import ConditionOptions
    from spaceval.report.recorded import judge_to_dir
    from spaceval.validation.recorded import JudgeOptions

    quiet = args.quiet or args.json
    configure_logging(verbose=not quiet)
    check_options(args)  # before any work: an option the recording's format does not take
    copts = ConditionOptions(start_s=args.start, clock_offsets=_offsets(args.clock_offset),
                             align_clocks=not args.no_align_clocks)
    pose_noise = _pose_noise(args.pose_noise)
    # a plan, a validate run, a recording of `spaceval fly`, or the directory of one of its inputs
    check_output_target(args.out, "judge", [args.run_log, args.plan, args.mission])
    from spaceval.validation.recorded import load_plan_dir

    log.info("verifying %s against the mission (hashes, certification, mapping recomputed)", args.plan)
    pd = load_plan_dir(args.plan, args.mission, accept_changed=args.accept_changed)
    log.info("reading %s", args.run_log)
    rec = read_recording(args, pd)
    opts = JudgeOptions(condition=copts, platform=args.platform, figures=not args.no_figures,
                        pose_noise=pose_noise)
    s = judge_to_dir(rec, pd, args.out, opts, args.mission)
    if args.json:
        print_json(s)
        return 0
    rows = verdict_rows(s, args.out)
    if not quiet:
        rows += [("hint", h) for h in s.get("hints", [])]
    print_rows(rows)
    return 0
