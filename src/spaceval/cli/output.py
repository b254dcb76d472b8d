"""Shared output helpers for the subcommands: JSON (machine) and aligned text (human)."""

from __future__ import annotations

import contextlib
import json
import math
import os
import sys
from collections.abc import Iterator
from typing import Any

import numpy as np


def _plain(obj: Any) -> Any:
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return v
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.bool_,)):
        return bool(obj)
    return obj


def to_json(obj: Any) -> str:
    """JSON text of ``obj`` with NumPy values made plain and infinities as strings."""
    return json.dumps(_plain(obj), indent=2, allow_nan=False)


def print_json(obj: Any) -> None:
    print(to_json(obj))


def print_rows(rows: list[tuple[str, str]]) -> None:
    """Print ``(label, value)`` rows as an aligned two-column table."""
    if not rows:
        return
    w = max(len(k) for k, _ in rows)
    for k, v in rows:
        print(f"{k:<{w}}  {v}")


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
