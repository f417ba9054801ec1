"""Lifted block evaluation of one LTI loop configuration.

A :class:`Config` holds the discrete loop ``x+ = Phi x + Gamma w, z = H x + J w`` of one
configuration and, for a block length ``N``, its lifted form: the block-end state
``x_{j+1} = Phi^N x_j + Psi w_j`` and all outputs of a block ``Z = O x_j + T W_j``
(free response ``O``, lower block-Toeplitz forced response ``T``), stacked so that one
GEMM per chunk of blocks gives every output (see :mod:`ftavc.simulation.engine`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

__all__ = ["Config", "carry", "resize"]


@dataclass
class Config:
    """One LTI configuration: discrete matrices, state layout and lifted blocks."""

    Phi: np.ndarray
    Gam: np.ndarray
    H: np.ndarray
    J: np.ndarray
    sizes: tuple[int, int, int, int]  # plant, controller, monitor, delay
    stable: bool
    rho: float
    lifted: tuple | None = None

    def lift(self, N: int) -> tuple:
        """``(N, [O; T] stacked for [X_0 | W] @ ., Psi^T, Phi^N)`` (cached per ``N``)."""
        if self.lifted is not None and self.lifted[0] == N:
            return self.lifted
        Phi, Gam, H, J = self.Phi, self.Gam, self.H, self.J
        n, nw = Gam.shape
        nz = H.shape[0]
        O = np.empty((N, nz, n))
        P = np.eye(n)
        for i in range(N):
            O[i] = H @ P
            P = Phi @ P
        PhiN = P
        markov = np.empty((max(N - 1, 1), nz, nw))
        G = Gam.copy()
        for i in range(N - 1):
            markov[i] = H @ G
            G = Phi @ G
        T = np.zeros((N, nz, N, nw))
        for i in range(N):
            T[i, :, i, :] = J
            for j in range(i):
                T[i, :, j, :] = markov[i - j - 1]
        Psi = np.empty((n, N, nw))
        G = Gam.copy()
        for j in range(N - 1, -1, -1):
            Psi[:, j, :] = G
            G = Phi @ G
        # one GEMM per chunk: [X_0 | W] @ [O; T]
        OT = np.vstack([O.reshape(N * nz, n).T, T.reshape(N * nz, N * nw).T])
        self.lifted = (
            N,
            np.ascontiguousarray(OT),
            np.ascontiguousarray(Psi.reshape(n, N * nw).T),
            np.ascontiguousarray(PhiN),
        )
        return self.lifted


@numba.njit(cache=True, nogil=True, fastmath=True)
def carry(X0, PhiN, F):  # pragma: no cover - compiled
    """Block-end states: ``X0[j + 1] = Phi^N X0[j] + F[j]``."""
    nb, n = F.shape
    for j in range(nb):
        for c in range(n):
            acc = 0.0
            for r in range(n):
                acc += PhiN[c, r] * X0[j, r]
            X0[j + 1, c] = acc + F[j, c]


def resize(x: np.ndarray, sizes: tuple, new_sizes: tuple) -> np.ndarray:
    """Carry state parts whose size is unchanged; zero the others."""
    out = []
    o = 0
    for s, s2 in zip(sizes, new_sizes):
        part = x[o:o + s]
        out.append(part if s == s2 else np.zeros(s2))
        o += s
    return np.concatenate(out)
