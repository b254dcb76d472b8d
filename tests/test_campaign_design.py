"""Campaign design (docs/campaigns.md): faults matched by α under the fault, the premise-favouring scale
mixture and its weights, weighted rates, the misses by cause, and the CLI's new options."""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import beta

from spaceval.campaign.fault_match import MATCH_TOL, FaultAlphas, RobotFaults, stuck_value
from spaceval.campaign.misses import CAUSES, cause, misses, reason
from spaceval.campaign.sampling import (
    CampaignOptions,
    fault_thruster,
    plant_options,
    premise_scale,
    sample_run,
)
from spaceval.campaign.summary import rate, summarise, weighted_rate
from spaceval.cli import main
from spaceval.errors import SpacevalError
from spaceval.geometry import input_polytope
from spaceval.geometry.tightening import alpha_max, disturbance_map
from spaceval.mission import load_mission
from spaceval.platforms import load_platform
from spaceval.platforms.loader import Thrusters

from .conftest import ROOT

SMALL = ROOT / "tests" / "data" / "campaign_small.yaml"


def _yaw(psi: float) -> np.ndarray:
    return disturbance_map(np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)]))


# --- α under a fault ---------------------------------------------------------------------------------------


def _box_platform(c: np.ndarray):
    """A 6-axis platform whose thruster j pushes axis j alone within ±c_j (G = I): its zonotope is the box ±c,
    inside a much larger U."""
    base = load_platform("bluerov2_heavy")
    thr = Thrusters(positions=np.zeros((6, 3)), directions=np.tile([1.0, 0.0, 0.0], (6, 1)), min=-c, max=c.copy())
    return dataclasses.replace(base, thrusters=thr, G=np.eye(6), U=(-100.0 * np.ones(6), 100.0 * np.ones(6)))


def test_alpha_under_a_fault_of_a_box_known_by_hand() -> None:
    """Z = the box ±c, K = blkdiag(R(ψ)ᵀ, I): the tightening of row ±e_x is |cos ψ| D̄_x + |sin ψ| D̄_y (of ±e_y:
    |sin ψ| D̄_x + |cos ψ| D̄_y), so α = min over knots and axes of (half-width − |u_j|) / s_j; a weakened thruster
    shrinks its half-width to f·c_j, a stuck-off one to 0 (Z loses a dimension: its equality rows give α ≤ 0), a
    stuck-on one leaves the point f·c_j (α = −|u_j − f·c_j| / s_j on that axis)."""
    c = np.array([4.0, 3.0, 2.0, 1.5, 1.0, 1.2])
    D = np.array([0.5, 0.4, 0.3, 0.2, 0.1, 0.25])
    psis = np.array([0.0, math.radians(30.0), math.radians(-100.0)])
    u = np.array([[1.0, -0.5, 0.2, 0.1, 0.0, -0.3], [0.5, 1.0, -0.4, 0.0, 0.2, 0.1], [-2.0, 0.3, 0.0, 0.5, -0.1, 0.2]])
    K = np.array([_yaw(p) for p in psis])
    rf = RobotFaults(_box_platform(c), u, K, D)

    def s_of(psi: float) -> np.ndarray:
        cs, sn = abs(math.cos(psi)), abs(math.sin(psi))
        return np.array([cs * D[0] + sn * D[1], sn * D[0] + cs * D[1], D[2], D[3], D[4], D[5]])

    def hand(width: np.ndarray, k0: int = 0, stuck: tuple[int, float] | None = None) -> float:
        vals = []
        for k in range(k0, len(psis)):
            s = s_of(psis[k])
            v = (width - np.abs(u[k])) / s
            if stuck is not None:
                j, point = stuck
                v[j] = -abs(u[k, j] - point) / s[j]
            vals.append(v.min())
        return float(min(vals))

    assert rf.healthy() == pytest.approx(hand(c), rel=1e-12)
    assert rf.healthy(1) == pytest.approx(hand(c, 1), rel=1e-12)
    for j in range(6):
        for f in (0.3, 0.8):
            w = c.copy()
            w[j] *= f
            assert rf.alpha(j, "weakened", f) == pytest.approx(hand(w), rel=1e-12, abs=1e-12)
            assert rf.alpha(j, "stuck_on", f, 1) == pytest.approx(hand(c, 1, (j, f * c[j])), rel=1e-12, abs=1e-12)
        w = c.copy()
        w[j] = 0.0
        assert rf.alpha(j, "stuck_off", 0.0) == pytest.approx(hand(w, 0, (j, 0.0)), rel=1e-12, abs=1e-12)
        assert rf.alpha(j, "weakened", 1.0) == pytest.approx(rf.healthy(), rel=1e-12)
    # weakened_factor: the smallest f keeping a share; on axis 0 at knot 2 alone, α(f) = (4f − 2) / s_0(−100°)
    j, r = 0, 0.5
    f = rf.weakened_factor(j, r, 2)
    assert rf.alpha(j, "weakened", f, 2) == pytest.approx(r * rf.healthy(2), rel=1e-9)
    assert rf.alpha(j, "weakened", f - 1e-6, 2) < r * rf.healthy(2)


