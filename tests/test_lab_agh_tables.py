"""Issue 14: identification of an AGH-type rig (seed 000 ch. 4) from measured CSV tables.

Tables are synthesized from known parameters (each inductance law), with seeded noise; the
identification must recover the parameters within their intervals and choose the true law.
"""

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from maglab.cli import main
from maglab.errors import DataFormatError, ParameterError
from maglab.ident.table_synthesis import write_agh_tables
from maglab.ident.tables import (
    fit_current_steps_agh,
    identify_agh_tables,
    read_table,
    simulate_current_steps,
)
from maglab.plants.agh import AghParams, AghPlant
from maglab.plants.agh_laws import ExponentialLaw, PolynomialLaw, law_from_table
from maglab.plants.compiled import kernel_spec
from maglab.plants.preset_file import load_plant_file, read_preset_file

MASS = 0.058  # the 58 g ball
#: True rigs, one per law. Hyperbolic: Table 4.1 in the thesis form Lc = 2 m g / a (eq. 4.15),
#: with a slower decay T_fall (Figs 3.3-3.4).
TRUTHS = {
    "hyperbolic": AghParams(m=MASS, Lc=2 * MASS * 9.81 / 27.3, T_fall=9.0e-3),
    "exponential": AghParams(m=MASS, inductance_law=ExponentialLaw(0.46, 0.44, 0.008)),
    "polynomial": AghParams(m=MASS, inductance_law=PolynomialLaw((0.90, -0.045, 1.2e-3,
                                                                    -1.2e-5))),
}
LEVEL = 0.99  # ~15 intervals checked per rig: 99 % intervals, so a seed rarely misses by chance


@pytest.fixture(scope="module")
def tables(tmp_path_factory):
    root = tmp_path_factory.mktemp("agh-tables")
    return {law: write_agh_tables(p, root / law, rng=np.random.default_rng(14))
            for law, p in TRUTHS.items()}


@pytest.fixture(scope="module")
def reports(tables):
    return {law: identify_agh_tables(mass=MASS, level=LEVEL, **files)
            for law, files in tables.items()}


# ---------------------------------------------------------------------- laws in the plant
@pytest.mark.parametrize("law", [ExponentialLaw(0.46, 0.44, 0.008),
                                 PolynomialLaw((0.90, -0.045, 1.2e-3, -1.2e-5))])
def test_law_derivatives_match_finite_differences(law):
    x = np.linspace(0.0, 0.025, 11)
    h = 1e-6
    fd = (law.inductance(x + h) - law.inductance(x - h)) / (2 * h)
    assert np.allclose(law.dinductance(x), fd, rtol=1e-6)
    assert np.allclose(law.d2inductance(x),
                       (law.dinductance(x + h) - law.dinductance(x - h)) / (2 * h), rtol=1e-5)
    assert law_from_table(law.as_table()) == law


def test_law_table_errors_name_the_entry():
    with pytest.raises(ParameterError, match="law = 'cubic'"):
        law_from_table({"law": "cubic"})
    with pytest.raises(ParameterError, match="missing x0"):
        law_from_table({"law": "exponential", "L0": 0.4, "L1": 0.4})
    with pytest.raises(ParameterError, match="L1 > 0"):
        AghParams(inductance_law={"law": "exponential", "L0": 0.4, "L1": -0.4, "x0": 0.01})


def test_plant_uses_the_law_and_the_default_is_unchanged():
    p = TRUTHS["exponential"]
    plant = AghPlant(p)
    x = np.array([0.012, 0.0, 0.3])
    acc = plant.f(x, [1.0])[1]
    assert acc == pytest.approx(9.81 + p.inductance_law.dinductance(0.012) * 0.09 / (2 * MASS))
    op_x, op_u = plant.equilibrium(x1=0.012)
    assert plant.f(op_x, op_u) == pytest.approx(np.zeros(3), abs=1e-9)
    A, _ = plant.jacobians(op_x, op_u)
    h = 1e-7
    num = (plant.f(op_x + [h, 0, 0], op_u) - plant.f(op_x - [h, 0, 0], op_u)) / (2 * h)
    assert A[:, 0] == pytest.approx(num, rel=1e-5)
    assert AghParams().inductance_law is None and AghPlant().sensor.coefficients[1] == 0.1461


