"""The registry: every plant family's record, once, and the plant presets (the parameter sets
of real rigs), by name.

A plant's family is found by its exact type (:func:`family_of`); the records say everything
the other layers need (parameters, options, compiled kernel, named parameter vector, default
sensors, mass), so a new family is its own module(s) plus one :func:`register_family` here.
Standard designs per family stay in the design layer (``maglab.experiments.designs``), keyed
by :attr:`PlantFamily.name <maglab.plants.family.PlantFamily.name>`.
"""

from __future__ import annotations

import difflib
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial

from maglab.errors import ParameterError, UnknownPreset
from maglab.plants.agh import (
    AGH_RIG_PARAMS,
    AGH_THETA,
    AghParams,
    AghPlant,
    agh_actuator,
    agh_sensors,
)
from maglab.plants.family import PlantFamily
from maglab.plants.inteco import INTECO_THETA, IntecoParams, IntecoPlant, inteco_sensors
from maglab.plants.magnetoshield import (
    MAGNETOSHIELD_THETA,
    MagnetoShieldParams,
    MagnetoShieldPlant,
    magnetoshield_actuator,
    magnetoshield_sensors,
)
from maglab.plants.manna import (
    MANNA_THETA,
    MannaParams,
    MannaPlant,
    manna_actuator,
    manna_sensors,
)
from maglab.plants.platen import PlatenParams, PlatenPlant

__all__ = ["PresetInfo", "presets", "preset_names", "get_plant", "register_preset",
           "register_family", "unregister_family", "families", "family_names", "get_family",
           "family_of", "find_family", "load_plugins", "PLUGINS_VARIABLE"]

_FAMILIES: dict[str, PlantFamily] = {}
#: The environment variable naming the modules of a user's own plant families (comma
#: separated, importable: on ``PYTHONPATH`` or installed); :func:`load_plugins` imports them.
PLUGINS_VARIABLE = "MAGLAB_PLUGINS"
_BUILT_IN: set[str] = set()


def register_family(family: PlantFamily) -> None:
    """Add a plant family (a name or a plant type registered twice is an error)."""
    if family.name in _FAMILIES:
        raise ParameterError(f"plant family {family.name!r} is already registered")
    for other in _FAMILIES.values():
        if other.plant_type is family.plant_type:
            raise ParameterError(f"{family.plant_type.__name__} is already the plant type of "
                                 f"family {other.name!r}")
    _FAMILIES[family.name] = family


def unregister_family(name: str) -> PlantFamily:
    """Remove a family registered with :func:`register_family` (a user's: the built-in ones
    stay) and return its record; for tests and interactive sessions that redefine a class."""
    if name in _BUILT_IN:
        raise ParameterError(f"{name!r} is a built-in plant family; it cannot be removed")
    try:
        return _FAMILIES.pop(name)
    except KeyError:
        raise ParameterError(f"no plant family {name!r} is registered; registered: "
                             f"{', '.join(_FAMILIES)}") from None


def load_plugins(modules: str | None = None) -> tuple[str, ...]:
    """Import the modules of a user's own plant families: ``modules`` (comma separated), by
    default the environment variable :data:`PLUGINS_VARIABLE` (``MAGLAB_PLUGINS``). Each
    module registers its family when imported (``register_family``, optionally
    ``maglab.experiments.designs.register_recipe``); importing one twice is a no-op (Python
    keeps it). Returns the modules imported; an import that fails names the module."""
    import importlib
    import os

    text = os.environ.get(PLUGINS_VARIABLE, "") if modules is None else modules
    names = tuple(n.strip() for n in text.split(",") if n.strip())
    for name in names:
        try:
            importlib.import_module(name)
        except ImportError as exc:
            raise ParameterError(f"{PLUGINS_VARIABLE}: cannot import plant module {name!r} "
                                 f"({exc}); put it on PYTHONPATH or install it") from None
    return names


def families() -> tuple[PlantFamily, ...]:
    """Every registered family, in registration order."""
    return tuple(_FAMILIES.values())


def family_names() -> tuple[str, ...]:
    return tuple(_FAMILIES)


def get_family(name: str) -> PlantFamily:
    """The family called ``name``; a :class:`ParameterError` names the known ones."""
    try:
        return _FAMILIES[name]
    except KeyError:
        raise ParameterError(f"unknown plant family {name!r}; known families: "
                             f"{', '.join(_FAMILIES)}") from None


def find_family(plant) -> PlantFamily | None:
    """The family whose plant type is exactly ``type(plant)``, or ``None``."""
    cls = type(plant)
    for family in _FAMILIES.values():
        if cls is family.plant_type:
            return family
    return None


def family_of(plant) -> PlantFamily:
    """The family of ``plant``; a :class:`ParameterError` when its type is not registered
    (subclasses are not: they may change the physics)."""
    family = find_family(plant)
    if family is None:
        known = ", ".join(f.plant_type.__name__ for f in families())
        raise ParameterError(
            f"{getattr(plant, 'name', plant)!r} is a {type(plant).__name__}, which is no "
            f"registered plant family (known: {known}); register one with "
            "maglab.plants.registry.register_family")
    return family


register_family(PlantFamily(
    "inteco", IntecoPlant, IntecoParams, options=("model", "coils"),
    build=lambda params, name, **o: IntecoPlant(params=params, name=name, **o),
    theta=INTECO_THETA, kernel="maglab.plants.inteco_kernel", sensors=inteco_sensors,
    mass=lambda p: p.m,
    variants=({}, {"model": "full"}, {"coils": "double"}, {"model": "full", "coils": "double"})))
register_family(PlantFamily(
    "agh", AghPlant, AghParams, build=lambda params, name, **o: AghPlant(params=params, name=name),
    theta=AGH_THETA, kernel="maglab.plants.agh_kernel", sensors=agh_sensors,
    actuator=agh_actuator, mass=lambda p: p.m))
