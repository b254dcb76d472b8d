"""Motion-capture-like sensor: noisy poses, velocities derived from them (what the controllers see).

Model (per sample, at ``SensorConfig.rate_hz``, on a simulation tick):

* position ``p̃ = p + n_p``, ``n_p ~ N(0, σ_p² I)`` [m, world];
* attitude ``q̃ = q ⊗ exp(n_θ)``, ``n_θ ~ N(0, σ_θ² I)`` a small body-frame rotation [rad]
  (planar plants: only about z, so measured z, roll and pitch stay exactly 0, as the floor holds them);
* twist from the noisy poses, the way a mocap pipeline differentiates: over a window of ``n`` samples
  (``velocity_window_s``), ``v_W = (p̃_k − p̃_{k−n}) / (n h)``, rotated into the body with the attitude at
  the window's middle, and ``ω_B = 2 vec(q̃_{k−n}* ⊗ q̃_k) / (n h)`` (the body-frame rotation over the
  window); then a first-order low-pass ``ν̃ ← ν̃ + β (ν_raw − ν̃)``, ``β = 1 − exp(−h/τ)``.

The differentiated noise has std ≈ √2 σ_p / (n h) before the low-pass (1 mm, 40 ms: 35 mm/s), which the
low-pass reduces further (τ = 50 ms at 100 Hz: ≈ ×0.3), at the price of a delay ≈ n h / 2 + τ. The
filter starts converged at the true twist (the sensor was running before t = 0); until the window has
filled, the available samples are used.

Noise comes from a dedicated generator drawn in blocks, so the realisation depends only on the seed and
the number of samples, never on how a run is chopped into ``Plant.step`` calls.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from spaceval.models.quaternion import qmul_c, rotmat_c
from spaceval.sim.config import SensorConfig


@dataclass(frozen=True)
class Measurement:
    """What the robot's estimator receives at time ``t`` [s].

    ``p`` (3,) [m, world], ``q`` (4,) [qw, qx, qy, qz] body→world, ``nu`` (6,) = [v_B (m/s), ω_B (rad/s)].
    """

    t: float
    p: np.ndarray
    q: np.ndarray
    nu: np.ndarray

    @property
    def pose(self) -> tuple[np.ndarray, np.ndarray]:
        """(p, q)."""
        return self.p, self.q

    @property
    def x(self) -> np.ndarray:
        """The measured 13-state ``[p, q, v_B, ω_B]``."""
        return np.concatenate([self.p, self.q, self.nu])


class NoiseStream:
    """Standard normal samples of width ``k`` from one generator, drawn in blocks (deterministic order)."""

    def __init__(self, rng: np.random.Generator, k: int, block: int = 2048) -> None:
        self._rng, self._k, self._block = rng, k, block
        self._buf = np.empty((0, k))
        self._i = 0

    def next(self) -> list[float]:
        if self._i >= self._buf.shape[0]:
            self._buf = self._rng.standard_normal((self._block, self._k))
            self._i = 0
        row = self._buf[self._i]
        self._i += 1
        return row.tolist()


class MocapSensor:
    """Pose sensor with derived twist (module docstring). ``update`` on sensor ticks, ``latest`` any time."""

    def __init__(self, config: SensorConfig, planar: bool) -> None:
        self.config = config
        self.planar = planar
        self.h = 1.0 / config.rate_hz
        self.window = max(1, int(round(config.velocity_window_s / self.h))) if config.velocity_window_s > 0 else 1
        tau = config.lowpass_tau_s
        self.beta = 1.0 if tau <= 0.0 else 1.0 - math.exp(-self.h / tau)
        self._latest: Measurement | None = None
        self._raw: tuple[float, list[float], list[float]] | None = None

    def reset(self, t: float, x: np.ndarray, rng: np.random.Generator) -> None:
        """Start at time ``t`` [s] from the true state ``x`` (13,), noise from ``rng``."""
        self._noise = NoiseStream(rng, 6)
        self._hist: deque[tuple[list[float], list[float]]] = deque(maxlen=self.window + 1)
        self._nu = [float(c) for c in x[7:13]]
        self.update(t, x, first=True)

    def update(self, t: float, x: np.ndarray, first: bool = False) -> None:
        """Take a sample of the true state ``x`` (13,) at time ``t`` [s]."""
        c = self.config
        xs = x.tolist()
        if not c.enabled:
            self._latest = Measurement(t, x[0:3].copy(), x[3:7].copy(), x[7:13].copy())
            return
        n = self._noise.next()
        sp, sa = c.position_std_m, c.attitude_std_rad
        if self.planar:
            p = [xs[0] + sp * n[0], xs[1] + sp * n[1], xs[2]]
            dth = [0.0, 0.0, sa * n[5]]
        else:
            p = [xs[0] + sp * n[0], xs[1] + sp * n[1], xs[2] + sp * n[2]]
            dth = [sa * n[3], sa * n[4], sa * n[5]]
        ang = math.sqrt(dth[0] ** 2 + dth[1] ** 2 + dth[2] ** 2)
        if ang > 0.0:
            s = math.sin(0.5 * ang) / ang
            q = qmul_c(xs[3:7], [math.cos(0.5 * ang), s * dth[0], s * dth[1], s * dth[2]])
        else:
            q = xs[3:7]
        nq = math.sqrt(sum(v * v for v in q))
        q = [v / nq for v in q]
        if q[0] < 0.0:
            q = [-v for v in q]
        hist = self._hist
        hist.append((p, q))
        m = len(hist) - 1
        if not first and m >= 1:
            p0, q0 = hist[0]
            dt = m * self.h
            vW = [(p[i] - p0[i]) / dt for i in range(3)]
            R = rotmat_c(hist[m // 2 + (m % 2)][1] if m > 1 else q)
            vB = [R[0][j] * vW[0] + R[1][j] * vW[1] + R[2][j] * vW[2] for j in range(3)]
            dq = qmul_c([q0[0], -q0[1], -q0[2], -q0[3]], q)
            sgn = 2.0 / dt if dq[0] >= 0.0 else -2.0 / dt
            raw = [*vB, sgn * dq[1], sgn * dq[2], sgn * dq[3]]
            if self.planar:
                raw[2] = raw[3] = raw[4] = 0.0
            b = self.beta
            self._nu = [a + b * (r - a) for a, r in zip(self._nu, raw, strict=True)]
        self._latest = None
        self._raw = (t, p, q)

    def latest(self) -> Measurement:
        """The most recent measurement (sample-and-hold between sensor ticks)."""
        if self._latest is None:
            if self._raw is None:
                raise RuntimeError("sensor not reset")
            t, p, q = self._raw
            self._latest = Measurement(t, np.array(p), np.array(q), np.array(self._nu))
        return self._latest


def twist_noise_std(config: SensorConfig) -> tuple[float, float]:
    """Approximate std of the derived twist's noise: ``(σ_v [m/s], σ_ω [rad/s])`` per axis.

    ``√2 σ / (n h)`` for the window difference, times ``√(β / (2 − β))`` for the first-order low-pass of
    (approximately) uncorrelated samples. What an estimator designer would put in the measurement noise of
    a filter that consumes these velocities. Zero for a disabled (perfect) sensor.
    """
    if not config.enabled:
        return 0.0, 0.0
    h = 1.0 / config.rate_hz
    n = max(1, round(config.velocity_window_s / h))
    beta = 1.0 - math.exp(-h / config.lowpass_tau_s) if config.lowpass_tau_s > 0 else 1.0
    lp = math.sqrt(beta / (2.0 - beta))
    return (math.sqrt(2) * config.position_std_m / (n * h) * lp,
            math.sqrt(2) * config.attitude_std_rad / (n * h) * lp)
