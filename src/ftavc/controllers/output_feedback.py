"""Constant-gain static output feedback (Levine and Athans, 1970): eq. 2-4/2-5, 3-5/3-6.

The control law ``u = -K y`` (eq. 2-4 / 3-5) minimises the expected cost

.. math::

    E[J] = E \\int_0^\\infty (x^T Q x + u^T R u)\\,dt = \\operatorname{tr}(P X_0),
    \\qquad E[x_0 x_0^T] = X_0,

with ``Q`` from :func:`ftavc.controllers.state_weight` (eq. 2-5 / 3-6). With the
closed-loop matrix ``A_c = A - B K C`` the Levine-Athans necessary conditions are

continuous time::

    A_c^T P + P A_c + Q + C^T K^T R K C = 0          (cost matrix)
    A_c L + L A_c^T + X_0 = 0                        (state covariance)
    dJ/dK = 2 (R K C L C^T - B^T P L C^T) = 0        (stationarity)

discrete time (sum over samples, ``A, B`` the ZOH model)::

    A_c^T P A_c - P + Q + C^T K^T R K C = 0
    A_c L A_c^T - L + X_0 = 0
    dJ/dK = 2 ((R + B^T P B) K C L C^T - B^T P A L C^T) = 0

Step rule: the Anderson-Moore / Moerder-Calise direction ``D = Kbar - K`` with
``Kbar = R_e^{-1} B^T P (A) L C^T (C L C^T)^{-1}`` (``R_e = R`` or ``R + B^T P B``) is a
descent direction (``<dJ/dK, D> = -1/2 tr(G^T R_e^{-1} G M^{-1}) < 0``); it is scaled
by a backtracking (Armijo) line search on the cost that rejects every step leaving
the set of stabilising gains, with an expansion step when the full step is accepted.
The cost therefore never increases. All computations run in diagonally balanced
state coordinates (exact powers of two, which leave ``K``, ``J`` and ``dJ/dK``
unchanged), which matters on 20-mode beams where ``A`` spans eight decades.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import control
import numpy as np
import scipy.linalg as sla
import scipy.optimize as sopt

from .._validation import as_matrix, check_statespace, is_discrete
from ..exceptions import DesignError, ModelError
from ..lti import balance, gap_rank
from ..models.signals import input_indices
from ._lyap import LyapunovPair, lyap_residual
from .weights import check_weight

__all__ = [
    "OutputFeedbackResult",
    "check_stabilisable",
    "collocation_matrix",
    "output_feedback",
    "static_controller",
]


# --------------------------------------------------------------------------- helpers
def static_controller(
    K: np.ndarray,
    dt: float | bool | None = None,
    inputs: list[str] | None = None,
    outputs: list[str] | None = None,
    name: str = "sof",
) -> control.StateSpace:
    """A static gain ``u = -K y`` as a 0-state StateSpace with ``D = -K`` (project convention)."""
    K = np.atleast_2d(np.asarray(K, float))
    m, p = K.shape
    kw: dict[str, Any] = {"name": name}
    if inputs is not None:
        kw["inputs"] = list(inputs)
    if outputs is not None:
        kw["outputs"] = list(outputs)
    args = (np.zeros((0, 0)), np.zeros((0, p)), np.zeros((m, 0)), 0.0 - K)
    if dt is None or dt is False or dt == 0:
        return control.ss(*args, **kw)
    return control.ss(*args, dt, **kw)


def static_library(
    K: np.ndarray,
    monitored: Sequence[int],
    dt: float | bool | None = None,
    inputs: list[str] | None = None,
    outputs: list[str] | None = None,
) -> dict:
    """One static gain per fault mode: ``K`` with the failed actuators' rows zeroed.

    The simplest controller library (e.g. decentralised velocity feedback
    ``K = k I`` on collocated pairs), keyed by :class:`ftavc.modes.FaultMode` over every
    subset of ``monitored``; each entry is :func:`static_controller` of the masked gain.

    Examples
    --------
    >>> import numpy as np
    >>> lib = static_library(0.05 * np.eye(3), monitored=[0, 1])
    >>> [m.name for m in lib]
    ['none', 'u1', 'u2', 'u1+u2']
    """
    from ..modes import all_modes

    K = np.atleast_2d(np.asarray(K, float))
    out = {}
    for mode in all_modes(monitored):
        Km = K.copy()
        Km[list(mode.failed), :] = 0.0
        out[mode] = static_controller(Km, dt, inputs, outputs, name=f"static_{mode.name}")
    return out


def collocation_matrix(input_labels: list[str], output_labels: list[str]) -> np.ndarray | None:
    """``E`` with ``E[i, j] = 1`` when input ``u<k>`` and output ``y<k>`` share ``k``.

    For the beam's collocated pairs ``u = -c E y`` is velocity feedback (passive in
    continuous time with strain-rate sensing). ``None`` when no label pairs up.
    """
    def num(lab: str, prefix: str) -> int | None:
        rest = lab[len(prefix):]
        return int(rest) if lab.startswith(prefix) and rest.isdigit() else None

    E = np.zeros((len(input_labels), len(output_labels)))
    for i, li in enumerate(input_labels):
        ki = num(li, "u")
        for j, lj in enumerate(output_labels):
            if ki is not None and num(lj, "y") == ki:
                E[i, j] = 1.0
    return E if E.any() else None


def check_stabilisable(A: np.ndarray, B: np.ndarray, C: np.ndarray, discrete: bool,
                       what: str = "plant") -> None:
    """PBH test on every open-loop eigenvalue outside the stability region.

    Raises :class:`DesignError` naming the eigenvalue when it is uncontrollable from
    ``B`` (not stabilisable) or unobservable from ``C`` (not detectable) -- no output
    feedback, static or dynamic, can then stabilise the loop.
    """
    n = A.shape[0]
    eig = np.linalg.eigvals(A)
    bad = np.abs(eig) >= 1.0 - 1e-12 if discrete else eig.real >= -1e-12 * max(
        1.0, float(np.max(np.abs(eig)))
    )
    scale = max(np.linalg.norm(A), 1.0)
    for lam in eig[bad]:
        for M, kind, mat in ((B, "stabilisable", "actuators"), (C.T, "detectable", "sensors")):
            pbh = np.hstack([A.T if kind == "detectable" else A, M]) - np.hstack(
                [lam * np.eye(n), np.zeros_like(M)]
            )
            s = np.linalg.svd(pbh, compute_uv=False)
            if s[-1] <= 1e-10 * max(scale, np.linalg.norm(M)):
                where = f"z = {lam:.6g}" if discrete else f"s = {lam:.6g}"
                how = "uncontrollable from" if kind == "stabilisable" else "unobservable from"
                raise DesignError(
                    f"{what} is not {kind}: the unstable mode at {where} is {how} the "
                    f"{mat} in use (PBH rank test)"
                )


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
            return None
        CK = K @ self.C
        Qk = self.Q + CK.T @ self.R @ CK
        try:
            if ref is not None and ref.P is not None:
                E = self.B @ (K - ref.K) @ self.C  # Ac = Ac_ref - E
                P0 = ref.P
                CK0 = ref.K @ self.C
                dQ = CK.T @ self.R @ CK - CK0.T @ self.R @ CK0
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
        Lyapunov equations (two extra solves per entry of ``K``, same Schur factor).

        With a structure: the block of the free entries only (rows and columns ``idx``).
        """
        assert ev.pair is not None and ev.P is not None and ev.L is not None
        A, B, C, R = self.A, self.B, self.C, self.R
        K, P, L, M, Re = ev.K, ev.P, ev.L, ev.M, ev.Re
        m, p = K.shape
        Ac = self.closed(K)
        RKC = R @ K @ C
        cols = []
        entries = range(m * p) if self.idx is None else self.idx
        for idx in entries:
            i, j = divmod(int(idx), p)
            dAc = -np.outer(B[:, i], C[j, :])
            dQ = np.outer(C[j, :], RKC[i, :])
            dQ = dQ + dQ.T
            Delta = np.zeros((m, p))
            Delta[i, j] = 1.0
            if self.discrete:
                X = dAc @ L @ Ac.T
                dL = ev.pair.covariance(X + X.T)
                Y = dAc.T @ P @ Ac
                dP = ev.pair.cost_matrix(Y + Y.T + dQ)
                dG = (B.T @ dP @ B @ K @ M + Re @ (Delta @ M + K @ C @ dL @ C.T)
                      - B.T @ dP @ A @ L @ C.T - B.T @ P @ A @ dL @ C.T)
            else:
                X = dAc @ L
                dL = ev.pair.covariance(X + X.T)
                Y = dAc.T @ P
                dP = ev.pair.cost_matrix(Y + Y.T + dQ)
                dG = (R @ (Delta @ M + K @ C @ dL @ C.T) - B.T @ dP @ L @ C.T
                      - B.T @ P @ dL @ C.T)
            dG = dG.ravel()
            cols.append(2.0 * (dG if self.idx is None else dG[self.idx]))
        H = np.column_stack(cols)
        return (H + H.T) / 2

    def residuals(self, ev: _Eval) -> dict[str, float]:
        Ac = self.closed(ev.K)
        CK = ev.K @ self.C
        Qk = self.Q + CK.T @ self.R @ CK
        out = {"P": lyap_residual(Ac, ev.P, Qk, self.discrete, transpose=True)}
        if ev.L is not None:
            out["L"] = lyap_residual(Ac, ev.L, self.X0, self.discrete)
        return out


