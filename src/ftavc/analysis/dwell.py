"""Check (c): a guaranteed minimum dwell time (Hespanha-Morse / Liberzon, jump maps
included in ``mu``) from per-mode Lyapunov functions, optionally refined by an LMI."""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np
import scipy.linalg as sla

from ..lti import solve_lyapunov
from . import systems as _systems
from ._coords import _coordinates, _rates, _real_modal_basis, _solve
from .records import CheckRecord, mode_stability
from .systems import PROVEN, UNSTABLE, SwitchedSystem


def _per_mode_lyapunov(A: np.ndarray, frac: float, discrete: bool):
    """``P`` with ``V' <= -lam V`` (``V+ <= r V``) for a fraction of the best rate."""
    n = A.shape[0]
    ev = np.linalg.eigvals(A)
    if discrete:
        rho = max(float(np.max(np.abs(ev))), 1e-300)
        gamma = rho ** frac  # in (rho, 1): A / gamma is Schur
        P = solve_lyapunov((A / gamma).T, np.eye(n), True, equation="per-mode Stein")
        # A'PA = gamma^2 (P - I) <= gamma^2 P: V decays by exp(-lam) per sample
        return (P + P.T) / 2, -2.0 * frac * math.log(rho)
    absc = float(np.max(ev.real))
    lam = -2.0 * frac * absc  # V decay rate
    P = solve_lyapunov((A + lam / 2 * np.eye(n)).T, np.eye(n), False,
                       equation="per-mode Lyapunov")
    return (P + P.T) / 2, lam


def _mu(Ps, jumps_t, edges):
    worst, arg = 1.0, None
    for (i, j), Jt in zip(edges, jumps_t):
        # sup V_j(J x) / V_i(x) = lambda_max(J' P_j J, P_i)
        M = Jt.T @ Ps[j] @ Jt
        val = float(np.max(sla.eigh((M + M.T) / 2, Ps[i], eigvals_only=True)))
        if val > worst:
            worst, arg = val, (i, j)
    return worst, arg


