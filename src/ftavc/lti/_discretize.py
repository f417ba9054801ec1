"""Exact zero-order-hold discretisation (the one ZOH routine of the project).

``Phi = e^{A h}``, ``Gamma = int_0^h e^{A s} ds B``, both read off the matrix exponential of
``[[A, B], [0, 0]] h`` (Van Loan), which is what ``control.c2d(sys, h, 'zoh')`` computes
through ``scipy.signal.cont2discrete``. The columns of ``Gamma`` are the discrete fault
directions of the actuators (never ``b_i h``).
"""

from __future__ import annotations

import numpy as np

from ..exceptions import ModelError
from ._balance import balance

__all__ = ["zoh"]


def zoh(A: np.ndarray, B: np.ndarray, h: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact ZOH of ``x' = A x + B u`` over a step ``h`` seconds: returns ``(Phi, Gamma)``."""
    import scipy.linalg as sla

    A = np.asarray(A, float)
    B = np.asarray(B, float).reshape(A.shape[0], -1)
    h = float(h)
    if not (np.isfinite(h) and h > 0):
        raise ModelError(f"the ZOH step h must be a positive number of seconds, got {h!r}")
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    # expm on a power-of-two balanced M (an exact similarity): scipy's expm does not
    # balance, and on badly scaled loops (4-pole anti-aliased beam with a detection-order-5
    # Beard-Jones filter, |M| ~ 5e17 raw, 1.5e5 balanced) it lost the filter's decoupling
    t = balance(M)
    E = sla.expm(M * (t[None, :] / t[:, None]) * h) * (t[:, None] / t[None, :])
    return E[:n, :n], E[:n, n:]
