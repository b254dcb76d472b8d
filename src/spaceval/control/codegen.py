"""Compile-and-cache of CasADi generated C code (one shared library per function and problem data).

``compile_function(fn)`` writes ``fn`` as C with :class:`casadi.CodeGenerator`, hashes the generated source
(so the key covers the problem data baked into the code: masses, horizon, constant matrices) together with
the compiler command and the CasADi version, and builds ``<cache>/<name>_<hash>.so`` with the system C
compiler (``$CC`` or ``gcc``) **once**; later calls load the cached library through ``ca.external``. The cache
directory is ``$SPACEVAL_CACHE`` if set, else ``~/.cache/spaceval/codegen`` (``$XDG_CACHE_HOME`` honoured).

If compiling or loading is impossible (no compiler, read-only cache, build error, timeout) the original
``fn`` (the CasADi virtual machine, slower) is returned and a warning is logged; nothing is downloaded.
Builds are written to a temporary file and renamed into place, so concurrent processes do not collide.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

log = logging.getLogger(__name__)

DEFAULT_FLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-shared")


def cache_dir() -> Path:
    """The per-user cache folder of compiled CasADi code (created on demand by :func:`compile_function`)."""
    env = os.environ.get("SPACEVAL_CACHE")
    if env:
        return Path(env).expanduser() / "codegen"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg).expanduser() if xdg else Path.home() / ".cache"
    return base / "spaceval" / "codegen"


def _compiler() -> str | None:
    cc = os.environ.get("CC", "gcc")
    return shutil.which(cc)


def _generate(fn: ca.Function, workdir: Path) -> Path:
    cname = f"{fn.name()}.c"
    gen = ca.CodeGenerator(cname, {"with_header": False, "mex": False})
    gen.add(fn)
    out = gen.generate(str(workdir) + os.sep)
    return Path(out)


def library_path(fn: ca.Function, flags: tuple[str, ...] = DEFAULT_FLAGS) -> Path:
    """The cache path the compiled library of ``fn`` has (whether or not it is built yet)."""
    with tempfile.TemporaryDirectory(prefix="spaceval_cg_") as tmp:
        src = _generate(fn, Path(tmp))
        return _library_path_of(fn, src.read_bytes(), flags)


def _library_path_of(fn: ca.Function, code: bytes, flags: tuple[str, ...]) -> Path:
    h = hashlib.sha256()
    h.update(code)
    h.update(" ".join(flags).encode())
    h.update(ca.__version__.encode())
    h.update(str(_compiler()).encode())
    return cache_dir() / f"{fn.name()}_{h.hexdigest()[:20]}.so"


def is_cached(fn: ca.Function, flags: tuple[str, ...] = DEFAULT_FLAGS) -> bool:
    """True if a compiled library of ``fn`` (same generated code and flags) is in the cache."""
    return library_path(fn, flags).is_file()


def compile_function(
    fn: ca.Function,
    compiled: bool = True,
    flags: tuple[str, ...] = DEFAULT_FLAGS,
    timeout_s: float | None = 600.0,
) -> ca.Function:
    """``fn`` as compiled code (cached), or ``fn`` itself if ``compiled`` is False or building fails.

    ``flags`` are passed to the C compiler (default ``-O2 -fPIC -shared``); ``timeout_s`` bounds one build [s].
    The returned function has the same name, inputs and outputs as ``fn``.
    """
    if not compiled:
        return fn
    cc = _compiler()
    if cc is None:
        log.warning("no C compiler found ($CC or gcc): using the CasADi VM for %s (slower)", fn.name())
        return fn
    try:
        with tempfile.TemporaryDirectory(prefix="spaceval_cg_") as tmp:
            src = _generate(fn, Path(tmp))
            lib = _library_path_of(fn, src.read_bytes(), flags)
            if not lib.is_file():
                lib.parent.mkdir(parents=True, exist_ok=True)
                log.info("compiling %s -> %s (once; cached)", fn.name(), lib)
                tmp_lib = Path(tmp) / lib.name
                subprocess.run([cc, *flags, str(src), "-o", str(tmp_lib), "-lm"], check=True,
                               capture_output=True, timeout=timeout_s)
                part = lib.with_suffix(f".{os.getpid()}.part")
                shutil.copyfile(tmp_lib, part)
                os.replace(part, lib)
        return ca.external(fn.name(), str(lib))
    except subprocess.CalledProcessError as exc:
        err = exc.stderr.decode(errors="replace")[-2000:] if exc.stderr else ""
        log.warning("compiling %s failed (exit %s): using the CasADi VM. %s", fn.name(), exc.returncode, err)
    except subprocess.TimeoutExpired:
        log.warning("compiling %s timed out after %s s: using the CasADi VM", fn.name(), timeout_s)
    except (OSError, RuntimeError) as exc:
        log.warning("compiled code for %s unavailable (%s): using the CasADi VM", fn.name(), exc)
    return fn


__all__ = ["DEFAULT_FLAGS", "cache_dir", "compile_function", "is_cached", "library_path"]
