"""Issue 19: each nonlinear controller's own check on the nominal plant, and the conformance of
every new controller to the runtime contract.

* flatness: the linearizing law cancels the model exactly, the error obeys the designed
  linear system ``e' = A_cl e`` to 1e-9 (relative), on every single-axis plant;
* backstepping: ``V = |M e|^2 / 2`` decreases along nominal trajectories, at the rate
  ``-sum c_k z_k^2`` the design states;
* smc: the boundary layer is reached in ``(|s0| - phi) / eta``;
* gs-lqi: the frozen-point loops are stable along the schedule;
* nmpc: the RK4 sensitivities are the derivatives of the plant's own RK4 step.
"""

import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from maglab.control.nonlinear import error_companion
from maglab.control.nonlinear.nmpc import rk4_sensitivities
from maglab.errors import ParameterError
from maglab.experiments.designs import CONTROLLER_NAMES, design_controller
from maglab.experiments.nonlinear_designs import NONLINEAR_CONTROLLER_NAMES
from maglab.linear import equilibrium
from maglab.plants import get_plant
from maglab.plants.compiled import kernel_spec

PLANTS = ("agh", "inteco-rig", "manna", "magnetoshield")
FLAT = ("flatness", "backstepping", "smc", "super-twisting")
POS = {"agh": 0.015, "inteco-rig": 0.010, "manna": 0.5, "magnetoshield": 0.0145}
SPAN = {"agh": 0.004, "inteco-rig": 0.003, "manna": 0.1, "magnetoshield": 0.0015}


@pytest.fixture(scope="module", params=PLANTS)
def plant(request):
    return get_plant(request.param)


def _jerk_numpy(plant, x, u):
    """``a' = (da/dx) . f`` from the plant's own numpy methods (not the compiled kernels)."""
    ip, ic = plant.position_index, plant.current_index
    iv = ({0, 1, 2} - {ip, ic}).pop()
    f = plant.f(x, np.array([u]))
    A, _ = plant.jacobians(x, np.array([u]))
    return float(A[iv] @ f), f, iv


def _draws(plant, rng, count=40):
    pos, span = POS[plant.name], SPAN[plant.name]
    ip, ic = plant.position_index, plant.current_index
    iv = ({0, 1, 2} - {ip, ic}).pop()
    for _ in range(count):
        p = pos + rng.uniform(-span, span)
        x = equilibrium(plant, position=p).x.copy()
        x[iv] = rng.uniform(-0.02, 0.02) * span / 0.004
        x[ic] *= 1 + rng.uniform(-0.03, 0.03)
        q = np.array([pos + rng.uniform(-span, span) / 4, 0.0, 0.0, 0.0])
        q[1:] = rng.normal(0, 1, 3) * np.array([1e-2, 1e-1, 1.0]) * span / 0.004
        yield x, q, rng.uniform(-1e-4, 1e-4) * span / 0.004


@pytest.mark.parametrize("name", FLAT)
def test_linearizing_law_cancels_the_model_exactly(plant, name):
    ctrl = design_controller(name, plant)
    rng = np.random.default_rng(19)
    checked = 0
    for x, q, xi in _draws(plant, rng):
        u, clipped, e = ctrl.law(x, q, xi)
        if clipped:
            continue
        jerk, f, iv = _jerk_numpy(plant, x, u)
        # e = (xi, p - rf, v - rf', a - rf''): its derivative on the plant, the planned
        # trajectory moving as (rf', rf'', rf''')
        de = np.array([e[1], e[2], e[3], jerk - q[3]])
        want = np.array([e[1], e[2], e[3], ctrl.correction(e)])
        scale = np.abs(want).max() + abs(q[3])
        assert np.max(np.abs(de - want)) <= 1e-9 * scale
        if name == "flatness":
            assert np.max(np.abs(de - ctrl.A_cl @ e)) <= 1e-9 * scale
        checked += 1
    assert checked >= 30


def test_flatness_error_dynamics_have_the_designed_poles(plant):
    ctrl = design_controller("flatness", plant)
    assert np.allclose(np.sort_complex(np.linalg.eigvals(ctrl.A_cl)), ctrl.poles, atol=1e-6)
    assert np.array_equal(error_companion(ctrl.gains), ctrl.A_cl)


