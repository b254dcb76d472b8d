"""spaceval's plant as a PX4-like vehicle on DDS (``spaceval sil``): a lab's controller node — or ``spaceval fly`` —
flies against the simulated BlueROV2, ATMOS or CubeSat exactly as against the robot.

The vehicle publishes ``fmu/out/vehicle_odometry`` at the simulation rate (its sensor's measurement: noise,
delay and all), ``fmu/out/vehicle_status`` at 5 Hz and ``fmu/out/vehicle_command_ack``; it reads
``fmu/in/offboard_control_mode``, ``vehicle_thrust_setpoint``, ``vehicle_torque_setpoint`` and
``vehicle_command``. As PX4 does:

* arming (``VehicleCommand`` 400, param1 1/0) and OFFBOARD (176, param1 1, param2 6) are commands; OFFBOARD is
  accepted only after the proof of life (``OffboardControlMode`` with ``thrust_and_torque``) has streamed for
  ``proof_s`` (1 s) and is current;
* setpoints act only while armed and in OFFBOARD; otherwise the thrusters are off;
* the failsafe: in OFFBOARD, a proof of life older than ``loss_s`` (PX4's ``COM_OF_LOSS_T``, 1 s) leaves
  OFFBOARD (the vehicle holds with its thrusters off) and is recorded.

Real time (default): one simulation tick per ``dt`` of wall time, the latest setpoint held. ``lockstep``: the
simulation advances one control period at a time, when the setpoint computed from the current odometry arrives
(its ``timestamp_sample`` equals the odometry's stamp); while it waits, time stands still and the current odometry
is repeated. Either way the run ends ``duration_s`` of simulated time after the first setpoint in OFFBOARD (counted from
the odometry it answered)
(before that, in real time, the robot drifts with its thrusters off, as a real one would), on ``stop()`` or a
signal; what was simulated (true states, applied wrenches, events) is returned by :meth:`SilVehicle.serve`.
"""

from __future__ import annotations

import math
import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spaceval.bridge import px4_msgs as P
from spaceval.bridge.dds import Participant, Waiter, take_all
from spaceval.bridge.vehicle import decode_setpoints, odometry_sample
from spaceval.sim.registry import make_plant

STATUS_HZ = 5.0


@dataclass
class SilResult:
    """What a served run simulated: tick times ``t`` (n,), true states ``x_true`` (n, 13), measured states
    ``x_meas`` (n, 13), applied commands ``u`` (n, 6) (held over the interval ending at each tick), the
    vehicle's ``events`` (arming, mode changes, failsafes) and why it ended (``end``)."""

    t: np.ndarray
    x_true: np.ndarray
    x_meas: np.ndarray
    u: np.ndarray
    events: list[dict[str, Any]]
    end: str
    #: wall time [s] from the controller's first setpoint to the end (the served run), and the simulated time in it
    served_wall_s: float = math.nan
    served_sim_s: float = math.nan

    def as_dict(self) -> dict[str, Any]:
        return {"ticks": int(self.t.size), "t_end": float(self.t[-1]) if self.t.size else 0.0,
                "events": self.events, "end": self.end, "served_wall_s": self.served_wall_s,
                "served_sim_s": self.served_sim_s,
                "realtime_factor": self.served_sim_s / self.served_wall_s if self.served_wall_s > 0 else None}


@dataclass
class _State:
    armed: bool = False
    nav: int = P.NAVIGATION_STATE_MANUAL
    pol_first: float | None = None  # wall time the current proof-of-life stream started
    pol_last: float | None = None
    thrust: np.ndarray = field(default_factory=lambda: np.zeros(3))
    torque: np.ndarray = field(default_factory=lambda: np.zeros(3))
    sp_sample: int = -1  # timestamp_sample of the latest thrust and torque pair
    thrust_sample: int = -2
    torque_sample: int = -3


