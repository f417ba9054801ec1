"""Hybrid supervisor: residual conditioning, thresholds, fault-mode automaton, signal guard.

See :mod:`ftavc.supervisor.core` and ``docs/simulation.md``.
"""

from .core import (
    BoundSupervisor,
    Conditioning,
    Probing,
    Supervisor,
    SupervisorState,
    scan_kernel,
    thresholds_from_nominal,
)
from .guard import DEFAULT_FULL_SCALE, Guard, consecutive_flags, full_scale_from

__all__ = [
    "DEFAULT_FULL_SCALE",
    "BoundSupervisor",
    "Guard",
    "consecutive_flags",
    "full_scale_from",
    "Conditioning",
    "Probing",
    "Supervisor",
    "SupervisorState",
    "scan_kernel",
    "thresholds_from_nominal",
]
