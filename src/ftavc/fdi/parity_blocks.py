"""State-space building blocks of the parity generator (eq. 2-7, 2-8): column relative
degree, matrix polynomial ``p_i(A) b_i``, first-order targets, high-pass / washout of the DC
zeros, monitor assembly and the check of the defining property ``W S = Z``."""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np
import scipy.linalg as sla

from ..exceptions import DesignError
from ._linalg import balance_scaling, is_negligible
from .parity_loop import _ss


def _column_relative_degree(A, b, C, d, tol) -> int:
    """0 when ``d != 0``, else the first ``k`` with ``C A^(k-1) b != 0`` (scale-free test)."""
    nb = np.linalg.norm(b)
    if np.linalg.norm(d) > 0 and (nb == 0 or not is_negligible(
            np.linalg.norm(d), np.linalg.norm(C) * nb, tol, "the feed-through d (rel. degree)")):
        return 0
    if nb == 0:
        return -1
    v = b / nb
    cn = max(np.linalg.norm(C), 1e-300)
    for k in range(1, A.shape[0] + 1):
        if not is_negligible(np.linalg.norm(C @ v), cn, 1e-9, "C A^(k-1) b (relative degree)"):
            return k
        v = A @ v
        nv = np.linalg.norm(v)
        if nv == 0:
            return -1
        v = v / nv
    return -1


def _poly_of_matrix(
    A: np.ndarray, roots: Sequence[float], lead: float, b: np.ndarray
) -> np.ndarray:
    """``lead * prod (A - r I) b`` (monic factors scaled by ``lead``)."""
    v = b.copy()
    for r in roots:
        v = A @ v - r * v
    return lead * v


def _first_order(a: float, dt: float | None, order: int) -> control.StateSpace:
    """``(a / (s + a))^order`` or ``((1 - rho) / (z - rho))^order`` as a StateSpace."""
    if dt is None:
        one = control.ss([[-a]], [[a]], [[1.0]], [[0.0]])
    else:
        rho = np.exp(-a * dt)
        one = control.ss([[rho]], [[1 - rho]], [[1.0]], [[0.0]], dt)
    out = control.ss([], [], [], [[1.0]], 0 if dt is None else dt)
    for _ in range(order):
        out = control.series(out, one)
    return out


def _diag(blocks: Sequence[control.StateSpace], dt: float | None) -> control.StateSpace:
    if not blocks:
        return control.ss([], [], [], np.zeros((0, 0)), 0 if dt is None else dt)
    out = blocks[0]
    for b in blocks[1:]:
        out = control.append(out, b)
    return out


def _eval(sys: control.StateSpace, x: complex) -> np.ndarray:
    A, B, C, D = (np.asarray(m, complex) for m in (sys.A, sys.B, sys.C, sys.D))
    if A.size == 0:
        return D.reshape(sys.noutputs, sys.ninputs)
    return C @ np.linalg.solve(x * np.eye(A.shape[0]) - A, B) + D


def _fmt(z: np.ndarray) -> str:
    return "[" + ", ".join(f"{complex(v).real:.6g}{complex(v).imag:+.6g}j" if abs(
        complex(v).imag) > 0 else f"{complex(v).real:.6g}" for v in z) + "]"


def _highpass(eps: float, dt: float | None) -> control.StateSpace:
    """``s / (s + eps)`` or ``(z - 1) / (z - e^{-eps T})``."""
    if dt is None:
        return control.ss([[-eps]], [[1.0]], [[-eps]], [[1.0]])
    r = np.exp(-eps * dt)
    return control.ss([[r]], [[1.0]], [[r - 1.0]], [[1.0]], dt)


