"""NMPC reference trajectories from plan knots, sampled at the controller's stage times.

A plan gives knots ``t_k`` [s] with pose ``(x, y, z [m], roll, pitch, yaw [rad], Euler ZYX)`` and velocities
``(vx, vy, vz [m/s, world frame], roll, pitch, yaw rates [rad/s])``. :class:`Reference` turns them into the
13-state ``[p_W, q_WB, v_B, ω_B]`` at any time, with one of two interpolations:

``'hermite'`` (default)
    * position: cubic Hermite between knots using the knot velocities (so ṗ_ref equals the knot velocity at
      the knots and is continuous); the world velocity is the Hermite derivative;
    * attitude: slerp between the knot quaternions (sign-aligned along the plan so the short way is taken);
    * velocities: ``v_B,ref = R(q_ref)ᵀ v_W,ref`` and ``ω_B,ref`` from the Euler angles and rates
      (``euler_rates_to_body``), the knot values of ω_B interpolated linearly in time (not the derivative of
      the slerp: the attitude and its rate are not consistent);
    * before the first knot the first state is held, after the last knot the final pose is held at rest.

``'blend'`` (dynamically consistent; what the feed-forward of the validation job uses)
    The piecewise-linear interpolation of the knots (positions on chords, attitudes on slerp arcs: exactly
    what a forward-Euler plan does between its knots, and what the deviation δ is measured against) with
    each corner rounded by a parabolic blend centred on the knot: on ``|t − t_k| < w_kj/2`` component j of
    the velocity changes linearly from the incoming chord's ``c_{k−1,j}`` to the outgoing ``c_{k,j}``
    (constant acceleration ``Δc_kj / w_kj``), elsewhere it is constant. The attitude does the same in the chart
    at the knot, ``q = q_k ⊗ Exp(φ(t))`` with φ the blended rotation vector (``φ = (t − t_k) ω̄`` on the arcs,
    ω̄ = Log(q_k⁻¹ q_{k+1})/h_k), and ``ω_B = J_r(φ) φ̇`` (right Jacobian), so ``q̇ = ½ q ⊗ ω_B`` holds
    exactly. The reference is C¹, its acceleration piecewise constant, and component j leaves the knot
    polyline by at most ``w_kj |Δc_kj| / 8`` (at the knot).

    Widths: ``w_kj = blend · min(h_{k−1}, h_k)`` (h the knot spacings). With ``blend = 1`` the accelerations
    are the plan's own (a forward-Euler plan's ``(v_k − v_{k−1})/h``, applied over ``t_k ± h/2`` instead of
    ``[t_{k−1}, t_k]``). ``corner_tol`` [m or rad] narrows each component's window to ``8·corner_tol/|Δc_kj|``
    where the full window would leave the polyline by more, but not below ``min_blend · min(h_{k−1}, h_k)``
    (so accelerations grow by at most ``blend/min_blend``). The knot velocities are not used (chord velocities
    instead; for a forward-Euler plan they are the same). At rest before the first and after the last knot.

Optional inputs (feed-forward): body-frame wrench knots ``u(t)`` [N, N·m] held constant from each input
knot to the next (``input_hold='zoh'``) or interpolated linearly (``'linear'``), the end values held
outside. :meth:`Reference.stage_inputs` gives their exact average over each NMPC stage (what a zero-order
hold of one stage should apply); :meth:`Reference.with_model_feedforward` computes them from the
reference itself for a model ``M ν̇ = φ(x) + u``: ``u = M ν̇_ref − φ(x_ref)`` averaged over a fine grid
(``M Δν_ref / Δt`` per cell, exact), so a model started on the reference and driven by it follows it.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from spaceval.models.quaternion import (
    euler_rates_to_body,
    quat_conjugate,
    quat_exp,
    quat_from_euler,
    quat_log,
    quat_multiply,
    rotate,
    rotate_inverse,
)

INTERPOLATIONS = ("hermite", "blend")
INPUT_HOLDS = ("zoh", "linear")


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


def _right_jacobian_apply(phi: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rows of ``J_r(φ) v`` (n, 3): the body rate of ``Exp(φ(t))`` for ``φ̇ = v``."""
    th2 = np.einsum("ij,ij->i", phi, phi)
    th = np.sqrt(th2)
    small = th < 1e-4
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(ths)) / (ths * ths))
    b = np.where(small, 1.0 / 6.0 - th2 / 120.0, (ths - np.sin(ths)) / (ths * ths * ths))
    c1 = np.cross(phi, v)
    return v - a[:, None] * c1 + b[:, None] * np.cross(phi, c1)


