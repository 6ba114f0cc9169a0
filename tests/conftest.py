import os

import pytest
from hypothesis import HealthCheck, settings

os.environ.setdefault("MPLBACKEND", "Agg")

# Deterministic property tests: the same examples on every run and machine.
settings.register_profile(
    "maglab",
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture],
)
settings.load_profile("maglab")


@pytest.fixture(scope="session")
def model():
    """The inteco-rig linearization at z = 10 mm: seed 001's A, B of eq. 41 (shared by the
    control tests)."""
    from maglab.linear import equilibrium, linearize
    from maglab.plants import get_plant

    plant = get_plant("inteco-rig")
    return linearize(plant, equilibrium(plant, z=0.010))
