"""The HTML report of a validation run (``spaceval validate``, ``spaceval judge``, ``spaceval fly``): one standalone
file that a reviewer can open offline and trust.

:func:`render_report` builds the page from ``summary.json`` and the interactive figures
(:mod:`spaceval.report.interactive`); :func:`write_report` writes it as ``index.html`` (atomically). Sections
(docs/report.md): the verdict of each run with its reason code and sentence and, for a violated φ, the deciding
sub-formula with its time and face; why a PASS with δ > ρ* is a PASS; the claim in physical units (α*·D̄ per axis);
the inputs (mission file and hash, φ and φ_uw, the regions, the disturbance scale asked for and delivered, seed,
current, controllers, platforms, spaceval's version); per-run metrics; the paper's numbers beside ours for the
paper's missions only (:func:`paper_mission`); the figures; for a recording its topics and gaps; the files.

Keys the summary lacks (summaries written before they existed) are shown as "not recorded".
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from spaceval.atomic import file_sha256
from spaceval.report.interactive import Plot
from spaceval.report.page import (
    NOT_RECORDED,
    Raw,
    code,
    esc,
    figure,
    fmt,
    page,
    short_numbers,
    short_sha,
    spaceval_version,
    table,
    write_page,
)

# The paper's headline numbers (its Sec. VII results), keyed by mission name.
PAPER = {
    "planar": {"alpha": 1.31, "t_f_space": 75.0, "t_f_underwater": 65.5, "speedup": 1.15, "rho": 0.25,
               "delta_underwater": 0.11, "delta_space": 0.10},
    "inspection3d": {"alpha": 1.61, "t_f_space": 90.0, "t_f_underwater": 80.4, "speedup": 1.11,
                     "rho": 0.19, "delta_underwater": 0.13, "delta_space": 0.05},
}

#: the repository's missions/ folder, where the paper's missions are shipped (absent in an installed wheel)
SHIPPED_MISSIONS = Path(__file__).resolve().parents[3] / "missions"

AXES = ("Fx", "Fy", "Fz", "tx", "ty", "tz")
AXIS_HTML = {"Fx": "F<sub>x</sub>", "Fy": "F<sub>y</sub>", "Fz": "F<sub>z</sub>", "tx": "τ<sub>x</sub>",
             "ty": "τ<sub>y</sub>", "tz": "τ<sub>z</sub>"}
UNIT = {"Fx": "N", "Fy": "N", "Fz": "N", "tx": "N·m", "ty": "N·m", "tz": "N·m"}
ROLE_TITLE = {"underwater": "Underwater run", "space": "Space run"}
PHI = {"underwater": "φ_uw", "space": "φ"}


def _inputs(summary: dict[str, Any]) -> dict[str, Any]:
    v = summary.get("inputs")
    return v if isinstance(v, dict) else {}


def mission_identity(summary: dict[str, Any]) -> dict[str, Any]:
    """The mission's name, file and SHA-256: ``inputs.mission``, else the summary's older keys (the hash then
    computed from the file if it is still there)."""
    m = dict(_inputs(summary).get("mission") or {})
    m.setdefault("name", summary.get("mission"))
    m.setdefault("file", summary.get("mission_file"))
    if not m.get("sha256"):
        m["sha256"] = None
        m["sha256_now"] = file_sha256(m.get("file"))  # of the file as it is now, not as it was run
    return m


def paper_mission(summary: dict[str, Any], shipped: Path | None = None) -> tuple[bool, str]:
    """Whether the run is one of the paper's missions, and why (or why not): its name is one of :data:`PAPER`'s
    keys **and** its mission file's SHA-256 is that of the file shipped in ``missions/`` (``shipped``: that
    folder). A renamed copy, an edited mission that kept the name, or a run whose file hash is unknown and whose
    file is gone is not compared with the paper."""
    m = mission_identity(summary)
    name = m.get("name")
    if name not in PAPER:
        return False, f"mission '{name}' is not one of the paper's ({', '.join(PAPER)})"
    ref = file_sha256((shipped or SHIPPED_MISSIONS) / f"{name}.yaml")
    if ref is None:
        return False, f"the shipped missions/{name}.yaml is not available to compare the mission file with"
    sha = m.get("sha256") or m.get("sha256_now")
    if sha is None:
        return False, "the mission file's SHA-256 is not recorded (and the file is gone)"
    if sha != ref:
        return False, (f"its mission file ({sha[:12]}…) differs from the shipped missions/{name}.yaml "
                       f"({ref[:12]}…): an edited mission is not the paper's")
    return True, f"the mission file is the shipped missions/{name}.yaml (SHA-256 {ref[:12]}…)"


# --- sections ---------------------------------------------------------------------------------------------------


def _runs(summary: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    return [(role, summary[role]) for role in ("underwater", "space") if isinstance(summary.get(role), dict)]


def _nr(v: Any) -> Any:
    """``v``, or the "not recorded" mark for None."""
    return Raw(NOT_RECORDED) if v is None else v


def _verdict_span(v: Any) -> str:
    return f"<span class='{esc(v)}'>{esc(v)}</span>"


def _critical_text(crit: dict[str, Any] | None, role: str) -> str:
    """"ρ = … is decided by <sub-formula> at t = … s, face …" from a run's ``critical`` block."""
    if not crit:
        return f"The deciding sub-formula of ρ({PHI[role]}): {NOT_RECORDED}."
    path = [short_numbers(str(p)) for p in crit.get("path") or []]
    inner = " › ".join(esc(p) for p in path[1:]) if len(path) > 1 else ""
    neg = " (inside a negation: its margin counts with the opposite sign)" if crit.get("negated") else ""
    t = crit.get("time")
    return (f"ρ({PHI[role]}) = {fmt(crit.get('value'))} is decided by "
            f"<code class='formula'>{esc(short_numbers(str(crit.get('formula'))))}</code> at "
            f"<b>t = {fmt(t)} s</b>, face <code>{esc(short_numbers(str(crit.get('face'))))}</code>{neg}"
            + (f".<br><span class='note'>Where it sits in {PHI[role]}: {inner}</span>" if inner else "."))


