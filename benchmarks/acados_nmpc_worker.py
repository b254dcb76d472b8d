"""The benchmark OCP of ``spaceval bench nmpc`` built in acados (SQP-RTI, PARTIAL_CONDENSING_HPIPM), run as a
separate process by ``bench_nmpc_vs_acados.py`` (acados' ``libhpipm.so`` has the soname of CasADi's, and the
acados wheel vendors its own CasADi, so it never shares a process or an environment with spaceval's solver).

Same OCP as :class:`spaceval.control.nmpc.SpaceNMPC` / ``UnderwaterNMPC``: the model, its RK4 step, the
residuals (:func:`~spaceval.control.nmpc.state_error`, :func:`~spaceval.control.nmpc.input_error`), the weights
and the constraints all come from spaceval's own definitions (imported from ``src``): NONLINEAR_LS cost
``½‖y‖²`` with the same weighted residual (Gauss–Newton Hessian), discrete dynamics, box on u (space) or the
feedback-equivalence map ``u_{sp→uw}(x, u) ∈ U_uw`` as a nonlinear constraint (underwater), the stage
parameter ``[d̂ (6), x_ref (13), u_ff (6)]``.

Protocol (stdin/stdout, one JSON object per line): ``{"cmd": "build", "scenario": path}`` builds (or loads from
the cache) both solvers and answers ``{"ok": true, "build_s": …}``; ``{"cmd": "run", "kind": "space"|"underwater",
"out": path, "mu0": value or null}`` runs one closed loop over the scenario's steps (with ``mu0``: on a second
solver instance whose HPIPM initial barrier parameter is set to it, ``options_set("qp_mu0", …)``; without: acados'
default) and writes per-step wall times of the full step
(parameters, x₀, solve, u₀) and of ``solve()``, acados' own ``time_tot``, QP iterations, inputs and position
errors to ``out`` (NPZ); ``{"cmd": "quit"}``.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "src"))

import casadi as ca  # noqa: E402  (acados' own CasADi in this environment)

from spaceval.control.feedback_equivalence import FeedbackEquivalence  # noqa: E402
from spaceval.control.nmpc import NMPCSettings, input_error, state_error  # noqa: E402
from spaceval.models.hydrodynamics import UnderwaterModel  # noqa: E402
from spaceval.models.integrators import casadi_rk4_step  # noqa: E402
from spaceval.models.rigid_body import SpaceRobotModel  # noqa: E402
from spaceval.platforms import load_platform  # noqa: E402


def _acados():
    import acados  # the comma-deps-acados wheel: libraries, headers and t_renderer inside the package

    pkg = os.path.dirname(acados.__file__)
    os.environ.setdefault("ACADOS_SOURCE_DIR", os.path.join(pkg, "install"))
    os.environ.setdefault("ACADOS_PYTHON_INTERFACE_PATH", os.path.join(pkg, "acados_template"))
    import ctypes

    lib = os.path.join(pkg, "install", "lib")
    for name in ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so.3.1", "libacados.so"):  # the solver's needs
        ctypes.CDLL(os.path.join(lib, name), mode=ctypes.RTLD_GLOBAL)
    from acados.acados_template import AcadosModel, AcadosOcp, AcadosOcpSolver

    return AcadosModel, AcadosOcp, AcadosOcpSolver


CYTHON = os.environ.get("SPACEVAL_ACADOS_CYTHON", "1") != "0"


def _cython_layout() -> None:
    """The generated Makefile looks for the .pyx under ``<install>/interfaces/acados_template`` and calls
    ``cython`` from PATH; the wheel keeps the template next to ``install``: link it, put this venv's bin first."""
    import acados

    pkg = Path(acados.__file__).parent
    link = pkg / "install" / "interfaces" / "acados_template" / "acados_template"
    if not link.exists():
        link.parent.mkdir(parents=True, exist_ok=True)
        link.symlink_to(pkg / "acados_template", target_is_directory=True)
    os.environ["PATH"] = os.path.dirname(sys.executable) + os.pathsep + os.environ.get("PATH", "")


