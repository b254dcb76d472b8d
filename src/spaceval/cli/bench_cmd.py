"""``spaceval bench nmpc``: closed-loop timing and tracking of the space NMPC and the feedback-equivalent NMPC.

Both controllers track the planar mission's reference (the planner's plan of ``missions/planar.yaml`` if it can
be computed, else a built-in smooth reference through the region centres) in a simple closed loop: the space
NMPC drives M_sp (ATMOS), the underwater NMPC drives M_uw (BlueROV2 Heavy) through u_uw = u_{sp→uw}(x, u),
both integrated with ``compiled_rk4_step`` (the input held over the control period). Reported: median / p99 of
the per-step wall time of the real-time iteration and the RMS position error of RTI relative to the same OCP
solved to convergence (SQP until ‖Δw‖∞ < tol) in the same loop.
"""

from __future__ import annotations

import argparse
import json
import logging
import time
from pathlib import Path
from typing import Any

import numpy as np

from spaceval.cli.args import real
from spaceval.cli.output import configure_logging
from spaceval.control.nmpc import NMPCSettings, SpaceNMPC, UnderwaterNMPC
from spaceval.control.reference import Reference
from spaceval.errors import SpacevalError
from spaceval.models.integrators import compiled_rk4_step
from spaceval.platforms import load_platform

log = logging.getLogger(__name__)

#: region centres of the planar mission (x, y, yaw), visited over 75 s (built-in reference)
PLANAR_CENTRES = np.array([[1.5, 0.0, 0.0], [2.0, 0.5, -np.pi / 2], [2.25, -0.5, -np.pi / 2],
                           [3.0, 0.5, np.pi / 2], [4.0, 0.0, 0.0]])
PLANAR_TIMES = np.array([0.0, 18.75, 37.5, 56.25, 75.0])


def builtin_planar_reference() -> Reference:
    """A smooth planar reference through :data:`PLANAR_CENTRES` (Catmull–Rom velocities, at rest at the ends)."""
    t, c = PLANAR_TIMES, PLANAR_CENTRES
    vel = np.zeros_like(c)
    vel[1:-1] = (c[2:] - c[:-2]) / (t[2:] - t[:-2])[:, None]
    pose = np.zeros((t.size, 6))
    pose[:, 0:2], pose[:, 5] = c[:, 0:2], c[:, 2]
    v6 = np.zeros((t.size, 6))
    v6[:, 0:2], v6[:, 5] = vel[:, 0:2], vel[:, 2]
    return Reference.from_knots(t, pose, v6)


def planar_reference(source: str = "auto", mission: str | Path = "missions/planar.yaml") -> tuple[Reference, str]:
    """(reference, description): the planner's plan of ``mission`` (``source`` 'plan' or 'auto') or the
    built-in reference ('builtin', or 'auto' when planning is unavailable)."""
    if source in ("auto", "plan"):
        try:
            from spaceval.mission.loader import load_mission
            from spaceval.planning import plan

            log.info("planning %s for the reference", mission)
            res = plan(load_mission(mission), time_limit=60.0)
            return Reference.from_plan(res), f"plan of {mission} (rho={res.rho:.3f})"
        except (ImportError, SpacevalError, OSError, RuntimeError, ValueError, TypeError, AttributeError) as exc:
            if source == "plan":
                raise SpacevalError(f"planning failed: {exc}", where=str(mission)) from exc
            log.info("planner unavailable (%s): using the built-in planar reference", exc)
    return builtin_planar_reference(), "built-in planar reference through the region centres"


def _closed_loop(ctrl: Any, plant: Any, ref: Reference, x0: np.ndarray, t_end: float, dt: float,
                 substeps: int) -> dict[str, Any]:
    x = x0.copy()
    times, errs = [], []
    n = int(round(t_end / dt))
    for k in range(n + 1):
        t = k * dt
        out = ctrl.step(t, x, np.zeros(6))
        times.append(out.solve_time_s)
        errs.append(float(np.linalg.norm(x[:3] - ref.states(t)[0, :3])))
        for _ in range(substeps):
            x = plant(x, out.u, np.zeros(6))
    return {"times": np.array(times), "errors": np.array(errs), "fallbacks": ctrl.n_fallback}


