"""The validation job end to end on the planar mission: the verdict follows the disturbances."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from spaceval.cli import main
from spaceval.errors import SpacevalError
from spaceval.mission import load_mission
from spaceval.report.log_io import read_mcap, read_npz
from spaceval.report.writer import validate, write_outputs
from spaceval.validation.judge import judge
from spaceval.validation.pipeline import ValidateOptions, prepare, run_validation

from .conftest import ROOT

PLANAR = ROOT / "missions" / "planar.yaml"


@pytest.fixture(scope="module")
def prepared():
    return prepare(load_mission(PLANAR), ValidateOptions(nonlinear_certificate=False))


def _run(prepared, tmp_path: Path, **kw):
    opts = ValidateOptions(nonlinear_certificate=False, figures=False, logs=False, **kw)
    return validate(PLANAR, tmp_path, opts, prepared=prepared)


def test_strong_current_fails_with_exceedance_time(prepared, tmp_path: Path) -> None:
    s = _run(prepared, tmp_path, disturbance_scale=1.5, space_run=False)
    uw = s["underwater"]
    assert uw["verdict"] == "FAIL"
    assert uw["disturbance_within_bounds"] is False
    assert uw["first_exceedance_s"] is not None and uw["first_exceedance_s"] >= 0
    assert "left α*·D" in uw["reason"]
    assert max(uw["disturbance"]["peak_ratio"].values()) > 1.0


def test_moderate_disturbances_pass_on_both_platforms(prepared, tmp_path: Path) -> None:
    s = _run(prepared, tmp_path, disturbance_scale=0.5)
    for name in ("underwater", "space"):
        r = s[name]
        assert r["verdict"] == "PASS", (name, r["reason"])
        assert r["satisfied"] and r["robustness"] > 0 and r["disturbance_within_bounds"]
        assert r["robustness_knots"] > 0 and r["delta"] < 2 * s["rho"]
        assert r["solver"]["fallbacks"] == 0
    assert set(s) >= {"alpha", "rho", "underwater", "space"}
    for key in ("delta", "robustness", "satisfied", "disturbance_within_bounds", "first_exceedance_s", "verdict",
                "plant"):
        assert key in s["underwater"] and key in s["space"]


def test_nominal_plant_tracks_closely_and_estimates_no_disturbance(prepared, tmp_path: Path) -> None:
    s = _run(prepared, tmp_path, nominal_plants=True)
    for name in ("underwater", "space"):
        r = s[name]
        # no mismatch, no disturbance, no noise: only the NMPC's tracking error of the knot plan remains
        assert r["delta"] < 0.06, (name, r["delta"])
        assert max(r["disturbance"]["peak_ratio"].values()) < 0.05
        assert r["verdict"] == "PASS"


def test_a_seed_reproduces_a_run_exactly(prepared, tmp_path: Path) -> None:
    a = _run(prepared, tmp_path / "a", seed=7, space_run=False)
    b = _run(prepared, tmp_path / "b", seed=7, space_run=False)
    c = _run(prepared, tmp_path / "c", seed=8, space_run=False)
    for key in ("delta", "robustness", "robustness_knots"):
        assert a["underwater"][key] == b["underwater"][key]
    assert a["underwater"]["disturbance"] == b["underwater"]["disturbance"]
    assert a["underwater"]["delta"] != c["underwater"]["delta"]


def test_report_and_logs(prepared, tmp_path: Path) -> None:
    opts = ValidateOptions(nonlinear_certificate=False, disturbance_scale=0.5)
    result = run_validation(prepared.mission, opts, prepared=prepared)
    s = write_outputs(result, tmp_path)
    for f in ("index.html", "summary.json", "underwater.png", "space.png", "underwater.mcap", "space.mcap",
              "underwater.npz", "plan/plan.csv", "plan/summary.json", "plan/mapping.json", "plan/plan.png"):
        assert (tmp_path / f).exists(), f
    assert sorted(s["files"]) == sorted(str(p.relative_to(tmp_path)) for p in tmp_path.rglob("*") if p.is_file())
    html = (tmp_path / "index.html").read_text()
    assert s["underwater"]["verdict"] in html and "Paper versus this run" in html
    log = read_npz(tmp_path / "underwater.npz")
    assert log.plant.t[0] == pytest.approx(0.0) and log.plant.t[-1] >= s["t_f_underwater"] - 0.011
    mc = read_mcap(tmp_path / "underwater.mcap")
    assert mc  # channels with messages
    on_disk = json.loads((tmp_path / "summary.json").read_text())
    assert on_disk["underwater"]["verdict"] == s["underwater"]["verdict"]
    assert np.isfinite(on_disk["alpha"])
    # a recorded log is judged exactly like the fresh one (judge reads only the log and the scenario)
    for role in ("underwater", "space"):
        run = result.runs[role]
        again = judge(run.scenario, read_npz(tmp_path / f"{role}.npz"))
        fresh = run.verdict.as_dict()
        for key in ("delta", "robustness", "robustness_knots", "satisfied", "verdict", "disturbance", "reason"):
            assert again.as_dict()[key] == fresh[key], (role, key)
        assert on_disk[role]["delta"] == fresh["delta"]


def test_cli_validate_bad_input(capsys, tmp_path: Path) -> None:
    assert main(["validate", str(PLANAR), "-o", str(tmp_path), "--disturbance-scale", "-1"]) == 2
    assert "disturbance-scale" in capsys.readouterr().err
    assert main(["validate", str(tmp_path / "none.yaml"), "-o", str(tmp_path)]) == 2
    assert "file not found" in capsys.readouterr().err


def test_controllers_see_the_filtered_velocity_by_default(prepared, tmp_path: Path) -> None:
    """With the EKF's twist (default) the space NMPC's commands chatter far less than on differentiated poses."""
    chatter = {}
    for cv in ("estimate", "measured"):
        opts = ValidateOptions(nonlinear_certificate=False, figures=False, logs=True, controller_velocity=cv)
        validate(PLANAR, tmp_path / cv, opts, prepared=prepared)
        u = read_npz(tmp_path / cv / "space.npz").control["u"]
        chatter[cv] = float(np.abs(np.diff(u[:, :2], axis=0)).mean())
    assert chatter["estimate"] < 0.5 * chatter["measured"]
    with pytest.raises(SpacevalError, match="controller_velocity"):
        ValidateOptions(controller_velocity="psychic")


def test_a_space_platform_without_a_plant_is_refused_before_any_work(capsys, tmp_path: Path) -> None:
    """A 3-D space platform without an orbit block has no truth plant (the Basilisk plant needs the orbit)."""
    plat = (ROOT / "src" / "spaceval" / "platforms" / "data" / "cubesat.yaml").read_text()
    lines = plat.splitlines()
    i = lines.index("orbit:")
    (tmp_path / "noorbit.yaml").write_text("\n".join(lines[:i] + lines[i + 2:]) + "\n")
    mission = (ROOT / "missions" / "inspection3d.yaml").read_text()
    mission = mission.replace("space: cubesat", f"space: {tmp_path / 'noorbit.yaml'}")
    assert f"space: {tmp_path / 'noorbit.yaml'}" in mission
    (tmp_path / "m3.yaml").write_text(mission)
    out = tmp_path / "out"
    assert main(["validate", str(tmp_path / "m3.yaml"), "-o", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "orbit block" in err and "--no-space-run" in err
    assert not (out / "plan").exists()


def _mission_copy(tmp_path: Path, name: str, old: str | None = None, new: str | None = None) -> Path:
    text = PLANAR.read_text()
    if old is not None:
        assert old in text
        text = text.replace(old, new)
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    return path


def test_a_saved_plan_is_reused_certified_and_mapped_again(prepared, tmp_path: Path) -> None:
    from spaceval.planning.plan_io import write_plan

    write_plan(prepared.plan, tmp_path / "run" / "plan", prepared.mission)  # the layout `validate -o run` writes
    opts = ValidateOptions(nonlinear_certificate=False)
    again = prepare(prepared.mission, opts, saved_plan=tmp_path / "run")
    assert again.plan_source == str(tmp_path / "run" / "plan" / "plan.npz")
    np.testing.assert_array_equal(again.plan.X, prepared.plan.X)
    np.testing.assert_array_equal(again.mapping.scaling.t, prepared.mapping.scaling.t)
    np.testing.assert_array_equal(again.mapping.scaling.states, prepared.mapping.scaling.states)
    assert again.certification.certified == prepared.certification.certified
    assert [c.passed for c in again.certification.checks] == [c.passed for c in prepared.certification.checks]


def test_a_saved_plan_of_another_mission_is_refused(prepared, capsys, tmp_path: Path) -> None:
    from spaceval.planning.plan_io import write_plan

    write_plan(prepared.plan, tmp_path / "p", prepared.mission)
    opts = ValidateOptions(nonlinear_certificate=False)
    cases = [
        (_mission_copy(tmp_path, "renamed", "name: planar", "name: planar2"), "is for mission 'planar'"),
        (_mission_copy(tmp_path, "rot", "rotation_weight: 1.0", "rotation_weight: 2.0"),
         r"other planner options \(rotation_weight"),
        (_mission_copy(tmp_path, "moved", "A:  {center: [2.25, -0.5,", "A:  {center: [2.20, -0.5,"),
         "another version of the mission"),
    ]
    for path, match in cases:
        with pytest.raises(SpacevalError, match=match):
            prepare(load_mission(path), opts, saved_plan=tmp_path / "p")
    with pytest.raises(SpacevalError, match=r"other planner options \(mode"):
        prepare(prepared.mission, ValidateOptions(planner_mode="weighted"), saved_plan=tmp_path / "p")
    # the command line: a one-line error, exit code 2, nothing written
    out = tmp_path / "out"
    assert main(["validate", str(cases[0][0]), "-o", str(out), "--plan", str(tmp_path / "p"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "is for mission 'planar'" in err and "plan.npz" in err and "Traceback" not in err
    assert main(["validate", str(PLANAR), "-o", str(out), "--plan", str(tmp_path / "none"), "--quiet"]) == 2
    assert "no plan.npz here" in capsys.readouterr().err
    assert not out.exists()


def test_the_underwater_current_is_sized_on_the_mapped_plan(prepared) -> None:
    """The scenario sizes the current on the reference the robot will fly (the *underwater* plan): along it the
    current adds S·α*·D̄ at its peak (oracle: the plant's vehicle model built with that constant current)."""
    from spaceval.models.quaternion import quat_to_rotmat
    from spaceval.sim import make_plant
    from spaceval.validation.scenario import plan_states, underwater_scenario

    S = 0.7
    sc = underwater_scenario(prepared.mission, prepared.mapping, prepared.plan.alpha, S)
    notes = dict(sc.plant.notes)
    assert notes["current_sized_on"] == "plan"
    X = plan_states(sc.knots, sc.feedforward, sc.corner_tol, sc.rates)
    assert sc.knots.t[-1] == prepared.mapping.scaling.t[-1]  # the underwater plan (80.2 s), not the space one
    assert X.shape[0] == int(np.ceil(sc.knots.t[-1] * sc.rates.control_hz)) + 1  # all of it, at the control rate
    plant = make_plant(sc.plant, sc.platform)
    vc = np.asarray(sc.plant.current.velocity_w) * (1 + sc.plant.current.variation)  # the peak speed
    wet = plant.model.with_current(vc)
    peak = np.zeros(6)
    for x in X:
        d = np.asarray(wet.drift_wrench(x)).ravel() - np.asarray(plant.model.drift_wrench(x)).ravel()
        d[:3] = np.asarray(quat_to_rotmat(x[3:7])) @ d[:3]
        peak = np.maximum(peak, np.abs(d))
    ratio = peak / sc.platform.D_bar
    assert ratio.max() == pytest.approx(S * prepared.plan.alpha, rel=1e-6)
