"""``simulate``'s prepared runs (``sim.engine.prepared_run``) and the verdict's numbers computed
in the single run's kernel: a repeated run equals a fresh one, a cached preparation never
skips a check, and the kernel's numbers equal :func:`maglab.sim.verdict.judge` on the
records."""

import numpy as np
import pytest

from maglab.errors import ParameterError
from maglab.experiments.designs import default_reference, design_controller, design_estimator
from maglab.plants import get_plant
from maglab.sim import ClosedLoop, default_sensors, reference_by_name, simulate
from maglab.sim.engine import _PREPARED, prepared_run
from maglab.sim.verdict import DEFAULT_LIMITS, judge


def _loop(plant):
    return ClosedLoop(controller=design_controller("lqi", plant),
                      estimator=design_estimator("kf", plant),
                      sensors=default_sensors(plant, noise=True))


def _prepare(plant, loop, ref, **changes):
    args = dict(duration=1.0, x0=None, method="rk4", substeps=None, stop_on_loss=True,
                loss_time=0.25, estimator_x0=None, engine="auto", platform=None,
                limits=DEFAULT_LIMITS)
    args.update(changes)
    return prepared_run(plant, loop, ref, **args)


@pytest.mark.parametrize("name", ["inteco-rig", "magnetoshield"])
def test_kernel_verdict_equals_judge_on_the_records(name, monkeypatch):
    """The numbers the single run's kernel computes on its records (``lane_numbers``) give
    the verdict ``judge`` gives on the returned trajectory, number for number (``simulate``
    does not call ``judge`` for such a run)."""
    plant = get_plant(name)
    ref = reference_by_name(default_reference(plant))

    def no_judge(*args, **kwargs):
        raise AssertionError("simulate judged in Python a run its kernel judged")

    monkeypatch.setattr("maglab.sim.engine.judge", no_judge)
    run = simulate(plant, _loop(plant), ref, duration=2.0, rng=np.random.default_rng(5))
    assert run.info["engine"] == "compiled-loop"
    assert run.time.size == round(2.0 / run.Ts)  # the whole run: the kernel's numbers
    monkeypatch.undo()
    lo, hi = plant.position_bounds
    again = judge(run.time, run.position, run.reference, run.inputs, run.u_min, run.u_max,
                  travel=float(hi - lo))
    kernel = run.info["verdict"]
    assert kernel.keys() == again.keys()
    for key, value in again.items():
        if isinstance(value, float):
            assert kernel[key] == pytest.approx(value, rel=1e-12, abs=1e-18), key
        else:
            assert kernel[key] == value, key


def test_a_repeated_run_equals_a_fresh_one_and_is_prepared_once():
    """Two runs of the same arguments share one preparation (also through an equal, new
    ``ClosedLoop``) and give the same records; a cleared cache prepares again, to the same
    run."""
    plant = get_plant("inteco-rig")
    loop = _loop(plant)
    ref = reference_by_name(default_reference(plant))
    first = _prepare(plant, loop, ref)
    assert _prepare(plant, loop, ref) is first
    assert _prepare(plant, ClosedLoop(**{f: getattr(loop, f) for f in (
        "controller", "estimator", "sensors")}), ref) is first
    a = simulate(plant, loop, ref, duration=1.0, rng=np.random.default_rng(2))
    b = simulate(plant, loop, ref, duration=1.0, rng=np.random.default_rng(2))
    _PREPARED.clear()
    from maglab.sim import run_cache

    run_cache._BY_IDENTITY.clear()
    c = simulate(plant, loop, ref, duration=1.0, rng=np.random.default_rng(2))
    for other in (b, c):
        np.testing.assert_array_equal(a.states, other.states)
        np.testing.assert_array_equal(a.inputs, other.inputs)
        assert a.info["verdict"] == other.info["verdict"]
    assert not a.time.flags.writeable and not a.reference.flags.writeable  # shared, read-only
    assert a.states.flags.writeable  # each run's own


def test_a_cached_preparation_never_skips_a_check():
    """``True`` and ``1`` hash alike, but ``stop_on_loss=1`` is refused after a run with
    ``True``; an ``x0`` (an array) is never cached, so each call checks it."""
    plant = get_plant("inteco-rig")
    loop = _loop(plant)
    ref = reference_by_name(default_reference(plant))
    _prepare(plant, loop, ref, stop_on_loss=True)
    with pytest.raises(ParameterError, match="stop_on_loss"):
        _prepare(plant, loop, ref, stop_on_loss=1)
    x0 = _prepare(plant, loop, ref).setup.x0.copy()
    assert _prepare(plant, loop, ref, x0=x0) is not _prepare(plant, loop, ref, x0=x0)
    with pytest.raises(ParameterError, match="x0"):
        _prepare(plant, loop, ref, x0=x0[:2])


def test_new_gains_and_edited_actuator_bounds_are_never_served_from_the_cache():
    """A ``set_gains`` between two runs makes a new linear form, and the next run uses it (as
    the Python engine does); a loop whose actuator holds arrays (unhashable: its owner may
    edit them in place) is prepared afresh each call, so an edited bound is the one run."""
    from maglab.sim import Actuator

    plant = get_plant("inteco-rig")
    ctrl = design_controller("pid-antiwindup", plant)
    loop = ClosedLoop(controller=ctrl)
    ref = reference_by_name("step")
    simulate(plant, loop, ref, duration=0.3)
    for factor in (1.05, 0.95):
        ctrl.set_gains(ctrl.kp * factor, ctrl.ki, ctrl.kd)
        fast = simulate(plant, loop, ref, duration=0.3)
        slow = simulate(plant, loop, ref, duration=0.3, engine="python")
        assert fast.info["engine"] == "compiled-loop"
        np.testing.assert_allclose(fast.inputs, slow.inputs, rtol=0, atol=1e-9)
    hi = np.array(plant.input_bounds[1], dtype=float).copy()
    lo = np.array(plant.input_bounds[0], dtype=float).copy()
    capped = ClosedLoop(controller=ctrl, actuator=Actuator(lo, hi))
    simulate(plant, capped, ref, duration=0.3)
    hi[0] = 0.3
    run = simulate(plant, capped, ref, duration=0.3)
    assert run.inputs.max() <= 0.3 + 1e-12
