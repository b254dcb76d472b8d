"""The attitude between samples of a recording is the slerp of its two quaternions (spaceval.conventions).

Oracles written here, independently of the code under test: the geodesic angle from the Hamilton product of
quaternions, rotation matrices from Rodrigues' formula, and a rotation about a fixed axis at a constant rate
(whose attitude at any time is known in closed form). Component-wise interpolation of the quaternion columns
(the previous behaviour) fails these: it leaves the unit sphere, runs at a varying rate and, across a sign
flip of one sample, passes near the zero quaternion.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from spaceval.conventions import quat_interp, quat_slerp
from spaceval.sim.runner import RunLog, Stream
from spaceval.spec import Evaluator, Eventually, Interval, Signal
from spaceval.spec.attitude import QUAT_DIMS, Pointing
from spaceval.validation.judge import executed_signal
from spaceval.validation.recorded import mission_window


def _mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of rows [w, x, y, z]."""
    w1, v1, w2, v2 = a[..., :1], a[..., 1:], b[..., :1], b[..., 1:]
    return np.concatenate([w1 * w2 - np.sum(v1 * v2, axis=-1, keepdims=True),
                           w1 * v2 + w2 * v1 + np.cross(v1, v2)], axis=-1)


def _angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Rotation angle [0, π] between attitudes (rows): 2 atan2(|vec(a* b)|, |w(a* b)|)."""
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    d = _mul(a * np.array([1.0, -1.0, -1.0, -1.0]), b)
    return 2.0 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))


def _about(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Quaternions of rotations by ``angle`` about the unit ``axis``."""
    angle = np.asarray(angle, float)
    return np.column_stack([np.cos(angle / 2), np.sin(angle / 2)[:, None] * axis[None, :]])


def _rodrigues(axis: np.ndarray, angle: float) -> np.ndarray:
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + math.sin(angle) * K + (1 - math.cos(angle)) * K @ K


def _random_unit(rng: np.random.Generator, n: int, dim: int) -> np.ndarray:
    v = rng.normal(size=(n, dim))
    return v / np.linalg.norm(v, axis=1, keepdims=True)


def test_slerp_is_unit_at_constant_rate_and_halves_the_geodesic() -> None:
    rng = np.random.default_rng(1)
    q0 = _random_unit(rng, 300, 4)
    q1 = _random_unit(rng, 300, 4)
    q1[:20] = q0[:20] + 1e-9 * rng.normal(size=(20, 4))  # (almost) equal attitudes
    q1[20:40] = _mul(q0[20:40], _about(_random_unit(rng, 1, 3)[0], np.full(20, math.pi - 1e-3)))  # almost π apart
    full = _angle(q0, q1)
    mid = quat_slerp(q0, q1, 0.5)
    assert np.allclose(np.linalg.norm(mid, axis=1), 1.0, atol=1e-14)
    assert np.allclose(_angle(q0, mid), full / 2, atol=1e-9)
    assert np.allclose(_angle(mid, q1), full / 2, atol=1e-9)
    s = rng.uniform(0, 1, 300)
    q = quat_slerp(q0, q1, s)
    assert np.allclose(_angle(q0, q), s * full, atol=1e-9)  # constant rate along the geodesic
    assert np.allclose(_angle(q, q1), (1 - s) * full, atol=1e-9)
    assert np.all(np.sum(q * q0, axis=1) >= 0)  # in q0's hemisphere
    assert np.allclose(_angle(quat_slerp(q0, q1, 0.0), q0), 0, atol=1e-12)
    assert np.allclose(_angle(quat_slerp(q0, q1, 1.0), q1), 0, atol=1e-7)


def test_the_sign_of_either_sample_does_not_matter() -> None:
    rng = np.random.default_rng(2)
    q0, q1 = _random_unit(rng, 200, 4), _random_unit(rng, 200, 4)
    s = rng.uniform(0, 1, 200)
    ref = quat_slerp(q0, q1, s)
    for a, b in ((q0, -q1), (-q0, q1), (-q0, -q1)):
        assert np.allclose(_angle(quat_slerp(a, b, s), ref), 0, atol=1e-7)
    # the shortest arc: never longer than π/2 from either end at the midpoint
    assert np.all(_angle(q0, quat_slerp(q0, -q1, 0.5)) <= math.pi / 2 + 1e-12)


