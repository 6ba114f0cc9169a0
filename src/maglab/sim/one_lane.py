"""The single run's compiled closed loop: one lane, every signal a scalar.

:func:`run_one` runs the loop of :func:`maglab.sim.compiled_loop.run_lanes` for one run, with
the same operations in the same order (so the same bits; ``tests/test_sim_one_lane.py``
compares the two on every plant family), written for one lane: the plant's state is a tuple
of floats advanced in registers (:func:`maglab.sim.integrate.rk4_contact`), each row of the
estimator's and the controller's matrix products is summed in a register (not in memory, as
the lanes' loops over the lanes must), the delay lines' slots are counters (no division per
sample), the sensor noise is drawn from the run's generator in the kernel (the same
numbers, in the same order, as ``rng.standard_normal((steps, p))``), only what ``simulate``
returns is recorded (no position trace beside the states), and the verdict's numbers are
computed from the records in the same call (:func:`maglab.sim.run_numbers.lane_numbers`: no
pass of Python and NumPy calls over them after the run).
"""

from __future__ import annotations

import hashlib
import types
from typing import NamedTuple

import numpy as np
from numba import njit

from maglab.linear.form_kernels import (
    any_nonzero,
    controller_output,
    controller_update,
    estimate,
    first_sample,
)
from maglab.plants.kernel_api import input_tuple, state_tuple, theta_tuple
from maglab.plants.state_tuples import get_at
from maglab.sim.compiled_loop import (
    _hall_position,
    _hall_voltage,
    _inverse_characteristic,
    _polyval,
    lane_events,
)
from maglab.sim.integrate import rk4_contact
from maglab.sim.kernel_inputs import KernelInputs
from maglab.sim.packed_records import unpacker
from maglab.sim.run_numbers import lane_numbers
from maglab.sim.scratch import scratch, scratch2

__all__ = ["run_one", "LoopShape", "GENERAL", "loop_shape", "run_packed", "specialised_run_one"]


@njit(error_model="numpy")
def _to_volts(v, q, ck, coef, xmin, xmax, unit):
    """Output ``q``'s sensor voltage at the position ``v`` [m] through its characteristic
    (``ck`` 1: the polynomial, 2: the Hall sensor), as ``run_lanes``' sensor loops."""
    if ck == 1:
        return _polyval(min(max(v, xmin[q]), xmax[q]) / unit[q], coef[q])
    return _hall_voltage(v, q, coef, xmin, xmax)


@njit(error_model="numpy")
def _to_position(v, q, ck, coef, dcoef, unit, xmin, xmax, grid, table):
    """The position [m] output ``q``'s characteristic ``ck`` gives for the voltage ``v``."""
    if ck == 1:
        return _inverse_characteristic(v, q, coef, dcoef, unit, xmin, xmax, grid, table)
    return _hall_position(v, q, coef, xmin, xmax)


class LoopShape(NamedTuple):
    """The sizes and options of a loop's kernel records that :func:`run_one` branches on, as
    ints (flags 0 or 1): in :data:`GENERAL` all -1 (read from the records at run time), and
    in a specialised ``run_one`` (:func:`specialised_run_one`) the loop's own values,
    compile-time constants there (LLVM unrolls the small matrix products and drops the
    options the loop has not)."""

    n: int  #: plant states
    p: int  #: outputs (sensors)
    m: int  #: plant inputs
    nw: int  #: controller signals (its measured signals and the reference)
    nc: int  #: controller states
    substeps: int  #: RK4 steps per sample
    ip: int  #: the position's state index
    iv: int  #: the velocity's state index
    meas_delay: int  #: samples of measurement delay
    ctrl_delay: int  #: samples of control delay
    has_est: int  #: an estimator runs
    meas_src: int  #: the controller reads the state (0), the estimate (1) or the outputs (2)
    noisy: int  #: the sensors draw noise
    has_fc: int  #: controller states set from the first sample (``Fc`` nonzero)
    has_bs: int  #: back-calculation (``Bs`` nonzero)
    rec_x: int  #: states recorded
    rec_y: int  #: measurements recorded
    rec_xh: int  #: estimates recorded
    char: int  #: the characteristic code of every output, -1 when they differ
    quantized: int  #: some output is read in steps
    act_quant: int  #: the actuator sets its inputs in steps
    pushed: int  #: a force disturbance acts (``dv`` has an entry other than +0.0)
    offset: int  #: an input disturbance acts (``du`` has an entry other than +0.0)


