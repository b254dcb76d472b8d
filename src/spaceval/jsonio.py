"""JSON text for every file spaceval writes (summaries, plan and mapping metadata, run-log metadata).

One convention everywhere: NumPy values become plain Python values, NaN becomes ``null`` and ±∞ the
strings ``"inf"`` / ``"-inf"`` (JSON has neither); :func:`number` reads such a value back as a float.
This module sits below every other one (it imports nothing from spaceval).
"""

from __future__ import annotations

import json
import math
from typing import Any

import numpy as np


def plain(obj: Any) -> Any:
    """``obj`` with NumPy arrays and scalars as Python values, tuples as lists, NaN as None, ±∞ as strings."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return plain(obj.tolist())
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (np.floating, float)):
        v = float(obj)
        if math.isnan(v):
            return None
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return v
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


def to_json(obj: Any, indent: int | None = 2) -> str:
    """JSON text of ``obj`` (see the module docstring); objects JSON does not know are written as ``str``."""
    return json.dumps(plain(obj), indent=indent, allow_nan=False, default=str)


def number(value: Any) -> float:
    """A float written by :func:`to_json` read back: ``None`` → NaN, ``"inf"``/``"-inf"`` → ±∞."""
    return float("nan") if value is None else float(value)
