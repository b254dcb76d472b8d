"""Outputs that are never half-written: atomic directories, atomic files and a writer's lock.

Every command that writes a directory (``plan``, ``map``, ``validate``) does so through
:func:`output_dir`::

    with output_dir(args.out, command="plan") as stage:
        write_plan(result, stage, ...)        # any writer that writes into the directory it is given

* **Lock.** ``DIR``'s sibling ``.DIR.lock`` is locked with ``flock`` (exclusive, non-blocking) for the
  whole command. A second writer into the same directory is refused at once with a
  :class:`~spaceval.errors.SpacevalError` (exit code 2) naming the process that holds it. The kernel releases
  the lock when its holder exits for any reason (also ``kill -9``), so a lock is never stale; the lock file
  itself stays (removing it would race with a waiting writer).
* **Staging.** The writer writes into a fresh sibling ``.DIR.stage-<pid>-<random>``, on the same file system.
* **Commit.** When the ``with`` block ends normally, the staging directory and ``DIR`` are exchanged with one
  ``renameat2(RENAME_EXCHANGE)`` system call (Linux ≥ 3.15; elsewhere two ``rename`` calls, with recovery
  below) and the previous contents are deleted. A reader sees the old complete result or the new complete
  result, never a mixture; files of the previous run never survive beside the new summary.
* **Failure.** If the block raises (bad input, solver failure, Ctrl-C, a full disk), the staging directory
  is deleted, ``DIR`` is left exactly as it was, and the exception carries a note saying so
  (printed by the CLI as ``spaceval: note: ...``). An ``OSError`` while writing becomes a one-line
  :class:`SpacevalError` naming the file.
* **Recovery.** Staging directories of a run killed with ``SIGKILL`` are removed by the next writer of the same
  directory (it holds the lock, so they are dead); if a run died between the two renames of the fallback, the
  previous result is moved back.
* **Safety.** An existing non-empty directory is replaced only if it carries the marker file
  ``.spaceval`` that every output directory gets (so ``-o ~`` cannot delete a home directory).
  ``keep_existing=True`` (``map``) starts the staging directory as a copy of ``DIR``, so files are added,
  never lost.

:func:`atomic_write` and :func:`atomic_file` do the same for single files (temporary sibling, ``fsync``,
``os.replace``).

A long job that must resume after a kill (``spaceval campaign``) cannot stage its whole directory: it uses
:func:`resumable_dir`, the same lock and safety checks, with every result file written atomically in place.
"""

from __future__ import annotations

import contextlib
import ctypes
import ctypes.util
import errno
import fcntl
import json
import os
import secrets
import shutil
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

from spaceval.errors import SpacevalError

MARKER = ".spaceval"
_AT_FDCWD = -100
_RENAME_EXCHANGE = 2


# --- single files ----------------------------------------------------------------------------------------


def _os_error(exc: OSError, target: str | Path, tmp: str | Path | None = None) -> SpacevalError:
    """A one-line error for an OSError while writing, naming the final path (not the temporary one)."""
    what = exc.strerror or str(exc) or exc.__class__.__name__
    name = str(exc.filename) if exc.filename else str(target)
    if tmp is not None and name.startswith(str(tmp)):
        name = str(target) + name[len(str(tmp)):]
    return SpacevalError(f"cannot write ({what})", where=name)


def fsync_file(path: str | Path) -> None:
    """Flush a written file's bytes to disk (before it is renamed or linked into place)."""
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_file(path: str | Path) -> Iterator[Path]:
    """Yield a temporary path beside ``path`` (same suffix, so writers that infer a format from it work);
    when the block ends normally the file is flushed to disk and renamed onto ``path``; otherwise it is
    removed and ``path`` is untouched."""
    target = Path(path)
    parent = target.parent if str(target.parent) else Path(".")
    tmp = parent / f".{target.stem}.tmp-{os.getpid()}-{secrets.token_hex(4)}{target.suffix}"
    try:
        yield tmp
        fsync_file(tmp)
        os.replace(tmp, target)
    except OSError as exc:
        _unlink(tmp)
        raise _os_error(exc, target, tmp) from None
    except BaseException:
        _unlink(tmp)
        raise


