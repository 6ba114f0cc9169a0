"""Synthetic measurements made by simulating a preset, for the identification round trips.

Each generator reproduces one experiment of the seeds on a known plant, with seeded Gaussian
measurement noise (``rng`` is a :class:`numpy.random.Generator`), and returns the data in the
same form as the real files, with the true parameters in ``meta["truth"]``. The dynamics are
integrated with :func:`scipy.integrate.solve_ivp` at tight tolerances: steps and square waves
one segment of constant input at a time, so that inputs switch exactly at sample instants as on
the rig; the force ramp as a continuous ramp with events for lift-off and landing.

None of these experiments needs a controller: current steps and ramps with the ball resting on
a platform, static calibrations, and steady operating points (the levitated state itself,
as a closed-loop log would record it once settled).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
from scipy.integrate import solve_ivp

from maglab.errors import ParameterError
from maglab.ident.data import SIGNAL_UNITS, ExperimentData, SensorCalibration
from maglab.plants.agh import AghParams, AghPlant
from maglab.plants.inteco import IntecoParams, IntecoPlant
from maglab.plants.sensors import PolynomialPositionSensor

__all__ = [
    "sensor_calibration",
    "noise_record",
    "pwm_points",
    "current_steps",
    "force_ramp",
    "levitation_log",
    "agh_ac_measurements",
    "agh_steady_currents",
    "agh_current_gain_points",
    "agh_current_response",
]

_TOL = {"rtol": 1e-9, "atol": 1e-12}


def _check_rng(rng) -> np.random.Generator:
    if not isinstance(rng, np.random.Generator):
        raise ParameterError(f"rng must be a numpy.random.Generator, got {type(rng).__name__}")
    return rng


def _inductance_truth(p: IntecoParams) -> dict[str, float]:
    return {k: getattr(p, k) for k in ("L0", "az", "Lz", "aI", "bI", "LI")}


# ---------------------------------------------------------------------- static experiments
def sensor_calibration(sensor: PolynomialPositionSensor, positions, *, noise: float,
                       rng: np.random.Generator) -> SensorCalibration:
    """Calibration points of ``sensor`` at ``positions`` [m] with voltage noise ``noise`` [V]."""
    rng = _check_rng(rng)
    x = np.asarray(positions, dtype=float)
    v = sensor.voltage(x) + noise * rng.standard_normal(x.shape)
    return SensorCalibration(distance=x, voltage=v, source="synthetic sensor calibration")


def noise_record(levels: Mapping[str, tuple[float, float]], *, n: int = 4001, Ts: float = 5e-3,
                 rng: np.random.Generator) -> ExperimentData:
    """A rest record: each signal ``name -> (mean, std)`` plus white Gaussian noise."""
    rng = _check_rng(rng)
    t = np.arange(n) * Ts
    sig = {k: m + s * rng.standard_normal(n) for k, (m, s) in levels.items()}
    return ExperimentData(time=t, signals=sig, units={k: SIGNAL_UNITS[k] for k in sig},
                          source="synthetic noise record", kind="synthetic",
                          meta={"truth": {k: s for k, (_, s) in levels.items()}})


def pwm_points(params: IntecoParams, U, *, noise: float,
               rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Multimeter readings of eq. (13) at duty cycles ``U`` with noise ``noise`` [V]."""
    rng = _check_rng(rng)
    U = np.asarray(U, dtype=float)
    return U, params.voltage(U) + noise * rng.standard_normal(U.shape)


# ---------------------------------------------------------------------- current steps
def _current_rate(p: IntecoParams, z: float, model: str):
    def rate(_t, y, V):
        I = y[0]
        L = p.inductance_upper(z, I)
        if model == "flux":  # eq. (31): (L + I dL/dI) I' = V - R I
            d1, _, _ = p.L_current_derivatives(I)
            L = L + I * d1
        return [(V - p.R * I) / L]

    return rate


