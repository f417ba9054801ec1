"""Signal guard of the fault-tolerant loop: sensor range, state health, actuator limits.

One :class:`Guard` configures both the per-sample runtime
(:class:`ftavc.runtime.FaultTolerantRuntime`) and the block simulator
(:class:`ftavc.simulation.Simulator`), so both apply the same rule:

* **Sensors** (and a known disturbance ``d``): a sample is *good* when it is finite and
  ``|y_i| <= full_scale_i``. A bad sample is replaced before it reaches the filter or
  the controller, by the last good value (``policy="hold"``) or by 0 (``"zero"``,
  default: strain-rate signals are zero-mean), and counted per sensor. After
  ``sensor_fault_after`` *consecutive* replaced samples the sensor's fault flag is
  raised and stays raised until ``reset()`` (a lone glitch is not a sensor fault, a
  dead or saturated channel is).
* **States** (runtime): a step whose outputs (commands, residuals, next state) are not
  all finite and below ``state_bound`` in magnitude is discarded: the commands are set
  to 0, the residual to 0, and the state is restored from the last good one (zeroed if
  two steps in a row are bad). A non-finite state poisons every output it reaches, so
  checking the step's outputs checks the state at the cost of one comparison each.
* **Actuators**: every command is finite and clipped to ``|u_j| <= actuator_limit_j``.

Defaults are documented, deliberately generous full-scale values (``1e3`` V): far above
any physical charge-amplifier or piezo-driver range, so they never alter a healthy run,
and far below the magnitudes (``1e100`` and up) that overflow a filter state. Set them
to the real converter ranges, or from a calibration run with :func:`full_scale_from`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..exceptions import ModelError

__all__ = ["DEFAULT_FULL_SCALE", "Guard", "consecutive_flags", "full_scale_from"]

DEFAULT_FULL_SCALE = 1e3
"""Default sensor / disturbance full scale and actuator limit [V]."""

POLICIES = ("zero", "hold")


@dataclass(frozen=True)
class Guard:
    """Range and health guard of the loop's signals (see the module docstring).

    Parameters
    ----------
    full_scale : float or sequence
        Sensor full scale [V], one value or one per sensor; ``inf`` disables the range
        check (non-finite samples are still replaced).
    policy : {"zero", "hold"}
        Replacement of a bad sensor/disturbance sample.
    sensor_fault_after : int
        Consecutive replaced samples of one sensor that raise its sensor-fault flag.
    actuator_limit : float or sequence
        Command limit [V], one value or one per actuator.
    disturbance_full_scale : float or sequence
        Full scale of a known disturbance input ``d`` [V].
    state_bound : float
        Magnitude above which a step output counts as overflowed (state health).
    """

    full_scale: float | Sequence[float] = DEFAULT_FULL_SCALE
    policy: str = "zero"
    sensor_fault_after: int = 25
    actuator_limit: float | Sequence[float] = DEFAULT_FULL_SCALE
    disturbance_full_scale: float | Sequence[float] = DEFAULT_FULL_SCALE
    state_bound: float = 1e150

    def __post_init__(self) -> None:
        if self.policy not in POLICIES:
            raise ModelError(f"guard policy must be 'zero' or 'hold', got {self.policy!r}")
        n = self.sensor_fault_after
        if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
            raise ModelError(f"sensor_fault_after must be an integer >= 1, got {n!r}")
        if not (np.isfinite(self.state_bound) and self.state_bound > 0):
            raise ModelError(f"state_bound must be finite and positive, got {self.state_bound}")
        for name in ("full_scale", "actuator_limit", "disturbance_full_scale"):
            arr = np.atleast_1d(np.asarray(getattr(self, name), dtype=float))
            if arr.ndim != 1 or arr.size == 0 or np.any(np.isnan(arr)) or np.any(arr <= 0):
                raise ModelError(f"{name} must be positive (inf allowed), got "
                                 f"{getattr(self, name)!r}")

    @staticmethod
    def _per(value, n: int, name: str) -> np.ndarray:
        arr = np.atleast_1d(np.asarray(value, dtype=float))
        if arr.size == 1:
            return np.full(n, float(arr[0]))
        if arr.size != n:
            raise ModelError(f"{name} must have one value or {n}, got {arr.size}")
        return arr.copy()

    def sensor_limits(self, n: int) -> np.ndarray:
        """Per-sensor full scale for ``n`` sensors."""
        return self._per(self.full_scale, n, "full_scale")

    def actuator_limits(self, n: int) -> np.ndarray:
        """Per-actuator command limit for ``n`` actuators."""
        return self._per(self.actuator_limit, n, "actuator_limit")

    def disturbance_limits(self, n: int) -> np.ndarray:
        """Per-channel full scale of the known disturbance."""
        return self._per(self.disturbance_full_scale, n, "disturbance_full_scale")


def full_scale_from(y: np.ndarray, factor: float = 10.0) -> np.ndarray:
    """Per-sensor full scale: ``factor`` x the peak ``|y|`` of a calibration run.

    ``y`` is ``(samples, sensors)`` (e.g. ``result.y`` of a fault-free run); non-finite
    samples are ignored.
    """
    arr = np.asarray(y, dtype=float)
    if arr.ndim != 2 or arr.shape[0] == 0:
        raise ModelError("y must be a non-empty (samples x sensors) array")
    if not (np.isfinite(factor) and factor >= 1):
        raise ModelError(f"factor must be finite and >= 1, got {factor}")
    peak = np.nanmax(np.where(np.isfinite(arr), np.abs(arr), np.nan), axis=0)
    if np.any(~np.isfinite(peak)) or np.any(peak <= 0):
        raise ModelError("every sensor needs finite, non-zero samples in the calibration run")
    return factor * peak


def consecutive_flags(replaced: np.ndarray, after: int) -> tuple[np.ndarray, np.ndarray]:
    """Sensor-fault flags from a ``(samples, sensors)`` record of replaced samples.

    Returns ``(flag, first)``: ``flag[i]`` is True when sensor ``i`` had ``after``
    consecutive replaced samples; ``first[i]`` is the sample at which the flag rose
    (``-1`` if never). The runtime raises its flag at exactly that sample.
    """
    rep = np.asarray(replaced, dtype=bool)
    n, m = rep.shape
    first = np.full(m, -1, dtype=np.int64)
    for i in range(m):
        col = rep[:, i]
        if col.sum() < after:
            continue
        # run length ending at each sample
        last_good = np.maximum.accumulate(np.where(~col, np.arange(n), -1))
        run = np.arange(n) - last_good
        hit = np.flatnonzero(col & (run >= after))
        if hit.size:
            first[i] = int(hit[0])
    return first >= 0, first
