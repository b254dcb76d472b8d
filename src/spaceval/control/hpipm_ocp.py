"""HPIPM's own OCP-QP interface, called through ``ctypes`` with persistent memory.

The CasADi wheel ships HPIPM (``libhpipm.so``, with its headers, next to ``libcasadi``); CasADi's ``conic('hpipm')``
plugin uses it through a sparse-matrix front end that, per call, re-creates and zeroes every HPIPM structure,
converts the sparse QP to blocks, boxes every variable (±1e8 where unbounded) and treats a fixed initial state as
a zero-width inequality. :class:`HpipmOcpQP` instead talks to HPIPM's C API directly (``d_ocp_qp_dim``,
``d_ocp_qp``, ``d_ocp_qp_sol``, ``d_ocp_qp_ipm_arg``, ``d_ocp_qp_ipm_ws``), with

* the structures created **once** (memory from NumPy buffers, sizes from HPIPM's ``*_memsize`` functions);
* per-stage dimensions as given: ``nx[0] = 0`` eliminates the initial state, only variables with a finite bound
  get a box (``idxbu``), one-sided bounds are switched off by HPIPM's constraint masks;
* the stage data (``A B b Q S R q r lbu ubu C D lg ug``, column-major, stages concatenated) kept in NumPy arrays
  whose addresses HPIPM's ``d_ocp_qp_set_all`` reads: whoever fills them (a CasADi ``FunctionBuffer`` writing
  its outputs in place) needs no copy, and a solve is five foreign calls (set, solve, status, iterations, get).

QP of stage k (HPIPM's convention, dimensions per stage)::

    min Σ_k ½ uₖᵀRₖuₖ + uₖᵀSₖxₖ + ½ xₖᵀQₖxₖ + rₖᵀuₖ + qₖᵀxₖ
    s.t. x_{k+1} = Aₖxₖ + Bₖuₖ + bₖ,  lbuₖ ≤ uₖ[idxbuₖ] ≤ ubuₖ,  lgₖ ≤ Cₖxₖ + Dₖuₖ ≤ ugₖ.

The IPM options mirror CasADi's plugin: ``d_ocp_qp_ipm_arg_set_default(mode)``, then ``iter_max`` and the
stationarity / equality / inequality / complementarity tolerances, and ``mu0`` (the initial barrier parameter)
if given (the NMPC passes ``nmpc.HPIPM_MU0``). Status codes are HPIPM's
(:data:`STATUS_NAMES`); 0 is success. Not thread-safe (one object per controller).

If the library or one of its symbols cannot be loaded, :class:`HpipmUnavailable` is raised (the NMPC then uses the
CasADi plugin).
"""

from __future__ import annotations

import ctypes
import os
from collections.abc import Sequence

import numpy as np

#: HPIPM's ``enum hpipm_mode``
MODES = {"speed_abs": 0, "speed": 1, "balance": 2, "robust": 3}
#: HPIPM's ``enum hpipm_status``
STATUS_NAMES = {0: "SUCCESS", 1: "MAX_ITER", 2: "MIN_STEP", 3: "NAN_SOL", 4: "INCONS_EQ"}

_MAT_FIELDS = ("A", "B", "b", "Q", "S", "R", "q", "r", "lbu", "ubu", "C", "D", "lg", "ug")


class HpipmUnavailable(RuntimeError):
    """HPIPM's shared library (or a symbol of its OCP-QP interface) could not be loaded."""


def library_path() -> str:
    """Path of the ``libhpipm.so`` shipped in the CasADi wheel."""
    import casadi

    return os.path.join(os.path.dirname(casadi.__file__), "libhpipm.so")


_LIB: ctypes.CDLL | None = None


