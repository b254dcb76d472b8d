"""The coordinates an NMPC's QP is posed in: all 13 states and 6 inputs, or the plane's.

A planar platform (ATMOS on its air bearings) moves in ``(x, y, yaw)``: its plant keeps ``z = 0``, a level
attitude (``q_x = q_y = 0``) and ``v_z = ω_x = ω_y = 0`` exactly, its sensor measures them as exactly 0, and its
EKF's out-of-plane disturbance estimates ``F_z, τ_x, τ_y`` stay exactly 0 (the filter's Jacobians are
block-diagonal there). On that subspace the space model M_sp is closed: with a level attitude and
``ω = (0, 0, r)`` the drift ``−ω × v`` is horizontal and ``ω × Jω = 0`` for the diagonal inertia, so RK4 maps a
planar state driven by a planar wrench ``(F_x, F_y, τ_z)`` to a planar state — bit for bit, since every
out-of-plane term is a product with an exact zero. The space NMPC's OCP (cost, constraints, horizon, model)
restricted to that subspace is therefore the same problem as the full one whenever the measured state, d̂ and the
reference are planar: the out-of-plane residual rows are zero and independent of the planar variables (they add
nothing to the Gauss–Newton Hessian or gradient), the out-of-plane inputs' bounds are inactive at 0, and by the
reflection symmetry of the QP (z → −z, roll → −roll, pitch → −pitch) its unique solution has zero out-of-plane
components. What differs is only the interior point's path (its complementarity measure and step lengths run over
fewer inequalities): the solutions agree to the QP tolerance (tested).

:data:`PLANAR` poses the QP in the 7 states ``[x, y, q_w, q_z, v_x, v_y, ω_z]`` and the 3 inputs
``[F_x, F_y, τ_z]`` (instead of 13 and 6); :data:`FULL` is the identity.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

NX, NU, NE = 13, 6, 12  # full state, input, and state-error sizes


@dataclass(frozen=True)
class Subspace:
    """Which of the 13 states (``xs``), 6 inputs (``us``) and 12 state-error rows ``[p, ε_q, v, ω]`` (``es``) a QP
    keeps; ``q`` the quaternion's components in the kept state (a contiguous slice)."""

    name: str
    xs: tuple[int, ...]
    us: tuple[int, ...]
    es: tuple[int, ...]
    q: slice

    @property
    def nx(self) -> int:
        return len(self.xs)

    @property
    def nu(self) -> int:
        return len(self.us)

    @property
    def full(self) -> bool:
        return self.nx == NX and self.nu == NU

    @property
    def x_out(self) -> tuple[int, ...]:
        """The states left out (0 on the subspace)."""
        return tuple(j for j in range(NX) if j not in self.xs)

    @property
    def u_out(self) -> tuple[int, ...]:
        """The inputs left out (0 on the subspace)."""
        return tuple(j for j in range(NU) if j not in self.us)

    def embed_x(self, xr: Any) -> Any:
        """The full 13-state (CasADi) of a kept state ``xr``: the others exactly 0."""
        return _embed(xr, self.xs, NX)

    def embed_u(self, ur: Any) -> Any:
        """The full 6-input (CasADi) of a kept input ``ur``."""
        return _embed(ur, self.us, NU)

    def state_index(self, j: int) -> int | None:
        """Where full state ``j`` sits in the kept state (None: left out)."""
        return self.xs.index(j) if j in self.xs else None

    def expand_states(self, X: np.ndarray) -> np.ndarray:
        """Kept states (n, nx) -> full states (n, 13), the others 0 (``X`` itself for the full space)."""
        if self.full:
            return X
        out = np.zeros((X.shape[0], NX))
        out[:, _index(self.xs)] = X
        return out

    def expand_inputs(self, U: np.ndarray) -> np.ndarray:
        """Kept inputs (n, nu) or (nu,) -> full inputs (n, 6) or (6,), the others 0 (``U`` itself for the full
        space)."""
        if self.full:
            return U
        out = np.zeros((*U.shape[:-1], NU))
        out[..., _index(self.us)] = U
        return out


_INDEX: dict[tuple[int, ...], np.ndarray] = {}


def _index(idx: tuple[int, ...]) -> np.ndarray:
    """``idx`` as an index array, made once."""
    a = _INDEX.get(idx)
    if a is None:
        a = _INDEX[idx] = np.array(idx, dtype=np.intp)
    return a


def _embed(v: Any, idx: tuple[int, ...], n: int) -> Any:
    parts: list[Any] = [0.0] * n
    for k, j in enumerate(idx):
        parts[j] = v[k]
    return ca.vertcat(*parts)


FULL = Subspace("full", tuple(range(NX)), tuple(range(NU)), tuple(range(NE)), slice(3, 7))
#: the plane: [x, y, q_w, q_z, v_x, v_y, ω_z], [F_x, F_y, τ_z], errors [p_x, p_y, ε_qz, v_x, v_y, ω_z]
PLANAR = Subspace("planar", (0, 1, 3, 6, 7, 8, 12), (0, 1, 5), (0, 1, 5, 6, 7, 11), slice(2, 4))

__all__ = ["FULL", "PLANAR", "Subspace"]
