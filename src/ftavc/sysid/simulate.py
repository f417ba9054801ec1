"""Fast exact simulation of discrete state-space models (``x+ = A x + B u, y = C x + D u``).

Long records (1e5-1e6 samples) of 36-120-state models are simulated in the model's
eigen-coordinates, computed after diagonal balancing (``scipy.linalg.matrix_balance``)
so that the eigenvector matrix stays well conditioned: every mode is then a
first-order complex recursion run by ``scipy.signal.lfilter`` (compiled), instead of
a Python loop over samples. When the eigenvector matrix is ill-conditioned (defective
or nearly defective ``A``), a plain per-sample loop is used instead.
"""

from __future__ import annotations

import control
import numpy as np
import scipy.linalg as sla
import scipy.signal as sig

from .._validation import check_statespace, is_discrete
from ..exceptions import ModelError

__all__ = ["simulate"]

_COND_MAX = 1e8


def simulate(sys: control.StateSpace, u: np.ndarray, x0: np.ndarray | None = None,
             method: str = "auto") -> np.ndarray:
    """Response ``y`` (N, ny) of a discrete model to inputs ``u`` (N, nu) from ``x0`` (zero).

    Parameters
    ----------
    method : {"auto", "modal", "loop"}
        ``modal`` diagonalises (after balancing); ``loop`` steps the recursion in
        Python; ``auto`` uses ``modal`` when the eigenvectors have condition number
        below 1e8.
    """
    check_statespace(sys)
    if not is_discrete(sys):
        raise ModelError("simulate needs a discrete-time model (discretize it first)")
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    u = np.asarray(u, float)
    if u.ndim == 1:
        u = u.reshape(-1, 1)
    if u.shape[1] != B.shape[1]:
        raise ModelError(f"u must have {B.shape[1]} columns (one per input), got {u.shape[1]}")
    n = A.shape[0]
    x0 = np.zeros(n) if x0 is None else np.asarray(x0, float).ravel()
    G = u @ B.T  # (N, n)
    if method in ("auto", "modal"):
        Ab, (scale, perm) = sla.matrix_balance(A, permute=False, separate=True)
        lam, V = np.linalg.eig(Ab)
        cond = np.linalg.cond(V)
        if cond < _COND_MAX or method == "modal":
            # x = S z, z = V xi
            Vi = np.linalg.inv(V)
            Gm = (G / scale) @ Vi.T  # (N, n) complex
            xi0 = Vi @ (x0 / scale)
            Xi = np.empty_like(Gm)
            for i in range(n):
                # xi[k] = lam xi[k-1] + g[k-1], xi[0] = xi0
                zi = np.array([lam[i] * xi0[i]])
                out, _ = sig.lfilter([1.0], [1.0, -lam[i]], Gm[:-1, i], zi=zi)
                Xi[0, i] = xi0[i]
                Xi[1:, i] = out
            CV = (C * scale) @ V
            return np.real(Xi @ CV.T) + u @ D.T
    X = np.empty((u.shape[0], n))
    x = x0.copy()
    for k in range(u.shape[0]):
        X[k] = x
        x = A @ x + G[k]
    return X @ C.T + u @ D.T