def _verdict_section(summary: dict[str, Any]) -> str:
    out = ["<h2 id='verdict'>Verdict</h2>"]
    for role, run in _runs(summary):
        v = run.get("verdict")
        code_ = run.get("reason_code")
        reason = run.get("reason") or ""
        if not reason and v == "PASS":
            reason = (f"{PHI[role]} satisfied with estimated disturbances inside α*·D: evidence that the space "
                      "mission succeeds under α*·D_sp" if role == "underwater" else
                      "φ satisfied with estimated disturbances inside α*·D_sp")
        what = ("the underwater run as evidence of space operation" if role == "underwater" else
                "the space platform's own run (reference)")
        crit = run.get("critical")
        out.append(f"<div class='banner {esc(v)}'><b>{ROLE_TITLE[role]}</b> ({esc(run.get('platform'))}) — "
                   f"{what}: {_verdict_span(v)}<br>reason code: "
                   + (code(code_) if code_ else NOT_RECORDED)
                   + f"<br>{esc(reason) if reason else NOT_RECORDED}</div>")
        if v != "PASS":
            if run.get("satisfied") is False or run.get("disturbance_within_bounds") is not False:
                why = _critical_text(crit, role) + _exceedance_text(run)  # φ decides (and the premise, if broken)
            else:  # φ holds: the premise decides; the sub-formula is the run's closest call
                why = (_exceedance_text(run).removeprefix("<br>") + f"<br>{PHI[role]} itself holds: "
                       + _critical_text(crit, role))
            out.append(f"<div class='critical'><b>{ROLE_TITLE[role]}: why {esc(v)}.</b> " + why + "</div>")
        else:
            out.append("<p class='note'>" + _critical_text(crit, role) + " (the closest call of the run)</p>")
        expl = _delta_explanation(summary, role, run)
        if expl:
            out.append(expl)
    if len(out) == 1:
        out.append(f"<p>{NOT_RECORDED}</p>")
    return "\n".join(out)


def _exceedance_text(run: dict[str, Any]) -> str:
    if run.get("disturbance_within_bounds") is False:
        peak = (run.get("disturbance") or {}).get("peak_ratio") or {}
        top = max(peak.values(), default=None) if peak else None
        return (f"<br>The estimated disturbance left α*·D at <b>t = {fmt(run.get('first_exceedance_s'))} s</b> on "
                f"{esc(run.get('first_exceedance_axis'))} (peak {fmt(top)}× α*·D̄): the claim's premise is broken.")
    return ""


