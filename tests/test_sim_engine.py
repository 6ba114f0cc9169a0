"""The sampled-data simulator: accuracy, contact, statuses, sensors, delays, determinism."""

import numpy as np
import pytest

from maglab.errors import ParameterError
from maglab.linear import equilibrium
from maglab.plants import get_plant
from maglab.plants.compiled import evaluate
from maglab.sim import (
    ClosedLoop,
    Constant,
    Disturbance,
    OutputSensor,
    SensorModel,
    Step,
    default_sensors,
    reference_by_name,
    simulate,
    simulate_batch,
)
from maglab.sim.integrate import RK4_STEP_BOUND, auto_substeps, rk4_inplace, rk4_sample
from maglab.sim.kernels import plant_kind, plant_theta, python_rhs
from maglab.sim.verdict import LOSS_STATUSES
from simhelpers import PassThroughEstimator, StateFeedback


@pytest.fixture(scope="module")
def inteco():
    return get_plant("inteco-rig")


@pytest.fixture(scope="module")
def lqr(inteco):
    return StateFeedback(inteco, 0.010)


def test_rk4_default_within_0p01_um_of_adaptive_reference(inteco, lqr):
    # issue 4: at most 0.01 um on position at the samples for the default settings
    op = equilibrium(inteco, z=0.010)
    x0 = op.x.copy()
    x0[0] = 0.0115
    ref = Step(initial=0.010, final=0.011, t_step=0.2, duration=0.6)
    fast = simulate(inteco, ClosedLoop(controller=lqr), ref, x0=x0)
    exact = simulate(inteco, ClosedLoop(controller=lqr), ref, x0=x0, method="adaptive")
    assert fast.status == exact.status == "ok"
    assert np.max(np.abs(fast.position - exact.position)) < 1e-8


@pytest.mark.parametrize("name, options", [("inteco-rig", {}), ("inteco", {"model": "full"}),
                                           ("inteco", {"coils": "double"}), ("agh", {}),
                                           ("manna", {})])
def test_compiled_kernels_match_plant_f(name, options):
    plant = get_plant(name, **options)
    rng = np.random.default_rng(3)
    lo, hi = plant.position_bounds
    op = equilibrium(plant, position=lo + 0.3 * (hi - lo) if name == "manna" else
                     {"agh": 0.015}.get(name, 0.010))
    kind, theta, slow = plant_kind(plant), plant_theta(plant), python_rhs(plant)
    for _ in range(20):
        x = op.x * (1 + 0.1 * rng.standard_normal(op.x.size)) + 0.01 * rng.standard_normal(
            op.x.size)
        u = op.u * (1 + 0.2 * rng.standard_normal(op.u.size))
        a, b = np.empty_like(x), np.empty_like(x)
        evaluate(kind, theta, x, u, a, np.zeros((0, 0)))
        a[plant.position_index + 1] += 0.3
        slow(x, u, 0.3, b)
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-12)


def test_python_and_compiled_paths_agree(inteco, lqr):
    op = equilibrium(inteco, z=0.010)
    x0 = op.x.copy()
    x0[0] = 0.0105
    a = x0.copy()
    rk4_inplace(plant_kind(inteco), plant_theta(inteco), a, op.u, 0.0, 1e-3, 4, 0, 1, 0.0,
                0.03675, np.empty((5, 3)))
    b, _ = rk4_sample(python_rhs(inteco), x0, op.u, 0.0, 1e-3, 4, 0, 1, 0.0, 0.03675)
    np.testing.assert_allclose(a, b, rtol=1e-13)


def test_tracks_stairs_and_records_everything(inteco, lqr):
    tr = simulate(inteco, ClosedLoop(controller=lqr), reference_by_name("stairs"))
    assert tr.status == "ok" and tr.events == ()
    assert tr.time.size == 15000 and tr.states.shape == (15000, 3)
    assert tr.inputs.shape == (15000, 1) and tr.measurements.shape == (15000, 2)
    assert abs(tr.position[-1] - 0.012) < 2e-5
    m = tr.metrics()
    assert m["rms_error"] < 1e-3 and m["steady_state_error"] == pytest.approx(0, abs=2e-5)
    assert 0 <= m["saturation_fraction"] <= 1


