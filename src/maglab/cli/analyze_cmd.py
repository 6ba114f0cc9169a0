"""``maglab analyze``: operating point, linearization and linear analysis of a preset."""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console

from maglab.cli.common import (
    CoilsOption,
    JsonOption,
    ModelOption,
    PlantFileOption,
    PlantOption,
    PresetArgument,
    complex_pairs,
    dump_json,
    length,
    load_plant,
    matrix_rows,
    period,
    preset_or_plant,
)
from maglab.cli.tables import TextTable, print_table
from maglab.errors import ParameterError
from maglab.linear import (
    DISCRETIZATION_METHODS,
    analyze,
    equilibrium,
    levitation_region,
    linearize,
    sweep_operating_points,
    time_constants,
)
from maglab.plants import Levitator
from maglab.sim.setpoints import setpoint_warnings

__all__ = ["register", "run_analyze"]


def register(app: typer.Typer, console: Console) -> None:
    @app.command("analyze")
    def analyze_command(
        preset: PresetArgument = None,
        plant: PlantOption = None,
        at: Annotated[str, typer.Option("--at", help="Operating position, e.g. 10mm.")] = "10mm",
        Ts: Annotated[str | None, typer.Option("--Ts", help="Sampling period, e.g. 1ms.")] = None,
        method: Annotated[str, typer.Option(help="Discretization: zoh, tustin, euler.")] = "zoh",
        as_json: JsonOption = False,
        out: Annotated[str | None, typer.Option(help="Directory for the PNG plots.")] = None,
        model: ModelOption = None,
        coils: CoilsOption = None,
        I2: Annotated[str | None, typer.Option("--I2", help="inteco double: I2.")] = None,
        plant_file: PlantFileOption = None,
    ) -> None:
        """Operating point, linearization, poles, controllability, observability and the
        levitation region of PRESET at --at."""
        run_analyze(preset_or_plant(preset, plant), at=at, Ts=Ts, method=method,
                    as_json=as_json, out=out, model=model, coils=coils, I2=I2, console=console,
                    plant_file=plant_file)


#: The plots of ``--out`` (``PLANT-NAME.png``; the region and the sweep where they apply).
PLOT_NAMES = ("pole-map", "levitation-region", "eigenvalues-vs-position")


def run_analyze(preset: str | None, *, at: str, Ts: str | None, method: str, as_json: bool,
                out: str | None, model: str | None, coils: str | None, I2: str | None,
                console: Console, plant_file: str | None = None) -> None:
    plant = load_plant(preset, model=model, coils=coils, plant_file=plant_file)
    position = length(at, name="--at")
    targets = {"position": position}
    if I2 is not None:
        from maglab.units import parse_quantity

        targets["I2"] = parse_quantity(I2, "current", name="--I2")
    if method not in DISCRETIZATION_METHODS:
        raise ParameterError(
            f"--method must be one of {', '.join(DISCRETIZATION_METHODS)}, got {method!r}"
        )
    sample = period(Ts, name="--Ts") if Ts is not None else None
    if out is not None:  # the plots' names, checked before the work
        from maglab.cli.common import check_output_files

        check_output_files(out, [f"{plant.name}-{n}.png" for n in PLOT_NAMES])

    op = equilibrium(plant, **targets)
    lin = linearize(plant, op)
    report = analyze(lin)
    disc = lin.discretize(sample, method=method) if sample is not None else None
    region = levitation_region(plant) if isinstance(plant, Levitator) else None

    files: list[str] = []
    if out is not None:
        files = _write_plots(plant, lin, disc, region, Path(out), sample)

    result = {
        "plant": plant.name,
        "operating_point": op.as_dict(),
        "A": matrix_rows(lin.A),
        "B": matrix_rows(lin.B),
        "C": matrix_rows(lin.C),
        "D": matrix_rows(lin.D),
        **report.as_dict(),
        "time_constants": time_constants(lin).tolist(),
        "outputs": list(lin.output_names),
    }
    if disc is not None:
        result["discrete"] = {
            "Ts": sample,
            "method": method,
            "A": matrix_rows(disc.A),
            "B": matrix_rows(disc.B),
            "poles": complex_pairs(disc.poles()),
        }
    if region is not None:
        result["levitation"] = {
            "z_min": region.z_min,
            "z_max": region.z_max,
            "current_at_z_max": region.current_at_z_max,
            "current_limits": list(region.current_limits),
        }
    result["files"] = files
    # an operating point the position sensor cannot see (maglab.sim.setpoints)
    result["warnings"] = setpoint_warnings(plant, [position])
    if result["warnings"]:
        print("maglab: warning: " + "; ".join(result["warnings"]), file=sys.stderr)
    if as_json:
        print(dump_json(result))
        return
    _print_tables(console, plant, op, lin, report, disc, region, files)


