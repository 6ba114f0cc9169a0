"""``maglab zones``: the stabilization zones of the standard designs (seed 000 Table 6.1)."""

from __future__ import annotations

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
    load_plant,
    period,
    preset_or_plant,
)
from maglab.cli.tables import TextTable, print_table
from maglab.errors import ParameterError

__all__ = ["register", "run_zones"]


def register(app: typer.Typer, console) -> None:
    @app.command("zones")
    def zones_command(
        preset: Annotated[str | None, typer.Argument(
            help="Plant preset (default agh, the rig of Table 6.1); omit with --plant-file.")
        ] = None,
        plant: PlantOption = None,
        controllers: Annotated[str | None, typer.Option(
            help="Comma-separated design names; default pid,compensator,rst on agh, the "
                 "rig's designs on inteco.")] = None,
        at: Annotated[str | None, typer.Option(
            "--at", help="Operating point, e.g. 15mm (default the rig's).")] = None,
        estimator: Annotated[str | None, typer.Option(
            help="Estimator for every design (default the rig's pairing).")] = None,
        sensors: Annotated[str, typer.Option(
            help="ideal, clean (sensor chain, no noise) or noisy.")] = "noisy",
        mode: Annotated[str, typer.Option(
            help="initial (offset start) or setpoint (set-point step).")] = "initial",
        duration: Annotated[str, typer.Option(help="Length of each trial, e.g. 2s.")] = "2s",
        tolerance: Annotated[str, typer.Option(
            help="Final error that counts as stabilized, e.g. 0.1mm.")] = "0.1mm",
        window: Annotated[str | None, typer.Option(
            help="Final window the error is averaged over, e.g. 0.2s; 'last' for the last "
                 "sample.")] = "0.2s",
        scan_step: Annotated[str, typer.Option(
            "--scan-step", help="Step of the scan outwards from the operating point.")] = "1mm",
        resolution: Annotated[str, typer.Option(help="Resolution of the zone's edge.")
                              ] = "0.1mm",
        seed: Annotated[int, typer.Option(min=0, help="Noise seed of every trial.")] = 0,
        Ts: Annotated[str | None, typer.Option("--Ts", help="Sampling period.")] = None,
        as_json: JsonOption = False,
        model: ModelOption = None,
        coils: CoilsOption = None,
        plant_file: PlantFileOption = None,
    ) -> None:
        """Largest offset from the operating point each design survives, by bisection
        (seed 000 Table 6.1: PID +-1.5 mm, compensator with integration +-3.5 mm, RST +-5 mm
        measured on the thesis's rig)."""
        run_zones(preset_or_plant(preset, plant), controllers=controllers, at=at,
                  estimator=estimator, sensors=sensors, mode=mode, duration=duration,
                  tolerance=tolerance, window=window, scan_step=scan_step,
                  resolution=resolution, seed=seed, Ts=Ts, as_json=as_json, model=model,
                  coils=coils, plant_file=plant_file, console=console)


def _recovers(row) -> str:
    cells = [f"-{d * 1e3:.3g}" for d in row["up_recovers"]]
    cells += [f"+{d * 1e3:.3g}" for d in row["down_recovers"]]
    if len(cells) > 4:
        cells = cells[:4] + ["..."]
    return " ".join(cells) or "-"


def _check_limits(plant, names, *, duration: float, Ts: float | None, scan_step: float,
                  resolution: float) -> None:
    """The study's size before it starts (:mod:`maglab.limits`): one trial's memory, and the
    work of every trial -- per design and direction, the scan over the travel and the
    bisection of its last step."""
    import math

    from maglab.experiments.designs import recipe_for
    from maglab.limits import check_request, simulation_estimate

    if not (scan_step > 0 and resolution > 0):
        return  # zone_study names these
    Ts = Ts or recipe_for(plant).Ts
    lo, hi = plant.position_bounds
    n, m, p = len(plant.states), len(plant.inputs), len(plant.outputs)
    memory, work = simulation_estimate(duration=duration, Ts=Ts, signals=4 + 2 * n + p + 2 * m)
    steps = (hi - lo) / scan_step
    bisections = math.log2(max(2.0, scan_step / resolution))
    trials = 2 * (steps + bisections + 1) * max(1, len(names or ()) or 3)
    check_request(f"zones: about {trials:.3g} trials of {duration:g} s at Ts = {Ts:g} s",
                  memory=memory, work=trials * work,
                  hint="a shorter --duration or a coarser --scan-step / --resolution")


