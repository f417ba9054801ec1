"""Check (b): a common quadratic Lyapunov function (LMI, cvxpy), validated with numpy, and
the dual certificate that none exists."""

from __future__ import annotations

import time

import numpy as np

from . import systems as _systems
from ._coords import _coordinates, _lyap_margin, _rates, _solve
from .records import CheckRecord, mode_stability
from .systems import NOT_PROVEN, PROVEN, UNSTABLE, SwitchedSystem


def common_lyapunov(system: SwitchedSystem, *, solver: str | None = None,
                    include_jumps: bool = True, rel_margin: float = 1e-11,
                    max_states: int = 80, decay_max_states: int = 12,
                    dual_max_states: int = 12) -> CheckRecord:
    """(b) Common quadratic Lyapunov function: ``A_i' P + P A_i < 0`` for all i.

    Discrete: ``A_i' P A_i - P < 0``. With non-identity jump maps the condition
    ``J' P J <= P`` is added (``V`` must not increase at a switch). Solved as an LMI
    with cvxpy (Clarabel, else SCS) in a common real modal basis of the first loop,
    time-scaled (both leave feasibility unchanged): ``I <= P <= kappa I``,
    ``A_i' P + P A_i <= -eps I``, minimise ``kappa``. Any returned ``P`` is validated
    independently (numpy eigenvalues of ``P`` and of every Lyapunov matrix, in the
    original coordinates too); the solver's status alone is never trusted.

    For continuous loops of at most ``decay_max_states`` states the found P is then
    improved to (nearly) the largest common decay rate ``alpha`` (bisection on the GEVP
    ``A_i' P + P A_i <= -2 alpha P``), reported as ``common_decay_rate_per_s`` (the
    guaranteed decay of ``V`` under arbitrary switching).

    When the LMI is infeasible (no jumps, at most ``dual_max_states`` states) the
    theorem of alternatives is used to *prove* that no CQLF exists: matrices
    ``Z_i >= 0`` with ``sum_i (A_i Z_i + Z_i A_i') > 0`` (discrete:
    ``sum_i (A_i Z_i A_i' - Z_i) > 0``) contradict any ``P > 0`` (``<P, sum ...> > 0``).
    The certificate is projected onto the PSD cone and checked with numpy
    (``details["no_cqlf_certificate"]``). The switching verdict stays "not proven":
    no CQLF does not mean unstable.

    Validation threshold: every ``lambda_max(A_i'P + PA_i) / lambda_max(P)`` must be
    below ``-rel_margin`` (1e-11). By Weyl's inequality the round-off of forming and
    diagonalising ``A'P + PA`` shifts it by at most ~``n eps ||A||`` (~1e-14 here, with
    ``||A|| ~ 1`` after time scaling), so 1e-11 is a margin of ~1000x.

    Verdict: "proven" (validated CQLF: stable under arbitrary switching, jumps
    included), "unstable" (a loop itself is unstable), "not proven" (infeasible, or a P
    that fails validation), "not checked: ..." (cvxpy missing, dimensions differ).
    """
    name = "common_lyapunov"
    a = mode_stability(system)
    if a.verdict == UNSTABLE:
        return CheckRecord(name, UNSTABLE, "no CQLF: " + a.message,
                           {"unstable": a.details["unstable"]})
    dims = {m.n for m in system.modes}
    if len(dims) != 1:
        return CheckRecord(name, "not checked: loops have different state dimensions",
                           f"state dimensions {sorted(dims)}; a common P needs one state space",
                           {})
    n = dims.pop()
    if n > max_states:
        return CheckRecord(name, f"not checked: {n} states > max_states={max_states}",
                           "LMI too large for this setting", {"n": n})
    if not _systems.cvxpy_available():
        return CheckRecord(name, "not checked: cvxpy missing",
                           "install the optional dependency cvxpy for the LMI checks", {})
    import cvxpy as cp

    co = _coordinates(system, common=True)
    T = co.T[0]
    Tinv = np.linalg.inv(T)
    jumps = []
    if include_jumps:
        for (i, j) in system.allowed():
            J = system.jump(i, j)
            if not np.allclose(J, np.eye(n)):
                jumps.append(((i, j), Tinv @ J @ T))
    t0 = time.perf_counter()
    P = cp.Variable((n, n), symmetric=True)
    kappa = cp.Variable()
    # right-hand side -W with W > 0: the LMI is homogeneous in P, so any W gives the same
    # feasibility; W = the first loop's own decay in its modal basis (diag(-Re lambda_k),
    # for which P = I solves it) balances slow and fast modes (a plain -I left the
    # 40-state beam problem at the solver's precision, dual optimum ~ -3e-8)
    W = _rhs_weight(co.A[0], system.discrete)
    I = np.eye(n)
    cons = [P >> I, P << kappa * I]
    for At in co.A:
        M = At.T @ P @ At - P if system.discrete else At.T @ P + P @ At
        cons.append((M + M.T) / 2 << -W)
    for _, Jt in jumps:
        M = Jt.T @ P @ Jt - P
        cons.append((M + M.T) / 2 << 0)
    prob = cp.Problem(cp.Minimize(kappa), cons)
    status, used = _solve(prob, solver)
    t_solve = time.perf_counter() - t0
    det = {"n": n, "n_loops": len(system), "n_jump_constraints": len(jumps), "solver": used,
           "solver_status": status, "solve_time_s": t_solve}
    if P.value is None:
        return _infeasible(name, system, co, det, jumps, used, status, solver, dual_max_states)
    return _certify(name, system, co, (P.value + P.value.T) / 2, jumps, det, status, solver,
                    rel_margin, decay_max_states)


