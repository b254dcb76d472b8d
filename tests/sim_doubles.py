"""Test doubles for the closed-loop runner: a PD controller and a simple disturbance "EKF".

They return the real ``spaceval.control`` output types (``ControlOutput``, ``Estimate``), so the runner is
tested independently of the NMPC and EKF algorithms but against their interfaces.
"""

from __future__ import annotations

import numpy as np

from spaceval.control.ekf import Estimate
from spaceval.control.nmpc import ControlOutput
from spaceval.models.quaternion import quat_conjugate, quat_log, quat_multiply, quat_to_rotmat, rotate_inverse


class ConstantReference:
    """A set-point reference with ``sample(t) -> x_ref (13,)``."""

    def __init__(self, x_ref: np.ndarray) -> None:
        self.x_ref = np.asarray(x_ref, float)

    def sample(self, t: float) -> np.ndarray:
        return self.x_ref.copy()


class PDController:
    """World-frame PD on position and attitude to a set point, minus the disturbance estimate.

    ``u_space`` is the PD wrench; ``u = u_space + bias`` (a stand-in for feedback equivalence) so the two
    are distinguishable in the logs.
    """

    def __init__(self, x_ref: np.ndarray, kp: float = 2.0, kd: float = 4.0, kp_att: float = 0.3,
                 kd_att: float = 0.4, bias: np.ndarray | None = None, planar: bool = False) -> None:
        self.reference = ConstantReference(x_ref)
        self.kp, self.kd, self.kp_att, self.kd_att = kp, kd, kp_att, kd_att
        self.bias = np.zeros(6) if bias is None else np.asarray(bias, float)
        self.planar = planar
        self.calls = 0

    def reset(self) -> None:
        self.calls = 0

    def set_reference(self, reference: ConstantReference) -> None:
        self.reference = reference

    def step(self, t: float, x: np.ndarray, d_hat: np.ndarray) -> ControlOutput:
        self.calls += 1
        xr = self.reference.sample(t)
        q = x[3:7]
        v_W = np.asarray(quat_to_rotmat(q)) @ x[7:10]  # body -> world velocity
        F_W = self.kp * (xr[0:3] - x[0:3]) - self.kd * v_W - d_hat[0:3]
        F_B = rotate_inverse(q, F_W)
        err = quat_log(quat_multiply(quat_conjugate(q), xr[3:7]))
        tau = self.kp_att * err - self.kd_att * x[10:13] - d_hat[3:6]
        u_space = np.concatenate([F_B, tau])
        if self.planar:
            u_space[[2, 3, 4]] = 0.0
        return ControlOutput(u=u_space + self.bias, u_space=u_space, status="ok", solve_time_s=1e-4,
                             iterations=1, fallback=False)


class LowPassEstimator:
    """An EKF-shaped double: ``d_hat`` is a low-passed ``−k·ν`` (deterministic, input-dependent)."""

    def __init__(self, gain: float = 0.1, beta: float = 0.2) -> None:
        self.gain, self.beta = gain, beta
        self.reset()

    def reset(self) -> None:
        self.d = np.zeros(6)
        self.last_u = np.zeros(6)
        self.n = 0

    def update(self, t: float, z: np.ndarray, u: np.ndarray, q: np.ndarray) -> Estimate:
        self.n += 1
        self.last_u = np.asarray(u, float).copy()
        self.d = self.d + self.beta * (-self.gain * np.asarray(z, float) + 0.01 * self.last_u - self.d)
        return Estimate(t=float(t), x=np.concatenate([z, self.d]), P=np.eye(12) * 0.1, d_hat=self.d.copy(),
                        d_cov=np.eye(6) * 0.01, nis=float(z @ z))
