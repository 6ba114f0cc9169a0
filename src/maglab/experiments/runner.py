"""Scenarios and their runs: ``run(scenario) -> RunResult`` (see ``ARCHITECTURE.md``).

A :class:`Scenario` names everything a closed-loop run needs: the plant (a preset or a preset
file), the operating point, the controller and the estimator (standard designs by name, or a
saved controller file), the reference, the duration, how the run starts, the disturbances, the
sensor noise and the seed. Scenario files (:mod:`maglab.experiments.scenario_file`,
``docs/scenarios.md``) are TOML.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace

import numpy as np

from maglab.errors import ParameterError
from maglab.experiments.designs import design_controller, design_estimator, recipe_for
from maglab.linear import equilibrium
from maglab.plants import get_plant
from maglab.sim import ClosedLoop, Trajectory, default_sensors, reference_by_name, simulate
from maglab.sim.engine import ENGINES
from maglab.sim.verdict import DEFAULT_LIMITS, VerdictLimits

__all__ = ["ENGINES", "Scenario", "RunResult", "load_scenario", "build_plant", "build_loop",
           "check_limits", "engine_option", "run", "with_family_defaults"]


@dataclass(frozen=True)
class Scenario:
    """One closed-loop run, by names (SI values).

    Attributes
    ----------
    plant : str
        Preset name (ignored when ``plant_file`` is given).
    plant_file : str | None
        A preset file (``maglab identify --out``).
    position : float | None
        Operating point of the designs [m]; default the rig's standard one.
    x0_position : float | None
        Initial ball position [m] (at rest, equilibrium current of ``position``); default the
        equilibrium at the reference's start.
    controller : str
        A name of :data:`maglab.experiments.designs.CONTROLLER_NAMES` or a ``.toml`` design file.
    estimator : str
        A name of :data:`maglab.experiments.designs.ESTIMATOR_NAMES` or a ``.toml`` estimator
        file (``maglab design luenberger|kf ... --save``).
    reference : str
        A name of :data:`maglab.sim.REFERENCE_NAMES` or ``file:PATH``; with ``reference_spec``
        the kind's name (``"sine"``), for labels.
    reference_spec : callable | None
        The reference itself (``maglab.sim.references``: ``Step``, ``Sine``, ...), when a
        scenario file gives one by its parameters; it takes the place of ``reference``.
    duration : float | None
        [s]; default the reference's.
    start : str
        ``"setpoint"``: the ball at rest at the equilibrium of the reference's start (or of
        ``x0_position``); ``"liftoff"``: resting on the platform (at ``x0_position``, default
        :func:`maglab.experiments.rig_results.default_platform`) with the coil off and the
        estimator at the operating point, as the real rig's logged runs start.
    disturbances : tuple of :class:`maglab.sim.Disturbance`
    noise : bool
        Sensor noise on (the rig's measured levels) or off.
    seed : int
    Ts : float | None
        Sampling period [s]; default the rig's.
    model, coils : str | None
        Inteco plant options.
    engine : str
        One of :data:`ENGINES` (:func:`maglab.sim.simulate`'s).
    """

    plant: str = "inteco-rig"
    plant_file: str | None = None
    position: float | None = None
    x0_position: float | None = None
    controller: str = "lqr-tracking"
    estimator: str = "kf"
    reference: str = "stairs"
    reference_spec: object | None = None
    duration: float | None = None
    start: str = "setpoint"
    disturbances: tuple = ()
    noise: bool = True
    seed: int = 1
    Ts: float | None = None
    model: str | None = None
    coils: str | None = None
    engine: str = "auto"

    def __post_init__(self) -> None:
        from maglab.experiments.scenario_file import START_MODES

        if self.start not in START_MODES:
            raise ParameterError(f"start must be one of {', '.join(START_MODES)}, got "
                                 f"{self.start!r}")

    def with_options(self, **changes) -> Scenario:
        """A copy with the given fields changed (``None`` values are ignored); a reference by
        name replaces one given by its parameters."""
        changes = {k: v for k, v in changes.items() if v is not None}
        if "reference" in changes:
            changes.setdefault("reference_spec", None)
        return replace(self, **changes)

    def reference_signal(self):
        """The reference ``r(t)`` [m] this scenario runs."""
        return self.reference_spec if self.reference_spec is not None else \
            reference_by_name(self.reference)


def load_scenario(path) -> Scenario:
    """The run of the scenario file ``path`` (:func:`maglab.experiments.scenario_file.
    load_scenario_file` has its outputs too)."""
    from maglab.experiments.scenario_file import load_scenario_file

    return load_scenario_file(path).scenario


def with_family_defaults(scenario: Scenario, *, reference: bool = True,
                         estimator: bool = True) -> Scenario:
    """``scenario`` with the reference (and the estimator) its plant's family runs when none is
    named (:func:`maglab.experiments.designs.default_reference`, ``default_estimator``): the
    Inteco rig's stairs, the MagnetoShield's staircase, a set point for the others."""
    from maglab.experiments.designs import default_estimator, default_reference

    plant = build_plant(scenario)
    changes = {}
    if reference:
        changes["reference"] = default_reference(plant)
    if estimator:
        changes["estimator"] = default_estimator(plant, scenario.estimator)
    return scenario.with_options(**changes)


def build_plant(scenario: Scenario):
    options = {k: v for k, v in (("model", scenario.model), ("coils", scenario.coils)) if v}
    if scenario.plant_file:
        from maglab.plants.preset_file import load_plant_file

        return load_plant_file(scenario.plant_file, **options)
    return get_plant(scenario.plant, **options)


def _saved(name: str) -> bool:
    return name.endswith(".toml")


def _design_position(design) -> float | None:
    """The operating position a saved design was made at (its model's op), if it says."""
    op = getattr(getattr(design, "model", None), "op", None)
    value = None if op is None else op.targets.get("position")
    return None if value is None else float(value)


def build_loop(plant, scenario: Scenario) -> ClosedLoop:
    """The controller, estimator and sensors of ``scenario`` around ``plant``.

    Names are the standard designs (:mod:`maglab.experiments.designs`); ``.toml`` files are
    saved designs (:mod:`maglab.control.io`), run as saved. A standard estimator next to a saved
    controller is designed at the controller's operating point and period."""
    from maglab.control.io import load_controller, load_estimator

    position, Ts = scenario.position, scenario.Ts
    if _saved(scenario.controller):
        from maglab.experiments.nonlinear_designs import (
            is_nonlinear_design_file,
            load_nonlinear_design,
        )

        if is_nonlinear_design_file(scenario.controller):  # issue 19's designs
            controller = load_nonlinear_design(scenario.controller)
            position = position if position is not None else getattr(
                controller, "position", None)
        else:
            controller = load_controller(scenario.controller)
            if position is None:
                position = _design_position(controller)
        Ts = controller.Ts
    else:
        controller = design_controller(scenario.controller, plant, position=position, Ts=Ts)
    if controller.Ts is None:
        raise ParameterError(f"controller {scenario.controller!r} has no sampling period")
    if _saved(scenario.estimator):
        estimator = load_estimator(scenario.estimator)
        if estimator.Ts is None or not np.isclose(estimator.Ts, controller.Ts, rtol=1e-12,
                                                  atol=0.0):
            raise ParameterError(
                f"estimator {scenario.estimator!r} runs at Ts = {estimator.Ts} s but the "
                f"controller at {controller.Ts} s; save both at the same period"
            )
    else:
        estimator = design_estimator(scenario.estimator, plant, position=position,
                                     Ts=Ts or controller.Ts)
    return ClosedLoop(controller=controller, estimator=estimator,
                      sensors=default_sensors(plant, noise=scenario.noise),
                      disturbances=tuple(scenario.disturbances))


@dataclass(frozen=True, eq=False)
class RunResult:
    """A scenario and what its run gave."""

    scenario: Scenario
    plant: str
    trajectory: Trajectory

    @property
    def status(self) -> str:
        return self.trajectory.status

    def metrics(self) -> dict:
        return self.trajectory.metrics()

    def row(self) -> dict:
        """The JSON row of ``maglab compare``."""
        s = self.scenario
        return {"plant": self.plant, "controller": s.controller, "estimator": s.estimator,
                "reference": s.reference, "status": self.status, "metrics": self.metrics(),
                "verdict": self.trajectory.info.get("verdict")}

    def as_dict(self) -> dict:
        return {"scenario": asdict(self.scenario), **self.row(),
                "events": [e.as_dict() for e in self.trajectory.events]}


def engine_option(engine: str) -> dict:
    """The ``engine=`` keyword of :func:`maglab.sim.simulate` (checked here, before any
    design work, so that a typo costs nothing)."""
    if engine not in ENGINES:
        raise ParameterError(f"--engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    return {"engine": engine}


def check_limits(plant, loop: ClosedLoop, scenario: Scenario, *, runs: int | None = None,
                 substeps: int | None = None, kept_per_sample: int | None = None) -> None:
    """Refuse, before it starts, a run (or ``runs`` runs, ``maglab batch``) of ``scenario``
    whose estimated memory or work exceeds the limits of :mod:`maglab.limits`
    (:class:`~maglab.limits.ResourceLimitError`, naming the estimate and the limit).
    ``kept_per_sample``: the values a batch keeps per run and sample (its traces: ``1 + m``
    by default; 0 when it streams its per-run results only)."""
    from maglab import limits

    duration = scenario.duration
    if duration is None:
        duration = float(getattr(reference_by_name(scenario.reference), "duration", 5.0))
    Ts = float(loop.controller.Ts)
    if not (np.isfinite(duration) and duration > 0 and Ts > 0):
        return  # simulate's own checks name these
    n, m, p = len(plant.states), len(plant.inputs), len(plant.outputs)
    signals = 4 + 2 * n + p + 2 * m  # time, x, y, xhat, u, r, the sampled r, d, du
    if runs is None:
        form = getattr(loop.controller, "linear_form", None)
        compiled = scenario.engine != "python" and callable(form) and form() is not None
        limits.check_simulation(duration=duration, Ts=Ts, signals=signals,
                                substeps=substeps or 1, compiled=compiled)
    else:
        limits.check_batch(runs=runs, duration=duration, Ts=Ts, signals=signals,
                           substeps=substeps or 1,
                           kept_per_sample=1 + m if kept_per_sample is None else kept_per_sample)


def _check_start_in_travel(plant, reference, name: str) -> None:
    """A reference that starts outside the plant's travel (the run would start at rest there)
    is an error naming both and a set point that fits (the family's design point)."""
    bounds = getattr(plant, "position_bounds", None)
    if bounds is None:
        return
    lo, hi = bounds
    r0 = float(np.asarray(reference(0.0), dtype=float).ravel()[0])
    if lo <= r0 <= hi:
        return
    try:
        hint = f"; e.g. --reference {recipe_for(plant).position * 1e3:g}mm"
    except ParameterError:
        hint = ""
    raise ParameterError(
        f"reference {name!r} starts at {r0 * 1e3:.4g} mm, outside {plant.name}'s travel "
        f"[{lo * 1e3:.4g}, {hi * 1e3:.4g}] mm: choose a reference inside it{hint}")


def run(scenario: Scenario, *, limits: VerdictLimits = DEFAULT_LIMITS) -> RunResult:
    """Run ``scenario``: design, simulate, and keep the trajectory (refused before the
    simulation when it exceeds the resource limits, :func:`check_limits`; its status the
    verdict under ``limits``, :mod:`maglab.sim.verdict`)."""
    plant = build_plant(scenario)
    reference = scenario.reference_signal()
    _check_start_in_travel(plant, reference, scenario.reference)  # before any design work
    loop = build_loop(plant, scenario)
    check_limits(plant, loop, scenario)
    x0, start = None, {}
    if scenario.start == "liftoff":
        from maglab.experiments.rig_results import default_platform

        platform = (default_platform(plant) if scenario.x0_position is None
                    else scenario.x0_position)
        x0 = np.zeros(len(plant.states))  # at rest on the platform, the coil off
        x0[plant.position_index] = platform
        # resting on the platform is not a loss: the run goes on until it lifts off (or ends)
        start = {"platform": platform, "stop_on_loss": False}
    elif scenario.x0_position is not None:
        rec = recipe_for(plant)
        base = equilibrium(plant, position=rec.position if scenario.position is None
                           else scenario.position)
        x0 = base.x.copy()
        x0[plant.position_index] = scenario.x0_position
    rng = np.random.default_rng(scenario.seed)
    tr = simulate(plant, loop, reference, duration=scenario.duration, x0=x0, rng=rng,
                  limits=limits, **start, **engine_option(scenario.engine))
    return RunResult(scenario=scenario, plant=plant.name, trajectory=tr)
