"""maglab simulate / compare / replay: JSON contracts and one-line errors."""

import json
from pathlib import Path

import pytest

from maglab.cli import main
from shared_paths import DATA, needs_data


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_simulate_json_contract(capsys, tmp_path):
    code, out, err = run(capsys, "simulate", "--controller", "lqi", "--reference", "updown",
                         "--duration", "4s", "--seed", "3", "--json", "--out", str(tmp_path))
    assert code == 0, err
    data = json.loads(out)
    assert data["status"] == "ok"
    for key in ("rms_error", "iae", "ise", "itae", "overshoot", "settling_time",
                "steady_state_error", "control_rms", "control_total_variation",
                "saturation_fraction"):
        assert key in data["metrics"]
    assert data["metrics"]["rms_error"] < 1e-3
    assert data["engine"] == "compiled-loop" and data["wall_time"] > 0
    assert any(f.endswith(".mat") for f in data["files"])
    assert all(Path(f).exists() for f in data["files"])


def test_simulate_is_reproducible_and_seed_matters(capsys):
    args = ("simulate", "--controller", "lqr-tracking", "--duration", "1s", "--json")
    a = json.loads(run(capsys, *args, "--seed", "1")[1])["metrics"]["rms_error"]
    b = json.loads(run(capsys, *args, "--seed", "1")[1])["metrics"]["rms_error"]
    c = json.loads(run(capsys, *args, "--seed", "2")[1])["metrics"]["rms_error"]
    assert a == b and a != c


def test_simulate_scenario_file_and_loss_status(capsys, tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('[plant]\npreset = "inteco-rig"\n[controller]\nname = "lqr"\n'
                 '[estimator]\nname = "none"\n[reference]\nname = "step"\n'
                 '[run]\nx0 = "26mm"\nduration = "2s"\n[noise]\nsensors = false\n')
    code, out, _ = run(capsys, "simulate", str(f), "--json")
    data = json.loads(out)
    assert code == 0 and data["status"] == "levitation-lost"
    assert data["events"][0]["kind"] == "contact-floor"


def test_compare_json_rows(capsys):
    code, out, err = run(capsys, "compare", "--controllers", "lqr-tracking,pid-antiwindup",
                         "--references", "sine-fast", "--json")
    assert code == 0, err
    rows = json.loads(out)["rows"]
    assert [r["controller"] for r in rows] == ["lqr-tracking", "pid-antiwindup"]
    for r in rows:
        assert set(r) >= {"plant", "controller", "estimator", "reference", "status", "metrics"}
        assert r["status"] == "ok"
    assert rows[0]["rig_rms_error"] == pytest.approx(0.365e-3, abs=5e-7)  # README, 3 digits


@pytest.mark.skipif(DATA is None, reason="shared/data/inteco-mls not found")
def test_replay_json_and_accuracy(capsys):
    log = DATA / "closed-loop" / "multisteps_stairs" / "lqr_tracking-kf.mat"
    code, out, err = run(capsys, "replay", str(log), "--json")
    assert code == 0, err
    data = json.loads(out)
    # issue 4: <= 0.25 mm on this log
    assert data["rms_position_deviation"] <= 0.25e-3
    assert data["rms_control_deviation"] < 0.15
    assert data["status"] == "ok"


@pytest.mark.parametrize("args, fragment", [
    (("simulate", "--controller", "bogus"), "unknown controller 'bogus'"),
    (("simulate", "--estimator", "magic"), "unknown estimator 'magic'"),
    (("simulate", "--reference", "zig"), "unknown reference 'zig'"),
    (("simulate", "--noise", "maybe"), "--noise must be on or off"),
    (("simulate", "--duration", "5kg"), "not a time unit"),
    (("simulate", "--plant", "nosuch"), "unknown plant preset"),
    (("simulate", "/nonexistent.toml"), "no such scenario file"),
    (("simulate", "magnetoshield"), "to run the preset 'magnetoshield', give --plant"),
    (("compare", "--study", "everything"), "--study must be one of"),
    (("compare", "--controllers", "lqr-tracking,wrong"), "unknown controller 'wrong'"),
    (("replay", "/nonexistent.mat"), "no such log file"),
])
def test_bad_input_is_one_line_exit_2(capsys, args, fragment):
    code, out, err = run(capsys, *args)
    assert code == 2
    assert fragment in err and len(err.strip().splitlines()) == 1


def test_simulate_platen_from_55_to_60mm(capsys):
    # issue 6: maglab simulate --plant platen (seed 002's LQR, Q = diag(100,1,...), R = I4)
    code, out, err = run(capsys, "simulate", "--plant", "platen", "--controller",
                         "lqr-tracking", "--estimator", "none", "--reference", "60mm", "--x0",
                         "55mm", "--duration", "1s", "--noise", "off", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["status"] == "ok"
    assert data["metrics"]["max_abs_error"] == pytest.approx(5e-3, rel=1e-6)  # the start
    assert abs(data["metrics"]["steady_state_error"]) < 1e-4


def test_platen_refuses_single_input_designs(capsys):
    code, _, err = run(capsys, "simulate", "--plant", "platen", "--controller", "pid",
                       "--estimator", "none", "--reference", "60mm")
    assert code == 2 and "not available for the platen" in err


def test_compare_writes_the_report(capsys, tmp_path):
    code, out, err = run(capsys, "compare", "--controllers", "lqr-tracking,lqi", "--references",
                         "updown", "--duration", "4s", "--out", str(tmp_path), "--json")
    assert code == 0, err
    files = json.loads(out)["files"]
    html = tmp_path / "report.html"
    assert str(html) in files and html.stat().st_size > 50_000
    text = html.read_text()
    assert "data:image/png;base64" in text and "lqi" in text and "levitation region" in text


@needs_data
def test_replay_writes_its_report(capsys, tmp_path):
    log = DATA / "closed-loop" / "sinusoidal_slow" / "lqr_tracking-kf.mat"
    code, out, err = run(capsys, "replay", str(log), "--out", str(tmp_path), "--json")
    assert code == 0, err
    assert (tmp_path / "report.html").exists() or any(f.endswith(".html")
                                                      for f in json.loads(out)["files"])


def test_simulate_loads_a_saved_design(capsys, tmp_path):
    path = tmp_path / "lqi.toml"
    code, _, err = run(capsys, "design", "lqi", "inteco-rig", "--at", "10mm", "--Ts", "1ms",
                       "--Q", "25000,0,0.16", "--R", "0.5", "--integral-weight", "1e7",
                       "--save", str(path))
    assert code == 0, err
    code, out, err = run(capsys, "simulate", "--controller", str(path), "--reference",
                         "updown", "--duration", "4s", "--json")
    assert code == 0, err
    data = json.loads(out)
    assert data["status"] == "ok" and data["metrics"]["rms_error"] < 1e-3
