"""Frequency-weighted balanced reduction of identified (discrete) models.

A high-order ARX model fits the data well inside the excited band, but above it the
data say nothing and the ARX gain is unconstrained (on the laboratory data: 1e4 where
the true gain is 0.02). Plain balanced truncation ranks states by their Hankel
singular values over *all* frequencies, so it keeps that junk and discards in-band
modes. Weighting the controllability Gramian by the excitation spectrum (Enns' input
weighted balanced truncation) ranks states by what the data actually determined.

Method (discrete time, square root, Enns 1984):

* input weight ``W(z)`` (one copy of the excitation shaping filter per input,
  :func:`excitation_weight`), augmented system ``G W`` with
  ``A_e = [[A, B C_w], [0, A_w]]``, ``B_e = [B D_w; B_w]``; ``P`` = the ``(1, 1)``
  block of its controllability Gramian (``A_e P_e A_e^T - P_e + B_e B_e^T = 0``);
* ``Q``: observability Gramian of ``G`` (``A^T Q A - Q + C^T C = 0``), optionally of
  ``V G`` for an output weight ``V``;
* ``P = L_p L_p^T``, ``Q = L_q L_q^T``, ``L_q^T L_p = U S V^T``; the weighted Hankel
  singular values are ``S``; the projection ``T_r = L_p V_r S_r^{-1/2}``,
  ``T_l = S_r^{-1/2} U_r^T L_q^T`` gives the truncated model
  ``(T_l A T_r, T_l B, C T_r, D)``; ``method="residualize"`` applies the discrete
  singular-perturbation approximation in the balanced coordinates instead (matches the
  gain at ``z = 1`` and changes ``D``).

SLICOT's frequency-weighted routine (AB09ID) is not wrapped by slycot 0.7, so the
weighted Gramians are formed here, as Cholesky factors computed directly by SLICOT
SB03OD (Hammarling's method, ``dico='D'``) on the augmented systems, after diagonal
state scaling (``scipy.linalg.matrix_balance``: the beam models have ``|C| ~ 1e14``,
on which unscaled Gramians lose about 1 % in the Hankel singular values). For
unweighted balanced reduction use
:func:`ftavc.models.balanced_reduction` (SLICOT AB09AD/AB09BD, ``dico`` from ``dt``).
With input weighting only, the reduced model inherits stability from the Lyapunov
inequality of ``Q`` in most cases but it is not guaranteed: the result is checked and
``info["stable"]`` reported.
"""

from __future__ import annotations

from typing import Any

import control
import numpy as np
import scipy.linalg as sla
import scipy.signal as sig
import slycot

from .._validation import check_statespace, is_discrete
from ..exceptions import ModelError
from ..models import residualize

__all__ = ["excitation_weight", "weighted_balanced_reduction"]


