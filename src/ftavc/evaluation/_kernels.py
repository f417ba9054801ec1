"""Numba kernel of the residual-level debounce: the trailing running minimum of ``|r|``.

:func:`held_levels` computes, for every residual column ``j`` and sample ``i``,
``h[j, i] = min(|r[i - n + 1 .. i, j]|)`` (``-inf`` for ``i < n - 1``), so that
``h[j, i] > c`` iff ``|r_j| > c`` held for ``n`` samples -- the alarm of
:func:`ftavc.simulation.detection.held_alarm` for every threshold ``c`` at once. It is
one O(N) pass per column with a monotone deque (abs, transpose and window minimum
fused), instead of ``np.abs``, a transposed copy and ``scipy.ndimage.minimum_filter1d``.
A minimum does not round, so the result is bit-identical to the pure numpy/scipy
reference (:func:`ftavc.evaluation.performance._held_reference`; tested on many random
runs in ``tests/test_roc_speed.py``). :func:`up_steps` selects, in one pass, the
up-steps ``h_{i-1} < h_i`` that the alarm-onset counts of
:func:`ftavc.evaluation.performance._onset_counts` need (reference:
:func:`~ftavc.evaluation.performance._up_steps_reference`, numpy masks). Both compiled
once and cached on disk (``cache=True``).
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["held_levels", "up_steps"]


@numba.njit(cache=True, nogil=True)
def _held_kernel(r: np.ndarray, n_hold: int) -> np.ndarray:  # pragma: no cover - numba
    n_samp, k = r.shape
    h = np.empty((k, n_samp))
    a = np.empty(n_samp)
    q = np.empty(n_samp, np.int64)  # indices of a, values increasing from head to tail
    for j in range(k):
        head = 0
        tail = 0
        for i in range(n_samp):
            v = abs(r[i, j])
            a[i] = v
            while tail > head and a[q[tail - 1]] >= v:
                tail -= 1
            q[tail] = i
            tail += 1
            if q[head] <= i - n_hold:
                head += 1
            h[j, i] = a[q[head]] if i >= n_hold - 1 else -np.inf
    return h


def held_levels(r: np.ndarray, n_hold: int) -> np.ndarray:
    """``h (k, N)``: trailing running minimum of ``|r|`` over ``n_hold`` samples.

    Parameters
    ----------
    r : array ``(N, k)`` of float
        Residuals (finite; checked by :func:`ftavc.evaluation.runs.as_run`).
    n_hold : int
        Debounce length in samples (``>= 1``; ``1`` gives ``|r|.T``).

    Returns
    -------
    ndarray ``(k, N)``
        ``h[j, i] > c`` iff ``|r[m, j]| > c`` for ``m = i - n_hold + 1 .. i``
        (``-inf`` for ``i < n_hold - 1``, where the hold cannot be complete).
    """
    r = np.asarray(r, np.float64)
    r = np.ascontiguousarray(r[:, None] if r.ndim == 1 else r)  # one compiled signature
    return _held_kernel(r, max(1, int(n_hold)))


@numba.njit(cache=True, nogil=True)
def _up_steps_kernel(h: np.ndarray, mask: np.ndarray,
                     floor: float) -> tuple[np.ndarray, np.ndarray]:  # pragma: no cover
    n_samp = h.size
    lo = np.empty(n_samp)
    hi = np.empty(n_samp)
    m = 0
    prev = -np.inf
    for i in range(n_samp):
        x = h[i]
        if mask[i] and x > prev and x > floor:
            lo[m] = prev
            hi[m] = x
            m += 1
        prev = x
    return lo[:m], hi[:m]


def up_steps(h: np.ndarray, mask: np.ndarray, floor: float) -> tuple[np.ndarray, np.ndarray]:
    """``(h[i-1], h[i])`` of the samples ``i`` of ``mask`` with ``h[i-1] < h[i]`` and
    ``h[i] > floor`` (``h[-1] = -inf``), in time order.

    Parameters
    ----------
    h : array ``(N,)`` of float
        Held level of one residual (a row of :func:`held_levels`).
    mask : array ``(N,)`` of bool
        Samples where an onset counts.
    floor : float
        Up-steps ending at or below it are dropped (they cannot cross any level).
    """
    return _up_steps_kernel(np.ascontiguousarray(h, np.float64),
                            np.ascontiguousarray(mask, np.bool_), float(floor))
