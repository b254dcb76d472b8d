"""Plan files: ``plan.csv`` (one row per knot), ``plan.npz`` (arrays + model + options), ``summary.json``,
and the figure ``plan.png``.

The figure is drawn by :mod:`spaceval.report` (the caller passes it to :func:`write_plan`).

``plan.csv`` columns: ``t`` [s]; pose ``x y z`` [m] and ``roll pitch yaw`` [rad]; velocities ``vx vy vz``
(world frame, m/s) and ``wx wy wz`` (Euler-angle rates of roll, pitch, yaw, rad/s — the linear model's
θ̇, not body rates); inputs ``Fx Fy Fz`` (world-frame force, N) and ``tx ty tz`` (torque on the Euler axes,
N·m) applied from that knot to the next, zero on the last row. Planar missions fill z, roll, pitch and the
unused velocity/input columns with 0.
"""

from __future__ import annotations

import json
import math
import zipfile
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.atomic import file_sha256
from spaceval.errors import SpacevalError
from spaceval.jsonio import number, to_json
from spaceval.mission.loader import Mission
from spaceval.npzio import open_npz
from spaceval.planning.planner import WRENCH_NAMES, PlanResult, StageInfo
from spaceval.spec.formula import POSE_DIMS, VELOCITY_DIMS
from spaceval.trajectory import write_trajectory

CSV_COLUMNS = (*POSE_DIMS, *VELOCITY_DIMS, *WRENCH_NAMES)
_META_KEYS = ("mission", "alpha", "alpha_milp", "rho", "rho_milp", "fuel", "objective", "status", "mip_gap", "nodes",
              "solve_time_s", "solver", "mode", "input_set", "envelope_shape", "dt", "t_f", "options", "encoding",
              "critical", "diagnosis", "platform", "platforms")


def write_plan(plan: PlanResult, out_dir: str | Path, mission: Mission | None = None,
               certification: dict[str, Any] | None = None,
               figure: Callable[[Path], Any] | None = None) -> dict[str, Path]:
    """Write the plan files into ``out_dir`` (created); returns their paths by kind.

    ``figure(path)`` saves the plan figure to ``path`` (``plan.png``; e.g.
    :func:`spaceval.report.writer.save_plan_figure`); None: no figure."""
    d = Path(out_dir)
    try:
        d.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise SpacevalError(f"cannot create output directory ({exc})", where=str(d)) from None
    cols = {**dict(zip(POSE_DIMS, plan.pose().T, strict=True)),
            **dict(zip(VELOCITY_DIMS, plan.velocity().T, strict=True)),
            **dict(zip(WRENCH_NAMES, plan.wrench().T, strict=True))}
    paths = {"csv": d / "plan.csv", "npz": d / "plan.npz", "summary": d / "summary.json"}
    write_trajectory(paths["csv"], plan.t, cols, order=CSV_COLUMNS)
    meta = {k: getattr(plan, k) for k in _META_KEYS}
    meta["stages"] = [s.as_dict() for s in plan.stages]
    meta["fixed_angles"] = list(plan.fixed_angles)
    np.savez(paths["npz"], t=plan.t, pose=plan.pose(), velocity=plan.velocity(), wrench=plan.wrench(), X=plan.X,
             U=plan.U, state_names=np.array(plan.state_names), input_names=np.array(plan.input_names), A=plan.A,
             B=plan.B, H=plan.H, b=plan.b, s=plan.s, D_bar=plan.D_bar, axes=np.array(plan.axes),
             alpha=plan.alpha, rho=plan.rho, rho_milp=plan.rho_milp, dt=plan.dt, t_f=plan.t_f,
             options=to_json(plan.options), meta=to_json(meta))
    summary = plan.summary()
    summary["certified"] = bool(certification["certified"]) if certification is not None else None
    summary["certification"] = certification
    summary["files"] = {k: p.name for k, p in paths.items()}
    if mission is not None:
        summary["mission_file"] = str(Path(mission.file).resolve())
        # what judge, export and map re-verify (spaceval.validation.integrity): the bytes planned from and written
        summary["mission_sha256"] = file_sha256(mission.file)
    summary["files_sha256"] = {paths["npz"].name: file_sha256(paths["npz"])}
    if figure is not None:
        paths["figure"] = d / "plan.png"
        figure(paths["figure"])
        summary["files"]["figure"] = "plan.png"
    paths["summary"].write_text(to_json(summary) + "\n", encoding="utf-8")
    return paths


