"""Detection order > 1 for Beard-Jones filters (Ch. III, eq. 3-7 with ``C A^(k-1) f != 0``).

With strain (charge) sensing, dynamic sensors (anti-aliasing filters) or dynamic
controllers in the model, a fault direction ``f`` is not seen by the outputs directly:
``C f = 0`` and the *detection order* ``nu`` is the smallest ``k`` with ``C A^(k-1) f != 0``.
The detection space of the fault is then the Krylov space

    W = span{f, A f, .., A^(nu-1) f}      (nu eigenvalues of A - L'C live on it)

and the gain can only choose the image of the last vector (the others are forced:
``(A - L'C) A^j f = A^(j+1) f`` because ``C A^j f = 0`` for ``j < nu - 1``). The restricted
map is a companion matrix whose eigenvectors are ``v_i = prod_{j != i} (A - lambda_j I) f``.

What makes such designs inaccurate is *not* the invariance ``(A - L'C) W = W M`` (it holds
to round-off for any choice) but the conditioning of that eigenvector basis: when the
``nu`` eigenvalues are all chosen slow (tens of rad/s) while the chain ``f, A f, ..`` moves
at the scale of the dynamics it passes through (the 600 Hz anti-aliasing filters, the
beam's upper modes), the ``v_i`` are nearly parallel, the condition number of the basis
grows like ``(|A| / |Delta|)^(nu - 1)`` (3e11 for the 4-pole anti-aliased 20-mode beam) and
the computed eigenvalues of ``A - L'C`` near the fixed zeros move by ~1e-2.

This module holds

* :func:`chain_condition` - the condition number of that eigenvector basis (computed from
  ``A`` and ``f`` alone, an independent reference to the design's own companion block);
* :func:`default_eigenvalues` - the default ``Delta`` for faults of order ``nu > 1``: the
  slow eigenvalue of the fault (the one the residual shows, as for order one) plus
  ``nu - 1`` eigenvalues on the chain's own time scale, chosen on a grid to minimise
  :func:`chain_condition`; the previous default is kept when it is already well
  conditioned (``<= KEEP_CONDITION``);
* :func:`order_record` - the verification of a finished design: the defining property
  ``(A - L'C) W = W M`` with ``W`` the *full* detection space (every Krylov vector),
  relative to ``|A - L'C| |W|``, the same in eigenvector form ``(A - L'C) V = V Lambda``,
  and the accuracy of the computed eigenvalues of ``A - L'C`` against ``Delta``;
* :func:`staircase_basis` - the working basis of such designs: the orthogonal observability
  staircase of ``(A, C)`` followed by a diagonal balancing, a basis of the problem itself
  (the chain ``f, A f, ..`` enters it block by block) instead of the caller's coordinates;
* :func:`check_accuracy` - refuses (``DesignError``) a design whose detection eigenvalues
  carry fewer than ~6 digits (basis condition above ``MAX_CONDITION``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import slycot

from ..exceptions import DesignError
from ..lti import balance
from ._linalg import observable_split

KEEP_CONDITION = 200.0
"""The previous default ``Delta`` is kept for a chain whose basis condition is below this."""

MAX_CONDITION = 1e10
"""Detection eigenvector bases worse than this are refused (eigenvalues to < ~6 digits)."""

_RHO_GRID = np.logspace(-1.0, 2.0, 31)  # fast scale / chain scale
_SPREAD_GRID = (1.25, 1.5, 2.0, 3.0)


def chain_vectors(As: np.ndarray, f: np.ndarray, lambdas: np.ndarray) -> np.ndarray:
    """Eigenvectors ``v_i = prod_{j != i} (A - lambda_j I) f`` (unit columns) of the
    detection space of one fault whose ``len(lambdas)`` eigenvalues are ``lambdas``."""
    n = As.shape[0]
    lam = np.asarray(lambdas, complex)
    V = np.zeros((n, lam.size), complex)
    for i in range(lam.size):
        v = np.asarray(f, complex)
        for j in range(lam.size):
            if j != i:
                v = As @ v - lam[j] * v
                v = v / max(np.linalg.norm(v), 1e-300)
        V[:, i] = v / max(np.linalg.norm(v), 1e-300)
    return V


def chain_condition(As: np.ndarray, f: np.ndarray, lambdas: np.ndarray) -> float:
    """2-norm condition number of the eigenvector basis of one fault's detection space.

    ``As`` should be the balanced state matrix (the design's coordinates); 1 for order one.
    """
    if np.size(lambdas) <= 1:
        return 1.0
    sv = np.linalg.svd(chain_vectors(As, f, lambdas), compute_uv=False)
    return float(sv[0] / sv[-1]) if sv[-1] > 0 else float("inf")


def _chain_scale(As: np.ndarray, f: np.ndarray, order: int) -> float:
    """Geometric mean growth ``(|A^(nu-1) f| / |f|)^(1/(nu-1))`` of the Krylov chain (rad/s)."""
    v = np.asarray(f, float) / max(np.linalg.norm(f), 1e-300)
    logs = 0.0
    for _ in range(order - 1):
        w = As @ v
        nw = max(np.linalg.norm(w), 1e-300)
        logs += np.log(nw)
        v = w / nw
    return float(np.exp(logs / max(order - 1, 1)))


def default_eigenvalues(As: np.ndarray, Fs: np.ndarray, orders: list[int], discrete: bool,
                        dt: float | None, detection_hz: float,
                        spread: float = 0.25) -> tuple[np.ndarray, dict]:
    """Default ``Delta`` (one per unit of detection order) and a record of the choice.

    Fault ``i`` gets the slow eigenvalue of the order-one default,
    ``-2 pi detection_hz (1 + spread i)`` rad/s (``exp`` of it times ``dt`` in discrete
    time), followed, when its order ``nu_i > 1``, by ``nu_i - 1`` eigenvalues
    ``-rho g^m`` (``m = 0 .. nu_i - 2``) with ``rho`` on a grid around the chain's own
    scale and ``g`` in ``{1.25, 1.5, 2, 3}``, the pair with the smallest
    :func:`chain_condition`; the previous default (consecutive slow eigenvalues) is kept
    when its condition is at most :data:`KEEP_CONDITION`.

    Parameters
    ----------
    As, Fs : ndarray
        Balanced design matrices (state matrix, fault directions as columns).
    orders : list of int
        Detection orders.
    discrete, dt, detection_hz, spread
        As :func:`ftavc.fdi.design_beard_jones`.
    """
    total = int(sum(orders))
    w_old = -2 * np.pi * detection_hz * (1.0 + spread * np.arange(total))
    to_domain = (lambda s: np.exp(np.asarray(s) * dt)) if discrete else (lambda s: np.asarray(s))
    out: list[float] = []
    rec: dict[str, Any] = {"rule": [], "chain_condition": [], "previous_default_condition": []}
    pos = 0
    for i, o in enumerate(orders):
        old = to_domain(w_old[pos: pos + o])
        kold = chain_condition(As, Fs[:, i], old)
        rec["previous_default_condition"].append(kold)
        if o == 1 or kold <= KEEP_CONDITION:
            out += list(old)
            rec["rule"].append("previous default")
            rec["chain_condition"].append(kold)
            pos += o
            continue
        slow = -2 * np.pi * detection_hz * (1.0 + spread * i)
        scale = _chain_scale(As, Fs[:, i], o)
        if discrete:  # the chain of Phi has no rate: take a quarter of the Nyquist band
            scale = 0.25 * np.pi / float(dt)
        best = (np.inf, None)
        for g in _SPREAD_GRID:
            for r in _RHO_GRID:
                rho = max(r * scale, 2.0 * abs(slow))
                cand = np.concatenate([[slow], -rho * g ** np.arange(o - 1) * (1 + 0.01 * i)])
                cand_d = to_domain(cand)
                if discrete and np.min(np.abs(cand_d)) < 0.05:  # no near-deadbeat poles
                    continue
                kap = chain_condition(As, Fs[:, i], cand_d)
                if kap < best[0]:
                    best = (kap, cand_d)
        out += list(best[1])
        rec["rule"].append("chain time scale")
        rec["chain_condition"].append(float(best[0]))
        pos += o
    return np.asarray(out, float), rec


def order_record(G: np.ndarray, W: np.ndarray, M: np.ndarray, As: np.ndarray, Fs: np.ndarray,
                 delta: np.ndarray, orders: list[int], discrete: bool = False) -> dict[str, Any]:
    """Verification of a finished design with detection order(s) > 1.

    Parameters
    ----------
    G : ndarray
        ``A - L'C`` in the balanced coordinates of the design.
    W, M : ndarray
        The full detection space (every Krylov vector of every fault, as columns) and its
        block matrix (companion blocks): the defining property is ``G W = W M``.
    As, Fs, delta, orders
        Balanced state matrix and fault directions, ``Delta`` and the detection orders.

    Returns
    -------
    dict
        ``invariance_full`` (``|G W - W M| / ((|A| + |M|) |W|)``), ``invariance_eigen`` (the same in
        eigenvector form ``G V = V Lambda``, ``V`` from :func:`chain_vectors`),
        ``chain_condition`` per fault, ``eigenvalue_error`` (largest distance of a
        ``Delta`` entry to the computed spectrum of ``G``, relative to ``|lambda|``;
        discrete: to ``max(|z|, 1)``), ``detection_orders``.
    """
    # dimensionless: relative to the size of the two sides' terms (|A| |W| and |W| |M|);
    # |G| itself is not used (the invariant-zero gain can be large)
    nG = max(np.linalg.norm(As, 2) + np.linalg.norm(M, 2), 1e-300)
    inv_full = float(np.linalg.norm(G @ W - W @ M) / (nG * max(np.linalg.norm(W), 1e-300)))
    eig = np.linalg.eigvals(G)
    pos = 0
    kap, inv_eig = [], 0.0
    for i, o in enumerate(orders):
        lam = np.asarray(delta[pos: pos + o], complex)
        V = chain_vectors(As, Fs[:, i], lam)
        kap.append(chain_condition(As, Fs[:, i], lam))
        r = np.linalg.norm(G @ V - V * lam[None, :]) / (nG * np.linalg.norm(V))
        inv_eig = max(inv_eig, float(r))
        pos += o
    used = np.zeros(eig.size, bool)
    err = 0.0
    for lam in np.asarray(delta, complex):
        d = np.abs(eig - lam)
        d[used] = np.inf
        j = int(np.argmin(d))
        used[j] = True
        # relative to |lambda| (continuous); to the unit circle's scale (discrete)
        err = max(err, float(d[j] / max(abs(lam), 1.0 if discrete else 1e-300)))
    return {"detection_orders": list(orders), "invariance_full": inv_full,
            "invariance_eigen": inv_eig, "chain_condition": kap, "eigenvalue_error": err}


def check_accuracy(rec: dict[str, Any], names: list[str]) -> None:
    """Raise :class:`DesignError` when a detection eigenvector basis is so ill conditioned
    that the assigned eigenvalues are not what the filter has (condition > MAX_CONDITION)."""
    bad = [(n, k) for n, k in zip(names, rec["chain_condition"]) if not k <= MAX_CONDITION]
    if bad:
        det = ", ".join(f"{n!r}: {k:.2e}" for n, k in bad)
        raise DesignError(
            f"detection order > 1: the eigenvector basis of the detection space "
            f"span{{f, A f, ..}} is ill conditioned ({det} > {MAX_CONDITION:.0e}); the "
            f"eigenvalues of A - L'C would differ from Delta by up to "
            f"{rec['eigenvalue_error']:.1e} relative. Give eigenvalues on the chain's own "
            "time scale (leave eigenvalues=None for the default that minimises this "
            "condition number)"
        )


def _staircase(As: np.ndarray, Cs: np.ndarray):
    """Orthogonal observability staircase ``(Z^T A Z, C Z, Z, block sizes)`` of ``(A, C)``
    with its structural zeros exact: ``C Z`` is zero beyond the first block and ``Z^T A Z``
    block lower Hessenberg (the dual of SLICOT AB01ND's controllability staircase; one
    output: the Hessenberg path of :func:`ftavc.fdi._linalg.observable_split`)."""
    n, p = As.shape[0], Cs.shape[0]
    if p == 1:
        n_obs, Z = observable_split(As, Cs)
        blocks = [1] * n_obs
    else:
        nA, nC = np.linalg.norm(As, 1), np.linalg.norm(Cs, 1)
        out = slycot.ab01nd(n, p, np.array(As.T, order="F"),
                            np.array((Cs * (nA / nC)).T, order="F"), jobz="I", tol=0.0)
        Z = np.asarray(out[5])
        blocks = [int(b) for b in np.asarray(out[4]).ravel()[: int(out[3])]]
    Aw, Cw = Z.T @ As @ Z, Cs @ Z
    edges = np.cumsum([0] + blocks)
    mask = np.zeros((n, n), bool)  # structural zeros: block (I, J) with J > I + 1
    for i in range(len(blocks)):
        mask[edges[i]: edges[i + 1], edges[min(i + 2, len(blocks))]: edges[-1]] = True
    mask[edges[-1]:, : edges[-1]] = True  # the unobservable part does not reach the outputs
    Cmask = np.zeros(n, bool)
    Cmask[blocks[0] if blocks else 0:] = True
    nA = np.linalg.norm(As, 1)
    noise = max(np.abs(Aw[mask]).max(initial=0.0) / nA,
                np.abs(Cw[:, Cmask]).max(initial=0.0) / np.linalg.norm(Cs, 1))
    if noise <= 1e-12:  # round-off of the orthogonal transformation (measured ~1e-16)
        Aw[mask] = 0.0
        Cw[:, Cmask] = 0.0
    return Aw, Cw, Z, blocks


def staircase_basis(work: dict[str, Any], orders: list[int]) -> None:
    """Move the design of a detection order > 1 into the observability staircase basis.

    ``work`` holds the balanced design matrices (``As, Cs, Fs`` with ``x = diag(s) x_s``).
    They are replaced by ``Z^T As Z``, ``Cs Z``, ``Z^T Fs`` with ``Z`` the orthogonal
    observability staircase of ``(As, Cs)`` (:func:`_staircase`), followed by a diagonal
    (power-of-two) balancing ``t``; ``work["T"]`` (``x = T x_w``,
    ``T = diag(s) Z diag(t)``) and ``work["Tinv"]`` record the basis. In this basis the
    detection-order structure is exact: the first ``nu - 1`` staircase blocks span the rows
    of ``C, C A, .., C A^(nu-2)``, which the analysis found orthogonal to ``f`` (gap
    decision), so ``f``'s components there are round-off and are set to zero, and
    ``C A^j f = 0`` (``j < nu - 1``) holds exactly.

    Why: with ``C f = .. = C A^(nu-2) f = 0`` the invariant-zero gain (eq. 3-17) is
    ``|L C| ~ |A| / cos(C, A^(nu-1) f)`` (3e13 against ``|A| = 6e4`` for the 52-state
    anti-aliased beam, order 5), so round-off in ``C A^j f`` is amplified ~1e11 and
    ``A - L C`` is strongly non-normal. In the plant's own sparse coordinates the zeros are
    exact and a diagonal scaling grades the matrix; after an orthogonal mix of the same
    model neither holds: the observability rank decision of ``(A_f, C_f)`` found 30
    unobservable modes against 2 invariant zeros and the completion CARE had no
    stabilising solution. The staircase basis is defined by ``(A, C)`` alone (up to signs
    and rotations inside a block), so every caller's coordinates give the same working
    problem.
    """
    As, Cs, Fs, s = work["As"], work["Cs"], work["Fs"], work["s"]
    work["As0"], work["Cs0"], work["Fs0"] = As, Cs, Fs
    Aw, Cw, Z, blocks = _staircase(As, Cs)
    Fw = Z.T @ Fs
    edges = np.cumsum([0] + blocks)
    for i, o in enumerate(orders):
        m = int(edges[min(o - 1, len(blocks))])
        if m and np.linalg.norm(Fw[:m, i]) <= 1e-12 * np.linalg.norm(Fw[:, i]):
            Fw[:m, i] = 0.0
    t = balance(Aw, Fw, Cw)
    work["As"] = Aw * t[None, :] / t[:, None]
    work["Fs"] = Fw / t[:, None]
    work["Cs"] = Cw * t[None, :]
    work["T"] = s[:, None] * Z * t[None, :]
    work["Tinv"] = (Z.T / s[None, :]) / t[:, None]
    work["staircase_blocks"] = blocks
    if work.get("dc") is not None:
        G0, X0 = work["dc"]
        work["dc"] = (G0, (Z.T @ X0) / t[:, None])


def model_gain(job: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The gain ``L'`` of a staircase-basis design in the model's state coordinates, with
    the detection space ``W`` (model coordinates) and its block ``M`` computed there.

    The invariant-zero part ``L`` (eq. 3-17) is recomputed in the model's own balanced
    coordinates (``x = diag(s) x_s``), where the zeros ``C A^j f = 0`` of the model are
    as exact as the model has them; the completion ``E`` (which acts only on the residual
    complement of ``C F``, so does not touch the fault transfer) is mapped from the
    staircase basis; one refinement step of the invariance on the last chain vectors
    follows, as in the design. Mapping the whole of ``L'`` through the dense orthogonal
    ``Z`` instead costs the graded structure of a raw model: 2e-6 relative in the fault
    -> monitor transfer of the anti-aliased beam in its raw coordinates, against 2e-10.
    """
    from .bj_design import _detection_block

    w, rep = job.work, job.rep
    As, Cs, Fs, s = w["As0"], w["Cs0"], w["Fs0"], w["s"]
    n, k = As.shape[0], Fs.shape[1]
    cols, targets, Fstar = [], np.zeros((n, k)), np.zeros((n, k))
    M = np.zeros_like(job.M)
    pos = 0
    for i, o in enumerate(rep.detection_orders):
        chain, M[pos: pos + o, pos: pos + o], targets[:, i], _ = _detection_block(
            As, Fs[:, i], job.delta[pos: pos + o], o, job.discrete)
        Fstar[:, i] = chain[-1]
        cols += chain
        pos += o
    U, sv, Vt = np.linalg.svd(Cs @ Fstar)
    CFp = Vt.T @ np.diag(1.0 / sv) @ U[:, :k].T
    E0 = (w["T"] @ job.E_s) / s[:, None]
    Lp0 = targets @ CFp + E0
    Wt0 = np.column_stack(cols)
    last = np.cumsum(rep.detection_orders) - 1
    inv = (As - Lp0 @ Cs) @ Wt0 - Wt0 @ M
    return s[:, None] * (Lp0 + inv[:, last] @ CFp), s[:, None] * Wt0, M


def working_realization(job: Any):
    """The filter in the staircase basis, balanced once more for ``A - L'C``.

    Returns ``(G_r, L_r, C_r, T_r, Tinv_r)`` with ``x_hat = T_r x_r``: the filter matrix,
    gain and output matrix in that basis and the basis itself. ``A - L'C`` of a detection
    order > 1 design cannot be formed accurately in arbitrary coordinates (``|L'C| / |A|``
    ~ 5e8 for the anti-aliased beam: in an orthogonally mixed basis the round-off of the
    product alone moved the fault -> monitor transfer by O(1)); in this basis it is the
    design's own matrix (relative transfer error ~1e-10 in every caller's coordinates).
    """
    w = job.work
    Gw = w["As"] - job.Lp_s @ w["Cs"]
    d = balance(Gw)
    G_r = Gw * d[None, :] / d[:, None]
    return (G_r, job.Lp_s / d[:, None], w["Cs"] * d[None, :], w["T"] * d[None, :],
            w["Tinv"] / d[:, None])


def analytic_transfer(delta: np.ndarray, orders: list[int], x: complex,
                      discrete: bool) -> np.ndarray:
    """Fault -> monitor transfer the design defines (eq. 3-13 with the steady gain one):
    ``diag(prod_j lambda_j / (lambda_j - s))`` (discrete ``prod_j (1 - z_j) / (z - z_j)``)
    over each fault's ``nu`` detection eigenvalues; zero off the diagonal."""
    T = np.zeros((len(orders), len(orders)), complex)
    pos = 0
    for i, o in enumerate(orders):
        d = np.asarray(delta[pos: pos + o], complex)
        T[i, i] = np.prod((1.0 - d) / (x - d)) if discrete else np.prod(d / (d - x))
        pos += o
    return T


def realization_error(job: Any, G: np.ndarray, Ly: np.ndarray, Cm: np.ndarray,
                      Dm: np.ndarray) -> float:
    """Relative error of the fault -> monitor transfer of one filter realisation on the
    design model against :func:`analytic_transfer`, at ``s = i w`` with ``w = (0.3, 1, 3,
    10, 30) |lambda_min|`` (the monitor's band: above the fast chain eigenvalues the fault
    output is tiny and every realisation loses digits), discrete ``z = exp(i w dt)``.

    The plant and the filter in series are balanced (exact powers of two) before each
    solve. Infinite (not checked) when a monitored fault has an appended fault state: its
    monitor is ``mu_hat``, not the projected residual.
    """
    mdl = job.mdl
    mon = [i for i, f in enumerate(job.flist) if f.monitored]
    if any(job.flist[i].augmented for i in mon):
        return float("inf")
    A, F, C = mdl.A, mdl.F[:, mon], mdl.C
    p = C.shape[0]
    Dy = Dm[:, Dm.shape[1] - p:]
    n, m = A.shape[0], G.shape[0]
    Ab = np.block([[A, np.zeros((n, m))], [Ly @ C, G]])
    Bb = np.vstack([F, np.zeros((m, F.shape[1]))])
    Cb = np.hstack([Dy @ C, Cm])
    t = balance(Ab, Bb, Cb)
    Ab, Bb, Cb = Ab * t[None, :] / t[:, None], Bb / t[:, None], Cb * t[None, :]
    orders = [job.rep.detection_orders[i] for i in mon]
    starts = np.cumsum([0] + list(job.rep.detection_orders))
    delta = np.concatenate([job.delta[starts[i]: starts[i + 1]] for i in mon])
    num = den = 0.0
    rates = np.abs(np.log(delta.astype(complex)) / job.dt) if job.discrete else np.abs(delta)
    rates = rates[np.isfinite(rates) & (rates > 0)]
    if rates.size == 0:
        return float("inf")
    w0 = float(np.min(rates))
    for w in w0 * np.array([0.3, 1.0, 3.0, 10.0, 30.0]):
        x = np.exp(1j * w * job.dt) if job.discrete else 1j * w
        try:
            T = Cb @ np.linalg.solve(x * np.eye(n + m) - Ab, Bb)
        except np.linalg.LinAlgError:
            return float("inf")
        ref = analytic_transfer(delta, orders, x, job.discrete)
        num += float(np.linalg.norm(T - ref) ** 2)
        den += float(np.linalg.norm(ref) ** 2)
    return float(np.sqrt(num / den)) if np.isfinite(num) else float("inf")


def to_model(work: dict[str, Any], X: np.ndarray) -> np.ndarray:
    """Vectors / gains ``X`` of the working basis in the model's state coordinates."""
    if "T" in work:
        return work["T"] @ X
    return work["s"][:, None] * X


def finish(job: Any, bj: Any, choice: dict | None) -> None:
    """Hook at the end of :func:`ftavc.fdi.design_beard_jones` for detection order > 1:
    :func:`order_record` of the design into ``bj.info["detection_order"]`` (with the
    default-eigenvalue choice, if any), then :func:`check_accuracy`."""
    As, Cs = job.work["As"], job.work["Cs"]
    Gs = As - job.Lp_s @ Cs
    rec = order_record(Gs, job.Wt, job.M, As, job.work["Fs"], job.delta,
                       list(job.rep.detection_orders), job.discrete)
    if choice is not None:
        rec["default_choice"] = choice
    if "realization" in job.checks:
        rec["realization"] = job.checks["realization"]
        rec["realization_error"] = job.checks["realization_error"]
    bj.info["detection_order"] = rec
    check_accuracy(rec, list(job.rep.fault_names))


def balanced_monitor(mon: Any) -> Any:
    """The same monitor (identical input/output map) in power-of-two balanced state
    coordinates ``x_s = diag(t)^-1 x`` (:func:`ftavc.lti.balance`, exact in floating point).

    With detection order > 1 the filter matrix ``A - L'C`` in the plant's raw coordinates
    is far from normal and badly scaled (``|A - L'C| ~ 5e17`` for the 4-pole anti-aliased
    20-mode beam, ``1.5e5`` balanced); an exact-ZOH discretisation by ``expm`` of the raw
    closed loop then loses the decoupling (a unit u1 fault leaked 5e-3 into the u2 output
    after 0.3 s, against 3e-10 balanced). Simulate the balanced form.
    """
    import control

    from ..lti import balance

    A = np.asarray(mon.A, float)
    if A.size == 0:
        return mon
    t = balance(A)
    return control.ss(A * t[None, :] / t[:, None], np.asarray(mon.B, float) / t[:, None],
                      np.asarray(mon.C, float) * t[None, :], np.asarray(mon.D, float),
                      mon.dt, inputs=list(mon.input_labels), outputs=list(mon.output_labels),
                      states=[f"{s}_bal" for s in mon.state_labels], name=mon.name)