def _delta_explanation(summary: dict[str, Any], role: str, run: dict[str, Any]) -> str:
    """For a PASS with δ > ρ*: why δ > ρ* is not a violation (docs/report.md)."""
    delta, rho = run.get("delta"), summary.get("rho")
    if run.get("verdict") != "PASS" or not isinstance(delta, (int, float)) or not isinstance(rho, (int, float)):
        return ""
    if not delta > rho:
        return ""
    dd = run.get("delta_detail") or {}
    where = (f" (here {esc(dd.get('dim'))} at t = {fmt(dd.get('time'))} s)" if dd.get("dim") is not None else "")
    phi = PHI[role]
    return (f"<div class='explain' id='explain-{role}'><b>{ROLE_TITLE[role]}: PASS with δ = {fmt(delta)} > ρ* = "
            f"{fmt(rho)} — why this is a PASS.</b> The verdict uses the <b>executed robustness</b> ρ of {phi} "
            f"(here {fmt(run.get('robustness'))} > 0: {phi} is satisfied), not ρ* − δ. δ is the worst deviation from "
            f"the plan over all the dimensions {phi} uses{where}, including directions along which the regions are "
            "wide, where a deviation costs little or no robustness; so δ > ρ* does not imply a violation. δ < ρ* is "
            "a sufficient condition for satisfaction, not a necessary one.</div>")


def _claim_section(summary: dict[str, Any]) -> str:
    claim = summary.get("claim") if isinstance(summary.get("claim"), dict) else {}
    alpha = claim.get("alpha", summary.get("alpha"))
    cols: dict[str, dict[str, Any]] = {}
    for role in ("space", "underwater"):
        c = claim.get(role)
        if isinstance(c, dict):
            cols[role] = c
            continue
        run = summary.get(role) if isinstance(summary.get(role), dict) else None
        b = ((run or {}).get("disturbance") or {}).get("bound")
        if isinstance(b, list) and len(b) == 6:  # α*·D̄ of the run's platform (older summaries)
            cols[role] = dict(zip(AXES, b, strict=True))
    if not cols:
        return f"<h2 id='claim'>The claim</h2><p>α*·D̄: {NOT_RECORDED}</p>"
    rows = [(Raw(AXIS_HTML[a]), UNIT[a], *(_nr(cols.get(r, {}).get(a)) if r in cols else Raw(NOT_RECORDED)
                                           for r in ("space", "underwater"))) for a in AXES]
    return ("<h2 id='claim'>The claim</h2>"
            f"<p>α* = {fmt(alpha)}. An underwater PASS claims: the space mission succeeds under any disturbance "
            "inside α*·D_sp — per axis the bounds below (force in N, torque in N·m) — because the underwater run "
            "satisfied φ_uw while its estimated disturbance stayed inside α*·D_uw.</p>"
            + table(rows, ("axis", "unit", "space: α*·D̄_sp", "underwater: α*·D̄_uw"), row_header=True))


def _current(summary: dict[str, Any], inp: dict[str, Any]) -> tuple[list[tuple[Any, ...]], str]:
    cur = inp.get("current")
    if isinstance(cur, dict):
        known = {"heading_deg": "heading [deg] (where the water flows to, from +x towards +y)",
                 "heading_mode": "heading mode", "mean_speed_mps": "mean speed [m/s]",
                 "peak_speed_mps": "peak speed [m/s]", "variation": "slow variation (share of the mean speed)",
                 "periods_s": "periods of the variation [s]"}
        rows: list[tuple[Any, ...]] = [(label, _nr(cur.get(k))) for k, label in known.items()]
        rows += [(k, v) for k, v in cur.items() if k not in known]
        return rows, ""
    uw = summary.get("underwater") if isinstance(summary.get("underwater"), dict) else {}
    pc = uw.get("plant_config") if isinstance(uw.get("plant_config"), dict) else {}
    notes = pc.get("notes") if isinstance(pc.get("notes"), dict) else {}
    c = pc.get("current") if isinstance(pc.get("current"), dict) else {}
    if "current_mean_speed_mps" in notes or c:
        h = notes.get("current_heading_rad")
        return [("heading [deg]", _nr(math.degrees(h) if isinstance(h, (int, float)) else None)),
                ("heading mode", Raw(NOT_RECORDED)), ("mean speed [m/s]", _nr(notes.get("current_mean_speed_mps"))),
                ("variation", _nr(c.get("variation")))], " (read from the underwater plant's configuration)"
    return [("current", Raw(NOT_RECORDED))], ""