# --------------------------------------------------------------------------- result
@dataclass
class OutputFeedbackResult:
    """Result of :func:`output_feedback`.

    Attributes
    ----------
    gain : ndarray
        ``K`` (``m x p``) for ``u = -K y``.
    record : dict
        Convergence record: ``iterations``, ``cost`` (final), ``cost_history`` (one per
        accepted iterate, non-increasing), ``rel_gradient`` and its history,
        ``converged``, ``stop_reason``, ``closed_loop_poles``, ``max_real_part`` (ct) or
        ``spectral_radius`` (dt), ``start`` (how the stabilising start was found),
        ``lyapunov_residual``, ``function_evaluations``, ``time_s``, ``structure``
        (``"full"``, ``"diagonal"`` or ``"mask"``), ``structure_mask`` (free entries)
        and ``free_entries``; with a structure ``rel_gradient`` is the projected one.
    """

    gain: np.ndarray
    record: dict[str, Any]
    dt: float | bool | None = None
    input_labels: list[str] = field(default_factory=list)
    output_labels: list[str] = field(default_factory=list)

    @property
    def cost(self) -> float:
        return float(self.record["cost"])

    @property
    def converged(self) -> bool:
        return bool(self.record["converged"])

    def controller(self) -> control.StateSpace:
        """The gain as a 0-state StateSpace ``y -> u`` with ``D = -K`` (carries ``dt``)."""
        return static_controller(self.gain, self.dt, inputs=self.output_labels,
                                 outputs=self.input_labels)


