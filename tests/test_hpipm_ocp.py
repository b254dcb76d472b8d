"""HPIPM's own OCP-QP interface (spaceval.control.hpipm_ocp) and the NMPC's structured QP path built on it.

The binding is checked against an independent solver (CasADi's active-set ``qrqp``) on random OCP QPs with the
initial state eliminated, active input boxes and one-sided (masked) general constraints; the NMPC path against
the CasADi ``hpipm`` plugin (the fallback) on the same OCPs.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pytest

from spaceval.control.hpipm_ocp import HpipmOcpQP
from spaceval.control.nmpc import HPIPM_MODE, NMPCSettings, SpaceNMPC, UnderwaterNMPC
from spaceval.control.reference import Reference
from spaceval.models.integrators import compiled_rk4_step
from spaceval.models.quaternion import quat_from_euler
from spaceval.platforms import load_platform


def _random_ocp(seed: int, N: int = 6, nx: int = 3, nu: int = 2):
    rng = np.random.default_rng(seed)
    A = [0.4 * rng.normal(size=(nx, nx)) for _ in range(N)]
    B = [rng.normal(size=(nx, nu)) for _ in range(N)]
    b = [rng.normal(size=nx) for _ in range(N)]
    H = []
    for _ in range(N + 1):
        m = rng.normal(size=(nx + nu, nx + nu))
        H.append(m @ m.T + np.eye(nx + nu))
    g = [3.0 * rng.normal(size=nx + nu) for _ in range(N + 1)]
    C = [0.2 * rng.normal(size=(1, nx)) for _ in range(N)]
    D = [rng.normal(size=(1, nu)) for _ in range(N)]
    return A, B, b, H, g, C, D


def _oracle(A, B, b, H, g, C, D, ubox, lg, ug):
    """The same QP in CasADi's qrqp (variables u0, x1, u1, …, xN)."""
    N, nx, nu = len(A), A[0].shape[0], B[0].shape[1]
    xs = [None] + [ca.MX.sym(f"x{k}", nx) for k in range(1, N + 1)]
    us = [ca.MX.sym(f"u{k}", nu) for k in range(N)]
    J, cons, lo, hi = 0, [], [], []
    for k in range(N):
        z = us[k] if k == 0 else ca.vertcat(xs[k], us[k])
        Hk, gk = (H[k][nx:, nx:], g[k][nx:]) if k == 0 else (H[k], g[k])
        J += 0.5 * ca.dot(z, ca.mtimes(Hk, z)) + ca.dot(gk, z)
        ax = ca.mtimes(A[k], xs[k]) if k else 0
        cons.append(ax + ca.mtimes(B[k], us[k]) + b[k] - xs[k + 1])
        lo += [0.0] * nx
        hi += [0.0] * nx
        cx = ca.mtimes(C[k], xs[k]) if k else 0
        cons.append(cx + ca.mtimes(D[k], us[k]))
        lo.append(lg[k])
        hi.append(ug[k])
        cons.append(us[k])
        lo += [-ubox] * nu
        hi += [ubox] * nu
    J += 0.5 * ca.dot(xs[N], ca.mtimes(H[N][:nx, :nx], xs[N])) + ca.dot(g[N][:nx], xs[N])
    v = ca.vertcat(*[e for k in range(N) for e in ([us[k]] if k == 0 else [xs[k], us[k]])], xs[N])
    solver = ca.qpsol("oracle", "qrqp", {"x": v, "f": J, "g": ca.vertcat(*cons)},
                      {"print_iter": False, "print_header": False, "error_on_fail": False})
    sol = solver(lbg=lo, ubg=hi)
    assert solver.stats()["success"]
    return np.asarray(sol["x"]).ravel(), np.asarray(sol["g"]).ravel()


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_binding_matches_an_active_set_oracle(seed):
    A, B, b, H, g, C, D = _random_ocp(seed)
    N, nx, nu = len(A), 3, 2
    qp = HpipmOcpQP([0] + [nx] * N, [nu] * N + [0], [nu] * N + [0], [1] * N + [0],
                    [list(range(nu))] * N + [[]], tol=1e-10, mode="balance")
    F = qp.fields
    col = lambda blocks: np.concatenate([m.ravel(order="F") for m in blocks])  # noqa: E731
    F["A"][:] = col(A[1:])
    F["B"][:] = col(B)
    F["b"][:] = np.concatenate(b)
    F["Q"][:] = col([H[k][:nx, :nx] for k in range(1, N + 1)])
    F["S"][:] = col([H[k][nx:, :nx] for k in range(1, N)])
    F["R"][:] = col([H[k][nx:, nx:] for k in range(N)])
    F["q"][:] = np.concatenate([g[k][:nx] for k in range(1, N + 1)])
    F["r"][:] = np.concatenate([g[k][nx:] for k in range(N)])
    F["C"][:] = col(C[1:])
    F["D"][:] = col(D)
    ubox = 0.4
    F["lbu"][:], F["ubu"][:] = -ubox, ubox
    # one-sided rows: stage k has only a lower bound; the masked upper bound holds a decoy below the lower
    # one (infeasible if it were not switched off)
    lg, ug = np.full(N, -0.3), np.full(N, 0.3)
    F["lg"][:], F["ug"][:] = lg, ug
    one_sided = [1, 3]
    for k in one_sided:
        qp.set_masks("ug", k, [0.0])
        F["ug"][k] = -5.0
        ug[k] = np.inf
    status, iters = qp.solve()
    assert status == 0 and iters > 0
    v, cons = _oracle(A, B, b, H, g, C, D, ubox, lg, ug)
    # stage k ≥ 1 holds x_k at (k − 1)·nx (stage 0 has no state)
    mine = np.concatenate([qp.u[:nu]] + [np.r_[qp.x[(k - 1) * nx:k * nx], qp.u[k * nu:(k + 1) * nu]]
                                         for k in range(1, N)] + [qp.x[(N - 1) * nx:]])
    assert np.allclose(mine, v, atol=1e-7, rtol=0)
    # the test is only meaningful if bounds are active and a masked decoy would have been violated
    assert np.sum(np.abs(qp.u) > ubox - 1e-7) >= 2
    path = cons.reshape(N, nx + 1 + nu)[:, nx]
    assert np.all(path >= lg - 1e-7)
    assert np.all(path[[k for k in range(N) if k not in one_sided]] <= 0.3 + 1e-7)
    assert np.any(np.abs(path) > 0.3 - 1e-7)  # a general constraint is active too


