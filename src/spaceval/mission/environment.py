"""The underwater environment a mission asks for: the water current's heading and profile (:class:`CurrentSpec`).

A mission file may say (all optional)::

    environment:
      current:
        heading: cross-track   # degrees (world ENU, from +x towards +y: the direction the water flows to),
                               # or along-track | cross-track | adversarial
        variation: 0.1         # the slow variation's share of the mean speed (0: a steady current)
        periods_s: [30, 120]   # the slow variation's periods are drawn in this range [s]

``along-track`` is the plan's main horizontal direction of travel (the principal axis of its horizontal path,
pointing from start to end), ``cross-track`` that direction turned by +90°, ``adversarial`` the heading of
``search_headings`` evenly spaced ones whose run scores worst (lowest executed ρ): see
:mod:`spaceval.validation.delivery`. The current's *strength* is not set here: it follows from
``--disturbance-scale`` S (its added disturbance peaks at S·α*·D̄ on the executed run). ``spaceval validate
--current-heading`` / ``--current-variation`` override the file.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from spaceval.errors import SpacevalError

#: the headings given by name (the rest are degrees)
HEADING_MODES = ("along-track", "cross-track", "adversarial")


@dataclass(frozen=True)
class CurrentSpec:
    """The current's heading (degrees, or one of :data:`HEADING_MODES`), variation and periods (module docstring)."""

    heading: float | str = 0.0
    variation: float = 0.1
    periods_s: tuple[float, float] = (30.0, 120.0)
    search_headings: int = 8

    def __post_init__(self) -> None:
        h = self.heading
        if isinstance(h, str):
            if h not in HEADING_MODES:
                raise SpacevalError(f"the current's heading is degrees or one of {', '.join(HEADING_MODES)}, "
                                    f"not {h!r}", where="heading")
        elif not (isinstance(h, (int, float)) and math.isfinite(h)):
            raise SpacevalError(f"the current's heading must be a finite number of degrees, got {h!r}", where="heading")
        if not (math.isfinite(self.variation) and 0.0 <= self.variation <= 1.0):
            raise SpacevalError(f"the current's variation is a share of its mean speed in [0, 1], got "
                                f"{self.variation!r}", where="variation")
        lo, hi = self.periods_s
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi):
            raise SpacevalError(f"periods_s must be [low, high] with 0 < low <= high, got [{lo:g}, {hi:g}]",
                                where="periods_s")
        if not (isinstance(self.search_headings, int) and 2 <= self.search_headings <= 72):
            raise SpacevalError(f"search_headings must be a whole number in [2, 72], got {self.search_headings!r}",
                                where="search_headings")

    @property
    def mode(self) -> str:
        """``fixed`` (degrees given) or the heading's name."""
        return self.heading if isinstance(self.heading, str) else "fixed"

    @classmethod
    def parse_heading(cls, text: str) -> float | str:
        """A heading as the CLI gives it: a number of degrees or a mode name; :class:`SpacevalError` otherwise."""
        t = text.strip().lower()
        if t in HEADING_MODES:
            return t
        try:
            v = float(t)
        except ValueError:
            raise SpacevalError(f"expected degrees or one of {', '.join(HEADING_MODES)}, got {text!r}",
                                where="--current-heading") from None
        if not math.isfinite(v):
            raise SpacevalError(f"the heading must be finite, got {text!r}", where="--current-heading")
        return v

    def as_dict(self) -> dict:
        return {"heading": self.heading, "heading_mode": self.mode, "variation": self.variation,
                "periods_s": list(self.periods_s), "search_headings": self.search_headings}
