"""``spaceval campaign MISSION --runs N -o DIR``: how often is the underwater verdict right? (docs/campaigns.md)"""

from __future__ import annotations

import argparse
import re
import sys
from typing import Any

from spaceval.cli.args import add_controller_args, controllers_from_args, real, seed, whole
from spaceval.cli.output import configure_logging, print_json, print_rows
from spaceval.errors import SpacevalError


def _profiles(text: str) -> tuple[str, ...]:
    from spaceval.campaign.sampling import PROFILES

    names = tuple(p.strip() for p in text.split(",") if p.strip())
    bad = [p for p in names if p not in PROFILES]
    if bad or not names:
        raise argparse.ArgumentTypeError(f"expected a comma-separated selection of {','.join(PROFILES)}, got '{text}'")
    return names


_ADDRESS = re.compile(r"(?:(?:tcp|tls|ucx|ws|wss)://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]*):([0-9]{1,5})")


def address(kind: str):
    """An argparse type: a Dask address with a port (``--scheduler [tcp://]HOST:PORT``, ``--dashboard [HOST]:PORT``),
    checked before any work (Dask's own errors come as tracebacks, after the plan)."""
    def parse(text: str) -> str:
        m = _ADDRESS.fullmatch(text.strip())
        if not m or int(m.group(2)) > 65535 or (kind == "scheduler" and not m.group(1)):
            form = "[tcp://]HOST:PORT, e.g. tcp://10.0.0.5:8786" if kind == "scheduler" else "[HOST]:PORT, e.g. :8787"
            raise argparse.ArgumentTypeError(f"expected {form}, got {text!r}")
        return text.strip()
    return parse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("campaign", help="many sampled runs on both robots (Dask): false-evidence and miss rates",
                       description="Plan and map the mission once, then fly N sampled scenarios on both robots "
                                   "(disturbance scale, direction and time profile, model mismatch, sensor noise, "
                                   "thruster faults) on Dask workers, and measure how often the underwater verdict "
                                   "is wrong: the false-evidence rate (space violated | underwater PASS) and the "
                                   "miss rate (underwater FAIL | space satisfied) with 95 % intervals. Each run's "
                                   "row is kept as it finishes; the same command resumes. Writes DIR/runs.parquet, "
                                   "summary.json, figures and index.html.")
    p.add_argument("mission", metavar="MISSION", help="mission YAML file")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="campaign directory (created; resumed if it "
                                                                     "holds the same campaign)")
    p.add_argument("--runs", type=whole(1, 10**6, "runs"), default=None, metavar="N",
                   help="number of runs (required unless --rerun)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--workers", type=whole(1, 1024, "workers"), default=2, metavar="W",
                       help="local Dask worker processes, one thread each (default 2)")
    where.add_argument("--scheduler", metavar="ADDRESS", type=address("scheduler"),
                       help="an existing Dask scheduler, e.g. tcp://10.0.0.5:8786 (the scheduler and every worker "
                            "need the same spaceval installed: checked before any run)")
    p.add_argument("--wait-workers", type=real(0.0, 7 * 86400.0, lo_open=True, name="wait-workers"), default=None,
                   metavar="SECONDS",
                   help="with --scheduler: how long to wait for a worker to connect (at the start, or when every "
                        "worker left) before stopping (default 600; a SLURM job may queue longer)")
    p.add_argument("--dashboard", metavar="ADDRESS", default=None, type=address("dashboard"),
                   help="serve the local cluster's Dask dashboard there, e.g. :8787 (default: none)")
    p.add_argument("--seed", type=seed, default=0, help="campaign seed, 0 to 2^32 − 1 (default 0); run i's scenario "
                                                       "depends on (seed, i) only")
    p.add_argument("--max-scale", type=real(0.0, 10.0), default=2.0, metavar="S",
                   help="disturbance scales are drawn in [0, S]·α*·D (default 2)")
    p.add_argument("--scale-distribution", choices=("uniform", "premise"), default="uniform",  # SCALE_DISTRIBUTIONS
                   help="how the scale is drawn: uniform on [0, S] (default), or premise: a share (--premise-share) "
                        "uniform on [0, 1] and the rest uniform on [0, S], each run weighted back to the uniform "
                        "(docs/campaigns.md)")
    p.add_argument("--premise-share", type=real(0.0, 0.99), default=0.8, metavar="F",
                   help="with --scale-distribution premise: the share of runs drawn on [0, 1] (default 0.8)")
    p.add_argument("--fault-probability", type=real(0.0, 1.0), default=0.3, metavar="P",
                   help="share of runs with a thruster fault (default 0.3)")
    p.add_argument("--profiles", type=_profiles, default=None, metavar="LIST",
                   help="disturbance time profiles drawn from (default constant,drift,gusts,switching)")
    p.add_argument("--preroll", type=real(0.0, 60.0), default=5.0, metavar="SECONDS",
                   help="the robots hold their start pose this long before the mission (default 5)")
    p.add_argument("--fault-match", choices=("index", "authority", "alpha"), default="index",  # sampling.FAULT_MATCHES
                   help="which thruster fails on each robot: the same index (default); underwater the one whose "
                        "loss leaves the closest share of the control authority (force and torque envelopes); or "
                        "alpha: the underwater fault whose α under the fault along the plan keeps the space "
                        "robot's share of α (docs/campaigns.md)")
    add_controller_args(p)
    p.add_argument("--no-compile", action="store_true", help="do not compile the NMPC (slower, no C compiler)")
    p.add_argument("--worst", type=whole(0, 100, "worst"), default=3, metavar="K",
                   help="write full reports of the K worst runs into DIR/worst/<i>/ (default 3)")
    p.add_argument("--retry-failed", action="store_true", help="run again the runs recorded with an error")
    p.add_argument("--rerun", type=whole(0, 10**6, "rerun"), default=None, metavar="I",
                   help="re-create run I of the campaign (same options and seed) as a full report in DIR")
    p.add_argument("--plan", metavar="DIR", default=None,
                   help="with --rerun: fly with the plan saved in DIR (the campaign's directory, its plan/ folder, "
                        "or a `spaceval plan`/`validate` output of the mission) instead of planning again")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument("--json", action="store_true", help="print summary.json")
    p.set_defaults(func=cmd_campaign)