#: the shape of the general ``run_one``: everything read at run time
GENERAL = LoopShape(*(-1,) * len(LoopShape._fields))
#: ``run_one``'s compile-time constants (a specialised one has its loop's; module globals are
#: constants to numba): its shape; with a fixed ``p``, the state each output reads and the
#: outputs' indices ``(0, .., p - 1)``; with a fixed ``nw``, the entry of its source each of
#: the controller's measured signals reads
SHAPE = GENERAL
OUTPUTS = EVERY_OUTPUT = MEASURED = (0,)


@njit(inline="always")
def _fixed(constant, value):
    """``constant``, or ``value`` when it is -1 (read at run time)."""
    return value if constant < 0 else constant


@njit(inline="always")
def _not_plus_zero(a):
    """Whether ``a`` has an entry other than +0.0 (a -0.0 counts: adding it is not adding
    +0.0)."""
    for v in a.flat:
        if v != 0.0 or np.signbit(v):
            return True
    return False


@njit(cache=True, nogil=True, error_model="numpy")
def loop_shape(inputs, noisy):
    """The :class:`LoopShape` of the kernel records ``inputs`` (one run) and ``noisy``."""
    pl, se, co, ac, out = inputs.plant, inputs.sensors, inputs.controller, inputs.actuator, \
        inputs.out
    char = se.char_kind[0] if se.char_kind.size > 0 else 0
    for ck in se.char_kind:
        if ck != char:
            char = -1
    return LoopShape(pl.x0.shape[1], se.out_idx.size, ac.u_init.shape[1], co.w0.size,
                     co.xc0.size, inputs.run.substeps, pl.ip, pl.iv, se.delay, ac.delay,
                     int(inputs.estimator.on), co.source, int(noisy), int(any_nonzero(co.Fc)),
                     int(any_nonzero(co.Bs)), int(out.X.shape[1] > 0), int(out.Y.shape[1] > 0),
                     int(out.XH.shape[1] > 0), char, int(np.any(se.quantum > 0)),
                     int(ac.quantum > 0), int(_not_plus_zero(inputs.run.dv)),
                     int(_not_plus_zero(inputs.run.du)))


