"""Attitude predicates on the rotation group SO(3): pointing cones and attitude neighbourhoods.

Euler-angle boxes (``pitch ∈ [a, b]``, ``yaw ∈ [c, d]``) are coordinates of SO(3), not functions on it: at
pitch ±π/2 (the ZYX singularity) roll and yaw are not separately defined, and a box margin read from an
attitude there jumps. The predicates here are functions of the attitude itself (the quaternion ``q`` of
docs/conventions.md, body → world), so their robustness is continuous everywhere, with no singular attitude:

* ``point(b, dir d, θ)`` — the body axis ``b`` (e.g. the camera, +x) lies in the cone of half-angle θ around
  the world direction ``d``: robustness ``θ − ∠(R(q) b, d)`` [rad];
* ``point(b, at p_T, θ)`` — the same cone around the direction from the robot's position to the world point
  ``p_T`` (e.g. the target): ``θ − ∠(R(q) b, p_T − p)``; where ``p = p_T`` the direction is undefined and the
  angle is taken as π (the worst value);
* ``near(q_ref, θ)`` — the geodesic angle ``∠(q, q_ref) = 2·atan2(‖vec(q_ref⁻¹ q)‖, |w(q_ref⁻¹ q)|)`` (the
  rotation angle between the two attitudes, in [0, π]) is at most θ: robustness ``θ − ∠(q, q_ref)``.

Angles are computed with ``atan2`` of a sine and a cosine, which is exact to rounding at 0 and π (``acos`` of
a dot product loses half the digits there).

Lipschitz bounds (what makes ``δ < ρ ⇒ satisfied`` hold with the attitude deviation measured as the geodesic
angle between executed and planned attitude, :func:`spaceval.validation.metrics.deviation`): for attitudes
``q₁, q₂`` with geodesic angle ε, ``|∠(R₁ b, d) − ∠(R₂ b, d)| ≤ ∠(R₁ b, R₂ b) ≤ ε`` (the triangle inequality
on the sphere, and a rotation by ε moves no unit vector by more than ε), and ``|∠(q₁, q_ref) − ∠(q₂, q_ref)|
≤ ε`` (the triangle inequality of the geodesic metric). ``dir`` and ``near`` are therefore 1-Lipschitz in the
attitude and independent of the position. ``at`` also depends on the position: moving the robot by Δp
(Euclidean) turns the line of sight by at most ``arcsin(‖Δp‖/r)`` (r the smaller distance to the target), so it
is not 1-Lipschitz in the position; :func:`lipschitz_position` gives the factor.

A signal carries the attitude as the columns ``qw, qx, qy, qz``; a signal without them (a plan's knots)
has it from ``roll, pitch, yaw`` (ZYX, ``R = Rz(yaw) Ry(pitch) Rx(roll)``; the map from Euler angles to
attitudes is smooth everywhere — only its inverse is singular — so this is well defined for any angles).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.spec.formula import Formula

QUAT_DIMS: tuple[str, ...] = ("qw", "qx", "qy", "qz")


def _unit(v: tuple[float, ...], what: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    n = float(np.linalg.norm(a))
    if not (n > 1e-12 and math.isfinite(n)):
        raise SpacevalError(f"{what} must be a non-zero finite vector, got {list(v)}")
    return a / n


@dataclass(frozen=True, eq=True)
class Pointing(Formula):
    """Body axis ``axis`` inside the cone of half-angle ``angle`` [rad] around the world direction ``target``
    (``at_point = False``) or around the direction to the world point ``target`` [m] (``at_point = True``).
    Vectors are kept as written (the text round-trips); they are normalised when evaluated."""

    axis: tuple[float, float, float]
    target: tuple[float, float, float]
    angle: float
    at_point: bool = False

    def __post_init__(self) -> None:
        if len(self.axis) != 3 or len(self.target) != 3:
            raise SpacevalError("point(...) needs a 3-vector body axis and a 3-vector direction or point")
        _unit(self.axis, "the body axis of point(...)")
        if not self.at_point:
            _unit(self.target, "the direction of point(..., dir ...)")
        if not (0.0 < self.angle <= math.pi and math.isfinite(self.angle)):
            raise SpacevalError(f"a pointing cone's half-angle must be in (0, π], got {self.angle:g}")

    @staticmethod
    def make(axis: Any, target: Any, angle: float, at_point: bool = False) -> Pointing:
        return Pointing(tuple(float(v) for v in axis), tuple(float(v) for v in target), float(angle),
                        bool(at_point))


@dataclass(frozen=True, eq=True)
class AttitudeNear(Formula):
    """The geodesic angle from the attitude to ``q`` ([qw, qx, qy, qz]) is at most ``angle`` [rad]."""

    q: tuple[float, float, float, float]
    angle: float

    def __post_init__(self) -> None:
        if len(self.q) != 4:
            raise SpacevalError("near(...) needs a quaternion [qw, qx, qy, qz]")
        _unit(self.q, "the quaternion of near(...)")
        if not (0.0 < self.angle <= math.pi and math.isfinite(self.angle)):
            raise SpacevalError(f"an attitude neighbourhood's angle must be in (0, π], got {self.angle:g}")

    @staticmethod
    def make(q: Any, angle: float) -> AttitudeNear:
        return AttitudeNear(tuple(float(v) for v in q), float(angle))


ATTITUDE_NODES = (Pointing, AttitudeNear)


def is_attitude(f: Formula) -> bool:
    return isinstance(f, ATTITUDE_NODES)


# --- evaluation -------------------------------------------------------------------------------------------


def signal_quaternions(signal: Any) -> np.ndarray:
    """(n, 4) unit quaternions of a signal: its ``qw..qz`` columns, or from its ZYX Euler angles."""
    vals = signal.values
    if all(d in vals for d in QUAT_DIMS):
        q = np.column_stack([vals[d] for d in QUAT_DIMS])
        n = np.linalg.norm(q, axis=1, keepdims=True)
        if np.any(~(n > 0)):
            raise SpacevalError("the signal's quaternion columns contain a zero or NaN quaternion")
        return q / n
    n = len(signal.t)
    r, p, y = (0.5 * np.asarray(vals[d], float) if d in vals else np.zeros(n) for d in ("roll", "pitch", "yaw"))
    # ZYX (docs/conventions.md; the same formula as models.quaternion.quat_from_euler, which spec may not import)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.column_stack([cr * cp * cy + sr * sp * sy, sr * cp * cy - cr * sp * sy,
                            cr * sp * cy + sr * cp * sy, cr * cp * sy - sr * sp * cy])


def rotate_vectors(q: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``R(q_k) b`` for (n, 4) unit quaternions and a body vector ``b`` (3,): (n, 3)."""
    w, v = q[:, :1], q[:, 1:]
    bb = np.broadcast_to(b, v.shape)
    t = 2.0 * np.cross(v, bb)
    return bb + w * t + np.cross(v, t)


