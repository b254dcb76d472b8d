"""NMPC reference trajectories from plan knots, sampled at the controller's stage times.

A plan gives knots ``t_k`` [s] with pose ``(x, y, z [m], roll, pitch, yaw [rad], Euler ZYX)`` and velocities
``(vx, vy, vz [m/s, world frame], roll, pitch, yaw rates [rad/s])``. :class:`Reference` turns them into the
13-state ``[p_W, q_WB, v_B, ω_B]`` at any time:

* position: cubic Hermite between knots using the knot velocities (so ṗ_ref equals the knot velocity at the
  knots and is continuous); the world velocity is the Hermite derivative;
* attitude: slerp between the knot quaternions (sign-aligned along the plan so the short way is taken);
* feed-forward velocities: ``v_B,ref = R(q_ref)ᵀ v_W,ref`` and ``ω_B,ref`` from the Euler angles and rates
  (``euler_rates_to_body``), the knot values of ω_B interpolated linearly in time;
* before the first knot the first state is held, after the last knot the final pose is held at rest.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from spaceval.models.quaternion import euler_rates_to_body, quat_from_euler, rotate, rotate_inverse


def _slerp(q0: np.ndarray, q1: np.ndarray, s: np.ndarray) -> np.ndarray:
    """Rows of slerp(q0_i, q1_i, s_i) for sign-aligned unit quaternions (n, 4), s in [0, 1]."""
    dot = np.clip(np.sum(q0 * q1, axis=1), -1.0, 1.0)
    theta = np.arccos(dot)
    small = theta < 1e-8
    sin_t = np.where(small, 1.0, np.sin(theta))
    a = np.where(small, 1.0 - s, np.sin((1.0 - s) * theta) / sin_t)
    b = np.where(small, s, np.sin(s * theta) / sin_t)
    q = a[:, None] * q0 + b[:, None] * q1
    return q / np.linalg.norm(q, axis=1, keepdims=True)


class Reference:
    """A state reference ``x_ref(t)`` (13-state) built from knots; see the module docstring.

    Parameters
    ----------
    t:
        Knot times (n,) [s], strictly increasing.
    pos, vel_W:
        Knot positions (n, 3) [m] and world-frame velocities (n, 3) [m/s].
    quat:
        Knot attitudes (n, 4) ``[qw, qx, qy, qz]`` (body → world).
    omega_B:
        Knot body angular velocities (n, 3) [rad/s].
    """

    def __init__(self, t: np.ndarray, pos: np.ndarray, vel_W: np.ndarray, quat: np.ndarray,
                 omega_B: np.ndarray) -> None:
        t = np.asarray(t, dtype=float).ravel()
        if t.size < 1 or (t.size > 1 and np.any(np.diff(t) <= 0)):
            raise ValueError("knot times must be non-empty and strictly increasing")
        self.t = t
        self.pos = np.asarray(pos, dtype=float).reshape(t.size, 3)
        self.vel_W = np.asarray(vel_W, dtype=float).reshape(t.size, 3)
        q = np.asarray(quat, dtype=float).reshape(t.size, 4)
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
        for k in range(1, t.size):  # continuous sign along the plan (shortest slerp arcs)
            if np.dot(q[k], q[k - 1]) < 0:
                q[k] = -q[k]
        self.quat = q
        self.omega_B = np.asarray(omega_B, dtype=float).reshape(t.size, 3)

    # --- constructors -----------------------------------------------------------------------------

    @classmethod
    def from_knots(cls, t: Any, pose6: Any, vel6: Any) -> Reference:
        """From plan knots: ``pose6`` (n, 6) = x y z [m], roll pitch yaw [rad] (ZYX); ``vel6`` (n, 6) = vx vy vz
        [m/s, world], roll/pitch/yaw rates [rad/s]."""
        pose6 = np.atleast_2d(np.asarray(pose6, dtype=float))
        vel6 = np.atleast_2d(np.asarray(vel6, dtype=float))
        q = quat_from_euler(pose6[:, 3:6])
        w = euler_rates_to_body(pose6[:, 3:6], vel6[:, 3:6])
        return cls(np.asarray(t, dtype=float), pose6[:, 0:3], vel6[:, 0:3], q, np.atleast_2d(w))

    @classmethod
    def from_plan(cls, plan: Any) -> Reference:
        """From an object with ``t``, ``pose()`` (n, 6) and ``velocity()`` (n, 6), e.g. a planner's result."""
        return cls.from_knots(plan.t, plan.pose(), plan.velocity())

    @classmethod
    def constant(cls, x: Any) -> Reference:
        """Hold one 13-state ``x`` forever (a set-point; its velocities are used as given)."""
        x = np.asarray(x, dtype=float).reshape(13)
        return cls(np.array([0.0]), x[None, 0:3], rotate(x[3:7], x[7:10])[None], x[None, 3:7], x[None, 10:13])

    # --- evaluation ---------------------------------------------------------------------------------

    @property
    def t_end(self) -> float:
        """Time of the last knot [s]."""
        return float(self.t[-1])

    def states(self, times: Any) -> np.ndarray:
        """Reference states (m, 13) at the given times (m,) [s]."""
        tq = np.atleast_1d(np.asarray(times, dtype=float))
        n = self.t.size
        out = np.zeros((tq.size, 13))
        if n == 1:
            out[:, 0:3] = self.pos[0]
            out[:, 3:7] = self.quat[0]
            out[:, 7:10] = rotate_inverse(self.quat[0], self.vel_W[0])
            out[:, 10:13] = self.omega_B[0]
            return out
        tc = np.clip(tq, self.t[0], self.t[-1])
        i = np.clip(np.searchsorted(self.t, tc, side="right") - 1, 0, n - 2)
        h = self.t[i + 1] - self.t[i]
        s = (tc - self.t[i]) / h
        s2, s3 = s * s, s * s * s
        h00, h10, h01, h11 = 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2
        d00, d10, d01, d11 = 6 * s2 - 6 * s, 3 * s2 - 4 * s + 1, -6 * s2 + 6 * s, 3 * s2 - 2 * s
        p0, p1, v0, v1 = self.pos[i], self.pos[i + 1], self.vel_W[i], self.vel_W[i + 1]
        hh = h[:, None]
        pos = h00[:, None] * p0 + h10[:, None] * hh * v0 + h01[:, None] * p1 + h11[:, None] * hh * v1
        vel = (d00[:, None] * p0 + d01[:, None] * p1) / hh + d10[:, None] * v0 + d11[:, None] * v1
        q = _slerp(self.quat[i], self.quat[i + 1], s)
        w = (1.0 - s)[:, None] * self.omega_B[i] + s[:, None] * self.omega_B[i + 1]
        after = tq > self.t[-1]
        vel[after] = 0.0
        w[after] = 0.0
        before = tq < self.t[0]
        vel[before] = self.vel_W[0]
        out[:, 0:3] = pos
        out[:, 3:7] = q
        out[:, 7:10] = rotate_inverse(q, vel)
        out[:, 10:13] = w
        return out

    def sample(self, t0: float, N: int, dt: float) -> np.ndarray:
        """Reference at the NMPC stage times ``t0 + k dt``, k = 0..N: array (N + 1, 13)."""
        return self.states(t0 + dt * np.arange(N + 1))


__all__ = ["Reference"]