@njit(cache=True, nogil=True, error_model="numpy")
def run_one(kind, inputs, rng, noisy, judged):
    """Run lane 0 of ``inputs`` (:class:`maglab.sim.kernel_inputs.KernelInputs` of one run)
    over ``inputs.run.ref.size`` samples, writing ``inputs.out`` (``U``, and ``X``, ``Y``,
    ``XH`` when they have samples; ``P`` is not written), as
    :func:`maglab.sim.compiled_loop.run_lanes` does for that lane. The noise is drawn from
    ``rng`` (a ``numpy.random.Generator``) when ``noisy``: ``p`` unit normals per sample, in
    the outputs' order, all before the first sample (``inputs.run.noise`` is not read), so
    that ``rng`` ends where ``rng.standard_normal((steps, p))`` leaves it.

    ``judged``: ``(mask, starts, stops, held, u_min, u_max, lo_tol, hi_tol, numbers)``, the
    verdict's judged window and bounds (:func:`maglab.sim.run_numbers.lane_numbers`); when
    ``numbers`` has entries and the run lasted every sample, the run's numbers are written
    into it from its records (else it is left as it was).
    """
    pl, se, es, co, ac, ru, out = inputs
    thetas, x0s, lo_a, hi_a, _ip, _iv = pl
    (out_idx, stds, s_quant, s_low, s_high, s_char, s_coef, s_dcoef, s_unit, s_xmin, s_xmax,
     s_grid, s_table, _meas_delay) = se
    _has_est, xh0s, Ae, Be, Le, ce = es
    _meas_src, meas_idx, Ac, Bc, Cc, Dc, w0, u0c, xc0, Bs, Fc, windup, cu_min, cu_max = co
    a_min_a, a_max_a, a_quant, _ctrl_delay, u_inits = ac
    _noise, ref, dv, du, Ts, _substeps, stop_on_loss, loss_steps = ru
    _P, U, X, Y, XH, ev_t, ev_code, k_end, status, contact, n_ev = out
    # the sizes and options: SHAPE's constants in a specialised kernel, else the records'
    at = loop_shape(inputs, noisy)
    n, p, m = _fixed(SHAPE.n, at.n), _fixed(SHAPE.p, at.p), _fixed(SHAPE.m, at.m)
    nw, nc = _fixed(SHAPE.nw, at.nw), _fixed(SHAPE.nc, at.nc)
    substeps = _fixed(SHAPE.substeps, at.substeps)
    ip, iv = _fixed(SHAPE.ip, at.ip), _fixed(SHAPE.iv, at.iv)
    meas_delay = _fixed(SHAPE.meas_delay, at.meas_delay)
    ctrl_delay = _fixed(SHAPE.ctrl_delay, at.ctrl_delay)
    has_est = _fixed(SHAPE.has_est, at.has_est) > 0
    meas_src = _fixed(SHAPE.meas_src, at.meas_src)
    noisy = _fixed(SHAPE.noisy, at.noisy) > 0
    has_fc = _fixed(SHAPE.has_fc, at.has_fc) > 0
    has_bs = _fixed(SHAPE.has_bs, at.has_bs) > 0
    rec_x = _fixed(SHAPE.rec_x, at.rec_x) > 0
    rec_y = _fixed(SHAPE.rec_y, at.rec_y) > 0
    rec_xh = _fixed(SHAPE.rec_xh, at.rec_xh) > 0
    act_quant = _fixed(SHAPE.act_quant, at.act_quant) > 0
    steps = ref.size
    outputs = np.arange(p)  # the estimator reads every output (its gain is on all of them)
    h = Ts / substeps
    lo, hi = lo_a[0], hi_a[0]
    th = theta_tuple(kind, thetas[0])
    x = state_tuple(kind, x0s[0])
    U0, X0, Y0, XH0, a_min, a_max = U[0], X[0], Y[0], XH[0], a_min_a[0], a_max_a[0]
    # the sample's vectors: in a specialised kernel (its sizes constants) on the stack
    # (sim.scratch), the loops unrolled and the entries in registers
    fixed = SHAPE.n >= 0
    xh = scratch(n, fixed)
    for i in range(n):
        xh[i] = xh0s[0, i]
    xhn = scratch(n, fixed)
    xc = scratch(nc, fixed)
    for i in range(nc):
        xc[i] = xc0[i]
    xcn = scratch(nc, fixed)
    u_prev = scratch(m, fixed)
    for i in range(m):
        u_prev[i] = u_inits[0, i]
    ybuf = scratch2(meas_delay + 1, p, fixed)
    for q in range(meas_delay + 1):
        for i in range(p):
            ybuf[q, i] = 0.0
    ubuf = scratch2(ctrl_delay + 1, m, fixed)
    for q in range(ctrl_delay + 1):
        for i in range(m):
            ubuf[q, i] = u_prev[i]
    wv = scratch(nw, fixed)
    v_raw = scratch(m, fixed)
    u_sat = scratch(m, fixed)
    u = scratch(m, fixed)
    up = scratch(m, fixed)
    since = np.zeros(1, dtype=np.int64)
    quantized = np.flatnonzero(s_quant > 0)  # the outputs read in steps
    actuated = np.arange(m) if act_quant else np.arange(0)  # the inputs set in steps
    # the noise drawn ahead of the loop: a draw in the sample's path (a call on its slow
    # path) made the compiler keep the loop's values in memory around it
    draws = np.empty(steps * p if noisy else 0)
    for i in range(draws.size):
        draws[i] = rng.standard_normal()
    k_end[0] = steps
    status[0] = 0
    contact[0] = 0
    n_ev[0] = 0
    slot = 0  # the measurement written at sample k: k mod (meas_delay + 1)
    in_slot = 0  # the command written at sample k: k mod (ctrl_delay + 1)
    k = 0
    while k < steps:
        t = k * Ts
        # sensors, then the measurement delay: the reading of sample max(k - delay, 0). In
        # passes over the outputs, with the optional steps as loops over the outputs they
        # apply to (a branch on them, LLVM computes both sides and selects: a division on
        # every sample's path); no call in the sample's path takes arrays (a call
        # reference-counts each; the form kernels are inlined by LLVM)
        row = k * p
        for q in range(p):
            v = get_at(x, out_idx[q] if SHAPE.p < 0 else OUTPUTS[q])
            ck = s_char[q] if SHAPE.char < 0 else SHAPE.char
            if ck != 0:  # through the characteristic: noise and steps in volts
                v = _to_volts(v, q, ck, s_coef, s_xmin, s_xmax, s_unit)
            if noisy:
                v += draws[row + q] * stds[q]
            ybuf[slot, q] = v
        if SHAPE.quantized != 0:  # (the general kernel loops over the quantized ones)
            for q in quantized:
                qq = s_quant[q]
                ybuf[slot, q] = np.round(ybuf[slot, q] / qq) * qq
        for q in range(p):
            v = ybuf[slot, q]
            ck = s_char[q] if SHAPE.char < 0 else SHAPE.char
            if ck != 0:
                v = _to_position(v, q, ck, s_coef, s_dcoef, s_unit, s_xmin, s_xmax, s_grid,
                                 s_table)
            if v < s_low[q]:
                v = s_low[q]
            if v > s_high[q]:
                v = s_high[q]
            ybuf[slot, q] = v
        ys = 0
        if k >= meas_delay:
            ys = slot + 1 if slot < meas_delay else 0
        if has_est and SHAPE.p < 0:
            estimate(Ae, Be, Le, ce, xh, xhn, u_prev, ybuf, ys, outputs)
        elif has_est:  # the outputs' indices as constants: every read at a fixed place
            estimate(Ae, Be, Le, ce, xh, xhn, u_prev, ybuf, ys, EVERY_OUTPUT)
        # controller input: the true state (0), the estimate (1) or the measurements (2)
        for i in range(nw - 1):
            r = meas_idx[i] if SHAPE.nw < 0 else MEASURED[i]
            if meas_src == 0:
                wv[i] = get_at(x, r) - w0[i]
            elif meas_src == 1:
                wv[i] = xh[r] - w0[i]
            else:
                wv[i] = ybuf[ys, r] - w0[i]
        wv[nw - 1] = ref[k] - w0[nw - 1]
        if k == 0 and has_fc:  # states set from the first sample
            first_sample(xc, Fc, wv)
        controller_output(xc, wv, u0c, Cc, Dc, cu_min, cu_max, v_raw, u_sat)
        for i in range(m):
            u[i] = u_sat[i]
        if SHAPE.act_quant != 0:  # (the general kernel loops over the inputs set in steps)
            for i in actuated:  # the actuator's quantum, when it has one
                u[i] = np.round(u[i] / a_quant) * a_quant
        for i in range(m):
            u[i] = min(max(u[i], a_min[i]), a_max[i])
        controller_update(xc, xcn, wv, Ac, Bc, Cc, Bs, u0c, windup, has_bs, v_raw, u_sat,
                          cu_min, cu_max)
        out_slot = in_slot + 1 if in_slot < ctrl_delay else 0
        for i in range(m):
            ubuf[in_slot, i] = u[i]
            ua = ubuf[out_slot, i] if ctrl_delay > 0 else u[i]
            # a kernel without input disturbances adds the +0.0 their records hold (the
            # same operation: -0.0 + 0.0 is +0.0), not a load
            up[i] = ua + du[k, i] if SHAPE.offset != 0 else ua + 0.0
            u_prev[i] = ua
        for i in range(m):
            U0[k, i] = u_prev[i]
        if rec_x:
            for i in range(n):
                X0[k, i] = get_at(x, i)
        if rec_y:
            for q in range(p):
                Y0[k, q] = ybuf[slot, q]
        if rec_xh:
            for i in range(n):
                XH0[k, i] = xh[i]
        # RK4 over one sample, input held, contact after each step
        dvk = dv[0, k] if SHAPE.pushed != 0 else 0.0  # (as for du: the records' +0.0)
        x, c = rk4_contact(kind, th, x, input_tuple(kind, up), iv, dvk, h, substeps, ip,
                           lo, hi)
        slot = slot + 1 if slot < meas_delay else 0
        in_slot = out_slot
        k += 1
        probe = 0.0
        for i in range(n):
            probe += get_at(x, i) * 0.0  # NaN unless every state is finite
        if probe == probe and c == 0 and contact[0] == 0:
            continue
        if lane_events(0, probe == probe, c, k - 1, t + Ts, ev_t, ev_code, n_ev, status,
                       contact, since, stop_on_loss, loss_steps):
            k_end[0] = k
            break
    mask, starts, stops, held, j_min, j_max, lo_tol, hi_tol, numbers = judged
    if numbers.size > 0 and rec_x and k_end[0] == steps:
        lane_numbers(X0[:, ip], U0, ref, steps, mask, starts, stops, held, j_min, j_max,
                     lo_tol, hi_tol, Ts, numbers)


