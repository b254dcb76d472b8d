"""`spaceval export` never overwrites anything and writes its output complete or not at all.

The CLI re-verifies the plan directory before exporting (spaceval.validation.integrity), so its tests export a
real plan of the planar mission (planned and mapped once per module); the reader's own refusals of damaged files
are tested on ``export_plan``. The round trip of a real plan through the bag and the CSV is in tests/test_judge.py.
"""

from __future__ import annotations

import math
import shutil
from pathlib import Path

import numpy as np
import pytest

from spaceval.cli import main
from spaceval.errors import SpacevalError
from spaceval.recordings import export as export_mod
from spaceval.trajectory import read_trajectory

from .conftest import ROOT


@pytest.fixture(scope="module")
def real_plan(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("export") / "plan"
    assert main(["plan", str(ROOT / "missions" / "planar.yaml"), "-o", str(d), "--quiet"]) == 0
    assert main(["map", str(d), "--quiet"]) == 0
    return d


@pytest.fixture
def plan_dir(real_plan: Path, tmp_path: Path) -> Path:
    d = tmp_path / "plan"
    shutil.copytree(real_plan, d)
    return d


def _fails(capsys, argv: list[str]) -> str:
    code = main(argv)
    err = capsys.readouterr().err
    assert code == 2, err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    return err.strip()


def _no_temporaries(d: Path) -> None:
    assert not [p.name for p in d.iterdir() if ".tmp-" in p.name]


def test_csv_is_written_once_and_never_overwritten(plan_dir: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "plan.csv"
    assert main(["export", str(plan_dir), "--format", "csv", "-o", str(out)]) == 0
    assert capsys.readouterr().out == f"wrote {out}\n"
    s = read_trajectory(out)
    with np.load(plan_dir / "underwater_plan.npz") as z:
        assert np.allclose(s["x"], z["states"][:, 0]) and np.allclose(s["Fx"], z["inputs"][:, 0])
    first = out.read_bytes()
    err = _fails(capsys, ["export", str(plan_dir), "--format", "csv", "-o", str(out), "--t0", "5"])
    assert err == f"spaceval: error: {out}: exists already: spaceval never replaces an existing file (not even one " \
                  "it wrote earlier); remove it or choose another name"
    assert out.read_bytes() == first
    mine = tmp_path / "notes.csv"  # a user's file
    mine.write_text("keep me\n")
    _fails(capsys, ["export", str(plan_dir), "--format", "csv", "-o", str(mine)])
    assert mine.read_text() == "keep me\n"
    err = _fails(capsys, ["export", str(plan_dir), "--format", "csv", "-o", str(tmp_path)])
    assert "is a directory" in err
    _no_temporaries(tmp_path)


def test_csv_goes_into_new_folders_and_quiet_prints_nothing(plan_dir: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "a" / "b" / "plan.csv"
    assert main(["export", str(plan_dir), "--format", "csv", "-o", str(out), "--quiet", "--t0", "100"]) == 0
    assert capsys.readouterr().out == ""
    assert read_trajectory(out).origin == 100
    _no_temporaries(out.parent)


def test_bag_refuses_a_file_and_a_non_empty_directory(plan_dir: Path, tmp_path: Path, capsys) -> None:
    f = tmp_path / "bag_as_file"
    f.write_text("x")
    err = _fails(capsys, ["export", str(plan_dir), "-o", str(f)])
    assert f"{f}: exists already (a file)" in err and f.read_text() == "x"
    full = tmp_path / "full"
    full.mkdir()
    (full / "keep.txt").write_text("y")
    err = _fails(capsys, ["export", str(plan_dir), "-o", str(full)])
    assert f"{full}: exists and is not empty" in err
    assert [p.name for p in full.iterdir()] == ["keep.txt"]
    empty = tmp_path / "empty"  # an empty directory may receive the bag
    empty.mkdir()
    assert main(["export", str(plan_dir), "-o", str(empty), "--storage", "sqlite3"]) == 0
    assert sorted(p.name for p in empty.iterdir()) == ["empty.db3", "metadata.yaml"]
    # and then it is not empty: a second export is refused, the bag kept
    before = (empty / "empty.db3").read_bytes()
    _fails(capsys, ["export", str(plan_dir), "-o", str(empty)])
    assert (empty / "empty.db3").read_bytes() == before
    _no_temporaries(tmp_path)


def test_a_file_that_appears_while_writing_is_not_replaced(plan_dir: Path, tmp_path: Path, monkeypatch) -> None:
    """The commit itself refuses to replace: a name taken between the check and the end keeps its content."""
    out = tmp_path / "race.csv"
    real = export_mod.write_trajectory

    def racing(path, t, cols, order=None):
        real(path, t, cols, order)
        out.write_text("someone else's\n")

    monkeypatch.setattr(export_mod, "write_trajectory", racing)
    with pytest.raises(SpacevalError, match="appeared while the export was written: not overwritten"):
        export_mod.export_plan(plan_dir, out, "csv")
    assert out.read_text() == "someone else's\n"
    _no_temporaries(tmp_path)
    bag = tmp_path / "race_bag"
    real_write = export_mod.write_messages

    def racing_bag(path, storage, msgs, f):
        real_write(path, storage, msgs, f)
        bag.mkdir()
        (bag / "theirs").write_text("z")

    monkeypatch.setattr(export_mod, "write_messages", racing_bag)
    with pytest.raises(SpacevalError, match="appeared while the export was written"):
        export_mod.export_plan(plan_dir, bag, "ros2-bag")
    assert [p.name for p in bag.iterdir()] == ["theirs"]
    _no_temporaries(tmp_path)


def test_an_interrupted_export_leaves_nothing(plan_dir: Path, tmp_path: Path, monkeypatch) -> None:
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(export_mod, "write_trajectory", interrupted)
    with pytest.raises(KeyboardInterrupt):
        export_mod.export_plan(plan_dir, tmp_path / "x.csv", "csv")
    monkeypatch.setattr(export_mod, "write_messages", interrupted)
    with pytest.raises(KeyboardInterrupt):
        export_mod.export_plan(plan_dir, tmp_path / "bag", "ros2-bag")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan"]


@pytest.mark.parametrize("how, fragment", [
    ("truncated", "cannot read"),
    ("missing array", "damaged: no array 'inputs'"),
    ("wrong shape", ", 12)"),
    ("nan", "damaged: non-finite values"),
    ("none", "no underwater_plan.npz: run `spaceval map`"),
])
def test_a_damaged_plan_is_one_line(plan_dir: Path, tmp_path: Path, capsys, how: str, fragment: str) -> None:
    """The reader's own refusals (export_plan, no re-verification); the CLI refuses the same files earlier, as
    changed since planning (below)."""
    f = plan_dir / "underwater_plan.npz"
    with np.load(f) as z:
        arr = {k: z[k] for k in z.files}
    if how == "truncated":
        f.write_bytes(f.read_bytes()[:200])
    elif how == "missing array":
        del arr["inputs"]
        np.savez(f, **arr)
    elif how == "wrong shape":
        arr["states"] = arr["states"][:, :12]
        np.savez(f, **arr)
    elif how == "nan":
        arr["states"][2, 0] = math.nan
        np.savez(f, **arr)
    else:
        f.unlink()
    with pytest.raises(SpacevalError) as e:
        export_mod.export_plan(plan_dir, tmp_path / "o.csv", "csv")
    assert fragment in str(e.value) and str(plan_dir) in str(e.value) and "\n" not in str(e.value)
    assert not (tmp_path / "o.csv").exists()
    if how != "none":  # the CLI: the file changed since it was mapped (its hash), one line, nothing written
        err = _fails(capsys, ["export", str(plan_dir), "--format", "csv", "-o", str(tmp_path / "o.csv")])
        assert "underwater_plan.npz" in err and ("changed since it was planned" in err or "not a readable" in err), err
        assert not (tmp_path / "o.csv").exists()


@pytest.mark.parametrize("t0", ["nan", "inf", "-1", "3e9"])
def test_t0_is_checked(plan_dir: Path, tmp_path: Path, capsys, t0: str) -> None:
    err = _fails(capsys, ["export", str(plan_dir), "--format", "csv", "-o", str(tmp_path / "o.csv"), "--t0", t0])
    assert "argument --t0" in err
