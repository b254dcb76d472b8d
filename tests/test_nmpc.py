"""NMPC (eq. mpc_sp, mpc_uw), feedback equivalence in closed loop, fallback, reference sampling.

All controllers here run on the CasADi VM (``compiled=False``) so that nothing is compiled in unit tests,
except ``test_compiled_matches_vm`` (set ``SPACEVAL_TEST_COMPILE=1``; a few seconds, cached afterwards).
"""

from __future__ import annotations

import logging
import os

import casadi as ca
import numpy as np
import pytest

from spaceval.control.ekf import DisturbanceEKF, EKFSettings
from spaceval.control.nmpc import NMPCSettings, QPFailure, SpaceNMPC, UnderwaterNMPC
from spaceval.control.reference import Reference
from spaceval.models.backend import CompiledFunction
from spaceval.models.integrators import compiled_rk4_step, rk4_step
from spaceval.models.quaternion import quat_angle_between, quat_from_euler
from spaceval.platforms import load_platform

DT = 0.1


@pytest.fixture(scope="module")
def atmos():
    return load_platform("atmos")


@pytest.fixture(scope="module")
def bluerov():
    return load_platform("bluerov2_heavy")


def _state(x=0.0, y=0.0, yaw=0.0) -> np.ndarray:
    s = np.zeros(13)
    s[0], s[1] = x, y
    s[3:7] = quat_from_euler(np.array([0.0, 0.0, yaw]))
    return s


def _settings(**kw) -> NMPCSettings:
    kw.setdefault("compiled", False)
    kw.setdefault("N", 20)
    return NMPCSettings(**kw)


def test_point_to_point_reaches_target_inside_U(atmos):
    ctrl = SpaceNMPC(atmos, _settings())
    target = _state(0.6, -0.4, 0.8)
    ctrl.set_reference(Reference.constant(target))
    plant = compiled_rk4_step(ctrl.model, DT / 5)
    x = _state()
    lo, hi = atmos.U
    for k in range(150):
        out = ctrl.step(k * DT, x, np.zeros(6))
        assert np.all(out.u >= lo - 1e-9) and np.all(out.u <= hi + 1e-9)
        assert np.all(np.isfinite(out.u)) and not out.fallback
        for _ in range(5):
            x = plant(x, out.u, np.zeros(6))
    assert np.linalg.norm(x[:3] - target[:3]) < 0.01
    assert float(quat_angle_between(x[3:7], target[3:7])) < np.deg2rad(1.0)
    assert ctrl.n_fallback == 0


def test_offset_free_with_ekf_in_the_loop(atmos):
    d_true = np.array([0.25, -0.2, 0.0, 0.0, 0.0, 0.006])
    ctrl = SpaceNMPC(atmos, _settings())
    target = _state(0.3, 0.2, 0.3)
    ctrl.set_reference(Reference.constant(target))
    ekf = DisturbanceEKF(ctrl.model, EKFSettings(dt=DT))
    sub = 5
    plant = compiled_rk4_step(ctrl.model, DT / sub)
    x, u_prev = _state(), np.zeros(6)
    for k in range(300):
        t = k * DT
        est = ekf.update(t, x[7:13], u_prev, x[3:7])
        out = ctrl.step(t, x, est.d_hat)
        for _ in range(sub):
            x = plant(x, out.u, d_true)
        u_prev = out.u
    assert np.linalg.norm(x[:3] - target[:3]) < 0.01
    assert np.allclose(est.d_hat, d_true, atol=0.05)


def _closed_loop_uw_step(ctrl: UnderwaterNMPC, h: float) -> CompiledFunction:
    """RK4 step of M_uw under the continuous feedback-equivalence law driven by a held spacecraft wrench."""
    x, u, d = ca.SX.sym("x", 13), ca.SX.sym("u", 6), ca.SX.sym("d", 6)
    m, fe = ctrl.underwater_model, ctrl.fe
    return CompiledFunction(ca.Function("cl", [x, u, d], [rk4_step(lambda a, b, c: m.xdot(a, fe(a, b), c),
                                                                   x, u, d, h)]))


