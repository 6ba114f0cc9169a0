"""``maglab.plants.compiled.rhs_lanes`` (the simulator's SIMD right-hand side over lanes) gives
each lane exactly what the one-state ``rhs`` gives it, for every plant kind, with per-lane
parameters, and agrees with the plant's own ``f``."""

import dataclasses

import numpy as np
import pytest
from numba import njit

from maglab.plants import get_plant
from maglab.plants.compiled import kernel_spec, rhs, rhs_lanes

CONFIGS = [("inteco-rig", {}), ("inteco", {"model": "full"}), ("inteco", {"coils": "double"}),
           ("inteco", {"model": "full", "coils": "double"}), ("manna", {}), ("agh", {}),
           ("magnetoshield", {})]


@njit(error_model="numpy")
def _lanes(kind, TH, X, U, K):
    rhs_lanes(kind, TH, X, U, K)


def _state(plant, rng):
    name = type(plant).__name__
    if name == "IntecoPlant":
        gap = plant.params.gap
        x = [rng.uniform(0.002, gap - 0.002), rng.uniform(-1, 1), rng.uniform(0, 3)]
        u = [rng.uniform(-0.1, 1)]
        if plant.double:
            x.append(rng.uniform(0, 3))
            u.append(rng.uniform(-0.1, 1))
    elif name == "MannaPlant":
        x, u = [rng.uniform(0, 5), rng.uniform(0.05, 1), rng.uniform(-1, 1)], [rng.uniform(0, 24)]
    else:
        x = [rng.uniform(0, 0.025), rng.uniform(-1, 1), rng.uniform(0, 2.5)]
        u = [rng.uniform(0, 10)]
    return np.array(x), np.array(u)


@pytest.mark.parametrize("name, options", CONFIGS)
def test_lanes_equal_one_state_rhs_and_the_plant(name, options):
    rng = np.random.default_rng(11)
    base = get_plant(name, **options)
    lanes = 13  # not a multiple of the SIMD width: the vector body and the remainder loop
    plants, xs, us = [], [], []
    for _ in range(lanes):
        field = dataclasses.fields(base.params)[0].name  # a per-lane parameter (mass, R, ...)
        value = getattr(base.params, field) * rng.uniform(0.95, 1.05)
        plants.append(dataclasses.replace(base, params=dataclasses.replace(base.params,
                                                                          **{field: value})))
        x, u = _state(base, rng)
        xs.append(x)
        us.append(u)
    kind = kernel_spec(base)[0]
    TH = np.ascontiguousarray(np.array([kernel_spec(p)[1] for p in plants]).T)
    X = np.ascontiguousarray(np.array(xs).T)
    U = np.ascontiguousarray(np.array(us).T)
    K = np.full_like(X, np.nan)
    _lanes(kind, TH, X, U, K)
    for j, p in enumerate(plants):
        one = np.empty(X.shape[0])
        rhs(kind, kernel_spec(p)[1], xs[j], us[j], one)
        np.testing.assert_array_equal(K[:, j], one)
        f = p.f(xs[j], us[j])
        np.testing.assert_allclose(K[:, j], f, rtol=1e-12, atol=1e-12 * (1 + np.abs(f).max()))
