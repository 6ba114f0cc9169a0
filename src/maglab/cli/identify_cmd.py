"""``maglab identify``: the identification procedures on measured data, and preset files.

``maglab identify all DIR --out my-rig.toml`` runs every procedure on an Inteco data directory
(``shared/data/inteco-mls/identification``) and writes a preset file that the other commands
accept with ``--plant-file`` (``--greybox`` refines it with procedure 8 on the closed-loop logs).
One sub-command per procedure prints its values with standard errors and confidence intervals
(``--json`` for machine-readable output, ``--plot`` for a PNG). ``maglab identify greybox`` is
procedure 8 alone; ``maglab identify validate`` replays the rig's closed-loop logs with an
identified preset and with Table 5 and tabulates the sim-versus-rig deviations.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Annotated

import numpy as np
import typer
from rich.console import Console
from rich.markup import escape

from maglab.cli.common import CoilsOption, JsonOption, ModelOption, PlantFileOption, dump_json
from maglab.cli.tables import TextTable, print_table
from maglab.errors import ParameterError
from maglab.outputs import save_figure

__all__ = ["register"]



def _mass(text: str | None) -> float | None:
    """``60.54g`` or ``0.06054`` (kg)."""
    if text is None:
        return None
    m = re.fullmatch(r"\s*([0-9.eE+-]+)\s*(kg|g)?\s*", text)
    if m is None:
        raise ParameterError(f"--mass: cannot read {text!r}; write e.g. 60.54g or 0.06054")
    value = float(m.group(1)) * (1e-3 if m.group(2) == "g" else 1.0)
    if not value > 0:
        raise ParameterError(f"--mass must be > 0, got {text!r}")
    return value


def _fit_table(console: Console, title: str, fit, *, scale: dict | None = None) -> None:
    t = TextTable(f"{title} (R^2 = {fit.r2:.5g}, n = {fit.n_obs})")
    for c in ("parameter", "value", "std. error", f"{fit.level:.0%} interval"):
        t.add_column(c, align="left" if c == "parameter" else "right",
                         key=c == "parameter")
    for n in fit.names:
        lo, hi = fit.interval(n)
        t.add_row(n, f"{fit[n]:.6g}", f"{fit.error(n):.3g}", f"[{lo:.6g}, {hi:.6g}]")
    for n, v in fit.fixed.items():
        t.add_row(n, f"{v:.6g}", "fixed", "")
    print_table(console, t)


def _base(mass: float | None):
    from dataclasses import replace

    from maglab.ident import RIG_BASE

    return RIG_BASE if mass is None else replace(RIG_BASE, m=mass)


def _design_plant(text: str, start):
    """``--design``: a preset name, a preset file, ``start`` or ``candidate``."""
    if text == "candidate":
        return "candidate"
    if text == "start":
        return start
    if text.endswith(".toml"):
        from maglab.plants.preset_file import load_plant_file

        return load_plant_file(text)
    from maglab.cli.common import load_plant

    return load_plant(text)


def _names(text: str | None) -> tuple[str, ...] | None:
    if text is None:
        return None
    out = tuple(x.strip() for x in text.split(",") if x.strip())
    if not out:
        raise ParameterError(f"expected a comma-separated list of names, got {text!r}")
    return out


def _runs(paths: list[Path]):
    """Log files as given (designs from their names); directories: the LQR-tracking and LQI
    Kalman-filter logs outside step/."""
    from maglab.errors import DataFormatError
    from maglab.experiments import load_run, rig_runs

    runs = []
    for p in paths:
        if p.is_dir():
            runs += list(rig_runs(p / "closed-loop" if (p / "closed-loop").is_dir() else p))
        elif p.is_file():
            runs.append(load_run(p))
        else:
            raise DataFormatError(f"{p}: no such log file or directory")
    return runs


def register(app: typer.Typer, console: Console) -> None:
    ident = typer.Typer(name="identify", no_args_is_help=True,
                        help="Identify a rig from measured data (procedures 1-8); validate it.")
    app.add_typer(ident, name="identify")

    @ident.command("all")
    def all_command(
        directory: Annotated[Path, typer.Argument(help="The identification/ data directory.")],
        out: Annotated[Path, typer.Option("--out", help="Preset file to write.")] = Path(
            "my-rig.toml"),
        closed_loop: Annotated[Path | None, typer.Option(
            "--closed-loop", help="Closed-loop logs (default: ../closed-loop).")] = None,
        plots: Annotated[Path | None, typer.Option(help="Folder for the PNG plots.")] = None,
        name: Annotated[str | None, typer.Option(help="Preset name (default: file stem).")] = None,
        mass: Annotated[str | None, typer.Option(help="Ball mass, e.g. 60.54g.")] = None,
        pwm_file: Annotated[Path | None, typer.Option(
            "--pwm-file", help="CSV with columns U, V (default: the authors' points).")] = None,
        model: Annotated[str, typer.Option(help="Preset model: reduced or full.")] = "reduced",
        greybox: Annotated[bool | None, typer.Option(
            "--greybox/--no-greybox",
            help="Refine az, Lz, L0 by procedure 8 (grey-box output error on the closed-loop "
                 "LQR-tracking and LQI logs, first 5 s); default: on when the closed-loop "
                 "logs are there.")] = None,
        as_json: JsonOption = False,
    ) -> None:
        """Run procedures 1-6 on DIRECTORY (and 8 with --greybox) and write the identified
        preset file."""
        from maglab.datasets import resolve_data_path
        from maglab.experiments import identify_rig

        directory = resolve_data_path(str(directory))  # rig:identification: the shipped data
        ident_result = identify_rig(directory, closed_loop=closed_loop, greybox=greybox,
                                    base=_base(_mass(mass)), pwm_file=pwm_file, plots=plots,
                                    model=model)
        path = ident_result.write_preset(out, name=name, model=model)
        report, gb = ident_result.refined, ident_result.greybox
        result = {**ident_result.as_dict(), "preset_file": str(path)}
        if as_json:
            print(dump_json(result))
            return
        t = TextTable(f"identified parameters -> {path}")
        for c in ("parameter", "value", "std. error", "95% interval"):
            t.add_column(c, align="left" if c == "parameter" else "right",
                         key=c == "parameter")
        for k, v in result["parameters"].items():
            se = report.stderr.get(k)
            ci = report.interval.get(k)
            t.add_row(k, f"{v:.6g}", "" if se is None else f"{se:.3g}",
                      "" if ci is None else f"[{ci[0]:.6g}, {ci[1]:.6g}]")
        print_table(console, t)
        q = TextTable("fit quality")
        q.add_column("procedure")
        q.add_column("R^2", align="right")
        q.add_column("n", align="right")
        for k, v in result["fit_quality"].items():
            q.add_row(k, f"{v['r2']:.5f}", str(v["n"]))
        print_table(console, q)
        if report.force_law is not None:
            fl = report.force_law
            console.print(f"force-law factor of eq. (37): kappa = {fl.kappa:.3g} "
                          f"[{fl.kappa_ci[0]:.3g}, {fl.kappa_ci[1]:.3g}], closer to "
                          f"{fl.verdict:g}")
        if gb is not None:
            console.print(escape(
                f"procedure 8 (grey box, {len(gb.runs)} closed-loop logs): "
                + ", ".join(f"{n} {gb.start[n]:.6g} -> {gb[n]:.6g}" for n in gb.names)
                + f"; index {gb.index_start:.4g} -> {gb.index:.4g} s"))
        for f in report.plots:
            console.print(f"wrote {f}")

    @ident.command("sensor")
    def sensor_command(
        file: Annotated[Path, typer.Argument(help="SensorData .mat or CSV (distance, voltage).")],
        degree: Annotated[int, typer.Option(help="Degree of V(z).")] = 5,
        inverse_degree: Annotated[int, typer.Option(help="Degree of z(V).")] = 7,
        compare: Annotated[Path | None, typer.Option(help="Another calibration to compare.")] =
        None,
        plot: Annotated[Path | None, typer.Option(help="PNG file of the fit.")] = None,
        as_json: JsonOption = False,
    ) -> None:
        """Procedure 1: sensor characteristic V(z) and its inverse (seed 000 4.2, 001 4.2.1)."""
        from maglab.ident import calibration_offset, fit_sensor, load_sensor_calibration

        cal = load_sensor_calibration(file)
        fit = fit_sensor(cal, degree=degree, inverse_degree=inverse_degree)
        result = fit.as_dict()
        other = load_sensor_calibration(compare) if compare is not None else None
        if other is not None:
            off = calibration_offset(fit, other)
            result["compare"] = {"file": str(compare), "offset_mean_m": float(np.mean(off)),
                                 "offset_max_m": float(np.max(np.abs(off)))}
        if plot is not None:
            from maglab.ident.plots import plot_sensor

            result["plot"] = str(save_figure(plot_sensor(fit, other=other), plot))
        if as_json:
            print(dump_json(result))
            return
        _fit_table(console, "sensor V(z), z in mm", fit.forward)
        _fit_table(console, "inverse z(V) [mm]", fit.inverse)
        console.print(f"fitted range {fit.z_range[0] * 1e3:.3g}-{fit.z_range[1] * 1e3:.3g} mm, "
                      f"{fit.excluded} saturated points left out; inverse max error "
                      f"{fit.inverse_error * 1e3:.3g} mm")
        if "compare" in result:
            console.print(f"other calibration: mean offset "
                          f"{result['compare']['offset_mean_m'] * 1e3:.3g} mm")

    @ident.command("noise")
    def noise_command(
        file: Annotated[Path, typer.Argument(help="Rest record (measurements .mat or CSV).")],
        signals: Annotated[str, typer.Option(help="Comma-separated signals.")] = "z,I1",
        windows: Annotated[int, typer.Option(help="Number of windows (Table 2: 10).")] = 10,
        plot: Annotated[Path | None, typer.Option(help="PNG file.")] = None,
        as_json: JsonOption = False,
    ) -> None:
        """Procedure 2: sensor noise statistics (seed 001 4.2.2, Table 2)."""
        from maglab.ident import load_experiment, noise_statistics

        res = noise_statistics(load_experiment(file),
                               [s.strip() for s in signals.split(",") if s.strip()],
                               windows=windows)
        result = res.as_dict()
        if plot is not None:
            from maglab.ident.plots import plot_noise

            result["plot"] = str(save_figure(plot_noise(res), plot))
        if as_json:
            print(dump_json(result))
            return
        t = TextTable(f"sensor noise ({file})")
        for c in ("signal", "std (Table 2)", "variance (Table 2)", "record variance",
                  "95% interval of std", "normal R^2", "valid"):
            t.add_column(c, align="right")
        for s in res.stats.values():
            t.add_row(f"{s.signal} [{s.unit}]", f"{s.std:.6g}", f"{s.variance:.6g}",
                      f"{s.record_variance:.6g}", f"[{s.std_ci[0]:.4g}, {s.std_ci[1]:.4g}]",
                      f"{s.r2:.4f}", str(s.valid))
        print_table(console, t)

    @ident.command("pwm")
    def pwm_command(
        file: Annotated[Path | None, typer.Option(
            "--file", help="CSV with columns U, V (default: the authors' points).")] = None,
        plot: Annotated[Path | None, typer.Option(help="PNG file.")] = None,
        as_json: JsonOption = False,
    ) -> None:
        """Procedure 3: PWM duty cycle to voltage with dead zone (seed 001 4.3, Table 3)."""
        from maglab.ident import pwm_from_file

        fit = pwm_from_file(file)
        result = fit.as_dict()
        if plot is not None:
            from maglab.ident.plots import plot_pwm

            result["plot"] = str(save_figure(plot_pwm(fit), plot))
        if as_json:
            print(dump_json(result))
            return
        _fit_table(console, "V = k U + c (eq. 13)", fit.line)
        console.print(f"V_min = {fit.V_min:.4g} V, U_min = {fit.U_min * 100:.5g} % "
                      f"[{fit.U_min_ci[0] * 100:.4g}, {fit.U_min_ci[1] * 100:.4g}] "
                      f"({fit.n_dead} dead-zone point(s))")

    @ident.command("inductance")
    def inductance_command(
        directory: Annotated[Path, typer.Argument(help="Folder of current-step records.")],
        steady: Annotated[str, typer.Option(help="voltage (eq. 32) or fitted.")] = "voltage",
        fix_az: Annotated[float | None, typer.Option("--fix-az", help="Hold az [1/m].")] = None,
        fix_Lz: Annotated[float | None, typer.Option("--fix-Lz", help="Hold Lz [H].")] = None,
        transient: Annotated[bool, typer.Option(
            help="Also fit eq. (7) to the transients directly (slow).")] = False,
        plot: Annotated[Path | None, typer.Option(help="PNG file.")] = None,
        as_json: JsonOption = False,
    ) -> None:
        """Procedure 4: L per current step (eq. 32), then L(z, I) of eq. (7) (Table 4)."""
        from maglab.ident import (
            fit_current_steps,
            fit_inductance_model,
            fit_inductance_transients,
            load_directory,
        )

        recs = load_directory(directory)
        steps = fit_current_steps(recs, steady=steady)
        fixed = {k: v for k, v in (("az", fix_az), ("Lz", fix_Lz)) if v is not None}
        fit = fit_inductance_model(steps, fixed=fixed or None)
        result = {"steps": [s.as_dict() for s in steps], "model": fit.as_dict()}
        tr = None
        if transient:
            tr = fit_inductance_transients(recs, fixed=fixed or None)
            result["transient"] = tr.as_dict()
        if plot is not None:
            from maglab.ident.plots import plot_inductance

            result["plot"] = str(save_figure(plot_inductance(fit), plot))
        if as_json:
            print(dump_json(result))
            return
        _fit_table(console, f"L(z, I), eq. (7), from {len(steps)} steps", fit.fit)
        if tr is not None:
            _fit_table(console, "L(z, I) from the transients", tr.fit)

    @ident.command("current-loop")
    def current_loop_command(
        file: Annotated[Path, typer.Argument(help="Record with U1 and I1 (measurements).")],
        plot: Annotated[Path | None, typer.Option(help="PNG file.")] = None,
        as_json: JsonOption = False,
    ) -> None:
        """Procedure 4b: first-order current loop T I' = -I + K V (seed 000 4.3, eqs 4.5-4.8)
        with V = V(U1) of eq. (13); K = 1/R, T = L/R."""
        from maglab.ident import RIG_BASE, fit_first_order, load_experiment

        rec = load_experiment(file)
        rec.require("U1", "I1")
        fit = fit_first_order(rec.time, RIG_BASE.voltage(rec["U1"]), rec["I1"], fix_u0=0.0,
                              source=rec.source)
        result = {**fit.as_dict(), "R_eff": 1.0 / fit.K, "L_eff": fit.T / fit.K}
        if plot is not None:
            from maglab.ident.plots import plot_first_order

            result["plot"] = str(save_figure(plot_first_order(fit), plot))
        if as_json:
            print(dump_json(result))
            return
        _fit_table(console, "first-order current loop", fit.fit)
        console.print(f"R = 1/K = {1 / fit.K:.4g} ohm, L = T R = {fit.T / fit.K * 1e3:.4g} mH")

    @ident.command("force")
    def force_command(
        directory: Annotated[Path, typer.Argument(help="Folder of current-ramp records.")],
        factor: Annotated[float, typer.Option(help="dL/dz = -factor m g / I^2 (eq. 37).")] = 2.0,
        method: Annotated[str, typer.Option(help="Onset: model, threshold or authors.")] =
        "model",
        mass: Annotated[str | None, typer.Option(help="Ball mass, e.g. 60.54g.")] = None,
        closed_loop: Annotated[Path | None, typer.Option(
            "--closed-loop", help="Closed-loop logs: check the factor against them.")] = None,
        plot: Annotated[Path | None, typer.Option(help="PNG file.")] = None,
        as_json: JsonOption = False,
    ) -> None:
        """Procedure 5: Lz, az from the levitation onset (seed 001 4.5, eq. 37)."""
        from maglab.ident import (
            check_force_law,
            extract_operating_points,
            fit_force,
            load_directory,
            load_logouts,
        )

        base = _base(_mass(mass))
        fit = fit_force(load_directory(directory), m=base.m, g=base.g, factor=factor,
                        method=method)
        result = fit.as_dict()
        law = None
        if closed_loop is not None:
            from maglab.ident.data import find_logs

            files = find_logs(closed_loop)  # .mat or .csv logs
            pts = extract_operating_points([load_logouts(f) for f in files])
            law = check_force_law(fit, [p.z for p in pts], [p.I1 for p in pts])
            result["force_law"] = law.as_dict()
        if plot is not None:
            from maglab.ident.plots import plot_force

            result["plot"] = str(save_figure(plot_force(fit), plot))
        if as_json:
            print(dump_json(result))
            return
        _fit_table(console, f"dL/dz = -az Lz exp(-az z) (factor {factor:g}, onset {method})",
                   fit.fit)
        ex = [o.source for o in fit.onsets if o not in fit.used]
        if ex:
            console.print(f"excluded (sensor saturated): {', '.join(Path(e).name for e in ex)}")
        if law is not None:
            console.print(f"force-law factor: kappa = {law.kappa:.3g} "
                          f"[{law.kappa_ci[0]:.3g}, {law.kappa_ci[1]:.3g}]; closer to "
                          f"{law.verdict:g} (rms error {law.rms_error})")

    @ident.command("levitation")
    def levitation_command(
        directory: Annotated[Path, typer.Argument(help="Folder of closed-loop logs (searched "
                                                       "recursively).")],
        mass: Annotated[str | None, typer.Option(help="Ball mass, e.g. 60.54g.")] = None,
        plot: Annotated[Path | None, typer.Option(help="PNG file.")] = None,
        as_json: JsonOption = False,
    ) -> None:
        """Procedure 6: Lz, az from levitated operating points (seed 001 4.6, Table 5)."""
        from maglab.ident import extract_operating_points, fit_levitation, load_logouts
        from maglab.ident.data import find_logs

        files = find_logs(directory)  # .mat or .csv logs
        if not files:
            raise ParameterError(f"{directory}: no closed-loop logs (.mat or .csv) found")
        pts = extract_operating_points([load_logouts(f) for f in files])
        fit = fit_levitation(pts, params=_base(_mass(mass)))
        result = {**fit.as_dict(), "points": [p.as_dict() for p in pts]}
        if plot is not None:
            from maglab.ident.plots import plot_levitation

            result["plot"] = str(save_figure(plot_levitation(fit), plot))
        if as_json:
            print(dump_json(result))
            return
        _fit_table(console, f"eq. (38) on {len(pts)} operating points", fit.fit)

    @ident.command("agh")
    def agh_command(
        sensor: Annotated[Path | None, typer.Option(
            help="Sensor map CSV: distance_m,voltage_V (seed 000 4.2).")] = None,
        current: Annotated[Path | None, typer.Option(
            help="Steady current CSV: control_V,current_A (eq. 4.4).")] = None,
        inductance: Annotated[Path | None, typer.Option(
            help="Inductance CSV: distance_m,inductance_H (eqs 4.10-4.13).")] = None,
        steps: Annotated[Path | None, typer.Option(
            help="Current step responses CSV: t_s,control_V,current_A (T, T_fall).")] = None,
        mass: Annotated[str | None, typer.Option(help="Ball mass, e.g. 58g.")] = None,
        law: Annotated[str, typer.Option(
            help="Inductance law: auto (least BIC), hyperbolic, exponential, polynomial.")] =
        "auto",
        sensor_degree: Annotated[int, typer.Option(help="Degree of the sensor polynomial.")] = 5,
        u_max: Annotated[str, typer.Option("--u-max", help="Largest control voltage.")] = "10V",
        out: Annotated[Path | None, typer.Option(help="Preset file to write (.toml).")] = None,
        name: Annotated[str | None, typer.Option(help="Preset name (default: file stem).")] =
        None,
        force: Annotated[bool, typer.Option(help="Replace an existing --out file.")] = False,
        seed: Annotated[int, typer.Option(min=0,
            help="Without tables: seed of the synthetic measurements.")] = 0,
        plots: Annotated[Path | None, typer.Option(
            help="Without tables: folder for the PNG plots.")] = None,
        as_json: JsonOption = False,
    ) -> None:
        """Procedure 7, AGH-type rigs (seed 000 ch. 4). With --sensor, --current, --inductance
        (and --steps), --mass: identify a rig from its measured tables and write --out; without
        tables: the thesis's procedures on synthetic measurements of the agh preset."""
        tables = {"--sensor": sensor, "--current": current, "--inductance": inductance}
        if any(v is not None for v in (*tables.values(), steps, out, mass)):
            _agh_tables(console, tables, steps=steps, mass=mass, law=law,
                        sensor_degree=sensor_degree, u_max=u_max, out=out, name=name,
                        force=force, as_json=as_json)
            return
        from maglab.ident import identify_agh

        rep = identify_agh(rng=np.random.default_rng(seed), plots=plots)
        result = rep.as_dict()
        if as_json:
            print(dump_json(result))
            return
        console.print(f"true (thesis form): {rep.thesis_truth}")
        _fit_table(console, "AC inductance, eq. (4.13) -> L(x) of eq. (4.10)", rep.ac.fit)
        _fit_table(console, "steady current line, eq. (4.15)", rep.line.fit)
        _fit_table(console, "current gain, eq. (4.4)", rep.gain.fit)
        _fit_table(console, "current loop, eqs (4.5)-(4.8)", rep.loop.fit)
        for f in rep.plots:
            console.print(f"wrote {f}")

    @ident.command("greybox")
    def greybox_command(
        logs: Annotated[list[Path], typer.Argument(
            help="Closed-loop logs (.mat), or folders: their lqr_tracking-kf and lqi-kf logs "
                 "outside step/.")],
        plant: Annotated[str, typer.Option(help="Starting model (preset).")] = "inteco-rig",
        plant_file: PlantFileOption = None,
        model: ModelOption = None,
        coils: CoilsOption = None,
        design: Annotated[str, typer.Option(
            help="Model the logged controllers were designed on: a preset, a preset file, "
                 "'start' or 'candidate' (redesign on every candidate).")] = "inteco-rig",
        free: Annotated[str, typer.Option(help="Parameters to fit, comma-separated.")] =
        "az,Lz,L0",
        outputs: Annotated[str | None, typer.Option(
            help="Outputs compared (default all: z,I1).")] = None,
        t_start: Annotated[str, typer.Option("--t-start", help="Window start.")] = "0s",
        t_stop: Annotated[str, typer.Option(
            "--t-stop", help="Window end ('all': the whole of the shortest run).")] = "5s",
        decimate: Annotated[int, typer.Option(help="Use every n-th sample.")] = 10,
        max_nfev: Annotated[int, typer.Option("--max-nfev", help="Optimizer iterations.")] = 30,
        bootstrap: Annotated[int, typer.Option(
            help="Intervals from this many noisy re-simulations (0: from the Jacobian).")] = 0,
        seed: Annotated[int, typer.Option(min=0, help="Seed of the bootstrap's noise.")] = 0,
        out: Annotated[Path | None, typer.Option(help="Write the fitted preset file.")] = None,
        plot: Annotated[Path | None, typer.Option(help="PNG file.")] = None,
        as_json: JsonOption = False,
    ) -> None:
        """Procedure 8: grey-box output-error fit in closed loop (seed 000 eq. 4.1), from the
        starting model --plant (a preset) or --plant-file (e.g. from identify all)."""
        from maglab.cli.common import load_plant, period
        from maglab.experiments import fit_greybox
        from maglab.units import parse_quantity

        start = load_plant(None if plant_file else plant, model=model, coils=coils,
                           plant_file=str(plant_file) if plant_file else None)
        runs = _runs(list(logs))
        t0 = parse_quantity(t_start, "time", name="--t-start")
        t1 = None if t_stop == "all" else period(t_stop, name="--t-stop")
        if bootstrap < 0:
            raise ParameterError(f"--bootstrap must be >= 0, got {bootstrap}")
        options = {"uncertainty": "bootstrap", "n_boot": bootstrap,
                   "rng": np.random.default_rng(seed)} if bootstrap else {}
        fit = fit_greybox(runs, start, free=_names(free), design=_design_plant(design, start),
                          outputs=_names(outputs), t_start=t0, t_stop=t1, decimate=decimate,
                          max_nfev=max_nfev, **options)
        result = fit.as_dict()
        if out is not None:
            from maglab.experiments import write_greybox_fit

            result["preset_file"] = str(write_greybox_fit(
                fit, out, start=plant_file if plant_file is not None else plant))
        if plot is not None:
            from maglab.experiments.greybox import plot_greybox

            result["plot"] = str(save_figure(plot_greybox(fit), plot))
        if as_json:
            print(dump_json(result))
            return
        _fit_table(console, f"grey-box output error, {len(fit.runs)} runs, window "
                            f"{fit.window[0]:g}-{fit.window[1]:g} s ({fit.meta['uncertainty']})",
                   fit.fit)
        t = TextTable("RMS output error per run (start -> fitted)")
        for c in ("log", "design", *(f"{o}" for o in fit.outputs)):
            t.add_column(c, align="left" if c in ("log", "design") else "right",
                         key=c in ("log", "design"))
        for r in fit.runs:
            cells = [f"{r.rms_start[o] * (1e3 if o == 'z' else 1):.4g} -> "
                     f"{r.rms_fit[o] * (1e3 if o == 'z' else 1):.4g}" for o in fit.outputs]
            t.add_row(f"{Path(r.source).parent.name}/{Path(r.source).name}",
                      f"{r.controller} + {r.estimator}", *cells)
        print_table(console, t)
        console.print(f"index (eq. 4.1, weighted by the sensor noise): {fit.index_start:.5g} -> "
                      f"{fit.index:.5g} s ({fit.improvement:.1%} lower); residual correlation "
                      f"time {fit.tau:.3g} samples; {fit.evaluations} simulations in "
                      f"{fit.wall_time:.1f} s (z in mm, I1 in A)")
        for k in ("preset_file", "plot"):
            if k in result:
                console.print(f"wrote {result[k]}")

    @ident.command("validate")
    def validate_command(
        paths: Annotated[list[Path], typer.Argument(
            help="The data directory (with closed-loop/), a folder of logs, or log files.")],
        plant_file: PlantFileOption = None,
        against: Annotated[list[str] | None, typer.Option(
            help="Model(s) to compare with: presets or preset files; repeat the option for "
                 "several (default: inteco-rig, Table 5 as run).")] = None,
        estimator: Annotated[str, typer.Option(help="Logs of this estimator (file names).")] =
        "kf",
        settle: Annotated[str, typer.Option(help="Start of the 'settled' deviation.")] = "1s",
        seed: Annotated[int, typer.Option(min=0, help="Seed of the replays' sensor noise.")] = 1,
        markdown: Annotated[bool, typer.Option(help="Print the markdown table.")] = False,
        model: ModelOption = None,
        coils: CoilsOption = None,
        as_json: JsonOption = False,
    ) -> None:
        """Replay the closed-loop logs with the identified preset (--plant-file; default:
        identify DIR/identification now, procedures 1-6 and 8) and with Table 5: RMS
        sim-versus-rig position deviation per run and on average (issue 5 validation)."""
        from maglab.cli.common import load_plant
        from maglab.datasets import resolve_data_path
        from maglab.experiments import validate
        from maglab.units import parse_quantity

        paths = [resolve_data_path(str(p)) for p in paths]  # rig: the shipped dataset

        options = {"model": model, "coils": coils}
        if plant_file is not None:
            identified = load_plant(None, plant_file=plant_file, **options)
            label = Path(plant_file).name
        else:
            identified, label = _identify_now(paths, **options)
        models = {label: identified}
        for name in against or ["inteco-rig"]:
            other = (load_plant(None, plant_file=name, **options) if name.endswith(".toml")
                     else load_plant(name, **options))
            key = "Table 5 (inteco-rig)" if name == "inteco-rig" else Path(name).name
            if key in models:
                raise ParameterError(f"--against {name}: compared twice")
            models[key] = other
        rep = validate(paths, models, estimator=estimator, seed=seed,
                       settle=parse_quantity(settle, "time", name="--settle"))
        if as_json:
            print(dump_json(rep.as_dict()))
            return
        if markdown:
            print(rep.to_markdown(), end="")
            for f, why in _skipped_dirs(rep.skipped):
                print(f"\nSkipped {f}: {why}")
            return
        t = TextTable(f"RMS position deviation, sim vs rig [mm] (whole run / after "
                      f"{rep.settle:g} s)")
        for c in ("log", "design", "rig RMS error", *rep.labels):
            t.add_column(c, align="left" if c in ("log", "design") else "right",
                         key=c in ("log", "design"))
        for r in rep.rows:
            t.add_row(f"{r.reference}/{Path(r.log).name}",
                      f"{r.controller} + {r.estimator}", f"{r.rig_rms_error * 1e3:.3f}",
                      *(f"{r.deviation[k] * 1e3:.3f} / {r.settled[k] * 1e3:.3f}"
                        for k in rep.labels))
        avg, avs = rep.averages(), rep.averages(settled=True)
        t.add_row("average", f"{len(rep.rows)} runs", "",
                  *(f"{avg[k] * 1e3:.3f} / {avs[k] * 1e3:.3f}" for k in rep.labels))
        print_table(console, t)
        for f, why in _skipped_dirs(rep.skipped):
            console.print(escape(f"skipped {f}: {why}"))


