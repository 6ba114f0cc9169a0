"""The Inteco MLS2EM two-coil rig (seed 001, Bocchietti, Cianca, Orazzo).

A ferromagnetic ball between an upper and a lower electromagnet, both driven by PWM.
``z`` is the distance of the ball below the upper coil, positive downwards; ``v = z'``.

Inductance (eq. 7), the lower coil mirrored at ``H - 2r - z``::

    L1(z, I1) = L0 + Lz exp(-az z)           + LI atan(aI I1 - bI)
    L2(z, I2) = L0 + Lz exp(-az (H - 2r - z)) + LI atan(aI I2 - bI)

PWM duty cycle to voltage with its dead zone (eq. 13): ``V = k U + c`` for ``U >= U_min``,
``V = V_min`` below, ``U_min = (V_min - c) / k`` (Table 3: 5.179 %).

Models:

* ``model="reduced"`` (default) is eq. (14): ``v' = (1/2 L1_z I1^2 + 1/2 L2_z I2^2 + m g) / m``,
  ``I' = (-R I + V(U)) / L(z, I)``.
* ``model="full"`` is the Lagrangian model of eq. (10): the current-dependent inductance terms
  ``(1/2 L_II I^2 + 2 L_I I + L)`` multiply ``I'``, the motional EMF ``L_z z' I`` and the air drag
  ``1/2 Cd A rho z'|z'|`` are kept.

Configurations: ``coils="single"`` (default, eq. 25) has states ``[z, v, I1]`` and input
``[U1]``; the lower coil sits at its idle current ``V_min / R`` (as in eq. 26) and its small
force is kept. ``coils="double"`` has states ``[z, v, I1, I2]`` and inputs ``[U1, U2]``.

The report's Table 3 gives ``k`` in "V/%", but with ``U`` in [0, 1] (and ``U_min`` consistent
with ``V_min``) it is volts per unit duty cycle; the tests record it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from scipy.optimize import brentq

from maglab.errors import InfeasibleOperatingPoint, ParameterError
from maglab.plants.base import Signal, as_state_input, check_params, position_target
from maglab.plants.family import ParamVector, SensorSpec
from maglab.units import format_interval

__all__ = ["IntecoParams", "IntecoPlant", "INTECO_THETA", "inteco_sensors"]


@dataclass(frozen=True)
class IntecoParams:
    """Parameters of the Inteco MLS2EM rig, SI. Defaults: report Tables 1, 3 and 5.

    Attributes
    ----------
    m : float
        Ball mass [kg] (Table 1: 61.57 g).
    r : float
        Ball radius [m] (Table 1: 61.25 mm / 2).
    H : float
        Distance between the coils [m] (Table 1: 98 mm).
    R : float
        Coil resistance [ohm] (Table 1: 4.17), both coils.
    L0, Lz, LI : float
        Inductance terms of eq. (7) [H] (Table 5).
    az : float
        Position decay rate of the inductance [1/m] (Table 5).
    aI : float
        Current scale of the arctangent term [1/A] (Table 5).
    bI : float
        Offset of the arctangent term [1] (Table 5).
    k : float
        Slope of the PWM -> voltage map [V per unit duty cycle] (Table 3).
    c : float
        Intercept of the PWM -> voltage map [V] (Table 3).
    V_min : float
        Voltage in the dead ("black") zone [V] (Table 3).
    U_max : float
        Largest duty cycle [1].
    Cd : float
        Drag coefficient of the ball (full model only; a sphere at moderate Reynolds number).
    rho_air : float
        Air density [kg/m^3] (full model only; 20 degC).
    g : float
        Gravitational acceleration [m/s^2] (Table 1).
    """

    m: float = 0.06157
    r: float = 0.06125 / 2
    H: float = 0.098
    R: float = 4.17
    L0: float = 6.539244e-2
    az: float = 1.585423e2
    Lz: float = 4.044743e-2
    aI: float = 5.296552
    bI: float = 1.042271
    LI: float = 3.288792e-2
    k: float = 11.658
    c: float = -0.5608
    V_min: float = 0.043
    U_max: float = 1.0
    Cd: float = 0.47
    rho_air: float = 1.204
    g: float = 9.81

    def __post_init__(self) -> None:
        check_params(
            self,
            positive=("m", "r", "H", "R", "L0", "az", "Lz", "aI", "k", "U_max", "g"),
            nonnegative=("LI", "V_min", "Cd", "rho_air"),
        )
        if self.H <= 2 * self.r:
            raise ParameterError(
                f"IntecoParams.H must exceed the ball diameter 2r = {2 * self.r!r} m, "
                f"got {self.H!r}"
            )
        if not 0.0 <= self.U_min < self.U_max:
            raise ParameterError(
                f"IntecoParams: dead-zone end U_min = (V_min - c)/k = {self.U_min!r} must lie in "
                f"[0, U_max = {self.U_max!r}); check V_min, c and k"
            )

    @property
    def U_min(self) -> float:
        """End of the PWM dead zone, eq. (13): ``k U_min + c = V_min``."""
        return (self.V_min - self.c) / self.k

    @property
    def gap(self) -> float:
        """Travel of the ball between the coils, ``H - 2r`` [m]."""
        return self.H - 2.0 * self.r

    @property
    def drag_area(self) -> float:
        """``Cd A rho`` of the drag force ``1/2 Cd A rho v|v|`` [kg/m]."""
        return self.Cd * math.pi * self.r**2 * self.rho_air

    def voltage(self, U):
        """Eq. (13): coil voltage [V] for duty cycle ``U``."""
        U = np.asarray(U, dtype=float)
        return np.where(U >= self.U_min, self.k * U + self.c, self.V_min)

    def dvoltage(self, U):
        """Derivative of eq. (13), ``k`` outside the dead zone and 0 inside [V]."""
        U = np.asarray(U, dtype=float)
        return np.where(U >= self.U_min, self.k, 0.0)

    def duty_for_voltage(self, V):
        """Inverse of eq. (13) above the dead zone: ``U = (V - c) / k``."""
        return (np.asarray(V, dtype=float) - self.c) / self.k

    # --- inductance of eq. (7) and its derivatives; ``d`` is the distance to the coil face
    def L_position(self, d):
        """Position part ``Lz exp(-az d)`` [H]."""
        return self.Lz * np.exp(-self.az * np.asarray(d, dtype=float))

    def L_current(self, I):
        """Current part ``LI atan(aI I - bI)`` [H]."""
        return self.LI * np.arctan(self.aI * np.asarray(I, dtype=float) - self.bI)

    def L_current_derivatives(self, I):
        """``(dL/dI, d2L/dI2, d3L/dI3)`` of the arctangent term."""
        s = self.aI * np.asarray(I, dtype=float) - self.bI
        q = 1.0 + s**2
        d1 = self.LI * self.aI / q
        d2 = -2.0 * self.LI * self.aI**2 * s / q**2
        d3 = 2.0 * self.LI * self.aI**3 * (3.0 * s**2 - 1.0) / q**3
        return d1, d2, d3

    def inductance_upper(self, z, I):
        """``L1(z, I1)`` [H], eq. (7)."""
        return self.L0 + self.L_position(z) + self.L_current(I)

    def inductance_lower(self, z, I):
        """``L2(z, I2)`` [H], eq. (7) mirrored at ``H - 2r - z``."""
        return self.L0 + self.L_position(self.gap - np.asarray(z, dtype=float)) + self.L_current(I)

    def force_upper(self, z, I):
        """Magnetic force of the upper coil on the ball, eq. (33): ``1/2 dL1/dz I^2`` [N] (< 0:
        upwards)."""
        return -0.5 * self.az * self.L_position(z) * np.asarray(I, dtype=float) ** 2

    def force_lower(self, z, I):
        """Force of the lower coil, ``1/2 dL2/dz I^2`` [N] (> 0: downwards)."""
        d = self.gap - np.asarray(z, dtype=float)
        return 0.5 * self.az * self.L_position(d) * np.asarray(I, dtype=float) ** 2

    @property
    def idle_current(self) -> float:
        """Current of a coil left in the dead zone, ``V_min / R`` [A]."""
        return self.V_min / self.R

    @property
    def max_current(self) -> float:
        """Steady current at full duty cycle, ``V(U_max) / R`` [A]."""
        return float(self.voltage(self.U_max)) / self.R


#: The compiled kernel's parameter vector (:mod:`maglab.plants.inteco_kernel`): every field,
#: then what the right-hand side would otherwise recompute at each call.
INTECO_THETA = ParamVector.of(IntecoParams, derived=(
    ("U_min", lambda p: p.U_min), ("gap", lambda p: p.gap),
    ("idle_current", lambda p: p.idle_current), ("drag_area", lambda p: p.drag_area),
    ("e1e2", lambda p: p.Lz * p.Lz * math.exp(-p.az * p.gap)),  # e1 e2 = Lz^2 exp(-az gap)
))


def inteco_sensors(plant, noise: bool) -> tuple[SensorSpec, ...]:
    """Seed 001 Table 2: position noise 2.684e-5 m, current noise 6.483e-3 A; the infrared
    sensor saturates at about 20 mm (section 4.2.1)."""
    return tuple(SensorSpec(2.684386e-5 if noise else 0.0, low=0.0, high=0.020) if s.name == "z"
                 else SensorSpec(6.482599e-3 if noise else 0.0) for s in plant.outputs)


Model = Literal["reduced", "full"]
Coils = Literal["single", "double"]


_I2 = Signal("I2", "A", "lower coil current")
#: the signals by ``coils`` (made once: the plant's properties are read every sample)
_STATES = {"single": (Signal("z", "m", "ball distance below the upper coil"),
                      Signal("v", "m/s", "ball velocity, positive downwards"),
                      Signal("I1", "A", "upper coil current"))}
_STATES["double"] = _STATES["single"] + (_I2,)
_INPUTS = {"single": (Signal("U1", "1", "upper coil PWM duty cycle"),)}
_INPUTS["double"] = _INPUTS["single"] + (Signal("U2", "1", "lower coil PWM duty cycle"),)
_OUTPUTS = {"single": (Signal("z", "m", "ball position from the infrared sensor"),
                       Signal("I1", "A", "upper coil current"))}
_OUTPUTS["double"] = _OUTPUTS["single"] + (_I2,)


@dataclass(frozen=True)
class IntecoPlant:
    """Inteco MLS2EM rig; see the module docstring for the equations and options.

    Parameters
    ----------
    params : IntecoParams
        Physical parameters.
    model : {"reduced", "full"}
        Eq. (14)/(25) or the Lagrangian model of eq. (10).
    coils : {"single", "double"}
        Upper coil only (eq. 25; lower coil at idle current) or both coils actuated.
    name : str
        Identifier (the registry sets the preset name).
    """

    params: IntecoParams = field(default_factory=IntecoParams)
    model: Model = "reduced"
    coils: Coils = "single"
    name: str = "inteco"

    position_index = 0
    current_index = 2
    default_outputs = ("z",)

    def __post_init__(self) -> None:
        if self.model not in ("reduced", "full"):
            raise ParameterError(
                f"IntecoPlant.model must be 'reduced' or 'full', got {self.model!r}"
            )
        if self.coils not in ("single", "double"):
            raise ParameterError(
                f"IntecoPlant.coils must be 'single' or 'double', got {self.coils!r}"
            )

    @property
    def double(self) -> bool:
        return self.coils == "double"

    @property
    def states(self) -> tuple[Signal, ...]:
        return _STATES[self.coils]

    @property
    def inputs(self) -> tuple[Signal, ...]:
        return _INPUTS[self.coils]

    @property
    def outputs(self) -> tuple[Signal, ...]:
        return _OUTPUTS[self.coils]

    @property
    def input_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        m = len(self.inputs)
        return np.zeros(m), np.full(m, self.params.U_max)

    @property
    def position_bounds(self) -> tuple[float, float]:
        """From the upper coil face (z = 0) to the lower coil face (z = H - 2r)."""
        return 0.0, self.params.gap

    @property
    def current_limits(self) -> tuple[float, float]:
        """Steady current range of the upper coil: idle ``V_min/R`` to ``V(U_max)/R``."""
        return self.params.idle_current, self.params.max_current

    # ------------------------------------------------------------------ dynamics
    def _currents(self, x):
        I1 = x[..., 2]
        I2 = x[..., 3] if self.double else np.full_like(I1, self.params.idle_current)
        return I1, I2

    def f(self, x, u):
        """Eq. (14)/(25) (``model="reduced"``) or eq. (10) (``model="full"``)."""
        x, u = as_state_input(self, x, u)
        p = self.params
        z, v = x[..., 0], x[..., 1]
        I1, I2 = self._currents(x)
        force = p.force_upper(z, I1) + p.force_lower(z, I2) + p.m * p.g
        if self.model == "full":
            force = force - 0.5 * p.drag_area * v * np.abs(v)
        out = [v, force / p.m, self._current_rate(z, v, I1, u[..., 0], lower=False)]
        if self.double:
            out.append(self._current_rate(z, v, I2, u[..., 1], lower=True))
        return np.stack(out, axis=-1)

    def _current_rate(self, z, v, I, U, *, lower):
        p = self.params
        d = p.gap - z if lower else z
        Lpos = p.L_position(d)
        L = p.L0 + Lpos + p.L_current(I)
        drive = -p.R * I + p.voltage(U)
        if self.model == "reduced":
            return drive / L
        # eq. (10): motional EMF dL/dz z' I, with dL/dz = -az Lpos (upper) or +az Lpos (lower)
        Lz = (1.0 if lower else -1.0) * p.az * Lpos
        d1, d2, _ = p.L_current_derivatives(I)
        return (drive - Lz * v * I) / (0.5 * d2 * I**2 + 2.0 * d1 * I + L)

    def h(self, x, u):
        x, u = as_state_input(self, x, u)
        idx = [0, 2, 3] if self.double else [0, 2]
        return x[..., idx]

    def jacobians(self, x, u):
        """Analytic Jacobian of :meth:`f`; at an equilibrium of the reduced model it is eq. (24)."""
        x, u = as_state_input(self, x, u)
        p = self.params
        n = len(self.states)
        z, v = x[..., 0], x[..., 1]
        I1, I2 = self._currents(x)
        A = np.zeros(x.shape + (n,))
        B = np.zeros(x.shape + (len(self.inputs),))
        A[..., 0, 1] = 1.0
        # dv'/dz: 1/2 L_zz I^2 / m for both coils (a21 of eq. 24)
        A[..., 1, 0] = p.az * (p.force_lower(z, I2) - p.force_upper(z, I1)) / p.m
        A[..., 1, 2] = -p.az * p.L_position(z) * I1 / p.m  # a23 of eq. (24)
        if self.model == "full":
            A[..., 1, 1] = -p.drag_area * np.abs(v) / p.m
        rows = [(2, I1, u[..., 0], False, 0)]
        if self.double:
            A[..., 1, 3] = p.az * p.L_position(p.gap - z) * I2 / p.m
            rows.append((3, I2, u[..., 1], True, 1))
        for row, I, U, lower, col in rows:
            dz, dv, dI, dU = self._current_rate_partials(z, v, I, U, lower=lower)
            A[..., row, 0] = dz
            A[..., row, 1] = dv
            A[..., row, row] = dI
            B[..., row, col] = dU
        return A, B

    def _current_rate_partials(self, z, v, I, U, *, lower):
        """Partial derivatives of the current rate N/D with respect to (z, v, I, U)."""
        p = self.params
        sign = 1.0 if lower else -1.0  # dL/dz = sign * az * Lpos
        d = p.gap - z if lower else z
        Lpos = p.L_position(d)
        L = p.L0 + Lpos + p.L_current(I)
        L_z = sign * p.az * Lpos
        L_zz = p.az**2 * Lpos
        N = -p.R * I + p.voltage(U)
        N_U = p.dvoltage(U)
        if self.model == "reduced":
            d1, _, _ = p.L_current_derivatives(I)
            return -N * L_z / L**2, np.zeros_like(z), -p.R / L - N * d1 / L**2, N_U / L
        d1, d2, d3 = p.L_current_derivatives(I)
        N = N - L_z * v * I
        Dn = 0.5 * d2 * I**2 + 2.0 * d1 * I + L
        N_z, D_z = -L_zz * v * I, L_z
        N_v = -L_z * I
        N_I, D_I = -L_z * v - p.R, 0.5 * d3 * I**2 + 3.0 * d2 * I + 3.0 * d1
        return (
            (N_z * Dn - N * D_z) / Dn**2,
            N_v / Dn,
            (N_I * Dn - N * D_I) / Dn**2,
            N_U / Dn,
        )

    def output_jacobians(self, x, u):
        x, u = as_state_input(self, x, u)
        p_out, n = len(self.outputs), len(self.states)
        C = np.zeros(x.shape[:-1] + (p_out, n))
        for row, col in enumerate([0, 2, 3] if self.double else [0, 2]):
            C[..., row, col] = 1.0
        return C, np.zeros(x.shape[:-1] + (p_out, len(self.inputs)))

    # ------------------------------------------------------------------ equilibria
    def holding_current(self, position, I2=None):
        """Eq. (15)/(26): ``I1 = sqrt(-(2 m g + L2_z I2^2) / L1_z)`` at ``z = position``."""
        p = self.params
        z = np.asarray(position, dtype=float)
        I2 = p.idle_current if I2 is None else I2
        down = 2.0 * p.m * p.g + 2.0 * p.force_lower(z, I2)  # 2 m g + L2_z I2^2
        up = p.az * p.L_position(z)  # -L1_z
        return np.sqrt(np.maximum(down, 0.0) / up)

    def feasible_positions(self, I2=None) -> tuple[float, float]:
        """Interval of positions whose holding current the upper coil can deliver [m]."""
        lo, hi = self.position_bounds
        i_lo, i_hi = self.current_limits

        def excess(z, limit):
            return float(self.holding_current(z, I2)) - limit

        z_lo = lo if excess(lo, i_lo) >= 0 else brentq(excess, lo, hi, args=(i_lo,), xtol=1e-12)
        z_hi = hi if excess(hi, i_hi) <= 0 else brentq(excess, lo, hi, args=(i_hi,), xtol=1e-12)
        return z_lo, z_hi

    def equilibrium(self, *, z=None, position=None, I2=None):
        """Eqs (15)-(16) and (26)-(27): the equilibrium at ``z`` with lower-coil current ``I2``.

        ``I2`` defaults to the idle current ``V_min / R``; in the single-coil configuration it
        cannot be set. ``U = (R I - c) / k`` (eq. 27), and a coil at its idle current gets
        ``U = 0`` (any duty cycle inside the dead zone holds it).
        """
        z0 = position_target("z", z, position)
        p = self.params
        if I2 is not None and not self.double:
            raise TypeError(f"{self.name}: I2 can be set only with coils='double'")
        I2v = p.idle_current if I2 is None else float(I2)
        if self.double and not (p.idle_current <= I2v <= p.max_current):
            raise InfeasibleOperatingPoint(
                f"{self.name}: I2 = {I2v:.4g} A is outside the lower coil's steady range "
                f"[{p.idle_current:.4g}, {p.max_current:.4g}] A",
                reason="lower-coil current limit",
                feasible_range=(p.idle_current, p.max_current),
            )
        lo, hi = self.position_bounds

        def feasible_text():  # only for the errors: two root solves (~0.1 ms)
            feasible = self.feasible_positions(I2v)
            return feasible, f"feasible z in {format_interval(*feasible, 'mm', 'length')}"

        if not math.isfinite(z0) or not (lo <= z0 <= hi):
            feasible, rng = feasible_text()
            raise InfeasibleOperatingPoint(
                f"{self.name}: z = {z0 * 1e3:.4g} mm is outside the travel "
                f"[{lo * 1e3:.4g}, {hi * 1e3:.4g}] mm between the coils; {rng}",
                reason="outside travel",
                feasible_range=feasible,
            )
        I1 = float(self.holding_current(z0, I2v))
        i_lo, i_hi = self.current_limits
        if not (i_lo <= I1 <= i_hi):
            feasible, rng = feasible_text()
            raise InfeasibleOperatingPoint(
                f"{self.name}: holding z = {z0 * 1e3:.4g} mm needs I1 = {I1:.4g} A, outside the "
                f"upper coil's steady range [{i_lo:.4g}, {i_hi:.4g}] A (U1 in [0, "
                f"{p.U_max:g}]); {rng}",
                reason="current limit",
                feasible_range=feasible,
            )
        x = [z0, 0.0, I1] + ([I2v] if self.double else [])
        u = [self._duty(I1)] + ([self._duty(I2v)] if self.double else [])
        return np.array(x), np.array(u)

    def _duty(self, I: float) -> float:
        p = self.params
        if I <= p.idle_current:
            return 0.0
        return float(max(0.0, p.duty_for_voltage(p.R * I)))
