"""The reports opened in a real browser, offline: Debian's Chromium (``/usr/bin/chromium``, driven by Playwright
by path — ``playwright install`` is never run; ``.ci/run`` installs the package) loads each ``index.html`` through
``file://`` with every other request aborted, and every figure must render: no console error, no page error, no
request leaving the file, each Plotly figure drawn (an SVG for 2-D figures, a WebGL canvas for the 3-D view) with
all the traces the report put into it, and hover working.

The reports are those of tests/test_report_html.py (a short planar mission validated, the same run recorded and
judged, a short 3-D mission with the CubeSat in Basilisk, a 4-run campaign and its worst run's full report).
"""

from __future__ import annotations

import shutil
from pathlib import Path
from typing import Any

import pytest

from .test_report_html import report_dir

CHROMIUM = Path("/usr/bin/chromium")
ARGS = ["--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run", "--disable-background-networking",
        "--disable-component-update", "--disable-sync"]

pytestmark = [
    pytest.mark.skipif(not CHROMIUM.exists(), reason="no /usr/bin/chromium (Debian's `chromium` package; "
                       ".ci/run installs it): the reports are not opened in a browser"),
]

# every figure of the page rendered: Plotly's graph div exists with its layout and data
_RENDERED = """() => [...document.querySelectorAll('figure.sv-figure')].every(f => {
    const gd = f.querySelector('.js-plotly-plot');
    return gd && gd._fullLayout && gd.data && gd._fullData && (f.dataset.kind === '3d'
        ? gd.querySelector('.gl-container canvas') !== null : gd.querySelector('.main-svg') !== null);
})"""

_FIGURES = """() => [...document.querySelectorAll('figure.sv-figure')].map(f => {
    const gd = f.querySelector('.js-plotly-plot');
    const canvases = [...gd.querySelectorAll('.gl-container canvas')];
    return {id: f.dataset.plot, kind: f.dataset.kind, expected: Number(f.dataset.traces),
            data: gd.data.length, full: gd._fullData.length,
            svg: gd.querySelectorAll('.main-svg').length,
            drawn: gd.querySelectorAll('g.trace, g.hm').length,
            svg_traces: gd._fullData.filter(t => ['scatter', 'bar', 'heatmap'].includes(t.type)).length,
            canvas: canvases.filter(c => c.width > 0 && c.height > 0).length,
            nowebgl: gd.innerText.includes('WebGL is not supported')};
})"""


@pytest.fixture(scope="module")
def browser():
    sync_api = pytest.importorskip("playwright.sync_api", reason="playwright (the test extra) is not installed")
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=str(CHROMIUM), args=ARGS)
        try:
            yield b
        finally:
            b.close()


def open_report(browser: Any, path: Path) -> dict[str, Any]:
    """Load ``path`` offline and wait until every figure rendered; returns the figures, the console errors, the
    page errors and the requests that tried to leave the file (all aborted)."""
    assert path.is_file(), path
    ctx = browser.new_context(viewport={"width": 1300, "height": 900}, service_workers="block")
    page = ctx.new_page()
    errors: list[str] = []
    blocked: list[str] = []
    page.on("console", lambda m: errors.append(f"console.{m.type}: {m.text}") if m.type == "error" else None)
    page.on("pageerror", lambda e: errors.append(f"pageerror: {e}"))

    def route(r: Any) -> None:
        if r.request.url.startswith("file:"):
            r.continue_()
        else:
            blocked.append(r.request.url)
            r.abort()

    page.route("**/*", route)
    try:
        page.goto(path.resolve().as_uri(), wait_until="load")
        page.wait_for_function(_RENDERED, timeout=90_000)
        figures = page.evaluate(_FIGURES)
        # interactivity: hover the first trace of each 2-D figure with points, through Plotly's own hover
        hovered = page.evaluate("""() => [...document.querySelectorAll("figure.sv-figure[data-kind='2d']")].map(f => {
            const gd = f.querySelector('.js-plotly-plot');
            const i = gd._fullData.findIndex(t => t.type === 'scatter' && t.visible !== false && t.x && t.x.length > 2
                                                  && t.hoverinfo !== 'skip');
            if (i < 0) return [f.dataset.plot, null];
            Plotly.Fx.hover(gd, [{curveNumber: i, pointNumber: 1}], gd._fullData[i].xaxis + gd._fullData[i].yaxis);
            const n = gd.querySelectorAll('.hoverlayer .hovertext').length;
            Plotly.Fx.unhover(gd);
            return [f.dataset.plot, n];
        })""")
        title = page.title()
    finally:
        ctx.close()
    return {"figures": figures, "errors": errors, "blocked": blocked, "hovered": hovered, "title": title}


def _check(result: dict[str, Any], expect_ids: set[str]) -> None:
    assert result["errors"] == [], result["errors"]
    assert result["blocked"] == [], f"the page asked the network for {result['blocked']}"
    figs = {f["id"]: f for f in result["figures"]}
    assert expect_ids <= set(figs), sorted(set(expect_ids) - set(figs))
    for fid, f in figs.items():
        assert f["expected"] > 0 and f["data"] == f["expected"] and f["full"] == f["expected"], (fid, f)
        assert f["svg"] >= 1, (fid, f)  # Plotly draws its axes and legend in SVG for every figure
        if f["kind"] == "3d":
            assert f["canvas"] >= 1 and not f["nowebgl"], (fid, f)
        else:
            assert f["drawn"] >= f["svg_traces"], (fid, f)  # every SVG trace has its group in the plot
    for fid, n in result["hovered"]:
        if n is not None:
            assert n >= 1, f"no hover label on {fid}"


def test_validate_report_renders_offline(browser, tmp_path_factory) -> None:
    out = report_dir(tmp_path_factory, "validate")
    r = open_report(browser, out / "index.html")
    _check(r, {"paths-xy", "underwater-pose", "underwater-dhat", "underwater-dtrue", "underwater-inputs",
               "space-pose", "space-dhat", "space-dtrue", "space-inputs"})
    assert "judge_small" in r["title"]


def test_validate_report_renders_without_its_directory(browser, tmp_path_factory, tmp_path: Path) -> None:
    """The page alone (copied out of its run directory) renders the same: it depends on no file beside it."""
    alone = tmp_path / "alone.html"
    shutil.copy(report_dir(tmp_path_factory, "validate") / "index.html", alone)
    _check(open_report(browser, alone), {"paths-xy", "underwater-pose"})


def test_3d_report_renders_its_webgl_view(browser, tmp_path_factory) -> None:
    r = open_report(browser, report_dir(tmp_path_factory, "validate3d") / "index.html")
    _check(r, {"paths-xy", "paths-xz", "paths-3d", "underwater-pose", "underwater-dhat", "space-pose"})
    assert next(f for f in r["figures"] if f["id"] == "paths-3d")["kind"] == "3d"


def test_judge_report_renders_offline(browser, tmp_path_factory) -> None:
    r = open_report(browser, report_dir(tmp_path_factory, "judge") / "index.html")
    _check(r, {"paths-xy", "underwater-pose", "underwater-dhat", "underwater-inputs"})


def test_campaign_report_and_its_worst_run_render_offline(browser, tmp_path_factory) -> None:
    out = report_dir(tmp_path_factory, "campaign")
    r = open_report(browser, out / "index.html")
    _check(r, {"campaign-confusion", "campaign-by-scale", "campaign-by-fault", "campaign-runs",
               "campaign-robustness"})
    worst = sorted(out.glob("worst/*/index.html"))
    assert worst, "no worst-run report"
    _check(open_report(browser, worst[0]), {"paths-xy", "underwater-pose", "space-pose"})
