"""The compiled step of :class:`maglab.control.mpc.MpcController` on DAQP: the per-sample
arithmetic around the solve in two numba kernels over preallocated arrays.

:meth:`MpcController.step <maglab.control.mpc.MpcController.step>` evaluates, per sample,
the disturbance filter, the steady-state target, the QP's vectors ``q = q0 + Gq v``,
``l = l0 + G v``, ``u = u0 + G v`` (module docstring of :mod:`maglab.control.mpc`), DAQP's
bounds cut from them, the solve, the slacks and polish of the result, the fallback law and
the clip. With numpy that is some thirty small array operations, each an allocation and a
few microseconds of interpreter work (about 100 us a sample on the rig's design, N = 100,
Nc = 10, measured in ``benchmarks/bench_rig.py``'s tight loop, where the QP solve itself
takes 2-3 us); here :func:`mpc_prepare` writes DAQP's ``f``, ``bl``, ``bu`` (only the rows
DAQP takes, :meth:`~maglab.control.qp_solvers.DaqpBackend.bound_rows`) into the arrays DAQP
keeps pointers to, and :func:`mpc_finish` turns DAQP's result into the command, the same
equations in the same order as the numpy path (``tests/test_mpc_step.py`` compares the two).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

import maglab._numba_cache  # noqa: F401  (before @njit(cache=True): the cache folder)

__all__ = ["mpc_prepare", "mpc_finish", "PACKED", "pack", "mpc_prepare_packed",
           "mpc_finish_packed"]

#: The arrays of the packed kernels (:func:`pack`), in the order of their slots in ``ws``:
#: the design's matrices and vectors (read) and the step's own vectors (written).
PACKED = ("x_op", "A", "B", "Mr", "Md", "xs_us", "Wx_l", "Wd_l", "wr_l", "l0_l", "Wx_u",
          "Wd_u", "wr_u", "u0_u", "Wqx", "Wqd", "wqr", "q0", "f", "bl", "bu", "dx", "H", "As",
          "c_lin", "c_quad", "w", "Su", "s_scale", "K", "u_op", "u_min", "u_max", "u_raw",
          "u", "du_prev", "dx_prev", "out")
(_X_OP, _A, _B, _MR, _MD, _XS_US, _WX_L, _WD_L, _WR_L, _L0_L, _WX_U, _WD_U, _WR_U, _U0_U,
 _WQX, _WQD, _WQR, _Q0, _F, _BL, _BU, _DX, _H, _AS, _C_LIN, _C_QUAD, _W, _SU, _S_SCALE, _K,
 _U_OP, _U_MIN, _U_MAX, _U_RAW, _U, _DU_PREV, _DX_PREV, _OUT) = range(len(PACKED))


def pack(arrays: dict) -> tuple[np.ndarray, np.ndarray, dict]:
    """``arrays`` (every name of :data:`PACKED`, float, 1-D or 2-D) copied into one float64
    buffer ``ws``; ``iw`` (int64) holds each slot's start, end, rows and columns (0 for a
    vector). Returns ``(ws, iw, views)``, ``views`` the name -> view of ``ws``. Two buffers
    instead of forty arrays: a call touches two Python objects, which is what a sample pays
    for when it starts with cold caches (the loop's core runs the rig, the kernel's network
    path and a sleep between two samples)."""
    flat = [np.ascontiguousarray(arrays[name], dtype=np.float64) for name in PACKED]
    iw = np.zeros(4 * len(flat), dtype=np.int64)
    at = 0
    for i, a in enumerate(flat):
        iw[4 * i:4 * i + 4] = (at, at + a.size, a.shape[0] if a.ndim else 1,
                               a.shape[1] if a.ndim == 2 else 0)
        at += a.size
    ws = np.empty(at)
    views = {}
    for i, (name, a) in enumerate(zip(PACKED, flat, strict=True)):
        v = ws[iw[4 * i]:iw[4 * i + 1]]
        v[:] = a.ravel()
        views[name] = v.reshape(a.shape) if a.ndim == 2 else v
    return ws, iw, views


@njit(inline="always")
def _v(ws, iw, i):  # pragma: no cover (numba)
    return ws[iw[4 * i]:iw[4 * i + 1]]


@njit(inline="always")
def _m(ws, iw, i):  # pragma: no cover (numba)
    return ws[iw[4 * i]:iw[4 * i + 1]].reshape((iw[4 * i + 2], iw[4 * i + 3]))


@njit(cache=True, nogil=True)
def mpc_prepare_packed(x, r, d, dx_prev, du_prev, has_prev, gain, update_q, ws,
                       iw):  # pragma: no cover (numba)
    """:func:`mpc_prepare` on :func:`pack`'s buffers (the state ``d``, ``dx_prev``,
    ``du_prev`` the controller's own)."""
    return mpc_prepare(x, r, _v(ws, iw, _X_OP), d, _v(ws, iw, _DX), dx_prev, du_prev,
                       has_prev, gain, _m(ws, iw, _A), _m(ws, iw, _B), _v(ws, iw, _MR),
                       _m(ws, iw, _MD), _v(ws, iw, _XS_US), _m(ws, iw, _WX_L),
                       _m(ws, iw, _WD_L), _v(ws, iw, _WR_L), _v(ws, iw, _L0_L),
                       _m(ws, iw, _WX_U), _m(ws, iw, _WD_U), _v(ws, iw, _WR_U),
                       _v(ws, iw, _U0_U), update_q, _m(ws, iw, _WQX), _m(ws, iw, _WQD),
                       _v(ws, iw, _WQR), _v(ws, iw, _Q0), _v(ws, iw, _F), _v(ws, iw, _BL),
                       _v(ws, iw, _BU))


