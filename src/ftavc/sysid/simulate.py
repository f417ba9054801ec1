"""Fast exact simulation of discrete state-space models (``x+ = A x + B u, y = C x + D u``).

Long records (1e5-1e6 samples) of 36-120-state models are simulated by **lifting**: the
record is cut into blocks of ``L`` samples; the states at the block starts follow the
exact recursion ``x_{b+1} = A^L x_b + [A^{L-1}B ... AB B] u_b`` (one short loop over
blocks), and the outputs inside every block are ``O x_b + T u_b`` with the extended
observability matrix ``O = [C; CA; ...; CA^{L-1}]`` and the lower block-Toeplitz
matrix ``T`` of the Markov parameters ``D, CB, CAB, ...``, evaluated for all blocks by
one matrix product each (BLAS-3). The result equals the per-sample recursion to
rounding error (checked in the tests) at a fraction of the cost of a Python loop
over samples (about 6x faster for the 84-state laboratory plant).
"""

from __future__ import annotations

import control
import numpy as np

from .._validation import check_statespace, is_discrete
from ..exceptions import ModelError

__all__ = ["simulate"]


def simulate(sys: control.StateSpace, u: np.ndarray, x0: np.ndarray | None = None,
             method: str = "lifted", block: int = 64) -> np.ndarray:
    """Response ``y`` (N, ny) of a discrete model to inputs ``u`` (N, nu) from ``x0`` (zero).

    Parameters
    ----------
    sys : StateSpace
        Discrete-time model.
    u : array (N, nu)
    x0 : array (n,), optional
    method : {"lifted", "loop"}
        ``lifted`` (default) is the block method of the module docstring; ``loop`` steps
        the recursion sample by sample in Python (reference).
    block : int
        Block length ``L`` of the lifted method.
    """
    check_statespace(sys)
    if not is_discrete(sys):
        raise ModelError("simulate needs a discrete-time model (discretize it first)")
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    u = np.asarray(u, float)
    if u.ndim == 1:
        u = u.reshape(-1, 1)
    if u.ndim != 2 or u.shape[1] != B.shape[1]:
        raise ModelError(f"u must have {B.shape[1]} columns (one per input), got shape {u.shape}")
    n, nu, ny = A.shape[0], B.shape[1], C.shape[0]
    N = u.shape[0]
    x0 = np.zeros(n) if x0 is None else np.asarray(x0, float).ravel()
    if method == "loop":
        G = u @ B.T
        X = np.empty((N, n))
        x = x0.copy()
        for k in range(N):
            X[k] = x
            x = A @ x + G[k]
        return X @ C.T + u @ D.T
    if method != "lifted":
        raise ModelError(f"method must be 'lifted' or 'loop', got {method!r}")
    L = int(max(1, min(block, N)))
    nb = -(-N // L)
    up = np.zeros((nb * L, nu))
    up[:N] = u
    Ub = up.reshape(nb, L, nu)  # (nb, L, nu)
    # powers: CA^j (j < L), A^j B (j < L), A^L
    CA = np.empty((L, ny, n))
    AB = np.empty((L, n, nu))
    M = C.copy()
    P = B.copy()
    for j in range(L):
        CA[j] = M
        AB[j] = P
        M = M @ A
        P = A @ P
    AL = np.linalg.matrix_power(A, L)
    # block-start states
    R = AB[::-1].transpose(1, 0, 2).reshape(n, L * nu)  # [A^{L-1}B ... B]
    F = Ub.reshape(nb, L * nu) @ R.T  # (nb, n)
    Xs = np.empty((nb, n))
    x = x0.copy()
    for b in range(nb):
        Xs[b] = x
        x = AL @ x + F[b]
    # outputs: free part + forced (Toeplitz of Markov parameters)
    O = CA.reshape(L * ny, n)
    Y = (Xs @ O.T).reshape(nb, L, ny)
    H = np.empty((L, ny, nu))  # H[0] = D, H[k] = C A^{k-1} B
    H[0] = D
    for k in range(1, L):
        H[k] = C @ AB[k - 1]
    T = np.zeros((L, ny, L, nu))
    for j in range(L):
        T[j, :, : j + 1, :] = H[j::-1].transpose(1, 0, 2)
    Y += (Ub.reshape(nb, L * nu) @ T.reshape(L * ny, L * nu).T).reshape(nb, L, ny)
    return Y.reshape(nb * L, ny)[:N]
