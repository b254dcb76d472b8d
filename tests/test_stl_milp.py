"""The STL → MILP encoding: exact ρ at the optimum, no better plan cut off, hand-computed optima."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from spaceval.mission import parse_mission
from spaceval.models.linear import LinearPlanningModel
from spaceval.planning import plan
from spaceval.planning.planner import build_problem, resolve_options
from spaceval.platforms.loader import load_platform
from spaceval.spec.formula import (
    Always,
    And,
    Eventually,
    Implies,
    InRegion,
    Interval,
    Linear,
    Not,
    Or,
    Until,
)
from spaceval.spec.robustness import Signal, robustness

M_ATMOS = 16.8  # kg
U_BAR, D_BAR = 1.42, 0.64  # N, box U and D of the space platforms (paper §VII-A)


def line_mission(length: float = 1.0, horizon: int = 10, dt: float = 1.0, formula: str = "G[0,10] in(W)",
                 extra: str = "", rest: bool = True) -> str:
    """1-D double integrator (x only; y and yaw unused) from X0 at 0 to Xf at ``length``."""
    return f"""
name: line
dimensions: [x, y, yaw]
horizon: {horizon}
dt: {dt}
regions:
  X0: {{dims: [x], center: [0.0], widths: [0.5]}}
  Xf: {{dims: [x], center: [{length}], widths: [0.5]}}
  W:  {{dims: [x], center: [0.5], widths: [3.0]}}
{extra}
formula: {formula}
initial: X0
final: Xf
workspace: {{x: [-2, 3], y: [-1, 1]}}
platforms: {{space: atmos, underwater: bluerov2_heavy}}
planner: {{input_set: box, mode: lexicographic, rest_at_start: {str(rest).lower()}, rest_at_end: {str(rest).lower()}}}
"""


def test_alpha_and_rho_known_by_hand():
    """Rest-to-rest over L in N Euler steps needs a peak force a = L m / (Δt² (N/2)²) (bang-bang);
    ρ is capped by the 0.25 m half-width of X0 and Xf; α* = (Ū − a) / D̄."""
    m = parse_mission(line_mission())
    r = plan(m)
    a = 1.0 * M_ATMOS / (1.0**2 * 5**2)
    assert r.rho == pytest.approx(0.25, abs=1e-6)
    assert r.alpha == pytest.approx((U_BAR - a) / D_BAR, abs=1e-5)
    assert abs(r.rho - r.rho_milp) <= 1e-6


def test_weighted_mode_same_rho_and_exact():
    m = parse_mission(line_mission())
    r = plan(m, mode="weighted")
    assert r.rho == pytest.approx(0.25, abs=1e-6)
    assert abs(r.rho - r.rho_milp) <= 1e-6
    a = M_ATMOS / 25
    assert r.alpha <= (U_BAR - a) / D_BAR + 1e-6  # never above the lexicographic optimum


def test_region_half_width_caps_rho():
    m = parse_mission(line_mission(formula="F[4,6] in(Y)", extra="  Y: {dims: [x], center: [0.5], widths: [0.3]}"))
    r = plan(m)
    assert r.rho == pytest.approx(0.15, abs=1e-6)


def test_unreachable_region_is_diagnosed():
    m = parse_mission(line_mission(formula="F[1,2] in(Far)", extra="  Far: {dims: [x], center: [2.8], widths: [0.2]}"))
    r = plan(m)
    assert r.rho < 0 and abs(r.rho - r.rho_milp) <= 1e-6
    assert r.diagnosis is not None and "unsatisfiable even with α = 0" in r.diagnosis


def test_initial_region_outside_workspace():
    from spaceval.errors import SpacevalError

    text = line_mission().replace("X0: {dims: [x], center: [0.0]", "X0: {dims: [x], center: [-5.0]")
    with pytest.raises(SpacevalError, match="initial region X0 lies outside the workspace"):
        plan(parse_mission(text))


# --- random formulas --------------------------------------------------------------------------------------

RANDOM_BASE = """
name: rnd
dimensions: [x, y, yaw]
horizon: 5
dt: 1
regions:
  R0: {center: [0.0, 0.0], widths: [1.0, 0.8], dims: [x, y]}
  R1: {center: [0.6, 0.3], widths: [0.6, 0.6], dims: [x, y]}
  R2: {center: [-0.5, -0.2], widths: [0.5, 1.0], dims: [x, y]}
  R3: {center: [0.2, -0.5], widths: [0.4, 0.4], dims: [x, y]}
