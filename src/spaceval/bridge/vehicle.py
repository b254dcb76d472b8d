"""A PX4 vehicle over DDS, both ends: :class:`Px4Link` (what a controller node publishes and reads) and
:class:`DdsVehicle`, that link as a :class:`~spaceval.sim.plant.Plant` the closed-loop runner drives — so a live
run steps exactly as a simulated one does (estimators, controller, logging in the runner's order), and only the
transport differs.

Conventions on the wire (PX4, :mod:`spaceval.bridge.px4_msgs`): odometry in NED with the attitude FRD → NED,
world-frame velocity (``VELOCITY_FRAME_NED``) and FRD body rates; setpoints normalised per FRD body axis by the
platform's :attr:`~spaceval.platforms.Platform.setpoint_scales`, clipped to [−1, 1]; stamps in µs. A setpoint's
``timestamp_sample`` is the stamp of the odometry sample it was computed from (what a lockstep vehicle waits for).
The vehicle's odometry must come at the run's simulation rate (``RunRates.sim_hz``: one sample per tick).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from spaceval.bridge import px4_msgs as P
from spaceval.bridge.dds import Participant, take_all
from spaceval.errors import SpacevalError
from spaceval.models.frames import body_to_flu, state_from_ned, state_to_ned
from spaceval.platforms.loader import Platform
from spaceval.sim.plant import StepBlock, StepInfo
from spaceval.sim.sensors import Measurement


def encode_setpoints(u_flu: np.ndarray, platform: Platform) -> tuple[np.ndarray, np.ndarray]:
    """Body wrench ``[F (3) N, τ (3) N·m]`` in FLU -> PX4's normalised thrust and torque setpoints (FRD, clipped
    to [−1, 1])."""
    f_scale, t_scale = platform.setpoint_scales
    w = body_to_flu(np.asarray(u_flu, float))  # FLU -> FRD (an involution)
    return np.clip(w[0:3] / f_scale, -1.0, 1.0), np.clip(w[3:6] / t_scale, -1.0, 1.0)


def decode_setpoints(thrust: np.ndarray, torque: np.ndarray, platform: Platform) -> np.ndarray:
    """The inverse of :func:`encode_setpoints` (within the clip): the FLU body wrench (6,) [N, N·m]."""
    f_scale, t_scale = platform.setpoint_scales
    return body_to_flu(np.concatenate([np.asarray(thrust, float) * f_scale, np.asarray(torque, float) * t_scale]))


def odometry_sample(x: np.ndarray, stamp_us: int) -> Any:
    """spaceval's 13-state (ENU/FLU) as a ``VehicleOdometry`` stamped ``stamp_us``."""
    p, q, v, w = state_to_ned(x)
    nan3 = [math.nan] * 3
    return P.idl_type("VehicleOdometry")(
        timestamp=stamp_us, timestamp_sample=stamp_us, pose_frame=P.POSE_FRAME_NED, position=p.tolist(),
        q=q.tolist(), velocity_frame=P.VELOCITY_FRAME_NED, velocity=v.tolist(), angular_velocity=w.tolist(),
        position_variance=nan3, orientation_variance=nan3, velocity_variance=nan3, reset_counter=0, quality=100)


def odometry_state(msg: Any) -> np.ndarray:
    """A ``VehicleOdometry`` (NED pose, NED velocity, FRD rates) as the 13-state ``[p, q, v_B, ω_B]`` (ENU/FLU);
    :class:`SpacevalError` for frames spaceval does not read or non-finite values."""
    if msg.pose_frame != P.POSE_FRAME_NED or msg.velocity_frame != P.VELOCITY_FRAME_NED:
        raise SpacevalError(f"odometry in pose frame {msg.pose_frame} / velocity frame {msg.velocity_frame}: "
                            "spaceval reads NED pose and NED velocity (frames 1 and 1)")
    x = state_from_ned(np.asarray(msg.position, float), np.asarray(msg.q, float), np.asarray(msg.velocity, float),
                       np.asarray(msg.angular_velocity, float))
    if not np.all(np.isfinite(x)):
        raise SpacevalError(f"odometry at {msg.timestamp_sample} µs is not finite: {x.tolist()}")
    return x