def read_plan(path: str | Path) -> PlanResult:
    """Read ``plan.npz`` (or a directory holding it) back into a :class:`PlanResult`.

    A damaged file (truncated, not an NPZ, missing arrays or metadata, arrays of the wrong shape, values that
    are not finite) is a :class:`SpacevalError` naming the file and what is wrong."""
    p = Path(path)
    if p.is_dir():
        p = p / "plan.npz"
    if not p.exists():
        raise SpacevalError("plan file not found", where=str(p))
    try:
        res = _read_plan(p)
        _check_plan(res, p)
    except SpacevalError:
        raise
    except KeyError as exc:
        raise SpacevalError(f"damaged plan file: {exc.args[0]!r} is missing", where=str(p)) from None
    except (OSError, EOFError, ValueError, TypeError, zipfile.BadZipFile) as exc:
        raise SpacevalError(f"damaged plan file ({exc.__class__.__name__}: {exc})", where=str(p)) from None
    return res


def _check_plan(res: PlanResult, p: Path) -> None:
    n = res.t.size
    checks = [
        (res.t.ndim == 1 and n >= 2, "t must hold at least two knots"),
        (res.X.ndim == 2 and res.X.shape[0] == n and res.X.shape[1] == len(res.state_names),
         f"X must be {n} × {len(res.state_names)}"),
        (res.U.ndim == 2 and res.U.shape[0] == n and res.U.shape[1] == len(res.input_names),
         f"U must be {n} × {len(res.input_names)}"),
        (all(np.all(np.isfinite(a)) for a in (res.t, res.X, res.U)), "t, X and U must be finite"),
        (n < 2 or bool(np.all(np.diff(res.t) > 0)), "t must be increasing"),
        (math.isfinite(res.dt) and res.dt > 0, "dt must be positive"),
        (math.isfinite(res.alpha) and res.alpha >= 0, "alpha must be a number ≥ 0"),
        (not math.isnan(res.rho), "rho must be a number"),
    ]
    for ok, what in checks:
        if not ok:
            raise SpacevalError(f"damaged plan file: {what}", where=str(p))


def _read_plan(p: Path) -> PlanResult:
    with open_npz(p) as z:
        meta = json.loads(str(z["meta"]))
        arr = {k: z[k] for k in z.files}
    if not isinstance(meta, dict):
        raise ValueError("the metadata is not a mapping")

    num = number  # to_json writes NaN as null and ±inf as the strings "inf"/"-inf"
    # the numbers stored twice (arrays for readers of the NPZ, metadata for this reader) must agree
    for key in ("alpha", "rho", "rho_milp", "dt", "t_f"):
        if key in arr and key in meta:
            a, m = float(np.asarray(arr[key]).reshape(-1)[0]), num(meta[key])
            if not (a == m or (math.isnan(a) and math.isnan(m))):
                raise SpacevalError(f"damaged plan file: {key} is {a!r} in its array and {m!r} in its metadata "
                                    "(edited?)", where=str(p))

    stages = [StageInfo(**s) for s in meta.get("stages", [])]
    return PlanResult(
        mission=meta["mission"], t=arr["t"], state_names=tuple(str(s) for s in arr["state_names"]),
        input_names=tuple(str(s) for s in arr["input_names"]), X=arr["X"], U=arr["U"], alpha=num(meta["alpha"]),
        alpha_milp=num(meta["alpha_milp"]), rho=num(meta["rho"]), rho_milp=num(meta["rho_milp"]),
        fuel=num(meta["fuel"]), objective=num(meta["objective"]), status=meta["status"],
        mip_gap=num(meta["mip_gap"]), nodes=int(meta["nodes"]),
        solve_time_s=num(meta["solve_time_s"]), solver=meta["solver"], mode=meta["mode"],
        input_set=meta["input_set"], envelope_shape=meta["envelope_shape"], A=arr["A"], B=arr["B"], H=arr["H"],
        b=arr["b"], s=arr["s"], D_bar=arr["D_bar"], axes=tuple(int(a) for a in arr["axes"]), dt=num(meta["dt"]),
        t_f=num(meta["t_f"]), options=meta["options"], stages=stages, encoding=meta["encoding"],
        critical=meta["critical"], fixed_angles=tuple(meta.get("fixed_angles", ())), diagnosis=meta["diagnosis"],
        platform=meta.get("platform", ""), platforms=dict(meta.get("platforms") or {}),
    )