def _faulted(platform, i: int, kind: str, f: float):
    lo, hi = np.array(platform.thrusters.min, float), np.array(platform.thrusters.max, float)
    if kind == "stuck_off":
        lo[i] = hi[i] = 0.0
    elif kind == "weakened":
        lo[i], hi[i] = f * lo[i], f * hi[i]
    else:
        lo[i] = hi[i] = f * stuck_value(float(lo[i]), float(hi[i]))
    return dataclasses.replace(platform, thrusters=dataclasses.replace(platform.thrusters, min=lo, max=hi))


def _synthetic(platform, n: int, seed: int, axes: tuple[int, ...]) -> RobotFaults:
    """A plan of ``n`` knots with body wrenches drawn in 0.6·U on ``axes`` and yaw attitudes."""
    rng = np.random.default_rng(seed)
    u = np.zeros((n, 6))
    u[:, list(axes)] = rng.uniform(-0.6, 0.6, (n, len(axes))) * platform.U[1][list(axes)]
    K = np.array([_yaw(p) for p in rng.uniform(-math.pi, math.pi, n)])
    D = np.zeros(6)
    D[list(axes)] = platform.D_bar[list(axes)]
    return RobotFaults(platform, u, K, D)


def _oracle(rf: RobotFaults, i: int, kind: str, f: float, k0: int = 0) -> float:
    """α under the fault by another route: alpha_max over the faulted platform's own input polytope."""
    H, b = input_polytope(_faulted(rf.platform, i, kind, f))
    return alpha_max(rf.u[k0:], H, b, rf.K[k0:], rf.D_bar) / alpha_max(rf.u[k0:], *input_polytope(rf.platform),
                                                                         rf.K[k0:], rf.D_bar)


@pytest.fixture(scope="module")
def robots() -> tuple[RobotFaults, RobotFaults]:
    return (_synthetic(load_platform("bluerov2_heavy"), 12, 1, tuple(range(6))),
            _synthetic(load_platform("atmos"), 12, 2, (0, 1, 5)))


def test_faulted_alpha_equals_alpha_max_over_the_faulted_platforms_input_set(robots) -> None:
    """The support-function form (facets of Z and Z_{−i}, offsets linear in f) against the H-representation
    computed afresh for the faulted thrusters by input_polytope, for every thruster, kind and a few factors."""
    for rf in robots:
        for i in range(rf.platform.thrusters.count):
            for kind, factors in (("stuck_off", (0.0,)), ("weakened", (0.2, 0.55, 0.9)), ("stuck_on", (0.2, 0.6))):
                for f in factors:
                    for k0 in (0, 7):
                        assert rf.ratio(i, kind, f, k0) == pytest.approx(_oracle(rf, i, kind, f, k0), rel=1e-9,
                                                                          abs=1e-9), (rf.platform.name, i, kind, f)


