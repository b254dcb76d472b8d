"""Atomic, locked output directories (spaceval.atomic): replace-or-nothing, one writer, no stale files,
failures (also a full disk) leave the previous result untouched; two concurrent CLI writers."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from spaceval import atomic
from spaceval.atomic import DirLock, atomic_file, atomic_write, output_dir
from spaceval.errors import SpacevalError

from .conftest import ROOT


def _tree(d: Path) -> dict[str, bytes]:
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _siblings(d: Path) -> list[str]:
    """Everything beside ``d`` that a run may leave: only the lock file is allowed."""
    return sorted(p.name for p in d.parent.iterdir() if p.name.startswith(f".{d.name}."))


def _write_result(d: Path, tag: str, extra: tuple[str, ...] = ()) -> None:
    with output_dir(d, command="test") as stage:
        (stage / "summary.json").write_text(json.dumps({"run": tag}))
        (stage / "sub").mkdir()
        (stage / "sub" / "data.txt").write_text(tag * 100)
        for name in extra:
            (stage / name).write_text(tag)


@pytest.mark.parametrize("exchange", [True, False], ids=["renameat2", "two-renames"])
def test_commit_replaces_the_whole_directory(tmp_path: Path, monkeypatch, exchange: bool) -> None:
    if not exchange:
        monkeypatch.setattr(atomic, "_rename_exchange", lambda a, b: False)
    d = tmp_path / "out"
    _write_result(d, "one", extra=("space.npz",))
    assert json.loads((d / "summary.json").read_text()) == {"run": "one"}
    assert (d / "space.npz").exists() and atomic.is_spaceval_output(d)
    _write_result(d, "two")  # a run that writes fewer files
    assert json.loads((d / "summary.json").read_text()) == {"run": "two"}
    assert not (d / "space.npz").exists(), "a stale file of the previous run survived"
    assert (d / "sub" / "data.txt").read_text() == "two" * 100
    assert _siblings(d) == [".out.lock"]


@pytest.mark.parametrize("failure", [KeyboardInterrupt, SpacevalError, OSError])
def test_a_failed_run_leaves_the_previous_result_untouched(tmp_path: Path, failure: type) -> None:
    d = tmp_path / "out"
    _write_result(d, "good")
    before = _tree(d)
    exc = failure("disk full") if failure is not KeyboardInterrupt else failure()
    expected = SpacevalError if failure is OSError else failure  # OSError while writing -> one-line error
    with pytest.raises(expected) as info, output_dir(d, command="test") as stage:
        (stage / "summary.json").write_text("half")
        raise exc
    assert _tree(d) == before
    assert any("left unchanged" in n for n in getattr(info.value, "__notes__", ())), "the run does not say so"
    assert _siblings(d) == [".out.lock"]


def test_failure_without_a_previous_result_writes_nothing(tmp_path: Path) -> None:
    d = tmp_path / "new"
    with pytest.raises(KeyboardInterrupt) as info, output_dir(d) as stage:
        (stage / "x").write_text("x")
        raise KeyboardInterrupt
    assert not d.exists()
    assert any("nothing written" in n for n in info.value.__notes__)


def test_a_second_writer_is_refused(tmp_path: Path) -> None:
    d = tmp_path / "out"
    with output_dir(d, command="validate"):
        with pytest.raises(SpacevalError, match="another spaceval process .*validate.* is writing"), output_dir(d):
            pass
        with pytest.raises(SpacevalError, match="another spaceval process"), DirLock(d):
            pass
    with DirLock(d):  # released when the first writer is done
        pass


def test_refuses_to_replace_a_directory_spaceval_did_not_write(tmp_path: Path) -> None:
    d = tmp_path / "home"
    d.mkdir()
    (d / "thesis.tex").write_text("precious")
    with pytest.raises(SpacevalError, match="was not written by spaceval"), output_dir(d):
        pass
    assert (d / "thesis.tex").read_text() == "precious"
    (tmp_path / "file").write_text("x")
    with pytest.raises(SpacevalError, match="not a directory"), output_dir(tmp_path / "file"):
        pass


@pytest.mark.parametrize("finished", [False, True])
def test_a_campaign_directory_is_never_replaced_by_another_output(tmp_path: Path, finished: bool) -> None:
    """`campaign --rerun I -o CAMPAIGN_DIR` (or `validate -o` it) once replaced a campaign's runs with one report."""
    d = tmp_path / "camp"
    try:
        with atomic.resumable_dir(d, command="campaign") as root:
            atomic_write(root / "runs.txt", "a run\n")
            if not finished:  # interrupted: the marker says complete: false
                raise KeyboardInterrupt
    except KeyboardInterrupt:
        pass
    assert json.loads((d / atomic.MARKER).read_text())["complete"] is finished
    with pytest.raises(SpacevalError, match="results of `spaceval campaign`.*refusing to replace"), \
            output_dir(d, command="campaign --rerun"):
        pass
    assert (d / "runs.txt").read_text() == "a run\n"