def test_binding_rejects_bad_dimensions():
    with pytest.raises(ValueError):
        HpipmOcpQP([0, 2], [1, 0], [1, 0], [0, 0], [[3], []])  # box index outside the input
    with pytest.raises(ValueError):
        HpipmOcpQP([0, 2], [1, 0], [1, 0], [0, 0], [[0], []], mode="fast")


def _state(x=0.0, y=0.0, yaw=0.0):
    s = np.zeros(13)
    s[0], s[1] = x, y
    s[3:7] = quat_from_euler(np.array([0.0, 0.0, yaw]))
    return s


@pytest.fixture(scope="module")
def platforms():
    return load_platform("atmos"), load_platform("bluerov2_heavy")


@pytest.mark.parametrize("case", ["space_box", "space_polytope_workspace", "underwater_box"])
def test_structured_path_matches_the_casadi_plugin(platforms, case):
    """Same OCP, same closed loop: SQP to convergence with HPIPM's OCP interface (x0 eliminated, masked
    one-sided rows) and with CasADi's hpipm plugin reaches the same inputs and predictions (QP tolerance 1e-8,
    SQP ‖Δw‖∞ < 1e-7 in both)."""
    atmos, bluerov = platforms

    def make(solver):
        st = NMPCSettings(N=10, compiled=False, solver=solver, qp_tol=1e-8, mode="sqp", sqp_tol=1e-7)
        if case == "space_box":
            return SpaceNMPC(atmos, st)
        if case == "space_polytope_workspace":
            st.workspace = ((-np.inf, -0.3, -np.inf), (0.6, 0.3, np.inf))
            H = np.array([[1.0, 1.0, 0, 0, 0, 0], [1.0, -1.0, 0, 0, 0, 0]])
            return SpaceNMPC(atmos, st, input_polytope=(H, np.array([0.5, 0.5])))
        return UnderwaterNMPC(atmos, bluerov, st, U_uw=(-np.full(6, 3.0), np.full(6, 3.0)))

    new, old = make("hpipm_ocp"), make("hpipm")
    assert new.qp_interface == "hpipm_ocp" and old.qp_interface == "casadi:hpipm"
    target = _state(0.9, 0.5, 1.0)  # far: input limits, polytope and workspace become active
    for c in (new, old):
        c.set_reference(Reference.constant(target))
    plant = compiled_rk4_step(new.model, 0.1)
    x = _state()
    for k in range(12):
        on, oo = new.step(k * 0.1, x, np.zeros(6)), old.step(k * 0.1, x, np.zeros(6))
        assert on.status == oo.status == "converged" and not on.fallback and not oo.fallback
        # measured ≤ 4e-5 (underwater, bounds on u_uw active): the plugin's interior-point iterate stays a little
        # inside active bounds; a wrong block or bound would differ by orders of magnitude more
        assert np.allclose(on.u, oo.u, atol=1e-4, rtol=0)
        assert np.allclose(on.x_pred, oo.x_pred, atol=1e-4, rtol=0)
        x = plant(x, on.u_space, np.zeros(6))


