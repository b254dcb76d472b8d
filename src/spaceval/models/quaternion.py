"""Unit quaternions ``q = [qw, qx, qy, qz]`` (scalar first, Hamilton product), rotating body -> world.

``v_W = R(q) v_B``. Euler angles are roll-pitch-yaw in the ZYX convention: ``R = Rz(yaw) Ry(pitch) Rx(roll)``.

Two layers share one set of formulas:

* ``*_c`` functions act on component lists (see :mod:`spaceval.models.backend`) and are what models use;
* the public functions take a NumPy array of shape ``(4,)``/``(..., 4)`` or a CasADi column ``(4, 1)``
  and return the same kind (NumPy ``(...)`` + trailing dims, or CasADi).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from spaceval.models.backend import CASADI, Backend, Vec, is_symbolic, join_backend, split

# --- component-level formulas (shared by every backend) -------------------------------------


def qmul_c(a: Vec, b: Vec) -> Vec:
    """Hamilton product a ⊗ b of component lists."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return [
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    ]


def rotmat_c(q: Vec) -> list[Vec]:
    """Rows of R(q) (body -> world) for a unit quaternion."""
    w, x, y, z = q
    xx, yy, zz = x * x, y * y, z * z
    xy, xz, yz = x * y, x * z, y * z
    wx, wy, wz = w * x, w * y, w * z
    return [
        [1.0 - 2.0 * (yy + zz), 2.0 * (xy - wz), 2.0 * (xz + wy)],
        [2.0 * (xy + wz), 1.0 - 2.0 * (xx + zz), 2.0 * (yz - wx)],
        [2.0 * (xz - wy), 2.0 * (yz + wx), 1.0 - 2.0 * (xx + yy)],
    ]


def quat_rate_c(q: Vec, w_B: Vec) -> Vec:
    """q̇ = ½ q ⊗ [0, ω_B] [1/s], ω_B in rad/s, body frame."""
    qw, qx, qy, qz = q
    p, r_, s = w_B
    return [
        0.5 * (-qx * p - qy * r_ - qz * s),
        0.5 * (qw * p + qy * s - qz * r_),
        0.5 * (qw * r_ - qx * s + qz * p),
        0.5 * (qw * s + qx * r_ - qy * p),
    ]


def from_euler_c(rpy: Vec, be: Backend) -> Vec:
    """Quaternion of roll-pitch-yaw (ZYX) angles [rad]."""
    r, p, y = rpy
    cr, sr = be.cos(0.5 * r), be.sin(0.5 * r)
    cp, sp = be.cos(0.5 * p), be.sin(0.5 * p)
    cy, sy = be.cos(0.5 * y), be.sin(0.5 * y)
    return [
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    ]


def to_euler_c(q: Vec, be: Backend) -> Vec:
    """Roll-pitch-yaw (ZYX) [rad] of a unit quaternion; pitch in [-π/2, π/2]."""
    w, x, y, z = q
    roll = be.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    pitch = be.asin_clipped(2.0 * (w * y - x * z))
    yaw = be.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return [roll, pitch, yaw]


def euler_rates_to_body_c(rpy: Vec, rates: Vec, be: Backend) -> Vec:
    """Body angular velocity ω_B [rad/s] of ZYX Euler angles [rad] and their rates [rad/s]."""
    r, p = rpy[0], rpy[1]
    dr, dp, dy = rates
    sr, cr, sp, cp = be.sin(r), be.cos(r), be.sin(p), be.cos(p)
    return [dr - sp * dy, cr * dp + sr * cp * dy, -sr * dp + cr * cp * dy]


def normalize_c(q: Vec, be: Backend) -> Vec:
    n = be.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    return [c / n for c in q]


# --- public API: NumPy (…, 4) arrays or CasADi (4, 1) columns -------------------------------


def quat_multiply(a: Any, b: Any) -> Any:
    """Hamilton product ``a ⊗ b``; shapes ``(4,)``, ``(..., 4)`` (broadcast) or CasADi ``(4, 1)``."""
    ac, be_a = split(a, 4)
    bc, be_b = split(b, 4)
    return join_backend(be_a, be_b).stack(qmul_c(ac, bc))


def quat_conjugate(q: Any) -> Any:
    """Conjugate ``[qw, -qx, -qy, -qz]`` (the inverse of a unit quaternion)."""
    c, be = split(q, 4)
    return be.stack([c[0], -c[1], -c[2], -c[3]])


def quat_to_rotmat(q: Any) -> Any:
    """Rotation matrix R(q), body -> world: ``(3, 3)``, ``(..., 3, 3)`` or CasADi ``(3, 3)``."""
    c, be = split(q, 4)
    return be.stack_matrix(rotmat_c(c))


