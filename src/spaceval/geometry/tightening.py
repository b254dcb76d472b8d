"""Robust constraint tightening ``U ⊖ α K D`` by support functions, and the robustness degree α_max.

For ``U = {u : H u ≤ b}`` and the zero-centred box ``D = [−D̄, D̄]``, the Pontryagin difference is exact:

    U ⊖ α K D = {u : H u ≤ b̌},   b̌_i = b_i − α s_i,   s_i = h_{αKD}(h_i) / α = Σ_j |(Kᵀ h_i)_j| D̄_j,

because the support function of the box image ``K D`` in direction ``h`` is ``Σ_j |(Kᵀh)_j| D̄_j``. (The
paper prints ``K^{-T}``; the support function of ``K D`` needs ``Kᵀ``, as used here.) The coefficients
``s = |H K| D̄`` are linear in the constraint data, so b̌ is linear in α (MILP-friendly), and work for a
state-dependent ``K(x)`` such as the space model's ``K(q) = blkdiag(R(q)ᵀ, I₃)`` (docs/conventions.md), numerically
(NumPy) and symbolically (CasADi ``SX``/``MX``/``DM`` for K, α or b).

``alpha_max(u, …)`` is the largest α with ``u ∈ U ⊖ α K D``: ``min_i (b_i − h_iᵀ u) / s_i`` over the rows
with ``s_i > 0``; ``+inf`` if no row has ``s_i > 0``. Decision for ``u ∉ U``: the same formula is returned,
so the value is **negative** (or ``−inf`` if a violated row has ``s_i = 0``): a signed margin, never an
admissible α; pass ``strict=True`` to raise instead.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from spaceval.errors import SpacevalError

try:  # casadi is a dependency; keep the NumPy path importable without it
    import casadi as ca
except ImportError:  # pragma: no cover
    ca = None


def _is_casadi(*objs: Any) -> bool:
    return ca is not None and any(isinstance(o, (ca.SX, ca.MX, ca.DM)) for o in objs)


def tightening_coefficients(H: np.ndarray, K: Any, D_bar: Any) -> Any:
    """``s_i = Σ_j |(Kᵀ h_i)_j| D̄_j`` (k,) for H (k×n), K (n×p), D̄ (p,) [units of b per unit α].

    With a CasADi K (or D̄) returns a CasADi column (k×1) expression; otherwise a NumPy array.
    """
    if _is_casadi(K, D_bar):
        HK = ca.mtimes(ca.DM(np.asarray(H, dtype=float)), K)
        Db = D_bar if _is_casadi(D_bar) else ca.DM(np.asarray(D_bar, dtype=float).reshape(-1, 1))
        return ca.mtimes(ca.fabs(HK), Db)
    H = np.asarray(H, dtype=float)
    K = np.asarray(K, dtype=float)
    Db = np.asarray(D_bar, dtype=float)
    if np.any(Db < 0):
        raise ValueError("D_bar (half-widths) must be non-negative")
    if K.ndim == 3:  # a stack of K matrices (N, n, p) → (N, k)
        return np.abs(np.einsum("kn,tnp->tkp", H, K)) @ Db
    return np.abs(H @ K) @ Db


def tighten(H: np.ndarray, b: Any, K: Any, D_bar: Any, alpha: Any = 1.0) -> Any:
    """``b̌ = b − α |H K| D̄``: offsets of ``U ⊖ α K D`` (same H).

    NumPy in, NumPy out; any CasADi argument (K, D̄, α or b) gives a CasADi expression.
    """
    s = tightening_coefficients(H, K, D_bar)
    if _is_casadi(s, alpha, b):
        bb = b if _is_casadi(b) else ca.DM(np.asarray(b, dtype=float).reshape(-1, 1))
        return bb - alpha * s
    return np.asarray(b, dtype=float) - np.asarray(alpha, dtype=float) * s


def alpha_max(u: np.ndarray, H: np.ndarray, b: np.ndarray, K: np.ndarray, D_bar: np.ndarray, strict: bool = False) -> float:
    """Largest α with ``u ∈ U ⊖ α K D`` (see the module docstring for ``u ∉ U``).

    ``u`` is one wrench (n,) or a trajectory (N, n); with a trajectory, K may be one matrix or a stack
    (N, n, p) (state-dependent K at each knot), and the result is the minimum over the knots.
    """
    H = np.asarray(H, dtype=float)
    b = np.asarray(b, dtype=float)
    U = np.atleast_2d(np.asarray(u, dtype=float))
    s = np.atleast_2d(tightening_coefficients(H, K, D_bar))
    if s.shape[0] == 1 and U.shape[0] > 1:
        s = np.repeat(s, U.shape[0], axis=0)
    slack = b[None, :] - U @ H.T
    tol = 1e-12 * max(1.0, float(np.abs(b).max()) if b.size else 1.0)
    if strict and np.any(slack < -tol):
        i = np.unravel_index(int(np.argmin(slack)), slack.shape)
        raise SpacevalError(f"u is outside U (row {i[1]} violated by {-slack[i]:.3g})")
    pos = s > tol
    vals = np.full(slack.shape, np.inf)
    vals[pos] = slack[pos] / s[pos]
    viol_zero = (~pos) & (slack < -tol)
    vals[viol_zero] = -np.inf
    return float(vals.min()) if vals.size else float("inf")


def rotation_matrix(q: Any) -> Any:
    """R(q) for a quaternion ``q = [qw, qx, qy, qz]`` (Hamilton, body → world), NumPy or CasADi.

    The quaternion is normalised first; the formula is the models' (:mod:`spaceval.models.quaternion`).
    """
    from spaceval.models.quaternion import quat_normalize, quat_to_rotmat

    if _is_casadi(q):
        return quat_to_rotmat(quat_normalize(ca.SX(q) if isinstance(q, ca.DM) else q))
    return np.asarray(quat_to_rotmat(quat_normalize(np.asarray(q, dtype=float))), dtype=float)


def disturbance_map(q: Any) -> Any:
    """``K(q) = blkdiag(R(q)ᵀ, I₃)`` (6×6): world-frame force / body torque disturbance → body wrench."""
    R = rotation_matrix(q)
    if _is_casadi(R):
        Z = ca.DM.zeros(3, 3)
        return ca.vertcat(ca.horzcat(R.T, Z), ca.horzcat(Z, ca.DM.eye(3)))
    K = np.zeros((6, 6))
    K[:3, :3] = R.T
    K[3:, 3:] = np.eye(3)
    return K


def rotation_robust_coefficients(H: np.ndarray, D_bar: np.ndarray) -> np.ndarray:
    """``s_i = sup_q Σ_j |(K(q)ᵀ h_i)_j| D̄_j`` for ``K(q) = blkdiag(R(q)ᵀ, I₃)`` over all attitudes.

    Exact: a rotated box ``R D_F`` has support ``max_R`` in direction ``h_F`` equal to ``‖h_F‖ ‖D̄_F‖``
    (a box corner can be turned onto ``h_F``), so ``s_i = ‖h_{F,i}‖₂ ‖D̄_F‖₂ + Σ_j |h_{τ,ij}| D̄_{τ,j}``.
    """
    H = np.asarray(H, dtype=float)
    Db = np.asarray(D_bar, dtype=float)
    if H.shape[1] != 6 or Db.shape != (6,):
        raise ValueError("H must have 6 columns and D_bar 6 entries ([F; τ])")
    return np.linalg.norm(H[:, :3], axis=1) * np.linalg.norm(Db[:3]) + np.abs(H[:, 3:]) @ Db[3:]


def yaw_robust_coefficients(H: np.ndarray, D_bar: np.ndarray) -> np.ndarray:
    """``s_i = sup_ψ Σ_j |(K(ψ)ᵀ h_i)_j| D̄_j`` for rotations about z only (a planar robot that stays level), on
    a grid of 20 001 yaw angles (the sup of a sum of |sinusoids|: within 1e-7 of it), raised by 1e-6 (relative)."""
    psi = np.linspace(-np.pi, np.pi, 20001)
    c, sn = np.cos(psi), np.sin(psi)
    Kt = np.zeros((psi.size, 6, 6))
    Kt[:, 0, 0], Kt[:, 0, 1], Kt[:, 1, 0], Kt[:, 1, 1] = c, sn, -sn, c
    Kt[:, 2, 2] = 1.0
    Kt[:, 3:, 3:] = np.eye(3)
    return tightening_coefficients(H, Kt, D_bar).max(axis=0) * (1 + 1e-6)


def attitude_robust_coefficients(H: np.ndarray, D_bar: np.ndarray, planar: bool) -> np.ndarray:
    """The tightening coefficients that hold at every attitude the robot can take: about z only if ``planar``
    (:func:`yaw_robust_coefficients`), else over SO(3) (:func:`rotation_robust_coefficients`). ``U ⊖ α K(q) D``
    for every such q is then ``{u : H u ≤ b − α s}``."""
    return yaw_robust_coefficients(H, D_bar) if planar else rotation_robust_coefficients(H, D_bar)
