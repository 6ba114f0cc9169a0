"""Linear forms of runtime controllers and estimators, for the simulator's compiled loop.

They live in the linear layer so that ``control`` and ``estimation`` can return them and
``sim`` can run them without either importing the other.

A runtime object that is an affine discrete-time system can describe itself with
``linear_form()``; the simulator then runs the whole loop compiled (numba) instead of calling
``step``/``update`` from Python. The two paths give the same trajectory (tested).

Controller (``needs`` decides what ``w`` holds: the state estimate or the measured outputs)::

    w[k] = [measurement[k]; reference[k]]
    xc[0] = xc0 + Fc (w[0] - w0)                         (first sample only)
    v[k] = u0 + Cc xc[k] + Dc (w[k] - w0),   u[k] = clip(v[k], u_min, u_max)
    xc[k+1] = Ac xc[k] + Bc (w[k] - w0) + Bs (u[k] - u0)

``Bs`` feeds the clipped input back into the controller's state (back-calculation
anti-windup, the input histories of a polynomial controller); ``Fc`` initialises states from
the first sample (a derivative without kick). Conditional integration: a state ``i`` with
``windup[i]`` drops its ``Bc`` term at a sample where it would push a clipped input further
out (``v_q > u_max_q`` and ``Cc[q, i] (Bc (w - w0))_i > 0``, or the mirror below ``u_min``).

Estimator (``y`` the measurement, ``u_prev`` the input of the previous sample)::

    x_hat[k] = Ae x_hat[k-1] + Be u_prev[k] + Le y[k] + ce
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from maglab.errors import ParameterError

__all__ = ["ControllerForm", "EstimatorForm"]


def _arr(a, ndim):
    a = np.ascontiguousarray(np.array(a, dtype=float))
    if a.ndim != ndim:
        raise ParameterError(f"linear form: expected a {ndim}-D array, got shape {a.shape}")
    return a


@dataclass(frozen=True, eq=False)
class ControllerForm:
    """``xc+ = Ac xc + Bc (w - w0) + Bs (u - u0)``, ``u = clip(u0 + Cc xc + Dc (w - w0))``
    (shapes ``(nc, nc)``, ``(nc, nw)``, ``(m, nc)``, ``(m, nw)``, ``Bs (nc, m)``; ``w0 (nw,)``,
    ``u0 (m,)``, ``xc0 (nc,)`` the state after ``reset()``, ``Fc (nc, nw)`` its first-sample
    map, ``windup (nc,)`` the conditionally integrated states; see the module docstring).
    ``Bs``, ``Fc`` and ``windup`` default to zeros / none."""

    Ac: np.ndarray
    Bc: np.ndarray
    Cc: np.ndarray
    Dc: np.ndarray
    w0: np.ndarray
    u0: np.ndarray
    xc0: np.ndarray
    u_min: np.ndarray
    u_max: np.ndarray
    Bs: np.ndarray | None = None
    Fc: np.ndarray | None = None
    windup: np.ndarray | None = None

    def __post_init__(self) -> None:
        for name, nd in (("Ac", 2), ("Bc", 2), ("Cc", 2), ("Dc", 2), ("w0", 1), ("u0", 1),
                         ("xc0", 1), ("u_min", 1), ("u_max", 1)):
            object.__setattr__(self, name, _arr(getattr(self, name), nd))
        nc, nw, m = self.Ac.shape[0], self.Dc.shape[1], self.Dc.shape[0]
        for name, shape in (("Bs", (nc, m)), ("Fc", (nc, nw))):
            value = getattr(self, name)
            object.__setattr__(self, name, np.zeros(shape) if value is None else _arr(value, 2))
        windup = np.zeros(nc, dtype=bool) if self.windup is None else np.asarray(self.windup)
        object.__setattr__(self, "windup", np.ascontiguousarray(windup, dtype=bool))
        ok = (self.Ac.shape == (nc, nc) and self.Bc.shape == (nc, nw) and self.Cc.shape == (m, nc)
              and self.w0.shape == (nw,) and self.u0.shape == (m,) and self.xc0.shape == (nc,)
              and self.Bs.shape == (nc, m) and self.Fc.shape == (nc, nw)
              and self.windup.shape == (nc,))
        if not ok:
            raise ParameterError("ControllerForm: inconsistent matrix shapes")


@dataclass(frozen=True, eq=False)
class EstimatorForm:
    """``x_hat = Ae x_hat_prev + Be u_prev + Le y + ce``."""

    Ae: np.ndarray
    Be: np.ndarray
    Le: np.ndarray
    ce: np.ndarray

    def __post_init__(self) -> None:
        for name, nd in (("Ae", 2), ("Be", 2), ("Le", 2), ("ce", 1)):
            object.__setattr__(self, name, _arr(getattr(self, name), nd))
