"""Stabilization zones of the standard designs (seed 000 section 6.5, Table 6.1).

The thesis compares its algorithms by "the width of the stabilization zone defined as the
maximum deviation from the steady state that does not cause loss of stability" and measured,
on its rig, PID +-1.5 mm, the dynamic compensator with integration +-3.5 mm and the
pole-placement (RST) controller +-5 mm (the widest, "approximately 5 mm from the balance
point", section 6.4). The text leaves open which deviation is meant, so two are offered:

* ``mode="initial"`` (the default; the trial of :func:`maglab.sim.stabilization_zone`): the
  ball starts at rest ``offset`` away from the operating point, with the coil current of the
  operating point, and the set point stays there;
* ``mode="setpoint"``: the ball starts at the operating point and the set point steps by
  ``offset`` at ``t_step`` (the controller stays the one designed at the operating point; the
  thesis's "allows adjustment within a range of approximately +-2.5 mm from the equilibrium
  position", section 6.3).

Either way a trial survives when it kept levitation (a status not in
``maglab.sim.verdict.LOSS_STATUSES``: the zone judges tracking itself) and the ball has
settled at the set point: the mean error over the final ``settle_window`` is below
``tolerance`` and no error there exceeds ten times it (:func:`offset_zone`). The zone towards
the coil (``up``) and away from it (``down``) is the largest offset up to which every offset
survives: a scan in steps of ``scan_step`` finds the first failure, bisection refines the edge
to ``resolution`` (survival is not monotone in the offset, so a bisection over the whole
travel can land on an island); the zone is the smaller of the two (the thesis's +- figure).
Each row also carries the Nyquist stability margin of the design's linear loop (least
distance of ``L(e^{jw})`` to -1, :func:`maglab.control.stability_margins`).

What maglab measures on the ``agh-da`` preset at 15 mm (the thesis's model, eqs 3.7-3.9 with
Table 4.1, u in 0..10 V; ``tests/test_zones.py`` records it; the ``agh`` preset with the rig's
4.4 mg ceiling and the factor study of issue 19 are in ``tests/test_nonlinear_zones.py`` and
docs/validation.md), ``initial`` mode:

* ideal sensors, or the sensor chain of :func:`maglab.sim.default_sensors` (Table 4.1
  characteristic, 12-bit converter) without noise: every design (PID, compensator, RST)
  survives the whole travel, from the coil face (15 mm up) to the floor (10 mm down);
* with the chain's noise: PID and compensator the whole travel, RST +-4.75 mm (up; the edge
  moves with the integration at the 1e-10 m level, as the 12-bit steps decide: 4.5-5.1 mm
  for 2-8 RK4 steps per sample, with runs farther up that survive again): the narrowest,
  where Table 6.1 has it the widest (+-5 mm). The table's ordering is not a property of the
  thesis's model: the model's coil pulls with about 23 mg at 15 mm where the rig's reached
  4.4 mg (section 3.3), and it has none of the rig's slower current decay (Figs 3.3-3.4);
* with the force capped at the rig's 4.4 mg (``u_max = 4.21 V``, ideal sensors): compensator
  +-1.9 mm, PID and RST the whole travel;
* with the slower decay (``AghParams.T_fall = 3 T``, ideal sensors): the compensator (the loop
  with the highest crossover, about 114 rad/s against 69 for the PID and 55 for the RST) loses
  stability at the operating point itself, PID 5.4 mm up (survives again from 7 mm), RST the
  whole travel: compensator < PID < RST;
* ``setpoint`` mode (ideal sensors): PID 8.4 mm, compensator 7.0 mm, RST 9.9 mm (the floor);
* the stability margins order the designs as Table 6.1 does: PID 0.283 < compensator 0.293 <
  RST 0.388.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from maglab.errors import DesignError, ParameterError
from maglab.experiments.designs import (
    CONTROLLER_NAMES,
    ESTIMATOR_NAMES,
    design_controller,
    design_estimator,
    recipe_for,
)
from maglab.experiments.nonlinear_designs import NONLINEAR_CONTROLLER_NAMES
from maglab.linear import equilibrium
from maglab.sim import ClosedLoop, Constant, Step, default_sensors, simulate
from maglab.sim.verdict import LOSS_STATUSES

__all__ = ["ZONE_MODES", "ZONE_SENSORS", "THESIS_ZONES", "OffsetZone",
           "default_zone_controllers", "offset_zone", "zone_limits", "zone_study"]

ZONE_MODES = ("initial", "setpoint")
#: ``ideal``: the true outputs; ``clean``: the rig's sensor chain without noise; ``noisy``: with
#: the rig's noise (:func:`maglab.sim.default_sensors`).
ZONE_SENSORS = ("ideal", "clean", "noisy")
#: Seed 000 Table 6.1 [m], by maglab design name (``compensator`` is the dynamic compensator
#: with integration; the one without integration, about +-2.5 mm, has no standard design).
THESIS_ZONES = {"pid": 1.5e-3, "compensator": 3.5e-3, "rst": 5.0e-3}


_DEFAULT_CONTROLLERS = {
    # Table 6.1's algorithms with standard designs (seed 000 chapter 6)
    "agh": ("pid", "compensator", "rst"),
    # the rig's designs of the data README (MPC takes about 10 s a zone: ask for it)
    "inteco": ("pid-antiwindup", "pid-scheduled", "lqr-tracking", "lqi"),
    "manna": ("place", "lqr-tracking", "lqi"),
    # AutomationShield's PID example and our LQI
    "magnetoshield": ("pid", "lqi"),
}


def default_zone_controllers(plant) -> tuple[str, ...]:
    """The designs :func:`zone_study` compares on ``plant`` when none are named (a family
    without defaults, e.g. a user's own, is an error asking for them)."""
    family = recipe_for(plant).family
    try:
        return _DEFAULT_CONTROLLERS[family]
    except KeyError:
        raise ParameterError(f"{plant.name}: the {family!r} family has no default zone "
                             "designs; name them (--controllers pid,lqi)") from None


@dataclass(frozen=True)
class OffsetZone:
    """Zone of one loop: offsets [m] (both positive), ``up`` towards the coil.

    ``up_recovers``/``down_recovers``: scanned offsets beyond the zone that survive again
    (survival is not always monotone in the offset; empty when it is)."""

    up: float
    down: float
    runs: int
    up_recovers: tuple[float, ...] = ()
    down_recovers: tuple[float, ...] = ()


def _scan(survives, limit: float, step: float, resolution: float):
    """The zone in one direction: the scan ``step, 2 step, ..., limit`` finds the first
    failing offset, bisection between it and the last surviving one refines the edge to
    ``resolution``; the rest of the scan reports offsets that survive again beyond it.
    Returns ``(zone, recovers)``."""
    if limit <= 0:
        return 0.0, ()
    count = max(1, math.ceil(limit / step - 1e-9))
    grid = [min(k * step, limit) for k in range(1, count + 1)]
    alive = [survives(d) for d in grid]
    if all(alive):
        return limit, ()
    first = alive.index(False)
    good, bad = (grid[first - 1] if first else 0.0), grid[first]
    while bad - good > resolution:
        mid = 0.5 * (good + bad)
        if survives(mid):
            good = mid
        else:
            bad = mid
    recovers = tuple(d for d, ok in zip(grid[first:], alive[first:], strict=True) if ok)
    return good, recovers


def zone_limits(plant, *, position: float, resolution: float) -> tuple[float, float]:
    """The travel available each way [m]: ``(up, down)``. Starts and set points stay a
    ``resolution`` inside the travel: the coil face is a singular point of some models (the
    Manna plant's force ``i^2 / y``)."""
    lo, hi = plant.position_bounds
    return position - lo - resolution, hi - position - resolution


def offset_zone(plant, loop: ClosedLoop, *, position: float, mode: str = "initial",
                duration: float = 2.0, t_step: float = 0.1, tolerance: float = 1e-4,
                settle_window: float | None = 0.2, scan_step: float = 1e-3,
                resolution: float = 1e-4, rng_seed: int | None = 0) -> OffsetZone:
    """The zone of ``loop`` around ``position``: the largest offsets [m] up to which every
    offset survives, each way.

    ``mode="initial"``: the ball starts at rest at ``position + offset`` with the current of
    the equilibrium at ``position``, the set point stays at ``position``. ``mode="setpoint"``:
    the ball starts at that equilibrium and the set point steps to ``position + offset`` at
    ``t_step``. A trial survives when it ends ``"ok"`` with the mean position error over the
    last ``settle_window`` seconds below ``tolerance`` and no error there above ten times it.
    The window (rather than the last sample) keeps sensor noise from failing a lightly damped
    loop that wanders around its set point (the Inteco PIDs with the Kalman filter wander by
    about 0.4 mm peak to peak). ``settle_window=None`` judges the last sample alone, as
    :func:`maglab.sim.stabilization_zone` does. Offsets go up to :func:`zone_limits`. Noise
    draws restart from ``numpy.random.default_rng(rng_seed)`` every trial.

    Survival is not monotone in the offset (on the ``agh`` preset a design that survives a
    start at the coil face can fail from 4.5 mm), so instead of a bisection over the whole
    travel (:func:`maglab.sim.stabilization_zone`) every ``scan_step`` is tried out to the
    limit, and the edge is refined by bisection to ``resolution`` between the last offset
    that survives and the first that does not.
    """
    if mode not in ZONE_MODES:
        raise ParameterError(f"mode must be one of {', '.join(ZONE_MODES)}, got {mode!r}")
    if not resolution > 0:
        raise ParameterError(f"resolution must be > 0, got {resolution!r}")
    if not scan_step >= resolution:
        raise ParameterError(f"scan_step must be >= resolution = {resolution!r}, got "
                             f"{scan_step!r}")
    if not tolerance > 0:
        raise ParameterError(f"tolerance must be > 0, got {tolerance!r}")
    if not (np.isfinite(duration) and duration > 0):
        raise ParameterError(f"duration must be > 0, got {duration!r}")
    if mode == "setpoint" and not 0 <= t_step < duration:
        raise ParameterError(f"t_step must lie in [0, duration), got {t_step!r}")
    if settle_window is not None and not 0 < settle_window <= duration:
        raise ParameterError(f"settle_window must lie in (0, duration], got {settle_window!r}")
    up_limit, down_limit = zone_limits(plant, position=position, resolution=resolution)
    op = equilibrium(plant, position=position)
    lo, hi = plant.position_bounds
    ip = plant.position_index
    window = 1 if settle_window is None else max(1, round(settle_window / loop.controller.Ts))
    runs = 0

    def survives(offset: float) -> bool:
        nonlocal runs
        runs += 1
        x0 = op.x.copy()
        if mode == "initial":
            x0[ip] = np.clip(position + offset, lo, hi)
            target = position
            ref = Constant(position, duration=duration)
        else:
            target = position + offset
            ref = Step(initial=position, final=target, t_step=t_step, duration=duration)
        rng = None if rng_seed is None else np.random.default_rng(rng_seed)
        try:
            tr = simulate(plant, loop, ref, duration=duration, x0=x0, rng=rng)
        except ArithmeticError:
            # the compiled kernels raise on a division by zero (the Manna force i^2 / y once
            # the ball reaches the coil face) instead of ending the run "diverged": lost
            return False
        if tr.status in LOSS_STATUSES:  # tracking: the zone's own settle test below
            return False
        err = tr.position[-window:] - target
        return bool(abs(np.mean(err)) < tolerance and np.max(np.abs(err)) < 10 * tolerance)

    up, up_recovers = _scan(lambda d: survives(-d), up_limit, scan_step, resolution)
    down, down_recovers = _scan(survives, down_limit, scan_step, resolution)
    return OffsetZone(up=up, down=down, runs=runs, up_recovers=up_recovers,
                      down_recovers=down_recovers)


def _sensors(plant, sensors: str):
    if sensors not in ZONE_SENSORS:
        raise ParameterError(f"zone_study: sensors must be one of {', '.join(ZONE_SENSORS)}, "
                             f"got {sensors!r}")
    if sensors == "ideal":
        return None
    return default_sensors(plant, noise=sensors == "noisy")


def _default_estimator(plant, controller) -> str:
    """The rig's pairing: state feedback gets the Kalman filter; the output-feedback designs
    (PID, compensator, RST) get the family's (:attr:`Recipe.output_estimator`: the Kalman
    filter on the Inteco rig, the sensors themselves on the AGH rig). The nonlinear
    controllers (issue 19) get the EKF: they act on the whole state across the travel."""
    if getattr(controller, "method", None) in NONLINEAR_CONTROLLER_NAMES:
        return "ekf"
    return "kf" if controller.needs == "state" else recipe_for(plant).output_estimator


def _margin(controller) -> float | None:
    from maglab.control import stability_margins

    try:
        margins = stability_margins(controller)
    except (ParameterError, DesignError, ValueError, AttributeError, NotImplementedError):
        return None  # a design without a linear loop (MPC, say)
    if margins is None or not math.isfinite(margins["stability_margin"]):
        return None
    return margins["stability_margin"]


def zone_study(plant, controllers=None, *, position: float | None = None, duration: float = 2.0,
               estimator: str | None = None, sensors: str = "noisy", mode: str = "initial",
               tolerance: float = 1e-4, settle_window: float | None = 0.2,
               scan_step: float = 1e-3, resolution: float = 1e-4, rng_seed: int = 0,
               Ts: float | None = None, control_delay: int = 0) -> list[dict]:
    """The stabilization zone of each standard design ``controllers`` (names of
    :data:`maglab.experiments.designs.CONTROLLER_NAMES`; default
    :func:`default_zone_controllers`) on ``plant``.

    Parameters
    ----------
    position : float, optional
        Operating point of the designs and of the zone [m]; default the rig's (15 mm on the
        AGH rig, seed 000 chapter 6; 10 mm on the Inteco rig).
    duration : float
        Length of each trial run [s].
    estimator : str, optional
        A name of :data:`~maglab.experiments.designs.ESTIMATOR_NAMES` for every controller;
        default the rig's pairing (Kalman filter on the Inteco rig; on the AGH rig none for
        the output-feedback designs, the Kalman filter for state feedback).
    sensors : {"ideal", "clean", "noisy"}
    mode : {"initial", "setpoint"}
        Initial offset or set-point step (see the module docstring).
    control_delay : int
        Dead time between the measurement and the input, whole samples (the rig's
        computation delay; issue 19's factor study).
    tolerance, settle_window, scan_step, resolution
        Position error that counts as stabilized [m], judged on the mean over the last
        ``settle_window`` seconds (``None``: the last sample, as
        :func:`maglab.sim.stabilization_zone`), the scan step and the resolution of the
        edge [m]; see :func:`offset_zone`.

    Returns
    -------
    list of dict, one per controller, SI: ``plant``, ``controller``, ``estimator``,
    ``sensors``, ``mode``, ``position``, ``up``, ``down``, ``zone`` (``min(up, down)``),
    ``up_limit``/``down_limit`` (the travel available each way), ``up_recovers``/
    ``down_recovers`` (offsets beyond the zone that survive again), ``runs``, ``tolerance``,
    ``settle_window``, ``duration``,
    ``stability_margin`` (or None), ``thesis_zone`` (Table 6.1 on the AGH rig, else None).
    """
    if mode not in ZONE_MODES:
        raise ParameterError(f"zone_study: mode must be one of {', '.join(ZONE_MODES)}, "
                             f"got {mode!r}")
    if controllers is None:
        controllers = default_zone_controllers(plant)
    names = [controllers] if isinstance(controllers, str) else list(controllers)
    if not names:
        raise ParameterError("zone_study: give at least one controller name")
    for name in names:
        if name not in CONTROLLER_NAMES:
            raise ParameterError(f"zone_study: unknown controller {name!r}; allowed: "
                                 f"{', '.join(CONTROLLER_NAMES)}")
    if estimator is not None and estimator not in ESTIMATOR_NAMES:
        raise ParameterError(f"zone_study: unknown estimator {estimator!r}; allowed: "
                             f"{', '.join(ESTIMATOR_NAMES)}")
    rec = recipe_for(plant)
    position = rec.position if position is None else float(position)
    lo, hi = plant.position_bounds
    if not lo < position < hi:
        raise ParameterError(f"zone_study: position {position!r} m must lie inside the travel "
                             f"({lo}, {hi}) m")
    chain = _sensors(plant, sensors)
    thesis = THESIS_ZONES if rec.family == "agh" else {}
    rows = []
    for name in names:
        ctrl = design_controller(name, plant, position=position, Ts=Ts)
        margin = _margin(ctrl)  # before any run: a scheduled design keeps its last gains
        est_name = estimator or _default_estimator(plant, ctrl)
        est = design_estimator(est_name, plant, position=position, Ts=ctrl.Ts)
        loop = ClosedLoop(controller=ctrl, estimator=est, sensors=chain,
                          control_delay=control_delay)
        z = offset_zone(plant, loop, position=position, mode=mode, duration=duration,
                        tolerance=tolerance, settle_window=settle_window, scan_step=scan_step,
                        resolution=resolution, rng_seed=rng_seed)
        up_limit, down_limit = zone_limits(plant, position=position, resolution=resolution)
        rows.append({
            "plant": plant.name, "controller": name, "estimator": est_name, "sensors": sensors,
            "mode": mode, "position": position, "up": z.up, "down": z.down,
            "zone": min(z.up, z.down), "up_limit": up_limit, "down_limit": down_limit,
            "up_recovers": list(z.up_recovers), "down_recovers": list(z.down_recovers),
            "runs": z.runs,
            "tolerance": tolerance, "settle_window": settle_window, "duration": duration,
            "stability_margin": margin, "thesis_zone": thesis.get(name),
            "control_delay": control_delay,
        })
    return rows
