"""The HTML report of a validation run: verdict, paper-versus-run table, figures, files."""

from __future__ import annotations

import html
from pathlib import Path
from typing import Any

# The paper's headline numbers (its Sec. VII results), keyed by mission name.
PAPER = {
    "planar": {"alpha": 1.31, "t_f_space": 75.0, "t_f_underwater": 65.5, "speedup": 1.15, "rho": 0.25,
               "delta_underwater": 0.11, "delta_space": 0.10},
    "inspection3d": {"alpha": 1.61, "t_f_space": 90.0, "t_f_underwater": 80.4, "speedup": 1.11,
                     "rho": 0.19, "delta_underwater": 0.13, "delta_space": 0.05},
}

_CSS = """
body{font-family:system-ui,sans-serif;max-width:1200px;margin:2em auto;color:#222}
h1{font-size:1.5em} table{border-collapse:collapse;margin:1em 0} td,th{border:1px solid #ccc;padding:4px 10px}
th{background:#f4f4f4;text-align:left} .PASS{color:#0a0;font-weight:bold} .FAIL{color:#c00;font-weight:bold}
.INCONCLUSIVE{color:#c70;font-weight:bold}
img{max-width:100%;border:1px solid #ddd;margin:0.5em 0} code{background:#f4f4f4;padding:1px 4px}
.note{color:#555;font-size:0.9em}
"""


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    return html.escape(str(v))


def _table(rows: list[tuple[Any, ...]], header: tuple[str, ...]) -> str:
    out = ["<table><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr>"]
    for r in rows:
        out.append("<tr>" + "".join(f"<td>{_fmt(c)}</td>" for c in r) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def write_report(summary: dict[str, Any], figures: dict[str, str], out_dir: str | Path) -> Path:
    """Write ``index.html`` into ``out_dir``; ``figures`` maps a caption to a file name in ``out_dir``."""
    uw, sp = summary["underwater"], summary["space"]
    if uw is None:  # a recorded run of the space platform alone (spaceval judge)
        return _write_space_only(summary, figures, out_dir)
    paper = PAPER.get(summary.get("mission", ""), {})
    verdict = uw["verdict"]
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>spaceval — {html.escape(summary['mission'])}"
             f"</title><style>{_CSS}</style></head><body>",
             f"<h1>Validation of <code>{html.escape(summary['mission'])}</code></h1>",
             f"<p>Underwater verdict: <span class='{verdict}'>{verdict}</span> — "
             + ("the underwater run satisfied φ_uw with estimated disturbances inside α*·D_uw: evidence that the "
                "space mission succeeds under α*·D_sp." if verdict == "PASS" else
                "the underwater run is <b>not</b> evidence of space operation: "
                + html.escape(uw.get("reason", "")))
             + "</p>",
             "<p>Space run: not run.</p>" if sp is None else
             f"<p>Space run (reference platform): φ_sp {sp.get('satisfaction', 'satisfied' if sp['satisfied'] else 'violated')}, "
             f"disturbances {'inside' if sp['disturbance_within_bounds'] else 'outside'} α*·D_sp "
             f"(verdict <span class='{sp['verdict']}'>{sp['verdict']}</span>).</p>"]
    sp = sp or {}
    rows = [
        ("α*", paper.get("alpha"), summary["alpha"]),
        ("ρ of the plan", paper.get("rho"), summary["rho"]),
        ("t_f space [s]", paper.get("t_f_space"), summary.get("t_f_space")),
        ("t_f underwater [s]", paper.get("t_f_underwater"), summary.get("t_f_underwater")),
        ("speed-up", paper.get("speedup"), summary.get("speedup")),
        ("δ underwater", paper.get("delta_underwater"), uw["delta"]),
        ("δ space", paper.get("delta_space"), sp.get("delta")),
        ("ρ executed underwater (plant rate)", None, uw["robustness"]),
        ("ρ executed space (plant rate)", None, sp.get("robustness")),
        ("disturbances inside α*·D underwater", True, uw["disturbance_within_bounds"]),
        ("disturbances inside α*·D space", True, sp.get("disturbance_within_bounds")),
    ]
    parts.append("<h2>Paper versus this run</h2>")
    parts.append(_table(rows, ("quantity", "paper", "this run")))
    parts.append("<p class='note'>The paper's numbers come from hardware (BlueROV2, ATMOS) and Basilisk; here "
                 "every platform is a simulated plant that differs from the controllers' models. See "
                 "docs/planner.md for why α*, the durations and δ differ.</p>")
    for name, run in (("underwater", uw), ("space", sp)):
        if not run:
            continue
        parts.append(f"<h2>{name.capitalize()} run</h2>")
        per_axis = run.get("disturbance", {})
        drows = [(a, per_axis.get("fraction_inside", {}).get(a), per_axis.get("peak_ratio", {}).get(a))
                 for a in ("Fx", "Fy", "Fz", "tx", "ty", "tz")]
        parts.append(_table([("verdict", run["verdict"]), ("δ", run["delta"]), ("ρ executed (plant rate)",
                                                                              run["robustness"]),
                             ("ρ executed (knots)", run.get("robustness_knots")),
                             ("φ satisfied", run["satisfied"]),
                             ("first exceedance [s]", run["first_exceedance_s"]),
                             ("plant", run.get("plant_description", run.get("plant")))], ("", "")))
        parts.append(_table(drows, ("axis", "fraction of time inside α*·D", "peak |d̂| / (α*·D̄)")))
    parts.append(_provenance_section(summary, uw, sp))
    parts.append(_supervisor_section(summary))
    rec = summary.get("recording")
    if rec:
        parts.append(_recording_section(rec, uw.get("gaps") or {}))
    for caption, fname in figures.items():
        parts.append(f"<h3>{html.escape(caption)}</h3><img src='{html.escape(fname)}' alt='{html.escape(caption)}'>")
    parts.append("<h2>Files</h2><ul>" + "".join(f"<li><code>{html.escape(f)}</code></li>"
                                                  for f in summary.get("files", [])) + "</ul>")
    parts.append("</body></html>")
    p = Path(out_dir) / "index.html"
    p.write_text("\n".join(parts), encoding="utf-8")
    return p


