"""Array backends: one set of model equations, evaluated on floats, NumPy batches or CasADi symbols.

Every model in :mod:`spaceval.models` writes its equations once, as functions of *scalar components*
(lists of entries) using only ``+ - * /`` and the few operations of a :class:`Backend`. The same
function is then evaluated with

* :data:`FLOAT` – Python floats; the fastest path for one state (the plants' hot loop),
* :data:`NUMPY` – NumPy arrays of shape ``(B,)`` per component; vectorised over a batch of states,
* :data:`CASADI` – CasADi ``SX``/``MX`` scalars; symbolic graphs for NMPC, EKF Jacobians and NLPs.

Vectors are plain Python lists of components while a model computes; :meth:`Backend.stack` turns the
result into a NumPy array (``(n,)`` or ``(B, n)``) or a CasADi column. Constant matrices (mass matrix and
its inverse, damping) are applied by :class:`ConstMatrix`, which skips structural zeros, so the
symbolic graphs stay as sparse as the physics.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

Scalar = Any  # float | np.ndarray of shape (B,) | ca.SX | ca.MX
Vec = list  # list of Scalar components


class Backend:
    """Elementary operations on scalar components; subclasses fix the element type."""

    name = "abstract"

    def sqrt(self, a: Scalar) -> Scalar:
        raise NotImplementedError

    def fabs(self, a: Scalar) -> Scalar:
        raise NotImplementedError

    def sin(self, a: Scalar) -> Scalar:
        raise NotImplementedError

    def cos(self, a: Scalar) -> Scalar:
        raise NotImplementedError

    def atan2(self, y: Scalar, x: Scalar) -> Scalar:
        raise NotImplementedError

    def asin_clipped(self, a: Scalar) -> Scalar:
        """asin of ``a`` clipped to [-1, 1] (rounding can push |a| slightly above 1)."""
        raise NotImplementedError

    def stack(self, items: Sequence[Scalar]) -> Any:
        """A vector from components: NumPy ``(n,)``/``(B, n)`` or a CasADi column ``(n, 1)``."""
        raise NotImplementedError

    def stack_matrix(self, rows: Sequence[Sequence[Scalar]]) -> Any:
        """A matrix from rows of components: NumPy ``(r, c)``/``(B, r, c)`` or CasADi ``(r, c)``."""
        raise NotImplementedError


class _FloatBackend(Backend):
    name = "float"

    def sqrt(self, a: float) -> float:
        return math.sqrt(a)

    def fabs(self, a: float) -> float:
        return abs(a)

    def sin(self, a: float) -> float:
        return math.sin(a)

    def cos(self, a: float) -> float:
        return math.cos(a)

    def atan2(self, y: float, x: float) -> float:
        return math.atan2(y, x)

    def asin_clipped(self, a: float) -> float:
        return math.asin(min(1.0, max(-1.0, a)))

    def stack(self, items: Sequence[float]) -> np.ndarray:
        return np.array(items, dtype=float)

    def stack_matrix(self, rows: Sequence[Sequence[float]]) -> np.ndarray:
        return np.array(rows, dtype=float)


class _NumpyBackend(Backend):
    name = "numpy"

    def sqrt(self, a: np.ndarray) -> np.ndarray:
        return np.sqrt(a)

    def fabs(self, a: np.ndarray) -> np.ndarray:
        return np.abs(a)

    def sin(self, a: np.ndarray) -> np.ndarray:
        return np.sin(a)

    def cos(self, a: np.ndarray) -> np.ndarray:
        return np.cos(a)

    def atan2(self, y: np.ndarray, x: np.ndarray) -> np.ndarray:
        return np.arctan2(y, x)

    def asin_clipped(self, a: np.ndarray) -> np.ndarray:
        return np.arcsin(np.clip(a, -1.0, 1.0))

    def stack(self, items: Sequence[Any]) -> np.ndarray:
        shape = np.broadcast_shapes(*(np.shape(c) for c in items))
        out = np.empty((*shape, len(items)))
        for i, c in enumerate(items):
            out[..., i] = c
        return out

    def stack_matrix(self, rows: Sequence[Sequence[Any]]) -> np.ndarray:
        shape = np.broadcast_shapes(*(np.shape(c) for row in rows for c in row))
        out = np.empty((*shape, len(rows), len(rows[0])))
        for i, row in enumerate(rows):
            for j, c in enumerate(row):
                out[..., i, j] = c
        return out


class _CasadiBackend(Backend):
    name = "casadi"

    def sqrt(self, a: Any) -> Any:
        return ca.sqrt(a)

    def fabs(self, a: Any) -> Any:
        return ca.fabs(a)

    def sin(self, a: Any) -> Any:
        return ca.sin(a)

    def cos(self, a: Any) -> Any:
        return ca.cos(a)

    def atan2(self, y: Any, x: Any) -> Any:
        return ca.atan2(y, x)

    def asin_clipped(self, a: Any) -> Any:
        return ca.asin(ca.fmin(1.0, ca.fmax(-1.0, a)))

    def stack(self, items: Sequence[Any]) -> Any:
        return ca.vertcat(*items)

    def stack_matrix(self, rows: Sequence[Sequence[Any]]) -> Any:
        return ca.vertcat(*[ca.horzcat(*row) for row in rows])


FLOAT: Backend = _FloatBackend()
NUMPY: Backend = _NumpyBackend()
CASADI: Backend = _CasadiBackend()

_CASADI_TYPES = (ca.SX, ca.MX, ca.DM)


def is_symbolic(a: Any) -> bool:
    """True for CasADi SX/MX/DM objects (they are evaluated with :data:`CASADI`)."""
    return isinstance(a, _CASADI_TYPES)


def split(a: Any, n: int) -> tuple[Vec, Backend]:
    """Components of a vector argument and the backend to evaluate them with.

    ``a`` is a NumPy/array-like of shape ``(n,)`` (-> Python floats, :data:`FLOAT`), ``(B, n)`` or any
    ``(..., n)`` (-> arrays of shape ``(...)``, :data:`NUMPY`), or a CasADi column of ``n`` rows
    (-> scalars, :data:`CASADI`).
    """
    if is_symbolic(a):
        if a.shape != (n, 1):
            raise ValueError(f"expected a CasADi column of {n} rows, got shape {a.shape}")
        return list(ca.vertsplit(a)), CASADI
    arr = np.asarray(a, dtype=float)
    if arr.shape[-1:] != (n,):
        raise ValueError(f"expected last dimension {n}, got shape {arr.shape}")
    if arr.ndim == 1:
        return arr.tolist(), FLOAT
    return list(np.moveaxis(arr, -1, 0)), NUMPY


def join_backend(*bes: Backend) -> Backend:
    """The backend for mixed arguments: CasADi beats NumPy beats float."""
    for be in (CASADI, NUMPY):
        if any(b is be for b in bes):
            return be
    return FLOAT


def split_like(a: Any, n: int, be: Backend) -> Vec:
    """Components of ``a`` for an evaluation with backend ``be`` (``None`` gives zeros)."""
    if a is None:
        return [0.0] * n
    comps, _ = split(a, n)
    return comps


class ConstMatrix:
    """A constant matrix applied to component lists, skipping structural zeros.

    ``ConstMatrix(A).apply(v)`` is ``A @ v`` for a list ``v`` of components of any backend.
    """

    __slots__ = ("_rows", "shape", "value")

    def __init__(self, value: np.ndarray) -> None:
        A = np.array(value, dtype=float)
        if A.ndim != 2:
            raise ValueError("ConstMatrix needs a 2-D array")
        self.value = A
        self.shape = A.shape
        self._rows = [[(j, float(a)) for j, a in enumerate(row) if a != 0.0] for row in A]

    def apply(self, v: Vec) -> Vec:
        out = []
        for row in self._rows:
            acc: Scalar = 0.0
            for j, a in row:
                acc = acc + (v[j] if a == 1.0 else a * v[j])
            out.append(acc)
        return out


# --- small vector algebra on component lists -------------------------------------------------


def cross(a: Vec, b: Vec) -> Vec:
    """a × b for 3-component lists."""
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def dot(a: Vec, b: Vec) -> Scalar:
    acc: Scalar = 0.0
    for ai, bi in zip(a, b, strict=True):
        acc = acc + ai * bi
    return acc


def add(a: Vec, b: Vec) -> Vec:
    return [ai + bi for ai, bi in zip(a, b, strict=True)]


def sub(a: Vec, b: Vec) -> Vec:
    return [ai - bi for ai, bi in zip(a, b, strict=True)]


def scale(s: Scalar, a: Vec) -> Vec:
    return [s * ai for ai in a]


def matvec(A: Sequence[Sequence[Scalar]], v: Vec) -> Vec:
    """A v for a matrix given as rows of components."""
    return [dot(list(row), v) for row in A]


def matTvec(A: Sequence[Sequence[Scalar]], v: Vec) -> Vec:
    """Aᵀ v for a matrix given as rows of components."""
    n = len(A[0])
    return [dot([A[i][j] for i in range(len(A))], v) for j in range(n)]


class CompiledFunction:
    """Low-overhead numeric evaluation of a dense ``ca.Function`` (≈1 µs per call instead of ≈35 µs).

    Arguments are copied into preallocated arrays that CasADi reads through a ``FunctionBuffer``; results
    are returned as fresh NumPy arrays (1-D for column outputs, 2-D for matrices). Not re-entrant: use one
    instance per thread. Falls back to an ordinary call when the CasADi build lacks ``Function.buffer``.
    """

    def __init__(self, fn: ca.Function) -> None:
        self.function = fn
        self._in_shapes = [fn.size_in(i) for i in range(fn.n_in())]
        self._out_shapes = [fn.size_out(i) for i in range(fn.n_out())]
        self._ins = [np.zeros(s[0] * s[1]) for s in self._in_shapes]
        self._outs = [np.zeros(s[0] * s[1]) for s in self._out_shapes]
        self._in_col = [s[1] == 1 for s in self._in_shapes]
        self._single_col = len(self._out_shapes) == 1 and self._out_shapes[0][1] == 1
        self._trigger = None
        if hasattr(fn, "buffer"):
            buf, trigger = fn.buffer()
            for i, a in enumerate(self._ins):
                buf.set_arg(i, memoryview(a))
            for i, a in enumerate(self._outs):
                buf.set_res(i, memoryview(a))
            self._buf, self._trigger = buf, trigger

    def __call__(self, *args: Any) -> Any:
        if self._trigger is None:
            res = self.function(*args)
            res = res if isinstance(res, tuple) else (res,)
            outs = [np.asarray(r, dtype=float).ravel(order="F") for r in res]
        else:
            for a, v, col in zip(self._ins, args, self._in_col, strict=True):
                if v is None:
                    a.fill(0.0)
                elif col:
                    a[:] = v
                else:
                    a[:] = np.ravel(v, order="F")  # CasADi stores matrices column-major
            self._trigger()
            if self._single_col:
                return self._outs[0].copy()
            outs = [a.copy() for a in self._outs]
        shaped = [o if s[1] == 1 else o.reshape(s, order="F") for o, s in zip(outs, self._out_shapes, strict=True)]
        return shaped[0] if len(shaped) == 1 else tuple(shaped)