# --------------------------------------------------------------------------- start
def _stabilising_start(prob: _Problem, K0, E, record: dict) -> _Eval:
    m, p = prob.B.shape[1], prob.C.shape[0]
    if K0 is not None:
        K0 = as_matrix(K0, "K0", (m, p))
        if prob.free is not None and np.any(K0[~prob.free] != 0):
            raise ModelError("K0 has nonzero entries outside the gain structure")
        ev = prob.evaluate(K0)
        if ev is None:
            rad = _abscissa(prob, K0)
            raise DesignError(
                f"K0 does not stabilise the closed loop ({_abscissa_text(prob, rad)})"
            )
        record["start"] = "given K0"
        return ev
    best: tuple[_Eval, str] | None = None

    def consider(K: np.ndarray, label: str) -> None:
        nonlocal best
        ev = prob.evaluate(K, grad=False)
        if ev is not None and (best is None or ev.J < best[0].J):
            best = (ev, label)

    zero = np.zeros((m, p))
    consider(zero, "K = 0 (open loop is stable)")
    if best is not None:
        ev0 = best[0]
        prob.gradient(ev0)
        Kbar = zero + prob.direction(ev0)
        kref = float(np.linalg.norm(Kbar, 2))
        if E is not None and kref > 0:
            for j in range(16):
                c = kref * 2.0 ** (-j)
                consider(c * E, f"collocated velocity feedback, gain {c:.4g}")
    elif E is not None:
        cb = float(np.linalg.norm(prob.C @ prob.B, 2)) or 1.0
        for c in np.logspace(-6, 3, 28) / cb:
            consider(c * E, f"collocated velocity feedback, gain {c:.4g}")
    if best is None:
        K = _stabilise(prob, E)
        consider(K, "stabilisation sub-problem (minimised spectral abscissa)")
    if best is None:  # pragma: no cover - _stabilise raises first
        raise DesignError("no stabilising static output feedback gain was found")
    ev, label = best
    if ev.G is None:
        prob.gradient(ev)
    record["start"] = label
    return ev


