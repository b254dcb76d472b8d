"""A PX4 vehicle over DDS: :class:`Px4Link`, what a controller node publishes and reads (the link a
:class:`~spaceval.bridge.link_vehicle.LinkVehicle` drives), and the setpoint and odometry conversions the SIL
vehicle (:mod:`spaceval.bridge.sil`) shares.

Conventions on the wire (PX4, :mod:`spaceval.bridge.px4_msgs`): odometry in NED with the attitude FRD → NED,
world-frame velocity (``VELOCITY_FRAME_NED``) and FRD body rates; setpoints normalised per FRD body axis by the
platform's :attr:`~spaceval.platforms.Platform.setpoint_scales`, clipped to [−1, 1]; stamps in µs. A setpoint's
``timestamp_sample`` is the stamp of the odometry sample it was computed from (what a lockstep vehicle waits for).
The vehicle's odometry must come at the run's simulation rate (``RunRates.sim_hz``: one sample per tick).
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.bridge import px4_msgs as P
from spaceval.bridge.dds import Participant, take_all
from spaceval.errors import SpacevalError
from spaceval.models.frames import body_to_flu, state_from_ned, state_to_ned
from spaceval.platforms.loader import Platform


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
    """The controller's end of a PX4 vehicle on DDS (namespace and release in ``topics``): the link protocol of
    :mod:`spaceval.bridge.link_vehicle` and what :func:`~spaceval.bridge.live.fly_robot` needs around the run
    (proof of life, status, arming and OFFBOARD, zeros, the recording)."""

    #: the mode the vehicle must be in while spaceval flies it
    control_mode = "OFFBOARD"

    def __init__(self, dds: Participant, topics: P.Px4Topics, platform: Platform) -> None:
        from spaceval.bridge.dds import Waiter

        self.topics, self.platform = topics, platform
        self.name = f"px4:{topics.ns or '/'}"
        self.pose_name = topics.odometry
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

    # --- the link protocol (spaceval.bridge.link_vehicle) and fly's needs ---------------------------------------
    def take_poses(self) -> list[tuple[int, np.ndarray, Any]]:
        """New odometry as ``(timestamp_sample µs, 13-state ENU/FLU, message)``."""
        return [(int(m.timestamp_sample), odometry_state(m), m) for m in self.odometry()]

    def wait_pose(self, timeout_s: float) -> None:
        self.odometry_waiter.wait(timeout_s)

    def applied(self, u_flu: np.ndarray) -> np.ndarray:
        """The wrench a setpoint of ``u_flu`` asks for (the supervisor keeps it inside the setpoint range)."""
        return np.asarray(u_flu, float)

    def keepalive(self) -> None:
        """What keeps the vehicle listening while fly waits: the proof of life."""
        self.proof_of_life()

    def arm(self) -> None:
        self.arm_offboard()

    @property
    def in_control(self) -> bool:
        return self.in_offboard

    def control_state(self) -> str:
        s = self.status
        return f"arming state {getattr(s, 'arming_state', '?')}, nav state {getattr(s, 'nav_state', '?')}"

    def release(self) -> None:
        """Nothing to give back: PX4 leaves OFFBOARD by its own failsafe when the proof of life stops."""

    def close(self) -> None:
        """The participant is fly's (closed with it)."""

    def write_recording(self, path: Path, received: list[tuple[float, int, np.ndarray, Any]],
                        mission_start_s: float | None) -> list[str]:
        """``recording.mcap`` (:func:`spaceval.bridge.recording.write_px4`); the files written."""
        from spaceval.bridge.recording import write_px4

        write_px4(path, self, received, mission_start_s)
        return [path.name]
