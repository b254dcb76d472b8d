"""Feedback equivalence (paper eq. 19): make the underwater model M_uw behave as the space model M_sp.

    u_{sp→uw}(x, u) = g_uw(x)† (f_sp(x) + g_sp(x) u − f_uw(x)).

Both models share the state and the kinematics ``[J(η) ν]``, so the first 7 rows of the bracket vanish,
and ``g = [0₇ₓ₆; M⁻¹]`` has full column rank with ``g_uw† = [0₆ₓ₇, M_uw]`` exactly (``(gᵀg)⁻¹gᵀ``). With
each model's drift wrench φ (``M ν̇ = φ(x) + u + F d``, see :mod:`spaceval.models.control_affine`):

    u_{sp→uw}(x, u) = M_uw (M_sp⁻¹ (u + φ_sp(x)) − M_uw⁻¹ φ_uw(x)) = T (u + φ_sp(x)) − φ_uw(x),
    T = M_uw M_sp⁻¹ (constant),

which costs two drift evaluations and one constant 6×6 product, and is exact (no run-time pseudo-inverse).
Inputs and outputs are body wrenches ``[F_B (N), τ_B (N·m)]``; ``x`` is the common 13-state.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from spaceval.models.backend import CompiledFunction, ConstMatrix, join_backend, split
from spaceval.models.control_affine import NU, NX, ControlAffineModel


class FeedbackEquivalence:
    """``u_{sp→uw}(x, u)`` for a pair of control-affine models; numeric or CasADi by the type of ``x``.

    Parameters
    ----------
    space:
        The model to be emulated (M_sp, optionally with CW terms).
    underwater:
        The model of the vehicle that is actuated (M_uw).
    """

    def __init__(self, space: ControlAffineModel, underwater: ControlAffineModel) -> None:
        self.space = space
        self.underwater = underwater
        self.T = underwater.mass_matrix @ space.mass_matrix_inv
        self._T = ConstMatrix(self.T)
        self._fn: dict[str, ca.Function] = {}
        self._compiled: CompiledFunction | None = None

    def __call__(self, x: Any, u: Any) -> Any:
        """Underwater body wrench [N, N·m] that makes M_uw follow M_sp driven by ``u``.

        ``x``: ``(13,)``, ``(B, 13)`` or CasADi column; ``u``: ``(6,)``, ``(B, 6)`` or CasADi column.
        """
        xc, be_x = split(x, NX)
        uc, be_u = split(u, NU)
        be = join_backend(be_x, be_u)
        phi_sp = self.space._wrench_c(xc, be)
        phi_uw = self.underwater._wrench_c(xc, be)
        a = self._T.apply([ui + pi for ui, pi in zip(uc, phi_sp, strict=True)])
        return be.stack([ai - pi for ai, pi in zip(a, phi_uw, strict=True)])

    def casadi_function(self, sym: type = ca.SX) -> ca.Function:
        """``ca.Function`` ``u_sp_to_uw`` (x, u) -> u_uw."""
        key = sym.__name__
        if key not in self._fn:
            x, u = sym.sym("x", NX), sym.sym("u", NU)
            self._fn[key] = ca.Function("u_sp_to_uw", [x, u], [self(x, u)], ["x", "u"], ["u_uw"])
        return self._fn[key]

    def compiled(self) -> CompiledFunction:
        """Fast numeric single-state law ``(x, u) -> u_uw`` (compiled SX behind a buffer, ≈1 µs)."""
        if self._compiled is None:
            self._compiled = CompiledFunction(self.casadi_function())
        return self._compiled


def feedback_equivalence_pinv(space: ControlAffineModel, underwater: ControlAffineModel, x: np.ndarray,
                              u: np.ndarray) -> np.ndarray:
    """Reference implementation of eq. 19 with a generic pseudo-inverse (slow; for tests and checks)."""
    rhs = space.f(x) + space.g(x) @ u - underwater.f(x)
    return np.linalg.pinv(underwater.g(x)) @ rhs
