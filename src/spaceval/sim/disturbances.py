"""External disturbance models of the truth plants: floor force field, water current, tether, and an added
wrench profile (campaigns).

All are deterministic functions of (time, state) once built from a seeded ``numpy.random.Generator``. Each
formula is written once for Python floats and CasADi symbols (:func:`floor_force`, :func:`current_velocity`,
:func:`tether_wrench`): the plants' compiled step uses the symbolic form, their per-tick Python path the other.

Floor field (ATMOS)
-------------------
An air-bearing floor is never perfectly level: a slope ``∇h`` of the (virtual) height map ``h(p)``
pushes the floating robot with ``F = −m g ∇h``. We model ``F(p) = −∇h(p)`` directly as a force [N] with
``h(p) = Σ_k s_k exp(−|p − c_k|² / (2ℓ²))`` (Gaussian bumps of width ℓ, random centres over the floor
and random signs ``s_k = ±1``, optionally a constant tilt), scaled so that the peak ``max_p |F(p)|``
over the floor equals the configured value. The field is curl-free (a gradient), smooth (C^∞, its
gradient is smooth and bounded: ``|∂F/∂p| ≲ peak/ℓ``), horizontal, in the world frame, and
zero-mean-ish (random signs). The peak is found on a 2 cm grid and refined by a local maximisation.

Water current (BlueROV2)
------------------------
``v_c(t) = v̄ + Σ_k a_k e_k sin(2π t/T_k + φ_k)`` [m/s, world]: a constant current plus a few slow
sinusoids (periods of tens of seconds, horizontal directions, random phases). Smooth, so its
acceleration ``a_c = v̇_c`` is exact and enters the relative-velocity model (added-mass term); the
amplitudes sum to ``variation·|v̄|`` so ``|v_c| ≤ (1 + variation)|v̄|``. Sinusoids rather than an
Ornstein–Uhlenbeck process: the realisation is independent of the step size and differentiable.

Tether (BlueROV2)
-----------------
A lumped model of the neutrally buoyant tether between an anchor ``p_a`` (world) and the attachment
point ``r_t`` on the vehicle (body), with paid-out length ``L = |p_t − p_a|`` (taut-line approximation):

* drag: the tether's velocity grows roughly linearly from 0 at the anchor to the vehicle's velocity
  relative to the water ``v_rel = ṗ_t − v_c``; quadratic drag integrated along the tether and lumped at
  the vehicle gives ``F_drag = −c_t L |v_rel| v_rel`` with ``c_t = ½ ρ C_d d_t / 3`` [N·s²/m³];
* pull: the paid-out tether beyond a slack length pulls toward the anchor,
  ``F_pull = −k (L − L_slack)₊ (p_t − p_a)/L`` (weight of the hanging tether / the handler's hold).

The force acts at ``r_t``, so its torque ``r_t × R(q)ᵀ F`` is included (body frame).

Wrench profile (any plant)
--------------------------
:class:`WrenchProfile`: a wrench ``d(t) = a · p(t)`` added to the plant's own environment (see
:class:`~spaceval.sim.config.WrenchProfileConfig` for the profiles ``p``: constant, slow drift, gusts,
switching). A campaign applies the same normalised profile to both robots (``a_j = s·α*·D̄_j·e_j`` with each
platform's D̄), which the physical environments (a floor field, a current) cannot express.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from scipy.optimize import minimize

from spaceval.models.quaternion import rotmat_c
from spaceval.sim.config import CurrentConfig, FloorFieldConfig, TetherConfig, WrenchProfileConfig


class FloorField:
    """Seeded smooth horizontal force field over the floor [N, world]; see the module docstring."""

    def __init__(self, config: FloorFieldConfig, rng: np.random.Generator) -> None:
        self.config = config
        (x0, x1), (y0, y1) = config.extent_m
        n = config.n_bumps
        ell = config.length_scale_m
        margin = 0.5 * ell
        cx = rng.uniform(x0 - margin, x1 + margin, n)
        cy = rng.uniform(y0 - margin, y1 + margin, n)
        signs = rng.choice([-1.0, 1.0], n)
        weights = signs * rng.uniform(0.5, 1.0, n)
        tilt_dir = rng.uniform(0.0, 2.0 * math.pi)
        self._c = [(float(a), float(b)) for a, b in zip(cx, cy, strict=True)]
        self._inv_l2 = 1.0 / (ell * ell)
        self._w = [float(w) for w in weights]  # scaled below
        self._tilt = (0.0, 0.0)
        self.scale = 1.0
        if config.peak_force_n <= 0.0:
            self._w = []
            self.peak = 0.0
            return
        # unit-scaled field: bump gradient magnitudes are O(1/ℓ); set the tilt relative to that
        self._w = [w * ell for w in self._w]  # so each bump contributes O(1) force
        raw_peak = self._grid_peak(self._evaluate_raw)
        if config.tilt_fraction > 0.0:
            t = config.tilt_fraction * raw_peak
            self._tilt = (t * math.cos(tilt_dir), t * math.sin(tilt_dir))
        raw_peak = self._refined_peak()
        self.scale = config.peak_force_n / raw_peak
        self._w = [w * self.scale for w in self._w]
        self._tilt = (self._tilt[0] * self.scale, self._tilt[1] * self.scale)
        self.peak = config.peak_force_n

    def _evaluate_raw(self, X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        Fx = np.full_like(X, self._tilt[0])
        Fy = np.full_like(Y, self._tilt[1])
        for (cx, cy), w in zip(self._c, self._w, strict=True):
            dx, dy = X - cx, Y - cy
            e = w * self._inv_l2 * np.exp(-0.5 * (dx * dx + dy * dy) * self._inv_l2)
            Fx += e * dx  # −∇ of w·exp(−r²/2ℓ²) = w (p − c)/ℓ² exp(...)
            Fy += e * dy
        return Fx, Fy

    def _grid(self, step: float) -> tuple[np.ndarray, np.ndarray]:
        (x0, x1), (y0, y1) = self.config.extent_m
        xs = np.linspace(x0, x1, max(2, int(round((x1 - x0) / step)) + 1))
        ys = np.linspace(y0, y1, max(2, int(round((y1 - y0) / step)) + 1))
        return np.meshgrid(xs, ys, indexing="ij")

    def _grid_peak(self, fn, step: float = 0.02) -> float:
        X, Y = self._grid(step)
        Fx, Fy = fn(X, Y)
        return float(np.sqrt(Fx * Fx + Fy * Fy).max())

    def _refined_peak(self) -> float:
        """max |F| over the extent: 2 cm grid, then a bounded local maximisation from the best cells."""
        X, Y = self._grid(0.02)
        Fx, Fy = self._evaluate_raw(X, Y)
        mag = np.sqrt(Fx * Fx + Fy * Fy).ravel()
        best = float(mag.max())
        (x0, x1), (y0, y1) = self.config.extent_m
        for idx in np.argsort(mag)[-3:]:
            p0 = np.array([X.ravel()[idx], Y.ravel()[idx]])

            def neg(p: np.ndarray) -> float:
                fx, fy = self._evaluate_raw(np.array([p[0]]), np.array([p[1]]))
                return -float(math.hypot(fx[0], fy[0]))

            res = minimize(neg, p0, method="L-BFGS-B", bounds=[(x0, x1), (y0, y1)])
            best = max(best, -float(res.fun))
        return best

    def force(self, x: float, y: float) -> tuple[float, float]:
        """Field force (F_x, F_y) [N, world] at the floor position (x, y) [m, world]."""
        return floor_force(x, y, self._inv_l2, self._tilt, self._c, self._w, math.exp)

    @property
    def params(self) -> np.ndarray:
        """The realisation as numbers, ``[1/ℓ², tilt_x, tilt_y, c_x (n), c_y (n), w (n)]`` (n bumps; w = 0 for
        a disabled field): what :func:`floor_force_params` reads."""
        n = len(self._c)
        w = self._w if self._w else [0.0] * n
        return np.array([self._inv_l2, *self._tilt, *(c[0] for c in self._c), *(c[1] for c in self._c), *w])

    def force_grid(self, X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`force` on arrays of positions [m] -> (F_x, F_y) [N]."""
        return self._evaluate_raw(np.asarray(X, float), np.asarray(Y, float))

    def gradient(self, x: float, y: float) -> np.ndarray:
        """Jacobian ∂F/∂p (2×2) [N/m] at (x, y): symmetric (the field is a gradient)."""
        J = np.zeros((2, 2))
        il2 = self._inv_l2
        for (cx, cy), w in zip(self._c, self._w, strict=True):
            d = np.array([x - cx, y - cy])
            e = w * il2 * math.exp(-0.5 * float(d @ d) * il2)
            J += e * (np.eye(2) - il2 * np.outer(d, d))
        return J


