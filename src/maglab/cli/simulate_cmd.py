"""``maglab simulate``: one closed-loop run of a scenario."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Annotated

import typer

from maglab.cli.common import (
    CoilsOption,
    JsonOption,
    ModelOption,
    PlantFileOption,
    PlantOption,
    dump_json,
    length,
    period,
)
from maglab.cli.tables import TextTable, print_table
from maglab.errors import ParameterError
from maglab.units import parse_quantity

__all__ = ["register", "format_metrics_row"]

_ON_OFF = {"on": True, "off": False, "true": True, "false": False, "1": True, "0": False}


def on_off(text: str | None, *, name: str) -> bool | None:
    if text is None:
        return None
    try:
        return _ON_OFF[text.lower()]
    except KeyError:
        raise ParameterError(f"{name} must be on or off, got {text!r}") from None


def format_metrics_row(m: dict) -> list[str]:
    """Table cells: RMS error [mm], IAE [mm s], overshoot [%], settling [s], ss error [mm],
    control RMS, total variation, saturation [%]."""
    def f(v, scale=1.0, fmt="{:.3g}"):
        return "-" if v is None or v != v else fmt.format(v * scale)

    return [f(m.get("rms_error"), 1e3, "{:.3f}"), f(m.get("iae"), 1e3), f(m.get("overshoot"),
            100.0, "{:.1f}"), f(m.get("settling_time"), 1.0, "{:.2f}"),
            f(m.get("steady_state_error"), 1e3, "{:.3f}"), f(m.get("control_rms")),
            f(m.get("control_total_variation")), f(m.get("saturation_fraction"), 100.0,
                                                    "{:.1f}")]


#: The metric columns' full names (the cells of :func:`format_metrics_row`).
METRIC_HEADERS = ["RMS error [mm]", "IAE [mm s]", "overshoot [%]", "settling time [s]",
                  "steady-state error [mm]", "control RMS", "control total variation",
                  "saturation [%]"]


def register(app: typer.Typer, console) -> None:
    @app.command("simulate")
    def simulate_command(
        scenario: Annotated[str | None, typer.Argument(
            help="Scenario TOML file (docs/scenarios.md, examples/scenarios/); options "
                 "override it.")] = None,
        plant: PlantOption = None,
        plant_file: PlantFileOption = None,
        at: Annotated[str | None, typer.Option("--at", help="Design point, e.g. 10mm.")] = None,
        x0: Annotated[str | None, typer.Option("--x0", help="Initial position.")] = None,
        controller: Annotated[str | None, typer.Option(help="Controller name or .toml.")] = None,
        estimator: Annotated[str | None, typer.Option(help="Estimator name or .toml.")] = None,
        reference: Annotated[str | None, typer.Option(help="Reference name or file:PATH.")
                             ] = None,
        duration: Annotated[str | None, typer.Option(help="Run length, e.g. 15s.")] = None,
        start: Annotated[str | None, typer.Option(
            help="setpoint (at rest at the set point) or liftoff (on the platform, as the "
                 "rig's runs start; --x0 is the platform height).")] = None,
        noise: Annotated[str | None, typer.Option(help="Sensor noise: on or off.")] = None,
        seed: Annotated[int | None, typer.Option(min=0, help="Random seed.")] = None,
        Ts: Annotated[str | None, typer.Option("--Ts", help="Sampling period.")] = None,
        model: ModelOption = None,
        coils: CoilsOption = None,
        engine: Annotated[str, typer.Option(
            help="Simulator engine: auto (compiled when the loop has linear forms), python, "
                 "compiled, or specialised (the compiled loop compiled for this loop's sizes "
                 "and options: ~20% faster a run; a new loop's first run compiles it, ~10 s)."
        )] = "auto",
        limits: Annotated[str | None, typer.Option(
            help="Verdict limits, e.g. final_error=1%,tracking_error=3%,oscillation=5%,"
                 "saturation=25%,settle=1s (lengths as shares of the travel).")] = None,
        as_json: JsonOption = False,
        out: Annotated[str | None, typer.Option(help="Directory for files.")] = None,
    ) -> None:
        """Simulate one closed loop (sensors, estimator, controller, actuator, plant)."""
        from maglab.experiments.runner import Scenario, engine_option, run, with_family_defaults
        from maglab.experiments.scenario_file import OUTPUT_FILES, load_scenario_file
        from maglab.sim.verdict import parse_limits

        engine_option(engine)  # a bad --engine fails before any work
        verdict_limits = parse_limits(limits)
        spec = load_scenario_file(scenario) if scenario else None
        base = spec.scenario if spec else Scenario()
        sc = base.with_options(
            plant=plant, plant_file=plant_file, start=start,
            position=length(at, name="--at") if at else None,
            x0_position=length(x0, name="--x0") if x0 else None,
            controller=controller, estimator=estimator, reference=reference,
            duration=parse_quantity(duration, "time", name="--duration") if duration else None,
            noise=on_off(noise, name="--noise"), seed=seed,
            Ts=period(Ts, name="--Ts") if Ts else None, model=model, coils=coils,
            engine=engine if engine != "auto" else None,
        )
        if plant is not None and plant_file is None:  # --plant overrides the file's plant
            sc = dataclasses.replace(sc, plant_file=None)
        if spec is None and (reference is None or estimator is None):
            sc = with_family_defaults(sc, reference=reference is None,
                                      estimator=estimator is None)
        directory = out if out is not None else (spec.directory if spec else None)
        kinds = spec.files if spec else OUTPUT_FILES[:4]
        # every file checked before the run
        targets = _outputs(sc, Path(directory), kinds) if directory is not None else {}
        result = run(sc, limits=verdict_limits)
        tr = result.trajectory
        files: list[str] = []
        for kind in ("npz", "csv", "mat"):
            if kind in targets:
                files.append(str(tr.save(targets[kind])))
        if "png" in targets:
            files += _plots(result, targets["png"])
        payload = {"plant": result.plant, "controller": sc.controller,
                   "estimator": sc.estimator, "reference": sc.reference, "status": tr.status,
                   "metrics": tr.metrics(), "events": [e.as_dict() for e in tr.events],
                   "engine": tr.info["engine"], "wall_time": tr.info["wall_time"],
                   "verdict": tr.info.get("verdict"),
                   "controller_diagnostics": tr.info.get("controller_diagnostics"),
                   "start": sc.start, "warnings": list(tr.info.get("warnings", ())),
                   "files": files}
        for w in payload["warnings"]:  # e.g. a set point the position sensor cannot see
            print(f"maglab: warning: {w}", file=sys.stderr)
        if "json" in targets:
            from maglab.outputs import write_text

            files.append(str(targets["json"]))
            write_text(targets["json"], dump_json(payload) + "\n")
        if as_json:
            print(dump_json(payload))
            return
        t = TextTable(f"{result.plant}: {sc.controller} + {sc.estimator} on {sc.reference} "
                      f"({tr.time[-1] + tr.Ts:.3g} s)")
        t.add_column("status", key=True)
        for h in METRIC_HEADERS:
            t.add_column(h, align="right")
        t.add_row(tr.status, *format_metrics_row(payload["metrics"]))
        print_table(console, t)
        if tr.info.get("verdict") is not None:
            from maglab.sim.verdict import describe

            console.print(f"verdict {describe(tr.info['verdict'])}")
        for e in tr.events[:10]:
            console.print(f"  t = {e.t:.3f} s  {e.kind}")
        for f in files:
            console.print(f"wrote {f}")


def _outputs(sc, outdir: Path, kinds) -> dict[str, Path]:
    """The files of ``--out`` (or the scenario file's ``[outputs]``), by kind:
    ``PLANT-CONTROLLER-ESTIMATOR-REFERENCE-sSEED`` with ``.npz``, ``.csv``, ``.mat``, ``.png``,
    ``.json`` as ``kinds`` asks (the seed in the name: runs with other seeds do not replace
    each other), each checked before the run (an existing one only with ``--force``)."""
    from maglab.cli.common import output_force
    from maglab.experiments.runner import build_plant
    from maglab.outputs import check_output_path

    ref = Path(sc.reference[5:]).stem if sc.reference.startswith("file:") else sc.reference
    stem = (f"{build_plant(sc).name}-{Path(sc.controller).stem}-{Path(sc.estimator).stem}-"
            f"{ref}-s{sc.seed}")
    inputs = [p for p in (sc.plant_file, sc.controller, sc.estimator,
                          sc.reference[5:] if sc.reference.startswith("file:") else None) if p]
    return {kind: check_output_path(outdir / f"{stem}.{kind}", inputs=inputs,
                                    force=output_force(), what="--out file")
            for kind in kinds}


def _plots(result, target: Path) -> list[str]:
    from maglab.experiments.plots import plot_time_responses
    from maglab.outputs import save_figure

    return [str(save_figure(plot_time_responses([result]), target))]