def _inputs_section(summary: dict[str, Any]) -> str:
    inp = _inputs(summary)
    m = mission_identity(summary)
    sha = short_sha(m.get("sha256")) if m.get("sha256") else Raw(
        NOT_RECORDED + (f" (the file now: {short_sha(m['sha256_now'])})" if m.get("sha256_now") else ""))
    out = ["<h2 id='inputs'>Inputs</h2>"]
    rows: list[tuple[Any, ...]] = [
        ("mission", _nr(m.get("name"))), ("mission file", Raw(code(m["file"])) if m.get("file") else Raw(NOT_RECORDED)),
        ("mission file SHA-256", sha),
        ("φ (space)", Raw(f"<code class='formula'>{esc(short_numbers(inp['spec']))}</code>") if inp.get("spec")
         else Raw(NOT_RECORDED)),
        ("φ_uw (underwater: intervals × Δt*/Δt)", Raw(f"<code class='formula'>{esc(short_numbers(inp['spec_underwater']))}"
                                                      "</code>") if inp.get("spec_underwater") else Raw(NOT_RECORDED)),
        ("time scale of φ_uw (Δt*/Δt, underwater/space)", _nr(inp.get("time_scale"))),
        ("disturbance scale S asked for", _nr(inp.get("disturbance_scale", summary.get("disturbance_scale")))),
        ("disturbance calibrated in closed loop (tolerance)",
         Raw(f"{fmt(inp.get('calibrated'))} ({fmt(inp.get('calibration_tol'))})") if "calibrated" in inp
         else Raw(NOT_RECORDED)),
        ("seed", _nr(inp.get("seed", summary.get("seed")))),
        ("pre-roll [s]", _nr(summary.get("preroll_s"))),
        ("plan", Raw(code(summary["plan_source"])) if summary.get("plan_source") else
         "planned in this job" if "plan_source" in summary else Raw(NOT_RECORDED)),
        ("plan certified", _nr(summary.get("plan_certified"))),
        ("spaceval version of the run", _nr(inp.get("spaceval_version"))),
    ]
    out.append(table(rows, ("input", "value"), row_header=True))
    regions = inp.get("regions")
    out.append("<h3>Regions</h3>")
    if isinstance(regions, dict) and regions:
        rrows = []
        for name, r in regions.items():
            r = r if isinstance(r, dict) else {}
            other = {k: v for k, v in r.items() if k not in ("dims", "lower", "upper") and v not in ("", None, [], {})}
            rrows.append((name, ", ".join(map(str, r.get("dims") or [])) or Raw(NOT_RECORDED), _nr(r.get("lower")),
                          _nr(r.get("upper")),
                          Raw(esc(short_numbers(", ".join(f"{k}: {v}" for k, v in other.items())))) if other else "—"))
        out.append(table(rrows, ("region", "dimensions", "lower", "upper", "other conditions"), row_header=True))
    else:
        out.append(f"<p>{NOT_RECORDED}</p>")
    out.append("<h3>Disturbance: asked for and delivered</h3>")
    drows = []
    for role, run in _runs(summary):
        d = run.get("delivered") if isinstance(run.get("delivered"), dict) else None
        if d is None:
            drows.append((role, _nr(inp.get("disturbance_scale", summary.get("disturbance_scale"))),
                          Raw(NOT_RECORDED), Raw(NOT_RECORDED), Raw(NOT_RECORDED), Raw(NOT_RECORDED)))
            continue
        per = d.get("per_axis") or {}
        peak = d.get("peak") or {}
        axes = Raw(", ".join(f"{AXIS_HTML.get(a, esc(a))} {fmt(per[a], 3)}" for a in AXES if a in per)
                   or NOT_RECORDED)
        peaks = Raw(", ".join(f"{AXIS_HTML.get(a, esc(a))} {fmt(peak[a], 3)} {UNIT[a]}" for a in AXES if a in peak)
                    or NOT_RECORDED)
        cal = d.get("calibrated")
        iters = d.get("iterations") or []
        calib = ("—" if cal is None else ("yes" if cal else "no")) + (f" ({len(iters)} iterations)" if iters else "")
        drows.append((role, _nr(d.get("requested")), _nr(d.get("delivered")), axes, peaks,
                      Raw(f"{fmt(d.get('peak_time_s'))} s on {esc(d.get('peak_axis'))}; calibrated: {esc(calib)}"
                          + (f"; tolerance {fmt(d.get('tolerance'))}" if d.get("tolerance") is not None else ""))))
    if drows:
        out.append("<p class='note'>S is the peak of the true external disturbance over the mission in units of "
                   "α*·D̄ (the largest axis); delivered is what the plant applied, per axis |d_true,j| / (α*·D̄_j).</p>")
        out.append(table(drows, ("run", "S asked for", "S delivered", "per axis (delivered / α*·D̄)", "peak [N, N·m]",
                                 "peak at"), row_header=True))
    crows, note = _current(summary, inp)
    out.append(f"<h3>Water current{esc(note)}</h3>" + table(crows, ("current", "value"), row_header=True))
    search = summary.get("current_search")
    if isinstance(search, list) and search:
        out.append("<p>Adversarial heading search (each heading flown at the delivered S, the lowest executed ρ "
                   "kept):</p>"
                   + table([(s.get("heading_deg"), s.get("rho"), s.get("delta"), Raw(_verdict_span(s.get("verdict"))),
                             _nr(s.get("delivered")))
                            for s in search if isinstance(s, dict)],
                           ("heading [deg]", "ρ executed", "δ", "verdict", "S delivered")))
    out.append(_provenance(summary, inp))
    return "\n".join(out)


