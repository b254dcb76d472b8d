"""Standalone HTML pages: one file that works offline, with plotly.js inline (no CDN, no network request).

Every report spaceval writes (``validate``'s and ``judge``'s ``index.html``, a campaign's ``index.html``) is built
from these pieces: :func:`table` (a header row is required), :func:`figure` (a Plotly figure as a ``<figure
class="sv-figure">`` whose ``data-traces`` attribute is the number of traces it holds, which the browser test
checks), :func:`page` (the document: the style sheet and, when it holds figures, plotly.js once in its head) and
:func:`write_page` (written atomically: a temporary file renamed into place).
"""

from __future__ import annotations

import html
import math
from collections.abc import Iterable, Sequence
from functools import lru_cache
from pathlib import Path
from typing import Any

from spaceval.atomic import atomic_write
from spaceval.spec.printer import short_numbers  # noqa: F401  (re-exported: the pages import it from here)

#: Plotly's configuration of every figure: no logo link, no "edit in Chart Studio", responsive width
PLOTLY_CONFIG = {"displaylogo": False, "responsive": True, "scrollZoom": True,
                 "toImageButtonOptions": {"format": "png", "scale": 2}}

CSS = """
body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;max-width:1280px;margin:1.5em auto;padding:0 1em;
color:#222;line-height:1.4}
h1{font-size:1.5em} h2{font-size:1.25em;border-bottom:1px solid #ddd;padding-bottom:.2em;margin-top:1.8em}
h3{font-size:1.05em;margin-top:1.4em}
table{border-collapse:collapse;margin:.6em 0 1em 0;font-size:.92em} td,th{border:1px solid #ccc;padding:3px 9px;
vertical-align:top} th{background:#f2f2f2;text-align:left} td.num{text-align:right;font-variant-numeric:tabular-nums}
.PASS{color:#0a0;font-weight:bold} .FAIL{color:#c00;font-weight:bold} .INCONCLUSIVE,.UNDECIDED{color:#c70;font-weight:bold}
.banner{border:2px solid #ccc;border-radius:6px;padding:.6em 1em;margin:1em 0;background:#fafafa}
.banner.PASS{border-color:#0a0;color:inherit;font-weight:normal} .banner.FAIL{border-color:#c00;color:inherit;font-weight:normal}
.banner.INCONCLUSIVE,.banner.UNDECIDED{border-color:#c70;color:inherit;font-weight:normal}
.explain{border-left:4px solid #36c;background:#eef3fb;padding:.6em 1em;margin:1em 0}
.critical{border-left:4px solid #c00;background:#fbeeee;padding:.6em 1em;margin:1em 0}
code{background:#f2f2f2;padding:1px 4px;border-radius:3px;font-size:.92em} .formula{white-space:pre-wrap;word-break:break-word}
.note{color:#555;font-size:.9em} .nr{color:#999;font-style:italic}
figure.sv-figure{margin:1em 0;border:1px solid #e4e4e4;border-radius:4px;padding:.3em}
figure.sv-figure figcaption{font-size:.9em;color:#444;padding:.2em .5em}
nav.toc{font-size:.92em} nav.toc a{margin-right:1em}
"""

NOT_RECORDED = "<span class='nr'>not recorded</span>"



def esc(v: Any) -> str:
    return html.escape(str(v), quote=True)


