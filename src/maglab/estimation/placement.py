"""Observer gains by pole placement, repeated poles included.

``observer_gain(A, C, poles)`` returns ``L`` with ``eig(A - L C) = poles`` by duality:
``A - L C`` has the spectrum of ``A' - C' L'``, a state-feedback placement on ``(A', C')``.

* ``scipy.signal.place_poles`` (Tits-Yang) handles several outputs and repeated poles up to the
  rank of ``C`` (python-control's ``place`` refuses repeated poles altogether).
* Beyond that multiplicity, and always for a single output, Ackermann's formula on one output
  ``c`` is used: ``L = phi(A) O^-1 e_n`` with ``O = [c; c A; ...; c A^(n-1)]`` and ``phi`` the
  desired characteristic polynomial. It takes any multiplicity; the other columns of ``L`` are
  zero. Its conditioning grows with ``n``, fine for the 3-4 states of a levitator.

The result is checked: the characteristic polynomial of ``A - L C`` must match the requested
one, otherwise :class:`~maglab.errors.DesignError` is raised.
"""

from __future__ import annotations

import numpy as np
import scipy.signal

from maglab.errors import DesignError

__all__ = ["observer_gain", "check_poles"]


def check_poles(owner: str, poles, n: int, *, discrete: bool) -> np.ndarray:
    """Validated complex poles: ``n`` finite values, conjugate pairs, stable (left half plane,
    or inside the unit circle for ``discrete``)."""
    p = np.atleast_1d(np.asarray(poles, dtype=complex))
    if p.ndim != 1 or p.size != n:
        raise DesignError(f"{owner}: needs {n} poles (one per state), got {p.size}")
    if not np.all(np.isfinite(p)):
        raise DesignError(f"{owner}: poles must be finite, got {p.tolist()}")
    cplx = p[np.abs(p.imag) > 0]
    for z in cplx:
        if not np.any(np.isclose(cplx, np.conj(z), rtol=1e-9, atol=1e-12)):
            raise DesignError(f"{owner}: complex pole {z} has no conjugate among {p.tolist()}")
    unstable = p[np.abs(p) >= 1.0] if discrete else p[p.real >= 0.0]
    if unstable.size:
        where = "inside the unit circle" if discrete else "in the open left half plane"
        raise DesignError(
            f"{owner}: observer poles must be {where}; got {unstable.tolist()}"
        )
    return p


def _char_poly_error(M: np.ndarray, poles: np.ndarray) -> float:
    """Largest difference of the characteristic polynomials of ``M`` and of ``poles``, with the
    coefficient of ``s^(n-k)`` divided by ``rho^k`` (``rho`` the largest pole magnitude) so
    that the comparison does not depend on the time scale."""
    rho = max(float(np.max(np.abs(poles))), 1e-300)
    scale = rho ** np.arange(poles.size + 1)
    got = np.real(np.poly(M)) / scale
    want = np.real(np.poly(poles)) / scale
    return float(np.max(np.abs(got - want)))


def _ackermann(A: np.ndarray, c: np.ndarray, poles: np.ndarray) -> np.ndarray | None:
    """Gain column ``l`` with ``eig(A - l c) = poles`` for one output row ``c``, or ``None``
    when ``(A, c)`` is not observable."""
    n = A.shape[0]
    O = np.vstack([c @ np.linalg.matrix_power(A, k) for k in range(n)])
    if np.linalg.matrix_rank(O) < n:
        return None
    coeffs = np.real(np.poly(poles))  # s^n + a1 s^(n-1) + ... + an
    phi = sum(a * np.linalg.matrix_power(A, n - k) for k, a in enumerate(coeffs))
    e_n = np.zeros(n)
    e_n[-1] = 1.0
    return phi @ np.linalg.solve(O, e_n)


def observer_gain(A, C, poles, *, owner: str = "observer_gain") -> np.ndarray:
    """Observer gain ``L (n, p)`` with ``eig(A - L C) = poles`` (see the module docstring).

    Parameters
    ----------
    A : (n, n); C : (p, n); poles : (n,) complex, conjugate pairs, any multiplicity.
    """
    A = np.asarray(A, dtype=float)
    C = np.atleast_2d(np.asarray(C, dtype=float))
    poles = np.asarray(poles, dtype=complex)
    n, p = A.shape[0], C.shape[0]
    rank = np.linalg.matrix_rank(C)
    _, counts = np.unique(np.round(poles, 9), return_counts=True)
    L = None
    if p > 1 and counts.max() <= rank:
        try:
            res = scipy.signal.place_poles(A.T, C.T, poles, method="YT", maxiter=200)
            L = res.gain_matrix.T
        except (ValueError, np.linalg.LinAlgError):
            L = None
    if L is None:
        for row in range(p):
            col = _ackermann(A, C[row], poles)
            if col is not None:
                L = np.zeros((n, p))
                L[:, row] = col
                break
    if L is None:
        raise DesignError(
            f"{owner}: cannot place the poles {poles.tolist()}: (A, C) is not observable "
            f"through {'the output' if p == 1 else 'any single output'} and scipy's "
            f"place_poles failed"
        )
    err = _char_poly_error(A - L @ C, poles)
    if not err < 1e-6:
        raise DesignError(
            f"{owner}: pole placement is ill-conditioned (characteristic polynomial off by "
            f"{err:.2g} relative) for poles {poles.tolist()}"
        )
    return L
