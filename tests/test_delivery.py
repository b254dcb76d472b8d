"""A disturbance scale that means what it says: the delivered peak, its calibration, the current's heading, and
the verdict's reason codes."""

from __future__ import annotations

import json
import math
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from spaceval.cli import main
from spaceval.errors import SpacevalError
from spaceval.mission import load_mission, parse_mission
from spaceval.mission.environment import CurrentSpec
from spaceval.report.writer import validate
from spaceval.sim.runner import RunLog, Stream
from spaceval.validation.delivery import calibrate, fixed_heading, track_heading
from spaceval.validation.metrics import DisturbanceCheck, delivered_scale, verdict_reason
from spaceval.validation.pipeline import ValidateOptions, prepare
from spaceval.validation.scenario import Knots

from .conftest import ROOT

PLANAR = ROOT / "missions" / "planar.yaml"
SLUGGISH = str(ROOT / "examples" / "controllers" / "sluggish.py") + ":make"
AXES = ("Fx", "Fy", "Fz", "tx", "ty", "tz")


@pytest.fixture(scope="module")
def prepared():
    return prepare(load_mission(PLANAR), ValidateOptions(nonlinear_certificate=False))


def _run(prepared, out: Path, **kw):
    opts = ValidateOptions(nonlinear_certificate=False, figures=False, **{"logs": False, **kw})
    return validate(PLANAR, out, opts, prepared=prepared)


# --- the delivered peak -------------------------------------------------------------------------------------


def test_delivered_scale_is_the_box_norm_peak_of_d_true() -> None:
    t = np.linspace(0.0, 10.0, 101)
    d = np.zeros((101, 6))
    d[:, 0] = 3.0 * np.sin(t)            # peak 3 N on Fx
    d[40, 1] = -5.0                      # a single sample of −5 N on Fy
    d[:, 5] = 0.2                        # 0.2 N·m on τz
    D = np.array([10.0, 10.0, 10.0, 1.0, 1.0, 0.0])  # τz has no bound: left out
    r = delivered_scale(t, d, D, alpha=0.5, requested=1.0)
    assert r.per_axis["Fx"] == pytest.approx(np.abs(3.0 * np.sin(t)).max() / 5.0)
    assert r.per_axis["Fy"] == pytest.approx(1.0) and r.delivered == pytest.approx(1.0)
    assert r.peak_axis == "Fy" and r.peak_time_s == pytest.approx(t[40])
    assert "tz" not in r.per_axis and r.peak["tz"] == pytest.approx(0.2)
    assert r.error == pytest.approx(0.0)


def test_a_calibrated_validation_delivers_S_within_3_percent(prepared, tmp_path: Path) -> None:
    """The promise, checked against an independent computation from the logged d_true (the NPZ log read with
    NumPy alone, the norm written out here)."""
    S = 1.0
    s = _run(prepared, tmp_path, disturbance_scale=S, logs=True)
    alpha = s["alpha"]
    for role, D in (("underwater", prepared.mission.underwater.D_bar), ("space", prepared.mission.space.D_bar)):
        dl = s[role]["delivered"]
        with np.load(tmp_path / f"{role}.npz", allow_pickle=False) as z:
            t, d_true = z["plant/t"], z["plant/d_true"]
        assert t[0] >= -1e-9  # the mission only: the pre-roll is not in the log
        mine = {}
        for j, ax in enumerate(AXES):
            if D[j] > 0:
                mine[ax] = max(abs(float(v)) for v in d_true[:, j]) / (alpha * float(D[j]))
        assert dl["per_axis"] == pytest.approx(mine, rel=1e-9)
        assert dl["delivered"] == pytest.approx(max(mine.values()), rel=1e-9)
        assert abs(max(mine.values()) / S - 1.0) <= 0.03, (role, mine)
        assert dl["calibrated"] and dl["converged"] and dl["requested"] == S
        assert 1 <= len(dl["iterations"]) <= 6
        assert dl["iterations"][-1]["delivered"] == pytest.approx(dl["delivered"])
    # the planar floor's peak lies where the robot does not go: sized over the floor it delivered too little
    assert s["space"]["delivered"]["iterations"][0]["delivered"] < 0.9 * S


