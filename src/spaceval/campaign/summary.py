"""What a campaign measured: :func:`summarise` (``summary.json``), :func:`write_figures`, :func:`write_index`.

* ``confusion[uw_verdict][sp_satisfaction]``: the underwater verdict (PASS / FAIL / UNDECIDED) against the space
  run's satisfaction of φ (satisfied / violated / boundary), over the runs that completed;
* ``false_evidence_rate``: P(space violated | underwater PASS) — how often the underwater verdict vouches for a
  space run that fails; ``miss_rate``: P(underwater FAIL | space satisfied) — how often it is needlessly
  pessimistic. Each with its count, the estimate k/n, the exact (Clopper–Pearson) two-sided 95 % interval
  (``scipy.stats.binomtest(k, n).proportion_ci()``) and the exact one-sided 95 % upper bound ``upper95``
  (``alternative="less"``: 1 − 0.05^(1/n) for k = 0, the "rule of three" 3/n; the bound a zero-count campaign
  quotes); with n = 0 the estimate and interval are ``null``. These are rates under the campaign's own sampling
  distribution;
* ``design`` and ``weighted`` (campaigns drawn with ``scale_distribution = "premise"``): the sampling design, the
  rows' importance weights w = p(s)/q(s) (p the uniform scale distribution on [0, max_scale], q the mixture drawn
  from; :func:`~spaceval.campaign.sampling.premise_scale`) and both rates re-weighted to p (:func:`weighted_rate`:
  the Hájek ratio estimate Σw·1[event] / Σw, with the Clopper–Pearson interval at Kish's effective sample size
  n_eff = (Σw)²/Σw² and x = estimate·n_eff, the form Korn and Graubard (1998) give for survey proportions with few
  events; for equal weights it is the exact interval of the counts);
* ``faults``: runs with an injected thruster fault, how many the underwater verdict's estimator flagged (its d̂
  left α*·D at or after the fault's start), that fraction with its interval, and the detection delays
  (median, 90th percentile, max, all); the same for the space run's estimator;
* ``within_space_bounds``: the same two rates over the runs whose space estimator's d̂ stayed inside α*·D_sp (the
  premise of the paper's claim about the space mission), re-weighted too for a weighted design, and how many of
  those runs had a true space disturbance above α*·D_sp all the same (``true_disturbance_outside``: d̂ missed it);
* ``misses``: every miss by cause (:func:`~spaceval.campaign.misses.misses`);
* ``fault_match``: how the faults were matched and, for rows that record them, the α ratios (α under the fault
  over the healthy α, from the fault's start on) of both robots and their gap, per fault kind;
* ``controllers``: the controllers that flew, per robot, as the rows name them;
* ``by_scale``: the same rates in bins of the sampled disturbance scale s; ``by_delivered_scale``: in the same
  bins of the scale the underwater robot's environment delivered (``uw_delivered_scale``: the added profile and
  the tether, measured on the run; docs/validation.md), and ``delivered``: per robot the delivered scale against
  the sampled one (median, 10th and 90th percentile of their ratio, over the runs with s > 0); ``by_fault``: the same by injected fault kind
  (``none``, ``stuck_off``, ``stuck_on``, ``weakened``): the claim is about disturbances, a fault is outside it;
* ``solver_fallbacks``: per robot, how many runs had NMPC steps that fell back (a QP that failed) and the runs
  with the most — a run whose controller failed for long measures the controller, not the disturbance — and
  how many runs had steps whose QP was solved again from the reference (``restarted_runs``);
* ``cpu_per_run_s``: where a run's CPU time goes (medians over the completed runs that recorded it, of the
  worker thread's CPU time): per robot building the controller, estimators, reference and plant (``setup``), the
  closed loop (``loop``), the judge (``judge``), and the whole run (``total``, sampling and the row included);
  ``setup_fresh`` / ``setup_reused``: the setup of the runs that built their NMPC / took an idle one from the
  worker's pool.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from spaceval.atomic import atomic_file, atomic_write
from spaceval.campaign.misses import misses

VERDICTS = ("PASS", "FAIL", "UNDECIDED")
SATISFACTIONS = ("satisfied", "violated", "boundary")


def rate(k: int, n: int, confidence: float = 0.95) -> dict[str, Any]:
    """k of n with the exact (Clopper–Pearson) two-sided interval and one-sided upper bound; ``None`` estimate,
    interval and bound when n = 0."""
    if n == 0:
        return {"k": 0, "n": 0, "estimate": None, "ci95": None, "upper95": None, "method": "clopper-pearson"}
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=confidence, method="exact")
    up = binomtest(int(k), int(n), alternative="less").proportion_ci(confidence_level=confidence, method="exact")
    return {"k": int(k), "n": int(n), "estimate": k / n, "ci95": [float(ci.low), float(ci.high)],
            "upper95": float(up.high), "method": "clopper-pearson"}


def weighted_rate(events: list[bool], weights: list[float], confidence: float = 0.95) -> dict[str, Any]:
    """The weighted share of ``events`` (module docstring: Hájek estimate, Clopper–Pearson at Kish's effective
    size); ``k``, ``n``: the unweighted counts."""
    from scipy.stats import beta

    n = len(events)
    if n == 0:
        return {"k": 0, "n": 0, "estimate": None, "ci95": None, "upper95": None, "n_eff": 0.0,
                "method": "hajek, clopper-pearson at kish n_eff"}
    e = np.asarray(events, bool)
    w = np.asarray(weights, float)
    p = float((w * e).sum() / w.sum())
    n_eff = float(w.sum() ** 2 / (w**2).sum())
    x = p * n_eff
    a = 1.0 - confidence
    lo = 0.0 if x <= 0 else float(beta.ppf(a / 2, x, n_eff - x + 1))
    hi = 1.0 if x >= n_eff else float(beta.ppf(1 - a / 2, x + 1, n_eff - x))
    up = 1.0 if x >= n_eff else float(beta.ppf(confidence, x + 1, n_eff - x))
    return {"k": int(e.sum()), "n": n, "estimate": p, "ci95": [lo, hi], "upper95": up, "n_eff": n_eff,
            "sum_weights": float(w.sum()), "method": "hajek, clopper-pearson at kish n_eff"}


def _delays(values: list[float]) -> dict[str, Any]:
    if not values:
        return {"median_s": None, "p90_s": None, "max_s": None, "all_s": []}
    a = np.asarray(values, float)
    return {"median_s": float(np.median(a)), "p90_s": float(np.percentile(a, 90)), "max_s": float(a.max()),
            "all_s": [float(v) for v in sorted(values)]}


def _faults(ok: list[dict[str, Any]], side: str) -> dict[str, Any]:
    faulty = [r for r in ok if r.get("fault") not in (None, "none")]
    flagged = [r for r in faulty if r.get(f"{side}_fault_flagged")]
    kinds = {}
    for kind in sorted({r["fault"] for r in faulty}):
        fk = [r for r in faulty if r["fault"] == kind]
        kinds[kind] = rate(sum(bool(r.get(f"{side}_fault_flagged")) for r in fk), len(fk))
    return {"injected": len(faulty), "flagged": len(flagged), "fraction_flagged": rate(len(flagged), len(faulty)),
            "already_outside_before": sum(bool(r.get(f"{side}_outside_before_fault")) for r in faulty),
            "by_kind": kinds,
            "delay": _delays([r[f"{side}_fault_delay_s"] for r in flagged if r.get(f"{side}_fault_delay_s") is not None])}


def _rates(ok: list[dict[str, Any]]) -> tuple[dict[str, Any], dict[str, Any]]:
    passed = [r for r in ok if r["uw_verdict"] == "PASS"]
    sat = [r for r in ok if r["sp_satisfaction"] == "satisfied"]
    fe = rate(sum(r["sp_satisfaction"] == "violated" for r in passed), len(passed))
    miss = rate(sum(r["uw_verdict"] == "FAIL" for r in sat), len(sat))
    return fe, miss


def _weight(r: dict[str, Any]) -> float:
    w = r.get("weight")
    return 1.0 if w is None else float(w)


def _weighted(ok: list[dict[str, Any]]) -> dict[str, Any]:
    """Both rates re-weighted to the uniform scale distribution (:func:`weighted_rate`)."""
    passed = [r for r in ok if r["uw_verdict"] == "PASS"]
    sat = [r for r in ok if r["sp_satisfaction"] == "satisfied"]
    return {"false_evidence_rate": weighted_rate([r["sp_satisfaction"] == "violated" for r in passed],
                                                 [_weight(r) for r in passed]),
            "miss_rate": weighted_rate([r["uw_verdict"] == "FAIL" for r in sat], [_weight(r) for r in sat])}


def _design(ok: list[dict[str, Any]], options: dict[str, Any]) -> dict[str, Any]:
    w = np.array([_weight(r) for r in ok], float)
    return {"scale_distribution": options.get("scale_distribution", "uniform"),
            "premise_share": options.get("premise_share") if options.get("scale_distribution") == "premise" else None,
            "weights": ({"min": float(w.min()), "max": float(w.max()), "mean": float(w.mean()),
                         "n_eff": float(w.sum() ** 2 / (w**2).sum())} if w.size else None),
            "weighted": bool(w.size and np.any(w != 1.0))}


def _fault_match(ok: list[dict[str, Any]], options: dict[str, Any]) -> dict[str, Any]:
    """How the faults were matched, and the α ratios the rows record (α under the fault / healthy α)."""
    out: dict[str, Any] = {"method": options.get("fault_match", "index"), "by_kind": {}}
    for kind in sorted({str(r.get("fault")) for r in ok if str(r.get("fault", "none")) != "none"}):
        sel = [r for r in ok if r.get("fault") == kind and r.get("fault_sp_alpha_ratio") is not None]
        if not sel:
            continue
        sp = np.array([r["fault_sp_alpha_ratio"] for r in sel], float)
        uw = np.array([r["fault_uw_alpha_ratio"] for r in sel], float)
        gap = uw - sp
        out["by_kind"][kind] = {"runs": len(sel), "space_ratio_median": float(np.median(sp)),
                                "underwater_ratio_median": float(np.median(uw)),
                                "gap_median": float(np.median(gap)), "abs_gap_median": float(np.median(np.abs(gap))),
                                "gap_range": [float(gap.min()), float(gap.max())],
                                "underwater_thrusters": {str(t): sum(r.get("fault_uw_thruster") == t for r in sel)
                                                         for t in sorted({r.get("fault_uw_thruster") for r in sel})}}
    return out


def _controllers(ok: list[dict[str, Any]], manifest: dict[str, Any]) -> dict[str, Any]:
    """Per robot the controllers the rows name (entry and file hash) and the manifest's record of them."""
    out: dict[str, Any] = {}
    for side, role in (("uw", "underwater"), ("sp", "space")):
        names = sorted({str(r.get(f"{side}_controller")) for r in ok if r.get(f"{side}_controller") is not None})
        out[role] = {"entries": names,
                     "sha256": sorted({str(r[f"{side}_controller_sha256"]) for r in ok
                                       if r.get(f"{side}_controller_sha256")}),
                     "manifest": (manifest.get("controllers") or {}).get(role)}
    return out


