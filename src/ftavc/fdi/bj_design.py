"""Beard-Jones filter design (eq. 3-17..3-20 continuous, 4-10..4-13 discrete)."""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import scipy.linalg as sla

from .._validation import as_matrix, check_statespace, is_discrete
from ..exceptions import DesignError, DetectabilityError, ModelError
from ..lti import RiccatiInfo, sample_time, solve_care, solve_dare
from . import bj_order
from ._linalg import (
    balance_scaling,
    check_design_memory,
    classify,
    gap_rank,
    match_count,
    observable_split,
    riccati_newton,
    stability_margin,
)
from .bj_analysis import _analyze_model, _check_appended
from .bj_assembly import _assemble, _record
from .bj_faults import _build_model, _Layout, _parse_faults
from .bj_records import _DEFAULT_SPREAD, DEFAULT_DETECTION_HZ, BeardJonesFilter, _fmt_c


def _delta(
    eigenvalues: Any, orders: list[int], discrete: bool, dt: float | None, detection_hz: float,
    names: list[str],
) -> np.ndarray:
    total = int(sum(orders))
    if eigenvalues is None:
        w = -2 * np.pi * detection_hz * (1.0 + _DEFAULT_SPREAD * np.arange(total))
        return np.exp(w * dt) if discrete else w
    ev = np.atleast_1d(np.asarray(eigenvalues))
    if ev.ndim != 1:
        raise ModelError(f"eigenvalues must be a 1-D sequence, got shape {ev.shape}")
    if ev.size != total:
        extra = "" if total == len(orders) else f" (sum of detection orders {orders})"
        raise ModelError(
            f"eigenvalues (Delta) must have {total} entries{extra}, one per fault "
            f"{names}, got {ev.size}"
        )
    if np.iscomplexobj(ev):
        if np.any(np.abs(ev.imag) > 0):
            raise ModelError(f"eigenvalues (Delta) must be real, got {ev}")
        ev = ev.real
    ev = np.asarray(ev, float)
    if not np.all(np.isfinite(ev)):
        raise ModelError(f"eigenvalues (Delta) must be finite, got {ev}")
    bad = np.abs(ev) >= 1.0 if discrete else ev >= 0.0
    if np.any(bad):
        need = "inside the unit circle (|z| < 1)" if discrete else "negative (Re < 0)"
        raise ModelError(
            f"eigenvalues (Delta) must be stable, {need}; got {ev[bad]} "
            f"for fault(s) {[names[i] for i in np.flatnonzero(bad) if i < len(names)]}"
        )
    scale = max(1.0 if discrete else 0.0, float(np.max(np.abs(ev))))
    for i in range(ev.size):
        for j in range(i):
            if abs(ev[i] - ev[j]) <= 1e-9 * scale:
                raise ModelError(
                    f"eigenvalues (Delta) must be distinct; entries {j} and {i} are both "
                    f"{ev[i]:g}"
                )
    return ev


def _lqr_dual(
    Ao: np.ndarray, Co: np.ndarray, Qo: np.ndarray, Ro: np.ndarray, discrete: bool
) -> tuple[np.ndarray, RiccatiInfo, np.ndarray]:
    """LQR on the dual ``(Ao^T, Co^T)`` (eq. 3-20 / 4-13, N = 0).

    Returns ``(Eo, info, eig(Ao - Eo Co))``. When ``Ao`` is stable (the usual case: a
    damped structure) the Newton iteration from ``E = 0`` (:func:`ftavc.fdi._linalg.
    riccati_newton`, 2-3 Lyapunov solves) is used; otherwise, or if it does not converge,
    the portable path :func:`ftavc.lti.solve_care` / :func:`ftavc.lti.solve_dare` (SLICOT
    first, scipy fallback, input normalisation and balancing, residual checked).
    """
    At, Bt = Ao.T, Co.T
    what = "eq. 4-13 LQR completion (DARE)" if discrete else "eq. 3-20 LQR completion (CARE)"
    newton = riccati_newton(At, Bt, Qo, Ro, discrete, equation=what)
    if newton is not None:
        P, rinfo, ev = newton
    else:
        solve = solve_dare if discrete else solve_care
        P, rinfo = solve(At, Bt, Qo, Ro, equation=what)
        ev = None
    if discrete:
        K = np.linalg.solve(Ro + Bt.T @ P @ Bt, Bt.T @ P @ At)
    else:
        K = np.linalg.solve(Ro, Bt.T @ P)
    if ev is None:
        ev = np.linalg.eigvals(Ao - K.T @ Co)
    return K.T, rinfo, ev


