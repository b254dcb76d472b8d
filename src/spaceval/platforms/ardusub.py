"""ArduSub's RC override normalisation: RC PWM on the six motion channels ↔ the FLU body wrench, and a thruster's
PWM ↔ thrust, from a platform file's ``ardusub`` block (:class:`~spaceval.platforms.loader.ArduSubMap`,
docs/platforms.md). Pure functions on arrays; the MAVLink bridge (``spaceval fly --robot ardusub:…``,
``spaceval sil --serve mavlink:…``) and the autopilot log readers share them.

The model is what ArduSub's MANUAL mode and its mixer do (sources in the platform file), thruster by thruster:

1. a channel's PWM ``p`` is a stick ``a = (p − neutral) / (max − neutral)`` in [−1, 1] (``RC_Channel::norm_input``);
2. each thruster's output mixes the sticks, ``c = mix · a``, group by group: the mixes of one group's axes are
   scaled by their largest ``|c|`` over the thrusters when it exceeds 1 (ArduSub's vectored-6DOF normalisation),
   then summed and clipped to [−1, 1] (:func:`sticks` gives the sticks after that scaling);
3. the thruster's PWM is ``neutral + c · span``; its thrust along its direction is the thruster curve
   (:func:`pwm_to_thrust`: the strong side one way, the weak side the other, nothing within the deadband);
4. the body wrench is the allocation ``G · thrust``.

:func:`wrench_to_rc` inverts it (Gauss–Newton from the per-axis estimate of the file's ``full_stick`` table and the
curve's shape; clipped to full stick). :func:`mixer_full_stick` is step 1–4 for full stick on one axis at a time,
what the loader checks the file's ``full_stick`` against.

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

__all__ = ["AXES", "channel_order", "mixer_full_stick", "pwm_to_thrust", "rc_to_wrench", "sticks", "wrench_to_rc"]

#: wrench_to_rc: Gauss–Newton iterations, step halvings, the residual [N, N·m] at which it stops, and the one at
#: which it takes a start's result (a tenth of what one µs of one thruster changes near its deadband)
_ITERATIONS, _HALVINGS, _TOL, _GOOD = 12, 5, 1e-9, 1e-2
#: wrench_to_rc: the most chain evaluations per wrench over all starts (bounds its time: ≈ 5 ms)
_BUDGET = 100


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


# --- the thruster curve ---------------------------------------------------------------------------------------
class _Curve:
    """One side of the thruster curve in stick units (µs from neutral / span): breakpoints from the deadband's edge
    (0 N there), thrust [N] and each segment's slope [N per stick]."""

    def __init__(self, m: ArduSubMap, side: np.ndarray) -> None:
        self.x = np.concatenate([[m.deadband_us], side[:, 0]]) / m.span_us
        self.y = np.concatenate([[0.0], side[:, 1]])
        self.slopes = np.diff(self.y) / np.diff(self.x)

    def thrust(self, mag: np.ndarray) -> np.ndarray:
        return np.where(mag <= self.x[0], 0.0, np.interp(mag, self.x, self.y))

    def slope(self, mag: np.ndarray) -> np.ndarray:
        """The slope at ``mag``; in the deadband the first segment's (so that a solver can leave it)."""
        return self.slopes[np.clip(np.searchsorted(self.x, mag, side="right") - 1, 0, len(self.slopes) - 1)]


class _Tables:
    """What the functions below look up in a map, computed once: the two curve sides and, per mixer group, its
    axes and their columns of the mix."""

    def __init__(self, m: ArduSubMap) -> None:
        self.m = m
        self.fwd, self.rev = _Curve(m, m.forward), _Curve(m, m.reverse)
        self.groups = [(np.array(g), m.mix[:, list(g)]) for g in m.groups]


_TABLES: dict[int, _Tables] = {}


def _tables(m: ArduSubMap) -> _Tables:
    got = _TABLES.get(id(m))
    if got is None or got.m is not m:
        got = _TABLES[id(m)] = _Tables(m)
    return got


