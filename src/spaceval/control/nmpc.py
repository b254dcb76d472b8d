"""Nonlinear MPC of the space robot (paper eq. mpc_sp) and the feedback-equivalent underwater MPC (eq. mpc_uw).

Both controllers solve, every control step, the OCP

    min  Σ_{k<N} ½‖e_k(x_k, u_k)‖²_W + ½‖e_N(x_N)‖²_P + Σ_k (c₁ s_k + ½ c₂ s_k²)
    s.t. x_{k+1} = RK4(M_sp; x_k, u_k, d̂) (d̂ constant over the horizon),  x_0 = measured state,
         u_k ∈ U_sp (space: box or polytope H u ≤ b)            or
         u_{sp→uw}(x_k, u_k) ∈ U_uw (underwater, eq. fbl; nonlinear in x_k, linear in u_k),
         p_min − s_k ≤ p_k ≤ p_max + s_k, s_k ≥ 0 (soft workspace, optional; stages 0..N−1)

with residual ``e_k = √Q ⊙ [p − p_ref, ε_q, v − v_ref, ω − ω_ref] ⊕ √R ⊙ (u − u_ref)``. The attitude error is
sign-invariant, ``ε_q = sign(q_refᵀ q) · vec(q_ref⁻¹ ⊗ q)`` (≈ half the rotation vector), and the input
reference is offset-free with an optional feed-forward: ``u_ref,k(x) = u_ff,k − K(x) d̂ = u_ff,k − F(η) d̂``,
``−K d̂`` the body wrench that cancels the estimated disturbance (paper §VI-A) and ``u_ff,k`` the reference's
input averaged over stage k (:meth:`Reference.stage_inputs`; zero for a reference without inputs). Each stage's
reference parameter is ``[x_ref (13), u_ff (6)]``.

Solution method: Gauss–Newton SQP in the real-time-iteration scheme (one QP per control step, Diehl et al.).
A single CasADi function (all stages mapped, generated C code compiled once and cached, see
:mod:`spaceval.control.codegen`) returns the whole QP (Hessian, gradient, constraint Jacobian and bounds) in
the OCP-structured ordering ``[x0 z0 x1 z1 … x_N]`` (z = [u, slack]) with gaps ``F(x_k, z_k) − x_{k+1}``
directly followed by the stage's path constraints, which is what CasADi's ``hpipm`` plugin (Riccati-based
interior point) detects as an OCP; ``osqp``, ``qrqp``, ``piqp``, ``daqp`` … also accept it. QP assembly and
QP solve are called as one CasADi function through a ``FunctionBuffer`` (:class:`_BufferedRTI`), so no sparse
matrix crosses the Python boundary. The current state is embedded by fixing Δx₀. ``mode='sqp'`` iterates the same QPs until ``‖Δw‖∞ < sqp_tol`` (the converged
solution the benchmark compares RTI against).

Robustness: a QP that fails (status, exception or non-finite step) at the shifted previous solution is solved
once more from the reference-based initial guess (the first call's start; ``restart``): the failure says that
linearisation point is unusable, and without the restart the fallback kept it as the next warm start, so every
later QP of the run failed the same way. A restart that succeeds is the step's solution (status
``restarted:<reason>``, counted in ``n_restart``, logged). A restart that fails too, or an SQP that does not
converge, falls back to the shifted previous solution (its first input), is counted (``n_fallback``) and
logged; with no previous solution the input is the clipped ``u_ref``. The returned input is always finite and
inside U.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from spaceval.control.codegen import compile_function
from spaceval.control.feedback_equivalence import FeedbackEquivalence
from spaceval.control.hpipm_ocp import STATUS_NAMES, HpipmOcpQP, HpipmUnavailable
from spaceval.control.reference import Reference
from spaceval.control.subspace import FULL, PLANAR, Subspace
from spaceval.models.backend import CompiledFunction
from spaceval.models.control_affine import ControlAffineModel
from spaceval.models.hydrodynamics import UnderwaterModel
from spaceval.models.integrators import casadi_rk4_step
from spaceval.models.quaternion import quat_conjugate, quat_multiply
from spaceval.models.rigid_body import SpaceRobotModel
from spaceval.platforms.loader import Platform

log = logging.getLogger(__name__)

NX, NU = 13, 6
NR = NX + NU  # rows of a stage reference: x_ref (13) and the feed-forward u_ff (6)

#: default stage weights on [p (3) m, ε_q (3), v (3) m/s, ω (3) rad/s]
DEFAULT_Q: tuple[float, ...] = (200.0, 200.0, 200.0, 40.0, 40.0, 40.0, 10.0, 10.0, 10.0, 5.0, 5.0, 5.0)
#: default input weights on [F (3) N, τ (3) N·m]
DEFAULT_R: tuple[float, ...] = (1.0, 1.0, 1.0, 20.0, 20.0, 20.0)
#: the NMPC logs its first FALLBACK_LOG_FIRST fallbacks after a reset as warnings, then every FALLBACK_LOG_EVERY-th
FALLBACK_LOG_FIRST, FALLBACK_LOG_EVERY = 10, 100
#: initial barrier parameter of HPIPM's interior point in the ``hpipm_ocp`` path (HPIPM's own default in mode
#: ``speed_abs`` is 10). The RTI QP starts at Δw = 0, the shifted previous solution, usually with every inequality
#: far from active: from μ₀ = 1e-2 one interior-point iteration meets the 1e-5 tolerances where μ₀ = 10 needs two
#: (measured on the benchmark's closed-loop QPs; solutions equal to ≤ 1.3e-6); ``solver_options={"hpipm": {"mu0":
#: …}}`` overrides it
HPIPM_MU0 = 1e-2
#: HPIPM mode of the ``hpipm_ocp`` path: ``speed`` exits when all four residuals (stationarity, dynamics,
#: inequalities, complementarity) are below ``qp_tol``; ``speed_abs`` (the CasADi plugin's mode, used before) tests
#: only the mean complementarity, which a hot-started iterate can meet before it is feasible
HPIPM_MODE = "speed"
#: HPIPM mode of a cold start (no usable previous solution, or a hot start that failed): ``speed_abs``, which on
#: hard QPs (the robot far off its reference, many active bounds) needs fewer iterations than ``speed`` and fails
#: less often (measured on a campaign run at 1.9·α*·D: median 17 against 25 iterations, no failure against two)
HPIPM_COLD_MODE = "speed_abs"
#: iteration limit of a hot-started QP; one that has not converged by then is solved again from a cold start (on
#: the same hard run a hot start that does not help ran to 100 iterations, median 38, and failed 57 times)
HPIPM_HOT_ITER_MAX = 15
#: QPs started cold after a hot start failed (1 s at 20 Hz): on a hard stretch of a run the hot start keeps failing,
#: and every failure costs ``HPIPM_HOT_ITER_MAX`` wasted iterations
HPIPM_HOT_COOLDOWN = 20


@dataclass
class NMPCSettings:
    """Settings of :class:`SpaceNMPC` / :class:`UnderwaterNMPC` (units in the comments).

    ``Q`` (12) weights ``[p, ε_q, v, ω]``, ``R`` (6) weights ``u − u_ref``, ``P`` (12) the terminal state
    (default ``P_scale · Q``). ``solver`` names a CasADi conic plugin (``hpipm`` default; ``osqp``, ``qrqp``,
    ``piqp``, ``daqp``, ``proxqp`` also work). ``compiled`` builds (once, cached) C code of the QP assembly;
    False uses the CasADi VM (for tests). ``mode`` is ``'rti'`` (one QP per step) or ``'sqp'`` (iterate to
    ``‖Δw‖∞ < sqp_tol``). ``workspace`` = ``(lower (3), upper (3))`` [m, world] soft position bounds (±inf
    allowed) penalised with ``slack_l1 · s + ½ slack_l2 · s²``. ``buffered`` evaluates QP assembly and QP
    solve as one CasADi function through a ``FunctionBuffer`` (False: two plain Python calls with ``DM``
    conversions, ≈ 0.3 ms slower, same results). ``reference_block`` reference stages are sampled ahead and
    reused while the steps stay on the stage grid (0: sample every step).
    """

    N: int = 30
    dt: float = 0.1  # stage length [s] (also the intended control period)
    Q: Sequence[float] = DEFAULT_Q
    R: Sequence[float] = DEFAULT_R
    P: Sequence[float] | None = None
    P_scale: float = 5.0
    solver: str = "hpipm_ocp"
    compiled: bool = True
    mode: str = "rti"
    substeps: int = 1  # RK4 steps per stage in the prediction
    qp_max_iter: int = 100
    qp_tol: float = 1e-5  # hpipm residual tolerances (res_g/b/d/m_max), osqp eps_abs/rel
    sqp_max_iter: int = 50
    sqp_tol: float = 1e-6  # ‖Δw‖∞ convergence threshold of mode 'sqp' (and of the cold start)
    init_iterations: int = 20  # SQP iterations of the first (cold) solve after reset()
    workspace: tuple[Sequence[float], Sequence[float]] | None = None
    slack_l1: float = 400.0  # [cost per m]
    slack_l2: float = 4000.0  # [cost per m²]
    regularization: float = 1e-8  # added to the Hessian diagonal
    buffered: bool = True  # QP assembly + solve as one CasADi function behind a FunctionBuffer (fast path)
    reference_block: int = 300  # reference stages sampled ahead and reused along the stage grid (0: per step)
    # [s] how long the first input is applied (the control period) if shorter than dt: the first stage's
    # feed-forward is the reference input averaged over it (None: over dt)
    control_period: float | None = None
    # hpipm_ocp: start each QP from the previous QP's multipliers and slacks (shifted with the warm start) instead
    # of HPIPM's cold initialisation; λ·t raised to ≥ qp_hot_start_mu (None: 100·qp_tol, i.e. 1e-3 by default; see
    # spaceval.control.hpipm_ocp)
    qp_hot_start: bool = True
    qp_hot_start_mu: float | None = None
    # hot-start only if an inequality of the previous QP's solution is active (λ > t): with none active a cold start
    # (HPIPM_COLD_MODE, μ₀) needs one interior-point iteration and costs less than the hot start (False: always hot)
    qp_hot_start_if_active: bool = True
    # a step whose QP (SQP) fails from the shifted previous solution is solved once more from the reference-based
    # initial guess before it falls back (False: fall back at once, as before)
    restart: bool = True
    # pose the QP on the plane (x, y, yaw; F_x, F_y, τ_z: 7 states and 3 inputs instead of 13 and 6): the same OCP
    # for a planar platform, whose states, d̂ and reference stay in the plane (spaceval.control.subspace); space NMPC
    # only (the underwater robot moves out of the plane)
    planar: bool = False
    solver_options: dict[str, Any] = field(default_factory=dict)  # merged into the plugin's options

    def validate(self) -> None:
        if self.N < 1 or self.dt <= 0:
            raise ValueError("N must be ≥ 1 and dt > 0")
        if len(self.Q) != 12 or len(self.R) != 6 or (self.P is not None and len(self.P) != 12):
            raise ValueError("Q and P need 12 weights, R needs 6")
        if self.mode not in ("rti", "sqp"):
            raise ValueError(f"mode must be 'rti' or 'sqp', not {self.mode!r}")
        if min(self.R) <= 0 or min(self.Q) < 0:
            raise ValueError("R must be positive and Q non-negative")
        if self.qp_hot_start_mu is not None and not self.qp_hot_start_mu > 0:
            raise ValueError("qp_hot_start_mu must be positive (or None)")

    @property
    def terminal_weights(self) -> np.ndarray:
        return np.asarray(self.P if self.P is not None else self.P_scale * np.asarray(self.Q), dtype=float)


@dataclass(frozen=True)
class ControlOutput:
    """Result of one control step.

    ``u``: the applied body wrench (6) [N, N·m]; ``u_space``: the spacecraft wrench before feedback equivalence
    (equals ``u`` for the space NMPC); ``status``: ``'ok'`` (RTI), ``'converged'`` (SQP), ``'restarted:<reason>'``
    (the warm-started QP failed for ``<reason>``, the restart from the reference solved the step) or the failure
    reason;
    ``solve_time_s`` wall time of the step [s]; ``iterations`` QPs solved; ``fallback`` True if the input came
    from the previous solution or ``u_ref``; ``x_pred`` (N+1, 13) and ``u_pred`` (N, 6) the predicted plan.
    """

    u: np.ndarray
    u_space: np.ndarray
    status: str
    solve_time_s: float
    iterations: int
    fallback: bool
    x_pred: np.ndarray | None = None
    u_pred: np.ndarray | None = None


class QPFailure(RuntimeError):
    """A QP solve without a usable step (carries the solver's status)."""


# --- the OCP as one CasADi function -------------------------------------------------------------------------


def _quat_error(q: Any, q_ref: Any) -> Any:
    """Sign-invariant attitude error: ``sign(q_refᵀ q) · vec(q_ref⁻¹ ⊗ q)`` (3) (CasADi)."""
    dq = quat_multiply(quat_conjugate(q_ref), q)
    sgn = ca.if_else(dq[0] >= 0, 1.0, -1.0)
    return sgn * dq[1:4]


def state_error(x: Any, r: Any) -> Any:
    """Tracking error ``[p − p_ref, ε_q, v − v_ref, ω − ω_ref]`` (12) of a state against a stage reference
    ``r = [x_ref (13), u_ff (6)]`` (CasADi; the residual of the OCP before weighting)."""
    return ca.vertcat(x[0:3] - r[0:3], _quat_error(x[3:7], r[3:7]), x[7:13] - r[7:13])


def input_error(model: ControlAffineModel, x: Any, u: Any, d: Any, r: Any) -> Any:
    """``u − u_ref`` with the offset-free ``u_ref = u_ff − K(x) d̂`` (6) (CasADi)."""
    return u - r[NX:NR] + ca.mtimes(model.K(x), d)


class _OCP:
    """Builds the QP-assembly function of the GN-RTI scheme for one model and constraint layout."""

    def __init__(self, model: ControlAffineModel, settings: NMPCSettings, fe: FeedbackEquivalence | None,
                 input_polytope: tuple[np.ndarray, np.ndarray] | None, uw_polytope_H: np.ndarray | None,
                 name: str, sub: Subspace = FULL) -> None:
        st = settings
        self.sub = sub
        self.N, self.nx, self.nu = st.N, sub.nx, sub.nu
        ws = st.workspace
        self.ws_dims: list[int] = []
        if ws is not None:
            lo, hi = np.asarray(ws[0], dtype=float), np.asarray(ws[1], dtype=float)
            self.ws_dims = [j for j in range(3) if np.isfinite(lo[j]) or np.isfinite(hi[j])]
            for j in [j for j in self.ws_dims if sub.state_index(j) is None]:  # a position the subspace holds at 0
                if not lo[j] <= 0.0 <= hi[j]:
                    raise ValueError(f"the workspace excludes {'xyz'[j]} = 0, where the {sub.name} QP holds the robot")
                self.ws_dims.remove(j)
        self.ns = 1 if self.ws_dims else 0
        self.nz = self.nu + self.ns
        self.nxz = self.nx + self.nz
        self.nv = self.N * self.nxz + self.nx
        N, nx, nz, nxz = self.N, self.nx, self.nz, self.nxz

        F = casadi_rk4_step(model, st.dt, st.substeps, sym=ca.SX, name="F")
        nu = self.nu
        x, z, d, r = ca.SX.sym("x", nx), ca.SX.sym("z", nz), ca.SX.sym("d", 6), ca.SX.sym("r", NR)
        wq, wr, wp = ca.SX.sym("wq", 12), ca.SX.sym("wr", 6), ca.SX.sym("wp", 12)
        l1, l2 = ca.SX.sym("l1"), ca.SX.sym("l2")
        u = z[0:nu]
        # the full model on the subspace's embedding (the out-of-plane entries are exact zeros, which CasADi's SX
        # folds away), its kept rows (spaceval.control.subspace)
        xf, uf = (x, u) if sub.full else (sub.embed_x(x), sub.embed_u(u))
        if not sub.full:
            ur = ca.SX.sym("u", nu)
            F = ca.Function("F", [x, ur, d], [F(sub.embed_x(x), sub.embed_u(ur), d)[list(sub.xs)]])
        self.F = F
        xn = F(x, u, d)
        es, us = list(sub.es), list(sub.us)
        e_x = state_error(xf, r)[es]
        e_u = input_error(model, xf, uf, d, r)[us]  # u − u_ref, u_ref = u_ff − K(x) d̂
        e = ca.vertcat(ca.sqrt(wq[es]) * e_x, ca.sqrt(wr[us]) * e_u)
        xz = ca.vertcat(x, z)
        J = ca.jacobian(e, xz)
        reg = st.regularization
        Hs = ca.mtimes(J.T, J) + reg * ca.SX.eye(nxz)
        gs = ca.mtimes(J.T, e)
        if self.ns:
            s = z[nu]
            sel = ca.DM.zeros(nxz)
            sel[nx + nu] = 1.0
            Hs = Hs + l2 * ca.mtimes(sel, sel.T)
            gs = gs + sel * (l1 + l2 * s)
        # path constraints h(x, z) ∈ [lh, uh]
        h_rows: list[Any] = []
        if input_polytope is not None and fe is None:
            h_rows.append(ca.mtimes(ca.DM(np.asarray(input_polytope[0], dtype=float)[:, us]), u))
        if fe is not None:
            u_uw = fe(xf, uf)
            h_rows.append(u_uw if uw_polytope_H is None else ca.mtimes(ca.DM(uw_polytope_H), u_uw))
        for j in self.ws_dims:
            xj = x[sub.state_index(j)]
            h_rows.append(ca.vertcat(xj - z[nu], xj + z[nu]))
        h = ca.vertcat(*h_rows) if h_rows else ca.SX(0, 1)
        self.nh = int(h.shape[0])
        Ch = ca.jacobian(h, xz) if self.nh else ca.SX(0, nxz)
        A_k = ca.jacobian(xn, x)
        B_k = ca.jacobian(xn, z)
        stage = ca.Function("stage", [x, z, d, r, wq, wr, l1, l2], [xn, A_k, B_k, Hs, gs, h, Ch])
        dn = ca.densify
        # the same stage in HPIPM's blocks: Q = H_xx, S = H_zx, R = H_zz, q = g_x, r = g_z, C = ∂h/∂x, D = ∂h/∂z
        self.stage_blocks = ca.Function(
            "stage_blocks", [x, z, d, r, wq, wr, l1, l2],
            [xn, dn(A_k), dn(B_k), dn(Hs[0:nx, 0:nx]), dn(Hs[nx:nxz, 0:nx]), dn(Hs[nx:nxz, nx:nxz]),
             dn(gs[0:nx]), dn(gs[nx:nxz]), dn(h), dn(Ch[:, 0:nx]), dn(Ch[:, nx:nxz])])
        e_N = ca.sqrt(wp[es]) * e_x
        JN = ca.jacobian(e_N, x)
        rN = r[0:NX]
        term = ca.Function("terminal", [x, rN, wp],
                           [ca.mtimes(JN.T, JN) + reg * ca.SX.eye(nx), ca.mtimes(JN.T, e_N)])
        self.terminal = term
        self.name = name

        # parameter vector p = [Q, R, P, l1, l2, lbz (nz), ubz (nz), lh (nh), uh (nh)]
        self.np_ = 12 + 6 + 12 + 2 + 2 * nz + 2 * self.nh
        W = ca.MX.sym("w", self.nv)
        X0 = ca.MX.sym("x0", nx)
        Dm = ca.MX.sym("d", 6)
        Rf = ca.MX.sym("ref", NR, N + 1)
        Pm = ca.MX.sym("p", self.np_)
        o = 0
        Qm, o = Pm[o:o + 12], o + 12
        Rm, o = Pm[o:o + 6], o + 6
        PPm, o = Pm[o:o + 12], o + 12
        L1, L2, o = Pm[o], Pm[o + 1], o + 2
        lbz, o = Pm[o:o + nz], o + nz
        ubz, o = Pm[o:o + nz], o + nz
        lh, o = Pm[o:o + self.nh], o + self.nh
        uh = Pm[o:o + self.nh]

        stages = ca.reshape(W[0:N * nxz], nxz, N)
        Xs = ca.horzcat(X0, stages[0:nx, 1:N]) if N > 1 else X0
        Zs = stages[nx:nxz, :]
        XN = W[N * nxz:]
        mapped = stage.map(N, "serial")
        xn_all, A_all, B_all, H_all, g_all, h_all, C_all = mapped(
            Xs, Zs, ca.repmat(Dm, 1, N), Rf[:, 0:N], ca.repmat(Qm, 1, N), ca.repmat(Rm, 1, N), L1, L2)
        HN, gN = term(XN, Rf[0:NX, N], PPm)
        Xnext = ca.horzcat(stages[0:nx, 1:N], XN) if N > 1 else XN
        gaps = xn_all - Xnext  # F(x_k, z_k) − x_{k+1}, (nx × N)

        negI = ca.MX(-ca.DM.eye(nx))
        blocks_H, rows_A, lba, uba = [], [], [], []
        for k in range(N):
            blocks_H.append(H_all[:, k * nxz:(k + 1) * nxz])
            off = k * nxz
            gap_row = ca.horzcat(A_all[:, k * nx:(k + 1) * nx], B_all[:, k * nz:(k + 1) * nz], negI)
            rows_A.append(ca.horzcat(ca.MX(nx, off), gap_row, ca.MX(nx, self.nv - off - nxz - nx)))
            lba.append(-gaps[:, k])
            uba.append(-gaps[:, k])
            if self.nh:
                C_k = C_all[:, k * nxz:(k + 1) * nxz]
                rows_A.append(ca.horzcat(ca.MX(self.nh, off), C_k, ca.MX(self.nh, self.nv - off - nxz)))
                lba.append(lh - h_all[:, k])
                uba.append(uh - h_all[:, k])
        blocks_H.append(HN)
        Hqp = ca.diagcat(*blocks_H)
        Aqp = ca.vertcat(*rows_A)
        gqp = ca.vertcat(ca.reshape(g_all, N * nxz, 1), gN)
        inf_x = ca.DM.inf(nx)
        lbx_parts, ubx_parts = [ca.MX(ca.DM.zeros(nx))], [ca.MX(ca.DM.zeros(nx))]
        for k in range(N):
            if k > 0:
                lbx_parts.append(ca.MX(-inf_x))
                ubx_parts.append(ca.MX(inf_x))
            lbx_parts.append(lbz - Zs[:, k])
            ubx_parts.append(ubz - Zs[:, k])
        lbx_parts.append(ca.MX(-inf_x))
        ubx_parts.append(ca.MX(inf_x))
        self.qp_fn = ca.Function(
            f"{name}_qp", [W, X0, Dm, Rf, Pm],
            [Hqp, gqp, Aqp, ca.vertcat(*lba), ca.vertcat(*uba), ca.vertcat(*lbx_parts), ca.vertcat(*ubx_parts)],
            ["w", "x0", "d", "ref", "p"], ["h", "g", "a", "lba", "uba", "lbx", "ubx"])
        self.H_sparsity = self.qp_fn.sparsity_out(0)
        self.A_sparsity = self.qp_fn.sparsity_out(2)

    def _split_params(self, Pm: Any) -> tuple[Any, ...]:
        nz, nh, o = self.nz, self.nh, 0
        Qm, o = Pm[o:o + 12], o + 12
        Rm, o = Pm[o:o + 6], o + 6
        PPm, o = Pm[o:o + 12], o + 12
        L1, L2, o = Pm[o], Pm[o + 1], o + 2
        lbz, o = Pm[o:o + nz], o + nz
        ubz, o = Pm[o:o + nz], o + nz
        lh, o = Pm[o:o + nh], o + nh
        return Qm, Rm, PPm, L1, L2, lbz, ubz, lh, Pm[o:o + nh]

    def structured_fn(self, idxbu: Sequence[int]) -> ca.Function:
        """The QP of one GN-SQP iteration in HPIPM's stage blocks with the initial state eliminated (Δx₀ = 0):
        ``(w, x0, d, ref, p) -> (A, B, b, Q, S, R, q, r, lbu, ubu, C, D, lg, ug)``, each the horizontal
        concatenation of the column-major stage blocks that :class:`~spaceval.control.hpipm_ocp.HpipmOcpQP`
        stores (stage 0 has no state: no A₀, Q₀, S₀, q₀, C₀; the terminal stage only Q_N, q_N). ``idxbu``: the
        entries of z with a box (only those are bounded)."""
        N, nx, nxz = self.N, self.nx, self.nxz
        W, X0, Dm = ca.MX.sym("w", self.nv), ca.MX.sym("x0", nx), ca.MX.sym("d", 6)
        Rf, Pm = ca.MX.sym("ref", NR, N + 1), ca.MX.sym("p", self.np_)
        Qm, Rm, PPm, L1, L2, lbz, ubz, lh, uh = self._split_params(Pm)
        stages = ca.reshape(W[0:N * nxz], nxz, N)
        Xs = ca.horzcat(X0, stages[0:nx, 1:N]) if N > 1 else X0
        Zs = stages[nx:nxz, :]
        XN = W[N * nxz:]
        xn, A, B, Q, S, R, q, r, h, C, D = self.stage_blocks.map(N, "serial")(
            Xs, Zs, ca.repmat(Dm, 1, N), Rf[:, 0:N], ca.repmat(Qm, 1, N), ca.repmat(Rm, 1, N), L1, L2)
        HN, gN = self.terminal(XN, Rf[0:NX, N], PPm)
        Xnext = ca.horzcat(stages[0:nx, 1:N], XN) if N > 1 else XN
        idx = [int(j) for j in idxbu]
        if idx:
            lbu = ca.repmat(lbz[idx], 1, N) - Zs[idx, :]
            ubu = ca.repmat(ubz[idx], 1, N) - Zs[idx, :]
        else:
            lbu = ubu = ca.MX(0, N)
        outs = [A[:, nx:], B, xn - Xnext, ca.horzcat(Q[:, nx:], HN), S[:, nx:], R,
                ca.horzcat(q[:, 1:], gN), r, lbu, ubu, C[:, nx:], D,
                ca.repmat(lh, 1, N) - h, ca.repmat(uh, 1, N) - h]
        return ca.Function(f"{self.name}_ocpqp", [W, X0, Dm, Rf, Pm], [ca.densify(o) for o in outs],
                           ["w", "x0", "d", "ref", "p"],
                           ["A", "B", "b", "Q", "S", "R", "q", "r", "lbu", "ubu", "C", "D", "lg", "ug"])


def _solver_options(settings: NMPCSettings) -> dict[str, Any]:
    name, tol, it = settings.solver, settings.qp_tol, settings.qp_max_iter
    name = "hpipm" if name == "hpipm_ocp" else name
    opts: dict[str, Any] = {"error_on_fail": False}
    if settings.buffered:
        # CasADi's own input check raises inside the buffered MX call, and CasADi then prints every QP matrix to
        # stderr: leave inconsistent or non-finite data to the solver, whose failure status is reported as usual
        opts["inputs_check"] = False
    if name == "hpipm":
        opts["hpipm"] = {"iter_max": it, "res_g_max": tol, "res_b_max": tol, "res_d_max": tol,
                         "res_m_max": tol, "mode": "speed_abs"}
    elif name == "osqp":
        opts["osqp"] = {"verbose": False, "eps_abs": tol, "eps_rel": tol, "max_iter": 50 * it, "polish": True}
        opts["warm_start_primal"] = True
    elif name == "qrqp":
        opts["print_iter"] = False
        opts["print_header"] = False
        opts["max_iter"] = it
    for key, val in settings.solver_options.items():
        if isinstance(val, dict) and isinstance(opts.get(key), dict):
            opts[key] = {**opts[key], **val}
        else:
            opts[key] = val
    return opts


class _BufferedRTI:
    """The QP assembly and the QP solve of one SQP iteration as one CasADi function behind a ``FunctionBuffer``.

    ``fn(w, x0, d, ref, p) -> (Δw, λ_a)`` calls the (compiled) QP-assembly function and the conic solver inside
    one MX graph, so no sparse ``DM`` is ever built or converted in Python: the arguments are copied into
    preallocated NumPy arrays that CasADi reads directly (the Python-side cost of a QP drops from ≈ 0.3 ms to
    a few µs; the solver itself is unchanged). The conic's initial-guess inputs are passed explicitly as zeros
    and ``λ_a`` is requested: the hpipm plugin dereferences both unconditionally and crashes when an MX call
    leaves them empty. The solver's status is read from the conic's memory that the buffer checked out
    (``conic.stats(mem)``); :meth:`__call__` raises :class:`LookupError` if that memory does not exist (the
    caller then uses the plain path). Not re-entrant (one buffer per controller).
    """

    def __init__(self, qp_data: ca.Function, conic: ca.Function, ocp: _OCP, name: str) -> None:
        nv, na = ocp.nv, int(ocp.A_sparsity.size1())
        W, X0, Dm = ca.MX.sym("w", nv), ca.MX.sym("x0", ocp.nx), ca.MX.sym("d", 6)
        Rf, Pm = ca.MX.sym("ref", NR, ocp.N + 1), ca.MX.sym("p", ocp.np_)
        H, g, A, lba, uba, lbx, ubx = qp_data(W, X0, Dm, Rf, Pm)
        sol = conic(h=H, g=g, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx, x0=ca.MX(ca.DM.zeros(nv)),
                    lam_x0=ca.MX(ca.DM.zeros(nv)), lam_a0=ca.MX(ca.DM.zeros(na)))
        self.function = ca.Function(f"{name}_rti", [W, X0, Dm, Rf, Pm], [sol["x"], sol["lam_a"]])
        self.conic = conic
        mem = conic.checkout()  # the index the buffer's call node will check out next
        conic.release(mem)
        self.mem = mem
        self._ins = [np.zeros(nv), np.zeros(ocp.nx), np.zeros(6), np.zeros(NR * (ocp.N + 1)),
                     np.zeros(ocp.np_)]
        self._dw, self._lam_a = np.zeros(nv), np.zeros(na)
        buf, self._trigger = self.function.buffer()
        for i, a in enumerate(self._ins):
            buf.set_arg(i, memoryview(a))
        buf.set_res(0, memoryview(self._dw))
        buf.set_res(1, memoryview(self._lam_a))
        self._buf = buf

    def __call__(self, w: np.ndarray, x0: np.ndarray, d: np.ndarray, ref: np.ndarray,
                 params: np.ndarray) -> tuple[np.ndarray, dict[str, Any]]:
        """Δw and the solver's stats for the QP at ``w`` (``ref``: (N+1, 19) stage references [x_ref, u_ff])."""
        a_w, a_x, a_d, a_r, a_p = self._ins
        a_w[:] = w
        a_x[:] = x0
        a_d[:] = d
        a_r[:] = ref.ravel()  # (N+1, 19) row-major = (19, N+1) column-major, as CasADi stores it
        a_p[:] = params
        self._trigger()
        try:
            stats = self.conic.stats(self.mem)
        except RuntimeError as exc:
            raise LookupError(f"no stats in memory {self.mem} of {self.conic.name()}") from exc
        return self._dw.copy(), stats


class _StructuredRTI:
    """The QP of one SQP iteration assembled by a compiled CasADi function straight into HPIPM's stage blocks
    and solved by HPIPM's own OCP-QP interface (:class:`~spaceval.control.hpipm_ocp.HpipmOcpQP`, memory kept
    between calls). The initial state is not a QP variable (``nx₀ = 0``), only inputs with a finite bound are
    boxed, one-sided bounds are masked. ``fn(w, x0, d, ref) -> (Δw, status, iterations)`` with Δw in the
    controller's layout ``[x0 z0 … x_N]`` (Δx₀ = 0); the assembly writes its outputs in place through a
    ``FunctionBuffer`` and HPIPM writes Δw in place, so a step copies only the inputs.

    With ``settings.qp_hot_start`` a QP starts from the previous QP's multipliers and slacks
    (:meth:`HpipmOcpQP.hot_start`): :meth:`warm` (called with the stage shift of the primal warm start) arms it for
    the next call only (the RTI step's QP; further SQP iterations of the step start cold), :meth:`cold` disarms it
    (reset, failures: the previous QP's solution is then not the linearisation point's)."""

    def __init__(self, ocp: _OCP, settings: NMPCSettings, params: np.ndarray, lbz: np.ndarray, ubz: np.ndarray,
                 lh: np.ndarray, uh: np.ndarray) -> None:
        N, nx, nz, nh = ocp.N, ocp.nx, ocp.nz, ocp.nh
        idx = [j for j in range(nz) if np.isfinite(lbz[j]) or np.isfinite(ubz[j])]
        opts = dict(settings.solver_options.get("hpipm", {}))
        self.qp = HpipmOcpQP([0] + [nx] * N, [nz] * N + [0], [len(idx)] * N + [0], [nh] * N + [0],
                             [idx] * N + [[]], mode=str(opts.pop("mode", HPIPM_MODE)),
                             iter_max=settings.qp_max_iter, tol=settings.qp_tol, mu0=opts.pop("mu0", HPIPM_MU0),
                             cold_mode=str(opts.pop("cold_mode", HPIPM_COLD_MODE)),
                             hot_iter_max=int(opts.pop("hot_iter_max", HPIPM_HOT_ITER_MAX)))
        if opts:
            raise ValueError(f"unsupported hpipm_ocp options: {', '.join(opts)} (mode, mu0, cold_mode, hot_iter_max)")
        for k in range(N):
            for fname, bound in (("lbu", lbz[idx]), ("ubu", ubz[idx]), ("lg", lh), ("ug", uh)):
                if not np.all(np.isfinite(bound)):
                    self.qp.set_masks(fname, k, np.isfinite(bound).astype(float))
        self.function = compile_function(ocp.structured_fn(idx), settings.compiled)
        self._params = np.where(np.isfinite(params), params, 0.0)  # masked bounds: any finite value
        self.dw = np.zeros(ocp.nv)
        nxz = ocp.nxz
        self.qp.bind_primal(self.dw, [k * nxz + nx for k in range(N)] + [N * nxz],
                            [0] + [k * nxz for k in range(1, N + 1)])
        self._ins = [np.zeros(ocp.nv), np.zeros(nx), np.zeros(6), np.zeros(NR * (N + 1)), self._params]
        buf, self._trigger = self.function.buffer()
        for i, a in enumerate(self._ins):
            buf.set_arg(i, memoryview(a))
        for i, name in enumerate(self.function.name_out()):
            buf.set_res(i, memoryview(self.qp.fields[name]))
        self._buf = buf
        self.hot = bool(settings.qp_hot_start)
        mu = settings.qp_hot_start_mu
        # one interior-point iteration then needs a ≈ 100× reduction of λ·t whatever the tolerance (measured: with
        # a fixed 1e-3 and qp_tol = 1e-8 a converging SQP stalls at ‖Δw‖ ≈ 1e-6)
        self.hot_mu = float(100.0 * settings.qp_tol if mu is None else mu)
        self._shift: int | None = None  # stage shift for the next call's hot start (None: cold)
        self.n_hot_failed = 0  # hot-started QPs solved again from a cold start
        self.if_active = bool(settings.qp_hot_start_if_active)
        self.n_cold_inactive = 0  # QPs started cold because nothing was active in the previous solution
        self.n_hot = 0  # hot-started QPs
        self._cooldown = 0  # QPs still to start cold after the last failed hot start

    def warm(self, shift: int) -> None:
        """The next QP is linearised at the previous solution shifted by ``shift`` stages: hot-start it."""
        self._shift = int(shift)

    def cold(self) -> None:
        """The next QP starts cold (a failed step, a cold start of the controller)."""
        self._shift = None

    def reset(self) -> None:
        """As built: no hot start armed, HPIPM's solution memory cleared (a reused controller then solves its
        first QP exactly as a new one does)."""
        self._shift = None
        self._cooldown = 0
        self.qp.clear_solution()

    def __call__(self, w: np.ndarray, x0: np.ndarray, d: np.ndarray, ref: np.ndarray
                 ) -> tuple[np.ndarray, int, int]:
        """Δw (HPIPM's output array, valid until the next call: not a copy), HPIPM status and iterations."""
        a_w, a_x, a_d, a_r, _ = self._ins
        a_w[:] = w
        a_x[:] = x0
        a_d[:] = d
        a_r[:] = ref.ravel()  # (N+1, 19) row-major = (19, N+1) column-major
        self._trigger()
        hot = False
        if self.hot and self._shift is not None:
            if self._cooldown > 0:
                self._cooldown -= 1
            elif not self.if_active or (self.qp.solution_valid and self.qp.has_active()):
                hot = self.qp.hot_start(self._shift, self.hot_mu)
            else:
                self.n_cold_inactive += 1
        self.n_hot += hot
        status, iters = self.qp.solve()
        if hot and status != 0:  # the hot start did not converge within its limit: the same QP from a cold start
            self.n_hot_failed += 1
            self._cooldown = HPIPM_HOT_COOLDOWN
            status, cold_iters = self.qp.solve()
            iters += cold_iters
        # only the step's first QP is hot-started: further SQP iterations of the same step start cold (measured:
        # hot-started, a converging SQP at qp_tol = 1e-8 creeps at ‖Δw‖ ≈ 1e-6 instead of reaching sqp_tol 1e-7)
        self._shift = None
        return self.dw, status, iters


#: the ``extra`` of the records of events a run counts in its summary (fallbacks, restarts; a campaign's row has the
#: counts too, so its runs do not log them: :mod:`spaceval.campaign.execute`)
COUNTED_IN_SUMMARY = {"counted_in_summary": True}


def _sparse_log(n: int, what: str) -> tuple[Any, str]:
    """(the logging call, a suffix for the message) of the n-th event of a run: a warning for the first
    FALLBACK_LOG_FIRST, then for every FALLBACK_LOG_EVERY-th, debug otherwise (a saturated run can fail for minutes:
    one line per step buried a campaign's progress under 70 000 lines); the run's counts are in its summary."""
    level = logging.WARNING if n <= FALLBACK_LOG_FIRST or n % FALLBACK_LOG_EVERY == 0 else logging.DEBUG

    def say(msg: str, *args: Any) -> None:
        log.log(level, msg, *args, extra=COUNTED_IN_SUMMARY)

    return say, (f"; further {what} logged every {FALLBACK_LOG_EVERY}th" if n == FALLBACK_LOG_FIRST else "")


class _ReferenceWindow:
    """Stage references ``[x_ref, u_ff]`` (rows of 19: :meth:`Reference.sample` and
    :meth:`Reference.stage_inputs`) on the stage grid, computed ``block`` stages ahead and reused while the
    controller steps along the same grid (``t = t_anchor + m·dt`` to 1e-9 s): one sampling (≈ 0.15 ms, almost
    independent of its length) per ``block`` stages instead of one per step. Up to ``phases`` grids with
    different anchors are kept, so a control period that is a fraction of ``dt`` (20 Hz control on 0.1 s stages:
    two interleaved grids) is cached as well; ``block = 0`` samples every call. The rows equal
    ``reference.sample(t, N, dt)`` (and the stage inputs) up to rounding of the sample times (≈ 1e-15 s). The
    reference must not be mutated in place (call ``set_reference`` again)."""

    phases = 4

    def __init__(self, reference: Reference, N: int, dt: float, block: int, first_period: float | None = None
                 ) -> None:
        self.reference, self.N, self.dt, self.block = reference, N, dt, max(int(block), 0)
        #: [s] the first stage's u_ff is the reference input averaged over this (the control period) instead of dt
        self.first_period = first_period if first_period is not None and reference.has_inputs else None
        # (anchor, rows, first-stage u_ff of every row or None), most recently created first
        self._grids: list[tuple[float, np.ndarray, np.ndarray | None]] = []

    @property
    def _t0(self) -> float | None:
        """Anchor of the oldest grid (the first sampled time)."""
        return self._grids[-1][0] if self._grids else None

    def rows(self, t: float, n: int) -> np.ndarray:
        """``n`` stage rows (n, 19) from ``t`` on (stage inputs of the last row included)."""
        ref = self.reference
        out = np.empty((n, NR))
        out[:, :NX] = ref.sample(t, n - 1, self.dt)
        out[:, NX:] = ref.stage_inputs(t, n, self.dt)
        return out

    def _first_inputs(self, t: float, n: int) -> np.ndarray | None:
        """The first-stage feed-forward (n, 6) for the rows from ``t`` on (None: rows as they are)."""
        if self.first_period is None:
            return None
        return self.reference.interval_inputs(t + self.dt * np.arange(n), self.first_period)

    def _cached(self, t: float) -> tuple[np.ndarray, np.ndarray | None, int] | None:
        """(rows, first-stage inputs, index of t) of the cached grid through ``t``, or None (a grid through ``t``
        that has run out of its block is dropped, so that it is re-anchored at ``t``)."""
        for i, (t0, rows, ff0) in enumerate(self._grids):
            m = int(round((t - t0) / self.dt))
            if abs(t - (t0 + m * self.dt)) <= 1e-9:
                if 0 <= m and m + self.N < rows.shape[0]:
                    return rows, ff0, m
                del self._grids[i]
                return None
        return None

    def sample(self, t: float) -> np.ndarray:
        """The N + 1 stage rows from ``t`` on (a view into the cached block unless the first row is changed)."""
        if self.block == 0:
            rows, ff0, m = self.rows(t, self.N + 1), self._first_inputs(t, 1), 0
        else:
            hit = self._cached(t)
            if hit is None:
                n = self.N + 1 + self.block
                rows, ff0 = self.rows(float(t), n), self._first_inputs(float(t), n)
                self._grids.insert(0, (float(t), rows, ff0))
                del self._grids[self.phases:]
                hit = (rows, ff0, 0)
            rows, ff0, m = hit
        out = rows[m:m + self.N + 1]
        if ff0 is not None:
            out = out.copy()
            out[0, NX:] = ff0[m]
        return out


# --- controllers --------------------------------------------------------------------------------------------


class _NMPCBase:
    """Shared RTI/SQP machinery; see the module docstring. Subclasses fix the constraints and the output map."""

    def __init__(self, model: ControlAffineModel, settings: NMPCSettings, fe: FeedbackEquivalence | None,
                 lbu: np.ndarray, ubu: np.ndarray, input_polytope: tuple[np.ndarray, np.ndarray] | None,
                 lh_extra: np.ndarray, uh_extra: np.ndarray, uw_polytope_H: np.ndarray | None, name: str,
                 sub: Subspace = FULL) -> None:
        settings.validate()
        self.settings = settings
        self.model = model
        t_build = time.perf_counter()
        self.ocp = _OCP(model, settings, fe, input_polytope, uw_polytope_H, name, sub)
        ocp = self.ocp
        #: the QP's coordinates (spaceval.control.subspace); ``_xs``/``_us``: the kept states and inputs, None if all
        self.subspace = sub
        self._xs = None if sub.full else np.array(sub.xs)
        self._us = None if sub.full else np.array(sub.us)
        self._x_out, self._u_out = list(sub.x_out), list(sub.u_out)
        self.n_offplane = 0  # steps whose measured state or d̂ left the subspace (the reduced QP then ignores that)
        self._F = CompiledFunction(compile_function(ocp.F, settings.compiled))  # the warm start's tail
        xs = ca.SX.sym("x", NX)
        self._K = CompiledFunction(ca.Function("K", [xs], [ca.densify(model.K(xs))]))
        self.lbu, self.ubu = np.asarray(lbu, dtype=float), np.asarray(ubu, dtype=float)
        self._clip_lo = np.where(np.isfinite(self.lbu), self.lbu, -1e12)
        self._clip_hi = np.where(np.isfinite(self.ubu), self.ubu, 1e12)
        # parameter vector
        st = settings
        us = list(sub.us)
        lbz = np.r_[self.lbu[us], np.zeros(ocp.ns)]
        ubz = np.r_[self.ubu[us], np.full(ocp.ns, np.inf)]
        lh, uh = [np.asarray(lh_extra, dtype=float)], [np.asarray(uh_extra, dtype=float)]
        if ocp.ws_dims:
            lo, hi = np.asarray(st.workspace[0], dtype=float), np.asarray(st.workspace[1], dtype=float)
            for j in ocp.ws_dims:
                lh.append(np.array([-np.inf, lo[j]]))
                uh.append(np.array([hi[j], np.inf]))
        lh_v, uh_v = np.concatenate(lh), np.concatenate(uh)
        if lh_v.size != ocp.nh:
            raise AssertionError("path-constraint bound layout mismatch")
        self._params = np.concatenate([np.asarray(st.Q, dtype=float), np.asarray(st.R, dtype=float),
                                       st.terminal_weights, [st.slack_l1, st.slack_l2], lbz, ubz, lh_v, uh_v])
        # the QP solver: HPIPM's OCP interface (default), else a CasADi conic plugin (also the fallback)
        self._struct: _StructuredRTI | None = None
        self._rti: _BufferedRTI | None = None
        self._qp_data: Any = None
        self._qp: Any = None
        if st.solver == "hpipm_ocp":
            try:
                self._struct = _StructuredRTI(ocp, st, self._params, lbz, ubz, lh_v, uh_v)
            except HpipmUnavailable as exc:
                log.warning("%s: HPIPM's OCP-QP interface unavailable (%s): using CasADi's hpipm plugin", name, exc)
        if self._struct is None:
            self._qp_data = compile_function(ocp.qp_fn, settings.compiled)
            qp = {"h": ocp.H_sparsity, "a": ocp.A_sparsity}
            self._qp = ca.conic(f"{name}_conic", self.conic_plugin, qp, _solver_options(settings))
            if settings.buffered and hasattr(ca.Function, "buffer"):
                try:
                    self._rti = _BufferedRTI(self._qp_data, self._qp, ocp, name)
                except RuntimeError as exc:  # CasADi refused the MX graph: keep the plain (slower) path
                    log.warning("buffered QP path unavailable for %s (%s): using plain calls", name, exc)
        self.last_qp_iterations = 0
        self.build_time_s = time.perf_counter() - t_build
        self._reference: Reference | None = None
        self._ref_window: _ReferenceWindow | None = None
        self._nxz = ocp.nxz
        # two persistent iterate buffers: a step shifts the previous solution (in one) into the other and iterates
        # there, with the views of both made once
        self._wbuf = (np.zeros(ocp.nv), np.zeros(ocp.nv))
        self._wviews: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        for b in self._wbuf:
            self._wviews[id(b)] = self._buffer_views(b)
        self.reset()

    # --- public API ------------------------------------------------------------------------------------

    def reset(self) -> None:
        """Forget the warm start and the counters (the reference is kept)."""
        self._w: np.ndarray | None = None
        self._t_prev: float | None = None
        self._have_solution = False
        self.n_steps = 0
        self.n_fallback = 0
        self.n_restart = 0  # steps whose warm-started solve failed and was solved again from the initial guess
        self.n_qp = 0
        self.last_status = "reset"
        self._hist_top = max(int(self.settings.qp_max_iter), 1)
        #: QPs solved since reset() by interior-point (or solver) iterations: entry i counts the QPs that took i
        #: iterations (the last entry: qp_max_iter or more); see qp_iteration_quantile()
        self.qp_iteration_histogram = np.zeros(self._hist_top + 1, dtype=np.int64)
        if self._struct is not None:
            self._struct.reset()

    def set_reference(self, reference: Reference) -> None:
        """Track ``reference`` (a :class:`~spaceval.control.reference.Reference`; time in s from its start). If it
        carries inputs (:meth:`Reference.with_model_feedforward` with this controller's ``model``), their stage
        averages are the feed-forward ``u_ff`` of ``u_ref = u_ff − K(x) d̂``; otherwise ``u_ff = 0``."""
        self._reference = reference
        st = self.settings
        tc = st.control_period if st.control_period is not None and st.control_period < st.dt else None
        self._ref_window = _ReferenceWindow(reference, st.N, st.dt, st.reference_block, tc)

    def qp_iteration_quantile(self, q: float) -> float:
        """The ``q`` quantile (0–1) of the QP iteration counts since :meth:`reset` (NaN before any QP): the
        smallest count with at least a fraction ``q`` of the QPs at or below it."""
        h = self.qp_iteration_histogram
        n = int(h.sum())
        if n == 0:
            return math.nan
        return float(np.searchsorted(np.cumsum(h), q * n))

    @property
    def horizon(self) -> int:
        return self.settings.N

    @property
    def conic_plugin(self) -> str:
        """The CasADi conic plugin of the plain path (``hpipm`` for ``solver='hpipm_ocp'``, its fallback)."""
        return "hpipm" if self.settings.solver == "hpipm_ocp" else self.settings.solver

    @property
    def qp_interface(self) -> str:
        """``'hpipm_ocp'`` (HPIPM's own OCP interface) or ``'casadi:<plugin>'`` (the conic plugin in use)."""
        return "hpipm_ocp" if self._struct is not None else f"casadi:{self.conic_plugin}"

    # --- internals ------------------------------------------------------------------------------------

    def _views(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ocp = self.ocp
        st = w[: ocp.N * ocp.nxz].reshape(ocp.N, ocp.nxz)
        return st[:, : ocp.nx], st[:, ocp.nx:], w[ocp.N * ocp.nxz:]

    def _stage_states(self, w: np.ndarray, first: int = 0, n: int | None = None, rows: int | None = None
                      ) -> np.ndarray:
        """The (rows, n) view of ``w[k·nxz + first : … + n]`` for k = 0..rows−1 (default N + 1 rows of nx: the stage
        states or a part of them; the terminal state ``x_N`` sits at ``N·nxz``, on the same stride as the stage
        blocks)."""
        ocp, b = self.ocp, w.itemsize
        rows = ocp.N + 1 if rows is None else rows
        n = ocp.nx if n is None else n
        return np.ndarray((rows, n), dtype=w.dtype, buffer=w, offset=first * b, strides=(ocp.nxz * b, b))

    def _u_ref(self, x: np.ndarray, d: np.ndarray, u_ff: np.ndarray) -> np.ndarray:
        """``u_ref = u_ff − K(x) d̂`` (``u_ff`` (6) or (n, 6) stage feed-forwards)."""
        return u_ff - self._K(x) @ d

    def _initial_guess(self, x: np.ndarray, ref: np.ndarray, d: np.ndarray) -> np.ndarray:
        """The reference-based start from the full measured state ``x`` (13)."""
        w = np.zeros(self.ocp.nv)
        X, Z, XN = self._views(w)
        r = ref.copy()
        flip = r[:, 3:7] @ x[3:7] < 0
        r[flip, 3:7] *= -1.0
        N, xs, us = self.ocp.N, self._xs, self._us
        if xs is None:
            X[:] = r[:N, :NX]
            X[0] = x
            XN[:] = r[N, :NX]
            Z[:, :6] = self._clip_space(self._u_ref(x, d, r[:N, NX:]))
        else:
            X[:] = r[:N, xs]
            X[0] = x[xs]
            XN[:] = r[N, xs]
            Z[:, :us.size] = self._clip_space(self._u_ref(x, d, r[:N, NX:]))[:, us]
        return w

    def _clip_space(self, u: np.ndarray) -> np.ndarray:
        return np.minimum(np.maximum(u, self._clip_lo), self._clip_hi)

    def _other_buffer(self, w: np.ndarray) -> np.ndarray:
        """The persistent iterate buffer that is not ``w`` (the solution of the last step lives in one of them)."""
        b0, b1 = self._wbuf
        return b1 if w is b0 else b0

    def _buffer_views(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(quaternions (N+1, 4), stage states (N+1, 13), stage inputs (N, 6)) as views of ``w`` (made once for the
        persistent buffers)."""
        v = self._wviews.get(id(w))  # (the buffers live as long as the controller: their ids are theirs)
        if v is None:
            ocp, q = self.ocp, self.subspace.q
            v = (self._stage_states(w, q.start, q.stop - q.start), self._stage_states(w),
                 self._stage_states(w, ocp.nx, ocp.nu, ocp.N))
        return v

    def _shift(self, w: np.ndarray, k: int, d: np.ndarray) -> np.ndarray:
        """``w`` shifted by ``k`` stages into the other persistent buffer (not ``w``); the tail is propagated with
        the last input."""
        out = self._other_buffer(w)
        if k <= 0:
            out[:] = w
            return out
        ocp = self.ocp
        N, nx, nxz = ocp.N, ocp.nx, ocp.nxz
        k = min(k, N)
        keep = (N - k) * nxz
        out[:keep] = w[k * nxz:N * nxz]
        z_last = w[(N - 1) * nxz + nx:N * nxz]
        u_last = z_last[:ocp.nu]
        x = w[N * nxz:]  # the old terminal state starts the tail
        for j in range(N - k, N):
            o = j * nxz
            out[o:o + nx] = x
            out[o + nx:o + nxz] = z_last
            x = self._F(x, u_last, d)
        out[N * nxz:] = x
        return out

    def _solve_qp(self, data: tuple) -> tuple[np.ndarray, str]:
        """Build and solve the QP at ``data = (w, x0, d̂, ref (N+1, 19))``; returns (Δw, status) or raises
        :class:`QPFailure` with the solver's status. Δw may be the solver's own output array (read it before the
        next call, do not modify it)."""
        w, x, d, ref = data
        if self._struct is not None:
            dw, code, its = self._struct(w, x, d, ref)
            self.last_qp_iterations = its
            self.qp_iteration_histogram[min(its, self._hist_top)] += 1
            if code != 0:
                raise QPFailure(f"qp_failed:{STATUS_NAMES.get(code, code)}")
            return dw, "SUCCESS"
        sol = None
        if self._rti is not None:
            try:
                dw, stats = self._rti(w, x, d, ref, self._params)
            except LookupError as exc:  # the buffer's solver memory is not where we expected it
                log.warning("%s: using plain QP calls", exc)
                self._rti = None
        if self._rti is None:
            H, g, A, lba, uba, lbx, ubx = self._qp_data(w, x, d, np.ascontiguousarray(ref.T), self._params)
            sol = self._qp(h=H, g=g, a=A, lba=lba, uba=uba, lbx=lbx, ubx=ubx)
            stats = self._qp.stats()
            dw = np.asarray(sol["x"]).ravel()
        status = str(stats.get("return_status", stats.get("unified_return_status", "?")))
        if self.conic_plugin == "hpipm" and status.lstrip("-").isdigit():
            status = STATUS_NAMES.get(int(status), status)
        self.last_qp_iterations = its = int(stats.get("iter_count", -1))
        if its >= 0:
            self.qp_iteration_histogram[min(its, self._hist_top)] += 1
        if not stats.get("success", False):
            raise QPFailure(f"qp_failed:{status}")
        return dw, status

    def _iterate(self, w: np.ndarray, x: np.ndarray, d: np.ndarray, ref: np.ndarray,
                 max_iter: int, tol: float | None) -> tuple[np.ndarray, int, str, bool]:
        """Up to ``max_iter`` GN-SQP iterations on ``w`` (updated in place); ``tol=None`` means exactly one
        (RTI). Returns (w, iterations, status, ok)."""
        it = 0
        quats = self._buffer_views(w)[0]  # the N+1 quaternions, renormalised after each step
        for it in range(1, max_iter + 1):
            self.n_qp += 1
            try:
                dw, _ = self._solve_qp((w, x, d, ref))
            except QPFailure as exc:
                return w, it, str(exc), False
            except RuntimeError as exc:  # solver plugin errors
                return w, it, f"qp_error:{str(exc).splitlines()[-1][:120]}", False
            if dw.shape != w.shape or not math.isfinite(dw.sum()):  # (a sum of finite steps does not overflow)
                return w, it, "qp_nan", False
            w += dw
            w[:x.size] = x
            nrm = np.einsum("ij,ij->i", quats, quats)
            quats /= np.sqrt(nrm, out=nrm)[:, None]
            if tol is None:
                return w, it, "ok", True
            if float(np.abs(dw).max()) < tol:
                return w, it, "converged", True
        return w, it, "sqp_max_iter", False

    def _solve(self, t: float, x: np.ndarray, d_hat: np.ndarray) -> tuple[np.ndarray, str, int, bool, np.ndarray]:
        """The OCP solve with warm start / fallback; returns (u_space, status, iterations, fallback, w). The
        measured state with its quaternion normalised (before any sign flip) is left in ``self._x_meas``."""
        if self._reference is None:
            raise RuntimeError("set_reference() must be called before step()")
        st = self.settings
        x = np.array(x, dtype=float).reshape(NX)
        x[3:7] /= math.sqrt(float(x[3:7] @ x[3:7]))
        self._x_meas = x
        d = np.asarray(d_hat, dtype=float).reshape(6)
        if not math.isfinite(d.sum()):
            log.warning("non-finite disturbance estimate at t=%.3f s: using zero", t)
            d = np.zeros(6)
        if self._xs is not None:
            self._check_subspace(t, x, d)
        # (N+1, 19): x_ref and u_ff per stage (the first u_ff over the control period: the first input is held for
        # that long only)
        ref = self._ref_window.sample(t)
        cold = self._w is None
        if cold:
            w0 = self._initial_guess(x, ref, d)
            if self._struct is not None:
                self._struct.cold()
        else:
            k = int(round((t - self._t_prev) / st.dt)) if self._t_prev is not None else 0
            w0 = self._shift(self._w, k, d)
            if self._struct is not None:
                self._struct.warm(k)
        xr = x if self._xs is None else x[self._xs]  # the state in the QP's coordinates
        q = self.subspace.q
        if float(w0[q] @ xr[q]) < 0:  # same attitude, other sign: match the warm start
            x = x.copy()
            x[3:7] *= -1.0
            xr = x if self._xs is None else x[self._xs]
        # the start for a fallback: an RTI step leaves w0 unchanged when its QP fails, the iterations of a cold start
        # or an SQP step may not
        w_start = w0.copy() if cold or st.mode != "rti" else w0
        w0[:xr.size] = xr
        if not math.isfinite(x.sum()):
            w, its, status, ok = w0, 0, "state_nonfinite", False
        elif cold:
            w, its, status, ok = self._iterate(w0, xr, d, ref, max(st.init_iterations, 1), st.sqp_tol)
            if status == "sqp_max_iter":  # a cold start needs not be converged; its last QP succeeded
                status, ok = "ok", True
            if st.mode == "sqp" and ok:
                status = "converged" if status == "converged" else status
        elif st.mode == "rti":
            w, its, status, ok = self._iterate(w0, xr, d, ref, 1, None)
        else:
            w, its, status, ok = self._iterate(w0, xr, d, ref, st.sqp_max_iter, st.sqp_tol)
        failed = status
        # a failed QP (not an SQP that ran out of iterations) at the shifted previous solution: solve the step again
        # from the reference-based initial guess (see _restart)
        if not ok and not cold and st.restart and status not in ("sqp_max_iter", "state_nonfinite"):
            w, its_r, status, ok = self._restart(self._x_meas, d, ref)
            its += its_r
        self._t_prev = t
        self.n_steps += 1
        self.last_status = status
        nx, nu = self.ocp.nx, self.ocp.nu
        if ok:
            if status == "restarted":
                self.n_restart += 1
                say, more = _sparse_log(self.n_restart, "restarts")
                say("NMPC solve failed at t=%.3f s (%s): solved again from the reference-based initial guess "
                    "(%d restarts%s)", t, failed, self.n_restart, more)
                status = f"restarted:{failed}"
                self.last_status = status
            self._w = w
            self._have_solution = True
            return self._input(w[nx:nx + nu]), status, its, False, w
        if failed != status:  # the restart failed too: report the warm-started QP's failure
            status = self.last_status = failed
        self.n_fallback += 1
        if self._struct is not None:
            self._struct.cold()
        n = self.n_fallback
        say, more = _sparse_log(n, "failures")
        if self._have_solution:
            say("NMPC solve failed at t=%.3f s (%s): using the shifted previous solution (%d fallbacks%s)",
                t, status, n, more)
            self._w = w_start
            self._w[:nx] = xr
            u = self._input(w_start[nx:nx + nu])
        else:
            say("NMPC solve failed at t=%.3f s (%s) with no previous solution: using the clipped u_ref "
                "(%d fallbacks%s)", t, status, n, more)
            self._w = None
            u = self._clip_space(self._u_ref(x, d, ref[0, NX:]))
        if not np.isfinite(u).all():  # e.g. a non-finite state in K(x): the feed-forward alone, else zero
            u = self._clip_space(np.nan_to_num(ref[0, NX:], nan=0.0, posinf=0.0, neginf=0.0))
        return u, status, its, True, w_start

    def _restart(self, x: np.ndarray, d: np.ndarray, ref: np.ndarray) -> tuple[np.ndarray, int, str, bool]:
        """The step solved again from the reference-based initial guess (:meth:`_initial_guess`, HPIPM started
        cold) after the QP at the shifted previous solution failed: one QP (RTI) or up to ``sqp_max_iter`` (SQP).
        Returns (w, QPs, status, ok) with status ``'restarted'`` on success.

        Why: the failed QP says its linearisation point is unusable, and the fallback keeps that point (shifted)
        as the next step's warm start, so without a restart every later QP is linearised at (almost) the same
        point and fails the same way. Measured on a campaign run (planar, run 895): one d̂ of the EKF's start
        transient with τ_z = −2.7 N·m (U: ±0.24) made the RTI step predict a spin-up to 47 rad/s; at ω·dt ≈ 4.6
        rad per stage the RK4 step of the body-frame transport −ω × v has gain |R(iω·dt)| ≈ 14 (RK4 is stable for
        ω·dt < 2.83), the linearised dynamics grew by 1e7 over the horizon, HPIPM stopped at its iteration limit
        and every later QP of the run failed (1500 fallbacks). The reference is independent of that history."""
        if self._struct is not None:
            self._struct.cold()
        w0 = self._initial_guess(x, ref, d)
        xr = x if self._xs is None else x[self._xs]
        st = self.settings
        if st.mode == "rti":
            w, its, status, ok = self._iterate(w0, xr, d, ref, 1, None)
        else:
            w, its, status, ok = self._iterate(w0, xr, d, ref, st.sqp_max_iter, st.sqp_tol)
        return w, its, ("restarted" if ok else status), ok

    def _input(self, z: np.ndarray) -> np.ndarray:
        """The full input (6) of the QP's input ``z`` (a copy)."""
        if self._us is None:
            return z.copy()
        u = np.zeros(NU)
        u[self._us] = z
        return u

    def _check_subspace(self, t: float, x: np.ndarray, d: np.ndarray) -> None:
        """Count (and log once) a step whose measured state or d̂ is not on the QP's subspace: the reduced QP is the
        full OCP only there (spaceval.control.subspace; a planar plant keeps both exactly on it)."""
        if any(x[j] != 0.0 for j in self._x_out) or any(d[j] != 0.0 for j in self._u_out):
            self.n_offplane += 1
            if self.n_offplane == 1:
                log.warning("t=%.3f s: the measured state or d̂ leaves the %s subspace the QP is posed in (its "
                            "out-of-plane part is ignored)", t, self.subspace.name)

    def _prediction(self, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        _, X, U = self._buffer_views(w)
        sub = self.subspace
        if sub.full:
            return X.copy(), U.copy()
        return sub.expand_states(X), sub.expand_inputs(U)  # (new arrays)


def planar_qp_exact(platform: Platform) -> bool:
    """Whether the space NMPC of ``platform`` may pose its QP on the plane (``NMPCSettings.planar``) as the same
    OCP: a planar platform (its plant and sensor keep the robot in the plane), no orbit (no Clohessy–Wiltshire
    terms), and an inertia without x–z and y–z products (``ω × Jω`` horizontal-free for ``ω = (0, 0, r)``)."""
    J = np.asarray(platform.rigid_body.inertia, dtype=float)
    return bool(platform.planar) and platform.orbit is None and J[0, 2] == 0.0 and J[1, 2] == 0.0


class SpaceNMPC(_NMPCBase):
    """The space robot's NMPC (eq. mpc_sp) on M_sp with the input set U_sp.

    Parameters
    ----------
    platform:
        The space platform (rigid body, orbit, U box). ``model`` overrides the default
        ``SpaceRobotModel(platform.rigid_body, platform.orbit)``.
    settings:
        :class:`NMPCSettings`.
    input_polytope:
        ``(H (k×6), b (k,))``: use ``{u : H u ≤ b}`` [N, N·m] as U_sp instead of the platform's box (the box is
        still applied as simple bounds unless ``U`` is given too).
    U:
        ``(lower (6), upper (6))`` box overriding ``platform.U`` (e.g. a tightened set).
    """

    def __init__(self, platform: Platform, settings: NMPCSettings | None = None,
                 model: ControlAffineModel | None = None,
                 input_polytope: tuple[np.ndarray, np.ndarray] | None = None,
                 U: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        self.platform = platform
        model = model or SpaceRobotModel(platform.rigid_body, platform.orbit)
        lo, hi = U if U is not None else platform.U
        lh = np.full(0 if input_polytope is None else len(input_polytope[1]), -np.inf)
        uh = np.zeros(0) if input_polytope is None else np.asarray(input_polytope[1], dtype=float)
        self.input_polytope = input_polytope
        settings = settings or NMPCSettings()
        if settings.planar and not planar_qp_exact(platform):
            raise ValueError(f"planar=True needs a planar platform without an orbit whose inertia has no x–z or y–z "
                             f"products (M_sp closed on the plane); {platform.name!r} is not")
        super().__init__(model, settings, None, np.asarray(lo, dtype=float), np.asarray(hi, dtype=float),
                         input_polytope, lh, uh, None, "nmpc_sp", PLANAR if settings.planar else FULL)

    def step(self, t: float, x: np.ndarray, d_hat: np.ndarray) -> ControlOutput:
        """One control step at time ``t`` [s] (reference time) from the measured state ``x`` (13) with the
        disturbance estimate ``d_hat`` (6) = [F_d (N, world), τ_d (N·m, body)]."""
        t0 = time.perf_counter()
        u, status, its, fb, w = self._solve(t, x, d_hat)
        u = self._clip_space(u)
        Xp, Up = self._prediction(w)
        return ControlOutput(u=u, u_space=u.copy(), status=status, solve_time_s=time.perf_counter() - t0,
                             iterations=its, fallback=fb, x_pred=Xp, u_pred=Up)


class UnderwaterNMPC(_NMPCBase):
    """The feedback-equivalent underwater NMPC (eq. mpc_uw): M_sp prediction, ``u_{sp→uw}(x_k, u_k) ∈ U_uw`` at
    every stage, applied input ``u_uw = u_{sp→uw}(x_0, u_0)`` (clipped to U_uw).

    Parameters
    ----------
    space_platform, underwater_platform:
        The emulated spacecraft (its rigid body / orbit give M_sp) and the underwater vehicle (rigid body and
        hydrodynamics give M_uw; its U box is U_uw unless ``U_uw`` is given).
    settings:
        :class:`NMPCSettings`.
    space_model, underwater_model:
        Override the models built from the platforms.
    U_uw:
        ``(lower (6), upper (6))`` [N, N·m] box of applied underwater wrenches (e.g. a tightened set).
    limit_space_input:
        Also keep the spacecraft wrench ``u`` inside the space platform's U (not in the paper; default off).
    """

    def __init__(self, space_platform: Platform, underwater_platform: Platform, settings: NMPCSettings | None = None,
                 space_model: ControlAffineModel | None = None, underwater_model: ControlAffineModel | None = None,
                 U_uw: tuple[np.ndarray, np.ndarray] | None = None, limit_space_input: bool = False) -> None:
        self.space_platform = space_platform
        self.underwater_platform = underwater_platform
        space_model = space_model or SpaceRobotModel(space_platform.rigid_body, space_platform.orbit)
        if underwater_model is None:
            if underwater_platform.hydro is None:
                raise ValueError(f"platform {underwater_platform.name!r} has no hydrodynamics")
            underwater_model = UnderwaterModel(underwater_platform.rigid_body, underwater_platform.hydro)
        self.underwater_model = underwater_model
        if settings is not None and settings.planar:
            raise ValueError("planar=True is for the space NMPC: the underwater robot moves out of the plane")
        self.fe = FeedbackEquivalence(space_model, underwater_model)
        self._fe = self.fe.compiled()
        lo_uw, hi_uw = U_uw if U_uw is not None else underwater_platform.U
        self.U_uw = (np.asarray(lo_uw, dtype=float), np.asarray(hi_uw, dtype=float))
        if limit_space_input:
            lbu, ubu = (np.asarray(a, dtype=float) for a in space_platform.U)
        else:
            lbu, ubu = np.full(6, -np.inf), np.full(6, np.inf)
        super().__init__(space_model, settings or NMPCSettings(), self.fe, lbu, ubu, None,
                         self.U_uw[0], self.U_uw[1], None, "nmpc_uw")

    def step(self, t: float, x: np.ndarray, d_hat: np.ndarray) -> ControlOutput:
        """One control step at time ``t`` [s] from the measured underwater state ``x`` (13) with the
        space-equivalent disturbance estimate ``d_hat`` (6) (space-model EKF of the :class:`DualEKF`)."""
        t0 = time.perf_counter()
        u_sp, status, its, fb, w = self._solve(t, x, d_hat)
        u_uw = self._fe(self._x_meas, u_sp)  # the measured state, quaternion normalised
        if not np.isfinite(u_uw).all():
            u_uw = np.zeros(6)
        u_uw = np.minimum(np.maximum(u_uw, self.U_uw[0]), self.U_uw[1])
        Xp, Up = self._prediction(w)
        return ControlOutput(u=u_uw, u_space=u_sp, status=status, solve_time_s=time.perf_counter() - t0,
                             iterations=its, fallback=fb, x_pred=Xp, u_pred=Up)


__all__ = ["DEFAULT_Q", "DEFAULT_R", "ControlOutput", "NMPCSettings", "QPFailure", "SpaceNMPC", "UnderwaterNMPC",
           "input_error", "planar_qp_exact", "state_error"]