def test_ball_falls_to_the_floor_is_a_status(inteco, lqr):
    x0 = equilibrium(inteco, z=0.010).x.copy()
    x0[0] = 0.026  # beyond what the coil can pull back
    tr = simulate(inteco, ClosedLoop(controller=lqr), Constant(0.010, duration=2.0), x0=x0)
    assert tr.status == "levitation-lost"
    assert tr.events[0].kind == "contact-floor"
    assert tr.time[-1] < 1.0  # stopped early (stop_on_loss)
    assert tr.states[-1, 0] == pytest.approx(inteco.position_bounds[1])


def test_contact_with_coil_then_release(inteco, lqr):
    x0 = equilibrium(inteco, z=0.010).x.copy()
    x0[0] = 0.002
    x0[2] = 1.5  # strong current: the ball jumps to the coil, the controller pulls it off
    tr = simulate(inteco, ClosedLoop(controller=lqr), Constant(0.010, duration=1.0), x0=x0)
    kinds = [e.kind for e in tr.events]
    assert kinds[:2] == ["contact-coil", "release-coil"]
    assert tr.status == "ok"
    assert np.all(tr.position >= 0.0)


class _Stuck:
    """Keeps full duty cycle: the ball sticks to the coil."""

    needs = "output"
    Ts = 1e-3
    n_inputs = 1

    def reset(self):
        pass

    def step(self, y, r):
        return np.array([1.0])


def test_stuck_to_coil_status(inteco):
    tr = simulate(inteco, ClosedLoop(controller=_Stuck()), Constant(0.010, duration=2.0))
    assert tr.status == "stuck-to-coil"
    assert tr.events[0].kind == "contact-coil"


class _Nan(_Stuck):
    def step(self, y, r):
        return np.array([np.nan])


def test_non_finite_input_is_clipped_or_diverges_cleanly(inteco):
    tr = simulate(inteco, ClosedLoop(controller=_Nan()), Constant(0.010, duration=0.5))
    assert tr.status in ("diverged", "ok", "stuck-to-coil", "levitation-lost")
    assert np.all(np.isfinite(tr.states))


def test_noise_needs_rng_and_is_reproducible(inteco, lqr):
    loop = ClosedLoop(controller=StateFeedback(inteco, 0.010), estimator=None,
                      sensors=default_sensors(inteco))
    with pytest.raises(ParameterError, match="rng"):
        simulate(inteco, loop, Constant(0.010, duration=0.05))
    a = simulate(inteco, loop, Constant(0.010, duration=0.2), rng=np.random.default_rng(7))
    b = simulate(inteco, loop, Constant(0.010, duration=0.2), rng=np.random.default_rng(7))
    np.testing.assert_array_equal(a.measurements, b.measurements)
    noise = a.measurements[:, 0] - a.position
    assert np.std(noise) == pytest.approx(2.684386e-5, rel=0.15)  # Table 2


def test_measurement_delay_in_whole_samples(inteco):
    op = equilibrium(inteco, z=0.010)
    x0 = op.x.copy()
    x0[0] = 0.0102
    ctrl = StateFeedback(inteco, 0.010)
    est = PassThroughEstimator(1e-3, op.x)
    loop = ClosedLoop(controller=ctrl, estimator=est, measurement_delay=3)
    tr = simulate(inteco, loop, Constant(0.010, duration=0.02), x0=x0)
    seen = np.array([s[0][0] for s in est.seen])
    np.testing.assert_allclose(seen[3:], tr.measurements[:-3, 0])
    np.testing.assert_allclose(seen[:3], tr.measurements[0, 0])


def test_control_delay_holds_previous_commands(inteco):
    ctrl = StateFeedback(inteco, 0.010)
    x0 = equilibrium(inteco, z=0.010).x.copy()
    x0[0] = 0.0102
    a = simulate(inteco, ClosedLoop(controller=ctrl), Constant(0.010, duration=0.02), x0=x0)
    b = simulate(inteco, ClosedLoop(controller=ctrl, control_delay=2),
                 Constant(0.010, duration=0.02), x0=x0)
    op_u = equilibrium(inteco, z=0.010).u
    np.testing.assert_allclose(b.inputs[:2, 0], op_u[0])
    assert b.inputs[2, 0] == pytest.approx(a.inputs[0, 0])


def test_quantization_and_saturation_of_sensors():
    s = OutputSensor(quantum=1e-4, low=0.0, high=0.02)
    assert s.read(0.01234, 0.0) == pytest.approx(0.0123)
    assert s.read(0.5, 0.0) == 0.02 and s.read(-1.0, 0.0) == 0.0
    model = SensorModel((s,))
    np.testing.assert_allclose(model.measure(np.array([0.00996]), None), [0.0100])