def _curves(m: ArduSubMap) -> tuple[_Curve, _Curve]:
    t = _tables(m)
    return t.fwd, t.rev


def _thrust(m: ArduSubMap, towards: np.ndarray) -> np.ndarray:
    """Thrust along the thruster's direction for an output ``towards`` [stick units] from neutral towards it."""
    fwd, rev = _curves(m)
    return np.where(towards >= 0, fwd.thrust(towards), -rev.thrust(-towards))


def _thrust_slope(m: ArduSubMap, towards: np.ndarray) -> np.ndarray:
    fwd, rev = _curves(m)
    return np.where(towards >= 0, fwd.slope(towards), rev.slope(-towards))


def pwm_to_thrust(platform: Platform, pwm: np.ndarray) -> np.ndarray:
    """Per-thruster PWM ``(n, m)`` [µs] (the servo output driving each of the platform's thrusters) -> thrust
    ``(n, m)`` [N] along each thruster's direction (so that ``G @ thrust`` is the body wrench): the thruster
    curve, strong side along the direction, weak side against it, nothing within the deadband; PWM beyond the
    range is clipped to it."""
    m = _map(platform)
    p, single = _rows(pwm, platform.thrusters.count, "per-thruster PWM")
    return _out(_thrust(m, (np.clip(p, m.pwm_min, m.pwm_max) - m.pwm_neutral) / m.span_us * m.sense), single)


# --- the mixer --------------------------------------------------------------------------------------------------
def _group_scale(m: ArduSubMap, a: np.ndarray) -> np.ndarray:
    """Sticks (n, 6) scaled group by group by their largest |mix| over the thrusters when it exceeds 1."""
    a = a.copy()
    for idx, mix in _tables(m).groups:
        a[:, idx] /= np.maximum(1.0, np.abs(a[:, idx] @ mix.T).max(axis=1))[:, None]
    return a


def _group_scale1(m: ArduSubMap, a: np.ndarray) -> np.ndarray:
    """:func:`_group_scale` of one row (6,) (the solver's inner loop)."""
    a = a.copy()
    for idx, mix in _tables(m).groups:
        peak = float(np.abs(mix @ a[idx]).max())
        if peak > 1.0:
            a[idx] /= peak
    return a


def sticks(platform: Platform, pwm: np.ndarray) -> np.ndarray:
    """RC ``(n, 6)`` [µs] -> the sticks ``(n, 6)`` ArduSub's mixer acts on: ``norm_input`` in [−1, 1], then each
    mixer group scaled by its largest thruster mix when that exceeds 1."""
    m = _map(platform)
    p, single = _rows(pwm, 6, "RC PWM")
    return _out(_group_scale(m, np.clip((p - m.pwm_neutral) / m.span_us, -1.0, 1.0)), single)


def _wrench(m: ArduSubMap, G: np.ndarray, scaled: np.ndarray) -> np.ndarray:
    """Scaled sticks (n, 6) -> the FLU wrench (n, 6): outputs, curve, allocation."""
    c = np.clip(scaled @ m.mix.T, -1.0, 1.0)
    return _thrust(m, c * m.sense) @ G.T


def mixer_full_stick(m: ArduSubMap, G: np.ndarray) -> np.ndarray:
    """6×6: column j the wrench of full positive stick on axis j alone through the motors, curve and ``G``."""
    return _wrench(m, G, _group_scale(m, np.eye(6))).T


def rc_to_wrench(platform: Platform, pwm: np.ndarray) -> np.ndarray:
    """RC ``(n, 6)`` [µs] in :data:`AXES` order -> the FLU body wrench ``(n, 6)`` [N, N·m] ArduSub's MANUAL mode
    produces with them (see the module docstring)."""
    m = _map(platform)
    p, single = _rows(pwm, 6, "RC PWM")
    return _out(_wrench(m, platform.G, sticks(platform, p)), single)