def _abscissa(prob: _Problem, K: np.ndarray) -> float:
    eig = np.linalg.eigvals(prob.closed(K))
    return float(np.max(np.abs(eig)) if prob.discrete else np.max(eig.real))


def _abscissa_text(prob: _Problem, value: float) -> str:
    return f"max |z| = {value:.6g}" if prob.discrete else f"max Re(s) = {value:.6g}"


def _stabilise(prob: _Problem, E: np.ndarray | None) -> np.ndarray:
    """Minimise the spectral abscissa (radius) of ``A - B K C`` over ``K`` (Nelder-Mead)."""
    m, p = prob.B.shape[1], prob.C.shape[0]
    target = 1.0 - 1e-6 if prob.discrete else -1e-9
    cb = float(np.linalg.norm(prob.C @ prob.B, 2)) or 1.0
    idx = np.arange(m * p) if prob.idx is None else prob.idx  # free entries only
    nf = idx.size
    starts = [np.zeros(nf)]
    if E is not None:
        starts += [(c / cb * E).ravel()[idx] for c in (1e-2, 1e-1, 1.0)]
    best_x, best_f = starts[0], np.inf

    def full(x: np.ndarray) -> np.ndarray:
        K = np.zeros(m * p)
        K[idx] = x
        return K.reshape(m, p)

    def f(x: np.ndarray) -> float:
        return _abscissa(prob, full(x))

    for x0 in starts:
        res = sopt.minimize(
            f, x0, method="Nelder-Mead",
            options={"maxiter": 400 * nf, "xatol": 1e-12, "fatol": 1e-14,
                     "initial_simplex": x0 + np.vstack([np.zeros(nf), np.eye(nf) / cb])},
        )
        if res.fun < best_f:
            best_x, best_f = res.x, float(res.fun)
        if best_f < target:
            return full(best_x)
    raise DesignError(
        "no stabilising static output feedback gain found: the best gain of the "
        f"stabilisation sub-problem leaves {_abscissa_text(prob, best_f)}; the plant may "
        "need a dynamic controller (h2_controller) or other sensors/actuators"
    )


# --------------------------------------------------------------------------- steps
def _newton_direction(prob: _Problem, ev: _Eval) -> np.ndarray | None:
    """Newton direction from the exact Hessian, if it is positive definite."""
    H = prob.hessian(ev)
    g = ev.G.ravel() if prob.idx is None else ev.G.ravel()[prob.idx]
    try:
        c = sla.cho_factor(H, check_finite=False)
    except (np.linalg.LinAlgError, ValueError):
        return None
    d = -sla.cho_solve(c, g, check_finite=False)
    if not np.all(np.isfinite(d)) or float(g @ d) >= 0:
        return None
    if prob.idx is not None:
        full = np.zeros(ev.K.size)
        full[prob.idx] = d
        d = full
    return d.reshape(ev.K.shape)


