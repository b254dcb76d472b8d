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

Real time or lockstep, and the run's length, as :mod:`spaceval.bridge.served` serves every wire: in lockstep the
setpoint that answers the current odometry is the one whose ``timestamp_sample`` equals its stamp (and the
simulated time goes out on ``/clock``); the run counts from the first setpoint in OFFBOARD.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spaceval.bridge import px4_msgs as P
from spaceval.bridge.dds import Participant, Waiter, take_all
from spaceval.bridge.served import STATUS_HZ, ServedVehicle, SilResult
from spaceval.bridge.vehicle import decode_setpoints, odometry_sample

__all__ = ["STATUS_HZ", "SilResult", "SilVehicle"]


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


class SilVehicle(ServedVehicle):
    """See the module docstring. ``scenario``: the run whose plant is served
    (:class:`~spaceval.bridge.served.ServedVehicle`); ``topics``: the namespace and PX4 release spoken."""

    def __init__(self, dds: Participant, topics: P.Px4Topics, scenario: Any, x0: np.ndarray, *,
                 lockstep: bool = False, duration_s: float | None = None, proof_s: float = 1.0,
                 loss_s: float = 1.0) -> None:
        super().__init__(scenario, x0, lockstep=lockstep, duration_s=duration_s)
        self.topics = topics
        self.proof_s, self.loss_s = proof_s, loss_s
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
        self._pol_times: deque[float] = deque(maxlen=64)

    # --- the vehicle's logic ------------------------------------------------------------------------------
    @property
    def offboard(self) -> bool:
        return self.s.armed and self.s.nav == P.NAVIGATION_STATE_OFFBOARD

    @property
    def active(self) -> bool:
        return self.offboard

    @property
    def sample_us(self) -> int:
        return self.s.sp_sample

    @property
    def took_over(self) -> bool:
        return self.s.sp_sample >= 0

    def inputs(self, t: float) -> None:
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

    def command(self) -> np.ndarray:
        if not self.offboard:
            return np.zeros(6)
        return decode_setpoints(self.s.thrust, self.s.torque, self.platform)

    def publish(self, t: float, x_meas: np.ndarray) -> None:
        self.w_odom.write(odometry_sample(x_meas, self._stamp(t)))

    def clock(self, t: float) -> None:
        if self.w_clock is not None:
            self.w_clock.write(P.clock_sample(t))

    def wait(self, timeout_s: float) -> None:
        self._waiter.wait(timeout_s)

    def status(self, t: float) -> None:
        fields = dict(timestamp=self._stamp(t), arming_state=P.ARMING_STATE_ARMED if self.s.armed
                      else P.ARMING_STATE_DISARMED, nav_state=self.s.nav, system_id=1, component_id=1,
                      pre_flight_checks_pass=True)
        self.w_status.write(P.make(self.topics.status_type, **fields))
