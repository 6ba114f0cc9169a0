"""``maglab compare``: the controller comparison on standard tests (the main job)."""

from __future__ import annotations

import sys
from typing import Annotated

import typer
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from maglab.cli.common import (
    CoilsOption,
    JsonOption,
    ModelOption,
    PlantFileOption,
    dump_json,
    length,
)
from maglab.cli.simulate_cmd import METRIC_HEADERS, format_metrics_row, on_off
from maglab.cli.tables import TextTable, print_table

__all__ = ["register", "STUDIES"]

#: Named comparisons: (controllers, estimators, references).
STUDIES = {
    # seed 001 section 8.1 and the rig's runs (data README)
    "controllers": ("pid-antiwindup,pid-scheduled,lqr-tracking,lqi,mpc", "kf",
                    "stairs,updown,sine-fast,sine-slow"),
    # seed 001 section 8.2: estimators under LQR tracking on the slow sine; its "no filter"
    # case is the raw measurements with the velocity by difference (maglab's "diff")
    "estimators": ("lqr-tracking", "diff,low-pass,luenberger,kf,ekf", "sine-smooth"),
    # issue 19: linear designs of 10 mm against the nonlinear and scheduled ones, with the
    # EKF, across the travel (4 -> 20 mm and back) and on the rig's up-down steps
    "nonlinear": ("lqr-tracking,lqi,gs-lqi,flatness,backstepping,smc,super-twisting,nmpc",
                  "ekf", "travel-stairs,updown"),
}


def _analysis_figures(results, out) -> list[tuple[str, str]]:
    """The plant analysis of the first run's plant as extra report figures."""
    from maglab.experiments.analysis_figures import plant_analysis_figures
    from maglab.experiments.runner import build_plant

    first = results[0]
    return plant_analysis_figures(build_plant(first.scenario), out, Ts=first.trajectory.Ts)


def _split(text: str) -> list[str]:
    return [t.strip() for t in text.split(",") if t.strip()]


