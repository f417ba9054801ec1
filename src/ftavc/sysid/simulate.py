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

``method="modal"`` diagonalises ``A`` instead (real modal form ``A T = T Lambda_r``,
2 x 2 rotation blocks for complex pairs): every complex pair is one complex first-order
recursion ``eta+ = lambda eta + g u`` (a numba loop over samples, all poles at once),
``O(N n nu)``; it needs ``A`` diagonalisable with a well-conditioned eigenvector basis (identified
36-state models; the lifted method is used otherwise). As a plain simulator it is slower
than the BLAS-3 lifted method, but the same modal recursions give the state responses
to *every* state direction at once, which is what the fixed-pole refits of ``B, D`` /
``C, D`` (:func:`ftavc.sysid.refine_io`) need: one pass instead of ``n`` simulations.
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numba
import numpy as np

from .._validation import check_statespace, is_discrete
from ..exceptions import ModelError

__all__ = ["simulate"]


@dataclass(frozen=True)
class RealModalForm:
    """``A T = T A_r`` with ``A_r`` block diagonal: real poles and 2 x 2 rotation blocks.

    ``lam`` (m,) holds one pole per block (the one with positive imaginary part for a
    pair), ``cols`` (m,) the first state (column of ``T``) of every block and ``pair``
    (m,) whether the block is a complex pair (two states ``cols[k], cols[k] + 1``). In
    the modal coordinates ``xi = T^-1 x`` a pair's states are ``(Re eta, Im eta)`` of the
    complex recursion ``eta+ = lam eta + (g_c + i g_{c+1}) u`` with ``g = T^-1 B``.
    """

    T: np.ndarray
    Tinv: np.ndarray
    lam: np.ndarray
    cols: np.ndarray
    pair: np.ndarray
    cond: float


def real_modal_form(A: np.ndarray, cond_max: float = 1e8) -> RealModalForm | None:
    """Real modal form of ``A`` (see :class:`RealModalForm`), or ``None`` when ``A`` is
    not diagonalisable with an eigenvector basis of condition below ``cond_max`` (or the
    check ``||A T - T A_r|| <= 1e-10 ||A|| ||T||`` fails)."""
    A = np.asarray(A, float)
    n = A.shape[0]
    if n == 0:
        return None
    lam, V = np.linalg.eig(A)
    if not np.all(np.isfinite(lam)):
        return None
    T = np.empty((n, n))
    Ar = np.zeros((n, n))
    lams, cols, pair = [], [], []
    i = 0
    while i < n:
        v = V[:, i] / np.linalg.norm(V[:, i])
        if lam[i].imag == 0:
            T[:, i] = v.real
            Ar[i, i] = lam[i].real
            lams.append(complex(lam[i].real))
            cols.append(i)
            pair.append(False)
            i += 1
            continue
        if i + 1 >= n or lam[i].imag < 0 or lam[i + 1] != np.conj(lam[i]):
            return None  # not LAPACK's pair layout (should not happen)
        a, b = lam[i].real, lam[i].imag
        T[:, i] = 2 * v.real
        T[:, i + 1] = -2 * v.imag
        Ar[i:i + 2, i:i + 2] = [[a, -b], [b, a]]
        lams.append(complex(lam[i]))
        cols.append(i)
        pair.append(True)
        i += 2
    try:
        sv = np.linalg.svd(T, compute_uv=False)
    except np.linalg.LinAlgError:
        return None
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else np.inf
    if not cond < cond_max:
        return None
    res = np.linalg.norm(A @ T - T @ Ar)
    if res > 1e-10 * np.linalg.norm(A) * np.linalg.norm(T):
        return None
    return RealModalForm(T, np.linalg.inv(T), np.array(lams), np.array(cols, int),
                         np.array(pair, bool), cond)


@numba.njit(cache=True, nogil=True, fastmath=True)
def _modal_kernel(lr, li, cols, pair, u, Gr, Gi, out):  # pragma: no cover - compiled
    """Modal states ``xi[t]`` (N, n) (before the update) from rest, written into ``out``.

    Block ``k``: ``eta+ = lam_k eta + u[t] @ G[:, k]``; a pair stores ``(Re eta, Im eta)``
    in columns ``cols[k], cols[k] + 1``, a real pole ``eta`` in ``cols[k]``. Real
    arithmetic (numba's complex product carries C99 inf/nan handling, several times
    slower); the input term is formed per sample only for non-zero inputs."""
    N, nu = u.shape
    m = lr.shape[0]
    xr = np.zeros(m)
    xi = np.zeros(m)
    vr = np.empty(m)
    vi = np.empty(m)
    for t in range(N):
        for k in range(m):
            vr[k] = 0.0
            vi[k] = 0.0
        for j in range(nu):
            uj = u[t, j]
            if uj != 0.0:
                for k in range(m):
                    vr[k] += uj * Gr[j, k]
                    vi[k] += uj * Gi[j, k]
        for k in range(m):
            a = xr[k]
            b = xi[k]
            c = cols[k]
            out[t, c] = a
            if pair[k]:
                out[t, c + 1] = b
            xr[k] = lr[k] * a - li[k] * b + vr[k]
            xi[k] = lr[k] * b + li[k] * a + vi[k]


