"""Performance metrics of a closed-loop run (SI units).

Errors are ``e = r - z`` at the samples. Step metrics (overshoot, rise and settling time) are
taken on the last reference change when the reference is then held for at least 0.5 s (the
last step of a staircase, the step of ``step``); for smooth or fast-stepped references (sines)
they are ``nan``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["tracking_metrics"]


def _last_step(t: np.ndarray, r: np.ndarray, *, hold: float = 0.5) -> int | None:
    """Index of the last reference step when the reference is then held for ``hold`` [s] to
    the end (a staircase or a step); ``None`` for smooth or fast-stepped references."""
    changes = np.flatnonzero(np.abs(np.diff(r)) > 1e-12)
    if changes.size == 0:
        return None
    k = int(changes[-1] + 1)
    return k if t[-1] - t[k] >= hold else None


def tracking_metrics(t, position, reference, u, *, u_min=None, u_max=None, settle_band=0.02,
                     solve_times=None) -> dict:
    """Metrics of a run.

    Parameters
    ----------
    t : (N,) sample times [s]
    position : (N,) controlled position [m]
    reference : (N,) position reference [m]
    u : (N, m) applied inputs
    u_min, u_max : (m,) input bounds, for the time in saturation
    settle_band : settling band as a fraction of the last step's size

    Returns
    -------
    dict with ``rms_error``, ``iae``, ``ise``, ``itae``, ``max_abs_error``, ``overshoot``
    (fraction of the step), ``rise_time``, ``settling_time`` (after the last step),
    ``steady_state_error`` (mean error over the last 10 % of the last step), ``control_rms``,
    ``control_total_variation``, ``saturation_fraction`` and, for MPC, solve-time statistics.
    """
    t = np.asarray(t, dtype=float)
    z = np.asarray(position, dtype=float)
    r = np.asarray(reference, dtype=float)
    u = np.asarray(u, dtype=float).reshape(len(t), -1)
    e = r - z
    dt = np.diff(t, append=t[-1] + (t[1] - t[0] if t.size > 1 else 0.0))
    out = {
        "rms_error": float(np.sqrt(np.mean(e**2))),
        "iae": float(np.sum(np.abs(e) * dt)),
        "ise": float(np.sum(e**2 * dt)),
        "itae": float(np.sum((t - t[0]) * np.abs(e) * dt)),
        "max_abs_error": float(np.max(np.abs(e))),
        "control_rms": float(np.sqrt(np.mean(u**2))),
        "control_total_variation": float(np.sum(np.abs(np.diff(u, axis=0)))),
    }
    if u_min is not None and u_max is not None:
        sat = (u <= np.asarray(u_min) + 1e-12) | (u >= np.asarray(u_max) - 1e-12)
        out["saturation_fraction"] = float(np.mean(np.any(sat, axis=1)))
    k = _last_step(t, r)
    nan = float("nan")
    if k is None:
        out.update(overshoot=nan, rise_time=nan, settling_time=nan)
        tail = slice(int(0.9 * len(t)), None)
    else:
        r0, r1 = r[k - 1], r[k]
        step = r1 - r0
        seg_t, seg_z = t[k:] - t[k], z[k:]
        progress = (seg_z - r0) / step
        over = float(max(0.0, np.max(progress) - 1.0))
        above10 = np.flatnonzero(progress >= 0.1)
        above90 = np.flatnonzero(progress >= 0.9)
        rise = (seg_t[above90[0]] - seg_t[above10[0]]) if above10.size and above90.size else nan
        outside = np.flatnonzero(np.abs(seg_z - r1) > settle_band * abs(step))
        if outside.size == 0:
            settling = 0.0
        elif outside[-1] + 1 < seg_t.size:
            settling = float(seg_t[outside[-1] + 1])
        else:
            settling = nan
        out.update(overshoot=over, rise_time=float(rise), settling_time=settling)
        tail = slice(k + int(0.9 * (len(t) - k)), None)
    out["steady_state_error"] = float(np.mean(e[tail]))
    if solve_times is not None and len(solve_times):
        st = np.asarray(solve_times, dtype=float)
        out.update(solve_time_median=float(np.median(st)), solve_time_p99=float(
            np.percentile(st, 99)), solve_time_max=float(np.max(st)))
    return out