def test_the_alpha_match_picks_the_underwater_fault_with_the_closest_ratio(robots) -> None:
    """Against a brute-force search: every thruster at the sampled factor, and for a weakened fault that no
    thruster matches within MATCH_TOL, every (thruster, factor) on a grid (the ratios of RobotFaults, checked
    against the faulted platforms' own input sets above; the chosen fault's against them again here)."""
    uw, sp = robots
    fa = FaultAlphas(uw, sp)
    grid = np.linspace(0.0, 1.0, 401)
    solved = 0
    for kind, factor in (("stuck_off", 0.0), ("weakened", 0.45), ("stuck_on", 0.4), ("weakened", 0.25)):
        for u in (0.05, 0.4, 0.93):
            for onset in (0.1, 0.5):
                m = fa.match("alpha", kind, u, factor, onset, -1)
                k_sp, k_uw = int(onset * sp.knots), int(onset * uw.knots)
                assert m.space_thruster == int(u * 8)
                target = _oracle(sp, m.space_thruster, kind, factor, k_sp)
                assert m.space_ratio == pytest.approx(target, rel=1e-9)
                got = _oracle(uw, m.underwater_thruster, kind, m.underwater_factor, k_uw)
                assert m.underwater_ratio == pytest.approx(got, rel=1e-9, abs=1e-12)
                at_sampled = [abs(uw.ratio(i, kind, factor, k_uw) - target) for i in range(8)]
                if kind != "weakened" or min(at_sampled) <= MATCH_TOL:
                    assert m.underwater_factor == factor
                    assert abs(got - target) == pytest.approx(min(at_sampled), abs=1e-9)
                    continue
                solved += 1  # no thruster at the sampled factor: the best (thruster, factor) on a grid bounds it
                best = min(abs(uw.ratio(i, kind, f, k_uw) - target) for i in range(8) for f in grid)
                assert abs(got - target) <= best + 1e-9
                if abs(got - target) < 1e-9 and m.underwater_factor > 0:  # the smallest such factor
                    assert uw.ratio(m.underwater_thruster, kind, m.underwater_factor - 1e-4, k_uw) < target
    assert solved > 0  # the BlueROV2's thrusters have reserve: weakening one at the sampled factor costs little


@pytest.fixture(scope="module")
def small():
    from spaceval.validation.pipeline import ValidateOptions, prepare

    mission = load_mission(SMALL)
    return mission, prepare(mission, ValidateOptions(preroll_s=1.0))


def test_the_plans_alpha_geometry_is_the_time_scalings(small) -> None:
    """The underwater robot's healthy α over the whole mapped plan is the time scaling's α (its own
    computation, with the underwater model's K at the knots)."""
    from spaceval.models.factory import nominal_model

    mission, prep = small
    fa = FaultAlphas.of(prep, mission.underwater, mission.space)
    sc = prep.mapping.scaling
    n = sc.inputs.shape[0]
    X0 = np.hstack([sc.states[:n, :7], np.zeros((n, 6))])
    np.testing.assert_allclose(fa.underwater.K, np.asarray(nominal_model(mission.underwater).K(X0)).reshape(n, 6, 6),
                               atol=1e-14)
    assert fa.underwater.healthy() == pytest.approx(sc.alpha_underwater, rel=1e-12)
    assert fa.space.knots == n and fa.space.healthy() > 0
    # the space plan's force rotated into the body: its norm is unchanged, its torque too
    res = prep.plan
    np.testing.assert_allclose(np.linalg.norm(fa.space.u[:, :2], axis=1), np.linalg.norm(res.U[:n, :2], axis=1))
    np.testing.assert_allclose(fa.space.u[:, 5], res.U[:n, 2])


