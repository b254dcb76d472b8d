"""Shared output helpers for the subcommands: JSON (machine) and aligned text (human)."""

from __future__ import annotations

import logging
import sys
from typing import Any

from spaceval.jsonio import to_json

_HANDLER_TAG = "_spaceval_cli"


def print_json(obj: Any) -> None:
    print(to_json(obj))


def print_rows(rows: list[tuple[str, str]]) -> None:
    """Print ``(label, value)`` rows as an aligned two-column table."""
    if not rows:
        return
    w = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")


def configure_logging(verbose: bool = True) -> None:
    """Route the library's ``spaceval`` logger to the terminal: information (the stages of a job) on stdout as
    plain lines when ``verbose``, warnings and errors on stderr as ``spaceval: warning: …``. Replaces the
    handlers an earlier call added (the CLI may run several times in one process, e.g. in tests)."""
    lg = logging.getLogger("spaceval")
    for h in list(lg.handlers):
        if getattr(h, _HANDLER_TAG, False):
            lg.removeHandler(h)
    out = logging.StreamHandler(sys.stdout)
    out.setFormatter(logging.Formatter("%(message)s"))
    out.addFilter(lambda r: r.levelno < logging.WARNING)
    err = logging.StreamHandler(sys.stderr)
    err.setLevel(logging.WARNING)
    err.setFormatter(logging.Formatter("spaceval: %(levelname)s: %(message)s"))
    for h in (out, err):
        setattr(h, _HANDLER_TAG, True)
        lg.addHandler(h)
    lg.setLevel(logging.INFO if verbose else logging.WARNING)


class TqdmProgress:
    """A :mod:`tqdm` progress bar per simulated run on stderr: ``progress(stage, t, total)`` in mission time [s]
    (the pre-roll, t < 0, shows as 0). Use as a context manager so the bars close."""

    def __init__(self, enabled: bool = True) -> None:
        self.enabled = enabled
        self.bars: dict[str, Any] = {}

    def __call__(self, stage: str, t: float, total: float) -> None:
        if not self.enabled:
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
