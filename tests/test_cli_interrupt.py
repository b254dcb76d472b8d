"""Ctrl-C (SIGINT from the test) stops `spaceval validate` and `spaceval plan` within seconds, inside the MILP
too, with exit code 130, a note on what was kept, and the previous complete result untouched."""

from __future__ import annotations

import json
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path

from spaceval.atomic import output_dir

from .conftest import ROOT

REACTION_S = 3.0  # "within a second" on an idle machine; the test machine's 2 cores are shared


def _previous_result(d: Path) -> dict[str, bytes]:
    with output_dir(d, command="validate") as stage:
        (stage / "summary.json").write_text(json.dumps({"verdict": "PASS", "run": "previous"}))
        (stage / "plan").mkdir()
        (stage / "plan" / "plan.csv").write_text("t,x\n0,1\n")
        (stage / "underwater.mcap").write_bytes(b"\x89MCAP0\r\n" + b"x" * 1000)
    return {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}


def _default_sigint() -> None:
    """In the child: SIGINT back to its default. A job started in the background by a non-interactive shell (how
    CI runners often start `make test`) inherits SIGINT ignored, and Python then never raises KeyboardInterrupt."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _interrupt_after(args: list[str], marker: str, cwd: Path, delay: float = 1.0,
                     timeout: float = 300.0) -> tuple[int, str, float]:
    """Start the CLI, wait for ``marker`` on its stdout, then ``delay`` s, send SIGINT; returns
    (exit code, stderr, seconds from SIGINT to exit)."""
    p = subprocess.Popen([sys.executable, "-u", "-c", "import sys; from spaceval.cli import main; sys.exit(main())",
                          *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=cwd,
                         preexec_fn=_default_sigint)
    sel = selectors.DefaultSelector()
    sel.register(p.stdout, selectors.EVENT_READ)
    seen, end = "", time.monotonic() + timeout
    try:
        while marker not in seen:
            assert time.monotonic() < end, f"no {marker!r} on stdout: {seen[-2000:]}"
            assert p.poll() is None, f"exited early ({p.returncode}): {p.stderr.read()[-2000:]}"
            if sel.select(timeout=1.0):
                seen += p.stdout.readline()
        time.sleep(delay)
        t0 = time.monotonic()
        p.send_signal(signal.SIGINT)
        _, err = p.communicate(timeout=60)
        return p.returncode, err, time.monotonic() - t0
    finally:
        if p.poll() is None:
            p.kill()
            p.wait()


def test_interrupted_validate_keeps_the_previous_result(tmp_path: Path) -> None:
    d = tmp_path / "run"
    before = _previous_result(d)
    code, err, took = _interrupt_after(["validate", str(ROOT / "missions" / "planar.yaml"), "-o", str(d),
                                        "--no-space-run"], marker="plan ", cwd=tmp_path, delay=1.0)
    assert code == 130, err
    assert took < REACTION_S, f"took {took:.1f} s to stop"
    assert "spaceval: interrupted" in err and "Traceback" not in err
    assert "left unchanged (the previous complete result is kept)" in err
    after = {str(p.relative_to(d)): p.read_bytes() for p in sorted(d.rglob("*")) if p.is_file()}
    assert after == before
    assert sorted(p.name for p in tmp_path.iterdir() if p.name.startswith(".run.")) == [".run.lock"]


def test_ctrl_c_stops_the_milp_and_reports_where_it_stood(tmp_path: Path) -> None:
    """The 3-D mission's MILP runs for minutes: Ctrl-C in branch and bound stops HiGHS at its next
    interrupt check; the note gives the solver's status, gap and incumbent."""
    d = tmp_path / "plan"
    code, err, took = _interrupt_after(["plan", str(ROOT / "missions" / "inspection3d.yaml"), "-o", str(d),
                                        "--no-nonlinear"], marker="[plan] stage", cwd=tmp_path, delay=1.5)
    assert code == 130, err
    assert took < REACTION_S, f"took {took:.1f} s to stop"
    assert "status interrupted" in err and "gap" in err and "Traceback" not in err
    assert "nothing written" in err
    assert not d.exists()