def design_beard_jones(
    sys: control.StateSpace,
    faults: Any,
    eigenvalues: Sequence[float] | np.ndarray | None = None,
    *,
    disturbance: str = "known",
    alpha: Any = None,
    augment: Any = "auto",
    Q: Any = None,
    R: Any = None,
    q: float = 1.0,
    r: float = 1.0,
    detection_hz: float = DEFAULT_DETECTION_HZ,
    names: Sequence[str] | None = None,
    higher_order: bool = False,
    allow_unstable_fixed: bool = False,
    rank_tol: float = 1e-9,
    marginal_tol: float | None = None,
) -> BeardJonesFilter:
    """Design a Beard-Jones detection filter (eq. 3-17..3-20, continuous; 4-10..4-13, discrete).

    Parameters
    ----------
    sys : StateSpace
        Plant model, continuous (``dt = 0``) or discrete (exact ZOH, ``dt > 0``). Inputs
        labelled ``d..`` (disturbance), ``u..`` (actuators), ``n..`` (noise, never known to
        the filter); unlabelled models are taken as all-actuator.
    faults : sequence
        Fault directions: actuator index (0-based among the actuators; ``f_i = b_i``, the
        column of the discrete ``Gamma`` for a discrete model) or label ``"u1"``; sensor
        fault ``"y2"`` (appended state, eq. 3-16 with ``b = 0``, ``d = e_2``); disturbance
        label; explicit vectors of length ``n`` (or an ``n x k`` matrix, e.g. columns of
        ``Delta A x``); mappings ``{"direction": f, "output": d, "name": ..}``.
    eigenvalues : sequence of float, optional
        Detection-space eigenvalues ``Delta`` (real, distinct, stable), one per fault (one
        per unit of detection order with ``higher_order``). Default: continuous
        ``-2 pi detection_hz (1 + 0.25 i)`` rad/s, discrete ``exp`` of that times ``dt``.
    disturbance : {"known", "fault", "ignore"}
        ``"known"`` (the dissertation's set-up): the disturbance is a filter input.
        ``"fault"``: it is one more direction whose component is not monitored.
        ``"ignore"``: not a filter input (unmodelled excitation).
    alpha : float, sequence or mapping, optional
        Pole of the appended fault state ``mu`` (eq. 3-15): rad/s in continuous time
        (default 0: a step fault is a legal trajectory and ``mu_hat`` tends to it), ``z``
        in discrete time (default 1).
    augment : {"auto", True, False}
        Append fault states for actuators with ``D[:, i] != 0`` (``"auto"``), for every
        fault (True) or never (False; then ``d_i`` is ignored).
    Q, R : array_like, optional
        LQR weights of eq. 3-20 / 4-13 (``N = 0``): ``Q`` (n x n) in the design model's
        state coordinates (a process-noise covariance on the filter error), ``R`` (p x p)
        in sensor space. Default: ``q I`` in the balanced coordinates of the design and
        ``r I``.
    q, r : float
        Scalars of the default weights.
    detection_hz : float
        Bandwidth of the default ``Delta``.
    names : sequence of str, optional
        Fault names (default ``u1``, ``y2``, ``v1``...).
    higher_order : bool
        Allow detection order > 1 (``C f = 0``): the detection space becomes
        ``span{f, A f, .., A^(k-1) f}`` with ``k`` eigenvalues in ``Delta``. Default: raise.
    allow_unstable_fixed : bool
        Design even when a fixed eigenvalue is unstable (default: raise).
    rank_tol, marginal_tol : float
        See :func:`analyze_detectability`.

    Returns
    -------
    BeardJonesFilter

    Raises
    ------
    ModelError
        Bad model, fault index out of range, wrong ``Delta``.
    DetectabilityError
        ``rank(C F)`` deficient (with the detection orders found), appended system not
        observable, unstable fixed eigenvalues.
    DesignError
        The LQR completion did not stabilise the movable eigenvalues.

    Examples
    --------
    >>> from ftavc.models import preset
    >>> bj = design_beard_jones(preset("m1", n_modes=3).statespace(), [0, 1])
    >>> bj.monitor.output_labels, bj.fault_names
    (['f1', 'f2'], ['u1', 'u2'])
    """
    t0 = time.perf_counter()
    sys = check_statespace(sys)
    discrete = is_discrete(sys)
    dt = sample_time(sys)
    if detection_hz <= 0 or not np.isfinite(detection_hz):
        raise ModelError(f"detection_hz must be positive, got {detection_hz}")
    if q <= 0 or r <= 0:
        raise ModelError(f"q and r must be positive, got q={q}, r={r}")
    check_design_memory(sys.nstates, "a Beard-Jones design")
    lay = _Layout(sys, disturbance)
    flist = _parse_faults(sys, faults, lay, names)
    mdl = _build_model(sys, flist, lay, alpha, augment, discrete)  # eq. 3-14..3-16
    rep, work = _analyze_model(mdl, discrete, dt, rank_tol, marginal_tol)
    job = _Job(sys=sys, discrete=discrete, dt=dt, lay=lay, flist=flist, mdl=mdl, rep=rep,
               work=work)
    _check_conditions(job, higher_order, allow_unstable_fixed)          # step 1
    default_ev, order_choice = eigenvalues is None, None
    if max(rep.detection_orders) > 1:  # work in the staircase basis of (A, C) (bj_order)
        bj_order.staircase_basis(work, rep.detection_orders)
    if default_ev and max(rep.detection_orders) > 1:  # order > 1: conditioned default (bj_order)
        eigenvalues, order_choice = bj_order.default_eigenvalues(
            work["As"], work["Fs"], rep.detection_orders, discrete, dt, detection_hz)
    job.delta = _delta(eigenvalues, rep.detection_orders, discrete, dt, detection_hz,
                       rep.fault_names)
    _check_delta_alpha(job)
    _invariant_zero_gain(job)                                           # step 2: eq. 3-17
    _split_detection_space(job)                                         # step 3
    _deflate_weak_modes(job)
    _weights(job, Q, R, q, r)                                           # step 4: eq. 3-20
    _lqr_completion(job)                                                # eq. 3-18..3-20
    _verify(job)                                                        # step 5
    bj = _assemble(job)                                                 # step 6
    _record(job, bj, default_ev, time.perf_counter() - t0)
    if max(rep.detection_orders) > 1:  # full detection space verified, accuracy (bj_order)
        bj_order.finish(job, bj, order_choice)
    return bj