def _line_search(prob: _Problem, ev: _Eval, d: np.ndarray, c1: float, *, expand: bool,
                 newton: bool) -> tuple[_Eval | None, float]:
    """Backtracking Armijo search on the cost, unstable trials rejected.

    Returns the accepted iterate (cost never above the current one) and the step.
    For a Newton step whose decrease is below the cost's rounding level, the full
    step is accepted when the cost does not rise and the gradient falls.
    """
    slope = float(np.sum(ev.G * d))
    if slope >= 0:
        return None, 0.0
    alpha = 1.0
    first: _Eval | None = None
    while alpha >= 1e-12:
        trial = prob.evaluate(ev.K + alpha * d, grad=False, ref=ev)
        if alpha == 1.0:
            first = trial
        if trial is not None and trial.J <= ev.J + c1 * alpha * slope:
            break
        alpha *= 0.5 if trial is not None else 0.25
        if newton and alpha < 1e-3:
            trial = None
            break
    else:
        trial = None
    if trial is None:
        # Newton step whose decrease is below the cost's numerical accuracy: accept the
        # full step if the cost does not rise beyond that accuracy and the gradient falls
        if newton and first is not None:
            prob.gradient(first)
            if first.J <= ev.J and first.rel < 0.5 * ev.rel:
                return first, 1.0
        return None, 0.0
    if expand and alpha == 1.0:  # longer steps while the cost keeps falling
        a2 = 2.0
        while a2 <= 16.0:
            nxt = prob.evaluate(ev.K + a2 * d, grad=False, ref=ev)
            if nxt is None or nxt.J >= trial.J:
                break
            trial, alpha = nxt, a2
            a2 *= 2.0
    return trial, alpha


# --------------------------------------------------------------------------- main
def _structure_mask(structure: object, E: np.ndarray | None, m: int,
                    p: int) -> tuple[np.ndarray | None, str]:
    """Free-entry mask of ``K`` (``None``: full) and the structure's name."""
    if structure is None or (isinstance(structure, str) and structure == "full"):
        return None, "full"
    if isinstance(structure, str):
        if structure != "diagonal":
            raise ModelError("structure must be None, 'full', 'diagonal' or a boolean "
                             f"mask, got {structure!r}")
        if E is not None:
            mask = E > 0
        elif m == p:
            mask = np.eye(m, dtype=bool)
        else:
            raise ModelError(
                f"structure='diagonal' needs collocated u<k>/y<k> labels or a square "
                f"plant, got m={m} actuators and p={p} sensors"
            )
        return mask, "diagonal"
    arr = np.asarray(structure)
    if arr.shape != (m, p) or not (arr.dtype == bool or np.isin(arr, (0, 1)).all()):
        raise ModelError(f"structure mask must be a boolean {m} x {p} array, got shape "
                         f"{arr.shape} dtype {arr.dtype}")
    mask = arr.astype(bool)
    if not mask.any():
        raise ModelError("structure mask has no free entry")
    return (None, "full") if mask.all() else (mask, "mask")


def _iterate(prob: _Problem, ev: _Eval, opts: dict[str, Any], t0: float):
    """Levine-Athans descent from the stabilising start ``ev``: Anderson-Moore directions
    (Newton near the optimum) with an Armijo line search keeping the loop stable, or the
    plain fixed-point step. Returns ``(ev, iterations, stop_reason, costs, rel_gradients,
    step_lengths, step_kinds)``."""
    costs, rels, alphas, kinds = [ev.J], [ev.rel], [], []
    stop = "max_iter reached"
    it = 0
    c1 = float(opts["c1"])
    stalled = 0
    for it in range(1, int(opts["max_iter"]) + 1):  # noqa: B007
        if ev.rel <= opts["tol"]:
            stop = "relative gradient below tol"
            it -= 1
            break
        if opts["max_time"] is not None and time.perf_counter() - t0 > opts["max_time"]:
            stop = "max_time reached"
            it -= 1
            break
        d = prob.direction(ev)
        if opts["step"] == "fixed":
            new = prob.evaluate(ev.K + opts["relax"] * d)
            if new is None:
                stop = f"closed loop unstable after the fixed step at iteration {it}"
                it -= 1
                break
            ev = new
            alphas.append(float(opts["relax"]))
            kinds.append("fixed")
        else:
            acc, alpha, kind = None, 0.0, "anderson-moore"
            if opts["newton"] and ev.rel <= opts["newton_switch"]:
                dn = _newton_direction(prob, ev)
                if dn is not None:
                    acc, alpha = _line_search(prob, ev, dn, c1, expand=False, newton=True)
                    kind = "newton"
            if acc is None:
                kind = "anderson-moore"
                acc, alpha = _line_search(prob, ev, d, c1, expand=True, newton=False)
            if acc is None:
                stop = "line search found no decrease (cost at rounding level)"
                it -= 1
                break
            if acc.G is None:
                prob.gradient(acc)
            tiny = ev.J - acc.J <= 8 * np.finfo(float).eps * abs(ev.J)
            stalled = stalled + 1 if tiny else 0
            ev = acc
            alphas.append(alpha)
            kinds.append(kind)
            if stalled >= 5:
                costs.append(ev.J)
                rels.append(ev.rel)
                stop = "stalled: five steps with cost decrease at rounding level"
                break
        costs.append(ev.J)
        rels.append(ev.rel)
    else:
        it = int(opts["max_iter"])
    return ev, it, stop, costs, rels, alphas, kinds


