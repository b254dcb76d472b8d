"""The parts of a campaign without a cluster: added wrench profiles and thruster faults in the plants, the
per-run sampling, the rates and their intervals, the campaign directory (lock, manifest, rows, table)."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest
from scipy.stats import beta

from spaceval.atomic import resumable_dir
from spaceval.campaign.sampling import PLANAR_AXES, CampaignOptions, plant_options, sample_run
from spaceval.campaign.store import CampaignStore, read_table
from spaceval.campaign.summary import rate, summarise, worst_runs
from spaceval.errors import SpacevalError
from spaceval.mission import load_mission
from spaceval.platforms import load_platform
from spaceval.sim import PlantConfig, SensorConfig, ThrusterConfig, make_plant
from spaceval.sim.config import ThrusterFaultConfig, WrenchProfileConfig
from spaceval.sim.disturbances import WrenchProfile

from .conftest import ROOT

SMALL = ROOT / "tests" / "data" / "campaign_small.yaml"


def _atmos(**kw) -> PlantConfig:
    return PlantConfig(kind="atmos_floor", sensor=SensorConfig(enabled=False), **kw)


def _x0() -> np.ndarray:
    return np.array([1.5, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0], float)


# --- the added wrench profile -----------------------------------------------------------------------------


def test_wrench_profiles_stay_within_their_amplitude_and_reach_it() -> None:
    amp = (1.0, -2.0, 0.0, 0.0, 0.0, 0.5)
    t = np.linspace(0.0, 40.0, 4001)
    for cfg in (WrenchProfileConfig("constant", amp, start_s=2.0),
                WrenchProfileConfig("drift", amp, start_s=2.0, ramp_s=10.0),
                WrenchProfileConfig("gusts", amp, start_s=2.0, period_s=8.0, width_s=3.0),
                WrenchProfileConfig("switching", amp, switch_times_s=(5.0, 11.0, math.inf, math.inf))):
        w = WrenchProfile(cfg)
        p = np.array([w.factor(float(tt)) for tt in t])
        assert np.all(np.abs(p) <= 1.0 + 1e-15), cfg.profile
        assert np.isclose(np.max(np.abs(p)), 1.0, atol=1e-3), cfg.profile
        np.testing.assert_allclose(w.d(20.0), np.asarray(amp) * w.factor(20.0))
    drift = WrenchProfile(WrenchProfileConfig("drift", amp, start_s=2.0, ramp_s=10.0))
    assert drift.factor(1.9) == 0.0 and drift.factor(7.0) == pytest.approx(0.5) and drift.factor(30.0) == 1.0
    gust = WrenchProfile(WrenchProfileConfig("gusts", amp, start_s=2.0, period_s=8.0, width_s=3.0))
    assert gust.factor(2.0 + 1.5) == pytest.approx(1.0) and gust.factor(2.0 + 5.0) == 0.0
    sw = WrenchProfile(WrenchProfileConfig("switching", amp, switch_times_s=(5.0, 11.0, math.inf, math.inf)))
    assert [sw.factor(v) for v in (0.0, 4.99, 5.0, 10.9, 11.0, 100.0)] == [1, 1, -1, -1, 1, 1]
    assert not WrenchProfile(WrenchProfileConfig()).active


def test_bad_wrench_and_fault_settings_name_their_field() -> None:
    with pytest.raises(SpacevalError) as e:
        WrenchProfileConfig("hurricane")
    assert e.value.where == "profile"
    with pytest.raises(SpacevalError) as e:
        WrenchProfileConfig("gusts", period_s=1.0, width_s=2.0)
    assert e.value.where == "width_s"
    with pytest.raises(SpacevalError) as e:
        ThrusterFaultConfig("stuck_on", factor=1.5)
    assert e.value.where == "factor"
    with pytest.raises(SpacevalError, match="has 8 thrusters"):
        make_plant(_atmos(thrusters=ThrusterConfig(fault=ThrusterFaultConfig("stuck_off", thruster=8))))


def test_a_constant_added_force_accelerates_the_free_flyer_by_f_over_m() -> None:
    """Newton: with no thrust, a constant world force F gives x(t) = x0 + F t² / (2m) on the true mass."""
    F = 0.3
    plant = make_plant(_atmos(wrench=WrenchProfileConfig("constant", (F, 0.0, 0.7, 0.2, 0.2, 0.0))))
    plant.reset(_x0(), seed=0)
    plant.step(np.zeros(6), 2.0)
    m = plant.model.rigid_body.mass
    x = plant.state
    assert x[0] - 1.5 == pytest.approx(F * 4.0 / (2 * m), rel=1e-6)
    assert x[1] == pytest.approx(0.0, abs=1e-12) and x[2] == 0.0  # the bearings react F_z and the tilt torques
    # the plant reports it as external disturbance (d-convention, out-of-plane part removed)
    np.testing.assert_allclose(plant.info.disturbance, [F, 0, 0, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(plant.info.disturbance_equivalent, [F, 0, 0, 0, 0, 0], atol=1e-9)


@pytest.mark.parametrize("kind", ["stuck_off", "weakened", "stuck_on"])
def test_thruster_faults_act_from_their_start_on(kind: str) -> None:
    fault = ThrusterFaultConfig(kind, thruster=2, t_start_s=0.5, factor=0.4)
    plant = make_plant(_atmos(thrusters=ThrusterConfig(fault=fault)))
    healthy = make_plant(_atmos())
    u = np.array([0.4, 0.1, 0.0, 0.0, 0.0, 0.0])  # +x needs thrusters 2 (C2x) and 4 (C3x)
    for p in (plant, healthy):
        p.reset(_x0(), seed=0)
        p.step(u, 0.2)
    np.testing.assert_array_equal(plant.info.thruster_forces, healthy.info.thruster_forces)  # before the fault
    assert healthy.info.thruster_forces[2] > 0.05
    for p in (plant, healthy):
        p.step(u, 0.5)
    mu, mu0 = plant.info.thruster_forces, healthy.info.thruster_forces
    expected = {"stuck_off": 0.0, "weakened": 0.4 * mu0[2], "stuck_on": 0.4 * 0.7167}[kind]
    assert mu[2] == pytest.approx(expected, abs=1e-12)
    np.testing.assert_array_equal(np.delete(mu, 2), np.delete(mu0, 2))  # the others are healthy
    plant.step(np.zeros(6), 0.1)  # a stuck-on thruster fires with no command
    assert plant.info.thruster_forces[2] == pytest.approx(0.4 * 0.7167 if kind == "stuck_on" else 0.0, abs=1e-12)


# --- sampling ----------------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def platforms():
    return load_mission(SMALL), load_platform("bluerov2_heavy"), load_platform("atmos")


def test_a_run_depends_on_the_seed_and_its_index_only(platforms) -> None:
    mission, uw, sp = platforms
    opts = CampaignOptions(seed=7)
    forward = [sample_run(opts, i, mission, uw, sp) for i in range(30)]
    backward = [sample_run(opts, i, mission, uw, sp) for i in reversed(range(30))][::-1]
    assert [s.row() for s in forward] == [s.row() for s in backward]
    assert len({s.seed for s in forward}) == 30
    other = sample_run(CampaignOptions(seed=8), 0, mission, uw, sp)
    assert other.row() != forward[0].row()
    for s in forward:
        assert 0.0 <= s.scale <= 2.0
        e = np.asarray(s.direction)
        assert np.max(np.abs(e)) == pytest.approx(1.0)
        assert np.all(e[[j for j in range(6) if j not in PLANAR_AXES]] == 0.0)
    assert {s.profile for s in forward} == {"constant", "drift", "gusts", "switching"}
    assert 0 < sum(s.fault != "none" for s in forward) < 30


def test_both_robots_get_the_same_normalised_disturbance(platforms) -> None:
    mission, uw, sp = platforms
    s = next(x for x in (sample_run(CampaignOptions(fault_probability=1.0), i, mission, uw, sp) for i in range(40))
             if x.profile == "switching")
    alpha = 0.8
    (o_uw, w_uw), (o_sp, w_sp) = (plant_options(s, "underwater", uw, alpha, 4.0, 1.0),
                                  plant_options(s, "space", sp, alpha, 7.5, 1.0))
    np.testing.assert_allclose(np.asarray(w_uw.amplitude) / (alpha * uw.D_bar),
                               np.asarray(w_sp.amplitude) / (alpha * sp.D_bar))
    assert np.max(np.abs(np.asarray(w_sp.amplitude) / (alpha * sp.D_bar))) == pytest.approx(s.scale)
    # the same mission phase on each robot's clock (pre-roll 1 s, missions of 4 s and 7.5 s)
    for a, b in zip(w_uw.switch_times_s, w_sp.switch_times_s, strict=True):
        assert (a == b == math.inf) or (a - 1.0) / 4.0 == pytest.approx((b - 1.0) / 7.5)
    assert o_uw["thrusters"].fault.kind == o_sp["thrusters"].fault.kind == s.fault
    assert (o_uw["thrusters"].fault.t_start_s - 1.0) / 4.0 == pytest.approx((o_sp["thrusters"].fault.t_start_s - 1.0) / 7.5)
    # each plant keeps its own thrusters' lag and gain spread, the fault on top (the CubeSat of 3-D campaigns too)
    from spaceval.sim.cubesat_basilisk import CUBESAT_THRUSTERS
    from spaceval.sim.sizing import ATMOS_THRUSTERS, BLUEROV_THRUSTERS

    cube = load_platform("cubesat")
    o_cube, _ = plant_options(s, "space", cube, alpha, 90.0, 1.0)
    for o, default in ((o_uw, BLUEROV_THRUSTERS), (o_sp, ATMOS_THRUSTERS), (o_cube, CUBESAT_THRUSTERS)):
        assert dataclasses.replace(o["thrusters"], fault=default.fault) == default
    assert o_cube["thrusters"].fault.kind == s.fault and o_cube["thrusters"].fault.thruster < cube.thrusters.count


# --- rates --------------------------------------------------------------------------------------------------


@pytest.mark.parametrize(("k", "n"), [(0, 10), (3, 10), (10, 10), (1, 1), (17, 250)])
def test_clopper_pearson_interval_matches_the_beta_quantiles(k: int, n: int) -> None:
    r = rate(k, n)
    lo = 0.0 if k == 0 else beta.ppf(0.025, k, n - k + 1)
    hi = 1.0 if k == n else beta.ppf(0.975, k + 1, n - k)
    assert r["estimate"] == pytest.approx(k / n)
    assert r["ci95"] == pytest.approx([lo, hi], abs=1e-9)
    assert rate(0, 0)["estimate"] is None and rate(0, 0)["ci95"] is None


def _row(i: int, uw: str, sp: str, scale: float, **kw) -> dict:
    return {"index": i, "status": "ok", "uw_verdict": uw, "sp_satisfaction": sp, "scale": scale, "fault": "none",
            "sp_robustness": 0.1 if sp == "satisfied" else -0.1, "sp_within_bounds": True, "wall_time_s": 1.0, **kw}


def test_summary_counts_against_a_hand_made_table() -> None:
    rows = [_row(0, "PASS", "satisfied", 0.2), _row(1, "PASS", "violated", 0.9, sp_within_bounds=False), _row(2, "FAIL", "satisfied", 1.2),
            _row(3, "FAIL", "violated", 1.9), _row(4, "PASS", "satisfied", 0.5),
            _row(5, "FAIL", "satisfied", 1.5, fault="stuck_on", uw_fault_flagged=True, uw_fault_delay_s=0.4),
            _row(6, "PASS", "satisfied", 0.1, fault="weakened", uw_fault_flagged=False, uw_solver_fallbacks=3,
                 uw_solver_restarts=2),
            {"index": 7, "status": "error", "error": "ValueError: boom", "wall_time_s": 0.1}]
    man = {"mission": "m", "alpha": 1.0, "rho": 0.25, "hash": "h", "options": CampaignOptions().as_dict()}
    s = summarise(rows, 8, man)
    assert (s["runs"], s["completed"], s["failed"]) == (8, 7, 1)
    assert s["confusion"]["PASS"] == {"satisfied": 3, "violated": 1, "boundary": 0}
    assert s["confusion"]["FAIL"] == {"satisfied": 2, "violated": 1, "boundary": 0}
    assert (s["false_evidence_rate"]["k"], s["false_evidence_rate"]["n"]) == (1, 4)
    assert (s["miss_rate"]["k"], s["miss_rate"]["n"]) == (2, 5)
    inside = s["within_space_bounds"]  # the claim's premise: the space d̂ inside α*·D_sp (all but run 1)
    assert inside["runs"] == 6 and (inside["false_evidence_rate"]["k"], inside["false_evidence_rate"]["n"]) == (0, 3)
    f = s["faults"]["underwater"]
    assert (f["injected"], f["flagged"], f["delay"]["all_s"]) == (2, 1, [0.4])
    assert sum(b["runs"] for b in s["by_scale"]) == 7
    bf = s["by_fault"]  # runs 5 (stuck on) and 6 (weakened) had faults
    assert set(bf) == {"none", "stuck_on", "weakened"} and bf["none"]["runs"] == 5
    assert (bf["none"]["false_evidence_rate"]["k"], bf["none"]["false_evidence_rate"]["n"]) == (1, 3)
    assert (bf["weakened"]["uw_pass"], bf["stuck_on"]["miss_rate"]["k"]) == (1, 1)
    assert s["solver_fallbacks"]["space"] == {"runs": 0, "most": [], "restarted_runs": 0}
    assert s["solver_fallbacks"]["underwater"] == {"runs": 1, "most": [{"index": 6, "fallbacks": 3}],
                                                   "restarted_runs": 1}
    assert s["failed_runs"] == [{"index": 7, "error": "ValueError: boom"}]
    worst = worst_runs(rows, 3)
    assert [(w["index"], w["why"]) for w in worst] == [(1, "false evidence"), (2, "miss"), (5, "miss")]
    # the CPU split: medians over the completed rows that recorded it (rows of older code did not)
    for i, r in enumerate(rows[:3]):
        r.update({"cpu_time_s": 10.0 + i, "uw_loop_cpu_s": 3.0 * i, "sp_setup_cpu_s": 0.5 - 0.2 * min(i, 1),
                  "sp_controller_reused": i > 0})
    cpu = summarise(rows, 8, man)["cpu_per_run_s"]
    assert cpu["runs"] == 3 and cpu["total"] == 11.0 and cpu["underwater"]["loop"] == 3.0
    assert cpu["space"]["setup"] == 0.3 and cpu["space"]["loop"] is None
    assert cpu["space"]["setup_fresh"] == 0.5 and cpu["space"]["setup_reused"] == 0.3
    assert cpu["underwater"]["setup_fresh"] is None


def test_the_summary_bins_runs_by_the_delivered_scale_too() -> None:
    """A drift that never reaches its peak delivers less than s, the tether adds to it: the rows' delivered scale
    re-bins the runs (the last bin is open above: delivered may exceed max_scale)."""
    man = {"mission": "m", "alpha": 1.0, "rho": 0.25, "hash": "h", "options": CampaignOptions().as_dict()}
    rows = [_row(0, "PASS", "satisfied", 0.8, uw_delivered_scale=0.4, sp_delivered_scale=0.8),
            _row(1, "FAIL", "satisfied", 1.2, uw_delivered_scale=1.3, sp_delivered_scale=1.2),
            _row(2, "FAIL", "violated", 1.9, uw_delivered_scale=2.3, sp_delivered_scale=1.9),
            _row(3, "PASS", "satisfied", 0.0, uw_delivered_scale=0.05, sp_delivered_scale=0.0)]
    s = summarise(rows, 4, man)
    assert [b["runs"] for b in s["by_scale"]] == [1, 1, 1, 1]  # sampled: 0.0 | 0.8 | 1.2 | 1.9 (bins of 0.5)
    assert [b["runs"] for b in s["by_delivered_scale"]] == [2, 0, 1, 1]  # delivered: 0.05, 0.4 | — | 1.3 | 2.3
    assert s["by_delivered_scale"][-1]["open_above"] and not s["by_delivered_scale"][0]["open_above"]
    uw = s["delivered"]["underwater"]  # ratios over s > 0: 0.5, 1.0833, 1.2105
    assert uw["runs"] == 3 and uw["median_ratio"] == pytest.approx(1.3 / 1.2)
    assert s["delivered"]["space"]["median_ratio"] == pytest.approx(1.0)
    assert summarise([_row(0, "PASS", "satisfied", 0.5)], 1, man)["by_delivered_scale"] == []  # older rows


# --- the directory ------------------------------------------------------------------------------------------


def test_campaign_directory_lock_manifest_rows_and_table(tmp_path: Path) -> None:
    out = tmp_path / "c"
    man = {"mission": "m", "mission_sha256": "a", "plan_sha256": "b", "options": {"seed": 0}, "hash": "x1"}
    with resumable_dir(out, command="campaign", kind_file="campaign.json") as root:
        with pytest.raises(SpacevalError, match="another spaceval process"):  # a second writer is refused
            with resumable_dir(out, command="campaign", kind_file="campaign.json"):
                pass
        store = CampaignStore(root)
        assert store.open(man) is False
        store.write_row({"index": 1, "status": "ok", "x": 0.5, "v": [1, 2]})
        store.write_row({"index": 0, "status": "error", "error": "E", "x": math.inf})
    assert '"complete": true' in (out / ".spaceval").read_text()
    with resumable_dir(out, command="campaign", kind_file="campaign.json") as root:
        store = CampaignStore(root)
        assert store.open(man) is True
        rows = store.rows()
        assert sorted(rows) == [0, 1] and rows[0]["x"] == math.inf
        store.write_table(list(rows.values()))
        back = read_table(root / "runs.parquet")
        assert [r["index"] for r in back] == [0, 1] and back[1]["v"] == "[1, 2]" and back[0]["x"] == math.inf
        with pytest.raises(SpacevalError, match=r"other settings \(differs in: options.seed"):
            store.open({**man, "options": {"seed": 1}, "hash": "x2"})
        # before planning (no plan hash yet): the same mission and options pass, others are refused
        store.precheck({"mission": "m", "mission_sha256": "a", "options": {"seed": 0}})
        with pytest.raises(SpacevalError, match=r"differs in: mission_sha256, options.seed\)"):
            store.precheck({"mission": "m", "mission_sha256": "c", "options": {"seed": 1}})
    (tmp_path / "plain").mkdir()
    (tmp_path / "plain" / "mine.txt").write_text("keep")
    with pytest.raises(SpacevalError, match="not written by spaceval"):
        with resumable_dir(tmp_path / "plain", command="campaign", kind_file="campaign.json"):
            pass
    other = tmp_path / "validate_out"
    other.mkdir()
    (other / ".spaceval").write_text("{}")
    (other / "summary.json").write_text("{}")
    with pytest.raises(SpacevalError, match="another command"):
        with resumable_dir(other, command="campaign", kind_file="campaign.json"):
            pass
    assert dataclasses.is_dataclass(CampaignOptions())


@pytest.mark.parametrize("platform", ["atmos", "bluerov2_heavy"])
def test_compiled_blocks_with_an_added_wrench_and_a_fault_equal_the_step_by_step_plant(platform: str) -> None:
    """The plants' compiled controller-period blocks carry the added wrench and the fault exactly as the per-tick
    Python path does (which the Newton test above checks)."""
    from spaceval.sim import disturbance_plant_config
    from spaceval.sim.config import ThrusterConfig as TC

    p = load_platform(platform)
    amp = tuple(0.4 * p.D_bar[j] * e for j, e in enumerate((1.0, -0.5, 0.3, 0.2, -0.2, 0.7)))
    wrench = WrenchProfileConfig("switching", amp, switch_times_s=(0.8, 1.7, math.inf, math.inf))
    fault = ThrusterFaultConfig("stuck_on", thruster=3, t_start_s=1.23, factor=0.3)
    cfg = disturbance_plant_config(platform, alpha=1.0, scale=0.5, seed=0, thrusters=TC(fault=fault))
    cfg = dataclasses.replace(cfg, wrench=wrench)
    fast, slow = make_plant(cfg), make_plant(cfg)
    slow.compiled_step = False
    slow._inline_sensor = False
    x0 = np.concatenate([[1.5, 0.0, 0.0 if p.planar else -0.5], [1.0, 0.0, 0.0, 0.0], np.zeros(6)])
    fast.reset(x0, 4)
    slow.reset(x0, 4)
    rng = np.random.default_rng(2)
    for _ in range(50):  # 2.5 s in blocks of 5 ticks: two switches and the fault's start inside blocks
        u = 0.3 * rng.uniform(-1.0, 1.0, 6)
        a, b = fast.advance(u, 5), slow.advance(u, 5)
        np.testing.assert_allclose(a.x, b.x, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(a.thruster_forces, b.thruster_forces)
        np.testing.assert_allclose(a.disturbance, b.disturbance, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.disturbance_equivalent, b.disturbance_equivalent, rtol=0, atol=1e-9)
    assert fast.thrusters.fault_active
    assert np.abs(a.disturbance - slow._external_disturbance(slow.state, slow.t)).max() > 0.1 * max(amp)


# --- a worker's controller pool ----------------------------------------------------------------------------


def test_a_pooled_controller_flies_the_same_run_as_a_fresh_build() -> None:
    """A worker reuses its NMPCs (reset between runs): run 1 flown after run 0 with the pooled controllers gives
    exactly the row of run 1 flown with fresh ones."""
    from spaceval.campaign.driver import context
    from spaceval.campaign.execute import TIMING_COLUMNS, run_sample, scenarios
    from spaceval.validation.scenario import ControllerPool

    ctx = context(load_mission(SMALL), CampaignOptions(seed=3, preroll_s=0.5))
    s0, s1 = (sample_run(ctx.options, i, ctx.mission, ctx.underwater, ctx.space) for i in (0, 1))
    pool = ControllerPool()
    run_sample(ctx, s0, pool)
    assert (pool.built, pool.reused) == (2, 0)  # one NMPC per robot, back in the pool
    pooled = run_sample(ctx, s1, pool)
    assert (pool.built, pool.reused) == (2, 2)
    fresh = run_sample(ctx, s1, None)
    assert fresh["uw_verdict"] in ("PASS", "FAIL", "UNDECIDED") and np.isfinite(fresh["sp_robustness"])
    assert {k: v for k, v in pooled.items() if k not in TIMING_COLUMNS} == \
        {k: v for k, v in fresh.items() if k not in TIMING_COLUMNS}
    # a controller in use is out of the pool: two at once for the same key are two objects
    sc = scenarios(ctx, s0)[1]
    assert fresh["uw_controller_reused"] is False and pooled["uw_controller_reused"] is True
    (k1, c1, r1), (k2, c2, r2) = pool.take(sc), pool.take(sc)
    assert k1 == k2 and c1 is not c2 and (r1, r2) == (True, False) and pool.built == 3


# --- the saved plan a resume reads ---------------------------------------------------------------------------


def test_the_saved_plan_certification_and_mapping_read_back_exactly_and_mismatches_name_their_field(
        tmp_path: Path) -> None:
    """save_prepared → load_prepared gives the same plan, certification and mapping (the plan hash a campaign's
    manifest records, the mapping's every field, the certification's dict); a mapping made for another robot, a
    missing mapping file and a plan of another mission are refused, each naming its file and field."""
    import json
    import shutil

    from spaceval.campaign.store import plan_digest
    from spaceval.jsonio import to_json
    from spaceval.validation.pipeline import load_prepared, prepare, save_prepared

    mission = load_mission(SMALL)
    prep = prepare(mission)
    d = save_prepared(prep, tmp_path / "plan")
    back = load_prepared(d, mission)
    assert plan_digest(back) == plan_digest(prep)
    assert back.mapping.summary() == prep.mapping.summary()
    assert back.mapping.formula_underwater == prep.mapping.formula_underwater
    assert np.array_equal(back.mapping.scaling.inputs, prep.mapping.scaling.inputs)
    assert json.loads(to_json(back.certification.as_dict())) == json.loads(to_json(prep.certification.as_dict()))
    assert back.plan_source == str(d / "plan.npz")

    other = tmp_path / "other"
    shutil.copytree(d, other)
    meta = json.loads((other / "mapping.json").read_text())
    meta["platform"] = "some_other_rov"
    (other / "mapping.json").write_text(json.dumps(meta))
    with pytest.raises(SpacevalError, match="mapping was made for platform 'some_other_rov'") as e:
        load_prepared(other, mission)
    assert e.value.where.endswith("mapping.json")
    (other / "underwater_plan.npz").unlink()
    with pytest.raises(SpacevalError, match="no mapping here") as e:
        load_prepared(other, mission)
    assert e.value.where.endswith("underwater_plan.npz")
    planar = load_mission(ROOT / "missions" / "planar.yaml")
    with pytest.raises(SpacevalError, match="the plan is for mission") as e:
        load_prepared(d, planar)
    assert e.value.where.endswith("plan.npz")


def test_faults_matched_by_authority() -> None:
    """``fault_match='authority'``: the underwater thruster is the one whose loss leaves the closest share of the
    inscribed force/torque envelope radii to the space thruster's (the BlueROV2's horizontal thrusters for any
    of ATMOS's: ATMOS keeps 0.50 / 0.75, a horizontal one leaves the BlueROV2 0.44 / 0.81, a vertical one 1.0 /
    0.63); ``index`` (the default) keeps the same index and the manifests of older campaigns."""
    from spaceval.campaign.sampling import authority_losses, fault_thruster
    from spaceval.geometry.envelope import compute_envelopes

    atmos, rov = load_platform("atmos"), load_platform("bluerov2_heavy")
    la, lr = authority_losses(atmos), authority_losses(rov)
    assert la.shape == (8, 2) and np.allclose(la, [0.5, 0.75])
    vertical = [i for i in range(8) if abs(rov.thrusters.directions[i][2]) > 0.9]
    assert len(vertical) == 4 and np.allclose(lr[vertical, 0], 1.0) and np.all(lr[vertical, 1] < 0.7)
    horizontal = [i for i in range(8) if i not in vertical]
    assert np.all(lr[horizontal, 0] < 0.5)
    # one entry by hand: the envelope with thruster 0 off, against the full one
    thr = rov.thrusters
    lo, hi = np.array(thr.min, float), np.array(thr.max, float)
    lo[0] = hi[0] = 0.0
    e = compute_envelopes(dataclasses.replace(rov, thrusters=dataclasses.replace(thr, min=lo, max=hi)))
    assert lr[0, 0] == pytest.approx(e.force.radius / compute_envelopes(rov).force.radius)
    mission = load_mission(ROOT / "missions" / "planar.yaml")
    seen = set()
    for i in range(60):
        s = sample_run(CampaignOptions(seed=1), i, mission, rov, atmos)
        j_sp = fault_thruster(s, atmos, "space", match="authority")
        j_index = fault_thruster(s, rov, "underwater", atmos, "index")
        j_auth = fault_thruster(s, rov, "underwater", atmos, "authority")
        assert j_sp == j_index == min(int(s.fault_thruster_u * 8), 7)
        assert j_auth in horizontal
        seen.add(j_auth)
        if s.fault != "none":
            o, _ = plant_options(s, "underwater", rov, 1.0, 80.0, 5.0, space=atmos, fault_match="authority")
            assert o["thrusters"].fault.thruster == j_auth
    assert seen == set(horizontal)  # the ties are split by u, not always the first
    assert "fault_match" not in CampaignOptions().as_dict()
    assert CampaignOptions(fault_match="authority").as_dict()["fault_match"] == "authority"
    with pytest.raises(SpacevalError, match="fault_match"):
        CampaignOptions(fault_match="nearest")


def test_a_runs_solver_notes_go_to_its_row_not_to_the_log(monkeypatch, caplog) -> None:
    """A campaign run's NMPC notes of failed or restarted solves (counted in the row) are not logged from the thread
    that flies it; its other NMPC warnings are, other threads' notes are, and so are its own once the run is over."""
    import logging
    import threading
    from types import SimpleNamespace

    from spaceval.campaign import execute
    from spaceval.control.nmpc import COUNTED_IN_SUMMARY

    nmpc_log = logging.getLogger("spaceval.control.nmpc")
    monkeypatch.setattr(execute, "sample_run", lambda *a: SimpleNamespace(row=lambda: {}))
    ctx = SimpleNamespace(options=None, mission=None, underwater=None, space=None)

    def note(msg: str) -> None:
        nmpc_log.warning(msg, extra=COUNTED_IN_SUMMARY)

    def runner(ctx, sample):
        note("NMPC solve failed in the run")
        nmpc_log.warning("non-finite disturbance estimate in the run")  # not counted in the row: logged
        t = threading.Thread(target=lambda: note("NMPC solve failed in another thread"))
        t.start()
        t.join()
        return {"uw_solver_restarts": 1}

    with caplog.at_level(logging.WARNING, logger="spaceval.control.nmpc"):
        row = execute.execute_run(ctx, 0, runner=runner)
        note("NMPC solve failed after the run")
    assert row["status"] == "ok" and row["uw_solver_restarts"] == 1
    assert [r.getMessage() for r in caplog.records] == ["non-finite disturbance estimate in the run",
                                                        "NMPC solve failed in another thread",
                                                        "NMPC solve failed after the run"]