class Px4Link:
    """The controller's end of a PX4 vehicle on DDS (namespace and release in ``topics``)."""

    def __init__(self, dds: Participant, topics: P.Px4Topics, platform: Platform) -> None:
        from spaceval.bridge.dds import Waiter

        self.topics, self.platform = topics, platform
        self.w_mode = dds.writer(topics.offboard_mode, "OffboardControlMode", "px4_in")
        self.w_thrust = dds.writer(topics.thrust, "VehicleThrustSetpoint", "px4_in")
        self.w_torque = dds.writer(topics.torque, "VehicleTorqueSetpoint", "px4_in")
        self.w_cmd = dds.writer(topics.command, "VehicleCommand", "px4_in")
        self.r_odom = dds.reader(topics.odometry, "VehicleOdometry", "px4_out")
        self.r_status = dds.reader(topics.status, topics.status_type, "px4_out")
        self.odometry_waiter = Waiter(dds, [self.r_odom])
        self.status: Any = None
        self.sent: list[tuple[float, str, Any]] = []  # (wall time, topic, sample): what was published

    def _write(self, writer: Any, topic: str, sample: Any) -> None:
        writer.write(sample)
        self.sent.append((time.time(), topic, sample))

    def proof_of_life(self, stamp_us: int = 0) -> None:
        """``OffboardControlMode`` with ``thrust_and_torque`` (PX4 needs it at ≥ 2 Hz to stay in OFFBOARD)."""
        self._write(self.w_mode, self.topics.offboard_mode,
                    P.make("OffboardControlMode", timestamp=stamp_us, thrust_and_torque=True))

    def setpoint(self, u_flu: np.ndarray, stamp_us: int, sample_us: int) -> None:
        """Proof of life, then the thrust and torque setpoints of the FLU wrench ``u_flu``."""
        thrust, torque = encode_setpoints(u_flu, self.platform)
        self.proof_of_life(stamp_us)
        self._write(self.w_thrust, self.topics.thrust, P.make("VehicleThrustSetpoint", timestamp=stamp_us,
                                                              timestamp_sample=sample_us, xyz=thrust))
        self._write(self.w_torque, self.topics.torque, P.make("VehicleTorqueSetpoint", timestamp=stamp_us,
                                                              timestamp_sample=sample_us, xyz=torque))

    def zero(self, stamp_us: int = 0, sample_us: int = 0) -> None:
        """Zero setpoints (three times: best-effort links drop samples)."""
        for _ in range(3):
            self.setpoint(np.zeros(6), stamp_us, sample_us)

    def command(self, command: int, param1: float = 0.0, param2: float = 0.0) -> None:
        """A ``VehicleCommand`` as PX4's commander accepts it (target and source system and component 1)."""
        self._write(self.w_cmd, self.topics.command,
                    P.make("VehicleCommand", command=command, param1=param1, param2=param2, target_system=1,
                           target_component=1, source_system=1, source_component=1, from_external=True))

    def arm_offboard(self) -> None:
        """Switch to OFFBOARD (``DO_SET_MODE`` 1, 6) and arm (``ARM_DISARM`` 1)."""
        self.command(P.VEHICLE_CMD_DO_SET_MODE, 1.0, float(P.PX4_CUSTOM_MAIN_MODE_OFFBOARD))
        self.command(P.VEHICLE_CMD_COMPONENT_ARM_DISARM, 1.0)

    def poll_status(self) -> Any:
        got = take_all(self.r_status)
        if got:
            self.status = got[-1]
        return self.status

    @property
    def in_offboard(self) -> bool:
        s = self.status
        return s is not None and s.arming_state == P.ARMING_STATE_ARMED and s.nav_state == P.NAVIGATION_STATE_OFFBOARD

    def odometry(self) -> list[Any]:
        return take_all(self.r_odom)


@dataclass
class _Sample:
    stamp_us: int
    x: np.ndarray
    recv: float = 0.0  # time.perf_counter() when it was taken from the reader


