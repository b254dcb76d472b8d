"""The campaign's ``index.html``: one standalone interactive page (plotly.js embedded, no network).

:func:`render_campaign` builds it from the campaign's ``summary.json`` (:func:`spaceval.campaign.summary.summarise`),
its rows (``runs.parquet``), its manifest (``campaign.json``) and the worst runs with their re-creating commands
and reports; :func:`spaceval.campaign.summary.write_index` writes it atomically. Sections (docs/report.md): the
headline rates with their 95 % intervals; the campaign's inputs; the confusion matrix (underwater verdict against
the space run's satisfaction of φ) as a table and a heat map; the rates by disturbance-scale bin and by injected
fault (tables and bar charts with the intervals); the estimators' fault detection and how the faults were
matched (the α ratios of both robots); the sampling design and the rates re-weighted to the uniform scale (for a
weighted design); the misses by cause (overall and within the premise, by verdict reason and profile); every
run's verdicts and robustness against its disturbance scale (hover: the run id); the worst runs with links to
their full reports and row files.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.report.page import (
    NOT_RECORDED,
    Raw,
    code,
    esc,
    figure,
    fmt,
    page,
    short_sha,
    spaceval_version,
    table,
)

VERDICTS = ("PASS", "FAIL", "UNDECIDED")
SATISFACTIONS = ("satisfied", "violated", "boundary")
VERDICT_COLORS = {"PASS": "#2ca02c", "FAIL": "#d62728", "UNDECIDED": "#7f7f7f"}


def fmt_rate(r: dict[str, Any] | None, bound: bool = False) -> str:
    """k/n = estimate (95 % CI lo–hi), with ``bound`` the one-sided 95 % upper bound too; n/a without a run in the
    condition."""
    if not r or r.get("estimate") is None:
        return "n/a (no run in the condition)"
    lo, hi = r["ci95"]
    up = f"; one-sided upper bound {r['upper95']:.4f}" if bound and r.get("upper95") is not None else ""
    return f"{r['k']}/{r['n']} = {r['estimate']:.3f} (95 % CI {lo:.3f}–{hi:.3f}{up})"


def fmt_weighted(r: dict[str, Any] | None) -> str:
    """A weighted rate: estimate over n runs (n_eff, 95 % CI, one-sided upper bound)."""
    if not r or r.get("estimate") is None:
        return "n/a (no run in the condition)"
    lo, hi = r["ci95"]
    return (f"{r['estimate']:.4f} over {r['n']} runs (Kish n_eff {r['n_eff']:.0f}; 95 % CI {lo:.4f}–{hi:.4f}; "
            f"one-sided upper bound {r['upper95']:.4f})")


def _layout(fig: Any, title: str, height: int) -> Any:
    fig.update_layout(title={"text": title, "x": 0.01, "xanchor": "left", "font": {"size": 15}}, height=height,
                      template="none", plot_bgcolor="white", paper_bgcolor="white",
                      font={"family": "system-ui, sans-serif", "size": 12, "color": "#2a3f5f"},
                      margin={"l": 70, "r": 20, "t": 70, "b": 60},
                      legend={"orientation": "h", "yanchor": "bottom", "y": 1.0, "x": 1.0, "xanchor": "right"})
    grid = {"gridcolor": "#e8e8e8", "zerolinecolor": "#c8c8c8", "linecolor": "#bbb", "showline": True}
    fig.update_xaxes(**grid)
    fig.update_yaxes(**grid)
    return fig


def confusion_figure(conf: dict[str, dict[str, int]]) -> Any:
    import plotly.graph_objects as go

    z = [[int(conf.get(v, {}).get(s, 0)) for s in SATISFACTIONS] for v in VERDICTS]
    fig = go.Figure(go.Heatmap(z=z, x=[f"space {s}" for s in SATISFACTIONS], y=[f"underwater {v}" for v in VERDICTS],
                               colorscale="Blues", text=z, texttemplate="%{text}", showscale=False,
                               hovertemplate="%{y}, %{x}: %{z} runs<extra></extra>"))
    fig.update_yaxes(autorange="reversed")
    _layout(fig, "Confusion matrix: underwater verdict against the space run's outcome", 360)
    fig.update_layout(margin={"l": 150})
    return fig


def _rate_bars(labels: Sequence[str], groups: Sequence[dict[str, Any]], title: str, xtitle: str) -> Any:
    import plotly.graph_objects as go

    fig = go.Figure()
    for key, name, color in (("false_evidence_rate", "false evidence: P(space violated | underwater PASS)", "#d62728"),
                             ("miss_rate", "miss: P(underwater FAIL | space satisfied)", "#1f77b4")):
        est, lo, hi, text = [], [], [], []
        for g in groups:
            r = g.get(key) or {}
            e = r.get("estimate")
            est.append(e)
            ci = r.get("ci95") or [None, None]
            lo.append(None if e is None else e - ci[0])
            hi.append(None if e is None else ci[1] - e)
            text.append(f"{r.get('k', 0)}/{r.get('n', 0)}" if e is not None else "n/a")
        fig.add_trace(go.Bar(x=list(labels), y=est, name=name, marker_color=color, text=text, textposition="outside",
                             error_y={"type": "data", "symmetric": False, "array": hi, "arrayminus": lo,
                                      "color": "#444"},
                             hovertemplate="%{x}: %{text}, %{y:.3f}<extra>" + name + "</extra>"))
    fig.update_layout(barmode="group")
    fig.update_yaxes(title_text="rate (95 % Clopper–Pearson interval)", range=[0, 1.1])
    fig.update_xaxes(title_text=xtitle)
    return _layout(fig, title, 420)


def _ok(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    return [r for r in rows if r.get("status") == "ok" and r.get("scale") is not None]


def scatter_figure(rows: Sequence[dict[str, Any]]) -> Any:
    """Each run's space robustness against its disturbance scale, coloured by its underwater verdict."""
    import plotly.graph_objects as go

    ok = _ok(rows)
    fig = go.Figure()
    for v in VERDICTS:
        sel = [r for r in ok if r.get("uw_verdict") == v]
        if not sel:
            continue
        fig.add_trace(go.Scatter(
            x=[float(r["scale"]) for r in sel], y=[_num(r.get("sp_robustness")) for r in sel], mode="markers",
            name=f"underwater {v} ({len(sel)})", marker={"color": VERDICT_COLORS[v], "size": 7, "opacity": 0.8},
            customdata=[[int(r["index"]), str(r.get("profile")), str(r.get("fault")), _num(r.get("uw_robustness"))]
                        for r in sel],
            hovertemplate=("run %{customdata[0]}: s = %{x:.3f}, %{customdata[1]}, fault %{customdata[2]}<br>"
                           "space ρ = %{y:.4g}, underwater ρ = %{customdata[3]:.4g}<extra></extra>")))
    fig.add_hline(y=0.0, line={"color": "black", "width": 1})
    fig.add_vline(x=1.0, line={"color": "black", "width": 1, "dash": "dash"})
    fig.update_xaxes(title_text="disturbance scale s (peak |d_j| / (α*·D̄_j))")
    fig.update_yaxes(title_text="executed ρ of the space run (< 0: violated)")
    return _layout(fig, "Every run: the space run's robustness against s, coloured by the underwater verdict", 460)


