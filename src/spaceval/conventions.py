"""Names and angle helpers every layer shares (it imports nothing from spaceval but NumPy).

* :data:`WRENCH_AXES` — the six wrench components ``Fx Fy Fz tx ty tz`` (force [N], torque [N·m]) in the
  order of every 6-vector wrench and disturbance (see DESIGN conventions in ``docs/``); :func:`wrench_label`
  gives the display form (``τx``) for figures.
* :data:`STATE_NAMES` — the 13-state ``[p_W, q (qw qx qy qz), v_B, ω_B]``.
* :func:`wrap_angle`, :func:`euler_branch_near` — angles on the circle, and the ZYX Euler branch of a plan.
"""

from __future__ import annotations

import numpy as np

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
