"""The stability region of a PID on a linearized plant, by the Hurwitz criterion (seed 000
section 6.1, eqs 6.9-6.16).

With the plant ``G(s) = num(s) / den(s)`` (position output, first input) and the PID
``C(s) = Kp + Ki / s + Kd s / (Tf s + 1)`` on the error ``r - y`` (maglab's sign convention,
see :mod:`maglab.control.pid`), the closed-loop characteristic polynomial is::

    M(s) = den(s) s (Tf s + 1) + num(s) ((Kp Tf + Kd) s^2 + (Kp + Ki Tf) s + Ki)

(eq. 6.9 for the seed's plant and ``Tf = 0``). The loop is stable iff ``M`` is Hurwitz: with
``a0 > 0`` all leading principal minors of its Hurwitz matrix are positive (eqs 6.10-6.11).

For the seed's plant structure ``G(s) = g / ((s^2 - a)(s + p))`` (levitated ball with a first
order current loop; ``g < 0`` for both the AGH and the Inteco rigs) the minors reduce to the
closed form of eqs 6.12-6.16, written here with ``k~ = sign(g) k`` (the seed's positive
gains)::

    k~i > 0,   k~p > a p / |g|  (6.15a),   k~d > k~p / p + k~i / ((|g| / p) k~p - a)  (6.16)

whose boundary (6.14) has the asymptotes ``k~p = a p / |g|`` and ``k~d = k~p / p`` (6.15).
(The extraction garbled these formulas; they are re-derived from the Hurwitz minors of 6.9
above and match the seed's description: the curve moves up as ``ki`` grows and tends to the
asymptotes as ``ki -> 0``.)

:func:`pid_stability_region` works for any plant: each Hurwitz minor is a polynomial in
``Kd`` (the coefficients are affine in it), so for each ``Kp`` the stabilizing ``Kd`` form
intervals between the real roots of those polynomials, which are found exactly.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.polynomial import Polynomial

from maglab.errors import DesignError, ParameterError
from maglab.linear import LinearModel, transfer_function

__all__ = [
    "PidStabilityRegion",
    "ThirdOrderLevitator",
    "hurwitz_matrix",
    "hurwitz_minors",
    "is_hurwitz",
    "pid_characteristic_polynomial",
    "pid_closed_loop_poles",
    "pid_region_boundary",
    "pid_stability_region",
    "plant_polynomials",
    "stabilizes",
]


def plant_polynomials(model: LinearModel) -> tuple[np.ndarray, np.ndarray]:
    """``(num, den)`` of the continuous SISO transfer function from the first input to the
    first (position) output, descending powers of ``s``."""
    if model.is_discrete:
        raise ParameterError(
            "PID stability region: the Hurwitz criterion needs a continuous model; for a "
            "discrete loop use maglab.control.closed_loop_poles"
        )
    sub = LinearModel(A=model.A, B=model.B[:, :1], C=model.C[:1], D=model.D[:1, :1])
    num, den = transfer_function(sub)
    return np.asarray(num, dtype=float), np.asarray(den, dtype=float)


def _char_parts(model, kp, ki, tf):
    """``(M0, M1)`` with ``M(s) = M0(s) + Kd M1(s)``, descending powers, same length."""
    num, den = plant_polynomials(model)
    m0 = np.polyadd(np.polymul(den, [tf, 1.0, 0.0]),
                    np.polymul(num, [kp * tf, kp + ki * tf, ki]))
    m1 = np.polymul(num, [1.0, 0.0, 0.0])
    size = max(m0.size, m1.size)
    m0 = np.concatenate([np.zeros(size - m0.size), m0])
    m1 = np.concatenate([np.zeros(size - m1.size), m1])
    # drop leading zeros common to both (Tf = 0 lowers the degree)
    while size > 1 and m0[0] == 0 and m1[0] == 0:
        m0, m1, size = m0[1:], m1[1:], size - 1
    return m0, m1


def pid_characteristic_polynomial(model: LinearModel, kp: float, ki: float, kd: float, *,
                                  tf: float = 0.0) -> np.ndarray:
    """Coefficients of ``M(s)`` (descending powers) for the PID on ``model`` (eq. 6.9)."""
    m0, m1 = _char_parts(model, float(kp), float(ki), float(tf))
    coeffs = m0 + float(kd) * m1
    first = np.flatnonzero(coeffs != 0)
    return coeffs[first[0]:] if first.size else coeffs


def pid_closed_loop_poles(model: LinearModel, kp: float, ki: float, kd: float, *,
                          tf: float = 0.0) -> np.ndarray:
    """Roots of :func:`pid_characteristic_polynomial` (the continuous closed-loop poles)."""
    return np.roots(pid_characteristic_polynomial(model, kp, ki, kd, tf=tf))


def hurwitz_matrix(coeffs) -> np.ndarray:
    """The ``n x n`` Hurwitz matrix of ``a0 s^n + a1 s^(n-1) + ... + an``:
    ``H[i, j] = a[2 j - i + 1]`` (0-based, zero outside ``0..n``)."""
    a = np.asarray(coeffs, dtype=float)
    n = a.size - 1
    H = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            k = 2 * j - i + 1
            H[i, j] = a[k] if 0 <= k <= n else 0
    return H


def hurwitz_minors(coeffs) -> np.ndarray:
    """Leading principal minors ``D1 .. Dn`` of the Hurwitz matrix (eq. 6.11)."""
    H = hurwitz_matrix(np.asarray(coeffs, dtype=float))
    return np.array([np.linalg.det(H[:k, :k]) for k in range(1, H.shape[0] + 1)])


def is_hurwitz(coeffs) -> bool:
    """Whether every root of the polynomial has a negative real part (Hurwitz criterion:
    ``a0 > 0`` and all leading principal minors positive; a polynomial with ``a0 < 0`` is
    negated first)."""
    a = np.trim_zeros(np.asarray(coeffs, dtype=float), "f")
    if a.size == 0:
        return False
    if a.size == 1:
        return True
    a = a / a[0]  # a0 = 1 (also makes the minors scale-free in the leading coefficient)
    return bool(np.all(hurwitz_minors(a) > 0))


def stabilizes(model: LinearModel, kp: float, ki: float, kd: float, *, tf: float = 0.0) -> bool:
    """Whether the PID ``(kp, ki, kd)`` (error ``r - y``, SI) stabilizes the continuous
    ``model`` (Hurwitz test of eq. 6.9)."""
    return is_hurwitz(pid_characteristic_polynomial(model, kp, ki, kd, tf=tf))


# ---------------------------------------------------------------------- the region in kd


def _det(M):
    """Determinant of a small square matrix of Polynomial entries (Laplace expansion)."""
    n = len(M)
    if n == 1:
        return M[0][0]
    total = Polynomial([0.0])
    for j in range(n):
        minor = [row[:j] + row[j + 1:] for row in M[1:]]
        term = M[0][j] * _det(minor)
        total = total + term if j % 2 == 0 else total - term
    return total


def _kd_intervals(m0: np.ndarray, m1: np.ndarray) -> list[tuple[float, float]]:
    """Intervals of ``kd`` where ``m0 + kd m1`` is Hurwitz."""
    n = m0.size - 1
    coeff = [Polynomial([m0[i], m1[i]]) for i in range(n + 1)]
    polys = [coeff[0]]
    H = [[coeff[2 * j - i + 1] if 0 <= 2 * j - i + 1 <= n else Polynomial([0.0])
          for j in range(n)] for i in range(n)]
    for k in range(1, n + 1):
        polys.append(_det([row[:k] for row in H[:k]]))
    roots = []
    for poly in polys:
        c = poly.trim().coef
        if c.size > 1 and np.any(c[1:] != 0):
            for r in Polynomial(c).roots():
                if abs(r.imag) <= 1e-9 * max(1.0, abs(r.real)):
                    roots.append(float(r.real))
    roots = sorted(set(roots))
    scale = max([1.0] + [abs(r) for r in roots])
    edges = [-np.inf] + roots + [np.inf]
    out: list[tuple[float, float]] = []
    for lo, hi in zip(edges[:-1], edges[1:], strict=True):
        if np.isinf(lo) and np.isinf(hi):
            mid = 0.0
        elif np.isinf(lo):
            mid = hi - scale
        elif np.isinf(hi):
            mid = lo + scale
        else:
            mid = 0.5 * (lo + hi)
        if is_hurwitz(m0 + mid * m1):
            if out and out[-1][1] == lo:
                out[-1] = (out[-1][0], hi)
            else:
                out.append((lo, hi))
    return out


@dataclass(frozen=True, eq=False)
class PidStabilityRegion:
    """Stabilizing ``Kd`` for each ``Kp`` at a fixed ``Ki`` (and ``Tf``).

    Attributes
    ----------
    kp : np.ndarray
        The proportional gains examined, shape ``(N,)``.
    ki, tf : float
    intervals : tuple[tuple[tuple[float, float], ...], ...]
        For each ``kp``, the open intervals of ``kd`` that stabilize (empty: none).
    """

    kp: np.ndarray
    ki: float
    tf: float
    intervals: tuple

    @property
    def kd_lower(self) -> np.ndarray:
        """Lower end of the first stabilizing interval per ``kp`` (``nan`` when none)."""
        return np.array([iv[0][0] if iv else np.nan for iv in self.intervals])

    @property
    def kd_upper(self) -> np.ndarray:
        """Upper end of the first stabilizing interval per ``kp`` (``nan`` when none)."""
        return np.array([iv[0][1] if iv else np.nan for iv in self.intervals])

    def contains(self, index: int, kd: float) -> bool:
        """Whether ``(kp[index], kd)`` lies in the region."""
        return any(lo < kd < hi for lo, hi in self.intervals[index])


def pid_stability_region(model: LinearModel, *, ki: float, kp, tf: float = 0.0
                         ) -> PidStabilityRegion:
    """The stabilizing ``Kd`` for each ``Kp`` in ``kp`` at fixed ``Ki`` (Fig. 6.1 of seed 000:
    the region above the boundary curve 6.14). Exact: interval ends are roots of the Hurwitz
    minors as polynomials in ``Kd``."""
    kps = np.atleast_1d(np.asarray(kp, dtype=float))
    out = []
    for value in kps:
        m0, m1 = _char_parts(model, float(value), float(ki), float(tf))
        out.append(tuple(_kd_intervals(m0, m1)))
    return PidStabilityRegion(kp=kps, ki=float(ki), tf=float(tf), intervals=tuple(out))


def pid_region_boundary(model: LinearModel, *, ki: float, kp, tf: float = 0.0
                        ) -> tuple[np.ndarray, np.ndarray]:
    """``(kp, kd)``: the boundary curve of the stability region in the ``(Kp, Kd)`` plane for
    fixed ``Ki`` (seed 000 eq. 6.14, Fig. 6.1), for each ``kp`` the end of the first
    stabilizing ``Kd`` interval that is finite (``nan`` where no ``Kd`` stabilizes)."""
    region = pid_stability_region(model, ki=ki, kp=kp, tf=tf)
    kd = []
    for intervals in region.intervals:
        ends = [e for iv in intervals for e in iv if np.isfinite(e)]
        kd.append(ends[0] if ends else np.nan)
    return region.kp, np.array(kd)


@dataclass(frozen=True)
class ThirdOrderLevitator:
    """The plant ``G(s) = g / ((s^2 - a)(s + p))`` of seeds 000 and 001 and the closed form of
    its PID region (eqs 6.12-6.16), in maglab's gain sign convention.

    Attributes
    ----------
    a : float
        Square of the unstable mechanical pole [1/s^2].
    p : float
        Current-loop pole [1/s].
    g : float
        Numerator (high-frequency gain), signed [m/(s^3 input unit)].
    """

    a: float
    p: float
    g: float

    @classmethod
    def from_model(cls, model: LinearModel, *, rtol: float = 1e-6) -> ThirdOrderLevitator:
        """Read ``a, p, g`` off the model's transfer function; :class:`DesignError` when the
        model does not have this structure."""
        num, den = plant_polynomials(model)
        if den.size != 4 or num.size != 1:
            raise DesignError(
                f"ThirdOrderLevitator: needs G(s) = g / cubic, got numerator degree "
                f"{num.size - 1}, denominator degree {den.size - 1}"
            )
        g = float(num[0] / den[0])
        den = den / den[0]
        p, a = float(den[1]), float(-den[2])
        if not np.isclose(den[3], -a * p, rtol=rtol, atol=0.0) or a <= 0 or p <= 0:
            raise DesignError(
                f"ThirdOrderLevitator: denominator {den} is not (s^2 - a)(s + p) with a, p > 0"
            )
        return cls(a=a, p=p, g=g)

    @property
    def sign(self) -> float:
        return 1.0 if self.g > 0 else -1.0

    @property
    def kp_limit(self) -> float:
        """Eq. 6.15a: the asymptote ``Kp = sign(g) a p / |g|`` the region must be beyond."""
        return self.sign * self.a * self.p / abs(self.g)

    def kd_asymptote(self, kp):
        """Eq. 6.15b: ``Kd = Kp / p``."""
        return np.asarray(kp, dtype=float) / self.p

    def kd_boundary(self, kp, ki):
        """Eq. 6.14: the boundary ``Kd(Kp)`` for fixed ``Ki`` (``nan`` before the 6.15a
        asymptote)."""
        s = self.sign
        kpt = s * np.asarray(kp, dtype=float)
        kit = s * float(ki)
        G = abs(self.g)
        with np.errstate(divide="ignore", invalid="ignore"):
            kdt = kpt / self.p + kit / ((G / self.p) * kpt - self.a)
        return np.where(kpt > self.a * self.p / G, s * kdt, np.nan)

    def contains(self, kp: float, ki: float, kd: float) -> bool:
        """Eq. 6.16: ``k~i > 0``, ``k~p > a p / |g|``, ``k~d`` beyond the boundary."""
        s = self.sign
        if not (s * ki > 0 and s * kp > self.a * self.p / abs(self.g)):
            return False
        return bool(s * kd > s * float(self.kd_boundary(kp, ki)))