def test_agh_sensor_chain_is_close_to_true_position():
    plant = get_plant("agh")
    sensors = default_sensors(plant)
    rng = np.random.default_rng(0)
    readings = np.array([sensors.measure(np.array([0.015, 0.5]), rng)[0] for _ in range(200)])
    # seed 000 section 2.2: position accurate to about 0.3 mm
    assert abs(np.mean(readings) - 0.015) < 1e-4 and np.std(readings) < 3e-4


def test_force_disturbance_moves_the_ball(inteco, lqr):
    push = Disturbance("force", lambda t: 0.05 if t >= 0.1 else 0.0)
    a = simulate(inteco, ClosedLoop(controller=lqr), Constant(0.010, duration=0.4))
    b = simulate(inteco, ClosedLoop(controller=lqr, disturbances=(push,)),
                 Constant(0.010, duration=0.4))
    assert np.max(b.position) > np.max(a.position) + 1e-5


def test_bad_options(inteco, lqr):
    with pytest.raises(ParameterError, match="unknown method"):
        simulate(inteco, ClosedLoop(controller=lqr), Constant(0.01), method="euler")
    with pytest.raises(ParameterError, match="duration"):
        simulate(inteco, ClosedLoop(controller=lqr), Constant(0.01), duration=-1)
    with pytest.raises(ParameterError, match="whole number"):
        ClosedLoop(controller=lqr, control_delay=-1)
    with pytest.raises(ParameterError, match="x0"):
        simulate(inteco, ClosedLoop(controller=lqr), Constant(0.01), x0=np.zeros(2))


def test_trajectory_files(tmp_path, inteco, lqr):
    tr = simulate(inteco, ClosedLoop(controller=lqr), Constant(0.010, duration=0.05))
    for suffix in (".npz", ".csv", ".mat"):
        path = tr.save(tmp_path / f"run{suffix}")
        assert path.stat().st_size > 100
    from scipy.io import loadmat

    data = loadmat(tmp_path / "run.mat")
    np.testing.assert_allclose(data["z"].ravel(), tr.position)
    csv = np.loadtxt(tmp_path / "run.csv", delimiter=",", skiprows=1)
    assert csv.shape[0] == tr.time.size


def test_stabilization_zone_bisection_brackets_the_survival_limit():
    from maglab.sim import stabilization_zone

    plant = get_plant("inteco-rig")
    ctrl = StateFeedback(plant, 0.010)
    zone = stabilization_zone(plant, ClosedLoop(controller=ctrl), position=0.010, duration=0.6,
                              resolution=2e-4)
    assert 0 < zone.up <= 0.010 and 0 < zone.down <= plant.position_bounds[1] - 0.010
    # just beyond the downward limit the ball is lost (unless the limit is the travel itself)
    if zone.down < plant.position_bounds[1] - 0.010 - 1e-9:
        x0 = equilibrium(plant, z=0.010).x.copy()
        x0[0] = 0.010 + zone.down + 4e-4
        tr = simulate(plant, ClosedLoop(controller=ctrl), Constant(0.010, duration=0.6), x0=x0)
        assert tr.status != "ok" or abs(tr.position[-1] - 0.010) > 1e-4


def test_compiled_right_hand_side_takes_strided_arrays():
    """``maglab.plants.compiled.f``/``rhs`` accept views with strides (a column of a state
    history), as the plant's own ``f`` does."""
    from maglab.plants.compiled import f as compiled_f
    from maglab.plants.compiled import kernel_spec, rhs

    plant = get_plant("inteco-rig")
    kind, theta = kernel_spec(plant)
    states = np.array([[0.010, 0.011], [0.0, 0.01], [0.95, 0.9]])
    u = np.array([[0.4, 0.0], [0.5, 0.0]])[:, 0]
    out = np.zeros((3, 2))
    rhs(kind, theta, states[:, 1], u[:1], out[:, 1])
    np.testing.assert_allclose(out[:, 1], plant.f(states[:, 1], u[:1]), rtol=1e-12)
    np.testing.assert_allclose(compiled_f(kind, theta, states[:, 0], u[:1]),
                               plant.f(states[:, 0], u[:1]), rtol=1e-12)


