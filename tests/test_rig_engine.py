"""The rig loop's C engine (``maglab rig run --engine c``): the exported C behind the loop's
step interface gives the runtime's commands and estimates, its online changes are the
runtime's bumpless swaps, and what it cannot run is refused in one line."""

import copy

import numpy as np
import pytest

from maglab.errors import DesignError, ParameterError
from maglab.export.rig_engine import C_ENGINE, CStepper, rig_engine
from maglab.linear import equilibrium
from maglab.plants import get_plant
from maglab.rig.runner import build_designs
from maglab.rig.stepper import RUNTIME_ENGINE, make_step


@pytest.fixture(scope="module")
def plant():
    return get_plant("inteco-rig")


def _inputs(op, n=300, seed=0):
    """Measurements around 10 mm with noise and a reference step that saturates."""
    rng = np.random.default_rng(seed)
    ys = [np.array([0.010 + 3e-4 * np.sin(k / 25) + 2.7e-5 * rng.standard_normal(),
                    op.x[2] + 0.05 * np.sin(k / 40) + 6e-3 * rng.standard_normal()])
          for k in range(n)]
    return ys, [0.010 if k < 120 else 0.0115 for k in range(n)]


def test_c_engine_gives_the_runtimes_commands_and_estimates(plant):
    c, e = build_designs(plant, controller="lqi", estimator="kf")
    op = equilibrium(plant, position=0.010)
    rt = make_step(plant, copy.deepcopy(c), copy.deepcopy(e), x0=op.x, u_init=op.u)
    cs = C_ENGINE.make(plant, c, e, x0=op.x, u_init=op.u)
    try:
        assert (cs.engine, cs.kind, rt.engine) == ("c", "c-linear", "runtime")
        np.testing.assert_array_equal(cs.u, rt.u)  # the held command before the first sample
        ys, refs = _inputs(op)
        saturated = 0
        for y, r in zip(ys, refs, strict=True):
            u_c = cs.step(y, r).copy()
            u_r = rt.step(y, r)
            np.testing.assert_allclose(u_c, u_r, rtol=1e-12, atol=1e-13)
            np.testing.assert_allclose(cs.x_hat, rt.x_hat, rtol=1e-12, atol=1e-15)
            saturated += int(u_r[0] in (0.0, 1.0))
        assert saturated > 0  # the clip and anti-windup paths ran
        cs.reset()
        np.testing.assert_array_equal(cs.x_hat, op.x)
    finally:
        cs.close()


def test_c_gain_change_is_the_runtimes_bumpless_swap(plant):
    """PID kp -150 -> -160 at sample 100 on both engines: the same commands throughout (the
    saturating reference step after the change included), the change sample holding the
    command. (At a command held on its limit the corrected ``v`` lands on the limit itself,
    where the conditional integration's ``v < u_min`` turns on the last bit of the estimate:
    there the two engines may take either branch, both bumpless.)"""
    c, e = build_designs(plant, controller="pid-antiwindup", estimator="kf")
    op = equilibrium(plant, position=0.010)
    rt = make_step(plant, copy.deepcopy(c), copy.deepcopy(e), x0=op.x, u_init=op.u)
    cs = CStepper(plant, c, e, x0=op.x, u_init=op.u)
    try:
        ys, refs = _inputs(op, n=320)
        u_c, u_r = [], []
        for k, (y, r) in enumerate(zip(ys, refs, strict=True)):
            if k == 100:
                new = copy.deepcopy(cs.controller)
                new.set_gains(-160.0, new.ki, new.kd)
                prepared = cs.prepare(copy.deepcopy(new))  # off the loop's thread in a run
                cs.swap(prepared)
                rt.swap(rt.prepare(new))
            u_c.append(cs.step(y, r)[0])
            u_r.append(rt.step(y, r)[0])
        u_c, u_r = np.array(u_c), np.array(u_r)
        assert 0.0 < u_c[99] < 1.0  # unsaturated at the change
        assert u_c[100] == pytest.approx(u_c[99], abs=1e-12)  # bumpless
        np.testing.assert_allclose(u_c, u_r, rtol=1e-9, atol=1e-12)
        assert cs.controller.kp == -160.0 and cs.kind == "c-linear"
    finally:
        cs.close()


