"""The campaign directory: its manifest, one row file per finished run, the combined Parquet table.

    DIR/campaign.json          the manifest: mission, plan and options, and their hash (a resume must match it)
    DIR/plan/                  the plan (with its certification) and the mapping, written once atomically; a resume
                               reads them instead of planning (spaceval.validation.pipeline.save_prepared)
    DIR/runs/run-000017.json   one row per finished run (ok or error), written atomically when it finishes
    DIR/runs.parquet           every row of runs 0..N−1, sorted by index (pyarrow), rewritten atomically
    DIR/summary.json, figures, index.html, worst/<i>/   (spaceval.campaign.summary, spaceval.campaign.driver)

The directory is held with :func:`spaceval.atomic.resumable_dir` (an ``flock`` for the whole command; a second
writer is refused). A row file exists completely or not at all (temporary sibling + rename), so a kill of a
worker or of the whole command loses at most the runs in flight, and the next run of the same command skips
every run that has a row.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from spaceval import __version__
from spaceval.atomic import atomic_file, atomic_write
from spaceval.errors import SpacevalError
from spaceval.jsonio import to_json

logger = logging.getLogger(__name__)

MANIFEST = "campaign.json"
RUNS_DIR = "runs"
TABLE = "runs.parquet"
#: the plan, certification and mapping of the campaign's first start (``spaceval validate``'s ``plan/`` layout)
PLAN_DIR = "plan"


def plan_digest(prepared: Any) -> str:
    """SHA-256 of what the runs track: the plan's knots, α*, ρ and the underwater mapping's knots."""
    h = hashlib.sha256()
    res, mp = prepared.plan, prepared.mapping
    for a in (res.t, res.pose(), res.velocity(), mp.scaling.t, mp.scaling.states):
        h.update(np.ascontiguousarray(np.asarray(a, float)).tobytes())
    h.update(repr((float(res.alpha), float(res.rho))).encode())
    return h.hexdigest()


def identity(mission: Any, options: Any) -> dict[str, Any]:
    """The part of the campaign's identity known before planning: the mission (name, file hash) and the options."""
    from spaceval.validation.pipeline import check_controllers

    text = Path(mission.file).read_bytes() if mission.file and Path(mission.file).is_file() else b""
    out = {"mission": mission.name, "mission_sha256": hashlib.sha256(text).hexdigest(),
           "options": options.as_dict()}
    # the controllers flown, when not the built-in NMPC (left out otherwise: older manifests still match), with
    # their module files' hashes: a resume with another controller, or an edited one, is refused
    ctl = {role: {"entry": p["entry"], "params": p["params"], "sha256": p["sha256"]}
           for role, p in check_controllers(mission, getattr(options, "controllers", None)).items()
           if p["entry"] != "nmpc" or p["params"]}
    if ctl:
        out["controllers"] = ctl
    # the platform files, when not the shipped ones (their content is part of spaceval's code hash)
    plats = {role: mission.platform(role).identity.as_dict() for role in ("underwater", "space")}
    if not all(p["shipped"] for p in plats.values()):
        out["platforms"] = {role: {"name": p["name"], "sha256": p["sha256"]} for role, p in plats.items()}
    return out


def manifest(mission: Any, prepared: Any, options: Any) -> dict[str, Any]:
    """The campaign's identity (what a resume must match) and, for information, the version that wrote it."""
    ident = {**identity(mission, options), "plan_sha256": plan_digest(prepared)}
    digest = hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()
    return {**ident, "hash": digest, "alpha": float(prepared.plan.alpha), "rho": float(prepared.plan.rho),
            "mission_file": str(Path(mission.file).resolve()) if mission.file else None, "spaceval": __version__,
            "code_sha256": code_digest()}


