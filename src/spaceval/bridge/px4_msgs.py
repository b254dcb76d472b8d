"""The ``px4_msgs`` types spaceval speaks, declared field for field, and their ROS 2 / DDS names.

Source of the definitions: PX4's message repository ``px4_msgs``, branch ``release/1.15`` (``msg/*.msg``; the
field order is the wire order; constants are not serialized). Newer releases are handled where spaceval's
messages differ: PX4 ≥ 1.16 publishes the vehicle status on ``fmu/out/vehicle_status_v1`` (``MESSAGE_VERSION``
1: two fields fewer) and PX4 ≥ 1.18 on ``vehicle_status_v4`` (:data:`STATUS_TOPICS`); the other messages here
are unchanged through the release 1.18 branch.

One table, :data:`FIELDS`, is the single source of each type: the Cyclone DDS ``IdlStruct`` (what goes on the
wire, XCDR1 little-endian plain CDR as ROS 2 serializes it; :func:`idl_type`) and the ``.msg`` text (what an MCAP
recording declares as its schema and what ``rosbags`` parses: :func:`msg_text`) are both generated from it, and
the tests compare the two encoders' bytes.

Naming (ROS 2's rmw mapping): the ROS topic ``/<ns>/fmu/in/x`` is the DDS topic ``rt/<ns>/fmu/in/x``
(:func:`dds_topic`), the ROS type ``px4_msgs/msg/X`` the DDS type ``px4_msgs::msg::dds_::X_``.

PX4's uXRCE-DDS client publishes ``fmu/out`` best-effort and transient-local with depth 0, and reads ``fmu/in``
best-effort and volatile: a reader of ``fmu/out`` must be best-effort (:func:`qos`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

#: the px4_msgs release the definitions are read from
PX4_RELEASE = "release/1.15"

# fields in wire order: (name, ROS type); "T[n]" a fixed array
FIELDS: dict[str, tuple[tuple[str, str], ...]] = {
    "VehicleOdometry": (
        ("timestamp", "uint64"), ("timestamp_sample", "uint64"), ("pose_frame", "uint8"),
        ("position", "float32[3]"), ("q", "float32[4]"), ("velocity_frame", "uint8"), ("velocity", "float32[3]"),
        ("angular_velocity", "float32[3]"), ("position_variance", "float32[3]"),
        ("orientation_variance", "float32[3]"), ("velocity_variance", "float32[3]"), ("reset_counter", "uint8"),
        ("quality", "int8")),
    "VehicleStatus": (
        ("timestamp", "uint64"), ("armed_time", "uint64"), ("takeoff_time", "uint64"), ("arming_state", "uint8"),
        ("latest_arming_reason", "uint8"), ("latest_disarming_reason", "uint8"), ("nav_state_timestamp", "uint64"),
        ("nav_state_user_intention", "uint8"), ("nav_state", "uint8"), ("executor_in_charge", "uint8"),
        ("valid_nav_states_mask", "uint32"), ("can_set_nav_states_mask", "uint32"),
        ("failure_detector_status", "uint16"), ("hil_state", "uint8"), ("vehicle_type", "uint8"),
        ("failsafe", "bool"), ("failsafe_and_user_took_over", "bool"), ("failsafe_defer_state", "uint8"),
        ("gcs_connection_lost", "bool"), ("gcs_connection_lost_counter", "uint8"),
        ("high_latency_data_link_lost", "bool"), ("is_vtol", "bool"), ("is_vtol_tailsitter", "bool"),
        ("in_transition_mode", "bool"), ("in_transition_to_fw", "bool"), ("system_type", "uint8"),
        ("system_id", "uint8"), ("component_id", "uint8"), ("safety_button_available", "bool"),
        ("safety_off", "bool"), ("power_input_valid", "bool"), ("usb_connected", "bool"),
        ("open_drone_id_system_present", "bool"), ("open_drone_id_system_healthy", "bool"),
        ("parachute_system_present", "bool"), ("parachute_system_healthy", "bool"),
        ("avoidance_system_required", "bool"), ("avoidance_system_valid", "bool"),
        ("rc_calibration_in_progress", "bool"), ("calibration_enabled", "bool"), ("pre_flight_checks_pass", "bool")),
    "OffboardControlMode": (
        ("timestamp", "uint64"), ("position", "bool"), ("velocity", "bool"), ("acceleration", "bool"),
        ("attitude", "bool"), ("body_rate", "bool"), ("thrust_and_torque", "bool"), ("direct_actuator", "bool")),
    "VehicleThrustSetpoint": (("timestamp", "uint64"), ("timestamp_sample", "uint64"), ("xyz", "float32[3]")),
    "VehicleTorqueSetpoint": (("timestamp", "uint64"), ("timestamp_sample", "uint64"), ("xyz", "float32[3]")),
    "VehicleCommand": (
        ("timestamp", "uint64"), ("param1", "float32"), ("param2", "float32"), ("param3", "float32"),
        ("param4", "float32"), ("param5", "float64"), ("param6", "float64"), ("param7", "float32"),
        ("command", "uint32"), ("target_system", "uint8"), ("target_component", "uint8"),
        ("source_system", "uint8"), ("source_component", "uint16"), ("confirmation", "uint8"),
        ("from_external", "bool")),
    "VehicleCommandAck": (
        ("timestamp", "uint64"), ("command", "uint32"), ("result", "uint8"), ("result_param1", "uint8"),
        ("result_param2", "int32"), ("target_system", "uint8"), ("target_component", "uint16"),
        ("from_external", "bool")),
}

# PX4 1.16 / 1.17: VehicleStatus with MESSAGE_VERSION 1 (on the topic vehicle_status_v1): the two avoidance fields
# removed, the order otherwise the same (the ROS type is still px4_msgs/msg/VehicleStatus)
FIELDS["VehicleStatusV1"] = tuple(f for f in FIELDS["VehicleStatus"]
                                  if f[0] not in ("avoidance_system_required", "avoidance_system_valid"))
#: table key -> the ROS message name (the versioned variants keep their type's name)
MESSAGE_NAME = {"VehicleStatusV1": "VehicleStatus"}

# constants used (px4_msgs release/1.15)
POSE_FRAME_NED = 1
VELOCITY_FRAME_NED = 1
ARMING_STATE_DISARMED = 1
ARMING_STATE_ARMED = 2
NAVIGATION_STATE_MANUAL = 0
NAVIGATION_STATE_OFFBOARD = 14
VEHICLE_CMD_DO_SET_MODE = 176
VEHICLE_CMD_COMPONENT_ARM_DISARM = 400
PX4_CUSTOM_MAIN_MODE_OFFBOARD = 6
VEHICLE_CMD_RESULT_ACCEPTED = 0
VEHICLE_CMD_RESULT_DENIED = 2

#: the vehicle-status topic and its table key by PX4 release (message versioning adds ``_v<N>`` for a version
#: other than 0)
STATUS_TOPICS = {"1.15": "vehicle_status", "1.16": "vehicle_status_v1", "1.17": "vehicle_status_v1"}
STATUS_TYPES = {"1.15": "VehicleStatus", "1.16": "VehicleStatusV1", "1.17": "VehicleStatusV1"}

_IDL_SCALARS = ("uint8", "int8", "uint16", "int16", "uint32", "int32", "uint64", "int64", "float32", "float64")


def ros_type(name: str) -> str:
    """``px4_msgs/msg/<name>`` (of a table key of :data:`FIELDS`)."""
    return f"px4_msgs/msg/{MESSAGE_NAME.get(name, name)}"


def dds_type(name: str) -> str:
    """The DDS type name ROS 2 uses: ``px4_msgs::msg::dds_::<name>_``."""
    return f"px4_msgs::msg::dds_::{MESSAGE_NAME.get(name, name)}_"


def dds_topic(namespace: str, direction: str, topic: str) -> str:
    """``rt/<ns>/fmu/<direction>/<topic>`` (``namespace`` may be empty)."""
    ns = namespace.strip("/")
    return f"rt/{ns + '/' if ns else ''}fmu/{direction}/{topic}"


def ros_topic(namespace: str, direction: str, topic: str) -> str:
    """``/<ns>/fmu/<direction>/<topic>`` (what ``ros2 topic list`` and a bag call it)."""
    return "/" + dds_topic(namespace, direction, topic)[3:]


def msg_text(name: str) -> str:
    """The ``.msg`` definition of ``name`` (fields only), as ``rosbags`` and MCAP's ``ros2msg`` schema read it."""
    return "\n".join(f"{t} {f}" for f, t in FIELDS[name]) + "\n"