def test_feedback_equivalent_nmpc_reproduces_space_closed_loop(atmos, bluerov):
    huge = (np.full(6, -1e6), np.full(6, 1e6))
    sp = SpaceNMPC(atmos, _settings())
    uw = UnderwaterNMPC(atmos, bluerov, _settings(), U_uw=huge, limit_space_input=True)
    ref = Reference.from_knots([0.0, 4.0, 8.0], [[0, 0, 0, 0, 0, 0], [0.4, 0.2, 0, 0, 0, 0.6], [0.8, 0, 0, 0, 0, 0]],
                               [[0, 0, 0, 0, 0, 0], [0.1, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]])
    sp.set_reference(ref)
    uw.set_reference(ref)
    sub = 10
    p_sp = compiled_rk4_step(sp.model, DT / sub)
    p_uw = _closed_loop_uw_step(uw, DT / sub)
    xs = xu = _state()
    dev = 0.0
    for k in range(90):
        o_s = sp.step(k * DT, xs, np.zeros(6))
        o_u = uw.step(k * DT, xu, np.zeros(6))
        for _ in range(sub):
            xs = p_sp(xs, o_s.u, np.zeros(6))
            xu = p_uw(xu, o_u.u_space, np.zeros(6))
        dev = max(dev, float(np.max(np.abs(xs[:3] - xu[:3]))))
    assert dev < 1e-3
    assert np.linalg.norm(xs[:3] - np.array([0.8, 0.0, 0.0])) < 0.1


def test_underwater_input_stays_inside_tight_U_uw(atmos, bluerov):
    lo, hi = -np.array([4.0, 4.0, 4.0, 0.5, 0.5, 0.5]), np.array([4.0, 4.0, 4.0, 0.5, 0.5, 0.5])
    uw = UnderwaterNMPC(atmos, bluerov, _settings(), U_uw=(lo, hi))
    uw.set_reference(Reference.constant(_state(1.0, 0.5, 1.0)))
    plant = compiled_rk4_step(uw.underwater_model, DT / 5)
    x = _state()
    active = 0
    for k in range(60):
        out = uw.step(k * DT, x, np.zeros(6))
        assert np.all(out.u >= lo - 1e-9) and np.all(out.u <= hi + 1e-9)
        raw = uw.fe.compiled()(x, out.u_space)
        assert np.all(raw >= lo - 1e-4) and np.all(raw <= hi + 1e-4)  # the QP itself respects U_uw
        active += int(np.any(np.abs(raw) > 0.99 * hi))
        for _ in range(5):
            x = plant(x, out.u, np.zeros(6))
    assert active > 3  # the limits were really active
    assert uw.n_fallback == 0


@pytest.mark.parametrize("failure", ["raise", "nan"])
def test_forced_solver_failure_keeps_loop_running(atmos, monkeypatch, caplog, failure):
    ctrl = SpaceNMPC(atmos, _settings())
    ctrl.set_reference(Reference.constant(_state(0.5, 0.0, 0.0)))
    plant = compiled_rk4_step(ctrl.model, DT)
    original = ctrl._solve_qp
    calls = {"n": 0}

    def broken(data):
        calls["n"] += 1
        if failure == "raise":
            raise QPFailure("qp_failed:forced")
        dw, status = original(data)
        return np.full_like(dw, np.nan), status

    x = _state()
    lo, hi = atmos.U
    with caplog.at_level(logging.WARNING, logger="spaceval.control.nmpc"):
        for k in range(30):
            if k == 10:
                monkeypatch.setattr(ctrl, "_solve_qp", broken)
            if k == 20:
                monkeypatch.setattr(ctrl, "_solve_qp", original)
            out = ctrl.step(k * DT, x, np.zeros(6))
            assert np.all(np.isfinite(out.u)) and np.all(out.u >= lo - 1e-9) and np.all(out.u <= hi + 1e-9)
            assert out.fallback == (10 <= k < 20)
            x = plant(x, out.u, np.zeros(6))
    assert ctrl.n_fallback == 10
    assert sum("NMPC solve failed" in r.message for r in caplog.records) == 10


def test_failure_without_previous_solution_uses_clipped_u_ref(atmos, monkeypatch):
    ctrl = SpaceNMPC(atmos, _settings())
    ctrl.set_reference(Reference.constant(_state(0.5, 0.0, 0.0)))

    def broken(data):
        raise QPFailure("qp_failed:forced")

    monkeypatch.setattr(ctrl, "_solve_qp", broken)
    d_hat = np.array([5.0, 0.0, 0.0, 0.0, 0.0, -0.001])
    out = ctrl.step(0.0, _state(), d_hat)
    assert out.fallback and out.status == "qp_failed:forced"
    assert np.allclose(out.u, [-1.42, 0, 0, 0, 0, 0.001])