def test_structured_path_reports_failure_with_hpipm_status(platforms):
    atmos, _ = platforms
    ctrl = SpaceNMPC(atmos, NMPCSettings(N=10, compiled=False, qp_max_iter=1))
    ctrl.set_reference(Reference.constant(_state(0.5, 0.0, 0.0)))
    out = ctrl.step(0.0, _state(), np.zeros(6))
    assert out.fallback and out.status == "qp_failed:MAX_ITER" and ctrl.n_fallback == 1
    assert np.all(np.isfinite(out.u))


def _kkt_residuals(qp: HpipmOcpQP) -> tuple[float, float, float, float]:
    """Max-norm KKT residuals of the solution in HPIPM's memory (``sol_ux``, ``sol_lam``) for the QP in
    ``qp.fields``, computed here in NumPy from the stage blocks: stationarity in every stage's inputs (the dynamics
    multipliers recovered backwards from stationarity in the states), dynamics, primal infeasibility of the
    switched-on inequalities, and complementarity λ·slack. Independent of HPIPM's own residuals (its ``speed_abs``
    mode computes none)."""
    F, N = qp.fields, qp.N
    nx, nu, nb, ng = (np.asarray(v, dtype=int) for v in (qp.nx, qp.nu, qp.nbu, qp.ng))
    nx1 = np.r_[nx[1:], 0]

    def split(arr, sizes):
        offs = np.r_[0, np.cumsum(sizes)]
        return [arr[offs[k]:offs[k + 1]] for k in range(len(sizes))]

    sizes = {"A": (nx1 * nx)[:N], "B": (nx1 * nu)[:N], "b": nx1[:N], "Q": nx * nx, "S": nu * nx, "R": nu * nu,
             "q": nx, "r": nu, "lbu": nb, "ubu": nb, "C": ng * nx, "D": ng * nu, "lg": ng, "ug": ng}
    blk = {k: split(F[k], s) for k, s in sizes.items()}
    ux = split(qp.sol_ux, nu + nx)
    lam, on = split(qp.sol_lam, 2 * nb + 2 * ng), split(qp.constraint_on, 2 * nb + 2 * ng)
    idx = split(qp.idxbu, nb)
    r_stat = r_eq = r_ineq = r_comp = 0.0
    pi_next = None
    for k in range(N, -1, -1):
        u, x = ux[k][:nu[k]], ux[k][nu[k]:]
        mat = lambda key, r, c: blk[key][k].reshape(r, c, order="F")  # noqa: E731,B023
        Q, S, R = mat("Q", nx[k], nx[k]), mat("S", nu[k], nx[k]), mat("R", nu[k], nu[k])
        C, D = mat("C", ng[k], nx[k]), mat("D", ng[k], nu[k])
        l_lb, l_lg = lam[k][:nb[k]], lam[k][nb[k]:nb[k] + ng[k]]
        l_ub, l_ug = lam[k][nb[k] + ng[k]:2 * nb[k] + ng[k]], lam[k][2 * nb[k] + ng[k]:]
        g_u = R @ u + S @ x + blk["r"][k] + D.T @ (l_ug - l_lg)
        g_x = Q @ x + S.T @ u + blk["q"][k] + C.T @ (l_ug - l_lg)
        np.add.at(g_u, idx[k], l_ub - l_lb)
        if k < N:
            A, B = mat("A", nx1[k], nx[k]), mat("B", nx1[k], nu[k])
            g_u += B.T @ pi_next
            g_x += A.T @ pi_next
            r_eq = max(r_eq, np.abs(A @ x + B @ u + blk["b"][k] - ux[k + 1][nu[k + 1]:]).max())
        r_stat = max(r_stat, np.abs(g_u).max(initial=0.0))
        pi_next = g_x  # π_{k−1}: stationarity in x_k
        row = C @ x + D @ u
        slack = np.r_[u[idx[k]] - blk["lbu"][k], row - blk["lg"][k], blk["ubu"][k] - u[idx[k]], blk["ug"][k] - row]
        slack, mult = slack[on[k]], lam[k][on[k]]
        if slack.size:
            r_ineq = max(r_ineq, np.maximum(-slack, 0.0).max())
            r_comp = max(r_comp, np.abs(slack * mult).max())
    return r_stat, r_eq, r_ineq, r_comp


