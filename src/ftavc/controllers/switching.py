"""Stability of switching between the library's controllers.

The dissertation notes that switching "slower than the overall system dynamics"
was observed (not proven) to be stable (Ch. II, Hybrid Automata). Two sufficient
tests on the closed-loop matrices ``A_i`` (one per fault mode, common state
``[x; x_K]``, the states kept across a switch):

* **Minimum dwell time** (Liberzon, *Switching in Systems and Control*, Thm. 3.2):
  with ``V_i = x^T P_i x``, ``dV_i/dt <= -2 lambda0 V_i`` and ``V_j <= mu V_i``, every
  switching signal with dwell time ``tau > ln(mu) / (2 lambda0)`` is exponentially
  stable. ``P_i`` solves ``(A_i + lambda0 I)^T P_i + P_i (A_i + lambda0 I) = -I``
  (discrete: ``(A_i/rho)^T P_i (A_i/rho) - P_i = -I``, ``V_i[k+1] <= rho^2 V_i[k]``, bound
  ``N > ln(mu) / (-2 ln rho)`` samples); ``lambda0`` (``rho``) is scanned for the
  smallest bound.
* **Common quadratic Lyapunov function** (arbitrary switching): candidates ``P`` are
  tried (each ``P_i``, their sum, and the open-loop energy-like solution); the
  result is ``"proven"`` if one satisfies ``A_i^T P + P A_i < 0`` for every ``i``, and
  honestly ``"not proven"`` otherwise (no SDP solver is used).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg as sla

from ._lyap import lyapunov

__all__ = ["dwell_time", "switching_stability"]


def _balance_common(As: list[np.ndarray]) -> list[np.ndarray]:
    _, (s, _) = sla.matrix_balance(sum(np.abs(A) for A in As), permute=False, separate=True)
    return [A * s[None, :] / s[:, None] for A in As]


def _mu(Ps: list[np.ndarray]) -> float:
    mu = 1.0
    for i, Pi in enumerate(Ps):
        for j, Pj in enumerate(Ps):
            if i != j:
                mu = max(mu, float(np.max(sla.eigh(Pj, Pi, eigvals_only=True))))
    return mu


def dwell_time(As: list[np.ndarray], discrete: bool, n_grid: int = 19) -> dict[str, Any]:
    """Smallest Liberzon dwell-time bound over a grid of decay rates (see module doc)."""
    As = _balance_common([np.asarray(A, float) for A in As])
    eig = [np.linalg.eigvals(A) for A in As]
    if discrete:
        rmax = max(float(np.max(np.abs(e))) for e in eig)
        if rmax >= 1:
            return {"stable_modes": False, "dwell": np.inf}
        best = {"dwell": np.inf}
        for frac in np.linspace(0.05, 0.95, n_grid):
            rho = rmax + frac * (1 - rmax)
            Ps = [lyapunov(A / rho, np.eye(A.shape[0]), True, transpose=True) for A in As]
            mu = _mu(Ps)
            N = np.log(mu) / (-2 * np.log(rho))
            if N < best["dwell"]:
                best = {"dwell": float(N), "rho": float(rho), "mu": float(mu)}
        best["stable_modes"] = True
        best["unit"] = "samples"
        return best
    amin = min(-float(np.max(e.real)) for e in eig)
    if amin <= 0:
        return {"stable_modes": False, "dwell": np.inf}
    best = {"dwell": np.inf}
    for frac in np.linspace(0.05, 0.95, n_grid):
        lam = frac * amin
        n = As[0].shape[0]
        Ps = [lyapunov(A + lam * np.eye(n), np.eye(n), False, transpose=True) for A in As]
        mu = _mu(Ps)
        tau = np.log(mu) / (2 * lam)
        if tau < best["dwell"]:
            best = {"dwell": float(tau), "lambda0": float(lam), "mu": float(mu)}
    best["stable_modes"] = True
    best["unit"] = "s"
    return best


def _cqlf(As: list[np.ndarray], discrete: bool, extra: list[np.ndarray]) -> dict[str, Any]:
    As = [np.asarray(A, float) for A in As]
    n = As[0].shape[0]
    I = np.eye(n)
    cands: list[tuple[str, np.ndarray]] = []
    Ps = [lyapunov(A, I, discrete, transpose=True) for A in As]
    cands += [(f"P_{k}", P) for k, P in enumerate(Ps)]
    cands.append(("sum of P_i", sum(P / np.trace(P) for P in Ps)))
    cands += [(f"extra_{k}", P) for k, P in enumerate(extra)]
    best_margin, best_name = -np.inf, None
    for name, P in cands:
        P = (P + P.T) / 2
        if np.linalg.eigvalsh(P)[0] <= 0:
            continue
        worst = -np.inf
        for A in As:
            M = A.T @ P @ A - P if discrete else A.T @ P + P @ A
            worst = max(worst, float(np.linalg.eigvalsh((M + M.T) / 2)[-1] / np.linalg.norm(P)))
        if -worst > best_margin:
            best_margin, best_name = -worst, name
    proven = best_margin > 1e-12
    return {"status": "proven" if proven else "not proven", "candidate": best_name,
            "margin": float(best_margin), "candidates_tried": len(cands)}


def switching_stability(lib, plant=None) -> dict[str, Any]:
    """Dwell-time bound and CQLF test for a :class:`ControllerLibrary`.

    Returns ``{"dwell_time": {...}, "cqlf": {...}, "modes": [...], "discrete": bool}``;
    ``dwell_time["dwell"]`` is in seconds (continuous) or samples (discrete, also given
    in seconds as ``dwell_s``). Controllers of different orders cannot share a state
    and are reported as such.
    """
    from .library import closed_loop

    base = lib.plant if plant is None else lib._prepare_evaluation(plant)
    mats, orders = [], set()
    for mode in lib.modes:
        cl = closed_loop(base, lib[mode])
        mats.append(np.asarray(cl.A, float))
        orders.add(cl.nstates)
    out: dict[str, Any] = {"modes": [m.name for m in lib.modes], "discrete": lib.dt is not None}
    if len(orders) != 1:
        out["status"] = "not applicable: controllers of different orders"
        return out
    disc = lib.dt is not None
    dw = dwell_time(mats, disc)
    if disc and np.isfinite(dw["dwell"]):
        dw["dwell_s"] = float(dw["dwell"] * float(lib.dt))
    out["dwell_time"] = dw
    _, (sc, _) = sla.matrix_balance(sum(np.abs(A) for A in mats), permute=False,
                                    separate=True)
    Ab = [A * sc[None, :] / sc[:, None] for A in mats]
    A0 = np.asarray(base.A, float)
    extra = []
    if A0.shape == Ab[0].shape:  # static controllers: the open loop's Lyapunov matrix
        A0b = A0 * sc[None, :] / sc[:, None]
        e0 = np.linalg.eigvals(A0b)
        if (np.max(np.abs(e0)) < 1) if disc else (np.max(e0.real) < 0):
            extra.append(lyapunov(A0b, np.eye(A0.shape[0]), disc, transpose=True))
    out["cqlf"] = _cqlf(Ab, disc, extra)
    return out
