"""Does a recording explain itself? The recorded wrench against the recorded motion, and the EKF's innovations
against their χ² band (docs/judge.md, "Plausibility and coverage").

A judged recording holds the robot's motion (poses, from which the twist is differentiated) and the wrench that
is said to have driven it. The disturbance estimate d̂ is the difference between the two, seen through the
platform's model, so the verdict's premise (d̂ inside α*·D) means something only if the wrench topic is what
drove the robot. Two checks, both on what the judge already has:

* **The motion's impulse** (:func:`motion_fit`). The model is ``M ν̇ = φ(x) + u + F(η) d``
  (:mod:`spaceval.models.control_affine`), so over a window ``[t, t + T]`` the *required* impulse
  ``R = M (ν(t+T) − ν(t)) − ∫ φ(x) dt`` (inertia, Coriolis, damping and restoring terms of the tested platform's
  nominal model, on the recorded states) equals the *commanded* impulse ``E = ∫ u dt`` plus the disturbance's.
  Over every window of :data:`WINDOW_S` along the mission, per wrench axis of the platform:

  - ``constant``: the commands of every axis are constant over the mission (zero included) while the motion
    changes (the spread of R above :data:`MOVING_FRACTION` of the full-authority impulse ``Ū_j T``) — a frozen,
    stale or silent topic; no closed loop holds its commands exactly still while the robot moves.

  The other rules look only at axes the motion exercises beyond what a disturbance inside the premise could do
  alone (rms or spread of R above ``max(MOVING_FRACTION·Ū_j, α*·D̄_j)·T``: a disturbance inside α*·D moves R by
  at most α*·D̄_j·T), where the commands must be doing the work:

  - ``no_command``: the commands are far smaller than the motion needs (rms E below :data:`EXPLAIN_FRACTION`
    of rms R) — near-silent commands, setpoints that were never de-normalised;
  - ``opposes``: the commands move against the motion (correlation of R and E at most −:data:`CORRELATION_MIN`)
    — a wrong body frame (``--body-frame frd`` on an FLU recording flips y and z) or a sign error;
  - ``does_not_follow``: the motion changes and the commands do not change with it (|correlation| below
    :data:`CORRELATION_MIN`) — commands of another run, a topic stuck for part of the mission;
  - ``scale``: they move together, but the commands far more than the motion needs (slope of R's variations on
    E's below :data:`SLOPE_MIN`) — a gross unit error. With R's spread above the disturbance's, a disturbance
    independent of the commands keeps the correlation above 0.7 and the slope above 0.5; one aligned with the
    commands keeps the correlation at 1.

  On the simulated runs of the shipped and test missions, the exercised axes correlate at 0.99 and more. A
  mission whose motion stays within what α*·D could do alone (the planar mission's ATMOS run: its disturbance
  bound is 0.84 N against 1.42 N of thrust) exercises no axis, and there only ``constant`` can be found: what the
  motion cannot tell apart (commands, or a disturbance inside the premise) it does not claim to.
* **The innovations** (:func:`nis_consistency`). The EKF's normalised innovation squared is χ²(m) distributed
  when its model — the recorded wrench included — and its noise settings fit the measurements. The mission
  mean of the NIS is compared with the upper :data:`NIS_QUANTILE` quantile of the mean of ``n_eff = n /``
  :data:`NIS_CORRELATION` independent χ²(m) draws (consecutive innovations are correlated), and only a mean
  :data:`NIS_FAR` times above that band counts: the filter is not consistent on every legitimate run (simulated,
  the mean is 1.6–4.8 on the shipped missions and the test mission, 19 on the 7.5 s campaign mission, against a
  band of 8–9). Only the upper side is tested: NIS well below m means the filter assumes more noise than the
  recording has, which is conservative. Measurement noise the filter does not assume shows at once (4 mm /
  0.04 m/s on the test mission: 44; 8 mm / 0.08 m/s: 164).

A finding makes a PASS INCONCLUSIVE (the premise cannot be checked); what the robot did stays seen: a violation
of φ stays a FAIL.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy.stats import chi2

from spaceval.models.factory import nominal_model
from spaceval.platforms.loader import Platform

#: the window over which the required and commanded impulses are compared [s]
WINDOW_S = 1.0
#: an axis is exercised when the required impulse's rms or spread exceeds this fraction of Ū_j·T
MOVING_FRACTION = 0.05
#: the commands explain the motion's size when their rms impulse is at least this fraction of the required one
EXPLAIN_FRACTION = 0.25
#: the commands follow the motion when the correlation of the two impulses is at least this
CORRELATION_MIN = 0.5
#: the slope of the required on the commanded impulse's variations must be at least this
SLOPE_MIN = 0.4
#: the NIS test's quantile and the number of consecutive innovations counted as one independent draw
NIS_QUANTILE = 0.999
NIS_CORRELATION = 10
#: "far outside its band": the mission mean above this many times the quantile bound. The filter is not
#: consistent on every legitimate run (model mismatch, thruster lag: a mean of 19 on the 7.5 s campaign mission
#: in simulation, against a bound of 9), so only a gross misfit counts
NIS_FAR = 4.0
AXES = ("Fx", "Fy", "Fz", "tx", "ty", "tz")


def held(t_cmd: np.ndarray, u_cmd: np.ndarray, t: np.ndarray, strict: bool = False) -> np.ndarray:
    """The last command at or before each of ``t`` (``strict``: strictly before; zero before the first)."""
    k = np.searchsorted(t_cmd, t, side="left" if strict else "right") - 1
    out = np.zeros((t.size, u_cmd.shape[1]))
    ok = k >= 0
    out[ok] = u_cmd[k[ok]]
    return out


def impulses(t: np.ndarray, x: np.ndarray, t_cmd: np.ndarray, u_cmd: np.ndarray, plat: Platform,
             window_s: float = WINDOW_S) -> tuple[np.ndarray, np.ndarray]:
    """(required, commanded) impulses (k, 6) over the windows ``[t_i, t_i + window_s]`` that fit in the
    samples: ``R = M Δν − ∫ φ(x) dt`` (trapezoid) and ``E = ∫ u dt`` (the commands held between their stamps,
    integrated exactly on the sample grid's intervals). ``x`` (n, 13) the recorded states [p, q, ν]."""
    model = nominal_model(plat, orbital=True)  # a CubeSat's relative motion includes the CW terms
    phi = np.asarray(model.drift_wrench(x), float).reshape(-1, 6)
    M = np.asarray(model.mass_matrix, float)
    dt = np.diff(t)
    c_phi = np.vstack([np.zeros((1, 6)), np.cumsum(0.5 * (phi[1:] + phi[:-1]) * dt[:, None], axis=0)])
    u = held(t_cmd, u_cmd, t[:-1])  # the command acting over each interval [t_k, t_k+1)
    c_u = np.vstack([np.zeros((1, 6)), np.cumsum(u * dt[:, None], axis=0)])
    j = np.searchsorted(t, t + window_s - 1e-9, side="left")
    ok = j < t.size
    i, j = np.flatnonzero(ok), j[ok]
    nu = x[:, 7:13]
    R = (nu[j] - nu[i]) @ M.T - (c_phi[j] - c_phi[i])
    E = c_u[j] - c_u[i]
    return R, E


def motion_fit(t: np.ndarray, x: np.ndarray, t_cmd: np.ndarray, u_cmd: np.ndarray, plat: Platform, alpha: float,
               window_s: float = WINDOW_S) -> dict[str, Any]:
    """Per wrench axis of ``plat``: the impulses' rms, spread, correlation and slope, whether the axis is
    exercised beyond what a disturbance inside ``alpha``·D could do, and the finding (module docstring);
    ``findings``: the axes with a finding."""
    out: dict[str, Any] = {"window_s": window_s, "axes": {}, "findings": []}
    if t.size < 3 or t[-1] - t[0] < window_s:
        out["skipped"] = f"the mission window holds less than {window_s:g} s of poses"
        return out
    R, E = impulses(t, x, t_cmd, u_cmd, plat, window_s)
    U, D = np.asarray(plat.U_bar, float), np.asarray(plat.D_bar, float)
    axes = list(plat.wrench_axes)
    # commands that vary by less than a thousandth of the motion floor are constant (rounding is no variation)
    moves = {a: MOVING_FRACTION * U[a] * window_s for a in axes}
    constant = all(float(E[:, a].std()) <= 1e-3 * moves[a] for a in axes)
    for a in axes:
        r, e = R[:, a], E[:, a]
        rms_r, rms_e = float(np.sqrt(np.mean(r ** 2))), float(np.sqrt(np.mean(e ** 2)))
        rc, ec = r - r.mean(), e - e.mean()
        sd_r, sd_e = float(rc.std()), float(ec.std())
        varies = sd_r > 0 and sd_e > 1e-3 * moves[a]
        corr = float(rc @ ec / math.sqrt((rc @ rc) * (ec @ ec))) if varies else math.nan
        # the slope of the variations (a constant disturbance offsets R from E, it does not tilt the line)
        slope = float(rc @ ec / (ec @ ec)) if varies else math.nan
        # beyond what the motion floor and a disturbance inside α*·D (its impulse ≤ α*·D̄_j·T) can make
        floor = max(moves[a], alpha * D[a] * window_s)
        moving, changing = rms_r > floor, sd_r > floor
        finding = None
        if constant and sd_r > moves[a]:
            finding = "constant"
        elif moving and rms_e < EXPLAIN_FRACTION * rms_r:
            finding = "no_command"
        elif changing and math.isfinite(corr) and corr <= -CORRELATION_MIN:
            finding = "opposes"
        elif changing and not (math.isfinite(corr) and abs(corr) >= CORRELATION_MIN):
            finding = "does_not_follow"
        elif changing and slope < SLOPE_MIN:
            finding = "scale"
        out["axes"][AXES[a]] = {"rms_required": rms_r, "rms_commanded": rms_e, "sd_required": sd_r,
                                "sd_commanded": sd_e, "correlation": corr, "slope": slope, "floor": floor,
                                "exercised": bool(moving or changing), "finding": finding}
        if finding:
            out["findings"].append({"axis": AXES[a], "finding": finding, "correlation": corr, "slope": slope,
                                    "rms_required": rms_r, "rms_commanded": rms_e})
    return out


def motion_reason(findings: list[dict[str, Any]]) -> str | None:
    """One sentence for the first finding of :func:`motion_fit` (None without findings)."""
    if not findings:
        return None
    f = findings[0]
    axes = ", ".join(x["axis"] for x in findings)
    what = {
        "no_command": (f"the recorded commands are far smaller than the motion needs (rms impulse "
                       f"{f['rms_commanded']:.3g} against {f['rms_required']:.3g} required over "
                       f"{WINDOW_S:g} s windows)"),
        "opposes": (f"the recorded commands push against the recorded motion (correlation {f['correlation']:.2f}): "
                    "a wrong body frame (--body-frame) or a sign error"),
        "does_not_follow": (f"the recorded motion changes and the recorded commands do not change with it "
                            f"(correlation {f['correlation']:.2f}): a frozen or stale wrench topic"),
        "scale": (f"the recorded commands move with the motion but far more than it needs (slope {f['slope']:.2f}, "
                  f"below {SLOPE_MIN:g}): a unit or normalisation error"),
        "constant": ("the recorded commands stay constant over the whole mission while the robot's motion "
                     "changes: a frozen, stale or zero wrench topic"),
    }[f["finding"]]
    return (f"the wrench topic cannot explain the recorded motion on {axes}: on {f['axis']} {what}; the "
            "disturbance estimate therefore means nothing")


def nis_consistency(nis: np.ndarray, m: int = 6) -> dict[str, Any]:
    """The NIS test (module docstring): ``mean``, ``bound``, ``n``, ``n_eff``, ``consistent``."""
    v = np.asarray(nis, float)
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {"mean": None, "bound": None, "n": 0, "n_eff": 0, "dof": m, "consistent": True}
    n_eff = max(1, v.size // NIS_CORRELATION)
    band = float(chi2.ppf(NIS_QUANTILE, m * n_eff) / n_eff)
    mean = float(v.mean())
    return {"mean": mean, "band": band, "bound": NIS_FAR * band, "n": int(v.size), "n_eff": n_eff, "dof": m,
            "quantile": NIS_QUANTILE, "far": NIS_FAR, "consistent": bool(mean <= NIS_FAR * band)}