def test_solution_views_hold_hpipms_solution(platforms):
    """The NumPy views of HPIPM's solution memory (used by the hot start) hold what ``d_ocp_qp_sol_get_all``
    copies out: inputs/states per stage and the multipliers in HPIPM's order [lb, lg, ub, ug]."""
    atmos, _ = platforms
    st = NMPCSettings(N=8, compiled=False, workspace=((-np.inf, -0.2, -np.inf), (0.3, 0.2, np.inf)))
    ctrl = SpaceNMPC(atmos, st)
    ctrl.set_reference(Reference.constant(_state(1.0, 0.5, 0.8)))
    ctrl.step(0.0, _state(), np.zeros(6))
    qp = ctrl._struct.qp
    nz, nx, nb, ng = int(qp.nu[0]), 13, int(qp.nbu[0]), int(qp.ng[0])
    dw = ctrl._struct.dw.copy()  # the solve's gather from HPIPM's memory
    assert qp._ux_perm is not None and not np.any(qp.lam_lb)  # (nothing unpacked by the solve itself)
    qp.read_multipliers()
    assert np.array_equal(ctrl._struct.dw, dw)  # d_ocp_qp_sol_get_all writes the same primal solution
    ux = qp.sol_ux
    assert np.array_equal(ux[:nz], dw[nx:nx + nz])  # stage 0: u only
    assert np.array_equal(ux[nz:2 * nz + nx], np.r_[dw[nx + nz + nx:2 * (nx + nz)], dw[nx + nz:nx + nz + nx]])
    lam = qp.sol_lam.reshape(-1)[: st.N * (2 * nb + 2 * ng)].reshape(st.N, 2 * nb + 2 * ng)
    assert np.array_equal(lam[:, :nb].ravel(), qp.lam_lb)
    assert np.array_equal(lam[:, nb:nb + ng].ravel(), qp.lam_lg)
    assert np.array_equal(lam[:, nb + ng:2 * nb + ng].ravel(), qp.lam_ub)
    assert np.array_equal(lam[:, 2 * nb + ng:].ravel(), qp.lam_ug)
    assert np.any(qp.lam_lb > 1.0)  # something is active (the slack's s ≥ 0 at least)


