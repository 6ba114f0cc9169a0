"""Calibration of the parameters seed 002 does not give, against the facts it does publish.

Unknowns: the winding product ``W k_w1``, the platen mass ``M``, the slot pitch ``t1`` and the
slot opening ``b0``. Published facts used (section 4), each turned into a residual in
amperes so that one least-squares problem weighs them alike:

=================  =====================================================================
``u4@60mm``        ``i_d2`` holding ``g = 0.06 m`` with ``i_d1 = -0.5 A``, minus 1.1803 A
                   (root branch ``+``, the sign printed)
``u4@105mm``       the same at ``g = 0.105 m``, minus (-0.7178 A) (root branch ``-``)
``edge@35mm``      the well-posed range starts at 0.035 m: there the two ``i_d2`` roots
                   merge. Residual: half the distance between the roots,
                   ``sign(D) sqrt(|D|)`` with ``D = (psi^2 - 4 phi c0) / (4 phi^2)``
                   (negative when there is no real root)
``edge@105mm``     the same at 0.105 m, the end of the well-posed range
=================  =====================================================================

The facts are inconsistent under eq. (39) (planning study, confirmed here): per motor the
normal force is ``Upsilon Gamma (phi c i_d + B)^2``, so with ``beta = B / (phi c)`` and
``K = G M / (Upsilon Gamma (phi c)^2)`` (nearly independent of the gap) the two equilibria
need ``K = (1.1803 + beta)^2 + 2 (beta - 1/2)^2 >= 1.82`` at 60 mm but
``K = (0.7178 - beta')^2 + 2 (beta' - 1/2)^2 <= 1.09`` at 105 mm (where ``|beta'| < 0.02``:
the field is 1/20 of that at 60 mm), and a gap where the roots
merge with ``i_d2 = -0.7178`` A cannot end a well-posed range that continues to smaller
gaps. So we fit by least squares, do not bend the physics, and report the residuals.

Result with the default ``free=("W_kw", "M")`` (``t1 = tau/3``: one slot per pole and
phase; ``b0 = t1/2``) and the seed's d-axis convention (``d_axis = -1``, eq. 5 as printed):
``W k_w1 = 1124.85``, ``M = 2.2603 kg``, the defaults of
:class:`~maglab.plants.platen.params.PlatenParams`. Residuals (cost 0.357 A^2):

* ``u4@60mm = -0.543 A`` (model 0.637 A, seed 1.1803 A),
* ``u4@105mm = +0.076 A`` (model -0.642 A, seed -0.7178 A),
* ``edge@35mm = 0.000 A`` (the well-posed range starts at 35.0 mm),
* ``edge@105mm = +0.643 A``: the model stays well posed up to the end of the travel (120 mm);
  no choice of the unknowns ends it at 105 mm while keeping the other facts.

The physical orientation (``d_axis = +1``) fits with ``W k_w1 = 175.9``, ``M = 47.3 g`` and
residuals -0.602, +0.155, 0.000, +0.552 A (cost 0.346 A^2, 3 % lower), but the control
direction of ``i_d1`` then reverses between 47 and 60 mm (``phi c i_d1 + B`` changes sign),
the two scenarios of the text lose levitation under the seed's LQR, and eq. (40) is far
off. With ``d_axis = -1`` all published scenarios converge and eq. (40)'s ``x`` and ``z``
velocity gains come out 1.552 and 1.3055 against 1.6617 and 1.3714 (the tests record the
whole comparison). So the default is the seed's convention.

``t1`` and ``b0`` are barely identifiable: Jacobian singular values 0.04 and 1e-4 against
1.8 and 8.5e3 for ``log W_kw`` and ``log M``. With ``free`` = all four (bounds
``tau/9 <= t1 <= tau/3``, ``0.1 <= b0/t1 <= 0.9``) the cost falls by 5 % to 0.341 A^2 with
``t1`` on its upper bound and ``b0/t1 = 0.86`` (``W k_w1 = 887``, ``M = 1.29 kg``).

Not used in the fit, compared in the tests: the gain of eq. (40). Its ``x`` and ``z`` blocks
need ``gamma = 1.1356 1/(s^2 A)`` at the design point (velocity gains ``sqrt(1 + 2 / b)``,
``b = gamma`` and ``2 gamma``; the printed pair has the ratio 2 the model imposes);
the calibrated model has ``gamma(0.06) = 1.420``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np
from scipy.optimize import least_squares

from maglab.errors import ParameterError
from maglab.plants.platen.dynamics import SEED_ID1, PlatenPlant
from maglab.plants.platen.params import PlatenParams

__all__ = [
    "SEED_EQUILIBRIA",
    "SEED_WELL_POSED",
    "SEED_K",
    "FREE_PARAMETERS",
    "CalibrationResult",
    "root_half_gap",
    "calibration_residuals",
    "calibrate",
]

#: Section 4: (gap [m], equilibrium input [i_q1, i_q2, i_d1, i_d2] [A], root branch).
SEED_EQUILIBRIA = (
    (0.06, (0.0, 0.0, -0.5, 1.1803), "+"),
    (0.105, (0.0, 0.0, -0.5, -0.7178), "-"),
)

#: Section 4: the set point problem is well posed for 0.035 <= g <= 0.105 m.
SEED_WELL_POSED = (0.035, 0.105)

#: Eq. (40): the LQR gain for Q = diag(100, 1, 1, 1, 1, 1), R = I4 at the 60 mm set point,
#: as printed (its rows follow the inputs in the order [i_d1?, i_q1, i_d2?, i_q2]: the z row
#: is the second, the x row the fourth, unlike the u of eq. 39; see the tests).
SEED_K = np.array([
    [8.9173, 0.7408, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.0, 0.0, 0.0, 1.0000, 1.3714],
    [-27.9235, -2.3198, -0.0, -0.0, 0.0, 0.0],
    [-0.0, 0.0, 1.0000, 1.6617, 0.0, 0.0],
])
SEED_K.setflags(write=False)

#: Parameters the calibration may adjust.
FREE_PARAMETERS = ("W_kw", "M", "t1", "b0")


def root_half_gap(plant: PlatenPlant, g: float, *, i_d1: float = SEED_ID1) -> float:
    """Half the distance between the two ``i_d2`` roots at gap ``g`` [A], ``sign(D) sqrt|D|``.

    Zero where the well-posed range ends, negative where no real root exists.
    """
    k = plant.coefficients(g)
    D = float(plant.discriminant(g, i_d1=i_d1) / (4 * k.phi**2))
    return math.copysign(math.sqrt(abs(D)), D)


def _u4(plant: PlatenPlant, g: float, i_d1: float, branch: str) -> float:
    k = plant.coefficients(g)
    D = float(plant.discriminant(g, i_d1=i_d1) / (4 * k.phi**2))
    sign = 1.0 if branch == "+" else -1.0
    return float(-k.psi / (2 * k.phi)) + sign * math.sqrt(max(D, 0.0))


def calibration_residuals(params: PlatenParams) -> dict[str, float]:
    """The four residuals of the module docstring [A], by name."""
    plant = PlatenPlant(params)
    out = {}
    for g, u, branch in SEED_EQUILIBRIA:
        out[f"u4@{g * 1e3:g}mm"] = _u4(plant, g, u[2], branch) - u[3]
    for g in SEED_WELL_POSED:
        out[f"edge@{g * 1e3:g}mm"] = root_half_gap(plant, g, i_d1=SEED_EQUILIBRIA[0][1][2])
    return out


@dataclass(frozen=True)
class CalibrationResult:
    """Outcome of :func:`calibrate`.

    Attributes
    ----------
    params : PlatenParams
        The start parameters with the fitted values.
    values : dict[str, float]
        The fitted parameters, by name (SI).
    residuals : dict[str, float]
        :func:`calibration_residuals` at the fit [A].
    cost : float
        Half the sum of squared residuals [A^2].
    singular_values : tuple[float, ...]
        Of the scaled Jacobian (``log W_kw``, ``log M``, ``t1 / 10 mm``, ``b0 / t1 / 0.3``):
        small values flag parameters the facts do not determine.
    success : bool
    message : str
    """

    params: PlatenParams
    values: dict
    residuals: dict
    cost: float
    singular_values: tuple
    success: bool
    message: str


def _unpack(theta, free, base: PlatenParams) -> PlatenParams:
    v = dict(zip(free, theta, strict=True))
    updates = {}
    if "W_kw" in v:
        updates["W_kw"] = math.exp(v["W_kw"])
    if "M" in v:
        updates["M"] = math.exp(v["M"])
    t1 = v.get("t1", base.t1)
    if "t1" in v:
        updates["t1"] = t1
    if "b0" in v:
        updates["b0"] = v["b0"] * t1
    elif "t1" in v:
        updates["b0"] = base.b0 / base.t1 * t1  # keep the opening ratio
    return replace(base, **updates)


def _initial_guess(base: PlatenParams) -> PlatenParams:
    """A start near the basin of the fit: scan ``W_kw``; for each, ``M`` that makes the 60 mm
    equilibrium exact (``K = (u4 + beta)^2 + 2 (beta + u3)^2``, module notes); keep the best."""
    (g, u, _), best = SEED_EQUILIBRIA[0], None
    for W in np.geomspace(10.0, 1e4, 61):
        trial = PlatenPlant(replace(base, W_kw=float(W)))
        t, m = trial.motor.gap_terms(g), trial.motor
        a = m.phi * float(t.c)
        beta = float(t.B) / a
        K = (u[3] + beta) ** 2 + 2 * (beta + u[2]) ** 2
        M = K * m.Upsilon * float(t.Gamma) * a**2 / base.G
        cand = replace(base, W_kw=float(W), M=float(M))
        cost = sum(r * r for r in calibration_residuals(cand).values())
        if best is None or cost < best[0]:
            best = (cost, cand)
    return best[1]


def calibrate(params: PlatenParams | None = None, *, free=("W_kw", "M")) -> CalibrationResult:
    """Least-squares fit of ``free`` (a subset of :data:`FREE_PARAMETERS`) to the seed's facts.

    Starts from ``params`` (default :class:`PlatenParams`); when both ``W_kw`` and ``M`` are
    free, from the best of a scan of ``W_kw`` with ``M`` matching the 60 mm equilibrium (the
    fit has other, worse local minima towards heavy platens). ``W_kw`` and ``M`` are fitted in
    logarithm, ``t1`` within ``[tau/9, tau/3]`` and ``b0 / t1`` within ``[0.1, 0.9]``. Pure
    and deterministic (``scipy.optimize.least_squares``, trust region reflective).
    """
    base = PlatenParams() if params is None else params
    free = tuple(free)
    unknown = [f for f in free if f not in FREE_PARAMETERS] or len(set(free)) != len(free)
    if unknown or not free:
        raise ParameterError(
            f"calibrate: free must be distinct names among {', '.join(FREE_PARAMETERS)}, "
            f"got {free!r}"
        )
    guess = _initial_guess(base) if {"W_kw", "M"} <= set(free) else base
    start = {"W_kw": math.log(guess.W_kw), "M": math.log(guess.M), "t1": base.t1,
             "b0": base.b0 / base.t1}
    lower = {"W_kw": math.log(1.0), "M": math.log(1e-3), "t1": base.tau / 9, "b0": 0.1}
    upper = {"W_kw": math.log(1e5), "M": math.log(1e3), "t1": base.tau / 3, "b0": 0.9}
    scale = {"W_kw": 1.0, "M": 1.0, "t1": 0.01, "b0": 0.3}
    x0 = np.array([np.clip(start[f], lower[f], upper[f]) for f in free])

    def fun(theta):
        return np.array(list(calibration_residuals(_unpack(theta, free, base)).values()))

    sol = least_squares(fun, x0, bounds=([lower[f] for f in free], [upper[f] for f in free]),
                        x_scale=[scale[f] for f in free], xtol=1e-12, ftol=1e-12, gtol=1e-12)
    fitted = _unpack(sol.x, free, base)
    sv = np.linalg.svd(sol.jac * np.array([scale[f] for f in free]), compute_uv=False)
    return CalibrationResult(
        params=fitted,
        values={f: getattr(fitted, f) for f in free},
        residuals=calibration_residuals(fitted),
        cost=float(sol.cost),
        singular_values=tuple(float(s) for s in sv),
        success=bool(sol.success),
        message=str(sol.message),
    )