class Reference:
    """A state reference ``x_ref(t)`` (13-state) built from knots, optionally with input knots; see the module
    docstring.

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
    interpolation:
        ``'hermite'`` or ``'blend'`` (module docstring).
    blend, corner_tol, min_blend:
        ``'blend'`` only: the largest corner blend width as a fraction of the adjacent knot spacing, in (0, 1];
        the corner tolerance [m, rad] (None: every window ``blend``) and the smallest width fraction.
    input_t, inputs, input_hold:
        Optional feed-forward: knot times (m,) [s], body wrenches (m, 6) [N, N·m], ``'zoh'`` or ``'linear'``.
    """

    def __init__(self, t: np.ndarray, pos: np.ndarray, vel_W: np.ndarray, quat: np.ndarray,
                 omega_B: np.ndarray, *, interpolation: str = "hermite", blend: float = 1.0,
                 corner_tol: float | None = None, min_blend: float = 0.1, input_t: Any = None,
                 inputs: Any = None, input_hold: str = "zoh") -> None:
        t = np.asarray(t, dtype=float).ravel()
        if t.size < 1 or (t.size > 1 and np.any(np.diff(t) <= 0)):
            raise ValueError("knot times must be non-empty and strictly increasing")
        if interpolation not in INTERPOLATIONS:
            raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, not {interpolation!r}")
        if not (0.0 < float(min_blend) <= float(blend) <= 1.0):
            raise ValueError(f"need 0 < min_blend ≤ blend ≤ 1, got {min_blend}, {blend}")
        if corner_tol is not None and not corner_tol > 0:
            raise ValueError(f"corner_tol must be positive, got {corner_tol}")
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
        self.interpolation = interpolation
        self.blend, self.min_blend = float(blend), float(min_blend)
        self.corner_tol = None if corner_tol is None else float(corner_tol)
        self._blend_data: tuple[np.ndarray, ...] | None = None
        self.input_t: np.ndarray | None = None
        self.inputs: np.ndarray | None = None
        self.input_hold = input_hold
        if (input_t is None) != (inputs is None):
            raise ValueError("input_t and inputs go together")
        if input_t is not None:
            self._set_inputs(input_t, inputs, input_hold)

    # --- constructors -----------------------------------------------------------------------------

    @classmethod
    def from_knots(cls, t: Any, pose6: Any, vel6: Any, **kwargs: Any) -> Reference:
        """From plan knots: ``pose6`` (n, 6) = x y z [m], roll pitch yaw [rad] (ZYX); ``vel6`` (n, 6) = vx vy vz
        [m/s, world], roll/pitch/yaw rates [rad/s]. ``kwargs``: interpolation settings (see the class)."""
        pose6 = np.atleast_2d(np.asarray(pose6, dtype=float))
        vel6 = np.atleast_2d(np.asarray(vel6, dtype=float))
        q = quat_from_euler(pose6[:, 3:6])
        w = euler_rates_to_body(pose6[:, 3:6], vel6[:, 3:6])
        return cls(np.asarray(t, dtype=float), pose6[:, 0:3], vel6[:, 0:3], q, np.atleast_2d(w), **kwargs)

    @classmethod
    def from_plan(cls, plan: Any, **kwargs: Any) -> Reference:
        """From an object with ``t``, ``pose()`` (n, 6) and ``velocity()`` (n, 6), e.g. a planner's result."""
        return cls.from_knots(plan.t, plan.pose(), plan.velocity(), **kwargs)

    @classmethod
    def constant(cls, x: Any) -> Reference:
        """Hold one 13-state ``x`` forever (a set-point; its velocities are used as given)."""
        x = np.asarray(x, dtype=float).reshape(13)
        return cls(np.array([0.0]), x[None, 0:3], rotate(x[3:7], x[7:10])[None], x[None, 3:7], x[None, 10:13])

    def with_knots(self, t: Any, pos: Any, vel_W: Any, quat: Any, omega_B: Any) -> Reference:
        """A reference with other knots and the same interpolation settings (no inputs)."""
        return Reference(t, pos, vel_W, quat, omega_B, interpolation=self.interpolation, blend=self.blend,
                         corner_tol=self.corner_tol, min_blend=self.min_blend)

    def with_inputs(self, input_t: Any, inputs: Any, input_hold: str = "zoh") -> Reference:
        """This reference with feed-forward input knots (replacing any it had)."""
        ref = self.with_knots(self.t, self.pos, self.vel_W, self.quat, self.omega_B)
        ref._set_inputs(input_t, inputs, input_hold)
        return ref

    def with_model_feedforward(self, model: Any, step: float = 0.01) -> Reference:
        """This reference with the inputs that make ``model`` (any ``ControlAffineModel``: constant mass
        matrix ``M``, drift ``φ(x)``) follow it: on cells of length ≤ ``step`` [s] (grid anchored at the first
        knot, refined at the knots and blend edges, covering the reference from rest to rest), the
        zero-order-hold wrench ``M (ν_ref(b) − ν_ref(a)) / (b − a) − φ(x_ref((a + b)/2))``."""
        if self.t.size == 1:
            x = self.states(self.t[:1])
            u = -np.asarray(model.drift_wrench(x), dtype=float).reshape(1, 6)
            return self.with_inputs(self.t[:1], u)
        h = np.diff(self.t)
        pad = 0.5 * float(h.max()) + 2.0 * step
        t0, t1 = float(self.t[0]) - pad, float(self.t[-1]) + pad
        k0 = int(np.floor((t0 - self.t[0]) / step))
        k1 = int(np.ceil((t1 - self.t[0]) / step))
        grid = [self.t[0] + step * np.arange(k0, k1 + 1), self.t]
        if self.interpolation == "blend":
            w = self._blend()[4]
            grid += [(self.t[:, None] - 0.5 * w).ravel(), (self.t[:, None] + 0.5 * w).ravel()]
        g = np.unique(np.concatenate(grid))
        g = g[np.r_[True, np.diff(g) > 1e-9]]
        X = self.states(g)
        mid = self.states(0.5 * (g[1:] + g[:-1]))
        M = np.asarray(model.mass_matrix, dtype=float)
        acc = np.diff(X[:, 7:13], axis=0) / np.diff(g)[:, None]
        u = acc @ M.T - np.asarray(model.drift_wrench(mid), dtype=float).reshape(-1, 6)
        return self.with_inputs(g, np.vstack([u, u[-1:]]))

    def _set_inputs(self, input_t: Any, inputs: Any, hold: str) -> None:
        if hold not in INPUT_HOLDS:
            raise ValueError(f"input_hold must be one of {INPUT_HOLDS}, not {hold!r}")
        ti = np.asarray(input_t, dtype=float).ravel()
        u = np.asarray(inputs, dtype=float).reshape(ti.size, 6)
        if ti.size < 1 or (ti.size > 1 and np.any(np.diff(ti) <= 0)):
            raise ValueError("input knot times must be non-empty and strictly increasing")
        if not np.all(np.isfinite(u)):
            raise ValueError("input knots must be finite")
        self.input_t, self.inputs, self.input_hold = ti, u, hold
        dt = np.diff(ti)[:, None]
        seg = u[:-1] * dt if hold == "zoh" else 0.5 * (u[:-1] + u[1:]) * dt
        self._u_cum = np.vstack([np.zeros((1, 6)), np.cumsum(seg, axis=0)])  # ∫ u from input_t[0] to knot i

    # --- evaluation ---------------------------------------------------------------------------------

    @property
    def t_end(self) -> float:
        """Time of the last knot [s]."""
        return float(self.t[-1])

    @property
    def has_inputs(self) -> bool:
        return self.inputs is not None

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
        if self.interpolation == "blend":
            return self._states_blend(tq, out)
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

    def _blend(self) -> tuple[np.ndarray, ...]:
        """Chord velocities c (n+1, 3) and rotation rates ω̄ (n+1, 3) (row k: the arc ending at knot k; rows 0
        and n are zero: at rest outside), their jumps at the knots (n, 3) each, blend widths w (n, 6)."""
        if self._blend_data is None:
            h = np.diff(self.t)
            z = np.zeros((1, 3))
            c = np.vstack([z, np.diff(self.pos, axis=0) / h[:, None], z])
            rel = quat_multiply(quat_conjugate(self.quat[:-1]), self.quat[1:])
            om = np.vstack([z, np.asarray(quat_log(rel)) / h[:, None], z])
            dc, dom = np.diff(c, axis=0), np.diff(om, axis=0)
            hk = np.minimum(np.r_[h[0], h], np.r_[h, h[-1]])[:, None]
            w = np.repeat(self.blend * hk, 6, axis=1)
            if self.corner_tol is not None:
                jump = np.abs(np.hstack([dc, dom]))
                with np.errstate(divide="ignore"):
                    w_tol = np.where(jump > 0, 8.0 * self.corner_tol / np.where(jump > 0, jump, 1.0), np.inf)
                w = np.clip(w_tol, self.min_blend * hk, w)
            self._blend_data = (c, om, dc, dom, w)
        return self._blend_data

    def _states_blend(self, tq: np.ndarray, out: np.ndarray) -> np.ndarray:
        c, om, dc, dom, w = self._blend()
        n = self.t.size
        j = np.searchsorted(self.t, tq)
        jl, jr = np.clip(j - 1, 0, n - 1), np.clip(j, 0, n - 1)
        k = np.where(np.abs(tq - self.t[jl]) <= np.abs(self.t[jr] - tq), jl, jr)  # nearest knot
        tau = tq - self.t[k]
        after = (tau >= 0)[:, None]
        wk = w[k]  # (m, 6)
        r = np.minimum(np.abs(tau)[:, None] - 0.5 * wk, 0.0)  # ≤ 0 inside the blend window, 0 outside
        corr = r * r / (2.0 * wk)
        rate = np.where(after, r, -r) / wk
        c_side = np.where(after, c[k + 1], c[k])
        om_side = np.where(after, om[k + 1], om[k])
        dck, domk = dc[k], dom[k]
        pos = self.pos[k] + tau[:, None] * c_side + corr[:, :3] * dck
        vel = c_side + rate[:, :3] * dck
        phi = tau[:, None] * om_side + corr[:, 3:] * domk
        phid = om_side + rate[:, 3:] * domk
        q = quat_multiply(self.quat[k], quat_exp(phi))
        out[:, 0:3] = pos
        out[:, 3:7] = q
        out[:, 7:10] = rotate_inverse(q, vel)
        out[:, 10:13] = _right_jacobian_apply(phi, phid)
        return out

    def sample(self, t0: float, N: int, dt: float) -> np.ndarray:
        """Reference at the NMPC stage times ``t0 + k dt``, k = 0..N: array (N + 1, 13)."""
        return self.states(t0 + dt * np.arange(N + 1))

    def input_values(self, times: Any) -> np.ndarray:
        """Feed-forward wrenches (m, 6) at the given times (zeros without inputs)."""
        tq = np.atleast_1d(np.asarray(times, dtype=float))
        if self.inputs is None:
            return np.zeros((tq.size, 6))
        ti, u = self.input_t, self.inputs
        i = np.clip(np.searchsorted(ti, tq, side="right") - 1, 0, ti.size - 1)
        if self.input_hold == "zoh" or ti.size == 1:
            return u[i].copy()
        i = np.minimum(i, ti.size - 2)
        s = np.clip((tq - ti[i]) / (ti[i + 1] - ti[i]), 0.0, 1.0)[:, None]
        return (1.0 - s) * u[i] + s * u[i + 1]

    def _input_integral(self, tq: np.ndarray) -> np.ndarray:
        """``∫_{input_t[0]}^{t} u`` (m, 6), the end values held outside the input knots."""
        ti, u, C = self.input_t, self.inputs, self._u_cum
        i = np.clip(np.searchsorted(ti, tq, side="right") - 1, 0, ti.size - 1)
        tau = (tq - ti[i])[:, None]
        if self.input_hold == "zoh" or ti.size == 1:
            return C[i] + tau * u[i]
        inner = (i < ti.size - 1) & (tq >= ti[0])
        ii = np.minimum(i, ti.size - 2)
        h = (ti[ii + 1] - ti[ii])[:, None]
        lin = C[ii] + tau * u[ii] + 0.5 * tau * tau / h * (u[ii + 1] - u[ii])
        return np.where(inner[:, None], lin, C[i] + tau * u[i])

    def interval_inputs(self, starts: Any, length: float) -> np.ndarray:
        """Average input over ``[s, s + length]`` for each of ``starts`` (m, 6) (zeros without inputs): the
        feed-forward of a first stage held for ``length`` only, for many start times in one call."""
        s = np.atleast_1d(np.asarray(starts, dtype=float))
        if self.inputs is None:
            return np.zeros((s.size, 6))
        U = self._input_integral(np.concatenate((s, s + length)))
        return (U[s.size:] - U[:s.size]) / length

    def stage_inputs(self, t0: float, N: int, dt: float) -> np.ndarray:
        """Feed-forward per NMPC stage (N, 6): the average input over ``[t0 + k dt, t0 + (k+1) dt]`` (zeros
        without inputs)."""
        if self.inputs is None:
            return np.zeros((N, 6))
        U = self._input_integral(t0 + dt * np.arange(N + 1))
        return (U[1:] - U[:-1]) / dt


__all__ = ["INPUT_HOLDS", "INTERPOLATIONS", "Reference"]
