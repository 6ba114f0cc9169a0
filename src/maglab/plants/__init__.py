"""Nonlinear physics of each rig: frozen, validated parameter sets and pure dynamics.

Every plant follows :class:`Plant` (``f``, ``h``, ``jacobians``, ``output_jacobians``,
``equilibrium``); single-axis levitators also follow :class:`Levitator`. Presets of real rigs
are in the registry: ``get_plant("inteco")``.
"""

from maglab.plants.agh import AGH_SENSOR, AghParams, AghPlant
from maglab.plants.base import Levitator, Plant, Signal
from maglab.plants.inteco import IntecoParams, IntecoPlant
from maglab.plants.manna import MannaParams, MannaPlant
from maglab.plants.platen import PlatenParams, PlatenPlant
from maglab.plants.preset_file import load_plant_file, read_preset_file, write_preset_file
from maglab.plants.registry import PresetInfo, get_plant, preset_names, presets, register_preset
from maglab.plants.sensors import PolynomialPositionSensor

__all__ = [
    "AGH_SENSOR",
    "AghParams",
    "AghPlant",
    "IntecoParams",
    "IntecoPlant",
    "Levitator",
    "MannaParams",
    "MannaPlant",
    "Plant",
    "PlatenParams",
    "PlatenPlant",
    "PolynomialPositionSensor",
    "PresetInfo",
    "Signal",
    "get_plant",
    "load_plant_file",
    "preset_names",
    "presets",
    "read_preset_file",
    "register_preset",
    "write_preset_file",
]
