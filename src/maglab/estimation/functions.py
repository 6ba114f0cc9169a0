"""Pure Kalman-filter steps on arrays (filterpy-style): no state, no side effects.

The runtime filters of :mod:`maglab.estimation` hold the state and call these (or a
precomputed closed form of them). Shapes: ``x (n,)``, ``P (n, n)``, ``F (n, n)``,
``B (n, m)``, ``u (m,)``, ``H (p, n)``, ``R (p, p)``, ``y (p,)``.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

__all__ = ["predict", "update", "kalman_gain", "small_inverse", "discretize_noise"]


def predict(x, P, F, Q, *, B=None, u=None) -> tuple[np.ndarray, np.ndarray]:
    """Time update ``x <- F x + B u``, ``P <- F P F' + Q``.

    Parameters
    ----------
    x : (n,) state estimate; P : (n, n) its covariance.
    F : (n, n) state transition; Q : (n, n) process noise covariance over the step.
    B : (n, m), u : (m,), optional. The input term (both or neither).

    Returns
    -------
    (x, P) : the predicted state ``(n,)`` and covariance ``(n, n)`` (new arrays).
    """
    x = np.asarray(x, dtype=float)
    F = np.asarray(F, dtype=float)
    x_new = F @ x
    if (B is None) != (u is None):
        raise ValueError("predict: give both B and u, or neither")
    if B is not None:
        x_new = x_new + np.asarray(B, dtype=float) @ np.atleast_1d(np.asarray(u, dtype=float))
    P_new = F @ np.asarray(P, dtype=float) @ F.T + np.asarray(Q, dtype=float)
    return x_new, P_new


def small_inverse(S) -> np.ndarray:
    """Inverse of a small symmetric positive definite matrix: closed form for 1 x 1 and 2 x 2
    (where ``np.linalg`` costs ~3 us of call overhead), ``np.linalg.inv`` above."""
    S = np.asarray(S, dtype=float)
    p = S.shape[0]
    if p == 1:
        return 1.0 / S
    if p == 2:
        (a, b), (c, d) = S.tolist()
        det = a * d - b * c
        return np.array([[d / det, -b / det], [-c / det, a / det]])
    return np.linalg.inv(S)


def kalman_gain(P, H, R) -> np.ndarray:
    """``K = P H' (H P H' + R)^-1``, shape ``(n, p)`` (a linear solve above 2 outputs)."""
    P = np.asarray(P, dtype=float)
    H = np.asarray(H, dtype=float)
    PHt = P @ H.T
    S = H @ PHt + np.asarray(R, dtype=float)
    if S.shape[0] <= 2:
        return PHt @ small_inverse(S)
    # K S = P H'  <=>  S' K' = H P'  (S symmetric)
    return np.linalg.solve(S.T, PHt.T).T


def update(x, P, y, H, R) -> tuple[np.ndarray, np.ndarray]:
    """Measurement update in Joseph form.

    ``K = P H' (H P H' + R)^-1``, ``x <- x + K (y - H x)``,
    ``P <- (I - K H) P (I - K H)' + K R K'``. The Joseph form keeps ``P`` symmetric positive
    semidefinite for any gain (it is a sum of congruences of symmetric matrices), where
    ``(I - K H) P`` loses symmetry and definiteness to rounding.

    Returns
    -------
    (x, P) : the corrected state ``(n,)`` and covariance ``(n, n)`` (new arrays).
    """
    x = np.asarray(x, dtype=float)
    P = np.asarray(P, dtype=float)
    H = np.asarray(H, dtype=float)
    R = np.asarray(R, dtype=float)
    K = kalman_gain(P, H, R)
    x_new = x + K @ (np.atleast_1d(np.asarray(y, dtype=float)) - H @ x)
    IKH = np.eye(x.size) - K @ H
    P_new = IKH @ P @ IKH.T + K @ R @ K.T
    return x_new, 0.5 * (P_new + P_new.T)  # exactly symmetric (the products round apart)


def discretize_noise(A, Qc, Ts: float) -> np.ndarray:
    """Van Loan's method: the covariance over one sample of continuous white process noise.

    ``Qd = integral_0^Ts exp(A t) Qc exp(A' t) dt`` for ``dx = A x dt + dw``, ``E[dw dw'] = Qc
    dt`` (``Qc = G Qn G'``). With ``M = [[-A, Qc], [0, A']] Ts`` and ``E = expm(M)``:
    ``Ad = E22'`` and ``Qd = Ad E12`` (C. Van Loan, IEEE TAC 23(3), 1978). This is what MATLAB's
    ``kalmd`` computes.
    """
    A = np.asarray(A, dtype=float)
    Qc = np.asarray(Qc, dtype=float)
    n = A.shape[0]
    M = np.zeros((2 * n, 2 * n))
    M[:n, :n] = -A
    M[:n, n:] = Qc
    M[n:, n:] = A.T
    E = scipy.linalg.expm(M * Ts)
    Qd = E[n:, n:].T @ E[:n, n:]
    return 0.5 * (Qd + Qd.T)