register_family(PlantFamily(
    "manna", MannaPlant, MannaParams,
    build=lambda params, name, **o: MannaPlant(params=params, name=name),
    theta=MANNA_THETA, kernel="maglab.plants.manna_kernel", sensors=manna_sensors,
    actuator=manna_actuator, mass=lambda p: p.M))
register_family(PlantFamily(
    "magnetoshield", MagnetoShieldPlant, MagnetoShieldParams,
    build=lambda params, name, **o: MagnetoShieldPlant(params=params, name=name),
    theta=MAGNETOSHIELD_THETA, kernel="maglab.plants.magnetoshield_kernel",
    sensors=magnetoshield_sensors, actuator=magnetoshield_actuator, mass=lambda p: p.m))
register_family(PlantFamily(
    "platen", PlatenPlant, PlatenParams,
    build=lambda params, name, **o: PlatenPlant(params=params, name=name),
    mass=lambda p: p.M,
    preset_files=False))  # integer and boolean parameters; no kernel: its own methods


_BUILT_IN.update(_FAMILIES)


@dataclass(frozen=True)
class PresetInfo:
    """A named plant preset: a one-line description, the seed it comes from, a factory.

    ``factory(**options)`` builds the plant; options are the plant's keyword options (for the
    Inteco presets ``model=`` and ``coils=``).
    """

    name: str
    description: str
    seed: str
    factory: Callable[..., object]


_REGISTRY: dict[str, PresetInfo] = {}


def register_preset(info: PresetInfo) -> None:
    """Add a preset to the registry (a later registration of the same name replaces it)."""
    _REGISTRY[info.name] = info


def presets() -> tuple[PresetInfo, ...]:
    """All registered presets, sorted by name."""
    return tuple(_REGISTRY[k] for k in sorted(_REGISTRY))


def preset_names() -> tuple[str, ...]:
    return tuple(sorted(_REGISTRY))


def get_plant(name: str, **options):
    """Build the plant of preset ``name``; raises :class:`UnknownPreset` naming the known ones."""
    if not isinstance(name, str):
        raise UnknownPreset(f"a plant preset is a name ({', '.join(preset_names())}), got "
                            f"{name!r}")
    try:
        info = _REGISTRY[name]
    except KeyError:
        close = difflib.get_close_matches(str(name), list(_REGISTRY), n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise UnknownPreset(
            f"unknown plant preset {name!r}{hint}; known presets: {', '.join(preset_names())}"
        ) from None
    return info.factory(**options)


def _inteco(name: str, params: IntecoParams):
    def factory(*, model: str = "reduced", coils: str = "single"):
        return IntecoPlant(params=params, model=model, coils=coils, name=name)

    return factory


#: Table 4 inductance coefficients (the first, current-step identification of section 4.4).
INTECO_TABLE4 = replace(
    IntecoParams(),
    L0=6.122809e-2,
    az=1.837302e2,
    Lz=3.438228e-2,
    aI=4.759750,
    bI=6.704755e-1,
    LI=3.831209e-2,
)

#: What ran on the real rig (shared data README): Table 5 inductance, m = 60.54 g.
INTECO_RIG = replace(IntecoParams(), m=0.06054)

register_preset(
    PresetInfo(
        "manna",
        "textbook voltage-driven levitator, 1 kg ball, R = 5 ohm, L = 100 mH (Table I)",
        "003 Manna",
        lambda: MannaPlant(MannaParams()),
    )
)
register_preset(
    PresetInfo(
        "magnetoshield",
        "AutomationShield MagnetoShield: 0.74 g permanent magnet under a coil, Hall sensor, "
        "8-bit DAC (Mihalik's identified model)",
        "AutomationShield (Takacs et al., Sensors 2024)",
        lambda: MagnetoShieldPlant(MagnetoShieldParams()),
    )
)
register_preset(
    PresetInfo(
        "agh",
        "AGH rig: 55 g ball, current-controlled coil, L(x) of Table 4.1, F_max = 4.4 mg "
        "(u <= 4.21 V)",
        "000 Bania",
        lambda: AghPlant(AGH_RIG_PARAMS),
    )
)
register_preset(
    PresetInfo(
        "agh-da",
        "AGH rig with the D/A range as the control limit (u <= 10 V, ~23 mg at 15 mm)",
        "000 Bania",
        lambda: AghPlant(AghParams(), name="agh-da"),
    )
)
register_preset(
    PresetInfo(
        "inteco",
        "Inteco MLS2EM, upper coil, report Tables 1, 3, 5 (m = 61.57 g)",
        "001 Bocchietti et al.",
        _inteco("inteco", IntecoParams()),
    )
)
register_preset(
    PresetInfo(
        "inteco-table4",
        "Inteco MLS2EM with the first inductance identification (Table 4)",
        "001 Bocchietti et al.",
        _inteco("inteco-table4", INTECO_TABLE4),
    )
)
register_preset(
    PresetInfo(
        "inteco-rig",
        "Inteco MLS2EM as run on the real rig: Table 5, m = 60.54 g (data README)",
        "001 Bocchietti et al. + ../shared/data/inteco-mls",
        _inteco("inteco-rig", INTECO_RIG),
    )
)


# seed 002's platen: declared calibrations, each solved exactly on a group of the seed's facts
# (maglab.plants.platen.presets); the default "platen" is platen-gap105
from maglab.plants.platen.presets import SEED_LABEL, build_preset, describe_preset  # noqa: E402

for _name in ("platen", "platen-gap60", "platen-gap105"):
    register_preset(PresetInfo(_name, describe_preset(_name), SEED_LABEL,
                               partial(build_preset, _name)))
