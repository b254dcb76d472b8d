"""Control envelopes of a thruster platform (paper, "Space Plan Synthesis", steps i–iv).

i)   feasible forces ``F = {G_F μ : μ_min ≤ μ ≤ μ_max}`` and torques ``T = {G_τ μ}`` are zonotopes;
ii)  their exact H-representation by zonotope facet enumeration (:mod:`spaceval.geometry.zonotope`);
iii) the largest origin-centred inscribed ball, radius ``min_i b_i / ‖h_i‖`` (rotation invariant, so it
     stays feasible when the body rotates: the planner's world-frame force is ``R(q) F_B``);
iv)  an inscribed polytope (cube, octahedron, icosahedron) with vertices on that sphere → linear bounds.

Forces and torques are treated separately, as in the paper. Planar platforms (``Platform.planar``) are
handled in 2-D (Fx, Fy) for the force and 1-D (τz) for the torque: their 3-D force zonotope is flat
(Fz ≡ 0) and would have an inscribed radius of 0.

Optional gyroscopic margin: the attitude controller must supply ``τ = J ω̇ + ω × J ω``; the planner's
linear model plans ``J θ̈`` only, so the torque radius available to the planner is reduced by
``max_{‖ω‖ ≤ ω_max} ‖ω × J ω‖`` (:func:`gyroscopic_torque_bound`). A per-axis rate box |ω_i| ≤ w is
covered by passing ``omega_max = √3 · w`` (the ball contains the box; conservative).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from spaceval.geometry.polytope import Polytope, chebyshev_center, inscribed_radius
from spaceval.geometry.shapes import SHAPES, inscribed_shape
from spaceval.geometry.zonotope import Zonotope, ZonotopeHRep
from spaceval.platforms.loader import WRENCH_LABELS, Platform


@dataclass(frozen=True)
class Envelope:
    """Force or torque envelope on the wrench components ``axes`` (indices into [F_B, τ_B]).

    ``radius`` [N or N·m] is the origin-centred inscribed-ball radius minus ``margin``; ``inscribed`` is
    the chosen ``shape`` with vertices on that sphere (coordinates = the ``axes`` components).
    """

    kind: str
    axes: tuple[int, ...]
    zonotope: Zonotope
    hrep: ZonotopeHRep
    radius_zonotope: float
    margin: float
    radius: float
    chebyshev_center: np.ndarray
    chebyshev_radius: float
    shape: str
    inscribed: Polytope
    shape_vertices: np.ndarray

    @property
    def labels(self) -> tuple[str, ...]:
        """Names of the components, e.g. ("Fx", "Fy", "Fz")."""
        return tuple(WRENCH_LABELS[i] for i in self.axes)

    @property
    def n_facets(self) -> int:
        """Number of facets of the (full-dimensional) zonotope."""
        return self.hrep.n_facets


@dataclass(frozen=True)
class Envelopes:
    """Force and torque envelopes of one platform."""

    platform: str
    force: Envelope
    torque: Envelope

    def wrench_polytope(self) -> tuple[Polytope, tuple[int, ...]]:
        """Block-diagonal product ``inscribed_force × inscribed_torque`` and its wrench axes.

        Coordinates are ``force.axes + torque.axes`` (all six for 3-D platforms, (Fx, Fy, τz) planar).
        """
        Hf, bf = self.force.inscribed.H, self.force.inscribed.b
        Ht, bt = self.torque.inscribed.H, self.torque.inscribed.b
        H = np.block(
            [[Hf, np.zeros((Hf.shape[0], Ht.shape[1]))], [np.zeros((Ht.shape[0], Hf.shape[1])), Ht]]
        )
        return Polytope(H, np.concatenate([bf, bt])), self.force.axes + self.torque.axes


def gyroscopic_torque_bound(inertia: np.ndarray, omega_max: float) -> float:
    """``max_{‖ω‖₂ ≤ ω_max} ‖ω × J ω‖₂ = ω_max² (λ_max − λ_min) / 2`` [N·m].

    J [kg·m²] (3×3 or its diagonal), ω_max [rad/s]. Closed form: for a unit u, ``‖u × J u‖² =
    ‖J u‖² − (uᵀ J u)²`` is the variance of J's eigenvalues under the weights u_i² (principal axes),
    which is at most ``((λ_max − λ_min)/2)²``, attained by u halfway between the extreme principal axes.
    """
    J = np.asarray(inertia, dtype=float)
    if J.shape == (3,):
        J = np.diag(J)
    lam = np.linalg.eigvalsh(0.5 * (J + J.T))
    if omega_max <= 0:
        return 0.0
    return float(0.5 * (lam[-1] - lam[0]) * omega_max**2)


def envelope_from_rows(
    kind: str,
    axes: tuple[int, ...],
    A: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    shape: str = "cube",
    margin: float = 0.0,
) -> Envelope:
    """Envelope of ``{A μ : lower ≤ μ ≤ upper}`` (A: the rows ``axes`` of G) with an inscribed ``shape``."""
    if shape not in SHAPES:
        raise ValueError(f"unknown shape '{shape}' (expected one of: {', '.join(SHAPES)})")
    Z = Zonotope.from_box_image(A, lower, upper)
    hrep = Z.hrep
    d = Z.dim
    if hrep.rank < d:
        r0, cc, cr = 0.0, Z.center.copy(), 0.0
    else:
        r0 = inscribed_radius(hrep.H, hrep.b)
        if np.allclose(Z.center, 0.0, atol=1e-12 * max(1.0, float(np.abs(Z.generators).max()))):
            cc, cr = np.zeros(d), r0
        else:
            cc, cr = chebyshev_center(hrep.H, hrep.b)
    r = max(r0 - margin, 0.0)
    poly, V = inscribed_shape(shape, r, d)
    return Envelope(kind, tuple(axes), Z, hrep, r0, float(margin), r, np.asarray(cc), float(cr), shape, poly, V)


def compute_envelopes(platform: Platform, shape: str = "cube", omega_max: float | None = None) -> Envelopes:
    """Force and torque envelopes of ``platform`` with inscribed ``shape``.

    ``omega_max`` [rad/s], if given, shrinks the torque radius by :func:`gyroscopic_torque_bound`
    (not for planar platforms: rotating about z, a principal axis, ω × J ω = 0).
    """
    thr = platform.thrusters
    fa, ta = platform.force_axes, platform.torque_axes
    force = envelope_from_rows("force", fa, platform.G[list(fa)], thr.min, thr.max, shape)
    margin = 0.0
    if omega_max is not None and not platform.planar:
        margin = gyroscopic_torque_bound(platform.rigid_body.inertia, float(omega_max))
    torque = envelope_from_rows("torque", ta, platform.G[list(ta)], thr.min, thr.max, shape, margin)
    return Envelopes(platform.name, force, torque)
