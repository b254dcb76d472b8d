"""Time scaling of a space plan for the underwater robot (paper eq. 15), solved exactly.

Problem: the smallest knot spacing Δt such that the underwater model, discretised with forward Euler at
Δt, passes through the space plan's poses ``(p_k, q_k)`` at every knot with inputs
``u_k ∈ U_uw ⊖ α* K_uw(x_k) D_uw``.

Discretisation. Positions and velocities use forward Euler as in the paper
(``p_{k+1} = p_k + Δt R(q_k) v_k``, ``ν_{k+1} = ν_k + Δt M⁻¹(φ(x_k) + u_k)``). The attitude uses the
Euler step on the rotation group, ``q_{k+1} = q_k ⊗ Exp(Δt ω_k)``: the plain Euler step
``q + Δt·½ q⊗ω`` leaves the unit sphere, so "pose equal to the plan at every knot" would be infeasible
for any rotating plan. Both steps are first order and agree to O(Δt²).

Exact solution. With the poses fixed, the velocities are determined: ``ν_k = w_k / Δt`` with
``w_k = [R(q_k)ᵀ (p_{k+1} − p_k); Log(q_k⁻¹ q_{k+1})]`` (the body-frame displacement per step). Writing
``λ = 1/Δt``, the input needed at knot k is

    u_k(λ) = M (w_{k+1} − w_k) λ² − φ(p_k, q_k, w_k λ),

and for a Fossen vehicle φ is a polynomial of degree two in ν (Coriolis and quadratic damping are
homogeneous of degree two, linear damping of degree one, restoring forces constant), so
``u_k(λ) = a_k λ² + b_k λ + c_k`` exactly (the coefficients are recovered from three evaluations of φ
and checked on a fourth). Every face ``h_iᵀ u_k ≤ b̌_ik`` is then a quadratic inequality in λ, the
feasible set of λ ≥ 0 is a finite union of intervals whose end points are roots, and the optimum
``λ* = max`` feasible λ is found by testing every root — no NLP, no local minimum, and it works when the
underwater robot is slower as well as faster than the spacecraft. α recomputed from the inputs at λ* equals
α* because some face is active there.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spaceval.conventions import WRENCH_AXES
from spaceval.errors import SpacevalError
from spaceval.geometry.tightening import alpha_max, tightening_coefficients
from spaceval.models.control_affine import ControlAffineModel
from spaceval.models.quaternion import (
    quat_conjugate,
    quat_exp,
    quat_log,
    quat_multiply,
    rotate,
    rotate_inverse,
)

AXES = WRENCH_AXES


@dataclass(frozen=True)
class TimeScaling:
    """The mapped plan. ``states`` (N+1, 13) and ``inputs`` (N, 6) are the underwater plan at ``t``."""

    dt_space: float  # Δt of the space plan [s]
    dt_underwater: float  # Δt* [s]
    alpha: float  # α* imposed
    alpha_underwater: float  # α recomputed from the underwater inputs
    t: np.ndarray  # knot times of the underwater plan [s]
    states: np.ndarray  # (N+1, 13) [p_W, q, v_B, ω_B]
    inputs: np.ndarray  # (N, 6) body wrench applied from knot k
    binding_knot: int  # the knot and face that set Δt*
    binding_face: int

    @property
    def scale(self) -> float:
        """Δt*/Δt: every STL interval is multiplied by this for φ_uw."""
        return self.dt_underwater / self.dt_space

    @property
    def speedup(self) -> float:
        return self.dt_space / self.dt_underwater

    @property
    def t_f_space(self) -> float:
        return self.dt_space * (self.t.size - 1)

    @property
    def t_f_underwater(self) -> float:
        return self.dt_underwater * (self.t.size - 1)


def body_displacements(positions: np.ndarray, quats: np.ndarray) -> np.ndarray:
    """``w_k`` (N, 6): body-frame translation and rotation vector from knot k to k+1."""
    dp = positions[1:] - positions[:-1]
    v = rotate_inverse(quats[:-1], dp)
    rel = quat_multiply(quat_conjugate(quats[:-1]), quats[1:])
    return np.hstack([np.asarray(v), quat_log(rel)])


def _input_coefficients(model: ControlAffineModel, positions, quats, w) -> tuple[np.ndarray, ...]:
    """``a, b, c`` (N, 6) with ``u_k(λ) = a_k λ² + b_k λ + c_k``; raises if φ is not quadratic in ν."""
    n = w.shape[0] - 1  # inputs at knots 0..N-1; w has N+1 rows (w_N from the plan's final velocity)
    M = model.mass_matrix

    def phi(lam: float) -> np.ndarray:
        X = np.hstack([positions[:n], quats[:n], w[:n] * lam])
        return np.asarray(model.drift_wrench(X), dtype=float).reshape(n, 6)

    scale = max(1.0, float(np.abs(w).max()))
    lams = np.array([0.0, 1.0, 2.0, 3.0]) / scale
    p0, p1, p2, p3 = (phi(x) for x in lams)
    h = lams[1]
    # quadratic through (0, p0), (h, p1), (2h, p2)
    A2 = (p2 - 2 * p1 + p0) / (2 * h * h)
    B1 = (p1 - p0) / h - A2 * h
    pred = p0 + B1 * lams[3] + A2 * lams[3] ** 2
    if not np.allclose(pred, p3, rtol=1e-7, atol=1e-9 * max(1.0, float(np.abs(p3).max()))):
        raise SpacevalError(f"the underwater model's drift is not quadratic in the velocity "
                            f"({type(model).__name__}); exact time scaling needs a Fossen-type model")
    dW = w[1 : n + 1] - w[:n]
    a = dW @ M.T - A2
    return a, -B1, -p0


def _feasible_max_lambda(A: np.ndarray, B: np.ndarray, C: np.ndarray) -> tuple[float, int]:
    """Largest λ ≥ 0 with ``A λ² + B λ + C ≤ 0`` for every entry (flattened constraints); index binding."""
    A, B, C = A.ravel(), B.ravel(), C.ravel()
    mag = np.abs(A) + np.abs(B) + np.abs(C) + 1e-300
    zero_a = np.abs(A) <= 1e-13 * mag
    # unbounded feasibility: every constraint holds as λ → ∞
    unbounded = np.all(np.where(zero_a, np.where(np.abs(B) <= 1e-13 * mag, C <= 0, B < 0), A < 0))
    if unbounded:
        raise SpacevalError("the underwater plan is feasible for arbitrarily small time steps: the plan does not "
                            "move, or the limits do not bind")
    roots = [np.zeros(1)]
    disc = B * B - 4 * A * C
    ok = (~zero_a) & (disc >= 0)
    sq = np.sqrt(np.where(ok, disc, 0.0))
    with np.errstate(divide="ignore", invalid="ignore"):
        # numerically stable roots
        qq = -0.5 * (B + np.copysign(sq, B))
        r1 = np.where(ok, qq / np.where(ok, A, 1.0), np.nan)
        r2 = np.where(ok & (qq != 0), C / np.where(qq != 0, qq, 1.0), np.nan)
        r3 = np.where(zero_a & (np.abs(B) > 1e-13 * mag), -C / np.where(B != 0, B, 1.0), np.nan)
    for r in (r1, r2, r3):
        r = r[np.isfinite(r) & (r >= 0)]
        roots.append(r)
    cand = np.unique(np.concatenate(roots))[::-1]  # descending
    for start in range(0, cand.size, 256):
        lam = cand[start : start + 256]
        val = A[None, :] * lam[:, None] ** 2 + B[None, :] * lam[:, None] + C[None, :]
        tol = 1e-9 * (np.abs(A)[None, :] * lam[:, None] ** 2 + np.abs(B)[None, :] * lam[:, None]
                      + np.abs(C)[None, :] + 1e-12)
        feas = np.all(val <= tol, axis=1)
        if feas.any():
            j = int(np.argmax(feas))
            vals = val[j]
            return float(lam[j]), int(np.argmax(vals))
    return 0.0, -1


def time_scale(
    dt_space: float,
    positions: np.ndarray,
    quats: np.ndarray,
    model: ControlAffineModel,
    H: np.ndarray,
    b: np.ndarray,
    D_bar: np.ndarray,
    alpha: float,
    end_twist: np.ndarray | None = None,
) -> TimeScaling:
    """Solve eq. (15) for the plan poses ``positions`` (N+1, 3) [m, W] and ``quats`` (N+1, 4).

    ``model`` is the underwater robot's nominal model, ``U_uw = {u : H u ≤ b}``, ``D_uw = [−D̄, D̄]``,
    ``alpha`` the space plan's α*. ``end_twist`` is the plan's body twist at the last knot [m/s, rad/s]
    (default: at rest), scaled with the plan's time.
    """
    positions = np.asarray(positions, dtype=float)
    quats = np.asarray(quats, dtype=float)
    n = positions.shape[0] - 1
    if n < 1 or quats.shape != (n + 1, 4):
        raise SpacevalError("time scaling needs at least two knots with a position and a quaternion each")
    if not (dt_space > 0 and alpha >= 0):
        raise SpacevalError(f"need dt > 0 and α ≥ 0, got dt = {dt_space}, α = {alpha}")
    w = np.vstack([body_displacements(positions, quats),
                   np.zeros(6) if end_twist is None else np.asarray(end_twist, float) * dt_space])
    a, bb, c = _input_coefficients(model, positions, quats, w)
    H = np.asarray(H, float)
    b = np.asarray(b, float)
    X0 = np.hstack([positions[:n], quats[:n], np.zeros((n, 6))])
    K = np.asarray(model.K(X0), float).reshape(n, 6, 6)
    s = tightening_coefficients(H, K, D_bar)  # (n, faces)
    b_tight = b[None, :] - alpha * s
    if np.any(b_tight < -1e-12):
        k, i = np.unravel_index(int(np.argmin(b_tight)), b_tight.shape)
        with np.errstate(divide="ignore"):
            cap = float(np.min(np.where(s > 0, b[None, :] / np.where(s > 0, s, 1.0), np.inf)))
        raise SpacevalError(
            f"U_uw ⊖ α*·K(x)·D_uw is empty at knot {k} (face {i}): the underwater robot can reject at most "
            f"α = {cap:.4g} at this plan's attitudes, the plan has α* = {alpha:.4g}. Plan with a cap on α "
            "(mission planner option `alpha_cap: underwater`, or a number) to keep both robots at equal α")
    QA = a @ H.T
    QB = bb @ H.T
    QC = c @ H.T - b_tight
    lam, idx = _feasible_max_lambda(QA, QB, QC)
    if not lam > 0:
        k0 = int(np.argmax((QC).max(axis=1)))
        raise SpacevalError(
            "no time step makes the underwater plan feasible: even at rest the underwater robot's restoring "
            f"wrench at knot {k0} leaves U_uw ⊖ α*·K·D_uw (α* = {alpha:.4g})")
    dt_uw = 1.0 / lam
    u = a * lam**2 + bb * lam + c
    states = np.hstack([positions, quats, w * lam])
    alphas = [alpha_max(u[k], H, b, K[k], D_bar) for k in range(n)]
    return TimeScaling(
        dt_space=float(dt_space), dt_underwater=float(dt_uw), alpha=float(alpha),
        alpha_underwater=float(min(alphas)), t=np.arange(n + 1) * dt_uw, states=states, inputs=u,
        binding_knot=idx // H.shape[0], binding_face=idx % H.shape[0],
    )


def lie_euler_step(model: ControlAffineModel, x: np.ndarray, u: np.ndarray, dt: float) -> np.ndarray:
    """One step of the discretisation of :func:`time_scale` (Euler; attitude on the rotation group)."""
    p, q, nu = x[:3], x[3:7], x[7:]
    phi = np.asarray(model.drift_wrench(x), float)
    p_next = p + dt * np.asarray(rotate(q, nu[:3]))
    q_next = quat_multiply(q, quat_exp(dt * nu[3:]))
    nu_next = nu + dt * (model.mass_matrix_inv @ (phi + u))
    return np.concatenate([p_next, q_next, nu_next])


def dynamics_residual(model: ControlAffineModel, states: np.ndarray, inputs: np.ndarray, dt: float) -> float:
    """max_k ‖step(x_k, u_k) − x_{k+1}‖∞ (quaternions compared up to sign): how well the plan obeys eq. (15).

    The dynamics constraint is checked knot by knot, as the optimisation states it: a long open-loop
    rollout of forward Euler amplifies round-off (|1 − Δt·D/M| > 1 for the heave damping at Δt ≈ 0.9 s).
    """
    worst = 0.0
    for k in range(inputs.shape[0]):
        nxt = lie_euler_step(model, states[k], inputs[k], dt)
        ref = states[k + 1].copy()
        if np.dot(nxt[3:7], ref[3:7]) < 0:
            ref[3:7] = -ref[3:7]
        worst = max(worst, float(np.abs(nxt - ref).max()))
    return worst


def lie_euler_rollout(model: ControlAffineModel, x0: np.ndarray, inputs: np.ndarray, dt: float) -> np.ndarray:
    """Open-loop rollout of :func:`lie_euler_step` (see :func:`dynamics_residual` on its round-off growth)."""
    xs = [np.asarray(x0, float)]
    for u in np.asarray(inputs, float):
        xs.append(lie_euler_step(model, xs[-1], u, dt))
    return np.array(xs)
