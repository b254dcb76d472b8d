"""Shared output helpers for the subcommands: JSON (machine) and aligned text (human)."""

from __future__ import annotations

import contextlib
import logging
import math
import os
import sys
import time
from collections.abc import Iterator
from typing import Any

from spaceval.jsonio import to_json

_HANDLER_TAG = "_spaceval_cli"
#: ``--quiet`` of the commands that print only their result (spec, platform, envelope): nothing on stdout
QUIET_RESULT_HELP = ("print nothing: the exit code says whether it succeeded (0) or what was wrong (2, the error on "
                     "stderr), e.g. `spec check --quiet` as a step of a script")
#: when this process started the CLI (module import, before the heavy libraries): the true wall time of a command
COMMAND_START = time.perf_counter()


def command_wall_time() -> float:
    """Seconds since the command started (:data:`COMMAND_START`, :func:`start_command`)."""
    return time.perf_counter() - COMMAND_START


_FIRST_COMMAND = [True]


def start_command(from_import: bool) -> None:
    """``spaceval.cli.main`` calls this for every command. ``from_import`` (the console script's first command):
    time it from the CLI's import, the libraries' import included; otherwise (tests, notebooks calling
    ``main([...])``, later commands in the same process) from this call."""
    global COMMAND_START
    first = _FIRST_COMMAND[0]
    _FIRST_COMMAND[0] = False
    if not (from_import and first):
        COMMAND_START = time.perf_counter()


def print_json(obj: Any) -> None:
    print(to_json(obj))


def print_rows(rows: list[tuple[str, str]]) -> None:
    """Print ``(label, value)`` rows as an aligned two-column table."""
    if not rows:
        return
    w = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")


_RUNS = {"underwater": ("underwater run as evidence of space operation", "D_uw"),
         "space": ("space platform, φ_sp", "D_sp")}


def verdict_rows(s: dict[str, Any], out: str) -> list[tuple[str, str]]:
    """The verdict table of a ``summary.json`` written by ``validate`` or ``judge`` into ``out``: the verdict of
    the run the command decides on (``validate``: the underwater run; ``judge``: the recorded run, underwater or
    the space platform), α*, ρ, a line per run flown, the recording's gaps and notes (``judge``), the wall time
    and the report's path."""
    judged = s.get("judged")
    main = judged["run"] if judged else "underwater"
    what, _ = _RUNS[main]
    m = s[main]
    rows = [("", ""), ("VERDICT", f"{m['verdict']}  ({'recorded ' if judged else ''}{what})")]
    if m.get("reason"):
        code = m.get("reason_code")
        rows.append(("  why", f"[{code}] {m['reason']}" if code else m["reason"]))
    rows += [("alpha*", f"{s['alpha']:.4g}"), ("rho (plan)", f"{s['rho']:.4g}")]
    for role, (_, dset) in _RUNS.items():
        r = s.get(role)
        if r is None:
            continue
        line = (f"δ = {r['delta']:.3f}, ρ executed = {r['robustness']:.3f}, disturbances inside α*·{dset}: "
                f"{'yes' if r['disturbance_within_bounds'] else 'no'}")
        if role != main:
            line += f" (verdict {r['verdict']})"
        rows.append((role, line))
        dl = r.get("delivered")
        if dl and dl.get("requested") is not None:
            rows.append(("  disturbance", delivered_text(dl)))
    rec = s.get("recording")
    if rec is not None:
        g = m["gaps"]
        rows.append(("gaps", f"{rec['gaps_total']} (longest pose interval {g['longest_pose_interval_s']:.3f} s, "
                             f"admissible {g['admissible_gap_s']:.3f} s)"))
        rows += [("  note", n) for n in rec["notes"]]
    cur = (s.get("inputs") or {}).get("current")
    if cur:
        rows.append(("current", f"heading {cur['heading_deg']:.0f}° ({cur['heading_mode']}), mean "
                                f"{cur['mean_speed_mps']:.3f} m/s, variation {cur['variation']:g}"))
    rows.append(("wall time", f"{command_wall_time():.1f} s"))
    report = "index.html" if "index.html" in s.get("files", ["index.html"]) else "summary.json"
    rows.append(("report", f"{out}/{report}"))
    return rows


def delivered_text(dl: dict[str, Any]) -> str:
    """One line of a run's ``delivered`` block: the scale delivered against the one asked for."""
    runs = len(dl.get("iterations") or []) or 1
    where = f"peak on {dl['peak_axis']}" if dl.get("peak_axis") else "nothing applied"
    if not dl.get("requested"):  # S = 0: nothing asked, what remains is the tether's
        return f"delivered {dl['delivered']:.3f} with S = 0 asked (the tether alone; {where}, not calibrated)"
    cal = "" if dl.get("calibrated") else ", not calibrated"
    if dl.get("converged") is False:
        cal += ", NOT within tolerance"
    return (f"delivered {dl['delivered']:.3f} of S = {dl['requested']:g} asked ({100 * dl['error']:+.1f} %, {where}"
            f"{cal}; {runs} run{'s' if runs > 1 else ''})")


