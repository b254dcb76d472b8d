"""A vehicle's link as a :class:`~spaceval.sim.plant.Plant` the closed-loop runner drives (:class:`LinkVehicle`), so
that a live run steps exactly as a simulated one does (estimators, controller, logging in the runner's order)
and only the transport differs: PX4 over DDS (:class:`~spaceval.bridge.vehicle.Px4Link`) or ArduSub over
MAVLink (:class:`~spaceval.bridge.mavlink_link.MavlinkLink`).

A link gives the vehicle (duck-typed; both links implement it):

* ``name`` (``px4:NS`` / ``ardusub:CONNECTION``) and ``pose_name`` (where the pose comes from, for messages);
* ``take_poses()``: the pose samples received since the last call, oldest first, as ``(stamp_us, x, raw)``:
  the vehicle-clock stamp [µs], spaceval's 13-state ``[p, q, v_B, ω_B]`` (ENU/FLU) and what was received;
* ``wait_pose(timeout_s)``: block until something may have arrived (at most ``timeout_s``);
* ``setpoint(u, stamp_us, sample_us)``: send the FLU body wrench ``u`` (6,) computed from the pose stamped
  ``sample_us``; ``applied(u)``: the wrench the vehicle is expected to produce from it (what is logged).

The pose must come at the run's simulation rate (``RunRates.sim_hz``: one sample per tick); other rates are held
sample by sample.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from spaceval.errors import SpacevalError
from spaceval.platforms.loader import Platform
from spaceval.sim.plant import StepBlock, StepInfo
from spaceval.sim.sensors import Measurement


@dataclass
class _Sample:
    stamp_us: int
    x: np.ndarray
    recv: float = 0.0  # time.perf_counter() when it was taken from the link


class LinkVehicle:
    """A link as a :class:`~spaceval.sim.plant.Plant` (see the module docstring). There is no truth on a real
    vehicle: ``state`` (and the log's ``x_true``) is the measured pose; ``applied`` is the wrench the link says
    the command produces; thruster forces and the true disturbance are unknown (zeros and NaN).

    ``stale_s``: wall time without a new sample after which :meth:`advance` calls ``on_stale`` (the supervisor's
    trip); ``received`` keeps every pose sample with its wall time ``(wall, stamp_us, x, raw)`` (the recording)."""

    def __init__(self, link: Any, platform: Platform, sim_hz: float, stale_s: float = 0.2,
                 on_stale: Any = None, start_timeout_s: float = 10.0) -> None:
        self.link, self.platform = link, platform
        self.name = link.name
        self.dt = 1.0 / sim_hz
        self.stale_s, self.on_stale, self.start_timeout_s = stale_s, on_stale, start_timeout_s
        self.config = None
        self._t0_us: int | None = None
        self._last: _Sample | None = None
        self._queue: list[_Sample] = []
        self._u = np.zeros(6)
        self._applied = np.zeros(6)
        self.received: list[tuple[float, int, np.ndarray, Any]] = []
        #: per setpoint sent: (perf_counter when the pose it answers was taken, perf_counter when sent)
        self.turnaround: list[tuple[float, float]] = []

    # --- the Plant protocol ----------------------------------------------------------------------------------
    @property
    def n_thrusters(self) -> int:
        return self.platform.thrusters.count

    @property
    def t(self) -> float:
        return 0.0 if self._last is None else self._time(self._last.stamp_us)

    @property
    def state(self) -> np.ndarray:
        assert self._last is not None
        return self._last.x.copy()

    @property
    def info(self) -> StepInfo:
        m = self.n_thrusters
        nan6 = np.full(6, math.nan)
        return StepInfo(self.t, self._u.copy(), self._applied.copy(), self._applied.copy(), np.zeros(m), np.zeros(m),
                        False, nan6, nan6)

    def measure(self) -> Measurement:
        x = self.state
        return Measurement(self.t, x[0:3], x[3:7], x[7:13])

    def reset(self, x0: np.ndarray, seed: int | None = None) -> Measurement:
        """Wait for the vehicle's first pose (the robot is where it is: ``x0`` is not imposed)."""
        deadline = time.monotonic() + self.start_timeout_s
        self._fill()
        while not self._queue and time.monotonic() < deadline:
            time.sleep(0.002)
            self._fill()
        if not self._queue:
            raise SpacevalError(f"no pose from the vehicle ({self.link.pose_name}) within {self.start_timeout_s:g} s")
        first = self._queue.pop(-1)  # the newest: older ones are history before the run
        self._queue.clear()
        self._t0_us = first.stamp_us
        self._last = first
        return self.measure()

    def step(self, u_cmd: np.ndarray, duration: float) -> None:
        self.advance(u_cmd, int(round(duration / self.dt)))

    def advance(self, u_cmd: np.ndarray, n: int) -> StepBlock:
        """Send ``u_cmd`` (stamped with the latest sample) and return the next ``n`` ticks: each tick holds the
        newest sample stamped at or before it (sample-and-hold, as a plant's sensor does), and the block ends
        once a sample at or past its last tick has arrived (a lost or late sample is held over, not waited for)."""
        assert self._last is not None and self._t0_us is not None
        self._u = np.asarray(u_cmd, float).copy()
        now_us = self._last.stamp_us
        self.link.setpoint(self._u, now_us, now_us)
        self._applied = np.asarray(self.link.applied(self._u), float).copy()
        self.turnaround.append((self._last.recv, time.perf_counter()))
        dt_us = self.dt * 1e6
        ticks_us = now_us + dt_us * np.arange(1, n + 1)
        half = 0.5 * dt_us
        got: list[_Sample] = []
        waited = time.monotonic()
        while not got or got[-1].stamp_us < ticks_us[-1] - half:
            if self._queue:
                got.append(self._queue.pop(0))
                waited = time.monotonic()
                continue
            if not self._fill():
                if time.monotonic() - waited > self.stale_s:
                    if self.on_stale is not None:
                        self.on_stale(self.t, f"no pose for {self.stale_s:g} s ({self.link.pose_name})")
                    raise SpacevalError(f"no pose for {self.stale_s:g} s")
                self.link.wait_pose(0.005)
        stamps = np.array([g.stamp_us for g in got])
        idx = np.searchsorted(stamps, ticks_us + half, side="right") - 1  # newest at or before each tick
        rows = [got[i] if i >= 0 else self._last for i in idx]
        self._last = got[-1]
        t = (ticks_us - self._t0_us) * 1e-6
        X = np.array([r.x for r in rows])
        t_meas = np.array([self._time(r.stamp_us) for r in rows])
        m = self.n_thrusters
        nan = np.full((n, 6), math.nan)
        return StepBlock(t=t, x=X, x_meas=X, t_meas=t_meas, applied=np.repeat(self._applied[None, :], n, 0),
                         thruster_forces=np.zeros((n, m)), disturbance=nan, disturbance_equivalent=nan.copy(),
                         commanded=self._u.copy(), achieved=self._applied.copy(), thruster_commands=np.zeros(m),
                         saturated=False)

    def collect(self) -> bool:
        """Take what has arrived (into :attr:`received`, the recording); True if a pose with a new stamp came."""
        return self._fill()

    def has_pose(self) -> bool:
        """Whether any pose has arrived (taking what is there now)."""
        self._fill()
        return bool(self._queue) or self._last is not None

    @property
    def start_stamp_s(self) -> float | None:
        """The vehicle-clock stamp [s] of the run's first pose sample (None before :meth:`reset`)."""
        return None if self._t0_us is None else self._t0_us * 1e-6

    # --- internals --------------------------------------------------------------------------------------------
    def _time(self, stamp_us: int) -> float:
        return (stamp_us - (self._t0_us or 0)) * 1e-6

    def _fill(self) -> bool:
        """Move newly received poses into the queue (in stamp order, duplicates dropped); True if any."""
        got = False
        last = self._queue[-1].stamp_us if self._queue else (self._last.stamp_us if self._last else -1)
        for stamp, x, raw in self.link.take_poses():
            self.received.append((time.time(), int(stamp), x, raw))
            if stamp <= last:
                continue
            self._queue.append(_Sample(int(stamp), x, time.perf_counter()))
            last = int(stamp)
            got = True
        return got
