"""``spaceval fly MISSION --plan DIR --robot px4:NS | ardusub:CONNECTION``: fly the validated controller on a PX4
vehicle over DDS or an ArduSub vehicle over MAVLink."""

from __future__ import annotations

import argparse

from spaceval.atomic import check_output_target, output_dir
from spaceval.cli.args import add_controller_args, controllers_from_args, real, seed, whole
from spaceval.cli.output import configure_logging, print_json, print_rows


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("fly", help="fly the plan on a PX4 robot over DDS or an ArduSub robot over MAVLink (the "
                                   "validated EKF + controller, live)",
                       description="Fly a saved plan on a live vehicle (a robot, or `spaceval sil`) with the same EKF "
                                   "and controller as `spaceval validate` (feedback equivalence underwater): PX4 over "
                                   "DDS (px4:NS: thrust and torque setpoints in OFFBOARD) or ArduSub over MAVLink "
                                   "(ardusub:CONNECTION: RC_CHANNELS_OVERRIDE in MANUAL through the platform's "
                                   "ardusub normalisation, the pose from ArduSub's LOCAL_POSITION_NED + "
                                   "ATTITUDE_QUATERNION or, with --pose-source, the mocap's ATT_POS_MOCAP, "
                                   "VISION_POSITION_ESTIMATE, ODOMETRY or a DDS topic), "
                                   "under a safety supervisor that sends zero (neutral 1500 µs) commands first on "
                                   "every way out (geofence, stale pose, controller failure, Ctrl-C/SIGTERM, maximum "
                                   "duration, the vehicle leaving OFFBOARD/MANUAL or disarming). Records everything to "
                                   "DIR/recording.mcap (and DIR/mavlink.tlog) and judges the run as `validate` does "
                                   "(docs/pool.md).")
    p.add_argument("mission", metavar="MISSION", help="mission YAML file")
    p.add_argument("--plan", required=True, metavar="DIR", help="the plan of `spaceval plan`+`map` or `validate`")
    p.add_argument("--robot", required=True, metavar="px4:NAMESPACE|ardusub:CONNECTION",
                   help="the vehicle: px4:NS (NS may be empty) or ardusub:CONNECTION (pymavlink's udpin:HOST:PORT, "
                        "udpout:HOST:PORT, tcp:HOST:PORT or tcpin:HOST:PORT; e.g. ardusub:udpin:0.0.0.0:14550 for "
                        "BlueOS's default ground-station endpoint)")
    p.add_argument("-o", "--out", required=True, metavar="DIR",
                   help="output directory (created; an earlier fly's is replaced whole, another command's refused)")
    p.add_argument("--side", choices=("underwater", "space"), default="underwater",
                   help="which plan to fly: the mapped underwater plan (default) or the space plan")
    p.add_argument("--domain", type=whole(0, 232, "domain"), default=0, help="DDS domain id (ROS_DOMAIN_ID; default 0)")
    p.add_argument("--px4-release", choices=("1.15", "1.16", "1.17"), default="1.15",
                   help="PX4 release of the vehicle (the status topic is vehicle_status_v1 from 1.16 on)")
    p.add_argument("--arm", action="store_true",
                   help="arm and switch to OFFBOARD (PX4, VehicleCommand) or MANUAL (ArduSub, COMMAND_LONG) (off by "
                        "default: on hardware the operator arms)")
    p.add_argument("--start", default="enter", metavar="now|enter|TOPIC",
                   help="start the mission as soon as the vehicle is armed in OFFBOARD/MANUAL (now), on Enter "
                        "(default), or on the first std_msgs/Bool true on the DDS TOPIC (e.g. /space_validation/start)")
    p.add_argument("--wait", type=real(0.0, 3600.0, lo_open=True), default=30.0, metavar="SECONDS",
                   help="how long to wait for the vehicle's pose and status and for OFFBOARD/MANUAL (default 30)")
    p.add_argument("--geofence-margin", type=real(0.0, 100.0), default=0.5, metavar="M",
                   help="abort when the robot leaves the mission's workspace by more than M metres (default 0.5)")
    p.add_argument("--stale", type=real(0.0, 10.0, lo_open=True), default=0.2, metavar="SECONDS",
                   help="abort after this long without a pose (default 0.2)")
    p.add_argument("--pose-source", default="local_position_ned", metavar="SOURCE",
                   help="ardusub: where the pose comes from: local_position_ned (default: the vehicle's "
                        "LOCAL_POSITION_NED + ATTITUDE_QUATERNION, ArduSub's estimate), att_pos_mocap or "
                        "vision_position_estimate (the mocap's messages on the same link; the twist differentiated "
                        "from the poses), odometry (ODOMETRY, pose and twist) or dds:TOPIC (px4_msgs/VehicleOdometry "
                        "from a ROS 2 mocap node over DDS, e.g. dds:/rov/fmu/in/vehicle_visual_odometry; --domain, "
                        "--loopback apply); docs/pool.md")
    p.add_argument("--mavlink-sysid", type=whole(1, 255, "mavlink-sysid"), default=255, metavar="ID",
                   help="ardusub: fly's MAVLink system id; ArduSub takes RC overrides only from its SYSID_MYGCS "
                        "(default 255)")
    p.add_argument("--foxglove", metavar="HOST:PORT", default=None,
                   help="serve a live Foxglove view (plan, reference and measured pose, margins) on this address, "
                        "e.g. 127.0.0.1:8765")
    p.add_argument("--seed", type=seed, default=0, help="seed of the run's scenario (default 0)")
    p.add_argument("--loopback", action="store_true", help="keep DDS on the loopback interface (tests, SIL; "
                                                           "MAVLink goes where --robot says)")
    add_controller_args(p)
    p.add_argument("--no-compile", action="store_true", help="do not compile the NMPC (slower, no C compiler)")
    p.add_argument("--no-figures", action="store_true",
                   help="no figures and no index.html (summary.json, the logs and the recording only; faster)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--json", action="store_true", help="print summary.json")
    p.set_defaults(func=cmd_fly)