def _provenance(summary: dict[str, Any], inp: dict[str, Any]) -> str:
    """What flew: each run's controller (entry, module file and hash, version, parameters) and the platforms."""
    out = ["<h3>Controllers</h3>"]
    ctl = inp.get("controllers") if isinstance(inp.get("controllers"), dict) else {}
    rows = []
    for role in ("underwater", "space"):
        run = summary.get(role) if isinstance(summary.get(role), dict) else None
        c = ctl.get(role) or (run or {}).get("controller")
        if run is None and not c:
            continue
        if not c:
            rows.append((role, Raw(NOT_RECORDED), "—", "—", "—", "—"))
            continue
        params = ", ".join(f"{k}={v}" for k, v in (c.get("params") or {}).items()) or "—"
        rows.append((role, _nr(c.get("entry")), Raw(code(c["file"])) if c.get("file") else Raw(NOT_RECORDED),
                     short_sha(c.get("sha256")), _nr(c.get("version")), params))
    out.append(table(rows, ("run", "entry", "module file", "SHA-256", "version", "parameters"), row_header=True)
               if rows else f"<p>{NOT_RECORDED}</p>")
    out.append("<h3>Platforms</h3>")
    plats = inp.get("platforms") if isinstance(inp.get("platforms"), dict) else summary.get("platforms") or {}
    prow = [(role, _nr(p.get("name")), Raw(code(p["file"])) if p.get("file") else Raw(NOT_RECORDED),
             short_sha(p.get("sha256")), "shipped" if p.get("shipped") else "user file")
            for role, p in plats.items() if isinstance(p, dict)]
    out.append(table(prow, ("role", "name", "file", "SHA-256", "origin"), row_header=True)
               if prow else f"<p>{NOT_RECORDED}</p>")
    return "\n".join(out)


