"""``spaceval plan MISSION -o DIR``: the robust STL MILP planner (paper eq. 14), certified, with its files."""

from __future__ import annotations

import argparse

from spaceval.atomic import output_dir
from spaceval.cli.args import real
from spaceval.cli.output import configure_logging, print_json, print_rows, stderr_to
from spaceval.errors import SpacevalError
from spaceval.mission import load_mission
from spaceval.planning.certify import certify
from spaceval.planning.plan_io import write_plan
from spaceval.planning.planner import plan
from spaceval.planning.solvers import SOLVERS
from spaceval.report.writer import save_plan_figure


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("plan", help="plan a mission with the robust STL MILP (max ρ, max α, min fuel)",
                       description="Solve the robust planning problem of paper eq. (14) on the linear space "
                                   "model, certify the plan (robustness, input set, dynamics, nonlinear "
                                   "tracking) and write DIR/plan.csv, plan.npz, summary.json and plan.png.")
    p.add_argument("mission", metavar="MISSION", help="mission YAML file")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="output directory (created)")
    p.add_argument("--solver", choices=SOLVERS, help="MILP solver (default: the mission's, else highs)")
    p.add_argument("--time-limit", type=real(0.0, 1e6, lo_open=True), metavar="S",
                   help="total MILP wall-time limit [s]")
    p.add_argument("--mode", choices=("weighted", "lexicographic"), help="objective: staged (max ρ, then α, then fuel; the default) or eq. 14 weights")
    p.add_argument("--input-set", choices=("envelope", "box"), help="U_spL: inscribed envelope polytope or box U")
    p.add_argument("--no-nonlinear", action="store_true", help="skip the nonlinear (IPOPT) tracking check")
    p.add_argument("--quiet", action="store_true",
                   help="no progress lines (the solver's log always goes to DIR/solver.log)")
    p.add_argument("--json", action="store_true", help="print summary.json instead of the table")
    p.set_defaults(func=cmd_plan)


def cmd_plan(args: argparse.Namespace) -> int:
    configure_logging(verbose=not (args.quiet or args.json))
    m = load_mission(args.mission)
    quiet = args.quiet or args.json
    with output_dir(args.out, command="plan") as stage, stderr_to(stage / "solver.log" if quiet else None):
        res = plan(m, verbose=not quiet, solver=args.solver, time_limit=args.time_limit, mode=args.mode,
                   input_set=args.input_set, log_file=stage / "solver.log")
        rep = certify(res, m, nonlinear=not args.no_nonlinear)
        cert = rep.as_dict()
        write_plan(res, stage, m, cert, figure=lambda p: save_plan_figure(res, m, p))
    summary = res.summary()
    summary.update({"certified": rep.certified, "certification": cert, "out": str(args.out)})
    if args.json:
        print_json(summary)
    else:
        rows = [("mission", f"{m.name}  ({m.file})"), ("alpha*", f"{res.alpha:.6g}"), ("rho", f"{res.rho:.6g}"),
                ("t_f", f"{res.t_f:g} s  ({res.t.size} knots, dt {res.dt:g} s)"),
                ("U_spL", f"{res.input_set}" + (f" ({res.envelope_shape})" if res.input_set == "envelope" else "")),
                ("fuel J", f"{res.fuel:.6g}"), ("status", f"{res.status}  ({res.solver}, {res.mode})"),
                ("mip gap", f"{res.mip_gap:.3g}"), ("nodes", str(res.nodes)),
                ("solve time", f"{res.solve_time_s:.2f} s"),
                ("certified", "yes" if rep.certified else "NO")]
        rows += [(f"  {c.name}", ("pass  " if c.passed else "FAIL  ") + c.detail) for c in rep.checks]
        rows.append(("output", str(args.out)))
        print_rows(rows)
    if res.diagnosis and res.rho < 0:
        # the diagnosis is one line, or a line and the explanation's indented lines: the output note ends the first
        head, _, rest = res.diagnosis.partition("\n")
        raise SpacevalError(f"mission '{m.name}': {head} (plan written to {args.out})" + (f"\n{rest}" if rest else ""))
    return 0
