"""Model evaluation cost: pure-Python/NumPy path vs compiled CasADi (DM call and zero-copy buffer).

One definition of each model is evaluated (a) on Python floats, (b) on NumPy batches, (c) through the
compiled SX ``ca.Function`` called with DM conversion, (d) through the same Function behind a
``FunctionBuffer`` (:class:`spaceval.models.backend.CompiledFunction`). Prints µs per call.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from common import report  # noqa: E402
from spaceval.control.feedback_equivalence import FeedbackEquivalence  # noqa: E402
from spaceval.models import HydroParams, OrbitParams, RigidBodyParams, SpaceRobotModel, UnderwaterModel  # noqa: E402
from spaceval.models.integrators import compiled_rk4_step, rk4_step  # noqa: E402


def per_call_us(fn, n: int) -> float:
    fn()
    best = np.inf
    for _ in range(3):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        best = min(best, (time.perf_counter() - t0) / n)
    return best * 1e6


def main() -> None:
    rb = RigidBodyParams(13.5, [0.26, 0.23, 0.37])
    hydro = HydroParams([6.36, 7.12, 18.68, 0.189, 0.135, 0.222], [13.7, 0, 33.0, 0, 0.8, 0],
                        [141, 217, 190, 1.19, 0.47, 1.5], 13.5 * 9.82, 13.5 * 9.82, np.zeros(3), np.array([0, 0, 0.01]))
    models = {
        "M_sp": SpaceRobotModel(rb),
        "M_sp + CW": SpaceRobotModel(rb, OrbitParams()),
        "M_uw": UnderwaterModel(rb, hydro),
        "M_uw + current": UnderwaterModel(rb, hydro, current_W=[0.1, 0.05, 0.0]),
    }
    rng = np.random.default_rng(0)
    x = rng.normal(size=13)
    x[3:7] /= np.linalg.norm(x[3:7])
    u, d = rng.normal(size=6), rng.normal(size=6)
    X = np.tile(x, (1000, 1))
    n = 5000
    for name, m in models.items():
        fn = m.casadi_function("xdot")
        fast = m.compiled("xdot")
        step = compiled_rk4_step(m, 0.01)
        rows = [
            ("xdot, Python floats (one state)", f"{per_call_us(lambda m=m: m.xdot(x, u, d), n):8.2f} µs"),
            ("xdot, CasADi Function (DM call)", f"{per_call_us(lambda fn=fn: fn(x, u, d), n):8.2f} µs"),
            ("xdot, CasADi buffer (compiled)", f"{per_call_us(lambda f=fast: f(x, u, d), n):8.2f} µs"),
            ("xdot, NumPy batch of 1000 (per state)", f"{per_call_us(lambda m=m: m.xdot(X, u, d), 200) / 1000:8.3f} µs"),
            ("RK4 step, NumPy over floats path", f"{per_call_us(lambda m=m: rk4_step(m.xdot, x, u, d, 0.01), n):8.2f} µs"),
            ("RK4 step, compiled", f"{per_call_us(lambda s=step: s(x, u, d), n):8.2f} µs"),
        ]
        report(name, rows)
    fe = FeedbackEquivalence(models["M_sp"], models["M_uw"])
    fe_fast = fe.casadi_function()
    report("feedback equivalence u_sp->uw", [
        ("Python floats", f"{per_call_us(lambda: fe(x, u), n):8.2f} µs"),
        ("CasADi Function (DM call)", f"{per_call_us(lambda: fe_fast(x, u), n):8.2f} µs"),
        ("CasADi buffer (compiled)", f"{per_call_us(lambda: fe.compiled()(x, u), n):8.2f} µs"),
    ])


if __name__ == "__main__":
    main()
