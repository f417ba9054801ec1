"""Fault injection, disturbance/noise signals, the fast block engine, results, plots.

See :mod:`ftavc.simulation.engine` and ``docs/simulation.md``.
"""

from .engine import Simulator, simulate
from .faults import (
    AdditiveFault,
    Disconnect,
    Disturbance,
    GainLoss,
    PlantChange,
    SensorBias,
    SensorDropout,
    SensorNoise,
    Stuck,
    band_limited_noise,
    on_off,
)
from .results import SimulationResult

__all__ = [
    "AdditiveFault",
    "Disconnect",
    "Disturbance",
    "GainLoss",
    "PlantChange",
    "SensorBias",
    "SensorDropout",
    "SensorNoise",
    "SimulationResult",
    "Simulator",
    "Stuck",
    "band_limited_noise",
    "on_off",
    "simulate",
]
