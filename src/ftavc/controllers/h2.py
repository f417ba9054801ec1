"""H2-optimal dynamic output feedback (Chapter V "Controller design", Figure 5-6).

Generalized plant ``P`` (python-control ``h2syn`` convention: the last ``nmeas``
outputs are measured, the last ``ncon`` inputs are controlled)::

    x' = A x + B1 w + B2 u          (x[k+1] in discrete time)
    z  = C1 x + D11 w + D12 u
    y  = C2 x + D21 w + D22 u

with ``w`` = disturbance + sensor noise and ``z`` = weighted sensors, modes and
control (:func:`generalized_plant`). The controller ``u = K y`` minimises
``||T_zw||_2``.

* Continuous: the central controller from the two CAREs (:func:`ftavc.lti.solve_care`,
  SLICOT SB02OD, residual-checked); ``method="h2syn"`` calls python-control's ``h2syn``
  (SLICOT SB10HD) instead, guarded: it silently ignores ``dt``, so a discrete ``P`` never
  reaches it. (Until Dec 2026 ``h2syn`` was the default; it solves the same two Riccati
  equations again, which doubled the cost at 400 states; the tests compare both.)
  ``D11 != 0`` (infinite H2 norm for every strictly proper controller) is refused;
  ``D22 != 0`` by loop shifting.
* Discrete: our own from the two discrete Riccati equations with cross terms
  (:func:`ftavc.lti.solve_dare` with ``S``: SLICOT SB02OD, scipy fallback). The optimal
  controller has a feed-through term (it may use ``y[k]`` for ``u[k]``); ``D11 != 0`` is
  allowed (the norm is finite) and ``D22 != 0`` is handled by loop shifting,
  ``K = K0 (I + D22 K0)^{-1}``. The optimal cost is known from the Riccati solutions::

      ||T_zw||_2^2 = tr(B1' X B1 + D11' D11) + tr(R_x (F Y F' - L0 R_y L0'))

  with ``R_x = B2' X B2 + D12' D12``, ``R_y = C2 Y C2' + D21 D21'``, the state feedback
  ``F``, the feed-forward ``F0 = -R_x^{-1}(B2' X B1 + D12' D11)`` and the current-estimate
  gain ``L0 = (F Y C2' + F0 D21') R_y^{-1}``; :func:`h2_design` reports it next to the
  closed-loop norm computed by :func:`h2_norm`.
"""

from __future__ import annotations

from typing import Any

import control
import numpy as np

from .._validation import check_statespace, is_discrete
from ..exceptions import DesignError, ModelError
from ..lti import (
    balance,
    care_residual,
    dare_residual,
    gap_rank,
    solve_care,
    solve_dare,
    stability,
)
from ..models.signals import input_indices
from ._lyap import LyapunovPair
from .output_feedback import check_stabilisable
from .weights import _n_coordinates, check_weight, modal_selector

__all__ = ["closed_loop_lft", "generalized_plant", "h2_controller", "h2_design", "h2_norm"]


# --------------------------------------------------------------------------- norms
def h2_norm(sys: control.StateSpace) -> float:
    """H2 norm of a stable system, continuous or discrete by ``sys.dt``.

    continuous: ``sqrt(tr(C W C^T))`` with ``A W + W A^T + B B^T = 0`` (``inf`` if
    ``D != 0``); discrete: ``sqrt(tr(C W C^T + D D^T))`` with ``A W A^T - W + B B^T = 0``.
    Raises :class:`DesignError` for an unstable system.
    """
    if not isinstance(sys, control.StateSpace):
        raise ModelError(f"h2_norm needs a StateSpace, got {type(sys).__name__}")
    return _h2_norm_poles(sys)[0]


