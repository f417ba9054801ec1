"""Beard-Jones detectability analysis (Ch. III "BJ Detection Filter Theory"): detection
orders, rank(C F), invariant zeros, structural zeros at the origin, mutual detectability
and the observability of the appended model (eq. 3-16)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import control
import numpy as np

from .._validation import check_statespace, is_discrete
from ..exceptions import DesignError, DetectabilityError
from ..lti import sample_time
from ._linalg import (
    GAP_BAND,
    balance_scaling,
    check_design_memory,
    classify,
    gap_rank,
    invariant_zeros,
    is_negligible,
    match_count,
)
from .bj_faults import _build_model, _Layout, _Model, _parse_faults
from .bj_records import DetectabilityReport


def _detection_order(As: np.ndarray, Cs: np.ndarray, f: np.ndarray, tol: float) -> int:
    """Smallest k with ``|C A^(k-1) f| > tol |C| |A^(k-1) f|``; 0 if there is none."""
    nC = np.linalg.norm(Cs, 2)
    v = np.array(f, float)
    for k in range(1, As.shape[0] + 1):
        nv = np.linalg.norm(v)
        if nv == 0.0:
            return 0
        v = v / nv
        # guard band x30 ([3e-14, 3e-11] for tol 1e-12): structural zeros (C b = 0 of
        # strictly proper output filters) are exact or ~eps; the smallest real one measured
        # is 1e-10 (C Gamma of the 5 kHz anti-aliased beam)
        if not is_negligible(np.linalg.norm(Cs @ v), nC, tol,
                             f"C A^{k - 1} f (detection order)", band=30.0):
            return k
        v = As @ v
    return 0


def _dc_gain(
    As: np.ndarray, Fs: np.ndarray, Cs: np.ndarray, discrete: bool
) -> tuple[np.ndarray, np.ndarray] | None:
    """``(G_F(origin), X)`` with ``X = (-A)^-1 F`` (``(I - A)^-1 F``), or None if singular."""
    n = As.shape[0]
    M = (np.eye(n) - As) if discrete else -As
    try:
        X = np.linalg.solve(M, Fs)
    except np.linalg.LinAlgError:
        return None
    if not np.all(np.isfinite(X)):
        return None
    res = np.linalg.norm(M @ X - Fs) / max(np.linalg.norm(M) * np.linalg.norm(X), 1e-300)
    if res > 1e-8:
        return None
    return Cs @ X, X


def _origin_zero_count(G0: np.ndarray, X: np.ndarray, Cs: np.ndarray) -> int:
    """``k - rank G_F(origin)``: zeros of (A, F, C) at ``s = 0`` (``z = 1``)."""
    k = G0.shape[1]
    scale = np.linalg.norm(Cs, 2) * np.linalg.norm(X, 2)
    if scale == 0:
        return 0
    sv = np.linalg.svd(G0, compute_uv=False)
    # strain-rate sensing: G_F(origin) = 0 structurally (sv ~1e-17 .. 1e-23 of scale)
    return int(k - gap_rank(sv, 1e-8, "the DC gain G_F(origin)", scale=scale))


def _default_marginal_tol(As: np.ndarray, discrete: bool) -> float:
    if discrete:
        return 1e-8
    # sqrt(eps) times the size of the balanced A (its 1-norm bounds the spectral radius)
    return float(np.sqrt(np.finfo(float).eps) * max(1.0, np.linalg.norm(As, 1)))


def _unobservable_modes(As: np.ndarray, Cs: np.ndarray, zeros: np.ndarray) -> np.ndarray:
    """Unobservable modes of ``(C, A)`` among the invariant zeros of ``(A, F, C)``
    (output-decoupling zeros), by a PBH test of each zero instead of a full staircase."""
    n = As.shape[0]
    unobs_l = []
    nAs = max(np.linalg.norm(As), np.finfo(float).tiny)
    Cn = Cs * (nAs / max(np.linalg.norm(Cs), np.finfo(float).tiny))
    rng = np.random.default_rng(0)
    probe = rng.standard_normal(n)
    for z in zeros:
        # quick exclusion: z far from the spectrum of A -> (A - zI) x = probe is modest
        try:
            xz = np.linalg.solve(As - z * np.eye(n), probe)
            if np.all(np.isfinite(xz)) and np.linalg.norm(xz) * nAs < 1e6 * np.linalg.norm(probe):
                continue
        except np.linalg.LinAlgError:
            pass
        smin = np.linalg.svd(np.vstack([As - z * np.eye(n), Cn]), compute_uv=False)[-1]
        if smin <= 1e-9 * nAs:
            unobs_l.append(z)
    return np.sort_complex(np.asarray(unobs_l, complex))


def _origin_zeros(As, Fs, Cs, zeros, discrete: bool, mtol: float, messages: list[str]):
    """Structural zeros at the origin (``s = 0`` / ``z = 1``) of the set and of each fault.

    Their number is ``k - rank G_F(origin)`` (gap-guarded rank of the DC gain, a structural
    fact for strain-rate sensing: ``G_F(0) = 0``), so none is lost to the rank decisions of
    the zero computation; their computed values are snapped to the origin.

    Returns ``(zeros, near, dc, n_origin, zeros_i)``.
    """
    k = Fs.shape[1]
    origin = 1.0 if discrete else 0.0
    dc = _dc_gain(As, Fs, Cs, discrete)
    n_origin = 0 if dc is None else _origin_zero_count(dc[0], dc[1], Cs)
    near = np.abs(zeros - origin) <= max(mtol, 1e-6 * max(1.0, float(np.max(np.abs(zeros)))
                                                    if zeros.size else 1.0))
    if near.sum() < n_origin:
        missing = n_origin - int(near.sum())
        zeros = np.sort_complex(np.concatenate([zeros, np.full(missing, origin, complex)]))
        messages.append(
            f"{missing} zero(s) at {'z = 1' if discrete else 's = 0'} added from the rank of "
            "the DC gain G_F (the pencil's rank test missed them)"
        )
        near = np.abs(zeros - origin) <= max(mtol, 1e-6)
    # the structural origin zeros are exact (G_F(origin) has the rank deficiency); snap
    # their computed values (errors ~1e-6 on 38-state models, BLAS-thread dependent) so
    # that the comparison with the single-fault zeros below cannot flip on rounding
    if n_origin:
        zeros = np.where(near, origin, zeros)
    # zeros of each single fault, for Beard's mutual detectability; when the set has only
    # origin zeros, those of the single faults follow from the DC gain alone
    if np.all(near):
        zeros_i = [np.zeros(0, complex) for _ in range(k)]
    else:
        zeros_i = [invariant_zeros(As, Fs[:, [i]], Cs) for i in range(k)]
    for i in range(k):
        n_o = 0 if dc is None else _origin_zero_count(dc[0][:, [i]], dc[1][:, [i]], Cs)
        near_i = np.abs(zeros_i[i] - origin) <= max(mtol, 1e-6)
        if n_o:
            zeros_i[i] = np.where(near_i, origin, zeros_i[i])
        have = int(np.sum(near_i))
        if have < n_o:
            zeros_i[i] = np.sort_complex(
                np.concatenate([zeros_i[i], np.full(n_o - have, origin, complex)])
            )
    return zeros, near, dc, n_origin, zeros_i


def _analyze_model(
    mdl: _Model, discrete: bool, dt: float | None, rank_tol: float, marginal_tol: float | None,
) -> tuple[DetectabilityReport, dict[str, Any]]:
    A, C, F = mdl.A, mdl.C, mdl.F
    n, p = A.shape[0], C.shape[0]
    k = F.shape[1]
    s = balance_scaling(A, F, C)
    As = (A * s[None, :]) / s[:, None]
    Cs = C * s[None, :]
    Fs = F / s[:, None]
    mtol = _default_marginal_tol(As, discrete) if marginal_tol is None else float(marginal_tol)
    order_tol = 1e-12
    orders = [_detection_order(As, Cs, Fs[:, i], order_tol) for i in range(k)]
    cf_ratio = [
        float(np.linalg.norm(Cs @ Fs[:, i]) / max(
            np.linalg.norm(Cs, 2) * np.linalg.norm(Fs[:, i]), np.finfo(float).tiny))
        for i in range(k)
    ]
    messages: list[str] = []
    names = [f.name for f in mdl.faults]
    # C F* with F* = A^(k_i - 1) f_i
    Fstar = np.zeros_like(Fs)
    for i, o in enumerate(orders):
        v = Fs[:, i].copy()
        for _ in range(max(o, 1) - 1):
            v = As @ v
        Fstar[:, i] = v
    CFs = Cs @ Fstar  # = C A^(k_i - 1) F in the model's units (similarity invariant)
    sv = np.linalg.svd(CFs, compute_uv=False) if k else np.zeros(0)
    try:
        rank = gap_rank(sv, rank_tol, "C F") if sv.size else 0
    except DesignError:
        # no clear gap: report the clearly nonzero singular values only (conservative);
        # the design refuses (rank < k) with the singular values in the message
        rank = int(np.sum(sv > rank_tol * GAP_BAND * sv[0]))
        messages.append(
            f"rank(C F) is not clear: normalised singular values "
            f"{', '.join(f'{v / sv[0]:.3g}' for v in sv)} have no gap around {rank_tol:g}; "
            f"counted as {rank} (the decision would depend on rounding)"
        )
    output_separable = rank == k and all(o > 0 for o in orders)
    for i, o in enumerate(orders):
        if o == 0:
            messages.append(f"fault {names[i]!r} is not detectable at all (C A^j f = 0 for all j)")
        elif o > 1:
            messages.append(
                f"fault {names[i]!r} has detection order {o} (C f = 0, "
                f"C A^{o - 1} f != 0)"
            )
    if k > p:
        messages.append(f"{k} faults but only {p} outputs: at most {p} can be separated")
    zeros = invariant_zeros(As, Fs, Cs)
    # unobservable modes of (C, A) are invariant zeros of (A, F, C) (output-decoupling
    # zeros): test each zero by PBH instead of a full staircase
    unobs = _unobservable_modes(As, Cs, zeros)
    # structural zeros at the origin (s = 0 / z = 1): k - rank G_F(origin). Strain-rate
    # sensing gives G_F(0) = 0, i.e. one zero per fault; make sure none is lost to the
    # rank decisions of the zero computation and that none is ever called stable.
    zeros, near, dc, n_origin, zeros_i = _origin_zeros(As, Fs, Cs, zeros, discrete, mtol,
                                                       messages)
    fixed_cls = classify(zeros, discrete, mtol)
    fixed_cls = ["marginal" if (nr and c == "stable") else c for nr, c in zip(near, fixed_cls)]
    union = np.concatenate(zeros_i) if zeros_i else np.zeros(0)
    extra = zeros.size - match_count(zeros, union, 1e-6)
    mutually = output_separable and extra <= 0
    if output_separable and extra > 0:
        messages.append(
            f"the set has {extra} invariant zero(s) that no single fault has: not mutually "
            "detectable in Beard's sense (those eigenvalues are fixed)"
        )
    n_marg = fixed_cls.count("marginal")
    n_unst = fixed_cls.count("unstable")
    if n_marg:
        where = "z = 1" if discrete else "s = 0"
        at_origin = int(np.sum(np.abs(zeros - (1.0 if discrete else 0.0)) <= mtol))
        messages.append(
            f"{n_marg} fixed eigenvalue(s) on the stability boundary"
            + (f" ({at_origin} at {where}: with strain-rate sensing a static load is "
               "invisible, so the filter is only marginally stable; use a DC block on the "
               "residual or strain sensing)" if at_origin else "")
        )
    if n_unst:
        messages.append(f"{n_unst} fixed eigenvalue(s) are unstable: no stable filter exists")
    if unobs.size:
        messages.append(f"(C, A) has {unobs.size} unobservable mode(s); they stay in the filter")
    stable_possible = mutually and n_marg == 0 and n_unst == 0
    rep = DetectabilityReport(
        discrete=discrete, dt=dt, n_states=n, n_outputs=p, fault_names=names,
        fault_kinds=[f.kind for f in mdl.faults], augmented=[f.augmented for f in mdl.faults],
        detection_orders=orders, rank_CF=rank, singular_values_CF=sv,
        output_separable=output_separable, invariant_zeros=zeros, zeros_per_fault=zeros_i,
        unobservable_modes=unobs, fixed_eigenvalues=zeros, fixed_classification=fixed_cls,
        mutually_detectable=mutually, stable_filter_possible=stable_possible,
        marginal_tol=mtol, messages=messages,
    )
    rep.n_origin_zeros = n_origin
    work = {
        "s": s, "As": As, "Cs": Cs, "Fs": Fs, "orders": orders, "cf_ratio": cf_ratio, "dc": dc,
    }
    return rep, work


def _check_appended(mdl: _Model, rep: DetectabilityReport, discrete: bool) -> None:
    """Clear error when the appended model of eq. 3-16 loses observability."""
    n = mdl.n_plant
    A = mdl.A[:n, :n]
    C = mdl.C[:, :n]
    for f in mdl.faults:
        if not f.augmented:
            continue
        a = float(f.alpha)
        M = a * np.eye(n) - A
        try:
            x = np.linalg.solve(M, f.b)
            ok = np.all(np.isfinite(x)) and np.linalg.cond(M) < 1e14
        except np.linalg.LinAlgError:
            ok = False
        if not ok:
            continue  # alpha is a plant eigenvalue: covered by the generic count below
        g = C @ x + f.d
        scale = np.linalg.norm(C, 2) * np.linalg.norm(x) + np.linalg.norm(f.d)
        if is_negligible(np.linalg.norm(g), scale, 1e-8, f"G_{f.name}(alpha)"):
            where = f"z = {a:g}" if discrete else f"s = {a:g}"
            raise DetectabilityError(
                f"appended system (eq. 3-16) is not observable: the fault state of "
                f"{f.name!r} (alpha = {a:g}) is invisible because the plant's transfer "
                f"column G_{f.name}({'z' if discrete else 's'}) vanishes at {where} "
                f"(|G| = {np.linalg.norm(g):.2e} vs {scale:.2e}). With strain-rate sensing a "
                "static actuator fault gives no steady output: choose "
                + ("a < 1" if discrete else "alpha < 0")
                + " or use strain sensing"
            )


def analyze_detectability(
    sys: control.StateSpace,
    faults: Any,
    *,
    disturbance: str = "known",
    alpha: Any = None,
    augment: Any = "auto",
    names: Sequence[str] | None = None,
    rank_tol: float = 1e-9,
    marginal_tol: float | None = None,
) -> DetectabilityReport:
    """Detectability of fault directions for a Beard-Jones filter.

    Parameters
    ----------
    sys : StateSpace
        Plant, continuous or discrete (``sys.dt``).
    faults : sequence or ndarray
        Fault specifications: actuator indices (0-based among the ``u`` inputs) or labels
        ``"u1"``; sensor faults ``"y2"``; disturbance labels ``"d"``; explicit state
        vectors (length ``n``, or an ``n x k`` matrix of columns); or mappings
        ``{"direction": f, "output": d, "name": "..."}``.
    disturbance : {"known", "fault", "ignore"}
        ``"fault"`` adds each disturbance input as one more (unmonitored) direction.
    alpha, augment, names
        As in :func:`design_beard_jones`.
    rank_tol : float
        Relative tolerance of the rank and detection-order decisions.
    marginal_tol : float, optional
        Eigenvalues with ``|Re s| <= tol`` (``||z| - 1| <= tol``) are called marginal.

    Returns
    -------
    DetectabilityReport
        Detection orders, ``rank(C F)``, invariant zeros of ``(A, F, C)``, unobservable
        modes of ``(C, A)``, the fixed eigenvalues with their classification and
        mutual detectability; ``str(report)`` prints a short report.
    """
    sys = check_statespace(sys)
    discrete = is_discrete(sys)
    check_design_memory(sys.nstates, "a Beard-Jones detectability analysis")
    lay = _Layout(sys, disturbance)
    flist = _parse_faults(sys, faults, lay, names)
    mdl = _build_model(sys, flist, lay, alpha, augment, discrete)
    rep, _ = _analyze_model(mdl, discrete, sample_time(sys), rank_tol, marginal_tol)
    try:
        _check_appended(mdl, rep, discrete)
    except DetectabilityError as exc:
        rep.messages.append(str(exc))
        rep.mutually_detectable = False
        rep.stable_filter_possible = False
    return rep
