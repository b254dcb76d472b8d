"""An output directory written completely or not at all (temporary sibling + rename), one writer at a time."""

from __future__ import annotations

import contextlib
import os
import shutil
from collections.abc import Iterator
from pathlib import Path

from spaceval.errors import SpacevalError


def check_replaceable(out: str | Path) -> None:
    """Refuse (before any work) an ``out`` that :func:`replace_dir` would not replace."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise SpacevalError("exists and is not a directory", where=str(out))
    if out.is_dir() and any(out.iterdir()) and not (out / "summary.json").exists():
        raise SpacevalError("exists, is not empty and is not a spaceval output (no summary.json): not replaced",
                            where=str(out))


@contextlib.contextmanager
def replace_dir(out: str | Path) -> Iterator[Path]:
    """Yield a fresh temporary directory next to ``out``; on success it replaces ``out`` (renamed into place),
    on an error it is removed and ``out`` is left as it was. An existing ``out`` is replaced only if it is
    empty or a spaceval output (has ``summary.json``). A second concurrent writer of ``out`` is refused
    (a lock file ``.<name>.lock`` beside it)."""
    out = Path(out)
    parent = out.parent
    try:
        parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SpacevalError(f"cannot create the output directory ({exc})", where=str(out)) from None
    check_replaceable(out)
    lock = parent / f".{out.name}.lock"
    try:
        fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
    except FileExistsError:
        raise SpacevalError(f"another writer holds {lock.name} (remove it if no spaceval process is running)",
                            where=str(out)) from None
    os.write(fd, str(os.getpid()).encode())
    os.close(fd)
    tmp = parent / f".{out.name}.tmp-{os.getpid()}"
    try:
        shutil.rmtree(tmp, ignore_errors=True)
        tmp.mkdir()
        try:
            yield tmp
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        old = parent / f".{out.name}.old-{os.getpid()}"
        if out.exists():
            out.rename(old)
        tmp.rename(out)
        shutil.rmtree(old, ignore_errors=True)
    finally:
        lock.unlink(missing_ok=True)