@njit(cache=True, nogil=True)
def mpc_finish_packed(solved, x, lam, iu, s_lo, s_hi, ws, iw):  # pragma: no cover (numba)
    """:func:`mpc_finish` on :func:`pack`'s buffers (``du_prev``, ``dx_prev``, ``out`` and
    the command ``u`` in its slots)."""
    mpc_finish(solved, x, lam, _m(ws, iw, _H), _v(ws, iw, _F), _m(ws, iw, _AS),
               _v(ws, iw, _BL), _v(ws, iw, _BU), _v(ws, iw, _C_LIN), _v(ws, iw, _C_QUAD),
               _v(ws, iw, _W), iu, _v(ws, iw, _SU), s_lo, s_hi, _v(ws, iw, _S_SCALE),
               _v(ws, iw, _XS_US), _v(ws, iw, _DX), _m(ws, iw, _K), _v(ws, iw, _U_OP),
               _v(ws, iw, _U_MIN), _v(ws, iw, _U_MAX), _v(ws, iw, _U_RAW), _v(ws, iw, _U),
               _v(ws, iw, _DU_PREV), _v(ws, iw, _DX_PREV), _v(ws, iw, _OUT))

# The kernels call each other within this file only: numba's cache checks a function's own
# source file, not its callees' (maglab._numba_cache).


