"""Stability of a continuous or discrete system with ONE record vocabulary.

``margin`` is the distance of the spectrum to the stability boundary, positive when
stable, in the natural unit of the domain (``-max Re s`` in 1/s; ``1 - max |z|``).
``decay_rate`` is comparable across domains (1/s: ``-max Re s``, or ``-ln(max |z|) / dt``).
Each eigenvalue is classified ``"stable"``, ``"marginal"`` (within ``tol`` of the boundary:
the ``s = 0`` / ``z = 1`` zeros of strain-rate sensing are never called stable) or
``"unstable"``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

__all__ = ["classify", "stability"]


def classify(eigs: np.ndarray, discrete: bool, tol: float) -> list[str]:
    """Label each eigenvalue ``"stable"``, ``"marginal"`` or ``"unstable"``.

    Continuous: ``Re(s) < -tol`` stable, ``|Re(s)| <= tol`` marginal. Discrete:
    ``|z| < 1 - tol`` stable, ``||z| - 1| <= tol`` marginal.
    """
    out = []
    for e in np.atleast_1d(eigs):
        x = abs(e) - 1.0 if discrete else float(np.real(e))
        out.append("stable" if x < -tol else ("marginal" if x <= tol else "unstable"))
    return out


def stability(A: np.ndarray, dt: float | None = None, *, tol: float = 0.0,
              eigenvalues: np.ndarray | None = None) -> dict[str, Any]:
    """Stability record of ``x' = A x`` (``dt is None``) or ``x+ = A x`` (sample time ``dt``).

    Parameters
    ----------
    A : ndarray
        State matrix (ignored when ``eigenvalues`` is given).
    dt : float or None
        Sample time in seconds; ``None`` (or 0) for continuous time.
    tol : float
        Band around the boundary called ``"marginal"``.
    eigenvalues : ndarray, optional
        Precomputed spectrum.

    Returns
    -------
    dict
        ``domain`` (``"continuous"``/``"discrete"``), ``dt``, ``stable`` (every eigenvalue
        strictly inside, beyond ``tol``), ``margin``, ``decay_rate``, ``max_real_part``
        (continuous) or ``spectral_radius`` (discrete), ``n_stable``, ``n_marginal``,
        ``n_unstable``.
    """
    disc = bool(dt)
    ev = np.linalg.eigvals(np.asarray(A, float)) if eigenvalues is None else np.atleast_1d(
        np.asarray(eigenvalues))
    labels = classify(ev, disc, tol)
    rec: dict[str, Any] = {"domain": "discrete" if disc else "continuous",
                           "dt": float(dt) if disc else None}
    if disc:
        rho = float(np.max(np.abs(ev))) if ev.size else 0.0
        rec["spectral_radius"] = rho
        rec["margin"] = 1.0 - rho
        rec["decay_rate"] = math.inf if rho == 0 else -math.log(rho) / float(dt)
    else:
        absc = float(np.max(ev.real)) if ev.size else -math.inf
        rec["max_real_part"] = absc
        rec["margin"] = -absc
        rec["decay_rate"] = -absc
    rec["stable"] = bool(ev.size == 0 or all(lab == "stable" for lab in labels)) and (
        rec["margin"] > 0)
    rec["n_stable"] = labels.count("stable")
    rec["n_marginal"] = labels.count("marginal")
    rec["n_unstable"] = labels.count("unstable")
    return rec