@dataclass
class _Job:
    """Working record of one :func:`design_beard_jones` run; each step fills its part.

    Balanced coordinates (``x = diag(s) x_s``) throughout, as in the analysis; with a
    detection order > 1 the staircase basis of :func:`ftavc.fdi.bj_order.staircase_basis`
    (``x = T x_w``, ``work["T"]``).
    """

    sys: control.StateSpace
    discrete: bool
    dt: float | None
    lay: _Layout
    flist: list
    mdl: Any
    rep: Any
    work: dict[str, Any]
    delta: np.ndarray = field(default_factory=lambda: np.zeros(0))
    # step 2 (eq. 3-17): detection space W (balanced), Delta block M, gains
    Wt: np.ndarray | None = None
    M: np.ndarray | None = None
    steady: np.ndarray | None = None
    CFp: np.ndarray | None = None
    sv: np.ndarray | None = None
    U2: np.ndarray | None = None
    L_s: np.ndarray | None = None
    Af: np.ndarray | None = None
    # step 3: the split of (A_f, C_f)
    Qz: np.ndarray | None = None
    Wo: np.ndarray | None = None
    Wu: np.ndarray | None = None
    C2r: np.ndarray | None = None
    n_obs: int = 0
    expected_obs: int = 0
    stair_tol: float = 0.0
    n_weak: int = 0
    nz0: int = 0
    fixed_actual: np.ndarray | None = None
    # step 4: weights, completion
    Qs: np.ndarray | None = None
    Q_model: np.ndarray | None = None
    R_model: np.ndarray | None = None
    E_s: np.ndarray | None = None
    movable: np.ndarray | None = None
    riccati_res: float = 0.0
    riccati_info: dict[str, Any] | None = None
    Lp_s: np.ndarray | None = None
    inv_pre: float = 0.0
    # step 5: verification
    checks: dict[str, Any] = field(default_factory=dict)
    fixed_cls: list[str] = field(default_factory=list)

    @property
    def n(self) -> int:
        return int(self.mdl.A.shape[0])

    @property
    def p(self) -> int:
        return int(self.mdl.C.shape[0])

    @property
    def k(self) -> int:
        return len(self.flist)


