"""Saving a design to TOML and rebuilding the runtime object from the file.

The file holds everything the runtime needs, in SI, so loading does not re-run the design::

    method = "lqi"            # design method
    class = "LQIController"   # runtime class
    Ts = 0.001                # sampling period [s] (absent: continuous)
    plant = "inteco-rig"      # preset, with [plant_options] (model, coils) when given
    u_min = [0.0]
    u_max = [1.0]
    [model]                   # the design model: A, B, C, D, dt, names, units
    [model.op]                # its operating point: x, u, names, plant
    [gains]                   # K, L, PID gains, RST polynomials, ...
    [design]                  # the design options, for the record

Designs made by other modules (``mpc``, and the ``luenberger``/``kalman`` estimators) are
stored with their design options and rebuilt through their design functions.
"""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from maglab.control.base import ControllerBase
from maglab.control.compensator import Compensator
from maglab.control.lqi import LQIController
from maglab.control.pid import PID, _attach_poles
from maglab.control.rst import RSTController
from maglab.control.schedule import GainSchedule, ScheduledPID
from maglab.control.state_feedback import StateFeedback
from maglab.errors import DataFormatError, ParameterError
from maglab.linear import LinearModel, OperatingPoint

__all__ = [
    "controller_from_dict",
    "controller_to_dict",
    "load_controller",
    "model_from_dict",
    "model_to_dict",
    "save_controller",
    "save_design",
]


def _plain(obj):
    """Numpy values to plain Python, ``None`` entries of tables dropped (TOML has no null)."""
    if isinstance(obj, dict):
        return {str(k): _plain(v) for k, v in obj.items() if v is not None}
    if isinstance(obj, np.ndarray):
        return _plain(obj.tolist())
    if isinstance(obj, list | tuple):
        return [_plain(v) for v in obj]
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, complex):
        return [obj.real, obj.imag]
    return obj


def model_to_dict(model: LinearModel) -> dict:
    """A :class:`LinearModel` (with its operating point) as plain data."""
    out = {
        "A": model.A.tolist(), "B": model.B.tolist(), "C": model.C.tolist(),
        "D": model.D.tolist(), "dt": model.dt,
        "state_names": list(model.state_names), "input_names": list(model.input_names),
        "output_names": list(model.output_names), "state_units": list(model.state_units),
        "input_units": list(model.input_units), "output_units": list(model.output_units),
    }
    if model.op is not None:
        op = model.op
        out["op"] = {"x": op.x.tolist(), "u": op.u.tolist(), "plant": op.plant,
                     "state_names": list(op.state_names), "input_names": list(op.input_names),
                     "targets": {k: float(v) for k, v in op.targets.items()}}
    return out


def _matrix(d: dict, key: str, rows: int | None = None) -> np.ndarray:
    a = np.asarray(d[key], dtype=float)
    if a.ndim == 1 and a.size == 0:
        a = a.reshape(rows or 0, 0)
    return a


def model_from_dict(d: dict) -> LinearModel:
    """Inverse of :func:`model_to_dict`."""
    try:
        A = _matrix(d, "A")
        n = A.shape[0]
        op = None
        if "op" in d:
            o = d["op"]
            op = OperatingPoint(x=o["x"], u=o["u"], plant=o["plant"],
                                state_names=tuple(o["state_names"]),
                                input_names=tuple(o["input_names"]),
                                targets=dict(o.get("targets", {})))
        return LinearModel(
            A=A, B=_matrix(d, "B", n), C=_matrix(d, "C"), D=_matrix(d, "D"), dt=d.get("dt"),
            state_names=tuple(d["state_names"]), input_names=tuple(d["input_names"]),
            output_names=tuple(d["output_names"]),
            state_units=tuple(d.get("state_units", ("",) * n)),
            input_units=tuple(d["input_units"]) if "input_units" in d else None,
            output_units=tuple(d["output_units"]) if "output_units" in d else None,
            op=op,
        )
    except KeyError as exc:
        raise DataFormatError(f"controller file: the [model] table lacks {exc}") from None


def _gains(ctrl) -> dict:
    if isinstance(ctrl, StateFeedback):
        return {"K": ctrl.K, "Nx": ctrl.Nx, "Nu": ctrl.Nu, "N": ctrl.N}
    if isinstance(ctrl, LQIController):
        return {"K": ctrl.K, "integrator": ctrl.integrator, "anti_windup": ctrl.anti_windup}
    if isinstance(ctrl, PID):
        g = {"kp": ctrl.kp, "ki": ctrl.ki, "kd": ctrl.kd, "tf": ctrl.tf, "b": ctrl.b,
             "c": ctrl.c, "anti_windup": ctrl.anti_windup, "tt": ctrl.tt}
        if isinstance(ctrl, ScheduledPID):
            g["schedule"] = ctrl.schedule.as_dict()
            g["variable"] = ctrl.variable
        return g
    if isinstance(ctrl, Compensator):
        return {"K": ctrl.K, "L": ctrl.L, "integral": ctrl.integral,
                "integrator": ctrl.integrator, "observer_form": ctrl.observer_form}
    if isinstance(ctrl, RSTController):
        return {k: getattr(ctrl, k) for k in ("R", "S", "T", "A", "Bq", "Am", "A0", "Ag")}
    raise ParameterError(f"save_controller: cannot save a {type(ctrl).__name__}")


