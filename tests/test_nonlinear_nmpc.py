"""The RTI nonlinear MPC (issue 19): its condensed QP, its QP solvers, its closed loop.

* the compiled condensing (backward recursions) equals the multiple-shooting QP condensed by
  explicit prediction matrices, the textbook construction, to rounding;
* every QP backend, given a new Hessian by ``update_hessian``, solves the box QP of
  ``dense_box_qp`` (the conformance test of that part of the backend protocol);
* the closed loop reproduces the first implementation (condensed QP by OSQP alone, recorded
  before the compiled RTI step replaced it) and the three solvers agree where the QP's bounds
  are active.
"""

import json

import numpy as np
import pytest

from maglab.control.nonlinear import nmpc
from maglab.control.nonlinear.nmpc import rk4_sensitivities, rti_qp, rti_update
from maglab.control.qp_solvers import QP_SOLVERS, certified_solution, dense_box_qp, make_backend
from maglab.errors import ParameterError
from maglab.experiments.designs import design_controller, recipe_for
from maglab.experiments.nonlinear_designs import design_nonlinear, load_nonlinear_design
from maglab.linear import equilibrium
from maglab.plants import get_plant
from maglab.sim import ClosedLoop, simulate
from maglab.sim.references import Step

PLANTS = ("agh", "inteco-rig", "manna")


def _plan(ctrl, rng):
    """A plan near the design point, the measured state off it: the RTI buffers' inputs."""
    N = ctrl.horizon
    op = equilibrium(ctrl.plant, position=recipe_for(ctrl.plant).position)
    xb = np.empty((N + 1, 4))
    xb[:, :3] = op.x * (1 + rng.normal(0, 0.01, (N + 1, 3)))
    xb[:, 3] = rng.normal(0, 1e-5, N + 1)
    lo, hi = ctrl.u_min[0], ctrl.u_max[0]
    ub = np.clip(op.u[0] * (1 + rng.normal(0, 0.05, N)), lo, hi)
    X0 = np.concatenate([op.x * (1 + rng.normal(0, 0.01, 3)), [2e-5]])
    return xb, ub, X0, op.x[ctrl.ip]


