"""Recursive blocked solver of the quasi-triangular Sylvester equation (LAPACK ``dtrsyl``).

``op(A) X + X op(B) = C`` with ``A`` (``m x m``) and ``B`` (``n x n``) upper
quasi-triangular (real Schur factors) and ``op`` = identity or transpose: the equation
the Bartels-Stewart Lyapunov solvers of :mod:`ftavc.lti._schur_lyap` hand to LAPACK.

Why by hand (measured defect, docs/CONVENTIONS.md): reference/OpenBLAS ``dtrsyl`` is a
level-2 algorithm (one 1x1/2x2 block at a time), so it runs ~10x below matrix-product
speed: 72 ms at n = 400 against 5 ms for one 400 x 400 ``dgemm`` on this machine (one
BLAS thread), and it was 66 % of the Levine-Athans design time at 400 states. Here the
larger of the two factors is split in half (never inside a 2x2 block), the two half
problems are solved recursively and coupled by one ``dgemm`` update (Jonsson and
Kagstrom, RECSY, ACM TOMS 28 (2002)); blocks below ``leaf`` rows and columns go to
``dtrsyl`` itself. Same flop count, but almost all of it in ``dgemm``.

Accuracy: the same backward-stable block substitution as ``dtrsyl`` (only the order of
the updates differs); ``tests/test_lti_sylvester.py`` checks the residual and the
agreement with ``scipy.linalg.solve_sylvester`` / ``dtrsyl`` to a stated tolerance.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dtrsyl

__all__ = ["trlyap", "trsyl"]

LEAF = 64


def _split(T: np.ndarray) -> int:
    """Split index near the middle that does not cut a 2x2 diagonal block."""
    k = T.shape[0] // 2
    if T[k, k - 1] != 0.0:
        k += 1
    return k


class _Overflow(Exception):
    """``dtrsyl`` scaled a leaf to avoid overflow: redo the whole problem in LAPACK."""


def _leaf(A, B, C, ta, tb):
    X, scale, info = dtrsyl(A, B, C, trana=ta, tranb=tb)
    if info < 0:  # pragma: no cover - argument error
        raise ValueError(f"dtrsyl argument error (info={info})")
    if scale != 1.0:
        raise _Overflow
    return X


def _rec(A, B, C, ta: str, tb: str, leaf: int) -> np.ndarray:
    m, n = C.shape
    if m <= leaf and n <= leaf:
        return _leaf(A, B, C, ta, tb)
    if m >= n:  # split the rows (A)
        k = _split(A)
        A11, A12, A22 = A[:k, :k], A[:k, k:], A[k:, k:]
        if ta == "N":  # [A11 A12; 0 A22]: bottom block first
            X2 = _rec(A22, B, C[k:], ta, tb, leaf)
            X1 = _rec(A11, B, C[:k] - A12 @ X2, ta, tb, leaf)
        else:  # A^T = [A11^T 0; A12^T A22^T]: top block first
            X1 = _rec(A11, B, C[:k], ta, tb, leaf)
            X2 = _rec(A22, B, C[k:] - A12.T @ X1, ta, tb, leaf)
        return np.vstack([X1, X2])
    k = _split(B)
    B11, B12, B22 = B[:k, :k], B[:k, k:], B[k:, k:]
    if tb == "N":  # X [B11 B12; 0 B22]: left block first
        X1 = _rec(A, B11, C[:, :k], ta, tb, leaf)
        X2 = _rec(A, B22, C[:, k:] - X1 @ B12, ta, tb, leaf)
    else:  # X B^T = [X1 B11^T + X2 B12^T, X2 B22^T]: right block first
        X2 = _rec(A, B22, C[:, k:], ta, tb, leaf)
        X1 = _rec(A, B11, C[:, :k] - X2 @ B12.T, ta, tb, leaf)
    return np.hstack([X1, X2])


def trsyl(A: np.ndarray, B: np.ndarray, C: np.ndarray, trana: str = "N", tranb: str = "N",
          leaf: int = LEAF) -> np.ndarray:
    """Solve ``op(A) X + X op(B) = C`` for upper quasi-triangular ``A``, ``B``.

    Parameters
    ----------
    A, B : ndarray
        Real Schur factors (upper quasi-triangular, 2x2 blocks in standard form).
    C : ndarray
        Right-hand side, ``m x n``.
    trana, tranb : {"N", "T"}
        ``op(A) = A`` or ``A^T`` (``op(B)`` likewise), as LAPACK ``dtrsyl``.
    leaf : int
        Blocks with at most ``leaf`` rows and columns are solved by ``dtrsyl``.

    Returns
    -------
    ndarray
        ``X``; a leaf that LAPACK had to scale (near overflow: ``A`` and ``-B``
        nearly share an eigenvalue) makes the whole problem go to ``dtrsyl`` instead,
        and its ``scale`` is divided out.

    Raises
    ------
    numpy.linalg.LinAlgError
        Non-finite solution (``A`` and ``-op(B)`` share an eigenvalue).
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    C = np.asarray(C, float)
    if trana not in ("N", "T") or tranb not in ("N", "T"):
        raise ValueError(f"trana/tranb must be 'N' or 'T', got {trana!r}, {tranb!r}")
    if A.shape != (C.shape[0],) * 2 or B.shape != (C.shape[1],) * 2:
        raise ValueError(f"shapes do not match: A {A.shape}, B {B.shape}, C {C.shape}")
    try:
        X = _rec(A, B, C, trana, tranb, max(int(leaf), 2))
    except _Overflow:
        X, scale, _ = dtrsyl(A, B, C, trana=trana, tranb=tranb)
        X = X / scale
    if not np.all(np.isfinite(X)):
        raise np.linalg.LinAlgError("Sylvester equation is (nearly) singular")
    return X


