"""``maglab export c``: a saved design (and estimator) as C99 for microcontrollers and the
rig loop (issue 16; :mod:`maglab.export`)."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Annotated

import typer

from maglab.cli.common import dump_json
from maglab.errors import DataFormatError, ParameterError

__all__ = ["register"]


def _design(path: str, what: str):
    from maglab.control import io

    if not Path(path).is_file():
        raise DataFormatError(f"--{what}: no such design file {path!r} (save one with "
                              "`maglab design METHOD PRESET --save FILE.toml`)")
    # saved estimators have their own reader once control.io separates them
    load = getattr(io, "load_estimator", io.load_controller) if what == "estimator" else \
        io.load_controller
    return load(path)


def register(app: typer.Typer, console) -> None:
    export_app = typer.Typer(help="Export designs as code.", no_args_is_help=True)
    app.add_typer(export_app, name="export")

    @export_app.command("c")
    def export_c_command(
        controller: Annotated[str, typer.Option(
            help="Controller design file (.toml, from `maglab design ... --save`).")],
        out: Annotated[str, typer.Option(help="Directory for NAME.h and NAME.c.")],
        estimator: Annotated[str | None, typer.Option(
            help="Estimator design file (.toml): Luenberger or steady-state Kalman.")] = None,
        prefix: Annotated[str, typer.Option(help="NAME: the C prefix and file names.")]
        = "maglab_ctrl",
        float32: Annotated[bool, typer.Option("--float32",
                                              help="float instead of double.")] = False,
        qp_solver: Annotated[str | None, typer.Option(
            "--qp-solver", help="MPC only: daqp (default: DAQP's C library, double or "
            "float32) or osqp (OSQP's generated solver, double).")] = None,
        as_json: Annotated[bool, typer.Option("--json", help="JSON on stdout.")] = False,
    ) -> None:
        """Write DIR/NAME.h and DIR/NAME.c: NAME_init and NAME_step computing what maglab's
        runtime computes (estimator update, controller step, saturation, anti-windup)."""
        from maglab.export import export_c

        t0 = time.perf_counter()
        ctrl = _design(controller, "controller")
        est = _design(estimator, "estimator") if estimator is not None else None
        if qp_solver is not None:
            from maglab.export.mpc import QP_EXPORT_SOLVERS

            if qp_solver not in QP_EXPORT_SOLVERS:
                raise ParameterError(f"--qp-solver must be one of "
                                     f"{', '.join(QP_EXPORT_SOLVERS)}, got {qp_solver!r}")
        result = export_c(ctrl, est, prefix=prefix, float32=float32, controller_file=controller,
                          estimator_file=estimator, qp_solver=qp_solver)
        inputs = {Path(p).resolve() for p in (controller, estimator) if p is not None}
        targets = {(Path(out) / rel).resolve() for rel in result.files}
        clash = inputs & targets
        if clash:
            raise ParameterError(f"--out/--prefix: the export would overwrite the input "
                                 f"{sorted(map(str, clash))[0]}; choose another --out or --prefix")
        written = result.write(out)
        elapsed = time.perf_counter() - t0
        payload = {
            "prefix": result.prefix, "kind": result.kind, "scalar": "float" if float32 else
            "double", "n_measurements": result.n_measurements, "n_inputs": result.n_inputs,
            "Ts": result.Ts, "measurements": list(result.measurement_names),
            "sources": [str(Path(out) / s) for s in result.sources],
            "include_dirs": [str(Path(out) / d) for d in result.include_dirs],
            "defines": list(result.defines),
            "qp_solver": result.info.get("qp_solver"),
            "files": [str(p) for p in written if p.suffix in (".h", ".c")
                      and p.parent == Path(out)],
            "n_files": len(written), "export_s": elapsed,
        }
        if as_json:
            print(dump_json(payload))
            return
        console.print(f"exported {result.kind} controller ({payload['scalar']}, "
                      f"{result.n_measurements} measurements: "
                      f"{', '.join(result.measurement_names)}; {result.n_inputs} input(s); "
                      f"Ts = {result.Ts:g} s) in {elapsed * 1e3:.0f} ms")
        for f in payload["files"]:
            console.print(f"wrote {f}")
        if len(written) > len(payload["files"]):
            console.print(f"  (+ {len(written) - len(payload['files'])} solver files under "
                          f"{out})")