def fmt(v: Any, digits: int = 4) -> str:
    """A value as HTML text: floats with ``digits`` significant digits, None as "—", booleans as yes/no."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if math.isnan(v):
            return "NaN"
        return f"{v:.{digits}g}"
    if isinstance(v, str) and v in ("inf", "-inf"):  # jsonio writes ±∞ as text
        return "∞" if v == "inf" else "−∞"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(fmt(x, digits) for x in v) + "]"
    return esc(v)


class Raw(str):
    """Text that :func:`table` puts into a cell as it is (already HTML)."""


def cell(v: Any) -> str:
    if isinstance(v, Raw):
        return f"<td>{v}</td>"
    cls = " class='num'" if isinstance(v, (int, float)) and not isinstance(v, bool) else ""
    return f"<td{cls}>{fmt(v)}</td>"


def table(rows: Iterable[Sequence[Any]], header: Sequence[str], cls: str = "", row_header: bool = False) -> str:
    """An HTML table with a header row (every heading non-empty: a table without one is a bug). With
    ``row_header`` the first cell of each row is a ``<th>``."""
    if not header or any(not str(h).strip() for h in header):
        raise ValueError(f"a table needs a non-empty heading for every column, got {list(header)!r}")
    out = [f"<table{f' class={esc(cls)!r}' if cls else ''}><thead><tr>"
           + "".join(f"<th scope='col'>{esc(h)}</th>" for h in header) + "</tr></thead><tbody>"]
    for r in rows:
        cells = list(r)
        first = (f"<th scope='row'>{cells[0] if isinstance(cells[0], Raw) else fmt(cells[0])}</th>"
                 if row_header and cells else "")
        out.append("<tr>" + first + "".join(cell(c) for c in (cells[1:] if first else cells)) + "</tr>")
    out.append("</tbody></table>")
    return "\n".join(out)


def code(text: Any) -> str:
    return f"<code>{esc(text)}</code>"


def short_sha(sha: Any) -> Raw | str:
    """The first 12 hex digits of a SHA-256 (the whole one in the tooltip)."""
    if isinstance(sha, str) and sha:
        return Raw(f"<code title='{esc(sha)}'>{esc(sha[:12])}…</code>")
    return Raw(NOT_RECORDED)


@lru_cache(maxsize=1)
def plotly_js() -> str:
    """plotly.js (minified) from the installed ``plotly`` package: embedded, never fetched."""
    from plotly.offline import get_plotlyjs

    return get_plotlyjs()


def figure(fig: Any, div_id: str, caption: str = "", height: int | None = None, kind: str = "2d") -> str:
    """A Plotly figure as a ``<figure class='sv-figure'>`` (plotly.js is not included: :func:`page` puts it in
    the head once). ``kind`` is ``2d`` or ``3d`` (WebGL) for the browser test."""
    import plotly.io as pio

    h = height or int(fig.layout.height or 450)
    div = pio.to_html(fig, full_html=False, include_plotlyjs=False, div_id=div_id, config=PLOTLY_CONFIG,
                      default_width="100%", default_height=f"{h}px", validate=False)
    cap = f"<figcaption>{caption}</figcaption>" if caption else ""
    return (f"<figure class='sv-figure' id='fig-{esc(div_id)}' data-plot='{esc(div_id)}' "
            f"data-traces='{len(fig.data)}' data-kind='{esc(kind)}'>{div}{cap}</figure>")


def page(title: str, parts: Iterable[str], figures: bool = True, footer: str = "") -> str:
    """The whole document. With ``figures`` plotly.js is inlined in the head (≈ 4.7 MB), so the page needs
    nothing but itself."""
    js = f"<script type='text/javascript'>{plotly_js()}</script>" if figures else ""
    foot = f"<footer class='note'><hr>{footer}</footer>" if footer else ""
    return ("<!doctype html><html lang='en'><head><meta charset='utf-8'>"
            "<meta name='viewport' content='width=device-width, initial-scale=1'>"
            f"<title>{esc(title)}</title><style>{CSS}</style>{js}</head><body>\n"
            + "\n".join(p for p in parts if p) + f"\n{foot}</body></html>\n")


def write_page(path: str | Path, text: str) -> Path:
    """Write a page atomically (temporary file beside it, then renamed)."""
    return atomic_write(Path(path), text)


def spaceval_version() -> str:
    """The installed spaceval's version (one place: :func:`spaceval.validation.pipeline.spaceval_version`)."""
    from spaceval.validation.pipeline import spaceval_version as version

    return version()