@njit(cache=True, nogil=True)
def mpc_prepare(x, r, x_op, d, dx, dx_prev, du_prev, has_prev, gain, A, B, Mr, Md, xs_us,
                Wx_l, Wd_l, wr_l, l0_l, Wx_u, Wd_u, wr_u, u0_u, update_q, Wqx, Wqd, wqr, q0,
                f, bl, bu):  # pragma: no cover (numba)
    """``dx = x - x_op``; the disturbance ``d`` (n,) filtered in place (``gain`` 0: none);
    the target ``xs_us = Mr r - Md d`` (n + m,); DAQP's cost ``f`` (when ``update_q``) and
    bounds ``bl``, ``bu``. Returns False (nothing else written) when ``dx`` or ``r`` is not
    finite."""
    n = x.size
    acc = r
    for i in range(n):
        dx[i] = x[i] - x_op[i]
        acc += dx[i]
    if not math.isfinite(acc):
        return False
    if has_prev and gain != 0.0:  # one-step prediction error -> constant state disturbance
        for i in range(n):
            e = dx[i]
            for j in range(n):
                e -= A[i, j] * dx_prev[j]
            for j in range(du_prev.size):
                e -= B[i, j] * du_prev[j]
            d[i] += gain * (e - d[i])
    for i in range(xs_us.size):
        acc = 0.0
        for j in range(n):
            acc += Md[i, j] * d[j]
        xs_us[i] = Mr[i] * r - acc
    for i in range(bl.size):
        lo = 0.0
        hi = 0.0
        for j in range(n):
            lo += Wx_l[i, j] * dx[j] + Wd_l[i, j] * d[j]
            hi += Wx_u[i, j] * dx[j] + Wd_u[i, j] * d[j]
        bl[i] = l0_l[i] + (lo + wr_l[i] * r)
        bu[i] = u0_u[i] + (hi + wr_u[i] * r)
    if update_q:
        for i in range(f.size):
            acc = 0.0
            for j in range(n):
                acc += Wqx[i, j] * dx[j] + Wqd[i, j] * d[j]
            f[i] = q0[i] + acc + wqr[i] * r
    return True


@njit(cache=True, nogil=True)
def mpc_finish(solved, x, lam, H, f, As, bl, bu, c_lin, c_quad, w, iu, Su, s_lo, s_hi,
               s_scale, xs_us, dx, K, u_op, u_min, u_max, u_raw, u, du_prev,
               dx_prev, out):  # pragma: no cover (numba)
    """DAQP's moves ``x`` and multipliers ``lam`` (when ``solved``) -> the QP's ``w``
    (polished, :func:`_solution_kernel`); the first move, else the
    LQ law ``K (x_s - dx)``; ``u_raw``, the clipped command ``u``, ``du_prev = u - u_op``,
    ``dx_prev = dx``. ``out`` (3,): the polish code, the largest slack [SI] and 1.0 when the
    QP's move was used (0.0: the fallback)."""
    n = dx.size
    m = u.size
    use_qp = solved
    code = 0
    if solved:
        code = _solution_kernel(H, f, As, bl, bu, c_lin, c_quad, x, lam, w)
        acc = 0.0
        for i in range(m):
            acc += w[iu + i] * Su[i]
        use_qp = math.isfinite(acc)
    for i in range(m):
        if use_qp:
            du = w[iu + i] * Su[i]
        else:
            du = 0.0
            for j in range(n):
                du += K[i, j] * (xs_us[j] - dx[j])
        v = u_op[i] + xs_us[n + i] + du
        u_raw[i] = v
        u[i] = min(max(v, u_min[i]), u_max[i])
        du_prev[i] = u[i] - u_op[i]
    for j in range(n):
        dx_prev[j] = dx[j]
    worst = 0.0
    if solved:
        for k in range(s_lo, s_hi):
            worst = max(worst, w[k] * s_scale[k - s_lo])
    out[0] = code
    out[1] = worst
    out[2] = 1.0 if use_qp else 0.0


@njit(cache=True)
def _solution_kernel(H, f, As, bl, bu, c_lin, c_quad, x, lam, w):  # pragma: no cover (numba)
    """DAQP's result ``x`` (moves) and multipliers ``lam`` to the QP's ``w = [U, s]``.

    The moves are polished (:func:`_polish_kernel`) unless no bound is in DAQP's working set
    and ``x`` lies inside the bounds; the slacks are ``s = max(0, lo - z, z - hi)`` of the
    soft rows ``z = As U``. Returns 1 when polished, 0 when there was nothing to polish, -1
    when the polish did not confirm the active set (``w`` then holds DAQP's own moves).
    """
    nu = H.shape[0]
    ns = As.shape[0]
    inside = True
    for i in range(nu):
        if lam[i] != 0.0 or x[i] < bl[i] or x[i] > bu[i]:
            inside = False
            break
    code = 0
    if not inside:
        code = 1 if _polish_kernel(H, f, As, bl, bu, c_lin, c_quad, x, lam, w) else -1
    if code != 1:
        for i in range(nu):
            w[i] = x[i]
    for j in range(ns):
        z = 0.0
        for i in range(nu):
            z += As[j, i] * w[i]
        w[nu + j] = max(0.0, bl[nu + j] - z, z - bu[nu + j])
    return code