def _check_conditions(job: _Job, higher_order: bool, allow_unstable_fixed: bool) -> None:
    """Step 1: solvability conditions (detection orders, rank(C F), eq. 3-16 observability,
    fixed eigenvalues), each refused with the reason."""
    rep, work, mdl, flist = job.rep, job.work, job.mdl, job.flist
    names_all, orders, k, p = rep.fault_names, rep.detection_orders, job.k, job.p
    for i, o in enumerate(orders):
        if o == 0:
            raise DetectabilityError(
                f"fault {names_all[i]!r} cannot be detected: C A^j f = 0 for every j "
                "(the direction is unobservable)"
            )
    if k > p:
        raise DetectabilityError(
            f"rank(C F) <= {p} < {k}: {k} faults cannot be separated with {p} outputs"
        )
    high = [i for i, o in enumerate(orders) if o > 1]
    if high and not higher_order:
        det = "; ".join(
            f"fault {names_all[i]!r} has detection order {orders[i]} "
            f"(C f = 0: |C f| / (|C| |f|) = {work['cf_ratio'][i]:.1e}; "
            f"C A^{orders[i] - 1} f != 0)" for i in high
        )
        raise DetectabilityError(
            f"rank(C F) = {k - len(high)} < {k}: {det}; pass higher_order=True to use the "
            "detection space span{f, A f, ..}, or design on a model without the output "
            "filters (or in discrete time)"
        )
    if rep.rank_CF < k:
        raise DetectabilityError(
            f"rank(C F) = {rep.rank_CF} < {k}: faults {names_all} are not output separable "
            f"(singular values of C F: {', '.join(f'{v:.3g}' for v in rep.singular_values_CF)})"
        )
    _check_appended(mdl, rep, job.discrete)
    if any(f.augmented for f in flist):
        plant_unobs = observable_split(
            *(_bal(mdl.A[: mdl.n_plant, : mdl.n_plant], mdl.C[:, : mdl.n_plant]))
        )[0]
        n_unobs_plant = mdl.n_plant - plant_unobs
        if rep.unobservable_modes.size > n_unobs_plant:
            raise DetectabilityError(
                f"appended system (eq. 3-16) is not observable: it has "
                f"{rep.unobservable_modes.size} unobservable mode(s) against {n_unobs_plant} "
                f"for the plant ({', '.join(_fmt_c(z) for z in rep.unobservable_modes)}); "
                "change alpha"
            )
    n_unst = rep.fixed_classification.count("unstable")
    if n_unst and not allow_unstable_fixed:
        bad = [
            z for z, c in zip(rep.fixed_eigenvalues, rep.fixed_classification) if c == "unstable"
        ]
        raise DetectabilityError(
            f"{n_unst} fixed eigenvalue(s) of A - L'C are unstable "
            f"({', '.join(_fmt_c(z) for z in bad)}): invariant zeros of (A, F, C) that no gain "
            "can move; pass allow_unstable_fixed=True to design anyway"
        )


def _check_delta_alpha(job: _Job) -> None:
    """Delta of an appended fault state must differ from its pole alpha (eq. 3-15)."""
    orders = job.rep.detection_orders
    for f_i, f in enumerate(job.flist):
        if f.augmented:
            j = int(sum(orders[:f_i]))
            if abs(job.delta[j] - f.alpha) <= 1e-9 * max(1.0, abs(job.delta[j])):
                raise ModelError(
                    f"Delta for appended fault {f.name!r} must differ from alpha = {f.alpha:g}"
                )


