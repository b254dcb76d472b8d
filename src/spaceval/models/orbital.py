"""Clohessy–Wiltshire (Hill) relative motion about a circular reference orbit.

Frame: the rotating Hill frame of the reference orbit is the world frame W of the space model, with

* world x = **radial** (from the Earth's centre outward),
* world y = **along-track** (direction of orbital velocity),
* world z = **orbit normal** (angular-momentum direction, x × y),

the same axes as Basilisk's Hill frame (``ir, iθ, ih``), so CubeSat positions need no permutation. The
CW equations (``n`` the mean motion [rad/s], ``a_u`` the applied specific force [m/s²] in this frame):

    ẍ = 3 n² x + 2 n ẏ + a_u,x,   ÿ = −2 n ẋ + a_u,y,   z̈ = −n² z + a_u,z.
"""

from __future__ import annotations

import numpy as np

from spaceval.models.backend import Vec


def cw_acceleration_c(p_W: Vec, v_W: Vec, n: float) -> Vec:
    """Unforced CW acceleration [m/s², Hill/world] from position [m] and velocity [m/s], both in Hill/world."""
    n2 = n * n
    return [3.0 * n2 * p_W[0] + 2.0 * n * v_W[1], -2.0 * n * v_W[0], -n2 * p_W[2]]


def cw_acceleration(p_W: np.ndarray, v_W: np.ndarray, n: float) -> np.ndarray:
    """Unforced CW acceleration [m/s²]; ``p_W``, ``v_W`` of shape ``(..., 3)`` in the Hill frame."""
    p = np.asarray(p_W, dtype=float)
    v = np.asarray(v_W, dtype=float)
    return np.stack(cw_acceleration_c(list(np.moveaxis(p, -1, 0)), list(np.moveaxis(v, -1, 0)), n), axis=-1)


def cw_state_transition(t: float, n: float) -> np.ndarray:
    """Closed-form CW transition matrix Φ(t) (6×6) with ``[p(t); v(t)] = Φ(t) [p(0); v(0)]`` (Hill frame)."""
    s, c = np.sin(n * t), np.cos(n * t)
    return np.array(
        [
            [4.0 - 3.0 * c, 0.0, 0.0, s / n, 2.0 * (1.0 - c) / n, 0.0],
            [6.0 * (s - n * t), 1.0, 0.0, -2.0 * (1.0 - c) / n, (4.0 * s - 3.0 * n * t) / n, 0.0],
            [0.0, 0.0, c, 0.0, 0.0, s / n],
            [3.0 * n * s, 0.0, 0.0, c, 2.0 * s, 0.0],
            [-6.0 * n * (1.0 - c), 0.0, 0.0, -2.0 * s, 4.0 * c - 3.0, 0.0],
            [0.0, 0.0, -n * s, 0.0, 0.0, c],
        ]
    )


def cw_closed_form(p0_W: np.ndarray, v0_W: np.ndarray, t: float, n: float) -> tuple[np.ndarray, np.ndarray]:
    """Unforced CW solution: position [m] and velocity [m/s] at time ``t`` [s] (Hill frame)."""
    s = cw_state_transition(t, n) @ np.concatenate([np.asarray(p0_W, float), np.asarray(v0_W, float)])
    return s[:3], s[3:]
