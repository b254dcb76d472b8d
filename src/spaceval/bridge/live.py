"""``spaceval fly``: the validated EKF + controller (+ feedback equivalence underwater) on a PX4 vehicle over DDS.

:func:`fly_robot` builds the run exactly as ``spaceval validate`` does (:func:`~spaceval.validation.scenario.
prepare_flight`: reference with feed-forward, controller from its entry, EKFs) and flies it with the closed-loop
runner on a :class:`~spaceval.bridge.vehicle.DdsVehicle` instead of a simulated plant, under the
:class:`~spaceval.bridge.supervisor.Supervisor`. Before the run it waits for the vehicle's odometry and status,
streams the proof of life, optionally arms and switches to OFFBOARD (``arm``), waits until the vehicle is armed
and in OFFBOARD and the start trigger (``start``: ``now`` or ``enter``). Every way out sends zero setpoints
first. Everything sent and received goes to ``DIR/recording.mcap`` (ROS 2 CDR; Foxglove and ``ros2 bag`` open
it); a completed run is judged with the same code as ``spaceval validate`` and written as its report.
"""

from __future__ import annotations

import logging
import math
import select
import signal
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.bridge import px4_msgs as P
from spaceval.bridge.dds import Participant, take_all
from spaceval.bridge.supervisor import SafetyStop, SupervisedController, Supervisor, SupervisorSettings
from spaceval.bridge.vehicle import DdsVehicle, Px4Link
from spaceval.errors import SpacevalError
from spaceval.sim.runner import run
from spaceval.validation.judge import judge
from spaceval.validation.pipeline import Prepared, RunResult, ValidateOptions, ValidationResult
from spaceval.validation.scenario import Scenario, prepare_flight, space_scenario, underwater_scenario

logger = logging.getLogger(__name__)

ROBOT_SCHEMES = ("px4",)


def parse_robot(text: str) -> tuple[str, str]:
    """``px4:NAMESPACE`` (the namespace may be empty: ``px4:``) -> ``("px4", namespace)``."""
    scheme, sep, ns = text.partition(":")
    if not sep or scheme not in ROBOT_SCHEMES:
        raise SpacevalError(f"--robot '{text}': expected px4:NAMESPACE (e.g. px4:itrl_rov_1)", where="--robot")
    if any(c.isspace() for c in ns) or "//" in ns:
        raise SpacevalError(f"--robot '{text}': '{ns}' is not a ROS namespace", where="--robot")
    return scheme, ns.strip("/")


@dataclass(frozen=True)
class FlyOptions:
    """Options of :func:`fly_robot`. ``side``: the plan flown (``underwater``: the mapped plan, feedback-equivalent
    controller; ``space``: the space plan); ``arm``: arm and switch to OFFBOARD with ``VehicleCommand`` (off by
    default: on hardware the operator arms); ``start``: ``now`` or ``enter``; ``wait_s``: how long to wait for
    the vehicle (odometry, armed and OFFBOARD); ``release``: the PX4 release spoken (topic names)."""

    side: str = "underwater"
    domain: int = 0
    release: str = "1.15"
    arm: bool = False
    start: str = "now"
    wait_s: float = 30.0
    seed: int = 0
    compiled: bool = True
    supervisor: SupervisorSettings = field(default_factory=SupervisorSettings)
    controller: Any = None
    status: bool = True  # the terminal status line
    foxglove: str | None = None  # HOST:PORT of a live Foxglove view (spaceval.bridge.liveview)

    def __post_init__(self) -> None:
        if self.side not in ("underwater", "space"):
            raise SpacevalError(f"--side must be underwater or space, not {self.side!r}", where="--side")
        if self.start not in ("now", "enter") and not self.start.startswith("/"):
            raise SpacevalError(f"--start must be now, enter or a topic such as {P.START_TOPIC}, not "
                                f"{self.start!r}", where="--start")
        if not 0 < self.wait_s <= 3600:
            raise SpacevalError(f"--wait must be in (0, 3600] s, got {self.wait_s}", where="--wait")


