"""Cost of one estimator step: our Kalman filter against filterpy's on the same problem, and
our EKF / UKF, in the same run.

    .venv/bin/python benchmarks/bench_estimation.py [--calls N] [--rounds R]

Problem: the ``inteco-rig`` linearization at 10 mm (3 states; outputs z and I1), Ts = 1 ms,
the rig's Kalman design (seed 001 eq. 56 / data README: G = [[0, 0], [1, 0], [0, 1]],
Qn = diag(10, 10), Rn = diag(7.254756e-10, 4.207942e-05)) on a fixed sequence of noisy
measurements. filterpy's ``KalmanFilter`` gets the same discrete matrices (Ad, Bd, C, Qd, Rd)
and runs ``predict(u)`` + ``update(z)`` in deviations. Times are medians over ``rounds`` of
``calls`` steps (per step, microseconds). Targets (issue 3): KF step <= 3 us and >= 5x faster
than filterpy; EKF step <= 30 us.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from maglab.estimation import ekf, kalman, ukf
from maglab.linear import equilibrium, linearize
from maglab.plants import get_plant

TS = 1e-3
G = [[0, 0], [1, 0], [0, 1]]
QN = [10, 10]
RN = [7.254756e-10, 4.207942e-05]


def median_step(step, data, rounds: int) -> float:
    """Median over ``rounds`` of the time per call of ``step(y, u)`` over ``data`` [us]."""
    Y, U = data
    times = []
    for _ in range(rounds):
        t0 = time.perf_counter()
        for k in range(len(Y)):
            step(Y[k], U[k])
        times.append((time.perf_counter() - t0) / len(Y))
    return float(np.median(times)) * 1e6


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--calls", type=int, default=2000, help="steps per round")
    parser.add_argument("--rounds", type=int, default=15, help="rounds (median taken)")
    args = parser.parse_args()
    from filterpy.kalman import KalmanFilter as FilterpyKF
    from filterpy.kalman import MerweScaledSigmaPoints
    from filterpy.kalman import UnscentedKalmanFilter as FilterpyUKF

    plant = get_plant("inteco-rig")
    op = equilibrium(plant, z=0.010)
    model = linearize(plant, op, outputs=("z", "I1"))
    rng = np.random.default_rng(0)
    Y = op.x[[0, 2]] + np.array([2.7e-5, 6.5e-3]) * rng.standard_normal((args.calls, 2))
    U = op.u + 0.01 * rng.standard_normal((args.calls, 1))
    data = (list(Y), list(U))

    kf = kalman(model, G=G, Qn=QN, Rn=RN, Ts=TS)
    kf.reset(op.x)
    tv = kalman(model, G=G, Qn=QN, Rn=RN, Ts=TS, steady_state=False)
    tv.reset(op.x)

    fp = FilterpyKF(dim_x=3, dim_z=2, dim_u=1)
    fp.F, fp.B, fp.H = np.array(kf.Ad), np.array(kf.Bd), np.array(model.C)
    fp.Q, fp.R, fp.P = np.array(kf.Qd), np.array(kf.Rd), np.array(kf.P_post)
    y_op, u_op = model.C @ op.x, op.u

    def filterpy_step(y, u):
        fp.predict(u=u - u_op)
        fp.update(y - y_op)

    e = ekf(plant, Ts=TS, G=G, Qn=QN, Rn=RN)
    e.reset(op.x)
    e.update(Y[0], U[0])  # compile (or load the cached compilation) outside the timing
    e_py = ekf(plant, Ts=TS, G=G, Qn=QN, Rn=RN, fast=False)
    e_py.reset(op.x)
    uk = ukf(plant, Ts=TS, G=G, Qn=QN, Rn=RN, noise="discrete")
    uk.reset(op.x, P0=np.array(kf.P_post))
    uk.update(Y[0], U[0])

    points = MerweScaledSigmaPoints(3, alpha=0.1, beta=2.0, kappa=0.0)
    u_hold = {"u": op.u}
    fpu = FilterpyUKF(dim_x=3, dim_z=2, dt=TS, points=points, hx=lambda x: x[[0, 2]],
                      fx=lambda x, dt: uk.model.propagate(x, u_hold["u"]))
    fpu.x, fpu.P = op.x.copy(), np.array(kf.P_post)
    fpu.Q, fpu.R = np.array(uk.Qc), np.array(uk.Rd)

    def filterpy_ukf_step(y, u):
        u_hold["u"] = u
        fpu.predict()
        fpu.update(y)

    short = (data[0][:200], data[1][:200])
    r = args.rounds
    t_kf = median_step(kf.update, data, r)
    t_tv = median_step(tv.update, data, r)
    t_fp = median_step(filterpy_step, data, r)
    t_ekf = median_step(e.update, data, r)
    t_ekf_py = median_step(e_py.update, short, max(3, r // 3))
    t_ukf = median_step(uk.update, short, max(3, r // 3))
    t_fpu = median_step(filterpy_ukf_step, short, max(3, r // 3))

    print(f"inteco-rig at 10 mm, 3 states, outputs z and I1, Ts = 1 ms; medians of {r} rounds "
          f"of {args.calls} steps")
    print(f"KF steady-state (maglab, affine fast path):   {t_kf:8.2f} us/step")
    print(f"KF time-varying (maglab, Joseph update):       {t_tv:8.2f} us/step")
    print(f"filterpy KalmanFilter predict + update:        {t_fp:8.2f} us/step")
    print(f"  ratio filterpy / maglab steady-state:        {t_fp / t_kf:8.1f} x")
    print(f"EKF (maglab, compiled kernels):                {t_ekf:8.2f} us/step")
    print(f"EKF (maglab, plant methods, no kernel):        {t_ekf_py:8.2f} us/step")
    print(f"UKF (maglab, compiled propagation):            {t_ukf:8.2f} us/step")
    print(f"filterpy UnscentedKalmanFilter (same RK4):     {t_fpu:8.2f} us/step")
    print(f"  ratio filterpy UKF / maglab UKF:             {t_fpu / t_ukf:8.1f} x")
    print("targets: KF <= 3 us: {}; KF >= 5x filterpy: {}; EKF <= 30 us: {}".format(
        "met" if t_kf <= 3 else "MISSED", "met" if t_fp / t_kf >= 5 else "MISSED",
        "met" if t_ekf <= 30 else "MISSED"))


if __name__ == "__main__":
    main()
