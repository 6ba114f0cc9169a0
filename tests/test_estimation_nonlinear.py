"""EKF and UKF on the nonlinear plant: compiled kernels equal the plants' own f and Jacobians,
the fast and generic paths agree, the UKF matches filterpy's, and both filters track the
nonlinear rig (simulated here with our own RK4) with errors well below the sensor noise."""

import numpy as np
import pytest
import scipy.linalg
from hypothesis import given
from hypothesis import strategies as st

from maglab.errors import DesignError, MaglabError, ParameterError
from maglab.estimation import _compiled, ekf, kalman, merwe_weights, sigma_points, ukf
from maglab.linear import equilibrium, linearize
from maglab.plants import get_plant

TS = 1e-3
G = [[0, 0], [1, 0], [0, 1]]
SENSOR_STD = np.array([2.7e-5, 6.5e-3])  # position [m], current [A] (seed 001 section 4.2.2)
PROCESS_STD = np.array([2e-3, 2e-3])  # per sample, on v [m/s] and I1 [A]

CONFIGS = [
    ("inteco-rig", {}),
    ("inteco", {"model": "full"}),
    ("inteco", {"coils": "double"}),
    ("inteco", {"model": "full", "coils": "double"}),
    ("manna", {}),
    ("agh", {}),
]


def _random_state(plant, unit):
    """A state and input scaled from ``unit`` values in [0, 1)."""
    name = type(plant).__name__
    if name == "IntecoPlant":
        gap = plant.params.gap
        x = [0.002 + unit[0] * (gap - 0.004), 2 * unit[1] - 1, 3 * unit[2]]
        u = [unit[3]]
        if plant.double:
            x.append(3 * unit[4])
            u.append(unit[5])
    elif name == "MannaPlant":
        x, u = [5 * unit[0], 0.05 + unit[1], 2 * unit[2] - 1], [24 * unit[3]]
    else:
        x, u = [0.025 * unit[0], 2 * unit[1] - 1, 2.5 * unit[2]], [10 * unit[3]]
    return np.array(x), np.array(u)


@pytest.mark.parametrize("name, options", CONFIGS)
@given(unit=st.lists(st.floats(0, 1, exclude_max=True), min_size=6, max_size=6))
def test_kernel_equals_plant(name, options, unit):
    plant = get_plant(name, **options)
    kind, theta = _compiled.kernel_spec(plant)
    x, u = _random_state(plant, unit)
    f = plant.f(x, u)
    np.testing.assert_allclose(_compiled.f(kind, theta, x, u), f, rtol=1e-12,
                               atol=1e-12 * (1 + np.abs(f).max()))
    A, _ = plant.jacobians(x, u)
    np.testing.assert_allclose(_compiled.jac(kind, theta, x, u), A, rtol=1e-12,
                               atol=1e-12 * (1 + np.abs(A).max()))


def test_unknown_plant_types_have_no_kernel():
    from dataclasses import dataclass

    from maglab.plants import MannaPlant

    @dataclass(frozen=True)
    class Tweaked(MannaPlant):
        pass

    assert _compiled.kernel_spec(Tweaked()) is None
    assert not ekf(Tweaked(), Ts=TS, Qn=np.eye(3), Rn=[1e-6, 1e-4]).fast


@pytest.mark.parametrize("name, options", CONFIGS)
def test_fast_and_generic_paths_agree(name, options):
    plant = get_plant(name, **options)
    pos = 0.5 if name == "manna" else 0.012
    op = equilibrium(plant, position=pos)
    n, p = len(plant.states), len(plant.outputs)
    rng = np.random.default_rng(2)
    y0 = plant.h(op.x, op.u)
    runs = []
    for fast in (True, False):
        est = ekf(plant, Ts=TS, Qn=np.full(n, 1e-2), Rn=np.full(p, 1e-6), substeps=2, fast=fast)
        assert est.fast == fast
        est.reset(op.x * 1.01)
        rng = np.random.default_rng(2)
        runs.append([est.update(y0 + 1e-4 * rng.standard_normal(p), op.u) for _ in range(40)])
    np.testing.assert_allclose(runs[0], runs[1], rtol=1e-10, atol=1e-13)


