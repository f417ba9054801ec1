"""Scheduled fault events and exogenous signals (disturbance, sensor noise).

Every fault is an event with an onset ``start`` [s] and an optional clearance ``stop``
[s] (``None``: to the end of the run). Repeat an event to switch a fault on and off any
number of times (:func:`on_off`). Events are sampled on the simulation grid: an event
is active at sample ``k`` when ``start <= k dt < stop``.

Actuator faults act between the commanded signal ``u_cmd`` (what the controller and the
filter see) and the applied signal ``u_app`` (what drives the beam)::

    u_app_k = g_k * u_cmd_k + p_k

=================  =======================================  ========================
event              effect                                   in the engine
=================  =======================================  ========================
AdditiveFault      p_k += p(t) (step, ramp, callable/array)  exogenous input
Disconnect         g_k = 0 (commanded but not applied)      configuration change
Stuck              g_k = 0, p_k = value                     configuration + input
GainLoss           g_k = gain                               configuration change
SensorBias         y_k += bias                              exogenous input
SensorDropout      y_k = 0, or NaN samples (guarded)        configuration change
PlantChange        the plant model switches (same states)   configuration change
=================  =======================================  ========================

Each event writes its own effect into the run's fault timeline (:meth:`_Event.apply`,
:class:`ftavc.simulation.timeline.FaultTimeline`): the simulator has no per-class code,
so a new fault kind is one class here.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import ClassVar

import numpy as np
import scipy.signal as sig

from ..exceptions import ModelError, ScenarioError

__all__ = [
    "AdditiveFault",
    "Disconnect",
    "Disturbance",
    "GainLoss",
    "PlantChange",
    "SensorBias",
    "SensorDropout",
    "SensorNoise",
    "Stuck",
    "band_limited_noise",
    "on_off",
]


@dataclass(frozen=True)
class _Event:
    start: float
    stop: float | None

    def _check(self) -> None:
        if not np.isfinite(self.start) or self.start < 0:
            raise ScenarioError(f"{type(self).__name__}.start must be >= 0, got {self.start}")
        if self.stop is not None and not self.stop > self.start:
            raise ScenarioError(
                f"{type(self).__name__}.stop ({self.stop}) must be after start ({self.start})"
            )

    def window(self, n: int, dt: float) -> tuple[int, int]:
        """Sample range ``[k0, k1)`` in a run of ``n`` samples."""
        k0 = min(n, int(np.ceil(self.start / dt - 1e-9)))
        k1 = n if self.stop is None else min(n, int(np.ceil(self.stop / dt - 1e-9)))
        return k0, max(k0, k1)

    @property
    def kind(self) -> str:
        return type(self).__name__

    #: the event changes the loop's LTI configuration (a block boundary at on/off)
    changes_config: ClassVar[bool] = False
    #: the event is an actuator fault on ``self.actuator`` (0-based)
    actuator_target: ClassVar[bool] = False

    def check(self, mu: int, my: int) -> None:
        """Raise :class:`ScenarioError` if the event names a channel the plant lacks."""
        if self.actuator_target and not 0 <= self.actuator < mu:
            raise ScenarioError(f"{self.kind}: actuator {self.actuator} not in 0..{mu - 1}")
        sensor = getattr(self, "sensor", None)
        if sensor is not None and not 0 <= sensor < my:
            raise ScenarioError(f"{self.kind}: sensor {sensor} not in 0..{my - 1}")

    def apply(self, timeline, k0: int, k1: int) -> None:
        """Write the event's effect on samples ``[k0, k1)`` into ``timeline``
        (:class:`ftavc.simulation.timeline.FaultTimeline`)."""
        raise NotImplementedError(f"{self.kind} does not define apply()")


@dataclass(frozen=True)
class AdditiveFault(_Event):
    """Additive actuator input ``p(t)`` (manuscript 1: ``x' = Ax + Bu + f_i mu_i``).

    ``shape="step"``: ``p = magnitude``; ``"ramp"``: ``p = magnitude (t - start)``
    (magnitude = slope per second); ``signal``: a callable ``p(t)`` (vectorised) or an
    array sampled on the simulation grid from ``start``.
    """

    actuator: int = 0
    magnitude: float = 1.0
    shape: str = "step"
    signal: Callable[[np.ndarray], np.ndarray] | np.ndarray | None = None
    start: float = 0.0
    stop: float | None = None

    def __post_init__(self) -> None:
        self._check()
        if self.shape not in ("step", "ramp", "signal"):
            raise ScenarioError(f"AdditiveFault.shape must be step/ramp/signal, got {self.shape!r}")
        if self.shape == "signal" and self.signal is None:
            raise ScenarioError("AdditiveFault(shape='signal') needs signal=")

    actuator_target: ClassVar[bool] = True

    def apply(self, timeline, k0: int, k1: int) -> None:
        timeline.p[k0:k1, self.actuator] += self.values(timeline.t[k0:k1])

    def values(self, t: np.ndarray) -> np.ndarray:
        if self.shape == "step":
            return np.full(t.shape, float(self.magnitude))
        if self.shape == "ramp":
            return self.magnitude * (t - self.start)
        if callable(self.signal):
            return np.asarray(self.signal(t), dtype=float).reshape(t.shape)
        arr = np.asarray(self.signal, dtype=float).ravel()
        out = np.zeros(t.shape)
        m = min(arr.size, t.size)
        out[:m] = arr[:m]
        return out


@dataclass(frozen=True)
class Disconnect(_Event):
    """Actuator unplugged: applied input 0 while the controller still commands it."""

    actuator: int = 0
    start: float = 0.0
    stop: float | None = None

    def __post_init__(self) -> None:
        self._check()

    changes_config: ClassVar[bool] = True
    actuator_target: ClassVar[bool] = True

    def apply(self, timeline, k0: int, k1: int) -> None:
        timeline.gains[k0:k1, self.actuator] = 0.0


@dataclass(frozen=True)
class Stuck(_Event):
    """Actuator stuck at ``value`` [V] whatever is commanded."""

    actuator: int = 0
    value: float = 0.0
    start: float = 0.0
    stop: float | None = None

    def __post_init__(self) -> None:
        self._check()
        if not np.isfinite(self.value):
            raise ScenarioError(f"Stuck.value must be finite, got {self.value}")

    changes_config: ClassVar[bool] = True
    actuator_target: ClassVar[bool] = True

    def apply(self, timeline, k0: int, k1: int) -> None:
        timeline.gains[k0:k1, self.actuator] = 0.0
        timeline.p[k0:k1, self.actuator] += self.value


@dataclass(frozen=True)
class GainLoss(_Event):
    """Actuator effectiveness drops to ``gain`` (0 <= gain < 1 is a loss)."""

    actuator: int = 0
    gain: float = 0.5
    start: float = 0.0
    stop: float | None = None

    def __post_init__(self) -> None:
        self._check()
        if not np.isfinite(self.gain) or self.gain < 0:
            raise ScenarioError(f"GainLoss.gain must be >= 0, got {self.gain}")

    changes_config: ClassVar[bool] = True
    actuator_target: ClassVar[bool] = True

    def apply(self, timeline, k0: int, k1: int) -> None:
        timeline.gains[k0:k1, self.actuator] *= self.gain


@dataclass(frozen=True)
class SensorBias(_Event):
    """Sensor offset: ``y_k += bias``."""

    sensor: int = 0
    bias: float = 0.0
    start: float = 0.0
    stop: float | None = None

    def __post_init__(self) -> None:
        self._check()
        if not np.isfinite(self.bias):
            raise ScenarioError(f"SensorBias.bias must be finite, got {self.bias}")

    def apply(self, timeline, k0: int, k1: int) -> None:
        timeline.bias[k0:k1, self.sensor] += self.bias


@dataclass(frozen=True)
class SensorDropout(_Event):
    """Sensor delivers zeros (``value="zero"``) or NaN samples (``value="nan"``).

    NaN samples are recorded in ``result.y`` and replaced by the loop's guard
    (:class:`ftavc.supervisor.Guard`: 0, or the last good value with ``policy="hold"``,
    exactly as :class:`ftavc.runtime.FaultTolerantRuntime` does), so they never reach
    the filter, the controller or an actuator.
    """

    sensor: int = 0
    value: str = "zero"
    start: float = 0.0
    stop: float | None = None

    def __post_init__(self) -> None:
        self._check()
        if self.value not in ("zero", "nan"):
            raise ScenarioError(f"SensorDropout.value must be 'zero' or 'nan', got {self.value!r}")

    changes_config: ClassVar[bool] = True

    def apply(self, timeline, k0: int, k1: int) -> None:
        timeline.smask[k0:k1, self.sensor] = 0.0
        if self.value == "nan":
            timeline.nanmask[k0:k1, self.sensor] = True


@dataclass(frozen=True)
class PlantChange(_Event):
    """From ``start`` (to ``stop``) the plant is ``plant`` (a parametric fault).

    The state is carried over unchanged, so ``plant`` must use the same state
    coordinates (e.g. ``beam.with_point_mass(...).statespace()``: same Ritz
    coordinates ``[q, qdot]``) and the same input/output labels.
    """

    plant: object = None
    name: str = "changed"
    start: float = 0.0
    stop: float | None = None

    def __post_init__(self) -> None:
        self._check()
        if self.plant is None:
            raise ScenarioError("PlantChange needs plant=")

    changes_config: ClassVar[bool] = True

    def apply(self, timeline, k0: int, k1: int) -> None:
        pid = timeline.plant_index(self.plant)
        timeline.plant_id[k0:k1] = pid
        while len(timeline.plant_names) <= pid:
            timeline.plant_names.append("")
        timeline.plant_names[pid] = self.name


def on_off(kind: type, windows: Sequence[tuple[float, float | None]], **kw) -> list:
    """One event of ``kind`` per ``(start, stop)`` window, e.g.
    ``on_off(AdditiveFault, [(0, 10), (18, 20)], actuator=0, magnitude=1.0)``."""
    return [kind(start=float(a), stop=None if b is None else float(b), **kw) for a, b in windows]


# ---------------------------------------------------------------------- signals
@functools.lru_cache(maxsize=32)
def _butter_sos(order: int, lo: float, hi: float, dt: float) -> np.ndarray:
    """Butterworth sections of :func:`band_limited_noise`, designed once per band (a
    campaign draws thousands of runs with the same band; the design is ~1-10 ms)."""
    if lo > 0:
        sos = sig.butter(order, [lo, hi], btype="bandpass", fs=1 / dt, output="sos")
    else:
        sos = sig.butter(order, hi, btype="lowpass", fs=1 / dt, output="sos")
    sos.setflags(write=False)
    return sos


def band_limited_noise(n: int, dt: float, band: tuple[float, float], rms: float,
                       seed: int | np.random.SeedSequence | None, order: int = 4,
                       channels: int = 1) -> np.ndarray:
    """Band-limited white noise, ``(n, channels)``.

    Gaussian white noise at ``1/dt`` filtered by a Butterworth band-pass of ``order``
    (``band = (f_lo, f_hi)`` in Hz; ``f_lo = 0`` gives a low-pass) run forwards only
    (causal), then scaled so that each channel's sample RMS is exactly ``rms``.
    """
    lo, hi = float(band[0]), float(band[1])
    nyq = 0.5 / dt
    if not (0 <= lo < hi < nyq):
        raise ModelError(f"band must satisfy 0 <= f_lo < f_hi < Nyquist={nyq:g} Hz, got {band}")
    if rms < 0:
        raise ModelError(f"rms must be >= 0, got {rms}")
    rng = np.random.default_rng(seed)
    w = rng.standard_normal((n, channels))
    x = sig.sosfilt(_butter_sos(int(order), lo, hi, float(dt)).copy(), w, axis=0)
    s = np.sqrt(np.mean(x**2, axis=0))
    s[s == 0] = 1.0
    return x * (rms / s)


@dataclass(frozen=True)
class Disturbance:
    """Band-limited white noise on the disturbance input(s) ``d`` [V RMS].

    Default band 5-500 Hz (covers the first five bending modes of the Table 3-1 beam).
    """

    rms: float = 1.0
    band: tuple[float, float] = (5.0, 500.0)
    order: int = 4


@dataclass(frozen=True)
class SensorNoise:
    """White Gaussian noise per sensor channel, RMS ``rms`` [V] (one value or per channel),
    held over each simulation step. If the plant has noise inputs ``n1..nm``
    (:func:`ftavc.models.add_noise_inputs`), those are driven with unit-variance noise
    instead and ``rms`` scales them further (use 1.0)."""

    rms: float | Sequence[float] = 0.01