@pytest.mark.parametrize("case", ["space_saturated_workspace", "underwater_tight"])
def test_hot_started_qps_are_solved_correctly(platforms, case):
    """Every closed-loop QP solved from the hot start (previous multipliers and slacks, the default) is re-checked:
    KKT residuals computed independently in NumPy, and the solution against a tight-tolerance cold solve of the
    same QP (``robust`` mode, residuals ≤ 1e-10), side by side with the cold start the controller used before
    (``speed_abs``, μ₀ = 1e-2, same tolerance). Inputs saturate and the slack's bound s ≥ 0 is active throughout
    (its multiplier is the slack weight), so the cold interior point needs 7–10 iterations; the hot start must
    need fewer, with answers as close to the exact solution."""
    atmos, bluerov = platforms
    st = NMPCSettings(N=10, compiled=False, workspace=((-np.inf, -0.25, -np.inf), (0.4, 0.25, np.inf)))
    if case == "space_saturated_workspace":
        ctrl = SpaceNMPC(atmos, st)
    else:
        ctrl = UnderwaterNMPC(atmos, bluerov, st, U_uw=(-np.full(6, 4.0), np.full(6, 4.0)))
    ctrl.set_reference(Reference.constant(_state(0.9, 0.5, 1.0)))
    plant = compiled_rk4_step(ctrl.model, 0.05)
    x = _state()
    hot_its, cold_its, same_its, err_hot, err_cold = [], [], [], [], []
    for k in range(40):  # 20 Hz on 0.1 s stages: the warm start shifts by 0 or 1 stage
        out = ctrl.step(0.05 * k, x, np.zeros(6))
        assert out.status in ("ok", "converged") and not out.fallback
        qp = ctrl._struct.qp
        r_stat, r_eq, r_ineq, r_comp = _kkt_residuals(qp)
        # measured ≤ 3e-4 / 4e-7 / 2e-6 / 1e-3 (the cold start: 1e-3 / 0 / 0 / 1.5e-3); a QP left unsolved
        # (e.g. zero iterations from a start already below the complementarity tolerance) has r_stat ≈ 1–20
        assert r_stat < 2e-3 and r_eq < 1e-5 and r_ineq < 1e-5 and r_comp < 5e-3, (k, r_stat, r_eq, r_ineq, r_comp)
        tight = qp.clone(mode="robust", tol=1e-10, iter_max=200)
        assert tight.solve()[0] == 0 and max(_kkt_residuals(tight)) < 1e-8
        cold = qp.clone(mode="speed_abs", tol=st.qp_tol, mu0=1e-2)  # the same QP as the controller solved before
        status, its = cold.solve()
        assert status == 0
        same = qp.clone(mode=HPIPM_MODE, tol=st.qp_tol, mu0=1e-2)  # cold in the controller's mode
        status, its_same = same.solve()
        assert status == 0
        if k > 0:  # step 0 is the cold start
            hot_its.append(ctrl.last_qp_iterations)
            cold_its.append(its)
            same_its.append(its_same)
        err_hot.append(np.abs(qp.sol_ux - tight.sol_ux).max())
        err_cold.append(np.abs(cold.sol_ux - tight.sol_ux).max())
        assert np.abs(qp.sol_ux[:6] - tight.sol_ux[:6]).max() < 1e-2  # the applied input (measured ≤ 5e-3)
        x = plant(x, out.u_space, np.zeros(6))
    assert np.sum(qp.constraint_on & (qp.sol_lam > 1e-2)) >= qp.N  # bounds active (what makes a cold start slow)
    h = ctrl.qp_iteration_histogram  # every QP counted once, by its iterations (bench_sim's median / p99)
    assert h.sum() == ctrl.n_qp and h[ctrl.last_qp_iterations] >= 1
    counts = np.sort(np.repeat(np.arange(h.size), h))
    for q in (0.5, 0.99, 1.0):  # the smallest count with at least a fraction q of the QPs at or below it
        assert ctrl.qp_iteration_quantile(q) == counts[int(np.ceil(q * counts.size)) - 1]
    assert max(err_hot) < 0.05 and np.median(err_hot) <= np.median(err_cold), (np.median(err_hot), np.median(err_cold))
    # measured (medians, hot / cold in the same mode / cold as before): space 4 / 6 / 8, underwater 3 / 6 / 8; on
    # the planar mission's closed loops 1 / 4 / 7
    assert np.median(hot_its) < np.median(same_its) and np.median(hot_its) <= 0.6 * np.median(cold_its), \
        (np.median(hot_its), np.median(same_its), np.median(cold_its))


