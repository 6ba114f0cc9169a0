"""Operating points, linearization, discretization and linear analysis.

>>> from maglab.plants import get_plant
>>> from maglab.linear import equilibrium, linearize
>>> plant = get_plant("inteco-rig")
>>> model = linearize(plant, equilibrium(plant, z=0.010))
>>> model.discretize(1e-3).is_discrete
True
"""

from maglab.linear.analysis import (
    LinearAnalysis,
    analyze,
    controllability_matrix,
    is_controllable,
    is_detectable,
    is_observable,
    is_stabilizable,
    observability_matrix,
    poles,
    time_constants,
    transfer_function,
    unstable_poles,
    zeros,
)
from maglab.linear.forms import ControllerForm, EstimatorForm
from maglab.linear.levitation import LevitationRegion, levitation_region, max_levitation_distance
from maglab.linear.linearize import linearize, numerical_jacobians
from maglab.linear.model import DISCRETIZATION_METHODS, LinearModel
from maglab.linear.operating_point import OperatingPoint, equilibrium
from maglab.linear.sweep import OperatingPointSweep, sweep_operating_points
from maglab.linear.thesis import to_thesis_units
from maglab.linear.timing import (
    closed_loop_bandwidth,
    free_fall_time,
    minimum_discrete_pole,
    minimum_time_constant,
    sampling_period_from_bandwidth,
)

__all__ = [
    "DISCRETIZATION_METHODS",
    "ControllerForm",
    "EstimatorForm",
    "LevitationRegion",
    "LinearAnalysis",
    "LinearModel",
    "OperatingPoint",
    "OperatingPointSweep",
    "analyze",
    "closed_loop_bandwidth",
    "controllability_matrix",
    "equilibrium",
    "free_fall_time",
    "is_controllable",
    "is_detectable",
    "is_observable",
    "is_stabilizable",
    "levitation_region",
    "linearize",
    "max_levitation_distance",
    "minimum_discrete_pole",
    "minimum_time_constant",
    "numerical_jacobians",
    "observability_matrix",
    "poles",
    "sampling_period_from_bandwidth",
    "sweep_operating_points",
    "time_constants",
    "to_thesis_units",
    "transfer_function",
    "unstable_poles",
    "zeros",
]
