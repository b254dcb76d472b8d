"""An infeasible mission names the part of its specification that makes it so (planning/explain.py).

Each explanation is checked against the full planner: what it calls a cause, relaxed in the mission file and
planned again, must be satisfiable (ρ > 0), and what it reports as the earliest deadline must be the earliest.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

import numpy as np
import pytest

from spaceval.cli import main
from spaceval.mission import load_mission, parse_mission
from spaceval.planning import plan
from spaceval.planning.explain import relax_window, temporal_nodes
from spaceval.spec import parse
from spaceval.spec.robustness import Signal, robustness

from .conftest import ROOT
from .test_stl_milp import line_mission

PLANAR = ROOT / "missions" / "planar.yaml"
FAST = {"fuel_node_limit": 0}  # the re-checks need ρ* only: skip the fuel branch-and-bound


def _planar_copy(tmp_path: Path, old: str, new: str, name: str) -> Path:
    text = PLANAR.read_text()
    assert old in text
    p = tmp_path / f"{name}.yaml"
    p.write_text(text.replace(old, new).replace("name: planar", f"name: {name}"))
    return p


@pytest.fixture(scope="module")
def early(tmp_path_factory) -> tuple[Path, Path, int, str, dict]:
    """The planar mission with B's window made too early (F[0,37] → F[0,3]), planned by the CLI."""
    d = tmp_path_factory.mktemp("early")
    mission = _planar_copy(d, "F[0,37] in(B)", "F[0,3] in(B)", "planar_early")
    out = d / "out"
    import contextlib
    import io

    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = main(["plan", str(mission), "-o", str(out), "--quiet", "--no-nonlinear"])
    return mission, out, code, err.getvalue(), json.loads((out / "summary.json").read_text())


def test_a_too_early_window_is_named_and_not_the_initial_region(early) -> None:
    _, _, code, err, summary = early
    assert code == 2
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    # a short block: the error line with the proof, then the explanation's indented lines
    assert lines[0].startswith("spaceval: error: mission 'planar_early': unsatisfiable even with α = 0")
    assert "(plan written to" in lines[0]
    assert 2 <= len(lines) <= 6 and all(line.startswith("  ") for line in lines[1:])
    assert "cause: the time window of F[0,3] in(B)" in err
    assert "in(X0)" not in err  # the old diagnosis named the best plan's critical part, in(X0) or in(C2)
    ex = summary["explanation"]
    targets = [c["target"] for c in ex["causes"]]
    assert "F[0,3] in(B)" in targets and "in(X0)" not in targets
    # the other windows (A, C1/C2, Xf) are not causes: relaxing any of them alone leaves ρ < 0
    others = [r for r in ex["tried"] if r["kind"] == "window" and r["target"] != "F[0,3] in(B)"]
    assert others and all(r["satisfiable"] is False for r in others)
    assert ex["solves"] <= 40


def test_the_relaxed_window_and_the_deadline_hint_are_right_by_the_planner(early, tmp_path: Path) -> None:
    mission, _, _, _, summary = early
    cause = next(c for c in summary["explanation"]["causes"] if c["target"] == "F[0,3] in(B)")
    assert cause["relaxed"] == "F[0,75] in(B)"
    # the relaxed mission really is satisfiable, with the max ρ the explanation reported
    relaxed = load_mission(_planar_copy(tmp_path, "F[0,37] in(B)", cause["relaxed"], "relaxed"))
    r = plan(relaxed, **FAST)
    assert r.rho > 0 and r.rho_milp == pytest.approx(cause["max_rho"], abs=1e-4)
    # the hint: the earliest knot deadline b' that works; b' works, one knot earlier does not
    hint = cause["hint"]
    assert hint.startswith("earliest deadline that works: F[0,")
    b_new = float(hint.split("F[0,")[1].split("]")[0])
    assert 3 < b_new < 37
    ok = plan(load_mission(_planar_copy(tmp_path, "F[0,37] in(B)", f"F[0,{b_new:g}] in(B)", "hint")), **FAST)
    assert ok.rho > 0
    too_early = plan(load_mission(_planar_copy(tmp_path, "F[0,37] in(B)", f"F[0,{b_new - 1.5:g}] in(B)",
                                               "hint_minus")), diagnose=False, **FAST)
    assert too_early.rho < 0


