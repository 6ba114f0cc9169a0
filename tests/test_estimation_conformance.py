"""Every estimator follows the contract (reset / update, absolute SI signals) and converges on
the discrete linear model of the rig driven by a seeded noise sequence."""

import numpy as np
import pytest
import scipy.linalg

from maglab import estimation as E
from maglab.errors import MaglabError
from maglab.linear import equilibrium, linearize
from maglab.plants import get_plant

TS = 1e-3
G = [[0, 0], [1, 0], [0, 1]]
QN = [10, 10]
RN = [7.254756e-10, 4.207942e-05]
P0 = np.diag([1e-6, 1e-2, 1e-2])
SENSOR_STD = np.array([2.7e-5, 6.5e-3])  # the rig's sensor noise (data README, section 4.2.2)


@pytest.fixture(scope="module")
def rig():
    plant = get_plant("inteco-rig")
    op = equilibrium(plant, z=0.010)
    return plant, op, linearize(plant, op, outputs=("z", "I1"))


FACTORIES = {
    "luenberger-poles": lambda plant, model: E.luenberger(model, poles=[-500, -400, -400], Ts=TS),
    "luenberger-riccati": lambda plant, model: E.luenberger(
        model, Q=[1e-3, 10, 10], R=[7e-13, 4e-8], Ts=TS
    ),
    "kalman": lambda plant, model: E.kalman(model, G=G, Qn=QN, Rn=RN, Ts=TS),
    "kalman-tv": lambda plant, model: E.kalman(
        model, G=G, Qn=QN, Rn=RN, Ts=TS, steady_state=False, P0=P0
    ),
    "kalman-discrete-model": lambda plant, model: E.kalman(
        model.discretize(TS), G=G, Qn=np.diag([1e-2, 1e-2]), Rn=np.array(RN) / TS
    ),
    "low-pass": lambda plant, model: E.low_pass(model, Ts=TS),
    "finite-difference": lambda plant, model: E.finite_difference(model, Ts=TS),
    "ekf": lambda plant, model: E.ekf(plant, Ts=TS, G=G, Qn=QN, Rn=RN, P0=P0),
    "ukf": lambda plant, model: E.ukf(plant, Ts=TS, G=G, Qn=QN, Rn=RN, P0=P0),
}
MODEL_BASED = {"luenberger-poles", "kalman", "kalman-tv", "kalman-discrete-model", "ekf", "ukf"}


@pytest.fixture(scope="module")
def linear_run(rig):
    """A seeded run of the discrete (ZOH) linear model under a stabilizing LQ state feedback
    with a 3 Hz excitation, process noise on v and I1 and the rig's sensor noise."""
    _, op, model = rig
    d = model.discretize(TS)
    Ad, Bd, C = np.asarray(d.A), np.asarray(d.B), np.asarray(d.C)
    Q, R = np.diag([25000.0, 0.0, 0.16]), np.array([[0.5]])
    S = scipy.linalg.solve_discrete_are(Ad, Bd, Q, R)
    K = np.linalg.solve(R + Bd.T @ S @ Bd, Bd.T @ S @ Ad)
    rng = np.random.default_rng(1)
    n_steps = 800
    x, u_prev = op.x.copy(), op.u.copy()
    X, Y, U = [], [], []
    for k in range(n_steps):
        X.append(x.copy())
        Y.append(C @ x + SENSOR_STD * rng.standard_normal(2))
        U.append(u_prev.copy())
        u = op.u - K @ (x - op.x) + 0.01 * np.sin(2 * np.pi * 3 * k * TS)
        w = np.array([0.0, 3e-3, 3e-3]) * rng.standard_normal(3)
        x = op.x + Ad @ (x - op.x) + Bd @ (u - op.u) + w
        u_prev = u
    return np.array(X), np.array(Y), np.array(U)


@pytest.fixture(params=sorted(FACTORIES))
def estimator(request, rig):
    plant, _, model = rig
    return request.param, FACTORIES[request.param](plant, model)


def test_follows_the_protocol(estimator, rig):
    name, est = estimator
    _, op, _ = rig
    assert isinstance(est, E.Estimator)
    assert est.Ts == pytest.approx(TS)
    assert est.n_states == 3 and est.n_outputs == 2
    assert est.state_names == ("z", "v", "I1") and est.output_names == ("z", "I1")
    # a small P0: the UKF's sigma points then see no curvature of the force law (with a large
    # current variance the mean force over the points exceeds the force at the mean)
    est.reset(op.x, P0=np.diag([1e-12, 1e-8, 1e-8]))
    x = est.update(op.x[[0, 2]], op.u)
    assert x.shape == (3,) and x.dtype == float
    # absolute signals: at the equilibrium the estimate stays there
    assert np.all(np.abs(x - op.x) <= [1e-9, 5e-6, 1e-6]), x - op.x


def test_reset_gives_the_same_run_bit_for_bit(estimator, linear_run, rig):
    name, est = estimator
    _, op, _ = rig
    _, Y, U = linear_run
    x0 = op.x + [2e-4, 0.01, 0.02]
    runs = []
    for _ in range(2):
        est.reset(x0)
        out = []
        for k in range(50):
            x = est.update(Y[k], U[k])
            out.append(x.copy())
            x[:] = 0.0  # the returned array is the caller's: mutating it changes nothing
        runs.append(np.array(out))
    np.testing.assert_array_equal(runs[0], runs[1])


def test_rejects_wrong_shapes(estimator, rig):
    name, est = estimator
    _, op, _ = rig
    with pytest.raises(MaglabError):
        est.reset(op.x[:2])
    est.reset(op.x)
    with pytest.raises(MaglabError):
        est.update(np.zeros(3), op.u)
    with pytest.raises(MaglabError):
        est.update(op.x[[0, 2]], np.zeros(2))


def test_converges_on_the_discrete_linear_model(estimator, linear_run, rig):
    name, est = estimator
    _, op, _ = rig
    X, Y, U = linear_run
    est.reset(op.x + [5e-4, 0.02, 0.05])
    XH = np.array([est.update(Y[k], U[k]) for k in range(len(Y))])
    rms = np.sqrt(np.mean((XH - X)[-300:] ** 2, axis=0))
    if name in MODEL_BASED:
        # below the position sensor's noise (2.7e-5 m), velocity to 1 cm/s
        assert rms[0] < 2.2e-5 and rms[1] < 0.01 and rms[2] < 0.005, rms
    else:
        assert rms[0] < 5e-5 and rms[1] < 0.05 and rms[2] < 0.01, rms
    assert np.all(np.isfinite(XH))


def test_linear_form_reproduces_update(estimator, linear_run, rig):
    name, est = estimator
    _, op, _ = rig
    _, Y, U = linear_run
    form = getattr(est, "linear_form", lambda: None)()
    if form is None:
        assert name in {"kalman-tv", "ekf", "ukf"}
        return
    est.reset(op.x)
    x = op.x.copy()
    for k in range(30):
        x = form.Ae @ x + form.Be @ U[k] + form.Le @ Y[k] + form.ce
        np.testing.assert_allclose(est.update(Y[k], U[k]), x, rtol=1e-12, atol=1e-12)
