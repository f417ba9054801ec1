"""Weak low-frequency modes: find them in the measured FRFs and add them to a model.

On the laboratory's strain-rate sensors the 6.5 Hz and 26 Hz modes sit 40-80 dB below
the band peak. The ARX equation error and the weighted Hankel singular values are
dominated by the strong modes, so the 36-state model drops them (and so does the true
84-state model reduced to 36 states). The deliberate choice made here:

1. **Find** lightly damped modes in a low band by a common-denominator least-squares
   fit of the H1 estimates of all input-output paths (the linearised "LSCF"/Levy
   criterion, ``min sum_ij || w_ij (b_ij(s) - a(s) H_ij(s)) ||^2`` with the numerators
   eliminated and ``w_ij`` the inverse standard deviation of H1 from the coherence),
   over narrow sub-bands (a 4th-order denominator per sub-band). Computational poles
   (``zeta`` outside ``[0.005, 0.25]`` or at the band edges) are discarded.
2. Modes that the reduced model does not already have (no pole within 3 %) are
   **added** as 2-state modal blocks: discrete pole ``z = exp(lambda T)``, residue
   matrix fitted by linear least squares to the simulation error of the reduced model
   on the estimation data, then made rank one (SVD), as a structural mode's residue is.
   The main model is reduced to ``order - 2 k`` states so the total stays ``order``.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import control
import numpy as np
import scipy.linalg as sla
import scipy.signal as sig

from ..exceptions import ModelError
from .dataset import Dataset
from .validation import frf_estimates

__all__ = ["add_modes", "find_modes"]


def _h1_all(data: Dataset, nperseg: int) -> list[tuple[np.ndarray, ...]]:
    """H1 of every excited input: per-input H1 or MIMO H1 (simultaneous excitation)."""
    return [h for est in frf_estimates(data, nperseg).values() for h in est]


def _lscf(h1s: list[tuple[np.ndarray, ...]], band: tuple[float, float], na: int) -> np.ndarray:
    """Continuous poles (rad/s) of the common denominator fitted on ``band`` (Hz)."""
    lo, hi = band
    D = np.zeros((na + 1, na + 1))
    nb = na + 1
    for f, H, coh in h1s:
        sel = (f >= lo) & (f <= hi)
        if sel.sum() < 2 * nb + 2:
            continue
        f, H, coh = f[sel], np.nan_to_num(H[sel]), np.clip(np.nan_to_num(coh[sel]), 0.0, 0.999)
        s = 1j * f / hi
        Oa = s[:, None] ** np.arange(na + 1)
        Ob = s[:, None] ** np.arange(nb + 1)
        for k in range(H.shape[1]):
            scale = np.abs(H[:, k]).mean()
            if scale == 0:
                continue
            w = np.sqrt(coh[:, k] / (1 - coh[:, k])) / scale
            Mb = w[:, None] * Ob
            Ma = (w * H[:, k])[:, None] * Oa
            Mb = np.vstack([Mb.real, Mb.imag])
            Ma = np.vstack([Ma.real, Ma.imag])
            Q, _ = np.linalg.qr(Mb)
            R = Ma - Q @ (Q.T @ Ma)
            D += R.T @ R
    if not np.any(D):
        return np.zeros(0, complex)
    a = np.append(np.linalg.solve(D[:na, :na], -D[:na, na]), 1.0)
    return np.roots(a[::-1]) * hi * 2 * np.pi


def find_modes(data: Dataset, band: tuple[float, float] = (3.0, 40.0), ratio: float = 4.0,
               nperseg: int | None = None, zeta_range: tuple[float, float] = (0.005, 0.25)
               ) -> list[dict[str, float]]:
    """Lightly damped modes in ``band`` (Hz) from the H1 estimates of every path.

    The band is covered by overlapping sub-bands ``[f, ratio f]``; each gets a
    4th-order common-denominator fit. Returns ``[{"f_hz", "zeta", "pole"}...]``
    (continuous pole in rad/s), duplicates (within 2 %) merged.
    """
    lo, hi = band
    if nperseg is None:
        # about 12 frequency lines across the half-power band of a 5 % mode at lo
        nperseg = int(2 ** np.ceil(np.log2(data.rate_hz / (0.1 * lo * 0.05 * 2))))
        nperseg = min(nperseg, min(e.n_samples for e in data.experiments) // 2)
    found: list[dict[str, float]] = []
    h1s = _h1_all(data, nperseg)
    f1 = lo
    while f1 < hi:
        f2 = min(f1 * ratio, hi * 1.2)
        poles = _lscf(h1s, (f1, f2), 4)
        for p in poles:
            if p.imag <= 0:
                continue
            wn = abs(p)
            z = -p.real / wn
            fn = wn / (2 * np.pi)
            inside = f1 + 0.1 * (f2 - f1) < fn < f2 - 0.1 * (f2 - f1) and fn <= hi
            if inside and zeta_range[0] < z < zeta_range[1]:
                if all(abs(fn / m["f_hz"] - 1) > 0.02 for m in found):
                    found.append({"f_hz": float(fn), "zeta": float(z), "pole": complex(p)})
        f1 = f1 * ratio / 2  # half-overlapping sub-bands
    return sorted(found, key=lambda m: m["f_hz"])


def add_modes(sys: control.StateSpace, modes: Sequence[dict[str, Any]], data: Dataset,
              starts: Sequence[int] | None = None, lowpass_hz: float | None = None
              ) -> tuple[control.StateSpace, dict[str, Any]]:
    """Append 2-state modal blocks for ``modes`` to discrete ``sys``, residues by LS.

    The residues are fitted to ``y - y_sys`` (simulation error of ``sys``) on the first
    ``starts[i]`` samples of every experiment (default: all samples), after a zero-phase
    low-pass at ``lowpass_hz`` of regressors and error (default: 1.5 x the highest mode).
    """
    from .simulate import simulate

    dt = float(sys.dt)
    zs = [np.exp(complex(m["pole"]) * dt) for m in modes]
    k = len(zs)
    if k == 0:
        return sys, {"added": []}
    nu, ny = sys.ninputs, sys.noutputs
    if lowpass_hz is None:
        lowpass_hz = 1.5 * max(float(m["f_hz"]) for m in modes)
    p = 2 * k * nu
    blocks = []  # per experiment: (regressors of the excited inputs' columns, error, cols)
    sos = None if lowpass_hz is None else sig.butter(4, lowpass_hz, fs=1 / dt, output="sos")
    for i, e in enumerate(data.experiments):
        n = e.n_samples if starts is None else int(starts[i])
        u = e.u[:n]
        err = e.y[:n] - simulate(sys, u)
        exc = [j for j in range(nu) if np.any(u[:, j])]
        if not exc:
            continue
        idx = [2 * (r * nu + j) + q for r in range(k) for j in exc for q in (0, 1)]
        Phi = np.empty((n, len(idx)))
        c = 0
        for z in zs:
            for j in exc:
                xi = sig.lfilter([0.0, 1.0], [1.0, -z], u[:, j].astype(complex))
                Phi[:, c] = xi.real
                Phi[:, c + 1] = xi.imag
                c += 2
        if sos is not None:
            # fit the residues in the low band only (the simulation error elsewhere is
            # the main model's, not these modes'): the same causal filter on both sides
            Phi = sig.sosfilt(sos, Phi, axis=0)
            err = sig.sosfilt(sos, err, axis=0)
        blocks.append((Phi, err, np.array(idx)))
    used = np.zeros(p, bool)
    for Phi, _, idx in blocks:
        used[idx[np.any(Phi != 0, axis=0)]] = True
    theta = np.zeros((p, ny))
    pos = np.cumsum(used) - 1  # column index among the used ones
    if not used.any():
        raise ModelError("add_modes: no experiment excites any input (nothing to fit the "
                         "residues to)")
    theta[used] = _tsqr_lstsq([(Phi[:, used[idx]], E, pos[idx[used[idx]]])
                               for Phi, E, idx in blocks], p=int(used.sum()))
    A = [np.asarray(sys.A)]
    Bs = [np.asarray(sys.B)]
    Cs = [np.asarray(sys.C)]
    added = []
    for r, z in enumerate(zs):
        alpha = theta[2 * r * nu:2 * (r + 1) * nu:2].T  # (ny, nu) = 2 Re R
        beta = theta[2 * r * nu + 1:2 * (r + 1) * nu:2].T  # = -2 Im R
        Rm = (alpha - 1j * beta) / 2
        U, S, Vh = np.linalg.svd(Rm)
        c = np.sqrt(S[0]) * U[:, 0]
        g = np.sqrt(S[0]) * Vh[0]  # xi+ = z xi + g . u
        a, b = z.real, z.imag
        A.append(np.array([[a, -b], [b, a]]))
        Bs.append(np.vstack([g.real, g.imag]))
        Cs.append(np.column_stack([2 * c.real, -2 * c.imag]))
        added.append({"f_hz": float(modes[r]["f_hz"]), "zeta": float(modes[r]["zeta"]),
                      "rank1_fraction": float(S[0] / S.sum()) if S.sum() > 0 else 0.0})
    from scipy.linalg import block_diag

    out = control.ss(block_diag(*A), np.vstack(Bs), np.hstack(Cs), sys.D, sys.dt,
                     inputs=list(sys.input_labels), outputs=list(sys.output_labels),
                     name=sys.name)
    return out, {"added": added}


def _tsqr_lstsq(blocks, p: int | None = None) -> np.ndarray:
    """Least squares ``min ||R x - y||`` over row blocks ``(R_k, Y_k)``.

    A block may be ``(R_k, Y_k, cols_k)``: ``R_k`` then holds only the columns
    ``cols_k`` of the full ``p``-column regressor (the others are zero in those rows,
    e.g. inputs not excited in that experiment).
    Column-equilibrated normal equations (BLAS-3 Gram matrix) with iterative
    refinement on explicitly computed residuals ``R^T (Y - R x)``, which converges to
    the least-squares solution while ``cond(R)^2 eps < 1``; otherwise a tall-skinny
    Householder QR of ``[R_k Y_k]`` blocks is used.
    """
    full = []
    for blk in blocks:
        R, Y = blk[0], blk[1]
        cols = blk[2] if len(blk) > 2 else np.arange(R.shape[1])
        full.append((R, Y.reshape(R.shape[0], -1), np.asarray(cols, int)))
    blocks = full
    if p is None:
        p = max(int(c.max()) + 1 for _, _, c in blocks)
    nrhs = blocks[0][1].shape[1]
    G = np.zeros((p, p))
    b = np.zeros((p, nrhs))
    for R, Y, c in blocks:
        G[np.ix_(c, c)] += R.T @ R
        b[c] += R.T @ Y
    d = np.sqrt(np.diag(G))
    d[d == 0] = 1.0
    try:
        L = np.linalg.cholesky(G / np.outer(d, d))
        sv = np.linalg.svd(L, compute_uv=False)
        if (sv[0] / sv[-1]) ** 2 * np.finfo(float).eps > 1e-3:
            raise np.linalg.LinAlgError
    except np.linalg.LinAlgError:
        facs = []
        for R, Y, c in blocks:
            Rf = np.zeros((R.shape[0], p))
            Rf[:, c] = R
            facs.append(np.linalg.qr(np.hstack([Rf, Y]), mode="r"))
        F = np.linalg.qr(np.vstack(facs), mode="r")
        return sla.solve_triangular(F[:p, :p], F[:p, p:], lower=False)

    def solve(rhs):
        return sla.cho_solve((L, True), rhs / d[:, None]) / d[:, None]

    x = solve(b)
    for _ in range(3):
        r = np.zeros_like(b)
        for R, Y, c in blocks:
            r[c] += R.T @ (Y - R @ x[c])
        dx = solve(r)
        x = x + dx
        if np.linalg.norm(dx) <= 1e-13 * np.linalg.norm(x):
            break
    return x


def refine_io(sys: control.StateSpace, data: Dataset, starts: Sequence[int] | None = None,
              input_labels: Sequence[str] | None = None, method: str = "auto",
              direct: bool = True, fit_b: bool | str = "auto"
              ) -> tuple[control.StateSpace, dict[str, Any]]:
    """Output-error refit of ``B, D`` then ``C, D`` for fixed poles (``A`` kept).

    For fixed ``A`` the simulated output is linear in ``(B, D)`` given ``C`` and in
    ``(C, D)`` given ``B``: each is one linear least-squares problem on the
    simulation error over the first ``starts[i]`` samples of every experiment (the
    estimation data). The column ``j`` of ``B`` and ``D`` is fitted on the experiments
    exciting input ``j`` (alone, or with others: experiments marked ``"all"``, where the
    response to the other columns, with their current values, is subtracted first: one
    Gauss-Seidel sweep over the columns). Poles, hence resonance frequencies and stability, are
    unchanged; the fit % (a simulation criterion) can only improve on the data used.

    The regressors are the responses to every state direction. ``method="modal"``
    (used by ``"auto"`` when ``A`` has a well-conditioned eigenvector basis) computes
    them as a filtering problem: in the real modal form ``A T = T A_r`` the responses
    of all ``n`` directions to one input are the ``n / 2`` complex first-order
    recursions ``eta+ = lambda eta + u_j`` (one pass over the data), the regressor
    for ``B`` is then parametrised as ``B = T B_r`` (a bijection, so the least-squares
    solution is the same), and the states for the ``C, D`` step are again one pass.
    ``method="simulate"`` simulates the ``n`` state directions one by one (reference,
    ``n`` times the cost). Both then solve the stacked problems by the
    equilibrated normal equations with iterative refinement (QR fallback).
    ``direct=False`` fixes ``D = 0`` (no feed-through parameters in either step);
    ``fit_b``: ``"auto"`` (default) fits the ``(B, D)`` columns on one-at-a-time
    experiments only (a simultaneous record would need the Gauss-Seidel sweep, several
    times the cost for a gain below 0.1 fit points on the laboratory data); ``True``
    uses simultaneous records too; ``False`` skips the step (``C, D`` only: one linear
    problem).
    """
    from .simulate import real_modal_form

    if method not in ("auto", "modal", "simulate"):
        raise ModelError(f"method must be 'auto', 'modal' or 'simulate', got {method!r}")
    A = np.asarray(sys.A, float)
    B = np.asarray(sys.B, float).copy()
    C = np.asarray(sys.C, float).copy()
    D = np.asarray(sys.D, float).copy()
    if not direct:
        D[:] = 0.0
    ny = C.shape[0]
    form = None if method == "simulate" else real_modal_form(A)
    if method == "modal" and form is None:
        raise ModelError("refine_io(method='modal'): A has no well-conditioned eigenvector "
                         "basis (use method='simulate')")
    labels = list(input_labels or sys.input_labels)
    segs = []
    for i, e in enumerate(data.experiments):
        k = e.n_samples if starts is None else int(starts[i])
        segs.append((e.excited, e.u[:k], e.y[:k]))
    shared = ("all", "") if fit_b is True else ()
    refit_cols, paths = _refit_bd(A, B, C, D, segs, labels if fit_b else [], form, sys.dt,
                                  direct, shared)
    C, D = _refit_cd(A, B, segs, form, sys.dt, direct, ny)
    out = control.ss(A, B, C, D, sys.dt, inputs=list(sys.input_labels),
                     outputs=list(sys.output_labels), name=sys.name)
    return out, {"refit_inputs": refit_cols, "bd_path": paths,
                 "modal_cond": None if form is None else form.cond}


def _refit_bd(A, B, C, D, segs, labels, form, dt, direct, shared):
    """The ``(B, D)`` step of :func:`refine_io`, column by column, in place."""
    from .simulate import simulate

    n, ny = A.shape[0], C.shape[0]
    refit_cols, paths = [], []
    for j, lab in enumerate(labels):
        parts = []  # (u_j (N, 1), target y - rest (N, ny))
        for exc, u, y in segs:
            if (exc != lab and exc not in shared) or not np.any(u[:, j]):
                continue
            others = np.delete(np.arange(B.shape[1]), j)
            rest = 0.0
            if others.size and np.any(u[:, others]):
                rest = simulate(control.ss(A, B[:, others], C, D[:, others], dt),
                                u[:, others])
            parts.append((u[:, j:j + 1], y - rest))
        if not parts:
            continue
        th = None
        if form is not None:
            th = _bd_modal(form, C, parts, direct)
        if th is not None:
            B[:, j] = form.T @ th[:n]
            paths.append("modal")
        else:
            th = _tsqr_lstsq([(_bd_regressor(A, C, uj, dt)[:, :n + (ny if direct else 0)],
                               Y.reshape(-1)) for uj, Y in parts])[:, 0]
            B[:, j] = th[:n]
            paths.append("simulate")
        if direct:
            D[:, j] = th[n:]
        refit_cols.append(lab)
    return refit_cols, paths


def _refit_cd(A, B, segs, form, dt, direct, ny):
    """The ``(C, D)`` step of :func:`refine_io`: one least-squares problem on the states."""
    from .simulate import modal_input_gains, modal_responses, simulate

    n = A.shape[0]
    used = np.zeros(n + B.shape[1], bool)
    used[:n] = True
    for _, u, _ in segs:
        used[n:] |= np.any(u != 0, axis=0) & direct
    if form is not None:
        G = modal_input_gains(form, B)
    else:
        sx = control.ss(A, B, np.eye(n), np.zeros((n, B.shape[1])), dt)
    blocks = []
    for _, u, y in segs:
        nz = np.flatnonzero(np.any(u != 0, axis=0)) if direct else np.zeros(0, int)
        if form is not None:
            # modal states xi (x = T xi): regress on xi, C = C_xi T^-1 (a bijection)
            Z = modal_responses(form, u, G, extra=nz.size)
        else:
            Z = np.empty((u.shape[0], n + nz.size))
            Z[:, :n] = simulate(sx, u)
        Z[:, n:] = u[:, nz]
        blocks.append((Z, y, np.concatenate([np.arange(n), n + nz])))
    pos = np.cumsum(used) - 1
    th = np.zeros((n + B.shape[1], ny))
    th[used] = _tsqr_lstsq([(Z, y, pos[c]) for Z, y, c in blocks], p=int(used.sum()))
    C = th[:n].T if form is None else th[:n].T @ form.Tinv
    return C, th[n:].T


def _bd_regressor(A, C, uj, dt) -> np.ndarray:
    """Explicit (B, D) regressor (N ny, n + ny): one simulation per state direction."""
    from .simulate import simulate

    n, ny, N = A.shape[0], C.shape[0], uj.shape[0]
    RT = np.zeros((n + ny, N, ny))  # transposed: contiguous rows
    for i in range(n):
        ei = np.zeros((n, 1))
        ei[i] = 1.0
        RT[i] = simulate(control.ss(A, ei, C, np.zeros((ny, 1)), dt), uj)
    for a in range(ny):
        RT[n + a, :, a] = uj[:, 0]
    return RT.reshape(n + ny, N * ny).T


def _bd_modal(form, C: np.ndarray, parts, direct: bool = True) -> np.ndarray | None:
    """(B, D) column refit in modal coordinates without forming the regressor.

    Parameters ``p`` (``B_j = T p``) and ``d`` (``D_j``). With ``xi`` (N, n) the modal
    states driven by ``u_j`` through unit gains, the response to ``p`` is
    ``y = (xi P(p)) (C T)^T`` where ``P(p)`` is block diagonal (``[[p_c, p_c+1],
    [-p_c+1, p_c]]`` per pair, ``p_c`` per real pole). The normal equations
    ``R^T R``, ``R^T Y`` of the (N ny)-row regressor are assembled exactly from the
    small correlations ``xi^T xi``, ``xi^T u``, ``xi^T Y``, ``u^T u``, ``u^T Y``
    (``O(N n^2)``, no ``N ny x n`` array), and solved like :func:`_tsqr_lstsq`:
    equilibrated Cholesky with iterative refinement on explicit residuals
    ``R^T (Y - R x)``. Returns ``None`` when ``cond^2 eps`` is too large (the caller
    then forms the regressor and uses QR). ``direct=False``: no ``d`` (``D_j = 0``).
    """
    from .simulate import modal_responses

    n = form.T.shape[0]
    ny = C.shape[0]
    CT = C @ form.T
    # P(e_c) as (state s, output-state q, sign) entries, at most two per column c
    S = np.zeros((n, 2), int)
    Q = np.zeros((n, 2), int)
    SG = np.zeros((n, 2))
    for k, c in enumerate(form.cols):
        if form.pair[k]:
            S[c], Q[c], SG[c] = (c, c + 1), (c, c + 1), (1, 1)
            S[c + 1], Q[c + 1], SG[c + 1] = (c, c + 1), (c + 1, c), (1, -1)
        else:
            S[c], Q[c], SG[c] = (c, c), (c, c), (1, 0)
    W = CT.T @ CT
    xis = [(modal_responses(form, uj), uj[:, 0], Y) for uj, Y in parts]
    K = sum(x.T @ x for x, _, _ in xis)
    ku = sum(x.T @ u for x, u, _ in xis)
    uu = sum(u @ u for _, u, _ in xis)
    G = np.zeros((n + ny, n + ny))
    Wq = W[Q[:, :, None, None], Q[None, None, :, :]]
    Kq = K[S[:, :, None, None], S[None, None, :, :]]
    G[:n, :n] = np.einsum("ci,dj,cidj->cd", SG, SG, Wq * Kq)
    cross = np.einsum("ci,aci,ci->ca", SG, CT[:, Q], ku[S])  # (n, ny)
    G[:n, n:] = cross
    G[n:, :n] = cross.T
    G[n:, n:] = uu * np.eye(ny)
    if not direct:
        G = G[:n, :n]

    def rhs(E_list):
        r = np.zeros(n + ny)
        for (x, u, _), E in zip(xis, E_list):
            Ky = x.T @ E  # (n, ny)
            r[:n] += np.einsum("ci,aci,cia->c", SG, CT[:, Q], Ky[S])
            r[n:] += u @ E
        return r if direct else r[:n]

    def predict(th, x, u):
        p, d = th[:n], (th[n:] if direct else np.zeros(ny))
        P = np.zeros((n, n))
        for c in range(n):
            for i in range(2):
                if SG[c, i]:
                    P[S[c, i], Q[c, i]] += SG[c, i] * p[c]
        return x @ (P @ CT.T) + np.outer(u, d)

    dsc = np.sqrt(np.diag(G))
    dsc[dsc == 0] = 1.0
    try:
        L = np.linalg.cholesky(G / np.outer(dsc, dsc))
        sv = np.linalg.svd(L, compute_uv=False)
    except np.linalg.LinAlgError:
        return None
    if (sv[0] / sv[-1]) ** 2 * np.finfo(float).eps > 1e-3:
        return None

    def solve(r):
        return sla.cho_solve((L, True), r / dsc) / dsc

    th = solve(rhs([Y for _, _, Y in xis]))
    for _ in range(3):
        dth = solve(rhs([Y - predict(th, x, u) for x, u, Y in xis]))
        th = th + dth
        if np.linalg.norm(dth) <= 1e-13 * np.linalg.norm(th):
            break
    return th
