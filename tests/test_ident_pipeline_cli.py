"""``maglab identify``: every procedure on the rig's data, the preset file it writes, and the
sub-commands' JSON contract."""

import json
from pathlib import Path

import pytest

from maglab.cli import main
from maglab.ident import identify_inteco
from maglab.linear import equilibrium
from maglab.plants import IntecoParams, IntecoPlant
from maglab.plants.preset_file import load_plant_file, read_preset_file
from shared_paths import DATA, needs_data

TABLE5 = IntecoParams()


def run(capsys, *args):
    code = main([str(a) for a in args])
    out, err = capsys.readouterr()
    return code, out, err


@pytest.fixture(scope="module")
def identified(tmp_path_factory):
    if DATA is None:
        pytest.skip("shared/data/inteco-mls not found beside the repository")
    out = tmp_path_factory.mktemp("ident")
    rep = identify_inteco(DATA / "identification", plots=out / "plots")
    path = rep.write_preset(out / "my-rig.toml")
    return rep, path


def test_identified_parameters_match_tables_3_and_5(identified):
    rep, _ = identified
    p = rep.params
    assert (p.k, p.c, p.V_min) == pytest.approx((11.658, -0.5608, 0.043), rel=1e-4)  # Table 3
    for name in ("L0", "az", "Lz", "aI", "bI", "LI"):  # Table 5, within 1 %
        assert getattr(p, name) == pytest.approx(getattr(TABLE5, name), rel=0.01), name
        lo, hi = rep.interval[name]
        assert lo <= getattr(TABLE5, name) <= hi, name
    assert p.m == 0.06054 and p.R == 4.17  # not identified: the rig's values
    assert rep.force_law is not None and rep.force_law.verdict == 2.0
    assert rep.inductance.r2 == pytest.approx(0.961, abs=5e-4)  # Table 4's R^2
    assert len(rep.plots) == 9 and all(Path(f).stat().st_size > 10_000 for f in rep.plots)


def test_preset_file_is_complete_and_loads(identified):
    rep, path = identified
    pf = read_preset_file(path)
    assert pf.kind == "inteco" and pf.name == "my-rig" and pf.level == 0.95
    assert set(pf.stderr) == {"k", "c", "V_min", "L0", "az", "Lz", "aI", "bI", "LI"}
    # 4 sensor, 21 inductance, 19 force files and the 14 closed-loop logs with plateaus
    assert len(pf.provenance["files"]) == len(rep.files) == 58
    assert pf.provenance["fits"]["levitation"]["n"] == 65
    assert pf.provenance["force_law"]["verdict"] == 2.0
    plant = load_plant_file(path)
    assert isinstance(plant, IntecoPlant) and plant.params == rep.params
    assert equilibrium(plant, position=0.010).x[2] == pytest.approx(0.95, abs=0.01)


@needs_data
def test_identify_all_command(capsys, tmp_path):
    out = tmp_path / "rig.toml"
    code, text, err = run(capsys, "identify", "all", DATA / "identification", "--out", out,
                          "--json")
    assert code == 0, err
    data = json.loads(text)
    for key in ("parameters", "stderr", "interval", "fit_quality", "pwm", "inductance_table4",
                "inductance_final", "force", "levitation", "force_law", "noise", "sensor",
                "files", "preset_file"):
        assert key in data, key
    # procedure 6 gives az = 157.38 1/m; procedure 8 (on by default with the closed-loop logs)
    # refines it to 163.65 (docs/validation.md)
    assert data["levitation"]["az"] == pytest.approx(157.38, rel=1e-3)
    assert "greybox" in data
    assert data["parameters"]["az"] == pytest.approx(163.65, rel=2e-3)
    assert data["force_law"]["verdict"] == 2.0
    assert load_plant_file(out).params.az == pytest.approx(data["parameters"]["az"])


@needs_data
def test_procedure_subcommands_json(capsys):
    ident = DATA / "identification"
    code, text, _ = run(capsys, "identify", "noise", ident / "sensor" / "_last.mat", "--json")
    assert code == 0
    assert json.loads(text)["signals"]["z"]["std"] == pytest.approx(2.684386e-5, rel=1e-6)
    code, text, _ = run(capsys, "identify", "pwm", "--json")
    assert code == 0 and json.loads(text)["U_min"] == pytest.approx(0.05179276, rel=1e-6)
    code, text, _ = run(capsys, "identify", "sensor", ident / "sensor" / "sensor_data.mat",
                        "--json")
    assert code == 0 and json.loads(text)["excluded_saturated_points"] == 6
    code, text, _ = run(capsys, "identify", "current-loop", ident / "inductance" / "1.18.mat",
                        "--json")
    assert code == 0 and 4.0 < json.loads(text)["R_eff"] < 4.3


def test_agh_subcommand_and_tables(capsys):
    code, text, _ = run(capsys, "identify", "agh", "--seed", "3")
    assert code == 0
    assert "steady current line" in text and "current loop" in text
    code, text, _ = run(capsys, "identify", "agh", "--json")
    assert code == 0 and json.loads(text)["current_gain"]["parameters"]["k"]["value"] == \
        pytest.approx(0.2375, rel=0.01)


@pytest.mark.parametrize(
    "args, fragment",
    [
        (["identify", "all", "/nonexistent/dir"], "expected the identification directory"),
        (["identify", "force", "/nonexistent/dir"], "expected a directory of measurement"),
        (["identify", "noise", "/nonexistent.mat"], "no such file"),
        (["identify", "all", "/tmp", "--mass", "heavy"], "--mass: cannot read 'heavy'"),
    ],
)
def test_errors_are_one_line(capsys, args, fragment):
    code, out, err = run(capsys, *args)
    assert code == 2 and out == ""
    assert fragment in err and err.count("\n") == 1