def modal_responses(form: RealModalForm, u: np.ndarray, G: np.ndarray | None = None,
                    extra: int = 0) -> np.ndarray:
    """Real modal states ``xi`` (N, n) driven by ``u`` (N, nu) through block gains ``G``.

    ``G`` (nu, m) complex (:func:`modal_input_gains`); default ones: every block driven
    by the single column of ``u`` (a pair's states are then ``Re, Im`` of
    ``u / (z - lambda)``, the responses to the state direction ``T e_c``). With
    ``extra > 0`` the array has ``extra`` more (uninitialised) columns for the caller."""
    u = np.asarray(u, float)
    if u.ndim == 1:
        u = u.reshape(-1, 1)
    m = form.lam.size
    if G is None:
        G = np.ones((u.shape[1], m), complex)
    G = np.asarray(G, complex)
    used = np.flatnonzero(np.any(u != 0, axis=0))  # experiments excite one input
    u, G = np.ascontiguousarray(u[:, used]), G[used]
    out = np.empty((u.shape[0], form.T.shape[0] + int(extra)))
    _modal_kernel(form.lam.real.copy(), form.lam.imag.copy(), form.cols, form.pair, u,
                  np.ascontiguousarray(G.real), np.ascontiguousarray(G.imag), out)
    return out


def modal_input_gains(form: RealModalForm, B: np.ndarray) -> np.ndarray:
    """Complex block input gains ``G`` (nu, m) of ``B`` in the modal coordinates."""
    g = form.Tinv @ np.asarray(B, float)  # (n, nu)
    G = g[form.cols].astype(complex)
    pc = form.cols[form.pair]
    G[form.pair] += 1j * g[pc + 1]
    return G.T


def simulate(sys: control.StateSpace, u: np.ndarray, x0: np.ndarray | None = None,
             method: str = "lifted", block: int = 32, start: int = 0) -> np.ndarray:
    """Response ``y`` (N, ny) of a discrete model to inputs ``u`` (N, nu) from ``x0`` (zero).

    Parameters
    ----------
    sys : StateSpace
        Discrete-time model.
    u : array (N, nu)
    x0 : array (n,), optional
    method : {"lifted", "modal", "loop"}
        ``lifted`` (default) is the block method of the module docstring; ``modal`` the
        diagonal recursions (falls back to ``lifted`` when ``A`` has no well-conditioned
        eigenvector basis, or ``x0`` is given; about 2-3x slower than ``lifted`` for a
        36-state model with 7 inputs, since ``lifted`` runs in BLAS-3, but it gives the
        state responses per mode); ``loop`` steps the recursion sample by sample in
        Python (reference).
    block : int
        Block length ``L`` of the lifted method.
    start : int
        Return the outputs from sample ``start`` on (``(N - start, ny)``); the states
        before it are still propagated exactly, but the lifted method forms no outputs
        there (validation on a held-out tail costs a fraction of a full simulation).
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
    N = u.shape[0]
    start = int(start)
    if not 0 <= start <= N:
        raise ModelError(f"start must lie in 0..{N}, got {start}")
    if method != "lifted":
        return _simulate_other(A, B, C, D, u, x0, method)[start:]
    return _lifted(A, B, C, D, u, x0, block, start)


def _simulate_other(A, B, C, D, u, x0, method) -> np.ndarray:
    """``loop`` (reference) and ``modal`` methods of :func:`simulate`."""
    n, N = A.shape[0], u.shape[0]
    x0 = np.zeros(n) if x0 is None else np.asarray(x0, float).ravel()
    if method == "loop":
        G = u @ B.T
        X = np.empty((N, n))
        x = x0.copy()
        for k in range(N):
            X[k] = x
            x = A @ x + G[k]
        return X @ C.T + u @ D.T
    if method not in ("lifted", "modal"):
        raise ModelError(f"method must be 'lifted', 'modal' or 'loop', got {method!r}")
    form = real_modal_form(A, cond_max=1e6) if not np.any(x0) else None
    if form is not None:
        xi = modal_responses(form, u, modal_input_gains(form, B))
        return xi @ (C @ form.T).T + u @ D.T
    return _lifted(A, B, C, D, u, x0, 32, 0)


def _lifted(A, B, C, D, u, x0, block: int, start: int) -> np.ndarray:
    """The lifted (block) simulation of the module docstring, outputs from ``start`` on."""
    n, nu, ny = A.shape[0], B.shape[1], C.shape[0]
    N = u.shape[0]
    x0 = np.zeros(n) if x0 is None else np.asarray(x0, float).ravel()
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
    # outputs: free part + forced (Toeplitz of Markov parameters), blocks from ``start``
    b0 = start // L
    Xs, Ub = Xs[b0:], Ub[b0:]
    nb2 = nb - b0
    O = CA.reshape(L * ny, n)
    Y = (Xs @ O.T).reshape(nb2, L, ny)
    H = np.empty((L, ny, nu))  # H[0] = D, H[k] = C A^{k-1} B
    H[0] = D
    for k in range(1, L):
        H[k] = C @ AB[k - 1]
    T = np.zeros((L, ny, L, nu))
    for j in range(L):
        T[j, :, : j + 1, :] = H[j::-1].transpose(1, 0, 2)
    Y += (Ub.reshape(nb2, L * nu) @ T.reshape(L * ny, L * nu).T).reshape(nb2, L, ny)
    return Y.reshape(nb2 * L, ny)[start - b0 * L:N - b0 * L]
