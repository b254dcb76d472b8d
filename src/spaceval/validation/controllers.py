"""Controllers as plugins: what a run flies is named by an *entry*, built by a *factory* from one documented
:class:`ControllerContext`, and checked against the :class:`~spaceval.sim.plant.Controller` protocol before and
during the run.

An entry is one of

* a registered name: ``nmpc`` (the built-in NMPC, :func:`nmpc`; the default) or any name an installed package
  declares in the entry-point group ``spaceval.controllers`` (``[project.entry-points."spaceval.controllers"]
  mylab = "mylab.control:make"``);
* ``package.module:factory`` (importable where the run executes: on every Dask worker of a campaign);
* ``path/to/file.py:factory`` (a file; relative paths from the mission's folder when the entry comes from a
  mission file, else from the working directory).

A factory is called as ``factory(context)`` and returns an object with ``step(t, x, d_hat)`` (returning an object
with a 6-vector ``u``, e.g. :class:`~spaceval.control.nmpc.ControlOutput` or :class:`Wrench`) and ``reset()``.
``context.params`` holds the entry's parameters (the mission's ``params:`` or ``--controller-param``).
``context.default_controller(**overrides)`` builds the built-in NMPC of this run (``overrides``: fields of
:class:`~spaceval.control.nmpc.NMPCSettings`), so a plugin can wrap or extend it; the built-in entry itself is
just ``nmpc(context) = context.default_controller(**context.params)``.

The framework wires everything a correct run needs (:func:`spaceval.validation.scenario.fly`): the reference with
the M_sp feed-forward (``context.reference``), the velocity source (the EKF's twist or the measurement, in the
``x`` the controller gets), the disturbance estimate ``d_hat`` (underwater: the space-model EKF's, the
space-equivalent disturbance), the pre-roll and the logging. Underwater, ``u`` is the wrench applied to the
robot: a controller that plans with M_sp maps its spacecraft wrench through ``context.feedback_equivalence`` and
may report it as ``u_space`` (logged, and what the space-model EKF is driven with); without ``u_space`` the
applied ``u`` is taken for it.

:class:`CheckedController` guards a run: a dry call before it (type, shape, finiteness of the output) and every
step during it; a controller that raises or returns a bad value ends the run with a :class:`ControllerError`
naming the controller, the time and what was wrong.
"""

from __future__ import annotations

import functools
import hashlib
import importlib
import importlib.util
import inspect
import math
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.sim.plant import Controller

#: the entry-point group installed packages register controller factories in
ENTRY_POINT_GROUP = "spaceval.controllers"
#: the built-in controller's entry (the default)
BUILTIN = "nmpc"
#: registered names shipped with spaceval -> their ``module:factory``
BUILTINS: dict[str, str] = {BUILTIN: "spaceval.validation.controllers:nmpc"}


class ControllerError(SpacevalError):
    """A controller that broke its protocol or failed during a run (the message names it, the time and why)."""


@dataclass(frozen=True, eq=False)
class Wrench:
    """The simplest :class:`~spaceval.sim.plant.ControlStep`: the applied body wrench ``u`` (6,) [N, N·m] and,
    underwater, the spacecraft wrench ``u_space`` (6,) it was mapped from (None: the same as ``u``)."""

    u: np.ndarray
    u_space: np.ndarray | None = None
    status: str = "ok"


@dataclass(frozen=True, eq=False)
class ControllerSpec:
    """Which controller a run flies: ``entry`` (see the module docstring), its ``params`` (plain data: numbers,
    strings, lists, mappings), and ``base_dir``: the folder a relative file entry is resolved from (the
    mission's; None: the working directory). Pickles (campaigns ship it to the workers, which resolve it).
    ``factory``: a factory given in Python (``fly(sc, controller=callable)``), used as it is instead of resolving
    ``entry`` (which then only names it)."""

    entry: str = BUILTIN
    params: Mapping[str, Any] = field(default_factory=dict)
    base_dir: str | None = None
    factory: Callable[[Any], Any] | None = None

    @classmethod
    def of_factory(cls, factory: Callable[[Any], Any]) -> ControllerSpec:
        """The spec of a factory given in Python, named ``module:qualname``."""
        name = f"{getattr(factory, '__module__', '?')}:{getattr(factory, '__qualname__', type(factory).__name__)}"
        return cls(name, {}, None, factory)

    @property
    def is_builtin(self) -> bool:
        return self.entry == BUILTIN