def floor_force(x: Any, y: Any, inv_l2: Any, tilt: Sequence[Any], centres: Sequence[Sequence[Any]],
                weights: Sequence[Any], exp: Callable[[Any], Any]) -> tuple[Any, Any]:
    """The floor field's force (F_x, F_y) [N, world] at (x, y) [m, world]: ``tilt + Σ_k w_k/ℓ² e^{−r_k²/2ℓ²}
    (p − c_k)``, written once for floats (``exp=math.exp``) and CasADi symbols (``exp=ca.exp``)."""
    fx, fy = tilt
    for (cx, cy), w in zip(centres, weights, strict=True):
        dx, dy = x - cx, y - cy
        e = w * inv_l2 * exp(-0.5 * (dx * dx + dy * dy) * inv_l2)
        fx += e * dx  # −∇ of w·exp(−r²/2ℓ²) = w (p − c)/ℓ² exp(...)
        fy += e * dy
    return fx, fy


def floor_force_params(x: Any, y: Any, params: Any, n_bumps: int, exp: Callable[[Any], Any]) -> tuple[Any, Any]:
    """:func:`floor_force` with the realisation given as :attr:`FloorField.params` (e.g. a CasADi symbol)."""
    nb = n_bumps
    return floor_force(x, y, params[0], (params[1], params[2]),
                       [(params[3 + i], params[3 + nb + i]) for i in range(nb)],
                       [params[3 + 2 * nb + i] for i in range(nb)], exp)


