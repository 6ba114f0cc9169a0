"""Argument checks shared by the estimator design functions (private)."""

from __future__ import annotations

import math

import numpy as np

from maglab.errors import DesignError, ParameterError

__all__ = [
    "NOISE_KINDS",
    "as_matrix",
    "as_covariance",
    "check_period",
    "frozen",
    "model_offsets",
    "resolve_period",
    "sampled_noise",
    "step_noise",
]


def frozen(a) -> np.ndarray:
    """A read-only float copy of ``a`` (complex stays complex, real-valued complex becomes
    float)."""
    a = np.array(a)
    if np.iscomplexobj(a) and np.all(a.imag == 0):
        a = a.real
    a = np.array(a, dtype=complex if np.iscomplexobj(a) else float)
    a.setflags(write=False)
    return a


def as_matrix(owner: str, name: str, value, shape: tuple[int, int]) -> np.ndarray:
    """``value`` as a finite float matrix of exactly ``shape``; raises :class:`ParameterError`."""
    a = np.asarray(value, dtype=float)
    if a.shape != shape:
        raise ParameterError(f"{owner}: {name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{owner}: {name} has non-finite entries")
    return a


def as_covariance(owner: str, name: str, value, size: int, *, definite: bool = False):
    """A symmetric positive semidefinite ``(size, size)`` matrix from a scalar (``size == 1``
    or a multiple of the identity), a diagonal (1-D, length ``size``) or a full matrix.

    With ``definite=True`` it must be positive definite (a measurement noise covariance).
    """
    a = np.asarray(value, dtype=float)
    if a.ndim == 0:
        a = np.eye(size) * float(a)
    elif a.ndim == 1:
        if a.size != size:
            raise ParameterError(
                f"{owner}: {name} as a diagonal needs {size} entries, got {a.size}"
            )
        a = np.diag(a)
    if a.shape != (size, size):
        raise ParameterError(f"{owner}: {name} must be {size} x {size}, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ParameterError(f"{owner}: {name} has non-finite entries")
    scale = max(1.0, float(np.max(np.abs(a))))
    if np.max(np.abs(a - a.T)) > 1e-9 * scale:
        raise ParameterError(f"{owner}: {name} must be symmetric, got {a.tolist()}")
    a = 0.5 * (a + a.T)
    ev = np.linalg.eigvalsh(a)
    lowest = float(ev[0])
    if definite and not lowest > 0:
        raise ParameterError(
            f"{owner}: {name} must be positive definite, its smallest eigenvalue is {lowest:.3g}"
        )
    if lowest < -1e-12 * max(1.0, float(ev[-1])):
        raise ParameterError(
            f"{owner}: {name} must be positive semidefinite, its smallest eigenvalue is "
            f"{lowest:.3g}"
        )
    return a


def check_period(owner: str, Ts) -> float:
    """A positive finite sampling period [s]."""
    if isinstance(Ts, bool) or not isinstance(Ts, int | float | np.floating | np.integer):
        raise ParameterError(f"{owner}: Ts must be a positive period in seconds, got {Ts!r}")
    Ts = float(Ts)
    if not (math.isfinite(Ts) and Ts > 0):
        raise ParameterError(f"{owner}: Ts must be a positive period in seconds, got {Ts!r}")
    return Ts


def resolve_period(owner: str, model, Ts) -> float | None:
    """The runtime period: ``Ts`` for a continuous model (``None`` allowed: design only),
    ``model.dt`` for a discrete one (``Ts``, if given, must agree)."""
    if model.is_discrete:
        if Ts is not None and not math.isclose(check_period(owner, Ts), model.dt, rel_tol=1e-12):
            raise DesignError(
                f"{owner}: the model is discrete with dt = {model.dt:g} s; Ts = {Ts!r} differs "
                f"(leave Ts out or discretize the continuous model at the period you want)"
            )
        return float(model.dt)
    return None if Ts is None else check_period(owner, Ts)


def model_offsets(model) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(x_op, u_op, y_op)`` of a linear model; ``y_op = C x_op + D u_op``. Zero without an
    operating point."""
    n, m = model.n_states, model.n_inputs
    if model.op is None:
        x_op, u_op = np.zeros(n), np.zeros(m)
    else:
        x_op = np.asarray(model.op.x, dtype=float)
        u_op = np.asarray(model.op.u, dtype=float)
        if x_op.shape != (n,) or u_op.shape != (m,):
            raise ParameterError(
                f"model operating point has x {x_op.shape}, u {u_op.shape}; the model needs "
                f"({n},) and ({m},)"
            )
    return x_op, u_op, model.C @ x_op + model.D @ u_op


NOISE_KINDS = ("continuous", "discrete")


def sampled_noise(owner: str, n: int, p: int, *, G, Qn, Rn, Ts: float, noise: str):
    """``(G, Qn, Rn, Qc, Rd)`` for a filter on a plant sampled at ``Ts``.

    ``noise="continuous"``: ``Qn``, ``Rn`` are intensities of continuous white noise (as for
    :func:`~maglab.estimation.kalman` on a continuous model): ``Qc = G Qn G'`` is returned for
    the per-step integral :func:`step_noise`, and ``Rd = Rn / Ts`` (MATLAB ``kalmd``).
    ``noise="discrete"``: covariances per sample, ``Qc = G Qn G'`` is the per-sample process
    noise covariance and ``Rd = Rn``.
    """
    if noise not in NOISE_KINDS:
        raise ParameterError(
            f"{owner}: noise must be one of {', '.join(NOISE_KINDS)}, got {noise!r}"
        )
    Gm = np.eye(n) if G is None else np.asarray(G, dtype=float)
    if Gm.ndim != 2 or Gm.shape[0] != n:
        raise ParameterError(f"{owner}: G must be an (n={n}, q) matrix, got shape {Gm.shape}")
    Gm = as_matrix(owner, "G", Gm, Gm.shape)
    Qm = as_covariance(owner, "Qn", Qn, Gm.shape[1])
    Rm = as_covariance(owner, "Rn", Rn, p, definite=True)
    Qc = Gm @ Qm @ Gm.T
    Rd = Rm / Ts if noise == "continuous" else Rm.copy()
    return Gm, Qm, Rm, Qc, Rd


def step_noise(Ah: np.ndarray, Ah2: np.ndarray, hQc: np.ndarray) -> np.ndarray:
    """Process noise covariance over one step ``h`` for the intensity ``Qc`` (``hQc = h Qc``)
    and the local Jacobian (``Ah = A h``, ``Ah2 = Ah @ Ah``).

    Van Loan's integral ``int_0^h exp(A t) Qc exp(A' t) dt`` to third order in ``h``::

        h Qc + (A Qc + Qc A') h^2 / 2 + (A^2 Qc + 2 A Qc A' + Qc A'^2) h^3 / 6.

    The higher terms matter although they are small: with a precise position sensor the
    position-velocity and position-current correlations they carry shape the filter. On the
    rig at 1 ms the steady-state covariance then agrees with the exact ``expm`` integral to
    1.3e-3 (``h Qc`` alone: 15 % off in the velocity variance; without the ``A^2`` terms: 4 %
    off in the position-current covariance).
    """
    AQ = Ah @ hQc
    S = Ah2 @ hQc
    return hQc + 0.5 * (AQ + AQ.T) + (S + S.T) * (1.0 / 6.0) + (AQ @ Ah.T) * (1.0 / 3.0)