def _supervisor_section(summary: dict[str, Any]) -> str:
    """A live run's robot, how it ended and the safety supervisor's events (``spaceval fly``)."""
    events = summary.get("supervisor_events")
    if events is None:
        return ""
    st = summary.get("stopped")
    out = [f"<h2>Live run on <code>{html.escape(str(summary.get('robot')))}</code></h2>",
           "<p>" + ("The mission finished." if st is None else
                    f"<b>Stopped</b> at t = {_fmt(st.get('t'))} s ({html.escape(str(st.get('cause')))}): "
                    f"{html.escape(str(st.get('detail')))}; zero setpoints sent first.") + "</p>"]
    out.append(_table([(e.get("t"), e.get("cause"), e.get("detail")) for e in events],
                      ("t [s]", "supervisor event", "detail")))
    link = summary.get("link") or {}
    if link.get("turnaround_median_ms") is not None:
        out.append(f"<p class='note'>Odometry → setpoint: median {_fmt(link.get('turnaround_median_ms'))} ms, "
                   f"p99 {_fmt(link.get('turnaround_p99_ms'))} ms ({link.get('setpoints')} setpoints).</p>")
    return "\n".join(out)


def _short(sha: Any) -> str:
    return f"{sha[:12]}…" if isinstance(sha, str) and sha else "—"


