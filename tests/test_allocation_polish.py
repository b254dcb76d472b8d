"""The saturation polish's backtracking line search (:meth:`ThrusterAllocator._backtrack`) is the scalar loop it
replaced, bit for bit.

Oracle: the scalar Armijo loop as it was (below), run on the same saturated commands: the achievable wrench of the
saturation LP lies on the boundary of the thrusters' reach, where the dual Newton method backtracks most (the
polish of a saturated campaign run took ≈ 25 evaluations per iteration there).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from spaceval.control.allocation import ThrusterAllocator
from spaceval.platforms import load_platform


def _t_of(al: ThrusterAllocator, lam: list[float]) -> list[float]:
    rows = al._ar_rows
    t = [rows[0][i] * lam[0] for i in range(al.m)]
    for k in range(1, al._r):
        lk = lam[k]
        t = [ti + a * lk for ti, a in zip(t, rows[k], strict=True)]
    return t


def _clip(al: ThrusterAllocator, t: list[float]) -> list[float]:
    return [lo if ti < lo else (hi if ti > hi else ti) for ti, lo, hi in zip(t, al._lo_f, al._hi_f, strict=True)]


def _dual_obj(al: ThrusterAllocator, lam: list[float], y: list[float]) -> float:
    t = _t_of(al, lam)
    s = 0.0
    for ti, mi in zip(t, _clip(al, t), strict=True):
        s += ti * mi - 0.5 * mi * mi
    return s - sum(lk * yk for lk, yk in zip(lam, y, strict=True))


def _scalar_min_norm(al: ThrusterAllocator, y: list[float], lam0: list[float], max_iter: int = 60):
    """:meth:`ThrusterAllocator._min_norm` as it was (generator sums, the scalar backtracking loop): the
    reference; only the allocator's cached Cholesky factors and their solve are shared."""
    lo, hi, rows = al._lo_f, al._hi_f, al._ar_rows
    lam = list(lam0)
    tol = al.tol * al.scale
    f = _dual_obj(al, lam, y)
    backtracked = 0
    for it in range(max_iter):
        t = _t_of(al, lam)
        mu = _clip(al, t)
        res = [yk - sum(a * b for a, b in zip(row, mu, strict=True)) for yk, row in zip(y, rows, strict=True)]
        if math.sqrt(sum(v * v for v in res)) <= tol:
            return mu, lam, it, True, backtracked
        free = [lo_i < ti < hi_i for ti, lo_i, hi_i in zip(t, lo, hi, strict=True)]
        mask = sum(1 << i for i, fr in enumerate(free) if fr)
        L = al._factor(mask, free)
        p = al._chol_solve(L, res) if L is not None else None
        if p is None or not all(math.isfinite(v) for v in p) or (
                math.sqrt(sum(v * v for v in p)) > 1e12 * (1 + math.sqrt(sum(v * v for v in lam)))):
            p = res
        g = sum(a * b for a, b in zip(res, p, strict=True))
        step = 1.0
        while True:
            lam_new = [lk + step * pk for lk, pk in zip(lam, p, strict=True)]
            f_new = _dual_obj(al, lam_new, y)
            if f_new <= f - 1e-4 * step * g or step < 1e-12:
                break
            step *= 0.5
        backtracked += step < 1.0
        if step < 1e-12:
            return mu, lam, it, False, backtracked
        lam, f = lam_new, f_new
    mu = _clip(al, _t_of(al, lam))
    res = [yk - sum(a * b for a, b in zip(row, mu, strict=True)) for yk, row in zip(y, rows, strict=True)]
    return mu, lam, max_iter, math.sqrt(sum(v * v for v in res)) <= tol, backtracked


#: achievable wrenches (range coordinates) whose polish backtracked in a saturated planar campaign run (ATMOS at
#: its box corner |F_x| = |F_y| = 1.42 N with the torque left there): 59 backtracking iterations without
#: converging, then 2, 1 and 19 iterations that converge
CAMPAIGN_CASES = [(-1.41999999993814, -1.419999999984363, 0.004020000011624572),
                  (-1.4199999953585938, -1.419999999080532, 0.004020000834131163),
                  (1.4199999999688804, 1.41999999999457, 0.004020000005482444),
                  (-1.4199999998108304, -1.4199999998917385, 0.004020000044614738),
                  (-1.419999999818338, 1.4199999955768023, 0.004020000690728928),
                  (1.419999999896691, 1.4199999999720854, -0.004020000019683612)]


def _check(al: ThrusterAllocator, y: list[float]) -> tuple[int, bool]:
    lam0 = (al.pinv_dual @ np.array(y)).tolist()
    ref = _scalar_min_norm(al, y, lam0)
    got = al._min_norm(y, lam0)
    assert got[0] == ref[0] and got[1] == ref[1] and got[2:4] == ref[2:4]  # forces, λ, iterations, converged
    return ref[4], ref[3]


def test_polish_at_the_box_corner_equals_the_scalar_loop():
    al = ThrusterAllocator.from_platform(load_platform("atmos"))
    rng = np.random.default_rng(5)
    backtracked, outcomes = 0, set()
    for y0 in CAMPAIGN_CASES:
        for k in range(8):  # the case and perturbations of it along the same corner
            y = list(y0) if k == 0 else [v * (1.0 + rng.normal(0.0, 1e-8)) for v in y0]
            n, ok = _check(al, y)
            backtracked += n
            outcomes.add(ok)
    assert backtracked > 100 and outcomes == {True, False}  # the backtracking exercised, both endings


@pytest.mark.parametrize("name", ["atmos", "bluerov2_heavy"])
def test_polish_of_saturated_commands_equals_the_scalar_loop(name):
    platform = load_platform(name)
    al = ThrusterAllocator.from_platform(platform)
    rng = np.random.default_rng(11)
    reach = np.abs(platform.G).sum(axis=1) * np.abs(platform.thrusters.max).max()
    for _ in range(100):
        w = rng.normal(0.0, 1.0, 6) * reach * rng.uniform(0.5, 3.0)  # mostly beyond the thrusters' reach
        mu_lp = al._saturate_lp(w[list(al.axes)])
        _check(al, (al.Ar @ mu_lp).tolist())