def _closed_loop_rhs(ctrl, plant, q):
    def rhs(t, y):
        x, xi = y[:3], y[3]
        u, _, e = ctrl.law(x, q, xi)
        return np.concatenate([plant.f(x, np.array([u])), [e[1]]])
    return rhs


def test_backstepping_lyapunov_function_decreases_along_nominal_trajectories(plant):
    ctrl = design_controller("backstepping", plant)
    pos, span = POS[plant.name], SPAN[plant.name]
    q = np.array([pos, 0.0, 0.0, 0.0])
    for offset in (-span / 4, span / 4):
        x0 = equilibrium(plant, position=pos + offset).x
        t_end = 8.0 / min(ctrl.c)
        sol = solve_ivp(_closed_loop_rhs(ctrl, plant, q), (0, t_end), np.append(x0, 0.0),
                        rtol=1e-10, atol=1e-13, dense_output=True)
        assert sol.success
        ts = np.linspace(0, t_end, 400)
        Y = sol.sol(ts).T
        E, clipped = [], []
        for y in Y:
            _, c, e = ctrl.law(y[:3], q, y[3])
            E.append(e)
            clipped.append(c)
        E = np.array(E)
        assert not any(clipped)
        V = ctrl.lyapunov(E)
        assert np.all(np.diff(V) < 0)
        assert V[-1] < 1e-4 * V[0]
        # the rate along the trajectory is the one written down, V' = -sum c z^2
        dV = np.gradient(V, ts)
        rate = ctrl.lyapunov_rate(E)
        assert np.max(np.abs(dV[5:-5] - rate[5:-5])) < 1e-2 * np.abs(rate).max()


def test_sliding_surface_is_reached_in_the_designed_time():
    plant = get_plant("agh")
    ctrl = design_controller("smc", plant)
    q = np.array([0.015, 0.0, 0.0, 0.0])
    # start at rest 6 mm below the set point with the current of 15 mm: s0 = l1 e0 + a0
    x0 = equilibrium(plant, position=0.015).x.copy()
    x0[0] = 0.021
    _, clipped, e0 = ctrl.law(x0, q, 0.0)
    s0 = float(ctrl.sliding(e0))
    assert abs(s0) > 2 * ctrl.phi and not clipped
    t_r = ctrl.reaching_time(s0)

    def layer(t, y):
        return abs(float(ctrl.sliding(ctrl.law(y[:3], q, y[3])[2]))) - ctrl.phi

    layer.terminal = True
    sol = solve_ivp(_closed_loop_rhs(ctrl, plant, q), (0, 1.0), np.append(x0, 0.0),
                    events=layer, rtol=1e-10, atol=1e-13, max_step=1e-3)
    (t_hit,) = sol.t_events[0]
    assert t_hit == pytest.approx(t_r, rel=1e-6)
    assert t_r == pytest.approx((abs(s0) - ctrl.phi) / ctrl.eta)


def test_gain_schedule_frozen_points_are_stable_along_the_travel(plant):
    ctrl = design_controller("gs-lqi", plant)
    radii = ctrl.frozen_point_radii()
    assert radii.shape[0] == 4 * (len(ctrl.nodes) - 1) + 1
    assert np.all(radii[:, 1] < 1.0) and ctrl.max_frozen_radius == radii[:, 1].max()
    lo, hi = plant.position_bounds
    # the schedule spans the feasible travel within a margin of each end
    assert ctrl.nodes[0] - lo <= 0.1 * (hi - lo) + 1e-12
    # stated interpolation: piecewise linear between nodes
    mid = 0.5 * (ctrl.nodes[0] + ctrl.nodes[1])
    Kx, Ki = ctrl.gains(mid)
    assert np.allclose(Kx, 0.5 * (ctrl.Kx[0] + ctrl.Kx[1]))
    assert Ki == pytest.approx(0.5 * (ctrl.Ki[0] + ctrl.Ki[1]))