def _detection_block(As: np.ndarray, f: np.ndarray, d_i: np.ndarray, o: int,
                     discrete: bool):
    """Detection space ``span{f, A f, .., A^(o-1) f}`` of one fault, the companion block of
    its eigenvalues ``d_i``, the target ``A w_o + sum a_j w_j`` and the steady gain."""
    sigma = 1.0 if o == 1 else max(np.linalg.norm(As @ f) / np.linalg.norm(f), 1e-300)
    w = [f]
    for _ in range(o - 1):
        w.append(As @ w[-1] / sigma)
    a_t = np.poly(d_i / sigma)[1:][::-1]  # a_t[j]: coefficient of t^j, monic t^o
    tgt = As @ w[-1] + sigma * sum(a_t[j] * w[j] for j in range(o))
    blk = np.zeros((o, o))
    for j in range(o - 1):
        blk[j + 1, j] = sigma
    blk[:, o - 1] = -sigma * a_t
    e0 = np.zeros(o)
    e0[0] = 1.0
    g = np.linalg.solve(np.eye(o) - blk, e0) if discrete else -np.linalg.solve(blk, e0)
    return w, blk, tgt, g[o - 1]


def _invariant_zero_gain(job: _Job) -> None:
    """Step 2, eq. 3-17 / 4-10: ``L = (A F* - F* Delta)(C F*)^+`` on the detection space."""
    As, Cs, Fs = job.work["As"], job.work["Cs"], job.work["Fs"]
    orders, n, k = job.rep.detection_orders, job.n, job.k
    W_cols: list[np.ndarray] = []
    M = np.zeros((int(sum(orders)), int(sum(orders))))
    targets = np.zeros((n, k))
    Fstar = np.zeros((n, k))
    steady = np.zeros(k)
    pos = 0
    for i, o in enumerate(orders):
        w, blk, tgt, steady[i] = _detection_block(As, Fs[:, i], job.delta[pos: pos + o], o,
                                                  job.discrete)
        targets[:, i] = tgt
        Fstar[:, i] = w[-1]
        W_cols += w
        M[pos: pos + o, pos: pos + o] = blk
        pos += o
    Wt = np.column_stack(W_cols)
    if gap_rank(np.linalg.svd(Wt, compute_uv=False), 1e-10, "[W_1 .. W_k]") < Wt.shape[1]:
        raise DetectabilityError(
            "the detection spaces of the faults overlap (rank [W_1 .. W_k] < sum of "
            "detection orders): not mutually detectable"
        )
    U, sv, Vt = np.linalg.svd(Cs @ Fstar)
    job.CFp = Vt.T @ np.diag(1.0 / sv) @ U[:, :k].T
    job.L_s = targets @ job.CFp  # eq. 3-17 / 4-10
    job.Af = As - job.L_s @ Cs
    job.U2 = U[:, k:]
    job.Wt, job.M, job.steady, job.sv = Wt, M, steady, sv


def _staircase(job: _Job, A22: np.ndarray, C22: np.ndarray, nw: int):
    """Observable part of ``(A22, C22)``; the rank tolerance is stepped up until the
    staircase finds the number of unobservable modes the invariant zeros predict."""
    n, rep = job.n, job.rep
    n_obs, Z = observable_split(A22, C22) if job.C2r.shape[0] else (0, np.eye(A22.shape[0]))
    # The unobservable part of (A_f, C_f) beyond span(W) must hold the invariant zeros of
    # (A, F, C). On large reduced/identified models a zero that is only approximately at
    # s = 0 can pass SLICOT's default rank test as (weakly) observable; then raise the
    # rank tolerance step by step until the staircase finds the predicted zeros.
    expected_obs = n - nw - rep.fixed_eigenvalues.size  # fixed_eigenvalues include the nz0
    stair_tol = 0.0
    if job.C2r.shape[0] and n_obs > expected_obs >= 0:
        scale = max(np.linalg.norm(A22, 1), 1e-300)
        for expo in range(14, 5, -1):
            tol_try = 10.0 ** (-expo) * scale
            n_try, Z_try = observable_split(A22, C22, tol=tol_try)
            if n_try < expected_obs:
                break
            n_obs, Z, stair_tol = n_try, Z_try, tol_try
            if n_try == expected_obs:
                break
    if n_obs < expected_obs:
        raise DesignError(
            f"(A_f, C_f) has numerically {n - nw - n_obs} unobservable mode(s) outside the "
            f"detection space, but (A, F, C) has only {rep.fixed_eigenvalues.size} invariant "
            f"zero(s): the invariant-zero gain is too large for the rank decisions "
            f"(cond(C F) = {rep.singular_values_CF[0] / rep.singular_values_CF[-1]:.3g}, "
            f"|C f| / (|C| |f|) = {min(job.work['cf_ratio']):.2e}); C F is close to rank "
            "deficient (e.g. sensor low-pass filters make the faults nearly of higher "
            "detection order). Design on the model without the output filters, in "
            "continuous time with higher_order=True, or at a lower sample rate"
        )
    return n_obs, Z, expected_obs, stair_tol


