"""Geometry: H-polytopes, zonotopes (exact facet enumeration), control envelopes, robust tightening."""

from spaceval.geometry.envelope import (
    Envelope,
    Envelopes,
    compute_envelopes,
    envelope_from_rows,
    gyroscopic_torque_bound,
)
from spaceval.geometry.input_set import box_scale, input_polytope, thruster_zonotope, unproducible_axes
from spaceval.geometry.polytope import (
    Polytope,
    box_polytope,
    box_to_hrep,
    chebyshev_center,
    inscribed_radius,
)
from spaceval.geometry.shapes import SHAPES, inscribed_shape, unit_shape_vertices
from spaceval.geometry.tightening import (
    alpha_max,
    attitude_robust_coefficients,
    disturbance_map,
    rotation_matrix,
    rotation_robust_coefficients,
    tighten,
    tightening_coefficients,
)
from spaceval.geometry.zonotope import Zonotope, ZonotopeHRep, bruteforce_hrep, zonotope_hrep

__all__ = [
    "SHAPES",
    "Envelope",
    "Envelopes",
    "Polytope",
    "Zonotope",
    "ZonotopeHRep",
    "alpha_max",
    "attitude_robust_coefficients",
    "box_polytope",
    "box_scale",
    "box_to_hrep",
    "bruteforce_hrep",
    "chebyshev_center",
    "compute_envelopes",
    "disturbance_map",
    "envelope_from_rows",
    "gyroscopic_torque_bound",
    "input_polytope",
    "inscribed_radius",
    "inscribed_shape",
    "rotation_matrix",
    "rotation_robust_coefficients",
    "tighten",
    "thruster_zonotope",
    "tightening_coefficients",
    "unit_shape_vertices",
    "unproducible_axes",
    "zonotope_hrep",
]
