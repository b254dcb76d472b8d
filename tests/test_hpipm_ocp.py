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
from spaceval.control.nmpc import NMPCSettings, SpaceNMPC, UnderwaterNMPC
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