def atomic_write(path: str | Path, data: str | bytes, encoding: str = "utf-8") -> Path:
    """Write ``data`` (text or bytes) to ``path`` atomically; returns the path."""
    with atomic_file(path) as tmp:
        if isinstance(data, str):
            tmp.write_text(data, encoding=encoding)
        else:
            tmp.write_bytes(data)
    return Path(path)


def _unlink(p: Path) -> None:
    with contextlib.suppress(FileNotFoundError):
        p.unlink()


# --- the lock ------------------------------------------------------------------------------------------


class DirLock:
    """An exclusive, non-blocking ``flock`` on ``.NAME.lock`` beside the directory ``target``."""

    def __init__(self, target: str | Path, command: str = "") -> None:
        self.target = Path(target)
        self.path = self.target.parent / f".{self.target.name}.lock"
        self.command = command
        self._fd: int | None = None

    def acquire(self) -> DirLock:
        try:
            self.target.parent.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise SpacevalError(f"cannot create the output directory ({exc.strerror})",
                                where=str(self.target)) from None
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise SpacevalError(f"cannot create the output directory's lock file ({exc.strerror}): is "
                                f"{self.target.parent} writable?", where=str(self.path)) from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            holder = _read_holder(fd)
            os.close(fd)
            raise SpacevalError(f"another spaceval process{holder} is writing this directory: wait for it to "
                                "finish or choose another output directory", where=str(self.target)) from None
        except OSError as exc:
            os.close(fd)
            raise SpacevalError(f"cannot lock the output directory ({exc.strerror})", where=str(self.path)) from None
        info = json.dumps({"pid": os.getpid(), "command": self.command,
                           "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
        with contextlib.suppress(OSError):  # the holder's description is informative only
            os.ftruncate(fd, 0)
            os.pwrite(fd, info.encode(), 0)
        self._fd = fd
        return self

    def release(self) -> None:
        if self._fd is not None:
            with contextlib.suppress(OSError):
                os.ftruncate(self._fd, 0)
            os.close(self._fd)  # closing releases the flock
            self._fd = None

    def __enter__(self) -> DirLock:
        return self.acquire()

    def __exit__(self, *exc: object) -> None:
        self.release()


def _read_holder(fd: int) -> str:
    try:
        d = json.loads(os.pread(fd, 4096, 0).decode() or "{}")
    except (OSError, ValueError):
        return ""
    if not isinstance(d, dict) or "pid" not in d:
        return ""
    cmd = f" `spaceval {d['command']}`" if d.get("command") else ""
    return f" (pid {d['pid']}{cmd}, started {d.get('started', '?')})"


# --- atomic directories -----------------------------------------------------------------------------------


def _rename_exchange(a: Path, b: Path) -> bool:
    """Atomically exchange two paths (Linux renameat2); False if the system cannot."""
    libc_name = ctypes.util.find_library("c")
    if libc_name is None:
        return False
    libc = ctypes.CDLL(libc_name, use_errno=True)
    fn = getattr(libc, "renameat2", None)
    if fn is None:
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    if fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.EINVAL, errno.ENOSYS, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(b))


def _fsync_dir(d: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(d, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def is_spaceval_output(d: Path) -> bool:
    return (d / MARKER).is_file()


def _recover(target: Path) -> None:
    """Under the lock: remove dead runs' staging directories; restore a result a dead run had moved aside."""
    parent, name = target.parent, target.name
    olds = sorted(parent.glob(f".{name}.old-*"))
    if olds and not target.exists():
        os.rename(olds[-1], target)
        olds = olds[:-1]
    for p in [*parent.glob(f".{name}.stage-*"), *olds]:
        shutil.rmtree(p, ignore_errors=True)


def _check_target(target: Path, keep_existing: bool) -> None:
    if target.exists() and not target.is_dir():
        raise SpacevalError("exists and is not a directory (give a directory path)", where=str(target))
    if not target.exists() or keep_existing:
        return
    if any(target.iterdir()) and not is_spaceval_output(target):
        raise SpacevalError(f"exists, is not empty and was not written by spaceval (no {MARKER} marker): "
                            "refusing to replace it; choose a new or empty directory", where=str(target))
    if not os.access(target, os.W_OK | os.X_OK):
        raise SpacevalError("the output directory is not writable", where=str(target))


def check_output_target(target: str | Path, command: str = "", inputs: Sequence[str | Path | None] = ()) -> None:
    """Raise now the error :func:`output_dir` would raise for ``target`` (not a directory, not spaceval's, not
    writable, a campaign's, another command's), for a job that computes for long before it writes; and refuse a
    ``target`` that is or holds one of ``inputs`` (the files the command reads: replacing it would lose them) or
    lies inside an input directory (a judgement inside the plan directory it judges against)."""
    t = _resolve(target)
    for f in inputs:
        if not f:
            continue
        r = Path(os.path.realpath(f))
        if r == t or t in r.parents:
            raise SpacevalError(f"holds {f}, which this command reads: refusing to replace it with the output of "
                                f"`spaceval {command or 'this command'}`; choose another output directory",
                                where=str(target))
        if r.is_dir() and r in t.parents:
            raise SpacevalError(f"lies inside {f}, which this command reads: refusing to write the output of "
                                f"`spaceval {command or 'this command'}` into an input; choose a directory outside "
                                "it", where=str(target))
    _check_target(t, keep_existing=False)
    _refuse_others(t, command)


#: commands whose outputs may replace each other's (``map`` adds to a plan's directory; ``save plan`` is the
#: Python API's ``plan``); every other command replaces only its own outputs
_FAMILIES = {"plan": "plan", "map": "plan", "save plan": "plan"}


def _refuse_others(target: Path, command: str) -> None:
    """What ``target``'s marker says may not be replaced by ``command``'s output: a directory kept by
    :func:`resumable_dir` (a campaign: hours of runs; e.g. ``campaign --rerun I -o`` the campaign's own directory),
    never; another command's output (``validate -o`` a judged pool run's directory), neither. A directory without
    a readable marker or a command name (older outputs, tests) is not refused here."""
    try:
        info = json.loads((target / MARKER).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return
    if not isinstance(info, dict):
        return
    if info.get("resumable"):
        raise SpacevalError(f"holds the results of `spaceval {info.get('command', '?')}` (kept run by run): "
                            f"refusing to replace them with the output of `{command or 'this command'}`; "
                            "choose another directory", where=str(target))
    theirs = info.get("command")
    if command and theirs and _FAMILIES.get(theirs, theirs) != _FAMILIES.get(command, command):
        raise SpacevalError(f"holds the output of `spaceval {theirs}`: refusing to replace it with the output of "
                            f"`spaceval {command}`; choose another directory (or remove this one)", where=str(target))


def file_sha256(path: str | Path | None) -> str | None:
    """The SHA-256 of a file's bytes as hex, None if there is no such readable file (records name what they came
    from: missions, plans, platforms)."""
    import hashlib

    if not path:
        return None
    try:
        return hashlib.sha256(Path(path).read_bytes()).hexdigest()
    except OSError:
        return None


def _resolve(target: str | Path) -> Path:
    """The directory a job writes: a symlink's target (the link is kept), ``.``/``..`` made absolute."""
    if not str(target).strip():  # Path('') is '.': the working directory, which nobody meant
        raise SpacevalError("the output directory is empty: give the directory to write", where="-o")
    target = Path(target)
    if target.is_symlink():  # replace the directory the link points to, keep the link
        target = Path(os.path.realpath(target))
    if not target.name or target.name in (".", ".."):
        target = Path(os.path.abspath(target))
    return target


def _recover_or_raise(target: Path) -> None:
    """Finish or undo a previous writer's interrupted rename (under the lock); an OS error as a clear error."""
    try:
        _recover(target)
    except OSError as exc:
        raise _os_error(exc, target) from None


@contextlib.contextmanager
def output_dir(target: str | Path, command: str = "", keep_existing: bool = False) -> Iterator[Path]:
    """Lock ``target``, yield a fresh staging directory and put it in place of ``target`` atomically when
    the block ends normally (see the module docstring). ``keep_existing``: start from a copy of ``target``."""
    target = _resolve(target)
    with DirLock(target, command):
        _recover_or_raise(target)
        _check_target(target, keep_existing)
        _refuse_others(target, command)
        existed = target.exists()
        stage = target.parent / f".{target.name}.stage-{os.getpid()}-{secrets.token_hex(4)}"
        try:
            if keep_existing and existed:
                shutil.copytree(target, stage, symlinks=True)
            else:
                stage.mkdir()
        except OSError as exc:
            shutil.rmtree(stage, ignore_errors=True)
            raise _os_error(exc, target, stage) from None
        kept = (f"{target}: left unchanged (the previous complete result is kept)" if existed
                else f"{target}: nothing written")
        state = {"committed": False}
        try:
            yield stage
            (stage / MARKER).write_text(json.dumps({"command": command, "complete": True,
                                                    "written": time.strftime("%Y-%m-%dT%H:%M:%S%z")}) + "\n",
                                        encoding="utf-8")
            _commit(stage, target, existed, state)
        except OSError as exc:
            shutil.rmtree(stage, ignore_errors=True)
            if state["committed"]:
                raise
            err = _os_error(exc, target, stage)
            err.add_note(kept)
            raise err from None
        except BaseException as exc:
            shutil.rmtree(stage, ignore_errors=True)
            if not state["committed"]:
                exc.add_note(kept)
            raise


@contextlib.contextmanager
def resumable_dir(target: str | Path, command: str = "", kind_file: str | None = None) -> Iterator[Path]:
    """Lock ``target`` for the whole block and yield the directory itself (created if missing), for a long job
    that keeps its results file by file and resumes (``spaceval campaign``; see the module docstring for the
    lock). Unlike :func:`output_dir` nothing is staged: the job writes each file with :func:`atomic_write` /
    :func:`atomic_file` as it finishes, so a kill loses no finished file and never leaves a half-written one, and
    the next run of the same job finds them. The marker says ``"complete": false`` while the block runs and
    ``true`` when it ends normally; an existing directory is used only if it is empty or spaceval wrote it, and,
    with ``kind_file``, only if it holds that file (a directory of another command is refused, not mixed into).
    """
    target = _resolve(target)
    with DirLock(target, command):
        _recover_or_raise(target)
        _check_target(target, keep_existing=False)
        if (kind_file is not None and target.exists() and any(p.name != MARKER for p in target.iterdir())
                and not (target / kind_file).exists()):
            raise SpacevalError(f"holds spaceval output of another command (no {kind_file}): refusing to mix "
                                "into it; choose a new or empty directory", where=str(target))
        try:
            target.mkdir(parents=True, exist_ok=True)
            marker = {"command": command, "complete": False, "resumable": True,
                      "started": time.strftime("%Y-%m-%dT%H:%M:%S%z")}
            atomic_write(target / MARKER, json.dumps(marker) + "\n")
        except OSError as exc:
            raise _os_error(exc, target) from None
        try:
            yield target
        except BaseException as exc:
            exc.add_note(f"{target}: the results finished so far are kept; run the same command again to resume")
            raise
        marker.update({"complete": True, "written": time.strftime("%Y-%m-%dT%H:%M:%S%z")})
        atomic_write(target / MARKER, json.dumps(marker) + "\n")


def _commit(stage: Path, target: Path, existed: bool, state: dict[str, bool]) -> None:
    if not existed:
        os.rename(stage, target)
        state["committed"] = True
    elif _rename_exchange(stage, target):
        state["committed"] = True
        shutil.rmtree(stage, ignore_errors=True)  # holds the previous result now
    else:
        old = target.parent / f".{target.name}.old-{os.getpid()}-{secrets.token_hex(4)}"
        os.rename(target, old)
        os.rename(stage, target)
        state["committed"] = True
        shutil.rmtree(old, ignore_errors=True)
    _fsync_dir(target.parent)
