"""The single run's path (one lane: the plant's state in a tuple, its scalar right-hand side)
equals the batch's lanes path (structure of arrays, the SIMD right-hand side), on every plant
family with a compiled kernel: the RK4 step of each, and the whole loop where the suite already
compiles both loop kernels (inteco, agh)."""

import dataclasses

import numpy as np
import pytest
from numba import njit

from maglab.experiments.designs import design_controller, design_estimator
from maglab.plants import get_plant
from maglab.plants.compiled import kernel_spec, rk4, rk4_lanes
from maglab.sim import (
    ClosedLoop,
    Step,
    default_sensors,
    reference_by_name,
    simulate,
    simulate_batch,
)

CONFIGS = [("inteco-rig", {}), ("inteco", {"model": "full"}), ("inteco", {"coils": "double"}),
           ("inteco", {"model": "full", "coils": "double"}), ("agh", {}), ("manna", {}),
           ("magnetoshield", {})]


@njit(cache=True, error_model="numpy")  # cached: the suite reuses compiled kernels
def _lanes_rk4(kind, TH, X, U, h, steps):
    n, L = X.shape
    k1, k2, k3, k4, tmp = (np.empty((n, L)), np.empty((n, L)), np.empty((n, L)),
                           np.empty((n, L)), np.empty((n, L)))
    none = np.zeros((1, 1))
    for _ in range(steps):
        rk4_lanes(kind, TH, X, U, -1, none, 0, h, k1, k2, k3, k4, tmp)


@pytest.mark.parametrize("name, options", CONFIGS)
def test_state_rk4_equals_the_lanes_rk4(name, options):
    """``plants.compiled.rk4`` (tuples) and ``rk4_lanes`` (every lane with its own parameters)
    take the same steps, to 1e-12 relative (the same operations in the same order)."""
    rng = np.random.default_rng(4)
    base = get_plant(name, **options)
    lo, hi = base.position_bounds
    field = dataclasses.fields(base.params)[0].name
    plants = [dataclasses.replace(base, params=dataclasses.replace(
        base.params, **{field: getattr(base.params, field) * rng.uniform(0.95, 1.05)}))
        for _ in range(5)]
    from maglab.linear import equilibrium

    op = equilibrium(base, position=lo + 0.4 * (hi - lo))
    xs = [op.x * rng.uniform(0.98, 1.02, op.x.size) for _ in plants]
    kind = kernel_spec(base)[0]
    TH = np.ascontiguousarray(np.array([kernel_spec(p)[1] for p in plants]).T)
    X = np.ascontiguousarray(np.array(xs).T)
    U = np.ascontiguousarray(np.tile(op.u[:, None], (1, len(plants))))
    h = 2e-4
    _lanes_rk4(kind, TH, X, U, h, 7)
    for j, p in enumerate(plants):
        one = rk4(kind, kernel_spec(p)[1], xs[j], op.u, h, 7)
        np.testing.assert_allclose(X[:, j], one, rtol=1e-12, atol=1e-12 * np.abs(one).max())


@pytest.mark.parametrize("name", ["inteco-rig", "agh", "manna", "magnetoshield"])
def test_single_run_equals_its_batch_lane(name):
    """``simulate`` (the single run's loop, ``sim.one_lane.run_one``) and ``simulate_batch``
    (the lanes loop) give the same run on every plant family with a compiled kernel: states
    and inputs to 1e-12, with noise, the estimator and (agh, magnetoshield) the polynomial
    and the Hall sensor characteristics."""
    plant = get_plant(name)
    loop = ClosedLoop(controller=design_controller("lqr", plant),
                      estimator=design_estimator("kf", plant),
                      sensors=default_sensors(plant, noise=True))
    lo, hi = plant.position_bounds  # a step inside every family's travel
    ref = Step(lo + 0.45 * (hi - lo), lo + 0.55 * (hi - lo), t_step=0.2, duration=0.4)
    from maglab.linear import equilibrium

    x0 = equilibrium(plant, position=float(ref(0.0))).x
    batch = simulate_batch(plant, loop, ref, duration=0.4, x0=x0[None, :], record_states=True,
                           rng=np.random.default_rng(8))
    one = simulate(plant, loop, ref, duration=0.4, x0=x0, substeps=batch.substeps,
                   rng=np.random.default_rng(8).spawn(1)[0])
    assert one.info["engine"] == "compiled-loop"
    assert batch.status[0] == one.status
    scale = np.abs(one.states).max(axis=0)
    np.testing.assert_allclose(batch.states[0], one.states, rtol=0, atol=1e-12 * scale.max())
    np.testing.assert_allclose(batch.inputs[0], one.inputs, rtol=0,
                               atol=1e-12 * np.abs(one.inputs).max())


def test_single_run_that_stops_early_equals_its_lane_and_leaves_the_rng_where_numpy_would():
    """A noisy run that loses levitation (an initial state far from the set point) stops at
    the same sample in both loops with the same states, and the single run's loop, which
    draws its noise as it goes, draws the samples it did not run too: its generator ends
    where ``rng.standard_normal((steps, p))`` leaves it."""
    plant = get_plant("inteco-rig")
    loop = ClosedLoop(controller=design_controller("lqr", plant),
                      estimator=design_estimator("kf", plant),
                      sensors=default_sensors(plant, noise=True))
    ref = reference_by_name("step")
    from maglab.linear import equilibrium

    x0 = equilibrium(plant, position=float(ref(0.0))).x.copy()
    x0[0] = plant.position_bounds[1]  # on the floor, no current: it stays there
    x0[2] = 0.0
    duration = 0.7
    batch = simulate_batch(plant, loop, ref, duration=duration, x0=x0[None, :],
                           record_states=True, rng=np.random.default_rng(3))
    rng = np.random.default_rng(3).spawn(1)[0]
    one = simulate(plant, loop, ref, duration=duration, x0=x0, substeps=batch.substeps,
                   rng=rng)
    k = one.time.size
    steps = int(round(duration / loop.controller.Ts))
    assert one.status == batch.status[0] == "levitation-lost"
    assert k == batch.lengths[0] < steps
    np.testing.assert_array_equal(batch.states[0, :k], one.states)
    twin = np.random.default_rng(3).spawn(1)[0]
    twin.standard_normal((steps, len(plant.outputs)))
    assert rng.standard_normal() == twin.standard_normal()
