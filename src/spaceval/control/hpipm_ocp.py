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

**Hot start** (:meth:`HpipmOcpQP.hot_start`): the next solve starts from the previous solution's inequality
multipliers λ and slacks t (shifted by whole stages, as a receding-horizon warm start is) with the primal step at
zero, instead of HPIPM's cold initialisation (every slack pushed to ≥ 0.1 from its bound, λ = μ₀/t). Where
λ·t < ``mu`` the multiplier is raised to ``mu/t``, so the start lies near the central path at μ ≥ ``mu`` and the
interior point runs at least one iteration (HPIPM's ``speed_abs`` mode only tests the mean complementarity λ·t,
which at a previous solution is already below the tolerance). HPIPM's own ``warm_start = 3`` ("hot start": keep
the given point) does the rest; its ``warm_start = 2`` clips λ and t to ≥ 0.1, which is no better than a cold
start. The multipliers and slacks are read and written in HPIPM's solution memory through NumPy views
(:attr:`HpipmOcpQP.sol_lam`, :attr:`HpipmOcpQP.sol_t`, HPIPM's stage order ``[lb, lg, ub, ug]``).
:meth:`HpipmOcpQP.has_active` tells whether the last solution has an active inequality (λ > t): the NMPC
hot-starts only then, since with nothing active a cold start needs one iteration and costs less.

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
        "d_ocp_qp_ipm_arg_set_warm_start": (None, [vp, vp]), "d_ocp_qp_ipm_arg_set_comp_res_exit": (None, [vp, vp]),
        "d_ocp_qp_ipm_get_max_res_stat": (None, [vp, vp]), "d_ocp_qp_ipm_get_max_res_eq": (None, [vp, vp]),
        "d_ocp_qp_ipm_get_max_res_ineq": (None, [vp, vp]), "d_ocp_qp_ipm_get_max_res_comp": (None, [vp, vp]),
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
                 tol: float = 1e-8, mu0: float | None = None, exit_residuals: bool = False,
                 cold_mode: str | None = None, hot_iter_max: int | None = None) -> None:
        lib = _library()
        self._lib = lib
        N = len(nx) - 1
        if N < 1 or not (len(nu) == len(nbu) == len(ng) == len(idxbu) == N + 1):
            raise ValueError("nx, nu, nbu, ng and idxbu need N + 1 entries (N ≥ 1)")
        for m in (mode, cold_mode):
            if m is not None and m not in MODES:
                raise ValueError(f"unknown HPIPM mode {m!r} (choose from {', '.join(MODES)})")
        self.N = N
        self._init_args = ([list(map(int, a)) for a in (nx, nu, nbu, ng)], [list(map(int, i)) for i in idxbu])
        self._masks: dict[tuple[str, int], np.ndarray] = {}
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
        # the four bound vectors live in one array [lbu, lg, ubu, ug] (each over all stages), so the slacks at
        # Δ = 0 of every inequality are one gather from it (hot start)
        nbs, ngs = int(nbk.sum()), int(ngk.sum())
        self._bounds = np.zeros(2 * (nbs + ngs))
        self._keep.append(self._bounds)
        bound_at = {"lbu": 0, "lg": nbs, "ubu": nbs + ngs, "ug": 2 * nbs + ngs}
        for f in _MAT_FIELDS:
            flat = None
            if f in bound_at:
                n = nbs if f in ("lbu", "ubu") else ngs
                flat = self._bounds[bound_at[f]:bound_at[f] + n]
            self.fields[f], ptrs[f] = self._stage_arrays(sizes[f], np.float64, flat)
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
        self._ux_perm: np.ndarray | None = None  # see bind_primal
        self._ux_dst: np.ndarray | None = None

        # IPM arguments and workspace: one pair for cold starts (``cold_mode``), one for hot starts (``mode``,
        # ``warm_start = 3``, at most ``hot_iter_max`` iterations); the same pair when both are alike
        self.exit_residuals = bool(exit_residuals)
        self.hot_iter_max = None if hot_iter_max is None else int(hot_iter_max)
        self._modes = (mode, mode if cold_mode is None else cold_mode)
        self._options: dict[str, float | None] = {"iter_max": iter_max, "tol": tol, "mu0": mu0}
        self._make_workspaces()
        self._status, self._iter = ctypes.c_int(-1), ctypes.c_int(0)
        self._p_status, self._p_iter = ctypes.byref(self._status), ctypes.byref(self._iter)

        # hot start: views of HPIPM's solution vectors (each one contiguous block over the stages)
        nct = 2 * nbk + 2 * ngk
        self._nc_stage = nct
        self.sol_ux = self._sol_view(1, int((nxk + nuk).sum()))
        self.sol_pi = self._sol_view(2, int(nxk[1:].sum()))
        self.sol_lam = self._sol_view(3, int(nct.sum()))
        self.sol_t = self._sol_view(4, int(nct.sum()))
        #: per inequality in HPIPM's order (λ, t): switched on (True) or masked (:meth:`set_masks`)
        self.constraint_on = np.ones(int(nct.sum()), dtype=bool)
        self._c_off = np.r_[0, np.cumsum(nct)[:-1]].astype(np.int64)
        self._pi_off = np.r_[0, np.cumsum(nxk[1:])].astype(np.int64)
        self._gather: dict[int, tuple[np.ndarray, np.ndarray] | None] = {}
        # slack of every inequality at Δ = 0 (the primal hot start) = t_perm-gather of [−lbu, −lg, ubu, ug]
        ob, og = np.r_[0, np.cumsum(nbk)[:-1]], np.r_[0, np.cumsum(ngk)[:-1]]
        perm = []
        for k in range(N + 1):
            perm += [ob[k] + np.arange(nbk[k]), nbs + og[k] + np.arange(ngk[k]),
                     nbs + ngs + ob[k] + np.arange(nbk[k]), 2 * nbs + ngs + og[k] + np.arange(ngk[k])]
        self._t_perm = np.concatenate(perm).astype(np.intp)
        self._t_sign = np.r_[-np.ones(nbs + ngs), np.ones(nbs + ngs)]
        nc = int(nct.sum())
        self._work = np.empty(nc)  # scratch of the hot start
        self._mask = np.empty(nc, dtype=bool)
        self._mask2 = np.empty(nc, dtype=bool)
        self._update_on()
        self._hot_next = False
        self.solution_valid = False  # the solution memory holds a successful solve (hot start possible)

    # --- setup ---------------------------------------------------------------------------------------

    def _sol_view(self, member: int, n: int) -> np.ndarray:
        """NumPy view of ``d_ocp_qp_sol.<member>[0].pa`` (member 1 ux, 2 pi, 3 lam, 4 t) over ``n`` doubles: HPIPM
        creates each of them as one contiguous block over all stages (its ``d_ocp_qp_sol_create``)."""
        base = ctypes.cast(self._sol, ctypes.c_void_p).value
        vec = ctypes.c_void_p.from_address(base + member * ctypes.sizeof(ctypes.c_void_p)).value
        # struct blasfeo_dvec {double *mem; double *pa; int m; ...} (panel-major, high-performance build)
        pa = ctypes.c_void_p.from_address(vec + ctypes.sizeof(ctypes.c_void_p)).value
        if n == 0:
            return np.zeros(0)
        return np.ctypeslib.as_array((ctypes.c_double * n).from_address(pa))

    def _stage_arrays(self, sizes: np.ndarray, dtype: type, flat: np.ndarray | None = None
                      ) -> tuple[np.ndarray, np.ndarray]:
        """One flat array holding every stage's block (``flat`` if given: a contiguous view of the right size)
        and the array of the blocks' addresses."""
        sizes = np.asarray(sizes, dtype=np.int64)
        if flat is None:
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
        # if the stages fill one contiguous range of the target, a solve copies the primal solution out of HPIPM's
        # memory with one gather (instead of d_ocp_qp_sol_get_all, which also unpacks every multiplier)
        src, dst, o = [], [], 0
        for k in range(self.N + 1):
            nu, nx = int(self.nu[k]), int(self.nx[k])
            src += [np.arange(o, o + nu), np.arange(o + nu, o + nu + nx)]
            dst += [u_offsets[k] + np.arange(nu), x_offsets[k] + np.arange(nx)]
            o += nu + nx
        src, dst = np.concatenate(src).astype(np.intp), np.concatenate(dst).astype(np.intp)
        order = np.argsort(dst)
        lo = int(dst.min()) if dst.size else 0
        if dst.size and np.array_equal(dst[order], np.arange(lo, lo + dst.size)):
            self._ux_perm, self._ux_dst = src[order], target[lo:lo + dst.size]
        else:
            self._ux_perm = self._ux_dst = None

    def read_multipliers(self) -> None:
        """Copy the last solution's multipliers into :attr:`pi`, :attr:`lam_lb`, :attr:`lam_ub`, :attr:`lam_lg`,
        :attr:`lam_ug` (and the primal into its arrays): a solve leaves them alone when :meth:`bind_primal` gave
        a contiguous target (the hot start reads HPIPM's memory directly, :attr:`sol_lam`, :attr:`sol_t`)."""
        self._lib.d_ocp_qp_sol_get_all(*self._get_args)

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
            nb, ng = int(self.nbu[stage]), int(self.ng[stage])
            start = int(self._c_off[stage]) + {"lbu": 0, "lg": nb, "ubu": nb + ng, "ug": 2 * nb + ng}[field]
            self.constraint_on[start:start + n] = m != 0.0
            self._masks[(field, stage)] = m.copy()
            self._update_on()

    def _update_on(self) -> None:
        """Index arrays of the switched-on inequalities (HPIPM's order) and where their slacks at Δ = 0 come from."""
        on = np.flatnonzero(self.constraint_on)
        self._all_on = on.size == self.constraint_on.size
        self._on_idx = on.astype(np.intp)
        self._t0_src = self._t_perm[on]  # index into the bound array [lbu, lg, ubu, ug]
        self._t0_sign = self._t_sign[self._t_perm][on]
        self._t0 = np.empty(on.size)
        self._lam_on, self._t_on = np.empty(on.size), np.empty(on.size)
        self._last_active = -1  # a switched-on pair found active by has_active (tested first next time)

    def _make_workspaces(self) -> None:
        """(Re-)create the IPM argument sets and workspaces in new, zeroed memory, with the options and the
        warm-start flags: one pair for cold starts (``cold_mode``), one for hot starts (``mode``, ``warm_start =
        3``, at most ``hot_iter_max`` iterations); the same pair when both are alike."""
        mode, cold = self._modes
        self._ws_keep: list[object] = []  # the memory of the current argument sets and workspaces
        self._arg_hot, self._ws_hot = self._ipm_pair(mode)
        if cold == mode and self.hot_iter_max is None:
            self._arg_cold, self._ws_cold = self._arg_hot, self._ws_hot
        else:
            self._arg_cold, self._ws_cold = self._ipm_pair(cold)
        self._arg, self._ws = self._arg_cold, self._ws_cold  # the pair of the last solve
        self.set_options(**self._options)
        # warm_start of each argument set: the hot one keeps 3, the cold one 0; a shared set switches per solve
        self._shared = self._arg_hot is self._arg_cold
        self._shared_warm = 0
        if not self._shared:
            self._lib.d_ocp_qp_ipm_arg_set_warm_start(ctypes.byref(ctypes.c_int(3)), self._arg_hot)

    def _ipm_pair(self, mode: str) -> tuple[ctypes.Array, ctypes.Array]:
        """HPIPM IPM arguments (defaults of ``mode``) and the workspace sized for them."""
        lib = self._lib
        arg = ctypes.create_string_buffer(lib.d_ocp_qp_ipm_arg_strsize())
        mem, addr = _aligned(lib.d_ocp_qp_ipm_arg_memsize(self._dim))
        self._ws_keep.append(mem)
        lib.d_ocp_qp_ipm_arg_create(self._dim, arg, addr)
        lib.d_ocp_qp_ipm_arg_set_default(MODES[mode], arg)
        if self.exit_residuals:  # residuals (and the equality multipliers) computed on exit in every mode
            lib.d_ocp_qp_ipm_arg_set_comp_res_exit(ctypes.byref(ctypes.c_int(1)), arg)
        ws = ctypes.create_string_buffer(lib.d_ocp_qp_ipm_ws_strsize())
        mem, addr = _aligned(lib.d_ocp_qp_ipm_ws_memsize(self._dim, arg))
        self._ws_keep.append(mem)
        lib.d_ocp_qp_ipm_ws_create(self._dim, arg, ws, addr)
        return arg, ws

    def set_options(self, iter_max: int | None = None, tol: float | None = None, mu0: float | None = None) -> None:
        """IPM iteration limit (hot starts: at most ``hot_iter_max``), the four residual tolerances and the initial
        barrier parameter (cold starts), for both argument sets."""
        lib = self._lib
        for k, v in (("iter_max", iter_max), ("tol", tol), ("mu0", mu0)):
            if v is not None:
                self._options[k] = v
        pairs = [self._arg_cold] + ([self._arg_hot] if self._arg_hot is not self._arg_cold else [])
        for arg in pairs:
            if iter_max is not None:
                n = int(iter_max)
                if arg is self._arg_hot and self.hot_iter_max is not None:
                    n = min(n, self.hot_iter_max)
                lib.d_ocp_qp_ipm_arg_set_iter_max(ctypes.byref(ctypes.c_int(n)), arg)
            if tol is not None:
                v = ctypes.byref(ctypes.c_double(float(tol)))
                for fn in (lib.d_ocp_qp_ipm_arg_set_tol_stat, lib.d_ocp_qp_ipm_arg_set_tol_eq,
                           lib.d_ocp_qp_ipm_arg_set_tol_ineq, lib.d_ocp_qp_ipm_arg_set_tol_comp):
                    fn(v, arg)
            if mu0 is not None:
                lib.d_ocp_qp_ipm_arg_set_mu0(ctypes.byref(ctypes.c_double(float(mu0))), arg)

    def clone(self, mode: str = "speed_abs", iter_max: int = 100, tol: float = 1e-8,
              mu0: float | None = None) -> HpipmOcpQP:
        """A new QP with the same dimensions, boxes and masks, a copy of the stage data and its own options (e.g.
        a tight-tolerance solve that re-checks this one): one IPM mode for every solve (no separate cold mode, no
        hot-start iteration limit) and residuals computed on exit."""
        (nx, nu, nbu, ng), idxbu = self._init_args
        other = HpipmOcpQP(nx, nu, nbu, ng, idxbu, mode=mode, iter_max=iter_max, tol=tol, mu0=mu0,
                           exit_residuals=True)
        for (field, stage), m in self._masks.items():
            other.set_masks(field, stage, m)
        for name, arr in self.fields.items():
            other.fields[name][:] = arr
        return other

    def _stage_gather(self, shift: int) -> tuple[np.ndarray, np.ndarray] | None:
        """Index arrays that move stage ``j + shift`` (the last stage with inequalities repeated) to stage j in
        HPIPM's λ / t and π vectors; None if stages of different sizes would be mixed."""
        if shift in self._gather:
            return self._gather[shift]
        N, nct, nx = self.N, self._nc_stage, self.nx
        c_src, p_src = [], []
        for j in range(N + 1):
            src = min(j + shift, N) if j == N else min(j + shift, N - 1)
            if nct[src] != nct[j]:
                self._gather[shift] = None
                return None
            c_src.append(self._c_off[src] + np.arange(nct[j]))
            if j < N:
                sp = min(j + shift, N - 1)
                if nx[sp + 1] != nx[j + 1]:
                    self._gather[shift] = None
                    return None
                p_src.append(self._pi_off[sp] + np.arange(nx[j + 1]))
        out = (np.concatenate(c_src).astype(np.intp), np.concatenate(p_src).astype(np.intp))
        self._gather[shift] = out
        return out

    def slacks_at_zero(self) -> np.ndarray:
        """Each inequality's slack at Δ = 0 for the QP in :attr:`fields`, in HPIPM's order (negative: violated)."""
        return self._bounds[self._t_perm] * self._t_sign[self._t_perm]

    def residuals(self) -> tuple[float, float, float, float]:
        """HPIPM's max-norm residuals of the last solve (stationarity, equality, inequality, complementarity);
        needs ``exit_residuals=True`` (else HPIPM's ``speed_abs`` mode leaves them unset)."""
        out = []
        for fn in (self._lib.d_ocp_qp_ipm_get_max_res_stat, self._lib.d_ocp_qp_ipm_get_max_res_eq,
                   self._lib.d_ocp_qp_ipm_get_max_res_ineq, self._lib.d_ocp_qp_ipm_get_max_res_comp):
            v = ctypes.c_double(np.nan)
            fn(self._ws, ctypes.byref(v))
            out.append(v.value)
        return out[0], out[1], out[2], out[3]

    def has_active(self, ratio: float = 1.0) -> bool:
        """Whether a switched-on inequality of the last solution is active: its multiplier λ > ``ratio`` · its
        slack t (at an interior-point solution an active pair has λ ≫ t, an inactive one λ ≪ t). The pair found
        active last time is tested first (in the mission's QPs the same slack bound stays active): two scalar reads
        instead of a pass over all pairs."""
        i = self._last_active
        if i >= 0 and self.sol_lam[i] > ratio * self.sol_t[i]:
            return True
        if self._all_on:
            lam, t = self.sol_lam, self.sol_t
        else:
            lam, t = self._lam_on, self._t_on
            self.sol_lam.take(self._on_idx, out=lam)
            self.sol_t.take(self._on_idx, out=t)
        n = lam.size
        if not n:
            return False
        if ratio != 1.0:
            t = np.multiply(t, ratio, out=self._work[:n])
        m = np.greater(lam, t, out=self._mask[:n])
        if np.count_nonzero(m) == 0:
            self._last_active = -1
            return False
        j = int(np.argmax(m))
        self._last_active = j if self._all_on else int(self._on_idx[j])
        return True

    def hot_start(self, shift: int = 0, mu: float = 1e-3, slacks: str = "current") -> bool:
        """Start the next :meth:`solve` from the last successful solution (module docstring): multipliers and
        slacks shifted by ``shift`` stages, λ raised to ``mu/t`` where λ·t < ``mu``, primal step zero. Returns
        False (and the next solve starts cold) if there is no valid solution or the shift mixes stages of
        different sizes."""
        self._hot_next = False
        if not self.solution_valid or shift < 0:
            return False
        lam, t, work = self.sol_lam, self.sol_t, self._work
        if shift:
            g = self._stage_gather(int(shift))
            if g is None:
                return False
            lam.take(g[0], out=lam)  # (take buffers an output that overlaps its input)
            t.take(g[0], out=t)
            self.sol_pi.take(g[1], out=self.sol_pi)
        on = self.constraint_on
        if slacks == "current":  # the slacks of the new QP at the primal start, where it is feasible
            t0 = self._t0
            self._bounds.take(self._t0_src, out=t0)
            t0 *= self._t0_sign
            if self._all_on:
                t[:] = t0
            else:
                t[self._on_idx] = t0
        np.maximum(t, 1e-12, out=t)
        np.maximum(lam, 1e-12, out=lam)
        # pairs with λ·t < mu are moved to λ·t = mu: a strongly active one (λ > t) keeps λ and gets t = mu/λ, the
        # others keep t and get λ = mu/t; max(t, mu/λ) (max(λ, mu/t)) is exactly that, and no change where λ·t ≥ mu
        m, m2 = self._mask, self._mask2
        np.greater(lam, t, out=m)
        np.logical_not(m, out=m2)
        if not self._all_on:
            m &= on
            m2 &= on
        np.divide(mu, lam, out=work)
        np.maximum(work, t, out=work)
        np.copyto(t, work, where=m)
        np.divide(mu, t, out=work)
        np.maximum(work, lam, out=work)
        np.copyto(lam, work, where=m2)
        self.sol_ux[:] = 0.0
        self._hot_next = True
        return True

    # --- solve ---------------------------------------------------------------------------------------

    def solve(self) -> tuple[int, int]:
        """Solve the QP held in :attr:`fields`; returns (HPIPM status, iterations). The primal solution is in
        the bound array (:meth:`bind_primal`) or :attr:`u` / :attr:`x`. Starts cold unless :meth:`hot_start`
        was called since the last solve."""
        lib = self._lib
        hot = self._hot_next
        self._arg, self._ws = (self._arg_hot, self._ws_hot) if hot else (self._arg_cold, self._ws_cold)
        if self._shared and self._shared_warm != (3 if hot else 0):  # one argument set for both: switch its flag
            self._shared_warm = 3 if hot else 0
            lib.d_ocp_qp_ipm_arg_set_warm_start(ctypes.byref(ctypes.c_int(self._shared_warm)), self._arg)
        self._hot_next = False
        lib.d_ocp_qp_set_all(*self._set_args)
        lib.d_ocp_qp_ipm_solve(self._set_args[-1], self._get_args[0], self._arg, self._ws)
        lib.d_ocp_qp_ipm_get_status(self._ws, self._p_status)
        lib.d_ocp_qp_ipm_get_iter(self._ws, self._p_iter)
        if self._ux_perm is not None:
            self.sol_ux.take(self._ux_perm, out=self._ux_dst)
        else:
            lib.d_ocp_qp_sol_get_all(*self._get_args)
        status = self._status.value
        self.solution_valid = status == 0
        if status == 3:  # NAN_SOL
            self.clear_solution()
        return status, self._iter.value

    def clear_solution(self) -> None:
        """Forget the last solution and every value HPIPM kept from it: the solution memory zeroed, the IPM
        workspaces made anew (the state of a new object); the next solve starts cold. Called after a NAN_SOL
        solve: HPIPM's cold start does not re-initialise everything in its workspace, so a NaN left there by a
        diverged QP made every later solve of the object NAN_SOL, cold or hot (measured: a campaign worker's
        underwater NMPC stayed broken for all its later runs)."""
        for a in (self.sol_lam, self.sol_t, self.sol_ux, self.sol_pi):
            a[:] = 0.0
        self._make_workspaces()
        self.solution_valid = False
        self._hot_next = False
        self._last_active = -1


__all__ = ["MODES", "STATUS_NAMES", "HpipmOcpQP", "HpipmUnavailable", "library_path"]
