"""The one definition of fault event, alarm onset, detection and false alarm (pure numpy).

Every evaluation in ftavc -- a simulation's event summary
(:meth:`ftavc.simulation.SimulationResult.events`), a study's metrics
(:func:`ftavc.evaluation.events.evaluate_run`), detection performance and ROC curves over
many runs (:mod:`ftavc.evaluation.performance`) and campaigns
(:mod:`ftavc.evaluation.campaign`) -- is built from the functions below, applied to a
boolean *flag* matrix ``(N, k)`` (one column per monitored fault):

* thresholded residuals ``|r_j| > c_j`` (held ``n_hold`` samples: :func:`held_alarm`),
  the *residual level* of :mod:`ftavc.evaluation.performance`;
* the supervisor's discrete residual (``SimulationResult.discrete``);
* the bits of the declared fault mode (``mode & (1 << b) != 0``), the *decision level*
  of the studies and campaigns.

Definitions
-----------
fault event
    a maximal run of ``fault_active[:, j]``: onset = its first sample, clearance = the
    first sample after it (``N`` if still active at the end) -- :func:`fault_intervals`.
alarm onset
    a sample where a flag switches on; sample 0 counts when the flag is on there
    -- :func:`onsets`.
detection of an event
    the first flagged sample of the fault's own column in a window starting at the
    onset (the window's end is the caller's: clearance, clearance + grace, or onset +
    max delay) -- :func:`first_flag`.
false alarm
    an alarm onset of a column whose fault is *not* active at that sample
    -- :func:`wrong_onsets`; a caller may restrict it further to the fault-free part of
    the run (no fault active, ``guard`` after the last clearance, ``settle`` after the
    start: :func:`fault_free_mask`), and then calls the rest *cross alarms*.

This module lives in the simulation layer because the simulator's results use it and
the simulation layer must not import the evaluation layer (which imports simulation);
:mod:`ftavc.evaluation.events` re-exports it as the public home of the definitions.
"""

from __future__ import annotations

import numpy as np

__all__ = [
    "fault_free_mask",
    "fault_intervals",
    "first_flag",
    "grid_time",
    "held_alarm",
    "mode_bits",
    "onsets",
    "wrong_onsets",
]


TIME_DECIMALS = 12  # 1 ps: far below any sample period, far above the noise of k * dt


def grid_time(x: float) -> float:
    """A time (or delay) on the sample grid without floating-point noise.

    ``t = k * dt`` in floating point carries noise in the last bits (``0.18000000000000002``,
    a delay of ``0.005199999999999982``); rounded to ``1e-12`` s it is the nearest double
    to the decimal grid value (``0.18``, ``0.0052``). The noise of ``k * dt`` stays below
    ``1e-13`` s up to ``t = 1e3`` s, and every sample period used is ``>= 1e-6`` s, so
    rounding never merges two samples. The exact sample indices are kept alongside.
    """
    return float(round(float(x), TIME_DECIMALS))


def _as2d(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, bool)
    return a[:, None] if a.ndim == 1 else a


def onsets(flag: np.ndarray) -> np.ndarray:
    """Boolean ``(N, k)``: samples where a flag switches on (sample 0 counts if on)."""
    a = _as2d(flag)
    out = a.copy()
    out[1:] &= ~a[:-1]
    return out


def fault_intervals(fault_active: np.ndarray) -> list[tuple[int, int, int]]:
    """``(column, i_onset, i_clear)`` of every fault event, column by column, in time order.

    ``i_clear`` is the first sample at which the fault is gone (``N`` if never).
    """
    fa = _as2d(fault_active)
    out = []
    for j in range(fa.shape[1]):
        d = np.diff(np.concatenate([[False], fa[:, j], [False]]).astype(np.int8))
        for a, b in zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)):
            out.append((j, int(a), int(b)))
    return out


def first_flag(flag_column: np.ndarray, start: int, stop: int) -> int | None:
    """Index of the first ``True`` of ``flag_column[start:stop]`` (absolute), or ``None``."""
    hit = np.flatnonzero(np.asarray(flag_column[start:stop], bool))
    return int(start + hit[0]) if hit.size else None


def wrong_onsets(flag: np.ndarray, fault_active: np.ndarray) -> np.ndarray:
    """Alarm onsets of columns whose own fault is inactive at that sample (false alarms)."""
    return onsets(flag) & ~_as2d(fault_active)


def fault_free_mask(fault_active: np.ndarray, dt: float, guard: float = 0.0,
                    settle: float = 0.0) -> np.ndarray:
    """``(N,)``: no fault active, more than ``guard`` s after the last one, after ``settle``."""
    any_f = _any_column(_as2d(fault_active))
    ok = ~any_f
    n_guard = int(round(guard / dt))
    if n_guard > 0 and any_f.any():
        last = np.where(any_f, np.arange(any_f.size), -10**12)
        last = np.maximum.accumulate(last)
        ok &= (np.arange(any_f.size) - last) > n_guard
    n_settle = int(round(settle / dt))
    ok[:n_settle] = False
    return ok


def held_alarm(r: np.ndarray, c: np.ndarray, n_hold: int) -> np.ndarray:
    """Boolean alarm state ``(N, k)``: ``|r| > c`` held for ``n_hold`` samples."""
    r = np.asarray(r, float)
    r = r[:, None] if r.ndim == 1 else r
    above = np.abs(r) > np.asarray(c, float)[None, :]
    if n_hold <= 1:
        return above
    out = np.zeros_like(above)
    for j in range(above.shape[1]):
        a = above[:, j].astype(np.int64)
        cs = np.cumsum(a)
        reset = np.where(a == 0, cs, 0)
        run = cs - np.maximum.accumulate(reset)
        out[:, j] = run >= n_hold
    return out


def mode_bits(mode: np.ndarray, n_bits: int | None = None) -> np.ndarray:
    """Boolean ``(N, n_bits)``: bit ``b`` of the fault-mode code (``FaultMode.code``)."""
    m = np.asarray(mode).astype(np.int64)
    if n_bits is None:
        n_bits = int(max(1, int(m.max(initial=0)).bit_length()))
    out = np.empty((m.size, n_bits), bool)
    for b in range(n_bits):  # column by column: reductions over a short axis are slow
        out[:, b] = (m >> b) & 1
    return out


def _any_column(a: np.ndarray) -> np.ndarray:
    """``a.any(axis=1)`` for a tall, narrow boolean array (one pass per column)."""
    out = np.zeros(a.shape[0], bool)
    for j in range(a.shape[1]):
        out |= a[:, j]
    return out