def _washout(
    W: control.StateSpace, dt: float | None, eps: float, tol: float, balance: bool = True
) -> control.StateSpace:
    """Exact ``HP(q) W(q)`` with the DC poles of ``W`` cancelled (leaky integrators).

    ``A_W`` is block-diagonalised (ordered real Schur form + Sylvester equation) into the
    DC block ``T11`` (eigenvalues at ``s = 0`` / ``z = 1``) and the rest. With ``T11``
    semisimple, ``W = C1 B1 / s + R(s)`` and ``HP W = C1 B1 / (s + eps) + HP R``.
    """
    A, B, C, D = (np.asarray(m, float) for m in (W.A, W.B, W.C, W.D))
    # exact power-of-two similarity: |A| ~ 1e8 -> ~omega_max
    sc = balance_scaling(A) if balance else np.ones(A.shape[0])
    A, B, C = A * (1 / sc)[:, None] * sc[None, :], B / sc[:, None], C * sc[None, :]
    n = A.shape[0]
    c = 0.0 if dt is None else 1.0
    T, U, sdim = sla.schur(A, output="real", sort=lambda x: abs(x - c) <= tol)
    k0 = int(sdim)
    T11, T12, T22 = T[:k0, :k0], T[:k0, k0:], T[k0:, k0:]
    if np.linalg.norm(T11 - c * np.eye(k0)) > 1e3 * tol * max(1.0, np.sqrt(k0)):
        raise DesignError(
            "the zeros at DC are not semisimple (Jordan block): a first-order washout cannot "
            "cancel them; use dc_zeros='marginal'"
        )
    X = sla.solve_sylvester(T11, -T22, -T12) if k0 and n - k0 else np.zeros((k0, n - k0))
    V = U @ np.block([[np.eye(k0), X], [np.zeros((n - k0, k0)), np.eye(n - k0)]])
    Vi = np.block([[np.eye(k0), -X], [np.zeros((n - k0, k0)), np.eye(n - k0)]]) @ U.T
    Bv, Cv = Vi @ B, C @ V
    B1, B2, C1, C2 = Bv[:k0], Bv[k0:], Cv[:, :k0], Cv[:, k0:]
    if dt is None:
        a1 = -eps * np.eye(k0)
    else:
        a1 = np.exp(-eps * dt) * np.eye(k0)
    lead = control.ss(a1, B1, C1, np.zeros_like(D), 0 if dt is None else dt) if k0 else None
    R = _ss(T22, B2, C2, D, dt)
    m = W.noutputs
    hp = _diag([_highpass(eps, dt)] * m, dt)
    out = control.series(R, hp)
    if lead is not None:
        out = control.parallel(out, lead)
    return out


def _assemble_monitor(model, W, dt, known, ylabels, faults_t) -> control.StateSpace:
    """``r = W [y - M v]`` with inputs ``[v, y]``; states ``[x_M, x_W]``."""
    Am, Bm, Cm, Dm = (np.asarray(m, float) for m in (model.A, model.B, model.C, model.D))
    Aw, Bw, Cw, Dw = (np.asarray(m, float) for m in (W.A, W.B, W.C, W.D))
    nm, nw = Am.shape[0], Aw.shape[0]
    nv, ny = len(known), len(ylabels)
    Bm = Bm.reshape(nm, nv)
    Dm = Dm.reshape(ny, nv)
    A = np.block([[Am, np.zeros((nm, nw))], [-Bw @ Cm, Aw]])
    B = np.block([[Bm, np.zeros((nm, ny))], [-Bw @ Dm, Bw]])
    C = np.hstack([-Dw @ Cm, Cw])
    D = np.hstack([-Dw @ Dm, Dw])
    if nv == 0:
        A, B, C = Aw, Bw, Cw
        D = Dw
    return _ss(A, B, C, D, dt, list(known) + list(ylabels), [f"f{i + 1}" for i in
               range(len(faults_t))], "parity_monitor")


def _check_property(W, S, Sdec, target, dt) -> dict[str, float]:
    """Max relative ``|W S - Z|`` and ``|W S_dec|`` on a log grid (defining property)."""
    if dt is None:
        poles = np.abs(np.asarray(S.poles()))
        wmax = max(10.0, 10 * float(poles.max()) if poles.size else 10.0)
        pts = 1j * np.logspace(-2, np.log10(wmax), 60)
    else:
        pts = np.exp(1j * np.linspace(1e-3, np.pi * 0.999, 60))
    err = 0.0
    dec = 0.0
    for x in pts:
        WS = _eval(W, x) @ _eval(S, x)
        Zx = _eval(target, x)
        ref = max(np.max(np.abs(Zx)), 1e-300)
        err = max(err, float(np.max(np.abs(WS - Zx)) / ref))
        if Sdec is not None:
            dec = max(dec, float(np.max(np.abs(_eval(W, x) @ _eval(Sdec, x))) / ref))
    return {"property_error": err, "decoupling_error": dec}


def _monitor_order(labels, known, u_labels) -> list[str]:
    """The known inputs in the monitor's order: actuators first, then the others, each in
    the model's input order (docs/CONVENTIONS.md)."""
    return [lab for lab in labels if lab in known and lab in u_labels] + [
        lab for lab in labels if lab in known and lab not in u_labels]
