"""Experiments, comparisons and reports. For now: the analysis plots (matplotlib, Agg)."""

from maglab.experiments.plots import (
    plot_eigenvalues_vs_position,
    plot_levitation_region,
    plot_pole_map,
)

__all__ = ["plot_eigenvalues_vs_position", "plot_levitation_region", "plot_pole_map"]
