"""Lyapunov / Stein solvers shared by the controller designs.

One real Schur factorisation serves both equations of the Levine-Athans conditions
(the cost matrix ``P`` and the state covariance ``L``), and its diagonal blocks give
the eigenvalues (stability test) for free:

* continuous: ``A_c = Z T Z^T``, LAPACK ``dtrsyl`` on the quasi-triangular factor
  (Bartels-Stewart, as ``scipy.linalg.solve_continuous_lyapunov`` but with one Schur
  factorisation for the two equations);
* discrete (Stein): the Cayley transform ``A_s = (A_c + I)^{-1}(A_c - I)`` turns
  ``A_c^T P A_c - P + Q = 0`` into ``A_s^T P + P A_s + 2 (A_c + I)^{-T} Q (A_c + I)^{-1} = 0``
  (same solution ``P``), solved as above.

Every solution can be checked with :func:`lyap_residual` (the designs report it).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from scipy.linalg.lapack import dtrsyl

__all__ = ["LyapunovPair", "is_stable", "lyap_residual", "lyapunov", "schur_eigenvalues"]


def is_stable(eigs: np.ndarray, discrete: bool, margin: float = 0.0) -> bool:
    """All eigenvalues strictly inside the stability region (minus ``margin``)."""
    if eigs.size == 0:
        return True
    if discrete:
        return bool(np.max(np.abs(eigs)) < 1.0 - margin)
    return bool(np.max(eigs.real) < -margin)


def schur_eigenvalues(T: np.ndarray) -> np.ndarray:
    """Eigenvalues of a real quasi-triangular Schur factor (1x1 and 2x2 blocks)."""
    n = T.shape[0]
    d = np.diag(T).astype(complex)
    if n < 2:
        return d
    sub = np.diag(T, -1)
    for k in np.flatnonzero(sub != 0.0):
        a, b, c, e = T[k, k], T[k, k + 1], T[k + 1, k], T[k + 1, k + 1]
        mean = (a + e) / 2
        disc = np.sqrt(complex(((a - e) / 2) ** 2 + b * c))
        d[k], d[k + 1] = mean + disc, mean - disc
    return d


class LyapunovPair:
    """Schur factor of ``Ac`` plus solvers for ``P`` (cost) and ``L`` (covariance).

    continuous: ``Ac^T P + P Ac + Qk = 0`` and ``Ac L + L Ac^T + X0 = 0``;
    discrete:   ``Ac^T P Ac - P + Qk = 0`` and ``Ac L Ac^T - L + X0 = 0``.
    """

    def __init__(self, Ac: np.ndarray, discrete: bool):
        self.Ac = np.asarray(Ac, float)
        self.discrete = discrete
        n = self.Ac.shape[0]
        self.n = n
        if discrete:
            self._lu = sla.lu_factor(self.Ac + np.eye(n), check_finite=False)
            As = sla.lu_solve(self._lu, self.Ac - np.eye(n), check_finite=False)
        else:
            As = self.Ac
        T, Z = sla.schur(As, output="real", check_finite=False)
        self.T, self.Z = T, Z
        s = schur_eigenvalues(T)
        self.eigs = (1 + s) / (1 - s) if discrete else s

    def stable(self) -> bool:
        return is_stable(self.eigs, self.discrete)

    def cost_matrix(self, Qk: np.ndarray) -> np.ndarray:
        """``P`` of ``Ac^T P + P Ac + Qk = 0`` (``Ac^T P Ac - P + Qk = 0``)."""
        return self._solve(Qk, dual=True)

    def covariance(self, X0: np.ndarray) -> np.ndarray:
        """``L`` of ``Ac L + L Ac^T + X0 = 0`` (``Ac L Ac^T - L + X0 = 0``)."""
        return self._solve(X0, dual=False)

    def _solve(self, rhs: np.ndarray, dual: bool) -> np.ndarray:
        Z, T = self.Z, self.T
        C = np.asarray(rhs, float)
        if self.discrete:  # map the right-hand side through the Cayley transform
            trans = 1 if dual else 0
            W = sla.lu_solve(self._lu, C, trans=trans, check_finite=False)
            C = 2.0 * sla.lu_solve(self._lu, W.T, trans=trans, check_finite=False).T
        C = Z.T @ C @ Z
        if dual:  # T^T Y + Y T = -C
            Y, scale, info = dtrsyl(T, T, -C, trana="T", tranb="N")
        else:  # T Y + Y T^T = -C
            Y, scale, info = dtrsyl(T, T, -C, trana="N", tranb="T")
        if info < 0:  # pragma: no cover
            raise np.linalg.LinAlgError(f"dtrsyl failed (info={info})")
        X = Z @ (Y / scale) @ Z.T
        X = (X + X.T) / 2
        if not np.all(np.isfinite(X)):
            raise np.linalg.LinAlgError("Lyapunov equation is (nearly) singular")
        return X


def lyapunov(A: np.ndarray, Q: np.ndarray, discrete: bool, transpose: bool = False) -> np.ndarray:
    """Solve ``A X + X A^T + Q = 0`` (``A X A^T - X + Q = 0`` if discrete).

    ``transpose=True`` solves the dual ``A^T X + X A + Q = 0`` (``A^T X A - X + Q = 0``).
    """
    pair = LyapunovPair(np.asarray(A, float), discrete)
    return pair._solve(Q, dual=transpose)


def lyap_residual(A: np.ndarray, X: np.ndarray, Q: np.ndarray, discrete: bool,
                  transpose: bool = False) -> float:
    """Relative residual of the equation solved by :func:`lyapunov`."""
    Aop = A.T if transpose else A
    R = Aop @ X @ Aop.T - X + Q if discrete else Aop @ X + X @ Aop.T + Q
    nA, nX = np.linalg.norm(Aop), np.linalg.norm(X)
    den = np.linalg.norm(Q) + ((nA**2 + 1.0) * nX if discrete else 2 * nA * nX)
    return float(np.linalg.norm(R) / max(den, np.finfo(float).tiny))