class SlowCurrent:
    """Seeded slowly varying world-frame current ``v_c(t)`` [m/s] and its acceleration [m/s²]."""

    def __init__(self, config: CurrentConfig, rng: np.random.Generator) -> None:
        self.config = config
        self.mean = tuple(float(c) for c in config.velocity_w)
        speed = math.sqrt(sum(c * c for c in self.mean))
        n = config.n_modes
        lo, hi = config.periods_s
        periods = np.exp(rng.uniform(math.log(lo), math.log(hi), n))
        phases = rng.uniform(0.0, 2.0 * math.pi, n)
        headings = rng.uniform(0.0, 2.0 * math.pi, n)
        shares = rng.uniform(0.5, 1.0, n)
        shares = shares / shares.sum()
        total = config.variation * speed
        self._modes = [
            (2.0 * math.pi / float(T), float(ph), total * float(a) * math.cos(float(h)),
             total * float(a) * math.sin(float(h)))
            for T, ph, h, a in zip(periods, phases, headings, shares, strict=True)
        ] if total > 0.0 else []
        self.max_speed = speed + total
        self.is_zero = speed == 0.0

    def velocity(self, t: float) -> tuple[float, float, float]:
        """v_c(t) [m/s, world]."""
        return current_velocity(t, self.mean, self._modes, math.sin)

    def acceleration(self, t: float) -> tuple[float, float, float]:
        """dv_c/dt [m/s², world]."""
        return current_acceleration(t, self._modes, math.cos)

    @property
    def params(self) -> np.ndarray:
        """The realisation as numbers, ``[v̄ (3), then per mode ω, φ, a_x, a_y]`` (``config.n_modes`` modes; zero
        amplitudes without variation): what :func:`current_modes` reads."""
        modes = self._modes or [(0.0, 0.0, 0.0, 0.0)] * self.config.n_modes
        return np.array([*self.mean, *(v for m in modes for v in m)])


def current_modes(params: Any, n_modes: int) -> tuple[tuple[Any, Any, Any], list[tuple[Any, Any, Any, Any]]]:
    """(v̄, modes) from :attr:`SlowCurrent.params` (numbers or a CasADi symbol)."""
    return ((params[0], params[1], params[2]),
            [tuple(params[3 + 4 * k + i] for i in range(4)) for k in range(n_modes)])  # type: ignore[misc]


def current_velocity(t: Any, mean: Sequence[Any], modes: Sequence[Sequence[Any]], sin: Callable[[Any], Any]
                     ) -> tuple[Any, Any, Any]:
    """``v_c(t) = v̄ + Σ_k a_k sin(ω_k t + φ_k)`` [m/s, world], written once for floats (``sin=math.sin``) and
    CasADi symbols (``sin=ca.sin``)."""
    vx, vy, vz = mean
    for w, ph, ax, ay in modes:
        s = sin(w * t + ph)
        vx += ax * s
        vy += ay * s
    return vx, vy, vz


def current_acceleration(t: Any, modes: Sequence[Sequence[Any]], cos: Callable[[Any], Any]) -> tuple[Any, Any, Any]:
    """``a_c(t) = dv_c/dt`` [m/s², world] (see :func:`current_velocity`)."""
    axx = ayy = 0.0
    for w, ph, ax, ay in modes:
        c = w * cos(w * t + ph)
        axx += ax * c
        ayy += ay * c
    return axx, ayy, 0.0


