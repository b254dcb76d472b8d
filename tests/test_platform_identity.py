"""One platform identity, end to end: a modified copy of the BlueROV2 file named by a mission is the robot that is
loaded, mapped, simulated and recorded (name, resolved file, SHA-256); a platform file changed after planning is
refused on reuse; and the underwater input set is U ∩ the thrusters' zonotope (checked against an LP oracle)."""

from __future__ import annotations

import hashlib
import itertools
import json
import shutil
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
from scipy.optimize import linprog

from spaceval.cli import main
from spaceval.errors import SpacevalError
from spaceval.geometry.input_set import box_scale, input_polytope
from spaceval.geometry.polytope import box_to_hrep
from spaceval.mapping.io import map_plan
from spaceval.mission import load_mission
from spaceval.platforms.loader import data_dir, load_platform
from spaceval.sim.registry import make_plant
from spaceval.validation.pipeline import ValidateOptions, load_prepared, prepare, save_prepared
from spaceval.validation.scenario import underwater_scenario

from .conftest import ROOT
from .test_cli_inputs import _fails

PLANAR = ROOT / "missions" / "planar.yaml"
SHIPPED_ROV = data_dir() / "bluerov2_heavy.yaml"
SHIPPED_ATMOS = data_dir() / "atmos.yaml"
PLATFORMS_LINE = "platforms: {space: atmos, underwater: bluerov2_heavy}"
T1_SHIPPED = ("{name: T1, position: [0.156, -0.111, -0.085], direction: [0.7071067811865476, 0.7071067811865476, "
              "0.0], min: -40.2, max: 51.5}")


def _replace_once(text: str, old: str, new: str) -> str:
    assert text.count(old) == 1, f"expected exactly one {old!r} in the source text"
    return text.replace(old, new)


def rov_variant(mass: float = 15.0, t1: tuple[float, float] = (-20.0, 25.0), name: str = "my_rov") -> str:
    """The shipped BlueROV2 file with another name, mass and thruster T1 limits (everything else unchanged)."""
    text = SHIPPED_ROV.read_text(encoding="utf-8")
    text = _replace_once(text, "name: bluerov2_heavy\n", f"name: {name}\n")
    text = _replace_once(text, "  mass: 13.5 ", f"  mass: {mass!r} ")
    return _replace_once(text, T1_SHIPPED, T1_SHIPPED.replace("min: -40.2, max: 51.5", f"min: {t1[0]!r}, max: {t1[1]!r}"))


def mission_text(space: str = "atmos", underwater: str = "my_rov.yaml") -> str:
    """missions/planar.yaml with its platforms line rewritten (everything else kept)."""
    return _replace_once(PLANAR.read_text(encoding="utf-8"), PLATFORMS_LINE,
                         f"platforms: {{space: {space}, underwater: {underwater}}}")


def write_case(folder: Path, space: str = "atmos") -> Path:
    """``folder/my_rov.yaml`` (the variant) and ``folder/mission.yaml`` naming it; returns the mission file."""
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "my_rov.yaml").write_text(rov_variant(), encoding="utf-8")
    mission = folder / "mission.yaml"
    mission.write_text(mission_text(space=space), encoding="utf-8")
    return mission


@pytest.fixture(scope="module")
def case(tmp_path_factory):
    """The variant mission, planned, certified and mapped once for the module (its files are never edited)."""
    folder = tmp_path_factory.mktemp("variant")
    mission_file = write_case(folder)
    mission = load_mission(mission_file)
    prepared = prepare(mission, ValidateOptions(nonlinear_certificate=False))
    return SimpleNamespace(folder=folder, mission_file=mission_file, mission=mission, prepared=prepared,
                           rov_file=(folder / "my_rov.yaml").resolve())


# --- 1. the mission's platform file, resolved from the mission's folder ----------------------------------------


