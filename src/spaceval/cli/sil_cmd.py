"""``spaceval sil MISSION --plan DIR --serve px4:NS | mavlink:CONNECTION``: spaceval's plant as a PX4-like vehicle
on DDS or an ArduSub-like vehicle on MAVLink."""

from __future__ import annotations

import argparse

from spaceval.cli.args import real, seed, whole
from spaceval.cli.output import configure_logging, print_json, print_rows


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sil", help="serve the mission's plant as a PX4 vehicle on DDS or an ArduSub vehicle on "
                                   "MAVLink (software in the loop)",
                       description="Simulate the mission's robot (BlueROV2 in water, ATMOS on its floor, the CubeSat "
                                   "in Basilisk) and serve it as a vehicle. px4:NS: PX4 over DDS — odometry and status "
                                   "out, offboard mode, thrust/torque setpoints and commands in, PX4's arming / "
                                   "OFFBOARD state machine and its failsafe when the proof of life stops. "
                                   "mavlink:CONNECTION (underwater platforms with an ardusub block): ArduSub over "
                                   "MAVLink — heartbeat, LOCAL_POSITION_NED + ATTITUDE_QUATERNION out, arming and "
                                   "MANUAL mode by COMMAND_LONG, RC_CHANNELS_OVERRIDE in through the platform's "
                                   "normalisation, and ArduSub's pilot-input failsafe (--failsafe). Real time, or "
                                   "--lockstep (the simulation advances when the command for the current pose "
                                   "arrives). docs/pool.md.")
    p.add_argument("mission", metavar="MISSION", help="mission YAML file")
    p.add_argument("--plan", required=True, metavar="DIR", help="the plan (its start pose and the run's length)")
    p.add_argument("--serve", required=True, metavar="px4:NAMESPACE|mavlink:CONNECTION",
                   help="px4:NS (a DDS namespace) or mavlink:CONNECTION (pymavlink's udpout:HOST:PORT, "
                        "udpin:HOST:PORT, tcp:HOST:PORT or tcpin:HOST:PORT, e.g. mavlink:udpout:127.0.0.1:14550 "
                        "for `fly --robot ardusub:udpin:127.0.0.1:14550`)")
    p.add_argument("--side", choices=("underwater", "space"), default="underwater",
                   help="which robot: the underwater platform (default) or the space platform")
    p.add_argument("--lockstep", action="store_true", help="advance only on setpoints (no real-time pacing); over "
                                                           "MAVLink on spaceval fly's tagged overrides")
    p.add_argument("--pose-source", default="local_position_ned", metavar="SOURCE",
                   help="mavlink: the pose the vehicle sends, what `fly --pose-source SOURCE` reads: "
                        "local_position_ned (default: LOCAL_POSITION_NED + ATTITUDE_QUATERNION, ArduSub's estimate), "
                        "att_pos_mocap, vision_position_estimate, odometry (the mocap's MAVLink messages, on the same "
                        "link) or dds:TOPIC (px4_msgs/VehicleOdometry on that ROS 2 topic over DDS, e.g. "
                        "dds:/rov/fmu/in/vehicle_visual_odometry; with --loopback in tests)")
    p.add_argument("--failsafe", type=real(0.0, 120.0, lo_open=True), default=3.0, metavar="SECONDS",
                   help="mavlink: without an RC override for this long, armed, the vehicle neutralises its controls "
                        "and disarms (ArduSub's FS_PILOT_TIMEOUT / FS_PILOT_INPUT; default 3)")
    p.add_argument("--domain", type=whole(0, 232, "domain"), default=0, help="DDS domain id (default 0)")
    p.add_argument("--px4-release", choices=("1.15", "1.16", "1.17"), default="1.15", help="PX4 release spoken")
    p.add_argument("--duration", type=real(0.0, 36000.0, lo_open=True), default=None, metavar="SECONDS",
                   help="simulated time to serve (default: the run's length with its pre-roll)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the plant (default 0: as `validate --seed 0`)")
    p.add_argument("--push", metavar="FX,FY,FZ", default=None,
                   help="add a constant external force [N, world frame] to the plant's environment (e.g. to test a "
                        "controller's or the supervisor's limits)")
    p.add_argument("--record", metavar="FILE.npz", default=None,
                   help="write the simulated truth here (a new file: an existing one is refused)")
    p.add_argument("--loopback", action="store_true", help="keep DDS on the loopback interface (tests)")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--json", action="store_true", help="print the summary as JSON")
    p.set_defaults(func=cmd_sil)


