"""Scenario files: one closed-loop run described in TOML (``maglab simulate FILE.toml``).

The format is documented in ``docs/scenarios.md``; ``examples/scenarios/`` ships examples.
Tables and keys (every one optional; lengths, times, forces and frequencies take units)::

    [plant]       preset = NAME | file = PRESET.toml, model, coils
    [controller]  name = NAME | file = DESIGN.toml, position (operating point), Ts
    [estimator]   name = NAME | file = ESTIMATOR.toml   ("none": no estimator)
    [reference]   name = NAME | file = CSV/MAT | kind = step|sine|square|staircase|constant
                  with that kind's parameters
    [run]         duration, start = setpoint|liftoff, x0, seed, engine
    [noise]       sensors = true|false
    [[disturbance]] kind = force|input, input, shape = step|pulse|sine|constant, amplitude,
                  start, length, frequency
    [outputs]     directory, files = ["npz", "csv", "mat", "png", "json"]

Relative paths (plant, design, reference files) are read from the scenario file's folder; the
output directory is relative to the current directory. An unknown table or key is an error that
names it, the closest allowed one and every allowed one; so is a value of the wrong kind.
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from maglab.errors import DataFormatError, ParameterError, QuantityError
from maglab.experiments import file_checks as C

__all__ = ["OUTPUT_FILES", "Pulse", "ScenarioFile", "load_scenario_file", "START_MODES"]

#: The files a run can write (``[outputs] files``).
OUTPUT_FILES = ("npz", "csv", "mat", "png", "json")
#: How a run starts (``[run] start``, ``Scenario.start``).
START_MODES = ("setpoint", "liftoff")

_TABLES = ("plant", "controller", "estimator", "reference", "run", "noise", "disturbance",
           "outputs")
_REFERENCE_KINDS = {
    "step": {"initial": "length", "final": "length", "at": "time", "duration": "time"},
    "sine": {"offset": "length", "amplitude": "length", "frequency": "frequency",
             "duration": "time"},
    "square": {"offset": "length", "amplitude": "length", "frequency": "frequency",
               "duration": "time"},
    "staircase": {"levels": "lengths", "dwell": "time", "duration": "time"},
    "constant": {"value": "length", "duration": "time"},
}
_REQUIRED = {"step": ("initial", "final"), "sine": ("offset", "amplitude", "frequency"),
             "square": ("offset", "amplitude", "frequency"), "staircase": ("levels", "dwell"),
             "constant": ("value",)}
_SHAPES = ("step", "pulse", "sine", "constant")


@dataclass(frozen=True)
class Pulse:
    """``amplitude`` for ``start <= t < start + length``, else 0 (a disturbance signal)."""

    amplitude: float
    start: float
    length: float

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        return np.where((t >= self.start) & (t < self.start + self.length), self.amplitude, 0.0)


@dataclass(frozen=True)
class _Delayed:
    """``signal(t - start)`` from ``start`` on, 0 before (a sine disturbance)."""

    signal: object
    start: float

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        return np.where(t >= self.start, self.signal(np.maximum(t - self.start, 0.0)), 0.0)


@dataclass(frozen=True)
class ScenarioFile:
    """A scenario file read: the run (:class:`~maglab.experiments.runner.Scenario`) and what
    to write (``directory`` or None, the file kinds of :data:`OUTPUT_FILES`)."""

    path: Path
    scenario: object
    directory: str | None = None
    files: tuple[str, ...] = field(default=("npz", "csv", "mat", "png"))


def _path(base: Path, value, where: str) -> str:
    return str((base / C.text(value, where)).resolve())


def _one_of(doc: dict, keys: tuple[str, ...], where: str) -> str | None:
    given = [k for k in keys if k in doc]
    if len(given) > 1:
        raise ParameterError(f"{where}: give one of {' or '.join(keys)}, not "
                             f"{' and '.join(given)}")
    return given[0] if given else None


def _plant(doc: dict, base: Path) -> dict:
    C.check_keys(doc, ("preset", "file", "model", "coils"), "plant")
    out: dict = {}
    which = _one_of(doc, ("preset", "file"), "plant")
    if which == "preset":
        out["plant"] = C.text(doc["preset"], "plant.preset")
    elif which == "file":
        out["plant_file"] = _path(base, doc["file"], "plant.file")
    for key in ("model", "coils"):
        if key in doc:
            out[key] = C.text(doc[key], f"plant.{key}")
    return out


def _design(doc: dict, base: Path, table: str) -> dict:
    extra = ("position", "Ts") if table == "controller" else ()
    C.check_keys(doc, ("name", "file", *extra), table)
    out: dict = {}
    which = _one_of(doc, ("name", "file"), table)
    if which == "name":
        out[table] = C.text(doc["name"], f"{table}.name")
    elif which == "file":
        out[table] = _path(base, doc["file"], f"{table}.file")
        if not out[table].endswith(".toml"):
            raise ParameterError(f"{table}.file: a saved design is a .toml file "
                                 f"(maglab design --save), got {doc['file']!r}")
    if "position" in doc:
        out["position"] = C.quantity(doc["position"], "length", "controller.position",
                                     positive=True)
    if "Ts" in doc:
        out["Ts"] = C.quantity(doc["Ts"], "time", "controller.Ts", positive=True)
    return out


def _reference(doc: dict, base: Path) -> dict:
    from maglab.sim import reference_by_name
    from maglab.sim.references import Constant, Sine, Square, Staircase, Step

    which = _one_of(doc, ("name", "file", "kind"), "reference")
    if which in ("name", "file"):
        C.check_keys(doc, (which,), "reference")
        text = (C.text(doc["name"], "reference.name") if which == "name"
                else "file:" + _path(base, doc["file"], "reference.file"))
        reference_by_name(text)  # checked now: a typo costs nothing
        return {"reference": text}
    if which is None:
        C.check_keys(doc, ("name", "file", "kind"), "reference")
        return {}
    kind = C.name_in(doc["kind"], tuple(_REFERENCE_KINDS), "reference.kind")
    spec = _REFERENCE_KINDS[kind]
    C.check_keys(doc, ("kind", *spec), f"reference ({kind})", required=_REQUIRED[kind])
    v: dict = {}
    for key, unit in spec.items():
        if key not in doc:
            continue
        where = f"reference.{key}"
        if unit == "lengths":
            v[key] = tuple(C.quantity(x, "length", f"{where}[{i}]")
                           for i, x in enumerate(C.listing(doc[key], where)))
        else:
            v[key] = C.quantity(doc[key], unit, where,
                                positive=unit in ("time", "frequency") and key != "at")
    duration = {"duration": v["duration"]} if "duration" in v else {}
    if kind == "step":
        ref = Step(initial=v["initial"], final=v["final"], t_step=v.get("at", 1.0), **duration)
    elif kind == "sine":
        ref = Sine(offset=v["offset"], amplitude=v["amplitude"],
                   omega=2 * np.pi * v["frequency"], **duration)
    elif kind == "square":
        ref = Square(offset=v["offset"], amplitude=v["amplitude"], frequency=v["frequency"],
                     **duration)
    elif kind == "staircase":
        ref = Staircase(levels=v["levels"], dwell=v["dwell"], end=v.get("duration"))
    else:
        ref = Constant(v["value"], **duration)
    return {"reference": kind, "reference_spec": ref}


def _run(doc: dict) -> dict:
    from maglab.experiments.runner import ENGINES

    C.check_keys(doc, ("duration", "start", "x0", "seed", "engine"), "run")
    out: dict = {}
    if "duration" in doc:
        out["duration"] = C.quantity(doc["duration"], "time", "run.duration", positive=True)
    if "start" in doc:
        out["start"] = C.name_in(doc["start"], START_MODES, "run.start")
    if "x0" in doc:
        out["x0_position"] = C.quantity(doc["x0"], "length", "run.x0")
    if "seed" in doc:
        out["seed"] = C.integer(doc["seed"], "run.seed", minimum=0)
    if "engine" in doc:
        out["engine"] = C.name_in(doc["engine"], ENGINES, "run.engine")
    return out


def _disturbance(doc: dict, i: int):
    from maglab.sim import Disturbance
    from maglab.sim.references import Constant, Sine, Step

    where = f"disturbance[{i}]"
    C.table(doc, where)
    C.check_keys(doc, ("kind", "input", "shape", "amplitude", "start", "length", "frequency"),
                 where, required=("kind", "shape", "amplitude"))
    kind = C.name_in(doc["kind"], ("force", "input"), f"{where}.kind")
    shape = C.name_in(doc["shape"], _SHAPES, f"{where}.shape")
    needs = {"pulse": ("length",), "sine": ("frequency",)}.get(shape, ())
    for key in needs:
        if key not in doc:
            raise ParameterError(f"{where}: a {shape} needs {key!r}")
    for key in ("length", "frequency"):
        if key in doc and key not in needs:
            raise ParameterError(f"{where}.{key}: a {shape} has no {key}")
    if "input" in doc and kind != "input":
        raise ParameterError(f"{where}.input: only an input disturbance names an input")
    amplitude = (C.quantity(doc["amplitude"], "force", f"{where}.amplitude") if kind == "force"
                 else C.number(doc["amplitude"], f"{where}.amplitude"))
    start = C.quantity(doc.get("start", 0.0), "time", f"{where}.start", minimum=0.0)
    if shape == "step":
        signal = Step(initial=0.0, final=amplitude, t_step=start)
    elif shape == "pulse":
        signal = Pulse(amplitude, start, C.quantity(doc["length"], "time", f"{where}.length",
                                                   positive=True))
    elif shape == "sine":
        f = C.quantity(doc["frequency"], "frequency", f"{where}.frequency", positive=True)
        signal = _Delayed(Sine(offset=0.0, amplitude=amplitude, omega=2 * np.pi * f), start)
    else:
        signal = Constant(amplitude)
    index = C.integer(doc.get("input", 0), f"{where}.input", minimum=0)
    return Disturbance(kind=kind, signal=signal, index=index)


def _outputs(doc: dict) -> dict:
    C.check_keys(doc, ("directory", "files"), "outputs")
    out: dict = {}
    if "directory" in doc:
        out["directory"] = C.text(doc["directory"], "outputs.directory")
    if "files" in doc:
        files = C.listing(doc["files"], "outputs.files")
        out["files"] = tuple(C.name_in(f, OUTPUT_FILES, f"outputs.files[{i}]")
                             for i, f in enumerate(files))
    return out


def load_scenario_file(path) -> ScenarioFile:
    """Read and check the scenario file ``path`` (the format of the module docstring).

    Raises :class:`~maglab.errors.DataFormatError` for a missing file or bad TOML and
    :class:`~maglab.errors.ParameterError` naming the table and key of any bad entry."""
    from maglab.experiments.runner import Scenario

    path = Path(path)
    if not path.is_file():
        from maglab.plants.registry import preset_names

        hint = (f"; to run the preset {path.name!r}, give --plant {path.name}"
                if str(path) in preset_names() else "")
        raise DataFormatError(f"{path}: no such scenario file{hint}")
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise DataFormatError(f"{path}: not valid TOML ({exc})") from None
    base = path.parent
    try:
        C.check_keys(doc, _TABLES, "")
        for table in _TABLES:
            if table in doc and table != "disturbance":
                C.table(doc[table], table)
        values: dict = {}
        values.update(_plant(doc.get("plant", {}), base))
        values.update(_design(doc.get("controller", {}), base, "controller"))
        values.update(_design(doc.get("estimator", {}), base, "estimator"))
        values.update(_reference(doc.get("reference", {}), base))
        values.update(_run(doc.get("run", {})))
        noise = doc.get("noise", {})
        C.check_keys(noise, ("sensors",), "noise")
        if "sensors" in noise:
            values["noise"] = C.boolean(noise["sensors"], "noise.sensors")
        disturbances = doc.get("disturbance", [])
        if isinstance(disturbances, dict):  # a single [disturbance] table
            disturbances = [disturbances]
        values["disturbances"] = tuple(
            _disturbance(d, i) for i, d in enumerate(C.listing(disturbances, "disturbance",
                                                               empty=True)))
        outputs = _outputs(doc.get("outputs", {}))
    except (ParameterError, QuantityError) as exc:
        raise ParameterError(f"{path}: {exc}") from None
    return ScenarioFile(path=path, scenario=Scenario(**values), **outputs)