def excitation_weight(band_hz: tuple[float, float] | float, rate_hz: float, n_inputs: int,
                      order: int = 8) -> control.StateSpace:
    """Discrete input weight: the excitation shaping filter, one copy per input.

    ``band_hz`` is ``(f_lo, f_hi)`` (``f_lo = 0``: low-pass) or ``f_hi``; the filter is
    the digital Butterworth of the virtual laboratory (:func:`ftavc.sysid.lab.excitation_filter`)
    so that ``|W|^2`` is the input spectrum (up to a constant).
    """
    lo, hi = (0.0, float(band_hz)) if np.ndim(band_hz) == 0 else map(float, band_hz)
    nyq = rate_hz / 2
    if not 0 <= lo < hi <= nyq:
        raise ModelError(f"band {lo, hi} Hz must satisfy 0 <= lo < hi <= Nyquist ({nyq:g} Hz)")
    if hi >= nyq * 0.999 and lo <= 0:
        raise ModelError("the excitation covers the whole band: use unweighted balanced "
                         "reduction (ftavc.models.balanced_reduction)")
    if lo > 0 and hi < nyq * 0.999:
        z, p, k = sig.butter(order // 2 or 1, [lo, hi], btype="band", fs=rate_hz, output="zpk")
    elif lo > 0:
        z, p, k = sig.butter(order, lo, btype="high", fs=rate_hz, output="zpk")
    else:
        z, p, k = sig.butter(order, hi, btype="low", fs=rate_hz, output="zpk")
    A, B, C, D = sig.zpk2ss(z, p, k)
    # balance the realisation (zpk2ss gives a badly scaled companion form)
    w = control.ss(A, B, C, D, 1.0 / rate_hz)
    w = control.ss(*_balance(np.asarray(w.A), np.asarray(w.B), np.asarray(w.C)), D, 1 / rate_hz)
    eye = np.eye(n_inputs)
    return control.ss(np.kron(eye, w.A), np.kron(eye, w.B), np.kron(eye, w.C),
                      np.kron(eye, w.D), 1.0 / rate_hz)


def _balance(A, B, C):
    _, (s, _) = sla.matrix_balance(A, permute=False, separate=True)
    return A / s[:, None] * s[None, :], B / s[:, None], C * s[None, :]


def _ctrb_factor(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``L`` with ``L L^T = P``, ``A P A^T - P + B B^T = 0`` (SLICOT SB03OD, Hammarling).

    The Cholesky factor is computed directly (never from ``P``), which keeps the
    small Hankel singular values accurate when ``P`` spans many decades.
    """
    n, m = B.shape
    Bp = np.zeros((n, max(n, m)), order="F")
    Bp[:, :m] = B
    U, scale, _ = slycot.sb03od(n, m, np.array(A, order="F"), np.zeros((n, n), order="F"),
                                Bp, "D", fact="N", trans="T")
    return np.triu(U[:n, :n]) / scale


def _obsv_factor(A: np.ndarray, C: np.ndarray) -> np.ndarray:
    """``L`` with ``L L^T = Q``, ``A^T Q A - Q + C^T C = 0`` (SLICOT SB03OD)."""
    p, n = C.shape
    Cp = np.zeros((max(n, p), n), order="F")
    Cp[:p] = C
    U, scale, _ = slycot.sb03od(n, p, np.array(A, order="F"), np.zeros((n, n), order="F"),
                                Cp, "D", fact="N", trans="N")
    return np.triu(U[:n, :n]).T / scale


def weighted_balanced_reduction(
    sys: control.StateSpace, order: int, input_weight: control.StateSpace | None = None,
    output_weight: control.StateSpace | None = None, method: str = "truncate",
) -> tuple[control.StateSpace, dict[str, Any]]:
    """Input/output frequency-weighted balanced reduction of a stable discrete model.

    Parameters
    ----------
    sys : StateSpace
        Stable discrete model (e.g. an ARX realisation).
    order : int
        Order of the reduced model.
    input_weight : StateSpace, optional
        ``W(z)`` with ``sys.ninputs`` outputs (:func:`excitation_weight`); ``None``: no
        input weighting.
    output_weight : StateSpace, optional
        ``V(z)`` with ``sys.noutputs`` inputs.
    method : {"truncate", "residualize"}

    Returns
    -------
    reduced : StateSpace
        Same ``dt`` and input/output labels as ``sys``.
    info : dict
        ``hsv`` (weighted Hankel singular values), ``stable``, ``max_pole``,
        ``error_bound_hint`` (twice the sum of the discarded weighted HSV; a bound only
        without weights).
    """
    check_statespace(sys)
    if not is_discrete(sys):
        raise ModelError("weighted_balanced_reduction is for discrete models; use "
                         "ftavc.models.balanced_reduction for continuous ones")
    A, B, C, D = (np.asarray(m, float) for m in (sys.A, sys.B, sys.C, sys.D))
    n = A.shape[0]
    if not 1 <= order <= n:
        raise ModelError(f"order must be between 1 and {n}, got {order}")
    rho = np.abs(np.linalg.eigvals(A)).max()
    if rho >= 1:
        raise ModelError(f"weighted_balanced_reduction needs a stable model (spectral radius "
                         f"{rho:.6f} >= 1)")
    A, B, C = _balance(A, B, C)
    if input_weight is not None:
        Aw, Bw, Cw, Dw = (np.asarray(m, float) for m in (input_weight.A, input_weight.B,
                                                           input_weight.C, input_weight.D))
        if Cw.shape[0] != B.shape[1]:
            raise ModelError(f"input_weight has {Cw.shape[0]} outputs; sys has {B.shape[1]} inputs")
        nw = Aw.shape[0]
        Ae = np.block([[A, B @ Cw], [np.zeros((nw, n)), Aw]])
        Be = np.vstack([B @ Dw, Bw])
        Lp = _ctrb_factor(Ae, Be)[:n]  # P = (P_e)_11 = L_e[:n] L_e[:n]^T
    else:
        Lp = _ctrb_factor(A, B)
    if output_weight is not None:
        Av, Bv, Cv, Dv = (np.asarray(m, float) for m in (output_weight.A, output_weight.B,
                                                           output_weight.C, output_weight.D))
        if Bv.shape[1] != C.shape[0]:
            raise ModelError(f"output_weight has {Bv.shape[1]} inputs; sys has "
                             f"{C.shape[0]} outputs")
        nv = Av.shape[0]
        Ae = np.block([[A, np.zeros((n, nv))], [Bv @ C, Av]])
        Ce = np.hstack([Dv @ C, Cv])
        Lq = _obsv_factor(Ae, Ce)[:n]
    else:
        Lq = _obsv_factor(A, C)
    U, s, Vt = np.linalg.svd(Lq.T @ Lp)
    if s[order - 1] <= s[0] * 1e-15:
        raise ModelError(f"only {int(np.sum(s > s[0] * 1e-15))} weighted Hankel singular values "
                         f"are non-zero; ask for a lower order than {order}")
    if method == "truncate":
        sr = s[:order] ** -0.5
        Tr = Lp @ Vt[:order].T * sr
        Tl = (U[:, :order] * sr).T @ Lq.T
        Ar, Br, Cr, Dr = Tl @ A @ Tr, Tl @ B, C @ Tr, D
    elif method == "residualize":
        keep = int(np.sum(s > s[0] * 1e-13))
        sr = s[:keep] ** -0.5
        Tr = Lp @ Vt[:keep].T * sr
        Tl = (U[:, :keep] * sr).T @ Lq.T
        full = control.ss(Tl @ A @ Tr, Tl @ B, C @ Tr, D, sys.dt)
        red = residualize(full, list(range(order)))
        Ar, Br, Cr, Dr = (np.asarray(m) for m in (red.A, red.B, red.C, red.D))
    else:
        raise ModelError(f"method must be 'truncate' or 'residualize', got {method!r}")
    poles = np.linalg.eigvals(Ar)
    mp = float(np.abs(poles).max())
    out = control.ss(Ar, Br, Cr, Dr, sys.dt, inputs=list(sys.input_labels),
                     outputs=list(sys.output_labels), name=f"{sys.name}_wbt{order}")
    info = {"hsv": s, "stable": mp < 1, "max_pole": mp,
            "error_bound_hint": float(2 * s[order:].sum()), "method": method,
            "weighted": input_weight is not None or output_weight is not None}
    return out, info