_TYPES: dict[str, Any] = {}


def idl_type(name: str) -> Any:
    """The Cyclone DDS ``IdlStruct`` class of ``name`` (final, so XCDR1 as ROS 2 uses; built once)."""
    cls = _TYPES.get(name)
    if cls is not None:
        return cls
    from cyclonedds.idl import make_idl_struct
    from cyclonedds.idl import types as t

    fields: dict[str, Any] = {}
    for f, ty in FIELDS[name]:
        base, _, n = ty.partition("[")
        scalar = bool if base == "bool" else getattr(t, base)
        if base not in _IDL_SCALARS and base != "bool":
            raise ValueError(f"unsupported field type {ty} in {name}")
        fields[f] = t.array[scalar, int(n[:-1])] if n else scalar
    cls = make_idl_struct(f"{name}_", dds_type(name), fields)
    _TYPES[name] = cls
    return cls


def make(name: str, **values: Any) -> Any:
    """A sample of ``name`` with every field zero / False except ``values`` (arrays as lists of floats)."""
    kw: dict[str, Any] = {}
    for f, ty in FIELDS[name]:
        base, _, n = ty.partition("[")
        zero: Any = False if base == "bool" else (0.0 if base.startswith("float") else 0)
        kw[f] = [zero] * int(n[:-1]) if n else zero
    for k, v in values.items():
        if k not in kw:
            raise KeyError(f"{name} has no field {k!r}")
        kw[k] = [float(x) for x in v] if isinstance(kw[k], list) else v
    return idl_type(name)(**kw)