def test_without_calibration_the_delivered_scale_is_measured_and_said(prepared, tmp_path: Path) -> None:
    s = _run(prepared, tmp_path, disturbance_scale=1.0, calibrate=False)
    for role in ("underwater", "space"):
        dl = s[role]["delivered"]
        assert dl["calibrated"] is False and len(dl["iterations"]) == 1
        assert dl["iterations"][0]["sizing_scale"] == 1.0
    assert s["space"]["delivered"]["delivered"] < 0.9  # the trap the calibration removes


@dataclass(frozen=True)
class _Platform:
    D_bar: np.ndarray


@dataclass(frozen=True)
class _Sc:
    scale: float
    role: str = "underwater"
    alpha: float = 1.0
    platform: _Platform = _Platform(np.ones(6))
    requested_scale: float | None = 1.0  # a plant that asks for a scale (None: nominal)


def _fake_fly(response):
    def fly(sc: _Sc) -> RunLog:
        t = np.linspace(0.0, 1.0, 11)
        d = np.zeros((11, 6))
        d[5, 0] = response(sc.scale)
        return RunLog({}, {"plant": Stream(t, {"d_true": d}, 10.0)})
    return fly


def test_calibration_converges_on_an_affine_response_and_says_when_it_cannot() -> None:
    flown = []

    def response(s: float) -> float:  # delivered = 0.6 s + 0.15 (the tether's offset), unknown to calibrate
        flown.append(s)
        return 0.6 * s + 0.15

    cal = calibrate(lambda s: _Sc(s), 1.2, _fake_fly(response), tol=0.01)
    assert cal.converged and abs(cal.delivered.delivered / 1.2 - 1) <= 0.01
    assert len(flown) <= 4 and cal.scenario.requested_scale == 1.2
    assert cal.iterations[0] == (1.2, pytest.approx(0.87))
    # a response that does not follow the scale (the tether alone exceeds S): not converged, and warned
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        cal = calibrate(lambda s: _Sc(s), 0.2, _fake_fly(lambda s: 0.5), tol=0.01, max_iter=3)
    assert not cal.converged and len(cal.iterations) == 3
    assert any("could not be delivered" in str(w.message) for w in caught)
    with pytest.raises(SpacevalError):
        calibrate(lambda s: _Sc(s), 1.0, _fake_fly(lambda s: s), tol=0.0)


# --- the current's heading ------------------------------------------------------------------------------------


def _knots_along(angle: float) -> Knots:
    s = np.linspace(0.0, 3.0, 7)
    pos = np.column_stack([s * math.cos(angle), s * math.sin(angle), np.zeros(7)])
    pos[3, :2] += 0.05 * np.array([-math.sin(angle), math.cos(angle)])  # a kink off the line
    z = np.zeros((7, 3))
    q = np.tile([1.0, 0.0, 0.0, 0.0], (7, 1))
    return Knots(s, pos, z, q, z)


@pytest.mark.parametrize("deg", [0.0, 30.0, 135.0, -100.0])
def test_along_and_cross_track_follow_the_plans_direction_of_travel(deg: float) -> None:
    k = _knots_along(math.radians(deg))
    along = math.degrees(track_heading(k))
    assert math.isclose((along - deg + 180) % 360 - 180, 0.0, abs_tol=1.0)
    cross = math.degrees(fixed_heading(CurrentSpec(heading="cross-track"), k))
    assert math.isclose((cross - deg - 90 + 180) % 360 - 180, 0.0, abs_tol=1.0)
    assert fixed_heading(CurrentSpec(heading=45.0), k) == pytest.approx(math.radians(45.0))
    assert fixed_heading(CurrentSpec(heading="adversarial"), k) is None