def _infeasible(name, system, co, det, jumps, used, status, solver, dual_max_states):
    """No P: try the dual certificate that no CQLF exists (no jumps, small loops only)."""
    n = co.A[0].shape[0]
    msg = f"no CQLF found (solver {used}: {status})"
    if not jumps and n <= dual_max_states:
        cert = _dual_certificate(co.A, system.discrete, solver)
        det["no_cqlf_certificate"] = cert is not None
        if cert is not None:
            det["certificate_min_eig"] = cert["min_eig"]
            T = co.T[0]
            zdata = {"Z": [T @ Z @ T.T for Z in cert["Z"]]}  # original coordinates
            msg = ("no CQLF exists: dual certificate Z_i >= 0 with sum of "
                   f"{'A Z A^T - Z' if system.discrete else 'A Z + Z A^T'} > 0 "
                   f"validated (min eigenvalue {cert['min_eig']:.3g})")
            return CheckRecord(name, NOT_PROVEN, msg, det, zdata)
    return CheckRecord(name, NOT_PROVEN, msg, det)


def _certify(name, system, co, Pt, jumps, det, status, solver, rel_margin, decay_max_states):
    """Validate the solver's P (and, for small continuous loops, the one with the largest
    common decay rate) with numpy; the verdict rests on this check, not on the solver."""
    n = Pt.shape[0]
    T = co.T[0]
    Tinv = np.linalg.inv(T)
    ok, val = _validate_common(system, co, Pt, jumps, rel_margin)
    det.update(val)
    if ok and n <= decay_max_states and not system.discrete:
        Pd, alpha = _max_common_decay(co, jumps, Pt, solver, system.discrete)
        if Pd is not None:
            Pt = Pd
            ok, val = _validate_common(system, co, Pt, jumps, rel_margin)
            det.update(val)
    if ok:
        rate = _rates(co.A, [Pt] * len(co.A), system.discrete)
        det["common_decay_rate_per_s"] = min(rate) * (1.0 / system.dt if system.discrete
                                                       else co.scale)
        Porig = Tinv.T @ Pt @ Tinv
        Porig = (Porig + Porig.T) / 2
        return CheckRecord(name, PROVEN,
                           f"CQLF found and validated (V decays >= "
                           f"{det['common_decay_rate_per_s']:.4g} 1/s under any switching; "
                           f"cond(P) {val['cond_P']:.3g})",
                           det, {"P": Porig, "P_scaled": Pt, "T": T})
    return CheckRecord(name, NOT_PROVEN,
                       f"solver returned P ({status}) but it fails validation: "
                       f"worst margin {val['worst_lyapunov_margin']:.3g}", det, {"P_scaled": Pt})


def _rhs_weight(A0: np.ndarray, discrete: bool) -> np.ndarray:
    """Positive diagonal weight from the first loop's symmetric part (modal basis)."""
    M = -(A0.T @ A0 - np.eye(A0.shape[0])) if discrete else -(A0 + A0.T) / 2
    d = np.diag(M).copy()
    top = float(np.max(d)) if d.size and np.max(d) > 0 else 1.0
    return np.diag(np.clip(d, 1e-3 * top, None) / top)