def test_compiled_kernel_only_for_the_hyperbolic_law():
    """The AGH kernel transcribes the hyperbolic law only: another law must not get it."""
    assert kernel_spec(AghPlant()) is not None
    assert kernel_spec(AghPlant(TRUTHS["exponential"])) is None
    assert kernel_spec(AghPlant(TRUTHS["polynomial"])) is None


def test_simulate_runs_a_law_plant_in_python_and_refuses_the_compiled_engine():
    from maglab.sim import ClosedLoop, Constant, simulate
    from simhelpers import StateFeedback

    plant = AghPlant(TRUTHS["exponential"])
    loop = ClosedLoop(controller=StateFeedback(plant, 0.012))
    ref = Constant(0.012, duration=0.05)
    run = simulate(plant, loop, ref)
    assert run.info["engine"] == "python-loop" and not run.info["compiled_plant"]
    assert run.status == "ok"
    with pytest.raises(ParameterError, match="compiled engine"):
        simulate(plant, loop, ref, engine="compiled")


# ---------------------------------------------------------------------- tables
def test_csv_errors_name_the_column_and_unit(tmp_path, tables):
    src = tables["hyperbolic"]["inductance"].read_text()
    cases = {
        "distance_m,inductance_mm": "column 'inductance' is in 'm'; expected 'H'",
        "dist_m,inductance_H": "column 'distance' missing.*distance_m,inductance_H",
        "distance_m,inductance": "column 'inductance' has no unit",
    }
    for header, message in cases.items():
        f = tmp_path / "bad.csv"
        f.write_text(header + src[src.index("\n"):])
        with pytest.raises(DataFormatError, match=message):
            read_table(f, "inductance")
    f.write_text("distance_mm,inductance_mH\n" + "\n".join(f"{i},{900 - 10 * i}"
                                                          for i in range(8)))
    t = read_table(f, "inductance")  # scaled units are converted to SI
    assert t["distance"][1] == pytest.approx(1e-3) and t["inductance"][0] == pytest.approx(0.9)


