"""What a run's set-up computes from the plant, the design and the reference alone, remembered.

``simulate`` around the compiled loop spent ~2.5 ms of Python per call (issue 12) on work that
repeated runs of one plant, design and reference redo identically: the plant's signal counts
and bounds, the sampled reference and the verdict's window, the compiled plan and the loop's
constant records. Each table here is keyed by frozen, hashable values (the plant, maglab's own
reference objects, the sensor model) or by the identity of an immutable object that the entry
itself holds (a design's read-only linear form, a cached array), so that a hit returns exactly
what a fresh computation would; anything unhashable is computed afresh. Cached arrays are
read-only (a caller copies what it hands on). Tables are small and bounded (cleared at 64
entries).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

__all__ = ["memo", "PlantFacts", "plant_facts", "reference_samples", "is_pure_reference"]

_LIMIT = 64
_BY_IDENTITY: dict = {}


def memo(table: dict, key, compute, *, same: tuple = ()):
    """``compute()`` remembered under ``key`` (recomputed when the key is not hashable, also
    through ``same``: an unhashable object may hold arrays its owner changes in place).

    ``same``: entries of the key (a tuple, or the key itself) found by identity first: a
    frozen dataclass (a plant, a reference, a sensor model) hashes all its fields at every
    lookup, which the simulator did ~15 times a call, each a cold walk over the fields after
    the loop's kernel; the identity entry holds the objects, so that their ids stay theirs.
    """
    if same:
        parts = key if isinstance(key, tuple) else (key,)
        ids = {id(s) for s in same}  # live objects (the key holds them): an id is theirs
        fast = (id(table), *[("id", id(o)) if id(o) in ids else o for o in parts])
        try:
            return _BY_IDENTITY[fast][1]
        except KeyError:
            try:
                hash(key)
            except TypeError:  # an unhashable part (a loop whose actuator holds arrays):
                return compute()  # its contents may change between calls, never remembered
            value = memo(table, key, compute)
            if len(_BY_IDENTITY) >= 4 * _LIMIT:
                _BY_IDENTITY.clear()
            _BY_IDENTITY[fast] = (parts, value)
            return value
        except TypeError:
            pass
    try:
        return table[key]
    except KeyError:
        pass
    except TypeError:  # an unhashable plant, reference or sensor model: no memo
        return compute()
    value = compute()
    if len(table) >= _LIMIT:
        table.clear()
    table[key] = value
    return value


class PlantFacts(NamedTuple):
    """A plant's sizes, names and bounds (its properties rebuild their tuples at every call)."""

    n: int
    m: int
    p: int
    state_names: tuple[str, ...]
    input_names: tuple[str, ...]
    output_names: tuple[str, ...]
    position_bounds: tuple[float, float]


_FACTS: dict = {}


def plant_facts(plant) -> PlantFacts:
    """The :class:`PlantFacts` of ``plant`` (frozen plants: remembered per plant)."""

    def compute():
        states, inputs, outputs = plant.states, plant.inputs, plant.outputs
        lo, hi = plant.position_bounds
        return PlantFacts(len(states), len(inputs), len(outputs),
                          tuple(s.name for s in states), tuple(s.name for s in inputs),
                          tuple(s.name for s in outputs), (float(lo), float(hi)))

    return memo(_FACTS, plant, compute, same=(plant,))


def is_pure_reference(reference) -> bool:
    """Whether ``reference`` is one of maglab's frozen reference objects
    (:mod:`maglab.sim.references`), whose samples depend on its fields alone; a user's own
    function may change between calls and is sampled afresh every time."""
    return type(reference).__module__ == "maglab.sim.references"


_SAMPLES: dict = {}


def reference_samples(reference, steps: int, Ts: float, sample):
    """``sample()`` (the reference at the ``steps`` sample times, read-only), remembered per
    ``(reference, steps, Ts)`` for :func:`is_pure_reference` references."""
    if not is_pure_reference(reference):
        return sample()

    def compute():
        values = np.array(sample(), dtype=float)
        values.setflags(write=False)
        return values

    return memo(_SAMPLES, (reference, int(steps), float(Ts)), compute, same=(reference,))