@pytest.mark.parametrize("name", PLANTS)
def test_compiled_condensing_equals_the_explicit_prediction_matrices(name):
    ctrl = design_controller("nmpc", get_plant(name))
    xb, ub, X0, rf = _plan(ctrl, np.random.default_rng(3))
    N, n = ctrl.horizon, 4
    Aa, Ba, d = np.empty((N, n, n)), np.empty((N, n)), np.empty((N, n))
    Xr, H, g, lo, hi = np.empty(n), np.empty((N, N)), np.empty(N), np.empty(N), np.empty(N)
    ok = rti_qp(ctrl._kind, ctrl._th, xb.copy(), ub.copy(), X0, rf, False, ctrl._grid,
                ctrl._xops, ctrl._uops, ctrl.Q, ctrl.P, ctrl.R, ctrl.Ts, ctrl.ip, 1, ctrl._du,
                ctrl._su, ctrl._cost_scale, ctrl.u_min[0], ctrl.u_max[0], Aa, Ba, d, Xr, H, g,
                lo, hi)
    assert ok
    # the model: the plant's RK4 step and its sensitivities (tested against finite
    # differences in test_nonlinear_controllers), augmented with the integral state
    Xn, A, B = np.empty((N, 3)), np.empty((N, 3, 3)), np.empty((N, 3))
    rk4_sensitivities(ctrl._kind, ctrl._th, np.ascontiguousarray(xb[:N, :3]), ub, ctrl.Ts, 1,
                      ctrl._du, Xn, A, B)
    ip, Ts = ctrl.ip, ctrl.Ts
    Am = np.zeros((N, n, n))
    Am[:, :3, :3] = A
    Am[:, 3, ip], Am[:, 3, 3] = Ts, 1.0
    Bm = np.concatenate([B, np.zeros((N, 1))], axis=1)
    F = np.concatenate([Xn, (xb[:N, 3] + Ts * (xb[:N, ip] - rf))[:, None]], axis=1)
    assert np.allclose(Aa, Am, rtol=0, atol=0) and np.array_equal(Ba, Bm)
    assert np.allclose(d, F - xb[1:], rtol=1e-15, atol=1e-18)
    # explicit prediction: dX = w + Gamma du over the stacked horizon
    Gam = np.zeros((N + 1, n, N))
    w = np.zeros((N + 1, n))
    w[0] = X0 - xb[0]
    for k in range(N):
        w[k + 1] = Am[k] @ w[k] + F[k] - xb[k + 1]
        Gam[k + 1] = Am[k] @ Gam[k]
        Gam[k + 1, :, k] += Bm[k]
    s = min(max(rf, ctrl._grid[0]), ctrl._grid[-1])
    xr = np.array([np.interp(s, ctrl._grid, ctrl._xops[i]) for i in range(3)] + [0.0])
    ur = np.interp(s, ctrl._grid, ctrl._uops)
    assert np.array_equal(Xr, xr)
    Hx = ctrl.R * np.eye(N)
    gx = ctrl.R * (ub - ur)
    for k in range(1, N + 1):
        W = ctrl.Q if k < N else ctrl.P
        Hx += Gam[k].T @ W @ Gam[k]
        gx += Gam[k].T @ W @ (xb[k] + w[k] - xr)
    su, cs = ctrl._su, ctrl._cost_scale
    assert np.allclose(H, Hx * su * su * cs, rtol=1e-10, atol=1e-12 * np.abs(H).max())
    assert np.allclose(g, gx * su * cs, rtol=1e-10, atol=1e-10 * np.abs(g).max())
    assert np.array_equal(H, H.T) and np.linalg.eigvalsh(H)[0] > 0
    assert np.allclose(lo * su, ctrl.u_min[0] - ub) and np.allclose(hi * su, ctrl.u_max[0] - ub)
    # the new plan: the linearized model's rollout of the moves, shifted by one sample
    z = np.linspace(-0.1, 0.1, N)
    xb2, ub2, u = xb.copy(), ub.copy(), np.empty(1)
    assert rti_update(Aa, Ba, d, xb2, ub2, X0, z, True, su, ctrl.u_min[0], ctrl.u_max[0], u)
    plan = xb + w + Gam @ (su * z)
    moves = np.clip(ub + su * z, ctrl.u_min[0], ctrl.u_max[0])
    assert np.allclose(xb2[:N], plan[1:], rtol=1e-12, atol=1e-15)
    assert np.allclose(xb2[N], plan[N]) and u[0] == moves[0]
    assert np.array_equal(ub2[:N - 1], moves[1:]) and ub2[N - 1] == moves[N - 1]
    # a non-finite solution leaves the plan (shifted) and says so
    xb3, ub3 = xb.copy(), ub.copy()
    assert not rti_update(Aa, Ba, d, xb3, ub3, X0, np.full(N, np.nan), True, su,
                          ctrl.u_min[0], ctrl.u_max[0], u)
    assert np.array_equal(xb3[:N], xb[1:]) and u[0] == np.clip(ub[0], ctrl.u_min[0],
                                                                ctrl.u_max[0])


@pytest.mark.parametrize("solver", QP_SOLVERS)
def test_every_backend_takes_a_new_hessian_and_solves_the_box_qp(solver):
    n = 8
    rng = np.random.default_rng(11)
    backend = make_backend(solver, dense_box_qp(n))
    tol = {"daqp": 1e-9, "proxsuite": 1e-7, "osqp": 1e-4}[solver]
    for _ in range(3):  # a new Hessian every solve, some bounds active
        M = rng.normal(size=(n, n))
        H = M @ M.T + 0.5 * np.eye(n)
        q = rng.normal(size=n) * 3
        lo, hi = -np.abs(rng.normal(size=n)) * 0.3, np.abs(rng.normal(size=n)) * 0.3
        backend.update_hessian(H)
        ok, status, _, _, w, _ = backend.solve(q, lo, hi)
        assert ok, status
        ref, _ = certified_solution(H, q, np.eye(n), lo, hi)
        assert np.any(np.isclose(ref, lo) | np.isclose(ref, hi))  # the bounds matter
        assert np.allclose(w[:n], ref, rtol=0, atol=tol)