def robustness_figure(rows: Sequence[dict[str, Any]]) -> Any:
    import plotly.graph_objects as go

    ok = _ok(rows)
    fig = go.Figure()
    for side, color, name in (("uw", "#1f77b4", "underwater (φ_uw)"), ("sp", "#ff7f0e", "space (φ)")):
        fig.add_trace(go.Scatter(x=[float(r["scale"]) for r in ok], y=[_num(r.get(f"{side}_robustness")) for r in ok],
                                 mode="markers", name=name, marker={"color": color, "size": 6, "opacity": 0.75},
                                 customdata=[int(r["index"]) for r in ok],
                                 hovertemplate="run %{customdata}: s = %{x:.3f}, ρ = %{y:.4g}<extra>" + name + "</extra>"))
    fig.add_hline(y=0.0, line={"color": "black", "width": 1})
    fig.add_vline(x=1.0, line={"color": "black", "width": 1, "dash": "dash"})
    fig.update_xaxes(title_text="disturbance scale s")
    fig.update_yaxes(title_text="executed ρ")
    return _layout(fig, "Executed robustness of both robots against the disturbance scale", 420)


def _num(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if np.isfinite(f) else None


def _inputs(summary: dict[str, Any], manifest: dict[str, Any], rows: Sequence[dict[str, Any]]) -> str:
    opts = summary.get("options") or manifest.get("options") or {}
    first = next(iter(_ok(rows)), {})
    out = ["<h2 id='inputs'>Inputs</h2>"]
    out.append(table([
        ("mission", _nr(summary.get("mission"))),
        ("mission file", Raw(code(manifest["mission_file"])) if manifest.get("mission_file") else Raw(NOT_RECORDED)),
        ("mission file SHA-256", short_sha(manifest.get("mission_sha256"))),
        ("plan SHA-256", short_sha(manifest.get("plan_sha256"))),
        ("α*", _nr(summary.get("alpha"))), ("ρ* of the plan", _nr(summary.get("rho"))),
        ("seed", _nr(summary.get("seed"))), ("runs asked for", _nr(summary.get("runs"))),
        ("campaign identity (manifest hash)", short_sha(summary.get("manifest_hash") or manifest.get("hash"))),
        ("spaceval version of the campaign", _nr(manifest.get("spaceval"))),
        ("spaceval code SHA-256", short_sha(manifest.get("code_sha256"))),
    ], ("input", "value"), row_header=True))
    out.append("<h3>What is sampled (options)</h3>")
    out.append(table([(k, Raw(esc(", ".join(map(str, v)))) if isinstance(v, (list, tuple)) else _nr(v))
                      for k, v in opts.items()], ("option", "value"), row_header=True)
               if opts else f"<p>{NOT_RECORDED}</p>")
    prow = []
    for side, role in (("uw", "underwater"), ("sp", "space")):
        if not first:
            break
        prow.append((role, _nr(first.get(f"{side}_platform")),
                     Raw(code(first[f"{side}_platform_file"])) if first.get(f"{side}_platform_file") else Raw(NOT_RECORDED),
                     short_sha(first.get(f"{side}_platform_sha256")), _nr(first.get(f"{side}_controller")),
                     short_sha(first.get(f"{side}_controller_sha256"))))
    out.append("<h3>Platforms and controllers</h3>")
    out.append(table(prow, ("robot", "platform", "platform file", "platform SHA-256", "controller",
                            "controller file SHA-256"), row_header=True) if prow else f"<p>{NOT_RECORDED}</p>")
    ctl = summary.get("controllers") or {}
    if ctl:
        out.append("<p class='note'>Controllers named by the rows: " + esc("; ".join(
            f"{role} {', '.join(c.get('entries') or []) or 'not recorded'}" for role, c in ctl.items())) + "</p>")
    return "\n".join(out)


def _nr(v: Any) -> Any:
    return Raw(NOT_RECORDED) if v is None else v


def _group_rows(groups: Sequence[tuple[str, dict[str, Any]]]) -> list[tuple[Any, ...]]:
    return [(label, g.get("runs"), g.get("uw_pass"), g.get("sp_satisfied"), fmt_rate(g.get("false_evidence_rate")),
             fmt_rate(g.get("miss_rate"))) for label, g in groups]


_GROUP_HEADER = ("group", "runs", "underwater PASS", "space satisfied", "false evidence (95 % CI)", "miss rate (95 % CI)")


def _faults(summary: dict[str, Any]) -> str:
    f = summary.get("faults") or {}
    rows = []
    for role in ("underwater", "space"):
        x = f.get(role)
        if not isinstance(x, dict):
            continue
        d = x.get("delay") or {}
        kinds = ", ".join(f"{k} {fmt_rate(v)}" for k, v in (x.get("by_kind") or {}).items()) or "—"
        rows.append((role, x.get("injected"), fmt_rate(x.get("fraction_flagged")), x.get("already_outside_before"),
                     Raw(f"median {fmt(d.get('median_s'))} s, p90 {fmt(d.get('p90_s'))} s, max {fmt(d.get('max_s'))} s"),
                     kinds))
    if not rows:
        return ""
    return ("<h3 id='faults'>Fault detection by the estimators</h3><p class='note'>A fault is flagged when d̂ left "
            "α*·D at or after the fault's start.</p>"
            + table(rows, ("estimator", "faults injected", "flagged (95 % CI)", "outside α*·D before the fault",
                           "detection delay", "by kind"), row_header=True))


def _design(summary: dict[str, Any]) -> str:
    d = summary.get("design") or {}
    if not d:
        return ""
    w = d.get("weights") or {}
    rows = [("scale distribution", d.get("scale_distribution")),
            ("premise share (runs drawn on [0, 1])", "—" if d.get("premise_share") is None else d["premise_share"]),
            ("row weights p(s)/q(s): min, mean, max", Raw(esc(f"{fmt(w.get('min'))}, {fmt(w.get('mean'))}, "
                                                         f"{fmt(w.get('max'))}")) if w else Raw(NOT_RECORDED)),
            ("Kish effective sample size of all rows", _nr(None if not w else round(w["n_eff"], 1)))]
    out = ["<h2 id='design'>Sampling design</h2>",
           "<p class='note'>Unweighted rates are rates under the design's own distribution. A weighted design also "
           "re-weights every row to the uniform scale distribution on [0, max_scale] (Hájek estimate; Clopper–Pearson "
           "interval at Kish's effective sample size; docs/campaigns.md).</p>", table(rows, ("design", "value"),
                                                                                           row_header=True)]
    wt, wb = summary.get("weighted"), (summary.get("within_space_bounds") or {}).get("weighted")
    if wt or wb:
        out.append(table([("false evidence, all runs", fmt_weighted((wt or {}).get("false_evidence_rate"))),
                          ("miss rate, all runs", fmt_weighted((wt or {}).get("miss_rate"))),
                          ("false evidence within the premise", fmt_weighted((wb or {}).get("false_evidence_rate"))),
                          ("miss rate within the premise", fmt_weighted((wb or {}).get("miss_rate")))],
                         ("re-weighted to uniform s", "estimate"), row_header=True))
    return "\n".join(out)


CAUSE_TEXT = {"fault": "a thruster fault (outside the claim)",
              "disturbance_outside": "the disturbance was outside α*·D (s > 1, delivered > 1): the verdict did its job",
              "tether": "the tether pushed the delivered disturbance above α*·D_uw (s ≤ 1)",
              "estimate_excess": "d̂ left α*·D_uw while the true disturbance stayed inside",
              "tracking": "φ_uw lost with the true disturbance and d̂ inside α*·D_uw: the controller"}


def _misses(summary: dict[str, Any]) -> str:
    m = summary.get("misses")
    if not m:
        return ""
    out = ["<h2 id='misses'>Misses by cause</h2>",
           "<p class='note'>A miss: underwater FAIL while the space run satisfied φ. Each gets the first cause of the "
           "list that applies (docs/campaigns.md); reasons: φ_uw violated with d̂ inside, d̂ outside α*·D_uw "
           "with φ_uw satisfied, or both.</p>"]
    for key, title in (("all", "All runs"), ("within_space_bounds", "Within the premise (space d̂ inside α*·D_sp)")):
        b = m.get(key) or {}
        if not b:
            continue
        rate = b.get("miss_rate")
        out.append(f"<h3>{esc(title)}: {esc(b.get('misses'))} misses of {esc(b.get('space_satisfied'))} space "
                   f"successes ({'n/a' if rate is None else f'{rate:.3f}'})</h3>")
        rows = []
        for c, v in (b.get("by_cause") or {}).items():
            share = v.get("share_of_space_satisfied")
            rows.append((c, CAUSE_TEXT.get(c, c), v.get("runs"), "—" if share is None else f"{share:.3f}",
                         ", ".join(f"{k.replace('_', ' ')} {n}" for k, n in (v.get("by_reason") or {}).items()),
                         ", ".join(f"{k} {n}" for k, n in (v.get("by_profile") or {}).items())))
        out.append(table(rows, ("cause", "meaning", "misses", "share of space successes", "by reason",
                                "by profile"), row_header=True))
    e = m.get("estimator") or {}
    if e:
        cap = "; ".join(f"{p}: {fmt(v.get('miss'))} in misses, {fmt(v.get('other'))} otherwise"
                        for p, v in (e.get("peak_capture_median") or {}).items())
        out.append(table([("d̂ outside α*·D_uw while the true disturbance stayed inside", e.get("dhat_outside_dtrue_inside")),
                          ("the true disturbance outside while d̂ stayed inside", e.get("dtrue_outside_dhat_inside")),
                          ("… of which underwater PASS (premise violations the judge could not see)",
                           Raw(esc(f"{e.get('dtrue_outside_dhat_inside_pass')} "
                                   f"(runs {', '.join(map(str, e.get('dtrue_outside_dhat_inside_pass_runs') or [])) or '—'})"))),
                          ("median d̂ peak / true peak, by profile", cap)],
                         ("the verdict's estimator against the truth", f"over {e.get('runs')} runs"), row_header=True))
    sat = m.get("saturation") or {}
    if not sat.get("recorded"):
        out.append("<p class='note'>Thruster saturation is not recorded in these rows.</p>")
    return "\n".join(out)


def _fault_match(summary: dict[str, Any]) -> str:
    fm = summary.get("fault_match") or {}
    kinds = fm.get("by_kind") or {}
    if not fm:
        return ""
    text = (f"<h3 id='fault-match'>How faults were matched: <code>{esc(fm.get('method'))}</code></h3>"
            "<p class='note'>α ratio: α under the fault over the healthy α along the plan from the fault's start on "
            "(U_fault ⊖ α·K·D at the plan's attitudes); equal ratios are faults of equal difficulty.</p>")
    if not kinds:
        return text + "<p>The rows record no α ratios (the campaign ran without its plan's α geometry).</p>"
    return text + table([(k, v["runs"], fmt(v["space_ratio_median"]), fmt(v["underwater_ratio_median"]),
                          fmt(v["abs_gap_median"]), f"{fmt(v['gap_range'][0])} – {fmt(v['gap_range'][1])}",
                          ", ".join(f"T{int(t) + 1}: {n}" for t, n in v["underwater_thrusters"].items()))
                         for k, v in kinds.items()],
                        ("fault", "runs", "space α ratio (median)", "underwater α ratio (median)", "|gap| (median)",
                         "gap range", "underwater thrusters"), row_header=True)


def _worst(worst: Sequence[dict[str, Any]], commands: dict[int, str], reports: dict[int, str], out: Path) -> str:
    rows = []
    for r in worst:
        i = int(r["index"])
        links = []
        rep = reports.get(i)
        if rep and (out / rep).exists():
            links.append(f"<a href='{esc(rep)}'>full report</a>")
        row_file = f"runs/run-{i:06d}.json"
        if (out / row_file).exists():
            links.append(f"<a href='{esc(row_file)}'>row</a>")
        ok = r.get("status") == "ok"
        rows.append((i, r.get("why"), r.get("scale") if ok else "—", r.get("profile") if ok else "—",
                     r.get("fault") if ok else "—",
                     Raw(f"<span class='{esc(r.get('uw_verdict'))}'>{esc(r.get('uw_verdict'))}</span> "
                         f"(ρ {fmt(r.get('uw_robustness'))})") if ok else Raw(esc(r.get("error"))),
                     Raw(f"{esc(r.get('sp_satisfaction'))} (ρ {fmt(r.get('sp_robustness'))})") if ok else "—",
                     Raw(" · ".join(links) or "—"), Raw(code(commands.get(i, "")))))
    if not rows:
        return "<h2 id='worst'>Worst runs</h2><p>none</p>"
    return ("<h2 id='worst'>Worst runs</h2><p class='note'>False evidence first, then the misses with the largest "
            "space ρ, then the underwater PASS runs closest to a space violation, then errors. Each command "
            "re-creates its run exactly (same sample, same seeds).</p>"
            + table(rows, ("run", "why", "s", "profile", "fault", "underwater verdict", "space outcome", "files",
                           "re-creating command"), row_header=True))


def render_campaign(summary: dict[str, Any], worst: Sequence[dict[str, Any]], rows: Sequence[dict[str, Any]],
                    manifest: dict[str, Any], out: Path, commands: dict[int, str], reports: dict[int, str],
                    figures: Sequence[str] = ()) -> str:
    """The campaign's page (module docstring); ``out``: the campaign directory (links are checked against it),
    ``figures``: extra image files beside it (listed, not embedded)."""
    mission = summary.get("mission", "?")
    fe, miss = summary.get("false_evidence_rate"), summary.get("miss_rate")
    wb = summary.get("within_space_bounds") or {}
    fu = (summary.get("faults") or {}).get("underwater") or {}
    head = [f"<h1>Campaign: <code>{esc(mission)}</code></h1>",
            "<nav class='toc'><a href='#rates'>Rates</a><a href='#inputs'>Inputs</a><a href='#confusion'>Confusion</a>"
            "<a href='#scale'>By scale</a><a href='#fault'>By fault</a><a href='#misses'>Misses</a>"
            "<a href='#runs'>Runs</a>"
            "<a href='#worst'>Worst runs</a><a href='#files'>Files</a></nav>",
            f"<p>{esc(summary.get('completed'))} of {esc(summary.get('runs'))} runs completed, "
            f"{esc(summary.get('failed'))} failed; α* = {fmt(summary.get('alpha'))}, ρ* = {fmt(summary.get('rho'))}, "
            f"seed {esc(summary.get('seed'))}.</p>",
            "<h2 id='rates'>Rates</h2>",
            table([("false evidence: P(space violated | underwater PASS)", fmt_rate(fe, bound=True)),
                   ("miss rate: P(underwater FAIL | space satisfied)", fmt_rate(miss)),
                   (f"false evidence within the premise (the {wb.get('runs', '?')} runs whose space d̂ stayed inside "
                    "α*·D_sp)", fmt_rate(wb.get("false_evidence_rate"), bound=True)),
                   ("miss rate within the premise", fmt_rate(wb.get("miss_rate"))),
                   ("faults flagged by the underwater estimator", fmt_rate(fu.get("fraction_flagged")))],
                  ("rate", "k/n = estimate (95 % Clopper–Pearson interval)"), row_header=True)]
    failed = summary.get("failed_runs") or []
    if failed:
        head.append("<p><b>Runs that raised</b> (recorded, counted in failed):</p>"
                    + table([(f.get("index"), f.get("error")) for f in failed], ("run", "error")))
    parts = [*head, _inputs(summary, manifest, rows), _design(summary)]
    conf = summary.get("confusion") or {}
    parts.append("<h2 id='confusion'>Confusion matrix</h2>")
    parts.append(table([(v, *[conf.get(v, {}).get(s, 0) for s in SATISFACTIONS]) for v in VERDICTS],
                       ("underwater verdict \\ space outcome", *SATISFACTIONS), row_header=True))
    parts.append(figure(confusion_figure(conf), "campaign-confusion", "Counts of runs per underwater verdict and "
                        "space outcome (φ satisfied, violated, on its boundary)."))
    by_scale = summary.get("by_scale") or []
    labels = [f"{b['scale'][0]:.2g}–{b['scale'][1]:.2g}" for b in by_scale]
    parts.append("<h2 id='scale'>By disturbance scale</h2><p class='note'>s in units of α*·D (the peak over the "
                 "axes of |d_j| / (α*·D̄_j)); s ≤ 1 is inside the claim.</p>")
    parts.append(table(_group_rows(list(zip([f"s in {lab}" for lab in labels], by_scale, strict=True))), _GROUP_HEADER,
                       row_header=True))
    if by_scale:
        parts.append(figure(_rate_bars(labels, by_scale, "Rates by disturbance scale bin", "disturbance scale s"),
                            "campaign-by-scale", "Both rates per bin of s, with their 95 % intervals (k/n on the bars)."))
    by_del = summary.get("by_delivered_scale") or []
    if by_del:
        dl = summary.get("delivered") or {}
        ratio = "; ".join(f"{name}: delivered/sampled median {d['median_ratio']:.3f} (10–90 %: {d['p10_ratio']:.3f}–"
                          f"{d['p90_ratio']:.3f})" for name, d in dl.items() if d)
        labs = [f"{b['scale'][0]:.2g}–{b['scale'][1]:.2g}" + ("+" if b.get("open_above") else "") for b in by_del]
        parts.append("<h2 id='delivered'>By delivered disturbance scale</h2><p class='note'>The same rates in bins of "
                     "the scale the underwater robot's environment really applied (the added profile and the tether, "
                     f"measured on the run; docs/validation.md). {esc(ratio)}</p>")
        parts.append(table(_group_rows(list(zip([f"delivered in {lab}" for lab in labs], by_del, strict=True))),
                           _GROUP_HEADER, row_header=True))
    by_fault = summary.get("by_fault") or {}
    parts.append("<h2 id='fault'>By injected fault</h2><p class='note'>Faults are outside the claim (it is about "
                 "disturbances); <code>none</code> is the runs without one.</p>")
    parts.append(table(_group_rows(list(by_fault.items())), _GROUP_HEADER, row_header=True))
    if by_fault:
        parts.append(figure(_rate_bars(list(by_fault), list(by_fault.values()), "Rates by injected fault",
                                       "fault kind"), "campaign-by-fault", "Both rates per fault kind with their "
                            "95 % intervals."))
    parts.append(_faults(summary))
    parts.append(_fault_match(summary))
    parts.append(_misses(summary))
    if _ok(rows):
        parts.append("<h2 id='runs'>Every run</h2>")
        parts.append(figure(scatter_figure(rows), "campaign-runs", "One point per completed run; hover for its id, "
                            "profile and fault. Points below zero are space violations; green ones there are false "
                            "evidence."))
        parts.append(figure(robustness_figure(rows), "campaign-robustness", "Executed ρ of both robots per run."))
    else:
        parts.append(f"<h2 id='runs'>Every run</h2><p>{NOT_RECORDED} (no completed row)</p>")
    parts.append(_worst(worst, commands, reports, out))
    fb = summary.get("solver_fallbacks") or {}
    if fb:
        parts.append("<h3>Controller failures</h3>" + table(
            [(role, x.get("runs"), x.get("restarted_runs"),
              ", ".join(f"run {m['index']}: {m['fallbacks']}" for m in x.get("most") or []) or "—")
             for role, x in fb.items()], ("robot", "runs with fallbacks", "runs with restarts", "most fallbacks"),
            row_header=True))
    files = list(summary.get("files") or [])
    extra = [f for f in figures if f not in files]
    parts.append("<h2 id='files'>Files</h2><p class='note'>In the campaign directory (this page needs none of them).</p>"
                 "<ul>" + "".join(f"<li><a href='{esc(f)}'><code>{esc(f)}</code></a></li>" for f in [*files, *extra])
                 + "</ul>")
    footer = (f"Report written by spaceval {esc(spaceval_version())}. A standalone file: plotly.js is embedded and "
              "nothing is fetched from the network.")
    return page(f"spaceval — campaign {mission}", parts, figures=True, footer=footer)
