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

from numba import njit

import maglab._numba_cache  # noqa: F401  (before @njit(cache=True): the cache folder)
from maglab.control.qp_solvers import _solution_kernel

__all__ = ["mpc_prepare", "mpc_finish"]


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
    (polished, :func:`~maglab.control.qp_solvers._solution_kernel`); the first move, else the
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