def run_nmpc_benchmark(compiled: bool = True, solver: str = "hpipm_ocp", duration: float | None = None,
                       reference: str = "auto", N: int = 30, dt: float = 0.1, substeps: int = 2,
                       converged: bool = True, fallback_solver: str | None = "hpipm",
                       **overrides: Any) -> dict[str, Any]:
    """Run the benchmark; returns the JSON-able result (times in ms, errors in m).

    ``duration`` [s] defaults to the reference's length; ``converged=False`` skips the SQP reference runs
    (the ratios are then NaN); ``fallback_solver`` (default the CasADi ``hpipm`` plugin, the fallback of
    ``hpipm_ocp``) is run in the same loop after each RTI run and reported as ``{kind}_fallback_*`` with the
    ratio ``{kind}_speedup_vs_fallback``; ``overrides`` are further :class:`NMPCSettings` fields.
    """
    space, uw = load_platform("atmos"), load_platform("bluerov2_heavy")
    ref, ref_desc = planar_reference(reference)
    t_end = float(duration if duration is not None else ref.t_end)
    x0 = ref.states(0.0)[0]
    result: dict[str, Any] = {"reference": ref_desc, "duration_s": t_end, "N": N, "dt": dt, "solver": solver,
                              "compiled": compiled}
    runs: dict[str, dict[str, Any]] = {}
    variants = [("rti", solver)]
    if fallback_solver and fallback_solver != solver:
        variants.append(("fallback", fallback_solver))
    if converged:
        variants.append(("sqp", solver))
    for kind in ("space", "underwater"):
        for tag, slv in variants:
            mode = "sqp" if tag == "sqp" else "rti"
            log.info("%s NMPC, %s (%s): %.1f s closed loop", kind, "converged SQP" if tag == "sqp" else
                     f"real-time iteration{' with the fallback solver' if tag == 'fallback' else ''}", slv, t_end)
            st = NMPCSettings(N=N, dt=dt, solver=slv, compiled=compiled, mode=mode, **overrides)
            t_build = time.perf_counter()
            if kind == "space":
                ctrl: Any = SpaceNMPC(space, st)
                plant = compiled_rk4_step(ctrl.model, dt / substeps)
            else:
                ctrl = UnderwaterNMPC(space, uw, st)
                plant = compiled_rk4_step(ctrl.underwater_model, dt / substeps)
            build = time.perf_counter() - t_build
            ctrl.set_reference(ref)
            r = _closed_loop(ctrl, plant, ref, x0, t_end, dt, substeps)
            r["build_s"] = build
            runs[f"{kind}_{tag}"] = r
    for kind in ("space", "underwater"):
        r = runs[f"{kind}_rti"]
        ms = r["times"] * 1e3
        result[f"{kind}_median_ms"] = float(np.median(ms))
        result[f"{kind}_p99_ms"] = float(np.percentile(ms, 99))
        result[f"{kind}_max_ms"] = float(np.max(ms))
        result[f"{kind}_rms_error_m"] = float(np.sqrt(np.mean(r["errors"] ** 2)))
        result[f"{kind}_fallbacks"] = int(r["fallbacks"])
        result[f"{kind}_build_s"] = float(r["build_s"])
        if f"{kind}_fallback" in runs:
            fb = runs[f"{kind}_fallback"]["times"] * 1e3
            result[f"{kind}_fallback_median_ms"] = float(np.median(fb))
            result[f"{kind}_fallback_p99_ms"] = float(np.percentile(fb, 99))
            result[f"{kind}_speedup_vs_fallback"] = float(np.median(fb) / np.median(ms))
        if converged:
            c = runs[f"{kind}_sqp"]
            rms_c = float(np.sqrt(np.mean(c["errors"] ** 2)))
            result[f"{kind}_rms_error_converged_m"] = rms_c
            result[f"{kind}_converged_median_ms"] = float(np.median(c["times"]) * 1e3)
            result[f"{kind}_tracking_error_ratio"] = result[f"{kind}_rms_error_m"] / rms_c if rms_c > 0 else 1.0
        else:
            result[f"{kind}_tracking_error_ratio"] = float("nan")
    result["tracking_error_ratio"] = result["space_tracking_error_ratio"]
    result["goals"] = {"space_median_ms": 1.0, "space_p99_ms": 3.0, "underwater_median_ms": 2.0,
                       "underwater_p99_ms": 5.0, "tracking_error_ratio": 1.05}
    return result


