"""``spaceval fly``: the validated EKF + controller (+ feedback equivalence underwater) on a live vehicle: PX4 over
DDS (``px4:NS``, :class:`~spaceval.bridge.vehicle.Px4Link`) or ArduSub over MAVLink (``ardusub:CONNECTION``,
:class:`~spaceval.bridge.mavlink_link.MavlinkLink`). The two differ only in the link.

:func:`fly_robot` builds the run exactly as ``spaceval validate`` does (:func:`~spaceval.validation.scenario.
prepare_flight`: reference with feed-forward, controller from its entry, EKFs) and flies it with the closed-loop
runner on a :class:`~spaceval.bridge.link_vehicle.LinkVehicle` instead of a simulated plant, under the
:class:`~spaceval.bridge.supervisor.Supervisor`. Before the run it waits for the vehicle's pose and status, keeps
the link alive (PX4's proof of life; ArduSub's heartbeat and neutral overrides), optionally arms and switches to
the link's mode (``arm``: OFFBOARD, MANUAL), waits until the vehicle is armed in it and for the start trigger
(``start``: ``now``, ``enter`` or a topic). Every way out sends zero (neutral) commands first; ArduSub's
overrides are then released. Everything sent and received goes to ``DIR/recording.mcap`` (ROS 2 CDR; Foxglove and
``ros2 bag`` open it; ArduSub adds ``DIR/mavlink.tlog``); a completed run is judged with the same code as
``spaceval validate`` and written as its report.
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
from spaceval.bridge.link_vehicle import LinkVehicle
from spaceval.bridge.supervisor import SafetyStop, SupervisedController, Supervisor, SupervisorSettings
from spaceval.bridge.vehicle import Px4Link
from spaceval.errors import SpacevalError
from spaceval.sim.runner import run
from spaceval.validation.judge import judge
from spaceval.validation.pipeline import Prepared, RunResult, ValidateOptions, ValidationResult
from spaceval.validation.scenario import Scenario, prepare_flight, space_scenario, underwater_scenario

logger = logging.getLogger(__name__)

ROBOT_SCHEMES = ("px4", "ardusub")
ARDUSUB_EXAMPLE = "ardusub:udpin:0.0.0.0:14550"


def parse_robot(text: str, flag: str = "--robot") -> tuple[str, str]:
    """``px4:NAMESPACE`` (the namespace may be empty: ``px4:``) -> ``("px4", namespace)``; ``ardusub:CONNECTION``
    (pymavlink's ``udpin:HOST:PORT`` etc., :func:`~spaceval.bridge.mavlink_io.parse_connection`) ->
    ``("ardusub", connection)``."""
    scheme, sep, rest = text.partition(":")
    if sep and scheme == "ardusub":
        from spaceval.bridge.mavlink_io import parse_connection

        return scheme, parse_connection(rest, flag, ARDUSUB_EXAMPLE)
    if not sep or scheme not in ROBOT_SCHEMES:
        raise SpacevalError(f"{flag} '{text}': expected px4:NAMESPACE (e.g. px4:itrl_rov_1) or ardusub:CONNECTION "
                            f"(e.g. {ARDUSUB_EXAMPLE})", where=flag)
    if any(c.isspace() for c in rest) or "//" in rest:
        raise SpacevalError(f"{flag} '{text}': '{rest}' is not a ROS namespace", where=flag)
    return scheme, rest.strip("/")


@dataclass(frozen=True)
class FlyOptions:
    """Options of :func:`fly_robot`. ``side``: the plan flown (``underwater``: the mapped plan, feedback-equivalent
    controller; ``space``: the space plan); ``arm``: arm and switch to OFFBOARD with ``VehicleCommand`` (off by
    default: on hardware the operator arms); ``start``: ``now`` or ``enter``; ``wait_s``: how long to wait for
    the vehicle (odometry, armed and OFFBOARD); ``release``: the PX4 release spoken (topic names); ``pose_source``:
    where an ArduSub robot's pose comes from (:mod:`spaceval.bridge.mavlink_pose`); ``figures``: the report's
    figures and index.html."""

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
    figures: bool = True  # the report's figures and index.html (off: summary.json, logs and the recording only)
    mavlink_sysid: int = 255  # ArduSub: fly's MAVLink system id (the vehicle's SYSID_MYGCS)
    pose_source: str = "local_position_ned"  # ArduSub: where the pose comes from (spaceval.bridge.mavlink_pose)

    def __post_init__(self) -> None:
        if self.side not in ("underwater", "space"):
            raise SpacevalError(f"--side must be underwater or space, not {self.side!r}", where="--side")
        if self.start not in ("now", "enter") and not self.start.startswith("/"):
            raise SpacevalError(f"--start must be now, enter or a topic such as {P.START_TOPIC}, not "
                                f"{self.start!r}", where="--start")
        if not 0 < self.wait_s <= 3600:
            raise SpacevalError(f"--wait must be in (0, 3600] s, got {self.wait_s}", where="--wait")
        if not 1 <= self.mavlink_sysid <= 255:
            raise SpacevalError(f"--mavlink-sysid must be in [1, 255], got {self.mavlink_sysid}", where="--mavlink-sysid")
        from spaceval.bridge.mavlink_pose import parse_pose_source

        parse_pose_source(self.pose_source)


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


def _wait(link: Any, until: Callable[[], bool], seconds: float, what: str) -> None:
    """Keep the link alive (10 Hz) until ``until()`` or ``seconds`` pass (then :class:`SpacevalError`)."""
    deadline = time.monotonic() + seconds
    while not until():
        if time.monotonic() > deadline:
            others = getattr(link, "describe_others", None)
            if link.status is None:
                seen = f" (heartbeats seen: {others()})" if others is not None else ""
            else:
                seen = f" ({link.control_state()})"
            raise SpacevalError(f"waited {seconds:g} s for {what} on {link.name}{seen}")
        link.keepalive()
        link.poll_status()
        time.sleep(0.1)


def _enter_pressed() -> bool:
    """A line on standard input; its end (closed, ``< /dev/null``, a script's) is not an operator's Enter."""
    r, _, _ = select.select([sys.stdin], [], [], 0)
    if not r:
        return False
    if sys.stdin.readline() == "":
        raise SpacevalError("standard input is closed, so nobody can press Enter (--start enter, the default): run "
                            "fly in a terminal, or start with --start now or on a topic", where="--start")
    return True


class StatusLine:
    """The terminal status line of a live run, every second of run time: mission time, the position error to the
    reference now and its maximum so far, and the verdict estimator's d̂ as a share of α*·D̄ (largest axis) now and
    its maximum so far (1 = the claim's premise reached). On a terminal one line is rewritten; otherwise a line is
    printed every 5 s."""

    def __init__(self, flight: Any, vehicle: LinkVehicle, enabled: bool = True, view: Any = None) -> None:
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


def pose_source(scheme: str, text: str) -> Any:
    """``--pose-source`` for a robot of ``scheme`` (:func:`parse_robot`): a
    :class:`~spaceval.bridge.mavlink_pose.PoseSource`; only the default for ``px4``."""
    from spaceval.bridge.mavlink_pose import DEFAULT_SOURCE, parse_pose_source

    source = parse_pose_source(text)
    if scheme == "px4" and source.kind != DEFAULT_SOURCE:
        raise SpacevalError(f"--pose-source {text}: only for ardusub: robots (a px4: robot's pose is its "
                            "fmu/out/vehicle_odometry)", where="--pose-source")
    return source


def open_link(robot: str, opts: FlyOptions, platform: Any, pose_hz: float,
              twist: tuple[float, float] = (0.04, 0.05), preroll_s: float = 0.0) -> tuple[Any, Participant | None]:
    """The link to ``robot`` (``px4:NS`` on DDS, ``ardusub:CONNECTION`` on MAVLink: its pose from
    ``opts.pose_source``, asked for at ``pose_hz``; ``twist``: the velocity window and low-pass [s] of a source
    without velocities; ``preroll_s``: when the mission starts after the run's first command, for the tlog's
    mark) and the DDS participant if one was started."""
    scheme, rest = parse_robot(robot)
    source = pose_source(scheme, opts.pose_source)
    if scheme == "px4":
        dds = Participant(opts.domain)
        return Px4Link(dds, P.Px4Topics(rest, opts.release), platform), dds
    from spaceval.bridge.mavlink_link import MavlinkLink

    dds = Participant(opts.domain) if source.kind == "dds" else None
    try:
        link = MavlinkLink(rest, platform, sysid=opts.mavlink_sysid, pose_hz=pose_hz, pose=source, twist=twist,
                           participant=dds, preroll_s=preroll_s)
    except BaseException:
        if dds is not None:
            dds.close()
        raise
    return link, dds


def fly_robot(prepared: Prepared, robot: str, out_dir: Path, opts: FlyOptions) -> LiveResult:
    """Fly ``prepared``'s plan on the vehicle ``robot`` (``px4:NS`` or ``ardusub:CONNECTION``) and write the run
    into ``out_dir`` (an existing staging directory): see the module docstring."""
    sc = flight_scenario(prepared, opts.side, opts.seed, opts.compiled, opts.controller)
    flight = prepare_flight(sc)
    sensor = sc.plant.sensor
    link, dds = open_link(robot, opts, sc.platform, sc.rates.sim_hz, (sensor.velocity_window_s, sensor.lowpass_tau_s),
                          sc.preroll_s)
    ws = sc.mission.workspace
    lo = np.array([ws.get(d, (-math.inf, math.inf))[0] for d in ("x", "y", "z")])
    hi = np.array([ws.get(d, (-math.inf, math.inf))[1] for d in ("x", "y", "z")])
    settings = opts.supervisor
    if settings.max_duration_s is None:  # the run's length and a margin for a slow link
        settings = SupervisorSettings(settings.geofence_margin_m, settings.stale_s, flight.duration * 1.5 + 10.0)
    sup = Supervisor(settings, (lo, hi), sc.platform.U, link.zero)

    def stale(t: float, detail: str) -> None:
        raise sup.trip("stale", t, detail)

    vehicle = LinkVehicle(link, sc.platform, sc.rates.sim_hz, settings.stale_s, on_stale=stale,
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
    recorded = ["recording.mcap"]
    mode = link.control_mode
    with signals_as_interrupt():
        try:
            _wait(link, vehicle.has_pose, opts.wait_s, "the vehicle's pose")
            _wait(link, lambda: link.status is not None, opts.wait_s, "the vehicle's status")
            if opts.arm:
                if isinstance(link, Px4Link):
                    _stream(link, 1.2)  # PX4 accepts OFFBOARD after a second of proof of life (ArduSub at once)
                link.arm()
            _wait(link, lambda: link.in_control, opts.wait_s, f"the vehicle armed and in {mode}")
            if opts.start == "enter":
                print(f"spaceval: vehicle armed in {mode}; press Enter to start the mission", file=sys.stderr)
                _wait(link, _enter_pressed, 3600.0, "Enter")
            elif opts.start != "now":  # a topic: the first std_msgs/Bool with data true on it starts the mission
                dds = dds or Participant(opts.domain)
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
            _record_tail(link, vehicle, getattr(link, "record_tail_s", 0.0))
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
            _release(link, sup)
            if view is not None:
                view.close()
            recorded = link.write_recording(out_dir / "recording.mcap", vehicle.received,
                                            None if vehicle.start_stamp_s is None else vehicle.start_stamp_s + sc.preroll_s)
            link.close()
    summary = _write(prepared, sc, log, sup, stop, out_dir, robot, opts, vehicle, recorded)
    return LiveResult(summary, sup.events, log)


def _release(link: Any, sup: Supervisor) -> None:
    """Give the controls back after the zeros (ArduSub's overrides); a broken link is recorded, not raised."""
    try:
        link.release()
    except OSError as exc:
        sup.record("error", math.nan, f"releasing the controls failed: {type(exc).__name__}: {exc}")


def _record_tail(link: Any, vehicle: LinkVehicle, seconds: float) -> None:
    """After a finished mission (the zeros sent): keep the link alive for ``seconds`` (neutral overrides) and the
    poses that come into the recording, so that it covers the mission's end against a start mark timed by its
    receive time (the tlog's); over early when no new pose comes for 0.1 s (a lockstep vehicle that has ended)."""
    now = time.monotonic()
    end, fresh = now + seconds, now
    while now < end and now - fresh < 0.1:
        link.keepalive()
        if vehicle.collect():
            fresh = now
        time.sleep(0.02)
        now = time.monotonic()


def _stream(link: Any, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        link.keepalive()
        time.sleep(0.05)


class _VehicleWatch:
    """Trips ``vehicle`` when the vehicle leaves the link's mode (OFFBOARD, MANUAL) or disarms during the run
    (checked every step)."""

    def __init__(self, inner: Any, link: Any, sup: Supervisor) -> None:
        self.inner, self.link, self.sup = inner, link, sup

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def reset(self) -> None:
        self.inner.reset()

    def step(self, t: float, x: np.ndarray, d_hat: np.ndarray) -> Any:
        self.link.poll_status()
        if not self.link.in_control:
            raise self.sup.trip("vehicle", t, f"the vehicle left {self.link.control_mode} or disarmed "
                                              f"({self.link.control_state()})")
        return self.inner.step(t, x, d_hat)


def link_figures(vehicle: LinkVehicle, log: Any, preroll_s: float = 0.0) -> dict[str, Any]:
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
           robot: str, opts: FlyOptions, vehicle_: LinkVehicle, recorded: list[str]) -> dict[str, Any]:
    """The report of a completed run (the validate job's, for the side flown) or, for a stopped one, the
    summary with the cause; both with the supervisor's events."""
    from spaceval.jsonio import to_json
    from spaceval.report.writer import write_outputs

    extra = {"robot": robot, "side": opts.side,
             "stopped": None if stop is None else {"cause": stop.cause, "t": stop.t, "detail": stop.detail},
             "supervisor_events": sup.events,
             "link": {"pose": vehicle_.link.pose_name, **link_figures(vehicle_, log, sc.preroll_s)}}
    if log is not None:
        result = ValidationResult(prepared.mission, ValidateOptions(seed=opts.seed, logs=True, figures=opts.figures),
                                  prepared.plan, prepared.certification, prepared.mapping,
                                  {opts.side: RunResult(sc, log, judge(sc, log))}, plan_source=prepared.plan_source,
                                  extra=extra)
        s = write_outputs(result, out_dir)
    else:
        s = {"mission": prepared.mission.name, "alpha": prepared.plan.alpha, "rho": prepared.plan.rho,
             "underwater": None, "space": None, "verdict": "ABORTED",
             "files": ["summary.json"], **extra}
    for name in recorded:
        if name not in s.setdefault("files", []):
            s["files"].append(name)
    (out_dir / "summary.json").write_text(to_json(s) + "\n", encoding="utf-8")
    return s