def _metrics_section(summary: dict[str, Any]) -> str:
    runs = _runs(summary)
    if not runs:
        return ""
    rho = summary.get("rho")

    def col(f: Any) -> list[Any]:
        return [f(r) for _, r in runs]

    def get(*keys: str) -> Any:
        def f(r: dict[str, Any]) -> Any:
            v: Any = r
            for k in keys:
                v = v.get(k) if isinstance(v, dict) else None
            return _nr(v)
        return f

    def delta_where(r: dict[str, Any]) -> Any:
        dd = r.get("delta_detail") or {}
        return Raw(f"{esc(dd.get('dim'))} at t = {fmt(dd.get('time'))} s") if dd else Raw(NOT_RECORDED)

    def per_dim(r: dict[str, Any]) -> Any:
        pd = (r.get("delta_detail") or {}).get("per_dim") or {}
        return Raw(", ".join(f"{esc(k)} {fmt(v, 3)}" for k, v in pd.items()) or NOT_RECORDED)

    def exceed(r: dict[str, Any]) -> Any:
        if r.get("first_exceedance_s") is None:
            return "never" if r.get("disturbance_within_bounds") else Raw(NOT_RECORDED)
        return Raw(f"t = {fmt(r['first_exceedance_s'])} s on {esc(r.get('first_exceedance_axis'))}")

    def min_inside(r: dict[str, Any]) -> Any:
        fi = (r.get("disturbance") or {}).get("fraction_inside") or {}
        return _nr(min(fi.values()) if fi else None)

    def sp_eq(r: dict[str, Any]) -> Any:
        if "space_equivalent_disturbance" not in r:
            return "—"
        pr = (r.get("space_equivalent_disturbance") or {}).get("peak_ratio") or {}
        return _nr(max(pr.values()) if pr else None)

    rows: list[tuple[Any, ...]] = [
        ("platform", *col(get("platform"))), ("plant", *col(get("plant"))),
        ("verdict", *col(lambda r: Raw(_verdict_span(r.get("verdict"))))),
        ("reason code", *col(lambda r: Raw(code(r["reason_code"])) if r.get("reason_code") else Raw(NOT_RECORDED))),
        ("δ [m or rad] (max L∞ deviation from the plan)", *col(get("delta"))),
        ("δ is reached", *col(delta_where)), ("δ per dimension", *col(per_dim)),
        ("ρ* of the plan", *[_nr(rho)] * len(runs)),
        ("ρ executed (plant rate)", *col(get("robustness"))), ("ρ executed (knots)", *col(get("robustness_knots"))),
        ("satisfaction", *col(get("satisfaction"))),
        ("d̂ inside α*·D throughout", *col(get("disturbance_within_bounds"))),
        ("d̂ first leaves α*·D", *col(exceed)), ("least fraction of time inside (over the axes)", *col(min_inside)),
    ]
    rows += [(Raw(f"d̂ peak |{AXIS_HTML[a]}| / (α*·D̄)"), *col(get("disturbance", "peak_ratio", a))) for a in AXES]
    rows += [
        ("space-equivalent d̂ peak / α*·D̄_sp (information)", *col(sp_eq)),
        ("controller steps", *col(get("solver", "steps"))), ("solve time median [ms]", *col(get("solver", "median_ms"))),
        ("solve time p99 [ms]", *col(get("solver", "p99_ms"))), ("fallbacks (failed QPs)", *col(get("solver", "fallbacks"))),
        ("restarts", *col(get("solver", "restarts"))),
        ("real-time factor", *col(get("realtime_factor"))), ("wall time [s]", *col(get("wall_time_s"))),
    ]
    return ("<h2 id='metrics'>Per-run metrics</h2>"
            + table(rows, ("quantity", *[f"{role} ({r.get('platform')})" for role, r in runs]), row_header=True))


def _paper_section(summary: dict[str, Any]) -> str:
    ok, why = paper_mission(summary)
    if not ok:
        return (f"<p class='note' id='paper'>No comparison with the paper's numbers: {esc(why)}. The paper reports "
                "only its own two missions (docs/report.md).</p>")
    paper = PAPER[mission_identity(summary)["name"]]
    uw = summary.get("underwater") or {}
    sp = summary.get("space") or {}
    rows = [
        ("α*", paper.get("alpha"), summary.get("alpha")), ("ρ of the plan", paper.get("rho"), summary.get("rho")),
        ("t_f space [s]", paper.get("t_f_space"), summary.get("t_f_space")),
        ("t_f underwater [s]", paper.get("t_f_underwater"), summary.get("t_f_underwater")),
        ("speed-up", paper.get("speedup"), summary.get("speedup")),
        ("δ underwater", paper.get("delta_underwater"), uw.get("delta")),
        ("δ space", paper.get("delta_space"), sp.get("delta")),
        ("disturbances inside α*·D underwater", True, uw.get("disturbance_within_bounds")),
        ("disturbances inside α*·D space", True, sp.get("disturbance_within_bounds")),
    ]
    return ("<h2 id='paper'>Paper versus this run</h2>" + table(rows, ("quantity", "paper", "this run"), row_header=True)
            + f"<p class='note'>Shown because {esc(why)}. The paper's numbers come from hardware (BlueROV2, ATMOS) and "
            "Basilisk; here every platform is a simulated plant that differs from the controllers' models. See "
            "docs/validation.md and docs/planner.md for why α*, the durations and δ differ.</p>")


