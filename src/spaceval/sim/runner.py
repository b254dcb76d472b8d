"""Closed-loop runner: plant + controller + estimators at their own rates -> :class:`RunLog`.

Time is counted in simulation ticks (``RunRates.sim_hz``, which must equal the plant's rate); every rate
divides the simulation rate, so each event falls on a tick. At a tick ``k`` (time ``t = k·dt``), in order:

1. **log** (every ``log`` ticks): true state, measurement, and the actuator / disturbance signals at ``t``
   (``u_cmd`` is the wrench held over the interval ending at ``t``);
2. **estimators** (every ``estimator`` ticks): each gets ``update(t, z = ν̃, u, q̃)`` with the latest
   measurement (and its position ``p̃`` as ``p=``, if the estimator's ``update`` takes one: the orbital
   models' CW terms depend on it) and the wrench *held over the interval ending at t* — ``u_space`` (the spacecraft
   wrench before feedback equivalence) for the estimators named in ``estimator_inputs`` as
   ``"u_space"`` (default: the one called ``"space"``), the applied ``u`` for the others;
3. **controller** (every ``control`` ticks, ``t < duration``): ``step(t, x̃, d̂)`` with the measured
   13-state and ``d̂`` of the ``feed`` estimator (zeros without estimators); its ``u`` is then held
   (zero-order hold) and its ``u_space``, solver statistics and — if available — the reference logged;
4. the plant advances with the held ``u`` — in practice one controller period per call (``plant.advance``),
   after which the period's log ticks and estimator updates are processed in tick order (the estimators do
   not act on the plant, so the order of events is the same as ticking one by one).

Underwater runs: ``estimators = {"space": space_ekf, "underwater": uw_ekf}``, ``feed="space"`` (the NMPC
uses the space-equivalent disturbance), ``verdict_estimator="underwater"`` (recorded in the metadata
for the verdict). A DualEKF object is passed as its two filters.

The runner has no randomness or global state of its own: the plant's ``reset(x0, seed)`` draws
everything, so one seed reproduces a run exactly. Plain data in (configs, arrays), plain data out.
"""

from __future__ import annotations

import inspect
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spaceval.conventions import STATE_NAMES, WRENCH_AXES
from spaceval.errors import SpacevalError
from spaceval.sim.config import RunRates
from spaceval.sim.plant import Controller, Estimator, Plant, StepBlock, steps_in

ProgressFn = Callable[[float, float], None]


@dataclass
class Stream:
    """Samples of one group of signals at one rate: times ``t`` (n,) [s] and ``data[name]`` (n, …)."""

    t: np.ndarray
    data: dict[str, np.ndarray]
    rate_hz: float

    def __getitem__(self, key: str) -> np.ndarray:
        return self.data[key]

    def __contains__(self, key: str) -> bool:
        return key in self.data

    def __len__(self) -> int:
        return int(self.t.shape[0])


