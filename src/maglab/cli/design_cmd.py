"""``maglab design METHOD PRESET``: controller and estimator design at an operating point.

The design is the standard one of :mod:`maglab.experiments.designs` (the rig family's weights,
poles, gains, period and domain: what ``maglab simulate --controller METHOD`` runs), with the
explicit overrides given here on top (``--Q``, ``--R``, ``--poles``, ``--kp``...). This module
only parses and prints: it holds no design defaults. ``--save FILE`` writes the design through
:mod:`maglab.control.io`; ``maglab simulate --controller FILE`` (or ``--estimator FILE``) runs
it as saved.

The result's ``warnings`` (also one line on stderr) say when the designed closed loop is
unstable or its margins are small (:func:`maglab.control.health.design_warnings`: gain margin
under 6 dB, phase margin under 30 deg, stability margin 1/||S||inf under 0.5).

``--Ts`` alone discretizes the linearization (ZOH) and gives a discrete design (poles in the
z-plane); ``--emulate --Ts`` designs in continuous time and runs at ``--Ts`` (how the seed 001
rig ran its MATLAB ``lqr``/``lqi``/``pid`` designs at 1 ms; ``implemented_closed_loop_poles``
then gives the sampled loop); without either the design keeps its standard domain and period.
Gains are SI, ``u = u_op - K (x - x_op)``; for ``lqi`` the integrator of ``r - y`` is the last
column of ``K``; PID gains act on the error ``r - y``.
"""

from __future__ import annotations

import math
import sys
from pathlib import Path
from typing import Annotated

import numpy as np
import typer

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
from maglab.control.health import design_warnings
from maglab.errors import ParameterError
from maglab.experiments.designs import CONTROLLER_NAMES
from maglab.experiments.nonlinear_designs import NONLINEAR_CONTROLLER_NAMES, nonlinear_design_result
from maglab.linear import linearize
from maglab.sim.setpoints import setpoint_warnings

__all__ = ["METHODS", "register", "run_design"]

_ESTIMATORS = ("luenberger", "kf", "kalman")
#: ``kalman`` is the Kalman filter ``kf`` (the name ``maglab simulate --estimator`` takes).
_ALIASES = {"kalman": "kf"}
#: Methods of ``maglab design``: every standard controller and the saved linear estimators.
METHODS = (*CONTROLLER_NAMES, *_ESTIMATORS)


# ---------------------------------------------------------------------------- parsing helpers
def _floats(text: str | None, *, name: str) -> np.ndarray | None:
    if text is None:
        return None
    try:
        values = [float(v) for v in text.replace(" ", "").split(",") if v != ""]
    except ValueError:
        raise ParameterError(
            f"{name}: expected comma-separated numbers, got {text!r}"
        ) from None
    if not values:
        raise ParameterError(f"{name}: expected comma-separated numbers, got {text!r}")
    return np.array(values)


def _complexes(text: str | None, *, name: str) -> np.ndarray | None:
    if text is None:
        return None
    try:
        values = [complex(v.replace("i", "j")) for v in text.replace(" ", "").split(",") if v]
    except ValueError:
        raise ParameterError(
            f"{name}: expected comma-separated numbers such as -25,-4+3j,-4-3j, got {text!r}"
        ) from None
    if not values:
        raise ParameterError(f"{name}: expected at least one pole, got {text!r}")
    return np.array(values)


def _matrix(text: str | None, *, name: str) -> np.ndarray | None:
    if text is None:
        return None
    rows = [_floats(r, name=name) for r in text.split(";") if r.strip()]
    if not rows or len({r.size for r in rows}) != 1:
        raise ParameterError(f"{name}: expected rows 'a,b;c,d' of equal length, got {text!r}")
    return np.vstack(rows)


def _choice(value: str, allowed, *, name: str) -> str:
    if value not in allowed:
        raise ParameterError(f"{name} must be one of {', '.join(allowed)}, got {value!r}")
    return value


def _time(text: str | None, *, name: str) -> float | None:
    return None if text is None else period(text, name=name)


def _frequency(text: str | None) -> float | None:
    """--frequency in rad/s (a bare number) or with a unit (Hz, kHz, rad/s)."""
    if text is None:
        return None
    from maglab.units import parse_quantity

    return 2.0 * math.pi * parse_quantity(text, "frequency", name="--frequency")