@dataclass(frozen=True, eq=False)
class ControllerContext:
    """Everything a controller factory gets, frozen (SI units; frames as in docs/conventions.md).

    * ``role``: ``"underwater"`` or ``"space"``; ``platform``: the robot flown; ``space_platform``: the spacecraft
      whose model the controller plans with (the same object on a space run);
    * ``space_model``: M_sp (:class:`~spaceval.models.control_affine.ControlAffineModel`, with the orbital terms
      when the space platform has an orbit), ``underwater_model``: M_uw (None on a space run);
    * ``feedback_equivalence``: underwater, ``(x (13,), u_sp (6,)) -> u_uw (6,)``, eq. 19 compiled (``u_uw =
      g_uw⁺(f_sp + g_sp u_sp − f_uw)``: the robot then moves as M_sp driven by ``u_sp``); None on a space run;
    * ``U``: the robot's box ``(lower (6), upper (6))``; ``U_polytope``: ``(H, b)``, U ∩ its thrusters' wrench
      zonotope (what it can really produce); ``U_tightened``: ``(H, b̌)``, that set ⊖ α*·K(q)·D for every attitude
      q the mission can take (the inputs left once α*·D is rejected; eq. 14–15); ``D``: the robot's disturbance box;
    * ``alpha``: α*; ``rates``: :class:`~spaceval.sim.config.RunRates` (``control_hz`` is the step rate);
      ``control_period_s``;
    * ``reference``: the :class:`~spaceval.control.reference.Reference` to track, in *run* time (``preroll_s`` of
      rest at the start pose first, then the plan; ``reference.states(t)`` (n, 13), and with the feed-forward
      ``reference.input_values(t)`` (n, 6), the M_sp wrench that makes M_sp follow it); ``knots``: the plan's knots
      in mission time; ``preroll_s``;
    * ``mission``, ``formula`` (φ or φ_uw), ``plan_t``, ``plan_pose`` (k, 6), ``seed``;
    * ``params``: the entry's parameters; ``nmpc``: the built-in NMPC's settings for this run;
      ``default_controller(**overrides)``: the built-in NMPC of this run (with its reference set).
    """

    role: str
    platform: Any
    space_platform: Any
    space_model: Any
    underwater_model: Any
    feedback_equivalence: Callable[[np.ndarray, np.ndarray], np.ndarray] | None
    U: tuple[np.ndarray, np.ndarray]
    U_polytope: tuple[np.ndarray, np.ndarray]
    U_tightened: tuple[np.ndarray, np.ndarray]
    D: tuple[np.ndarray, np.ndarray]
    alpha: float
    rates: Any
    reference: Any
    knots: Any
    preroll_s: float
    mission: Any
    formula: Any
    plan_t: np.ndarray
    plan_pose: np.ndarray
    seed: int
    params: Mapping[str, Any]
    nmpc: Any
    default_controller: Callable[..., Any]
    entry: str = BUILTIN

    @property
    def control_period_s(self) -> float:
        return 1.0 / float(self.rates.control_hz)


# --- resolving entries -----------------------------------------------------------------------------------------


def registered() -> dict[str, str]:
    """Registered names -> ``module:factory``: the built-ins and the ``spaceval.controllers`` entry points (read
    once per process: scanning the installed distributions costs tens of ms, and a campaign resolves its
    controllers for every run)."""
    return dict(_registered())


