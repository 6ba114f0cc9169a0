"""``simulate(engine="specialised")``: the single run's compiled loop compiled with its loop's
sizes and options as constants (``sim.one_lane.specialised_run_one``) gives the general
kernel's run to the last bit: on the CLI's default loops of two families (the kernels
``maglab precompile`` leaves in the cache), and on one loop with the options those have not
(delays, a controller on the measurements, back-calculation), compiled here."""

import dataclasses

import numpy as np
import pytest

from maglab.errors import ParameterError
from maglab.experiments.designs import design_controller, design_estimator
from maglab.experiments.runner import Scenario, run, with_family_defaults
from maglab.plants import get_plant
from maglab.sim import ClosedLoop, default_sensors, reference_by_name, simulate
from maglab.sim import engine as sim_engine
from maglab.sim.one_lane import GENERAL, loop_shape, specialised_run_one

RECORDS = ("states", "measurements", "estimates", "inputs")


def _same_run(general, special):
    assert general.info["engine"] == "compiled-loop"
    assert special.info["engine"] == "specialised-loop"
    for name in RECORDS:
        a, b = getattr(general, name), getattr(special, name)
        if a is None:
            assert b is None
        else:
            np.testing.assert_array_equal(a, b, err_msg=name)
    assert general.status == special.status
    assert general.info["verdict"] == special.info["verdict"]


@pytest.mark.parametrize("plant", ["inteco-rig", "magnetoshield"])
def test_specialised_equals_the_general_kernel_on_the_cli_default_loop(plant):
    """The CLI's default loop of ``plant`` (inteco-rig: no sensor characteristic, one RK4 step
    a sample; magnetoshield: the Hall sensor and a plain one, the ADC's and the DAC's steps,
    22 steps a sample) with noise: the same states, readings, estimates, inputs and verdict
    from both kernels."""
    base = with_family_defaults(Scenario(plant=plant, duration=0.3, seed=5), reference=True,
                                estimator=True)
    general = run(dataclasses.replace(base, engine="compiled")).trajectory
    special = run(dataclasses.replace(base, engine="specialised")).trajectory
    _same_run(general, special)


def test_specialised_equals_the_general_kernel_with_delays_and_output_feedback():
    """A PID on the position reading (no estimator) with back-calculation, two samples of
    measurement delay and one of control delay, on agh (its polynomial sensor): the options
    the default loops have not, each a constant of this kernel."""
    plant = get_plant("agh")
    controller = design_controller("pid", plant, anti_windup="back-calculation")
    loop = ClosedLoop(controller=controller, sensors=default_sensors(plant, noise=True),
                      measurement_delay=2, control_delay=1)
    ref = reference_by_name("agh-square")
    runs = [simulate(plant, loop, ref, duration=0.6, rng=np.random.default_rng(2),
                     engine=engine) for engine in ("compiled", "specialised")]
    _same_run(*runs)
    prep = sim_engine.prepared_run(plant, loop, ref, duration=0.6, x0=None, method="rk4",
                                   substeps=None, stop_on_loss=True, loss_time=0.25,
                                   estimator_x0=None, engine="specialised", platform=None,
                                   limits=sim_engine.DEFAULT_LIMITS)
    kind, records, noisy, kernel, packed = prep.kernel
    probe = records._replace(out=sim_engine._run_outputs(1, prep.facts, False))
    shape = loop_shape(probe, noisy)
    # the options this test is for are the kernel's constants
    assert (shape.meas_delay, shape.ctrl_delay, shape.has_est, shape.meas_src,
            shape.has_bs) == (2, 1, 0, 2, 1)
    assert shape.rec_xh == 0 and shape.n == 3 and GENERAL.n == -1
    constants = tuple(records.sensors.out_idx), tuple(records.controller.index)
    # one kernel per shape a process
    assert specialised_run_one(shape, *constants, packed.layout) is kernel


def test_the_specialised_engine_refuses_what_the_compiled_loop_cannot_run():
    """The UKF has no linear form: the error names the engine and the reason, as the
    compiled engine's does; an unknown engine lists every engine."""
    plant = get_plant("inteco-rig")
    loop = ClosedLoop(controller=design_controller("lqr", plant),
                      estimator=design_estimator("ukf", plant),
                      sensors=default_sensors(plant, noise=True))
    with pytest.raises(ParameterError, match="specialised engine cannot run this loop"):
        simulate(plant, loop, reference_by_name("step"), duration=0.1,
                 rng=np.random.default_rng(0), engine="specialised")
    with pytest.raises(ParameterError, match="auto, python, compiled, specialised"):
        simulate(plant, loop, reference_by_name("step"), duration=0.1, engine="fast")
