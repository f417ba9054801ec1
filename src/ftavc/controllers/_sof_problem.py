"""The Levine-Athans cost of static output feedback and its derivatives (eq. 2-4/2-5, 3-5/3-6).

:class:`_Problem` holds the plant in diagonally balanced coordinates and evaluates, for a
gain ``K``, the cost ``J = tr(P X0)``, the gradient ``dJ/dK``, the Anderson-Moore
direction and the exact Hessian (see :mod:`ftavc.controllers.output_feedback` for the
equations). Every evaluation uses one real Schur form of ``A_c = A - B K C``
(:class:`ftavc.lti._schur_lyap.LyapunovPair`): its eigenvalues decide stability, and the
same factor serves the cost, the covariance and the Hessian's Lyapunov equations.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.linalg.lapack import zgecon

from ..lti import balance
from ..lti._stein import stein_triangular
from ..lti._sylvester import trlyap
from ._lyap import LyapunovPair, lyap_residual


# --------------------------------------------------------------------------- problem
@dataclass
class _Eval:
    K: np.ndarray
    J: float
    eigs: np.ndarray
    pair: LyapunovPair | None = None
    P: np.ndarray | None = None
    L: np.ndarray | None = None
    G: np.ndarray | None = None
    M: np.ndarray | None = None
    Re: np.ndarray | None = None
    rel: float = np.inf
    err: float = 0.0  # |tr(P X0) - tr(Qk L)|: numerical accuracy of J


class _Problem:
    """The SOF cost in balanced coordinates: ``x = T xb`` with ``T = diag(s)``."""

    def __init__(self, A, B, C, Q, R, X0, discrete: bool, free: np.ndarray | None = None):
        s = balance(A)
        # structural constraint: only the entries ``free`` of K are optimised (None: all)
        self.free = None if free is None or bool(np.all(free)) else np.asarray(free, bool)
        self.idx = (None if self.free is None else np.flatnonzero(self.free.ravel()))
        self.s = s
        ti = 1.0 / s
        self.A = ti[:, None] * A * s[None, :]
        self.B = ti[:, None] * B
        self.C = C * s[None, :]
        self.Q = s[:, None] * Q * s[None, :]
        self.X0 = ti[:, None] * X0 * ti[None, :]
        self.R = R
        self.discrete = discrete
        self.nev = 0
        self.unstable_eigs: np.ndarray | None = None
        self.hessian_method = "schur"  # m p triangular Lyapunov solves, or "eigen"
        self.hessian_paths: list[str] = []  # the path each Hessian took

    def closed(self, K: np.ndarray) -> np.ndarray:
        return self.A - self.B @ K @ self.C

    def evaluate(self, K: np.ndarray, grad: bool = True, ref: _Eval | None = None) -> _Eval | None:
        """Cost (and gradient) at ``K``; ``None`` if ``K`` does not stabilise.

        With ``ref`` (an evaluated iterate) the cost is computed as ``J_ref + dJ`` where
        ``dJ = tr(dP X0)`` and ``dP = P - P_ref`` solves a Lyapunov equation whose
        right-hand side is formed from the *change* of gain: the cost difference is
        then accurate relative to itself, not only to ``J`` (this is what lets the
        line search resolve decreases far below ``eps * J`` near the optimum).
        """
        self.nev += 1
        Ac = self.closed(K)
        if not np.all(np.isfinite(Ac)):
            return None
        pair = LyapunovPair(Ac, self.discrete)
        if not pair.stable():
            self.unstable_eigs = pair.eigs  # lets the line search aim below the boundary
            return None
        CK = K @ self.C
        Qk = self.Q + CK.T @ self.R @ CK
        try:
            if ref is not None and ref.P is not None:
                dK = K - ref.K  # exact (Sterbenz) for nearby gains
                E = self.B @ dK @ self.C  # Ac = Ac_ref - E
                P0 = ref.P
                CK0 = ref.K @ self.C
                # dQ = CK' R CK - CK0' R CK0 written proportional to dK: the plain
                # difference of the two products leaves an eps*|Q_K| error that does not
                # shrink with the step and showed up as spurious "decreases" of J at
                # 400 states (steps of 1e-9 accepted while the gradient stalled)
                CdK = dK @ self.C
                dQ = CdK.T @ self.R @ CK + CK0.T @ self.R @ CdK
                if self.discrete:
                    Ac0 = Ac + E
                    X = E.T @ P0 @ Ac0
                    rhs = -X - X.T + E.T @ P0 @ E + dQ
                else:
                    X = E.T @ P0
                    rhs = -X - X.T + dQ
                dP = pair.cost_matrix((rhs + rhs.T) / 2)
                P = P0 + dP
                J = ref.J + float(np.sum(dP * self.X0))
            else:
                P = pair.cost_matrix(Qk)
                J = float(np.sum(P * self.X0))
        except np.linalg.LinAlgError:
            return None
        if not np.isfinite(J):
            return None
        ev = _Eval(K=K, J=J, eigs=pair.eigs, pair=pair, P=P)
        if grad:
            self.gradient(ev)
        return ev

    def gradient(self, ev: _Eval) -> None:
        assert ev.pair is not None and ev.P is not None
        L = ev.pair.covariance(self.X0)
        C, B, P = self.C, self.B, ev.P
        M = C @ L @ C.T
        M = (M + M.T) / 2
        if self.discrete:
            Re = self.R + B.T @ P @ B
            BPL = B.T @ P @ self.A @ L @ C.T
        else:
            Re = self.R
            BPL = B.T @ P @ L @ C.T
        RKM = Re @ ev.K @ M
        CK = ev.K @ C
        ev.err = abs(ev.J - float(np.sum((self.Q + CK.T @ self.R @ CK) * L)))
        ev.L, ev.M, ev.Re = L, M, (Re + Re.T) / 2
        if self.free is not None:  # gradient projected onto the free entries
            RKM, BPL = RKM * self.free, BPL * self.free
        ev.G = 2.0 * (RKM - BPL)
        den = max(np.linalg.norm(RKM), np.linalg.norm(BPL), np.finfo(float).tiny)
        ev.rel = float(np.linalg.norm(RKM - BPL) / den)

    def direction(self, ev: _Eval) -> np.ndarray:
        """Anderson-Moore / Moerder-Calise direction ``Kbar - K = -R_e^{-1} G M^{-1} / 2``.

        With a structure, ``Kbar`` solves the stationarity condition restricted to the
        free entries, ``P(R_e Kbar M) = P(B^T P (A) L C^T)``: the free-entry block of
        ``kron(R_e, M^T)`` (positive definite) is solved for ``D = Kbar - K``, which is
        a descent direction (``<G, D> = -1/2 g_f^T W_ff^{-1} g_f < 0``).
        """
        assert ev.G is not None and ev.M is not None and ev.Re is not None
        if self.idx is not None:
            f = self.idx
            W = np.kron(ev.Re, ev.M.T)[np.ix_(f, f)]
            D = np.zeros(ev.G.size)
            D[f] = -0.5 * np.linalg.solve(W, ev.G.ravel()[f])
            return D.reshape(ev.G.shape)
        X = np.linalg.solve(ev.Re, ev.G)
        return -0.5 * np.linalg.solve(ev.M, X.T).T

    def hessian(self, ev: _Eval) -> np.ndarray:
        """Exact Hessian of ``J`` in ``vec(K)`` (row-major), from the differentiated
        Lyapunov equations on the Schur factor of the current ``A_c``.

        With a structure: the block of the free entries only (rows and columns ``idx``).
        """
        if self.discrete:
            return self._hessian_discrete(ev)
        return self._hessian_continuous(ev)

    def _hessian_continuous(self, ev: _Eval) -> np.ndarray:
        """Continuous time, one Lyapunov solve per free entry of ``K``.

        For ``Delta = e_i e_j^T`` the covariance derivative solves
        ``A_c dL_ij + dL_ij A_c^T = b_i w_j^T + w_j b_i^T`` (``w = L C^T``), and the cost
        derivative ``dP_ij`` enters ``dG`` only through ``b_k^T dP_ij w_l``, which the
        adjoint identity ``<X, W> = <S, Y>`` of the two Lyapunov operators turns into
        ``-c_j dL_kl v_i^T`` with ``V = R K C - B^T P``. Hence (rows ``kl``, columns
        ``ij``)::

            H = 2 (R (x) M + N + N^T),    N[kl, ij] = v_k dL_ij c_l^T,

        with every ``dL_ij`` kept in Schur coordinates (``T Y + Y T^T = Z^T(..)Z``,
        :func:`ftavc.lti._sylvester.trlyap`) and only ``V dL C^T`` formed: ``m p``
        triangular solves and ``O(n^2 (m + p))`` work each, no ``dP`` solves.
        """
        assert ev.pair is not None and ev.P is not None and ev.L is not None
        B, C, R = self.B, self.C, self.R
        K, P, L, M = ev.K, ev.P, ev.L, ev.M
        m, p = K.shape
        T, Z = ev.pair.T, ev.pair.Z
        Bh = Z.T @ B
        Wh = Z.T @ (L @ C.T)
        Ch = C @ Z
        Vh = (R @ K @ C - B.T @ P) @ Z
        N = _coupling_eigen(T, Bh, Wh, Ch, Vh) if self.hessian_method == "eigen" else None
        self.hessian_paths.append("schur" if N is None else "eigen")
        if N is None:
            entries = range(m * p) if self.idx is None else self.idx
            N = np.zeros((m * p, m * p))
            for idx in entries:
                i, j = divmod(int(idx), p)
                X = np.outer(Bh[:, i], Wh[:, j])
                Y = trlyap(T, X + X.T)
                N[:, int(idx)] = (Vh @ Y @ Ch.T).ravel()
        H = 2.0 * (np.kron(R, M) + N + N.T)
        if self.idx is not None:
            H = H[np.ix_(self.idx, self.idx)]
        return (H + H.T) / 2

    def _hessian_discrete(self, ev: _Eval) -> np.ndarray:
        """Discrete time: the same form as :meth:`_hessian_continuous`, one Stein solve
        per free entry of ``K``.

        Differentiating ``dJ/dK = 2 (R_e K M - B^T P A L C^T)`` along ``Delta = e_i e_j^T``
        (``R_e = R + B^T P B`` depends on ``K`` through ``P``) gives
        ``dG = B^T dP U + R_e Delta M + V dL C^T`` with ``U = B K M - A L C^T``
        (``= -A_c L C^T``) and ``V = R_e K C - B^T P A``, where ``dL_ij`` solves
        ``A_c dL A_c^T - dL + b_i u_j^T + u_j b_i^T = 0`` and ``dP_ij`` the dual Stein
        equation with right-hand side ``c_j v_i^T + v_i c_j^T``. The adjoint identity
        of the two Stein operators turns ``b_k^T dP_ij u_l`` into ``v_i dL_kl c_j^T``, so
        no ``dP`` is solved and (rows ``kl``, columns ``ij``)::

            H = 2 (R_e (x) M + N + N^T),    N[kl, ij] = v_k dL_ij c_l^T,

        with every ``dL_ij`` kept in complex Schur coordinates (rank-2 right-hand side,
        :func:`ftavc.lti._stein.stein_triangular`) and only ``V dL C^T`` formed. With
        ``hessian_method = "eigen"`` the ``m p`` solves become four products in the
        eigenvector basis of the Schur factor (:func:`_coupling_eigen`, Schur path as
        the fallback when that basis is ill-conditioned).
        """
        assert ev.pair is not None and ev.P is not None and ev.L is not None
        A, B, C = self.A, self.B, self.C
        K, P, L, M, Re = ev.K, ev.P, ev.L, ev.M, ev.Re
        assert Re is not None and M is not None
        m, p = K.shape
        T, Z = ev.pair.T, ev.pair.Z
        U = B @ K @ M - A @ (L @ C.T)
        V = Re @ K @ C - (B.T @ P) @ A
        Zh = Z.conj().T
        Bh, Uh = Zh @ B, Zh @ U
        Ch, Vh = C @ Z, V @ Z
        N = (_coupling_eigen(T, Bh, Uh, Ch, Vh, discrete=True)
             if self.hessian_method == "eigen" else None)
        self.hessian_paths.append("schur" if N is None else "eigen")
        if N is None:
            entries = range(m * p) if self.idx is None else self.idx
            N = np.zeros((m * p, m * p))
            ChH = Ch.conj().T
            for idx in entries:
                i, j = divmod(int(idx), p)
                X = np.outer(Bh[:, i], Uh[:, j].conj())
                Y = stein_triangular(T, X + X.conj().T)
                N[:, int(idx)] = (Vh @ Y @ ChH).real.ravel()
        H = 2.0 * (np.kron(Re, M) + N + N.T)
        if self.idx is not None:
            H = H[np.ix_(self.idx, self.idx)]
        return (H + H.T) / 2

    def residuals(self, ev: _Eval) -> dict[str, float]:
        Ac = self.closed(ev.K)
        CK = ev.K @ self.C
        Qk = self.Q + CK.T @ self.R @ CK
        out = {"P": lyap_residual(Ac, ev.P, Qk, self.discrete, transpose=True)}
        if ev.L is not None:
            out["L"] = lyap_residual(Ac, ev.L, self.X0, self.discrete)
        return out


#: largest eigenvector condition number (1-norm estimate) for the eigen-coordinate Hessian
EIG_COND_MAX = 1e6


def _coupling_eigen(T: np.ndarray, Bh: np.ndarray, Wh: np.ndarray, Ch: np.ndarray,
                    Vh: np.ndarray, discrete: bool = False) -> np.ndarray | None:
    """The coupling ``N[kl, ij] = v_k dL_ij c_l^T`` of the continuous Hessian in the
    eigenvector basis of the Schur factor; ``None`` when that basis is ill-conditioned.

    With ``T = S diag(lambda) S^{-1}`` the solution of ``T Y + Y T^T = b w^T + w b^T``
    is ``Y = S ((b' w'^T + w' b'^T) o D) S^T``, ``b' = S^{-1} b``, ``w' = S^{-1} w``,
    ``D_ab = 1 / (lambda_a + lambda_b)``, so every entry of ``N`` is a bilinear form
    in ``D``: ``N[kl, ij] = sum_ab v'_ka (b'_ia w'_jb + w'_ja b'_ib) D_ab c'_lb`` with
    ``v' = V S``, ``c' = C S``, i.e. four products with the ``n x n`` matrix ``D``
    instead of ``m p`` triangular Lyapunov solves (measured at 400 states, one BLAS
    thread: 0.06 s against 0.14 s; one ``eig`` of the quasi-triangular factor
    dominates). The rounding error grows with ``cond(S)``: above :data:`EIG_COND_MAX`
    (estimated by LAPACK ``zgecon``) the caller solves the Lyapunov equations instead.

    Discrete (``T`` the complex Schur factor, ``Bh = Z^H B``, ``Wh = Z^H U``,
    ``Ch = C Z``, ``Vh = V Z``): ``T Y T^H - Y + b w^H + w b^H = 0`` gives
    ``Y = S ((b' w'^H + w' b'^H) o D) S^H`` with ``D_ab = 1 / (1 - lambda_a conj(lambda_b))``,
    so the right-hand factors are conjugated.
    """
    lam, S = sla.eig(T, check_finite=False)
    if not np.all(np.isfinite(lam)) or not np.all(np.isfinite(S)):
        return None
    lu, piv = sla.lu_factor(S, check_finite=False)
    rcond, info = zgecon(lu, float(np.linalg.norm(S, 1)))
    if info != 0 or not rcond > 1.0 / EIG_COND_MAX:
        return None
    bq = sla.lu_solve((lu, piv), Bh, check_finite=False)  # n x m
    wq = sla.lu_solve((lu, piv), Wh, check_finite=False)  # n x p
    vq = Vh @ S  # m x n
    cq = Ch @ S  # p x n
    if discrete:  # Y = S (F' o D) S^H: the right-hand factors enter conjugated
        D = 1.0 / (1.0 - lam[:, None] * lam[None, :].conj())
        cq, wq_r, bq_r = cq.conj(), wq.conj(), bq.conj()
    else:
        D = 1.0 / (lam[:, None] + lam[None, :])
        wq_r, bq_r = wq, bq
    m, p = Bh.shape[1], Wh.shape[1]
    # term 1: (v'_k b'_i) D (c'_l w'_j); term 2: (v'_k w'_j) D (c'_l b'_i)
    F1 = (vq[:, None, :] * bq.T[None, :, :]).reshape(m * m, -1)
    G1 = (cq[:, None, :] * wq_r.T[None, :, :]).reshape(p * p, -1)
    F2 = (vq[:, None, :] * wq.T[None, :, :]).reshape(m * p, -1)
    G2 = (cq[:, None, :] * bq_r.T[None, :, :]).reshape(p * m, -1)
    t1 = ((F1 @ D) @ G1.T).real.reshape(m, m, p, p)  # [k, i, l, j]
    t2 = ((F2 @ D) @ G2.T).real.reshape(m, p, p, m)  # [k, j, l, i]
    N = t1.transpose(0, 2, 1, 3) + t2.transpose(0, 2, 3, 1)  # [k, l, i, j]
    N = N.reshape(m * p, m * p)
    return N if np.all(np.isfinite(N)) else None