@functools.lru_cache(maxsize=1)
def _registered() -> tuple[tuple[str, str], ...]:
    from importlib.metadata import entry_points

    out = dict(BUILTINS)
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        out.setdefault(ep.name, ep.value)
    return tuple(out.items())


def _file_module(path: Path, entry: str) -> Any:
    """Import the Python file ``path`` once per content (a module name derived from its resolved path)."""
    key = "spaceval_plugin_" + hashlib.sha256(str(path).encode()).hexdigest()[:16]
    mod = sys.modules.get(key)
    if mod is not None and getattr(mod, "__file__", None) == str(path):
        return mod
    spec = importlib.util.spec_from_file_location(key, path)
    if spec is None or spec.loader is None:
        raise ControllerError(f"controller '{entry}': {path} is not a Python module")
    mod = importlib.util.module_from_spec(spec)
    sys.modules[key] = mod
    try:
        spec.loader.exec_module(mod)
    except Exception as exc:  # noqa: BLE001 (a plugin's import error, reported on one line)
        del sys.modules[key]
        raise ControllerError(f"controller '{entry}': importing {path} failed: {type(exc).__name__}: {exc}") from None
    return mod


def _split(entry: str) -> tuple[str, str]:
    target, sep, attr = entry.rpartition(":")
    if not sep or not target or not attr:
        names = ", ".join(sorted(registered()))
        raise ControllerError(f"unknown controller '{entry}' (registered: {names}; or give 'package.module:factory' "
                              "or 'path/to/file.py:factory')")
    return target, attr


def resolve(spec: ControllerSpec) -> tuple[Callable[[ControllerContext], Any], dict[str, Any]]:
    """The factory of ``spec`` and its provenance: ``entry``, ``target`` (``module:factory``), ``module``, ``file``
    (the module's source), ``sha256`` of that file, ``version`` (the module's ``__version__`` or its
    distribution's), ``params``. :class:`ControllerError` (one line) if it cannot be imported or is not callable."""
    if spec.factory is not None:
        return spec.factory, provenance(spec, inspect.getmodule(spec.factory), spec.entry)
    entry = spec.entry.strip()
    target = registered().get(entry, entry)
    modname, attr = _split(target)
    if modname.endswith(".py") or "/" in modname or "\\" in modname:
        path = Path(modname).expanduser()
        if not path.is_absolute() and spec.base_dir is not None:
            path = Path(spec.base_dir) / path
        if not path.is_file():
            raise ControllerError(f"controller '{entry}': no such file {path}")
        module = _file_module(path.resolve(), entry)
    else:
        try:
            module = importlib.import_module(modname)
        except ImportError as exc:
            raise ControllerError(f"controller '{entry}': cannot import module '{modname}' ({exc}); is it "
                                  "installed (or on PYTHONPATH) where the run executes?") from None
        except Exception as exc:  # noqa: BLE001 (a plugin's import error, reported on one line)
            raise ControllerError(f"controller '{entry}': importing '{modname}' failed: {type(exc).__name__}: "
                                  f"{exc}") from None
    obj: Any = module
    for part in attr.split("."):
        if not hasattr(obj, part):
            raise ControllerError(f"controller '{entry}': module '{module.__name__}' has no '{attr}'")
        obj = getattr(obj, part)
    if not callable(obj):
        raise ControllerError(f"controller '{entry}': '{attr}' is not callable (a factory: context -> controller)")
    return obj, provenance(spec, module, target)


def provenance(spec: ControllerSpec, module: Any, target: str) -> dict[str, Any]:
    """What a summary records of the controller that flew (see :func:`resolve`)."""
    src = None
    try:
        src = inspect.getsourcefile(module)
    except TypeError:
        src = None
    sha = _file_sha256(str(Path(src).resolve()), *_stat(src)) if src and Path(src).is_file() else ""
    return {"entry": spec.entry, "target": target, "module": getattr(module, "__name__", None),
            "file": str(Path(src).resolve()) if src else None, "sha256": sha or None,
            "version": _version(module), "params": _plain(dict(spec.params))}


