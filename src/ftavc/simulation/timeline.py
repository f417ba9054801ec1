"""Fault timeline of one run: per-sample loop configuration and fault inputs.

:class:`FaultTimeline` holds, sample by sample, what the scheduled fault events do to
the loop (``u_app = g u_cmd + p``, sensor masks and biases, NaN dropouts, the plant in
force). Each event fills it itself (``event.apply(timeline, k0, k1)``, see
:mod:`ftavc.simulation.faults`); the simulator only reads it.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from ..exceptions import ScenarioError

__all__ = ["FaultTimeline"]


@dataclass
class FaultTimeline:
    """Per-sample fault configuration of a run of ``n = t.size`` samples.

    Attributes
    ----------
    gains : (n, mu)
        Actuator effectiveness ``g`` (0: disconnected or stuck).
    p : (n, mu)
        Additive actuator input ``p`` [V].
    smask : (n, my)
        Sensor mask (0: the sample is replaced, by a dropout or the guard).
    nanmask : (n, my)
        Samples delivered as NaN (recorded in ``result.y``, guarded in the loop).
    bias : (n, my)
        Sensor offset [V].
    plant_id : (n,)
        Index of the plant in force (0: nominal); ``plant_names`` per index.
    changes : set of int
        Samples at which the LTI configuration changes (block boundaries).
    """

    t: np.ndarray
    mu: int
    my: int
    plant_index: Callable[[object], int]
    gains: np.ndarray = field(init=False)
    p: np.ndarray = field(init=False)
    smask: np.ndarray = field(init=False)
    nanmask: np.ndarray = field(init=False)
    bias: np.ndarray = field(init=False)
    plant_id: np.ndarray = field(init=False)
    plant_names: list[str] = field(default_factory=lambda: ["nominal"])
    changes: set[int] = field(default_factory=set)

    def __post_init__(self) -> None:
        n = self.t.size
        self.gains = np.ones((n, self.mu))
        self.p = np.zeros((n, self.mu))
        self.smask = np.ones((n, self.my))
        self.nanmask = np.zeros((n, self.my), dtype=bool)
        self.bias = np.zeros((n, self.my))
        self.plant_id = np.zeros(n, dtype=np.int64)

    @property
    def n(self) -> int:
        return self.t.size

    @classmethod
    def build(cls, faults: Sequence, t: np.ndarray, dt: float, mu: int, my: int,
              plant_index: Callable[[object], int]) -> FaultTimeline:
        """Apply every event (in order) to a fresh timeline."""
        tl = cls(t, mu, my, plant_index)
        n = t.size
        for ev in faults:
            if not (hasattr(ev, "window") and hasattr(ev, "apply")):
                raise ScenarioError(f"unknown fault event {ev!r}")
            ev.check(mu, my)
            k0, k1 = ev.window(n, dt)
            ev.apply(tl, k0, k1)
            if ev.changes_config:
                tl.changes.update(k for k in (k0, k1) if 0 < k < n)
        if not np.all(np.isfinite(tl.p)):
            raise ScenarioError("an additive fault signal has non-finite values")
        return tl

    def fault_active(self, faults: Sequence, actuators: Sequence[int], dt: float,
                     n_faults: int) -> np.ndarray:
        """``(n, n_faults)``: an actuator fault is injected on monitored fault ``c``
        (the fault on ``actuators[c]``)."""
        acts = list(actuators)
        out = np.zeros((self.n, n_faults), dtype=bool)
        for ev in faults:
            if ev.actuator_target and ev.actuator in acts:
                k0, k1 = ev.window(self.n, dt)
                out[k0:k1, acts.index(ev.actuator)] = True
        return out