def test_ukf_matches_filterpy():
    from filterpy.kalman import MerweScaledSigmaPoints
    from filterpy.kalman import UnscentedKalmanFilter as FPUKF

    plant = get_plant("inteco-rig")
    op = equilibrium(plant, z=0.010)
    Qn, Rn = PROCESS_STD**2, SENSOR_STD**2
    ours = ukf(plant, Ts=TS, G=G, Qn=Qn, Rn=Rn, noise="discrete", fast=False)
    P0 = np.diag([1e-8, 1e-3, 1e-3])
    ours.reset(op.x, P0=P0)

    def fx(x, dt):
        return ours.model.propagate(np.asarray(x, dtype=float), op.u)

    points = MerweScaledSigmaPoints(3, alpha=0.1, beta=2.0, kappa=0.0)
    fp = FPUKF(dim_x=3, dim_z=2, dt=TS, fx=fx, hx=lambda x: x[[0, 2]], points=points)
    fp.x, fp.P = op.x.copy(), P0.copy()
    fp.Q, fp.R = np.array(G) @ np.diag(Qn) @ np.array(G).T, np.diag(Rn)
    np.testing.assert_allclose(points.Wm, ours.Wm)
    np.testing.assert_allclose(points.Wc, ours.Wc)
    rng = np.random.default_rng(8)
    for _ in range(10):
        y = op.x[[0, 2]] + SENSOR_STD * rng.standard_normal(2)
        x = ours.update(y, op.u)
        fp.predict()
        fp.update(y)
        np.testing.assert_allclose(x, fp.x, rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(ours.covariance, fp.P, rtol=1e-6, atol=1e-14)


def test_sigma_points_recover_mean_and_covariance():
    rng = np.random.default_rng(0)
    A = rng.standard_normal((3, 3))
    P, x = A @ A.T + 0.1 * np.eye(3), rng.standard_normal(3)
    lam, Wm, Wc = merwe_weights(3, alpha=0.1, beta=2.0, kappa=0.0)
    X = sigma_points(x, P, lam)
    np.testing.assert_allclose(Wm @ X, x)
    np.testing.assert_allclose(((X - x).T * (Wc - np.eye(7)[0] * (1 - 0.01 + 2))) @ (X - x), P,
                               rtol=1e-9)
    assert Wm.sum() == pytest.approx(1.0)
    # a covariance that lost definiteness to rounding still gives points
    bad = np.diag([1.0, 1.0, -1e-18])
    assert np.all(np.isfinite(sigma_points(x, bad, lam)))


@pytest.fixture(scope="module")
def nonlinear_run():
    """The rig under LQ state feedback stepping between 7 and 13 mm (far outside the 10 mm
    linearization), integrated with RK4 (5 steps per sample) of ``plant.f``, with process
    noise on v and I1 and the rig's sensor noise."""
    plant = get_plant("inteco-rig")
    op = equilibrium(plant, z=0.010)
    d = linearize(plant, op).discretize(TS)
    S = scipy.linalg.solve_discrete_are(d.A, d.B, np.diag([25000.0, 0, 0.16]), [[0.5]])
    K = np.linalg.solve(0.5 + d.B.T @ S @ d.B, d.B.T @ S @ d.A)
    targets = {r: equilibrium(plant, z=r) for r in (0.007, 0.013)}
    rng = np.random.default_rng(7)
    x, u_prev = op.x.copy(), op.u.copy()
    X, Y, U = [], [], []
    h = TS / 5
    for k in range(600):
        X.append(x.copy())
        Y.append(x[[0, 2]] + SENSOR_STD * rng.standard_normal(2))
        U.append(u_prev.copy())
        tg = targets[0.007 if (k // 150) % 2 == 0 else 0.013]
        u = np.clip(tg.u - K @ (x - tg.x), 0.0, 1.0)
        for _ in range(5):
            k1 = plant.f(x, u)
            k2 = plant.f(x + h / 2 * k1, u)
            k3 = plant.f(x + h / 2 * k2, u)
            k4 = plant.f(x + h * k3, u)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        x = x + np.r_[0.0, PROCESS_STD] * rng.standard_normal(3)
        u_prev = u
    X = np.array(X)
    assert X[:, 0].min() < 0.0068 and X[:, 0].max() > 0.0128  # really nonlinear excursions
    return plant, op, X, np.array(Y), np.array(U)


def _rms_error(est, run):
    plant, op, X, Y, U = run
    est.reset(op.x + [1e-4, 0.01, 0.05], P0=np.diag([1e-8, 1e-2, 1e-2]))
    XH = np.array([est.update(Y[k], U[k]) for k in range(len(Y))])
    return np.sqrt(np.mean((XH - X)[100:] ** 2, axis=0))


@pytest.mark.parametrize("make", [ekf, ukf], ids=["ekf", "ukf"])
def test_tracks_the_nonlinear_plant_below_the_sensor_noise(make, nonlinear_run):
    plant, op = nonlinear_run[:2]
    est = make(plant, Ts=TS, G=G, Qn=PROCESS_STD**2, Rn=SENSOR_STD**2, noise="discrete")
    rms = _rms_error(est, nonlinear_run)
    assert rms[0] < 0.6 * SENSOR_STD[0], rms  # position: well below the sensor noise
    assert rms[2] < 0.6 * SENSOR_STD[1], rms  # current likewise
    assert rms[1] < 6e-3, rms  # velocity, which is not measured
    # the linear Kalman filter designed at 10 mm does worse on the current at 7 and 13 mm
    kf = kalman(linearize(plant, op, outputs=("z", "I1")).discretize(TS), G=G,
                Qn=PROCESS_STD**2, Rn=SENSOR_STD**2)
    assert rms[2] < 0.8 * _rms_error(kf, nonlinear_run)[2]


def test_ekf_covariance_stays_symmetric_positive_definite(nonlinear_run):
    plant, op, X, Y, U = nonlinear_run
    est = ekf(plant, Ts=TS, G=G, Qn=[10, 10], Rn=[7.254756e-10, 4.207942e-05])
    est.reset(op.x)
    for k in range(len(Y)):
        est.update(Y[k], U[k])
    P = est.covariance
    assert np.max(np.abs(P - P.T)) <= 1e-12 * np.max(np.abs(P))
    assert np.all(np.linalg.eigvalsh(P) > 0)


def test_continuous_noise_matches_the_linear_kalman_filter():
    # noise="continuous" uses the same Qn, Rn as kalman() on the continuous model: at the
    # equilibrium the EKF's steady covariance is the discrete Riccati one to 0.5 %
    plant = get_plant("inteco-rig")
    op = equilibrium(plant, z=0.010)
    qn, rn = [10, 10], [7.254756e-10, 4.207942e-05]
    est = ekf(plant, Ts=TS, G=G, Qn=qn, Rn=rn)
    est.reset(op.x)
    for _ in range(400):
        est.update(op.x[[0, 2]], op.u)
    kf = kalman(linearize(plant, op, outputs=("z", "I1")), G=G, Qn=qn, Rn=rn, Ts=TS)
    np.testing.assert_allclose(est.covariance, kf.P_post, rtol=5e-3, atol=1e-12)


def test_errors():
    plant = get_plant("inteco-rig")
    with pytest.raises(DesignError, match="output"):
        ekf(plant, Ts=TS, Qn=np.eye(3), Rn=1e-6, outputs=("y",))
    with pytest.raises(DesignError, match="substeps"):
        ekf(plant, Ts=TS, Qn=np.eye(3), Rn=[1e-6, 1e-4], substeps=0)
    with pytest.raises(ParameterError, match="noise"):
        ukf(plant, Ts=TS, Qn=np.eye(3), Rn=[1e-6, 1e-4], noise="white")
    with pytest.raises(ParameterError, match="alpha"):
        ukf(plant, Ts=TS, Qn=np.eye(3), Rn=[1e-6, 1e-4], alpha=0.0)
    est = ekf(plant, Ts=TS, Qn=np.eye(3), Rn=[1e-6], outputs=("z",))
    with pytest.raises(MaglabError, match="reset"):
        est.update([0.01], [0.4])
