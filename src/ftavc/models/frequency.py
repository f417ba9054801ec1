"""Frequency responses of models (``H(j w)`` or ``H(e^{j w T})``)."""

from __future__ import annotations

from collections.abc import Sequence

import control
import numpy as np
import scipy.linalg as sla

from .._validation import check_statespace, is_discrete

__all__ = ["frequency_response"]


def frequency_response(
    sys: control.StateSpace,
    freqs_hz: Sequence[float] | np.ndarray,
    inputs: Sequence[int] | None = None,
    outputs: Sequence[int] | None = None,
    chunk: int = 512,
) -> np.ndarray:
    """Complex frequency response, shape ``(n_freq, n_outputs, n_inputs)``.

    ``H = C (s I - A)^{-1} B + D`` with ``s = j w`` (continuous) or ``e^{j w T}``
    (discrete, by ``sys.dt``). ``A`` is first balanced by a diagonal similarity
    (``scipy.linalg.matrix_balance``): Ritz-coordinate beam models have entries from
    1 to 1e8 in ``A``, and an unbalanced solve loses ~6 digits on the small
    off-diagonal responses. Frequencies above Nyquist are rejected for discrete
    models.
    """
    check_statespace(sys)
    f = np.asarray(freqs_hz, float).ravel()
    A = np.asarray(sys.A, float)
    ii = list(range(sys.ninputs)) if inputs is None else list(inputs)
    oo = list(range(sys.noutputs)) if outputs is None else list(outputs)
    B = np.asarray(sys.B, float)[:, ii]
    C = np.asarray(sys.C, float)[oo]
    D = np.asarray(sys.D, float)[np.ix_(oo, ii)]
    if is_discrete(sys):
        dt = 1.0 if sys.dt is True else float(sys.dt)
        if np.any(f > 0.5 / dt + 1e-9):
            raise ValueError(f"frequencies above Nyquist ({0.5 / dt:g} Hz) for dt={dt}")
        s = np.exp(2j * np.pi * f * dt)
    else:
        s = 2j * np.pi * f
    n = A.shape[0]
    out = np.empty((f.size, len(oo), len(ii)), complex)
    if n == 0:
        out[:] = D
        return out
    Ab, (scale, _) = sla.matrix_balance(A, permute=False, separate=True)
    Bb = B / scale[:, None]
    Cb = C * scale[None, :]
    eye = np.eye(n)
    for k in range(0, f.size, chunk):
        sk = s[k:k + chunk]
        X = np.linalg.solve(sk[:, None, None] * eye - Ab, np.broadcast_to(Bb, (sk.size, *Bb.shape)))
        out[k:k + chunk] = Cb @ X + D
    return out
