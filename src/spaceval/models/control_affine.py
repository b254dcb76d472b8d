"""Common machinery of the 13-state nonlinear models in control-affine form.

State ``x = [p_W (3) m, q_WB (4), v_B (3) m/s, ω_B (3) rad/s]``, input ``u = [F_B (3) N, τ_B (3) N·m]``,
disturbance ``d = [F_d (3) N in W, τ_d (3) N·m in B]``. Every model here has a constant 6×6 mass matrix
``M`` and is written as

    ṗ = R(q) v,   q̇ = ½ q ⊗ [0, ω],   M ν̇ = φ(x) + u + F(η) d,   F(η) = blkdiag(R(q)ᵀ, I₃),

where ``φ(x)`` is the model's *generalised drift wrench* (Coriolis, damping, restoring, orbital terms, in
the body frame). In the paper's notation (eq. 2 and 4):

    f(x) = [J(η) ν; M⁻¹ φ(x)],   g(x) = [0₇ₓ₆; M⁻¹],   C(x) = [0₇ₓ₆; M⁻¹ F(η)],   K(x) = F(η),

so ``g(x) K(x) = C(x)`` holds exactly (Assumption 1, matched disturbances).

A subclass only writes ``_drift_wrench_c`` once, on component lists; the class evaluates it on Python
floats (one state, the fastest path), NumPy batches ``(B, 13)`` or CasADi SX/MX columns, depending on
the type of ``x`` (see :mod:`spaceval.models.backend`). ``x`` must carry a unit quaternion: ``R(q)`` is the
unit-quaternion formula and is not renormalised inside the model.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import casadi as ca
import numpy as np

from spaceval.models.backend import (
    CASADI,
    Backend,
    CompiledFunction,
    ConstMatrix,
    Vec,
    join_backend,
    split,
)
from spaceval.models.quaternion import quat_rate_c, rotmat_c

NX, NU, ND = 13, 6, 6
POS, QUAT, VEL, OMEGA = slice(0, 3), slice(3, 7), slice(7, 10), slice(10, 13)


class ControlAffineModel(ABC):
    """A 6-DoF rigid-body-type model ``ẋ = f(x) + g(x) u + C(x) d`` with constant mass matrix.

    Numeric calls take ``x`` of shape ``(13,)`` (returns ``(13,)``, ``(13, 6)``, …) or ``(B, 13)``
    (returns ``(B, 13)``, ``(B, 13, 6)``, …). Symbolic calls take a CasADi ``SX``/``MX`` column and
    return CasADi expressions. :meth:`casadi_function` gives compiled ``ca.Function`` objects.
    """

    nx: int = NX
    nu: int = NU
    nd: int = ND

    def __init__(self, mass_matrix: np.ndarray) -> None:
        M = np.array(mass_matrix, dtype=float)
        if M.shape != (6, 6) or not np.allclose(M, M.T, rtol=0, atol=1e-12 * np.abs(M).max()):
            raise ValueError("mass matrix must be a symmetric 6×6 matrix")
        if np.linalg.eigvalsh(M).min() <= 0:
            raise ValueError("mass matrix must be positive definite")
        self._M = ConstMatrix(M)
        self._Minv = ConstMatrix(np.linalg.inv(M))
        self._functions: dict[str, ca.Function] = {}
        self._compiled: dict[str, CompiledFunction] = {}

    # --- to be provided by a model ------------------------------------------------------------

    @abstractmethod
    def _drift_wrench_c(self, p: Vec, q: Vec, v: Vec, w: Vec, R: list[Vec], p_dot: Vec, be: Backend) -> Vec:
        """φ(x): body-frame generalised force [N, N·m] with M ν̇ = φ(x) + u + F(η) d.

        ``R`` are the rows of R(q) and ``p_dot = R v`` (world frame), passed so models need not recompute them.
        """

    # --- mass matrix ----------------------------------------------------------------------------

    @property
    def mass_matrix(self) -> np.ndarray:
        """M [kg, kg·m; 6×6, body frame] multiplying ν̇ = [v̇_B, ω̇_B]."""
        return self._M.value.copy()

    @property
    def mass_matrix_inv(self) -> np.ndarray:
        """M⁻¹ (6×6)."""
        return self._Minv.value.copy()

    # --- component-level equations (single source for every backend) --------------------------

    def _parts(self, xc: Vec, be: Backend) -> tuple[Vec, Vec, Vec, Vec, list[Vec], Vec]:
        p, q, v, w = xc[0:3], xc[3:7], xc[7:10], xc[10:13]
        R = rotmat_c(q)
        p_dot = [R[i][0] * v[0] + R[i][1] * v[1] + R[i][2] * v[2] for i in range(3)]
        return p, q, v, w, R, p_dot

    def _wrench_c(self, xc: Vec, be: Backend) -> Vec:
        p, q, v, w, R, p_dot = self._parts(xc, be)
        return self._drift_wrench_c(p, q, v, w, R, p_dot, be)

    def _xdot_c(self, xc: Vec, uc: Vec | None, dc: Vec | None, be: Backend) -> Vec:
        p, q, v, w, R, p_dot = self._parts(xc, be)
        wrench = self._drift_wrench_c(p, q, v, w, R, p_dot, be)
        if uc is not None:
            wrench = [a + b for a, b in zip(wrench, uc, strict=True)]
        if dc is not None:
            Fd, td = dc[0:3], dc[3:6]
            Fd_B = [R[0][j] * Fd[0] + R[1][j] * Fd[1] + R[2][j] * Fd[2] for j in range(3)]
            wrench = [a + b for a, b in zip(wrench, Fd_B + td, strict=True)]
        return p_dot + quat_rate_c(q, w) + self._Minv.apply(wrench)

    def _g_rows(self) -> list[Vec]:
        return [[0.0] * 6 for _ in range(7)] + [list(r) for r in self._Minv.value.tolist()]

    def _F_rows(self, q: Vec) -> list[Vec]:
        R = rotmat_c(q)
        Rt = [[R[j][i] for j in range(3)] for i in range(3)]
        return [[*Rt[0], 0.0, 0.0, 0.0], [*Rt[1], 0.0, 0.0, 0.0], [*Rt[2], 0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, 1.0]]

    def _C_rows(self, q: Vec) -> list[Vec]:
        R = rotmat_c(q)
        Mi = self._Minv.value
        rows: list[Vec] = [[0.0] * 6 for _ in range(7)]
        for i in range(6):
            # (M⁻¹ F)_{ij} = Σ_k M⁻¹_{ik} Rᵀ_{kj} = Σ_k M⁻¹_{ik} R_{jk} for j < 3, M⁻¹_{ij} otherwise
            row: Vec = []
            for j in range(3):
                acc: Any = 0.0
                for k in range(3):
                    if Mi[i, k] != 0.0:
                        acc = acc + float(Mi[i, k]) * R[j][k]
                row.append(acc)
            row.extend(float(Mi[i, j]) for j in range(3, 6))
            rows.append(row)
        return rows

    # --- public evaluation (numeric or symbolic, by the type of x) ----------------------------

    def f(self, x: Any) -> Any:
        """Drift f(x) [13]: ``[R v; ½ q ⊗ ω; M⁻¹ φ(x)]``."""
        xc, be = split(x, NX)
        return be.stack(self._xdot_c(xc, None, None, be))

    def g(self, x: Any) -> Any:
        """Input matrix g(x) = [0₇ₓ₆; M⁻¹] (13×6; constant)."""
        xc, be = split(x, NX)
        return _as_matrix(be, self._g_rows(), xc)

    def C(self, x: Any) -> Any:
        """Disturbance matrix C(x) = [0₇ₓ₆; M⁻¹ F(η)] (13×6)."""
        xc, be = split(x, NX)
        return _as_matrix(be, self._C_rows(xc[3:7]), xc)

    def K(self, x: Any) -> Any:
        """K(x) = F(η) = blkdiag(R(q)ᵀ, I₃) (6×6), so that g(x) K(x) = C(x)."""
        xc, be = split(x, NX)
        return _as_matrix(be, self._F_rows(xc[3:7]), xc)

    def F(self, x: Any) -> Any:
        """F(η) = blkdiag(R(q)ᵀ, I₃): maps d = [F_d (W), τ_d (B)] to a body wrench."""
        return self.K(x)

    def drift_wrench(self, x: Any) -> Any:
        """φ(x) [6; N, N·m; body]: the generalised force with M ν̇ = φ(x) + u + F(η) d."""
        xc, be = split(x, NX)
        return be.stack(self._wrench_c(xc, be))

    def xdot(self, x: Any, u: Any = None, d: Any = None) -> Any:
        """Full dynamics ``f(x) + g(x) u + C(x) d`` [13]; ``u`` and ``d`` default to zero.

        ``u = [F_B, τ_B]`` (body), ``d = [F_d (world), τ_d (body)]``. Shapes broadcast: one state with a batch
        of inputs, or a batch of states with one input.
        """
        xc, be_x = split(x, NX)
        uc, be_u = (None, be_x) if u is None else split(u, NU)
        dc, be_d = (None, be_x) if d is None else split(d, ND)
        be = join_backend(be_x, be_u, be_d)
        return be.stack(self._xdot_c(xc, uc, dc, be))

    # --- compiled CasADi functions --------------------------------------------------------------

    def casadi_function(self, name: str = "xdot", sym: type = ca.SX) -> ca.Function:
        """A cached ``ca.Function``: ``"xdot"`` (x, u, d) -> ẋ, ``"f"``, ``"g"``, ``"C"``, ``"K"`` (x) -> ·,
        ``"drift_wrench"`` (x) -> φ. ``sym`` is ``ca.SX`` (default, fastest to evaluate) or ``ca.MX``.
        """
        key = f"{name}:{sym.__name__}"
        if key not in self._functions:
            x = sym.sym("x", NX)
            if name == "xdot":
                u, d = sym.sym("u", NU), sym.sym("d", ND)
                fn = ca.Function(name, [x, u, d], [self.xdot(x, u, d)], ["x", "u", "d"], ["xdot"])
            elif name in ("f", "g", "C", "K", "drift_wrench"):
                fn = ca.Function(name, [x], [sym(getattr(self, name)(x))], ["x"], [name])
            else:
                raise ValueError(f"unknown function {name!r}")
            self._functions[key] = fn
        return self._functions[key]

    def compiled(self, name: str = "xdot") -> CompiledFunction:
        """The fast numeric path for one state: ``casadi_function(name)`` behind a zero-copy buffer.

        ``model.compiled("xdot")(x, u, d)`` returns ẋ as a ``(13,)`` array in ≈1 µs (see the package notes);
        ``u``/``d`` may be ``None`` (zero). Not re-entrant (one buffer per model and name).
        """
        if name not in self._compiled:
            self._compiled[name] = CompiledFunction(self.casadi_function(name))
        return self._compiled[name]


def _as_matrix(be: Backend, rows: list[Vec], xc: Vec) -> Any:
    """Stack matrix rows; constant matrices of a batch are broadcast to the batch shape."""
    out = be.stack_matrix(rows)
    if be is CASADI:
        return out
    batch = np.broadcast_shapes(*(np.shape(c) for c in xc))
    return np.broadcast_to(out, (*batch, *out.shape[-2:])).copy() if batch else out


__all__ = ["ND", "NU", "NX", "OMEGA", "POS", "QUAT", "VEL", "ControlAffineModel"]