def _supervisor_section(summary: dict[str, Any]) -> str:
    """A live run's robot, how it ended and the safety supervisor's events (``spaceval fly``)."""
    events = summary.get("supervisor_events")
    if events is None:
        return ""
    st = summary.get("stopped")
    out = [f"<h2 id='live'>Live run on <code>{esc(summary.get('robot'))}</code></h2>",
           "<p>" + ("The mission finished." if st is None else
                    f"<b>Stopped</b> at t = {fmt(st.get('t'))} s ({esc(st.get('cause'))}): "
                    f"{esc(st.get('detail'))}; zero setpoints sent first.") + "</p>"]
    if events:
        out.append(table([(e.get("t"), e.get("cause"), e.get("detail")) for e in events],
                         ("t [s]", "supervisor event", "detail")))
    else:
        out.append("<p>No supervisor event.</p>")
    link = summary.get("link") or {}
    if link.get("turnaround_median_ms") is not None:
        out.append(f"<p class='note'>Odometry → setpoint: median {fmt(link.get('turnaround_median_ms'))} ms, "
                   f"p99 {fmt(link.get('turnaround_p99_ms'))} ms ({esc(link.get('setpoints'))} setpoints).</p>")
    return "\n".join(out)


def _recording_section(summary: dict[str, Any]) -> str:
    """The recorded run's inputs: topics with rates and clock corrections, gaps, what was done to the data."""
    rec = summary.get("recording")
    if not rec:
        return ""
    role = "underwater" if isinstance(summary.get("underwater"), dict) else "space"
    gaps = (summary.get(role) or {}).get("gaps") or {}
    out = [f"<h2 id='recording'>Recording</h2><p><code>{esc(rec.get('file'))}</code> ({esc(rec.get('format'))})</p>"]
    rows = [(r, t.get("source"), t.get("samples"), t.get("period_s"), t.get("clock_offset_s"), t.get("gaps"),
             t.get("gap_time_s"), t.get("longest_interval_s")) for r, t in (rec.get("topics") or {}).items()]
    if rows:
        out.append(table(rows, ("signal", "source", "samples", "period [s]", "clock correction [s]", "gaps",
                                "gap time [s]", "longest interval [s]")))
    if gaps:
        out.append(f"<p>Longest pose interval {fmt(gaps.get('longest_pose_interval_s'))} s: the robot could leave "
                   f"the observed path by up to {fmt(gaps.get('hidden_excursion_max'))} "
                   f"({esc(gaps.get('hidden_excursion_dim'))}); gaps up to {fmt(gaps.get('admissible_gap_s'))} s "
                   "cannot hide a violation of this run's margin (docs/judge.md).</p>")
    listed = rec.get("gaps") or []
    if listed:
        out.append(f"<p>{esc(rec.get('gaps_total'))} gaps (the {len(listed)} longest listed):</p>")
        out.append(table([(g.get("role"), g.get("start_s"), g.get("end_s"), g.get("length_s")) for g in listed],
                         ("signal", "from [s]", "to [s]", "length [s]")))
    notes = rec.get("notes") or []
    if notes:
        out.append("<ul>" + "".join(f"<li>{esc(n)}</li>" for n in notes) + "</ul>")
    judged = summary.get("judged")
    if isinstance(judged, dict) and judged:
        out.append("<h3>How it was judged</h3>" + table([(k, Raw(esc(short_numbers(str(v)))) if not isinstance(
            v, (int, float, bool)) or v is None else v) for k, v in judged.items()], ("option", "value"),
            row_header=True))
    return "\n".join(out)


def _figures_section(summary: dict[str, Any], plots: dict[str, list[Plot]] | None) -> str:
    if not plots:
        return f"<h2 id='figures'>Figures</h2><p>{NOT_RECORDED} (this report was written without its run logs)</p>"
    out = ["<h2 id='figures'>Figures</h2>",
           "<p class='note'>Interactive: drag to zoom (or rotate the 3-D view), double-click to reset, hover for "
           "values, click a legend entry to hide a trace. Every trace is decimated to at most 2000 points, keeping "
           "each stretch's minimum and maximum.</p>"]
    for p in plots.get("paths", []):
        out.append(figure(p.figure, p.id, p.caption, kind=p.kind))
    for role in ("underwater", "space"):
        figs = plots.get(role)
        if not figs:
            continue
        run = summary.get(role) if isinstance(summary.get(role), dict) else {}
        out.append(f"<h3 id='figures-{role}'>{ROLE_TITLE[role]} ({esc(run.get('platform'))}): "
                   f"{_verdict_span(run.get('verdict'))}</h3>")
        for p in figs:
            out.append(figure(p.figure, p.id, p.caption, kind=p.kind))
    return "\n".join(out)