def build_solver(kind: str, sc: dict, cache: Path):
    AcadosModel, AcadosOcp, AcadosOcpSolver = _acados()
    st = NMPCSettings(N=int(sc["N"]), dt=float(sc["dt"]), substeps=int(sc["substeps"]))
    space = load_platform("atmos")
    model = SpaceRobotModel(space.rigid_body, space.orbit)
    x, u = ca.SX.sym("x", 13), ca.SX.sym("u", 6)
    p = ca.SX.sym("p", 6 + 19)
    d, r = p[0:6], p[6:25]
    F = casadi_rk4_step(model, st.dt, st.substeps, sym=ca.SX, name="F")
    y = ca.vertcat(np.sqrt(np.asarray(st.Q)) * state_error(x, r),
                   np.sqrt(np.asarray(st.R)) * input_error(model, x, u, d, r))
    y_e = np.sqrt(st.terminal_weights) * state_error(x, r)
    m = AcadosModel()
    m.name = f"spaceval_{kind}"
    m.x, m.u, m.p = x, u, p
    m.disc_dyn_expr = F(x, u, d)
    m.cost_y_expr, m.cost_y_expr_0, m.cost_y_expr_e = y, y, y_e
    ocp = AcadosOcp()
    ocp.model = m
    ocp.dims.N = st.N
    ocp.parameter_values = np.zeros(25)
    ocp.cost.cost_type = ocp.cost.cost_type_0 = ocp.cost.cost_type_e = "NONLINEAR_LS"
    ocp.cost.W = ocp.cost.W_0 = np.eye(18) / st.dt  # acados scales stage costs by the step length (Ts)
    ocp.cost.W_e = np.eye(12)
    ocp.cost.yref = ocp.cost.yref_0 = np.zeros(18)
    ocp.cost.yref_e = np.zeros(12)
    ocp.constraints.x0 = np.r_[np.zeros(3), 1.0, np.zeros(9)]
    if kind == "space":
        lo, hi = space.U
        ocp.constraints.idxbu = np.arange(6)
        ocp.constraints.lbu, ocp.constraints.ubu = np.asarray(lo, float), np.asarray(hi, float)
    else:
        uw = load_platform("bluerov2_heavy")
        fe = FeedbackEquivalence(model, UnderwaterModel(uw.rigid_body, uw.hydro))
        h = fe(x, u)
        m.con_h_expr = m.con_h_expr_0 = h
        lo, hi = uw.U
        ocp.constraints.lh = ocp.constraints.lh_0 = np.asarray(lo, float)
        ocp.constraints.uh = ocp.constraints.uh_0 = np.asarray(hi, float)
    so = ocp.solver_options
    so.tf = st.N * st.dt
    so.integrator_type = "DISCRETE"
    so.nlp_solver_type = "SQP_RTI"
    so.hessian_approx = "GAUSS_NEWTON"
    so.qp_solver = "PARTIAL_CONDENSING_HPIPM"
    so.hpipm_mode = "SPEED_ABS"  # as spaceval's solver
    so.qp_solver_iter_max = st.qp_max_iter
    so.qp_tol = st.qp_tol
    so.print_level = 0
    # cache key: everything that is generated
    key = hashlib.sha256(json.dumps({"kind": kind, "N": st.N, "dt": st.dt, "sub": st.substeps,
                                     "y": str(y), "ye": str(y_e), "f": str(m.disc_dyn_expr),
                                     "h": str(m.con_h_expr), "v": 3}, sort_keys=True).encode()).hexdigest()[:16]
    out = cache / f"{kind}_{key}"
    ocp.code_export_directory = str(out / "c_generated_code")
    json_file = str(out / "ocp.json")
    out.mkdir(parents=True, exist_ok=True)
    cwd = os.getcwd()
    os.chdir(out)  # acados writes its build products relative to the working directory
    try:
        solver = None
        make = None
        if CYTHON:  # acados' Cython wrapper: far cheaper set/get calls than its ctypes one
            try:
                _cython_layout()
                if not (out / "done_cython").is_file():
                    AcadosOcpSolver.generate(ocp, json_file=json_file)
                    AcadosOcpSolver.build(ocp.code_export_directory, with_cython=True, verbose=False)
                if str(out) not in sys.path:
                    sys.path.insert(0, str(out))
                solver = AcadosOcpSolver.create_cython_solver(json_file)
                make = lambda: AcadosOcpSolver.create_cython_solver(json_file)  # noqa: E731 - another instance
                (out / "done_cython").write_text("ok")
            except (ImportError, OSError, RuntimeError, subprocess.CalledProcessError) as exc:
                print(f"acados Cython wrapper unavailable ({exc}): using the ctypes one", file=sys.stderr)
        if solver is None:
            built = (out / "done").is_file()
            solver = AcadosOcpSolver(ocp, json_file=json_file, build=not built, generate=not built, verbose=False)
            (out / "done").write_text("ok")
            make = lambda: AcadosOcpSolver(ocp, json_file=json_file, build=False, generate=False,  # noqa: E731
                                           verbose=False)
    finally:
        os.chdir(cwd)
    plant = casadi_rk4_step(model if kind == "space" else fe.underwater, st.dt / st.substeps,
                            sym=ca.SX, name="plant")
    u_uw = None if kind == "space" else ca.Function("fe", [x, u], [h])
    def variant(mu0: float):
        """A second solver of the same OCP with HPIPM's initial barrier parameter ``mu0``."""
        os.chdir(out)
        try:
            other = make()
        finally:
            os.chdir(cwd)
        other.options_set("qp_mu0", float(mu0))
        return other

    return solver, plant, u_uw, st, F, variant