def cmd_fly(args: argparse.Namespace) -> int:
    from spaceval.bridge.live import FlyOptions, fly_robot, parse_robot, pose_source
    from spaceval.bridge.supervisor import SupervisorSettings
    from spaceval.mission import load_mission
    from spaceval.validation.pipeline import ValidateOptions, load_prepared

    configure_logging(verbose=not (args.quiet or args.json))
    pose_source(parse_robot(args.robot)[0], args.pose_source)
    if args.foxglove is not None:
        from spaceval.bridge.liveview import parse_address

        parse_address(args.foxglove)
    if args.loopback:
        from spaceval.bridge.dds import use_loopback

        use_loopback()
    mission = load_mission(args.mission)
    controllers = controllers_from_args(args, mission)
    opts = FlyOptions(side=args.side, domain=args.domain, release=args.px4_release, arm=args.arm, start=args.start,
                      wait_s=args.wait, seed=args.seed, compiled=not args.no_compile,
                      supervisor=SupervisorSettings(args.geofence_margin, args.stale),
                      controller=controllers.get(args.side), status=not (args.quiet or args.json),
                      foxglove=args.foxglove, mavlink_sysid=args.mavlink_sysid, pose_source=args.pose_source,
                      figures=not args.no_figures)
    check_output_target(args.out, "fly", [args.plan, args.mission])  # a plan, a validate run, a judgement
    prepared = load_prepared(args.plan, mission, ValidateOptions(compiled=not args.no_compile))
    with output_dir(args.out, command="fly") as stage:
        res = fly_robot(prepared, args.robot, stage, opts)
    s = res.summary
    if args.json:
        print_json(s)
        return 0 if s.get("stopped") is None else 1
    run = s.get(args.side)
    rows = [("robot", args.robot), ("side", args.side)]
    if run:
        rows += [("verdict", run["verdict"]), ("δ", f"{run['delta']:.4g}"), ("ρ executed", f"{run['robustness']:.4g}")]
    st = s.get("stopped")
    rows.append(("stopped", "no (the mission finished)" if st is None else f"{st['cause']} at t = {st['t']:.2f} s: "
                                                                       f"{st['detail']}"))
    rows.append(("report", f"{args.out}/" + ("index.html" if run and not args.no_figures else "summary.json")))
    print_rows(rows)
    return 0 if st is None else 1
