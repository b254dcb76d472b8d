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

import casadi as ca
import numpy as np

from spaceval.models.backend import CompiledFunction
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


_SENSOR_CACHE: dict[tuple, ca.Function] = {}


def sensor_function(config: SensorConfig, planar: bool) -> ca.Function:
    """``mocap_sample`` (s, x (13), n (6)) -> (s⁺, z (13)): one sample of the true state ``x`` with the standard
    normal draws ``n`` -> the measured 13-state ``z = [p̃, q̃, ν̃]`` (module docstring).

    The sensor's memory ``s`` (7w + 7) is the last ``w`` noisy poses ``[p̃, q̃]`` (oldest first; w = the velocity
    window in samples), the filtered twist ν̃ (6) and the number of poses held (≤ w; fewer after a reset: the
    window then uses the samples there are, none at the first sample). Plain CasADi (SX), so that a plant can
    inline it into its compiled step. Cached per configuration.
    """
    key = (config, planar)
    fn = _SENSOR_CACHE.get(key)
    if fn is not None:
        return fn
    h = 1.0 / config.rate_hz
    w = sensor_window(config)
    tau = config.lowpass_tau_s
    beta = 1.0 if tau <= 0.0 else 1.0 - math.exp(-h / tau)
    sp, sa = config.position_std_m, config.attitude_std_rad
    S, x, nz = ca.SX.sym("s", 7 * w + 7), ca.SX.sym("x", 13), ca.SX.sym("n", 6)
    H = [ca.vertsplit(S[7 * i:7 * i + 7]) for i in range(w)]
    nu = ca.vertsplit(S[7 * w:7 * w + 6])
    count = S[7 * w + 6]
    xs, n = ca.vertsplit(x), ca.vertsplit(nz)
    if planar:
        p = [xs[0] + sp * n[0], xs[1] + sp * n[1], xs[2]]
        dth = [0.0, 0.0, sa * n[5]]
    else:
        p = [xs[0] + sp * n[0], xs[1] + sp * n[1], xs[2] + sp * n[2]]
        dth = [sa * n[3], sa * n[4], sa * n[5]]
    ang = ca.sqrt(dth[0] ** 2 + dth[1] ** 2 + dth[2] ** 2)
    s_ = ca.sin(0.5 * ang) / ca.if_else(ang > 0.0, ang, 1.0)  # ang = 0: the unit quaternion, q̃ = q exactly
    q = qmul_c(xs[3:7], [ca.cos(0.5 * ang), s_ * dth[0], s_ * dth[1], s_ * dth[2]])
    nq = ca.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    q = [v / nq for v in q]
    flip = q[0] < 0.0
    q = [ca.if_else(flip, -v, v) for v in q]
    raw = None
    for m in range(w, 0, -1):  # the twist over a window of m samples; the one of m = min(count, w) is kept
        p0, q0 = H[w - m][0:3], H[w - m][3:7]
        mid = (m + 1) // 2  # the window's middle sample (the current one for m = 1)
        qm = H[w - m + mid][3:7] if mid < m else q
        dt = m * h
        vW = [(p[i] - p0[i]) / dt for i in range(3)]
        R = rotmat_c(qm)
        vB = [R[0][j] * vW[0] + R[1][j] * vW[1] + R[2][j] * vW[2] for j in range(3)]
        dq = qmul_c([q0[0], -q0[1], -q0[2], -q0[3]], q)
        sgn = ca.if_else(dq[0] >= 0.0, 2.0 / dt, -2.0 / dt)
        r = [*vB, sgn * dq[1], sgn * dq[2], sgn * dq[3]]
        if planar:
            r[2] = r[3] = r[4] = 0.0
        r = ca.vertcat(*r)
        raw = r if raw is None else ca.if_else(count == m, r, raw)
    nu_v = ca.vertcat(*nu)
    nu_new = ca.if_else(count >= 1, nu_v + beta * (raw - nu_v), nu_v)
    pose = ca.vertcat(*p, *q)
    hist = [ca.vertcat(*H[i]) for i in range(1, w)] + [pose]
    S_new = ca.vertcat(*hist, nu_new, ca.fmin(count + 1, w))
    fn = ca.Function("mocap_sample", [S, x, nz], [S_new, ca.vertcat(pose, nu_new)], ["s", "x", "n"], ["s_next", "z"])
    _SENSOR_CACHE[key] = fn
    return fn


def sensor_window(config: SensorConfig) -> int:
    """Samples in the velocity window of the sensor (≥ 1)."""
    h = 1.0 / config.rate_hz
    return max(1, int(round(config.velocity_window_s / h))) if config.velocity_window_s > 0 else 1


class MocapSensor:
    """Pose sensor with derived twist (module docstring). ``update`` / ``update_many`` on sensor ticks,
    ``latest`` any time. One sample is one call of :func:`sensor_function` (which a plant may also inline into
    its compiled step, then handing the sensor its new memory through :meth:`set_memory`)."""

    def __init__(self, config: SensorConfig, planar: bool) -> None:
        self.config = config
        self.planar = planar
        self.h = 1.0 / config.rate_hz
        self.window = sensor_window(config)
        tau = config.lowpass_tau_s
        self.beta = 1.0 if tau <= 0.0 else 1.0 - math.exp(-self.h / tau)
        self.function = sensor_function(config, planar) if config.enabled else None
        self._sample = CompiledFunction(self.function) if self.function is not None else None
        self._latest: Measurement | None = None
        self._last: tuple[float, np.ndarray] | None = None  # time and measured 13-state of the latest sample

    def reset(self, t: float, x: np.ndarray, rng: np.random.Generator) -> None:
        """Start at time ``t`` [s] from the true state ``x`` (13,), noise from ``rng``."""
        self.noise = NoiseStream(rng, 6)
        x = np.asarray(x, dtype=float).reshape(13)
        self.memory = np.zeros(7 * self.window + 7)
        self.memory[7 * self.window:7 * self.window + 6] = x[7:13]  # converged at the true twist
        self.update(t, x)

    def update(self, t: float, x: np.ndarray) -> None:
        """Take a sample of the true state ``x`` (13,) at time ``t`` [s]."""
        self.update_many(np.array([t], dtype=float), np.asarray(x, dtype=float).reshape(1, 13))

    def update_many(self, t: np.ndarray, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Samples of the true states ``X`` (k, 13) at the times ``t`` (k,) [s], in order -> the measured
        13-states (k, 13) and their times (k,)."""
        t = np.asarray(t, dtype=float)
        X = np.asarray(X, dtype=float)
        if self._sample is None:
            out = X.copy()
        else:
            N = self.noise.take(X.shape[0])
            out = np.empty_like(X)
            for i in range(X.shape[0]):
                self.memory, out[i] = self._sample(self.memory, X[i], N[i])
        self._latest = None
        self._last = (float(t[-1]), out[-1])
        return out, t.copy()

    def set_memory(self, memory: np.ndarray, t: float, z: np.ndarray) -> None:
        """After samples taken elsewhere (a plant's compiled step): the new memory and the latest sample ``z``
        (13,) at time ``t`` [s]."""
        self.memory = memory
        self._latest = None
        self._last = (float(t), z)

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