def flight_scenario(prepared: Prepared, side: str, seed: int = 0, compiled: bool = True,
                    controller: Any = None) -> Scenario:
    """The scenario a live run of ``side`` flies (and a SIL vehicle simulates): the validate job's, at
    disturbance scale 0.5 (what the plant of :mod:`spaceval.bridge.sil` applies; a real robot brings its own)."""
    m, res, mp = prepared.mission, prepared.plan, prepared.mapping
    opts = ValidateOptions(seed=seed, compiled=compiled)
    kw = opts.scenario_settings()
    if side == "underwater":
        return underwater_scenario(m, mp, res.alpha, opts.disturbance_scale, seed=seed, plan_pose=res.pose(),
                                   controller=controller, **kw)
    return space_scenario(m, res, res.alpha, opts.disturbance_scale, seed=seed + 1, controller=controller, **kw)


@contextmanager
def signals_as_interrupt() -> Iterator[None]:
    """SIGTERM raises KeyboardInterrupt like Ctrl-C does, for the duration (restored after)."""
    def handler(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(signal.Signals(signum).name)

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _wait(link: Px4Link, until: Callable[[], bool], seconds: float, what: str) -> None:
    """Stream the proof of life (10 Hz) until ``until()`` or ``seconds`` pass (then :class:`SpacevalError`)."""
    deadline = time.monotonic() + seconds
    while not until():
        if time.monotonic() > deadline:
            raise SpacevalError(f"waited {seconds:g} s for {what} on {link.topics.odometry.rsplit('/fmu', 1)[0]}")
        link.proof_of_life()
        link.poll_status()
        time.sleep(0.1)


def _enter_pressed() -> bool:
    r, _, _ = select.select([sys.stdin], [], [], 0)
    return bool(r) and sys.stdin.readline() is not None


class StatusLine:
    """The terminal status line of a live run, every second of run time: mission time, the position error to the
    reference now and its maximum so far, and the verdict estimator's d̂ as a share of α*·D̄ (largest axis) now and
    its maximum so far (1 = the claim's premise reached). On a terminal one line is rewritten; otherwise a line is
    printed every 5 s."""

    def __init__(self, flight: Any, vehicle: DdsVehicle, enabled: bool = True, view: Any = None) -> None:
        self.flight, self.vehicle, self.enabled, self.view = flight, vehicle, enabled, view
        sc = flight.scenario
        self.bound = sc.alpha * sc.platform.D_bar
        self.ekf = flight.estimators[sc.role]
        self.err_max = self.ratio_max = 0.0
        self.tty = sys.stderr.isatty()
        self._last_print = -math.inf

    def __call__(self, t: float, total: float) -> None:
        if not self.enabled and self.view is None:
            return
        sc = self.flight.scenario
        x = self.vehicle.state
        p_ref = self.flight.reference.states(np.array([t]))[0, 0:3]
        err = float(np.max(np.abs(x[0:3] - p_ref)))
        d = np.asarray(self.ekf.x[6:12], float)  # the EKF state [v, ω, F_d, τ_d]: its disturbance part
        ok = self.bound > 0
        ratio = float(np.max(np.abs(d[ok]) / self.bound[ok])) if ok.any() else 0.0
        if t >= sc.preroll_s:  # the mission's own time; the pre-roll holds the start pose
            self.err_max, self.ratio_max = max(self.err_max, err), max(self.ratio_max, ratio)
        if self.view is not None:
            self.view.update(t, x, {"t": t - sc.preroll_s, "position_error_m": err, "position_error_max_m": self.err_max,
                                    "d_ratio": ratio, "d_ratio_max": self.ratio_max, "d_hat": d.tolist()})
        if not self.enabled:
            return
        line = (f"fly  t = {t - sc.preroll_s:7.2f} / {total - sc.preroll_s:.1f} s   |p − p_ref| {err:6.3f} m "
                f"(max {self.err_max:.3f})   d̂/α*·D̄ {ratio:5.2f} (max {self.ratio_max:.2f})")
        if self.tty:
            print("\r" + line, end="", file=sys.stderr, flush=True)
        elif t - self._last_print >= 5.0 or t >= total:
            print(line, file=sys.stderr, flush=True)
            self._last_print = t

    def close(self) -> None:
        if self.enabled and self.tty:
            print(file=sys.stderr)


@dataclass
class LiveResult:
    """A live run: the summary written, the supervisor's events and the run's log (None if it was stopped)."""

    summary: dict[str, Any]
    events: list[dict[str, Any]]
    log: Any


def fly_robot(prepared: Prepared, robot: str, out_dir: Path, opts: FlyOptions) -> LiveResult:
    """Fly ``prepared``'s plan on the PX4 vehicle ``robot`` (``px4:NS``) and write the run into ``out_dir`` (an
    existing staging directory): see the module docstring."""
    _, ns = parse_robot(robot)
    sc = flight_scenario(prepared, opts.side, opts.seed, opts.compiled, opts.controller)
    flight = prepare_flight(sc)
    dds = Participant(opts.domain)
    link = Px4Link(dds, P.Px4Topics(ns, opts.release), sc.platform)
    ws = sc.mission.workspace
    lo = np.array([ws.get(d, (-math.inf, math.inf))[0] for d in ("x", "y", "z")])
    hi = np.array([ws.get(d, (-math.inf, math.inf))[1] for d in ("x", "y", "z")])
    settings = opts.supervisor
    if settings.max_duration_s is None:  # the run's length and a margin for a slow link
        settings = SupervisorSettings(settings.geofence_margin_m, settings.stale_s, flight.duration * 1.5 + 10.0)
    sup = Supervisor(settings, (lo, hi), sc.platform.U, link.zero)

    def stale(t: float, detail: str) -> None:
        raise sup.trip("stale", t, detail)

    vehicle = DdsVehicle(link, sc.platform, sc.rates.sim_hz, settings.stale_s, on_stale=stale,
                         start_timeout_s=opts.wait_s)
    controller = _VehicleWatch(SupervisedController(flight.controller, sup), link, sup)
    view = None
    if opts.foxglove:
        from spaceval.bridge.liveview import LiveView

        view = LiveView(opts.foxglove, flight)
        logger.info("fly       live view: Foxglove on ws://%s (port %d)", opts.foxglove, view.port)
    rlog = None
    stop: SafetyStop | None = None
    t_run = 0.0
    with signals_as_interrupt():
        try:
            _wait(link, vehicle.has_odometry, opts.wait_s, "odometry")
            _wait(link, lambda: link.status is not None, opts.wait_s, "the vehicle's status")
            if opts.arm:
                _stream(link, 1.2)  # PX4 accepts OFFBOARD after a second of proof of life
                link.arm_offboard()
            _wait(link, lambda: link.in_offboard, opts.wait_s, "the vehicle armed and in OFFBOARD")
            if opts.start == "enter":
                print("spaceval: vehicle armed in OFFBOARD; press Enter to start the mission", file=sys.stderr)
                _wait(link, _enter_pressed, 3600.0, "Enter")
            elif opts.start != "now":  # a topic: the first std_msgs/Bool with data true on it starts the mission
                r_start = dds.reader("rt" + opts.start, P.std_bool_type(), "px4_in")
                logger.info("fly       waiting for true on %s", opts.start)
                _wait(link, lambda: any(m.data for m in take_all(r_start)), 3600.0, f"the start message on {opts.start}")
            logger.info("fly       %s: started (%s side, %.1f s with the pre-roll)", robot, opts.side,
                        flight.duration)
            c1 = time.thread_time()
            status = StatusLine(flight, vehicle, enabled=opts.status, view=view)
            rlog = run(vehicle, controller, flight.estimators, progress=status,
                       progress_every_s=0.1 if view is not None else 1.0, **flight.run_kwargs())
            status.close()
            t_run = flight.duration
            sup.zero()
            sup.record("end", t_run, "the mission finished")
            log = flight.finish(rlog, None, (c1, time.thread_time()))
        except SafetyStop as exc:
            stop = exc
            log = None
        except KeyboardInterrupt as exc:
            stop = sup.trip("signal", vehicle.t, f"interrupted ({exc or 'SIGINT'})")
            log = None
        except SpacevalError as exc:  # e.g. no odometry, a diverged estimator: stopped, recorded, reported
            stop = sup.trip("error", vehicle.t, str(exc))
            log = None
        except BaseException as exc:  # anything else: zeros first, then it propagates
            sup.trip("error", vehicle.t, f"{type(exc).__name__}: {exc}")
            raise
        finally:
            sup.zero()
            if view is not None:
                view.close()
            write_recording(out_dir / "recording.mcap", link, vehicle,
                            None if vehicle.start_stamp_s is None else vehicle.start_stamp_s + sc.preroll_s)
    summary = _write(prepared, sc, log, sup, stop, out_dir, robot, opts, vehicle)
    return LiveResult(summary, sup.events, log)


def _stream(link: Px4Link, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        link.proof_of_life()
        time.sleep(0.05)


class _VehicleWatch:
    """Trips ``vehicle`` when the vehicle leaves OFFBOARD or disarms during the run (checked every step)."""

    def __init__(self, inner: Any, link: Px4Link, sup: Supervisor) -> None:
        self.inner, self.link, self.sup = inner, link, sup

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def reset(self) -> None:
        self.inner.reset()

    def step(self, t: float, x: np.ndarray, d_hat: np.ndarray) -> Any:
        self.link.poll_status()
        if not self.link.in_offboard:
            s = self.link.status
            raise self.sup.trip("vehicle", t, f"the vehicle left OFFBOARD or disarmed (arming state "
                                              f"{getattr(s, 'arming_state', '?')}, nav state {getattr(s, 'nav_state', '?')})")
        return self.inner.step(t, x, d_hat)


#: the recording's marker of the mission start: a ``std_msgs/msg/Header`` stamped on the vehicle's clock
MISSION_START_TOPIC = "/spaceval/mission_start"
_HEADER_MSG = ("builtin_interfaces/Time stamp\nstring frame_id\n" + "=" * 80 +
               "\nMSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n")


def write_recording(path: Path, link: Px4Link, vehicle: DdsVehicle, mission_start_s: float | None = None) -> None:
    """Every sample sent (``link.sent``) and received (``vehicle.received``) into one MCAP file, ROS 2 CDR
    encoding with ``ros2msg`` schemas (the ``.msg`` text of :mod:`spaceval.bridge.px4_msgs`), by wall time; with
    ``mission_start_s`` (the vehicle's clock) a ``std_msgs/msg/Header`` on :data:`MISSION_START_TOPIC`, so that
    ``spaceval judge recording.mcap --start-topic /spaceval/mission_start`` finds the start (docs/pool.md)."""
    from mcap.writer import Writer

    entries = [(w, topic, s) for w, topic, s in link.sent]
    last = -1
    for w, s in vehicle.received:  # each odometry sample once (a waiting lockstep vehicle repeats its current one)
        if int(s.timestamp_sample) > last:
            entries.append((w, link.topics.odometry, s))
            last = int(s.timestamp_sample)
    entries.sort(key=lambda e: e[0])
    with open(path, "wb") as f:
        wr = Writer(f)
        wr.start(profile="ros2", library="spaceval")
        if mission_start_s is not None:
            from rosbags.typesys import Stores, get_typestore

            ts = get_typestore(Stores.ROS2_HUMBLE)
            sec = int(mission_start_s // 1)
            stamp = ts.types["builtin_interfaces/msg/Time"](sec=sec, nanosec=int(round((mission_start_s - sec) * 1e9)))
            raw = bytes(ts.serialize_cdr(ts.types["std_msgs/msg/Header"](stamp=stamp, frame_id="mission_start"),
                                         "std_msgs/msg/Header"))
            sid = wr.register_schema(name="std_msgs/msg/Header", encoding="ros2msg", data=_HEADER_MSG.encode())
            cid = wr.register_channel(topic=MISSION_START_TOPIC, message_encoding="cdr", schema_id=sid)
            ns = int(entries[0][0] * 1e9) - 1 if entries else 0  # first in time and in the file
            wr.add_message(cid, log_time=ns, data=raw, publish_time=ns)
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        for wall, topic, sample in entries:
            key = type(sample).__name__.rstrip("_")
            table = key if key in P.FIELDS else next(k for k in P.FIELDS if P.dds_type(k).endswith(f"::{key}_"))
            if table not in schemas:
                schemas[table] = wr.register_schema(name=P.ros_type(table), encoding="ros2msg",
                                                    data=P.msg_text(table).encode())
            if topic not in channels:
                channels[topic] = wr.register_channel(topic="/" + topic[3:], message_encoding="cdr",
                                                      schema_id=schemas[table])
            ns = int(wall * 1e9)
            wr.add_message(channels[topic], log_time=ns, data=sample.serialize(), publish_time=ns)
        wr.finish()


def link_figures(vehicle: DdsVehicle, log: Any, preroll_s: float = 0.0) -> dict[str, Any]:
    """The link's timing: the turnaround from taking an odometry sample to sending the setpoint it answers, and
    that turnaround beyond the controller's own step time (``solve_time_s`` of the log, where the controller
    reports one): median and p99 [ms]; and the mission's start on the vehicle's clock (``mission_start_s``: the
    run's first odometry stamp plus the pre-roll, what ``spaceval judge --start`` takes for recording.mcap)."""
    tr = np.array(vehicle.turnaround, float).reshape(-1, 2)
    total = (tr[:, 1] - tr[:, 0]) * 1e3 if tr.size else np.zeros(0)
    out: dict[str, Any] = {"setpoints": int(total.size)}
    if vehicle.start_stamp_s is not None:
        out["mission_start_s"] = vehicle.start_stamp_s + preroll_s
    if total.size:
        out.update({"turnaround_median_ms": float(np.median(total)), "turnaround_p99_ms": float(np.quantile(total, 0.99))})
    if log is not None and total.size:
        solve = np.asarray(log.control["solve_time_s"], float) * 1e3
        n = min(solve.size, total.size)
        extra = total[-n:] - solve[-n:]
        if np.isfinite(extra).all():
            out.update({"beyond_controller_median_ms": float(np.median(extra)),
                        "beyond_controller_p99_ms": float(np.quantile(extra, 0.99))})
    return out


def _write(prepared: Prepared, sc: Scenario, log: Any, sup: Supervisor, stop: SafetyStop | None, out_dir: Path,
           robot: str, opts: FlyOptions, vehicle_: DdsVehicle) -> dict[str, Any]:
    """The report of a completed run (the validate job's, for the side flown) or, for a stopped one, the
    summary with the cause; both with the supervisor's events."""
    from spaceval.jsonio import to_json
    from spaceval.report.writer import write_outputs

    extra = {"robot": robot, "side": opts.side,
             "stopped": None if stop is None else {"cause": stop.cause, "t": stop.t, "detail": stop.detail},
             "supervisor_events": sup.events, "link": link_figures(vehicle_, log, sc.preroll_s)}
    if log is not None:
        result = ValidationResult(prepared.mission, ValidateOptions(seed=opts.seed, logs=True, figures=True),
                                  prepared.plan, prepared.certification, prepared.mapping,
                                  {opts.side: RunResult(sc, log, judge(sc, log))}, plan_source=prepared.plan_source,
                                  extra=extra)
        s = write_outputs(result, out_dir)
    else:
        s = {"mission": prepared.mission.name, "alpha": prepared.plan.alpha, "rho": prepared.plan.rho,
             "underwater": None, "space": None, "verdict": "ABORTED",
             "files": ["summary.json", "recording.mcap"], **extra}
    if "recording.mcap" not in s.get("files", []):
        s.setdefault("files", []).append("recording.mcap")
    (out_dir / "summary.json").write_text(to_json(s) + "\n", encoding="utf-8")
    return s
