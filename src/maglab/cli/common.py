"""Shared pieces of the CLI: the plant-selection and output options (declared once, used by
every command that takes a plant), plant loading, quantity parsing, JSON output."""

from __future__ import annotations

import contextvars
import json
import math
from typing import Annotated

import numpy as np
import typer

from maglab.errors import ParameterError
from maglab.plants import get_plant
from maglab.units import parse_quantity

__all__ = ["CoilsOption", "JsonOption", "ModelOption", "PlantFileOption", "PlantOption",
           "PresetArgument", "PLANT_OPTIONS", "load_plant", "preset_or_plant", "length",
           "period", "dump_json", "matrix_rows", "complex_pairs"]

# ---------------------------------------------------------------- options shared by commands
#: ``--json``: one JSON object on stdout instead of tables.
JsonOption = Annotated[bool, typer.Option("--json", help="One JSON object on stdout.")]
#: The plant as a positional preset name (``maglab analyze inteco-rig``); omit with --plant-file.
PresetArgument = Annotated[str | None, typer.Argument(
    help="Plant preset (see `maglab plants`); omit with --plant-file.", show_default=False)]
#: The plant as an option, for commands whose positional arguments are files.
PlantOption = Annotated[str | None, typer.Option(
    "--plant", help="Plant preset (see `maglab plants`).")]
#: A preset file (``maglab identify ... --out``) instead of a preset name.
PlantFileOption = Annotated[str | None, typer.Option(
    "--plant-file", help="A preset file (maglab identify --out) instead of a preset.")]
def _one_of(*values: str):
    """A typer callback: the option's value must be one of ``values`` (or not given)."""
    def check(value: str | None) -> str | None:
        if value is not None and value not in values:
            raise typer.BadParameter(f"must be {' or '.join(values)}, got {value!r}")
        return value
    return check


#: Inteco plant options (refused with a clear error by plants without them); their values
#: are those of ``maglab.plants.inteco.IntecoPlant``'s ``model`` and ``coils``.
ModelOption = Annotated[str | None, typer.Option(
    "--model", help="inteco: reduced or full.", callback=_one_of("reduced", "full"))]
CoilsOption = Annotated[str | None, typer.Option(
    "--coils", help="inteco: single or double.", callback=_one_of("single", "double"))]

#: The options every command that takes a plant accepts (checked by tests/test_cli_options.py).
PLANT_OPTIONS = ("--json", "--plant-file", "--model", "--coils")


def preset_or_plant(preset: str | None, plant: str | None) -> str | None:
    """The preset of a command that takes it as its argument, also accepted as ``--plant``
    (as ``simulate`` and ``batch`` take it); both given, they must agree."""
    if preset is not None and plant is not None and preset != plant:
        raise ParameterError(f"the preset is given twice, {preset!r} and --plant {plant!r}; "
                             "give one")
    return preset if preset is not None else plant


def load_plant(preset: str | None, *, model: str | None = None, coils: str | None = None,
               plant_file: str | None = None):
    """Build a preset, or the plant of a preset file (``--plant-file``, written by
    ``maglab identify``), passing the Inteco options only when they were given."""
    options = plant_options(model=model, coils=coils)
    if plant_file is not None:
        from maglab.plants.preset_file import load_plant_file

        return load_plant_file(plant_file, **options)
    if preset is None:
        raise ParameterError("give a plant preset (see `maglab plants`) or --plant-file")
    try:
        return get_plant(preset, **options)
    except TypeError:
        raise ParameterError(
            f"preset {preset!r} takes no --model/--coils options (only the inteco presets do)"
        ) from None


def plant_options(*, model: str | None, coils: str | None) -> dict:
    """The Inteco options that were given (``--model``, ``--coils``)."""
    return {k: v for k, v in (("model", model), ("coils", coils)) if v is not None}


def length(text: str, *, name: str) -> float:
    return parse_quantity(text, "length", name=name)


def period(text: str, *, name: str) -> float:
    value = parse_quantity(text, "time", name=name)
    if not value > 0:
        raise ParameterError(f"{name} must be a positive period, got {text!r}")
    return value


def matrix_rows(M) -> list[list[float]]:
    return np.asarray(M, dtype=float).tolist()


def complex_pairs(values) -> list[list[float]]:
    return [[float(np.real(v)), float(np.imag(v))] for v in values]