@dataclass
class RunLog:
    """Everything a run produced. ``streams``:

    * ``"plant"`` (log rate): ``x_true`` (13), ``x_meas`` (13), ``t_meas`` (time of the measurement sample),
      ``u_cmd`` (6, held command), ``achieved`` (6), ``applied`` (6), ``thruster_commands`` (m),
      ``thruster_forces`` (m), ``saturated`` (bool), ``d_true`` (6, external, d-convention),
      ``d_equivalent`` (6, the nominal-model EKF's target, see :class:`~spaceval.sim.plant.StepInfo`);
    * ``"control"`` (controller rate): ``x_meas`` (13), ``d_hat`` (6, fed to the controller), ``u`` (6,
      applied body wrench), ``u_space`` (6), ``status`` (str), ``solve_time_s``, ``iterations``,
      ``fallback`` (bool), and ``reference`` (r) when the controller exposes one;
    * ``"estimate/<name>"`` (estimator rate): ``d_hat`` (6), ``d_cov_diag`` (6), ``nis``, ``x`` (EKF state),
      ``P_diag``, ``u_in`` (6, the wrench the filter was driven with).

    ``meta``: seed, rates, duration, plant configuration, estimator roles, wall time and the speed as a
    multiple of real time (``realtime_factor``), with the time split between plant, controller and
    estimators.
    """

    meta: dict[str, Any]
    streams: dict[str, Stream] = field(default_factory=dict)
    #: the reference the controller tracked (a :class:`~spaceval.control.reference.Reference`), when the caller
    #: keeps it (:func:`spaceval.validation.fly` does); not written to log files
    reference: Any = None

    @property
    def plant(self) -> Stream:
        return self.streams["plant"]

    @property
    def control(self) -> Stream:
        return self.streams["control"]

    def to_pandas(self, stream: str = "plant") -> Any:
        """One stream as a :class:`pandas.DataFrame` indexed by time ``t`` [s]; vector signals become one column
        per component, named after the state (``x_true.qw``), the wrench axis (``d_hat.Fx``) or the index
        (``thruster_forces.3``). pandas is optional: it is imported here, and a missing pandas is a
        :class:`SpacevalError`."""
        try:
            import pandas as pd
        except ImportError:
            raise SpacevalError("RunLog.to_pandas() needs pandas (pip install 'spaceval[pandas]')") from None
        if stream not in self.streams:
            raise SpacevalError(f"no stream '{stream}' in this log (streams: {', '.join(self.streams)})")
        st = self.streams[stream]
        cols: dict[str, Any] = {}
        for key, arr in st.data.items():
            a = np.asarray(arr)
            if a.ndim == 1:
                cols[key] = a
                continue
            flat = a.reshape(a.shape[0], -1)
            names = (STATE_NAMES if flat.shape[1] == len(STATE_NAMES) else
                     WRENCH_AXES if flat.shape[1] == len(WRENCH_AXES) else range(flat.shape[1]))
            for j, n in enumerate(names):
                cols[f"{key}.{n}"] = flat[:, j]
        return pd.DataFrame(cols, index=pd.Index(np.asarray(st.t), name="t"))

    @property
    def estimates(self) -> dict[str, Stream]:
        """``{name: Stream}`` of every estimator."""
        return {k.split("/", 1)[1]: s for k, s in self.streams.items() if k.startswith("estimate/")}


class _Recorder:
    """One stream's samples: per signal a list of rows (or of blocks of rows), stacked once at the end. A signal
    named in ``held`` takes one row per block (the value held over it), repeated when stacked."""

    def __init__(self, rate_hz: float, keys: tuple[str, ...], objects: tuple[str, ...] = (),
                 held: tuple[str, ...] = (), keep: tuple[str, ...] | None = None) -> None:
        self.rate, self.keys, self.objects = rate_hz, keys, objects
        self._held = [k in held for k in keys]
        self._t: list[Any] = []
        self._cols: list[list[Any]] = [[] for _ in keys]
        self._counts: list[int] = []
        self._blocks = False
        #: (position in the values, column) of the recorded keys (``keep``: only those; None: all)
        self._kept = [(i, self._cols[i]) for i, k in enumerate(keys) if keep is None or k in keep]
        self._n = len(keys)

    def row(self, t: float, *values: Any) -> None:
        """One sample at ``t``: one value per key, in the order of ``keys``."""
        if len(values) != self._n:
            raise ValueError(f"{len(values)} values for {self._n} signals")
        self._t.append(t)
        for i, col in self._kept:
            col.append(values[i])

    def rows(self, t: np.ndarray, *values: Any) -> None:
        """A block of samples at the times ``t`` (r,): one array (r, …) per key (one row for a held key)."""
        if len(values) != self._n:
            raise ValueError(f"{len(values)} values for {self._n} signals")
        self._blocks = True
        self._t.append(t)
        self._counts.append(t.shape[0])
        for i, col in self._kept:
            col.append(values[i])

    def stream(self) -> Stream:
        join = np.concatenate if self._blocks else np.array
        data: dict[str, np.ndarray] = {}
        kept = {i for i, _ in self._kept}
        for i, (key, col, held) in enumerate(zip(self.keys, self._cols, self._held, strict=True)):
            if i not in kept:
                continue
            if key in self.objects:
                data[key] = np.array(col) if col else np.array([])
                continue
            try:
                if not col:
                    data[key] = np.empty(0)
                elif held and self._blocks:
                    data[key] = np.repeat(np.array(col, dtype=float), self._counts, axis=0)
                else:
                    data[key] = join(col).astype(float, copy=False)
            except ValueError:
                shapes = sorted({np.shape(v)[1:] if self._blocks and not held else np.shape(v) for v in col})
                raise SpacevalError(f"signal '{key}' changed shape during the run ({', '.join(map(str, shapes))})"
                                    ) from None
        t = join(self._t).astype(float, copy=False) if self._t else np.empty(0)
        return Stream(t=t, data=data, rate_hz=self.rate)