def _agh_tables(console, tables, *, steps, mass, law, sensor_degree, u_max, out, name, force,
                as_json) -> None:
    """``identify agh`` on measured tables (maglab.ident.tables)."""
    from maglab.ident.tables import identify_agh_tables
    from maglab.outputs import check_output_path
    from maglab.units import parse_quantity

    missing = [k for k, v in tables.items() if v is None]
    if missing:
        raise ParameterError(f"identify agh from tables needs {', '.join(missing)} (and --mass, "
                             "--out); without any table it runs on synthetic measurements")
    if mass is None:
        raise ParameterError("identify agh from tables needs --mass (the ball's, e.g. 58g)")
    if out is None:
        raise ParameterError("identify agh from tables needs --out FILE.toml (the preset file)")
    inputs = [*tables.values(), *([steps] if steps is not None else [])]
    out = check_output_path(out, suffixes=(".toml",), inputs=inputs, force=force,
                            what="preset file")
    rep = identify_agh_tables(sensor=tables["--sensor"], current=tables["--current"],
                              inductance=tables["--inductance"], steps=steps, mass=_mass(mass),
                              law=law, sensor_degree=sensor_degree,
                              u_max=parse_quantity(u_max, "voltage", name="--u-max"))
    path = rep.write_preset(out, name=name)
    result = {**rep.as_dict(), "preset_file": str(path)}
    if as_json:
        print(dump_json(result))
        return
    t = TextTable("inductance laws (least BIC chosen)")
    for c in ("law", "params", "rmse [mH]", "AIC", "BIC", "dBIC", "L' < 0"):
        t.add_column(c, align="left" if c == "law" else "right", key=c == "law")
    for c in result["inductance_laws"]["candidates"]:
        mark = " *" if c["law"] == rep.laws.chosen.law else ""
        t.add_row(c["law"] + mark, str(c["n_params"]), f"{c['rmse'] * 1e3:.4g}",
                  f"{c['aic']:.1f}", f"{c['bic']:.1f}", f"{c['delta_bic']:.1f}",
                  "yes" if c["force_ok"] else "no")
    print_table(console, t)
    _fit_table(console, f"inductance law {rep.laws.chosen.law}", rep.laws.chosen.fit)
    _fit_table(console, "current gain, eq. (4.4) I = k (u + uc)", rep.gain)
    if rep.steps is not None:
        _fit_table(console, "current loop from the steps"
                   + (" (T_fall kept: lower BIC)" if rep.steps.use_fall else " (one T)"),
                   rep.steps.chosen)
    _fit_table(console, "sensor ux(x), x in mm", rep.sensor.forward)
    console.print(f"wrote {path}")


def _skipped_dirs(skipped) -> list[tuple[str, str]]:
    """One line per skipped folder."""
    seen: dict[str, str] = {}
    for f, why in skipped:
        seen.setdefault(str(Path(f).parent), why)
    return list(seen.items())


def _identify_now(paths, *, model: str | None = None, coils: str | None = None):
    """Procedures 1-6 and 8 on ``paths[0]/identification`` (the data directory)."""
    from maglab.experiments import identify_rig

    root = Path(paths[0])
    if len(paths) != 1 or not (root / "identification").is_dir() or not (
            root / "closed-loop").is_dir():
        raise ParameterError("give --plant-file, or the data directory (with identification/ "
                             "and closed-loop/) to identify it now")
    options = {k: v for k, v in (("model", model), ("coils", coils)) if v is not None}
    rig = identify_rig(root / "identification", closed_loop=root / "closed-loop", greybox=True)
    return rig.plant(name="identified", **options), "identified (1-6 + 8)"
