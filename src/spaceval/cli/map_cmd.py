"""``spaceval map DIR``: re-time a written space plan for the underwater robot (paper eq. 15)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from spaceval.atomic import output_dir
from spaceval.cli.output import print_json, print_rows
from spaceval.errors import SpacevalError
from spaceval.mapping.io import map_plan, write_mapping
from spaceval.mission import load_mission
from spaceval.planning.plan_io import read_plan
from spaceval.platforms import load_platform
from spaceval.validation.integrity import verify_plan_dir


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("map", help="time-scale a plan for the underwater robot at equal α (eq. 15)",
                       description="Find the smallest underwater time step whose inputs fit U_uw ⊖ α*·K·D_uw "
                                   "along the space plan's poses; write DIR/underwater_plan.csv, "
                                   "underwater_plan.npz and mapping.json.")
    p.add_argument("plan_dir", metavar="DIR", help="directory written by `spaceval plan`")
    p.add_argument("--mission", metavar="MISSION", help="mission file (default: the one the plan records)")
    p.add_argument("--platform", metavar="NAME", help="underwater platform: a shipped name or a YAML file (relative "
                   "to the working directory; default: the mission's)")
    p.add_argument("--accept-changed", action="store_true",
                   help="map even if the mission or plan file changed since planning (SHA-256 differs); a plan that "
                        "no longer certifies against the mission is refused anyway")
    p.add_argument("--json", action="store_true", help="print mapping.json")
    p.add_argument("--quiet", action="store_true", help="print nothing (errors still go to stderr)")
    p.set_defaults(func=cmd_map)


def mission_of(plan_dir: Path, override: str | None) -> str:
    if override:
        return override
    summary = plan_dir / "summary.json"
    try:
        data = json.loads(summary.read_text(encoding="utf-8-sig"))
    except FileNotFoundError:
        raise SpacevalError("no summary.json: is this a directory written by `spaceval plan`?",
                            where=str(plan_dir)) from None
    except json.JSONDecodeError as exc:
        raise SpacevalError(f"summary.json is not valid JSON ({exc.msg}, line {exc.lineno})",
                            where=str(summary)) from None
    except UnicodeDecodeError as exc:
        raise SpacevalError(f"summary.json is not UTF-8 text (byte {exc.start})", where=str(summary)) from None
    except OSError as exc:
        raise SpacevalError(f"cannot read summary.json ({exc.strerror})", where=str(summary)) from None
    f = data.get("mission_file") if isinstance(data, dict) else None
    if f is not None and not isinstance(f, str):
        raise SpacevalError("field mission_file: expected a file name", where=str(summary))
    if not f:
        raise SpacevalError("the plan does not record its mission file: pass --mission", where=str(summary))
    return str(f)


def cmd_map(args: argparse.Namespace) -> int:
    d = Path(args.plan_dir)
    if not d.is_dir():
        raise SpacevalError("not a directory", where=str(d))
    # under the directory's lock: read the plan, then add the mapping files to a copy and swap it in
    with output_dir(d, command="map", keep_existing=True) as stage:
        mission = load_mission(mission_of(d, args.mission))
        plan = read_plan(d)  # a damaged file is named as such first
        # the plan re-verified against the mission (hashes since planning, ρ and the cheap certification)
        verify_plan_dir(d, mission, json.loads((d / "summary.json").read_text(encoding="utf-8-sig")), None,
                        args.accept_changed)
        m = map_plan(mission, plan, load_platform(args.platform) if args.platform else None)  # from here
        write_mapping(m, stage)
    s = m.summary()
    if args.json:
        print_json(s)
        return 0
    if args.quiet:
        return 0
    rows = [
        ("platform", s["platform"]),
        ("dt", f"{s['dt_space']:g} s (space) -> {s['dt_underwater']:.4g} s (underwater)"),
        ("t_f", f"{s['t_f_space']:g} s -> {s['t_f_underwater']:.4g} s  (speed-up {s['speedup']:.3f}x)"),
        ("alpha", f"{s['alpha']:.6g} imposed, {s['alpha_underwater']:.6g} recomputed from the underwater inputs"),
        ("rho", f"{s['rho_space']:.6g} (space), {s['rho_underwater']:.6g} (underwater, φ_uw)"),
        ("phi_uw", s["formula_underwater"]),
        ("binding", f"knot {s['binding']['knot']} (t = {s['binding']['t']:.4g} s), face {s['binding']['face']}"),
        ("certified", "yes" if s["certified"] else "NO"),
        ("output", str(d)),
    ]
    print_rows(rows)
    return 0