class DdsVehicle:
    """:class:`Px4Link` as a :class:`~spaceval.sim.plant.Plant` (see the module docstring). There is no truth on
    a real vehicle: ``state`` (and the log's ``x_true``) is the measured odometry; ``applied`` is the wrench
    commanded; thruster forces and the true disturbance are unknown (zeros and NaN).

    ``stale_s``: wall time without a new sample after which :meth:`advance` calls ``on_stale`` (the supervisor's
    trip); ``check`` (``t, x``) is called for every sample received (the supervisor's geofence), ``received``
    keeps every odometry message with its wall time (for the recording)."""

    def __init__(self, link: Px4Link, platform: Platform, sim_hz: float, stale_s: float = 0.2,
                 on_stale: Any = None, start_timeout_s: float = 10.0) -> None:
        self.link, self.platform = link, platform
        self.name = f"px4:{link.topics.ns or '/'}"
        self.dt = 1.0 / sim_hz
        self.stale_s, self.on_stale, self.start_timeout_s = stale_s, on_stale, start_timeout_s
        self.config = None
        self._t0_us: int | None = None
        self._last: _Sample | None = None
        self._queue: list[_Sample] = []
        self._u = np.zeros(6)
        self.received: list[tuple[float, Any]] = []
        #: per setpoint sent: (perf_counter when the odometry it answers was taken, perf_counter when sent)
        self.turnaround: list[tuple[float, float]] = []

    # --- the Plant protocol ----------------------------------------------------------------------------------
    @property
    def n_thrusters(self) -> int:
        return self.platform.thrusters.count

    @property
    def t(self) -> float:
        return 0.0 if self._last is None else self._time(self._last.stamp_us)

    @property
    def state(self) -> np.ndarray:
        assert self._last is not None
        return self._last.x.copy()

    @property
    def info(self) -> StepInfo:
        m = self.n_thrusters
        nan6 = np.full(6, math.nan)
        return StepInfo(self.t, self._u.copy(), self._u.copy(), self._u.copy(), np.zeros(m), np.zeros(m), False,
                        nan6, nan6)

    def measure(self) -> Measurement:
        x = self.state
        return Measurement(self.t, x[0:3], x[3:7], x[7:13])

    def reset(self, x0: np.ndarray, seed: int | None = None) -> Measurement:
        """Wait for the vehicle's first odometry (the robot is where it is: ``x0`` is not imposed)."""
        deadline = time.monotonic() + self.start_timeout_s
        self._fill()
        while not self._queue and time.monotonic() < deadline:
            time.sleep(0.002)
            self._fill()
        if not self._queue:
            raise SpacevalError(f"no odometry from the vehicle on {self.link.topics.odometry} within "
                                f"{self.start_timeout_s:g} s")
        first = self._queue.pop(-1)  # the newest: older ones are history before the run
        self._queue.clear()
        self._t0_us = first.stamp_us
        self._last = first
        return self.measure()

    def step(self, u_cmd: np.ndarray, duration: float) -> None:
        self.advance(u_cmd, int(round(duration / self.dt)))

    def advance(self, u_cmd: np.ndarray, n: int) -> StepBlock:
        """Send ``u_cmd`` (stamped with the latest sample) and return the next ``n`` ticks: each tick holds the
        newest sample stamped at or before it (sample-and-hold, as a plant's sensor does), and the block ends
        once a sample at or past its last tick has arrived (a lost or late sample is held over, not waited for)."""
        assert self._last is not None and self._t0_us is not None
        self._u = np.asarray(u_cmd, float).copy()
        now_us = self._last.stamp_us
        self.link.setpoint(self._u, now_us, now_us)
        self.turnaround.append((self._last.recv, time.perf_counter()))
        dt_us = self.dt * 1e6
        ticks_us = now_us + dt_us * np.arange(1, n + 1)
        half = 0.5 * dt_us
        got: list[_Sample] = []
        waited = time.monotonic()
        while not got or got[-1].stamp_us < ticks_us[-1] - half:
            if self._queue:
                got.append(self._queue.pop(0))
                waited = time.monotonic()
                continue
            if not self._fill():
                if time.monotonic() - waited > self.stale_s:
                    if self.on_stale is not None:
                        self.on_stale(self.t, f"no odometry for {self.stale_s:g} s on {self.link.topics.odometry}")
                    raise SpacevalError(f"no odometry for {self.stale_s:g} s")
                self.link.odometry_waiter.wait(0.005)
        stamps = np.array([g.stamp_us for g in got])
        idx = np.searchsorted(stamps, ticks_us + half, side="right") - 1  # newest at or before each tick
        rows = [got[i] if i >= 0 else self._last for i in idx]
        self._last = got[-1]
        t = (ticks_us - self._t0_us) * 1e-6
        X = np.array([r.x for r in rows])
        t_meas = np.array([self._time(r.stamp_us) for r in rows])
        m = self.n_thrusters
        nan = np.full((n, 6), math.nan)
        return StepBlock(t=t, x=X, x_meas=X, t_meas=t_meas, applied=np.repeat(self._u[None, :], n, 0),
                         thruster_forces=np.zeros((n, m)), disturbance=nan, disturbance_equivalent=nan.copy(),
                         commanded=self._u.copy(), achieved=self._u.copy(), thruster_commands=np.zeros(m),
                         saturated=False)

    def has_odometry(self) -> bool:
        """Whether any odometry has arrived (taking what is there now)."""
        self._fill()
        return bool(self._queue) or self._last is not None

    @property
    def start_stamp_s(self) -> float | None:
        """The vehicle-clock stamp [s] of the run's first odometry sample (None before :meth:`reset`)."""
        return None if self._t0_us is None else self._t0_us * 1e-6

    # --- internals --------------------------------------------------------------------------------------------
    def _time(self, stamp_us: int) -> float:
        return (stamp_us - (self._t0_us or 0)) * 1e-6

    def _fill(self) -> bool:
        """Move newly received odometry into the queue (in stamp order, duplicates dropped); True if any."""
        got = False
        last = self._queue[-1].stamp_us if self._queue else (self._last.stamp_us if self._last else -1)
        for msg in self.link.odometry():
            self.received.append((time.time(), msg))
            s = int(msg.timestamp_sample)
            if s <= last:
                continue
            self._queue.append(_Sample(s, odometry_state(msg), time.perf_counter()))
            last = s
            got = True
        return got
