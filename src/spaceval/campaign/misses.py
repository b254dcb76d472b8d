"""Why the underwater verdict missed: every miss (underwater FAIL while the space run satisfied φ) by cause,
from the campaign's rows alone (:func:`misses`, the ``misses`` block of ``summary.json``).

Each miss gets one primary cause, the first of this list that applies (``delivered``: the row's
``uw_delivered_scale``, the peak over the axes of |d_true_j| / (α*·D̄_uw,j) of the environment's true external
wrench, the added profile plus the tether; the sampled ``scale`` for rows without it):

1. ``fault`` — a thruster fault was injected (outside the claim, which is about disturbances);
2. ``disturbance_outside`` — the sampled disturbance was outside the premise (s > 1) and the water delivered it
   (delivered > 1): the verdict did what the paper asks of it, and the space robot succeeded on its margin ρ*;
3. ``tether`` — s ≤ 1, but the tether pushed the delivered disturbance above α*·D_uw;
4. ``estimate_excess`` — the true disturbance stayed inside α*·D_uw (delivered ≤ 1), but the verdict's d̂ left
   it: the estimator read more than the environment applied (model mismatch, thruster lag and gain errors, and
   the estimator's own transients all enter d̂);
5. ``tracking`` — the true disturbance and d̂ stayed inside α*·D_uw, but the underwater robot did not keep φ_uw:
   the controller (with its estimator's feed-forward) did not reject a disturbance the claim covers.

The verdict's reason (``phi_violated``: φ_uw violated with d̂ inside; ``premise_broken``: φ_uw satisfied with d̂
outside α*·D_uw; ``both``) is counted beside the cause, per profile, for all misses and within the premise (the
space run's d̂ inside α*·D_sp). ``estimator``: how the verdict's d̂ compared with the truth, from the per-axis peaks
the rows record — ``dhat_outside_dtrue_inside`` and ``dtrue_outside_dhat_inside`` (over every completed run, and
how many of the latter were underwater PASSes: premise violations the judge could not see), and per profile the
median of ``uw_peak_ratio_max / uw_delivered_scale`` (below 1: d̂'s peak falls short of the truth's, the mark of
an estimator too slow for the profile). ``by_parameter``: the miss rate in terciles of each sampled scenario
parameter (mismatch, sensor noise, scale) over the runs where the claim should hold underwater (no fault,
delivered ≤ 1). ``saturation``: the share of each cause's misses whose row records saturated thrusters
(``uw_saturated_fraction`` > 0) when the rows carry that column; ``recorded: false`` otherwise; likewise, per
cause, ``by_deviation_dim``: which dimension set δ (``uw_deviation_dim``), when the rows record it.
"""

from __future__ import annotations

import json
from typing import Any

import numpy as np

CAUSES = ("fault", "disturbance_outside", "tether", "estimate_excess", "tracking")
REASONS = ("phi_violated", "premise_broken", "both")
PROFILES = ("constant", "drift", "gusts", "switching")
#: scenario parameters whose terciles ``by_parameter`` reports (a list-valued column: its first component)
PARAMETERS = ("scale", "mismatch_uw_mass_scale", "mismatch_uw_added_mass_scale", "mismatch_uw_linear_damping_scale",
              "mismatch_uw_cb_offset_m", "sensor_position_std_m", "sensor_attitude_std_rad")


def is_miss(r: dict[str, Any]) -> bool:
    return r.get("uw_verdict") == "FAIL" and r.get("sp_satisfaction") == "satisfied"


def delivered(r: dict[str, Any]) -> float:
    """The underwater delivered scale, or the sampled one for rows without it."""
    v = r.get("uw_delivered_scale")
    return float(r["scale"] if v is None else v)


def reason(r: dict[str, Any]) -> str:
    """The underwater verdict's reason code from the row (``pass``, ``phi_violated``, ``premise_broken``,
    ``both``, ``boundary``), as :func:`~spaceval.validation.metrics.verdict_reason` decides it."""
    inside = bool(r.get("uw_within_bounds"))
    sat = r.get("uw_satisfaction")
    if sat == "violated":
        return "phi_violated" if inside else "both"
    if not inside:
        return "premise_broken"
    return "boundary" if sat == "boundary" else "pass"


def cause(r: dict[str, Any]) -> str:
    """The primary cause of a miss (see the module docstring)."""
    if str(r.get("fault", "none")) != "none":
        return "fault"
    if delivered(r) > 1.0:
        return "disturbance_outside" if float(r["scale"]) > 1.0 else "tether"
    return "estimate_excess" if not r.get("uw_within_bounds") else "tracking"


def _share(k: int, n: int) -> float | None:
    return k / n if n else None


