"""``spaceval sil MISSION --plan DIR --serve px4:NS``: spaceval's plant as a PX4-like vehicle on DDS."""

from __future__ import annotations

import argparse

from spaceval.cli.args import real, seed, whole
from spaceval.cli.output import configure_logging, print_json, print_rows


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("sil", help="serve the mission's plant as a PX4-like vehicle on DDS (software in the loop)",
                       description="Simulate the mission's robot (BlueROV2 in water, ATMOS on its floor, the CubeSat "
                                   "in Basilisk) and serve it as a PX4 vehicle over DDS: odometry and status out, "
                                   "offboard mode, thrust/torque setpoints and commands in, PX4's arming / OFFBOARD "
                                   "state machine and its failsafe when the proof of life stops. Real time, or "
                                   "--lockstep (the simulation advances when the setpoint for the current odometry "
                                   "arrives). docs/pool.md.")
    p.add_argument("mission", metavar="MISSION", help="mission YAML file")
    p.add_argument("--plan", required=True, metavar="DIR", help="the plan (its start pose and the run's length)")
    p.add_argument("--serve", required=True, metavar="px4:NAMESPACE", help="the vehicle's namespace: px4:NS")
    p.add_argument("--side", choices=("underwater", "space"), default="underwater",
                   help="which robot: the underwater platform (default) or the space platform")
    p.add_argument("--lockstep", action="store_true", help="advance only on setpoints (no real-time pacing)")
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
    from spaceval.bridge.live import flight_scenario, parse_robot, signals_as_interrupt
    from spaceval.bridge.sil import SilVehicle
    from spaceval.mission import load_mission
    from spaceval.recordings.export import check_new_output, new_file
    from spaceval.validation.pipeline import ValidateOptions, load_prepared
    from spaceval.validation.scenario import start_state

    configure_logging(verbose=not (args.quiet or args.json))
    if args.record:
        check_new_output(args.record)  # never overwritten: refused before the vehicle is served
    _, ns = parse_robot(args.serve)
    if args.loopback:
        use_loopback()
    mission = load_mission(args.mission)
    prepared = load_prepared(args.plan, mission, ValidateOptions(compiled=False))
    sc = flight_scenario(prepared, args.side, args.seed, compiled=False)
    if args.push is not None:
        import dataclasses

        from spaceval.errors import SpacevalError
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
    dds = Participant(args.domain)
    veh = SilVehicle(dds, P.Px4Topics(ns, args.px4_release), sc, start_state(sc), lockstep=args.lockstep,
                     duration_s=duration)
    with signals_as_interrupt():
        res = veh.serve()
    if args.record:
        import io

        buf = io.BytesIO()
        np.savez(buf, t=res.t, x_true=res.x_true, x_meas=res.x_meas, u=res.u)
        with new_file(args.record) as tmp:  # complete or absent, and never over an existing file
            tmp.write_bytes(buf.getvalue())
    s = {"serve": args.serve, "platform": sc.platform.identity.as_dict(), "lockstep": args.lockstep, **res.as_dict()}
    if args.json:
        print_json(s)
    else:
        print_rows([("served", f"{args.serve} ({sc.platform.name}, {'lockstep' if args.lockstep else 'real time'})"),
                    ("simulated", f"{s['t_end']:.2f} s, {s['ticks']} ticks"), ("ended", s["end"]),
                    ("events", "; ".join(f"{e['event']} at {e['t']:.2f} s" for e in res.events) or "none")])
    return 0
