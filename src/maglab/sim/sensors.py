"""Measurement chain: noise, sensor characteristic, saturation and ADC quantization.

A :class:`SensorModel` holds one :class:`OutputSensor` per plant output (in the plant's
output order). Each sample, :meth:`SensorModel.measure` maps the true outputs to what the
controller sees. Noise comes only from the ``rng`` passed in (``numpy.random.Generator``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from maglab.errors import ParameterError

__all__ = ["OutputSensor", "SensorModel", "default_sensors", "ADC_12BIT_10V"]

#: Quantum of a 12-bit converter over +-10 V (seed 000 section 2.2: 20 V / 4096 = 4.88 mV).
ADC_12BIT_10V = 20.0 / 4096


@dataclass(frozen=True)
class OutputSensor:
    """One measured output.

    Attributes
    ----------
    noise_std : float
        Standard deviation of additive white Gaussian noise, in the output's SI unit, or in
        volts when ``characteristic`` is set (the noise is then on the sensor voltage).
    quantum : float | None
        Quantization step (same unit as the noise); ``None`` for none.
    low, high : float | None
        Saturation range of the reading (SI output units).
    characteristic : object | None
        A static sensor characteristic with ``voltage(x)`` and ``position(v)`` (e.g.
        :data:`maglab.plants.AGH_SENSOR`): the chain is then x -> voltage -> noise ->
        quantization -> inverse characteristic (seed 000 section 4.2).
    """

    noise_std: float = 0.0
    quantum: float | None = None
    low: float | None = None
    high: float | None = None
    characteristic: object | None = None

    def __post_init__(self) -> None:
        if not (np.isfinite(self.noise_std) and self.noise_std >= 0):
            raise ParameterError(f"OutputSensor.noise_std must be >= 0, got {self.noise_std!r}")
        if self.quantum is not None and not (np.isfinite(self.quantum) and self.quantum > 0):
            raise ParameterError(f"OutputSensor.quantum must be > 0 or None, got {self.quantum!r}")

    def without_noise(self) -> OutputSensor:
        return OutputSensor(0.0, self.quantum, self.low, self.high, self.characteristic)

    def read(self, value: float, noise: float) -> float:
        """The reading for true ``value`` and a standard normal draw ``noise``."""
        if self.characteristic is not None:
            v = float(self.characteristic.voltage(value)) + self.noise_std * noise
            if self.quantum is not None:
                v = np.round(v / self.quantum) * self.quantum
            out = float(self.characteristic.position(v))
        else:
            out = value + self.noise_std * noise
            if self.quantum is not None:
                out = np.round(out / self.quantum) * self.quantum
        if self.low is not None:
            out = max(out, self.low)
        if self.high is not None:
            out = min(out, self.high)
        return out


@dataclass(frozen=True)
class SensorModel:
    """The measurement chain of every plant output, in order."""

    outputs: tuple[OutputSensor, ...]

    def measure(self, y_true: np.ndarray, rng: np.random.Generator | None) -> np.ndarray:
        """Measured outputs ``(p,)`` for the true outputs ``y_true`` ``(p,)``."""
        if len(y_true) != len(self.outputs):
            raise ParameterError(
                f"SensorModel has {len(self.outputs)} outputs, the plant gives {len(y_true)}"
            )
        noisy = any(s.noise_std > 0 for s in self.outputs)
        if noisy and rng is None:
            raise ParameterError("sensor noise needs an rng (numpy.random.default_rng(seed))")
        draws = rng.standard_normal(len(self.outputs)) if noisy else np.zeros(len(self.outputs))
        return np.array([s.read(float(v), float(n))
                         for s, v, n in zip(self.outputs, y_true, draws, strict=True)])

    def without_noise(self) -> SensorModel:
        return SensorModel(tuple(s.without_noise() for s in self.outputs))

    @property
    def is_ideal(self) -> bool:
        return all(s.noise_std == 0 and s.quantum is None and s.low is None and s.high is None
                   and s.characteristic is None for s in self.outputs)


def default_sensors(plant, *, noise: bool = True) -> SensorModel:
    """The measurement chain of each rig as its seed describes it.

    * Inteco (seed 001 Table 2): position noise 2.684e-5 m, current noise 6.483e-3 A; the
      infrared sensor saturates at about 20 mm (section 4.2.1).
    * AGH (seed 000 section 2.2, Table 4.1): position through the sensor polynomial with a
      12-bit +-10 V converter (4.88 mV) and 1 LSB of voltage noise; current through the 0.47 ohm
      shunt with 15 mV of noise and the same converter.
    * Others: ideal.
    """
    kind = type(plant).__name__
    outputs = [s.name for s in plant.outputs]
    sensors = []
    for out in outputs:
        if kind == "IntecoPlant":
            if out == "z":
                sensors.append(OutputSensor(2.684386e-5 if noise else 0.0, low=0.0, high=0.020))
            else:
                sensors.append(OutputSensor(6.482599e-3 if noise else 0.0))
        elif kind == "AghPlant":
            if out == "x1":
                sensors.append(OutputSensor(ADC_12BIT_10V if noise else 0.0, quantum=ADC_12BIT_10V,
                                            characteristic=plant.sensor))
            else:
                shunt = 0.47
                sensors.append(OutputSensor(0.015 / shunt if noise else 0.0,
                                            quantum=ADC_12BIT_10V / shunt))
        else:
            sensors.append(OutputSensor())
    return SensorModel(tuple(sensors))
