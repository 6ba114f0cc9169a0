"""The whole closed loop compiled with numba, for linear controllers and estimators.

Used by :func:`maglab.sim.simulate` (one run) and :func:`maglab.sim.simulate_batch` (chunks of
runs) when the plant has a compiled kernel and an output map that selects states, the
controller (and estimator) provide ``linear_form()``, and the sensors' characteristics, if
any, are polynomial or Hall ones (:data:`maglab.sim.kernel_inputs.CHARACTERISTIC_CODES`).
The random draws, the reference and the disturbances are precomputed in Python in the same
order as the Python loop, so every path gives the same run.

:func:`run_lanes` advances ``L`` independent runs ("lanes") in lock step, sample by sample,
on structure-of-arrays state (signal first, lane last): each linear step of the sensors,
estimator and controller is one contiguous loop over the lanes (vectorised), and each RK4
stage evaluates the right-hand side of every lane in turn, so that the lanes' exp/atan
latency chains overlap in the CPU's pipelines. ``simulate``'s one run is
:func:`maglab.sim.one_lane.run_one`, the same loop written for one lane (equal to this loop's
lane to the last bit). A lane that stops
(divergence, loss of levitation) is still computed and recorded, which keeps every loop free
of branches and of gathers over a changing set of lanes: its samples from ``k_end`` on are
not its run's, and the callers cut them (``simulate``) or hold its last value
(``simulate_batch``).
"""

from __future__ import annotations

import numba
import numpy as np
from numba import njit
from numba.extending import overload

from maglab.errors import ParameterError
from maglab.plants.compiled import Lanes, lane_count, rk4_lanes
from maglab.plants.kernel_api import is_kind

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


@njit(inline="always", error_model="numpy")
def _hall_voltage(x, q, coef, xmin, xmax):
    """Voltage [V] of the Hall sensor of output ``q`` at position ``x`` [m], as
    ``HallPositionSensor.voltage``: ``offset - S (x / p1)^(1/p2)``, ``x`` saturated."""
    xc = min(max(x, xmin[q]), xmax[q])
    return coef[q, 0] - coef[q, 1] * (xc / coef[q, 2]) ** (1.0 / coef[q, 3])


@njit(inline="always", error_model="numpy")
def _hall_position(v, q, coef, xmin, xmax):
    """Position [m] of Hall voltage ``v``, as ``HallPositionSensor.position`` (the API's
    ``p1 ((offset - v) / S)^p2``, saturated to the range)."""
    b = max((coef[q, 0] - v) / coef[q, 1], 0.0)
    return min(max(coef[q, 2] * b ** coef[q, 3], xmin[q]), xmax[q])


def _sample_step(mode, kind, th, xs, xnext, up, iv, dv, k, h, substeps, ip, lo, hi, clamp, k1,
                 k2, k3, k4, tmp):  # pragma: no cover - compiled code only
    """``xnext = xs`` advanced over sample ``k`` (``th (q, L)`` the lanes' parameters):
    ``substeps`` RK4 steps of length ``h`` with the input ``up`` held, the force disturbance
    ``dv[0 or j, k]``, contact at ``lo``/``hi`` after each step (``clamp[j]``: the contact
    after the last); ``k1..tmp`` ``(n, L)`` scratch; :func:`~maglab.plants.compiled.rk4_lanes`
    on every lane."""
    raise NotImplementedError


@overload(_sample_step, inline="always")
def _sample_step_modes(mode, kind, th, xs, xnext, up, iv, dv, k, h, substeps, ip, lo, hi,
                       clamp, k1, k2, k3, k4, tmp):
    if not is_kind(mode, Lanes):
        return None

    def lanes(mode, kind, th, xs, xnext, up, iv, dv, k, h, substeps, ip, lo, hi, clamp, k1, k2,
              k3, k4, tmp):
        n, L = xs.shape
        for i in range(n):
            for j in range(L):
                xnext[i, j] = xs[i, j]
        for _ in range(substeps):
            rk4_lanes(kind, th, xnext, up, iv, dv, k, h, k1, k2, k3, k4, tmp)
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
    return lanes


