"""Fixed-step integrators for ``ẋ = xdot(x, u, d)``: RK4 and forward Euler, NumPy or CasADi.

The step functions are plain arithmetic on whatever ``xdot`` returns, so they work on a NumPy state
``(n,)``, a batch ``(B, n)`` or a CasADi column. For the 13-state nonlinear models the quaternion
``x[3:7]`` is renormalised after every step (``quat_slice``; ``None`` for models without one).

``xdot`` is any callable ``(x, u, d) -> ẋ``; a model's bound method ``model.xdot`` is typical, or
``model.compiled("xdot")`` for the fastest single-state plant loop.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from spaceval.models.backend import CompiledFunction, is_symbolic

XdotFn = Callable[[Any, Any, Any], Any]
QUAT_SLICE = slice(3, 7)


def renormalize_quaternion(x: Any, quat_slice: slice | None = QUAT_SLICE) -> Any:
    """Return ``x`` with ``x[quat_slice]`` scaled to unit norm (NumPy ``(..., n)`` or CasADi column)."""
    if quat_slice is None:
        return x
    if is_symbolic(x):
        q = x[quat_slice]
        parts = [x[: quat_slice.start], q / ca.norm_2(q), x[quat_slice.stop :]]
        return ca.vertcat(*[p for p in parts if p.shape[0] > 0])
    x = np.array(x, dtype=float)
    q = x[..., quat_slice]
    x[..., quat_slice] = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return x


def euler_step(xdot: XdotFn, x: Any, u: Any, d: Any, dt: float, quat_slice: slice | None = QUAT_SLICE) -> Any:
    """Forward Euler: ``x + dt·xdot(x, u, d)`` [dt in s], quaternion renormalised."""
    return renormalize_quaternion(x + dt * xdot(x, u, d), quat_slice)


def rk4_step(xdot: XdotFn, x: Any, u: Any, d: Any, dt: float, quat_slice: slice | None = QUAT_SLICE) -> Any:
    """Classical 4th-order Runge–Kutta with ``u`` and ``d`` held constant over the step [dt in s]."""
    k1 = xdot(x, u, d)
    k2 = xdot(x + (0.5 * dt) * k1, u, d)
    k3 = xdot(x + (0.5 * dt) * k2, u, d)
    k4 = xdot(x + dt * k3, u, d)
    return renormalize_quaternion(x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4), quat_slice)


def rollout(
    xdot: XdotFn,
    x0: np.ndarray,
    U: np.ndarray,
    dt: float,
    D: np.ndarray | None = None,
    method: str = "rk4",
    quat_slice: slice | None = QUAT_SLICE,
) -> np.ndarray:
    """Integrate over a sequence of inputs (zero-order hold), optionally for a batch of initial states.

    ``x0``: ``(n,)`` or ``(B, n)``; ``U``: ``(N, m)`` (same inputs for the whole batch) or ``(N, B, m)``;
    ``D``: like ``U`` or ``None`` (zero). Returns the states at the knots, ``(N + 1, n)`` or
    ``(N + 1, B, n)``, with ``X[0] = x0``. A batch is stepped with one vectorised call per stage.
    """
    step = {"rk4": rk4_step, "euler": euler_step}.get(method)
    if step is None:
        raise ValueError(f"unknown method {method!r} (rk4 or euler)")
    x = np.array(x0, dtype=float)
    U = np.asarray(U, dtype=float)
    X = np.empty((U.shape[0] + 1, *x.shape))
    X[0] = x
    for k in range(U.shape[0]):
        x = step(xdot, x, U[k], None if D is None else D[k], dt, quat_slice)
        X[k + 1] = x
    return X


def casadi_rk4_step(
    model: Any,
    dt: float,
    substeps: int = 1,
    renormalize: bool = True,
    sym: type = ca.SX,
    name: str = "rk4_step",
) -> ca.Function:
    """``ca.Function`` (x, u, d) -> x⁺: ``substeps`` RK4 steps of ``dt/substeps`` [s] of ``model.xdot``.

    For the NMPC prediction model (``sym=ca.MX`` keeps the graph small when it is embedded many times).
    ``renormalize`` rescales the quaternion at the end of the step (the models have ``nx = 13``).
    """
    x, u, d = sym.sym("x", model.nx), sym.sym("u", model.nu), sym.sym("d", model.nd)
    h = dt / substeps
    xn = x
    qs = QUAT_SLICE if renormalize and model.nx == 13 else None
    for _ in range(substeps):
        xn = rk4_step(model.xdot, xn, u, d, h, None)
    xn = renormalize_quaternion(xn, qs)
    return ca.Function(name, [x, u, d], [xn], ["x", "u", "d"], ["x_next"])


def compiled_rk4_step(model: Any, dt: float, substeps: int = 1) -> CompiledFunction:
    """Fast numeric single-state RK4 step ``(x, u, d) -> x⁺`` (compiled SX graph behind a buffer)."""
    return CompiledFunction(casadi_rk4_step(model, dt, substeps))