def rotate(q: Any, v_B: Any) -> Any:
    """``R(q) v_B``: a body-frame vector expressed in the world frame."""
    qc, be_q = split(q, 4)
    vc, be_v = split(v_B, 3)
    R = rotmat_c(qc)
    return join_backend(be_q, be_v).stack([R[i][0] * vc[0] + R[i][1] * vc[1] + R[i][2] * vc[2] for i in range(3)])


def rotate_inverse(q: Any, v_W: Any) -> Any:
    """``R(q)ᵀ v_W``: a world-frame vector expressed in the body frame."""
    qc, be_q = split(q, 4)
    vc, be_v = split(v_W, 3)
    R = rotmat_c(qc)
    return join_backend(be_q, be_v).stack([R[0][j] * vc[0] + R[1][j] * vc[1] + R[2][j] * vc[2] for j in range(3)])


def quat_from_euler(rpy: Any) -> Any:
    """Quaternion from roll, pitch, yaw [rad] (ZYX: ``R = Rz(yaw) Ry(pitch) Rx(roll)``)."""
    c, be = split(rpy, 3)
    return be.stack(from_euler_c(c, be))


def quat_to_euler(q: Any) -> Any:
    """Roll, pitch, yaw [rad] (ZYX) of a unit quaternion; roll, yaw in (-π, π], pitch in [-π/2, π/2]."""
    c, be = split(q, 4)
    return be.stack(to_euler_c(c, be))


def euler_rates_to_body(rpy: Any, rates: Any) -> Any:
    """Body angular velocity ω_B [rad/s] from roll-pitch-yaw (ZYX) [rad] and their rates [rad/s]."""
    ac, be_a = split(rpy, 3)
    rc, be_r = split(rates, 3)
    be = join_backend(be_a, be_r)
    return be.stack(euler_rates_to_body_c(ac, rc, be))


def quat_normalize(q: Any) -> Any:
    """``q / |q|``."""
    c, be = split(q, 4)
    return be.stack(normalize_c(c, be))


def quat_canonical(q: Any) -> Any:
    """The same rotation with ``qw >= 0`` (q and −q are the same attitude)."""
    if is_symbolic(q):
        return ca.if_else(q[0] < 0, -q, q)
    arr = np.asarray(q, dtype=float)
    return np.where(arr[..., :1] < 0, -arr, arr)


def quat_rate(q: Any, w_B: Any) -> Any:
    """Quaternion derivative ``½ q ⊗ [0, ω_B]`` [1/s] for body rates ω_B [rad/s]."""
    qc, be_q = split(q, 4)
    wc, be_w = split(w_B, 3)
    return join_backend(be_q, be_w).stack(quat_rate_c(qc, wc))


def quat_angle_between(a: Any, b: Any) -> Any:
    """Rotation angle [rad, 0..π] of ``a⁻¹ ⊗ b`` (the attitude error between a and b)."""
    ac, be_a = split(a, 4)
    bc, be_b = split(b, 4)
    be = join_backend(be_a, be_b)
    d = ac[0] * bc[0] + ac[1] * bc[1] + ac[2] * bc[2] + ac[3] * bc[3]
    if be is CASADI:
        return 2.0 * ca.acos(ca.fmin(1.0, ca.fabs(d)))
    return 2.0 * np.arccos(np.minimum(1.0, np.abs(d)))


def quat_exp(rotvec: np.ndarray) -> np.ndarray:
    """Unit quaternion of the rotation vector ``rotvec`` [rad] (axis × angle), NumPy ``(..., 3)``."""
    r = np.asarray(rotvec, dtype=float)
    angle = np.linalg.norm(r, axis=-1, keepdims=True)
    half = 0.5 * angle
    # sin(a/2)/a -> 1/2 as a -> 0 (Taylor to avoid 0/0)
    k = np.where(angle > 1e-8, np.sin(half) / np.where(angle > 1e-8, angle, 1.0), 0.5 - angle**2 / 48.0)
    return np.concatenate([np.cos(half), k * r], axis=-1)


def quat_log(q: np.ndarray) -> np.ndarray:
    """Rotation vector [rad] of a unit quaternion (the shorter rotation: angle in [0, π]), ``(..., 3)``."""
    qa = np.asarray(quat_canonical(q), dtype=float)
    w = np.clip(qa[..., :1], -1.0, 1.0)
    v = qa[..., 1:]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    angle = 2.0 * np.arctan2(s, w)
    k = np.where(s > 1e-12, angle / np.where(s > 1e-12, s, 1.0), 2.0 / np.maximum(w, 1e-300))
    return k * v