@njit(cache=True, nogil=True, error_model="numpy")
def run_lanes(mode, kind, inputs):
    """Run the lanes of ``inputs`` (:class:`maglab.sim.kernel_inputs.KernelInputs`) over
    ``inputs.run.ref.size`` samples, writing ``inputs.out``.

    ``mode`` is :data:`~maglab.plants.compiled.LANES` (any number of lanes); ``kind`` the
    plant family's kernel kind (:func:`maglab.plants.compiled.kernel_spec`); numba compiles
    one specialisation per family. Each sample: the sensors (with the polynomial or Hall
    characteristic, noise, quantization, saturation), the measurement delay, the estimator
    form, the controller form (conditional integration, back-calculation, first-sample
    states), the actuator (clip, quantum) and the command delay, then ``substeps`` RK4 steps
    (:func:`maglab.plants.compiled.rk4_lanes`) with the input held and contact at the lanes'
    ``lo``/``hi`` after each. Every lane is recorded at every sample (a stopped lane's samples
    from ``k_end[l]`` on are not its run's).
    """
    pl, se, es, co, ac, ru, out = inputs
    thetas, x0s, lo, hi, ip, iv = pl
    (out_idx, stds, s_quant, s_low, s_high, s_char, s_coef, s_dcoef, s_unit, s_xmin, s_xmax,
     s_grid, s_table, meas_delay) = se
    has_est, xh0s, Ae, Be, Le, ce = es
    meas_src, meas_idx, Ac, Bc, Cc, Dc, w0, u0c, xc0, Bs, Fc, windup, cu_min, cu_max = co
    a_min, a_max, a_quant, ctrl_delay, u_inits = ac
    noise, ref, dv, du, Ts, substeps, stop_on_loss, loss_steps = ru
    P, U, X, Y, XH, ev_t, ev_code, k_end, status, contact, n_ev = out
    L = lane_count(mode, x0s.shape[0])
    n = x0s.shape[1]
    p = out_idx.size
    m = u_inits.shape[1]
    nw = w0.size
    nc = xc0.size
    steps = ref.size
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
            row = out_idx[q]
            for j in range(L):
                ybuf[slot, q, j] = xs[row, j]
            ck = s_char[q]
            if ck == 1:  # through the sensor polynomial: noise and steps in volts
                for j in range(L):
                    ybuf[slot, q, j] = _polyval(
                        min(max(ybuf[slot, q, j], s_xmin[q]), s_xmax[q]) / s_unit[q], s_coef[q])
            elif ck == 2:  # through the Hall sensor's field: noise and steps in volts
                for j in range(L):
                    ybuf[slot, q, j] = _hall_voltage(ybuf[slot, q, j], q, s_coef, s_xmin, s_xmax)
            if noisy:
                sd = stds[q]
                for j in range(L):
                    ybuf[slot, q, j] += noise[j, k, q] * sd
            if s_quant[q] > 0:
                qq = s_quant[q]
                for j in range(L):
                    ybuf[slot, q, j] = np.round(ybuf[slot, q, j] / qq) * qq
            if ck == 1:
                for j in range(L):
                    ybuf[slot, q, j] = _inverse_characteristic(
                        ybuf[slot, q, j], q, s_coef, s_dcoef, s_unit, s_xmin, s_xmax, s_grid,
                        s_table)
            elif ck == 2:
                for j in range(L):
                    ybuf[slot, q, j] = _hall_position(ybuf[slot, q, j], q, s_coef, s_xmin, s_xmax)
            lo_q, hi_q = s_low[q], s_high[q]
            for j in range(L):
                v = ybuf[slot, q, j]
                if v < lo_q:
                    v = lo_q
                if v > hi_q:
                    v = hi_q
                ybuf[slot, q, j] = v
        ys = (k - meas_delay) % (meas_delay + 1) if k >= meas_delay else 0
        if has_est:
            for i in range(n):
                c0 = ce[i]
                for j in range(L):
                    xhn[i, j] = c0
                for q in range(n):
                    a = Ae[i, q]
                    for j in range(L):
                        xhn[i, j] += a * xh[q, j]
                for q in range(m):
                    b = Be[i, q]
                    for j in range(L):
                        xhn[i, j] += b * u_prev[q, j]
                for q in range(p):
                    g = Le[i, q]
                    for j in range(L):
                        xhn[i, j] += g * ybuf[ys, q, j]
            for i in range(n):  # a copy, not a swap of the arrays (reference counts)
                for j in range(L):
                    xh[i, j] = xhn[i, j]
        # controller input: selected entries of the true state (0), the estimate (1) or
        # the measurements (2), then the reference
        for i in range(nw - 1):
            r = meas_idx[i]
            off = w0[i]
            if meas_src == 0:
                for j in range(L):
                    wv[i, j] = xs[r, j] - off
            elif meas_src == 1:
                for j in range(L):
                    wv[i, j] = xh[r, j] - off
            else:
                for j in range(L):
                    wv[i, j] = ybuf[ys, r, j] - off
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
            c0 = u0c[i]
            for j in range(L):
                v_raw[i, j] = c0
            for q in range(nc):
                a = Cc[i, q]
                for j in range(L):
                    v_raw[i, j] += a * xc[q, j]
            for q in range(nw):
                a = Dc[i, q]
                for j in range(L):
                    v_raw[i, j] += a * wv[q, j]
            lo_i, hi_i = cu_min[i], cu_max[i]
            for j in range(L):
                val = min(max(v_raw[i, j], lo_i), hi_i)
                u_sat[i, j] = val
                if a_quant > 0:
                    val = np.round(val / a_quant) * a_quant
                u[i, j] = min(max(val, a_min[j, i]), a_max[j, i])
        for i in range(nc):
            for j in range(L):
                xcn[i, j] = 0.0
            for q in range(nc):
                a = Ac[i, q]
                for j in range(L):
                    xcn[i, j] += a * xc[q, j]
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
                    xcn[i, j] += inc[j]
            else:
                for q in range(nw):
                    b = Bc[i, q]
                    for j in range(L):
                        xcn[i, j] += b * wv[q, j]
            if has_bs:
                for q in range(m):
                    b = Bs[i, q]
                    c0 = u0c[q]
                    for j in range(L):
                        xcn[i, j] += b * (u_sat[q, j] - c0)
        for i in range(nc):
            for j in range(L):
                xc[i, j] = xcn[i, j]
        in_slot = (ucount - 1) % (ctrl_delay + 1)
        out_slot = ucount % (ctrl_delay + 1)
        for i in range(m):
            for j in range(L):
                ubuf[in_slot, i, j] = u[i, j]
            dki = du[k, i]
            for j in range(L):
                ua = ubuf[out_slot, i, j] if ctrl_delay > 0 else u[i, j]
                up[i, j] = ua + dki
                u_prev[i, j] = ua
        # every lane is recorded, stopped or not (no branch in these loops): a lane's samples
        # from k_end on are not its run's, and the callers cut or hold them
        for j in range(L):
            P[j, k] = xs[ip, j]
        for i in range(m):
            for j in range(L):
                U[j, k, i] = u_prev[i, j]
        if rec_x:
            for i in range(n):
                for j in range(L):
                    X[j, k, i] = xs[i, j]
        if rec_y:
            for q in range(p):
                for j in range(L):
                    Y[j, k, q] = ybuf[slot, q, j]
        if rec_xh:
            for i in range(n):
                for j in range(L):
                    XH[j, k, i] = xh[i, j]
        # RK4 over one sample, input held, contact after each step
        _sample_step(mode, kind, th, xs, xnext, up, iv, dv, k, h, substeps, ip, lo, hi, clamp,
                     k1, k2, k3, k4, tmp)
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
            finite = True
            for i in range(n):
                if not np.isfinite(xnext[i, j]):
                    finite = False
            if lane_events(j, finite, clamp[j], k, t + Ts, ev_t, ev_code, n_ev, status,
                           contact, since, stop_on_loss, loss_steps):
                k_end[j] = k + 1
                alive[j] = False
                n_alive -= 1


