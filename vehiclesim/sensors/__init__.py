"""Virtual sensors: truth rows in, :mod:`align.messages` out.

Each sensor is fed every physics step's :class:`vehiclesim.truth.truth_row.TruthRow` and emits at
its own rate (an integer divisor of the physics rate). :class:`SensorSuite` bundles them
and keeps the true error parameters apart (``true_errors``) for evaluation.
"""

from vehiclesim.sensors.baro import VirtualBaro
from vehiclesim.sensors.base import gauss_markov_step
from vehiclesim.sensors.imu import VirtualImu, inverse_strapdown_step
from vehiclesim.sensors.imu_errors import ImuErrors
from vehiclesim.sensors.odometer import VirtualOdometer
from vehiclesim.sensors.radar import VirtualRadar
from vehiclesim.sensors.suite import SensorSuite, TrueSensorErrors, sensor_generators

__all__ = [
    "ImuErrors",
    "SensorSuite",
    "TrueSensorErrors",
    "VirtualBaro",
    "VirtualImu",
    "VirtualOdometer",
    "VirtualRadar",
    "gauss_markov_step",
    "inverse_strapdown_step",
    "sensor_generators",
]
