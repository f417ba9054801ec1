"""Portable algebraic Riccati solves: the ONE solver path for every CARE / DARE in ftavc.

Equations (scipy's convention, ``S`` the cross term):

* CARE ``A^T X + X A - (X B + S) R^-1 (B^T X + S^T) + Q = 0``
* DARE ``A^T X A - X - (A^T X B + S) (R + B^T X B)^-1 (B^T X A + S^T) + Q = 0``

Why a wrapper: a solver that "works here" fails on another CPU when the problem is badly
scaled. The 48-state 1 kHz anti-aliased beam (eq. 3-20 completion) has ``|B| ~ 2e12``,
``R ~ 4e24`` and ``|A| ~ 8e7`` in its raw coordinates; scipy's ordered QZ then stops with
"too far from generalized Schur form" on one machine and passes on another, and SLICOT
SB02OD reports a wrong invariant-subspace dimension. After the two exact preconditioning
steps below both solvers reach residuals ~1e-26 on the same problem.

Path (first attempt whose residual passes wins):

1. **Input normalisation** ``R = L L^T`` (Cholesky), ``B <- B L^-T``, ``S <- S L^-T``,
   ``R <- I``: the solution ``X`` is unchanged, physical input units no longer matter.
2. **State balancing** by an exact power-of-two diagonal similarity ``T`` of the system
   matrix ``[[A, B_n], [Q^(1/2), 0]]`` (:func:`ftavc.lti.balance`); ``X = T^-1 X_s T^-1``.
3. Attempts in order: SLICOT ``SB02OD`` (generalised Schur, slycot), SLICOT ``SB02MD``
   (Hamiltonian / symplectic Schur), ``scipy.linalg.solve_*_are``, then the same three on
   the unpreconditioned problem.
4. **Refinement**: one Newton step (a Lyapunov solve on the closed loop) when the residual
   is above 1e-13, kept only if it lowers the residual (``"+newton"`` in the method).
5. **Verification**: relative residual of the equation (in the balanced coordinates, which
   are exact) below ``tol`` and a stable closed loop ``A - B K``. Only when every attempt
   fails is a :class:`~ftavc.exceptions.DesignError` raised, naming ``equation`` and every
   attempt's failure.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..exceptions import DesignError, ModelError
from ._balance import balance

__all__ = ["RiccatiInfo", "care_residual", "dare_residual", "solve_care", "solve_dare"]

DEFAULT_TOL = 1e-8


@dataclass(frozen=True)
class RiccatiInfo:
    """What :func:`solve_care` / :func:`solve_dare` did.

    Attributes
    ----------
    equation : the caller's name for the equation (e.g. ``"eq. 3-20 LQR completion"``)
    method : ``"slycot.sb02od"``, ``"slycot.sb02md"`` or ``"scipy"``, plus ``"+scaled"`` when
        the preconditioned problem was solved
    residual : relative residual ``|Res(X)|_F / (sum of the terms' norms)`` (balanced coords)
    rcond : reciprocal condition estimate from SLICOT (``None`` for scipy)
    closed_loop_margin : distance of the closed-loop spectrum to the stability boundary
        (``-max Re`` continuous, ``1 - max |z|`` discrete); positive means stabilising
    failures : the attempts that failed before, with their reasons
    """

    equation: str
    method: str
    residual: float
    rcond: float | None
    closed_loop_margin: float
    failures: tuple[str, ...] = field(default_factory=tuple)

    def as_dict(self) -> dict[str, Any]:
        """Plain-dict form (JSON friendly)."""
        d = asdict(self)
        d["failures"] = list(self.failures)
        return d


def _check(A, B, Q, R, S, equation: str):
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    n = A.shape[0]
    if A.ndim != 2 or A.shape != (n, n):
        raise ModelError(f"{equation}: A must be square, got shape {A.shape}")
    if B.ndim != 2 or B.shape[0] != n:
        raise ModelError(f"{equation}: B must have {n} rows, got shape {B.shape}")
    m = B.shape[1]
    Q = np.asarray(Q, float)
    R = np.asarray(R, float).reshape(m, m) if np.size(R) == m * m else np.asarray(R, float)
    if Q.shape != (n, n) or R.shape != (m, m):
        raise ModelError(
            f"{equation}: Q must be {n}x{n} and R {m}x{m}, got {Q.shape} and {R.shape}"
        )
    S = np.zeros((n, m)) if S is None else np.asarray(S, float)
    if S.shape != (n, m):
        raise ModelError(f"{equation}: S must be {n}x{m}, got {S.shape}")
    for name, M in (("A", A), ("B", B), ("Q", Q), ("R", R), ("S", S)):
        if not np.all(np.isfinite(M)):
            raise ModelError(f"{equation}: {name} has a non-finite entry")
    return A, B, 0.5 * (Q + Q.T), 0.5 * (R + R.T), S


def care_residual(A, B, Q, R, S, X) -> float:
    """Relative residual of the CARE (see module docstring); 0 for an exact solution."""
    G = B.T @ X + S.T
    T3 = G.T @ np.linalg.solve(R, G)
    AX = A.T @ X
    res = AX + AX.T - T3 + Q
    den = 2 * np.linalg.norm(AX) + np.linalg.norm(T3) + np.linalg.norm(Q)
    return float(np.linalg.norm(res) / max(den, np.finfo(float).tiny))


def dare_residual(A, B, Q, R, S, X) -> float:
    """Relative residual of the DARE (see module docstring); 0 for an exact solution."""
    G = B.T @ X @ A + S.T
    T3 = G.T @ np.linalg.solve(R + B.T @ X @ B, G)
    AXA = A.T @ X @ A
    res = AXA - X - T3 + Q
    den = np.linalg.norm(AXA) + np.linalg.norm(X) + np.linalg.norm(T3) + np.linalg.norm(Q)
    return float(np.linalg.norm(res) / max(den, np.finfo(float).tiny))


def _gain(A, B, R, S, X, discrete: bool) -> np.ndarray:
    if discrete:
        return np.linalg.solve(R + B.T @ X @ B, B.T @ X @ A + S.T)
    return np.linalg.solve(R, B.T @ X + S.T)


def _margin(A, B, K, discrete: bool) -> float:
    ev = np.linalg.eigvals(A - B @ K)
    if ev.size == 0:
        return np.inf
    return float(1.0 - np.max(np.abs(ev))) if discrete else float(-np.max(ev.real))


def _attempt(method: str, A, B, Q, R, S, discrete: bool):
    """One raw solve; returns ``(X, rcond)`` or raises."""
    n, m = B.shape
    if method == "slycot.sb02od":
        import slycot

        out = slycot.sb02od(
            n, m, np.array(A, order="F"), np.array(B, order="F"), np.array(Q, order="F"),
            np.array(R, order="F"), "D" if discrete else "C", L=np.array(S, order="F"),
        )
        return np.asarray(out[0], float), float(out[1])
    if method == "slycot.sb02md":
        import slycot

        # fold the cross term: A_ = A - B R^-1 S^T, Q_ = Q - S R^-1 S^T, G = B R^-1 B^T
        RiS = np.linalg.solve(R, S.T)
        A_ = A - B @ RiS
        Q_ = Q - S @ RiS
        G = B @ np.linalg.solve(R, B.T)
        out = slycot.sb02md(
            n, np.array(A_, order="F"), np.array(0.5 * (G + G.T), order="F"),
            np.array(0.5 * (Q_ + Q_.T), order="F"), "D" if discrete else "C",
            # dico='D': with the default hinv='D' SLICOT orders the symplectic spectrum
            # opposite to `sort`, so sort='S' returns the ANTI-stabilising solution
            # (measured: residual 1e-13 but X off by 9x at n = 5); hinv='I' is correct
            hinv="I", sort="S",
        )
        return np.asarray(out[0], float), float(out[1])
    import scipy.linalg as sla

    solve = sla.solve_discrete_are if discrete else sla.solve_continuous_are
    return np.asarray(solve(A, B, Q, R, s=S), float), None


_METHODS = ("slycot.sb02od", "slycot.sb02md", "scipy")
_REFINE_BELOW = 1e-13


def _newton_refine(A, B, Q, R, S, X, rel, K, discrete: bool):
    """One Newton (Kleinman / Hewer) step ``X + dX``: ``A_c^T dX + dX A_c = -Res(X)``
    (``A_c^T dX A_c - dX = -Res(X)``) with ``A_c = A - B K``; kept only if the residual
    drops and the closed loop stays stable. Returns ``(X, rel, K, margin, refined)``."""
    from ._lyapunov import solve_lyapunov

    resid = dare_residual if discrete else care_residual
    G = (B.T @ X @ A + S.T) if discrete else (B.T @ X + S.T)
    if discrete:
        Res = A.T @ X @ A - X - G.T @ np.linalg.solve(R + B.T @ X @ B, G) + Q
    else:
        AX = A.T @ X
        Res = AX + AX.T - G.T @ np.linalg.solve(R, G) + Q
    Ac = A - B @ K
    try:
        dX = solve_lyapunov(Ac.T, 0.5 * (Res + Res.T), discrete, tol=1e-6,
                            equation="Newton step")
    except (DesignError, np.linalg.LinAlgError, ValueError):
        return X, rel, K, _margin(A, B, K, discrete), False
    X2 = X + 0.5 * (dX + dX.T)
    rel2 = resid(A, B, Q, R, S, X2)
    K2 = _gain(A, B, R, S, X2, discrete)
    marg2 = _margin(A, B, K2, discrete)
    if rel2 < rel and marg2 > 0:
        return X2, rel2, K2, marg2, True
    return X, rel, K, _margin(A, B, K, discrete), False


def _precondition(A, B, Q, R, S, equation: str):
    """Input normalisation + power-of-two state balancing (module docstring, steps 1-2)."""
    try:
        L = np.linalg.cholesky(R)
    except np.linalg.LinAlgError:
        raise DesignError(
            f"{equation}: R must be symmetric positive definite "
            f"(min eigenvalue {float(np.min(np.linalg.eigvalsh(R))):.3g})"
        ) from None
    Bn = np.linalg.solve(L, B.T).T
    Sn = np.linalg.solve(L, S.T).T
    # a square root of Q for the balancing only (its scale, not its exact factor, matters)
    w, V = np.linalg.eigh(Q)
    Qh = (V * np.sqrt(np.clip(w, 0.0, None))).T
    t = balance(A, Bn, Qh)
    As = A * t[None, :] / t[:, None]
    return t, As, Bn / t[:, None], Q * t[:, None] * t[None, :], Sn * t[:, None], B / t[:, None]


def _solve_are(A, B, Q, R, S, equation: str, discrete: bool, tol: float,
               methods: tuple[str, ...] = _METHODS):
    A, B, Q, R, S = _check(A, B, Q, R, S, equation)
    n, m = B.shape
    name = "DARE" if discrete else "CARE"
    if n == 0:
        return np.zeros((0, 0)), RiccatiInfo(equation, "trivial", 0.0, None, np.inf)
    resid = dare_residual if discrete else care_residual
    t, As, Bn, Qs, Sn, Bs = _precondition(A, B, Q, R, S, equation)
    Ss = S * t[:, None]
    Im = np.eye(m)
    failures: list[str] = []
    problems = (("+scaled", As, Bn, Qs, Im, Sn), ("", A, B, Q, R, S))
    for suffix, Aa, Ba, Qa, Ra, Sa in problems:
        for method in methods:
            label = method + suffix
            try:
                Xa, rcond = _attempt(method, Aa, Ba, Qa, Ra, Sa, discrete)
            except Exception as exc:  # noqa: BLE001 - every library failure is recorded
                failures.append(f"{label}: {' '.join(str(exc).split())[:160]}")
                continue
            if not np.all(np.isfinite(Xa)):
                failures.append(f"{label}: non-finite solution")
                continue
            Xa = 0.5 * (Xa + Xa.T)
            # Xs: the same X in the exact balanced coordinates of the original equation
            if suffix:
                Xs, X = Xa, Xa / t[:, None] / t[None, :]
            else:
                Xs, X = Xa * t[:, None] * t[None, :], Xa
            rel = resid(As, Bs, Qs, R, Ss, Xs)
            K = _gain(As, Bs, R, Ss, Xs, discrete)
            marg = _margin(As, Bs, K, discrete)
            if marg > 0 and rel > _REFINE_BELOW:
                Xs, rel, K, marg, refined = _newton_refine(As, Bs, Qs, R, Ss, Xs, rel, K,
                                                           discrete)
                if refined:
                    X = Xs / t[:, None] / t[None, :]
                    label += "+newton"
            if not (rel <= tol) or not (marg > 0):
                failures.append(
                    f"{label}: residual {rel:.2e} (tol {tol:.0e}), closed-loop margin {marg:.3g}"
                )
                continue
            return X, RiccatiInfo(equation, label, rel, rcond, marg, tuple(failures))
    raise DesignError(
        f"{equation}: no stabilising solution of the {name} was found "
        f"({n} states, {m} inputs); attempts: " + "; ".join(failures)
    )


def solve_care(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, S: np.ndarray | None = None,
    *, equation: str = "CARE", tol: float = DEFAULT_TOL, methods: tuple[str, ...] | None = None,
) -> tuple[np.ndarray, RiccatiInfo]:
    """Stabilising solution of ``A^T X + X A - (X B + S) R^-1 (B^T X + S^T) + Q = 0``.

    Parameters
    ----------
    A, B, Q, R, S : ndarray
        ``n x n``, ``n x m``, ``n x n`` (symmetric PSD), ``m x m`` (symmetric PD), ``n x m``
        (cross term, default 0).
    equation : str
        Name used in the error message and the info record (e.g. ``"eq. 3-20"``).
    tol : float
        Accepted relative residual (:func:`care_residual`, balanced coordinates).
    methods : tuple of str, optional
        Attempt order (a reordering of ``("slycot.sb02od", "slycot.sb02md", "scipy")``);
        e.g. SB02MD first for large well-scaled problems (3x faster than SB02OD's QZ
        at 200 states). Every attempt is verified the same way.

    Returns
    -------
    X : ndarray
        Symmetric stabilising solution (``A - B R^-1 (B^T X + S^T)`` Hurwitz).
    info : RiccatiInfo
        Method used, residual, SLICOT ``rcond``, closed-loop margin, failed attempts.

    Raises
    ------
    ModelError
        Malformed or non-finite matrices.
    DesignError
        ``R`` not positive definite, or every solver attempt failed (all reasons listed).
    """
    order = _METHODS if methods is None else tuple(methods)
    if not set(order) <= set(_METHODS) or not order:
        raise ModelError(f"methods must be taken from {_METHODS}, got {methods!r}")
    return _solve_are(A, B, Q, R, S, equation, False, tol, order)


def solve_dare(
    A: np.ndarray, B: np.ndarray, Q: np.ndarray, R: np.ndarray, S: np.ndarray | None = None,
    *, equation: str = "DARE", tol: float = DEFAULT_TOL,
) -> tuple[np.ndarray, RiccatiInfo]:
    """Stabilising solution of
    ``A^T X A - X - (A^T X B + S)(R + B^T X B)^-1 (B^T X A + S^T) + Q = 0``.

    Same parameters, return values and errors as :func:`solve_care`; the closed loop
    ``A - B K`` with ``K = (R + B^T X B)^-1 (B^T X A + S^T)`` is Schur stable.
    """
    return _solve_are(A, B, Q, R, S, equation, True, tol)
