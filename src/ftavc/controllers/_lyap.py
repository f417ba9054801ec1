"""Lyapunov / Stein solvers of the controller designs: re-exported from :mod:`ftavc.lti`.

The Schur-based solvers live in :mod:`ftavc.lti._schur_lyap` (one home for every
Lyapunov solve); this module keeps the names the controller code imports.
"""

from __future__ import annotations

from ..lti._schur_lyap import (
    LyapunovPair,
    is_stable,
    lyap_residual,
    lyapunov,
    schur_eigenvalues,
)

__all__ = ["LyapunovPair", "is_stable", "lyap_residual", "lyapunov", "schur_eigenvalues"]
