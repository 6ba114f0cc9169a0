"""The sampled-data closed-loop simulator: references, sensors, actuators, contact, metrics."""

from maglab.sim.actuators import Actuator, Disturbance, default_actuator
from maglab.sim.batch import BatchResult, simulate_batch
from maglab.sim.engine import SIM_METHODS, ClosedLoop, simulate
from maglab.sim.metrics import tracking_metrics
from maglab.sim.references import (
    REFERENCE_NAMES,
    Constant,
    Sampled,
    Sine,
    Square,
    Staircase,
    Step,
    SteppedSine,
    load_reference,
    reference_by_name,
)
from maglab.sim.sensors import ADC_12BIT_10V, OutputSensor, SensorModel, default_sensors
from maglab.sim.trajectory import STATUSES, Event, Trajectory
from maglab.sim.zone import StabilizationZone, stabilization_zone

__all__ = [
    "ADC_12BIT_10V",
    "Actuator",
    "BatchResult",
    "ClosedLoop",
    "Constant",
    "Disturbance",
    "Event",
    "OutputSensor",
    "REFERENCE_NAMES",
    "SIM_METHODS",
    "STATUSES",
    "Sampled",
    "SensorModel",
    "Sine",
    "StabilizationZone",
    "Square",
    "Staircase",
    "Step",
    "SteppedSine",
    "Trajectory",
    "default_actuator",
    "default_sensors",
    "load_reference",
    "reference_by_name",
    "simulate",
    "simulate_batch",
    "stabilization_zone",
    "tracking_metrics",
]
