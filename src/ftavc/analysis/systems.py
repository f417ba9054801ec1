"""The switched system of the fault-tolerant loop: :class:`LoopMode`, :class:`SwitchedSystem`,
the verdict vocabulary and the optional LMI dependency probe."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from .._validation import check_positive
from ..exceptions import ModelError
from ..modes import FaultMode

PROVEN, NOT_PROVEN, UNSTABLE = "proven", "not proven", "unstable"
SCENARIOS = ("matched", "reconfiguration", "all")
CONTROLLER_INIT = ("reset", "keep", "bumpless")


def cvxpy_available() -> bool:
    """True when the optional LMI dependency ``cvxpy`` can be imported."""
    try:
        import cvxpy  # noqa: F401
    except ImportError:  # pragma: no cover - depends on the environment
        return False
    return True


@dataclass
class LoopMode:
    """One closed loop of the switched system.

    ``plant_mode`` is the true fault configuration (failed actuators apply 0),
    ``controller_mode`` the active controller; ``n_plant`` / ``n_controller`` the state
    split ``x = [x_plant, x_controller]``.
    """

    name: str
    A: np.ndarray
    plant_mode: FaultMode | None = None
    controller_mode: FaultMode | None = None
    n_plant: int = 0
    n_controller: int = 0
    S: np.ndarray | None = None  # [y; u_cmd] = S x (algebraic loop solved)

    @property
    def n(self) -> int:
        return int(self.A.shape[0])


@dataclass
class SwitchedSystem:
    """A family of LTI loops ``x' = A_i x`` (or ``x+ = A_i x``) with jump maps.

    Parameters
    ----------
    modes : list of LoopMode
    dt : float or None
        ``None``: continuous time. Otherwise the matrices are discrete (sample ``dt``).
    jumps : dict, optional
        ``(i, j) -> J`` state map applied when switching from mode ``i`` to ``j``
        (``x_j = J x_i``); missing entries are the identity (same dimension required).
    edges : list of (i, j), optional
        Allowed transitions. Default: every ordered pair ``i != j``.
    """

    modes: list[LoopMode]
    dt: float | None = None
    jumps: dict = field(default_factory=dict)
    edges: list | None = None
    info: dict = field(default_factory=dict)

    @classmethod
    def from_matrices(cls, matrices: Sequence, dt: float | None = None,
                      names: Sequence[str] | None = None, jumps: Mapping | None = None,
                      edges: Sequence | None = None) -> SwitchedSystem:
        """A switched system from plain matrices (textbook examples, other tools)."""
        mats = [np.atleast_2d(np.asarray(a, float)) for a in matrices]
        if not mats:
            raise ModelError("a switched system needs at least one matrix")
        for k, a in enumerate(mats):
            if a.ndim != 2 or a.shape[0] != a.shape[1] or not np.all(np.isfinite(a)):
                raise ModelError(f"matrix {k} must be square and finite, got shape {a.shape}")
        if dt is not None:
            check_positive(dt, "dt")
        nm = list(names) if names is not None else [f"A{k + 1}" for k in range(len(mats))]
        return cls([LoopMode(n, a, n_plant=a.shape[0]) for n, a in zip(nm, mats)],
                   None if dt is None else float(dt), dict(jumps or {}),
                   None if edges is None else [tuple(e) for e in edges])

    @property
    def discrete(self) -> bool:
        return self.dt is not None

    @property
    def names(self) -> list[str]:
        return [m.name for m in self.modes]

    def __len__(self) -> int:
        return len(self.modes)

    def allowed(self) -> list[tuple[int, int]]:
        if self.edges is not None:
            return list(self.edges)
        r = range(len(self.modes))
        return [(i, j) for i in r for j in r if i != j]

    def jump(self, i: int, j: int) -> np.ndarray:
        J = self.jumps.get((i, j))
        if J is not None:
            return J
        ni, nj = self.modes[i].n, self.modes[j].n
        if ni != nj:
            raise ModelError(f"no jump map from {self.modes[i].name} ({ni} states) to "
                             f"{self.modes[j].name} ({nj} states)")
        return np.eye(ni)

    def transition(self, i: int, hold: float | int) -> np.ndarray:
        """State transition of mode ``i`` over ``hold`` (seconds; samples if discrete)."""
        A = self.modes[i].A
        if self.discrete:
            return np.linalg.matrix_power(A, int(hold))
        return sla.expm(A * float(hold))

    def discretize(self, dt: float) -> SwitchedSystem:
        """Exact discretisation ``expm(A_i dt)`` of a continuous switched system."""
        if self.discrete:
            raise ModelError("the switched system is already discrete")
        check_positive(dt, "dt")
        modes = [LoopMode(m.name, sla.expm(m.A * dt), m.plant_mode, m.controller_mode,
                          m.n_plant, m.n_controller, m.S) for m in self.modes]
        return SwitchedSystem(modes, float(dt), dict(self.jumps), self.edges,
                              dict(self.info, discretized_from="continuous"))
