"""Shared options (issue 11): every command that takes a plant accepts ``--json``, the plant
selection ``PRESET | --plant-file F``, ``--model`` and ``--coils``, declared once in
``maglab.cli.common``; and ``maglab simulate --engine`` runs either engine."""

import json

import numpy as np
import pytest
import typer

from maglab.cli import main
from maglab.cli.common import PLANT_OPTIONS
from maglab.cli.main import app

#: Every command that takes a plant (a preset argument, --plant/--plants or --plant-file).
PLANT_COMMANDS = ("analyze", "design", "simulate", "batch", "compare", "replay", "zones",
                  "identify greybox", "identify validate", "rig run", "rig virtual", "rig demo",
                  "ui")


def _commands():
    """``{"name": click command}`` of every command and sub-command."""
    root = typer.main.get_command(app)
    out = {}
    for name, cmd in root.commands.items():
        out[name] = cmd
        for sub, subcmd in getattr(cmd, "commands", {}).items():
            out[f"{name} {sub}"] = subcmd
    return out


def _flags(cmd) -> set[str]:
    return {o for p in cmd.params for o in (*p.opts, *p.secondary_opts)}


def _takes_a_plant(cmd) -> bool:
    flags = _flags(cmd)
    positional = {p.name for p in cmd.params if not p.opts[0].startswith("-")}
    return bool(flags & {"--plant", "--plants", "--plant-file"} or positional & {"preset"})


#: Commands that take a plant but not yet every shared option (the live page's runs).
NOT_YET_SHARED = ()


def test_the_list_of_plant_commands_is_complete():
    found = {name for name, cmd in _commands().items() if _takes_a_plant(cmd)}
    assert found == set(PLANT_COMMANDS) | set(NOT_YET_SHARED)


@pytest.mark.parametrize("name", PLANT_COMMANDS)
def test_every_plant_command_takes_the_shared_options(name):
    cmd = _commands()[name]
    missing = [o for o in PLANT_OPTIONS if o not in _flags(cmd)]
    assert not missing, f"maglab {name} lacks {missing}"
    helps = {o: p.help for p in cmd.params for o in p.opts}
    # declared once: the same help text everywhere
    from maglab.cli import common

    assert helps["--plant-file"] == common.PlantFileOption.__metadata__[0].help
    assert helps["--model"] == common.ModelOption.__metadata__[0].help


def _preset_file(tmp_path):
    from maglab.plants import get_plant
    from maglab.plants.preset_file import write_preset_file

    return write_preset_file(tmp_path / "my-rig.toml", get_plant("inteco-rig"), name="my-rig")


def _json(capsys, *args):
    code = main(list(args))
    out, err = capsys.readouterr()
    assert code == 0, err
    return json.loads(out)


def test_design_takes_a_plant_file(capsys, tmp_path):
    """Issue 14's first finding: `maglab design lqi --plant-file my-rig.toml`."""
    f = _preset_file(tmp_path)
    by_file = _json(capsys, "design", "lqi", "--plant-file", str(f), "--json")
    by_name = _json(capsys, "design", "lqi", "inteco-rig", "--json")
    assert by_file["plant"] == "my-rig" and by_file["K"] == by_name["K"]


def test_model_and_coils_reach_the_plant(capsys):
    full = _json(capsys, "design", "lqr", "inteco-rig", "--model", "full", "--json")
    reduced = _json(capsys, "design", "lqr", "inteco-rig", "--json")
    assert full["model"]["A"] != reduced["model"]["A"]  # eq. (10) versus eq. (14)
    double = _json(capsys, "analyze", "inteco-rig", "--coils", "double", "--json")
    assert len(double["A"]) == 4  # the lower coil's current is a state
    batch = _json(capsys, "batch", "--controller", "lqr-tracking", "--runs", "2", "--duration",
                  "0.2s", "--coils", "single", "--json")
    assert sum(batch["status_counts"].values()) == 2


def test_inteco_options_on_another_plant_are_one_line_errors(capsys):
    code = main(["design", "lqr", "agh", "--coils", "double"])
    _, err = capsys.readouterr()
    assert code == 2 and "--model/--coils" in err and err.count("\n") == 1


@pytest.mark.parametrize("controller", ["lqr-tracking", "pid-antiwindup"])
def test_simulate_engines_agree(capsys, controller):
    """One design on both engines from the command line: the same run to round-off."""
    args = ("simulate", "--controller", controller, "--reference", "stairs", "--duration",
            "0.5s", "--seed", "2", "--json")
    py = _json(capsys, *args, "--engine", "python")
    cc = _json(capsys, *args, "--engine", "compiled")
    auto = _json(capsys, *args)
    assert py["engine"] != cc["engine"] and auto["engine"] == cc["engine"]
    assert py["status"] == cc["status"] == "ok"
    for key in ("rms_error", "iae", "control_rms", "max_abs_error"):
        np.testing.assert_allclose(py["metrics"][key], cc["metrics"][key], rtol=1e-9,
                                   atol=1e-15, err_msg=key)


def test_compiled_engine_on_a_loop_that_cannot_compile(capsys):
    code = main(["simulate", "--controller", "mpc", "--engine", "compiled", "--duration",
                 "0.1s"])
    _, err = capsys.readouterr()
    assert code == 2 and "compiled" in err and err.count("\n") == 1


