"""`spaceval export` never overwrites anything and writes its output complete or not at all.

The plan directory is synthetic (export reads only ``underwater_plan.npz``), so no solver runs here; the
round trip of a real plan through the bag and the CSV is in tests/test_judge.py.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from spaceval.cli import main
from spaceval.errors import SpacevalError
from spaceval.recordings import export as export_mod
from spaceval.trajectory import read_trajectory


@pytest.fixture
def plan_dir(tmp_path: Path) -> Path:
    d = tmp_path / "plan"
    d.mkdir()
    n = 5
    t = np.linspace(0.0, 4.0, n)
    states = np.zeros((n, 13))
    states[:, 0] = np.linspace(1.0, 2.0, n)
    yaw = np.linspace(0.0, 0.5, n)
    states[:, 3], states[:, 6] = np.cos(yaw / 2), np.sin(yaw / 2)
    states[:, 7] = 0.25
    inputs = np.zeros((n, 6))
    inputs[:-1, 0] = 1.5
    np.savez(d / "underwater_plan.npz", t=t, states=states, inputs=inputs)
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
    assert np.allclose(s["x"], np.linspace(1.0, 2.0, 5)) and np.allclose(s["Fx"][:-1], 1.5)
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
    ("wrong shape", "damaged: t (5,), states (5, 12)"),
    ("nan", "damaged: non-finite values"),
    ("none", "no underwater_plan.npz: run `spaceval map`"),
])
def test_a_damaged_plan_is_one_line(plan_dir: Path, tmp_path: Path, capsys, how: str, fragment: str) -> None:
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
    err = _fails(capsys, ["export", str(plan_dir), "--format", "csv", "-o", str(tmp_path / "o.csv")])
    assert fragment in err and str(plan_dir) in err, err
    assert not (tmp_path / "o.csv").exists()


@pytest.mark.parametrize("t0", ["nan", "inf", "-1", "3e9"])
def test_t0_is_checked(plan_dir: Path, tmp_path: Path, capsys, t0: str) -> None:
    err = _fails(capsys, ["export", str(plan_dir), "--format", "csv", "-o", str(tmp_path / "o.csv"), "--t0", t0])
    assert "argument --t0" in err