def _group(sel: list[dict[str, Any]]) -> dict[str, Any]:
    """Counts and both rates of a group of completed rows (a scale bin, a fault kind)."""
    f, m = _rates(sel)
    return {"runs": len(sel), "uw_pass": sum(r["uw_verdict"] == "PASS" for r in sel),
            "sp_satisfied": sum(r["sp_satisfaction"] == "satisfied" for r in sel),
            "false_evidence_rate": f, "miss_rate": m}


def summarise(rows: list[dict[str, Any]], runs: int, manifest: dict[str, Any], bins: int = 4) -> dict[str, Any]:
    """``summary.json`` of the rows of runs 0..runs−1 (see the module docstring)."""
    ok = [r for r in rows if r.get("status") == "ok"]
    failed = [r for r in rows if r.get("status") != "ok"]
    confusion = {v: {s: 0 for s in SATISFACTIONS} for v in VERDICTS}
    for r in ok:
        confusion[r["uw_verdict"]][r["sp_satisfaction"]] += 1
    fe, miss = _rates(ok)
    # the claim's literal premise: the space run's own d̂ stayed inside α*·D_sp
    premise = [r for r in ok if r.get("sp_within_bounds")]
    fe_in, miss_in = _rates(premise)
    design = _design(ok, manifest["options"])
    max_scale = float(manifest["options"]["max_scale"]) or 1.0
    edges = np.linspace(0.0, max_scale, bins + 1)
    by_scale = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        sel = [r for r in ok if lo <= r["scale"] < hi or (hi == edges[-1] and r["scale"] == hi)]
        by_scale.append({"scale": [float(lo), float(hi)], **_group(sel)})
    by_delivered = []
    have = [r for r in ok if r.get("uw_delivered_scale") is not None]
    if have:
        for lo, hi in zip(edges[:-1], edges[1:], strict=True):
            last = hi == edges[-1]
            sel = [r for r in have if lo <= r["uw_delivered_scale"] < hi or (last and r["uw_delivered_scale"] >= hi)]
            by_delivered.append({"scale": [float(lo), float(hi)], "open_above": bool(last), **_group(sel)})
    delivered = {}
    for side, name in (("uw", "underwater"), ("sp", "space")):
        ratio = [r[f"{side}_delivered_scale"] / r["scale"] for r in ok
                 if r.get(f"{side}_delivered_scale") is not None and r.get("scale", 0) > 0]
        delivered[name] = ({"runs": len(ratio), "median_ratio": float(np.median(ratio)),
                            "p10_ratio": float(np.percentile(ratio, 10)), "p90_ratio": float(np.percentile(ratio, 90))}
                           if ratio else None)
    kinds = sorted({str(r.get("fault", "none")) for r in ok})
    by_fault = {k: _group([r for r in ok if str(r.get("fault", "none")) == k]) for k in kinds}
    fallbacks = {}
    for side, name in (("uw", "underwater"), ("sp", "space")):
        col = f"{side}_solver_fallbacks"
        hit = sorted(((int(r[col]), int(r["index"])) for r in ok if r.get(col)), reverse=True)
        fallbacks[name] = {"runs": len(hit), "most": [{"index": i, "fallbacks": n} for n, i in hit[:10]],
                           "restarted_runs": sum(bool(r.get(f"{side}_solver_restarts")) for r in ok)}
    walls = [r["wall_time_s"] for r in rows if r.get("wall_time_s") is not None]
    return {
        "mission": manifest["mission"], "alpha": manifest["alpha"], "rho": manifest["rho"],
        "seed": manifest["options"]["seed"], "options": manifest["options"], "manifest_hash": manifest["hash"],
        "runs": int(runs), "completed": len(ok), "failed": len(failed),
        "failed_runs": [{"index": r["index"], "error": r.get("error")} for r in failed],
        "confusion": confusion,
        "space_violated": sum(r["sp_satisfaction"] == "violated" for r in ok),
        "underwater_pass": sum(r["uw_verdict"] == "PASS" for r in ok),
        "false_evidence_rate": fe, "miss_rate": miss,
        "design": design,
        **({"weighted": _weighted(ok)} if design["weighted"] else {}),
        "within_space_bounds": {"runs": len(premise), "false_evidence_rate": fe_in, "miss_rate": miss_in,
                                "true_disturbance_outside": sum((r.get("sp_delivered_scale") or 0.0) > 1.0
                                                                for r in premise),
                                **({"weighted": _weighted(premise)} if design["weighted"] else {})},
        "misses": misses(ok),
        "fault_match": _fault_match(ok, manifest["options"]),
        "controllers": _controllers(ok, manifest),
        "faults": {"underwater": _faults(ok, "uw"), "space": _faults(ok, "sp")},
        "by_scale": by_scale,
        "by_delivered_scale": by_delivered,
        "delivered": delivered,
        "by_fault": by_fault,
        "solver_fallbacks": fallbacks,
        "wall_time_per_run_s": {"median": float(np.median(walls)) if walls else None,
                                "total": float(np.sum(walls)) if walls else 0.0},
        "cpu_per_run_s": cpu_split(ok),
    }


