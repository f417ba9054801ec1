"""Hybrid supervisor: residual conditioning, thresholds, fault-mode automaton.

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

__all__ = [
    "BoundSupervisor",
    "Conditioning",
    "Probing",
    "Supervisor",
    "SupervisorState",
    "scan_kernel",
    "thresholds_from_nominal",
]
