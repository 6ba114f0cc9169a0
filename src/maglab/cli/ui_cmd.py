"""``maglab ui``: the live scope and tuning page on a simulated rig paced in real time.

Each run the page starts is ``maglab rig run`` against the in-process virtual rig of the
preset (``virtual:PRESET``), in a process of its own; the page (this process) only talks to
its control endpoint. ``maglab rig run --ui`` shows a run on a real or virtual rig the same way.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import typer

from maglab.cli.common import (
    CoilsOption,
    JsonOption,
    ModelOption,
    PlantFileOption,
    load_plant,
    period,
)

__all__ = ["register", "run_ui"]


def register(app: typer.Typer, console) -> None:
    @app.command("ui")
    def ui_command(
        plant: Annotated[str, typer.Option(
            "--plant", help="Preset of the simulated rig the page's runs use.")] = "inteco-rig",
        controller: Annotated[str, typer.Option(
            help="Default controller of a run (a name or a saved design .toml).")] = "lqi",
        estimator: Annotated[str, typer.Option(
            help="Default estimator (a name or a saved .toml).")] = "kf",
        reference: Annotated[str | None, typer.Option(
            help="Default reference (stairs, updown, ..., or a constant such as 10mm; "
                 "default: the plant family's standard test).")] = None,
        duration: Annotated[str, typer.Option(help="Default length of a run, e.g. 60s.")
                            ] = "60s",
        out: Annotated[str, typer.Option(help="Folder of the recorded runs.")] = "out/ui",
        host: Annotated[str, typer.Option(
            help="Address to listen on; beyond loopback an access token is required.")
        ] = "127.0.0.1",
        port: Annotated[int, typer.Option(help="Port (0: any free port).")] = 8765,
        start: Annotated[bool, typer.Option(
            "--start/--no-start", help="Start a run at once.")] = False,
        plant_file: PlantFileOption = None,
        model: ModelOption = None,
        coils: CoilsOption = None,
        as_json: JsonOption = False,
    ) -> None:
        """Serve the live scope and tuning page; prints its URL first (with --json: one JSON
        line with it)."""
        run_ui(plant=plant, controller=controller, estimator=estimator, reference=reference,
               duration=duration, out=out, host=host, port=port, start=start,
               plant_file=plant_file, model=model, coils=coils, as_json=as_json)


def run_ui(*, plant: str, controller: str, estimator: str, reference: str | None,
           duration: str, out: str, host: str, port: int, start: bool,
           plant_file: str | None = None, model: str | None = None,
           coils: str | None = None, as_json: bool = False) -> None:
    import json

    from maglab.errors import ParameterError
    from maglab.ui import RunManager, serve

    # an unknown preset or option is one line and exit 2, before the server starts
    model_plant = load_plant(None if plant_file else plant, plant_file=plant_file, model=model,
                             coils=coils)
    if reference is None:
        from maglab.experiments.designs import default_reference

        reference = default_reference(model_plant)
    seconds = period(duration, name="duration")
    if not 0 <= port < 65536:
        raise ParameterError(f"--port must be 0..65535, got {port}")
    defaults = {"plant": plant, "controller": controller, "estimator": estimator,
                "reference": reference, "duration": seconds}
    defaults.update({k: v for k, v in (("plant_file", plant_file), ("model", model),
                                       ("coils", coils)) if v})
    manager = RunManager(Path(out), defaults=defaults)
    if start:
        manager.start()

    def announce(url: str) -> None:
        print(json.dumps({"url": url, "host": host, "out": str(out)}) if as_json else url,
              flush=True)

    attach = next(iter(manager.runs), None)
    serve(manager, host=host, port=port, launch=True, attach_run=attach, announce=announce)
