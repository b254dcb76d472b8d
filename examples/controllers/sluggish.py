"""A deliberately sluggish controller: the PD law of ``pd.py`` with low gains, no feed-forward and no use of the
disturbance estimate. It lags the plan and lets every disturbance push it, so a validation with it should FAIL
(φ violated, or d̂ leaving α*·D): the check that a verdict can tell a weak controller from a good one.

    spaceval validate missions/planar.yaml --controller underwater=examples/controllers/sluggish.py:make
"""

from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Any

_spec = importlib.util.spec_from_file_location("spaceval_example_pd", Path(__file__).with_name("pd.py"))
assert _spec is not None and _spec.loader is not None
_pd = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_pd)

SLUGGISH = {"omega_pos": 0.15, "omega_att": 0.3, "zeta": 0.7, "cancel_disturbance": False, "feedforward": False}


def make(context: Any) -> Any:
    """The factory: :func:`pd.make` with :data:`SLUGGISH` gains (``context.params`` still override them)."""
    return _pd.make(context, **{**SLUGGISH, **dict(context.params)})