def controller_to_dict(ctrl: ControllerBase, *, plant: str | None = None,
                       plant_options: dict | None = None) -> dict:
    """The TOML-ready content of a maglab runtime controller (see the module docstring)."""
    if plant is None and ctrl.model.op is not None:
        plant = ctrl.model.op.plant
    return _plain({
        "method": ctrl.method,
        "class": type(ctrl).__name__,
        "Ts": ctrl.Ts,
        "plant": plant,
        "plant_options": plant_options or None,
        "u_min": ctrl.u_min, "u_max": ctrl.u_max,
        "model": model_to_dict(ctrl.model),
        "gains": _gains(ctrl),
        "design": getattr(ctrl, "design", None) or None,
    })


def _bounds(d: dict):
    lo = d.get("u_min")
    hi = d.get("u_max")
    return (None if lo is None else np.asarray(lo, dtype=float),
            None if hi is None else np.asarray(hi, dtype=float))


def controller_from_dict(d: dict):
    """Rebuild the runtime object from :func:`controller_to_dict`'s content (or a file's)."""
    try:
        cls, method = d["class"], d["method"]
    except KeyError as exc:
        raise DataFormatError(f"controller file: missing key {exc}") from None
    model = model_from_dict(d["model"])
    g = d.get("gains", {})
    Ts = d.get("Ts")
    u_min, u_max = _bounds(d)
    design = d.get("design", {})
    if cls == "StateFeedback":
        return StateFeedback(model=model, K=g["K"], Ts=Ts, method=method, Nx=g.get("Nx"),
                             Nu=g.get("Nu"), u_min=u_min, u_max=u_max, design=design)
    if cls == "LQIController":
        return LQIController(model=model, K=g["K"], Ts=Ts, integrator=g["integrator"],
                             anti_windup=g.get("anti_windup", "none"), u_min=u_min,
                             u_max=u_max, method=method, design=design)
    if cls in ("PID", "ScheduledPID"):
        common = dict(model=model, Ts=Ts, tf=g.get("tf", 0.0), b=g.get("b", 1.0),
                      c=g.get("c", 0.0), anti_windup=g.get("anti_windup", "conditional"),
                      tt=g.get("tt"), u_min=u_min, u_max=u_max, design=design)
        if cls == "PID":
            ctrl = PID(kp=g["kp"], ki=g["ki"], kd=g["kd"], method=method, **common)
        else:
            s = g["schedule"]
            schedule = GainSchedule(z=s["z"], kp=s["kp"], ki=s["ki"], kd=s["kd"],
                                    method=s.get("method", "linear"))
            ctrl = ScheduledPID(schedule=schedule, variable=g.get("variable", "measurement"),
                                method=method, **common)
        _attach_poles(ctrl, model)
        return ctrl
    if cls == "Compensator":
        return Compensator(model=model, K=g["K"], L=g["L"], Ts=Ts, integral=g["integral"],
                           integrator=g.get("integrator", "euler"),
                           observer_form=g.get("observer_form", "predictor"), u_min=u_min,
                           u_max=u_max, design=design)
    if cls == "RSTController":
        return RSTController(model=model, u_min=u_min, u_max=u_max, design=design,
                             **{k: g[k] for k in ("R", "S", "T", "A", "Bq", "Am", "A0", "Ag")})
    if method == "mpc":
        from maglab.control.mpc import design_mpc

        opts = {k: (np.asarray(v, dtype=float) if isinstance(v, list) else v)
                for k, v in design.items()}
        return design_mpc(model, Ts=Ts, **opts)
    if method in ("luenberger", "kalman"):
        from maglab import estimation

        opts = {k: (np.asarray(v, dtype=float) if isinstance(v, list) else v)
                for k, v in design.items()}
        if "poles" in opts:  # stored as [re, im] pairs
            pairs = np.asarray(opts["poles"], dtype=float).reshape(-1, 2)
            opts["poles"] = pairs[:, 0] + 1j * pairs[:, 1]
        return getattr(estimation, method)(model, **opts)
    raise DataFormatError(f"controller file: unknown controller class {cls!r} ({method})")


def save_design(content: dict, path) -> Path:
    """Write already-plain design content (e.g. :func:`controller_to_dict`'s) as TOML."""
    import tomli_w

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("wb") as fh:
        tomli_w.dump(_plain(content), fh)
    return path


def save_controller(ctrl: ControllerBase, path, *, plant: str | None = None,
                    plant_options: dict | None = None) -> Path:
    """Write ``ctrl`` to ``path`` (TOML); :func:`load_controller` rebuilds it."""
    return save_design(controller_to_dict(ctrl, plant=plant, plant_options=plant_options),
                       path)


def load_controller(path):
    """The runtime controller (or estimator) saved in the TOML file ``path``."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            content = tomllib.load(fh)
    except FileNotFoundError:
        raise DataFormatError(f"load_controller: no such file {str(path)!r}") from None
    except tomllib.TOMLDecodeError as exc:
        raise DataFormatError(f"load_controller: {str(path)!r} is not valid TOML ({exc})") from None
    return controller_from_dict(content)