def _library() -> ctypes.CDLL:
    global _LIB
    if _LIB is not None:
        return _LIB
    path = library_path()
    try:
        lib = ctypes.CDLL(path)
    except OSError as exc:
        raise HpipmUnavailable(f"cannot load {path}: {exc}") from exc
    vp, i, sz = ctypes.c_void_p, ctypes.c_int, ctypes.c_size_t
    sig = {
        "d_ocp_qp_dim_strsize": (sz, []), "d_ocp_qp_dim_memsize": (sz, [i]),
        "d_ocp_qp_dim_create": (None, [i, vp, vp]), "d_ocp_qp_dim_set_all": (None, [vp] * 7),
        "d_ocp_qp_strsize": (sz, []), "d_ocp_qp_memsize": (sz, [vp]), "d_ocp_qp_create": (None, [vp, vp, vp]),
        "d_ocp_qp_set_all": (None, [vp] * 27),
        "d_ocp_qp_set_lbu_mask": (None, [i, vp, vp]), "d_ocp_qp_set_ubu_mask": (None, [i, vp, vp]),
        "d_ocp_qp_set_lg_mask": (None, [i, vp, vp]), "d_ocp_qp_set_ug_mask": (None, [i, vp, vp]),
        "d_ocp_qp_sol_strsize": (sz, []), "d_ocp_qp_sol_memsize": (sz, [vp]),
        "d_ocp_qp_sol_create": (None, [vp, vp, vp]), "d_ocp_qp_sol_get_all": (None, [vp] * 12),
        "d_ocp_qp_ipm_arg_strsize": (sz, []), "d_ocp_qp_ipm_arg_memsize": (sz, [vp]),
        "d_ocp_qp_ipm_arg_create": (None, [vp, vp, vp]), "d_ocp_qp_ipm_arg_set_default": (None, [i, vp]),
        "d_ocp_qp_ipm_arg_set_iter_max": (None, [vp, vp]), "d_ocp_qp_ipm_arg_set_tol_stat": (None, [vp, vp]),
        "d_ocp_qp_ipm_arg_set_tol_eq": (None, [vp, vp]), "d_ocp_qp_ipm_arg_set_tol_ineq": (None, [vp, vp]),
        "d_ocp_qp_ipm_arg_set_tol_comp": (None, [vp, vp]), "d_ocp_qp_ipm_arg_set_mu0": (None, [vp, vp]),
        "d_ocp_qp_ipm_arg_set_warm_start": (None, [vp, vp]),
        "d_ocp_qp_ipm_ws_strsize": (sz, []), "d_ocp_qp_ipm_ws_memsize": (sz, [vp, vp]),
        "d_ocp_qp_ipm_ws_create": (None, [vp, vp, vp, vp]), "d_ocp_qp_ipm_solve": (None, [vp, vp, vp, vp]),
        "d_ocp_qp_ipm_get_status": (None, [vp, vp]), "d_ocp_qp_ipm_get_iter": (None, [vp, vp]),
    }
    for name, (res, args) in sig.items():
        try:
            fn = getattr(lib, name)
        except AttributeError as exc:
            raise HpipmUnavailable(f"{path} has no symbol {name}") from exc
        fn.restype = res
        fn.argtypes = args
    _LIB = lib
    return lib


def _aligned(nbytes: int, align: int = 64) -> tuple[np.ndarray, int]:
    """A byte buffer of at least ``nbytes`` and the first ``align``-aligned address in it."""
    buf = np.zeros(int(nbytes) + align, dtype=np.uint8)
    addr = buf.ctypes.data
    return buf, addr + (-addr) % align


