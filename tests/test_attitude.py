"""Attitude predicates on SO(3) (spec.attitude), their MILP inner approximations (planning.attitude), the
Euler-box refusal, and the plan's rotation statistics.

Oracles: rotation matrices from ``quat_to_rotmat`` and ``arccos`` of dot products / traces (brute-force
geometry, independent of the atan2 formulas under test); HiGHS re-solving tiny encodings with the attitude
fixed.
"""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from spaceval.errors import SpacevalError
from spaceval.mission.loader import parse_mission
from spaceval.models.quaternion import quat_exp, quat_from_euler, quat_multiply, quat_to_rotmat
from spaceval.planning.attitude import lower_bound_terms, rotation_stats
from spaceval.planning.solvers import MilpModel, solve
from spaceval.planning.stl_milp import Aff, StlEncoder
from spaceval.spec import Signal, parse, robustness, to_text
from spaceval.spec.attitude import AttitudeNear, Pointing, attitude_rho, geodesic_angle
from spaceval.spec.formula import InRegion, Region
from spaceval.validation.metrics import deviation

RNG = np.random.default_rng(7)


def random_quats(n: int) -> np.ndarray:
    q = RNG.normal(size=(n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def singular_quats(n: int) -> np.ndarray:
    """Attitudes at the ZYX singularity (pitch ±π/2) with random roll and yaw: the old Euler boxes' failure."""
    rpy = np.column_stack([RNG.uniform(-np.pi, np.pi, n), RNG.choice([-np.pi / 2, np.pi / 2], n),
                           RNG.uniform(-np.pi, np.pi, n)])
    return np.asarray(quat_from_euler(rpy))


def quat_signal(q: np.ndarray, p: np.ndarray | None = None) -> Signal:
    n = q.shape[0]
    p = np.zeros((n, 3)) if p is None else p
    vals = {"qw": q[:, 0], "qx": q[:, 1], "qy": q[:, 2], "qz": q[:, 3], "x": p[:, 0], "y": p[:, 1], "z": p[:, 2]}
    return Signal(np.arange(n, dtype=float), vals)


def brute_angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.arccos(np.clip(np.dot(a, b) / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))


def unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


@pytest.mark.parametrize("make", [random_quats, singular_quats])
def test_pointing_and_near_match_brute_force_geometry(make) -> None:
    q = make(300)
    p = RNG.uniform(-2, 2, size=(300, 3))
    sig = quat_signal(q, p)
    axis = tuple(RNG.normal(size=3))
    d = tuple(RNG.normal(size=3))
    target = (0.3, -0.2, 0.5)
    q_ref = tuple(random_quats(1)[0])
    theta = 0.4
    r_dir = attitude_rho(Pointing.make(axis, d, theta), sig)
    r_at = attitude_rho(Pointing.make(axis, target, theta, at_point=True), sig)
    r_near = attitude_rho(AttitudeNear.make(q_ref, theta), sig)
    R_ref = quat_to_rotmat(np.asarray(q_ref) / np.linalg.norm(q_ref))
    for k in range(300):
        R = quat_to_rotmat(q[k])
        cam = R @ unit(axis)
        assert r_dir[k] == pytest.approx(theta - brute_angle(cam, unit(d)), abs=1e-7)
        assert r_at[k] == pytest.approx(theta - brute_angle(cam, np.asarray(target) - p[k]), abs=1e-7)
        geo = float(np.arccos(np.clip((np.trace(R_ref.T @ R) - 1) / 2, -1, 1)))
        assert r_near[k] == pytest.approx(theta - geo, abs=1e-6)


def test_robustness_is_continuous_through_the_old_euler_singularity() -> None:
    # pitch sweeps through +π/2 (camera straight down) while yaw and roll also turn: Euler readings jump there,
    # the predicates' robustness moves by no more than the attitude does
    s = np.linspace(0, 1, 2001)
    rpy = np.column_stack([0.7 * s, np.pi / 2 + 0.6 * (s - 0.5), 2.0 * s])
    q = np.asarray(quat_from_euler(rpy))
    sig = quat_signal(q)
    step = geodesic_angle(q[1:], q[:-1])
    for f in (Pointing.make((1, 0, 0), (0, 0, -1), 0.2), Pointing.make((0, 1, 0), (1, 0, 0), 0.2),
              AttitudeNear.make(quat_from_euler(np.array([0.0, np.pi / 2, 0.0])), 0.3)):
        r = attitude_rho(f, sig)
        assert np.all(np.abs(np.diff(r)) <= step + 1e-12)


@pytest.mark.parametrize("scale", [1e-3, 0.1, 1.0, 3.0])
def test_predicates_are_1_lipschitz_in_the_geodesic_angle(scale: float) -> None:
    q1 = np.vstack([random_quats(200), singular_quats(200)])
    q2 = quat_multiply(q1, quat_exp(RNG.normal(size=(400, 3)) * scale))
    eps = geodesic_angle(q1, q2)
    for f in (Pointing.make(tuple(RNG.normal(size=3)), tuple(RNG.normal(size=3)), 0.3),
              AttitudeNear.make(tuple(random_quats(1)[0]), 0.3)):
        d = np.abs(attitude_rho(f, quat_signal(q1)) - attitude_rho(f, quat_signal(q2)))
        assert np.all(d <= eps + 1e-9)


def test_delta_with_attitude_as_an_angle_below_rho_implies_satisfaction() -> None:
    # a plan (Euler knots through the top view) and executions perturbed in position and attitude: whenever the
    # deviation δ (positions L∞, attitude geodesic) is below the plan's ρ, the execution satisfies φ
    reg = Region("V", ("x", "y", "z"), (0.0, 0.0, 0.75), (0.5, 0.5, 0.5),
                 attitude=(Pointing.make((1, 0, 0), (0, 0, -1), np.pi / 16),))
    phi = parse("F[2,4] in(V)")
    t = np.arange(0, 6.01, 0.5)
    rpy = np.column_stack([np.zeros(t.size), np.clip(t / 3, 0, 1) * np.pi / 2, 0.3 * t])
    pos = np.column_stack([0.02 * t, np.zeros(t.size), np.full(t.size, 0.75)])
    plan = {"x": pos[:, 0], "y": pos[:, 1], "z": pos[:, 2], "roll": rpy[:, 0], "pitch": rpy[:, 1], "yaw": rpy[:, 2]}
    rho_plan = robustness(phi, Signal(t, dict(plan)), {"V": reg})[0]
    assert rho_plan > 0.1
    te = np.arange(0, 6.0001, 0.05)
    rpy_e = np.column_stack([np.interp(te, t, rpy[:, i]) for i in range(3)])
    q_plan = np.asarray(quat_from_euler(rpy_e))
    implied = 0
    for _ in range(60):
        size = RNG.uniform(0.0, 0.3)
        qe = quat_multiply(q_plan, quat_exp(RNG.normal(size=(te.size, 3)) * size / 2))
        pe = np.column_stack([np.interp(te, t, pos[:, i]) for i in range(3)]) + RNG.normal(size=(te.size, 3)) * size / 3
        ex = {"x": pe[:, 0], "y": pe[:, 1], "z": pe[:, 2], "qw": qe[:, 0], "qx": qe[:, 1], "qy": qe[:, 2],
              "qz": qe[:, 3]}
        dev = deviation(te, ex, t, plan, ["x", "y", "z", "attitude"])
        rho_ex = robustness(phi, Signal(te, ex), {"V": reg})[0]
        assert rho_ex >= rho_plan - dev.delta - 1e-9
        if dev.delta < rho_plan:
            implied += 1
            assert rho_ex >= 0
    assert implied >= 5


def test_text_syntax_round_trips_and_reports_errors() -> None:
    f = parse("F[0,1] point([1, 0, 0], dir [0, 0, -1], 0.2) & near([1, 0, 0, 0], 0.5) | "
              "point([0, 1, 0], at [4, 0, 0], 0.1)")
    assert parse(to_text(f)) == f
    for bad, msg in (("point([1,0,0], to [1,0,0], 0.1)", "'dir'"), ("near([1,0,0], 0.1)", "quaternion"),
                     ("point([0,0,0], dir [1,0,0], 0.1)", "non-zero"), ("point([1,0,0], dir [1,0,0], 4)", "(0, π]")):
        with pytest.raises(SpacevalError, match=re.escape(msg)):
            parse(bad)


MISSION_3D = """
name: t3
dimensions: [x, y, z, roll, pitch, yaw]
horizon: 6
dt: 1.5
regions:
  V: {{dims: [x, y, z], center: [0.2, 0, 0], widths: [1, 1, 1], {view}}}
  X0: {{dims: [x, y, z], center: [0, 0, 0], widths: [0.5, 0.5, 0.5]}}
formula: F[3,6] in(V)
initial: X0
workspace: {{x: [-1, 1], y: [-1, 1], z: [-1, 1]}}
platforms: {{space: cubesat, underwater: bluerov2_heavy}}
planner: {{mode: lexicographic, rotation_weight: 1.0}}
"""


def test_euler_boxes_are_refused_at_their_singularity_and_kept_elsewhere() -> None:
    with pytest.raises(SpacevalError, match=r"V.*singular"):
        parse_mission(MISSION_3D.format(view="dims: [x, y, z, pitch, yaw], center: [0, 0, 0, 1.5707963, 0], "
                                        "widths: [1, 1, 1, 0.4, 0.4]").replace("dims: [x, y, z], center: [0.2, 0, 0], "
                                                                               "widths: [1, 1, 1], ", ""))
    with pytest.raises(SpacevalError, match="without bounding pitch"):
        parse_mission(MISSION_3D.format(view="dims: [x, y, z, yaw], center: [0, 0, 0, 1], widths: [1, 1, 1, 0.4]")
                      .replace("dims: [x, y, z], center: [0.2, 0, 0], widths: [1, 1, 1], ", ""))
    m = parse_mission(MISSION_3D.format(view="dims: [x, y, z, pitch, yaw], center: [0, 0, 0, 0.5, 1], "
                                        "widths: [1, 1, 1, 0.4, 0.4]").replace("dims: [x, y, z], center: [0.2, 0, 0], "
                                                                               "widths: [1, 1, 1], ", ""))
    assert m.regions["V"].wrap == (False, False, False, False, True)  # pitch is not circular
    with pytest.raises(SpacevalError, match="exactly one of dir"):
        parse_mission(MISSION_3D.format(view="point: {axis: [1, 0, 0], dir: [1, 0, 0], at: [1, 0, 0], angle: 0.2}"))


def _fixed_attitude_milp_rho(f, rpy: np.ndarray) -> float:
    """Max over the encoding's auxiliaries (r, wrap integers) of the MILP's ρ with the Euler angles fixed."""
    m = MilpModel()
    cols = {}
    for i, d in enumerate(("roll", "pitch", "yaw")):
        cols[d] = m.add_var(float(rpy[i]), float(rpy[i]), name=d)
    # the planner's ranges: pitch in [−π/2, π/2]; roll and yaw as the bounds say (here: ±2.5π around 0)
    for d in ("roll", "yaw"):
        m.lb[cols[d]] = m.ub[cols[d]] = float(rpy[("roll", "pitch", "yaw").index(d)])

    def dim_term(name: str, k: int) -> Aff:
        c = cols[name]
        return Aff({c: 1.0}, 0.0, -2.5 * math.pi if name != "pitch" else -math.pi / 2,
                   2.5 * math.pi if name != "pitch" else math.pi / 2)

    enc = StlEncoder(m, np.zeros(1), {}, dim_term)
    term = enc.encode(f, 0)
    if not isinstance(term, Aff):
        return float(term)
    rho = m.add_var(-10.0, 10.0, name="rho")
    row = {rho: 1.0}
    for j, v in term.coefs.items():
        row[j] = row.get(j, 0.0) - v
    m.add_row(row, hi=term.const)
    m.set_objective({rho: -1.0})
    r = solve(m, "highs", time_limit=10.0, mip_gap=0.0)
    assert r.status == "optimal", r.status_text
    return float(r.x[rho])


def test_the_milp_cone_approximation_never_overstates_rho_and_is_exact_at_the_aim() -> None:
    preds = [Pointing.make((1, 0, 0), (0, 0, -1), np.pi / 16), Pointing.make((1, 0, 0), (-1, 0.3, 0.2), 0.3),
             Pointing.make((1, 0, 0), (0, 1, 0), 0.2), Pointing.make((0, 0, 1), (1, 1, 0), 0.4),
             AttitudeNear.make(tuple(random_quats(1)[0]), 0.5)]
    for f in preds:
        for _ in range(12):
            rpy = np.array([RNG.uniform(-2.4 * np.pi, 2.4 * np.pi), RNG.uniform(-np.pi / 2, np.pi / 2),
                            RNG.uniform(-2.4 * np.pi, 2.4 * np.pi)])
            if isinstance(f, Pointing) and f.axis == (1.0, 0.0, 0.0):
                rpy[0] = 0.0  # the camera +x does not depend on roll; the planner holds it at 0
            true = attitude_rho(f, quat_signal(np.asarray(quat_from_euler(rpy))[None]))[0]
            assert _fixed_attitude_milp_rho(f, rpy) <= true + 1e-9
    # aimed exactly (the down view at any yaw; a horizontal view with a wrapped yaw): the bound is θ
    assert _fixed_attitude_milp_rho(preds[0], np.array([0.0, np.pi / 2, 1.234])) == pytest.approx(np.pi / 16)
    yaw = math.atan2(0, -1)
    assert _fixed_attitude_milp_rho(Pointing.make((1, 0, 0), (-1, 0, 0), 0.2), np.array([0.0, 0.0, yaw - 2 * np.pi])) \
        == pytest.approx(0.2)
    with pytest.raises(SpacevalError, match="at a point"):
        lower_bound_terms(Pointing.make((1, 0, 0), (1, 0, 0), 0.2, True), 0, None, None, None)


def test_a_small_3d_plan_with_a_pointing_view_is_certified_with_a_milp_lower_bound() -> None:
    from spaceval.planning.certify import certify
    from spaceval.planning.planner import plan

    m = parse_mission(MISSION_3D.format(view="point: {axis: [1, 0, 0], dir: [0.6, 0.8, 0], angle: 0.3}"))
    res = plan(m)
    assert res.rho_milp <= res.rho + 1e-6  # the lexicographic stages hold ρ* to 1e-7
    assert res.rho > 0
    rep = certify(res, m, nonlinear=False)
    assert rep.check("robustness").passed and rep.check("between knots").passed
    rot = rep.check("rotation")
    assert rot.passed and rot.data["total_rotation_rad"] >= rot.data["cone_lower_bound_rad"] - 1e-9
    with pytest.raises(SpacevalError, match="negation"):
        plan(parse_mission(MISSION_3D.format(view="point: {axis: [1, 0, 0], dir: [0.6, 0.8, 0], angle: 0.3}")
                           .replace("formula: F[3,6] in(V)", "formula: F[3,6] !in(V)")))


def test_rotation_stats_flag_a_needless_full_turn() -> None:
    t = np.arange(0, 30.01, 1.5)
    s = np.clip(t / 20, 0, 1)
    direct = np.column_stack([np.zeros(t.size), np.zeros(t.size), s * np.pi / 2])
    spin = direct.copy()
    spin[:, 2] += s * 2 * np.pi  # reaches the same attitude after an extra turn
    wps = [(0, "start"), (t.size - 1, "end")]
    a = rotation_stats(t, direct, wps, 0.0)
    b = rotation_stats(t, spin, wps, 0.0)
    assert a.total_rad == pytest.approx(np.pi / 2, rel=1e-6) and a.within_bound
    assert b.shortest_rad == pytest.approx(np.pi / 2, rel=1e-6)
    assert b.total_rad == pytest.approx(2.5 * np.pi, rel=1e-6) and not b.within_bound
    assert a.max_rate_rad_s == pytest.approx(np.pi / 2 / 20, rel=1e-6)


def test_regions_combine_a_position_box_with_a_pointing_condition() -> None:
    reg = Region("V", ("x",), (0.0,), (1.0,), attitude=(Pointing.make((1, 0, 0), (1, 0, 0), 0.3),))
    q = np.asarray(quat_from_euler(np.array([[0, 0, 0.1], [0, 0, 0.5], [0, 0, 0.0]])))
    sig = quat_signal(q, np.array([[0.1, 0, 0], [0.0, 0, 0], [0.45, 0, 0]]))
    r = robustness(InRegion("V"), sig, {"V": reg})
    assert r == pytest.approx([min(0.4, 0.2), min(0.5, -0.2), min(0.05, 0.3)])


def test_the_3d_inspection_plan_aims_exactly_and_turns_no_more_than_its_geodesic_needs() -> None:
    # the one 3-D solve of the suite (~12 s): the plan of missions/inspection3d.yaml up to its fuel stage's
    # branch-and-bound, which the mission runs (fuel_node_limit: 2000) and which takes minutes; the fixed-choice
    # fuel stage (fuel_node_limit=0) gives the same ρ* and α* and a plan that must meet the same bounds
    from pathlib import Path

    from spaceval.mission import load_mission
    from spaceval.planning.attitude import ROTATION_FACTOR, ROTATION_SLACK
    from spaceval.planning.planner import plan

    m = load_mission(Path(__file__).resolve().parents[1] / "missions" / "inspection3d.yaml")
    res = plan(m, fuel_node_limit=0)
    assert res.rho == pytest.approx(np.pi / 16, abs=1e-6)  # the cones' half-angle: every view aimed exactly
    assert res.rho_milp <= res.rho + 1e-6
    rot = res.extra["rotation"]
    assert rot["total_rotation_rad"] <= ROTATION_FACTOR * rot["shortest_path_rad"] + ROTATION_SLACK
    assert rot["total_rotation_rad"] >= rot["cone_lower_bound_rad"]
    assert rot["total_rotation_rad"] < rot["shortest_path_rad"] + np.pi  # not even half a needless turn
    assert np.all(np.abs(res.pose()[:, 4]) <= np.pi / 2 + 1e-9)  # pitch never passes the vertical
    assert {w["label"] for w in rot["waypoints"]} >= {"Azb", "X0"}
