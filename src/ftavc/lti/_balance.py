"""Exact diagonal (power-of-two) balancing of a state-space model: the one balancing helper.

A model in ``[q, qdot]`` Ritz coordinates has ``|A|`` entries spanning eight decades; every
eigenvalue, Riccati, Lyapunov or rank computation on it loses digits unless the state is
scaled first. A power-of-two diagonal similarity ``A_s = T^-1 A T`` is exact in floating
point, so nothing is lost by transforming back.
"""

from __future__ import annotations

import numpy as np

__all__ = ["balance", "scale_state"]


def balance(
    A: np.ndarray, B: np.ndarray | None = None, C: np.ndarray | None = None
) -> np.ndarray:
    """Diagonal state scaling ``t`` (powers of 2) with ``diag(t)^-1 A diag(t)`` balanced.

    With ``B`` and ``C`` the whole system matrix ``[[A, B], [C, 0]]`` is balanced (SLICOT
    TB01ID, after normalising the columns of ``B`` and rows of ``C`` so that physical units
    do not drive the scaling); otherwise ``A`` alone (LAPACK ``gebal`` through
    :func:`scipy.linalg.matrix_balance`, no permutation).

    Returns
    -------
    ndarray
        ``t`` (length ``n``, positive powers of two): ``A_s = A * t[None, :] / t[:, None]``,
        ``B_s = B / t[:, None]``, ``C_s = C * t[None, :]`` (see :func:`scale_state`).
    """
    A = np.asarray(A, float)
    n = A.shape[0]
    if n == 0:
        return np.ones(0)
    if B is not None and C is not None and np.shape(B)[1] and np.shape(C)[0]:
        import slycot

        B = np.asarray(B, float)
        C = np.asarray(C, float)
        bn = np.linalg.norm(B, axis=0)
        bn[bn == 0] = 1.0
        cn = np.linalg.norm(C, axis=1)
        cn[cn == 0] = 1.0
        out = slycot.tb01id(
            n, B.shape[1], C.shape[0], 0.0, np.array(A, order="F"),
            np.array(B / bn[None, :], order="F"), np.array(C / cn[:, None], order="F"),
            job="A",
        )
        s = np.asarray(out[4], float).ravel()[:n]
    else:
        import scipy.linalg as sla

        _, (s, _) = sla.matrix_balance(A, permute=False, separate=True)
        s = np.asarray(s, float)
    if not np.all(np.isfinite(s)) or np.any(s <= 0):  # pragma: no cover - LAPACK guard
        return np.ones(n)
    # keep the similarity exact: round to powers of two (gebal / TB01ID already do)
    return np.exp2(np.round(np.log2(s)))


def scale_state(
    t: np.ndarray, A: np.ndarray, B: np.ndarray | None = None, C: np.ndarray | None = None
) -> tuple[np.ndarray, ...]:
    """Apply the scaling of :func:`balance`: ``(T^-1 A T, T^-1 B, C T)`` (``None`` kept)."""
    t = np.asarray(t, float)
    out = [np.asarray(A, float) * t[None, :] / t[:, None]]
    out.append(None if B is None else np.asarray(B, float) / t[:, None])
    out.append(None if C is None else np.asarray(C, float) * t[None, :])
    return tuple(out)