def test_samples_record_the_match_and_the_plants_get_it(small) -> None:
    mission, prep = small
    uw, sp = mission.underwater, mission.space
    with pytest.raises(SpacevalError, match="needs the campaign's plan") as e:
        for i in range(20):
            sample_run(CampaignOptions(fault_match="alpha", fault_probability=1.0), i, mission, uw, sp)
    assert e.value.where == "fault_match"
    seen = 0
    for method in ("alpha", "index", "authority"):
        opts = CampaignOptions(seed=4, fault_match=method, fault_probability=0.7).with_plan(prep, uw, sp)
        assert opts.as_dict() == dataclasses.replace(opts, fault_alphas=None).as_dict()  # not in the manifest
        for i in range(25):
            s = sample_run(opts, i, mission, uw, sp)
            row = s.row()
            assert row["fault_match"] == method
            if s.fault == "none":
                assert s.matched is None and row["fault_uw_alpha_ratio"] is None
                continue
            seen += 1
            o, _ = plant_options(s, "underwater", uw, prep.plan.alpha, 4.0, 1.0, space=sp, fault_match=method)
            assert o["thrusters"].fault.thruster == row["fault_uw_thruster"]
            assert o["thrusters"].fault.factor == (row["fault_uw_factor"] if method == "alpha" else s.fault_factor)
            if method != "alpha":  # the method's own thruster, with both α ratios recorded beside it
                assert row["fault_uw_thruster"] == fault_thruster(s, uw, "underwater", sp, method)
            assert row["fault_sp_thruster"] == fault_thruster(s, sp, "space")
            assert math.isfinite(row["fault_sp_alpha_ratio"]) and math.isfinite(row["fault_uw_alpha_ratio"])
            # the same sample without the plan: everything but the match columns is equal
            bare = sample_run(dataclasses.replace(opts, fault_alphas=None, fault_match="index"), i, mission, uw, sp)
            assert {k: v for k, v in bare.row().items() if not k.startswith("fault_")} == \
                   {k: v for k, v in row.items() if not k.startswith("fault_")}
    assert seen > 10


# --- the premise mixture and its weights ------------------------------------------------------------------


def test_premise_mixture_by_its_distribution_function_and_weights() -> None:
    """s from q = F·U[0, 1] + (1 − F)·U[0, S] by the inverse distribution function: on a fine grid of u the
    share below 1 is q's mass F + (1 − F)/S, the weight is p/q, E_q[w] = 1 and E_q[w·s] = E_p[s] = S/2."""
    S, F = 2.0, 0.8
    u = (np.arange(200000) + 0.5) / 200000
    sw = np.array([premise_scale(x, S, F) for x in u])
    s, w = sw[:, 0], sw[:, 1]
    assert np.all(np.diff(s) > 0) and s.min() >= 0 and s.max() <= S
    assert np.mean(s <= 1.0) == pytest.approx(F + (1 - F) / S, abs=1e-4)
    q = np.where(s <= 1.0, F + (1 - F) / S, (1 - F) / S)
    np.testing.assert_allclose(w * q, 1.0 / S)
    assert w.mean() == pytest.approx(1.0, abs=1e-4) and (w * s).mean() == pytest.approx(S / 2, abs=1e-3)
    assert premise_scale(0.3, 0.8, F) == pytest.approx((0.24, 1.0))  # S ≤ 1: the uniform itself
    assert premise_scale(0.3, 0.0, F) == (0.0, 1.0)


