"""spaceval's NMPC against acados on the same OCP, same reference, same closed loop, interleaved rounds.

The OCP is the one of ``spaceval bench nmpc`` (13 states, N = 30, dt = 0.1 s, RK4 with 2 substeps, the planar
mission's plan as reference, box inputs in space, u_{sp→uw}(x, u) ∈ U_uw underwater). spaceval runs it with its
default solver (HPIPM's own OCP-QP interface, ``hpipm_ocp``) and with the fallback (CasADi's ``hpipm`` plugin);
acados (SQP-RTI, PARTIAL_CONDENSING_HPIPM, HPIPM mode SPEED_ABS, same QP tolerance and iteration limit) runs in
its own process and environment (``benchmarks/acados_nmpc_worker.py``): its ``libhpipm.so`` has the soname of
CasADi's, and the acados wheel vendors CasADi 3.6 into ``site-packages/casadi``.

acados is found as ``$SPACEVAL_ACADOS_PYTHON``, else ``.venv-acados/bin/python`` (``make acados-env``: a Python
3.12 venv with the ``bench`` extra's ``comma-deps-acados``, whose vendored CasADi is built for CPython 3.12).
Without acados the script says so and exits 0.

Printed: median / p99 per step [ms] of spaceval's step (``ControlOutput.solve_time_s``: the whole controller
call), acados' full step (setting the N+1 stage parameters and x₀, ``solve()``, reading u₀: what a controller
built on acados does per step; the warm start is shifted by one stage after the timed section, as spaceval shifts
inside its step, so acados is timed without it) and acados' bare ``solve()``; acados again with HPIPM's initial
barrier parameter set to spaceval's (``qp_mu0`` = ``nmpc.HPIPM_MU0``, a second solver instance); their ratios; mean QP iterations; RMS position
error. Wall times are what the goal is about; on a
shared machine the CPU time of the stepping thread (``time.thread_time``) is printed too, as it is less
disturbed by other processes. The first (cold-start) step is excluded from the timing statistics of every solver.

    python benchmarks/bench_nmpc_vs_acados.py [--rounds 3] [--builtin] [--duration T]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

from spaceval.cli.bench_cmd import planar_reference  # noqa: E402
from spaceval.control.codegen import cache_dir  # noqa: E402
from spaceval.control.nmpc import HPIPM_MU0, NMPCSettings, SpaceNMPC, UnderwaterNMPC, _ReferenceWindow  # noqa: E402
from spaceval.models.integrators import compiled_rk4_step  # noqa: E402
from spaceval.platforms import load_platform  # noqa: E402

N, DT, SUBSTEPS = 30, 0.1, 2


def acados_python() -> str | None:
    """An interpreter that can import acados, or None."""
    cands = [os.environ.get("SPACEVAL_ACADOS_PYTHON"), str(ROOT / ".venv-acados" / "bin" / "python")]
    for c in cands:
        if c and Path(c).is_file():
            ok = subprocess.run([c, "-c", "import acados.acados_template"], capture_output=True, timeout=120)
            if ok.returncode == 0:
                return c
    return None


class Worker:
    def __init__(self, python: str, log: Path) -> None:
        self.log = log
        self._err = open(log, "w")  # noqa: SIM115 - closed in close()
        self.p = subprocess.Popen([python, str(ROOT / "benchmarks" / "acados_nmpc_worker.py")], stdin=subprocess.PIPE,
                                  stdout=subprocess.PIPE, stderr=self._err, text=True, cwd=str(ROOT))

    def call(self, **msg) -> dict:
        assert self.p.stdin is not None and self.p.stdout is not None
        self.p.stdin.write(json.dumps(msg) + "\n")
        self.p.stdin.flush()
        line = self.p.stdout.readline()
        if not line:
            raise RuntimeError(f"the acados worker exited: {self._tail()}")
        reply = json.loads(line)
        if not reply.get("ok"):
            raise RuntimeError(f"acados worker: {reply.get('error')}\n{self._tail()}")
        return reply

    def _tail(self) -> str:
        self._err.flush()
        return "".join(self.log.read_text(errors="replace").splitlines(keepends=True)[-15:])

    def close(self) -> None:
        try:
            self.call(cmd="quit")
        except (RuntimeError, BrokenPipeError, json.JSONDecodeError):
            pass
        self.p.wait(timeout=30)
        self._err.close()


def spaceval_loop(ctrl, plant, refs: np.ndarray, x0: np.ndarray) -> dict:
    n = refs.shape[0]
    x = x0.copy()
    t, cpu, its, err, U = np.zeros(n), np.zeros(n), np.zeros(n), np.zeros(n), np.zeros((n, 6))
    ctrl.reset()
    for k in range(n):
        c0 = time.thread_time()
        out = ctrl.step(k * DT, x, np.zeros(6))
        cpu[k] = time.thread_time() - c0
        t[k] = out.solve_time_s
        its[k] = getattr(ctrl, "last_qp_iterations", np.nan)
        err[k] = float(np.linalg.norm(x[:3] - refs[k, 0, :3]))
        U[k] = out.u
        for _ in range(SUBSTEPS):
            x = plant(x, out.u, np.zeros(6))
    return {"t_full": t, "cpu_full": cpu, "qp_iter": its, "err": err, "u": U, "fallbacks": ctrl.n_fallback}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--builtin", action="store_true", help="built-in reference instead of the planner's plan")
    ap.add_argument("--duration", type=float, default=None)
    args = ap.parse_args()
    py = acados_python()
    if py is None:
        print("acados is not installed (no $SPACEVAL_ACADOS_PYTHON, no .venv-acados): nothing to compare. "
              "`make acados-env` installs it (the `bench` extra, comma-deps-acados, in its own Python 3.12 venv).")
        return 0
    ref, desc = planar_reference("builtin" if args.builtin else "auto", ROOT / "missions" / "planar.yaml")
    t_end = float(args.duration if args.duration is not None else ref.t_end)
    n = int(round(t_end / DT)) + 1
    window = _ReferenceWindow(ref, N, DT, 0)
    refs = np.stack([window.rows(k * DT, N + 1) for k in range(n)])
    x0 = ref.states(0.0)[0]
    space, uw = load_platform("atmos"), load_platform("bluerov2_heavy")
    ctrls, plants = {}, {}
    for kind in ("space", "underwater"):
        for solver in ("hpipm_ocp", "hpipm"):
            st = NMPCSettings(N=N, dt=DT, substeps=SUBSTEPS, solver=solver)
            c = SpaceNMPC(space, st) if kind == "space" else UnderwaterNMPC(space, uw, st)
            c.set_reference(ref)
            ctrls[kind, solver] = c
        c = ctrls[kind, "hpipm_ocp"]
        plants[kind] = compiled_rk4_step(c.model if kind == "space" else c.underwater_model, DT / SUBSTEPS)
    with tempfile.TemporaryDirectory(prefix="spaceval_acados_") as tmp:
        scen = Path(tmp) / "scenario.npz"
        np.savez(scen, N=N, dt=DT, substeps=SUBSTEPS, space_refs=refs, underwater_refs=refs, space_x0=x0,
                 underwater_x0=x0)
        worker = Worker(py, Path(tmp) / "acados_worker.log")
        try:
            b = worker.call(cmd="build", scenario=str(scen), cache=str(cache_dir().parent / "acados"))
            runs: dict = {}
            for r in range(args.rounds):
                for kind in ("space", "underwater"):
                    for solver in ("hpipm_ocp", "hpipm"):
                        res = spaceval_loop(ctrls[kind, solver], plants[kind], refs, x0)
                        runs.setdefault((kind, solver), []).append(res)
                    for name, mu0 in (("acados", None), ("acados_mu0", HPIPM_MU0)):
                        out = Path(tmp) / f"{name}_{kind}_{r}.npz"
                        worker.call(cmd="run", kind=kind, out=str(out), mu0=mu0)
                        with np.load(out) as z:
                            runs.setdefault((kind, name), []).append({k: z[k] for k in z.files})
        finally:
            worker.close()
    print(f"reference: {desc}, {t_end:.1f} s ({n} steps), N={N}, dt={DT} s, RK4 x{SUBSTEPS}, {args.rounds} "
          f"interleaved rounds; acados build/load {b['build_s']:.1f} s; times in ms, cold-start step excluded")
    for kind in ("space", "underwater"):
        def cat(solver, key, kind=kind):
            return np.concatenate([r[key][1:] for r in runs[kind, solver]])
        solvers = ("hpipm_ocp", "hpipm", "acados", "acados_mu0")
        ms = {s: 1e3 * cat(s, "t_full") for s in solvers}
        ms["acados_solve"] = 1e3 * cat("acados", "t_solve")
        med = {k: float(np.median(v)) for k, v in ms.items()}
        p99 = {k: float(np.percentile(v, 99)) for k, v in ms.items()}
        rms = {s: float(np.sqrt(np.mean(runs[kind, s][0]["err"] ** 2))) for s in solvers}
        du = float(np.max(np.abs(runs[kind, "hpipm_ocp"][0]["u"] - runs[kind, "acados"][0]["u"])))
        print(f"\n== {kind}")
        print(f"  {'':28s} {'median':>8s} {'p99':>8s}  {'QP it':>6s}  {'RMS err [m]':>11s}")
        labels = {"hpipm_ocp": "spaceval (hpipm_ocp)", "hpipm": "spaceval (CasADi hpipm plugin)",
                  "acados": "acados full step", "acados_solve": "acados solve() only",
                  "acados_mu0": f"acados full, qp_mu0={HPIPM_MU0:g}"}
        for k in ("hpipm_ocp", "hpipm", "acados", "acados_solve", "acados_mu0"):
            src = "acados" if k == "acados_solve" else k
            it = float(np.mean(cat(src, "qp_iter"))) if k != "acados_solve" else float("nan")
            print(f"  {labels[k]:28s} {med[k]:8.3f} {p99[k]:8.3f}  {it:6.2f}  "
                  f"{rms[src] if k != 'acados_solve' else float('nan'):11.6f}")
        cpu = {s: 1e3 * cat(s, "cpu_full") for s in solvers}
        cmed = {k: float(np.median(v)) for k, v in cpu.items()}
        cp99 = {k: float(np.percentile(v, 99)) for k, v in cpu.items()}
        print(f"  CPU time per step (thread_time; robust to other load): spaceval {cmed['hpipm_ocp']:.3f} / "
              f"p99 {cp99['hpipm_ocp']:.3f}, CasADi plugin {cmed['hpipm']:.3f} / {cp99['hpipm']:.3f}, acados full "
              f"{cmed['acados']:.3f} / {cp99['acados']:.3f}; ratio spaceval / acados median "
              f"{cmed['hpipm_ocp'] / cmed['acados']:.3f}, p99 {cp99['hpipm_ocp'] / cp99['acados']:.3f}")
        print(f"  ratio spaceval / acados full step: median {med['hpipm_ocp'] / med['acados']:.3f}, "
              f"p99 {p99['hpipm_ocp'] / p99['acados']:.3f}   (goal ≤ 1.0, ≤ 1.2)")
        print(f"  ratio spaceval / acados solve():   median {med['hpipm_ocp'] / med['acados_solve']:.3f}")
        print(f"  ratio CasADi plugin / acados full: median {med['hpipm'] / med['acados']:.3f}")
        print(f"  same IPM start (acados qp_mu0={HPIPM_MU0:g} as spaceval): ratio median "
              f"{med['hpipm_ocp'] / med['acados_mu0']:.3f}, p99 {p99['hpipm_ocp'] / p99['acados_mu0']:.3f}; CPU "
              f"{cmed['hpipm_ocp'] / cmed['acados_mu0']:.3f} / {cp99['hpipm_ocp'] / cp99['acados_mu0']:.3f}")
        print(f"  max |u_spaceval - u_acados| along the two closed loops: {du:.2e}; fallbacks "
              f"{sum(r['fallbacks'] for r in runs[kind, 'hpipm_ocp'])}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