@pytest.mark.parametrize("name, options, Ts, off, step", [
    ("inteco-rig", {}, 1e-3, 0.1, 0.08), ("inteco-rig", {}, 1e-3, -0.5, 0.0),
    ("inteco-rig", {}, 2.5e-3, -0.5, 0.0), ("inteco-rig", {}, 5e-3, 0.1, 0.08),
    ("inteco", {"model": "full"}, 2e-3, -0.3, -0.2), ("agh", {}, 1e-3, 0.1, 0.08),
    ("agh", {}, 2e-3, 0.1, 0.08), ("agh", {}, 5e-3, 0.1, 0.08),
    ("manna", {}, 1e-3, -0.5, 0.0), ("manna", {}, 5e-3, 0.1, 0.08)])
def test_default_substeps_within_0p01_um_on_every_plant_and_period(name, options, Ts, off, step):
    """issue 4: at most 0.01 um on position at the samples for the default settings, which
    choose the RK4 steps per sample from the plant's eigenvalues (h |lambda|max <= 0.075);
    starts up to 50 % off the set point, steps up to 20 % (smooth runs: no contact)."""
    plant = get_plant(name, **options)
    lo, hi = plant.position_bounds
    pos = {"agh": 0.015, "manna": lo + 0.3 * (hi - lo)}.get(name, 0.010)
    ctrl = StateFeedback(plant, pos, Ts=Ts)
    x0 = equilibrium(plant, position=pos).x.copy()
    x0[plant.position_index] = (1 + off) * pos
    ref = Step(initial=pos, final=(1 + step) * pos, t_step=0.2, duration=0.6)
    fast = simulate(plant, ClosedLoop(controller=ctrl), ref, x0=x0)
    exact = simulate(plant, ClosedLoop(controller=ctrl), ref, x0=x0, method="adaptive")
    # levitating, the same verdict both ways (manna's slow regulator is still 35 mm short of
    # the set point at 0.6 s from 50 % off: "not-tracking", which the old verdict called ok)
    assert fast.status == exact.status and fast.status not in LOSS_STATUSES
    assert not fast.events and not exact.events
    assert np.max(np.abs(fast.position - exact.position)) < 1e-8
    assert fast.info["substeps"] == auto_substeps(plant, equilibrium(plant, position=pos), Ts)
    assert exact.info["substeps"] is None


def test_auto_substeps_from_the_eigenvalues():
    agh, inteco = get_plant("agh"), get_plant("inteco-rig")
    op = equilibrium(agh, position=0.015)
    lam = np.abs(np.linalg.eigvals(agh.jacobians(op.x, op.u)[0])).max()  # ~146 1/s
    assert auto_substeps(agh, op, 1e-3) == 2  # h |lambda| = 0.15 in one step
    assert auto_substeps(agh, op, 5e-3) == int(np.ceil(5e-3 * lam / RK4_STEP_BOUND)) == 10
    double = get_plant("inteco", coils="double")  # the lower coil's pole, ~104 1/s
    assert auto_substeps(double, equilibrium(double, position=0.010), 1e-3) == 2
    assert auto_substeps(inteco, equilibrium(inteco, position=0.010), 1e-3) == 1
    with pytest.raises(ParameterError, match="substeps must be an integer >= 1 or None"):
        simulate(inteco, ClosedLoop(controller=StateFeedback(inteco, 0.010)),
                 Step(initial=0.010, final=0.011, t_step=0.1, duration=0.2), substeps=True)
    assert simulate(inteco, ClosedLoop(controller=StateFeedback(inteco, 0.010)),
                    Step(initial=0.010, final=0.011, t_step=0.1, duration=0.2),
                    substeps=np.int64(3)).info["substeps"] == 3


def test_a_run_shorter_than_one_sample_is_refused_by_name():
    """0.4 ms at Ts = 1 ms is no sample: both simulators say so (it was a NumPy reshape
    error from the compiled engine's records)."""
    from maglab.experiments.designs import design_controller

    inteco = get_plant("inteco-rig")
    loop = ClosedLoop(controller=design_controller("lqr", inteco))
    ref = Step(initial=0.010, final=0.011, t_step=0.1, duration=0.2)
    for run in (lambda: simulate(inteco, loop, ref, duration=0.0004),
                lambda: simulate_batch(inteco, loop, ref, duration=0.0004,
                                       x0=equilibrium(inteco, position=0.010).x[None, :])):
        with pytest.raises(ParameterError, match="shorter than one sample .Ts = 0.001 s."):
            run()