def _dual_certificate(mats, discrete: bool, solver: str | None):
    """Theorem-of-alternatives certificate that no common quadratic P exists."""
    import cvxpy as cp

    n = mats[0].shape[0]
    Z = [cp.Variable((n, n), symmetric=True) for _ in mats]
    t = cp.Variable()
    tot = 0
    for A, Zi in zip(mats, Z):
        tot = tot + (A @ Zi @ A.T - Zi if discrete else A @ Zi + Zi @ A.T)
    cons = [Zi >> 0 for Zi in Z] + [sum(cp.trace(Zi) for Zi in Z) == 1,
                                     (tot + tot.T) / 2 >> t * np.eye(n), t <= 1.0]
    status, _ = _solve(cp.Problem(cp.Maximize(t), cons), solver)
    if not status.startswith("optimal") or any(Zi.value is None for Zi in Z):
        return None
    # exact check: project each Z_i onto the PSD cone, recompute the sum
    S = np.zeros((n, n))
    Zs = []
    for A, Zi in zip(mats, Z):
        w, V = np.linalg.eigh((Zi.value + Zi.value.T) / 2)
        Zp = (V * np.clip(w, 0.0, None)) @ V.T
        Zs.append(Zp)
        S += A @ Zp @ A.T - Zp if discrete else A @ Zp + Zp @ A.T
    lam = float(np.min(np.linalg.eigvalsh((S + S.T) / 2)))
    ok = lam > 1e-12 * max(1.0, float(np.max(np.abs(S))))
    return {"min_eig": lam, "Z": Zs} if ok else None


def _max_common_decay(co, jumps, P0, solver, discrete, n_bisect: int = 10):
    """Bisection on the common decay rate of ``V = x'Px`` (continuous loops)."""
    import cvxpy as cp

    n = P0.shape[0]
    rates = _rates(co.A, [P0] * len(co.A), discrete)
    lo = min(rates) / 2  # V-rate of the feasible P0, as the GEVP's alpha
    hi = min(-float(np.max(np.linalg.eigvals(a).real)) for a in co.A)
    best = None
    for _ in range(n_bisect):
        mid = (lo + hi) / 2
        P = cp.Variable((n, n), symmetric=True)
        cons = [P >> np.eye(n)]
        for At in co.A:
            M = At.T @ P + P @ At + 2 * mid * P
            cons.append((M + M.T) / 2 << 0)
        for _, Jt in jumps:
            M = Jt.T @ P @ Jt - P
            cons.append((M + M.T) / 2 << 0)
        prob = cp.Problem(cp.Minimize(cp.trace(P)), cons)
        status, _ = _solve(prob, solver)
        Pv = None if P.value is None else (P.value + P.value.T) / 2
        r = None if Pv is None else _rates(co.A, [Pv] * len(co.A), discrete)
        if status.startswith("optimal") and r is not None and min(r) > 0:
            best, lo = (Pv, min(r) / 2), max(lo, min(min(r) / 2, mid))
            if min(r) / 2 < mid * 0.9:  # solver tolerance: do not chase it
                hi = mid
        else:
            hi = mid
        if hi - lo < 1e-3 * hi:
            break
    return (None, None) if best is None else best


def _validate_common(system, co, Pt, jumps, rel_margin):
    evP = np.linalg.eigvalsh(Pt)
    margins = [_lyap_margin(a, Pt, system.discrete) for a in co.A]
    jm = [float(np.max(np.linalg.eigvalsh(Jt.T @ Pt @ Jt - Pt)) / evP[-1]) for _, Jt in jumps]
    # original coordinates (independent of the transformation)
    Tinv = np.linalg.inv(co.T[0])
    Po = Tinv.T @ Pt @ Tinv
    Po = (Po + Po.T) / 2
    orig = [_lyap_margin(m.A, Po, system.discrete) for m in system.modes]
    # the verdict uses the well-conditioned coordinates (a congruence: signs of the
    # eigenvalues are those of the original problem, Sylvester); the original-coordinate
    # numbers are reported (they carry the round-off of badly scaled models)
    ok = evP[0] > 0 and max(margins) < -rel_margin and all(x <= 1e-9 for x in jm)
    return bool(ok), {"min_eig_P": float(evP[0]), "cond_P": float(evP[-1] / evP[0]),
                      "worst_lyapunov_margin": float(max(margins)),
                      "lyapunov_margins": margins,
                      "worst_margin_original_coordinates": float(max(orig)),
                      "worst_jump_margin": float(max(jm)) if jm else None}
