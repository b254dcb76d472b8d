"""A live Foxglove view of a flown run (``spaceval fly --foxglove HOST:PORT``), with the Foxglove SDK
(``foxglove-sdk``): a WebSocket server that Foxglove (the app, or its web page) connects to.

Channels (world frame ``world``, ENU, z up):

* ``/spaceval/plan``: the plan the robot tracks, its knot poses (``PosesInFrame``; sent once, and again every
  5 s for late viewers);
* ``/spaceval/reference``: the reference pose now (``PoseInFrame``);
* ``/spaceval/pose``: the measured pose now (``PoseInFrame``);
* ``/spaceval/margins``: JSON ``{t, position_error_m, position_error_max_m, d_ratio, d_ratio_max, d_hat}`` — the
  position error to the reference and the verdict estimator's d̂ as a share of α*·D̄ (largest axis; 1 = the
  claim's premise reached), now and at most so far.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from spaceval.errors import SpacevalError


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``:PORT`` means 127.0.0.1) -> (host, port); :class:`SpacevalError` otherwise."""
    host, sep, port = text.rpartition(":")
    if not sep:
        raise SpacevalError(f"--foxglove '{text}': expected HOST:PORT, e.g. 127.0.0.1:8765", where="--foxglove")
    try:
        p = int(port)
    except ValueError:
        raise SpacevalError(f"--foxglove '{text}': the port '{port}' is not a number", where="--foxglove") from None
    if not 0 <= p <= 65535:
        raise SpacevalError(f"--foxglove '{text}': the port must be in [0, 65535]", where="--foxglove")
    return host or "127.0.0.1", p


def _pose(m: Any, p: np.ndarray, q: np.ndarray) -> Any:
    return m.Pose(position=m.Vector3(x=float(p[0]), y=float(p[1]), z=float(p[2])),
                  orientation=m.Quaternion(x=float(q[1]), y=float(q[2]), z=float(q[3]), w=float(q[0])))


class LiveView:
    """The server and its channels (see the module docstring); :meth:`update` at the status rate."""

    def __init__(self, address: str, flight: Any) -> None:
        import foxglove
        from foxglove import channels as ch

        host, port = parse_address(address)
        try:
            self.server = foxglove.start_server(name="spaceval fly", host=host, port=port)
        except Exception as exc:  # noqa: BLE001 (a bind error, on one line)
            raise SpacevalError(f"cannot start the Foxglove server on {host}:{port}: {exc}", where="--foxglove") from None
        self.port = self.server.port
        self.flight = flight
        self.plan = ch.PosesInFrameChannel("/spaceval/plan")
        self.reference = ch.PoseInFrameChannel("/spaceval/reference")
        self.pose = ch.PoseInFrameChannel("/spaceval/pose")
        self.margins = foxglove.Channel("/spaceval/margins", message_encoding="json")
        self._plan_sent = -1e9

    def _stamp(self) -> Any:
        import foxglove.messages as m

        now = time.time()
        return m.Timestamp(int(now), int((now % 1) * 1e9))

    def update(self, t: float, x: np.ndarray, margins: dict[str, Any]) -> None:
        import foxglove.messages as m

        k = self.flight.scenario.knots
        if time.monotonic() - self._plan_sent > 5.0:
            self.plan.log(m.PosesInFrame(timestamp=self._stamp(), frame_id="world",
                                         poses=[_pose(m, k.pos[i], k.quat[i]) for i in range(len(k.t))]))
            self._plan_sent = time.monotonic()
        r = self.flight.reference.states(np.array([t]))[0]
        self.reference.log(m.PoseInFrame(timestamp=self._stamp(), frame_id="world", pose=_pose(m, r[0:3], r[3:7])))
        self.pose.log(m.PoseInFrame(timestamp=self._stamp(), frame_id="world", pose=_pose(m, x[0:3], x[3:7])))
        self.margins.log(margins)

    def close(self) -> None:
        self.server.stop()