def test_no_command_replaces_another_commands_output(tmp_path: Path) -> None:
    """`validate -o` a judged pool run's directory would have replaced the judgement (and `plan -o` a validation)."""
    d = tmp_path / "judged"
    with output_dir(d, command="judge") as stage:
        atomic_write(stage / "summary.json", "{}\n")
    for other in ("validate", "plan", "campaign --rerun"):
        with pytest.raises(SpacevalError, match="output of `spaceval judge`.*refusing to replace"), \
                output_dir(d, command=other):
            pass
    assert (d / "summary.json").read_text() == "{}\n"
    with output_dir(d, command="judge") as stage:  # its own command replaces it
        atomic_write(stage / "summary.json", "[]\n")
    assert (d / "summary.json").read_text() == "[]\n"
    p = tmp_path / "plan"  # plan, map and the API's save plan share a directory
    with output_dir(p, command="plan"):
        pass
    with output_dir(p, command="map", keep_existing=True):
        pass
    with output_dir(p, command="plan"):
        pass


def test_keep_existing_adds_files(tmp_path: Path) -> None:
    d = tmp_path / "plan"
    d.mkdir()
    (d / "plan.npz").write_bytes(b"plan")  # e.g. written by an older spaceval, without the marker
    with output_dir(d, keep_existing=True) as stage:
        (stage / "mapping.json").write_text("{}")
    assert (d / "plan.npz").read_bytes() == b"plan" and (d / "mapping.json").exists()


def test_dead_runs_are_cleaned_up_and_a_moved_result_restored(tmp_path: Path) -> None:
    d = tmp_path / "out"
    _write_result(d, "good")
    (tmp_path / ".out.stage-99999-dead").mkdir()  # a run killed with SIGKILL while writing
    _write_result(d, "next")
    assert _siblings(d) == [".out.lock"]
    # a run killed between the two renames of the fallback: the result sits in .out.old-*
    before = _tree(d)
    os.rename(d, tmp_path / ".out.old-99999-dead")
    with pytest.raises(KeyboardInterrupt), output_dir(d, command="test"):
        raise KeyboardInterrupt
    assert _tree(d) == before
    assert _siblings(d) == [".out.lock"]


def test_atomic_file(tmp_path: Path) -> None:
    p = tmp_path / "fig.png"
    atomic_write(p, b"old")
    with pytest.raises(KeyboardInterrupt), atomic_file(p) as tmp:
        assert tmp.suffix == ".png" and tmp.parent == p.parent
        tmp.write_bytes(b"partial")
        raise KeyboardInterrupt
    assert p.read_bytes() == b"old" and sorted(x.name for x in tmp_path.iterdir()) == ["fig.png"]


def test_full_disk_is_a_clear_error_and_keeps_the_previous_result(tmp_path: Path) -> None:
    """A file-size limit (RLIMIT_FSIZE: writes fail with EFBIG as on a full disk) in a child process."""
    d = tmp_path / "out"
    _write_result(d, "good")
    before = _tree(d)
    code = textwrap.dedent(f"""
        import resource, sys, numpy as np
        from spaceval.atomic import output_dir
        from spaceval.cli import _print_notes
        from spaceval.errors import SpacevalError
        resource.setrlimit(resource.RLIMIT_FSIZE, (50_000, 50_000))
        try:
            with output_dir({str(d)!r}) as stage:
                np.savez(stage / "big.npz", x=np.zeros(100_000))
        except SpacevalError as exc:
            print("spaceval: error:", exc, file=sys.stderr)
            _print_notes(exc)
            sys.exit(2)
    """)
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2, r.stderr
    assert "Traceback" not in r.stderr
    assert "out: cannot write (File too large)" in r.stderr
    assert "left unchanged" in r.stderr
    assert _tree(d) == before and _siblings(d) == [".out.lock"]


def _spaceval(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from spaceval.cli import main; sys.exit(main())", *args]


def test_unwritable_output_directory(tmp_path: Path, capsys) -> None:
    from spaceval.cli import main

    target = "/proc/spaceval-test/out" if Path("/proc").is_dir() else "/nonexistent-root/out"
    assert main(["plan", str(ROOT / "missions" / "planar.yaml"), "-o", target, "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("spaceval: error: ") and "cannot create the output directory" in err
    assert "Traceback" not in err


def test_two_concurrent_plan_writers_and_quiet(tmp_path: Path) -> None:
    """Two `spaceval plan` into one directory: exactly one writes (a readable plan), the other is refused
    with exit code 2; --quiet prints no solver chatter, the solver's log is in DIR/solver.log."""
    d = tmp_path / "plan"
    mission = str(ROOT / "missions" / "planar.yaml")
    procs = [subprocess.Popen(_spaceval("plan", mission, "-o", str(d), "--quiet", "--no-nonlinear"),
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path)
             for _ in range(2)]
    outs = [p.communicate(timeout=600) for p in procs]
    codes = sorted(p.returncode for p in procs)
    assert codes == [0, 2], outs
    loser = next(o for p, o in zip(procs, outs, strict=True) if p.returncode == 2)
    winner = next(o for p, o in zip(procs, outs, strict=True) if p.returncode == 0)
    assert "another spaceval process" in loser[1] and "Traceback" not in loser[1]
    assert "HiGHS" not in winner[0] + winner[1] and "[plan]" not in winner[0]
    assert "HiGHS" in (d / "solver.log").read_text()
    from spaceval.planning.plan_io import read_plan

    assert read_plan(d).rho == pytest.approx(json.loads((d / "summary.json").read_text())["rho"])
    assert _siblings(d) == [".plan.lock"]


def test_a_symlinked_output_directory_keeps_its_link(tmp_path: Path) -> None:
    real = tmp_path / "real"
    _write_result(real, "one")
    link = tmp_path / "link"
    link.symlink_to(real)
    _write_result(link, "two")
    assert link.is_symlink() and json.loads((real / "summary.json").read_text()) == {"run": "two"}