class Bar:
    """The campaign's tqdm bar: runs done, failed and the running false-evidence count."""

    def __init__(self, enabled: bool) -> None:
        self.enabled = enabled
        self.bar: Any = None

    def __call__(self, done: int, failed: int, false_evidence: int, passed: int, total: int) -> None:
        if not self.enabled:
            return
        if self.bar is None:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=done, desc="campaign", unit="run", file=sys.stderr,
                            mininterval=0.5, dynamic_ncols=True)
        self.bar.update(done - self.bar.n)
        self.bar.set_postfix_str(f"failed {failed}, false evidence {false_evidence}/{passed} PASS", refresh=True)

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def _rate(r: dict[str, Any], bound: bool = False) -> str:
    if r["estimate"] is None:
        return "n/a (no run in the condition)"
    lo, hi = r["ci95"]
    up = f"; one-sided 95 % upper bound {r['upper95']:.4f}" if bound and r.get("upper95") is not None else ""
    return f"{r['k']}/{r['n']} = {r['estimate']:.3f}  (95 % CI {lo:.3f}–{hi:.3f}, Clopper–Pearson{up})"


def _weighted(r: dict[str, Any]) -> str:
    if r["estimate"] is None:
        return "n/a (no run in the condition)"
    lo, hi = r["ci95"]
    return (f"{r['estimate']:.4f} over {r['n']} runs (n_eff {r['n_eff']:.0f}; 95 % CI {lo:.4f}–{hi:.4f}; "
            f"one-sided upper bound {r['upper95']:.4f})")


def _misses(m: dict[str, Any]) -> str:
    parts = [f"{c.replace('_', ' ')} {v['runs']}" for c, v in m["by_cause"].items() if v["runs"]]
    return f"{m['misses']} of {m['space_satisfied']}: " + (", ".join(parts) or "none")


def options_from_args(args: argparse.Namespace) -> Any:
    """The :class:`~spaceval.campaign.sampling.CampaignOptions` the command line names (what
    :func:`~spaceval.campaign.driver.cli_command` writes back for a rerun)."""
    from spaceval.campaign.sampling import PROFILES, CampaignOptions
    from spaceval.mission import load_mission

    controllers = controllers_from_args(args, load_mission(args.mission))
    return CampaignOptions(seed=args.seed, max_scale=args.max_scale, fault_probability=args.fault_probability,
                           profiles=args.profiles or PROFILES, preroll_s=args.preroll, compiled=not args.no_compile,
                           fault_match=args.fault_match, controllers=controllers,
                           scale_distribution=args.scale_distribution, premise_share=args.premise_share)