class SilVehicle:
    """See the module docstring. ``scenario``: the run whose plant is served (its platform, plant configuration,
    start state and rates: :func:`~spaceval.validation.scenario.underwater_scenario` / ``space_scenario`` of the
    mission and plan); ``topics``: the namespace and PX4 release spoken."""

    def __init__(self, dds: Participant, topics: P.Px4Topics, scenario: Any, x0: np.ndarray, *,
                 lockstep: bool = False, duration_s: float | None = None, proof_s: float = 1.0, loss_s: float = 1.0,
                 lockstep_timeout_s: float | None = None) -> None:
        self.topics, self.sc, self.x0 = topics, scenario, np.asarray(x0, float)
        self.platform = scenario.platform
        self.lockstep = lockstep
        self.rates = scenario.rates
        self.dt = 1.0 / self.rates.sim_hz
        self.kc = self.rates.ticks["control"]
        self.duration_s = duration_s
        self.proof_s, self.loss_s = proof_s, loss_s
        self.lockstep_timeout_s = lockstep_timeout_s
        self.w_odom = dds.writer(topics.odometry, "VehicleOdometry", "px4_out")
        self.w_status = dds.writer(topics.status, topics.status_type, "px4_out")
        self.w_ack = dds.writer(topics.command_ack, "VehicleCommandAck", "px4_out")
        self.r_mode = dds.reader(topics.offboard_mode, "OffboardControlMode", "px4_in")
        self.r_thrust = dds.reader(topics.thrust, "VehicleThrustSetpoint", "px4_in")
        self.r_torque = dds.reader(topics.torque, "VehicleTorqueSetpoint", "px4_in")
        self.r_cmd = dds.reader(topics.command, "VehicleCommand", "px4_in")
        self._waiter = Waiter(dds, [self.r_thrust, self.r_torque, self.r_cmd, self.r_mode])
        # lockstep: the simulated time on /clock, for ROS 2 nodes running with use_sim_time
        self.w_clock = dds.writer("rt/clock", P.clock_type(), "px4_in") if lockstep else None
        self.s = _State()
        self.events: list[dict[str, Any]] = []
        self._stop: str | None = None
        self._pol_times: deque[float] = deque(maxlen=64)

    def stop(self, why: str = "stopped") -> None:
        """End :meth:`serve` at its next tick (thread- and signal-safe)."""
        self._stop = why

    # --- the vehicle's logic ------------------------------------------------------------------------------
    def _event(self, t: float, what: str, detail: str = "") -> None:
        self.events.append({"t": float(t), "event": what, "detail": detail, "wall": time.time()})

    @property
    def offboard(self) -> bool:
        return self.s.armed and self.s.nav == P.NAVIGATION_STATE_OFFBOARD

    def _inputs(self, t: float) -> None:
        now = time.monotonic()
        s = self.s
        for m in take_all(self.r_mode):
            if m.thrust_and_torque:
                if s.pol_last is None or now - s.pol_last > self.loss_s:
                    s.pol_first = now
                s.pol_last = now
        for m in take_all(self.r_thrust):
            s.thrust, s.thrust_sample = np.asarray(m.xyz, float), int(m.timestamp_sample)
        for m in take_all(self.r_torque):
            s.torque, s.torque_sample = np.asarray(m.xyz, float), int(m.timestamp_sample)
        if s.thrust_sample == s.torque_sample:
            s.sp_sample = s.thrust_sample
        for c in take_all(self.r_cmd):
            self._command(t, c, now)
        if self.offboard and (s.pol_last is None or now - s.pol_last > self.loss_s):
            s.nav = P.NAVIGATION_STATE_MANUAL
            self._event(t, "failsafe", f"offboard proof of life lost for more than {self.loss_s:g} s: OFFBOARD "
                                       "left, thrusters off")

    def _command(self, t: float, c: Any, now: float) -> None:
        s = self.s
        result = P.VEHICLE_CMD_RESULT_ACCEPTED
        if c.command == P.VEHICLE_CMD_COMPONENT_ARM_DISARM:
            s.armed = c.param1 >= 0.5
            if not s.armed:
                s.nav = P.NAVIGATION_STATE_MANUAL
            self._event(t, "armed" if s.armed else "disarmed")
        elif c.command == P.VEHICLE_CMD_DO_SET_MODE:
            if int(c.param2) == P.PX4_CUSTOM_MAIN_MODE_OFFBOARD:
                streaming = (s.pol_first is not None and s.pol_last is not None and now - s.pol_last <= self.loss_s
                             and now - s.pol_first >= self.proof_s)
                if streaming:
                    s.nav = P.NAVIGATION_STATE_OFFBOARD
                    self._event(t, "offboard")
                else:
                    result = P.VEHICLE_CMD_RESULT_DENIED
                    self._event(t, "offboard denied", f"no proof of life for {self.proof_s:g} s yet")
            else:
                s.nav = P.NAVIGATION_STATE_MANUAL
                self._event(t, "mode", f"main mode {int(c.param2)}")
        else:
            result = P.VEHICLE_CMD_RESULT_DENIED
        self.w_ack.write(P.make("VehicleCommandAck", timestamp=self._stamp(t), command=c.command, result=result,
                                target_system=c.source_system, target_component=c.source_component))

    def _u(self) -> np.ndarray:
        if not self.offboard:
            return np.zeros(6)
        return decode_setpoints(self.s.thrust, self.s.torque, self.platform)

    @staticmethod
    def _stamp(t: float) -> int:
        return int(round(t * 1e6))

    def _status(self, t: float) -> None:
        fields = dict(timestamp=self._stamp(t), arming_state=P.ARMING_STATE_ARMED if self.s.armed
                      else P.ARMING_STATE_DISARMED, nav_state=self.s.nav, system_id=1, component_id=1,
                      pre_flight_checks_pass=True)
        self.w_status.write(P.make(self.topics.status_type, **fields))

    # --- serving --------------------------------------------------------------------------------------------
    def serve(self) -> SilResult:
        """Run the vehicle until ``duration_s`` of simulated time, :meth:`stop` or an exception; returns what it
        simulated. The thrusters are off whenever the vehicle is not armed and in OFFBOARD."""
        plant = make_plant(self.sc.plant, self.platform)
        plant.reset(self.x0, self.sc.seed)
        plant.advance(np.zeros(6), self.kc)  # load the plant's compiled code now, not within the first setpoint's
        plant.reset(self.x0, self.sc.seed)  # time budget; reset(x0, seed) restores every state and random stream
        n_run = math.inf if self.duration_s is None else int(round(self.duration_s / self.dt))
        n_end: float = math.inf  # set when the vehicle first enters OFFBOARD
        k = 0
        ts, xt, xm, us = [0.0], [plant.state.copy()], [plant.measure().x.copy()], [np.zeros(6)]
        status_every = max(1, int(round(self.rates.sim_hz / STATUS_HZ)))
        next_wall = time.monotonic()
        last_pub = -math.inf
        end = "duration"
        served: tuple[float, int] | None = None
        wall_end = math.nan
        try:
            self.w_odom.write(odometry_sample(xm[-1], self._stamp(0.0)))
            self._status(0.0)
            while k < n_end:
                if self._stop is not None:
                    end = self._stop
                    break
                t = k * self.dt
                self._inputs(t)
                if n_end == math.inf and self.offboard and self.s.sp_sample >= 0:
                    # the controller took over: its run's stamps count from the odometry it answered
                    k0 = min(k, int(round(self.s.sp_sample * 1e-6 / self.dt)))
                    n_end = k0 + n_run
                    served = (time.monotonic(), k)
                if self.lockstep:
                    if not (self.offboard and self.s.sp_sample == self._stamp(t)):
                        now = time.monotonic()
                        if now - last_pub > 0.05:  # time stands still: repeat the current odometry and status
                            self.w_odom.write(odometry_sample(xm[-1], self._stamp(t)))
                            self._status(t)
                            last_pub = now
                        self._waiter.wait(0.01)
                        continue
                    n = int(min(self.kc, n_end - k))
                else:
                    n = 1
                u = self._u()
                blk = plant.advance(u, n)
                for j in range(n):
                    k += 1
                    ts.append(k * self.dt)
                    xt.append(blk.x[j].copy())
                    xm.append(blk.x_meas[j].copy())
                    us.append(u.copy())
                    if self.w_clock is not None:
                        self.w_clock.write(P.clock_sample(k * self.dt))
                    self.w_odom.write(odometry_sample(blk.x_meas[j], self._stamp(k * self.dt)))
                    if k % status_every == 0:
                        self._status(k * self.dt)
                last_pub = time.monotonic()
                if not self.lockstep:
                    next_wall += self.dt
                    pause = next_wall - time.monotonic()
                    if pause > 0:
                        time.sleep(pause)
            wall_end = time.monotonic()
            # linger: the last samples must reach a best-effort reader before the writer goes away
            linger = time.monotonic() + 0.5
            while time.monotonic() < linger:
                self.w_odom.write(odometry_sample(xm[-1], self._stamp(k * self.dt)))
                time.sleep(0.05)
        except KeyboardInterrupt:
            end = "signal"
        if served is not None and math.isnan(wall_end):
            wall_end = time.monotonic()
        sw, ss = ((wall_end - served[0], (k - served[1]) * self.dt) if served is not None else (math.nan, math.nan))
        return SilResult(np.array(ts), np.array(xt), np.array(xm), np.array(us), self.events, end, sw, ss)