class HpipmOcpQP:
    """A persistent HPIPM OCP QP with fixed dimensions (see the module docstring).

    Parameters
    ----------
    nx, nu, nbu, ng:
        Per-stage numbers of states, inputs, input boxes and general constraints (length ``N + 1``).
    idxbu:
        Per stage, the input indices that have a box (``nbu[k]`` each).
    mode, iter_max, tol:
        HPIPM mode (``speed_abs``, ``speed``, ``balance``, ``robust``), iteration limit, and the common value of
        the four residual tolerances (stationarity, equality, inequality, complementarity).
    """

    def __init__(self, nx: Sequence[int], nu: Sequence[int], nbu: Sequence[int], ng: Sequence[int],
                 idxbu: Sequence[Sequence[int]], mode: str = "speed_abs", iter_max: int = 100,
                 tol: float = 1e-8, mu0: float | None = None) -> None:
        lib = _library()
        self._lib = lib
        N = len(nx) - 1
        if N < 1 or not (len(nu) == len(nbu) == len(ng) == len(idxbu) == N + 1):
            raise ValueError("nx, nu, nbu, ng and idxbu need N + 1 entries (N ≥ 1)")
        if mode not in MODES:
            raise ValueError(f"unknown HPIPM mode {mode!r} (choose from {', '.join(MODES)})")
        self.N = N
        i32 = np.int32
        self.nx, self.nu = np.asarray(nx, i32), np.asarray(nu, i32)
        self.nbu, self.ng = np.asarray(nbu, i32), np.asarray(ng, i32)
        zeros = np.zeros(N + 1, i32)
        self._keep: list[object] = []  # everything HPIPM holds a pointer to

        # dimensions
        self._dim = ctypes.create_string_buffer(lib.d_ocp_qp_dim_strsize())
        mem, addr = _aligned(lib.d_ocp_qp_dim_memsize(N))
        self._keep.append(mem)
        lib.d_ocp_qp_dim_create(N, self._dim, addr)
        dims = [self.nx, self.nu, zeros, self.nbu, self.ng, zeros]  # nx nu nbx nbu ng ns
        lib.d_ocp_qp_dim_set_all(*[d.ctypes.data for d in dims], self._dim)
        self._keep.append(dims)

        # QP and its stage data
        self._qp = ctypes.create_string_buffer(lib.d_ocp_qp_strsize())
        mem, addr = _aligned(lib.d_ocp_qp_memsize(self._dim))
        self._keep.append(mem)
        lib.d_ocp_qp_create(self._dim, self._qp, addr)
        nxk, nuk, nbk, ngk = (a.astype(np.int64) for a in (self.nx, self.nu, self.nbu, self.ng))
        nx1 = np.r_[nxk[1:], 0]
        sizes = {"A": nx1 * nxk, "B": nx1 * nuk, "b": nx1, "Q": nxk * nxk, "S": nuk * nxk, "R": nuk * nuk,
                 "q": nxk, "r": nuk, "lbu": nbk, "ubu": nbk, "C": ngk * nxk, "D": ngk * nuk, "lg": ngk, "ug": ngk}
        for f in ("A", "B", "b"):
            sizes[f] = sizes[f][:N]  # dynamics: stages 0..N-1
        self.fields: dict[str, np.ndarray] = {}
        ptrs: dict[str, np.ndarray] = {}
        for f in _MAT_FIELDS:
            self.fields[f], ptrs[f] = self._stage_arrays(sizes[f], np.float64)
        self.idxbu, ptrs["idxbu"] = self._stage_arrays(nbk, np.int32)
        for k in range(N + 1):
            idx = np.asarray(idxbu[k], dtype=np.int64)
            if idx.size != nbu[k] or (idx.size and (idx.min() < 0 or idx.max() >= nu[k])):
                raise ValueError(f"idxbu[{k}] must hold nbu[{k}] = {nbu[k]} input indices")
        off = 0
        for k in range(N + 1):
            self.idxbu[off:off + nbu[k]] = idxbu[k]
            off += nbu[k]
        null = np.zeros(N + 1, dtype=np.uint64)  # no state boxes, no soft constraints: arrays of NULL
        self._keep.append(null)
        np_ = null.ctypes.data
        self._set_args = (ptrs["A"], ptrs["B"], ptrs["b"], ptrs["Q"], ptrs["S"], ptrs["R"], ptrs["q"], ptrs["r"],
                          np_, np_, np_, ptrs["idxbu"], ptrs["lbu"], ptrs["ubu"], ptrs["C"], ptrs["D"],
                          ptrs["lg"], ptrs["ug"], np_, np_, np_, np_, 0, 0, np_, np_)  # idxs, idxs_rev: NULL
        # (this HPIPM copies idxs_rev[k][0 : nb+ng] whenever the outer pointer is not NULL)
        self._set_args = (*(ctypes.c_void_p(a.ctypes.data if isinstance(a, np.ndarray) else (a or None))
                            for a in self._set_args), ctypes.cast(self._qp, ctypes.c_void_p))
        self._keep.append(ptrs)

        # solution: primal into a caller-bound array (bind_primal), multipliers into own buffers
        self._sol = ctypes.create_string_buffer(lib.d_ocp_qp_sol_strsize())
        mem, addr = _aligned(lib.d_ocp_qp_sol_memsize(self._dim))
        self._keep.append(mem)
        lib.d_ocp_qp_sol_create(self._dim, self._sol, addr)
        self.pi, p_pi = self._stage_arrays(np.r_[nxk[1:], 0], np.float64)
        self.lam_lb, p_llb = self._stage_arrays(nbk, np.float64)
        self.lam_ub, p_lub = self._stage_arrays(nbk, np.float64)
        self.lam_lg, p_llg = self._stage_arrays(ngk, np.float64)
        self.lam_ug, p_lug = self._stage_arrays(ngk, np.float64)
        self._keep.append((p_pi, p_llb, p_lub, p_llg, p_lug))
        self._mult_ptrs = (p_pi, p_llb, p_lub, p_llg, p_lug)
        self.u, p_u = self._stage_arrays(nuk, np.float64)
        self.x, p_x = self._stage_arrays(nxk, np.float64)
        self._bind(p_u, p_x)

        # IPM arguments and workspace
        self._arg = ctypes.create_string_buffer(lib.d_ocp_qp_ipm_arg_strsize())
        mem, addr = _aligned(lib.d_ocp_qp_ipm_arg_memsize(self._dim))
        self._keep.append(mem)
        lib.d_ocp_qp_ipm_arg_create(self._dim, self._arg, addr)
        lib.d_ocp_qp_ipm_arg_set_default(MODES[mode], self._arg)
        self.set_options(iter_max=iter_max, tol=tol, mu0=mu0)
        self._ws = ctypes.create_string_buffer(lib.d_ocp_qp_ipm_ws_strsize())
        mem, addr = _aligned(lib.d_ocp_qp_ipm_ws_memsize(self._dim, self._arg))
        self._keep.append(mem)
        lib.d_ocp_qp_ipm_ws_create(self._dim, self._arg, self._ws, addr)
        self._status, self._iter = ctypes.c_int(-1), ctypes.c_int(0)
        self._p_status, self._p_iter = ctypes.byref(self._status), ctypes.byref(self._iter)

    # --- setup ---------------------------------------------------------------------------------------

    def _stage_arrays(self, sizes: np.ndarray, dtype: type) -> tuple[np.ndarray, np.ndarray]:
        """One flat array holding every stage's block and the array of the blocks' addresses."""
        sizes = np.asarray(sizes, dtype=np.int64)
        flat = np.zeros(int(sizes.sum()), dtype=dtype)
        offs = np.r_[0, np.cumsum(sizes)[:-1]]
        ptrs = (flat.ctypes.data + offs * flat.itemsize).astype(np.uint64)
        self._keep.append(flat)
        return flat, ptrs

    def _bind(self, p_u: np.ndarray, p_x: np.ndarray) -> None:
        self._keep.append((p_u, p_x))
        p_pi, p_llb, p_lub, p_llg, p_lug = self._mult_ptrs
        null = self._set_args[8].value
        self._get_args = (ctypes.cast(self._sol, ctypes.c_void_p),
                          *(ctypes.c_void_p(a.ctypes.data) for a in (p_u, p_x)),
                          ctypes.c_void_p(null), ctypes.c_void_p(null),
                          *(ctypes.c_void_p(a.ctypes.data) for a in (p_pi, p_llb, p_lub, p_llg, p_lug)),
                          ctypes.c_void_p(null), ctypes.c_void_p(null))

    def bind_primal(self, target: np.ndarray, u_offsets: Sequence[int], x_offsets: Sequence[int]) -> None:
        """Write the solution's ``u_k`` / ``x_k`` to ``target[u_offsets[k]:…]`` / ``target[x_offsets[k]:…]``
        (a float64 C-contiguous array that must outlive this object) instead of :attr:`u` / :attr:`x`."""
        if target.dtype != np.float64 or not target.flags.c_contiguous:
            raise ValueError("target must be a C-contiguous float64 array")
        n = target.size
        for k in range(self.N + 1):
            for off, cnt in ((u_offsets[k], self.nu[k]), (x_offsets[k], self.nx[k])):
                if cnt and not 0 <= off <= n - cnt:
                    raise ValueError(f"stage {k}: offset {off} (+{cnt}) outside the target array")
        base = target.ctypes.data
        p_u = (base + np.asarray(u_offsets, dtype=np.int64) * 8).astype(np.uint64)
        p_x = (base + np.asarray(x_offsets, dtype=np.int64) * 8).astype(np.uint64)
        self._keep.append(target)
        self._bind(p_u, p_x)

    def set_masks(self, field: str, stage: int, mask: np.ndarray) -> None:
        """Switch single bounds on (1) or off (0): ``field`` in ``lbu``, ``ubu``, ``lg``, ``ug``. Only the bounds
        of constraints that exist are masked; an off bound's value is ignored (keep it finite)."""
        fn = {"lbu": self._lib.d_ocp_qp_set_lbu_mask, "ubu": self._lib.d_ocp_qp_set_ubu_mask,
              "lg": self._lib.d_ocp_qp_set_lg_mask, "ug": self._lib.d_ocp_qp_set_ug_mask}[field]
        n = int((self.nbu if field in ("lbu", "ubu") else self.ng)[stage])
        m = np.ascontiguousarray(mask, dtype=np.float64)
        if m.size != n:
            raise ValueError(f"{field} mask of stage {stage} needs {n} entries, got {m.size}")
        if n:
            fn(stage, m.ctypes.data, self._qp)

    def set_options(self, iter_max: int | None = None, tol: float | None = None, mu0: float | None = None,
                    warm_start: int | None = None) -> None:
        lib, arg = self._lib, self._arg
        if iter_max is not None:
            lib.d_ocp_qp_ipm_arg_set_iter_max(ctypes.byref(ctypes.c_int(int(iter_max))), arg)
        if tol is not None:
            v = ctypes.byref(ctypes.c_double(float(tol)))
            for fn in (lib.d_ocp_qp_ipm_arg_set_tol_stat, lib.d_ocp_qp_ipm_arg_set_tol_eq,
                       lib.d_ocp_qp_ipm_arg_set_tol_ineq, lib.d_ocp_qp_ipm_arg_set_tol_comp):
                fn(v, arg)
        if mu0 is not None:
            lib.d_ocp_qp_ipm_arg_set_mu0(ctypes.byref(ctypes.c_double(float(mu0))), arg)
        if warm_start is not None:
            lib.d_ocp_qp_ipm_arg_set_warm_start(ctypes.byref(ctypes.c_int(int(warm_start))), arg)

    # --- solve ---------------------------------------------------------------------------------------

    def solve(self) -> tuple[int, int]:
        """Solve the QP held in :attr:`fields`; returns (HPIPM status, iterations). The primal solution is in
        the bound array (:meth:`bind_primal`) or :attr:`u` / :attr:`x`."""
        lib = self._lib
        lib.d_ocp_qp_set_all(*self._set_args)
        lib.d_ocp_qp_ipm_solve(self._set_args[-1], self._get_args[0], self._arg, self._ws)
        lib.d_ocp_qp_ipm_get_status(self._ws, self._p_status)
        lib.d_ocp_qp_ipm_get_iter(self._ws, self._p_iter)
        lib.d_ocp_qp_sol_get_all(*self._get_args)
        return self._status.value, self._iter.value


__all__ = ["MODES", "STATUS_NAMES", "HpipmOcpQP", "HpipmUnavailable", "library_path"]