def cmd_campaign(args: argparse.Namespace) -> int:
    from spaceval.campaign.driver import context, rerun, run_campaign, saved_plan_dir
    from spaceval.mission import load_mission

    quiet = args.quiet or args.json
    configure_logging(verbose=not quiet)
    opts = options_from_args(args)
    if args.wait_workers is not None and args.scheduler is None:
        raise SpacevalError("only with --scheduler (a local cluster starts its own workers)",
                            where="--wait-workers")
    if args.plan is not None and args.rerun is None:
        raise SpacevalError("--plan goes with --rerun I (a campaign keeps and reuses its own plan in DIR/plan/)",
                            where="--plan")
    if args.rerun is not None:
        saved = None if args.plan is None else saved_plan_dir(args.plan)
        s = rerun(context(load_mission(args.mission), opts, saved=saved), args.rerun, args.out)
        if args.json:
            print_json(s)
        else:
            print_rows([("run", str(args.rerun)), ("underwater", s["underwater"]["verdict"]),
                        ("space", f"{s['space']['satisfaction']} (ρ = {s['space']['robustness']:.3f})"),
                        ("report", f"{args.out}/index.html")])
        return 0
    if args.runs is None:
        raise SpacevalError("campaign: give the number of runs with --runs N (or --rerun I)")
    bar = Bar(enabled=not quiet)
    try:
        s = run_campaign(args.mission, args.out, args.runs, opts, workers=args.workers, scheduler=args.scheduler,
                         worst=args.worst, progress=bar, retry_failed=args.retry_failed,
                         dashboard=args.dashboard, worker_wait_s=args.wait_workers)
    finally:
        bar.close()
    if args.json:
        print_json(s)
        return 0
    c = s["confusion"]
    fu = s["faults"]["underwater"]
    rows = [("runs", f"{s['completed']} completed, {s['failed']} failed of {s['runs']}"),
            ("confusion", "underwater PASS: space satisfied {} / violated {};  FAIL: satisfied {} / violated {}".format(
                c["PASS"]["satisfied"], c["PASS"]["violated"], c["FAIL"]["satisfied"], c["FAIL"]["violated"])),
            ("false evidence", _rate(s["false_evidence_rate"], bound=True)),
            ("miss rate", _rate(s["miss_rate"])),
            (f"within α*·D_sp ({s['within_space_bounds']['runs']})",
             f"false evidence {_rate(s['within_space_bounds']['false_evidence_rate'], bound=True)}; "
             f"miss {_rate(s['within_space_bounds']['miss_rate'])}"),
            *([("weighted to uniform s", "false evidence within α*·D_sp "
                + _weighted(s["within_space_bounds"]["weighted"]["false_evidence_rate"]))]
              if "weighted" in s["within_space_bounds"] else []),
            ("misses by cause", _misses(s["misses"]["all"])),
            ("… within α*·D_sp", _misses(s["misses"]["within_space_bounds"])),
            ("faults flagged", _rate(fu["fraction_flagged"])),
            ("without faults", f"false evidence {_rate(s['by_fault']['none']['false_evidence_rate'])}"
             if "none" in s["by_fault"] else "every run had a fault"),
            ("NMPC fallbacks", "runs with a fallback: underwater {}, space {}; with a restart: {}, {}{}".format(
                s["solver_fallbacks"]["underwater"]["runs"], s["solver_fallbacks"]["space"]["runs"],
                s["solver_fallbacks"]["underwater"]["restarted_runs"], s["solver_fallbacks"]["space"]["restarted_runs"],
                "".join(f"; worst {side}: run {m[0]['index']} ({m[0]['fallbacks']} steps)"
                        for side, m in (("underwater", s["solver_fallbacks"]["underwater"]["most"]),
                                        ("space", s["solver_fallbacks"]["space"]["most"])) if m))),
            ("controllers", "; ".join(f"{role} {', '.join(c['entries']) or '?'}"
                                      for role, c in s["controllers"].items())),
            ("report", f"{args.out}/index.html")]
    print_rows(rows)
    for w in s["worst_runs"][:5]:
        print(f"  run {w['index']} ({w['why']}): {w['command']}")
    return 0
