"""Observers and filters: design functions returning runtime estimators.

Every estimator follows :class:`Estimator`: ``Ts``, ``reset(x0, P0=None)`` and
``update(y, u_prev) -> x_hat`` in absolute SI signals.

* :func:`low_pass`, :func:`finite_difference`: position filter / velocity by differences
  (seed 001 6.1, seed 000 6.2.1).
* :func:`luenberger`: pole placement (repeated poles allowed) or Riccati (seed 001 6.2, seed 000
  6.2.2, seed 003 II.E).
* :func:`kalman`: steady-state or time-varying Kalman filter with a process noise input matrix
  (seed 001 6.3).
* :func:`ekf`, :func:`ukf`: extended and unscented Kalman filters on the nonlinear plant (seed
  001 6.4).
* :func:`predict`, :func:`update`: the pure filter steps on arrays.

>>> from maglab.plants import get_plant
>>> from maglab.linear import equilibrium, linearize
>>> plant = get_plant("inteco-rig")
>>> op = equilibrium(plant, z=0.01)
>>> kf = kalman(linearize(plant, op, outputs=("z", "I1")), G=[[0, 0], [1, 0], [0, 1]],
...             Qn=[10, 10], Rn=[7.254756e-10, 4.207942e-05], Ts=1e-3)
>>> kf.reset(op.x)
>>> x_hat = kf.update([0.0101, 0.95], op.u)
"""

from maglab.estimation.base import Estimator
from maglab.estimation.differencing import (
    DifferencingEstimator,
    FiniteDifference,
    LowPassFilter,
    finite_difference,
    low_pass,
)
from maglab.estimation.ekf import ExtendedKalmanFilter, ekf
from maglab.estimation.functions import discretize_noise, kalman_gain, predict, update
from maglab.estimation.kalman import KalmanFilter, kalman
from maglab.estimation.linear_runtime import LinearEstimator
from maglab.estimation.luenberger import LuenbergerObserver, luenberger
from maglab.estimation.placement import observer_gain
from maglab.estimation.ukf import UnscentedKalmanFilter, merwe_weights, sigma_points, ukf

__all__ = [
    "DifferencingEstimator",
    "Estimator",
    "ExtendedKalmanFilter",
    "FiniteDifference",
    "KalmanFilter",
    "LinearEstimator",
    "LowPassFilter",
    "LuenbergerObserver",
    "UnscentedKalmanFilter",
    "discretize_noise",
    "ekf",
    "finite_difference",
    "kalman",
    "kalman_gain",
    "low_pass",
    "luenberger",
    "merwe_weights",
    "observer_gain",
    "predict",
    "sigma_points",
    "ukf",
    "update",
]
