"""The whole closed loop compiled with numba, for linear controllers and estimators.

Used by :func:`maglab.sim.simulate` when the plant has a compiled kernel and an output map that
selects states, the controller (and estimator) provide ``linear_form()``, and the sensors have
no nonlinear characteristic. Every random draw, the reference and the disturbances are
precomputed in Python in the same order as the Python loop, so both paths give the same run.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from maglab.sim.integrate import rk4_inplace

__all__ = ["output_selection", "run_loop"]


def output_selection(plant) -> np.ndarray | None:
    """Indices of the states that ``plant.h`` returns, or ``None`` if ``h`` is not a selection."""
    n, m = len(plant.states), len(plant.inputs)
    x = np.arange(1.0, n + 1.0) * 1.37
    y = plant.h(x, np.zeros(m))
    idx = []
    for v in y:
        hits = np.flatnonzero(np.isclose(x, v, rtol=0, atol=1e-12))
        if hits.size != 1:
            return None
        idx.append(int(hits[0]))
    C, D = plant.output_jacobians(x, np.zeros(m))
    sel = np.zeros_like(C)
    sel[np.arange(len(idx)), idx] = 1.0
    if not (np.allclose(C, sel) and np.allclose(D, 0)):
        return None
    return np.array(idx, dtype=np.int64)


@njit(cache=True, error_model="numpy")
def run_loop(kind, theta, x0, out_idx, noise, s_quant, s_low, s_high, meas_delay,
         has_est, xh0, Ae, Be, Le, ce,
         meas_src, meas_idx, Ac, Bc, Cc, Dc, w0, u0c, xc0, cu_min, cu_max,
         a_min, a_max, a_quant, ctrl_delay, u_init,
         ref, dv, du, Ts, substeps, ip, iv, lo, hi, stop_on_loss, loss_steps,
         T, X, Y, XH, U, R, ev_t, ev_code):
    n = x0.size
    p = out_idx.size
    m = u_init.size
    nw = w0.size
    nc = xc0.size
    steps = ref.size
    x = x0.copy()
    xh = xh0.copy()
    xc = xc0.copy()
    u_prev = u_init.copy()
    ybuf = np.zeros((meas_delay + 1, p))
    ucount = 0
    ubuf = np.zeros((ctrl_delay + 1, m))
    for j in range(ctrl_delay + 1):
        ubuf[j] = u_init
    y = np.zeros(p)
    w = np.zeros(nw)
    u = np.zeros(m)
    up = np.zeros(m)
    xn = np.zeros(n)
    xcn = np.zeros(nc)
    x_next = np.zeros(n)
    work = np.zeros((5, n))
    contact = 0
    since = 0
    n_ev = 0
    status = 0  # 0 ok, 1 diverged
    k_end = steps
    for k in range(steps):
        t = k * Ts
        for j in range(p):
            v = x[out_idx[j]] + noise[k, j]
            if s_quant[j] > 0:
                v = np.round(v / s_quant[j]) * s_quant[j]
            if v < s_low[j]:
                v = s_low[j]
            if v > s_high[j]:
                v = s_high[j]
            y[j] = v
        # measurement delay: the reading of sample max(k - delay, 0)
        ybuf[k % (meas_delay + 1)] = y
        yk = ybuf[(k - meas_delay) % (meas_delay + 1)] if k >= meas_delay else ybuf[0]
        if has_est:
            for i in range(n):
                acc = ce[i]
                for j in range(n):
                    acc += Ae[i, j] * xh[j]
                for j in range(m):
                    acc += Be[i, j] * u_prev[j]
                for j in range(p):
                    acc += Le[i, j] * yk[j]
                xn[i] = acc
            xh[:] = xn
            XH[k] = xh
        # controller input: selected entries of the true state (0), the estimate (1) or the
        # measurements (2), then the reference
        for i in range(nw - 1):
            if meas_src == 0:
                w[i] = x[meas_idx[i]] - w0[i]
            elif meas_src == 1:
                w[i] = xh[meas_idx[i]] - w0[i]
            else:
                w[i] = yk[meas_idx[i]] - w0[i]
        w[nw - 1] = ref[k] - w0[nw - 1]
        for i in range(m):
            acc = u0c[i]
            for j in range(nc):
                acc += Cc[i, j] * xc[j]
            for j in range(nw):
                acc += Dc[i, j] * w[j]
            acc = min(max(acc, cu_min[i]), cu_max[i])
            if a_quant > 0:
                acc = np.round(acc / a_quant) * a_quant
            u[i] = min(max(acc, a_min[i]), a_max[i])
        for i in range(nc):
            acc = 0.0
            for j in range(nc):
                acc += Ac[i, j] * xc[j]
            for j in range(nw):
                acc += Bc[i, j] * w[j]
            xcn[i] = acc
        xc[:] = xcn
        ubuf[ucount % (ctrl_delay + 1)] = u
        ucount += 1
        ua = ubuf[ucount % (ctrl_delay + 1)] if ctrl_delay > 0 else u
        T[k] = t
        X[k] = x
        Y[k] = y
        U[k] = ua
        R[k] = ref[k]
        for i in range(m):
            up[i] = ua[i] + du[k, i]
        x_next[:] = x
        c = rk4_inplace(kind, theta, x_next, up, dv[k], Ts, substeps, ip, iv, lo, hi, work)
        u_prev[:] = ua
        finite = True
        for i in range(n):
            if not np.isfinite(x_next[i]):
                finite = False
        if not finite:
            if n_ev < ev_t.size:
                ev_t[n_ev] = t + Ts
                ev_code[n_ev] = 9
                n_ev += 1
            status = 1
            k_end = k + 1
            break
        if c != contact:
            if contact != 0 and n_ev < ev_t.size:
                ev_t[n_ev] = t + Ts
                ev_code[n_ev] = 2 * contact  # -2 release coil, +2 release floor
                n_ev += 1
            if c != 0:
                if n_ev < ev_t.size:
                    ev_t[n_ev] = t + Ts
                    ev_code[n_ev] = c  # -1 contact coil, +1 contact floor
                    n_ev += 1
                since = k + 1
            contact = c
        x[:] = x_next
        if contact != 0 and stop_on_loss and (k + 1 - since) >= loss_steps:
            k_end = k + 1
            break
    return k_end, status, contact, n_ev