def _provenance_section(summary: dict[str, Any], uw: dict[str, Any], sp: dict[str, Any]) -> str:
    """What flew: each platform (name, file, SHA-256) and each run's controller (entry, module file and hash,
    version, parameters)."""
    out = ["<h2>What flew</h2>"]
    plats = summary.get("platforms") or {}
    if plats:
        out.append(_table([(role, p.get("name"), p.get("file"), _short(p.get("sha256")),
                            "shipped" if p.get("shipped") else "user file")
                           for role, p in plats.items() if p],
                          ("platform", "name", "file", "SHA-256", "")))
    rows = []
    for role, run in (("underwater", uw), ("space", sp)):
        c = (run or {}).get("controller")
        if not c:
            continue
        params = ", ".join(f"{k}={v}" for k, v in (c.get("params") or {}).items()) or "—"
        rows.append((role, c.get("entry"), c.get("file"), _short(c.get("sha256")), c.get("version"), params))
    if rows:
        out.append(_table(rows, ("controller", "entry", "module file", "SHA-256", "version", "parameters")))
    return "\n".join(out) if len(out) > 1 else ""


def _recording_section(rec: dict[str, Any], gaps: dict[str, Any]) -> str:
    """The recorded run's inputs: topics with rates and clock corrections, gaps, what was done to the data."""
    out = [f"<h2>Recording</h2><p><code>{html.escape(str(rec.get('file')))}</code> ({html.escape(str(rec.get('format')))})"
           "</p>"]
    rows = [(role, t.get("source"), t.get("samples"), t.get("period_s"), t.get("clock_offset_s"), t.get("gaps"),
             t.get("gap_time_s"), t.get("longest_interval_s")) for role, t in rec.get("topics", {}).items()]
    out.append(_table(rows, ("signal", "source", "samples", "period [s]", "clock correction [s]", "gaps",
                             "gap time [s]", "longest interval [s]")))
    if gaps:
        out.append(f"<p>Longest pose interval {_fmt(gaps.get('longest_pose_interval_s'))} s: the robot could leave "
                   f"the observed path by up to {_fmt(gaps.get('hidden_excursion_max'))} "
                   f"({html.escape(str(gaps.get('hidden_excursion_dim')))}); gaps up to "
                   f"{_fmt(gaps.get('admissible_gap_s'))} s cannot hide a violation of this run's margin "
                   "(docs/judge.md).</p>")
    listed = rec.get("gaps", [])
    if listed:
        out.append(f"<p>{rec.get('gaps_total')} gaps (the {len(listed)} longest listed):</p>")
        out.append(_table([(g["role"], g["start_s"], g["end_s"], g["length_s"]) for g in listed],
                          ("signal", "from [s]", "to [s]", "length [s]")))
    notes = rec.get("notes", [])
    if notes:
        out.append("<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in notes) + "</ul>")
    return "\n".join(out)


def _write_space_only(summary: dict[str, Any], figures: dict[str, str], out_dir: str | Path) -> Path:
    sp = summary["space"]
    verdict = sp["verdict"]
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>spaceval — {html.escape(summary['mission'])}"
             f"</title><style>{_CSS}</style></head><body>",
             f"<h1>Recorded run of <code>{html.escape(summary['mission'])}</code> on the space platform</h1>",
             f"<p>Verdict: <span class='{verdict}'>{verdict}</span>"
             + (" — φ_sp satisfied with estimated disturbances inside α*·D_sp." if verdict == "PASS" else
                " — " + html.escape(sp.get("reason", ""))) + "</p>",
             _table([("α*", summary["alpha"]), ("ρ of the plan", summary["rho"]), ("δ", sp["delta"]),
                     ("ρ executed (samples)", sp["robustness"]), ("ρ executed (knots)", sp.get("robustness_knots")),
                     ("φ satisfied", sp["satisfied"]), ("disturbances inside α*·D", sp["disturbance_within_bounds"]),
                     ("first exceedance [s]", sp["first_exceedance_s"])], ("", ""))]
    parts.append(_supervisor_section(summary))
    if summary.get("recording"):
        parts.append(_recording_section(summary["recording"], sp.get("gaps") or {}))
    for caption, fname in figures.items():
        parts.append(f"<h3>{html.escape(caption)}</h3><img src='{html.escape(fname)}' alt='{html.escape(caption)}'>")
    parts.append("</body></html>")
    p = Path(out_dir) / "index.html"
    p.write_text("\n".join(parts), encoding="utf-8")
    return p