def test_bad_engine_is_one_line(capsys):
    code = main(["simulate", "--engine", "warp"])
    _, err = capsys.readouterr()
    assert code == 2 and "--engine must be one of auto, python, compiled" in err


def test_rig_commands_carry_model_and_coils_to_the_plant_and_the_virtual_rig(capsys):
    """`rig run|demo|virtual --model/--coils` mean what they mean for `simulate`: the plant of
    the designs and, for a virtual rig, the plant it integrates."""
    from maglab.rig.io import open_rig

    rig = open_rig("virtual:inteco-rig", plant_options={"coils": "double"})
    info = rig.open(1.0)
    assert [s.name for s in info.commands] == ["U1", "U2"]  # the lower coil is driven too
    rig.close()
    # the designs see the same plant: lqi's standard weights do not fit the 4 states
    code = main(["rig", "run", "--rig", "virtual:inteco-rig", "--coils", "double",
                 "--duration", "0.1s"])
    _, err = capsys.readouterr()
    assert code == 2 and "(z, v, I1, I2)" in err and err.count("\n") == 1
    for cmd in (["rig", "demo", "agh"], ["rig", "virtual", "agh", "--pty"]):
        code = main([*cmd, "--model", "full"])
        _, err = capsys.readouterr()
        assert code == 2 and "--model/--coils" in err and err.count("\n") == 1, cmd


def test_the_page_passes_the_plant_options_to_its_runs(tmp_path, capsys):
    """`maglab ui --model full --coils single`: every run the page starts is `maglab rig run`
    with the same options; an option the plant lacks is one line and exit 2, before serving."""
    from maglab.ui import RunManager

    manager = RunManager(tmp_path, defaults={"plant": "inteco-rig", "model": "full",
                                             "coils": "single"})
    cmd = manager.command(manager.defaults, tmp_path / "run-1", "127.0.0.1:1")
    assert cmd[cmd.index("--model") + 1] == "full" and cmd[cmd.index("--coils") + 1] == "single"
    assert "--model" not in RunManager(tmp_path).command(RunManager(tmp_path).defaults,
                                                         tmp_path / "r", "127.0.0.1:1")
    assert main(["ui", "--plant", "agh", "--coils", "double", "--port", "0"]) == 2
    _, err = capsys.readouterr()
    assert "--model/--coils" in err and err.count("\n") == 1


@pytest.mark.parametrize("preset", ["magnetoshield", "manna"])
def test_rig_run_takes_the_family_reference_by_default(capsys, tmp_path, preset):
    """`rig run` with no --reference runs the plant family's standard test, as `simulate`
    (it ran the Inteco `stairs` at 10 mm, outside the MagnetoShield's travel, and had the
    ideal-sensor Manna ball tripped `sensor-stuck` in the hand before release)."""
    from maglab.experiments.designs import default_reference
    from maglab.plants import get_plant

    code = main(["rig", "run", "--rig", f"virtual:{preset}", "--plant", preset,
                 "--duration", "0.4s", "--out", str(tmp_path / "run"), "--json"])
    out, err = capsys.readouterr()
    data = json.loads(out)
    sidecar = json.loads((tmp_path / "run" / "lqi-kf.json").read_text())
    assert sidecar["design"]["reference"] == default_reference(get_plant(preset))
    assert code == 0 and data["status"] == "ok", (data["trip"], err)


@pytest.mark.parametrize("command", PLANT_COMMANDS)
def test_a_bad_model_or_coils_value_names_the_option(capsys, command):
    """`--model xyz` / `--coils 3`: one line naming the option and its values, before
    anything runs (it was `IntecoPlant.model must be ...`, or nothing until a plant was made)."""
    for option, bad, values in (("--model", "xyz", "reduced or full"),
                                ("--coils", "3", "single or double")):
        code = main([*command.split(), option, bad])
        err = capsys.readouterr().err.strip()
        assert code == 2 and len(err.splitlines()) == 1, (command, err)
        assert f"'{option}'" in err and values in err, (command, err)


def test_design_and_analyze_take_the_preset_as_plant_too(capsys):
    """``design``, ``analyze`` and ``zones`` take their preset as an argument, and also as
    ``--plant`` (as ``simulate`` and ``batch`` do): the same result; two different ones are
    refused in one line."""
    outputs = []
    for args in (["design", "lqi", "agh", "--json"], ["design", "lqi", "--plant", "agh", "--json"],
                 ["analyze", "magnetoshield", "--at", "14mm", "--json"],
                 ["analyze", "--plant", "magnetoshield", "--at", "14mm", "--json"]):
        assert main(args) == 0
        outputs.append(json.loads(capsys.readouterr().out))
    assert outputs[0] == outputs[1] and outputs[2] == outputs[3]
    assert main(["zones", "magnetoshield", "--plant", "agh"]) == 2  # zones takes it too
    assert "given twice, 'magnetoshield' and --plant 'agh'" in capsys.readouterr().err
    assert main(["design", "lqi", "agh", "--plant", "manna"]) == 2
    err = capsys.readouterr().err
    assert "given twice, 'agh' and --plant 'manna'" in err and len(err.strip().splitlines()) == 1