def _split_detection_space(job: _Job) -> None:
    """Step 3: split off ``span W`` (detection space), the structural zero directions at the
    origin, and the unobservable part of ``(A_f, C_f)`` (orthogonal staircase)."""
    n, k, rep, Wt = job.n, job.k, job.rep, job.Wt
    nw = Wt.shape[1]
    # zero directions at the origin (strain-rate sensing): x0 = (-A)^-1 F u0 (continuous) or
    # (I - A)^-1 F u0 (discrete) with G_F(origin) u0 = 0. span{W, x0} is A_f-invariant and
    # lies in ker C_f (C x0 = G_F(origin) u0 = 0 exactly, for every detection order), so it
    # is split off exactly, before any rank decision.
    Xz = np.zeros((n, 0))
    dc = job.work.get("dc")
    if rep.n_origin_zeros and dc is not None:
        G0, X0 = dc
        _, _, V0t = np.linalg.svd(G0)
        Xz = X0 @ V0t[k - rep.n_origin_zeros:].T
    Qw, _ = np.linalg.qr(np.hstack([Wt, Xz]), mode="complete")
    nz0 = Xz.shape[1]
    job.Qz = Qw[:, nw:nw + nz0]
    Qc = Qw[:, nw + nz0:]
    A22 = Qc.T @ job.Af @ Qc
    job.C2r = job.U2.T @ job.work["Cs"]
    n_obs, Z, job.expected_obs, job.stair_tol = _staircase(job, A22, job.C2r @ Qc, nw)
    job.Wo = Qc @ Z[:, :n_obs]
    job.Wu = Qc @ Z[:, n_obs:]
    job.n_obs, job.nz0 = n_obs, nz0


def _deflate_weak_modes(job: _Job) -> None:
    """Deflate weakly observable modes on the stability boundary (PBH test): they are the
    zeros at s = 0 / z = 1 of reduced models that no LQR weight can move."""
    Wo, Wu, n_obs, Af = job.Wo, job.Wu, job.n_obs, job.Af
    if n_obs > max(job.expected_obs, 0):
        Ao0 = Wo.T @ Af @ Wo
        Co0 = job.U2.T @ job.work["Cs"] @ Wo
        nAo = np.linalg.norm(Ao0)
        Con = Co0 * (nAo / max(np.linalg.norm(Co0), 1e-300))
        ev0 = np.linalg.eigvals(Ao0)
        cls0 = classify(ev0, job.discrete, 10 * job.rep.marginal_tol)
        weak = []
        for lam, c in zip(ev0, cls0):
            if c == "stable":
                continue
            pbh = np.linalg.svd(
                np.vstack([Ao0 - lam * np.eye(n_obs), Con]), compute_uv=False
            )[-1] / max(nAo, 1e-300)
            if pbh < 1e-7:
                weak.append(lam)
        if weak and len(weak) < n_obs:
            weak_arr = np.asarray(weak)

            def _sel(x: complex, _w: np.ndarray = weak_arr) -> bool:
                return bool(np.min(np.abs(_w - x)) <= 1e-6 * max(1.0, abs(x)))

            _, U_s, sdim = sla.schur(Ao0.astype(complex), output="complex", sort=_sel)
            if 0 < sdim < n_obs:
                # complex Schur basis -> real orthonormal basis of the same subspaces
                Ur = sla.orth(np.hstack([U_s[:, :sdim].real, U_s[:, :sdim].imag]))
                if Ur.shape[1] == sdim:
                    Uo = sla.null_space(Ur.T)
                    job.Wu = np.hstack([Wu, Wo @ Ur])
                    job.Wo = Wo @ Uo
                    job.n_obs -= sdim
                    job.n_weak = sdim
    job.fixed_actual = np.sort_complex(np.concatenate([
        np.linalg.eigvals(job.Qz.T @ Af @ job.Qz), np.linalg.eigvals(job.Wu.T @ Af @ job.Wu)
    ]).astype(complex))


