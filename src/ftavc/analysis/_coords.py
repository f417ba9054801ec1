"""Shared numerics of the Lyapunov checks: well-conditioned coordinates, Lyapunov margins,
exact decay rates of quadratic functions, and the cvxpy solve with solver fallback."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..lti import balance
from .systems import SwitchedSystem


def _real_modal_basis(A: np.ndarray, max_cond: float = 1e8) -> np.ndarray:
    """Real modal basis of ``A`` (blocks ``[[s, w], [-w, s]]``); balancing as fallback."""
    n = A.shape[0]
    if n == 0:
        return np.eye(0)
    w, V = np.linalg.eig(A)
    cols = []
    for k in range(n):
        tol = 1e-12 * max(1.0, abs(w[k]))
        v = V[:, k] / np.linalg.norm(V[:, k])
        if w[k].imag > tol:
            # Re and Im scaled together: the block stays [[s, w], [-w, s]] (normal)
            cols += [math.sqrt(2) * v.real, math.sqrt(2) * v.imag]
        elif w[k].imag >= -tol:
            cols.append(v.real / np.linalg.norm(v.real))
    T = np.column_stack(cols) if len(cols) == n else None
    if T is None or not np.all(np.isfinite(T)) or np.linalg.cond(T) > max_cond:
        T = np.diag(balance(A))
    return T


@dataclass
class _Coords:
    """Well-conditioned coordinates ``x = T_i z`` and time scale for the LMIs."""

    A: list  # transformed (and time-scaled if continuous) matrices
    T: list
    scale: float  # continuous: A_tilde = T^-1 A T / scale


def _coordinates(system: SwitchedSystem, common: bool) -> _Coords:
    mats = [m.A for m in system.modes]
    if common:
        T0 = _real_modal_basis(mats[0])
        Ts = [T0] * len(mats)
    else:
        Ts = [_real_modal_basis(a) for a in mats]
    At = [np.linalg.solve(T, a @ T) for a, T in zip(mats, Ts)]
    scale = 1.0
    if not system.discrete:
        scale = max(max(float(np.max(np.abs(np.linalg.eigvals(a))) if a.size else 0.0)
                         for a in mats), 1e-300)
        At = [a / scale for a in At]
    return _Coords(At, Ts, scale)


def _lyap_margin(A: np.ndarray, P: np.ndarray, discrete: bool) -> float:
    """Largest eigenvalue of ``A'P + PA`` (``A'PA - P``) relative to ``lambda_max(P)``."""
    M = A.T @ P @ A - P if discrete else A.T @ P + P @ A
    return float(np.max(np.linalg.eigvalsh((M + M.T) / 2)) / np.max(np.linalg.eigvalsh(P)))


def _solve(prob, solver: str | None) -> tuple[str, str]:
    import cvxpy as cp

    order = [solver] if solver else ["CLARABEL", "SCS"]
    last = "no solver"
    for s in order:
        if s not in cp.installed_solvers():
            last = f"{s} not installed"
            continue
        try:
            prob.solve(solver=s)
            return str(prob.status), s
        except cp.error.SolverError as exc:  # try the next solver
            last = f"{s} failed: {exc}"
    return last, "none"


def _rates(mats, Ps, discrete: bool) -> list[float] | None:
    """Exact decay rate of each ``V_i = x' P_i x`` along loop i (generalised eigenvalues):
    continuous ``-lambda_max(A'P + PA, P)``; discrete ``-ln lambda_max(A'PA, P)``."""
    out = []
    for A, P in zip(mats, Ps):
        P = (P + P.T) / 2
        if np.linalg.eigvalsh(P)[0] <= 0:
            return None
        if discrete:
            M = A.T @ P @ A
            g = float(np.max(sla.eigh((M + M.T) / 2, P, eigvals_only=True)))
            out.append(-math.log(g) if g > 0 else math.inf)
        else:
            M = A.T @ P + P @ A
            out.append(-float(np.max(sla.eigh((M + M.T) / 2, P, eigvals_only=True))))
    return out
