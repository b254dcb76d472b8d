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
        return self.take(1)[0].tolist()

    def take(self, n: int) -> np.ndarray:
        """The next ``n`` samples (n, k); the same numbers however the draws are chopped."""
        if self._i + n <= self._buf.shape[0]:
            rows = self._buf[self._i:self._i + n]
            self._i += n
            return rows
        parts = []
        while n > 0:
            if self._i >= self._buf.shape[0]:
                self._buf = self._rng.standard_normal((self._block, self._k))
                self._i = 0
            take = min(n, self._buf.shape[0] - self._i)
            parts.append(self._buf[self._i:self._i + take])
            self._i += take
            n -= take
        return np.vstack(parts)


class MocapSensor:
    """Pose sensor with derived twist (module docstring). ``update`` / ``update_many`` on sensor ticks,
    ``latest`` any time. The samples of a block are processed together (NumPy over the block's rows, the same
    arithmetic per sample); only the low-pass runs sample by sample."""

    def __init__(self, config: SensorConfig, planar: bool) -> None:
        self.config = config
        self.planar = planar
        self.h = 1.0 / config.rate_hz
        self.window = max(1, int(round(config.velocity_window_s / self.h))) if config.velocity_window_s > 0 else 1
        tau = config.lowpass_tau_s
        self.beta = 1.0 if tau <= 0.0 else 1.0 - math.exp(-self.h / tau)
        self._latest: Measurement | None = None
        self._last: tuple[float, np.ndarray] | None = None  # time and measured 13-state of the latest sample

    def reset(self, t: float, x: np.ndarray, rng: np.random.Generator) -> None:
        """Start at time ``t`` [s] from the true state ``x`` (13,), noise from ``rng``."""
        self._noise = NoiseStream(rng, 6)
        self._hist = np.empty((0, 7))  # the last ``window`` noisy poses [p, q] before the next sample
        self._nu = np.array(x[7:13], dtype=float)
        self._update(np.array([t], dtype=float), np.asarray(x, dtype=float).reshape(1, 13), first=True)

    def update(self, t: float, x: np.ndarray) -> None:
        """Take a sample of the true state ``x`` (13,) at time ``t`` [s]."""
        self._update(np.array([t], dtype=float), np.asarray(x, dtype=float).reshape(1, 13))

    def update_many(self, t: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Samples of the true states ``X`` (k, 13) at the times ``t`` (k,) [s], in order -> the measured
        13-states (k, 13) and their times (k,)."""
        return self._update(np.asarray(t, dtype=float), np.asarray(X, dtype=float))

    def _update(self, t: np.ndarray, X: np.ndarray, first: bool = False) -> tuple[np.ndarray, np.ndarray]:
        c = self.config
        k = X.shape[0]
        self._latest = None
        if not c.enabled:
            self._last = (float(t[-1]), X[-1].copy())
            return X.copy(), t.copy()
        N = self._noise.take(k)
        sp, sa = c.position_std_m, c.attitude_std_rad
        P = X[:, 0:3] + sp * N[:, 0:3]
        dth = sa * N[:, 3:6]
        if self.planar:
            P[:, 2] = X[:, 2]
            dth[:, 0:2] = 0.0
        ang = np.sqrt(dth[:, 0] ** 2 + dth[:, 1] ** 2 + dth[:, 2] ** 2)
        half = 0.5 * ang
        s = np.divide(np.sin(half), ang, out=np.zeros(k), where=ang > 0.0)
        dq = [np.where(ang > 0.0, np.cos(half), 1.0), s * dth[:, 0], s * dth[:, 1], s * dth[:, 2]]
        q = np.array(qmul_c([X[:, 3], X[:, 4], X[:, 5], X[:, 6]], dq)).T
        q /= np.sqrt(q[:, 0] * q[:, 0] + q[:, 1] * q[:, 1] + q[:, 2] * q[:, 2] + q[:, 3] * q[:, 3])[:, None]
        q[q[:, 0] < 0.0] *= -1.0
        poses = np.hstack([P, q])
        H = np.vstack([self._hist, poses])  # the history, then this block's samples
        h0 = self._hist.shape[0]
        w = self.window
        self._hist = H[-w:]
        out = np.empty((k, 13))
        out[:, 0:7] = poses
        j = np.arange(k)
        m = np.minimum(w, h0 + j)  # samples in each sample's window (fewer while it fills after a reset)
        if first:
            m[:] = 0
        nu = self._nu
        ok = np.flatnonzero(m >= 1)
        if ok.size:
            mm, cur = m[ok], h0 + ok
            old, mid = H[cur - mm], H[cur - mm + (mm + 1) // 2]  # the window's first and middle samples
            dt = mm * self.h
            vW = (H[cur, 0:3] - old[:, 0:3]) / dt[:, None]
            R = rotmat_c([mid[:, 3], mid[:, 4], mid[:, 5], mid[:, 6]])
            vB = [R[0][i] * vW[:, 0] + R[1][i] * vW[:, 1] + R[2][i] * vW[:, 2] for i in range(3)]
            qc = H[cur, 3:7]
            dq = qmul_c([old[:, 3], -old[:, 4], -old[:, 5], -old[:, 6]], [qc[:, 0], qc[:, 1], qc[:, 2], qc[:, 3]])
            sgn = np.where(dq[0] >= 0.0, 2.0, -2.0) / dt
            raw = np.array([*vB, sgn * dq[1], sgn * dq[2], sgn * dq[3]]).T
            if self.planar:
                raw[:, 2:5] = 0.0
        b = self.beta
        r = 0
        for i in range(k):
            if r < ok.size and ok[r] == i:
                nu = nu + b * (raw[r] - nu)
                r += 1
            out[i, 7:13] = nu
        self._nu = nu
        self._last = (float(t[-1]), out[-1])
        return out, t.copy()

    def latest(self) -> Measurement:
        """The most recent measurement (sample-and-hold between sensor ticks)."""
        if self._latest is None:
            if self._last is None:
                raise RuntimeError("sensor not reset")
            t, x = self._last
            self._latest = Measurement(t, x[0:3].copy(), x[3:7].copy(), x[7:13].copy())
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
