"""Numerical kernels of the Beard-Jones design (orthogonal / diagonal transformations only).

* :func:`balance_scaling` - exact (power-of-two) diagonal similarity that balances ``A``
  (LAPACK ``gebal`` through :func:`scipy.linalg.matrix_balance`), so that models in
  ``[q, qdot]`` coordinates with ``|A| ~ 1e8..1e12`` are handled at ``|A_s| ~ omega_max``.
* :func:`observable_split` - orthogonal observability staircase of ``(A, C)`` computed as
  the controllability staircase of the dual ``(A^T, C^T)`` with SLICOT ``AB01ND``.
* :func:`invariant_zeros` - invariant zeros of ``(A, B, C, D)`` (SLICOT ``AB08ND`` and the
  QZ algorithm on the reduced pencil, as python-control does, but on the balanced model).
* :func:`riccati_newton` - the eq. 3-20 / 4-13 completion Riccati equation by the Newton
  (Kleinman / Hewer) iteration from ``K = 0`` when the observable part is already stable:
  two or three Lyapunov solves of size ``n`` (one real Schur form each) instead of the
  ordered generalized Schur form of the ``2n + m`` extended pencil (SLICOT ``SB02OD``:
  118 s of a 128 s design at 1000 states, growing like ``n^4`` from cache misses).
* :func:`classify` - stable / marginal / unstable with an explicit tolerance, so that
  the zeros at ``s = 0`` (``z = 1``) of strain-rate sensing are never called stable.
* :func:`gap_rank`, :func:`is_negligible` (from :mod:`ftavc.lti`) - rank / zero decisions with
  a guard band: the
  nominal relative tolerance decides, but a value within ``band`` (a factor, default 100)
  of it means there is no clear gap and a :class:`~ftavc.exceptions.DesignError` names the
  values instead of deciding on rounding (issue 12: a decision that flips with the 16th
  digit on another CPU).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla
import slycot

from .._validation import check_memory
from ..lti import (
    GAP_BAND,
    RiccatiInfo,
    balance,
    care_residual,
    classify,
    dare_residual,
    gap_rank,
    is_negligible,
)
from ..lti._schur_lyap import LyapunovPair

DESIGN_MATRICES = 24
"""Peak number of dense ``n x n`` float64 arrays alive in a Beard-Jones design (model,
balanced and filter matrices, the orthogonal split, the Schur factors and the right-hand
sides of the Lyapunov solves, the verification products; measured peak ~20)."""

__all__ = [
    "GAP_BAND",
    "balance_scaling",
    "classify",
    "gap_rank",
    "invariant_zeros",
    "is_negligible",
    "observable_split",
    "check_design_memory",
    "riccati_newton",
]


def check_design_memory(n: int, what: str) -> None:
    """Refuse (:class:`~ftavc.exceptions.ResourceError`, with the estimate) a design of
    ``n`` states whose :data:`DESIGN_MATRICES` dense ``n x n`` arrays would not fit."""
    check_memory(DESIGN_MATRICES * 8 * int(n) ** 2, f"{what} on {n} states")

def balance_scaling(
    A: np.ndarray, B: np.ndarray | None = None, C: np.ndarray | None = None
) -> np.ndarray:
    """Diagonal state scaling (powers of 2): :func:`ftavc.lti.balance` (kept name)."""
    return balance(A, B, C)


def observable_split(
    A: np.ndarray, C: np.ndarray, tol: float = 0.0
) -> tuple[int, np.ndarray]:
    """Orthogonal observability staircase of the pair ``(A, C)``.

    Returns ``(n_obs, Z)`` with ``Z`` orthogonal such that, for ``Zo = Z[:, :n_obs]`` and
    ``Zu = Z[:, n_obs:]``, ``C Zu = 0`` and ``Zo^T A Zu = 0``: the span of ``Zu`` is the
    unobservable subspace (A-invariant), ``(Zo^T A Zo, C Zo)`` is observable.

    Computed as the controllable staircase of ``(A^T, C^T)`` (SLICOT AB01ND, rank
    decisions by orthogonal transformations; ``tol <= 0`` uses SLICOT's default
    ``n*n*eps*max(|A|, |C|)``).
    """
    n = A.shape[0]
    p = C.shape[0]
    if n == 0:
        return 0, np.eye(0)
    if p == 0 or not np.any(C):
        return 0, np.eye(n)
    if p == 1:
        return _observable_split_single(A, C, tol)
    # a scalar output scaling does not change the unobservable subspace; make |C| = |A|
    # so that SLICOT's rank tolerance n^2 eps max(|A|, |C|) is not set by sensor units
    nA = np.linalg.norm(A, 1)
    nC = np.linalg.norm(C, 1)
    Cn = C * (nA / nC) if nA > 0 and nC > 0 else C
    out = slycot.ab01nd(
        n, p, np.array(A.T, order="F"), np.array(Cn.T, order="F"), jobz="I", tol=tol
    )
    ncont = int(out[2])
    Z = np.asarray(out[5])
    return ncont, Z


def _observable_split_single(A: np.ndarray, c: np.ndarray, tol: float) -> tuple[int, np.ndarray]:
    """Single-output staircase: Householder ``H c^T = |c| e1``, then the Hessenberg form of
    ``H A^T H`` (LAPACK ``gehrd`` keeps ``e1``); the first negligible subdiagonal entry
    ends the observable (Krylov) part. Same rank test as SLICOT (``n^2 eps |A|``)."""
    n = A.shape[0]
    v = np.array(c, float).ravel()
    nv = np.linalg.norm(v)
    alpha = -np.copysign(nv, v[0]) if v[0] != 0 else -nv
    u = v.copy()
    u[0] -= alpha
    nu = np.linalg.norm(u)
    H = np.eye(n) if nu == 0 else np.eye(n) - 2.0 * np.outer(u, u) / nu**2
    At = H @ A.T @ H
    Hs, Q1 = sla.hessenberg(At, calc_q=True)
    Z = H @ Q1
    nA = max(np.linalg.norm(A, 1), np.finfo(float).tiny)
    tl = tol if tol > 0 else n * n * np.finfo(float).eps * nA
    sub = np.abs(np.diag(Hs, -1))
    small = np.flatnonzero(sub <= tl)
    nobs = int(small[0]) + 1 if small.size else n
    return nobs, Z


def invariant_zeros(
    A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray | None = None
) -> np.ndarray:
    """Invariant zeros of the system matrix ``[[A - sI, B], [C, D]]`` (SLICOT AB08ND).

    For a tall system (more outputs than inputs) these are the values ``s`` where the
    system matrix loses column rank; they include the output-decoupling zeros
    (unobservable modes of ``(C, A)``).
    """
    n, m = B.shape
    p = C.shape[0]
    if n == 0 or m == 0:
        return np.zeros(0, complex)
    Dm = np.zeros((p, m)) if D is None else np.asarray(D, float)
    # zeros do not depend on input / output scaling: normalise the columns of [B; D] and
    # the rows of [C D] so that the rank decisions of AB08ND are not fooled by units
    cn = np.linalg.norm(np.vstack([B, Dm]), axis=0)
    cn[cn == 0] = 1.0
    rn = np.linalg.norm(np.hstack([C, Dm]), axis=1)
    rn[rn == 0] = 1.0
    Bn, Cn, Dn = B / cn[None, :], C / rn[:, None], Dm / rn[:, None] / cn[None, :]
    out = slycot.ab08nd(
        n, m, p, np.array(A, order="F"), np.array(Bn, order="F"), np.array(Cn, order="F"),
        np.array(Dn, order="F"), equil="S",
    )
    nu = int(out[0])
    if nu == 0:
        return np.zeros(0, complex)
    z = sla.eigvals(out[8][:nu, :nu], out[9][:nu, :nu])
    z = z[np.isfinite(z)]
    return np.sort_complex(z.astype(complex))


def stability_margin(eigs: np.ndarray, discrete: bool) -> float:
    """``max Re`` (continuous) or ``max |z|`` (discrete); ``-inf`` / 0 for no eigenvalues."""
    e = np.atleast_1d(eigs)
    if e.size == 0:
        return 0.0 if discrete else -np.inf
    return float(np.max(np.abs(e))) if discrete else float(np.max(e.real))


def match_count(a: np.ndarray, b: np.ndarray, tol: float) -> int:
    """Number of entries of ``a`` that can be paired one-to-one with entries of ``b``."""
    used = np.zeros(len(b), bool)
    count = 0
    for x in a:
        if len(b) == 0:
            break
        d = np.abs(np.asarray(b) - x)
        d[used] = np.inf
        j = int(np.argmin(d))
        if d[j] <= tol * max(1.0, abs(x)):
            used[j] = True
            count += 1
    return count


def _are_residual(A, B, Q, R, X, discrete: bool):
    """``(Res(X), relative residual, gain K)`` of the CARE / DARE (N = 0), in the form
    and with the normalisation of :func:`ftavc.lti.care_residual` / ``dare_residual``."""
    if discrete:
        BX = B.T @ X
        G = BX @ A
        K = np.linalg.solve(R + BX @ B, G)
        T3 = G.T @ K
        AXA = A.T @ X @ A
        res = AXA - X - T3 + Q
        den = np.linalg.norm(AXA) + np.linalg.norm(X) + np.linalg.norm(T3) + np.linalg.norm(Q)
    else:
        G = B.T @ X
        K = np.linalg.solve(R, G)
        T3 = G.T @ K
        AX = A.T @ X
        res = AX + AX.T - T3 + Q
        den = 2 * np.linalg.norm(AX) + np.linalg.norm(T3) + np.linalg.norm(Q)
    res = 0.5 * (res + res.T)
    return res, float(np.linalg.norm(res) / max(den, np.finfo(float).tiny)), K


def riccati_newton(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, discrete: bool, *,
    equation: str, tol: float = 1e-8, max_iter: int = 25,
) -> tuple[np.ndarray, RiccatiInfo, np.ndarray] | None:
    """Stabilising Riccati solution of eq. 3-20 / 4-13 by Newton's method from ``K_0 = 0``.

    CARE ``A^T X + X A - X B R^-1 B^T X + Q = 0`` (DARE ``A^T X A - X - A^T X B (R +
    B^T X B)^-1 B^T X A + Q = 0``) for a stable ``A``. Newton's correction solves
    ``A_K^T dX + dX A_K = -Res(X)`` (``A_K^T dX A_K - dX = -Res(X)``) with the closed loop
    ``A_K = A - B K`` (Kleinman 1968, Hewer 1971: quadratic convergence, every iterate
    stabilising from ``K_0 = 0``). As long as the gain is a small perturbation of ``A``
    (the completion of a lightly damped structure: ``|B K| ~ 1e-7 |A|``) the correction is
    solved with the Schur form of ``A`` itself (chord steps: one Schur form in all, each
    step one recursive blocked ``dtrsyl`` and four products); a step that does not reduce
    the residual fourfold switches to full Newton steps (a new Schur form of ``A_K``; CARE
    only, a DARE then goes back to the caller).

    Returns ``(X, info, eigenvalues of A - B K)``, or ``None`` when ``A`` is not stable or
    the iteration does not reach ``tol``: the caller then uses :func:`ftavc.lti.solve_care` /
    ``solve_dare``. Verified as there: relative residual (:func:`ftavc.lti.care_residual` /
    ``dare_residual``, an independent evaluation) ``<= tol`` and a stable ``A - B K``.
    """
    pair0 = LyapunovPair(A, discrete)
    if not pair0.stable():
        return None  # K_0 = 0 is not stabilising
    X = X_prev = np.zeros_like(A)
    solver, n_schur, n_solve = pair0, 1, 0
    rel_prev = np.inf
    prev = None
    for _ in range(max_iter):
        res, rel, K = _are_residual(A, B, Q, R, X, discrete)
        if rel <= 1e-15 or (rel <= tol and rel > 0.5 * rel_prev):
            break  # converged, or on the rounding floor
        if n_solve > 1 and rel > 0.25 * rel_prev and solver is pair0:
            # chord steps too slow: undo the last one and go on with Newton steps on the
            # closed loop's Schur form (its stability is checked: after one step from
            # K = 0, Kleinman's first iterate, it is guaranteed).
            # Not for the DARE: the Stein solve is a column recursion (level 2), so five
            # Schur forms cost more than SLICOT's one (measured 0.09 s against 0.03 s on
            # the 40-state 5 kHz beam)
            if discrete:
                return None
            solver = None
            X, (res, rel, K) = X_prev, prev
        if solver is not pair0:
            solver = LyapunovPair(A - B @ K, discrete)
            n_schur += 1
            if not solver.stable():
                return None
        try:
            dX = solver.cost_matrix(res)
        except np.linalg.LinAlgError:
            return None
        X_prev, prev = X, (res, rel, K)
        X = X + dX
        n_solve += 1
        rel_prev = rel
    if not rel <= tol:
        return None
    rel = (dare_residual if discrete else care_residual)(A, B, Q, R, np.zeros(B.shape), X)
    ev = np.linalg.eigvals(A - B @ K)
    marg = float(1.0 - np.max(np.abs(ev))) if discrete else float(-np.max(ev.real))
    if not (rel <= tol and marg > 0):
        return None
    method = (f"newton-{'hewer' if discrete else 'kleinman'} ({n_solve} Lyapunov solves, "
              f"{n_schur} Schur forms)")
    return X, RiccatiInfo(equation, method, rel, None, marg, ()), ev