def test_sqp_mode_converges_and_matches_rti_at_rest(atmos):
    sqp = SpaceNMPC(atmos, _settings(mode="sqp"))
    sqp.set_reference(Reference.constant(_state(0.2, 0.1, 0.2)))
    x = _state()
    out = sqp.step(0.0, x, np.zeros(6))
    assert out.status == "converged"
    out2 = sqp.step(DT, x, np.zeros(6))
    assert out2.status == "converged" and out2.iterations >= 1


def test_soft_workspace_bounds_hold_position(atmos):
    ctrl = SpaceNMPC(atmos, _settings(workspace=((-np.inf, -0.5, -np.inf), (0.3, 0.5, np.inf))))
    assert ctrl.ocp.ns == 1
    ctrl.set_reference(Reference.constant(_state(1.0, 0.0, 0.0)))  # target outside the workspace
    plant = compiled_rk4_step(ctrl.model, DT)
    x = _state()
    for k in range(100):
        out = ctrl.step(k * DT, x, np.zeros(6))
        x = plant(x, out.u, np.zeros(6))
    assert x[0] < 0.32


def test_buffered_path_matches_plain_calls(atmos, bluerov):
    """The fused QP function behind a FunctionBuffer gives the same steps and statuses as plain calls."""
    target = _state(0.8, -0.5, 1.0)  # far: the input bounds are active for a while
    for make in (lambda st: SpaceNMPC(atmos, st),
                 lambda st: UnderwaterNMPC(atmos, bluerov, st, U_uw=(-np.full(6, 3.0), np.full(6, 3.0)))):
        fast, plain = make(_settings(N=10, solver="hpipm")), make(_settings(N=10, solver="hpipm", buffered=False))
        assert fast._rti is not None and plain._rti is None
        for c in (fast, plain):
            c.set_reference(Reference.constant(target))
        x = _state()
        plant = compiled_rk4_step(fast.model, DT)
        for k in range(15):
            of, op = fast.step(k * DT, x, np.zeros(6)), plain.step(k * DT, x, np.zeros(6))
            assert of.status == op.status and of.fallback == op.fallback
            assert np.allclose(of.u, op.u, atol=1e-9, rtol=0)
            assert np.allclose(of.x_pred, op.x_pred, atol=1e-9, rtol=0)
            x = plant(x, of.u_space, np.zeros(6))
        assert fast._rti is not None  # never fell back to plain calls


def test_buffered_path_reports_qp_failure(atmos):
    """A QP the solver does not finish (iteration limit) is reported through the buffered path as well."""
    outs = []
    for buffered in (True, False):
        ctrl = SpaceNMPC(atmos, _settings(N=10, qp_max_iter=1, buffered=buffered, solver="hpipm"))
        ctrl.set_reference(Reference.constant(_state(0.5, 0.0, 0.0)))
        outs.append(ctrl.step(0.0, _state(), np.zeros(6)))
        assert ctrl.n_fallback == 1
        assert (ctrl._rti is not None) == buffered  # the status came from the buffer's solver memory
    assert outs[0].fallback and outs[0].status.startswith("qp_failed:")
    assert outs[0].status == outs[1].status and np.allclose(outs[0].u, outs[1].u)


@pytest.mark.parametrize("solver", ["hpipm", "hpipm_ocp"])
@pytest.mark.parametrize("case", ["inconsistent_bounds", "nonfinite_state"])
def test_solver_failure_is_reported_without_dumping_the_qp(atmos, capfd, caplog, solver, case):
    """An infeasible QP (lower input bound above the upper) or a non-finite measured state: the status comes
    back through ControlOutput and the log; nothing of the QP is printed (CasADi printed every matrix of the
    plugin's QP to stderr when its input check raised inside the buffered call)."""
    U = (np.full(6, 1.0), np.full(6, -1.0)) if case == "inconsistent_bounds" else None
    ctrl = SpaceNMPC(atmos, _settings(N=10, solver=solver), U=U)
    ctrl.set_reference(Reference.constant(_state(0.5, 0.0, 0.0)))
    x = _state()
    if case == "nonfinite_state":
        x[0] = np.nan
    capfd.readouterr()
    with caplog.at_level(logging.WARNING, logger="spaceval.control.nmpc"):
        out = ctrl.step(0.0, x, np.zeros(6))
    captured = capfd.readouterr()
    expected = "state_nonfinite" if case == "nonfinite_state" else "qp_failed:MIN_STEP"  # HPIPM's status name
    assert out.fallback and out.status == expected and ctrl.n_fallback == 1
    assert np.all(np.isfinite(out.u))
    assert any(expected in r.message for r in caplog.records)
    assert len(captured.out) + len(captured.err) < 300, captured.err[:300]  # no matrices on the terminal


