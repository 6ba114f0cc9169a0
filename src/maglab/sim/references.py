"""Reference signals for the position set point [m] as functions of time [s].

Every reference is a frozen object with ``__call__(t) -> r`` (vectorised over ``t``) and a
``duration`` hint [s]. The standard tests of the seeds:

* seed 001 section 8.1.1: ``stairs`` (8 -> 12 mm in 1 mm steps) and ``updown`` (+-2 mm around
  10 mm); 8.1.2: ``sine-fast`` and ``sine-slow`` (stepped sines, 8-12 mm); 8.2:
  ``sine-smooth``; all timed as in the rig's closed-loop logs (data README);
* seed 000 Figs 6.3/6.8: ``square`` (mean 15 mm, amplitude 1.5 mm, 0.5 Hz);
* ``step`` (10 -> 12 mm at 1 s, the rig's step test);
* ``shield-stairs``: the MagnetoShield's travel (12-17 mm), the pre-set trajectory of
  AutomationShield's ``MagnetoShield_PID.ino`` (14, 13, 14, 15, 14 mm, 1000 samples of 5 ms
  each);
* ``file:PATH``: a CSV (columns ``t``/``time`` and ``r``/``reference``) or a MATLAB ``.mat`` file
  (a closed-loop ``logouts`` array: rows 0 and 1 are time and reference), held between samples.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from maglab.errors import DataFormatError, ParameterError
from maglab.validation import check_record, input_file, real

__all__ = [
    "Constant",
    "Step",
    "Staircase",
    "SteppedSine",
    "Sine",
    "Square",
    "Sampled",
    "REFERENCE_NAMES",
    "reference_by_name",
    "load_reference",
]


@dataclass(frozen=True)
class Constant:
    """``r(t) = value``."""

    value: float
    duration: float = 5.0

    def __post_init__(self) -> None:
        check_record(self, positive=("duration",))

    def __call__(self, t):
        return np.full_like(np.asarray(t, dtype=float), self.value)


@dataclass(frozen=True)
class Step:
    """``initial`` until ``t_step``, then ``final``."""

    initial: float
    final: float
    t_step: float = 1.0
    duration: float = 5.0

    def __post_init__(self) -> None:
        check_record(self, positive=("duration",))

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        return np.where(t < self.t_step, self.initial, self.final)


@dataclass(frozen=True)
class Staircase:
    """Piecewise-constant levels, each held ``dwell`` seconds, starting at ``t0``.

    Before ``t0`` the first level holds; after the last level it stays.
    """

    levels: tuple[float, ...]
    dwell: float
    t0: float = 0.0
    end: float | None = None

    def __post_init__(self) -> None:
        check_record(self, positive=("dwell",))
        if isinstance(self.levels, str) or not isinstance(self.levels, list | tuple) \
                or not self.levels:
            raise ParameterError(f"Staircase.levels must be a non-empty list of positions [m], "
                                 f"got {self.levels!r}")
        levels = tuple(real(v, who="Staircase", name=f"levels[{i}]")
                       for i, v in enumerate(self.levels))
        object.__setattr__(self, "levels", levels)

    @property
    def duration(self) -> float:
        """``end`` if given, else the end of the last level."""
        return self.end if self.end is not None else self.t0 + self.dwell * len(self.levels)

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        k = np.clip(np.floor((t - self.t0) / self.dwell).astype(int), 0, len(self.levels) - 1)
        return np.asarray(self.levels, dtype=float)[k]


@dataclass(frozen=True)
class Sine:
    """``offset + amplitude sin(omega t)`` (omega in rad/s)."""

    offset: float
    amplitude: float
    omega: float
    duration: float = 15.0

    def __post_init__(self) -> None:
        check_record(self, positive=("duration",))

    @property
    def period(self) -> float:
        return 2 * np.pi / self.omega

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        return self.offset + self.amplitude * np.sin(self.omega * t)


@dataclass(frozen=True)
class SteppedSine:
    """A sine sampled and held every ``dwell`` seconds (seed 001 8.1.2; the rig's logs update
    the reference at 10 Hz: ``offset + amplitude sin(omega floor(t / dwell) dwell)``)."""

    offset: float
    amplitude: float
    omega: float
    dwell: float = 0.1
    duration: float = 15.0

    def __post_init__(self) -> None:
        check_record(self, positive=("dwell", "duration"))

    @property
    def period(self) -> float:
        return 2 * np.pi / self.omega

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        held = np.floor(t / self.dwell + 1e-9) * self.dwell
        return self.offset + self.amplitude * np.sin(self.omega * held)


@dataclass(frozen=True)
class Square:
    """``offset +- amplitude`` square wave of ``frequency`` [Hz] (seed 000 Figs 6.3, 6.8)."""

    offset: float
    amplitude: float
    frequency: float
    duration: float = 6.0

    def __post_init__(self) -> None:
        check_record(self, positive=("frequency", "duration"))

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        phase = np.mod(t * self.frequency, 1.0)
        return self.offset + np.where(phase < 0.5, self.amplitude, -self.amplitude)


@dataclass(frozen=True)
class Sampled:
    """A recorded reference, held between its samples (zero-order hold)."""

    times: np.ndarray = field(repr=False)
    values: np.ndarray = field(repr=False)
    source: str = ""

    def __post_init__(self) -> None:
        t = np.asarray(self.times, dtype=float)
        v = np.asarray(self.values, dtype=float)
        if t.ndim != 1 or t.shape != v.shape or t.size < 2:
            raise DataFormatError(
                f"{self.source or 'reference'}: time and reference must be 1-D of equal length "
                f">= 2, got {t.shape} and {v.shape}"
            )
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(v))):
            raise DataFormatError(f"{self.source or 'reference'}: non-finite samples")
        if np.any(np.diff(t) <= 0):
            raise DataFormatError(f"{self.source or 'reference'}: time must increase strictly")
        object.__setattr__(self, "times", t - t[0])
        object.__setattr__(self, "values", v)

    @property
    def duration(self) -> float:
        return float(self.times[-1])

    def __call__(self, t):
        t = np.asarray(t, dtype=float)
        k = np.clip(np.searchsorted(self.times, t, side="right") - 1, 0, self.values.size - 1)
        return self.values[k]


def _stairs():
    # the rig's multisteps_stairs logs: 10, 9, 8, 9, 10, 11, 12 mm, 2 s each (15 s run)
    return Staircase(levels=(10e-3, 9e-3, 8e-3, 9e-3, 10e-3, 11e-3, 12e-3), dwell=2.0,
                     end=15.0)


def _updown():
    # the rig's multisteps_updown logs: 10, 12, 10, 8, 10 mm, 3 s each (15 s run)
    return Staircase(levels=(10e-3, 12e-3, 10e-3, 8e-3, 10e-3), dwell=3.0)


_FACTORIES = {
    "step": lambda: Step(initial=10e-3, final=12e-3, t_step=1.0, duration=5.0),
    "stairs": _stairs,
    "updown": _updown,
    # the rig's sinusoidal_fast and sinusoidal_slow: 10 +- 2 mm, omega = 3 and 1 rad/s
    # ("period 2 s" and "6 s"), held at 10 Hz; sinusoidal_slow_linear is the smooth one
    "sine-fast": lambda: SteppedSine(offset=10e-3, amplitude=2e-3, omega=3.0),
    "sine-slow": lambda: SteppedSine(offset=10e-3, amplitude=2e-3, omega=1.0),
    "sine-smooth": lambda: Sine(offset=10e-3, amplitude=2e-3, omega=1.0),
    "square": lambda: Square(offset=15e-3, amplitude=1.5e-3, frequency=0.5, duration=6.0),
    # the AGH rig's standard test: that square wave (seed 000 Fig 6.3: mean 15 mm, amplitude
    # 1.5 mm, 0.5 Hz) after 1 s levitating at its mean, the design point (a rig's run starts
    # there, the ball held until released)
    "agh-square": lambda: Staircase(levels=tuple(v * 1e-3 for v in (15, 16.5, 13.5, 16.5,
                                                                     13.5, 16.5, 13.5)),
                                    dwell=1.0),
    # AutomationShield MagnetoShield_PID.ino: R[] = {14, 13, 14, 15, 14} mm, T = 1000 samples
    # of Ts = 5 ms each
    "shield-stairs": lambda: Staircase(levels=(14e-3, 13e-3, 14e-3, 15e-3, 14e-3), dwell=5.0),
    # issue 19: across the Inteco rig's travel, 4 -> 20 mm in 4 mm steps and back, 2 s each
    "travel-stairs": lambda: Staircase(levels=tuple(v * 1e-3 for v in (4, 8, 12, 16, 20, 16,
                                                                        12, 8, 4)), dwell=2.0),
    # the same with its top below the Inteco infrared sensor's 20 mm saturation
    "travel-stairs-18": lambda: Staircase(levels=tuple(v * 1e-3 for v in (4, 8, 12, 16, 18,
                                                                           16, 12, 8, 4)),
                                          dwell=2.0),
}

#: Names accepted by :func:`reference_by_name` (plus ``file:PATH``).
REFERENCE_NAMES = tuple(_FACTORIES)


def reference_by_name(name: str):
    """A standard reference by name, ``file:PATH`` to load one, or a length (``"60mm"``) for a
    constant set point."""
    if not isinstance(name, str):
        raise ParameterError(f"reference must be a name ({', '.join(REFERENCE_NAMES)}), file:PATH "
                             f"or a length such as '10mm', got {name!r}")
    if name.startswith("file:"):
        return load_reference(name[5:])
    if name and (name[0].isdigit() or name[0] == "."):
        from maglab.units import parse_quantity

        return Constant(parse_quantity(name, "length", name="reference"))
    try:
        return _FACTORIES[name]()
    except KeyError:
        raise ParameterError(
            f"unknown reference {name!r}; allowed: {', '.join(REFERENCE_NAMES)}, file:PATH or a "
            "constant position such as 10mm"
        ) from None


def load_reference(path) -> Sampled:
    """Load a reference from CSV (``t``/``time`` and ``r``/``reference`` columns) or ``.mat``."""
    path = input_file(path, what="file")
    if path.suffix.lower() == ".mat":
        from scipy.io import loadmat

        data = loadmat(path)
        if "logouts" in data:
            arr = np.asarray(data["logouts"], dtype=float)
            if arr.ndim != 2 or arr.shape[0] < 2:
                raise DataFormatError(f"{path}: 'logouts' must be an array with >= 2 rows")
            return Sampled(arr[0], arr[1], source=str(path))
        for tkey, rkey in (("t", "r"), ("time", "reference")):
            if tkey in data and rkey in data:
                return Sampled(np.ravel(data[tkey]), np.ravel(data[rkey]), source=str(path))
        raise DataFormatError(f"{path}: expected a 'logouts' array or 't' and 'r' variables")
    if path.suffix.lower() == ".csv":
        import csv

        from maglab.outputs import check_input_file

        with check_input_file(path, what="reference file").open(newline="") as fh:
            reader = csv.DictReader(fh)
            rows = list(reader)
            header = [str(k).strip().lower() for k in reader.fieldnames or ()]
        if not rows:
            raise DataFormatError(f"{path}: empty CSV")
        for line, row in enumerate(rows, start=2):  # DictReader keys extras under None
            if None in row or None in row.values():
                raise DataFormatError(f"{path}: line {line}: expected {len(header)} values "
                                      f"({', '.join(header)}), got another count")
        cols = {k.strip().lower(): k for k in rows[0]}
        tcol = cols.get("t") or cols.get("time")
        rcol = cols.get("r") or cols.get("reference")
        if tcol is None or rcol is None:
            raise DataFormatError(
                f"{path}: CSV needs columns 't' (or 'time') and 'r' (or 'reference'), "
                f"found {', '.join(rows[0])}"
            )
        extra = [k for k in header if k not in ("t", "time", "r", "reference")]
        if extra:
            raise DataFormatError(f"{path}: column {extra[0]!r} is not a reference column; "
                                  "allowed: t (or time), r (or reference)")
        try:
            t = np.array([float(row[tcol]) for row in rows])
            r = np.array([float(row[rcol]) for row in rows])
        except ValueError as exc:
            raise DataFormatError(f"{path}: non-numeric value ({exc})") from None
        return Sampled(t, r, source=str(path))
    raise DataFormatError(f"{path}: unknown reference file type; use .csv or .mat")
