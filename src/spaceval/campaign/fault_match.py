"""Faults of equal difficulty: the underwater fault whose α under the fault is the space fault's share of α.

A robot that flies its plan with body wrenches ``u_k`` at attitudes ``q_k`` rejects disturbances up to

    α(U) = min_{k ≥ k0} max{α : u_k ∈ U ⊖ α·K(q_k)·D},    K(q) = blkdiag(R(q)ᵀ, I₃),

the robustness degree of eq. 15 that the time scaling computes for the underwater plan (``alpha_max`` with the
exact support-function tightening of :mod:`spaceval.geometry.tightening`, ``U = U_box ∩ Z`` the box and the
thrusters' wrench zonotope of :func:`~spaceval.geometry.input_polytope`). A thruster fault changes Z:

* ``stuck_off`` — thruster i delivers nothing: ``Z_f = Z_{−i}`` (the zonotope of the other thrusters);
* ``weakened`` by f — it delivers f·μ_i, μ_i ∈ [min_i, max_i]: ``Z_f = Z_{−i} + f·[min_i, max_i]·g_i``;
* ``stuck_on`` at f — it delivers f·m_i whatever is allocated (m_i its larger-magnitude limit, as the plant's
  thruster stage): ``Z_f = Z_{−i} + f·m_i·g_i`` (a shifted zonotope).

Every facet normal of ``Z_f`` is the normal of d − 1 of Z's generators (the generator directions of ``Z_f`` are
Z's, or Z's without g_i), so ``Z_f = {w : H_i w ≤ h_{Z_f}(H_i)}`` exactly, with ``H_i`` the facet normals of Z
and of ``Z_{−i}`` (with ``Z_{−i}``'s affine-hull rows if losing thruster i leaves some wrench unproducible) and
``h`` the support function, which is linear in f: ``h_{Z_f} = h_{Z_{−i}} + f·h_i``. The α under a fault is then
``min_{k, rows} (h_{Z_{−i}} + f·h_i − H_i u_k) / s_k`` with the tightening coefficients ``s_k = |H_i K(q_k)| D̄``
computed once per thruster (:class:`RobotFaults`), so a run's match costs microseconds.

``ratio = α(U_fault) / α(U)`` over the knots from the fault's start on (the part of the plan flown with it) says
what share of its disturbance rejection the robot keeps. :class:`FaultAlphas` holds both robots' geometry (built
once per campaign from the plan and the mapping) and :meth:`FaultAlphas.match` picks, for the space robot's
sampled fault (kind, thruster ⌊u·m_sp⌋, factor, onset), the underwater thruster whose ratio is closest to the
space robot's (ties split by u); for a weakened fault whose best thruster misses it by more than
:data:`MATCH_TOL`, the underwater factor is solved too (α is non-decreasing and piecewise linear in f: the
smallest f reaching the target has a closed form), preferring the factor closest to the sampled one.

The space plan's inputs are world-frame forces and torques on its axes (the linear planning model M_spL); the
robot's thrusters are body-fixed, so the plan's force is rotated into the body, ``F_B = R(q_k)ᵀ F_W`` (exact for
a planar robot; for a 3-D plan the planner's torque is taken as the body torque, its small-angle model), and D̄
counts on the plan's axes only. The underwater plan is the time scaling's: body wrenches at the mapped knots,
all six axes (it must also hold its restoring wrench), with the platform's whole D̄.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.geometry import input_polytope
from spaceval.geometry.input_set import thruster_zonotope
from spaceval.geometry.polytope import box_to_hrep
from spaceval.geometry.tightening import alpha_max, disturbance_map, tightening_coefficients
from spaceval.geometry.zonotope import Zonotope
from spaceval.models.quaternion import quat_from_euler
from spaceval.platforms.loader import Platform

#: a weakened fault whose best underwater thruster (at the sampled factor) misses the space robot's α ratio by
#: more than this (absolute, in units of the healthy α) gets its underwater factor solved as well
MATCH_TOL = 0.01
FAULT_KINDS = ("stuck_off", "weakened", "stuck_on")


def stuck_value(lo: float, hi: float) -> float:
    """The force a stuck-on thruster delivers per unit factor: its larger-magnitude limit (the plant's rule)."""
    return hi if abs(hi) >= abs(lo) else lo


def window_start(onset: float, knots: int) -> int:
    """The first input knot (of ``knots``) that a fault starting at fraction ``onset`` of the mission acts on:
    the input applied over [t_k, t_{k+1}) is flown with the fault when t_{k+1} > t_onset."""
    return min(max(int(math.floor(onset * knots)), 0), knots - 1)


@dataclass(frozen=True)
class FaultMatch:
    """What a run's fault was matched to: the thruster on each robot, the underwater factor, and the α under the
    fault over the healthy α on each robot (``*_ratio``; from the fault's start on)."""

    method: str
    space_thruster: int
    underwater_thruster: int
    underwater_factor: float
    space_ratio: float
    underwater_ratio: float

    def row(self) -> dict[str, Any]:
        return {"fault_match": self.method, "fault_sp_thruster": self.space_thruster,
                "fault_uw_thruster": self.underwater_thruster, "fault_uw_factor": self.underwater_factor,
                "fault_sp_alpha_ratio": self.space_ratio, "fault_uw_alpha_ratio": self.underwater_ratio}


class RobotFaults:
    """One robot's plan against its input set with each thruster faulted (see the module docstring).

    ``u`` (N, 6) body wrenches [N, N·m] applied from knot k; ``K`` (N, 6, 6) the disturbance map at the knots'
    attitudes; ``D_bar`` (6,) the disturbance half-widths counted (0 on axes the plan does not use)."""

    def __init__(self, platform: Platform, u: np.ndarray, K: np.ndarray, D_bar: np.ndarray) -> None:
        self.platform = platform
        self.u = np.asarray(u, float)
        self.K = np.asarray(K, float)
        self.D_bar = np.asarray(D_bar, float)
        if not np.any(self.D_bar > 0):
            raise SpacevalError(f"platform '{platform.name}': D̄ is zero on every axis the plan uses, so α is "
                                "unbounded and a fault cannot be matched by it", where="fault_match")
        self.knots = int(self.u.shape[0])
        self.H, self.b = input_polytope(platform)
        self._healthy: dict[int, float] = {}
        self._rows = [self._thruster_rows(i) for i in range(platform.thrusters.count)]

    def _thruster_rows(self, i: int) -> dict[str, np.ndarray]:
        p = self.platform
        axes = list(p.wrench_axes)
        thr = p.thrusters
        lo, hi = np.array(thr.min, float), np.array(thr.max, float)
        G = p.G[axes]
        full, _ = thruster_zonotope(p)
        lo_i, hi_i = lo.copy(), hi.copy()
        lo_i[i] = hi_i[i] = 0.0
        without = Zonotope.from_box_image(G, lo_i, hi_i)
        Hz = np.vstack([full.H[: full.n_facets], without.hrep.H])  # facets of Z, of Z_{−i} and its affine hull
        b0z = np.asarray(without.support(Hz), float)
        hg = Hz @ G[:, i]
        Hb, bb = box_to_hrep(*p.U)
        H = np.zeros((Hz.shape[0], 6))
        H[:, axes] = Hz
        H = np.vstack([Hb, H])
        zeros = np.zeros(Hb.shape[0])
        return {"H": H, "s": tightening_coefficients(H, self.K, self.D_bar), "Hu": self.u @ H.T,
                "b0": np.concatenate([bb, b0z]),
                "weakened": np.concatenate([zeros, np.maximum(hg * lo[i], hg * hi[i])]),
                "stuck_on": np.concatenate([zeros, hg * stuck_value(float(lo[i]), float(hi[i]))])}

    def healthy(self, k0: int = 0) -> float:
        """α of the plan from knot ``k0`` on with every thruster working (:func:`alpha_max` over the time scaling's
        input set ``input_polytope``)."""
        hit = self._healthy.get(k0)
        if hit is None:
            hit = self._healthy[k0] = alpha_max(self.u[k0:], self.H, self.b, self.K[k0:], self.D_bar)
        return hit

    def alpha(self, thruster: int, kind: str, factor: float, k0: int = 0) -> float:
        """α of the plan from knot ``k0`` on with thruster ``thruster`` faulted (``kind``, ``factor``), by
        :func:`alpha_max`'s rule (a negative value: the plan's inputs leave the faulted set)."""
        r = self._rows[thruster]
        b = r["b0"] if kind == "stuck_off" else r["b0"] + float(factor) * r[_b1(kind)]
        slack = b[None, :] - r["Hu"][k0:]
        s = r["s"][k0:]
        tol = 1e-12 * max(1.0, float(np.abs(b).max()))
        pos = s > tol
        vals = np.full(slack.shape, np.inf)
        vals[pos] = slack[pos] / s[pos]
        vals[(~pos) & (slack < -tol)] = -np.inf
        return float(vals.min())

    def ratio(self, thruster: int, kind: str, factor: float, k0: int = 0) -> float:
        """α under the fault over the healthy α, from knot ``k0`` on."""
        return self.alpha(thruster, kind, factor, k0) / self.healthy(k0)

    def weakened_factor(self, thruster: int, target_ratio: float, k0: int = 0) -> float:
        """The smallest factor f ∈ [0, 1] whose weakened fault keeps ``target_ratio`` of the healthy α (0 if even
        f = 0 keeps more, 1 if even f = 1 keeps less): α(f) = min_rows (c + f·d) with d ≥ 0, so
        f* = max over the rows with c < A of (A − c) / d."""
        A = target_ratio * self.healthy(k0)
        if self.alpha(thruster, "weakened", 0.0, k0) >= A:
            return 0.0
        if self.alpha(thruster, "weakened", 1.0, k0) <= A:
            return 1.0
        r = self._rows[thruster]
        s = r["s"][k0:]
        pos = s > 1e-12 * max(1.0, float(np.abs(r["b0"] + r["weakened"]).max()))
        c = (r["b0"][None, :] - r["Hu"][k0:])[pos] / s[pos]
        d = np.broadcast_to(r["weakened"][None, :], s.shape)[pos] / s[pos]
        need = (c < A) & (d > 0)
        return float(min(1.0, max(0.0, float(np.max((A - c[need]) / d[need])) if need.any() else 0.0)))


def _b1(kind: str) -> str:
    if kind not in ("weakened", "stuck_on"):
        raise ValueError(f"unknown fault kind {kind!r}")
    return kind


def _pick(gaps: np.ndarray, u: float, then: np.ndarray | None = None) -> int:
    """The index with the smallest gap (within 1e-9), then the smallest ``then`` among those (within 1e-9); the
    ties left are split by the run's uniform draw ``u`` (as the ``authority`` match does)."""
    ties = np.flatnonzero(gaps <= gaps.min() + 1e-9)
    if then is not None:
        ties = ties[then[ties] <= then[ties].min() + 1e-9]
    return int(ties[min(int(u * ties.size), ties.size - 1)])


class FaultAlphas:
    """Both robots' :class:`RobotFaults` for a campaign's plan (:meth:`of`), and the per-run match."""

    def __init__(self, underwater: RobotFaults, space: RobotFaults) -> None:
        self.underwater = underwater
        self.space = space

    @classmethod
    def of(cls, prepared: Any, underwater: Platform, space: Platform) -> FaultAlphas:
        """From a :class:`~spaceval.validation.pipeline.Prepared` (the plan and its mapping): the underwater
        robot's mapped wrenches and attitudes (the time scaling's), the space robot's plan inputs rotated into its
        body at the plan's attitudes."""
        sc = prepared.mapping.scaling
        n = sc.inputs.shape[0]
        K_uw = np.array([disturbance_map(q) for q in sc.states[:n, 3:7]])
        uw = RobotFaults(underwater, sc.inputs, K_uw, underwater.D_bar)
        res = prepared.plan
        n_sp = res.U.shape[0] - 1  # the last row is zero (no input after the last knot)
        quats = np.asarray(quat_from_euler(res.pose()[:n_sp, 3:6]), float).reshape(n_sp, 4)
        K_sp = np.array([disturbance_map(q) for q in quats])
        axes = list(res.axes)
        u_world = np.zeros((n_sp, 6))
        u_world[:, axes] = res.U[:n_sp]
        u_body = np.einsum("kij,kj->ki", K_sp, u_world)
        D = np.zeros(6)
        D[axes] = space.D_bar[axes]
        return cls(uw, RobotFaults(space, u_body, K_sp, D))

    def match(self, method: str, kind: str, thruster_u: float, factor: float, onset: float,
              underwater_index: int) -> FaultMatch:
        """The match of a sampled fault (``kind``, the uniform draw ``thruster_u`` that picks the space thruster,
        ``factor``, ``onset`` as a fraction of the mission). ``method``: ``alpha`` chooses the underwater fault
        here; ``index`` / ``authority`` give their own underwater thruster (``underwater_index``) and get both
        ratios recorded."""
        m_sp, m_uw = self.space.platform.thrusters.count, self.underwater.platform.thrusters.count
        j_sp = min(int(thruster_u * m_sp), m_sp - 1)
        k_sp, k_uw = window_start(onset, self.space.knots), window_start(onset, self.underwater.knots)
        target = self.space.ratio(j_sp, kind, factor, k_sp)
        j, f = underwater_index, float(factor)
        if method == "alpha":
            ratios = np.array([self.underwater.ratio(i, kind, factor, k_uw) for i in range(m_uw)])
            gaps = np.abs(ratios - target)
            j = _pick(gaps, thruster_u)
            if kind == "weakened" and gaps[j] > MATCH_TOL and math.isfinite(target):
                fs = np.array([self.underwater.weakened_factor(i, target, k_uw) for i in range(m_uw)])
                solved = np.abs(np.array([self.underwater.ratio(i, kind, fs[i], k_uw) for i in range(m_uw)]) - target)
                j = _pick(solved, thruster_u, then=np.abs(fs - factor))  # the closest ratio, then the least change
                f = float(fs[j])
        return FaultMatch(method, j_sp, int(j), f, float(target), float(self.underwater.ratio(j, kind, f, k_uw)))