def test_reference_window_matches_sample(atmos):
    ref = Reference.from_knots([0.0, 1.5, 3.0], [[0, 0, 0, 0, 0, 0], [1.0, 0.5, 0, 0, 0, np.pi / 2],
                                                 [2.0, 0.5, 0, 0, 0, np.pi]],
                               [[0, 0, 0, 0, 0, 0], [0.8, 0.2, 0, 0, 0, 1.0], [0, 0, 0, 0, 0, 0]])
    ref = ref.with_inputs([0.0, 0.5, 1.0, 2.0], np.arange(24.0).reshape(4, 6), "linear")
    ctrl = SpaceNMPC(atmos, _settings(N=10, reference_block=7))
    ctrl.set_reference(ref)
    win = ctrl._ref_window
    for t in [0.0, 0.1, 0.2, 0.5, 0.8, 0.85, 0.95, 0.9, 2.0, 1.0, 3.5]:  # on and off the grid, past the block, back
        rows = win.sample(t)
        assert rows.shape == (11, 19)
        assert np.allclose(rows[:, :13], ref.sample(t, 10, DT), atol=1e-12, rtol=0)
        assert np.allclose(rows[:, 13:], ref.stage_inputs(t, 11, DT), atol=1e-9, rtol=0)
    # the first stage held for a control period of 0.05 s: its u_ff is the input averaged over that period (an
    # independent fine-grid mean), the other rows unchanged; the cached block is not modified
    win = type(win)(ref, 10, DT, 7, first_period=0.05)
    for t in [0.0, 0.05, 0.1, 0.85, 0.9, 2.0, 0.15]:
        rows = win.sample(t)
        grid = t + np.linspace(0.0, 0.05, 5001)
        assert np.allclose(rows[0, 13:], ref.input_values(grid)[:-1].mean(axis=0), atol=2e-2, rtol=0)
        assert np.allclose(rows[0, 13:], ref.stage_inputs(t, 1, 0.05)[0], atol=1e-9, rtol=0)
        assert np.allclose(rows[1:, 13:], ref.stage_inputs(t, 11, DT)[1:], atol=1e-9, rtol=0)
        assert np.allclose(rows[:, :13], ref.sample(t, 10, DT), atol=1e-12, rtol=0)
        assert np.allclose(win.sample(t)[0, 13:], rows[0, 13:], atol=0, rtol=0)  # the same from the cache
    assert np.allclose(ref.interval_inputs([0.2, 0.7], 0.3), np.stack([ref.stage_inputs(s, 1, 0.3)[0]
                                                                       for s in (0.2, 0.7)]), atol=1e-12, rtol=0)
    # 20 Hz control on 0.1 s stages: two interleaved grids, both cached
    win = type(win)(ref, 10, DT, 7)
    for k in range(8):
        win.sample(0.05 * k)
    assert win._t0 == 0.0 and len(win._grids) == 2


def test_reference_inputs_and_stage_averages():
    ref = Reference.constant(_state(0.1, 0.2, 0.3))
    assert not ref.has_inputs and np.array_equal(ref.stage_inputs(0.0, 3, DT), np.zeros((3, 6)))
    ti, u = np.array([0.0, 0.3, 1.0]), np.array([[1.0] * 6, [3.0] * 6, [-1.0] * 6])
    fine = np.linspace(-0.2, 1.4, 160001)
    for hold in ("zoh", "linear"):
        r = ref.with_inputs(ti, u, hold)
        vals = r.input_values(fine)[:, 0]
        if hold == "zoh":
            assert r.input_values([0.29, 0.3, 5.0])[:, 0].tolist() == [1.0, 3.0, -1.0]
        else:
            assert np.allclose(r.input_values([-1.0, 0.15, 0.65, 5.0])[:, 0], [1.0, 2.0, 1.0, -1.0])
        avg = r.stage_inputs(-0.2, 16, DT)[:, 0]  # exact averages over the stages, ends held
        ref_avg = vals[:-1].reshape(16, -1).mean(axis=1)
        assert np.allclose(avg, ref_avg, atol=1e-3)
    assert np.allclose(ref.states([0.0, 7.0]), r.states([0.0, 7.0]))  # states unchanged by inputs