def dwell_time_bound(system: SwitchedSystem, *, fractions: Sequence[float] | None = None,
                     common_P: np.ndarray | None = None, use_lmi: bool | None = None,
                     lmi_max_vars: int = 60) -> CheckRecord:
    """(c) Guaranteed minimum dwell time (Hespanha-Morse / Liberzon, jumps included).

    Per loop ``i`` a quadratic ``V_i = x' P_i x`` with ``V_i' <= -lambda_i V_i``
    (discrete: ``V_i(x+) <= e^{-lambda_i} V_i(x)`` per sample); at a switch ``i -> j``
    with jump map ``J``: ``V_j(J x) <= mu V_i(x)``, ``mu = max lambda_max(J' P_j J, P_i)``
    over the allowed transitions. Every switching signal whose dwell between switches
    is at least ``tau* = ln(mu) / lambda0`` (``lambda0 = min lambda_i``) is stable
    (``tau*`` in seconds; discrete: samples times ``dt``).

    ``P_i`` is chosen to make the bound small: a family of shifted Lyapunov equations
    ``(A_i + lam/2 I)' P + P (A_i + lam/2 I) = -I`` in a common real modal basis, over
    a grid of decay fractions ``lam / (2 alpha_i)``; the CQLF (if given) as a
    candidate; and, when cvxpy is available and ``use_lmi`` (default: only when the
    loops have at most ``lmi_max_vars`` Lyapunov unknowns in all, sum of n(n+1)/2), an
    LMI (bisection on ``mu`` for each of 5 decay rates: ``A_i' P_i + P_i A_i <= -lam
    P_i``, ``J' P_j J <= mu P_i``; about 60 solves). The smallest validated bound wins;
    the method is reported.
    """
    name = "dwell_time_bound"
    a = mode_stability(system)
    if a.verdict == UNSTABLE:
        return CheckRecord(name, UNSTABLE, "no dwell time stabilises: " + a.message,
                           {"tau_seconds": None})
    edges = system.allowed()
    dims = {m.n for m in system.modes}
    co = _coordinates(system, common=len(dims) == 1)
    jumps_t = [np.linalg.solve(co.T[j], system.jump(i, j) @ co.T[i]) for (i, j) in edges]
    fr = (list(fractions) if fractions is not None
          else list(np.r_[np.linspace(0.05, 0.95, 19), 0.98]))
    best = {"tau": math.inf}
    t0 = time.perf_counter()
    def consider(Ps, method, frac=None):
        nonlocal best
        rates = _rates(co.A, Ps, system.discrete)
        if rates is None or min(rates) <= 0:
            return
        lam0 = min(rates)
        mu, arg = _mu(Ps, jumps_t, edges) if edges else (1.0, None)
        tau = math.log(mu) / lam0 if mu > 1 + 1e-9 else 0.0  # equal P's: round-off
        if (tau, -lam0) < (best["tau"], -best.get("lambda0", 0.0)):
            best = {"tau": tau, "mu": mu, "lambda0": lam0, "fraction": frac, "arg": arg,
                    "method": method, "P": Ps}

    for f in fr:
        consider([_per_mode_lyapunov(At, f, system.discrete)[0] for At in co.A],
                 "shifted Lyapunov equations", f)
    # modal energy: P_i = T_i^-T T_i^-1 (identity in loop i's own real modal basis, where
    # A_i is block diagonal [[s, w], [-w, s]]: decays at the loop's full rate)
    modal = []
    for At in co.A:
        Ti = _real_modal_basis(At)
        Tinv = np.linalg.inv(Ti)
        modal.append(Tinv.T @ Tinv)
    consider(modal, "modal Lyapunov functions")
    if common_P is not None and len(dims) == 1:
        T = co.T[0]
        Pt = T.T @ common_P @ T
        consider([Pt] * len(system), "common Lyapunov function")
    lmi_note = None
    n_vars = sum(m.n * (m.n + 1) // 2 for m in system.modes)
    if use_lmi is None:
        use_lmi = _systems.cvxpy_available() and n_vars <= lmi_max_vars
    if use_lmi:
        if not _systems.cvxpy_available():
            lmi_note = "not checked: cvxpy missing"
        else:
            res = _dwell_lmi(system, co, jumps_t, edges, best)
            if res is not None and res["tau"] < best["tau"]:
                best = res
            lmi_note = "run"
    elapsed = time.perf_counter() - t0
    scale = co.scale
    tau = best["tau"]
    if system.discrete:
        samples = tau
        tau_s = samples * system.dt
        lam_si = best["lambda0"] / system.dt
    else:
        tau_s = tau / scale
        samples = None
        lam_si = best["lambda0"] * scale
    Pi = [np.linalg.solve(T.T, np.linalg.solve(T.T, P.T).T) for P, T in zip(best["P"], co.T)]
    arg = best["arg"]
    det = {"tau_seconds": tau_s, "tau_samples": samples, "mu": best["mu"],
           "lambda0_per_s": lam_si, "method": best["method"],
           "decay_fraction": best["fraction"],
           "worst_transition": None if arg is None else
           [system.modes[arg[0]].name, system.modes[arg[1]].name],
           "lmi": lmi_note, "time_s": elapsed}
    msg = (f"any switching with dwell >= {tau_s * 1e3:.4g} ms is stable "
           f"(mu = {best['mu']:.4g}, lambda0 = {lam_si:.4g} 1/s, {best['method']})")
    return CheckRecord(name, PROVEN, msg, det, {"P": Pi})


def _dwell_lmi(system, co, jumps_t, edges, best, n_rates: int = 5, n_bisect: int = 12):
    """LMI refinement: for a few decay rates, the smallest ``mu`` by bisection."""
    import cvxpy as cp

    n_loops = len(co.A)
    if system.discrete:
        rates = [float(np.max(np.abs(np.linalg.eigvals(a)))) for a in co.A]
        top = -2 * math.log(max(rates))  # V rate per sample
    else:
        top = 2 * min(-float(np.max(np.linalg.eigvals(a).real)) for a in co.A)
    out = None
    for f in np.linspace(0.2, 0.95, n_rates):
        lam = f * top
        lo, hi = 0.0, math.log(max(best["mu"], 1.0 + 1e-9)) * 1.05 + 1e-3
        found = None
        for _ in range(n_bisect):
            mid = (lo + hi) / 2
            Ps = _dwell_feasible(cp, system, co, jumps_t, edges, lam, math.exp(mid), n_loops)
            if Ps is not None:
                hi, found = mid, (Ps, math.exp(mid))
            else:
                lo = mid
            if hi - lo < 1e-3 * max(hi, 1e-3):
                break
        if found is None:
            continue
        Ps, _ = found
        # validate and recompute mu and the rates from the returned matrices
        okrates = _rates(co.A, Ps, system.discrete)
        if okrates is None or min(okrates) <= 0:
            continue
        lam0 = min(okrates)
        mu, arg = _mu(Ps, jumps_t, edges)
        tau = math.log(mu) / lam0 if mu > 1 else 0.0
        if out is None or tau < out["tau"]:
            out = {"tau": tau, "mu": mu, "lambda0": lam0, "fraction": float(f), "arg": arg,
                   "method": "LMI (validated)", "P": Ps}
    return out


def _dwell_feasible(cp, system, co, jumps_t, edges, lam, mu, n_loops):
    Pv = [cp.Variable((a.shape[0], a.shape[0]), symmetric=True) for a in co.A]
    cons = []
    for At, P in zip(co.A, Pv):
        I = np.eye(At.shape[0])
        cons.append(P >> I)
        if system.discrete:
            M = At.T @ P @ At - math.exp(-lam) * P
        else:
            M = At.T @ P + P @ At + lam * P
        cons.append((M + M.T) / 2 << 0)
    for (i, j), Jt in zip(edges, jumps_t):
        M = Jt.T @ Pv[j] @ Jt - mu * Pv[i]
        cons.append((M + M.T) / 2 << 0)
    prob = cp.Problem(cp.Minimize(sum(cp.trace(P) for P in Pv)), cons)
    status, _ = _solve(prob, None)
    if status not in ("optimal", "optimal_inaccurate") or any(P.value is None for P in Pv):
        return None
    Ps = [(P.value + P.value.T) / 2 for P in Pv]
    # accept only what the numbers confirm (small tolerance for the solver)
    for At, P in zip(co.A, Ps):
        M = At.T @ P @ At - math.exp(-lam) * P if system.discrete else At.T @ P + P @ At + lam * P
        if np.max(np.linalg.eigvalsh((M + M.T) / 2)) > 1e-7 * np.max(np.linalg.eigvalsh(P)):
            return None
    return Ps