PLANT_KEYS = ("x_true", "x_meas", "t_meas", "u_cmd", "achieved", "applied", "thruster_commands", "thruster_forces",
              "saturated", "d_true", "d_equivalent")
ESTIMATE_KEYS = ("d_hat", "d_cov_diag", "nis", "x", "P_diag", "u_in")
CONTROL_KEYS = ("x_meas", "d_hat", "u", "u_space", "solve_time_s", "iterations", "fallback", "status")
#: what a lean run records (``run(lean=True)``: what a verdict and a campaign's row read): the plant's true state,
#: external disturbance and saturation, the estimators' d̂; the control stream whole
LEAN_PLANT_KEYS = ("x_true", "saturated", "d_true")
LEAN_ESTIMATE_KEYS = ("d_hat",)


def _stepwise_block(plant: Plant, u: np.ndarray, n: int) -> StepBlock:
    """:meth:`BasePlant.advance` for a plant that implements only the :class:`Plant` protocol: one ``step`` and
    one ``info`` per tick."""
    rows = []
    for _ in range(n):
        plant.step(u, plant.dt)
        meas, info = plant.measure(), plant.info
        rows.append((plant.t, plant.state, meas.x, meas.t, info))
    infos = [r[4] for r in rows]
    last = infos[-1]
    return StepBlock(t=np.array([r[0] for r in rows]), x=np.array([r[1] for r in rows]),
                     x_meas=np.array([r[2] for r in rows]), t_meas=np.array([r[3] for r in rows]),
                     applied=np.array([i.applied for i in infos]),
                     thruster_forces=np.array([i.thruster_forces for i in infos]),
                     disturbance=np.array([i.disturbance for i in infos]),
                     disturbance_equivalent=np.array([i.disturbance_equivalent for i in infos]),
                     commanded=np.asarray(last.commanded), achieved=np.asarray(last.achieved),
                     thruster_commands=np.asarray(last.thruster_commands), saturated=bool(last.saturated))


def _initial_block(plant: Plant) -> StepBlock:
    """The plant's signals at t = 0 (after ``reset``), as a block of one tick."""
    meas, info, x = plant.measure(), plant.info, plant.state
    return StepBlock(t=np.array([plant.t]), x=x[None, :], x_meas=meas.x[None, :], t_meas=np.array([meas.t]),
                     applied=np.asarray(info.applied, float)[None, :],
                     thruster_forces=np.asarray(info.thruster_forces, float)[None, :],
                     disturbance=np.asarray(info.disturbance, float)[None, :],
                     disturbance_equivalent=np.asarray(info.disturbance_equivalent, float)[None, :],
                     commanded=np.asarray(info.commanded), achieved=np.asarray(info.achieved),
                     thruster_commands=np.asarray(info.thruster_commands), saturated=bool(info.saturated))


def _start_block(plant: Plant) -> StepBlock:
    """The plant's state and measurement at t = 0 (after ``reset``) as a block of one tick, without the actuator and
    disturbance signals (what the first estimator update and control step read when t = 0 is not logged: the
    plant's ``info`` there costs a BlueROV plant the build of its numeric functions)."""
    meas, x, m = plant.measure(), plant.state, plant.n_thrusters
    z6, zm = np.zeros((1, 6)), np.zeros((1, m))
    return StepBlock(t=np.array([plant.t]), x=x[None, :], x_meas=meas.x[None, :], t_meas=np.array([meas.t]),
                     applied=z6, thruster_forces=zm, disturbance=z6, disturbance_equivalent=z6, commanded=z6[0],
                     achieved=z6[0], thruster_commands=zm[0], saturated=False)