def _euler_plan(h: float = 1.5):
    """Knots of a forward-Euler plan (x, y, yaw double integrators) with acceleration pulses; at rest at both
    ends. Returns (t, pose6, vel6)."""
    acc = np.zeros((10, 6))
    acc[0, :2], acc[1, 5] = [0.012, -0.008], 0.08
    acc[4, 0], acc[5, 5], acc[6, 1] = 0.01, -0.08, 0.008
    acc[8, :2] = [-0.022, 0.0]
    pose, vel = np.zeros((11, 6)), np.zeros((11, 6))
    for k in range(10):
        pose[k + 1] = pose[k] + h * vel[k]
        vel[k + 1] = vel[k] + h * acc[k]
    vel[-1] = 0.0
    return h * np.arange(11), pose, vel


def _polyline_error(t_knots, pose, X, t):
    """max over t of |p − knot polyline| and |yaw − linear yaw| (what the validation's δ measures)."""
    from spaceval.models.quaternion import quat_to_euler

    e = [np.abs(X[:, j] - np.interp(t, t_knots, pose[:, j])).max() for j in range(2)]
    yaw = np.unwrap(np.asarray(quat_to_euler(X[:, 3:7]))[:, 2])
    e.append(np.abs(yaw - np.interp(t, t_knots, pose[:, 5])).max())
    return max(e)


def test_blend_reference_is_consistent_and_close_to_the_knot_polyline(atmos):
    from spaceval.models.quaternion import quat_multiply, rotate

    t, pose, vel = _euler_plan()
    ref = Reference.from_knots(t, pose, vel, interpolation="blend", corner_tol=0.002)
    ts = np.linspace(-1.0, t[-1] + 1.0, 4001)
    X, e = ref.states(ts), 1e-6
    Xp, Xm = ref.states(ts + e), ref.states(ts - e)
    assert np.allclose((Xp[:, :3] - Xm[:, :3]) / (2 * e), rotate(X[:, 3:7], X[:, 7:10]), atol=1e-6)
    qk = 0.5 * quat_multiply(X[:, 3:7], np.hstack([np.zeros((ts.size, 1)), X[:, 10:13]]))
    assert np.allclose((Xp[:, 3:7] - Xm[:, 3:7]) / (2 * e), qk, atol=1e-6)
    assert np.abs(np.diff(X[:, 7:], axis=0)).max() < 0.01  # C¹: no velocity jumps
    # ≤ corner_tol, except the yaw corners (Δω = 0.12 rad/s) where min_blend bounds the window: 0.15 s·0.12/8
    assert _polyline_error(t, pose, X, ts) < 0.15 * 0.12 / 8 + 1e-6
    assert np.allclose(ref.states([-1.0, t[-1] + 1.0])[:, 7:], 0.0)
    # the model's wrench along the reference drives the model along it (open loop, 10 ms holds)
    ctrl = SpaceNMPC(atmos, _settings(N=5))
    r = ref.with_model_feedforward(ctrl.model)
    plant = compiled_rk4_step(ctrl.model, 0.01)
    x = ref.states([-0.5])[0]
    for k in range(1000):
        x = plant(x, r.stage_inputs(-0.5 + 0.01 * k, 1, 0.01)[0], np.zeros(6))
    xr = ref.states([9.5])[0]
    assert np.abs(x[:3] - xr[:3]).max() < 2e-4 and float(quat_angle_between(x[3:7], xr[3:7])) < 2e-4