def _clean(obj):
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_clean(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    if isinstance(obj, np.generic):
        return _clean(obj.item())
    return obj


def dump_json(obj) -> str:
    """JSON text with non-finite floats as ``null`` (strict JSON).

    A command's object gets ``preset_files``: where each parameter of every preset file the
    command loaded came from (:meth:`maglab.plants.preset_file.PresetFile.provenance_doc`)."""
    from maglab.plants.preset_file import active_preset_files

    loaded = active_preset_files()
    if isinstance(obj, dict) and loaded and "preset_files" not in obj:
        obj = {**obj, "preset_files": [p.provenance_doc() for p in loaded]}
    return json.dumps(_clean(obj), indent=2, allow_nan=False)


# ---------------------------------------------------------------- outputs and resource limits
#: An output option's kind: a file (with the suffixes its format allows; ``None``: any) or a
#: folder of files.
FILE_TOML, FILE_PNG, FILE_HTML, FOLDER = ("file", (".toml",)), ("file", (".png",)), \
    ("file", (".html",)), ("folder", None)

#: Every option that names something a command writes: ``"command path" -> {parameter:
#: kind}``. ``maglab.cli.main`` checks each before the command's work starts
#: (:func:`maglab.outputs.check_output_path` / :func:`~maglab.outputs.check_output_folder`:
#: not a folder / file of the wrong kind, not a FIFO or device, writable, not an input, an
#: existing file only with ``--force``) and gives each of these commands ``--force``.
#: ``tests/test_cli_hostile.py`` checks that no command has an output option missing here.
OUTPUT_OPTIONS: dict[str, dict[str, tuple]] = {
    "simulate": {"out": FOLDER},
    "analyze": {"out": FOLDER},
    "compare": {"out": FOLDER},
    "replay": {"out": FOLDER},
    "design": {"save": FILE_TOML},
    "identify all": {"out": FILE_TOML, "plots": FOLDER},
    "identify sensor": {"plot": FILE_PNG},
    "identify noise": {"plot": FILE_PNG},
    "identify pwm": {"plot": FILE_PNG},
    "identify inductance": {"plot": FILE_PNG},
    "identify current-loop": {"plot": FILE_PNG},
    "identify force": {"plot": FILE_PNG},
    "identify levitation": {"plot": FILE_PNG},
    "identify agh": {"out": FILE_TOML, "plots": FOLDER},
    "identify greybox": {"out": FILE_TOML, "plot": FILE_PNG},
    "export c": {"out": FOLDER},
    "campaign run": {"store": FOLDER},
    "campaign report": {"out": FILE_HTML},
    "rig run": {"out": FOLDER},
    "rig demo": {"out": FOLDER},
    "ui": {"out": FOLDER},
}

#: Commands whose work the resource limits bound (:mod:`maglab.limits`): they take
#: ``--max-memory`` and ``--max-work`` (for that command, over ``MAGLAB_MAX_MEMORY`` /
#: ``MAGLAB_MAX_WORK``).
LIMITED_COMMANDS = ("simulate", "compare", "batch", "design", "zones")


#: ``--force`` of the running command (set by ``maglab.cli.main``'s guard).
FORCE: contextvars.ContextVar[bool] = contextvars.ContextVar("maglab_force", default=False)


def output_force() -> bool:
    """``--force`` of the running command: replace existing output files."""
    return FORCE.get()


def check_output_files(folder, names, *, inputs=()) -> list:
    """``folder/NAME`` for each name, checked before the work (an existing file only with
    ``--force``; :func:`maglab.outputs.check_output_path`)."""
    from pathlib import Path

    from maglab.outputs import check_output_path

    return [check_output_path(Path(folder) / n, inputs=inputs, force=output_force(),
                              what="--out file") for n in names]


def check_report_folder(folder) -> None:
    """A report folder (``compare``/``replay --out``) holds one report: its ``report.html``
    (and the figures beside it) are replaced only with ``--force``."""
    check_output_files(folder, ["report.html"])

#: Options that always name an input file (``rig:`` addresses of the shipped data aside):
#: ``maglab.cli.main`` refuses a missing one, or a folder, before the command's work
#: (:func:`maglab.outputs.check_input_file`), so that e.g. ``identify all --pwm-file`` does
#: not fail after procedures 1-2.
INPUT_FILE_OPTIONS = ("plant_file", "pwm_file", "sensor", "current", "inductance", "steps")
#: ... and per command, where the name means an input file only there.
COMMAND_INPUT_FILES: dict[str, tuple[str, ...]] = {
    "identify pwm": ("file",),
    "identify sensor": ("file", "compare"),
    "identify noise": ("file",),
    "identify current-loop": ("file",),
    "export c": ("controller", "estimator"),
    "campaign plan": ("file",),
    "campaign run": ("file",),
}