def _weights(job: _Job, Q: Any, R: Any, q: float, r: float) -> None:
    """LQR weights of eq. 3-20 / 4-13 (``N = 0``), in the balanced and model coordinates."""
    n, p, s, Cs = job.n, job.p, job.work["s"], job.work["Cs"]
    T, Tinv = job.work.get("T"), job.work.get("Tinv")
    if Q is None:
        job.Qs = float(q) * np.eye(n)
        job.Q_model = float(q) * (np.diag(s**2) if T is None else T @ T.T)
    else:
        Q_model = as_matrix(Q, "Q", (n, n))
        Q_model = 0.5 * (Q_model + Q_model.T)
        if np.min(np.linalg.eigvalsh(Q_model)) < -1e-12 * max(1.0, np.abs(Q_model).max()):
            raise ModelError("Q must be positive semi-definite")
        job.Q_model = Q_model
        job.Qs = (Q_model / s[:, None] / s[None, :] if Tinv is None
                  else Tinv @ Q_model @ Tinv.T)
    if R is None:
        # dimensionless default: r times the squared output scale of the balanced model
        job.R_model = float(r) * float(np.linalg.norm(Cs, 2)) ** 2 * np.eye(p)
    else:
        R_model = as_matrix(R, "R", (p, p))
        job.R_model = 0.5 * (R_model + R_model.T)


def _lqr_completion(job: _Job) -> None:
    """Step 4, eq. 3-18..3-20 / 4-11..4-13: ``E`` by LQR on the dual of the observable
    part of ``(A_f, C_f)``; ``L' = L + E (I - C F (C F)^+)`` plus one refinement step."""
    n, p, n_obs, Wo, U2 = job.n, job.p, job.n_obs, job.Wo, job.U2
    As, Cs = job.work["As"], job.work["Cs"]
    if n_obs > 0:
        Ao = Wo.T @ job.Af @ Wo
        Co = job.C2r @ Wo
        Qo = Wo.T @ job.Qs @ Wo
        Ro = U2.T @ job.R_model @ U2
        if np.min(np.linalg.eigvalsh(Ro)) <= 0:
            raise ModelError("R must be positive definite on the residual complement of C F")
        try:
            Eo, rinfo, ev = _lqr_dual(Ao, Co, 0.5 * (Qo + Qo.T), Ro, job.discrete)
        except DesignError as exc:
            raise DesignError(
                f"LQR completion (eq. {'4-13' if job.discrete else '3-20'}) failed on the "
                f"{n_obs}-state observable part of (A_f, C_f): {exc}"
            ) from exc
        job.riccati_res = rinfo.residual
        job.riccati_info = rinfo.as_dict()
        job.E_s = Wo @ Eo @ U2.T
        job.movable = np.sort_complex(ev.astype(complex))
    else:
        job.E_s = np.zeros((n, p))
        job.movable = np.zeros(0, complex)
    Lp_s = job.L_s + job.E_s  # eq. 3-18 / 4-11 (E_s already lies in (I - C F (C F)^+))
    # one step of iterative refinement of the invariance equation: E (I - CF (CF)^+) C F
    # is zero only to roundoff times |E|; remove that residual through (C F)^+ (changes
    # G by a term of the size of the residual, so no eigenvalue moves measurably)
    last = np.cumsum(job.rep.detection_orders) - 1
    inv_raw = (As - Lp_s @ Cs) @ job.Wt - job.Wt @ job.M
    job.inv_pre = float(np.linalg.norm(inv_raw) / np.linalg.norm(job.Wt))
    job.Lp_s = Lp_s + inv_raw[:, last] @ job.CFp