def test_a_cross_track_current_flows_across_the_plan(prepared, tmp_path: Path) -> None:
    from dataclasses import replace

    s = _run(prepared, tmp_path, disturbance_scale=0.5, space_run=False,
             current=replace(prepared.mission.current, heading="cross-track"))
    cur = s["inputs"]["current"]
    along = math.degrees(track_heading(Knots.from_mapping(prepared.mapping)))
    assert cur["heading_mode"] == "cross-track"
    assert math.isclose((cur["heading_deg"] - along - 90 + 180) % 360 - 180, 0.0, abs_tol=1e-6)
    v = s["underwater"]["plant_config"]["current"]["velocity_w"]
    assert math.isclose(math.degrees(math.atan2(v[1], v[0])) % 360, cur["heading_deg"] % 360, abs_tol=1e-6)
    assert abs(s["underwater"]["delivered"]["delivered"] / 0.5 - 1) <= 0.03


def test_the_adversarial_heading_is_the_worst_of_the_search(prepared, tmp_path: Path) -> None:
    from dataclasses import replace

    spec = replace(prepared.mission.current, heading="adversarial", search_headings=4)
    s = _run(prepared, tmp_path, disturbance_scale=0.8, space_run=False, current=spec)
    trials = s["current_search"]
    assert [t["heading_deg"] for t in trials] == [0.0, 90.0, 180.0, 270.0]
    worst = min(trials, key=lambda t: (t["rho"], -t["delta"]))
    assert s["inputs"]["current"]["heading_deg"] == pytest.approx(worst["heading_deg"])
    assert s["inputs"]["current"]["heading_mode"] == "adversarial"
    assert len({round(t["rho"], 6) for t in trials}) > 1  # the heading matters


def test_the_mission_file_sets_the_current_and_bad_values_are_named(tmp_path: Path) -> None:
    text = PLANAR.read_text()
    m = parse_mission(text + "\nenvironment:\n  current: {heading: cross-track, variation: 0.3, periods_s: [20, 60]}\n",
                      str(tmp_path / "m.yaml"))
    assert m.current == CurrentSpec(heading="cross-track", variation=0.3, periods_s=(20.0, 60.0))
    for bad, what in (("{heading: sideways}", "heading"), ("{variation: 2}", "variation"),
                      ("{periods_s: [60, 20]}", "periods_s"), ("{speed: 1}", "speed")):
        with pytest.raises(SpacevalError) as e:
            parse_mission(text + f"\nenvironment:\n  current: {bad}\n", "m.yaml")
        assert "m.yaml" in str(e.value) and what in str(e.value)


def test_cli_current_heading_errors_are_one_line(capsys, tmp_path: Path) -> None:
    code = main(["validate", str(PLANAR), "-o", str(tmp_path / "o"), "--current-heading", "north-ish"])
    err = capsys.readouterr().err
    assert code == 2 and "--current-heading" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


# --- verdict reasons --------------------------------------------------------------------------------------------


def _check(inside: bool) -> DisturbanceCheck:
    return DisturbanceCheck(inside, None if inside else 12.5, None if inside else "Fy",
                            dict.fromkeys(AXES, 1.0), {a: (0.5 if inside else 1.3) for a in AXES}, np.ones(6))


@pytest.mark.parametrize("status, inside, code", [
    ("satisfied", True, "pass"), ("violated", True, "phi_violated"), ("satisfied", False, "premise_broken"),
    ("violated", False, "both"), ("boundary", True, "boundary"), ("boundary", False, "premise_broken")])
def test_each_verdict_has_its_reason_code(status: str, inside: bool, code: str) -> None:
    c, text = verdict_reason(status, _check(inside), 0.1 if status == "satisfied" else -0.1, "in(A) at t = 3 s")
    assert c == code
    if not inside:
        assert "Fy" in text and "12.50" in text
    if status == "violated":
        assert "in(A) at t = 3 s" in text


