"""Typing protocol of a controller library (issue 14): what the supervisor, the simulation
and the studies use of :class:`ftavc.controllers.ControllerLibrary` (one controller per
fault mode, eq. 2-9 / 4-14), so another library type (e.g. an identified or imported
set of gains) can stand in for it. ``runtime_checkable``: ``isinstance`` checks it.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any, Protocol, runtime_checkable

import control

from ..modes import FaultMode

__all__ = ["SupportsControllerLibrary"]


@runtime_checkable
class SupportsControllerLibrary(Protocol):
    """A mapping from fault modes to controllers (``u = K(q) y``, StateSpace with dt).

    ``library[mode]`` accepts a :class:`~ftavc.modes.FaultMode`, its name (``"u1+u2"``)
    or its index; iteration yields the modes; ``modes`` lists them; ``summary()`` is
    JSON-safe.
    """

    def __getitem__(self, key: FaultMode | int | str) -> control.StateSpace: ...

    def __contains__(self, key: object) -> bool: ...

    def __iter__(self) -> Iterator[FaultMode]: ...

    def __len__(self) -> int: ...

    @property
    def modes(self) -> list[FaultMode]: ...

    def summary(self) -> dict[str, Any]: ...