def register(app: typer.Typer, console) -> None:
    @app.command("compare")
    def compare_command(
        study: Annotated[str, typer.Option(
            help="controllers, estimators or nonlinear.")] = "controllers",
        plants: Annotated[str, typer.Option(help="Comma-separated presets.")] = "inteco-rig",
        plant_file: PlantFileOption = None,
        model: ModelOption = None,
        coils: CoilsOption = None,
        at: Annotated[str | None, typer.Option("--at", help="Design point.")] = None,
        controllers: Annotated[str | None, typer.Option(help="Comma-separated names.")] = None,
        estimators: Annotated[str | None, typer.Option(help="Comma-separated names.")] = None,
        references: Annotated[str | None, typer.Option(help="Comma-separated names.")] = None,
        noise: Annotated[str, typer.Option(help="Sensor noise: on or off.")] = "on",
        seed: Annotated[int, typer.Option(min=0, help="Random seed.")] = 1,
        duration: Annotated[str | None, typer.Option(
            help="Shorten every run, e.g. 5s (default: each reference's own).")] = None,
        start: Annotated[str, typer.Option(
            help="liftoff: every run starts with the ball on the platform, as the rig's runs "
                 "did (at the height of the rig's own run where there is one), so the sim "
                 "and rig columns measure the same thing; setpoint: at rest at the set "
                 "point.")] = "liftoff",
        as_json: JsonOption = False,
        out: Annotated[str | None, typer.Option(help="Directory for plots and report.")] = None,
    ) -> None:
        """Run every controller x estimator x reference and compare the metrics."""
        from maglab.errors import ParameterError
        from maglab.experiments.designs import design_controller, design_estimator
        from maglab.experiments.rig_results import rig_run
        from maglab.experiments.runner import Scenario, build_plant, run
        from maglab.experiments.scenario_file import START_MODES

        if start not in START_MODES:
            raise ParameterError(f"--start must be one of {', '.join(START_MODES)}, got "
                                 f"{start!r}")
        if study not in STUDIES:
            raise ParameterError(f"--study must be one of {', '.join(STUDIES)}, got {study!r}")
        c_def, e_def, r_def = STUDIES[study]
        ctrl_names = _split(controllers or c_def)
        est_names = _split(estimators or e_def)
        ref_names = _split(references or r_def)
        plant_specs = [None] if plant_file else _split(plants)
        position = length(at, name="--at") if at else None
        noisy = on_off(noise, name="--noise")
        from maglab.units import parse_quantity

        seconds = parse_quantity(duration, "time", name="--duration") if duration else None
        # check every name (and design) before the long part, so that a typo costs nothing
        from maglab.cli.common import check_report_folder
        from maglab.sim import reference_by_name

        if out is not None:
            check_report_folder(out)

        for r in ref_names:
            reference_by_name(r)
        scenarios = []
        for p in plant_specs:
            base = Scenario(plant=p or "inteco-rig", plant_file=plant_file, model=model,
                            coils=coils, position=position, noise=noisy, seed=seed,
                            duration=seconds, start=start)
            plant = build_plant(base)
            for c in ctrl_names:
                design_controller(c, plant, position=position)
            for e in est_names:
                design_estimator(e, plant, position=position)
            for r in ref_names:
                for c in ctrl_names:
                    for e in est_names:
                        rig = rig_run(r, c, e, plant) if start == "liftoff" else None
                        scenarios.append(base.with_options(
                            controller=c, estimator=e, reference=r,
                            x0_position=None if rig is None else rig.rest_position))
        results = []
        err = Console(stderr=True)
        with Progress(TextColumn("{task.description}"), BarColumn(),
                      TextColumn("{task.completed}/{task.total}"), TimeElapsedColumn(),
                      console=err, transient=True, disable=not sys.stderr.isatty()) as bar:
            task = bar.add_task("simulating", total=len(scenarios))
            for sc in scenarios:
                bar.update(task, description=f"{sc.controller} + {sc.estimator} on "
                                             f"{sc.reference}")
                results.append(run(sc))
                bar.advance(task)
        rows = []
        for res in results:
            row = res.row()
            s = res.scenario
            rig = rig_run(s.reference, s.controller, s.estimator, build_plant(s))
            row["start"] = s.start
            row["start_position"] = s.x0_position
            row["rig_rms_error"] = None if rig is None else rig.rms_error
            row["rig_log"] = None if rig is None else str(rig.path)
            rows.append(row)
        files: list[str] = []
        if out is not None:
            from maglab.experiments.report import write_compare_report

            report = write_compare_report(results, out, title=f"maglab compare ({study})",
                                          extra_figures=_analysis_figures(results, out),
                                          rig_runs=True)
            files = [str(report["html"])] + [str(f) for f in report["figures"]]
        if as_json:
            print(dump_json({"rows": rows, "files": files}))
            return
        t = TextTable(f"maglab compare: {study}")
        for col in ["plant", "reference", "controller", "estimator", "status"]:
            t.add_column(col, key=True)
        for h in METRIC_HEADERS:
            t.add_column(h, align="right")
        with_rig = any(row["rig_rms_error"] is not None for row in rows)
        if with_rig:  # the real rig ran some of these (the shipped Inteco logs)
            t.add_column("rig RMS error* [mm]", align="right")
        for row in rows:
            rig = row["rig_rms_error"]
            t.add_row(row["plant"], row["reference"], row["controller"], row["estimator"],
                      row["status"], *format_metrics_row(row["metrics"]),
                      *(["-" if rig is None else f"{rig * 1e3:.3f}"] if with_rig else []))
        if with_rig:
            t.notes.append(
                "* the real rig's RMS error over its whole run, from lift-off off the platform "
                "(the shipped logs, data README); " + (
                    "the simulated runs start the same way, on the platform at the height of "
                    "the rig's run" if start == "liftoff" else
                    "the simulated runs start at the set point (--start setpoint): the two "
                    "columns measure different things"))
        print_table(console, t)
        for f in files:
            console.print(f"wrote {f}")