def test_pointing_robustness_on_a_sampled_rotation_about_a_fixed_axis_is_the_analytic_value() -> None:
    """A body turning about a fixed axis at ω, recorded at uneven times with random quaternion signs: the pointing
    predicate between samples (and at a window end between samples) is θ − ∠(R(n, ω t) b, d) in closed form."""
    rng = np.random.default_rng(3)
    n = _random_unit(rng, 1, 3)[0]
    omega = 0.8  # rad/s; samples up to 2.5 s apart: steps up to 2 rad, all below π (the shortest arc)
    t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.5, 2.5, 12))])
    q = _about(n, omega * t) * rng.choice([-1.0, 1.0], size=(t.size, 1))
    sig = Signal(t, {d: q[:, i] for i, d in enumerate(QUAT_DIMS)}, interpolate=True)
    b, d, theta = np.array([1.0, 0.0, 0.0]), np.array([0.0, 0.3, 1.0]), 0.4
    f = Pointing.make(b, d, theta)
    ev = Evaluator(sig, {})

    def analytic(tt: float) -> float:
        v = _rodrigues(n, omega * tt) @ b
        return theta - math.atan2(np.linalg.norm(np.cross(v, d)), float(v @ d))

    times = rng.uniform(0, t[-1], 40)
    got = np.array([ev.value(f, float(tt)) for tt in times])
    assert np.allclose(got, [analytic(tt) for tt in times], atol=1e-9)
    # a point window that ends between samples reads the slerped attitude there
    a = float(0.5 * (t[3] + t[4]) + 0.1)
    assert ev.value(Eventually(Interval(a, a), f), 0.0) == pytest.approx(analytic(a), abs=1e-9)


def test_quat_interp_holds_the_ends_and_returns_the_samples() -> None:
    t = np.array([0.0, 1.0, 3.0])
    q = _about(np.array([0.0, 0.0, 1.0]), np.array([0.0, 1.0, 2.0]))
    q[1] *= -1
    out = quat_interp(t, q, np.array([-1.0, 0.0, 1.0, 2.0, 3.0, 5.0]))
    assert np.array_equal(out[[1, 2, 4]], q)
    assert np.array_equal(out[0], q[0]) and np.array_equal(out[5], q[2])
    assert _angle(out[3], _about(np.array([0.0, 0.0, 1.0]), np.array([1.5]))[0]) == pytest.approx(0, abs=1e-12)


def test_judging_interpolates_the_recorded_attitude_by_slerp() -> None:
    """The two places where judging adds attitudes between recorded samples: a sample at the mission start
    (validation.recorded.mission_window) and the plan's knot times (validation.judge.executed_signal)."""
    n = np.array([0.0, 0.6, 0.8])
    omega = 0.7
    t = np.array([-1.3, 0.9, 2.9, 4.8])  # steps of 1.3–1.5 rad
    q = _about(n, omega * t) * np.array([[1.0], [-1.0], [1.0], [-1.0]])
    x = np.column_stack([np.zeros((t.size, 3)), q, np.zeros((t.size, 6))])
    tt, xx = mission_window(t, x, 4.8)
    assert tt[0] == 0.0
    assert np.linalg.norm(xx[0, 3:7]) == pytest.approx(1.0, abs=1e-14)
    assert _angle(xx[0, 3:7], _about(n, np.array([0.0]))[0]) == pytest.approx(0, abs=1e-12)
    log = RunLog({}, {"plant": Stream(t, {"x_true": x}, 1.0)})
    extra = np.array([-0.4, 1.7, 3.3])
    sig = executed_signal(log, extra_times=extra)
    at = np.searchsorted(sig.t, extra)
    assert np.array_equal(sig.t[at], extra)
    qs = np.column_stack([sig[d] for d in QUAT_DIMS])[at]
    assert np.allclose(np.linalg.norm(qs, axis=1), 1.0, atol=1e-14)
    assert np.allclose(_angle(qs, _about(n, omega * extra)), 0, atol=1e-9)
    # the Euler columns there are the angles of that attitude (an independent conversion: SciPy's intrinsic ZYX),
    # not a linear blend of the neighbours' angles
    from scipy.spatial.transform import Rotation

    ypr = Rotation.from_quat(qs, scalar_first=True).as_euler("ZYX")
    rpy = np.column_stack([sig[d] for d in ("roll", "pitch", "yaw")])[at]
    rot_sig = Rotation.from_euler("ZYX", rpy[:, ::-1])
    rot_ref = Rotation.from_euler("ZYX", ypr)
    assert np.allclose((rot_sig.inv() * rot_ref).magnitude(), 0.0, atol=1e-9)
