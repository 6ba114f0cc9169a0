"""A run names no reference or estimator: each plant family's own (its standard test, or a
set point at its design position; an estimator it has)."""

import json

import numpy as np
import pytest

from maglab.cli.main import main
from maglab.errors import ParameterError
from maglab.experiments.designs import RECIPES, default_estimator, default_reference
from maglab.plants import get_plant
from maglab.sim import reference_by_name


@pytest.mark.parametrize("preset, reference, estimator", [
    ("inteco-rig", "stairs", "kf"), ("agh", "agh-square", "kf"), ("manna", "500mm", "kf"),
    ("magnetoshield", "shield-stairs", "kf"), ("platen", "60mm", "none")])
def test_each_family_has_a_reference_inside_its_travel(preset, reference, estimator):
    plant = get_plant(preset)
    assert default_reference(plant) == reference
    assert default_estimator(plant) == estimator
    lo, hi = plant.position_bounds
    ref = reference_by_name(reference)
    times = [0.0, 1.0, 5.0, 9.0, 14.0]
    assert all(lo < float(ref(t)) < hi for t in times)


def test_every_recipe_reference_is_a_known_name():
    for rec in RECIPES.values():
        if rec.reference is not None:
            reference_by_name(rec.reference)


def test_unknown_family_has_no_default():
    with pytest.raises(ParameterError, match="belongs to no known plant family"):
        default_reference(object.__new__(type("Odd", (), {"name": "odd"})))


def test_simulate_and_batch_take_the_family_defaults(capsys):
    assert main(["simulate", "--plant", "platen", "--duration", "0.5s", "--json"]) == 0
    run = json.loads(capsys.readouterr().out)
    assert run["reference"] == "60mm" and run["estimator"] == "none"
    assert main(["batch", "--plant", "magnetoshield", "--runs", "2", "--duration", "1s",
                 "--json"]) == 0
    batch = json.loads(capsys.readouterr().out)
    assert batch["reference"] == "shield-stairs" and batch["status_counts"]["ok"] == 2
    # a named reference is kept, and one outside the travel is still refused
    assert main(["simulate", "--plant", "magnetoshield", "--reference", "stairs"]) == 2
    assert "outside magnetoshield's travel" in capsys.readouterr().err


@pytest.mark.parametrize("controller", ["pid-antiwindup", "lqi", "compensator", "rst", "mpc"])
def test_every_agh_design_passes_its_familys_standard_test(controller):
    """The AGH rig's standard test starts at its 15 mm design point (``agh-square``, seed 000
    Fig 6.3's square wave after 1 s there): every standard AGH design is ``ok`` on it. On the
    Inteco stairs, 5 mm off the design point, the RST (started from its design point's
    states) limit-cycled at the coil."""
    from maglab.experiments.designs import design_controller, design_estimator
    from maglab.sim import ClosedLoop, default_sensors, simulate

    plant = get_plant("agh")
    ref = reference_by_name(default_reference(plant))
    assert float(ref(0.0)) == pytest.approx(RECIPES["agh"].position)
    loop = ClosedLoop(controller=design_controller(controller, plant),
                      estimator=design_estimator("kf", plant),
                      sensors=default_sensors(plant, noise=True))
    run = simulate(plant, loop, ref, rng=np.random.default_rng(0))
    assert run.status == "ok", run.info["verdict"]
