"""The platen from the command line: ``maglab analyze platen --at 60mm`` and friends."""

import json

import numpy as np
import pytest

from maglab.cli import main
from maglab.experiments.platen_scenarios import lqr_gain
from maglab.linear import equilibrium, linearize
from maglab.plants import get_plant


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_platen_is_listed(capsys):
    code, out, _ = run(capsys, "plants", "--json")
    assert code == 0 and "platen" in {p["name"] for p in json.loads(out)["presets"]}


def test_analyze_platen_at_60mm(capsys):
    code, out, _ = run(capsys, "analyze", "platen", "--at", "60mm", "--Ts", "1ms", "--json")
    assert code == 0
    data = json.loads(out)
    op = data["operating_point"]
    assert op["state_names"] == ["g", "g_dot", "x", "x_dot", "z", "z_dot"]
    assert op["input_names"] == ["iq1", "iq2", "id1", "id2"]
    assert op["x"][0] == pytest.approx(0.06) and op["u"][2] == pytest.approx(-0.5)
    assert data["controllable"] and data["observable"] and not data["stable"]
    assert data["outputs"] == ["g", "x", "z"]
    assert data["transfer_function"] is None and data["zeros"] is None  # 4 inputs, 3 outputs
    assert "levitation" not in data  # not a single-axis levitator
    assert len(data["discrete"]["poles"]) == 6
    code, out, _ = run(capsys, "analyze", "platen", "--at", "60mm")
    assert code == 0 and "id2" in out


def test_analyze_platen_outside_the_well_posed_range_is_one_line(capsys):
    code, out, err = run(capsys, "analyze", "platen", "--at", "30mm")
    assert code == 2 and out == ""
    assert "feasible gaps [35" in err and len(err.strip().splitlines()) == 1


def test_design_lqr_platen_matches_the_scenario_gain(capsys):
    pytest.importorskip("maglab.cli.design_cmd")
    code, out, _ = run(capsys, "design", "lqr", "platen", "--at", "60mm", "--Q",
                       "100,1,1,1,1,1", "--R", "1,1,1,1", "--json")
    assert code == 0
    data = json.loads(out)
    plant = get_plant("platen")
    K = lqr_gain(linearize(plant, equilibrium(plant, gap=0.06)))
    np.testing.assert_allclose(np.array(data["K"], dtype=float), K, atol=1e-9)
