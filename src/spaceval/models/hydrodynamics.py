"""M_uw: the underwater vehicle (Fossen 2021) in control-affine form, in FLU body / z-up world axes.

Equations of motion about the body origin O (state as in :mod:`spaceval.models.control_affine`):

    M_RB ν̇ + C_RB(ν) ν + M_A ν̇_r + C_A(ν_r) ν_r + D(ν_r) ν_r + g(η) = τ + F(η) d,
    ν_r = ν − [R(q)ᵀ v_c; 0],   M = M_RB + M_A,

for a constant, irrotational water current ``v_c`` given in the **world** frame [m/s]. Because v_c is
constant in W, ``d/dt (R(q)ᵀ v_c) = −ω × R(q)ᵀ v_c``, hence ``ν̇_r = ν̇ + [ω × v_c,B; 0]`` and

    M ν̇ = τ + F(η) d − C_RB(ν) ν − M_A [ω × v_c,B; 0] − C_A(ν_r) ν_r − D(ν_r) ν_r − g(η).

Without current this is ``M ν̇ + C(ν) ν + D(ν) ν + g(η) = τ + F(η) d`` with C = C_RB + C_A.

* ``M_RB = [[m I, −m S(r_g)], [m S(r_g), I_g − m S(r_g)²]]`` (I_g the inertia about the CG), M_A from the
  parameters (must be symmetric).
* ``C(ν)`` from a symmetric mass matrix by Fossen (2021) Thm 3.2 (skew-symmetric parametrisation):
  with ``[a; b] = M ν``, ``C(ν) = [[0, −S(a)], [−S(a), −S(b)]]``, i.e. ``C(ν)ν = [ω × a; v × a + ω × b]``.
  Since νᵀC(ν)ν = 0 the Coriolis terms do no work.
* ``D(ν_r) ν_r = diag(D_L) ν_r + diag(D_NL) |ν_r| ∘ ν_r`` (positive coefficients, e.g. X_u, X_u|u|).
* Restoring forces (z-up world, gravity along −z_W, buoyancy along +z_W, ``k_B = R(q)ᵀ e_z`` the world up
  axis in the body): ``g(η) = [(W − B) k_B; (W r_g − B r_b) × k_B]``.

NED/FRD -> FLU/ENU conversion (done once, here and in the platform data): the body axes differ by a
rotation of π about x (y and z flip sign). The diagonal entries of M_A, D_L, D_NL and of the inertia are
invariant under that rotation, so Fossen's tabulated magnitudes are used as they are; offsets (r_g, r_b,
thruster positions) are given directly in FLU (z up, CB above CG has r_b,z > 0); and g(η) is written
above directly in z-up form instead of Fossen's NED expression (which has gravity along +z_n).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from spaceval.models.backend import Backend, ConstMatrix, Vec, cross
from spaceval.models.control_affine import ControlAffineModel
from spaceval.models.params import HydroParams, RigidBodyParams


def skew(a: np.ndarray) -> np.ndarray:
    """S(a) with S(a) b = a × b."""
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def rigid_body_mass_matrix(rigid_body: RigidBodyParams, r_g: np.ndarray) -> np.ndarray:
    """M_RB [6×6] about the body origin, CG at ``r_g`` [m, body]; inertia given about the CG."""
    m = float(rigid_body.mass)
    S = skew(np.asarray(r_g, dtype=float))
    M = np.zeros((6, 6))
    M[:3, :3] = m * np.eye(3)
    M[:3, 3:] = -m * S
    M[3:, :3] = m * S
    M[3:, 3:] = rigid_body.inertia - m * S @ S
    return M


def coriolis_matrix(M: np.ndarray, nu: np.ndarray) -> np.ndarray:
    """C(ν) [6×6] of a symmetric mass matrix (Fossen 2021 Thm 3.2); skew-symmetric for every ν."""
    a, b = np.split(np.asarray(M, float) @ np.asarray(nu, float), 2)
    C = np.zeros((6, 6))
    C[:3, 3:] = -skew(a)
    C[3:, :3] = -skew(a)
    C[3:, 3:] = -skew(b)
    return C


def coriolis_c(M: ConstMatrix, nu: Vec) -> Vec:
    """C(ν) ν for component lists: ``[ω × a; v × a + ω × b]`` with ``[a; b] = M ν``."""
    ab = M.apply(nu)
    a, b = ab[0:3], ab[3:6]
    v, w = nu[0:3], nu[3:6]
    return cross(w, a) + [s + t for s, t in zip(cross(v, a), cross(w, b), strict=True)]


class UnderwaterModel(ControlAffineModel):
    """M_uw (see module docstring): Fossen's vehicle model, FLU body, z-up world.

    Parameters
    ----------
    rigid_body:
        Dry mass [kg] and inertia about the CG [kg·m², body].
    hydro:
        Added mass, damping, weight W [N], buoyancy B [N], r_g and r_b [m, body FLU].
    current_W:
        Constant water current [m/s] in the **world** frame (default none).
    """

    def __init__(self, rigid_body: RigidBodyParams, hydro: HydroParams, current_W: Any = None) -> None:
        self.rigid_body = rigid_body
        self.hydro = hydro
        MA = np.asarray(hydro.added_mass, dtype=float)
        if not np.allclose(MA, MA.T):
            raise ValueError("added mass matrix M_A must be symmetric")
        if np.any(hydro.linear_damping < 0) or np.any(hydro.quadratic_damping < 0):
            raise ValueError("damping coefficients must be non-negative (magnitudes, e.g. X_u = 13.7)")
        self._MRB = ConstMatrix(rigid_body_mass_matrix(rigid_body, hydro.r_g))
        self._MA = ConstMatrix(MA)
        super().__init__(self._MRB.value + MA)
        self._DL = [float(c) for c in hydro.linear_damping]
        self._DNL = [float(c) for c in hydro.quadratic_damping]
        self._W = float(hydro.weight)
        self._B = float(hydro.buoyancy)
        self._rg = [float(c) for c in hydro.r_g]
        self._rb = [float(c) for c in hydro.r_b]
        # restoring torque arm: (W r_g − B r_b)
        self._arm = [self._W * g - self._B * b for g, b in zip(self._rg, self._rb, strict=True)]
        vc = np.zeros(3) if current_W is None else np.asarray(current_W, dtype=float).reshape(3)
        self.current_W = vc
        self._vc = [float(c) for c in vc] if np.any(vc != 0.0) else None

    def with_current(self, current_W: Any) -> UnderwaterModel:
        """The same vehicle in another constant world-frame current [m/s]."""
        return UnderwaterModel(self.rigid_body, self.hydro, current_W)

    @property
    def rigid_body_mass_matrix(self) -> np.ndarray:
        """M_RB [6×6]."""
        return self._MRB.value.copy()

    @property
    def added_mass_matrix(self) -> np.ndarray:
        """M_A [6×6]."""
        return self._MA.value.copy()

    def _drift_wrench_c(self, p: Vec, q: Vec, v: Vec, w: Vec, R: list[Vec], p_dot: Vec, be: Backend) -> Vec:
        if self._vc is None:
            nu_r = v + w
            cor = coriolis_c(self._M, nu_r)
        else:
            vc = self._vc
            vc_B = [R[0][j] * vc[0] + R[1][j] * vc[1] + R[2][j] * vc[2] for j in range(3)]
            nu_r = [v[0] - vc_B[0], v[1] - vc_B[1], v[2] - vc_B[2], *w]
            nu_c_dot = [*cross(w, vc_B), 0.0, 0.0, 0.0]  # ν̇_r − ν̇
            cor = [a + b + c for a, b, c in zip(
                coriolis_c(self._MRB, v + w), self._MA.apply(nu_c_dot), coriolis_c(self._MA, nu_r), strict=True)]
        damp = [(dl + dn * be.fabs(n)) * n for dl, dn, n in zip(self._DL, self._DNL, nu_r, strict=True)]
        k = R[2]  # R(q)ᵀ e_z: world up in body axes
        dW = self._W - self._B
        rest = [dW * k[0], dW * k[1], dW * k[2], *cross(self._arm, k)]
        return [-(a + b + c) for a, b, c in zip(cor, damp, rest, strict=True)]

    def restoring_wrench(self, x: np.ndarray) -> np.ndarray:
        """g(η) [6; N, N·m; body] (it enters the left-hand side: M ν̇ + … + g(η) = τ)."""
        q = np.asarray(x, dtype=float)[..., 3:7]
        w_, x_, y_, z_ = np.moveaxis(q, -1, 0)
        k = np.stack([2.0 * (x_ * z_ - w_ * y_), 2.0 * (y_ * z_ + w_ * x_), 1.0 - 2.0 * (x_ * x_ + y_ * y_)], axis=-1)
        return np.concatenate([(self._W - self._B) * k, np.cross(np.asarray(self._arm), k)], axis=-1)

    def mechanical_energy(self, x: np.ndarray) -> np.ndarray:
        """½ νᵀ M ν + W z_G − B z_B [J] (kinetic with added mass plus hydrostatic potential, no current).

        ``z_G``, ``z_B`` are the world heights of CG and CB; along an unforced trajectory without current it
        can only decrease (damping dissipates, Coriolis and restoring terms are conservative).
        """
        x = np.asarray(x, dtype=float)
        nu = x[..., 7:13]
        kin = 0.5 * np.einsum("...i,ij,...j->...", nu, self._M.value, nu)
        q = x[..., 3:7]
        w_, x_, y_, z_ = np.moveaxis(q, -1, 0)
        k = np.stack([2.0 * (x_ * z_ - w_ * y_), 2.0 * (y_ * z_ + w_ * x_), 1.0 - 2.0 * (x_ * x_ + y_ * y_)], axis=-1)
        z = x[..., 2]
        pot = self._W * (z + k @ np.asarray(self._rg)) - self._B * (z + k @ np.asarray(self._rb))
        return kin + pot