def _per_axis_guess(m: ArduSubMap, w: np.ndarray) -> np.ndarray:
    """Sticks (6,) from the full-stick table and the curve's shape along one axis (exact for one axis alone)."""
    fwd, rev = _curves(m)
    xs = np.unique(np.concatenate([fwd.x, rev.x]))
    hs = fwd.thrust(xs) + rev.thrust(xs)
    h = np.linalg.solve(m.full_stick, w)
    mag = np.minimum(np.abs(h), 1.0)
    return np.sign(h) * np.where(mag <= 0.0, 0.0, np.interp(mag, hs / hs[-1], xs))


def _solve(m: ArduSubMap, G: np.ndarray, target: np.ndarray, a: np.ndarray,
           budget: list[int]) -> tuple[np.ndarray, float]:
    """Gauss–Newton on the chain from sticks ``a`` towards ``target`` (backtracking on the squared residual), at
    most ``budget[0]`` chain evaluations (counted down); the sticks reached and their residual's largest
    component."""
    def at(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, float]:
        budget[0] -= 1
        towards = np.clip(m.mix @ _group_scale1(m, a), -1.0, 1.0) * m.sense
        r = target - _thrust(m, towards) @ G.T
        return towards, r, float(r @ r)

    towards, r, rr = at(a)
    for _ in range(_ITERATIONS):
        if rr < _TOL**2 or budget[0] <= 0:
            break
        J = G @ ((_thrust_slope(m, towards) * m.sense)[:, None] * m.mix)  # d wrench / d stick (unscaled groups)
        try:
            step = np.linalg.solve(J, r)
        except np.linalg.LinAlgError:  # a singular Jacobian (thrusters at full output): the least-squares step
            step = np.linalg.lstsq(J, r, rcond=None)[0]
        lam = min(1.0, 0.5 / max(1e-12, float(np.abs(step).max())))  # at most half a stick per step
        for _ in range(min(_HALVINGS, budget[0])):
            a_new = np.clip(a + lam * step, -1.0, 1.0)
            t_new, r_new, rr_new = at(a_new)
            if rr_new < rr:
                a, towards, r, rr = a_new, t_new, r_new, rr_new
                break
            lam *= 0.5
        else:
            break  # no step improves: the nearest found
    return a, float(np.abs(r).max())


def wrench_to_rc(platform: Platform, wrench: np.ndarray) -> np.ndarray:
    """The inverse of :func:`rc_to_wrench`: the FLU body wrench ``(n, 6)`` [N, N·m] -> RC ``(n, 6)`` [µs, not
    rounded] in :data:`AXES` order, sticks in [−1, 1]: Gauss–Newton on the thruster chain from the per-axis
    estimate (and, when that does not reach the wrench, from it halved and from it cut to the deadband's edge),
    keeping the closest. A wrench the robot produces with every thruster beyond its deadband is met to 1e-9
    (1e-2 when a start reaches that); with a thruster inside its deadband (ArduSub mixes the sticks before
    each thruster's deadband) usually to a few mN, at worst to some tenths of a newton for the smallest wrenches
    (docs/platforms.md gives the measured figures); one beyond the thrusters or a mixer group's full output
    gets the nearest the search finds."""
    m = _map(platform)
    w, single = _rows(wrench, 6, "wrench")
    G = platform.G
    out = np.empty_like(w)
    edge = _curves(m)[0].x[0] + 0.01
    for i, target in enumerate(w):
        guess = np.clip(_per_axis_guess(m, target), -1.0, 1.0)
        best, best_r = guess, np.inf
        budget = [_BUDGET]
        for start in (guess, 0.5 * guess, np.sign(guess) * np.minimum(np.abs(guess), edge)):
            if budget[0] <= 0:
                break
            a, r = _solve(m, G, target, start, budget)
            if r < best_r:
                best, best_r = a, r
            if r < _GOOD:
                break
        out[i] = m.pwm_neutral + best * m.span_us
    return _out(out, single)