# ---------------------------------------------------------------------------- the command
def register(app: typer.Typer, console) -> None:
    @app.command("design")
    def design_command(
        method: Annotated[str, typer.Argument(help=f"One of: {', '.join(METHODS)}.")],
        preset: PresetArgument = None,
        plant: PlantOption = None,
        at: Annotated[str | None, typer.Option(
            "--at", help="Operating position, e.g. 10mm (default the rig's).")] = None,
        Ts: Annotated[str | None, typer.Option(
            "--Ts", help="Sampling period (e.g. 1ms): discrete design.")] = None,
        emulate: Annotated[bool, typer.Option(
            help="Design in continuous time and run it at --Ts.")] = False,
        Q: Annotated[str | None, typer.Option("--Q", help="State weight diagonal, e.g. "
                                              "25000,0,0.16 (kalman: process noise).")] = None,
        R: Annotated[str | None, typer.Option("--R", help="Input weight diagonal "
                                              "(kalman: measurement noise).")] = None,
        integral_weight: Annotated[float | None, typer.Option(
            "--integral-weight", help="lqi/compensator: weight of the integrator.")] = None,
        poles: Annotated[str | None, typer.Option(
            "--poles", help="Poles, e.g. --poles=-25,-4.033+2.955j,-4.033-2.955j "
            "(rst: z-plane roots of Am).")] = None,
        observer_poles: Annotated[str | None, typer.Option(
            "--observer-poles", help="compensator observer poles / rst A0 roots.")] = None,
        horizon: Annotated[int | None, typer.Option(help="mpc: prediction horizon.")] = None,
        control_horizon: Annotated[int | None, typer.Option(
            "--control-horizon", help="mpc: control horizon.")] = None,
        solver: Annotated[str | None, typer.Option(
            help="mpc, nmpc: QP solver, daqp (default), osqp or proxsuite.")] = None,
        kp: Annotated[float | None, typer.Option("--kp", help="pid: Kp (SI, error r - y).")]
        = None,
        ki: Annotated[float | None, typer.Option("--ki", help="pid: Ki.")] = None,
        kd: Annotated[float | None, typer.Option("--kd", help="pid: Kd.")] = None,
        ti: Annotated[str | None, typer.Option("--ti", help="pid ideal form: Ti.")] = None,
        td: Annotated[str | None, typer.Option("--td", help="pid ideal form: Td.")] = None,
        tf: Annotated[str | None, typer.Option("--tf", help="pid: derivative filter.")] = None,
        anti_windup: Annotated[str | None, typer.Option(
            "--anti-windup", help="pid: conditional, back-calculation, none; lqi: "
            "conditional or none.")] = None,
        schedule: Annotated[str | None, typer.Option(
            help="pid gain scheduling: none, table6 (seed 001), rig (spline).")] = None,
        integrator: Annotated[str | None, typer.Option(
            help="lqi/compensator discrete integrator: euler (MATLAB lqi) or sum "
            "(seed 000 eq. 6.45).")] = None,
        integral: Annotated[bool | None, typer.Option(
            "--integral/--no-integral", help="compensator: integral action.")] = None,
        observer_form: Annotated[str | None, typer.Option(
            "--observer-form", help="compensator: predictor or current.")] = None,
        disturbance: Annotated[str | None, typer.Option(
            help="rst: constant, sinusoidal, constant+sinusoidal, none.")] = None,
        frequency: Annotated[str | None, typer.Option(
            help="rst: sinusoidal disturbance frequency (rad/s, or with Hz).")] = None,
        outputs: Annotated[str | None, typer.Option(
            help="Measured outputs, e.g. z,I1 (default: the design's).")] = None,
        G: Annotated[str | None, typer.Option(
            "--G", help="kalman: noise input matrix rows, e.g. '0,0;1,0;0,1'.")] = None,
        u_min: Annotated[str | None, typer.Option(
            "--u-min", help="Input lower bounds (default: the design's).")] = None,
        u_max: Annotated[str | None, typer.Option(
            "--u-max", help="Input upper bounds (default: the design's).")] = None,
        z_min: Annotated[str | None, typer.Option(
            "--z-min", help="mpc: position lower bound (default: the design's).")] = None,
        z_max: Annotated[str | None, typer.Option(
            "--z-max", help="mpc: position upper bound (default: the design's).")] = None,
        as_json: JsonOption = False,
        save: Annotated[str | None, typer.Option(
            help="Write the design to this TOML file (maglab simulate --controller FILE, or "
            "--estimator FILE, runs it).")] = None,
        plant_file: PlantFileOption = None,
        model: ModelOption = None,
        coils: CoilsOption = None,
        I2: Annotated[str | None, typer.Option("--I2", help="inteco double: I2.")] = None,
    ) -> None:
        """Design a controller or estimator for PRESET (its standard design, with the options
        given as overrides)."""
        options = dict(
            Ts=Ts, emulate=emulate, Q=Q, R=R, integral_weight=integral_weight, poles=poles,
            observer_poles=observer_poles, horizon=horizon, control_horizon=control_horizon,
            solver=solver,
            kp=kp, ki=ki, kd=kd, ti=ti, td=td, tf=tf, anti_windup=anti_windup,
            schedule=schedule, integrator=integrator, integral=integral,
            observer_form=observer_form, disturbance=disturbance, frequency=frequency,
            outputs=outputs, G=G, u_min=u_min, u_max=u_max, z_min=z_min, z_max=z_max,
            save=save, model=model, coils=coils, I2=I2, plant_file=plant_file,
        )
        result = run_design(method, preset_or_plant(preset, plant), at=at, **options)
        if result.get("warnings"):
            print("maglab: warning: " + "; ".join(result["warnings"]), file=sys.stderr)
        if as_json:
            print(dump_json(result))
        else:
            _print(console, result)