def _h2_norm_poles(sys: control.StateSpace) -> tuple[float, np.ndarray]:
    """:func:`h2_norm` and the poles, from one Schur factorisation of the balanced ``A``."""
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    disc = is_discrete(sys)
    if A.shape[0] == 0:
        if disc:
            return float(np.linalg.norm(D)), np.zeros(0, complex)
        return (0.0 if not np.any(D) else float("inf")), np.zeros(0, complex)
    # diagonal balancing first: on beam models with anti-aliasing filters the
    # unbalanced Lyapunov solution loses every digit of the trace
    sc = balance(A)
    A = A * sc[None, :] / sc[:, None]
    B = B / sc[:, None]
    C = C * sc[None, :]
    pair = LyapunovPair(A, disc)
    eig = pair.eigs
    if not pair.stable():
        raise DesignError(
            "h2_norm: system is unstable ("
            + (f"max |z| = {np.max(np.abs(eig)):.6g})" if disc
               else f"max Re(s) = {np.max(eig.real):.6g})")
        )
    if not disc and np.any(D):
        return float("inf"), eig
    W = pair.covariance(B @ B.T)
    val = float(np.trace(C @ W @ C.T)) + (float(np.sum(D * D)) if disc else 0.0)
    return float(np.sqrt(max(val, 0.0))), eig


# --------------------------------------------------------------------------- plant
def _partition(P: control.StateSpace, nmeas: int, ncon: int):
    A, B, C, D = (np.asarray(m, float) for m in (P.A, P.B, P.C, P.D))
    nw, nz = P.ninputs - ncon, P.noutputs - nmeas
    if not (0 < ncon < P.ninputs + 1 and 0 < nmeas < P.noutputs + 1) or nw < 1 or nz < 1:
        raise ModelError(
            f"P has {P.ninputs} inputs and {P.noutputs} outputs: need ncon < inputs and "
            f"nmeas < outputs (got ncon={ncon}, nmeas={nmeas})"
        )
    return (A, B[:, :nw], B[:, nw:], C[:nz], C[nz:], D[:nz, :nw], D[:nz, nw:],
            D[nz:, :nw], D[nz:, nw:])


def closed_loop_lft(P: control.StateSpace, K: control.StateSpace, nmeas: int,
                    ncon: int) -> control.StateSpace:
    """Lower LFT ``T_zw`` of ``P`` with ``u = K y`` (handles ``D22`` and feed-through ``K``)."""
    A, B1, B2, C1, C2, D11, D12, D21, D22 = _partition(P, nmeas, ncon)
    Ak, Bk, Ck, Dk = (np.asarray(m, float) for m in (K.A, K.B, K.C, K.D))
    n, nk = A.shape[0], Ak.shape[0]
    Ru = np.eye(ncon) - Dk @ D22
    try:
        Ru = np.linalg.inv(Ru)
    except np.linalg.LinAlgError as exc:
        raise DesignError("the loop is ill-posed: I - D_K D22 is singular") from exc
    Fu = Ru @ np.hstack([Dk @ C2, Ck])  # u = Fu [x; xk] + Gu w
    Gu = Ru @ Dk @ D21
    Fy = np.hstack([C2, np.zeros((nmeas, nk))]) + D22 @ Fu
    Gy = D21 + D22 @ Gu
    Acl = np.block([[A, np.zeros((n, nk))], [np.zeros((nk, n)), Ak]])
    Acl = Acl + np.vstack([B2 @ Fu, np.zeros((nk, n + nk))]) + np.vstack(
        [np.zeros((n, n + nk)), Bk @ Fy])
    Bcl = np.vstack([B1 + B2 @ Gu, Bk @ Gy])
    Ccl = np.hstack([C1, np.zeros((C1.shape[0], nk))]) + D12 @ Fu
    Dcl = D11 + D12 @ Gu
    return control.ss(Acl, Bcl, Ccl, Dcl, P.dt) if is_discrete(P) else control.ss(
        Acl, Bcl, Ccl, Dcl)


def _sqrtm_psd(W: np.ndarray) -> np.ndarray:
    w, V = np.linalg.eigh(W)
    return (V * np.sqrt(np.clip(w, 0, None))) @ V.T