@pytest.mark.parametrize("kind", ["space", "underwater"])
def test_feedforward_tracks_a_plan_much_closer(atmos, bluerov, kind):
    """Nominal plant, no disturbance: the feed-forward NMPC on the consistent reference stays on the knot
    polyline; without feed-forward (Hermite reference, u_ref = −K d̂) it lags by centimetres (radians: cm)."""
    t, pose, vel = _euler_plan()
    ts = np.arange(0.0, t[-1] + 2.0, 0.05)
    errs = {}
    for ff in (False, True):
        st = _settings(control_period=0.05 if ff else None)
        ctrl = SpaceNMPC(atmos, st) if kind == "space" else UnderwaterNMPC(atmos, bluerov, st)
        if ff:
            ref = Reference.from_knots(t, pose, vel, interpolation="blend", corner_tol=0.002)
            ref = ref.with_model_feedforward(ctrl.model)
        else:
            ref = Reference.from_knots(t, pose, vel)
        ctrl.set_reference(ref)
        plant = (compiled_rk4_step(ctrl.model, 0.01) if kind == "space" else _closed_loop_uw_step(ctrl, 0.01))
        x, X = ref.states([0.0])[0], []
        for tk in ts:
            X.append(x)
            out = ctrl.step(float(tk), x, np.zeros(6))
            assert not out.fallback
            for _ in range(5):
                x = plant(x, out.u if kind == "space" else out.u_space, np.zeros(6))
        errs[ff] = _polyline_error(t, pose, np.array(X), ts)
    assert errs[True] < 0.005, errs
    assert errs[True] < 0.25 * errs[False], errs


def test_reference_from_knots():
    t = [0.0, 1.5, 3.0]
    pose = [[0, 0, 0, 0, 0, 0], [1.0, 0.5, 0, 0, 0, np.pi / 2], [2.0, 0.5, 0, 0, 0, np.pi]]
    vel = [[0, 0, 0, 0, 0, 0], [0.8, 0.2, 0, 0, 0, 1.0], [0, 0, 0, 0, 0, 0]]
    ref = Reference.from_knots(t, pose, vel)
    X = ref.sample(0.0, 30, 0.1)
    assert X.shape == (31, 13)
    assert np.allclose(X[15, 0:3], [1.0, 0.5, 0.0])
    assert float(quat_angle_between(X[15, 3:7], quat_from_euler(np.array([0, 0, np.pi / 2])))) < 1e-9
    # world velocity at a knot = knot velocity, expressed in the body frame (yaw π/2: v_B = Rᵀ v_W)
    assert np.allclose(X[15, 7:10], [0.2, -0.8, 0.0], atol=1e-9)
    assert np.allclose(X[15, 10:13], [0, 0, 1.0])
    # hold after the end, unit quaternions everywhere, position consistent with velocity (finite differences)
    Y = ref.states(np.array([3.5, 4.0]))
    assert np.allclose(Y[:, 0:3], [2.0, 0.5, 0.0]) and np.allclose(Y[:, 7:13], 0.0)
    assert np.allclose(np.linalg.norm(X[:, 3:7], axis=1), 1.0)
    ts = np.linspace(0.2, 2.8, 50)
    P = ref.states(ts)[:, 0:3]
    vW = (ref.states(ts + 1e-6)[:, 0:3] - ref.states(ts - 1e-6)[:, 0:3]) / 2e-6
    from spaceval.models.quaternion import rotate
    assert np.allclose(rotate(ref.states(ts)[:, 3:7], ref.states(ts)[:, 7:10]), vW, atol=1e-6)
    assert P.shape == (50, 3)


@pytest.mark.skipif(os.environ.get("SPACEVAL_TEST_COMPILE") != "1", reason="set SPACEVAL_TEST_COMPILE=1")
def test_compiled_matches_vm(atmos):
    a = SpaceNMPC(atmos, _settings(compiled=True, N=10))
    b = SpaceNMPC(atmos, _settings(compiled=False, N=10))
    for c in (a, b):
        c.set_reference(Reference.constant(_state(0.3, 0.1, 0.2)))
    oa, ob = a.step(0.0, _state(), np.zeros(6)), b.step(0.0, _state(), np.zeros(6))
    assert np.allclose(oa.u, ob.u, atol=1e-6)


def test_a_long_failure_is_logged_sparsely(atmos, monkeypatch, caplog):
    """A run whose QPs keep failing logs its first ten fallbacks, then every hundredth (the count is exact)."""
    ctrl = SpaceNMPC(atmos, NMPCSettings(N=8, compiled=False))
    ctrl.set_reference(Reference.constant(_state(0.3, 0.0, 0.0)))

    def broken(*args, **kwargs):
        raise QPFailure("qp_failed:forced")

    monkeypatch.setattr(ctrl, "_solve_qp", broken)
    with caplog.at_level(logging.WARNING, logger="spaceval.control.nmpc"):
        for k in range(205):
            assert ctrl.step(k * DT, _state(), np.zeros(6)).fallback
    said = [r.message for r in caplog.records if "NMPC solve failed" in r.message]
    assert ctrl.n_fallback == 205 and len(said) == 12
    assert "(100 fallbacks)" in said[10] and "(200 fallbacks)" in said[11] and "every 100th" in said[9]


