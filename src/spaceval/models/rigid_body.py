"""M_sp: the free-flying space robot as a 6-DoF rigid body, optionally in CW relative orbital motion.

Body origin at the centre of gravity, so ``M = blkdiag(m I₃, J)``. Equations (body frame FLU, world z up):

    ṗ_W = R(q) v_B,      q̇ = ½ q ⊗ [0, ω_B],
    m v̇_B = F_B + R(q)ᵀ F_d − m ω_B × v_B  [+ m R(q)ᵀ a_CW(p_W, ṗ_W)],
    J ω̇_B = τ_B + τ_d − ω_B × J ω_B                                  (no orbit),
    J ω̇_B = τ_B + τ_d − (ω_B + Ω_B) × J (ω_B + Ω_B) + J (ω_B × Ω_B)  (orbit, Hill frame),

The ``ω × v`` transport term is there because v_B is a body-frame velocity; ``ω × Jω`` is the gyroscopic
torque. With ``orbit`` given, world W is the Hill frame of that circular orbit (x radial, y along-track,
z orbit normal; see :mod:`spaceval.models.orbital`) and the CW acceleration is added to the drift.

Attitude in the rotating Hill frame: ``q`` is the attitude relative to the Hill frame H and ``ω_B`` the body
rate relative to H (what a sensor in the Hill frame measures, what the planner's angles differentiate to).
H itself turns at the mean motion n about its z axis (n ≈ 1.06e-3 rad/s at 700 km), so the inertial rate is
``ω_B + Ω_B`` with ``Ω_B = R(q)ᵀ [0, 0, n]``; Euler's equation holds for the inertial rate, and since Ω is
constant in H its body-frame derivative is ``−ω_B × Ω_B``, which gives the second form above. The terms are
small (``n |ω| J ≲ 7e-5 N·m`` at the planner's rate limit π/8 rad/s against τ̄_d = 0.01 N·m) but not
negligible open loop: over a 90 s slew they turn into centiradians of attitude. They are on by default with an
orbit (``hill_rotation=True``); the translational CW equations already take v_B relative to H.
"""

from __future__ import annotations

import numpy as np

from spaceval.models.backend import Backend, ConstMatrix, Vec, cross
from spaceval.models.control_affine import ControlAffineModel
from spaceval.models.orbital import cw_acceleration_c
from spaceval.models.params import OrbitParams, RigidBodyParams
from spaceval.models.quaternion import rotate


class SpaceRobotModel(ControlAffineModel):
    """M_sp in control-affine form (see module docstring).

    Parameters
    ----------
    rigid_body:
        Mass [kg] and inertia about the CG [kg·m², body].
    orbit:
        If given, the drift gains the Clohessy–Wiltshire acceleration of this circular orbit
        (world = Hill frame: x radial, y along-track, z orbit normal).
    hill_rotation:
        With an orbit: include the Hill frame's rotation in the attitude equation (module docstring);
        ``False`` neglects it (ω_B then obeys the inertial Euler equation although it is relative to H).
    """

    def __init__(self, rigid_body: RigidBodyParams, orbit: OrbitParams | None = None,
                 hill_rotation: bool = True) -> None:
        self.rigid_body = rigid_body
        self.orbit = orbit
        self.hill_rotation = bool(hill_rotation) and orbit is not None
        self._m = float(rigid_body.mass)
        self._J = ConstMatrix(rigid_body.inertia)
        self._n = orbit.mean_motion if orbit is not None else None
        M = np.zeros((6, 6))
        M[:3, :3] = self._m * np.eye(3)
        M[3:, 3:] = rigid_body.inertia
        super().__init__(M)

    @property
    def mean_motion(self) -> float | None:
        """CW mean motion n [rad/s], or None without orbital terms."""
        return self._n

    def _drift_wrench_c(self, p: Vec, q: Vec, v: Vec, w: Vec, R: list[Vec], p_dot: Vec, be: Backend) -> Vec:
        m = self._m
        wxv = cross(w, v)
        force = [-m * c for c in wxv]
        if self._n is not None:
            a = cw_acceleration_c(p, p_dot, self._n)  # world (Hill) frame
            a_B = [R[0][j] * a[0] + R[1][j] * a[1] + R[2][j] * a[2] for j in range(3)]
            force = [fi + m * ai for fi, ai in zip(force, a_B, strict=True)]
        if self.hill_rotation:
            n = self._n
            Om = [R[2][0] * n, R[2][1] * n, R[2][2] * n]  # Hill rate in the body frame, R(q)ᵀ [0, 0, n]
            wi = [a + b for a, b in zip(w, Om, strict=True)]  # inertial body rate
            gyro = cross(wi, self._J.apply(wi))
            transport = self._J.apply(cross(w, Om))
            torque = [t - g for g, t in zip(gyro, transport, strict=True)]
        else:
            Jw = self._J.apply(w)
            torque = [-c for c in cross(w, Jw)]
        return force + torque

    def kinetic_energy(self, x: np.ndarray) -> np.ndarray:
        """½ m |v|² + ½ ωᵀ J ω [J] for x of shape (13,) or (B, 13)."""
        x = np.asarray(x, dtype=float)
        v, w = x[..., 7:10], x[..., 10:13]
        return 0.5 * self._m * np.sum(v * v, axis=-1) + 0.5 * np.einsum("...i,ij,...j->...", w, self._J.value, w)

    def angular_momentum_world(self, x: np.ndarray) -> np.ndarray:
        """World-frame angular momentum about the CG, R(q) J ω [kg·m²/s]."""
        x = np.asarray(x, dtype=float)
        return rotate(x[..., 3:7], x[..., 10:13] @ self._J.value.T)

    def linear_momentum_world(self, x: np.ndarray) -> np.ndarray:
        """World-frame linear momentum m R(q) v [kg·m/s]."""
        x = np.asarray(x, dtype=float)
        return self._m * rotate(x[..., 3:7], x[..., 7:10])
