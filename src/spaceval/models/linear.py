"""M_spL: the linear planning model — decoupled double integrators, discretised with forward Euler.

3-D: state ``[p_W (3) m, θ = (roll, pitch, yaw) (3) rad, v_W (3) m/s, θ̇ (3) rad/s]``, input
``[F (3) N, τ (3) N·m]``; planar: state ``[x, y, yaw, vx, vy, yaw_rate]``, input ``[Fx, Fy, τz]``.
Forces act in the world frame and torques on the Euler angles directly (the paper's simplification
of M_sp: translation and rotation decoupled, ``v̇ = F/m``, ``θ̈ = τ / J_ii`` with J_ii the diagonal of the
inertia). Discrete model ``x_{k+1} = A x_k + B u_k + E d_k`` with ``A = I + Δt Ac``, ``B = Δt Bc``; the
disturbance enters like the input, ``E = B`` and ``K = I`` (Assumption 1).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from spaceval.conventions import WRENCH_AXES
from spaceval.models.backend import is_symbolic
from spaceval.models.params import RigidBodyParams

STATE_NAMES_3D = ("x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "wx", "wy", "wz")
INPUT_NAMES_3D = WRENCH_AXES
STATE_NAMES_PLANAR = ("x", "y", "yaw", "vx", "vy", "wz")
INPUT_NAMES_PLANAR = tuple(WRENCH_AXES[i] for i in (0, 1, 5))


class LinearPlanningModel:
    """Forward-Euler double-integrator planning model (see module docstring).

    Parameters
    ----------
    rigid_body:
        Mass [kg] and inertia [kg·m²]; only m and diag(J) are used.
    dt:
        Knot spacing Δt [s].
    planar:
        The planar (x, y, yaw) subset instead of the full 3-D model.
    """

    def __init__(self, rigid_body: RigidBodyParams, dt: float, planar: bool = False) -> None:
        if not dt > 0:
            raise ValueError("dt must be positive")
        self.rigid_body = rigid_body
        self.dt = float(dt)
        self.planar = planar
        m = float(rigid_body.mass)
        J = np.diag(rigid_body.inertia)
        gains = np.array([1 / m, 1 / m, 1 / J[2]]) if planar else np.concatenate([np.full(3, 1 / m), 1 / J])
        k = gains.size
        self.nx, self.nu, self.nd = 2 * k, k, k
        self.state_names = STATE_NAMES_PLANAR if planar else STATE_NAMES_3D
        self.input_names = INPUT_NAMES_PLANAR if planar else INPUT_NAMES_3D
        self.Ac = np.zeros((2 * k, 2 * k))
        self.Ac[:k, k:] = np.eye(k)
        self.Bc = np.zeros((2 * k, k))
        self.Bc[k:, :] = np.diag(gains)
        self.A = np.eye(2 * k) + self.dt * self.Ac
        self.B = self.dt * self.Bc
        self.E = self.B.copy()
        self.K = np.eye(k)

    def xdot(self, x: Any, u: Any = None, d: Any = None) -> Any:
        """Continuous dynamics ``Ac x + Bc (u + d)``; NumPy ``(n,)``/``(B, n)`` or CasADi column."""
        return self._affine(self.Ac, self.Bc, x, u, d)

    def step(self, x: Any, u: Any = None, d: Any = None) -> Any:
        """One knot: ``A x + B u + E d``; NumPy ``(n,)``/``(B, n)`` or CasADi column."""
        return self._affine(self.A, self.B, x, u, d)

    def _affine(self, A: np.ndarray, B: np.ndarray, x: Any, u: Any, d: Any) -> Any:
        w = None if u is None and d is None else (0 if u is None else u) + (0 if d is None else d)
        if is_symbolic(x) or is_symbolic(w):
            out = ca.mtimes(ca.DM(A), x)
            return out if w is None else out + ca.mtimes(ca.DM(B), w)
        out = np.asarray(x, dtype=float) @ A.T
        return out if w is None else out + np.asarray(w, dtype=float) @ B.T

    def rollout(self, x0: np.ndarray, U: np.ndarray, D: np.ndarray | None = None) -> np.ndarray:
        """Knots ``x_0 … x_N`` for inputs ``U`` ``(N, nu)`` or ``(N, B, nu)``; ``x0`` ``(nx,)`` or ``(B, nx)``.

        Returns ``(N + 1, nx)`` or ``(N + 1, B, nx)``.
        """
        x = np.array(x0, dtype=float)
        W = np.asarray(U, dtype=float) if D is None else np.asarray(U, dtype=float) + np.asarray(D, dtype=float)
        X = np.empty((W.shape[0] + 1, *np.broadcast_shapes(x.shape, (*W.shape[1:-1], self.nx))))
        X[0] = x
        BW = W @ self.B.T
        At = self.A.T
        for k in range(W.shape[0]):
            x = x @ At + BW[k]
            X[k + 1] = x
        return X

    def prediction_matrices(self, N: int) -> tuple[np.ndarray, np.ndarray]:
        """Stacked ``(Φ, Γ)`` with ``[x_1; …; x_N] = Φ x_0 + Γ [u_0; …; u_{N−1}]`` (for QP/MILP planners)."""
        n, m = self.nx, self.nu
        Phi = np.empty((N * n, n))
        Gam = np.zeros((N * n, N * m))
        Ak = np.eye(n)
        powers = [Ak]
        for k in range(N):
            Ak = self.A @ Ak
            powers.append(Ak)
            Phi[k * n : (k + 1) * n] = Ak
        for k in range(N):
            for j in range(k + 1):
                Gam[k * n : (k + 1) * n, j * m : (j + 1) * m] = powers[k - j] @ self.B
        return Phi, Gam