@dataclass(frozen=True)
class Px4Topics:
    """The DDS topics of one vehicle (namespace ``ns``) for a PX4 ``release`` (``1.15``, ``1.16``, ``1.17``)."""

    ns: str = ""
    release: str = "1.15"

    def __post_init__(self) -> None:
        if self.release not in STATUS_TOPICS:
            raise ValueError(f"PX4 release {self.release!r} is not one spaceval knows (known: "
                             f"{', '.join(STATUS_TOPICS)})")

    @property
    def odometry(self) -> str:
        return dds_topic(self.ns, "out", "vehicle_odometry")

    @property
    def status(self) -> str:
        return dds_topic(self.ns, "out", STATUS_TOPICS[self.release])

    @property
    def status_type(self) -> str:
        """The :data:`FIELDS` key of this release's vehicle status."""
        return STATUS_TYPES[self.release]

    @property
    def command_ack(self) -> str:
        return dds_topic(self.ns, "out", "vehicle_command_ack")

    @property
    def offboard_mode(self) -> str:
        return dds_topic(self.ns, "in", "offboard_control_mode")

    @property
    def thrust(self) -> str:
        return dds_topic(self.ns, "in", "vehicle_thrust_setpoint")

    @property
    def torque(self) -> str:
        return dds_topic(self.ns, "in", "vehicle_torque_setpoint")

    @property
    def command(self) -> str:
        return dds_topic(self.ns, "in", "vehicle_command")


# --- the two ROS 2 standard messages the bridge uses besides px4_msgs --------------------------------------
#: the mission's start trigger (the paper's controller node starts on ``std_msgs/Bool`` at /space_validation/start)
START_TOPIC = "/space_validation/start"


def std_bool_type() -> Any:
    """``std_msgs/msg/Bool`` (``bool data``) as a Cyclone DDS type."""
    cls = _TYPES.get("std_msgs/Bool")
    if cls is None:
        from cyclonedds.idl import make_idl_struct

        cls = _TYPES["std_msgs/Bool"] = make_idl_struct("Bool_", "std_msgs::msg::dds_::Bool_", {"data": bool})
    return cls


def clock_type() -> Any:
    """``rosgraph_msgs/msg/Clock`` (``builtin_interfaces/Time clock``: ``int32 sec``, ``uint32 nanosec``), what a
    lockstep vehicle publishes on ``/clock`` for ROS 2 nodes running with ``use_sim_time``."""
    cls = _TYPES.get("rosgraph_msgs/Clock")
    if cls is None:
        from cyclonedds.idl import make_idl_struct
        from cyclonedds.idl import types as t

        time_ = make_idl_struct("Time_", "builtin_interfaces::msg::dds_::Time_", {"sec": t.int32, "nanosec": t.uint32})
        cls = _TYPES["rosgraph_msgs/Clock"] = make_idl_struct("Clock_", "rosgraph_msgs::msg::dds_::Clock_",
                                                              {"clock": time_})
        _TYPES["builtin_interfaces/Time"] = time_
    return cls


def clock_sample(t: float) -> Any:
    """A ``Clock`` at ``t`` [s] of simulated time."""
    cls = clock_type()
    sec = int(t // 1)
    return cls(clock=_TYPES["builtin_interfaces/Time"](sec=sec, nanosec=int(round((t - sec) * 1e9)) % 1_000_000_000))