def current_steps(
    params: IntecoParams,
    *,
    z: float,
    levels: Sequence[float] = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0),
    hold: float = 1.0,
    Ts: float = 5e-3,
    noise_I: float = 6.5e-3,
    noise_z: float = 2.7e-5,
    model: str = "reduced",
    rng: np.random.Generator,
) -> ExperimentData:
    """Current steps with the ball held at ``z`` (seed 001 section 4.4), like ``inductance/*``.

    The duty cycle alternates 0 -> level -> 0 for each level, ``hold`` seconds each, starting
    with ``hold`` seconds at 0. The coil follows ``L(z, I) I' = V(U) - R I`` (``model=
    "reduced"``, eq. 14) or ``(L + I dL/dI) I' = V - R I`` (``"flux"``, eq. 31).
    """
    rng = _check_rng(rng)
    if model not in ("reduced", "flux"):
        raise ParameterError(f"model must be 'reduced' or 'flux', got {model!r}")
    per = int(round(hold / Ts))
    seq = [0.0]
    for lv in levels:
        seq += [float(lv), 0.0]
    U = np.repeat(seq, per)
    n = U.size + 1
    t = np.arange(n) * Ts
    U = np.concatenate([U, [0.0]])
    rate = _current_rate(params, z, model)
    I = np.empty(n)
    I[0] = params.idle_current
    for k in range(len(seq)):
        a, b = k * per, (k + 1) * per
        V = float(params.voltage(seq[k]))
        sol = solve_ivp(rate, (t[a], t[b]), [I[a]], t_eval=t[a: b + 1], args=(V,),
                        method="LSODA", **_TOL)
        I[a: b + 1] = sol.y[0]
    meas = {
        "z": z + noise_z * rng.standard_normal(n),
        "v": 1e-3 * rng.standard_normal(n),
        "I1": I + noise_I * rng.standard_normal(n),
        "I2": params.idle_current + noise_I * rng.standard_normal(n),
        "U1": U,
        "U2": np.zeros(n),
    }
    return ExperimentData(time=t, signals=meas, units={k: SIGNAL_UNITS[k] for k in meas},
                          source=f"synthetic current steps at z = {z * 1e3:.3g} mm",
                          kind="synthetic", meta={"truth": _inductance_truth(params), "z": z})


# ---------------------------------------------------------------------- levitation onset
def force_ramp(
    params: IntecoParams,
    *,
    z0: float,
    duration: float = 10.0,
    U_end: float = 1.0,
    Ts: float = 5e-3,
    z_coil: float = 0.3e-3,
    noise_I: float = 6.5e-3,
    noise_z: float = 2.7e-5,
    model: str = "reduced",
    rng: np.random.Generator,
) -> ExperimentData:
    """The levitation-onset test of seed 001 section 4.5, like ``force/*``.

    The ball rests on a platform at ``z0``; the duty cycle ramps from 0 to ``U_end`` over
    ``duration``. While the magnetic force is below the weight the ball stays (only the
    current evolves); from the instant they balance it moves under the preset's dynamics
    (``IntecoPlant(params, model=model)``) until it reaches the coil at ``z_coil``, where it
    stays. ``meta["onset"]`` holds the true onset time and current.
    """
    rng = _check_rng(rng)
    plant = IntecoPlant(params=params, model=model)
    n = int(round(duration / Ts)) + 1
    t = np.arange(n) * Ts

    def U_of(tt):  # the ramp, continuous (the rig's 5 ms staircase lags it by 2.5 ms)
        return min(max(U_end * tt / duration, 0.0), U_end)

    def held(tt, y, z_at):
        return [plant.f(np.array([z_at, 0.0, y[0]]), [U_of(tt)])[2]]

    def lift(tt, y, _z_at):  # net downward acceleration at rest; lift-off when it reaches zero
        return plant.f(np.array([z0, 0.0, y[0]]), [U_of(tt)])[1]

    lift.terminal, lift.direction = True, -1
    z = np.full(n, z0)
    I = np.empty(n)
    sol = solve_ivp(held, (0.0, t[-1]), [params.idle_current], args=(z0,), events=lift,
                    dense_output=True, **_TOL)
    if sol.status != 1:
        raise ParameterError(f"the ramp to U = {U_end} does not lift the ball from "
                             f"z0 = {z0 * 1e3:.3g} mm")
    t_on, I_on = float(sol.t_events[0][0]), float(sol.y_events[0][0][0])
    k = int(np.searchsorted(t, t_on, side="right"))  # first sample after the onset
    I[:k] = sol.sol(t[:k])[0]

    def hit(tt, x):
        return x[0] - z_coil

    hit.terminal, hit.direction = True, -1
    fly = solve_ivp(lambda tt, x: plant.f(x, [U_of(tt)]), (t_on, t[-1]), [z0, 0.0, I_on],
                    events=hit, dense_output=True, **_TOL)
    t_land = float(fly.t_events[0][0]) if fly.status == 1 else t[-1] + 1.0
    m = int(np.searchsorted(t, t_land, side="right"))
    xs = fly.sol(t[k:m])
    z[k:m], I[k:m] = xs[0], xs[2]
    if m < n:  # stuck at the coil
        stay = solve_ivp(held, (t_land, t[-1]), [float(fly.y_events[0][0][2])],
                         args=(z_coil,), dense_output=True, **_TOL)
        z[m:] = z_coil
        I[m:] = stay.sol(t[m:])[0]
    onset = (t_on, I_on)
    U = np.array([U_of(tt) for tt in t])
    meas = {
        "z": z + noise_z * rng.standard_normal(n),
        "v": np.gradient(z, t) + 1e-3 * rng.standard_normal(n),
        "I1": I + noise_I * rng.standard_normal(n),
        "I2": params.idle_current + noise_I * rng.standard_normal(n),
        "U1": U,
        "U2": np.zeros(n),
    }
    return ExperimentData(time=t, signals=meas, units={k_: SIGNAL_UNITS[k_] for k_ in meas},
                          source=f"synthetic force ramp at z0 = {z0 * 1e3:.3g} mm",
                          kind="synthetic",
                          meta={"truth": {"Lz": params.Lz, "az": params.az}, "z0": z0,
                                "onset": {"time": onset[0], "I": onset[1]}})


