"""The standard designs of each rig, by name: what ``maglab simulate`` and ``maglab compare``
run when given a controller or estimator name.

Inteco presets: the designs that ran on the real rig (``../shared/data/inteco-mls/README.md``):
Bryson's rule ``Q = diag(25000, 0, 0.16)``, ``R = 0.5`` for LQR, LQR tracking and MPC; LQI with
integral weight ``1e7``; ``pid(-150, -4000, -8)`` (MATLAB's parallel form) with conditional
anti-windup; the spline gain schedule; Luenberger poles ``[-500, -400, -400]`` and the Kalman
filter ``G = [[0,0],[1,0],[0,1]]``, ``Q = diag(10, 10)``, ``R = diag(7.254756e-10,
4.207942e-05)`` on outputs ``z, I1``; MPC with horizons 100 / 10 and Table 7 bounds; Ts = 1 ms.

AGH preset: the thesis's designs (seed 000 chapter 6) converted to SI: LQ weights
``W = diag(2, 1, 1)``, ``R = 80`` in mm and ms become ``Q = diag(2e6, 1, 1)``, ``R = 80``
(the integrator state, mm ms, weight 1e12); PID ``kp = 0.45, ki = 4, kd = 0.008`` of
section 6.1 read as V/mm, V/(mm s) and V s/mm, i.e. ``(-450, -4000, -8)`` in SI with maglab's
error ``r - y`` (the reading under which they stabilize the linear model; see the control
tests); RST with all four poles at 0.9 and observer poles 0.8
(section 6.4: the widest zone); compensator observer poles 0.5, 0.55, 0.6; Ts = 2 ms.

Manna preset: seed 003's pole placement (-25, -4.033 +- 2.955j), LQR case 3.

MagnetoShield preset (AutomationShield): the PID of its ``MagnetoShield_PID.ino`` example,
``KP = 3.5`` V/mm, ``TI = 0.6`` s, ``TD = 0.025`` s, i.e. ``(-3500, -5833, -87.5)`` in SI with
maglab's error ``r - y`` (more voltage lifts the magnet); the LQ weights are ours
(Bryson's rule: 1 mm, 1 m/s, 32 mA, 1 V; faster closed loops chatter on the 8-bit D/A at this
period), as are the poles and the Kalman filter's noise model (position noise of one 10-bit
step, ~10 um; current 0.1 mA); at 14.5 mm,
the middle of the travel, Ts = 3.25 ms (the project's identification experiments).

Platen preset (seed 002): the LQR of ``Q = diag(100, 1, 1, 1, 1, 1)``, ``R = I4`` at a 60 mm gap
(LQR and LQR tracking only; the other methods are single-input designs).

Every design is made at the operating point ``position`` on the linearization, with the
plant's input bounds. These are the defaults of every design maglab makes by name: ``maglab
simulate --controller NAME``, ``maglab design NAME PRESET`` (which adds explicit overrides on
top, e.g. ``--Q``) and the rig, campaign and export layers all call :func:`design_controller`
and :func:`design_estimator`; the command line holds no design defaults of its own.

Domains: the standard designs are those that ran on the rigs: LQR, LQR tracking, LQI, pole
placement and PID are continuous designs run at ``Ts`` (the seed 001 rig ran MATLAB's
``lqr``/``lqi`` that way), as are the Luenberger observer and the Kalman filter; RST and MPC
are discrete; the compensator is discrete when its observer poles are given in the z-plane
(the AGH rig) and continuous otherwise. ``discrete=True`` discretizes the linearization (ZOH)
and designs in the z-plane instead (standard s-plane poles mapped by ``z = exp(s Ts)``);
``discrete=False`` designs in continuous time and runs at ``Ts``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from maglab.errors import ParameterError
from maglab.experiments.nonlinear_designs import NONLINEAR_CONTROLLER_NAMES
from maglab.linear import equilibrium, linearize
from maglab.plants.platen import PlatenParams

__all__ = [
    "default_reference",
    "default_estimator",
    "CONTROLLER_NAMES",
    "CONTROLLER_OPTIONS",
    "ESTIMATOR_NAMES",
    "ESTIMATOR_OPTIONS",
    "Recipe",
    "design_controller",
    "design_estimator",
    "design_poles",
    "family_name",
    "recipe_for",
    "register_recipe",
]

CONTROLLER_NAMES = ("pid", "pid-antiwindup", "pid-scheduled", "place", "lqr", "lqr-tracking",
                    "lqi", "compensator", "rst", "mpc") + NONLINEAR_CONTROLLER_NAMES
ESTIMATOR_NAMES = ("none", "low-pass", "diff", "luenberger", "kf", "ekf", "ukf")

_BOUNDS = ("u_min", "u_max", "outputs", "targets")
#: Explicit overrides each controller design takes on top of its standard values (SI).
CONTROLLER_OPTIONS: dict[str, tuple[str, ...]] = {
    "pid": ("kp", "ki", "kd", "ti", "td", "tf", "anti_windup", "schedule", *_BOUNDS),
    "pid-antiwindup": ("kp", "ki", "kd", "ti", "td", "tf", "anti_windup", "schedule",
                       *_BOUNDS),
    "pid-scheduled": ("tf", "anti_windup", "schedule", *_BOUNDS),
    "place": ("poles", *_BOUNDS),
    "lqr": ("Q", "R", *_BOUNDS),
    "lqr-tracking": ("Q", "R", *_BOUNDS),
    "lqi": ("Q", "R", "integral_weight", "integrator", "anti_windup", *_BOUNDS),
    "compensator": ("Q", "R", "integral", "integral_weight", "observer_poles", "integrator",
                    "observer_form", *_BOUNDS),
    "rst": ("poles", "observer_poles", "disturbance", "frequency", *_BOUNDS),
    "mpc": ("Q", "R", "horizon", "control_horizon", "x_min", "x_max", "solver", *_BOUNDS),
}
#: Explicit overrides each estimator design takes (``Q``, ``R``: the Luenberger observer's
#: Riccati weights; ``Qn``, ``Rn``, ``G``: the Kalman filters' noise model).
ESTIMATOR_OPTIONS: dict[str, tuple[str, ...]] = {
    "none": (), "low-pass": ("outputs", "targets"), "diff": ("outputs", "targets"),
    "luenberger": ("poles", "Q", "R", "outputs", "targets"),
    "kf": ("Qn", "Rn", "G", "outputs", "targets"),
    "ekf": ("Qn", "Rn", "G"), "ukf": ("Qn", "Rn", "G"),
}


@dataclass(frozen=True)
class Recipe:
    """Design defaults of one rig family (SI), and which standard designs it has.

    ``controllers`` / ``estimators``: the standard design names that apply (the platen's
    four-input model has no single-input designs); ``gain_schedule``: the family has the rig's
    PID gain schedules (``pid-scheduled``, ``schedule=``); ``mpc_table7``: its MPC bounds are
    seed 001's Table 7 rather than the plant's input bounds; ``output_estimator``: the
    estimator the rig paired with its output-feedback designs (PID, compensator, RST): the
    Inteco runs used the Kalman filter under every controller, the AGH rig read the sensors.
    ``reference``: the family's standard test reference (a name of
    :func:`maglab.sim.reference_by_name`); ``None``: a constant set point at ``position``.
    """

    family: str
    position: float
    Ts: float
    Q: tuple
    R: float
    integral_weight: float
    pid: tuple[float, float, float]
    place_poles: tuple
    observer_poles: tuple
    kf_G: tuple
    kf_Qn: tuple
    kf_Rn: tuple
    rst_poles: tuple
    rst_observer: tuple
    compensator_observer: tuple
    mpc_horizon: int
    mpc_control_horizon: int | None
    controllers: tuple[str, ...] = CONTROLLER_NAMES
    estimators: tuple[str, ...] = ESTIMATOR_NAMES
    gain_schedule: bool = False
    mpc_table7: bool = False
    output_estimator: str = "none"
    reference: str | None = None


_INTECO = Recipe(
    family="inteco", position=0.010, Ts=1e-3, Q=(25000.0, 0.0, 0.16), R=0.5,
    integral_weight=1e7, pid=(-150.0, -4000.0, -8.0), place_poles=(-40.0, -45.0, -50.0),
    observer_poles=(-500.0, -400.0, -400.0), kf_G=((0, 0), (1, 0), (0, 1)), kf_Qn=(10.0, 10.0),
    kf_Rn=(7.254756e-10, 4.207942e-05), rst_poles=(0.97, 0.97, 0.97, 0.97),
    rst_observer=(0.9, 0.9), compensator_observer=(-500.0, -400.0, -400.0), mpc_horizon=100,
    mpc_control_horizon=10, gain_schedule=True, mpc_table7=True, output_estimator="kf",
    reference="stairs",  # the rig's multisteps_stairs logs
)
_AGH = Recipe(
    family="agh", position=0.015, Ts=2e-3, Q=(2e6, 1.0, 1.0), R=80.0, integral_weight=1e12,
    pid=(-450.0, -4000.0, -8.0),
    place_poles=(-30.0, -35.0, -150.0), observer_poles=(-300.0, -250.0, -200.0),
    kf_G=((0, 0), (1, 0), (0, 1)), kf_Qn=(10.0, 10.0), kf_Rn=(1e-10, 1e-3),
    rst_poles=(0.9, 0.9, 0.9, 0.9), rst_observer=(0.8, 0.8),
    compensator_observer=(0.5, 0.55, 0.6), mpc_horizon=50, mpc_control_horizon=10,
    # seed 000's test (Fig 6.3): the square wave about the design point, after 1 s there; the
    # Inteco rig's stairs (about 10 mm, 5 mm off it) left the RST, started 5 mm from its
    # design point, limit-cycling at the coil
    reference="agh-square",
)
_MANNA = Recipe(
    family="manna", position=0.5, Ts=1e-3, Q=(0.1, 100.0, 1.0), R=0.1, integral_weight=100.0,
    pid=(-200.0, -400.0, -40.0), place_poles=(-25.0, -4.033 + 2.955j, -4.033 - 2.955j),
    observer_poles=(-60.0, -50.0, -40.0), kf_G=((1, 0), (0, 0), (0, 1)), kf_Qn=(1.0, 1.0),
    kf_Rn=(1e-8, 1e-6), rst_poles=(0.99, 0.99, 0.99, 0.99), rst_observer=(0.95, 0.95),
    compensator_observer=(-60.0, -50.0, -40.0), mpc_horizon=50, mpc_control_horizon=10,
)

_MAGNETOSHIELD = Recipe(
    family="magnetoshield", position=0.0145, Ts=3.25e-3, Q=(1e6, 1.0, 1e3), R=1.0,
    integral_weight=1e9, pid=(-3500.0, -3500.0 / 0.6, -3500.0 * 0.025),
    place_poles=(-60.0, -70.0, -550.0), observer_poles=(-400.0, -350.0, -300.0),
    kf_G=((0, 0), (1, 0), (0, 1)), kf_Qn=(1.0, 1e-4), kf_Rn=(1e-10, 1e-8),
    rst_poles=(0.85, 0.85, 0.85, 0.85), rst_observer=(0.5, 0.5),
    compensator_observer=(0.3, 0.35, 0.4), mpc_horizon=40, mpc_control_horizon=10,
    reference="shield-stairs",  # AutomationShield's MagnetoShield_PID.ino
)


_PLATEN = Recipe(
    family="platen", position=0.060, Ts=1e-3, Q=(100.0, 1.0, 1.0, 1.0, 1.0, 1.0), R=1.0,
    integral_weight=100.0, pid=(0.0, 0.0, 0.0), place_poles=(), observer_poles=(),
    kf_G=(), kf_Qn=(), kf_Rn=(), rst_poles=(), rst_observer=(), compensator_observer=(),
    mpc_horizon=20, mpc_control_horizon=None, controllers=("lqr", "lqr-tracking"),
    estimators=("none",),
)


#: The design defaults by plant family name.
RECIPES: dict[str, Recipe] = {r.family: r for r in (_INTECO, _AGH, _MANNA, _MAGNETOSHIELD,
                                                    _PLATEN)}


def register_recipe(recipe: Recipe) -> None:
    """Give a plant family (e.g. a user's own, registered with
    :func:`maglab.plants.registry.register_family`) standard designs: ``maglab design NAME``,
    ``maglab simulate --controller NAME`` then work on its plants. A family with a recipe
    already is an error (no silent replacement of a rig's designs)."""
    from maglab.plants.registry import family_names

    if not isinstance(recipe, Recipe):
        raise ParameterError(f"register_recipe takes a Recipe, got {type(recipe).__name__}")
    if recipe.family in RECIPES:
        raise ParameterError(f"the {recipe.family!r} family has standard designs already")
    if recipe.family not in family_names():
        raise ParameterError(f"no plant family {recipe.family!r} is registered (known: "
                             f"{', '.join(family_names())}); register_family first")
    RECIPES[recipe.family] = recipe

#: Until every plant carries its family record (``plant.family``, the plant layer's registry),
#: the family of a built-in plant is read from its parameter type: the preset-file kinds
#: (:func:`maglab.plants.preset_file.plant_kind`) and the platen, which has no preset-file kind.
#: This is the one place that does so.
_FAMILY_OF_PARAMS = {PlatenParams: "platen"}


def family_name(plant) -> str:
    """The name of ``plant``'s family (``"inteco"``, ``"agh"``, ``"manna"``, ``"platen"``...):
    ``plant.family`` (a name, or a record with ``.name``) when the plant has one, else the
    preset-file kind of its parameters. A plant of no known family raises
    :class:`~maglab.errors.ParameterError` naming what it is."""
    family = getattr(plant, "family", None)
    if family is not None:
        return str(getattr(family, "name", family))
    params = getattr(plant, "params", None)
    if type(params) in _FAMILY_OF_PARAMS:
        return _FAMILY_OF_PARAMS[type(params)]
    from maglab.plants.preset_file import plant_kind

    try:
        return plant_kind(plant)
    except ParameterError:
        raise ParameterError(
            f"{getattr(plant, 'name', plant)!r}: a {type(plant).__name__} belongs to no known "
            f"plant family; known families with standard designs: {', '.join(RECIPES)}"
        ) from None


def recipe_for(plant) -> Recipe:
    """The design defaults of ``plant``'s family; an unknown family is an error (no fallback)."""
    family = family_name(plant)
    try:
        return RECIPES[family]
    except KeyError:
        raise ParameterError(
            f"{plant.name}: no standard designs for the {family!r} family (known: "
            f"{', '.join(RECIPES)}); design one with maglab.control and pass it to simulate()"
        ) from None


def default_reference(plant) -> str:
    """The reference a run of ``plant`` takes when none is named: its family's standard test
    (``Recipe.reference``), else a constant set point at the family's design position."""
    rec = recipe_for(plant)
    return rec.reference if rec.reference is not None else f"{rec.position * 1e3:g}mm"


def default_estimator(plant, preferred: str = "kf") -> str:
    """``preferred`` when ``plant``'s family has it as a standard estimator, else the
    family's first (the platen's model has only ``"none"``)."""
    rec = recipe_for(plant)
    return preferred if preferred in rec.estimators else rec.estimators[0]


def design_poles(design) -> np.ndarray:
    """The poles of a design, in its design domain: a controller's closed-loop poles, an
    estimator's error poles (``poles`` on both)."""
    return np.asarray(design.poles)


def _check_options(kind: str, name: str, options: Mapping, allowed: Mapping) -> None:
    unknown = sorted(set(options) - set(allowed[name]))
    if unknown:
        raise ParameterError(
            f"{kind} {name!r}: option {unknown[0]!r} does not apply; it takes "
            f"{', '.join(allowed[name]) or 'no options'}"
        )


def _models(plant, position, *, targets=None, outputs=None):
    """``(model, full)``: the linearization on the plant's default outputs (``outputs`` when
    given) and on all its outputs, at the operating point ``position``."""
    op = equilibrium(plant, position=position, **dict(targets or {}))
    model = linearize(plant, op, outputs=None if outputs is None else tuple(outputs))
    full = model if outputs is not None else linearize(
        plant, op, outputs=[s.name for s in plant.outputs])
    return model, full


def _z_plane(poles) -> bool:
    return len(poles) > 0 and all(abs(p) < 1 for p in poles)


def _standard_poles(poles, *, discrete: bool, Ts: float) -> list:
    """The recipe's poles in the design's domain (s -> z by exp(s Ts), z -> s by log(z) / Ts)."""
    if discrete and not _z_plane(poles):
        return [complex(np.exp(p * Ts)) if np.iscomplex(p) else math.exp(p * Ts)
                for p in poles]
    if not discrete and _z_plane(poles):
        return [complex(np.log(p) / Ts) if np.iscomplex(p) else math.log(p) / Ts
                for p in poles]
    return list(poles)


def _weight(value) -> np.ndarray:
    """A weight given as its diagonal ``(n,)`` or as a matrix ``(n, n)``."""
    a = np.asarray(value, dtype=float)
    return np.diag(a) if a.ndim == 1 else a


def _domain(model, Ts: float, discrete: bool):
    """``(design model, Ts to pass)``: the ZOH model (its ``dt`` is the period) or the
    continuous model run at ``Ts``."""
    return (model.discretize(Ts), None) if discrete else (model, Ts)


def design_controller(name: str, plant, *, position: float | None = None,
                      Ts: float | None = None, discrete: bool | None = None, **options):
    """The runtime controller ``name`` (one of :data:`CONTROLLER_NAMES`) for ``plant``.

    Parameters
    ----------
    name : str
    plant : a plant of a family with standard designs (:func:`recipe_for`)
    position : operating point [m] (default the family's)
    Ts : sampling period [s] (default the family's)
    discrete : None (the standard domain), True (z-plane design on the ZOH model) or False
        (continuous design run at ``Ts``); see the module docstring.
    **options
        Explicit overrides of the standard design (:data:`CONTROLLER_OPTIONS`), SI: ``Q`` (its
        diagonal or the matrix), ``R``, ``integral_weight``, ``poles``, ``observer_poles``,
        ``kp``/``ki``/``kd`` (or ``ti``/``td``), ``tf``, ``anti_windup``, ``schedule``
        (``"rig"``, ``"table6"``), ``integrator``, ``integral``, ``observer_form``,
        ``disturbance``, ``frequency`` [rad/s], ``horizon``, ``control_horizon``, ``x_min``,
        ``x_max``, ``u_min``, ``u_max`` ``(m,)``, ``outputs`` (measured output names),
        ``targets`` (more equilibrium targets, e.g. ``{"I2": 0.3}``).
    """
    from maglab import control as c

    if name not in CONTROLLER_NAMES:
        raise ParameterError(
            f"unknown controller {name!r}; allowed: {', '.join(CONTROLLER_NAMES)} or a saved "
            "design file (.toml)"
        )
    if name in NONLINEAR_CONTROLLER_NAMES:  # issue 19: maglab.experiments.nonlinear_designs
        from maglab.experiments.nonlinear_designs import design_nonlinear

        extra = {k: v for k, v in options.items() if v is not None}
        solver = extra.pop("solver", None) if name == "nmpc" else None
        if extra:
            raise ParameterError(f"{name}: takes no design options here (got "
                                 f"{', '.join(sorted(extra))}; nmpc takes solver)")
        return design_nonlinear(name, plant, position=position, Ts=Ts, solver=solver)
    _check_options("controller", name, options, CONTROLLER_OPTIONS)
    rec = recipe_for(plant)
    if name not in rec.controllers:
        raise ParameterError(f"{name}: not available for the {rec.family}; use "
                             f"{' or '.join(rec.controllers)}")
    o = {k: v for k, v in options.items() if v is not None}
    position = rec.position if position is None else position
    Ts = rec.Ts if Ts is None else Ts
    model, full = _models(plant, position, targets=o.get("targets"), outputs=o.get("outputs"))
    lo, hi = plant.input_bounds
    m = model.n_inputs
    bounds = {"u_min": np.broadcast_to(o.get("u_min", lo), (m,)).astype(float),
              "u_max": np.broadcast_to(o.get("u_max", hi), (m,)).astype(float)}
    Q = _weight(o.get("Q", rec.Q))
    R = o.get("R", rec.R)
    uses_q = name in ("lqr", "lqr-tracking", "lqi", "compensator", "mpc")
    if uses_q and "Q" not in o and len(rec.Q) != model.n_states:
        raise ParameterError(
            f"{name}: the {rec.family} family's standard Q = diag{tuple(rec.Q)} weights "
            f"{len(rec.Q)} states, but this model has {model.n_states} "
            f"({', '.join(model.state_names)}); give Q (and R) for it"
        )
    if name.startswith("pid"):
        return _pid(name, model, rec, o, Ts=Ts, discrete=bool(discrete), bounds=bounds)
    if name == "rst":
        if discrete is False:
            raise ParameterError("rst is a discrete design; it cannot be designed in "
                                 "continuous time")
        return c.rst(model.discretize(Ts), poles=list(o.get("poles", rec.rst_poles)),
                     observer_poles=list(o.get("observer_poles", rec.rst_observer)),
                     disturbance=o.get("disturbance", "constant"), frequency=o.get("frequency"),
                     **bounds)
    if name == "mpc":
        if discrete is False:
            raise ParameterError("mpc is a discrete design; it cannot be designed in "
                                 "continuous time")
        kwargs = c.table7_constraints(model) if rec.mpc_table7 else dict(bounds)
        if "u_min" in o or "u_max" in o:
            kwargs.update(bounds)
        for key in ("x_min", "x_max", "solver"):
            if key in o:
                kwargs[key] = o[key]
        return c.design_mpc(model, Ts=Ts, horizon=int(o.get("horizon", rec.mpc_horizon)),
                            control_horizon=o.get("control_horizon", rec.mpc_control_horizon),
                            Q=Q, R=R, **kwargs)
    if name == "compensator":
        # LQ with integration and an observer on the measured outputs (seed 000 section 6.3)
        base = model if "outputs" in o else full
        standard = rec.compensator_observer
        disc = _z_plane(standard) if discrete is None else discrete
        dm, run_Ts = _domain(base, Ts, disc)
        observer = o.get("observer_poles")
        if observer is None:
            observer = _standard_poles(standard, discrete=disc, Ts=Ts)
        integral = bool(o.get("integral", True))
        weight = o.get("integral_weight", rec.integral_weight) if integral else None
        return c.compensator(dm, Q=Q, R=R, observer_poles=list(observer), integral=integral,
                             integral_weight=weight, integrator=o.get("integrator", "euler"),
                             observer_form=o.get("observer_form", "predictor"), Ts=run_Ts,
                             **bounds)
    dm, run_Ts = _domain(model, Ts, bool(discrete))
    if name == "place":
        poles = o.get("poles")
        if poles is None:
            poles = _standard_poles(rec.place_poles, discrete=bool(discrete), Ts=Ts)
        return c.place(dm, poles=list(poles), Ts=run_Ts, **bounds)
    if name == "lqr":
        return c.lqr(dm, Q=Q, R=R, Ts=run_Ts, **bounds)
    if name == "lqr-tracking":
        return c.lqr_tracking(dm, Q=Q, R=R, Ts=run_Ts, **bounds)
    # lqi
    return c.lqi(dm, Q=Q, R=R, integral_weight=o.get("integral_weight", rec.integral_weight),
                 Ts=run_Ts, integrator=o.get("integrator", "euler"),
                 anti_windup=o.get("anti_windup", "none"), **bounds)


def _pid(name: str, model, rec: Recipe, o: dict, *, Ts: float, discrete: bool, bounds: dict):
    """The PID designs: ``pid`` (no anti-windup), ``pid-antiwindup`` (conditional integration)
    and ``pid-scheduled`` (the rig's spline schedule); a ``schedule`` option schedules any."""
    from maglab import control as c

    dm = model.discretize(Ts) if discrete else model
    aw = o.get("anti_windup", "none" if name == "pid" else "conditional")
    tf = o.get("tf", 0.0)
    schedule = o.get("schedule", "rig" if name == "pid-scheduled" else "none")
    if schedule != "none":
        if schedule not in ("rig", "table6"):
            raise ParameterError(f"schedule must be none, rig or table6, got {schedule!r}")
        if not rec.gain_schedule:
            raise ParameterError(f"{name}: the gain schedules are the Inteco rig's; "
                                 f"{rec.family} has none")
        sched = c.rig_schedule() if schedule == "rig" else c.table6_schedule()
        return c.scheduled_pid(dm, schedule=sched, Ts=Ts, tf=tf, anti_windup=aw, **bounds)
    if o.get("ti") is not None or o.get("td") is not None:
        if "kp" not in o:
            raise ParameterError("pid: the ideal form (ti, td) needs kp as well")
        return c.pid(dm, kp=o["kp"], ti=o.get("ti"), td=o.get("td"), form="ideal", Ts=Ts, tf=tf,
                     anti_windup=aw, **bounds)
    kp, ki, kd = rec.pid
    return c.pid(dm, kp=o.get("kp", kp), ki=o.get("ki", ki if "kp" not in o else None),
                 kd=o.get("kd", kd if "kp" not in o else None), Ts=Ts, tf=tf, anti_windup=aw,
                 **bounds)


def design_estimator(name: str, plant, *, position: float | None = None,
                     Ts: float | None = None, discrete: bool | None = None, **options):
    """The runtime estimator ``name`` (one of :data:`ESTIMATOR_NAMES`) for ``plant``, or
    ``None`` for ``"none"``. ``position``, ``Ts`` and ``discrete`` as for
    :func:`design_controller`; ``options`` override the standard design
    (:data:`ESTIMATOR_OPTIONS`): ``poles`` or ``Q``/``R`` (Luenberger), ``Qn``, ``Rn`` (their
    diagonals or matrices) and ``G`` (Kalman filters), ``outputs``, ``targets``."""
    from maglab import estimation as e

    if name not in ESTIMATOR_NAMES:
        raise ParameterError(f"unknown estimator {name!r}; allowed: {', '.join(ESTIMATOR_NAMES)}"
                             " or a saved estimator file (.toml)")
    _check_options("estimator", name, options, ESTIMATOR_OPTIONS)
    if name == "none":
        return None
    rec = recipe_for(plant)
    if name not in rec.estimators:
        raise ParameterError(f"{name}: no standard estimator for the {rec.family}; use "
                             f"--estimator {' or '.join(rec.estimators)}")
    o = {k: v for k, v in options.items() if v is not None}
    position = rec.position if position is None else position
    Ts = rec.Ts if Ts is None else Ts
    model, full = _models(plant, position, targets=o.get("targets"), outputs=o.get("outputs"))
    full = model if "outputs" in o else full
    G = np.array(o.get("G", rec.kf_G), dtype=float)
    Qn, Rn = _weight(o.get("Qn", rec.kf_Qn)), _weight(o.get("Rn", rec.kf_Rn))
    if name in ("ekf", "ukf"):
        return getattr(e, name)(plant, Ts=Ts, Qn=Qn, Rn=Rn, G=G)
    dm, run_Ts = _domain(full, Ts, bool(discrete))
    if name == "low-pass":
        return e.low_pass(dm, Ts=run_Ts)
    if name == "diff":
        return e.finite_difference(dm, Ts=run_Ts)
    if name == "luenberger":
        if "Q" in o or "R" in o:
            return e.luenberger(dm, Q=o.get("Q"), R=o.get("R"), Ts=run_Ts)
        poles = o.get("poles")
        if poles is None:
            poles = _standard_poles(rec.observer_poles, discrete=bool(discrete), Ts=Ts)
        return e.luenberger(dm, poles=list(poles), Ts=run_Ts)
    return e.kalman(dm, Qn=Qn, Rn=Rn, G=G, Ts=run_Ts)
