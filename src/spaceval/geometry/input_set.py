"""The input set a platform can really produce: its box U intersected with its thrusters' wrench zonotope.

A platform file declares a box U (the paper's numbers: "below the hardware maximum" for the space robots,
"reduced to avoid cavitation" for the BlueROV2) and a thruster layout. The box alone says nothing about the
thrusters: a variant whose thruster T1 is weaker would keep the same U. So every consumer of the underwater
robot's input set (the time scaling of eq. 15, ``alpha_cap: underwater``, the controller context) takes

    U_eff = U ∩ Z,   Z = {G μ : μ_min ≤ μ ≤ μ_max}   (over the platform's controlled wrench axes),

as ``{u : H u ≤ b}`` (box rows first, then the zonotope's facets, exact: :func:`~spaceval.geometry.zonotope_hrep`).
Where the box lies inside Z the zonotope rows are slack and nothing changes; where a thruster cannot deliver a
corner of the box, the facet through it binds. :func:`box_scale` is the largest ``s`` with ``s·U ⊆ Z`` (the
``U scale achievable`` of ``spaceval platform show``): 1 or more means every wrench of the box is producible,
forces and torques together.
"""

from __future__ import annotations

import itertools

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.geometry.polytope import box_to_hrep
from spaceval.geometry.zonotope import Zonotope, ZonotopeHRep
from spaceval.platforms.loader import Platform

#: a zonotope facet whose offset exceeds the box's support in its direction by more than this (relative) is
#: slack everywhere on U and dropped
SLACK_TOL = 1e-9


def thruster_zonotope(platform: Platform) -> tuple[ZonotopeHRep, tuple[int, ...]]:
    """The thrusters' wrench zonotope over the controlled axes (``platform.wrench_axes``) and those axes.

    Raises :class:`SpacevalError` if the thrusters do not span the controlled axes (the matched-disturbance
    assumption of the paper, §V-A, needs every controlled wrench component to be actuated)."""
    axes = platform.wrench_axes
    thr = platform.thrusters
    Z = Zonotope.from_box_image(platform.G[list(axes)], thr.min, thr.max)
    hrep = Z.hrep
    if hrep.rank < len(axes):
        raise SpacevalError(f"the thrusters of platform '{platform.name}' span only {hrep.rank} of its "
                            f"{len(axes)} controlled wrench axes: some wrench cannot be produced at all",
                            where=platform.file or platform.name)
    return hrep, axes


def input_polytope(platform: Platform) -> tuple[np.ndarray, np.ndarray]:
    """``(H (k×6), b (k,))``: U_eff = U ∩ Z in all six wrench components (see the module docstring). Zonotope
    facets that are slack on the whole box are left out, so a platform whose box is producible gets the box."""
    Hb, bb = box_to_hrep(*platform.U)
    hz, axes = thruster_zonotope(platform)
    Hz = np.zeros((hz.n_facets, 6))
    Hz[:, list(axes)] = hz.H[: hz.n_facets]
    bz = hz.b[: hz.n_facets]
    # support of the box in each facet direction: where it is below the facet's offset, the facet never binds
    lo, hi = platform.U
    support = np.where(Hz > 0, Hz * hi, Hz * lo).sum(axis=1)
    keep = support > bz + SLACK_TOL * np.maximum(1.0, np.abs(bz))
    return np.vstack([Hb, Hz[keep]]), np.concatenate([bb, bz[keep]])


def box_scale(platform: Platform) -> float:
    """Largest ``s`` with ``s·U ⊆ Z`` on the controlled axes (U's corners scaled about the origin); ``inf`` if no
    facet limits it, 0 if the origin itself is outside Z."""
    hz, axes = thruster_zonotope(platform)
    H, b = hz.H[: hz.n_facets], hz.b[: hz.n_facets]
    if np.any(b < 0):
        return 0.0
    lo, hi = platform.U[0][list(axes)], platform.U[1][list(axes)]
    s = np.inf
    for corner in itertools.product(*zip(lo, hi, strict=True)):
        hv = H @ np.asarray(corner)
        pos = hv > 1e-15
        if np.any(pos):
            s = min(s, float(np.min(b[pos] / hv[pos])))
    return float(s)


def unproducible_axes(platform: Platform) -> list[tuple[str, float, float]]:
    """The box limits the thrusters cannot reach even alone on their axis: ``(axis, limit, reachable)`` [N, N·m]
    for each controlled component whose ``Ū`` (or ``U̲``) lies beyond what the thrusters produce on it."""
    from spaceval.conventions import WRENCH_AXES

    lo, hi = platform.axis_reach
    out = []
    for i in platform.wrench_axes:
        reach_lo, reach_hi = float(lo[i]), float(hi[i])
        if platform.U[1][i] > reach_hi * (1 + 1e-9) + 1e-12:
            out.append((WRENCH_AXES[i], float(platform.U[1][i]), reach_hi))
        if platform.U[0][i] < reach_lo * (1 + 1e-9) - 1e-12:
            out.append((WRENCH_AXES[i], float(platform.U[0][i]), reach_lo))
    return out
