"""The maglab command: JSON contract and one-line errors."""

import json
import subprocess
import sys

import pytest

from maglab.cli import main


def run(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    return code, out, err


def test_plants_lists_every_preset(capsys):
    code, out, _ = run(capsys, "plants", "--json")
    names = {p["name"] for p in json.loads(out)["presets"]}
    assert code == 0 and {"manna", "agh", "inteco", "inteco-table4", "inteco-rig"} <= names


def test_analyze_json_contract(capsys):
    code, out, _ = run(capsys, "analyze", "inteco-rig", "--at", "10mm", "--Ts", "1ms", "--json")
    assert code == 0
    data = json.loads(out)
    for key in ("plant", "operating_point", "A", "B", "C", "D", "poles", "controllable",
                "observable", "stabilizable", "detectable", "transfer_function", "discrete"):
        assert key in data
    op = data["operating_point"]
    assert op["state_names"] == ["z", "v", "I1"] and op["input_names"] == ["U1"]
    assert op["x"][0] == pytest.approx(0.010)
    assert data["A"][1][0] == pytest.approx(1555, rel=1e-3)
    assert data["controllable"] and data["observable"]
    assert set(data["transfer_function"]) == {"num", "den"}
    assert data["discrete"]["Ts"] == pytest.approx(1e-3)
    assert len(data["discrete"]["poles"]) == 3 and len(data["poles"][0]) == 2
    assert data["levitation"]["z_max"] == pytest.approx(22.97e-3, rel=1e-3)


def test_analyze_accepts_si_numbers(capsys):
    code, out, _ = run(capsys, "analyze", "manna", "--at", "0.5", "--json")
    assert code == 0 and json.loads(out)["operating_point"]["x"][1] == 0.5


def test_analyze_tables_and_plots(capsys, tmp_path):
    code, out, _ = run(capsys, "analyze", "agh", "--at", "15mm", "--Ts", "2ms", "--out",
                       str(tmp_path))
    assert code == 0
    assert "operating point" in out and "levitation region" in out
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert pngs == ["agh-eigenvalues-vs-position.png", "agh-levitation-region.png",
                    "agh-pole-map.png"]
    assert all((tmp_path / p).stat().st_size > 10_000 for p in pngs)


@pytest.mark.parametrize(
    "args, fragment",
    [
        (("analyze", "nosuch"), "unknown plant preset 'nosuch'"),
        (("analyze", "inteco", "--at", "30mm"), "feasible z in"),
        (("analyze", "inteco", "--at", "ten"), "--at: cannot read 'ten'"),
        (("analyze", "inteco", "--at", "10kg"), "unit 'kg' is not a length unit"),
        (("analyze", "inteco", "--Ts", "-1ms"), "--Ts must be a positive period"),
        (("analyze", "inteco", "--method", "foh", "--Ts", "1ms"), "--method must be one of"),
        (("analyze", "inteco", "--bogus"), "No such option"),
        (("analyze",), "give a plant preset"),
        (("analyze", "--plant-file", "/nonexistent.toml"), "nonexistent"),
        (("analyze", "agh", "--coils", "double"), "takes no --model/--coils"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(capsys, args, fragment):
    code, out, err = run(capsys, *args)
    assert code == 2
    assert fragment in err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err


@pytest.mark.parametrize("command", [["-m", "maglab"], None])
def test_console_script_exit_code(command):
    from pathlib import Path

    script = Path(sys.executable).parent / "maglab"
    if command is None and not script.exists():
        pytest.skip("console script not installed next to this interpreter")
    argv = [sys.executable, *command] if command else [str(script)]
    proc = subprocess.run([*argv, "analyze", "nosuch"], capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip().startswith("maglab: error: unknown plant preset")


def test_analyze_plant_file_roundtrip(capsys, tmp_path):
    from maglab.plants import get_plant
    from maglab.plants.preset_file import write_preset_file

    path = tmp_path / "rig.toml"
    write_preset_file(path, get_plant("inteco-rig").params, name="my-rig")
    code, out, _ = run(capsys, "analyze", "--plant-file", str(path), "--at", "10mm", "--json")
    assert code == 0
    assert json.loads(out)["A"][1][2] == pytest.approx(-20.63, rel=1e-3)


def test_command_listing_has_whole_summaries():
    """``maglab --help`` lists each command with the first paragraph of its help, its
    docstring's line breaks joined (typer's listing alone cuts them mid-sentence)."""
    import os
    import re

    from maglab.cli.main import app

    wide = {"COLUMNS": "400", "TERM": "dumb", "NO_COLOR": "1"}
    done = subprocess.run([sys.executable, "-m", "maglab", "--help"], capture_output=True,
                          text=True, env={**os.environ, **wide}, timeout=60)
    assert done.returncode == 0
    rows = {m.group(1): m.group(2).strip() for m in
            re.finditer(r"^[│| ]*([a-z]+) {2,}(\S.*?)[│| ]*$", done.stdout, re.M)}
    for info in app.registered_commands:
        first = " ".join(info.callback.__doc__.split("\n\n")[0].split())
        assert rows[info.name or info.callback.__name__] == first


def _commands(group, path=()):
    """(path, click command) of every command below ``group``."""
    for name, cmd in group.commands.items():
        if hasattr(cmd, "commands"):
            yield from _commands(cmd, path + (name,))
        else:
            yield path + (name,), cmd


def test_every_seed_option_refuses_a_negative_seed(capsys):
    """numpy's generators take no negative seed: every ``--seed`` says so in one line, naming
    the option, before anything runs (not numpy's ``expected non-negative integer``)."""
    import typer

    from maglab.cli.main import app

    seeded = [(path, p) for path, cmd in _commands(typer.main.get_command(app))
              for p in cmd.params if p.name == "seed"]
    assert len(seeded) >= 9
    for path, param in seeded:
        assert param.min == 0, path
    code, _, err = run(capsys, "simulate", "--plant", "inteco-rig", "--seed", "-5")
    assert code == 2 and "'--seed'" in err and len(err.strip().splitlines()) == 1