formula: in(R0)
workspace: {x: [-1.5, 1.5], y: [-1.2, 1.2]}
platforms: {space: atmos, underwater: bluerov2_heavy}
planner: {input_set: box, mode: weighted, c2: 0.0, rest_at_start: false, rest_at_end: false, time_limit: 30}
"""


def random_formula(rng: np.random.Generator, depth: int):
    """A random formula with F/G/∧/∨/U/¬/→ nested, windows of 0–3 s."""
    if depth == 0 or rng.random() < 0.2:
        if rng.random() < 0.8:
            return InRegion(f"R{rng.integers(4)}")
        return Linear.make({"x": float(rng.normal()), "y": float(rng.normal())}, float(rng.normal() * 0.3))
    a = int(rng.integers(0, 3))
    iv = Interval(float(a), float(a + rng.integers(0, 3)))
    op = rng.integers(7)
    sub = lambda: random_formula(rng, depth - 1)  # noqa: E731
    if op == 0:
        return Eventually(iv, sub())
    if op == 1:
        return Always(iv, sub())
    if op == 2:
        return And((sub(), sub()))
    if op == 3:
        return Or((sub(), sub()))
    if op == 4:
        return Until(sub(), iv, sub())
    if op == 5:
        return Not(sub())
    return Implies(sub(), sub())


def random_trajectories(m, rng: np.random.Generator, n: int) -> list[Signal]:
    """Feasible hand-made trajectories: random box-bounded inputs from random starts inside the workspace."""
    lin = LinearPlanningModel(load_platform("atmos").rigid_body, m.dt, planar=True)
    N = m.n_knots - 1
    out = []
    while len(out) < n:
        x0 = np.zeros(6)
        x0[:2] = rng.uniform([-1.4, -1.1], [1.4, 1.1])
        x0[3:5] = rng.uniform(-0.05, 0.05, 2)
        U = np.zeros((N, 3))
        U[:, :2] = rng.uniform(-U_BAR, U_BAR, (N, 2))
        X = lin.rollout(x0, U)
        if np.all(np.abs(X[:, 0]) <= 1.5) and np.all(np.abs(X[:, 1]) <= 1.2):
            t = np.arange(N + 1) * m.dt
            vals = {d: np.zeros(N + 1) for d in ("z", "roll", "pitch", "vz", "wx", "wy", "wz", "yaw")}
            vals.update(x=X[:, 0], y=X[:, 1], vx=X[:, 3], vy=X[:, 4])
            out.append(Signal(t, vals))
    return out


@pytest.mark.parametrize("seed", range(12))
def test_random_formulas_exact_and_not_cut_off(seed):
    rng = np.random.default_rng(seed)
    base = parse_mission(RANDOM_BASE)
    phi = random_formula(rng, 3)
    m = dataclasses.replace(base, formula=phi)
    r = plan(m, diagnose=False)
    exact = float(robustness(m.spec, r.signal(), m.regions)[0])
    assert r.status == "optimal"
    assert math.isclose(exact, r.rho_milp, abs_tol=1e-6), (str(phi), exact, r.rho_milp)
    for sig in random_trajectories(m, rng, 6):
        assert r.rho_milp >= float(robustness(m.spec, sig, m.regions)[0]) - 1e-6, str(phi)


def test_stl_never_constrains_the_trajectory():
    """The lower-bound encoding adds no constraint on x: the MILP stays feasible for every formula."""
    base = parse_mission(RANDOM_BASE)
    m = dataclasses.replace(base, formula=And((InRegion("R1"), Not(InRegion("R1")))))
    r = plan(m, diagnose=False)
    assert r.rho <= 0 and math.isclose(r.rho, r.rho_milp, abs_tol=1e-6)


WRAP = """
name: wrap
dimensions: [x, y, yaw]
horizon: 12
dt: 1
regions:
  X0: {center: [0.0, 0.0, 3.0], widths: [0.5, 0.5, 0.4]}
  T:  {center: [0.0, 0.0, -2.9], widths: [0.5, 0.5, 0.3]}
  Q:  {center: [0.0, 0.0, 1.5], widths: [0.5, 0.5, 0.3]}
formula: F[4,6] in(T) & F[10,12] in(Q)
initial: X0
workspace: {x: [-1, 1], y: [-1, 1]}
platforms: {space: atmos, underwater: bluerov2_heavy}
planner: {input_set: box, mode: lexicographic, rate_limit: 0.4}
"""


def test_yaw_wraps_across_pi():
    """T at yaw −2.9 is 0.38 rad from X0's 3.0 across ±π; Q needs the long way back: exact on the circle."""
    m = parse_mission(WRAP)
    r = plan(m)
    assert math.isclose(r.rho, r.rho_milp, abs_tol=1e-6)
    assert r.rho == pytest.approx(0.15, abs=1e-6)  # capped by T's and Q's yaw half-width
    prob = build_problem(m, resolve_options(m))
    assert prob.stats.wrap_integers > 0


def test_big_m_derived_from_bounds():
    """Every disjunction's M is max hi − lo of its children: bounded by the workspace diameter."""
    m = dataclasses.replace(parse_mission(RANDOM_BASE), formula=Or((InRegion("R1"), Not(InRegion("R2")))))
    prob = build_problem(m, resolve_options(m))
    assert 0 < prob.stats.max_big_m <= 3.0 + 2.4
    assert prob.stats.binaries == 2 + 4  # Or of two + the negated region's four faces
