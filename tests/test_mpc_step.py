"""The MPC's compiled step on DAQP (maglab.control.mpc_step) gives what the numpy path of
MpcController.step gives, sample by sample; an MPC design pickles (the build worker and
deepcopy take it)."""

import copy
import pickle

import numpy as np
import pytest

from maglab.linear import equilibrium
from maglab.plants import get_plant
from maglab.rig.runner import build_designs


@pytest.fixture(scope="module")
def rig_mpc():
    plant = get_plant("inteco-rig")
    ctrl, _ = build_designs(plant, controller="mpc", estimator="kf")
    return ctrl, equilibrium(plant, position=0.010)


def _states(op, n=120, seed=0):
    """States around the design point, every 30th far off (the input bounds active) and one
    non-finite (the fallback that holds the target)."""
    rng = np.random.default_rng(seed)
    spread = np.array([1e-3, 0.05, 0.05])
    xs = [op.x + rng.standard_normal(3) * spread * (6.0 if k % 30 == 0 else 1.0)
          for k in range(n)]
    xs[n // 3] = np.full(3, np.nan)
    refs = [0.010 + 0.004 * np.sin(k / 60) for k in range(n)]
    return xs, refs


def test_compiled_step_equals_the_numpy_path(rig_mpc):
    ctrl, op = rig_mpc
    fast = copy.deepcopy(ctrl)
    ref = copy.deepcopy(ctrl)
    ref._fast = None  # the numpy path of step()
    assert fast._fast is not None
    fast.reset()
    ref.reset()
    polished = 0
    for x, r in zip(*_states(op), strict=True):
        u, u_ref = fast.step(x, r), ref.step(x, r)
        np.testing.assert_allclose(u, u_ref, rtol=0, atol=1e-10)
        a, b = fast.last_info, ref.last_info
        for key in ("fallback", "status", "iterations", "polished", "exitflag"):
            assert a.get(key) == b.get(key), key
        assert a.get("max_violation", 0.0) == pytest.approx(b.get("max_violation", 0.0),
                                                            abs=1e-9)
        np.testing.assert_allclose(a["u_unclipped"] if "u_unclipped" in a else 0.0,
                                   b["u_unclipped"] if "u_unclipped" in b else 0.0,
                                   rtol=0, atol=1e-10)
        polished += bool(a.get("polished"))
    assert polished > 0  # the bounds were active: the polish ran
    da, db = fast.diagnostics(), ref.diagnostics()
    da.pop("max_step_time"), db.pop("max_step_time")
    assert da == db and da["fallback_reasons"] == {"non-finite measurement or reference": 1}
    np.testing.assert_allclose(fast.disturbance, ref.disturbance, rtol=0, atol=1e-12)
    np.testing.assert_allclose(fast.predicted_inputs(), ref.predicted_inputs(), rtol=0,
                               atol=1e-10)
    np.testing.assert_allclose(fast.last_qp_solution, ref.last_qp_solution, rtol=0,
                               atol=1e-9)


def test_an_mpc_design_pickles_and_its_copy_steps_alike(rig_mpc):
    ctrl, op = rig_mpc
    a = copy.deepcopy(ctrl)
    b = pickle.loads(pickle.dumps(ctrl))
    a.reset()
    b.reset()
    for x, r in list(zip(*_states(op, n=60, seed=1), strict=True)):
        np.testing.assert_allclose(a.step(x, r), b.step(x, r), rtol=0, atol=1e-12)


@pytest.mark.parametrize("solver", ["osqp", "proxsuite"])
def test_the_other_backends_pickle_set_up_again(rig_mpc, solver):
    from maglab.experiments.designs import design_controller

    _, op = rig_mpc
    ctrl = design_controller("mpc", get_plant("inteco-rig"), solver=solver)
    copy_ = pickle.loads(pickle.dumps(ctrl))
    assert copy_.solver == solver
    ctrl.reset()
    copy_.reset()
    np.testing.assert_allclose(ctrl.step(op.x * 1.01, 0.01), copy_.step(op.x * 1.01, 0.01),
                               rtol=0, atol=1e-9)
