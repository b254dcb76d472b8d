"""The PX4 bridge's wire format and frames: the declared px4_msgs types against an independent CDR encoder
(rosbags), the NED/FRD ↔ ENU/FLU conversions against their definitions, and a loopback DDS round trip."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from spaceval.bridge import px4_msgs as P
from spaceval.models.frames import quat_to_enu, state_from_ned, state_to_ned
from spaceval.models.quaternion import quat_from_euler, quat_to_rotmat


def _typestore(name: str):
    ts = get_typestore(Stores.EMPTY)
    ts.register(get_types_from_msg(P.msg_text(name), P.ros_type(name)))
    return ts


def _random_values(name: str, rng: np.random.Generator) -> dict:
    out = {}
    for f, ty in P.FIELDS[name]:
        base, _, n = ty.partition("[")
        k = int(n[:-1]) if n else None
        if base == "bool":
            v = [bool(b) for b in rng.integers(0, 2, k)] if k else bool(rng.integers(0, 2))
        elif base.startswith("float"):
            v = rng.normal(size=k).astype(np.float32 if base == "float32" else np.float64) if k else \
                float(np.float32(rng.normal())) if base == "float32" else float(rng.normal())
        else:
            info = np.iinfo(getattr(np, base))
            v = rng.integers(info.min, info.max, size=k, dtype=getattr(np, base), endpoint=True) if k else \
                int(rng.integers(info.min, info.max, endpoint=True, dtype=getattr(np, base)))
        out[f] = v
    return out


@pytest.mark.parametrize("name", sorted(P.FIELDS))
def test_declared_types_serialize_byte_for_byte_as_rosbags_does(name) -> None:
    rng = np.random.default_rng(abs(hash(name)) % 2**32)
    ts = _typestore(name)
    cls = ts.types[P.ros_type(name)]
    for _ in range(5):
        vals = _random_values(name, rng)
        ours = P.idl_type(name)(**{k: (list(v) if isinstance(v, np.ndarray) else v) for k, v in vals.items()})
        theirs = cls(**{k: (np.asarray(v) if isinstance(v, (list, np.ndarray)) else v) for k, v in vals.items()})
        a, b = ours.serialize(), bytes(ts.serialize_cdr(theirs, P.ros_type(name)))
        assert a[:4] == b"\x00\x01\x00\x00"  # XCDR1 little endian, as ROS 2
        assert a == b, name
        back = P.idl_type(name).deserialize(b)
        assert back == ours


def test_names_follow_ros2_and_px4() -> None:
    t = P.Px4Topics("itrl_rov_1", "1.15")
    assert t.odometry == "rt/itrl_rov_1/fmu/out/vehicle_odometry"
    assert t.thrust == "rt/itrl_rov_1/fmu/in/vehicle_thrust_setpoint"
    assert P.Px4Topics("", "1.16").status == "rt/fmu/out/vehicle_status_v1"
    assert P.dds_type("VehicleStatusV1") == "px4_msgs::msg::dds_::VehicleStatus_"
    assert P.ros_topic("pop", "in", "offboard_control_mode") == "/pop/fmu/in/offboard_control_mode"
    with pytest.raises(ValueError):
        P.Px4Topics("x", "1.99")


def test_frames_against_their_definitions() -> None:
    rng = np.random.default_rng(3)
    for _ in range(20):
        rpy = rng.uniform(-np.pi, np.pi, 3) * np.array([1, 0.45, 1])
        q = np.asarray(quat_from_euler(rpy))
        x = np.concatenate([rng.normal(size=3), q, rng.normal(size=3), rng.normal(size=3)])
        p_ned, q_ned, v_ned, w_frd = state_to_ned(x)
        # definitions: NED = (y, x, −z) of ENU; FRD = (x, −y, −z) of FLU; R_NED_FRD = R_EN R_ENU_FLU R_BF
        assert np.allclose(p_ned, [x[1], x[0], -x[2]])
        assert np.allclose(w_frd, [x[10], -x[11], -x[12]])
        R = np.asarray(quat_to_rotmat(x[3:7]))
        R_EN = np.array([[0, 1, 0], [1, 0, 0], [0, 0, -1.0]])
        R_BF = np.diag([1, -1, -1.0])
        assert np.allclose(np.asarray(quat_to_rotmat(q_ned)), R_EN @ R @ R_BF, atol=1e-12)
        v_W = R @ x[7:10]
        assert np.allclose(v_ned, R_EN @ v_W)
        back = state_from_ned(p_ned, q_ned, v_ned, w_frd)
        qx = x[3:7] if x[3] >= 0 else -x[3:7]
        assert np.allclose(back[0:3], x[0:3]) and np.allclose(back[3:7], qx) and np.allclose(back[7:], x[7:])
        assert np.allclose(quat_to_enu(quat_to_enu(x[3:7])), qx)  # an involution


def test_a_sample_crosses_dds_on_loopback() -> None:
    import time

    from spaceval.bridge.dds import Participant, take_all, use_loopback

    use_loopback()
    dom = int(np.random.default_rng().integers(1, 200))
    a, b = Participant(dom), Participant(dom)
    topics = P.Px4Topics("t", "1.15")
    w = a.writer(topics.odometry, "VehicleOdometry", "px4_out")
    r = b.reader(topics.odometry, "VehicleOdometry", "px4_out")
    got = []
    deadline = time.monotonic() + 10.0
    while not got and time.monotonic() < deadline:
        w.write(P.make("VehicleOdometry", timestamp=42, position=[1.0, 2.0, 3.0], q=[1, 0, 0, 0]))
        time.sleep(0.05)
        got = take_all(r)
    assert got and got[-1].timestamp == 42 and list(got[-1].position) == [1.0, 2.0, 3.0]
    a.close()
    b.close()