_SPECIALISED: dict = {}
_INLINED: dict = {}


def _inlined_form_kernels() -> dict:
    """The form kernels a specialised ``run_one`` calls: the same functions compiled inline
    into its numba IR (``inline="always"``), so that LLVM meets their loops with the loop's
    sizes already constants and unrolls them whole (inlined by LLVM, they come optimised
    for unknown sizes: a remainder loop left, and the vectors in memory; 0.05 ms of the 10 s
    run)."""
    if not _INLINED:
        import maglab.linear.form_kernels as kernels

        options = {k: v for k, v in kernels.OPTIONS.items() if k != "forceinline"}
        _INLINED.update({name: njit(inline="always", **options)(getattr(kernels, name).py_func)
                         for name in ("estimate", "first_sample", "controller_output",
                                      "controller_update")})
    return _INLINED


def run_packed(kind, floats, ints, flags, meta, out, rng, noisy, numbers):  # pragma: no cover
    """The specialised kernel's entry (compiled per shape by :func:`specialised_run_one`,
    with its ``UNPACK`` and ``RUN``): :func:`run_one` on ``((plant, sensors, estimator,
    controller, actuator, run), judged)`` packed by :func:`maglab.sim.packed_records.pack`
    (``floats, ints, flags, meta``), the run's outputs ``out`` (a ``LoopOutputs``) and
    ``numbers`` (the verdict's, as ``judged``'s last entry). The call unboxes 17 arrays, not
    62: after a collection it cost 80-100 us more with them all."""
    records, judged = UNPACK(floats, ints, flags, meta)  # noqa: F821 (the compiled copy's)
    pl, se, es, co, ac, ru = records
    RUN(kind, KernelInputs(pl, se, es, co, ac, ru, out), rng, noisy,  # noqa: F821
        judged + (numbers,))