def _log_block(rec: _Recorder, blk: StepBlock, sel: np.ndarray | slice) -> None:
    if isinstance(sel, np.ndarray) and sel.size == 0:
        return
    rec.rows(blk.t[sel], blk.x[sel], blk.x_meas[sel], blk.t_meas[sel], blk.commanded, blk.achieved, blk.applied[sel],
             blk.thruster_commands, blk.thruster_forces[sel], float(blk.saturated), blk.disturbance[sel],
             blk.disturbance_equivalent[sel])


def _reference_sampler(controller: Any, reference: Callable[[float], Any] | bool | None
                       ) -> Callable[[float], Any] | None:
    if reference is False:
        return None
    if reference is not None and reference is not True:
        return reference
    fn = getattr(controller, "reference_at", None)
    if callable(fn):
        return fn
    ref = getattr(controller, "reference", None)
    sample = getattr(ref, "sample", None)
    if callable(sample):
        return sample
    return None


def _accepts(fn: Callable[..., Any], name: str) -> bool:
    """Whether ``fn`` takes a keyword argument ``name``."""
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):
        return False
    return name in params or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())


def _as_vector(value: Any) -> np.ndarray:
    v = getattr(value, "x", value)
    return np.asarray(v, dtype=float).ravel()


#: a state beyond this magnitude (m, m/s, rad/s) is a simulation that has diverged, not a robot in a pool
DIVERGED = 1e6


def _check_finite(X: np.ndarray, t: np.ndarray) -> None:
    """Stop a run whose plant state is no longer finite or has left any plausible range (e.g. disturbances far
    beyond what the thrusters can counter), instead of simulating garbage for minutes. ``X`` (n, 13) states at
    the times ``t`` (n,) [s]."""
    if X.max() <= DIVERGED and X.min() >= -DIVERGED:  # False for a NaN too
        return
    bad = ~np.isfinite(X).all(axis=1) | (np.abs(np.nan_to_num(X, nan=np.inf)).max(axis=1) > DIVERGED)
    tb = float(t[int(np.argmax(bad))])
    raise SpacevalError(f"the simulation diverged at t = {tb:.2f} s (plant state not finite or beyond "
                        f"{DIVERGED:g}): the disturbances are more than the robot can counter")


def _check_estimate(name: str, values: np.ndarray, t: np.ndarray) -> None:
    """Stop a run whose estimator ``name`` diverged (``values``: its estimates at the times ``t``)."""
    if math.isfinite(float(np.asarray(values).sum())):
        return
    v = np.asarray(values).reshape(len(t), -1)
    tb = float(t[int(np.argmax(~np.isfinite(v).all(axis=1)))])
    raise SpacevalError(f"the estimator '{name}' diverged at t = {tb:.2f} s (its estimate is not finite): the "
                        "disturbances are more than the robot can counter")