def test_variant_resolves_from_the_mission_folder_not_the_working_directory(tmp_path: Path, monkeypatch) -> None:
    mission_file = write_case(tmp_path / "missions")
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    # a decoy with the same name in the working directory: it must not be the one loaded
    (elsewhere / "my_rov.yaml").write_text(rov_variant(mass=99.0, name="decoy"), encoding="utf-8")
    monkeypatch.chdir(elsewhere)
    mission = load_mission(Path("..") / "missions" / "mission.yaml")

    uw = mission.underwater
    assert uw.name == "my_rov"
    assert uw.rigid_body.mass == 15.0
    assert (uw.thrusters.min[0], uw.thrusters.max[0]) == (-20.0, 25.0)
    assert (uw.thrusters.min[1], uw.thrusters.max[1]) == (-40.2, 51.5)  # the other thrusters unchanged
    ident = uw.identity
    rov = (mission_file.parent / "my_rov.yaml").resolve()
    assert ident.name == "my_rov"
    assert ident.file == str(rov) and Path(ident.file).is_absolute()
    assert ident.sha256 == hashlib.sha256(rov.read_bytes()).hexdigest()
    assert ident.shipped is False

    sp = mission.space.identity
    assert sp.name == "atmos" and sp.shipped is True
    assert sp.file == str(SHIPPED_ATMOS.resolve())
    assert sp.sha256 == hashlib.sha256(SHIPPED_ATMOS.read_bytes()).hexdigest()
    shipped = load_platform("bluerov2_heavy").identity
    assert shipped.shipped is True and shipped.file == str(SHIPPED_ROV.resolve())
    assert shipped.sha256 != ident.sha256


# --- 2. the variant is the robot that is mapped and simulated ---------------------------------------------------


def test_underwater_scenario_and_plant_use_the_variant(case) -> None:
    mission, prep = case.mission, case.prepared
    sc = underwater_scenario(mission, prep.mapping, prep.plan.alpha, 0.5, plan_pose=prep.plan.pose())
    assert sc.platform is mission.underwater
    assert sc.plant.platform == str(case.rov_file)  # the plant configuration names the variant's file
    plant = make_plant(sc.plant, sc.platform)
    assert plant.platform is mission.underwater
    assert plant.platform.rigid_body.mass == 15.0
    assert plant.nominal.rigid_body.mass == 15.0  # the controllers' model of the plant
    # the configuration alone (its file, read again) gives the same robot, not the shipped one
    plant_from_file = make_plant(sc.plant)
    assert plant_from_file.platform.name == "my_rov"
    assert plant_from_file.platform.rigid_body.mass == 15.0
    assert plant_from_file.platform.identity == mission.underwater.identity


def test_mapping_records_the_variant_and_its_time_scaling_differs(case) -> None:
    mission, prep = case.mission, case.prepared
    mp = prep.mapping
    assert mp.platform == "my_rov"
    assert mp.platform_id["name"] == "my_rov"
    assert mp.platform_id["file"] == str(case.rov_file)
    assert mp.platform_id["sha256"] == hashlib.sha256(case.rov_file.read_bytes()).hexdigest()
    assert mp.platform_id["shipped"] is False
    shipped = map_plan(mission, prep.plan, platform=load_platform("bluerov2_heavy"))
    assert shipped.platform_id["shipped"] is True
    t_var, t_ship = mp.summary()["t_f_underwater"], shipped.summary()["t_f_underwater"]
    assert t_var == pytest.approx(79.89, abs=0.02)
    assert t_ship == pytest.approx(80.20, abs=0.02)
    assert abs(t_var - t_ship) > 0.1
    # a scenario refuses the mapping made for another robot
    with pytest.raises(SpacevalError, match="bluerov2_heavy"):
        underwater_scenario(mission, shipped, prep.plan.alpha, 0.5)


# --- 3. a platform file changed after planning is refused on reuse ----------------------------------------------


@pytest.mark.parametrize("edit", ["comment", "mass"])
def test_changed_underwater_file_is_refused_by_load_prepared(case, tmp_path: Path, edit: str) -> None:
    mission_file = write_case(tmp_path / "m")
    rov = (tmp_path / "m" / "my_rov.yaml").resolve()
    plan_dir = save_prepared(case.prepared, tmp_path / "plan")
    # control: the same bytes in another folder are the same platform, and the saved stages load
    again = load_prepared(plan_dir, load_mission(mission_file))
    assert again.mapping.platform_id["sha256"] == case.prepared.mapping.platform_id["sha256"]

    if edit == "comment":  # a comment changes no number, but it changes the file's SHA-256
        rov.write_text(rov.read_text(encoding="utf-8") + "# retuned in the pool\n", encoding="utf-8")
    else:
        rov.write_text(rov_variant(mass=16.0), encoding="utf-8")
    with pytest.raises(SpacevalError) as exc:
        load_prepared(plan_dir, load_mission(mission_file))
    msg = str(exc.value)
    assert str(rov) in msg
    assert "changed" in msg
    assert exc.value.where is not None and exc.value.where.endswith("mapping.json")


