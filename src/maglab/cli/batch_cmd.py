"""``maglab batch``: a Monte Carlo of one scenario over parameters and initial positions."""

from __future__ import annotations

import contextlib
import dataclasses
import math
import sys
import threading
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
)
from maglab.cli.simulate_cmd import on_off
from maglab.cli.tables import TextTable, print_table
from maglab.units import parse_quantity

__all__ = ["register", "ok_share"]


def register(app: typer.Typer, console) -> None:
    @app.command("batch")
    def batch_command(
        plant: PlantOption = None,
        plant_file: PlantFileOption = None,
        model: ModelOption = None,
        coils: CoilsOption = None,
        controller: Annotated[str, typer.Option(help="Controller name or .toml.")] = "lqi",
        estimator: Annotated[str, typer.Option(help="Estimator name or .toml.")] = "kf",
        reference: Annotated[str | None, typer.Option(
            help="Reference name or file:PATH (default: the plant family's standard test).")
        ] = None,
        duration: Annotated[str | None, typer.Option(help="Run length, e.g. 10s.")] = None,
        runs: Annotated[int, typer.Option(help="Number of runs.")] = 100,
        spread: Annotated[str, typer.Option(
            help="Relative standard deviations, e.g. m=1%,k=2%,Lz=2%.")] = "",
        x0_spread: Annotated[str | None, typer.Option(
            "--x0-spread", help="Initial position offsets, uniform +-, e.g. 0.5mm.")] = None,
        noise: Annotated[str | None, typer.Option(help="Sensor noise: on or off.")] = None,
        seed: Annotated[int, typer.Option(min=0, help="Random seed.")] = 1,
        substeps: Annotated[int | None, typer.Option(
            help="RK4 steps per sample (default: the fewest with h |eig| <= 0.075).")] = None,
        limits: Annotated[str | None, typer.Option(
            help="Verdict limits, e.g. final_error=1%,tracking_error=3%,oscillation=5%,"
                 "saturation=25%,settle=1s (lengths as shares of the travel).")] = None,
        results: Annotated[str | None, typer.Option(
            help="Per-run results to FILE.csv or FILE.parquet.")] = None,
        traces: Annotated[str | None, typer.Option(
            help="Every run's positions and inputs to FILE.npz (memory: 8 (m + 1) bytes per "
                 "run-sample; without it only per-run results are kept).")] = None,
        force: Annotated[bool, typer.Option(
            help="Replace existing --results/--traces files.")] = False,
        progress: Annotated[bool | None, typer.Option(
            "--progress/--no-progress", help="Progress bar on stderr (default: on a tty).")
        ] = None,
        as_json: JsonOption = False,
    ) -> None:
        """Run many closed loops at once (compiled, every core): every status counted, the
        error spread, per-run results on request."""
        from maglab.experiments.montecarlo import RESULT_SUFFIXES, monte_carlo, parse_spread
        from maglab.experiments.runner import (
            Scenario,
            build_loop,
            build_plant,
            check_limits,
            with_family_defaults,
        )
        from maglab.outputs import check_output_path
        from maglab.sim.verdict import parse_limits

        verdict_limits = parse_limits(limits)
        inputs = [p for p in (plant_file, controller, estimator,
                              reference[5:] if reference and reference.startswith("file:")
                              else None) if p]
        out_results = (check_output_path(results, suffixes=RESULT_SUFFIXES, inputs=inputs,
                                         force=force, what="results file")
                       if results else None)
        out_traces = (check_output_path(traces, suffixes=(".npz",), inputs=inputs, force=force,
                                        what="traces file") if traces else None)
        plant = plant or "inteco-rig"
        sc = Scenario(plant=plant, plant_file=plant_file, model=model, coils=coils,
                      controller=controller,
                      estimator=estimator, reference=reference or "stairs",
                      duration=parse_quantity(duration, "time", name="--duration")
                      if duration else None,
                      noise=True if noise is None else on_off(noise, name="--noise"), seed=seed)
        if reference is None:
            sc = with_family_defaults(sc, estimator=False)
            reference = sc.reference
        nominal = build_plant(sc)  # the bounds before the batch (maglab.limits)
        check_limits(nominal, build_loop(nominal, sc), sc, runs=runs, substeps=substeps,
                     kept_per_sample=None if out_traces is not None else 0)
        with _progress_bar(runs, progress) as advance:
            result = monte_carlo(sc, runs=runs, spread=parse_spread(spread),
                                 x0_spread=length(x0_spread, name="--x0-spread") if x0_spread
                                 else 0.0, substeps=substeps, traces=out_traces is not None,
                                 limits=verdict_limits, progress=advance)
        summary = {"plant": plant_file or plant, "controller": controller,
                   "estimator": estimator, "reference": reference, **result.summary(),
                   "limits": dataclasses.asdict(verdict_limits), "files": []}
        if out_results is not None:
            summary["files"].append(str(result.write_results(out_results)))
        if out_traces is not None:
            summary["files"].append(str(_write_traces(result.batch, out_traces)))
        if summary["warnings"]:
            print("maglab: warning: " + "; ".join(summary["warnings"]), file=sys.stderr)
        if as_json:
            print(dump_json(summary))
            return
        t = TextTable(f"{summary['plant']}: {controller} + {estimator} on {reference}, "
                      f"{runs} runs")
        for h in ("ok", "RMS error mean [mm]", "median [mm]", "p95 [mm]", "max [mm]",
                  "traj-s/s"):
            t.add_column(h, align="right")
        rms = summary["rms_error"]
        cells = [f"{rms[k] * 1e3:.3f}" if rms else "-" for k in ("mean", "median", "p95", "max")]
        rate = summary["trajectory_seconds"] / max(summary["wall_time"], 1e-12)
        t.add_row(ok_share(summary["ok_runs"], summary["runs"]), *cells, f"{rate:.0f}")
        print_table(console, t)
        console.print("statuses: " + ", ".join(f"{k} {v}"
                                               for k, v in summary["status_counts"].items()))
        for f in summary["files"]:
            console.print(f"wrote {f}")


def ok_share(ok: int, runs: int) -> str:
    """``"97.5 % (39/40)"``: never rounded up to 100 % while a run was not ok."""
    share = 100.0 * ok / runs if runs else 0.0
    text = f"{math.floor(share * 10) / 10:.1f} %"
    return f"{text} ({ok}/{runs})"


@contextlib.contextmanager
def _progress_bar(total: int, wanted: bool | None):
    """A rich progress bar on stderr (``wanted``: ``None`` = only on a tty); yields the
    ``advance(runs)`` callback for :func:`maglab.sim.simulate_batch` (or ``None``)."""
    if not (sys.stderr.isatty() if wanted is None else wanted):
        yield None
        return
    from rich.console import Console
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TimeRemainingColumn

    with Progress("runs", BarColumn(), MofNCompleteColumn(), TimeRemainingColumn(),
                  console=Console(stderr=True), transient=False) as bar:
        task = bar.add_task("runs", total=total)
        lock = threading.Lock()

        def advance(done: int) -> None:
            with lock:
                bar.update(task, advance=done)

        yield advance


def _write_traces(batch, path):
    """Time, reference, every run's positions, inputs, lengths and statuses to ``.npz``."""
    import numpy as np

    from maglab.outputs import atomic_output

    with atomic_output(path) as tmp:
        np.savez_compressed(tmp, time=batch.time, reference=batch.reference,
                            positions=batch.positions, inputs=batch.inputs,
                            lengths=batch.lengths, status=np.array(batch.status))
    return path