@pytest.mark.parametrize("case", ["nothing_active", "workspace_active"])
def test_hot_start_only_when_something_is_active(platforms, case):
    """With no inequality active in the previous solution (every λ < t: the inputs far inside their box) the next QP
    starts cold (``speed_abs``, μ₀ = 1e-2) and needs one interior-point iteration; with the soft workspace's slack
    bound active (λ = slack weight) it is hot-started. Either way every QP is re-checked: KKT residuals computed
    in NumPy and the applied input against a tight ``robust`` solve of the same QP."""
    atmos, _ = platforms
    if case == "nothing_active":
        st = NMPCSettings(N=10, compiled=False)
        target = _state(0.05, 0.02, 0.03)  # a small move: no input near its bound
    else:
        st = NMPCSettings(N=10, compiled=False, workspace=((-np.inf, -0.25, -np.inf), (0.4, 0.25, np.inf)))
        target = _state(0.9, 0.5, 1.0)
    ctrl = SpaceNMPC(atmos, st)
    ctrl.set_reference(Reference.constant(target))
    plant = compiled_rk4_step(ctrl.model, 0.05)
    x, its = _state(), []
    qp, rti = ctrl._struct.qp, ctrl._struct
    for k in range(30):
        active = k > 0 and qp.has_active()
        if k > 0:  # against a plain pass over the switched-on pairs (has_active tests the last active one first)
            assert active == bool(np.any((qp.sol_lam > qp.sol_t)[qp.constraint_on]))
        n_hot, n_cold = rti.n_hot, rti.n_cold_inactive
        out = ctrl.step(0.05 * k, x, np.zeros(6))
        assert out.status in ("ok", "converged") and not out.fallback
        if k > 0:  # step 0 is the controller's cold start
            assert (rti.n_hot - n_hot, rti.n_cold_inactive - n_cold) == ((1, 0) if active else (0, 1)), k
            its.append(ctrl.last_qp_iterations)
        r_stat, r_eq, r_ineq, r_comp = _kkt_residuals(qp)
        assert r_stat < 2e-3 and r_eq < 1e-5 and r_ineq < 1e-5 and r_comp < 5e-3, (k, r_stat, r_eq, r_ineq, r_comp)
        tight = qp.clone(mode="robust", tol=1e-10, iter_max=200)
        assert tight.solve()[0] == 0
        assert np.abs(qp.sol_ux[:6] - tight.sol_ux[:6]).max() < 1e-3
        x = plant(x, out.u_space, np.zeros(6))
    if case == "nothing_active":
        lam = qp.sol_lam[qp.constraint_on]
        assert rti.n_hot == 0 and rti.n_cold_inactive == 29 and lam.max() < 1e-3 and max(its) == 1
    else:
        assert rti.n_hot == 29 and rti.n_cold_inactive == 0
        assert np.sum(qp.constraint_on & (qp.sol_lam > 1.0)) >= qp.N  # the slack bounds (λ = 400)
    # the option off: always hot (the previous behaviour)
    ctrl = SpaceNMPC(atmos, NMPCSettings(N=10, compiled=False, qp_hot_start_if_active=False))
    ctrl.set_reference(Reference.constant(target))
    for k in range(3):
        ctrl.step(0.05 * k, _state(), np.zeros(6))
    assert ctrl._struct.n_hot == 2 and ctrl._struct.n_cold_inactive == 0


def test_hot_start_needs_a_valid_previous_solution(platforms):
    atmos, _ = platforms
    ctrl = SpaceNMPC(atmos, NMPCSettings(N=6, compiled=False))
    qp = ctrl._struct.qp
    assert not qp.hot_start(0)  # nothing solved yet
    ctrl.set_reference(Reference.constant(_state(0.5, 0.0, 0.0)))
    ctrl.step(0.0, _state(), np.zeros(6))
    assert qp.solution_valid and qp.hot_start(1) and not qp.hot_start(-1)
    qp.set_options(iter_max=1)
    qp.hot_start(0)
    qp.fields["b"][:] += 1.0  # a QP one iteration cannot solve
    status, _ = qp.solve()
    assert status != 0 and not qp.solution_valid and not qp.hot_start(0)


def test_a_failed_hot_start_is_solved_again_cold_then_cools_down(platforms):
    """A hot-started QP that does not converge within its iteration limit is solved again from a cold start (the
    step succeeds, no fallback), and the next HPIPM_HOT_COOLDOWN QPs start cold. Hot starts limited to one
    iteration on the saturated workspace case (they need 3–4) fail each time they are tried."""
    from spaceval.control.nmpc import HPIPM_HOT_COOLDOWN

    atmos, _ = platforms
    st = NMPCSettings(N=10, compiled=False, workspace=((-np.inf, -0.25, -np.inf), (0.4, 0.25, np.inf)),
                      solver_options={"hpipm": {"hot_iter_max": 1}})
    ctrl = SpaceNMPC(atmos, st)
    ctrl.set_reference(Reference.constant(_state(0.9, 0.5, 1.0)))
    plant = compiled_rk4_step(ctrl.model, 0.05)
    x = _state()
    steps = 2 * HPIPM_HOT_COOLDOWN + 4
    for k in range(steps):
        out = ctrl.step(0.05 * k, x, np.zeros(6))
        assert out.status in ("ok", "converged") and not out.fallback, (k, out.status)
        assert max(_kkt_residuals(ctrl._struct.qp)[1:3]) < 1e-5  # the cold re-solve's answer is feasible
        x = plant(x, out.u_space, np.zeros(6))
    # hot starts tried at steps 1, 2 + cooldown, 3 + 2·cooldown (step 0 is the cold start): each failed, re-solved
    assert ctrl._struct.n_hot_failed == 3 and ctrl.n_fallback == 0
    with pytest.raises(ValueError, match="unsupported hpipm_ocp options"):
        SpaceNMPC(atmos, NMPCSettings(N=4, compiled=False, solver_options={"hpipm": {"hot_iters": 1}}))


