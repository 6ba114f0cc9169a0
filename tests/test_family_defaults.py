"""A run names no reference or estimator: each plant family's own (its standard test, or a
set point at its design position; an estimator it has)."""

import json

import pytest

from maglab.cli.main import main
from maglab.errors import ParameterError
from maglab.experiments.designs import RECIPES, default_estimator, default_reference
from maglab.plants import get_plant
from maglab.sim import reference_by_name


@pytest.mark.parametrize("preset, reference, estimator", [
    ("inteco-rig", "stairs", "kf"), ("agh", "square", "kf"), ("manna", "500mm", "kf"),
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