def generalized_plant(
    sys: control.StateSpace,
    *,
    Ws: object = 1.0,
    Wm: object | None = None,
    R: object = 1.0,
    noise: float | list[float] = 1e-2,
    actuators: list[int] | None = None,
    disturbance_weight: float = 1.0,
    n_modes: int | None = None,
) -> tuple[control.StateSpace, int, int]:
    """Generalized plant of Figure 5-6 from a beam model (or any labelled model).

    Exogenous inputs ``w = [d..., n1..np]`` (disturbances scaled by
    ``disturbance_weight`` and one unit-intensity noise per sensor, entering the
    measurement with RMS ``noise``); performance outputs
    ``z = [W_s^{1/2} y; W_m^{1/2} q; R^{1/2} u]`` (sensors, modal coordinates when
    ``Wm`` is given, control); measurements ``y + noise``; controls the ``u``
    inputs (all, or the 0-based ``actuators`` in use).

    Returns
    -------
    (P, nmeas, ncon)
        ``P`` with labelled inputs ``d.., n1.., u..`` and outputs ``zs1.., zm1.., zu1..,
        y1..``; ready for :func:`h2_controller` ``(P, nmeas, ncon)``.
    """
    sys = check_statespace(sys)
    iu = input_indices(sys, "u")
    idist = input_indices(sys, "d")
    if not iu:
        raise ModelError("sys has no actuator inputs labelled u1..um")
    if not idist:
        raise ModelError("sys has no disturbance input labelled d (or d1..)")
    if actuators is not None:
        bad = [a for a in actuators if not 0 <= int(a) < len(iu)]
        if bad:
            raise ModelError(f"actuators {bad} out of range: sys has {len(iu)} actuators")
        iu = [iu[int(a)] for a in actuators]
    A = np.asarray(sys.A, float)
    B = np.asarray(sys.B, float)
    C = np.asarray(sys.C, float)
    D = np.asarray(sys.D, float)
    n, p, m = A.shape[0], C.shape[0], len(iu)
    Ws_h = _sqrtm_psd(check_weight(Ws, "Ws", p))
    R_h = _sqrtm_psd(check_weight(R, "R", m, positive=True))
    nz_r = np.atleast_1d(np.asarray(noise, float))
    nz_r = np.broadcast_to(nz_r, (p,)) if nz_r.size == 1 else nz_r
    if nz_r.size != p or np.any(~np.isfinite(nz_r)) or np.any(nz_r < 0):
        raise ModelError(f"noise must be one non-negative RMS or {p} of them, got {noise!r}")
    Bd = B[:, idist] * float(disturbance_weight)
    Bu = B[:, iu]
    Dd = D[:, idist] * float(disturbance_weight)
    Du = D[:, iu]
    rows_C1 = [Ws_h @ C]
    rows_D11 = [np.hstack([Ws_h @ Dd, np.zeros((p, p))])]
    rows_D12 = [Ws_h @ Du]
    zlab = [f"zs{k + 1}" for k in range(p)]
    if Wm is not None:
        nq = n_modes if n_modes is not None else _n_coordinates(sys)
        if nq is None:
            raise ModelError("Wm given but the number of modal coordinates is unknown: "
                             "pass n_modes")
        Wm_h = _sqrtm_psd(check_weight(Wm, "Wm", nq))
        rows_C1.append(Wm_h @ modal_selector(n, nq))
        rows_D11.append(np.zeros((nq, len(idist) + p)))
        rows_D12.append(np.zeros((nq, m)))
        zlab += [f"zm{k + 1}" for k in range(nq)]
    rows_C1.append(np.zeros((m, n)))
    rows_D11.append(np.zeros((m, len(idist) + p)))
    rows_D12.append(R_h)
    zlab += [f"zu{k + 1}" for k in range(m)]
    C1 = np.vstack(rows_C1)
    D11 = np.vstack(rows_D11)
    D12 = np.vstack(rows_D12)
    B1 = np.hstack([Bd, np.zeros((n, p))])
    D21 = np.hstack([Dd, np.diag(nz_r)])
    Abig = A
    Bbig = np.hstack([B1, Bu])
    Cbig = np.vstack([C1, C])
    Dbig = np.block([[D11, D12], [D21, Du]])
    labels_in = [sys.input_labels[i] for i in idist] + [f"n{k + 1}" for k in range(p)] + [
        sys.input_labels[i] for i in iu]
    labels_out = zlab + list(sys.output_labels)
    args = (Abig, Bbig, Cbig, Dbig)
    kw = {"inputs": labels_in, "outputs": labels_out, "states": list(sys.state_labels),
          "name": f"{sys.name}_gp"}
    P = control.ss(*args, sys.dt, **kw) if is_discrete(sys) else control.ss(*args, **kw)
    return P, p, m


