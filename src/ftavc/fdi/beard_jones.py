"""Beard-Jones (BJ) fault detection filters for a general output matrix C.

The filter is the observer of eq. 3-7 / 4-3

    xhat' = A xhat + B u + L' (y - C xhat - D u)      (continuous)
    xhat[n+1] = A xhat[n] + B u[n] + L' (y[n] - C xhat[n] - D u[n])   (discrete)

whose gain makes every fault direction ``f_i`` an eigenvector of ``G = A - L'C``
(``G F = F Delta``), so that the residual ``r = y - C xhat - D u`` of a fault ``i``
stays along ``C f_i`` (eq. 3-13 / 4-9). The gain is built in two steps:

1. invariant-zero gain ``L = (A F - F Delta)(C F)^+`` (eq. 3-17 / 4-10), which puts the
   detection-space eigenvalues ``Delta`` (real, distinct, stable) on ``F``;
2. completion ``L' = L + E (I - C F (C F)^+)`` (eq. 3-18 / 4-11) where ``E`` solves the
   LQR problem of eq. 3-20 / 4-13 on the dual of ``(A_f, C_f)``, ``A_f = A - L C``,
   ``C_f = (I - C F (C F)^+) C`` (eq. 3-19 / 4-12). ``C_f F = 0`` by construction, so
   ``(A_f, C_f)`` is never observable; ``E`` is designed on its observable part, found
   by an orthogonal staircase (SLICOT AB01ND), which is where the Riccati solver works.

The eigenvalues of ``G`` are then ``Delta`` (on ``F``), the **fixed** eigenvalues (the
invariant zeros of ``(A, F, C)``, which include the unobservable modes of ``(C, A)``; no
gain moves them) and the LQR-placed **movable** eigenvalues. With strain-rate sensing
``(A, [b1 b2], C)`` has one zero at ``s = 0`` (``z = 1``) per fault: the filter is then
only marginally stable, and the design says so (``fixed_eigenvalues``, ``analysis``).

Discrete models are designed directly in discrete time (``Delta`` inside the unit
circle, discrete Riccati equation); actuator fault directions are the columns of the
model's own (exact ZOH) input matrix ``Gamma``.

Feed-through (``D != 0``, eq. 3-14..3-16): an actuator fault also enters the output,
``y = C x + D u + d_i mu``. The state is augmented by ``mu = delta u_i`` with
``mu' = alpha mu + eta`` (discrete: ``mu[n+1] = a mu[n] + eta[n]``); the BJ direction is
the new state (``eta`` is the fault input) and the monitored signal is the estimate
``mu_hat`` in fault units. A sensor fault ``y_j`` is handled the same way (``b = 0``,
``d = e_j``).
"""

from __future__ import annotations

from .bj_analysis import analyze_detectability
from .bj_bank import DedicatedFilterBank, design_dedicated_bank, design_filter_bank
from .bj_design import design_beard_jones
from .bj_records import (
    DEFAULT_DETECTION_HZ,
    BeardJonesFilter,
    DetectabilityReport,
    FilterBank,
)

__all__ = [
    "DEFAULT_DETECTION_HZ",
    "BeardJonesFilter",
    "DedicatedFilterBank",
    "DetectabilityReport",
    "FilterBank",
    "analyze_detectability",
    "design_beard_jones",
    "design_dedicated_bank",
    "design_filter_bank",
]