def test_a_premise_campaign_moves_only_the_scale(small) -> None:
    """Same seed: every sampled column but the scale and its weight is the uniform campaign's, and the scale is
    the mixture's transform of the same uniform draw; the default keeps the manifests of older campaigns."""
    mission, _ = small
    uw, sp = mission.underwater, mission.space
    uni, pre = CampaignOptions(seed=9), CampaignOptions(seed=9, scale_distribution="premise", premise_share=0.7)
    for i in range(30):
        a, b = sample_run(uni, i, mission, uw, sp).row(), sample_run(pre, i, mission, uw, sp).row()
        assert a["weight"] == 1.0
        assert (b["scale"], b["weight"]) == pytest.approx(premise_scale(a["scale"] / 2.0, 2.0, 0.7))
        assert {k: v for k, v in a.items() if k not in ("scale", "weight")} == \
               {k: v for k, v in b.items() if k not in ("scale", "weight")}
    assert "scale_distribution" not in uni.as_dict() and "premise_share" not in uni.as_dict()
    assert pre.as_dict()["scale_distribution"] == "premise" and pre.as_dict()["premise_share"] == 0.7
    for bad in ({"scale_distribution": "lognormal"}, {"premise_share": 1.0}, {"premise_share": -0.1}):
        with pytest.raises(SpacevalError):
            CampaignOptions(**bad)


# --- weighted rates ---------------------------------------------------------------------------------------


@pytest.mark.parametrize(("k", "n"), [(0, 50), (3, 40), (40, 40)])
def test_weighted_rate_with_equal_weights_is_the_exact_interval(k: int, n: int) -> None:
    r, w = rate(k, n), weighted_rate([True] * k + [False] * (n - k), [0.37] * n)
    assert w["estimate"] == pytest.approx(r["estimate"]) and w["n_eff"] == pytest.approx(n)
    assert w["ci95"] == pytest.approx(r["ci95"], abs=1e-9) and w["upper95"] == pytest.approx(r["upper95"], abs=1e-9)


def test_weighted_rate_by_hand_and_the_one_sided_bound() -> None:
    w = np.array([0.5] * 300 + [5.0] * 10)
    e = np.zeros(310, bool)
    e[-1] = True  # one event, in the heavy stratum
    r = weighted_rate(list(e), list(w))
    n_eff = w.sum() ** 2 / (w**2).sum()
    p = 5.0 / w.sum()
    assert r["estimate"] == pytest.approx(p) and r["n_eff"] == pytest.approx(n_eff)
    assert r["upper95"] == pytest.approx(beta.ppf(0.95, p * n_eff + 1, n_eff - p * n_eff))
    z = weighted_rate([False] * 310, list(w))
    assert z["estimate"] == 0.0 and z["upper95"] == pytest.approx(1 - 0.05 ** (1 / n_eff))
    assert rate(0, 2995)["upper95"] <= 1e-3 < rate(0, 2994)["upper95"] * 1.0004  # the rule of three at 0.1 %
    assert rate(0, 3000)["ci95"][1] > 1e-3  # the two-sided interval's upper end is the 97.5 % bound


# --- misses by cause --------------------------------------------------------------------------------------


def _row(i: int, **kw) -> dict:
    base = {"index": i, "status": "ok", "uw_verdict": "FAIL", "sp_satisfaction": "satisfied", "scale": 0.5,
            "fault": "none", "profile": "gusts", "uw_satisfaction": "violated", "uw_within_bounds": True,
            "uw_delivered_scale": 0.6, "uw_peak_ratio_max": 0.5, "sp_within_bounds": True, "sp_robustness": 0.2,
            "wall_time_s": 1.0, "weight": 1.0}
    return {**base, **kw}


def test_verdict_reasons_from_the_row_are_the_judges() -> None:
    from spaceval.validation.metrics import DisturbanceCheck, verdict_reason

    for sat in ("satisfied", "violated", "boundary"):
        for inside in (True, False):
            d = DisturbanceCheck(inside, None if inside else 3.0, None if inside else "Fx", {}, {"Fx": 0.5},
                                 np.ones(6))
            assert reason({"uw_satisfaction": sat, "uw_within_bounds": inside}) == verdict_reason(sat, d, 0.1)[0]