def cpu_split(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Medians of the rows' CPU columns (see the module docstring); ``runs``: how many rows recorded them."""
    have = [r for r in rows if r.get("cpu_time_s") is not None]

    def med(col: str, sel: list[dict[str, Any]] = have) -> float | None:
        v = [r[col] for r in sel if r.get(col) is not None]
        return float(np.median(v)) if v else None

    out: dict[str, Any] = {"runs": len(have), "total": med("cpu_time_s")}
    for side, name in (("uw", "underwater"), ("sp", "space")):
        out[name] = {ph: med(f"{side}_{ph}_cpu_s") for ph in ("setup", "loop", "judge")}
        for kind, flag in (("setup_fresh", False), ("setup_reused", True)):  # with a newly built / a pooled NMPC
            out[name][kind] = med(f"{side}_setup_cpu_s", [r for r in have if r.get(f"{side}_controller_reused") is flag])
    return out


def worst_runs(rows: list[dict[str, Any]], k: int) -> list[dict[str, Any]]:
    """The runs most worth a look, at most ``k``: false evidence first (underwater PASS, space violated; lowest
    space ρ first), then the underwater PASS runs closest to a space violation, then the misses with the
    largest space ρ (the most needlessly pessimistic), then errors."""
    ok = [r for r in rows if r.get("status") == "ok"]
    fe = sorted([r for r in ok if r["uw_verdict"] == "PASS" and r["sp_satisfaction"] == "violated"],
                key=lambda r: r["sp_robustness"])
    near = sorted([r for r in ok if r["uw_verdict"] == "PASS" and r["sp_satisfaction"] != "violated"],
                  key=lambda r: r["sp_robustness"])
    miss = sorted([r for r in ok if r["uw_verdict"] == "FAIL" and r["sp_satisfaction"] == "satisfied"],
                  key=lambda r: -r["sp_robustness"])
    err = [r for r in rows if r.get("status") != "ok"]
    out: list[dict[str, Any]] = []
    for group, why in ((fe, "false evidence"), (miss, "miss"), (near, "closest to false evidence"),
                       (err, "error")):
        for r in group:
            if len(out) >= k:
                return out
            out.append({**r, "why": why})
    return out


def write_figures(rows: list[dict[str, Any]], out: Path, alpha: float) -> list[str]:
    """``verdicts.png`` (underwater verdict and space satisfaction against s) and ``robustness.png`` (executed
    ρ of both robots against s), written atomically; returns their names."""
    ok = [r for r in rows if r.get("status") == "ok"]
    s = np.array([r["scale"] for r in ok], float)
    names = []
    fig = Figure(figsize=(9, 4.2), layout="constrained")
    ax = fig.subplots()
    colors = {"PASS": "tab:green", "FAIL": "tab:red", "UNDECIDED": "tab:gray"}
    ylev = {"satisfied": 1.0, "boundary": 0.5, "violated": 0.0}
    rng = np.random.default_rng(0)  # vertical jitter so that points do not hide each other
    for v, c in colors.items():
        sel = [i for i, r in enumerate(ok) if r["uw_verdict"] == v]
        if sel:
            y = np.array([ylev[ok[i]["sp_satisfaction"]] for i in sel]) + rng.uniform(-0.12, 0.12, len(sel))
            ax.scatter(s[sel], y, c=c, s=18, label=f"underwater {v} ({len(sel)})", edgecolors="none")
    ax.axvline(1.0, color="k", lw=0.8, ls="--")
    ax.set_yticks([0, 0.5, 1], ["space violated", "boundary", "space satisfied"])
    ax.set_xlabel("disturbance scale s (peak |d_j| / (α*·D̄_j))")
    ax.set_title("Underwater verdict against the space run's outcome")
    ax.legend(loc="center left", fontsize=8)
    with atomic_file(out / "verdicts.png") as tmp:
        fig.savefig(tmp, dpi=110)
    names.append("verdicts.png")
    fig = Figure(figsize=(9, 4.2), layout="constrained")
    ax = fig.subplots()
    for side, c, lab in (("uw", "tab:blue", "underwater (φ_uw)"), ("sp", "tab:orange", "space (φ)")):
        ax.scatter(s, [r[f"{side}_robustness"] for r in ok], c=c, s=14, label=lab, edgecolors="none")
    ax.axhline(0.0, color="k", lw=0.8)
    ax.axvline(1.0, color="k", lw=0.8, ls="--")
    ax.set_xlabel("disturbance scale s")
    ax.set_ylabel("executed ρ")
    ax.set_title(f"Executed robustness against the disturbance scale (α* = {alpha:.3g})")
    ax.legend(fontsize=8)
    with atomic_file(out / "robustness.png") as tmp:
        fig.savefig(tmp, dpi=110)
    names.append("robustness.png")
    return names


def write_index(summary: dict[str, Any], worst: list[dict[str, Any]], figures: list[str], out: Path,
                commands: dict[int, str], reports: dict[int, str]) -> Path:
    """``index.html``, written atomically: the standalone interactive page of the campaign
    (:func:`spaceval.report.campaign_page.render_campaign`: rates, inputs, confusion matrix, rates by scale and by
    fault, every run, the worst runs with their re-creating commands and links to their reports and rows). The
    rows are read back from ``runs.parquet`` (else from ``runs/``), the inputs from the manifest."""
    from spaceval.campaign.store import MANIFEST, RUNS_DIR, TABLE, read_table
    from spaceval.report.campaign_page import render_campaign

    out = Path(out)
    rows: list[dict[str, Any]] = []
    try:
        if (out / TABLE).exists():
            rows = read_table(out / TABLE)
        else:
            rows = [json.loads(p.read_text(encoding="utf-8")) for p in sorted((out / RUNS_DIR).glob("run-*.json"))]
    except (OSError, ValueError):  # the page then shows no per-run figure; the numbers are summary.json's
        rows = []
    try:
        manifest = json.loads((out / MANIFEST).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        manifest = {}
    page = render_campaign(summary, worst, rows, manifest, out, commands, reports, figures)
    return atomic_write(out / "index.html", page)