def vector_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle [rad, 0..π] between rows of ``a`` and ``b`` (any lengths; 0-length rows give π)."""
    c = np.linalg.norm(np.cross(a, b), axis=-1)
    d = np.sum(a * b, axis=-1)
    ang = np.arctan2(c, d)
    zero = (np.linalg.norm(a, axis=-1) == 0) | (np.linalg.norm(b, axis=-1) == 0)
    return np.where(zero, np.pi, ang)


def geodesic_angle(q: np.ndarray, q_ref: np.ndarray) -> np.ndarray:
    """Rotation angle [rad, 0..π] between attitudes ``q`` (n, 4) and ``q_ref`` ((4,) or (n, 4))."""
    qr = np.broadcast_to(np.asarray(q_ref, float), q.shape)
    # q_ref⁻¹ ⊗ q: scalar part = q_ref·q, vector part = w_r v − w v_r − v_r × v
    w = np.sum(qr * q, axis=1)
    v = qr[:, :1] * q[:, 1:] - q[:, :1] * qr[:, 1:] - np.cross(qr[:, 1:], q[:, 1:])
    return 2.0 * np.arctan2(np.linalg.norm(v, axis=1), np.abs(w))


def pointing_angle(f: Pointing, signal: Any) -> np.ndarray:
    """∠(R(q) b, d) [rad] at every sample of ``signal``."""
    q = signal_quaternions(signal)
    c = rotate_vectors(q, _unit(f.axis, "axis"))
    if f.at_point:
        p = np.column_stack([signal[d] for d in ("x", "y", "z")])
        d = np.asarray(f.target, float)[None, :] - p
    else:
        d = np.broadcast_to(_unit(f.target, "direction"), c.shape)
    return vector_angle(c, d)


def attitude_rho(f: Formula, signal: Any) -> np.ndarray:
    """Robustness time series [rad] of an attitude predicate on ``signal``."""
    if isinstance(f, Pointing):
        return f.angle - pointing_angle(f, signal)
    if isinstance(f, AttitudeNear):
        q_ref = _unit(f.q, "q")
        return f.angle - geodesic_angle(signal_quaternions(signal), q_ref)
    raise TypeError(f"not an attitude predicate: {f!r}")


def lipschitz_position(f: Formula, min_distance: float) -> float:
    """Bound on |Δρ| per metre of position change [rad/m] (Euclidean), for distances to the target ≥
    ``min_distance``: 0 for ``dir`` and ``near``; π/(2 r) for ``at`` (arcsin x ≤ πx/2)."""
    if isinstance(f, Pointing) and f.at_point:
        return math.pi / (2.0 * min_distance) if min_distance > 0 else math.inf
    return 0.0


def describe(f: Formula) -> str:
    from spaceval.spec.printer import to_text

    return to_text(f)


# --- Euler aims for the planner ----------------------------------------------------------------------------


def aim_euler(direction: np.ndarray) -> tuple[float, float]:
    """``(pitch, yaw)`` [rad] with ``Rz(yaw) Ry(pitch) e_x = direction`` (pitch in [−π/2, π/2]); yaw is 0 at the
    poles (any yaw aims there)."""
    d = _unit(tuple(direction), "direction")
    pitch = -math.asin(max(-1.0, min(1.0, float(d[2]))))
    h = math.hypot(float(d[0]), float(d[1]))
    yaw = math.atan2(float(d[1]), float(d[0])) if h > 1e-12 else 0.0
    return pitch, yaw