def specialised_run_one(shape: LoopShape, outputs: tuple[int, ...],
                        measured: tuple[int, ...], records: tuple):
    """:func:`run_one` compiled with ``shape`` (a :func:`loop_shape`), ``outputs`` (the state
    index each output reads) and ``measured`` (the entry each of the controller's measured
    signals reads: ``ControllerInputs.index``) as constants, behind :func:`run_packed` for
    records of the :func:`maglab.sim.packed_records.layout` ``records``: the same source and
    operations (the same run, to the last bit; ``tests/test_sim_specialised.py``), its matrix
    products unrolled, its vectors in registers, and the options its loop has not compiled
    out (the 10 s LQI + KF run: see ``benchmarks/bench_sim.py``). One compile per shape (5-10
    s), kept in numba's disk cache under a name of its own (``run_packed_<hash>``) and in
    this process."""
    key = (LoopShape(*(int(v) for v in shape)), tuple(int(i) for i in outputs),
           tuple(int(i) for i in measured), records)
    found = _SPECIALISED.get(key)
    if found is not None:
        return found
    tag = hashlib.sha256(repr(key).encode()).hexdigest()[:16]
    base = run_one.py_func
    # (an empty tuple cannot be indexed in compiled code: a loop without outputs or measured
    # signals never reads them)
    constants = dict(base.__globals__, SHAPE=key[0], OUTPUTS=key[1] or (0,),
                     EVERY_OUTPUT=tuple(range(len(key[1]))) or (0,), MEASURED=key[2] or (0,),
                     **_inlined_form_kernels())
    py = types.FunctionType(base.__code__, constants, base.__name__, base.__defaults__)
    py.__qualname__ = f"run_one_{tag}"
    py.__doc__ = base.__doc__
    entry = types.FunctionType(run_packed.__code__,
                               dict(run_packed.__globals__, UNPACK=unpacker(records),
                                    RUN=njit(nogil=True, error_model="numpy")(py)),
                               run_packed.__name__)
    entry.__qualname__ = f"run_packed_{tag}"
    entry.__doc__ = run_packed.__doc__
    if len(_SPECIALISED) >= 64:  # a sweep over many shapes: the disk cache keeps them
        _SPECIALISED.clear()
    _SPECIALISED[key] = compiled = njit(cache=True, nogil=True, error_model="numpy")(entry)
    return compiled