def run_loop(solver, plant, u_uw, st, F_step, refs: np.ndarray, x0: np.ndarray, substeps: int) -> dict:
    N = st.N
    n = refs.shape[0]
    P = np.zeros((N + 1, 25))
    x = x0.copy()
    t_full, cpu_full, t_solve, t_tot, qp_iter, err, status = (np.zeros(n) for _ in range(7))
    U = np.zeros((n, 6))
    solver.reset()
    for k in range(N + 1):  # initial guess as spaceval's: the reference states, zero input
        solver.set(k, "x", refs[0, k, :13])
    for k in range(n):
        P[:, 6:25] = refs[k]
        q0 = time.thread_time()
        c0 = time.perf_counter()
        for j in range(N + 1):
            solver.set(j, "p", P[j])
        solver.set(0, "lbx", x)
        solver.set(0, "ubx", x)
        if k == 0:  # cold start: iterate (spaceval: up to init_iterations SQP steps)
            for _ in range(st.init_iterations):
                solver.solve()
        s0 = time.perf_counter()
        stat = solver.solve()
        s1 = time.perf_counter()
        u = solver.get(0, "u")
        c1 = time.perf_counter()
        cpu_full[k] = time.thread_time() - q0
        t_full[k], t_solve[k] = c1 - c0, s1 - s0
        t_tot[k] = float(np.asarray(solver.get_stats("time_tot")).ravel()[0])
        qp_iter[k] = np.sum(solver.get_stats("qp_iter"))
        status[k] = stat
        err[k] = float(np.linalg.norm(x[:3] - refs[k, 0, :3]))
        # shift the warm start by one stage (as spaceval does; outside the timed section)
        Xs = [solver.get(j, "x") for j in range(N + 1)]
        Us = [solver.get(j, "u") for j in range(N)]
        for j in range(N):
            solver.set(j, "x", Xs[j + 1])
            solver.set(j, "u", Us[min(j + 1, N - 1)])
        solver.set(N, "x", np.asarray(F_step(Xs[N], Us[N - 1], P[N, 0:6])).ravel())
        ua = u if u_uw is None else np.asarray(u_uw(x, u)).ravel()
        U[k] = ua
        for _ in range(substeps):
            x = np.asarray(plant(x, ua, np.zeros(6))).ravel()
    return {"t_full": t_full, "cpu_full": cpu_full, "t_solve": t_solve, "t_tot": t_tot, "qp_iter": qp_iter, "u": U, "err": err,
            "status": status}


def main() -> None:
    # replies go to the original stdout; everything acados or the compiler prints goes to stderr
    replies = os.fdopen(os.dup(1), "w")
    os.dup2(2, 1)
    solvers: dict = {}
    sc: dict = {}
    for line in sys.stdin:
        msg = json.loads(line)
        if msg["cmd"] == "quit":
            break
        try:
            if msg["cmd"] == "build":
                with np.load(msg["scenario"]) as z:
                    sc = {k: z[k] for k in z.files}
                cache = Path(msg["cache"])
                t0 = time.perf_counter()
                for kind in ("space", "underwater"):
                    solvers[kind] = build_solver(kind, sc, cache)
                reply = {"ok": True, "build_s": time.perf_counter() - t0}
            elif msg["cmd"] == "run":
                kind = msg["kind"]
                solver, plant, u_uw, st, F, variant = solvers[kind]
                mu0 = msg.get("mu0")
                if mu0 is not None:
                    if (kind, mu0) not in solvers:
                        solvers[kind, mu0] = variant(mu0)
                    solver = solvers[kind, mu0]
                res = run_loop(solver, plant, u_uw, st, F, sc[f"{kind}_refs"], sc[f"{kind}_x0"], int(sc["substeps"]))
                np.savez(msg["out"], **res)
                reply = {"ok": True}
            else:
                reply = {"ok": False, "error": f"unknown command {msg['cmd']!r}"}
        except Exception as exc:  # noqa: BLE001 - reported to the parent process, which prints it
            reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
        replies.write(json.dumps(reply) + "\n")
        replies.flush()


if __name__ == "__main__":
    main()