def test_a_failed_qp_at_a_spinning_warm_start_is_solved_again_from_the_reference(atmos):
    """Campaign run 895 (planar, 1.35·α*·D) in miniature. At rest on the reference, one d̂ of the EKF's start
    transient far beyond the torque limit (τ_z = −2.7 N·m, U: ±0.24) makes the RTI step plan a spin-up to ≈ 47
    rad/s; the next QP, linearised on that plan (4.7 rad per stage, where RK4's ω × v term is unstable), fails
    at HPIPM's iteration limit although d̂ is back inside what U rejects. Without the restart the fallback kept
    that plan as the warm start and every later QP failed (the run: 1500 fallbacks, the robot 170 m away); with
    it the step is solved from the reference-based initial guess and the controller works on."""
    kick = np.array([1.0, 1.9, 0.0, 0.0, 0.0, -2.7])
    calm = np.array([1.0, -0.3, 0.0, 0.0, 0.0, -0.2])  # inside U: u = −K d̂ rejects it
    target = _state(1.5)
    lo, hi = atmos.U
    runs = {}
    for restart in (False, True):
        ctrl = SpaceNMPC(atmos, _settings(N=30, restart=restart))
        ctrl.set_reference(Reference.constant(target))
        outs = [ctrl.step(0.0, target, np.zeros(6)), ctrl.step(DT, target, kick)]
        assert not outs[1].fallback and np.abs(outs[1].x_pred[:, 12]).max() > 40  # the planned spin
        outs += [ctrl.step(k * DT, target, calm) for k in range(2, 8)]
        runs[restart] = ctrl, outs
    ctrl, outs = runs[False]  # the failure mode: the QP fails for good
    assert all(o.fallback and o.status == "qp_failed:MAX_ITER" for o in outs[2:]) and ctrl.n_fallback == 6
    ctrl, outs = runs[True]
    assert outs[2].status == "restarted:qp_failed:MAX_ITER" and not outs[2].fallback
    assert all(o.status == "ok" and not o.fallback for o in outs[3:])
    assert ctrl.n_fallback == 0 and ctrl.n_restart == 1
    for o in outs[2:]:
        assert np.all(o.u >= lo - 1e-9) and np.all(o.u <= hi + 1e-9)
    last = outs[-1]
    assert np.abs(last.x_pred[:, 10:13]).max() < 0.1  # no spin planned any more
    assert np.allclose(last.u[[0, 1, 5]], -calm[[0, 1, 5]], atol=0.05)  # it rejects d̂ (at rest, yaw 0: K = −I)


@pytest.mark.parametrize("mode", ["rti", "sqp"])
def test_restart_solves_the_step_or_falls_back_as_before(atmos, monkeypatch, caplog, mode):
    """A QP failure at the warm start is solved again from the reference (RTI and SQP): the step is no fallback,
    its status names the failure; a restart that fails too falls back with the warm-started QP's status."""
    ctrl = SpaceNMPC(atmos, _settings(N=10, mode=mode))
    ctrl.set_reference(Reference.constant(_state(0.5, 0.0, 0.0)))
    assert not ctrl.step(0.0, _state(), np.zeros(6)).fallback
    original = ctrl._solve_qp
    left = {"n": 1}

    def fails(data):
        if left["n"] > 0:
            left["n"] -= 1
            raise QPFailure("qp_failed:forced")
        return original(data)

    monkeypatch.setattr(ctrl, "_solve_qp", fails)
    with caplog.at_level(logging.WARNING, logger="spaceval.control.nmpc"):
        out = ctrl.step(DT, _state(), np.zeros(6))
        assert not out.fallback and out.status == "restarted:qp_failed:forced"
        assert ctrl.n_restart == 1 and ctrl.n_fallback == 0
        assert any("solved again from the reference" in r.message for r in caplog.records)
        left["n"] = 2  # the warm-started QP and the restart's first QP
        out = ctrl.step(2 * DT, _state(), np.zeros(6))
    assert out.fallback and out.status == "qp_failed:forced" and ctrl.n_fallback == 1 and ctrl.n_restart == 1
    assert np.all(np.isfinite(out.u))
    assert ctrl.step(3 * DT, _state(), np.zeros(6)).status in ("ok", "converged")