def _rk4(plant, x, u, h):
    f = lambda z: plant.f(z, np.array([u]))  # noqa: E731
    k1 = f(x)
    k2 = f(x + 0.5 * h * k1)
    k3 = f(x + 0.5 * h * k2)
    k4 = f(x + h * k3)
    return x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_nmpc_sensitivities_are_the_derivatives_of_the_plants_rk4_step(plant):
    kind, th = kernel_spec(plant)
    pos = POS[plant.name]
    op = equilibrium(plant, position=pos)
    h = 1e-3
    X = np.array([op.x, op.x * (1 + 0.01)])
    U = np.array([op.u[0], op.u[0] * 1.02])
    Xn, A, B = np.empty((2, 3)), np.empty((2, 3, 3)), np.empty((2, 3))
    rk4_sensitivities(kind, th, X, U, h, 1, 1e-7, Xn, A, B)
    for j in range(2):
        assert np.allclose(Xn[j], _rk4(plant, X[j], U[j], h), rtol=1e-12, atol=1e-15)
        eps = 1e-6 * np.maximum(np.abs(X[j]), 1e-2)
        fd = np.column_stack([(_rk4(plant, X[j] + np.eye(3)[i] * eps[i], U[j], h)
                               - _rk4(plant, X[j] - np.eye(3)[i] * eps[i], U[j], h))
                              / (2 * eps[i]) for i in range(3)])
        assert np.allclose(A[j], fd, rtol=1e-5, atol=1e-8)
        du = 1e-6
        fdu = (_rk4(plant, X[j], U[j] + du, h) - _rk4(plant, X[j], U[j] - du, h)) / (2 * du)
        assert np.allclose(B[j], fdu, rtol=1e-5, atol=1e-10)


# ------------------------------------------------------------------------ conformance
def test_names_are_standard_designs():
    assert set(NONLINEAR_CONTROLLER_NAMES) == {"flatness", "backstepping", "smc",
                                               "super-twisting", "gs-lqi", "nmpc"}
    assert set(NONLINEAR_CONTROLLER_NAMES) <= set(CONTROLLER_NAMES)


@pytest.mark.parametrize("name", NONLINEAR_CONTROLLER_NAMES)
def test_runtime_contract(plant, name):
    ctrl = design_controller(name, plant)
    assert ctrl.Ts > 0 and ctrl.needs == "state" and ctrl.n_inputs == 1
    assert ctrl.linear_form() is None
    lo, hi = plant.input_bounds
    pos, span = POS[plant.name], SPAN[plant.name]
    rng = np.random.default_rng(7)
    xs = []
    for _ in range(25):
        x = equilibrium(plant, position=pos + rng.uniform(-span, span)).x
        xs.append(x * (1 + rng.normal(0, 0.01, 3)))
    refs = pos + rng.uniform(-span, span, 25)

    def run():
        ctrl.reset()
        return np.array([ctrl.step(x, r) for x, r in zip(xs, refs, strict=True)])

    first = run()
    assert first.shape == (25, 1) and np.all(np.isfinite(first))
    assert np.all(first >= lo[0]) and np.all(first <= hi[0])
    assert np.array_equal(first, run())  # reset gives a deterministic replay
    assert isinstance(ctrl.last_info.get("saturated"), bool)
    with pytest.raises(ParameterError, match="shape"):
        ctrl.step(np.zeros(2), pos)


def test_nonlinear_designs_refuse_the_double_coil_and_the_platen():
    with pytest.raises(ParameterError, match="single-coil|3 states"):
        design_controller("flatness", get_plant("inteco", coils="double"))
    with pytest.raises(ParameterError, match="single-axis"):
        design_controller("smc", get_plant("platen"))


def test_super_twisting_gains_follow_levant():
    ctrl = design_controller("super-twisting", get_plant("agh"))
    L = 2000.0
    assert ctrl.k1 == pytest.approx(1.5 * math.sqrt(L)) and ctrl.k2 == pytest.approx(1.1 * L)


def test_cli_design_and_saved_design_round_trip(tmp_path, capsys):
    import json

    from maglab.cli import main
    from maglab.experiments.nonlinear_designs import load_nonlinear_design

    path = tmp_path / "bs.toml"
    code = main(["design", "backstepping", "agh", "--at", "15mm", "--json", "--save", str(path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    r = json.loads(out)
    assert r["method"] == "backstepping" and r["needs"] == "state" and r["Ts"] == 2e-3
    assert len(r["closed_loop_poles"]) == 4 and all(re < 0 for re, _ in r["closed_loop_poles"])
    assert r["design"]["c"] == [8.0, 20.0, 25.0, 30.0]
    again = load_nonlinear_design(path)
    ref = design_controller("backstepping", get_plant("agh"))
    assert np.array_equal(again.K, ref.K) and again.Ts == ref.Ts
    x = equilibrium(get_plant("agh"), position=0.016).x
    assert np.array_equal(again.step(x, 0.015), ref.step(x, 0.015))
