"""Lyapunov / Stein solves with balancing and a residual check (the project's one entry point).

* continuous ``A X + X A^T + Q = 0``
* discrete   ``A X A^T - X + Q = 0``

(the controllability-Gramian convention; pass ``A.T`` for the observability form). The
state is balanced by an exact power-of-two similarity first (:func:`ftavc.lti.balance`), the
equation solved on one Schur form (:class:`ftavc.lti._schur_lyap.LyapunovPair`:
Bartels-Stewart with the recursive blocked triangular stage of ``lti._sylvester``, or
the complex-Schur column recursion for Stein, which is two orders more accurate than
scipy's bilinear route near ``z = 1``), and the relative residual checked in the balanced
coordinates.
"""

from __future__ import annotations

import numpy as np

from ..exceptions import DesignError, ModelError
from ._balance import balance
from ._schur_lyap import LyapunovPair

__all__ = ["lyapunov_residual", "solve_lyapunov"]


def lyapunov_residual(A: np.ndarray, Q: np.ndarray, X: np.ndarray, discrete: bool) -> float:
    """Relative residual ``|Res|_F / (sum of the terms' norms)`` of the equation above."""
    if discrete:
        T1 = A @ X @ A.T
        res = T1 - X + Q
        den = np.linalg.norm(T1) + np.linalg.norm(X) + np.linalg.norm(Q)
    else:
        T1 = A @ X
        res = T1 + T1.T + Q
        den = 2 * np.linalg.norm(T1) + np.linalg.norm(Q)
    return float(np.linalg.norm(res) / max(den, np.finfo(float).tiny))


def solve_lyapunov(
    A: np.ndarray, Q: np.ndarray, discrete: bool, *, equation: str = "Lyapunov equation",
    tol: float = 1e-8, balanced: bool = True,
) -> np.ndarray:
    """Solve ``A X + X A^T + Q = 0`` (continuous) or ``A X A^T - X + Q = 0`` (discrete).

    Parameters
    ----------
    A, Q : ndarray
        ``n x n``; ``Q`` symmetric for a symmetric ``X``.
    discrete : bool
        Stein (discrete) or Lyapunov (continuous) equation.
    equation : str
        Name used in the error message.
    tol : float
        Accepted relative residual (:func:`lyapunov_residual`, balanced coordinates).
    balanced : bool
        Balance ``A`` by an exact power-of-two similarity before solving.

    Raises
    ------
    ModelError
        Non-square or non-finite input.
    DesignError
        The solver failed (e.g. ``A`` has eigenvalues ``l_i + l_j = 0`` / ``l_i l_j = 1``) or
        the residual exceeds ``tol``.
    """
    A = np.asarray(A, float)
    Q = np.asarray(Q, float)
    n = A.shape[0]
    if A.shape != (n, n) or Q.shape != (n, n):
        raise ModelError(
            f"{equation}: A and Q must be square of one size, got {A.shape}, {Q.shape}"
        )
    if not (np.all(np.isfinite(A)) and np.all(np.isfinite(Q))):
        raise ModelError(f"{equation}: A or Q has a non-finite entry")
    if n == 0:
        return np.zeros((0, 0))
    t = balance(A) if balanced else np.ones(n)
    As = A * t[None, :] / t[:, None]
    Qs = Q / t[:, None] / t[None, :]
    try:
        Xs = LyapunovPair(As, discrete)._solve(Qs, dual=False)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise DesignError(f"{equation}: the solver failed: {exc}") from exc
    if np.allclose(Q, Q.T, rtol=0, atol=0):
        Xs = 0.5 * (Xs + Xs.T)
    rel = lyapunov_residual(As, Qs, Xs, discrete)
    if not rel <= tol:
        raise DesignError(
            f"{equation}: relative residual {rel:.2e} exceeds {tol:.0e} "
            "(A is close to having eigenvalues symmetric about the stability boundary)"
        )
    return Xs * t[:, None] * t[None, :]