def code_digest() -> str:
    """SHA-256 of spaceval's own source files (informative: a resume with changed code is warned about)."""
    h = hashlib.sha256()
    root = Path(__file__).resolve().parents[1]
    for p in sorted(root.rglob("*.py")):
        h.update(str(p.relative_to(root)).encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def _differences(old: dict[str, Any], new: dict[str, Any]) -> list[str]:
    out = [k for k in ("mission", "mission_sha256", "plan_sha256") if k in new and old.get(k) != new.get(k)]
    out += [k for k in ("controllers", "platforms") if old.get(k) != new.get(k)]  # absent: the built-in / shipped
    oo, no = old.get("options", {}), new.get("options", {})
    out += [f"options.{k}" for k in sorted(set(oo) | set(no)) if oo.get(k) != no.get(k)]
    return out


class CampaignStore:
    """Rows, manifest and table of one campaign directory (see the module docstring)."""

    def __init__(self, root: str | Path) -> None:
        self.root = Path(root)
        self.runs_dir = self.root / RUNS_DIR

    def _stored(self) -> dict[str, Any] | None:
        path = self.root / MANIFEST
        if not path.exists():
            return None
        try:
            return json.loads(path.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise SpacevalError(f"cannot read the campaign manifest ({exc})", where=str(path)) from None

    def _refuse(self, diff: list[str]) -> None:
        raise SpacevalError(f"holds a campaign with other settings (differs in: {', '.join(diff) or 'hash'}); "
                            "refusing to resume it: repeat its command or choose another directory",
                            where=str(self.root))

    def precheck(self, ident: dict[str, Any]) -> None:
        """Before planning: refuse at once if the stored campaign has another mission or other options
        (``ident``: :func:`identity`); the plan's hash is checked by :meth:`open`."""
        old = self._stored()
        if old is not None and (diff := _differences(old, ident)):
            self._refuse(diff)

    def open(self, man: dict[str, Any]) -> bool:
        """Write the manifest, or check it against the stored one; True if this resumes a campaign.
        :class:`SpacevalError` if the directory holds a campaign with other settings."""
        path = self.root / MANIFEST
        self.runs_dir.mkdir(parents=True, exist_ok=True)
        old = self._stored()
        if old is not None:
            if old.get("hash") != man["hash"]:
                self._refuse(_differences(old, man))
            if old.get("code_sha256") != man.get("code_sha256"):
                logger.warning("%s: resuming a campaign whose finished runs were flown by other spaceval code "
                               "(its source files changed since); the new runs use the current code", self.root)
            return True
        atomic_write(path, to_json(man) + "\n")
        return False

    def row_path(self, index: int) -> Path:
        return self.runs_dir / f"run-{index:06d}.json"

    def write_row(self, row: dict[str, Any]) -> Path:
        """Write one finished run's row atomically (NaN and ±∞ kept as JSON's NaN / Infinity tokens)."""
        return atomic_write(self.row_path(int(row["index"])), json.dumps(row, allow_nan=True, default=str) + "\n")

    def rows(self) -> dict[int, dict[str, Any]]:
        """Every finished run's row, by index (temporary files of a killed write are ignored)."""
        out: dict[int, dict[str, Any]] = {}
        if not self.runs_dir.is_dir():
            return out
        for p in sorted(self.runs_dir.glob("run-*.json")):
            try:
                row = json.loads(p.read_text(encoding="utf-8"))
            except (OSError, ValueError) as exc:
                raise SpacevalError(f"a run's row is damaged ({exc}); delete it to run it again",
                                    where=str(p)) from None
            out[int(row["index"])] = row
        return out

    def write_table(self, rows: list[dict[str, Any]]) -> Path:
        """``runs.parquet``: the rows (sorted by index, one column per key of any row) written atomically."""
        import pyarrow as pa
        import pyarrow.parquet as pq

        rows = sorted(rows, key=lambda r: r["index"])
        cols: dict[str, None] = {}
        for r in rows:
            cols.update(dict.fromkeys(r))
        data = {c: [_cell(r.get(c)) for r in rows] for c in cols}
        table = pa.table({c: _array(v) for c, v in data.items()})
        with atomic_file(self.root / TABLE) as tmp:
            pq.write_table(table, tmp)
        return self.root / TABLE


def _cell(v: Any) -> Any:
    return json.dumps(v) if isinstance(v, (list, dict)) else v


def _array(values: list[Any]) -> Any:
    import pyarrow as pa

    kinds = {type(v) for v in values if v is not None}
    if kinds and kinds <= {int, float} and float in kinds:
        return pa.array([None if v is None else float(v) for v in values], pa.float64())
    if kinds and kinds <= {bool}:
        return pa.array(values, pa.bool_())
    if kinds and kinds <= {int}:
        return pa.array(values, pa.int64())
    if kinds and kinds <= {str}:
        return pa.array(values, pa.string())
    if not kinds:
        return pa.array(values, pa.null())
    return pa.array([None if v is None else (str(v) if not isinstance(v, float) or math.isfinite(v) else repr(v))
                     for v in values], pa.string())


def read_table(path: str | Path) -> list[dict[str, Any]]:
    """``runs.parquet`` read back as a list of rows (dicts)."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()
