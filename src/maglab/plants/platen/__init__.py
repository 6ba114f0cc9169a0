"""The 3-DOF platen levitated and driven by three PM linear synchronous motors (seed 002).

Layers, each a module: :mod:`.magnets` (the magnets' field by images, eqs 1-8, tabulated once
and splined), :mod:`.stator` (Carter coefficient, winding field, slot permeance, eqs 3, 9-18),
:mod:`.forces` (thrust and normal force, eqs 19-35), :mod:`.params` (``PlatenParams``),
:mod:`.dynamics` (``PlatenPlant``, eqs 36-39) and :mod:`.calibration` (the fit of the
parameters the seed does not give, with its residuals).

>>> from maglab.plants import get_plant
>>> plant = get_plant("platen")
>>> x, u = plant.equilibrium(gap=0.06)
>>> [round(float(v), 4) for v in u]
[0.0, 0.0, -0.5, 0.637]
"""

from maglab.plants.platen.calibration import (
    SEED_EQUILIBRIA,
    SEED_K,
    SEED_WELL_POSED,
    CalibrationResult,
    calibrate,
    calibration_residuals,
)
from maglab.plants.platen.dynamics import SEED_ID1, PlatenCoefficients, PlatenPlant
from maglab.plants.platen.forces import GapTerms, MotorModel, slot_constants
from maglab.plants.platen.magnets import (
    MU0,
    MagnetArray,
    PMFieldTable,
    pm_field_table,
    pm_first_harmonic,
    pm_first_harmonic_2d,
    pm_flux_density_y,
)
from maglab.plants.platen.params import PlatenParams
from maglab.plants.platen.stator import (
    carter_coefficient,
    relative_permeance,
    stator_flux_density,
)

__all__ = [
    "MU0",
    "SEED_EQUILIBRIA",
    "SEED_ID1",
    "SEED_K",
    "SEED_WELL_POSED",
    "CalibrationResult",
    "GapTerms",
    "MagnetArray",
    "MotorModel",
    "PMFieldTable",
    "PlatenCoefficients",
    "PlatenParams",
    "PlatenPlant",
    "calibrate",
    "calibration_residuals",
    "carter_coefficient",
    "pm_field_table",
    "pm_first_harmonic",
    "pm_first_harmonic_2d",
    "pm_flux_density_y",
    "relative_permeance",
    "slot_constants",
    "stator_flux_density",
]
