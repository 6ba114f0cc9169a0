"""A permanent-magnet levitator: AutomationShield's MagnetoShield (a small neodymium magnet
held under a coil, a Hall sensor under the magnet, the coil driven through a D/A converter).

Source: the AutomationShield project, github.com/gergelytakacs/AutomationShield, the
"alternative" (permanent-magnet) model of J. Mihalík's thesis as the project publishes it
(``simulink/examples/MagnetoShield/MagnetoShield_AlternativeModel_Examples/Identification/
Non_linear/Magneto_Nonlin_CT.m`` and ``Linearization_Alternative.m``), and the device API
``src/MagnetoShield.h`` / ``.cpp`` (sensor chain, travel, D/A converter); the device is
described in G. Takács et al., "MagnetoShield: A Novel Open-Source Magnetic Levitation
Benchmark Device for Mechatronics Education and Research", Sensors 24(2), 538, 2024.

Model (state ``x = [y, v, i]``: the magnet's distance below the coil, its velocity, positive
downwards, and the coil current; input the coil voltage ``u``)::

    y' = v
    v' = g - Km i / (m y^4) - C v           dipole-dipole force, linear in the current
    i' = (u - R i + Ke v / y^4) / L         the magnet's motion induces a voltage in the coil

The force on a permanent magnet is linear in the current (its sign follows the current; the
driver is unipolar, ``u in [0, u_max]``) and falls as ``1/y^4``; an iron ball's would be
``i^2/y^2`` (the voltage-driven ``manna`` family with its force constant ``K``). The
project's identified values (``Magneto_Nonlin_CT.m``): ``m = 0.74 g``, ``R = 213.5237 ohm``,
``L = 0.39071 H``, ``Km = 1.8752e-8 N m^4/A``, ``Ke = 4.4449e-7 V s m^3``, ``C = 0``.

Travel (``MagnetoShield.h``): the coil sits 20 mm above the ground (``EMAGNET_HEIGHT``), the
magnet's top moves between 3 mm (on the ground) and 8 mm (against the stop) above it
(``MAGNET_LOW``, ``MAGNET_HIGH``): ``y in [12, 17] mm``.

Measurement chain (API, releases R2/R3): the Hall sensor reads the magnet's flux density as a
voltage ``v = 2.5 V - S B`` (A1302, ``S = 1.3 mV/G``; R4's DRV5055 has 1.25 mV/G) through a
10-bit converter over 3.3 V
(one step ``3.3/1023 V``, the API's ``ARES3V3``); the API turns it into a distance with its
two-point power calibration ``y = p1 B^p2`` (mm, gauss; ``D_P1_DEF = 3.2331``,
``D_P2_DEF = 0.220571``), which maglab inverts exactly (:class:`HallPositionSensor`); at the
ends of the travel it reads 28 and 621 converter steps, the API's saturation constants
``HALL_LSAT`` (R3) and ``HALL_HSAT`` (R4). The current is read through a gain of 33.33 mA/V
(``IGAIN``) on the same converter. The noise of each reading (one converter step by default)
is our assumption; the API gives none.

Actuator: the coil voltage through a D/A converter of ``dac_bits`` bits over ``[0, u_max]``
(releases R1/R2: the 8-bit PCF8591; R3 on: the 12-bit MCP4725, ``dac_bits = 12``); the
R1/R2 MOSFET stage's nonlinear level-to-voltage map, which the API inverts, is not modelled:
the levels are uniform in voltage. ``u_max = 10 V`` is the R3 API's default output range
(``voltageRef``).

The compiled kernel (:mod:`maglab.plants.magnetoshield_kernel`, the parameter vector
:data:`MAGNETOSHIELD_THETA`) runs it in the compiled loop, the batch, the virtual rig and the
EKF/NMPC models like the other families; the Hall characteristic is read there too.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from maglab.errors import InfeasibleOperatingPoint, ParameterError
from maglab.plants.base import Signal, as_state_input, check_params, position_target
from maglab.plants.family import ActuatorSpec, ParamVector, SensorSpec
from maglab.plants.sensors import HallPositionSensor
from maglab.validation import integer

__all__ = ["MagnetoShieldParams", "MagnetoShieldPlant", "magnetoshield_sensors",
           "magnetoshield_actuator", "MAGNETOSHIELD_THETA"]


@dataclass(frozen=True)
class MagnetoShieldParams:
    """Parameters of a permanent-magnet levitator (defaults: the MagnetoShield, see the module
    docstring for the sources), SI unless the name says otherwise.

    Attributes
    ----------
    m : float
        Magnet mass [kg] (0.74 g).
    R : float
        Coil resistance [ohm] (213.5237).
    L : float
        Coil inductance [H] (0.39071).
    Km : float
        Force constant [N m^4/A]: the force ``Km i / y^4`` (1.8752e-8).
    Ke : float
        Induction constant [V s m^3]: the voltage ``Ke v / y^4`` (4.4449e-7).
    C : float
        Viscous damping of the magnet [1/s] (0, as published).
    g : float
        Gravitational acceleration [m/s^2].
    u_max : float
        Largest coil voltage [V] (10 V).
    y_min, y_max : float
        Travel [m]: the stop near the coil and the ground (12 mm, 17 mm).
    dac_bits : int
        Resolution of the coil-voltage D/A converter over ``[0, u_max]`` (8: R1/R2's PCF8591);
        0 for an ideal actuator.
    adc_bits : int
        Resolution of the converter that reads the Hall sensor and the current (10).
    adc_reference : float
        Its full-scale voltage [V] (3.3); one step is ``adc_reference / (2^adc_bits - 1)``.
    hall_offset : float
        Hall sensor output without field [V] (2.5).
    hall_sensitivity : float
        Hall sensor sensitivity [V/G] (1.3e-3, A1302).
    hall_p1, hall_p2 : float
        The distance calibration ``y/mm = hall_p1 (B/G)^hall_p2`` (3.2331, 0.220571: the
        API's defaults; its ``calibration()`` finds a rig's own).
    current_gain : float
        Current sensing gain [A/V] (0.03333: 33.33 mA/V).
    sensor_noise : float
        Standard deviation of the Hall voltage noise [V] (default: one converter step, our
        assumption).
    current_noise : float
        Standard deviation of the current reading's noise [A] (default: one step, ours).
    """

    m: float = 0.74e-3
    R: float = 213.5237
    L: float = 0.39071
    Km: float = 1.8752e-8
    Ke: float = 4.4449e-7
    C: float = 0.0
    g: float = 9.81
    u_max: float = 10.0
    y_min: float = 0.012
    y_max: float = 0.017
    dac_bits: int = 8
    adc_bits: int = 10
    adc_reference: float = 3.3
    hall_offset: float = 2.5
    hall_sensitivity: float = 1.3e-3
    hall_p1: float = 3.2331
    hall_p2: float = 0.220571
    current_gain: float = 100.0 / 3000.0
    sensor_noise: float = 3.3 / 1023
    current_noise: float = 3.3 / 1023 * 100.0 / 3000.0

    def __post_init__(self) -> None:
        for name, lowest in (("dac_bits", 0), ("adc_bits", 1)):
            bits = integer(getattr(self, name), who="MagnetoShieldParams", name=name,
                           minimum=lowest)
            if bits > 32:
                raise ParameterError(f"MagnetoShieldParams.{name} must be at most 32, got {bits}")
            object.__setattr__(self, name, bits)
        check_params(self, positive=("m", "R", "L", "Km", "g", "u_max", "y_min", "y_max",
                                     "adc_reference", "hall_offset", "hall_sensitivity",
                                     "hall_p1", "hall_p2", "current_gain"),
                     nonnegative=("Ke", "C", "sensor_noise", "current_noise"))
        if not self.y_min < self.y_max:
            raise ParameterError(f"MagnetoShieldParams: y_min {self.y_min} must be < y_max "
                                 f"{self.y_max}")

    @property
    def adc_step(self) -> float:
        """One step of the reading converter [V]."""
        return self.adc_reference / (2**self.adc_bits - 1)

    @property
    def dac_step(self) -> float | None:
        """One step of the coil-voltage converter [V] (``None``: ideal)."""
        return None if self.dac_bits == 0 else self.u_max / (2**self.dac_bits - 1)

    def position_sensor(self) -> HallPositionSensor:
        """The Hall sensor's characteristic over the travel."""
        return HallPositionSensor(offset=self.hall_offset, sensitivity=self.hall_sensitivity,
                                  p1=self.hall_p1, p2=self.hall_p2, x_min=self.y_min,
                                  x_max=self.y_max)


MAGNETOSHIELD_THETA = ParamVector.of(MagnetoShieldParams)


def magnetoshield_sensors(plant, noise: bool) -> tuple[SensorSpec, ...]:
    """The position through the Hall characteristic and the converter (noise in volts), the
    current through the current-sense gain and the same converter."""
    p = plant.params
    return (SensorSpec(p.sensor_noise if noise else 0.0, quantum=p.adc_step,
                       characteristic=plant.sensor),
            SensorSpec(p.current_noise if noise else 0.0, quantum=p.adc_step * p.current_gain))


def magnetoshield_actuator(plant) -> ActuatorSpec:
    """The coil voltage's D/A converter: ``dac_bits`` levels uniform over ``[0, u_max]``."""
    return ActuatorSpec(quantum=plant.params.dac_step)


@dataclass(frozen=True)
class MagnetoShieldPlant:
    """Permanent-magnet levitator: ``x = [y, v, i]``, ``u = [u]``, outputs ``[y, i]``."""

    params: MagnetoShieldParams = field(default_factory=MagnetoShieldParams)
    name: str = "magnetoshield"

    states = (
        Signal("y", "m", "magnet distance below the coil"),
        Signal("v", "m/s", "magnet velocity, positive downwards"),
        Signal("i", "A", "coil current"),
    )
    inputs = (Signal("u", "V", "coil voltage"),)
    outputs = (
        Signal("y", "m", "magnet position (Hall sensor through its calibration)"),
        Signal("i", "A", "coil current"),
    )
    default_outputs = ("y",)
    position_index = 0
    current_index = 2

    @property
    def sensor(self) -> HallPositionSensor:
        return self.params.position_sensor()

    @property
    def input_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        return np.array([0.0]), np.array([self.params.u_max])

    @property
    def position_bounds(self) -> tuple[float, float]:
        return self.params.y_min, self.params.y_max

    @property
    def current_limits(self) -> tuple[float, float]:
        return 0.0, self.params.u_max / self.params.R

    def f(self, x, u):
        """The model of the module docstring."""
        p = self.params
        if (type(x) is np.ndarray and x.shape == (3,) and type(u) is np.ndarray
                and u.shape == (1,)):
            # one state (the simulator's Python loop, e.g. under a nonlinear controller):
            # scalar arithmetic, 5 us a call against 46 us on the broadcasting path below
            y, v, i = (float(c) for c in x)
            y4 = y * y * y * y
            if y4 > 0.0:
                return np.array([v, p.g - p.Km * i / (p.m * y4) - p.C * v,
                                 (float(u[0]) - p.R * i + p.Ke * v / y4) / p.L])
        x, u = as_state_input(self, x, u)
        y, v, i = x[..., 0], x[..., 1], x[..., 2]
        y4 = y**4
        return np.stack([v, p.g - p.Km * i / (p.m * y4) - p.C * v,
                         (u[..., 0] - p.R * i + p.Ke * v / y4) / p.L], axis=-1)

    def h(self, x, u):
        x, u = as_state_input(self, x, u)
        return np.stack([x[..., 0], x[..., 2]], axis=-1)

    def jacobians(self, x, u):
        """The Jacobian of ``f`` (``Linearization_Alternative.m`` at any state)."""
        x, u = as_state_input(self, x, u)
        p = self.params
        y, v, i = x[..., 0], x[..., 1], x[..., 2]
        A = np.zeros(x.shape + (3,))
        A[..., 0, 1] = 1.0
        A[..., 1, 0] = 4.0 * p.Km * i / (p.m * y**5)
        A[..., 1, 1] = -p.C
        A[..., 1, 2] = -p.Km / (p.m * y**4)
        A[..., 2, 0] = -4.0 * p.Ke * v / (p.L * y**5)
        A[..., 2, 1] = p.Ke / (p.L * y**4)
        A[..., 2, 2] = -p.R / p.L
        B = np.zeros(x.shape + (1,))
        B[..., 2, 0] = 1.0 / p.L
        return A, B

    def output_jacobians(self, x, u):
        x, u = as_state_input(self, x, u)
        C = np.zeros(x.shape[:-1] + (2, 3))
        C[..., 0, 0] = 1.0
        C[..., 1, 2] = 1.0
        return C, np.zeros(x.shape[:-1] + (2, 1))

    def holding_current(self, position):
        """``i0 = g m y0^4 / Km`` [A], vectorised."""
        p = self.params
        return p.g * p.m * np.asarray(position, dtype=float) ** 4 / p.Km

    def feasible_positions(self) -> tuple[float, float]:
        """The travel the driver can hold: ``y0 <= (Km u_max / (R g m))^(1/4)``."""
        p = self.params
        return p.y_min, min(p.y_max, (p.Km * p.u_max / (p.R * p.g * p.m)) ** 0.25)

    def equilibrium(self, *, y=None, position=None):
        """``x0 = [y0, 0, g m y0^4 / Km]``, ``u0 = R i0``."""
        y0 = position_target("y", y, position)
        p = self.params
        lo, hi = self.position_bounds
        feasible = self.feasible_positions()
        rng = f"feasible y in [{feasible[0] * 1e3:.4g}, {feasible[1] * 1e3:.4g}] mm"
        if not math.isfinite(y0) or not lo <= y0 <= hi:
            raise InfeasibleOperatingPoint(
                f"{self.name}: y = {y0 * 1e3:.4g} mm is outside the travel "
                f"[{lo * 1e3:.4g}, {hi * 1e3:.4g}] mm; {rng}",
                reason="outside travel", feasible_range=feasible)
        i0 = float(self.holding_current(y0))
        if i0 > self.current_limits[1]:
            raise InfeasibleOperatingPoint(
                f"{self.name}: holding y = {y0 * 1e3:.4g} mm needs i = {i0 * 1e3:.4g} mA but "
                f"the driver gives at most {self.current_limits[1] * 1e3:.4g} mA (u <= "
                f"{p.u_max:g} V); {rng}", reason="current limit", feasible_range=feasible)
        return np.array([y0, 0.0, i0]), np.array([p.R * i0])
