"""The whole closed loop compiled with numba, for linear controllers and estimators.

Used by :func:`maglab.sim.simulate` (one run) and :func:`maglab.sim.simulate_batch` (chunks of
runs) when the plant has a compiled kernel and an output map that selects states, the
controller (and estimator) provide ``linear_form()``, and the sensors have no nonlinear
characteristic. The random draws, the reference and the disturbances are precomputed in
Python in the same order as the Python loop, so every path gives the same run.

:func:`run_lanes` advances ``L`` independent runs ("lanes") in lock step, sample by sample,
on structure-of-arrays state (signal first, lane last): each linear step of the sensors,
estimator and controller is one contiguous loop over the lanes (vectorised), and each RK4
stage evaluates the right-hand side of every lane in turn, so that the lanes' exp/atan
latency chains overlap in the CPU's pipelines. A single run is one lane. A lane that stops
(divergence, loss of levitation) is still computed and recorded, which keeps every loop free
of branches and of gathers over a changing set of lanes: its samples from ``k_end`` on are
not its run's, and the callers cut them (``simulate``) or hold its last value
(``simulate_batch``).
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit

from maglab.errors import ParameterError
from maglab.plants.compiled import rhs_lanes

__all__ = ["output_selection", "run_lanes", "standard_normals", "ready_standard_normals",
           "EVENT_CODES"]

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


@njit(cache=True, nogil=True)
def _fill_standard_normal(rng, flat):
    for i in range(flat.size):
        flat[i] = rng.standard_normal()


def ready_standard_normals(rng) -> None:
    """Load (or compile) the kernel of :func:`standard_normals` for generators like ``rng``."""
    if isinstance(rng, np.random.Generator):
        _fill_standard_normal.compile((numba.typeof(rng), numba.typeof(np.empty(1))))


def standard_normals(rng, out: np.ndarray) -> None:
    """Fill the writable float64 array ``out`` with ``rng.standard_normal`` draws, in C order.

    The same numbers as ``rng.standard_normal(out=out)`` (numba's ``Generator`` support runs
    numpy's ziggurat on the same bit generator; ``tests/test_sim_batch.py`` checks it), 2.6x
    faster here (4.0 ns against 10.4 ns per draw) and without the GIL, so that the batch's
    worker threads draw their noise in parallel; numpy's lock on the bit generator is not
    taken, so a generator must not be shared between threads (each run has its own).
    Generators of other types, and arrays that are not C-contiguous, go through numpy.
    """
    if not (isinstance(out, np.ndarray) and out.dtype == np.float64 and out.flags.writeable):
        raise ParameterError("standard_normals: out must be a writable float64 array, got "
                             f"{getattr(out, 'dtype', type(out).__name__)}")
    if isinstance(rng, np.random.Generator) and out.flags.c_contiguous:
        _fill_standard_normal(rng, out.reshape(-1))
    else:
        out[...] = rng.standard_normal(out.shape)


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
    ``u = u0c + Cc xc + Dc w`` clipped to ``cu_*``), the actuator (clip ``a_*`` ``(L, m)``, quantum
    ``a_quant``), the delays, ``ref``/``dv``/``du`` per sample, RK4
    with ``substeps`` per sample ``Ts`` and contact at ``lo[l]``/``hi[l]`` on state ``ip``;
    ``dv`` ``(1 or L, steps)`` the disturbance acceleration (shared or per lane).

    Outputs per lane: ``P[l, k]`` position and ``U[l, k]`` applied input at every sample;
    ``X``, ``Y``, ``XH`` states, measurements and estimates when their second axis is
    ``steps`` (length 0: not recorded), for every sample of every lane (a stopped lane's
    samples from ``k_end[l]`` on are not its run's); ``ev_t``/``ev_code`` ``(L, E)`` events
    (codes in :data:`EVENT_CODES`), ``n_ev``; ``k_end`` samples run, ``status`` (0 ok, 1 diverged),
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
    has_fc = np.any(Fc != 0.0)
    has_bs = np.any(Bs != 0.0)
    h = Ts / substeps
    # structure of arrays: signal index first, lane last, so that every linear operation is
    # one contiguous loop over the lanes (vectorised by LLVM). Lanes that stop keep being
    # computed (never recorded): no gathers over a changing set of lanes.
    xs = np.ascontiguousarray(x0s.T)
    th = np.ascontiguousarray(thetas.T)  # (q, L), as the right-hand sides read it
    xh = np.ascontiguousarray(xh0s.T)
    xhn = np.empty((n, L))
    xc = np.empty((nc, L))
    xcn = np.empty((nc, L))
    u_prev = np.ascontiguousarray(u_inits.T)
    ybuf = np.zeros((meas_delay + 1, p, L))
    ubuf = np.empty((ctrl_delay + 1, m, L))
    wv = np.empty((nw, L))
    v_raw = np.empty((m, L))
    u_sat = np.empty((m, L))
    u = np.empty((m, L))
    up = np.empty((m, L))
    inc = np.empty(L)
    xnext = np.empty((n, L))
    k1 = np.empty((n, L))
    k2 = np.empty((n, L))
    k3 = np.empty((n, L))
    k4 = np.empty((n, L))
    tmp = np.empty((n, L))
    clamp = np.zeros(L, dtype=np.int64)
    since = np.zeros(L, dtype=np.int64)
    alive = np.ones(L, dtype=np.bool_)
    for j in range(L):
        for i in range(nc):
            xc[i, j] = xc0[i]
        for q in range(ctrl_delay + 1):
            for i in range(m):
                ubuf[q, i, j] = u_inits[j, i]
        k_end[j] = steps
        status[j] = 0
        contact[j] = 0
        n_ev[j] = 0
    n_alive = L
    ucount = 0
    for k in range(steps):
        if n_alive == 0:
            break
        t = k * Ts
        ucount += 1
        # sensors, then the measurement delay: the reading of sample max(k - delay, 0)
        slot = k % (meas_delay + 1)
        for q in range(p):
            row = xs[out_idx[q]]
            yq = ybuf[slot, q]
            for j in range(L):
                yq[j] = row[j]
            if s_char[q]:  # through the sensor polynomial: noise and steps in volts
                for j in range(L):
                    yq[j] = _polyval(min(max(yq[j], s_xmin[q]), s_xmax[q]) / s_unit[q],
                                     s_coef[q])
            if noisy:
                sd = stds[q]
                for j in range(L):
                    yq[j] += noise[j, k, q] * sd
            if s_quant[q] > 0:
                qq = s_quant[q]
                for j in range(L):
                    yq[j] = np.round(yq[j] / qq) * qq
            if s_char[q]:
                for j in range(L):
                    yq[j] = _inverse_characteristic(yq[j], q, s_coef, s_dcoef, s_unit,
                                                    s_xmin, s_xmax, s_grid, s_table)
            lo_q, hi_q = s_low[q], s_high[q]
            for j in range(L):
                v = yq[j]
                if v < lo_q:
                    v = lo_q
                if v > hi_q:
                    v = hi_q
                yq[j] = v
        yk = ybuf[(k - meas_delay) % (meas_delay + 1) if k >= meas_delay else 0]
        if has_est:
            for i in range(n):
                acc = xhn[i]
                c0 = ce[i]
                for j in range(L):
                    acc[j] = c0
                for q in range(n):
                    a = Ae[i, q]
                    src = xh[q]
                    for j in range(L):
                        acc[j] += a * src[j]
                for q in range(m):
                    b = Be[i, q]
                    src = u_prev[q]
                    for j in range(L):
                        acc[j] += b * src[j]
                for q in range(p):
                    g = Le[i, q]
                    src = yk[q]
                    for j in range(L):
                        acc[j] += g * src[j]
            xh, xhn = xhn, xh
        # controller input: selected entries of the true state (0), the estimate (1) or
        # the measurements (2), then the reference
        for i in range(nw - 1):
            src = xs[meas_idx[i]] if meas_src == 0 else (xh[meas_idx[i]] if meas_src == 1
                                                          else yk[meas_idx[i]])
            off = w0[i]
            for j in range(L):
                wv[i, j] = src[j] - off
        rk = ref[k] - w0[nw - 1]
        for j in range(L):
            wv[nw - 1, j] = rk
        if k == 0 and has_fc:  # states set from the first sample
            for i in range(nc):
                for q in range(nw):
                    f = Fc[i, q]
                    for j in range(L):
                        xc[i, j] += f * wv[q, j]
        for i in range(m):
            acc = v_raw[i]
            c0 = u0c[i]
            for j in range(L):
                acc[j] = c0
            for q in range(nc):
                a = Cc[i, q]
                for j in range(L):
                    acc[j] += a * xc[q, j]
            for q in range(nw):
                a = Dc[i, q]
                for j in range(L):
                    acc[j] += a * wv[q, j]
            lo_i, hi_i = cu_min[i], cu_max[i]
            for j in range(L):
                val = min(max(acc[j], lo_i), hi_i)
                u_sat[i, j] = val
                if a_quant > 0:
                    val = np.round(val / a_quant) * a_quant
                u[i, j] = min(max(val, a_min[j, i]), a_max[j, i])
        for i in range(nc):
            acc = xcn[i]
            for j in range(L):
                acc[j] = 0.0
            for q in range(nc):
                a = Ac[i, q]
                for j in range(L):
                    acc[j] += a * xc[q, j]
            if windup[i]:  # conditional integration
                for j in range(L):
                    inc[j] = 0.0
                for q in range(nw):
                    b = Bc[i, q]
                    for j in range(L):
                        inc[j] += b * wv[q, j]
                for j in range(L):
                    for q in range(m):
                        push = Cc[q, i] * inc[j]
                        if (v_raw[q, j] > cu_max[q] and push > 0) or (
                                v_raw[q, j] < cu_min[q] and push < 0):
                            inc[j] = 0.0
                    acc[j] += inc[j]
            else:
                for q in range(nw):
                    b = Bc[i, q]
                    for j in range(L):
                        acc[j] += b * wv[q, j]
            if has_bs:
                for q in range(m):
                    b = Bs[i, q]
                    c0 = u0c[q]
                    for j in range(L):
                        acc[j] += b * (u_sat[q, j] - c0)
        xc, xcn = xcn, xc
        in_slot = (ucount - 1) % (ctrl_delay + 1)
        out_slot = ucount % (ctrl_delay + 1)
        for i in range(m):
            for j in range(L):
                ubuf[in_slot, i, j] = u[i, j]
            ua = ubuf[out_slot, i] if ctrl_delay > 0 else u[i]
            dki = du[k, i]
            for j in range(L):
                up[i, j] = ua[j] + dki
                u_prev[i, j] = ua[j]
        # every lane is recorded, stopped or not (no branch in these loops): a lane's samples
        # from k_end on are not its run's, and the callers cut or hold them
        src = xs[ip]
        for j in range(L):
            P[j, k] = src[j]
        for i in range(m):
            src = u_prev[i]
            for j in range(L):
                U[j, k, i] = src[j]
        if rec_x:
            for i in range(n):
                src = xs[i]
                for j in range(L):
                    X[j, k, i] = src[j]
        if rec_y:
            for q in range(p):
                src = ybuf[slot, q]
                for j in range(L):
                    Y[j, k, q] = src[j]
        if rec_xh:
            for i in range(n):
                src = xh[i]
                for j in range(L):
                    XH[j, k, i] = src[j]
        for i in range(n):
            for j in range(L):
                xnext[i, j] = xs[i, j]
        # RK4 over one sample, each stage over all the lanes (input held). Written out stage
        # by stage on purpose: the same passes through two inline helpers measured ~7 %
        # slower per run-sample (x2, one thread, interleaved A/B runs).
        shared_dv = dv.shape[0] == 1
        for _ in range(substeps):
            rhs_lanes(kind, th, xnext, up, k1)
            for j in range(L):
                k1[iv, j] += dv[0 if shared_dv else j, k]
            for i in range(n):
                for j in range(L):
                    tmp[i, j] = xnext[i, j] + 0.5 * h * k1[i, j]
            rhs_lanes(kind, th, tmp, up, k2)
            for j in range(L):
                k2[iv, j] += dv[0 if shared_dv else j, k]
            for i in range(n):
                for j in range(L):
                    tmp[i, j] = xnext[i, j] + 0.5 * h * k2[i, j]
            rhs_lanes(kind, th, tmp, up, k3)
            for j in range(L):
                k3[iv, j] += dv[0 if shared_dv else j, k]
            for i in range(n):
                for j in range(L):
                    tmp[i, j] = xnext[i, j] + h * k3[i, j]
            rhs_lanes(kind, th, tmp, up, k4)
            for j in range(L):
                k4[iv, j] += dv[0 if shared_dv else j, k]
            for i in range(n):
                for j in range(L):
                    xnext[i, j] += (h / 6.0) * (k1[i, j] + 2.0 * k2[i, j] + 2.0 * k3[i, j]
                                                + k4[i, j])
            for j in range(L):
                c = 0
                if xnext[ip, j] < lo[j]:
                    xnext[ip, j] = lo[j]
                    xnext[iv, j] = 0.0
                    c = -1
                elif xnext[ip, j] > hi[j]:
                    xnext[ip, j] = hi[j]
                    xnext[iv, j] = 0.0
                    c = 1
                clamp[j] = c
        for i in range(n):
            for j in range(L):
                xs[i, j] = xnext[i, j]
        # the lanes that need a look (alive and non-finite, in contact, or changing contact),
        # found by one branch-free pass; the scalar pass below runs only when there are some
        attention = 0
        for j in range(L):
            probe = 0.0
            for i in range(n):
                probe += xnext[i, j] * 0.0  # NaN unless every state is finite
            look = (probe != probe) | (clamp[j] != 0) | (contact[j] != 0)
            attention += 1 if (look & alive[j]) else 0
        if attention == 0:
            continue
        for j in range(L):
            if not alive[j]:
                continue
            stop = False
            finite = True
            for i in range(n):
                if not np.isfinite(xnext[i, j]):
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
                if contact[j] != 0 and stop_on_loss and (k + 1 - since[j]) >= loss_steps:
                    stop = True
            if stop:
                k_end[j] = k + 1
                alive[j] = False
                n_alive -= 1
