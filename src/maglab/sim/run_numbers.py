"""The numbers of runs in one compiled pass each: metrics and the verdict's window numbers.

:func:`run_numbers` reads each run's position error and inputs once (numba, without the GIL,
so a batch's worker threads reduce their chunks in parallel) and gives the columns
:data:`COLUMNS`: over the samples the run lasted, the metrics of
:func:`maglab.sim.metrics.tracking_metrics` that need no step (same definitions), and over the
judged window of :mod:`maglab.sim.verdict` (which decides the status from them) its numbers.
"""

from __future__ import annotations

import numpy as np
from numba import njit

import maglab._numba_cache  # noqa: F401 (numba's cache folder, before anything compiles)

__all__ = ["COLUMNS", "run_numbers", "lane_numbers", "window_arrays", "bound_tolerances"]

#: Columns of :func:`run_numbers`, in order.
COLUMNS = ("length_s", "rms_error", "max_abs_error", "iae", "control_rms",
           "saturation_fraction", "final_error_m", "tracking_error_m", "oscillation_m",
           "saturation_share", "bang_bang", "judged_samples")


@njit(nogil=True, error_model="numpy")
def lane_numbers(P, U, ref, k, mask, starts, stops, held, u_min, u_max, lo_tol, hi_tol, Ts,
                 out):  # pragma: no cover (compiled)
    """:data:`COLUMNS` of one run into ``out (len(COLUMNS),)``: positions ``P (N,)`` [m],
    inputs ``U (N, m)``, reference ``ref (N,)`` [m], ``k`` the samples the run lasted (the
    metrics' span), the judged window's ``mask (N,)`` and parts (``starts``, ``stops``,
    ``held``), the input bounds ``u_min``, ``u_max (m,)`` and the tolerances at which an
    input counts as at a bound in the window; ``Ts`` [s]. :func:`run_numbers` runs it per
    lane, the single run's loop (:func:`maglab.sim.one_lane.run_one`) on its records."""
    N = P.size
    m = U.shape[1]
    parts = starts.size
    k = min(k, N)
    s2 = 0.0
    mx = 0.0
    sa = 0.0
    u2 = 0.0
    nsat = 0
    # the judged window (over the whole record: a run that stopped early holds its last
    # values, and its status is the engine's anyway), in the same pass
    tw = 0.0
    judged = 0
    wsat = 0
    lo_hit = 0  # bit c: input c at its lower bound in the window
    hi_hit = 0
    for j in range(N):
        e = ref[j] - P[j]
        if j < k:
            s2 += e * e
            a = abs(e)
            if a > mx:
                mx = a
            sa += a
            sat = False
            for c in range(m):
                u = U[j, c]
                u2 += u * u
                if u <= u_min[c] + 1e-12 or u >= u_max[c] - 1e-12:
                    sat = True
            if sat:
                nsat += 1
        if mask[j]:
            tw += e * e
            judged += 1
            sat = False
            for c in range(m):
                u = U[j, c]
                if u <= u_min[c] + lo_tol[c]:
                    lo_hit |= 1 << c
                    sat = True
                if u >= u_max[c] - hi_tol[c]:
                    hi_hit |= 1 << c
                    sat = True
            if sat:
                wsat += 1
    count = max(k, 1)
    out[0] = k * Ts
    out[1] = np.sqrt(s2 / count)
    out[2] = mx
    out[3] = sa * Ts
    out[4] = np.sqrt(u2 / (count * m))
    out[5] = nsat / count
    both = (lo_hit & hi_hit) != 0
    osc = 0.0
    for q in range(parts):  # the second half of each held part: a swing that lasts
        if not held[q]:
            continue
        a = (starts[q] + stops[q]) // 2
        lo_e = np.inf
        hi_e = -np.inf
        for j in range(a, stops[q]):
            e = ref[j] - P[j]
            lo_e = min(lo_e, e)
            hi_e = max(hi_e, e)
        if stops[q] > a and hi_e - lo_e > osc:
            osc = hi_e - lo_e
    final = np.nan
    if parts > 0 and held[parts - 1]:
        s = 0.0
        for j in range(starts[parts - 1], stops[parts - 1]):
            s += ref[j] - P[j]
        final = abs(s / (stops[parts - 1] - starts[parts - 1]))
    out[6] = final
    out[7] = np.sqrt(tw / judged) if judged else 0.0
    out[8] = osc
    out[9] = wsat / judged if judged else 0.0
    out[10] = 1.0 if both else 0.0
    out[11] = judged