# ---------------------------------------------------------------------- active levitation
def levitation_log(
    params: IntecoParams,
    references: Sequence[float],
    *,
    plateau: float = 3.0,
    Ts: float = 1e-3,
    noise_z: float = 2.7e-5,
    noise_I: float = 6.5e-3,
    rng: np.random.Generator,
) -> ExperimentData:
    """A settled closed-loop log: the ball held at each reference for ``plateau`` seconds.

    Position and currents are the equilibrium of eqs (26)-(27) (``IntecoPlant.holding_current``,
    lower coil at idle) plus white sensor noise; names as in a ``logouts`` file.
    """
    rng = _check_rng(rng)
    plant = IntecoPlant(params=params)
    per = int(round(plateau / Ts))
    r = np.repeat(np.asarray(references, dtype=float), per)
    n = r.size
    t = np.arange(n) * Ts
    I1 = plant.holding_current(r)
    I2 = np.full(n, params.idle_current)
    sig = {
        "r": r,
        "z": r + noise_z * rng.standard_normal(n),
        "I1": I1 + noise_I * rng.standard_normal(n),
        "I2": I2 + noise_I * rng.standard_normal(n),
        "U1": params.duty_for_voltage(params.R * I1),
    }
    return ExperimentData(time=t, signals=sig, units={k: SIGNAL_UNITS[k] for k in sig},
                          source="synthetic levitation log", kind="synthetic",
                          meta={"truth": {"Lz": params.Lz, "az": params.az}})


# ---------------------------------------------------------------------- AGH (seed 000)
def agh_ac_measurements(
    params: AghParams,
    x,
    *,
    U_rms: float = 10.0,
    R: float = 3.2,
    omega: float = 314.0,
    noise: float = 2e-3,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Open-circuit AC readings (Fig. 4.6): ``(x, U, I)`` with relative noise ``noise`` on the
    voltmeter and the ammeter. ``I = U / sqrt(R^2 + (omega L(x))^2)``."""
    rng = _check_rng(rng)
    x = np.asarray(x, dtype=float)
    L = params.inductance(x)
    I = U_rms / np.sqrt(R**2 + (omega * L) ** 2)
    U_read = U_rms * (1.0 + noise * rng.standard_normal(x.shape))
    I_read = I * (1.0 + noise * rng.standard_normal(x.shape))
    return x, U_read, I_read


def agh_steady_currents(params: AghParams, x, *, noise: float = 2e-3,
                        rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Steady holding currents (eq. 3.16) at positions ``x`` with current noise [A]."""
    rng = _check_rng(rng)
    x = np.asarray(x, dtype=float)
    I = AghPlant(params).holding_current(x)
    return x, I + noise * rng.standard_normal(x.shape)


def agh_current_gain_points(params: AghParams, u, *, noise: float = 1e-3,
                            rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Steady currents ``k (u + uc)`` (eq. 4.4) at control voltages ``u`` with noise [A]."""
    rng = _check_rng(rng)
    u = np.asarray(u, dtype=float)
    return u, params.k * (u + params.uc) + noise * rng.standard_normal(u.shape)


def agh_current_response(
    params: AghParams,
    *,
    duration: float = 0.5,
    Ts: float = 1e-3,
    frequency: float = 20.0,
    u_low: float = 1.0,
    u_high: float = 3.0,
    noise: float = 3e-3,
    rng: np.random.Generator,
) -> ExperimentData:
    """Current response to a square control wave (Fig. 4.5: 20 Hz), eq. (3.9) integrated."""
    rng = _check_rng(rng)
    n = int(round(duration / Ts)) + 1
    t = np.arange(n) * Ts
    u = np.where((np.floor(t * frequency * 2) % 2) == 0, u_high, u_low)
    x = np.empty(n)
    x[0] = params.k * (u_low + params.uc)

    def rate(_t, y, uu):
        return [(-y[0] + params.k * (uu + params.uc)) / params.T]

    edges = np.unique(np.concatenate([[0], np.flatnonzero(np.diff(u) != 0) + 1, [n - 1]]))
    for a, b in zip(edges[:-1], edges[1:], strict=True):  # u constant on [t_a, t_b)
        sol = solve_ivp(rate, (t[a], t[b]), [x[a]], args=(u[a],), t_eval=t[a: b + 1], **_TOL)
        x[a: b + 1] = sol.y[0]
    sig = {"u": u, "x3": x + noise * rng.standard_normal(n)}
    return ExperimentData(time=t, signals=sig, units={"u": "V", "x3": "A"},
                          source="synthetic AGH current response", kind="synthetic",
                          meta={"truth": {"T": params.T, "K": params.k, "u0": params.uc}})