def _files_section(summary: dict[str, Any], extra: dict[str, str]) -> str:
    files = list(summary.get("files") or [])
    if not files and not extra:
        return ""
    caps = {f: c for c, f in extra.items()}
    items = "".join(f"<li><a href='{esc(f)}'><code>{esc(f)}</code></a>"
                    + (f" — {esc(caps[f])}" if f in caps else "") + "</li>"
                    for f in dict.fromkeys([*files, *extra.values()]))
    return ("<h2 id='files'>Files</h2><p class='note'>Beside this report in its directory (this page needs none of "
            "them: its figures are embedded).</p><ul>" + items + "</ul>")


def _toc(summary: dict[str, Any], paper: bool) -> str:
    links = [("verdict", "Verdict"), ("claim", "Claim"), ("inputs", "Inputs"), ("metrics", "Metrics")]
    if paper:
        links.append(("paper", "Paper"))
    links.append(("figures", "Figures"))
    if summary.get("recording"):
        links.append(("recording", "Recording"))
    if summary.get("supervisor_events") is not None:
        links.append(("live", "Live run"))
    links.append(("files", "Files"))
    return "<nav class='toc'>" + "".join(f"<a href='#{i}'>{t}</a>" for i, t in links) + "</nav>"


def render_report(summary: dict[str, Any], plots: dict[str, list[Plot]] | None = None,
                  files: dict[str, str] | None = None) -> str:
    """The report's HTML text (module docstring): ``plots`` from
    :func:`spaceval.report.interactive.report_plots`; ``files``: caption → file name of extra files beside it."""
    name = mission_identity(summary).get("name") or "?"
    recorded = bool(summary.get("recording"))
    live = summary.get("supervisor_events") is not None
    kind = "Recorded run" if recorded else "Live run" if live else "Validation"
    roles = [r for r, _ in _runs(summary)]
    head = (f"<h1>{kind} of <code>{esc(name)}</code>"
            + (" on the space platform" if roles == ["space"] else "") + "</h1>"
            + f"<p class='note'>α* = {fmt(summary.get('alpha'))}, ρ* = {fmt(summary.get('rho'))}"
            + (f", t_f {fmt(summary.get('t_f_space'))} s (space) → {fmt(summary.get('t_f_underwater'))} s "
               "(underwater)" if summary.get("t_f_underwater") is not None else "") + ".</p>")
    paper = paper_mission(summary)[0]
    parts = [head, _toc(summary, paper), _verdict_section(summary), _claim_section(summary), _inputs_section(summary),
             _metrics_section(summary), _paper_section(summary), _figures_section(summary, plots),
             _supervisor_section(summary), _recording_section(summary), _files_section(summary, files or {})]
    footer = (f"Report written by spaceval {esc(spaceval_version())}. A standalone file: "
              + ("plotly.js is embedded and " if plots else "") + "nothing is fetched from the network; open it in any "
              "browser, offline.")
    return page(f"spaceval — {kind.lower()} of {name}", parts, figures=bool(plots), footer=footer)


def write_report(summary: dict[str, Any], figures: dict[str, str], out_dir: str | Path,
                 plots: dict[str, list[Plot]] | None = None) -> Path:
    """Write ``index.html`` into ``out_dir`` (atomically); ``figures`` maps a caption to an extra file in
    ``out_dir`` (listed, not embedded); ``plots``: the interactive figures."""
    return write_page(Path(out_dir) / "index.html", render_report(summary, plots, figures))


def run_plots(mission: Any, plan_t: Any, plan_pose: Any, runs: Sequence[tuple[Any, Any, Any]],
              summary: dict[str, Any] | None = None) -> dict[str, list[Plot]]:
    """:func:`~spaceval.report.interactive.report_plots` of runs given as (scenario, log, verdict)."""
    from spaceval.report.interactive import report_plots, run_data

    s = (summary or {}).get("disturbance_scale")
    data = {sc.role: run_data(sc, log, v, scale=s) for sc, log, v in runs}
    return report_plots(mission, plan_t, plan_pose, data, summary)