@njit(inline="always", error_model="numpy")  # in numba's IR: the lanes loop as it was
def lane_events(j, finite, c, k, t_next, ev_t, ev_code, n_ev, status, contact, since,
                stop_on_loss, loss_steps):
    """The events of lane ``j`` after sample ``k`` (ending at ``t_next``): a non-finite state
    (``finite`` false: "diverged", status 1), a release and/or a contact (``c``: the contact
    flag after the sample's last RK4 step against ``contact[j]`` before it); ``ev_t``,
    ``ev_code`` ``(L, E)`` and ``n_ev`` ``(L,)`` record them (at most ``E``), ``since[j]`` is
    the sample the current contact began. Returns whether the lane stops: diverged, or
    ``stop_on_loss`` and in contact for ``loss_steps`` samples."""
    E = ev_t.shape[1]
    if not finite:
        if n_ev[j] < E:
            ev_t[j, n_ev[j]] = t_next
            ev_code[j, n_ev[j]] = 9
            n_ev[j] += 1
        status[j] = 1
        return True
    if c != contact[j]:
        if contact[j] != 0 and n_ev[j] < E:
            ev_t[j, n_ev[j]] = t_next
            ev_code[j, n_ev[j]] = 2 * contact[j]  # -2 release coil, +2 floor
            n_ev[j] += 1
        if c != 0:
            if n_ev[j] < E:
                ev_t[j, n_ev[j]] = t_next
                ev_code[j, n_ev[j]] = c  # -1 contact coil, +1 contact floor
                n_ev[j] += 1
            since[j] = k + 1
        contact[j] = c
    return contact[j] != 0 and stop_on_loss and (k + 1 - since[j]) >= loss_steps
