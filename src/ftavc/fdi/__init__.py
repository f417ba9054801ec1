"""Fault detection and isolation: Beard-Jones filters, parity relations, RLS.

Names are loaded lazily from their modules (``beard_jones``, ``parity``, ``rls``,
``parametric``) so that each module can be imported on its own.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    # Beard-Jones detection filters (issue 4)
    "design_beard_jones": "beard_jones",
    "BeardJonesFilter": "beard_jones",
    "design_dedicated_bank": "beard_jones",
    "DedicatedFilterBank": "beard_jones",
    "analyze_detectability": "beard_jones",
    "DetectabilityReport": "beard_jones",
    # parity relations and the observer library (issue 5)
    "design_parity": "parity",
    "ParityGenerator": "parity",
    "ObserverLibrary": "parity",
    "design_parity_space": "parity",
    "ParitySpaceGenerator": "parity",
    # recursive least squares and parametric faults (issue 8)
    "ContinuousRLS": "rls",
    "DiscreteRLS": "rls",
    "design_parametric_beard_jones": "parametric",
    "SystemLibrary": "parametric",
    "RLSDetector": "parametric",
    "ModalRegressionModel": "rls",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    if name in _EXPORTS:
        module = importlib.import_module(f"{__name__}.{_EXPORTS[name]}")
        return getattr(module, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