@njit(cache=True, nogil=True, error_model="numpy")
def _kernel(P, U, ref, k_end, mask, starts, stops, held, u_min, u_max, lo_tol, hi_tol, Ts,
            out):  # pragma: no cover (compiled)
    for i in range(P.shape[0]):
        lane_numbers(P[i], U[i], ref, k_end[i], mask, starts, stops, held, u_min[i], u_max[i],
                     lo_tol[i], hi_tol[i], Ts, out[i])


def bound_tolerances(u_min, u_max) -> np.ndarray:
    """How near an input must come to a bound ``(..., m)`` to count as at it in the judged
    window: 1e-9 of the span (of 1 where the span is smaller or unbounded)."""
    span = np.asarray(u_max, dtype=float) - np.asarray(u_min, dtype=float)
    return 1e-9 * np.maximum(np.where(np.isfinite(span), np.abs(span), 1.0), 1.0)


def run_numbers(window, positions, inputs, reference, u_min, u_max, *, Ts: float,
                lengths=None) -> np.ndarray:
    """``(L, len(COLUMNS))``: the numbers of ``L`` runs.

    Parameters
    ----------
    window : :class:`maglab.sim.verdict.JudgedWindow` of the reference
    positions : (L, N) [m]; inputs : (L, N, m); reference : (N,) [m]
    u_min, u_max : (L, m) or (m,) input bounds
    Ts : sample period [s]
    lengths : (L,) samples each run lasted (default ``N``): the metrics' span
    """
    P = np.ascontiguousarray(np.atleast_2d(np.asarray(positions, dtype=float)))
    L, N = P.shape
    U = np.ascontiguousarray(np.asarray(inputs, dtype=float).reshape(L, N, -1))
    m = U.shape[2]
    lo = np.ascontiguousarray(np.broadcast_to(np.asarray(u_min, dtype=float), (L, m)))
    hi = np.ascontiguousarray(np.broadcast_to(np.asarray(u_max, dtype=float), (L, m)))
    tol = bound_tolerances(lo, hi)
    k_end = (np.full(L, N, dtype=np.int64) if lengths is None
             else np.ascontiguousarray(lengths, dtype=np.int64))
    mask, starts, stops, held = window_arrays(window, N)
    out = np.empty((L, len(COLUMNS)))
    _kernel(P, U, np.ascontiguousarray(reference, dtype=float)[:N], k_end, mask, starts, stops,
            held, lo, hi, tol, tol, float(Ts), out)
    return out


_WINDOWS: dict = {}


def window_arrays(window, N: int):
    """``(mask, starts, stops, held)`` of the window's parts within ``N`` samples, as the
    kernel reads them; remembered per window object (a run's window is itself remembered per
    reference; the entry holds the window, so its id stays its own; the kernel only reads)."""
    held_entry = _WINDOWS.get((id(window), N))
    if held_entry is not None and held_entry[0] is window:
        return held_entry[1]
    parts = np.array([(a, b, h) for a, b, h in window.parts if b <= N],
                     dtype=np.int64).reshape(-1, 3)
    arrays = (np.ascontiguousarray(window.mask[:N]), np.ascontiguousarray(parts[:, 0]),
              np.ascontiguousarray(parts[:, 1]), np.ascontiguousarray(parts[:, 2] != 0))
    if len(_WINDOWS) >= 64:
        _WINDOWS.clear()
    _WINDOWS[(id(window), N)] = (window, arrays)
    return arrays
