"""``maglab replay``: a real closed-loop log replayed in the simulator."""

from __future__ import annotations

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
    load_plant,
)
from maglab.cli.tables import TextTable, print_table
from maglab.errors import ParameterError
from maglab.validation import input_file

__all__ = ["register", "designs_from_log_name"]

def designs_from_log_name(path) -> tuple[str | None, str | None]:
    """``(controller, estimator)`` design names from a log name like ``lqr_tracking-kf.mat``
    (``(None, None)`` when the name does not tell)."""
    from maglab.errors import DataFormatError
    from maglab.ident import log_designs

    try:
        return log_designs(path)
    except DataFormatError:
        return None, None


def register(app: typer.Typer, console) -> None:
    @app.command("replay")
    def replay_command(
        logs: Annotated[list[str], typer.Argument(
            help="Closed-loop log(s): .mat (logouts) or CSV (t_s,r_m,z_m,I1_A,U1,...), or a "
                 "shipped log by name, e.g. rig:multisteps_stairs/lqr_tracking-kf.")],
        controller: Annotated[str | None, typer.Option(
            help="Controller design (default: from the file name).")] = None,
        estimator: Annotated[str | None, typer.Option(
            help="Estimator design (default: from the file name).")] = None,
        plant: PlantOption = None,
        plant_file: PlantFileOption = None,
        model: ModelOption = None,
        coils: CoilsOption = None,
        seed: Annotated[int, typer.Option(min=0, help="Random seed of the sensor noise.")] = 1,
        as_json: JsonOption = False,
        out: Annotated[str | None, typer.Option(help="Directory for plots.")] = None,
    ) -> None:
        """Drive the simulator with a logged reference and the same design; report the
        sim-versus-rig RMS deviation of position and control."""
        from maglab.experiments.replay import replay

        rig_model = load_plant(None if plant_file else (plant or "inteco-rig"), model=model,
                               coils=coils, plant_file=plant_file)
        from maglab.datasets import resolve_data_path

        logs = [str(resolve_data_path(x)) for x in logs]  # rig:<reference>/<design> addresses
        if out is not None:
            from maglab.cli.common import check_report_folder

            check_report_folder(out)
        results = []
        for log in logs:
            input_file(log, what="log file")  # a FIFO or a device: refused unopened
            c_guess, e_guess = designs_from_log_name(log)
            c, e = controller or c_guess, estimator or e_guess
            if c is None or e is None:
                raise ParameterError(
                    f"{log}: cannot tell the design from the file name; give --controller and "
                    "--estimator"
                )
            results.append((log, c, e, replay(log, rig_model, controller=c, estimator=e,
                                              seed=seed)))
        files: list[str] = []
        if out is not None:
            from maglab.experiments.report import write_replay_report

            report = write_replay_report([r for *_, r in results], out,
                                         labels=[f"{c} + {e}" for _, c, e, _ in results])
            files = [str(report["html"])] + [str(f) for f in report["figures"]]
        rows = [{"log": log, "controller": c, "estimator": e, "status": r.trajectory.status,
                 "rms_position_deviation": r.rms_position_deviation,
                 "rms_control_deviation": r.rms_control_deviation,
                 "rig_rms_error": r.rig_rms_error, "sim_rms_error": r.sim_rms_error,
                 "time_axis": r.time_axis, "warnings": r.warnings}
                for log, c, e, r in results]
        for row in rows:
            for w in row["warnings"]:
                print(f"maglab: warning: {w}", file=sys.stderr)
        if as_json:
            payload = {**rows[0], "files": files} if len(rows) == 1 else {"runs": rows,
                                                                           "files": files}
            print(dump_json(payload))
            return
        t = TextTable(f"replay on {rig_model.name}")
        for col in ("log", "design", "status", "position deviation [mm]", "control deviation",
                    "rig RMS error [mm]", "sim RMS error [mm]"):
            t.add_column(col, align="left" if col in ("log", "design", "status") else "right",
                         key=col in ("log", "design", "status"))
        for row in rows:
            t.add_row(Path(row["log"]).parent.name + "/" + Path(row["log"]).name,
                      f"{row['controller']} + {row['estimator']}", row["status"],
                      f"{row['rms_position_deviation'] * 1e3:.3f}",
                      f"{row['rms_control_deviation']:.3f}",
                      f"{row['rig_rms_error'] * 1e3:.3f}", f"{row['sim_rms_error'] * 1e3:.3f}")
        print_table(console, t)
        for f in files:
            console.print(f"wrote {f}")