def _stat(path: str) -> tuple[int, int]:
    st = Path(path).stat()
    return st.st_mtime_ns, st.st_size


@functools.lru_cache(maxsize=64)
def _file_sha256(path: str, mtime_ns: int, size: int) -> str:
    """SHA-256 of a module's source (cached per path, modification time and size)."""
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _version(module: Any) -> str | None:
    v = getattr(module, "__version__", None)
    if isinstance(v, str):
        return v
    return _distribution_version(str(getattr(module, "__name__", "")).split(".")[0])


@functools.lru_cache(maxsize=64)
def _distribution_version(top: str) -> str | None:
    """``"<distribution> <version>"`` of the installed distribution providing the top-level package ``top``
    (cached: :func:`importlib.metadata.packages_distributions` scans every installed distribution)."""
    from importlib.metadata import PackageNotFoundError, packages_distributions, version

    for dist in packages_distributions().get(top, []):
        try:
            return f"{dist} {version(dist)}"
        except PackageNotFoundError:
            continue
    return None


def _plain(v: Any) -> Any:
    if isinstance(v, Mapping):
        return {str(k): _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    if isinstance(v, np.ndarray):
        return v.tolist()
    return v


def build(spec: ControllerSpec, context: ControllerContext) -> tuple[CheckedController, dict[str, Any]]:
    """Resolve ``spec``, call its factory with ``context`` and check the result's protocol; returns the guarded
    controller and the provenance (:func:`resolve`)."""
    factory, prov = resolve(spec)
    try:
        ctrl = factory(context)
    except SpacevalError:
        raise
    except Exception as exc:  # noqa: BLE001 (a plugin's error, reported on one line)
        raise ControllerError(f"controller '{spec.entry}': its factory raised {type(exc).__name__}: {exc}") from None
    return CheckedController(ctrl, spec.entry), prov


# --- the built-in entry ----------------------------------------------------------------------------------------


def nmpc(context: ControllerContext) -> Any:
    """The built-in controller: the space NMPC (eq. mpc_sp), or underwater the feedback-equivalent NMPC predicting
    with M_sp (eq. mpc_uw); ``context.params``: :class:`~spaceval.control.nmpc.NMPCSettings` fields (``Q``,
    ``R``, ``P``, ``P_scale``, …) over the run's settings."""
    return context.default_controller(**dict(context.params))


# --- the protocol guard ----------------------------------------------------------------------------------------


class CheckedController:
    """``inner`` behind the protocol checks (see the module docstring): attributes pass through, ``step`` returns
    ``inner``'s output unchanged when it is valid (so a guarded run is the unguarded run, bit for bit)."""

    def __init__(self, inner: Any, entry: str) -> None:
        self.inner = inner
        self.entry = entry
        name = type(inner).__name__
        if isinstance(inner, np.ndarray) or not isinstance(inner, Controller):
            missing = [m for m in ("step", "reset") if not callable(getattr(inner, m, None))]
            raise ControllerError(f"controller '{entry}': its factory returned a {name} without "
                                  f"{' and '.join(missing) or 'the protocol'}(): a controller needs step(t, x, d_hat) "
                                  "returning an object with a 6-vector u, and reset()")
        self._step = inner.step

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def reset(self) -> None:
        try:
            self.inner.reset()
        except SpacevalError:
            raise
        except Exception as exc:  # noqa: BLE001 (a plugin's error, reported on one line)
            raise ControllerError(f"controller '{self.entry}': reset() raised {type(exc).__name__}: {exc}") from None

    def step(self, t: float, x: np.ndarray, d_hat: np.ndarray) -> Any:
        try:
            out = self._step(t, x, d_hat)
        except SpacevalError as exc:
            raise ControllerError(f"controller '{self.entry}' failed at t = {t:.2f} s: {exc}") from None
        except Exception as exc:  # noqa: BLE001 (a plugin's error, reported on one line)
            raise ControllerError(f"controller '{self.entry}' failed at t = {t:.2f} s: step() raised "
                                  f"{type(exc).__name__}: {exc}") from None
        check_output(out, self.entry, t)
        return out

    def dry_run(self, x0: np.ndarray) -> None:
        """One step at t = 0 from ``x0`` with d̂ = 0, then ``reset()``: protocol errors before the run."""
        self.reset()
        self.step(0.0, np.asarray(x0, float).copy(), np.zeros(6))
        self.reset()


def _plain_wrench(v: Any) -> bool:
    """A float64 NumPy 6-vector with finite entries (what the built-in NMPC returns): checked at once."""
    return type(v) is np.ndarray and v.shape == (6,) and v.dtype == np.float64 and math.isfinite(float(v.sum()))


def check_output(out: Any, entry: str, t: float) -> None:
    """Raise :class:`ControllerError` unless ``out`` has a finite 6-vector ``u`` (and, if given, ``u_space``)."""
    us = getattr(out, "u_space", None)
    if _plain_wrench(getattr(out, "u", None)) and (us is None or _plain_wrench(us)):
        return  # (a sum of finite entries that overflows is sent on to the full check, which passes it)
    where = f"controller '{entry}' at t = {t:.2f} s"
    if isinstance(out, (np.ndarray, list, tuple)) or not hasattr(out, "u"):
        raise ControllerError(f"{where}: step() returned a {type(out).__name__}, not an object with a wrench u "
                              "(return spaceval.validation.controllers.Wrench(u) or an object with attribute u)")
    for name in ("u", "u_space"):
        v = getattr(out, name, None)
        if v is None and name == "u_space":
            continue
        try:
            a = np.asarray(v, dtype=float)
        except (TypeError, ValueError):
            raise ControllerError(f"{where}: {name} is a {type(v).__name__}, not numbers") from None
        if a.shape != (6,):
            raise ControllerError(f"{where}: {name} has shape {a.shape}, expected (6,) [Fx, Fy, Fz, τx, τy, τz]")
        if not np.isfinite(a).all():
            j = int(np.flatnonzero(~np.isfinite(a))[0])
            raise ControllerError(f"{where}: {name}[{j}] is {a[j]} (not finite)")


def parse_controller_option(text: str, base_dir: str | None = None) -> tuple[str, ControllerSpec]:
    """``SIDE=ENTRY`` (``--controller``) -> (side, spec); :class:`SpacevalError` naming the option otherwise."""
    side, sep, entry = text.partition("=")
    side, entry = side.strip(), entry.strip()
    if not sep or side not in ("underwater", "space") or not entry:
        raise SpacevalError(f"--controller '{text}': expected SIDE=ENTRY with SIDE underwater or space (e.g. "
                            "underwater=examples/controllers/pd.py:make)")
    return side, ControllerSpec(entry, {}, base_dir)


def finite_params(params: Mapping[str, Any], where: str) -> None:
    """Refuse parameters that are not plain data (numbers must be finite)."""
    def walk(v: Any, path: str) -> None:
        if isinstance(v, Mapping):
            for k, x in v.items():
                walk(x, f"{path}.{k}")
        elif isinstance(v, (list, tuple)):
            for i, x in enumerate(v):
                walk(x, f"{path}[{i}]")
        elif isinstance(v, bool) or v is None or isinstance(v, str):
            return
        elif isinstance(v, (int, float)):
            if not math.isfinite(float(v)):
                raise SpacevalError(f"controller parameter {path} is {v}: not finite", where=where)
        else:
            raise SpacevalError(f"controller parameter {path} is a {type(v).__name__}: parameters are plain data",
                                where=where)
    walk(dict(params), "params")
