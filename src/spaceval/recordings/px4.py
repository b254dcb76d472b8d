"""PX4's messages as spaceval's signals, in one place for every reader of them (ROS 2 bags of ``px4_msgs`` in
:mod:`spaceval.recordings.bag`, PX4's own ULog in :mod:`spaceval.recordings.ulog`).

* ``VehicleOdometry`` (``vehicle_odometry``, ``vehicle_visual_odometry``, ``vehicle_mocap_odometry``): NED
  position, attitude FRD → NED, velocity in NED (``velocity_frame`` 1) and FRD body rates → spaceval's pose
  ``[p_W, q_WB]`` and body twist ``[v_B, ω_B]`` in ENU/FLU (:func:`odometry_enu`);
* ``VehicleThrustSetpoint`` + ``VehicleTorqueSetpoint``: normalised FRD setpoints, paired by ``timestamp_sample`` and
  scaled by the platform's setpoint scales → the FLU body wrench (:func:`pair_setpoints`);
* ``ActuatorMotors``: per motor a normalised thrust in [−1, 1] (PX4's definition: 1 the maximum positive thrust,
  −1 the maximum negative, NaN a stopped motor) → thruster forces [N] through the platform's thruster limits
  (:func:`motor_forces`), which the allocation turns into the wrench.

Frames through :mod:`spaceval.models.frames` (docs/conventions.md); every function here is pure numbers, the
readers name files and topics in their errors.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from spaceval.models.frames import body_to_flu
from spaceval.recordings.autopilot import ned_odometry_enu

#: PX4's ``pose_frame`` / ``velocity_frame`` value of NED (the only one spaceval reads)
FRAME_NED = 1


#: a ``VehicleOdometry``'s quantities as spaceval's pose and twist (generic NED/FRD odometry: one conversion)
odometry_enu = ned_odometry_enu


def check_odometry_frames(pose_frame: int, velocity_frame: int) -> None:
    """``ValueError`` unless the odometry is NED pose and NED velocity (PX4's frames 1 and 1)."""
    if pose_frame != FRAME_NED or velocity_frame != FRAME_NED:
        raise ValueError(f"odometry in pose frame {pose_frame} / velocity frame {velocity_frame}: spaceval reads "
                         "NED pose and NED velocity (frames 1 and 1)")


def pair_setpoints(thrust_t: Any, thrust: Any, torque_t: Any, torque: Any, scales: Any
                   ) -> tuple[list[int], np.ndarray]:
    """Each thrust setpoint with the torque setpoint of the same ``timestamp_sample`` (the last of repeats of a
    stamp), times the setpoint scales ``(thrust (3) N, torque (3) N·m)``, FRD → FLU.

    ``thrust_t``/``torque_t``: the stamps (any integer unit, compared exactly); ``thrust``/``torque`` (n, 3).
    Returns the indices of the thrust setpoints kept (sorted by stamp) and their FLU wrenches (k, 6); a thrust
    setpoint without a torque setpoint of its stamp is left out (none paired: an empty list)."""
    torque_by_t = {int(t): v for t, v in zip(torque_t, torque, strict=True)}
    f_scale, t_scale = (np.asarray(s, float) for s in scales)
    last: dict[int, int] = {}
    for i, t in enumerate(thrust_t):
        if int(t) in torque_by_t:
            last[int(t)] = i
    ts = sorted(last)
    keep = [last[t] for t in ts]
    if not keep:
        return [], np.zeros((0, 6))
    w = np.column_stack([np.asarray(thrust, float)[keep] * f_scale,
                         np.asarray([torque_by_t[t] for t in ts], float) * t_scale])
    return keep, body_to_flu(w)


def motor_forces(control: np.ndarray, thruster_min: np.ndarray, thruster_max: np.ndarray) -> np.ndarray:
    """``ActuatorMotors.control`` (n, k ≥ m) as thruster forces (n, m) [N] of the platform's m thrusters, in the
    platform file's thruster order: ``c · max`` for ``c ≥ 0``, ``c · |min|`` for ``c < 0`` (1 is the thruster's
    largest forward force, −1 its largest reverse force), NaN (a stopped motor) 0. ``ValueError`` for fewer than
    m controls, a control set (not NaN) beyond the m-th, or one outside [−1, 1]."""
    c = np.atleast_2d(np.asarray(control, float))
    m = int(np.asarray(thruster_max).size)
    if c.shape[1] < m:
        raise ValueError(f"{c.shape[1]} motor controls, the platform has {m} thrusters")
    extra = np.isfinite(c[:, m:])
    if extra.any():
        k, j = np.argwhere(extra)[0]
        raise ValueError(f"control[{m + j}] = {c[k, m + j]:g} is set, but the platform has {m} thrusters "
                         f"(control[0..{m - 1}])")
    c = c[:, :m]
    big = np.isfinite(c) & (np.abs(c) > 1.0 + 1e-6)
    if big.any():
        k, j = np.argwhere(big)[0]
        raise ValueError(f"control[{j}] = {c[k, j]:g} is outside PX4's range [-1, 1]")
    c = np.where(np.isfinite(c), c, 0.0)
    return np.where(c >= 0, c * np.asarray(thruster_max, float), c * np.abs(np.asarray(thruster_min, float)))