def _classify_fixed(job: _Job, eig_all: np.ndarray) -> None:
    """Fixed / movable bookkeeping: structural origin zeros left among the movable ones are
    moved to the fixed set; each fixed eigenvalue is classified by the worse of its block
    value and its value in the full ``A - L'C``."""
    discrete, rep = job.discrete, job.rep
    mtol = rep.marginal_tol
    fixed_actual, movable = job.fixed_actual, job.movable
    # structural zeros at the origin that the staircase left in the "movable" part (weakly
    # observable on big models): no weight moves them, so they are fixed and marginal
    origin = 1.0 if discrete else 0.0
    n_missing = rep.n_origin_zeros - int(np.sum(np.abs(fixed_actual - origin) <= 10 * mtol))
    if n_missing > 0 and movable.size:
        order_near = np.argsort(np.abs(movable - origin))[:n_missing]
        take = [j for j in order_near if abs(movable[j] - origin) <= 10 * mtol]
        if take:
            fixed_actual = np.sort_complex(np.concatenate([fixed_actual, movable[take]]))
            movable = np.delete(movable, take)
            job.n_weak += len(take)
    fixed_cls = classify(fixed_actual, discrete, mtol)
    n_origin = rep.n_origin_zeros
    if n_origin and fixed_actual.size:
        for j in np.argsort(np.abs(fixed_actual - origin))[:n_origin]:
            if fixed_cls[j] == "stable":
                fixed_cls[j] = "marginal"
    # the same eigenvalues seen in the full matrix G (they can differ from the block
    # eigenvalues when G is far from normal): classify each fixed one by the worse of the two
    rank_cls = {"stable": 0, "marginal": 1, "unstable": 2}
    used = np.zeros(eig_all.size, bool)
    for j, z in enumerate(fixed_actual):
        d = np.abs(eig_all - z)
        d[used] = np.inf
        jj = int(np.argmin(d))
        used[jj] = True
        c_full = classify(eig_all[jj:jj + 1], discrete, mtol)[0]
        if rank_cls[c_full] > rank_cls[fixed_cls[j]]:
            fixed_cls[j] = c_full
    job.fixed_actual, job.movable, job.fixed_cls = fixed_actual, movable, fixed_cls


def _verify(job: _Job) -> None:
    """Step 5: the defining property ``(A - L'C) W = W Delta`` in model and balanced
    coordinates, eigenvalue bookkeeping, strictly stable movable eigenvalues."""
    discrete, rep, s = job.discrete, job.rep, job.work["s"]
    As, Cs, Wt, M = job.work["As"], job.work["Cs"], job.Wt, job.M
    if "T" in job.work:  # staircase basis (order > 1): L', W, M in the model's coordinates
        Lp, W_model, M_model = bj_order.model_gain(job)
    else:
        Lp, W_model, M_model = s[:, None] * job.Lp_s, s[:, None] * Wt, M
    G = job.mdl.A - Lp @ job.mdl.C
    Gs = As - job.Lp_s @ Cs
    eig_all = np.linalg.eigvals(Gs)
    _classify_fixed(job, eig_all)
    mtol = rep.marginal_tol
    mov_cls = classify(job.movable, discrete, mtol)
    expected = np.concatenate([job.delta.astype(complex), job.fixed_actual, job.movable])
    max_mov = stability_margin(job.movable, discrete)
    if any(c != "stable" for c in mov_cls):
        raise DesignError(
            f"the LQR completion left movable eigenvalue(s) not strictly stable "
            f"(max {'|z|' if discrete else 'Re'} = {max_mov:.4g}); change Q, R"
        )
    norm_scale = np.linalg.norm(As) + np.linalg.norm(job.Lp_s) * np.linalg.norm(Cs)
    job.checks = {
        "G": G, "Lp": Lp,
        "invariance_residual": float(
            np.linalg.norm(G @ W_model - W_model @ M_model) / np.linalg.norm(W_model)),
        "invariance_residual_balanced": float(
            np.linalg.norm(Gs @ Wt - Wt @ M) / np.linalg.norm(Wt)),
        "invariance_residual_normalized": float(
            np.linalg.norm(Gs @ Wt - Wt @ M) / (norm_scale * np.linalg.norm(Wt))),
        "consistency": match_count(expected, eig_all, 1e-4),
        "n_bad_full": int(np.sum(np.array(classify(eig_all, discrete, mtol)) != "stable")),
        "max_movable": max_mov,
        "n_zero_match": match_count(job.fixed_actual, rep.fixed_eigenvalues, 1e-5),
    }


def _bal(A: np.ndarray, C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    s = balance_scaling(A)
    return (A * s[None, :]) / s[:, None], C * s[None, :]
