"""A PD controller with feedback equivalence: the plugin a lab would start from.

Fly it with ``spaceval validate missions/planar.yaml --controller underwater=examples/controllers/pd.py:make
--controller space=examples/controllers/pd.py:make`` (or name it in a mission's ``controllers:`` block, or
``fly(scenario, controller="examples/controllers/pd.py:make")`` from Python). docs/controllers.md explains
the context it is built from.

The law, on the spacecraft model M_sp (mass m, inertia J), at the measured state x = [p, q, v_B, ω_B]:

    F_W = m (ω_p² (p_ref − p) + 2 ζ ω_p (v_ref,W − v_W))            position PD, world frame
    τ_B = J (ω_a² e_R + 2 ζ ω_a (ω_ref − ω_B))                       attitude PD, e_R = Log(q⁻¹ ⊗ q_ref)
    u_sp = u_ff(t) + [R(q)ᵀ F_W; τ_B] − K(x) d̂                       feed-forward and the estimate cancelled

(``u_ff``: the reference's M_sp wrench, ``K(x) d̂ = [R(q)ᵀ F̂_d; τ̂_d]``). So each axis of M_sp in closed loop is
a mass–spring–damper with natural frequency ω and damping ζ: a constant force F that the controller does not
cancel leaves the steady-state error ``F / (m ω_p²)`` (tested against the closed loop). Underwater the
spacecraft wrench goes through the feedback-equivalence law of the context (eq. 19), ``u_uw = u_{sp→uw}(x,
u_sp)``, so the BlueROV2 moves as M_sp would; the applied wrench is clipped to the robot's box U.

Parameters (``params:`` in the mission, or keyword arguments of :func:`make` when called from Python):
``omega_pos`` [rad/s] (default 0.8), ``omega_att`` [rad/s] (1.5), ``zeta`` (0.9), ``cancel_disturbance``
(true: subtract K(x) d̂), ``feedforward`` (true: add the reference's wrench).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from spaceval.models.quaternion import quat_conjugate, quat_log, quat_multiply, quat_to_rotmat
from spaceval.validation.controllers import ControllerContext, Wrench

DEFAULTS = {"omega_pos": 0.8, "omega_att": 1.5, "zeta": 0.9, "cancel_disturbance": True, "feedforward": True}


class PDController:
    """PD + feedback equivalence (see the module docstring); ``step`` returns the applied wrench ``u`` and the
    spacecraft wrench ``u_space`` it came from."""

    def __init__(self, context: ControllerContext, omega_pos: float, omega_att: float, zeta: float,
                 cancel_disturbance: bool, feedforward: bool) -> None:
        for name, v in (("omega_pos", omega_pos), ("omega_att", omega_att), ("zeta", zeta)):
            if not (isinstance(v, (int, float)) and v > 0):
                raise ValueError(f"{name} must be a positive number, got {v!r}")
        rb = context.space_platform.rigid_body
        self.m = float(rb.mass)
        self.J = np.asarray(rb.inertia, float)
        self.kp_pos, self.kd_pos = omega_pos**2, 2.0 * zeta * omega_pos
        self.kp_att, self.kd_att = omega_att**2, 2.0 * zeta * omega_att
        self.cancel = bool(cancel_disturbance)
        self.feedforward = bool(feedforward) and context.reference.has_inputs
        self.reference = context.reference
        self.fe = context.feedback_equivalence  # None on a space run
        self.lo, self.hi = (np.asarray(a, float) for a in context.U)
        # a planar robot acts on (Fx, Fy, τz) only
        self.axes = np.zeros(6, bool)
        self.axes[list(context.platform.wrench_axes if context.role == "space" else range(6))] = True

    def reset(self) -> None:
        """Nothing to forget: the law has no memory."""

    def spacecraft_wrench(self, t: float, x: np.ndarray, d_hat: np.ndarray) -> np.ndarray:
        """u_sp (6,) [N, N·m, body frame] at time ``t`` [s, run time] from the state ``x`` (13,)."""
        r = self.reference.states(np.array([t]))[0]
        R = np.asarray(quat_to_rotmat(x[3:7]), float)
        R_ref = np.asarray(quat_to_rotmat(r[3:7]), float)
        F_W = self.m * (self.kp_pos * (r[0:3] - x[0:3]) + self.kd_pos * (R_ref @ r[7:10] - R @ x[7:10]))
        e_R = quat_log(quat_multiply(quat_conjugate(x[3:7]), r[3:7]))
        tau = self.J @ (self.kp_att * np.asarray(e_R, float) + self.kd_att * (r[10:13] - x[10:13]))
        u = np.concatenate([R.T @ F_W, tau])
        if self.feedforward:
            u = u + self.reference.input_values(np.array([t]))[0]
        if self.cancel:
            u = u - np.concatenate([R.T @ d_hat[0:3], d_hat[3:6]])
        return u

    def step(self, t: float, x: np.ndarray, d_hat: np.ndarray) -> Wrench:
        u_sp = self.spacecraft_wrench(t, x, np.asarray(d_hat, float))
        u = np.asarray(self.fe(x, u_sp), float).reshape(6) if self.fe is not None else u_sp.copy()
        u = np.where(self.axes, np.clip(u, self.lo, self.hi), 0.0)
        return Wrench(u=u, u_space=u_sp if self.fe is not None else u.copy())


def make(context: ControllerContext, **overrides: Any) -> PDController:
    """The factory spaceval calls: ``context.params`` (and, from Python, ``overrides``) over :data:`DEFAULTS`."""
    params = {**DEFAULTS, **dict(context.params), **overrides}
    unknown = sorted(set(params) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"unknown parameter(s) {', '.join(unknown)} (known: {', '.join(DEFAULTS)})")
    return PDController(context, **params)
