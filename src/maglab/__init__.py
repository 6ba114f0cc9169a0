"""maglab: a toolkit for magnetic levitation.

Model a rig from physics (:mod:`maglab.plants`), find its operating points and analyse its
linearization (:mod:`maglab.linear`). SI units throughout.
"""

from maglab.errors import (
    DesignError,
    InfeasibleOperatingPoint,
    MaglabError,
    ParameterError,
    QuantityError,
    UnknownPreset,
)
from maglab.linear import LinearModel, OperatingPoint, analyze, equilibrium, linearize
from maglab.plants import get_plant, preset_names, presets

__version__ = "0.1.0"

__all__ = [
    "DesignError",
    "InfeasibleOperatingPoint",
    "LinearModel",
    "MaglabError",
    "OperatingPoint",
    "ParameterError",
    "QuantityError",
    "UnknownPreset",
    "__version__",
    "analyze",
    "equilibrium",
    "get_plant",
    "linearize",
    "preset_names",
    "presets",
]
