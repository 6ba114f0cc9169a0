"""Experiments: standard designs, scenarios and runs, replays of real logs, comparisons,
plots and reports (matplotlib with the Agg backend, imported only when plotting)."""

from maglab.experiments.designs import (
    CONTROLLER_NAMES,
    ESTIMATOR_NAMES,
    design_controller,
    design_estimator,
    recipe_for,
)
from maglab.experiments.plots import (
    plot_bode,
    plot_closed_loop_poles,
    plot_eigenvalues_vs_position,
    plot_levitation_region,
    plot_pole_map,
    plot_replay,
    plot_root_locus,
    plot_time_responses,
)
from maglab.experiments.replay import ReplayResult, replay
from maglab.experiments.report import write_compare_report, write_replay_report
from maglab.experiments.runner import RunResult, Scenario, load_scenario, run
from maglab.experiments.zones import THESIS_ZONES, OffsetZone, offset_zone, zone_study

__all__ = [
    "CONTROLLER_NAMES",
    "ESTIMATOR_NAMES",
    "ReplayResult",
    "OffsetZone",
    "RunResult",
    "Scenario",
    "THESIS_ZONES",
    "design_controller",
    "design_estimator",
    "load_scenario",
    "offset_zone",
    "plot_bode",
    "plot_closed_loop_poles",
    "plot_eigenvalues_vs_position",
    "plot_levitation_region",
    "plot_pole_map",
    "plot_replay",
    "plot_root_locus",
    "plot_time_responses",
    "recipe_for",
    "replay",
    "run",
    "write_compare_report",
    "write_replay_report",
    "zone_study",
]
