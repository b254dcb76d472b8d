"""A plan directory is re-verified before judge, export and map use it (spaceval.validation.integrity): files
changed since planning are refused (or accepted with --accept-changed, recorded), a plan that no longer
certifies against the mission and a mapping that is not the plan's are refused always."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from spaceval.cli import main
from spaceval.errors import SpacevalError
from spaceval.validation.recorded import load_plan_dir

from .conftest import ROOT

PLANAR = ROOT / "missions" / "planar.yaml"


@pytest.fixture(scope="module")
def planned(tmp_path_factory) -> Path:
    """A copy of the planar mission, planned and mapped once (the mission file lives beside the plan)."""
    root = tmp_path_factory.mktemp("integrity")
    shutil.copy(PLANAR, root / "planar.yaml")
    assert main(["plan", str(root / "planar.yaml"), "-o", str(root / "plan"), "--quiet"]) == 0
    assert main(["map", str(root / "plan"), "--quiet"]) == 0
    return root


@pytest.fixture
def work(planned: Path, tmp_path: Path) -> Path:
    shutil.copytree(planned, tmp_path / "w")
    d = tmp_path / "w"
    s = json.loads((d / "plan" / "summary.json").read_text())  # the copy's mission file, not the module's
    s["mission_file"] = str(d / "planar.yaml")
    (d / "plan" / "summary.json").write_text(json.dumps(s))
    return d


def _npz(path: Path, **changes) -> None:
    with np.load(path) as z:
        arr = {k: z[k] for k in z.files}
    for k, f in changes.items():
        if k == "meta":
            meta = json.loads(str(arr["meta"]))
            for mk, factor in f.items():
                meta[mk] = meta[mk] * factor
                if mk in arr:
                    arr[mk] = np.asarray(arr[mk]) * factor
            arr["meta"] = np.array(json.dumps(meta))
        else:
            arr[k] = f(arr[k])
    np.savez(path, **arr)


def test_a_fresh_plan_directory_verifies(work: Path) -> None:
    pd = load_plan_dir(work / "plan")
    ig = pd.integrity
    assert ig["hashes"] == "verified" and ig["plan_certified"] and ig["mapping_recomputed"]
    assert set(ig["files"]) == {"mission", "plan.npz", "mapping: plan.npz", "underwater_plan.npz"}
    assert all(v["recorded"] == v["now"] and len(v["now"]) == 64 for v in ig["files"].values())
    assert ig["accepted_changes"] == []


def _shift(s: np.ndarray) -> np.ndarray:
    s = s.copy()
    s[:, 0] += 0.3
    return s


@pytest.mark.parametrize("what, edit, refused_even_accepted, fragment", [
    ("doubled time scale", lambda d: _json_edit(d / "plan" / "mapping.json", time_scale=2.0), True, "time_scale"),
    ("underwater plan shifted 0.3 m", lambda d: _npz(d / "plan" / "underwater_plan.npz", states=_shift), True,
     "states differ"),
    ("α × 2.5", lambda d: _npz(d / "plan" / "plan.npz", meta={"alpha": 2.5}), True, "'inputs' check"),
    ("ρ × 2", lambda d: _npz(d / "plan" / "plan.npz", meta={"rho": 2.0}), True, "ρ on this mission"),
    ("α × 2.5 in the array only", lambda d: _npz(d / "plan" / "plan.npz", alpha=lambda a: a * 2.5), True,
     "in its array"),
    ("region A widened 8×", lambda d: _replace(d / "planar.yaml", "A:  {center: [2.25, -0.5, -pi/2], widths: [0.5, 0.5,",
                                               "A:  {center: [2.25, -0.5, -pi/2], widths: [4.0, 4.0,"), None, None),
    ("a comment added to the mission", lambda d: _append(d / "planar.yaml", "\n# edited after planning\n"), False,
     None),
])
def test_every_tampering_is_refused(work: Path, what: str, edit, refused_even_accepted, fragment) -> None:
    edit(work)
    with pytest.raises(SpacevalError) as e:
        load_plan_dir(work / "plan")
    msg = str(e.value)
    assert "\n" not in msg and ("changed since it was planned" in msg or (fragment and fragment in msg)), (what, msg)
    if refused_even_accepted is None:  # depends on whether the edit changes ρ: either refused or recorded
        try:
            pd = load_plan_dir(work / "plan", accept_changed=True)
        except SpacevalError as exc:
            assert "plan it again" in str(exc) or "map it again" in str(exc)
        else:
            assert pd.integrity["hashes"] == "changed" and pd.integrity["accepted_changes"]
        return
    if refused_even_accepted:
        with pytest.raises(SpacevalError) as e:
            load_plan_dir(work / "plan", accept_changed=True)
        assert fragment in str(e.value), (what, str(e.value))
    else:
        pd = load_plan_dir(work / "plan", accept_changed=True)
        assert pd.integrity["hashes"] == "changed"
        assert pd.integrity["accepted_changes"] == [str(work / "planar.yaml")]


def _json_edit(path: Path, **factors) -> None:
    m = json.loads(path.read_text())
    for k, f in factors.items():
        m[k] = m[k] * f
    path.write_text(json.dumps(m))


def _replace(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new))


def _append(path: Path, text: str) -> None:
    path.write_text(path.read_text() + text)


def test_a_mission_of_the_same_name_with_other_regions_is_refused(work: Path, tmp_path: Path) -> None:
    other = tmp_path / "other.yaml"
    other.write_text((work / "planar.yaml").read_text().replace("Xf: {center: [4.0, 0.0, 0.0]",
                                                                         "Xf: {center: [3.9, 0.0, 0.0]"))
    assert "Xf: {center: [3.9" in other.read_text()
    with pytest.raises(SpacevalError, match="the mission file changed since it was planned"):
        load_plan_dir(work / "plan", str(other))


def test_an_older_directory_without_hashes_is_still_checked(work: Path) -> None:
    s = json.loads((work / "plan" / "summary.json").read_text())
    s.pop("mission_sha256"), s.pop("files_sha256")
    (work / "plan" / "summary.json").write_text(json.dumps(s))
    m = json.loads((work / "plan" / "mapping.json").read_text())
    m.pop("plan_sha256"), m.pop("underwater_plan_sha256")
    (work / "plan" / "mapping.json").write_text(json.dumps(m))
    pd = load_plan_dir(work / "plan")
    assert pd.integrity["hashes"] == "not recorded" and pd.integrity["mapping_recomputed"]
    _json_edit(work / "plan" / "mapping.json", time_scale=2.0)  # without hashes: the recomputation catches it
    with pytest.raises(SpacevalError, match="time_scale"):
        load_plan_dir(work / "plan")


def test_judge_export_and_map_refuse_on_one_line(work: Path, tmp_path: Path, capsys) -> None:
    _npz(work / "plan" / "plan.npz", meta={"rho": 2.0})
    rec = tmp_path / "run.csv"
    rec.write_text("t,x,y,yaw\n0,1.5,0,0\n")
    for argv in (["judge", str(rec), "--plan", str(work / "plan"), "-o", str(tmp_path / "j")],
                 ["export", str(work / "plan"), "--format", "csv", "-o", str(tmp_path / "e.csv")],
                 ["map", str(work / "plan")]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip()
        lines = err.splitlines()  # map's output directory is the plan's: it adds that it left it unchanged
        assert "Traceback" not in err and "plan.npz" in lines[0], (argv, err)
        assert len(lines) == 1 or (argv[0] == "map" and len(lines) == 2 and "left unchanged" in lines[1]), err
    assert not (tmp_path / "j").exists() and not (tmp_path / "e.csv").exists()
    assert main(["export", str(work / "plan"), "--format", "csv", "-o", str(tmp_path / "e.csv"),
                 "--accept-changed"]) == 2  # a plan whose ρ is not the mission's: refused even when accepted
    assert "ρ on this mission" in capsys.readouterr().err


def test_a_changed_platform_file_is_refused_or_accepted_and_recorded(tmp_path: Path) -> None:
    """The platform files' SHA-256 recorded at planning are checked too: a change is refused naming the file,
    accepted with --accept-changed (recorded), and what the plan's numbers depend on is recomputed anyway."""
    from spaceval.platforms.loader import data_dir

    shutil.copy(data_dir() / "bluerov2_heavy.yaml", tmp_path / "rov.yaml")
    text = PLANAR.read_text()
    assert "underwater: bluerov2_heavy" in text
    (tmp_path / "m.yaml").write_text(text.replace("underwater: bluerov2_heavy", "underwater: rov.yaml"))
    assert main(["plan", str(tmp_path / "m.yaml"), "-o", str(tmp_path / "plan"), "--quiet"]) == 0
    assert main(["map", str(tmp_path / "plan"), "--quiet"]) == 0
    assert load_plan_dir(tmp_path / "plan").integrity["accepted_changes"] == []
    _append(tmp_path / "rov.yaml", "\n# a comment added after planning\n")
    with pytest.raises(SpacevalError, match=r"platform file .*rov\.yaml changed since the (plan|mapping)"):
        load_plan_dir(tmp_path / "plan")
    pd = load_plan_dir(tmp_path / "plan", accept_changed=True)
    assert pd.integrity["hashes"] == "changed" and str(tmp_path / "rov.yaml") in pd.integrity["accepted_changes"]
    assert pd.integrity["mapping_recomputed"]
    # a change of substance (2 kg heavier: the restoring wrench at rest no longer fits): refused, even accepted
    rov = (tmp_path / "rov.yaml").read_text()
    mass = next(line for line in rov.splitlines() if line.strip().startswith("mass:"))
    (tmp_path / "rov.yaml").write_text(rov.replace(mass, mass.split(":")[0] + ": 15.5", 1))
    with pytest.raises(SpacevalError, match="again|feasible"):
        load_plan_dir(tmp_path / "plan", accept_changed=True)


def test_a_summary_that_is_not_a_json_object_is_one_line(work: Path, tmp_path: Path, capsys) -> None:
    (work / "plan" / "summary.json").write_text("[1, 2]")
    rec = tmp_path / "run.csv"
    rec.write_text("t,x,y,yaw\n0,1.5,0,0\n")
    assert main(["judge", str(rec), "--plan", str(work / "plan"), "-o", str(tmp_path / "j")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "summary.json: expected a JSON object, found a list" in err, err