def _first(v: Any) -> float | None:
    if isinstance(v, str) and v.startswith("["):
        v = json.loads(v)
    if isinstance(v, (list, tuple)):
        v = v[0] if v else None
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if np.isfinite(f) else None


def _breakdown(ms: list[dict[str, Any]], sat: int) -> dict[str, Any]:
    """Counts of ``ms`` (misses) by cause, reason and profile; ``sat``: the space successes they are misses of."""
    by_cause = {}
    for c in CAUSES:
        sel = [r for r in ms if cause(r) == c]
        by_cause[c] = {"runs": len(sel), "share_of_misses": _share(len(sel), len(ms)),
                       "share_of_space_satisfied": _share(len(sel), sat),
                       "by_reason": {x: sum(reason(r) == x for r in sel) for x in REASONS},
                       "by_profile": {p: sum(r.get("profile") == p for r in sel) for p in PROFILES},
                       "median_scale": float(np.median([r["scale"] for r in sel])) if sel else None}
        dims = [str(r["uw_deviation_dim"]) for r in sel if r.get("uw_deviation_dim") is not None]
        if dims:  # rows that record which dimension set δ (docs/campaigns.md: a column asked of execute)
            by_cause[c]["by_deviation_dim"] = {d: dims.count(d) for d in sorted(set(dims))}
    return {"misses": len(ms), "space_satisfied": sat, "miss_rate": _share(len(ms), sat), "by_cause": by_cause,
            "by_reason": {x: sum(reason(r) == x for r in ms) for x in REASONS}}


def _terciles(sel: list[dict[str, Any]], col: str) -> list[dict[str, Any]] | None:
    vals = [(_first(r.get(col)), is_miss(r)) for r in sel]
    vals = [(v, m) for v, m in vals if v is not None]
    if len(vals) < 6:
        return None
    x = np.array([v for v, _ in vals])
    miss = np.array([m for _, m in vals])
    edges = np.quantile(x, [0.0, 1 / 3, 2 / 3, 1.0])
    out = []
    for i in range(3):
        lo, hi = edges[i], edges[i + 1]
        inside = (x >= lo) & ((x <= hi) if i == 2 else (x < hi))
        out.append({"range": [float(lo), float(hi)], "runs": int(inside.sum()),
                    "miss_rate": _share(int(miss[inside].sum()), int(inside.sum()))})
    return out


def misses(ok: list[dict[str, Any]]) -> dict[str, Any]:
    """The ``misses`` block of ``summary.json`` for the completed rows ``ok`` (see the module docstring)."""
    sat = [r for r in ok if r.get("sp_satisfaction") == "satisfied"]
    ms = [r for r in sat if is_miss(r)]
    prem = [r for r in sat if r.get("sp_within_bounds")]
    out: dict[str, Any] = {"all": _breakdown(ms, len(sat)),
                           "within_space_bounds": _breakdown([r for r in prem if is_miss(r)], len(prem))}
    have = [r for r in ok if r.get("uw_delivered_scale") is not None]
    dt_out = [r for r in have if delivered(r) > 1.0 and r.get("uw_within_bounds")]
    capture = {}
    for p in PROFILES:
        for group, sel in (("miss", [r for r in have if is_miss(r) and r.get("profile") == p]),
                           ("other", [r for r in have if not is_miss(r) and r.get("profile") == p])):
            v = [float(r["uw_peak_ratio_max"]) / delivered(r) for r in sel
                 if r.get("uw_peak_ratio_max") is not None and delivered(r) > 0]
            capture.setdefault(p, {})[group] = float(np.median(v)) if v else None
    out["estimator"] = {
        "runs": len(have),
        "dhat_outside_dtrue_inside": sum(delivered(r) <= 1.0 and not r.get("uw_within_bounds") for r in have),
        "dtrue_outside_dhat_inside": len(dt_out),
        "dtrue_outside_dhat_inside_pass": sum(r.get("uw_verdict") == "PASS" for r in dt_out),
        "dtrue_outside_dhat_inside_pass_runs": sorted(int(r["index"]) for r in dt_out if r.get("uw_verdict") == "PASS"),
        "peak_capture_median": capture,
    }
    claim = [r for r in sat if str(r.get("fault", "none")) == "none" and delivered(r) <= 1.0]
    out["by_parameter"] = {"runs": len(claim), **{c: _terciles(claim, c) for c in PARAMETERS}}
    if any(r.get("uw_saturated_fraction") is not None for r in ms):
        out["saturation"] = {"recorded": True, **{
            c: _share(sum((r.get("uw_saturated_fraction") or 0) > 0 for r in ms if cause(r) == c),
                      sum(cause(r) == c for r in ms)) for c in CAUSES}}
    else:
        out["saturation"] = {"recorded": False}
    return out
