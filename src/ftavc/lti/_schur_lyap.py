"""Schur-based Lyapunov / Stein solvers (moved here from ``controllers/_lyap.py``).

One real Schur factorisation serves both equations of the Levine-Athans conditions
(the cost matrix ``P`` and the state covariance ``L``), and its diagonal blocks give
the eigenvalues (stability test) for free:

* continuous: ``A_c = Z T Z^T``, Bartels-Stewart on the quasi-triangular factor (as
  ``scipy.linalg.solve_continuous_lyapunov`` but with one Schur factorisation for the two
  equations, and the triangular stage by the recursive blocked solver
  :func:`ftavc.lti._sylvester.trlyap`, ~3.5x faster than LAPACK ``dtrsyl`` at 400 states);
* discrete (Stein): complex Schur form ``A_c = Z T Z^H`` (real Schur, then the unitary
  ``rsf2csf`` rotations) and the column recursion of Bartels-Stewart on the triangular
  ``T``, reordered into blocks (:func:`ftavc.lti._stein.stein_triangular`: matrix
  products, numba leaves; 0.05 s per solve at 400 states against 0.31 s for the
  column-by-column recursion :func:`_stein`, kept as the reference). This is about two orders
  more accurate on the sampled 20-mode beam than the Cayley (bilinear) route used by
  ``scipy.linalg.solve_discrete_lyapunov`` (measured ``tr(P X0)`` vs ``tr(Q L)``
  consistency 1e-8 against 1e-6; residual 1e-12 against 1e-8 on the 73-state
  dedicated-bank Gramians), which matters because the poles crowd ``z = 1``.

Every solution can be checked with :func:`lyap_residual` (the designs report it).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
from scipy.linalg.lapack import ztrtrs

from ._stein import stein_triangular
from ._sylvester import trlyap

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
            # real Schur + the unitary rsf2csf rotations: 0.17 s at 400 states against
            # 0.28 s for LAPACK zgees on the complex matrix (one BLAS thread)
            T, Z = sla.schur(self.Ac, output="real", check_finite=False)
            T, Z = sla.rsf2csf(T, Z, check_finite=False)
            self.eigs = np.diag(T).copy()
            self._Zr, self._Zi = Z.real.copy(), Z.imag.copy()
        else:
            T, Z = sla.schur(self.Ac, output="real", check_finite=False)
            self.eigs = schur_eigenvalues(T)
        self.T, self.Z = T, Z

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
        if self.discrete:
            # complex transforms done in real arithmetic (complex GEMM is ~10x slower
            # here): Z^H C Z and Re(Z Y Z^H) with Z = Zr + i Zi
            Zr, Zi = self._Zr, self._Zi
            CZr, CZi = C @ Zr, C @ Zi
            Cc = (Zr.T @ CZr + Zi.T @ CZi) + 1j * (Zr.T @ CZi - Zi.T @ CZr)
            Y = stein_triangular(T, Cc, dual=dual)
            Yr, Yi = Y.real, Y.imag
            Wr = Zr @ Yr - Zi @ Yi
            Wi = Zr @ Yi + Zi @ Yr
            X = Wr @ Zr.T + Wi @ Zi.T
        else:
            # T^T Y + Y T = -C (dual) or T Y + Y T^T = -C: recursive blocked solver
            # (ftavc.lti._sylvester, dgemm speed; dtrsyl at the leaves)
            Y = trlyap(T, -(Z.T @ C @ Z), dual=dual)
            X = Z @ Y @ Z.T
        X = (X + X.T) / 2
        if not np.all(np.isfinite(X)):
            raise np.linalg.LinAlgError("Lyapunov equation is (nearly) singular")
        return X


def _stein(T: np.ndarray, C: np.ndarray) -> np.ndarray:
    """``T Y T^H - Y = -C`` for upper-triangular ``T`` (columns from the last)."""
    n = T.shape[0]
    Y = np.zeros((n, n), complex)
    W = np.zeros((n, n), complex)  # W[:, l] = T Y[:, l]
    Tc = T.conj()
    eye = np.eye(n)
    for j in range(n - 1, -1, -1):
        rhs = -C[:, j]
        if j + 1 < n:
            rhs = rhs - W[:, j + 1:] @ Tc[j, j + 1:]
        y, info = ztrtrs(Tc[j, j] * T - eye, rhs, lower=0)
        if info:
            raise np.linalg.LinAlgError("singular Stein equation (eigenvalues with |z_i z_j| = 1)")
        Y[:, j] = y
        W[:, j] = T @ y
    return Y


def _stein_dual(T: np.ndarray, C: np.ndarray) -> np.ndarray:
    """``T^H Y T - Y = -C`` for upper-triangular ``T`` (columns from the first)."""
    n = T.shape[0]
    Y = np.zeros((n, n), complex)
    W = np.zeros((n, n), complex)  # W[:, l] = T^H Y[:, l]
    TH = T.conj().T
    eye = np.eye(n)
    for j in range(n):
        rhs = -C[:, j]
        if j:
            rhs = rhs - W[:, :j] @ T[:j, j]
        y, info = ztrtrs(T[j, j] * TH - eye, rhs, lower=1)
        if info:
            raise np.linalg.LinAlgError("singular Stein equation (eigenvalues with |z_i z_j| = 1)")
        Y[:, j] = y
        W[:, j] = TH @ y
    return Y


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