def print_verdict(s: dict[str, Any], out: str) -> None:
    """Print :func:`verdict_rows` (the human summary of ``validate`` and ``judge``)."""
    print_rows(verdict_rows(s, out))


@contextlib.contextmanager
def stderr_to(path: str | os.PathLike | None) -> Iterator[None]:
    """Send everything written to the process's stderr (fd 2: Python warnings and logging, and C-level
    messages of the solvers, e.g. CasADi's dumps of a failed QP) to ``path`` (appended) while the block runs;
    ``None``: do nothing. Used by ``--quiet``: errors are printed by the CLI after the block, on the terminal."""
    if path is None:
        yield
        return
    sys.stderr.flush()
    saved = os.dup(2)
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_APPEND, 0o644)
    try:
        os.dup2(fd, 2)
        yield
    finally:
        sys.stderr.flush()
        os.dup2(saved, 2)
        os.close(saved)
        os.close(fd)


class _CurrentStream(logging.StreamHandler):
    """A stream handler that writes to whatever ``sys.stdout`` / ``sys.stderr`` is when a record comes, not to
    the stream of the moment it was made (which may be closed or replaced since: a redirected or captured
    stream, the CLI run several times in one process)."""

    def __init__(self, name: str) -> None:
        self._stream_name = name
        super().__init__()

    @property  # type: ignore[override]
    def stream(self) -> Any:
        return getattr(sys, self._stream_name)

    @stream.setter
    def stream(self, value: Any) -> None:  # StreamHandler.__init__ / setStream: the stream is always sys's own
        pass


def configure_logging(verbose: bool = True) -> None:
    """Route the library's ``spaceval`` logger to the terminal: information (the stages of a job) on stdout as
    plain lines when ``verbose``, warnings and errors on stderr as ``spaceval: warning: …``. Replaces the
    handlers an earlier call added (the CLI may run several times in one process, e.g. in tests)."""
    lg = logging.getLogger("spaceval")
    for h in list(lg.handlers):
        if getattr(h, _HANDLER_TAG, False):
            lg.removeHandler(h)
    out = _CurrentStream("stdout")
    out.setFormatter(logging.Formatter("%(message)s"))
    out.addFilter(lambda r: r.levelno < logging.WARNING)
    err = _CurrentStream("stderr")
    err.setLevel(logging.WARNING)
    err.setFormatter(logging.Formatter("spaceval: %(levelname)s: %(message)s"))
    for h in (out, err):
        setattr(h, _HANDLER_TAG, True)
        lg.addHandler(h)
    lg.setLevel(logging.INFO if verbose else logging.WARNING)


def is_terminal(stream: Any = None) -> bool:
    """Whether ``stream`` (default stderr) is a terminal: progress bars there, plain lines elsewhere."""
    s = sys.stderr if stream is None else stream
    try:
        return bool(s.isatty())
    except (AttributeError, ValueError):
        return False


class PlainProgress:
    """Progress off a terminal (a log file, a pipe, CI): one plain line per quarter of each run, no control
    characters."""

    def __init__(self) -> None:
        self.next: dict[str, float] = {}

    def __call__(self, stage: str, t: float, total: float) -> None:
        if total <= 0:
            return
        mark = self.next.setdefault(stage, 0.25)
        if t >= mark * total:
            frac = min(t / total, 1.0)
            print(f"{stage:>10}  {max(t, 0.0):7.1f}/{total:.1f} s simulated ({100 * frac:3.0f} %)", file=sys.stderr,
                  flush=True)
            self.next[stage] = math.floor(frac * 4 + 1e-9) / 4 + 0.25 if frac < 1 else math.inf


class TqdmProgress:
    """A :mod:`tqdm` progress bar per simulated run on stderr: ``progress(stage, t, total)`` in mission time [s]
    (the pre-roll, t < 0, shows as 0); off a terminal, plain lines instead (:class:`PlainProgress`). Use as a
    context manager so the bars close."""

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self.bars: dict[str, Any] = {}
        self.plain = None if is_terminal() else PlainProgress()

    def __call__(self, stage: str, t: float, total: float) -> None:
        if not self.enabled:
            return
        if self.plain is not None:
            self.plain(stage, t, total)
            return
        from tqdm import tqdm

        bar = self.bars.get(stage)
        if bar is None:
            bar = self.bars[stage] = tqdm(total=round(max(total, 0.0), 1), desc=f"{stage:>10}", unit="s",
                                          file=sys.stderr, mininterval=0.5, leave=True,
                                          bar_format="{desc} {bar} {n:.1f}/{total:.1f} s simulated "
                                                     "[{elapsed}<{remaining}]")
        bar.update(round(min(max(t, 0.0), bar.total), 1) - bar.n)  # redraws at most every mininterval
        if t >= total:
            bar.close()

    def close(self) -> None:
        for bar in self.bars.values():
            bar.close()

    def __enter__(self) -> TqdmProgress:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
