"""Names, angle and attitude helpers every layer shares (it imports nothing from spaceval; NumPy and SciPy).

* :data:`WRENCH_AXES` — the six wrench components ``Fx Fy Fz tx ty tz`` (force [N], torque [N·m]) in the
  order of every 6-vector wrench and disturbance (see DESIGN conventions in ``docs/``); :func:`wrench_label`
  gives the display form (``τx``) for figures.
* :data:`STATE_NAMES` — the 13-state ``[p_W, q (qw qx qy qz), v_B, ω_B]``.
* :func:`wrap_angle`, :func:`euler_branch_near` — angles on the circle, and the ZYX Euler branch of a plan.
* :func:`quat_slerp`, :func:`quat_interp` — attitudes between two samples: slerp (the geodesic of SO(3)), for
  quaternions ``[qw, qx, qy, qz]`` (scalar first, docs/conventions.md), computed with SciPy's
  :class:`~scipy.spatial.transform.Rotation` (``scalar_first=True``).
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

#: Components of a wrench / disturbance 6-vector: force then torque.
WRENCH_AXES: tuple[str, ...] = ("Fx", "Fy", "Fz", "tx", "ty", "tz")

#: Components of the 13-state: position (world), quaternion [qw, qx, qy, qz], body velocity, body rates.
STATE_NAMES: tuple[str, ...] = ("x", "y", "z", "qw", "qx", "qy", "qz", "vx", "vy", "vz", "wx", "wy", "wz")


def wrench_label(axis: str | int) -> str:
    """Display form of a wrench axis (name or index): ``Fx`` … ``τz``."""
    name = WRENCH_AXES[axis] if isinstance(axis, int) else axis
    return "τ" + name[1:] if name.startswith("t") else name


def wrap_angle(a: np.ndarray) -> np.ndarray:
    """Angle(s) [rad] mapped to (-π, π]."""
    w = np.mod(a + np.pi, 2 * np.pi) - np.pi
    return np.where(w == -np.pi, np.pi, w)


def euler_branch_near(rpy: np.ndarray, rpy_ref: np.ndarray) -> np.ndarray:
    """The ZYX Euler angles of the same attitudes as ``rpy`` (n, 3), in the branch nearest ``rpy_ref``.

    ``(r, p, y)`` and ``(r + π, π − p, y + π)`` are the same rotation; a quaternion-to-Euler conversion returns
    pitch in [−π/2, π/2], but a plan may put pitch beyond ±π/2 (the 3-D mission's top view is at pitch π/2).
    Comparing an executed attitude with the plan's Euler angles in the wrong branch would read a flip of π in
    roll and yaw. Each row is returned in the branch whose wrapped L∞ distance to the reference row is
    smaller, with every angle moved to within π of the reference (so differences and region margins are taken
    on the circle).
    """
    rpy = np.asarray(rpy, float)
    ref = np.asarray(rpy_ref, float)
    alt = np.column_stack([rpy[:, 0] + np.pi, np.pi - rpy[:, 1], rpy[:, 2] + np.pi])
    d1 = np.abs(wrap_angle(rpy - ref)).max(axis=1)
    d2 = np.abs(wrap_angle(alt - ref)).max(axis=1)
    best = np.where((d2 < d1)[:, None], alt, rpy)
    return ref + wrap_angle(best - ref)


def quat_slerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray | float) -> np.ndarray:
    """Rows of the spherical linear interpolation from the attitudes ``q0`` to ``q1`` ((n, 4) or (4,), scalar
    first, normalised here) at fractions ``s`` ((n,) or a number; 0 gives ``q0``, 1 ``q1``): the rotation
    ``R(q0) Exp(s · Log(R(q0)ᵀ R(q1)))``, i.e. at the constant rate along the shortest arc between the two attitudes
    (``q1`` and ``−q1`` give the same rotations). Unit quaternions (n, 4), signed into ``q0``'s hemisphere (so a
    sign-continuous series stays sign-continuous)."""
    a = np.atleast_2d(np.asarray(q0, float))
    b = np.atleast_2d(np.asarray(q1, float))
    n = max(a.shape[0], b.shape[0])
    a, b = np.broadcast_to(a, (n, 4)), np.broadcast_to(b, (n, 4))
    frac = np.broadcast_to(np.asarray(s, float).reshape(-1), (n,))
    r0 = Rotation.from_quat(a, scalar_first=True)
    step = (r0.inv() * Rotation.from_quat(b, scalar_first=True)).as_rotvec()  # rotation angle in [0, π]
    q = (r0 * Rotation.from_rotvec(frac[:, None] * step)).as_quat(scalar_first=True)
    return np.where(np.sum(q * a, axis=1, keepdims=True) < 0, -q, q)


def quat_interp(t: np.ndarray, q: np.ndarray, t_new: np.ndarray) -> np.ndarray:
    """The attitudes ``q`` (n, 4, scalar first) sampled at increasing times ``t`` (n,), at the times ``t_new``
    (m,): slerp (:func:`quat_slerp`) between the two samples around each time, the samples themselves at their
    own times, the end samples held outside ``[t_0, t_{n−1}]``."""
    t = np.asarray(t, float)
    q = np.asarray(q, float).reshape(t.size, 4)
    tn = np.clip(np.asarray(t_new, float).reshape(-1), t[0], t[-1])
    if t.size == 1:
        return np.repeat(q, tn.size, axis=0)
    j = np.clip(np.searchsorted(t, tn, side="right") - 1, 0, t.size - 2)
    out = quat_slerp(q[j], q[j + 1], (tn - t[j]) / (t[j + 1] - t[j]))
    at0, at1 = tn == t[j], tn == t[j + 1]
    out[at0], out[at1] = q[j][at0], q[j + 1][at1]
    return out