def test_changed_platform_file_is_refused_by_validate_with_a_saved_plan(case, capsys, tmp_path: Path) -> None:
    # the plan records the space platform it was planned with: a byte-identical copy of atmos is accepted ...
    folder = tmp_path / "m"
    mission_file = write_case(folder, space="my_atmos.yaml")
    atmos = (folder / "my_atmos.yaml").resolve()
    shutil.copyfile(SHIPPED_ATMOS, atmos)
    plan_dir = save_prepared(case.prepared, tmp_path / "plan")
    load_prepared(plan_dir, load_mission(mission_file))
    # ... and the same file with one comment appended is refused before any work, on one line naming it
    atmos.write_text(atmos.read_text(encoding="utf-8") + "# edited after planning\n", encoding="utf-8")
    out = tmp_path / "out"
    line = _fails(capsys, ["validate", str(mission_file), "--plan", str(plan_dir), "-o", str(out), "--quiet"])
    assert str(atmos) in line
    assert "changed" in line
    assert not out.exists()


def test_saved_plan_is_mapped_again_for_the_underwater_file_as_it_is_now(case, tmp_path: Path) -> None:
    """``validate --plan`` reuses only the space plan (which does not depend on the underwater robot for this
    mission): it maps it again, for the underwater file as it is now — never with the saved mapping."""
    mission_file = write_case(tmp_path / "m")
    rov = (tmp_path / "m" / "my_rov.yaml").resolve()
    plan_dir = save_prepared(case.prepared, tmp_path / "plan")
    rov.write_text(rov_variant(mass=14.5), encoding="utf-8")
    mission = load_mission(mission_file)
    prep = prepare(mission, ValidateOptions(nonlinear_certificate=False), saved_plan=plan_dir)
    assert prep.plan_source is not None
    assert prep.mapping.platform_id["sha256"] == hashlib.sha256(rov.read_bytes()).hexdigest()
    assert prep.mapping.platform_id["sha256"] != case.prepared.mapping.platform_id["sha256"]
    t_old = case.prepared.mapping.summary()["t_f_underwater"]
    assert prep.mapping.summary()["t_f_underwater"] != pytest.approx(t_old, abs=1e-6)


# --- 4. a platform file that does not exist ---------------------------------------------------------------------


def test_missing_platform_file_names_the_mission_line(tmp_path: Path, monkeypatch) -> None:
    (tmp_path / "m").mkdir()
    mission_file = tmp_path / "m" / "mission.yaml"
    mission_file.write_text(mission_text(underwater="missing_rov.yaml"), encoding="utf-8")
    # the file exists in the working directory, not in the mission's folder: still not found
    monkeypatch.chdir(tmp_path)
    (tmp_path / "missing_rov.yaml").write_text(rov_variant(), encoding="utf-8")
    line = PLANAR.read_text(encoding="utf-8").splitlines().index(PLATFORMS_LINE) + 1
    with pytest.raises(SpacevalError) as exc:
        load_mission(mission_file)
    assert exc.value.where is not None
    assert exc.value.where.startswith(f"{mission_file}:{line}")
    assert "platforms.underwater" in exc.value.where
    assert "platform file not found" in exc.value.message
    assert str(tmp_path / "m" / "missing_rov.yaml") in exc.value.message


# --- 5. the input set U ∩ thruster zonotope --------------------------------------------------------------------