def _filled_qp(seed: int) -> HpipmOcpQP:
    """The oracle test's QP (boxes, general rows, two masked upper bounds), filled from ``_random_ocp(seed)``."""
    A, B, b, H, g, C, D = _random_ocp(seed)
    N, nx, nu = len(A), 3, 2
    qp = HpipmOcpQP([0] + [nx] * N, [nu] * N + [0], [nu] * N + [0], [1] * N + [0],
                    [list(range(nu))] * N + [[]], tol=1e-10, mode="speed", cold_mode="speed_abs", hot_iter_max=5)
    F = qp.fields
    col = lambda blocks: np.concatenate([m.ravel(order="F") for m in blocks])  # noqa: E731
    F["A"][:], F["B"][:], F["b"][:] = col(A[1:]), col(B), np.concatenate(b)
    F["Q"][:] = col([H[k][:nx, :nx] for k in range(1, N + 1)])
    F["S"][:] = col([H[k][nx:, :nx] for k in range(1, N)])
    F["R"][:] = col([H[k][nx:, nx:] for k in range(N)])
    F["q"][:] = np.concatenate([g[k][:nx] for k in range(1, N + 1)])
    F["r"][:] = np.concatenate([g[k][nx:] for k in range(N)])
    F["C"][:], F["D"][:] = col(C[1:]), col(D)
    F["lbu"][:], F["ubu"][:] = -0.4, 0.4
    F["lg"][:], F["ug"][:] = -0.3, 0.3
    for k in (1, 3):
        qp.set_masks("ug", k, [0.0])
    return qp


@pytest.mark.parametrize("hot", [False, True])
def test_a_nan_solve_leaves_no_trace(hot):
    """A QP with a NaN in its data fails (NAN_SOL); the same object then solves a good QP exactly as a new object
    does, cold or hot-started. (Before the fix HPIPM's workspace kept NaNs and every later solve was NAN_SOL.)"""
    fresh = _filled_qp(0)
    assert fresh.solve()[0] == 0
    used = _filled_qp(0)
    assert used.solve()[0] == 0
    good = {k: v.copy() for k, v in used.fields.items()}
    used.fields["lg"][2] = np.nan  # (a NaN in q, b or A leaves no trace in HPIPM; one in a bound did)
    if hot:
        assert used.hot_start(0, 1e-6)
    status, _ = used.solve()
    assert status == 3  # NAN_SOL
    assert not used.solution_valid
    for k, v in good.items():
        used.fields[k][:] = v
    status, _ = used.solve()
    assert status == 0
    assert np.array_equal(used.u, fresh.u) and np.array_equal(used.x, fresh.x)
    assert np.isfinite(used.sol_lam).all() and np.isfinite(used.sol_t).all()


def test_nmpc_reset_after_a_failed_qp_steps_like_a_new_controller(platforms):
    """A controller whose QP blew up (a NaN bound, as in a diverged run), once reset, steps exactly as a newly
    built one: what a campaign worker relies on when it reuses its NMPC for the next run."""
    atmos, bluerov = platforms
    s = NMPCSettings(N=10, compiled=False)
    ref = Reference.constant(_state(0.5, 0.2, 0.3))
    used, fresh = (UnderwaterNMPC(atmos, bluerov, s) for _ in range(2))
    for c in (used, fresh):
        c.set_reference(ref)
    qp = used._struct.qp
    solve = qp.solve

    def poisoned() -> tuple[int, int]:  # the QP of a diverged run: a NaN bound (what a campaign's run 16 had)
        qp.fields["lg"][:] = np.nan
        return solve()

    qp.solve = poisoned
    for k in range(3):
        bad = used.step(0.05 * k, _state(), np.zeros(6))
        assert bad.fallback and bad.status == "qp_failed:NAN_SOL"
    qp.solve = solve
    used.reset()
    for k in range(5):
        x = _state(0.01 * k, 0.0, 0.01 * k)
        a, b = used.step(0.05 * k, x, np.zeros(6)), fresh.step(0.05 * k, x, np.zeros(6))
        assert not a.fallback and np.array_equal(a.u, b.u)