def _overrides(method: str, plant, opts: dict) -> dict:
    """The design-layer options of the command line's (only those given; the design layer
    refuses the ones that do not apply to ``method``)."""
    noise = method in _ESTIMATORS and method != "luenberger"  # --Q/--R: the noise model
    out = {
        "Qn" if noise else "Q": _floats(opts.get("Q"), name="--Q"),
        "Rn" if noise else "R": _floats(opts.get("R"), name="--R"),
        "G": _matrix(opts.get("G"), name="--G"),
        "poles": _complexes(opts.get("poles"), name="--poles"),
        "integral_weight": opts.get("integral_weight"),
        "observer_poles": _complexes(opts.get("observer_poles"), name="--observer-poles"),
        "horizon": opts.get("horizon"), "control_horizon": opts.get("control_horizon"),
        "solver": opts.get("solver"),
        "kp": opts.get("kp"), "ki": opts.get("ki"), "kd": opts.get("kd"),
        "ti": _time(opts.get("ti"), name="--ti"), "td": _time(opts.get("td"), name="--td"),
        "tf": _time(opts.get("tf"), name="--tf"), "anti_windup": opts.get("anti_windup"),
        "schedule": opts.get("schedule"), "integrator": opts.get("integrator"),
        "integral": opts.get("integral"), "observer_form": opts.get("observer_form"),
        "disturbance": opts.get("disturbance"), "frequency": _frequency(opts.get("frequency")),
        "u_min": _floats(opts.get("u_min"), name="--u-min"),
        "u_max": _floats(opts.get("u_max"), name="--u-max"),
    }
    if opts.get("outputs"):
        out["outputs"] = tuple(s for s in opts["outputs"].replace(" ", "").split(",") if s)
    if opts.get("I2") is not None:
        from maglab.units import parse_quantity

        out["targets"] = {"I2": parse_quantity(opts["I2"], "current", name="--I2")}
    name = plant.states[plant.position_index].name
    for key, flag in (("x_min", "z_min"), ("x_max", "z_max")):
        if opts.get(flag):
            out[key] = {name: length(opts[flag], name=f"--{flag.replace('_', '-')}")}
    return {k: v for k, v in out.items() if v is not None}