def _lyap_rec(T: np.ndarray, C: np.ndarray, dual: bool, leaf: int) -> np.ndarray:
    n = T.shape[0]
    if n <= leaf:
        return _leaf(T, T, C, "T" if dual else "N", "N" if dual else "T")
    k = _split(T)
    T11, T12, T22 = T[:k, :k], T[:k, k:], T[k:, k:]
    Y = np.empty_like(C)
    if dual:  # T^T Y + Y T = C: leading block first
        Y11 = _lyap_rec(T11, C[:k, :k], True, leaf)
        Y21 = _rec(T22, T11, C[k:, :k] - T12.T @ Y11, "T", "N", leaf)
        W = Y21 @ T12
        Y22 = _lyap_rec(T22, C[k:, k:] - W - W.T, True, leaf)
    else:  # T Y + Y T^T = C: trailing block first
        Y22 = _lyap_rec(T22, C[k:, k:], False, leaf)
        Y21 = _rec(T22, T11, C[k:, :k] - Y22 @ T12.T, "N", "T", leaf)
        W = T12 @ Y21
        Y11 = _lyap_rec(T11, C[:k, :k] - W - W.T, False, leaf)
    Y[:k, :k], Y[k:, :k], Y[:k, k:], Y[k:, k:] = Y11, Y21, Y21.T, Y22
    return Y


def trlyap(T: np.ndarray, C: np.ndarray, dual: bool = False, leaf: int = LEAF) -> np.ndarray:
    """Symmetric quasi-triangular Lyapunov equation by the same recursion.

    ``T Y + Y T^T = C`` (``dual=False``) or ``T^T Y + Y T = C`` (``dual=True``) for a
    real Schur factor ``T`` and symmetric ``C``: ``Y`` is symmetric, so only the
    diagonal blocks recurse as Lyapunov equations and the off-diagonal block is one
    Sylvester equation (:func:`trsyl`), about half the work of the general solver.
    ``C`` is symmetrised first.
    """
    T = np.asarray(T, float)
    C = np.asarray(C, float)
    if T.ndim != 2 or T.shape[0] != T.shape[1] or C.shape != T.shape:
        raise ValueError(f"shapes do not match: T {T.shape}, C {C.shape}")
    C = (C + C.T) / 2
    try:
        Y = _lyap_rec(T, C, bool(dual), max(int(leaf), 2))
    except _Overflow:
        Y, scale, _ = dtrsyl(T, T, C, trana="T" if dual else "N", tranb="N" if dual else "T")
        Y = Y / scale
    if not np.all(np.isfinite(Y)):
        raise np.linalg.LinAlgError("Lyapunov equation is (nearly) singular")
    return (Y + Y.T) / 2