def _corners(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    return np.array(list(itertools.product(*zip(lo, hi, strict=True))))


def _producible(platform, u: np.ndarray) -> bool:
    """LP oracle: some thrust vector within the limits makes the wrench u (G μ = u)."""
    thr = platform.thrusters
    r = linprog(np.zeros(thr.count), A_eq=platform.G, b_eq=u, bounds=list(zip(thr.min, thr.max, strict=True)),
                method="highs")
    return r.status == 0


def _platform_from_text(tmp_path: Path, text: str, name: str):
    f = tmp_path / f"{name}.yaml"
    f.write_text(text, encoding="utf-8")
    return load_platform(f)


def test_shipped_input_polytope_is_the_box_cut_by_the_zonotope() -> None:
    p = load_platform("bluerov2_heavy")
    H, b = input_polytope(p)
    Hb, bb = box_to_hrep(*p.U)
    assert Hb.shape == (12, 6)
    np.testing.assert_array_equal(H[:12], Hb)
    np.testing.assert_array_equal(b[:12], bb)
    s = box_scale(p)
    assert 0 < s < 1  # the box is not wholly producible: the zonotope rows are there and bind
    assert H.shape[0] > 12
    lo, hi = p.U
    inside = _corners(s * lo, s * hi)
    assert np.max(inside @ H.T - b) <= 1e-9
    outside = _corners(1.01 * s * lo, 1.01 * s * hi)
    assert np.max(outside @ H.T - b) > 0
    assert np.max(outside @ H[:12].T - b[:12]) < 0  # ... and not because of the box: 1.01 s < 1


@pytest.mark.parametrize("variant", ["shipped", "my_rov", "weak_t1"])
def test_input_polytope_agrees_with_an_lp_oracle(tmp_path: Path, variant: str) -> None:
    if variant == "shipped":
        p = load_platform("bluerov2_heavy")
    else:
        t1 = (-20.0, 25.0) if variant == "my_rov" else (-40.2, 0.01)
        p = _platform_from_text(tmp_path, rov_variant(t1=t1), variant)
    H, b = input_polytope(p)
    norms = np.linalg.norm(H, axis=1)
    lo, hi = p.U
    s = box_scale(p)
    rng = np.random.default_rng(0)
    pts = np.vstack([rng.uniform(1.1 * lo, 1.1 * hi, size=(150, 6)),
                     _corners(0.97 * s * lo, 0.97 * s * hi)[::4], _corners(1.03 * s * lo, 1.03 * s * hi)[::4]])
    seen = {True: 0, False: 0}
    for u in pts:
        slack = float(np.max((H @ u - b) / norms))
        if abs(slack) < 1e-6:  # too close to the boundary for the LP's tolerance
            continue
        truth = bool(np.all(u >= lo) and np.all(u <= hi) and _producible(p, u))
        assert (slack < 0) == truth, (variant, u, slack)
        seen[truth] += 1
    assert seen[True] >= 10 and seen[False] >= 10, seen


def test_a_weak_thruster_adds_a_row_that_cuts_the_box(tmp_path: Path) -> None:
    shipped = load_platform("bluerov2_heavy")
    weak = _platform_from_text(tmp_path, rov_variant(mass=13.5, t1=(-40.2, 0.01), name="weak_t1"), "weak_t1")
    assert np.array_equal(weak.U[0], shipped.U[0]) and np.array_equal(weak.U[1], shipped.U[1])  # same box
    Hs, bs = input_polytope(shipped)
    Hw, bw = input_polytope(weak)
    lo, hi = weak.U
    corners = _corners(lo, hi)
    new_rows = [i for i in range(12, Hw.shape[0])
                if not any(np.allclose(Hw[i], Hs[j]) and np.isclose(bw[i], bs[j]) for j in range(Hs.shape[0]))]
    assert new_rows, "weakening T1 should change the zonotope rows that bind on the box"
    # a new row binds inside the box: the origin satisfies it, some box corner violates it
    assert any(bw[i] > 0 and np.max(corners @ Hw[i] - bw[i]) > 1e-6 for i in new_rows)
    # wrenches the shipped robot can produce but the weakened one cannot
    s = box_scale(shipped)
    assert box_scale(weak) < s
    shipped_ok = _corners(s * lo, s * hi)
    assert np.max(shipped_ok @ Hs.T - bs) <= 1e-9
    assert np.max(shipped_ok @ Hw.T - bw) > 1e-6


# --- 6. spec check prints the platform identities ---------------------------------------------------------------


def test_spec_check_json_prints_the_platform_identities(case, capsys) -> None:
    code = main(["spec", "check", str(case.mission_file), "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    plats = json.loads(out)["platforms"]
    assert set(plats) == {"space", "underwater"}
    for ident in plats.values():
        assert set(ident) >= {"name", "file", "sha256", "shipped"}
    uw, sp = plats["underwater"], plats["space"]
    assert uw == {"name": "my_rov", "file": str(case.rov_file),
                  "sha256": hashlib.sha256(case.rov_file.read_bytes()).hexdigest(), "shipped": False}
    assert sp["name"] == "atmos" and sp["shipped"] is True
    assert sp["file"] == str(SHIPPED_ATMOS.resolve())
    assert sp["sha256"] == hashlib.sha256(SHIPPED_ATMOS.read_bytes()).hexdigest()
    # the text output names the same file and the hash's first digits
    assert main(["spec", "check", str(case.mission_file)]) == 0
    text = capsys.readouterr().out
    assert f"underwater: my_rov ({case.rov_file}, sha256 {uw['sha256'][:12]}" in text
