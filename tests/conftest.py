"""Shared test fixtures and paths."""

from __future__ import annotations

from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def validate_with_preroll(mission: str | Path, out: Path, opts) -> tuple[dict, list]:
    """``spaceval validate`` of ``mission`` into ``out`` with ``opts`` (a ``ValidateOptions``), and every run it
    flew as a whole log, pre-roll included (a pool recording starts before the mission; the runner otherwise logs
    from the pre-roll's end, which the validation drops anyway): ``(summary, logs)`` in the order flown (the
    disturbance calibration flies a run per iteration; the last per platform is the judged one)."""
    import pytest

    import spaceval.validation.scenario as scenario_mod
    from spaceval.report.writer import validate

    full: list = []
    orig_drop, orig_run = scenario_mod.drop_preroll, scenario_mod.run

    def whole_run(*args, **kwargs):
        kwargs.pop("log_from", None)
        return orig_run(*args, **kwargs)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(scenario_mod, "drop_preroll", lambda log, p: (full.append(log), orig_drop(log, p))[1])
        mp.setattr(scenario_mod, "run", whole_run)
        summary = validate(mission, out, opts)
    return summary, full
