"""The safety supervisor: between the controller and the transport of a robot that is really flown.

Every path out of a live run sends zero setpoints *first* and is recorded with its cause and time:

* ``geofence``: the measured position left the mission's workspace widened by ``geofence_margin_m``;
* ``stale``: no new odometry for ``stale_s`` (the link or the vehicle is gone);
* ``controller``: the controller raised or broke its protocol (a
  :class:`~spaceval.validation.controllers.ControllerError`);
* ``signal``: Ctrl-C (SIGINT) or SIGTERM;
* ``duration``: the run lasted longer than ``max_duration_s``;
* ``vehicle``: the vehicle left OFFBOARD or disarmed (its own failsafe, or the pilot);
* ``error``: anything else that ends the run;
* ``end``: the mission finished (zeros too: the robot holds nothing after the plan).

Wrench caps are not a trip: a command outside the robot's box U is clipped to it, and the first clip of each
episode is recorded (``cap``). :meth:`Supervisor.trip` calls ``send_zero`` before it records or raises, so
nothing that happens while reporting can delay the zeros.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spaceval.errors import SpacevalError

CAUSES = ("geofence", "stale", "controller", "signal", "duration", "vehicle", "error", "end")


class SafetyStop(SpacevalError):
    """A live run stopped by the supervisor (zero setpoints already sent): ``cause`` (one of :data:`CAUSES`),
    ``t`` [s, run time]."""

    def __init__(self, cause: str, t: float, detail: str) -> None:
        super().__init__(f"stopped at t = {t:.2f} s ({cause}): {detail}; zero setpoints sent")
        self.cause, self.t, self.detail = cause, t, detail


@dataclass(frozen=True)
class SupervisorSettings:
    """``geofence_margin_m`` [m] around the workspace; ``stale_s`` [s] of odometry silence; ``max_duration_s``
    [s] of run time (None: no limit)."""

    geofence_margin_m: float = 0.5
    stale_s: float = 0.2
    max_duration_s: float | None = None

    def __post_init__(self) -> None:
        if not (self.geofence_margin_m >= 0 and math.isfinite(self.geofence_margin_m)):
            raise SpacevalError(f"the geofence margin must be ≥ 0 m, got {self.geofence_margin_m}",
                                where="geofence_margin_m")
        if not (0 < self.stale_s <= 10):
            raise SpacevalError(f"the stale-odometry limit must be in (0, 10] s, got {self.stale_s}", where="stale_s")
        if self.max_duration_s is not None and not self.max_duration_s > 0:
            raise SpacevalError(f"the maximum duration must be positive, got {self.max_duration_s}",
                                where="max_duration_s")


@dataclass
class Supervisor:
    """See the module docstring. ``workspace``: ``(lower (3), upper (3))`` [m, world ENU] (±inf where the
    mission sets no bound); ``U``: the robot's box ``(lower (6), upper (6))``; ``send_zero()``: publishes zero
    setpoints. ``events`` lists ``{"t", "cause", "detail", "wall"}`` in order."""

    settings: SupervisorSettings
    workspace: tuple[np.ndarray, np.ndarray]
    U: tuple[np.ndarray, np.ndarray]
    send_zero: Callable[[], None]
    events: list[dict[str, Any]] = field(default_factory=list)
    stopped: SafetyStop | None = None
    _capping: bool = False

    def record(self, cause: str, t: float, detail: str) -> None:
        self.events.append({"t": float(t), "cause": cause, "detail": detail, "wall": time.time()})

    def zero(self) -> None:
        """Send zero setpoints (never raises: a failing transport is recorded)."""
        try:
            self.send_zero()
        except Exception as exc:  # noqa: BLE001 (the zeros are best effort on a broken link; recorded)
            self.record("error", math.nan, f"sending zero setpoints failed: {type(exc).__name__}: {exc}")

    def trip(self, cause: str, t: float, detail: str) -> SafetyStop:
        """Zeros first, then record ``cause``; returns the :class:`SafetyStop` to raise (once: a second trip
        returns the first)."""
        self.zero()
        if self.stopped is None:
            self.record(cause, t, detail)
            self.stopped = SafetyStop(cause, t, detail)
        return self.stopped

    def check_state(self, t: float, x: np.ndarray) -> None:
        """Trip on a position outside the widened workspace, a non-finite state, or the duration limit."""
        p = np.asarray(x[0:3], float)
        m = self.settings.geofence_margin_m
        lo, hi = self.workspace
        if not np.all(np.isfinite(p)):
            raise self.trip("geofence", t, f"the measured position is not finite: {p.tolist()}")
        out = (p < lo - m) | (p > hi + m)
        if np.any(out):
            j = int(np.argmax(out))
            raise self.trip("geofence", t, f"{'xyz'[j]} = {p[j]:.3f} m is outside the workspace "
                                           f"[{lo[j]:g}, {hi[j]:g}] m widened by {m:g} m")
        if self.settings.max_duration_s is not None and t > self.settings.max_duration_s:
            raise self.trip("duration", t, f"the run lasted more than {self.settings.max_duration_s:g} s")

    def cap(self, t: float, u: np.ndarray) -> np.ndarray:
        """``u`` clipped to U (non-finite components trip ``controller``)."""
        u = np.asarray(u, float)
        if not np.all(np.isfinite(u)):
            raise self.trip("controller", t, f"the commanded wrench is not finite: {u.tolist()}")
        lo, hi = self.U
        c = np.minimum(np.maximum(u, lo), hi)
        clipped = bool(np.any(c != u))
        if clipped and not self._capping:
            j = int(np.argmax(c != u))
            self.record("cap", t, f"wrench component {j} = {u[j]:.4g} clipped to [{lo[j]:g}, {hi[j]:g}]")
        self._capping = clipped
        return c


class _Capped:
    """A controller's output with ``u`` replaced (the rest passes through)."""

    def __init__(self, out: Any, u: np.ndarray) -> None:
        self._out, self.u = out, u

    def __getattr__(self, name: str) -> Any:
        return getattr(self._out, name)


class SupervisedController:
    """``inner`` (a guarded controller) under the supervisor: the state is checked before each step, a failure
    trips ``controller`` (zeros first), the output wrench is capped to U."""

    def __init__(self, inner: Any, supervisor: Supervisor) -> None:
        self.inner, self.supervisor = inner, supervisor

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def reset(self) -> None:
        self.inner.reset()

    def step(self, t: float, x: np.ndarray, d_hat: np.ndarray) -> Any:
        sv = self.supervisor
        sv.check_state(t, x)
        try:
            out = self.inner.step(t, x, d_hat)
        except SafetyStop:
            raise
        except Exception as exc:  # noqa: BLE001 (any controller failure stops the robot; recorded with its cause)
            raise sv.trip("controller", t, str(exc)) from None
        return _Capped(out, sv.cap(t, out.u))