def _write_plots(plant, lin, disc, region, out: Path, sample) -> list[str]:
    from maglab.experiments.plots import (
        plot_eigenvalues_vs_position,
        plot_levitation_region,
        plot_pole_map,
    )
    from maglab.outputs import save_figure

    files = [str(save_figure(plot_pole_map(
        lin, discrete_model=disc, title=f"{plant.name}: poles at the operating point"),
        out / f"{plant.name}-pole-map.png"))]
    if region is not None:
        files.append(str(save_figure(plot_levitation_region(
            region, title=f"{plant.name}: levitation region"),
            out / f"{plant.name}-levitation-region.png")))
        lo, hi = region.z_min, region.z_max
        sweep = sweep_operating_points(plant, np.linspace(lo, hi, 120), Ts=sample)
        files.append(str(save_figure(plot_eigenvalues_vs_position(
            sweep, title=f"{plant.name}: eigenvalues versus operating point"),
            out / f"{plant.name}-eigenvalues-vs-position.png")))
    return files


def _fmt(v: float) -> str:
    return f"{v:.6g}"


def _matrix_table(title: str, M, rows, cols) -> TextTable:
    t = TextTable(title)
    t.add_column("", key=True)
    for c in cols:
        t.add_column(c, align="right")
    for name, row in zip(rows, np.asarray(M), strict=True):
        t.add_row(name, *(_fmt(v) for v in row))
    return t


def _complex(v: complex) -> str:
    return _fmt(v.real) if abs(v.imag) < 1e-12 else f"{v.real:.6g} {v.imag:+.6g}j"


def _print_tables(console, plant, op, lin, report, disc, region, files) -> None:
    t = TextTable(f"{plant.name}: operating point")
    for c in ("signal", "value", "unit"):
        t.add_column(c, align="right" if c == "value" else "left")
    for s, v in zip(plant.states, op.x, strict=True):
        t.add_row(s.name, _fmt(v), s.unit)
    for s, v in zip(plant.inputs, op.u, strict=True):
        t.add_row(s.name, _fmt(v), s.unit)
    print_table(console, t)
    sn, inn, on = lin.state_names, lin.input_names, lin.output_names
    print_table(console, _matrix_table("A", lin.A, sn, sn))
    print_table(console, _matrix_table("B", lin.B, sn, inn))
    print_table(console, _matrix_table("C", lin.C, on, sn))

    t = TextTable("poles")
    t.add_column("continuous [1/s]", align="right")
    t.add_column("time constant [ms]", align="right")
    if disc is not None:
        t.add_column(f"discrete (Ts = {disc.dt * 1e3:g} ms)", align="right")
        t.add_column("|z|", align="right")
    dpoles = disc.poles() if disc is not None else [None] * lin.n_states
    for p, tau, zp in zip(lin.poles(), time_constants(lin), dpoles, strict=True):
        row = [_complex(p), _fmt(tau * 1e3)]
        if zp is not None:
            row += [_complex(zp), _fmt(abs(zp))]
        t.add_row(*row)
    print_table(console, t)

    t = TextTable("structure")
    t.add_column("property", key=True)
    t.add_column("value", wrap=True)
    t.add_row("controllable", f"{report.controllable} (rank {report.controllability_rank})")
    t.add_row("observable", f"{report.observable} (rank {report.observability_rank})")
    t.add_row("stabilizable (PBH)", str(report.stabilizable))
    t.add_row("detectable (PBH)", str(report.detectable))
    t.add_row("open-loop stable", str(report.stable))
    if report.transfer_function is not None:
        num, den = report.transfer_function
        t.add_row("transfer function", f"{_poly(num)} / ({_poly(den)})")
    if report.zeros is not None:
        t.add_row("zeros", ", ".join(_complex(z) for z in report.zeros) or "none")
    print_table(console, t)

    if region is not None:
        t = TextTable("levitation region")
        t.add_column("quantity")
        t.add_column("value", align="right")
        t.add_row("feasible positions", f"{region.z_min * 1e3:.4g} .. {region.z_max * 1e3:.4g} mm")
        t.add_row("current at z_max", f"{region.current_at_z_max:.4g} A")
        lo, hi = region.current_limits
        t.add_row("actuator current range", f"{lo:.4g} .. {hi:.4g} A")
        print_table(console, t)
    for f in files:
        console.print(f"wrote {f}")


def _poly(c) -> str:
    c = np.asarray(c, dtype=float)
    n = len(c) - 1
    terms = []
    for k, a in enumerate(c):
        if a == 0:
            continue
        power = n - k
        mono = "" if power == 0 else ("s" if power == 1 else f"s^{power}")
        coef = f"{a:.6g}" if (mono == "" or abs(a) != 1) else ("-" if a < 0 else "")
        terms.append(f"{coef} {mono}".strip() if coef not in ("", "-") else f"{coef}{mono}")
    return " + ".join(terms).replace("+ -", "- ") or "0"
