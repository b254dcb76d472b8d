"""A simulated run as a :class:`~spaceval.recordings.series.Recording` (what a bag of it would hold)."""

from __future__ import annotations

import numpy as np

from spaceval.recordings.series import Recording, Series
from spaceval.sim.runner import RunLog

EPOCH_NS = 1_765_000_000 * 1_000_000_000  # an arbitrary wall-clock origin, so stamps look like a real bag's


def _ns(t: np.ndarray, epoch_ns: int) -> np.ndarray:
    return epoch_ns + np.round(np.asarray(t, float) * 1e9).astype(np.int64)


def recording_from_runlog(log: RunLog, epoch_ns: int = EPOCH_NS, name: str = "simulated",
                          mission_start_s: float | None = None) -> Recording:
    """The signals a pool recording of ``log`` carries: the pose (``plant/x_true`` at the log rate, the mocap
    pose), the EKF's measurement (``plant/x_meas`` pose and twist at the estimator times), the applied wrench
    and the spacecraft wrench (``control/u``, ``control/u_space`` at the controller times); with
    ``mission_start_s`` [s of run time] a start marker."""
    p = log.plant
    est = log.streams.get("estimate/underwater") or next(iter(log.estimates.values()))
    idx = np.searchsorted(p.t, est.t - 1e-9)
    xm = p["x_meas"][idx]
    c = log.control
    series = {
        "pose": Series("pose", f"{name}:pose", _ns(p.t, epoch_ns), p["x_true"][:, 0:7]),
        "measurement": Series("measurement", f"{name}:measurement", _ns(est.t, epoch_ns), xm[:, 0:7], xm[:, 7:13]),
        "wrench": Series("wrench", f"{name}:wrench", _ns(c.t, epoch_ns), c["u"]),
        "space_wrench": Series("space_wrench", f"{name}:space_wrench", _ns(c.t, epoch_ns), c["u_space"]),
    }
    rec = Recording(name, "memory", series)
    if mission_start_s is not None:
        rec.start_ns = rec.start_recv_ns = int(_ns(np.array([mission_start_s]), epoch_ns)[0])
        rec.start_source = f"{name}:start"
    return rec