def run_zones(preset: str | None, *, controllers: str | None, at: str | None,
              estimator: str | None, sensors: str, mode: str, duration: str, tolerance: str,
              window: str | None, scan_step: str, resolution: str, seed: int, Ts: str | None,
              as_json: bool,
              model: str | None, coils: str | None, plant_file: str | None, console) -> None:
    from maglab.experiments.zones import zone_study
    from maglab.units import parse_quantity

    if preset is None and plant_file is None:
        preset = "agh"
    plant = load_plant(preset, model=model, coils=coils, plant_file=plant_file)
    names = None
    if controllers is not None:
        names = [n.strip() for n in controllers.split(",") if n.strip()]
        if not names:
            raise ParameterError(f"--controllers must name at least one design, got "
                                 f"{controllers!r}")
    settle = None if window is not None and window.strip().lower() == "last" else (
        period(window, name="--window") if window is not None else None)
    _check_limits(plant, names, duration=period(duration, name="--duration"),
                  Ts=period(Ts, name="--Ts") if Ts else None,
                  scan_step=parse_quantity(scan_step, "length", name="--scan-step"),
                  resolution=parse_quantity(resolution, "length", name="--resolution"))
    rows = zone_study(
        plant, names, position=length(at, name="--at") if at else None,
        duration=period(duration, name="--duration"), estimator=estimator, sensors=sensors,
        mode=mode, tolerance=parse_quantity(tolerance, "length", name="--tolerance"),
        settle_window=settle,
        scan_step=parse_quantity(scan_step, "length", name="--scan-step"),
        resolution=parse_quantity(resolution, "length", name="--resolution"),
        rng_seed=seed, Ts=period(Ts, name="--Ts") if Ts else None,
    )
    if as_json:
        print(dump_json({"rows": rows}))
        return
    first = rows[0]
    what = "initial offsets" if mode == "initial" else "set-point steps"
    t = TextTable(f"Stabilization zones: {plant.name} at {first['position'] * 1e3:.4g} mm "
                    f"({what}, {sensors} sensors, {first['duration']:g} s trials)")
    for h in ("controller", "estimator", "up [mm]", "down [mm]", "zone +- [mm]",
              "Table 6.1 [mm]", "stability margin", "survives again [mm]", "runs"):
        t.add_column(h, align="left" if h in ("controller", "estimator") else "right",
                     key=h in ("controller", "estimator"))

    def mm(v, limit=None):
        text = f"{v * 1e3:.2f}"
        return text + " (travel)" if limit is not None and v >= limit - 1e-12 else text

    for r in rows:
        t.add_row(r["controller"], r["estimator"], mm(r["up"], r["up_limit"]),
                  mm(r["down"], r["down_limit"]), mm(r["zone"]),
                  "-" if r["thesis_zone"] is None else mm(r["thesis_zone"]),
                  "-" if r["stability_margin"] is None else f"{r['stability_margin']:.3f}",
                  _recovers(r), str(r["runs"]))
    print_table(console, t)
    if any(r["up_recovers"] or r["down_recovers"] for r in rows):
        console.print("survives again: scanned offsets beyond the zone that survive (- up, "
                      "+ down); survival is not monotone in the offset.")
    if any(r["thesis_zone"] is not None for r in rows):
        console.print("Table 6.1 gives the zones measured on the thesis's rig; the model's "
                      "differ (see maglab.experiments.zones).")
