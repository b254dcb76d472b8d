"""ArduSub's RC override normalisation: RC PWM on the six motion channels ↔ the FLU body wrench, and a T200's
PWM ↔ thrust, from a platform file's ``ardusub`` block (:class:`~spaceval.platforms.loader.ArduSubMap`,
docs/platforms.md). Pure functions on arrays; the MAVLink bridge (``spaceval fly --robot ardusub:…``,
``spaceval sil --serve mavlink:…``) and the autopilot log readers share them.

The model, as ArduSub's MANUAL mode and its vectored-6DOF mixer do it (sources in the platform file):

* a channel's PWM ``p`` is a stick ``a = (p − neutral) / (max − neutral)`` in [−1, 1] (``RC_Channel::norm_input``);
* the axes of one mixer group share thrusters: their sticks are scaled by ``1 / max(1, Σ|a|)`` over the group
  (ArduSub's normalisation when a thruster's mix exceeds 1);
* a stick ``a`` alone on axis ``j`` drives every thruster of its group at ``neutral ± |a|·span`` µs, half of
  them on their strong side and half on their weak side, so the wrench is the axis' full-stick wrench
  ``full_stick[:, j]`` times ``h(a) = sign(a) (F_fwd(|a|·span) + F_rev(|a|·span)) / (F_fwd(span) + F_rev(span))``
  (the thruster curve's shape: no thrust within the deadband, about 35 % of full thrust at half stick);
* several axes add: ``w = full_stick · h(a)``. That is exact for one axis at a time and for the mixer's
  scaling; for several axes at once it neglects that one thruster's thrust is not linear in its summed mix
  (the tests measure how far that is from the per-thruster chain).

Arrays: wrenches ``(n, 6)`` ``[Fx, Fy, Fz, τx, τy, τz]`` [N, N·m] in FLU; RC ``(n, 6)`` [µs] in the axis order
``forward, lateral, throttle, roll, pitch, yaw`` (:data:`AXES`; :func:`channel_order` gives their RC channel
numbers); per-thruster PWM and thrust ``(n, m)`` in the platform's thruster order. A single row ``(6,)`` /
``(m,)`` is accepted and returned as such.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.platforms.loader import ARDUSUB_AXES as AXES

if TYPE_CHECKING:
    from spaceval.platforms.loader import ArduSubMap, Platform

__all__ = ["AXES", "channel_order", "pwm_to_thrust", "rc_to_wrench", "wrench_to_rc"]


def _map(platform: Platform) -> ArduSubMap:
    m = platform.ardusub
    if m is None:
        raise SpacevalError(f"platform '{platform.name}' has no ardusub block (its RC normalisation for ArduSub: "
                            "docs/platforms.md)", where=platform.file or None)
    return m


def _rows(x: np.ndarray, width: int, what: str) -> tuple[np.ndarray, bool]:
    a = np.asarray(x, float)
    single = a.ndim == 1
    a = a.reshape(1, -1) if single else a
    if a.ndim != 2 or a.shape[1] != width:
        raise SpacevalError(f"{what}: expected shape (n, {width}), got {np.shape(x)}")
    return a, single


def _out(a: np.ndarray, single: bool) -> np.ndarray:
    return a[0] if single else a


def channel_order(platform: Platform) -> tuple[int, ...]:
    """The 1-based RC channel of each axis in :data:`AXES` order (ArduSub's RCMAP: 5, 6, 3, 2, 1, 4)."""
    return _map(platform).channels


def _side(m: ArduSubMap, offset_us: np.ndarray, curve: np.ndarray) -> np.ndarray:
    """Thrust [N] ≥ 0 at ``offset_us`` ≥ 0 from neutral on one side: 0 through the deadband, then linear to the
    curve's points (the first from 0 N at the deadband's edge)."""
    xs = np.concatenate([[m.deadband_us], curve[:, 0]])
    ys = np.concatenate([[0.0], curve[:, 1]])
    return np.where(offset_us <= m.deadband_us, 0.0, np.interp(offset_us, xs, ys))


def pwm_to_thrust(platform: Platform, pwm: np.ndarray) -> np.ndarray:
    """Per-thruster PWM ``(n, m)`` [µs] (the servo output driving each of the platform's thrusters) -> thrust
    ``(n, m)`` [N] along each thruster's direction (so that ``G @ thrust`` is the body wrench): the thruster
    curve, strong side along the direction, weak side against it, nothing within the deadband; PWM beyond the
    range is clipped to it."""
    m = _map(platform)
    p, single = _rows(pwm, platform.thrusters.count, "per-thruster PWM")
    d = (np.clip(p, m.pwm_min, m.pwm_max) - m.pwm_neutral) * m.sense  # µs towards the thruster's direction
    t = np.where(d >= 0, _side(m, d, m.forward), -_side(m, -d, m.reverse))
    return _out(t, single)


def _shape_table(m: ArduSubMap) -> tuple[np.ndarray, np.ndarray]:
    """``h`` on the union of the curve's breakpoints: stick magnitudes (from the deadband's edge) and h ≥ 0."""
    xs = np.unique(np.concatenate([[m.deadband_us], m.forward[:, 0], m.reverse[:, 0]]))
    both = _side(m, xs, m.forward) + _side(m, xs, m.reverse)
    return xs / m.span_us, both / both[-1]


def _shape(m: ArduSubMap, a: np.ndarray) -> np.ndarray:
    xs, hs = _shape_table(m)
    mag = np.abs(a)
    return np.sign(a) * np.where(mag <= xs[0], 0.0, np.interp(mag, xs, hs))


def _shape_inverse(m: ArduSubMap, h: np.ndarray) -> np.ndarray:
    xs, hs = _shape_table(m)
    mag = np.minimum(np.abs(h), 1.0)
    return np.sign(h) * np.where(mag <= 0.0, 0.0, np.interp(mag, hs, xs))


def sticks(platform: Platform, pwm: np.ndarray) -> np.ndarray:
    """RC ``(n, 6)`` [µs] -> the sticks ``(n, 6)`` in [−1, 1] ArduSub's mixer acts on: ``norm_input``, then each
    mixer group scaled by ``1 / max(1, Σ|a|)``."""
    m = _map(platform)
    p, single = _rows(pwm, 6, "RC PWM")
    a = np.clip((p - m.pwm_neutral) / m.span_us, -1.0, 1.0)
    for g in m.groups:
        idx = list(g)
        a[:, idx] /= np.maximum(1.0, np.abs(a[:, idx]).sum(axis=1))[:, None]
    return _out(a, single)


def rc_to_wrench(platform: Platform, pwm: np.ndarray) -> np.ndarray:
    """RC ``(n, 6)`` [µs] in :data:`AXES` order -> the FLU body wrench ``(n, 6)`` [N, N·m] ArduSub's MANUAL mode
    produces with them (see the module docstring)."""
    m = _map(platform)
    p, single = _rows(pwm, 6, "RC PWM")
    return _out(_shape(m, sticks(platform, p)) @ m.full_stick.T, single)


def wrench_to_rc(platform: Platform, wrench: np.ndarray) -> np.ndarray:
    """The inverse of :func:`rc_to_wrench`: the FLU body wrench ``(n, 6)`` [N, N·m] -> RC ``(n, 6)`` [µs, not
    rounded] in :data:`AXES` order, each axis clipped to full stick (a wrench beyond it gets full stick, and a
    mixer group beyond Σ|a| = 1 is scaled by ArduSub itself: :func:`rc_to_wrench` of the result is what the
    robot produces)."""
    m = _map(platform)
    w, single = _rows(wrench, 6, "wrench")
    h = np.linalg.solve(m.full_stick, w.T).T
    return _out(m.pwm_neutral + _shape_inverse(m, h) * m.span_us, single)
