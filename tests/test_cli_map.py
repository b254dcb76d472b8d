"""`spaceval plan` then `spaceval map` on the planar mission: files, keys, certification; bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from spaceval.cli import main
from spaceval.mission import load_mission
from spaceval.planning.planner import alpha_cap_value

from .conftest import ROOT

PLANAR = ROOT / "missions" / "planar.yaml"


@pytest.fixture(scope="module")
def planned(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("plan")
    assert main(["plan", str(PLANAR), "-o", str(out), "--quiet", "--no-nonlinear"]) == 0
    return out


def test_map_writes_underwater_plan(planned: Path, capsys) -> None:
    capsys.readouterr()
    assert main(["map", str(planned), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    for key in ("dt_space", "dt_underwater", "t_f_space", "t_f_underwater", "speedup", "alpha",
                "alpha_underwater", "rho_underwater"):
        assert key in data
    assert data["certified"] is True
    assert data["alpha_underwater"] == pytest.approx(data["alpha"], rel=0.01)
    assert data["rho_underwater"] == pytest.approx(json.loads((planned / "summary.json").read_text())["rho"],
                                                   abs=1e-6)
    assert data["t_f_underwater"] == pytest.approx(data["dt_underwater"] * 50)
    on_disk = json.loads((planned / "mapping.json").read_text())
    assert on_disk["dt_underwater"] == data["dt_underwater"]
    header = (planned / "underwater_plan.csv").read_text().splitlines()[0].split(",")
    assert header[:7] == ["t", "x", "y", "z", "roll", "pitch", "yaw"]
    z = np.load(planned / "underwater_plan.npz")
    assert z["states"].shape == (51, 13) and z["inputs"].shape == (51, 6)
    assert np.all(z["inputs"][-1] == 0)


def test_map_spec_robustness_agrees_on_the_underwater_csv(planned: Path, capsys, tmp_path: Path) -> None:
    """The underwater plan CSV evaluated with φ_uw by the spec CLI gives ρ*: rebuild φ_uw as a mission file."""
    main(["map", str(planned), "--json"])
    data = json.loads(capsys.readouterr().out)
    text = PLANAR.read_text()
    import yaml

    m = yaml.safe_load(text)
    m["formula"] = data["formula_underwater"]
    m.pop("initial")
    m.pop("final")
    m["horizon"] = data["t_f_underwater"]
    m["dt"] = data["dt_underwater"]
    p = tmp_path / "uw.yaml"
    p.write_text(yaml.safe_dump(m))
    assert main(["spec", "robustness", str(p), "--trajectory", str(planned / "underwater_plan.csv"), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    # the mapping's ρ is the planner's specification's (G windows widened to whole knot steps), never above
    # φ_uw's on the same knots; the lexicographic plan keeps ρ* − 1e-7, so the two may differ by that much
    assert res["rho"] >= data["rho_underwater"] - 1e-9
    assert res["rho"] == pytest.approx(data["rho_underwater"], abs=2e-7)


def test_map_of_the_shipped_planar_plan_is_unchanged_and_silent(planned: Path, capsys) -> None:
    """75 → 80.2 s underwater (docs/planner.md): well within 3×, so `map` warns of nothing."""
    capsys.readouterr()
    assert main(["map", str(planned)]) == 0
    out, err = capsys.readouterr()
    assert "75 s -> 80.2 s" in out
    assert "warning" not in err
    assert json.loads((planned / "mapping.json").read_text())["warnings"] == []


def test_map_bad_input(tmp_path: Path, capsys) -> None:
    assert main(["map", str(tmp_path / "missing")]) == 2
    assert "not a directory" in capsys.readouterr().err
    assert main(["map", str(tmp_path)]) == 2
    assert "no summary.json" in capsys.readouterr().err
    (tmp_path / "summary.json").write_text("{not json")
    assert main(["map", str(tmp_path)]) == 2
    assert "not valid JSON" in capsys.readouterr().err


def test_underwater_alpha_cap_is_what_the_bluerov_can_hold_at_any_attitude() -> None:
    m3 = load_mission(ROOT / "missions" / "inspection3d.yaml")
    cap = alpha_cap_value(m3, m3.planner)
    # Fx face: (21 N − |W − B|) / (√3 · 10 N); W − B = 13.5·9.82 − 1000·9.82·0.0134 (von Benzon et al. 2022)
    w_minus_b = 13.5 * 9.82 - 1000 * 9.82 * 0.0134
    assert cap == pytest.approx((21 - abs(w_minus_b)) / (10 * np.sqrt(3)), rel=1e-6)