# --------------------------------------------------------------------------- design
def _check_ranks(D12: np.ndarray, D21: np.ndarray, discrete: bool) -> None:
    """Full column rank of ``D12``, full row rank of ``D21`` (gap-guarded rank, 1e-10)."""
    for M, full, what in ((D12, D12.shape[1], "D12 must have full column rank {} (every "
                           "control must be penalised), rank is {}"),
                          (D21, D21.shape[0], "D21 must have full row rank {} (every "
                           "measurement needs noise), rank is {}")):
        sv = np.linalg.svd(M, compute_uv=False) if M.size else np.zeros(0)
        rank = gap_rank(sv, 1e-10, what.split()[0]) if sv.size and sv[0] > 0 else 0
        if rank < full:
            raise DesignError(what.format(full, rank))


_CARE_ORDER = ("slycot.sb02md", "slycot.sb02od", "scipy")


def _are(A, B, Q, R, S, what: str, discrete: bool, infos: dict[str, Any],
         cache: dict | None = None) -> np.ndarray:
    """Stabilising Riccati solution by the portable path of :mod:`ftavc.lti`.

    With ``cache`` (a dict the caller keeps), a solution is reused when every input
    array is bit-identical to an earlier call: the filter equation of a controller
    library does not depend on which actuators work.
    """
    key = None
    if cache is not None:
        key = (what, discrete) + tuple(
            (np.asarray(M).shape, np.ascontiguousarray(M).tobytes()) for M in (A, B, Q, R, S))
        if key in cache:
            X, info = cache[key]
            infos[what] = info
            return X
    if discrete:
        X, info = solve_dare(A, B, Q, R, S, equation=f"H2 {what} Riccati equation")
    else:  # Hamiltonian Schur (SB02MD) first: 3x faster than the QZ of SB02OD at 200+
        # states and verified the same way; SB02OD and scipy stay as the fallbacks
        X, info = solve_care(A, B, Q, R, S, equation=f"H2 {what} Riccati equation",
                             methods=_CARE_ORDER)
    infos[what] = info
    if key is not None:
        cache[key] = (X, info)
    return X


def _shift_d22(K0: control.StateSpace, D22: np.ndarray, dt) -> control.StateSpace:
    """Loop shifting: ``u = K0 (y - D22 u)``, i.e. ``K = K0 (I + D22 K0)^{-1}``."""
    Ak, Bk, Ck, Dk = (np.asarray(m, float) for m in (K0.A, K0.B, K0.C, K0.D))
    Em = np.eye(Dk.shape[0]) + Dk @ D22
    try:
        E = np.linalg.inv(Em)
    except np.linalg.LinAlgError as exc:
        raise DesignError("loop shifting failed: I + D_K D22 is singular") from exc
    A = Ak - Bk @ D22 @ E @ Ck
    B = Bk @ (np.eye(D22.shape[0]) - D22 @ E @ Dk)
    C = E @ Ck
    D = E @ Dk
    return control.ss(A, B, C, D, dt) if dt else control.ss(A, B, C, D)


def _verify_loop(P: control.StateSpace, K: control.StateSpace, nmeas: int, ncon: int,
                 record: dict[str, Any]) -> None:
    """Closed-loop poles, stability record and H2 norm (one Schur form); raise if unstable."""
    disc = is_discrete(P)
    dt = P.dt if disc else None
    cl = closed_loop_lft(P, K, nmeas, ncon)
    try:
        norm, poles = _h2_norm_poles(cl)
    except DesignError:
        norm, poles = float("nan"), np.linalg.eigvals(np.asarray(cl.A))
    record["closed_loop_poles"] = poles
    record["stability"] = stability(np.zeros((0, 0)), dt if disc else None, eigenvalues=poles)
    if disc:
        record["spectral_radius"] = float(np.max(np.abs(poles)))
        stable = record["spectral_radius"] < 1
    else:
        record["max_real_part"] = float(np.max(poles.real))
        stable = record["max_real_part"] < 0
    if not stable:
        raise DesignError("H2 design gave an unstable closed loop (numerical failure): "
                          + (f"max |z| = {record['spectral_radius']:.6g}" if disc
                             else f"max Re = {record['max_real_part']:.6g}"))
    record["norm"] = norm


