"""The whole closed loop compiled with numba, for linear controllers and estimators.

Used by :func:`maglab.sim.simulate` (one run) and :func:`maglab.sim.simulate_batch` (chunks of
runs) when the plant has a compiled kernel and an output map that selects states, the
controller (and estimator) provide ``linear_form()``, and the sensors have no nonlinear
characteristic. The random draws, the reference and the disturbances are precomputed in
Python in the same order as the Python loop, so every path gives the same run.

:func:`run_lanes` advances ``L`` independent runs ("lanes") in lock step, sample by sample:
the sensors, estimator and controller of each lane, then each RK4 stage over all the lanes in
turn, so that the lanes' right-hand sides (exp/atan latency chains within one run) overlap in
the CPU's pipelines. A single run is one lane. A lane that stops (divergence, loss of
levitation) drops out of the lock step.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from maglab.plants.compiled import rhs_inline as rhs

__all__ = ["output_selection", "run_lanes", "EVENT_CODES"]

#: ``ev_code`` values of :func:`run_lanes` and their event names.
EVENT_CODES = {-1: "contact-coil", 1: "contact-floor", -2: "release-coil", 2: "release-floor",
               9: "diverged"}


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


@njit(inline="always", error_model="numpy")
def _polyval(x, c):
    """``sum c[i] x^i`` by Horner's rule in numpy's ``polynomial.polyval`` order."""
    acc = c[c.size - 1] + x * 0.0
    for i in range(2, c.size + 1):
        acc = c[c.size - i] + acc * x
    return acc


@njit(cache=True, error_model="numpy")
def _inverse_characteristic(v, q, coef, dcoef, unit, xmin, xmax, grid, table):
    """Position [m] of sensor voltage ``v`` (output ``q``): table interpolation and two
    Newton steps on the polynomial, as ``PolynomialPositionSensor.position``."""
    x = np.interp(v, table[q], grid[q])
    for _ in range(2):
        s = x / unit[q]
        slope = _polyval(s, dcoef[q]) / unit[q]
        x = min(max(x - (_polyval(s, coef[q]) - v) / slope, xmin[q]), xmax[q])
    return x


@njit(cache=True, nogil=True, error_model="numpy")
def run_lanes(kind, thetas, x0s, out_idx, noise, stds, s_quant, s_low, s_high, s_char, s_coef,
              s_dcoef, s_unit, s_xmin, s_xmax, s_grid, s_table, meas_delay,
              has_est, xh0s, Ae, Be, Le, ce, meas_src, meas_idx, Ac, Bc, Cc, Dc, w0, u0c, xc0,
              Bs, Fc, windup, cu_min, cu_max, a_min, a_max, a_quant, ctrl_delay, u_inits, ref, dv,
              du, Ts, substeps, ip, iv, lo, hi, stop_on_loss, loss_steps,
              P, U, X, Y, XH, ev_t, ev_code, k_end, status, contact, n_ev):
    """Run ``L = x0s.shape[0]`` closed loops of ``ref.size`` samples.

    Per lane ``l``: ``thetas[l]`` plant parameters, ``x0s[l]`` / ``xh0s[l]`` initial state and
    estimate ``(n,)``, ``u_inits[l]`` the input before the first sample ``(m,)``,
    ``noise[l]`` unit normal draws ``(steps, p)`` scaled by ``stds`` (or ``(L, 0, p)``: no
    noise). Shared: the sensors (``s_*``, ``(p,)``; ``s_char[q]``: output ``q`` is read through
    a polynomial position characteristic ``s_coef[q]`` with the inverse tables ``s_grid[q]``,
    ``s_table[q]``, see :func:`maglab.sim.engine.kernel_inputs`), the estimator form
    ``x+ = Ae x + Be u + Le y + ce``, the controller form
    (:class:`maglab.linear.forms.ControllerForm`: ``Ac``, ``Bc``, ``Cc``, ``Dc``, ``Bs``,
    ``Fc``, ``windup`` on ``w = [selected signals - w0[:-1], r - w0[-1]]``,
    ``u = u0c + Cc xc + Dc w`` clipped to ``cu_*``), the actuator (clip ``a_*``, quantum
    ``a_quant``), the delays, ``ref``/``dv``/``du`` per sample, RK4
    with ``substeps`` per sample ``Ts`` and contact at ``lo``/``hi`` on state ``ip``.

    Outputs per lane: ``P[l, k]`` position and ``U[l, k]`` applied input at every sample;
    ``X``, ``Y``, ``XH`` states, measurements and estimates when their second axis is
    ``steps`` (length 0: not recorded); ``ev_t``/``ev_code`` ``(L, E)`` events (codes in
    :data:`EVENT_CODES`), ``n_ev``; ``k_end`` samples run, ``status`` (0 ok, 1 diverged),
    ``contact`` at the end (-1 coil, 0 free, +1 floor).
    """
    L, n = x0s.shape
    p = out_idx.size
    m = u_inits.shape[1]
    nw = w0.size
    nc = xc0.size
    steps = ref.size
    E = ev_t.shape[1]
    noisy = noise.shape[1] > 0
    rec_x = X.shape[1] > 0
    rec_y = Y.shape[1] > 0
    rec_xh = XH.shape[1] > 0
    h = Ts / substeps
    xs = x0s.copy()
    xh = xh0s.copy()
    xc = np.empty((L, nc))
    u_prev = u_inits.copy()
    ybuf = np.zeros((L, meas_delay + 1, p))
    ubuf = np.empty((L, ctrl_delay + 1, m))
    since = np.zeros(L, dtype=np.int64)
    for j in range(L):
        xc[j] = xc0
        for q in range(ctrl_delay + 1):
            ubuf[j, q] = u_inits[j]
        k_end[j] = steps
        status[j] = 0
        contact[j] = 0
        n_ev[j] = 0
    act = np.arange(L)  # the lanes still running, act[:n_act]
    n_act = L
    y = np.zeros(p)
    w = np.zeros(nw)
    u = np.zeros(m)
    v_raw = np.zeros(m)
    u_sat = np.zeros(m)
    has_fc = np.any(Fc != 0.0)
    has_bs = np.any(Bs != 0.0)
    xn = np.zeros(n)
    xcn = np.zeros(nc)
    up = np.zeros((L, m))
    xnext = np.empty((L, n))
    k1 = np.empty((L, n))
    k2 = np.empty((L, n))
    k3 = np.empty((L, n))
    k4 = np.empty((L, n))
    tmp = np.empty((L, n))
    clamp = np.zeros(L, dtype=np.int64)
    ucount = 0
    for k in range(steps):
        if n_act == 0:
            break
        t = k * Ts
        ucount += 1
        for a in range(n_act):
            j = act[a]
            x = xs[j]
            for q in range(p):
                v = x[out_idx[q]]
                if s_char[q]:  # through the sensor polynomial: noise and steps in volts
                    v = _polyval(min(max(v, s_xmin[q]), s_xmax[q]) / s_unit[q], s_coef[q])
                if noisy:
                    v += noise[j, k, q] * stds[q]
                if s_quant[q] > 0:
                    v = np.round(v / s_quant[q]) * s_quant[q]
                if s_char[q]:
                    v = _inverse_characteristic(v, q, s_coef, s_dcoef, s_unit, s_xmin, s_xmax,
                                                s_grid, s_table)
                if v < s_low[q]:
                    v = s_low[q]
                if v > s_high[q]:
                    v = s_high[q]
                y[q] = v
            # measurement delay: the reading of sample max(k - delay, 0)
            slot = k % (meas_delay + 1)
            for q in range(p):
                ybuf[j, slot, q] = y[q]
            yk = ybuf[j, (k - meas_delay) % (meas_delay + 1) if k >= meas_delay else 0]
            if has_est:
                for i in range(n):
                    acc = ce[i]
                    for q in range(n):
                        acc += Ae[i, q] * xh[j, q]
                    for q in range(m):
                        acc += Be[i, q] * u_prev[j, q]
                    for q in range(p):
                        acc += Le[i, q] * yk[q]
                    xn[i] = acc
                for i in range(n):
                    xh[j, i] = xn[i]
                if rec_xh:
                    for i in range(n):
                        XH[j, k, i] = xn[i]
            # controller input: selected entries of the true state (0), the estimate (1) or
            # the measurements (2), then the reference
            for i in range(nw - 1):
                if meas_src == 0:
                    w[i] = x[meas_idx[i]] - w0[i]
                elif meas_src == 1:
                    w[i] = xh[j, meas_idx[i]] - w0[i]
                else:
                    w[i] = yk[meas_idx[i]] - w0[i]
            w[nw - 1] = ref[k] - w0[nw - 1]
            if k == 0 and has_fc:  # states set from the first sample
                for i in range(nc):
                    acc = xc[j, i]
                    for q in range(nw):
                        acc += Fc[i, q] * w[q]
                    xc[j, i] = acc
            for i in range(m):
                acc = u0c[i]
                for q in range(nc):
                    acc += Cc[i, q] * xc[j, q]
                for q in range(nw):
                    acc += Dc[i, q] * w[q]
                v_raw[i] = acc
                acc = min(max(acc, cu_min[i]), cu_max[i])
                u_sat[i] = acc
                if a_quant > 0:
                    acc = np.round(acc / a_quant) * a_quant
                u[i] = min(max(acc, a_min[i]), a_max[i])
            for i in range(nc):
                acc = 0.0
                for q in range(nc):
                    acc += Ac[i, q] * xc[j, q]
                if windup[i]:  # conditional integration
                    inc = 0.0
                    for q in range(nw):
                        inc += Bc[i, q] * w[q]
                    for q in range(m):
                        push = Cc[q, i] * inc
                        if (v_raw[q] > cu_max[q] and push > 0) or (v_raw[q] < cu_min[q]
                                                                    and push < 0):
                            inc = 0.0
                    acc += inc
                else:
                    for q in range(nw):
                        acc += Bc[i, q] * w[q]
                if has_bs:
                    for q in range(m):
                        acc += Bs[i, q] * (u_sat[q] - u0c[q])
                xcn[i] = acc
            for i in range(nc):
                xc[j, i] = xcn[i]
            slot = (ucount - 1) % (ctrl_delay + 1)
            for i in range(m):
                ubuf[j, slot, i] = u[i]
            slot = ucount % (ctrl_delay + 1)
            P[j, k] = x[ip]
            if rec_x:
                for i in range(n):
                    X[j, k, i] = x[i]
            if rec_y:
                for q in range(p):
                    Y[j, k, q] = y[q]
            for i in range(m):
                ua = ubuf[j, slot, i] if ctrl_delay > 0 else u[i]
                U[j, k, i] = ua
                up[j, i] = ua + du[k, i]
                u_prev[j, i] = ua
            for i in range(n):
                xnext[j, i] = x[i]
        # RK4 over one sample, each stage over all the running lanes (input held)
        dvk = dv[k]
        for _ in range(substeps):
            for a in range(n_act):
                j = act[a]
                rhs(kind, thetas[j], xnext[j], up[j], k1[j])
                k1[j, iv] += dvk
            for a in range(n_act):
                j = act[a]
                for i in range(n):
                    tmp[j, i] = xnext[j, i] + 0.5 * h * k1[j, i]
                rhs(kind, thetas[j], tmp[j], up[j], k2[j])
                k2[j, iv] += dvk
            for a in range(n_act):
                j = act[a]
                for i in range(n):
                    tmp[j, i] = xnext[j, i] + 0.5 * h * k2[j, i]
                rhs(kind, thetas[j], tmp[j], up[j], k3[j])
                k3[j, iv] += dvk
            for a in range(n_act):
                j = act[a]
                for i in range(n):
                    tmp[j, i] = xnext[j, i] + h * k3[j, i]
                rhs(kind, thetas[j], tmp[j], up[j], k4[j])
                k4[j, iv] += dvk
                for i in range(n):
                    xnext[j, i] += (h / 6.0) * (k1[j, i] + 2.0 * k2[j, i] + 2.0 * k3[j, i]
                                                + k4[j, i])
                c = 0
                if xnext[j, ip] < lo:
                    xnext[j, ip] = lo
                    xnext[j, iv] = 0.0
                    c = -1
                elif xnext[j, ip] > hi:
                    xnext[j, ip] = hi
                    xnext[j, iv] = 0.0
                    c = 1
                clamp[j] = c
        kept = 0
        for a in range(n_act):
            j = act[a]
            stop = False
            finite = True
            for i in range(n):
                if not np.isfinite(xnext[j, i]):
                    finite = False
            if not finite:
                if n_ev[j] < E:
                    ev_t[j, n_ev[j]] = t + Ts
                    ev_code[j, n_ev[j]] = 9
                    n_ev[j] += 1
                status[j] = 1
                stop = True
            else:
                c = clamp[j]
                if c != contact[j]:
                    if contact[j] != 0 and n_ev[j] < E:
                        ev_t[j, n_ev[j]] = t + Ts
                        ev_code[j, n_ev[j]] = 2 * contact[j]  # -2 release coil, +2 floor
                        n_ev[j] += 1
                    if c != 0:
                        if n_ev[j] < E:
                            ev_t[j, n_ev[j]] = t + Ts
                            ev_code[j, n_ev[j]] = c  # -1 contact coil, +1 contact floor
                            n_ev[j] += 1
                        since[j] = k + 1
                    contact[j] = c
                for i in range(n):
                    xs[j, i] = xnext[j, i]
                if contact[j] != 0 and stop_on_loss and (k + 1 - since[j]) >= loss_steps:
                    stop = True
            if stop:
                k_end[j] = k + 1
            else:
                act[kept] = j
                kept += 1
        n_act = kept
