"""Procedure 4: coil inductance from current steps with the ball held (seed 001 section 4.4).

Step 1, eq. (32): with the ball fixed at ``z*`` the duty cycle steps from ``U0`` to ``U1`` and the
current rises as in an RL circuit of constant inductance,

    I(t) = V1/R - (V1 - V0)/R exp(-R t / L),

with ``V = V(U)`` of eq. (13). One least-squares fit of ``L`` per step gives a point
``L(z*, I*)``, ``I*`` the current level of the step. As in the authors' script, the fit window
is 0.3 s from the sample where the control changes (that sample is t = 0: the current starts to
move on the next one), ``I(0) = V0/R`` and ``I(inf) = V1/R`` come from the voltage map (option
``steady="voltage"``; ``"fitted"`` frees both levels and reads ``L = R tau``), and ``I*`` is the
mean measured current over the window after its first sixth.

Step 2, eq. (7): ``L(z, I) = L0 + Lz exp(-az z) + LI atan(aI I - bI)`` is fitted to all points
(Table 4, R^2 = 0.961). With this data set, 165 rising steps in 21 files, the fit reproduces
Table 4's ``az``, ``Lz`` and ``R^2`` to 0.2 %. The current-dependent terms (``L0``, ``aI``,
``bI``, ``LI``) are strongly correlated (|r| > 0.98 between ``L0``, ``bI``, ``LI``): they differ
from Table 4 by 10-46 %, with Table 4's values inside their 95 % intervals. Table 4's
"210 points" is the size of the authors' 21 x 10 result array; 45 of its cells are empty (the
files 1.01-1.09 hold 5 steps each).

Table 5's remaining coefficients are step 2 again with ``az`` and ``Lz`` held at the values of
the active-levitation test (procedure 6): ``fit_inductance_model(steps, fixed=...)``.

The eq. (32) model ignores ``dL/dI`` (eq. 31), which the report blames for the misfit at low and
high currents; the synthetic round trip (``maglab.ident.synthetic.current_steps``) shows
the same: steps simulated with ``L(z, I)`` give back the position terms but bias the current
terms. :func:`fit_inductance_transients` (not in the seeds) fits eq. (7) to the transients
directly by simulating the coil with ``L(z, I)`` and recovers all six coefficients on such
data. On the rig's steps it does not beat the two-stage method (``az`` about 122 1/m, ``LI``
slightly negative, against 158 from levitation; residuals 20 mA rms against 6.5 mA of sensor
noise): the rig's transients are not those of an RL circuit with this inductance law, so the
preset uses the report's method.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np

from maglab.errors import DataFormatError, ParameterError
from maglab.ident.data import ExperimentData
from maglab.ident.fit import FitResult, fit_curve, fit_model
from maglab.plants.inteco import IntecoParams

__all__ = [
    "INDUCTANCE_NAMES",
    "StepFit",
    "InductanceFit",
    "find_steps",
    "fit_current_step",
    "fit_current_steps",
    "fit_inductance_model",
    "fit_inductance_transients",
    "inductance_model",
    "TransientInductanceFit",
]

#: Parameters of eq. (7), in the order of Tables 4 and 5.
INDUCTANCE_NAMES = ("L0", "az", "Lz", "aI", "bI", "LI")


def inductance_model(p, z, I) -> np.ndarray:
    """Eq. (7): ``L0 + Lz exp(-az z) + LI atan(aI I - bI)`` [H]; ``p`` maps the names."""
    z = np.asarray(z, dtype=float)
    I = np.asarray(I, dtype=float)
    return p["L0"] + p["Lz"] * np.exp(-p["az"] * z) + p["LI"] * np.arctan(p["aI"] * I - p["bI"])


@dataclass(frozen=True)
class StepFit:
    """Eq. (32) fitted to one current step.

    Attributes
    ----------
    source : str
        File of the record.
    index : int
        Sample at which the control changes (t = 0 of the fit).
    z, z_std : float
        Mean and standard deviation of the ball position over the record [m].
    I : float
        Current level of the step [A].
    L, L_stderr : float
        Fitted inductance [H] and its standard error.
    U0, U1 : float
        Duty cycles before and after the step.
    fit : FitResult
        The per-step fit (parameter ``L``, or ``L``, ``I0``, ``Iinf`` with ``steady="fitted"``).
    time : np.ndarray
        Time from the step [s] of the fitted samples.
    """

    source: str
    index: int
    z: float
    z_std: float
    I: float
    L: float
    L_stderr: float
    U0: float
    U1: float
    fit: FitResult
    time: np.ndarray

    def as_dict(self) -> dict:
        return {"source": self.source, "index": self.index, "z": self.z, "I": self.I,
                "L": self.L, "L_stderr": self.L_stderr, "U0": self.U0, "U1": self.U1,
                "r2": self.fit.r2}


def find_steps(U, *, edges: str = "rising", min_change: float = 1e-3) -> np.ndarray:
    """Indices ``s`` with ``U[s+1] != U[s]`` (a step of at least ``min_change``).

    ``edges`` selects ``"rising"``, ``"falling"`` or ``"both"``.
    """
    U = np.asarray(U, dtype=float)
    d = np.diff(U)
    if edges == "rising":
        sel = d > min_change
    elif edges == "falling":
        sel = d < -min_change
    elif edges == "both":
        sel = np.abs(d) > min_change
    else:
        raise ParameterError(f"edges must be 'rising', 'falling' or 'both', got {edges!r}")
    return np.flatnonzero(sel)


def fit_current_step(
    data: ExperimentData,
    index: int,
    *,
    params: IntecoParams | None = None,
    window: float = 0.3,
    steady: str = "voltage",
    level_from: float = 1.0 / 6.0,
    coil: int = 1,
    level: float = 0.95,
) -> StepFit:
    """Fit eq. (32) to the step of ``data`` at sample ``index`` (see the module docstring).

    Parameters
    ----------
    params : IntecoParams
        Supplies ``R`` and the voltage map of eq. (13) (default: the report's values).
    window : float
        Length of the fitted transient [s].
    steady : {"voltage", "fitted"}
        Initial and final currents from ``V(U)/R`` (eq. 32) or fitted freely.
    """
    p = params or IntecoParams()
    Iname, Uname = f"I{coil}", f"U{coil}"
    data.require("z", Iname, Uname)
    t, I, U = data.time, data[Iname], data[Uname]
    Ts = data.Ts
    n = int(round(window / Ts))
    s = int(index)
    if not (0 <= s and s + n + 1 < t.size):
        raise DataFormatError(
            f"{data.source}: step at sample {s} leaves fewer than {n} samples ({window} s) "
            "for the fit"
        )
    # the control changes at sample s+1, which is t = 0; the current responds from s+2 on
    tt = t[s + 1: s + n + 2] - t[s + 1]
    ii = I[s + 1: s + n + 2]
    U0, U1 = float(U[s]), float(U[s + 1])
    V0, V1 = float(p.voltage(U0)), float(p.voltage(U1))
    R = p.R
    if steady == "voltage":
        fit = fit_curve(lambda q, x: V1 / R - (V1 - V0) / R * np.exp(-R * x / q["L"]),
                        tt, ii, {"L": 0.1}, bounds={"L": (1e-6, 10.0)}, level=level)
    elif steady == "fitted":
        fit = fit_curve(
            lambda q, x: q["Iinf"] - (q["Iinf"] - q["I0"]) * np.exp(-R * x / q["L"]),
            tt, ii, {"L": 0.1, "I0": float(ii[0]), "Iinf": float(np.mean(ii[-n // 4:]))},
            bounds={"L": (1e-6, 10.0)}, level=level,
        )
    else:
        raise ParameterError(f"steady must be 'voltage' or 'fitted', got {steady!r}")
    z = data["z"]
    k0 = int(np.floor(level_from * ii.size))
    return StepFit(source=data.source, index=s, z=float(np.mean(z)), z_std=float(np.std(z)),
                   I=float(np.mean(ii[k0:])), L=fit["L"], L_stderr=fit.error("L"), U0=U0,
                   U1=U1, fit=fit, time=tt)


def fit_current_steps(
    records: Iterable[ExperimentData],
    *,
    params: IntecoParams | None = None,
    window: float = 0.3,
    steady: str = "voltage",
    edges: str = "rising",
    min_voltage_step: float = 0.1,
    coil: int = 1,
    level: float = 0.95,
) -> tuple[StepFit, ...]:
    """Eq. (32) fitted to every step of every record (rising steps by default, as the
    authors did). Steps whose voltage change is below ``min_voltage_step`` [V] are skipped."""
    p = params or IntecoParams()
    out = []
    for rec in records:
        U = rec[f"U{coil}"]
        V = p.voltage(U)
        for s in find_steps(U, edges=edges):
            if abs(V[s + 1] - V[s]) < min_voltage_step:
                continue
            if s + int(round(window / rec.Ts)) + 2 > rec.n_samples:
                continue
            out.append(fit_current_step(rec, s, params=p, window=window, steady=steady,
                                        coil=coil, level=level))
    if not out:
        raise DataFormatError("no current steps found in the records")
    return tuple(out)


class _FittedInductance:
    """What both L(z, I) fits share: the fitted values, R^2, and the model as a function."""

    @property
    def params(self) -> dict[str, float]:
        return self.fit.params

    @property
    def r2(self) -> float:
        return self.fit.r2

    def __call__(self, z, I) -> np.ndarray:
        """The fitted ``L(z, I)`` [H]."""
        return inductance_model(self.params, z, I)


@dataclass(frozen=True)
class InductanceFit(_FittedInductance):
    """Eq. (7) fitted to ``L(z, I)`` points.

    Attributes
    ----------
    fit : FitResult
        Parameters of eq. (7) (:data:`INDUCTANCE_NAMES`; held ones in ``fit.fixed``).
    z, I, L : np.ndarray
        The points [m], [A], [H], shape ``(n,)``.
    """

    fit: FitResult
    z: np.ndarray
    I: np.ndarray
    L: np.ndarray
    sources: tuple[str, ...] = ()


    def as_dict(self) -> dict:
        return {"n_points": int(self.z.size), "files": sorted(set(self.sources)),
                **self.fit.as_dict()}


def _points(steps) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[str, ...]]:
    if isinstance(steps, tuple) and len(steps) == 3 and not isinstance(steps[0], StepFit):
        z, I, L = (np.asarray(a, dtype=float).ravel() for a in steps)
        return z, I, L, ()
    steps = list(steps)
    if not steps:
        raise DataFormatError("no inductance points to fit")
    return (np.array([s.z for s in steps]), np.array([s.I for s in steps]),
            np.array([s.L for s in steps]), tuple(s.source for s in steps))


_STARTS = (
    {"L0": 0.06, "az": 150.0, "Lz": 0.04, "aI": 5.0, "bI": 1.0, "LI": 0.035},
    {"L0": 0.05, "az": 300.0, "Lz": 0.03, "aI": 2.0, "bI": 0.5, "LI": 0.02},
    {"L0": 0.08, "az": 100.0, "Lz": 0.05, "aI": 10.0, "bI": 3.0, "LI": 0.01},
)


def fit_inductance_model(
    steps: Sequence[StepFit] | tuple[np.ndarray, np.ndarray, np.ndarray],
    *,
    fixed: dict[str, float] | None = None,
    p0: dict[str, float] | None = None,
    level: float = 0.95,
) -> InductanceFit:
    """Fit eq. (7) to per-step inductances (or to arrays ``(z, I, L)``).

    ``fixed`` holds some of :data:`INDUCTANCE_NAMES` (Table 5: ``az`` and ``Lz``). Several
    starting points are tried (the problem has local minima) and the best fit is kept.
    """
    z, I, L, sources = _points(steps)
    fixed = dict(fixed or {})
    unknown = set(fixed) - set(INDUCTANCE_NAMES)
    if unknown:
        raise ParameterError(f"unknown inductance parameter(s) {sorted(unknown)}; allowed: "
                             f"{', '.join(INDUCTANCE_NAMES)}")
    starts = [p0] if p0 is not None else list(_STARTS)
    best = None
    for start in starts:
        free = {k: float(v) for k, v in start.items() if k not in fixed}
        fit = fit_model(lambda p: inductance_model(p, z, I), L, free, fixed=fixed,
                        bounds={"az": (0, np.inf), "Lz": (0, np.inf), "aI": (0, np.inf)},
                        level=level)
        cost = float(np.sum(fit.residuals**2))
        if best is None or cost < best[0]:
            best = (cost, fit)
    return InductanceFit(fit=best[1], z=z, I=I, L=L, sources=sources)


@dataclass(frozen=True)
class TransientInductanceFit(_FittedInductance):
    """Eq. (7) fitted directly to the current transients (grey box, all steps at once).

    Attributes
    ----------
    fit : FitResult
        Parameters of eq. (7); the observations are the measured currents of every step.
    z : np.ndarray
        Ball position of each step [m], shape ``(n_steps,)``.
    V0, V1 : np.ndarray
        Coil voltage before and after each step [V], shape ``(n_steps,)``.
    time : np.ndarray
        Time from the step [s], shape ``(n_samples,)``.
    current : np.ndarray
        Measured currents, shape ``(n_steps, n_samples)``.
    current_model : str
        ``"reduced"`` (eq. 14: ``L I' = V - R I``) or ``"flux"`` (eq. 31:
        ``(L + I dL/dI) I' = V - R I``).
    """

    fit: FitResult
    z: np.ndarray
    V0: np.ndarray
    V1: np.ndarray
    time: np.ndarray
    current: np.ndarray
    current_model: str
    R: float
    sources: tuple[str, ...] = ()


    def simulate(self) -> np.ndarray:
        """Currents of the fitted model for every step, shape of :attr:`current`."""
        return _simulate_steps(self.params, self.z, self.V0, self.V1, self.time, self.R,
                               self.current_model)

    def as_dict(self) -> dict:
        return {"n_steps": int(self.z.size), "current_model": self.current_model,
                "files": sorted(set(self.sources)), **self.fit.as_dict()}


def _simulate_steps(p, z, V0, V1, time, R, current_model, substeps: int = 8) -> np.ndarray:
    """RK4 of the coil current for every step at once, from ``V0 / R`` under ``V1``."""
    n = time.size
    out = np.empty((z.size, n))
    I = V0 / R
    out[:, 0] = I
    Lz_e = p["Lz"] * np.exp(-p["az"] * z)

    def rate(I):
        s = p["aI"] * I - p["bI"]
        L = p["L0"] + Lz_e + p["LI"] * np.arctan(s)
        if current_model == "flux":
            L = L + I * p["LI"] * p["aI"] / (1.0 + s**2)
        return (V1 - R * I) / L

    for k in range(1, n):
        h = (time[k] - time[k - 1]) / substeps
        for _ in range(substeps):
            k1 = rate(I)
            k2 = rate(I + 0.5 * h * k1)
            k3 = rate(I + 0.5 * h * k2)
            k4 = rate(I + h * k3)
            I = I + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[:, k] = I
    return out


def fit_inductance_transients(
    records: Iterable[ExperimentData],
    *,
    params: IntecoParams | None = None,
    window: float = 0.3,
    current_model: str = "reduced",
    edges: str = "rising",
    min_voltage_step: float = 0.1,
    fixed: dict[str, float] | None = None,
    p0: dict[str, float] | None = None,
    level: float = 0.95,
) -> TransientInductanceFit:
    """Fit eq. (7) by simulating every current step with ``L(z, I)`` (not in the seeds).

    Eq. (32) assumes a constant inductance during a step, which biases the current terms of
    eq. (7) (the report's own remark, section 4.4). Here each step is integrated with the
    current-dependent inductance (``current_model="reduced"``: the plant's eq. 14, or
    ``"flux"``: eq. 31) from ``V0 / R`` under ``V1`` and all transients are fitted together;
    the step timing and window are those of :func:`fit_current_step`. The start is the
    two-stage estimate.
    """
    if current_model not in ("reduced", "flux"):
        raise ParameterError(f"current_model must be 'reduced' or 'flux', got {current_model!r}")
    p = params or IntecoParams()
    records = list(records)
    zs, V0s, V1s, rows, sources, ts = [], [], [], [], [], None
    for rec in records:
        rec.require("z", "I1", "U1")
        n = int(round(window / rec.Ts))
        U, I, V = rec["U1"], rec["I1"], p.voltage(rec["U1"])
        for s in find_steps(U, edges=edges):
            if abs(V[s + 1] - V[s]) < min_voltage_step or s + n + 2 > rec.n_samples:
                continue
            tt = rec.time[s + 1: s + n + 2] - rec.time[s + 1]
            if ts is None:
                ts = tt
            elif tt.size != ts.size or not np.allclose(tt, ts, atol=1e-9):
                raise DataFormatError(f"{rec.source}: all records must share one sampling "
                                      "period for the transient fit")
            zs.append(float(np.mean(rec["z"])))
            V0s.append(float(V[s]))
            V1s.append(float(V[s + 1]))
            rows.append(I[s + 1: s + n + 2])
            sources.append(rec.source)
    if not rows:
        raise DataFormatError("no current steps found in the records")
    z, V0, V1, meas = np.array(zs), np.array(V0s), np.array(V1s), np.array(rows)
    fixed = dict(fixed or {})
    if p0 is None:
        start = fit_inductance_model(
            fit_current_steps(records, params=p, window=window, edges=edges,
                              min_voltage_step=min_voltage_step), fixed=fixed or None)
        p0 = start.params
    free = {k: float(v) for k, v in p0.items() if k in INDUCTANCE_NAMES and k not in fixed}
    fit = fit_model(
        lambda q: _simulate_steps(q, z, V0, V1, ts, p.R, current_model), meas, free,
        fixed=fixed, bounds={"az": (0, np.inf), "Lz": (0, np.inf), "aI": (0, np.inf),
                             "L0": (1e-4, np.inf)},
        level=level,
    )
    return TransientInductanceFit(fit=fit, z=z, V0=V0, V1=V1, time=ts, current=meas,
                                  current_model=current_model, R=p.R, sources=tuple(sources))
