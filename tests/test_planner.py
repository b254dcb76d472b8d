"""The planner on the paper's planar mission, certification (and its rejection of corrupted plans), CLI."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest

from spaceval.cli import main
from spaceval.mission import load_mission, parse_mission
from spaceval.planning import certify, plan, read_plan, write_plan
from spaceval.planning.solvers import solver_available
from spaceval.report.writer import save_plan_figure
from spaceval.spec.formula import POSE_DIMS as POSE

ROOT = Path(__file__).resolve().parents[1]
PLANAR = ROOT / "missions" / "planar.yaml"

SMALL = """
name: small
dimensions: [x, y, yaw]
horizon: 10
dt: 1
regions:
  X0: {dims: [x, y, yaw], center: [0.0, 0.0, 0.0], widths: [0.5, 0.5, 0.5]}
  Xf: {dims: [x, y, yaw], center: [1.0, 0.5, 0.6], widths: [0.5, 0.5, 0.5]}
formula: F[3,6] (x >= 0.3)
initial: X0
final: Xf
workspace: {x: [-1, 2], y: [-1, 1.5]}
platforms: {space: atmos, underwater: bluerov2_heavy}
planner: {mode: lexicographic, input_set: envelope}
"""


@pytest.fixture(scope="module")
def planar():
    m = load_mission(PLANAR)
    r = plan(m, mode="lexicographic")
    return m, r


@pytest.fixture(scope="module")
def small():
    m = parse_mission(SMALL)
    return m, plan(m)


def test_planar_mission_plans_and_certifies(planar):
    m, r = planar
    rep = certify(r, m)
    print(f"\nplanar (envelope, lexicographic): alpha* = {r.alpha:.4f}, rho = {r.rho:.6f}, "
          f"{r.solve_time_s:.2f} s, nonlinear δ = {rep.check('nonlinear').value:.4f}")
    assert r.rho == pytest.approx(0.25, abs=1e-6)  # capped by X0/Xf half-width
    assert 1.0 < r.alpha < 2.0
    assert rep.certified, rep.as_dict()


def test_certify_rejects_corrupted_plans(small):
    m, r = small
    assert certify(r, m, nonlinear=False).certified
    bad_state = dataclasses.replace(r, X=r.X.copy())
    bad_state.X[4, 0] += 1e-3
    rep = certify(bad_state, m, nonlinear=False)
    assert not rep.check("dynamics").passed and not rep.certified

    bad_input = dataclasses.replace(r, U=r.U.copy())
    k = 2
    bad_input.U[k, 0] = r.b.max() - r.alpha * r.s.min() * 0.5  # beyond the tightened set
    rep = certify(bad_input, m, nonlinear=False)
    assert not rep.check("inputs").passed

    bad_rho = dataclasses.replace(r, rho=r.rho + 0.01)
    assert not certify(bad_rho, m, nonlinear=False).check("robustness").passed
    bad_rho_milp = dataclasses.replace(r, rho_milp=r.rho + 0.01)
    assert not certify(bad_rho_milp, m, nonlinear=False).certified


def test_nonlinear_check_small(small):
    m, r = small
    rep = certify(r, m)
    nl = rep.check("nonlinear")
    assert nl.passed, nl.detail
    assert nl.data["input_violation"] <= 1e-6
    # a plan whose α is overstated cannot be tracked inside the tighter set: the input check fails
    over = dataclasses.replace(r, alpha=r.alpha + 0.5)
    assert not certify(over, m, nonlinear=False).check("inputs").passed


def test_plan_files_roundtrip(small, tmp_path):
    m, r = small
    rep = certify(r, m, nonlinear=False)
    paths = write_plan(r, tmp_path, m, rep.as_dict(), figure=lambda p: save_plan_figure(r, m, p))
    assert {p.name for p in paths.values()} >= {"plan.csv", "plan.npz", "summary.json", "plan.png"}
    header = paths["csv"].read_text().splitlines()[0].split(",")
    assert header == ["t", "x", "y", "z", "roll", "pitch", "yaw", "vx", "vy", "vz", "wx", "wy", "wz",
                      "Fx", "Fy", "Fz", "tx", "ty", "tz"]
    data = np.loadtxt(paths["csv"], delimiter=",", skiprows=1)
    assert np.all(data[-1, 13:] == 0) and np.all(data[:, 3] == 0)
    back = read_plan(tmp_path)
    assert np.array_equal(back.X, r.X) and back.alpha == r.alpha and back.rho == r.rho
    assert certify(back, m, nonlinear=False).certified
    summary = json.loads(paths["summary"].read_text())
    for key in ("alpha", "rho", "t_f", "status", "mip_gap", "solve_time_s", "certified", "certification", "nodes",
                "solver", "mission", "objective"):
        assert key in summary


def test_cli_plan(tmp_path, capsys):
    rc = main(["plan", str(PLANAR), "-o", str(tmp_path), "--json", "--no-nonlinear", "--mode", "weighted",
               "--input-set", "box"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rho"] == pytest.approx(0.25, abs=1e-6) and out["certified"] is True
    assert (tmp_path / "plan.png").exists()


def test_cli_errors(tmp_path, capsys):
    assert main(["plan", str(tmp_path / "missing.yaml"), "-o", str(tmp_path)]) == 2
    assert "error" in capsys.readouterr().err
    if solver_available("scip") is not None:
        assert main(["plan", str(PLANAR), "-o", str(tmp_path), "--solver", "scip", "--quiet"]) == 2
        assert "not installed" in capsys.readouterr().err


@pytest.mark.skipif(solver_available("scip") is not None, reason="pyscipopt not installed (extra 'scip')")
def test_scip_solves_the_same_model_to_the_same_optimum(small):
    """The same MILP handed to SCIP: equal ρ*, α* and fuel (all proven optimal), certified."""
    m, r_highs = small
    r_scip = plan(m, solver="scip")
    assert r_scip.solver == "scip" and r_scip.status == "optimal"
    assert r_scip.rho == pytest.approx(r_highs.rho, abs=1e-6)
    assert r_scip.alpha == pytest.approx(r_highs.alpha, abs=1e-5)
    assert r_scip.fuel == pytest.approx(r_highs.fuel, rel=0.02)  # the fuel stage stops at a 1 % gap
    assert certify(r_scip, m, nonlinear=False).certified


def test_lexicographic_plan_is_reproducible(small):
    """The same mission planned twice gives the same plan (the fuel stage stops by nodes, not by time)."""
    m, r1 = small
    r2 = plan(m)
    assert np.array_equal(r1.X, r2.X) and np.array_equal(r1.U, r2.U)
    assert [s.name for s in r2.stages] == ["max rho", "max alpha", "min fuel (choices fixed)", "min fuel"]


def test_planar_plan_satisfies_the_mission_between_knots(planar):
    """With sound_between_knots (default) the straight-line plan keeps ρ* on a 10 ms grid, not only at knots."""
    m, r = planar
    rep = certify(r, m, nonlinear=False)
    chk = rep.check("between knots")
    assert chk.passed and chk.value >= r.rho - 1e-9  # lexicographic stages keep ρ* − 1e-7: compare to r.rho


def _shortest_turn(intervals: list[list[tuple[float, float]]], lo: float = -4 * np.pi, hi: float = 4 * np.pi,
                   step: float = 1e-4) -> float:
    """The least total |Δψ| of a yaw path that visits, in order, one of the angle intervals of each entry (each
    interval taken with every 2π shift): dynamic programming on a grid (a distance transform per visit)."""
    y = np.arange(lo, hi + step / 2, step)
    cost = np.zeros_like(y)
    for options in intervals:
        inside = np.zeros(y.size, bool)
        for a, b in options:
            for k in range(-3, 4):
                inside |= (y >= a + 2 * np.pi * k - 1e-12) & (y <= b + 2 * np.pi * k + 1e-12)
        # cost of reaching ψ: min over ψ' of cost(ψ') + |ψ − ψ'| (from below and from above), then only inside
        below = np.minimum.accumulate(cost - y) + y
        above = np.minimum.accumulate((cost + y)[::-1])[::-1] - y
        cost = np.where(inside, np.minimum(below, above), np.inf)
    return float(cost.min())


def test_planar_plan_turns_no_more_than_its_regions_need(planar):
    """The plan's total yaw rotation ∫|ψ̇|dt is at most the shortest turn through its regions + 0.1 rad.

    The regions' yaw intervals shrunk by the plan's ρ (the plan keeps margin ρ in every region it uses), visited in
    the plan's order (X0, A and B in either order, the C region it inspects, Xf), each on the circle: a lower
    bound on the turning of any plan with this robustness and this choice. Without the mission's
    `rotation_weight` the fuel stage took one monotone turn 0 → −2π (6.0 rad) where 5.43 rad suffice."""
    m, r = planar
    pose = r.pose()
    total = float(np.sum(np.abs(np.diff(pose[:, 5]))))  # yaw is linear between knots: exact

    def yaw_interval(name: str) -> tuple[float, float]:
        reg = m.regions[name]
        i = reg.dims.index("yaw")
        half = reg.widths[i] / 2 - (r.rho - 1e-6)
        return (reg.center[i] - half, reg.center[i] + half)

    def holds(name: str, t0: float, t1: float) -> bool:
        reg = m.regions[name]
        k = (r.t >= t0 - 1e-9) & (r.t <= t1 + 1e-9)
        return all(np.all(np.abs(pose[k, POSE.index(d)] - c) <= w / 2 + 1e-9)
                   for d, c, w in zip(reg.dims, reg.center, reg.widths, strict=True) if d != "yaw")

    c = [name for name in ("C1", "C2") if holds(name, 50.0, 55.0)]
    assert c, "the plan inspects neither C1 nor C2 over [50, 55] s"
    bound = min(_shortest_turn([[yaw_interval(v)] for v in ("X0", *order, c[0], "Xf")])
                for order in (("A", "B"), ("B", "A")))
    print(f"\nplanar yaw: total rotation {total:.4f} rad, shortest through the regions {bound:.4f} rad")
    assert bound - 1e-3 <= total <= bound + 0.1
