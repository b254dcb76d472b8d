"""Where to write region labels in a plane so that no two overlap (the Matplotlib and the Plotly figures).

Regions of a mission often share a centre in a projection (the 3-D mission's target ``Obj`` and the top view
``Azb`` are one above the other in x–y), so a label at each box's centre would print one name over another.
:func:`place_labels` tries, for each box in turn, a few anchors inside it (centre, top, bottom, the corners) and
then rows above and below it, and takes the first whose label rectangle — its size estimated from the text
length as a fraction of the plotted span — meets no label placed before. Deterministic, no solver.
Labels go into a box's corners first: the paths drawn over the regions usually cross their centres.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass


@dataclass(frozen=True)
class Box2D:
    """A labelled rectangle in a plane: ``lo``/``hi`` along the horizontal (a) and vertical (b) axes."""

    label: str
    lo_a: float
    hi_a: float
    lo_b: float
    hi_b: float


def label_size(text: str, span_a: float, span_b: float, char_frac: float = 0.014,
               height_frac: float = 0.055) -> tuple[float, float]:
    """(width, height) of a label in data units: ``char_frac`` of the horizontal span per character (plus one
    character of padding), ``height_frac`` of the vertical span."""
    return (len(text) + 1) * char_frac * span_a, height_frac * span_b


def place_labels(boxes: Sequence[Box2D], span_a: tuple[float, float], span_b: tuple[float, float],
                 char_frac: float = 0.014, height_frac: float = 0.055) -> list[tuple[float, float]]:
    """Label centres for ``boxes`` (in their order) within the plotted spans ``span_a``, ``span_b`` such that
    no two labels' rectangles overlap (module docstring)."""
    sa = max(float(span_a[1] - span_a[0]), 1e-9)
    sb = max(float(span_b[1] - span_b[0]), 1e-9)
    placed: list[tuple[float, float, float, float]] = []  # centre x, centre y, half width, half height
    out = []
    for bx in boxes:
        w, h = label_size(bx.label, sa, sb, char_frac, height_frac)
        cx, cy = (bx.lo_a + bx.hi_a) / 2, (bx.lo_b + bx.hi_b) / 2
        inner_b = max((bx.hi_b - bx.lo_b - h) / 2, 0.0)
        inner_a = max((bx.hi_a - bx.lo_a - w) / 2, 0.0)
        # the corners first (a path usually crosses a region's centre), then the edges' middles, the centre
        cands = [(cx - inner_a, cy + inner_b), (cx + inner_a, cy + inner_b), (cx - inner_a, cy - inner_b),
                 (cx + inner_a, cy - inner_b), (cx, cy + inner_b), (cx, cy - inner_b), (cx, cy)]
        for k in range(1, 8):  # rows just above, then just below the box
            cands += [(cx, bx.hi_b + (k - 0.5) * h * 1.1), (cx, bx.lo_b - (k - 0.5) * h * 1.1)]
        pos = cands[0]
        for x, y in cands:
            if all(abs(x - px) >= (w / 2 + pw) or abs(y - py) >= (h / 2 + ph) for px, py, pw, ph in placed):
                pos = (x, y)
                break
        placed.append((pos[0], pos[1], w / 2, h / 2))
        out.append(pos)
    return out


def overlapping(positions: Sequence[tuple[float, float]], labels: Sequence[str], span_a: tuple[float, float],
                span_b: tuple[float, float], char_frac: float = 0.014, height_frac: float = 0.055
                ) -> list[tuple[str, str]]:
    """The pairs of labels whose rectangles overlap (for tests and checks)."""
    sa, sb = float(span_a[1] - span_a[0]), float(span_b[1] - span_b[0])
    rects = [(x, y, *label_size(t, sa, sb, char_frac, height_frac)) for (x, y), t in zip(positions, labels,
                                                                                         strict=True)]
    out = []
    for i in range(len(rects)):
        for j in range(i + 1, len(rects)):
            xi, yi, wi, hi = rects[i]
            xj, yj, wj, hj = rects[j]
            if abs(xi - xj) < (wi + wj) / 2 - 1e-12 and abs(yi - yj) < (hi + hj) / 2 - 1e-12:
                out.append((labels[i], labels[j]))
    return out