def cmd_sil(args: argparse.Namespace) -> int:
    import numpy as np

    from spaceval.bridge import px4_msgs as P
    from spaceval.bridge.dds import Participant, use_loopback
    from spaceval.bridge.live import flight_scenario, signals_as_interrupt
    from spaceval.bridge.sil import SilVehicle
    from spaceval.errors import SpacevalError
    from spaceval.mission import load_mission
    from spaceval.recordings.export import check_new_output, new_file
    from spaceval.validation.pipeline import ValidateOptions, load_prepared
    from spaceval.validation.scenario import start_state

    configure_logging(verbose=not (args.quiet or args.json))
    if args.record:
        check_new_output(args.record)  # never overwritten: refused before the vehicle is served
    scheme, where = parse_serve(args.serve)
    from spaceval.bridge.mavlink_pose import DEFAULT_SOURCE, parse_pose_source

    pose = parse_pose_source(args.pose_source)
    if scheme != "mavlink" and pose.kind != DEFAULT_SOURCE:
        raise SpacevalError(f"--pose-source {args.pose_source}: only with --serve mavlink:CONNECTION (a px4: vehicle "
                            "publishes fmu/out/vehicle_odometry)", where="--pose-source")
    if args.loopback:
        use_loopback()
    mission = load_mission(args.mission)
    prepared = load_prepared(args.plan, mission, ValidateOptions(compiled=False))
    sc = flight_scenario(prepared, args.side, args.seed, compiled=False)
    if args.push is not None:
        import dataclasses

        from spaceval.sim.config import WrenchProfileConfig

        try:
            f = [float(v) for v in args.push.split(",")]
        except ValueError:
            raise SpacevalError(f"--push '{args.push}': expected three numbers FX,FY,FZ [N]") from None
        if len(f) != 3 or not all(np.isfinite(f)):
            raise SpacevalError(f"--push '{args.push}': expected three finite numbers FX,FY,FZ [N]")
        sc = dataclasses.replace(sc, plant=dataclasses.replace(
            sc.plant, wrench=WrenchProfileConfig(profile="constant", amplitude=(*f, 0.0, 0.0, 0.0))))
    duration = args.duration if args.duration is not None else sc.run_duration_s
    if scheme == "mavlink":
        from spaceval.bridge.mavlink_sil import MavlinkSilVehicle

        if sc.platform.ardusub is None:
            raise SpacevalError(f"--serve {args.serve}: the {args.side} platform '{sc.platform.name}' has no ardusub "
                                "block (its RC normalisation: docs/platforms.md)", where="--serve")
        veh = MavlinkSilVehicle(where, sc, start_state(sc), lockstep=args.lockstep, duration_s=duration,
                                failsafe_s=args.failsafe, pose=pose,
                                participant=Participant(args.domain) if pose.kind == "dds" else None)
    else:
        dds = Participant(args.domain)
        veh = SilVehicle(dds, P.Px4Topics(where, args.px4_release), sc, start_state(sc), lockstep=args.lockstep,
                         duration_s=duration)
    with signals_as_interrupt():
        try:
            res = veh.serve()
        finally:
            veh.close()
    if args.record:
        import io

        buf = io.BytesIO()
        np.savez(buf, t=res.t, x_true=res.x_true, x_meas=res.x_meas, u=res.u)
        with new_file(args.record) as tmp:  # complete or absent, and never over an existing file
            tmp.write_bytes(buf.getvalue())
    s = {"serve": args.serve, "platform": sc.platform.identity.as_dict(), "lockstep": args.lockstep,
         **({"pose_source": pose.label} if scheme == "mavlink" else {}), **res.as_dict()}
    if args.json:
        print_json(s)
    else:
        print_rows([("served", f"{args.serve} ({sc.platform.name}, {'lockstep' if args.lockstep else 'real time'})"),
                    *([("pose", pose.label)] if scheme == "mavlink" else []),
                    ("simulated", f"{s['t_end']:.2f} s, {s['ticks']} ticks"),
                    *([("speed", f"{s['served_sim_s']:.2f} s simulated in {s['served_wall_s']:.2f} s of wall time from "
                                 f"the controller's first command ({s['realtime_factor']:.1f}x real time)")]
                      if s["realtime_factor"] else []),
                    ("ended", s["end"]),
                    ("events", "; ".join(f"{e['event']} at {e['t']:.2f} s" for e in res.events) or "none")])
    return 0


def parse_serve(text: str) -> tuple[str, str]:
    """``px4:NAMESPACE`` -> ``("px4", namespace)``; ``mavlink:CONNECTION`` -> ``("mavlink", pymavlink device)``;
    a one-line error otherwise."""
    from spaceval.bridge.live import parse_robot
    from spaceval.errors import SpacevalError

    scheme, sep, rest = text.partition(":")
    if scheme == "mavlink" and sep:
        from spaceval.bridge.mavlink_io import parse_connection

        return scheme, parse_connection(rest, "--serve", "mavlink:udpout:127.0.0.1:14550")
    if scheme != "px4":
        raise SpacevalError(f"--serve '{text}': expected px4:NAMESPACE (e.g. px4:rov) or mavlink:CONNECTION (e.g. "
                            "mavlink:udpout:127.0.0.1:14550)", where="--serve")
    return parse_robot(text, "--serve")
