"""Lifted block evaluation of one LTI loop configuration.

A :class:`Config` holds the discrete loop ``x+ = Phi x + Gamma w, z = H x + J w`` of one
configuration and, for a block length ``N``, its lifted form: the block-end state
``x_{j+1} = Phi^N x_j + Psi w_j`` and all outputs of a block ``Z = O x_j + T W_j``
(free response ``O``, lower block-Toeplitz forced response ``T``), stacked so that one
GEMM per chunk of blocks gives every output (see :mod:`ftavc.simulation.engine`).

The block length comes from the sizes (:func:`auto_block`, ``~ n / sqrt(n_w n_z)``) and is
verified per configuration against the step recursion (:meth:`Config.probe_error`,
halved on strongly non-normal loops); the lifted matrices' memory is checked first
(:func:`lift_bytes`, :func:`ftavc._validation.check_memory`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba
import numpy as np

from .._validation import check_memory

__all__ = ["LIFT_TOL", "MAX_BLOCK", "Config", "auto_block", "carry", "lift_bytes", "matrix_power",
           "resize"]

MAX_BLOCK = 256
"""Largest automatic block length (:func:`auto_block`)."""

LIFT_TOL = 1e-10
"""Accepted relative error of one automatic lifted block against the step recursion."""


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
    block: int = 0  # the automatic block length, once chosen

    lift_error: float = 0.0  # relative error of the lifted block against N steps (probe)

    def block_length(self, fixed: int | None) -> int:
        """``fixed`` if given, else :func:`auto_block` of this configuration's sizes,
        halved until one lifted block reproduces the step recursion to :data:`LIFT_TOL`
        (:meth:`probe_error`): on a strongly non-normal loop (``|Phi^k|`` growing to 1e7
        before it decays, e.g. an identified model with a mu-augmented filter) the powers
        ``H Phi^i`` lose digits and a long block would be wrong."""
        if fixed:
            return int(fixed)
        if not self.block:
            N = auto_block(self.Phi.shape[0], self.Gam.shape[1], self.H.shape[0])
            while N > 1:
                self.lift(N)
                self.lift_error = self.probe_error()
                if self.lift_error <= LIFT_TOL:
                    break
                N //= 2
            self.block = N
        return self.block

    def probe_error(self, seed: int = 0) -> float:
        """Relative difference of the lifted outputs and block-end state of one block
        (the cached lift) against ``N`` explicit steps ``x <- Phi x + Gamma w`` from a
        random state and input (fixed ``seed``: the choice is reproducible)."""
        N, OT, Psi2, PhiN = self.lifted
        n, nw = self.Gam.shape
        rng = np.random.default_rng(seed)
        x0 = rng.standard_normal(n)
        W = rng.standard_normal((N, nw))
        x = x0.copy()
        Z = np.empty((N, self.H.shape[0]))
        for k in range(N):
            Z[k] = self.H @ x + self.J @ W[k]
            x = self.Phi @ x + self.Gam @ W[k]
        Zl = np.concatenate([x0, W.ravel()]) @ OT
        xl = PhiN @ x0 + W.ravel() @ Psi2
        tiny = np.finfo(float).tiny
        ez = np.max(np.abs(Zl - Z.ravel())) / max(np.max(np.abs(Z)), tiny)
        ex = np.max(np.abs(xl - x)) / max(np.max(np.abs(x)), tiny)
        return float(max(ez, ex))

    def lift(self, N: int) -> tuple:
        """``(N, [O; T] stacked for [X_0 | W] @ ., Psi^T, Phi^N)`` (cached per ``N``).

        Built with ``O(N nz n^2 + N nw n^2 + log2(N) n^3)`` work: the free response
        ``O_i = H Phi^i`` by right products (``nz`` rows each), the Markov parameters
        ``H Phi^i Gamma = O_i Gamma``, ``Psi`` by ``Phi``-products of ``Gamma`` (``nw``
        columns each) and ``Phi^N`` by binary powering (``N`` a power of two: squarings
        only); the memory of the lifted matrices is checked first.
        """
        if self.lifted is not None and self.lifted[0] == N:
            return self.lifted
        Phi, Gam, H, J = self.Phi, self.Gam, self.H, self.J
        n, nw = Gam.shape
        nz = H.shape[0]
        check_memory(lift_bytes(n, nw, nz, N),
                     f"the lifted blocks (N = {N}) of a {n}-state loop configuration")
        # stacked for one GEMM per chunk: [X_0 | W] @ OT, OT = [O^T; T^T]
        OT = np.zeros((n + N * nw, N * nz))
        Ot = OT[:n].reshape(n, N, nz)  # Ot[:, i, :] = (H Phi^i)^T
        Oi = np.array(H, dtype=float)
        for i in range(N):
            Ot[:, i, :] = Oi.T
            if i + 1 < N:
                Oi = Oi @ Phi
        Tt = OT[n:].reshape(N, nw, N, nz)  # Tt[j, :, i, :] = T[i, j]^T
        # markov[d] = H Phi^d Gamma for d = 0 .. N-2 (row blocks of O times Gamma)
        markov = (Gam.T @ OT[:n]).reshape(nw, N, nz).transpose(1, 0, 2)
        diag = np.arange(N)
        Tt[diag, :, diag, :] = J.T
        for d in range(N - 1):  # block diagonal d + 1 below the main one of T
            Tt[diag[:N - 1 - d], :, diag[d + 1:], :] = markov[d]
        Psi = np.empty((n, N, nw))
        G = Gam.copy()
        for j in range(N - 1, -1, -1):
            Psi[:, j, :] = G
            if j:
                G = Phi @ G
        # Phi^N stays in the loop's own coordinates: a real Schur form Phi^N = U S U^T
        # (half of it read by the recursion) was measured 5x slower in the compiled
        # recursion (no SIMD for the triangular row loop: 124 ms against 23 ms for 390
        # blocks of 640 states) and lost 3 digits on the unbalanced [q, qdot] states
        self.lifted = (N, OT, np.ascontiguousarray(Psi.reshape(n, N * nw).T),
                       np.ascontiguousarray(matrix_power(Phi, N)))
        return self.lifted


def matrix_power(Phi: np.ndarray, N: int) -> np.ndarray:
    """``Phi^N`` by binary powering (``floor(log2 N)`` squarings plus one product per
    further set bit of ``N``)."""
    result = None
    base = Phi
    k = int(N)
    while k:
        if k & 1:
            result = base.copy() if result is None else result @ base
        k >>= 1
        if k:
            base = base @ base
    return np.eye(Phi.shape[0]) if result is None else result


def lift_bytes(n: int, nw: int, nz: int, N: int) -> int:
    """Bytes of the lifted matrices of one configuration (``OT``, ``Psi``, ``Phi^N``) and
    the transient copies made while building them."""
    return 8 * ((n + N * nw) * N * nz + 2 * n * N * nw + 4 * n * n + N * nw * nz)


def auto_block(n: int, nw: int, nz: int) -> int:
    """Block length ``N`` from the sizes: the per-sample cost of the engine is
    ``n^2 / N`` (the sequential block-end recursion, matrix-vector speed) plus
    ``(n + N nw) nz`` (the outputs, one GEMM) plus ``n nw`` (the block inputs); the sum is
    smallest at ``N ~ n / sqrt(nw nz)``. Rounded up to a power of two (``Phi^N`` by
    squarings only; the recursion runs at matrix-vector speed, the outputs at GEMM speed, so
    the longer side of the flat optimum is the faster one: measured 0.40 / 0.43 / 0.45
    us/step for N = 32 / 16 / 8 at 80 states) and kept in ``[8, 256]``."""
    est = n / np.sqrt(max(nw, 1) * max(nz, 1))
    return int(2 ** int(np.clip(np.ceil(np.log2(max(est, 1.0)) - 1e-9), 3, 8)))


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