@njit(cache=True)
def _polish_kernel(H, f, As, bl, bu, c_lin, c_quad, x, lam, U):  # pragma: no cover (numba)
    """The moves re-solved on DAQP's final active set into ``U[:nu]``, the active bounds set
    exactly; returns whether the result confirms the active set.

    Active set from DAQP's multipliers (nonzero = in the working set; negative = lower
    side): a bound ``i < nu`` fixes ``U_i`` at it (as does a move found outside its bounds);
    a soft row whose multiplier exceeds its linear weight is violated (its slack cost
    ``c_quad r^2 + c_lin r`` enters the cost with ``r`` the violation), one below holds the
    row at its bound (an equality). The reduced KKT system of that problem is solved
    directly; it is confirmed when the free moves lie inside their bounds and within 1e-6 of
    DAQP's (a wrong active set moves them by far more than DAQP's tolerance).
    """
    nu = H.shape[0]
    ns = As.shape[0]
    Heff = H.copy()
    feff = f.copy()
    fixed = np.zeros(nu, np.bool_)
    for i in range(nu):
        if lam[i] != 0.0 or x[i] < bl[i] or x[i] > bu[i]:
            fixed[i] = True
            U[i] = bl[i] if abs(x[i] - bl[i]) <= abs(x[i] - bu[i]) else bu[i]
    held = np.zeros(ns, np.int64)  # +-1 held at hi / lo
    for j in range(ns):
        lj = lam[nu + j]
        if lj == 0.0:
            continue
        upper = lj > 0.0
        if abs(lj) > c_lin[j]:  # violated: slack cost c_q (sg (a'U - b))^2 + c_l sg (a'U - b)
            b = bu[nu + j] if upper else bl[nu + j]
            sg = 1.0 if upper else -1.0
            for a in range(nu):
                feff[a] += As[j, a] * (-2.0 * c_quad[j] * b + c_lin[j] * sg)
                for c in range(nu):
                    Heff[a, c] += 2.0 * c_quad[j] * As[j, a] * As[j, c]
        else:
            held[j] = 1 if upper else -1
    nf = 0
    for i in range(nu):
        if not fixed[i]:
            nf += 1
    ne = 0
    for j in range(ns):
        if held[j] != 0:
            ne += 1
    free = np.empty(nf, np.int64)
    k = 0
    for i in range(nu):
        if not fixed[i]:
            free[k] = i
            k += 1
    dim = nf + ne
    if nf == 0:
        return True
    K = np.zeros((dim, dim))
    rhs = np.zeros(dim)
    for a in range(nf):
        ia = free[a]
        r = -feff[ia]
        for i in range(nu):
            if fixed[i]:
                r -= Heff[ia, i] * U[i]
        rhs[a] = r
        for c in range(nf):
            K[a, c] = Heff[ia, free[c]]
    e = nf
    for j in range(ns):
        if held[j] == 0:
            continue
        r = bu[nu + j] if held[j] > 0 else bl[nu + j]
        for i in range(nu):
            if fixed[i]:
                r -= As[j, i] * U[i]
        rhs[e] = r
        for a in range(nf):
            K[e, a] = As[j, free[a]]
            K[a, e] = As[j, free[a]]
        e += 1
    if np.linalg.matrix_rank(K) < dim:
        return False
    sol = np.linalg.solve(K, rhs)
    # confirm: finite, the free moves inside their bounds and near DAQP's iterate (a wrong
    # active set moves them by far more than its tolerance)
    for a in range(nf):
        i = free[a]
        v = sol[a]
        if not np.isfinite(v) or v < bl[i] or v > bu[i] or abs(v - x[i]) > 1e-6:
            return False
        U[i] = v
    return True