def test_two_conflicting_conjuncts_are_both_named(tmp_path: Path) -> None:
    """Always x ≤ 0.5 against reaching x ≥ 1 in [10, 15] s: dropping either conjunct is a fix, no window is."""
    task = "G[0,30] (x <= 0.5) & F[10,15] (x >= 1.0)"
    m = parse_mission(line_mission(length=0.25, horizon=30, formula=task))
    r = plan(m)
    assert r.rho < 0
    ex = r.extra["explanation"]
    causes = {c["target"]: c for c in ex["causes"]}
    assert set(causes) == {"G[0,30] (-x >= -0.5)", "F[10,15] (x >= 1)"}, r.diagnosis
    assert all(c["kind"] == "conjunct" for c in causes.values())
    assert "in(X0)" not in r.diagnosis
    # re-checked by the planner: each conjunct dropped, the mission is satisfiable
    for keep in ("G[0,30] (x <= 0.5)", "F[10,15] (x >= 1.0)"):
        r2 = plan(parse_mission(line_mission(length=0.25, horizon=30, formula=keep)), **FAST)
        assert r2.rho > 0, keep
    # and the window relaxation of F[10,15] was tried and found not to help
    tried = {t["target"]: t for t in ex["tried"] if t["kind"] == "window"}
    assert tried["F[10,15] (x >= 1)"]["satisfiable"] is False


def test_no_single_relaxation_is_said_so_and_pairs_are_named(tmp_path: Path) -> None:
    """Three places at the same instant, pairwise disjoint: no single window or conjunct is a fix, any pair is."""
    mid = "  Mid: {dims: [x], center: [0.0], widths: [0.2]}"
    task = "F[5,5] (x >= 0.6) & F[5,5] (x <= -0.6) & F[5,5] in(Mid)"
    m = parse_mission(line_mission(length=0.0, horizon=12, formula=task, extra=mid))
    r = plan(m)
    assert r.rho < 0
    assert "no single time window or conjunct, relaxed alone, makes ρ > 0 possible" in r.diagnosis
    ex = r.extra["explanation"]
    assert ex["causes"] == []
    assert len(ex["pairs"]) == 3  # any two of the three dropped
    assert "fails first at" in r.diagnosis  # the best plan's critical part is still given, as a fact
    r2 = plan(parse_mission(line_mission(length=0.0, horizon=12, formula="F[5,5] in(Mid)", extra=mid)), **FAST)
    assert r2.rho > 0


def test_window_relaxations_are_relaxations_under_any_polarity() -> None:
    """ρ of the specification with one window relaxed is ≥ ρ of the original on any signal (random signals),
    and the relaxation of a window under negation is the dual one."""
    phi = parse("F[2,4] (x >= 1) & !(F[1,3] (y >= 0.5)) & (G[3,5] (x <= 2) -> F[0,2] (y <= 0)) & "
                "!(G[6,8] (x >= 0))")
    from spaceval.planning.explain import replace_at

    nodes = temporal_nodes(phi)
    negs = {str(n): neg for _, n, neg in nodes}
    assert negs["F[1,3] (y >= 0.5)"] and negs["G[3,5] (-x >= -2)"] and negs["G[6,8] (x >= 0)"]
    assert not negs["F[2,4] (x >= 1)"] and not negs["F[0,2] (-y >= 0)"]
    rng = random.Random(0)
    t = np.arange(0, 10.01, 0.5)
    relaxed = []
    for path, node, neg in nodes:
        out = relax_window(node, neg, 10.0)
        assert out is not None
        relaxed.append(replace_at(phi, path, out[0]))
    for _ in range(200):
        sig = Signal(t, {"x": np.array([rng.uniform(-1, 3) for _ in t]), "y": np.array([rng.uniform(-1, 1) for _ in t])})
        base = float(robustness(phi, sig, {})[0])
        for psi in relaxed:
            assert float(robustness(psi, sig, {})[0]) >= base - 1e-12
    # F under negation behaves as G: relaxed to the same duration at any time, with the dual operators
    (path, node, neg), = [(p, n, g) for p, n, g in nodes if str(n) == "F[1,3] (y >= 0.5)"]
    assert str(relax_window(node, neg, 10.0)[0]) == "G[0,8] F[0,2] (y >= 0.5)"
    # a window that is already the whole horizon has nothing to relax
    assert relax_window(parse("G[0,10] (x >= 0)"), False, 10.0) is None
