"""A plan directory taken on trust no more: :func:`verify_plan_dir` re-verifies what ``judge``, ``export`` and
``map`` are given, as ``validate --plan`` does.

What is checked
---------------
1. **The files are those written at planning time.** ``spaceval plan`` / ``validate`` record the SHA-256 of the
   mission file and of ``plan.npz`` in the plan's ``summary.json`` (``mission_sha256``, ``files_sha256``);
   ``spaceval map`` records in ``mapping.json`` the SHA-256 of the ``plan.npz`` it mapped and of the
   ``underwater_plan.npz`` it wrote. A file whose bytes differ now (a mission edited after planning, a plan or
   an underwater plan edited by hand, a mapping of another plan) is refused naming the file and both hash
   prefixes — or, with ``accept_changed`` (``--accept-changed``), accepted and recorded in the summary's
   ``integrity.accepted_changes``. A directory written before the hashes were recorded says so
   (``integrity.hashes: "not recorded"``) and is still checked by 2 and 3.
2. **The plan certifies against the mission as it is now** (:func:`~spaceval.validation.pipeline.load_prepared`:
   the mission's name, platforms, Δt, t_f and planner options; ρ recomputed on the mission's specification
   must be the one recorded; the certification's cheap checks — robustness, inputs against α*, dynamics —
   must pass where they passed at planning time: one rule, with or without a mapping, the one
   ``validate --plan`` applies). A plan with α ×2.5 fails the inputs check, ρ ×2 the
   robustness check, a region widened in the mission the ρ check. This is never accepted: plan again.
3. **The mapping is the plan's** (when the directory has one): the time scaling is recomputed from the plan and
   the mission (:func:`~spaceval.mapping.io.map_plan`) and must give the recorded Δt*, time scale and underwater
   knots (times, and states to 1e-9). A doubled time scale or a shifted underwater plan is refused. Never
   accepted either: map again.

The record (:class:`Integrity`) goes into the judgement's ``summary.json`` (``integrity``).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.atomic import file_sha256
from spaceval.errors import SpacevalError
from spaceval.mission import Mission

logger = logging.getLogger(__name__)

#: how close the recomputed underwater knots must be to the recorded ones [s, and state units]
KNOT_TOL = 1e-9


@dataclass
class Integrity:
    """What :func:`verify_plan_dir` checked and found: ``hashes`` ``"verified"``, ``"changed"`` (accepted with
    ``accept_changed``) or ``"not recorded"``; ``files``: per file its recorded and current SHA-256;
    ``accepted_changes``: the files whose bytes changed since planning, accepted; ``plan_certified``: whether
    the plan was certified at planning (its cheap checks that passed then have just passed again; a plan whose
    certification failed then is carried as uncertified, never as certified); ``mapping_recomputed``: the time scaling recomputed and
    equal (None: no mapping in the directory)."""

    hashes: str = "not recorded"
    files: dict[str, dict[str, str | None]] = field(default_factory=dict)
    accepted_changes: list[str] = field(default_factory=list)
    plan_certified: bool = False
    mapping_recomputed: bool | None = None

    def as_dict(self) -> dict[str, Any]:
        return {"hashes": self.hashes, "files": self.files, "accepted_changes": self.accepted_changes,
                "plan_certified": self.plan_certified, "mapping_recomputed": self.mapping_recomputed}


def _short(h: str | None) -> str:
    return h[:12] + "…" if h else "none"


def _compare(record: Integrity, name: str, where: Path, recorded: str | None, now: str | None, what: str,
             accept_changed: bool) -> None:
    if recorded is None:
        return
    record.files[name] = {"recorded": recorded, "now": now}
    if recorded == now:
        return
    if not accept_changed:
        raise SpacevalError(f"{what} changed since it was planned (SHA-256 {_short(recorded)} recorded, "
                            f"{_short(now)} now): plan (and map) it again, or pass --accept-changed to use the "
                            "files as they are now (the summary records it)", where=str(where))
    logger.warning("%s: %s changed since planning (SHA-256 %s recorded, %s now): accepted (--accept-changed)",
                   where, what, _short(recorded), _short(now))
    record.accepted_changes.append(str(where))


def verify_plan_dir(d: str | Path, mission: Mission, summary: dict[str, Any], mapping: dict[str, Any] | None,
                    accept_changed: bool = False) -> Integrity:
    """Re-verify the plan directory ``d`` (``plan.npz``, its ``summary.json`` already read as ``summary``, and
    ``mapping.json`` as ``mapping`` or None) for ``mission`` (module docstring); raises :class:`SpacevalError`
    naming the file on any mismatch that is not accepted."""
    from spaceval.mapping.io import map_plan
    from spaceval.validation.pipeline import ValidateOptions, load_prepared

    d = Path(d)
    rec = Integrity()
    plan_npz = d / "plan.npz"
    recorded_any = False
    if summary.get("mission_sha256"):
        recorded_any = True
        _compare(rec, "mission", Path(mission.file), summary.get("mission_sha256"), file_sha256(mission.file),
                 "the mission file", accept_changed)
    for name, h in (summary.get("files_sha256") or {}).items():
        recorded_any = True
        _compare(rec, name, d / name, h, file_sha256(d / name), name, accept_changed)
    if mapping is not None and mapping.get("plan_sha256"):
        recorded_any = True
        _compare(rec, "mapping: plan.npz", d / "mapping.json", mapping["plan_sha256"], file_sha256(plan_npz),
                 "the plan this mapping was made from (plan.npz)", accept_changed)
        _compare(rec, "underwater_plan.npz", d / "underwater_plan.npz", mapping.get("underwater_plan_sha256"),
                 file_sha256(d / "underwater_plan.npz"), "underwater_plan.npz", accept_changed)
    if recorded_any:
        rec.hashes = "changed" if rec.accepted_changes else "verified"
    # 2. the plan against the mission now (what validate --plan checks); 3. the mapping recomputed
    if mapping is None:
        from spaceval.validation.pipeline import check_saved_plan

        check_saved_plan(d, mission)  # the same rule as load_prepared's
        rec.plan_certified = bool(summary.get("certified"))
        return rec
    prep = load_prepared(d, mission, ValidateOptions(nonlinear_certificate=False))
    rec.plan_certified = bool(summary.get("certified"))
    fresh = map_plan(mission, prep.plan)
    saved, new = prep.mapping.scaling, fresh.scaling
    where = str(d / "mapping.json")
    # every number and the formula mapping.json states (what judge reads: time_scale, formula_underwater, …)
    for key, ours in fresh.summary().items():
        if key not in mapping:
            continue
        theirs = mapping[key]
        if isinstance(ours, bool) or not isinstance(ours, (int, float, str)):
            continue
        same = (theirs == ours if isinstance(ours, str) else
                isinstance(theirs, (int, float)) and not isinstance(theirs, bool)
                and bool(np.isclose(float(theirs), float(ours), rtol=1e-9, atol=1e-12)))
        if not same:
            raise SpacevalError(f"the mapping's {key} is {theirs!r}, recomputed from the plan {ours!r}: it does not "
                                "map this plan (edited?); map it again", where=where)
    where = str(d / "underwater_plan.npz")
    if saved.t.shape != new.t.shape or not np.allclose(saved.t, new.t, rtol=0.0, atol=KNOT_TOL):
        raise SpacevalError("the underwater knot times differ from those recomputed from the plan: map it again",
                            where=where)
    dev = float(np.max(np.abs(saved.states - new.states))) if saved.states.shape == new.states.shape else np.inf
    if not dev <= KNOT_TOL:
        raise SpacevalError(f"the underwater plan's states differ from those recomputed from the plan by up to "
                            f"{dev:.3g}: it was edited or maps another plan; map it again", where=where)
    rec.mapping_recomputed = True
    return rec
