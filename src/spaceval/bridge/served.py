"""spaceval's plant served as a vehicle (``spaceval sil``): the loop both wires share — PX4 over DDS
(:class:`~spaceval.bridge.sil.SilVehicle`) and ArduSub over MAVLink
(:class:`~spaceval.bridge.mavlink_sil.MavlinkSilVehicle`) — so that they differ only in what goes over the wire.

Real time (default): one simulation tick per ``dt`` of wall time, the latest command held. ``lockstep``: the
simulation advances one control period at a time, when the command computed from the current pose arrives (it
names the pose's stamp); while it waits, time stands still and the current pose is repeated. Either way the run
ends ``duration_s`` of simulated time after the controller took over (counted from the pose its first command
answered; before that, in real time, the robot drifts with its thrusters off, as a real one would), on
:meth:`ServedVehicle.stop` or a signal; what was simulated (true states, applied wrenches, events) is returned
by :meth:`ServedVehicle.serve`. A wire may go on for :attr:`ServedVehicle.tail_s` after a real-time run's end
(the MAVLink vehicle: 1 s), streaming its pose as a robot does after a mission (not in the result).

A wire (a subclass) provides: :meth:`~ServedVehicle.inputs` (read what arrived, run the vehicle's logic),
:attr:`~ServedVehicle.active` (the controller is in charge: armed in OFFBOARD / MANUAL),
:attr:`~ServedVehicle.sample_us` (the pose stamp the latest command answers, −1 if none) and
:attr:`~ServedVehicle.took_over` (the controller has started commanding), :meth:`~ServedVehicle.command` (the
body wrench now: zeros when not active), :meth:`~ServedVehicle.publish` (the pose of one tick),
:meth:`~ServedVehicle.status` (at :data:`STATUS_HZ`), :meth:`~ServedVehicle.flush` (after each block of ticks:
what was published goes out), :meth:`~ServedVehicle.clock` (each lockstep tick) and :meth:`~ServedVehicle.wait`
(block until input may have arrived).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from spaceval.sim.registry import make_plant

STATUS_HZ = 5.0


@dataclass
class SilResult:
    """What a served run simulated: tick times ``t`` (n,), true states ``x_true`` (n, 13), measured states
    ``x_meas`` (n, 13), applied commands ``u`` (n, 6) (held over the interval ending at each tick), the
    vehicle's ``events`` (arming, mode changes, failsafes) and why it ended (``end``)."""

    t: np.ndarray
    x_true: np.ndarray
    x_meas: np.ndarray
    u: np.ndarray
    events: list[dict[str, Any]]
    end: str
    #: wall time [s] from the controller's first command to the end (the served run), and the simulated time in it
    served_wall_s: float = math.nan
    served_sim_s: float = math.nan

    def as_dict(self) -> dict[str, Any]:
        return {"ticks": int(self.t.size), "t_end": float(self.t[-1]) if self.t.size else 0.0,
                "events": self.events, "end": self.end, "served_wall_s": self.served_wall_s,
                "served_sim_s": self.served_sim_s,
                "realtime_factor": self.served_sim_s / self.served_wall_s if self.served_wall_s > 0 else None}