def test_reason_codes_on_runs_built_to_break_each_premise(prepared, tmp_path: Path) -> None:
    """Seed 0: the NMPC at S = 1.5 keeps φ_uw but meets more than α*·D (premise broken), at S = 2.5 it loses φ_uw
    too (both); the sluggish controller loses φ_uw at S = 0.3 with d̂ inside (violated under the premise)."""
    from spaceval.validation.controllers import ControllerSpec

    broken = _run(prepared, tmp_path / "a", disturbance_scale=1.5, space_run=False)["underwater"]
    assert (broken["verdict"], broken["reason_code"]) == ("FAIL", "premise_broken")
    assert broken["robustness"] > 0 and not broken["disturbance_within_bounds"]
    assert broken["first_exceedance_axis"] in broken["reason"]
    sluggish = {"underwater": ControllerSpec(SLUGGISH)}
    weak = _run(prepared, tmp_path / "b", disturbance_scale=0.3, space_run=False, controllers=sluggish)["underwater"]
    assert (weak["verdict"], weak["reason_code"]) == ("FAIL", "phi_violated")
    assert weak["robustness"] < 0 and weak["disturbance_within_bounds"]
    crit = weak["critical"]
    assert crit["formula"] in weak["reason"] and f"t = {crit['time']:.2f} s" in weak["reason"]
    assert crit["face"] in weak["reason"] and crit["value"] == pytest.approx(weak["robustness"])
    worse = _run(prepared, tmp_path / "c", disturbance_scale=2.5, space_run=False)["underwater"]
    assert (worse["verdict"], worse["reason_code"]) == ("FAIL", "both")
    assert worse["robustness"] < 0 and not worse["disturbance_within_bounds"]
    good = _run(prepared, tmp_path / "d", disturbance_scale=0.5, space_run=False)["underwater"]
    assert good["verdict"] == "PASS" and good["reason_code"] == "pass"
    summary = json.loads((tmp_path / "d" / "summary.json").read_text())
    assert summary["inputs"]["disturbance_scale"] == 0.5 and summary["inputs"]["spec_underwater"]
    assert summary["claim"]["underwater"]["Fx"] == pytest.approx(summary["alpha"] * prepared.mission.underwater.D_bar[0])
    assert "command_wall_time_s" not in summary  # only the CLI sets it (the Python API has no command)


def test_nominal_plants_and_S_0_ask_for_nothing(prepared, tmp_path: Path) -> None:
    """A nominal plant has no disturbance to deliver and S = 0 asks for none: no error, no convergence claimed."""
    s = _run(prepared, tmp_path / "n", nominal_plants=True, space_run=False)
    dl = s["underwater"]["delivered"]
    assert dl["requested"] is None and dl["delivered"] == 0.0 and dl["error"] is None and dl["converged"] is None
    assert dl["peak_axis"] is None and s["inputs"]["current"] is None and s["inputs"]["calibrated"] is False
    s = _run(prepared, tmp_path / "z", disturbance_scale=0.0, space_run=False)
    dl = s["underwater"]["delivered"]
    assert dl["requested"] == 0.0 and dl["error"] is None and dl["converged"] is None and not dl["calibrated"]
    assert 0 < dl["delivered"] < 0.2  # the tether alone
    from spaceval.cli.output import delivered_text

    assert "S = 0" in delivered_text(dl) and "%" not in delivered_text(dl)


def test_the_command_prints_and_records_its_own_wall_time(tmp_path: Path, capsys) -> None:
    """`validate` printed "wall time 2.0 s" for an 8.4 s command: the printed time is the command's own."""
    import time

    t0 = time.perf_counter()
    code = main(["validate", str(PLANAR), "-o", str(tmp_path / "o"), "--no-space-run", "--quiet",
                 "--disturbance-scale", "0.3"])
    took = time.perf_counter() - t0
    assert code == 0
    out = capsys.readouterr().out
    printed = float(next(line.split()[2] for line in out.splitlines() if line.startswith("wall time")))
    s = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert s["wall_time_s"] <= s["command_wall_time_s"] <= printed <= took + 0.05
    assert printed >= 0.8 * took  # the plan, both runs and the report's writing are in it
