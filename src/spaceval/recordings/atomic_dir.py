"""The early check of an output directory that :func:`spaceval.atomic.output_dir` will replace."""

from __future__ import annotations

from pathlib import Path

from spaceval.atomic import is_spaceval_output
from spaceval.errors import SpacevalError


def check_replaceable(out: str | Path) -> None:
    """Refuse (before any work) an ``out`` that :func:`spaceval.atomic.output_dir` would not replace: a file, or a
    non-empty directory that is not a spaceval output."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SpacevalError("exists and is not a directory", where=str(out))
    if out.is_dir() and any(out.iterdir()) and not is_spaceval_output(out):
        raise SpacevalError("exists, is not empty and is not a spaceval output: not replaced", where=str(out))
