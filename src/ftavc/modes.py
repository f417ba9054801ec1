"""Fault modes: which monitored actuators have failed.

A fault mode is the discrete state of the hybrid automaton (eq. 2-16 / 3-21,
generalised to every subset of monitored actuators). Its integer ``code`` is the
bit mask of the failed actuators (actuator ``k`` -> bit ``k``), so for two monitored
actuators ``none = 0, u1 = 1, u2 = 2, u1+u2 = 3``; the dissertation's "finite state"
numbering 1..4 is ``code + 1`` in the order none, u1, u2, both.

Actuators are 0-based indices *among the plant's control inputs* (``u1`` is 0).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from itertools import combinations

from .exceptions import ModelError

__all__ = ["FaultMode", "all_modes", "mode_from_code", "mode_from_name"]


@dataclass(frozen=True, order=True)
class FaultMode:
    """A set of failed actuators (0-based control-input indices)."""

    failed: tuple[int, ...] = ()

    def __post_init__(self) -> None:
        f = tuple(sorted({int(i) for i in self.failed}))
        if any(i < 0 for i in f):
            raise ModelError(f"fault mode has a negative actuator index: {self.failed!r}")
        object.__setattr__(self, "failed", f)

    @property
    def code(self) -> int:
        return sum(1 << i for i in self.failed)

    @property
    def name(self) -> str:
        return "none" if not self.failed else "+".join(f"u{i + 1}" for i in self.failed)

    def working(self, n_actuators: int) -> list[int]:
        """Actuators still in the loop."""
        return [i for i in range(n_actuators) if i not in self.failed]

    def __contains__(self, actuator: object) -> bool:
        return actuator in self.failed

    def __str__(self) -> str:
        return self.name


def all_modes(monitored: Sequence[int]) -> list[FaultMode]:
    """Every subset of ``monitored`` actuators, ordered by number failed then index."""
    mon = sorted({int(i) for i in monitored})
    out = []
    for k in range(len(mon) + 1):
        out += [FaultMode(c) for c in combinations(mon, k)]
    return out


def mode_from_code(code: int) -> FaultMode:
    if code < 0:
        raise ModelError(f"fault-mode code must be >= 0, got {code}")
    return FaultMode(tuple(i for i in range(code.bit_length()) if code >> i & 1))


def mode_from_name(name: str) -> FaultMode:
    """Parse ``"none"``, ``"u1"``, ``"u1+u2"``."""
    name = name.strip()
    if name in ("", "none"):
        return FaultMode()
    idx: list[int] = []
    for part in name.split("+"):
        part = part.strip()
        if not (part.startswith("u") and part[1:].isdigit() and int(part[1:]) >= 1):
            raise ModelError(f"fault-mode name {name!r}: {part!r} is not an actuator like 'u1'")
        idx.append(int(part[1:]) - 1)
    return FaultMode(tuple(idx))


def modes_in(codes: Iterable[int]) -> list[FaultMode]:
    return [mode_from_code(c) for c in codes]
