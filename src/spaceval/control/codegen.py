"""Compile-and-cache of CasADi generated C code (one shared library per function and problem data).

``compile_function(fn)`` writes ``fn`` as C with :class:`casadi.CodeGenerator`, hashes the generated source
(so the key covers the problem data baked into the code: masses, horizon, constant matrices) together with
the compiler command and the CasADi version, and builds ``<cache>/<name>_<hash>.so`` with the system C
compiler (``$CC`` or ``gcc``) **once**; later calls load the cached library through ``ca.external``. The cache
directory is ``$SPACEVAL_CACHE`` if set, else ``~/.cache/spaceval/codegen`` (``$XDG_CACHE_HOME`` honoured).

The default flags are ``-O3 -march=native`` (the generated code is straight-line floating point: the host's
SIMD and FMA instructions make the NMPC's QP assembly ≈ 30 % faster than ``-O2``; results differ from ``-O2`` by
rounding, ≈ 1e-15 relative). A library built for the host's instruction set must not be loaded on another CPU,
so with ``-march=native`` the cache key also covers the CPU (its model and feature flags); if the compiler
rejects the flag, the portable ``-O2`` build is used.

If compiling or loading is impossible (no compiler, read-only cache, build error, timeout) the original
``fn`` (the CasADi virtual machine, slower) is returned and a warning is logged; nothing is downloaded.
Builds are written to a temporary file and renamed into place, so concurrent processes do not collide.
"""

from __future__ import annotations

import functools
import hashlib
import logging
import os
import platform
import shutil
import subprocess
import tempfile
from pathlib import Path

import casadi as ca

log = logging.getLogger(__name__)

#: portable build of the generated code
PORTABLE_FLAGS: tuple[str, ...] = ("-O2", "-fPIC", "-shared")
#: default: tuned for the host CPU (the cache key then includes the CPU, see :func:`_host_id`)
DEFAULT_FLAGS: tuple[str, ...] = ("-O3", "-march=native", "-fPIC", "-shared")


@functools.cache
def _host_id() -> str:
    """The CPU the libraries are built for: architecture, model name and feature flags (Linux ``/proc/cpuinfo``;
    elsewhere ``platform.processor()``)."""
    parts = [platform.machine(), platform.processor()]
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                key = line.split(":", 1)[0].strip()
                if key in ("model name", "flags", "Features", "CPU part"):
                    parts.append(line.strip())
                    if len(parts) >= 4:
                        break
    except OSError:
        pass
    return "|".join(parts)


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
    if any(f.startswith(("-march=native", "-mcpu=native", "-mtune=native")) for f in flags):
        h.update(_host_id().encode())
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

    ``flags`` are passed to the C compiler (default :data:`DEFAULT_FLAGS`; if the compiler rejects them, the
    portable :data:`PORTABLE_FLAGS` are tried); ``timeout_s`` bounds one build [s]. The returned function has the
    same name, inputs and outputs as ``fn``.
    """
    if not compiled:
        return fn
    if tuple(flags) == DEFAULT_FLAGS:
        try:
            return _compile(fn, flags, timeout_s, quiet=True)
        except subprocess.CalledProcessError:
            log.info("%s: the compiler rejected %s; building with %s", fn.name(), " ".join(flags),
                     " ".join(PORTABLE_FLAGS))
            flags = PORTABLE_FLAGS
        except _Unavailable as exc:
            log.warning("%s: using the CasADi VM for %s (slower)", exc, fn.name())
            return fn
    try:
        return _compile(fn, tuple(flags), timeout_s, quiet=False)
    except _Unavailable as exc:
        log.warning("%s: using the CasADi VM for %s (slower)", exc, fn.name())
        return fn


class _Unavailable(RuntimeError):
    """Compiled code cannot be had (no compiler, build failure, timeout, cache or loading error)."""


def _compile(fn: ca.Function, flags: tuple[str, ...], timeout_s: float | None, quiet: bool) -> ca.Function:
    """Build (once, cached) and load ``fn``; raises :class:`_Unavailable`, or ``CalledProcessError`` when the
    compiler fails and ``quiet`` (the caller then retries with other flags)."""
    cc = _compiler()
    if cc is None:
        raise _Unavailable("no C compiler found ($CC or gcc)")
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
        if quiet:
            raise
        err = exc.stderr.decode(errors="replace")[-2000:] if exc.stderr else ""
        raise _Unavailable(f"compiling {fn.name()} failed (exit {exc.returncode}) {err}") from exc
    except subprocess.TimeoutExpired as exc:
        raise _Unavailable(f"compiling {fn.name()} timed out after {timeout_s} s") from exc
    except (OSError, RuntimeError) as exc:
        raise _Unavailable(f"compiled code for {fn.name()} unavailable ({exc})") from exc


__all__ = ["DEFAULT_FLAGS", "PORTABLE_FLAGS", "cache_dir", "compile_function", "is_cached", "library_path"]