class ServedVehicle:
    """The serving loop (see the module docstring). ``scenario``: the run whose plant is served (its platform,
    plant configuration, start state and rates: :func:`~spaceval.validation.scenario.underwater_scenario` /
    ``space_scenario`` of the mission and plan)."""

    def __init__(self, scenario: Any, x0: np.ndarray, *, lockstep: bool = False,
                 duration_s: float | None = None) -> None:
        self.sc, self.x0 = scenario, np.asarray(x0, float)
        self.platform = scenario.platform
        self.lockstep = lockstep
        self.rates = scenario.rates
        self.dt = 1.0 / self.rates.sim_hz
        self.kc = self.rates.ticks["control"]
        self.duration_s = duration_s
        self.events: list[dict[str, Any]] = []
        self._stop: str | None = None

    def stop(self, why: str = "stopped") -> None:
        """End :meth:`serve` at its next tick (thread- and signal-safe)."""
        self._stop = why

    def _event(self, t: float, what: str, detail: str = "") -> None:
        self.events.append({"t": float(t), "event": what, "detail": detail, "wall": time.time()})

    @staticmethod
    def _stamp(t: float) -> int:
        return int(round(t * 1e6))

    # --- the wire (subclasses) --------------------------------------------------------------------------------
    active: bool = False
    sample_us: int = -1
    took_over: bool = False

    def inputs(self, t: float) -> None:
        raise NotImplementedError

    def command(self) -> np.ndarray:
        raise NotImplementedError

    def publish(self, t: float, x_meas: np.ndarray) -> None:
        raise NotImplementedError

    def status(self, t: float) -> None:
        raise NotImplementedError

    def clock(self, t: float) -> None:
        """Lockstep: the simulated time, for nodes that run on it (nothing by default)."""

    def flush(self) -> None:
        """Send what :meth:`publish` and :meth:`status` queued (nothing by default: DDS writes at once)."""

    def wait(self, timeout_s: float) -> None:
        raise NotImplementedError

    def close(self) -> None:
        """Give the transport back (nothing by default: DDS writers go with their participant)."""

    #: real time: after the run the vehicle goes on for this long [s] (not in the result), its pose still
    #: streamed, as a real one's is, so that a recording covers the run's end
    tail_s: float = 0.0

    def _tail(self, plant: Any, k: int, status_every: int) -> int:
        """:attr:`tail_s` more ticks in real time, the vehicle's logic and commands as before; the last tick."""
        next_wall = time.monotonic()
        for _ in range(int(round(self.tail_s / self.dt))):
            if self._stop is not None:
                break
            self.inputs(k * self.dt)
            blk = plant.advance(self.command(), 1)
            k += 1
            self.publish(k * self.dt, blk.x_meas[0])
            if k % status_every == 0:
                self.status(k * self.dt)
            self.flush()
            next_wall += self.dt
            pause = next_wall - time.monotonic()
            if pause > 0:
                time.sleep(pause)
        return k

    # --- serving --------------------------------------------------------------------------------------------
    def serve(self) -> SilResult:
        """Run the vehicle until ``duration_s`` of simulated time, :meth:`stop` or an exception; returns what it
        simulated. The thrusters are off whenever the vehicle is not :attr:`active`."""
        plant = make_plant(self.sc.plant, self.platform)
        plant.reset(self.x0, self.sc.seed)
        plant.advance(np.zeros(6), self.kc)  # load the plant's compiled code now, not within the first command's
        plant.reset(self.x0, self.sc.seed)  # time budget; reset(x0, seed) restores every state and random stream
        n_run = math.inf if self.duration_s is None else int(round(self.duration_s / self.dt))
        n_end: float = math.inf  # set when the controller takes over
        k = 0
        ts, xt, xm, us = [0.0], [plant.state.copy()], [plant.measure().x.copy()], [np.zeros(6)]
        status_every = max(1, int(round(self.rates.sim_hz / STATUS_HZ)))
        next_wall = time.monotonic()
        last_pub = -math.inf
        end = "duration"
        served: tuple[float, int] | None = None
        wall_end, k_end = math.nan, 0
        try:
            self.publish(0.0, xm[-1])
            self.status(0.0)
            self.flush()
            while k < n_end:
                if self._stop is not None:
                    end = self._stop
                    break
                t = k * self.dt
                self.inputs(t)
                if n_end == math.inf and self.active and self.took_over:
                    # the controller took over: its run's stamps count from the pose it answered
                    k0 = k if self.sample_us < 0 else min(k, int(round(self.sample_us * 1e-6 / self.dt)))
                    n_end = k0 + n_run
                    served = (time.monotonic(), k)
                if self.lockstep:
                    if not (self.active and self.sample_us == self._stamp(t)):
                        now = time.monotonic()
                        if now - last_pub > 0.05:  # time stands still: repeat the current pose and status
                            self.publish(t, xm[-1])
                            self.status(t)
                            self.flush()
                            last_pub = now
                        self.wait(0.01)
                        continue
                    n = int(min(self.kc, n_end - k))
                else:
                    n = 1
                u = self.command()
                blk = plant.advance(u, n)
                for j in range(n):
                    k += 1
                    ts.append(k * self.dt)
                    xt.append(blk.x[j].copy())
                    xm.append(blk.x_meas[j].copy())
                    us.append(u.copy())
                    if self.lockstep:
                        self.clock(k * self.dt)
                    self.publish(k * self.dt, blk.x_meas[j])
                    if k % status_every == 0:
                        self.status(k * self.dt)
                self.flush()
                last_pub = time.monotonic()
                if not self.lockstep:
                    next_wall += self.dt
                    pause = next_wall - time.monotonic()
                    if pause > 0:
                        time.sleep(pause)
            wall_end, k_end = time.monotonic(), k
            if not self.lockstep and end == "duration" and self.tail_s > 0:
                k = self._tail(plant, k, status_every)
            # linger: the last samples must reach a best-effort reader before the writer goes away
            linger = time.monotonic() + 0.5
            while time.monotonic() < linger:
                self.publish(k * self.dt, xm[-1])
                self.flush()
                time.sleep(0.05)
        except KeyboardInterrupt:
            end = "signal"
        if served is not None and math.isnan(wall_end):
            wall_end, k_end = time.monotonic(), k
        sw, ss = ((wall_end - served[0], (k_end - served[1]) * self.dt) if served is not None
                  else (math.nan, math.nan))
        return SilResult(np.array(ts), np.array(xt), np.array(xm), np.array(us), self.events, end, sw, ss)
