"""STL specifications: formula tree, text syntax, robustness semantics on sampled signals."""

from spaceval.spec.formula import (
    Always,
    And,
    Eventually,
    FalseF,
    Formula,
    Implies,
    InRegion,
    Interval,
    Linear,
    Not,
    Or,
    Region,
    TrueF,
    Until,
    horizon,
    scale_intervals,
)
from spaceval.spec.parser import STLSyntaxError, parse
from spaceval.spec.printer import to_text
from spaceval.spec.robustness import (
    BOUNDARY,
    SATISFIED,
    VIOLATED,
    Assessment,
    Evaluator,
    Signal,
    assess,
    critical,
    robustness,
    satisfaction,
    satisfied,
)

__all__ = [
    "Always", "And", "Eventually", "FalseF", "Formula", "Implies", "InRegion", "Interval", "Linear", "Not",
    "Or", "Region", "TrueF", "Until", "horizon", "scale_intervals", "STLSyntaxError", "parse", "to_text",
    "Evaluator", "Signal", "critical", "robustness", "satisfied", "satisfaction", "assess", "Assessment",
    "SATISFIED", "VIOLATED", "BOUNDARY",
]