class Tether:
    """Lumped tether force and torque (module docstring); zero when disabled."""

    def __init__(self, config: TetherConfig) -> None:
        self.config = config
        self.enabled = config.enabled

    def wrench(self, p: list[float], R: list[list[float]], v_B: list[float], w_B: list[float],
               vc: tuple[float, float, float]) -> tuple[list[float], list[float]]:
        """(F_W [N, world], τ_B [N·m, body]) on the vehicle at position ``p`` [m, W], rotation rows ``R``,
        body velocities ``v_B`` [m/s], ``w_B`` [rad/s], in the current ``vc`` [m/s, W]."""
        if not self.enabled:
            return [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        pull = self.config.pull_n_per_m

        def gain(excess: float, L: float) -> float:
            return pull * excess / L if excess > 0.0 and L > 0.0 else 0.0

        return tether_wrench(self.config, p, R, v_B, w_B, vc, math.sqrt, gain)


def tether_wrench(c: TetherConfig, p: Sequence[Any], R: Sequence[Sequence[Any]], v_B: Sequence[Any],
                  w_B: Sequence[Any], vc: Sequence[Any], sqrt: Callable[[Any], Any],
                  gain: Callable[[Any, Any], Any]) -> tuple[list[Any], list[Any]]:
    """The tether's (F_W, τ_B) (see :class:`Tether`), written once for floats and CasADi symbols: ``sqrt`` and
    ``gain(excess, L)`` (the pull per metre of distance, ``pull·excess/L`` when the tether is taut, else 0) are
    the backend's."""
    rt = tuple(float(v) for v in c.attach_b)
    pa = tuple(float(v) for v in c.anchor_w)
    # attachment point velocity in the body, then world: v + ω × r_t
    vt = [v_B[0] + w_B[1] * rt[2] - w_B[2] * rt[1],
          v_B[1] + w_B[2] * rt[0] - w_B[0] * rt[2],
          v_B[2] + w_B[0] * rt[1] - w_B[1] * rt[0]]
    pt = [p[i] + R[i][0] * rt[0] + R[i][1] * rt[1] + R[i][2] * rt[2] for i in range(3)]
    vw = [R[i][0] * vt[0] + R[i][1] * vt[1] + R[i][2] * vt[2] - vc[i] for i in range(3)]
    d = [pt[i] - pa[i] for i in range(3)]
    L = sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    speed = sqrt(vw[0] * vw[0] + vw[1] * vw[1] + vw[2] * vw[2])
    k = c.drag_coeff * L * speed
    F = [-k * vw[i] for i in range(3)]
    g = gain(L - c.slack_m, L)
    F = [F[i] - g * d[i] for i in range(3)]
    FB = [R[0][j] * F[0] + R[1][j] * F[1] + R[2][j] * F[2] for j in range(3)]
    tau = [rt[1] * FB[2] - rt[2] * FB[1], rt[2] * FB[0] - rt[0] * FB[2], rt[0] * FB[1] - rt[1] * FB[0]]
    return F, tau


class WrenchProfile:
    """The added wrench of a :class:`~spaceval.sim.config.WrenchProfileConfig`: :meth:`factor` ``p(t)`` and
    :meth:`d` ``(6,)`` [F world N, τ body N·m]; ``active`` is False for the default (no added wrench)."""

    def __init__(self, config: WrenchProfileConfig) -> None:
        self.config = config
        self.active = config.active
        self.amplitude = np.asarray(config.amplitude, float)
        self._switches = sorted(float(v) for v in config.switch_times_s)

    def factor(self, t: float) -> float:
        """p(t) ∈ [−1, 1] at plant time ``t`` [s]."""
        c = self.config
        tau = t - c.start_s
        if not self.active or tau < 0.0:
            return 0.0
        if c.profile == "constant":
            return 1.0
        if c.profile == "drift":
            return min(tau / c.ramp_s, 1.0)
        if c.profile == "gusts":
            phase = math.fmod(tau, c.period_s)
            return math.sin(math.pi * phase / c.width_s) ** 2 if phase < c.width_s else 0.0
        # switching: +1, reversed at every switch time passed
        n = sum(1 for ts in self._switches if t >= ts)
        return -1.0 if n % 2 else 1.0

    def d(self, t: float) -> np.ndarray:
        """d(t) (6,) in the d-convention."""
        return self.amplitude * self.factor(t)

    def d_many(self, times: Sequence[float]) -> np.ndarray:
        """d(t) (n, 6) at each of ``times`` [s]: the rows of :meth:`d`, the same numbers (p(t)·a_j either way)."""
        return np.outer([self.factor(t) for t in times], self.amplitude)

    def body_wrench(self, x: np.ndarray, t: float) -> np.ndarray:
        """d(t) as a body wrench on the state ``x`` (13,): ``[R(q)ᵀ F_W, τ_B]`` (what it adds to the thrusters')."""
        d = self.d(t)
        R = np.array(rotmat_c(x[3:7].tolist()))
        return np.concatenate([R.T @ d[:3], d[3:]])