def output_feedback(
    sys: control.StateSpace,
    Q: object,
    R: object,
    X0: object | None = None,
    K0: object | None = None,
    *,
    structure: object = None,
    **options: Any,
) -> OutputFeedbackResult:
    """Levine-Athans optimal static output feedback ``u = -K y`` (eq. 2-4/2-5, 3-5/3-6).

    Parameters
    ----------
    sys : StateSpace
        Plant seen by the controller, continuous or discrete by ``sys.dt``: its inputs
        are the actuators in use, its outputs the sensors fed back. When the inputs are
        labelled and include non-actuator signals (``d``, ``n1``...), only the ``u``
        inputs are used. The actuator-to-sensor feed-through must be zero.
    Q : array_like
        ``n x n`` positive semi-definite state weight (:func:`state_weight`).
    R : scalar or array_like
        ``m x m`` positive definite control weight (scalar -> ``R * I``).
    X0 : array_like, optional
        Initial-state covariance ``E[x0 x0^T]`` (default identity), positive
        semi-definite with ``C X0 C^T``-type excitation of every sensor.
    K0 : array_like, optional
        Stabilising start. Default: the lowest-cost stabilising gain among ``K = 0``
        (open loop stable) and collocated velocity feedback ``c E`` scaled down until
        stable; failing those, a stabilisation sub-problem; :class:`DesignError` if
        none is found. Must respect ``structure``.
    structure : None, "diagonal" or bool array (m x p), optional
        Structural constraint on ``K`` (default ``None``: full gain). ``"diagonal"``:
        decentralised collocated feedback ``u_k = -k_k y_k`` (pairs by the labels
        ``u<k>``/``y<k>``, else ``K[i, i]`` of a square plant); an array: ``True``
        marks the free entries, the others are held at zero. Only the free entries
        are optimised: gradient, Anderson-Moore and Newton steps are projected onto
        them, and ``tol`` applies to the projected relative gradient (a constrained
        stationary point). With collocated strain-rate pairs a diagonal gain with
        ``k_k > 0`` is passive in continuous time: the loop stays stable when any
        subset of the actuators is disconnected (undetected failures).
    **options
        ``tol`` (1e-7): stop when the relative gradient
        ``||R_e K M - B^T P (A) L C^T|| / max(||R_e K M||, ||B^T P (A) L C^T||) <= tol``;
        ``max_iter`` (2000); ``max_time`` (s, None); ``step``: ``"line_search"``
        (default) or ``"fixed"`` (plain Anderson-Moore fixed-point iteration
        ``K <- K + relax (Kbar - K)``, kept as the obvious alternative for benchmarks;
        its cost may rise and it stops if the loop goes unstable); ``relax`` (1.0);
        ``c1`` (1e-4, Armijo constant).

    Returns
    -------
    OutputFeedbackResult
        ``gain`` and ``record`` (see :class:`OutputFeedbackResult`).

    Raises
    ------
    ModelError
        Wrong shapes, indefinite ``Q``/``X0``, non-positive ``R``, ``D != 0``.
    DesignError
        Plant not stabilisable/detectable, or no stabilising static gain found.

    Examples
    --------
    >>> from ftavc.models import preset
    >>> from ftavc.controllers import output_feedback, state_weight
    >>> sys = preset("m1", n_modes=3).statespace()
    >>> res = output_feedback(sys, state_weight(sys, Ws=1.0), R=1.0)
    >>> res.record["converged"], res.gain.shape
    (True, (3, 3))
    """
    t0 = time.perf_counter()
    opts = {"tol": 1e-7, "max_iter": 2000, "max_time": None, "step": "line_search",
            "relax": 1.0, "c1": 1e-4,
            "newton": True, "newton_switch": 1.0}
    unknown = set(options) - set(opts)
    if unknown:
        raise ModelError(f"unknown output_feedback option(s): {sorted(unknown)}")
    opts.update(options)
    if opts["step"] not in ("line_search", "fixed"):
        raise ModelError(f"step must be 'line_search' or 'fixed', got {opts['step']!r}")
    sys = check_statespace(sys)
    discrete = is_discrete(sys)
    labels_in = list(sys.input_labels)
    iu = input_indices(sys, "u")
    cols = iu if iu and len(iu) < sys.ninputs else list(range(sys.ninputs))
    A = np.asarray(sys.A, float)
    B = np.asarray(sys.B, float)[:, cols]
    C = np.asarray(sys.C, float)
    D = np.asarray(sys.D, float)[:, cols]
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if m == 0 or p == 0:
        raise ModelError(f"sys needs at least one actuator and one sensor, got m={m}, p={p}")
    if np.max(np.abs(D), initial=0.0) > 0:
        raise ModelError(
            "output_feedback needs zero feed-through from the actuators to the sensors "
            f"(max |D| = {np.max(np.abs(D)):.3g}); use h2_controller for such plants"
        )
    Qm = check_weight(Q, "Q", n)
    Rm = check_weight(R, "R", m, positive=True)
    X0m = np.eye(n) if X0 is None else check_weight(X0, "X0", n)
    rank_c = gap_rank(np.linalg.svd(C, compute_uv=False), 1e-10, "C")
    if rank_c < p:
        raise ModelError(f"C has rank {rank_c} < {p} sensors: drop a redundant sensor")
    check_stabilisable(A, B, C, discrete)
    E = collocation_matrix([labels_in[i] for i in cols], list(sys.output_labels))
    free, struct_name = _structure_mask(structure, E, m, p)
    prob = _Problem(A, B, C, Qm, Rm, X0m, discrete, free)
    if free is not None and E is not None:
        E = E * free
        E = E if E.any() else None
    record: dict[str, Any] = {"method": "levine-athans", "discrete": discrete,
                              "dt": float(sys.dt) if discrete and sys.dt is not True else None,
                              "step_rule": opts["step"], "tol": float(opts["tol"]),
                              "inputs": [labels_in[i] for i in cols],
                              "outputs": list(sys.output_labels),
                              "structure": struct_name,
                              "structure_mask": (np.ones((m, p), bool) if free is None
                                                 else free.copy()),
                              "free_entries": int(m * p if free is None else free.sum())}
    ev = _stabilising_start(prob, K0, E, record)
    cond_m = np.linalg.cond(ev.M)
    if not np.isfinite(cond_m) or cond_m > 1e14:
        raise DesignError(
            f"C L C^T is singular (condition {cond_m:.3g}): X0 does not excite every sensor "
            "through the closed loop; use a positive definite X0"
        )
    record["initial_cost"] = ev.J
    ev, it, stop, costs, rels, alphas, kinds = _iterate(prob, ev, opts, t0)
    poles = ev.eigs
    record.update({
        "iterations": int(it),
        "cost": float(ev.J),
        "cost_history": [float(c) for c in costs],
        "rel_gradient": float(ev.rel),
        "rel_gradient_history": [float(r) for r in rels],
        "step_lengths": alphas,
        "step_kinds": kinds,
        "converged": bool(ev.rel <= opts["tol"]),
        "stop_reason": stop,
        "closed_loop_poles": poles,
        "function_evaluations": int(prob.nev),
        "lyapunov_residual": prob.residuals(ev),
        "cost_accuracy": float(ev.err),
        "time_s": time.perf_counter() - t0,
    })
    if discrete:
        record["spectral_radius"] = float(np.max(np.abs(poles)))
    else:
        record["max_real_part"] = float(np.max(poles.real))
    dt = sys.dt if discrete else None
    return OutputFeedbackResult(gain=ev.K.copy(), record=record, dt=dt,
                                input_labels=[labels_in[i] for i in cols],
                                output_labels=list(sys.output_labels))
