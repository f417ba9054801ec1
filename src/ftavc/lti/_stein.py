"""Triangular Stein equations at matrix-product speed (the discrete Lyapunov stage).

``T Y T^H - Y + C = 0`` with ``T`` upper triangular (complex Schur factor of a discrete
closed loop) is solved by recursive blocking: split ``T = [[T11, T12], [0, T22]]``, solve
the ``(2, 2)`` block, then the two off-diagonal Stein-Sylvester blocks
``T11 Y12 T22^H - Y12 = -(C12 + T12 Y22 T22^H)`` (and ``(2, 1)``), then the ``(1, 1)``
block with the updated right-hand side; the Stein-Sylvester equations ``A X B^H - X = -D``
are split the same way along the longer side. All updates are matrix products; the
leaves (at most :data:`LEAF` on a side) are the column recursion of Bartels-Stewart
(back substitution per column) in a numba kernel. It is the same elimination as the
column-by-column recursion it replaces (``ftavc.lti._schur_lyap``: one LAPACK
``ztrtrs`` per column), only reordered into blocks, so it keeps that recursion's accuracy
where the poles crowd ``z = 1`` (agreement 1e-15 relative on random cases, residuals equal;
the Cayley route onto the continuous solver does not: see ``docs/CONVENTIONS.md``).
400 states: 0.049 s per solve against 0.31 s.

The dual ``T^H Y T - Y + C = 0`` is the same problem for the flipped (again upper
triangular) ``J T^H J``, ``J`` the reversal permutation.
"""

from __future__ import annotations

import numba
import numpy as np

__all__ = ["stein_triangular"]

#: Largest side of a leaf block (numba column recursion); measured best at 32-64.
LEAF = 32


@numba.njit(cache=True, nogil=True)
def _leaf(A, B, D):  # pragma: no cover - compiled
    """``A X B^H - X = -D`` for small upper-triangular ``A`` (p x p), ``B`` (q x q):
    columns from the last, back substitution; ``nan`` entries if a pivot is 0."""
    p, q = A.shape[0], B.shape[0]
    X = np.zeros((p, q), np.complex128)
    W = np.zeros((p, q), np.complex128)  # W[:, l] = A X[:, l]
    rhs = np.empty(p, np.complex128)
    for j in range(q - 1, -1, -1):
        for i in range(p):
            rhs[i] = -D[i, j]
        for l in range(j + 1, q):
            b = np.conj(B[j, l])
            if b != 0:
                for i in range(p):
                    rhs[i] -= W[i, l] * b
        bjj = np.conj(B[j, j])
        for i in range(p - 1, -1, -1):
            s = rhs[i]
            for k in range(i + 1, p):
                s -= bjj * A[i, k] * X[k, j]
            d = bjj * A[i, i] - 1.0
            X[i, j] = s / d if d != 0 else np.nan
        for i in range(p):
            s = 0j
            for k in range(i, p):
                s += A[i, k] * X[k, j]
            W[i, j] = s
    return X


def _sylvester(A: np.ndarray, B: np.ndarray, D: np.ndarray) -> np.ndarray:
    """``A X B^H - X = -D`` (``A``, ``B`` upper triangular), recursive blocking."""
    p, q = A.shape[0], B.shape[0]
    if p <= LEAF and q <= LEAF:
        return _leaf(np.ascontiguousarray(A), np.ascontiguousarray(B), np.ascontiguousarray(D))
    if q >= p:
        k = q // 2
        X2 = _sylvester(A, B[k:, k:], D[:, k:])
        X1 = _sylvester(A, B[:k, :k], D[:, :k] + A @ X2 @ B[:k, k:].conj().T)
        return np.hstack([X1, X2])
    k = p // 2
    X2 = _sylvester(A[k:, k:], B, D[k:])
    X1 = _sylvester(A[:k, :k], B, D[:k] + A[:k, k:] @ X2 @ B.conj().T)
    return np.vstack([X1, X2])


def _stein(T: np.ndarray, C: np.ndarray) -> np.ndarray:
    n = T.shape[0]
    if n <= LEAF:
        return _leaf(np.ascontiguousarray(T), np.ascontiguousarray(T), np.ascontiguousarray(C))
    k = n // 2
    T11, T12, T22 = T[:k, :k], T[:k, k:], T[k:, k:]
    Y22 = _stein(T22, C[k:, k:])
    W = T12 @ Y22
    Y12 = _sylvester(T11, T22, C[:k, k:] + W @ T22.conj().T)
    Y21 = _sylvester(T22, T11, C[k:, :k] + T22 @ Y22 @ T12.conj().T)
    rhs = (C[:k, :k] + T11 @ Y12 @ T12.conj().T + T12 @ Y21 @ T11.conj().T
           + W @ T12.conj().T)
    return np.block([[_stein(T11, rhs), Y12], [Y21, Y22]])


def stein_triangular(T: np.ndarray, C: np.ndarray, dual: bool = False) -> np.ndarray:
    """Solve ``T Y T^H - Y + C = 0`` (``dual``: ``T^H Y T - Y + C = 0``), ``T`` upper
    triangular complex; :class:`numpy.linalg.LinAlgError` if a pivot ``t_ii conj(t_jj) - 1``
    is zero (eigenvalues with ``z_i conj(z_j) = 1``).

    Examples
    --------
    >>> import numpy as np
    >>> T = np.triu(np.full((3, 3), 0.2 + 0.1j)) + np.diag([0.3, -0.5, 0.6j])
    >>> C = np.eye(3, dtype=complex)
    >>> Y = stein_triangular(T, C)
    >>> bool(np.allclose(T @ Y @ T.conj().T - Y + C, 0))
    True
    """
    T = np.asarray(T, np.complex128)
    C = np.asarray(C, np.complex128)
    if dual:
        Y = _stein(np.ascontiguousarray(T.conj().T[::-1, ::-1]), C[::-1, ::-1])[::-1, ::-1]
    else:
        Y = _stein(T, C)
    if not np.all(np.isfinite(Y)):
        raise np.linalg.LinAlgError("singular Stein equation (eigenvalues with |z_i z_j| = 1)")
    return np.ascontiguousarray(Y)