def test_step_fit_recovers_T_and_T_fall():
    t = np.arange(800) * 5e-4
    u = np.where((t // 0.05) % 2 == 0, 3.0, 1.0)
    i = simulate_current_steps(u, k=0.2375, uc=0.2077, T=6.83e-3, T_fall=9e-3, x0=0.5, Ts=5e-4)
    i = i + 2e-3 * np.random.default_rng(3).standard_normal(i.size)
    fit = fit_current_steps_agh(t, u, i, k=0.2375, uc=0.2077, level=LEVEL)
    assert fit.use_fall and fit.chosen.covers({"T": 6.83e-3, "T_fall": 9e-3})
    same = simulate_current_steps(u, k=0.2375, uc=0.2077, T=6.83e-3, T_fall=None, x0=0.5,
                                  Ts=5e-4) + 2e-3 * np.random.default_rng(3).standard_normal(800)
    one = fit_current_steps_agh(t, u, same, k=0.2375, uc=0.2077, level=LEVEL)
    assert not one.use_fall and one.T_fall is None  # BIC keeps one time constant
    assert one.chosen.covers({"T": 6.83e-3})


@pytest.mark.parametrize("law", list(TRUTHS))
def test_law_selection_picks_the_true_law(reports, law):
    chosen = reports[law].laws.chosen.law
    assert chosen.split("-")[0] == law
    assert reports[law].laws.criterion == "BIC"
    others = [f.bic for f in reports[law].laws.fits if f.law.split("-")[0] != law]
    # "strong" evidence on Kass & Raftery's scale (dBIC > 6); a quartic imitates the
    # exponential best
    assert reports[law].laws.chosen.bic < min(others) - 6


@pytest.mark.parametrize("law", list(TRUTHS))
def test_parameters_recovered_within_their_intervals(reports, law):
    rep, true = reports[law], TRUTHS[law]
    assert rep.gain.covers({"k": true.k, "uc": true.uc})
    steps = rep.steps
    assert steps.use_fall == (true.T_fall is not None)
    assert steps.chosen.covers({"T": true.T, **({"T_fall": true.T_fall} if true.T_fall else {})})
    sel = rep.laws
    if law == "hyperbolic":
        fit = sel["hyperbolic"].fit
        assert fit.covers({"L0": true.L0, "a": true.a, "b": true.b})
        lo, hi = rep.interval["Lc"]
        assert lo <= true.Lc <= hi
    elif law == "exponential":
        t = true.inductance_law
        assert sel["exponential"].fit.covers({"L0": t.L0, "L1": t.L1, "x0": t.x0})
    else:
        c = true.inductance_law.coefficients
        assert sel["polynomial-3"].fit.covers({f"c{k}": v for k, v in enumerate(c)})
    x = np.linspace(0.002, 0.022, 6)  # the plant's force law, whatever the law's parameters
    assert np.allclose(rep.params.dinductance(x), true.dinductance(x), rtol=0.03)
    assert np.allclose(AghPlant(rep.params).sensor.voltage(x), true.position_sensor().voltage(x),
                       atol=5e-3)


def test_preset_file_round_trip_keeps_law_sensor_and_intervals(tmp_path, reports):
    rep = reports["exponential"]
    path = rep.write_preset(tmp_path / "rig.toml")
    pf = read_preset_file(path)
    assert pf.params == rep.params and pf.level == LEVEL
    assert set(pf.interval) >= {"k", "uc", "T", "inductance_law.L1", "inductance_law.x0"}
    assert pf.provenance["inductance_law"]["chosen"] == "exponential"
    plant = load_plant_file(path)
    assert plant.params.inductance_law == rep.params.inductance_law
    assert plant.sensor.coefficients == rep.params.sensor_coefficients
    hyp = reports["hyperbolic"].write_preset(tmp_path / "hyp.toml")
    p = load_plant_file(hyp).params
    assert p.inductance_law is None and p.T_fall is not None
    assert p.Lc == pytest.approx(2 * MASS * 9.81 / p.a)
    assert kernel_spec(load_plant_file(hyp)) is not None


# ---------------------------------------------------------------------- CLI end to end
def _cli(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_identify_analyze_simulate(tmp_path, tables, capsys):
    f = tables["exponential"]
    out = tmp_path / "P.toml"
    code, text, err = _cli(capsys, "identify", "agh", "--sensor", f["sensor"], "--current",
                           f["current"], "--inductance", f["inductance"], "--steps", f["steps"],
                           "--mass", "58g", "--out", out, "--json")
    assert code == 0, err
    res = json.loads(text)
    assert res["inductance_laws"]["chosen"] == "exponential"
    assert res["parameters"]["m"] == pytest.approx(MASS) and res["preset_file"] == str(out)
    code, text, err = _cli(capsys, "analyze", "--plant-file", out, "--at", "12mm", "--json")
    assert code == 0, err
    a = json.loads(text)
    assert a["operating_point"]["x"][0] == pytest.approx(0.012)
    true_i = math.sqrt(2 * MASS * 9.81 / -TRUTHS["exponential"].dinductance(0.012))
    assert a["operating_point"]["x"][2] == pytest.approx(true_i, rel=0.01)
    code, text, err = _cli(capsys, "simulate", "--plant-file", out, "--duration", "1s", "--json")
    assert code == 0, err
    s = json.loads(text)
    # the family's standard test (seed 000's square wave about the 15 mm design point): the
    # default lqr-tracking holds its first level within 0.1 mm on this identified rig
    assert s["status"] == "ok" and s["engine"] == "python-loop"
    assert s["verdict"]["final_error_m"] < 1e-4 and s["verdict"]["oscillation_m"] < 2e-4
    code, text, err = _cli(capsys, "simulate", "--plant-file", out, "--duration", "1s",
                           "--reference", "stairs", "--json")
    assert code == 0, err
    s = json.loads(text)
    # at the Inteco stairs' 10 mm start, 5 mm off its design point, the same design (no
    # integral action) holds 0.52 mm off: "not-tracking" under the 1 % (0.25 mm) final error
    # limit; it levitates, steady (swing 0.04 mm)
    assert s["status"] == "not-tracking"
    assert 3e-4 < s["verdict"]["final_error_m"] < 1e-3 and s["verdict"]["oscillation_m"] < 2e-4


def test_cli_errors_are_one_line(tmp_path, tables, capsys):
    f = tables["hyperbolic"]
    code, _, err = _cli(capsys, "identify", "agh", "--sensor", f["sensor"], "--current",
                        f["current"], "--mass", "58g", "--out", tmp_path / "x.toml")
    assert code == 2 and "--inductance" in err and len(err.strip().splitlines()) == 1
    code, _, err = _cli(capsys, "identify", "agh", "--sensor", f["sensor"], "--current",
                        f["current"], "--inductance", f["inductance"], "--mass", "58g", "--out",
                        f["sensor"], "--force")
    assert code == 2 and "refusing" in err
    assert "distance" in f["sensor"].read_text().splitlines()[0]  # the input is intact


def test_a_falling_sensor_is_refused_clearly(tmp_path, tables):
    f = tables["hyperbolic"]
    rows = f["sensor"].read_text().splitlines()
    flipped = [rows[0]] + [f"{r.split(',')[0]},{5 - float(r.split(',')[1])}" for r in rows[1:]]
    (tmp_path / "s.csv").write_text("\n".join(flipped) + "\n")
    with pytest.raises(DataFormatError, match="falls with the distance"):
        identify_agh_tables(sensor=tmp_path / "s.csv", current=f["current"],
                            inductance=f["inductance"], mass=MASS)


def test_synthetic_agh_run_still_works(capsys):
    code, text, _ = _cli(capsys, "identify", "agh", "--seed", "1", "--json")
    assert code == 0 and "current_loop" in json.loads(text)


def test_law_requested_overrides_bic(tables):
    f = tables["exponential"]
    rep = identify_agh_tables(mass=MASS, law="hyperbolic", **f)
    assert rep.laws.chosen.law == "hyperbolic" and rep.laws.criterion == "requested"
    assert rep.params.inductance_law is None
    assert replace(rep.params, T=rep.params.T).Lc > 0


def test_example_tables_are_the_scripts_and_identify(tmp_path):
    """examples/agh-tables: the shipped CSVs are what make_tables.py writes, and they identify
    the example's rig."""
    import importlib.util
    from pathlib import Path

    folder = Path(__file__).resolve().parent.parent / "examples" / "agh-tables"
    spec = importlib.util.spec_from_file_location("make_tables", folder / "make_tables.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    fresh = mod.main(tmp_path)
    for table, path in fresh.items():
        assert path.read_text() == (folder / path.name).read_text(), table
    rep = identify_agh_tables(mass=MASS, **{t: folder / p.name for t, p in fresh.items()})
    assert rep.laws.chosen.law == "exponential" and rep.steps.use_fall
    true = mod.TRUE_RIG.inductance_law
    assert rep.laws.chosen.fit.covers({"L0": true.L0, "L1": true.L1, "x0": true.x0})


@settings(max_examples=30, deadline=None)
@given(L0=st.floats(0.1, 1.0), L1=st.floats(0.01, 1.0), x0=st.floats(1e-3, 0.05),
       coeffs=st.lists(st.floats(-1.0, 1.0), min_size=2, max_size=6))
def test_laws_survive_the_preset_file(tmp_path_factory, L0, L1, x0, coeffs):
    """Any law written to a preset file reads back as the same law (property)."""
    from maglab.plants.preset_file import write_preset_file

    folder = tmp_path_factory.mktemp("laws")
    for law in (ExponentialLaw(L0, L1, x0), PolynomialLaw(tuple(coeffs))):
        path = write_preset_file(folder / "p.toml", AghPlant(AghParams(inductance_law=law)))
        assert read_preset_file(path).params.inductance_law == law.validate()


def test_identified_sensor_reaches_the_compiled_loop():
    """A hyperbolic preset keeps the compiled loop, and its own sensor polynomial is the one
    both engines measure through (the same noisy run from both)."""
    from maglab.sim import ClosedLoop, default_sensors, reference_by_name, simulate
    from simhelpers import LinearStateFeedback, SteadyKalman

    p = replace(TRUTHS["hyperbolic"], sensor_coefficients=(0.0, 0.16, -0.04, 0.0045, -0.0001))
    plant = AghPlant(p)
    assert plant.sensor.coefficients == p.sensor_coefficients
    sensors = default_sensors(plant)
    assert sensors.outputs[0].characteristic.coefficients == p.sensor_coefficients
    loop = ClosedLoop(controller=LinearStateFeedback(plant, 0.012),
                      estimator=SteadyKalman(plant, 0.012), sensors=sensors)
    ref = reference_by_name("step")
    runs = [simulate(plant, loop, ref, duration=0.5, rng=np.random.default_rng(2), engine=e)
            for e in ("python", "compiled")]
    assert [r.info["engine"] for r in runs] == ["python-loop", "compiled-loop"]
    np.testing.assert_array_equal(runs[1].measurements, runs[0].measurements)
    # the engines differ by ~2e-7 m/s in velocity on the AGH plant with Table 4.1's own sensor
    # too (not this hook's doing; reported to the lead); the measurements above are identical
    np.testing.assert_allclose(runs[1].states, runs[0].states, rtol=0, atol=1e-6)