def run_design(method: str, preset: str | None, *, at: str | None = None, **opts) -> dict:
    """Build the design and return the JSON-ready result (see the module docstring)."""
    from maglab.experiments.designs import design_controller, design_estimator

    _choice(method, METHODS, name="METHOD")
    plant = load_plant(preset, model=opts.get("model"), coils=opts.get("coils"),
                       plant_file=opts.get("plant_file"))
    sample = _time(opts.get("Ts"), name="--Ts")
    if opts.get("emulate") and sample is None:
        raise ParameterError("--emulate runs a continuous design at --Ts: give --Ts")
    discrete = None if sample is None else not opts.get("emulate")
    where = {"position": length(at, name="--at") if at else None, "Ts": sample,
             "discrete": discrete}
    # a design point the position sensor cannot see (maglab.sim.setpoints)
    seen = [] if where["position"] is None else setpoint_warnings(plant, [where["position"]])
    if method in NONLINEAR_CONTROLLER_NAMES:  # issue 19 (maglab.experiments.nonlinear_designs)
        result = nonlinear_design_result(method, plant, position=where["position"], Ts=sample,
                                         save=opts.get("save"), solver=opts.get("solver"))
        # a nonlinear law has no linear loop to judge
        result["warnings"] = result.get("warnings", []) + seen
        return result
    overrides = _overrides(method, plant, opts)
    name = _ALIASES.get(method, method)
    if opts.get("horizon") is not None:  # the QP's size before it is built (maglab.limits)
        from maglab.limits import check_mpc

        check_mpc(horizon=opts["horizon"], control_horizon=opts.get("control_horizon"),
                  states=len(plant.states) + 1, inputs=len(plant.inputs),
                  what=f"design {method}")
    if method in _ESTIMATORS:
        obj = design_estimator(name, plant, **where, **overrides)
    else:
        obj = design_controller(name, plant, **where, **overrides)
    plant_options = {k: opts[k] for k in ("model", "coils") if opts.get(k) is not None}
    result = _describe(method, plant, obj, plant_options)
    result["warnings"] = design_warnings(obj, margins=result.get("margins"),
                                         estimator=method in _ESTIMATORS)
    result["warnings"] += seen
    result["saved"] = _save(obj, opts.get("save"), method=method, plant=plant,
                            plant_options=plant_options)
    return result


def _describe(method: str, plant, obj, plant_options: dict) -> dict:
    """The JSON of a design: its model, operating point, gains, poles and margins."""
    from maglab import control
    from maglab.experiments.designs import design_poles

    dm = obj.model
    base = {
        "method": method, "plant": plant.name, "plant_options": plant_options,
        "operating_point": dm.op.as_dict() if dm.op is not None else None,
        "domain": "continuous" if dm.dt is None else "discrete",
        "model": {
            "A": matrix_rows(dm.A), "B": matrix_rows(dm.B),
            "C": matrix_rows(dm.C), "D": matrix_rows(dm.D),
            "states": list(dm.state_names), "inputs": list(dm.input_names),
            "outputs": list(dm.output_names),
        },
        "Ts": obj.Ts, "K": None, "L": None, "margins": None,
        "closed_loop_poles": complex_pairs(design_poles(obj)),
    }
    if method in _ESTIMATORS:
        base.update({"needs": "output", "L": matrix_rows(obj.L),
                     "observer_poles": base["closed_loop_poles"]})
        return base
    base.update({"u_min": np.asarray(obj.u_min).tolist(),
                 "u_max": np.asarray(obj.u_max).tolist(), "needs": obj.needs})
    if method == "mpc":
        lq = control.StateFeedback(model=obj.model, K=obj.K_terminal, Ts=obj.Ts, method="lq")
        base.update({"K": matrix_rows(obj.K_terminal), "P_terminal": matrix_rows(obj.P_terminal),
                     "margins": control.stability_margins(lq), "horizon": obj.horizon,
                     "control_horizon": obj.control_horizon, "solver": obj.solver,
                     "x_min": np.asarray(obj.x_min).tolist(),
                     "x_max": np.asarray(obj.x_max).tolist()})
        return base
    base["margins"] = control.stability_margins(obj)
    if isinstance(obj, control.StateFeedback | control.LQIController | control.Compensator):
        base["K"] = matrix_rows(obj.K)
    if isinstance(obj, control.StateFeedback):
        base.update({"N": obj.N.tolist(), "Nx": obj.Nx.tolist(), "Nu": obj.Nu.tolist(),
                     "tracking": obj.tracking})
    if isinstance(obj, control.LQIController):
        base.update({"Kx": matrix_rows(obj.Kx), "Ki": obj.Ki.tolist(),
                     "integrator": obj.integrator,
                     "integrator_convention": "xi' = r - y (integrator last in K)"})
    if isinstance(obj, control.Compensator):
        base.update({"L": matrix_rows(obj.L), "integral": obj.integral,
                     "observer_form": obj.observer_form,
                     "observer_poles": complex_pairs(obj.observer_poles)})
    if isinstance(obj, control.RSTController):
        bound, w = obj.min_robustness_bound()
        base.update({k: getattr(obj, k).tolist() for k in ("R", "S", "T", "A", "Bq", "Am", "A0",
                                                             "Ag")})
        base.update({"Km": obj.Km, "polynomials_in": "q = z^-1, ascending powers",
                     "robustness_bound": {"min": bound, "frequency": w}})
    if isinstance(obj, control.PID):
        base.update(_pid_fields(plant, obj))
    if dm.dt is None and obj.Ts is not None:  # a continuous design run at Ts: the sampled loop
        base["implemented_closed_loop_poles"] = complex_pairs(control.closed_loop_poles(obj))
    return base