def _cmd(args: argparse.Namespace) -> int:
    if args.target != "nmpc":
        raise SpacevalError(f"unknown benchmark {args.target!r} (available: nmpc)")
    configure_logging(verbose=not (args.quiet or args.json))
    res = run_nmpc_benchmark(compiled=not args.no_compile, solver=args.solver, duration=args.duration,
                             reference=args.reference, converged=not args.no_converged,
                             fallback_solver=args.fallback_solver or None)
    if args.json:
        print(json.dumps(res, indent=2))
    else:
        print(f"reference: {res['reference']} ({res['duration_s']:.1f} s), N={res['N']}, dt={res['dt']} s, "
              f"solver {res['solver']}, compiled {res['compiled']}")
        for kind in ("space", "underwater"):
            print(f"{kind:>10}: median {res[f'{kind}_median_ms']:.3f} ms, p99 {res[f'{kind}_p99_ms']:.3f} ms, "
                  f"max {res[f'{kind}_max_ms']:.3f} ms, RMS error {res[f'{kind}_rms_error_m']:.4f} m, "
                  f"ratio to converged {res[f'{kind}_tracking_error_ratio']:.4f}, "
                  f"fallbacks {res[f'{kind}_fallbacks']}")
            if f"{kind}_fallback_median_ms" in res:
                print(f"{'':>10}  fallback solver {args.fallback_solver}: median "
                      f"{res[f'{kind}_fallback_median_ms']:.3f} ms, p99 {res[f'{kind}_fallback_p99_ms']:.3f} ms "
                      f"({res[f'{kind}_speedup_vs_fallback']:.2f}× slower)")
    return 0


def register(sub: Any) -> None:
    """Add ``bench`` to the CLI."""
    p = sub.add_parser("bench", help="benchmarks (nmpc: closed-loop NMPC timing and tracking)",
                       description="nmpc: fly the planar mission's reference (its plan, or a built-in reference "
                                   "through the region centres) in a closed loop with the space NMPC on ATMOS and "
                                   "the feedback-equivalent NMPC on the BlueROV2 Heavy; report the median, p99 and "
                                   "maximum solve time per step, the RMS tracking error against the same OCP "
                                   "solved to convergence, and a fallback solver's times in the same loop. "
                                   "docs/control.md.")
    p.add_argument("target", choices=["nmpc"], help="what to benchmark")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    p.add_argument("--solver", default="hpipm_ocp", choices=("hpipm_ocp", "hpipm", "osqp", "qrqp"),
                   help="hpipm_ocp (HPIPM's OCP interface, default) or a CasADi QP plugin (hpipm, osqp, qrqp)")
    p.add_argument("--fallback-solver", default="hpipm", choices=("", "hpipm_ocp", "hpipm", "osqp", "qrqp"),
                   help="also run this solver in the same loop and report it ('' to skip)")
    p.add_argument("--no-compile", action="store_true", help="use the CasADi VM instead of compiled code")
    p.add_argument("--duration", type=real(0.0, 3600.0, lo_open=True), default=None,
                   help="simulated time [s], at most 3600 (default: the reference's)")
    p.add_argument("--reference", choices=["auto", "plan", "builtin"], default="auto",
                   help="plan the planar mission, or use the built-in reference")
    p.add_argument("--no-converged", action="store_true", help="skip the converged (SQP) reference runs")
    p.add_argument("--quiet", action="store_true", help="no progress lines: only the result")
    p.set_defaults(func=_cmd)