def test_misses_by_cause_against_hand_made_rows() -> None:
    rows = [_row(0, fault="stuck_off"),                                           # fault
            _row(1, scale=1.4, uw_delivered_scale=1.45, uw_within_bounds=False),   # disturbance outside, both
            _row(2, scale=0.9, uw_delivered_scale=1.1, uw_satisfaction="satisfied", uw_within_bounds=False),  # tether
            _row(3, uw_satisfaction="satisfied", uw_within_bounds=False, uw_peak_ratio_max=1.3),  # estimate excess
            _row(4, profile="switching"),                                          # tracking
            _row(5, profile="switching", sp_within_bounds=False),                  # tracking, outside the premise
            _row(6, uw_verdict="PASS", uw_satisfaction="satisfied", uw_delivered_scale=1.2),  # d_true out, d̂ in
            _row(7, uw_verdict="PASS", uw_satisfaction="satisfied", sp_satisfaction="violated"),
            _row(8, uw_delivered_scale=None, scale=1.3, uw_within_bounds=False)]  # older row: s stands in
    assert [cause(r) for r in rows[:6]] == ["fault", "disturbance_outside", "tether", "estimate_excess", "tracking",
                                            "tracking"]
    m = misses(rows)
    a = m["all"]
    assert (a["misses"], a["space_satisfied"]) == (7, 8)
    assert {c: a["by_cause"][c]["runs"] for c in CAUSES} == {"fault": 1, "disturbance_outside": 2, "tether": 1,
                                                             "estimate_excess": 1, "tracking": 2}
    assert a["by_reason"] == {"phi_violated": 3, "premise_broken": 2, "both": 2}
    assert a["by_cause"]["tracking"]["by_profile"]["switching"] == 2
    assert m["within_space_bounds"]["misses"] == 6 and m["within_space_bounds"]["by_cause"]["tracking"]["runs"] == 1
    e = m["estimator"]  # over the 8 rows with a delivered scale
    assert (e["dhat_outside_dtrue_inside"], e["dtrue_outside_dhat_inside"]) == (1, 1)
    assert e["dtrue_outside_dhat_inside_pass_runs"] == [6]
    assert e["peak_capture_median"]["switching"]["miss"] == pytest.approx(0.5 / 0.6)
    assert m["saturation"] == {"recorded": False} and "by_deviation_dim" not in a["by_cause"]["tracking"]
    rows[4]["uw_deviation_dim"], rows[5]["uw_deviation_dim"] = "yaw", "x"
    rows[4]["uw_saturated_fraction"] = 0.2
    m2 = misses(rows)
    assert m2["all"]["by_cause"]["tracking"]["by_deviation_dim"] == {"x": 1, "yaw": 1}
    assert m2["saturation"]["recorded"] and m2["saturation"]["tracking"] == 0.5 and m2["saturation"]["fault"] == 0.0
    assert m["by_parameter"]["runs"] == 3  # space satisfied, no fault, delivered ≤ 1: rows 3, 4, 5


def test_the_summary_reweights_a_premise_design_and_names_the_controllers() -> None:
    opts = CampaignOptions(scale_distribution="premise", premise_share=0.8).as_dict()
    man = {"mission": "m", "alpha": 1.0, "rho": 0.25, "hash": "h", "options": opts}
    rows = [_row(i, uw_verdict="PASS", uw_satisfaction="satisfied", weight=0.5556, uw_controller="nmpc",
                 sp_controller="pd.py:make", uw_controller_sha256="a", sp_controller_sha256="b") for i in range(8)]
    rows += [_row(8, uw_verdict="PASS", uw_satisfaction="satisfied", weight=5.0, sp_satisfaction="violated",
                  scale=1.5, uw_controller="nmpc", sp_controller="pd.py:make")]
    s = summarise(rows, 9, man)
    assert s["design"]["weighted"] and s["design"]["premise_share"] == 0.8
    fe = s["within_space_bounds"]["weighted"]["false_evidence_rate"]
    assert fe["estimate"] == pytest.approx(5.0 / (8 * 0.5556 + 5.0))
    assert (s["false_evidence_rate"]["k"], s["false_evidence_rate"]["n"]) == (1, 9)  # unweighted: the design's
    assert s["controllers"]["underwater"]["entries"] == ["nmpc"]
    assert s["controllers"]["space"]["entries"] == ["pd.py:make"] and s["controllers"]["space"]["sha256"] == ["b"]
    plain = summarise([{**r, "weight": 1.0} for r in rows], 9, {**man, "options": CampaignOptions().as_dict()})
    assert not plain["design"]["weighted"] and "weighted" not in plain and "weighted" not in plain["within_space_bounds"]


