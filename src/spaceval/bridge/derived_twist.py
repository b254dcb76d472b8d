"""The body twist of a pose-only source, sample by sample: what ``spaceval fly`` gives the EKF when the pose comes
without velocities (MAVLink ``ATT_POS_MOCAP`` and ``VISION_POSITION_ESTIMATE``: :mod:`spaceval.bridge.mavlink_pose`).

It is :func:`spaceval.recordings.series.twist_from_poses` — the differentiation of the simulated mocap sensor
(:mod:`spaceval.sim.sensors`) that ``spaceval judge`` applies to a recording without a twist — computed online:
at each new sample the window starts at the latest earlier sample at least ``window_s`` back (less half a period),
the world velocity over the window is rotated into the body with the attitude of the window's middle sample, the
body rate is the rotation over the window, and a first-order low-pass with ``β = 1 − exp(−Δt/τ)`` follows; it
starts at rest. The period is the median of the last 64 intervals (the batch function takes the median of all):
on even stamps the two are the same numbers (tested). Stamps must increase (the caller drops repeats).
"""

from __future__ import annotations

import math
from bisect import bisect_right
from collections import deque

import numpy as np

from spaceval.models.quaternion import quat_multiply, rotate_inverse

_CONJ = np.array([1.0, -1.0, -1.0, -1.0])


class DerivedTwist:
    """See the module docstring. ``window_s``, ``lowpass_tau_s``: the run's sensor settings
    (:class:`~spaceval.sim.config.SensorConfig` ``velocity_window_s``, ``lowpass_tau_s``), so that the EKF gets the
    twist its measurement noise was set for."""

    def __init__(self, window_s: float = 0.04, lowpass_tau_s: float = 0.05) -> None:
        self.window_s, self.tau = float(window_s), float(lowpass_tau_s)
        self._t: list[float] = []  # the samples from the current window's start on: stamps [s] and poses (7,)
        self._pose: list[np.ndarray] = []
        self._dts: deque[float] = deque(maxlen=64)
        self._nu = np.zeros(6)

    def update(self, t: float, pose: np.ndarray) -> np.ndarray:
        """The twist ``[v_B, ω_B]`` (6,) at the new sample ``pose`` ``[p_W, q_WB]`` (7,) stamped ``t`` [s]."""
        pose = np.asarray(pose, float)
        if not self._t:
            self._t.append(float(t))
            self._pose.append(pose)
            return self._nu.copy()
        dt_last = float(t) - self._t[-1]
        self._dts.append(dt_last)
        h = float(np.median(self._dts))
        self._t.append(float(t))
        self._pose.append(pose)
        k = len(self._t) - 1
        j = min(max(bisect_right(self._t, t - self.window_s + 0.5 * h) - 1, 0), k - 1)
        m = k - j
        mid = j + m // 2 + m % 2 if m > 1 else k
        span = float(t) - self._t[j]
        p0, q0 = self._pose[j][0:3], self._pose[j][3:7]
        v_B = np.asarray(rotate_inverse(self._pose[mid][3:7], (pose[0:3] - p0) / span), float)
        dq = np.asarray(quat_multiply(q0 * _CONJ, pose[3:7]), float)
        w_B = (2.0 if dq[0] >= 0 else -2.0) / span * dq[1:4]
        beta = 1.0 if self.tau <= 0 else 1.0 - math.exp(-dt_last / self.tau)
        self._nu = self._nu + beta * (np.concatenate([v_B, w_B]) - self._nu)
        del self._t[:j], self._pose[:j]  # the window's start never goes back
        return self._nu.copy()