def test_engine_names_and_refusals(plant):
    assert rig_engine("c") is C_ENGINE and rig_engine("runtime") is RUNTIME_ENGINE
    with pytest.raises(ParameterError, match="--engine must be one of runtime, c"):
        rig_engine("numba")
    c, e = build_designs(plant, controller="lqi", estimator="ekf")
    with pytest.raises(DesignError, match="not an affine estimator"):
        C_ENGINE.make(plant, c, e)


def test_cli_c_engine_refusal_is_one_line(capsys):
    from maglab.cli import main

    code = main(["rig", "run", "--rig", "virtual:inteco-rig", "--engine", "c", "--estimator",
                 "ekf", "--duration", "0.1s"])
    _, err = capsys.readouterr()
    assert code == 2 and "not an affine estimator" in err and err.count("\n") == 1
    for cmd in (["rig", "run", "--rig", "virtual:inteco-rig"], ["rig", "demo"]):
        code = main([*cmd, "--engine", "warp"])
        _, err = capsys.readouterr()
        assert code == 2 and "--engine must be one of runtime, c" in err, cmd


@pytest.mark.parametrize("engine", [RUNTIME_ENGINE, C_ENGINE], ids=lambda e: e.name)
def test_every_engine_keeps_the_loops_step_interface(plant, engine):
    """What the loop, the control endpoint and the sidecar use of a step, on each engine."""
    c, e = build_designs(plant, controller="lqi", estimator="kf")
    op = equilibrium(plant, position=0.010)
    s = engine.make(plant, c, e, x0=op.x, u_init=op.u)
    try:
        assert s.engine == engine.name and isinstance(s.kind, str)
        assert s.plant is plant and s.controller is c and s.controller.Ts == c.Ts
        np.testing.assert_array_equal(s.u, op.u)  # held before the first sample
        y = plant.h(op.x, op.u)
        s.warm_up(y, 0.010)
        np.testing.assert_array_equal(s.x_hat, op.x)  # warm_up ends in reset()
        u = s.step(y, 0.010)
        assert u.shape == (1,) and s.x_hat.shape == (3,) and np.all(np.isfinite(s.x_hat))
        assert u[0] == pytest.approx(op.u[0], abs=1e-6)  # at the design point: its input
        other, _ = build_designs(plant, controller="lqr-tracking", estimator="kf")
        s.swap(s.prepare(other))
        assert s.step(y, 0.010)[0] == pytest.approx(u[0], abs=1e-9)  # bumpless
        assert s.controller is other
    finally:
        s.close()


def test_c_engine_runs_mpc_through_daqp(plant):
    """MPC + KF on the C engine: the DAQP export (not OSQP's codegen), the runtime's commands
    and estimates to 1e-9 (the QP solved by the same C library; the saturating reference step
    makes the input bounds active)."""
    c, e = build_designs(plant, controller="mpc", estimator="kf")
    c2, e2 = build_designs(plant, controller="mpc", estimator="kf")  # (DAQP's model: no copy)
    op = equilibrium(plant, position=0.010)
    rt = make_step(plant, c2, e2, x0=op.x, u_init=op.u)
    cs = C_ENGINE.make(plant, c, e, x0=op.x, u_init=op.u)
    try:
        assert cs.kind == "c-mpc" and cs._mod.host.export.info["qp_solver"] == "daqp"
        ys, refs = _inputs(op, n=200)
        saturated = 0
        for y, r in zip(ys, refs, strict=True):
            u_c = cs.step(y, r).copy()
            u_r = rt.step(y, r)
            np.testing.assert_allclose(u_c, u_r, rtol=0, atol=1e-9)
            np.testing.assert_allclose(cs.x_hat, rt.x_hat, rtol=1e-9, atol=1e-12)
            saturated += int(u_r[0] in (0.0, 1.0))
        assert saturated > 0
    finally:
        cs.close()