# the first implementation (the condensed QP by OSQP alone, eps 1e-5), recorded on inteco-rig:
# a 3 mm set-point step at 0.05 s, the true state fed back; u [V] and position [m] at samples
_FIRST_SAMPLES = [50, 60, 70, 80, 100, 150, 200, 300, 450, 599]
_FIRST_U = [0.38822785749124566, 0.3881245831765251, 0.3872865016659916, 0.38564148158365474,
            0.3838930168713019, 0.4106158680137694, 0.44808648431209297, 0.47921285576792755,
            0.4804772765421094, 0.4796597196280215]
_FIRST_P = [0.010000000319095656, 0.010000001159558835, 0.010000090283903869,
            0.010001127986548468, 0.01002020622358472, 0.010437313508216606,
            0.011381353646020111, 0.012749036134265163, 0.013031273360545147,
            0.013006533480882501]


def test_closed_loop_reproduces_the_first_implementation():
    plant = get_plant("inteco-rig")
    pos = recipe_for(plant).position
    ref = Step(initial=pos, final=pos + 3e-3, t_step=0.05, duration=0.6)
    for solver, tol_u in ((None, 1e-5), ("osqp", 2e-6)):
        ctrl = design_nonlinear("nmpc", plant, solver=solver)
        assert ctrl.solver == (solver or "daqp")  # DAQP, the default
        tr = simulate(plant, ClosedLoop(controller=ctrl), ref)
        assert tr.status == "ok"
        # OSQP stopped at 1e-5 (scaled): the recorded inputs are that accurate
        assert np.allclose(tr.inputs[_FIRST_SAMPLES, 0], _FIRST_U, rtol=0, atol=tol_u)
        assert np.allclose(tr.states[_FIRST_SAMPLES, 0], _FIRST_P, rtol=0, atol=1e-8)


def test_solvers_agree_where_the_bounds_are_active():
    plant = get_plant("agh")
    rec = recipe_for(plant)
    ref = Step(initial=rec.position, final=rec.position - 5e-3, t_step=0.02, duration=0.3)
    runs = {}
    for solver in QP_SOLVERS:
        ctrl = nmpc(plant, Ts=rec.Ts, Q=rec.Q, R=rec.R, integral_weight=rec.integral_weight,
                    position=rec.position, shaper_bandwidth=200.0, solver=solver)
        iters = []
        step = ctrl.step

        def counted(x, r, step=step, ctrl=ctrl, iters=iters):
            u = step(x, r)
            iters.append(ctrl.last_info["qp_iterations"])
            return u

        ctrl.step = counted
        tr = simulate(plant, ClosedLoop(controller=ctrl), ref)
        assert tr.status == "ok" and len(iters) == len(tr.time)
        runs[solver] = tr
        if solver == "daqp":  # the active set changed: input bounds active in the plan
            assert max(iters) > 1
    # DAQP exact, ProxQP to 1e-9: the same loop; OSQP to its 1e-5 (scaled) tolerance
    daqp = runs["daqp"]
    assert np.allclose(runs["proxsuite"].inputs, daqp.inputs, rtol=0, atol=1e-6)
    assert np.allclose(runs["osqp"].inputs, daqp.inputs, rtol=0, atol=3e-3)
    assert np.allclose(runs["osqp"].states[:, 0], daqp.states[:, 0], rtol=0, atol=1e-6)


def test_solver_is_a_design_option_saved_with_the_design(tmp_path, capsys):
    from maglab.cli import main

    path = tmp_path / "n.toml"
    code = main(["design", "nmpc", "inteco-rig", "--solver", "osqp", "--json", "--save",
                 str(path)])
    out, err = capsys.readouterr()
    assert code == 0, err
    assert json.loads(out)["design"]["solver"] == "osqp (RTI-SQP)"
    again = load_nonlinear_design(path)
    assert again.solver == "osqp"
    assert main(["design", "nmpc", "inteco-rig", "--solver", "cplex"]) == 2
    assert "allowed: daqp, osqp, proxsuite" in capsys.readouterr().err
    with pytest.raises(ParameterError, match="nmpc only"):
        design_nonlinear("smc", get_plant("agh"), solver="daqp")