# --- the CLI ----------------------------------------------------------------------------------------------


def test_bad_design_options_are_one_line_errors(capsys) -> None:
    for args, field in ((["--premise-share", "1.5"], "--premise-share"), (["--scale-distribution", "normal"],
                        "--scale-distribution"), (["--fault-match", "nearest"], "--fault-match")):
        assert main(["campaign", str(SMALL), "--runs", "2", "-o", "/nonexistent/x", *args]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and field in err[0] and "Traceback" not in err[0]


def test_rerun_with_the_alpha_match_records_it(tmp_path: Path, capsys) -> None:
    """`--rerun I --fault-match alpha` plans, computes the α geometry and flies the run with the matched fault;
    its campaign_run.json records the match and both ratios."""
    out = tmp_path / "r"
    i = next(i for i in range(40) if sample_run(CampaignOptions(seed=3, fault_probability=1.0), i, load_mission(SMALL),
                                                load_platform("bluerov2_heavy"), load_platform("atmos")).fault
             == "weakened")
    assert main(["campaign", str(SMALL), "--rerun", str(i), "--fault-match", "alpha", "--fault-probability", "1",
                 "--scale-distribution", "premise", "--seed", "3", "--preroll", "1", "-o", str(out), "--quiet"]) == 0
    rec = json.loads((out / "campaign_run.json").read_text())
    smp = rec["sample"]
    assert rec["campaign_options"]["fault_match"] == "alpha"
    assert rec["campaign_options"]["scale_distribution"] == "premise"
    assert smp["fault"] == "weakened" and smp["fault_match"] == "alpha"
    assert 0 <= smp["fault_uw_factor"] <= 1 and math.isfinite(smp["fault_uw_alpha_ratio"])
    assert smp["weight"] > 0


@pytest.mark.parametrize("kw", [
    {},
    {"scale_distribution": "premise"},
    {"scale_distribution": "premise", "premise_share": 0.6, "fault_match": "alpha", "max_scale": 1.5,
     "fault_probability": 0.1, "profiles": ("gusts", "switching"), "preroll_s": 3.0, "compiled": False},
])
def test_the_rerun_command_names_every_sampling_option(kw: dict) -> None:
    """``cli_command`` (the worst runs' re-creating commands) parses back to the campaign's own options: a premise
    design's --scale-distribution/--premise-share included (without them a rerun drew another sample)."""
    import dataclasses
    import shlex

    from spaceval.campaign.driver import cli_command
    from spaceval.campaign.sampling import CampaignOptions
    from spaceval.cli import build_parser
    from spaceval.cli.campaign_cmd import options_from_args

    mission = ROOT / "tests" / "data" / "campaign_small.yaml"
    opts = CampaignOptions(seed=7, **kw)
    argv = shlex.split(cli_command(mission, opts, 17, "out/run17"))
    assert argv[:2] == ["spaceval", "campaign"] and argv[argv.index("--rerun") + 1] == "17"
    back = options_from_args(build_parser().parse_args(argv[1:]))
    for f in dataclasses.fields(CampaignOptions):
        if f.name not in ("fault_alphas",):
            assert getattr(back, f.name) == getattr(opts, f.name), f.name
