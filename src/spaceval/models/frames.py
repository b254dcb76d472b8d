"""NED/FRD ↔ ENU/FLU, in one place: the recordings (bags in NED), the PX4 bridge (``px4_msgs`` in NED/FRD) and
the log readers all convert here, never ad hoc.

spaceval's world frame W is ENU-like (z up) and its body frame B is FLU (docs/conventions.md); PX4 uses NED
(x north, y east, z down) and FRD (x forward, y right, z down). As MAVROS converts (REP-103):
``p_ENU = R_EN p_NED``, ``v_FLU = R_BF v_FRD``, ``R_WB(ENU/FLU) = R_EN R_WB(NED/FRD) R_BF``; every map here is
its own inverse (``R_EN`` and ``R_BF`` are symmetric involutions), so one function converts both ways.
"""

from __future__ import annotations

import math

import numpy as np

from spaceval.models.quaternion import quat_multiply

R_EN = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
R_BF = np.diag([1.0, -1.0, -1.0])
Q_EN = np.array([0.0, math.sqrt(0.5), math.sqrt(0.5), 0.0])  # R_EN as a quaternion: π about (1, 1, 0)/√2
Q_BF = np.array([0.0, 1.0, 0.0, 0.0])  # R_BF: π about x
WORLD_FRAMES = ("enu", "ned")
BODY_FRAMES = ("flu", "frd")


def quat_to_enu(q: np.ndarray) -> np.ndarray:
    """Attitudes ``[qw, qx, qy, qz]`` (n, 4) or (4,) rotating FRD into NED, as rotating FLU into ENU (``qw ≥ 0``);
    an involution. ``Q_EN ⊗ q ⊗ Q_BF`` written out (the bridge converts every odometry sample)."""
    q = np.asarray(q, float)
    if q.ndim == 1:
        w, x, y, z = q
        s = math.sqrt(0.5)
        # (0, s, s, 0) ⊗ (w, x, y, z) ⊗ (0, 1, 0, 0), expanded
        out = np.array([-s * (w + z), -s * (x + y), s * (y - x), s * (z - w)])
        n = math.sqrt(float(out @ out))
        out = out / n
        return -out if out[0] < 0 else out
    out = np.asarray(quat_multiply(quat_multiply(Q_EN, q), Q_BF), float)
    out = out / np.linalg.norm(out, axis=-1, keepdims=True)
    return np.where(out[..., :1] < 0, -out, out)


def pose_to_enu(pose: np.ndarray) -> np.ndarray:
    """Poses ``[p, q]`` (n, 7) given in NED/FRD, as ENU/FLU (the project's W and B); an involution."""
    pose = np.asarray(pose, float)
    return np.column_stack([pose[:, 0:3] @ R_EN.T, quat_to_enu(pose[:, 3:7])])


def body_to_flu(v: np.ndarray) -> np.ndarray:
    """Body vectors stacked as (n, 3k) (or one (3k,)) in FRD, as FLU (y and z negated in every triple); an
    involution (FLU → FRD too)."""
    v = np.array(v, float)
    flat = v.reshape(-1, v.shape[-1])
    for k in range(flat.shape[1] // 3):
        flat[:, 3 * k + 1: 3 * k + 3] *= -1.0
    return flat.reshape(v.shape)


def world_to_enu(v: np.ndarray) -> np.ndarray:
    """World vectors (…, 3) in NED as ENU (x and y swapped, z negated); an involution."""
    return np.asarray(v, float) @ R_EN.T


def state_to_ned(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """spaceval's 13-state ``[p_W, q_WB, v_B, ω_B]`` (ENU/FLU) as PX4's odometry quantities: position (NED),
    attitude q (FRD → NED), velocity (NED, world frame) and angular velocity (FRD)."""
    from spaceval.models.quaternion import rotate

    x = np.asarray(x, float)
    v_W = np.asarray(rotate(x[3:7], x[7:10]), float)
    return world_to_enu(x[0:3]), quat_to_enu(x[3:7]), world_to_enu(v_W), body_to_flu(x[10:13])


def state_from_ned(position: np.ndarray, q: np.ndarray, velocity_ned: np.ndarray,
                   angular_velocity_frd: np.ndarray) -> np.ndarray:
    """The inverse of :func:`state_to_ned`: PX4's odometry (position and velocity in NED, q FRD → NED, body rates
    in FRD) as spaceval's 13-state ``[p_W, q_WB, v_B, ω_B]`` (ENU/FLU)."""
    from spaceval.models.quaternion import rotate_inverse

    q_enu = quat_to_enu(q)
    v_B = np.asarray(rotate_inverse(q_enu, world_to_enu(velocity_ned)), float)
    return np.concatenate([world_to_enu(position), q_enu, v_B, body_to_flu(angular_velocity_frd)])
