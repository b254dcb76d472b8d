"""Physical parameters the models consume: plain, immutable, SI, in the FLU body frame (docs/conventions.md).

Platform data files (``spaceval/platforms/data/*.yaml``) are loaded into these; models never read
files themselves. Fossen's (NED/FRD) coefficients are converted once, when the file is loaded:
diagonal mass and damping coefficients are the same in FRD and FLU; offsets such as ``r_b`` and
thruster positions are given in FLU in the data files (z up).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

STANDARD_GRAVITY = 9.81  # m/s², used when a platform file gives none


@dataclass(frozen=True)
class RigidBodyParams:
    """Mass [kg] and inertia about the centre of gravity [kg·m², 3×3, body frame]."""

    mass: float
    inertia: np.ndarray

    def __post_init__(self) -> None:
        J = np.asarray(self.inertia, dtype=float)
        if J.shape == (3,):
            J = np.diag(J)
        object.__setattr__(self, "inertia", J)
        if not self.mass > 0:
            raise ValueError("mass must be positive")
        if J.shape != (3, 3) or not np.allclose(J, J.T) or np.linalg.eigvalsh(J).min() <= 0:
            raise ValueError("inertia must be a symmetric positive-definite 3×3 matrix")


@dataclass(frozen=True)
class HydroParams:
    """Fossen (2021) hydrodynamic and hydrostatic parameters, body frame FLU, about the CG.

    ``added_mass`` is the 6×6 M_A (positive semidefinite; a 6-vector means the diagonal
    [X_u̇, Y_v̇, Z_ẇ, K_ṗ, M_q̇, N_ṙ] as positive numbers). ``linear_damping`` D_L and
    ``quadratic_damping`` D_NL are 6-vectors (positive), so that D(ν) = diag(D_L) + diag(D_NL)|ν|.
    ``weight`` W = m g and ``buoyancy`` B = ρ g ∇ in newtons; ``r_g`` and ``r_b`` the centres of gravity
    and buoyancy relative to the body origin [m, FLU].
    """

    added_mass: np.ndarray
    linear_damping: np.ndarray
    quadratic_damping: np.ndarray
    weight: float
    buoyancy: float
    r_g: np.ndarray
    r_b: np.ndarray

    def __post_init__(self) -> None:
        MA = np.asarray(self.added_mass, dtype=float)
        if MA.shape == (6,):
            MA = np.diag(MA)
        object.__setattr__(self, "added_mass", MA)
        for name in ("linear_damping", "quadratic_damping", "r_g", "r_b"):
            object.__setattr__(self, name, np.asarray(getattr(self, name), dtype=float))
        if MA.shape != (6, 6):
            raise ValueError("added_mass must be 6×6 or a 6-vector")
        if self.linear_damping.shape != (6,) or self.quadratic_damping.shape != (6,):
            raise ValueError("damping coefficients must be 6-vectors")
        if self.r_g.shape != (3,) or self.r_b.shape != (3,):
            raise ValueError("r_g and r_b must be 3-vectors")


@dataclass(frozen=True)
class OrbitParams:
    """Circular reference orbit for Clohessy–Wiltshire relative motion (Hill frame)."""

    altitude: float = 700e3  # m
    mu: float = 3.986004418e14  # m³/s², Earth (WGS-84 / EGM-96)
    earth_radius: float = 6378.137e3  # m

    @property
    def mean_motion(self) -> float:
        """n = sqrt(μ / a³) [rad/s]."""
        a = self.earth_radius + self.altitude
        return float(np.sqrt(self.mu / a**3))


def params_key(*values: Any) -> tuple[Any, ...]:
    """A hashable key of parameter values: dataclasses by their fields, arrays by shape and bytes."""
    out: list[Any] = []
    for v in values:
        if dataclasses.is_dataclass(v) and not isinstance(v, type):
            out.append((type(v).__name__, params_key(*(getattr(v, f.name) for f in dataclasses.fields(v)))))
        elif isinstance(v, np.ndarray):
            out.append((v.shape, np.ascontiguousarray(v, dtype=float).tobytes()))
        elif isinstance(v, (list, tuple)):
            out.append(params_key(*v))
        else:
            out.append(v)
    return tuple(out)