def h2_design(P: control.StateSpace, nmeas: int, ncon: int, *,
              method: str = "auto",
              cache: dict | None = None) -> tuple[control.StateSpace, dict[str, Any]]:
    """H2-optimal controller plus a design record (see :func:`h2_controller`).

    ``method``: ``"auto"`` (continuous: the central controller from the two verified
    CARE solutions; discrete: the DARE design), ``"riccati"`` (the same), or
    ``"h2syn"`` (continuous only: ``control.h2syn`` / SLICOT SB10HD, kept as the
    independent check; it solves both Riccati equations a second time). ``cache``:
    a dict kept across calls (a controller library) to reuse the filter Riccati
    solution when the inputs are identical.

    The record holds ``norm`` (closed-loop H2 norm by :func:`h2_norm`),
    ``optimal_norm`` (from the Riccati solutions), ``riccati_residual``
    (``X``/``Y``), ``closed_loop_poles``, ``max_real_part`` / ``spectral_radius``,
    ``method`` and ``loop_shifted``.
    """
    P = check_statespace(P, "P")
    A, B1, B2, C1, C2, D11, D12, D21, D22 = _partition(P, int(nmeas), int(ncon))
    # diagonal (power-of-two) balancing of the state: the beam's A spans eight decades
    # and the Riccati solvers lose most digits without it; the controller's
    # input-output map is unchanged
    sc = balance(A)
    A = A * sc[None, :] / sc[:, None]
    B1, B2 = B1 / sc[:, None], B2 / sc[:, None]
    C1, C2 = C1 * sc[None, :], C2 * sc[None, :]
    disc = is_discrete(P)
    dt = P.dt if disc else None
    if method not in ("auto", "h2syn", "riccati"):
        raise ModelError(f"method must be 'auto', 'h2syn' or 'riccati', got {method!r}")
    if disc and method == "h2syn":
        raise DesignError("control.h2syn ignores dt: it cannot design for a discrete P; use "
                          "method='auto' (discrete Riccati design)")
    _check_ranks(D12, D21, disc)
    check_stabilisable(A, B2, C2, disc, what="generalized plant (A, B2, C2)")
    if not disc and np.any(D11):
        raise DesignError(
            "continuous H2 needs D11 = 0: with a direct path from w to z every strictly "
            f"proper controller gives an infinite H2 norm (max |D11| = {np.max(np.abs(D11)):.3g})"
        )
    Qx, Rx, Sx = C1.T @ C1, D12.T @ D12, C1.T @ D12
    Qy, Ry, Sy = B1 @ B1.T, D21 @ D21.T, B1 @ D21.T
    record: dict[str, Any] = {"discrete": disc, "dt": float(dt) if disc else None,
                              "loop_shifted": bool(np.any(D22))}
    are_info: dict[str, Any] = {}
    if disc:
        X = _are(A, B2, Qx, Rx, Sx, "control (X)", True, are_info)
        Y = _are(A.T, C2.T, Qy, Ry, Sy, "filter (Y)", True, are_info, cache)
        Rxx = Rx + B2.T @ X @ B2
        Ryy = Ry + C2 @ Y @ C2.T
        F = -np.linalg.solve(Rxx, B2.T @ X @ A + D12.T @ C1)
        F0 = -np.linalg.solve(Rxx, B2.T @ X @ B1 + D12.T @ D11)
        Lp = np.linalg.solve(Ryy.T, (A @ Y @ C2.T + B1 @ D21.T).T).T
        L0 = np.linalg.solve(Ryy.T, (F @ Y @ C2.T + F0 @ D21.T).T).T
        Ak = A + B2 @ F - Lp @ C2 - B2 @ L0 @ C2
        Bk = Lp + B2 @ L0
        Ck = F - L0 @ C2
        Dk = L0
        K0 = control.ss(Ak, Bk, Ck, Dk, dt)
        opt2 = float(np.trace(B1.T @ X @ B1 + D11.T @ D11)
                     + np.trace(Rxx @ (F @ Y @ F.T - L0 @ Ryy @ L0.T)))
        record["method"] = "discrete riccati"
    else:
        X = _are(A, B2, Qx, Rx, Sx, "control (X)", False, are_info)
        Y = _are(A.T, C2.T, Qy, Ry, Sy, "filter (Y)", False, are_info, cache)
        F = -np.linalg.solve(Rx, B2.T @ X + D12.T @ C1)
        Lf = np.linalg.solve(Ry.T, (Y @ C2.T + B1 @ D21.T).T).T
        opt2 = float(np.trace(B1.T @ X @ B1) + np.trace(Rx @ F @ Y @ F.T))
        if method in ("riccati", "auto"):
            # the central controller from the two verified CARE solutions: the same
            # optimum as SB10HD, which would solve both Riccati equations again
            K0 = control.ss(A + B2 @ F - Lf @ C2, Lf, F, np.zeros((ncon, nmeas)))
            record["method"] = "continuous riccati"
        else:
            P0 = control.ss(A, np.hstack([B1, B2]), np.vstack([C1, C2]),
                            np.block([[D11, D12], [D21, np.zeros_like(D22)]]))
            try:
                K0 = control.h2syn(P0, int(nmeas), int(ncon))
            except Exception as exc:  # slycot errors carry the SLICOT info code
                raise DesignError(f"control.h2syn failed: {exc}") from exc
            K0 = control.ss(K0.A, K0.B, K0.C, K0.D)
            record["method"] = "control.h2syn"
    K = _shift_d22(K0, D22, dt) if np.any(D22) else K0
    resid = dare_residual if disc else care_residual
    record["riccati_residual"] = {
        "X": resid(A, B2, Qx, Rx, Sx, X),
        "Y": resid(A.T, C2.T, Qy, Ry, Sy, Y),
    }
    record["riccati"] = {"X": are_info["control (X)"].as_dict(),
                         "Y": are_info["filter (Y)"].as_dict()}
    _verify_loop(P, K, int(nmeas), int(ncon), record)
    record["optimal_norm"] = float(np.sqrt(max(opt2, 0.0)))
    record["nstates"] = int(K.nstates)
    kw = {"inputs": list(P.output_labels[-nmeas:]), "outputs": list(P.input_labels[-ncon:]),
          "name": "h2"}
    Kl = (control.ss(K.A, K.B, K.C, K.D, dt, **kw) if disc
          else control.ss(K.A, K.B, K.C, K.D, **kw))
    return Kl, record


def h2_controller(P: control.StateSpace, nmeas: int, ncon: int) -> control.StateSpace:
    """H2-optimal output-feedback controller ``u = K y`` (Chapter V).

    Same argument convention as ``control.h2syn``: the last ``nmeas`` outputs of ``P``
    are measured and the last ``ncon`` inputs are controlled. Continuous ``P`` ->
    ``control.h2syn`` (with the guards and loop shifting described in the module
    docstring); discrete ``P`` -> our discrete-Riccati design, returning a discrete
    StateSpace with ``P.dt``. Use :func:`h2_design` for the design record.

    Raises
    ------
    DesignError
        ``(A, B2)`` not stabilisable, ``(C2, A)`` not detectable, ``D12`` not of full
        column rank, ``D21`` not of full row rank, continuous ``D11 != 0``, or a
        Riccati equation without stabilising solution.

    Examples
    --------
    >>> from ftavc.models import preset
    >>> P, nmeas, ncon = generalized_plant(preset("m1", n_modes=3).statespace())
    >>> K = h2_controller(P, nmeas, ncon)
    >>> K.ninputs, K.noutputs
    (3, 3)
    """
    return h2_design(P, nmeas, ncon)[0]
