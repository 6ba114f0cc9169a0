"""Plant families from preset files without code (issue 14): the current-driven coil (agh), the
voltage-driven coil with its force constant (manna), the permanent-magnet levitator
(magnetoshield, AutomationShield's published model), each with its sensor and actuator
characteristics; and a user's own plant class (examples/own_plant.py) from a preset file, the
designs and the simulator, from Python and the command line."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from maglab.cli import main
from maglab.errors import DataFormatError, ParameterError
from maglab.experiments.designs import design_controller, design_estimator
from maglab.experiments.runner import build_plant, load_scenario
from maglab.experiments.zones import default_zone_controllers
from maglab.linear import equilibrium, linearize
from maglab.plants import get_plant
from maglab.plants.magnetoshield import MagnetoShieldParams
from maglab.plants.preset_file import PLANT_KINDS, load_plant_file, write_preset_file
from maglab.plants.sensors import HallPositionSensor
from maglab.sim import ClosedLoop, Step, default_actuator, default_sensors, simulate
from maglab.sim.verdict import LOSS_STATUSES
from user_family import user_family

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
SHIELD = EXAMPLES / "magnetoshield.toml"


@pytest.mark.parametrize("kind", sorted(PLANT_KINDS))
def test_every_file_kind_round_trips_at_its_defaults(tmp_path, kind):
    family = PLANT_KINDS[kind]
    plant = family.build(family.params_type(), f"my-{kind}")
    back = load_plant_file(write_preset_file(tmp_path / f"{kind}.toml", plant))
    assert type(back) is type(plant) and back.params == plant.params


def test_the_example_magnetoshield_file_is_the_published_model():
    plant = load_plant_file(SHIELD)
    assert plant.name == "my-magnetoshield"
    p, ref = plant.params, MagnetoShieldParams()
    for name in ("m", "R", "L", "Km", "Ke", "C", "u_max", "y_min", "y_max", "hall_p1",
                 "hall_p2", "dac_bits", "adc_bits"):
        assert getattr(p, name) == getattr(ref, name), name
    # Linear_identification_SS_Alternative.m's structure at (y0, i0): A = [0 1 0; alpha 0
    # -beta; 0 gamma -delta], B = [0 0 epsilon]'
    op = equilibrium(plant, position=0.0145)
    y0, i0 = op.x[0], op.x[2]
    assert i0 == pytest.approx(p.g * p.m * y0**4 / p.Km) and op.u[0] == pytest.approx(p.R * i0)
    model = linearize(plant, op)
    alpha, beta = 4 * p.Km * i0 / (p.m * y0**5), p.Km / (p.m * y0**4)
    gamma, delta = p.Ke / (p.L * y0**4), p.R / p.L
    np.testing.assert_allclose(model.A, [[0, 1, 0], [alpha, 0, -beta], [0, gamma, -delta]])
    np.testing.assert_allclose(model.B.ravel(), [0, 0, 1 / p.L])
    assert np.sum(np.linalg.eigvals(model.A).real > 0) == 1  # the magnet falls or sticks


def test_magnetoshield_sensor_chain_meets_the_api_constants():
    plant = get_plant("magnetoshield")
    p, hall = plant.params, plant.sensor
    step = p.adc_step
    assert step == pytest.approx(3.3 / 1023)  # AutomationShield.h ARES3V3
    # the default calibration (D_P1_DEF, D_P2_DEF) reads, in 10-bit steps, the API's Hall
    # saturation constants (MagnetoShield.h, AVR): HALL_LSAT = 28 (R3; the magnet on the
    # ground, 17 mm) and HALL_HSAT = 621 (R4; against the stop, 12 mm)
    assert round(float(hall.voltage(0.017)) / step) == 28
    assert round(float(hall.voltage(0.012)) / step) == 621
    y = np.linspace(0.012, 0.017, 11)
    np.testing.assert_allclose(hall.position(hall.voltage(y)), y, rtol=1e-12)
    assert np.all(np.diff(hall.voltage(y)) < 0)  # a nearer magnet (to the Hall) reads lower
    sensors = default_sensors(plant)
    assert sensors.outputs[0].characteristic == hall and sensors.outputs[0].quantum == step
    assert sensors.outputs[1].quantum == pytest.approx(step / 30.0)  # IGAIN 33.33 mA/V
    assert default_actuator(plant).quantum == pytest.approx(10.0 / 255)  # 8-bit D/A
    with pytest.raises(ParameterError, match="dac_bits must be an integer"):
        MagnetoShieldParams(dac_bits=8.5)
    assert default_actuator(plant.__class__(MagnetoShieldParams(dac_bits=0))).quantum is None


@settings(max_examples=40, deadline=None)
@given(p1=st.floats(1.0, 10.0), p2=st.floats(0.1, 0.5), sensitivity=st.floats(5e-4, 5e-3),
       frac=st.floats(0.0, 1.0))
def test_hall_characteristic_inverts_exactly(p1, p2, sensitivity, frac):
    hall = HallPositionSensor(offset=2.5, sensitivity=sensitivity, p1=p1, p2=p2, x_min=0.012,
                              x_max=0.017)
    y = 0.012 + frac * 0.005
    assert float(hall.position(hall.voltage(y))) == pytest.approx(y, rel=1e-12)
    assert float(hall.position(10.0)) == 0.012  # no field: clipped to the range's end


def test_the_example_scenario_runs_the_example_file():
    scenario = load_scenario(EXAMPLES / "magnetoshield-scenario.toml")
    assert scenario.reference == "shield-stairs" and scenario.duration == 25.0
    assert build_plant(scenario) == load_plant_file(SHIELD)


def test_manna_force_constant_and_characteristics_from_a_file(tmp_path):
    path = tmp_path / "maglev.toml"
    path.write_text('kind = "manna"\ninherits = "manna"\n[parameters]\nM = 0.068\nR = 11.0\n'
                    'L = 0.4\nK = 4.7e-3\ny_max = 0.014\ne_max = 24.0\nposition_quantum = 1e-5\n'
                    'position_noise = 2e-6\ndac_quantum = 0.01\n')
    plant = load_plant_file(path)
    op = equilibrium(plant, position=0.007)
    # M g = K i^2 / y at rest (seed 003 eq. 2 with the force constant)
    assert op.x[0] == pytest.approx(np.sqrt(0.068 * 9.8 * 0.007 / 4.7e-3))
    assert np.max(np.abs(plant.f(op.x, op.u))) < 1e-9
    sensors = default_sensors(plant)
    assert (sensors.outputs[0].quantum, sensors.outputs[0].noise_std) == (1e-5, 2e-6)
    assert sensors.outputs[1].quantum is None and sensors.outputs[1].noise_std == 0.0
    assert default_actuator(plant).quantum == 0.01
    seed = get_plant("manna")  # the seed's own: K = 1, ideal readings and actuator
    assert seed.params.K == 1.0 and default_sensors(seed).is_ideal
    assert default_actuator(seed).quantum is None


def test_agh_dac_from_a_file(tmp_path):
    path = tmp_path / "agh.toml"
    path.write_text(f'kind = "agh"\ninherits = "agh"\n[parameters]\ndac_quantum = {10 / 4096}\n')
    assert default_actuator(load_plant_file(path)).quantum == pytest.approx(10 / 4096)
    assert default_actuator(get_plant("agh")).quantum is None


def test_magnetoshield_levitates_from_its_file_compiled_as_in_python():
    """The compiled loop (the family's kernel, the Hall characteristic, the 8-bit D/A) gives
    the Python loop's run."""
    plant = load_plant_file(SHIELD)
    controller = design_controller("lqi", plant)
    estimator = design_estimator("kf", plant)
    loop = ClosedLoop(controller=controller, estimator=estimator, sensors=default_sensors(plant))
    ref = Step(initial=0.0145, final=0.0135, t_step=0.05, duration=0.35)
    slow = simulate(plant, loop, ref, rng=np.random.default_rng(3), engine="python")
    tr = simulate(plant, loop, ref, rng=np.random.default_rng(3))
    assert tr.info["engine"] == "compiled-loop" and tr.status == "ok"
    assert slow.status == "ok" and slow.states.shape == tr.states.shape
    np.testing.assert_allclose(tr.states, slow.states, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.measurements, slow.measurements, rtol=0, atol=1e-12)
    np.testing.assert_allclose(tr.inputs, slow.inputs, rtol=0, atol=1e-12)
    assert abs(tr.position[-1] - 0.0135) < 1e-4  # on the new set point within 0.1 mm
    assert np.all((tr.position > 0.0125) & (tr.position < 0.0155))
    applied = tr.inputs[:, 0]
    levels = applied / (10.0 / 255)
    np.testing.assert_allclose(levels, np.round(levels), atol=1e-9)  # the 8-bit D/A's


def test_magnetoshield_end_to_end_from_the_command_line(capsys, tmp_path):
    """The one end-to-end test: analyze, design (saved), simulate the saved design."""
    assert main(["analyze", "--plant-file", str(SHIELD), "--at", "14mm", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["operating_point"]["x"][0] == pytest.approx(0.014)
    saved = tmp_path / "pid.toml"
    assert main(["design", "pid", "--plant-file", str(SHIELD), "--save", str(saved)]) == 0
    capsys.readouterr()
    assert main(["simulate", "--plant-file", str(SHIELD), "--controller", str(saved),
                 "--estimator", "none", "--reference", "14mm", "--duration", "0.4s",
                 "--json"]) == 0
    run = json.loads(capsys.readouterr().out)
    # 0.4 s: too short for the verdict's settled window (its tracking is asserted here)
    assert run["status"] not in LOSS_STATUSES and run["engine"] == "compiled-loop"
    assert run["metrics"]["max_abs_error"] < 2e-4
    # the Inteco rig's stairs (8-12 mm) lie outside the travel; the family's own staircase
    # (AutomationShield's 13-15 mm) is the default
    assert main(["simulate", "--plant-file", str(SHIELD), "--controller", "lqi", "--reference",
                 "stairs"]) == 2
    assert "starts at 10 mm, outside my-magnetoshield's travel [12, 17] mm" in \
        capsys.readouterr().err
    assert main(["plants", "--json"]) == 0
    assert "magnetoshield" in capsys.readouterr().out
    # the batch runs the family's compiled kernel
    assert main(["batch", "--plant-file", str(SHIELD), "--controller", "lqi", "--estimator",
                 "kf", "--runs", "2", "--reference", "14mm", "--json"]) == 0
    batch = json.loads(capsys.readouterr().out)
    assert batch["status_counts"] == {"ok": 2}


def test_a_user_family_from_a_preset_file(tmp_path):
    path = tmp_path / "coil.toml"
    with user_family() as own:
        write_preset_file(path, own.OffsetCoilPlant(own.OffsetCoilParams(m=0.025)),
                          name="my-coil")
        plant = load_plant_file(path)
        assert isinstance(plant, own.OffsetCoilPlant) and plant.params.m == 0.025
        assert default_actuator(plant).quantum == plant.params.dac_quantum
        controller = design_controller("lqi", plant)
        loop = ClosedLoop(controller=controller, sensors=default_sensors(plant))
        ref = Step(initial=0.008, final=0.009, t_step=0.02, duration=0.25)
        tr = simulate(plant, loop, ref, rng=np.random.default_rng(0))
        # 0.25 s: too short for the verdict's settled window (the tracking is asserted here)
        assert tr.status not in LOSS_STATUSES and tr.info["engine"] == "python-loop"
        assert abs(tr.position[-1] - 0.009) < 2e-4
        back = load_plant_file(write_preset_file(tmp_path / "again.toml", plant))
        assert back == plant
        with pytest.raises(ParameterError, match="no default zone designs; name them"):
            default_zone_controllers(plant)
    assert default_zone_controllers(get_plant("magnetoshield")) == ("pid", "lqi")
    with pytest.raises(DataFormatError, match="not a known plant kind; known kinds: .*manna"):
        load_plant_file(path)  # unregistered again


def test_a_user_family_on_the_command_line(capsys, tmp_path, monkeypatch):
    path = tmp_path / "coil.toml"
    with user_family() as own:
        write_preset_file(path, own.OffsetCoilPlant())
    monkeypatch.setenv("MAGLAB_PLUGINS", "no_such_plant_module")
    assert main(["analyze", "--plant-file", str(path)]) == 2
    assert "cannot import plant module 'no_such_plant_module'" in capsys.readouterr().err
    with user_family():  # what MAGLAB_PLUGINS=own_plant imports (already imported here)
        monkeypatch.setenv("MAGLAB_PLUGINS", "own_plant")
        assert main(["analyze", "--plant-file", str(path), "--at", "8mm", "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["operating_point"]["x"][0] == pytest.approx(0.008)