def run(
    plant: Plant,
    controller: Controller,
    estimators: Mapping[str, Estimator] | None = None,
    duration: float = 10.0,
    rates: RunRates | None = None,
    x0: np.ndarray | None = None,
    seed: int = 0,
    progress: ProgressFn | None = None,
    *,
    feed: str | None = None,
    estimator_inputs: Mapping[str, str] | None = None,
    verdict_estimator: str | None = None,
    reference: Callable[[float], Any] | bool | None = None,
    progress_every_s: float = 1.0,
    meta: Mapping[str, Any] | None = None,
    log_from: float = 0.0,
    lean: bool = False,
) -> RunLog:
    """Run ``controller`` in closed loop on ``plant`` for ``duration`` [s]; see the module docstring.

    Parameters
    ----------
    plant:
        A :class:`~spaceval.sim.plant.Plant` (reset here with ``x0`` and ``seed``).
    controller:
        A :class:`~spaceval.sim.plant.Controller`: ``step(t, x (13,), d_hat (6,))`` returning the wrench ``u``
        (and ``u_space``, ``status``, ``solve_time_s``, ``iterations``, ``fallback`` if it has them);
        ``reset()`` is called first.
    estimators:
        ``{name: Estimator}`` (:class:`~spaceval.sim.plant.Estimator`): ``update(t, z (6,), u (6,), q (4,))``
        returning ``x``, ``P``, ``d_hat``, ``d_cov``, ``nis``; ``reset()`` is called first.
    rates:
        :class:`~spaceval.sim.config.RunRates`; ``sim_hz`` must match the plant.
    x0:
        Initial true state (13,); default: at the origin, level, at rest.
    seed:
        Seed of every random stream of the run (recorded in ``meta``).
    progress:
        Called as ``progress(t, duration)`` every ``progress_every_s`` of simulated time and at the end.
    feed:
        The estimator whose ``d_hat`` the controller gets (default ``"space"`` if present, else the first).
    estimator_inputs:
        ``{name: "u" | "u_space"}`` (default: ``"space"`` -> ``"u_space"``, others ``"u"``).
    verdict_estimator:
        Recorded in ``meta`` (default: ``"underwater"`` if present, else ``feed``).
    reference:
        ``t -> reference`` to log (default: the controller's ``reference_at(t)`` or ``reference.sample(t)``);
        ``False``: log none (e.g. when the caller adds it afterwards, vectorised).
    log_from:
        [s] log nothing before this time (every stream; e.g. a pre-roll its caller drops): the same log from
        there on, without recording (and, from ``log_from > 0``, without the plant's signals at t = 0).
    lean:
        Record only :data:`LEAN_PLANT_KEYS` of the plant, :data:`LEAN_ESTIMATE_KEYS` of the estimators and the
        whole control stream (a campaign's runs: what their verdicts and rows read); the same values.
    """
    rates = rates or RunRates()
    estimators = dict(estimators or {})
    if abs(1.0 / plant.dt - rates.sim_hz) > 1e-6 * rates.sim_hz:
        raise SpacevalError(f"rates.sim_hz = {rates.sim_hz:g} Hz does not match the plant's rate "
                            f"{1.0 / plant.dt:g} Hz")
    dt = plant.dt
    N = steps_in(duration, dt)
    if N < 1:
        raise SpacevalError("duration must be at least one simulation step")
    ticks = rates.ticks
    kc, ke, kl = ticks["control"], ticks["estimator"], ticks["log"]
    if feed is None:
        feed = "space" if "space" in estimators else next(iter(estimators), None)
    elif feed not in estimators:
        raise SpacevalError(f"feed estimator '{feed}' is not among the estimators ({', '.join(estimators)})")
    inputs = {name: ("u_space" if name == "space" else "u") for name in estimators}
    for name, which in (estimator_inputs or {}).items():
        if name not in estimators:
            raise SpacevalError(f"estimator_inputs names an unknown estimator '{name}'")
        if which not in ("u", "u_space"):
            raise SpacevalError(f"estimator input for '{name}' must be 'u' or 'u_space', got '{which}'")
        inputs[name] = which
    if verdict_estimator is None:
        verdict_estimator = "underwater" if "underwater" in estimators else feed
    if x0 is None:
        x0 = np.zeros(13)
        x0[3] = 1.0
    x0 = np.asarray(x0, dtype=float).reshape(13)
    for name, obj in (("controller", controller), *((f"estimator '{n}'", e) for n, e in estimators.items())):
        proto = Controller if name == "controller" else Estimator
        if not isinstance(obj, proto):
            raise SpacevalError(f"the {name} ({type(obj).__name__}) does not implement the {proto.__name__} "
                                f"protocol (spaceval.sim.plant): it needs "
                                f"{'step()' if proto is Controller else 'update()'} and reset()")
    sample_ref = _reference_sampler(controller, reference)
    takes_p = {name: _accepts(est.update, "p") for name, est in estimators.items()}
    batch = {name: getattr(est, "update_many", None) for name, est in estimators.items()}

    # --- reset --------------------------------------------------------------------------------------
    wall0 = time.perf_counter()
    plant.reset(x0, seed)
    controller.reset()
    for est in estimators.values():
        est.reset()
    m = plant.n_thrusters
    rec_p = _Recorder(rates.sim_hz / kl, PLANT_KEYS, held=("u_cmd", "achieved", "thruster_commands", "saturated"),
                      keep=LEAN_PLANT_KEYS if lean else None)
    rec_c = _Recorder(rates.sim_hz / kc, (*CONTROL_KEYS, *(("reference",) if sample_ref is not None else ())),
                      objects=("status",))
    rec_e = {name: _Recorder(rates.sim_hz / ke, ESTIMATE_KEYS, held=("u_in",) if batch[name] is not None else (),
                             keep=LEAN_ESTIMATE_KEYS if lean else None)
             for name in estimators}
    advance = getattr(plant, "advance", None)
    u = np.zeros(6)
    u_space = np.zeros(6)
    d_hat = np.zeros(6)
    t_plant = t_ctrl = t_est = 0.0
    next_progress = progress_every_s
    # The plant advances one controller period at a time (a block of ticks); within it the command is held, so
    # the logged ticks and the estimator updates of the period are processed after it, in tick order, before
    # the controller's next step: the same order of events as ticking one by one (see the module docstring).
    # the first tick logged; before it the run records nothing (log_from)
    k_log = max(0, math.ceil(log_from / dt - 1e-9)) if log_from > 0 else 0
    blk = _initial_block(plant) if k_log == 0 else _start_block(plant)
    k = 0
    # the block's ticks that log / update the estimators, by the block's first tick modulo the rate and its length
    picks: dict[tuple[int, int, int], np.ndarray] = {}

    def pick(every: int, first: int, n: int) -> np.ndarray:
        key = (every, first % every, n)
        sel = picks.get(key)
        if sel is None:
            sel = picks[key] = np.flatnonzero(np.arange(first, first + n) % every == 0)
        return sel

    while True:
        nb = len(blk)
        _check_finite(blk.x, blk.t)
        k0 = k - nb + 1  # the block's first tick
        if k0 >= k_log:
            _log_block(rec_p, blk, slice(None) if kl == 1 else pick(kl, k0, nb))
        elif k >= k_log:  # the block straddles the first logged tick
            sel = np.arange(nb) if kl == 1 else pick(kl, k0, nb)
            _log_block(rec_p, blk, sel[sel >= k_log - k0])
        js = pick(ke, k0, nb) if estimators else ()
        if len(js):
            c0 = time.perf_counter()
            for name, est in estimators.items():
                u_in = u_space if inputs[name] == "u_space" else u
                many = batch[name]
                if many is not None:  # the block's updates in one call (DisturbanceEKF.update_many)
                    xm = blk.x_meas[js]
                    eb = many(blk.t[js], xm[:, 7:13], u_in, xm[:, 3:7], p=xm[:, 0:3])
                    _check_estimate(name, eb.x, eb.t)
                    if k0 >= k_log:
                        rec_e[name].rows(eb.t, eb.d_hat, eb.d_cov_diag, eb.nis, eb.x, eb.P_diag, u_in)
                    elif k >= k_log:
                        keep = np.flatnonzero(js >= k_log - k0)
                        rec_e[name].rows(eb.t[keep], eb.d_hat[keep], eb.d_cov_diag[keep], eb.nis[keep], eb.x[keep],
                                         eb.P_diag[keep], u_in)
                    last = eb.d_hat[-1]
                else:
                    for j in js:
                        t, xm = float(blk.t[j]), blk.x_meas[j]
                        e = (est.update(t, xm[7:13], u_in, xm[3:7], p=xm[0:3]) if takes_p[name]
                             else est.update(t, xm[7:13], u_in, xm[3:7]))
                        _check_estimate(name, np.concatenate([np.ravel(e.d_hat), np.ravel(getattr(e, "x", 0.0))]),
                                        np.array([t]))
                        nis = getattr(e, "nis", None)
                        if k0 + int(j) < k_log:
                            last = e.d_hat
                            continue
                        rec_e[name].row(t, e.d_hat, np.diag(np.asarray(e.d_cov, dtype=float)),
                                        math.nan if nis is None else float(nis), e.x,
                                        np.diag(np.asarray(e.P, dtype=float)), u_in)
                        last = e.d_hat
                if name == feed:
                    d_hat = np.asarray(last, dtype=float).reshape(6).copy()
            t_est += time.perf_counter() - c0
        if k < N and k % kc == 0:
            t = k * dt
            x_meas = blk.x_meas[-1].copy()
            c0 = time.perf_counter()
            out = controller.step(t, x_meas, d_hat)
            t_ctrl += time.perf_counter() - c0
            u = np.asarray(out.u, dtype=float).reshape(6).copy()
            us = getattr(out, "u_space", None)
            u_space = u.copy() if us is None else np.asarray(us, dtype=float).reshape(6).copy()
            row = [x_meas, d_hat, u, u_space, float(getattr(out, "solve_time_s", math.nan)),
                   float(getattr(out, "iterations", -1)), float(bool(getattr(out, "fallback", False))),
                   str(getattr(out, "status", ""))]
            if k >= k_log:
                if sample_ref is not None:
                    row.append(_as_vector(sample_ref(t)))
                rec_c.row(t, *row)
        if k >= N:
            break
        nxt = min(N, (k // kc + 1) * kc)
        c0 = time.perf_counter()
        blk = advance(u, nxt - k) if advance is not None else _stepwise_block(plant, u, nxt - k)
        t_plant += time.perf_counter() - c0
        k = nxt
        if progress is not None and k * dt >= next_progress - 1e-9:
            progress(k * dt, duration)
            next_progress = (math.floor(k * dt / progress_every_s + 1e-9) + 1) * progress_every_s
    if progress is not None:
        progress(N * dt, duration)
    wall = time.perf_counter() - wall0

    streams = {"plant": rec_p.stream(), "control": rec_c.stream()}
    for name, r in rec_e.items():
        streams[f"estimate/{name}"] = r.stream()
    streams["plant"].data["saturated"] = streams["plant"].data["saturated"].astype(bool)
    streams["control"].data["fallback"] = streams["control"].data["fallback"].astype(bool)
    streams["control"].data["iterations"] = streams["control"].data["iterations"].astype(np.int64)
    cfg = getattr(plant, "config", None)
    info_meta: dict[str, Any] = {
        "seed": int(seed),
        "duration_s": N * dt,
        "rates": {"sim_hz": rates.sim_hz, "control_hz": rates.control_hz, "estimator_hz": rates.estimator_hz,
                  "log_hz": rates.sim_hz / kl},
        "plant": getattr(plant, "name", type(plant).__name__),
        "plant_config": cfg.as_dict() if hasattr(cfg, "as_dict") else None,
        "platform": getattr(getattr(plant, "platform", None), "name", None),
        "n_thrusters": m,
        "x0": x0.tolist(),
        "controller": type(controller).__name__,
        "estimators": {name: type(e).__name__ for name, e in estimators.items()},
        "feed_estimator": feed,
        "verdict_estimator": verdict_estimator,
        "estimator_inputs": inputs,
        "wall_time_s": wall,
        "realtime_factor": (N * dt) / wall if wall > 0 else math.inf,
        "time_split_s": {"plant": t_plant, "controller": t_ctrl, "estimators": t_est,
                         "runner": max(0.0, wall - t_plant - t_ctrl - t_est)},
        "plant_realtime_factor": (N * dt) / t_plant if t_plant > 0 else math.inf,
    }
    if lean:
        info_meta["lean"] = True  # the plant and estimator streams hold only LEAN_PLANT_KEYS, LEAN_ESTIMATE_KEYS
    info_meta.update(meta or {})
    return RunLog(meta=info_meta, streams=streams)