def _pid_fields(plant, ctrl) -> dict:
    from maglab import control

    out = {"kp": ctrl.kp, "ki": ctrl.ki, "kd": ctrl.kd, "tf": ctrl.tf,
           "anti_windup": ctrl.anti_windup,
           "form": "scheduled" if isinstance(ctrl, control.ScheduledPID) else (
               ctrl.design.get("form", "parallel") if getattr(ctrl, "design", None)
               else "parallel")}
    if isinstance(ctrl, control.ScheduledPID):
        out["schedule"] = ctrl.schedule.as_dict()
    # the Hurwitz test of the continuous loop (seed 000 eqs 6.9-6.16) at the operating point
    lin = ctrl.model if ctrl.model.dt is None else linearize(
        plant, ctrl.model.op, outputs=tuple(ctrl.model.output_names))
    out["stabilizes_continuous"] = control.stabilizes(lin, ctrl.kp, ctrl.ki, ctrl.kd,
                                                      tf=ctrl.tf)
    return out


def _save(obj, path, *, method: str, plant, plant_options: dict) -> str | None:
    if path is None:
        return None
    from maglab.control.io import save_controller, save_estimator

    writer = save_estimator if method in _ESTIMATORS else save_controller
    return str(writer(obj, path, plant=plant.name, plant_options=plant_options))


# ---------------------------------------------------------------------------- tables
def _fmt(v) -> str:
    return "-" if v is None else f"{v:.6g}"


def _print(console, r: dict) -> None:
    t = TextTable(f"{r['method']} on {r['plant']} ({r['domain']}"
                  + (f", Ts = {r['Ts'] * 1e3:g} ms" if r.get("Ts") else "") + ")")
    t.add_column("quantity")
    t.add_column("value", wrap=True)
    for key in ("K", "L", "N", "kp", "ki", "kd", "R", "S", "T", "P_terminal"):
        if r.get(key) is None:
            continue
        v = r[key]
        if isinstance(v, list):
            rows = v if v and isinstance(v[0], list) else [v]
            text = "\n".join("[" + ", ".join(_fmt(x) for x in row) + "]" for row in rows)
        else:
            text = _fmt(v)
        t.add_row(key, text)
    poles = ", ".join(
        _fmt(re) if abs(im) < 1e-12 else f"{re:.5g}{im:+.5g}j" for re, im in r["closed_loop_poles"]
    )
    t.add_row("closed-loop poles", poles)
    mg = r.get("margins")
    if mg:
        t.add_row("gain margin", f"{_fmt(mg['gain_margin'])} ({_fmt(mg['gain_margin_db'])} dB)")
        t.add_row("phase margin", f"{_fmt(mg['phase_margin_deg'])} deg")
    if r.get("saved"):
        t.add_row("saved", str(Path(r["saved"])))
    print_table(console, t)
